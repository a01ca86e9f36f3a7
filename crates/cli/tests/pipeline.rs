//! The main job as a user runs it: `mad demo` end to end (small settings), and
//! `mad dynamics train` / `mad plan eval` with their bad inputs.

mod common;
use common::{dir, fails, mad, ok, s};

#[test]
fn demo_runs_the_whole_chain_and_writes_every_artifact() {
    let out = dir("demo");
    let text = ok(&[
        "demo",
        "--out",
        s(&out),
        "--episodes",
        "30",
        "--max-steps",
        "150",
        "--embed-steps",
        "800",
        "--dynamics-steps",
        "300",
        "--eval-episodes",
        "40",
    ]);
    assert!(
        text.contains("embedding vs exact MAD")
            && text.contains("plan-dist")
            && text.contains("random"),
        "{text}"
    );
    for f in [
        "data.npz",
        "embedding/weights.safetensors",
        "embedding/metrics.csv",
        "embedding/heatmap.png",
        "embedding/heatmap.svg",
        "dynamics/weights.safetensors",
        "dynamics/metrics.csv",
        "plan/episodes.csv",
        "plan/summary.json",
        "plan/curves.png",
        "plan/curves.svg",
        "report.json",
    ] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let plan = report["plan"]["plan_dist"]["success_rate"]
        .as_f64()
        .unwrap();
    let random = report["plan"]["random"]["success_rate"].as_f64().unwrap();
    assert!(plan > random + 0.2, "Plan-Dist {plan} vs random {random}");
    assert!(
        report["embedding_quality"]["learned"]["spearman"]
            .as_f64()
            .unwrap()
            > 0.8
    );
}

#[test]
fn dynamics_and_plan_commands_refuse_mismatched_inputs() {
    let d = dir("bad");
    let data = d.join("kd.npz");
    ok(&[
        "collect",
        "--env",
        "KeyDoor-v0",
        "--episodes",
        "10",
        "--max-steps",
        "60",
        "--out",
        s(&data),
    ]);
    let phi = d.join("phi");
    ok(&[
        "embed",
        "train",
        "--data",
        s(&data),
        "--out",
        s(&phi),
        "--preset",
        "quick",
        "--steps",
        "200",
    ]);
    let rho = d.join("rho");
    let msg = ok(&[
        "dynamics",
        "train",
        "--data",
        s(&data),
        "--embedding",
        s(&phi),
        "--out",
        s(&rho),
        "--preset",
        "quick",
        "--steps",
        "100",
    ]);
    assert!(msg.contains("held-out one-step MSE"), "{msg}");
    let msg = ok(&[
        "plan",
        "eval",
        "--env",
        "KeyDoor-v0",
        "--embedding",
        s(&phi),
        "--dynamics",
        s(&rho),
        "--episodes",
        "5",
        "--json",
    ]);
    let json: serde_json::Value = serde_json::from_str(&msg).unwrap();
    assert_eq!(json["plan_dist"]["episodes"], 5);

    let err = fails(&[
        "plan",
        "eval",
        "--env",
        "GridWorld-v0",
        "--embedding",
        s(&phi),
        "--dynamics",
        s(&rho),
    ]);
    assert!(
        err.contains("trained on KeyDoor-v0 data, not GridWorld-v0"),
        "{err}"
    );
    let err = fails(&[
        "plan",
        "eval",
        "--env",
        "KeyDoor-v0",
        "--embedding",
        s(&phi),
        "--dynamics",
        s(&d.join("none")),
    ]);
    assert!(err.contains("does not exist"), "{err}");
    let out = mad(&[
        "plan",
        "eval",
        "--env",
        "KeyDoor-v0",
        "--embedding",
        s(&phi),
        "--dynamics",
        s(&rho),
        "--episodes",
        "3",
        "--env-steps",
        "9",
    ]);
    assert!(!out.status.success(), "both budgets at once are refused");
    let cont = d.join("pendulum.npz");
    ok(&[
        "collect",
        "--env",
        "Pendulum-v1",
        "--episodes",
        "2",
        "--out",
        s(&cont),
    ]);
    let err = fails(&[
        "dynamics",
        "train",
        "--data",
        s(&cont),
        "--embedding",
        s(&phi),
        "--out",
        s(&d.join("r2")),
    ]);
    assert!(
        err.contains("trained on KeyDoor-v0 data but the dataset is Pendulum-v1"),
        "{err}"
    );
}
