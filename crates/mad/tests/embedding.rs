//! The MAD embedding end to end: training lowers the loss and learns the grid's MAD,
//! checkpoints resume to identical weights, the anchor-priority fallback works, and bad
//! settings are refused.

use mad::data::pair_sampler::{PairBatch, PairSampler, SamplerConfig};
use mad::data::pairs::PairIndex;
use mad::data::Dataset;
use mad::embedding::eval::evaluate;
use mad::embedding::train::train;
use mad::embedding::{Embedding, EmbeddingConfig, Preset};
use mad::envs::{EnvId, Rng};
use mad::run::checkpoint::SavedCheckpoint;
use mad::run::{Existing, RunDir, Schedule};
use mad::MadError;
use rand::SeedableRng;
use std::path::PathBuf;

mod common;

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir()
        .join(format!("mad-embed-test-{}", std::process::id()))
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Random-policy data on a small open grid written as a map file (so `grid:PATH` works).
fn small_grid(side: usize, episodes: usize, steps: usize) -> (EnvId, Dataset) {
    // A directory per call: tests run in parallel and several use the same side.
    static CALLS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let n = CALLS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let dir = tmp(&format!("map-{side}-{n}"));
    let path = dir.join("open.txt");
    std::fs::write(
        &path,
        (0..side)
            .map(|_| ".".repeat(side) + "\n")
            .collect::<String>(),
    )
    .unwrap();
    common::random_walks_on_map(&path, episodes, steps)
}

fn small_config(steps: usize) -> EmbeddingConfig {
    EmbeddingConfig {
        hidden: vec![32, 32],
        embedding_dim: 16,
        batch_size: 128,
        schedule: Schedule {
            steps,
            log_every: 50,
            checkpoint_every: Some(100),
            threads: 2,
        },
        ..EmbeddingConfig::preset(Preset::Quick)
    }
}

/// A fresh run directory `name` (emptied first).
fn fresh(name: &str) -> RunDir {
    RunDir::fresh(&tmp(name)).unwrap()
}

#[test]
fn training_learns_the_grid_mad() {
    let (id, data) = small_grid(8, 30, 60);
    // Under uniform sampling the batch loss estimates the dataset loss, and it falls.
    // (Prioritized replay moves the batches onto the pairs that violate their bounds, so
    // its batch loss can rise while the embedding improves.)
    let base = small_config(600);
    let uniform = EmbeddingConfig {
        sampler: SamplerConfig::Uniform,
        schedule: Schedule {
            log_every: 1,
            checkpoint_every: Some(600),
            ..base.schedule
        },
        ..base
    };
    let mut losses = Vec::new();
    train(&data, &uniform, 1, fresh("uniform"), |p| {
        losses.push(p.loss)
    })
    .unwrap();
    // The loss cannot reach 0: random-walk pairs give many different upper bounds d for
    // the same true MAD, and one d̂ fits them only on average.
    let late = losses[550..].iter().sum::<f64>() / 50.0;
    assert!(
        late < 0.9 * losses[0],
        "loss did not fall: first {}, last 50 steps {late}",
        losses[0]
    );

    let out = tmp("learn");
    let run = RunDir::fresh(&out).unwrap();
    let summary = train(&data, &small_config(1500), 1, run, |_| {}).unwrap();
    let mut emb = Embedding::load(&out).unwrap();
    let report = evaluate(&mut emb, &id, &mut Rng::seed_from_u64(0)).unwrap();
    assert!(
        report.learned.spearman > 0.95,
        "spearman {}",
        report.learned.spearman
    );
    // The trained distance stays near the upper bounds it was fitted to: a scaled MAD.
    assert!(
        report.learned.ratio_mean > 0.8 && report.learned.ratio_cv < 0.3,
        "{:?}",
        report.learned
    );
    assert_eq!(summary.resumed_from, 0);
    let metrics = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    assert_eq!(metrics.lines().count(), 1 + 1500 / 50);
    assert!(metrics.starts_with(
        "step,train/loss,train/objective,train/penalty,train/violation_rate,train/mean_priority"
    ));
}

#[test]
fn a_resumed_run_ends_with_identical_weights() {
    let (_, data) = small_grid(6, 10, 40);
    let config = small_config(400);
    let straight = tmp("straight");
    train(&data, &config, 5, RunDir::fresh(&straight).unwrap(), |_| {}).unwrap();

    // Kill the run mid-way (a panic from the progress callback stands in for the signal;
    // the CLI test kills a real process), then resume.
    let resumed = tmp("resumed");
    let killed = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        train(&data, &config, 5, RunDir::fresh(&resumed).unwrap(), |p| {
            if p.step == 250 {
                panic!("killed");
            }
        })
    }));
    assert!(killed.is_err());
    let ckpt = SavedCheckpoint::latest(&resumed).unwrap().unwrap();
    assert!(
        ckpt.dir().ends_with("step-00000200"),
        "{}",
        ckpt.dir().display()
    );
    let resume = || RunDir::open(&resumed, Existing::Resume).unwrap();
    // Resuming with other settings or another seed is refused, and changes nothing.
    let before = common::snapshot(&resumed);
    let other = EmbeddingConfig {
        penalty_weight: 2.0,
        ..config.clone()
    };
    let err = train(&data, &other, 5, resume(), |_| {}).unwrap_err();
    assert!(
        matches!(err, MadError::CheckpointMismatch { .. })
            && err.to_string().contains("other settings"),
        "{err}"
    );
    let err = train(&data, &config, 6, resume(), |_| {}).unwrap_err();
    assert!(
        matches!(err, MadError::CheckpointMismatch { .. }) && err.to_string().contains("seed 5"),
        "{err}"
    );
    assert_eq!(
        common::snapshot(&resumed),
        before,
        "a refused resume changed files"
    );

    let summary = train(&data, &config, 5, resume(), |_| {}).unwrap();
    assert_eq!(summary.resumed_from, 200);
    let a = std::fs::read(straight.join("weights.safetensors")).unwrap();
    let b = std::fs::read(resumed.join("weights.safetensors")).unwrap();
    assert_eq!(a, b, "resumed weights differ from the uninterrupted run's");
    assert_eq!(
        std::fs::read_to_string(straight.join("metrics.csv")).unwrap(),
        std::fs::read_to_string(resumed.join("metrics.csv")).unwrap()
    );
    // The JSON-lines copy of the metrics: one line per CSV row, the same after a resume.
    let lines = std::fs::read_to_string(straight.join("metrics.jsonl")).unwrap();
    let csv_rows = std::fs::read_to_string(straight.join("metrics.csv"))
        .unwrap()
        .lines()
        .count()
        - 1;
    assert_eq!(lines.lines().count(), csv_rows);
    assert!(lines.starts_with("{\"step\":"), "{lines}");
    assert_eq!(
        lines,
        std::fs::read_to_string(resumed.join("metrics.jsonl")).unwrap()
    );
    // So is resuming where there is no checkpoint: an empty directory, or one with files
    // but no checkpoint.
    let err = RunDir::open(&tmp("empty"), Existing::Resume).unwrap_err();
    assert!(matches!(err, MadError::NoCheckpoint { .. }), "{err}");
    assert!(err.to_string().contains("holds no checkpoint"), "{err}");
    let no_checkpoint = tmp("no-checkpoint");
    std::fs::write(no_checkpoint.join("notes.txt"), "not a run").unwrap();
    let run = RunDir::open(&no_checkpoint, Existing::Resume).unwrap();
    let err = train(&data, &config, 5, run, |_| {}).unwrap_err();
    assert!(matches!(err, MadError::NoCheckpoint { .. }), "{err}");
    assert!(err.to_string().contains("holds no checkpoint"), "{err}");
}

#[test]
fn anchor_priorities_keep_memory_linear_and_still_learn() {
    let (id, data) = small_grid(6, 20, 50);
    let mut config = small_config(800);
    config.sampler = SamplerConfig::Prioritized {
        alpha: 0.6,
        epsilon: 0.1,
        beta: 1.0,
        memory_budget_mib: 0,
    };
    let out = tmp("anchor");
    let summary = train(&data, &config, 2, RunDir::fresh(&out).unwrap(), |_| {}).unwrap();
    assert!(summary.anchor_priorities);
    let report = evaluate(
        &mut Embedding::load(&out).unwrap(),
        &id,
        &mut Rng::seed_from_u64(0),
    )
    .unwrap();
    assert!(report.learned.spearman > 0.9, "{}", report.learned.spearman);
}

#[test]
fn sampled_pairs_are_valid_and_weights_are_normalized() {
    let (_, data) = small_grid(5, 5, 30);
    for config in [SamplerConfig::paper(), SamplerConfig::Uniform] {
        let index = PairIndex::new(&data, Some(10));
        let mut sampler = PairSampler::new(index, config);
        let mut rng = Rng::seed_from_u64(1);
        let mut batch = PairBatch::default();
        for _ in 0..20 {
            sampler.sample(&mut rng, 64, &mut batch);
            assert_eq!(batch.pairs.len(), 64);
            for p in &batch.pairs {
                assert!(p.trajectory_distance >= 1 && p.trajectory_distance <= 10);
                let k = (0..data.n_trajectories())
                    .find(|&k| data.rows(k).contains(&p.row_i))
                    .unwrap();
                assert!(
                    data.rows(k).contains(&p.row_j),
                    "a pair crosses trajectories"
                );
            }
            let max = batch.weights.iter().copied().fold(0.0f32, f32::max);
            assert!((max - 1.0).abs() < 1e-6 && batch.weights.iter().all(|&w| w > 0.0 && w <= 1.0));
            let violations: Vec<f32> = (0..64).map(|i| (i % 3) as f32 / 2.0).collect();
            sampler.update(&mut batch, &violations);
        }
    }
}

#[test]
fn impossible_settings_are_refused() {
    let (_, data) = small_grid(5, 3, 20);
    let base = small_config(10);
    for (config, want_setting, want_reason) in [
        (
            EmbeddingConfig {
                window: Some(0),
                ..base.clone()
            },
            "window",
            "must be at least 1",
        ),
        (
            EmbeddingConfig {
                schedule: Schedule {
                    log_every: 30,
                    ..base.schedule
                },
                ..base.clone()
            },
            "schedule.checkpoint_every",
            "multiple of log_every",
        ),
        (
            EmbeddingConfig {
                batch_size: 0,
                ..base.clone()
            },
            "batch_size",
            "at least 1",
        ),
        (
            EmbeddingConfig {
                sampler: SamplerConfig::Prioritized {
                    alpha: 0.6,
                    epsilon: 0.0,
                    beta: 1.0,
                    memory_budget_mib: 1,
                },
                ..base.clone()
            },
            "sampler.epsilon",
            "must be > 0",
        ),
    ] {
        let err = train(&data, &config, 0, fresh("bad"), |_| {}).unwrap_err();
        match &err {
            MadError::InvalidSetting { setting, reason } => assert!(
                setting == want_setting && reason.contains(want_reason),
                "{err}"
            ),
            other => panic!("expected an invalid `{want_setting}`, got: {other}"),
        }
    }
    let err = Embedding::load(&tmp("nothing-here").join("model")).unwrap_err();
    assert!(matches!(err, MadError::NoModel { .. }), "{err}");
    assert!(err.to_string().contains("does not exist"), "{err}");
}

#[test]
fn a_stopped_run_ends_with_interrupted_and_resumes_from_its_checkpoint() {
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;
    let (_, data) = small_grid(6, 10, 20);
    let mut config = small_config(200);
    config.schedule.checkpoint_every = Some(50);
    let dir = tmp("stopped");
    let flag = Arc::new(AtomicBool::new(false));
    let stopper = Arc::clone(&flag);
    let run = RunDir::fresh(&dir).unwrap().with_stop(Arc::clone(&flag));
    // Ask for the stop from the progress callback once 100 steps are done.
    let err = train(&data, &config, 0, run, |p| {
        if p.step >= 100 {
            stopper.store(true, Ordering::Relaxed);
        }
    })
    .unwrap_err();
    // The flag is set in the callback of step 100 (a log step); the run saves a
    // checkpoint after that step and stops there, not at the cadence's 50-step marks.
    let stopped = match err {
        MadError::Interrupted { step, .. } => step,
        other => panic!("expected Interrupted, got {other}"),
    };
    assert!((100..200).contains(&stopped), "{stopped}");
    assert!(
        Embedding::load(&dir).is_err(),
        "an interrupted run saves no model"
    );
    let resumed = RunDir::open(&dir, Existing::Resume).unwrap();
    let summary = train(&data, &config, 0, resumed, |_| {}).unwrap();
    assert_eq!(summary.resumed_from, stopped);
    assert!(Embedding::load(&dir).is_ok());
}

#[test]
fn gradient_clipping_and_a_learned_output_scale_train_resume_and_load() {
    let (_, data) = small_grid(6, 10, 40);
    let base = small_config(400);
    let weights = |config: &EmbeddingConfig, name: &str| -> Vec<u8> {
        let out = tmp(name);
        train(&data, config, 4, RunDir::fresh(&out).unwrap(), |_| {}).unwrap();
        std::fs::read(out.join("weights.safetensors")).unwrap()
    };
    let plain = weights(&base, "plain");
    // A norm no step reaches leaves the gradients exactly as they were (the coefficient
    // is 1); a small one changes the steps.
    let loose = EmbeddingConfig {
        max_grad_norm: Some(1e30),
        ..base.clone()
    };
    assert_eq!(plain, weights(&loose, "loose"));
    let tight = EmbeddingConfig {
        max_grad_norm: Some(1e-3),
        ..base.clone()
    };
    assert_ne!(plain, weights(&tight, "tight"));

    // The learned scale moves from 1, is saved in the spec, and the loaded model encodes
    // exactly as the trained one; a run killed mid-way resumes to the same weights and scale.
    let scaled = EmbeddingConfig {
        learned_output_scale: true,
        max_grad_norm: Some(5.0),
        ..base.clone()
    };
    let straight = tmp("scaled-straight");
    let mut trained = train(&data, &scaled, 4, RunDir::fresh(&straight).unwrap(), |_| {})
        .unwrap()
        .embedding;
    let s = trained.spec.output_scale.expect("the scale is saved");
    assert!(s.is_finite() && s != 1.0, "{s}");
    let mut loaded = Embedding::load(&straight).unwrap();
    assert_eq!(loaded.spec, trained.spec);
    let obs = data.observations();
    let codes = loaded.encode(obs).unwrap();
    assert_eq!(trained.encode(obs).unwrap().as_slice(), codes.as_slice());
    // The scale multiplies the network's output: without it the codes are 1/s of them.
    let mut unscaled = loaded.clone();
    unscaled.spec.output_scale = None;
    let raw = unscaled.encode(obs).unwrap();
    assert!(raw
        .as_slice()
        .iter()
        .zip(codes.as_slice())
        .all(|(&r, &c)| (r * s - c).abs() <= 1e-6 * c.abs().max(1.0)));

    let resumed = tmp("scaled-resumed");
    let killed = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        train(&data, &scaled, 4, RunDir::fresh(&resumed).unwrap(), |p| {
            if p.step == 250 {
                panic!("killed");
            }
        })
    }));
    assert!(killed.is_err());
    let ckpt = resumed.join("checkpoints/step-00000200");
    for part in [
        "phi_output_scale.safetensors",
        "phi_output_scale.adam.safetensors",
    ] {
        assert!(ckpt.join(part).exists(), "the checkpoint holds no {part}");
    }
    let run = RunDir::open(&resumed, Existing::Resume).unwrap();
    train(&data, &scaled, 4, run, |_| {}).unwrap();
    assert_eq!(
        std::fs::read(straight.join("weights.safetensors")).unwrap(),
        std::fs::read(resumed.join("weights.safetensors")).unwrap()
    );
    assert_eq!(
        Embedding::load(&resumed).unwrap().spec.output_scale,
        Some(s)
    );

    // Without the options, the run's files are those of before they existed: neither key
    // in config.json nor in embedding.json, and a file without them reads as off.
    let out = tmp("plain-files");
    train(&data, &base, 4, RunDir::fresh(&out).unwrap(), |_| {}).unwrap();
    let config = std::fs::read_to_string(out.join("config.json")).unwrap();
    let spec = std::fs::read_to_string(out.join("embedding.json")).unwrap();
    for key in ["max_grad_norm", "learned_output_scale"] {
        assert!(!config.contains(key), "{config}");
    }
    assert!(!spec.contains("output_scale"), "{spec}");
    assert_eq!(Embedding::load(&out).unwrap().spec.output_scale, None);
    let written: serde_json::Value = serde_json::from_str(&config).unwrap();
    let read: EmbeddingConfig = serde_json::from_value(written["config"].clone()).unwrap();
    assert_eq!(read, base);
    // A resolved config with the options writes them and reads them back.
    let text = serde_json::to_string(&scaled).unwrap();
    assert!(
        text.contains("\"max_grad_norm\":5.0") && text.contains("\"learned_output_scale\":true")
    );
    assert_eq!(
        serde_json::from_str::<EmbeddingConfig>(&text).unwrap(),
        scaled
    );
}

#[test]
fn a_non_positive_gradient_norm_is_refused() {
    let (_, data) = small_grid(5, 3, 20);
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let config = EmbeddingConfig {
            max_grad_norm: Some(bad),
            ..small_config(10)
        };
        let err = train(&data, &config, 0, fresh("bad-clip"), |_| {}).unwrap_err();
        assert!(
            matches!(&err, MadError::InvalidSetting { setting, .. } if setting == "max_grad_norm"),
            "{err}"
        );
    }
}
