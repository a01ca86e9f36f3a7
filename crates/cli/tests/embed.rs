//! `mad embed ...` as a user runs it: train on `mad collect` data, encode, distance, eval,
//! a real SIGKILL followed by `--resume`, and the bad inputs.

mod common;
use common::{dir, fails, interrupt, ok, s, wait_until};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// A float32 .npy written by hand (the independent writer of these tests).
fn write_f32_npy(path: &Path, shape: &[usize], data: &[f32]) {
    let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    let shape_txt = if shape.len() == 1 {
        format!("({},)", dims[0])
    } else {
        format!("({})", dims.join(", "))
    };
    let mut header = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': {shape_txt}, }}");
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
    bytes.extend_from_slice(&(header.len() as u16).to_le_bytes());
    bytes.extend_from_slice(header.as_bytes());
    for v in data {
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    std::fs::write(path, bytes).unwrap();
}

fn read_f32_npy(path: &Path) -> Vec<f32> {
    let bytes = std::fs::read(path).unwrap();
    let header_len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    bytes[10 + header_len..]
        .chunks(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect()
}

/// A dataset of `env` (`collect` adds to the collect arguments) and a quick-preset model
/// trained `steps` steps on it: (data, model).
fn quick_model_on(d: &Path, env: &str, collect: &[&str], steps: &str) -> (PathBuf, PathBuf) {
    let data = d.join("data.npz");
    let mut args = vec!["collect", "--env", env, "--seed", "0", "--out", s(&data)];
    args.extend(collect);
    ok(&args);
    let model = d.join("model");
    let out = common::mad(&[
        "embed",
        "train",
        "--data",
        s(&data),
        "--out",
        s(&model),
        "--preset",
        "quick",
        "--steps",
        steps,
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "embed train failed:\n{stderr}");
    // stderr is a pipe here, not a terminal: progress comes as plain lines, the last at
    // the end of the run.
    assert!(
        stderr.contains(&format!("{steps}/{steps} steps (")),
        "no plain progress line in:\n{stderr}"
    );
    (data, model)
}

/// The KeyDoor model most tests here read.
fn quick_model(d: &Path) -> (PathBuf, PathBuf) {
    quick_model_on(
        d,
        "KeyDoor-v0",
        &["--episodes", "20", "--max-steps", "60"],
        "400",
    )
}

#[test]
fn train_encode_distance_eval_end_to_end() {
    let d = dir("e2e");
    let (data, model) = quick_model(&d);
    for f in [
        "weights.safetensors",
        "embedding.json",
        "config.json",
        "metrics.csv",
    ] {
        assert!(model.join(f).exists(), "{f} missing");
    }
    // Encode three states, then ask for the distance of pairs of them.
    let obs = d.join("obs.npy");
    write_f32_npy(
        &obs,
        &[3, 3],
        &[1.0, 1.0, 0.0, 2.0, 1.0, 0.0, 9.0, 3.0, 1.0],
    );
    let z_path = d.join("z.npy");
    ok(&[
        "embed",
        "encode",
        "--model",
        s(&model),
        "--obs",
        s(&obs),
        "--out",
        s(&z_path),
    ]);
    let z = read_f32_npy(&z_path);
    assert_eq!(z.len(), 3 * 64);
    let pairs = d.join("pairs.npy");
    write_f32_npy(
        &pairs,
        &[2, 2, 3],
        &[1.0, 1.0, 0.0, 2.0, 1.0, 0.0, 1.0, 1.0, 0.0, 9.0, 3.0, 1.0],
    );
    let dist_path = d.join("dist.npy");
    ok(&[
        "embed",
        "distance",
        "--model",
        s(&model),
        "--pairs",
        s(&pairs),
        "--out",
        s(&dist_path),
    ]);
    let dist = read_f32_npy(&dist_path);
    let l1 = |a: &[f32], b: &[f32]| a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum::<f32>();
    assert!((dist[0] - l1(&z[..64], &z[64..128])).abs() < 1e-4);
    assert!((dist[1] - l1(&z[..64], &z[128..])).abs() < 1e-4);
    assert!(
        dist[1] > dist[0],
        "a far state embeds farther than a neighbour: {dist:?}"
    );

    let report = ok(&["embed", "eval", "--model", s(&model), "--env", "KeyDoor-v0"]);
    assert!(
        report.contains("spearman") && report.contains("manhattan"),
        "{report}"
    );
    let json: serde_json::Value = serde_json::from_str(&ok(&[
        "embed",
        "eval",
        "--model",
        s(&model),
        "--env",
        "KeyDoor-v0",
        "--json",
    ]))
    .unwrap();
    assert!(
        json["learned"]["spearman"].as_f64().unwrap() > 0.3,
        "{json}"
    );

    // Bad inputs.
    let err = fails(&[
        "embed",
        "eval",
        "--model",
        s(&model),
        "--env",
        "GridWorld-v0",
    ]);
    assert!(
        err.contains("trained on KeyDoor-v0 data, not GridWorld-v0"),
        "{err}"
    );
    let err = fails(&[
        "embed",
        "encode",
        "--model",
        s(&d.join("nope")),
        "--obs",
        s(&obs),
        "--out",
        s(&z_path),
    ]);
    assert!(err.contains("does not exist"), "{err}");
    let wide = d.join("wide.npy");
    write_f32_npy(&wide, &[1, 4], &[0.0; 4]);
    let err = fails(&[
        "embed",
        "encode",
        "--model",
        s(&model),
        "--obs",
        s(&wide),
        "--out",
        s(&z_path),
    ]);
    assert!(
        err.contains("shape [1, 4]") && err.contains("needs [n, 3]"),
        "{err}"
    );
    let err = fails(&[
        "embed",
        "distance",
        "--model",
        s(&model),
        "--pairs",
        s(&obs),
        "--out",
        s(&dist_path),
    ]);
    assert!(err.contains("need [n, 2, 3]"), "{err}");
    let nan = d.join("nan.npy");
    write_f32_npy(&nan, &[1, 3], &[0.0, f32::NAN, 0.0]);
    let err = fails(&[
        "embed",
        "encode",
        "--model",
        s(&model),
        "--obs",
        s(&nan),
        "--out",
        s(&d.join("z-nan.npy")),
    ]);
    assert!(err.contains("observation 0 component 1 is NaN"), "{err}");
    assert!(!d.join("z-nan.npy").exists());
    // Issue 24: an existing --out is kept unless --overwrite.
    let encode = |extra: &[&str]| {
        let mut a = vec![
            "embed",
            "encode",
            "--model",
            s(&model),
            "--obs",
            s(&obs),
            "--out",
            s(&z_path),
        ];
        a.extend_from_slice(extra);
        a.iter().map(|x| x.to_string()).collect::<Vec<_>>()
    };
    let argv = encode(&[]);
    let err = fails(&argv.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(
        err.contains("already exists") && err.contains("--overwrite"),
        "{err}"
    );
    let argv = encode(&["--overwrite"]);
    ok(&argv.iter().map(String::as_str).collect::<Vec<_>>());
    let cfg = d.join("bad.json");
    std::fs::write(&cfg, r#"{"penalty_wieght": 2}"#).unwrap();
    let err = fails(&[
        "embed",
        "train",
        "--data",
        s(&data),
        "--out",
        s(&d.join("m2")),
        "--config",
        s(&cfg),
    ]);
    assert!(err.contains("penalty_wieght"), "{err}");
}

#[test]
fn a_killed_or_interrupted_training_run_resumes_to_identical_weights() {
    let d = dir("kill");
    let data = d.join("grid.npz");
    ok(&[
        "collect",
        "--env",
        "GridWorld-v0",
        "--episodes",
        "20",
        "--max-steps",
        "100",
        "--seed",
        "3",
        "--out",
        s(&data),
    ]);
    let cfg = d.join("cfg.json");
    std::fs::write(
        &cfg,
        r#"{"schedule": {"checkpoint_every": 500, "log_every": 50}}"#,
    )
    .unwrap();
    let common = [
        "--data",
        s(&data),
        "--preset",
        "quick",
        "--config",
        s(&cfg),
        "--steps",
        "6000",
        "--seed",
        "11",
    ];

    let straight = d.join("straight");
    let mut args = vec!["embed", "train", "--out", s(&straight)];
    args.extend(common);
    ok(&args);

    let killed = d.join("killed");
    let mut args = vec!["embed", "train", "--out", s(&killed)];
    args.extend(common);
    let mut child = Command::new(env!("CARGO_BIN_EXE_mad"))
        .args(&args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let latest = killed.join("checkpoints/latest");
    wait_until("a checkpoint", || latest.exists());
    child.kill().unwrap(); // SIGKILL
    let status = child.wait().unwrap();
    assert!(
        !status.success(),
        "the run finished before it could be killed"
    );
    assert!(
        !killed.join("weights.safetensors").exists(),
        "a killed run wrote no final weights"
    );

    args.push("--resume");
    let out = ok(&args);
    assert!(out.contains("resumed at"), "{out}");
    assert_eq!(
        std::fs::read(straight.join("weights.safetensors")).unwrap(),
        std::fs::read(killed.join("weights.safetensors")).unwrap(),
        "resumed weights differ from the uninterrupted run's"
    );

    // Ctrl-C (SIGINT) instead: the run saves a checkpoint where it stops, off the
    // 500-step cadence, exits with 130 and says how to continue.
    let stopped = d.join("stopped");
    let mut args = vec!["embed", "train", "--out", s(&stopped)];
    args.extend(common);
    let child = Command::new(env!("CARGO_BIN_EXE_mad"))
        .args(&args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let latest = stopped.join("checkpoints/latest");
    wait_until("a checkpoint", || latest.exists());
    interrupt(&child);
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{stderr}");
    assert!(stderr.contains("--resume"), "{stderr}");
    assert!(!stopped.join("weights.safetensors").exists());
    args.push("--resume");
    let out = ok(&args);
    assert!(out.contains("resumed at"), "{out}");
    assert_eq!(
        std::fs::read(straight.join("weights.safetensors")).unwrap(),
        std::fs::read(stopped.join("weights.safetensors")).unwrap(),
        "weights after Ctrl-C and --resume differ from the uninterrupted run's"
    );
}

/// A small symmetric and a small quasimetric recipe, for `mad embed ablate --config`.
const TWO_VARIANTS: &str = r#"{"variants": [
            {"name": "paper", "config": {"hidden": [16], "embedding_dim": 16}},
            {"name": "qrl+mrn", "config": {"hidden": [16], "embedding_dim": 16,
              "objective": {"kind": "qrl", "push_offset": 15.0, "push_beta": 0.1,
                "tolerance": 0.05, "initial_multiplier": 0.01, "multiplier_lr": 0.01},
              "distance": {"kind": "mrn", "asymmetric_dim": 4}}}
        ]}"#;

#[test]
fn ablate_trains_every_variant_on_the_same_data_and_writes_one_table() {
    let d = dir("ablate");
    let data = d.join("kd.npz");
    ok(&[
        "collect",
        "--env",
        "KeyDoor-v0",
        "--episodes",
        "10",
        "--max-steps",
        "40",
        "--out",
        s(&data),
    ]);
    let config = d.join("variants.json");
    std::fs::write(&config, TWO_VARIANTS).unwrap();
    let out = d.join("abl");
    let args = [
        "embed",
        "ablate",
        "--data",
        s(&data),
        "--env",
        "KeyDoor-v0",
        "--out",
        s(&out),
        "--config",
        s(&config),
        "--steps",
        "50",
        "--plan-episodes",
        "3",
        "--dynamics-steps",
        "20",
    ];
    ok(&args);
    let table = std::fs::read_to_string(out.join("ablation.md")).unwrap();
    let rows: Vec<&str> = table
        .lines()
        .filter(|l| l.starts_with("| ") && !l.starts_with("| ---"))
        .collect();
    assert_eq!(rows.len(), 3, "{table}");
    assert!(
        rows[1].starts_with("| paper |") && rows[1].contains('%'),
        "{table}"
    );
    assert!(rows[2].starts_with("| qrl+mrn (directed) |"), "{table}");
    for f in [
        "ablation.json",
        "distance_vs_mad.png",
        "distance_vs_mad.svg",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    assert!(out.join("qrl+mrn/embedding.json").is_file());
    // The models exist: a second run without --resume or --overwrite refuses, naming the
    // directory.
    let err = fails(&args);
    assert!(
        err.contains("already holds") && err.contains("abl"),
        "{err}"
    );
    // --resume keeps both finished variants (their weights are not rewritten) and trains
    // only a variant added to the config; the kept rows are the same figures as before.
    let weights = |name: &str| std::fs::read(out.join(name).join("weights.safetensors")).unwrap();
    let modified = |name: &str| {
        std::fs::metadata(out.join(name).join("weights.safetensors"))
            .unwrap()
            .modified()
            .unwrap()
    };
    let before = (weights("paper"), modified("paper"), modified("qrl+mrn"));
    let text = std::fs::read_to_string(&config).unwrap();
    std::fs::write(
        &config,
        text.replace(
            "\n        ]}",
            ",\n            {\"name\": \"paper-small\", \"config\": {\"hidden\": [8], \"embedding_dim\": 8}}\n        ]}",
        ),
    )
    .unwrap();
    let mut resumed = args.to_vec();
    resumed.push("--resume");
    ok(&resumed);
    let again = std::fs::read_to_string(out.join("ablation.md")).unwrap();
    let again_rows: Vec<&str> = again
        .lines()
        .filter(|l| l.starts_with("| ") && !l.starts_with("| ---"))
        .collect();
    assert_eq!(again_rows.len(), 4, "{again}");
    assert_eq!(again_rows[1], rows[1], "the kept variant's row changed");
    assert!(again_rows[3].starts_with("| paper-small |"), "{again}");
    assert_eq!(
        (weights("paper"), modified("paper"), modified("qrl+mrn")),
        before,
        "a finished variant was trained again"
    );
    // A variant whose name is not a directory name, or whose settings are wrong, fails
    // before anything trains.
    std::fs::write(&config, r#"{"variants": [{"name": "../x", "config": {}}]}"#).unwrap();
    let err = fails(&args);
    assert!(err.contains("variant name"), "{err}");
    std::fs::write(
        &config,
        r#"{"variants": [{"name": "bad", "config": {"distance": {"kind": "iqe", "component": 7, "alpha": 0.5}}}]}"#,
    )
    .unwrap();
    let err = fails(&args);
    assert!(err.contains("distance.component"), "{err}");
    assert!(!out.join("bad").exists());
}

/// `mad embed ablate --resume` after Ctrl-C in a variant's φ, and again in its ρ: each
/// continues from the checkpoint it stopped at (not from step 0, as before issue 24, when
/// an unfinished variant was retrained from scratch and ablate saved no checkpoints), to
/// the weights and metrics of an uninterrupted ablation.
#[test]
fn ablate_resume_continues_an_unfinished_variant_and_its_rho_from_their_checkpoints() {
    let d = dir("ablate-resume");
    let data = d.join("kd.npz");
    ok(&[
        "collect",
        "--env",
        "KeyDoor-v0",
        "--episodes",
        "10",
        "--max-steps",
        "40",
        "--out",
        s(&data),
    ]);
    let config = d.join("variants.json");
    std::fs::write(
        &config,
        r#"{"variants": [{"name": "paper", "config": {"hidden": [16], "embedding_dim": 16}}]}"#,
    )
    .unwrap();
    let args = |out: &Path| -> Vec<String> {
        [
            "embed",
            "ablate",
            "--data",
            s(&data),
            "--env",
            "KeyDoor-v0",
            "--out",
            s(out),
            "--config",
            s(&config),
            "--steps",
            "3000",
            "--checkpoint-every",
            "500",
            "--plan-episodes",
            "3",
            "--dynamics-steps",
            "3000",
        ]
        .map(String::from)
        .to_vec()
    };
    let run = |args: &[String]| ok(&args.iter().map(String::as_str).collect::<Vec<_>>());
    let straight = d.join("straight");
    run(&args(&straight));

    // Ctrl-C once the checkpoint at `model` exists: the run stops at its next log step
    // with a checkpoint there, exits with 130, and leaves no final weights.
    let stop_after_checkpoint = |out: &Path, model: &Path| -> usize {
        let child = Command::new(env!("CARGO_BIN_EXE_mad"))
            .args(args(out))
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let latest = model.join("checkpoints/latest");
        wait_until("a checkpoint", || latest.exists());
        interrupt(&child);
        let done = child.wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&done.stderr);
        assert_eq!(done.status.code(), Some(130), "{stderr}");
        assert!(stderr.contains("--resume"), "{stderr}");
        assert!(!model.join("weights.safetensors").exists(), "{stderr}");
        let name = std::fs::read_to_string(&latest).unwrap();
        let step: usize = name.trim().trim_start_matches("step-").parse().unwrap();
        assert!(step > 0 && step < 3000, "stopped at {step}");
        step
    };
    let same = |a: &Path, b: &Path, file: &str| {
        assert_eq!(
            std::fs::read(a.join(file)).unwrap(),
            std::fs::read(b.join(file)).unwrap(),
            "{file} of the resumed ablation differs from the uninterrupted one's"
        );
    };

    // Stopped in φ: --resume continues φ from its checkpoint, then trains ρ.
    let in_phi = d.join("in-phi");
    let step = stop_after_checkpoint(&in_phi, &in_phi.join("paper"));
    let mut resume = args(&in_phi);
    resume.push("--resume".into());
    let out = run(&resume);
    assert!(
        out.contains(&format!(
            "paper: φ resumed from its checkpoint at step {step}"
        )),
        "{out}"
    );
    assert!(!out.contains("ρ resumed"), "{out}");
    for file in [
        "paper/weights.safetensors",
        "paper/metrics.csv",
        "paper/dynamics/weights.safetensors",
    ] {
        same(&straight, &in_phi, file);
    }

    // Stopped in ρ: φ is kept as it finished, ρ continues from its checkpoint.
    let in_rho = d.join("in-rho");
    let step = stop_after_checkpoint(&in_rho, &in_rho.join("paper/dynamics"));
    let phi_written = std::fs::metadata(in_rho.join("paper/weights.safetensors"))
        .unwrap()
        .modified()
        .unwrap();
    let mut resume = args(&in_rho);
    resume.push("--resume".into());
    let out = run(&resume);
    assert!(
        out.contains(&format!(
            "paper: ρ resumed from its checkpoint at step {step}"
        )),
        "{out}"
    );
    assert!(!out.contains("φ resumed"), "{out}");
    assert_eq!(
        std::fs::metadata(in_rho.join("paper/weights.safetensors"))
            .unwrap()
            .modified()
            .unwrap(),
        phi_written,
        "the finished φ was trained again"
    );
    for file in [
        "paper/weights.safetensors",
        "paper/dynamics/weights.safetensors",
        "paper/dynamics/metrics.csv",
    ] {
        same(&straight, &in_rho, file);
    }
    let table = |out: &Path| {
        let text = std::fs::read_to_string(out.join("ablation.md")).unwrap();
        // The row without its training seconds, the one figure that differs.
        let row = text
            .lines()
            .find(|l| l.starts_with("| paper |"))
            .unwrap()
            .to_string();
        row[..row.trim_end_matches(" |").rfind('|').unwrap()].to_string()
    };
    assert_eq!(table(&straight), table(&in_rho));
}

#[test]
fn mountain_car_is_evaluated_on_its_dataset_against_a_discretised_mad() {
    let d = dir("mountain-car");
    let data = d.join("mc.npz");
    ok(&[
        "collect",
        "--env",
        "MountainCar-v0",
        "--episodes",
        "4",
        "--max-steps",
        "100",
        "--out",
        s(&data),
    ]);
    // A symmetric head against the symmetrized MAD, a quasimetric one against the
    // directed MAD; a coarse grid keeps it quick.
    let config = d.join("variants.json");
    std::fs::write(&config, TWO_VARIANTS).unwrap();
    let out = d.join("abl");
    let grid = ["--cells", "60x40", "--goal-tolerance", "1"];
    let mut args = vec![
        "embed",
        "ablate",
        "--data",
        s(&data),
        "--env",
        "MountainCar-v0",
        "--out",
        s(&out),
        "--config",
        s(&config),
        "--steps",
        "50",
    ];
    args.extend(grid);
    ok(&args);
    let table = std::fs::read_to_string(out.join("ablation.md")).unwrap();
    assert!(
        table.contains("a discretised MAD (60x40 cells, goal tolerance 1)"),
        "{table}"
    );
    assert!(table.contains("| paper |"), "{table}");
    assert!(table.contains("| qrl+mrn (directed) |"), "{table}");

    let model = out.join("paper");
    let mut eval = vec![
        "embed",
        "eval",
        "--model",
        s(&model),
        "--env",
        "MountainCar-v0",
        "--data",
        s(&data),
    ];
    eval.extend(grid);
    let text = ok(&eval);
    assert!(
        text.contains("discretised MAD over 60x40 cells, goal tolerance 1 cells"),
        "{text}"
    );
    eval.push("--json");
    let json: serde_json::Value = serde_json::from_str(&ok(&eval)).unwrap();
    assert_eq!(json["discretization"]["cells"], serde_json::json!([60, 40]));
    assert_eq!(json["discretization"]["tolerance"], 1);
    let (n, cells) = (
        json["n_states"].as_u64().unwrap(),
        json["data_cells"].as_u64().unwrap(),
    );
    // 4 × 100 observations fall into fewer cells of a 60 × 40 grid; all are compared.
    assert!(n == cells && (20..400).contains(&n), "{json}");
    assert_eq!(json["directed"], false);
    let pairs = json["learned"]["n_pairs"].as_u64().unwrap();
    assert!(pairs > 0 && pairs <= n * (n - 1) / 2, "{json}");
    assert!(json["learned"]["spearman"].as_f64().unwrap().is_finite());

    // Without the dataset there are no states to compare; bad cells are refused.
    let err = fails(&eval[..6]);
    assert!(err.contains("pass --data"), "{err}");
    let mut bad = eval[..8].to_vec();
    bad.extend(["--cells", "1x40"]);
    assert!(fails(&bad).contains("NxM"));
    // A finite env still compares all its states (the dataset is not needed).
    let err = fails(&["embed", "eval", "--model", s(&model), "--env", "KeyDoor-v0"]);
    assert!(err.contains("trained on MountainCar-v0 data"), "{err}");
}

#[test]
fn the_heatmap_draws_every_point_of_gridworld_v1s_half_step_lattice() {
    let d = dir("heatmap-v1");
    let (_, model) = quick_model_on(&d, "GridWorld-v1", &["--episodes", "10"], "100");
    let svg = d.join("heatmap.svg");
    ok(&[
        "embed",
        "plot",
        "--model",
        s(&model),
        "--kind",
        "heatmap",
        "--goal",
        "-2.5,3",
        "--out",
        s(&svg),
    ]);
    // Issue 24: a goal outside the env's observation bounds is refused with them.
    let err = fails(&[
        "embed",
        "plot",
        "--model",
        s(&model),
        "--kind",
        "heatmap",
        "--goal",
        "-2.5,30",
        "--out",
        s(&d.join("outside.svg")),
    ]);
    assert!(
        err.contains("--goal: component 1 is 30, outside the env's observation bounds [-10, 10]"),
        "{err}"
    );
    // Every one of the 41 × 41 points is its own rectangle (besides the colour bar's 100
    // slices and the background): on a lattice read as whole cells most would coincide.
    let text = std::fs::read_to_string(&svg).unwrap();
    let attr = |tag: &str, name: &str| -> Option<String> {
        let at = tag.find(&format!(" {name}=\""))? + name.len() + 3;
        Some(tag[at..].split('"').next()?.to_string())
    };
    let positions: std::collections::HashSet<(String, String)> = text
        .split("<rect")
        .skip(1)
        .filter_map(|tag| Some((attr(tag, "x")?, attr(tag, "y")?)))
        .collect();
    assert!(
        positions.len() >= 41 * 41 + 100,
        "{} distinct rectangles",
        positions.len()
    );
}

/// Issue 24: a run whose loss turns NaN exits 1 (not 0, not a panic's 101) with the step and
/// the setting named, and saves no model: φ, and a DDQN with prioritized replay (which
/// panicked in the replay's sum tree).
#[test]
fn a_diverging_run_fails_with_exit_1_and_saves_no_model() {
    let d = dir("diverge");
    let data = d.join("data.npz");
    ok(&[
        "collect",
        "--env",
        "GridWorld-v0",
        "--episodes",
        "10",
        "--max-steps",
        "50",
        "--seed",
        "0",
        "--out",
        s(&data),
    ]);
    let cfg = d.join("lr.json");
    std::fs::write(&cfg, r#"{"optimizer": {"lr": 1e8}}"#).unwrap();
    let runs: [(&str, Vec<&str>); 2] = [
        (
            "phi",
            vec![
                "embed",
                "train",
                "--data",
                s(&data),
                "--preset",
                "quick",
                "--steps",
                "2000",
            ],
        ),
        (
            "ddqn",
            vec![
                "agent",
                "train",
                "--env",
                "CartPole-v0",
                "--env-steps",
                "3000",
                "--prioritized",
            ],
        ),
    ];
    for (name, mut args) in runs {
        let out_dir = d.join(name);
        args.extend(["--config", s(&cfg), "--out", s(&out_dir)]);
        let out = common::mad(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{name}: {err}");
        assert!(
            err.contains("diverged") && err.contains("at step"),
            "{name}: {err}"
        );
        assert!(err.contains("`optimizer.lr` (now 1e8)"), "{name}: {err}");
        assert!(
            !out_dir.join("weights.safetensors").exists()
                && !out_dir.join("q.safetensors").exists()
        );
    }
}
