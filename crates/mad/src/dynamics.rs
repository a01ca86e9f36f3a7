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
//! Metrics: training loss, and on held-out trajectories (a seeded 10 %) the one-step error
//! and the error after an open-loop rollout of [`DynamicsConfig::eval_horizon`] steps, both
//! as the mean squared error per latent dimension.

use crate::checkpoint;
use crate::data::{Actions, Dataset};
use crate::embedding::Embedding;
use crate::error::{MadError, Result};
use crate::nn::checkpoint::{load_weights, save_weights};
use crate::nn::loss::mse;
use crate::nn::{
    split_even, Activation, Adam, AdamConfig, AdamKind, BranchNet, BranchNetConfig, DataParallel,
    FrozenBranchNet, Init, InputGrad, Matrix, MlpConfig,
};
use crate::seed::{stream, Stream};
use mad_envs::Rng;
use rand::seq::SliceRandom;
use rand::{Rng as _, SeedableRng};
use serde::{Deserialize, Serialize};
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
    /// Steps (paper: 10 000).
    pub steps: usize,
    /// Fraction of trajectories held out for the prediction metrics.
    pub holdout_fraction: f64,
    /// Rollout length of the H-step metric.
    pub eval_horizon: usize,
    /// Checkpoint period in steps.
    pub checkpoint_every: usize,
    /// Metrics period in steps (divides `checkpoint_every`).
    pub log_every: usize,
    /// Worker threads (results are identical for the same count).
    pub threads: usize,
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
            steps: 10_000,
            holdout_fraction: 0.1,
            eval_horizon: 5,
            checkpoint_every: 1_000,
            log_every: 100,
            threads: 2,
        };
        match preset {
            DynamicsPreset::Paper => paper,
            DynamicsPreset::Quick => DynamicsConfig {
                batch_size: 256,
                steps: 1_000,
                checkpoint_every: 500,
                log_every: 50,
                ..paper
            },
        }
    }

    /// Check every setting, naming what is wrong.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(MadError::InvalidConfig(m));
        if [&self.z_hidden, &self.action_hidden, &self.head_hidden]
            .iter()
            .any(|h| h.is_empty() || h.contains(&0))
        {
            return bad("every branch needs at least one hidden layer of positive width".into());
        }
        if self.batch_size == 0 || self.steps == 0 || self.threads == 0 || self.eval_horizon == 0 {
            return bad("batch_size, steps, threads and eval_horizon must be at least 1".into());
        }
        if !(0.0..1.0).contains(&self.holdout_fraction) {
            return bad(format!(
                "holdout_fraction must lie in [0, 1), got {}",
                self.holdout_fraction
            ));
        }
        if self.log_every == 0
            || self.checkpoint_every == 0
            || self.checkpoint_every % self.log_every != 0
        {
            return bad(format!(
                "checkpoint_every ({}) must be a positive multiple of log_every ({})",
                self.checkpoint_every, self.log_every
            ));
        }
        if self.batch_size < self.threads {
            return bad(format!(
                "batch_size {} is smaller than threads {}",
                self.batch_size, self.threads
            ));
        }
        self.optimizer.validate().map_err(MadError::InvalidConfig)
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

/// File names of a dynamics directory.
pub const SPEC_FILE: &str = "dynamics.json";
/// The weights.
pub const WEIGHTS_FILE: &str = "weights.safetensors";
/// Metrics columns, defined once.
pub const METRICS_HEADER: &str = "step,train/loss,eval/one_step_mse,eval/h_step_mse";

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
        let spec: DynamicsSpec = crate::io::read_model_spec(dir, SPEC_FILE, "mad dynamics train")?;
        spec.network.validate().map_err(|e| MadError::BadFile {
            path: dir.join(SPEC_FILE),
            reason: e,
        })?;
        let mut net = BranchNet::<f32>::new(&spec.network, &mut Rng::seed_from_u64(0));
        load_weights(&dir.join(WEIGHTS_FILE), &mut net)?;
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
    /// Held-out one-step error.
    pub one_step_mse: f64,
    /// Held-out H-step error.
    pub h_step_mse: f64,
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

/// Train ρ on `dataset` with the frozen `embedding`, into `out_dir`.
#[allow(clippy::too_many_lines)]
pub fn train(
    dataset: &Dataset,
    embedding: &mut Embedding,
    config: &DynamicsConfig,
    seed: u64,
    out_dir: &Path,
    resume: bool,
    mut on_progress: impl FnMut(usize, f64),
) -> Result<DynamicsSummary> {
    config.validate()?;
    if embedding.spec.env_id != dataset.meta.env_id {
        return Err(MadError::InvalidConfig(format!(
            "the embedding was trained on {} data but the dataset is {}; use an embedding of the same env",
            embedding.spec.env_id, dataset.meta.env_id
        )));
    }
    let actions = match dataset.actions() {
        Actions::Discrete(a) => a,
        Actions::Continuous { .. } => {
            return Err(MadError::InvalidConfig(format!(
                "{} has continuous actions; the dynamics model takes discrete ones: collect with `mad collect --discretize 5`",
                dataset.meta.env_id
            )))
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
        return Err(MadError::InvalidConfig(
            "the dataset has no transitions to train on".into(),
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
    let mut rho = DataParallel::new(net, config.threads);
    let mut optimizer = Adam::<f32>::new(config.optimizer);
    crate::io::create_dir(out_dir)?;
    let metrics_path = out_dir.join("metrics.csv");
    let mut metrics = vec![METRICS_HEADER.to_string()];
    let mut start = 0;
    if resume {
        let state =
            checkpoint::resume(out_dir, &mut rho.master, &mut optimizer, seed, config)?.state;
        rng = state.rng;
        start = state.step;
        metrics = checkpoint::metrics_until(&metrics_path, METRICS_HEADER, start)?;
    }
    checkpoint::write_resolved_config(out_dir, seed, config)?;

    let blocks = split_even(config.batch_size, config.threads);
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
    let (mut last_loss, mut one_step, mut h_step) = (f64::NAN, f64::NAN, f64::NAN);
    let mut batch_rows = vec![0usize; config.batch_size];

    for step in start..config.steps {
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
        if done % config.log_every == 0 || done == config.steps {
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
            metrics.push(format!("{done},{last_loss},{one_step},{h_step}"));
            on_progress(done, last_loss);
        }
        if done % config.checkpoint_every == 0 && done < config.steps {
            checkpoint::write_metrics(&metrics_path, &metrics)?;
            let state = checkpoint::LoopState {
                step: done,
                rng: rng.clone(),
                seed,
                config: config.clone(),
            };
            checkpoint::save(out_dir, done, &rho.master, &optimizer, &[], &state)?;
        }
    }

    checkpoint::write_metrics(&metrics_path, &metrics)?;
    save_weights(&out_dir.join(WEIGHTS_FILE), &rho.master, None)?;
    crate::io::write_json(&out_dir.join(SPEC_FILE), &spec)?;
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
) -> (f64, f64) {
    if rows.is_empty() {
        return (f64::NAN, f64::NAN);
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
        return (one, f64::NAN);
    }
    let mut z = gather(&starts);
    for h in 0..horizon {
        let a: Vec<usize> = starts.iter().map(|&r| actions[r + h] as usize).collect();
        let next = model.step(&z, &a).clone();
        z = next;
    }
    (one, mse_rows(&z, &starts, horizon))
}
