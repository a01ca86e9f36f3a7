//! Training φ: the paper's loop, top to bottom, with checkpoints and exact resume.
//!
//! Each step draws a batch of pairs by prioritized replay, computes
//! `L = Σ w (d̂ − d)²/d² + c Σ max(0, d̂ − d)²/d²` (eq. relaxed_pf, IS weights on the first
//! term, reduced by the batch mean unless configured otherwise), takes one AdamW step, and
//! refreshes the sampled pairs' priorities from their upper-bound violations.
//!
//! Checkpoints (`DIR/checkpoints/step-NNNNNNNN/`, written under a temporary name and
//! renamed, then pointed to by `DIR/checkpoints/latest`) hold the weights, the optimizer
//! moments, the replay priorities, the RNG and the step, so a resumed run ends with
//! bit-identical weights to an uninterrupted one of the same seed and thread count.

use super::pairs::PairIndex;
use super::sampler::{PairBatch, PairSampler};
use super::{normalize, Embedding, EmbeddingConfig, EmbeddingSpec, InputNormalization};
use crate::checkpoint;
use crate::data::Dataset;
use crate::error::{MadError, Result};
use crate::nn::loss::{mad_loss, upper_bound_violation, Reduction};
use crate::nn::{split_even, Adam, DataParallel, InputGrad, Matrix, Mlp};
use crate::seed::{stream, Stream};
use std::path::Path;

/// The columns of `metrics.csv`, defined once.
pub const METRICS_HEADER: &str =
    "step,train/loss,train/objective,train/penalty,train/violation_rate,train/mean_priority";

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

/// Train an embedding of `dataset` into `out_dir`. With `resume`, continue from the
/// latest checkpoint in `out_dir` (which must exist and match `config` and `seed`).
pub fn train(
    dataset: &Dataset,
    config: &EmbeddingConfig,
    seed: u64,
    out_dir: &Path,
    resume: bool,
    mut on_progress: impl FnMut(Progress),
) -> Result<TrainSummary> {
    config.validate()?;
    let obs_dim = dataset.obs_dim();
    let index = PairIndex::new(dataset, config.window);
    if index.is_empty() {
        return Err(MadError::InvalidConfig(
            "the dataset has no pairs to train on".into(),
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
        steps: config.steps,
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
        config.threads,
    );
    let mut optimizer = Adam::<f32>::new(config.optimizer);
    let mut start_step = 0;

    crate::io::create_dir(out_dir)?;
    let metrics_path = out_dir.join("metrics.csv");
    let mut metrics = vec![METRICS_HEADER.to_string()];
    if resume {
        let checkpoint::Resumed {
            state,
            extra,
            dir: ckpt,
        } = checkpoint::resume(out_dir, &mut phi.master, &mut optimizer, seed, config)?;
        let priorities = extra.get("priorities").ok_or_else(|| MadError::BadFile {
            path: ckpt.clone(),
            reason: "no replay priorities in the checkpoint".into(),
        })?;
        sampler
            .set_priorities(priorities)
            .map_err(|reason| MadError::BadFile { path: ckpt, reason })?;
        rng = state.rng;
        start_step = state.step;
        metrics = checkpoint::metrics_until(&metrics_path, METRICS_HEADER, start_step)?;
    }
    checkpoint::write_resolved_config(out_dir, seed, config)?;

    let batch_size = config.batch_size;
    let blocks = split_even(batch_size, config.threads);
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

    for step in start_step..config.steps {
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
        if done % config.log_every == 0 || done == config.steps {
            let pairs = (batch_size * interval_steps) as f64;
            let norm = match config.reduction {
                Reduction::Mean => 1.0 / pairs,
                Reduction::Sum => 1.0 / interval_steps as f64,
            };
            let (objective, penalty) = (interval.objective * norm, interval.penalty * norm);
            last_loss = objective + penalty;
            metrics.push(format!(
                "{done},{last_loss},{objective},{penalty},{},{}",
                interval.violations / pairs,
                sampler.mean_priority()
            ));
            (interval, interval_steps) = (Sums::default(), 0);
            on_progress(Progress {
                step: done,
                total: config.steps,
                loss: last_loss,
            });
        }
        if done % config.checkpoint_every == 0 && done < config.steps {
            checkpoint::write_metrics(&metrics_path, &metrics)?;
            let state = checkpoint::LoopState {
                step: done,
                rng: rng.clone(),
                seed,
                config: config.clone(),
            };
            let extra = [("priorities", sampler.priorities())];
            checkpoint::save(out_dir, done, &phi.master, &optimizer, &extra, &state)?;
        }
    }

    // Save the model.
    checkpoint::write_metrics(&metrics_path, &metrics)?;
    spec.steps = config.steps;
    Embedding::save(out_dir, &spec, &phi.master)?;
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
