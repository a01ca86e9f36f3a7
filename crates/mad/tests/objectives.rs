//! The objectives, heads and encodings beside the paper's, end to end on tiny graphs whose
//! exact distances are known: QRL must recover the shortest-path distance itself (not a
//! scaled copy), also between states no trajectory joins; its runs resume to identical
//! weights; Fourier features travel with the model; bad settings are refused. The MAD
//! authors' 2025 MadDist and TDMadDist: their terms' exact values on hand-made batches,
//! finite-difference gradients, their replay's draws, the target update before the step,
//! exact resume with the learned output scale, the presets, and KeyDoor's directed MAD.

use mad::data::Dataset;
use mad::embedding::eval::evaluate;
use mad::embedding::objective::qrl::QrlConfig;
use mad::embedding::train::train;
use mad::embedding::{Embedding, EmbeddingConfig, Objective, Preset};
use mad::envs::{Env, EnvId, Rng};
use mad::run::{Existing, RunDir, Schedule};
use mad::MadError;
use rand::SeedableRng;
use std::path::PathBuf;

mod common;

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir()
        .join(format!("mad-objective-test-{}", std::process::id()))
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Random-policy data on the map `rows` (written to a file so `grid:PATH` works).
fn grid_data(name: &str, rows: &[&str], episodes: usize, steps: usize) -> (EnvId, Dataset) {
    let path = tmp(&format!("map-{name}")).join("map.txt");
    std::fs::write(&path, rows.join("\n") + "\n").unwrap();
    common::random_walks_on_map(&path, episodes, steps)
}

/// Training with `config` fails before its first step, naming `setting` as the invalid one.
fn assert_refused(data: &Dataset, config: &EmbeddingConfig, run: &str, setting: &str) {
    let err = train(data, config, 0, RunDir::fresh(&tmp(run)).unwrap(), |_| {}).unwrap_err();
    assert!(
        matches!(&err, MadError::InvalidSetting { setting: s, .. } if s == setting),
        "{err}"
    );
}

fn qrl_config(steps: usize) -> EmbeddingConfig {
    EmbeddingConfig {
        hidden: vec![64, 64],
        embedding_dim: 16,
        batch_size: 128,
        objective: Objective::Qrl(QrlConfig::default()),
        optimizer: mad::nn::AdamConfig {
            lr: 1e-3,
            ..EmbeddingConfig::preset(Preset::Paper).optimizer
        },
        schedule: Schedule {
            steps,
            log_every: 50,
            checkpoint_every: Some(500),
            threads: 2,
        },
        ..EmbeddingConfig::preset(Preset::Quick)
    }
}

/// A corridor folded into a snake: 17 cells, true distances up to 16, while cells of
/// neighbouring arms are 2 apart in coordinates.
const SNAKE: [&str; 5] = [".....", "####.", ".....", ".####", "....."];

#[test]
fn qrl_recovers_the_exact_distances_of_a_snake_corridor() {
    // Trajectories of 12 steps: no pair more than 12 apart ever shares one, yet the
    // distances up to 16 must come out right (the one-step constraints chain).
    let (id, data) = grid_data("snake", &SNAKE, 60, 12);
    // λ must climb to ~60 before d̂ ≤ 1 + ε holds on the corridor's edges; a faster
    // multiplier than QRL's 1e-2 gets there in a test's budget.
    let config = EmbeddingConfig {
        objective: Objective::Qrl(QrlConfig {
            multiplier_lr: 0.05,
            ..QrlConfig::default()
        }),
        ..qrl_config(10_000)
    };
    let out = tmp("qrl-snake");
    train(&data, &config, 1, RunDir::fresh(&out).unwrap(), |_| {}).unwrap();
    let report = evaluate(
        &mut Embedding::load(&out).unwrap(),
        &id,
        &mut Rng::seed_from_u64(0),
    )
    .unwrap();
    let q = &report.learned;
    assert!(q.spearman > 0.98, "{q:?}");
    // The distance itself, not a scaled copy: d̂/d within 1 ± 0.1, errors under a step.
    assert!((q.ratio_mean - 1.0).abs() < 0.1, "{q:?}");
    assert!(q.mean_abs_error < 1.0, "{q:?}");
    let far = q.bins.last().unwrap();
    assert!(far.max_true >= 15, "{q:?}");
    assert!(
        (far.mean_pred - far.mean_true).abs() < 0.15 * far.mean_true,
        "the farthest pairs (never in one trajectory) are off: {far:?}"
    );
    // The metrics show the multiplier and no priorities.
    let metrics = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    let last = metrics.lines().last().unwrap();
    let cells: Vec<&str> = last.split(',').collect();
    assert_eq!(cells.len(), 7, "{last}");
    assert!(
        cells[5].is_empty() && cells[6].parse::<f64>().unwrap() > 0.0,
        "{last}"
    );
}

#[test]
fn a_resumed_qrl_run_ends_with_identical_weights() {
    let (_, data) = grid_data("resume", &SNAKE, 10, 20);
    let config = qrl_config(1000);
    let straight = tmp("qrl-straight");
    train(&data, &config, 5, RunDir::fresh(&straight).unwrap(), |_| {}).unwrap();
    let resumed = tmp("qrl-resumed");
    let killed = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        train(&data, &config, 5, RunDir::fresh(&resumed).unwrap(), |p| {
            if p.step == 700 {
                panic!("killed");
            }
        })
    }));
    assert!(killed.is_err());
    let run = RunDir::open(&resumed, Existing::Resume).unwrap();
    let summary = train(&data, &config, 5, run, |_| {}).unwrap();
    assert_eq!(summary.resumed_from, 500);
    assert_eq!(summary.n_pairs, data.n_transitions() as u64);
    let a = std::fs::read(straight.join("weights.safetensors")).unwrap();
    let b = std::fs::read(resumed.join("weights.safetensors")).unwrap();
    assert_eq!(a, b, "resumed weights differ from the uninterrupted run's");
    assert_eq!(
        std::fs::read_to_string(straight.join("metrics.csv")).unwrap(),
        std::fs::read_to_string(resumed.join("metrics.csv")).unwrap()
    );
}

#[test]
fn impossible_qrl_settings_are_refused() {
    let (_, data) = grid_data("bad", &SNAKE, 3, 10);
    for (q, want) in [
        (
            QrlConfig {
                tolerance: 0.0,
                ..QrlConfig::default()
            },
            "objective.tolerance",
        ),
        (
            QrlConfig {
                push_beta: f64::NAN,
                ..QrlConfig::default()
            },
            "objective.push_beta",
        ),
        (
            QrlConfig {
                push_offset: -1.0,
                ..QrlConfig::default()
            },
            "objective.push_offset",
        ),
    ] {
        let config = EmbeddingConfig {
            objective: Objective::Qrl(q),
            ..qrl_config(10)
        };
        assert_refused(&data, &config, "bad", want);
    }
}

#[test]
fn fourier_features_are_saved_so_a_loaded_model_encodes_identically() {
    use mad::embedding::InputEncoding;
    let (_, data) = grid_data("fourier", &SNAKE, 5, 20);
    let config = EmbeddingConfig {
        input_encoding: InputEncoding::Fourier {
            features: 8,
            scale: 0.3,
        },
        ..qrl_config(20)
    };
    let out = tmp("fourier");
    let mut trained = train(&data, &config, 2, RunDir::fresh(&out).unwrap(), |_| {})
        .unwrap()
        .embedding;
    let mut loaded = Embedding::load(&out).unwrap();
    let ff = loaded.spec.input_encoding.clone().expect("features saved");
    assert_eq!((ff.features, ff.frequencies.len()), (8, 16));
    assert_eq!(loaded.spec.network.sizes[0], 16);
    let obs = data.observations();
    assert_eq!(
        trained.encode(obs).unwrap().as_slice(),
        loaded.encode(obs).unwrap().as_slice()
    );
    // Another seed draws other frequencies.
    let other = tmp("fourier-other");
    train(&data, &config, 3, RunDir::fresh(&other).unwrap(), |_| {}).unwrap();
    let b = Embedding::load(&other)
        .unwrap()
        .spec
        .input_encoding
        .unwrap();
    assert_ne!(ff.frequencies, b.frequencies);
}

#[test]
fn impossible_heads_and_encodings_are_refused() {
    use mad::embedding::{Distance, InputEncoding};
    let (_, data) = grid_data("bad-heads", &SNAKE, 3, 10);
    let base = qrl_config(10); // embedding_dim 16
    for (config, want) in [
        (
            EmbeddingConfig {
                distance: Distance::Iqe {
                    component: 5,
                    alpha: 0.5,
                },
                ..base.clone()
            },
            "distance.component",
        ),
        (
            EmbeddingConfig {
                distance: Distance::Iqe {
                    component: 8,
                    alpha: 1.5,
                },
                ..base.clone()
            },
            "distance.alpha",
        ),
        (
            EmbeddingConfig {
                distance: Distance::Mrn { asymmetric_dim: 16 },
                ..base.clone()
            },
            "distance.asymmetric_dim",
        ),
        (
            EmbeddingConfig {
                input_encoding: InputEncoding::Fourier {
                    features: 4,
                    scale: 0.0,
                },
                ..base.clone()
            },
            "input_encoding.scale",
        ),
        (
            EmbeddingConfig {
                window: Some(5),
                ..base.clone()
            },
            "window",
        ),
    ] {
        assert_refused(&data, &config, "bad-head", want);
    }
}

// ---------------------------------------------------------------------------------------
// The TD and contrastive objectives.

use mad::embedding::objective::contrastive::{contrastive_loss, ContrastiveConfig};
use mad::embedding::objective::td::{td_loss, TdConfig};
use mad::embedding::Distance;
use mad::nn::Matrix;
use mad_testkit::gradcheck::{check_loss, random_matrix};

const HEADS: [Distance; 5] = [
    Distance::L1,
    Distance::L2,
    Distance::Iqe {
        component: 3,
        alpha: 0.3,
    },
    Distance::Mrn { asymmetric_dim: 1 },
    Distance::Simple { alpha: 0.9 },
];

/// Targets for `n` pairs: trajectory distances 1..=4 and every third pair random (+∞).
fn mixed_targets(n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| {
            if i % 3 == 2 {
                f64::INFINITY
            } else {
                (1 + i % 4) as f64
            }
        })
        .collect()
}

#[test]
fn td_loss_gradients_match_finite_differences() {
    let mut rng = Rng::seed_from_u64(21);
    // A small offset and a sharp push keep the push's sigmoid away from saturation.
    let config = TdConfig {
        push_offset: 3.0,
        push_beta: 0.7,
        bound_weight: 2.0,
        ..TdConfig::default()
    };
    for n in [3usize, 7] {
        let mut phi = random_matrix(2 * n, 3, &mut rng);
        phi.as_mut_slice().iter_mut().for_each(|v| *v *= 2.0);
        let bootstrap = random_matrix(2 * n, 3, &mut rng);
        let target = mixed_targets(n);
        for distance in HEADS {
            for boot in [None, Some(&bootstrap)] {
                let mut dist = vec![0.0; n];
                let mut g = Matrix::zeros(0, 0);
                let v = td_loss(&phi, boot, &target, distance, &config, &mut dist, &mut g);
                assert!(
                    v.fit > 0.0 && v.push > 0.0 && v.violations > 0,
                    "{distance:?} n {n}: a term is idle: {v:?}"
                );
                if boot.is_some() {
                    // The bootstrap must bound the random pairs too.
                    let without =
                        td_loss(&phi, None, &target, distance, &config, &mut dist, &mut g);
                    assert!(v.bound != without.bound, "{v:?} {without:?}");
                }
                check_loss(&format!("td {distance:?} n {n}"), &phi, |x, g| {
                    let mut dist = vec![0.0; n];
                    td_loss(x, boot, &target, distance, &config, &mut dist, g).loss
                });
            }
        }
    }
}

#[test]
fn contrastive_loss_gradients_match_finite_differences() {
    let mut rng = Rng::seed_from_u64(22);
    let config = ContrastiveConfig {
        push_offset: 4.0,
        upper_weight: 10.0,
        push_weight: 1.0,
        ..ContrastiveConfig::default()
    };
    // Whether each head saw a trajectory pair over its bound in some batch (IQE, being
    // asymmetric, is often 0 on a random pair of small codes).
    let mut bounded = [false; HEADS.len()];
    for n in [3usize, 7] {
        // Spread out, so that the heads see trajectory pairs over their bound.
        let mut phi = random_matrix(2 * n, 3, &mut rng);
        phi.as_mut_slice().iter_mut().for_each(|v| *v *= 4.0);
        let target = mixed_targets(n);
        for (h, distance) in HEADS.into_iter().enumerate() {
            let mut dist = vec![0.0; n];
            let mut g = Matrix::zeros(0, 0);
            let v = contrastive_loss(&phi, &target, distance, &config, &mut dist, &mut g);
            assert!(
                v.push > 0.0 && v.fit > 0.0,
                "{distance:?} n {n}: a term is idle: {v:?}"
            );
            bounded[h] |= v.upper > 0.0;
            check_loss(&format!("contrastive {distance:?} n {n}"), &phi, |x, g| {
                let mut dist = vec![0.0; n];
                contrastive_loss(x, &target, distance, &config, &mut dist, g).loss
            });
        }
    }
    assert_eq!(
        bounded,
        [true; HEADS.len()],
        "a head never exceeded a bound"
    );
}

fn small_config(objective: Objective, steps: usize) -> EmbeddingConfig {
    EmbeddingConfig {
        objective,
        ..qrl_config(steps)
    }
}

/// Train on the snake corridor's 12-step random walks and compare with BFS distances.
fn snake_quality(
    name: &str,
    objective: Objective,
    steps: usize,
) -> mad::embedding::eval::DistanceQuality {
    let (id, data) = grid_data(name, &SNAKE, 60, 12);
    let out = tmp(name);
    train(
        &data,
        &small_config(objective, steps),
        1,
        RunDir::fresh(&out).unwrap(),
        |_| {},
    )
    .unwrap();
    let report = evaluate(
        &mut Embedding::load(&out).unwrap(),
        &id,
        &mut Rng::seed_from_u64(0),
    )
    .unwrap();
    report.learned
}

#[test]
fn td_recovers_the_exact_distances_of_a_snake_corridor() {
    // No trajectory is longer than 12 steps, yet distances up to 16 must come out: the
    // Bellman bounds chain them through the target network, the push lifts them.
    let q = snake_quality(
        "td-snake",
        // The push's offset just above the corridor's diameter (16), as QRL's 15 is chosen
        // for its envs: the default 100 pushes at full slope everywhere here, and the
        // fixed-weight bounds then leave d̂/d ≈ 1.13.
        Objective::Td(TdConfig {
            push_offset: 20.0,
            ..TdConfig::default()
        }),
        6_000,
    );
    eprintln!("td snake: {q:?}");
    assert!(q.spearman > 0.98, "{q:?}");
    assert!((q.ratio_mean - 1.0).abs() < 0.1, "{q:?}");
    let far = q.bins.last().unwrap();
    assert!(far.max_true >= 15, "{q:?}");
    assert!(
        (far.mean_pred - far.mean_true).abs() < 0.15 * far.mean_true,
        "the farthest pairs (never in one trajectory) are off: {far:?}"
    );
}

#[test]
fn contrastive_recovers_the_order_and_scale_of_a_snake_corridor() {
    let q = snake_quality(
        "contrastive-snake",
        Objective::Contrastive(ContrastiveConfig::default()),
        6_000,
    );
    eprintln!("contrastive snake: {q:?}");
    assert!(q.spearman > 0.98, "{q:?}");
    assert!((q.ratio_mean - 1.0).abs() < 0.1, "{q:?}");
    let far = q.bins.last().unwrap();
    assert!(
        (far.mean_pred - far.mean_true).abs() < 0.15 * far.mean_true,
        "the farthest pairs (never in one trajectory) are off: {far:?}"
    );
}

#[test]
fn a_resumed_td_run_ends_with_identical_weights() {
    // The target network lags φ, so a resume that restored φ but re-copied φ̄ from it
    // would end elsewhere.
    let (_, data) = grid_data("td-resume", &SNAKE, 10, 20);
    let config = small_config(Objective::Td(TdConfig::default()), 1000);
    let straight = tmp("td-straight");
    train(&data, &config, 5, RunDir::fresh(&straight).unwrap(), |_| {}).unwrap();
    let resumed = tmp("td-resumed");
    let killed = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        train(&data, &config, 5, RunDir::fresh(&resumed).unwrap(), |p| {
            if p.step == 700 {
                panic!("killed");
            }
        })
    }));
    assert!(killed.is_err());
    assert!(
        resumed
            .join("checkpoints/step-00000500/phi_target.safetensors")
            .exists(),
        "the checkpoint holds no target network"
    );
    let run = RunDir::open(&resumed, Existing::Resume).unwrap();
    let summary = train(&data, &config, 5, run, |_| {}).unwrap();
    assert_eq!(summary.resumed_from, 500);
    let a = std::fs::read(straight.join("weights.safetensors")).unwrap();
    let b = std::fs::read(resumed.join("weights.safetensors")).unwrap();
    assert_eq!(a, b, "resumed weights differ from the uninterrupted run's");
    assert_eq!(
        std::fs::read_to_string(straight.join("metrics.csv")).unwrap(),
        std::fs::read_to_string(resumed.join("metrics.csv")).unwrap()
    );
}

#[test]
fn impossible_td_and_contrastive_settings_are_refused() {
    let (_, data) = grid_data("bad-td", &SNAKE, 3, 10);
    let td = TdConfig::default();
    let c = ContrastiveConfig::default();
    for (objective, want) in [
        (Objective::Td(TdConfig { tau: 0.0, ..td }), "objective.tau"),
        (Objective::Td(TdConfig { tau: 1.5, ..td }), "objective.tau"),
        (
            Objective::Td(TdConfig {
                tau: f64::NAN,
                ..td
            }),
            "objective.tau",
        ),
        (
            Objective::Td(TdConfig {
                fit_weight: -1.0,
                ..td
            }),
            "objective.fit_weight",
        ),
        (
            Objective::Td(TdConfig {
                bound_weight: 0.0,
                ..td
            }),
            "objective.bound_weight",
        ),
        (
            Objective::Td(TdConfig {
                push_weight: f64::NAN,
                ..td
            }),
            "objective.push_weight",
        ),
        (
            Objective::Td(TdConfig {
                random_fraction: 1.5,
                ..td
            }),
            "objective.random_fraction",
        ),
        (
            Objective::Contrastive(ContrastiveConfig {
                upper_weight: -2.0,
                ..c
            }),
            "objective.upper_weight",
        ),
        (
            Objective::Contrastive(ContrastiveConfig {
                push_weight: f64::INFINITY,
                ..c
            }),
            "objective.push_weight",
        ),
        (
            Objective::Contrastive(ContrastiveConfig {
                random_fraction: f64::NAN,
                ..c
            }),
            "objective.random_fraction",
        ),
    ] {
        let config = small_config(objective, 10);
        assert_refused(&data, &config, "bad-td-run", want);
    }
}

#[test]
fn td_and_contrastive_configs_read_from_json_by_kind() {
    let td: Objective = serde_json::from_str(r#"{"kind": "td", "bootstrap": true, "tau": 0.01, "fit_weight": 1, "bound_weight": 10, "push_weight": 1, "push_offset": 100, "push_beta": 0.1, "random_fraction": 0.5}"#).unwrap();
    assert_eq!(
        td,
        Objective::Td(TdConfig {
            tau: 0.01,
            ..TdConfig::default()
        })
    );
    let c: Objective = serde_json::from_str(r#"{"kind": "contrastive", "upper_weight": 100, "fit_weight": 0.1, "push_weight": 0.2, "push_offset": 100, "random_fraction": 0.5}"#).unwrap();
    assert_eq!(c, Objective::Contrastive(ContrastiveConfig::default()));
    assert_eq!(Objective::Td(TdConfig::bounds_push()).name(), "bounds+push");
}

// ---------------------------------------------------------------------------------------
// The MAD authors' 2025 MadDist and TDMadDist (`objective/maddist.rs`, `td_maddist.rs`).

use mad::embedding::objective::maddist::{maddist_loss, MadDistConfig, TrajectoryDraws};
use mad::embedding::objective::td_maddist::{td_maddist_loss, TdMadDistConfig};
use mad::embedding::objective::{Batch, PairKind};
use mad::embedding::InputNormalization;

/// Codes of two coordinates, one pair per `(from, to)`, laid out `[from; to]`.
fn codes(pairs: &[([f64; 2], [f64; 2])]) -> Matrix<f64> {
    let n = pairs.len();
    let mut m = Matrix::zeros(2 * n, 2);
    for (i, (from, to)) in pairs.iter().enumerate() {
        m.row_mut(i).copy_from_slice(from);
        m.row_mut(n + i).copy_from_slice(to);
    }
    m
}

#[test]
fn maddist_loss_has_the_authors_terms_on_a_hand_made_batch() {
    use PairKind::{Constraint, Random, Trajectory};
    // d_simple with α = 0.9 on two coordinates: 0.9 max + 0.05 Σ of relu(from − to).
    let phi = codes(&[
        ([3.0, 0.0], [0.0, 0.0]), // fit, d = 2: d̂ = 2.85 (over its bound)
        ([0.0, 1.0], [0.0, 0.0]), // fit, d = 1: d̂ = 0.95
        ([2.0, 2.0], [0.0, 0.0]), // push: d̂ = 2
        ([0.0, 0.0], [5.0, 5.0]), // push: d̂ = 0 (moving up is free)
        ([4.0, 0.0], [0.0, 0.0]), // bound, d = 1: d̂ = 3.8, 2.8 over
        ([1.0, 0.0], [0.0, 0.0]), // bound, d = 3: d̂ = 0.95, under
    ]);
    let target = [2.0, 1.0, f64::INFINITY, f64::INFINITY, 1.0, 3.0];
    let kind = [
        Trajectory, Trajectory, Random, Random, Constraint, Constraint,
    ];
    let config = MadDistConfig {
        fit_batch: 2,
        push_batch: 2,
        constraint_batch: 2,
        push_scale: 10.0,
        ..MadDistConfig::default()
    };
    let (mut dist, mut grad) = (vec![0.0; 6], Matrix::zeros(0, 0));
    let simple = Distance::simple_default();
    let v = maddist_loss(&phi, &target, &kind, simple, &config, &mut dist, &mut grad);
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * b.abs().max(1.0);
    for (got, want) in dist.iter().zip([2.85, 0.95, 2.0, 0.0, 3.8, 0.95]) {
        assert!(close(*got, want), "{dist:?}");
    }
    let eps = 1e-8;
    let ratio = |dh: f64, d: f64| (dh + eps) / (d + eps) - 1.0;
    // 0.1 · mean of the squared ratio errors; 1.0 · mean relu(1 − d̂/10)²; 0.001 · Σ relu(d̂ − d)².
    let fit = 0.1 / 2.0 * (ratio(2.85, 2.0).powi(2) + ratio(0.95, 1.0).powi(2));
    let push = 1.0 / 2.0 * (0.8f64.powi(2) + 1.0);
    assert!(close(v.fit, fit), "{v:?} {fit}");
    assert!(close(v.push, push), "{v:?} {push}");
    assert!(
        close(v.excess, 2.8 * 2.8) && close(v.constraint, 0.001 * 2.8 * 2.8),
        "{v:?}"
    );
    assert!(close(v.loss, fit + push + 0.001 * 2.8 * 2.8), "{v:?}");
    assert_eq!(v.violations, 2);
    // The bound is a sum: twice the pairs, twice the term (the fit and push are means
    // over their configured sub-batches, so they halve).
    let doubled = MadDistConfig {
        fit_batch: 4,
        push_batch: 4,
        ..config
    };
    let w = maddist_loss(&phi, &target, &kind, simple, &doubled, &mut dist, &mut grad);
    assert!(
        close(w.fit, fit / 2.0) && close(w.push, push / 2.0) && close(w.constraint, v.constraint)
    );

    // Their push is exactly 0, with no gradient, when every push pair has d̂ = 0.
    let collapsed = codes(&[
        ([3.0, 0.0], [0.0, 0.0]),
        ([0.0, 0.0], [1.0, 1.0]),
        ([1.0, 1.0], [1.0, 1.0]),
    ]);
    let (target, kind) = (
        [2.0, f64::INFINITY, f64::INFINITY],
        [Trajectory, Random, Random],
    );
    let mut dist = vec![0.0; 3];
    let v = maddist_loss(
        &collapsed, &target, &kind, simple, &config, &mut dist, &mut grad,
    );
    assert_eq!(v.push, 0.0);
    assert!(v.fit > 0.0);
    assert!(grad.as_slice()[2..6]
        .iter()
        .chain(&grad.as_slice()[8..])
        .all(|&g| g == 0.0));
}

#[test]
fn td_maddist_loss_has_the_authors_terms_on_a_hand_made_batch() {
    use PairKind::{Constraint, Random, Trajectory};
    let phi = codes(&[
        ([3.0, 0.0], [0.0, 0.0]), // triplet, k = 2: d̂ = 2.85
        ([1.0, 0.0], [0.0, 0.0]), // triplet, k = 1: d̂ = 0.95
        ([3.0, 0.0], [0.0, 2.0]), // random goal of the first s: d̂ = 2.85
        ([1.0, 0.0], [1.0, 0.0]), // random goal of the second s: d̂ = 0
        ([4.0, 0.0], [0.0, 0.0]), // bound, d = 1: d̂ = 3.8
    ]);
    // φ̄(s′) and φ̄(goal) for the first four pairs only.
    let bootstrap = codes(&[
        ([2.0, 0.0], [0.0, 0.0]), // d̄ = 1.9: y = min(2.9, 2) = 2
        ([0.0, 0.0], [0.0, 0.0]), // d̄ = 0: y = min(1, 1) = 1 (g is s′)
        ([2.0, 0.0], [0.0, 2.0]), // d̄ = 1.9: y_r = 2.9, not capped
        ([0.0, 0.0], [1.0, 0.0]), // d̄ = 0: y_r = 1
    ]);
    let target = [2.0, 1.0, f64::INFINITY, f64::INFINITY, 1.0];
    let kind = [Trajectory, Trajectory, Random, Random, Constraint];
    let config = TdMadDistConfig {
        batch: 2,
        constraint_batch: 1,
        ..TdMadDistConfig::default()
    };
    let (mut dist, mut grad) = (vec![0.0; 5], Matrix::zeros(0, 0));
    let simple = Distance::simple_default();
    let v = td_maddist_loss(
        &phi, &bootstrap, &target, &kind, simple, &config, &mut dist, &mut grad,
    );
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * b.abs().max(1.0);
    let eps = 1e-4;
    let r = |dh: f64, y: f64| (dh / (y + eps) - 1.0).powi(2);
    // mean over B = 2 of the triplets; their effective weight 2 on the random goals' mean.
    let trajectory = (r(2.85, 2.0) + r(0.95, 1.0)) / 2.0;
    let random = 2.0 * (r(2.85, 2.9) + r(0.0, 1.0)) / 2.0;
    assert!(close(v.trajectory, trajectory), "{v:?} {trajectory}");
    assert!(close(v.random, random), "{v:?} {random}");
    assert!(close(v.constraint, 0.001 * 2.8 * 2.8), "{v:?}");
    assert!(
        close(v.loss, trajectory + random + 0.001 * 2.8 * 2.8),
        "{v:?}"
    );
    // Over its bound: the first triplet (2.85 > 2) and the bound pair.
    assert_eq!(v.violations, 2);
    // The random-goal weight is a setting: 1 is their written weight without the double count.
    let once = TdMadDistConfig {
        random_weight: 1.0,
        ..config
    };
    let w = td_maddist_loss(
        &phi, &bootstrap, &target, &kind, simple, &once, &mut dist, &mut grad,
    );
    assert!(close(w.random, random / 2.0) && close(w.trajectory, trajectory));
}

#[test]
fn maddist_and_td_maddist_gradients_match_finite_differences() {
    use PairKind::{Constraint, Random, Trajectory};
    let mut rng = Rng::seed_from_u64(23);
    let kinds = [
        Trajectory, Random, Constraint, Trajectory, Random, Constraint, Trajectory,
    ];
    let n = kinds.len();
    let target: Vec<f64> = kinds
        .iter()
        .enumerate()
        .map(|(i, k)| match k {
            Random => f64::INFINITY,
            _ => (1 + i % 3) as f64,
        })
        .collect();
    // A push scale inside the codes' range, so the push's hinge is live; codes spread out
    // so that pairs exceed their bounds.
    let maddist = MadDistConfig {
        fit_batch: 3,
        push_batch: 2,
        constraint_batch: 2,
        push_scale: 30.0,
        ..MadDistConfig::default()
    };
    let td = TdMadDistConfig {
        batch: 3,
        constraint_batch: 2,
        constraint_weight: 0.5,
        ..TdMadDistConfig::default()
    };
    for distance in HEADS {
        let mut phi = random_matrix(2 * n, 3, &mut rng);
        phi.as_mut_slice().iter_mut().for_each(|v| *v *= 3.0);
        let mut dist = vec![0.0; n];
        let mut g = Matrix::zeros(0, 0);
        let v = maddist_loss(&phi, &target, &kinds, distance, &maddist, &mut dist, &mut g);
        assert!(
            v.fit > 0.0 && v.push > 0.0,
            "{distance:?}: a term is idle: {v:?}"
        );
        check_loss(&format!("maddist {distance:?}"), &phi, |x, g| {
            let mut dist = vec![0.0; n];
            maddist_loss(x, &target, &kinds, distance, &maddist, &mut dist, g).loss
        });
        // Bootstrap rows for the first six pairs (the trajectory and random ones among them).
        let bootstrap = random_matrix(12, 3, &mut rng);
        let kinds = &kinds[..6];
        let target = &target[..6];
        let phi = Matrix::from_vec(12, 3, {
            let mut rows = phi.as_slice()[..6 * 3].to_vec();
            rows.extend_from_slice(&phi.as_slice()[n * 3..(n + 6) * 3]);
            rows
        });
        let mut dist = vec![0.0; 6];
        let v = td_maddist_loss(
            &phi, &bootstrap, target, kinds, distance, &td, &mut dist, &mut g,
        );
        assert!(
            v.trajectory > 0.0 && v.random > 0.0,
            "{distance:?}: a term is idle: {v:?}"
        );
        check_loss(&format!("td_maddist {distance:?}"), &phi, |x, g| {
            let mut dist = vec![0.0; 6];
            td_maddist_loss(x, &bootstrap, target, kinds, distance, &td, &mut dist, g).loss
        });
    }
}

/// `data`'s first trajectory cut to `short` transitions and its second to `long`.
fn two_trajectories(data: &Dataset, short: usize, long: usize) -> Dataset {
    use mad::data::{Actions, Trajectory};
    let mut out = Dataset::new(data.meta.clone());
    for (k, len) in [(0, short), (1, long)] {
        let t = data.trajectory(k);
        assert!(t.len() >= len);
        out.push(&Trajectory {
            obs_dim: t.obs_dim,
            observations: t.observations[..(len + 1) * t.obs_dim].to_vec(),
            actions: Actions::Discrete(vec![0; len]),
            rewards: vec![0.0; len],
            terminated: false,
            truncated: true,
        })
        .unwrap();
    }
    out
}

#[test]
fn the_authors_draws_pick_a_trajectory_uniformly_then_a_start_then_an_offset() {
    let (_, walks) = grid_data("draws", &SNAKE, 2, 40);
    let data = two_trajectories(&walks, 3, 40);
    let draws = TrajectoryDraws::new(&data).unwrap();
    let mut rng = Rng::seed_from_u64(9);
    let (mut in_short, mut offsets) = (0usize, [0usize; 6]);
    let n = 20_000;
    for _ in 0..n {
        let p = draws.pair(&mut rng, 5);
        let k = (0..2).find(|&k| data.rows(k).contains(&p.row_i)).unwrap();
        assert!(
            data.rows(k).contains(&p.row_j),
            "a pair crosses trajectories"
        );
        assert_eq!(p.row_j - p.row_i, p.trajectory_distance);
        assert!((1..=5).contains(&p.trajectory_distance));
        in_short += usize::from(k == 0);
        if k == 1 {
            offsets[p.trajectory_distance] += 1;
        }
        let s = draws.state(&mut rng);
        assert!(s < data.n_rows());
    }
    // Uniform over trajectories, not over pairs: the 3-step trajectory (6 pairs of the
    // 200-odd) gets half of the draws.
    let share = in_short as f64 / n as f64;
    assert!((share - 0.5).abs() < 0.02, "{share}");
    // In the long one (41 states), a start i uniform in 0..=39, then k uniform in
    // 1..=min(5, 40 − i): late starts get short offsets, so P(k = 1) ≈ 0.232 > P(k = 5) = 0.18.
    let long = n - in_short;
    for (k, &count) in offsets.iter().enumerate().skip(1) {
        let want = (0..40usize)
            .filter(|i| 40 - i >= k)
            .map(|i| 1.0 / (5.min(40 - i)) as f64)
            .sum::<f64>()
            / 40.0;
        let f = count as f64 / long as f64;
        assert!((f - want).abs() < 0.015, "offset {k}: {f}, expected {want}");
    }

    // A MadDist batch is its three sub-batches in order; a TDMadDist batch shares each
    // triplet's start with its random goal and bootstraps through the successor.
    use mad::embedding::objective::ObjectiveRun;
    let m = MadDistConfig {
        fit_batch: 5,
        push_batch: 3,
        constraint_batch: 4,
        ..MadDistConfig::default()
    };
    let mut run =
        mad::embedding::objective::maddist::MadDistRun::new(&data, Distance::L1, m).unwrap();
    let mut batch = Batch::default();
    run.sample(&mut rng, 12, &mut batch);
    let kinds: Vec<PairKind> = [PairKind::Trajectory; 5]
        .into_iter()
        .chain([PairKind::Random; 3])
        .chain([PairKind::Constraint; 4])
        .collect();
    assert_eq!(batch.kind, kinds);
    assert!(batch.bootstrap_from.is_empty());
    assert!(batch.target[5..8].iter().all(|t| t.is_infinite()));
    assert!(batch.target[8..].iter().all(|&t| (1.0..=6.0).contains(&t)));
    let t = TdMadDistConfig {
        batch: 4,
        constraint_batch: 3,
        ..TdMadDistConfig::default()
    };
    let mut run =
        mad::embedding::objective::td_maddist::TdMadDistRun::new(&data, Distance::L1, t).unwrap();
    assert_eq!(run.target_network().map(|t| t.tau), Some(0.05));
    run.sample(&mut rng, 11, &mut batch);
    assert_eq!(batch.len(), 11);
    assert_eq!(batch.bootstrap_from.len(), 8);
    for i in 0..4 {
        assert_eq!(
            batch.from[4 + i],
            batch.from[i],
            "a random goal has its own start"
        );
        for j in [i, 4 + i] {
            assert_eq!(batch.bootstrap_from[j], batch.from[j] + 1);
            assert_eq!(batch.bootstrap_to[j], batch.to[j]);
        }
        assert!(batch.target[i] <= 50.0 && batch.target[4 + i].is_infinite());
    }
    assert_eq!(&batch.kind[8..], &[PairKind::Constraint; 3]);
}

/// The authors' network at a test's size (three hidden layers of 64, 32-wide codes) with
/// their head, optimizer settings but a faster learning rate, clipping and output scale,
/// trained by `objective` for `steps`.
fn authors_config(objective: Objective, steps: usize) -> EmbeddingConfig {
    let preset = match objective {
        Objective::TdMadDist(_) => Preset::TdMadDist,
        _ => Preset::MadDist,
    };
    let base = EmbeddingConfig::preset(preset);
    EmbeddingConfig {
        hidden: vec![64, 64, 32],
        embedding_dim: 32,
        batch_size: objective.pairs_per_step().unwrap(),
        objective,
        optimizer: mad::nn::AdamConfig {
            lr: 1e-3,
            ..base.optimizer
        },
        schedule: Schedule {
            steps,
            log_every: 50,
            checkpoint_every: Some(500),
            threads: 2,
        },
        ..base
    }
}

fn small_maddist() -> Objective {
    Objective::MadDist(MadDistConfig {
        fit_batch: 64,
        push_batch: 64,
        constraint_batch: 128,
        ..MadDistConfig::default()
    })
}

fn small_td_maddist() -> Objective {
    Objective::TdMadDist(TdMadDistConfig {
        batch: 64,
        constraint_batch: 128,
        ..TdMadDistConfig::default()
    })
}

#[test]
fn the_maddist_presets_are_the_authors_settings_and_round_trip() {
    for (preset, steps) in [(Preset::MadDist, 200_000), (Preset::TdMadDist, 20_000)] {
        let c = EmbeddingConfig::preset(preset);
        c.validate().unwrap();
        assert_eq!(c.network(2).sizes, vec![2, 512, 512, 256, 128, 512]);
        assert_eq!(c.distance, Distance::Simple { alpha: 0.9 });
        assert_eq!((c.init, c.bias), (mad::nn::Init::LecunNormal, true));
        assert_eq!(c.input_normalization, InputNormalization::Standardize);
        assert_eq!(
            (c.optimizer.lr, c.optimizer.eps, c.optimizer.weight_decay),
            (1e-4, 1e-10, 0.0)
        );
        assert_eq!((c.max_grad_norm, c.learned_output_scale), (Some(5.0), true));
        assert_eq!((c.schedule.steps, c.batch_size), (steps, 1536));
        let text = serde_json::to_string(&c).unwrap();
        assert_eq!(serde_json::from_str::<EmbeddingConfig>(&text).unwrap(), c);
        assert_eq!(preset.to_string().parse::<Preset>().unwrap(), preset);
    }
    assert_eq!("maddist".parse::<Preset>().unwrap(), Preset::MadDist);
    assert_eq!("td-maddist".parse::<Preset>().unwrap(), Preset::TdMadDist);
    // `{"kind": ...}` alone is the authors' objective.
    let m: Objective = serde_json::from_str(r#"{"kind": "maddist"}"#).unwrap();
    assert_eq!(m, Objective::MadDist(MadDistConfig::default()));
    let t: Objective = serde_json::from_str(r#"{"kind": "td_maddist", "tau": 0.1}"#).unwrap();
    assert_eq!(
        t,
        Objective::TdMadDist(TdMadDistConfig {
            tau: 0.1,
            ..TdMadDistConfig::default()
        })
    );
    assert_eq!((m.name(), t.name()), ("maddist", "td-maddist"));
    let head: Distance = serde_json::from_str(r#"{"kind": "simple"}"#).unwrap();
    assert_eq!(head, Distance::Simple { alpha: 0.9 });
}

#[test]
fn impossible_maddist_settings_are_refused() {
    let (_, data) = grid_data("bad-maddist", &SNAKE, 3, 10);
    let m = MadDistConfig::default();
    let t = TdMadDistConfig::default();
    let base = authors_config(small_maddist(), 10);
    for (config, want) in [
        (
            EmbeddingConfig {
                reduction: mad::embedding::loss::Reduction::Mean,
                ..base.clone()
            },
            "reduction",
        ),
        (
            EmbeddingConfig {
                batch_size: 100,
                ..base.clone()
            },
            "batch_size",
        ),
        (
            authors_config(Objective::MadDist(MadDistConfig { fit_window: 0, ..m }), 10),
            "objective.fit_window",
        ),
        (
            authors_config(
                Objective::MadDist(MadDistConfig {
                    push_scale: 0.0,
                    ..m
                }),
                10,
            ),
            "objective.push_scale",
        ),
        (
            authors_config(
                Objective::MadDist(MadDistConfig {
                    constraint_weight: -1.0,
                    ..m
                }),
                10,
            ),
            "objective.constraint_weight",
        ),
        (
            authors_config(Objective::MadDist(MadDistConfig { push_batch: 0, ..m }), 10),
            "objective.push_batch",
        ),
        (
            authors_config(Objective::TdMadDist(TdMadDistConfig { tau: 0.0, ..t }), 10),
            "objective.tau",
        ),
        (
            authors_config(
                Objective::TdMadDist(TdMadDistConfig {
                    random_weight: f64::NAN,
                    ..t
                }),
                10,
            ),
            "objective.random_weight",
        ),
        (
            authors_config(Objective::TdMadDist(TdMadDistConfig { window: 0, ..t }), 10),
            "objective.window",
        ),
        (
            EmbeddingConfig {
                distance: Distance::Simple { alpha: 1.5 },
                ..base.clone()
            },
            "distance.alpha",
        ),
    ] {
        assert_refused(&data, &config, "bad-maddist-run", want);
    }
}

#[test]
fn td_maddist_moves_its_target_before_the_step_and_resumes_exactly() {
    // With τ = 1 the target after step N is φ as it was before step N's update: the
    // weights of the same run stopped after N − 1 steps (mad's TD would hold φ after N).
    let (_, data) = grid_data("td-maddist", &SNAKE, 10, 20);
    let hard = Objective::TdMadDist(TdMadDistConfig {
        batch: 16,
        constraint_batch: 32,
        tau: 1.0,
        ..TdMadDistConfig::default()
    });
    // 110 steps with a checkpoint after step 100 (none is written at a run's end).
    let mut config = authors_config(hard, 110);
    config.schedule.log_every = 10;
    config.schedule.checkpoint_every = Some(100);
    config.learned_output_scale = false;
    let full = tmp("td-maddist-100");
    train(&data, &config, 2, RunDir::fresh(&full).unwrap(), |_| {}).unwrap();
    let short = tmp("td-maddist-99");
    let mut shorter = config.clone();
    shorter.schedule.steps = 99;
    shorter.schedule.log_every = 1;
    shorter.schedule.checkpoint_every = None;
    train(&data, &shorter, 2, RunDir::fresh(&short).unwrap(), |_| {}).unwrap();
    let target =
        std::fs::read(full.join("checkpoints/step-00000100/phi_target.safetensors")).unwrap();
    assert_eq!(
        target,
        std::fs::read(short.join("weights.safetensors")).unwrap()
    );
    assert_ne!(
        target,
        std::fs::read(full.join("weights.safetensors")).unwrap()
    );

    // With the learned scale, its target copy and both optimizers, a killed run resumes to
    // the weights of an uninterrupted one.
    let config = authors_config(small_td_maddist(), 600);
    let straight = tmp("td-maddist-straight");
    train(&data, &config, 5, RunDir::fresh(&straight).unwrap(), |_| {}).unwrap();
    let resumed = tmp("td-maddist-resumed");
    let killed = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        train(&data, &config, 5, RunDir::fresh(&resumed).unwrap(), |p| {
            if p.step == 550 {
                panic!("killed");
            }
        })
    }));
    assert!(killed.is_err());
    assert!(resumed
        .join("checkpoints/step-00000500/phi_target_output_scale.safetensors")
        .exists());
    let run = RunDir::open(&resumed, Existing::Resume).unwrap();
    train(&data, &config, 5, run, |_| {}).unwrap();
    for file in ["weights.safetensors", "metrics.csv", "embedding.json"] {
        assert_eq!(
            std::fs::read(straight.join(file)).unwrap(),
            std::fs::read(resumed.join(file)).unwrap(),
            "{file} differs after a resume"
        );
    }
}

#[test]
fn maddist_and_td_maddist_learn_keydoors_directed_mad() {
    use mad::data::collect::{collect, CollectConfig};
    use mad::embedding::eval::{evaluate_against, Reference};
    use mad::policy::RandomPolicy;
    // 30 random-policy episodes of 40 steps (`mad collect --env KeyDoor-v0 --episodes 30
    // --max-steps 40 --seed 0`), the authors' d_simple head and learning rate on a network
    // of three hidden layers of 64, 3000 steps of 64 + 64 + 128 pairs.
    let id = EnvId::KeyDoorV0;
    let mut env = id.make().unwrap();
    let mut policy = RandomPolicy::new(env.spec().action_space.clone());
    let collect_config = CollectConfig {
        n_episodes: 30,
        max_steps: Some(40),
        seed: 0,
    };
    let data = collect(&mut env, &id.name(), &mut policy, collect_config, |_, _| {}).unwrap();
    let reference = Reference::for_env(
        &id,
        Some(&data),
        Default::default(),
        &mut Rng::seed_from_u64(0),
    )
    .unwrap();
    // Measured (seeds 0–4): MadDist Spearman 0.910–0.953, mean d̂/d 1.02–1.06; TDMadDist
    // 0.918–0.933, 1.14–1.17. Untrained: 0.739, 0.47. (Manhattan distance: 0.917.)
    for (name, objective) in [
        ("maddist", small_maddist()),
        ("td-maddist", small_td_maddist()),
    ] {
        let config = EmbeddingConfig {
            optimizer: mad::nn::AdamConfig {
                lr: 1e-4,
                ..EmbeddingConfig::preset(Preset::MadDist).optimizer
            },
            ..authors_config(objective, 3000)
        };
        let out = tmp(&format!("keydoor-{name}"));
        train(&data, &config, 0, RunDir::fresh(&out).unwrap(), |_| {}).unwrap();
        let mut phi = Embedding::load(&out).unwrap();
        let report = evaluate_against(&mut phi, &reference, &mut Rng::seed_from_u64(0)).unwrap();
        let q = &report.learned;
        eprintln!(
            "{name} on KeyDoor-v0: Spearman {:.3}, mean d̂/d {:.3}",
            q.spearman, q.ratio_mean
        );
        assert!(
            report.directed,
            "a quasimetric head on KeyDoor is compared with the directed MAD"
        );
        assert!(q.spearman > 0.88, "{name}: {q:?}");
        assert!(q.ratio_mean > 0.9 && q.ratio_mean < 1.3, "{name}: {q:?}");
    }
}
