//! The latent transition model ρ(φ(s), a) ≈ φ(s′) (Steccanella & Jonsson 2022, Sec.
//! "Learning Transition Models"), trained on the same trajectories with φ frozen.
//!
//! Architecture (the paper's appendix): a z-branch 128-128 over φ(s), an action branch
//! 128-128 over the one-hot action, and a joint head 128-128 → d over their concatenation,
//! SELU throughout. The output is either the next embedding itself (`direct`) or the step
//! taken in latent space, `z′ = z + f(z, a)` (`residual`, the default and the authors'
//! code): one action moves the state by at most one unit of MAD, so the displacement is
//! a small, well-scaled target, while the direct form must reproduce all of z through
//! the network. Loss: mean squared error; AdamW, lr 5e-4, batch 512, 10 000 steps.
//!
//! Metrics: training loss, and on held-out trajectories the one-step error and the error
//! after an open-loop rollout of [`DynamicsConfig::eval_horizon`] steps, both as the mean
//! squared error per latent dimension. The paper trains on all samples, so the `paper`
//! preset holds nothing out (and reports no held-out error); the `quick` preset holds out
//! a seeded 10 % of the trajectories (`docs/deviations.md`).

use crate::data::{Actions, Dataset};
use crate::embedding::Embedding;
use crate::error::{MadError, Result};
use crate::nn::loss::mse;
use crate::nn::{
    split_even, Activation, Adam, AdamConfig, AdamKind, BranchNet, BranchNetConfig, DataParallel,
    FrozenBranchNet, Init, InputGrad, Matrix, MlpConfig,
};
use crate::run::checkpoint::{self, take_rng, write_config, Checkpoint, LoopState};
use crate::run::{MetricsLog, MetricsRow, RunDir, Schedule};
use crate::seed::{stream, Stream};
use mad_envs::Rng;
use rand::seq::SliceRandom;
use rand::{Rng as _, SeedableRng};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// How ρ's output becomes the next embedding.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DynamicsOutput {
    /// z′ = f(z, a).
    Direct,
    /// z′ = z + f(z, a) (the default; see the module docs).
    Residual,
}

/// Named settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DynamicsPreset {
    /// The paper: 10 000 steps of 512 transitions.
    Paper,
    /// 1 000 steps of 256, for the demo and tests.
    Quick,
}

/// Everything that defines a dynamics run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DynamicsConfig {
    /// Hidden widths of the z-branch (appendix: 128, 128).
    pub z_hidden: Vec<usize>,
    /// Hidden widths of the action branch (appendix: 128, 128).
    pub action_hidden: Vec<usize>,
    /// Hidden widths of the joint head (appendix: 128, 128).
    pub head_hidden: Vec<usize>,
    /// Activation (appendix: SELU).
    pub activation: Activation,
    /// Direct or residual output.
    pub output: DynamicsOutput,
    /// Optimizer (paper: AdamW, lr 5e-4).
    pub optimizer: AdamConfig,
    /// Transitions per step (paper: 512).
    pub batch_size: usize,
    /// Fraction of trajectories held out for the prediction metrics (paper: 0, every
    /// sample is trained on).
    pub holdout_fraction: f64,
    /// Rollout length of the H-step metric.
    pub eval_horizon: usize,
    /// Steps (paper: 10 000), logging, checkpoints, threads.
    pub schedule: Schedule,
}

impl DynamicsConfig {
    /// The settings of `preset`.
    pub fn preset(preset: DynamicsPreset) -> Self {
        let paper = DynamicsConfig {
            z_hidden: vec![128, 128],
            action_hidden: vec![128, 128],
            head_hidden: vec![128, 128],
            activation: Activation::Selu,
            output: DynamicsOutput::Residual,
            optimizer: AdamConfig {
                kind: AdamKind::AdamW,
                lr: 5e-4,
                betas: (0.9, 0.999),
                eps: 1e-8,
                weight_decay: 0.01,
                amsgrad: false,
            },
            batch_size: 512,
            holdout_fraction: 0.0,
            eval_horizon: 5,
            schedule: Schedule {
                steps: 10_000,
                log_every: 100,
                checkpoint_every: Some(1_000),
                threads: 2,
            },
        };
        match preset {
            DynamicsPreset::Paper => paper,
            DynamicsPreset::Quick => DynamicsConfig {
                batch_size: 256,
                holdout_fraction: 0.1,
                schedule: Schedule {
                    steps: 1_000,
                    log_every: 50,
                    checkpoint_every: Some(500),
                    threads: 2,
                },
                ..paper
            },
        }
    }

    /// Check every setting, naming what is wrong.
    pub fn validate(&self) -> Result<()> {
        for (name, hidden) in [
            ("z_hidden", &self.z_hidden),
            ("action_hidden", &self.action_hidden),
            ("head_hidden", &self.head_hidden),
        ] {
            if hidden.is_empty() || hidden.contains(&0) {
                return Err(MadError::setting(
                    name,
                    format!(
                        "needs at least one hidden layer, all of positive width; got {hidden:?}"
                    ),
                ));
            }
        }
        if self.eval_horizon == 0 {
            return Err(MadError::setting("eval_horizon", "must be at least 1"));
        }
        if !(0.0..1.0).contains(&self.holdout_fraction) {
            return Err(MadError::setting(
                "holdout_fraction",
                format!("must lie in [0, 1), got {}", self.holdout_fraction),
            ));
        }
        self.schedule.validate()?;
        self.schedule
            .validate_batch("batch_size", self.batch_size)?;
        self.optimizer
            .validate()
            .map_err(|e| MadError::from_nn("optimizer", e))
    }

    /// The network for embeddings of width `d` and `n_actions` discrete actions.
    pub fn network(&self, d: usize, n_actions: usize) -> BranchNetConfig {
        let mlp = |sizes: Vec<usize>, out: Activation, prefix: &str| MlpConfig {
            sizes,
            hidden_activation: self.activation,
            output_activation: out,
            bias: true,
            init: Init::PytorchDefault,
            name_prefix: prefix.into(),
        };
        let chain = |first: usize, hidden: &[usize], last: Option<usize>| {
            let mut v = vec![first];
            v.extend(hidden);
            v.extend(last);
            v
        };
        let (zl, al) = (
            *self.z_hidden.last().expect("validated"),
            *self.action_hidden.last().expect("validated"),
        );
        BranchNetConfig {
            left: mlp(chain(d, &self.z_hidden, None), self.activation, "z_"),
            right: mlp(
                chain(n_actions, &self.action_hidden, None),
                self.activation,
                "a_",
            ),
            head: mlp(
                chain(zl + al, &self.head_hidden, Some(d)),
                Activation::Identity,
                "out_",
            ),
        }
    }
}

/// What a trained model needs to be used: `dynamics.json` beside its weights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DynamicsSpec {
    /// The env of the data.
    pub env_id: String,
    /// Embedding width.
    pub latent_dim: usize,
    /// Number of discrete actions.
    pub n_actions: usize,
    /// Bins per dimension when the env's Box actions were discretized.
    pub action_bins: Option<usize>,
    /// The network.
    pub network: BranchNetConfig,
    /// Direct or residual.
    pub output: DynamicsOutput,
}

impl DynamicsSpec {
    /// Check that the spec describes one usable network, naming the field that does not.
    pub fn validate(&self) -> std::result::Result<(), String> {
        self.network
            .validate()
            .map_err(|e| format!("network: {e}"))?;
        let (z_in, a_in) = (self.network.left.sizes[0], self.network.right.sizes[0]);
        let out = *self.network.head.sizes.last().expect("validated sizes");
        if z_in != self.latent_dim || out != self.latent_dim {
            return Err(format!(
                "latent_dim is {} but the network maps {z_in} to {out} dimensions",
                self.latent_dim
            ));
        }
        if a_in != self.n_actions || self.n_actions == 0 {
            return Err(format!(
                "n_actions is {} but the action branch takes {a_in} inputs",
                self.n_actions
            ));
        }
        if self.action_bins == Some(0) || self.action_bins == Some(1) {
            return Err("action_bins must be at least 2 (or null)".into());
        }
        Ok(())
    }
}

/// File names of a dynamics directory.
pub const SPEC_FILE: &str = "dynamics.json";
/// The weights.
pub const WEIGHTS_FILE: &str = "weights.safetensors";

/// One row of `metrics.csv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DynamicsMetrics {
    /// Steps done.
    pub step: usize,
    /// Mean training MSE over the logging interval.
    #[serde(rename = "train/loss")]
    pub loss: f64,
    /// Held-out one-step MSE per latent dimension (absent without a holdout).
    #[serde(rename = "eval/one_step_mse")]
    pub one_step_mse: Option<f64>,
    /// Held-out H-step MSE per latent dimension (absent without a holdout).
    #[serde(rename = "eval/h_step_mse")]
    pub h_step_mse: Option<f64>,
}

impl MetricsRow for DynamicsMetrics {
    fn step(&self) -> usize {
        self.step
    }
}

/// A trained latent dynamics model, frozen for planning.
#[derive(Debug, Clone)]
pub struct LatentDynamics {
    /// How it was built.
    pub spec: DynamicsSpec,
    net: FrozenBranchNet<f32>,
    out: Matrix<f32>,
}

fn one_hot(n: usize) -> Matrix<f32> {
    Matrix::from_vec(
        n,
        n,
        (0..n * n)
            .map(|i| if i % (n + 1) == 0 { 1.0 } else { 0.0 })
            .collect(),
    )
}

impl LatentDynamics {
    /// Freeze a trained network.
    pub fn new(spec: DynamicsSpec, net: &BranchNet<f32>) -> Self {
        let frozen = FrozenBranchNet::new(net, &one_hot(spec.n_actions));
        LatentDynamics {
            spec,
            net: frozen,
            out: Matrix::default(),
        }
    }

    /// Load a directory written by [`train`].
    pub fn load(dir: &Path) -> Result<Self> {
        let spec: DynamicsSpec = crate::io::read_model_spec(dir, SPEC_FILE, "dynamics")?;
        spec.validate()
            .map_err(|reason| MadError::bad_file(dir.join(SPEC_FILE), reason))?;
        let mut net = BranchNet::<f32>::new(&spec.network, &mut Rng::seed_from_u64(0));
        crate::io::load_weights(&dir.join(WEIGHTS_FILE), &mut net)?;
        Ok(LatentDynamics::new(spec, &net))
    }

    /// Next embeddings of `parents[parent_idx[r]]` under `actions[r]`, computing the
    /// action-independent part once per parent row.
    pub fn step_tree(
        &mut self,
        parents: &Matrix<f32>,
        parent_idx: &[usize],
        actions: &[usize],
    ) -> &Matrix<f32> {
        let f = self.net.forward_tree(parents, parent_idx, actions);
        self.out.copy_from(f);
        if self.spec.output == DynamicsOutput::Residual {
            for (r, &p) in parent_idx.iter().enumerate() {
                for (o, &z) in self.out.row_mut(r).iter_mut().zip(parents.row(p)) {
                    *o += z;
                }
            }
        }
        &self.out
    }

    /// Next embeddings for rows `z` under actions `actions` (one per row).
    pub fn step(&mut self, z: &Matrix<f32>, actions: &[usize]) -> &Matrix<f32> {
        let f = self.net.forward(z, actions);
        self.out.copy_from(f);
        if self.spec.output == DynamicsOutput::Residual {
            for (o, &zi) in self.out.as_mut_slice().iter_mut().zip(z.as_slice()) {
                *o += zi;
            }
        }
        &self.out
    }
}

/// What a finished run produced.
#[derive(Debug, Clone)]
pub struct DynamicsSummary {
    /// The trained model.
    pub model: LatentDynamics,
    /// Last logged training loss.
    pub final_loss: f64,
    /// Held-out one-step error (absent without a holdout).
    pub one_step_mse: Option<f64>,
    /// Held-out H-step error (absent without a holdout or long enough trajectories).
    pub h_step_mse: Option<f64>,
    /// Step resumed from.
    pub resumed_from: usize,
}

/// Transitions (row t → t + 1) of the given trajectories.
fn transitions(dataset: &Dataset, trajectories: &[usize]) -> Vec<usize> {
    trajectories
        .iter()
        .flat_map(|&k| {
            let rows = dataset.rows(k);
            rows.start..rows.end - 1
        })
        .collect()
}

struct Worker {
    z: Matrix<f32>,
    a: Matrix<f32>,
    target: Matrix<f32>,
    /// ρ's prediction (reused across steps).
    pred: Matrix<f32>,
    grad: Matrix<f32>,
    scale: f32,
}

/// Train ρ on `dataset` with the frozen `embedding`, into `run`.
#[allow(clippy::too_many_lines)]
pub fn train(
    dataset: &Dataset,
    embedding: &mut Embedding,
    config: &DynamicsConfig,
    seed: u64,
    run: RunDir,
    mut on_progress: impl FnMut(usize, f64),
) -> Result<DynamicsSummary> {
    config.validate()?;
    let schedule = config.schedule;
    if embedding.spec.env_id != dataset.meta.env_id {
        return Err(MadError::mismatch(
            "the embedding and the dataset",
            format!(
                "the embedding was trained on {} data but the dataset is {}; use an embedding of the same env",
                embedding.spec.env_id, dataset.meta.env_id
            ),
        ));
    }
    let actions = match dataset.actions() {
        Actions::Discrete(a) => a,
        Actions::Continuous { .. } => {
            return Err(MadError::input(
                format!("the {} dataset", dataset.meta.env_id),
                "has continuous actions; the dynamics model takes discrete ones (collect with discretized actions)",
            ))
        }
    };
    let n_actions = match dataset.meta.action_space {
        mad_envs::Space::Discrete { n } => n,
        _ => unreachable!("discrete actions come with a discrete space"),
    };

    // Encode every observation once: φ is frozen.
    let codes = embedding.encode(dataset.observations())?;
    let d = codes.cols();

    // Split trajectories: a seeded holdout for the prediction metrics.
    let mut split_rng = stream(seed, Stream::Eval);
    let mut order: Vec<usize> = (0..dataset.n_trajectories()).collect();
    order.shuffle(&mut split_rng);
    let n_hold = ((dataset.n_trajectories() as f64 * config.holdout_fraction).round() as usize)
        .min(dataset.n_trajectories().saturating_sub(1));
    let (held, trained) = order.split_at(n_hold);
    let train_rows = transitions(dataset, trained);
    let held_rows = transitions(dataset, held);
    if train_rows.is_empty() {
        return Err(MadError::input(
            "the dataset",
            "has no transitions to train on",
        ));
    }

    let spec = DynamicsSpec {
        env_id: dataset.meta.env_id.clone(),
        latent_dim: d,
        n_actions,
        action_bins: dataset.meta.action_bins,
        network: config.network(d, n_actions),
        output: config.output,
    };
    let mut rng = stream(seed, Stream::Buffer);
    let net = BranchNet::<f32>::new(&spec.network, &mut stream(seed, Stream::Init));
    let mut rho = DataParallel::new(net, schedule.threads);
    let mut optimizer = Adam::<f32>::new(config.optimizer);
    let out_dir = run.path();
    let metrics_path = out_dir.join("metrics.csv");
    let mut metrics = MetricsLog::<DynamicsMetrics>::new(&metrics_path);
    let mut start = 0;
    if run.resuming() {
        let (saved, mut state) = checkpoint::resume(out_dir, seed, config)?;
        saved.load_module("rho", &mut rho.master)?;
        saved.load_optimizer("rho", &mut optimizer, &rho.master)?;
        rng = take_rng(&mut state, saved.dir(), "buffer")?;
        start = state.step;
        metrics = MetricsLog::resume(&metrics_path, start)?;
    }
    write_config(out_dir, seed, config)?;

    let blocks = split_even(config.batch_size, schedule.threads);
    let mut workers: Vec<Worker> = blocks
        .iter()
        .map(|b| Worker {
            z: Matrix::zeros(b.len(), d),
            a: Matrix::zeros(b.len(), n_actions),
            target: Matrix::zeros(b.len(), d),
            pred: Matrix::default(),
            grad: Matrix::zeros(0, 0),
            scale: b.len() as f32 / config.batch_size as f32,
        })
        .collect();
    let residual = config.output == DynamicsOutput::Residual;
    let (mut interval_loss, mut interval_steps) = (0.0, 0usize);
    let (mut last_loss, mut one_step, mut h_step) = (f64::NAN, None, None);
    let mut batch_rows = vec![0usize; config.batch_size];

    for step in start..schedule.steps {
        // Sample transitions uniformly.
        for r in batch_rows.iter_mut() {
            *r = train_rows[rng.random_range(0..train_rows.len())];
        }
        for (wk, block) in workers.iter_mut().zip(&blocks) {
            wk.a.as_mut_slice().fill(0.0);
            for (j, b) in block.clone().enumerate() {
                let row = batch_rows[b];
                wk.z.row_mut(j).copy_from_slice(codes.row(row));
                wk.target.row_mut(j).copy_from_slice(codes.row(row + 1));
                wk.a.row_mut(j)[actions[row] as usize] = 1.0;
            }
        }

        // Learn: MSE(ρ(z, a), z′), gradients summed over workers, one AdamW step.
        let losses = rho.gradients(&mut workers, |net, wk| {
            wk.pred.copy_from(net.forward(&wk.z, &wk.a));
            if residual {
                for (p, &z) in wk.pred.as_mut_slice().iter_mut().zip(wk.z.as_slice()) {
                    *p += z;
                }
            }
            let l = mse(&wk.pred, &wk.target, &mut wk.grad);
            let scale = wk.scale;
            wk.grad.as_mut_slice().iter_mut().for_each(|g| *g *= scale);
            net.backward(&wk.grad, InputGrad::Skip);
            f64::from(l) * f64::from(scale)
        });
        optimizer.step(&mut rho.master);
        interval_loss += losses.iter().sum::<f64>();
        interval_steps += 1;

        // Log, with held-out prediction errors.
        let done = step + 1;
        if schedule.log_due(done) {
            last_loss = interval_loss / interval_steps as f64;
            (interval_loss, interval_steps) = (0.0, 0);
            let mut model = LatentDynamics::new(spec.clone(), &rho.master);
            (one_step, h_step) = held_out_errors(
                dataset,
                &codes,
                actions,
                &held_rows,
                &mut model,
                config.eval_horizon,
            );
            metrics.push(DynamicsMetrics {
                step: done,
                loss: last_loss,
                one_step_mse: one_step,
                h_step_mse: h_step,
            });
            on_progress(done, last_loss);
        }
        if schedule.checkpoint_due(done) {
            metrics.save()?;
            let state = LoopState {
                step: done,
                seed,
                config: config.clone(),
                rngs: BTreeMap::from([("buffer".to_string(), rng.clone())]),
            };
            Checkpoint::new()
                .module("rho", &rho.master)
                .optimizer("rho", &optimizer)
                .save(out_dir, done, &state)?;
        }
    }

    metrics.save()?;
    crate::io::save_weights(&out_dir.join(WEIGHTS_FILE), &rho.master)?;
    crate::io::write_json(&out_dir.join(SPEC_FILE), &spec)?;
    run.finish()?;
    Ok(DynamicsSummary {
        model: LatentDynamics::new(spec, &rho.master),
        final_loss: last_loss,
        one_step_mse: one_step,
        h_step_mse: h_step,
        resumed_from: start,
    })
}

/// Mean squared error per latent dimension of one-step predictions on `rows`, and of
/// `horizon`-step open-loop rollouts from the rows where the trajectory is long enough
/// (at most 2 000 of each, in a fixed order).
fn held_out_errors(
    dataset: &Dataset,
    codes: &Matrix<f32>,
    actions: &[i64],
    rows: &[usize],
    model: &mut LatentDynamics,
    horizon: usize,
) -> (Option<f64>, Option<f64>) {
    if rows.is_empty() {
        return (None, None);
    }
    let d = codes.cols();
    let take: Vec<usize> = rows
        .iter()
        .step_by(rows.len().div_ceil(2000))
        .copied()
        .collect();
    let gather = |rs: &[usize]| {
        let mut m = Matrix::zeros(rs.len(), d);
        for (j, &r) in rs.iter().enumerate() {
            m.row_mut(j).copy_from_slice(codes.row(r));
        }
        m
    };
    let mse_rows = |pred: &Matrix<f32>, rs: &[usize], offset: usize| -> f64 {
        let mut s = 0.0;
        for (j, &r) in rs.iter().enumerate() {
            for (p, t) in pred.row(j).iter().zip(codes.row(r + offset)) {
                s += f64::from(p - t).powi(2);
            }
        }
        s / (rs.len() * d) as f64
    };
    let a: Vec<usize> = take.iter().map(|&r| actions[r] as usize).collect();
    let one = mse_rows(model.step(&gather(&take), &a), &take, 1);
    // Rows whose trajectory has `horizon` more transitions.
    let end_of = |r: usize| {
        let k = dataset.ends().partition_point(|&e| e <= r);
        dataset.ends()[k] - 1
    };
    let starts: Vec<usize> = take
        .iter()
        .copied()
        .filter(|&r| r + horizon <= end_of(r))
        .collect();
    if starts.is_empty() {
        return (Some(one), None);
    }
    let mut z = gather(&starts);
    for h in 0..horizon {
        let a: Vec<usize> = starts.iter().map(|&r| actions[r + h] as usize).collect();
        let next = model.step(&z, &a).clone();
        z = next;
    }
    (Some(one), Some(mse_rows(&z, &starts, horizon)))
}
