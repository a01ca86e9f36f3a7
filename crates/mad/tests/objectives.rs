//! The objectives, heads and encodings beside the paper's, end to end on tiny graphs whose
//! exact distances are known: QRL must recover the shortest-path distance itself (not a
//! scaled copy), also between states no trajectory joins; its runs resume to identical
//! weights; Fourier features travel with the model; bad settings are refused.

use mad::data::Dataset;
use mad::embedding::eval::evaluate;
use mad::embedding::objective::qrl::QrlConfig;
use mad::embedding::train::train;
use mad::embedding::{Embedding, EmbeddingConfig, Objective, Preset};
use mad::envs::{EnvId, Rng};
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

const HEADS: [Distance; 4] = [
    Distance::L1,
    Distance::L2,
    Distance::Iqe {
        component: 3,
        alpha: 0.3,
    },
    Distance::Mrn { asymmetric_dim: 1 },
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
