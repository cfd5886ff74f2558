//! The streaming tracker: [`Tracker::step`] takes one full-resolution depth
//! frame and returns that frame's [`Estimate`] — for every scene, boxes
//! alone, robots alone, or robots with free boxes beside them — and
//! [`track`], the one per-frame loop of a whole run over any
//! [`DepthFrames`], with ground-truth metrics accumulated around the steps
//! ([`track_rows`]: the same loop with the ground truth read one frame at a
//! time, e.g. from a long sequence's file).
//!
//! **The scene** ([`TrackScene`]) is what is tracked and where it starts:
//! the full-resolution camera, the free boxes (names, shapes, initial
//! poses) and the robots (kinematic trees and initial joint vector, tree
//! after tree). [`TrackScene::from_sequence`] takes it from a recorded
//! [`Sequence`]. The tracker never sees ground truth: [`GroundTruth`] is
//! for the loop around it ([`track`]).
//!
//! **Two models, chosen once.** A scene of boxes alone runs the box model
//! (`DepthModel<`[`FreeBoxes`](crate::kinematics::FreeBoxes)`>`, with
//! lost-box detection and, when enabled, recovery); a scene with robots runs
//! the scene model (`DepthModel<`[`Scene`]`>`: the free boxes' poses and the
//! joints in one state, lost-box detection with the links drawn as
//! occluders, no recovery). Both are exactly what the box and robot
//! tracking loops ran before there was a streaming tracker, so the numbers
//! are the same; [`crate::track::track_frames`] is the loop over this one
//! that keeps every frame.
//!
//! **Per frame**: the depth is downsampled (pixel (k·col, k·row)), the filter
//! steps over the interval since the previous frame's time (the nominal
//! interval on the first frame, after the annealing iterations of
//! [`TrackConfig::init_iterations`]), and the estimate is the
//! importance-weighted mean (poses, and joints with their forward
//! kinematics). The time counted ([`Tracker::tracking_seconds`]) is the
//! filter step, the mean and the detection; not the downsampling, not
//! reading the frame.
//!
//! **Threads.** [`track`] runs its loop on a rayon worker (see
//! [`crate::track::track_sequence`] for why); [`Tracker::step`] may be called
//! from any thread and gives the same numbers either way.

use std::borrow::Cow;
use std::time::Instant;

use cpf::rng::hash2;
use cpf::{CoordinateParticleFilter, equal_budget};
use depth_render::visibility::VisibilityCheck;
use depth_render::{Camera, Rasterizer, Shape};
use nalgebra::Isometry3;
use robot::KinematicTree;
use sequence::{DepthFrames, Sequence};

use crate::acquire::{FullFrame, place_boxes};
use crate::articulated::Articulated;
use crate::config::{
    OCCLUDER_MARGIN, TrackConfig, TrackError, blocks_and_particles, check_config, downsample_depth,
    filter_frame, new_filter, scoring_of,
};
use crate::depth_model::{DepthModel, ParticleCache, RigidState};
use crate::fine::FineRegions;
use crate::kinematics::PosedBoxes;
use crate::metrics::{MetricsAccumulator, TrackingMetrics};
use crate::pose::weighted_mean_poses;
use crate::recovery::{
    EvidenceScratch, LostMonitor, ObjectStatus, Recovery, RecoveryCounts, evidence_of_first,
};
use crate::scene::{Scene, SceneState};
use crate::track_robot::{JointMetrics, JointMetricsAccumulator, scene_blocks};

/// What a run tracks and where it starts (see the module docs).
#[derive(Debug, Clone)]
pub struct TrackScene {
    /// The full-resolution camera of the frames.
    pub camera: Camera,
    /// The free boxes' names (for output files), one per box.
    pub box_names: Vec<String>,
    /// The free boxes' shapes.
    pub box_shapes: Vec<Shape>,
    /// The free boxes' camera-from-box poses at the first frame; empty when
    /// unknown (the boxes are then detected in the first frame,
    /// [`crate::acquire::InitMode`]).
    pub initial_poses: Vec<Isometry3<f64>>,
    /// The robots (their root poses place them in the camera frame); empty
    /// for a scene of boxes alone.
    pub robots: Vec<KinematicTree>,
    /// The robots' initial joint vector, tree after tree (empty without
    /// robots).
    pub initial_q: Vec<f64>,
}

impl TrackScene {
    /// The objects, robots, initial state and camera of `seq`.
    pub fn from_sequence(seq: &Sequence) -> Self {
        TrackScene {
            camera: *seq.camera(),
            box_names: seq.objects().iter().map(|o| o.name.clone()).collect(),
            box_shapes: seq.objects().iter().map(|o| o.shape).collect(),
            initial_poses: seq.initial_poses().to_vec(),
            robots: seq.robots().iter().map(|r| r.tree().clone()).collect(),
            initial_q: seq
                .robots()
                .iter()
                .flat_map(|r| r.initial_joints().iter().copied())
                .collect(),
        }
    }

    /// Whether the scene has robots (and so runs the scene model).
    pub fn has_robots(&self) -> bool {
        !self.robots.is_empty()
    }
}

/// Ground truth for the metrics of a run ([`track`]); either part may be
/// missing.
#[derive(Debug, Clone, Default)]
pub struct GroundTruth<'a> {
    /// The free boxes' true poses, `[frame][box]`.
    pub poses: Option<&'a [Vec<Isometry3<f64>>]>,
    /// The robots' true joint vector per frame, tree after tree.
    pub joints: Option<Cow<'a, [Vec<f64>]>>,
}

impl<'a> GroundTruth<'a> {
    /// The ground truth `seq` has (box poses borrowed; joint vectors
    /// joined robot after robot).
    pub fn from_sequence(seq: &'a Sequence) -> Self {
        GroundTruth {
            poses: seq.ground_truth(),
            joints: seq
                .ground_truth_joints()
                .map(|gt| Cow::Owned(gt.iter().map(|row| row.concat()).collect())),
        }
    }
}

/// Ground truth handed to the frame loop one frame at a time, in frame
/// order ([`track_rows`]): a [`GroundTruth`] in memory, or a long
/// sequence's ground truth read from its file row by row
/// ([`sequence::GroundTruthRows`]), so that none of it is held whole.
pub trait TruthRows: Send {
    /// Whether there are the free boxes' poses.
    fn has_poses(&self) -> bool;
    /// Whether there are the robots' joints.
    fn has_joints(&self) -> bool;
    /// Frame `f`'s truth (called for `f` = 0, 1, … in turn), appended to
    /// `poses` (the free boxes', scene order) and `joints` (the robots'
    /// joint vector, tree after tree); each left empty where it is missing.
    fn row(
        &mut self,
        f: usize,
        poses: &mut Vec<Isometry3<f64>>,
        joints: &mut Vec<f64>,
    ) -> Result<(), TrackError>;
}

/// A [`GroundTruth`] in memory as [`TruthRows`] (its counts checked by
/// [`track`] before the loop).
struct MemoryRows<'t, 'a>(&'t GroundTruth<'a>);

impl TruthRows for MemoryRows<'_, '_> {
    fn has_poses(&self) -> bool {
        self.0.poses.is_some()
    }

    fn has_joints(&self) -> bool {
        self.0.joints.is_some()
    }

    fn row(
        &mut self,
        f: usize,
        poses: &mut Vec<Isometry3<f64>>,
        joints: &mut Vec<f64>,
    ) -> Result<(), TrackError> {
        if let Some(gt) = self.0.poses {
            poses.extend_from_slice(&gt[f]);
        }
        if let Some(gq) = &self.0.joints {
            joints.extend_from_slice(&gq[f]);
        }
        Ok(())
    }
}

/// A sequence's ground truth read from its file ([`Sequence::load_streaming`]).
impl TruthRows for sequence::GroundTruthRows {
    fn has_poses(&self) -> bool {
        self.file().has_poses()
    }

    fn has_joints(&self) -> bool {
        self.file().has_joints()
    }

    fn row(
        &mut self,
        f: usize,
        poses: &mut Vec<Isometry3<f64>>,
        joints: &mut Vec<f64>,
    ) -> Result<(), TrackError> {
        let row = self.next_row()?.ok_or_else(|| {
            TrackError::input(
                "ground_truth",
                format!("has no row for frame {f}: the file ends before"),
            )
        })?;
        if let Some(p) = row.poses {
            poses.extend(p);
        }
        for q in row.joints.iter().flatten() {
            joints.extend_from_slice(q);
        }
        Ok(())
    }
}

/// One frame's estimate. Fields that do not apply to the scene are empty.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Estimate {
    /// The frame's index in the run (0 for the first [`Tracker::step`]).
    pub frame: usize,
    /// The frame's time stamp, seconds.
    pub time: f64,
    /// Camera-from-box of every free box, scene order.
    pub boxes: Vec<Isometry3<f64>>,
    /// Each free box's confidence and lost flag ([`crate::recovery`]).
    pub status: Vec<ObjectStatus>,
    /// The robots' joint vector, tree after tree (empty without robots).
    pub joints: Vec<f64>,
    /// Camera-from-link of every link, tree after tree (empty without
    /// robots).
    pub links: Vec<Isometry3<f64>>,
    /// Camera-from-shape of every rendered shape ([`Tracker::shapes`]): the
    /// free boxes, then the links' boxes (for overlays).
    pub shape_poses: Vec<Isometry3<f64>>,
    /// Blocks that resampled in this frame's filter step(s).
    pub resamples: usize,
    /// Each free box: whether it has a pose (given, detected or found
    /// since); a box not placed yet has a meaningless pose in `boxes` and
    /// is reported lost.
    pub placed: Vec<bool>,
}

/// The box model and its filter, lost-box detection and recovery.
struct BoxEngine {
    model: DepthModel,
    filter: CoordinateParticleFilter<RigidState, ParticleCache>,
    recovery: Recovery,
}

/// The scene model (boxes and robots) and its filter, with lost-box
/// detection for the free boxes.
struct SceneEngine {
    model: DepthModel<Scene>,
    filter: CoordinateParticleFilter<SceneState, ParticleCache>,
    kin: Scene,
    detection: Option<(Rasterizer, LostMonitor, EvidenceScratch)>,
    /// The robot groups observed at a finer resolution too, and every
    /// box's pose in the previous estimate (where their regions go).
    fine: FineRegions,
    previous: Vec<Isometry3<f64>>,
}

/// The model a scene runs (see the module docs).
enum Engine {
    Boxes(Box<BoxEngine>),
    Scene(Box<SceneEngine>),
}

/// The streaming tracker of one scene (see the module docs).
pub struct Tracker {
    config: TrackConfig,
    full_cam: Camera,
    cam: Camera,
    engine: Engine,
    shapes: Vec<Shape>,
    boxes: usize,
    particles: usize,
    blocks: usize,
    renderer: String,
    prev_time: Option<f64>,
    /// Whether the boxes are placed by the detector on the first frame.
    detect_first: bool,
    small: Vec<f32>,
    estimate: Estimate,
    resamples: usize,
    tracking_seconds: f64,
}

impl std::fmt::Debug for Tracker {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Tracker")
            .field("camera", &self.cam)
            .field("boxes", &self.boxes)
            .field("robots", &self.robots().map(|r| r.trees().len()))
            .field("particles", &self.particles)
            .field("blocks", &self.blocks)
            .field("frames", &self.frames())
            .finish_non_exhaustive()
    }
}

impl Tracker {
    /// A tracker of `scene` with `config`. Errors name the setting (flag or
    /// field) that is impossible for this scene: e.g. `blocks` (limb blocks
    /// without robots, split blocks with them), `recover` (recovery with
    /// robots), `initial joints`, `evals`.
    pub fn new(scene: &TrackScene, config: &TrackConfig) -> Result<Tracker, TrackError> {
        let full_cam = scene.camera;
        check_config(config, &full_cam)?;
        let nb = scene.box_shapes.len();
        if scene.box_names.len() != nb {
            return Err(TrackError::input(
                "box_names",
                format!("{} names for {nb} boxes", scene.box_names.len()),
            ));
        }
        let given = !scene.initial_poses.is_empty();
        if given && scene.initial_poses.len() != nb {
            return Err(TrackError::input(
                "initial_poses",
                format!("{} initial poses for {nb} boxes", scene.initial_poses.len()),
            ));
        }
        let detect_first = nb > 0 && config.init.detects(given || nb == 0);
        if nb > 0 && !given && !detect_first {
            return Err(TrackError::setting(
                "init",
                "the scene gives no initial poses: detect them (--init detect or auto) or list them as `initial_poses`",
            ));
        }
        if detect_first && scene.has_robots() {
            return Err(TrackError::setting(
                "init",
                "detecting the boxes of a scene with robots is not supported: give their `initial_poses`",
            ));
        }
        let mut placeholder;
        let scene = if detect_first {
            // Somewhere in view until the first frame places them.
            placeholder = scene.clone();
            placeholder.initial_poses = vec![Isometry3::translation(0.0, 0.0, 1.5); nb];
            &placeholder
        } else {
            scene
        };
        let cam = full_cam.downsample(config.downsample);
        let (engine, shapes, particles, blocks, renderer) = if scene.has_robots() {
            Self::scene_engine(scene, config, &cam)?
        } else {
            Self::box_engine(scene, config, &cam)?
        };
        Ok(Tracker {
            config: *config,
            full_cam,
            cam,
            engine,
            shapes,
            boxes: nb,
            particles,
            blocks,
            renderer,
            prev_time: None,
            detect_first,
            small: Vec::new(),
            estimate: Estimate::default(),
            resamples: 0,
            tracking_seconds: 0.0,
        })
    }

    /// The box model of a scene without robots.
    #[allow(clippy::type_complexity)]
    fn box_engine(
        scene: &TrackScene,
        config: &TrackConfig,
        cam: &Camera,
    ) -> Result<(Engine, Vec<Shape>, usize, usize, String), TrackError> {
        if scene.box_shapes.is_empty() {
            return Err(TrackError::input(
                "objects",
                "the scene has neither boxes nor robots",
            ));
        }
        config.recovery.validate().map_err(TrackError::parameter)?;
        let shapes = scene.box_shapes.clone();
        let (blocks, particles) = blocks_and_particles(config, shapes.len())?;
        let n_blocks = blocks.len();
        let scoring = scoring_of(config)?;
        let model = DepthModel::new(&shapes, cam, config.model, scoring)?;
        let renderer = model.renderer_info();
        let init = RigidState::at_rest(&scene.initial_poses);
        let filter = new_filter(
            config,
            blocks,
            init,
            particles,
            model.initial_aux(particles),
        )?;
        let recovery = Recovery::new(
            config.recovery,
            config.acquire,
            cam,
            &shapes,
            config.model.process.nominal_dt,
        )
        .map_err(TrackError::Renderer)?;
        let engine = Engine::Boxes(Box::new(BoxEngine {
            model,
            filter,
            recovery,
        }));
        Ok((engine, shapes, particles, n_blocks, renderer))
    }

    /// The scene model of a scene with robots.
    #[allow(clippy::type_complexity)]
    fn scene_engine(
        scene: &TrackScene,
        config: &TrackConfig,
        cam: &Camera,
    ) -> Result<(Engine, Vec<Shape>, usize, usize, String), TrackError> {
        if config.recovery.enabled {
            return Err(TrackError::setting(
                "recover",
                "lost-box recovery is for scenes of boxes only, not with robots",
            ));
        }
        let scoring = scoring_of(config)?;
        let model = DepthModel::scene(
            scene.box_shapes.clone(),
            scene.robots.clone(),
            cam,
            config.model,
            scoring,
        )?;
        let kin = model.kinematics().clone();
        let blocks = kin
            .blocks(scene_blocks(config)?)
            .map_err(|e| TrackError::setting_because("blocks", e))?;
        let n_blocks = blocks.len();
        let particles = equal_budget(config.evals, &blocks).map_err(|_| {
            TrackError::setting(
                "evals",
                format!(
                    "{} evaluations per frame is fewer than the {n_blocks} sampling blocks",
                    config.evals
                ),
            )
        })?;
        let init = kin
            .state_at(&scene.initial_poses, &scene.initial_q)
            .map_err(|e| TrackError::input_because("initial joints", e))?;
        let renderer = model.renderer_info();
        let previous: Vec<Isometry3<f64>> =
            (0..init.box_count()).map(|i| *init.box_pose(i)).collect();
        let filter = new_filter(
            config,
            blocks,
            init,
            particles,
            model.initial_aux(particles),
        )?;
        let shapes = kin.shapes();
        let fine = FineRegions::select(kin.robots(), kin.box_count(), &previous, cam, &config.fine);
        let nb = scene.box_shapes.len();
        // Lost-box detection, as in box scenes (the links count as occluders).
        let detection = match nb {
            0 => None,
            _ => Some((
                Rasterizer::new(cam).map_err(TrackError::Renderer)?,
                LostMonitor::new(config.recovery, nb),
                EvidenceScratch::default(),
            )),
        };
        let engine = Engine::Scene(Box::new(SceneEngine {
            model,
            filter,
            kin,
            detection,
            fine,
            previous,
        }));
        Ok((engine, shapes, particles, n_blocks, renderer))
    }

    /// Tracks one frame: `depth` is its full-resolution depth (the
    /// [`DepthFrames`] convention), `time` its time stamp (seconds, after
    /// the previous frame's). Returns the frame's estimate.
    pub fn step(&mut self, depth: &[f32], time: f64) -> Result<&Estimate, TrackError> {
        let f = self.frames();
        let (w, h) = (self.full_cam.width as usize, self.full_cam.height as usize);
        if depth.len() != w * h {
            return Err(TrackError::input(
                "frames",
                format!(
                    "frame {f} has {} pixels, the {w}×{h} camera needs {}",
                    depth.len(),
                    w * h
                ),
            ));
        }
        if !time.is_finite() || self.prev_time.is_some_and(|p| time <= p) {
            return Err(TrackError::input(
                "time",
                format!("frame {f}: {time} is not finite and after the previous frame's time"),
            ));
        }
        self.small = downsample_depth(depth, w, h, self.config.downsample as usize);
        let interval = self.prev_time.map(|p| time - p);
        let config = &self.config;
        let small = &self.small;
        let t0 = Instant::now();
        let est = match &mut self.engine {
            Engine::Boxes(e) => {
                let full = FullFrame {
                    depth,
                    camera: &self.full_cam,
                };
                let mut first = *config;
                if f == 0 && self.detect_first {
                    let placed = place_boxes(
                        full,
                        &self.shapes,
                        &config.acquire,
                        hash2(config.seed, 0xDE7EC7),
                    )
                    .map_err(|e| TrackError::input_because("frames", e))?;
                    for s in e.filter.states_mut() {
                        for (j, p) in placed.iter().enumerate() {
                            if let Some(p) = p {
                                let b = s.body_mut(j);
                                b.pose = *p;
                                b.velocity = nalgebra::Vector6::zeros();
                            }
                        }
                    }
                    e.recovery
                        .set_placed(placed.iter().map(Option::is_some).collect());
                    first.init_iterations =
                        first.init_iterations.max(config.acquire.init_iterations);
                }
                let report = filter_frame(
                    &mut e.filter,
                    &mut e.model,
                    small,
                    f,
                    interval,
                    &first,
                    RigidState::stop,
                )?;
                let boxes = weighted_mean_poses(
                    e.filter.states(),
                    self.boxes,
                    |s, j| *s.pose(j),
                    e.filter.weights(),
                )
                .ok_or_else(|| unaveraged(f))?;
                // Lost-track detection on the estimate, and the re-spread of
                // lost boxes' particles before the next frame.
                let after = e.recovery.after_frame(
                    f,
                    time,
                    config.seed,
                    &boxes,
                    small,
                    full,
                    &config.model.pixel,
                    e.filter.states_mut(),
                );
                if let Some(c) = &after.log_weight_correction {
                    e.filter
                        .reweight(c)
                        .map_err(|source| TrackError::Filter { frame: f, source })?;
                }
                let status = after.status;
                Estimate {
                    frame: f,
                    time,
                    shape_poses: boxes.clone(),
                    boxes,
                    status,
                    joints: Vec::new(),
                    links: Vec::new(),
                    resamples: report.resample_count(),
                    placed: after.placed,
                }
            }
            Engine::Scene(e) => {
                if !e.fine.is_empty() {
                    let views = e.fine.views(
                        &self.shapes,
                        &e.previous,
                        &self.full_cam,
                        depth,
                        config.downsample,
                        &config.fine,
                    );
                    e.model.set_views(views)?;
                }
                // Rough initial joints (and poses) are annealed as for boxes.
                let report = filter_frame(
                    &mut e.filter,
                    &mut e.model,
                    small,
                    f,
                    interval,
                    config,
                    SceneState::stop,
                )?;
                let (boxes, q) = e
                    .kin
                    .mean(e.filter.states(), e.filter.weights())
                    .ok_or_else(|| unaveraged(f))?;
                let est = e.kin.state_at(&boxes, &q)?;
                let shape_poses: Vec<Isometry3<f64>> =
                    (0..self.shapes.len()).map(|i| *est.box_pose(i)).collect();
                e.previous.clone_from(&shape_poses);
                let status = match e.detection.as_mut() {
                    Some((raster, monitor, scratch)) => monitor.update(&evidence_of_first(
                        raster,
                        &self.shapes,
                        &shape_poses,
                        self.boxes,
                        small,
                        &config.model.pixel,
                        config.recovery.agree_sigmas,
                        scratch,
                    )),
                    None => Vec::new(),
                };
                Estimate {
                    frame: f,
                    time,
                    boxes,
                    status,
                    joints: q,
                    links: est.robots().link_poses().to_vec(),
                    shape_poses,
                    resamples: report.resample_count(),
                    placed: vec![true; self.boxes],
                }
            }
        };
        self.tracking_seconds += t0.elapsed().as_secs_f64();
        self.resamples += est.resamples;
        self.prev_time = Some(time);
        self.estimate = est;
        Ok(&self.estimate)
    }

    /// Frames tracked so far.
    pub fn frames(&self) -> usize {
        match self.prev_time {
            None => 0,
            Some(_) => self.estimate.frame + 1,
        }
    }

    /// The last frame's estimate (`None` before the first step).
    pub fn estimate(&self) -> Option<&Estimate> {
        self.prev_time.map(|_| &self.estimate)
    }

    /// The last frame's depth at the tracking resolution (what the model
    /// observed; empty before the first step).
    pub fn observation(&self) -> &[f32] {
        &self.small
    }

    /// The camera at the tracking resolution.
    pub fn camera(&self) -> &Camera {
        &self.cam
    }

    /// Every rendered shape: the free boxes, then the robots' link boxes
    /// ([`Estimate::shape_poses`] gives their poses).
    pub fn shapes(&self) -> &[Shape] {
        &self.shapes
    }

    /// Number of free boxes.
    pub fn box_count(&self) -> usize {
        self.boxes
    }

    /// The robots of a scene with robots (`None` for boxes alone).
    pub fn robots(&self) -> Option<&Articulated> {
        match &self.engine {
            Engine::Boxes(_) => None,
            Engine::Scene(e) => Some(e.kin.robots()),
        }
    }

    /// Particles the filter runs with.
    pub fn particles(&self) -> usize {
        self.particles
    }

    /// Sampling blocks per frame.
    pub fn blocks(&self) -> usize {
        self.blocks
    }

    /// What renders the likelihood's depth images (backend and adapter).
    pub fn renderer(&self) -> &str {
        &self.renderer
    }

    /// Blocks that resampled, over every frame so far.
    pub fn resamples(&self) -> usize {
        self.resamples
    }

    /// Tracking time so far, seconds (see the module docs).
    pub fn tracking_seconds(&self) -> f64 {
        self.tracking_seconds
    }

    /// What recovery did (all zero for scenes with robots).
    pub fn recovery_counts(&self) -> RecoveryCounts {
        match &self.engine {
            Engine::Boxes(e) => e.recovery.counts(),
            Engine::Scene(_) => RecoveryCounts::default(),
        }
    }
}

fn unaveraged(f: usize) -> TrackError {
    TrackError::input(
        "weights",
        format!("frame {f}: the particle weights cannot be averaged"),
    )
}

/// What a whole run ([`track`]) gives besides the per-frame estimates.
#[derive(Debug, Clone)]
pub struct RunSummary {
    /// Frames tracked.
    pub frames: usize,
    /// Particles the filter ran with.
    pub particles: usize,
    /// Sampling blocks per frame.
    pub blocks: usize,
    /// Tracking time in seconds (excluding frame loading).
    pub tracking_seconds: f64,
    /// Blocks that resampled, over the run.
    pub resamples: usize,
    /// What rendered the likelihood's depth images.
    pub renderer: String,
    /// The free boxes' metrics, with their ground truth (and at least one box).
    pub box_metrics: Option<TrackingMetrics>,
    /// The joints' metrics, with their ground truth (scenes with robots).
    pub joint_metrics: Option<JointMetrics>,
    /// What recovery did.
    pub recovery: RecoveryCounts,
}

impl RunSummary {
    /// Tracking time per frame in milliseconds.
    pub fn ms_per_frame(&self) -> f64 {
        1e3 * self.tracking_seconds / self.frames.max(1) as f64
    }
}

/// Called after each frame with its estimate and its full-resolution depth;
/// an error stops the run (wrap it in [`TrackError::Output`]).
pub type OnFrame<'a> = dyn FnMut(&Estimate, &[f32]) -> Result<(), TrackError> + Send + 'a;

/// `progress(done, total)`, called after each frame.
pub type Progress<'a> = dyn FnMut(usize, usize) + Send + 'a;

/// Tracks `scene` through every frame of `frames` with `config`: one
/// [`Tracker::step`] per frame, `on_frame` after each, the metrics of
/// `truth` (from [`TrackConfig::metrics_from`] on) accumulated as running
/// sums. Nothing per frame is kept. A frame that cannot be read stops the
/// run with an error.
pub fn track(
    frames: &dyn DepthFrames,
    scene: &TrackScene,
    truth: &GroundTruth<'_>,
    config: &TrackConfig,
    on_frame: &mut OnFrame<'_>,
    progress: &mut Progress<'_>,
) -> Result<RunSummary, TrackError> {
    if frames.camera() != &scene.camera {
        return Err(TrackError::input(
            "camera",
            "the frames' camera is not the scene's",
        ));
    }
    check_truth(scene, truth, frames.frame_count())?;
    track_rows(
        frames,
        scene,
        &mut MemoryRows(truth),
        config,
        on_frame,
        progress,
    )
}

/// [`track`] with the ground truth read one frame at a time ([`TruthRows`],
/// e.g. from a long sequence's file, [`Sequence::load_streaming`]): nothing
/// per frame is held. A row that does not fit the scene (the number of box
/// poses, of joint values) stops the run with an error, as does one that
/// cannot be read.
pub fn track_rows(
    frames: &dyn DepthFrames,
    scene: &TrackScene,
    truth: &mut dyn TruthRows,
    config: &TrackConfig,
    on_frame: &mut OnFrame<'_>,
    progress: &mut Progress<'_>,
) -> Result<RunSummary, TrackError> {
    if frames.camera() != &scene.camera {
        return Err(TrackError::input(
            "camera",
            "the frames' camera is not the scene's",
        ));
    }
    let n = frames.frame_count();
    let mut load = |f: usize| -> Result<Vec<f32>, TrackError> { Ok(frames.frame(f)?) };
    // Run the frame loop on a rayon worker (see `track_sequence`).
    rayon::scope(|_| {
        run_frames(
            scene,
            truth,
            config,
            n,
            &|f| frames.time(f),
            &mut load,
            on_frame,
            progress,
        )
    })
}

/// Frame `f`'s depth for [`run_frames`].
pub(crate) type Load<'a> = dyn FnMut(usize) -> Result<Vec<f32>, TrackError> + Send + 'a;

/// The one per-frame loop: `n` frames at `time(f)`, read by `load(f)`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn run_frames(
    scene: &TrackScene,
    truth: &mut dyn TruthRows,
    config: &TrackConfig,
    n: usize,
    time: &(dyn Fn(usize) -> f64 + Sync),
    load: &mut Load<'_>,
    on_frame: &mut OnFrame<'_>,
    progress: &mut Progress<'_>,
) -> Result<RunSummary, TrackError> {
    let mut tracker = Tracker::new(scene, config)?;
    let nb = tracker.box_count();
    // The boxes' metrics: visible fractions from the ground truth at the
    // tracking resolution (the true links, where the joints are known, and
    // anything nearer than a box in the observation count as occluders).
    let mut box_metrics = match (truth.has_poses(), nb) {
        (true, 1..) => Some((
            MetricsAccumulator::new(&scene.box_shapes),
            VisibilityCheck::new(tracker.camera()).map_err(TrackError::Renderer)?,
        )),
        _ => None,
    };
    let mut joint_metrics = match (truth.has_joints(), tracker.robots()) {
        (true, Some(robots)) => Some(JointMetricsAccumulator::new(robots)),
        _ => None,
    };
    let (has_poses, has_joints) = (truth.has_poses(), truth.has_joints());
    let (mut gt, mut gq) = (Vec::new(), Vec::new());
    for f in 0..n {
        let depth = load(f)?;
        tracker.step(&depth, time(f))?;
        gt.clear();
        gq.clear();
        truth.row(f, &mut gt, &mut gq)?;
        check_row(f, &gt, &gq, has_poses, has_joints, nb, tracker.robots())?;
        let scored = f >= config.metrics_from;
        if let (Some((acc, check)), true, true) = (box_metrics.as_mut(), has_poses, scored) {
            let mut posed: Vec<(Shape, Isometry3<f64>)> = scene
                .box_shapes
                .iter()
                .copied()
                .zip(gt.iter().copied())
                .collect();
            if let (true, Some(robots)) = (has_joints, tracker.robots()) {
                let links = robots
                    .state_at(&gq)
                    .map_err(|e| TrackError::frame_input_because("ground_truth", f, e))?;
                posed.extend(
                    tracker.shapes()[nb..]
                        .iter()
                        .copied()
                        .zip(links.box_poses().iter().copied()),
                );
            }
            let visible = check
                .fractions_observed(&posed, tracker.observation(), OCCLUDER_MARGIN)
                .map_err(TrackError::Renderer)?;
            let est = tracker.estimate().map_or(&[][..], |e| &e.boxes[..]);
            acc.add_frame_visible(est, &gt, &visible[..nb]);
        }
        if let (Some(acc), true, true) = (joint_metrics.as_mut(), has_joints, scored) {
            let est = tracker.estimate().map_or(&[][..], |e| &e.joints[..]);
            acc.add_frame(f, est, &gq)?;
        }
        if let Some(est) = tracker.estimate() {
            on_frame(est, &depth)?;
        }
        drop(depth);
        progress(f + 1, n);
    }
    Ok(RunSummary {
        frames: tracker.frames(),
        particles: tracker.particles(),
        blocks: tracker.blocks(),
        tracking_seconds: tracker.tracking_seconds(),
        resamples: tracker.resamples(),
        renderer: tracker.renderer().to_string(),
        box_metrics: box_metrics.map(|(acc, _)| acc.finish()),
        joint_metrics: joint_metrics.map(|acc| acc.finish()).transpose()?,
        recovery: tracker.recovery_counts(),
    })
}

/// Checks frame `f`'s truth against the scene: one pose per box (where
/// there are poses), one value per joint coordinate (where there are joints).
fn check_row(
    f: usize,
    gt: &[Isometry3<f64>],
    gq: &[f64],
    has_poses: bool,
    has_joints: bool,
    nb: usize,
    robots: Option<&Articulated>,
) -> Result<(), TrackError> {
    if has_poses && gt.len() != nb {
        return Err(TrackError::input(
            "ground_truth",
            format!(
                "frame {f} has {} box poses, the scene has {nb} boxes",
                gt.len()
            ),
        ));
    }
    if let (true, Some(robots)) = (has_joints, robots)
        && gq.len() != robots.dof()
    {
        return Err(TrackError::input(
            "ground_truth",
            format!(
                "frame {f} has {} joint values, the robots have {}",
                gq.len(),
                robots.dof()
            ),
        ));
    }
    Ok(())
}

/// Checks that `truth` has one row per frame (of `n`), one pose per box and
/// one value per joint coordinate of the scene's robots.
fn check_truth(scene: &TrackScene, truth: &GroundTruth<'_>, n: usize) -> Result<(), TrackError> {
    if let Some(gt) = &truth.joints
        && gt.len() != n
    {
        return Err(TrackError::input(
            "ground_truth",
            format!("{} ground-truth frames for {n} frames", gt.len()),
        ));
    }
    let dof: usize = scene.robots.iter().map(KinematicTree::dof).sum();
    if let (Some(gt), true) = (&truth.joints, scene.has_robots())
        && let Some((f, q)) = gt.iter().enumerate().find(|(_, q)| q.len() != dof)
    {
        return Err(TrackError::input(
            "ground_truth",
            format!(
                "frame {f} has {} joint values, the robots have {dof}",
                q.len()
            ),
        ));
    }
    if let Some(gt) = truth.poses {
        if gt.len() != n {
            return Err(TrackError::input(
                "ground_truth",
                format!("{} ground-truth box frames for {n} frames", gt.len()),
            ));
        }
        let nb = scene.box_shapes.len();
        if let Some((f, p)) = gt.iter().enumerate().find(|(_, p)| p.len() != nb) {
            return Err(TrackError::input(
                "ground_truth",
                format!(
                    "frame {f} has {} box poses, the scene has {nb} boxes",
                    p.len()
                ),
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    //! The streaming tracker driven frame by frame from the test's own
    //! thread gives exactly (bit for bit) what the batch runs give, for a
    //! scene of boxes and for a robot with boxes beside it.
    use super::*;
    use crate::articulated::Articulated;
    use crate::process::JointProcessConfig;
    use crate::recovery::RecoveryConfig;
    use crate::synthetic::{joint_motion, render_depth_with};
    use crate::test_scene::chain;
    use crate::track::track_sequence;
    use nalgebra::{Translation3, UnitQuaternion};
    use sequence::{InMemoryFrames, ObjectDef, SequenceMeta};

    fn boxes() -> Vec<Shape> {
        vec![
            Shape::Box {
                size: [0.10, 0.14, 0.08],
            },
            Shape::Box {
                size: [0.16, 0.09, 0.12],
            },
        ]
    }

    fn box_poses(f: usize) -> Vec<Isometry3<f64>> {
        let t = f as f64 / 30.0;
        vec![
            Isometry3::from_parts(
                Translation3::new(-0.25 + 0.3 * t, 0.1, 1.0),
                UnitQuaternion::from_euler_angles(0.2, 0.3 * t, 0.1),
            ),
            Isometry3::from_parts(
                Translation3::new(0.05, -0.22, 1.5),
                UnitQuaternion::from_euler_angles(0.1 + 0.4 * t, -0.2, 0.3),
            ),
        ]
    }

    /// Steps a [`Tracker`] of `scene` over `frames` on this thread.
    fn stepped(scene: &TrackScene, frames: &dyn DepthFrames, cfg: &TrackConfig) -> Vec<Estimate> {
        let mut t = Tracker::new(scene, cfg).unwrap();
        (0..frames.frame_count())
            .map(|f| {
                let depth = frames.frame(f).unwrap();
                t.step(&depth, frames.time(f)).unwrap().clone()
            })
            .collect()
    }

    #[test]
    fn stepping_boxes_gives_the_batch_poses_bit_for_bit() {
        let frames = 12;
        let cam = Camera::KINECT_V1;
        let raster = Rasterizer::new(&cam).unwrap();
        let mut shapes = boxes();
        shapes.push(Shape::Box {
            size: [20.0, 20.0, 0.1],
        });
        let depths: Vec<Vec<f32>> = (0..frames)
            .map(|f| {
                let mut poses = box_poses(f);
                poses.push(Isometry3::translation(0.0, 0.0, 2.6));
                let mut d = vec![depth_render::NO_SURFACE; cam.pixel_count()];
                raster.render(&shapes, &poses, &mut d).unwrap();
                d
            })
            .collect();
        let meta = SequenceMeta {
            camera: cam,
            depth_scale: 0.001,
            objects: boxes()
                .into_iter()
                .enumerate()
                .map(|(i, shape)| ObjectDef {
                    name: format!("box{i}"),
                    shape,
                })
                .collect(),
            times: (0..frames).map(|f| f as f64 / 30.0).collect(),
            initial_poses: box_poses(0),
            ground_truth: Some((0..frames).map(box_poses).collect()),
            robots: Vec::new(),
            ground_truth_joints: None,
        };
        let seq = Sequence::in_memory(meta, &depths).unwrap();
        let scene = TrackScene::from_sequence(&seq);
        // The sequence's decoded frames, held in memory as another source.
        let memory = InMemoryFrames::read_all(&seq).unwrap();
        // Saved, and loaded with its ground truth left in the file.
        let dir = tempfile::tempdir().unwrap();
        seq.save(dir.path()).unwrap();
        let (saved, truth_file) = Sequence::load_streaming(dir.path()).unwrap();
        let truth_file = truth_file.expect("the ground truth stays in the file");
        assert!(saved.ground_truth().is_none());
        // (Its ground truth went through the file's text: compare with the
        // saved copy loaded whole.)
        let loaded = Sequence::load(dir.path()).unwrap();
        for recover in [false, true] {
            let cfg = TrackConfig {
                evals: 240,
                seed: 3,
                recovery: RecoveryConfig {
                    enabled: recover,
                    ..RecoveryConfig::default()
                },
                ..TrackConfig::default()
            };
            let batch = track_sequence(&seq, &cfg, &mut |_, _| {}).unwrap();
            let steps = stepped(&scene, &memory, &cfg);
            assert_eq!(steps.len(), frames);
            for (f, est) in steps.iter().enumerate() {
                assert_eq!(est.boxes, batch.poses[f], "frame {f}");
                assert_eq!(est.status, batch.status[f], "frame {f}");
                assert_eq!(est.shape_poses, est.boxes);
                assert!(est.joints.is_empty() && est.links.is_empty());
            }
            // The streamed whole run agrees too, metrics included.
            let mut streamed = Vec::new();
            let run = track(
                &memory,
                &scene,
                &GroundTruth::from_sequence(&seq),
                &cfg,
                &mut |e, _| {
                    streamed.push(e.boxes.clone());
                    Ok(())
                },
                &mut |_, _| {},
            )
            .unwrap();
            assert_eq!(streamed, batch.poses);
            assert_eq!(run.box_metrics, batch.metrics);
            assert_eq!(run.resamples, batch.resamples);
            // And so does the run over the saved copy, its ground truth
            // read from the file one row at a time.
            let mut from_file = Vec::new();
            let run = track_rows(
                &saved,
                &scene,
                &mut truth_file.rows().unwrap(),
                &cfg,
                &mut |e, _| {
                    from_file.push(e.boxes.clone());
                    Ok(())
                },
                &mut |_, _| {},
            )
            .unwrap();
            assert_eq!(from_file, batch.poses);
            let whole = track(
                &loaded,
                &scene,
                &GroundTruth::from_sequence(&loaded),
                &cfg,
                &mut |_, _| Ok(()),
                &mut |_, _| {},
            )
            .unwrap();
            assert!(run.box_metrics.is_some());
            assert_eq!(run.box_metrics, whole.box_metrics);
        }
    }

    #[test]
    fn stepping_a_robot_with_boxes_gives_the_batch_estimates_bit_for_bit() {
        let frames = 8;
        let tree = chain();
        let kin = Articulated::new(vec![tree.clone()], JointProcessConfig::default()).unwrap();
        let q0 = kin.initial_q();
        let gt = joint_motion(&kin, &q0, frames, 30.0, 0.3, 5);
        let cam = Camera::KINECT_V1;
        let depths: Vec<Vec<f32>> = (0..frames)
            .map(|f| {
                let posed: Vec<_> = boxes().into_iter().zip(box_poses(f)).collect();
                render_depth_with(&kin, &gt[f], &posed, &cam).unwrap()
            })
            .collect();
        let times: Vec<f64> = (0..frames).map(|f| f as f64 / 30.0).collect();
        let gt_poses: Vec<_> = (0..frames).map(box_poses).collect();
        let scene = TrackScene {
            camera: cam,
            box_names: vec!["a".into(), "b".into()],
            box_shapes: boxes(),
            initial_poses: box_poses(0),
            robots: vec![tree],
            initial_q: q0,
        };
        let memory = InMemoryFrames::new(cam, times, depths.clone()).unwrap();
        for blocks in [
            crate::track::BlockKind::Coordinate,
            crate::track::BlockKind::Limb,
        ] {
            let cfg = TrackConfig {
                evals: 300,
                seed: 9,
                blocks,
                ..TrackConfig::default()
            };
            let truth = GroundTruth {
                poses: Some(&gt_poses),
                joints: Some(Cow::Borrowed(&gt)),
            };
            let batch =
                crate::track::track_frames(&memory, &scene, &truth, &cfg, &mut |_, _| {}).unwrap();
            let steps = stepped(&scene, &memory, &cfg);
            for (f, est) in steps.iter().enumerate() {
                assert_eq!(est.joints, batch.joints[f], "frame {f}");
                assert_eq!(est.links, batch.link_poses[f], "frame {f}");
                assert_eq!(est.boxes, batch.poses[f], "frame {f}");
                assert_eq!(est.shape_poses, batch.shape_poses[f], "frame {f}");
                assert_eq!(est.status, batch.status[f], "frame {f}");
            }
            assert!(batch.joint_metrics.is_some() && batch.metrics.is_some());
        }
    }

    #[test]
    fn a_frame_of_the_wrong_size_or_time_is_an_error() {
        let scene = TrackScene {
            camera: Camera::KINECT_V1,
            box_names: vec!["a".into()],
            box_shapes: boxes()[..1].to_vec(),
            initial_poses: box_poses(0)[..1].to_vec(),
            robots: Vec::new(),
            initial_q: Vec::new(),
        };
        let cfg = TrackConfig {
            evals: 60,
            ..TrackConfig::default()
        };
        let mut t = Tracker::new(&scene, &cfg).unwrap();
        let e = t.step(&[1.0; 10], 0.0).unwrap_err().to_string();
        assert!(e.starts_with("frames:"), "{e}");
        let depth = vec![2.0f32; Camera::KINECT_V1.pixel_count()];
        assert_eq!(t.step(&depth, 0.0).unwrap().frame, 0);
        let e = t.step(&depth, 0.0).unwrap_err().to_string();
        assert!(e.starts_with("time:"), "{e}");
        assert_eq!(t.frames(), 1);
    }
}
