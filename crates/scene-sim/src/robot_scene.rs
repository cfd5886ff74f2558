//! Simulated robot sequences (`cpf-tracker simulate --robot FILE`, with
//! `--boxes N` free boxes in front of it, see *Mixed scenes*): a robot
//! description's kinematic tree standing on a table in front of a wall, its
//! joints moving smoothly and independently within their limits, rendered
//! through the same pipeline as the box scenes (CPU rasteriser, then
//! `kinect-sim`), with the ground-truth joint values of every frame.
//!
//! **Placement.** The robot's root frame is taken to stand on the table top
//! (z up), as the shipped `two_arm.ron`'s `world` frame does. The root pose
//! (camera-from-root) is [`RobotSimConfig::root_pose`] if given, else the
//! description's `root_pose`, or — when that is the identity, as for every
//! URDF — [`default_root_pose`]: the camera [`DEFAULT_EYE`] in front of and
//! above the root, looking at [`DEFAULT_TARGET`] (the view `two_arm.ron`
//! ships with). The statics ([`StaticBox`], rendered, not tracked) are a
//! wall [`WALL_BEHIND`] behind the root and, with
//! [`RobotSimConfig::table`], a table whose top is the root's z = 0 plane.
//!
//! **Motion law** ([`crate::joint_motion`]): every joint coordinate is a
//! bounded sum of sinusoids with its own random weights, frequencies and
//! phases (from the seed), mapped into a sub-range of its limits, its speed
//! at most [`RobotSimConfig::max_joint_speed`] (fingers: see below):
//!
//! - *finger flexion* — coordinates of a group whose name contains `hand`
//!   with a finite range of at most [`FINGER_MAX_RANGE`] — swing over their
//!   whole range less [`LIMIT_MARGIN`] at each end, at [`FINGER_FREQ`],
//!   squashed with gain [`FINGER_GAIN`], at most
//!   [`RobotSimConfig::max_finger_speed`]: the fingers open and close;
//! - every other coordinate swings at most [`ARM_WIDTH`] (finger spread:
//!   [`SPREAD_WIDTH`]) either side of the description's initial value, at
//!   [`ARM_FREQ`], inside its limits less the margin.
//!
//! **Crossing.** With [`RobotSimConfig::cross`] and groups `left_arm` and
//! `right_arm`, the arms also swing apart and across each other
//! ([`Crossing`]): on top of their own motion the first joint of each arm
//! (the shoulder's vertical axis in `two_arm.ron`) is turned outwards by
//! [`CROSS_APART`] when apart and inwards by [`CROSS_YAW`] at the crossing,
//! and the second (shoulder flexion) leans by [`CROSS_LEAN`] — the left arm
//! back and up, the right one forward and down — following
//! `0.5 − 0.5 cos(2π t / period)` with a period of [`CROSS_PERIOD`] s (or
//! longer, see [`CROSS_SPEED_SHARE`]): apart at t = 0, the hands passing
//! each other at different heights around `period / 2` (one arm hiding
//! part of the other), apart again at `period`, and so on. The sum is clamped into the limits (a no-op for
//! `two_arm.ron`; tested). The arms do not avoid each other: for
//! `two_arm.ron` with the defaults their boxes touch in 8 of 360 frames
//! over seeds 0–3 (recorded per sequence in `stats.ron`).
//!
//! **Mixed scenes.** With [`RobotSimConfig::boxes`] `= N > 0`, N free boxes
//! (`box0`, `box1`, … in the sequence, with their ground-truth poses) move
//! in front of the robot by the box simulator's rules — the same code as
//! [`crate::simulate_motion`]'s (placement, [`crate::motion::BoxMotion`],
//! no interpenetration between boxes or with the wall and table,
//! reverse-then-hold, the [`RobotSimConfig::min_visible`] rule), with
//! [`RobotSimConfig::max_speed`] and [`RobotSimConfig::max_angular_speed`]
//! — but with their centres in a depth slab ([`FrontBoxes::slab`],
//! [`front_slab`]): from [`DEPTH_RANGE`](crate::layout::DEPTH_RANGE)`.0`
//! (0.8 m) to the robot's nearest point over the whole sequence
//! ([`RobotMotion::nearest_depth`], from the simulated joints) less the
//! largest box's half-diagonal
//! ([`max_half_diagonal`](crate::layout::max_half_diagonal)) and
//! [`ROBOT_CLEARANCE`]. So every box is, in every frame, entirely at least
//! the clearance nearer to the camera than any part of the robot: the boxes
//! never touch the robot and may hide it, and the robot never hides a box.
//! The visibility rule therefore applies among the boxes (and the statics)
//! as in a box scene; the robot's links have no visibility bound. An empty
//! slab, or boxes that do not fit in it, is a [`SimError`] naming `boxes`.
//! The robot's joints are the same as without boxes (the boxes have their
//! own random stream), and with `boxes: 0` everything written is
//! byte-identical to the robot-alone simulator. `stats.ron` then also holds
//! [`RobotStats::boxes`] ([`FrontBoxStats`]), and the links' visible
//! fractions count the boxes as occluders.
//!
//! Everything is fixed by [`RobotSimConfig::seed`].

use std::f64::consts::PI;
use std::path::Path;

use depth_render::{Camera, Shape};
use kinect_sim::KinectConfig;
use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::joint_motion::{JointMotion, sub_range};
use crate::layout::StaticBox;
use crate::percentiles::Percentiles;
use crate::visibility::VisibilityCheck;
use crate::{Progress, RenderJob, SimError};
use sequence::{Sequence, SequenceMeta, SequenceRobot, SequenceWriter};

/// Half-width of an arm joint's swing about its initial value, radians.
pub const ARM_WIDTH: f64 = 0.35;
/// Half-width of a finger spread joint's swing, radians.
pub const SPREAD_WIDTH: f64 = 0.4;
/// Hand coordinates with a range up to this (radians) are finger flexion
/// and move over their whole range.
pub const FINGER_MAX_RANGE: f64 = 2.5;
/// Share of a joint's range kept free at each limit.
pub const LIMIT_MARGIN: f64 = 0.05;
/// Frequencies of the arm joints' sinusoids, Hz.
pub const ARM_FREQ: (f64, f64) = (0.1, 0.4);
/// Frequencies of the finger joints' sinusoids, Hz (before the speed bound
/// scales them down).
pub const FINGER_FREQ: (f64, f64) = (0.25, 0.5);
/// How far the arms' first joints turn inwards at the crossing, radians.
pub const CROSS_YAW: f64 = 0.7;
/// How far the arms' first joints turn outwards when apart, radians.
pub const CROSS_APART: f64 = 0.4;
/// How far the arms' second joints lean at the crossing (the left arm back,
/// the right one forward), radians.
pub const CROSS_LEAN: f64 = 0.8;
/// Period of the crossing swing, seconds (at least: longer where the
/// crossing would otherwise take more than [`CROSS_SPEED_SHARE`] of the
/// joint speed bound).
pub const CROSS_PERIOD: f64 = 4.0;
/// The most of [`RobotSimConfig::max_joint_speed`] the crossing swing may
/// use; the arm joints' own motion gets the rest.
pub const CROSS_SPEED_SHARE: f64 = 0.6;
/// Squashing gain of the finger joints' motion ([`crate::joint_motion`]):
/// they dwell near open and closed.
pub const FINGER_GAIN: f64 = 1.5;
/// The default camera position in the root frame (metres): in front (+x)
/// and above (+z) of the root.
pub const DEFAULT_EYE: [f64; 3] = [1.75, 0.0, 1.05];
/// The point the default camera looks at, in the root frame.
pub const DEFAULT_TARGET: [f64; 3] = [0.25, 0.0, 0.55];
/// Distance of the wall's front face behind the root (root −x), metres.
pub const WALL_BEHIND: f64 = 0.6;
/// Half-width of the region about its initial value where a point-to-point
/// move takes an arm joint, radians ([`RobotMotionLaw::PointToPoint`]); a
/// move turns each joint by half to all of it.
pub const P2P_WIDTH: f64 = 0.7;
/// Peak joint speed of a point-to-point move, rad/s (60°/s; the leading
/// joint of each move peaks between 85 % and 100 % of it), at most
/// [`RobotSimConfig::max_joint_speed`].
pub const P2P_PEAK_SPEED: f64 = std::f64::consts::PI / 3.0;
/// Range of the pause before each point-to-point move, seconds.
pub const P2P_DWELL: (f64, f64) = (0.0, 0.3);

/// How the arm joints move ([`RobotSimConfig::motion`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RobotMotionLaw {
    /// Every coordinate a bounded sum of sinusoids (the module docs), the
    /// arms crossing with [`RobotSimConfig::cross`].
    #[default]
    Sinusoids,
    /// Purposeful moves as a manipulator makes them: each arm (each group
    /// whose name has no `hand`) pauses ([`P2P_DWELL`]), then moves all its
    /// joints at once to a random target (each joint by half to all of
    /// [`P2P_WIDTH`], within that width of its initial value and inside
    /// the limits) along a minimum-jerk profile timed so that the joint
    /// moving furthest peaks at 85–100 % of
    /// [`P2P_PEAK_SPEED`]; again and again. The fingers move as with
    /// sinusoids; the arms do not cross on purpose.
    PointToPoint,
}

impl RobotMotionLaw {
    /// Every law, in flag order.
    pub const ALL: [RobotMotionLaw; 2] = [RobotMotionLaw::Sinusoids, RobotMotionLaw::PointToPoint];

    /// The name used in flags and files.
    pub fn name(self) -> &'static str {
        match self {
            RobotMotionLaw::Sinusoids => "sinusoids",
            RobotMotionLaw::PointToPoint => "point-to-point",
        }
    }
}

impl std::fmt::Display for RobotMotionLaw {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for RobotMotionLaw {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|m| m.name() == s.trim())
            .ok_or_else(|| format!("unknown motion {s:?} (expected sinusoids or point-to-point)"))
    }
}

/// Clearance kept between the free boxes of a mixed scene and the robot's
/// nearest point, metres (on top of the largest box's half-diagonal).
pub const ROBOT_CLEARANCE: f64 = 0.02;

/// What to simulate. [`RobotSimConfig::default`] is 90 frames at 30 Hz, a
/// Kinect v1 camera, a wall and a table, Kinect artefacts on, joints at most
/// 90°/s (fingers 180°/s), the arms crossing, no free boxes, seed 0.
#[derive(Debug, Clone)]
pub struct RobotSimConfig {
    /// Number of frames (≥ 1).
    pub frames: usize,
    /// Seed of every random choice (joint motion, sensor noise).
    pub seed: u64,
    /// Frame rate, Hz: frame `i` is at time `i / fps`.
    pub fps: f64,
    /// The camera.
    pub camera: Camera,
    /// Put a table under the robot (its top is the root's z = 0 plane).
    pub table: bool,
    /// Sensor model: `Some` passes every frame through `kinect-sim`.
    pub kinect: Option<KinectConfig>,
    /// Metres per PNG unit of the written depth.
    pub depth_scale: f64,
    /// Largest speed of any joint coordinate but finger flexion, rad/s (m/s
    /// for prismatic joints).
    pub max_joint_speed: f64,
    /// Largest speed of a finger flexion coordinate, rad/s.
    pub max_finger_speed: f64,
    /// Swing the arms across each other (needs groups `left_arm` and
    /// `right_arm` with at least two joints each; ignored otherwise).
    pub cross: bool,
    /// Camera-from-root pose overriding the description's (see the module
    /// docs); written to the sequence as the robot's `root_pose`.
    pub root_pose: Option<Isometry3<f64>>,
    /// Free boxes moving in front of the robot (see *Mixed scenes* in the
    /// module docs), named `box0`, `box1`, … in the sequence. 0, the
    /// default, simulates the robot alone.
    pub boxes: usize,
    /// Largest speed of a free box, m/s (as
    /// [`SimConfig::max_speed`](crate::SimConfig::max_speed)).
    pub max_speed: f64,
    /// Largest angular speed of a free box, rad/s (as
    /// [`SimConfig::max_angular_speed`](crate::SimConfig::max_angular_speed)).
    pub max_angular_speed: f64,
    /// Least visible fraction of every free box in every frame, among the
    /// boxes and the statics (as
    /// [`SimConfig::min_visible`](crate::SimConfig::min_visible); the robot
    /// is always behind the boxes, so it never hides one). The robot's
    /// links have no such bound: the boxes may hide them.
    pub min_visible: f64,
    /// How the arm joints move.
    pub motion: RobotMotionLaw,
}

impl Default for RobotSimConfig {
    fn default() -> Self {
        // The free boxes move by the box simulator's defaults.
        let boxes = crate::SimConfig::default();
        RobotSimConfig {
            frames: 90,
            seed: 0,
            fps: 30.0,
            camera: Camera::KINECT_V1,
            table: true,
            kinect: Some(KinectConfig::default()),
            depth_scale: 0.001,
            max_joint_speed: std::f64::consts::FRAC_PI_2,
            max_finger_speed: PI,
            cross: true,
            root_pose: None,
            boxes: 0,
            max_speed: boxes.max_speed,
            max_angular_speed: boxes.max_angular_speed,
            min_visible: boxes.min_visible,
            motion: RobotMotionLaw::Sinusoids,
        }
    }
}

impl RobotSimConfig {
    /// Checks every field; the error names it.
    pub fn validate(&self) -> Result<(), SimError> {
        // The fields shared with the box simulator are checked by its rules.
        self.box_config(crate::layout::DEPTH_RANGE).validate()?;
        for (field, v) in [
            ("max_joint_speed", self.max_joint_speed),
            ("max_finger_speed", self.max_finger_speed),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(SimError::invalid(
                    field,
                    format!("must be finite and > 0, got {v}"),
                ));
            }
        }
        Ok(())
    }
}

impl RobotSimConfig {
    /// The box simulator's configuration of the free boxes, centre depths
    /// in `depth_range` (boxes: at least 1, for validation).
    fn box_config(&self, depth_range: (f64, f64)) -> crate::SimConfig {
        crate::SimConfig {
            boxes: self.boxes.max(1),
            frames: self.frames,
            seed: self.seed,
            fps: self.fps,
            camera: self.camera,
            // The statics are the robot scene's.
            table: false,
            kinect: self.kinect,
            depth_scale: self.depth_scale,
            max_speed: self.max_speed,
            max_angular_speed: self.max_angular_speed,
            min_visible: self.min_visible,
            scenario: crate::Scenario::Default,
            init_error: (0.0, 0.0),
            depth_range,
        }
    }
}

/// Camera-from-root of a camera at `eye` looking at `target` (both in the
/// root frame, z up), level: the camera's z axis points from `eye` to
/// `target`, its x axis (image right) is `z × up`, its y axis points down.
pub fn look_at(eye: Vector3<f64>, target: Vector3<f64>) -> Isometry3<f64> {
    let z = (target - eye).normalize();
    let x = z.cross(&Vector3::z()).normalize();
    let y = z.cross(&x);
    let root_from_camera = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    let camera_from_root = root_from_camera.inverse();
    Isometry3::from_parts(
        Translation3::from(-(camera_from_root * eye)),
        UnitQuaternion::from_rotation_matrix(&camera_from_root),
    )
}

/// The default camera-from-root pose: [`look_at`] from [`DEFAULT_EYE`] to
/// [`DEFAULT_TARGET`].
pub fn default_root_pose() -> Isometry3<f64> {
    look_at(DEFAULT_EYE.into(), DEFAULT_TARGET.into())
}

/// The statics of a robot scene with camera-from-root `root`: a wall
/// [`WALL_BEHIND`] behind the root facing it, and optionally a table whose
/// top is the root's z = 0 plane, 2.4 m wide, from the wall to 1 m in front
/// of the root.
pub fn robot_environment(root: &Isometry3<f64>, table: bool) -> Vec<StaticBox> {
    let thick = 0.2;
    let at = |x: f64, y: f64, z: f64| root * Isometry3::translation(x, y, z);
    let mut set = vec![StaticBox {
        shape: Shape::Box {
            size: [thick, 8.0, 6.0],
        },
        pose: at(-WALL_BEHIND - 0.5 * thick, 0.0, 1.0),
    }];
    if table {
        let (back, front, t) = (-WALL_BEHIND, 1.0, 0.05);
        set.push(StaticBox {
            shape: Shape::Box {
                size: [front - back, 2.4, t],
            },
            pose: at(0.5 * (back + front), 0.0, -0.5 * t),
        });
    }
    set
}

/// The scripted crossing of the two arms (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Crossing {
    /// The left arm's first and second joint coordinates.
    pub left: [usize; 2],
    /// The right arm's.
    pub right: [usize; 2],
    /// The swing's period, seconds.
    pub period: f64,
    /// How far the first joints turn inwards at the crossing, radians.
    pub yaw: f64,
    /// How far the first joints are turned outwards when the arms are
    /// apart (phase 0), radians.
    pub apart: f64,
    /// What the left and the right arm's second joints add at the
    /// crossing, radians.
    pub lean: [f64; 2],
}

impl Crossing {
    /// The arms' coordinates when the robot has groups `left_arm` and
    /// `right_arm` of at least two single-coordinate joints each; the
    /// period is [`CROSS_PERIOD`] or longer, so that the swing's speed stays
    /// within [`CROSS_SPEED_SHARE`] of `max_joint_speed`.
    pub fn of(tree: &robot::KinematicTree, max_joint_speed: f64) -> Option<Self> {
        let first_two = |name: &str| -> Option<[usize; 2]> {
            let g = tree.group(name)?;
            let c: Vec<usize> = g
                .joints
                .iter()
                .filter(|&&j| tree.joint_coordinates(j).len() == 1)
                .map(|&j| tree.joint_coordinates(j).start)
                .take(2)
                .collect();
            (c.len() == 2).then(|| [c[0], c[1]])
        };
        let mut x = Crossing {
            left: first_two("left_arm")?,
            right: first_two("right_arm")?,
            period: CROSS_PERIOD,
            yaw: CROSS_YAW,
            apart: CROSS_APART,
            lean: [-CROSS_LEAN, CROSS_LEAN],
        };
        let share = CROSS_SPEED_SHARE * max_joint_speed;
        if x.speed_bound() > share {
            x.period *= x.speed_bound() / share;
        }
        Some(x)
    }

    /// How far into the crossing the arms are at `t`, 0 (apart) to 1
    /// (crossed).
    pub fn phase(&self, t: f64) -> f64 {
        0.5 - 0.5 * (2.0 * PI * t / self.period).cos()
    }

    /// Adds the crossing swing at `t` to `q`.
    fn apply(&self, t: f64, q: &mut [f64]) {
        let s = self.phase(t);
        // The left arm (at +y) turns inwards with a negative first joint.
        q[self.left[0]] += self.apart - (self.yaw + self.apart) * s;
        q[self.right[0]] -= self.apart - (self.yaw + self.apart) * s;
        q[self.left[1]] += self.lean[0] * s;
        q[self.right[1]] += self.lean[1] * s;
    }

    /// The largest speed the crossing adds to a coordinate, rad/s.
    pub fn speed_bound(&self) -> f64 {
        (self.yaw + self.apart)
            .max(self.lean[0].abs())
            .max(self.lean[1].abs())
            * PI
            / self.period
    }
}

/// Whether coordinate `c` of `tree` is finger flexion (see the module docs).
fn is_finger(tree: &robot::KinematicTree, c: usize) -> bool {
    let joint = tree.coordinate_joints()[c];
    let range = tree.upper_limits()[c] - tree.lower_limits()[c];
    range.is_finite()
        && range <= FINGER_MAX_RANGE
        && tree
            .groups()
            .iter()
            .any(|g| g.name.contains("hand") && g.joints.contains(&joint))
}

/// Whether coordinate `c` belongs to a hand group.
fn is_hand(tree: &robot::KinematicTree, c: usize) -> bool {
    let joint = tree.coordinate_joints()[c];
    tree.groups()
        .iter()
        .any(|g| g.name.contains("hand") && g.joints.contains(&joint))
}

/// The simulated robot scene without images.
#[derive(Debug, Clone)]
pub struct RobotMotion {
    /// The robot, its root pose applied and its initial joints the true
    /// first-frame values.
    pub robot: SequenceRobot,
    /// The wall (first) and the table, if any: rendered, not tracked.
    pub statics: Vec<StaticBox>,
    /// Time of each frame, seconds.
    pub times: Vec<f64>,
    /// Joint values, `[frame][coordinate]`.
    pub joints: Vec<Vec<f64>>,
    /// The crossing, when the arms cross.
    pub crossing: Option<Crossing>,
    /// The free boxes in front of the robot; `None` without
    /// [`RobotSimConfig::boxes`].
    pub boxes: Option<FrontBoxes>,
}

/// The free boxes of a mixed scene (see the module docs).
#[derive(Debug, Clone)]
pub struct FrontBoxes {
    /// Their shapes (`box0`, `box1`, … in the sequence).
    pub shapes: Vec<Shape>,
    /// Camera-from-box poses, `[frame][box]`.
    pub poses: Vec<Vec<Isometry3<f64>>>,
    /// The robot's nearest point over the whole sequence (smallest camera z
    /// of any corner of any of its boxes in any frame), metres.
    pub robot_nearest: f64,
    /// The slab the box centres stay in, (nearest, farthest) camera z,
    /// metres: from [`DEPTH_RANGE`](crate::layout::DEPTH_RANGE)`.0` to
    /// `robot_nearest` less the largest box's half-diagonal
    /// ([`max_half_diagonal`](crate::layout::max_half_diagonal)) and
    /// [`ROBOT_CLEARANCE`].
    pub slab: (f64, f64),
    /// What generating their motion took.
    pub stats: crate::MotionStats,
}

/// The slab in front of a robot whose nearest point is `robot_nearest`
/// metres from the camera (see [`FrontBoxes::slab`]); the error names
/// `boxes` when it is empty.
pub fn front_slab(robot_nearest: f64) -> Result<(f64, f64), SimError> {
    let near = crate::layout::DEPTH_RANGE.0;
    let far = robot_nearest - crate::layout::max_half_diagonal() - ROBOT_CLEARANCE;
    if far > near {
        Ok((near, far))
    } else {
        Err(SimError::invalid(
            "boxes",
            format!(
                "no room for boxes in front of the robot: its nearest point is {robot_nearest:.3} m from the camera, so box centres would have to be nearer than {far:.3} m (its distance less {:.3} m for the largest box and {ROBOT_CLEARANCE} m clearance) but not nearer than {near} m; another seed (or no arm crossing) may leave room",
                crate::layout::max_half_diagonal()
            ),
        ))
    }
}

/// Smallest camera z of any corner of `shape` at `pose`.
fn nearest_z(shape: &Shape, pose: &Isometry3<f64>) -> f64 {
    let h = shape.half_extents();
    let r = pose.rotation.to_rotation_matrix();
    let m = r.matrix();
    pose.translation.z - (m[(2, 0)].abs() * h.x + m[(2, 1)].abs() * h.y + m[(2, 2)].abs() * h.z)
}

/// The RNG seed of the robot's motion for a user seed.
fn motion_seed(seed: u64) -> u64 {
    crate::scene_seed(seed) ^ 0x524f_424f_545f_4d4f
}

/// Generates the robot's joint motion (no rendering); `robot` is the robot
/// as loaded (its `initial_joints` are ignored: the first frame's values
/// replace them). Deterministic for a configuration.
pub fn simulate_robot_motion(
    cfg: &RobotSimConfig,
    robot: &SequenceRobot,
) -> Result<RobotMotion, SimError> {
    let crossing = if cfg.cross && cfg.motion == RobotMotionLaw::Sinusoids {
        Crossing::of(robot.tree(), cfg.max_joint_speed)
    } else {
        None
    };
    generate(cfg, robot, crossing)
}

/// [`simulate_robot_motion`] with a given crossing.
fn generate(
    cfg: &RobotSimConfig,
    robot: &SequenceRobot,
    crossing: Option<Crossing>,
) -> Result<RobotMotion, SimError> {
    cfg.validate()?;
    let tree = robot.tree();
    let root = match cfg.root_pose {
        Some(p) => Some(p),
        None if robot.root_pose_override().is_none()
            && *tree.root_pose() == Isometry3::identity() =>
        {
            Some(default_root_pose())
        }
        None => robot.root_pose_override().copied(),
    };
    let robot = robot.clone().with_root_pose(root);
    let tree = robot.tree();
    let mut rng = ChaCha8Rng::seed_from_u64(motion_seed(cfg.seed));
    let initial = tree.initial_q();
    let motions: Vec<JointMotion> = (0..tree.dof())
        .map(|c| {
            let (lo, hi) = (tree.lower_limits()[c], tree.upper_limits()[c]);
            let crossed = crossing.is_some_and(|x| x.left.contains(&c) || x.right.contains(&c));
            let mut max_speed = cfg.max_joint_speed;
            if crossed {
                let x = crossing.map_or(0.0, |x| x.speed_bound());
                max_speed -= x;
            }
            let (centre, half, freq, gain) = if is_finger(tree, c) {
                max_speed = cfg.max_finger_speed;
                let (c, h) = sub_range(lo, hi, 0.5 * (lo + hi), hi - lo, LIMIT_MARGIN);
                (c, h, FINGER_FREQ, FINGER_GAIN)
            } else {
                let width = if is_hand(tree, c) {
                    SPREAD_WIDTH
                } else {
                    ARM_WIDTH
                };
                let (c, h) = sub_range(lo, hi, initial[c], width, LIMIT_MARGIN);
                (c, h, ARM_FREQ, 0.0)
            };
            JointMotion::new(&mut rng, centre, half, freq, gain, max_speed)
        })
        .collect();
    let times: Vec<f64> = (0..cfg.frames).map(|i| i as f64 / cfg.fps).collect();
    let moves = match cfg.motion {
        RobotMotionLaw::Sinusoids => None,
        RobotMotionLaw::PointToPoint => Some(point_to_point(
            tree,
            initial,
            cfg.max_joint_speed,
            times.last().copied().unwrap_or(0.0),
            &mut rng,
        )),
    };
    let joints: Vec<Vec<f64>> = times
        .iter()
        .map(|&t| {
            let mut q: Vec<f64> = motions.iter().map(|m| m.value(t)).collect();
            if let Some(moves) = &moves {
                for m in moves {
                    m.apply(t, &mut q);
                }
            }
            if let Some(x) = &crossing {
                x.apply(t, &mut q);
                tree.clamp_to_limits(&mut q);
            }
            q
        })
        .collect();
    let statics = robot_environment(tree.root_pose(), cfg.table);
    let robot = robot.with_initial_joints(joints[0].clone());
    let mut motion = RobotMotion {
        robot,
        statics,
        times,
        joints,
        crossing,
        boxes: None,
    };
    if cfg.boxes > 0 {
        motion.boxes = Some(motion.front_boxes(cfg)?);
    }
    Ok(motion)
}

/// One group's point-to-point moves ([`RobotMotionLaw::PointToPoint`]):
/// the waypoints of its coordinates and the moves' start times and
/// durations.
#[derive(Debug, Clone)]
struct GroupMoves {
    coords: Vec<usize>,
    /// `waypoints[k]`: the group's values before move k (the last one after
    /// the last move).
    waypoints: Vec<Vec<f64>>,
    /// `(start, duration)` of move k, seconds.
    timing: Vec<(f64, f64)>,
}

impl GroupMoves {
    /// Sets the group's coordinates of `q` at time `t`.
    fn apply(&self, t: f64, q: &mut [f64]) {
        // The last move started by `t` (or the start).
        let k = self.timing.partition_point(|&(start, _)| start <= t);
        let (from, to, s) = match k {
            0 => (&self.waypoints[0], &self.waypoints[0], 0.0),
            k => {
                let (start, dur) = self.timing[k - 1];
                let tau = ((t - start) / dur).clamp(0.0, 1.0);
                // Minimum jerk: 10τ³ − 15τ⁴ + 6τ⁵.
                let s = tau * tau * tau * (10.0 + tau * (-15.0 + 6.0 * tau));
                (&self.waypoints[k - 1], &self.waypoints[k], s)
            }
        };
        for (i, &c) in self.coords.iter().enumerate() {
            q[c] = from[i] + (to[i] - from[i]) * s;
        }
    }
}

/// The point-to-point moves of every arm coordinate (every coordinate that
/// is not a hand's) up to time `end`, grouped by the robot file's groups
/// (a coordinate in no group moves on its own).
fn point_to_point(
    tree: &robot::KinematicTree,
    initial: &[f64],
    max_joint_speed: f64,
    end: f64,
    rng: &mut ChaCha8Rng,
) -> Vec<GroupMoves> {
    use rand::RngExt as _;
    let mut taken = vec![false; tree.dof()];
    let mut groups: Vec<Vec<usize>> = Vec::new();
    for g in tree.groups() {
        if g.name.contains("hand") {
            for &c in &g.coordinates {
                taken[c] = true;
            }
            continue;
        }
        let cs: Vec<usize> = g
            .coordinates
            .iter()
            .copied()
            .filter(|&c| !std::mem::replace(&mut taken[c], true))
            .collect();
        if !cs.is_empty() {
            groups.push(cs);
        }
    }
    groups.extend((0..tree.dof()).filter(|&c| !taken[c]).map(|c| vec![c]));
    let peak = P2P_PEAK_SPEED.min(max_joint_speed);
    groups
        .into_iter()
        .map(|coords| {
            let ranges: Vec<(f64, f64)> = coords
                .iter()
                .map(|&c| {
                    let (lo, hi) = (tree.lower_limits()[c], tree.upper_limits()[c]);
                    sub_range(lo, hi, initial[c], P2P_WIDTH, LIMIT_MARGIN)
                })
                .collect();
            let mut here: Vec<f64> = coords
                .iter()
                .zip(&ranges)
                .map(|(&c, &(m, h))| initial[c].clamp(m - h, m + h))
                .collect();
            let mut moves = GroupMoves {
                coords,
                waypoints: vec![here.clone()],
                timing: Vec::new(),
            };
            let mut t = 0.0;
            while t <= end {
                t += rng.random_range(P2P_DWELL.0..P2P_DWELL.1);
                // Every joint moves by a similar amount (half to all of the
                // width), the way that stays inside its range.
                let target: Vec<f64> = ranges
                    .iter()
                    .zip(&here)
                    .map(|(&(m, h), &x)| {
                        let d = h * rng.random_range(0.5..1.0);
                        let d = if rng.random_range(0.0..1.0) < 0.5 {
                            d
                        } else {
                            -d
                        };
                        if (x + d - m).abs() <= h {
                            x + d
                        } else {
                            (x - d).clamp(m - h, m + h)
                        }
                    })
                    .collect();
                let far = here
                    .iter()
                    .zip(&target)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max);
                let speed = peak * rng.random_range(0.85..1.0);
                // Minimum jerk peaks at 1.875 × the mean speed.
                let dur = (1.875 * far / speed).max(0.2);
                moves.timing.push((t, dur));
                moves.waypoints.push(target.clone());
                here = target;
                t += dur;
            }
            moves
        })
        .collect()
}

/// The RNG seed of the free boxes of a mixed scene for a user seed.
fn boxes_seed(seed: u64) -> u64 {
    crate::scene_seed(seed) ^ 0x424f_5845_535f_494e
}

/// One joint coordinate's motion in a sequence.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointStats {
    /// The coordinate's name.
    pub name: String,
    /// Smallest and largest value, radians (metres for prismatic joints).
    pub range: (f64, f64),
    /// Its limits.
    pub limits: (f64, f64),
    /// Speed between frames, degrees (or mm) per second.
    pub speed_dps: Percentiles,
}

/// How much of one link the camera sees over a sequence.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LinkStats {
    /// The link's name.
    pub name: String,
    /// Mean over frames of the link's visible fraction (the mean of its
    /// boxes' visible fractions; see [`crate::visibility`]).
    pub visible_mean: f64,
    /// Smallest visible fraction over the frames.
    pub visible_min: f64,
}

/// The statistics a simulated robot sequence records about itself
/// (`stats.ron` beside `sequence.ron`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobotStats {
    /// The robot's name.
    pub robot: String,
    /// Frames.
    pub frames: usize,
    /// Speed of every joint coordinate between frames, degrees per second.
    pub joint_speed_dps: Percentiles,
    /// Per coordinate.
    pub joints: Vec<JointStats>,
    /// Frames in which the palms are crossed (the left palm left of the
    /// right one in the image), when the robot has points
    /// `left_palm_centre` and `right_palm_centre`.
    pub crossed_frames: Option<usize>,
    /// Frames in which a box of one arm touches or enters a box of the
    /// other (groups `left_arm`/`left_hand` against `right_arm`/`right_hand`).
    pub arm_contact_frames: Option<usize>,
    /// Per link with boxes, in link order. In a mixed scene the free boxes
    /// count as occluders.
    pub links: Vec<LinkStats>,
    /// The free boxes of a mixed scene (absent without them).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub boxes: Option<FrontBoxStats>,
}

/// What the free boxes of a mixed scene did (`boxes` in a robot
/// sequence's `stats.ron`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrontBoxStats {
    /// The robot's nearest point over the sequence, metres from the camera
    /// ([`FrontBoxes::robot_nearest`]).
    pub robot_nearest_m: f64,
    /// The slab the box centres stay in, (nearest, farthest) camera z,
    /// metres ([`FrontBoxes::slab`]).
    pub depth_slab_m: (f64, f64),
    /// Box steps tried (see [`crate::MotionStats`]).
    pub steps_tried: u64,
    /// Steps rejected for a collision (box, wall or table) or for leaving
    /// the slab or the image.
    pub rejected_collision: u64,
    /// Steps rejected because some box would have been less than
    /// [`RobotSimConfig::min_visible`] visible.
    pub rejected_visibility: u64,
    /// Box-frames in which a box stayed put.
    pub held: u64,
    /// Speed over every box and frame, m/s.
    pub speed_mps: Percentiles,
    /// Angular speed over every box and frame, degrees per second.
    pub angular_speed_dps: Percentiles,
    /// Share of box-frames less than 30 % visible.
    pub share_below_30: f64,
    /// Per box, as in a box sequence's `stats.ron` (visible fractions among
    /// the boxes and the statics; the robot is behind them all).
    pub per_box: Vec<crate::scenario::BoxStats>,
}

impl FrontBoxStats {
    /// Measures `b` among `statics` seen by `camera` (downsampled as in
    /// [`crate::visibility`]).
    fn measure(
        b: &FrontBoxes,
        camera: &Camera,
        statics: &[StaticBox],
        times: &[f64],
    ) -> Result<Self, SimError> {
        let m = crate::scenario::measure(
            crate::Scenario::Default,
            camera,
            &b.shapes,
            statics,
            times,
            &b.poses,
        )?;
        Ok(FrontBoxStats {
            robot_nearest_m: b.robot_nearest,
            depth_slab_m: b.slab,
            steps_tried: b.stats.steps_tried,
            rejected_collision: b.stats.rejected_collision,
            rejected_visibility: b.stats.rejected_visibility,
            held: b.stats.held,
            speed_mps: m.speed_mps,
            angular_speed_dps: m.angular_speed_dps,
            share_below_30: m.share_below_30,
            per_box: m.boxes,
        })
    }
}

impl RobotMotion {
    /// The robot's nearest point over the sequence: the smallest camera z of
    /// any corner of any of its boxes in any frame, metres.
    pub fn nearest_depth(&self) -> f64 {
        let shapes = self.robot.tree().shapes();
        (0..self.joints.len())
            .flat_map(|f| {
                let poses = self.box_poses(f);
                shapes
                    .iter()
                    .zip(poses)
                    .map(|(s, p)| nearest_z(s, &p))
                    .collect::<Vec<_>>()
            })
            .fold(f64::INFINITY, f64::min)
    }

    /// Places and moves `cfg.boxes` free boxes in the slab in front of the
    /// robot by the box simulator's rules, among this scene's statics.
    fn front_boxes(&self, cfg: &RobotSimConfig) -> Result<FrontBoxes, SimError> {
        let box_names = (0..cfg.boxes).map(|i| format!("box{i}"));
        if let Some(name) = box_names.into_iter().find(|n| n == self.robot.name()) {
            return Err(SimError::invalid(
                "boxes",
                format!("the robot is called \"{name}\", like one of the boxes; rename it"),
            ));
        }
        let robot_nearest = self.nearest_depth();
        let slab = front_slab(robot_nearest)?;
        let bc = cfg.box_config(slab);
        bc.validate()?;
        let mut rng = ChaCha8Rng::seed_from_u64(boxes_seed(cfg.seed));
        let (shapes, poses, stats) =
            crate::free_box_motion(&mut rng, &bc, &self.statics, &self.times)?;
        Ok(FrontBoxes {
            shapes,
            poses,
            robot_nearest,
            slab,
            stats,
        })
    }

    /// Camera-from-link poses in frame `f`.
    pub fn link_poses(&self, f: usize) -> Vec<Isometry3<f64>> {
        // The joint vectors have the tree's length by construction.
        self.robot
            .tree()
            .link_poses(&self.joints[f])
            .unwrap_or_else(|_| self.robot.tree().pose_buffer())
    }

    /// Camera-from-box poses of the robot in frame `f`.
    pub fn box_poses(&self, f: usize) -> Vec<Isometry3<f64>> {
        let tree = self.robot.tree();
        let mut out = vec![Isometry3::identity(); tree.boxes().len()];
        // Lengths match by construction.
        let _ = tree.box_poses(&self.link_poses(f), &mut out);
        out
    }

    /// Shapes of everything rendered: the robot's boxes, the free boxes (if
    /// any), then the statics.
    pub fn render_shapes(&self) -> Vec<Shape> {
        let mut s = self.robot.tree().shapes();
        if let Some(b) = &self.boxes {
            s.extend(b.shapes.iter().copied());
        }
        s.extend(self.statics.iter().map(|b| b.shape));
        s
    }

    /// Poses of everything rendered in frame `f`, in [`render_shapes`](Self::render_shapes) order.
    pub fn render_poses(&self, f: usize) -> Vec<Isometry3<f64>> {
        let mut p = self.box_poses(f);
        if let Some(b) = &self.boxes {
            p.extend(b.poses[f].iter().copied());
        }
        p.extend(self.statics.iter().map(|b| b.pose));
        p
    }

    /// Camera-frame position of the named point `name` in frame `f`.
    pub fn point(&self, name: &str, f: usize) -> Option<Point3<f64>> {
        let tree = self.robot.tree();
        let k = tree.point_index(name)?;
        tree.point_position(k, &self.link_poses(f)).ok()
    }

    /// Whether the palms are crossed in frame `f` (`None` without the
    /// points `left_palm_centre` and `right_palm_centre`).
    pub fn palms_crossed(&self, f: usize) -> Option<bool> {
        let l = self.point("left_palm_centre", f)?;
        let r = self.point("right_palm_centre", f)?;
        // The robot faces the camera: its left hand is on the image right.
        Some(l.x < r.x)
    }

    /// The boxes of each arm (groups `left_*` and `right_*`): box indices.
    fn arm_boxes(&self) -> Option<(Vec<usize>, Vec<usize>)> {
        let tree = self.robot.tree();
        let side = |prefix: &str| -> Vec<usize> {
            let mut boxes = Vec::new();
            for g in tree.groups().iter().filter(|g| g.name.starts_with(prefix)) {
                for &j in &g.joints {
                    boxes.extend(tree.joint_moved_boxes(j).iter().flat_map(|r| r.clone()));
                }
            }
            boxes.sort_unstable();
            boxes.dedup();
            boxes
        };
        let (l, r) = (side("left_"), side("right_"));
        (!l.is_empty() && !r.is_empty()).then_some((l, r))
    }

    /// Whether a box of one arm touches or enters a box of the other in
    /// frame `f` (`None` without `left_*` and `right_*` groups).
    pub fn arms_touch(&self, f: usize) -> Option<bool> {
        let (l, r) = self.arm_boxes()?;
        let boxes = self.robot.tree().boxes();
        let poses = self.box_poses(f);
        Some(l.iter().any(|&a| {
            r.iter().any(|&b| {
                crate::collision::boxes_intersect(
                    &boxes[a].shape,
                    &poses[a],
                    &boxes[b].shape,
                    &poses[b],
                    0.0,
                )
            })
        }))
    }

    /// The sequence metadata: the free boxes (objects `box0`, `box1`, …,
    /// their true first poses as initial poses and their ground truth) if
    /// any, the robot (initial joints = the first frame's) and the
    /// ground-truth joints.
    pub fn meta(&self, camera: Camera, depth_scale: f64) -> SequenceMeta {
        let (objects, initial_poses, ground_truth) = match &self.boxes {
            None => (Vec::new(), Vec::new(), None),
            Some(b) => (
                b.shapes
                    .iter()
                    .enumerate()
                    .map(|(i, s)| sequence::ObjectDef {
                        name: format!("box{i}"),
                        shape: *s,
                    })
                    .collect(),
                b.poses[0].clone(),
                Some(b.poses.clone()),
            ),
        };
        SequenceMeta {
            camera,
            depth_scale,
            objects,
            times: self.times.clone(),
            initial_poses,
            ground_truth,
            robots: vec![self.robot.clone()],
            ground_truth_joints: Some(self.joints.iter().map(|q| vec![q.clone()]).collect()),
        }
    }

    /// The sequence's statistics, visible fractions measured with `camera`
    /// downsampled as in [`crate::visibility`].
    pub fn measure(&self, camera: &Camera) -> Result<RobotStats, SimError> {
        let tree = self.robot.tree();
        let dt: Vec<f64> = self.times.windows(2).map(|w| w[1] - w[0]).collect();
        let speeds = |c: usize| -> Vec<f64> {
            (1..self.joints.len())
                .map(|f| (self.joints[f][c] - self.joints[f - 1][c]).abs() / dt[f - 1])
                .map(f64::to_degrees)
                .collect()
        };
        let all: Vec<f64> = (0..tree.dof()).flat_map(speeds).collect();
        let joints = (0..tree.dof())
            .map(|c| {
                let v = self.joints.iter().map(|q| q[c]);
                JointStats {
                    name: tree.coordinate_names()[c].clone(),
                    range: (
                        v.clone().fold(f64::INFINITY, f64::min),
                        v.fold(f64::NEG_INFINITY, f64::max),
                    ),
                    limits: (tree.lower_limits()[c], tree.upper_limits()[c]),
                    speed_dps: Percentiles::of(&speeds(c)),
                }
            })
            .collect();
        let frames = self.joints.len();
        let crossed_frames = (0..frames)
            .map(|f| self.palms_crossed(f))
            .try_fold(0, |n, c| c.map(|c| n + usize::from(c)));
        let arm_contact_frames = (0..frames)
            .map(|f| self.arms_touch(f))
            .try_fold(0, |n, c| c.map(|c| n + usize::from(c)));
        let mut check =
            VisibilityCheck::reduced(camera).map_err(|e| SimError::Render(e.to_string()))?;
        let statics = crate::layout::posed(&self.statics);
        let shapes = tree.shapes();
        let mut sums = vec![(0.0, f64::INFINITY); tree.links().len()];
        for f in 0..frames {
            let scene: Vec<_> = shapes.iter().copied().zip(self.box_poses(f)).collect();
            // The free boxes occlude the links like the statics do.
            let mut occluders = statics.clone();
            if let Some(b) = &self.boxes {
                occluders.extend(b.shapes.iter().copied().zip(b.poses[f].iter().copied()));
            }
            let fr = check.fractions(&scene, &occluders);
            for (l, link) in tree.links().iter().enumerate() {
                if link.boxes.is_empty() {
                    continue;
                }
                let v = fr[link.boxes.clone()].iter().sum::<f64>() / link.boxes.len() as f64;
                sums[l] = (sums[l].0 + v, sums[l].1.min(v));
            }
        }
        let links = tree
            .links()
            .iter()
            .zip(&sums)
            .filter(|(l, _)| !l.boxes.is_empty())
            .map(|(l, &(sum, min))| LinkStats {
                name: l.name.clone(),
                visible_mean: sum / frames as f64,
                visible_min: min,
            })
            .collect();
        let boxes = match &self.boxes {
            None => None,
            Some(b) => Some(FrontBoxStats::measure(
                b,
                camera,
                &self.statics,
                &self.times,
            )?),
        };
        Ok(RobotStats {
            robot: self.robot.name().to_string(),
            frames,
            joint_speed_dps: Percentiles::of(&all),
            joints,
            crossed_frames,
            arm_contact_frames,
            links,
            boxes,
        })
    }

    /// What rendering its frames takes.
    fn job<'a>(&'a self, cfg: &'a RobotSimConfig) -> RenderJob<'a> {
        RenderJob {
            camera: cfg.camera,
            kinect: cfg.kinect.as_ref(),
            seed: cfg.seed,
            frames: self.times.len(),
            shapes: self.render_shapes(),
            poses: Box::new(move |f| self.render_poses(f)),
        }
    }
}

/// Simulates a robot sequence in memory (for tests and experiments); equal,
/// frame for frame, to what [`simulate_robot_sequence`] writes.
pub fn simulate_robot_in_memory(
    cfg: &RobotSimConfig,
    robot: &SequenceRobot,
    progress: Progress<'_>,
) -> Result<Sequence, SimError> {
    let motion = simulate_robot_motion(cfg, robot)?;
    let depths = crate::render_in_memory(&motion.job(cfg), progress)?;
    Ok(Sequence::in_memory(
        motion.meta(cfg.camera, cfg.depth_scale),
        &depths,
    )?)
}

/// Simulates a robot sequence and writes it to `out_dir`: the depth frames,
/// the robot's description (copied verbatim), `stats.ron`
/// ([`RobotStats`]), then `sequence.ron` last. Returns it as loaded back.
pub fn simulate_robot_sequence(
    cfg: &RobotSimConfig,
    robot: &SequenceRobot,
    out_dir: &Path,
    progress: Progress<'_>,
) -> Result<Sequence, SimError> {
    let motion = simulate_robot_motion(cfg, robot)?;
    let writer = SequenceWriter::create(out_dir, cfg.camera, cfg.depth_scale)?;
    crate::render_all(&motion.job(cfg), progress, |f, depth| {
        Ok(writer.write_frame(f, &depth)?)
    })?;
    crate::write_stats(out_dir, &motion.measure(&cfg.camera)?)?;
    Ok(writer.finish(&motion.meta(cfg.camera, cfg.depth_scale))?)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn two_arm() -> SequenceRobot {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/robots/two_arm.ron");
        SequenceRobot::from_file("two_arm", &path, None, Vec::new()).unwrap()
    }

    fn cfg(frames: usize, seed: u64) -> RobotSimConfig {
        RobotSimConfig {
            frames,
            seed,
            ..RobotSimConfig::default()
        }
    }

    /// The finger-flexion coordinates of the two-arm robot.
    fn fingers(tree: &robot::KinematicTree) -> Vec<usize> {
        (0..tree.dof()).filter(|&c| is_finger(tree, c)).collect()
    }

    #[test]
    fn point_to_point_moves_stay_within_their_speed_and_limits() {
        let robot = two_arm();
        let tree = robot.tree().clone();
        let fingers = fingers(&tree);
        for seed in 0..3 {
            let c = RobotSimConfig {
                motion: RobotMotionLaw::PointToPoint,
                ..cfg(240, seed)
            };
            let m = simulate_robot_motion(&c, &robot).unwrap();
            assert!(m.crossing.is_none(), "no crossing swing");
            let again = simulate_robot_motion(&c, &robot).unwrap();
            assert_eq!(m.joints, again.joints, "deterministic");
            // The fingers move exactly as with sinusoids.
            let sin = simulate_robot_motion(&cfg(240, seed), &robot).unwrap();
            let dt = 1.0 / c.fps;
            let mut speeds = Vec::new();
            for (f, q) in m.joints.iter().enumerate() {
                assert!(tree.within_limits(q), "seed {seed} frame {f}: {q:?}");
                for &k in &fingers {
                    assert_eq!(q[k], sin.joints[f][k]);
                }
                if f > 0 {
                    for k in (0..tree.dof()).filter(|k| !is_hand(&tree, *k)) {
                        speeds.push((q[k] - m.joints[f - 1][k]).abs() / dt);
                    }
                }
            }
            speeds.sort_by(f64::total_cmp);
            let max = speeds.last().copied().unwrap();
            let median = speeds[speeds.len() / 2];
            // Frame differences undershoot the peak speed, never exceed it.
            assert!(max <= P2P_PEAK_SPEED * 1.001, "seed {seed}: {max}");
            assert!(max > 0.8 * P2P_PEAK_SPEED, "seed {seed}: {max}");
            // Moving most of the time: a median of 10–35°/s.
            assert!(
                (10f64.to_radians()..35f64.to_radians()).contains(&median),
                "seed {seed}: median {}°/s",
                median.to_degrees()
            );
        }
    }

    #[test]
    fn joints_stay_within_limits_and_move_smoothly() {
        let robot = two_arm();
        let tree = robot.tree().clone();
        for seed in 0..4 {
            let c = cfg(300, seed);
            let m = simulate_robot_motion(&c, &robot).unwrap();
            assert_eq!(m.joints.len(), 300);
            let dt = 1.0 / c.fps;
            let fingers = fingers(&tree);
            let mut fastest: f64 = 0.0;
            for (f, q) in m.joints.iter().enumerate() {
                assert!(tree.within_limits(q), "seed {seed} frame {f}: {q:?}");
                if f > 0 {
                    for (k, (a, b)) in m.joints[f - 1].iter().zip(q).enumerate() {
                        let v = (b - a).abs() / dt;
                        if fingers.contains(&k) {
                            assert!(v <= c.max_finger_speed + 1e-9, "{v}");
                        } else {
                            fastest = fastest.max(v);
                        }
                    }
                }
            }
            assert!(fastest <= c.max_joint_speed + 1e-9, "{fastest}");
            // Not frozen: the fastest joint gets near the bound.
            assert!(fastest > 0.4 * c.max_joint_speed, "{fastest}");
            // Every coordinate moves, independently: no two alike.
            for c1 in 0..tree.dof() {
                let v: Vec<f64> = m.joints.iter().map(|q| q[c1]).collect();
                let span = v.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
                    - v.iter().cloned().fold(f64::INFINITY, f64::min);
                assert!(span > 0.05, "coordinate {c1} spans {span}");
            }
        }
        // Slower when asked.
        let slow = RobotSimConfig {
            max_joint_speed: 0.3,
            max_finger_speed: 0.3,
            ..cfg(200, 1)
        };
        let st = simulate_robot_motion(&slow, &robot)
            .unwrap()
            .measure(&Camera::KINECT_V1.downsample(4))
            .unwrap();
        assert!(
            st.joint_speed_dps.max <= 0.3f64.to_degrees() + 1e-6,
            "{:?}",
            st.joint_speed_dps
        );
    }

    #[test]
    fn fingers_open_and_close() {
        let robot = two_arm();
        let tree = robot.tree().clone();
        let f = fingers(&tree);
        assert_eq!(f.len(), 12, "3 fingers × (inner, outer) × 2 hands");
        for seed in 0..3 {
            let m = simulate_robot_motion(&cfg(240, seed), &robot).unwrap();
            for &c in &f {
                let range = tree.upper_limits()[c] - tree.lower_limits()[c];
                let v: Vec<f64> = m.joints.iter().map(|q| q[c]).collect();
                // Closing then opening (or the reverse) by at least a
                // quarter of the range each way within 8 s.
                let (mut lo, mut hi) = (v[0], v[0]);
                let (mut rise, mut fall) = (0.0f64, 0.0f64);
                for &x in &v {
                    lo = lo.min(x);
                    hi = hi.max(x);
                    rise = rise.max(x - lo);
                    fall = fall.max(hi - x);
                }
                assert!(
                    rise > 0.25 * range && fall > 0.25 * range,
                    "seed {seed} {}: rise {rise:.2} fall {fall:.2} of {range:.2}",
                    tree.coordinate_names()[c]
                );
            }
        }
    }

    #[test]
    fn the_arms_cross_and_one_hides_the_other() {
        let robot = two_arm();
        let camera = Camera::KINECT_V1.downsample(4);
        for seed in 0..3 {
            let m = simulate_robot_motion(&cfg(90, seed), &robot).unwrap();
            assert_eq!(
                m.palms_crossed(0),
                Some(false),
                "seed {seed} starts crossed"
            );
            let crossed: Vec<usize> = (0..90)
                .filter(|&f| m.palms_crossed(f) == Some(true))
                .collect();
            assert!(crossed.len() >= 10, "seed {seed}: crossed in {crossed:?}");
            // In the middle of the crossing the hands pass each other well
            // apart (at different heights)...
            let f = crossed[crossed.len() / 2];
            let l = m.point("left_palm_centre", f).unwrap();
            let r = m.point("right_palm_centre", f).unwrap();
            assert!((r - l).norm() > 0.15, "seed {seed}: right {r} left {l}");
            // ...and one arm hides a good part of the other's hand or forearm.
            let st = m.measure(&camera).unwrap();
            let at0 = {
                let m0 = simulate_robot_motion(&cfg(1, seed), &robot).unwrap();
                m0.measure(&camera).unwrap()
            };
            let vis = |s: &RobotStats, name: &str| {
                s.links.iter().find(|l| l.name == name).unwrap().visible_min
            };
            let hidden = ["left_palm", "left_link4", "right_palm", "right_link4"]
                .iter()
                .any(|l| vis(&st, l) < vis(&at0, l) - 0.2);
            assert!(
                hidden,
                "seed {seed}: no arm is ever hidden more than at the start"
            );
            assert_eq!(st.crossed_frames, Some(crossed.len()));
            // The arms are boxes that do not avoid each other; they rarely touch.
            assert!(
                st.arm_contact_frames.unwrap() <= 15,
                "{:?}",
                st.arm_contact_frames
            );
        }
        // Without the crossing they stay apart.
        let apart = RobotSimConfig {
            cross: false,
            ..cfg(90, 0)
        };
        let m = simulate_robot_motion(&apart, &robot).unwrap();
        assert!(m.crossing.is_none());
    }

    #[test]
    fn deterministic_for_a_seed() {
        let robot = two_arm();
        let c = RobotSimConfig {
            camera: Camera::KINECT_V1.downsample(8),
            kinect: None,
            ..cfg(4, 7)
        };
        let a = simulate_robot_in_memory(&c, &robot, &|_, _| {}).unwrap();
        let b = simulate_robot_in_memory(&c, &robot, &|_, _| {}).unwrap();
        assert_eq!(a.ground_truth_joints(), b.ground_truth_joints());
        for f in 0..4 {
            assert_eq!(a.load_frame_raw(f).unwrap(), b.load_frame_raw(f).unwrap());
        }
        let other = simulate_robot_motion(&cfg(4, 8), &robot).unwrap();
        assert_ne!(
            other.joints,
            a.ground_truth_joints()
                .unwrap()
                .iter()
                .map(|r| r[0].clone())
                .collect::<Vec<_>>()
        );
        // The robot covers a good part of the image.
        let d = a.load_frame(0).unwrap();
        let near = d.iter().filter(|&&z| z < 2.4).count();
        assert!(near > d.len() / 10, "{near} of {}", d.len());
    }

    #[test]
    fn written_sequences_load_with_their_robot_and_stats() {
        let robot = two_arm();
        let dir = tempfile::tempdir().unwrap();
        let c = RobotSimConfig {
            camera: Camera::KINECT_V1.downsample(4),
            ..cfg(3, 2)
        };
        let seq = simulate_robot_sequence(&c, &robot, dir.path(), &|_, _| {}).unwrap();
        let back = Sequence::load(dir.path()).unwrap();
        assert_eq!(back.robots().len(), 1);
        let r = &back.robots()[0];
        assert_eq!(
            (r.name(), r.description_file(), r.dof()),
            ("two_arm", "two_arm.ron", 30)
        );
        assert!(
            r.root_pose_override().is_none(),
            "two_arm.ron has its own root pose"
        );
        let gt = back.ground_truth_joints().unwrap();
        assert_eq!(gt.len(), 3);
        assert_eq!(r.initial_joints(), gt[0][0].as_slice());
        assert_eq!(seq.ground_truth_joints(), back.ground_truth_joints());
        assert!(dir.path().join("two_arm.ron").is_file());
        let stats: RobotStats =
            ron::from_str(&std::fs::read_to_string(dir.path().join(crate::STATS_FILE)).unwrap())
                .unwrap();
        assert_eq!(stats.frames, 3);
        assert_eq!(stats.joints.len(), 30);
        assert_eq!(
            stats.links.len(),
            36,
            "every link but the world frame has boxes"
        );
        assert!(stats.links.iter().any(|l| l.visible_mean > 0.5));
    }

    #[test]
    fn the_default_view_is_the_shipped_one_and_urdf_robots_get_it() {
        let robot = two_arm();
        let d = default_root_pose();
        let shipped = robot.tree().root_pose();
        assert!(
            (d.translation.vector - shipped.translation.vector).norm() < 1e-6,
            "{d} vs {shipped}"
        );
        assert!(d.rotation.angle_to(&shipped.rotation) < 1e-6);
        let urdf =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/robots/three_link.urdf");
        let r = SequenceRobot::from_file("three_link", &urdf, None, Vec::new()).unwrap();
        let m = simulate_robot_motion(&cfg(30, 0), &r).unwrap();
        assert_eq!(m.robot.root_pose_override(), Some(&d));
        assert!(m.crossing.is_none());
        assert!(m.joints.iter().all(|q| m.robot.tree().within_limits(q)));
    }

    fn mixed(boxes: usize, frames: usize, seed: u64) -> RobotSimConfig {
        RobotSimConfig {
            boxes,
            ..cfg(frames, seed)
        }
    }

    #[test]
    fn free_boxes_stay_apart_and_in_front_of_the_robot() {
        let robot = two_arm();
        let h = crate::layout::max_half_diagonal();
        for seed in 0..3 {
            let c = mixed(5, 90, seed);
            let m = simulate_robot_motion(&c, &robot).unwrap();
            let b = m.boxes.as_ref().unwrap();
            assert_eq!(b.shapes.len(), 5);
            assert_eq!(b.poses.len(), 90);
            assert!(
                b.slab.0 == crate::layout::DEPTH_RANGE.0
                    && (b.slab.1 - (b.robot_nearest - h - ROBOT_CLEARANCE)).abs() < 1e-12
                    && b.slab.1 > b.slab.0,
                "{:?}",
                b.slab
            );
            // The robot moves as without boxes.
            let alone = simulate_robot_motion(&cfg(90, seed), &robot).unwrap();
            assert_eq!(m.joints, alone.joints);
            assert!(alone.boxes.is_none());
            let tree = m.robot.tree();
            let dt = 1.0 / c.fps;
            let mut moved = 0.0;
            for f in 0..90 {
                let robot_boxes = m.box_poses(f);
                let robot_near = tree
                    .shapes()
                    .iter()
                    .zip(&robot_boxes)
                    .map(|(s, p)| nearest_z(s, p))
                    .fold(f64::INFINITY, f64::min);
                assert!(robot_near >= b.robot_nearest - 1e-12);
                for (i, (s, p)) in b.shapes.iter().zip(&b.poses[f]).enumerate() {
                    let z = p.translation.z;
                    assert!(b.slab.0 <= z && z <= b.slab.1, "frame {f} box {i}: z {z}");
                    // Its farthest corner keeps the clearance from the
                    // robot's nearest point in this frame.
                    let far = 2.0 * z - nearest_z(s, p);
                    assert!(
                        far + ROBOT_CLEARANCE <= robot_near + 1e-9,
                        "frame {f} box {i}: reaches {far}, robot at {robot_near}"
                    );
                    for (rs, rp) in tree.shapes().iter().zip(&robot_boxes) {
                        assert!(
                            !crate::collision::boxes_intersect(s, p, rs, rp, ROBOT_CLEARANCE),
                            "frame {f}: box {i} within {ROBOT_CLEARANCE} m of the robot"
                        );
                    }
                    for st in &m.statics {
                        assert!(
                            !crate::collision::boxes_intersect(s, p, &st.shape, &st.pose, 0.0),
                            "frame {f}: box {i} inside a static"
                        );
                    }
                    for j in i + 1..b.shapes.len() {
                        assert!(
                            !crate::collision::boxes_intersect(
                                s,
                                p,
                                &b.shapes[j],
                                &b.poses[f][j],
                                0.0
                            ),
                            "frame {f}: boxes {i} and {j} interpenetrate"
                        );
                    }
                    if f > 0 {
                        let a = b.poses[f - 1][i];
                        let v = (p.translation.vector - a.translation.vector).norm() / dt;
                        let w = a.rotation.angle_to(&p.rotation) / dt;
                        assert!(v <= c.max_speed + 1e-9 && w <= c.max_angular_speed + 1e-9);
                        moved += v * dt;
                    }
                }
            }
            assert!(moved / 5.0 > 0.05, "the boxes move: {moved}");
            // Deterministic for a seed, different for another.
            let again = simulate_robot_motion(&c, &robot).unwrap();
            assert_eq!(again.boxes.unwrap().poses, b.poses);
            let other = simulate_robot_motion(&mixed(5, 90, seed + 10), &robot).unwrap();
            assert_ne!(other.boxes.unwrap().poses[0], b.poses[0]);
        }
    }

    #[test]
    fn free_boxes_hide_parts_of_the_robot_and_are_counted() {
        let robot = two_arm();
        let camera = Camera::KINECT_V1;
        let with = simulate_robot_motion(&mixed(6, 45, 1), &robot)
            .unwrap()
            .measure(&camera)
            .unwrap();
        let without = simulate_robot_motion(&cfg(45, 1), &robot)
            .unwrap()
            .measure(&camera)
            .unwrap();
        assert!(without.boxes.is_none());
        let b = with.boxes.as_ref().unwrap();
        assert_eq!(b.per_box.len(), 6);
        assert_eq!(b.per_box[5].name, "box5");
        assert!(b.steps_tried >= 6 * 44, "{b:?}");
        // The boxes keep the default visibility rule among themselves.
        assert!(b.per_box.iter().all(|x| x.visible_min >= 0.45), "{b:?}");
        // Occluded links lose visible fraction; none gains any.
        let drop: Vec<f64> = without
            .links
            .iter()
            .zip(&with.links)
            .map(|(a, w)| a.visible_mean - w.visible_mean)
            .collect();
        assert!(drop.iter().all(|&d| d >= -1e-12), "{drop:?}");
        assert!(drop.iter().any(|&d| d > 0.1), "{drop:?}");
        assert_eq!(with.joints, without.joints);
    }

    #[test]
    fn robot_only_scenes_are_the_previous_ones() {
        let robot = two_arm();
        let m = simulate_robot_motion(&cfg(90, 0), &robot).unwrap();
        // Joint values written by the simulator before free boxes existed
        // (`simulate --robot two_arm.ron`, seed 0, frame 45).
        assert_eq!(
            m.joints[45][..4],
            [
                -1.023827650774491,
                -0.30146652635964843,
                0.026666498785473575,
                1.2491906088703395
            ]
        );
        assert!(m.boxes.is_none());
        let mut shapes = m.robot.tree().shapes();
        shapes.extend(m.statics.iter().map(|s| s.shape));
        assert_eq!(m.render_shapes(), shapes);
        let meta = m.meta(Camera::KINECT_V1, 0.001);
        assert!(meta.objects.is_empty() && meta.initial_poses.is_empty());
        assert!(meta.ground_truth.is_none());
        let stats = m.measure(&Camera::KINECT_V1.downsample(4)).unwrap();
        let text = ron::ser::to_string_pretty(&stats, ron::ser::PrettyConfig::new()).unwrap();
        assert!(!text.contains("boxes"), "{text}");
        assert_eq!(ron::from_str::<RobotStats>(&text).unwrap(), stats);
    }

    #[test]
    fn mixed_sequences_round_trip_with_boxes_and_robot() {
        let robot = two_arm();
        let dir = tempfile::tempdir().unwrap();
        let c = RobotSimConfig {
            camera: Camera::KINECT_V1.downsample(2),
            ..mixed(3, 4, 2)
        };
        let seq = simulate_robot_sequence(&c, &robot, dir.path(), &|_, _| {}).unwrap();
        let back = Sequence::load(dir.path()).unwrap();
        let names: Vec<&str> = back.objects().iter().map(|o| o.name.as_str()).collect();
        assert_eq!(names, ["box0", "box1", "box2"]);
        assert_eq!(back.robots().len(), 1);
        assert_eq!(back.robots()[0].name(), "two_arm");
        let gt = back.ground_truth().unwrap();
        assert_eq!(gt.len(), 4);
        assert!(gt.iter().all(|row| row.len() == 3));
        assert_eq!(back.initial_poses(), gt[0].as_slice());
        assert_eq!(back.ground_truth_joints().unwrap().len(), 4);
        assert_eq!(seq.ground_truth(), back.ground_truth());
        let m = simulate_robot_motion(&c, &robot).unwrap();
        for (row, want) in gt.iter().zip(&m.boxes.as_ref().unwrap().poses) {
            for (a, b) in row.iter().zip(want) {
                assert!((a.translation.vector - b.translation.vector).norm() < 1e-9);
                assert!(a.rotation.angle_to(&b.rotation) < 1e-9);
            }
        }
        let stats: RobotStats =
            ron::from_str(&std::fs::read_to_string(dir.path().join(crate::STATS_FILE)).unwrap())
                .unwrap();
        let b = stats.boxes.unwrap();
        assert_eq!(b.per_box.len(), 3);
        assert!(b.depth_slab_m.0 < b.depth_slab_m.1 && b.depth_slab_m.1 < b.robot_nearest_m);
        // The boxes are in the picture, in front of the robot.
        let d = back.load_frame(0).unwrap();
        let near = d
            .iter()
            .filter(|&&z| z.is_finite() && z > 0.0 && z < b.depth_slab_m.1 as f32 + 0.15)
            .count();
        assert!(near > d.len() / 50, "{near} of {}", d.len());
    }

    #[test]
    fn boxes_that_do_not_fit_name_the_field() {
        let robot = two_arm();
        let e = simulate_robot_motion(&mixed(200, 3, 0), &robot).unwrap_err();
        assert!(matches!(e, SimError::Placement { boxes: 200, .. }), "{e}");
        assert!(e.to_string().starts_with("boxes:"), "{e}");
        // A robot close to the camera leaves no slab in front of it.
        let close = RobotSimConfig {
            root_pose: Some(look_at(Vector3::new(1.0, 0.0, 0.9), DEFAULT_TARGET.into())),
            ..mixed(2, 3, 0)
        };
        let e = simulate_robot_motion(&close, &robot)
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("boxes: no room for boxes in front of the robot"),
            "{e}"
        );
        let named = SequenceRobot::from_file(
            "box1",
            &Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/robots/two_arm.ron"),
            None,
            Vec::new(),
        )
        .unwrap();
        let e = simulate_robot_motion(&mixed(2, 3, 0), &named)
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("boxes:") && e.contains("box1"), "{e}");
        let c = RobotSimConfig {
            min_visible: 1.5,
            ..mixed(2, 3, 0)
        };
        let e = simulate_robot_motion(&c, &robot).unwrap_err().to_string();
        assert!(e.starts_with("min_visible:"), "{e}");
        assert!(front_slab(0.9).is_err());
        assert!(front_slab(1.5).is_ok());
    }

    #[test]
    fn bad_configs_name_the_field() {
        let robot = two_arm();
        let e = simulate_robot_motion(&cfg(0, 0), &robot)
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("frames:"), "{e}");
        let c = RobotSimConfig {
            max_joint_speed: f64::NAN,
            ..cfg(3, 0)
        };
        let e = simulate_robot_motion(&c, &robot).unwrap_err().to_string();
        assert!(e.starts_with("max_joint_speed:"), "{e}");
    }
}
