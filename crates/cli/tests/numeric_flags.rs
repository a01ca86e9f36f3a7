//! Every numeric flag of every command family, driven across {0, 1, −1, huge, NaN, ∞}
//! (issue 30): `mad` may succeed (0), fail with a message (1) or refuse its usage (2), but
//! never panic (101), abort (134) or be killed (137, a signal), and never change a file
//! that existed before the run (nothing here passes `--overwrite`). Each flag alone, every
//! value; then seeded random combinations of several flags at once, some writing over
//! existing files. Runs are bounded in memory (`ulimit -v`) and time, so an allocation
//! without a bound fails the test instead of the machine.

mod common;

use common::{dir, ok, s};
use rand::seq::IndexedRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;
use std::time::{Duration, Instant};

/// The values every integer flag meets.
const INTEGERS: [&str; 6] = ["0", "1", "-1", "1000000000000", "NaN", "inf"];
/// The values every real-valued flag meets.
const REALS: [&str; 6] = ["0", "1", "-1", "1e300", "NaN", "inf"];
/// The most one run may take: a refusal is instant, the valid values run tiny settings.
const TIME_LIMIT: Duration = Duration::from_secs(120);

/// The small models and files every family runs on, made once.
struct Fixtures {
    root: PathBuf,
    data: PathBuf,
    phi: PathBuf,
    rho: PathBuf,
    gcsl: PathBuf,
    agent: PathBuf,
    variants: PathBuf,
}

fn fixtures() -> &'static Fixtures {
    static F: OnceLock<Fixtures> = OnceLock::new();
    F.get_or_init(|| {
        let root = dir("numeric-flags-fixtures");
        let f = Fixtures {
            data: root.join("grid.npz"),
            phi: root.join("phi"),
            rho: root.join("rho"),
            gcsl: root.join("gcsl"),
            agent: root.join("agent"),
            variants: root.join("variants.json"),
            root,
        };
        ok(&[
            "collect",
            "--env",
            "GridWorld-v0",
            "--episodes",
            "6",
            "--max-steps",
            "30",
            "--out",
            s(&f.data),
        ]);
        ok(&[
            "embed",
            "train",
            "--data",
            s(&f.data),
            "--out",
            s(&f.phi),
            "--preset",
            "quick",
            "--steps",
            "20",
        ]);
        ok(&[
            "dynamics",
            "train",
            "--data",
            s(&f.data),
            "--embedding",
            s(&f.phi),
            "--out",
            s(&f.rho),
            "--preset",
            "quick",
            "--steps",
            "20",
        ]);
        ok(&[
            "gcsl",
            "train",
            "--data",
            s(&f.data),
            "--out",
            s(&f.gcsl),
            "--preset",
            "quick",
            "--steps",
            "20",
        ]);
        ok(&[
            "agent",
            "train",
            "--env",
            "GridWorld-v0",
            "--env-steps",
            "120",
            "--out",
            s(&f.agent),
        ]);
        std::fs::write(
            &f.variants,
            r#"{"variants": [{"name": "paper", "config": {}}]}"#,
        )
        .unwrap();
        f
    })
}

/// A command family: its fixed arguments (`{OUT}` is a fresh output path, or an existing
/// file when a case writes over one) and its numeric flags with the values they meet.
struct Family {
    name: &'static str,
    args: Vec<String>,
    flags: Vec<(&'static str, &'static [&'static str])>,
    /// Whether `{OUT}` names a directory (else a file).
    out_is_dir: bool,
}

fn families(f: &Fixtures) -> Vec<Family> {
    let p = |x: &Path| s(x).to_string();
    let words = |w: &[&str]| w.iter().map(|x| x.to_string()).collect::<Vec<_>>();
    let mut v = Vec::new();
    let mut fam = |name, args: Vec<String>, flags, out_is_dir| {
        v.push(Family {
            name,
            args,
            flags,
            out_is_dir,
        })
    };
    fam(
        "collect",
        [
            words(&[
                "collect",
                "--env",
                "GridWorld-v0",
                "--episodes",
                "2",
                "--max-steps",
                "5",
            ]),
            words(&["--out", "{OUT}"]),
        ]
        .concat(),
        vec![
            ("--episodes", &INTEGERS[..]),
            ("--max-steps", &INTEGERS[..]),
            ("--seed", &INTEGERS[..]),
            ("--discretize", &INTEGERS[..]),
        ],
        false,
    );
    fam(
        "collect-learning",
        words(&[
            "collect",
            "--env",
            "CartPole-v0",
            "--policy",
            "ddqn",
            "--episodes",
            "1",
            "--out",
            "{OUT}",
        ]),
        vec![
            ("--warmup-episodes", &INTEGERS[..]),
            ("--energy-shaping", &REALS[..]),
            ("--max-steps", &INTEGERS[..]),
        ],
        false,
    );
    fam(
        "rollout",
        words(&["rollout", "--env", "GridWorld-v0", "--episodes", "2"]),
        vec![
            ("--episodes", &INTEGERS[..]),
            ("--max-steps", &INTEGERS[..]),
            ("--seed", &INTEGERS[..]),
        ],
        false,
    );
    fam(
        "embed-train",
        [
            words(&["embed", "train", "--data"]),
            vec![p(&f.data)],
            words(&["--out", "{OUT}", "--preset", "quick", "--steps", "5"]),
        ]
        .concat(),
        vec![
            ("--steps", &INTEGERS[..]),
            ("--threads", &INTEGERS[..]),
            ("--window", &INTEGERS[..]),
            ("--seed", &INTEGERS[..]),
        ],
        true,
    );
    fam(
        "embed-eval",
        [
            words(&["embed", "eval", "--model"]),
            vec![p(&f.phi)],
            words(&["--env", "GridWorld-v0"]),
        ]
        .concat(),
        vec![
            ("--seed", &INTEGERS[..]),
            ("--goal-tolerance", &INTEGERS[..]),
        ],
        false,
    );
    fam(
        "embed-plot",
        [
            words(&["embed", "plot", "--model"]),
            vec![p(&f.phi)],
            words(&["--kind", "heatmap", "--goal", "20,20", "--out", "{OUT}.png"]),
        ]
        .concat(),
        vec![(
            "--goal",
            &["0,0", "1,1", "-1,-1", "1000000000000,0", "NaN,NaN", "inf,0"][..],
        )],
        false,
    );
    fam(
        "embed-ablate",
        [
            words(&["embed", "ablate", "--data"]),
            vec![p(&f.data)],
            words(&["--env", "GridWorld-v0", "--config"]),
            vec![p(&f.variants)],
            words(&["--out", "{OUT}", "--steps", "5"]),
        ]
        .concat(),
        vec![
            ("--steps", &INTEGERS[..]),
            ("--threads", &INTEGERS[..]),
            ("--checkpoint-every", &INTEGERS[..]),
            ("--plan-episodes", &INTEGERS[..]),
        ],
        true,
    );
    fam(
        "dynamics-train",
        [
            words(&["dynamics", "train", "--data"]),
            vec![p(&f.data)],
            words(&["--embedding"]),
            vec![p(&f.phi)],
            words(&["--out", "{OUT}", "--preset", "quick", "--steps", "5"]),
        ]
        .concat(),
        vec![("--steps", &INTEGERS[..]), ("--seed", &INTEGERS[..])],
        true,
    );
    fam(
        "plan-eval",
        [
            words(&["plan", "eval", "--env", "GridWorld-v0", "--embedding"]),
            vec![p(&f.phi)],
            words(&["--dynamics"]),
            vec![p(&f.rho)],
            words(&["--out", "{OUT}"]),
        ]
        .concat(),
        vec![
            ("--episodes", &INTEGERS[..]),
            ("--env-steps", &INTEGERS[..]),
            ("--n-sequences", &INTEGERS[..]),
            ("--horizon", &INTEGERS[..]),
            ("--softmin", &REALS[..]),
            ("--seed", &INTEGERS[..]),
            // The cross-entropy planner's: refused on the grid's discrete ρ, never a panic.
            ("--population", &INTEGERS[..]),
            ("--elites", &INTEGERS[..]),
            ("--iterations", &INTEGERS[..]),
            ("--guide", &INTEGERS[..]),
        ],
        true,
    );
    fam(
        "agent-train",
        words(&[
            "agent",
            "train",
            "--env",
            "GridWorld-v0",
            "--env-steps",
            "60",
            "--out",
            "{OUT}",
        ]),
        vec![
            ("--env-steps", &INTEGERS[..]),
            ("--checkpoint-every", &INTEGERS[..]),
            ("--seed", &INTEGERS[..]),
        ],
        true,
    );
    fam(
        "agent-plot",
        [
            words(&["agent", "plot", "--run"]),
            vec![format!("A={}", p(&f.agent))],
            words(&["--out", "{OUT}.png"]),
        ]
        .concat(),
        vec![("--window", &INTEGERS[..])],
        false,
    );
    fam(
        "gcsl-train",
        [
            words(&["gcsl", "train", "--data"]),
            vec![p(&f.data)],
            words(&["--out", "{OUT}", "--preset", "quick", "--steps", "5"]),
        ]
        .concat(),
        vec![("--steps", &INTEGERS[..]), ("--seed", &INTEGERS[..])],
        true,
    );
    fam(
        "eval",
        [
            words(&["eval", "--env", "GridWorld-v0", "--policy"]),
            vec![format!("gcsl:{}", p(&f.gcsl))],
            words(&["--policy", "random", "--out", "{OUT}"]),
        ]
        .concat(),
        vec![
            ("--episodes", &INTEGERS[..]),
            ("--env-steps", &INTEGERS[..]),
            ("--seed", &INTEGERS[..]),
        ],
        true,
    );
    fam(
        "eval-sawyer",
        words(&["eval", "--env", "SawyerReachXYZ-v0", "--policy", "random"]),
        vec![
            ("--sawyer-threshold", &REALS[..]),
            ("--env-steps", &INTEGERS[..]),
        ],
        false,
    );
    fam(
        "demo",
        words(&[
            "demo",
            "--episodes",
            "3",
            "--max-steps",
            "20",
            "--embed-steps",
            "20",
            "--dynamics-steps",
            "20",
            "--eval-episodes",
            "2",
            "--out",
            "{OUT}",
        ]),
        vec![
            ("--episodes", &INTEGERS[..]),
            ("--max-steps", &INTEGERS[..]),
            ("--embed-steps", &INTEGERS[..]),
            ("--dynamics-steps", &INTEGERS[..]),
            ("--eval-episodes", &INTEGERS[..]),
            ("--seed", &INTEGERS[..]),
        ],
        true,
    );
    fam(
        "bench-nn",
        words(&[
            "bench",
            "nn",
            "--steps",
            "2",
            "--warmup",
            "1",
            "--threads",
            "1",
        ]),
        vec![
            ("--k", &INTEGERS[..]),
            ("--steps", &INTEGERS[..]),
            ("--warmup", &INTEGERS[..]),
            ("--threads", &INTEGERS[..]),
        ],
        false,
    );
    fam(
        "plan-expected",
        words(&[
            "plan",
            "expected",
            "--data-episodes",
            "50",
            "--episodes",
            "20",
        ]),
        vec![
            ("--data-episodes", &INTEGERS[..]),
            ("--episodes", &INTEGERS[..]),
            ("--seed", &INTEGERS[..]),
        ],
        false,
    );
    fam(
        "bench-plan",
        words(&["bench", "plan", "--decisions", "5", "--env-steps", "100"]),
        vec![
            ("--decisions", &INTEGERS[..]),
            ("--env-steps", &INTEGERS[..]),
            ("--horizon", &INTEGERS[..]),
            ("--n-sequences", &INTEGERS[..]),
        ],
        false,
    );
    fam(
        "bench-data",
        words(&[
            "bench",
            "data",
            "--env",
            "GridWorld-v0",
            "--transitions",
            "100",
            "--out",
            "{OUT}.npz",
        ]),
        vec![("--transitions", &INTEGERS[..])],
        false,
    );
    fam(
        "experiment-paper",
        words(&[
            "experiment",
            "paper",
            "--quick",
            "--no-run",
            "--out",
            "{OUT}",
        ]),
        vec![("--seeds", &INTEGERS[..]), ("--jobs", &INTEGERS[..])],
        true,
    );
    fam(
        "data-replay",
        [words(&["data", "replay"]), vec![p(&f.data)]].concat(),
        vec![("--tolerance", &REALS[..])],
        false,
    );
    v
}

/// Every file under `root` with its bytes.
fn snapshot(root: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    if root.is_file() {
        out.insert(root.to_path_buf(), std::fs::read(root).unwrap());
        return out;
    }
    let mut stack = vec![root.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let path = e.path();
            if path.is_dir() {
                stack.push(path);
            } else {
                out.insert(path.clone(), std::fs::read(&path).unwrap_or_default());
            }
        }
    }
    out
}

/// Run `mad args` bounded in memory and time; its exit code (`None`: a signal) and stderr.
fn run_bounded(args: &[String]) -> (Option<i32>, String) {
    let mut child = Command::new("sh")
        .arg("-c")
        // 6 GB of address space: far more than any valid tiny run needs, far less than an
        // unbounded allocation asks for.
        .arg("ulimit -v 6000000; exec \"$0\" \"$@\"")
        .arg(env!("CARGO_BIN_EXE_mad"))
        .args(args)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("sh runs");
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            let mut stderr = String::new();
            use std::io::Read as _;
            child
                .stderr
                .take()
                .unwrap()
                .read_to_string(&mut stderr)
                .unwrap();
            return (status.code(), stderr);
        }
        if start.elapsed() > TIME_LIMIT {
            let _ = child.kill();
            let _ = child.wait();
            panic!("mad {args:?} ran past {TIME_LIMIT:?}: a count without a bound?");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// One case: `family` with `settings` (flag, value) in place of (or beside) its own, its
/// output at a fresh path or, with `over`, at a file that exists.
fn check_case(
    family: &Family,
    settings: &[(&str, &str)],
    out: &Path,
    over: Option<&Path>,
    watched: &[&Path],
) {
    let target = over.unwrap_or(out);
    let mut args = Vec::new();
    let mut i = 0;
    let base = &family.args;
    while i < base.len() {
        let a = &base[i];
        if settings.iter().any(|(f, _)| f == a) {
            i += 2; // the case's value replaces the family's own
            continue;
        }
        args.push(a.replace("{OUT}", s(target)));
        i += 1;
    }
    for (f, v) in settings {
        args.push(f.to_string());
        args.push(v.to_string());
    }
    let before: Vec<_> = watched.iter().map(|w| snapshot(w)).collect();
    let (code, stderr) = run_bounded(&args);
    assert!(
        matches!(code, Some(0..=2)),
        "mad {args:?} ended with {code:?} (a panic, abort or signal):\n{stderr}"
    );
    assert!(!stderr.contains("panicked"), "mad {args:?}:\n{stderr}");
    if code != Some(0) {
        assert!(!stderr.trim().is_empty(), "mad {args:?} failed silently");
    }
    // A valid value must not be a usage error: that would mean the flag is misspelt here.
    if settings.iter().all(|(_, v)| *v == "1") && settings.len() == 1 {
        assert_ne!(code, Some(2), "mad {args:?} is a usage error:\n{stderr}");
    }
    for (w, b) in watched.iter().zip(before) {
        assert_eq!(
            snapshot(w),
            b,
            "mad {args:?} changed a file that existed before it (without --overwrite):\n{stderr}"
        );
    }
}

fn run_family(name: &str) {
    let f = fixtures();
    let family = families(f)
        .into_iter()
        .find(|fam| fam.name == name)
        .unwrap_or_else(|| panic!("no family {name}"));
    let scratch = dir(&format!("numeric-flags-{name}"));
    // A file and a directory that exist before every run: an output pointed at them must
    // leave them as they are.
    let existing_file = scratch.join("existing");
    std::fs::write(&existing_file, b"not to be lost").unwrap();
    let existing_dir = scratch.join("existing-dir");
    std::fs::create_dir_all(&existing_dir).unwrap();
    std::fs::write(existing_dir.join("kept.txt"), b"kept").unwrap();
    let watched = [
        f.root.as_path(),
        existing_file.as_path(),
        existing_dir.as_path(),
    ];
    let mut k = 0;
    let mut fresh = || {
        k += 1;
        scratch.join(format!("out{k}"))
    };
    // The family's own arguments run: a refusal of every case would prove nothing.
    let base: Vec<String> = family
        .args
        .iter()
        .map(|a| a.replace("{OUT}", s(&fresh())))
        .collect();
    let (code, stderr) = run_bounded(&base);
    assert_eq!(
        code,
        Some(0),
        "mad {base:?} (the family's own arguments) failed:\n{stderr}"
    );
    // Each flag alone, every value.
    for (flag, values) in &family.flags {
        for v in *values {
            check_case(&family, &[(flag, v)], &fresh(), None, &watched);
        }
    }
    // Seeded combinations: two or three flags at once, a quarter of them writing over a
    // file or directory that exists.
    let mut rng = ChaCha8Rng::seed_from_u64(30);
    for _ in 0..12 {
        let n = rng.random_range(1..=family.flags.len().min(3));
        let chosen: Vec<(&str, &str)> = family
            .flags
            .choose_multiple(&mut rng, n)
            .map(|(flag, values)| (*flag, *values.choose(&mut rng).unwrap()))
            .collect();
        let over = if rng.random_bool(0.25) {
            Some(if family.out_is_dir {
                existing_dir.as_path()
            } else {
                existing_file.as_path()
            })
        } else {
            None
        };
        check_case(&family, &chosen, &fresh(), over, &watched);
    }
}

macro_rules! families {
    ($($test:ident => $name:literal),+ $(,)?) => {
        $(
            #[test]
            fn $test() {
                run_family($name);
            }
        )+
    };
}

families! {
    collect_flags => "collect",
    learning_collector_flags => "collect-learning",
    rollout_flags => "rollout",
    embed_train_flags => "embed-train",
    embed_eval_flags => "embed-eval",
    embed_plot_flags => "embed-plot",
    embed_ablate_flags => "embed-ablate",
    dynamics_train_flags => "dynamics-train",
    plan_eval_flags => "plan-eval",
    agent_train_flags => "agent-train",
    agent_plot_flags => "agent-plot",
    gcsl_train_flags => "gcsl-train",
    eval_flags => "eval",
    eval_sawyer_flags => "eval-sawyer",
    demo_flags => "demo",
    bench_nn_flags => "bench-nn",
    bench_plan_flags => "bench-plan",
    bench_data_flags => "bench-data",
    experiment_paper_flags => "experiment-paper",
    data_replay_flags => "data-replay",
}
