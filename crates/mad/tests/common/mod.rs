//! What several integration tests share (`mod common;` in each).
#![allow(dead_code)] // each test binary uses its own subset

use mad::data::collect::{collect, CollectConfig};
use mad::data::Dataset;
use mad::envs::{Env, EnvId, GridMap, GridWorld, TimeLimit};
use mad::policy::RandomPolicy;
use std::path::Path;

/// `episodes` random-policy trajectories of `steps` steps (seed 0) on the grid map in the
/// file `map`, and the map's `grid:PATH` id.
pub fn random_walks_on_map(map: &Path, episodes: usize, steps: usize) -> (EnvId, Dataset) {
    let id: EnvId = format!("grid:{}", map.display()).parse().unwrap();
    let grid = GridMap::from_file(map).unwrap();
    let mut env = TimeLimit::with_limit(GridWorld::from_map(id.name(), grid), steps);
    let mut policy = RandomPolicy::new(env.spec().action_space.clone());
    let config = CollectConfig {
        n_episodes: episodes,
        max_steps: None,
        seed: 0,
    };
    let data = collect(&mut env, &id.name(), &mut policy, config, |_, _| {}).unwrap();
    (id, data)
}

/// Every file under `dir`, by path relative to it, with its bytes (sorted), to assert that
/// a refused run changed nothing.
pub fn snapshot(dir: &Path) -> Vec<(std::path::PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                todo.push(p);
            } else {
                let bytes = std::fs::read(&p).unwrap();
                out.push((p.strip_prefix(dir).unwrap().to_path_buf(), bytes));
            }
        }
    }
    out.sort();
    out
}
