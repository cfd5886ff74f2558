//! Disparity noise of one frame, new every frame: Gaussian, one draw per
//! noise cell `noise_cell_px` pixels wide, and Perlin fBm sampled at the
//! pixel coordinates divided by `noise_cell_px` (the notes' "pixel
//! coordinates / 1.5").
//!
//! **Perlin scale.** The lowest octave has a period of
//! `period_cells` noise cells; the default 1 is libnoise's default
//! frequency 1 at pixel / 1.5, so the noise changes from one dot to the
//! next and averages out over a surface: no low-frequency bias. Sampling at
//! whole cell indices would hit the lattice, where every octave of Perlin
//! noise is zero; the field is therefore sampled at the continuous
//! coordinates `(col/1.5 + a, row/1.5 + b)` with a fixed irrational offset
//! `(a, b)` ([`PERLIN_OFFSET`]), which keeps pixels off the lattice points.
//!
//! **Perlin crate.** We use `fastnoise-lite` (the Rust port maintained in
//! the FastNoise Lite repository, MIT, no dependencies beyond `num-traits`
//! which nalgebra already pulls in). The `noise` crate (0.9) would work as
//! well, but it depends on rand 0.8, a second rand next to the workspace's
//! 0.10 for nothing we need, and its fractal modules are slower per sample.
//! The authors used libnoise's `Perlin` module, which sums octaves without
//! normalising; FastNoise Lite's fBm divides by the sum of the octave
//! amplitudes, so we multiply that back in: the value is
//! `scale · Σₖ persistenceᵏ · perlinₖ(2ᵏ·x / period)`, each octave with its
//! own seed, as in libnoise. One octave of libnoise's Perlin (random unit
//! 3D gradients, ×2.12) has a standard deviation of about 0.368, one of
//! FastNoise Lite's 0.307 (both measured over random positions); each
//! octave is multiplied by their ratio ([`LIBNOISE_OCTAVE_GAIN`]) so that
//! `scale` means what it meant to the authors. With the defaults the
//! field's standard deviation is
//! `scale · 0.368 · √(Σₖ persistence²ᵏ)` (0.206 px for scale 0.4, 0.051 px
//! for the default scale 0.1).

use fastnoise_lite::{FastNoiseLite, FractalType, NoiseType};

use crate::config::KinectConfig;
use crate::fastmath::floor_i64;
use crate::hash::{standard_normal, stream_key};

/// Stream numbers of a frame's random draws (see [`crate::hash`]).
pub(crate) mod streams {
    /// Gaussian disparity noise, one draw per noise cell.
    pub const GAUSSIAN: u64 = 1;
    /// The Perlin field's seed.
    pub const PERLIN: u64 = 2;
    /// Lateral jitter, two draws per pixel.
    pub const JITTER: u64 = 3;
}

/// Standard deviation of one octave of libnoise's Perlin noise over random
/// positions (Monte Carlo over random unit 3D gradients with libnoise's
/// cubic s-curve and its 2.12 normalisation, 200 000 samples).
pub const LIBNOISE_OCTAVE_STD: f64 = 0.368;

/// The same for one octave of FastNoise Lite's Perlin noise (4 million
/// samples; `noise::tests::fastnoise_octave_std` checks it).
pub const FASTNOISE_OCTAVE_STD: f64 = 0.3074;

/// Multiplies every FastNoise Lite octave so that its spread matches
/// libnoise's.
pub const LIBNOISE_OCTAVE_GAIN: f64 = LIBNOISE_OCTAVE_STD / FASTNOISE_OCTAVE_STD;

/// Offset, in noise cells, of the Perlin sampling grid (the fractional
/// parts of the golden ratio and of √2): keeps pixels off the lattice
/// points, where every octave vanishes.
pub const PERLIN_OFFSET: (f64, f64) = (0.618_033_988_749_894_8, 0.414_213_562_373_095_1);

/// The standard deviation (pixels of disparity) of the Perlin field of a
/// configuration, from [`LIBNOISE_OCTAVE_STD`]: octaves are independent,
/// so their variances add.
pub fn perlin_std_px(p: &crate::config::PerlinNoiseConfig) -> f64 {
    let var: f64 = (0..p.octaves)
        .map(|k| p.persistence.powi(2 * k as i32))
        .sum();
    p.scale_px * LIBNOISE_OCTAVE_STD * var.sqrt()
}

/// The disparity noise of one frame, evaluated on demand per pixel.
pub struct FrameNoise {
    cell_px: f64,
    cols: u64,
    gaussian: Option<(u64, f64)>,
    perlin: Option<(FastNoiseLite, f64)>,
}

impl FrameNoise {
    /// The noise of frame `frame` under `seed`, for an image `width`
    /// pixels wide. Only the switched-on noises are evaluated.
    pub fn new(cfg: &KinectConfig, width: u32, seed: u64, frame: u64) -> Self {
        let cols = (width as f64 / cfg.noise_cell_px).ceil() as u64 + 1;
        let gaussian = cfg.gaussian_noise.enabled.then(|| {
            (
                stream_key(seed, frame, streams::GAUSSIAN),
                cfg.gaussian_noise.sigma_px,
            )
        });
        let perlin = cfg.perlin_noise.enabled.then(|| {
            let p = &cfg.perlin_noise;
            let key = stream_key(seed, frame, streams::PERLIN);
            let mut n = FastNoiseLite::with_seed((key >> 32) as i32 ^ key as i32);
            n.set_noise_type(Some(NoiseType::Perlin));
            n.set_fractal_type(Some(FractalType::FBm));
            n.set_fractal_octaves(Some(p.octaves as i32));
            n.set_fractal_gain(Some(p.persistence as f32));
            n.set_fractal_lacunarity(Some(p.lacunarity as f32));
            n.set_frequency(Some((1.0 / p.period_cells) as f32));
            // Undo FastNoise Lite's normalisation by the amplitude sum, and
            // match libnoise's octave spread.
            let amp_sum: f64 = (0..p.octaves).map(|k| p.persistence.powi(k as i32)).sum();
            (n, p.scale_px * amp_sum * LIBNOISE_OCTAVE_GAIN)
        });
        FrameNoise {
            cell_px: cfg.noise_cell_px,
            cols,
            gaussian,
            perlin,
        }
    }

    /// Whether any noise is switched on.
    pub fn is_active(&self) -> bool {
        self.gaussian.is_some() || self.perlin.is_some()
    }

    /// The disparity noise (pixels) at pixel `(col, row)`.
    #[inline]
    pub fn at(&self, col: usize, row: usize) -> f64 {
        let (x, y) = (col as f64 / self.cell_px, row as f64 / self.cell_px);
        let mut v = 0.0;
        if let Some((key, sigma)) = self.gaussian {
            let cell = floor_i64(y) as u64 * self.cols + floor_i64(x) as u64;
            v += sigma * standard_normal(key, cell);
        }
        if let Some((n, scale)) = &self.perlin {
            let (px, py) = (x + PERLIN_OFFSET.0, y + PERLIN_OFFSET.1);
            v += scale * n.get_noise_2d(px as f32, py as f32) as f64;
        }
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::KinectConfig;

    fn moments(v: impl Iterator<Item = f64>) -> (f64, f64) {
        let (mut n, mut s, mut s2) = (0.0, 0.0, 0.0);
        for x in v {
            n += 1.0;
            s += x;
            s2 += x * x;
        }
        let m = s / n;
        (m, (s2 / n - m * m).sqrt())
    }

    #[test]
    fn fastnoise_octave_std() {
        let mut n = FastNoiseLite::with_seed(1234);
        n.set_noise_type(Some(NoiseType::Perlin));
        n.set_frequency(Some(1.0));
        let (m, s) = moments((0..1_000_000u32).map(|i| {
            let (x, y) = ((i % 1000) as f32 * 0.2137 + 0.1, (i / 1000) as f32 * 0.3119);
            n.get_noise_2d(x, y) as f64
        }));
        assert!(m.abs() < 0.005, "mean {m}");
        assert!((s / FASTNOISE_OCTAVE_STD - 1.0).abs() < 0.02, "std {s}");
    }

    /// The per-pixel spread of the default Perlin field is what
    /// `perlin_std_px` says, and it is high-frequency: neighbouring noise
    /// cells are nearly uncorrelated and a 24×24 patch mean is near zero.
    #[test]
    fn default_perlin_field_is_high_frequency_with_the_documented_std() {
        let mut cfg = KinectConfig::default();
        cfg.gaussian_noise.enabled = false;
        cfg.perlin_noise.enabled = true;
        let want = perlin_std_px(&cfg.perlin_noise);
        let (w, h) = (640usize, 480usize);
        let mut stds = Vec::new();
        for frame in 0..4 {
            let f = FrameNoise::new(&cfg, w as u32, 3, frame);
            let v: Vec<f64> = (0..w * h).map(|p| f.at(p % w, p / w)).collect();
            let (m, s) = moments(v.iter().copied());
            assert!(m.abs() < 0.05 * want, "frame {frame}: mean {m}");
            stds.push(s);
            // Mean over 24×24 patches: white-ish noise averages out.
            let (_, patch_std) = moments((0..20 * 20).map(|i| {
                let (x0, y0) = ((i % 20) * 32, (i / 20) * 24);
                let mut acc = 0.0;
                for y in y0..y0 + 24 {
                    for x in x0..x0 + 24 {
                        acc += v[y * w + x];
                    }
                }
                acc / 576.0
            }));
            assert!(
                patch_std < 0.1 * s,
                "frame {frame}: 24x24 patch means spread {patch_std}, pixels {s}"
            );
        }
        eprintln!("default Perlin field: std per pixel {stds:.4?} px, documented {want:.4} px");
        for s in stds {
            assert!(
                (s / want - 1.0).abs() < 0.1,
                "std {s} px, documented {want} px"
            );
        }
    }
}
