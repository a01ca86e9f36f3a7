//! Offline trajectory datasets: the reward-free data the paper learns everything from.
//!
//! A [`Dataset`] keeps every trajectory in flat arrays, one row per observation, laid out
//! as OGBench lays out its files: trajectory `k` occupies rows `ends[k - 1]..ends[k]` (from
//! 0 for the first; [`Dataset::rows`]), its T + 1 observations; rows before the last carry
//! the action taken and the reward received there; the last row's action and reward are
//! padding (zero). Pair sampling indexes these arrays arithmetically, and loading allocates
//! each array once.
//!
//! * [`npz`]: the on-disk format (an `.npz` archive that NumPy opens directly) and the
//!   OGBench importer;
//! * [`collect`]: data collection with any [`crate::policy::Policy`];
//! * [`stats`]: the paper's Table 1 statistics;
//! * [`consistency`]: replaying every recorded transition in an env, to test that the data
//!   comes from it (or to measure how far another env is from it);
//! * [`pairs`]: every pair (s_i, s_j, j − i) of every trajectory, indexed arithmetically —
//!   the embedding's training pairs and GCSL's hindsight relabelling alike;
//! * [`sum_tree`], [`pair_sampler`], [`replay`]: prioritized replay over pairs, and replay
//!   buffers of transitions for the learning agents.

pub mod authors;
pub mod collect;
pub mod consistency;
pub mod npy;
pub mod npz;
pub mod pair_sampler;
pub mod pairs;
pub mod replay;
pub mod stats;
pub mod sum_tree;

use crate::error::{MadError, Result};
use mad_envs::{Action, Space};
use serde::{Deserialize, Serialize};

/// Version of the on-disk layout written into every archive's metadata.
pub const FORMAT_VERSION: u32 = 1;

/// Actions, one row per observation row.
#[derive(Debug, Clone, PartialEq)]
pub enum Actions {
    /// Indices of a discrete action space.
    Discrete(Vec<i64>),
    /// Rows of `dim` values of a box action space.
    Continuous {
        /// Values per action.
        dim: usize,
        /// Row-major values.
        values: Vec<f32>,
    },
}

impl Actions {
    /// An empty store shaped for `space`.
    pub fn for_space(space: &Space) -> Actions {
        match space {
            Space::Discrete { .. } => Actions::Discrete(Vec::new()),
            Space::Box { .. } => Actions::Continuous {
                dim: space.flat_dim(),
                values: Vec::new(),
            },
        }
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        match self {
            Actions::Discrete(v) => v.len(),
            Actions::Continuous { dim, values } => values.len() / (*dim).max(1),
        }
    }

    /// Whether there are no rows.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Row `i` as an env action.
    pub fn get(&self, i: usize) -> Action<'_> {
        match self {
            Actions::Discrete(v) => Action::Discrete(v[i] as usize),
            Actions::Continuous { dim, values } => {
                Action::Continuous(&values[i * dim..(i + 1) * dim])
            }
        }
    }

    fn push(&mut self, a: Action<'_>) {
        match (self, a) {
            (Actions::Discrete(v), Action::Discrete(i)) => v.push(i as i64),
            (Actions::Continuous { values, .. }, Action::Continuous(x)) => {
                values.extend_from_slice(x)
            }
            (store, a) => panic!("action {a:?} does not fit the store {store:?}"),
        }
    }

    fn push_padding(&mut self) {
        match self {
            Actions::Discrete(v) => v.push(0),
            Actions::Continuous { dim, values } => values.extend(std::iter::repeat_n(0.0, *dim)),
        }
    }
}

/// Who made a dataset, and how.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Provenance {
    /// The collector, e.g. `random` or `ogbench-import`.
    pub collector: String,
    /// The master seed of the collection, when there was one.
    pub seed: Option<u64>,
    /// The `mad` version that wrote the file.
    pub mad_version: String,
    /// Free-form notes (the source file of an import, the command line, ...).
    #[serde(default)]
    pub notes: String,
}

/// Everything about a dataset except its arrays; stored as JSON inside the archive.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DatasetMeta {
    /// Always `mad-dataset`.
    pub format: String,
    /// [`FORMAT_VERSION`] of the writer.
    pub version: u32,
    /// The environment id (`mad envs`), or `grid:PATH`.
    pub env_id: String,
    /// Observation space.
    pub observation_space: Space,
    /// Action space.
    pub action_space: Space,
    /// Who made it.
    pub provenance: Provenance,
    /// When the env's Box actions were discretized for collection (`--discretize`): the
    /// bins per dimension; the action space above is then the discrete one.
    #[serde(default)]
    pub action_bins: Option<usize>,
}

impl DatasetMeta {
    /// Metadata for data of `env_id` with these spaces.
    pub fn new(
        env_id: &str,
        observation_space: Space,
        action_space: Space,
        provenance: Provenance,
    ) -> Self {
        DatasetMeta {
            format: "mad-dataset".into(),
            version: FORMAT_VERSION,
            env_id: env_id.into(),
            observation_space,
            action_space,
            provenance,
            action_bins: None,
        }
    }
}

/// One trajectory, as a collector builds it: `T + 1` observations, `T` actions and rewards.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    /// Width of an observation.
    pub obs_dim: usize,
    /// `(T + 1) × obs_dim` values.
    pub observations: Vec<f32>,
    /// `T` actions.
    pub actions: Actions,
    /// `T` rewards.
    pub rewards: Vec<f32>,
    /// The last step ended the episode inside the MDP.
    pub terminated: bool,
    /// The last step hit a time limit (or the collector's cut).
    pub truncated: bool,
}

impl Trajectory {
    /// Number of transitions `T`.
    pub fn len(&self) -> usize {
        self.rewards.len()
    }

    /// Whether it holds no transition.
    pub fn is_empty(&self) -> bool {
        self.rewards.is_empty()
    }
}

/// A borrowed trajectory of a [`Dataset`].
#[derive(Debug, Clone, Copy)]
pub struct TrajectoryRef<'a> {
    /// Width of an observation.
    pub obs_dim: usize,
    /// `(T + 1) × obs_dim` values.
    pub observations: &'a [f32],
    /// The dataset row of its first observation (dataset row `r` holds this trajectory's
    /// observation `r - first_row`).
    pub first_row: usize,
    /// `T` rewards.
    pub rewards: &'a [f32],
    /// Ended inside the MDP.
    pub terminated: bool,
    /// Ended by truncation.
    pub truncated: bool,
}

impl TrajectoryRef<'_> {
    /// Number of transitions `T`.
    pub fn len(&self) -> usize {
        self.rewards.len()
    }

    /// Whether it holds no transition.
    pub fn is_empty(&self) -> bool {
        self.rewards.is_empty()
    }

    /// Observation `i` (0 ≤ i ≤ T).
    pub fn observation(&self, i: usize) -> &[f32] {
        &self.observations[i * self.obs_dim..(i + 1) * self.obs_dim]
    }

    /// The sum of the rewards.
    pub fn episode_return(&self) -> f64 {
        self.rewards.iter().map(|&r| f64::from(r)).sum()
    }
}

/// A dataset's arrays in its row layout (see the module docs), moved out by
/// [`Dataset::into_arrays`].
#[derive(Debug, Clone, PartialEq)]
pub struct DatasetArrays {
    /// `rows × obs_dim` observations.
    pub observations: Vec<f32>,
    /// One action per row (padding on each trajectory's last row).
    pub actions: Actions,
    /// One reward per row (0 on each trajectory's last row).
    pub rewards: Vec<f32>,
    /// End row (exclusive) of each trajectory.
    pub ends: Vec<usize>,
    /// Per trajectory: ended inside the MDP.
    pub terminated: Vec<bool>,
    /// Per trajectory: ended by truncation.
    pub truncated: Vec<bool>,
}

/// Trajectories of one environment in flat arrays (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    /// Env id, spaces, provenance.
    pub meta: DatasetMeta,
    obs_dim: usize,
    /// `rows × obs_dim` observations.
    observations: Vec<f32>,
    /// One action per row (padding on each trajectory's last row).
    actions: Actions,
    /// One reward per row (0 on each trajectory's last row).
    rewards: Vec<f32>,
    /// End row (exclusive) of each trajectory; trajectory `k` starts at `ends[k - 1]` (or 0).
    ends: Vec<usize>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
}

impl Dataset {
    /// An empty dataset.
    pub fn new(meta: DatasetMeta) -> Self {
        Dataset {
            obs_dim: meta.observation_space.flat_dim(),
            actions: Actions::for_space(&meta.action_space),
            meta,
            observations: Vec::new(),
            rewards: Vec::new(),
            ends: Vec::new(),
            terminated: Vec::new(),
            truncated: Vec::new(),
        }
    }

    /// Reserve room for `rows` more rows.
    pub fn reserve(&mut self, rows: usize) {
        self.observations.reserve(rows * self.obs_dim);
        self.rewards.reserve(rows);
        match &mut self.actions {
            Actions::Discrete(v) => v.reserve(rows),
            Actions::Continuous { dim, values } => values.reserve(rows * *dim),
        }
    }

    /// Append a trajectory.
    ///
    /// # Errors
    /// If it has no transition, or its widths, lengths or action kind do not match.
    pub fn push(&mut self, t: &Trajectory) -> Result<()> {
        let k = self.ends.len();
        let bad = |reason: String| MadError::input(format!("trajectory {k}:"), reason);
        if t.is_empty() {
            return Err(bad(
                "it has no transition (a trajectory needs at least 2 observations)".into(),
            ));
        }
        if t.obs_dim != self.obs_dim || t.observations.len() != (t.len() + 1) * self.obs_dim {
            return Err(bad(format!(
                "expected {} observations of width {}, got {} values of width {}",
                t.len() + 1,
                self.obs_dim,
                t.observations.len(),
                t.obs_dim
            )));
        }
        if t.actions.len() != t.len() {
            return Err(bad(format!(
                "{} actions for {} rewards",
                t.actions.len(),
                t.len()
            )));
        }
        let same_kind = matches!(
            (&t.actions, &self.actions),
            (Actions::Discrete(_), Actions::Discrete(_))
        ) || matches!(
            (&t.actions, &self.actions),
            (Actions::Continuous { dim: a, .. }, Actions::Continuous { dim: b, .. }) if a == b
        );
        if !same_kind {
            return Err(bad(
                "its actions do not match the dataset's action space".into()
            ));
        }
        self.observations.extend_from_slice(&t.observations);
        for i in 0..t.len() {
            self.actions.push(t.actions.get(i));
        }
        self.actions.push_padding();
        self.rewards.extend_from_slice(&t.rewards);
        self.rewards.push(0.0);
        self.ends.push(self.rewards.len());
        self.terminated.push(t.terminated);
        self.truncated.push(t.truncated);
        Ok(())
    }

    /// Build from flat arrays (used by the readers); checks consistency.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn from_parts(
        meta: DatasetMeta,
        observations: Vec<f32>,
        actions: Actions,
        rewards: Vec<f32>,
        ends: Vec<usize>,
        terminated: Vec<bool>,
        truncated: Vec<bool>,
    ) -> Self {
        let obs_dim = meta.observation_space.flat_dim();
        let rows = rewards.len();
        assert_eq!(
            observations.len(),
            rows * obs_dim,
            "from_parts: observation rows"
        );
        assert_eq!(actions.len(), rows, "from_parts: action rows");
        assert_eq!(ends.last().copied().unwrap_or(0), rows, "from_parts: ends");
        assert!(terminated.len() == ends.len() && truncated.len() == ends.len());
        Dataset {
            meta,
            obs_dim,
            observations,
            actions,
            rewards,
            ends,
            terminated,
            truncated,
        }
    }

    /// Move the arrays out, for a front end that hands them on without copying (the
    /// Python bindings give them to numpy).
    pub fn into_arrays(self) -> (DatasetMeta, DatasetArrays) {
        let arrays = DatasetArrays {
            observations: self.observations,
            actions: self.actions,
            rewards: self.rewards,
            ends: self.ends,
            terminated: self.terminated,
            truncated: self.truncated,
        };
        (self.meta, arrays)
    }

    /// Width of an observation.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Number of trajectories.
    pub fn n_trajectories(&self) -> usize {
        self.ends.len()
    }

    /// Number of rows (observations).
    pub fn n_rows(&self) -> usize {
        self.rewards.len()
    }

    /// Number of transitions (rows minus one per trajectory).
    pub fn n_transitions(&self) -> usize {
        self.n_rows() - self.n_trajectories()
    }

    /// Rows of trajectory `k`.
    pub fn rows(&self, k: usize) -> std::ops::Range<usize> {
        let start = if k == 0 { 0 } else { self.ends[k - 1] };
        start..self.ends[k]
    }

    /// Trajectory `k`.
    pub fn trajectory(&self, k: usize) -> TrajectoryRef<'_> {
        let rows = self.rows(k);
        TrajectoryRef {
            obs_dim: self.obs_dim,
            observations: &self.observations[rows.start * self.obs_dim..rows.end * self.obs_dim],
            first_row: rows.start,
            rewards: &self.rewards[rows.start..rows.end - 1],
            terminated: self.terminated[k],
            truncated: self.truncated[k],
        }
    }

    /// Every trajectory in order.
    pub fn trajectories(&self) -> impl Iterator<Item = TrajectoryRef<'_>> {
        (0..self.n_trajectories()).map(|k| self.trajectory(k))
    }

    /// Observation of dataset row `row`.
    pub fn observation(&self, row: usize) -> &[f32] {
        &self.observations[row * self.obs_dim..(row + 1) * self.obs_dim]
    }

    /// All observations, row-major.
    pub fn observations(&self) -> &[f32] {
        &self.observations
    }

    /// All actions (padding rows included).
    pub fn actions(&self) -> &Actions {
        &self.actions
    }

    /// All rewards (0 on padding rows).
    pub fn rewards(&self) -> &[f32] {
        &self.rewards
    }

    /// Per trajectory: ended inside the MDP.
    pub fn terminated(&self) -> &[bool] {
        &self.terminated
    }

    /// Per trajectory: ended by truncation.
    pub fn truncated(&self) -> &[bool] {
        &self.truncated
    }

    /// End row (exclusive) of each trajectory.
    pub fn ends(&self) -> &[usize] {
        &self.ends
    }

    /// The dataset's content fingerprint: its metadata (as JSON) and every array, so that
    /// the same file, read again, gives the same fingerprint and any other data another.
    /// A run records it ([`crate::run::checkpoint::Inputs`]) and is resumed on no other.
    pub fn fingerprint(&self) -> crate::fingerprint::Fingerprint {
        let mut h = crate::fingerprint::Hasher::new();
        // Metadata of spaces, strings and numbers always serializes.
        let meta = serde_json::to_vec(&self.meta).expect("dataset metadata serializes");
        h.part("meta", &meta).count(self.obs_dim);
        h.f32s("observations", &self.observations);
        match &self.actions {
            Actions::Discrete(v) => {
                h.count(v.len());
                for a in v {
                    h.bytes(&a.to_le_bytes());
                }
            }
            Actions::Continuous { dim, values } => {
                h.count(*dim).f32s("actions", values);
            }
        }
        h.f32s("rewards", &self.rewards).count(self.ends.len());
        for &e in &self.ends {
            h.count(e);
        }
        let flags: Vec<u8> = self
            .terminated
            .iter()
            .chain(&self.truncated)
            .map(|&b| u8::from(b))
            .collect();
        h.part("flags", &flags);
        h.finish()
    }

    /// Bytes held by the arrays.
    pub fn array_bytes(&self) -> usize {
        let actions = match &self.actions {
            Actions::Discrete(v) => v.len() * 8,
            Actions::Continuous { values, .. } => values.len() * 4,
        };
        self.observations.len() * 4 + actions + self.rewards.len() * 4 + self.ends.len() * 10
    }
}
