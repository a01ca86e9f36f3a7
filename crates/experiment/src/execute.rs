//! Running one run of a manifest, idempotently, and what every executor needs to know
//! about the state of the others.
//!
//! A run writes into a staging directory beside its output (`.NAME.partial`), writes its
//! done marker (`done.json`: the task it ran, its result, its time) *inside* it, and only
//! then renames the staging directory into place. That one rename is the commit: an
//! output directory that holds `done.json` is a finished run, and nothing else is. So:
//!
//! * a run asked for again (a retry, a requeue, a second `sweep local`) finds its marker
//!   and returns at once, without redoing anything;
//! * a run killed midway leaves only `.NAME.partial`, which the next attempt removes
//!   before starting over;
//! * a run *stopped* midway (its stop flag: Ctrl-C to the executor, or the executor gone)
//!   leaves its trainer's checkpoint and `earlier-attempts.json` there, and the next
//!   attempt continues from that checkpoint, to the same result as an uninterrupted run;
//! * a manifest regenerated with other settings for the same output is refused rather
//!   than silently mixed with the old result (the marker records the task).
//!
//! (The issue says "rename into place, then a done marker". Writing the marker before
//! the rename makes the commit a single atomic step, with no window in which a complete
//! output lacks its marker; the marker is still what says "done".)
//!
//! One attempt per run at a time: two processes running the *same* index at once (a
//! local executor and a cluster on one directory) would share the staging directory.

use super::manifest::Manifest;
use mad::error::{MadError, Result};
use mad::order_stats::median;
use mad::run::lock::{self, Acquired, Holder, LockFile};
use mad::run::{output, Existing, RunDir, SavedCheckpoint};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

fn is_zero(n: &usize) -> bool {
    *n == 0
}

/// The done marker's file name, inside a finished run's output directory.
pub const DONE_FILE: &str = "done.json";

/// What a manifest's runs are: anything that can run into an empty directory.
pub trait Job {
    /// A short label for progress lines (`collect MountainCar-v0 seed 0`).
    fn label(&self) -> String;
    /// Rough seconds this run takes on one core of the 2-core development machine (for
    /// the plan printed before a sweep starts).
    fn estimate_secs(&self) -> f64;
    /// Runs of one class share a throughput, so one class's finished runs calibrate the
    /// estimates of the rest ([`Calibration`]).
    fn cost_class(&self) -> &'static str {
        "run"
    }
    /// Of the runs ready at once, a local executor starts those with the smallest key
    /// first (then by index). The default, 0, keeps index order; the paper suite's tasks
    /// answer their seed, so a local sweep finishes whole seeds in turn and one stopped
    /// midway has complete chains to report on ([`by_priority`]).
    fn priority(&self) -> u64 {
        0
    }
    /// Run into `work`, which becomes the output once this returns: an empty directory, or
    /// with [`Execution::resume`] the staging directory of an attempt that was stopped
    /// and left a checkpoint. Inputs (other runs' outputs) are named relative to `root`,
    /// the sweep directory. Returns a small summary kept in the done marker.
    fn execute(&self, root: &Path, work: &Path, how: &Execution) -> Result<serde_json::Value>;
    /// Whether a stopped attempt of this run can continue from its checkpoint (the
    /// trainers); a run that cannot starts over.
    fn resumable(&self) -> bool {
        false
    }
}

/// How one attempt executes a run.
#[derive(Debug, Clone, Default)]
pub struct Execution {
    /// Continue from the checkpoint a stopped attempt left in the staging directory.
    pub resume: bool,
    /// The caller's stop flag ([`RunDir::with_stop`]): a trainer that sees it set saves a
    /// checkpoint and ends with [`MadError::Interrupted`], and the next attempt resumes.
    pub stop: Option<Arc<AtomicBool>>,
}

impl Execution {
    /// The run directory of a trainer that writes into `work`.
    pub fn run_dir(&self, work: &Path) -> Result<RunDir> {
        let existing = if self.resume {
            Existing::Resume
        } else {
            Existing::Refuse
        };
        let run = RunDir::open(work, existing)?;
        Ok(match &self.stop {
            Some(flag) => run.with_stop(Arc::clone(flag)),
            None => run,
        })
    }
}

/// The seconds that stopped attempts spent, kept in the staging directory until the run
/// finishes (so a done marker counts every attempt's time).
const EARLIER_FILE: &str = "earlier-attempts.json";

/// Why the last attempt failed (an error other than a stop), kept in the staging
/// directory so `status` reports the run as failed, with its error, rather than as
/// partial; the next attempt starts clean and removes it.
const FAILED_FILE: &str = "failed.json";

/// The failure marker.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FailedMarker {
    /// The error, as the command line prints it.
    pub error: String,
    /// Seconds the failed attempt ran.
    pub seconds: f64,
}

#[derive(Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct EarlierAttempts {
    attempts: usize,
    seconds: f64,
}

/// The done marker.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DoneMarker {
    /// The run's index in the manifest.
    pub index: usize,
    /// The task that was run, as the manifest stored it.
    pub task: serde_json::Value,
    /// Wall-clock seconds of the run: the attempt that finished, plus any stopped ones
    /// it continued.
    pub seconds: f64,
    /// How many stopped attempts it continued from their checkpoints (absent: none).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub resumed: usize,
    /// The run's summary.
    pub result: serde_json::Value,
}

/// What [`run_one`] did.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// The run had finished before; nothing was done.
    AlreadyDone(DoneMarker),
    /// The run ran now (after removing a killed attempt's staging directory, if
    /// `cleaned`; continuing a stopped attempt's checkpoint, if `resumed`).
    Ran {
        /// Its marker.
        marker: DoneMarker,
        /// Whether a stale staging directory was removed first.
        cleaned: bool,
        /// Whether it continued a stopped attempt from its checkpoint.
        resumed: bool,
    },
}

/// Where a run stands.
#[derive(Debug, Clone, PartialEq)]
pub enum RunState {
    /// Finished (its marker).
    Done(DoneMarker),
    /// Not finished, and a staging directory is there: running now, killed or failed
    /// (a stopped run that is running again is this too).
    Partial,
    /// Stopped with a checkpoint (Ctrl-C, SIGTERM): the next attempt continues it.
    Stopped,
    /// Its last attempt failed with an error (a diverged loss, bad input); the next
    /// attempt starts it again from scratch.
    Failed(FailedMarker),
    /// Not started; every dependency has finished.
    Ready,
    /// Not started; waiting for a dependency.
    Waiting,
}

fn io_err(action: &'static str, path: &Path, source: std::io::Error) -> MadError {
    MadError::Io {
        action,
        path: path.to_path_buf(),
        source,
    }
}

/// The staging directory of run `index`: `.NAME.partial` beside its output.
pub fn staging_dir<T>(manifest: &Manifest<T>, index: usize) -> PathBuf {
    let out = manifest.out_dir(index);
    let name = out
        .file_name()
        .expect("validated outputs end in a name")
        .to_string_lossy()
        .into_owned();
    out.with_file_name(format!(".{name}.partial"))
}

/// The done marker of run `index`, if it has finished. A marker that is not the
/// manifest's task is an error (the output belongs to another manifest).
pub fn done_marker<T: Serialize>(
    manifest: &Manifest<T>,
    index: usize,
) -> Result<Option<DoneMarker>> {
    let path = manifest.out_dir(index).join(DONE_FILE);
    if !path.exists() {
        return Ok(None);
    }
    let marker: DoneMarker = mad::io::read_json(&path)?;
    let task = task_json(&manifest.runs[index].task);
    if marker.task != task || marker.index != index {
        return Err(MadError::mismatch(
            format!("`{}`", path.display()),
            format!(
                "it records run {} with other settings than run {index} of the manifest; remove that output or write the sweep elsewhere",
                marker.index
            ),
        ));
    }
    Ok(Some(marker))
}

fn task_json<T: Serialize>(task: &T) -> serde_json::Value {
    serde_json::to_value(task).expect("serializing a task")
}

fn check_index<T>(manifest: &Manifest<T>, index: usize) -> Result<()> {
    if index >= manifest.len() {
        return Err(MadError::input(
            format!("run index {index}"),
            format!(
                "is out of range: the manifest `{}` has {} runs (0 to {})",
                manifest.path().display(),
                manifest.len(),
                manifest.len().saturating_sub(1)
            ),
        ));
    }
    Ok(())
}

/// Run `index` of `manifest` unless it has finished (see the module docs). Every
/// dependency must have finished.
pub fn run_one<T: Job + Serialize>(manifest: &Manifest<T>, index: usize) -> Result<Outcome> {
    run_one_with(manifest, index, None)
}

/// [`run_one`], stoppable through `stop`: a stopped trainer leaves its checkpoint in the
/// staging directory and the next attempt continues from it.
pub fn run_one_with<T: Job + Serialize>(
    manifest: &Manifest<T>,
    index: usize,
    stop: Option<Arc<AtomicBool>>,
) -> Result<Outcome> {
    check_index(manifest, index)?;
    if let Some(marker) = done_marker(manifest, index)? {
        return Ok(Outcome::AlreadyDone(marker));
    }
    let entry = &manifest.runs[index];
    for &d in &entry.deps {
        if done_marker(manifest, d)?.is_none() {
            return Err(MadError::input(
                format!("run {index} (`{}`)", entry.out.display()),
                format!(
                    "needs run {d} (`{}`), which has not finished; run it first",
                    manifest.runs[d].out.display()
                ),
            ));
        }
    }
    let path = attempt_file(manifest, index);
    if let Some(parent) = path.parent() {
        mad::io::create_dir(parent)?;
    }
    // Taking the attempt file is the check: it is created exclusively (`create_new`), so of
    // two executors that start one run at once exactly one runs it. A live holder on this
    // machine may be a stopped executor's child still saving its checkpoint (or finishing
    // a run that cannot stop): give it time to end.
    let deadline = std::time::Instant::now() + HOLDER_WAIT;
    let _attempt = loop {
        match LockFile::try_acquire(&path, stale_attempt)? {
            Acquired::Taken(lock) => break lock,
            Acquired::Busy(holder) if std::time::Instant::now() >= deadline => {
                let holder = holder.map_or_else(
                    || {
                        format!(
                            "a process whose attempt file `{}` cannot be read",
                            path.display()
                        )
                    },
                    |h| h.to_string(),
                );
                return Err(MadError::input(
                    format!("run {index} (`{}`)", entry.out.display()),
                    format!(
                        "is being run by {holder}; wait for it to finish or stop it (if none runs, remove `{}`)",
                        path.display()
                    ),
                ));
            }
            Acquired::Busy(_) => std::thread::sleep(std::time::Duration::from_millis(200)),
        }
    };
    // Another executor may have finished the run while this one waited for it.
    if let Some(marker) = done_marker(manifest, index)? {
        return Ok(Outcome::AlreadyDone(marker));
    }
    // This process alone runs the run now: a run-directory lock an earlier attempt left
    // on its staging directory (killed, or on another node before a requeue) is stale.
    lock::clear_stale(
        &output::lock_path(&staging_dir(manifest, index))?,
        stale_attempt,
    )?;
    // The attempt file is removed when `_attempt` is dropped, whatever the outcome.
    attempt(manifest, index, stop)
}

/// Who runs a run now: `.NAME.attempt` beside its output, so that a second executor (a
/// restarted `sweep local` while the killed one's child still runs) does not remove a live
/// attempt's staging directory. An attempt file of another host, or of a process that is
/// gone, is stale (a requeued array task's previous attempt) and is replaced.
fn stale_attempt(holder: &Holder) -> bool {
    holder.host != lock::this_host() || holder.gone()
}

/// How long [`run_one`] waits for another live process of this machine that holds the run
/// (longer than a stopped sweep child's grace period).
const HOLDER_WAIT: std::time::Duration = std::time::Duration::from_secs(45);

/// The pid of another live process of this machine that is running run `index` now.
fn live_holder<T>(manifest: &Manifest<T>, index: usize) -> Option<u32> {
    let bytes = std::fs::read(attempt_file(manifest, index)).ok()?;
    let h: Holder = serde_json::from_slice(&bytes).ok()?;
    (h.host == lock::this_host() && h.pid != std::process::id() && lock::alive(h.pid))
        .then_some(h.pid)
}

fn attempt_file<T>(manifest: &Manifest<T>, index: usize) -> PathBuf {
    let staging = staging_dir(manifest, index);
    staging.with_extension("attempt")
}

/// One attempt at run `index`: continue a stopped attempt's checkpoint, or clean; execute
/// into the staging directory, mark, rename.
fn attempt<T: Job + Serialize>(
    manifest: &Manifest<T>,
    index: usize,
    stop: Option<Arc<AtomicBool>>,
) -> Result<Outcome> {
    let entry = &manifest.runs[index];
    let out = manifest.out_dir(index);
    let staging = staging_dir(manifest, index);
    let earlier_file = staging.join(EARLIER_FILE);
    // A stopped trainer's checkpoint is kept; anything else a killed attempt left is not.
    let resume = staging.exists()
        && entry.task.resumable()
        && earlier_file.exists()
        && SavedCheckpoint::latest(&staging)?.is_some();
    let cleaned = staging.exists() && !resume;
    if cleaned {
        std::fs::remove_dir_all(&staging).map_err(|e| io_err("removing", &staging, e))?;
    }
    let earlier: EarlierAttempts = if resume {
        mad::io::read_json(&earlier_file)?
    } else {
        mad::io::create_dir(&staging)?;
        EarlierAttempts::default()
    };
    let start = std::time::Instant::now();
    let how = Execution { resume, stop };
    let result = match entry.task.execute(&manifest.root, &staging, &how) {
        Ok(result) => result,
        Err(e @ MadError::Interrupted { .. }) => {
            // Stopped with a checkpoint: count this attempt's time for the one that
            // continues it.
            let earlier = EarlierAttempts {
                attempts: earlier.attempts + 1,
                seconds: earlier.seconds + start.elapsed().as_secs_f64(),
            };
            mad::io::write_json(&earlier_file, &earlier)?;
            return Err(e);
        }
        Err(e) => {
            // A continued attempt that failed otherwise must not be continued again (a
            // checkpoint that cannot be read would fail every attempt): the next starts
            // clean.
            if resume {
                let _ = std::fs::remove_file(&earlier_file);
            }
            let failed = FailedMarker {
                error: e.to_string(),
                seconds: start.elapsed().as_secs_f64(),
            };
            // Best effort: the error itself is what the caller reports.
            let _ = mad::io::write_json(&staging.join(FAILED_FILE), &failed);
            return Err(e);
        }
    };
    let marker = DoneMarker {
        index,
        task: task_json(&entry.task),
        seconds: earlier.seconds + start.elapsed().as_secs_f64(),
        resumed: earlier.attempts,
        result,
    };
    mad::io::write_json(&staging.join(DONE_FILE), &marker)?;
    // An output without a marker is no finished run (a hand-made directory, or one left
    // by an older layout); it makes way.
    if out.exists() {
        std::fs::remove_dir_all(&out).map_err(|e| io_err("removing", &out, e))?;
    }
    std::fs::rename(&staging, &out).map_err(|e| io_err("renaming", &staging, e))?;
    // The marker counts the earlier attempts now (removed only after the commit, so a kill
    // before it still continues the checkpoint).
    let _ = std::fs::remove_file(out.join(EARLIER_FILE));
    if let Some(parent) = out.parent() {
        // Make the rename durable; a failure here loses nothing but durability.
        if let Ok(dir) = std::fs::File::open(parent) {
            let _ = dir.sync_all();
        }
    }
    Ok(Outcome::Ran {
        marker,
        cleaned,
        resumed: resume,
    })
}

/// Why run `index`'s last attempt failed, if it did and no attempt is running now.
pub fn failed_marker<T>(manifest: &Manifest<T>, index: usize) -> Option<FailedMarker> {
    if live_holder(manifest, index).is_some() {
        return None;
    }
    mad::io::read_json(&staging_dir(manifest, index).join(FAILED_FILE)).ok()
}

/// Whether run `index` was stopped with a checkpoint that its next attempt continues.
pub fn stopped_with_checkpoint<T>(manifest: &Manifest<T>, index: usize) -> bool {
    staging_dir(manifest, index).join(EARLIER_FILE).exists()
}

/// Where every run stands.
pub fn status<T: Serialize>(manifest: &Manifest<T>) -> Result<Vec<RunState>> {
    let mut states: Vec<RunState> = Vec::with_capacity(manifest.len());
    for (i, r) in manifest.runs.iter().enumerate() {
        let state = if let Some(m) = done_marker(manifest, i)? {
            RunState::Done(m)
        } else if stopped_with_checkpoint(manifest, i) && live_holder(manifest, i).is_none() {
            RunState::Stopped
        } else if let Some(failed) = failed_marker(manifest, i) {
            RunState::Failed(failed)
        } else if staging_dir(manifest, i).exists() {
            RunState::Partial
        } else if r
            .deps
            .iter()
            .all(|&d| matches!(states[d], RunState::Done(_)))
        {
            RunState::Ready
        } else {
            RunState::Waiting
        };
        states.push(state);
    }
    Ok(states)
}

/// The runs a local executor may start now: not finished, not started, not blocked by a
/// failed run, and with every dependency finished; in index order.
pub fn startable(
    deps: &[Vec<usize>],
    finished: &[bool],
    started: &[bool],
    failed: &[bool],
) -> Vec<usize> {
    (0..deps.len())
        .filter(|&i| !finished[i] && !started[i] && !failed[i])
        .filter(|&i| deps[i].iter().all(|&d| finished[d]))
        .collect()
}

/// `ready` (run indices) in the order a local executor starts them: by
/// [`Job::priority`], then by index.
pub fn by_priority<T: Job>(manifest: &Manifest<T>, mut ready: Vec<usize>) -> Vec<usize> {
    ready.sort_by_key(|&i| start_order(manifest, i));
    ready
}

/// Where run `i` stands in the order ready runs start: its priority, then its index.
fn start_order<T: Job>(manifest: &Manifest<T>, i: usize) -> (u64, usize) {
    (manifest.runs[i].task.priority(), i)
}

/// The runs that can never run because a run they need (directly or not) failed.
pub fn blocked(deps: &[Vec<usize>], failed: &[bool]) -> Vec<bool> {
    let mut out = vec![false; deps.len()];
    // Dependencies have smaller indices, so one pass in order sees them first.
    for i in 0..deps.len() {
        out[i] = deps[i].iter().any(|&d| failed[d] || out[d]);
    }
    out
}

/// The built-in estimates ([`Job::estimate_secs`]) scaled by what this machine measured:
/// for each cost class, the median ratio of measured to estimated seconds over its
/// [`Calibration::RECENT`] latest finished runs (by index, which is the order a sweep runs
/// them in, so the conditions of now count and a paused outlier does not). A class with
/// no finished run yet takes the median ratio over every class's recent runs.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Calibration {
    by_class: BTreeMap<&'static str, (f64, usize)>,
    pooled: Option<f64>,
}

impl Calibration {
    /// How many of a class's latest finished runs calibrate it.
    pub const RECENT: usize = 10;
    /// Runs estimated below this many seconds are too short to calibrate with (start-up
    /// time dominates them).
    pub const MIN_ESTIMATE_SECS: f64 = 1.0;

    /// From the finished runs among `states` (as [`status`] returns them).
    pub fn from_states<T: Job>(manifest: &Manifest<T>, states: &[RunState]) -> Calibration {
        let mut ratios: BTreeMap<&'static str, Vec<f64>> = BTreeMap::new();
        for (r, state) in manifest.runs.iter().zip(states).rev() {
            let RunState::Done(marker) = state else {
                continue;
            };
            let estimate = r.task.estimate_secs();
            if estimate < Self::MIN_ESTIMATE_SECS || !marker.seconds.is_finite() {
                continue;
            }
            let v = ratios.entry(r.task.cost_class()).or_default();
            if v.len() < Self::RECENT {
                v.push(marker.seconds / estimate);
            }
        }
        let all: Vec<f64> = ratios.values().flatten().copied().collect();
        Calibration {
            pooled: (!all.is_empty()).then(|| median(&all)),
            by_class: ratios
                .into_iter()
                .map(|(class, v)| {
                    let n = v.len();
                    (class, (median(&v), n))
                })
                .collect(),
        }
    }

    /// The factor a class's estimates are scaled by (1 with nothing measured).
    pub fn factor(&self, class: &str) -> f64 {
        match self.by_class.get(class) {
            Some(&(f, _)) => f,
            None => self.pooled.unwrap_or(1.0),
        }
    }

    /// A run's calibrated estimate in seconds.
    pub fn secs<T: Job>(&self, task: &T) -> f64 {
        task.estimate_secs() * self.factor(task.cost_class())
    }

    /// Whether any finished run calibrates the estimates.
    pub fn is_measured(&self) -> bool {
        self.pooled.is_some()
    }

    /// One line for a plan: `φ ×0.36 (10 runs), GCSL ×0.25 (10 runs), others ×0.4`.
    pub fn summary(&self) -> String {
        let mut parts: Vec<String> = self
            .by_class
            .iter()
            .map(|(class, (f, n))| format!("{class} ×{f:.2} ({n} runs)"))
            .collect();
        if let Some(p) = self.pooled {
            parts.push(format!("others ×{p:.2}"));
        }
        parts.join(", ")
    }
}

/// Estimated wall-clock seconds of the runs not yet finished on `jobs` parallel workers,
/// scheduled as the local executor does: whenever a worker is free it starts the ready
/// run first in [`by_priority`] order (every dependency finished), each taking its
/// estimate scaled by `calibration`.
pub fn estimate_wall_secs<T: Job>(
    manifest: &Manifest<T>,
    finished: &[bool],
    jobs: usize,
    calibration: &Calibration,
) -> f64 {
    use std::cmp::Reverse;
    use std::collections::BinaryHeap;
    let jobs = jobs.max(1);
    let n = manifest.len();
    let mut waiting_on: Vec<usize> = manifest
        .runs
        .iter()
        .map(|r| r.deps.iter().filter(|&&d| !finished[d]).count())
        .collect();
    let mut dependents: Vec<Vec<usize>> = vec![Vec::new(); n];
    for (i, r) in manifest.runs.iter().enumerate() {
        for &d in &r.deps {
            dependents[d].push(i);
        }
    }
    let key = |i: usize| Reverse(start_order(manifest, i));
    let mut ready: BinaryHeap<Reverse<(u64, usize)>> = (0..n)
        .filter(|&i| !finished[i] && waiting_on[i] == 0)
        .map(key)
        .collect();
    // (end time, run) of the runs in progress.
    let mut running: Vec<(f64, usize)> = Vec::new();
    let mut now = 0.0f64;
    loop {
        while running.len() < jobs {
            let Some(Reverse((_, i))) = ready.pop() else {
                break;
            };
            running.push((now + calibration.secs(&manifest.runs[i].task), i));
        }
        let Some(k) = (0..running.len()).min_by(|&a, &b| running[a].0.total_cmp(&running[b].0))
        else {
            break;
        };
        let (t, i) = running.swap_remove(k);
        now = t;
        for &j in &dependents[i] {
            waiting_on[j] -= 1;
            if waiting_on[j] == 0 && !finished[j] {
                ready.push(key(j));
            }
        }
    }
    now
}

/// One run's line of the aggregate.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AggregateRow {
    /// Index.
    pub index: usize,
    /// Output directory, relative to the sweep directory.
    pub out: PathBuf,
    /// Progress label.
    pub label: String,
    /// Seconds of its finished attempt.
    pub seconds: f64,
    /// Its summary.
    pub result: serde_json::Value,
}

/// The file [`aggregate`] writes into the sweep directory.
pub const AGGREGATE_FILE: &str = "aggregate.json";

/// Gather every run's marker into `root/aggregate.json`; every run must have finished.
pub fn aggregate<T: Job + Serialize>(manifest: &Manifest<T>) -> Result<Vec<AggregateRow>> {
    let mut rows = Vec::with_capacity(manifest.len());
    for (i, r) in manifest.runs.iter().enumerate() {
        let marker = done_marker(manifest, i)?.ok_or_else(|| {
            MadError::input(
                format!("run {i} (`{}`)", r.out.display()),
                "has not finished, so the sweep cannot be aggregated yet",
            )
        })?;
        rows.push(AggregateRow {
            index: i,
            out: r.out.clone(),
            label: r.task.label(),
            seconds: marker.seconds,
            result: marker.result,
        });
    }
    mad::io::write_json(&manifest.root.join(AGGREGATE_FILE), &rows)?;
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::manifest::ManifestBuilder;
    use std::cell::Cell;

    thread_local! {
        // Each test runs on its own thread, so each sees only its own executions.
        static EXECUTIONS: Cell<usize> = const { Cell::new(0) };
    }

    /// A job that writes a file, or fails when told to.
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    struct Touch {
        text: String,
        fail: bool,
    }

    impl Job for Touch {
        fn label(&self) -> String {
            format!("touch {}", self.text)
        }
        fn estimate_secs(&self) -> f64 {
            0.0
        }
        fn execute(
            &self,
            _root: &Path,
            work: &Path,
            _how: &Execution,
        ) -> Result<serde_json::Value> {
            EXECUTIONS.with(|n| n.set(n.get() + 1));
            std::fs::write(work.join("out.txt"), &self.text).unwrap();
            if self.fail {
                return Err(MadError::input("touch", "was told to fail"));
            }
            Ok(serde_json::json!({ "len": self.text.len() }))
        }
    }

    fn temp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("mad-sweep-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    fn two_stage(root: &Path, fail_second: bool) -> Manifest<Touch> {
        let mut b = ManifestBuilder::new();
        let a = b.add(
            "a",
            &[],
            Touch {
                text: "a".into(),
                fail: false,
            },
        );
        b.add(
            "b",
            &[a],
            Touch {
                text: "b".into(),
                fail: fail_second,
            },
        );
        b.build(root).unwrap()
    }

    #[test]
    fn a_finished_run_is_never_redone_and_a_killed_one_is_cleaned() {
        let root = temp("idem");
        let m = two_stage(&root, false);
        m.write().unwrap();
        let m: Manifest<Touch> = Manifest::read(&root).unwrap();
        // Run 1 needs run 0.
        assert!(run_one(&m, 1).is_err());
        assert!(matches!(
            run_one(&m, 0).unwrap(),
            Outcome::Ran { cleaned: false, .. }
        ));
        let before = EXECUTIONS.with(Cell::get);
        assert!(matches!(run_one(&m, 0).unwrap(), Outcome::AlreadyDone(_)));
        assert_eq!(EXECUTIONS.with(Cell::get), before, "no redo");
        // A killed attempt of run 1: a staging directory with half its files.
        let staging = staging_dir(&m, 1);
        std::fs::create_dir_all(&staging).unwrap();
        std::fs::write(staging.join("half"), "x").unwrap();
        assert!(matches!(status(&m).unwrap()[1], RunState::Partial));
        assert!(matches!(
            run_one(&m, 1).unwrap(),
            Outcome::Ran { cleaned: true, .. }
        ));
        assert!(!staging.exists());
        let out = m.out_dir(1);
        assert!(!out.join("half").exists());
        assert_eq!(std::fs::read_to_string(out.join("out.txt")).unwrap(), "b");
        assert!(status(&m)
            .unwrap()
            .iter()
            .all(|s| matches!(s, RunState::Done(_))));
        let rows = aggregate(&m).unwrap();
        assert_eq!(rows[1].result["len"], 1);
        assert!(root.join(AGGREGATE_FILE).exists());
        assert!(run_one(&m, 2).is_err(), "out of range");
        std::fs::remove_dir_all(&root).unwrap();
    }

    #[test]
    fn a_failed_run_leaves_no_output_and_other_settings_are_refused() {
        let root = temp("fail");
        let m = two_stage(&root, true);
        run_one(&m, 0).unwrap();
        assert!(run_one(&m, 1).is_err());
        assert!(!m.out_dir(1).exists());
        // Reported as failed, with its error, not as partial or done.
        match &status(&m).unwrap()[1] {
            RunState::Failed(f) => assert!(f.error.contains("was told to fail"), "{f:?}"),
            other => panic!("expected a failed run, got {other:?}"),
        }
        assert!(aggregate(&m).is_err());
        // The next attempt starts clean: it fails again, and the marker is the new one.
        assert!(run_one(&m, 1).is_err());
        assert!(matches!(status(&m).unwrap()[1], RunState::Failed(_)));
        // The same directory, another manifest whose run 0 has other settings.
        let mut other = two_stage(&root, true);
        other.runs[0].task.text = "changed".into();
        assert!(matches!(run_one(&other, 0), Err(MadError::Mismatch { .. })));
        std::fs::remove_dir_all(&root).unwrap();
    }

    /// A job that takes a while, and counts its executions in a file of the sweep.
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    struct Slow;

    impl Job for Slow {
        fn label(&self) -> String {
            "slow".into()
        }
        fn estimate_secs(&self) -> f64 {
            0.3
        }
        fn execute(&self, root: &Path, work: &Path, _how: &Execution) -> Result<serde_json::Value> {
            use std::io::Write as _;
            let mut log = std::fs::OpenOptions::new()
                .create(true)
                .append(true)
                .open(root.join("executions"))
                .unwrap();
            log.write_all(b"ran\n").unwrap();
            std::thread::sleep(std::time::Duration::from_millis(300));
            std::fs::write(work.join("out.txt"), "slow").unwrap();
            Ok(serde_json::Value::Null)
        }
    }

    /// The attempt file was checked, then written: two executors starting one run at once
    /// could both pass and both run it (issue 30, item 9).
    #[test]
    fn two_executors_starting_one_run_at_once_run_it_once() {
        let root = temp("race");
        let mut b = ManifestBuilder::new();
        b.add("a", &[], Slow);
        let m = b.build(&root).unwrap();
        mad::io::create_dir(&root).unwrap();
        let barrier = std::sync::Barrier::new(2);
        let outcomes: Vec<Outcome> = std::thread::scope(|s| {
            let handles: Vec<_> = (0..2)
                .map(|_| {
                    s.spawn(|| {
                        barrier.wait();
                        run_one(&m, 0).unwrap()
                    })
                })
                .collect();
            handles.into_iter().map(|h| h.join().unwrap()).collect()
        });
        let runs = std::fs::read_to_string(root.join("executions")).unwrap();
        assert_eq!(runs.lines().count(), 1, "the run was executed once");
        let ran = outcomes
            .iter()
            .filter(|o| matches!(o, Outcome::Ran { .. }))
            .count();
        let done = outcomes
            .iter()
            .filter(|o| matches!(o, Outcome::AlreadyDone(_)))
            .count();
        assert_eq!((ran, done), (1, 1), "{outcomes:?}");
        assert!(!attempt_file(&m, 0).exists());
        std::fs::remove_dir_all(&root).unwrap();
    }

    #[test]
    fn a_live_attempt_of_another_process_is_not_disturbed() {
        let root = temp("live");
        let m = two_stage(&root, false);
        let staging = staging_dir(&m, 0);
        std::fs::create_dir_all(&staging).unwrap();
        // Process 1 (init) is alive on this machine: its attempt is left alone.
        let lock = attempt_file(&m, 0);
        std::fs::write(
            &lock,
            format!(r#"{{"host": "{}", "pid": 1}}"#, lock::this_host()),
        )
        .unwrap();
        let err = run_one(&m, 0).unwrap_err();
        assert!(
            err.to_string().contains("is being run by process 1"),
            "{err}"
        );
        assert!(staging.exists());
        // Another host's attempt is a requeued task's stale one.
        std::fs::write(&lock, r#"{"host": "elsewhere", "pid": 1}"#).unwrap();
        assert!(matches!(
            run_one(&m, 0).unwrap(),
            Outcome::Ran { cleaned: true, .. }
        ));
        assert!(!lock.exists());
        std::fs::remove_dir_all(&root).unwrap();
    }

    #[test]
    fn failures_block_their_dependents_only() {
        let deps = vec![vec![], vec![0], vec![], vec![1, 2]];
        let failed = [true, false, false, false];
        assert_eq!(blocked(&deps, &failed), [false, true, false, true]);
        let finished = [false, false, true, false];
        assert_eq!(
            startable(&deps, &finished, &[false; 4], &failed),
            Vec::<usize>::new()
        );
        assert_eq!(
            startable(&deps, &[false; 4], &[false; 4], &[false; 4]),
            [0, 2]
        );
    }

    /// A job of a named cost class estimated at `secs`.
    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    struct Costed {
        class: String,
        secs: f64,
        priority: u64,
    }

    impl Job for Costed {
        fn label(&self) -> String {
            self.class.clone()
        }
        fn estimate_secs(&self) -> f64 {
            self.secs
        }
        fn priority(&self) -> u64 {
            self.priority
        }
        fn cost_class(&self) -> &'static str {
            if self.class == "slow" {
                "slow"
            } else {
                "fast"
            }
        }
        fn execute(
            &self,
            _root: &Path,
            _work: &Path,
            _how: &Execution,
        ) -> Result<serde_json::Value> {
            Ok(serde_json::Value::Null)
        }
    }

    fn done(index: usize, seconds: f64) -> RunState {
        RunState::Done(DoneMarker {
            index,
            task: serde_json::Value::Null,
            seconds,
            resumed: 0,
            result: serde_json::Value::Null,
        })
    }

    #[test]
    fn calibration_scales_each_class_by_its_recent_measured_runs() {
        let mut b = ManifestBuilder::new();
        let job = |class: &str, secs: f64| Costed {
            class: class.into(),
            secs,
            priority: 0,
        };
        // Runs 0-12 "slow" (10 s each), 13-14 "fast" (4 s), 15 a 0.5 s run.
        for i in 0..13 {
            b.add(format!("s{i}"), &[], job("slow", 10.0));
        }
        b.add("f0", &[], job("fast", 4.0));
        b.add("f1", &[], job("fast", 4.0));
        b.add("tiny", &[], job("fast", 0.5));
        let m = b.build("/tmp/calibration").unwrap();

        let nothing: Vec<RunState> = (0..m.len()).map(|_| RunState::Ready).collect();
        let cal = Calibration::from_states(&m, &nothing);
        assert!(!cal.is_measured());
        assert_eq!(cal.factor("slow"), 1.0);

        // The first three slow runs ran paused (100 s); the ten latest took 5 s: only the
        // latest ten count, so the factor is 0.5, not pulled up by the old ones.
        let mut states = nothing.clone();
        for (i, s) in states.iter_mut().enumerate().take(13) {
            *s = done(i, if i < 3 { 100.0 } else { 5.0 });
        }
        let cal = Calibration::from_states(&m, &states);
        assert_eq!(cal.factor("slow"), 0.5);
        // No fast run has finished: they take the pooled median, 0.5.
        assert_eq!(cal.factor("fast"), 0.5);
        assert_eq!(cal.secs(&m.runs[13].task), 2.0);

        // One fast run took 12 s (3×); the 0.5 s run is too short to count.
        states[13] = done(13, 12.0);
        states[15] = done(15, 50.0);
        let cal = Calibration::from_states(&m, &states);
        assert_eq!(cal.factor("fast"), 3.0);
        assert_eq!(cal.factor("slow"), 0.5);
        assert!(
            cal.summary().contains("fast ×3.00 (1 runs)"),
            "{}",
            cal.summary()
        );

        // The wall estimate uses the calibrated seconds: only run 14 is left, 4 s × 3.
        let finished: Vec<bool> = (0..m.len()).map(|i| i != 14).collect();
        assert_eq!(estimate_wall_secs(&m, &finished, 2, &cal), 12.0);
        assert_eq!(
            estimate_wall_secs(&m, &finished, 2, &Calibration::default()),
            4.0
        );
    }

    #[test]
    fn ready_runs_start_by_priority_then_index() {
        let mut b = ManifestBuilder::new();
        for (i, p) in [2u64, 0, 1, 0, 2].into_iter().enumerate() {
            b.add(
                format!("r{i}"),
                &[],
                Costed {
                    class: "fast".into(),
                    secs: 1.0,
                    priority: p,
                },
            );
        }
        let m = b.build("/tmp/priority").unwrap();
        assert_eq!(by_priority(&m, vec![0, 1, 2, 3, 4]), [1, 3, 2, 0, 4]);
        assert_eq!(by_priority(&m, vec![0, 4]), [0, 4]);
    }

    #[test]
    fn the_wall_estimate_schedules_as_the_executor_does() {
        // Two long runs of seed 1, then seed 0's short run and the long one that needs
        // it. Seed first, on 2 workers: 2 and 0 at once, 3 after 2 (ends at 11), 1 after 0
        // (ends at 20). In index order it would be 0 and 1 first, 3 ending at 21.
        let mut b = ManifestBuilder::new();
        let job = |priority: u64, secs: f64| Costed {
            class: "fast".into(),
            secs,
            priority,
        };
        b.add("long-a", &[], job(1, 10.0));
        b.add("long-b", &[], job(1, 10.0));
        let short = b.add("short", &[], job(0, 1.0));
        b.add("after-short", &[short], job(0, 10.0));
        let m = b.build("/tmp/wall").unwrap();
        let none = Calibration::default();
        assert_eq!(estimate_wall_secs(&m, &[false; 4], 2, &none), 20.0);
        assert_eq!(estimate_wall_secs(&m, &[false; 4], 1, &none), 31.0);
        // Finished runs take no time and their dependents are ready at once.
        assert_eq!(
            estimate_wall_secs(&m, &[false, false, true, false], 2, &none),
            20.0
        );
        assert_eq!(estimate_wall_secs(&m, &[true; 4], 2, &none), 0.0);
    }
}
