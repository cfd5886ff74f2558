//! The simulator's configuration: every effect switchable, defaults from the
//! authors' public Kinect simulator.
//!
//! A RON file may give any subset of the fields; the rest take the defaults.
//! Unknown fields are rejected (a misspelt switch must not be ignored):
//!
//! ```ron
//! (
//!     baseline_m: 0.075,
//!     shadows: (enabled: true),
//!     gaussian_noise: (enabled: true, sigma_px: 0.15),
//!     lateral_jitter: (enabled: false),
//! )
//! ```

use std::path::Path;

use depth_render::Camera;
use serde::{Deserialize, Serialize};

use crate::error::KinectError;

/// Projector shadows: a pixel whose surface point the projector cannot see
/// has no reading.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ShadowConfig {
    /// Apply projector shadows.
    pub enabled: bool,
    /// A pixel is shadowed when the surface the projector sees along its ray
    /// is nearer than the pixel's own surface by more than this disparity
    /// (pixels). The authors used 0.1 mm in 3D; 0.05 px is 0.1 mm at 0.9 m
    /// and keeps the test free of self-shadowing on slanted planes.
    pub tolerance_px: f64,
}

impl Default for ShadowConfig {
    fn default() -> Self {
        ShadowConfig {
            enabled: true,
            tolerance_px: 0.05,
        }
    }
}

/// Disparity quantisation: d = f·b/z is rounded to `1/steps_per_px` pixel.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct QuantisationConfig {
    /// Round disparities (both before the window test and after the noise).
    pub enabled: bool,
    /// Sub-pixel steps per pixel of disparity; the Kinect v1 uses 8.
    pub steps_per_px: f64,
}

impl Default for QuantisationConfig {
    fn default() -> Self {
        QuantisationConfig {
            enabled: true,
            steps_per_px: 8.0,
        }
    }
}

/// Edge and thin-structure dropout: a window over a fixed speckle-dot
/// pattern, the authors' acceptance rule, and their fill of the pixels
/// between dots.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DropoutConfig {
    /// Apply the window test (off: every unshadowed pixel keeps its reading).
    pub enabled: bool,
    /// Side of the square correlation window in pixels (odd); the authors'
    /// 9.
    pub window: u32,
    /// The dot pattern has one dot at a random position in every
    /// `dot_cell × dot_cell` block of pixels (a jittered grid, like the
    /// evenly spread Kinect speckle); 3 gives about 11 % of the pixels.
    pub dot_cell: u32,
    /// Seed of the fixed dot pattern (a property of the device, not of the
    /// frame).
    pub pattern_seed: u64,
    /// A dot pixel keeps its reading only if more than this fraction of the
    /// dots in its window are valid, and again more than this fraction are
    /// valid and agree; the authors' 1/1.5.
    pub min_fraction: f64,
    /// Agreement: distance-weighted |d − mean| below this (pixels); the
    /// authors' 0.1.
    pub inlier_px: f64,
    /// Pixels between dots take the reading of the nearest accepted dot
    /// closer than this (pixels); the authors' 3.1.
    pub fill_radius_px: f64,
    /// Also fill pixels that have no valid disparity of their own (in a
    /// projector shadow, or where nothing is seen), as the authors' code
    /// does. That shrinks every shadow by up to the fill radius and grows
    /// objects into empty space, so it is off by default: a shadowed pixel
    /// sees no dots and a real sensor gives it no reading.
    pub fill_invalid: bool,
}

impl Default for DropoutConfig {
    fn default() -> Self {
        DropoutConfig {
            enabled: true,
            window: 9,
            dot_cell: 3,
            pattern_seed: 0x4b49_4e45_4354,
            min_fraction: 1.0 / 1.5,
            inlier_px: 0.1,
            fill_radius_px: 3.1,
            fill_invalid: false,
        }
    }
}

/// Gaussian noise on the disparity before the final rounding, one value per
/// noise cell (see [`KinectConfig::noise_cell_px`]), new every frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GaussianNoiseConfig {
    /// Add Gaussian disparity noise. Off by default: the authors offered
    /// Gaussian *or* Perlin noise, and σ = 0.15 px is about 2.5 times the
    /// noise of the real reference frames (see the crate README).
    pub enabled: bool,
    /// Standard deviation in pixels of disparity; the authors' 0.15.
    pub sigma_px: f64,
}

impl Default for GaussianNoiseConfig {
    fn default() -> Self {
        GaussianNoiseConfig {
            enabled: false,
            sigma_px: 0.15,
        }
    }
}

/// Perlin (fractal) noise on the disparity before the final rounding, a
/// new field every frame. The lowest octave repeats every noise cell, so the
/// noise varies from dot to dot and leaves no low-frequency bias.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PerlinNoiseConfig {
    /// Add Perlin disparity noise.
    pub enabled: bool,
    /// Multiplies the (unnormalised, libnoise-scaled) octave sum, pixels.
    /// The authors' "scale" was 0.4; at the notes' frequency that is a
    /// disparity noise of 0.21 px, about 3 times Nguyen's law and 4 times
    /// the real reference frames, so the default is 0.1 (0.051 px; see the
    /// crate README).
    pub scale_px: f64,
    /// Amplitude ratio between octaves; the authors' 0.7.
    pub persistence: f64,
    /// Number of octaves; libnoise's default 6, as the authors used.
    pub octaves: u32,
    /// Frequency ratio between octaves; libnoise's default 2.
    pub lacunarity: f64,
    /// Period of the lowest octave in noise cells (of
    /// [`KinectConfig::noise_cell_px`] pixels). The default 1 is libnoise's
    /// default frequency 1 sampled at pixel / 1.5, as the notes give it:
    /// high-frequency noise, not a large-scale warp of the depth.
    pub period_cells: f64,
}

impl Default for PerlinNoiseConfig {
    fn default() -> Self {
        PerlinNoiseConfig {
            enabled: true,
            scale_px: 0.1,
            persistence: 0.7,
            octaves: 6,
            lacunarity: 2.0,
            period_cells: 1.0,
        }
    }
}

/// The sensor's valid range; readings outside it become "no reading".
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RangeConfig {
    /// Drop readings outside `[min_m, max_m]`.
    pub enabled: bool,
    /// Nearest valid depth, metres; the authors' 0.5.
    pub min_m: f64,
    /// Farthest valid depth, metres; the authors' 6.0.
    pub max_m: f64,
}

impl Default for RangeConfig {
    fn default() -> Self {
        RangeConfig {
            enabled: true,
            min_m: 0.5,
            max_m: 6.0,
        }
    }
}

/// Lateral jitter: each pixel reads the ideal depth at a position displaced
/// by Gaussian offsets (rounded to whole pixels), new every frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LateralJitterConfig {
    /// Apply lateral jitter (off by default, as in the authors' simulator).
    pub enabled: bool,
    /// Standard deviation of the offset per axis, pixels.
    pub sigma_px: f64,
}

impl Default for LateralJitterConfig {
    fn default() -> Self {
        LateralJitterConfig {
            enabled: false,
            sigma_px: 0.5,
        }
    }
}

/// Everything the simulator does, effect by effect.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct KinectConfig {
    /// Distance of the IR projector from the camera along +x, metres; the
    /// authors' 0.075.
    pub baseline_m: f64,
    /// Projector shadows.
    pub shadows: ShadowConfig,
    /// 1/8-pixel disparity quantisation.
    pub quantisation: QuantisationConfig,
    /// Window dropout over the dot pattern.
    pub dropout: DropoutConfig,
    /// Gaussian disparity noise.
    pub gaussian_noise: GaussianNoiseConfig,
    /// Perlin disparity noise.
    pub perlin_noise: PerlinNoiseConfig,
    /// Both noises are sampled at pixel coordinates divided by this (the
    /// authors' 1.5): pixel (c, r) takes the Gaussian draw of noise cell
    /// (⌊c/1.5⌋, ⌊r/1.5⌋) and the Perlin field at (c/1.5, r/1.5).
    pub noise_cell_px: f64,
    /// Valid range.
    pub range: RangeConfig,
    /// Lateral jitter.
    pub lateral_jitter: LateralJitterConfig,
}

impl Default for KinectConfig {
    fn default() -> Self {
        KinectConfig {
            baseline_m: 0.075,
            shadows: ShadowConfig::default(),
            quantisation: QuantisationConfig::default(),
            dropout: DropoutConfig::default(),
            gaussian_noise: GaussianNoiseConfig::default(),
            perlin_noise: PerlinNoiseConfig::default(),
            noise_cell_px: 1.5,
            range: RangeConfig::default(),
            lateral_jitter: LateralJitterConfig::default(),
        }
    }
}

fn finite_positive(field: &str, v: f64) -> Result<(), KinectError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(KinectError::invalid(
            field,
            format!("must be finite and > 0, got {v}"),
        ))
    }
}

fn finite_non_negative(field: &str, v: f64) -> Result<(), KinectError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(KinectError::invalid(
            field,
            format!("must be finite and >= 0, got {v}"),
        ))
    }
}

impl KinectConfig {
    /// A configuration with every effect switched off: the simulator then
    /// returns its input unchanged.
    pub fn all_off() -> Self {
        let mut c = KinectConfig::default();
        c.shadows.enabled = false;
        c.quantisation.enabled = false;
        c.dropout.enabled = false;
        c.gaussian_noise.enabled = false;
        c.perlin_noise.enabled = false;
        c.range.enabled = false;
        c.lateral_jitter.enabled = false;
        c
    }

    /// Whether any disparity noise is switched on.
    pub fn has_noise(&self) -> bool {
        self.gaussian_noise.enabled || self.perlin_noise.enabled
    }

    /// Checks every value, whether or not its effect is switched on (a file
    /// with an impossible value is wrong even if the value is unused). The
    /// error names the field. Use [`KinectConfig::validate_for`] to check
    /// against an image size as well.
    pub fn validate(&self) -> Result<(), KinectError> {
        // The baseline divides nothing, but a zero baseline makes every
        // disparity zero and every depth infinite.
        finite_positive("baseline_m", self.baseline_m)?;
        finite_non_negative("shadows.tolerance_px", self.shadows.tolerance_px)?;
        finite_positive("quantisation.steps_per_px", self.quantisation.steps_per_px)?;
        let d = &self.dropout;
        if d.window == 0 || d.window.is_multiple_of(2) {
            return Err(KinectError::invalid(
                "dropout.window",
                format!("must be an odd number of pixels >= 1, got {}", d.window),
            ));
        }
        if d.window > 63 {
            return Err(KinectError::invalid(
                "dropout.window",
                format!("must be at most 63 pixels, got {}", d.window),
            ));
        }
        if d.dot_cell == 0 || d.dot_cell > d.window {
            return Err(KinectError::invalid(
                "dropout.dot_cell",
                format!(
                    "must be between 1 and dropout.window ({}), got {}",
                    d.window, d.dot_cell
                ),
            ));
        }
        if !(d.min_fraction.is_finite() && (0.0..1.0).contains(&d.min_fraction)) {
            return Err(KinectError::invalid(
                "dropout.min_fraction",
                format!("must be in [0, 1), got {}", d.min_fraction),
            ));
        }
        finite_positive("dropout.inlier_px", d.inlier_px)?;
        if !(d.fill_radius_px.is_finite() && d.fill_radius_px >= 0.0) || d.fill_radius_px > 31.0 {
            return Err(KinectError::invalid(
                "dropout.fill_radius_px",
                format!("must be in [0, 31], got {}", d.fill_radius_px),
            ));
        }
        finite_non_negative("gaussian_noise.sigma_px", self.gaussian_noise.sigma_px)?;
        let p = &self.perlin_noise;
        finite_non_negative("perlin_noise.scale_px", p.scale_px)?;
        finite_non_negative("perlin_noise.persistence", p.persistence)?;
        if p.octaves == 0 || p.octaves > 16 {
            return Err(KinectError::invalid(
                "perlin_noise.octaves",
                format!("must be between 1 and 16, got {}", p.octaves),
            ));
        }
        finite_positive("perlin_noise.lacunarity", p.lacunarity)?;
        finite_positive("perlin_noise.period_cells", p.period_cells)?;
        if !(self.noise_cell_px.is_finite() && self.noise_cell_px >= 1.0) {
            return Err(KinectError::invalid(
                "noise_cell_px",
                format!("must be finite and >= 1, got {}", self.noise_cell_px),
            ));
        }
        finite_positive("range.min_m", self.range.min_m)?;
        finite_positive("range.max_m", self.range.max_m)?;
        if self.range.min_m >= self.range.max_m {
            return Err(KinectError::invalid(
                "range",
                format!(
                    "min_m ({}) must be below max_m ({})",
                    self.range.min_m, self.range.max_m
                ),
            ));
        }
        finite_non_negative("lateral_jitter.sigma_px", self.lateral_jitter.sigma_px)?;
        Ok(())
    }

    /// [`KinectConfig::validate`], and checks that the camera is valid and
    /// the dropout window fits inside its image.
    pub fn validate_for(&self, camera: &Camera) -> Result<(), KinectError> {
        self.validate()?;
        camera
            .validate()
            .map_err(|e| KinectError::invalid("camera", e.to_string()))?;
        let w = self.dropout.window;
        if w > camera.width || w > camera.height {
            return Err(KinectError::invalid(
                "dropout.window",
                format!(
                    "{w} px is larger than the {}x{} image",
                    camera.width, camera.height
                ),
            ));
        }
        Ok(())
    }

    /// Parses and validates a configuration from RON text; `origin` names
    /// the source (a file name) in errors.
    pub fn from_ron_str(text: &str, origin: &str) -> Result<Self, KinectError> {
        let cfg: KinectConfig = ron::from_str(text).map_err(|e| KinectError::File {
            path: origin.to_string(),
            reason: format!("not a valid Kinect config: {e}"),
        })?;
        cfg.validate().map_err(|e| KinectError::File {
            path: origin.to_string(),
            reason: e.to_string(),
        })?;
        Ok(cfg)
    }

    /// Reads, parses and validates a configuration file.
    pub fn load(path: &Path) -> Result<Self, KinectError> {
        let text = std::fs::read_to_string(path).map_err(|e| KinectError::File {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        KinectConfig::from_ron_str(&text, &path.display().to_string())
    }

    /// The configuration as pretty RON text (every field written out).
    pub fn to_ron_string(&self) -> String {
        // Serialising plain numbers and booleans cannot fail.
        ron::ser::to_string_pretty(self, ron::ser::PrettyConfig::default())
            .unwrap_or_else(|e| format!("/* cannot serialise: {e} */"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_round_trip() {
        let c = KinectConfig::default();
        c.validate_for(&Camera::KINECT_V1).unwrap();
        let text = c.to_ron_string();
        let back = KinectConfig::from_ron_str(&text, "x.ron").unwrap();
        assert_eq!(c, back);
    }

    #[test]
    fn partial_file_takes_defaults() {
        let c = KinectConfig::from_ron_str("(gaussian_noise: (enabled: true))", "p.ron").unwrap();
        assert!(c.gaussian_noise.enabled);
        assert_eq!(c.gaussian_noise.sigma_px, 0.15);
        assert_eq!(c.baseline_m, 0.075);
    }

    #[test]
    fn bad_values_name_the_field() {
        let e = KinectConfig::from_ron_str("(baseline_m: -0.075)", "k.ron")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("k.ron:") && e.contains("baseline_m"), "{e}");
        let e = KinectConfig::from_ron_str("(baseline_m: NaN)", "k.ron")
            .unwrap_err()
            .to_string();
        assert!(e.contains("baseline_m"), "{e}");
        let e = KinectConfig::from_ron_str("(shadow: (enabled: false))", "k.ron")
            .unwrap_err()
            .to_string();
        assert!(e.contains("shadow"), "{e}");
        let mut c = KinectConfig::default();
        c.dropout.window = 8;
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .contains("dropout.window")
        );
        c.dropout.window = 9;
        let small = Camera::KINECT_V1.downsample(80); // 8x6
        let e = c.validate_for(&small).unwrap_err().to_string();
        assert!(e.contains("dropout.window") && e.contains("8x6"), "{e}");
        c.perlin_noise.persistence = f64::NAN;
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .contains("perlin_noise.persistence")
        );
        let mut c = KinectConfig::default();
        c.range.min_m = 7.0;
        assert!(c.validate().unwrap_err().to_string().contains("range"));
    }
}
