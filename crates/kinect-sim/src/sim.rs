//! The simulator: ideal depth in, Kinect-like depth out.
//!
//! Per frame, in this order (each step switchable in [`KinectConfig`]):
//! 1. lateral jitter of where each pixel reads the ideal depth;
//! 2. projector shadows ([`crate::shadow`]);
//! 3. disparity `d = fx·b/z`, rounded to 1/8 pixel;
//! 4. window dropout over the dot pattern and fill ([`crate::dropout`]);
//! 5. Gaussian and Perlin noise added to the disparity, rounded again;
//! 6. `z = fx·b/d`, dropped outside the valid range.
//!
//! When neither quantisation nor noise is on, a pixel's output is exactly
//! the ideal depth of the pixel it reads from (no round trip through
//! disparity), so with every effect off the output equals the input bit for
//! bit.

use depth_render::{Camera, NO_SURFACE};

use crate::config::KinectConfig;
use crate::dots::DotPattern;
use crate::dropout::{Dropout, NO_SOURCE};
use crate::error::KinectError;
use crate::fastmath::round_i64;
use crate::hash::{standard_normal, stream_key};
use crate::noise::{FrameNoise, streams};
use crate::shadow::ShadowMapper;

/// Reusable buffers of [`KinectSim::simulate_into`]; keep one per thread to
/// avoid allocating every frame.
#[derive(Debug, Default)]
pub struct Workspace {
    jittered: Vec<f32>,
    shadowed: Vec<bool>,
    disp: Vec<f32>,
    source: Vec<u32>,
    accepted: Vec<u32>,
    value: Vec<f32>,
    shadow: ShadowMapper,
    dropout: Option<Dropout>,
}

impl Workspace {
    /// Empty buffers; they grow on first use.
    pub fn new() -> Self {
        Self::default()
    }
}

/// A Kinect v1 simulator for one camera and configuration.
#[derive(Debug, Clone)]
pub struct KinectSim {
    config: KinectConfig,
    camera: Camera,
    dots: Option<DotPattern>,
}

impl KinectSim {
    /// Validates the configuration against the camera and precomputes the
    /// dot pattern.
    pub fn new(config: KinectConfig, camera: Camera) -> Result<Self, KinectError> {
        config.validate_for(&camera)?;
        let dots = config.dropout.enabled.then(|| {
            DotPattern::new(
                camera.width,
                camera.height,
                config.dropout.dot_cell,
                config.dropout.window,
                config.dropout.pattern_seed,
            )
        });
        Ok(KinectSim {
            config,
            camera,
            dots,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &KinectConfig {
        &self.config
    }

    /// The camera.
    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    /// The dot pattern (when dropout is on).
    pub fn dots(&self) -> Option<&DotPattern> {
        self.dots.as_ref()
    }

    /// Simulates frame `frame` of a sequence under `seed` from the ideal
    /// depth (metres, camera z, row-major, [`NO_SURFACE`] where nothing is
    /// seen). Returns the simulated depth with [`NO_SURFACE`] where the
    /// sensor gives no reading. The same (seed, frame, input) always gives
    /// the same output.
    pub fn simulate(&self, depth: &[f32], seed: u64, frame: u64) -> Result<Vec<f32>, KinectError> {
        let mut out = vec![NO_SURFACE; depth.len()];
        self.simulate_into(depth, seed, frame, &mut out, &mut Workspace::new())?;
        Ok(out)
    }

    /// [`KinectSim::simulate`] into `out` (same size as `depth`), reusing
    /// the buffers of `ws`.
    pub fn simulate_into(
        &self,
        depth: &[f32],
        seed: u64,
        frame: u64,
        out: &mut [f32],
        ws: &mut Workspace,
    ) -> Result<(), KinectError> {
        let cfg = &self.config;
        let (w, h) = (self.camera.width as usize, self.camera.height as usize);
        let n = w * h;
        check_input(depth, w, h)?;
        if out.len() != n {
            return Err(KinectError::Input(format!(
                "output buffer holds {} values, the {w}x{h} camera needs {n}",
                out.len()
            )));
        }
        let fb = self.camera.fx * cfg.baseline_m;

        // 1. Lateral jitter.
        let src: &[f32] = if cfg.lateral_jitter.enabled {
            let key = stream_key(seed, frame, streams::JITTER);
            let sigma = cfg.lateral_jitter.sigma_px;
            ws.jittered.resize(n, NO_SURFACE);
            for y in 0..h {
                for x in 0..w {
                    let p = (y * w + x) as u64;
                    let dx = round_i64(sigma * standard_normal(key, 2 * p));
                    let dy = round_i64(sigma * standard_normal(key, 2 * p + 1));
                    let sx = (x as i64 + dx).clamp(0, w as i64 - 1) as usize;
                    let sy = (y as i64 + dy).clamp(0, h as i64 - 1) as usize;
                    ws.jittered[y * w + x] = depth[sy * w + sx];
                }
            }
            &ws.jittered
        } else {
            depth
        };

        // 2. Projector shadows.
        ws.shadowed.resize(n, false);
        if cfg.shadows.enabled {
            ws.shadow.shadow_mask_into(
                src,
                &self.camera,
                cfg.baseline_m,
                cfg.shadows.tolerance_px,
                &mut ws.shadowed,
            );
        } else {
            ws.shadowed.fill(false);
        }

        // 3. Disparity, quantised (+∞ = no valid disparity).
        let q = cfg
            .quantisation
            .enabled
            .then_some(cfg.quantisation.steps_per_px);
        ws.disp.resize(n, f32::INFINITY);
        for ((d, &z), &s) in ws.disp.iter_mut().zip(src).zip(&ws.shadowed) {
            *d = f32::INFINITY;
            if z.is_finite() && !s {
                let mut v = fb / z as f64;
                if let Some(q) = q {
                    v = round_i64(v * q) as f64 / q;
                }
                if v > 0.0 {
                    *d = v as f32;
                }
            }
        }

        // 4. Dropout: which pixel each output pixel reads from.
        ws.source.resize(n, NO_SOURCE);
        let through_disparity = q.is_some() || cfg.has_noise();
        let noise = FrameNoise::new(cfg, self.camera.width, seed, frame);
        let range = cfg
            .range
            .enabled
            .then_some((cfg.range.min_m, cfg.range.max_m));
        // 5.–6. The reading of a source pixel.
        let reading = |p: usize, disp: &[f32]| -> f32 {
            let z = if through_disparity {
                let mut d = disp[p] as f64;
                if noise.is_active() {
                    d += noise.at(p % w, p / w);
                    if let Some(q) = q {
                        d = round_i64(d * q) as f64 / q;
                    }
                }
                if d > 0.0 { (fb / d) as f32 } else { NO_SURFACE }
            } else {
                src[p]
            };
            match range {
                Some((lo, hi)) if !(lo..=hi).contains(&(z as f64)) => NO_SURFACE,
                _ => z,
            }
        };
        if let Some(dots) = &self.dots {
            let dropout = ws.dropout.get_or_insert_with(|| Dropout::new(cfg.dropout));
            dropout.run(&ws.disp, dots, &mut ws.accepted, &mut ws.source);
            // One reading per accepted dot, then copied to the pixels it fills.
            ws.value.resize(n, NO_SURFACE);
            for &a in &ws.accepted {
                ws.value[a as usize] = reading(a as usize, &ws.disp);
            }
            for (o, &s) in out.iter_mut().zip(&ws.source) {
                *o = if s == NO_SOURCE {
                    NO_SURFACE
                } else {
                    ws.value[s as usize]
                };
            }
        } else {
            for (p, o) in out.iter_mut().enumerate() {
                *o = if ws.disp[p].is_finite() {
                    reading(p, &ws.disp)
                } else {
                    NO_SURFACE
                };
            }
        }
        Ok(())
    }
}

/// Checks the size and the values of an ideal depth image: each value must
/// be a positive depth or +∞ (nothing seen).
fn check_input(depth: &[f32], w: usize, h: usize) -> Result<(), KinectError> {
    if depth.len() != w * h {
        return Err(KinectError::Input(format!(
            "{} values, the {w}x{h} camera needs {}",
            depth.len(),
            w * h
        )));
    }
    if let Some(p) = depth.iter().position(|&z| z.is_nan() || z <= 0.0) {
        return Err(KinectError::Input(format!(
            "pixel (col {}, row {}) holds {}, expected a depth > 0 or +inf (no surface)",
            p % w,
            p / w,
            depth[p]
        )));
    }
    Ok(())
}
