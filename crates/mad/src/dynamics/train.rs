//! Training ρ with φ frozen: the transitions it draws, the loop, and what it logs.

use super::actions::write_action_input;
use super::eval::held_out_errors;
use super::model::add_residual;
use super::{
    candidate_grid, ActionInput, DynamicsConfig, DynamicsOutput, DynamicsSpec, LatentDynamics,
    TransitionSampling, SPEC_FILE, WEIGHTS_FILE,
};
use crate::data::{Actions, Dataset};
use crate::embedding::loss::Reduction;
use crate::embedding::Embedding;
use crate::error::{MadError, Result};
use crate::nn::loss::mse;
use crate::nn::tensor_file::TensorRef;
use crate::nn::{split_even, Adam, BranchNet, DataParallel, InputGrad, Matrix};
use crate::run::checkpoint::{self, take_rng, write_config, Checkpoint, LoopState};
use crate::run::{Inputs, LossWatch, MetricsLog, MetricsRow, ResumeAs, RunDir};
use crate::seed::{epoch_stream, stream, Stream};
use mad_envs::{Rng, Space};
use rand::seq::SliceRandom;
use rand::Rng as _;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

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
    /// Steps trained in all ([`planned_steps`]).
    pub steps: usize,
}

/// How ρ reads the dataset's actions, checked against its action space: the spec's
/// [`ActionInput`] and the number of planning actions (a raw model's candidates come
/// from [`candidate_grid`] over the action space with `planning_bins` per dimension).
fn action_input_for(dataset: &Dataset, planning_bins: usize) -> Result<(ActionInput, usize)> {
    let bad =
        |reason: String| MadError::input(format!("the {} dataset", dataset.meta.env_id), reason);
    let space = &dataset.meta.action_space;
    match (dataset.actions(), space) {
        (Actions::Discrete(a), Space::Discrete { n }) => {
            if let Some(r) = a
                .iter()
                .position(|&x| usize::try_from(x).map_or(true, |x| x >= *n))
            {
                return Err(bad(format!("action row {r} is {}, outside {space}", a[r])));
            }
            Ok((ActionInput::OneHot, *n))
        }
        (Actions::Continuous { dim, values }, Space::Box { .. }) => {
            if *dim == 0 || *dim != space.flat_dim() {
                return Err(bad(format!(
                    "has actions of {dim} values, but its action space {space} has {}",
                    space.flat_dim()
                )));
            }
            if let Some(i) = values.iter().position(|v| !v.is_finite()) {
                return Err(bad(format!(
                    "action row {}, column {} is {} (actions must be finite)",
                    i / dim,
                    i % dim,
                    values[i]
                )));
            }
            let candidates = candidate_grid(space, planning_bins)?;
            let n_actions = candidates.len();
            Ok((
                ActionInput::Raw {
                    dim: *dim,
                    candidates,
                },
                n_actions,
            ))
        }
        (Actions::Discrete(_), _) => Err(bad(format!(
            "has discrete actions, but its action space is {space}"
        ))),
        (Actions::Continuous { dim, .. }, _) => Err(bad(format!(
            "has actions of {dim} values, but its action space is {space}"
        ))),
    }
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
    /// Rows of this step's batch that hold a transition (the rest of a short last batch
    /// of an epoch are masked).
    valid: usize,
}

/// `Σ (pred − target)²` over the first `valid` rows; `grad` = `2 (pred − target) · norm`
/// there and 0 on the masked rows below them.
fn masked_squared_error(
    pred: &Matrix<f32>,
    target: &Matrix<f32>,
    valid: usize,
    norm: f32,
    grad: &mut Matrix<f32>,
) -> f64 {
    grad.reshape(pred.rows(), pred.cols());
    grad.as_mut_slice().fill(0.0);
    let mut squares = 0.0;
    for r in 0..valid {
        for ((g, &p), &t) in grad
            .row_mut(r)
            .iter_mut()
            .zip(pred.row(r))
            .zip(target.row(r))
        {
            let e = p - t;
            squares += f64::from(e * e);
            *g = 2.0 * e * norm;
        }
    }
    squares
}

/// The seeded split of a dataset's trajectories into held-out and trained ones (the
/// prediction metrics' holdout).
fn split_trajectories(
    dataset: &Dataset,
    holdout_fraction: f64,
    seed: u64,
) -> (Vec<usize>, Vec<usize>) {
    let mut split_rng = stream(seed, Stream::Eval);
    let mut order: Vec<usize> = (0..dataset.n_trajectories()).collect();
    order.shuffle(&mut split_rng);
    let n_hold = ((dataset.n_trajectories() as f64 * holdout_fraction).round() as usize)
        .min(dataset.n_trajectories().saturating_sub(1));
    let trained = order.split_off(n_hold);
    (order, trained)
}

/// The steps a run of `config` on `dataset` with master seed `seed` takes:
/// `schedule.steps`, or with [`TransitionSampling::PairEpochs`] as many as finish the
/// epoch in which they are passed.
pub fn planned_steps(dataset: &Dataset, config: &DynamicsConfig, seed: u64) -> usize {
    match config.sampling {
        TransitionSampling::Uniform => config.schedule.steps,
        TransitionSampling::PairEpochs => {
            let (_, trained) = split_trajectories(dataset, config.holdout_fraction, seed);
            PairCounts::new(dataset, &trained).total_steps(config.schedule.steps, config.batch_size)
        }
    }
}

/// The transitions of [`TransitionSampling::PairEpochs`]: every transition row of the
/// trained trajectories with the number of pairs (s_i, s_j), i < j, it starts, n − 1 − i
/// for the i-th of a trajectory of n states.
struct PairCounts {
    rows: Vec<usize>,
    counts: Vec<u64>,
    /// Σ counts: the pairs of an epoch.
    total: u64,
}

impl PairCounts {
    fn new(dataset: &Dataset, trajectories: &[usize]) -> Self {
        let (mut rows, mut counts) = (Vec::new(), Vec::new());
        for &k in trajectories {
            let r = dataset.rows(k);
            for row in r.start..r.end - 1 {
                rows.push(row);
                counts.push((r.end - 1 - row) as u64);
            }
        }
        let total = counts.iter().sum();
        PairCounts {
            rows,
            counts,
            total,
        }
    }

    /// Steps of one epoch of batches of `batch` pairs (the last one may be short).
    fn steps_per_epoch(&self, batch: usize) -> usize {
        usize::try_from(self.total.div_ceil(batch as u64)).unwrap_or(usize::MAX)
    }

    /// The authors' stop: whole epochs, until the step count exceeds `steps`.
    fn total_steps(&self, steps: usize, batch: usize) -> usize {
        let per_epoch = self.steps_per_epoch(batch).max(1);
        per_epoch.saturating_mul(steps / per_epoch + 1)
    }

    /// Epoch `index`, from its first pair.
    fn epoch(&self, seed: u64, index: u64) -> PairEpoch {
        PairEpoch::new(
            &self.counts,
            self.total,
            index,
            epoch_stream(seed, Stream::Buffer, index),
        )
    }

    /// The epoch a run resuming after `step` steps is in, with the pairs of its steps
    /// before `step` drawn again (an epoch's draws depend on nothing but its index).
    fn epoch_at(&self, seed: u64, step: usize, batch: usize) -> PairEpoch {
        let per_epoch = self.steps_per_epoch(batch).max(1);
        let mut e = self.epoch(seed, (step / per_epoch) as u64);
        for _ in 0..(step % per_epoch) * batch {
            e.draw();
        }
        e
    }
}

/// One epoch of pair draws: transitions drawn without replacement from the multiset in
/// which transition t appears `counts[t]` times, which is a uniformly random order of the
/// epoch's pairs. A Fenwick tree over the counts left makes each draw O(log n) with exact
/// integer sums.
struct PairEpoch {
    index: u64,
    /// Fenwick tree (1-based) over the counts left.
    tree: Vec<u64>,
    remaining: u64,
    rng: Rng,
}

impl PairEpoch {
    fn new(counts: &[u64], total: u64, index: u64, rng: Rng) -> Self {
        let n = counts.len();
        let mut tree = vec![0u64; n + 1];
        for i in 1..=n {
            tree[i] += counts[i - 1];
            let parent = i + (i & i.wrapping_neg());
            if parent <= n {
                tree[parent] += tree[i];
            }
        }
        PairEpoch {
            index,
            tree,
            remaining: total,
            rng,
        }
    }

    /// The index of the next transition, or `None` once the epoch is over.
    fn draw(&mut self) -> Option<usize> {
        if self.remaining == 0 {
            return None;
        }
        let n = self.tree.len() - 1;
        let mut rest = self.rng.random_range(0..self.remaining);
        // The leaf whose prefix sum first exceeds `rest`.
        let mut pos = 0;
        let mut step = 1usize << (usize::BITS - 1 - n.leading_zeros());
        while step > 0 {
            if pos + step <= n && self.tree[pos + step] <= rest {
                pos += step;
                rest -= self.tree[pos];
            }
            step >>= 1;
        }
        let mut i = pos + 1;
        while i <= n {
            self.tree[i] -= 1;
            i += i & i.wrapping_neg();
        }
        self.remaining -= 1;
        Some(pos)
    }

    /// Fill `batch` with the dataset rows of the next transitions; how many there were
    /// (fewer than `batch.len()` at the epoch's end).
    fn fill(&mut self, rows: &[usize], batch: &mut [usize]) -> usize {
        let mut n = 0;
        while n < batch.len() {
            match self.draw() {
                Some(t) => batch[n] = rows[t],
                None => break,
            }
            n += 1;
        }
        n
    }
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
    // One-hot discrete actions, or raw Box actions with a grid of planning candidates.
    let (action_input, n_actions) = action_input_for(dataset, config.planning_bins)?;
    let action_width = action_input.width(n_actions);

    // Encode every observation once: φ is frozen.
    let codes = embedding.encode(dataset.observations())?;
    let d = codes.cols();

    let (held, trained) = split_trajectories(dataset, config.holdout_fraction, seed);
    let train_rows = transitions(dataset, &trained);
    let held_rows = transitions(dataset, &held);
    if train_rows.is_empty() {
        return Err(MadError::input(
            "the dataset",
            "has no transitions to train on",
        ));
    }
    let pairs = match config.sampling {
        TransitionSampling::Uniform => None,
        TransitionSampling::PairEpochs => Some(PairCounts::new(dataset, &trained)),
    };
    let total_steps = pairs.as_ref().map_or(schedule.steps, |p| {
        p.total_steps(schedule.steps, config.batch_size)
    });

    let spec = DynamicsSpec {
        env_id: dataset.meta.env_id.clone(),
        latent_dim: d,
        n_actions,
        action_bins: dataset.meta.action_bins,
        action_input,
        network: config.network(d, action_width),
        output: config.output,
        // From its own stream: the training's draws, and so ρ's weights, are unchanged.
        steps_across: crate::embedding::eval::steps_across(
            embedding,
            dataset,
            &mut stream(seed, Stream::Eval),
        )?,
        embedding: Some(embedding.fingerprint()),
    };
    let inputs = Inputs {
        data: Some(dataset.fingerprint()),
        embedding: spec.embedding,
    };
    let mut rng = stream(seed, Stream::Buffer);
    let net = BranchNet::<f32>::new(&spec.network, &mut stream(seed, Stream::Init));
    let mut rho = DataParallel::new(net, schedule.threads);
    let mut optimizer = Adam::<f32>::new(config.optimizer);
    let mut watch = LossWatch::default();
    // Nothing in the directory changes before a resume is accepted (or there is none).
    let out_dir = run.path();
    let metrics_path = out_dir.join("metrics.csv");
    let mut start = 0;
    let mut metrics = if run.resuming() {
        let resume_as = ResumeAs {
            seed,
            config,
            inputs: &inputs,
            model_file: super::SPEC_FILE,
        };
        let (mut saved, mut state) = checkpoint::resume(out_dir, resume_as)?;
        saved.load_module("rho", &mut rho.master)?;
        saved.load_optimizer("rho", &mut optimizer, &rho.master)?;
        LossWatch::restore(&mut saved, std::slice::from_mut(&mut watch))?;
        rng = take_rng(&mut state, saved.dir(), "buffer")?;
        start = state.step;
        MetricsLog::resume(&metrics_path, start)?
    } else {
        MetricsLog::<DynamicsMetrics>::new(&metrics_path)
    };
    write_config(out_dir, seed, config, &inputs)?;

    let blocks = split_even(config.batch_size, schedule.threads);
    let mut workers: Vec<Worker> = blocks
        .iter()
        .map(|b| Worker {
            z: Matrix::zeros(b.len(), d),
            a: Matrix::zeros(b.len(), action_width),
            target: Matrix::zeros(b.len(), d),
            pred: Matrix::default(),
            grad: Matrix::zeros(0, 0),
            scale: b.len() as f32 / config.batch_size as f32,
            valid: b.len(),
        })
        .collect();
    let residual = config.output == DynamicsOutput::Residual;
    let (mut interval_loss, mut interval_steps) = (0.0, 0usize);
    let (mut last_loss, mut one_step, mut h_step) = (f64::NAN, None, None);
    let mut batch_rows = vec![0usize; config.batch_size];
    let mut epoch = pairs
        .as_ref()
        .map(|p| p.epoch_at(seed, start, config.batch_size));
    let sum = config.reduction == Reduction::Sum;

    for step in start..total_steps {
        // Sample transitions: uniformly, or the next ones of the epoch over every pair.
        let valid = match (&pairs, &mut epoch) {
            (Some(p), Some(e)) => {
                if e.remaining == 0 {
                    *e = p.epoch(seed, e.index + 1);
                }
                e.fill(&p.rows, &mut batch_rows)
            }
            _ => {
                for r in batch_rows.iter_mut() {
                    *r = train_rows[rng.random_range(0..train_rows.len())];
                }
                config.batch_size
            }
        };
        for (wk, block) in workers.iter_mut().zip(&blocks) {
            wk.valid = valid.saturating_sub(block.start).min(block.len());
            for (j, b) in block.clone().enumerate() {
                // An epoch's short last batch repeats its first row in the unused slots,
                // whose errors are masked out of the loss.
                let row = batch_rows[if b < valid { b } else { 0 }];
                wk.z.row_mut(j).copy_from_slice(codes.row(row));
                wk.target.row_mut(j).copy_from_slice(codes.row(row + 1));
                write_action_input(dataset.actions(), row, wk.a.row_mut(j));
            }
        }

        // Learn: the squared error of ρ(z, a) against z′ (mean or sum over the batch),
        // gradients summed over workers, one AdamW step. Each worker returns its share of
        // the batch's mean squared error, the logged loss whatever the reduction.
        let norm = if sum { 1.0 } else { 1.0 / (valid * d) as f32 };
        let losses = rho.gradients(&mut workers, |net, wk| {
            wk.pred.copy_from(net.forward(&wk.z, &wk.a));
            if residual {
                add_residual(&mut wk.pred, &wk.z);
            }
            if !sum && wk.valid == wk.z.rows() && valid == config.batch_size {
                // The mean over a full batch: the paper preset's arithmetic, unchanged.
                let l = mse(&wk.pred, &wk.target, &mut wk.grad);
                let scale = wk.scale;
                wk.grad.as_mut_slice().iter_mut().for_each(|g| *g *= scale);
                net.backward(&wk.grad, InputGrad::Skip);
                return f64::from(l) * f64::from(scale);
            }
            let squares = masked_squared_error(&wk.pred, &wk.target, wk.valid, norm, &mut wk.grad);
            net.backward(&wk.grad, InputGrad::Skip);
            squares / (valid * d) as f64
        });
        let step_loss = losses.iter().sum::<f64>();
        watch.check("ρ's loss", step + 1, step_loss, || {
            crate::run::lower_lr_hint("optimizer.lr", config.optimizer.lr)
        })?;
        optimizer.step(&mut rho.master);
        interval_loss += step_loss;
        interval_steps += 1;

        // Log, with held-out prediction errors.
        let done = step + 1;
        if schedule.log_due(done) {
            last_loss = interval_loss / interval_steps as f64;
            (interval_loss, interval_steps) = (0.0, 0);
            (one_step, h_step) = held_out_errors(
                dataset,
                &codes,
                &held_rows,
                &mut rho.master.clone(),
                residual,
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
        // A stop waits for the next log step, where the interval's sums are empty, so
        // the resumed run logs the rows an uninterrupted one would.
        let stopping = schedule.log_due(done) && run.stopping(done, total_steps);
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
            Checkpoint::new()
                .module("rho", &rho.master)
                .optimizer("rho", &optimizer)
                .buffer(LossWatch::BUFFER, TensorRef::F64(&watched))
                .save(out_dir, done, &state)?;
        }
        if stopping {
            return Err(run.interrupted(done));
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
        steps: total_steps,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_epoch_draws_every_pair_once() {
        // Three trajectories of 4, 2 and 6 states: transition i of n states starts
        // n − 1 − i pairs.
        let counts: Vec<u64> = vec![3, 2, 1, 1, 5, 4, 3, 2, 1];
        let total: u64 = counts.iter().sum();
        let mut drawn = vec![0u64; counts.len()];
        let mut epoch = PairEpoch::new(&counts, total, 0, epoch_stream(5, Stream::Buffer, 0));
        while let Some(t) = epoch.draw() {
            drawn[t] += 1;
        }
        assert_eq!(drawn, counts);
        assert_eq!(epoch.draw(), None);
        // Another epoch is another order of the same pairs.
        let order = |index| {
            let mut e = PairEpoch::new(
                &counts,
                total,
                index,
                epoch_stream(5, Stream::Buffer, index),
            );
            std::iter::from_fn(|| e.draw()).collect::<Vec<_>>()
        };
        assert_eq!(order(1), order(1));
        assert_ne!(order(0), order(1));
    }

    #[test]
    fn pair_epochs_end_with_the_epoch_that_passes_the_step_budget() {
        let counts = PairCounts {
            rows: vec![0; 3],
            counts: vec![300, 200, 100],
            total: 600,
        };
        // 600 pairs in batches of 128: 5 steps an epoch, the last of 88 pairs.
        assert_eq!(counts.steps_per_epoch(128), 5);
        // The authors stop at an epoch's start once more than the budget has passed.
        assert_eq!(counts.total_steps(4, 128), 5);
        assert_eq!(counts.total_steps(5, 128), 10);
        assert_eq!(counts.total_steps(9, 128), 10);
        assert_eq!(counts.total_steps(10_000, 128), 10_005);
    }
}
