//! Typed spaces and actions, with Gymnasium's meaning.

use crate::Rng;
use rand::Rng as _;
use serde::{Deserialize, Serialize};
use std::fmt;

/// An observation or action space.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Space {
    /// The integers `0..n`.
    Discrete {
        /// Number of elements.
        n: usize,
    },
    /// A box of `f32` vectors, `low[i] <= x[i] <= high[i]` (bounds may be infinite).
    Box {
        /// Lower bounds, one per element (flattened, row-major).
        #[serde(with = "bounds")]
        low: Vec<f32>,
        /// Upper bounds, one per element.
        #[serde(with = "bounds")]
        high: Vec<f32>,
        /// Shape of a point; its product equals `low.len()`.
        shape: Vec<usize>,
    },
}

impl Space {
    /// A 1-D box from its bounds.
    ///
    /// # Panics
    /// If the bounds differ in length or `low > high` somewhere: a bug in an env definition.
    pub fn box1(low: Vec<f32>, high: Vec<f32>) -> Space {
        assert_eq!(low.len(), high.len(), "box bounds differ in length");
        assert!(
            low.iter().zip(&high).all(|(l, h)| l <= h),
            "box with low > high"
        );
        let shape = vec![low.len()];
        Space::Box { low, high, shape }
    }

    /// Number of scalars in one point: 1 for discrete spaces, the flat size of a box.
    pub fn flat_dim(&self) -> usize {
        match self {
            Space::Discrete { .. } => 1,
            Space::Box { low, .. } => low.len(),
        }
    }

    /// Whether a flat `f32` vector lies inside this box (always false for discrete spaces).
    pub fn contains(&self, x: &[f32]) -> bool {
        match self {
            Space::Discrete { .. } => false,
            Space::Box { low, high, .. } => {
                x.len() == low.len()
                    && x.iter()
                        .zip(low.iter().zip(high))
                        .all(|(v, (l, h))| !v.is_nan() && l <= v && v <= h)
            }
        }
    }

    /// Whether an action belongs to this space.
    pub fn contains_action(&self, action: Action<'_>) -> bool {
        match (self, action) {
            (Space::Discrete { n }, Action::Discrete(a)) => a < *n,
            (Space::Box { .. }, Action::Continuous(x)) => self.contains(x),
            _ => false,
        }
    }

    /// Draw a uniform sample: an index for discrete spaces, a point for bounded boxes.
    /// Unbounded box components are drawn from a standard normal like Gymnasium does
    /// (here: uniform on [-1, 1], since no env of ours samples unbounded actions).
    pub fn sample(&self, rng: &mut Rng) -> SpaceSample {
        match self {
            Space::Discrete { n } => SpaceSample::Discrete(rng.random_range(0..*n)),
            Space::Box { low, high, .. } => SpaceSample::Continuous(
                low.iter()
                    .zip(high)
                    .map(|(&l, &h)| {
                        if l.is_finite() && h.is_finite() {
                            if l == h {
                                l
                            } else {
                                rng.random_range(l..=h)
                            }
                        } else {
                            rng.random_range(-1.0f32..=1.0)
                        }
                    })
                    .collect(),
            ),
        }
    }
}

impl fmt::Display for Space {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Space::Discrete { n } => write!(f, "Discrete({n})"),
            Space::Box { low, high, shape } => {
                let join = |v: &[f32]| {
                    v.iter()
                        .map(|x| format!("{x}"))
                        .collect::<Vec<_>>()
                        .join(", ")
                };
                write!(f, "Box([{}], [{}], {:?})", join(low), join(high), shape)
            }
        }
    }
}

/// An action passed to [`crate::Env::step`], borrowed so stepping never allocates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Action<'a> {
    /// An index into a discrete action space.
    Discrete(usize),
    /// A point of a box action space (flat).
    Continuous(&'a [f32]),
}

/// An owned draw from a [`Space`].
#[derive(Debug, Clone, PartialEq)]
pub enum SpaceSample {
    /// A discrete index.
    Discrete(usize),
    /// A box point.
    Continuous(Vec<f32>),
}

impl SpaceSample {
    /// Borrow as an [`Action`].
    pub fn as_action(&self) -> Action<'_> {
        match self {
            SpaceSample::Discrete(a) => Action::Discrete(*a),
            SpaceSample::Continuous(x) => Action::Continuous(x),
        }
    }
}

/// JSON has no infinities: bounds serialize as numbers, with `"inf"` and `"-inf"` strings
/// for unbounded components (NaN is never a valid bound).
mod bounds {
    use serde::de::Error as _;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    #[derive(Serialize, Deserialize)]
    #[serde(untagged)]
    enum Bound {
        Finite(f32),
        Named(String),
    }

    pub fn serialize<S: Serializer>(v: &[f32], s: S) -> Result<S::Ok, S::Error> {
        let items: Vec<Bound> = v
            .iter()
            .map(|&x| match x {
                f32::INFINITY => Bound::Named("inf".into()),
                f32::NEG_INFINITY => Bound::Named("-inf".into()),
                x => Bound::Finite(x),
            })
            .collect();
        items.serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f32>, D::Error> {
        Vec::<Bound>::deserialize(d)?
            .into_iter()
            .map(|b| match b {
                Bound::Finite(x) => Ok(x),
                Bound::Named(s) if s == "inf" => Ok(f32::INFINITY),
                Bound::Named(s) if s == "-inf" => Ok(f32::NEG_INFINITY),
                Bound::Named(s) => Err(D::Error::custom(format!(
                    "bad bound {s:?}: use a number, \"inf\" or \"-inf\""
                ))),
            })
            .collect()
    }
}
