//! Every generator a run draws from, each for one purpose and derived from the run's one
//! recorded seed (see [`crate::learn::run::online`] for which purpose is which): a replay builds the
//! same ones. Its own file so that whoever needs a generator (the team's gold draws, the
//! online learner, adapt) reads it here rather than from one another.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The seed of a run, a session or a pretraining when none is given.
pub const DEFAULT_SEED: u64 = 0;

/// A generator for one purpose, derived from the run's seed.
pub fn rng(seed: u64, purpose: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ purpose)
}

/// The generator episode `index` of a stream is rolled out with.
pub fn episode_rng(seed: u64, index: usize) -> ChaCha8Rng {
    rng(seed, 1_000_000 + index as u64)
}
