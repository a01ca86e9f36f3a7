//! Conformance of the nn engine with PyTorch over every engine case of a reference set.
//!
//! The set is `conformance/nn` at the workspace root (shipped with the repository), or the
//! folder `MAD_NN_CONFORMANCE_DIR` names; its README defines the schema and the tolerances
//! used here. Every file must be present, and every case in it is checked in both `f64`
//! (tight tolerances) and `f32` (the training precision).
//!
//! The engine knows no MAD loss and no TD target, so the cases that go through them (the
//! MAD loss and PER priorities of `mlp_embedding.json`, the optimizers' end-to-end runs on
//! that loss, the DDQN target and TD loss of `losses.json`) are replayed by
//! `crates/mad/tests/loss_conformance.rs`. Here the embedding's backward pass starts from
//! the reference's own ∂loss/∂φ.

use mad_nn::loss;
use mad_nn::{
    clip_grad_norm, polyak_update, Activation, Adam, AdamConfig, AdamKind, BranchNet,
    BranchNetConfig, FrozenBranchNet, Init, InputGrad, Matrix, Mlp, MlpConfig, ParamGroup,
    Parameters, Scalar,
};
use mad_testkit::reference::{
    check_grads, check_params, close, default_dir, indices, load, load_params, matrix, of, tensor,
    values, Tol, F32_VS_F32, F32_VS_F64, F64, OPT_F32,
};
use rand::SeedableRng;
use serde_json::Value;

/// Every file of the set (`crates/mad/tests/loss_conformance.rs` reads some of them too).
const FILES: [&str; 9] = [
    "activations.json",
    "ddpg_actor_grad.json",
    "grad_clip.json",
    "losses.json",
    "mlp_dynamics.json",
    "mlp_embedding.json",
    "optim_adam.json",
    "optim_adamw.json",
    "polyak.json",
];

#[test]
fn the_reference_set_ships_with_the_repository() {
    // Whatever MAD_NN_CONFORMANCE_DIR says, the default must work in a bare checkout.
    let dir = default_dir();
    for name in FILES.into_iter().chain(["README.md"]) {
        assert!(
            dir.join(name).is_file(),
            "{} is missing from the repository",
            dir.join(name).display()
        );
    }
}

fn mlp_config(sizes: &[usize], out_act: Activation, bias: bool, prefix: &str) -> MlpConfig {
    MlpConfig {
        sizes: sizes.to_vec(),
        hidden_activation: Activation::Selu,
        output_activation: out_act,
        bias,
        init: Init::PytorchDefault,
        name_prefix: prefix.into(),
    }
}

fn rng() -> mad_nn::Rng {
    mad_nn::Rng::seed_from_u64(0)
}

// ---------------------------------------------------------------- activations

fn activations_section<T: Scalar>(section: &Value, tol: Tol) {
    let x = values(&section["x"]);
    for (name, act) in [
        ("selu", Activation::Selu),
        ("relu", Activation::Relu),
        ("tanh", Activation::Tanh),
        ("elu", Activation::Elu),
    ] {
        let want_v = values(&section[name]["value"]);
        let want_g = values(&section[name]["grad"]);
        // The reference scalar path.
        let v: Vec<T> = x.iter().map(|&xi| act.value(T::of(xi))).collect();
        let g: Vec<T> = x.iter().map(|&xi| act.derivative(T::of(xi))).collect();
        close(&format!("{name} value (scalar)"), &v, &want_v, tol);
        close(&format!("{name} grad (scalar)"), &g, &want_g, tol);
        // The batched kernels the networks use: forward in place, derivative from the output.
        let mut y: Vec<T> = of(&x);
        T::activate(act, &mut y);
        let mut d = vec![T::one(); y.len()];
        T::activation_backward(act, &y, &mut d);
        close(&format!("{name} value (kernel)"), &y, &want_v, tol);
        close(&format!("{name} grad (kernel)"), &d, &want_g, tol);
    }
}

#[test]
fn activations() {
    let f = load("activations.json");
    activations_section::<f64>(&f["float64"], F64);
    activations_section::<f32>(&f["float32"], F32_VS_F32);
    activations_section::<f32>(&f["float64"], F32_VS_F64);
}

// ---------------------------------------------------------------- MAD embedding

/// φ over the stacked pair batch [s; s′], as the training step runs it.
fn embedding_net<T: Scalar>(file: &Value, variant: &Value, bias: bool) -> (Mlp<T>, Matrix<T>) {
    let a = &file["architecture"];
    let (k, h, out) = (
        a["k"].as_u64().unwrap() as usize,
        a["hidden"].as_u64().unwrap() as usize,
        a["out"].as_u64().unwrap() as usize,
    );
    let mut net = Mlp::<T>::new(
        &mlp_config(&[k, h, h, out], Activation::Identity, bias, ""),
        &mut rng(),
    );
    load_params(&mut net, variant);
    let s = matrix::<T>(&file["batch"]["s"]);
    let sp = matrix::<T>(&file["batch"]["s_prime"]);
    let b = s.rows();
    let mut x = Matrix::zeros(2 * b, k);
    x.as_mut_slice()[..b * k].copy_from_slice(s.as_slice());
    x.as_mut_slice()[b * k..].copy_from_slice(sp.as_slice());
    (net, x)
}

/// φ's forward pass on both halves of the pair batch, and its backward pass from the
/// reference's ∂loss/∂φ(s), ∂loss/∂φ(s′) of every loss variant (L1/L2, unweighted/weighted)
/// to the parameter gradients. The loss itself is `mad`'s (`loss_conformance.rs` there).
fn embedding_case<T: Scalar>(tol: Tol) {
    let file = load("mlp_embedding.json");
    let b = values(&file["batch"]["d"]).len();
    for (vname, bias) in [("bias", true), ("no_bias", false)] {
        let variant = &file["variants"][vname];
        let (mut net, x) = embedding_net::<T>(&file, variant, bias);
        let phi = net.forward(&x).clone();
        let k = phi.cols();
        close(
            &format!("{vname} phi_s"),
            &phi.as_slice()[..b * k],
            &values(&variant["phi_s"]),
            tol,
        );
        close(
            &format!("{vname} phi_s_prime"),
            &phi.as_slice()[b * k..],
            &values(&variant["phi_s_prime"]),
            tol,
        );
        for dname in ["l1", "l2"] {
            for wname in ["unweighted", "weighted"] {
                let what = format!("{vname}/{dname}/{wname}");
                let case = &variant[dname][wname];
                let mut grad = Matrix::<T>::zeros(2 * b, k);
                grad.as_mut_slice()[..b * k]
                    .copy_from_slice(&of::<T>(&values(&case["grad_phi_s"])));
                grad.as_mut_slice()[b * k..]
                    .copy_from_slice(&of::<T>(&values(&case["grad_phi_s_prime"])));
                net.zero_grad();
                net.backward(&grad, InputGrad::Skip);
                check_grads(&what, &mut net, &case["grads"], tol);
            }
        }
    }
}

#[test]
fn mad_embedding_forward_and_backward() {
    embedding_case::<f64>(F64);
    embedding_case::<f32>(F32_VS_F64);
}

// ---------------------------------------------------------------- latent dynamics

fn dynamics_case<T: Scalar>(tol: Tol, fast_tol: Tol) {
    let file = load("mlp_dynamics.json");
    let batch = &file["batch"];
    let z = matrix::<T>(&batch["z"]);
    let onehot = matrix::<T>(&batch["a_onehot"]);
    let actions = indices(&batch["a"]);
    let n_actions = file["architecture"]["n_actions"].as_u64().unwrap() as usize;
    for (r, &a) in actions.iter().enumerate() {
        let expect: Vec<f64> = (0..n_actions)
            .map(|j| f64::from(u8::from(j == a)))
            .collect();
        assert_eq!(
            onehot.row(r).iter().map(|v| v.f64()).collect::<Vec<_>>(),
            expect,
            "one-hot row {r}"
        );
    }
    let target = matrix::<T>(&batch["target"]);
    let (zd, h) = (z.cols(), 16);
    let config = BranchNetConfig {
        left: mlp_config(&[zd, h, h], Activation::Selu, true, "z_"),
        right: mlp_config(&[n_actions, h, h], Activation::Selu, true, "a_"),
        head: mlp_config(&[2 * h, h, zd], Activation::Identity, true, "out_"),
    };
    for (vname, residual) in [("direct", false), ("residual", true)] {
        let variant = &file["variants"][vname];
        let mut net = BranchNet::<T>::new(&config, &mut rng());
        load_params(&mut net, &file);
        let mut pred = net.forward(&z, &onehot).clone();
        if residual {
            for (p, &zi) in pred.as_mut_slice().iter_mut().zip(z.as_slice()) {
                *p = *p + zi;
            }
        }
        close(
            &format!("{vname} pred"),
            pred.as_slice(),
            &values(&variant["pred"]),
            tol,
        );
        let mut grad = Matrix::zeros(0, 0);
        let l = loss::mse(&pred, &target, &mut grad);
        close(
            &format!("{vname} loss"),
            &[l],
            &values(&variant["loss"]),
            tol,
        );
        net.zero_grad();
        let (gz, _) = net.backward(&grad, InputGrad::Compute);
        let mut gz = gz.unwrap().clone();
        if residual {
            for (g, &d) in gz.as_mut_slice().iter_mut().zip(grad.as_slice()) {
                *g = *g + d;
            }
        }
        close(
            &format!("{vname} grad_z"),
            gz.as_slice(),
            &values(&variant["grad_z"]),
            tol,
        );
        check_grads(vname, &mut net, &variant["grads"], tol);

        // The planner's frozen copy (transposed weights, cached action branch) agrees.
        let eye = Matrix::from_vec(
            n_actions,
            n_actions,
            (0..n_actions * n_actions)
                .map(|i| {
                    if i % (n_actions + 1) == 0 {
                        T::one()
                    } else {
                        T::zero()
                    }
                })
                .collect(),
        );
        let mut frozen = FrozenBranchNet::new(&net, &eye);
        let mut fast = frozen.forward(&z, &actions).clone();
        if residual {
            for (p, &zi) in fast.as_mut_slice().iter_mut().zip(z.as_slice()) {
                *p = *p + zi;
            }
        }
        close(
            &format!("{vname} frozen"),
            fast.as_slice(),
            &values(&variant["pred"]),
            tol,
        );
        let mut phi = net.left.freeze();
        let direct = net.left.forward(&z).clone();
        let want: Vec<f64> = direct.as_slice().iter().map(|v| v.f64()).collect();
        close(
            &format!("{vname} frozen z-branch"),
            phi.forward(&z).as_slice(),
            &want,
            fast_tol,
        );
    }
}

#[test]
fn latent_dynamics_direct_and_residual() {
    dynamics_case::<f64>(F64, F64);
    dynamics_case::<f32>(F32_VS_F64, F32_VS_F32);
}

// ---------------------------------------------------------------- DDPG

fn ddpg_case<T: Scalar>(tol: Tol) {
    let file = load("ddpg_actor_grad.json");
    let batch = &file["batch"];
    let s = matrix::<T>(&batch["s"]);
    let a = matrix::<T>(&batch["a"]);
    let y = matrix::<T>(&batch["y"]);
    let b = s.rows();
    let mut actor = Mlp::<T>::new(
        &mlp_config(&[3, 16, 16, 1], Activation::Tanh, true, ""),
        &mut rng(),
    );
    let mut critic = Mlp::<T>::new(
        &mlp_config(&[4, 16, 16, 1], Activation::Identity, true, ""),
        &mut rng(),
    );
    load_params(&mut actor, &file["actor"]);
    load_params(&mut critic, &file["critic"]);
    let cat = |act: &Matrix<T>| {
        let mut x = Matrix::zeros(b, 4);
        for r in 0..b {
            x.row_mut(r)[..3].copy_from_slice(s.row(r));
            x.row_mut(r)[3] = act.row(r)[0];
        }
        x
    };

    // Actor step: loss = −mean Q(s, μ(s)), gradients through the critic's action input.
    let step = &file["actor_step"];
    let mu = actor.forward(&s).clone();
    close("mu", mu.as_slice(), &values(&step["mu"]), tol);
    let q_mu = critic.forward(&cat(&mu)).clone();
    close("q_mu", q_mu.as_slice(), &values(&step["q_mu"]), tol);
    let loss = -q_mu.as_slice().iter().copied().sum::<T>() / T::of(b as f64);
    close("actor loss", &[loss], &values(&step["loss"]), tol);
    critic.zero_grad();
    let dq = Matrix::from_vec(b, 1, vec![-T::one() / T::of(b as f64); b]);
    let dx = critic.backward(&dq, InputGrad::Compute).unwrap().clone();
    let grad_mu = Matrix::from_vec(b, 1, (0..b).map(|r| dx.row(r)[3]).collect());
    close(
        "grad_mu",
        grad_mu.as_slice(),
        &values(&step["grad_mu"]),
        tol,
    );
    let dq_da: Vec<T> = grad_mu
        .as_slice()
        .iter()
        .map(|&g| -g * T::of(b as f64))
        .collect();
    close("dq_da", &dq_da, &values(&step["dq_da"]), tol);
    actor.zero_grad();
    actor.backward(&grad_mu, InputGrad::Skip);
    check_grads("actor", &mut actor, &step["grads"], tol);

    // Critic step: mean (Q(s, a) − y)².
    let step = &file["critic_step"];
    let q = critic.forward(&cat(&a)).clone();
    close("q", q.as_slice(), &values(&step["q"]), tol);
    let mut g = Matrix::zeros(0, 0);
    let l = loss::mse(&q, &y, &mut g);
    close("critic loss", &[l], &values(&step["loss"]), tol);
    critic.zero_grad();
    critic.backward(&g, InputGrad::Skip);
    check_grads("critic", &mut critic, &step["grads"], tol);
}

#[test]
fn ddpg_actor_gradient_through_the_critic() {
    ddpg_case::<f64>(F64);
    ddpg_case::<f32>(F32_VS_F64);
}

// ---------------------------------------------------------------- losses

fn losses_section<T: Scalar>(sec: &Value, tol: Tol) {
    let mut g = Matrix::<T>::zeros(0, 0);
    let m = &sec["mse"];
    let l = loss::mse(&matrix(&m["input"]), &matrix(&m["target"]), &mut g);
    close("mse loss", &[l], &values(&m["loss"]), tol);
    close("mse grad", g.as_slice(), &values(&m["grad_input"]), tol);

    let m = &sec["smooth_l1"];
    let beta = T::of(m["beta"].as_f64().unwrap());
    let (input, target) = (matrix::<T>(&m["input"]), matrix::<T>(&m["target"]));
    let l = loss::smooth_l1(&input, &target, beta, &mut g);
    close("smooth_l1 loss", &[l], &values(&m["loss"]), tol);
    close(
        "smooth_l1 grad",
        g.as_slice(),
        &values(&m["grad_input"]),
        tol,
    );
    let n = input.as_slice().len();
    let elementwise: Vec<T> = (0..n)
        .map(|i| {
            let one_in = Matrix::from_vec(1, 1, vec![input.as_slice()[i]]);
            let one_t = Matrix::from_vec(1, 1, vec![target.as_slice()[i]]);
            loss::smooth_l1(&one_in, &one_t, beta, &mut Matrix::zeros(1, 1))
        })
        .collect();
    close(
        "smooth_l1 elementwise",
        &elementwise,
        &values(&m["elementwise"]),
        tol,
    );

    let m = &sec["cross_entropy"];
    let l = loss::cross_entropy(&matrix(&m["logits"]), &indices(&m["target"]), &mut g);
    close("cross_entropy loss", &[l], &values(&m["loss"]), tol);
    close(
        "cross_entropy grad",
        g.as_slice(),
        &values(&m["grad_logits"]),
        tol,
    );

    let mut y = Matrix::<T>::zeros(0, 0);
    let m = &sec["log_softmax"];
    loss::log_softmax(&matrix(&m["input"]), &mut y);
    close("log_softmax value", y.as_slice(), &values(&m["value"]), tol);
    loss::log_softmax_backward(&y, &matrix(&m["grad_output"]), &mut g);
    close(
        "log_softmax grad",
        g.as_slice(),
        &values(&m["grad_input"]),
        tol,
    );
    let m = &sec["softmax"];
    loss::softmax(&matrix(&m["input"]), &mut y);
    close("softmax value", y.as_slice(), &values(&m["value"]), tol);
    loss::softmax_backward(&y, &matrix(&m["grad_output"]), &mut g);
    close("softmax grad", g.as_slice(), &values(&m["grad_input"]), tol);
}

#[test]
fn losses() {
    let f = load("losses.json");
    losses_section::<f64>(&f["float64"], F64);
    losses_section::<f32>(&f["float32"], F32_VS_F32);
    losses_section::<f32>(&f["float64"], F32_VS_F64);
}

// ---------------------------------------------------------------- polyak, clipping

#[test]
fn polyak_update_matches() {
    let f = load("polyak.json");
    let tau = f["tau"].as_f64().unwrap();
    fn case<T: Scalar>(sec: &Value, tau: f64, tol: Tol) {
        let mut target: Vec<T> = of(&values(&sec["target"]));
        polyak_update(&mut target, &of::<T>(&values(&sec["online"])), tau);
        close("polyak", &target, &values(&sec["new_target"]), tol);
    }
    case::<f64>(&f["float64"], tau, F64);
    case::<f32>(&f["float32"], tau, F32_VS_F32);
}

#[test]
fn gradient_clipping_by_global_norm() {
    let f = load("grad_clip.json");
    let order: Vec<String> = f["param_order"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s.as_str().unwrap().to_string())
        .collect();
    fn case<T: Scalar>(sec: &Value, order: &[String], tol: Tol) {
        for c in sec["cases"].as_array().unwrap() {
            let mut grads: Vec<Vec<T>> = order
                .iter()
                .map(|n| of(&values(&sec["grads"][n])))
                .collect();
            let mut params: Vec<Vec<T>> = grads.iter().map(|g| vec![T::zero(); g.len()]).collect();
            let mut groups: Vec<ParamGroup<'_, T>> = params
                .iter_mut()
                .zip(grads.iter_mut())
                .map(|(p, g)| ParamGroup {
                    params: p,
                    grads: g,
                })
                .collect();
            let name = c["name"].as_str().unwrap();
            let total = clip_grad_norm(&mut groups, c["max_norm"].as_f64().unwrap());
            close(
                &format!("{name} total_norm"),
                &[total],
                &values(&c["total_norm"]),
                tol,
            );
            for (g, n) in grads.iter().zip(order) {
                close(
                    &format!("{name} {n}"),
                    g,
                    &values(&c["clipped_grads"][n]),
                    tol,
                );
            }
        }
    }
    case::<f64>(&f["float64"], &order, F64);
    case::<f32>(&f["float32"], &order, F32_VS_F32);
}

// ---------------------------------------------------------------- optimizers

fn adam_config(run: &Value) -> AdamConfig {
    let h = &run["hyper"];
    assert_eq!(h["maximize"].as_bool(), Some(false));
    AdamConfig {
        kind: match run["optimizer"].as_str().unwrap() {
            "Adam" => AdamKind::Adam,
            "AdamW" => AdamKind::AdamW,
            o => panic!("unknown optimizer {o}"),
        },
        lr: h["lr"].as_f64().unwrap(),
        betas: (
            h["betas"][0].as_f64().unwrap(),
            h["betas"][1].as_f64().unwrap(),
        ),
        eps: h["eps"].as_f64().unwrap(),
        weight_decay: h["weight_decay"].as_f64().unwrap(),
        amsgrad: h["amsgrad"].as_bool().unwrap(),
    }
}

fn check_moments<T: Scalar>(
    what: &str,
    opt: &Adam<T>,
    net: &impl Parameters<T>,
    state: &Value,
    tol: Tol,
) {
    let s = opt.state();
    let keys: &[(&str, &Vec<Vec<T>>)] = &[
        ("exp_avg", &s.exp_avg),
        ("exp_avg_sq", &s.exp_avg_sq),
        ("max_exp_avg_sq", &s.max_exp_avg_sq),
    ];
    for (key, ours) in keys {
        if state.get(*key).is_none() {
            continue;
        }
        for (buffer, layouts) in ours.iter().zip(net.layouts()) {
            for l in layouts {
                let want = values(&state[*key][&l.name]);
                close(
                    &format!("{what} {key} {}", l.name),
                    &buffer[l.offset..l.offset + l.numel()],
                    &want,
                    tol,
                );
            }
        }
    }
}

/// The optimizer cases of `name` that need no loss: the isolated updates from stored
/// gradients, and the prescribed-gradient runs. (The end-to-end runs on the MAD loss are
/// `mad`'s: `loss_conformance.rs`.)
fn optimizer_file(name: &str) {
    let f = load(name);
    let file = load("mlp_embedding.json");
    let runs = f["runs"].as_array().unwrap();
    assert!(!runs.is_empty());
    for run in runs {
        let rname = run["name"].as_str().unwrap();
        let config = adam_config(run);

        // 1. The update in isolation: feed the stored gradients.
        let (mut net, _) = embedding_net::<f32>(&file, &f["initial"], true);
        let mut opt = Adam::<f32>::new(config);
        for step in run["steps"].as_array().unwrap() {
            let layouts = net.layouts();
            for (group, layouts) in net.groups_mut().into_iter().zip(layouts) {
                for l in layouts {
                    let g = of::<f32>(&values(&step["grads"][&l.name]));
                    group.grads[l.offset..l.offset + l.numel()].copy_from_slice(&g);
                }
            }
            opt.step(&mut net);
            check_params(
                &format!("{rname} isolated step {}", step["step"]),
                &net,
                &step["params"],
                OPT_F32,
            );
        }
        check_moments(
            &format!("{rname} isolated"),
            &opt,
            &net,
            &run["final_state"],
            OPT_F32,
        );
    }

    // 2. Prescribed gradients (ε-sized, alternating, zero, large) in both precisions.
    let p = &f["prescribed"];
    for run in p["runs"].as_array().unwrap() {
        let config = adam_config(run);
        fn prescribed<T: Scalar>(
            config: AdamConfig,
            p0: &Value,
            grads: &Value,
            rec: &Value,
            what: &str,
            tol: Tol,
        ) {
            let (shape, p0) = tensor(p0);
            let (gshape, g) = tensor(grads);
            let numel: usize = shape.iter().product();
            assert_eq!(&gshape[1..], shape.as_slice());
            let (_, after) = tensor(&rec["params_after"]);
            let mut params: Vec<T> = of(&p0);
            let mut opt = Adam::<T>::new(config);
            for t in 0..gshape[0] {
                let mut gt: Vec<T> = of(&g[t * numel..(t + 1) * numel]);
                opt.step_groups(&mut [ParamGroup {
                    params: &mut params,
                    grads: &mut gt,
                }]);
                close(
                    &format!("{what} step {}", t + 1),
                    &params,
                    &after[t * numel..(t + 1) * numel],
                    tol,
                );
            }
            let s = opt.state();
            for (key, ours) in [
                ("exp_avg", &s.exp_avg),
                ("exp_avg_sq", &s.exp_avg_sq),
                ("max_exp_avg_sq", &s.max_exp_avg_sq),
            ] {
                if let Some(want) = rec["final_state"].get(key) {
                    close(&format!("{what} {key}"), &ours[0], &values(want), tol);
                }
            }
        }
        let rname = run["name"].as_str().unwrap();
        prescribed::<f32>(
            config,
            &p["p0_float32"],
            &p["grads_float32"],
            &run["float32"],
            &format!("{rname} f32"),
            OPT_F32,
        );
        prescribed::<f64>(
            config,
            &p["p0_float64"],
            &p["grads_float64"],
            &run["float64"],
            &format!("{rname} f64"),
            F64,
        );
    }
}

#[test]
fn adamw_matches_torch() {
    optimizer_file("optim_adamw.json");
}

#[test]
fn adam_matches_torch() {
    optimizer_file("optim_adam.json");
}
