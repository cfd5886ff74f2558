//! Deterministic random streams.
//!
//! * **Process noise**: noise coordinate `c` of particle `i` in frame `t` is
//!   one standard normal drawn from a counter-based generator keyed by a hash
//!   of `(seed, t, i, c)` ([`noise_normal`]). It does not depend on the block
//!   partition, on the order of evaluation or on the number of threads, so the
//!   CPF with resampling switched off sees exactly the PF's particles.
//! * **Resampling**: one ChaCha8 stream per `(seed, frame, block)`
//!   ([`resampling_stream`]).
//!
//! The counter-based generator is SplitMix64 (passes BigCrush) restarted
//! from the hashed key; a ChaCha8 stream per coordinate would cost a 256-byte
//! block per draw, ~20× more, and the PF at D = 50 draws 100 000 normals per
//! frame.

use std::convert::Infallible;

use rand::{SeedableRng, TryRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

const GOLDEN: u64 = 0x9E37_79B9_7F4A_7C15;

/// SplitMix64 finaliser: a fast bijective 64-bit mixer.
#[inline]
pub fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Hash of `(key, word)`: chains the mixer, so that each word of a tuple
/// changes every output bit.
#[inline]
pub fn hash2(key: u64, word: u64) -> u64 {
    mix64(mix64(key.wrapping_add(GOLDEN)) ^ word.wrapping_mul(0xD6E8_FEB8_6659_FD93))
}

/// Key of a frame: `hash(seed, frame)`.
#[inline]
pub fn frame_key(seed: u64, frame: u64) -> u64 {
    hash2(hash2(0x0C0F_FEE5, seed), frame)
}

/// Key of a particle within a frame: `hash(frame_key, particle)`.
#[inline]
pub fn particle_key(frame_key: u64, particle: u64) -> u64 {
    hash2(frame_key, particle)
}

/// SplitMix64 as a `rand` generator, started from a hashed key (a
/// counter-based generator: restartable anywhere at no cost).
#[derive(Debug, Clone)]
pub struct CounterRng {
    state: u64,
}

impl CounterRng {
    /// A generator whose stream is determined by `key`.
    #[inline]
    pub fn new(key: u64) -> Self {
        Self { state: key }
    }
}

impl TryRng for CounterRng {
    type Error = Infallible;

    #[inline]
    fn try_next_u32(&mut self) -> Result<u32, Infallible> {
        Ok((self.try_next_u64()? >> 32) as u32)
    }

    #[inline]
    fn try_next_u64(&mut self) -> Result<u64, Infallible> {
        self.state = self.state.wrapping_add(GOLDEN);
        Ok(mix64(self.state))
    }

    fn try_fill_bytes(&mut self, dst: &mut [u8]) -> Result<(), Infallible> {
        for chunk in dst.chunks_mut(8) {
            let v = self.try_next_u64()?.to_le_bytes();
            chunk.copy_from_slice(&v[..chunk.len()]);
        }
        Ok(())
    }
}

/// Noise coordinate `coord` of the particle with key `particle_key`
/// (see [`particle_key`]): one N(0, 1) draw (ziggurat).
#[inline]
pub fn noise_normal(particle_key: u64, coord: u64) -> f64 {
    // SplitMix64 with a second Weyl stride per coordinate: the generator of
    // coordinate c starts at key + c·STRIDE and steps by GOLDEN, so one mixer
    // call per draw (the ziggurat takes one draw ~99% of the time).
    const STRIDE: u64 = 0xD1B5_4A32_D192_ED03;
    let mut rng = CounterRng::new(particle_key.wrapping_add(coord.wrapping_mul(STRIDE)));
    StandardNormal.sample(&mut rng)
}

/// The ChaCha8 stream of block `block`'s resampling in frame `frame`.
pub fn resampling_stream(seed: u64, frame: u64, block: u64) -> ChaCha8Rng {
    let mut key = [0u8; 32];
    let mut h = hash2(0x2E5A_3B1E, seed);
    for (chunk, word) in key.chunks_exact_mut(8).zip([frame, block, 1, 2]) {
        h = hash2(h, word);
        chunk.copy_from_slice(&h.to_le_bytes());
    }
    ChaCha8Rng::from_seed(key)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_is_standard_normal_and_keyed() {
        let fk = frame_key(3, 7);
        let n = 200_000;
        let (mut s, mut s2) = (0.0, 0.0);
        for i in 0..n {
            let v = noise_normal(particle_key(fk, i / 10), i % 10);
            s += v;
            s2 += v * v;
        }
        let mean = s / n as f64;
        let var = s2 / n as f64 - mean * mean;
        assert!(mean.abs() < 0.01, "mean {mean}");
        assert!((var - 1.0).abs() < 0.015, "var {var}");
        let a = noise_normal(particle_key(fk, 1), 2);
        assert_eq!(a, noise_normal(particle_key(fk, 1), 2));
        assert_ne!(a, noise_normal(particle_key(fk, 2), 1));
        assert_ne!(a, noise_normal(particle_key(frame_key(3, 8), 1), 2));
        assert_ne!(a, noise_normal(particle_key(frame_key(4, 7), 1), 2));
    }

    #[test]
    fn neighbouring_coordinates_are_uncorrelated() {
        let fk = frame_key(0, 0);
        let n = 100_000;
        let mut c = 0.0;
        for i in 0..n {
            let k = particle_key(fk, i);
            c += noise_normal(k, 0) * noise_normal(k, 1);
        }
        assert!((c / n as f64).abs() < 0.015);
    }
}
