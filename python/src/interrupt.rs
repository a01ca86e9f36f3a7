//! Long calls: run with the GIL released, stoppable by Ctrl-C.
//!
//! The work runs on a scoped thread; the calling thread, detached from the interpreter,
//! wakes every 50 ms to let Python run its signal handlers. On Ctrl-C it sets the stop
//! flag that the library's trainers check at every log step (`RunDir::with_stop`; they save a
//! checkpoint there before they stop), waits
//! for the work to return, and raises `KeyboardInterrupt`: nothing keeps running behind
//! the user's back, and a trainer's latest checkpoint resumes the run.

use pyo3::exceptions::PyKeyboardInterrupt;
use pyo3::prelude::*;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// Run `work(stop)` off the interpreter; Ctrl-C sets `stop` and raises
/// `KeyboardInterrupt` once `work` has returned.
pub fn run<T: Send>(
    py: Python<'_>,
    work: impl FnOnce(Arc<AtomicBool>) -> PyResult<T> + Send,
) -> PyResult<T> {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = Arc::clone(&stop);
    let (result, interrupted) = py.detach(move || {
        std::thread::scope(|s| {
            let handle = s.spawn(move || work(flag));
            let mut interrupted = false;
            while !handle.is_finished() {
                std::thread::sleep(Duration::from_millis(50));
                if !interrupted && Python::attach(|py| py.check_signals()).is_err() {
                    interrupted = true;
                    stop.store(true, Ordering::Relaxed);
                }
            }
            let result = match handle.join() {
                Ok(r) => r,
                Err(panic) => std::panic::resume_unwind(panic),
            };
            (result, interrupted)
        })
    });
    if interrupted {
        return Err(PyKeyboardInterrupt::new_err(
            "interrupted; a training run resumes from its latest checkpoint (resume=True)",
        ));
    }
    result
}
