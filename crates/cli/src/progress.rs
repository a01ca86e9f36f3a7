//! Progress on stderr: a bar on a terminal; elsewhere (SLURM, nohup, CI logs), where a bar
//! would be hidden, a plain line at each log step (each `set_position`), at most one per
//! hundredth of the work, and at each tenth of `inc`-counted work.

use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::Instant;

/// A progress display over `len` items.
pub struct Bar {
    inner: Option<ProgressBar>,
    plain: Plain,
}

struct Plain {
    len: u64,
    unit: String,
    position: AtomicU64,
    printed: AtomicU64,
    message: Mutex<String>,
    start: Instant,
}

/// A bar over `len` items of `unit` (e.g. "episodes").
pub fn bar(len: u64, unit: &str) -> Bar {
    let inner = std::io::stderr().is_terminal().then(|| {
        let pb = ProgressBar::new(len);
        pb.set_style(
            ProgressStyle::with_template(&format!(
                "{{spinner}} [{{elapsed_precise}}] {{bar:40}} {{pos}}/{{len}} {unit} ({{per_sec}}, ETA {{eta}}) {{msg}}"
            ))
            .expect("valid progress template"),
        );
        pb
    });
    Bar {
        inner,
        plain: Plain {
            len,
            unit: unit.to_string(),
            position: AtomicU64::new(0),
            printed: AtomicU64::new(0),
            message: Mutex::new(String::new()),
            start: Instant::now(),
        },
    }
}

impl Bar {
    /// Count `n` more items.
    pub fn inc(&self, n: u64) {
        match &self.inner {
            Some(pb) => pb.inc(n),
            None => {
                let pos = self.plain.position.fetch_add(n, Ordering::Relaxed) + n;
                self.plain.line(pos, self.plain.len.div_ceil(10).max(1));
            }
        }
    }

    /// Move to `pos` (a trainer's log step).
    pub fn set_position(&self, pos: u64) {
        match &self.inner {
            Some(pb) => pb.set_position(pos),
            None => {
                self.plain.position.store(pos, Ordering::Relaxed);
                self.plain.line(pos, self.plain.len.div_ceil(100).max(1));
            }
        }
    }

    /// The text after the counts (a loss, a success rate).
    pub fn set_message(&self, message: impl Into<String>) {
        let message = message.into();
        match &self.inner {
            Some(pb) => pb.set_message(message),
            None => *self.plain.message.lock().unwrap_or_else(|e| e.into_inner()) = message,
        }
    }

    /// Remove the bar (plain: a last line if the end was not printed).
    pub fn finish_and_clear(&self) {
        match &self.inner {
            Some(pb) => pb.finish_and_clear(),
            None => self.plain.end(),
        }
    }
}

impl Plain {
    /// Print a line when `pos` is at least `every` past the last printed one, or the end.
    fn line(&self, pos: u64, every: u64) {
        let last = self.printed.load(Ordering::Relaxed);
        if pos < last.saturating_add(every) && pos < self.len {
            return;
        }
        if self
            .printed
            .compare_exchange(last, pos, Ordering::Relaxed, Ordering::Relaxed)
            .is_ok()
        {
            self.print(pos);
        }
    }

    fn end(&self) {
        let pos = self.position.load(Ordering::Relaxed);
        if self.printed.swap(pos, Ordering::Relaxed) != pos || pos == 0 {
            self.print(pos);
        }
    }

    fn print(&self, pos: u64) {
        let message = self
            .message
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone();
        eprintln!(
            "{pos}/{} {} ({:.0} s){}{message}",
            self.len,
            self.unit,
            self.start.elapsed().as_secs_f64(),
            if message.is_empty() { "" } else { " " }
        );
    }
}

/// `h:mm:ss`.
pub fn hms(secs: f64) -> String {
    let s = secs.max(0.0).round() as u64;
    format!("{}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60)
}
