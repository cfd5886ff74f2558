//! The crate's error types: [`RobotError`] for reading and validating
//! descriptions, [`KinematicsError`] for calls with wrongly sized buffers.

use std::path::PathBuf;

use thiserror::Error;

/// Why a robot description could not be read, parsed, imported or accepted.
///
/// Every variant names where the description came from (`origin`: the file
/// path, or whatever the caller passed for in-memory text); validation
/// errors also name the field (`joint "left_j4".kind.lower`,
/// `link "forearm".boxes[1].size`, `group "left_arm".joints[2]`). The
/// underlying I/O, RON or URDF error is kept as the `source`.
#[derive(Debug, Error)]
pub enum RobotError {
    /// The file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The RON text did not parse into a [`RobotDescription`](crate::RobotDescription).
    #[error("{origin}: {source}")]
    Ron {
        /// Where the text came from.
        origin: String,
        /// The parser's error, with its position (boxed: it is large).
        #[source]
        source: Box<ron::error::SpannedError>,
    },
    /// A description could not be written as RON.
    #[error("{origin}: cannot write RON: {source}")]
    RonWrite {
        /// What was being written.
        origin: String,
        /// The serialiser's error.
        #[source]
        source: ron::Error,
    },
    /// The URDF text did not parse as URDF.
    #[error("{origin}: {source}")]
    Urdf {
        /// Where the text came from.
        origin: String,
        /// The URDF parser's error.
        #[source]
        source: urdf_rs::UrdfError,
    },
    /// The description parsed but is not a valid robot.
    #[error("{origin}: {field}: {problem}")]
    Invalid {
        /// Where the description came from.
        origin: String,
        /// The offending field, e.g. `joint "left_j4".kind.lower`.
        field: String,
        /// What is wrong with it.
        problem: Problem,
    },
}

impl RobotError {
    /// The [`Problem`] of an [`RobotError::Invalid`] error, `None` for the
    /// other variants.
    pub fn problem(&self) -> Option<&Problem> {
        match self {
            RobotError::Invalid { problem, .. } => Some(problem),
            _ => None,
        }
    }

    /// The field of an [`RobotError::Invalid`] error, `None` for the other
    /// variants.
    pub fn field(&self) -> Option<&str> {
        match self {
            RobotError::Invalid { field, .. } => Some(field),
            _ => None,
        }
    }

    pub(crate) fn invalid(origin: &str, field: impl Into<String>, problem: Problem) -> Self {
        RobotError::Invalid {
            origin: origin.to_owned(),
            field: field.into(),
            problem,
        }
    }
}

/// What is wrong with a field of a description (see [`RobotError::Invalid`]).
#[derive(Debug, Clone, PartialEq, Error)]
pub enum Problem {
    /// A name is empty.
    #[error("names must not be empty")]
    EmptyName,
    /// Two links, two joints, two groups or two points share a name.
    #[error("duplicate name \"{0}\"")]
    DuplicateName(String),
    /// A joint's parent or child, or a point's link, names no link.
    #[error("unknown link \"{0}\"")]
    UnknownLink(String),
    /// A group names no joint.
    #[error("unknown joint \"{0}\"")]
    UnknownJoint(String),
    /// A link is the child of two joints.
    #[error("link \"{link}\" already has parent joint \"{first}\"")]
    TwoParents {
        /// The link.
        link: String,
        /// The joint that claimed it first.
        first: String,
    },
    /// The joints form a cycle (the links on it, in order).
    #[error("the joints form a cycle through links {0:?}")]
    Cycle(Vec<String>),
    /// Not exactly one link is without a parent joint.
    #[error("exactly one link must have no parent joint (the root), found {0:?}")]
    RootCount(Vec<String>),
    /// `lower > upper`.
    #[error("lower limit {lower} is above upper limit {upper}")]
    InvertedLimits {
        /// The lower limit.
        lower: f64,
        /// The upper limit.
        upper: f64,
    },
    /// A number is NaN or infinite.
    #[error("must be finite, got {0}")]
    NonFinite(f64),
    /// A joint axis has zero length and cannot be normalised.
    #[error("the axis {0:?} has (near) zero length")]
    ZeroAxis([f64; 3]),
    /// A box edge is zero or negative.
    #[error("box edges must be > 0, got {0:?}")]
    NonPositiveSize([f64; 3]),
    /// A joint's initial values are not one per coordinate.
    #[error("expected {expected} initial value(s) (one per coordinate), got {got}")]
    InitialCount {
        /// The joint's number of coordinates.
        expected: usize,
        /// The number given.
        got: usize,
    },
    /// An initial joint value lies outside the joint's limits.
    #[error("initial value {value} is outside the limits [{lower}, {upper}]")]
    InitialOutsideLimits {
        /// The value.
        value: f64,
        /// The lower limit.
        lower: f64,
        /// The upper limit.
        upper: f64,
    },
    /// A group lists the same joint twice (or coupled groups share one).
    #[error("joint \"{0}\" is listed twice")]
    RepeatedJoint(String),
    /// A URDF link uses a geometry other than `<box>`.
    #[error("{0} geometry is not supported (only <box>)")]
    UnsupportedGeometry(&'static str),
    /// A URDF joint type this crate does not model (`planar`, `spherical`).
    #[error(
        "joint type \"{0}\" is not supported (only fixed, revolute, continuous, prismatic, floating)"
    )]
    UnsupportedJointType(String),
    /// A mimic joint whose kind does not have exactly one coordinate (only
    /// revolute, continuous and prismatic joints can mimic).
    #[error(
        "only a joint with one coordinate (revolute, continuous, prismatic) can mimic another; this one is {kind} ({dof} coordinates)"
    )]
    MimicKind {
        /// The mimic joint's kind name (`fixed`, `free`).
        kind: &'static str,
        /// Its kind's number of coordinates.
        dof: usize,
    },
    /// A mimic joint follows a joint whose kind does not have exactly one
    /// coordinate.
    #[error(
        "joint \"{joint}\" is {kind} ({dof} coordinates); only a joint with one coordinate (revolute, continuous, prismatic) can be mimicked"
    )]
    MimickedKind {
        /// The followed joint.
        joint: String,
        /// Its kind name.
        kind: &'static str,
        /// Its kind's number of coordinates.
        dof: usize,
    },
    /// A mimic joint has initial values (it follows the joint named here and
    /// has no coordinate of its own).
    #[error(
        "a mimic joint has no coordinate of its own, so no initial values (it follows \"{0}\": set that joint's)"
    )]
    MimicInitial(String),
    /// Mimic joints follow each other in a cycle (the joints on it, each
    /// following the next, the last the first).
    #[error("the mimic joints form a cycle: {0:?} (each follows the next, the last the first)")]
    MimicCycle(Vec<String>),
    /// A group lists a mimic joint, which has no coordinate to sample.
    #[error(
        "joint \"{joint}\" is a mimic joint without a coordinate of its own; list \"{follows}\", whose coordinate it follows, instead"
    )]
    MimicInGroup {
        /// The mimic joint.
        joint: String,
        /// The coordinate joint at the end of its mimic chain.
        follows: String,
    },
}

/// A kinematics call got buffers of the wrong length.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum KinematicsError {
    /// The joint vector does not have [`KinematicTree::dof`](crate::KinematicTree::dof) entries.
    #[error("joint vector has {got} entries, the robot has {expected} coordinates")]
    JointCount {
        /// The robot's number of coordinates.
        expected: usize,
        /// The length passed.
        got: usize,
    },
    /// The pose buffer does not have one entry per link (or per box).
    #[error("pose buffer has {got} entries, expected {expected}")]
    PoseCount {
        /// The number of links (or boxes).
        expected: usize,
        /// The length passed.
        got: usize,
    },
    /// A joint, link or point index is out of range.
    #[error("{what} index {index} is out of range (0..{len})")]
    Index {
        /// "joint", "link" or "point".
        what: &'static str,
        /// The index.
        index: usize,
        /// The number of such items.
        len: usize,
    },
}
