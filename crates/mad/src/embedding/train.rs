//! Training φ: one loop, top to bottom, with checkpoints and exact resume.
//!
//! Each step the configured objective ([`super::objective`]) draws a batch of pairs, φ
//! encodes them, the objective turns the codes into a loss and its gradient (reduced by
//! the batch mean unless configured otherwise), one AdamW step follows, and the objective
//! updates its own state from the batch. With the paper's objective (the default) that is
//! the paper's loop: pairs by prioritized replay,
//! `L = Σ w (d̂ − d)²/d² + c Σ max(0, d̂ − d)²/d²` (eq. relaxed_pf, IS weights on the first
//! term), and priorities refreshed from the pairs' upper-bound violations.
//!
//! An objective that bootstraps (TD, TDMadDist) also gets a target network: a copy φ̄ of
//! φ at the start, moved toward φ by a Polyak step after every optimizer step (or, for
//! TDMadDist, just before it), that encodes the batch's bootstrap rows (no gradient flows
//! through it).
//!
//! Two options of the MAD authors' 2025 encoder (`Models/DistModels.py`): with
//! `max_grad_norm` the global gradient norm is clipped before the step (PyTorch's
//! `clip_grad_norm_`), and with `learned_output_scale` φ's output is multiplied by one
//! learned scalar s (their `out_alpha`, from 1): the objective sees s·z, ∂loss/∂s =
//! Σ ∂loss/∂(s z) ⊙ z, and s takes the same AdamW steps as φ's weights (its own optimizer
//! state, the same settings: Adam is elementwise, so that is one optimizer over both).
//! The target network has its own copy of s, Polyak-averaged with the weights.
//!
//! Checkpoints ([`crate::run::checkpoint`]) hold φ (`phi`), its optimizer, the target
//! network (`phi_target`, where there is one), the output scale and its optimizer
//! (`phi_output_scale`, `phi_target_output_scale`, where there is one), the objective's
//! state (replay priorities, a Lagrange multiplier), the sampling RNG and the step, so a
//! resumed run ends with bit-identical weights to an uninterrupted one of the same seed
//! and thread count.

use super::loss::Reduction;
use super::objective::{Batch, PairEntries, PairKind, Sums, TargetUpdate};
use super::{network_inputs, Embedding, EmbeddingConfig, EmbeddingSpec, InputNormalization};
use crate::data::Dataset;
use crate::error::Result;
use crate::nn::param::{Buffers, Groups};
use crate::nn::tensor_file::TensorRef;
use crate::nn::{
    clip_grad_norm, soft_update, split_even, Adam, DataParallel, InputGrad, Matrix, Mlp,
    ParamGroup, Parameters, Scalar, TensorLayout,
};
use crate::run::checkpoint::{self, take_rng, write_config, Checkpoint, LoopState};
use crate::run::{Inputs, LossWatch, MetricsLog, MetricsRow, ResumeAs, RunDir};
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
    /// The objective's main term: the first term of eq. (relaxed_pf) for the paper, the
    /// push for QRL.
    #[serde(rename = "train/objective")]
    pub objective: f64,
    /// The constraint's term: the upper-bound penalty for the paper, λ·relu(d̂ − 1)² for QRL.
    #[serde(rename = "train/penalty")]
    pub penalty: f64,
    /// Fraction of sampled pairs over their bound (the paper: d̂ > d; QRL: d̂ > 1).
    #[serde(rename = "train/violation_rate")]
    pub violation_rate: f64,
    /// Mean replay priority over all pairs (objectives that replay by priority).
    #[serde(rename = "train/mean_priority")]
    pub mean_priority: Option<f64>,
    /// The Lagrange multiplier λ (objectives that have one).
    #[serde(rename = "train/multiplier", default)]
    pub multiplier: Option<f64>,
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

/// The learned scalar multiplying φ's output (the MAD authors' `out_alpha`), as a
/// one-parameter network so that the optimizer, clipping, Polyak averaging and
/// checkpoints take it as they take φ.
#[derive(Debug, Clone)]
struct OutputScale {
    value: [f32; 1],
    grad: [f32; 1],
}

impl OutputScale {
    /// The scale at the start of training: 1, φ's output unchanged.
    fn new() -> Self {
        OutputScale {
            value: [1.0],
            grad: [0.0],
        }
    }

    fn value(&self) -> f32 {
        self.value[0]
    }
}

impl Parameters<f32> for OutputScale {
    fn groups_mut(&mut self) -> Groups<'_, f32> {
        std::iter::once(ParamGroup {
            params: &mut self.value[..],
            grads: &mut self.grad[..],
        })
        .collect()
    }
    fn param_buffers(&self) -> Buffers<'_, f32> {
        std::iter::once(&self.value[..]).collect()
    }
    fn layouts(&self) -> Vec<Vec<TensorLayout>> {
        vec![vec![TensorLayout {
            name: "out_alpha".into(),
            shape: vec![1],
            offset: 0,
        }]]
    }
}

/// `out = s · z`, elementwise.
fn scale_codes<T: Scalar>(z: &Matrix<T>, s: T, out: &mut Matrix<T>) {
    out.copy_from(z);
    out.as_mut_slice().iter_mut().for_each(|v| *v = *v * s);
}

/// ∂loss/∂s of `s · z` from ∂loss/∂(s z): `Σ grad ⊙ z`.
fn scale_gradient<T: Scalar>(grad: &Matrix<T>, z: &Matrix<T>) -> f64 {
    grad.as_slice()
        .iter()
        .zip(z.as_slice())
        .map(|(&g, &x)| g.f64() * x.f64())
        .sum()
}

/// One worker's share of a batch: pairs laid out as `[from_i; to_i]` rows of its block,
/// and (for a bootstrapping objective) the target network's inputs and codes of
/// `[bootstrap_from_i; bootstrap_to_i]` for the block's pairs that have them.
struct Worker {
    x: Matrix<f32>,
    bootstrap_x: Matrix<f32>,
    bootstrap: Matrix<f32>,
    d: Vec<f32>,
    w: Vec<f32>,
    kind: Vec<PairKind>,
    dist: Vec<f32>,
    grad: Matrix<f32>,
    /// φ's output times the learned output scale, where there is one.
    scaled: Matrix<f32>,
    /// This worker's share of ∂loss/∂s (already reduced as the batch is).
    scale_grad: f64,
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
    let mut objective = config.objective.start(dataset, config)?;
    let (n_pairs, anchor_priorities) = (objective.n_pairs(), objective.anchor_priorities());

    // Inputs: raw, or standardized with the dataset's statistics.
    let (input_mean, input_std) = match config.input_normalization {
        InputNormalization::None => (Vec::new(), Vec::new()),
        InputNormalization::Standardize => standardization(dataset),
    };
    // The input layer's frequencies (if any) come first from the init stream; raw inputs
    // draw nothing, so φ's initialization is the paper loop's.
    let mut init_rng = stream(seed, Stream::Init);
    let mut spec = EmbeddingSpec {
        env_id: dataset.meta.env_id.clone(),
        obs_dim,
        network: config.network(obs_dim),
        distance: config.distance,
        input_mean,
        input_std,
        input_encoding: config.input_encoding.draw(obs_dim, &mut init_rng),
        output_scale: None,
        steps: schedule.steps,
    };
    // φ's inputs for every dataset row, computed once.
    let observations = network_inputs(&spec, dataset.observations());
    let in_dim = spec.network.sizes[0];

    let mut rng = stream(seed, Stream::Buffer);
    let mut phi = DataParallel::new(
        Mlp::<f32>::new(&spec.network, &mut init_rng),
        schedule.threads,
    );
    let mut optimizer = Adam::<f32>::new(config.optimizer);
    // The learned output scale s (from 1) and its optimizer state, with the same settings.
    let mut output_scale = config.learned_output_scale.then(OutputScale::new);
    let mut scale_optimizer = Adam::<f32>::new(config.optimizer);
    // The target network starts as a copy of φ (drawing nothing, so φ's initialization
    // and every stream are those of a run without one), with its copy of s.
    let target_network = objective.target_network();
    let mut target = target_network.map(|_| phi.master.clone());
    let mut target_scale = target.as_ref().and(output_scale.clone());
    let mut start_step = 0;

    let mut watch = LossWatch::default();
    let inputs = Inputs {
        data: Some(dataset.fingerprint()),
        embedding: None,
    };

    // Nothing in the directory changes before a resume is accepted (or there is none).
    let out_dir = run.path();
    let metrics_path = out_dir.join("metrics.csv");
    let mut metrics = if run.resuming() {
        let resume_as = ResumeAs {
            seed,
            config,
            inputs: &inputs,
            model_file: super::SPEC_FILE,
        };
        let (mut saved, mut state) = checkpoint::resume(out_dir, resume_as)?;
        saved.load_module("phi", &mut phi.master)?;
        saved.load_optimizer("phi", &mut optimizer, &phi.master)?;
        if let Some(target) = &mut target {
            saved.load_module("phi_target", target)?;
        }
        if let Some(scale) = &mut output_scale {
            saved.load_module("phi_output_scale", scale)?;
            saved.load_optimizer("phi_output_scale", &mut scale_optimizer, scale)?;
        }
        if let Some(scale) = &mut target_scale {
            saved.load_module("phi_target_output_scale", scale)?;
        }
        objective.restore(&mut saved)?;
        LossWatch::restore(&mut saved, std::slice::from_mut(&mut watch))?;
        rng = take_rng(&mut state, saved.dir(), "buffer")?;
        start_step = state.step;
        MetricsLog::resume(&metrics_path, start_step)?
    } else {
        MetricsLog::<EmbeddingMetrics>::new(&metrics_path)
    };
    write_config(out_dir, seed, config, &inputs)?;

    let batch_size = config.batch_size;
    let blocks = split_even(batch_size, schedule.threads);
    let mut workers: Vec<Worker> = blocks
        .iter()
        .map(|b| Worker {
            x: Matrix::zeros(2 * b.len(), in_dim),
            bootstrap_x: Matrix::zeros(2 * b.len(), in_dim),
            bootstrap: Matrix::zeros(0, 0),
            d: vec![0.0; b.len()],
            w: vec![0.0; b.len()],
            kind: Vec::with_capacity(b.len()),
            dist: vec![0.0; b.len()],
            grad: Matrix::zeros(0, 0),
            scaled: Matrix::zeros(0, 0),
            scale_grad: 0.0,
        })
        .collect();
    let mut batch = Batch::default();
    let mut dist = vec![0.0f32; batch_size];
    let grad_scale = match config.reduction {
        Reduction::Mean => 1.0 / batch_size as f32,
        Reduction::Sum => 1.0,
    };
    let mut interval = Sums::default();
    let mut interval_steps = 0usize;
    let mut last_loss = f64::NAN;

    for step in start_step..schedule.steps {
        // Sample pairs (the objective's way) and lay each worker's block out as [from; to].
        objective.sample(&mut rng, batch_size, &mut batch);
        for (wk, block) in workers.iter_mut().zip(&blocks) {
            let n = block.len();
            for (j, b) in block.clone().enumerate() {
                let (from, to) = (batch.from[b], batch.to[b]);
                wk.x.row_mut(j)
                    .copy_from_slice(&observations[from * in_dim..(from + 1) * in_dim]);
                wk.x.row_mut(n + j)
                    .copy_from_slice(&observations[to * in_dim..(to + 1) * in_dim]);
                wk.d[j] = batch.target[b];
                wk.w[j] = batch.weight[b];
            }
            wk.kind.clear();
            if !batch.kind.is_empty() {
                wk.kind.extend_from_slice(&batch.kind[block.clone()]);
            }
        }
        // Encode the bootstrap rows through the target network, block by block on this
        // thread (a forward pass only; φ̄ is not replicated per worker). The batch gives
        // them for its first `bootstrap_from.len()` pairs (TD: all of them).
        if let Some(target) = &mut target {
            let n_bootstrap = batch.bootstrap_from.len();
            for (wk, block) in workers.iter_mut().zip(&blocks) {
                let rows = block.start..block.end.min(n_bootstrap).max(block.start);
                let m = rows.len();
                wk.bootstrap_x.reshape(2 * m, in_dim);
                for (j, b) in rows.enumerate() {
                    let (from, to) = (batch.bootstrap_from[b], batch.bootstrap_to[b]);
                    wk.bootstrap_x
                        .row_mut(j)
                        .copy_from_slice(&observations[from * in_dim..(from + 1) * in_dim]);
                    wk.bootstrap_x
                        .row_mut(m + j)
                        .copy_from_slice(&observations[to * in_dim..(to + 1) * in_dim]);
                }
                if m == 0 {
                    wk.bootstrap.reshape(0, config.embedding_dim);
                    continue;
                }
                let codes = target.forward(&wk.bootstrap_x);
                match &target_scale {
                    Some(s) => scale_codes(codes, s.value(), &mut wk.bootstrap),
                    None => wk.bootstrap.copy_from(codes),
                }
            }
        }

        // Learn: the objective's loss on each block (on s·φ where s is learned),
        // gradients summed, clipped if asked, one AdamW step.
        let run_objective = &*objective;
        let bootstraps = target.is_some();
        let scale = output_scale.as_ref().map(OutputScale::value);
        let sums = phi.gradients(&mut workers, |net, wk| {
            let z = net.forward(&wk.x);
            let bootstrap = bootstraps.then_some(&wk.bootstrap);
            let pairs = PairEntries {
                target: &wk.d,
                weight: &wk.w,
                kind: &wk.kind,
            };
            // ∂loss/∂z = s · ∂loss/∂(s z), so φ's backward pass is scaled by s too.
            let backward_scale = match scale {
                Some(s) => {
                    scale_codes(z, s, &mut wk.scaled);
                    let v = run_objective.loss(
                        &wk.scaled,
                        bootstrap,
                        pairs,
                        &mut wk.dist,
                        &mut wk.grad,
                    );
                    wk.scale_grad = scale_gradient(&wk.grad, z) * f64::from(grad_scale);
                    (v, grad_scale * s)
                }
                None => {
                    let v = run_objective.loss(z, bootstrap, pairs, &mut wk.dist, &mut wk.grad);
                    (v, grad_scale)
                }
            };
            let (v, factor) = backward_scale;
            net.backward_with(InputGrad::Skip, |g| {
                for (o, &x) in g.as_mut_slice().iter_mut().zip(wk.grad.as_slice()) {
                    *o = x * factor;
                }
            });
            v
        });
        let mut step_sums = Sums::default();
        for s in &sums {
            step_sums += *s;
        }
        if let Some(scale) = &mut output_scale {
            // Worker by worker, in a fixed order, as φ's gradients are summed.
            scale.grad[0] = workers.iter().map(|wk| wk.scale_grad).sum::<f64>() as f32;
        }
        // A loss that is no longer finite fails the run before it touches φ or the
        // priorities (NaN priorities would poison the sampler).
        watch.check(
            "φ's loss",
            step + 1,
            step_sums.objective + step_sums.penalty,
            || crate::run::lower_lr_hint("optimizer.lr", config.optimizer.lr),
        )?;
        // Update target (TDMadDist: from the weights the gradients were taken at).
        if let (Some(target), Some(t)) = (&mut target, target_network) {
            if t.update == TargetUpdate::BeforeStep {
                soft_update(target, &phi.master, t.tau);
                if let (Some(ts), Some(s)) = (&mut target_scale, &output_scale) {
                    soft_update(ts, s, t.tau);
                }
            }
        }
        if let Some(max_norm) = config.max_grad_norm {
            let mut groups = phi.master.groups_mut();
            if let Some(scale) = &mut output_scale {
                groups.extend(scale.groups_mut());
            }
            clip_grad_norm(&mut groups, max_norm);
        }
        optimizer.step(&mut phi.master);
        if let Some(scale) = &mut output_scale {
            scale_optimizer.step(scale);
        }

        // Update target: φ̄ ← τ φ + (1 − τ) φ̄ (TD: from φ's new weights).
        if let (Some(target), Some(t)) = (&mut target, target_network) {
            if t.update == TargetUpdate::AfterStep {
                soft_update(target, &phi.master, t.tau);
                if let (Some(ts), Some(s)) = (&mut target_scale, &output_scale) {
                    soft_update(ts, s, t.tau);
                }
            }
        }

        // Update the objective's state (priorities, multiplier) from the batch.
        for (wk, block) in workers.iter().zip(&blocks) {
            dist[block.clone()].copy_from_slice(&wk.dist);
        }
        objective.update(&batch, &dist, &step_sums);

        // Log (worker by worker, in the order the sums have always been taken).
        for s in &sums {
            interval += *s;
        }
        interval_steps += 1;
        let done = step + 1;
        if schedule.log_due(done) {
            let pairs = (batch_size * interval_steps) as f64;
            let norm = match config.reduction {
                Reduction::Mean => 1.0 / pairs,
                Reduction::Sum => 1.0 / interval_steps as f64,
            };
            let (objective_term, penalty) = (interval.objective * norm, interval.penalty * norm);
            last_loss = objective_term + penalty;
            metrics.push(EmbeddingMetrics {
                step: done,
                loss: last_loss,
                objective: objective_term,
                penalty,
                violation_rate: interval.violations / pairs,
                mean_priority: objective.mean_priority(),
                multiplier: objective.multiplier(),
            });
            (interval, interval_steps) = (Sums::default(), 0);
            on_progress(Progress {
                step: done,
                total: schedule.steps,
                loss: last_loss,
            });
        }
        // A stop waits for the next log step, where the interval's sums are empty, so
        // the resumed run logs the rows an uninterrupted one would.
        let stopping = schedule.log_due(done) && run.stopping(done, schedule.steps);
        if schedule.checkpoint_due(done) || stopping {
            metrics.save()?;
            let state = LoopState {
                step: done,
                seed,
                config: config.clone(),
                rngs: BTreeMap::from([("buffer".to_string(), rng.clone())]),
                inputs: inputs.clone(),
            };
            let watched = LossWatch::to_buffer(&[watch]);
            let mut ckpt = Checkpoint::new()
                .module("phi", &phi.master)
                .optimizer("phi", &optimizer)
                .buffer(LossWatch::BUFFER, TensorRef::F64(&watched));
            if let Some(target) = &target {
                ckpt = ckpt.module("phi_target", target);
            }
            if let Some(scale) = &output_scale {
                ckpt = ckpt
                    .module("phi_output_scale", scale)
                    .optimizer("phi_output_scale", &scale_optimizer);
            }
            if let Some(scale) = &target_scale {
                ckpt = ckpt.module("phi_target_output_scale", scale);
            }
            for (name, data) in objective.buffers() {
                ckpt = ckpt.buffer(name, data);
            }
            ckpt.save(out_dir, done, &state)?;
        }
        if stopping {
            return Err(run.interrupted(done));
        }
    }

    // Save the model.
    metrics.save()?;
    spec.steps = schedule.steps;
    spec.output_scale = output_scale.as_ref().map(OutputScale::value);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::embedding::distance::Distance;
    use crate::embedding::loss::{mad_loss, Reduction};
    use mad_testkit::gradcheck::{assert_close, check_loss, random_matrix, EPS};
    use rand::SeedableRng;

    /// The paper's loss on the scaled codes `s · z`, and its gradient with respect to z
    /// as the loop forms it (s times the gradient with respect to s · z) and to s.
    fn scaled_loss(z: &Matrix<f64>, s: f64, grad_z: &mut Matrix<f64>) -> (f64, f64) {
        let d = [1.0, 3.0, 2.0];
        let (mut scaled, mut grad, mut dist) = (Matrix::zeros(0, 0), Matrix::zeros(0, 0), [0.0; 3]);
        scale_codes(z, s, &mut scaled);
        let simple = Distance::Simple { alpha: 0.9 };
        let v = mad_loss(
            &scaled,
            &d,
            None,
            1.0,
            simple,
            Reduction::Sum,
            &mut dist,
            &mut grad,
        );
        let grad_s = scale_gradient(&grad, z);
        scale_codes(&grad, s, grad_z);
        (v.loss, grad_s)
    }

    #[test]
    fn the_output_scales_gradients_match_finite_differences() {
        let mut rng = mad_envs::Rng::seed_from_u64(3);
        let z = random_matrix(6, 4, &mut rng);
        for s in [1.0, 0.4, 2.5] {
            let mut g = Matrix::zeros(0, 0);
            let (_, grad_s) = scaled_loss(&z, s, &mut g);
            let numeric = (scaled_loss(&z, s + EPS, &mut g).0 - scaled_loss(&z, s - EPS, &mut g).0)
                / (2.0 * EPS);
            assert!(grad_s != 0.0);
            assert_close(&format!("∂L/∂s at s = {s}"), grad_s, numeric);
            check_loss(&format!("∂L/∂z at s = {s}"), &z, |x, g| {
                scaled_loss(x, s, g).0
            });
        }
    }
}
