//! `mad bench nn`: the paper's three network workloads, timed the way
//! `shared/bench/pytorch_reference.py` times them, so the two print comparable lines.
//!
//! * embedding: 512 pairs, φ = 4 → 128 → 128 → 64 (SELU), L1 distance, the MAD loss,
//!   backward, AdamW (5e-4, wd 0.01);
//! * dynamics: ρ(z, a) with a z-branch 64 → 128 → 128, a one-hot action branch
//!   3 → 128 → 128, a head 256 → 128 → 64, MSE, backward, AdamW, batch 512;
//! * plan: encode the state and the goal, unroll N = 20 fixed action sequences × H = 5
//!   steps through ρ, sum the L1 distances to the goal, take the argmin. Both networks are
//!   frozen copies ([`FrozenMlp`], [`FrozenBranchNet`]): weights transposed for small
//!   batches, and the action branch (with its share of the head's first layer), which
//!   depends on the action alone, computed once per model rather than per decision.
//!
//! GFLOP/s use the PyTorch script's nominal FLOP counts (forward + backward ≈ 3× forward;
//! the plan count includes the action-branch work we skip), so the two sides' figures
//! compare directly.

use anyhow::Context;
use clap::Args;
use mad::embedding::loss::{mad_loss, Reduction};
use mad::embedding::Distance;
use mad::envs::Rng;
use mad::nn::loss;
use mad::nn::{
    split_even, Activation, Adam, AdamConfig, AdamKind, BranchNet, BranchNetConfig, DataParallel,
    FrozenBranchNet, FrozenMlp, Init, InputGrad, Matrix, Mlp, MlpConfig,
};
use rand::{Rng as _, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use std::path::PathBuf;
use std::time::Instant;

#[derive(Debug, Args)]
pub struct NnBenchArgs {
    /// Thread counts to measure, comma separated.
    #[arg(long, value_delimiter = ',', default_value = "1,2")]
    threads: Vec<usize>,
    /// Timed steps per workload (the median is reported).
    #[arg(long, default_value_t = 2000)]
    steps: usize,
    /// Untimed warm-up steps.
    #[arg(long, default_value_t = 200)]
    warmup: usize,
    /// State dimension for the embedding workload.
    #[arg(long, default_value_t = 4)]
    k: usize,
    /// Time only the plan decision (for profiling).
    #[arg(long)]
    plan_only: bool,
    /// Also run the PyTorch reference at each thread count and print speed-ups.
    #[arg(long)]
    pytorch: bool,
    /// The PyTorch side's script.
    #[arg(long, default_value = "../shared/bench/pytorch_reference.py")]
    pytorch_script: PathBuf,
}

impl NnBenchArgs {
    /// Settings for calling the PyTorch reference from another benchmark.
    pub fn for_reference(threads: usize, k: usize) -> Self {
        NnBenchArgs {
            threads: vec![threads],
            steps: 1000,
            warmup: 100,
            k,
            plan_only: false,
            pytorch: true,
            pytorch_script: PathBuf::from("../shared/bench/pytorch_reference.py"),
        }
    }
}

const B: usize = 512;
const N_SEQ: usize = 20;
const HORIZON: usize = 5;
const N_ACTIONS: usize = 3;
const Z: usize = 64;
const HIDDEN: usize = 128;

fn linear_flops(sizes: &[usize], rows: usize) -> f64 {
    2.0 * rows as f64 * sizes.windows(2).map(|w| (w[0] * w[1]) as f64).sum::<f64>()
}

fn dynamics_forward_flops(rows: usize) -> f64 {
    linear_flops(&[Z, HIDDEN, HIDDEN], rows)
        + linear_flops(&[N_ACTIONS, HIDDEN, HIDDEN], rows)
        + linear_flops(&[2 * HIDDEN, HIDDEN, Z], rows)
}

fn mlp(sizes: &[usize], out: Activation, prefix: &str) -> MlpConfig {
    MlpConfig {
        sizes: sizes.to_vec(),
        hidden_activation: Activation::Selu,
        output_activation: out,
        bias: true,
        init: Init::PytorchDefault,
        name_prefix: prefix.into(),
    }
}

fn dynamics_config() -> BranchNetConfig {
    BranchNetConfig {
        left: mlp(&[Z, HIDDEN, HIDDEN], Activation::Selu, "z_"),
        right: mlp(&[N_ACTIONS, HIDDEN, HIDDEN], Activation::Selu, "a_"),
        head: mlp(&[2 * HIDDEN, HIDDEN, Z], Activation::Identity, "out_"),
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

fn normal_matrix(rows: usize, cols: usize, rng: &mut Rng) -> Matrix<f32> {
    Matrix::from_vec(
        rows,
        cols,
        (0..rows * cols)
            .map(|_| StandardNormal.sample(rng))
            .collect(),
    )
}

fn one_hot(actions: &[usize]) -> Matrix<f32> {
    let mut m = Matrix::zeros(actions.len(), N_ACTIONS);
    for (r, &a) in actions.iter().enumerate() {
        m.row_mut(r)[a] = 1.0;
    }
    m
}

/// Median seconds of `step` over `steps` calls after `warmup` calls.
fn timed(mut step: impl FnMut(), warmup: usize, steps: usize) -> f64 {
    for _ in 0..warmup {
        step();
    }
    let mut times: Vec<f64> = (0..steps)
        .map(|_| {
            let t = Instant::now();
            step();
            t.elapsed().as_secs_f64()
        })
        .collect();
    times.sort_by(f64::total_cmp);
    times[times.len() / 2]
}

/// One Plan-Dist decision's buffers and networks.
struct Planner {
    phi: FrozenMlp<f32>,
    rho: FrozenBranchNet<f32>,
    endpoints: Matrix<f32>,
    z: Matrix<f32>,
    cost: Vec<f32>,
    sequences: Vec<Vec<usize>>,
}

impl Planner {
    fn decide(&mut self) -> usize {
        let zs = self.phi.forward(&self.endpoints);
        let (z0, zg) = (zs.row(0).to_owned(), zs.row(1).to_owned());
        let l1 = |a: &[f32], b: &[f32]| a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum::<f32>();
        for r in 0..N_SEQ {
            self.z.row_mut(r).copy_from_slice(&z0);
        }
        self.cost.fill(l1(&z0, &zg));
        for h in 0..HORIZON {
            let next = self.rho.forward(&self.z, &self.sequences[h]);
            for (r, c) in self.cost.iter_mut().enumerate() {
                *c += l1(next.row(r), &zg);
            }
            self.z.copy_from(next);
        }
        (1..N_SEQ).fold(0, |best, i| {
            if self.cost[i] < self.cost[best] {
                i
            } else {
                best
            }
        })
    }
}

/// Rows `range` of `m`.
fn rows_of(m: &Matrix<f32>, range: std::ops::Range<usize>) -> Matrix<f32> {
    let c = m.cols();
    Matrix::from_vec(
        range.len(),
        c,
        m.as_slice()[range.start * c..range.end * c].to_vec(),
    )
}

/// One worker's share of the embedding batch: pairs `i` in its block, laid out as
/// `[s_i; s′_i]` so the two halves of its block cancel in the last bias gradient.
struct PairWorker {
    x: Matrix<f32>,
    d: Vec<f32>,
    /// This block's share of the batch (the loss is a mean over the whole batch).
    scale: f32,
    dist: Vec<f32>,
    grad: Matrix<f32>,
}

impl PairWorker {
    fn new(s: &Matrix<f32>, d: &[f32], pairs: std::ops::Range<usize>, k: usize) -> Self {
        let n = pairs.len();
        let mut x = Matrix::zeros(2 * n, k);
        for (j, i) in pairs.clone().enumerate() {
            x.row_mut(j).copy_from_slice(s.row(i));
            x.row_mut(n + j).copy_from_slice(s.row(B + i));
        }
        PairWorker {
            x,
            d: d[pairs].to_vec(),
            scale: n as f32 / B as f32,
            dist: vec![0.0; n],
            grad: Matrix::zeros(0, 0),
        }
    }

    fn run(net: &mut Mlp<f32>, w: &mut PairWorker) -> f32 {
        let z = net.forward(&w.x);
        let v = mad_loss(
            z,
            &w.d,
            None,
            1.0,
            Distance::L1,
            Reduction::Mean,
            &mut w.dist,
            &mut w.grad,
        );
        let scale = w.scale;
        net.backward_with(InputGrad::Skip, |g| {
            for (o, &x) in g.as_mut_slice().iter_mut().zip(w.grad.as_slice()) {
                *o = x * scale;
            }
        });
        v.loss * scale
    }
}

/// One worker's rows of the dynamics batch.
struct DynamicsWorker {
    z: Matrix<f32>,
    a: Matrix<f32>,
    target: Matrix<f32>,
    scale: f32,
    grad: Matrix<f32>,
}

impl DynamicsWorker {
    fn run(net: &mut BranchNet<f32>, w: &mut DynamicsWorker) -> f32 {
        let pred = net.forward(&w.z, &w.a);
        let l = loss::mse(pred, &w.target, &mut w.grad);
        let scale = w.scale;
        w.grad.as_mut_slice().iter_mut().for_each(|g| *g *= scale);
        net.backward(&w.grad, InputGrad::Skip);
        l * scale
    }
}

/// (embedding, dynamics, plan) seconds per step with `threads` data-parallel workers.
fn measure(args: &NnBenchArgs, threads: usize) -> [f64; 3] {
    let mut rng = Rng::seed_from_u64(0);
    let sizes = [args.k, HIDDEN, HIDDEN, Z];

    let (warmup, steps) = if args.plan_only {
        (0, 1)
    } else {
        (args.warmup, args.steps)
    };

    // Embedding step: data-parallel over pair blocks, one worker per thread.
    let phi = Mlp::<f32>::new(&mlp(&sizes, Activation::Identity, ""), &mut rng);
    let mut phi = DataParallel::new(phi, threads);
    let mut opt = Adam::<f32>::new(adamw());
    let s = normal_matrix(2 * B, args.k, &mut rng);
    let d: Vec<f32> = (0..B).map(|_| rng.random_range(1..201) as f32).collect();
    let mut workers: Vec<PairWorker> = split_even(B, threads)
        .into_iter()
        .map(|pairs| PairWorker::new(&s, &d, pairs, args.k))
        .collect();
    let embedding = timed(
        || {
            phi.gradients(&mut workers, PairWorker::run);
            opt.step(&mut phi.master);
        },
        warmup,
        steps,
    );

    // Dynamics step, data-parallel over row blocks.
    let rho = BranchNet::<f32>::new(&dynamics_config(), &mut rng);
    let mut rho = DataParallel::new(rho, threads);
    let mut opt_r = Adam::<f32>::new(adamw());
    let z = normal_matrix(B, Z, &mut rng);
    let a = one_hot(
        &(0..B)
            .map(|_| rng.random_range(0..N_ACTIONS))
            .collect::<Vec<_>>(),
    );
    let z1 = normal_matrix(B, Z, &mut rng);
    let mut dyn_workers: Vec<DynamicsWorker> = split_even(B, threads)
        .into_iter()
        .map(|rows| DynamicsWorker {
            z: rows_of(&z, rows.clone()),
            a: rows_of(&a, rows.clone()),
            target: rows_of(&z1, rows.clone()),
            scale: rows.len() as f32 / B as f32,
            grad: Matrix::zeros(0, 0),
        })
        .collect();
    let dynamics = timed(
        || {
            rho.gradients(&mut dyn_workers, DynamicsWorker::run);
            opt_r.step(&mut rho.master);
        },
        warmup,
        steps,
    );
    let (phi, rho) = (phi.master, rho.master);

    // One Plan-Dist decision.
    let endpoints = normal_matrix(2, args.k, &mut rng);
    let mut planner = Planner {
        phi: phi.freeze(),
        rho: FrozenBranchNet::new(&rho, &one_hot(&[0, 1, 2])),
        endpoints,
        z: Matrix::zeros(N_SEQ, Z),
        cost: vec![0.0; N_SEQ],
        sequences: (0..HORIZON)
            .map(|_| (0..N_SEQ).map(|_| rng.random_range(0..N_ACTIONS)).collect())
            .collect(),
    };
    let plan = timed(
        || {
            std::hint::black_box(planner.decide());
        },
        args.warmup,
        args.steps,
    );
    [embedding, dynamics, plan]
}

/// The PyTorch script's three timings (seconds) at `threads`.
pub fn pytorch(args: &NnBenchArgs, threads: usize) -> anyhow::Result<[f64; 3]> {
    let out = std::process::Command::new("python3")
        .arg(&args.pytorch_script)
        .args([
            "--threads",
            &threads.to_string(),
            "--steps",
            &args.steps.to_string(),
            "--warmup",
            &args.warmup.to_string(),
            "--k",
            &args.k.to_string(),
        ])
        .output()
        .with_context(|| format!("running python3 {}", args.pytorch_script.display()))?;
    if !out.status.success() {
        anyhow::bail!(
            "{} failed (is torch installed? `pip install torch numpy`):\n{}",
            args.pytorch_script.display(),
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let ms = |name: &str| -> anyhow::Result<f64> {
        let line = text
            .lines()
            .find(|l| l.starts_with(name))
            .with_context(|| format!("no `{name}` line in the PyTorch output:\n{text}"))?;
        let value: f64 = line
            .split_whitespace()
            .nth(1)
            .and_then(|v| v.parse().ok())
            .with_context(|| format!("cannot parse `{line}`"))?;
        Ok(value / 1e3)
    };
    Ok([ms("embedding")?, ms("dynamics")?, ms("plan")?])
}

pub fn run(args: &NnBenchArgs) -> anyhow::Result<()> {
    if args.steps == 0 || args.threads.contains(&0) {
        anyhow::bail!("--steps and every --threads value must be at least 1");
    }
    // Each thread is a replica of the networks working on a share of the B-row batch.
    if let Some(t) = args.threads.iter().find(|&&t| t > B) {
        anyhow::bail!(
            "--threads {t}: the batch of {B} rows is split across the threads, so at most {B}"
        );
    }
    mad::limits::check_size("k", args.k, mad::limits::MAX_WIDTH)
        .map_err(|e| anyhow::anyhow!("invalid --k {}: {e}", args.k))?;
    // Each timed step keeps its time for the median.
    for (flag, n) in [("--steps", args.steps), ("--warmup", args.warmup.max(1))] {
        mad::limits::check_size(flag, n, mad::limits::MAX_EPISODES)
            .map_err(|e| anyhow::anyhow!("invalid {flag} {n}: {e}"))?;
    }
    let flops = [
        3.0 * linear_flops(&[args.k, HIDDEN, HIDDEN, Z], 2 * B),
        3.0 * dynamics_forward_flops(B),
        linear_flops(&[args.k, HIDDEN, HIDDEN, Z], 2)
            + HORIZON as f64 * dynamics_forward_flops(N_SEQ),
    ];
    let names = ["embedding", "dynamics", "plan"];
    println!(
        "mad bench nn: median of {} steps after {} warm-up (GFLOP/s on PyTorch's nominal counts)",
        args.steps, args.warmup
    );
    print!(
        "{:<10} {:>7} {:>12} {:>9}",
        "workload", "threads", "mad ms", "GFLOP/s"
    );
    if args.pytorch {
        print!(" {:>12} {:>9} {:>9}", "torch ms", "GFLOP/s", "speed-up");
    }
    println!();
    for &threads in &args.threads {
        // Products are single-threaded; the workers provide the parallelism.
        let ours = measure(args, threads);
        let theirs = if args.pytorch {
            Some(pytorch(args, threads)?)
        } else {
            None
        };
        for i in 0..3 {
            print!(
                "{:<10} {:>7} {:>12.4} {:>9.1}",
                names[i],
                threads,
                ours[i] * 1e3,
                flops[i] / ours[i] / 1e9
            );
            if let Some(t) = theirs {
                print!(
                    " {:>12.4} {:>9.1} {:>8.2}x",
                    t[i] * 1e3,
                    flops[i] / t[i] / 1e9,
                    t[i] / ours[i]
                );
            }
            println!();
        }
    }
    Ok(())
}
