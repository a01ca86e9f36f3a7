//! One master seed split into named, independent streams.
//!
//! Each stream is a [`ChaCha8Rng`](rand_chacha::ChaCha8Rng) seeded with the master seed and
//! a ChaCha *stream id* derived from the stream's name, so adding a stream never shifts
//! the numbers of another.

use mad_envs::Rng;
use rand::SeedableRng;

/// The named random streams of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stream {
    /// Environment resets.
    Env,
    /// Action choices of data-collection and evaluation policies.
    Policy,
    /// Replay-buffer and pair sampling.
    Buffer,
    /// Network initialization.
    Init,
    /// Evaluation goals and episodes.
    Eval,
    /// The graph planner's waypoints (its candidate subsample and first waypoint).
    Graph,
}

impl Stream {
    fn id(self) -> u64 {
        match self {
            Stream::Env => 1,
            Stream::Policy => 2,
            Stream::Buffer => 3,
            Stream::Init => 4,
            Stream::Eval => 5,
            Stream::Graph => 6,
        }
    }
}

/// The RNG of `stream` under master seed `seed`.
pub fn stream(seed: u64, stream: Stream) -> Rng {
    let mut rng = Rng::seed_from_u64(seed);
    rng.set_stream(stream.id());
    rng
}

/// Words of a stream set aside for each epoch of [`epoch_stream`]: 2⁴⁰ (8 TiB of random
/// bytes), so 2²⁸ epochs fit in one ChaCha stream.
const EPOCH_WORDS_LOG2: u32 = 40;

/// The RNG of epoch `epoch` of `stream` under master seed `seed`: the stream started at
/// word 2⁴⁰·epoch, so an epoch's draws are the same whether a run reaches it directly or
/// resumes in it, and no epoch's draws overlap another's.
pub fn epoch_stream(seed: u64, stream_id: Stream, epoch: u64) -> Rng {
    let mut rng = stream(seed, stream_id);
    rng.set_word_pos(u128::from(epoch) << EPOCH_WORDS_LOG2);
    rng
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng as _;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: u64 = stream(7, Stream::Env).random();
        let b: u64 = stream(7, Stream::Env).random();
        let c: u64 = stream(7, Stream::Policy).random();
        let d: u64 = stream(8, Stream::Env).random();
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_ne!(a, d);
    }

    #[test]
    fn epoch_streams_are_reproducible_and_distinct() {
        let e0: u64 = epoch_stream(7, Stream::Buffer, 0).random();
        let e1: u64 = epoch_stream(7, Stream::Buffer, 1).random();
        assert_eq!(e0, stream(7, Stream::Buffer).random::<u64>());
        assert_eq!(e1, epoch_stream(7, Stream::Buffer, 1).random::<u64>());
        assert_ne!(e0, e1);
    }
}
