//! The file form of a sequence: what `sequence.ron` holds, field for field.

use depth_render::{Camera, QuaternionPoseDef, Shape};
use serde::{Deserialize, Serialize};

/// One tracked object: a name (unique within the sequence) and its shape.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObjectDef {
    /// Name used in outputs (`poses.csv`, `metrics.csv`); unique, non-empty.
    pub name: String,
    /// The object's shape, centred on its origin.
    pub shape: Shape,
}

/// One frame: its time stamp and its depth image.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameDef {
    /// Time stamp in seconds; strictly increasing over the sequence.
    pub time: f64,
    /// Path of the 16-bit grey depth PNG, relative to the sequence directory
    /// (an absolute path is used as is).
    pub depth: String,
}

/// `sequence.ron` as written on disk (see the module docs of
/// [`crate`] for the exact shape).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SequenceDef {
    /// The depth camera's intrinsics and image size.
    pub camera: Camera,
    /// Metres per PNG unit (0.001 = millimetres; TUM RGB-D is 0.0002).
    pub depth_scale: f64,
    /// The tracked objects.
    pub objects: Vec<ObjectDef>,
    /// The frames, in time order.
    pub frames: Vec<FrameDef>,
    /// Camera-from-object pose of every object at the first frame, in
    /// `objects` order. May be omitted (or empty): the poses are then
    /// unknown, and the tracker detects the boxes in the first frame.
    #[serde(default)]
    pub initial_poses: Vec<QuaternionPoseDef>,
    /// Optional ground truth: one row per frame, one pose per object.
    #[serde(default)]
    pub ground_truth: Option<Vec<Vec<QuaternionPoseDef>>>,
    /// The tracked robots (articulated objects). Absent in box-only files,
    /// and not written when empty, so those stay byte-for-byte as before.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub robots: Vec<RobotDef>,
    /// Optional ground-truth joint values: `[frame][robot][coordinate]`,
    /// one row per frame, one joint vector per robot in `robots` order, each
    /// in the robot's coordinate order ([`robot::KinematicTree`]). Not
    /// written when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ground_truth_joints: Option<Vec<Vec<Vec<f64>>>>,
}

/// One tracked robot: a name, its description file and its joint values at
/// the first frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotDef {
    /// Name used in outputs; unique among objects and robots, non-empty.
    pub name: String,
    /// Path of the robot description, relative to the sequence directory
    /// (an absolute path is used as is): the `robot` crate's RON format, or
    /// URDF when the extension is `urdf`.
    pub description: String,
    /// Camera-from-root pose of the robot, overriding the description's
    /// `root_pose` (URDF files have none). Absent: the description's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub root_pose: Option<QuaternionPoseDef>,
    /// Joint vector at the first frame: one value per joint coordinate, in
    /// the robot's coordinate order, each within its limits. (May be left
    /// out of a [`SceneDef`] whose joints come from a recording; a sequence
    /// needs it.)
    #[serde(default)]
    pub initial_joints: Vec<f64>,
}

/// A scene description: what a recording (a ROS 2 bag) lacks to become a
/// sequence — the `objects`, `initial_poses` and `robots` of
/// `sequence.ron`, with the same names and syntax, and nothing else (no
/// `camera`, `depth_scale`, `frames` or ground truth: those come from the
/// recording).
///
/// ```ron
/// (
///     objects: [(name: "box0", shape: Box(size: (0.10, 0.15, 0.20)))],
///     initial_poses: [(translation: (0.0, 0.0, 1.2), rotation: (0.0, 0.0, 0.0, 1.0))],
/// )
/// ```
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneDef {
    /// The tracked objects (as in `sequence.ron`).
    #[serde(default)]
    pub objects: Vec<ObjectDef>,
    /// Camera-from-object pose of every object at the first frame (as in
    /// `sequence.ron`); may be absent (the poses are then unknown and the
    /// tracker detects the boxes in the first frame).
    #[serde(default)]
    pub initial_poses: Vec<QuaternionPoseDef>,
    /// The tracked robots (as in `sequence.ron`; description paths relative
    /// to the scene file).
    #[serde(default)]
    pub robots: Vec<RobotDef>,
}
