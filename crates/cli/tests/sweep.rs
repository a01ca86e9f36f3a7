//! `mad sweep` and `mad experiment smoke`: the manifest is deterministic, runs are
//! idempotent (a finished run is never redone, a killed one is cleaned and redone), the
//! local executor resumes, the run index comes from the launchers' variables, and the
//! SLURM scripts say what they must.

mod common;

use common::{dir, fails, interrupt, ok, s, wait_until};
use std::path::Path;
use std::process::Command;

fn smoke(out: &Path, seeds: &str) -> String {
    ok(&[
        "experiment",
        "smoke",
        "--out",
        s(out),
        "--seeds",
        seeds,
        "--no-run",
    ])
}

#[test]
fn the_manifest_is_deterministic_and_relative_to_its_directory() {
    let d = dir("sweep-determinism");
    smoke(&d.join("a"), "2");
    smoke(&d.join("b"), "2");
    let a = std::fs::read(d.join("a/manifest.jsonl")).unwrap();
    let b = std::fs::read(d.join("b/manifest.jsonl")).unwrap();
    assert_eq!(a, b, "same arguments, same bytes");
    let text = String::from_utf8(a).unwrap();
    assert_eq!(text.lines().count(), 10);
    assert!(!text.contains(s(&d)), "outputs are relative to the sweep");
    // Another experiment in the same directory is refused, the same one is accepted.
    smoke(&d.join("a"), "2");
    let err = fails(&[
        "experiment",
        "smoke",
        "--out",
        s(&d.join("a")),
        "--seeds",
        "3",
        "--no-run",
    ]);
    assert!(err.contains("another experiment"), "{err}");
}

#[test]
fn runs_are_idempotent_and_the_local_executor_resumes() {
    let d = dir("sweep-local");
    smoke(&d, "1");
    let m = d.join("manifest.jsonl");
    // Run 0 alone, with its index from SLURM's variable.
    let out = Command::new(env!("CARGO_BIN_EXE_mad"))
        .args(["sweep", "run-one", s(&m)])
        .env("SLURM_ARRAY_TASK_ID", "0")
        .output()
        .unwrap();
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("run 0/5"));
    let marker = d.join("smoke/s0/collect/done.json");
    let first = std::fs::read(&marker).unwrap();
    // A later run cannot start before its dependencies.
    let err = fails(&["sweep", "run-one", s(&m), "--index", "4"]);
    assert!(err.contains("has not finished"), "{err}");
    // A killed attempt of run 1 (φ): its staging directory holds half a run.
    let staging = d.join("smoke/s0/.phi.partial");
    std::fs::create_dir_all(&staging).unwrap();
    std::fs::write(staging.join("weights.safetensors"), "half").unwrap();
    let status = ok(&["sweep", "status", s(&m)]);
    assert!(
        status.contains("1 finished, 0 failed, 1 partial"),
        "{status}"
    );
    // The executor skips run 0, redoes run 1 from scratch, runs the rest.
    let log = ok(&["sweep", "local", s(&m), "--jobs", "2"]);
    assert!(log.contains("1 finished before"), "{log}");
    assert_eq!(log.matches(": done in").count(), 4, "{log}");
    assert!(!staging.exists());
    assert_eq!(
        std::fs::read(&marker).unwrap(),
        first,
        "run 0 was not redone"
    );
    assert!(d.join("smoke/s0/phi/done.json").exists());
    assert!(d.join("smoke/s0/eval/summary.json").exists());
    // Everything again: nothing to do.
    let again = ok(&["sweep", "local", s(&m)]);
    assert!(again.contains("5 finished before"), "{again}");
    assert_eq!(again.matches(": done in").count(), 0, "{again}");
    let one = Command::new(env!("CARGO_BIN_EXE_mad"))
        .args(["sweep", "run-one", s(&m)])
        .env_remove("SLURM_ARRAY_TASK_ID")
        .env("JOB_COMPLETION_INDEX", "4")
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&one.stdout).contains("already finished"));
    let agg = ok(&["sweep", "aggregate", s(&m)]);
    assert!(agg.contains("aggregated 5 finished runs"), "{agg}");
    let rows: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("aggregate.json")).unwrap()).unwrap();
    assert_eq!(rows.as_array().unwrap().len(), 5);
    assert!(rows[4]["result"]["plan_dist"]["episodes"].as_u64().unwrap() > 0);
}

#[test]
fn run_one_needs_an_index() {
    let d = dir("sweep-index");
    smoke(&d, "1");
    let out = Command::new(env!("CARGO_BIN_EXE_mad"))
        .args(["sweep", "run-one", s(&d)])
        .env_remove("SLURM_ARRAY_TASK_ID")
        .env_remove("JOB_COMPLETION_INDEX")
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("no run index"));
    let err = fails(&["sweep", "run-one", s(&d), "--index", "5"]);
    assert!(err.contains("out of range"), "{err}");
}

#[test]
fn the_slurm_dry_run_writes_chained_job_arrays_and_an_aggregation_job() {
    let d = dir("sweep-slurm");
    smoke(&d, "2");
    let out = ok(&[
        "sweep",
        "slurm",
        s(&d.join("manifest.jsonl")),
        "--max-parallel",
        "3",
        "--partition",
        "debug",
        "--dry-run",
    ]);
    assert!(out.contains("10 runs in 4 stages"), "{out}");
    let sl = d.join("slurm");
    let stage0 = std::fs::read_to_string(sl.join("stage-0.sbatch")).unwrap();
    assert!(stage0.contains("#SBATCH --array=0-1%3\n"), "{stage0}");
    assert!(stage0.contains("#SBATCH --partition=debug\n"));
    assert!(stage0.contains("sweep run-one"));
    assert!(stage0.contains("--index \"$SLURM_ARRAY_TASK_ID\""));
    let stage3 = std::fs::read_to_string(sl.join("stage-3.sbatch")).unwrap();
    assert!(stage3.contains("#SBATCH --array=8-9%3\n"), "{stage3}");
    let agg = std::fs::read_to_string(sl.join("aggregate.sbatch")).unwrap();
    assert!(agg.contains("sweep aggregate"), "{agg}");
    let submit = std::fs::read_to_string(sl.join("submit.sh")).unwrap();
    assert!(submit.contains("job0=$(sbatch --parsable stage-0.sbatch"));
    assert!(submit.contains("--dependency=afterok:$job3 aggregate.sbatch"));
    assert!(!sl.join("jobs.json").exists(), "nothing was submitted");
}

#[test]
fn a_killed_local_sweep_continues_where_it_stopped_and_keeps_every_finished_run() {
    let d = dir("sweep-kill");
    smoke(&d, "2");
    let m = d.join("manifest.jsonl");
    let markers = || -> Vec<(std::path::PathBuf, Vec<u8>)> {
        let mut v = Vec::new();
        for seed in ["s0", "s1"] {
            for what in ["collect", "phi", "rho", "gcsl", "eval"] {
                let p = d.join("smoke").join(seed).join(what).join("done.json");
                if let Ok(b) = std::fs::read(&p) {
                    v.push((p, b));
                }
            }
        }
        v
    };
    let mut child = Command::new(env!("CARGO_BIN_EXE_mad"))
        .args(["sweep", "local", s(&m), "--jobs", "2"])
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    wait_until("3 finished runs", || markers().len() >= 3);
    child.kill().unwrap(); // SIGKILL: no cleanup of its own
    child.wait().unwrap();
    let before = markers();
    assert!(
        before.len() >= 3 && before.len() < 10,
        "{} runs finished before the kill",
        before.len()
    );
    // Its children notice and stop; then the restarted sweep finishes the rest.
    std::thread::sleep(std::time::Duration::from_millis(600));
    let log = ok(&["sweep", "local", s(&m), "--jobs", "2"]);
    let kept = markers();
    assert_eq!(kept.len(), 10, "{log}");
    for (p, b) in &before {
        let now = kept.iter().find(|(q, _)| q == p).unwrap();
        assert_eq!(&now.1, b, "{} was redone", p.display());
    }
    assert!(
        log.contains(&format!("{} finished before", before.len()))
            || log.contains(&format!("{} finished before", before.len() + 1))
            || log.contains(&format!("{} finished before", before.len() + 2)),
        "{log}"
    );
}

#[test]
fn ctrl_c_stops_a_local_sweep_and_the_next_one_continues_the_stopped_run() {
    let d = dir("sweep-ctrl-c");
    smoke(&d, "1");
    let m = d.join("manifest.jsonl");
    // Make φ (run 1) long enough to be caught midway: 8 000 steps.
    let text = std::fs::read_to_string(&m).unwrap();
    let lines: Vec<String> = text
        .lines()
        .map(|l| {
            let mut run: serde_json::Value = serde_json::from_str(l).unwrap();
            if run["index"] == 1 {
                run["task"]["config"]["schedule"]["steps"] = 8000.into();
            }
            serde_json::to_string(&run).unwrap()
        })
        .collect();
    std::fs::write(&m, lines.join("\n") + "\n").unwrap();
    let executor = Command::new(env!("CARGO_BIN_EXE_mad"))
        .args(["sweep", "local", s(&m), "--jobs", "1"])
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let staging = d.join("smoke/s0/.phi.partial");
    wait_until("φ to start", || staging.join("config.json").exists());
    std::thread::sleep(std::time::Duration::from_millis(300));
    interrupt(&executor);
    let out = executor.wait_with_output().unwrap();
    let log = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(130), "{log}");
    assert!(
        log.contains("it continues from its checkpoint next time"),
        "{log}"
    );
    assert!(!d.join("smoke/s0/phi/done.json").exists());
    let status = ok(&["sweep", "status", s(&m)]);
    assert!(status.contains("1 stopped with a checkpoint"), "{status}");

    let log = ok(&["sweep", "local", s(&m), "--jobs", "1"]);
    assert!(log.contains("5/5 runs finished"), "{log}");
    let marker: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("smoke/s0/phi/done.json")).unwrap())
            .unwrap();
    assert_eq!(marker["resumed"], 1, "{marker}");
    let run_log = std::fs::read_to_string(d.join("logs/1.log")).unwrap();
    assert!(
        run_log.contains("continued from a stopped attempt's checkpoint"),
        "{run_log}"
    );
}

#[test]
fn run_one_on_an_empty_manifest_names_the_file_it_read() {
    let d = dir("sweep-empty");
    let m = d.join("m.jsonl");
    std::fs::write(&m, "").unwrap();
    let err = fails(&["sweep", "run-one", s(&m), "--index", "0"]);
    assert!(
        err.contains("m.jsonl") && err.contains("holds no runs"),
        "{err}"
    );
    assert!(!err.contains("manifest.jsonl"), "{err}");
}

#[test]
fn experiment_paper_with_1e12_seeds_is_refused_before_the_manifest_is_built() {
    let d = dir("sweep-seeds");
    let out = d.join("e");
    for cmd in ["paper", "smoke"] {
        let err = fails(&[
            "experiment",
            cmd,
            "--out",
            s(&out),
            "--seeds",
            "1000000000000",
            "--no-run",
        ]);
        assert!(
            err.contains("--seeds 1000000000000") && err.contains("100000 runs"),
            "{cmd}: {err}"
        );
        assert!(!out.exists(), "{cmd} wrote nothing");
    }
}

#[test]
fn slurm_partition_with_a_newline_is_refused_and_writes_no_script() {
    let d = dir("sweep-slurm-partition");
    smoke(&d, "1");
    let err = fails(&[
        "sweep",
        "slurm",
        s(&d.join("manifest.jsonl")),
        "--dry-run",
        "--partition",
        "cpu\n#SBATCH --wrap=touch /tmp/pwned",
    ]);
    assert!(
        err.contains("--partition") && err.contains("no SLURM partition name"),
        "{err}"
    );
    assert!(!d.join("slurm").exists(), "no script was written");
    let err = fails(&[
        "sweep",
        "slurm",
        s(&d.join("manifest.jsonl")),
        "--dry-run",
        "--time",
        "1h",
    ]);
    assert!(
        err.contains("--time") && err.contains("no SLURM time limit"),
        "{err}"
    );
}
