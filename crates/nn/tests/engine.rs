//! Engine properties: safetensors round trips and errors, determinism, data-parallel
//! gradients, and no heap allocation in a steady-state training step.

use mad_nn::loss;
use mad_nn::tensor_file::{
    load_weights_from_bytes, tensors_from_bytes, tensors_to_bytes, weights_to_bytes, Tensor,
    TensorRef,
};
use mad_nn::{
    split_even, Activation, Adam, AdamConfig, AdamKind, BranchNet, BranchNetConfig, DataParallel,
    Init, InputGrad, Matrix, Mlp, MlpConfig, Parameters, Rng,
};
use mad_testkit::alloc::{allocations, Counting};
use rand::{Rng as _, SeedableRng};
use std::collections::HashMap;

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

/// Everything one training step of the paper-sized embedding network needs, allocated
/// once. The loss is a plain regression (MSE to fixed targets): the MAD loss is `mad`'s,
/// and its own step is checked there (`crates/mad/tests/embedding_step.rs`).
struct Step {
    net: Mlp<f32>,
    opt: Adam<f32>,
    x: Matrix<f32>,
    target: Matrix<f32>,
    grad: Matrix<f32>,
}

impl Step {
    fn new(seed: u64, batch: usize) -> Self {
        let mut rng = Rng::seed_from_u64(seed);
        let net = Mlp::new(&embedding_config(), &mut rng);
        let mut random = |rows: usize, cols: usize| {
            Matrix::from_vec(
                rows,
                cols,
                (0..rows * cols)
                    .map(|_| rng.random_range(-1.0f32..1.0))
                    .collect(),
            )
        };
        let x = random(batch, 4);
        let target = random(batch, 64);
        Step {
            net,
            opt: Adam::new(adamw()),
            x,
            target,
            grad: Matrix::zeros(0, 0),
        }
    }

    fn run(&mut self) -> f32 {
        let y = self.net.forward(&self.x);
        let v = loss::mse(y, &self.target, &mut self.grad);
        self.net.zero_grad();
        self.net.backward(&self.grad, InputGrad::Skip);
        self.opt.step(&mut self.net);
        v
    }
}

#[test]
fn a_steady_state_training_step_allocates_only_inside_gemm() {
    let mut step = Step::new(0, 1024);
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
    let y = step.net.output().clone();
    let (target, grad) = (&step.target, &mut step.grad);
    assert_eq!(
        allocations(|| {
            loss::mse(&y, target, grad);
        }),
        0,
        "MSE loss"
    );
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
fn training_is_deterministic() {
    let run = || {
        let mut step = Step::new(42, 1024);
        let losses: Vec<f32> = (0..5).map(|_| step.run()).collect();
        (losses, step.net.params().to_vec())
    };
    let a = run();
    assert_eq!(a, run(), "same seed, same numbers");
    let other = Step::new(43, 1024).net.params().to_vec();
    assert_ne!(a.1, other, "another seed initializes differently");
}

#[test]
fn safetensors_round_trip_with_pytorch_names() {
    let mut rng = Rng::seed_from_u64(1);
    let net = Mlp::<f32>::new(&embedding_config(), &mut rng);
    let metadata = HashMap::from([("format".to_string(), "pt".to_string())]);
    let bytes = weights_to_bytes(&net, Some(metadata.clone())).unwrap();
    let mut other = Mlp::<f32>::new(&embedding_config(), &mut Rng::seed_from_u64(2));
    assert_ne!(other.params(), net.params());
    load_weights_from_bytes(&bytes, &mut other).unwrap();
    assert_eq!(other.params(), net.params());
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
    let (_, header) = safetensors::SafeTensors::read_metadata(&bytes).unwrap();
    assert_eq!(header.metadata().as_ref(), Some(&metadata));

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
    let bytes = weights_to_bytes(&dynamics, None).unwrap();
    let mut loaded = BranchNet::<f32>::new(&cfg, &mut Rng::seed_from_u64(9));
    load_weights_from_bytes(&bytes, &mut loaded).unwrap();
    assert_eq!(loaded.param_buffers(), dynamics.param_buffers());
}

#[test]
fn loading_mismatched_or_corrupt_weights_is_a_clear_error() {
    // (The file-level wrappers, whose errors also name the file, are `mad::io`'s:
    // `crates/mad/tests/weights_io.rs`.)
    let mut rng = Rng::seed_from_u64(1);
    let net = Mlp::<f32>::new(&embedding_config(), &mut rng);
    let bytes = weights_to_bytes(&net, None).unwrap();
    let wider = MlpConfig {
        sizes: vec![4, 64, 128, 64],
        ..embedding_config()
    };
    let err = load_weights_from_bytes(&bytes, &mut Mlp::<f32>::new(&wider, &mut rng))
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
    let err = load_weights_from_bytes(&bytes, &mut Mlp::<f32>::new(&no_bias, &mut rng))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("holds 6 tensors but the network has 3"),
        "{err}"
    );
    let err = load_weights_from_bytes(&bytes, &mut Mlp::<f64>::new(&embedding_config(), &mut rng))
        .unwrap_err()
        .to_string();
    assert!(err.contains("is F32, expected F64"), "{err}");
    let err = load_weights_from_bytes(
        b"not a tensor file",
        &mut Mlp::<f32>::new(&embedding_config(), &mut rng),
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("not a safetensors file"), "{err}");
    let mut poisoned = net.clone();
    poisoned.params_mut()[3] = f32::NAN;
    let err = load_weights_from_bytes(
        &weights_to_bytes(&poisoned, None).unwrap(),
        &mut Mlp::<f32>::new(&embedding_config(), &mut rng),
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("`fc1.weight` element 3 is not finite"),
        "{err}"
    );
}

#[test]
fn named_tensors_round_trip_in_every_dtype() {
    let (f, d, i, u) = (
        [1.5f32, -0.0, f32::MAX],
        [0.1f64, 1e300],
        [-3i64, 7, i64::MAX],
        [0u8, 1, 255],
    );
    let metadata = HashMap::from([("step".to_string(), "200".to_string())]);
    let bytes = tensors_to_bytes(
        &[
            ("priorities".into(), TensorRef::F32(&f)),
            ("totals".into(), TensorRef::F64(&d)),
            ("actions".into(), TensorRef::I64(&i)),
            ("flags".into(), TensorRef::U8(&u)),
            ("empty".into(), TensorRef::F32(&[])),
        ],
        metadata.clone(),
    )
    .unwrap();
    let back = tensors_from_bytes(&bytes).unwrap();
    assert_eq!(back.metadata, metadata);
    assert_eq!(back.tensors.len(), 5);
    assert_eq!(back.tensors["priorities"], Tensor::F32(f.to_vec()));
    assert_eq!(back.tensors["totals"], Tensor::F64(d.to_vec()));
    assert_eq!(back.tensors["actions"], Tensor::I64(i.to_vec()));
    assert_eq!(back.tensors["flags"], Tensor::U8(u.to_vec()));
    assert!(back.tensors["empty"].is_empty());
    let err = tensors_from_bytes(&bytes[..bytes.len() / 2])
        .unwrap_err()
        .to_string();
    assert!(err.contains("not a safetensors file"), "{err}");
}

#[test]
fn data_parallel_gradients_match_the_serial_ones() {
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

#[test]
fn no_tensors_and_no_metadata_round_trip() {
    // Regression: with no tensors and an empty metadata map, safetensors 0.8 writes the
    // header `{},"__metadata__":{}}` (the map's declared length counts neither), which no
    // reader accepts; a checkpoint without buffers (the dynamics trainer's) could not be
    // resumed.
    for metadata in [
        HashMap::new(),
        HashMap::from([("step".to_string(), "1".to_string())]),
    ] {
        let bytes = tensors_to_bytes(&[], metadata.clone()).unwrap();
        let back =
            tensors_from_bytes(&bytes).unwrap_or_else(|e| panic!("metadata {metadata:?}: {e}"));
        assert!(back.tensors.is_empty());
        assert_eq!(back.metadata, metadata);
    }
}

/// Sample standard deviation and largest magnitude of a tensor.
fn spread(xs: &[f32]) -> (f64, f64) {
    let n = xs.len() as f64;
    let mean = xs.iter().map(|&x| f64::from(x)).sum::<f64>() / n;
    let var = xs
        .iter()
        .map(|&x| (f64::from(x) - mean).powi(2))
        .sum::<f64>()
        / n;
    let max = xs.iter().map(|x| f64::from(x.abs())).fold(0.0, f64::max);
    (var.sqrt(), max)
}

#[test]
fn the_authors_init_gives_hidden_weights_the_selu_gain_and_the_output_layer_the_linear_one() {
    // 128-128-128-64 with biases, as the authors' ρ branches are built; their φ has none.
    let config = MlpConfig {
        sizes: vec![128, 128, 128, 64],
        init: Init::KaimingSeluLinearOutput,
        ..embedding_config()
    };
    let net = Mlp::<f32>::new(&config, &mut Rng::seed_from_u64(3));
    let params = net.params();
    let by_name: HashMap<String, &[f32]> = net
        .layout()
        .into_iter()
        .map(|l| (l.name.clone(), &params[l.offset..l.offset + l.numel()]))
        .collect();
    let std_of = |name: &str| spread(by_name[name]).0 * 128f64.sqrt();
    // kaiming_normal_(selu): std = (3/4)/√fan_in; (linear): 1/√fan_in. 16 384 samples
    // per hidden weight put the sample std within ~1% of its value.
    for hidden in ["fc1.weight", "fc2.weight"] {
        let s = std_of(hidden);
        assert!(
            (s - 0.75).abs() < 0.02,
            "{hidden}: std·√fan_in = {s}, want 0.75"
        );
    }
    let s = std_of("fc3.weight");
    assert!(
        (s - 1.0).abs() < 0.03,
        "fc3.weight: std·√fan_in = {s}, want 1"
    );
    // Biases keep nn.Linear's default: U(−1/√fan_in, 1/√fan_in), std bound/√3.
    for bias in ["fc1.bias", "fc2.bias", "fc3.bias"] {
        let (s, max) = spread(by_name[bias]);
        let bound = 1.0 / 128f64.sqrt();
        assert!(max <= bound, "{bias}: |b| = {max} exceeds {bound}");
        assert!(
            (s / (bound / 3f64.sqrt()) - 1.0).abs() < 0.25,
            "{bias}: std {s}, want about {}",
            bound / 3f64.sqrt()
        );
    }
}
