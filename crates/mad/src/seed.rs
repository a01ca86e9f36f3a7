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
}

impl Stream {
    fn id(self) -> u64 {
        match self {
            Stream::Env => 1,
            Stream::Policy => 2,
            Stream::Buffer => 3,
            Stream::Init => 4,
            Stream::Eval => 5,
        }
    }
}

/// The RNG of `stream` under master seed `seed`.
pub fn stream(seed: u64, stream: Stream) -> Rng {
    let mut rng = Rng::seed_from_u64(seed);
    rng.set_stream(stream.id());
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
}
