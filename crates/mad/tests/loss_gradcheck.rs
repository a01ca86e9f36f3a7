//! Finite-difference checks (f64, central differences) of the MAD loss's gradient over a
//! pair batch, for every distance head, with and without importance weights, under both
//! reductions; the MAD authors' d_simple head alone, coordinate by coordinate; and the
//! exact zero it must leave in the embedding's last bias.

use mad::embedding::loss::{mad_loss, Reduction};
use mad::embedding::Distance;
use mad::nn::{Activation, Init, InputGrad, Matrix, Mlp, MlpConfig, Parameters, Rng};
use mad_testkit::gradcheck::{check_loss, random_matrix};
use rand::{Rng as _, SeedableRng};

#[test]
fn mad_loss_gradients() {
    let mut rng = Rng::seed_from_u64(11);
    let phi = random_matrix(8, 3, &mut rng);
    let d = [1.0, 2.0, 3.0, 0.5];
    let w = [0.3, 1.0, 0.7, 0.9];
    for distance in [
        Distance::L1,
        Distance::L2,
        Distance::Lp { p: 3.0 },
        Distance::Iqe {
            component: 3,
            alpha: 0.3,
        },
        Distance::Mrn { asymmetric_dim: 1 },
        Distance::Simple { alpha: 0.7 },
    ] {
        for weights in [None, Some(&w[..])] {
            for reduction in [Reduction::Mean, Reduction::Sum] {
                check_loss(&format!("mad {distance:?} {reduction:?}"), &phi, |x, g| {
                    let mut dist = vec![0.0; 4];
                    mad_loss(x, &d, weights, 1.0, distance, reduction, &mut dist, g).loss
                });
            }
        }
    }
}

#[test]
fn last_bias_of_a_pair_batch_gets_an_exactly_zero_gradient() {
    // Regression: summing the bias gradient row by row left an f32 residue of ~1e-9 in
    // the embedding's last bias, which Adam turns into a step of size ~lr. (The engine's
    // half of this check, with antisymmetric gradients of its own, is in
    // `crates/nn/tests/gradcheck.rs`.)
    let mut rng = Rng::seed_from_u64(5);
    let mut net = Mlp::<f32>::new(
        &MlpConfig {
            sizes: vec![4, 16, 16, 8],
            hidden_activation: Activation::Selu,
            output_activation: Activation::Identity,
            bias: true,
            init: Init::PytorchDefault,
            name_prefix: String::new(),
        },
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
        let d: Vec<f32> = (0..b).map(|i| 1.0 + i as f32).collect();
        let phi = net.forward(&x).clone();
        let (mut dist, mut grad) = (vec![0.0; b], Matrix::zeros(0, 0));
        mad_loss(
            &phi,
            &d,
            None,
            1.0,
            Distance::L1,
            Reduction::Mean,
            &mut dist,
            &mut grad,
        );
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

#[test]
fn qrl_loss_gradients() {
    use mad::embedding::objective::qrl::{qrl_loss, QrlConfig};
    let mut rng = Rng::seed_from_u64(12);
    // A small offset keeps the push's sigmoid away from saturation, so both terms and
    // both kinds of row (the transition's end and the random pair's goal) carry gradient.
    let config = QrlConfig {
        push_offset: 3.0,
        push_beta: 0.7,
        ..QrlConfig::default()
    };
    for b in [1usize, 2, 5] {
        // Spread out, so that every head sees transitions longer than 1.
        let mut phi = random_matrix(2 * b, 3, &mut rng);
        phi.as_mut_slice().iter_mut().for_each(|v| *v *= 3.0);
        for distance in [
            Distance::L1,
            Distance::L2,
            Distance::Iqe {
                component: 3,
                alpha: 0.3,
            },
            Distance::Mrn { asymmetric_dim: 1 },
            Distance::Simple { alpha: 0.9 },
        ] {
            let mut dist = vec![0.0; b];
            let mut g = Matrix::zeros(0, 0);
            let v = qrl_loss(&phi, distance, 0.8, &config, &mut dist, &mut g);
            assert!(
                v.constraint > 0.0,
                "batch {b}: no transition violates d̂ ≤ 1"
            );
            check_loss(&format!("qrl {distance:?} batch {b}"), &phi, |x, g| {
                let mut dist = vec![0.0; b];
                qrl_loss(x, distance, 0.8, &config, &mut dist, g).loss
            });
        }
    }
}

#[test]
fn simple_head_gradients_match_finite_differences() {
    // d̂(x → y) = α max_j relu(x_j − y_j) + (1 − α) mean_j relu(x_j − y_j), summed over
    // pairs with weights, so that every coordinate of both codes is checked.
    let mut rng = Rng::seed_from_u64(13);
    for (n, k) in [(1usize, 1usize), (3, 4), (6, 16)] {
        let phi = random_matrix(2 * n, k, &mut rng);
        let weights: Vec<f64> = (0..n).map(|i| 0.5 + i as f64).collect();
        for alpha in [0.0, 0.9, 1.0] {
            let distance = Distance::Simple { alpha };
            assert!(!distance.is_symmetric());
            check_loss(&format!("simple α {alpha} n {n} k {k}"), &phi, |x, g| {
                g.reshape(x.rows(), x.cols());
                g.as_mut_slice().fill(0.0);
                let mut total = 0.0;
                for (i, &w) in weights.iter().enumerate() {
                    let (from, to) = (x.row(i).to_vec(), x.row(n + i).to_vec());
                    let d = distance.forward(&from, &to);
                    total += w * d;
                    let (top, bottom) = g.as_mut_slice().split_at_mut(n * k);
                    distance.backward(
                        &from,
                        &to,
                        d,
                        w,
                        &mut top[i * k..(i + 1) * k],
                        &mut bottom[i * k..(i + 1) * k],
                    );
                }
                total
            });
        }
    }
}
