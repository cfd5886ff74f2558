//! `scene-sim`: simulated multi-box depth sequences with ground truth
//! (`cpf-tracker simulate`), written in the `sequence` format.
//!
//! N boxes with distinct edges of 6–25 cm float in front of a wall (and
//! optionally above a table) at 0.8–2.5 m from a Kinect-like camera. Each
//! box moves smoothly and independently ([`motion`]: sums of sinusoids,
//! at most [`SimConfig::max_speed`] and [`SimConfig::max_angular_speed`]),
//! never interpenetrating another box, the wall or the table ([`collision`],
//! parry3d) and never hiding any box below [`SimConfig::min_visible`] of
//! its silhouette ([`visibility`]; behind other boxes or outside the image):
//! a step that would collide, leave the working volume or hide a box is
//! retried with that box's motion reversed, and if that fails too the box
//! stays put for the frame. About half the boxes start in front of or behind
//! an earlier one with overlapping image footprints, so they partly occlude
//! each other. Frames are rendered by `depth-render`'s CPU rasteriser and passed
//! through `kinect-sim` (or written ideal).
//!
//! The boxes' working volume ([`layout::Workspace`]) is the image less a
//! border and centre depths in [`SimConfig::depth_range`] (default
//! [`layout::DEPTH_RANGE`]). The same placement and motion code moves the
//! free boxes of mixed robot scenes ([`robot_scene`], *Mixed scenes*), in a
//! depth slab in front of the robot.
//!
//! Everything is fixed by [`SimConfig::seed`]: the same configuration gives
//! byte-identical files, whatever the number of threads.
//!
//! ```no_run
//! use scene_sim::{SimConfig, simulate_in_memory};
//! let cfg = SimConfig { boxes: 3, frames: 30, ..SimConfig::default() };
//! let seq = simulate_in_memory(&cfg, &|done, total| eprintln!("{done}/{total}"))?;
//! assert_eq!(seq.objects().len(), 3);
//! # Ok::<(), scene_sim::SimError>(())
//! ```

#![forbid(unsafe_code)]

pub mod collision;
pub mod handheld;
pub mod joint_motion;
pub mod layout;
pub mod motion;
pub mod percentiles;
pub mod robot_scene;
pub mod scenario;
pub use depth_render::visibility;

use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};

use depth_render::raster::Rasterizer;
use depth_render::{Camera, NO_SURFACE, Shape};
use kinect_sim::{KinectConfig, KinectSim};
use nalgebra::{Isometry3, Point3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use thiserror::Error;

use layout::{MOTION_CLEARANCE, StaticBox, Workspace};
use motion::BoxMotion;
pub use scenario::{Scenario, SequenceStats};
use sequence::{ObjectDef, Sequence, SequenceError, SequenceMeta, SequenceWriter};
use visibility::{VisibilityCheck, VisibilityStats};

/// Everything that can go wrong simulating a sequence.
#[derive(Debug, Error)]
pub enum SimError {
    /// A configuration value that cannot be used; `field` is the
    /// [`SimConfig`] field (the CLI flag without `--`).
    #[error("{field}: {reason}")]
    Invalid {
        /// The field.
        field: String,
        /// What is wrong with it.
        reason: String,
    },
    /// The boxes could not all be placed without collisions.
    #[error(
        "boxes: cannot place {boxes} boxes without collisions (placed {placed}, then {attempts} tries failed); use fewer boxes"
    )]
    Placement {
        /// Boxes asked for.
        boxes: usize,
        /// Boxes placed before giving up.
        placed: usize,
        /// Tries made for the box that did not fit.
        attempts: usize,
    },
    /// Rendering or the Kinect simulation failed.
    #[error("{0}")]
    Render(String),
    /// Writing or validating the sequence failed.
    #[error(transparent)]
    Sequence(#[from] SequenceError),
}

impl SimError {
    fn invalid(field: &str, reason: impl Into<String>) -> Self {
        SimError::Invalid {
            field: field.to_string(),
            reason: reason.into(),
        }
    }
}

/// What to simulate. [`SimConfig::default`] is 3 boxes, 90 frames at 30 Hz,
/// a Kinect v1 camera, a wall, no table, Kinect artefacts on, seed 0.
#[derive(Debug, Clone)]
pub struct SimConfig {
    /// Number of boxes (≥ 1).
    pub boxes: usize,
    /// Number of frames (≥ 1).
    pub frames: usize,
    /// Seed of every random choice (sizes, placement, motion, sensor noise).
    pub seed: u64,
    /// Frame rate, Hz: frame `i` is at time `i / fps`.
    pub fps: f64,
    /// The camera (default [`Camera::KINECT_V1`]).
    pub camera: Camera,
    /// Put a table below the boxes.
    pub table: bool,
    /// Sensor model: `Some` passes every frame through `kinect-sim`, `None`
    /// writes the ideal rendered depth.
    pub kinect: Option<KinectConfig>,
    /// Metres per PNG unit of the written depth.
    pub depth_scale: f64,
    /// Largest box speed, m/s.
    pub max_speed: f64,
    /// Largest box angular speed, rad/s.
    pub max_angular_speed: f64,
    /// Least visible fraction of every box in every frame, in [0, 1]: the
    /// pixels it covers in the image over the pixels of its whole
    /// silhouette (in the image or not), measured at the camera downsampled
    /// by [`visibility::VISIBILITY_DOWNSAMPLE`]. A step that would hide a
    /// box more is rejected like a collision. 0 turns the constraint off
    /// (boxes then only start at least [`layout::MIN_INITIAL_VISIBLE`]
    /// visible). The scripted scenarios (crowded, hidden) ignore it.
    pub min_visible: f64,
    /// Which kind of scene ([`Scenario`]; default: independent smooth
    /// motion).
    pub scenario: Scenario,
    /// Error of the initial poses written to the sequence, (metres,
    /// radians): each box's initial pose is its true first pose moved by
    /// exactly this distance in a random direction and turned by exactly
    /// this angle about a random axis (seeded; the ground truth stays
    /// exact). (0, 0), the default, writes the true poses.
    pub init_error: (f64, f64),
    /// Nearest and farthest box centre depth (camera z), metres, of the
    /// working volume ([`Workspace`]); default [`layout::DEPTH_RANGE`]
    /// (0.8–2.5 m). A mixed robot scene ([`robot_scene`]) narrows it to the
    /// slab in front of the robot. The scripted scenarios (crowded, hidden)
    /// ignore it.
    pub depth_range: (f64, f64),
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            boxes: 3,
            frames: 90,
            seed: 0,
            fps: 30.0,
            camera: Camera::KINECT_V1,
            table: false,
            kinect: Some(KinectConfig::default()),
            depth_scale: 0.001,
            max_speed: 0.3,
            max_angular_speed: std::f64::consts::FRAC_PI_2,
            min_visible: 0.5,
            scenario: Scenario::Default,
            init_error: (0.0, 0.0),
            depth_range: layout::DEPTH_RANGE,
        }
    }
}

impl SimConfig {
    /// Checks every field; the error names it.
    pub fn validate(&self) -> Result<(), SimError> {
        if self.boxes == 0 {
            return Err(SimError::invalid("boxes", "must be at least 1"));
        }
        if self.frames == 0 {
            return Err(SimError::invalid("frames", "must be at least 1"));
        }
        if !(self.fps.is_finite() && self.fps > 0.0) {
            return Err(SimError::invalid(
                "fps",
                format!("must be finite and > 0, got {}", self.fps),
            ));
        }
        self.camera.validate().map_err(|e| match e {
            depth_render::RenderError::Invalid { field, reason } => {
                SimError::Invalid { field, reason }
            }
            other => SimError::Render(other.to_string()),
        })?;
        if !(self.depth_scale.is_finite() && self.depth_scale > 0.0) {
            return Err(SimError::invalid(
                "depth_scale",
                format!("must be finite and > 0, got {}", self.depth_scale),
            ));
        }
        for (name, v) in [
            ("max_speed", self.max_speed),
            ("max_angular_speed", self.max_angular_speed),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(SimError::invalid(
                    name,
                    format!("must be finite and >= 0, got {v}"),
                ));
            }
        }
        if !(0.0..=1.0).contains(&self.min_visible) {
            return Err(SimError::invalid(
                "min_visible",
                format!("must be in [0, 1], got {}", self.min_visible),
            ));
        }
        let (t, r) = self.init_error;
        if !(t.is_finite()
            && t >= 0.0
            && r.is_finite()
            && (0.0..=std::f64::consts::PI).contains(&r))
        {
            return Err(SimError::invalid(
                "init_error",
                format!("needs a distance ≥ 0 and an angle in [0, 180°], got {t} m, {r} rad"),
            ));
        }
        let (near, far) = self.depth_range;
        if !(near.is_finite() && far.is_finite() && near > 0.0 && far > near) {
            return Err(SimError::invalid(
                "depth_range",
                format!("needs 0 < nearest < farthest, got {near}–{far} m"),
            ));
        }
        if let Some(k) = &self.kinect {
            k.validate_for(&self.camera)
                .map_err(|e| SimError::invalid("kinect", e.to_string()))?;
        }
        Ok(())
    }
}

/// The simulated scene without images: box shapes, the static set, time
/// stamps and every box's pose in every frame.
#[derive(Debug, Clone)]
pub struct SimMotion {
    /// The tracked boxes' shapes.
    pub shapes: Vec<Shape>,
    /// The wall (first) and the table, if any: rendered, not tracked.
    /// Camera-from-object poses for a still camera; world poses when
    /// [`SimMotion::views`] is set.
    pub statics: Vec<StaticBox>,
    /// A moving camera's camera-from-world pose of each frame
    /// ([`Scenario::Handheld`]); `None` for a still camera.
    pub views: Option<Vec<Isometry3<f64>>>,
    /// Time of each frame, seconds.
    pub times: Vec<f64>,
    /// Camera-from-box poses, `[frame][box]`.
    pub poses: Vec<Vec<Isometry3<f64>>>,
    /// What generating the motion took and how often the constraints bit.
    pub stats: MotionStats,
    /// The scenario it follows.
    pub scenario: Scenario,
}

/// Counts from [`simulate_motion`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MotionStats {
    /// Steps tried (each box in each frame after the first: one, or two when
    /// the first was rejected).
    pub steps_tried: u64,
    /// Steps rejected for a collision or for leaving the working volume.
    pub rejected_collision: u64,
    /// Steps rejected because some box would have been less than
    /// [`SimConfig::min_visible`] visible.
    pub rejected_visibility: u64,
    /// Box-frames in which both tries were rejected and the box stayed put.
    pub held: u64,
    /// Rendering done by the visibility checks (placement included).
    pub visibility: VisibilityStats,
}

impl SimMotion {
    /// Shapes of everything that is rendered: the boxes, then the statics.
    pub fn render_shapes(&self) -> Vec<Shape> {
        self.shapes
            .iter()
            .copied()
            .chain(self.statics.iter().map(|s| s.shape))
            .collect()
    }

    /// Poses of everything rendered in frame `f`, in [`SimMotion::render_shapes`] order.
    pub fn render_poses(&self, f: usize) -> Vec<Isometry3<f64>> {
        self.poses[f]
            .iter()
            .copied()
            .chain(self.statics.iter().map(|s| match &self.views {
                Some(v) => v[f] * s.pose,
                None => s.pose,
            }))
            .collect()
    }

    /// The sequence's statistics (speeds, visible fractions), measured with
    /// `camera`.
    pub fn measure(&self, camera: &Camera) -> Result<SequenceStats, SimError> {
        scenario::measure_seen(
            self.scenario,
            camera,
            &self.shapes,
            &self.statics,
            self.views.as_deref(),
            &self.times,
            &self.poses,
        )
    }

    /// The sequence metadata: objects `box0`, `box1`, …, initial poses and
    /// the ground truth.
    pub fn meta(&self, camera: Camera, depth_scale: f64) -> SequenceMeta {
        SequenceMeta {
            camera,
            depth_scale,
            objects: self
                .shapes
                .iter()
                .enumerate()
                .map(|(i, s)| ObjectDef {
                    name: format!("box{i}"),
                    shape: *s,
                })
                .collect(),
            times: self.times.clone(),
            initial_poses: self.poses[0].clone(),
            ground_truth: Some(self.poses.clone()),
            robots: Vec::new(),
            ground_truth_joints: None,
        }
    }
}

/// The sequence metadata of `motion` for `cfg`: [`SimMotion::meta`] with
/// the initial poses perturbed by [`SimConfig::init_error`].
fn meta_for(cfg: &SimConfig, motion: &SimMotion) -> SequenceMeta {
    let mut meta = motion.meta(cfg.camera, cfg.depth_scale);
    let (t, r) = cfg.init_error;
    if t > 0.0 || r > 0.0 {
        // A stream of its own, so the scene does not change with it.
        let mut rng = ChaCha8Rng::seed_from_u64(scene_seed(cfg.seed) ^ 0x1A17_E220_0000_0001);
        for p in &mut meta.initial_poses {
            let dir = layout::random_rotation(&mut rng) * nalgebra::Vector3::x();
            let axis = layout::random_rotation(&mut rng) * nalgebra::Vector3::x();
            *p = Isometry3::from_parts(
                nalgebra::Translation3::from(p.translation.vector + dir * t),
                p.rotation * nalgebra::UnitQuaternion::from_scaled_axis(axis * r),
            );
        }
    }
    meta
}

/// The name of the statistics file [`simulate_sequence`] writes beside
/// `sequence.ron` ([`SequenceStats`], RON).
pub const STATS_FILE: &str = "stats.ron";

/// The RNG seed of the scene (sizes, placement, motion) for a user seed.
fn scene_seed(seed: u64) -> u64 {
    // SplitMix64 finaliser of (seed, "scene"), so that the sensor noise
    // (seeded by `seed` itself inside kinect-sim) is a different stream.
    let mut z = seed ^ 0x5343_454e_455f_5345;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Generates the boxes, the static set and the motion of every frame
/// (no rendering). Deterministic for a configuration.
pub fn simulate_motion(cfg: &SimConfig) -> Result<SimMotion, SimError> {
    cfg.validate()?;
    let mut rng = ChaCha8Rng::seed_from_u64(scene_seed(cfg.seed));
    let times: Vec<f64> = (0..cfg.frames).map(|i| i as f64 / cfg.fps).collect();
    if cfg.scenario == Scenario::Handheld {
        let h = handheld::simulate(&mut rng, cfg, &times)?;
        return Ok(SimMotion {
            poses: h.box_poses(),
            views: Some(h.views()),
            shapes: h.shapes,
            statics: h.statics,
            times,
            stats: MotionStats::default(),
            scenario: cfg.scenario,
        });
    }
    let mut statics = layout::environment(&cfg.camera, cfg.table);
    if let Some((shapes, extra, poses)) = scenario::scripted_motion(&mut rng, cfg, &times)? {
        statics.extend(extra);
        return Ok(SimMotion {
            shapes,
            statics,
            views: None,
            times,
            poses,
            stats: MotionStats::default(),
            scenario: cfg.scenario,
        });
    }
    let (shapes, poses, stats) = free_box_motion(&mut rng, cfg, &statics, &times)?;
    Ok(SimMotion {
        shapes,
        statics,
        views: None,
        times,
        poses,
        stats,
        scenario: cfg.scenario,
    })
}

/// The free boxes of a scene: their shapes, their camera-from-box poses
/// `[frame][box]` and the motion counts.
pub(crate) type FreeBoxes = (Vec<Shape>, Vec<Vec<Isometry3<f64>>>, MotionStats);

/// Places `cfg.boxes` random boxes in the working volume
/// ([`Workspace`] with [`SimConfig::depth_range`]) among `statics` and
/// moves them over `times` by the box simulator's rules (see the crate
/// docs): [`BoxMotion`] (with bursts for [`Scenario::Fast`]), no
/// interpenetration between boxes or with a static, every box at least
/// [`SimConfig::min_visible`] visible among the boxes and the statics,
/// reverse-then-hold on a rejected step. Serves box sequences
/// ([`simulate_motion`]) and the boxes of mixed robot scenes
/// ([`robot_scene`]) alike.
pub(crate) fn free_box_motion(
    rng: &mut ChaCha8Rng,
    cfg: &SimConfig,
    statics: &[StaticBox],
    times: &[f64],
) -> Result<FreeBoxes, SimError> {
    let ws = Workspace::with_depth(cfg.camera, cfg.depth_range);
    let mut check =
        VisibilityCheck::reduced(&cfg.camera).map_err(|e| SimError::Render(e.to_string()))?;
    let placed = layout::place_boxes(rng, cfg.boxes, &ws, statics, &mut check, cfg.min_visible)
        .map_err(|placed| SimError::Placement {
            boxes: cfg.boxes,
            placed,
            attempts: layout::PLACEMENT_ATTEMPTS,
        })?;
    let shapes: Vec<Shape> = placed.iter().map(|(s, _)| *s).collect();
    let mut motions: Vec<BoxMotion> = (0..cfg.boxes)
        .map(|_| BoxMotion::random(rng, cfg.max_speed, cfg.max_angular_speed))
        .collect();
    if cfg.scenario == Scenario::Fast {
        let duration = times.last().copied().unwrap_or(0.0);
        for m in &mut motions {
            m.bursts = scenario::Bursts::random(
                rng,
                duration,
                (
                    scenario::BURST_GAIN * cfg.max_speed,
                    scenario::BURST_GAIN * cfg.max_angular_speed,
                ),
            );
        }
    }
    let mut current: Vec<(Shape, Isometry3<f64>)> = placed;
    let mut poses = Vec::with_capacity(times.len());
    poses.push(current.iter().map(|(_, p)| *p).collect::<Vec<_>>());
    let mut stats = MotionStats::default();
    let fixed = layout::posed(statics);
    for f in 1..times.len() {
        let (t0, t1) = (times[f - 1], times[f]);
        for i in 0..cfg.boxes {
            // Whether moving box i to `cand` keeps every constraint. The
            // current configuration always keeps them all (the first frame
            // by placement, later ones because only such steps are taken),
            // so holding a box still is always allowed.
            let mut accept = |cand: Isometry3<f64>,
                              current: &mut [(Shape, Isometry3<f64>)],
                              stats: &mut MotionStats| {
                stats.steps_tried += 1;
                let free = ws.contains(&Point3::from(cand.translation.vector))
                    && layout::is_free(
                        &shapes[i],
                        &cand,
                        statics,
                        (0..cfg.boxes).filter(|&j| j != i).map(|j| current[j]),
                        MOTION_CLEARANCE,
                    );
                if !free {
                    stats.rejected_collision += 1;
                    return false;
                }
                if cfg.min_visible > 0.0 {
                    let old = current[i].1;
                    current[i].1 = cand;
                    let visible = check.all_at_least(current, &fixed, cfg.min_visible, i);
                    if !visible {
                        current[i].1 = old;
                        stats.rejected_visibility += 1;
                    }
                    visible
                } else {
                    current[i].1 = cand;
                    true
                }
            };
            let cand = motions[i].step(&current[i].1, t0, t1);
            if accept(cand, &mut current, &mut stats) {
                continue;
            }
            // Reverse this box's motion and retry; if that fails too, the
            // box stays where it is for this frame.
            motions[i].direction = -motions[i].direction;
            let cand = motions[i].step(&current[i].1, t0, t1);
            if !accept(cand, &mut current, &mut stats) {
                stats.held += 1;
            }
        }
        poses.push(current.iter().map(|(_, p)| *p).collect());
    }
    stats.visibility = check.stats();
    Ok((shapes, poses, stats))
}

/// What rendering the frames of a simulated sequence takes: the camera, the
/// sensor model, the seed of its noise, and every rendered shape with its
/// poses in each frame.
pub(crate) struct RenderJob<'a> {
    /// The camera.
    pub camera: Camera,
    /// The sensor model (`None`: ideal depth).
    pub kinect: Option<&'a KinectConfig>,
    /// Seed of the sensor noise.
    pub seed: u64,
    /// Number of frames.
    pub frames: usize,
    /// Everything rendered.
    pub shapes: Vec<Shape>,
    /// Camera-from-shape poses of frame `f`, in `shapes` order.
    pub poses: Box<dyn Fn(usize) -> Vec<Isometry3<f64>> + Sync + 'a>,
}

impl<'a> RenderJob<'a> {
    /// The job of a box sequence.
    fn boxes(cfg: &'a SimConfig, motion: &'a SimMotion) -> Self {
        RenderJob {
            camera: cfg.camera,
            kinect: cfg.kinect.as_ref(),
            seed: cfg.seed,
            frames: cfg.frames,
            shapes: motion.render_shapes(),
            poses: Box::new(move |f| motion.render_poses(f)),
        }
    }
}

/// Renders frame `f` (ideal depth, then the sensor model if configured).
fn render_frame(
    job: &RenderJob<'_>,
    raster: &Rasterizer,
    sensor: Option<&KinectSim>,
    f: usize,
    ws: &mut kinect_sim::Workspace,
) -> Result<Vec<f32>, SimError> {
    let mut ideal = vec![NO_SURFACE; job.camera.pixel_count()];
    raster
        .render(&job.shapes, &(job.poses)(f), &mut ideal)
        .map_err(|e| SimError::Render(format!("rendering frame {f}: {e}")))?;
    match sensor {
        None => Ok(ideal),
        Some(k) => {
            let mut out = vec![NO_SURFACE; ideal.len()];
            k.simulate_into(&ideal, job.seed, f as u64, &mut out, ws)
                .map_err(|e| SimError::Render(format!("kinect-sim, frame {f}: {e}")))?;
            Ok(out)
        }
    }
}

/// Told how far a simulation got, `(frames rendered, frames in all)`; called
/// from the rendering threads, so the counts may arrive out of order.
pub type Progress<'a> = &'a (dyn Fn(usize, usize) + Sync);

/// Frames rendered per parallel batch when streaming to disk (bounds memory).
const BATCH: usize = 16;

/// Renders every frame, handing each (in parallel, in batches) to `sink`.
pub(crate) fn render_all<F>(
    job: &RenderJob<'_>,
    progress: Progress<'_>,
    sink: F,
) -> Result<(), SimError>
where
    F: Fn(usize, Vec<f32>) -> Result<(), SimError> + Sync,
{
    let raster = Rasterizer::new(&job.camera).map_err(|e| SimError::Render(e.to_string()))?;
    let sensor = match job.kinect {
        Some(k) => Some(
            KinectSim::new(*k, job.camera)
                .map_err(|e| SimError::invalid("kinect", e.to_string()))?,
        ),
        None => None,
    };
    let done = AtomicUsize::new(0);
    progress(0, job.frames);
    let frames: Vec<usize> = (0..job.frames).collect();
    for batch in frames.chunks(BATCH) {
        batch
            .par_iter()
            .try_for_each_init(kinect_sim::Workspace::new, |ws, &f| {
                let depth = render_frame(job, &raster, sensor.as_ref(), f, ws)?;
                sink(f, depth)?;
                progress(done.fetch_add(1, Ordering::Relaxed) + 1, job.frames);
                Ok::<(), SimError>(())
            })?;
    }
    Ok(())
}

/// Simulates a sequence in memory (for tests, benchmarks and experiments).
/// Equal, frame for frame, to what [`simulate_sequence`] writes.
pub fn simulate_in_memory(cfg: &SimConfig, progress: Progress<'_>) -> Result<Sequence, SimError> {
    let motion = simulate_motion(cfg)?;
    let depths = render_in_memory(&RenderJob::boxes(cfg, &motion), progress)?;
    Ok(Sequence::in_memory(meta_for(cfg, &motion), &depths)?)
}

/// Renders every frame of `job` into memory.
pub(crate) fn render_in_memory(
    job: &RenderJob<'_>,
    progress: Progress<'_>,
) -> Result<Vec<Vec<f32>>, SimError> {
    let slots: Vec<std::sync::Mutex<Vec<f32>>> = (0..job.frames)
        .map(|_| std::sync::Mutex::new(Vec::new()))
        .collect();
    render_all(job, progress, |f, depth| {
        *slots[f].lock().unwrap_or_else(|p| p.into_inner()) = depth;
        Ok(())
    })?;
    Ok(slots
        .into_iter()
        .map(|m| m.into_inner().unwrap_or_else(|p| p.into_inner()))
        .collect())
}

/// Writes `stats` as RON to `dir/`[`STATS_FILE`] atomically.
pub(crate) fn write_stats<T: serde::Serialize>(dir: &Path, stats: &T) -> Result<(), SimError> {
    let text = ron::ser::to_string_pretty(stats, ron::ser::PrettyConfig::new())
        .map_err(|e| SimError::Render(format!("{STATS_FILE}: {e}")))?;
    let path = dir.join(STATS_FILE);
    depth_render::atomic::write_atomic(&path, text.as_bytes())
        .map_err(|e| SimError::Render(format!("{}: {e}", path.display())))
}

/// Simulates a sequence and writes it to `out_dir` in the sequence format
/// (frames streamed to disk, `sequence.ron` last). Returns the sequence as
/// loaded back.
pub fn simulate_sequence(
    cfg: &SimConfig,
    out_dir: &Path,
    progress: Progress<'_>,
) -> Result<Sequence, SimError> {
    let motion = simulate_motion(cfg)?;
    let writer = SequenceWriter::create(out_dir, cfg.camera, cfg.depth_scale)?;
    render_all(&RenderJob::boxes(cfg, &motion), progress, |f, depth| {
        Ok(writer.write_frame(f, &depth)?)
    })?;
    // The statistics before `sequence.ron`, which marks the sequence done.
    write_stats(out_dir, &motion.measure(&cfg.camera)?)?;
    Ok(writer.finish(&meta_for(cfg, &motion))?)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small(boxes: usize, frames: usize, seed: u64) -> SimConfig {
        SimConfig {
            boxes,
            frames,
            seed,
            ..SimConfig::default()
        }
    }

    #[test]
    fn motion_respects_speed_limits_and_never_interpenetrates() {
        for seed in 0..3 {
            let cfg = small(6, 200, seed);
            let m = simulate_motion(&cfg).unwrap();
            let dt = 1.0 / cfg.fps;
            let mut moved = 0.0;
            for f in 1..cfg.frames {
                for i in 0..cfg.boxes {
                    let (a, b) = (m.poses[f - 1][i], m.poses[f][i]);
                    let v = (b.translation.vector - a.translation.vector).norm() / dt;
                    let w = a.rotation.angle_to(&b.rotation) / dt;
                    assert!(v <= cfg.max_speed + 1e-9, "speed {v}");
                    assert!(w <= cfg.max_angular_speed + 1e-9, "angular speed {w}");
                    moved += v * dt;
                }
            }
            // They do move (on average several cm per box).
            assert!(moved / cfg.boxes as f64 > 0.1, "moved {moved}");
            assert_no_interpenetration(&m);
        }
    }

    /// No box ever interpenetrates another box or a static.
    fn assert_no_interpenetration(m: &SimMotion) {
        for (f, row) in m.poses.iter().enumerate() {
            for i in 0..m.shapes.len() {
                for s in &m.statics {
                    assert!(
                        !collision::boxes_intersect(&m.shapes[i], &row[i], &s.shape, &s.pose, 0.0),
                        "frame {f}: box {i} is inside a static"
                    );
                }
                for j in i + 1..m.shapes.len() {
                    assert!(
                        !collision::boxes_intersect(
                            &m.shapes[i],
                            &row[i],
                            &m.shapes[j],
                            &row[j],
                            0.0
                        ),
                        "frame {f}: boxes {i} and {j} interpenetrate"
                    );
                }
            }
        }
    }

    fn scenario(s: Scenario, boxes: usize, frames: usize, seed: u64) -> SimConfig {
        SimConfig {
            scenario: s,
            ..small(boxes, frames, seed)
        }
    }

    #[test]
    fn crowded_layers_sweep_past_each_other_and_hide_boxes() {
        for seed in 0..2 {
            let cfg = scenario(Scenario::Crowded, 12, 150, seed);
            let m = simulate_motion(&cfg).unwrap();
            assert_no_interpenetration(&m);
            let depths: Vec<f64> = m.poses[0].iter().map(|p| p.translation.z).collect();
            assert_eq!(
                depths.iter().filter(|&&z| (z - 1.05).abs() < 1e-9).count(),
                6
            );
            assert_eq!(
                depths.iter().filter(|&&z| (z - 1.6).abs() < 1e-9).count(),
                6
            );
            let st = m.measure(&cfg.camera).unwrap();
            // The sweep peaks at max_speed; the vertical drift adds at most
            // 0.02 m/s.
            assert!(
                st.speed_mps.max <= cfg.max_speed + 0.02 + 1e-9,
                "{:?}",
                st.speed_mps
            );
            assert!(
                st.speed_mps.max >= 0.9 * cfg.max_speed,
                "{:?}",
                st.speed_mps
            );
            // Near boxes hide far ones for long stretches.
            assert!(st.share_below_30 > 0.05, "{}", st.share_below_30);
            assert!(
                st.boxes.iter().any(|b| b.frames_below_30 >= 15),
                "{:?}",
                st.boxes
            );
            // Deterministic.
            assert_eq!(simulate_motion(&cfg).unwrap().poses, m.poses);
        }
        let e = simulate_motion(&scenario(Scenario::Crowded, 200, 2, 0)).unwrap_err();
        assert!(e.to_string().starts_with("boxes:"), "{e}");
    }

    #[test]
    fn fast_bursts_reach_twice_the_bounds_and_no_more() {
        let cfg = scenario(Scenario::Fast, 6, 300, 4);
        let m = simulate_motion(&cfg).unwrap();
        assert_no_interpenetration(&m);
        let st = m.measure(&cfg.camera).unwrap();
        let (v, w) = (
            2.0 * cfg.max_speed,
            (2.0 * cfg.max_angular_speed).to_degrees(),
        );
        assert!(
            st.speed_mps.max >= 0.9 * v && st.speed_mps.max <= 1.05 * v,
            "{:?}",
            st.speed_mps
        );
        assert!(
            st.angular_speed_dps.max >= 0.9 * w && st.angular_speed_dps.max <= 1.05 * w,
            "{:?}",
            st.angular_speed_dps
        );
        // The default keeps every box at least half visible, fast too.
        assert_eq!(st.share_below_30, 0.0);
        // Without bursts the same seed is the default scene, move for move.
        let base = simulate_motion(&small(6, 300, 4)).unwrap();
        assert_eq!(base.poses[0], m.poses[0]);
        assert_ne!(base.poses, m.poses);
    }

    #[test]
    fn hidden_boxes_vanish_behind_the_screen_for_about_a_second_and_come_back() {
        let cfg = scenario(Scenario::Hidden, 12, 120, 2);
        let m = simulate_motion(&cfg).unwrap();
        assert_no_interpenetration(&m);
        assert_eq!(m.statics.len(), 2, "wall and screen");
        let mut check = VisibilityCheck::reduced(&cfg.camera).unwrap();
        let vis: Vec<Vec<f64>> = m
            .poses
            .iter()
            .map(|row| {
                let scene: Vec<_> = m.shapes.iter().copied().zip(row.iter().copied()).collect();
                check.fractions(&scene, &layout::posed(&m.statics))
            })
            .collect();
        let dt = 1.0 / cfg.fps;
        let mut hidden_and_back = 0;
        let mut spans = Vec::new();
        for i in 0..cfg.boxes {
            let v: Vec<f64> = vis.iter().map(|r| r[i]).collect();
            assert!(v[0] > 0.3, "box {i} starts hidden");
            // Longest hidden run, and whether the box is seen after it.
            let (mut run, mut longest, mut end) = (0, 0, 0);
            for (f, &x) in v.iter().enumerate() {
                run = if x < 0.01 { run + 1 } else { 0 };
                if run > longest {
                    (longest, end) = (run, f);
                }
            }
            spans.push(longest as f64 * dt);
            if longest as f64 * dt >= 0.2 && v[end + 1..].iter().any(|&x| x > 0.3) {
                hidden_and_back += 1;
            }
        }
        assert!(
            hidden_and_back >= 6,
            "only {hidden_and_back} boxes hid and came back"
        );
        // Behind the screen a box is hidden for up to about a second; a
        // nearer box crossing in front of it can add to that, so the claim
        // is checked on the typical box.
        spans.sort_by(f64::total_cmp);
        assert!(spans[spans.len() / 2] <= 1.05, "hidden spans {spans:?}");
        let st = m.measure(&cfg.camera).unwrap();
        assert!(st.boxes.iter().any(|b| b.longest_hidden_s >= 0.5));
        let e = simulate_motion(&scenario(Scenario::Hidden, 13, 2, 0)).unwrap_err();
        assert!(e.to_string().starts_with("boxes:"), "{e}");
    }

    #[test]
    fn handheld_moves_the_camera_around_a_still_scene() {
        for seed in 0..3 {
            let cfg = scenario(Scenario::Handheld, 12, 150, seed);
            let m = simulate_motion(&cfg).unwrap();
            assert_eq!(m.poses.len(), 150);
            let views = m.views.as_ref().expect("a moving camera");
            // Still in the world: every box's world pose is the same in
            // every frame, and so are the statics' (they are world poses).
            for (f, row) in m.poses.iter().enumerate() {
                let cam = views[f].inverse();
                for (i, p) in row.iter().enumerate() {
                    let w0 = views[0].inverse() * m.poses[0][i];
                    let w = cam * p;
                    assert!((w.translation.vector - w0.translation.vector).norm() < 1e-9);
                    assert!(w.rotation.angle_to(&w0.rotation) < 1e-9);
                }
            }
            // No box inside another or inside the table or wall.
            let world: Vec<_> = m.poses[0].iter().map(|p| views[0].inverse() * p).collect();
            for i in 0..world.len() {
                for s in &m.statics {
                    assert!(!collision::boxes_intersect(
                        &m.shapes[i],
                        &world[i],
                        &s.shape,
                        &s.pose,
                        0.0
                    ));
                }
                for j in i + 1..world.len() {
                    assert!(!collision::boxes_intersect(
                        &m.shapes[i],
                        &world[i],
                        &m.shapes[j],
                        &world[j],
                        0.0
                    ));
                }
            }
            let st = m.measure(&cfg.camera).unwrap();
            let v = st.camera_speed_mps.expect("camera speeds");
            let w = st.camera_angular_speed_dps.expect("camera angular speeds");
            // Pauses pull the median below the moving speed; the hand's
            // typical speed is in the stated ranges.
            assert!(v.p90 >= 0.2 && v.p50 <= 0.6, "{v:?}");
            assert!(w.p90 >= 30.0 && w.p50 <= 110.0, "{w:?}");
            // Most boxes mostly in view.
            let mean: f64 = st.boxes.iter().map(|b| b.visible_mean).sum::<f64>() / 12.0;
            assert!(mean > 0.5, "mean visible {mean}");
            // Deterministic.
            assert_eq!(simulate_motion(&cfg).unwrap().poses, m.poses);
        }
        // A still camera's stats have no camera fields.
        let cfg = small(2, 5, 0);
        let st = simulate_motion(&cfg).unwrap().measure(&cfg.camera).unwrap();
        assert!(st.camera_speed_mps.is_none());
        let text = ron::ser::to_string(&st).unwrap();
        assert!(!text.contains("camera_speed"), "{text}");
    }

    #[test]
    fn a_narrower_depth_range_holds_the_boxes() {
        let cfg = SimConfig {
            depth_range: (1.0, 1.3),
            ..small(4, 60, 2)
        };
        let m = simulate_motion(&cfg).unwrap();
        assert_no_interpenetration(&m);
        for row in &m.poses {
            for p in row {
                assert!((1.0..=1.3).contains(&p.translation.z), "{p}");
            }
        }
        // The default range is the former constant: same scene as before.
        assert_eq!(SimConfig::default().depth_range, layout::DEPTH_RANGE);
        assert_ne!(simulate_motion(&small(4, 60, 2)).unwrap().poses, m.poses);
        for bad in [(0.0, 1.0), (1.2, 1.2), (1.0, f64::NAN)] {
            let c = SimConfig {
                depth_range: bad,
                ..small(2, 2, 0)
            };
            let e = simulate_motion(&c).unwrap_err().to_string();
            assert!(e.starts_with("depth_range:"), "{e}");
        }
    }

    #[test]
    fn bad_configs_name_the_field() {
        let e = simulate_motion(&small(0, 3, 0)).unwrap_err().to_string();
        assert!(e.starts_with("boxes:"), "{e}");
        let e = simulate_motion(&small(2, 0, 0)).unwrap_err().to_string();
        assert!(e.starts_with("frames:"), "{e}");
        let e = simulate_motion(&small(100_000, 1, 0)).unwrap_err();
        assert!(matches!(e, SimError::Placement { .. }), "{e}");
    }
}
