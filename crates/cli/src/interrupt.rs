//! Ctrl-C (SIGINT) while a run trains: the first asks it to stop at its next log step (a
//! learning agent: at the end of its episode), where it saves a checkpoint and ends with
//! `MadError::Interrupted`, so `--resume` continues from exactly there; a second one ends
//! the process at once. The handler is installed only by the training commands and the
//! sweep executors ([`flag`]); every other command keeps the default (Ctrl-C ends it).
//! SIGTERM and SIGHUP keep their defaults too, so `nohup` still shields a sweep from a
//! logout.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};

/// The exit status of a process stopped by a signal it handled (128 + SIGINT).
pub const EXIT_INTERRUPTED: u8 = 130;

/// The stop flag, with the handler that sets it installed on first use.
pub fn flag() -> Arc<AtomicBool> {
    static FLAG: OnceLock<Arc<AtomicBool>> = OnceLock::new();
    Arc::clone(FLAG.get_or_init(|| {
        let flag = Arc::new(AtomicBool::new(false));
        let set = Arc::clone(&flag);
        let installed = ctrlc::set_handler(move || {
            if set.swap(true, Ordering::SeqCst) {
                std::process::exit(i32::from(EXIT_INTERRUPTED));
            }
            eprintln!("\nstopping at the next log step, with a checkpoint (again to quit at once)");
        });
        if let Err(e) = installed {
            eprintln!("warning: Ctrl-C will not stop runs cleanly ({e}); they resume from their latest checkpoint");
        }
        flag
    }))
}

/// Whether a stop was asked for.
pub fn requested(flag: &AtomicBool) -> bool {
    flag.load(Ordering::SeqCst)
}

/// Ask for a stop from within the process (a sweep's run whose executor is gone).
pub fn request(flag: &AtomicBool) {
    flag.store(true, Ordering::SeqCst);
}

/// Ask the child process `pid` to stop as Ctrl-C would (SIGINT). A child that has exited
/// already is no error.
pub fn stop_child(pid: u32) {
    use nix::sys::signal::{kill, Signal};
    use nix::unistd::Pid;
    if let Ok(pid) = i32::try_from(pid) {
        let _ = kill(Pid::from_raw(pid), Signal::SIGINT);
    }
}

/// A sweep stopped by Ctrl-C or SIGTERM: the finished runs are kept and the stopped ones
/// left checkpoints; the same command continues.
#[derive(Debug)]
pub struct Stopped {
    /// Runs finished, of `total`.
    pub finished: usize,
    /// Runs in the manifest.
    pub total: usize,
    /// Runs that stopped with a checkpoint.
    pub checkpointed: usize,
}

impl std::fmt::Display for Stopped {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "stopped: {} of {} runs have finished and are kept; {} stopped with a checkpoint and continue from it when the same command runs again",
            self.finished, self.total, self.checkpointed
        )
    }
}

impl std::error::Error for Stopped {}
