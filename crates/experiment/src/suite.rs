//! Manifests of whole experiments, built from typed settings (deterministic: the same
//! arguments give the same file, byte for byte).
//!
//! * [`smoke`]: the paper's offline chain on GridWorld-v1 in seconds (collect → φ → ρ and
//!   GCSL → evaluation), for tests and for checking a cluster.

use super::manifest::{check_seeds, Manifest, ManifestBuilder};
use super::task::{
    CollectTask, Collector, DynamicsTask, EmbeddingTask, EvalPolicy, EvalTask, GcslTask, Planner,
    PolicySpec, Task,
};
use mad::agents::gcsl::{self, Acting, GcslConfig};
use mad::dynamics::{DynamicsConfig, DynamicsPreset};
use mad::embedding::{EmbeddingConfig, Preset};
use mad::error::Result;
use mad::run::Schedule;
use std::path::{Path, PathBuf};

/// A one-thread schedule without checkpoints: a sweep's runs share the cores, and a
/// killed run starts over from its staging directory.
pub fn run_schedule(steps: usize, log_every: usize) -> Schedule {
    Schedule {
        steps,
        log_every: log_every.min(steps).max(1),
        checkpoint_every: None,
        threads: 1,
    }
}

/// The smoke chain on GridWorld-v1 for each seed: 20 random 50-step trajectories, φ for
/// 300 steps and ρ for 200 (quick preset), GCSL for 300, then Plan-Dist, GCSL and a
/// random policy for 2 000 env steps each on the same goals. About a second per seed.
pub fn smoke(root: &Path, seeds: usize) -> Result<Manifest<Task>> {
    check_seeds(seeds, |n| Ok(build_smoke(root, n)?.len()))?;
    build_smoke(root, seeds)
}

fn build_smoke(root: &Path, seeds: usize) -> Result<Manifest<Task>> {
    let mut b = ManifestBuilder::new();
    let env = "GridWorld-v1";
    for seed in 0..seeds as u64 {
        let dir = |what: &str| PathBuf::from(format!("smoke/s{seed}/{what}"));
        let data = b.add(
            dir("collect"),
            &[],
            Task::Collect(CollectTask {
                env: env.into(),
                collector: Collector::Random,
                episodes: 20,
                max_steps: None,
                discretize: None,
                seed,
            }),
        );
        let mut phi_config = EmbeddingConfig::preset(Preset::Quick);
        phi_config.schedule = run_schedule(300, 50);
        let phi = b.add(
            dir("phi"),
            &[data],
            Task::Embedding(EmbeddingTask {
                data: dir("collect"),
                config: phi_config,
                seed,
            }),
        );
        let mut rho_config = DynamicsConfig::preset(DynamicsPreset::Quick);
        rho_config.schedule = run_schedule(200, 50);
        let rho = b.add(
            dir("rho"),
            &[data, phi],
            Task::Dynamics(DynamicsTask {
                data: dir("collect"),
                embedding: dir("phi"),
                config: rho_config,
                seed,
            }),
        );
        let mut gcsl_config = GcslConfig::preset(gcsl::Preset::Quick, gcsl::Variant::Gcsl);
        gcsl_config.schedule = run_schedule(300, 100);
        let g = b.add(
            dir("gcsl"),
            &[data],
            Task::Gcsl(GcslTask {
                data: dir("collect"),
                config: gcsl_config,
                seed,
            }),
        );
        b.add(
            dir("eval"),
            &[phi, rho, g],
            Task::Eval(EvalTask {
                env: env.into(),
                policies: vec![
                    EvalPolicy {
                        label: "plan_dist".into(),
                        policy: PolicySpec::PlanDist {
                            embedding: dir("phi"),
                            dynamics: dir("rho"),
                            planner: Planner::Paper,
                            data: None,
                        },
                    },
                    EvalPolicy {
                        label: "gcsl".into(),
                        policy: PolicySpec::Gcsl {
                            model: dir("gcsl"),
                            acting: Some(Acting::Greedy),
                        },
                    },
                    EvalPolicy {
                        label: "random".into(),
                        policy: PolicySpec::Random,
                    },
                ],
                env_steps: 2000,
                seed,
                sawyer_threshold: None,
            }),
        );
    }
    b.build(root)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeds_1e12_are_refused_before_the_manifest_is_built() {
        let root = std::env::temp_dir().join("mad-suite-seeds");
        for seeds in [1_000_000_000_000, usize::MAX] {
            let e = smoke(&root, seeds).unwrap_err().to_string();
            assert!(e.contains("`seeds`") && e.contains("100000 runs"), "{e}");
            let mut paper = crate::paper::PaperSettings::quick(seeds);
            paper.envs = vec!["GridWorld-v1".into()];
            let e = crate::paper::manifest(&root, &paper)
                .unwrap_err()
                .to_string();
            assert!(e.contains("`seeds`") && e.contains("100000 runs"), "{e}");
        }
        assert_eq!(smoke(&root, 2).unwrap().len(), 10);
        assert!(!root.exists(), "nothing is written");
    }

    #[test]
    fn a_manifest_is_the_same_bytes_every_time_and_reads_back_whole() {
        let root = std::env::temp_dir().join(format!("mad-suite-{}", std::process::id()));
        let a = smoke(&root, 3).unwrap();
        let b = smoke(&root, 3).unwrap();
        assert_eq!(a.to_jsonl(), b.to_jsonl());
        a.write().unwrap();
        let back: Manifest<Task> = Manifest::read(&root.join("manifest.jsonl")).unwrap();
        assert_eq!(back, a);
        assert_eq!(a.stages().len(), 4);
        // Every input a task names is an output of one of its dependencies.
        for r in &a.runs {
            let text = serde_json::to_string(&r.task).unwrap();
            for other in &a.runs {
                let named = text.contains(&format!("\"{}\"", other.out.display()));
                assert_eq!(named, r.deps.contains(&other.index), "run {}", r.index);
            }
        }
        std::fs::remove_dir_all(&root).unwrap();
    }
}
