//! Engine properties: safetensors round trips and errors, determinism, thread-count
//! independence, and no heap allocation in a steady-state training step.
// A counting global allocator needs `unsafe impl GlobalAlloc`; it only forwards to System.
#![allow(unsafe_code)]

use mad::envs::Rng;
use mad::nn::checkpoint::{load_weights, save_weights};
use mad::nn::loss::{self, PairDistance, Reduction};
use mad::nn::{
    set_num_threads, Activation, Adam, AdamConfig, AdamKind, BranchNet, BranchNetConfig, Init,
    InputGrad, Matrix, Mlp, MlpConfig, Parameters,
};
use rand::{Rng as _, SeedableRng};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);
thread_local! {
    /// Count only on the test's own thread (other tests run concurrently).
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}

fn counting() -> bool {
    COUNTING.try_with(Cell::get).unwrap_or(false)
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if counting() {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if counting() {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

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

/// Everything one embedding training step needs, allocated once.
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
        let v = loss::mad_loss(
            phi,
            &self.d,
            None,
            1.0,
            PairDistance::L1,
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

/// Heap allocations made by `f` on this thread.
fn allocations(f: impl FnOnce()) -> usize {
    ALLOCS.store(0, Ordering::Relaxed);
    COUNTING.with(|c| c.set(true));
    f();
    COUNTING.with(|c| c.set(false));
    ALLOCS.load(Ordering::Relaxed)
}

#[test]
fn a_steady_state_training_step_allocates_only_inside_gemm() {
    set_num_threads(1);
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
        loss::mad_loss(
            &phi,
            d,
            None,
            1.0,
            PairDistance::L1,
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
fn training_is_deterministic_and_independent_of_the_thread_count() {
    let run = |threads: usize| {
        set_num_threads(threads);
        let mut step = Step::new(42, 512);
        let losses: Vec<f32> = (0..5).map(|_| step.run()).collect();
        set_num_threads(1);
        (losses, step.net.params().to_vec())
    };
    let a = run(1);
    let b = run(1);
    let c = run(2);
    assert_eq!(a, b, "same seed, same thread count");
    assert_eq!(a, c, "1 vs 2 threads");
    let other = Step::new(43, 512).net.params().to_vec();
    assert_ne!(a.1, other, "another seed initializes differently");
}

fn tmp(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("mad-nn-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

#[test]
fn safetensors_round_trip_with_pytorch_names() {
    let mut rng = Rng::seed_from_u64(1);
    let net = Mlp::<f32>::new(&embedding_config(), &mut rng);
    let path = tmp("phi.safetensors");
    save_weights(&path, &net, None).unwrap();
    let mut other = Mlp::<f32>::new(&embedding_config(), &mut Rng::seed_from_u64(2));
    assert_ne!(other.params(), net.params());
    load_weights(&path, &mut other).unwrap();
    assert_eq!(other.params(), net.params());
    let bytes = std::fs::read(&path).unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let mut names = st.names();
    names.sort();
    assert_eq!(
        names,
        [
            "fc1.bias",
            "fc1.weight",
            "fc2.bias",
            "fc2.weight",
            "fc3.bias",
            "fc3.weight"
        ]
    );
    assert_eq!(
        st.tensor("fc1.weight").unwrap().shape(),
        &[128, 4],
        "PyTorch layout [out, in]"
    );

    let cfg = BranchNetConfig {
        left: MlpConfig {
            sizes: vec![64, 128, 128],
            output_activation: Activation::Selu,
            name_prefix: "z_".into(),
            ..embedding_config()
        },
        right: MlpConfig {
            sizes: vec![3, 128, 128],
            output_activation: Activation::Selu,
            name_prefix: "a_".into(),
            ..embedding_config()
        },
        head: MlpConfig {
            sizes: vec![256, 128, 64],
            name_prefix: "out_".into(),
            ..embedding_config()
        },
    };
    let dynamics = BranchNet::<f32>::new(&cfg, &mut rng);
    let path = tmp("rho.safetensors");
    save_weights(&path, &dynamics, None).unwrap();
    let mut loaded = BranchNet::<f32>::new(&cfg, &mut Rng::seed_from_u64(9));
    load_weights(&path, &mut loaded).unwrap();
    assert_eq!(loaded.param_buffers(), dynamics.param_buffers());
}

#[test]
fn loading_mismatched_or_corrupt_weights_is_a_clear_error() {
    let mut rng = Rng::seed_from_u64(1);
    let net = Mlp::<f32>::new(&embedding_config(), &mut rng);
    let path = tmp("mismatch.safetensors");
    save_weights(&path, &net, None).unwrap();
    let wider = MlpConfig {
        sizes: vec![4, 64, 128, 64],
        ..embedding_config()
    };
    let err = load_weights(&path, &mut Mlp::<f32>::new(&wider, &mut rng))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("`fc1.weight` has shape [128, 4], expected [64, 4]"),
        "{err}"
    );
    let no_bias = MlpConfig {
        bias: false,
        ..embedding_config()
    };
    let err = load_weights(&path, &mut Mlp::<f32>::new(&no_bias, &mut rng))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("holds 6 tensors but the network has 3"),
        "{err}"
    );
    let err = load_weights(&path, &mut Mlp::<f64>::new(&embedding_config(), &mut rng))
        .unwrap_err()
        .to_string();
    assert!(err.contains("is F32, expected F64"), "{err}");
    let garbage = tmp("garbage.safetensors");
    std::fs::write(&garbage, b"not a tensor file").unwrap();
    let err = load_weights(
        &garbage,
        &mut Mlp::<f32>::new(&embedding_config(), &mut rng),
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("not a safetensors file") && err.contains("garbage.safetensors"),
        "{err}"
    );
    let err = load_weights(
        &tmp("absent.safetensors"),
        &mut Mlp::<f32>::new(&embedding_config(), &mut rng),
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("reading") && err.contains("absent.safetensors"),
        "{err}"
    );
}

#[test]
fn data_parallel_gradients_match_the_serial_ones() {
    use mad::nn::{split_even, DataParallel};
    let mut rng = Rng::seed_from_u64(7);
    let net = Mlp::<f64>::new(
        &MlpConfig {
            sizes: vec![4, 32, 32, 8],
            ..embedding_config()
        },
        &mut rng,
    );
    let batch = 40;
    let x: Vec<f64> = (0..batch * 4)
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    let r: Vec<f64> = (0..batch * 8)
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    // Loss = Σ r ⊙ net(x); each worker takes a block of rows.
    let run = |workers: usize| {
        let mut dp = DataParallel::new(net.clone(), workers);
        let mut blocks: Vec<(Matrix<f64>, Matrix<f64>)> = split_even(batch, workers)
            .into_iter()
            .map(|rows| {
                (
                    Matrix::from_vec(rows.len(), 4, x[rows.start * 4..rows.end * 4].to_vec()),
                    Matrix::from_vec(rows.len(), 8, r[rows.start * 8..rows.end * 8].to_vec()),
                )
            })
            .collect();
        let parts = dp.gradients(&mut blocks, |net, (xb, rb)| {
            let y = net.forward(xb);
            let v: f64 = y
                .as_slice()
                .iter()
                .zip(rb.as_slice())
                .map(|(a, b)| a * b)
                .sum();
            net.backward(rb, InputGrad::Skip);
            v
        });
        (parts.iter().sum::<f64>(), dp.master.grads().to_vec())
    };
    let (v1, g1) = run(1);
    for workers in [2, 3] {
        let (v, g) = run(workers);
        assert!(
            (v - v1).abs() < 1e-12,
            "{workers} workers: loss {v} vs {v1}"
        );
        for (a, b) in g.iter().zip(&g1) {
            assert!(
                (a - b).abs() < 1e-12,
                "{workers} workers: gradient {a} vs {b}"
            );
        }
        assert_eq!(run(workers).1, g, "{workers} workers: deterministic");
    }
}
