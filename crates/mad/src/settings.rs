//! One home for named settings and for how a run's settings are put together.
//!
//! **Names.** Every preset, planner and variant the front ends let a user name implements
//! [`Named`] (through [`named!`](crate::named)): its values in [`Named::ALL`], each with its
//! one name and a line on what it is, `FromStr` and `Display`. The CLI's value parsers,
//! Python's string arguments and the policy grammar all read these, so the same name means
//! the same thing everywhere, and a new value is one line beside its variant. Names are
//! kebab-case (`authors-code`); `_` is read as `-` (`authors_code` is the same name, as
//! serde writes it).
//!
//! **Precedence.** A run's settings are a preset's, then each [`Layer`] of [`Overrides`]
//! in order: a config file (or Python's keyword arguments), merged deeply, then the
//! settings typed one by one (flags), which win. [`resolve`] applies them once for every
//! settings type; [`merge`] is the one deep merge. An invalid setting is named by where it
//! came from ([`Overrides::attribute`]): the label its caller gave the flag, or the file.

use crate::error::{MadError, Result};
use serde::de::DeserializeOwned;
use serde::Serialize;
use serde_json::Value;
use std::path::Path;

/// One value of a [`Named`] setting: its name and what it is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Choice<T: 'static> {
    /// The value.
    pub value: T,
    /// Its one name (kebab-case).
    pub name: &'static str,
    /// What it is, in a line.
    pub about: &'static str,
}

/// A setting whose values have names (presets, planners, variants).
pub trait Named: Sized + Copy + PartialEq + 'static {
    /// What the setting is, in messages (`"planner"`, `"embedding preset"`).
    const WHAT: &'static str;
    /// Every value, by name.
    const ALL: &'static [Choice<Self>];

    /// This value's name.
    fn name(self) -> &'static str {
        choice(self).name
    }

    /// What this value is, in a line.
    fn about(self) -> &'static str {
        choice(self).about
    }

    /// Every name, in order.
    fn names() -> Vec<&'static str> {
        Self::ALL.iter().map(|c| c.name).collect()
    }
}

fn choice<T: Named>(value: T) -> &'static Choice<T> {
    T::ALL
        .iter()
        .find(|c| c.value == value)
        .unwrap_or_else(|| panic!("a {} value without an entry in its ALL", T::WHAT))
}

/// The value of `T` named `name` (`_` read as `-`); an unknown name is an error that lists
/// every name with what it is.
pub fn parse<T: Named>(name: &str) -> Result<T> {
    let wanted = name.trim().replace('_', "-");
    T::ALL
        .iter()
        .find(|c| c.name == wanted)
        .map(|c| c.value)
        .ok_or_else(|| {
            let list = T::ALL
                .iter()
                .map(|c| format!("{} ({})", c.name, c.about))
                .collect::<Vec<_>>()
                .join("; ");
            MadError::input(
                format!("{} {name:?}", T::WHAT),
                format!("is not one of them; use one of: {list}"),
            )
        })
}

/// Implement [`Named`](crate::settings::Named), `FromStr` and `Display` for an enum of
/// named settings: `named!(Preset, "embedding preset", { Paper => "paper": "the paper's
/// recipe", ... });`. Every variant must have a line: [`Named::name`] panics on one that
/// has none, and the settings tests check every `ALL` against its serde names.
#[macro_export]
macro_rules! named {
    ($ty:ty, $what:literal, { $($variant:ident => $name:literal : $about:literal),+ $(,)? }) => {
        impl $crate::settings::Named for $ty {
            const WHAT: &'static str = $what;
            const ALL: &'static [$crate::settings::Choice<Self>] = &[
                $($crate::settings::Choice { value: <$ty>::$variant, name: $name, about: $about }),+
            ];
        }

        impl ::std::str::FromStr for $ty {
            type Err = $crate::MadError;

            fn from_str(s: &str) -> $crate::Result<Self> {
                $crate::settings::parse(s)
            }
        }

        impl ::std::fmt::Display for $ty {
            fn fmt(&self, f: &mut ::std::fmt::Formatter<'_>) -> ::std::fmt::Result {
                f.write_str($crate::settings::Named::name(*self))
            }
        }
    };
}

/// Merge `over` into `base`: objects field by field, anything else replaced. A tagged
/// choice (`{"kind": ...}`) that changes its kind replaces the base's object whole, since
/// the old kind's fields do not apply (its missing fields take the new kind's defaults).
pub fn merge(base: &mut Value, over: Value) {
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

/// One source of settings over a preset.
#[derive(Debug, Clone, PartialEq)]
pub enum Layer {
    /// A JSON object of settings merged deeply (a `--config` file, Python's keyword
    /// arguments, a recipe), and where it came from, for messages (`cfg.json`).
    Object {
        /// The settings.
        value: Value,
        /// Where they came from.
        origin: String,
    },
    /// One setting by its dotted path (`schedule.steps`), as a typed flag sets it, and the
    /// caller's label for it in messages (`--steps 0`).
    Set {
        /// The setting's path in the settings.
        setting: String,
        /// Its value (an object is merged as [`Layer::Object`] merges).
        value: Value,
        /// How the user gave it.
        label: String,
    },
}

/// The layers over a preset, lowest precedence first: files, then flags.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Overrides {
    layers: Vec<Layer>,
}

impl Overrides {
    /// No overrides: the preset as it is.
    pub fn none() -> Self {
        Overrides::default()
    }

    /// Add a JSON object of settings from `origin`; anything but an object is an error.
    pub fn object(mut self, value: Value, origin: impl Into<String>) -> Result<Self> {
        let origin = origin.into();
        if !value.is_object() {
            return Err(MadError::input(
                origin,
                "must hold a JSON object of settings (e.g. {\"schedule\": {\"steps\": 1000}})",
            ));
        }
        self.layers.push(Layer::Object { value, origin });
        Ok(self)
    }

    /// Add the JSON object of settings in the file at `path`, when there is one.
    pub fn file(self, path: Option<&Path>) -> Result<Self> {
        let Some(path) = path else {
            return Ok(self);
        };
        let bytes = crate::io::read(path)?;
        let value: Value = serde_json::from_slice(&bytes)
            .map_err(|e| MadError::bad_file(path, format!("is not valid JSON: {e}")))?;
        if !value.is_object() {
            return Err(MadError::bad_file(
                path,
                "must hold a JSON object of settings (e.g. {\"schedule\": {\"steps\": 1000}})",
            ));
        }
        self.object(value, path.display().to_string())
    }

    /// Set `setting` to `value` when it is given (a typed flag), labelled `label`.
    ///
    /// # Errors
    /// A value that cannot be a setting: a path that is not valid UTF-8 (settings are
    /// JSON, and a run records them).
    pub fn set<V: Serialize>(
        mut self,
        setting: &str,
        value: Option<V>,
        label: impl FnOnce(&V) -> String,
    ) -> Result<Self> {
        if let Some(v) = value {
            let label = label(&v);
            let value = serde_json::to_value(&v).map_err(|e| {
                MadError::input(
                    label.clone(),
                    format!("cannot be recorded as the setting `{setting}` ({e}): a path must be valid UTF-8"),
                )
            })?;
            self.layers.push(Layer::Set {
                setting: setting.to_string(),
                value,
                label,
            });
        }
        Ok(self)
    }

    /// The layers, lowest precedence first.
    pub fn layers(&self) -> &[Layer] {
        &self.layers
    }

    /// The JSON objects of settings the overrides hold, as one object (flags as nested
    /// fields): what a run records beside its preset.
    pub fn as_value(&self) -> Value {
        let mut out = Value::Object(Default::default());
        for layer in &self.layers {
            match layer {
                Layer::Object { value, .. } => merge(&mut out, value.clone()),
                Layer::Set { setting, value, .. } => merge(&mut out, nest(setting, value.clone())),
            }
        }
        out
    }

    /// `err` with an invalid setting named by the layer that gave it: the last flag whose
    /// setting covers it (`invalid --steps 0 (setting `schedule.steps`): ...`), else the
    /// last object that names it (`invalid setting `schedule.steps` (in cfg.json): ...`).
    /// Any other error, or a setting no layer gave (the preset's own), is as it was.
    pub fn attribute(&self, err: MadError) -> MadError {
        let MadError::InvalidSetting { setting, reason } = &err else {
            return err;
        };
        let covers = |prefix: &str| {
            setting == prefix
                || setting
                    .strip_prefix(prefix)
                    .is_some_and(|rest| rest.starts_with('.'))
        };
        for layer in self.layers.iter().rev() {
            match layer {
                Layer::Set {
                    setting: s, label, ..
                } if covers(s) => {
                    return MadError::SettingFrom {
                        source_label: format!("{label} (setting `{setting}`)"),
                        setting: setting.clone(),
                        reason: reason.clone(),
                    }
                }
                Layer::Object { value, origin } if names(value, setting) => {
                    return MadError::SettingFrom {
                        source_label: format!("setting `{setting}` (in {origin})"),
                        setting: setting.clone(),
                        reason: reason.clone(),
                    }
                }
                _ => {}
            }
        }
        // A setting no layer names (one the preset had, invalid because of another):
        // name the file if there is one, so the user knows where to change it.
        match self.layers.iter().rev().find_map(|l| match l {
            Layer::Object { origin, .. } => Some(origin),
            Layer::Set { .. } => None,
        }) {
            Some(origin) => MadError::SettingFrom {
                source_label: format!("setting `{setting}` (with {origin})"),
                setting: setting.clone(),
                reason: reason.clone(),
            },
            None => err,
        }
    }
}

/// Whether the object `value` names the dotted `setting`: the setting itself, or a tagged
/// choice above it given whole (`{"objective": {"kind": "qrl"}}` names
/// `objective.push_offset`: its default came with the kind).
fn names(value: &Value, setting: &str) -> bool {
    let mut at = value;
    for key in setting.split('.') {
        match at.get(key) {
            Some(v) => at = v,
            None => return at.get("kind").is_some(),
        }
    }
    true
}

/// `value` at the dotted path `setting`, as nested objects.
fn nest(setting: &str, value: Value) -> Value {
    setting.rsplit('.').fold(value, |inner, key| {
        let mut map = serde_json::Map::new();
        map.insert(key.to_string(), inner);
        Value::Object(map)
    })
}

/// `base` with every layer of `overrides` applied in order, read back as `T` (any field
/// the settings do not have is refused, at any depth, naming its path), then checked by
/// `validate`; every error names the layer that gave the setting.
pub fn resolve<T: Serialize + DeserializeOwned>(
    base: &T,
    overrides: &Overrides,
    validate: impl FnOnce(&T) -> Result<()>,
) -> Result<T> {
    let mut value =
        serde_json::to_value(base).unwrap_or_else(|e| panic!("a preset's settings as JSON: {e}"));
    let mut flags = false;
    for layer in &overrides.layers {
        match layer {
            Layer::Object { value: v, .. } => merge(&mut value, v.clone()),
            Layer::Set {
                setting, value: v, ..
            } => {
                if !flags {
                    // A file's settings must be settings even where a flag replaces them
                    // (`{"schedule": {"steps": -5}}` is a broken file, `--steps` or not).
                    crate::io::settings_from_value::<T>(value.clone(), "the settings")
                        .map_err(|e| overrides.attribute(e))?;
                    flags = true;
                }
                merge(&mut value, nest(setting, v.clone()))
            }
        }
    }
    let settings: T = crate::io::settings_from_value(value, "the settings")
        .map_err(|e| overrides.attribute(e))?;
    validate(&settings).map_err(|e| overrides.attribute(e))?;
    Ok(settings)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[derive(Debug, Clone, Copy, PartialEq)]
    enum Colour {
        Red,
        DarkBlue,
    }

    crate::named!(Colour, "colour", {
        Red => "red": "the first",
        DarkBlue => "dark-blue": "the second",
    });

    #[test]
    fn names_parse_both_ways_and_an_unknown_one_lists_them() {
        assert_eq!("red".parse::<Colour>().unwrap(), Colour::Red);
        assert_eq!("dark-blue".parse::<Colour>().unwrap(), Colour::DarkBlue);
        assert_eq!("dark_blue".parse::<Colour>().unwrap(), Colour::DarkBlue);
        assert_eq!(Colour::DarkBlue.to_string(), "dark-blue");
        assert_eq!(Colour::names(), ["red", "dark-blue"]);
        let err = "green".parse::<Colour>().unwrap_err().to_string();
        assert!(err.contains("colour \"green\""), "{err}");
        assert!(
            err.contains("red (the first); dark-blue (the second)"),
            "{err}"
        );
    }

    #[test]
    fn nested_objects_merge_field_by_field_and_a_new_kind_replaces_the_choice() {
        let mut base =
            json!({"optimizer": {"kind": "adam_w", "lr": 5e-4, "eps": 1e-8}, "steps": 10});
        merge(&mut base, json!({"optimizer": {"lr": 1e-3}, "window": 5}));
        assert_eq!(
            base,
            json!({"optimizer": {"kind": "adam_w", "lr": 1e-3, "eps": 1e-8}, "steps": 10, "window": 5})
        );
        let mut base = json!({"sampler": {"kind": "prioritized", "alpha": 0.6}});
        merge(&mut base, json!({"sampler": {"kind": "uniform"}}));
        assert_eq!(base, json!({"sampler": {"kind": "uniform"}}));
    }

    #[test]
    fn a_field_beside_a_kind_without_fields_is_refused_and_a_kind_may_name_only_itself() {
        use crate::embedding::{EmbeddingConfig, Objective, Preset};
        let resolve = |v: Value| {
            EmbeddingConfig::resolve(Preset::Paper, &Overrides::none().object(v, "test.json")?)
        };
        let err = resolve(json!({"objective": {"kind": "paper", "window": 5}}))
            .unwrap_err()
            .to_string();
        assert!(err.contains("unknown field `objective.window`"), "{err}");
        let err = resolve(json!({"sampler": {"kind": "uniform", "alpha": 0.6}}))
            .unwrap_err()
            .to_string();
        assert!(err.contains("`sampler.alpha`"), "{err}");
        // A kind change may give only what it changes: the rest are the kind's defaults.
        let c = resolve(json!({"objective": {"kind": "qrl"}})).unwrap();
        assert_eq!(c.objective, Objective::Qrl(Default::default()));
    }

    #[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Schedule {
        steps: usize,
        threads: usize,
    }

    #[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Settings {
        schedule: Schedule,
        variant: String,
    }

    fn check(s: &Settings) -> Result<()> {
        if s.schedule.steps == 0 {
            return Err(MadError::setting("schedule.steps", "must be at least 1"));
        }
        Ok(())
    }

    fn base() -> Settings {
        Settings {
            schedule: Schedule {
                steps: 100,
                threads: 2,
            },
            variant: "gcsl".into(),
        }
    }

    #[test]
    fn a_typed_flag_beats_the_file_and_the_file_beats_the_preset() {
        let file = json!({"schedule": {"steps": 5, "threads": 1}, "variant": "gcsl"});
        let o = Overrides::none()
            .object(file, "v.json")
            .unwrap()
            .set("variant", Some("tvp"), |v| format!("--variant {v}"))
            .unwrap();
        let s = resolve(&base(), &o, check).unwrap();
        assert_eq!(s.variant, "tvp");
        assert_eq!(
            s.schedule,
            Schedule {
                steps: 5,
                threads: 1
            }
        );
        assert_eq!(
            o.as_value(),
            json!({"schedule": {"steps": 5, "threads": 1}, "variant": "tvp"})
        );
        // An untyped flag leaves the file's value.
        let o = Overrides::none()
            .object(json!({"variant": "x"}), "v.json")
            .unwrap()
            .set("variant", None::<&str>, |v| format!("--variant {v}"))
            .unwrap();
        assert_eq!(resolve(&base(), &o, check).unwrap().variant, "x");
    }

    #[test]
    fn an_invalid_setting_is_named_by_the_layer_that_gave_it() {
        let flag = Overrides::none()
            .object(json!({"schedule": {"steps": 7}}), "cfg.json")
            .unwrap()
            .set("schedule.steps", Some(0), |n| format!("--steps {n}"))
            .unwrap();
        let err = resolve(&base(), &flag, check).unwrap_err().to_string();
        assert!(
            err.contains("invalid --steps 0 (setting `schedule.steps`)"),
            "{err}"
        );
        let file = Overrides::none()
            .object(json!({"schedule": {"steps": 0}}), "cfg.json")
            .unwrap();
        let err = resolve(&base(), &file, check).unwrap_err().to_string();
        assert!(err.contains("`schedule.steps` (in cfg.json)"), "{err}");
        let unknown = Overrides::none()
            .object(json!({"schedule": {"stpes": 0}}), "cfg.json")
            .unwrap();
        let err = resolve(&base(), &unknown, check).unwrap_err().to_string();
        assert!(err.contains("schedule.stpes"), "{err}");
        assert!(err.contains("cfg.json"), "{err}");
        let err = resolve(&base(), &Overrides::none(), |_| {
            Err(MadError::setting("schedule.steps", "bad"))
        })
        .unwrap_err()
        .to_string();
        assert_eq!(err, "invalid setting `schedule.steps`: bad");
        assert!(Overrides::none().object(json!(3), "x").is_err());
        #[cfg(unix)]
        {
            use std::os::unix::ffi::OsStrExt;
            let path = std::path::PathBuf::from(std::ffi::OsStr::from_bytes(b"phi\xfe"));
            let err = Overrides::none()
                .set("shaping.phi", Some(&path), |p| {
                    format!("--shaping {}", p.display())
                })
                .unwrap_err()
                .to_string();
            assert!(err.contains("valid UTF-8"), "{err}");
        }
    }
}
