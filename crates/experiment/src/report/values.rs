//! The report's per-seed values as CSV (`report.csv` beside `report.md`): one row per
//! figure, method, env and seed, with the manifest run whose output gives it, so that
//! anyone can rerun one run (`mad sweep run-one --index I`) and check it against its row;
//! then each claim's paired differences.

use super::read::Runs;
use super::verdict::ClaimRow;
use crate::manifest::Manifest;
use crate::task::Task;
use mad::error::{MadError, Result};
use serde::Serialize;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// One row of the report's per-seed values: what anyone can check a rerun of one run of
/// the manifest (`run_index`) against.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ValueRow {
    /// The table, figure or claim the value belongs to.
    pub figure: String,
    /// The method (for a claim: the paired difference it judges).
    pub method: String,
    /// The env.
    pub env: String,
    /// The seed.
    pub seed: u64,
    /// The value; empty where the run gave none (no episode, or not finite).
    pub value: Option<f64>,
    /// The manifest index of the run whose output gives the value (empty for a claim's
    /// difference: see its two figures' rows).
    pub run_index: Option<usize>,
    /// That run's output directory, relative to the suite's.
    pub run_dir: String,
}

/// The rows, in the report's order: Table 1, Fig. 3, Fig. 4 (per env, method and seed,
/// each run's figures together), then the claims' differences.
pub fn value_rows(m: &Manifest<Task>, runs: &Runs, claims: &[ClaimRow]) -> Vec<ValueRow> {
    let run_index: HashMap<&Path, usize> =
        m.runs.iter().map(|r| (r.out.as_path(), r.index)).collect();
    let mut rows = Vec::new();
    let mut push = |figure: &str, method: &str, env: &str, seed: u64, v: f64, dir: &PathBuf| {
        rows.push(ValueRow {
            figure: figure.into(),
            method: method.into(),
            env: env.into(),
            seed,
            value: v.is_finite().then_some(v),
            run_index: run_index.get(dir.as_path()).copied(),
            run_dir: dir.display().to_string(),
        });
    };
    for d in &runs.datasets {
        for (&seed, dir) in &d.run_dirs {
            let v = d.average_return.values[&seed];
            push(
                "Table 1: average return per trajectory",
                "data",
                d.task.env,
                seed,
                v,
                dir,
            );
        }
    }
    for r in &runs.classic {
        let env = r.task.env;
        for (&seed, dir) in &r.run_dirs {
            let v = r.final_return.values[&seed];
            match &r.all_episodes {
                None => push(
                    "Fig. 3: mean return over the evaluation",
                    r.method,
                    env,
                    seed,
                    v,
                    dir,
                ),
                Some(all) => {
                    push(
                        "Fig. 3: mean return over the last 100 episodes",
                        r.method,
                        env,
                        seed,
                        v,
                        dir,
                    );
                    let v = all.values[&seed];
                    push(
                        "Fig. 3: mean return over all episodes",
                        r.method,
                        env,
                        seed,
                        v,
                        dir,
                    );
                }
            }
        }
    }
    for r in &runs.goal {
        for (&seed, dir) in &r.run_dirs {
            for (figure, per) in [
                ("Fig. 4: final distance to the goal", &r.distance),
                ("Fig. 4: episode length", &r.length),
                ("Fig. 4: success rate", &r.success),
            ] {
                push(figure, r.method, r.task.env, seed, per.values[&seed], dir);
            }
        }
    }
    for c in claims {
        for (&seed, &v) in &c.differences.values {
            rows.push(ValueRow {
                figure: format!("claim: {}", c.claim),
                method: c.difference.clone(),
                env: c.env.clone(),
                seed,
                value: Some(v),
                run_index: None,
                run_dir: String::new(),
            });
        }
    }
    rows
}

/// [`value_rows`] as CSV with a header.
///
/// # Errors
///
/// The CSV writer fails (it writes to memory, so only on a bug).
pub fn values_csv(m: &Manifest<Task>, runs: &Runs, claims: &[ClaimRow]) -> Result<String> {
    let mut csv = csv::Writer::from_writer(Vec::new());
    for row in value_rows(m, runs, claims) {
        csv.serialize(row)
            .map_err(|e| MadError::input("the report's values", e.to_string()))?;
    }
    Ok(String::from_utf8(
        csv.into_inner()
            .map_err(|e| MadError::input("the report's values", e.to_string()))?,
    )
    .expect("CSV of UTF-8 fields is UTF-8"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::manifest::ManifestBuilder;
    use crate::paper::PaperSettings;
    use crate::report::read::{GoalRuns, PerSeed};
    use crate::report::Verdict;
    use crate::task::{CollectTask, Collector};
    use std::collections::BTreeMap;

    #[test]
    fn each_value_names_the_run_it_comes_from_and_a_missing_one_is_empty() {
        // A manifest with one run: seed 0's evaluation (its task does not matter here).
        let mut b = ManifestBuilder::new();
        b.add(
            "GridWorld-v1/s0/eval-plan-dist",
            &[],
            Task::Collect(CollectTask {
                env: "GridWorld-v1".into(),
                collector: Collector::Random,
                episodes: 1,
                max_steps: None,
                discretize: None,
                seed: 0,
            }),
        );
        let m = b.build(std::env::temp_dir()).unwrap();
        let s = PaperSettings {
            envs: vec!["GridWorld-v1".into()],
            ..PaperSettings::quick(2)
        };
        let per_seed = |values: &[(u64, f64)]| PerSeed {
            values: values.iter().copied().collect(),
        };
        let runs = Runs {
            datasets: Vec::new(),
            classic: Vec::new(),
            goal: vec![GoalRuns {
                task: s.goal().next().unwrap(),
                method: "Plan-Dist",
                distance: per_seed(&[(0, 2.5), (1, f64::NAN)]),
                length: per_seed(&[(0, 10.0), (1, f64::NAN)]),
                success: per_seed(&[(0, 1.0), (1, f64::NAN)]),
                distance_curves: Vec::new(),
                length_curves: Vec::new(),
                run_dirs: BTreeMap::from([
                    (0, PathBuf::from("GridWorld-v1/s0/eval-plan-dist")),
                    (1, PathBuf::from("GridWorld-v1/s1/eval-plan-dist")),
                ]),
            }],
        };
        let claims = [ClaimRow {
            claim: "GridWorld-v1: Plan-Dist takes shorter paths than GCSL".into(),
            measured: String::new(),
            verdict: Verdict::TooFewSeeds,
            env: "GridWorld-v1".into(),
            difference: "GCSL − Plan-Dist".into(),
            differences: per_seed(&[(0, 12.0)]),
        }];
        assert_eq!(
            values_csv(&m, &runs, &claims).unwrap(),
            "figure,method,env,seed,value,run_index,run_dir\n\
             Fig. 4: final distance to the goal,Plan-Dist,GridWorld-v1,0,2.5,0,GridWorld-v1/s0/eval-plan-dist\n\
             Fig. 4: episode length,Plan-Dist,GridWorld-v1,0,10.0,0,GridWorld-v1/s0/eval-plan-dist\n\
             Fig. 4: success rate,Plan-Dist,GridWorld-v1,0,1.0,0,GridWorld-v1/s0/eval-plan-dist\n\
             Fig. 4: final distance to the goal,Plan-Dist,GridWorld-v1,1,,,GridWorld-v1/s1/eval-plan-dist\n\
             Fig. 4: episode length,Plan-Dist,GridWorld-v1,1,,,GridWorld-v1/s1/eval-plan-dist\n\
             Fig. 4: success rate,Plan-Dist,GridWorld-v1,1,,,GridWorld-v1/s1/eval-plan-dist\n\
             claim: GridWorld-v1: Plan-Dist takes shorter paths than GCSL,GCSL − Plan-Dist,GridWorld-v1,0,12.0,,\n"
        );
    }
}
