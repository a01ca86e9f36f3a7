//! Step-by-step conformance with Gymnasium / gym over every file of a reference set.
//!
//! The set is `conformance/classic_control` at the workspace root (shipped with the
//! repository), or the folder `MAD_CONFORMANCE_DIR` names; every `<env_id>.jsonl` and
//! `resets_<env_id>.json` found there is checked, so the same test runs over any set in
//! that schema (`conformance/README.md` describes it).
//! Tolerance: |got − ref| ≤ 1e-6 + 1e-6·|ref| on every field of every record.

use mad_envs::{make, Action, Env, Rng};
use rand::SeedableRng;
use serde::Deserialize;
use std::path::{Path, PathBuf};

const ATOL: f64 = 1e-6;
const RTOL: f64 = 1e-6;

/// The reference set that ships with the repository.
fn default_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../conformance/classic_control")
}

fn conformance_dir() -> PathBuf {
    std::env::var_os("MAD_CONFORMANCE_DIR").map_or_else(default_dir, PathBuf::from)
}

#[test]
fn the_reference_set_ships_with_the_repository() {
    // Whatever MAD_CONFORMANCE_DIR says, the default must work in a bare checkout: every
    // registered classic-control env has its records there.
    let dir = default_dir();
    for id in [
        "MountainCar-v0",
        "CartPole-v0",
        "CartPole-v1",
        "Acrobot-v1",
        "Pendulum-v1",
        "Pendulum-v0",
    ] {
        for name in [format!("{id}.jsonl"), format!("resets_{id}.json")] {
            assert!(
                dir.join(&name).is_file(),
                "{} is missing from the repository",
                dir.join(&name).display()
            );
        }
    }
}

fn files_with(dir: &Path, pred: impl Fn(&str) -> bool) -> Vec<PathBuf> {
    let entries = std::fs::read_dir(dir).unwrap_or_else(|e| {
        panic!(
            "conformance set {} is unreadable ({e}); set MAD_CONFORMANCE_DIR to another copy of the set",
            dir.display()
        )
    });
    let mut files: Vec<PathBuf> = entries
        .map(|e| e.expect("directory entry").path())
        .filter(|p| p.file_name().and_then(|n| n.to_str()).is_some_and(&pred))
        .collect();
    files.sort();
    files
}

#[derive(Debug, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
enum Record {
    Meta {
        env: String,
        max_episode_steps: usize,
    },
    Reset {
        s: Vec<f64>,
        obs: Vec<f64>,
    },
    Step {
        t: usize,
        s0: Vec<f64>,
        a: serde_json::Value,
        obs: Vec<f64>,
        r: f64,
        term: bool,
        trunc: bool,
        s1: Vec<f64>,
    },
}

/// Largest |got − ref| / (atol + rtol·|ref|) seen; a value above 1 fails.
#[derive(Default)]
struct Worst {
    ratio: f64,
    abs: f64,
    what: String,
}

impl Worst {
    fn check(
        &mut self,
        got: &[f64],
        want: &[f64],
        what: impl Fn() -> String,
    ) -> Result<(), String> {
        if got.len() != want.len() {
            return Err(format!(
                "{}: length {} vs reference {}",
                what(),
                got.len(),
                want.len()
            ));
        }
        for (i, (g, w)) in got.iter().zip(want).enumerate() {
            let ratio = (g - w).abs() / (ATOL + RTOL * w.abs());
            if ratio.is_nan() || ratio > 1.0 {
                return Err(format!("{}[{i}]: got {g:e}, reference {w:e}", what()));
            }
            self.abs = self.abs.max((g - w).abs());
            if ratio > self.ratio {
                self.ratio = ratio;
                self.what = what();
            }
        }
        Ok(())
    }
}

fn check_file(path: &Path) -> Result<(String, usize, f64), String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut lines = text.lines().enumerate();
    let (_, first) = lines.next().ok_or("empty file")?;
    let Record::Meta {
        env: id,
        max_episode_steps,
    } = serde_json::from_str(first).map_err(|e| format!("meta line: {e}"))?
    else {
        return Err("first line is not a meta record".into());
    };
    let mut env = make(&id).map_err(|e| e.to_string())?;
    if env.max_episode_steps() != max_episode_steps {
        return Err(format!(
            "time limit {} vs reference {max_episode_steps}",
            env.max_episode_steps()
        ));
    }
    let mut worst = Worst::default();
    let mut n = 0;
    for (lineno, line) in lines {
        let at = |field: &str| format!("{}:{} {field}", path.display(), lineno + 1);
        let record: Record = serde_json::from_str(line).map_err(|e| format!("{}: {e}", at("")))?;
        match record {
            Record::Meta { .. } => return Err(at("second meta record")),
            Record::Reset { s, obs } => {
                env.set_state(&s).map_err(|e| e.to_string())?;
                let got: Vec<f64> = env.observe().iter().map(|&v| f64::from(v)).collect();
                worst.check(&got, &obs, || at("reset obs"))?;
            }
            Record::Step {
                t,
                s0,
                a,
                obs,
                r,
                term,
                trunc,
                s1,
            } => {
                env.set_state(&s0).map_err(|e| e.to_string())?;
                env.set_elapsed_steps(t);
                let torque;
                let action = if let Some(i) = a.as_u64() {
                    Action::Discrete(i as usize)
                } else {
                    torque = [a.as_f64().ok_or_else(|| at("action"))? as f32];
                    Action::Continuous(&torque)
                };
                let step = env.step(action);
                let got: Vec<f64> = step.obs.iter().map(|&v| f64::from(v)).collect();
                worst.check(&got, &obs, || at("obs"))?;
                worst.check(&[step.reward], &[r], || at("r"))?;
                worst.check(&env.state(), &s1, || at("s1"))?;
                if step.terminated != term {
                    return Err(format!(
                        "{}: got {}, reference {term}",
                        at("term"),
                        step.terminated
                    ));
                }
                if step.truncated != trunc {
                    return Err(format!(
                        "{}: got {}, reference {trunc}",
                        at("trunc"),
                        step.truncated
                    ));
                }
                n += 1;
            }
        }
    }
    if n == 0 {
        return Err(format!("{}: no step records", path.display()));
    }
    eprintln!(
        "{id}: {n} steps conform; max |got - ref| = {:.2e}, worst {:.3} of the tolerance ({})",
        worst.abs, worst.ratio, worst.what
    );
    Ok((id, n, worst.ratio))
}

#[test]
fn every_step_record_matches_the_reference() {
    let dir = conformance_dir();
    let files = files_with(&dir, |n| n.ends_with(".jsonl"));
    assert!(!files.is_empty(), "no .jsonl files in {}", dir.display());
    let failures: Vec<String> = files.iter().filter_map(|f| check_file(f).err()).collect();
    assert!(
        failures.is_empty(),
        "conformance failures:\n{}",
        failures.join("\n")
    );
}

#[derive(Debug, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
enum Component {
    Uniform { low: f64, high: f64 },
    Const { value: f64 },
}

#[derive(Debug, Deserialize)]
struct ResetFile {
    env: String,
    distribution: Vec<Component>,
    float32_rounded: bool,
    samples: Vec<Vec<f64>>,
}

/// Kolmogorov–Smirnov distance between a sample and U[low, high).
fn ks_uniform(mut xs: Vec<f64>, low: f64, high: f64) -> f64 {
    xs.sort_by(f64::total_cmp);
    let n = xs.len() as f64;
    xs.iter()
        .enumerate()
        .map(|(i, &x)| {
            let cdf = ((x - low) / (high - low)).clamp(0.0, 1.0);
            (cdf - i as f64 / n)
                .abs()
                .max(((i + 1) as f64 / n - cdf).abs())
        })
        .fold(0.0, f64::max)
}

/// The README's suggested test: bounds, mean within 5 SE, std within 10 %, KS < 2.5/√n.
fn check_distribution(label: &str, samples: &[Vec<f64>], file: &ResetFile) -> Result<(), String> {
    let n = samples.len() as f64;
    for (k, comp) in file.distribution.iter().enumerate() {
        let xs: Vec<f64> = samples.iter().map(|s| s[k]).collect();
        match *comp {
            Component::Const { value } => {
                if let Some(x) = xs.iter().find(|&&x| x != value) {
                    return Err(format!("{label} component {k}: {x} != constant {value}"));
                }
            }
            Component::Uniform { low, high } => {
                // After f32 rounding a draw may land exactly on the (rounded) bound.
                let (lo, hi) = if file.float32_rounded {
                    (f64::from(low as f32), f64::from(high as f32))
                } else {
                    (low, high)
                };
                if let Some(x) = xs.iter().find(|&&x| x < lo || x > hi) {
                    return Err(format!(
                        "{label} component {k}: {x} outside [{low}, {high})"
                    ));
                }
                let mean = xs.iter().sum::<f64>() / n;
                let std = (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
                let want_std = (high - low) / 12f64.sqrt();
                let se = want_std / n.sqrt();
                if (mean - (low + high) / 2.0).abs() >= 5.0 * se {
                    return Err(format!(
                        "{label} component {k}: mean {mean} is over 5 SE from the centre"
                    ));
                }
                if (std - want_std).abs() > 0.1 * want_std {
                    return Err(format!(
                        "{label} component {k}: std {std}, expected {want_std} ± 10%"
                    ));
                }
                let ks = ks_uniform(xs.clone(), low, high);
                if ks >= 2.5 / n.sqrt() {
                    return Err(format!("{label} component {k}: KS distance {ks} ≥ 2.5/√n"));
                }
            }
        }
        if file.float32_rounded {
            if let Some(x) = xs.iter().find(|&&x| f64::from(x as f32) != x) {
                return Err(format!("{label} component {k}: {x} is not an f32 value"));
            }
        }
    }
    Ok(())
}

#[test]
fn reset_distributions_match_the_reference() {
    let dir = conformance_dir();
    let files = files_with(&dir, |n| n.starts_with("resets_") && n.ends_with(".json"));
    assert!(
        !files.is_empty(),
        "no resets_*.json files in {}",
        dir.display()
    );
    let mut failures = Vec::new();
    for path in files {
        let text = std::fs::read_to_string(&path).expect("readable reset file");
        let file: ResetFile =
            serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        // The reference samples themselves must pass (this validates the test).
        if let Err(e) = check_distribution(&format!("{} reference", file.env), &file.samples, &file)
        {
            failures.push(e);
        }
        let mut env = make(&file.env).expect("known env");
        let mut rng = Rng::seed_from_u64(20_221_213);
        let ours: Vec<Vec<f64>> = (0..1000)
            .map(|_| {
                env.reset(&mut rng);
                assert_eq!(
                    env.elapsed_steps(),
                    0,
                    "reset zeroes the time-limit counter"
                );
                env.state()
            })
            .collect();
        if let Err(e) = check_distribution(&format!("{} ours", file.env), &ours, &file) {
            failures.push(e);
        }
    }
    assert!(
        failures.is_empty(),
        "reset distribution failures:\n{}",
        failures.join("\n")
    );
}
