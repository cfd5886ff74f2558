//! URDF import (with `urdf-rs`) and export.
//!
//! **Import** keeps what a box tracker needs and refuses what it cannot
//! represent, naming the link or joint:
//!
//! - geometry: each link's `<visual>` elements, or its `<collision>`
//!   elements when it has no visual; each must be a `<box>` (its `<origin>`
//!   becomes the box offset). A cylinder, sphere, capsule or mesh is an
//!   error (`link "forearm": cylinder geometry is not supported (only <box>)`).
//!   A link without visual and collision elements is a frame only.
//! - joints: `fixed`, `revolute` (with its `<limit lower upper>`),
//!   `continuous` → [`JointKind::Continuous`] (unbounded), `prismatic`,
//!   `floating` → [`JointKind::Free`]; `planar` and `spherical` are errors.
//!   A revolute joint whose limits are both infinite (URDF ≥ 1.2 with no
//!   `lower`/`upper`) becomes continuous; any other infinite limit is an
//!   error. `<mimic joint multiplier offset>` makes a mimic joint
//!   ([`Mimic`]; multiplier 1 and offset 0 when absent), validated like a
//!   RON one.
//! - URDF has no camera: `root_pose` is the identity (set it afterwards);
//!   there are no groups, named points or initial values. Inertia,
//!   materials, dynamics and velocity/effort limits are ignored.
//!
//! **Export** ([`RobotDescription::to_urdf`]) writes links (every box a
//! `<visual>`), joints with `<origin xyz rpy>`, `<axis>` and `<limit>`
//! (`effort="0" velocity="0"`: not modelled), `<mimic joint multiplier
//! offset>`, continuous and floating joints as such. Root pose, groups, points and initial values are not written, so
//! `from_urdf_str(to_urdf())` gives the same links, joints and forward
//! kinematics (numbers are written in Rust's shortest round-trip form).

use std::fmt::Write as _;
use std::path::Path;

use crate::description::{BoxDef, Joint, JointKind, Link, Mimic, RobotDescription, read_text};
use crate::error::{Problem, RobotError};
use crate::pose::RpyPoseDef;

impl RobotDescription {
    /// Imports and validates URDF text (see the [module docs](crate::urdf));
    /// `origin` names it in errors.
    pub fn from_urdf_str(text: &str, origin: &str) -> Result<Self, RobotError> {
        let robot = urdf_rs::read_from_string(text).map_err(|source| RobotError::Urdf {
            origin: origin.to_owned(),
            source,
        })?;
        let err = |field: String, problem: Problem| RobotError::invalid(origin, field, problem);

        let mut links = Vec::with_capacity(robot.links.len());
        for link in &robot.links {
            let field = format!("link \"{}\"", link.name);
            let geometries: Vec<(&urdf_rs::Pose, &urdf_rs::Geometry)> = if link.visual.is_empty() {
                link.collision
                    .iter()
                    .map(|c| (&c.origin, &c.geometry))
                    .collect()
            } else {
                link.visual
                    .iter()
                    .map(|v| (&v.origin, &v.geometry))
                    .collect()
            };
            let mut boxes = Vec::with_capacity(geometries.len());
            for (pose, geometry) in geometries {
                let size = match geometry {
                    urdf_rs::Geometry::Box { size } => size.0,
                    urdf_rs::Geometry::Cylinder { .. } => {
                        return Err(err(field, Problem::UnsupportedGeometry("cylinder")));
                    }
                    urdf_rs::Geometry::Capsule { .. } => {
                        return Err(err(field, Problem::UnsupportedGeometry("capsule")));
                    }
                    urdf_rs::Geometry::Sphere { .. } => {
                        return Err(err(field, Problem::UnsupportedGeometry("sphere")));
                    }
                    urdf_rs::Geometry::Mesh { .. } => {
                        return Err(err(field, Problem::UnsupportedGeometry("mesh")));
                    }
                };
                boxes.push(BoxDef {
                    size,
                    offset: pose_def(pose),
                });
            }
            links.push(Link {
                name: link.name.clone(),
                boxes,
            });
        }

        let mut joints = Vec::with_capacity(robot.joints.len());
        for joint in &robot.joints {
            let field = format!("joint \"{}\"", joint.name);
            let axis = joint.axis.xyz.0;
            let (lower, upper) = (joint.limit.lower, joint.limit.upper);
            let kind = match joint.joint_type {
                urdf_rs::JointType::Fixed => JointKind::Fixed,
                urdf_rs::JointType::Revolute => {
                    if lower == f64::NEG_INFINITY && upper == f64::INFINITY {
                        JointKind::Continuous { axis }
                    } else {
                        JointKind::Revolute { axis, lower, upper }
                    }
                }
                urdf_rs::JointType::Continuous => JointKind::Continuous { axis },
                urdf_rs::JointType::Prismatic => JointKind::Prismatic { axis, lower, upper },
                urdf_rs::JointType::Floating => JointKind::Free,
                urdf_rs::JointType::Planar => {
                    return Err(err(field, Problem::UnsupportedJointType("planar".into())));
                }
                urdf_rs::JointType::Spherical => {
                    return Err(err(
                        field,
                        Problem::UnsupportedJointType("spherical".into()),
                    ));
                }
            };
            joints.push(Joint {
                name: joint.name.clone(),
                parent: joint.parent.link.clone(),
                child: joint.child.link.clone(),
                origin: pose_def(&joint.origin),
                kind,
                initial: Vec::new(),
                mimic: joint.mimic.as_ref().map(|m| Mimic {
                    joint: m.joint.clone(),
                    multiplier: m.multiplier.unwrap_or(1.0),
                    offset: m.offset.unwrap_or(0.0),
                }),
            });
        }

        let desc = RobotDescription {
            name: robot.name,
            root_pose: RpyPoseDef::IDENTITY,
            links,
            joints,
            groups: Vec::new(),
            coupled: Vec::new(),
            points: Vec::new(),
        };
        desc.validate(origin)?;
        Ok(desc)
    }

    /// Reads, imports and validates a URDF file (see the [module docs](crate::urdf)).
    pub fn load_urdf(path: &Path) -> Result<Self, RobotError> {
        let text = read_text(path)?;
        Self::from_urdf_str(&text, &path.display().to_string())
    }

    /// The description as URDF (see the [module docs](crate::urdf) for what
    /// is kept).
    pub fn to_urdf(&self) -> String {
        let mut s = String::new();
        // Writing into a String cannot fail.
        let _ = writeln!(s, "<?xml version=\"1.0\"?>");
        let _ = writeln!(s, "<robot name=\"{}\">", escape(&self.name));
        for link in &self.links {
            if link.boxes.is_empty() {
                let _ = writeln!(s, "  <link name=\"{}\"/>", escape(&link.name));
                continue;
            }
            let _ = writeln!(s, "  <link name=\"{}\">", escape(&link.name));
            for b in &link.boxes {
                let _ = writeln!(s, "    <visual>");
                let _ = writeln!(s, "      {}", origin(&b.offset));
                let _ = writeln!(
                    s,
                    "      <geometry><box size=\"{}\"/></geometry>",
                    triple(&b.size)
                );
                let _ = writeln!(s, "    </visual>");
            }
            let _ = writeln!(s, "  </link>");
        }
        for joint in &self.joints {
            let kind = match joint.kind {
                JointKind::Fixed => "fixed",
                JointKind::Revolute { .. } => "revolute",
                JointKind::Continuous { .. } => "continuous",
                JointKind::Prismatic { .. } => "prismatic",
                JointKind::Free => "floating",
            };
            let _ = writeln!(
                s,
                "  <joint name=\"{}\" type=\"{kind}\">",
                escape(&joint.name)
            );
            let _ = writeln!(s, "    {}", origin(&joint.origin));
            let _ = writeln!(s, "    <parent link=\"{}\"/>", escape(&joint.parent));
            let _ = writeln!(s, "    <child link=\"{}\"/>", escape(&joint.child));
            if let Some(axis) = joint.kind.axis() {
                let _ = writeln!(s, "    <axis xyz=\"{}\"/>", triple(&axis));
            }
            if let JointKind::Revolute { lower, upper, .. }
            | JointKind::Prismatic { lower, upper, .. } = joint.kind
            {
                let _ = writeln!(
                    s,
                    "    <limit lower=\"{lower}\" upper=\"{upper}\" effort=\"0\" velocity=\"0\"/>"
                );
            }
            if let Some(m) = &joint.mimic {
                let _ = writeln!(
                    s,
                    "    <mimic joint=\"{}\" multiplier=\"{}\" offset=\"{}\"/>",
                    escape(&m.joint),
                    m.multiplier,
                    m.offset
                );
            }
            let _ = writeln!(s, "  </joint>");
        }
        let _ = writeln!(s, "</robot>");
        s
    }
}

fn pose_def(pose: &urdf_rs::Pose) -> RpyPoseDef {
    RpyPoseDef {
        xyz: pose.xyz.0,
        rpy: pose.rpy.0,
    }
}

fn triple(v: &[f64; 3]) -> String {
    format!("{} {} {}", v[0], v[1], v[2])
}

fn origin(p: &RpyPoseDef) -> String {
    format!(
        "<origin xyz=\"{}\" rpy=\"{}\"/>",
        triple(&p.xyz),
        triple(&p.rpy)
    )
}

/// Escapes text for an XML attribute value.
fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            _ => out.push(c),
        }
    }
    out
}
