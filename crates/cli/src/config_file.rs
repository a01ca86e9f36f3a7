//! `--config FILE`: a JSON object whose fields override a preset's, checked by the
//! settings type itself (unknown fields are refused).

use anyhow::Context;
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::path::Path;

/// `preset` with the top-level fields of the JSON object in `path` replaced.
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
        let (serde_json::Value::Object(base), serde_json::Value::Object(over)) =
            (&mut value, overrides)
        else {
            anyhow::bail!("{} must hold a JSON object of settings", path.display());
        };
        base.extend(over);
    }
    let what = path.map_or_else(|| "the preset".to_string(), |p| p.display().to_string());
    serde_json::from_value(value).with_context(|| format!("invalid settings in {what}"))
}
