//! Counter-based randomness: every random value of a frame is a pure
//! function of (seed, frame, stream, index), so results depend neither on
//! the order in which pixels are visited nor on the number of threads.
//!
//! SplitMix64's finaliser is the mixing function (a bijection of u64 with
//! full avalanche); Gaussians come from Box–Muller on two hashed uniforms.

/// SplitMix64's finaliser: a well-mixed bijection of `u64`.
#[inline]
pub fn mix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A key for one random stream of one frame: hash of (seed, frame, stream).
#[inline]
pub fn stream_key(seed: u64, frame: u64, stream: u64) -> u64 {
    mix64(mix64(mix64(seed) ^ frame) ^ stream.wrapping_mul(0xD6E8_FEB8_6659_FD93))
}

/// A uniform in the open interval (0, 1) for item `index` of stream `key`.
#[inline]
pub fn uniform(key: u64, index: u64) -> f64 {
    let bits = mix64(key ^ mix64(index)) >> 11; // 53 bits
    (bits as f64 + 0.5) * (1.0 / (1u64 << 53) as f64)
}

/// A standard normal for item `index` of stream `key` (Box–Muller, cosine
/// branch).
#[inline]
pub fn standard_normal(key: u64, index: u64) -> f64 {
    let u1 = uniform(key, index.wrapping_mul(2));
    let u2 = uniform(key, index.wrapping_mul(2).wrapping_add(1));
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normals_have_unit_moments() {
        let key = stream_key(7, 3, 1);
        let n = 200_000u64;
        let (mut s, mut s2) = (0.0, 0.0);
        for i in 0..n {
            let x = standard_normal(key, i);
            s += x;
            s2 += x * x;
        }
        let mean = s / n as f64;
        let var = s2 / n as f64 - mean * mean;
        assert!(mean.abs() < 0.01, "mean {mean}");
        assert!((var - 1.0).abs() < 0.02, "var {var}");
    }

    #[test]
    fn streams_differ() {
        assert_ne!(stream_key(1, 0, 0), stream_key(1, 1, 0));
        assert_ne!(stream_key(1, 0, 0), stream_key(2, 0, 0));
        assert_ne!(stream_key(1, 0, 0), stream_key(1, 0, 1));
        let u = uniform(stream_key(1, 0, 0), 5);
        assert!(u > 0.0 && u < 1.0);
    }
}
