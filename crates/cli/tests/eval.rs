//! `mad gcsl train` and `mad eval` through the real binary: several policies on the same
//! goals, their summary keyed by label, and bad policy specs.

mod common;

use common::{dir, fails, ok, s, train_quick_phi_rho};

#[test]
fn eval_compares_policies_on_the_same_goals() {
    let d = dir("eval");
    let data = d.join("grid.npz");
    ok(&[
        "collect",
        "--env",
        "GridWorld-v0",
        "--episodes",
        "30",
        "--max-steps",
        "100",
        "--out",
        s(&data),
    ]);
    let (phi, rho, gcsl) = (d.join("phi"), d.join("rho"), d.join("gcsl"));
    train_quick_phi_rho(&data, &phi, &rho, "300", "200");
    let out = ok(&[
        "gcsl",
        "train",
        "--data",
        s(&data),
        "--out",
        s(&gcsl),
        "--preset",
        "quick",
        "--steps",
        "300",
        "--variant",
        "tvp",
    ]);
    assert!(
        out.contains("trained GCSL-TVP on GridWorld-v0 for 300 steps"),
        "{out}"
    );
    assert!(gcsl.join("gcsl.json").is_file() && gcsl.join("weights.safetensors").is_file());

    let report = d.join("report");
    let plan = format!("plan-dist:{},{}", s(&phi), s(&rho));
    let authors = format!("plan-dist-authors:{},{}", s(&phi), s(&rho));
    let graph = format!("graph=plan-dist:{},{},graph,{}", s(&phi), s(&rho), s(&data));
    let tvp = format!("gcsl:{}", s(&gcsl));
    let greedy = format!("tvp_greedy=gcsl:{},greedy", s(&gcsl));
    let out = ok(&[
        "eval",
        "--env",
        "GridWorld-v0",
        "--policy",
        &plan,
        "--policy",
        &tvp,
        "--policy",
        &greedy,
        "--policy",
        &authors,
        "--policy",
        &graph,
        "--policy",
        "random",
        "--episodes",
        "20",
        "--seed",
        "4",
        "--out",
        s(&report),
    ]);
    assert!(
        out.contains("6 policies on the same starts and goals"),
        "{out}"
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(report.join("summary.json")).unwrap())
            .unwrap();
    for label in [
        "plan_dist",
        "plan_dist_authors",
        "graph",
        "gcsl",
        "tvp_greedy",
        "random",
    ] {
        let e = &summary[label];
        assert!(
            e["success"].is_number() && e["final_distance"]["mean"].is_number(),
            "{label}: {e}"
        );
    }
    assert_eq!(summary["tvp_greedy"]["kind"], "gcsl");
    let csv = std::fs::read_to_string(report.join("episodes.csv")).unwrap();
    let goals = |label: &str| -> Vec<String> {
        csv.lines()
            .filter(|l| l.starts_with(&format!("{label},")))
            .map(|l| l.rsplit(',').take(2).collect::<Vec<_>>().join("|"))
            .collect()
    };
    assert_eq!(goals("plan_dist").len(), 20);
    assert_eq!(
        goals("plan_dist"),
        goals("random"),
        "the same starts and goals"
    );
    assert_eq!(goals("gcsl"), goals("tvp_greedy"));
    assert!(report.join("curves.png").is_file() && report.join("curves.svg").is_file());

    // The graph planner's expected costs over jumps, from `mad plan eval --jumps`: the
    // setting reaches the planner, and the grid's random walk has no jump to model.
    let out = ok(&[
        "plan",
        "eval",
        "--env",
        "GridWorld-v0",
        "--embedding",
        s(&phi),
        "--dynamics",
        s(&rho),
        "--planner",
        "graph",
        "--jumps",
        "--data",
        s(&data),
        "--episodes",
        "5",
        "--seed",
        "0",
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["planner"]["graph"]["jumps"], true, "{v}");
    let build = &v["graph"]["build"];
    assert!(
        build["jumps_found"] == 0 && build["jump_waypoints"] == 0 && build["dropped_edges"] == 0,
        "{v}"
    );

    // Bad specs name what is wrong.
    let err = fails(&["eval", "--env", "GridWorld-v0", "--policy", "oracle"]);
    assert!(err.contains("unknown kind"), "{err}");
    let err = fails(&["eval", "--env", "GridWorld-v0", "--policy", "plan-dist"]);
    assert!(err.contains("expected plan-dist:PHI_DIR,RHO_DIR"), "{err}");
    let no_data = format!("plan-dist:{},{},graph", s(&phi), s(&rho));
    let err = fails(&["eval", "--env", "GridWorld-v0", "--policy", &no_data]);
    assert!(
        err.contains("expected plan-dist:PHI_DIR,RHO_DIR,graph,DATA"),
        "{err}"
    );
    let err = fails(&["eval", "--env", "KeyDoor-v0", "--policy", &tvp]);
    assert!(
        err.contains("trained on GridWorld-v0, not KeyDoor-v0"),
        "{err}"
    );
    let err = fails(&[
        "eval",
        "--env",
        "GridWorld-v0",
        "--policy",
        "random",
        "--policy",
        "random",
    ]);
    assert!(err.contains("used twice"), "{err}");
    let err = fails(&[
        "eval",
        "--env",
        "GridWorld-v0",
        "--policy",
        &format!("gcsl:{},fast", s(&gcsl)),
    ]);
    assert!(err.contains("not sample or greedy"), "{err}");
    // Extra arguments, and a directory of another kind than the spec names.
    let err = fails(&[
        "eval",
        "--env",
        "GridWorld-v0",
        "--policy",
        &format!("gcsl:{},greedy,{}", s(&gcsl), s(&phi)),
    ]);
    assert!(err.contains("where gcsl takes at most 2"), "{err}");
    let err = fails(&[
        "eval",
        "--env",
        "GridWorld-v0",
        "--policy",
        &format!("plan-dist:{},{}", s(&rho), s(&phi)),
    ]);
    assert!(
        err.contains("holds a dynamics model (ρ), not an embedding (φ)"),
        "{err}"
    );
    let err = fails(&[
        "eval",
        "--env",
        "GridWorld-v0",
        "--policy",
        &format!("ddqn:{}", s(&gcsl)),
    ]);
    assert!(
        err.contains("holds a GCSL policy, not a DDQN agent"),
        "{err}"
    );
    let err = fails(&[
        "gcsl",
        "train",
        "--data",
        s(&d.join("none.npz")),
        "--out",
        s(&d.join("x")),
    ]);
    assert!(err.contains("none.npz"), "{err}");
}

/// `mad plan eval --planner cem` on Sawyer's raw actions, its flags named, and refused
/// where it cannot plan (a discrete ρ) or was not asked for.
#[test]
fn the_cross_entropy_planner_plans_box_actions_and_its_flags_need_it() {
    let d = dir("cem");
    let data = d.join("saw.npz");
    ok(&[
        "collect",
        "--env",
        "SawyerReachXYZ-v0",
        "--episodes",
        "20",
        "--out",
        s(&data),
    ]);
    let (phi, rho) = (d.join("phi"), d.join("rho"));
    train_quick_phi_rho(&data, &phi, &rho, "300", "200");
    let base = [
        "plan",
        "eval",
        "--env",
        "SawyerReachXYZ-v0",
        "--embedding",
        s(&phi),
        "--dynamics",
        s(&rho),
        "--episodes",
        "2",
    ];
    let out = ok(&[
        &base[..],
        &["--planner", "cem", "--population", "16", "--json"],
    ]
    .concat());
    let report: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(report["planner"]["cem"]["population"], 16, "{report}");
    assert_eq!(report["plan_dist"]["episodes"], 2);
    let e = fails(&[&base[..], &["--population", "16"]].concat());
    assert!(e.contains("add --planner cem"), "{e}");
    let e = fails(&[&base[..], &["--planner", "cem", "--elites", "100"]].concat());
    assert!(
        e.contains("--elites 100") && e.contains("planner.cem.elites"),
        "{e}"
    );
    // Dataset guidance reads the data φ and ρ were trained on, and only with it.
    let out = ok(&[
        &base[..],
        &[
            "--planner",
            "cem",
            "--guide",
            "8",
            "--data",
            s(&data),
            "--json",
        ],
    ]
    .concat());
    let report: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(report["planner"]["cem"]["guide"], 8, "{report}");
    let e = fails(&[&base[..], &["--planner", "cem", "--guide", "8"]].concat());
    assert!(e.contains("give --data FILE"), "{e}");
    let e = fails(&[&base[..], &["--guide", "8"]].concat());
    assert!(e.contains("add --planner cem"), "{e}");
}

#[test]
fn plan_expected_prints_the_stochastic_check_and_refuses_an_empty_run() {
    let out = ok(&[
        "plan",
        "expected",
        "--data-episodes",
        "300",
        "--episodes",
        "300",
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    // MAD is 4 steps through the teleporter; the expected distance is about 10.
    assert_eq!(v["true_mad"], 4.0);
    let (truth, estimate) = (
        v["true_expected"].as_f64().unwrap(),
        v["estimated_expected"].as_f64().unwrap(),
    );
    assert!((estimate - truth).abs() < 0.1 * truth, "{v}");
    assert!(
        v["expected_policy_steps"].as_f64().unwrap() < v["mad_policy_steps"].as_f64().unwrap(),
        "{v}"
    );
    let text = ok(&[
        "plan",
        "expected",
        "--data-episodes",
        "300",
        "--episodes",
        "50",
    ]);
    assert!(
        text.contains("expected (SSP)") && text.contains("optimistic (MAD)"),
        "{text}"
    );
    let e = fails(&["plan", "expected", "--episodes", "0"]);
    assert!(e.contains("at least one episode"), "{e}");
}

/// `mad gcsl train --preset ogbench` (OGBench's GCBC: a Gaussian head on raw actions)
/// trains on Pendulum's Box actions and is evaluated by `mad eval`; on a discrete space it
/// is refused naming the head.
#[test]
fn ogbench_s_gcbc_trains_a_gaussian_head_and_is_refused_on_discrete_actions() {
    let d = dir("gcbc");
    let (pendulum, grid) = (d.join("pendulum.npz"), d.join("grid.npz"));
    for (env, out) in [("Pendulum-v0", &pendulum), ("GridWorld-v0", &grid)] {
        ok(&[
            "collect",
            "--env",
            env,
            "--episodes",
            "4",
            "--max-steps",
            "50",
            "--out",
            s(out),
        ]);
    }
    let small = d.join("small.json");
    std::fs::write(&small, r#"{"hidden": [32, 32], "batch_size": 64}"#).unwrap();
    let model = d.join("gcbc");
    let train = |data: &std::path::Path, out: &std::path::Path| {
        [
            "gcsl",
            "train",
            "--data",
            s(data),
            "--out",
            s(out),
            "--preset",
            "ogbench",
            "--config",
            s(&small),
            "--steps",
            "50",
        ]
        .map(str::to_string)
    };
    let args = train(&pendulum, &model);
    ok(&args.iter().map(String::as_str).collect::<Vec<_>>());
    let spec: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(model.join("gcsl.json")).unwrap()).unwrap();
    assert_eq!(spec["head"], "gaussian", "{spec}");
    assert_eq!(
        spec["action_box"],
        serde_json::json!([[-2.0], [2.0]]),
        "{spec}"
    );
    let out = ok(&[
        "eval",
        "--env",
        "Pendulum-v0",
        "--policy",
        &format!("gcsl:{}", s(&model)),
        "--episodes",
        "2",
        "--json",
    ]);
    assert!(out.contains("\"episodes\""), "{out}");
    let args = train(&grid, &d.join("grid-gcbc"));
    let err = fails(&args.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(err.contains("head") && err.contains("discrete"), "{err}");
}
