//! A planner for continuous actions: the cross-entropy method over action sequences
//! through ρ, scored as Algorithm 1 scores a sequence.
//!
//! Algorithm 1 samples N sequences from a finite action set; on a Box action space that
//! set is ρ's grid of `planning_bins` values a dimension, which a few random sequences
//! cannot search once the space has more than two or three dimensions (3⁵ = 243 candidate
//! actions, 243⁵ sequences). The cross-entropy method (Rubinstein 1999; as a model-predictive
//! controller through a learned model, PETS: Chua et al. 2018) keeps a diagonal Gaussian
//! over the H × dim action sequence and refits it to its best samples:
//!
//! 1. draw `population` sequences a = clip(μ + σ ⊙ ε, low, high), ε ~ N(0, I), the mean
//!    itself as the first;
//! 2. roll each out through ρ from z₀ = φ(s), z_{t+1} = ρ(z_t, a_t), on its raw actions
//!    ([`LatentDynamics::step_actions`]), and score it as Algorithm 1 does: the sum over
//!    the sequence of d̂(z_t, g) to the nearest goal, the start included;
//! 3. refit μ and σ to the `elites` lowest scores (σ never below `min_std` of the half
//!    range), `iterations` times;
//! 4. act on μ's first action; the next decision starts from μ shifted by one step (its
//!    last action repeated), warm, with σ reset to `init_std`.
//!
//! With `act_on_best` the decision acts on the first action of the best-scored sequence
//! drawn in any of its iterations instead of the refitted mean's (as iCEM keeps its best
//! sequence: Pinneri et al. 2020): the mean of the elites can lie between good sequences and
//! score worse than each, and a sequence handed in from outside (a hint or a guided draw)
//! is otherwise averaged away. The warm start still shifts the mean.
//!
//! **The score** (`score`): Algorithm 1's sum of d̂ over the sequence by default. A sum
//! toward a subgoal nearer than H steps prefers a sequence that stops short of it to one
//! that passes through it and goes on, and one toward a subgoal further than H prefers an
//! early approach to an ordered one; `least` scores a sequence by its least d̂ over the
//! sequence, the start included (how near it comes: a subgoal reached at any step within
//! H), and `last` by d̂ at its last step (a terminal cost, for a subgoal known to lie H
//! steps on). Among 64 of the data's motions from alike arm poses on cube-single, the one the
//! data took toward its own row 5, 16 or 33 steps on is ranked first through ρ at H = 33 in
//! 1–13 % of validation states by the sum and in 35–62 % by the least (3 seeds;
//! `bench/ogbench_manip_rank.py`, stop 43).
//!
//! The bounds are the Box's (the extremes of ρ's candidate grid, which spans it). With a
//! graph config the sequences are scored toward the graph's subgoal, as Algorithm 1's are.
//!
//! **Dataset guidance** (`guide` > 0, as the MAD authors' 2025 `DatasetGuidedPlanningAgent`
//! seeds its search): the first iteration of each decision replaces `guide` of its draws
//! with the action sequences the dataset recorded after the `guide` states nearest the
//! current one in φ's space (d̂ from the current state), among a uniform subsample of
//! [`GUIDE_CANDIDATES`] dataset rows encoded once ([`Cem::guide_with`]); a sequence that
//! runs past its trajectory's end repeats its last recorded action. They are sequences ρ
//! was trained on, where random draws may lie far from its data.
//!
//! **Hints** ([`Cem::hint`]): a caller that knows sequences worth trying (the actions a
//! dataset trajectory it follows recorded next, a prior policy's plan) hands them to the
//! next decision, whose first iteration draws them in place of random ones, after the mean
//! and before the guided draws; they are scored through ρ like every other draw and kept
//! only if they are among the elites. The decision after forgets them.
//!
//! Not in the paper (whose actions are discrete or discretized); `docs/deviations.md`.

use super::graph::Target;
use crate::data::{Actions, Dataset};
use crate::dynamics::{ActionInput, LatentDynamics};
use crate::embedding::Embedding;
use crate::error::{MadError, Result};
use crate::limits::MAX_PLAN_ENTRIES;
use crate::nn::Matrix;
use mad_envs::Rng;
use rand::Rng as _;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

/// The most sequences one CEM iteration rolls out: with the longest horizon
/// ([`super::MAX_AUTO_HORIZON`]) and the widest Box this bounds a decision's buffers.
pub const MAX_POPULATION: usize = 1 << 14;

/// The most refits a decision makes.
pub const MAX_ITERATIONS: usize = 64;

/// The dataset rows a guided CEM encodes once and searches for the nearest states.
pub const GUIDE_CANDIDATES: usize = 1 << 14;

/// The cross-entropy method's settings (the module docs). The horizon is the planner's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CemConfig {
    /// Sequences drawn per iteration.
    pub population: usize,
    /// The best sequences the Gaussian is refitted to.
    pub elites: usize,
    /// Refits per decision.
    pub iterations: usize,
    /// σ at the start of each decision, as a fraction of each dimension's half range.
    pub init_std: f64,
    /// The least σ a refit leaves, as a fraction of the half range.
    pub min_std: f64,
    /// Start each decision from the last one's mean, shifted by one step.
    pub warm_start: bool,
    /// Draws of each decision's first iteration replaced by the dataset's action
    /// sequences after the states nearest the current one (0: none; needs the dataset).
    #[serde(default)]
    pub guide: usize,
    /// Act on the best-scored sequence drawn this decision instead of the refitted mean
    /// (the module docs). Unset is off, and left out of the settings' JSON, so that the
    /// settings written before it read and label alike; set, it is written as given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub act_on_best: Option<bool>,
    /// How a sequence's d̂ to the goal is scored (the module docs). Unset is Algorithm 1's
    /// sum, left out of the settings' JSON as `act_on_best` is.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub score: Option<CemScore>,
}

/// How CEM scores a sequence from the d̂ of its H + 1 codes (the start's included) to the
/// goal (the module docs).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CemScore {
    /// Their sum: Algorithm 1's score.
    #[default]
    Sum,
    /// Their least: how near the sequence comes.
    Least,
    /// The last step's alone: a terminal cost.
    Last,
}

impl CemScore {
    /// The score so far after one more code at d̂ `d`, `last` when it is the sequence's end.
    fn fold(self, so_far: f32, d: f32, last: bool) -> f32 {
        match self {
            CemScore::Sum => so_far + d,
            CemScore::Least => so_far.min(d),
            CemScore::Last if last => d,
            CemScore::Last => so_far,
        }
    }
}

impl Default for CemConfig {
    /// 64 sequences, 8 elites, 4 iterations: 256 rollouts a decision, where Algorithm 1
    /// takes 20; σ from half the half range down to 5 % of it.
    fn default() -> Self {
        CemConfig {
            population: 64,
            elites: 8,
            iterations: 4,
            init_std: 0.5,
            min_std: 0.05,
            warm_start: true,
            guide: 0,
            act_on_best: None,
            score: None,
        }
    }
}

impl CemConfig {
    /// Check the settings, naming the one that is wrong.
    pub fn validate(&self) -> Result<()> {
        let bad = |name: &str, reason: String| {
            Err(MadError::setting(format!("planner.cem.{name}"), reason))
        };
        if !(1..=MAX_POPULATION).contains(&self.population) {
            return bad(
                "population",
                format!("must be 1..={MAX_POPULATION}, got {}", self.population),
            );
        }
        if !(1..=self.population).contains(&self.elites) {
            return bad(
                "elites",
                format!(
                    "must be 1..=population ({}), got {}",
                    self.population, self.elites
                ),
            );
        }
        if !(1..=MAX_ITERATIONS).contains(&self.iterations) {
            return bad(
                "iterations",
                format!("must be 1..={MAX_ITERATIONS}, got {}", self.iterations),
            );
        }
        for (name, v) in [("init_std", self.init_std), ("min_std", self.min_std)] {
            if !(v.is_finite() && (0.0..=10.0).contains(&v)) {
                return bad(
                    name,
                    format!("must be a fraction of the half range in 0..=10, got {v}"),
                );
            }
        }
        if self.guide >= self.population {
            return bad(
                "guide",
                format!(
                    "must be below population ({}): the mean keeps the first draw, got {}",
                    self.population, self.guide
                ),
            );
        }
        if self.min_std > self.init_std {
            return bad(
                "min_std",
                format!(
                    "is above init_std ({} > {}): σ would start below its floor",
                    self.min_std, self.init_std
                ),
            );
        }
        Ok(())
    }
}

/// The CEM planner's state: its Gaussian, kept between decisions for the warm start, and
/// the buffers of one decision.
#[derive(Debug, Clone)]
pub struct Cem {
    config: CemConfig,
    horizon: usize,
    dim: usize,
    low: Vec<f32>,
    high: Vec<f32>,
    mean: Vec<f32>,
    std: Vec<f32>,
    warm: bool,
    /// `samples[n * H * dim + t * dim + k]`.
    samples: Vec<f32>,
    actions: Matrix<f32>,
    z: Matrix<f32>,
    cost: Vec<f32>,
    order: Vec<usize>,
    guide: Option<Guide>,
    /// The next decision's hinted sequences, `k × H × dim` ([`Cem::hint`]).
    hints: Vec<f32>,
    /// The best-scored sequence of the decision so far and its score (`act_on_best`).
    best: (f32, Vec<f32>),
}

/// The dataset states a guided CEM searches and the action sequences recorded after them.
#[derive(Debug, Clone)]
struct Guide {
    /// φ of each candidate state, `[M, latent]`.
    codes: Matrix<f32>,
    /// `sequences[m * H * dim ..]`: the H actions after candidate m.
    sequences: Vec<f32>,
    /// Scratch: (distance, candidate) of one decision.
    nearest: Vec<(f32, usize)>,
}

impl Cem {
    /// A planner for ρ's raw actions with horizon `horizon`.
    ///
    /// # Errors
    /// Invalid settings, or a ρ trained on one-hot actions (a discrete space: Algorithm 1
    /// is its planner).
    pub fn new(config: CemConfig, horizon: usize, dynamics: &LatentDynamics) -> Result<Self> {
        config.validate()?;
        let ActionInput::Raw { dim, candidates } = &dynamics.spec.action_input else {
            return Err(MadError::setting(
                "planner.cem",
                "the cross-entropy method searches continuous actions, and this ρ was trained on the \
                 one-hot actions of a discrete space: plan with Algorithm 1 (--planner paper)",
            ));
        };
        let dim = *dim;
        let mut low = vec![f32::INFINITY; dim];
        let mut high = vec![f32::NEG_INFINITY; dim];
        for c in candidates {
            for k in 0..dim {
                low[k] = low[k].min(c[k]);
                high[k] = high[k].max(c[k]);
            }
        }
        if low
            .iter()
            .zip(&high)
            .any(|(l, h)| !(l.is_finite() && h.is_finite()))
        {
            return Err(MadError::setting(
                "planner.cem",
                "ρ's candidate actions give no finite bounds to search within",
            ));
        }
        // The draws of one iteration are population × H × dim values: bounded as
        // Algorithm 1's plan is, before anything is reserved.
        let entries = config
            .population
            .checked_mul(horizon)
            .and_then(|n| n.checked_mul(dim.max(1)));
        if entries.is_none_or(|n| n > MAX_PLAN_ENTRIES) {
            return Err(MadError::setting(
                "planner.cem.population",
                format!(
                    "{} sequences of {horizon} actions of {dim} values are more than the {MAX_PLAN_ENTRIES} values a plan may hold (mad::limits::MAX_PLAN_ENTRIES): lower the population or the horizon",
                    config.population
                ),
            ));
        }
        let len = horizon * dim;
        Ok(Cem {
            config,
            horizon,
            dim,
            low,
            high,
            mean: vec![0.0; len],
            std: vec![0.0; len],
            warm: false,
            samples: vec![0.0; config.population * len],
            actions: Matrix::zeros(config.population, dim),
            z: Matrix::default(),
            cost: vec![0.0; config.population],
            order: (0..config.population).collect(),
            guide: None,
            hints: Vec::new(),
            best: (f32::INFINITY, vec![0.0; len]),
        })
    }

    /// Encode the states and record the action sequences that dataset guidance draws on:
    /// a uniform subsample (from `rng`) of at most [`GUIDE_CANDIDATES`] rows of `dataset`
    /// that have a recorded action (every row but each trajectory's last).
    ///
    /// # Errors
    /// A dataset of another env or observation width than φ's, with discrete actions or
    /// actions of another width than ρ's, or without a transition; φ failing on its
    /// observations.
    pub fn guide_with(
        &mut self,
        embedding: &mut Embedding,
        dataset: &Dataset,
        rng: &mut Rng,
    ) -> Result<()> {
        super::check_dataset(embedding, dataset, "the guiding dataset")?;
        let Actions::Continuous { dim, values } = dataset.actions() else {
            return Err(MadError::input(
                "the guiding dataset",
                "has discrete actions; CEM's guidance replays continuous action sequences",
            ));
        };
        if *dim != self.dim {
            return Err(MadError::mismatch(
                "the guiding dataset and ρ",
                format!("the dataset's actions have {dim} values, ρ's {}", self.dim),
            ));
        }
        let mut rows: Vec<(usize, usize)> = Vec::new(); // (row, its trajectory's last acted row)
        for k in 0..dataset.n_trajectories() {
            let r = dataset.rows(k);
            if r.end > r.start + 1 {
                rows.extend((r.start..r.end - 1).map(|row| (row, r.end - 2)));
            }
        }
        if rows.is_empty() {
            return Err(MadError::input(
                "the guiding dataset",
                "holds no transition",
            ));
        }
        if rows.len() > GUIDE_CANDIDATES {
            // A uniform subsample without replacement (partial Fisher–Yates).
            for i in 0..GUIDE_CANDIDATES {
                let j = rng.random_range(i..rows.len());
                rows.swap(i, j);
            }
            rows.truncate(GUIDE_CANDIDATES);
        }
        let (h, d) = (self.horizon, self.dim);
        let picked: Vec<usize> = rows.iter().map(|&(row, _)| row).collect();
        let codes = super::encode_rows(embedding, dataset, &picked)?;
        let mut sequences = Vec::with_capacity(rows.len() * h * d);
        for &(row, last) in &rows {
            for t in 0..h {
                let r = (row + t).min(last);
                sequences.extend_from_slice(&values[r * d..(r + 1) * d]);
            }
        }
        self.guide = Some(Guide {
            codes,
            sequences,
            nearest: Vec::with_capacity(rows.len()),
        });
        Ok(())
    }

    /// Forget the last plan and any hints: the next decision starts cold (a new episode).
    pub fn reset(&mut self) {
        self.warm = false;
        self.hints.clear();
    }

    /// Hand the next decision `sequences`, `k × H × dim` actions (each sequence's H
    /// actions in order): its first iteration draws them after the mean, clipped to the
    /// box, in place of random draws. They replace any earlier hints and are forgotten
    /// after that decision.
    ///
    /// # Errors
    /// A length that is not a whole number of sequences, more sequences than the draws
    /// the mean and the guided draws leave (`population − 1 − guide`), or a value that is
    /// not finite.
    pub fn hint(&mut self, sequences: &[f32]) -> Result<()> {
        let len = self.horizon * self.dim;
        let room = self.config.population - 1 - self.config.guide;
        if sequences.is_empty() || sequences.len() % len != 0 {
            return Err(MadError::mismatch(
                "CEM's hinted sequences",
                format!(
                    "{} values are not whole sequences of H × dim = {} × {} = {len} actions' values",
                    sequences.len(),
                    self.horizon,
                    self.dim
                ),
            ));
        }
        let k = sequences.len() / len;
        if k > room {
            return Err(MadError::setting(
                "planner.cem.population",
                format!(
                    "{k} hinted sequences are more than the {room} draws a decision leaves after the mean and {} guided ones: hint fewer or raise the population",
                    self.config.guide
                ),
            ));
        }
        if let Some(i) = sequences.iter().position(|v| !v.is_finite()) {
            return Err(MadError::input(
                "CEM's hinted sequences",
                format!("value {i} is {}; hint finite actions", sequences[i]),
            ));
        }
        self.hints.clear();
        self.hints.extend_from_slice(sequences);
        Ok(())
    }

    /// The mean sequence after the last decision, `horizon × dim`.
    pub fn mean(&self) -> &[f32] {
        &self.mean
    }

    /// The last decision's scores, one per sequence of the final iteration.
    pub fn scores(&self) -> &[f32] {
        &self.cost
    }

    fn half_range(&self, k: usize) -> f32 {
        0.5 * (self.high[k] - self.low[k])
    }

    /// One decision from the code `z0` (`[1, latent]`) toward `target`'s codes: the first
    /// action of the refitted mean.
    ///
    /// # Errors
    /// From ρ (it cannot fail on the actions drawn here, which are finite and of ρ's width).
    pub fn decide(
        &mut self,
        embedding: &Embedding,
        dynamics: &mut LatentDynamics,
        z0: &Matrix<f32>,
        target: Target<'_>,
        rng: &mut Rng,
    ) -> Result<Vec<f32>> {
        let (h, dim, p) = (self.horizon, self.dim, self.config.population);
        let len = h * dim;
        // Start: the last plan shifted by one step (its last action repeated), or the
        // middle of the box.
        if self.warm && self.config.warm_start {
            // Steps 1.. move to 0..; the last step keeps its action, now repeated.
            self.mean.copy_within(dim.., 0);
        } else {
            for t in 0..h {
                for k in 0..dim {
                    self.mean[t * dim + k] = 0.5 * (self.low[k] + self.high[k]);
                }
            }
        }
        for t in 0..h {
            for k in 0..dim {
                self.std[t * dim + k] = self.config.init_std as f32 * self.half_range(k);
            }
        }
        // Scores fold H + 1 distances, the start's included (Algorithm 1 sums them).
        let start = target.distance(embedding, z0.row(0));
        let k_elite = self.config.elites;
        let score = self.config.score.unwrap_or_default();
        let hinted = self.hints.len() / len;
        self.best.0 = f32::INFINITY;
        // The guided draws: the sequences after the dataset states nearest z0.
        let guided = match (&mut self.guide, self.config.guide) {
            (Some(g), k) if k > 0 => {
                g.nearest.clear();
                g.nearest.extend(
                    (0..g.codes.rows()).map(|m| (embedding.distance(z0.row(0), g.codes.row(m)), m)),
                );
                let k = k.min(g.nearest.len());
                g.nearest
                    .select_nth_unstable_by(k - 1, |a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                g.nearest.truncate(k);
                g.nearest
                    .sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                k
            }
            _ => 0,
        };
        for iteration in 0..self.config.iterations {
            // Draw (the mean itself first), clipped to the box.
            for n in 0..p {
                for i in 0..len {
                    let eps: f32 = if n == 0 {
                        0.0
                    } else {
                        StandardNormal.sample(rng)
                    };
                    let k = i % dim;
                    self.samples[n * len + i] =
                        (self.mean[i] + self.std[i] * eps).clamp(self.low[k], self.high[k]);
                }
            }
            if iteration == 0 {
                // The hints after the mean (draw 0), bounded by `hint` to leave room for
                // the guided draws after them.
                for (i, &v) in self.hints.iter().enumerate() {
                    let k = i % dim;
                    self.samples[len + i] = v.clamp(self.low[k], self.high[k]);
                }
            }
            if iteration == 0 && guided > 0 {
                let g = self.guide.as_ref().expect("guided draws come from a guide");
                for (j, &(_, m)) in g.nearest.iter().enumerate() {
                    let n = j + 1 + hinted; // the mean keeps draw 0, the hints the next
                    for i in 0..len {
                        let k = i % dim;
                        self.samples[n * len + i] =
                            g.sequences[m * len + i].clamp(self.low[k], self.high[k]);
                    }
                }
            }
            // Roll every sequence out through ρ and score it.
            self.z.reshape(p, z0.cols());
            for n in 0..p {
                self.z.row_mut(n).copy_from_slice(z0.row(0));
            }
            self.cost.fill(start);
            for t in 0..h {
                for n in 0..p {
                    let a = &self.samples[n * len + t * dim..n * len + (t + 1) * dim];
                    self.actions.row_mut(n).copy_from_slice(a);
                }
                let next = dynamics.step_actions(&self.z, &self.actions)?;
                self.z.copy_from(next);
                for n in 0..p {
                    let d = target.distance(embedding, self.z.row(n));
                    self.cost[n] = score.fold(self.cost[n], d, t + 1 == h);
                }
            }
            // Refit to the elites.
            let cost = &self.cost;
            self.order.sort_by(|&a, &b| cost[a].total_cmp(&cost[b]));
            let top = self.order[0];
            if self.cost[top] < self.best.0 {
                self.best.0 = self.cost[top];
                self.best
                    .1
                    .copy_from_slice(&self.samples[top * len..(top + 1) * len]);
            }
            for i in 0..len {
                let k = i % dim;
                let elites = self.order[..k_elite]
                    .iter()
                    .map(|&n| self.samples[n * len + i]);
                let mean = elites.clone().sum::<f32>() / k_elite as f32;
                let var = elites.map(|v| (v - mean) * (v - mean)).sum::<f32>() / k_elite as f32;
                self.mean[i] = mean;
                self.std[i] = var
                    .sqrt()
                    .max(self.config.min_std as f32 * self.half_range(k));
            }
        }
        self.warm = true;
        self.hints.clear();
        if self.config.act_on_best == Some(true) && self.best.0.is_finite() {
            return Ok(self.best.1[..dim].to_vec());
        }
        Ok(self.mean[..dim].to_vec())
    }
}
