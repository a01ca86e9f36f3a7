//! The output directory of a run, and the rule that nothing is lost to a second run.
//!
//! A new run refuses a directory that already holds anything, unless told to continue
//! it ([`Existing::Resume`]) or to replace it ([`Existing::Overwrite`]). A replacing run
//! writes into a staging directory beside the old one and swaps it in only when it
//! finishes ([`RunDir::finish`]), so a run stopped or failed midway leaves the old contents
//! whole: its staging directory is removed when the unfinished [`RunDir`] is dropped (only
//! a run killed outright leaves one, which the next `Overwrite` removes).
//!
//! The swap is two renames (old → `.NAME.replaced`, staging → `NAME`); a crash between
//! them leaves both directories on disk and nothing lost.
//!
//! One run at a time: a run holds the lock `.NAME.lock` beside its directory from before it
//! looks at what the directory holds until it ends ([`super::lock`]), so of two runs started
//! on one directory at once exactly one proceeds and the other is refused with
//! [`MadError::RunLocked`]. A lock left by a killed run of this machine is stale and
//! replaced.

use super::lock::{Acquired, Holder, LockFile};
use crate::error::{MadError, Result};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// What to do when the output directory already holds something.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Existing {
    /// Refuse with [`MadError::OutputExists`] (the default everywhere).
    Refuse,
    /// Continue the run found there from its latest checkpoint.
    Resume,
    /// Start over; the old contents are replaced only when the new run finishes.
    Overwrite,
}

/// Where a run writes, and how it ends.
#[derive(Debug)]
pub struct RunDir {
    target: PathBuf,
    work: PathBuf,
    resuming: bool,
    stop: Option<Arc<AtomicBool>>,
    /// Whether [`RunDir::finish`] has put the results in place (an unfinished replacing
    /// run's staging directory is removed on drop).
    finished: bool,
    /// Held for the run's lifetime; released when the run ends (dropped or finished).
    _lock: LockFile,
}

fn io_err(action: &'static str, path: &Path, source: std::io::Error) -> MadError {
    MadError::Io {
        action,
        path: path.to_path_buf(),
        source,
    }
}

/// Whether `dir` exists and holds at least one entry (an error for a file, or a directory
/// that cannot be read): what decides whether an output directory is someone's work.
pub fn holds_something(dir: &Path) -> Result<bool> {
    if !dir.exists() {
        return Ok(false);
    }
    if !dir.is_dir() {
        return Err(MadError::input(
            format!("`{}`", dir.display()),
            "is a file, not a directory",
        ));
    }
    let mut entries = std::fs::read_dir(dir).map_err(|e| io_err("reading", dir, e))?;
    Ok(entries.next().is_some())
}

/// A sibling of `dir` named `.NAME.<suffix>`.
fn sibling(dir: &Path, suffix: &str) -> Result<PathBuf> {
    let name = dir.file_name().ok_or_else(|| {
        MadError::input(
            format!("`{}`", dir.display()),
            "names no directory (use a path that ends in a name)",
        )
    })?;
    Ok(dir.with_file_name(format!(".{}.{suffix}", name.to_string_lossy())))
}

fn remove_dir(dir: &Path) -> Result<()> {
    if dir.exists() {
        std::fs::remove_dir_all(dir).map_err(|e| io_err("removing", dir, e))?;
    }
    Ok(())
}

/// The lock file of the run directory `dir`: `.NAME.lock` beside it.
pub fn lock_path(dir: &Path) -> Result<PathBuf> {
    sibling(dir, "lock")
}

/// Take the lock of the run directory `dir`.
fn lock(dir: &Path) -> Result<LockFile> {
    let path = lock_path(dir)?;
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        crate::io::create_dir(parent)?;
    }
    match LockFile::try_acquire(&path, Holder::gone)? {
        Acquired::Taken(lock) => Ok(lock),
        Acquired::Busy(holder) => Err(MadError::RunLocked {
            path: dir.to_path_buf(),
            lock: path,
            holder: holder.map_or_else(
                || "a process that is still writing the lock, or left it damaged".into(),
                |h| h.to_string(),
            ),
        }),
    }
}

impl RunDir {
    /// Open `dir` for a run, following `existing` if it already holds something. The run
    /// holds the directory's lock until it ends; a directory another live run holds is
    /// refused with [`MadError::RunLocked`].
    pub fn open(dir: &Path, existing: Existing) -> Result<RunDir> {
        // The lock comes first: two runs that both found the directory free would
        // otherwise both write into it.
        let lock = lock(dir)?;
        let occupied = holds_something(dir)?;
        let work = match (existing, occupied) {
            (Existing::Refuse, true) => {
                return Err(MadError::OutputExists {
                    path: dir.to_path_buf(),
                })
            }
            (Existing::Overwrite, true) => {
                let staging = sibling(dir, "overwrite")?;
                remove_dir(&staging)?;
                staging
            }
            (Existing::Resume, false) => {
                return Err(MadError::NoCheckpoint {
                    path: dir.to_path_buf(),
                })
            }
            _ => dir.to_path_buf(),
        };
        crate::io::create_dir(&work)?;
        Ok(RunDir {
            target: dir.to_path_buf(),
            work,
            resuming: existing == Existing::Resume,
            stop: None,
            finished: false,
            _lock: lock,
        })
    }

    /// A fresh directory for a part of a larger run (`demo`'s `embedding/`), which must
    /// not exist yet or be empty.
    pub fn fresh(dir: &Path) -> Result<RunDir> {
        RunDir::open(dir, Existing::Refuse)
    }

    /// Where the run writes now (the target, or its staging directory when replacing).
    pub fn path(&self) -> &Path {
        &self.work
    }

    /// Where the results will be once the run finishes.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// Whether the run continues from a checkpoint.
    pub fn resuming(&self) -> bool {
        self.resuming
    }

    /// Let the caller stop the run: a trainer that sees `flag` set saves a checkpoint at
    /// its next log step (a learning agent: at the end of its current episode, with its
    /// log interval saved) and ends with [`MadError::Interrupted`]; `Existing::Resume`
    /// continues from there, to the weights and logs of an uninterrupted run. The front
    /// end decides what sets it (the CLI and the Python bindings: Ctrl-C).
    pub fn with_stop(mut self, flag: Arc<AtomicBool>) -> RunDir {
        self.stop = Some(flag);
        self
    }

    /// Whether a trainer should stop after `done` of its `steps` steps: the caller has
    /// asked (see [`RunDir::with_stop`]) and the run is not at its end. A trainer reads
    /// this once per step where it may stop (a log step, an episode's end), saves a
    /// checkpoint when it is true (so the run resumes from exactly there) and then
    /// returns [`RunDir::interrupted`].
    pub fn stopping(&self, done: usize, steps: usize) -> bool {
        done < steps
            && self
                .stop
                .as_ref()
                .is_some_and(|flag| flag.load(Ordering::Relaxed))
    }

    /// The error a stopped trainer returns after its checkpoint at step `done`: a run to
    /// continue ([`MadError::Interrupted`]), or, for a replacing run, whose staging
    /// directory goes when it is dropped, [`MadError::StoppedOverwrite`].
    pub fn interrupted(&self, done: usize) -> MadError {
        if self.work != self.target {
            return MadError::StoppedOverwrite {
                path: self.target.clone(),
                step: done,
            };
        }
        MadError::Interrupted {
            path: self.target.clone(),
            step: done,
        }
    }

    /// End the run: a replacing run's staging directory takes the old one's place, and
    /// the directory's lock is released. Returns the final directory.
    pub fn finish(mut self) -> Result<PathBuf> {
        if self.work != self.target {
            let replaced = sibling(&self.target, "replaced")?;
            remove_dir(&replaced)?;
            // From the first rename on, the staging directory holds the only copy of the
            // new results (and, if the second rename fails, the old ones are in
            // `replaced`): nothing is removed on drop any more.
            self.finished = true;
            std::fs::rename(&self.target, &replaced)
                .map_err(|e| io_err("renaming", &self.target, e))?;
            std::fs::rename(&self.work, &self.target)
                .map_err(|e| io_err("renaming", &self.work, e))?;
            remove_dir(&replaced)?;
        }
        self.finished = true;
        Ok(self.target.clone())
    }
}

impl Drop for RunDir {
    /// A replacing run that ends unfinished (stopped, failed, or unwinding from a panic)
    /// removes its staging directory, so the old directory stays exactly as it was and
    /// nothing is left beside it. (The lock is released after this, by its own drop.)
    fn drop(&mut self) {
        if !self.finished && self.work != self.target {
            let _ = std::fs::remove_dir_all(&self.work);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("mad-rundir-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn a_stop_flag_stops_only_once_set_and_never_at_the_last_step() {
        let d = temp("stop");
        let flag = Arc::new(AtomicBool::new(false));
        let run = RunDir::open(&d, Existing::Refuse)
            .unwrap()
            .with_stop(Arc::clone(&flag));
        assert!(!run.stopping(3, 10));
        flag.store(true, Ordering::Relaxed);
        assert!(run.stopping(4, 10));
        assert!(!run.stopping(10, 10), "a finished run is not stopped");
        match run.interrupted(4) {
            MadError::Interrupted { step: 4, path } => assert_eq!(path, d),
            other => panic!("expected Interrupted at step 4, got {other:?}"),
        }
        assert!(!RunDir::open(&temp("nostop"), Existing::Refuse)
            .unwrap()
            .stopping(0, 10));
        std::fs::remove_dir_all(&d).ok();
        std::fs::remove_dir_all(temp("nostop")).ok();
    }

    #[test]
    fn refuses_an_occupied_directory_and_accepts_an_empty_one() {
        let d = temp("refuse");
        let run = RunDir::open(&d, Existing::Refuse).unwrap();
        assert_eq!(run.path(), d);
        std::fs::write(d.join("config.json"), "{}").unwrap();
        drop(run);
        let err = RunDir::open(&d, Existing::Refuse).unwrap_err();
        assert!(matches!(err, MadError::OutputExists { .. }), "{err}");
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn overwrite_keeps_the_old_contents_until_the_new_run_finishes() {
        let d = temp("overwrite");
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join("old"), "old").unwrap();
        let run = RunDir::open(&d, Existing::Overwrite).unwrap();
        assert_ne!(run.path(), d);
        std::fs::write(run.path().join("new"), "new").unwrap();
        // Killed here: the old run is intact.
        assert!(d.join("old").exists() && !d.join("new").exists());
        let done = run.finish().unwrap();
        assert_eq!(done, d);
        assert!(!d.join("old").exists() && d.join("new").exists());
        assert!(!sibling(&d, "overwrite").unwrap().exists());
        assert!(!sibling(&d, "replaced").unwrap().exists());
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn two_runs_on_one_directory_at_once_exactly_one_proceeds() {
        let d = temp("two-runs");
        let barrier = std::sync::Barrier::new(2);
        let results: Vec<Result<RunDir>> = std::thread::scope(|s| {
            let handles: Vec<_> = (0..2)
                .map(|_| {
                    s.spawn(|| {
                        barrier.wait();
                        let run = RunDir::open(&d, Existing::Refuse);
                        // Both have tried before either ends.
                        barrier.wait();
                        run
                    })
                })
                .collect();
            handles.into_iter().map(|h| h.join().unwrap()).collect()
        });
        let (ran, refused): (Vec<_>, Vec<_>) = results.into_iter().partition(Result::is_ok);
        assert_eq!((ran.len(), refused.len()), (1, 1));
        let err = refused.into_iter().next().unwrap().unwrap_err().to_string();
        let lock = sibling(&d, "lock").unwrap();
        assert!(
            err.contains(&format!("`{}` is in use by another run", d.display()))
                && err.contains(&format!("process {}", std::process::id()))
                && err.contains(&lock.display().to_string())
                && err.contains("remove that lock file"),
            "{err}"
        );
        assert!(lock.exists(), "held while the run lives");
        drop(ran);
        assert!(!lock.exists(), "released when the run ends");
        // A finished run releases it too.
        RunDir::open(&d, Existing::Refuse)
            .unwrap()
            .finish()
            .unwrap();
        assert!(!lock.exists());
        std::fs::remove_dir_all(&d).unwrap();
    }

    /// An overwriting run stopped by Ctrl-C left `.NAME.overwrite` behind (issue 30, item
    /// 12): a stopped or failed one now removes it, and the old directory stays whole.
    #[test]
    fn an_unfinished_overwrite_removes_its_staging_directory_and_keeps_the_old_one() {
        let d = temp("overwrite-stopped");
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join("old"), "old").unwrap();
        let staging = sibling(&d, "overwrite").unwrap();
        let flag = Arc::new(AtomicBool::new(true));
        let run = RunDir::open(&d, Existing::Overwrite)
            .unwrap()
            .with_stop(Arc::clone(&flag));
        std::fs::create_dir_all(run.path().join("checkpoints")).unwrap();
        std::fs::write(run.path().join("new"), "new").unwrap();
        assert!(run.stopping(5, 10));
        match run.interrupted(5) {
            MadError::StoppedOverwrite { path, step: 5 } => assert_eq!(path, d),
            other => panic!("expected StoppedOverwrite, got {other:?}"),
        }
        drop(run);
        assert!(!staging.exists(), "the staging directory is removed");
        assert!(!lock_path(&d).unwrap().exists());
        let names: Vec<_> = std::fs::read_dir(&d)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, ["old"]);
        assert_eq!(std::fs::read_to_string(d.join("old")).unwrap(), "old");
        // A fresh or resumed run keeps what it wrote when dropped unfinished.
        let fresh = temp("fresh-dropped");
        let run = RunDir::open(&fresh, Existing::Refuse).unwrap();
        std::fs::write(run.path().join("config.json"), "{}").unwrap();
        drop(run);
        assert!(fresh.join("config.json").exists());
        std::fs::remove_dir_all(&d).unwrap();
        std::fs::remove_dir_all(&fresh).unwrap();
    }

    #[test]
    fn resume_needs_a_run() {
        let d = temp("resume");
        let err = RunDir::open(&d, Existing::Resume).unwrap_err();
        assert!(matches!(err, MadError::NoCheckpoint { .. }), "{err}");
    }
}
