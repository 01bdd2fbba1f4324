//! A small clonable random stream for the simulator's noise (snapshots of the state
//! must copy it): xoshiro256++ seeded by SplitMix64 from `lbic_core::derive_seed`,
//! standard normals by the Box-Muller transform.

/// Deterministic noise stream (xoshiro256++).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NoiseStream {
    s: [u64; 4],
}

fn splitmix(x: &mut u64) -> u64 {
    *x = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
    let mut z = *x;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

impl NoiseStream {
    /// The stream `name` under the master seed `master` (`lbic_core::derive_seed`).
    pub fn new(master: u64, name: &str) -> Self {
        let mut x = lbic_core::derive_seed(master, name);
        Self {
            s: [
                splitmix(&mut x),
                splitmix(&mut x),
                splitmix(&mut x),
                splitmix(&mut x),
            ],
        }
    }

    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        let s = &mut self.s;
        let out = s[0].wrapping_add(s[3]).rotate_left(23).wrapping_add(s[0]);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        out
    }

    /// Uniform in (0, 1] (never 0, so `ln` is finite).
    pub fn uniform_open0(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 1.0) * (1.0 / (1u64 << 53) as f64)
    }

    /// A standard normal sample (Box-Muller, one of the pair).
    pub fn normal(&mut self) -> f64 {
        let u1 = self.uniform_open0();
        let u2 = self.uniform_open0();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normal_moments_and_repeatability() {
        let mut a = NoiseStream::new(3, "x");
        let mut b = NoiseStream::new(3, "x");
        let n = 20000;
        let (mut s1, mut s2) = (0.0, 0.0);
        for _ in 0..n {
            let v = a.normal();
            assert_eq!(v.to_bits(), b.normal().to_bits());
            s1 += v;
            s2 += v * v;
        }
        let mean = s1 / n as f64;
        let var = s2 / n as f64 - mean * mean;
        assert!(
            mean.abs() < 0.03 && (var - 1.0).abs() < 0.04,
            "{mean} {var}"
        );
        assert_ne!(
            NoiseStream::new(3, "y").next_u64(),
            NoiseStream::new(3, "x").next_u64()
        );
    }
}
