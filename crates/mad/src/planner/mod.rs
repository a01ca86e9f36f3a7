//! Plan-Dist (Steccanella & Jonsson 2022, Algorithm 1): model-predictive control in the
//! latent space toward a goal.
//!
//! At each step: encode the state and the goal(s); sample N action sequences of length H;
//! unroll each through ρ from φ(s); score each by the summed distance to φ(goal) along the
//! rollout, the start included (`Σ_{h=0}^{H} d̂(z_h, φ(g))`, with a goal set the distance to
//! the nearest goal); execute the first action of the best sequence (argmin, the paper) or
//! of a sequence drawn with probability ∝ exp(−score / T) (softmin); replan.
//!
//! **The authors' planner** ([`Selection::FirstActionSoftmin`], preset
//! [`PlannerConfig::authors`]) is what the authors' code does instead of Algorithm 1
//! (`Planning/Planning_alg.py`, `prob_multi_step_lookahead`, in their SRL repository): it
//! enumerates every first action, follows each with the same N sampled continuations of
//! H − 1 actions, scores a first action by the best (lowest) of its N sequences' scores
//! (scored as above), and draws the executed first action with probability
//! ∝ exp(−score(a) / T). With H = 1 there are no continuations (N is unused): a first
//! action's score is the distance after it. Where we depart from their code is in
//! `docs/deviations.md`.
//!
//! **Actions.** The planner samples indices `0..n_actions` of ρ's planning actions: the
//! discrete actions, or for a Box action space the candidates ρ stores
//! ([`crate::dynamics::ActionInput::Raw`]: by default 11 values per dimension, the authors'
//! 11 torques −2 to 2 by 0.4 on Pendulum). [`PlanDistPolicy`] turns the chosen index into
//! the env's action.
//!
//! The authors' code never reset its running sum between sequences, so only the first
//! sampled sequence's score was right; this is the paper's algorithm (`docs/deviations.md`).
//!
//! **The authors' planner as their code computes it** ([`Selection::AuthorsCode`], preset
//! [`PlannerConfig::authors_code`]): every first action a moves the start to
//! z₁ = z + f(z, a) (ρ's residual step, as their `encode_next_state`); then the H actions of
//! one continuation, a uniformly drawn multiset of actions in the order of the action
//! list (`random.sample(combinations_with_replacement(actions, H), N)`, of which only the
//! first counts, because one running sum, never reset, makes every later sequence score
//! above the first), are fed through ρ's *network output* alone: w₁ = f(z₁, c₁),
//! w_{k+1} = f(w_k, c_{k+1}) (their `encode_action`, the predicted step, not the next
//! latent). A first action scores d̂(z₁, g) + Σ_k d̂(w_k, g), and is drawn with probability
//! ∝ exp(−score / T). In effect this is one-step greedy on d̂ plus a term in the size of
//! the predicted steps. It is here to measure what their reported numbers came from.
//!
//! **Prefix sharing.** Sequences that begin with the same actions reach the same latent
//! states, so each horizon step runs ρ once per distinct prefix rather than once per
//! sequence (all distinct prefixes of a step in one batch), and the action-independent
//! half of ρ (its z-branch and that branch's share of the head) once per parent state. With
//! 4 actions, N = 20, H = 5 that is at most 4 + 16 + 20 + 20 + 20 head rows and 1 + 4 + 16 +
//! 20 + 20 z-branch rows instead of 100 of each. The authors' planner shares its N
//! continuations across first actions, so a step's distinct prefixes are every first
//! action times the continuations' distinct prefixes (at most 4 + 16 + 40 + 40 + 40 head
//! rows with 4 actions, N = 10, H = 5, instead of 200). The scores are the same.
//!
//! **The graph planner** ([`PlannerPreset::Graph`], [`graph`]): Algorithm 1 for the local
//! moves toward a subgoal, chosen each step by shortest paths over a graph of dataset
//! states joined where d̂ is short enough to trust (after SoRB, Eysenbach et al. 2019), so
//! that a local minimum of d̂ between start and goal is walked around. It needs the
//! dataset: [`PlanDistPolicy::with_dataset`].

pub mod cem;
pub mod graph;
pub mod jumps;
pub mod simulator;
pub mod speed;
pub mod ssp;

use crate::data::Dataset;
use crate::dynamics::LatentDynamics;
use crate::embedding::Embedding;
use crate::error::{MadError, Result};
use crate::limits::MAX_PLAN_ENTRIES;
use crate::nn::Matrix;
use crate::policy::{EpisodeStart, Policy, TrainedActions, TrainedFor};
use cem::{Cem, CemConfig};
use graph::{GraphConfig, GraphPlanner, GraphStats, Target};
use mad_envs::{EnvId, Rng, SpaceSample};
use rand::Rng as _;
use serde::{Deserialize, Serialize};

/// How the executed action is chosen from the scores.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Selection {
    /// The first action of the lowest-scoring sequence (the paper's Algorithm 1).
    Argmin,
    /// The first action of a sequence drawn with probability ∝ exp(−score / temperature).
    Softmin {
        /// Temperature T > 0.
        temperature: f64,
    },
    /// The authors' code, not the paper's Algorithm 1: every first action, each followed
    /// by the same `n_sequences` sampled continuations of `horizon − 1` actions; a first
    /// action's score is the lowest of its sequences' scores; the first action is drawn
    /// with probability ∝ exp(−score / temperature) (their T: 0.8 on GridWorld, 0.01
    /// elsewhere; see [`PlannerConfig::authors`]).
    FirstActionSoftmin {
        /// Temperature T > 0.
        temperature: f64,
    },
    /// The authors' planner as their code computes it (see the module docs): every first
    /// action, one shared continuation of `horizon` actions fed through ρ's raw output, a
    /// softmin over first actions. `n_sequences` does not change the outcome (only the
    /// first sampled continuation counts).
    AuthorsCode {
        /// Temperature T > 0.
        temperature: f64,
    },
}

/// The named planners: the paper's Algorithm 1 (with argmin, or softmin over sequences),
/// the authors' planner as they meant it, and as their code computes it, and Algorithm 1
/// between the subgoals of a graph over the data, each with its settings for an env
/// ([`PlannerPreset::config`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PlannerPreset {
    /// Algorithm 1 as written: [`PlannerConfig::default`].
    Paper,
    /// Algorithm 1 with the executed sequence drawn by softmin over the scores (T = 1).
    Softmin,
    /// The authors' planner with each sequence scored on its own:
    /// [`PlannerConfig::authors`].
    Authors,
    /// The authors' planner as their code computes it: [`PlannerConfig::authors_code`].
    AuthorsCode,
    /// Algorithm 1 as written toward subgoals on shortest paths over a graph of dataset
    /// states ([`graph`]), with the default graph ([`GraphConfig::default`]).
    Graph,
    /// The cross-entropy method over sequences of raw Box actions through ρ ([`cem`]),
    /// with [`CemConfig::default`].
    Cem,
    /// The graph planner's subgoals with CEM for the local moves toward each: long
    /// horizons and continuous actions together.
    GraphCem,
}

crate::named!(PlannerPreset, "planner", {
    Paper => "paper": "Algorithm 1: the first action of the best of N sampled sequences",
    Softmin => "softmin": "Algorithm 1 drawing the executed sequence by softmin over the scores (T = 1)",
    Authors => "authors": "the authors' planner: softmin over first actions, each sequence scored on its own, their settings for the env",
    AuthorsCode => "authors-code": "the authors' planner as their code computes it (one continuation through ρ's raw output)",
    Graph => "graph": "Algorithm 1 toward subgoals on shortest paths over a graph of dataset states (needs the dataset)",
    Cem => "cem": "the cross-entropy method over sequences of continuous actions through ρ (Box actions only)",
    GraphCem => "graph-cem": "the graph planner's subgoals, each reached by the cross-entropy method (Box actions only; needs the dataset)",
});

impl PlannerPreset {
    /// Whether its planner draws waypoints from a dataset (the graph planner's).
    pub fn needs_dataset(self) -> bool {
        self.uses_graph()
    }

    /// Whether it plans over a graph of dataset states (its subgoals).
    pub fn uses_graph(self) -> bool {
        matches!(self, PlannerPreset::Graph | PlannerPreset::GraphCem)
    }

    /// Whether it searches continuous actions by the cross-entropy method.
    pub fn uses_cem(self) -> bool {
        matches!(self, PlannerPreset::Cem | PlannerPreset::GraphCem)
    }

    /// The settings for `env_id`.
    pub fn config(self, env_id: &str) -> PlannerConfig {
        match self {
            PlannerPreset::Paper => PlannerConfig::default(),
            PlannerPreset::Softmin => PlannerConfig::default().with_temperature(1.0),
            PlannerPreset::Authors => PlannerConfig::authors(env_id),
            PlannerPreset::AuthorsCode => PlannerConfig::authors_code(env_id),
            PlannerPreset::Graph => PlannerConfig {
                graph: Some(GraphConfig::default()),
                ..PlannerConfig::default()
            },
            PlannerPreset::Cem => PlannerConfig {
                cem: Some(CemConfig::default()),
                ..PlannerConfig::default()
            },
            PlannerPreset::GraphCem => PlannerConfig {
                graph: Some(GraphConfig::default()),
                cem: Some(CemConfig::default()),
                ..PlannerConfig::default()
            },
        }
    }
}

/// The setting the horizon is: a typed horizon wins over [`auto_horizon`].
pub const HORIZON: &str = "planner.horizon";

/// The fraction of the data's typical distance Algorithm 1 looks ahead when no horizon
/// is given: one eighth. The paper's envs are 4 to 33 steps across (`steps_across` of
/// quick φs on the data `mad demo` collects: KeyDoor 4, four rooms 7, GridWorld-v0 25,
/// MountainCar 32, Pendulum 18), so they keep the paper's H = 5; a ball moving 0.03 units
/// a step through a maze of cells some 30 steps wide is 100 to 300 steps across, and looks
/// 13 to 38 steps ahead, as a fifth of a cell's look-ahead would not reach past a wall.
pub const LOOK_AHEAD_FRACTION: f64 = 1.0 / 8.0;

/// The longest horizon chosen from the data: each step more costs a step of ρ per sampled
/// sequence, and Algorithm 1's random sequences grow noisier with their length.
pub const MAX_AUTO_HORIZON: usize = 50;

/// The horizon for data `steps_across` steps across ([`crate::embedding::eval::steps_across`]):
/// [`LOOK_AHEAD_FRACTION`] of it, never below `least` (the preset's: the paper's 5) nor
/// above [`MAX_AUTO_HORIZON`].
pub fn auto_horizon(least: usize, steps_across: f64) -> usize {
    let h = (steps_across * LOOK_AHEAD_FRACTION).round();
    if !h.is_finite() || h < 1.0 {
        return least;
    }
    (h as usize).clamp(least, MAX_AUTO_HORIZON.max(least))
}

/// The setting a selection temperature is: a typed temperature sets it, and turns an
/// argmin into a softmin ([`PlannerConfig::resolve`], whose overrides name the planner's
/// settings under `planner`, as `planner.n_sequences`).
pub const TEMPERATURE: &str = "planner.selection.temperature";

/// Plan-Dist's settings (defaults: the paper's N = 20, H = 5, argmin, with replacement, no
/// graph).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlannerConfig {
    /// Number of sampled sequences N; with `first_action_softmin`, the number of sampled
    /// continuations that follow every first action (unused when `horizon` is 1).
    pub n_sequences: usize,
    /// Horizon H: the length of every scored sequence, its first action included.
    pub horizon: usize,
    /// Argmin, softmin over sequences, or the authors' softmin over first actions.
    pub selection: Selection,
    /// Sample distinct sequences (only when n_actions^H ≥ N); with `first_action_softmin`,
    /// distinct continuations (only when n_actions^(H−1) ≥ N).
    pub without_replacement: bool,
    /// Plan toward subgoals on a graph of dataset states ([`graph`]), with the settings
    /// above for the local moves; absent: Algorithm 1 (or the selection's planner) straight
    /// to the goal. Absent from the JSON when absent, so configs without one read and
    /// write as before.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub graph: Option<GraphConfig>,
    /// Search continuous actions by the cross-entropy method ([`cem`]) over sequences of
    /// `horizon` raw actions through ρ, in place of sampling from ρ's candidate grid
    /// (`n_sequences`, `selection` and `without_replacement` then go unused). Absent: the
    /// selection's planner. Absent from the JSON when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cem: Option<CemConfig>,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        PlannerConfig {
            n_sequences: 20,
            horizon: 5,
            selection: Selection::Argmin,
            without_replacement: false,
            graph: None,
            cem: None,
        }
    }
}

impl PlannerConfig {
    /// Whether planning reads the dataset φ and ρ were trained on: the graph's waypoints,
    /// or CEM's dataset guidance.
    pub fn reads_dataset(&self) -> bool {
        self.graph.is_some() || self.cem.is_some_and(|c| c.guide > 0)
    }

    /// The planner of the authors' code for `env_id` (an id as `EnvId` spells it), not
    /// the paper's Algorithm 1: [`Selection::FirstActionSoftmin`] with their settings:
    ///
    /// | env | T | N | H |
    /// | --- | --- | --- | --- |
    /// | `GridWorld-v0`, `GridWorld-v1`, `grid:PATH` maps | 0.8 | 10 | 5 |
    /// | `Pendulum-v0`, `Pendulum-v1` | 0.01 | 10 | 5 |
    /// | `SawyerReachXYZ-v0` | 0.01 | 10 | 1 |
    /// | any other id | 0.01 | 20 | 5 |
    ///
    /// H is their `max_horizon`, and continuations are drawn with replacement;
    /// `docs/deviations.md` says how both differ from their code.
    pub fn authors(env_id: &str) -> PlannerConfig {
        let (temperature, n_sequences, horizon) = match env_id.parse::<EnvId>() {
            Ok(EnvId::GridWorldV0 | EnvId::GridWorldV1 | EnvId::GridMap(_)) => (0.8, 10, 5),
            Ok(EnvId::PendulumV0 | EnvId::PendulumV1) => (0.01, 10, 5),
            Ok(EnvId::SawyerReachXyzV0) => (0.01, 10, 1),
            _ => (0.01, 20, 5),
        };
        PlannerConfig {
            n_sequences,
            horizon,
            selection: Selection::FirstActionSoftmin { temperature },
            without_replacement: false,
            graph: None,
            cem: None,
        }
    }

    /// The authors' planner as their code computes it ([`Selection::AuthorsCode`]), with
    /// the settings of [`PlannerConfig::authors`] for `env_id` (their `max_n_rand_traj`,
    /// `max_horizon` and temperature).
    pub fn authors_code(env_id: &str) -> PlannerConfig {
        let authors = PlannerConfig::authors(env_id);
        let Selection::FirstActionSoftmin { temperature } = authors.selection else {
            unreachable!("the authors' preset selects by first action")
        };
        PlannerConfig {
            selection: Selection::AuthorsCode { temperature },
            ..authors
        }
    }

    /// The settings with selection temperature `t`: Algorithm 1's argmin becomes its
    /// softmin at `t`; a planner that draws by softmin already draws at `t` instead. This
    /// is what a temperature means wherever one is given (`--softmin T`, Python's
    /// `temperature=`).
    pub fn with_temperature(self, t: f64) -> PlannerConfig {
        let selection = match self.selection {
            Selection::Argmin | Selection::Softmin { .. } => Selection::Softmin { temperature: t },
            Selection::FirstActionSoftmin { .. } => {
                Selection::FirstActionSoftmin { temperature: t }
            }
            Selection::AuthorsCode { .. } => Selection::AuthorsCode { temperature: t },
        };
        PlannerConfig { selection, ..self }
    }

    /// The settings of `preset` for planning with ρ (its env, its actions, and the scale of
    /// its data) with `overrides` over them (each names a setting under `planner`:
    /// `planner.horizon`; precedence as [`crate::settings::resolve`]; a temperature,
    /// [`TEMPERATURE`], as [`PlannerConfig::with_temperature`]), checked for ρ's actions,
    /// every error naming the override that gave the setting.
    ///
    /// **The horizon, when none is given**: Algorithm 1's presets (`paper`, `softmin`) look
    /// ahead [`auto_horizon`] steps, from how many steps separate two states of ρ's data;
    /// the paper's H = 5 on every env of the paper (their data are 4 to 33 steps across),
    /// longer where the time step is fine. The authors' presets keep their own.
    pub fn resolve(
        preset: PlannerPreset,
        rho: &crate::dynamics::DynamicsSpec,
        overrides: &crate::settings::Overrides,
    ) -> Result<PlannerConfig> {
        /// The planner's settings where every front end names them: under `planner`.
        #[derive(Serialize, Deserialize)]
        #[serde(deny_unknown_fields)]
        struct Section {
            planner: PlannerConfig,
        }
        let mut planner = preset.config(&rho.env_id);
        let sets = |name: &str| {
            overrides.layers().iter().any(
                |l| matches!(l, crate::settings::Layer::Set { setting, .. } if setting == name),
            )
        };
        if sets(TEMPERATURE) && planner.selection == Selection::Argmin {
            planner = planner.with_temperature(1.0);
        }
        if matches!(
            preset,
            PlannerPreset::Paper | PlannerPreset::Softmin | PlannerPreset::Cem
        ) && !sets(HORIZON)
        {
            if let Some(across) = rho.steps_across {
                planner.horizon = auto_horizon(planner.horizon, across);
            }
        }
        let section = crate::settings::resolve(&Section { planner }, overrides, |s| {
            s.planner.validate(rho.n_actions)
        })?;
        Ok(section.planner)
    }

    /// Check the settings for `n_actions` actions (and the graph's, if any).
    pub fn validate(&self, n_actions: usize) -> Result<()> {
        if let Some(graph) = &self.graph {
            graph.validate()?;
        }
        if let Some(cem) = &self.cem {
            cem.validate()?;
        }
        if self.n_sequences == 0 {
            return Err(MadError::setting(
                "planner.n_sequences",
                "must be at least 1",
            ));
        }
        if self.horizon == 0 {
            return Err(MadError::setting("planner.horizon", "must be at least 1"));
        }
        if n_actions == 0 {
            return Err(MadError::setting(
                "n_actions",
                "the planner needs at least one action",
            ));
        }
        // Every sequence scored, times the wider of the horizon and the action count (the
        // buffers' sizes), must fit the bound, checked before anything is allocated.
        let rows = match (self.selection, self.n_continuations()) {
            (Selection::AuthorsCode { .. }, _) => Some(n_actions),
            (_, None) => Some(self.n_sequences),
            (_, Some(c)) => n_actions.checked_mul(c),
        };
        if rows
            .and_then(|r| r.checked_mul(self.horizon.saturating_add(1).max(n_actions)))
            .is_none_or(|entries| entries > MAX_PLAN_ENTRIES)
        {
            // Name the setting that makes it too many: the horizon when it is the wider
            // factor (a huge `--horizon` alone is not the sequences' fault).
            let setting =
                if self.horizon.saturating_add(1) > n_actions && self.horizon > self.n_sequences {
                    "planner.horizon"
                } else {
                    "planner.n_sequences"
                };
            return Err(MadError::setting(
                setting,
                format!(
                    "{} sequences of horizon {} over {} actions are too many to plan over: \
                     the sequences times the wider of H + 1 and the action count must be at \
                     most {MAX_PLAN_ENTRIES} (`mad::limits::MAX_PLAN_ENTRIES`); lower \
                     planner.n_sequences or planner.horizon",
                    self.n_sequences, self.horizon, n_actions
                ),
            ));
        }
        let distinct =
            |steps: usize| (n_actions as f64).powi(i32::try_from(steps).unwrap_or(i32::MAX));
        match self.selection {
            Selection::Argmin => {}
            Selection::Softmin { temperature }
            | Selection::FirstActionSoftmin { temperature }
            | Selection::AuthorsCode { temperature } => {
                if !(temperature.is_finite() && temperature > 0.0) {
                    return Err(MadError::setting(
                        "planner.selection.temperature",
                        format!("must be > 0, got {temperature}"),
                    ));
                }
            }
        }
        if !self.without_replacement {
            return Ok(());
        }
        if let Selection::AuthorsCode { .. } = self.selection {
            return Err(MadError::setting(
                "planner.without_replacement",
                "has no effect with authors_code: only the first sampled continuation counts; leave it off",
            ));
        }
        if let Selection::FirstActionSoftmin { .. } = self.selection {
            // With H = 1 the one (empty) continuation is trivially distinct.
            let steps = self.horizon - 1;
            if steps > 0 && distinct(steps) < self.n_sequences as f64 {
                return Err(MadError::setting(
                    "planner.without_replacement",
                    format!(
                        "{} distinct continuations of {} actions over {} steps (horizon {} less the first action) do not exist; lower n_sequences or sample with replacement",
                        self.n_sequences, n_actions, steps, self.horizon
                    ),
                ));
            }
        } else if distinct(self.horizon) < self.n_sequences as f64 {
            return Err(MadError::setting(
                "planner.without_replacement",
                format!(
                    "{} distinct sequences of {} actions over horizon {} do not exist; lower n_sequences or sample with replacement",
                    self.n_sequences, n_actions, self.horizon
                ),
            ));
        }
        Ok(())
    }

    /// The continuations that follow each first action (`first_action_softmin`; one empty
    /// one when H = 1), or `None` for Algorithm 1's sampling.
    fn n_continuations(&self) -> Option<usize> {
        match self.selection {
            Selection::FirstActionSoftmin { .. } if self.horizon == 1 => Some(1),
            Selection::FirstActionSoftmin { .. } => Some(self.n_sequences),
            Selection::Argmin | Selection::Softmin { .. } | Selection::AuthorsCode { .. } => None,
        }
    }
}

/// The planner with its buffers. A decision reuses them; what still allocates per decision
/// is encoding the state (a small matrix) and the set of drawn codes when sampling without
/// replacement.
#[derive(Debug)]
pub struct PlanDist {
    config: PlannerConfig,
    n_actions: usize,
    /// The scored sequences, `sequences[n * H + h]`: N sampled ones, or with
    /// `first_action_softmin` sequence `a * C + c` is first action `a` then continuation `c`
    /// (C continuations).
    sequences: Vec<usize>,
    /// `first_action_softmin`: the sampled continuations, `continuations[c * (H − 1) + h]`.
    continuations: Vec<usize>,
    /// Distinct prefixes of the current depth: `prefix_rows[parent * n_actions + action]`
    /// is the new row of that prefix (or `usize::MAX`); parents are rows of the previous
    /// depth, so no more than the sequences deduplicated (the sequences, or with
    /// `first_action_softmin` the continuations).
    prefix_rows: Vec<usize>,
    /// The prefix tree's new nodes at the current depth (`first_action_softmin`: of the
    /// continuations alone).
    tree_parents: Vec<usize>,
    tree_actions: Vec<usize>,
    /// Each deduplicated sequence's (or continuation's) node at the current depth.
    seq_row: Vec<usize>,
    /// ρ's batch at the current depth: each row's parent row and action.
    parents: Vec<usize>,
    parent_actions: Vec<usize>,
    z: Matrix<f32>,
    z_next: Matrix<f32>,
    row_cost: Vec<f32>,
    cost: Vec<f32>,
    /// The best score among the sequences that begin with each action (∞ where none does).
    action_cost: Vec<f32>,
    /// Softmin's weights.
    weights: Vec<f64>,
    goal_codes: Matrix<f32>,
}

impl PlanDist {
    /// A planner over `n_actions` actions (ρ's planning actions, by index).
    pub fn new(config: PlannerConfig, n_actions: usize) -> Result<Self> {
        config.validate(n_actions)?;
        let h = config.horizon;
        // Algorithm 1 deduplicates its N sequences; the authors' planner its C continuations;
        // their code's planner scores one sequence per first action, of H + 1 actions.
        let (n_rows, len, deduplicated, continuations) =
            match (config.selection, config.n_continuations()) {
                (Selection::AuthorsCode { .. }, _) => (n_actions, h + 1, 0, h),
                (_, None) => (config.n_sequences, h, config.n_sequences, 0),
                (_, Some(c)) => (n_actions * c, h, c, c * (h - 1)),
            };
        Ok(PlanDist {
            config,
            n_actions,
            sequences: vec![0; n_rows * len],
            continuations: vec![0; continuations],
            prefix_rows: vec![usize::MAX; deduplicated * n_actions],
            tree_parents: Vec::new(),
            tree_actions: Vec::new(),
            seq_row: vec![0; deduplicated],
            parents: Vec::new(),
            parent_actions: Vec::new(),
            z: Matrix::default(),
            z_next: Matrix::default(),
            row_cost: Vec::new(),
            cost: vec![0.0; n_rows],
            action_cost: vec![f32::INFINITY; n_actions],
            weights: Vec::new(),
            goal_codes: Matrix::default(),
        })
    }

    /// The settings.
    pub fn config(&self) -> &PlannerConfig {
        &self.config
    }

    /// Set the goal set (observations, row-major; at least one) for the next decisions.
    pub fn set_goals(&mut self, embedding: &mut Embedding, goals: &[f32]) -> Result<()> {
        if goals.is_empty() {
            return Err(MadError::input("the goal set", "is empty"));
        }
        self.goal_codes = embedding.encode(goals)?;
        Ok(())
    }

    /// The goal set's codes.
    fn goal_codes(&self) -> &Matrix<f32> {
        &self.goal_codes
    }

    /// Plan toward `target`'s codes (the graph planner's subgoal) in the next decisions.
    fn set_target(&mut self, target: Target<'_>) {
        match target {
            Target::Goal(codes) => self.goal_codes.copy_from(codes),
            Target::Waypoint(code) => {
                self.goal_codes.reshape(1, code.len());
                self.goal_codes.as_mut_slice().copy_from_slice(code);
            }
        }
    }

    /// Distance from latent `z` to the nearest goal.
    fn goal_distance(&self, embedding: &Embedding, z: &[f32]) -> f32 {
        nearest_goal(embedding, z, &self.goal_codes)
    }

    /// Run ρ on the batch `parents` / `parent_actions` from the rows of `z`, and score
    /// every new row by its distance to the nearest goal (`row_cost`).
    fn step_and_score(&mut self, embedding: &Embedding, dynamics: &mut LatentDynamics) {
        // One batched step of ρ over the distinct prefixes; the z-branch runs once per
        // parent (a row of the previous depth), the head once per child.
        let stepped = dynamics.step_tree(&self.z, &self.parents, &self.parent_actions);
        self.z_next.copy_from(stepped);
        std::mem::swap(&mut self.z, &mut self.z_next);
        self.row_cost.clear();
        for r in 0..self.z.rows() {
            let c = self.goal_distance(embedding, self.z.row(r));
            self.row_cost.push(c);
        }
    }

    /// One decision: the action to take in state `obs` (the goals set by
    /// [`PlanDist::set_goals`]). Returns the chosen action's index and its score: its
    /// sequence's, or with `first_action_softmin` the first action's (its best sequence's).
    pub fn decide(
        &mut self,
        embedding: &mut Embedding,
        dynamics: &mut LatentDynamics,
        obs: &[f32],
        rng: &mut Rng,
    ) -> Result<(usize, f32)> {
        let z0 = embedding.encode(obs)?;
        Ok(self.decide_from(embedding, dynamics, &z0, rng))
    }

    /// One decision from the state whose code is `z0` (one row), toward the goal codes
    /// set: [`PlanDist::decide`] after encoding.
    fn decide_from(
        &mut self,
        embedding: &Embedding,
        dynamics: &mut LatentDynamics,
        z0: &Matrix<f32>,
        rng: &mut Rng,
    ) -> (usize, f32) {
        let start_cost = self.goal_distance(embedding, z0.row(0));
        self.cost.fill(start_cost);
        self.z.copy_from(z0);
        match self.config.selection {
            Selection::Argmin => {
                self.unroll_sequences(embedding, dynamics, rng);
                let chosen = argmin(&self.cost);
                (
                    self.sequences[chosen * self.config.horizon],
                    self.cost[chosen],
                )
            }
            Selection::Softmin { temperature } => {
                self.unroll_sequences(embedding, dynamics, rng);
                let chosen = softmin(&self.cost, temperature, &mut self.weights, rng);
                (
                    self.sequences[chosen * self.config.horizon],
                    self.cost[chosen],
                )
            }
            Selection::FirstActionSoftmin { temperature } => {
                self.unroll_first_actions(embedding, dynamics, rng);
                let action = softmin(&self.action_cost, temperature, &mut self.weights, rng);
                (action, self.action_cost[action])
            }
            Selection::AuthorsCode { temperature } => {
                self.unroll_authors_code(embedding, dynamics, rng);
                let action = softmin(&self.action_cost, temperature, &mut self.weights, rng);
                (action, self.action_cost[action])
            }
        }
    }

    /// The scores of the authors' code (see the module docs): each first action's next
    /// latent, then one continuation of H actions through ρ's raw output, all first
    /// actions in one batch per depth.
    fn unroll_authors_code(
        &mut self,
        embedding: &Embedding,
        dynamics: &mut LatentDynamics,
        rng: &mut Rng,
    ) {
        let (h, a) = (self.config.horizon, self.n_actions);
        sample_multiset(&mut self.continuations, a, rng);
        for first in 0..a {
            let s = first * (h + 1);
            self.sequences[s] = first;
            self.sequences[s + 1..s + h + 1].copy_from_slice(&self.continuations);
        }
        // z₁ = z + f(z, a) for every first action a; their sum starts at d̂(z₁, g).
        self.parents.clear();
        self.parents.resize(a, 0);
        self.parent_actions.clear();
        self.parent_actions.extend(0..a);
        self.step_and_score(embedding, dynamics);
        self.cost.copy_from_slice(&self.row_cost);
        // w_{k+1} = f(w_k, c_{k+1}): row r continues row r of the previous depth.
        self.parents.clear();
        self.parents.extend(0..a);
        for k in 0..h {
            self.parent_actions.clear();
            self.parent_actions.resize(a, self.continuations[k]);
            let raw = dynamics.raw_step_tree(&self.z, &self.parents, &self.parent_actions);
            self.z_next.copy_from(raw);
            std::mem::swap(&mut self.z, &mut self.z_next);
            for r in 0..a {
                self.cost[r] += self.goal_distance(embedding, self.z.row(r));
            }
        }
        self.action_cost.copy_from_slice(&self.cost);
    }

    /// Algorithm 1's scores: N sampled sequences, unrolled with prefix sharing, from the
    /// start state in `z` and its cost in `cost`.
    fn unroll_sequences(
        &mut self,
        embedding: &Embedding,
        dynamics: &mut LatentDynamics,
        rng: &mut Rng,
    ) {
        let (n, h, a) = (self.config.n_sequences, self.config.horizon, self.n_actions);
        sample(
            &mut self.sequences,
            n,
            h,
            a,
            self.config.without_replacement,
            rng,
        );
        self.seq_row.fill(0);
        let mut n_prev = 1;
        for depth in 0..h {
            extend_tree(
                &mut self.prefix_rows[..n_prev * a],
                &mut self.tree_parents,
                &mut self.tree_actions,
                &mut self.seq_row,
                &self.sequences,
                h,
                depth,
                a,
            );
            n_prev = self.tree_parents.len();
            std::mem::swap(&mut self.parents, &mut self.tree_parents);
            std::mem::swap(&mut self.parent_actions, &mut self.tree_actions);
            self.step_and_score(embedding, dynamics);
            for s in 0..n {
                self.cost[s] += self.row_cost[self.seq_row[s]];
            }
        }
        self.action_cost.fill(f32::INFINITY);
        for s in 0..n {
            let first = &mut self.action_cost[self.sequences[s * h]];
            *first = first.min(self.cost[s]);
        }
    }

    /// The authors' scores: every first action followed by the same C sampled
    /// continuations; a first action's score is its best sequence's. The continuations'
    /// prefix tree is built once, and each depth runs ρ on every first action times its
    /// distinct continuation prefixes.
    fn unroll_first_actions(
        &mut self,
        embedding: &Embedding,
        dynamics: &mut LatentDynamics,
        rng: &mut Rng,
    ) {
        let (h, a) = (self.config.horizon, self.n_actions);
        let c = self.seq_row.len();
        let len = h - 1;
        if len > 0 {
            sample(
                &mut self.continuations,
                c,
                len,
                a,
                self.config.without_replacement,
                rng,
            );
        }
        for first in 0..a {
            for k in 0..c {
                let s = (first * c + k) * h;
                self.sequences[s] = first;
                self.sequences[s + 1..s + h]
                    .copy_from_slice(&self.continuations[k * len..(k + 1) * len]);
            }
        }
        // Depth 0: one child of the start per first action.
        self.parents.clear();
        self.parents.resize(a, 0);
        self.parent_actions.clear();
        self.parent_actions.extend(0..a);
        self.step_and_score(embedding, dynamics);
        for (first, costs) in self.cost.chunks_exact_mut(c).enumerate() {
            for cost in costs {
                *cost += self.row_cost[first];
            }
        }
        // Deeper: row `first * K + k` is first action `first` then the continuation
        // prefix tree's node k (K nodes at this depth); its parent is row
        // `first * K_prev + parent(k)` of the previous depth.
        self.seq_row.fill(0);
        let mut n_prev = 1;
        for depth in 0..len {
            extend_tree(
                &mut self.prefix_rows[..n_prev * a],
                &mut self.tree_parents,
                &mut self.tree_actions,
                &mut self.seq_row,
                &self.continuations,
                len,
                depth,
                a,
            );
            let n_nodes = self.tree_parents.len();
            self.parents.clear();
            self.parent_actions.clear();
            for first in 0..a {
                self.parents
                    .extend(self.tree_parents.iter().map(|&p| first * n_prev + p));
                self.parent_actions.extend_from_slice(&self.tree_actions);
            }
            self.step_and_score(embedding, dynamics);
            for (first, costs) in self.cost.chunks_exact_mut(c).enumerate() {
                let rows = &self.row_cost[first * n_nodes..(first + 1) * n_nodes];
                for (cost, &node) in costs.iter_mut().zip(&self.seq_row) {
                    *cost += rows[node];
                }
            }
            n_prev = n_nodes;
        }
        for (best, costs) in self.action_cost.iter_mut().zip(self.cost.chunks_exact(c)) {
            *best = costs.iter().copied().fold(f32::INFINITY, f32::min);
        }
    }

    /// The scores of the last decision's sequences (one per row of
    /// [`PlanDist::sequences`]).
    pub fn scores(&self) -> &[f32] {
        &self.cost
    }

    /// The last decision's best score among the sequences that begin with each action
    /// (∞ for an action no sampled sequence begins with): with `first_action_softmin`,
    /// the scores the first action is drawn by.
    pub fn action_scores(&self) -> &[f32] {
        &self.action_cost
    }

    /// The last decision's sequences, `scores().len() × horizon`: N sampled ones, or with
    /// `first_action_softmin` every first action times the C continuations (sequence
    /// `a * C + c`; C = N, or 1 when H = 1).
    pub fn sequences(&self) -> &[usize] {
        &self.sequences
    }
}

/// Draw one multiset of `out.len()` actions from `0..n_actions`, uniformly among all such
/// multisets, into `out` in non-decreasing order: one element of
/// `combinations_with_replacement(range(n_actions), len)`, as `random.sample` draws it.
/// By stars and bars, a multiset of H among A is an H-subset {s₁ < … < s_H} of
/// 0..A + H − 1 (element i is s_i − i), and the subset is drawn by Floyd's algorithm.
fn sample_multiset(out: &mut [usize], n_actions: usize, rng: &mut Rng) {
    let h = out.len();
    let m = n_actions + h - 1;
    let mut chosen = std::collections::BTreeSet::new();
    for j in m - h..m {
        let t = rng.random_range(0..=j);
        if !chosen.insert(t) {
            chosen.insert(j);
        }
    }
    for (i, (o, s)) in out.iter_mut().zip(chosen).enumerate() {
        *o = s - i;
    }
}

/// Draw `n` sequences of `len` actions from `0..n_actions` into `out` (`out[k * len + s]`):
/// each action uniform, or distinct sequences (validation guarantees n_actions^len ≥ n).
fn sample(
    out: &mut [usize],
    n: usize,
    len: usize,
    n_actions: usize,
    without_replacement: bool,
    rng: &mut Rng,
) {
    let a = n_actions;
    if !without_replacement {
        for x in out.iter_mut() {
            *x = rng.random_range(0..a);
        }
        return;
    }
    match u32::try_from(len)
        .ok()
        .and_then(|h| (a as u64).checked_pow(h))
    {
        Some(total) => {
            // Distinct sequences: draw indices in [0, a^len) without replacement
            // (rejection is cheap since validation guarantees a^len ≥ n), decode base a.
            let mut seen = std::collections::HashSet::with_capacity(n);
            let mut k = 0;
            while k < n {
                let code = rng.random_range(0..total);
                if seen.insert(code) {
                    let mut c = code;
                    for s in (0..len).rev() {
                        out[k * len + s] = (c % a as u64) as usize;
                        c /= a as u64;
                    }
                    k += 1;
                }
            }
        }
        None => {
            // More sequences than a u64 can number: draw each uniformly and redraw
            // the (astronomically rare) repeats.
            let mut k = 0;
            while k < n {
                for s in 0..len {
                    out[k * len + s] = rng.random_range(0..a);
                }
                let new = &out[k * len..(k + 1) * len];
                if (0..k).all(|j| &out[j * len..(j + 1) * len] != new) {
                    k += 1;
                }
            }
        }
    }
}

/// One depth of the prefix tree over `sequences` (`len` actions each): the distinct
/// (node of the previous depth, action at `depth`) pairs, in first-seen order, as new
/// nodes (`parents`, `actions`); `rows[s]` moves from sequence s's node at the previous
/// depth to its new one. `prefix_rows` covers the previous depth's nodes.
#[allow(clippy::too_many_arguments)]
fn extend_tree(
    prefix_rows: &mut [usize],
    parents: &mut Vec<usize>,
    actions: &mut Vec<usize>,
    rows: &mut [usize],
    sequences: &[usize],
    len: usize,
    depth: usize,
    n_actions: usize,
) {
    prefix_rows.fill(usize::MAX);
    parents.clear();
    actions.clear();
    for (s, row) in rows.iter_mut().enumerate() {
        let (parent, action) = (*row, sequences[s * len + depth]);
        let slot = &mut prefix_rows[parent * n_actions + action];
        if *slot == usize::MAX {
            *slot = parents.len();
            parents.push(parent);
            actions.push(action);
        }
        *row = *slot;
    }
}

/// The index of the lowest score (the first of ties).
fn argmin(scores: &[f32]) -> usize {
    (1..scores.len()).fold(0, |best, i| if scores[i] < scores[best] { i } else { best })
}

/// An error unless `dataset` (named `what`) is of φ's env and observation width: the
/// planners that read the data (the graph's waypoints, CEM's guidance) encode its rows.
fn check_dataset(embedding: &Embedding, dataset: &Dataset, what: &str) -> Result<()> {
    let pair = format!("{what} and the embedding");
    if dataset.meta.env_id != embedding.spec.env_id {
        return Err(MadError::mismatch(
            pair,
            format!(
                "the dataset is of {} but the embedding was trained on {}",
                dataset.meta.env_id, embedding.spec.env_id
            ),
        ));
    }
    if dataset.obs_dim() != embedding.spec.obs_dim {
        return Err(MadError::mismatch(
            pair,
            format!(
                "the dataset's observations have {} values, the embedding takes {}",
                dataset.obs_dim(),
                embedding.spec.obs_dim
            ),
        ));
    }
    Ok(())
}

/// φ of `dataset`'s `rows`, `[rows.len(), latent]`, encoded
/// [`GRAPH_ENCODE_BATCH`](crate::limits::GRAPH_ENCODE_BATCH) rows at a time so that the
/// batch's buffers stay bounded whatever the dataset.
fn encode_rows(
    embedding: &mut Embedding,
    dataset: &Dataset,
    rows: &[usize],
) -> Result<Matrix<f32>> {
    use crate::limits::GRAPH_ENCODE_BATCH;
    let dim = embedding.dim();
    let mut codes = Matrix::<f32>::zeros(rows.len(), dim);
    let mut batch = Vec::with_capacity(GRAPH_ENCODE_BATCH.min(rows.len()) * dataset.obs_dim());
    for (b, chunk) in rows.chunks(GRAPH_ENCODE_BATCH).enumerate() {
        batch.clear();
        for &r in chunk {
            batch.extend_from_slice(dataset.observation(r));
        }
        let z = embedding.encode(&batch)?;
        let at = b * GRAPH_ENCODE_BATCH * dim;
        codes.as_mut_slice()[at..at + chunk.len() * dim].copy_from_slice(z.as_slice());
    }
    Ok(codes)
}

/// d̂ from the code `z` to the nearest of `goals`' codes: what every planner scores a state
/// by.
fn nearest_goal(embedding: &Embedding, z: &[f32], goals: &Matrix<f32>) -> f32 {
    (0..goals.rows())
        .map(|g| embedding.distance(z, goals.row(g)))
        .fold(f32::INFINITY, f32::min)
}

/// Draw an index with probability ∝ exp(−score / temperature), from one uniform draw of
/// `rng` (`weights` is a reused buffer).
fn softmin(scores: &[f32], temperature: f64, weights: &mut Vec<f64>, rng: &mut Rng) -> usize {
    let min = scores.iter().copied().fold(f32::INFINITY, f32::min);
    weights.clear();
    weights.extend(
        scores
            .iter()
            .map(|&c| (-(f64::from(c - min)) / temperature).exp()),
    );
    let total: f64 = weights.iter().sum();
    let mut u = rng.random::<f64>() * total;
    let mut pick = scores.len() - 1;
    for (i, wi) in weights.iter().enumerate() {
        if u < *wi {
            pick = i;
            break;
        }
        u -= wi;
    }
    pick
}

/// Plan-Dist as a goal-reaching policy: the planner with its frozen φ and ρ, and with a
/// graph config, the graph its subgoals come from.
#[derive(Debug)]
pub struct PlanDistPolicy {
    /// The planner.
    pub planner: PlanDist,
    /// φ.
    pub embedding: Embedding,
    /// ρ.
    pub dynamics: LatentDynamics,
    /// The graph planner's waypoints, edges and cost-to-go, when the config has a graph.
    graph: Option<GraphPlanner>,
    /// The cross-entropy method's state, when the config has one.
    cem: Option<Cem>,
}

impl PlanDistPolicy {
    /// Check that φ and ρ belong together and build the planner.
    ///
    /// # Errors
    /// φ and ρ that do not belong together, invalid settings, or a graph config: the
    /// graph planner's waypoints come from a dataset ([`PlanDistPolicy::with_dataset`]).
    pub fn new(
        config: PlannerConfig,
        embedding: Embedding,
        dynamics: LatentDynamics,
    ) -> Result<Self> {
        if config.graph.is_some() {
            return Err(MadError::setting(
                "planner.graph",
                "the graph planner draws its waypoints from a dataset, and none was given: \
                 give the dataset φ and ρ were trained on, or plan without a graph",
            ));
        }
        if config.cem.is_some_and(|c| c.guide > 0) {
            return Err(MadError::setting(
                "planner.cem.guide",
                "dataset guidance replays the dataset's action sequences, and none was given: \
                 give the dataset φ and ρ were trained on, or set guide to 0",
            ));
        }
        Self::checked(config, embedding, dynamics)
    }

    /// [`PlanDistPolicy::new`] for any config, a graph one included: its waypoints are
    /// drawn from `dataset` (the data φ and ρ were trained on), the candidate subsample
    /// and the first waypoint from `rng`. Without a graph the dataset is not read.
    ///
    /// # Errors
    /// As [`PlanDistPolicy::new`] (a graph config aside), and a dataset of another env or
    /// observation width than φ's.
    pub fn with_dataset(
        config: PlannerConfig,
        embedding: Embedding,
        dynamics: LatentDynamics,
        dataset: &Dataset,
        rng: &mut Rng,
    ) -> Result<Self> {
        let mut policy = Self::checked(config, embedding, dynamics)?;
        if let Some(g) = &config.graph {
            policy.graph = Some(GraphPlanner::build(g, &mut policy.embedding, dataset, rng)?);
        }
        if let Some(cem) = &mut policy.cem {
            if config.cem.is_some_and(|c| c.guide > 0) {
                cem.guide_with(&mut policy.embedding, dataset, rng)?;
            }
        }
        Ok(policy)
    }

    /// Hand the next decision's CEM `sequences` to try ([`Cem::hint`]), `k × H × dim`
    /// actions; set after the episode's start, which forgets them.
    ///
    /// # Errors
    /// A planner without CEM, and [`Cem::hint`]'s.
    pub fn hint(&mut self, sequences: &[f32]) -> Result<()> {
        match &mut self.cem {
            Some(cem) => cem.hint(sequences),
            None => Err(MadError::setting(
                "planner",
                "hinted action sequences are draws of the cross-entropy method: plan with cem or graph-cem",
            )),
        }
    }

    /// The graph's figures (build and decisions so far), with a graph config.
    pub fn graph_stats(&self) -> Option<GraphStats> {
        self.graph.as_ref().map(GraphPlanner::stats)
    }

    /// The graph planner, with a graph config.
    pub fn graph(&self) -> Option<&GraphPlanner> {
        self.graph.as_ref()
    }

    /// φ and ρ checked against each other, and the planner (no graph yet).
    fn checked(
        config: PlannerConfig,
        embedding: Embedding,
        dynamics: LatentDynamics,
    ) -> Result<Self> {
        if embedding.spec.env_id != dynamics.spec.env_id {
            return Err(MadError::mismatch(
                "the embedding and the dynamics model",
                format!(
                    "the embedding is for {} but the dynamics model for {}",
                    embedding.spec.env_id, dynamics.spec.env_id
                ),
            ));
        }
        if embedding.dim() != dynamics.spec.latent_dim {
            return Err(MadError::mismatch(
                "the embedding and the dynamics model",
                format!(
                    "the embedding has {} dimensions but the dynamics model was trained on {}; train ρ on this φ",
                    embedding.dim(),
                    dynamics.spec.latent_dim
                ),
            ));
        }
        dynamics.check_embedding(&embedding)?;
        let planner = PlanDist::new(config, dynamics.spec.n_actions)?;
        let cem = match config.cem {
            Some(c) => Some(Cem::new(c, config.horizon, &dynamics)?),
            None => None,
        };
        Ok(PlanDistPolicy {
            planner,
            embedding,
            dynamics,
            graph: None,
            cem,
        })
    }
}

impl Policy for PlanDistPolicy {
    fn name(&self) -> String {
        "plan-dist".into()
    }
    /// φ's env and observation width, and ρ's planning actions.
    fn trained_for(&self) -> Option<TrainedFor> {
        Some(TrainedFor {
            env_id: self.embedding.spec.env_id.clone(),
            obs_dim: self.embedding.spec.obs_dim,
            actions: match &self.dynamics.spec.action_input {
                crate::dynamics::ActionInput::OneHot => {
                    TrainedActions::Space(mad_envs::Space::Discrete {
                        n: self.dynamics.spec.n_actions,
                    })
                }
                crate::dynamics::ActionInput::Raw { candidates, .. } => {
                    TrainedActions::Candidates(candidates.clone())
                }
            },
        })
    }
    fn start_episode(&mut self, start: &EpisodeStart<'_>) -> Result<()> {
        let goal = start
            .goal
            .ok_or_else(|| MadError::input("Plan-Dist", "needs a goal for every episode"))?;
        self.planner.set_goals(&mut self.embedding, goal)?;
        if let Some(graph) = &mut self.graph {
            graph.start_episode();
            graph.set_goal(&self.embedding, goal, self.planner.goal_codes());
        }
        if let Some(cem) = &mut self.cem {
            cem.reset();
        }
        Ok(())
    }
    /// The first action of the chosen sequence: `SpaceSample::Discrete` for a one-hot
    /// model, the candidate vector (`SpaceSample::Continuous`) for a raw one. With a
    /// graph, the sequences are planned toward this step's subgoal.
    fn act(&mut self, obs: &[f32], rng: &mut Rng) -> Result<SpaceSample> {
        if let Some(cem) = &mut self.cem {
            let z0 = self.embedding.encode(obs)?;
            let target = match &mut self.graph {
                Some(graph) => graph.aim(&self.embedding, obs, z0.row(0)),
                None => Target::Goal(self.planner.goal_codes()),
            };
            let action = cem.decide(&self.embedding, &mut self.dynamics, &z0, target, rng)?;
            return Ok(SpaceSample::Continuous(action));
        }
        let action = match &mut self.graph {
            None => {
                self.planner
                    .decide(&mut self.embedding, &mut self.dynamics, obs, rng)?
                    .0
            }
            Some(graph) => {
                let z0 = self.embedding.encode(obs)?;
                self.planner
                    .set_target(graph.aim(&self.embedding, obs, z0.row(0)));
                self.planner
                    .decide_from(&self.embedding, &mut self.dynamics, &z0, rng)
                    .0
            }
        };
        Ok(self.dynamics.action(action))
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_horizon_from_the_data_keeps_the_papers_on_its_envs_and_grows_with_the_scale() {
        use super::auto_horizon;
        // The paper's envs are 4 to 33 steps across: H = 5, as Algorithm 1 is written.
        for across in [3.8, 6.9, 24.8, 32.4, 42.3] {
            assert_eq!(auto_horizon(5, across), 5, "{across}");
        }
        assert_eq!(auto_horizon(5, 240.0), 30);
        assert_eq!(auto_horizon(5, 1e9), super::MAX_AUTO_HORIZON);
        assert_eq!(auto_horizon(5, f64::NAN), 5);
        assert_eq!(auto_horizon(80, 240.0), 80, "never below the preset's");
    }
}
