//! Checkpoints shared by every trainer.
//!
//! `DIR/checkpoints/step-NNNNNNNN/` holds, for a step:
//!
//! * `NAME.safetensors` for each named network (PyTorch's names and layout, so
//!   `load_state_dict` takes it as it is);
//! * `NAME.adam.safetensors` for each named optimizer (its moments, and its step count in
//!   the header);
//! * `buffers.safetensors`: named flat buffers of any of the engine's dtypes (replay
//!   priorities, a replay buffer's observations, actions and flags);
//! * `state.json`: the loop's [`LoopState`] (step, seed, config, named RNGs).
//!
//! A checkpoint is written under a temporary name and renamed into place, then
//! `DIR/checkpoints/latest` is replaced atomically, so a kill at any moment leaves the
//! previous checkpoint usable. [`resume`] is the one check every trainer makes before it
//! continues: the run must be unfinished, and its checkpoint must exist and come from the
//! same settings, seed and inputs ([`Inputs`]: the dataset, φ).

use crate::error::{MadError, Result};
use crate::fingerprint::Fingerprint;
use mad_envs::Rng;
use mad_nn::optim::AdamState;
use mad_nn::tensor_file::{tensors_from_bytes, tensors_to_bytes, Tensor, TensorRef};
use mad_nn::{Adam, Parameters};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

const STATE_FILE: &str = "state.json";
const BUFFERS_FILE: &str = "buffers.safetensors";

fn root(out_dir: &Path) -> PathBuf {
    out_dir.join("checkpoints")
}

fn io_err(action: &'static str, path: &Path, source: std::io::Error) -> MadError {
    MadError::Io {
        action,
        path: path.to_path_buf(),
        source,
    }
}

fn check_name(name: &str) {
    assert!(
        !name.is_empty()
            && name
                .bytes()
                .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'_'),
        "checkpoint part names are lowercase words (a bug in the trainer): {name:?}"
    );
}

/// What a run was trained on, by content ([`Fingerprint`]): a run resumed on other inputs
/// would mix two trainings into one model. Absent fields were not recorded (a trainer
/// without that input, or a checkpoint written before inputs were recorded), and are not
/// compared.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Inputs {
    /// The dataset's (φ, ρ, GCSL: [`crate::data::Dataset::fingerprint`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub data: Option<Fingerprint>,
    /// φ's (ρ, and agents shaped by φ: [`crate::embedding::Embedding::fingerprint`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub embedding: Option<Fingerprint>,
}

impl Inputs {
    /// Whether nothing is recorded.
    pub fn is_empty(&self) -> bool {
        *self == Inputs::default()
    }

    /// How `self` (a checkpoint's) differs from `now` (this run's), in words: the first
    /// input recorded in both that differs.
    pub fn difference(&self, now: &Inputs) -> Option<String> {
        let differs = |other: &str,
                       name: &str,
                       then: Option<Fingerprint>,
                       now: Option<Fingerprint>| match (then, now) {
            (Some(a), Some(b)) if a != b => Some(format!(
                "it was trained on {other} (its {name} {a}, this run's {b})"
            )),
            _ => None,
        };
        differs("other data", "dataset", self.data, now.data)
            .or_else(|| differs("another φ", "φ", self.embedding, now.embedding))
    }
}

/// The loop's own state, saved as `state.json` beside a checkpoint's tensors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoopState<C> {
    /// Steps done.
    pub step: usize,
    /// The run's master seed.
    pub seed: u64,
    /// The run's settings.
    pub config: C,
    /// Every RNG the loop draws from, by name, at that step.
    pub rngs: BTreeMap<String, Rng>,
    /// What the run trains on (absent in checkpoints written before inputs were recorded).
    #[serde(default, skip_serializing_if = "Inputs::is_empty")]
    pub inputs: Inputs,
}

/// `config.json` beside every result: the seed, the fully resolved settings of the run,
/// and what it was trained on.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResolvedConfig<C> {
    /// Master seed.
    pub seed: u64,
    /// Settings.
    pub config: C,
    /// The inputs' fingerprints (absent: none, or a run from before they were recorded).
    #[serde(default, skip_serializing_if = "Inputs::is_empty")]
    pub inputs: Inputs,
}

/// The file every trainer writes its [`ResolvedConfig`] to.
pub const CONFIG_FILE: &str = "config.json";

/// Write `DIR/config.json`.
pub fn write_config<C: Serialize>(
    out_dir: &Path,
    seed: u64,
    config: &C,
    inputs: &Inputs,
) -> Result<()> {
    let resolved = ResolvedConfig {
        seed,
        config,
        inputs: inputs.clone(),
    };
    crate::io::write_json(&out_dir.join(CONFIG_FILE), &resolved)
}

/// What one checkpoint holds: named networks, optimizers and buffers.
#[derive(Default)]
pub struct Checkpoint<'a> {
    modules: Vec<(&'a str, &'a dyn Parameters<f32>)>,
    optimizers: Vec<(&'a str, &'a Adam<f32>)>,
    buffers: Vec<(String, TensorRef<'a>)>,
}

impl<'a> Checkpoint<'a> {
    /// An empty checkpoint.
    pub fn new() -> Self {
        Checkpoint::default()
    }

    /// Add the network `net` under `name`.
    pub fn module(mut self, name: &'a str, net: &'a dyn Parameters<f32>) -> Self {
        check_name(name);
        self.modules.push((name, net));
        self
    }

    /// Add the optimizer `optimizer` under `name`.
    pub fn optimizer(mut self, name: &'a str, optimizer: &'a Adam<f32>) -> Self {
        check_name(name);
        self.optimizers.push((name, optimizer));
        self
    }

    /// Add a flat buffer under `name`.
    pub fn buffer(mut self, name: &str, data: TensorRef<'a>) -> Self {
        check_name(name);
        self.buffers.push((name.to_string(), data));
        self
    }

    /// Save it as the checkpoint of `step` in `out_dir`, with the loop state `state`.
    pub fn save<S: Serialize>(&self, out_dir: &Path, step: usize, state: &S) -> Result<()> {
        let root = root(out_dir);
        let name = format!("step-{step:08}");
        let tmp = root.join(format!("{name}.tmp"));
        if tmp.exists() {
            std::fs::remove_dir_all(&tmp).map_err(|e| io_err("removing", &tmp, e))?;
        }
        crate::io::create_dir(&tmp)?;
        for (module, net) in &self.modules {
            crate::io::save_weights(&tmp.join(format!("{module}.safetensors")), *net)?;
        }
        for (opt, optimizer) in &self.optimizers {
            let path = tmp.join(format!("{opt}.adam.safetensors"));
            let s = optimizer.state();
            let mut tensors = Vec::new();
            for (kind, groups) in [
                ("exp_avg", &s.exp_avg),
                ("exp_avg_sq", &s.exp_avg_sq),
                ("max_exp_avg_sq", &s.max_exp_avg_sq),
            ] {
                for (g, b) in groups.iter().enumerate() {
                    tensors.push((format!("{kind}.{g}"), TensorRef::F32(b)));
                }
            }
            let meta = HashMap::from([("optimizer_step".to_string(), s.step.to_string())]);
            write_tensors(&path, &tensors, meta)?;
        }
        write_tensors(&tmp.join(BUFFERS_FILE), &self.buffers, HashMap::new())?;
        crate::io::write_json(&tmp.join(STATE_FILE), state)?;
        let dir = root.join(&name);
        if dir.exists() {
            std::fs::remove_dir_all(&dir).map_err(|e| io_err("removing", &dir, e))?;
        }
        std::fs::rename(&tmp, &dir).map_err(|e| io_err("renaming", &tmp, e))?;
        let previous = latest_dir(out_dir).ok().flatten();
        crate::io::write_atomic(&root.join("latest"), name.as_bytes())?;
        if let Some(prev) = previous.filter(|p| *p != dir) {
            // The old checkpoint is superseded; failing to remove it loses nothing.
            let _ = std::fs::remove_dir_all(prev);
        }
        Ok(())
    }
}

fn write_tensors(
    path: &Path,
    tensors: &[(String, TensorRef<'_>)],
    meta: HashMap<String, String>,
) -> Result<()> {
    let bytes =
        tensors_to_bytes(tensors, meta).map_err(|e| MadError::bad_file(path, e.to_string()))?;
    crate::io::write_atomic(path, &bytes)
}

/// The directory `checkpoints/latest` points to, if any.
fn latest_dir(out_dir: &Path) -> Result<Option<PathBuf>> {
    let latest = root(out_dir).join("latest");
    if !latest.exists() {
        return Ok(None);
    }
    let name = String::from_utf8(crate::io::read(&latest)?)
        .map_err(|_| MadError::bad_file(&latest, "not a checkpoint name"))?;
    let dir = root(out_dir).join(name.trim());
    if !dir.is_dir() {
        return Err(MadError::bad_file(
            latest,
            format!("points to `{}`, which does not exist", dir.display()),
        ));
    }
    Ok(Some(dir))
}

/// A checkpoint on disk, read part by part.
#[derive(Debug)]
pub struct SavedCheckpoint {
    dir: PathBuf,
    buffers: HashMap<String, Tensor>,
}

impl SavedCheckpoint {
    /// The checkpoint `DIR/checkpoints/latest` points to, if any.
    pub fn latest(out_dir: &Path) -> Result<Option<SavedCheckpoint>> {
        let Some(dir) = latest_dir(out_dir)? else {
            return Ok(None);
        };
        let path = dir.join(BUFFERS_FILE);
        let buffers = tensors_from_bytes(&crate::io::read(&path)?)
            .map_err(|e| MadError::bad_file(&path, e.to_string()))?
            .tensors;
        Ok(Some(SavedCheckpoint { dir, buffers }))
    }

    /// The checkpoint's directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The loop state.
    pub fn state<S: DeserializeOwned>(&self) -> Result<S> {
        crate::io::read_json(&self.dir.join(STATE_FILE))
    }

    /// Restore the network saved under `name` into `net`.
    pub fn load_module(&self, name: &str, net: &mut impl Parameters<f32>) -> Result<()> {
        crate::io::load_weights(&self.dir.join(format!("{name}.safetensors")), net)
    }

    /// Restore the optimizer saved under `name`, checking its moments against `net`.
    pub fn load_optimizer(
        &self,
        name: &str,
        optimizer: &mut Adam<f32>,
        net: &impl Parameters<f32>,
    ) -> Result<()> {
        let path = self.dir.join(format!("{name}.adam.safetensors"));
        let loaded = tensors_from_bytes(&crate::io::read(&path)?)
            .map_err(|e| MadError::bad_file(&path, e.to_string()))?;
        let (mut tensors, meta) = (loaded.tensors, loaded.metadata);
        let step: u64 = meta
            .get("optimizer_step")
            .and_then(|s| s.parse().ok())
            .ok_or_else(|| MadError::bad_file(&path, "no optimizer_step in the metadata"))?;
        let mut take = |kind: &str| -> Result<Vec<Vec<f32>>> {
            let mut groups = Vec::new();
            while let Some(t) = tensors.remove(&format!("{kind}.{}", groups.len())) {
                match t {
                    Tensor::F32(v) => groups.push(v),
                    other => {
                        return Err(MadError::bad_file(
                            &path,
                            format!("`{kind}` is {}, expected F32", other.dtype_name()),
                        ))
                    }
                }
            }
            Ok(groups)
        };
        let state = AdamState {
            step,
            exp_avg: take("exp_avg")?,
            exp_avg_sq: take("exp_avg_sq")?,
            max_exp_avg_sq: take("max_exp_avg_sq")?,
        };
        let sizes: Vec<usize> = net.param_buffers().iter().map(|b| b.len()).collect();
        let sized = |m: &[Vec<f32>]| m.iter().map(Vec::len).collect::<Vec<_>>() == sizes;
        let amsgrad_ok = state.max_exp_avg_sq.is_empty() || sized(&state.max_exp_avg_sq);
        // An optimizer that has taken no step yet has no moments (a learning agent stopped
        // before its first update): it is restored as the fresh optimizer it was.
        let never_stepped = state.step == 0
            && state.exp_avg.is_empty()
            && state.exp_avg_sq.is_empty()
            && state.max_exp_avg_sq.is_empty();
        let fits = sized(&state.exp_avg) && sized(&state.exp_avg_sq) && amsgrad_ok;
        if !(never_stepped || fits) {
            return Err(MadError::bad_file(
                &path,
                format!("the optimizer's moments do not match the network's buffers {sizes:?}"),
            ));
        }
        optimizer.set_state(state);
        Ok(())
    }

    /// Whether a buffer is saved under `name` (one added after older checkpoints were
    /// written may be missing).
    pub fn has_buffer(&self, name: &str) -> bool {
        self.buffers.contains_key(name)
    }

    /// Take the buffer saved under `name`.
    pub fn take_buffer(&mut self, name: &str) -> Result<Tensor> {
        self.buffers.remove(name).ok_or_else(|| {
            MadError::bad_file(
                self.dir.join(BUFFERS_FILE),
                format!("holds no buffer `{name}`"),
            )
        })
    }

    /// Take the `f32` buffer saved under `name`.
    pub fn take_f32(&mut self, name: &str) -> Result<Vec<f32>> {
        match self.take_buffer(name)? {
            Tensor::F32(v) => Ok(v),
            other => Err(MadError::bad_file(
                self.dir.join(BUFFERS_FILE),
                format!("buffer `{name}` is {}, expected F32", other.dtype_name()),
            )),
        }
    }
}

impl SavedCheckpoint {
    /// Take the `f64` buffer saved under `name`, which must hold `len` values.
    pub fn take_f64(&mut self, name: &str, len: usize) -> Result<Vec<f64>> {
        let file = self.dir.join(BUFFERS_FILE);
        match self.take_buffer(name)? {
            Tensor::F64(v) if v.len() == len => Ok(v),
            Tensor::F64(v) => Err(MadError::bad_file(
                file,
                format!("buffer `{name}` has {} values, expected {len}", v.len()),
            )),
            other => Err(MadError::bad_file(
                file,
                format!("buffer `{name}` is {}, expected F64", other.dtype_name()),
            )),
        }
    }
}

/// What a run is resumed as: its seed, settings and inputs, and the file its finished
/// model is saved as (written last: a directory that holds it holds a finished run).
#[derive(Debug)]
pub struct ResumeAs<'a, C> {
    /// The run's master seed.
    pub seed: u64,
    /// The run's settings.
    pub config: &'a C,
    /// What the run trains on.
    pub inputs: &'a Inputs,
    /// The model's spec file (`embedding.json`, `dynamics.json`, `gcsl.json`,
    /// `agent.json`).
    pub model_file: &'a str,
}

// By hand: a derive would ask `C: Copy`, and only references to `C` are copied.
impl<C> Clone for ResumeAs<'_, C> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<C> Copy for ResumeAs<'_, C> {}

/// The one resume check, made before anything in `out_dir` is changed: the run there must
/// not have finished ([`MadError::AlreadyFinished`]: its model file is there), and its
/// latest checkpoint must exist and come from the same seed, settings and inputs
/// ([`MadError::CheckpointMismatch`] names which differs). Returns the checkpoint with its
/// loop state.
pub fn resume<C: PartialEq + DeserializeOwned>(
    out_dir: &Path,
    run: ResumeAs<'_, C>,
) -> Result<(SavedCheckpoint, LoopState<C>)> {
    let ResumeAs {
        seed,
        config,
        inputs,
        model_file,
    } = run;
    if out_dir.join(model_file).exists() {
        return Err(MadError::AlreadyFinished {
            path: out_dir.to_path_buf(),
            model: model_file.to_string(),
        });
    }
    let saved = SavedCheckpoint::latest(out_dir)?.ok_or_else(|| MadError::NoCheckpoint {
        path: out_dir.to_path_buf(),
    })?;
    let state: LoopState<C> = saved.state()?;
    if state.seed != seed {
        return Err(MadError::CheckpointMismatch {
            path: saved.dir.clone(),
            reason: format!(
                "it was made with seed {}, this run has seed {seed}",
                state.seed
            ),
        });
    }
    if state.config != *config {
        return Err(MadError::CheckpointMismatch {
            path: saved.dir.clone(),
            reason: "it was made with other settings (see the run's config.json)".into(),
        });
    }
    if let Some(reason) = state.inputs.difference(inputs) {
        return Err(MadError::CheckpointMismatch {
            path: saved.dir.clone(),
            reason,
        });
    }
    Ok((saved, state))
}

/// Whether [`resume`] would accept the run in `out_dir` (reading its loop state only):
/// what a caller that continues every run it can and starts the others over asks before
/// it opens the directory.
pub fn resumable<C: PartialEq + DeserializeOwned>(out_dir: &Path, run: ResumeAs<'_, C>) -> bool {
    if out_dir.join(run.model_file).exists() {
        return false;
    }
    let Ok(Some(dir)) = latest_dir(out_dir) else {
        return false;
    };
    crate::io::read_json::<LoopState<C>>(&dir.join(STATE_FILE)).is_ok_and(|state| {
        state.seed == run.seed
            && state.config == *run.config
            && state.inputs.difference(run.inputs).is_none()
    })
}

/// Take the RNG named `name` from a loop state.
pub fn take_rng<C>(state: &mut LoopState<C>, dir: &Path, name: &str) -> Result<Rng> {
    state
        .rngs
        .remove(name)
        .ok_or_else(|| MadError::bad_file(dir.join(STATE_FILE), format!("holds no RNG `{name}`")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resumable_only_with_a_checkpoint_of_the_same_seed_settings_and_inputs() {
        let dir = std::env::temp_dir().join(format!("mad-resumable-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let data = |b: &[u8]| Some(crate::fingerprint::Hasher::new().bytes(b).finish());
        let inputs = Inputs {
            data: data(b"grid"),
            embedding: None,
        };
        let run = |seed, config| ResumeAs {
            seed,
            config,
            inputs: &inputs,
            model_file: "model.json",
        };
        assert!(!resumable(&dir, run(1, &7_u32)), "no directory");
        crate::io::create_dir(&dir).unwrap();
        assert!(!resumable(&dir, run(1, &7_u32)), "no checkpoint");
        let state = LoopState {
            step: 20,
            seed: 1,
            config: 7_u32,
            rngs: BTreeMap::new(),
            inputs: inputs.clone(),
        };
        Checkpoint::new().save(&dir, 20, &state).unwrap();
        assert!(resumable(&dir, run(1, &7_u32)));
        assert!(!resumable(&dir, run(2, &7_u32)), "another seed");
        assert!(!resumable(&dir, run(1, &8_u32)), "other settings");
        assert!(
            !resumable(
                &dir,
                ResumeAs {
                    seed: 1,
                    config: &"seven".to_string(),
                    inputs: &inputs,
                    model_file: "model.json"
                }
            ),
            "settings of another kind"
        );
        let other = Inputs {
            data: data(b"grid5"),
            embedding: None,
        };
        let with_other = ResumeAs {
            inputs: &other,
            ..run(1, &7_u32)
        };
        assert!(!resumable(&dir, with_other), "other data");
        match resume(&dir, with_other) {
            Err(MadError::CheckpointMismatch { reason, .. }) => {
                assert!(reason.contains("other data"), "{reason}")
            }
            other => panic!("expected a mismatch, got {other:?}"),
        }
        // A checkpoint from before inputs were recorded: nothing to compare.
        let old = LoopState {
            inputs: Inputs::default(),
            ..state
        };
        Checkpoint::new().save(&dir, 30, &old).unwrap();
        assert!(resumable(&dir, with_other));
        // A finished run is not resumed.
        std::fs::write(dir.join("model.json"), "{}").unwrap();
        assert!(!resumable(&dir, run(1, &7_u32)));
        assert!(matches!(
            resume(&dir, run(1, &7_u32)),
            Err(MadError::AlreadyFinished { .. })
        ));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
