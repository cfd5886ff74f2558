//! `sequence`: recorded depth sequences on disk, `DIR/sequence.ron` plus
//! `DIR/depth/*.png` — the format every other crate of the workspace reads
//! and writes (the tracker reads it, the simulator writes it).
//!
//! A sequence is a camera, the tracked objects, time-stamped depth frames,
//! the objects' poses at the first frame and, optionally, ground truth. The
//! file `sequence.ron` has exactly this shape:
//!
//! ```ron
//! (
//!     camera: (width: 640, height: 480, fx: 580.0, fy: 580.0, cx: 320.0, cy: 240.0),
//!     depth_scale: 0.001,
//!     objects: [(name: "box0", shape: Box(size: (0.10, 0.15, 0.20)))],
//!     frames: [(time: 0.0, depth: "depth/000000.png"), (time: 0.0333, depth: "depth/000001.png")],
//!     initial_poses: [(translation: (0.0, 0.0, 1.2), rotation: (0.0, 0.0, 0.0, 1.0))],
//!     ground_truth: Some([
//!         [(translation: (0.0, 0.0, 1.2), rotation: (0.0, 0.0, 0.0, 1.0))],
//!         [(translation: (0.001, 0.0, 1.2), rotation: (0.0, 0.0, 0.0, 1.0))],
//!     ]),
//! )
//! ```
//!
//! - Depth PNGs are 16-bit grey, metres = value × `depth_scale`, 0 = no
//!   reading (read and written by [`depth_render::png`]). Paths are relative
//!   to the sequence directory.
//! - Poses are camera-from-object, quaternions (x, y, z, w); a norm within
//!   [`depth_render::scene::QUATERNION_NORM_TOLERANCE`] of 1 is normalised.
//! - `ground_truth` is optional: one row per frame, one pose per object in
//!   `objects` order.
//! - `initial_poses` is optional too: left out (or empty), the first poses
//!   are unknown and the tracker detects the boxes in the first frame.
//!
//! **Robots.** A sequence may also hold articulated robots (and then needs
//! no boxes: `objects` and `initial_poses` may be empty when `robots` is
//! not). Two optional fields, absent from box-only files (and not written
//! for them, so those files stay byte-for-byte what they were):
//!
//! ```ron
//! (
//!     camera: (width: 640, height: 480, fx: 580.0, fy: 580.0, cx: 320.0, cy: 240.0),
//!     depth_scale: 0.001,
//!     objects: [],
//!     frames: [(time: 0.0, depth: "depth/000000.png"), (time: 0.0333, depth: "depth/000001.png")],
//!     initial_poses: [],
//!     ground_truth: None,
//!     robots: [
//!         (name: "two_arm", description: "two_arm.ron", initial_joints: [-0.45, 0.7, /* … 30 values */]),
//!     ],
//!     ground_truth_joints: Some([
//!         [[-0.45, 0.7, /* … */]],   // frame 0: one joint vector per robot
//!         [[-0.44, 0.7, /* … */]],   // frame 1
//!     ]),
//! )
//! ```
//!
//! - `robots[i].description` is a robot description file (the `robot`
//!   crate's RON format, or URDF for a `.urdf` extension), relative to the
//!   sequence directory; [`SequenceWriter::finish`] writes each robot's
//!   description there verbatim, so a sequence is self-contained.
//! - `robots[i].root_pose` (optional, a pose as above) is camera-from-root
//!   and overrides the description's `root_pose` (URDF has none).
//! - `robots[i].initial_joints`: the joint vector at the first frame, one
//!   value per joint coordinate in the robot's coordinate order
//!   ([`robot::KinematicTree`]: the description's joint order), each finite
//!   and within its limits.
//! - `ground_truth_joints` is optional: one row per frame, one joint vector
//!   per robot in `robots` order, each with one finite value per coordinate.
//! - Robot names are unique among objects and robots. Loading parses and
//!   validates every description (a missing or invalid one is a
//!   [`SequenceError::Robot`] naming `sequence.ron`, the field and the
//!   description file); [`Sequence::robots`] gives each robot's
//!   [`KinematicTree`](robot::KinematicTree) with its root pose applied.
//!
//! [`Sequence::load`] validates `sequence.ron` eagerly (counts, times,
//! quaternions, scale, that every frame file exists); the PNG contents
//! (16-bit, size) are checked lazily by [`Sequence::load_frame`]. It reads
//! the file one frame entry at a time, never holding its text whole (a file
//! it cannot read so, e.g. one with a RON extension, is read whole);
//! [`Sequence::load_streaming`] also leaves the ground truth in the file, to
//! be read one frame at a time ([`GroundTruthFile`]), so that nothing per
//! frame is kept but the times.
//! [`Sequence::save`] and [`SequenceWriter`] write atomically
//! ([`depth_render::atomic`]), `sequence.ron` last, so a
//! half-written directory never looks like a finished sequence.
//!
//! A sequence can also live in memory ([`Sequence::in_memory`]), as the
//! simulator produces it for tests and benchmarks; its depth is quantised to
//! the `depth_scale` grid exactly as a PNG would be, so tracking an in-memory
//! sequence and its saved copy gives the same numbers.
//!
//! What the tracker consumes is the [`DepthFrames`] trait: a [`Sequence`]
//! implements it, and so does [`InMemoryFrames`] (unquantised frames in
//! memory); other input formats implement it too.

#![forbid(unsafe_code)]

mod error;
mod file;
mod frames;
mod load;
mod robots;

use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use depth_render::png::{depth_to_u16, read_u16_png, u16_to_depth, write_u16_png};
use depth_render::{Camera, QuaternionPoseDef, RenderError};
use nalgebra::Isometry3;

pub use error::SequenceError;
pub use file::{FrameDef, ObjectDef, RobotDef, SceneDef, SequenceDef};
pub use frames::{DepthFrames, InMemoryFrames};
pub use load::{GroundTruthFile, GroundTruthRow, GroundTruthRows};
pub use robots::SequenceRobot;

/// The name of the sequence description inside a sequence directory.
pub const SEQUENCE_FILE: &str = "sequence.ron";

/// The origin named in errors about in-memory sequences.
const MEMORY: &str = "<memory>";

/// Where the depth images of a sequence come from.
#[derive(Debug, Clone)]
enum DepthSource {
    /// PNG files: the full path of each frame's image.
    Files(Vec<PathBuf>),
    /// PNG files named as [`SequenceWriter`] names them: frame `i` is
    /// `dir/`[`frame_file_name`]`(i)` (nothing kept per frame).
    Numbered(PathBuf),
    /// Raw 16-bit values (already quantised by `depth_scale`), one per frame.
    Memory(Vec<Arc<[u16]>>),
    /// Raw 16-bit values read on demand from elsewhere (a recording).
    External(Arc<dyn RawDepthSource>),
}

/// Raw 16-bit depth frames (0 = no reading, metres = value ×
/// `depth_scale`) read on demand from something other than PNG files, e.g.
/// a ROS 2 recording ([`Sequence::with_source`]).
pub trait RawDepthSource: Send + Sync + std::fmt::Debug {
    /// The raw values of frame `i`, row-major at the camera's size; an
    /// error names the source and the frame.
    fn raw_frame(&self, i: usize) -> Result<Vec<u16>, SequenceError>;
}

/// A scene description file ([`SceneDef`]) read and validated: its objects,
/// their initial poses and its robots (descriptions loaded from paths
/// relative to the scene file).
#[derive(Debug, Clone)]
pub struct Scene {
    /// The tracked objects.
    pub objects: Vec<ObjectDef>,
    /// Camera-from-object at the first frame, in `objects` order (empty:
    /// unknown).
    pub initial_poses: Vec<Isometry3<f64>>,
    /// The robots (their `initial_joints` as the file gives them, possibly empty).
    pub robots: Vec<SequenceRobot>,
}

impl Scene {
    /// Reads the scene file `path` ([`SceneDef`]: `sequence.ron`'s
    /// `objects`, `initial_poses` and `robots`). Errors name the file and
    /// the field; the counts are checked here, the rest when the sequence
    /// is validated.
    pub fn load(path: &Path) -> Result<Scene, SequenceError> {
        let text = std::fs::read_to_string(path).map_err(|e| SequenceError::io(path, e))?;
        let def: SceneDef = ron::from_str(&text).map_err(|e| SequenceError::Parse {
            path: path.to_path_buf(),
            source: Box::new(e),
        })?;
        let origin = path.display().to_string();
        let initial_poses = poses_from_defs(&def.initial_poses, "initial_poses", &origin)?;
        if !initial_poses.is_empty() && initial_poses.len() != def.objects.len() {
            return Err(SequenceError::invalid(
                &origin,
                "initial_poses",
                format!(
                    "has {} poses but there are {} objects (list one per object, or leave the field out to detect them)",
                    initial_poses.len(),
                    def.objects.len()
                ),
            ));
        }
        let dir = path.parent().unwrap_or(Path::new("."));
        let robots = robots_from_defs(&def.robots, dir, &origin)?;
        Ok(Scene {
            objects: def.objects,
            initial_poses,
            robots,
        })
    }
}

/// A validated depth sequence (see the module docs).
///
/// Construct with [`Sequence::load`] (from a directory) or
/// [`Sequence::in_memory`]; read frames with [`Sequence::load_frame`].
#[derive(Debug, Clone)]
pub struct Sequence {
    origin: String,
    camera: Camera,
    depth_scale: f64,
    objects: Vec<ObjectDef>,
    times: Vec<f64>,
    initial_poses: Vec<Isometry3<f64>>,
    ground_truth: Option<Vec<Vec<Isometry3<f64>>>>,
    robots: Vec<SequenceRobot>,
    ground_truth_joints: Option<Vec<Vec<Vec<f64>>>>,
    source: DepthSource,
}

/// The parts of a sequence other than its depth images (what
/// [`Sequence::in_memory`] and [`SequenceWriter::finish`] take).
#[derive(Debug, Clone)]
pub struct SequenceMeta {
    /// The depth camera.
    pub camera: Camera,
    /// Metres per PNG unit.
    pub depth_scale: f64,
    /// The tracked objects.
    pub objects: Vec<ObjectDef>,
    /// Time stamp of each frame in seconds (strictly increasing).
    pub times: Vec<f64>,
    /// Camera-from-object pose of each object at the first frame.
    pub initial_poses: Vec<Isometry3<f64>>,
    /// Optional ground truth: `[frame][object]`.
    pub ground_truth: Option<Vec<Vec<Isometry3<f64>>>>,
    /// The tracked robots (empty for box-only sequences).
    pub robots: Vec<SequenceRobot>,
    /// Optional ground-truth joint values: `[frame][robot][coordinate]`.
    pub ground_truth_joints: Option<Vec<Vec<Vec<f64>>>>,
}

/// Maps a renderer error about a field to a sequence error about `path`.
fn from_render(path: &str, e: RenderError) -> SequenceError {
    match e {
        RenderError::Invalid { field, reason } => SequenceError::invalid(path, field, reason),
        other => SequenceError::invalid(path, "?", other.to_string()),
    }
}

/// Checks everything about `meta` that does not need the depth images.
fn validate_meta(meta: &SequenceMeta, path: &str) -> Result<(), SequenceError> {
    let inv = |field: &str, reason: String| SequenceError::invalid(path, field, reason);
    meta.camera.validate().map_err(|e| from_render(path, e))?;
    if !(meta.depth_scale.is_finite() && meta.depth_scale > 0.0) {
        return Err(inv(
            "depth_scale",
            format!("must be finite and > 0, got {}", meta.depth_scale),
        ));
    }
    if meta.objects.is_empty() && meta.robots.is_empty() {
        return Err(inv(
            "objects",
            "must list at least one object (or `robots` a robot)".into(),
        ));
    }
    let mut names = HashSet::new();
    for (i, o) in meta.objects.iter().enumerate() {
        if o.name.trim().is_empty() {
            return Err(inv(
                &format!("objects[{i}].name"),
                "must not be empty".into(),
            ));
        }
        if !names.insert(o.name.as_str()) {
            return Err(inv(
                &format!("objects[{i}].name"),
                format!(
                    "\"{}\" is used by an earlier object; names must be unique",
                    o.name
                ),
            ));
        }
        o.shape
            .validate(&format!("objects[{i}].shape"))
            .map_err(|e| from_render(path, e))?;
    }
    for (i, r) in meta.robots.iter().enumerate() {
        if r.name().trim().is_empty() {
            return Err(inv(
                &format!("robots[{i}].name"),
                "must not be empty".into(),
            ));
        }
        if !names.insert(r.name()) {
            return Err(inv(
                &format!("robots[{i}].name"),
                format!(
                    "\"{}\" is used by an object or an earlier robot; names must be unique",
                    r.name()
                ),
            ));
        }
        robots::check_joints(
            r,
            r.initial_joints(),
            &format!("robots[{i}].initial_joints"),
            true,
            path,
        )?;
    }
    if meta.times.is_empty() {
        return Err(inv("frames", "must list at least one frame".into()));
    }
    for (i, &t) in meta.times.iter().enumerate() {
        if !t.is_finite() {
            return Err(inv(
                &format!("frames[{i}].time"),
                format!("must be finite, got {t}"),
            ));
        }
        if i > 0 && t <= meta.times[i - 1] {
            return Err(inv(
                &format!("frames[{i}].time"),
                format!(
                    "times must increase strictly: {t} does not come after frames[{}].time = {}",
                    i - 1,
                    meta.times[i - 1]
                ),
            ));
        }
    }
    if !meta.initial_poses.is_empty() && meta.initial_poses.len() != meta.objects.len() {
        return Err(inv(
            "initial_poses",
            format!(
                "has {} poses but there are {} objects (list one per object, or leave the field out to detect them)",
                meta.initial_poses.len(),
                meta.objects.len()
            ),
        ));
    }
    if let Some(gt) = &meta.ground_truth {
        if gt.len() != meta.times.len() {
            return Err(inv(
                "ground_truth",
                format!(
                    "has {} rows but there are {} frames",
                    gt.len(),
                    meta.times.len()
                ),
            ));
        }
        for (f, row) in gt.iter().enumerate() {
            if row.len() != meta.objects.len() {
                return Err(inv(
                    &format!("ground_truth[{f}]"),
                    format!(
                        "has {} poses but there are {} objects",
                        row.len(),
                        meta.objects.len()
                    ),
                ));
            }
        }
    }
    if let Some(gt) = &meta.ground_truth_joints {
        if gt.len() != meta.times.len() {
            return Err(inv(
                "ground_truth_joints",
                format!(
                    "has {} rows but there are {} frames",
                    gt.len(),
                    meta.times.len()
                ),
            ));
        }
        for (f, row) in gt.iter().enumerate() {
            if row.len() != meta.robots.len() {
                return Err(inv(
                    &format!("ground_truth_joints[{f}]"),
                    format!(
                        "has {} joint vectors but there are {} robots",
                        row.len(),
                        meta.robots.len()
                    ),
                ));
            }
            for (k, (q, r)) in row.iter().zip(&meta.robots).enumerate() {
                robots::check_joints(r, q, &format!("ground_truth_joints[{f}][{k}]"), false, path)?;
            }
        }
    }
    Ok(())
}

/// Loads the robots of a sequence file whose paths are relative to `dir`.
fn robots_from_defs(
    defs: &[RobotDef],
    dir: &Path,
    origin: &str,
) -> Result<Vec<SequenceRobot>, SequenceError> {
    defs.iter()
        .enumerate()
        .map(|(i, d)| {
            let field = format!("robots[{i}].description");
            if d.description.trim().is_empty() {
                return Err(SequenceError::invalid(
                    origin,
                    field,
                    "must name a robot description file",
                ));
            }
            let root_pose = match &d.root_pose {
                None => None,
                Some(p) => Some(
                    p.to_isometry(&format!("robots[{i}].root_pose"))
                        .map_err(|e| from_render(origin, e))?,
                ),
            };
            let file = dir.join(&d.description);
            let robot_err = |source| SequenceError::Robot {
                path: origin.to_string(),
                field: field.clone(),
                source: Box::new(source),
            };
            let text = std::fs::read_to_string(&file).map_err(|source| {
                robot_err(robot::RobotError::Io {
                    path: file.clone(),
                    source,
                })
            })?;
            SequenceRobot::from_text(
                d.name.clone(),
                d.description.clone(),
                text,
                &file.display().to_string(),
                root_pose,
                d.initial_joints.clone(),
            )
            .map_err(robot_err)
        })
        .collect()
}

/// Converts file poses to isometries; `field` is the list's name in errors.
fn poses_from_defs(
    defs: &[QuaternionPoseDef],
    field: &str,
    path: &str,
) -> Result<Vec<Isometry3<f64>>, SequenceError> {
    defs.iter()
        .enumerate()
        .map(|(i, p)| {
            p.to_isometry(&format!("{field}[{i}]"))
                .map_err(|e| from_render(path, e))
        })
        .collect()
}

/// Checks that in-memory poses are finite (file poses are checked by
/// [`QuaternionPoseDef::to_isometry`]).
fn check_finite_poses(
    poses: &[Isometry3<f64>],
    field: &str,
    path: &str,
) -> Result<(), SequenceError> {
    for (i, p) in poses.iter().enumerate() {
        QuaternionPoseDef::from_isometry(p)
            .to_isometry(&format!("{field}[{i}]"))
            .map_err(|e| from_render(path, e))?;
    }
    Ok(())
}

impl Sequence {
    /// Reads and validates `dir/sequence.ron`: parses it, checks every field
    /// (see the module docs) and that every frame's PNG exists. Errors name
    /// the file and the field.
    ///
    /// A long sequence's description is read through a small buffer, one
    /// frame at a time: neither its text nor a [`SequenceDef`] of all its
    /// frames is held, only the validated sequence (its times and ground
    /// truth; the frames' PNG paths too when they are not named by
    /// [`frame_file_name`]). A file that cannot be read that way (a RON
    /// extension, an error) is read whole, as [`Sequence::from_def`] does,
    /// so the result and the errors are the same either way.
    pub fn load(dir: &Path) -> Result<Sequence, SequenceError> {
        let path = dir.join(SEQUENCE_FILE);
        if let Some(s) = load::streamed(&path, dir, &path.display().to_string(), true) {
            return Ok(s.seq);
        }
        Sequence::load_whole(dir)
    }

    /// [`Sequence::load`] that leaves the ground truth in the file, so that
    /// nothing is kept per frame but the times: the sequence comes back
    /// without ground truth and the ground truth, validated, as a
    /// [`GroundTruthFile`] to read one frame at a time. A file that cannot
    /// be streamed ([`Sequence::load`]) is read whole, its ground truth then
    /// in the sequence (and `None` beside it). Errors are
    /// [`Sequence::load`]'s.
    pub fn load_streaming(
        dir: &Path,
    ) -> Result<(Sequence, Option<GroundTruthFile>), SequenceError> {
        let path = dir.join(SEQUENCE_FILE);
        if let Some(s) = load::streamed(&path, dir, &path.display().to_string(), false) {
            return Ok((s.seq, s.truth));
        }
        Ok((Sequence::load_whole(dir)?, None))
    }

    /// [`Sequence::load`] by parsing the whole text into a [`SequenceDef`]
    /// and validating it ([`Sequence::from_def`]).
    fn load_whole(dir: &Path) -> Result<Sequence, SequenceError> {
        let path = dir.join(SEQUENCE_FILE);
        let text = std::fs::read_to_string(&path).map_err(|e| SequenceError::io(&path, e))?;
        let def: SequenceDef = ron::from_str(&text).map_err(|e| SequenceError::Parse {
            path: path.clone(),
            source: Box::new(e),
        })?;
        // The text (megabytes for a long sequence) is not needed any more:
        // free it before the validated copy is built, so a long sequence's
        // peak memory holds two forms of it, not three.
        drop(text);
        Sequence::from_def(&def, dir, &path.display().to_string())
    }

    /// Validates a parsed sequence description whose frame paths are relative
    /// to `dir`; `origin` names the description in errors.
    pub fn from_def(
        def: &SequenceDef,
        dir: &Path,
        origin: &str,
    ) -> Result<Sequence, SequenceError> {
        let initial_poses = poses_from_defs(&def.initial_poses, "initial_poses", origin)?;
        let ground_truth = match &def.ground_truth {
            None => None,
            Some(gt) => Some(
                gt.iter()
                    .enumerate()
                    .map(|(f, row)| poses_from_defs(row, &format!("ground_truth[{f}]"), origin))
                    .collect::<Result<Vec<_>, _>>()?,
            ),
        };
        let robots = robots_from_defs(&def.robots, dir, origin)?;
        let meta = SequenceMeta {
            camera: def.camera,
            depth_scale: def.depth_scale,
            objects: def.objects.clone(),
            times: def.frames.iter().map(|f| f.time).collect(),
            initial_poses,
            ground_truth,
            robots,
            ground_truth_joints: def.ground_truth_joints.clone(),
        };
        validate_meta(&meta, origin)?;
        let mut paths = Vec::with_capacity(def.frames.len());
        for (i, f) in def.frames.iter().enumerate() {
            if f.depth.trim().is_empty() {
                return Err(SequenceError::invalid(
                    origin,
                    format!("frames[{i}].depth"),
                    "must name a PNG file",
                ));
            }
            let p = dir.join(&f.depth);
            if !p.is_file() {
                return Err(SequenceError::depth(
                    p.display().to_string(),
                    i,
                    format!("frames[{i}].depth: no such file"),
                ));
            }
            paths.push(p);
        }
        Ok(Sequence::from_parts(
            origin.to_string(),
            meta,
            DepthSource::Files(paths),
        ))
    }

    /// Builds an in-memory sequence from metadata and one depth image per
    /// frame (row-major, metres, [`depth_render::NO_SURFACE`] = no reading).
    /// Depths are quantised by `depth_scale` as a PNG would store them.
    pub fn in_memory(meta: SequenceMeta, depths: &[Vec<f32>]) -> Result<Sequence, SequenceError> {
        validate_meta(&meta, MEMORY)?;
        check_finite_poses(&meta.initial_poses, "initial_poses", MEMORY)?;
        if let Some(gt) = &meta.ground_truth {
            for (f, row) in gt.iter().enumerate() {
                check_finite_poses(row, &format!("ground_truth[{f}]"), MEMORY)?;
            }
        }
        if depths.len() != meta.times.len() {
            return Err(SequenceError::invalid(
                MEMORY,
                "frames",
                format!(
                    "{} depth images for {} time stamps",
                    depths.len(),
                    meta.times.len()
                ),
            ));
        }
        let raw = depths
            .iter()
            .enumerate()
            .map(|(i, d)| quantise(d, &meta.camera, meta.depth_scale, i, MEMORY).map(Arc::from))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Sequence::from_parts(
            MEMORY.to_string(),
            meta,
            DepthSource::Memory(raw),
        ))
    }

    /// A sequence whose depth frames come from `source` (raw values on the
    /// `depth_scale` grid, read on demand); `origin` names it in errors.
    /// Validates `meta` as [`Sequence::in_memory`] does.
    pub fn with_source(
        meta: SequenceMeta,
        origin: &str,
        source: Arc<dyn RawDepthSource>,
    ) -> Result<Sequence, SequenceError> {
        validate_meta(&meta, origin)?;
        check_finite_poses(&meta.initial_poses, "initial_poses", origin)?;
        Ok(Sequence::from_parts(
            origin.to_string(),
            meta,
            DepthSource::External(source),
        ))
    }

    fn from_parts(origin: String, meta: SequenceMeta, source: DepthSource) -> Sequence {
        Sequence {
            origin,
            camera: meta.camera,
            depth_scale: meta.depth_scale,
            objects: meta.objects,
            times: meta.times,
            initial_poses: meta.initial_poses,
            ground_truth: meta.ground_truth,
            robots: meta.robots,
            ground_truth_joints: meta.ground_truth_joints,
            source,
        }
    }

    /// The depth camera (full resolution, as recorded).
    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    /// Metres per PNG unit.
    pub fn depth_scale(&self) -> f64 {
        self.depth_scale
    }

    /// The tracked objects, in file order.
    pub fn objects(&self) -> &[ObjectDef] {
        &self.objects
    }

    /// Number of frames (at least 1).
    pub fn frame_count(&self) -> usize {
        self.times.len()
    }

    /// Time stamps in seconds, strictly increasing.
    pub fn times(&self) -> &[f64] {
        &self.times
    }

    /// Camera-from-object poses at the first frame, in `objects` order;
    /// empty when the sequence does not give them (see
    /// [`Sequence::has_initial_poses`]).
    pub fn initial_poses(&self) -> &[Isometry3<f64>] {
        &self.initial_poses
    }

    /// Whether the sequence gives its objects' first poses (`initial_poses`
    /// listed); without them the tracker has to detect the boxes.
    pub fn has_initial_poses(&self) -> bool {
        self.objects.is_empty() || !self.initial_poses.is_empty()
    }

    /// Ground truth `[frame][object]`, when the sequence has it.
    pub fn ground_truth(&self) -> Option<&[Vec<Isometry3<f64>>]> {
        self.ground_truth.as_deref()
    }

    /// The tracked robots, in file order (empty for box-only sequences).
    pub fn robots(&self) -> &[SequenceRobot] {
        &self.robots
    }

    /// The robot named `name`, if there is one.
    pub fn robot(&self, name: &str) -> Option<&SequenceRobot> {
        self.robots.iter().find(|r| r.name() == name)
    }

    /// Ground-truth joint values `[frame][robot][coordinate]`, when the
    /// sequence has them (robots in [`robots`](Self::robots) order, each
    /// vector in its tree's coordinate order).
    pub fn ground_truth_joints(&self) -> Option<&[Vec<Vec<f64>>]> {
        self.ground_truth_joints.as_deref()
    }

    /// Where the sequence came from (its `sequence.ron`, or `<memory>`).
    pub fn origin(&self) -> &str {
        &self.origin
    }

    /// The metadata (everything but the depth images).
    pub fn meta(&self) -> SequenceMeta {
        SequenceMeta {
            camera: self.camera,
            depth_scale: self.depth_scale,
            objects: self.objects.clone(),
            times: self.times.clone(),
            initial_poses: self.initial_poses.clone(),
            ground_truth: self.ground_truth.clone(),
            robots: self.robots.clone(),
            ground_truth_joints: self.ground_truth_joints.clone(),
        }
    }

    /// The raw 16-bit values of frame `i` (0 = no reading), checked to be a
    /// 16-bit grey image of the camera's size.
    pub fn load_frame_raw(&self, i: usize) -> Result<Vec<u16>, SequenceError> {
        if i >= self.frame_count() {
            return Err(SequenceError::FrameIndex {
                index: i,
                count: self.frame_count(),
            });
        }
        match &self.source {
            DepthSource::Memory(raw) => Ok(raw[i].to_vec()),
            DepthSource::External(src) => {
                let values = src.raw_frame(i)?;
                if values.len() != self.camera.pixel_count() {
                    return Err(SequenceError::depth(
                        &self.origin,
                        i,
                        format!(
                            "has {} values but the camera is {}×{}",
                            values.len(),
                            self.camera.width,
                            self.camera.height
                        ),
                    ));
                }
                Ok(values)
            }
            DepthSource::Files(paths) => self.read_png(i, &paths[i]),
            DepthSource::Numbered(dir) => self.read_png(i, &dir.join(frame_file_name(i))),
        }
    }

    /// The raw values of frame `i` from the PNG file `p`, checked to be
    /// 16-bit grey of the camera's size.
    fn read_png(&self, i: usize, p: &Path) -> Result<Vec<u16>, SequenceError> {
        let (w, h, values) = read_u16_png(p).map_err(|e| SequenceError::Depth {
            path: p.display().to_string(),
            frame: i,
            // The PNG module's message already starts with the path.
            reason: e.reason(),
            source: Some(Box::new(e)),
        })?;
        if (w, h) != (self.camera.width, self.camera.height) {
            return Err(SequenceError::depth(
                p.display().to_string(),
                i,
                format!(
                    "image is {w}×{h} but the camera is {}×{}",
                    self.camera.width, self.camera.height
                ),
            ));
        }
        Ok(values)
    }

    /// The PNG file of frame `i` (`i < frame_count()`), for a sequence
    /// whose frames are files; `None` for frames in memory or from another
    /// source.
    pub fn frame_path(&self, i: usize) -> Option<PathBuf> {
        match &self.source {
            DepthSource::Files(paths) => paths.get(i).cloned(),
            DepthSource::Numbered(dir) => {
                (i < self.frame_count()).then(|| dir.join(frame_file_name(i)))
            }
            DepthSource::Memory(_) | DepthSource::External(_) => None,
        }
    }

    /// Depth of frame `i` in metres, row-major, `camera().width` ×
    /// `camera().height`, [`depth_render::NO_SURFACE`] (+∞) where the PNG
    /// says 0. Errors name the file: missing, corrupt, 8-bit or wrongly sized.
    pub fn load_frame(&self, i: usize) -> Result<Vec<f32>, SequenceError> {
        let raw = self.load_frame_raw(i)?;
        u16_to_depth(&raw, self.depth_scale).map_err(|e| from_render(&self.origin, e))
    }

    /// The file form of this sequence, with frames named
    /// `depth/000000.png`, `depth/000001.png`, ….
    pub fn to_def(&self) -> SequenceDef {
        let meta = self.meta();
        meta_to_def(&meta)
    }

    /// Writes the sequence to `dir` (created if needed): every frame as
    /// `dir/depth/NNNNNN.png`, then `dir/sequence.ron`, each atomically. An
    /// existing `dir/sequence.ron` is removed first, so an interrupted save
    /// never looks finished. Returns the sequence as loaded back from `dir`.
    pub fn save(&self, dir: &Path) -> Result<Sequence, SequenceError> {
        let w = SequenceWriter::create(dir, self.camera, self.depth_scale)?;
        for i in 0..self.frame_count() {
            w.write_raw_frame(i, self.load_frame_raw(i)?)?;
        }
        w.finish(&self.meta())
    }
}

/// Quantises one depth image of frame `i` to PNG values, checking its size.
fn quantise(
    depth: &[f32],
    camera: &Camera,
    depth_scale: f64,
    i: usize,
    origin: &str,
) -> Result<Vec<u16>, SequenceError> {
    let n = camera.pixel_count();
    if depth.len() != n {
        return Err(SequenceError::depth(
            origin,
            i,
            format!(
                "has {} values but the camera is {}×{} = {n}",
                depth.len(),
                camera.width,
                camera.height
            ),
        ));
    }
    let mut raw = vec![0u16; n];
    depth_to_u16(depth, depth_scale, &mut raw).map_err(|e| SequenceError::Depth {
        path: origin.to_string(),
        frame: i,
        reason: e.to_string(),
        source: Some(Box::new(e)),
    })?;
    Ok(raw)
}

/// The relative path of frame `i`'s PNG as [`SequenceWriter`] names it.
pub fn frame_file_name(i: usize) -> String {
    format!("depth/{i:06}.png")
}

/// The file form of `meta` with frames named by [`frame_file_name`].
fn meta_to_def(meta: &SequenceMeta) -> SequenceDef {
    SequenceDef {
        camera: meta.camera,
        depth_scale: meta.depth_scale,
        objects: meta.objects.clone(),
        frames: meta
            .times
            .iter()
            .enumerate()
            .map(|(i, &time)| FrameDef {
                time,
                depth: frame_file_name(i),
            })
            .collect(),
        initial_poses: meta
            .initial_poses
            .iter()
            .map(QuaternionPoseDef::from_isometry)
            .collect(),
        ground_truth: meta.ground_truth.as_ref().map(|gt| {
            gt.iter()
                .map(|row| row.iter().map(QuaternionPoseDef::from_isometry).collect())
                .collect()
        }),
        robots: meta
            .robots
            .iter()
            .map(|r| RobotDef {
                name: r.name().to_string(),
                description: r.description_file().to_string(),
                root_pose: r.root_pose_override().map(QuaternionPoseDef::from_isometry),
                initial_joints: r.initial_joints().to_vec(),
            })
            .collect(),
        ground_truth_joints: meta.ground_truth_joints.clone(),
    }
}

/// Writes a sequence frame by frame (so a long simulation need not hold
/// every image in memory), then `sequence.ron` last. Frames may be written
/// from several threads at once.
///
/// ```no_run
/// # use sequence::*;
/// # fn demo(meta: SequenceMeta, frames: Vec<Vec<f32>>) -> Result<(), SequenceError> {
/// let w = SequenceWriter::create(std::path::Path::new("out"), meta.camera, meta.depth_scale)?;
/// for (i, depth) in frames.iter().enumerate() {
///     w.write_frame(i, depth)?;
/// }
/// let seq = w.finish(&meta)?;
/// # Ok(()) }
/// ```
#[derive(Debug)]
pub struct SequenceWriter {
    dir: PathBuf,
    camera: Camera,
    depth_scale: f64,
    written: Mutex<Vec<bool>>,
}

impl SequenceWriter {
    /// Prepares `dir` (creates it and `dir/depth`; removes an existing
    /// `dir/sequence.ron` so the directory no longer looks finished).
    pub fn create(dir: &Path, camera: Camera, depth_scale: f64) -> Result<Self, SequenceError> {
        camera.validate().map_err(|e| from_render(MEMORY, e))?;
        if !(depth_scale.is_finite() && depth_scale > 0.0) {
            return Err(SequenceError::invalid(
                MEMORY,
                "depth_scale",
                format!("must be finite and > 0, got {depth_scale}"),
            ));
        }
        let depth_dir = dir.join("depth");
        std::fs::create_dir_all(&depth_dir).map_err(|e| SequenceError::io(&depth_dir, e))?;
        let ron_path = dir.join(SEQUENCE_FILE);
        match std::fs::remove_file(&ron_path) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(SequenceError::io(&ron_path, e)),
        }
        Ok(SequenceWriter {
            dir: dir.to_path_buf(),
            camera,
            depth_scale,
            written: Mutex::new(Vec::new()),
        })
    }

    /// Writes frame `i`'s depth (metres, row-major, camera size) as
    /// `depth/NNNNNN.png`. Frames may be written in any order.
    pub fn write_frame(&self, i: usize, depth: &[f32]) -> Result<(), SequenceError> {
        let path = self.dir.join(frame_file_name(i));
        let raw = quantise(
            depth,
            &self.camera,
            self.depth_scale,
            i,
            &path.display().to_string(),
        )?;
        self.write_raw_frame(i, raw)
    }

    /// Writes frame `i` from raw 16-bit values (0 = no reading).
    pub fn write_raw_frame(&self, i: usize, raw: Vec<u16>) -> Result<(), SequenceError> {
        let path = self.dir.join(frame_file_name(i));
        if raw.len() != self.camera.pixel_count() {
            return Err(SequenceError::depth(
                path.display().to_string(),
                i,
                format!(
                    "has {} values but the camera is {}×{}",
                    raw.len(),
                    self.camera.width,
                    self.camera.height
                ),
            ));
        }
        write_u16_png(&path, self.camera.width, self.camera.height, raw).map_err(|e| {
            SequenceError::Write {
                path,
                source: Box::new(e),
            }
        })?;
        let mut written = self.written.lock().unwrap_or_else(|p| p.into_inner());
        if written.len() <= i {
            written.resize(i + 1, false);
        }
        written[i] = true;
        Ok(())
    }

    /// Validates `meta` (its camera and scale must be the writer's), checks
    /// that every frame was written, writes `sequence.ron` atomically and
    /// returns the sequence loaded back from the directory.
    pub fn finish(self, meta: &SequenceMeta) -> Result<Sequence, SequenceError> {
        let ron_path = self.dir.join(SEQUENCE_FILE);
        let origin = ron_path.display().to_string();
        validate_meta(meta, &origin)?;
        if meta.camera != self.camera || meta.depth_scale != self.depth_scale {
            return Err(SequenceError::invalid(
                origin,
                "camera/depth_scale",
                "differ from those the frames were written with",
            ));
        }
        let written = self.written.into_inner().unwrap_or_else(|p| p.into_inner());
        if let Some(i) = (0..meta.times.len()).find(|&i| !written.get(i).copied().unwrap_or(false))
        {
            return Err(SequenceError::depth(
                self.dir.join(frame_file_name(i)).display().to_string(),
                i,
                "was never written",
            ));
        }
        robots::check_description_files(&meta.robots, &origin)?;
        // The robot descriptions (verbatim) before `sequence.ron`.
        for r in &meta.robots {
            let path = self.dir.join(r.description_file());
            if let Some(parent) = path.parent() {
                std::fs::create_dir_all(parent).map_err(|e| SequenceError::io(parent, e))?;
            }
            write_atomic(&path, r.description_text().as_bytes())?;
        }
        let def = meta_to_def(meta);
        let text = ron::ser::to_string_pretty(&def, ron::ser::PrettyConfig::new().depth_limit(2))
            .map_err(|e| SequenceError::Serialise {
            path: ron_path.clone(),
            source: Box::new(e),
        })?;
        write_atomic(&ron_path, text.as_bytes())?;
        Sequence::load(&self.dir)
    }
}

/// Writes `bytes` atomically ([`depth_render::atomic`]), naming `path` on error.
fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), SequenceError> {
    depth_render::atomic::write_atomic(path, bytes).map_err(|e| SequenceError::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::error::Error as _;

    #[test]
    fn errors_keep_their_cause_and_name_the_file() {
        let dir = tempfile::tempdir().unwrap();
        // Missing sequence.ron: the I/O error is the source.
        let e = Sequence::load(&dir.path().join("nowhere")).unwrap_err();
        let path = dir.path().join("nowhere").join(SEQUENCE_FILE);
        match &e {
            SequenceError::Io { path: p, source } => {
                assert_eq!(p, &path);
                assert_eq!(source.kind(), std::io::ErrorKind::NotFound);
                assert_eq!(e.to_string(), format!("{}: {source}", path.display()));
            }
            other => panic!("expected an I/O error, got {other:?}"),
        }
        // Unparsable RON: the parser's error is the source.
        std::fs::write(dir.path().join(SEQUENCE_FILE), "(camera: oops").unwrap();
        let e = Sequence::load(dir.path()).unwrap_err();
        assert!(
            e.source()
                .is_some_and(|s| s.is::<Box<ron::error::SpannedError>>()),
            "{e:?}"
        );
        assert!(e.to_string().contains("not a valid sequence: "), "{e}");
        // An unreadable PNG: the renderer's error is the source, and the
        // message names the file once.
        let png = dir.path().join("bad.png");
        std::fs::write(&png, b"not a png").unwrap();
        let seq = Sequence {
            origin: MEMORY.into(),
            camera: Camera::KINECT_V1.downsample(8),
            depth_scale: 0.001,
            objects: Vec::new(),
            times: vec![0.0],
            initial_poses: Vec::new(),
            ground_truth: None,
            robots: Vec::new(),
            ground_truth_joints: None,
            source: DepthSource::Files(vec![png.clone()]),
        };
        let e = seq.load_frame_raw(0).unwrap_err();
        assert!(
            e.source().is_some_and(|s| s.is::<Box<RenderError>>()),
            "{e:?}"
        );
        let msg = e.to_string();
        assert!(
            msg.starts_with(&format!("{}: frame 0: not a readable PNG: ", png.display())),
            "{msg}"
        );
        assert_eq!(msg.matches("bad.png").count(), 1, "{msg}");
    }
}
