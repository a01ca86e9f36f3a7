//! The embedding's training step as the paper runs it (φ 4 → 128 → 128 → 64, the MAD loss
//! with L1, AdamW): deterministic, and without heap allocation once warm. The engine's
//! parts are checked on their own in `crates/nn/tests/engine.rs`; this is the whole step.

use mad::embedding::loss::{mad_loss, Reduction};
use mad::embedding::Distance;
use mad::nn::{
    Activation, Adam, AdamConfig, AdamKind, Init, InputGrad, Matrix, Mlp, MlpConfig, Parameters,
    Rng,
};
use mad_testkit::alloc::{allocations, Counting};
use rand::{Rng as _, SeedableRng};

#[global_allocator]
static GLOBAL: Counting = Counting;

fn embedding_config() -> MlpConfig {
    MlpConfig {
        sizes: vec![4, 128, 128, 64],
        hidden_activation: Activation::Selu,
        output_activation: Activation::Identity,
        bias: true,
        init: Init::LecunNormal,
        name_prefix: String::new(),
    }
}

fn adamw() -> AdamConfig {
    AdamConfig {
        kind: AdamKind::AdamW,
        lr: 5e-4,
        betas: (0.9, 0.999),
        eps: 1e-8,
        weight_decay: 0.01,
        amsgrad: false,
    }
}

/// Everything one embedding training step needs (the paper's φ, the MAD loss, AdamW),
/// allocated once.
struct Step {
    net: Mlp<f32>,
    opt: Adam<f32>,
    x: Matrix<f32>,
    d: Vec<f32>,
    dist: Vec<f32>,
    grad: Matrix<f32>,
}

impl Step {
    fn new(seed: u64, batch: usize) -> Self {
        let mut rng = Rng::seed_from_u64(seed);
        let net = Mlp::new(&embedding_config(), &mut rng);
        let x = Matrix::from_vec(
            2 * batch,
            4,
            (0..2 * batch * 4)
                .map(|_| rng.random_range(-1.0f32..1.0))
                .collect(),
        );
        let d = (0..batch).map(|i| 1.0 + (i % 50) as f32).collect();
        Step {
            net,
            opt: Adam::new(adamw()),
            x,
            d,
            dist: vec![0.0; batch],
            grad: Matrix::zeros(0, 0),
        }
    }

    fn run(&mut self) -> f32 {
        let phi = self.net.forward(&self.x);
        let v = mad_loss(
            phi,
            &self.d,
            None,
            1.0,
            Distance::L1,
            Reduction::Mean,
            &mut self.dist,
            &mut self.grad,
        );
        self.net.zero_grad();
        self.net.backward(&self.grad, InputGrad::Skip);
        self.opt.step(&mut self.net);
        v.loss
    }
}

#[test]
fn a_steady_state_embedding_step_allocates_only_inside_gemm() {
    let mut step = Step::new(0, 512);
    for _ in 0..3 {
        step.run();
    }
    let x = step.x.clone();
    // The gemm crate allocates its packing buffer inside each product (at most 2 blocks per
    // call); every buffer of ours is allocated once. 3 products forward, 5 backward.
    let forward = allocations(|| {
        step.net.forward(&x);
    });
    assert!(forward <= 2 * 3, "forward: {forward} allocations");
    let phi = step.net.output().clone();
    let (d, dist, grad) = (&step.d, &mut step.dist, &mut step.grad);
    let n = allocations(|| {
        mad_loss(
            &phi,
            d,
            None,
            1.0,
            Distance::L1,
            Reduction::Mean,
            dist,
            grad,
        );
    });
    assert_eq!(n, 0, "MAD loss");
    let g = step.grad.clone();
    assert_eq!(allocations(|| step.net.zero_grad()), 0, "zero_grad");
    let backward = allocations(|| {
        step.net.backward(&g, InputGrad::Skip);
    });
    assert!(backward <= 2 * 5, "backward: {backward} allocations");
    assert_eq!(
        allocations(|| step.opt.step(&mut step.net)),
        0,
        "AdamW step"
    );
}

#[test]
fn embedding_training_is_deterministic() {
    let run = || {
        let mut step = Step::new(42, 512);
        let losses: Vec<f32> = (0..5).map(|_| step.run()).collect();
        (losses, step.net.params().to_vec())
    };
    let a = run();
    assert_eq!(a, run(), "same seed, same numbers");
    let other = Step::new(43, 512).net.params().to_vec();
    assert_ne!(a.1, other, "another seed initializes differently");
}
