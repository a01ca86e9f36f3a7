//! Reading the runs: which seeds a report covers, and what each covered seed's runs
//! wrote (Table 1's dataset statistics, Fig. 3's returns, Fig. 4's distances and lengths),
//! keyed by seed. A run that gave no value (an empty episodes file, a distance that is
//! not finite) leaves `NaN` at its seed, which the report shows as missing: dropping the
//! seed instead would pair the next seed's value with this one's partner.

use crate::execute::done_marker;
use crate::manifest::Manifest;
use crate::paper::{
    agent_names, ClassicTask, GoalTask, Measure, PaperSettings, Protocol, Side, OFFLINE,
};
use crate::stats::mean;
use crate::task::{read_eval_episodes, Task, EPISODES_FILE};
use mad::agents::episodes::EpisodeRow;
use mad::error::{MadError, Result};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Which seeds a report covers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Coverage {
    /// Every seed: every run must have finished.
    Full,
    /// The seeds whose every run has finished (a suite still running, or stopped): the
    /// report says it is partial and which seeds it covers.
    FinishedSeeds,
}

/// The seeds a report covers, and what their runs cost.
#[derive(Debug, Clone, PartialEq)]
pub struct Finished {
    /// The seeds whose every run has finished, in order.
    pub seeds: Vec<u64>,
    /// The runs of the other seeds that have not finished.
    pub unfinished_runs: usize,
    /// The runs of the covered seeds.
    pub runs: usize,
    /// Their run time in seconds, from their done markers.
    pub run_secs: f64,
}

/// The seeds `coverage` asks for whose runs have all finished (a run is finished when
/// its done marker matches this manifest).
///
/// # Errors
///
/// Under `Coverage::Full`, the first run that has not finished; under either, a suite
/// without a finished seed.
pub fn finished(m: &Manifest<Task>, s: &PaperSettings, coverage: Coverage) -> Result<Finished> {
    let mut unfinished: BTreeMap<u64, usize> = BTreeMap::new();
    let mut secs_by_seed: BTreeMap<u64, f64> = BTreeMap::new();
    for i in 0..m.len() {
        let seed = m.runs[i].task.seed();
        match done_marker(m, i)? {
            Some(marker) => *secs_by_seed.entry(seed).or_default() += marker.seconds,
            None if coverage == Coverage::Full => {
                return Err(MadError::input(
                    format!("run {i} (`{}`)", m.runs[i].out.display()),
                    "has not finished, so the report cannot be written yet (a report over the seeds that have finished: --report-partial)",
                ))
            }
            None => *unfinished.entry(seed).or_default() += 1,
        }
    }
    let seeds: Vec<u64> = (0..s.seeds as u64)
        .filter(|seed| !unfinished.contains_key(seed))
        .collect();
    if seeds.is_empty() {
        return Err(MadError::input(
            "the suite",
            "has no seed whose runs have all finished yet, so no report can be written",
        ));
    }
    Ok(Finished {
        run_secs: seeds.iter().map(|seed| secs_by_seed[seed]).sum(),
        runs: m
            .runs
            .iter()
            .filter(|r| seeds.contains(&r.task.seed()))
            .count(),
        unfinished_runs: unfinished.values().sum(),
        seeds,
    })
}

/// One figure's values of one method on one env, keyed by seed: every covered seed has
/// an entry, `NaN` where its run gave no value.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PerSeed {
    /// Seed → value (`NaN`: missing).
    pub values: BTreeMap<u64, f64>,
}

/// Two sides' values at the seeds where both have one, in seed order.
#[derive(Debug, Clone, PartialEq)]
pub struct Paired {
    /// The seeds.
    pub seeds: Vec<u64>,
    /// The first side's values there.
    pub a: Vec<f64>,
    /// The second side's.
    pub b: Vec<f64>,
}

impl PerSeed {
    /// The finite values, by seed order.
    pub fn present(&self) -> Vec<f64> {
        self.values
            .values()
            .copied()
            .filter(|v| v.is_finite())
            .collect()
    }

    /// The seeds without a value.
    pub fn missing(&self) -> Vec<u64> {
        self.values
            .iter()
            .filter(|(_, v)| !v.is_finite())
            .map(|(&s, _)| s)
            .collect()
    }

    /// The seeds where both `self` and `other` have a value, with both values there.
    pub fn paired(&self, other: &PerSeed) -> Paired {
        let mut paired = Paired {
            seeds: Vec::new(),
            a: Vec::new(),
            b: Vec::new(),
        };
        for (seed, &x) in &self.values {
            if let Some(&y) = other.values.get(seed) {
                if x.is_finite() && y.is_finite() {
                    paired.seeds.push(*seed);
                    paired.a.push(x);
                    paired.b.push(y);
                }
            }
        }
        paired
    }
}

/// One run's curve: a value per episode against the env steps at its end.
#[derive(Debug, Clone, PartialEq)]
pub struct Curve {
    /// Env steps at each episode's end.
    pub steps: Vec<f64>,
    /// The episode's value.
    pub values: Vec<f64>,
}

/// Table 1's row of one env: its dataset over the seeds.
#[derive(Debug, Clone, PartialEq)]
pub struct DatasetRuns {
    /// The env and the paper's figures.
    pub task: &'static ClassicTask,
    /// Average return per trajectory.
    pub average_return: PerSeed,
    /// The largest trajectory return over the seeds.
    pub max_return: f64,
    /// Mean states per trajectory, one per seed.
    pub mean_states: Vec<f64>,
    /// The fewest states of a trajectory over the seeds (infinite when no dataset says).
    pub fewest_states: f64,
    /// The most.
    pub most_states: f64,
    /// Transitions, one per seed.
    pub transitions: Vec<f64>,
    /// Each seed's data run, relative to the suite's directory.
    pub run_dirs: BTreeMap<u64, PathBuf>,
}

/// Fig. 3's figures of one method on one classic env.
#[derive(Debug, Clone, PartialEq)]
pub struct ClassicRuns {
    /// The env.
    pub task: &'static ClassicTask,
    /// The method as the figures label it.
    pub method: &'static str,
    /// An offline method's mean return over its evaluation; an agent's over its last
    /// 100 episodes.
    pub final_return: PerSeed,
    /// An agent's mean return over all its episodes; `None` for an offline method.
    pub all_episodes: Option<PerSeed>,
    /// Return per episode, for the seeds whose run has an episode.
    pub curves: Vec<Curve>,
    /// Each seed's run, relative to the suite's directory.
    pub run_dirs: BTreeMap<u64, PathBuf>,
}

/// Fig. 4's figures of one offline method on one goal env: means over the evaluation.
#[derive(Debug, Clone, PartialEq)]
pub struct GoalRuns {
    /// The env.
    pub task: &'static GoalTask,
    /// The method as the figures label it.
    pub method: &'static str,
    /// Final distance to the goal.
    pub distance: PerSeed,
    /// Episode length.
    pub length: PerSeed,
    /// Fraction of episodes that reached the goal.
    pub success: PerSeed,
    /// Final distance per episode, for the seeds whose run has an episode.
    pub distance_curves: Vec<Curve>,
    /// Episode length per episode, likewise.
    pub length_curves: Vec<Curve>,
    /// Each seed's evaluation, relative to the suite's directory.
    pub run_dirs: BTreeMap<u64, PathBuf>,
}

/// What the covered seeds' runs wrote, in the report's order (env, then method).
#[derive(Debug, Clone, PartialEq)]
pub struct Runs {
    /// Table 1, per classic env.
    pub datasets: Vec<DatasetRuns>,
    /// Fig. 3, per classic env and method (the offline methods, then the plain and the
    /// shaped agent).
    pub classic: Vec<ClassicRuns>,
    /// Fig. 4, per goal env and offline method.
    pub goal: Vec<GoalRuns>,
}

impl Runs {
    /// The per-seed values a side of a claim reads on `env`, if the suite ran it.
    pub fn per_seed(&self, env: &str, side: Side) -> Option<&PerSeed> {
        let classic = || {
            self.classic
                .iter()
                .find(|r| r.task.env == env && r.method == side.method)
        };
        let goal = || {
            self.goal
                .iter()
                .find(|r| r.task.env == env && r.method == side.method)
        };
        match side.measure {
            Measure::FinalReturn => classic().map(|r| &r.final_return),
            Measure::AllEpisodesReturn => classic().and_then(|r| r.all_episodes.as_ref()),
            Measure::FinalDistance => goal().map(|r| &r.distance),
            Measure::EpisodeLength => goal().map(|r| &r.length),
            Measure::DatasetReturn => self
                .datasets
                .iter()
                .find(|d| d.task.env == env)
                .map(|d| &d.average_return),
        }
    }
}

/// Read the runs of protocol `p` for `seeds` under the suite directory `root`.
///
/// # Errors
///
/// A run's file is missing or unreadable.
pub fn read(root: &Path, s: &PaperSettings, p: Protocol, seeds: &[u64]) -> Result<Runs> {
    let mut runs = Runs {
        datasets: Vec::new(),
        classic: Vec::new(),
        goal: Vec::new(),
    };
    for t in s.classic() {
        runs.datasets.push(read_dataset(root, p, t, seeds)?);
    }
    for t in s.classic() {
        let (plain, shaped) = agent_names(t);
        for method in OFFLINE.into_iter().chain([plain, shaped]) {
            runs.classic.push(read_classic(root, p, t, method, seeds)?);
        }
    }
    for t in s.goal() {
        for method in OFFLINE {
            runs.goal.push(read_goal(root, p, t, method, seeds)?);
        }
    }
    Ok(runs)
}

/// Table 1 from each seed's data run's `stats.json`.
fn read_dataset(
    root: &Path,
    p: Protocol,
    t: &'static ClassicTask,
    seeds: &[u64],
) -> Result<DatasetRuns> {
    let mut d = DatasetRuns {
        task: t,
        average_return: PerSeed::default(),
        max_return: f64::NEG_INFINITY,
        mean_states: Vec::new(),
        fewest_states: f64::INFINITY,
        most_states: 0.0,
        transitions: Vec::new(),
        run_dirs: BTreeMap::new(),
    };
    for &seed in seeds {
        let data_dir = p.data_dir(t.env, seed);
        let v: serde_json::Value = mad::io::read_json(&root.join(&data_dir).join("stats.json"))?;
        let field = |k: &str| v[k].as_f64().unwrap_or(f64::NAN);
        d.average_return
            .values
            .insert(seed, field("mean_trajectory_reward"));
        d.max_return = d.max_return.max(field("max_trajectory_reward"));
        d.transitions.push(field("n_transitions"));
        // A trajectory of n transitions visits n + 1 states.
        d.mean_states.push(field("mean_length") + 1.0);
        d.fewest_states = d.fewest_states.min(field("min_states"));
        d.most_states = d.most_states.max(field("max_length") + 1.0);
        d.run_dirs.insert(seed, data_dir);
    }
    Ok(d)
}

/// Fig. 3 from each seed's episodes: an offline method's evaluation, an agent's training.
fn read_classic(
    root: &Path,
    p: Protocol,
    t: &'static ClassicTask,
    method: &'static str,
    seeds: &[u64],
) -> Result<ClassicRuns> {
    let offline = OFFLINE.contains(&method);
    let mut r = ClassicRuns {
        task: t,
        method,
        final_return: PerSeed::default(),
        all_episodes: (!offline).then(PerSeed::default),
        curves: Vec::new(),
        run_dirs: BTreeMap::new(),
    };
    for &seed in seeds {
        let run_dir = p.classic_dir(t, seed, method);
        let (steps, returns): (Vec<f64>, Vec<f64>) = if offline {
            let rows = read_eval_episodes(&root.join(&run_dir).join(EPISODES_FILE))?;
            rows.iter()
                .map(|r| (r.env_steps as f64, r.env_return))
                .unzip()
        } else {
            let rows = read_agent_episodes(&root.join(&run_dir).join("episodes.csv"))?;
            rows.iter()
                .map(|r| (r.env_steps as f64, r.env_return))
                .unzip()
        };
        let (final_return, all_return) = if returns.is_empty() {
            (f64::NAN, f64::NAN)
        } else {
            let last = &returns[returns.len().saturating_sub(100)..];
            let final_return = if offline { mean(&returns) } else { mean(last) };
            let all_return = mean(&returns);
            r.curves.push(Curve {
                steps,
                values: returns,
            });
            (final_return, all_return)
        };
        r.final_return.values.insert(seed, final_return);
        if let Some(all) = &mut r.all_episodes {
            all.values.insert(seed, all_return);
        }
        r.run_dirs.insert(seed, run_dir);
    }
    Ok(r)
}

/// Fig. 4 from each seed's evaluation episodes.
fn read_goal(
    root: &Path,
    p: Protocol,
    t: &'static GoalTask,
    method: &'static str,
    seeds: &[u64],
) -> Result<GoalRuns> {
    let mut r = GoalRuns {
        task: t,
        method,
        distance: PerSeed::default(),
        length: PerSeed::default(),
        success: PerSeed::default(),
        distance_curves: Vec::new(),
        length_curves: Vec::new(),
        run_dirs: BTreeMap::new(),
    };
    for &seed in seeds {
        let run_dir = p.eval_dir(t.env, seed, method);
        let rows = read_eval_episodes(&root.join(&run_dir).join(EPISODES_FILE))?;
        let (distance, length, success) = if rows.is_empty() {
            (f64::NAN, f64::NAN, f64::NAN)
        } else {
            let steps: Vec<f64> = rows.iter().map(|r| r.env_steps as f64).collect();
            let d: Vec<f64> = rows
                .iter()
                .map(|r| r.final_distance.unwrap_or(f64::NAN))
                .collect();
            let l: Vec<f64> = rows.iter().map(|r| r.length as f64).collect();
            let figures = (
                mean(&d),
                mean(&l),
                rows.iter().filter(|r| r.success).count() as f64 / rows.len() as f64,
            );
            r.distance_curves.push(Curve {
                steps: steps.clone(),
                values: d,
            });
            r.length_curves.push(Curve { steps, values: l });
            figures
        };
        r.distance.values.insert(seed, distance);
        r.length.values.insert(seed, length);
        r.success.values.insert(seed, success);
        r.run_dirs.insert(seed, run_dir);
    }
    Ok(r)
}

/// A learning agent's `episodes.csv`.
fn read_agent_episodes(path: &Path) -> Result<Vec<EpisodeRow>> {
    let bytes = mad::io::read(path)?;
    let mut r = csv::Reader::from_reader(bytes.as_slice());
    r.deserialize()
        .map(|row| row.map_err(|e| MadError::bad_file(path, e.to_string())))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A suite directory with only what `read` opens, for CartPole-v0 alone.
    struct Tree(PathBuf);

    impl Tree {
        fn new(name: &str) -> Tree {
            let root =
                std::env::temp_dir().join(format!("mad-report-read-{name}-{}", std::process::id()));
            let _ = std::fs::remove_dir_all(&root);
            Tree(root)
        }

        fn file(&self, rel: &str, text: &str) {
            let path = self.0.join(rel);
            std::fs::create_dir_all(path.parent().unwrap()).unwrap();
            std::fs::write(path, text).unwrap();
        }

        /// An evaluation whose episodes end at `env_steps` with these returns.
        fn eval(&self, rel: &str, episodes: &[(usize, f64)]) {
            let mut text =
                "policy,episode,env_steps,length,success,final_distance,return\n".to_string();
            for (i, (steps, ret)) in episodes.iter().enumerate() {
                text += &format!("P,{i},{steps},10,false,,{ret}\n");
            }
            self.file(rel, &text);
        }

        /// An agent's training episodes.
        fn agent(&self, rel: &str, returns: &[f64]) {
            let mut text = "episode,env_steps,return,length,shaped_return\n".to_string();
            for (i, ret) in returns.iter().enumerate() {
                text += &format!("{i},{},{ret},10,\n", 10 * (i + 1));
            }
            self.file(rel, &text);
        }
    }

    impl Drop for Tree {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    fn cartpole() -> PaperSettings {
        PaperSettings {
            envs: vec!["CartPole-v0".into()],
            ..PaperSettings::quick(2)
        }
    }

    /// Seeds 0 and 1 of every CartPole-v0 run the report reads; seed 1's GCSL evaluation
    /// wrote no episode.
    fn cartpole_tree(name: &str) -> Tree {
        let tree = Tree::new(name);
        for seed in [0u64, 1] {
            let s = seed as f64;
            tree.file(
                &format!("CartPole-v0/s{seed}/collect/stats.json"),
                &format!(
                    r#"{{"mean_trajectory_reward": {}, "max_trajectory_reward": {}, "n_transitions": {},
                        "mean_length": {}, "max_length": {}, "min_states": {}}}"#,
                    20.0 + s,
                    50.0 + s,
                    1000 + seed,
                    20.0 + s,
                    49 + seed,
                    5 - seed
                ),
            );
            tree.eval(
                &format!("CartPole-v0/s{seed}/eval-plan-dist/episodes.csv"),
                &[(100, 10.0 + s), (200, 30.0 + s)],
            );
            let gcsl: &[(usize, f64)] = if seed == 1 { &[] } else { &[(150, 7.0)] };
            tree.eval(&format!("CartPole-v0/s{seed}/eval-gcsl/episodes.csv"), gcsl);
            tree.eval(
                &format!("CartPole-v0/s{seed}/eval-gcsl-tvp/episodes.csv"),
                &[(150, 8.0)],
            );
            // 101 episodes: the final return is the mean of the last 100.
            let returns: Vec<f64> = (0..101).map(|i| if i == 0 { 1000.0 } else { s }).collect();
            tree.agent(&format!("CartPole-v0/s{seed}/ddqn/episodes.csv"), &returns);
            tree.agent(
                &format!("CartPole-v0/s{seed}/ddqn-pr/episodes.csv"),
                &[5.0, 7.0],
            );
        }
        tree
    }

    #[test]
    fn every_figure_is_read_per_seed_and_keyed_by_seed() {
        let tree = cartpole_tree("figures");
        let runs = read(&tree.0, &cartpole(), Protocol::Collected, &[0, 1]).unwrap();
        assert!(runs.goal.is_empty(), "CartPole-v0 alone has no Fig. 4");
        let [d] = &runs.datasets[..] else {
            panic!("one Table 1 row: {:?}", runs.datasets)
        };
        assert_eq!(
            d.average_return.values,
            BTreeMap::from([(0, 20.0), (1, 21.0)])
        );
        assert_eq!(
            (d.max_return, d.fewest_states, d.most_states),
            (51.0, 4.0, 51.0)
        );
        assert_eq!(
            (d.mean_states.clone(), d.transitions.clone()),
            (vec![21.0, 22.0], vec![1000.0, 1001.0])
        );
        assert_eq!(d.run_dirs[&1], Path::new("CartPole-v0/s1/collect"));

        let methods: Vec<&str> = runs.classic.iter().map(|r| r.method).collect();
        assert_eq!(
            methods,
            ["Plan-Dist", "GCSL", "GCSL-TVP", "DDQN", "DDQN-PR"]
        );
        let side = |method, measure| {
            runs.per_seed("CartPole-v0", Side { method, measure })
                .unwrap()
        };
        // An evaluation's final return is the mean over all its episodes.
        assert_eq!(
            side("Plan-Dist", Measure::FinalReturn).values,
            BTreeMap::from([(0, 20.0), (1, 21.0)])
        );
        // An agent's is over its last 100 episodes, and the learning speed over all.
        assert_eq!(
            side("DDQN", Measure::FinalReturn).values,
            BTreeMap::from([(0, 0.0), (1, 1.0)])
        );
        let all = &side("DDQN", Measure::AllEpisodesReturn).values;
        assert!((all[&0] - 1000.0 / 101.0).abs() < 1e-12, "{all:?}");
        assert_eq!(side("dataset", Measure::DatasetReturn), &d.average_return);
        assert!(
            runs.classic[0].all_episodes.is_none(),
            "an offline method has no learning speed"
        );
        // The curves: one per seed, the episodes' returns against their end steps.
        assert_eq!(
            runs.classic[0].curves[1],
            Curve {
                steps: vec![100.0, 200.0],
                values: vec![11.0, 31.0]
            }
        );
        assert!(runs
            .per_seed(
                "Acrobot-v1",
                Side {
                    method: "GCSL",
                    measure: Measure::FinalReturn
                }
            )
            .is_none());
        assert!(runs
            .per_seed(
                "CartPole-v0",
                Side {
                    method: "GCSL",
                    measure: Measure::FinalDistance
                }
            )
            .is_none());
    }

    #[test]
    fn a_run_without_an_episode_leaves_its_seed_missing_not_dropped() {
        let tree = cartpole_tree("missing");
        let runs = read(&tree.0, &cartpole(), Protocol::Collected, &[0, 1]).unwrap();
        let gcsl = &runs.classic[1];
        assert_eq!(gcsl.method, "GCSL");
        assert_eq!(gcsl.final_return.values.len(), 2);
        assert_eq!(gcsl.final_return.values[&0], 7.0);
        assert!(gcsl.final_return.values[&1].is_nan());
        assert_eq!(gcsl.final_return.present(), [7.0]);
        assert_eq!(gcsl.final_return.missing(), [1]);
        assert_eq!(gcsl.curves.len(), 1, "no curve from an empty run");
        assert_eq!(gcsl.run_dirs.len(), 2, "its row still names the run");
        // Paired with Plan-Dist, only seed 0 pairs: seed 1 is not matched with seed 0's.
        let paired = runs.classic[0].final_return.paired(&gcsl.final_return);
        assert_eq!(
            paired,
            Paired {
                seeds: vec![0],
                a: vec![20.0],
                b: vec![7.0]
            }
        );
    }

    #[test]
    fn only_the_seeds_asked_for_are_read_and_a_missing_file_is_an_error() {
        let tree = cartpole_tree("seeds");
        let runs = read(&tree.0, &cartpole(), Protocol::Collected, &[1]).unwrap();
        assert!(runs.classic.iter().all(|r| r.run_dirs.keys().eq([&1])));
        std::fs::remove_file(tree.0.join("CartPole-v0/s1/ddqn-pr/episodes.csv")).unwrap();
        let err = read(&tree.0, &cartpole(), Protocol::Collected, &[0, 1]).unwrap_err();
        assert!(err.to_string().contains("ddqn-pr"), "{err}");
    }
}
