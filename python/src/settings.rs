//! Named settings and their precedence for Python, from the library's one home
//! ([`mad::settings`]): the names Python accepts are the CLI's, and a preset with
//! overrides is resolved by the library's one deep merge and checks.

use crate::errors::{guard, value_err, IntoPy};
use mad::agents::gcsl::{self, GcslConfig};
use mad::agents::{Algo, Bootstrap, CollectorKind};
use mad::dynamics::{DynamicsConfig, DynamicsPreset};
use mad::embedding::{EmbeddingConfig, Preset};
use mad::planner::PlannerPreset;
use mad::settings::{Named, Overrides};
use pyo3::prelude::*;

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(setting_names, m)?)?;
    m.add_function(wrap_pyfunction!(resolve_settings, m)?)?;
    Ok(())
}

/// The kinds of named settings, as `setting_names` takes them.
const KINDS: &str =
    "embedding, dynamics, gcsl, gcsl-variant, gcsl-acting, planner, algo, bootstrap, collector";

fn choices<T: Named>() -> Vec<(String, String)> {
    T::ALL
        .iter()
        .map(|c| (c.name.to_string(), c.about.to_string()))
        .collect()
}

/// Every name of the named setting `kind` (`"embedding"`, `"dynamics"`, `"gcsl"`:
/// presets; `"planner"`, `"gcsl-variant"`, `"gcsl-acting"`, `"algo"`, `"bootstrap"`,
/// `"collector"`), each with what it is: `[(name, about)]`.
#[pyfunction]
fn setting_names(kind: &str) -> PyResult<Vec<(String, String)>> {
    Ok(match kind {
        "embedding" => choices::<Preset>(),
        "dynamics" => choices::<DynamicsPreset>(),
        "gcsl" => choices::<gcsl::Preset>(),
        "gcsl-variant" => choices::<gcsl::Variant>(),
        "gcsl-acting" => choices::<gcsl::Acting>(),
        "planner" => choices::<PlannerPreset>(),
        "algo" => choices::<Algo>(),
        "bootstrap" => choices::<Bootstrap>(),
        "collector" => choices::<CollectorKind>(),
        other => {
            return Err(value_err(format!(
                "unknown kind of setting {other:?}; the kinds are {KINDS}"
            )))
        }
    })
}

/// The overrides `layers` (`[(JSON object, where it came from)]`, lowest precedence
/// first) as the library's [`Overrides`].
pub fn overrides(layers: &[(String, String)]) -> PyResult<Overrides> {
    let mut o = Overrides::none();
    for (json, origin) in layers {
        let value: serde_json::Value = serde_json::from_str(json)
            .map_err(|e| value_err(format!("{origin}: not valid JSON: {e}")))?;
        o = o.object(value, origin.clone()).py()?;
    }
    Ok(o)
}

/// The settings of `kind`'s (`"embedding"`, `"dynamics"`, `"gcsl"`) preset `preset` with
/// `layers` over it (`[(JSON object, origin)]`, lowest precedence first: Python's
/// keyword arguments come last), checked, as JSON; an invalid setting is named by the
/// layer that gave it.
#[pyfunction]
#[pyo3(signature = (kind, preset, layers=Vec::new()))]
fn resolve_settings(kind: &str, preset: &str, layers: Vec<(String, String)>) -> PyResult<String> {
    guard(|| {
        let o = overrides(&layers)?;
        let json = match kind {
            "embedding" => {
                let preset = preset.parse::<Preset>().py()?;
                to_json(&EmbeddingConfig::resolve(preset, &o).py()?)
            }
            "dynamics" => {
                let preset = preset.parse::<DynamicsPreset>().py()?;
                to_json(&DynamicsConfig::resolve(preset, &o).py()?)
            }
            "gcsl" => {
                let preset = preset.parse::<gcsl::Preset>().py()?;
                to_json(&GcslConfig::resolve(preset, &o).py()?)
            }
            other => {
                return Err(value_err(format!(
                "settings of kind {other:?} are not resolved here; use embedding, dynamics or gcsl"
            )))
            }
        };
        json
    })
}

fn to_json<T: serde::Serialize>(x: &T) -> PyResult<String> {
    serde_json::to_string(x).map_err(|e| value_err(e.to_string()))
}
