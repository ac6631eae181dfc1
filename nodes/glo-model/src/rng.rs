//! Deterministic random streams: every random choice of the model draws from a stream named by
//! (scenario seed, purpose, environment, episode, agent), so that a decentralised gateway can
//! reproduce its own stream without talking to anyone.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// What a stream is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u64)]
pub enum Purpose {
    EdPlacement = 1,
    Association = 2,
    ObservationNoise = 3,
    RandomPolicy = 4,
    Dynamics = 5,
}

/// SplitMix64 finaliser: a well-mixed 64-bit hash step.
pub fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The stream for `purpose` of environment `env`, episode `episode`, agent `agent`.
pub fn stream(seed: u64, purpose: Purpose, env: u64, episode: u64, agent: u64) -> ChaCha8Rng {
    let mut h = splitmix64(seed);
    for x in [purpose as u64, env, episode, agent] {
        h = splitmix64(h ^ x);
    }
    ChaCha8Rng::seed_from_u64(h)
}
