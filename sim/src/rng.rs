//! Seeded randomness. Every random draw in bodyscan comes from a stream derived from the scenario seed and a
//! fixed key (what the stream is for, and which sensor / sweep / column it serves), so results never depend
//! on thread scheduling or on how many draws another part of the program made.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The random generator bodyscan uses everywhere.
pub type SimRng = ChaCha8Rng;

/// What a random stream is for; part of its key, so two purposes never share draws.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u64)]
pub enum StreamPurpose {
    /// Choosing people: placement, phenotype, motion.
    Crowd = 1,
    /// Range noise and dropout of one sensor column.
    RangeNoise = 2,
    /// Per-person appearance (reflectance).
    Appearance = 3,
    /// White noise and bias random walk of one IMU.
    Imu = 4,
    /// Colour and depth noise of one camera image row.
    CameraNoise = 5,
    /// Drawing bodies from a population (`bodyscan body sample`, crowds with a `population`).
    Population = 6,
}

/// A generator for `purpose` keyed by `seed` and up to three indices (e.g. sensor, sweep, column).
pub fn stream(seed: u64, purpose: StreamPurpose, keys: [u64; 3]) -> SimRng {
    let mut rng = ChaCha8Rng::seed_from_u64(mix(seed ^ mix(purpose as u64)));
    // ChaCha's 64-bit stream id separates independent sequences under one key without reseeding cost.
    rng.set_stream(mix(keys[0] ^ mix(keys[1] ^ mix(keys[2]))));
    rng
}

/// SplitMix64 finaliser: spreads nearby integers (0, 1, 2…) over the whole 64-bit range.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let a: u64 = stream(7, StreamPurpose::RangeNoise, [0, 1, 2]).random();
        let b: u64 = stream(7, StreamPurpose::RangeNoise, [0, 1, 2]).random();
        let c: u64 = stream(7, StreamPurpose::RangeNoise, [0, 1, 3]).random();
        let d: u64 = stream(7, StreamPurpose::Crowd, [0, 1, 2]).random();
        let e: u64 = stream(8, StreamPurpose::RangeNoise, [0, 1, 2]).random();
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_ne!(a, d);
        assert_ne!(a, e);
    }
}
