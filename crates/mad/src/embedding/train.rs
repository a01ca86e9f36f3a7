//! Training φ: the paper's loop, top to bottom, with checkpoints and exact resume.
//!
//! Each step draws a batch of pairs by prioritized replay, computes
//! `L = Σ w (d̂ − d)²/d² + c Σ max(0, d̂ − d)²/d²` (eq. relaxed_pf, IS weights on the first
//! term, reduced by the batch mean unless configured otherwise), takes one AdamW step, and
//! refreshes the sampled pairs' priorities from their upper-bound violations.
//!
//! Checkpoints ([`crate::run::checkpoint`]) hold φ (`phi`), its optimizer, the replay
//! priorities, the sampling RNG and the step, so a resumed run ends with bit-identical
//! weights to an uninterrupted one of the same seed and thread count.

use super::loss::{mad_loss, upper_bound_violation, Reduction};
use super::{normalize, Embedding, EmbeddingConfig, EmbeddingSpec, InputNormalization};
use crate::data::pair_sampler::{PairBatch, PairSampler};
use crate::data::pairs::PairIndex;
use crate::data::Dataset;
use crate::error::{MadError, Result};
use crate::nn::tensor_file::TensorRef;
use crate::nn::{split_even, Adam, DataParallel, InputGrad, Matrix, Mlp};
use crate::run::checkpoint::{self, take_rng, write_config, Checkpoint, LoopState};
use crate::run::{MetricsLog, MetricsRow, RunDir};
use crate::seed::{stream, Stream};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// One row of `metrics.csv`: means over the logging interval.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EmbeddingMetrics {
    /// Steps done.
    pub step: usize,
    /// objective + penalty.
    #[serde(rename = "train/loss")]
    pub loss: f64,
    /// The first term of eq. (relaxed_pf).
    #[serde(rename = "train/objective")]
    pub objective: f64,
    /// The upper-bound penalty.
    #[serde(rename = "train/penalty")]
    pub penalty: f64,
    /// Fraction of sampled pairs with d̂ > d.
    #[serde(rename = "train/violation_rate")]
    pub violation_rate: f64,
    /// Mean replay priority over all pairs.
    #[serde(rename = "train/mean_priority")]
    pub mean_priority: f64,
}

impl MetricsRow for EmbeddingMetrics {
    fn step(&self) -> usize {
        self.step
    }
}

/// What the loop reports to its caller (for a progress bar).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    /// Steps done.
    pub step: usize,
    /// Of how many.
    pub total: usize,
    /// Mean loss over the last logging interval.
    pub loss: f64,
}

/// What a finished run produced.
#[derive(Debug, Clone)]
pub struct TrainSummary {
    /// The trained embedding.
    pub embedding: Embedding,
    /// Loss over the last logging interval.
    pub final_loss: f64,
    /// The step training resumed from (0 for a fresh run).
    pub resumed_from: usize,
    /// Number of pairs available.
    pub n_pairs: u64,
    /// Whether the O(transitions) anchor approximation was used for priorities.
    pub anchor_priorities: bool,
}

/// One worker's share of a batch: pairs laid out as `[s_i; s′_i]` rows of its block.
struct Worker {
    x: Matrix<f32>,
    d: Vec<f32>,
    w: Vec<f32>,
    dist: Vec<f32>,
    grad: Matrix<f32>,
}

/// Sums over one worker's pairs.
#[derive(Debug, Clone, Copy, Default)]
struct Sums {
    objective: f64,
    penalty: f64,
    violations: f64,
}

/// Train an embedding of `dataset` into `run`. A resuming run continues from the latest
/// checkpoint there (which must match `config` and `seed`).
pub fn train(
    dataset: &Dataset,
    config: &EmbeddingConfig,
    seed: u64,
    run: RunDir,
    mut on_progress: impl FnMut(Progress),
) -> Result<TrainSummary> {
    config.validate()?;
    let schedule = config.schedule;
    let obs_dim = dataset.obs_dim();
    let index = PairIndex::new(dataset, config.window);
    if index.is_empty() {
        return Err(MadError::input(
            "the dataset",
            "has no pairs to train on (every trajectory needs at least one transition)",
        ));
    }
    let n_pairs = index.len();
    let mut sampler = PairSampler::new(index, config.sampler);
    let anchor_priorities = sampler.uses_anchor_priorities();

    // Inputs: raw, or standardized with the dataset's statistics.
    let (input_mean, input_std) = match config.input_normalization {
        InputNormalization::None => (Vec::new(), Vec::new()),
        InputNormalization::Standardize => standardization(dataset),
    };
    let mut spec = EmbeddingSpec {
        env_id: dataset.meta.env_id.clone(),
        obs_dim,
        network: config.network(obs_dim),
        distance: config.distance,
        input_mean,
        input_std,
        steps: schedule.steps,
    };
    let observations = {
        let mut x = dataset.observations().to_vec();
        normalize(&spec, &mut x);
        x
    };

    let mut init_rng = stream(seed, Stream::Init);
    let mut rng = stream(seed, Stream::Buffer);
    let mut phi = DataParallel::new(
        Mlp::<f32>::new(&spec.network, &mut init_rng),
        schedule.threads,
    );
    let mut optimizer = Adam::<f32>::new(config.optimizer);
    let mut start_step = 0;

    let out_dir = run.path();
    let metrics_path = out_dir.join("metrics.csv");
    let mut metrics = MetricsLog::<EmbeddingMetrics>::new(&metrics_path);
    if run.resuming() {
        let (mut saved, mut state) = checkpoint::resume(out_dir, seed, config)?;
        saved.load_module("phi", &mut phi.master)?;
        saved.load_optimizer("phi", &mut optimizer, &phi.master)?;
        let priorities = saved.take_f32("priorities")?;
        sampler
            .set_priorities(&priorities)
            .map_err(|reason| MadError::bad_file(saved.dir(), reason))?;
        rng = take_rng(&mut state, saved.dir(), "buffer")?;
        start_step = state.step;
        metrics = MetricsLog::resume(&metrics_path, start_step)?;
    }
    write_config(out_dir, seed, config)?;

    let batch_size = config.batch_size;
    let blocks = split_even(batch_size, schedule.threads);
    let mut workers: Vec<Worker> = blocks
        .iter()
        .map(|b| Worker {
            x: Matrix::zeros(2 * b.len(), obs_dim),
            d: vec![0.0; b.len()],
            w: vec![0.0; b.len()],
            dist: vec![0.0; b.len()],
            grad: Matrix::zeros(0, 0),
        })
        .collect();
    let mut batch = PairBatch::default();
    let mut violations = vec![0.0f32; batch_size];
    let grad_scale = match config.reduction {
        Reduction::Mean => 1.0 / batch_size as f32,
        Reduction::Sum => 1.0,
    };
    let (c, distance) = (config.penalty_weight as f32, config.distance);
    let mut interval = Sums::default();
    let mut interval_steps = 0usize;
    let mut last_loss = f64::NAN;

    for step in start_step..schedule.steps {
        run.check_stop(step)?;
        // Sample pairs (prioritized replay) and lay each worker's block out as [s; s′].
        sampler.sample(&mut rng, batch_size, &mut batch);
        for (wk, block) in workers.iter_mut().zip(&blocks) {
            let n = block.len();
            for (j, b) in block.clone().enumerate() {
                let p = batch.pairs[b];
                wk.x.row_mut(j)
                    .copy_from_slice(&observations[p.row_i * obs_dim..(p.row_i + 1) * obs_dim]);
                wk.x.row_mut(n + j)
                    .copy_from_slice(&observations[p.row_j * obs_dim..(p.row_j + 1) * obs_dim]);
                wk.d[j] = p.trajectory_distance as f32;
                wk.w[j] = batch.weights[b];
            }
        }

        // Learn: eq. (relaxed_pf) on each block, gradients summed, one AdamW step.
        let sums = phi.gradients(&mut workers, |net, wk| {
            let z = net.forward(&wk.x);
            let v = mad_loss(
                z,
                &wk.d,
                Some(&wk.w),
                c,
                distance,
                Reduction::Sum,
                &mut wk.dist,
                &mut wk.grad,
            );
            net.backward_with(InputGrad::Skip, |g| {
                for (o, &x) in g.as_mut_slice().iter_mut().zip(wk.grad.as_slice()) {
                    *o = x * grad_scale;
                }
            });
            Sums {
                objective: f64::from(v.objective),
                penalty: f64::from(v.penalty),
                violations: v.violation_rate * wk.d.len() as f64,
            }
        });
        optimizer.step(&mut phi.master);

        // Refresh the sampled pairs' priorities from how much they violate the bound.
        for (wk, block) in workers.iter().zip(&blocks) {
            for (j, b) in block.clone().enumerate() {
                violations[b] = upper_bound_violation(wk.dist[j], wk.d[j]);
            }
        }
        sampler.update(&mut batch, &violations);

        // Log.
        for s in &sums {
            interval.objective += s.objective;
            interval.penalty += s.penalty;
            interval.violations += s.violations;
        }
        interval_steps += 1;
        let done = step + 1;
        if schedule.log_due(done) {
            let pairs = (batch_size * interval_steps) as f64;
            let norm = match config.reduction {
                Reduction::Mean => 1.0 / pairs,
                Reduction::Sum => 1.0 / interval_steps as f64,
            };
            let (objective, penalty) = (interval.objective * norm, interval.penalty * norm);
            last_loss = objective + penalty;
            metrics.push(EmbeddingMetrics {
                step: done,
                loss: last_loss,
                objective,
                penalty,
                violation_rate: interval.violations / pairs,
                mean_priority: sampler.mean_priority(),
            });
            (interval, interval_steps) = (Sums::default(), 0);
            on_progress(Progress {
                step: done,
                total: schedule.steps,
                loss: last_loss,
            });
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
                .module("phi", &phi.master)
                .optimizer("phi", &optimizer)
                .buffer("priorities", TensorRef::F32(sampler.priorities()))
                .save(out_dir, done, &state)?;
        }
    }

    // Save the model.
    metrics.save()?;
    spec.steps = schedule.steps;
    Embedding::save(out_dir, &spec, &phi.master)?;
    run.finish()?;
    Ok(TrainSummary {
        embedding: Embedding::new(spec, &phi.master),
        final_loss: last_loss,
        resumed_from: start_step,
        n_pairs,
        anchor_priorities,
    })
}

/// Per-dimension mean and standard deviation of the dataset's observations (a constant
/// dimension gets scale 1).
fn standardization(dataset: &Dataset) -> (Vec<f32>, Vec<f32>) {
    let w = dataset.obs_dim();
    let n = dataset.n_rows() as f64;
    let mut mean = vec![0.0f64; w];
    let mut sq = vec![0.0f64; w];
    for row in dataset.observations().chunks(w) {
        for (k, &v) in row.iter().enumerate() {
            mean[k] += f64::from(v);
            sq[k] += f64::from(v) * f64::from(v);
        }
    }
    let mean: Vec<f64> = mean.iter().map(|m| m / n).collect();
    let std: Vec<f32> = sq
        .iter()
        .zip(&mean)
        .map(|(s, m)| {
            let v = (s / n - m * m).max(0.0).sqrt();
            if v > 1e-8 {
                v as f32
            } else {
                1.0
            }
        })
        .collect();
    (mean.into_iter().map(|m| m as f32).collect(), std)
}
