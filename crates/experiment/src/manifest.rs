//! The manifest: a deterministic list of runs, stored as `DIR/manifest.jsonl`.
//!
//! Line `i` of the file is run `i`: its full typed task (every setting it needs, nothing
//! read from elsewhere), its output directory (relative to `DIR`, so a sweep can be moved
//! or copied to a cluster as a whole), and the runs it needs finished first. Any launcher
//! that can hand a process an index — [`crate::execute::run_one`] locally, a SLURM job array,
//! GNU parallel, a Kubernetes Indexed Job — runs the same file unchanged.
//!
//! Runs are stored in *stages*: every dependency of a run has a smaller index and a
//! smaller stage, and the runs of one stage are contiguous. A launcher without dependency
//! support (a job array) can then run stage after stage, each as one contiguous range.

use mad::error::{MadError, Result};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The file name of a manifest inside its sweep directory.
pub const MANIFEST_FILE: &str = "manifest.jsonl";

/// One run of a manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunEntry<T> {
    /// Its index (its line in the file, from 0).
    pub index: usize,
    /// The stage it belongs to: 0 for runs without dependencies, else one more than the
    /// largest stage among its dependencies.
    pub stage: usize,
    /// Output directory, relative to the sweep directory.
    pub out: PathBuf,
    /// Indices of the runs whose outputs this one reads.
    pub deps: Vec<usize>,
    /// What to run, with every setting.
    pub task: T,
}

/// A list of runs and the directory their outputs are relative to.
#[derive(Debug, Clone, PartialEq)]
pub struct Manifest<T> {
    /// The sweep directory (holding the manifest's file).
    pub root: PathBuf,
    /// The runs, in index order.
    pub runs: Vec<RunEntry<T>>,
    /// The manifest's file: the one it was read from, or `root/manifest.jsonl`.
    file: PathBuf,
}

/// The most runs of one manifest. The paper's full suite has a few hundred runs per seed;
/// 10⁵ runs are a manifest of about 100 MB, read whole by every task of a job array.
pub const MAX_MANIFEST_RUNS: usize = 100_000;

/// Refuse a sweep over `seeds` seeds whose manifest would hold more than
/// [`MAX_MANIFEST_RUNS`] runs, before anything is built: `runs(n)` counts the runs of a
/// sweep over `n` seeds (it is asked for 1 and 2: the runs every seed adds, and those
/// shared by all of them).
pub fn check_seeds(seeds: usize, runs: impl Fn(usize) -> Result<usize>) -> Result<()> {
    if seeds == 0 {
        return Err(MadError::setting("seeds", "must be at least 1"));
    }
    let (one, two) = (runs(1)?, runs(2)?);
    let per_seed = two.saturating_sub(one);
    let shared = one.saturating_sub(per_seed);
    let total = per_seed
        .checked_mul(seeds)
        .and_then(|n| n.checked_add(shared))
        .filter(|&n| n <= MAX_MANIFEST_RUNS);
    if total.is_none() {
        return Err(MadError::setting(
            "seeds",
            format!(
                "{seeds} seeds of {per_seed} runs each are more than the {MAX_MANIFEST_RUNS} runs a manifest holds (at most {} seeds)",
                (MAX_MANIFEST_RUNS - shared) / per_seed.max(1)
            ),
        ));
    }
    Ok(())
}

/// Builds a manifest run by run; a run may name only runs added before it.
#[derive(Debug)]
pub struct ManifestBuilder<T> {
    runs: Vec<(PathBuf, Vec<usize>, T)>,
}

/// A handle to a run added to a [`ManifestBuilder`], for naming it as a dependency.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RunId(usize);

impl<T> Default for ManifestBuilder<T> {
    fn default() -> Self {
        ManifestBuilder { runs: Vec::new() }
    }
}

impl<T> ManifestBuilder<T> {
    /// An empty builder.
    pub fn new() -> Self {
        Self::default()
    }

    /// Add a run writing to `out` (relative to the sweep directory) after `deps`.
    pub fn add(&mut self, out: impl Into<PathBuf>, deps: &[RunId], task: T) -> RunId {
        self.runs
            .push((out.into(), deps.iter().map(|d| d.0).collect(), task));
        RunId(self.runs.len() - 1)
    }

    /// The manifest rooted at `root`: runs sorted by stage (stably, so the order within a
    /// stage is the order they were added), indices and dependencies renumbered.
    pub fn build(self, root: impl Into<PathBuf>) -> Result<Manifest<T>> {
        let n = self.runs.len();
        let mut stage = vec![0usize; n];
        for (i, (_, deps, _)) in self.runs.iter().enumerate() {
            // Handles only come from `add`, so every dependency is an earlier run.
            stage[i] = deps.iter().map(|&d| stage[d] + 1).max().unwrap_or(0);
        }
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by_key(|&i| stage[i]);
        let mut new_index = vec![0; n];
        for (new, &old) in order.iter().enumerate() {
            new_index[old] = new;
        }
        let mut slots: Vec<Option<(PathBuf, Vec<usize>, T)>> =
            self.runs.into_iter().map(Some).collect();
        let runs = order
            .iter()
            .enumerate()
            .map(|(index, &old)| {
                let (out, deps, task) = slots[old].take().expect("each run is placed once");
                let mut deps: Vec<usize> = deps.iter().map(|&d| new_index[d]).collect();
                deps.sort_unstable();
                deps.dedup();
                RunEntry {
                    index,
                    stage: stage[old],
                    out,
                    deps,
                    task,
                }
            })
            .collect();
        let root = root.into();
        let manifest = Manifest {
            file: root.join(MANIFEST_FILE),
            root,
            runs,
        };
        manifest.validate()?;
        Ok(manifest)
    }
}

impl<T> Manifest<T> {
    /// Check what every launcher relies on: indices are line numbers, dependencies point
    /// to earlier stages, stages are contiguous and ascending, outputs are distinct
    /// relative paths inside the sweep directory.
    pub fn validate(&self) -> Result<()> {
        let mut seen = std::collections::HashSet::new();
        for (i, r) in self.runs.iter().enumerate() {
            let what = || format!("run {i} of the manifest");
            if r.index != i {
                return Err(MadError::input(
                    what(),
                    format!("has index {} (each run's index must be its line)", r.index),
                ));
            }
            if i > 0 && r.stage < self.runs[i - 1].stage {
                return Err(MadError::input(
                    what(),
                    "comes after a run of a later stage (runs must be sorted by stage)",
                ));
            }
            for &d in &r.deps {
                if d >= self.runs.len() || self.runs[d].stage >= r.stage {
                    return Err(MadError::input(
                        what(),
                        format!("depends on run {d}, which is not a run of an earlier stage"),
                    ));
                }
            }
            let relative_inside = r.out.is_relative()
                && r.out.components().count() > 0
                && r.out
                    .components()
                    .all(|c| matches!(c, std::path::Component::Normal(_)));
            if !relative_inside {
                return Err(MadError::input(
                    what(),
                    format!(
                        "writes to `{}`; outputs must be relative paths inside the sweep directory",
                        r.out.display()
                    ),
                ));
            }
            if !seen.insert(r.out.clone()) {
                return Err(MadError::input(
                    what(),
                    format!("writes to `{}`, as an earlier run does", r.out.display()),
                ));
            }
            // A run's directory appears by one rename; another run's directory inside it
            // would be lost or clobbered by that rename.
            if let Some(o) = self.runs[..i]
                .iter()
                .find(|o| o.out.starts_with(&r.out) || r.out.starts_with(&o.out))
            {
                return Err(MadError::input(
                    what(),
                    format!(
                        "writes to `{}`, which nests with run {}'s `{}`; give each run its own directory",
                        r.out.display(),
                        o.index,
                        o.out.display()
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Number of runs.
    pub fn len(&self) -> usize {
        self.runs.len()
    }

    /// Whether there are no runs.
    pub fn is_empty(&self) -> bool {
        self.runs.is_empty()
    }

    /// The runs of each stage as a contiguous index range `first..=last`, in order.
    pub fn stages(&self) -> Vec<(usize, usize)> {
        let mut out: Vec<(usize, usize)> = Vec::new();
        for r in &self.runs {
            match out.last_mut() {
                Some(last) if self.runs[last.0].stage == r.stage => last.1 = r.index,
                _ => out.push((r.index, r.index)),
            }
        }
        out
    }

    /// The run's output directory.
    pub fn out_dir(&self, index: usize) -> PathBuf {
        self.root.join(&self.runs[index].out)
    }

    /// The manifest's file: the one it was read from (which need not be called
    /// `manifest.jsonl`), or where [`Manifest::write`] puts it.
    pub fn path(&self) -> PathBuf {
        self.file.clone()
    }
}

impl<T: Serialize> Manifest<T> {
    /// The file's bytes: one JSON object per line.
    pub fn to_jsonl(&self) -> String {
        let mut s = String::new();
        for r in &self.runs {
            // Our own task types serialize without fail (string keys only).
            s.push_str(&serde_json::to_string(r).expect("serializing a manifest entry"));
            s.push('\n');
        }
        s
    }

    /// Write the manifest's file ([`Manifest::path`]) atomically, creating `root`.
    pub fn write(&self) -> Result<()> {
        mad::io::create_dir(&self.root)?;
        mad::io::write_atomic(&self.path(), self.to_jsonl().as_bytes())
    }
}

impl<T: DeserializeOwned> Manifest<T> {
    /// Read a manifest: `path` is the `manifest.jsonl` file or the directory holding it.
    /// A file without runs is refused: a launcher would have nothing to hand out.
    pub fn read(path: &Path) -> Result<Manifest<T>> {
        let file = if path.is_dir() {
            path.join(MANIFEST_FILE)
        } else {
            path.to_path_buf()
        };
        let root = match file.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        let bytes = mad::io::read(&file)?;
        let text =
            String::from_utf8(bytes).map_err(|_| MadError::bad_file(&file, "is not UTF-8 text"))?;
        let runs = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty())
            .map(|(i, l)| {
                serde_json::from_str(l).map_err(|e| {
                    MadError::bad_file(&file, format!("line {}: not a manifest entry: {e}", i + 1))
                })
            })
            .collect::<Result<Vec<RunEntry<T>>>>()?;
        if runs.is_empty() {
            return Err(MadError::bad_file(
                &file,
                "holds no runs: a manifest has one run per line",
            ));
        }
        if runs.len() > MAX_MANIFEST_RUNS {
            return Err(MadError::bad_file(
                &file,
                format!(
                    "holds {} runs, more than the {MAX_MANIFEST_RUNS} a manifest may hold",
                    runs.len()
                ),
            ));
        }
        let manifest = Manifest {
            root,
            runs,
            file: file.clone(),
        };
        manifest
            .validate()
            .map_err(|e| MadError::bad_file(&file, e.to_string()))?;
        Ok(manifest)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chain() -> Manifest<String> {
        let mut b = ManifestBuilder::new();
        let a = b.add("a", &[], "collect".to_string());
        let phi = b.add("a-phi", &[a], "phi".to_string());
        let c = b.add("c", &[], "collect 2".to_string());
        b.add("a-rho", &[a, phi], "rho".to_string());
        b.add("c-phi", &[c], "phi 2".to_string());
        b.build("/tmp/sweep").unwrap()
    }

    #[test]
    fn runs_are_sorted_by_stage_with_renumbered_dependencies() {
        let m = chain();
        let outs: Vec<_> = m.runs.iter().map(|r| r.out.to_str().unwrap()).collect();
        assert_eq!(outs, ["a", "c", "a-phi", "c-phi", "a-rho"]);
        assert_eq!(m.runs[2].deps, [0]);
        assert_eq!(m.runs[3].deps, [1]);
        assert_eq!(m.runs[4].deps, [0, 2]);
        assert_eq!(m.stages(), [(0, 1), (2, 3), (4, 4)]);
    }

    #[test]
    fn an_empty_manifest_is_refused_naming_the_file_that_was_read() {
        let dir = std::env::temp_dir().join(format!("mad-manifest-empty-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("m.jsonl");
        std::fs::write(&file, "\n").unwrap();
        let err = Manifest::<String>::read(&file).unwrap_err().to_string();
        assert!(
            err.contains("m.jsonl") && err.contains("holds no runs"),
            "{err}"
        );
        assert!(!err.contains("manifest.jsonl"), "{err}");
        // A manifest read from another name keeps that name.
        let m = chain();
        std::fs::write(&file, m.to_jsonl()).unwrap();
        let back = Manifest::<String>::read(&file).unwrap();
        assert_eq!(back.path(), file);
        assert_eq!(back.runs, m.runs);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn seeds_past_the_manifest_bound_are_refused_before_anything_is_built() {
        // 6 runs per seed and 2 shared: 16 666 seeds fit, 10¹² do not (nor overflow).
        let runs = |n: usize| Ok(2 + 6 * n);
        check_seeds(16_666, runs).unwrap();
        for seeds in [16_667, 1_000_000_000_000, usize::MAX] {
            let e = check_seeds(seeds, runs).unwrap_err().to_string();
            assert!(e.contains("`seeds`") && e.contains("16666 seeds"), "{e}");
        }
        assert!(check_seeds(0, runs).is_err());
    }

    #[test]
    fn validation_rejects_escaping_and_duplicate_outputs() {
        let mut b = ManifestBuilder::new();
        b.add("../x", &[], ());
        assert!(b.build("/tmp/s").is_err());
        let mut b = ManifestBuilder::new();
        b.add("x", &[], ());
        b.add("x", &[], ());
        assert!(b.build("/tmp/s").is_err());
        let mut b = ManifestBuilder::new();
        b.add("x", &[], ());
        b.add("x/y", &[], ());
        assert!(b.build("/tmp/s").is_err());
        let mut m = chain();
        m.runs[2].deps = vec![3];
        assert!(m.validate().is_err());
    }
}
