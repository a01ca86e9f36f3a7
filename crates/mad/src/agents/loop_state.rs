//! What the DDQN and DDPG loops keep besides the agent itself: the env and action
//! streams, `metrics.csv` and `episodes.csv`, and the running sums of the logging interval
//! — opened fresh or from a checkpoint, and saved into one. Each loop stays its own; this
//! is the bookkeeping they share.

use super::episodes::EpisodeRow;
use crate::error::Result;
use crate::nn::tensor_file::TensorRef;
use crate::run::checkpoint::{self, take_rng, Checkpoint, LoopState};
use crate::run::{Inputs, MetricsLog, MetricsRow, ResumeAs, RunDir, SavedCheckpoint};
use crate::seed::{stream, Stream};
use mad_envs::Rng;
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;

/// Sums over the updates of one logging interval: a loss and a mean Q.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct Interval {
    loss: f64,
    q: f64,
    updates: f64,
}

impl Interval {
    /// Add one update's loss and mean Q.
    pub fn add(&mut self, loss: f64, mean_q: f64) {
        self.loss += loss;
        self.q += mean_q;
        self.updates += 1.0;
    }

    /// The interval's mean loss and mean Q (none without updates); the sums restart.
    pub fn take_means(&mut self) -> (Option<f64>, Option<f64>) {
        let n = self.updates;
        let means = (
            (n > 0.0).then(|| self.loss / n),
            (n > 0.0).then(|| self.q / n),
        );
        *self = Interval::default();
        means
    }
}

/// The loop's streams, logs and interval sums.
#[derive(Debug)]
pub(crate) struct AgentLoop<R> {
    /// Env resets (the `env` stream).
    pub env_rng: Rng,
    /// Exploration (the `policy` stream).
    pub act_rng: Rng,
    /// `metrics.csv`.
    pub metrics: MetricsLog<R>,
    /// `episodes.csv`.
    pub episodes: MetricsLog<EpisodeRow>,
    /// The interval's sums so far.
    pub interval: Interval,
    /// The env step the loop starts from.
    pub start: usize,
    /// What the agent trains on (φ, for a shaped agent), recorded in each checkpoint.
    pub inputs: Inputs,
}

impl<R: MetricsRow> AgentLoop<R> {
    /// Fresh streams and logs; for a resuming run, those of the latest checkpoint in it
    /// (the run unfinished, its checkpoint of `seed`, `config` and `inputs`: see
    /// [`checkpoint::resume`]), returned with the checkpoint and the agent's batch RNG for
    /// the agent to restore itself from. Nothing on disk changes before a resume is
    /// accepted.
    pub fn open<C: PartialEq + DeserializeOwned>(
        run: &RunDir,
        seed: u64,
        config: &C,
        inputs: Inputs,
    ) -> Result<(Self, Option<(SavedCheckpoint, Rng)>)> {
        let out = run.path();
        let (metrics_path, episodes_path) = (out.join("metrics.csv"), out.join("episodes.csv"));
        if !run.resuming() {
            let fresh = AgentLoop {
                env_rng: stream(seed, Stream::Env),
                act_rng: stream(seed, Stream::Policy),
                metrics: MetricsLog::new(&metrics_path),
                episodes: MetricsLog::new(&episodes_path),
                interval: Interval::default(),
                start: 0,
                inputs,
            };
            return Ok((fresh, None));
        }
        let resume_as = ResumeAs {
            seed,
            config,
            inputs: &inputs,
            model_file: super::SPEC_FILE,
        };
        let (mut saved, mut state) = checkpoint::resume(out, resume_as)?;
        let agent_rng = take_rng(&mut state, saved.dir(), "buffer")?;
        let s = saved.take_f64("interval", 3)?;
        let resumed = AgentLoop {
            env_rng: take_rng(&mut state, saved.dir(), "env")?,
            act_rng: take_rng(&mut state, saved.dir(), "policy")?,
            metrics: MetricsLog::resume(&metrics_path, state.step)?,
            episodes: MetricsLog::resume(&episodes_path, state.step)?,
            interval: Interval {
                loss: s[0],
                q: s[1],
                updates: s[2],
            },
            start: state.step,
            inputs,
        };
        Ok((resumed, Some((saved, agent_rng))))
    }

    /// Save both logs and the checkpoint of step `done`: the agent's parts, its batch RNG
    /// `agent_rng`, the loop's streams and the interval sums.
    pub fn save_checkpoint<C: Serialize + Clone>(
        &self,
        out: &Path,
        done: usize,
        seed: u64,
        config: &C,
        agent_rng: &Rng,
        agent: Checkpoint<'_>,
    ) -> Result<()> {
        self.save_logs()?;
        let state = LoopState {
            step: done,
            seed,
            config: config.clone(),
            rngs: BTreeMap::from([
                ("buffer".to_string(), agent_rng.clone()),
                ("env".to_string(), self.env_rng.clone()),
                ("policy".to_string(), self.act_rng.clone()),
            ]),
            inputs: self.inputs.clone(),
        };
        let i = self.interval;
        let sums = [i.loss, i.q, i.updates];
        agent
            .buffer("interval", TensorRef::F64(&sums))
            .save(out, done, &state)
    }

    /// Write `metrics.csv` and `episodes.csv`.
    pub fn save_logs(&self) -> Result<()> {
        self.metrics.save()?;
        self.episodes.save()
    }
}
