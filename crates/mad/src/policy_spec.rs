//! The one policy grammar. Every front end that names a trained policy — `mad eval`'s
//! `--policy`, a sweep's evaluation tasks, Python's `evaluate_policies` — parses and loads
//! it here, so they accept the same spellings and refuse the same mistakes:
//!
//! | spelling | policy |
//! | --- | --- |
//! | `random` | uniform random actions |
//! | `plan-dist:PHI_DIR,RHO_DIR[,PLANNER[,DATA]]` | Plan-Dist over φ and ρ; `PLANNER` is a [`PlannerPreset`] by name (`paper`, Algorithm 1, the default); `DATA` the dataset (`.npz`) the `graph` planner draws its waypoints from, required by it and by no other |
//! | `gcsl:DIR[,greedy\|sample]` | GCSL or GCSL-TVP, acting as trained unless told |
//! | `ddqn:DIR`, `ddpg:DIR` | a trained agent, greedy |
//!
//! Kept as aliases because they were accepted before: `plan-dist-authors:PHI,RHO`,
//! `plan-dist-authors-code:PHI,RHO` and `agent:DIR` (DDQN or DDPG, whichever the
//! directory holds). Extra arguments are refused, and [`PolicySpec::load`] checks that
//! each directory holds the kind of model the spec names before loading it. A graph
//! planner loaded from a spec draws its waypoints with seed 0's graph stream, so one spec
//! names one policy.

use crate::agents::gcsl::{self, Acting, GcslPolicy};
use crate::agents::{self, Algo};
use crate::dynamics::{self, LatentDynamics};
use crate::embedding::{self, Embedding};
use crate::error::{MadError, Result};
use crate::planner::{PlanDistPolicy, PlannerPreset};
use crate::policy::{Policy, RandomPolicy};
use crate::seed::{stream, Stream};
use crate::settings::Named as _;
use mad_envs::Space;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;

/// A policy to evaluate, by kind and model directories. Serialized (a sweep's task) with
/// its kind as a `kind` tag: `{"kind": "gcsl", "model": DIR, "acting": "greedy"}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum PolicySpec {
    /// Uniform random actions.
    Random,
    /// Plan-Dist over φ and ρ.
    PlanDist {
        /// φ's directory.
        embedding: PathBuf,
        /// ρ's directory.
        dynamics: PathBuf,
        /// Which planner.
        planner: PlannerPreset,
        /// The dataset the graph planner draws its waypoints from (only with it); absent
        /// from the JSON when absent, so the other planners' tasks read and write as before.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        data: Option<PathBuf>,
    },
    /// GCSL or GCSL-TVP.
    Gcsl {
        /// The model's directory.
        model: PathBuf,
        /// How it acts; absent: as it was trained.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        acting: Option<Acting>,
    },
    /// A trained DDQN, greedy.
    Ddqn {
        /// The agent's directory.
        model: PathBuf,
    },
    /// A trained DDPG, greedy.
    Ddpg {
        /// The agent's directory.
        model: PathBuf,
    },
    /// A trained DDQN or DDPG, greedy: whichever the directory holds.
    Agent {
        /// The agent's directory.
        model: PathBuf,
    },
}

/// A loaded policy, and the action discretization of the env it acts in (`None`: the
/// env's own actions).
pub struct LoadedPolicy {
    /// The policy.
    pub policy: Box<dyn Policy + Send>,
    /// Values per action dimension of the discretized env it was trained in.
    pub action_bins: Option<usize>,
}

impl fmt::Debug for LoadedPolicy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("LoadedPolicy")
            .field("policy", &self.policy.name())
            .field("action_bins", &self.action_bins)
            .finish()
    }
}

/// The spellings, for error messages.
const GRAMMAR: &str = "random, plan-dist:PHI_DIR,RHO_DIR[,PLANNER[,DATA]], gcsl:DIR[,greedy|sample], ddqn:DIR or ddpg:DIR";

/// The spelling of a graph planner's spec.
const GRAPH_USAGE: &str = "plan-dist:PHI_DIR,RHO_DIR,graph,DATA";

/// What a model directory can hold: its spec file, and the model in words.
const MODELS: [(&str, &str); 4] = [
    (embedding::SPEC_FILE, "an embedding (φ)"),
    (dynamics::SPEC_FILE, "a dynamics model (ρ)"),
    (gcsl::SPEC_FILE, "a GCSL policy"),
    (agents::SPEC_FILE, "a DDQN or DDPG agent"),
];

impl FromStr for PolicySpec {
    type Err = MadError;

    /// Parse one of the spellings in the module docs.
    fn from_str(s: &str) -> Result<Self> {
        let bad = |reason: String| MadError::input(format!("policy `{s}`"), reason);
        let (kind, args): (&str, Vec<&str>) = match s.split_once(':') {
            Some((k, a)) => (k, a.split(',').collect()),
            None => (s, Vec::new()),
        };
        // The arguments of `usage`, `min` to `max` of them, none empty.
        let take = |min: usize, max: usize, usage: &str| -> Result<Vec<&str>> {
            if args.len() < min {
                return Err(bad(format!(
                    "needs {min} director{}: expected {usage}",
                    if min == 1 { "y" } else { "ies" }
                )));
            }
            if args.len() > max {
                return Err(bad(format!(
                    "has {} arguments where {kind} takes {}: expected {usage} (extra: {})",
                    args.len(),
                    if max == 0 {
                        "none".to_string()
                    } else {
                        format!("at most {max}")
                    },
                    args[max..].join(",")
                )));
            }
            if let Some(i) = args.iter().position(|a| a.is_empty()) {
                return Err(bad(format!(
                    "argument {} is empty: expected {usage}",
                    i + 1
                )));
            }
            Ok(args.clone())
        };
        let dir = |a: &str| PathBuf::from(a);
        let plan_dist = |planner: PlannerPreset, usage: &str, max: usize| -> Result<Self> {
            let a = take(2, max, usage)?;
            let planner = match a.get(2) {
                None => planner,
                Some(name) => name.parse::<PlannerPreset>().map_err(|_| {
                    bad(format!(
                        "names planner {name:?}, not one of {}",
                        PlannerPreset::names().join(", ")
                    ))
                })?,
            };
            let data = a.get(3).map(|d| dir(d));
            match (planner.needs_dataset(), &data) {
                (true, None) => {
                    return Err(bad(format!(
                        "names the {planner} planner, which draws its waypoints from the dataset φ and ρ were trained on: expected {GRAPH_USAGE}"
                    )))
                }
                (false, Some(d)) => {
                    return Err(bad(format!(
                        "gives a dataset ({}) to the {planner} planner, which reads none; only the graph planner does: expected {GRAPH_USAGE}",
                        d.display()
                    )))
                }
                _ => {}
            }
            Ok(PolicySpec::PlanDist {
                embedding: dir(a[0]),
                dynamics: dir(a[1]),
                planner,
                data,
            })
        };
        match kind {
            "random" => {
                // `random` alone: a colon with nothing after it is an argument too.
                if s.contains(':') {
                    return Err(bad("takes no arguments: expected random".to_string()));
                }
                Ok(PolicySpec::Random)
            }
            "plan-dist" => plan_dist(
                PlannerPreset::Paper,
                "plan-dist:PHI_DIR,RHO_DIR[,PLANNER[,DATA]]",
                4,
            ),
            "plan-dist-authors" => plan_dist(
                PlannerPreset::Authors,
                "plan-dist-authors:PHI_DIR,RHO_DIR",
                2,
            ),
            "plan-dist-authors-code" => plan_dist(
                PlannerPreset::AuthorsCode,
                "plan-dist-authors-code:PHI_DIR,RHO_DIR",
                2,
            ),
            "gcsl" => {
                let a = take(1, 2, "gcsl:DIR[,greedy|sample]")?;
                let acting = match a.get(1) {
                    None => None,
                    Some(name) => Some(name.parse::<Acting>().map_err(|_| {
                        bad(format!(
                            "acting {name:?} is not {}",
                            Acting::names().join(" or ")
                        ))
                    })?),
                };
                Ok(PolicySpec::Gcsl {
                    model: dir(a[0]),
                    acting,
                })
            }
            "ddqn" => Ok(PolicySpec::Ddqn {
                model: dir(take(1, 1, "ddqn:DIR")?[0]),
            }),
            "ddpg" => Ok(PolicySpec::Ddpg {
                model: dir(take(1, 1, "ddpg:DIR")?[0]),
            }),
            "agent" => Ok(PolicySpec::Agent {
                model: dir(take(1, 1, "agent:DIR")?[0]),
            }),
            "" => Err(bad(format!("has no policy kind; use {GRAMMAR}"))),
            other => Err(bad(format!("is of unknown kind {other:?}; use {GRAMMAR}"))),
        }
    }
}

impl fmt::Display for PolicySpec {
    /// The canonical spelling, which [`PolicySpec::from_str`] reads back.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PolicySpec::Random => f.write_str("random"),
            PolicySpec::PlanDist {
                embedding,
                dynamics,
                planner,
                data,
            } => {
                let name = planner.name();
                write!(
                    f,
                    "plan-dist:{},{},{name}",
                    embedding.display(),
                    dynamics.display()
                )?;
                match data {
                    None => Ok(()),
                    Some(data) => write!(f, ",{}", data.display()),
                }
            }
            PolicySpec::Gcsl { model, acting } => {
                write!(f, "gcsl:{}", model.display())?;
                match acting {
                    None => Ok(()),
                    Some(acting) => write!(f, ",{acting}"),
                }
            }
            PolicySpec::Ddqn { model } => write!(f, "ddqn:{}", model.display()),
            PolicySpec::Ddpg { model } => write!(f, "ddpg:{}", model.display()),
            PolicySpec::Agent { model } => write!(f, "agent:{}", model.display()),
        }
    }
}

impl PolicySpec {
    /// The same spec with every relative directory taken under `root` (a sweep's
    /// directory, which its tasks name their runs' outputs relative to).
    pub fn under(&self, root: &Path) -> PolicySpec {
        let mut spec = self.clone();
        match &mut spec {
            PolicySpec::Random => {}
            PolicySpec::PlanDist {
                embedding,
                dynamics,
                data,
                ..
            } => {
                *embedding = root.join(&*embedding);
                *dynamics = root.join(&*dynamics);
                if let Some(data) = data {
                    *data = root.join(&*data);
                }
            }
            PolicySpec::Gcsl { model, .. }
            | PolicySpec::Ddqn { model }
            | PolicySpec::Ddpg { model }
            | PolicySpec::Agent { model } => *model = root.join(&*model),
        }
        spec
    }

    /// Load the policy for env `env_id` with actions `action_space` (what a random policy
    /// draws from). Each directory must hold the kind of model the spec names, and a
    /// trained policy must have been trained on `env_id`.
    ///
    /// # Errors
    /// A missing or malformed model directory, one that holds another kind of model
    /// (naming what it holds), or a model trained on another env.
    pub fn load(&self, env_id: &str, action_space: &Space) -> Result<LoadedPolicy> {
        let trained_on = |trained: &str, what: &str| {
            if trained == env_id {
                Ok(())
            } else {
                Err(MadError::mismatch(
                    what,
                    format!("it was trained on {trained}, not {env_id}"),
                ))
            }
        };
        Ok(match self {
            PolicySpec::Random => LoadedPolicy {
                policy: Box::new(RandomPolicy::new(action_space.clone())),
                action_bins: None,
            },
            PolicySpec::PlanDist {
                embedding,
                dynamics,
                planner,
                data,
            } => {
                expect_model(embedding, embedding::SPEC_FILE, "an embedding (φ)")?;
                let phi = Embedding::load(embedding)?;
                expect_model(dynamics, dynamics::SPEC_FILE, "a dynamics model (ρ)")?;
                let rho = LatentDynamics::load(dynamics)?;
                trained_on(&phi.spec.env_id, "the embedding")?;
                let action_bins = rho.spec.action_bins;
                let config = planner.config(env_id);
                let policy = match data {
                    Some(data) => PlanDistPolicy::with_dataset(
                        config,
                        phi,
                        rho,
                        &crate::data::npz::read_npz(data)?,
                        &mut stream(0, Stream::Graph),
                    )?,
                    None => PlanDistPolicy::new(config, phi, rho)?,
                };
                LoadedPolicy {
                    policy: Box::new(policy),
                    action_bins,
                }
            }
            PolicySpec::Gcsl { model, acting } => {
                expect_model(model, gcsl::SPEC_FILE, "a GCSL policy")?;
                let mut policy = GcslPolicy::load(model)?;
                if let Some(acting) = acting {
                    policy.set_acting(*acting);
                }
                trained_on(&policy.spec().env_id, "the GCSL policy")?;
                let action_bins = policy.spec().action_bins;
                LoadedPolicy {
                    policy: Box::new(policy),
                    action_bins,
                }
            }
            PolicySpec::Ddqn { model }
            | PolicySpec::Ddpg { model }
            | PolicySpec::Agent { model } => {
                let wanted = match self {
                    PolicySpec::Ddqn { .. } => Some(Algo::Ddqn),
                    PolicySpec::Ddpg { .. } => Some(Algo::Ddpg),
                    _ => None,
                };
                let name = |algo: Option<Algo>| match algo {
                    Some(Algo::Ddqn) => "a DDQN agent",
                    Some(Algo::Ddpg) => "a DDPG agent",
                    None => "a DDQN or DDPG agent",
                };
                expect_model(model, agents::SPEC_FILE, name(wanted))?;
                let spec = agents::load_spec(model)?;
                if let Some(wanted) = wanted.filter(|&w| w != spec.algo) {
                    return Err(MadError::mismatch(
                        format!("`{}`", model.display()),
                        format!(
                            "holds {}, not {}; name it {}:DIR",
                            name(Some(spec.algo)),
                            name(Some(wanted)),
                            spec.algo
                        ),
                    ));
                }
                trained_on(&spec.env_id, "the agent")?;
                LoadedPolicy {
                    policy: agents::load_policy(model)?,
                    action_bins: None,
                }
            }
        })
    }
}

/// Refuse a directory that holds another kind of model than `wanted` (whose spec file is
/// `file`), naming what it holds. A directory that is missing, or holds no model at all,
/// is left to the model's loader, whose error names the missing directory or file.
fn expect_model(dir: &Path, file: &str, wanted: &str) -> Result<()> {
    if !dir.is_dir() || dir.join(file).is_file() {
        return Ok(());
    }
    match MODELS.iter().find(|(f, _)| dir.join(f).is_file()) {
        Some((_, held)) => Err(MadError::mismatch(
            format!("`{}`", dir.display()),
            format!("holds {held}, not {wanted}"),
        )),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(s: &str) -> Result<PolicySpec> {
        s.parse()
    }

    fn refused(s: &str, needle: &str) {
        let e = parse(s).expect_err(s).to_string();
        assert!(e.contains(needle), "{s}: {e}");
        assert!(e.contains(&format!("policy `{s}`")), "{s}: {e}");
    }

    #[test]
    fn every_spelling_parses_and_the_canonical_one_reads_back() {
        let cases = [
            ("random", PolicySpec::Random),
            (
                "plan-dist:p,r",
                PolicySpec::PlanDist {
                    embedding: "p".into(),
                    dynamics: "r".into(),
                    planner: PlannerPreset::Paper,
                    data: None,
                },
            ),
            (
                "plan-dist:p,r,authors-code",
                PolicySpec::PlanDist {
                    embedding: "p".into(),
                    dynamics: "r".into(),
                    planner: PlannerPreset::AuthorsCode,
                    data: None,
                },
            ),
            (
                "plan-dist:p,r,graph,d.npz",
                PolicySpec::PlanDist {
                    embedding: "p".into(),
                    dynamics: "r".into(),
                    planner: PlannerPreset::Graph,
                    data: Some("d.npz".into()),
                },
            ),
            (
                "plan-dist-authors:p,r",
                PolicySpec::PlanDist {
                    embedding: "p".into(),
                    dynamics: "r".into(),
                    planner: PlannerPreset::Authors,
                    data: None,
                },
            ),
            (
                "gcsl:m",
                PolicySpec::Gcsl {
                    model: "m".into(),
                    acting: None,
                },
            ),
            (
                "gcsl:m,sample",
                PolicySpec::Gcsl {
                    model: "m".into(),
                    acting: Some(Acting::Sample),
                },
            ),
            (
                "ddqn:a/b",
                PolicySpec::Ddqn {
                    model: "a/b".into(),
                },
            ),
            ("ddpg:a", PolicySpec::Ddpg { model: "a".into() }),
            ("agent:a", PolicySpec::Agent { model: "a".into() }),
        ];
        for (s, spec) in cases {
            assert_eq!(parse(s).unwrap(), spec, "{s}");
            assert_eq!(parse(&spec.to_string()).unwrap(), spec, "{spec}");
        }
    }

    #[test]
    fn extra_missing_and_unknown_arguments_are_refused_naming_them() {
        refused("random:x", "takes no arguments");
        refused("random:", "takes no arguments");
        refused("ddqn:a,b", "has 2 arguments where ddqn takes at most 1");
        refused("ddqn:a,b", "(extra: b)");
        refused("ddpg:a,b,c", "expected ddpg:DIR (extra: b,c)");
        refused("agent:a,b", "expected agent:DIR");
        refused("gcsl:m,greedy,x", "takes at most 2");
        refused("gcsl:m,fast", "not sample or greedy");
        refused("plan-dist:p,r,authors,x,y", "takes at most 4");
        refused(
            "plan-dist:p,r,graph",
            "expected plan-dist:PHI_DIR,RHO_DIR,graph,DATA",
        );
        refused("plan-dist:p,r,paper,d.npz", "gives a dataset (d.npz)");
        refused("plan-dist:p,r,graph,", "argument 4 is empty");
        refused("plan-dist-authors:p,r,paper", "takes at most 2");
        refused("plan-dist:p,r,best", "names planner \"best\"");
        refused("plan-dist", "expected plan-dist:PHI_DIR,RHO_DIR");
        refused("plan-dist:p", "needs 2 directories");
        refused("ddqn", "needs 1 directory: expected ddqn:DIR");
        refused("ddqn:", "argument 1 is empty");
        refused("oracle", "unknown kind \"oracle\"");
        refused(":x", "no policy kind");
    }

    #[test]
    fn the_serialized_form_is_the_sweep_tasks_one() {
        // A sweep's manifest keys its runs by their tasks' JSON: these must not change.
        let json = |s: &str| serde_json::to_string(&parse(s).unwrap()).unwrap();
        assert_eq!(json("random"), r#"{"kind":"random"}"#);
        assert_eq!(
            json("plan-dist:p,r,authors-code"),
            r#"{"kind":"plan_dist","embedding":"p","dynamics":"r","planner":"authors_code"}"#
        );
        assert_eq!(
            json("gcsl:m,greedy"),
            r#"{"kind":"gcsl","model":"m","acting":"greedy"}"#
        );
        assert_eq!(json("agent:a"), r#"{"kind":"agent","model":"a"}"#);
        assert_eq!(
            json("plan-dist:p,r,graph,d.npz"),
            r#"{"kind":"plan_dist","embedding":"p","dynamics":"r","planner":"graph","data":"d.npz"}"#
        );
        let old: PolicySpec =
            serde_json::from_str(r#"{"kind":"gcsl","model":"m","acting":"sample"}"#).unwrap();
        assert_eq!(old, parse("gcsl:m,sample").unwrap());
        assert!(
            serde_json::from_str::<PolicySpec>(r#"{"kind":"ddqn","model":"m","x":1}"#).is_err()
        );
    }
}
