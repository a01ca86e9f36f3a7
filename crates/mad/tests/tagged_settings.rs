//! Tagged settings objects (`{"kind": ...}`) read like the top level of a config: an
//! unknown field is refused, and a field left out takes the variant's default where it
//! has one (a config that switches `sampler` to `prioritized` need not restate α, ε, β).
//! The first pins what already held for struct and newtype variants; the second fails
//! without the variants' `#[serde(default)]`s.

use mad::agents::shaping::{ShapingConfig, TerminalPotential};
use mad::data::pair_sampler::SamplerConfig;
use mad::embedding::objective::{contrastive, qrl, td};
use mad::embedding::{Distance, InputEncoding, Objective};
use serde::de::DeserializeOwned;
use serde_json::json;

fn read<T: DeserializeOwned>(v: serde_json::Value) -> Result<T, String> {
    serde_json::from_value(v).map_err(|e| e.to_string())
}

#[test]
fn an_unknown_field_inside_a_tagged_object_is_refused() {
    for (what, v) in [
        (
            "objective",
            json!({"kind": "qrl", "multiplier_lr": 0.01, "bogus": 1}),
        ),
        ("objective", json!({"kind": "td", "bogus": 1})),
        ("objective", json!({"kind": "contrastive", "bogus": 1})),
    ] {
        let err = read::<Objective>(v.clone()).unwrap_err();
        assert!(err.contains("bogus"), "{what} {v}: {err}");
    }
    let err =
        read::<InputEncoding>(json!({"kind": "fourier", "features": 8, "scale": 0.1, "bogus": 1}))
            .unwrap_err();
    assert!(err.contains("bogus"), "{err}");
    let err = read::<SamplerConfig>(json!({"kind": "prioritized", "alpha": 0.6, "bogus": 1}))
        .unwrap_err();
    assert!(err.contains("bogus"), "{err}");
    // serde lets a unit variant (`{"kind": "paper", "bogus": 1}`) through whatever the
    // enum says; `mad --config` refuses those fields itself (crates/cli/src/config_file.rs).
}

#[test]
fn a_tagged_object_may_give_only_the_fields_it_changes() {
    assert_eq!(
        read::<Objective>(json!({"kind": "qrl"})).unwrap(),
        Objective::Qrl(qrl::QrlConfig::default())
    );
    assert_eq!(
        read::<Objective>(json!({"kind": "td"})).unwrap(),
        Objective::Td(td::TdConfig::default())
    );
    assert_eq!(
        read::<Objective>(json!({"kind": "contrastive"})).unwrap(),
        Objective::Contrastive(contrastive::ContrastiveConfig::default())
    );
    let Objective::Qrl(q) = read::<Objective>(json!({"kind": "qrl", "push_offset": 3.0})).unwrap()
    else {
        panic!("qrl");
    };
    assert_eq!(
        q,
        qrl::QrlConfig {
            push_offset: 3.0,
            ..qrl::QrlConfig::default()
        }
    );
    let SamplerConfig::Prioritized {
        epsilon,
        beta,
        memory_budget_mib,
        ..
    } = SamplerConfig::paper()
    else {
        unreachable!("the paper's sampler is prioritized")
    };
    assert_eq!(
        read::<SamplerConfig>(json!({"kind": "prioritized", "alpha": 0.5})).unwrap(),
        SamplerConfig::Prioritized {
            alpha: 0.5,
            epsilon,
            beta,
            memory_budget_mib
        }
    );
    assert_eq!(
        read::<InputEncoding>(json!({"kind": "fourier", "scale": 0.3})).unwrap(),
        InputEncoding::Fourier {
            features: 64,
            scale: 0.3
        }
    );
    assert_eq!(
        read::<Distance>(json!({"kind": "iqe"})).unwrap(),
        Distance::Iqe {
            component: 16,
            alpha: 0.5
        }
    );
    assert_eq!(
        read::<Distance>(json!({"kind": "mrn"})).unwrap(),
        Distance::Mrn { asymmetric_dim: 16 }
    );
    assert_eq!(
        read::<ShapingConfig>(json!({"kind": "mountain_car_energy"})).unwrap(),
        ShapingConfig::MountainCarEnergy { scale: 100.0 }
    );
    let ShapingConfig::Mad { terminal, .. } =
        read::<ShapingConfig>(json!({"kind": "mad", "phi": "runs/phi"})).unwrap()
    else {
        panic!("mad");
    };
    assert_eq!(terminal, TerminalPotential::Zero);
    // A field with no sensible default stays required, and the error names it.
    let err = read::<Distance>(json!({"kind": "lp"})).unwrap_err();
    assert!(err.contains("`p`"), "{err}");
}
