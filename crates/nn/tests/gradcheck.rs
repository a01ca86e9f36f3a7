//! Finite-difference gradient checks (f64, central differences) on random small networks,
//! for every layer, activation and loss of the engine. (The MAD loss is `mad`'s, and so is
//! its check: `crates/mad/tests/loss_gradcheck.rs`.)

use mad_nn::loss;
use mad_nn::{
    Activation, BranchNet, BranchNetConfig, Init, InputGrad, Matrix, Mlp, MlpConfig, Parameters,
    Rng,
};
use mad_testkit::gradcheck::{assert_close, check_loss, random_matrix, EPS};
use rand::{Rng as _, SeedableRng};

fn config(sizes: &[usize], act: Activation, out: Activation, bias: bool) -> MlpConfig {
    MlpConfig {
        sizes: sizes.to_vec(),
        hidden_activation: act,
        output_activation: out,
        bias,
        init: Init::PytorchDefault,
        name_prefix: String::new(),
    }
}

/// loss = Σ r ⊙ net(x) for a fixed random r: its gradient w.r.t. the output is r.
fn check_mlp(act: Activation, out: Activation, bias: bool, seed: u64) {
    let mut rng = Rng::seed_from_u64(seed);
    let mut net = Mlp::<f64>::new(&config(&[3, 5, 4, 2], act, out, bias), &mut rng);
    let x = random_matrix(6, 3, &mut rng);
    let r = random_matrix(6, 2, &mut rng);
    let objective = |net: &mut Mlp<f64>, x: &Matrix<f64>| -> f64 {
        net.forward(x)
            .as_slice()
            .iter()
            .zip(r.as_slice())
            .map(|(a, b)| a * b)
            .sum()
    };
    objective(&mut net, &x);
    net.zero_grad();
    let dx = net.backward(&r, InputGrad::Compute).unwrap().clone();
    let grads = net.grads().to_vec();
    let what = format!("{act:?}/{out:?}/bias={bias}");
    for (i, &analytic) in grads.iter().enumerate() {
        let orig = net.params()[i];
        net.params_mut()[i] = orig + EPS;
        let up = objective(&mut net, &x);
        net.params_mut()[i] = orig - EPS;
        let down = objective(&mut net, &x);
        net.params_mut()[i] = orig;
        assert_close(
            &format!("{what} param {i}"),
            analytic,
            (up - down) / (2.0 * EPS),
        );
    }
    for i in 0..x.as_slice().len() {
        let mut xp = x.clone();
        xp.as_mut_slice()[i] += EPS;
        let mut xm = x.clone();
        xm.as_mut_slice()[i] -= EPS;
        let numeric = (objective(&mut net, &xp) - objective(&mut net, &xm)) / (2.0 * EPS);
        assert_close(&format!("{what} input {i}"), dx.as_slice()[i], numeric);
    }
}

#[test]
fn mlp_gradients_for_every_activation() {
    let acts = [
        Activation::Selu,
        Activation::Relu,
        Activation::Tanh,
        Activation::Elu,
        Activation::Identity,
    ];
    for (i, act) in acts.into_iter().enumerate() {
        for bias in [true, false] {
            check_mlp(act, Activation::Identity, bias, i as u64);
            check_mlp(Activation::Selu, act, bias, 10 + i as u64);
        }
    }
}

#[test]
fn branch_net_gradients() {
    let mut rng = Rng::seed_from_u64(3);
    let cfg = BranchNetConfig {
        left: config(&[4, 6, 5], Activation::Selu, Activation::Selu, true),
        right: config(&[3, 6, 4], Activation::Tanh, Activation::Selu, true),
        head: config(&[9, 7, 4], Activation::Selu, Activation::Identity, true),
    };
    let mut net = BranchNet::<f64>::new(&cfg, &mut rng);
    let (xl, xr) = (random_matrix(5, 4, &mut rng), random_matrix(5, 3, &mut rng));
    let r = random_matrix(5, 4, &mut rng);
    let objective = |net: &mut BranchNet<f64>, xl: &Matrix<f64>, xr: &Matrix<f64>| -> f64 {
        net.forward(xl, xr)
            .as_slice()
            .iter()
            .zip(r.as_slice())
            .map(|(a, b)| a * b)
            .sum()
    };
    objective(&mut net, &xl, &xr);
    net.zero_grad();
    let (gl, gr) = net.backward(&r, InputGrad::Compute);
    let (gl, gr) = (gl.unwrap().clone(), gr.unwrap().clone());
    let grads: Vec<Vec<f64>> = net.groups_mut().iter().map(|g| g.grads.to_vec()).collect();
    for (gi, group_grads) in grads.iter().enumerate() {
        for (i, &analytic) in group_grads.iter().enumerate() {
            let bump = |net: &mut BranchNet<f64>, delta: f64| {
                let mut groups = net.groups_mut();
                groups[gi].params[i] += delta;
            };
            bump(&mut net, EPS);
            let up = objective(&mut net, &xl, &xr);
            bump(&mut net, -2.0 * EPS);
            let down = objective(&mut net, &xl, &xr);
            bump(&mut net, EPS);
            assert_close(
                &format!("group {gi} param {i}"),
                analytic,
                (up - down) / (2.0 * EPS),
            );
        }
    }
    for (which, g) in [("left", &gl), ("right", &gr)] {
        for i in 0..g.as_slice().len() {
            let (mut lp, mut lm, mut rp, mut rm) = (xl.clone(), xl.clone(), xr.clone(), xr.clone());
            if which == "left" {
                lp.as_mut_slice()[i] += EPS;
                lm.as_mut_slice()[i] -= EPS;
            } else {
                rp.as_mut_slice()[i] += EPS;
                rm.as_mut_slice()[i] -= EPS;
            }
            let numeric =
                (objective(&mut net, &lp, &rp) - objective(&mut net, &lm, &rm)) / (2.0 * EPS);
            assert_close(&format!("{which} input {i}"), g.as_slice()[i], numeric);
        }
    }
}

#[test]
fn loss_gradients() {
    let mut rng = Rng::seed_from_u64(11);
    let x = random_matrix(4, 5, &mut rng);
    let t = random_matrix(4, 5, &mut rng);
    check_loss("mse", &x, |x, g| loss::mse(x, &t, g));
    // Keep |x − t| away from β so the difference quotient does not straddle the switch.
    let far = Matrix::from_vec(
        4,
        5,
        x.as_slice()
            .iter()
            .zip(t.as_slice())
            .map(|(&a, &b)| {
                if ((a - b).abs() - 1.0).abs() < 1e-3 {
                    a + 0.1
                } else {
                    a
                }
            })
            .collect(),
    );
    check_loss("smooth_l1", &far, |x, g| loss::smooth_l1(x, &t, 1.0, g));
    let targets = [0usize, 4, 2, 1];
    check_loss("cross_entropy", &x, |x, g| {
        loss::cross_entropy(x, &targets, g)
    });
    let r = random_matrix(4, 5, &mut rng);
    for (name, fwd, bwd) in [
        (
            "log_softmax",
            loss::log_softmax::<f64> as fn(&Matrix<f64>, &mut Matrix<f64>),
            loss::log_softmax_backward::<f64> as fn(&Matrix<f64>, &Matrix<f64>, &mut Matrix<f64>),
        ),
        (
            "softmax",
            loss::softmax::<f64>,
            loss::softmax_backward::<f64>,
        ),
    ] {
        check_loss(name, &x, |x, g| {
            let mut y = Matrix::zeros(0, 0);
            fwd(x, &mut y);
            bwd(&y, &r, g);
            y.as_slice()
                .iter()
                .zip(r.as_slice())
                .map(|(a, b)| a * b)
                .sum()
        });
    }
}

#[test]
fn last_bias_of_a_pair_batch_gets_an_exactly_zero_gradient() {
    // Regression: summing the bias gradient row by row left an f32 residue of ~1e-9 in
    // the embedding's last bias, which Adam turns into a step of size ~lr. A pair loss
    // over [φ(s); φ(s′)] of φ(s) − φ(s′) sends back antisymmetric halves, g and −g, whose
    // sum the backward pass must make exactly zero. (The same check through the MAD loss
    // itself is in `crates/mad/tests/loss_gradcheck.rs`.)
    let mut rng = Rng::seed_from_u64(5);
    let mut net = Mlp::<f32>::new(
        &config(
            &[4, 16, 16, 8],
            Activation::Selu,
            Activation::Identity,
            true,
        ),
        &mut rng,
    );
    for b in [3usize, 12, 256] {
        let x = Matrix::from_vec(
            2 * b,
            4,
            (0..2 * b * 4)
                .map(|_| rng.random_range(-2.0f32..2.0))
                .collect(),
        );
        net.forward(&x);
        let top: Vec<f32> = (0..b * 8)
            .map(|_| rng.random_range(-1.0f32..1.0) / b as f32)
            .collect();
        let bottom: Vec<f32> = top.iter().map(|&g| -g).collect();
        let grad = Matrix::from_vec(2 * b, 8, [top, bottom].concat());
        net.zero_grad();
        net.backward(&grad, InputGrad::Skip);
        let layout = net.layout();
        let last_bias = layout.last().unwrap();
        assert_eq!(last_bias.name, "fc3.bias");
        let g = &net.grads()[last_bias.offset..last_bias.offset + last_bias.numel()];
        assert!(g.iter().all(|&v| v == 0.0), "batch {b}: {g:?}");
        let first = &layout[0];
        assert!(net.grads()[first.offset..first.offset + first.numel()]
            .iter()
            .any(|&v| v != 0.0));
    }
}
