//! Every size that decides an allocation is checked against its bound in `mad::limits`
//! before anything is allocated, with an error naming the setting. Each case here once
//! aborted the process with an allocation failure (or was accepted to abort later).

use mad::agents::{ddpg::DdpgConfig, ddqn::DdqnConfig};
use mad::dynamics::{DynamicsConfig, DynamicsPreset};
use mad::embedding::encoding::InputEncoding;
use mad::embedding::{EmbeddingConfig, Preset};
use mad::planner::{PlanDist, PlannerConfig};

fn refused(e: mad::Result<()>, setting: &str) {
    let e = e.expect_err(setting).to_string();
    assert!(e.contains(&format!("`{setting}`")), "{setting}: {e}");
}

#[test]
fn a_planner_of_a_million_sequences_of_a_million_steps_is_refused() {
    // `mad plan eval --n-sequences 1000000 --horizon 1000000`: 8 TB of sequences.
    let config = PlannerConfig {
        n_sequences: 1_000_000,
        horizon: 1_000_000,
        ..PlannerConfig::default()
    };
    let e = PlanDist::new(config, 3).expect_err("refused").to_string();
    assert!(
        e.contains("planner.n_sequences") && e.contains("MAX_PLAN_ENTRIES"),
        "{e}"
    );
    for id in ["CartPole-v1", "GridWorld-v0"] {
        let mut c = PlannerConfig::authors(id);
        c.n_sequences = 1 << 30;
        assert!(PlanDist::new(c, 4).is_err(), "{id}");
    }
    assert!(PlanDist::new(PlannerConfig::default(), 3).is_ok());
}

#[test]
fn replay_capacities_and_batches_of_the_agents_are_bounded() {
    let mut c = DdqnConfig::paper(1000);
    c.replay.capacity = 1 << 40;
    refused(c.validate(), "replay.capacity");
    let mut c = DdqnConfig::paper(1000);
    c.batch_size = 1 << 40;
    refused(c.validate(), "batch_size");
    let mut c = DdqnConfig::paper(1000);
    c.hidden = vec![32, 100_000_000_000];
    refused(c.validate(), "hidden");
    let mut c = DdpgConfig::paper(1000);
    c.replay.capacity = 1 << 40;
    refused(c.validate(), "replay.capacity");
    let mut c = DdpgConfig::paper(1000);
    c.batch_size = 1 << 40;
    refused(c.validate(), "batch_size");
    let mut c = DdpgConfig::paper(1000);
    c.hidden = vec![8; 1000];
    refused(c.validate(), "hidden");
    assert!(DdqnConfig::paper(1000).validate().is_ok());
    assert!(DdpgConfig::paper(1000).validate().is_ok());
}

#[test]
fn the_embedding_and_dynamics_networks_and_batches_are_bounded() {
    let paper = EmbeddingConfig::preset(Preset::Paper);
    let mut c = paper.clone();
    c.batch_size = 1 << 40;
    refused(c.validate(), "batch_size");
    let mut c = paper.clone();
    c.hidden = vec![100_000_000_000];
    refused(c.validate(), "hidden");
    let mut c = paper.clone();
    c.embedding_dim = 100_000_000_000;
    refused(c.validate(), "embedding_dim");
    let mut c = paper.clone();
    c.input_encoding = InputEncoding::Fourier {
        features: 100_000_000_000,
        scale: 1.0,
    };
    refused(c.validate(), "input_encoding.features");
    assert!(paper.validate().is_ok());

    let paper = DynamicsConfig::preset(DynamicsPreset::Paper);
    let mut c = paper.clone();
    c.batch_size = 1 << 40;
    refused(c.validate(), "batch_size");
    let mut c = paper.clone();
    c.head_hidden = vec![100_000_000_000];
    refused(c.validate(), "head_hidden");
    assert!(paper.validate().is_ok());
}

#[test]
fn settings_errors_name_the_setting_not_a_json_column() {
    let mut v = serde_json::to_value(EmbeddingConfig::preset(Preset::Quick)).unwrap();
    v["schedule"]["steps"] = serde_json::Value::from(-5);
    let e = mad::io::settings_from_value::<EmbeddingConfig>(v, "embedding settings")
        .unwrap_err()
        .to_string();
    assert!(e.contains("`schedule.steps`"), "{e}");
    assert!(!e.contains("column"), "{e}");
    let e = mad::io::settings_from_json::<EmbeddingConfig>("[1", "embedding settings")
        .unwrap_err()
        .to_string();
    assert!(e.contains("embedding settings"), "{e}");
}

#[test]
fn a_setting_left_out_at_its_default_may_be_given_by_name_and_an_ignored_one_may_not() {
    use mad::planner::cem::CemConfig;
    // `learned_output_scale` is not written when off; given off by name it reads as off.
    let paper = EmbeddingConfig::preset(Preset::Paper);
    let mut v = serde_json::to_value(&paper).unwrap();
    assert!(v.get("learned_output_scale").is_none(), "{v}");
    v["learned_output_scale"] = serde_json::Value::Bool(false);
    let read =
        mad::io::settings_from_value::<EmbeddingConfig>(v.clone(), "embedding settings").unwrap();
    assert_eq!(
        serde_json::to_value(&read).unwrap(),
        serde_json::to_value(&paper).unwrap()
    );
    // A field beside a variant without fields is still refused by its path.
    v["input_encoding"] = serde_json::json!({"kind": "raw", "width": 5});
    let e = mad::io::settings_from_value::<EmbeddingConfig>(v, "embedding settings")
        .unwrap_err()
        .to_string();
    assert!(e.contains("`input_encoding.width`"), "{e}");
    assert!(e.contains("no such field"), "{e}");
    // So are a field no setting has and a wrong type for one that is left out at its default.
    let mut v = serde_json::to_value(CemConfig::default()).unwrap();
    v["bogus"] = serde_json::Value::Bool(false);
    let e = mad::io::settings_from_value::<CemConfig>(v.clone(), "cem")
        .unwrap_err()
        .to_string();
    assert!(e.contains("bogus"), "{e}");
    v.as_object_mut().unwrap().remove("bogus");
    v["act_on_best"] = serde_json::json!({"on": true});
    let e = mad::io::settings_from_value::<CemConfig>(v, "cem")
        .unwrap_err()
        .to_string();
    assert!(e.contains("act_on_best"), "{e}");
}
