//! Disparity noise of one frame: Gaussian and Perlin, sampled on a grid of
//! noise cells `noise_cell_px` pixels wide (the authors' pixel
//! coordinates / 1.5), new every frame.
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
//! own seed, as in libnoise.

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
            // Undo FastNoise Lite's normalisation by the amplitude sum.
            let amp_sum: f64 = (0..p.octaves).map(|k| p.persistence.powi(k as i32)).sum();
            (n, p.scale_px * amp_sum)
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
        let cx = floor_i64(col as f64 / self.cell_px) as f64;
        let cy = floor_i64(row as f64 / self.cell_px) as f64;
        let mut v = 0.0;
        if let Some((key, sigma)) = self.gaussian {
            let cell = cy as u64 * self.cols + cx as u64;
            v += sigma * standard_normal(key, cell);
        }
        if let Some((n, scale)) = &self.perlin {
            v += scale * n.get_noise_2d(cx as f32, cy as f32) as f64;
        }
        v
    }
}
