//! Reproducible random streams.
//!
//! Every run draws from its own stream, derived from the master seed, a
//! label (a map, an action set) and an index, so results never depend on how
//! rayon schedules the runs or on the thread count. Labels are hashed with
//! FNV-1a and mixed with SplitMix64: integer arithmetic only, never a
//! randomly seeded hasher.

use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

/// The generator used everywhere.
pub type Stream = Xoshiro256PlusPlus;

/// The stream for `(master, label, index)`.
///
/// ```
/// use action_transfer::rng::stream;
/// use rand::RngExt;
/// let a: u64 = stream(7, "aux_a/T", 3).random();
/// let b: u64 = stream(7, "aux_a/T", 3).random();
/// let c: u64 = stream(7, "aux_a/T", 4).random();
/// assert_eq!(a, b);
/// assert_ne!(a, c);
/// ```
pub fn stream(master: u64, label: &str, index: u64) -> Stream {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for byte in label.bytes() {
        h ^= u64::from(byte);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    let seed = splitmix64(splitmix64(master ^ splitmix64(h)) ^ index);
    Stream::seed_from_u64(seed)
}

fn splitmix64(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}
