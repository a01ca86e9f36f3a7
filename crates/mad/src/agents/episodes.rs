//! The per-episode log of a learning agent (`episodes.csv`): what the paper plots. The
//! return is the env's own, unshaped reward; a shaped run also logs the return it learned
//! from.

use crate::run::MetricsRow;
use serde::{Deserialize, Serialize};

/// One finished episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRow {
    /// Episodes finished before this one.
    pub episode: usize,
    /// Env steps done when it ended.
    pub env_steps: usize,
    /// Σ of the env's rewards (never shaped).
    #[serde(rename = "return")]
    pub env_return: f64,
    /// Steps.
    pub length: usize,
    /// Σ of the rewards the agent learned from (with shaping), when they differ.
    pub shaped_return: Option<f64>,
}

/// The episodes of a finished or stopped run's `episodes.csv`, read without touching the
/// run (a resumed run's log rewrites its files; a reader must not). Every return must be
/// finite: a row that is not is an error naming the file and the row.
pub fn read_episodes(path: &std::path::Path) -> crate::error::Result<Vec<EpisodeRow>> {
    use crate::error::MadError;
    let bytes = crate::io::read(path)?;
    let mut reader = csv::Reader::from_reader(bytes.as_slice());
    let mut rows = Vec::new();
    for (i, row) in reader.deserialize::<EpisodeRow>().enumerate() {
        let row: EpisodeRow = row.map_err(|e| {
            MadError::bad_file(path, format!("row {} is not an episode row: {e}", i + 1))
        })?;
        let shaped = row.shaped_return.unwrap_or(0.0);
        if !row.env_return.is_finite() || !shaped.is_finite() {
            return Err(MadError::bad_file(
                path,
                format!(
                    "row {} (episode {}) has a return of {} (shaped {:?}): returns must be finite",
                    i + 1,
                    row.episode,
                    row.env_return,
                    row.shaped_return
                ),
            ));
        }
        rows.push(row);
    }
    Ok(rows)
}

impl MetricsRow for EpisodeRow {
    fn step(&self) -> usize {
        self.env_steps
    }
}

/// The episode in progress.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EpisodeSums {
    /// Σ env reward.
    pub env_return: f64,
    /// Σ learned-from reward.
    pub shaped_return: f64,
    /// Steps.
    pub length: usize,
}

impl EpisodeSums {
    /// Add one step.
    pub fn add(&mut self, env_reward: f64, learned_reward: f64) {
        self.env_return += env_reward;
        self.shaped_return += learned_reward;
        self.length += 1;
    }

    /// The finished episode's row; resets the sums.
    pub fn finish(&mut self, episode: usize, env_steps: usize, shaped: bool) -> EpisodeRow {
        let row = EpisodeRow {
            episode,
            env_steps,
            env_return: self.env_return,
            length: self.length,
            shaped_return: shaped.then_some(self.shaped_return),
        };
        *self = EpisodeSums::default();
        row
    }
}

/// Mean env return of the last `n` episodes (fewer at the start), or `None` before the
/// first.
pub fn recent_return(rows: &[EpisodeRow], n: usize) -> Option<f64> {
    let tail = &rows[rows.len().saturating_sub(n)..];
    (!tail.is_empty()).then(|| tail.iter().map(|r| r.env_return).sum::<f64>() / tail.len() as f64)
}

/// The best `n`-episode moving average of the env return (only full windows count), or
/// `None` with fewer than `n` episodes.
pub fn best_moving_average(rows: &[EpisodeRow], n: usize) -> Option<f64> {
    if n == 0 || rows.len() < n {
        return None;
    }
    let mut sum: f64 = rows[..n].iter().map(|r| r.env_return).sum();
    let mut best = sum;
    for k in n..rows.len() {
        sum += rows[k].env_return - rows[k - n].env_return;
        best = best.max(sum);
    }
    Some(best / n as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rows(returns: &[f64]) -> Vec<EpisodeRow> {
        returns
            .iter()
            .enumerate()
            .map(|(i, &r)| EpisodeRow {
                episode: i,
                env_steps: 10 * (i + 1),
                env_return: r,
                length: 10,
                shaped_return: None,
            })
            .collect()
    }

    #[test]
    fn moving_averages() {
        let r = rows(&[1.0, 5.0, 3.0, 0.0]);
        assert_eq!(best_moving_average(&r, 2), Some(4.0));
        assert_eq!(best_moving_average(&r, 5), None);
        assert_eq!(recent_return(&r, 3), Some(8.0 / 3.0));
        assert_eq!(recent_return(&[], 3), None);
    }

    #[test]
    fn sums_reset_after_an_episode() {
        let mut s = EpisodeSums::default();
        s.add(-1.0, -0.5);
        s.add(-1.0, -0.25);
        let row = s.finish(3, 120, true);
        assert_eq!((row.env_return, row.length), (-2.0, 2));
        assert_eq!(row.shaped_return, Some(-0.75));
        assert_eq!(s, EpisodeSums::default());
    }
}
