//! Placing boxes whose pose the tracker does not know: at the start of a
//! run without initial poses ([`InitMode`]), and for a box that is lost or
//! has been unseen for a while (re-acquisition, [`crate::recovery`]).
//!
//! Both ask the detector ([`box_detect::detect`]) where each box may be,
//! globally in the frame (at up to 320×240, scored by the detector's own
//! depth scorer, with the boxes not searched for as explained pixels). The
//! tracker's pixel likelihood at the tracking resolution was tried as the
//! scorer and measured worse: at 80×60 boxes a centimetre or two apart in
//! size look alike and swap (docs/detection.md).
//!
//! **Re-acquisition is a mixture proposal.** For a searched box, a share
//! `α` ([`AcquireConfig::share`]) of the particles draws that box's pose
//! about one of its hypotheses (a Gaussian of [`AcquireConfig::spread`]),
//! the others keep what the process model gives them. The weights are
//! corrected for it: a searched box is one the filter has lost track of, so
//! its prior is taken as flat over a search volume `V` (every position
//! within reach since it was last tracked, every orientation), and the
//! kept particles as spread over the same volume; the proposal density at a
//! particle's pose `x` is then `q(x) = α·q_det(x) + (1 − α)/V`, with
//! `q_det` the hypotheses' Gaussian mixture, and its weight is multiplied by
//! `p(x)/q(x) = 1 / (α·V·q_det(x) + 1 − α)`. A particle drawn at a wrong
//! hypothesis is then outvoted by the likelihood in the next frame's blocks
//! instead of resetting the box.

use std::str::FromStr;

use box_detect::{DetectConfig, Detection, Frame, Scorer, detect};
use depth_render::{Camera, Shape};
use nalgebra::{Isometry3, Vector6};
use rand_distr::{Distribution, StandardNormal};

use crate::pose::apply_delta;

/// Where a run's boxes start.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum InitMode {
    /// The given initial poses when the scene has them, else detect.
    #[default]
    Auto,
    /// The given initial poses (an error without them).
    Given,
    /// Detect every box in the first frame, whatever the scene gives.
    Detect,
}

impl InitMode {
    /// Every mode, in `--help` order.
    pub const ALL: [InitMode; 3] = [InitMode::Auto, InitMode::Given, InitMode::Detect];

    /// The flag value.
    pub fn name(self) -> &'static str {
        match self {
            InitMode::Auto => "auto",
            InitMode::Given => "given",
            InitMode::Detect => "detect",
        }
    }

    /// Whether a scene that does (`has_poses`) or does not give initial
    /// poses is started by detection.
    pub fn detects(self, has_poses: bool) -> bool {
        match self {
            InitMode::Auto => !has_poses,
            InitMode::Given => false,
            InitMode::Detect => true,
        }
    }
}

impl std::fmt::Display for InitMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for InitMode {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        InitMode::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| format!("unknown init mode `{s}` (auto, given or detect)"))
    }
}

/// Settings of detection at the start and of re-acquisition.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AcquireConfig {
    /// The detector's own settings (its seed is replaced by one derived
    /// from the run's seed and the frame).
    pub detect: DetectConfig,
    /// Largest detection image when starting, pixels (the frame is
    /// downsampled by an integer factor to fit).
    pub init_pixels: usize,
    /// Largest detection image when re-acquiring, pixels.
    pub search_pixels: usize,
    /// Share `α` of a searched box's particles drawn about its hypotheses.
    pub share: f64,
    /// Hypotheses per searched box that particles are drawn about (the
    /// assigned one first, then the best others).
    pub components: usize,
    /// Spread of a draw about a hypothesis: translation (metres, per
    /// axis) and rotation (radians, per axis).
    pub spread: (f64, f64),
    /// Annealing iterations on the first frame after detection (at least;
    /// see [`crate::track::TrackConfig::init_iterations`]).
    pub init_iterations: usize,
}

impl Default for AcquireConfig {
    fn default() -> Self {
        AcquireConfig {
            detect: DetectConfig::default(),
            init_pixels: 320 * 240,
            search_pixels: 160 * 120,
            share: 0.5,
            components: 3,
            spread: (0.01, 5f64.to_radians()),
            init_iterations: 10,
        }
    }
}

/// The integer downsampling factor that brings `camera` to at most
/// `max_pixels` pixels.
pub fn detection_factor(camera: &Camera, max_pixels: usize) -> u32 {
    let n = camera.width as usize * camera.height as usize;
    let mut k = 1u32;
    while n / (k as usize * k as usize) > max_pixels.max(1) && k < camera.width.max(1) {
        k += 1;
    }
    k
}

/// Runs the detector on `depth` (at `camera`) for boxes `shapes`, with the
/// pixels `explained` (or none) left out and `scorer` scoring (`None`: the
/// detector's own [`box_detect::DepthScorer`]). The detector's seed is
/// `seed`.
pub fn detect_boxes(
    depth: &[f32],
    camera: &Camera,
    explained: Option<&[bool]>,
    shapes: &[Shape],
    config: &AcquireConfig,
    seed: u64,
    scorer: Option<&dyn Scorer>,
) -> Result<Detection, box_detect::DetectError> {
    let sizes: Vec<[f64; 3]> = shapes
        .iter()
        .map(|s| match s {
            Shape::Box { size } => *size,
        })
        .collect();
    let frame = Frame {
        depth,
        camera,
        explained,
        background: None,
    };
    let cfg = DetectConfig {
        seed,
        ..config.detect
    };
    detect(&frame, &sizes, &cfg, scorer)
}

/// The full-resolution frame (the detector looks at it at its own
/// resolution).
#[derive(Debug, Clone, Copy)]
pub struct FullFrame<'a> {
    /// Depth in metres ([`depth_render::NO_SURFACE`] = no reading).
    pub depth: &'a [f32],
    /// Its camera.
    pub camera: &'a Camera,
}

/// Places boxes `shapes` in the first frame: the detector on `full` at
/// most [`AcquireConfig::init_pixels`], scored by its own depth scorer
/// (the tracker's pixel likelihood, tried instead, placed fewer boxes
/// right: docs/detection.md). Per box, its pose, or `None` when the frame
/// does not show it.
pub fn place_boxes(
    full: FullFrame<'_>,
    shapes: &[Shape],
    config: &AcquireConfig,
    seed: u64,
) -> Result<Vec<Option<Isometry3<f64>>>, AcquireError> {
    let k = detection_factor(full.camera, config.init_pixels);
    let dcam = full.camera.downsample(k);
    let depth = full.camera.downsample_image(full.depth, k);
    let detection = detect_boxes(&depth, &dcam, None, shapes, config, seed, None)?;
    Ok(detection
        .assigned
        .into_iter()
        .map(|h| h.map(|h| h.pose))
        .collect())
}

/// Why boxes could not be placed.
#[derive(Debug, thiserror::Error)]
pub enum AcquireError {
    /// The detector refused its input.
    #[error(transparent)]
    Detect(#[from] box_detect::DetectError),
}

/// One searched box's mixture components: camera-from-box poses, equal
/// weights.
#[derive(Debug, Clone, PartialEq)]
pub struct Components {
    /// The hypotheses' poses.
    pub poses: Vec<Isometry3<f64>>,
}

impl Components {
    /// The assigned hypothesis of `detection` for box `j` first, then its
    /// best other ones, `n` at most.
    pub fn of(detection: &Detection, j: usize, n: usize) -> Components {
        let mut poses: Vec<Isometry3<f64>> = Vec::new();
        if let Some(Some(a)) = detection.assigned.get(j) {
            poses.push(a.pose);
        }
        for h in detection.hypotheses.get(j).into_iter().flatten() {
            if poses.len() >= n {
                break;
            }
            let same = poses.iter().any(|p| {
                (p.translation.vector - h.pose.translation.vector).norm() < 1e-9
                    && p.rotation.angle_to(&h.pose.rotation) < 1e-9
            });
            if !same {
                poses.push(h.pose);
            }
        }
        poses.truncate(n);
        Components { poses }
    }

    /// Whether there is nothing to draw from.
    pub fn is_empty(&self) -> bool {
        self.poses.is_empty()
    }

    /// The mixture's density at `pose` (each component a Gaussian of
    /// `spread` in the translation and the rotation vector of
    /// `component⁻¹·pose`).
    pub fn density(&self, pose: &Isometry3<f64>, (st, sr): (f64, f64)) -> f64 {
        if self.poses.is_empty() {
            return 0.0;
        }
        let norm = (2.0 * std::f64::consts::PI).powi(3) * st.powi(3) * sr.powi(3);
        let sum: f64 = self
            .poses
            .iter()
            .map(|c| {
                let dt = (pose.translation.vector - c.translation.vector) / st;
                let dr = (c.rotation.inverse() * pose.rotation).scaled_axis() / sr;
                (-0.5 * (dt.norm_squared() + dr.norm_squared())).exp()
            })
            .sum();
        sum / (self.poses.len() as f64 * norm)
    }

    /// Draws a pose about component `k` with `draw` giving standard normals.
    pub fn sample(
        &self,
        k: usize,
        (st, sr): (f64, f64),
        mut draw: impl FnMut() -> f64,
    ) -> Isometry3<f64> {
        let delta = Vector6::new(
            st * draw(),
            st * draw(),
            st * draw(),
            sr * draw(),
            sr * draw(),
            sr * draw(),
        );
        apply_delta(&self.poses[k % self.poses.len()], &delta)
    }
}

/// The log of the weight factor `1 / (α·V·q_det(x) + 1 − α)` of a particle
/// whose searched box is at density `q_det` under the hypotheses (see the
/// module docs).
pub fn log_correction(share: f64, volume: f64, q_det: f64) -> f64 {
    -(share * volume * q_det + 1.0 - share).ln()
}

/// The search volume of a box last tracked `since` seconds ago, moving at
/// most `max_speed` m/s: a ball of that reach (at least `min_reach`
/// metres) times the 8π² of every orientation.
pub fn search_volume(max_speed: f64, since: f64, min_reach: f64) -> f64 {
    let r = (max_speed * since).max(min_reach);
    4.0 / 3.0 * std::f64::consts::PI * r.powi(3) * 8.0 * std::f64::consts::PI.powi(2)
}

/// A standard normal from `rng`.
pub(crate) fn normal<R: rand::Rng>(rng: &mut R) -> f64 {
    StandardNormal.sample(rng)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    #[test]
    fn init_modes_parse_and_decide() {
        for m in InitMode::ALL {
            assert_eq!(m.name().parse::<InitMode>().unwrap(), m);
        }
        assert!("guess".parse::<InitMode>().is_err());
        assert!(InitMode::Auto.detects(false) && !InitMode::Auto.detects(true));
        assert!(!InitMode::Given.detects(false));
        assert!(InitMode::Detect.detects(true));
    }

    #[test]
    fn the_mixture_density_integrates_its_gaussians() {
        let c = Components {
            poses: vec![
                Isometry3::translation(0.0, 0.0, 1.0),
                Isometry3::from_parts(
                    Translation3::new(0.3, 0.0, 1.0),
                    UnitQuaternion::from_euler_angles(0.0, 0.5, 0.0),
                ),
            ],
        };
        let spread = (0.01, 0.05);
        let peak = c.density(&c.poses[0], spread);
        let norm = (2.0 * std::f64::consts::PI).powi(3) * 0.01f64.powi(3) * 0.05f64.powi(3);
        // Half the mass at each centre (the other is far away).
        assert!((peak * norm - 0.5).abs() < 1e-9, "{}", peak * norm);
        let off = Isometry3::translation(0.01, 0.0, 1.0);
        assert!((c.density(&off, spread) / peak - (-0.5f64).exp()).abs() < 1e-9);
        // The correction is 1/(1-α) far from every hypothesis and small at one.
        assert!((log_correction(0.5, 10.0, 0.0) - 2f64.ln()).abs() < 1e-12);
        assert!(log_correction(0.5, 10.0, peak) < -10.0);
    }

    #[test]
    fn the_detection_factor_fits_the_budget() {
        let cam = Camera::KINECT_V1;
        assert_eq!(detection_factor(&cam, 320 * 240), 2);
        assert_eq!(detection_factor(&cam, 640 * 480), 1);
        assert_eq!(detection_factor(&cam, 160 * 120), 4);
        assert_eq!(detection_factor(&cam, 100 * 100), 6);
    }
}
