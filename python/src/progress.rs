//! Progress of a long call from Python: a plain line on stderr at each tenth of the run
//! (step, loss, elapsed time), which reads the same in a terminal, a notebook's log and a
//! SLURM output file. Off unless the caller asks (`progress=True`).

use std::time::Instant;

pub struct Lines {
    what: &'static str,
    enabled: bool,
    next: usize,
    start: Instant,
}

impl Lines {
    pub fn new(what: &'static str, enabled: bool) -> Self {
        Lines {
            what,
            enabled,
            next: 0,
            start: Instant::now(),
        }
    }

    /// Report `step` of `total` with the interval's mean `loss`.
    pub fn report(&mut self, step: usize, total: usize, loss: f64) {
        if !self.enabled || total == 0 || (step < self.next && step < total) {
            return;
        }
        let tenth = total.div_ceil(10).max(1);
        self.next = (step / tenth + 1) * tenth;
        eprintln!(
            "{}: step {step}/{total}, loss {loss:.4} ({:.0} s)",
            self.what,
            self.start.elapsed().as_secs_f64()
        );
    }
}
