//! Flags whose values are the library's named settings ([`mad::settings::Named`]): one
//! value parser for all of them, so `--preset`, `--planner`, `--variant` and the rest take
//! exactly the names Python and the policy grammar take, and `--help` lists each with its
//! line from the library.

use clap::builder::{PossibleValue, TypedValueParser};
use mad::settings::Named;
use std::marker::PhantomData;

/// The value parser of a flag that takes a `T` by name.
#[derive(Debug)]
pub struct NamedParser<T>(PhantomData<fn() -> T>);

impl<T> Clone for NamedParser<T> {
    fn clone(&self) -> Self {
        NamedParser(PhantomData)
    }
}

/// `value_parser = named::<T>()`.
pub fn named<T: Named>() -> NamedParser<T> {
    NamedParser(PhantomData)
}

impl<T: Named + Send + Sync + Clone> TypedValueParser for NamedParser<T> {
    type Value = T;

    fn parse_ref(
        &self,
        cmd: &clap::Command,
        arg: Option<&clap::Arg>,
        value: &std::ffi::OsStr,
    ) -> Result<T, clap::Error> {
        let parsed = value
            .to_str()
            .and_then(|s| mad::settings::parse::<T>(s).ok());
        parsed.ok_or_else(|| {
            let mut err = clap::Error::new(clap::error::ErrorKind::InvalidValue).with_cmd(cmd);
            use clap::error::{ContextKind, ContextValue};
            if let Some(arg) = arg {
                err.insert(
                    ContextKind::InvalidArg,
                    ContextValue::String(arg.to_string()),
                );
            }
            err.insert(
                ContextKind::InvalidValue,
                ContextValue::String(value.to_string_lossy().into_owned()),
            );
            err.insert(
                ContextKind::ValidValue,
                ContextValue::Strings(T::names().into_iter().map(String::from).collect()),
            );
            err
        })
    }

    fn possible_values(&self) -> Option<Box<dyn Iterator<Item = PossibleValue> + '_>> {
        Some(Box::new(
            T::ALL
                .iter()
                .map(|c| PossibleValue::new(c.name).help(c.about)),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Debug, Parser)]
    struct Args {
        #[arg(long, value_parser = named::<mad::planner::PlannerPreset>(), default_value = "paper")]
        planner: mad::planner::PlannerPreset,
    }

    #[test]
    fn every_name_parses_and_an_unknown_one_lists_them() {
        use mad::planner::PlannerPreset;
        for c in PlannerPreset::ALL {
            let a = Args::try_parse_from(["x", "--planner", c.name]).unwrap();
            assert_eq!(a.planner, c.value);
        }
        assert_eq!(
            Args::try_parse_from(["x"]).unwrap().planner,
            PlannerPreset::Paper
        );
        let err = Args::try_parse_from(["x", "--planner", "best"])
            .unwrap_err()
            .to_string();
        assert!(err.contains("'best'"), "{err}");
        assert!(err.contains("authors-code"), "{err}");
    }
}
