//! A trained ρ: its spec file beside its weights, and [`LatentDynamics`], frozen for
//! planning.

use super::{ActionInput, DynamicsOutput};
use crate::embedding::Embedding;
use crate::error::{MadError, Result};
use crate::fingerprint::Fingerprint;
use crate::nn::{BranchNet, BranchNetConfig, FrozenBranchNet, Matrix};
use mad_envs::{Rng, Space, SpaceSample};
use rand::SeedableRng;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// What a trained model needs to be used: `dynamics.json` beside its weights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DynamicsSpec {
    /// The env of the data.
    pub env_id: String,
    /// Embedding width.
    pub latent_dim: usize,
    /// Number of actions the planner chooses among: the discrete actions, or the raw
    /// candidates.
    pub n_actions: usize,
    /// Bins per dimension when the env's Box actions were discretized.
    pub action_bins: Option<usize>,
    /// What the action branch reads (`action_input`; absent for one-hot actions, as in
    /// every spec written before raw actions existed).
    #[serde(default, skip_serializing_if = "ActionInput::is_one_hot")]
    pub action_input: ActionInput,
    /// The network.
    pub network: BranchNetConfig,
    /// Direct or residual.
    pub output: DynamicsOutput,
    /// How many steps of its data separate two of its states, as the φ it was trained
    /// with measures them ([`crate::embedding::eval::steps_across`]): what the planner's
    /// horizon is chosen from when none is given. Absent in models written before it was
    /// recorded (the planner then keeps its preset's horizon).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub steps_across: Option<f64>,

    /// The fingerprint of the φ it was trained on ([`crate::embedding::Embedding::fingerprint`]):
    /// ρ predicts that φ's codes and no other's. Absent in models written before it was
    /// recorded, which are then combined with any φ of their env and width.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub embedding: Option<Fingerprint>,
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
        if self.n_actions == 0 {
            return Err("n_actions must be at least 1".into());
        }
        if let Some(s) = self.steps_across {
            if !(s.is_finite() && s > 0.0) {
                return Err(format!("steps_across must be a finite number > 0, got {s}"));
            }
        }
        self.action_input.validate(self.n_actions)?;
        match &self.action_input {
            ActionInput::OneHot if a_in != self.n_actions => {
                return Err(format!(
                    "n_actions is {} but the action branch takes {a_in} inputs",
                    self.n_actions
                ));
            }
            ActionInput::Raw { dim, .. } if a_in != *dim => {
                return Err(format!(
                    "action_input.dim is {dim} but the action branch takes {a_in} inputs"
                ));
            }
            ActionInput::Raw { .. } if self.action_bins.is_some() => {
                return Err(
                    "action_bins is set, but a discretized env has discrete actions, not raw ones"
                        .into(),
                );
            }
            _ => {}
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

/// A trained latent dynamics model, frozen for planning.
#[derive(Debug, Clone)]
pub struct LatentDynamics {
    /// How it was built.
    pub spec: DynamicsSpec,
    net: FrozenBranchNet<f32>,
    /// The trained network as it was saved: what [`LatentDynamics::step_actions`] runs
    /// for actions other than the planning candidates the frozen copy precomputed.
    trained: BranchNet<f32>,
    out: Matrix<f32>,
}

pub(super) fn one_hot(n: usize) -> Matrix<f32> {
    Matrix::from_vec(
        n,
        n,
        (0..n * n)
            .map(|i| if i % (n + 1) == 0 { 1.0 } else { 0.0 })
            .collect(),
    )
}

impl LatentDynamics {
    /// Freeze a trained network, its action branch evaluated once for every planning
    /// action ([`ActionInput::planning_inputs`]).
    pub fn new(spec: DynamicsSpec, net: &BranchNet<f32>) -> Self {
        let frozen = FrozenBranchNet::new(net, &spec.action_input.planning_inputs(spec.n_actions));
        LatentDynamics {
            spec,
            net: frozen,
            trained: net.clone(),
            out: Matrix::default(),
        }
    }

    /// Check that ρ was trained on `embedding`: the same env, the same width, and (where
    /// ρ recorded it) the same φ by fingerprint. Every place that plans with φ and ρ
    /// together asks this first.
    ///
    /// # Errors
    /// [`MadError::Mismatch`], naming both.
    pub fn check_embedding(&self, embedding: &Embedding) -> Result<()> {
        let mismatch = |reason: String| {
            MadError::mismatch("the embedding (φ) and the dynamics model (ρ)", reason)
        };
        if embedding.spec.env_id != self.spec.env_id {
            return Err(mismatch(format!(
                "φ is for {} but ρ for {}",
                embedding.spec.env_id, self.spec.env_id
            )));
        }
        if embedding.dim() != self.spec.latent_dim {
            return Err(mismatch(format!(
                "φ has {} dimensions but ρ was trained on {}; train ρ on this φ",
                embedding.dim(),
                self.spec.latent_dim
            )));
        }
        match self.spec.embedding {
            Some(trained_on) if trained_on != embedding.fingerprint() => Err(mismatch(format!(
                "ρ was trained on φ {trained_on}, not on this φ ({}); use the φ ρ was trained on, or train ρ on this one",
                embedding.fingerprint()
            ))),
            _ => Ok(()),
        }
    }

    /// The env action that planning action `k` stands for: the discrete action `k`, or
    /// the `k`-th raw candidate.
    pub fn action(&self, k: usize) -> SpaceSample {
        match &self.spec.action_input {
            ActionInput::OneHot => SpaceSample::Discrete(k),
            ActionInput::Raw { candidates, .. } => SpaceSample::Continuous(candidates[k].clone()),
        }
    }

    /// Check that the model's actions are actions of an env with this action space: as
    /// many discrete actions, or Box actions of the same size that hold every candidate.
    pub fn check_action_space(&self, space: &Space) -> Result<()> {
        let mismatch =
            |reason: String| MadError::mismatch("the dynamics model and the env", reason);
        match (&self.spec.action_input, space) {
            (ActionInput::OneHot, Space::Discrete { n }) if *n == self.spec.n_actions => Ok(()),
            (ActionInput::OneHot, _) => Err(mismatch(format!(
                "the dynamics model knows {} discrete actions but the env's action space is {space}",
                self.spec.n_actions
            ))),
            (ActionInput::Raw { dim, candidates }, Space::Box { .. }) if space.flat_dim() == *dim => {
                match candidates.iter().position(|c| !space.contains(c)) {
                    None => Ok(()),
                    Some(k) => Err(mismatch(format!(
                        "planning candidate {k} ({:?}) lies outside the env's action space {space}",
                        candidates[k]
                    ))),
                }
            }
            (ActionInput::Raw { dim, .. }, _) => Err(mismatch(format!(
                "the dynamics model takes actions of {dim} values but the env's action space is {space}"
            ))),
        }
    }

    /// Load a directory written by [`train`].
    pub fn load(dir: &Path) -> Result<Self> {
        let spec: DynamicsSpec = crate::io::read_model_spec(dir, SPEC_FILE, "dynamics")?;
        spec.validate()
            .map_err(|reason| MadError::bad_file(dir.join(SPEC_FILE), reason))?;
        let net = crate::io::load_network(
            &dir.join(WEIGHTS_FILE),
            &spec.network.tensor_shapes(),
            || BranchNet::<f32>::new(&spec.network, &mut Rng::seed_from_u64(0)),
        )?;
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
        self.raw_step_tree(parents, parent_idx, actions);
        if self.spec.output == DynamicsOutput::Residual {
            for (r, &p) in parent_idx.iter().enumerate() {
                for (o, &z) in self.out.row_mut(r).iter_mut().zip(parents.row(p)) {
                    *o += z;
                }
            }
        }
        &self.out
    }

    /// The network's output f(z, a) alone, as [`LatentDynamics::step_tree`] computes it
    /// before the residual z is added (the predicted step of a residual model; a direct
    /// model's next embedding). The authors' code fed this back as the next latent
    /// ([`crate::planner::Selection::AuthorsCode`]).
    pub fn raw_step_tree(
        &mut self,
        parents: &Matrix<f32>,
        parent_idx: &[usize],
        actions: &[usize],
    ) -> &Matrix<f32> {
        let f = self.net.forward_tree(parents, parent_idx, actions);
        self.out.copy_from(f);
        &self.out
    }

    /// Next embeddings for rows `z` under planning actions `actions` (one per row).
    pub fn step(&mut self, z: &Matrix<f32>, actions: &[usize]) -> &Matrix<f32> {
        let f = self.net.forward(z, actions);
        self.out.copy_from(f);
        if self.spec.output == DynamicsOutput::Residual {
            add_residual(&mut self.out, z);
        }
        &self.out
    }
}

impl LatentDynamics {
    /// Next embeddings for rows `z` under raw Box actions `actions` (`[n, dim]`, one row
    /// per code), the inputs ρ was trained on: any action, not only the planner's
    /// candidates.
    ///
    /// # Errors
    /// [`MadError::Setting`] for a one-hot ρ (a discrete space's actions are indices:
    /// [`LatentDynamics::step`]); [`MadError::Input`] for a row count or width that does
    /// not match, or a non-finite value.
    pub fn step_actions(&mut self, z: &Matrix<f32>, actions: &Matrix<f32>) -> Result<&Matrix<f32>> {
        let ActionInput::Raw { dim, .. } = &self.spec.action_input else {
            return Err(MadError::setting(
                "actions",
                format!(
                    "this ρ was trained on the one-hot actions of a discrete space: give action indices 0..={}",
                    self.spec.n_actions.saturating_sub(1)
                ),
            ));
        };
        if z.cols() != self.spec.latent_dim {
            return Err(MadError::input(
                "the codes",
                format!(
                    "are {} wide; ρ predicts codes of {}",
                    z.cols(),
                    self.spec.latent_dim
                ),
            ));
        }
        if actions.rows() != z.rows() || actions.cols() != *dim {
            return Err(MadError::input(
                "the actions",
                format!(
                    "have shape [{}, {}]; ρ takes one action of {dim} values per code ([{}, {dim}])",
                    actions.rows(),
                    actions.cols(),
                    z.rows()
                ),
            ));
        }
        if let Some(bad) = actions.as_slice().iter().find(|v| !v.is_finite()) {
            return Err(MadError::input(
                "the actions",
                format!("hold {bad}; every action value must be finite"),
            ));
        }
        let f = self.trained.forward(z, actions);
        self.out.copy_from(f);
        if self.spec.output == DynamicsOutput::Residual {
            add_residual(&mut self.out, z);
        }
        Ok(&self.out)
    }
}

/// `pred += z`: the residual form's next embedding from its predicted step.
pub(super) fn add_residual(pred: &mut Matrix<f32>, z: &Matrix<f32>) {
    for (p, &zi) in pred.as_mut_slice().iter_mut().zip(z.as_slice()) {
        *p += zi;
    }
}
