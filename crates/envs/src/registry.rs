//! The typed registry: Gymnasium-style ids to environments wrapped in their time limit.

use crate::classic::{Acrobot, CartPole, MountainCar, Pendulum, PendulumVersion};
use crate::{
    EnvError, GoalEnv, GridMap, GridWorld, GridWorldV1, KeyDoor, SawyerReachXyz, TimeLimit,
};
use std::fmt;
use std::path::PathBuf;
use std::str::FromStr;

/// A registered environment, boxed and wrapped in its registered [`TimeLimit`].
pub type RegisteredEnv = TimeLimit<Box<dyn GoalEnv + Send>>;

/// Every environment `mad` knows, by id.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum EnvId {
    /// `MountainCar-v0`.
    MountainCarV0,
    /// `CartPole-v0`.
    CartPoleV0,
    /// `CartPole-v1`.
    CartPoleV1,
    /// `Acrobot-v1`.
    AcrobotV1,
    /// `Pendulum-v0` (gym 0.20; the paper's).
    PendulumV0,
    /// `Pendulum-v1` (Gymnasium).
    PendulumV1,
    /// `GridWorld-v0`: the paper's 40×40 open grid (our reading of its text).
    GridWorldV0,
    /// `GridWorld-v1`: the authors' 41×41 lattice in [−10, 10]² (their `PointmassEnv`).
    GridWorldV1,
    /// `KeyDoor-v0`: the paper's Fig. 1 domain.
    KeyDoorV0,
    /// `SawyerReachXYZ-v0`: the kinematic Sawyer reach surrogate.
    SawyerReachXyzV0,
    /// `grid:PATH`: a grid world over a map file.
    GridMap(PathBuf),
}

impl EnvId {
    /// Every built-in id (grid maps excluded: they need a path).
    pub const BUILTIN: [EnvId; 10] = [
        EnvId::MountainCarV0,
        EnvId::CartPoleV0,
        EnvId::CartPoleV1,
        EnvId::AcrobotV1,
        EnvId::PendulumV0,
        EnvId::PendulumV1,
        EnvId::GridWorldV0,
        EnvId::GridWorldV1,
        EnvId::KeyDoorV0,
        EnvId::SawyerReachXyzV0,
    ];

    /// Where the id stands in [`EnvId::BUILTIN`] (`None`: maps, which need a path). Every
    /// id is matched, so a new env does not compile until it is placed here, and a test
    /// checks that `BUILTIN` holds it at that place.
    pub fn builtin_slot(&self) -> Option<usize> {
        Some(match self {
            EnvId::MountainCarV0 => 0,
            EnvId::CartPoleV0 => 1,
            EnvId::CartPoleV1 => 2,
            EnvId::AcrobotV1 => 3,
            EnvId::PendulumV0 => 4,
            EnvId::PendulumV1 => 5,
            EnvId::GridWorldV0 => 6,
            EnvId::GridWorldV1 => 7,
            EnvId::KeyDoorV0 => 8,
            EnvId::SawyerReachXyzV0 => 9,
            EnvId::GridMap(_) => return None,
        })
    }

    /// The id string (`grid:PATH` for maps).
    pub fn name(&self) -> String {
        match self {
            EnvId::MountainCarV0 => "MountainCar-v0".into(),
            EnvId::CartPoleV0 => "CartPole-v0".into(),
            EnvId::CartPoleV1 => "CartPole-v1".into(),
            EnvId::AcrobotV1 => "Acrobot-v1".into(),
            EnvId::PendulumV0 => "Pendulum-v0".into(),
            EnvId::PendulumV1 => "Pendulum-v1".into(),
            EnvId::GridWorldV0 => "GridWorld-v0".into(),
            EnvId::GridWorldV1 => "GridWorld-v1".into(),
            EnvId::KeyDoorV0 => "KeyDoor-v0".into(),
            EnvId::SawyerReachXyzV0 => "SawyerReachXYZ-v0".into(),
            EnvId::GridMap(p) => format!("grid:{}", p.display()),
        }
    }

    /// Build the environment, wrapped in its registered time limit.
    pub fn make(&self) -> Result<RegisteredEnv, EnvError> {
        let env: Box<dyn GoalEnv + Send> = match self {
            EnvId::MountainCarV0 => Box::new(MountainCar::new()),
            EnvId::CartPoleV0 => Box::new(CartPole::v0()),
            EnvId::CartPoleV1 => Box::new(CartPole::v1()),
            EnvId::AcrobotV1 => Box::new(Acrobot::new()),
            EnvId::PendulumV0 => Box::new(Pendulum::new(PendulumVersion::V0)),
            EnvId::PendulumV1 => Box::new(Pendulum::new(PendulumVersion::V1)),
            EnvId::GridWorldV0 => Box::new(GridWorld::paper()),
            EnvId::GridWorldV1 => Box::new(GridWorldV1::new()),
            EnvId::KeyDoorV0 => Box::new(KeyDoor::new()),
            EnvId::SawyerReachXyzV0 => Box::new(SawyerReachXyz::new()),
            EnvId::GridMap(p) => Box::new(GridWorld::from_file(p)?),
        };
        Ok(TimeLimit::new(env))
    }
}

/// How an env's MAD is known, for measuring a learned distance against it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrueMad {
    /// Exactly, by BFS over its finite states ([`crate::oracle::GroundTruth::new`]).
    Exact,
    /// Approximately, over cells of a low-dimensional continuous state space
    /// ([`crate::oracle::GroundTruth::discretized`]), between a dataset's states.
    Discretized,
    /// Not at all.
    Unknown,
}

/// The cells of a grid env, for coverage figures and rendering.
#[derive(Debug, Clone)]
pub struct GridLayout {
    /// The map: which cells are free.
    pub map: GridMap,
    /// Named cells drawn on it (KeyDoor's key and door).
    pub markers: Vec<(&'static str, (usize, usize))>,
}

/// What may change about an env as it is built ([`EnvId::make_with`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct EnvOptions {
    /// An episode limit replacing the registered one.
    pub max_steps: Option<usize>,
    /// `SawyerReachXYZ-v0`'s success radius in metres (the authors' 0.01; multiworld's
    /// 0.06 otherwise).
    pub sawyer_threshold: Option<f64>,
}

impl EnvId {
    /// How the env's MAD is known. Every id is listed, so a new env must say.
    pub fn true_mad(&self) -> TrueMad {
        match self {
            EnvId::GridWorldV0 | EnvId::GridWorldV1 | EnvId::KeyDoorV0 | EnvId::GridMap(_) => {
                TrueMad::Exact
            }
            EnvId::MountainCarV0 => TrueMad::Discretized,
            EnvId::CartPoleV0
            | EnvId::CartPoleV1
            | EnvId::AcrobotV1
            | EnvId::PendulumV0
            | EnvId::PendulumV1
            | EnvId::SawyerReachXyzV0 => TrueMad::Unknown,
        }
    }

    /// The grid of cells the env moves on (GridWorld-v0, maps, KeyDoor), or `None` for an
    /// env that is not a map of cells (GridWorld-v1 is a lattice of coordinates).
    pub fn grid_layout(&self) -> Result<Option<GridLayout>, EnvError> {
        Ok(match self {
            EnvId::GridWorldV0 => Some(GridLayout {
                map: GridWorld::paper().map().clone(),
                markers: Vec::new(),
            }),
            EnvId::GridMap(p) => Some(GridLayout {
                map: GridWorld::from_file(p)?.map().clone(),
                markers: Vec::new(),
            }),
            EnvId::KeyDoorV0 => {
                let env = KeyDoor::new();
                let (key, door) = env.key_and_door();
                Some(GridLayout {
                    map: env.map().clone(),
                    markers: vec![("key", key), ("door", door)],
                })
            }
            EnvId::MountainCarV0
            | EnvId::CartPoleV0
            | EnvId::CartPoleV1
            | EnvId::AcrobotV1
            | EnvId::PendulumV0
            | EnvId::PendulumV1
            | EnvId::GridWorldV1
            | EnvId::SawyerReachXyzV0 => None,
        })
    }

    /// Build the environment with `options`: its registered time limit or `max_steps`,
    /// Sawyer's success radius.
    ///
    /// # Errors
    /// A limit of 0 or past [`MAX_EPISODE_STEPS`], a Sawyer threshold for another env or
    /// one out of range, a map file that does not load.
    pub fn make_with(&self, options: &EnvOptions) -> Result<RegisteredEnv, EnvError> {
        let made = match options.sawyer_threshold {
            None => self.make()?,
            Some(t) => {
                if *self != EnvId::SawyerReachXyzV0 {
                    return Err(EnvError::InvalidSetting(format!(
                        "a Sawyer success threshold applies to SawyerReachXYZ-v0, not {self}"
                    )));
                }
                TimeLimit::new(
                    Box::new(SawyerReachXyz::with_threshold(t)?) as Box<dyn GoalEnv + Send>
                )
            }
        };
        Ok(match options.max_steps {
            None => made,
            Some(0) => {
                return Err(EnvError::InvalidSetting(
                    "an episode limit (max_steps) must be at least 1".into(),
                ))
            }
            Some(m) if m > MAX_EPISODE_STEPS => {
                return Err(EnvError::InvalidSetting(format!(
                    "an episode limit (max_steps) of {m} is more than the {MAX_EPISODE_STEPS} steps allowed (`mad_envs::registry::MAX_EPISODE_STEPS`)"
                )))
            }
            Some(m) => TimeLimit::with_limit(made.into_inner(), m),
        })
    }
}

/// The longest episode limit an env is built with (`max_steps`): an episode's rows are
/// kept in memory by collection and evaluation, so a mistyped 10¹² must be refused
/// rather than run until memory runs out. The registered limits are 50 to 500 steps.
pub const MAX_EPISODE_STEPS: usize = 100_000_000;

impl fmt::Display for EnvId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.name())
    }
}

impl FromStr for EnvId {
    type Err = EnvError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if let Some(path) = s.strip_prefix("grid:") {
            if path.is_empty() {
                return Err(EnvError::InvalidSetting(
                    "`grid:` needs a map path, e.g. `grid:maps/four_rooms.txt`".into(),
                ));
            }
            return Ok(EnvId::GridMap(PathBuf::from(path)));
        }
        EnvId::BUILTIN
            .iter()
            .find(|id| id.name() == s)
            .cloned()
            .ok_or_else(|| EnvError::UnknownId {
                id: s.to_string(),
                valid: EnvId::BUILTIN
                    .iter()
                    .map(EnvId::name)
                    .chain(["grid:PATH".to_string()])
                    .collect::<Vec<_>>()
                    .join(", "),
            })
    }
}

/// Build an env from its id string.
pub fn make(id: &str) -> Result<RegisteredEnv, EnvError> {
    id.parse::<EnvId>()?.make()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_builtin_id_is_at_its_slot_and_parses_back() {
        for (i, id) in EnvId::BUILTIN.iter().enumerate() {
            assert_eq!(id.builtin_slot(), Some(i), "{id}");
            assert_eq!(id.name().parse::<EnvId>().unwrap(), *id);
        }
        let slots = EnvId::BUILTIN.iter().filter_map(EnvId::builtin_slot).max();
        assert_eq!(slots, Some(EnvId::BUILTIN.len() - 1));
    }
}
