//! Deterministic random streams derived from one master seed.
//!
//! Every stochastic function takes an RNG; the RNG of stream `name` is seeded with
//! `derive_seed(master, name)`, a SplitMix64 mix of the master seed and the FNV-1a
//! hash of the stream name. Same master seed, same numbers, bit for bit.

use rand::SeedableRng;
use rand::rngs::StdRng;

/// Seed of the stream `stream` under the master seed `master`.
pub fn derive_seed(master: u64, stream: &str) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in stream.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    splitmix64(master ^ splitmix64(h))
}

/// A seeded standard RNG for the stream `stream` under `master`.
pub fn rng_for(master: u64, stream: &str) -> StdRng {
    StdRng::seed_from_u64(derive_seed(master, stream))
}

fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::RngExt;

    #[test]
    fn streams_differ_and_repeat() {
        assert_ne!(derive_seed(1, "plant"), derive_seed(1, "sensor"));
        assert_ne!(derive_seed(1, "plant"), derive_seed(2, "plant"));
        let a: f64 = rng_for(7, "x").random();
        let b: f64 = rng_for(7, "x").random();
        assert_eq!(a.to_bits(), b.to_bits());
    }
}
