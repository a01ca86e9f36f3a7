//! The chain (`mad::chain`): `run` writes each stage's output to its named place, tells
//! its hooks of every stage in order, gives the numbers its stages give when called one by
//! one, and stops where a hook fails.

use mad::chain::{
    self, ChainConfig, CollectionConfig, Collector, HookError, Hooks, PlanEvalConfig, PlanThrough,
    Progress, Stage, StageOutput,
};
use mad::dynamics::{DynamicsConfig, DynamicsPreset};
use mad::embedding::{EmbeddingConfig, Preset};
use mad::envs::EnvId;
use mad::eval::Budget;
use mad::planner::PlannerConfig;
use mad::run::RunDir;
use mad::MadError;
use std::path::PathBuf;

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("mad-chain-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A small chain on KeyDoor-v0.
fn config() -> ChainConfig {
    let mut embedding = EmbeddingConfig::preset(Preset::Quick);
    embedding.hidden = vec![16];
    embedding.embedding_dim = 8;
    embedding.schedule.steps = 200;
    embedding.schedule.checkpoint_every = None;
    let mut dynamics = DynamicsConfig::preset(DynamicsPreset::Quick);
    dynamics.schedule.steps = 100;
    dynamics.schedule.checkpoint_every = None;
    ChainConfig {
        env: EnvId::KeyDoorV0,
        collection: CollectionConfig {
            collector: Collector::Random.config(),
            n_episodes: 8,
            max_steps: Some(30),
            discretize: None,
        },
        embedding,
        measure_embedding: true,
        dynamics,
        evaluation: PlanEvalConfig {
            planner: PlannerConfig::default(),
            through: PlanThrough::Dynamics,
            budget: Budget::Episodes(4),
        },
        seed: 3,
    }
}

/// What a caller heard, in order; fails in `fail_after`'s finish.
#[derive(Default)]
struct Log {
    events: Vec<String>,
    fail_after: Option<Stage>,
}

impl Hooks for Log {
    fn started(&mut self, stage: Stage) {
        self.events.push(format!("start {stage}"));
    }
    fn progress(&mut self, progress: Progress<'_>) {
        let what = match progress {
            Progress::Collect { .. } => "collect",
            Progress::Embed(_) => "embed",
            Progress::Dynamics { .. } => "dynamics",
            Progress::Evaluate { .. } => "evaluate",
        };
        if self.events.last().map(String::as_str) != Some(what) {
            self.events.push(what.to_string());
        }
    }
    fn finished(&mut self, output: StageOutput<'_>) -> Result<(), HookError> {
        self.events.push(format!("finish {}", output.stage()));
        if self.fail_after == Some(output.stage()) {
            return Err("the caller's figure failed".into());
        }
        Ok(())
    }
}

#[test]
fn run_writes_every_stage_in_its_place_and_tells_the_hooks_in_order() {
    let d = temp("run");
    let mut log = Log::default();
    let out = chain::run(&config(), &d, &mut log).unwrap();
    assert_eq!(
        log.events,
        [
            "start collect",
            "collect",
            "finish collect",
            "start embedding",
            "embed",
            "finish embedding",
            "start dynamics",
            "dynamics",
            "finish dynamics",
            "start plan",
            "evaluate",
            "finish plan"
        ]
    );
    for path in [
        chain::DATA_FILE.to_string(),
        format!("{}/weights.safetensors", chain::EMBEDDING_DIR),
        format!("{}/weights.safetensors", chain::DYNAMICS_DIR),
        format!("{}/{}", chain::PLAN_DIR, chain::EPISODES_FILE),
        format!("{}/{}", chain::PLAN_DIR, chain::SUMMARY_FILE),
    ] {
        assert!(d.join(&path).is_file(), "{path} missing");
    }
    assert_eq!(out.collected.dataset.n_trajectories(), 8);
    assert!(out.embedded.quality.is_some(), "KeyDoor has an exact MAD");
    assert_eq!(out.plan.report.plan_dist.episodes, 4);
    assert_eq!(out.plan.plan_dist.len(), 4);
    assert_eq!(out.plan.random.len(), 4);
    let csv = std::fs::read_to_string(d.join(chain::PLAN_DIR).join(chain::EPISODES_FILE)).unwrap();
    assert_eq!(csv.lines().count(), 1 + 8, "{csv}");
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn the_stages_called_one_by_one_give_the_chains_numbers() {
    let c = config();
    let d = temp("whole");
    let whole = chain::run(&c, &d, &mut ()).unwrap();

    let parts = temp("parts");
    let collected = chain::collect(&c.env, &c.collection, c.seed, |_, _| {}).unwrap();
    assert_eq!(collected.dataset, whole.collected.dataset);
    let reference = mad::embedding::eval::Reference::exact(&c.env).unwrap();
    let mut embedded = chain::embed(
        &collected.dataset,
        &c.embedding,
        c.seed,
        RunDir::fresh(&parts.join("phi")).unwrap(),
        Some(&reference),
        |_| {},
    )
    .unwrap();
    assert_eq!(
        std::fs::read(parts.join("phi/weights.safetensors")).unwrap(),
        std::fs::read(d.join("embedding/weights.safetensors")).unwrap()
    );
    assert_eq!(
        serde_json::to_value(&embedded.quality).unwrap(),
        serde_json::to_value(&whole.embedded.quality).unwrap()
    );
    let rho = chain::dynamics(
        &collected.dataset,
        &mut embedded.summary.embedding,
        &c.dynamics,
        c.seed,
        RunDir::fresh(&parts.join("rho")).unwrap(),
        |_, _| {},
    )
    .unwrap();
    assert_eq!(
        std::fs::read(parts.join("rho/weights.safetensors")).unwrap(),
        std::fs::read(d.join("dynamics/weights.safetensors")).unwrap()
    );
    let plan = chain::evaluate(
        &c.env,
        embedded.summary.embedding,
        rho.model,
        &c.evaluation,
        Some(&collected.dataset),
        c.seed,
        None,
        |_, _| {},
    )
    .unwrap();
    assert_eq!(plan.report, whole.plan.report);
    assert_eq!(plan.plan_dist, whole.plan.plan_dist);
    std::fs::remove_dir_all(&d).unwrap();
    std::fs::remove_dir_all(&parts).unwrap();
}

#[test]
fn a_failing_hook_stops_the_chain_after_its_stage() {
    let d = temp("hook");
    let mut log = Log {
        fail_after: Some(Stage::Embed),
        ..Log::default()
    };
    let err = chain::run(&config(), &d, &mut log).unwrap_err();
    assert!(
        matches!(
            err,
            MadError::Hook {
                stage: "embedding",
                ..
            }
        ),
        "{err}"
    );
    assert_eq!(log.events.last().unwrap(), "finish embedding");
    assert!(d.join("embedding/weights.safetensors").is_file());
    assert!(
        !d.join(chain::DYNAMICS_DIR).exists(),
        "ρ ran after the failure"
    );
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn plan_dist_refuses_an_embedding_of_another_env() {
    let c = config();
    let d = temp("other-env");
    let out = chain::run(&c, &d, &mut ()).unwrap();
    let err = chain::evaluate(
        &EnvId::GridWorldV0,
        out.embedded.summary.embedding,
        out.dynamics.model,
        &c.evaluation,
        None,
        0,
        None,
        |_, _| {},
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("trained on KeyDoor-v0 data, not GridWorld-v0"),
        "{err}"
    );
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn the_papers_collectors_are_learning_agents_on_classic_control_only() {
    assert_eq!(Collector::paper(&EnvId::MountainCarV0), Collector::Ddqn);
    assert_eq!(Collector::paper(&EnvId::PendulumV0), Collector::Ddpg);
    assert_eq!(Collector::paper(&EnvId::GridWorldV0), Collector::Random);
    // Random actions on Sawyer's Box space are discretized for planning; Pendulum's DDPG
    // keeps its continuous actions.
    let sawyer =
        CollectionConfig::for_planning(&EnvId::SawyerReachXyzV0, Collector::Random, 5, None)
            .unwrap();
    assert_eq!(
        sawyer.discretize,
        Some(mad::envs::discretize::SAWYER_DEFAULT_BINS)
    );
    let pendulum =
        CollectionConfig::for_planning(&EnvId::PendulumV0, Collector::Ddpg, 5, None).unwrap();
    assert_eq!(pendulum.discretize, None);
}
