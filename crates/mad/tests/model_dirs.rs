//! Model directories written by training, then damaged the way users damage them: edited
//! JSON fields, truncated or rewritten safetensors, missing files. Loading must answer
//! every one with an error or a model that works — never a panic — and a model that
//! loads must encode, step and plan without panicking either. Trained agents' directories
//! (`agent.json` and weights) get the same treatment: a policy that loads must act.

use mad::agents::{ddpg, ddqn, load_policy};
use mad::data::collect::{collect, CollectConfig};
use mad::data::Dataset;
use mad::dynamics::{DynamicsConfig, DynamicsPreset, LatentDynamics};
use mad::embedding::{Embedding, EmbeddingConfig, Preset};
use mad::envs::{Env, EnvId, Rng};
use mad::nn::Matrix;
use mad::planner::{PlanDist, PlannerConfig};
use mad::policy::RandomPolicy;
use mad::run::{RunDir, Schedule};
use proptest::prelude::*;
use rand::SeedableRng;
use serde_json::Value;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir()
        .join(format!("mad-model-dirs-{}", std::process::id()))
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn data() -> Dataset {
    let mut env = EnvId::KeyDoorV0.make().unwrap();
    let mut policy = RandomPolicy::new(env.spec().action_space.clone());
    let config = CollectConfig {
        n_episodes: 10,
        max_steps: Some(30),
        seed: 0,
    };
    collect(&mut env, "KeyDoor-v0", &mut policy, config, |_, _| {}).unwrap()
}

fn schedule(steps: usize) -> Schedule {
    Schedule {
        steps,
        log_every: 10,
        checkpoint_every: None,
        threads: 1,
    }
}

/// A trained embedding and dynamics model (tiny networks), made once per test binary.
fn models() -> &'static (PathBuf, PathBuf) {
    static MODELS: OnceLock<(PathBuf, PathBuf)> = OnceLock::new();
    MODELS.get_or_init(|| {
        let data = data();
        let phi_dir = tmp("phi");
        let config = EmbeddingConfig {
            hidden: vec![16],
            embedding_dim: 8,
            batch_size: 32,
            schedule: schedule(20),
            input_normalization: mad::embedding::InputNormalization::Standardize,
            ..EmbeddingConfig::preset(Preset::Quick)
        };
        let mut phi = mad::embedding::train::train(
            &data,
            &config,
            0,
            RunDir::fresh(&phi_dir).unwrap(),
            |_| {},
        )
        .unwrap()
        .embedding;
        let rho_dir = tmp("rho");
        let dconfig = DynamicsConfig {
            z_hidden: vec![8],
            action_hidden: vec![8],
            head_hidden: vec![8],
            batch_size: 32,
            schedule: schedule(20),
            ..DynamicsConfig::preset(DynamicsPreset::Quick)
        };
        mad::dynamics::train(
            &data,
            &mut phi,
            &dconfig,
            0,
            RunDir::fresh(&rho_dir).unwrap(),
            |_, _| {},
        )
        .unwrap();
        (phi_dir, rho_dir)
    })
}

fn copy_dir(from: &Path, to: &Path) {
    let _ = std::fs::remove_dir_all(to);
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        if e.file_type().unwrap().is_file() {
            std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
        }
    }
}

/// Use a loaded pair of models the way the CLI does; any panic is a failure.
fn exercise(phi: Option<Embedding>, rho: Option<LatentDynamics>) {
    let mut rng = Rng::seed_from_u64(0);
    if let Some(mut phi) = phi {
        let w = phi.spec.obs_dim;
        let obs = vec![1.0f32; w * 3];
        // Damaged weights may make φ's output non-finite: encode refuses that with an
        // error (a case the proptest below found), and an error is no panic. Any other
        // failure to encode is still one.
        let z = match phi.encode(&obs) {
            Ok(z) => z,
            Err(e) if e.to_string().contains("non-finite") => return,
            Err(e) => panic!("valid observations encode: {e}"),
        };
        let _ = phi.distance(z.row(0), z.row(1));
        if let Some(mut rho) = rho {
            let config = PlannerConfig::default();
            if let Ok(mut planner) = PlanDist::new(config, rho.spec.n_actions) {
                if phi.dim() == rho.spec.latent_dim
                    && planner.set_goals(&mut phi, &obs[..w]).is_ok()
                {
                    planner
                        .decide(&mut phi, &mut rho, &obs[..w], &mut rng)
                        .unwrap();
                }
            }
        }
    } else if let Some(mut rho) = rho {
        let z = Matrix::zeros(2, rho.spec.latent_dim);
        let _ = rho.step(&z, &[0, rho.spec.n_actions - 1]);
    }
}

/// Every leaf of a JSON value, as a path of keys and indices.
fn leaf_paths(v: &Value, path: &mut Vec<Value>, out: &mut Vec<Vec<Value>>) {
    match v {
        Value::Object(m) => {
            out.push(path.clone());
            for (k, x) in m {
                path.push(Value::String(k.clone()));
                leaf_paths(x, path, out);
                path.pop();
            }
        }
        Value::Array(a) => {
            out.push(path.clone());
            for (i, x) in a.iter().enumerate() {
                path.push(Value::from(i));
                leaf_paths(x, path, out);
                path.pop();
            }
        }
        _ => out.push(path.clone()),
    }
}

fn at<'a>(v: &'a mut Value, path: &[Value]) -> &'a mut Value {
    path.iter().fold(v, |v, k| match k {
        Value::String(s) => &mut v[s.as_str()],
        Value::Number(n) => &mut v[n.as_u64().unwrap() as usize],
        _ => unreachable!(),
    })
}

/// Apply mutation `kind` (with parameter `x`) to the node at `path`.
fn mutate(root: &mut Value, path: &[Value], kind: u8, x: i64) {
    let node = at(root, path);
    *node = match (kind % 9, &*node) {
        (0, Value::Number(n)) => Value::from(n.as_f64().unwrap_or(0.0) as i64 + x),
        (1, _) => Value::from(x),
        (2, _) => Value::from(-1.5),
        (3, Value::Array(a)) => Value::Array(a.iter().skip(1).cloned().collect()),
        (4, Value::Array(a)) => {
            let mut a = a.clone();
            a.push(a.last().cloned().unwrap_or(Value::from(x)));
            Value::Array(a)
        }
        (5, _) => Value::String(format!("bogus{x}")),
        (6, _) => Value::Null,
        // Sizes that decide an allocation must be checked before it is made: a width of
        // 1e11 once aborted every loader (the network was built before its weights were
        // read).
        (7, _) => Value::from(100_000_000_000u64),
        (8, _) => Value::from(u64::MAX),
        (_, v) => {
            // A mutation that does not apply to this kind of node: remove the field.
            let _ = v;
            Value::Null
        }
    };
}

fn loads_without_panic(phi_dir: Option<&Path>, rho_dir: Option<&Path>) -> Result<(), String> {
    let r = catch_unwind(AssertUnwindSafe(|| {
        let phi = phi_dir.map(Embedding::load);
        let rho = rho_dir.map(LatentDynamics::load);
        let phi = match phi {
            Some(Ok(p)) => Some(p),
            Some(Err(e)) => {
                assert!(!e.to_string().is_empty());
                return;
            }
            None => None,
        };
        let rho = match rho {
            Some(Ok(r)) => Some(r),
            Some(Err(e)) => {
                assert!(!e.to_string().is_empty());
                return;
            }
            None => None,
        };
        exercise(phi, rho);
    }));
    r.map_err(|e| {
        e.downcast_ref::<String>()
            .cloned()
            .or_else(|| e.downcast_ref::<&str>().map(|s| s.to_string()))
            .unwrap_or_default()
    })
}

#[test]
fn intact_models_load_and_plan() {
    let (phi, rho) = models();
    loads_without_panic(Some(phi), Some(rho)).unwrap();
    let mut e = Embedding::load(phi).unwrap();
    let d = LatentDynamics::load(rho).unwrap();
    assert_eq!(e.encode(&[0.0; 3]).unwrap().cols(), d.spec.latent_dim);
}

#[test]
fn named_defects_are_clear_errors() {
    let (phi, rho) = models();
    let dir = tmp("named");
    let spec_err = |edit: &dyn Fn(&mut Value), file: &str, model: &Path| -> String {
        copy_dir(model, &dir);
        let path = dir.join(file);
        let mut v: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        edit(&mut v);
        std::fs::write(&path, v.to_string()).unwrap();
        let e = if file == "embedding.json" {
            Embedding::load(&dir).err().map(|e| e.to_string())
        } else {
            LatentDynamics::load(&dir).err().map(|e| e.to_string())
        };
        e.expect("the damaged model must not load")
    };
    let e = spec_err(&|v| v["obs_dim"] = Value::from(5), "embedding.json", phi);
    assert!(
        e.contains("obs_dim is 5") && e.contains("embedding.json"),
        "{e}"
    );
    let e = spec_err(
        &|v| v["input_mean"] = Value::from(vec![0.0]),
        "embedding.json",
        phi,
    );
    assert!(e.contains("input_mean has 1 values"), "{e}");
    let e = spec_err(
        &|v| v["input_std"][0] = Value::from(0.0),
        "embedding.json",
        phi,
    );
    assert!(e.contains("input_std[0] must be positive"), "{e}");
    let e = spec_err(
        &|v| v["distance"] = serde_json::json!({"kind": "lp", "p": 0.5}),
        "embedding.json",
        phi,
    );
    assert!(e.contains("distance"), "{e}");
    // A learned output scale beyond f32 is refused by the reader, not made infinite.
    let e = spec_err(
        &|v| v["output_scale"] = Value::from(1e39),
        "embedding.json",
        phi,
    );
    assert!(
        e.contains("embedding.json") && e.contains("out of range"),
        "{e}"
    );
    let e = spec_err(&|v| v["latent_dim"] = Value::from(3), "dynamics.json", rho);
    assert!(e.contains("latent_dim is 3"), "{e}");
    let e = spec_err(&|v| v["n_actions"] = Value::from(7), "dynamics.json", rho);
    assert!(e.contains("n_actions is 7"), "{e}");
    let e = spec_err(
        &|v| v["network"]["head"]["sizes"][0] = Value::from(3),
        "dynamics.json",
        rho,
    );
    assert!(e.contains("head"), "{e}");

    // Weights of another architecture, and missing files.
    copy_dir(phi, &dir);
    std::fs::copy(
        rho.join("weights.safetensors"),
        dir.join("weights.safetensors"),
    )
    .unwrap();
    let e = Embedding::load(&dir).unwrap_err().to_string();
    assert!(
        e.contains("weights.safetensors") && e.contains("tensors"),
        "{e}"
    );
    std::fs::remove_file(dir.join("weights.safetensors")).unwrap();
    let e = Embedding::load(&dir).unwrap_err().to_string();
    assert!(e.contains("weights.safetensors"), "{e}");
    std::fs::remove_file(dir.join("embedding.json")).unwrap();
    let e = Embedding::load(&dir).unwrap_err().to_string();
    assert!(e.contains("embedding.json"), "{e}");
    let e = Embedding::load(&dir.join("nope")).unwrap_err().to_string();
    assert!(e.contains("does not exist"), "{e}");
}

/// A DDQN (CartPole-v0) and a DDPG (Pendulum-v0) agent directory, trained briefly once.
fn agents() -> &'static (PathBuf, PathBuf) {
    static AGENTS: OnceLock<(PathBuf, PathBuf)> = OnceLock::new();
    AGENTS.get_or_init(|| {
        let (q, actor) = (tmp("agent-ddqn"), tmp("agent-ddpg"));
        let mut config = ddqn::DdqnConfig::paper(300);
        config.schedule.checkpoint_every = None;
        let mut env = mad::envs::make("CartPole-v0").unwrap();
        ddqn::train(&mut env, &config, 0, RunDir::fresh(&q).unwrap(), |_| {}).unwrap();
        let mut config = ddpg::DdpgConfig::paper(300);
        config.schedule.checkpoint_every = None;
        let mut env = mad::envs::make("Pendulum-v0").unwrap();
        ddpg::train(&mut env, &config, 0, RunDir::fresh(&actor).unwrap(), |_| {}).unwrap();
        (q, actor)
    })
}

/// Load an agent directory and act once, the way `evaluate` would; a panic is a failure.
fn agent_loads_without_panic(dir: &Path) -> Result<(), String> {
    catch_unwind(AssertUnwindSafe(|| {
        if let Ok(mut policy) = load_policy(dir) {
            let spec: Value =
                serde_json::from_str(&std::fs::read_to_string(dir.join("agent.json")).unwrap())
                    .unwrap();
            let w = spec["obs_dim"].as_u64().unwrap() as usize;
            let mut rng = Rng::seed_from_u64(0);
            policy
                .act(&vec![0.5; w], &mut rng)
                .expect("a loaded policy acts");
            let _ = policy.act(&vec![0.5; w + 1], &mut rng);
        }
    }))
    .map_err(|e| {
        e.downcast_ref::<String>()
            .cloned()
            .or_else(|| e.downcast_ref::<&str>().map(|s| s.to_string()))
            .unwrap_or_default()
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    #[test]
    fn edited_agent_specs_and_damaged_agent_weights_never_panic(
        which in 0u8..2,
        weights in any::<bool>(),
        pick in any::<prop::sample::Index>(),
        kind in any::<u8>(),
        x in -3i64..200,
        flips in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 0..8),
    ) {
        let (q, actor) = agents();
        let (model, weights_file) = if which == 0 { (q, "q.safetensors") } else { (actor, "actor.safetensors") };
        let dir = tmp(&format!("agent-{which}-{weights}-{kind}-{x}-{}-{}", pick.index(1 << 20), flips.len()));
        copy_dir(model, &dir);
        if weights {
            let path = dir.join(weights_file);
            let mut bytes = std::fs::read(&path).unwrap();
            for (i, b) in &flips {
                let i = i.index(bytes.len());
                bytes[i] ^= b | 1;
            }
            if flips.is_empty() {
                bytes.truncate(pick.index(bytes.len()));
            }
            std::fs::write(&path, &bytes).unwrap();
        } else {
            let path = dir.join("agent.json");
            let mut v: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
            let mut paths = Vec::new();
            leaf_paths(&v, &mut Vec::new(), &mut paths);
            let p = pick.get(&paths).clone();
            mutate(&mut v, &p, kind, x);
            std::fs::write(&path, v.to_string()).unwrap();
        }
        let r = agent_loads_without_panic(&dir);
        let _ = std::fs::remove_dir_all(&dir);
        prop_assert!(r.is_ok(), "damaged agent directory panicked: {}", r.unwrap_err());
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, ..ProptestConfig::default() })]

    #[test]
    fn edited_specs_never_panic(
        which in 0u8..2,
        pick in any::<prop::sample::Index>(),
        kind in any::<u8>(),
        x in -3i64..200,
    ) {
        let (phi, rho) = models();
        let (model, file) = if which == 0 { (phi, "embedding.json") } else { (rho, "dynamics.json") };
        let dir = tmp(&format!("spec-{which}-{kind}-{x}-{}", pick.index(1 << 20)));
        copy_dir(model, &dir);
        let path = dir.join(file);
        let mut v: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        let mut paths = Vec::new();
        leaf_paths(&v, &mut Vec::new(), &mut paths);
        let p = pick.get(&paths).clone();
        mutate(&mut v, &p, kind, x);
        std::fs::write(&path, v.to_string()).unwrap();
        let (a, b) = if which == 0 { (Some(dir.as_path()), Some(rho.as_path())) } else { (Some(phi.as_path()), Some(dir.as_path())) };
        let r = loads_without_panic(a, b);
        let _ = std::fs::remove_dir_all(&dir);
        prop_assert!(r.is_ok(), "{file} with {p:?} mutated ({kind}, {x}) panicked: {}", r.unwrap_err());
    }

    #[test]
    fn damaged_weights_never_panic(
        which in 0u8..2,
        cut in any::<prop::sample::Index>(),
        flips in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 0..8),
    ) {
        let (phi, rho) = models();
        let model = if which == 0 { phi } else { rho };
        let dir = tmp(&format!("weights-{which}-{}-{}", cut.index(1 << 20), flips.len()));
        copy_dir(model, &dir);
        let path = dir.join("weights.safetensors");
        let mut bytes = std::fs::read(&path).unwrap();
        for (i, b) in &flips {
            let i = i.index(bytes.len());
            bytes[i] ^= b | 1;
        }
        if flips.is_empty() {
            bytes.truncate(cut.index(bytes.len()));
        }
        std::fs::write(&path, &bytes).unwrap();
        let (a, b) = if which == 0 { (Some(dir.as_path()), None) } else { (None, Some(dir.as_path())) };
        let r = loads_without_panic(a, b);
        let _ = std::fs::remove_dir_all(&dir);
        prop_assert!(r.is_ok(), "damaged weights panicked: {}", r.unwrap_err());
    }
}

/// Regression: a spec listing a layer 10¹¹ wide aborted every loader with an allocation
/// failure, since the network was built before the weights were read; the spec is now
/// checked against the weights file's header first.
#[test]
fn a_spec_with_a_huge_layer_is_refused_before_anything_is_allocated() {
    let huge = Value::from(100_000_000_000u64);
    let (phi, rho) = models();
    let (q, actor) = agents();
    for (model, file, pointer) in [
        (phi, "embedding.json", "/network/sizes/1"),
        (rho, "dynamics.json", "/network/head/sizes/1"),
        (q, "agent.json", "/network/sizes/1"),
        (actor, "agent.json", "/network/sizes/1"),
    ] {
        let dir = tmp(&format!(
            "huge-{}",
            model.file_name().unwrap().to_string_lossy()
        ));
        copy_dir(model, &dir);
        let path = dir.join(file);
        let mut v: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        *v.pointer_mut(pointer)
            .unwrap_or_else(|| panic!("{file} has {pointer}")) = huge.clone();
        std::fs::write(&path, v.to_string()).unwrap();
        let e = match file {
            "embedding.json" => Embedding::load(&dir).map(|_| ()),
            "dynamics.json" => LatentDynamics::load(&dir).map(|_| ()),
            _ => load_policy(&dir).map(|_| ()),
        }
        .unwrap_err()
        .to_string();
        assert!(e.contains("shape") || e.contains("tensor"), "{file}: {e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
