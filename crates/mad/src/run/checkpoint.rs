//! Training checkpoints shared by every trainer: `DIR/checkpoints/step-NNNNNNNN/` holds the
//! network's weights (safetensors), the optimizer's moments and any extra buffers
//! (safetensors), and the loop's own state (JSON: step, RNG, config). A checkpoint is
//! written under a temporary name and renamed into place, then `DIR/checkpoints/latest`
//! is replaced atomically, so a kill at any moment leaves the previous checkpoint usable.

use crate::error::{MadError, Result};
use crate::nn::checkpoint::{load_buffers, load_weights, save_buffers, save_weights};
use crate::nn::optim::AdamState;
use crate::nn::{Adam, Parameters};
use mad_envs::Rng;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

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

/// The checkpoint `checkpoints/latest` points to, if any.
pub fn latest(out_dir: &Path) -> Result<Option<PathBuf>> {
    let latest = root(out_dir).join("latest");
    if !latest.exists() {
        return Ok(None);
    }
    let name = String::from_utf8(crate::io::read(&latest)?).map_err(|_| MadError::BadFile {
        path: latest.clone(),
        reason: "not a checkpoint name".into(),
    })?;
    let dir = root(out_dir).join(name.trim());
    if !dir.is_dir() {
        return Err(MadError::BadFile {
            path: latest,
            reason: format!("points to `{}`, which does not exist", dir.display()),
        });
    }
    Ok(Some(dir))
}

/// The loop's own state, saved as `state.json` beside a checkpoint's tensors.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoopState<C> {
    /// Steps done.
    pub step: usize,
    /// The training RNG at that step.
    pub rng: Rng,
    /// The run's master seed.
    pub seed: u64,
    /// The run's settings.
    pub config: C,
}

/// `config.json` beside every result: the seed and the fully resolved settings of the run.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResolvedConfig<C> {
    /// Master seed.
    pub seed: u64,
    /// Settings.
    pub config: C,
}

/// The file every trainer writes its [`ResolvedConfig`] to.
pub const CONFIG_FILE: &str = "config.json";

/// Write `DIR/config.json`.
pub fn write_resolved_config<C: Serialize>(out_dir: &Path, seed: u64, config: &C) -> Result<()> {
    crate::io::write_json(&out_dir.join(CONFIG_FILE), &ResolvedConfig { seed, config })
}

/// What [`resume`] restored besides the network and optimizer.
#[derive(Debug)]
pub struct Resumed<C> {
    /// The loop state.
    pub state: LoopState<C>,
    /// The extra buffers by name.
    pub extra: HashMap<String, Vec<f32>>,
    /// The checkpoint's directory (for messages).
    pub dir: PathBuf,
}

/// For `--resume`: restore the latest checkpoint in `out_dir` into `net` and `optimizer`,
/// refusing one made with other settings or another seed.
pub fn resume<N: Parameters<f32>, C: PartialEq + DeserializeOwned>(
    out_dir: &Path,
    net: &mut N,
    optimizer: &mut Adam<f32>,
    seed: u64,
    config: &C,
) -> Result<Resumed<C>> {
    let dir = require_latest(out_dir)?;
    let (state, extra): (LoopState<C>, _) = load(&dir, net, optimizer)?;
    if state.config != *config || state.seed != seed {
        return Err(MadError::InvalidConfig(format!(
            "--resume: the checkpoint in `{}` was made with another config or seed (seed {}); resume with the same settings",
            dir.display(),
            state.seed
        )));
    }
    Ok(Resumed { state, extra, dir })
}

/// The latest checkpoint for `--resume`, or an error saying there is none.
pub fn require_latest(out_dir: &Path) -> Result<PathBuf> {
    latest(out_dir)?.ok_or_else(|| {
        MadError::InvalidConfig(format!(
            "--resume: `{}` holds no checkpoint; start without --resume",
            out_dir.display()
        ))
    })
}

/// Save a checkpoint for `step`.
pub fn save<N: Parameters<f32>, S: Serialize>(
    out_dir: &Path,
    step: usize,
    net: &N,
    optimizer: &Adam<f32>,
    extra: &[(&str, &[f32])],
    state: &S,
) -> Result<()> {
    let root = root(out_dir);
    let name = format!("step-{step:08}");
    let tmp = root.join(format!("{name}.tmp"));
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(|e| io_err("removing", &tmp, e))?;
    }
    std::fs::create_dir_all(&tmp).map_err(|e| io_err("creating", &tmp, e))?;
    save_weights(&tmp.join("weights.safetensors"), net, None)?;
    let s = optimizer.state();
    let mut buffers: Vec<(String, &[f32])> = Vec::new();
    for (kind, groups) in [
        ("exp_avg", &s.exp_avg),
        ("exp_avg_sq", &s.exp_avg_sq),
        ("max_exp_avg_sq", &s.max_exp_avg_sq),
    ] {
        for (g, b) in groups.iter().enumerate() {
            buffers.push((format!("{kind}.{g}"), b));
        }
    }
    for (n, b) in extra {
        buffers.push((format!("extra.{n}"), b));
    }
    let meta = HashMap::from([("optimizer_step".to_string(), s.step.to_string())]);
    save_buffers(&tmp.join("state.safetensors"), &buffers, meta)?;
    crate::io::write_json(&tmp.join("state.json"), state)?;
    let dir = root.join(&name);
    if dir.exists() {
        std::fs::remove_dir_all(&dir).map_err(|e| io_err("removing", &dir, e))?;
    }
    std::fs::rename(&tmp, &dir).map_err(|e| io_err("renaming", &tmp, e))?;
    let previous = latest(out_dir).ok().flatten();
    crate::io::write_atomic(&root.join("latest"), name.as_bytes())?;
    if let Some(prev) = previous.filter(|p| *p != dir) {
        let _ = std::fs::remove_dir_all(prev);
    }
    Ok(())
}

/// Restore the checkpoint in `dir` into `net` and `optimizer`; returns the loop state and
/// the extra buffers by name.
pub fn load<N: Parameters<f32>, S: DeserializeOwned>(
    dir: &Path,
    net: &mut N,
    optimizer: &mut Adam<f32>,
) -> Result<(S, HashMap<String, Vec<f32>>)> {
    let state: S = crate::io::read_json(&dir.join("state.json"))?;
    load_weights(&dir.join("weights.safetensors"), net)?;
    let path = dir.join("state.safetensors");
    let loaded = load_buffers::<f32>(&path)?;
    let (mut buffers, meta) = (loaded.tensors, loaded.metadata);
    let bad = |reason: String| MadError::BadFile {
        path: path.clone(),
        reason,
    };
    let step: u64 = meta
        .get("optimizer_step")
        .and_then(|s| s.parse().ok())
        .ok_or_else(|| bad("no optimizer_step in the metadata".into()))?;
    let mut take = |kind: &str| -> Vec<Vec<f32>> {
        (0..)
            .map_while(|g| buffers.remove(&format!("{kind}.{g}")))
            .collect()
    };
    let adam = AdamState {
        step,
        exp_avg: take("exp_avg"),
        exp_avg_sq: take("exp_avg_sq"),
        max_exp_avg_sq: take("max_exp_avg_sq"),
    };
    let sizes: Vec<usize> = net.param_buffers().iter().map(|b| b.len()).collect();
    let got: Vec<usize> = adam.exp_avg.iter().map(Vec::len).collect();
    if sizes != got {
        return Err(bad(format!(
            "optimizer moments {got:?} do not match the network's buffers {sizes:?}"
        )));
    }
    optimizer.set_state(adam);
    let extra = buffers
        .into_iter()
        .filter_map(|(k, v)| k.strip_prefix("extra.").map(|n| (n.to_string(), v)))
        .collect();
    Ok((state, extra))
}

/// Keep the metrics rows (header first) up to and including `step`; the first CSV column
/// must be the step.
pub fn metrics_until(path: &Path, header: &str, step: usize) -> Result<Vec<String>> {
    let text = String::from_utf8(crate::io::read(path)?).map_err(|_| MadError::BadFile {
        path: path.to_path_buf(),
        reason: "not UTF-8 text".into(),
    })?;
    let mut rows = vec![header.to_string()];
    for line in text.lines().skip(1) {
        let s: usize = line
            .split(',')
            .next()
            .and_then(|v| v.parse().ok())
            .ok_or_else(|| MadError::BadFile {
                path: path.to_path_buf(),
                reason: format!("malformed metrics row {line:?}"),
            })?;
        if s <= step {
            rows.push(line.to_string());
        }
    }
    Ok(rows)
}

/// Write metrics rows atomically.
pub fn write_metrics(path: &Path, rows: &[String]) -> Result<()> {
    let mut text = rows.join("\n");
    text.push('\n');
    crate::io::write_atomic(path, text.as_bytes())
}
