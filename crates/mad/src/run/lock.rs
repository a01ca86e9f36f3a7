//! Exclusive lock files: one process at a time may hold a path.
//!
//! A lock is a file created with `create_new` (`O_EXCL`: of two processes that create it
//! at once, exactly one succeeds) holding its holder's host and process id, and removed
//! when the [`LockFile`] is dropped. (`File::try_lock` would do without the file's
//! contents, but needs Rust 1.89; the workspace supports 1.85.)
//!
//! A holder that was killed leaves its lock behind. Whoever finds a lock asks the caller's
//! rule whether its holder is gone ([`Holder::gone`]: a process of this machine that no
//! longer runs); a stale lock is replaced once, under a second, short-lived lock
//! (`NAME.break`), so that two processes that both find it stale cannot both replace it.
//!
//! This module reads `/proc` to tell whether a process runs; it sends no signal and has no
//! clock.

use crate::error::{MadError, Result};
use serde::{Deserialize, Serialize};
use std::io::Write as _;
use std::path::{Path, PathBuf};

/// Who holds a lock, as its file records it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Holder {
    /// The machine's name (Linux: `/proc/sys/kernel/hostname`; empty where unknown).
    pub host: String,
    /// The process id on that machine.
    pub pid: u32,
}

impl Holder {
    /// This process.
    pub fn this_process() -> Holder {
        Holder {
            host: this_host(),
            pid: std::process::id(),
        }
    }

    /// Whether this holder is known to have ended: a process of this machine that has no
    /// `/proc` entry, or is a zombie. A holder on another machine, or on a system without
    /// `/proc`, may still run, so it is not gone.
    pub fn gone(&self) -> bool {
        self.host == this_host() && Path::new("/proc/self").exists() && !alive(self.pid)
    }
}

impl std::fmt::Display for Holder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.host.is_empty() {
            write!(f, "process {}", self.pid)
        } else {
            write!(f, "process {} on {}", self.pid, self.host)
        }
    }
}

/// This machine's name (Linux), or empty where it cannot be read.
pub fn this_host() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|s| s.trim().to_string())
        .unwrap_or_default()
}

/// Whether a process of this machine is alive (Linux: it has a `/proc` entry and is no
/// zombie — a killed parent's child that has exited stays one until its new parent reaps
/// it, which a container's init may never do).
pub fn alive(pid: u32) -> bool {
    let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
        return false;
    };
    // `PID (COMM) STATE ...`; COMM may hold spaces and parentheses.
    let state = stat
        .rsplit_once(')')
        .and_then(|(_, rest)| rest.trim_start().chars().next());
    !matches!(state, Some('Z' | 'X') | None)
}

/// A lock this process holds; the file is removed when it is dropped.
#[derive(Debug)]
pub struct LockFile {
    path: PathBuf,
    holder: Holder,
}

/// What [`LockFile::try_acquire`] found.
#[derive(Debug)]
pub enum Acquired {
    /// The lock is ours.
    Taken(LockFile),
    /// Another holder has it: the one its file names, or `None` when the file cannot be
    /// read as a holder (it is being written, or was damaged).
    Busy(Option<Holder>),
}

fn io_err(action: &'static str, path: &Path, source: std::io::Error) -> MadError {
    MadError::Io {
        action,
        path: path.to_path_buf(),
        source,
    }
}

/// Create `path` holding `holder`, unless it exists (`Ok(false)`).
fn create(path: &Path, holder: &Holder) -> Result<bool> {
    let mut file = match std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(path)
    {
        Ok(f) => f,
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => return Ok(false),
        Err(e) => return Err(io_err("creating", path, e)),
    };
    let text = serde_json::to_string(holder).expect("a holder is a string and a number");
    if let Err(e) = file
        .write_all(text.as_bytes())
        .and_then(|()| file.sync_all())
    {
        let _ = std::fs::remove_file(path);
        return Err(io_err("writing", path, e));
    }
    Ok(true)
}

/// What a lock file says: `None` when it is gone, `Some(None)` when it cannot be read as
/// a holder. A lock is created empty and then written, so an empty or partial one is read
/// again for a little while (up to [`WRITE_WAIT_TRIES`] ms) before it counts as damaged.
fn read_holder(path: &Path) -> Option<Option<Holder>> {
    for _ in 0..WRITE_WAIT_TRIES {
        match std::fs::read(path) {
            Ok(bytes) => match serde_json::from_slice(&bytes) {
                Ok(h) => return Some(Some(h)),
                Err(_) => std::thread::sleep(std::time::Duration::from_millis(1)),
            },
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return None,
            Err(_) => return Some(None),
        }
    }
    Some(None)
}

/// How many times (1 ms apart) an unreadable lock is read again: its creator writes it
/// in one call right after creating it.
const WRITE_WAIT_TRIES: usize = 100;

impl LockFile {
    /// Take the lock at `path` for this process. A lock found there whose holder `stale`
    /// says has ended is replaced, once; any other is [`Acquired::Busy`].
    ///
    /// # Errors
    /// If the file cannot be created or written (a missing folder, a read-only disk).
    pub fn try_acquire(path: &Path, stale: impl Fn(&Holder) -> bool) -> Result<Acquired> {
        let me = Holder::this_process();
        let mut replaced = false;
        // Three tries: a lock removed between our create and our read is tried again,
        // and a stale one is replaced once.
        for _ in 0..3 {
            if create(path, &me)? {
                return Ok(Acquired::Taken(LockFile {
                    path: path.to_path_buf(),
                    holder: me,
                }));
            }
            match read_holder(path) {
                None => continue,
                Some(Some(h)) if !replaced && stale(&h) => {
                    replaced = true;
                    if !break_stale(path, &h, &me)? {
                        return Ok(Acquired::Busy(Some(h)));
                    }
                }
                Some(other) => return Ok(Acquired::Busy(other)),
            }
        }
        Ok(Acquired::Busy(read_holder(path).flatten()))
    }

    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// Remove the lock at `path` if `stale` says its holder has ended (for a caller that holds
/// a lock above it: a sweep's attempt file makes any lock of the run's staging directory
/// an earlier attempt's). Returns whether one was removed; a lock that is not stale, or
/// cannot be read, stays.
///
/// # Errors
/// If a stale lock cannot be removed.
pub fn clear_stale(path: &Path, stale: impl Fn(&Holder) -> bool) -> Result<bool> {
    match read_holder(path) {
        Some(Some(h)) if stale(&h) => break_stale(path, &h, &Holder::this_process()),
        _ => Ok(false),
    }
}

/// Remove the stale lock `path` of `holder`, under the lock `path.break`: of several
/// processes that found it stale, one removes it (the others find `.break` taken, or the
/// lock no longer `holder`'s). Returns whether the way is clear to create the lock.
fn break_stale(path: &Path, holder: &Holder, me: &Holder) -> Result<bool> {
    let mut name = path.as_os_str().to_owned();
    name.push(".break");
    let breaker = PathBuf::from(name);
    if !create(&breaker, me)? {
        // Another process is replacing it now (or died doing so: the lock's error names
        // the file to remove).
        return Ok(false);
    }
    let still_stale = read_holder(path).is_none_or(|h| h.as_ref() == Some(holder));
    let removed = still_stale
        && match std::fs::remove_file(path) {
            Ok(()) => true,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => true,
            Err(e) => {
                let _ = std::fs::remove_file(&breaker);
                return Err(io_err("removing", path, e));
            }
        };
    let _ = std::fs::remove_file(&breaker);
    Ok(removed)
}

impl Drop for LockFile {
    fn drop(&mut self) {
        // Only our own lock: one removed by hand and taken by another run stays theirs.
        if read_holder(&self.path).flatten().as_ref() == Some(&self.holder) {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("mad-lock-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn one_holder_at_a_time_and_the_lock_goes_with_it() {
        let d = temp("one");
        let path = d.join(".x.lock");
        let Acquired::Taken(lock) = LockFile::try_acquire(&path, Holder::gone).unwrap() else {
            panic!("a free lock is taken");
        };
        let held: Holder = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
        assert_eq!(held, Holder::this_process());
        // This process is alive: its lock is no stale one, even to itself.
        match LockFile::try_acquire(&path, Holder::gone).unwrap() {
            Acquired::Busy(Some(h)) => assert_eq!(h, Holder::this_process()),
            other => panic!("expected Busy, got {other:?}"),
        }
        drop(lock);
        assert!(!path.exists());
        assert!(matches!(
            LockFile::try_acquire(&path, Holder::gone).unwrap(),
            Acquired::Taken(_)
        ));
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_dead_holders_lock_is_replaced_and_a_foreign_hosts_is_not() {
        let d = temp("stale");
        let path = d.join(".x.lock");
        // A pid above Linux's pid_max (2²²) runs nowhere.
        let dead = Holder {
            host: this_host(),
            pid: 1 << 23,
        };
        std::fs::write(&path, serde_json::to_string(&dead).unwrap()).unwrap();
        let Acquired::Taken(lock) = LockFile::try_acquire(&path, Holder::gone).unwrap() else {
            panic!("a dead holder's lock is replaced");
        };
        assert!(!path.with_extension("lock.break").exists());
        drop(lock);
        let foreign = Holder {
            host: format!("{}-elsewhere", this_host()),
            pid: 1 << 23,
        };
        std::fs::write(&path, serde_json::to_string(&foreign).unwrap()).unwrap();
        match LockFile::try_acquire(&path, Holder::gone).unwrap() {
            Acquired::Busy(Some(h)) => assert_eq!(h, foreign),
            other => panic!("expected Busy, got {other:?}"),
        }
        // An unreadable lock (being written, or damaged) is busy, holder unknown.
        std::fs::write(&path, "").unwrap();
        assert!(matches!(
            LockFile::try_acquire(&path, Holder::gone).unwrap(),
            Acquired::Busy(None)
        ));
        assert_eq!(std::fs::read(&path).unwrap(), b"", "left as it was");
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn of_many_threads_racing_for_a_lock_exactly_one_takes_it() {
        let d = temp("race");
        let path = d.join(".x.lock");
        let barrier = std::sync::Barrier::new(8);
        let taken: Vec<bool> = std::thread::scope(|s| {
            let handles: Vec<_> = (0..8)
                .map(|_| {
                    s.spawn(|| {
                        barrier.wait();
                        // Hold it until every thread has tried.
                        let got = LockFile::try_acquire(&path, Holder::gone).unwrap();
                        barrier.wait();
                        matches!(got, Acquired::Taken(_))
                    })
                })
                .collect();
            handles.into_iter().map(|h| h.join().unwrap()).collect()
        });
        assert_eq!(taken.iter().filter(|&&t| t).count(), 1, "{taken:?}");
        assert!(!path.exists());
        std::fs::remove_dir_all(&d).unwrap();
    }
}
