//! Typed metrics: each trainer defines one row struct whose serde names are its CSV
//! columns (namespaced, `train/loss`, `eval/one_step_mse`), defined once; a missing value
//! (`None`) is an empty cell, never an invented number.
//!
//! The log lives in memory and is written whole and atomically at each checkpoint and at
//! the end, so the file on disk always matches the latest checkpoint; on resume the rows
//! after the checkpoint's step are dropped.
//!
//! Beside the CSV, `metrics.jsonl` holds the same rows as JSON lines (`{"step": …,
//! "train/loss": …}`, an absent value `null`), appended as each row is logged, so a
//! TensorBoard- or W&B-style follower sees a run as it goes; it is rewritten whole with
//! the CSV, so after a resume it holds exactly the CSV's rows.

use crate::error::{MadError, Result};
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// One row of a metrics file; the first column must be the step.
pub trait MetricsRow: Serialize + DeserializeOwned {
    /// The step (or episode, for per-episode logs) this row was written at.
    fn step(&self) -> usize;
}

/// A run's metrics rows and the CSV file they go to (and the JSON-lines file beside it).
#[derive(Debug, Clone)]
pub struct MetricsLog<R> {
    path: PathBuf,
    rows: Vec<R>,
    /// Whether the JSON-lines file is still an earlier run's (a fresh log's first row
    /// replaces it; a resumed log rewrote it already).
    stale_jsonl: std::cell::Cell<bool>,
}

/// The JSON-lines file beside a metrics CSV (`metrics.csv` → `metrics.jsonl`).
pub fn jsonl_path(csv: &Path) -> PathBuf {
    csv.with_extension("jsonl")
}

impl<R: MetricsRow> MetricsLog<R> {
    /// An empty log that will be written to `path`. Nothing on disk changes until its
    /// first row: a JSON-lines file an earlier run left beside it is replaced then (a
    /// trainer may build its log before a resume is refused, and must lose nothing).
    pub fn new(path: &Path) -> Self {
        MetricsLog {
            path: path.to_path_buf(),
            rows: Vec::new(),
            stale_jsonl: std::cell::Cell::new(true),
        }
    }

    /// The rows of `path` up to and including `step`, for a resumed run.
    pub fn resume(path: &Path, step: usize) -> Result<Self> {
        let bytes = crate::io::read(path)?;
        let mut reader = csv::Reader::from_reader(bytes.as_slice());
        let mut rows = Vec::new();
        for (i, row) in reader.deserialize::<R>().enumerate() {
            let row = row.map_err(|e| {
                MadError::bad_file(path, format!("row {} is not a metrics row: {e}", i + 1))
            })?;
            if row.step() <= step {
                rows.push(row);
            }
        }
        crate::io::write_atomic(&jsonl_path(path), &to_jsonl(&rows))?;
        Ok(MetricsLog {
            path: path.to_path_buf(),
            rows,
            stale_jsonl: std::cell::Cell::new(false),
        })
    }

    /// Append a row (and its JSON line: a failed append is repaired by the next
    /// [`MetricsLog::save`], which writes both files whole and reports its errors).
    pub fn push(&mut self, row: R) {
        use std::io::Write as _;
        let line = to_jsonl(std::slice::from_ref(&row));
        // The first row of a fresh log starts the file over; later ones append.
        let mut open = std::fs::OpenOptions::new();
        if self.stale_jsonl.replace(false) {
            open.write(true).create(true).truncate(true);
        } else {
            open.create(true).append(true);
        }
        if let Ok(mut f) = open.open(jsonl_path(&self.path)) {
            let _ = f.write_all(&line);
        }
        self.rows.push(row);
    }

    /// The rows so far.
    pub fn rows(&self) -> &[R] {
        &self.rows
    }

    /// Write every row (with the header) to the file, and to its JSON lines, atomically.
    pub fn save(&self) -> Result<()> {
        self.stale_jsonl.set(false);
        crate::io::write_atomic(&self.path, &to_csv(&self.rows))?;
        crate::io::write_atomic(&jsonl_path(&self.path), &to_jsonl(&self.rows))
    }
}

/// Rows as JSON lines: one object per row, keyed by the row type's serde names.
pub fn to_jsonl<R: Serialize>(rows: &[R]) -> Vec<u8> {
    let mut out = Vec::new();
    for r in rows {
        // Flat structs of numbers and strings (a non-finite number becomes null).
        serde_json::to_writer(&mut out, r).expect("a metrics row serializes to JSON");
        out.push(b'\n');
    }
    out
}

/// Rows as CSV bytes with a header from the row type's serde names.
pub fn to_csv<R: Serialize>(rows: &[R]) -> Vec<u8> {
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in rows {
        // Rows are flat structs of numbers and strings: serializing them cannot fail.
        w.serialize(r).expect("a metrics row serializes to CSV");
    }
    w.into_inner().expect("writing CSV to memory")
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
    struct Row {
        step: usize,
        #[serde(rename = "train/loss")]
        loss: f64,
        #[serde(rename = "eval/error")]
        error: Option<f64>,
    }

    impl MetricsRow for Row {
        fn step(&self) -> usize {
            self.step
        }
    }

    #[test]
    fn rows_round_trip_and_resume_truncates() {
        let dir = std::env::temp_dir().join(format!("mad-metrics-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("metrics.csv");
        // A fresh log changes nothing on disk before its first row.
        std::fs::write(jsonl_path(&path), "an earlier run's rows\n").unwrap();
        let mut log = MetricsLog::new(&path);
        assert_eq!(
            std::fs::read_to_string(jsonl_path(&path)).unwrap(),
            "an earlier run's rows\n"
        );
        for step in [10, 20, 30] {
            log.push(Row {
                step,
                loss: 1.0 / step as f64,
                error: (step != 20).then_some(0.5),
            });
        }
        log.save().unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.starts_with("step,train/loss,eval/error\n"), "{text}");
        assert!(
            text.contains("\n20,0.05,\n"),
            "an absent value is an empty cell: {text}"
        );
        let lines = std::fs::read_to_string(jsonl_path(&path)).unwrap();
        assert_eq!(
            lines.lines().collect::<Vec<_>>(),
            [
                r#"{"step":10,"train/loss":0.1,"eval/error":0.5}"#,
                r#"{"step":20,"train/loss":0.05,"eval/error":null}"#,
                r#"{"step":30,"train/loss":0.03333333333333333,"eval/error":0.5}"#,
            ]
        );
        let mut back = MetricsLog::<Row>::resume(&path, 20).unwrap();
        assert_eq!(back.rows(), &log.rows()[..2]);
        // A resumed log rewrites its JSON lines to the kept rows, then appends.
        back.push(Row {
            step: 40,
            loss: 0.25,
            error: None,
        });
        let lines = std::fs::read_to_string(jsonl_path(&path)).unwrap();
        assert_eq!(lines.lines().count(), 3, "{lines}");
        assert!(lines.ends_with("{\"step\":40,\"train/loss\":0.25,\"eval/error\":null}\n"));
        std::fs::write(&path, "step,train/loss,eval/error\nx,1,2\n").unwrap();
        let err = MetricsLog::<Row>::resume(&path, 20)
            .unwrap_err()
            .to_string();
        assert!(err.contains("row 1"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
