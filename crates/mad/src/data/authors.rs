//! The datasets the paper's authors committed (lorenzosteccanella/SRL), converted by
//! `data/authors/convert.py` into this project's format and compiled into the library, so
//! `mad experiment paper --datasets authors` runs the paper's experiments on the paper's
//! own data with nothing beside the binary. `data/authors/README.md` has their provenance
//! (repository, branch, commit, blob id, sha256) and what each file holds.

use super::npz::read_npz;
use super::Dataset;
use crate::error::{MadError, Result};
use std::path::Path;

/// One committed dataset.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AuthorsDataset {
    /// The name of the authors' file (and of ours: `data/authors/NAME.npz`).
    pub name: &'static str,
    /// The env id the converted file records.
    pub env: &'static str,
    /// Trajectories in the file.
    pub trajectories: usize,
    /// The converted file's bytes.
    pub bytes: &'static [u8],
}

macro_rules! committed {
    ($name:literal, $env:literal, $n:literal) => {
        AuthorsDataset {
            name: $name,
            env: $env,
            trajectories: $n,
            bytes: include_bytes!(concat!("../../../../data/authors/", $name, ".npz")),
        }
    };
}

/// The committed datasets behind Table 1 and Figs. 3–4 that this project's envs can run
/// (Reach, recorded in MuJoCo's FetchReach, and KeyDoorPos, whose env is not registered,
/// are in `data/authors/` but not here: see its README).
pub const DATASETS: [AuthorsDataset; 5] = [
    committed!("MountainCar", "MountainCar-v0", 100),
    committed!("CartPole", "CartPole-v0", 200),
    committed!("Acrobot", "Acrobot-v1", 100),
    committed!("Pendulum", "Pendulum-v0", 100),
    committed!("PointMass", "GridWorld-v1", 100),
];

/// The committed dataset recorded in `env`, if the authors committed one.
pub fn for_env(env: &str) -> Option<&'static AuthorsDataset> {
    DATASETS.iter().find(|d| d.env == env)
}

/// The committed dataset named `name`.
///
/// # Errors
/// When there is none by that name; the message lists the names.
pub fn by_name(name: &str) -> Result<&'static AuthorsDataset> {
    DATASETS.iter().find(|d| d.name == name).ok_or_else(|| {
        MadError::input(
            format!("authors' dataset `{name}`"),
            format!(
                "is not one of the committed datasets ({})",
                DATASETS.map(|d| d.name).join(", ")
            ),
        )
    })
}

impl AuthorsDataset {
    /// Write the file to `path` (atomically) and read it back, checking it is what this
    /// table says it is.
    ///
    /// # Errors
    /// On a failed write, or a file whose env or trajectory count is not the table's.
    pub fn write(&self, path: &Path) -> Result<Dataset> {
        crate::io::write_atomic(path, self.bytes)?;
        let data = read_npz(path)?;
        let n = data.n_trajectories();
        if data.meta.env_id != self.env || n != self.trajectories {
            return Err(MadError::input(
                format!("the compiled-in authors' dataset {}", self.name),
                format!(
                    "records {} with {n} trajectories, not {} with {}; rebuild from data/authors/",
                    data.meta.env_id, self.env, self.trajectories
                ),
            ));
        }
        Ok(data)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_committed_dataset_is_the_env_and_size_the_table_says() {
        let dir = std::env::temp_dir().join(format!("mad-authors-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for d in &DATASETS {
            let data = d.write(&dir.join(format!("{}.npz", d.name))).unwrap();
            let id: mad_envs::EnvId = d.env.parse().unwrap();
            // The env is registered, and its spaces are the file's.
            let env = id.make().unwrap();
            let spec = mad_envs::Env::spec(&env);
            assert_eq!(
                spec.observation_space, data.meta.observation_space,
                "{}",
                d.name
            );
            assert_eq!(spec.action_space, data.meta.action_space, "{}", d.name);
        }
        std::fs::remove_dir_all(&dir).unwrap();
        assert!(by_name("Reach").is_err());
        assert_eq!(for_env("CartPole-v0").unwrap().name, "CartPole");
    }
}
