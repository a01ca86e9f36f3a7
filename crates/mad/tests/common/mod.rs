//! What several integration tests share (`mod common;` in each).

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
