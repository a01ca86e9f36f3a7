//! The on-disk dataset format: an `.npz` archive in OGBench's layout that NumPy opens
//! without `mad`, and the importer for OGBench's own files.
//!
//! | array | dtype, shape | meaning |
//! | --- | --- | --- |
//! | `observations` | float32 `[N, obs_dim]` | one row per observation; a trajectory of T steps has T + 1 rows |
//! | `actions` | int64 `[N]` (discrete) or float32 `[N, act_dim]` | the action taken at that row; zero on a trajectory's last row |
//! | `rewards` | float32 `[N]` | the reward of that row's transition; zero on the last row |
//! | `terminals` | float32 `[N]` | 1 on the last row of every trajectory (OGBench's meaning: a boundary) |
//! | `timeouts` | float32 `[N]` | 1 on the last row of a trajectory cut by a time limit |
//! | `terminations` | float32 `[N]` | 1 on the last row of a trajectory that ended inside the MDP |
//! | `metadata` | str, 0-d | JSON: format, version, env id, spaces, provenance ([`DatasetMeta`]) |
//!
//! Trajectory boundaries follow OGBench's loader: a trajectory ends at every row whose
//! `terminals` entry is 1; rows after the last such row (a file OGBench would also accept)
//! form one more trajectory, treated as truncated. Members are stored uncompressed (like
//! `numpy.savez`); compressed members (`numpy.savez_compressed`) are read too.

use super::npy::{read_npy, write_npy, NpyArray, NpyData, NpyDataRef};
use super::{Actions, Dataset, DatasetMeta, Provenance};
use crate::error::{MadError, Result};
use mad_envs::Space;
use std::fs::File;
use std::io::{BufWriter, Read, Seek, Write};
use std::path::Path;

fn bad(path: &Path, reason: impl Into<String>) -> MadError {
    MadError::BadFile {
        path: path.to_path_buf(),
        reason: reason.into(),
    }
}

/// Write `dataset` to `path` atomically (a temporary file beside it, then a rename).
pub fn write_npz(path: &Path, dataset: &Dataset) -> Result<()> {
    let n = dataset.n_rows();
    let mut terminals = vec![0.0f32; n];
    let mut timeouts = vec![0.0f32; n];
    let mut terminations = vec![0.0f32; n];
    for (k, &end) in dataset.ends().iter().enumerate() {
        terminals[end - 1] = 1.0;
        timeouts[end - 1] = f32::from(u8::from(dataset.truncated()[k]));
        terminations[end - 1] = f32::from(u8::from(dataset.terminated()[k]));
    }
    let (action_shape, actions) = match dataset.actions() {
        Actions::Discrete(v) => (vec![n], NpyDataRef::I64(v)),
        Actions::Continuous { dim, values } => (vec![n, *dim], NpyDataRef::F32(values)),
    };
    // Metadata is plain strings and numbers (spaces' infinite bounds are strings):
    // serializing it cannot fail.
    let meta = vec![serde_json::to_string(&dataset.meta).expect("dataset metadata serializes")];
    let members: Vec<(&str, Vec<usize>, NpyDataRef<'_>)> = vec![
        (
            "observations",
            vec![n, dataset.obs_dim()],
            NpyDataRef::F32(dataset.observations()),
        ),
        ("actions", action_shape, actions),
        ("rewards", vec![n], NpyDataRef::F32(dataset.rewards())),
        ("terminals", vec![n], NpyDataRef::F32(&terminals)),
        ("timeouts", vec![n], NpyDataRef::F32(&timeouts)),
        ("terminations", vec![n], NpyDataRef::F32(&terminations)),
        ("metadata", vec![], NpyDataRef::Unicode(&meta)),
    ];
    write_members(path, &members)
}

/// Write named arrays as an `.npz` (uncompressed zip of `.npy` members), atomically.
pub fn write_members(path: &Path, members: &[(&str, Vec<usize>, NpyDataRef<'_>)]) -> Result<()> {
    let io_err = |e: std::io::Error| MadError::Io {
        action: "writing",
        path: path.to_path_buf(),
        source: e,
    };
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path.file_name().ok_or_else(|| bad(path, "names no file"))?;
    let tmp = dir.join(format!(
        ".{}.{}.tmp",
        name.to_string_lossy(),
        std::process::id()
    ));
    let result = (|| -> std::result::Result<(), std::io::Error> {
        let file = File::create(&tmp)?;
        let mut zip = zip::ZipWriter::new(BufWriter::with_capacity(1 << 20, file));
        for (name, shape, data) in members {
            let bytes = shape.iter().product::<usize>() as u64 * data.dtype().size() as u64;
            let options = zip::write::SimpleFileOptions::default()
                .compression_method(zip::CompressionMethod::Stored)
                .large_file(bytes > u64::from(u32::MAX) - 1024);
            zip.start_file(format!("{name}.npy"), options)
                .map_err(std::io::Error::other)?;
            write_npy(&mut zip, shape, *data)?;
        }
        let mut inner = zip.finish().map_err(std::io::Error::other)?;
        inner.flush()?;
        inner.get_ref().sync_all()?;
        drop(inner);
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(io_err(e));
    }
    Ok(())
}

/// An open `.npz` archive.
pub struct Npz<R> {
    path: std::path::PathBuf,
    zip: zip::ZipArchive<R>,
}

impl Npz<File> {
    /// Open `path`.
    pub fn open(path: &Path) -> Result<Self> {
        let file = File::open(path).map_err(|source| MadError::Io {
            action: "opening",
            path: path.to_path_buf(),
            source,
        })?;
        Npz::new(path, file)
    }
}

impl<R: Read + Seek> Npz<R> {
    /// Read an archive from `reader`; `path` labels errors.
    pub fn new(path: &Path, reader: R) -> Result<Self> {
        let zip = zip::ZipArchive::new(reader)
            .map_err(|e| bad(path, format!("not a readable .npz (zip) archive: {e}")))?;
        Ok(Npz {
            path: path.to_path_buf(),
            zip,
        })
    }

    /// Whether the archive has array `name`.
    pub fn contains(&self, name: &str) -> bool {
        self.zip.index_for_name(&format!("{name}.npy")).is_some()
    }

    /// The names of the arrays, sorted.
    pub fn names(&self) -> Vec<String> {
        let mut names: Vec<String> = self
            .zip
            .file_names()
            .filter_map(|n| {
                n.ok()
                    .and_then(|n| n.strip_suffix(".npy").map(str::to_string))
            })
            .collect();
        names.sort();
        names
    }

    /// Read array `name`.
    pub fn array(&mut self, name: &str) -> Result<NpyArray> {
        let path = self.path.clone();
        let mut member = self
            .zip
            .by_name(&format!("{name}.npy"))
            .map_err(|e| match e {
                zip::result::ZipError::FileNotFound => {
                    bad(&path, format!("array `{name}` is missing"))
                }
                e => bad(&path, format!("array `{name}`: {e}")),
            })?;
        let size = member.size();
        let array =
            read_npy(&mut member, size).map_err(|e| bad(&path, format!("array `{name}`: {e}")))?;
        // Drain so that a corrupt compressed stream shows up as an error here.
        let mut rest = [0u8; 1];
        match member.read(&mut rest) {
            Ok(0) => Ok(array),
            Ok(_) => Err(bad(&path, format!("array `{name}` has trailing bytes"))),
            Err(e) => Err(bad(&path, format!("array `{name}`: {e}"))),
        }
    }
}

/// A float array of the given shape prefix, as f32.
fn float_array(path: &Path, name: &str, a: NpyArray) -> Result<(Vec<usize>, Vec<f32>)> {
    let data = match a.data {
        NpyData::F32(v) => v,
        NpyData::F64(v) => v.into_iter().map(|x| x as f32).collect(),
        other => {
            return Err(bad(
                path,
                format!(
                    "array `{name}` has dtype {}, expected float32 (or float64)",
                    NpyArray {
                        shape: vec![],
                        data: other
                    }
                    .dtype()
                    .name()
                ),
            ))
        }
    };
    Ok((a.shape, data))
}

/// A 0/1 array of any numeric or bool dtype.
fn flag_array(path: &Path, name: &str, a: NpyArray, n: usize) -> Result<Vec<bool>> {
    if a.shape != [n] {
        return Err(bad(
            path,
            format!("array `{name}` has shape {:?}, expected [{n}]", a.shape),
        ));
    }
    fn flags<T: Copy + Into<f64>>(path: &Path, name: &str, v: &[T]) -> Result<Vec<bool>> {
        v.iter()
            .enumerate()
            .map(|(i, &x)| match x.into() {
                0.0 => Ok(false),
                1.0 => Ok(true),
                x => Err(bad(
                    path,
                    format!("array `{name}` index {i} is {x}, expected 0 or 1"),
                )),
            })
            .collect()
    }
    match a.data {
        NpyData::F32(v) => flags(path, name, &v),
        NpyData::F64(v) => flags(path, name, &v),
        NpyData::I64(v) => flags(path, name, &v.iter().map(|&x| x as f64).collect::<Vec<_>>()),
        NpyData::I32(v) => flags(path, name, &v),
        NpyData::U8(v) => flags(path, name, &v),
        NpyData::Bool(v) => Ok(v),
        NpyData::Unicode(_) => Err(bad(
            path,
            format!("array `{name}` holds strings, expected 0/1 flags"),
        )),
    }
}

/// Check every observation is finite and the right width for `space`.
fn check_observations(path: &Path, shape: &[usize], obs: &[f32], space: &Space) -> Result<usize> {
    let width = space.flat_dim();
    if shape.len() != 2 || shape[1] != width {
        return Err(bad(
            path,
            format!(
                "array `observations` has shape {shape:?}, but the env's observation space {space} needs [N, {width}]"
            ),
        ));
    }
    if let Some(i) = obs.iter().position(|v| !v.is_finite()) {
        return Err(bad(
            path,
            format!(
                "array `observations` row {}, column {} is {} (observations must be finite)",
                i / width,
                i % width,
                obs[i]
            ),
        ));
    }
    Ok(shape[0])
}

/// Read the actions array for `space` with `n` rows; `valid[i]` says whether row `i` is a
/// real action (the last row of a trajectory is padding and is not checked).
fn read_actions(
    path: &Path,
    a: NpyArray,
    space: &Space,
    n: usize,
    valid: &[bool],
) -> Result<Actions> {
    match space {
        Space::Discrete { n: n_actions } => {
            let shape_ok = a.shape == [n] || a.shape == [n, 1];
            if !shape_ok {
                return Err(bad(
                    path,
                    format!(
                        "array `actions` has shape {:?}, expected [{n}] for Discrete({n_actions})",
                        a.shape
                    ),
                ));
            }
            let values: Vec<i64> = match a.data {
                NpyData::I64(v) => v,
                NpyData::I32(v) => v.into_iter().map(i64::from).collect(),
                NpyData::U8(v) => v.into_iter().map(i64::from).collect(),
                NpyData::F32(v) => float_indices(path, v.into_iter().map(f64::from))?,
                NpyData::F64(v) => float_indices(path, v.into_iter())?,
                _ => {
                    return Err(bad(
                        path,
                        "array `actions` must hold integers for a discrete action space",
                    ))
                }
            };
            if let Some(i) =
                (0..n).find(|&i| valid[i] && !(0..*n_actions as i64).contains(&values[i]))
            {
                return Err(bad(
                    path,
                    format!(
                        "array `actions` index {i} is {}, outside Discrete({n_actions})",
                        values[i]
                    ),
                ));
            }
            Ok(Actions::Discrete(values))
        }
        Space::Box { .. } => {
            let dim = space.flat_dim();
            let (shape, values) = float_array(path, "actions", a)?;
            if shape != [n, dim] && !(dim == 1 && shape == [n]) {
                return Err(bad(
                    path,
                    format!(
                        "array `actions` has shape {shape:?}, expected [{n}, {dim}] for {space}"
                    ),
                ));
            }
            if let Some(i) = values.iter().position(|v| !v.is_finite()) {
                return Err(bad(
                    path,
                    format!(
                        "array `actions` row {}, column {} is {} (actions must be finite)",
                        i / dim,
                        i % dim,
                        values[i]
                    ),
                ));
            }
            Ok(Actions::Continuous { dim, values })
        }
    }
}

fn float_indices(path: &Path, v: impl Iterator<Item = f64>) -> Result<Vec<i64>> {
    v.enumerate()
        .map(|(i, x)| {
            if x.fract() == 0.0 && x.abs() < 1e15 {
                Ok(x as i64)
            } else {
                Err(bad(
                    path,
                    format!("array `actions` index {i} is {x}, not an action index"),
                ))
            }
        })
        .collect()
}

/// Trajectory end rows from OGBench's `terminals`, rejecting trajectories without a transition.
fn ends_from_terminals(path: &Path, terminals: &[bool]) -> Result<Vec<usize>> {
    let n = terminals.len();
    if n == 0 {
        return Err(bad(path, "the dataset is empty (no rows)"));
    }
    let mut ends: Vec<usize> = (0..n).filter(|&i| terminals[i]).map(|i| i + 1).collect();
    if ends.last() != Some(&n) {
        ends.push(n);
    }
    let mut start = 0;
    for (k, &end) in ends.iter().enumerate() {
        if end - start < 2 {
            return Err(bad(
                path,
                format!("trajectory {k} (row {start}) has a single observation and no transition; `terminals` marks rows {start} and {} as trajectory ends", start.saturating_sub(1)),
            ));
        }
        start = end;
    }
    Ok(ends)
}

/// Read a dataset written by [`write_npz`].
pub fn read_npz(path: &Path) -> Result<Dataset> {
    let mut npz = Npz::open(path)?;
    let meta = match npz.array("metadata")?.data {
        NpyData::Unicode(v) if v.len() == 1 => {
            serde_json::from_str::<DatasetMeta>(&v[0]).map_err(|e| {
                bad(
                    path,
                    format!("array `metadata` is not mad dataset metadata: {e}"),
                )
            })?
        }
        _ => return Err(bad(path, "array `metadata` must be one JSON string")),
    };
    if meta.format != "mad-dataset" {
        return Err(bad(
            path,
            format!(
                "metadata format is {:?}, expected \"mad-dataset\"",
                meta.format
            ),
        ));
    }
    if meta.version > super::FORMAT_VERSION {
        return Err(bad(
            path,
            format!(
                "written by a newer mad (format version {}); upgrade mad",
                meta.version
            ),
        ));
    }
    read_arrays(path, &mut npz, meta, false)
}

/// Import an OGBench-layout `.npz` (`observations`, `actions`, `terminals`, and optionally
/// `rewards` and `timeouts`) recorded in env `env_id` with the given spaces.
pub fn import_ogbench(
    path: &Path,
    env_id: &str,
    observation_space: Space,
    action_space: Space,
) -> Result<Dataset> {
    let mut npz = Npz::open(path)?;
    let meta = DatasetMeta::new(
        env_id,
        observation_space,
        action_space,
        Provenance {
            collector: "ogbench-import".into(),
            seed: None,
            mad_version: env!("CARGO_PKG_VERSION").into(),
            notes: format!("imported from {}", path.display()),
        },
    );
    read_arrays(path, &mut npz, meta, true)
}

fn read_arrays<R: Read + Seek>(
    path: &Path,
    npz: &mut Npz<R>,
    meta: DatasetMeta,
    ogbench: bool,
) -> Result<Dataset> {
    let (shape, observations) = float_array(path, "observations", npz.array("observations")?)?;
    let n = check_observations(path, &shape, &observations, &meta.observation_space)?;
    let terminals = flag_array(path, "terminals", npz.array("terminals")?, n)?;
    let ends = ends_from_terminals(path, &terminals)?;
    let mut last_row = vec![false; n];
    for &e in &ends {
        last_row[e - 1] = true;
    }
    let valid: Vec<bool> = last_row.iter().map(|&l| !l).collect();
    let actions = read_actions(path, npz.array("actions")?, &meta.action_space, n, &valid)?;
    let mut rewards = if npz.contains("rewards") || !ogbench {
        let (shape, r) = float_array(path, "rewards", npz.array("rewards")?)?;
        if shape != [n] {
            return Err(bad(
                path,
                format!("array `rewards` has shape {shape:?}, expected [{n}]"),
            ));
        }
        if let Some(i) = r.iter().position(|v| !v.is_finite()) {
            return Err(bad(
                path,
                format!(
                    "array `rewards` index {i} is {} (rewards must be finite)",
                    r[i]
                ),
            ));
        }
        r
    } else {
        vec![0.0; n]
    };
    // Padding rows carry no transition.
    for &e in &ends {
        rewards[e - 1] = 0.0;
    }
    let flag_at_ends = |name: &str, npz: &mut Npz<R>, default: bool| -> Result<Vec<bool>> {
        if !npz.contains(name) && ogbench {
            return Ok(vec![default; ends.len()]);
        }
        let flags = flag_array(path, name, npz.array(name)?, n)?;
        if let Some(i) = (0..n).find(|&i| flags[i] && !last_row[i]) {
            return Err(bad(
                path,
                format!("array `{name}` is set at row {i}, which is not a trajectory's last row"),
            ));
        }
        Ok(ends.iter().map(|&e| flags[e - 1]).collect())
    };
    // OGBench's trajectories are cut at a fixed length: truncated, not terminated.
    let truncated = flag_at_ends("timeouts", npz, true)?;
    let terminated = flag_at_ends("terminations", npz, false)?;
    Ok(Dataset::from_parts(
        meta,
        observations,
        actions,
        rewards,
        ends,
        terminated,
        truncated,
    ))
}
