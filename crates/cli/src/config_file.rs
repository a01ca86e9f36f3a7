//! `--config FILE`: a JSON object whose fields override a preset's, merged deeply (a
//! nested object overrides only the fields it names: `{"optimizer": {"lr": 1e-3}}` keeps
//! the preset's other optimizer settings), then checked by the settings type itself
//! (unknown fields are refused). A tagged choice (`{"kind": ...}`) that changes its kind
//! replaces the preset's object whole, since the old kind's fields do not apply; the new
//! object's missing fields take that kind's defaults. A field the settings do not have is
//! refused at any depth, including beside a `kind` without fields (`{"kind": "paper",
//! "window": 5}`), which serde itself lets through.

use anyhow::Context;
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::path::Path;

/// Merge `over` into `base`: objects field by field, anything else replaced.
fn merge(base: &mut serde_json::Value, over: serde_json::Value) {
    use serde_json::Value;
    match (base, over) {
        (Value::Object(b), Value::Object(o)) => {
            let kind_changes =
                matches!((b.get("kind"), o.get("kind")), (Some(x), Some(y)) if x != y);
            if kind_changes {
                *b = o;
                return;
            }
            for (k, v) in o {
                match b.get_mut(&k) {
                    Some(slot) => merge(slot, v),
                    None => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (slot, v) => *slot = v,
    }
}

/// Deserialize the merged `value`, refusing any field the settings do not have
/// ([`mad::io::settings_from_value`] names the setting's path).
fn read_settings<T: Serialize + DeserializeOwned>(
    value: serde_json::Value,
    what: &str,
) -> anyhow::Result<T> {
    mad::io::settings_from_value(value, "the settings")
        .map_err(|e| anyhow::anyhow!("invalid settings in {what}: {e}"))
}

/// `preset` with the JSON object `overrides` merged over it; `what` names its origin in
/// errors.
pub fn with_value<T: Serialize + DeserializeOwned>(
    preset: &T,
    overrides: serde_json::Value,
    what: &str,
) -> anyhow::Result<T> {
    let mut value = serde_json::to_value(preset)?;
    if !overrides.is_object() {
        anyhow::bail!("{what} must be a JSON object of settings");
    }
    merge(&mut value, overrides);
    read_settings(value, what)
}

/// `preset` with the JSON object in `path` merged over it.
pub fn with_overrides<T: Serialize + DeserializeOwned>(
    preset: &T,
    path: Option<&Path>,
) -> anyhow::Result<T> {
    let mut value = serde_json::to_value(preset)?;
    if let Some(path) = path {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let overrides: serde_json::Value = serde_json::from_str(&text)
            .with_context(|| format!("{} is not valid JSON", path.display()))?;
        if !overrides.is_object() {
            anyhow::bail!("{} must hold a JSON object of settings", path.display());
        }
        merge(&mut value, overrides);
    }
    let what = path.map_or_else(|| "the preset".to_string(), |p| p.display().to_string());
    read_settings(value, &what)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn nested_objects_merge_field_by_field() {
        let mut base =
            json!({"optimizer": {"kind": "adam_w", "lr": 5e-4, "eps": 1e-8}, "steps": 10});
        merge(&mut base, json!({"optimizer": {"lr": 1e-3}, "window": 5}));
        assert_eq!(
            base,
            json!({"optimizer": {"kind": "adam_w", "lr": 1e-3, "eps": 1e-8}, "steps": 10, "window": 5})
        );
    }

    #[test]
    fn a_field_beside_a_kind_without_fields_is_refused() {
        let preset = mad::embedding::EmbeddingConfig::preset(mad::embedding::Preset::Paper);
        let err = with_value(
            &preset,
            json!({"objective": {"kind": "paper", "window": 5}}),
            "test.json",
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("unknown field `objective.window`"), "{err}");
        let err = with_value(
            &preset,
            json!({"sampler": {"kind": "uniform", "alpha": 0.6}}),
            "test.json",
        )
        .unwrap_err()
        .to_string();
        assert!(err.contains("`sampler.alpha`"), "{err}");
        // A kind change may give only what it changes: the rest are the kind's defaults.
        let c = with_value(&preset, json!({"objective": {"kind": "qrl"}}), "test.json").unwrap();
        assert_eq!(
            c.objective,
            mad::embedding::Objective::Qrl(Default::default())
        );
    }

    #[test]
    fn a_new_kind_replaces_the_whole_choice() {
        let mut base = json!({"sampler": {"kind": "prioritized", "alpha": 0.6}});
        merge(&mut base, json!({"sampler": {"kind": "uniform"}}));
        assert_eq!(base, json!({"sampler": {"kind": "uniform"}}));
    }
}
