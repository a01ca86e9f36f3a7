//! The graph planner (`mad::planner::graph`) with a trained φ and ρ: in the four-rooms map,
//! whose walls give Algorithm 1's d̂ local minima at the doorways, it reaches far more goals
//! than Algorithm 1 on the same φ, ρ, starts and goals; it is deterministic for a seed; its
//! figures add up; and a graph config without data, or with settings out of range, is
//! refused naming what to change.

use mad::chain::{self, CollectionConfig, Collector, PlanEvalConfig, PlanThrough};
use mad::data::Dataset;
use mad::dynamics::{DynamicsConfig, DynamicsPreset, LatentDynamics};
use mad::embedding::{Embedding, EmbeddingConfig, Preset};
use mad::envs::{EnvId, GoalEnv};
use mad::eval::Budget;
use mad::limits::MAX_WAYPOINTS;
use mad::planner::graph::{EdgeRule, GraphConfig};
use mad::planner::{PlanDistPolicy, PlannerConfig, PlannerPreset};
use mad::policy::{EpisodeStart, Policy};
use mad::run::RunDir;
use mad::seed::{stream, Stream};
use mad::settings::Overrides;
use std::path::PathBuf;
use std::sync::OnceLock;

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("mad-graph-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The four-rooms map.
fn four_rooms() -> EnvId {
    format!(
        "grid:{}/../../maps/four_rooms.txt",
        env!("CARGO_MANIFEST_DIR")
    )
    .parse()
    .unwrap()
}

/// `mad demo`'s chain on four rooms at seed 0 (100 random trajectories of 200 steps, the
/// quick φ for 3000 steps, the quick ρ for 1000), made once.
fn trained() -> &'static (EnvId, Dataset, Embedding, LatentDynamics) {
    static TRAINED: OnceLock<(EnvId, Dataset, Embedding, LatentDynamics)> = OnceLock::new();
    TRAINED.get_or_init(|| {
        let env = four_rooms();
        let collection =
            CollectionConfig::for_planning(&env, Collector::Random, 100, Some(200)).unwrap();
        let data = chain::collect(&env, &collection, 0, |_, _| {})
            .unwrap()
            .dataset;
        let d = temp("trained");
        let mut embedding = EmbeddingConfig::preset(Preset::Quick);
        embedding.schedule.steps = 3000;
        embedding.schedule.checkpoint_every = None;
        let mut phi = chain::embed(
            &data,
            &embedding,
            0,
            RunDir::fresh(&d.join("phi")).unwrap(),
            None,
            |_| {},
        )
        .unwrap()
        .summary
        .embedding;
        let mut dynamics = DynamicsConfig::preset(DynamicsPreset::Quick);
        dynamics.schedule.steps = 1000;
        dynamics.schedule.checkpoint_every = None;
        let rho = chain::dynamics(
            &data,
            &mut phi,
            &dynamics,
            0,
            RunDir::fresh(&d.join("rho")).unwrap(),
            |_, _| {},
        )
        .unwrap()
        .model;
        std::fs::remove_dir_all(&d).unwrap();
        (env, data, phi, rho)
    })
}

fn evaluate(planner: PlannerConfig, episodes: usize) -> chain::PlanOutcome {
    let (env, data, phi, rho) = trained();
    let config = PlanEvalConfig {
        planner,
        through: PlanThrough::Dynamics,
        budget: Budget::Episodes(episodes),
    };
    chain::evaluate(
        env,
        phi.clone(),
        rho.clone(),
        &config,
        Some(data),
        0,
        None,
        |_, _| {},
    )
    .unwrap()
}

#[test]
fn the_graph_planner_walks_around_the_walls_algorithm_1_stops_at() {
    // Measured with these φ and ρ (`mad demo --env grid:maps/four_rooms.txt --seed 0`,
    // 1000 episodes): Algorithm 1 62.4%, the graph planner 99–100%
    // (/work/notes/graph-results.md). 300 episodes here.
    let paper = evaluate(PlannerConfig::default(), 300);
    let graph = evaluate(PlannerPreset::Graph.config("grid:x"), 300);
    let (p, g) = (
        paper.report.plan_dist.success_rate.unwrap(),
        graph.report.plan_dist.success_rate.unwrap(),
    );
    assert!(
        p < 0.75,
        "Algorithm 1 reached {p}: the walls no longer stop it"
    );
    assert!(
        g >= p + 0.25,
        "the graph planner {g} against Algorithm 1 {p}"
    );
    // The same starts and goals, and shorter successful episodes on average.
    assert_eq!(
        paper.plan_dist.iter().map(|r| &r.goal).collect::<Vec<_>>(),
        graph.plan_dist.iter().map(|r| &r.goal).collect::<Vec<_>>()
    );
    assert!(
        graph.report.plan_dist.length.unwrap().mean < paper.report.plan_dist.length.unwrap().mean
    );
    // The figures: every free cell is a waypoint (94 states), the edges trust about two
    // steps, and the decisions add up; the graph was used, and every goal had a route.
    let stats = graph.report.graph.unwrap();
    assert_eq!(stats.build.waypoints, 94);
    assert!(stats.build.step.unwrap() > 0.0);
    let d = stats.decisions;
    assert_eq!(
        d.decisions,
        d.to_waypoint + d.near_goal + d.no_detour + d.last_waypoint + d.no_path
    );
    assert_eq!(d.decisions, graph.report.plan_dist.env_steps);
    assert!(d.to_waypoint > d.decisions / 20, "{d:?}");
    assert_eq!(d.no_path, 0, "{d:?}");
    // SoRB's test would have headed straight on (all but rounding's share of) the
    // decisions with a route: the L1 head keeps the triangle inequality.
    let with_route = d.to_waypoint + d.no_detour + d.last_waypoint;
    assert!(d.straight_no_longer <= with_route);
    assert!(
        d.straight_no_longer as f64 >= 0.99 * with_route as f64,
        "{d:?}"
    );
    assert!(paper.report.graph.is_none());
    let json = serde_json::to_value(&paper.report).unwrap();
    assert!(json.get("graph").is_none() && json["planner"].get("graph").is_none());
    let json = serde_json::to_value(&graph.report).unwrap();
    assert!(json["graph"]["build"]["waypoints"] == 94);
}

#[test]
fn the_same_seed_gives_the_same_graph_and_the_same_actions() {
    let (env, data, phi, rho) = trained();
    let config = PlannerPreset::Graph.config(&env.name());
    let build = |seed: u64| {
        PlanDistPolicy::with_dataset(
            config,
            phi.clone(),
            rho.clone(),
            data,
            &mut stream(seed, Stream::Graph),
        )
        .unwrap()
    };
    let (mut a, mut b) = (build(3), build(3));
    assert_eq!(
        a.graph().unwrap().waypoint_rows(),
        b.graph().unwrap().waypoint_rows()
    );
    assert_eq!(a.graph().unwrap().graph(), b.graph().unwrap().graph());
    let world = env.make().unwrap();
    let (mut ra, mut rb) = (stream(5, Stream::Policy), stream(5, Stream::Policy));
    let mut goals = stream(7, Stream::Eval);
    for _ in 0..10 {
        let goal = world.sample_goal(&mut goals);
        let start = EpisodeStart {
            goal: Some(&goal),
            max_steps: None,
        };
        a.start_episode(&start).unwrap();
        b.start_episode(&start).unwrap();
        for row in (0..data.n_rows()).step_by(997) {
            let obs = data.observation(row);
            assert_eq!(a.act(obs, &mut ra).unwrap(), b.act(obs, &mut rb).unwrap());
        }
    }
    assert_eq!(a.graph_stats(), b.graph_stats());
    // Another seed draws other candidates (four rooms' 94 states are all waypoints
    // either way, in another order).
    let c = build(4);
    assert_ne!(
        a.graph().unwrap().waypoint_rows(),
        c.graph().unwrap().waypoint_rows()
    );
}

#[test]
fn the_subgoal_is_the_waypoint_row_each_decision_aimed_at() {
    let (env, data, phi, rho) = trained();
    let config = PlannerPreset::Graph.config(&env.name());
    let mut policy = PlanDistPolicy::with_dataset(
        config,
        phi.clone(),
        rho.clone(),
        data,
        &mut stream(3, Stream::Graph),
    )
    .unwrap();
    let rows = policy.graph().unwrap().waypoint_rows().to_vec();
    let world = env.make().unwrap();
    let (mut rng, mut goals) = (stream(5, Stream::Policy), stream(7, Stream::Eval));
    let (mut aimed, mut straight) = (0, 0);
    for _ in 0..10 {
        let goal = world.sample_goal(&mut goals);
        let start = EpisodeStart {
            goal: Some(&goal),
            max_steps: None,
        };
        policy.start_episode(&start).unwrap();
        assert_eq!(
            policy.graph().unwrap().subgoal(),
            None,
            "a new episode has no subgoal yet"
        );
        for row in (0..data.n_rows()).step_by(997) {
            let before = policy.graph_stats().unwrap().decisions.to_waypoint;
            policy.act(data.observation(row), &mut rng).unwrap();
            let after = policy.graph_stats().unwrap().decisions.to_waypoint;
            match policy.graph().unwrap().subgoal() {
                Some(w) => {
                    assert_eq!(after, before + 1, "a subgoal without a waypoint decision");
                    assert!(rows.contains(&w), "subgoal row {w} is not a waypoint's");
                    aimed += 1;
                }
                None => {
                    assert_eq!(after, before, "a waypoint decision without its subgoal");
                    straight += 1;
                }
            }
        }
    }
    assert!(
        aimed > 0 && straight > 0,
        "aimed {aimed}, straight {straight}"
    );
}

#[test]
fn a_graph_config_without_data_or_with_settings_out_of_range_is_refused() {
    let (env, data, phi, rho) = trained();
    let graph = PlannerPreset::Graph.config(&env.name());
    let e = PlanDistPolicy::new(graph, phi.clone(), rho.clone())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("`planner.graph`") && e.contains("dataset"),
        "{e}"
    );
    let config = PlanEvalConfig {
        planner: graph,
        through: PlanThrough::Dynamics,
        budget: Budget::Episodes(1),
    };
    let e = chain::evaluate(
        env,
        phi.clone(),
        rho.clone(),
        &config,
        None,
        0,
        None,
        |_, _| {},
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("dataset"), "{e}");
    // Through the simulator there is no graph.
    let simulator = PlanEvalConfig {
        through: PlanThrough::Simulator,
        ..config
    };
    let e = chain::evaluate(
        env,
        phi.clone(),
        rho.clone(),
        &simulator,
        Some(data),
        0,
        None,
        |_, _| {},
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("`planner.graph`"), "{e}");

    // Settings out of range, named by the flag that gave them.
    let resolve = |setting: &str, value: serde_json::Value| {
        let o = Overrides::none()
            .set(setting, Some(value.clone()), |v| format!("--flag {v}"))
            .unwrap();
        PlannerConfig::resolve(PlannerPreset::Graph, &rho.spec, &o)
    };
    for (setting, value, named) in [
        (
            "planner.graph.n_waypoints",
            serde_json::json!(0),
            "planner.graph.n_waypoints",
        ),
        (
            "planner.graph.n_waypoints",
            serde_json::json!(MAX_WAYPOINTS + 1),
            "mad::limits",
        ),
        (
            "planner.graph.edges",
            serde_json::json!({"kind": "radius", "max": -1.0}),
            "planner.graph.edges.max",
        ),
        (
            "planner.graph.edges",
            serde_json::json!({"kind": "nearest", "k": 0}),
            "planner.graph.edges.k",
        ),
        (
            "planner.graph.detour",
            serde_json::json!(-0.5),
            "planner.graph.detour",
        ),
        (
            "planner.graph.edges",
            serde_json::json!({"kind": "nowhere"}),
            "nowhere",
        ),
    ] {
        let e = resolve(setting, value.clone()).unwrap_err().to_string();
        assert!(
            e.contains(named) && e.contains("--flag"),
            "{setting} = {value}: {e}"
        );
    }
    // The edge rule merges as a tagged choice: a new kind brings its own fields only.
    let radius = resolve(
        "planner.graph.edges",
        serde_json::json!({"kind": "radius", "max": 3.0}),
    )
    .unwrap();
    assert_eq!(radius.graph.unwrap().edges, EdgeRule::Radius { max: 3.0 });

    // A dataset of another env.
    let keydoor = chain::collect(
        &EnvId::KeyDoorV0,
        &CollectionConfig::for_planning(&EnvId::KeyDoorV0, Collector::Random, 2, Some(10)).unwrap(),
        0,
        |_, _| {},
    )
    .unwrap()
    .dataset;
    let e = PlanDistPolicy::with_dataset(
        graph,
        phi.clone(),
        rho.clone(),
        &keydoor,
        &mut stream(0, Stream::Graph),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("KeyDoor-v0"), "{e}");

    // A rule that joins no two waypoints: refused, where it used to plan straight to the
    // goal under the graph's name (cube-single's 28-D states under the 1.75-step radius).
    let mut edgeless = graph;
    edgeless.graph = Some(GraphConfig {
        edges: EdgeRule::Radius { max: 1e-6 },
        ..graph.graph.unwrap()
    });
    let e = PlanDistPolicy::with_dataset(
        edgeless,
        phi.clone(),
        rho.clone(),
        data,
        &mut stream(0, Stream::Graph),
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("`planner.graph.edges`") && e.contains("joins none") && e.contains("nearest"),
        "{e}"
    );
}

#[test]
fn configs_without_a_graph_serialize_as_before() {
    // Sweep manifests and summaries key runs by these bytes.
    assert_eq!(
        serde_json::to_string(&PlannerConfig::default()).unwrap(),
        r#"{"n_sequences":20,"horizon":5,"selection":{"kind":"argmin"},"without_replacement":false}"#
    );
    let old: PlannerConfig = serde_json::from_str(
        r#"{"n_sequences":20,"horizon":5,"selection":{"kind":"argmin"},"without_replacement":false}"#,
    )
    .unwrap();
    assert_eq!(old, PlannerConfig::default());
    let graph = PlannerPreset::Graph.config("GridWorld-v0");
    assert_eq!(
        PlannerConfig {
            graph: None,
            cem: None,
            ..graph
        },
        PlannerConfig::default(),
        "the graph preset is the paper's planner with a graph"
    );
    let json = serde_json::to_string(&graph).unwrap();
    assert_eq!(serde_json::from_str::<PlannerConfig>(&json).unwrap(), graph);
    assert_eq!(graph.graph, Some(GraphConfig::default()));
}

#[test]
fn patience_drops_a_waypoint_the_agent_stops_nearing_and_never_acts_when_unreached() {
    let with = |patience: Option<usize>| {
        let mut config = PlannerPreset::Graph.config("grid:x");
        config.graph.as_mut().unwrap().patience = patience;
        evaluate(config, 100)
    };
    let (plain, lenient, strict) = (with(None), with(Some(1_000_000)), with(Some(1)));
    // A patience never reached changes nothing, to the action.
    assert_eq!(
        plain
            .plan_dist
            .iter()
            .map(|r| (&r.goal, r.length, r.success))
            .collect::<Vec<_>>(),
        lenient
            .plan_dist
            .iter()
            .map(|r| (&r.goal, r.length, r.success))
            .collect::<Vec<_>>()
    );
    assert_eq!(lenient.report.graph.unwrap().decisions.dropped, 0);
    // At one decision, waypoints are dropped (a step along a wall or a doorway's corner
    // that does not bring s nearer), and the decisions still add up to the env steps.
    let d = strict.report.graph.unwrap().decisions;
    assert!(d.dropped > 0, "{d:?}");
    assert_eq!(
        d.decisions,
        d.to_waypoint + d.near_goal + d.no_detour + d.last_waypoint + d.no_path
    );
    assert_eq!(d.decisions, strict.report.plan_dist.env_steps);
}

#[test]
fn a_speed_limit_keeps_only_the_edges_the_datas_own_pace_covers() {
    use mad::planner::speed::SpeedLimit;
    let (_, data, phi, rho) = trained();
    // A radius of 4 steps: d̂ puts some pairs nearer than the steps between them.
    let build = |speed_limit: Option<f64>| {
        let config = PlannerConfig {
            graph: Some(GraphConfig {
                edges: EdgeRule::Steps { max: 4.0 },
                speed_limit,
                ..GraphConfig::default()
            }),
            ..PlannerConfig::default()
        };
        PlanDistPolicy::with_dataset(
            config,
            phi.clone(),
            rho.clone(),
            data,
            &mut stream(0, Stream::Graph),
        )
        .unwrap()
    };
    // The data's pace per dimension, measured as the planner does (every transition).
    let rows: Vec<usize> = (0..data.n_trajectories())
        .flat_map(|k| {
            let r = data.rows(k);
            r.start..r.end - 1
        })
        .collect();
    let pace = SpeedLimit::measure(data, &rows, 1.0);
    let too_fast = |policy: &PlanDistPolicy| {
        let graph = policy.graph().unwrap();
        let step = graph.stats().build.step.unwrap();
        let at = graph.waypoint_rows();
        let mut n = 0;
        for (u, out) in graph.graph().out_edges().iter().enumerate() {
            for &(v, w) in out {
                let (a, b) = (data.observation(at[u]), data.observation(at[v as usize]));
                n += usize::from(!pace.within(a, b, w / step));
            }
        }
        n
    };
    let free = build(None);
    let limited = build(Some(1.0));
    assert!(
        too_fast(&free) > 0,
        "without a limit some edges outpace the data (else this test shows nothing)"
    );
    assert_eq!(
        too_fast(&limited),
        0,
        "every edge kept is within the data's pace"
    );
    let stats = limited.graph().unwrap().stats().build;
    assert!(stats.dropped_edges > 0 && stats.edges > 0, "{stats:?}");
    assert_eq!(
        limited.graph().unwrap().stats().build.waypoints,
        free.graph().unwrap().stats().build.waypoints
    );
}
