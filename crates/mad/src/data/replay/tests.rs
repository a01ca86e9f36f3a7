//! The replay buffers' tests.

use super::*;
use crate::data::sum_tree::assert_counts_follow;
use crate::error::MadError;
use mad_envs::Action;
use mad_nn::tensor_file::{tensors_from_bytes, tensors_to_bytes};
use rand::Rng as _;
use rand::SeedableRng;
use std::collections::HashMap;

const OBS_DIM: usize = 2;

fn discrete() -> Space {
    Space::Discrete { n: 5 }
}

fn continuous() -> Space {
    Space::box1(vec![-1.0; 3], vec![1.0; 3])
}

/// Push transition number `k` (its observations, action and reward all encode `k`).
fn push_kth(push: &mut impl FnMut(Transition<'_>) -> usize, space: &Space, k: usize) -> usize {
    let obs = [k as f32, -(k as f32)];
    let next_obs = [k as f32 + 0.5, 0.0];
    let row = [k as f32 / 100.0; 3];
    let action = match space {
        Space::Discrete { n } => Action::Discrete(k % n),
        Space::Box { .. } => Action::Continuous(&row),
    };
    push(Transition {
        obs: &obs,
        action,
        reward: k as f32,
        next_obs: &next_obs,
        terminated: k % 3 == 0,
        truncated: k % 5 == 0,
    })
}

/// The buffer's parts written to safetensors bytes and read back, as a checkpoint does.
fn saved(parts: &[(String, TensorRef<'_>)]) -> HashMap<String, Tensor> {
    let bytes = tensors_to_bytes(parts, HashMap::new()).unwrap();
    tensors_from_bytes(&bytes).unwrap().tensors
}

fn taker(mut tensors: HashMap<String, Tensor>) -> impl FnMut(&str) -> Result<Tensor> {
    move |name| {
        tensors
            .remove(name)
            .ok_or_else(|| MadError::input(name, "missing"))
    }
}

/// Each batch row is the transition of its slot.
fn assert_rows_match(buffer: &ReplayBuffer, batch: &TransitionBatch) {
    for (row, &slot) in batch.indices.iter().enumerate() {
        let t = buffer.get(slot);
        let d = buffer.obs_dim();
        assert_eq!(&batch.obs[row * d..(row + 1) * d], t.obs);
        assert_eq!(&batch.next_obs[row * d..(row + 1) * d], t.next_obs);
        assert_eq!(batch.actions.get(row), t.action);
        assert_eq!(batch.rewards[row], t.reward);
        assert_eq!(batch.terminated[row], t.terminated);
        assert_eq!(batch.truncated[row], t.truncated);
    }
}

#[test]
fn ring_overwrites_the_oldest_first() {
    let space = discrete();
    let mut buffer = ReplayBuffer::new(3, OBS_DIM, &space).unwrap();
    let slots: Vec<usize> = (0..5)
        .map(|k| push_kth(&mut |t| buffer.push(t), &space, k))
        .collect();
    assert_eq!(slots, [0, 1, 2, 0, 1]);
    assert_eq!((buffer.len(), buffer.capacity()), (3, 3));
    // Slot 0 holds transition 3, slot 1 transition 4, slot 2 still transition 2.
    for (slot, k) in [(0, 3), (1, 4), (2, 2)] {
        let t = buffer.get(slot);
        assert_eq!(t.obs, [k as f32, -(k as f32)]);
        assert_eq!(t.action, Action::Discrete(k));
        assert_eq!(t.reward, k as f32);
        assert_eq!(t.terminated, k % 3 == 0);
    }
    // Full, it no longer grows its arrays.
    assert_eq!(buffer.obs.len(), 3 * OBS_DIM);
}

#[test]
fn uniform_sampling_covers_every_filled_slot() {
    let space = continuous();
    let mut buffer = ReplayBuffer::new(10, OBS_DIM, &space).unwrap();
    let mut rng = Rng::seed_from_u64(4);
    let mut batch = TransitionBatch::default();
    for k in 0..4 {
        push_kth(&mut |t| buffer.push(t), &space, k);
    }
    buffer.sample(&mut rng, 100, &mut batch);
    assert!(batch.indices.iter().all(|&slot| slot < 4));
    assert_rows_match(&buffer, &batch);

    for k in 4..23 {
        push_kth(&mut |t| buffer.push(t), &space, k);
    }
    let mut counts = [0usize; 10];
    for _ in 0..500 {
        buffer.sample(&mut rng, 100, &mut batch);
        assert_eq!(batch.len(), 100);
        assert!(batch.weights.iter().all(|&w| w == 1.0));
        batch.indices.iter().for_each(|&slot| counts[slot] += 1);
    }
    assert_rows_match(&buffer, &batch);
    assert_counts_follow(&counts, &[1.0; 10]);
}

fn per_config() -> PrioritizedReplayConfig {
    PrioritizedReplayConfig {
        alpha: 0.6,
        beta: 0.4,
        epsilon: 0.01,
    }
}

#[test]
fn prioritized_sampling_follows_priorities() {
    let space = discrete();
    let config = per_config();
    let mut replay =
        PrioritizedReplay::new(16, OBS_DIM, &space, &config, &DrawRules::default()).unwrap();
    for k in 0..12 {
        push_kth(&mut |t| replay.push(t), &space, k);
    }
    let slots: Vec<usize> = (0..12).collect();
    let td_errors: Vec<f32> = (0..12).map(|k| [0.0, -0.5, 2.0, 0.1][k % 4]).collect();
    replay.update_priorities(&slots, &td_errors);
    let mut priorities = vec![0.0f64; 16]; // slots 12..16 are empty
    for (&slot, &delta) in slots.iter().zip(&td_errors) {
        priorities[slot] = (f64::from(delta.abs()) + config.epsilon).powf(config.alpha);
        assert_eq!(replay.priority(slot), priorities[slot] as f32);
    }

    let mut rng = Rng::seed_from_u64(5);
    let mut batch = TransitionBatch::default();
    let mut counts = vec![0usize; 16];
    let total: f64 = slots.iter().map(|&s| f64::from(replay.priority(s))).sum();
    for _ in 0..2000 {
        replay.sample(&mut rng, 32, &mut batch);
        // w = (N·P)^(−β) over the batch's largest, i.e. (p_min / p)^β.
        let weight =
            |slot: usize| (12.0 * f64::from(replay.priority(slot)) / total).powf(-config.beta);
        let max = batch.indices.iter().map(|&s| weight(s)).fold(0.0, f64::max);
        for (&slot, &w) in batch.indices.iter().zip(&batch.weights) {
            counts[slot] += 1;
            assert!((f64::from(w) - weight(slot) / max).abs() < 1e-6);
        }
    }
    assert_rows_match(replay.buffer(), &batch);
    assert_counts_follow(&counts, &priorities);
}

#[test]
fn new_transitions_get_the_largest_priority() {
    let space = discrete();
    let mut replay =
        PrioritizedReplay::new(4, OBS_DIM, &space, &per_config(), &DrawRules::default()).unwrap();
    let first = push_kth(&mut |t| replay.push(t), &space, 0);
    assert_eq!(replay.priority(first), 1.0);
    replay.update_priorities(&[first], &[3.0]);
    let high = replay.priority(first);
    assert!(high > 1.0);
    // The largest priority given so far, even after it was lowered again.
    replay.update_priorities(&[first], &[0.0]);
    let second = push_kth(&mut |t| replay.push(t), &space, 1);
    assert_eq!(replay.priority(second), high);
}

#[test]
fn checkpoint_round_trip_draws_the_same_batches() {
    // Uniform, discrete actions, wrapped around the ring.
    let space = discrete();
    let mut buffer = ReplayBuffer::new(7, OBS_DIM, &space).unwrap();
    for k in 0..11 {
        push_kth(&mut |t| buffer.push(t), &space, k);
    }
    let mut restored = ReplayBuffer::restore(
        7,
        OBS_DIM,
        &space,
        "replay",
        taker(saved(&buffer.checkpoint_parts("replay"))),
    )
    .unwrap();
    assert_eq!(restored, buffer);
    let mut rng = Rng::seed_from_u64(6);
    let (mut a, mut b) = (TransitionBatch::default(), TransitionBatch::default());
    for k in 11..20 {
        push_kth(&mut |t| buffer.push(t), &space, k);
        push_kth(&mut |t| restored.push(t), &space, k);
        buffer.sample(&mut rng.clone(), 10, &mut a);
        restored.sample(&mut rng, 10, &mut b);
        assert_eq!(a, b);
    }

    // Prioritized, continuous actions, partly filled, with updated priorities.
    let space = continuous();
    let config = per_config();
    let mut replay =
        PrioritizedReplay::new(50, OBS_DIM, &space, &config, &DrawRules::default()).unwrap();
    let mut rng = Rng::seed_from_u64(7);
    for k in 0..30 {
        push_kth(&mut |t| replay.push(t), &space, k);
        replay.sample(&mut rng, 4, &mut a);
        let td_errors: Vec<f32> = (0..4).map(|_| rng.random_range(-2.0..2.0)).collect();
        replay.update_priorities(&a.indices, &td_errors);
    }
    let parts = saved(&replay.checkpoint_parts("per"));
    let mut restored = PrioritizedReplay::restore(
        50,
        OBS_DIM,
        &space,
        &config,
        &DrawRules::default(),
        "per",
        taker(parts),
    )
    .unwrap();
    for k in 30..40 {
        for r in [&mut replay, &mut restored] {
            push_kth(&mut |t| r.push(t), &space, k);
        }
        replay.sample(&mut rng.clone(), 8, &mut a);
        restored.sample(&mut rng, 8, &mut b);
        assert_eq!(a, b);
        let td_errors: Vec<f32> = (0..8).map(|i| i as f32 * 0.3).collect();
        replay.update_priorities(&a.indices, &td_errors);
        restored.update_priorities(&b.indices, &td_errors);
    }
    assert_eq!(restored.tree.leaves(), replay.tree.leaves());
    assert_eq!(restored.tree.total(), replay.tree.total());
}

#[test]
fn restoring_a_malformed_checkpoint_errors() {
    let space = continuous();
    let config = per_config();
    let mut replay =
        PrioritizedReplay::new(8, OBS_DIM, &space, &config, &DrawRules::default()).unwrap();
    for k in 0..5 {
        push_kth(&mut |t| replay.push(t), &space, k);
    }
    let good = saved(&replay.checkpoint_parts("per"));
    let restore = |tensors: HashMap<String, Tensor>, capacity: usize, space: &Space| {
        PrioritizedReplay::restore(
            capacity,
            OBS_DIM,
            space,
            &config,
            &DrawRules::default(),
            "per",
            taker(tensors),
        )
    };
    assert!(restore(good.clone(), 8, &space).is_ok());

    let with = |name: &str, t: Tensor| {
        let mut tensors = good.clone();
        tensors.insert(name.to_string(), t);
        tensors
    };
    let mut missing = good.clone();
    missing.remove("per_rewards");
    let bad = [
        ("missing rewards", missing),
        ("short obs", with("per_obs", Tensor::F32(vec![0.0; 9]))),
        (
            "long next_obs",
            with("per_next_obs", Tensor::F32(vec![0.0; 11])),
        ),
        (
            "short actions",
            with("per_actions", Tensor::F32(vec![0.0; 14])),
        ),
        (
            "integer actions",
            with("per_actions", Tensor::I64(vec![0; 15])),
        ),
        (
            "f64 rewards",
            with("per_rewards", Tensor::F64(vec![0.0; 5])),
        ),
        (
            "flag of 2",
            with("per_truncated", Tensor::U8(vec![0, 0, 2, 0, 0])),
        ),
        (
            "negative count",
            with("per_n_pushed", Tensor::I64(vec![-1])),
        ),
        ("two counts", with("per_n_pushed", Tensor::I64(vec![5, 5]))),
        ("more pushed", with("per_n_pushed", Tensor::I64(vec![6]))),
        (
            "zero priority",
            with("per_priorities", Tensor::F32(vec![1.0, 0.0, 1.0, 1.0, 1.0])),
        ),
        (
            "priority above the max",
            with("per_priorities", Tensor::F32(vec![2.0; 5])),
        ),
        (
            "priorities of the capacity",
            with("per_priorities", Tensor::F32(vec![1.0; 8])),
        ),
        (
            "NaN max",
            with("per_max_priority", Tensor::F32(vec![f32::NAN])),
        ),
    ];
    for (what, tensors) in bad {
        assert!(restore(tensors, 8, &space).is_err(), "{what}");
    }
    // Another capacity or action space than the saved one.
    assert!(restore(good.clone(), 4, &space).is_err());
    assert!(restore(good.clone(), 8, &discrete()).is_err());
    assert!(restore(good, 0, &space).is_err());
}

#[test]
fn bad_settings_are_errors() {
    assert!(ReplayBuffer::new(0, OBS_DIM, &discrete()).is_err());
    let bad_configs = [
        PrioritizedReplayConfig {
            alpha: -1.0,
            ..per_config()
        },
        PrioritizedReplayConfig {
            beta: f64::NAN,
            ..per_config()
        },
        PrioritizedReplayConfig {
            epsilon: 0.0,
            ..per_config()
        },
    ];
    for config in bad_configs {
        assert!(
            PrioritizedReplay::new(4, OBS_DIM, &discrete(), &config, &DrawRules::default())
                .is_err()
        );
    }
}

fn machin_rules() -> DrawRules {
    DrawRules {
        unique: false,
        beta_increment: 0.001,
        new_priority: NewPriority::Renormalized,
    }
}

#[test]
fn unique_draws_hold_distinct_slots_and_cover_the_buffer_uniformly() {
    let space = discrete();
    let mut buffer = ReplayBuffer::new(40, OBS_DIM, &space).unwrap();
    for k in 0..30 {
        push_kth(&mut |t| buffer.push(t), &space, k);
    }
    let mut rng = Rng::seed_from_u64(8);
    let mut batch = TransitionBatch::default();
    let mut counts = vec![0usize; 30];
    for _ in 0..3000 {
        buffer.sample_unique(&mut rng, 10, &mut batch);
        let mut slots = batch.indices.clone();
        slots.sort_unstable();
        slots.dedup();
        assert_eq!(slots.len(), 10, "a slot drawn twice: {:?}", batch.indices);
        batch.indices.iter().for_each(|&slot| counts[slot] += 1);
    }
    assert_rows_match(&buffer, &batch);
    assert_counts_follow(&counts, &[1.0; 30]);
    // The whole buffer is a valid batch: every slot once.
    buffer.sample_unique(&mut rng, 30, &mut batch);
    let mut slots = batch.indices.clone();
    slots.sort_unstable();
    assert_eq!(slots, (0..30).collect::<Vec<_>>());
}

#[test]
fn renormalized_new_priorities_follow_machin() {
    let space = discrete();
    let config = per_config();
    let mut replay = PrioritizedReplay::new(8, OBS_DIM, &space, &config, &machin_rules()).unwrap();
    // machin 0.4.2: priority = (largest leaf + ε)^α, the largest leaf 0 at first.
    let mut largest = 0.0f64;
    for k in 0..4 {
        let slot = push_kth(&mut |t| replay.push(t), &space, k);
        let want = (largest + config.epsilon).powf(config.alpha);
        assert!((f64::from(replay.priority(slot)) - want).abs() < 1e-6);
        largest = want;
    }
    assert!((f64::from(replay.priority(0)) - 0.01f64.powf(0.6)).abs() < 1e-7);
    // A large TD error sets the largest leaf; a new transition is normalized from it
    // and ranks below it.
    replay.update_priorities(&[0], &[9.0]);
    let top = f64::from(replay.priority(0));
    let slot = push_kth(&mut |t| replay.push(t), &space, 4);
    let p = f64::from(replay.priority(slot));
    assert!((p - (top + config.epsilon).powf(config.alpha)).abs() < 1e-5);
    assert!(p < top);
}

#[test]
fn beta_grows_by_its_increment_per_batch_up_to_one() {
    let space = discrete();
    let config = per_config();
    let mut replay = PrioritizedReplay::new(16, OBS_DIM, &space, &config, &machin_rules()).unwrap();
    for k in 0..12 {
        push_kth(&mut |t| replay.push(t), &space, k);
    }
    let slots: Vec<usize> = (0..12).collect();
    let td: Vec<f32> = (0..12).map(|k| k as f32 * 0.25).collect();
    replay.update_priorities(&slots, &td);
    let mut rng = Rng::seed_from_u64(9);
    let mut batch = TransitionBatch::default();
    let total: f64 = slots.iter().map(|&s| f64::from(replay.priority(s))).sum();
    for k in 0..700 {
        let beta = replay.beta();
        assert!(
            (beta - (0.4 + 0.001 * k as f64).min(1.0)).abs() < 1e-9,
            "batch {k}"
        );
        replay.sample(&mut rng, 8, &mut batch);
        // The batch was weighted with the β before its draw.
        let weight = |slot: usize| (12.0 * f64::from(replay.priority(slot)) / total).powf(-beta);
        let max = batch.indices.iter().map(|&s| weight(s)).fold(0.0, f64::max);
        for (&slot, &w) in batch.indices.iter().zip(&batch.weights) {
            assert!((f64::from(w) - weight(slot) / max).abs() < 1e-5);
        }
    }
    assert_eq!(replay.beta(), 1.0);

    // A checkpoint keeps the annealed β.
    let mut fresh = PrioritizedReplay::new(16, OBS_DIM, &space, &config, &machin_rules()).unwrap();
    push_kth(&mut |t| fresh.push(t), &space, 0);
    fresh.sample(&mut rng, 4, &mut batch);
    let parts = saved(&fresh.checkpoint_parts("per"));
    assert!(parts.contains_key("per_beta"));
    let restored = PrioritizedReplay::restore(
        16,
        OBS_DIM,
        &space,
        &config,
        &machin_rules(),
        "per",
        taker(parts),
    )
    .unwrap();
    assert_eq!(restored.beta(), fresh.beta());
    assert!((restored.beta() - 0.401).abs() < 1e-12);
    // A fixed β saves none.
    let fixed =
        PrioritizedReplay::new(16, OBS_DIM, &space, &config, &DrawRules::default()).unwrap();
    assert!(!saved(&fixed.checkpoint_parts("per")).contains_key("per_beta"));
}

#[test]
fn draw_rules_that_do_not_fit_the_replay_are_refused_by_name() {
    let space = discrete();
    let mut config = ReplayConfig {
        capacity: 10,
        prioritized: None,
        draw: DrawRules {
            beta_increment: 0.001,
            ..DrawRules::default()
        },
    };
    let e = Replay::new(&config, OBS_DIM, &space)
        .unwrap_err()
        .to_string();
    assert!(e.contains("replay.draw.beta_increment"), "{e}");
    config.draw = DrawRules {
        new_priority: NewPriority::Renormalized,
        ..DrawRules::default()
    };
    let e = Replay::new(&config, OBS_DIM, &space)
        .unwrap_err()
        .to_string();
    assert!(e.contains("replay.draw.new_priority"), "{e}");
    config.prioritized = Some(per_config());
    config.draw = DrawRules {
        unique: true,
        ..DrawRules::default()
    };
    let e = Replay::new(&config, OBS_DIM, &space)
        .unwrap_err()
        .to_string();
    assert!(e.contains("replay.draw.unique"), "{e}");
    config.draw = DrawRules {
        beta_increment: -0.1,
        ..DrawRules::default()
    };
    let e = Replay::new(&config, OBS_DIM, &space)
        .unwrap_err()
        .to_string();
    assert!(e.contains("replay.draw.beta_increment"), "{e}");
    // A config file written before the rules existed reads as ours.
    let old: ReplayConfig =
        serde_json::from_str(r#"{"capacity": 10, "prioritized": null}"#).unwrap();
    assert_eq!(old.draw, DrawRules::default());
}
