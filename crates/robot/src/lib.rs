//! Robot descriptions and forward kinematics for tracking articulated robots
//! in depth video.
//!
//! A robot is a kinematic tree of rigid links, each made of boxes (the only
//! shape the renderer draws), joined by fixed, revolute, continuous,
//! prismatic or free joints. A one-coordinate joint may be a **mimic joint**
//! ([`Mimic`], URDF's `<mimic>`): it follows another joint's value,
//! `multiplier · q(joint) + offset`, and has no coordinate of its own (see
//! the crate README's format section, and [`TreeMimic`]). This crate
//!
//! - reads and validates robot descriptions: the crate's own RON format
//!   ([`RobotDescription`], see the crate README) or URDF with box geometry
//!   ([`RobotDescription::from_urdf_str`]), and writes both back;
//! - builds a [`KinematicTree`]: links in parent-before-child order, the
//!   joint-coordinate layout with limits, forward kinematics into the
//!   camera frame, incremental updates of what one joint moves (its subtree
//!   and its mimic followers': [`KinematicTree::joint_moved_links`]), box
//!   poses for the renderer, and named points (end effectors) in the camera
//!   frame.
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
//!
//! A mimic joint (here `lower` = 0.5 · `upper` + 0.1) has no coordinate;
//! the joint vector holds `upper` only, [`KinematicTree::joint_values`] gives
//! both, and a mimicked joint's updates also move its followers' links:
//!
//! ```
//! use robot::{KinematicTree, RobotDescription};
//!
//! let text = r#"(
//!     name: "finger",
//!     links: [(name: "palm"), (name: "upper"), (name: "lower")],
//!     joints: [
//!         (name: "upper", parent: "palm", child: "upper",
//!          kind: Revolute(axis: (0.0, -1.0, 0.0), lower: 0.0, upper: 2.0)),
//!         (name: "lower", parent: "upper", child: "lower", origin: (xyz: (0.0, 0.0, 0.05)),
//!          kind: Revolute(axis: (0.0, -1.0, 0.0), lower: 0.0, upper: 1.1),
//!          mimic: (joint: "upper", multiplier: 0.5, offset: 0.1)),
//!     ],
//! )"#;
//! let tree = KinematicTree::new(&RobotDescription::from_ron_str(text, "finger.ron")?)?;
//! assert_eq!(tree.dof(), 1);
//! assert_eq!(tree.joint_values(&[1.0])?, [1.0, 0.6]);
//! assert!(tree.is_mimic(1));
//! assert_eq!(tree.joint_moved_links(0), [1..3]);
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
