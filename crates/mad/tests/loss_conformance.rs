//! Conformance of the losses that live in this crate with PyTorch: the MAD loss, its PER
//! priorities and the optimizers' end-to-end runs on it (`mlp_embedding.json`,
//! `optim_adamw.json`, `optim_adam.json`), and the DDQN target and TD loss (`losses.json`).
//!
//! The set is `conformance/nn` at the workspace root (shipped with the repository), or the
//! folder `MAD_NN_CONFORMANCE_DIR` names; its README defines the schema and the tolerances.
//! The engine's own cases of the same files are replayed by
//! `crates/nn/tests/conformance.rs`.

use mad::agents::td::{ddqn_target, td_loss, TdLoss, TdReduction};
use mad::embedding::loss::{mad_loss, upper_bound_violation, Reduction};
use mad::embedding::Distance;
use mad::nn::{
    Activation, Adam, AdamConfig, AdamKind, Init, InputGrad, Matrix, Mlp, MlpConfig, Parameters,
    Scalar,
};
use mad_testkit::reference::{
    check_grads, check_params, close, indices, load, load_params, matrix, of, values, Tol,
    E2E_LOSS, E2E_PARAMS, F32_VS_F32, F32_VS_F64, F64,
};
use rand::SeedableRng;
use serde_json::Value;

#[test]
fn the_reference_set_ships_with_the_repository() {
    // Whatever MAD_NN_CONFORMANCE_DIR says, the default must work in a bare checkout.
    let dir = mad_testkit::reference::default_dir();
    for name in [
        "mlp_embedding.json",
        "optim_adamw.json",
        "optim_adam.json",
        "losses.json",
    ] {
        assert!(
            dir.join(name).is_file(),
            "{} is missing from the repository",
            dir.join(name).display()
        );
    }
}

// ---------------------------------------------------------------- MAD loss

/// φ (k → h → h → out, SELU, no output activation) over the stacked pair batch [s; s′],
/// as the training step runs it.
fn embedding_net<T: Scalar>(file: &Value, variant: &Value, bias: bool) -> (Mlp<T>, Matrix<T>) {
    let a = &file["architecture"];
    let (k, h, out) = (
        a["k"].as_u64().unwrap() as usize,
        a["hidden"].as_u64().unwrap() as usize,
        a["out"].as_u64().unwrap() as usize,
    );
    let config = MlpConfig {
        sizes: vec![k, h, h, out],
        hidden_activation: Activation::Selu,
        output_activation: Activation::Identity,
        bias,
        init: Init::PytorchDefault,
        name_prefix: String::new(),
    };
    let mut net = Mlp::<T>::new(&config, &mut mad::nn::Rng::seed_from_u64(0));
    load_params(&mut net, variant);
    let s = matrix::<T>(&file["batch"]["s"]);
    let sp = matrix::<T>(&file["batch"]["s_prime"]);
    let b = s.rows();
    let mut x = Matrix::zeros(2 * b, k);
    x.as_mut_slice()[..b * k].copy_from_slice(s.as_slice());
    x.as_mut_slice()[b * k..].copy_from_slice(sp.as_slice());
    (net, x)
}

fn embedding_case<T: Scalar>(tol: Tol) {
    let file = load("mlp_embedding.json");
    let batch = &file["batch"];
    let d: Vec<T> = of(&values(&batch["d"]));
    let w: Vec<T> = of(&values(&batch["w"]));
    let c = T::of(file["loss_definition"]["c"].as_f64().unwrap());
    for (vname, bias) in [("bias", true), ("no_bias", false)] {
        let variant = &file["variants"][vname];
        let (mut net, x) = embedding_net::<T>(&file, variant, bias);
        let b = d.len();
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
        for (dname, distance) in [("l1", Distance::L1), ("l2", Distance::L2)] {
            let block = &variant[dname];
            for (wname, weights) in [("unweighted", None), ("weighted", Some(w.as_slice()))] {
                let what = format!("{vname}/{dname}/{wname}");
                let mut dist = vec![T::zero(); b];
                let mut grad = Matrix::zeros(0, 0);
                let value = mad_loss(
                    &phi,
                    &d,
                    weights,
                    c,
                    distance,
                    Reduction::Mean,
                    &mut dist,
                    &mut grad,
                );
                close(&format!("{what} dist"), &dist, &values(&block["dist"]), tol);
                let prio: Vec<T> = dist
                    .iter()
                    .zip(&d)
                    .map(|(&x, &y)| upper_bound_violation(x, y))
                    .collect();
                close(
                    &format!("{what} priority"),
                    &prio,
                    &values(&block["priority"]),
                    tol,
                );
                let case = &block[wname];
                close(
                    &format!("{what} loss"),
                    &[value.loss],
                    &values(&case["loss"]),
                    tol,
                );
                close(
                    &format!("{what} grad_phi_s"),
                    &grad.as_slice()[..b * k],
                    &values(&case["grad_phi_s"]),
                    tol,
                );
                close(
                    &format!("{what} grad_phi_s_prime"),
                    &grad.as_slice()[b * k..],
                    &values(&case["grad_phi_s_prime"]),
                    tol,
                );
                net.zero_grad();
                net.backward(&grad, InputGrad::Skip);
                check_grads(&what, &mut net, &case["grads"], tol);
                // The authors' sum reduction is exactly B times the mean.
                let sum = mad_loss(
                    &phi,
                    &d,
                    weights,
                    c,
                    distance,
                    Reduction::Sum,
                    &mut dist,
                    &mut grad,
                );
                close(
                    &format!("{what} sum reduction"),
                    &[sum.loss / T::of(b as f64)],
                    &values(&case["loss"]),
                    tol,
                );
            }
        }
    }
}

#[test]
fn mad_embedding_forward_loss_and_gradients() {
    embedding_case::<f64>(F64);
    embedding_case::<f32>(F32_VS_F64);
}

// ---------------------------------------------------------------- optimizers on the MAD loss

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

/// The end-to-end runs of an optimizer file: our forward, MAD loss, backward and step.
/// (The isolated updates and prescribed-gradient runs of the same file are the engine's.)
fn optimizer_end_to_end(name: &str) {
    let f = load(name);
    let file = load("mlp_embedding.json");
    let batch = &f["batch"];
    let d: Vec<f32> = of(&values(&batch["d"]));
    let w: Vec<f32> = of(&values(&batch["w"]));
    let c = f["problem"]["c"].as_f64().unwrap() as f32;
    assert_eq!(f["problem"]["distance"], "l1");
    assert_eq!(f["problem"]["weighting"], "weighted");
    let runs = f["runs"].as_array().unwrap();
    assert!(!runs.is_empty());
    for run in runs {
        let rname = run["name"].as_str().unwrap();
        let config = adam_config(run);
        // The architecture of `mlp_embedding.json`, the optimizer file's weights and batch.
        let (mut net, mut x) = embedding_net::<f32>(&file, &f["initial"], true);
        let s = matrix::<f32>(&batch["s"]);
        let sp = matrix::<f32>(&batch["s_prime"]);
        let n = s.as_slice().len();
        x.as_mut_slice()[..n].copy_from_slice(s.as_slice());
        x.as_mut_slice()[n..].copy_from_slice(sp.as_slice());

        let mut opt = Adam::<f32>::new(config);
        let mut dist = vec![0.0f32; d.len()];
        let mut grad = Matrix::zeros(0, 0);
        let mut loss_of = |net: &mut Mlp<f32>| {
            let phi = net.forward(&x).clone();
            let v = mad_loss(
                &phi,
                &d,
                Some(&w),
                c,
                Distance::L1,
                Reduction::Mean,
                &mut dist,
                &mut grad,
            );
            net.zero_grad();
            net.backward(&grad, InputGrad::Skip);
            v.loss
        };
        for step in run["steps"].as_array().unwrap() {
            let what = format!("{rname} end-to-end step {}", step["step"]);
            let l = loss_of(&mut net);
            close(
                &format!("{what} loss"),
                &[l],
                &values(&step["loss"]),
                E2E_LOSS,
            );
            check_grads(&what, &mut net, &step["grads"], E2E_LOSS);
            opt.step(&mut net);
            check_params(&what, &net, &step["params"], E2E_PARAMS);
        }
        let l = loss_of(&mut net);
        close(
            &format!("{rname} final_loss"),
            &[l],
            &values(&run["final_loss"]),
            E2E_LOSS,
        );
    }
}

#[test]
fn adamw_end_to_end_on_the_mad_loss_matches_torch() {
    optimizer_end_to_end("optim_adamw.json");
}

#[test]
fn adam_end_to_end_on_the_mad_loss_matches_torch() {
    optimizer_end_to_end("optim_adam.json");
}

// ---------------------------------------------------------------- DDQN target, TD loss

fn td_section<T: Scalar>(sec: &Value, tol: Tol) {
    let m = &sec["ddqn_target"];
    let reward: Vec<T> = of(&values(&m["reward"]));
    let bootstrap: Vec<bool> = values(&m["terminated"]).iter().map(|&v| v == 0.0).collect();
    let mut target = vec![T::zero(); reward.len()];
    let mut argmax = vec![0; reward.len()];
    ddqn_target(
        &matrix(&m["q_online_next"]),
        &matrix(&m["q_target_next"]),
        &reward,
        &bootstrap,
        T::of(m["gamma"].as_f64().unwrap()),
        &mut target,
        &mut argmax,
    );
    assert_eq!(
        argmax,
        indices(&m["argmax"]),
        "ddqn argmax (ties to the first index)"
    );
    close("ddqn target", &target, &values(&m["target"]), tol);

    let m = &sec["dqn_td"];
    let (q, action, tgt) = (
        matrix::<T>(&m["q_online"]),
        indices(&m["action"]),
        of::<T>(&values(&m["target"])),
    );
    let mut g = Matrix::<T>::zeros(0, 0);
    let mut delta = vec![T::zero(); action.len()];
    let l = td_loss(
        &q,
        &action,
        &tgt,
        None,
        TdLoss::SmoothL1,
        TdReduction::Mean,
        &mut g,
        &mut delta,
    );
    close(
        "td smooth_l1 loss",
        &[l],
        &values(&m["loss_smooth_l1"]),
        tol,
    );
    close(
        "td smooth_l1 grad",
        g.as_slice(),
        &values(&m["grad_q_online_smooth_l1"]),
        tol,
    );
    let l = td_loss(
        &q,
        &action,
        &tgt,
        None,
        TdLoss::Mse,
        TdReduction::Mean,
        &mut g,
        &mut delta,
    );
    close("td mse loss", &[l], &values(&m["loss_mse"]), tol);
    close(
        "td mse grad",
        g.as_slice(),
        &values(&m["grad_q_online_mse"]),
        tol,
    );
}

#[test]
fn ddqn_target_and_td_loss() {
    let f = load("losses.json");
    td_section::<f64>(&f["float64"], F64);
    td_section::<f32>(&f["float32"], F32_VS_F32);
    td_section::<f32>(&f["float64"], F32_VS_F64);
}
