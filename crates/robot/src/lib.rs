//! Robot descriptions and forward kinematics for tracking articulated robots
//! in depth video.
//!
//! A robot is a kinematic tree of rigid links, each made of boxes (the only
//! shape the renderer draws), joined by fixed, revolute, continuous,
//! prismatic or free joints. This crate
//!
//! - reads and validates robot descriptions: the crate's own RON format
//!   ([`RobotDescription`], see the crate README) or URDF with box geometry
//!   ([`RobotDescription::from_urdf_str`]), and writes both back;
//! - builds a [`KinematicTree`]: links in parent-before-child order, the
//!   joint-coordinate layout with limits, forward kinematics into the
//!   camera frame, incremental updates of one joint's subtree, box poses for
//!   the renderer, and named points (end effectors) in the camera frame.
//!
//! Conventions: poses are parent-from-child (`p_parent = R · p_child + t`),
//! rotations in files are URDF fixed-axis roll-pitch-yaw ([`RpyPoseDef`]), the
//! camera frame is the workspace's (x right, y down, z forward, metres),
//! angles in radians.
//!
//! ```
//! use robot::{KinematicTree, RobotDescription};
//!
//! let text = r#"(
//!     name: "pendulum",
//!     root_pose: (xyz: (0.0, 0.0, 1.5)),
//!     links: [
//!         (name: "base"),
//!         (name: "arm", boxes: [(size: (0.05, 0.05, 0.3), offset: (xyz: (0.0, 0.0, 0.15)))]),
//!     ],
//!     joints: [
//!         (name: "swing", parent: "base", child: "arm",
//!          kind: Revolute(axis: (1.0, 0.0, 0.0), lower: -1.0, upper: 1.0)),
//!     ],
//!     points: [(name: "tip", link: "arm", xyz: (0.0, 0.0, 0.3))],
//! )"#;
//! let desc = RobotDescription::from_ron_str(text, "pendulum.ron")?;
//! let tree = KinematicTree::new(&desc)?;
//! let poses = tree.link_poses(&[0.0])?;
//! let tip = tree.point_position(0, &poses)?;
//! assert!((tip.z - 1.8).abs() < 1e-12);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
#![forbid(unsafe_code)]
#![deny(missing_docs)]

pub mod description;
pub mod error;
pub mod pose;
pub mod tree;
pub mod urdf;

pub use description::{
    BoxDef, Joint, JointGroup, JointKind, Link, MIN_AXIS_NORM, Mimic, NamedPoint, RobotDescription,
};
pub use error::{KinematicsError, Problem, RobotError};
pub use pose::RpyPoseDef;
pub use tree::{
    KinematicTree, LinkBox, Motion, TreeGroup, TreeJoint, TreeLink, TreeMimic, TreePoint,
};
