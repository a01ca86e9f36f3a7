//! The paper suite end to end at toy sizes: its manifest is deterministic and names its
//! dependencies, every run executes through the library, and the report holds Table 1
//! with the paper's numbers, every figure and a verdict for every claim; a suite stopped
//! midway reports on the seeds it has finished.

use mad_experiment::execute::{run_one, Outcome};
use mad_experiment::paper::{
    manifest, report, Coverage, Datasets, PaperSettings, Protocol, Verdict, CLASSIC,
};
use mad_experiment::{Manifest, Task};

fn toy() -> PaperSettings {
    PaperSettings {
        seeds: 2,
        quick: true,
        phi_steps: 30,
        rho_steps: 20,
        phi_steps_classic: 30,
        rho_steps_classic: 20,
        gcsl_steps: 30,
        agent_env_steps: 1500,
        goal_env_steps: 400,
        smoothing: 100,
        datasets: Datasets::Collected,
        envs: Vec::new(),
    }
}

#[test]
fn the_paper_manifest_is_deterministic_and_its_inputs_are_its_dependencies() {
    let root = std::env::temp_dir().join("mad-paper-manifest");
    let a = manifest(&root, &PaperSettings::quick(2)).unwrap();
    let b = manifest(&root, &PaperSettings::quick(2)).unwrap();
    assert_eq!(a.to_jsonl(), b.to_jsonl());
    // Per seed: 4 classic envs × 10 runs, 2 goal envs × 8.
    assert_eq!(a.len(), 2 * (4 * 10 + 2 * 8));
    assert_eq!(a.stages().len(), 4);
    for r in &a.runs {
        let text = serde_json::to_string(&r.task).unwrap();
        for other in &a.runs {
            let named = text.contains(&format!("\"{}\"", other.out.display()));
            assert_eq!(
                named,
                r.deps.contains(&other.index),
                "run {} names {}",
                r.index,
                other.index
            );
        }
    }
    let full = manifest(&root, &PaperSettings::full(10)).unwrap();
    assert_eq!(full.len(), 10 * 56);
}

#[test]
fn the_authors_protocol_imports_each_file_once_and_shares_what_does_not_depend_on_data() {
    let root = std::env::temp_dir().join("mad-paper-protocols");
    let with = |datasets| PaperSettings {
        datasets,
        ..PaperSettings::quick(2)
    };
    let collected = manifest(&root, &with(Datasets::Collected)).unwrap();
    let authors = manifest(&root, &with(Datasets::Authors)).unwrap();
    let both = manifest(&root, &with(Datasets::Both)).unwrap();
    // Five imports (four classic envs and GridWorld-v1's PointMass), then per seed: the
    // classic envs' chain of 7 and the shaped agent on the authors' data plus the shared
    // plain agent; GridWorld's chain; Sawyer's collected chain with its collection.
    assert_eq!(authors.len(), 5 + 2 * (4 * 9 + 7 + 8));
    assert_eq!(both.len(), 5 + 2 * (4 * 18 + 15 + 8));
    let imports: Vec<_> = authors
        .runs
        .iter()
        .filter(|r| matches!(r.task, Task::Import(_)))
        .collect();
    assert_eq!(imports.len(), 5);
    assert!(imports
        .iter()
        .all(|r| r.out.ends_with("authors/data") && r.deps.is_empty()));
    // Every run of each protocol is in `both`, the same task at the same place.
    for single in [&collected, &authors] {
        for r in &single.runs {
            assert!(
                both.runs.iter().any(|b| b.out == r.out && b.task == r.task),
                "{} is not in the combined suite",
                r.out.display()
            );
        }
    }
    // The authors' φ learns from the imported file; the plain agents are the collected
    // protocol's runs.
    let phi = |m: &Manifest<Task>, out: &str| {
        m.runs
            .iter()
            .find(|r| r.out == std::path::Path::new(out))
            .map(|r| serde_json::to_string(&r.task).unwrap())
    };
    assert!(phi(&authors, "CartPole-v0/s1/authors/phi")
        .unwrap()
        .contains("\"CartPole-v0/authors/data\""));
    assert!(phi(&authors, "CartPole-v0/s1/ddqn").is_some());
    assert!(phi(&authors, "CartPole-v0/s1/collect").is_none());
    assert!(phi(&authors, "SawyerReachXYZ-v0/s1/phi").is_some());
    let bad = PaperSettings {
        envs: vec!["CartPole-v1".into()],
        ..PaperSettings::quick(1)
    };
    let err = manifest(&root, &bad).unwrap_err().to_string();
    assert!(
        err.contains("CartPole-v1") && err.contains("CartPole-v0"),
        "{err}"
    );
}

#[test]
fn a_toy_suite_on_the_authors_data_reports_their_table_1() {
    let root = std::env::temp_dir().join(format!("mad-paper-authors-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let s = PaperSettings {
        seeds: 1,
        datasets: Datasets::Authors,
        envs: vec!["CartPole-v0".into(), "GridWorld-v1".into()],
        ..toy()
    };
    let m = manifest(&root, &s).unwrap();
    m.write().unwrap();
    for i in 0..m.len() {
        assert!(
            matches!(run_one(&m, i).unwrap(), Outcome::Ran { .. }),
            "run {i}"
        );
    }
    let r = report(&m, &s, Protocol::Authors, Coverage::FinishedSeeds).unwrap();
    assert!(r.markdown.contains("authors' committed datasets"));
    assert!(r
        .markdown
        .contains("A subset of the paper's envs: CartPole-v0, GridWorld-v1"));
    // The authors' CartPole file: 200 trajectories of 89.42 states on average, 172 at
    // most (their Table 1), all of them terminated, so the return is one less.
    let row = r
        .markdown
        .lines()
        .find(|l| l.starts_with("| CartPole-v0 | 200 | the authors'"))
        .unwrap_or_else(|| panic!("no Table 1 row:\n{}", r.markdown));
    assert!(row.contains("| 88.42 ± 0.00 | 171.00 | 89.42 / "), "{row}");
    assert!(row.contains(" / 172 |"), "{row}");
    // Fig. 3 for CartPole, Fig. 4 for GridWorld; claims only about those two.
    assert_eq!(r.figures.len(), 1 + 2);
    assert!(r.figures.iter().all(|f| f.file.starts_with("authors-")));
    assert!(r
        .claims
        .iter()
        .all(|c| c.claim.starts_with("CartPole-v0") || c.claim.starts_with("GridWorld-v1")));
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn the_toy_suite_runs_and_reports_every_claim() {
    let root = std::env::temp_dir().join(format!("mad-paper-toy-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let s = toy();
    let m = manifest(&root, &s).unwrap();
    m.write().unwrap();
    let m: Manifest<Task> = Manifest::read(&root).unwrap();
    assert!(
        report(&m, &s, Protocol::Collected, Coverage::Full).is_err(),
        "no report before the runs finish"
    );
    assert!(
        report(&m, &s, Protocol::Collected, Coverage::FinishedSeeds).is_err(),
        "no partial report before a seed finishes"
    );
    // Seed 0's chain first, as the local executor orders it: a partial report on seed 0.
    let (first, second): (Vec<usize>, Vec<usize>) =
        (0..m.len()).partition(|&i| m.runs[i].task.seed() == 0);
    for &i in &first {
        assert!(
            matches!(run_one(&m, i).unwrap(), Outcome::Ran { .. }),
            "run {i}"
        );
    }
    let err = report(&m, &s, Protocol::Collected, Coverage::Full)
        .unwrap_err()
        .to_string();
    assert!(err.contains("--report-partial"), "{err}");
    let partial = report(&m, &s, Protocol::Collected, Coverage::FinishedSeeds).unwrap();
    assert!(
        partial
            .markdown
            .contains("Partial report: 1 of the suite's 2 seeds"),
        "{}",
        &partial.markdown[..400]
    );
    assert!(partial.markdown.contains("1 seed (0)"));
    assert!(partial.figures[..4]
        .iter()
        .all(|f| f.series.iter().all(|(_, b)| b.runs == 1)));
    for &i in &second {
        assert!(
            matches!(run_one(&m, i).unwrap(), Outcome::Ran { .. }),
            "run {i}"
        );
    }
    let r = report(&m, &s, Protocol::Collected, Coverage::Full).unwrap();
    assert!(!r.markdown.contains("Partial report"));
    assert_eq!(
        report(&m, &s, Protocol::Collected, Coverage::FinishedSeeds)
            .unwrap()
            .markdown,
        r.markdown
    );
    for t in &CLASSIC {
        assert!(
            r.markdown
                .contains(&format!("{:.2} / {:.2}", t.paper_average, t.paper_max)),
            "Table 1 row of {}",
            t.env
        );
    }
    // Fig. 3: one per classic env with 5 methods; Fig. 4: distance and length per env.
    assert_eq!(r.figures.len(), 4 + 2 * 2);
    for f in &r.figures[..4] {
        assert_eq!(f.series.len(), 5, "{}", f.file);
        assert!(f.series.iter().all(|(_, b)| b.runs == 2));
    }
    assert_eq!(r.claims.len(), 33);
    // Two seeds give no interval: no verdict, and the claim says why; the exact
    // sign-flip p-value stands beside the interval.
    for c in &r.claims {
        assert_eq!(
            c.verdict,
            Verdict::TooFewSeeds,
            "{}: {}",
            c.claim,
            c.measured
        );
        assert!(c.measured.contains("a verdict needs 5"), "{}", c.measured);
        assert!(c.measured.contains("2 paired seeds"), "{}", c.measured);
        assert!(c.measured.contains("sign-flip p = "), "{}", c.measured);
    }
    assert!(r.markdown.contains("| claim | measured"));
    // Every per-seed value is a row naming the manifest run that produced it.
    let mut rows = csv::Reader::from_reader(r.values_csv.as_bytes());
    assert_eq!(
        rows.headers().unwrap(),
        vec![
            "figure",
            "method",
            "env",
            "seed",
            "value",
            "run_index",
            "run_dir"
        ]
    );
    let rows: Vec<csv::StringRecord> = rows.records().map(Result::unwrap).collect();
    let plan_dist_mc: Vec<&csv::StringRecord> = rows
        .iter()
        .filter(|r| r[0].starts_with("Fig. 3") && &r[1] == "Plan-Dist" && &r[2] == "MountainCar-v0")
        .collect();
    assert_eq!(plan_dist_mc.len(), 2, "one row per seed");
    for row in &plan_dist_mc {
        let i: usize = row[5].parse().unwrap();
        assert_eq!(m.runs[i].out.display().to_string(), row[6].to_string());
        assert_eq!(m.runs[i].task.seed().to_string(), row[3].to_string());
    }
    assert!(rows.iter().any(|r| r[0].starts_with("claim: ")));

    // A seed whose evaluation wrote no episode is missing, not dropped: the claims pair
    // the other seeds by seed, and the report names the missing one.
    let i = m
        .runs
        .iter()
        .position(|r| r.out == std::path::Path::new("MountainCar-v0/s0/eval-plan-dist"))
        .expect("seed 0's Plan-Dist evaluation");
    let episodes = root
        .join(&m.runs[i].out)
        .join(mad_experiment::task::EPISODES_FILE);
    let text = std::fs::read_to_string(&episodes).unwrap();
    std::fs::write(&episodes, text.lines().next().unwrap().to_string() + "\n").unwrap();
    let r = report(&m, &s, Protocol::Collected, Coverage::Full).unwrap();
    let row = r
        .markdown
        .lines()
        .find(|l| l.starts_with("| MountainCar-v0 | Plan-Dist |"))
        .unwrap();
    assert!(row.contains("missing: seed 0"), "{row}");
    let c = r
        .claims
        .iter()
        .find(|c| c.claim == "MountainCar-v0: Plan-Dist ≥ GCSL (return)")
        .unwrap();
    assert!(c.measured.contains("1 paired seed,"), "{}", c.measured);
    assert!(c.measured.contains("missing: seed 0"), "{}", c.measured);
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn a_stopped_run_continues_from_its_checkpoint_to_the_same_weights() {
    use mad::MadError;
    use mad_experiment::execute::{run_one_with, staging_dir, status, RunState};
    use mad_experiment::suite::smoke;
    use std::sync::atomic::AtomicBool;
    use std::sync::Arc;
    let tmp = |name: &str| {
        let d = std::env::temp_dir().join(format!("mad-stop-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    };
    let (stopped, straight) = (tmp("stopped"), tmp("straight"));
    let ms: Vec<Manifest<Task>> = [&stopped, &straight]
        .iter()
        .map(|root| {
            let m = smoke(root, 1).unwrap();
            m.write().unwrap();
            assert!(matches!(run_one(&m, 0).unwrap(), Outcome::Ran { .. }));
            m
        })
        .collect();
    // φ, ρ and GCSL (runs 1-3), each asked to stop before it starts: it runs to its first
    // log step (GCSL 100, the others 50), saves a checkpoint in its staging directory
    // and ends.
    let stop = Arc::new(AtomicBool::new(true));
    for i in [1, 2, 3] {
        let first_log = if ms[0].runs[i].out.ends_with("gcsl") {
            100
        } else {
            50
        };
        let err = run_one_with(&ms[0], i, Some(Arc::clone(&stop))).unwrap_err();
        assert!(
            matches!(err, MadError::Interrupted { step, .. } if step == first_log),
            "run {i}: {err}"
        );
        assert!(staging_dir(&ms[0], i).exists());
        assert_eq!(status(&ms[0]).unwrap()[i], RunState::Stopped);
        match run_one(&ms[0], i).unwrap() {
            Outcome::Ran {
                resumed: true,
                marker,
                ..
            } => assert_eq!(marker.resumed, 1),
            other => panic!("run {i}: expected a resumed run, got {other:?}"),
        }
        assert!(matches!(
            run_one(&ms[1], i).unwrap(),
            Outcome::Ran { resumed: false, .. }
        ));
        for f in ["weights.safetensors", "metrics.csv"] {
            let read = |m: &Manifest<Task>| std::fs::read(m.out_dir(i).join(f)).unwrap();
            assert_eq!(
                read(&ms[0]),
                read(&ms[1]),
                "run {i}: {f} of a stopped and continued run differs from an uninterrupted one's"
            );
        }
        assert!(!ms[0].out_dir(i).join("earlier-attempts.json").exists());
    }
    std::fs::remove_dir_all(&stopped).unwrap();
    std::fs::remove_dir_all(&straight).unwrap();
}

#[test]
fn a_fresh_suites_plan_estimates_what_a_quiet_machine_measured() {
    use mad_experiment::execute::{estimate_wall_secs, Calibration};
    // docs/results/paper-full: the 10-seed suite costs about 9.5 core-hours on a quiet
    // machine, about 5 h on 2 jobs; the old built-in throughputs (from a loaded machine)
    // planned 14 h 30 min.
    let root = std::env::temp_dir().join("mad-plan-estimate-unwritten");
    let m = manifest(&root, &PaperSettings::full(10)).unwrap();
    let hours = estimate_wall_secs(&m, &vec![false; m.len()], 2, &Calibration::default()) / 3600.0;
    assert!((3.0..7.0).contains(&hours), "{hours:.2} h on 2 jobs");
}
