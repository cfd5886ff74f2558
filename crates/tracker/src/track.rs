//! Tracking a whole sequence end to end, keeping every frame's estimate:
//! [`track_sequence`] and [`track_frames`], with the settings every run
//! shares ([`TrackConfig`], [`TrackError`], from [`crate::config`]). The
//! per-frame loop is [`crate::stream`]'s.
//!
//! For each frame: load and downsample the depth (keep pixel (k·col, k·row),
//! camera via [`Camera::downsample`]), set the frame interval from the time
//! stamps, run one CPF (or PF) step with the [`DepthModel`], and take the
//! weighted mean pose of every box ([`crate::pose::weighted_mean_pose`]).
//! The first frame is treated as following the initial poses by one nominal
//! interval, so the filter refines the given poses against it.
//!
//! The time reported ([`TrackResult::ms_per_frame`]) is tracking only:
//! loading and decoding the PNGs is excluded (and so is opening the wgpu
//! device).
//!
//! [`TrackConfig::scoring`] picks the model's scoring path: the CPU
//! rasteriser, incremental (the default) or full, or wgpu
//! ([`ScoringKind::Wgpu`]: the full likelihood with every particle rendered
//! in one batch per block, see [`crate::batch`]).

use nalgebra::Isometry3;
use sequence::{DepthFrames, Sequence};

pub use crate::config::{
    ANNEAL_MAX_SCALE, BlockKind, ConfigField, DEFAULT_CRITERION, DEFAULT_SCHEME, FilterKind,
    OCCLUDER_MARGIN, ScoringKind, TrackConfig, TrackError, anneal_scale, blocks_and_particles,
    downsample_depth,
};
use crate::metrics::TrackingMetrics;
use crate::recovery::{ObjectStatus, RecoveryCounts};
use crate::stream::{GroundTruth, TrackScene};
use crate::track_robot::JointMetrics;

/// The outcome of [`track_sequence`].
#[derive(Debug, Clone)]
pub struct TrackResult {
    /// Estimated camera-from-box poses of the free boxes, `[frame][box]`.
    pub poses: Vec<Vec<Isometry3<f64>>>,
    /// The robots' estimated joint vector (tree after tree) per frame;
    /// empty rows without robots.
    pub joints: Vec<Vec<f64>>,
    /// Camera-from-link of every link (tree after tree) per frame; empty
    /// rows without robots.
    pub link_poses: Vec<Vec<Isometry3<f64>>>,
    /// Camera-from-shape of every rendered shape per frame: the free boxes,
    /// then the links' boxes (for overlays).
    pub shape_poses: Vec<Vec<Isometry3<f64>>>,
    /// Time stamp of each frame.
    pub times: Vec<f64>,
    /// Particles the filter ran with.
    pub particles: usize,
    /// Sampling blocks per frame.
    pub blocks: usize,
    /// The free boxes' error metrics when the scene has boxes and their
    /// ground truth.
    pub metrics: Option<TrackingMetrics>,
    /// The robots' joint and end-effector metrics when the scene has robots
    /// and their ground-truth joints.
    pub joint_metrics: Option<JointMetrics>,
    /// Total tracking time in seconds (excluding file loading).
    pub tracking_seconds: f64,
    /// How many blocks resampled, over the whole run.
    pub resamples: usize,
    /// What rendered the likelihood's depth images (backend and adapter).
    pub renderer: String,
    /// Each box's confidence and lost flag, `[frame][object]`
    /// ([`crate::recovery`]).
    pub status: Vec<Vec<ObjectStatus>>,
    /// What recovery did.
    pub recovery: RecoveryCounts,
}

impl TrackResult {
    /// Tracking time per frame in milliseconds.
    pub fn ms_per_frame(&self) -> f64 {
        1e3 * self.tracking_seconds / self.times.len().max(1) as f64
    }
}

/// Tracks the boxes and robots of `seq` through all its frames, keeping
/// every frame's estimate: [`track_frames`] with the sequence's scene and
/// ground truth.
///
/// `progress(done, total)` is called after each frame. Errors name the
/// flag, field or file: a corrupt frame mid-sequence stops the run with an
/// error (nothing is returned half-done).
pub fn track_sequence(
    seq: &Sequence,
    config: &TrackConfig,
    progress: &mut (dyn FnMut(usize, usize) + Send),
) -> Result<TrackResult, TrackError> {
    track_frames(
        seq,
        &TrackScene::from_sequence(seq),
        &GroundTruth::from_sequence(seq),
        config,
        progress,
    )
}

/// Tracks `scene` (boxes, robots or both) through every frame of `frames`,
/// keeping every frame's estimate: [`crate::stream::track`] with the
/// estimates collected into one [`TrackResult`], scored against `truth`.
pub fn track_frames(
    frames: &dyn DepthFrames,
    scene: &TrackScene,
    truth: &GroundTruth<'_>,
    config: &TrackConfig,
    progress: &mut (dyn FnMut(usize, usize) + Send),
) -> Result<TrackResult, TrackError> {
    // The frame loop runs on a rayon worker (`stream::track` uses
    // `rayon::scope`): the filter's own parallel loops (propagating 512
    // particles or more, e.g. the PF's 2000) then start from inside the pool
    // instead of handing work from an outside thread and sleeping on it at
    // every block. The model scores on its own spinning `Team` either way
    // (see `crate::team` for why not rayon).
    let n = frames.frame_count();
    let mut poses = Vec::with_capacity(n);
    let mut status = Vec::with_capacity(n);
    let mut joints = Vec::with_capacity(n);
    let mut link_poses = Vec::with_capacity(n);
    let mut shape_poses = Vec::with_capacity(n);
    let run = crate::stream::track(
        frames,
        scene,
        truth,
        config,
        &mut |est, _| {
            poses.push(est.boxes.clone());
            status.push(est.status.clone());
            joints.push(est.joints.clone());
            link_poses.push(est.links.clone());
            shape_poses.push(est.shape_poses.clone());
            Ok(())
        },
        progress,
    )?;
    Ok(TrackResult {
        poses,
        joints,
        link_poses,
        shape_poses,
        times: (0..n).map(|i| frames.time(i)).collect(),
        particles: run.particles,
        blocks: run.blocks,
        metrics: run.box_metrics,
        joint_metrics: run.joint_metrics,
        tracking_seconds: run.tracking_seconds,
        resamples: run.resamples,
        renderer: run.renderer,
        status,
        recovery: run.recovery,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use depth_render::Camera;

    #[test]
    fn downsample_keeps_every_kth_pixel() {
        let (w, h) = (10, 7);
        let img: Vec<f32> = (0..w * h).map(|i| i as f32).collect();
        let s = downsample_depth(&img, w, h, 3);
        assert_eq!(s.len(), 4 * 3);
        // Pixel (col 1, row 2) of the result is (3, 6) of the original.
        assert_eq!(s[2 * 4 + 1], (6 * w + 3) as f32);
        let cam = Camera {
            width: w as u32,
            height: h as u32,
            fx: 10.0,
            fy: 10.0,
            cx: 5.0,
            cy: 3.0,
        };
        let c = cam.downsample(3);
        assert_eq!((c.width, c.height), (4, 3));
    }

    #[test]
    fn evals_below_blocks_is_a_config_error() {
        let cfg = TrackConfig {
            evals: 11,
            ..Default::default()
        };
        let e = blocks_and_particles(&cfg, 2).unwrap_err().to_string();
        assert!(e.starts_with("evals:"), "{e}");
        let (b, n) = blocks_and_particles(&TrackConfig::default(), 12).unwrap();
        assert_eq!((b.len(), n), (72, 27));
        let pf = TrackConfig {
            filter: FilterKind::Pf,
            ..Default::default()
        };
        assert_eq!(blocks_and_particles(&pf, 12).unwrap().1, 2000);
    }

    #[test]
    fn camera_motion_adds_one_block_first() {
        let mut cfg = TrackConfig::default();
        cfg.model.process.camera = Some(crate::process::CameraProcess::HANDHELD);
        let (b, n) = blocks_and_particles(&cfg, 12).unwrap();
        assert_eq!((b.len(), b.dim(), n), (73, 78, 27));
        assert_eq!(b.block(0), &[72, 73, 74, 75, 76, 77]);
        assert_eq!((b.group(0), b.group(1), b.group(7)), (12, 0, 1));
        cfg.blocks = BlockKind::Object;
        let (b, n) = blocks_and_particles(&cfg, 3).unwrap();
        assert_eq!((b.len(), b.dim(), n), (4, 24, 500));
        assert_eq!(b.block(1), &[0, 1, 2, 3, 4, 5]);
        cfg.filter = FilterKind::Pf;
        let (b, n) = blocks_and_particles(&cfg, 3).unwrap();
        assert_eq!((b.len(), b.dim(), n), (1, 24, 2000));
        // Without it, the blocks of before.
        let (b, _) = blocks_and_particles(&TrackConfig::default(), 2).unwrap();
        assert_eq!((b.len(), b.dim(), b.group(6)), (12, 12, 1));
    }
}
