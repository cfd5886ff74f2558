//! The robot description: links made of boxes, joints between them, joint
//! groups and named points, as read from a RON file (or imported from URDF),
//! and its validation.

use std::collections::{HashMap, HashSet};
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{Problem, RobotError};
use crate::pose::{RpyPoseDef, check_finite};

/// A robot: a tree of rigid links joined by joints, posed in the camera
/// frame by `root_pose`. The file form of `robot.ron`; see the crate README
/// for the format and [`RobotDescription::validate`] for the rules.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotDescription {
    /// The robot's name.
    pub name: String,
    /// Camera-from-root: the root link's frame in the camera frame (OpenCV
    /// camera: x right, y down, z forward, metres). Defaults to the identity.
    #[serde(default)]
    pub root_pose: RpyPoseDef,
    /// The links, in any order (a parent-before-child, depth-first order
    /// keeps the file's numbering in [`KinematicTree`](crate::KinematicTree)).
    pub links: Vec<Link>,
    /// The joints; their order is the order of the joint coordinates.
    #[serde(default)]
    pub joints: Vec<Joint>,
    /// Named groups of joints (e.g. limbs), for sampling blocks.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub groups: Vec<JointGroup>,
    /// Joints that move in coupled combinations and are best sampled
    /// together (e.g. a shoulder's three axes, a finger's two joints):
    /// disjoint groups, the blocks of `--blocks coupled` (every joint in
    /// none is a block of its own).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub coupled: Vec<JointGroup>,
    /// Named points in link frames (end effectors, fingertips).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub points: Vec<NamedPoint>,
}

/// A rigid link: its frame, and the boxes that make up its surface.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Link {
    /// Unique link name.
    pub name: String,
    /// Its boxes, in the link frame; may be empty (a frame only).
    #[serde(default)]
    pub boxes: Vec<BoxDef>,
}

/// A box rigidly attached to a link.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxDef {
    /// Full edge lengths (sx, sy, sz) in metres, along the box's own axes.
    pub size: [f64; 3],
    /// Link-from-box: where the box centre sits in the link frame, and how
    /// it is turned. Defaults to the identity.
    #[serde(default)]
    pub offset: RpyPoseDef,
}

/// A joint: moves `child` relative to `parent`.
///
/// The child's frame in the parent's frame is `origin · motion(q)`: first
/// the fixed `origin` (as URDF's `<joint><origin>`), then the joint's motion
/// by its coordinates `q`, expressed in the joint frame that `origin`
/// places (see [`JointKind`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Joint {
    /// Unique joint name.
    pub name: String,
    /// The parent link's name.
    pub parent: String,
    /// The child link's name.
    pub child: String,
    /// Parent-from-joint frame at zero motion. Defaults to the identity.
    #[serde(default)]
    pub origin: RpyPoseDef,
    /// How the joint moves.
    pub kind: JointKind,
    /// Initial values, one per coordinate (empty: each coordinate 0, or the
    /// nearer limit when 0 lies outside them). Must be empty for a mimic
    /// joint (it has no coordinates).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub initial: Vec<f64>,
    /// Makes this a **mimic joint**: it follows another joint's value and has
    /// no coordinate of its own (see [`Mimic`]). In RON,
    /// `mimic: (joint: "f1_inner", multiplier: 0.344)`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mimic: Option<Mimic>,
}

impl Joint {
    /// The joint's number of coordinates in the joint vector: its kind's
    /// ([`JointKind::dof`]), or 0 for a mimic joint.
    pub fn dof(&self) -> usize {
        if self.mimic.is_some() {
            0
        } else {
            self.kind.dof()
        }
    }
}

/// The coupling of a mimic joint (URDF's `<mimic>`): its value is
/// `multiplier · q(joint) + offset`, where `q(joint)` is the value of the
/// joint it follows.
///
/// Only one-coordinate joints (revolute, continuous, prismatic) can mimic or
/// be mimicked. The followed joint may itself be a mimic joint: a chain
/// resolves to the coordinate at its end, with the multipliers and offsets
/// composed. As in URDF, a mimic joint's own limits are not enforced: its
/// value is whatever the formula gives (keep them consistent by hand).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mimic {
    /// The name of the joint it follows.
    pub joint: String,
    /// Factor on the followed joint's value (default 1).
    #[serde(default = "one")]
    pub multiplier: f64,
    /// Added after the factor (default 0; radians or metres, as the mimic
    /// joint's kind).
    #[serde(default)]
    pub offset: f64,
}

impl Mimic {
    /// Follows `joint` with multiplier 1 and offset 0.
    pub fn new(joint: impl Into<String>) -> Self {
        Mimic {
            joint: joint.into(),
            multiplier: 1.0,
            offset: 0.0,
        }
    }
}

fn one() -> f64 {
    1.0
}

/// How a joint moves its child, in the joint frame.
///
/// Axes need not be unit length (they are normalised) but must not be zero.
/// Limits are in radians (revolute) or metres (prismatic), finite, with
/// `lower <= upper`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum JointKind {
    /// No motion, no coordinates.
    Fixed,
    /// Rotation by `q` radians about `axis` (right-handed), `lower <= q <= upper`.
    Revolute {
        /// The rotation axis in the joint frame.
        axis: [f64; 3],
        /// Lower limit (radians).
        lower: f64,
        /// Upper limit (radians).
        upper: f64,
    },
    /// Rotation about `axis` without limits (URDF `continuous`): one
    /// coordinate whose limits are (−∞, +∞).
    Continuous {
        /// The rotation axis in the joint frame.
        axis: [f64; 3],
    },
    /// Translation by `q` metres along the unit `axis`, `lower <= q <= upper`.
    Prismatic {
        /// The translation axis in the joint frame.
        axis: [f64; 3],
        /// Lower limit (metres).
        lower: f64,
        /// Upper limit (metres).
        upper: f64,
    },
    /// A free-floating child: 6 unbounded coordinates
    /// `(tx, ty, tz, rx, ry, rz)`, motion = translation `t` · rotation by the
    /// rotation vector `r` (axis × angle), both in the joint frame.
    Free,
}

impl JointKind {
    /// Number of coordinates: 0 (fixed), 1 (revolute, continuous,
    /// prismatic) or 6 (free).
    pub fn dof(&self) -> usize {
        match self {
            JointKind::Fixed => 0,
            JointKind::Revolute { .. }
            | JointKind::Continuous { .. }
            | JointKind::Prismatic { .. } => 1,
            JointKind::Free => 6,
        }
    }

    /// The limits of coordinate `i` (`0 <= i < dof()`); (−∞, +∞) where the
    /// joint has none.
    pub fn limits(&self, i: usize) -> (f64, f64) {
        debug_assert!(i < self.dof());
        match *self {
            JointKind::Revolute { lower, upper, .. }
            | JointKind::Prismatic { lower, upper, .. } => (lower, upper),
            _ => (f64::NEG_INFINITY, f64::INFINITY),
        }
    }

    /// The axis of a revolute, continuous or prismatic joint, as written.
    pub fn axis(&self) -> Option<[f64; 3]> {
        match *self {
            JointKind::Revolute { axis, .. }
            | JointKind::Continuous { axis }
            | JointKind::Prismatic { axis, .. } => Some(axis),
            JointKind::Fixed | JointKind::Free => None,
        }
    }

    /// The lowercase kind name (`fixed`, `revolute`, `continuous`,
    /// `prismatic`, `free`).
    pub fn name(&self) -> &'static str {
        match self {
            JointKind::Fixed => "fixed",
            JointKind::Revolute { .. } => "revolute",
            JointKind::Continuous { .. } => "continuous",
            JointKind::Prismatic { .. } => "prismatic",
            JointKind::Free => "free",
        }
    }
}

/// A named set of joints (e.g. a limb), used later as sampling blocks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointGroup {
    /// Unique group name.
    pub name: String,
    /// Joint names, each at most once (groups may overlap).
    pub joints: Vec<String>,
}

/// A named point fixed in a link frame (an end effector, a fingertip).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NamedPoint {
    /// Unique point name.
    pub name: String,
    /// The link it is fixed to.
    pub link: String,
    /// Its position in the link frame (metres).
    #[serde(default)]
    pub xyz: [f64; 3],
}

/// Axes shorter than this are rejected as zero.
pub const MIN_AXIS_NORM: f64 = 1e-9;

impl RobotDescription {
    /// Parses and validates a RON description; `origin` names the text in
    /// errors (a file path, say).
    ///
    /// RON's `implicit_some` extension is on, so an optional field (a joint's
    /// `mimic`) is written as its value, `mimic: (joint: "a")`; the explicit
    /// `Some((joint: "a"))` that [`to_ron_string`](Self::to_ron_string)
    /// writes is read too.
    pub fn from_ron_str(text: &str, origin: &str) -> Result<Self, RobotError> {
        let desc: RobotDescription = ron::Options::default()
            .with_default_extension(ron::extensions::Extensions::IMPLICIT_SOME)
            .from_str(text)
            .map_err(|source| RobotError::Ron {
                origin: origin.to_owned(),
                source: Box::new(source),
            })?;
        desc.validate(origin)?;
        Ok(desc)
    }

    /// Reads and validates a RON description file.
    pub fn load_ron(path: &Path) -> Result<Self, RobotError> {
        let text = read_text(path)?;
        Self::from_ron_str(&text, &path.display().to_string())
    }

    /// Reads and validates a description: URDF when the extension is `urdf`
    /// (any case), RON otherwise.
    pub fn load(path: &Path) -> Result<Self, RobotError> {
        let is_urdf = path
            .extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| e.eq_ignore_ascii_case("urdf"));
        if is_urdf {
            Self::load_urdf(path)
        } else {
            Self::load_ron(path)
        }
    }

    /// The description as pretty RON (what [`from_ron_str`](Self::from_ron_str) reads).
    pub fn to_ron_string(&self) -> Result<String, RobotError> {
        ron::ser::to_string_pretty(self, ron::ser::PrettyConfig::default()).map_err(|source| {
            RobotError::RonWrite {
                origin: format!("robot \"{}\"", self.name),
                source,
            }
        })
    }

    /// The link called `name`.
    pub fn link(&self, name: &str) -> Option<&Link> {
        self.links.iter().find(|l| l.name == name)
    }

    /// The joint called `name`.
    pub fn joint(&self, name: &str) -> Option<&Joint> {
        self.joints.iter().find(|j| j.name == name)
    }

    /// Total number of joint coordinates (mimic joints have none).
    pub fn dof(&self) -> usize {
        self.joints.iter().map(Joint::dof).sum()
    }

    /// Checks the description; `origin` names it in errors, together with
    /// the field (see [`RobotError::Invalid`]). Checked item by item (root
    /// pose, links, joints, tree shape, mimic joints, initial values, groups,
    /// points), the first failure is reported:
    ///
    /// - every number (root pose, box sizes and offsets, joint origins, axes,
    ///   limits, initial values, points) is finite;
    /// - link, joint, group and point names are non-empty and unique (per kind);
    /// - box edges are > 0;
    /// - axes are longer than [`MIN_AXIS_NORM`]; `lower <= upper`;
    /// - every joint's parent and child name a link; no link is the child of
    ///   two joints; the joints form no cycle; exactly one link (the root)
    ///   is no joint's child;
    /// - a mimic joint ([`Mimic`]) has exactly one coordinate by its kind
    ///   (revolute, continuous, prismatic), a finite multiplier and offset,
    ///   and follows a known joint that has exactly one coordinate by its
    ///   kind; mimic joints form no cycle (the joints on it are named); a
    ///   mimic joint has no initial values;
    /// - initial values are one per coordinate and within the limits;
    /// - groups name known joints, each at most once, none of them a mimic
    ///   joint (list the joint it follows instead); points name known links.
    pub fn validate(&self, origin: &str) -> Result<(), RobotError> {
        let err = |field: String, problem: Problem| RobotError::invalid(origin, field, problem);
        self.root_pose.check(origin, "root_pose")?;

        let mut link_index: HashMap<&str, usize> = HashMap::new();
        for (i, link) in self.links.iter().enumerate() {
            if link.name.is_empty() {
                return Err(err(format!("links[{i}].name"), Problem::EmptyName));
            }
            if link_index.insert(&link.name, i).is_some() {
                return Err(err(
                    format!("links[{i}].name"),
                    Problem::DuplicateName(link.name.clone()),
                ));
            }
            for (b, bx) in link.boxes.iter().enumerate() {
                let field = format!("link \"{}\".boxes[{b}]", link.name);
                check_finite(origin, &format!("{field}.size"), &bx.size)?;
                if bx.size.iter().any(|&s| s <= 0.0) {
                    return Err(err(
                        format!("{field}.size"),
                        Problem::NonPositiveSize(bx.size),
                    ));
                }
                bx.offset.check(origin, &format!("{field}.offset"))?;
            }
        }

        // parent[link] = (joint index, parent link index)
        let mut parent: Vec<Option<(usize, usize)>> = vec![None; self.links.len()];
        let mut joint_names: HashSet<&str> = HashSet::new();
        for (j, joint) in self.joints.iter().enumerate() {
            if joint.name.is_empty() {
                return Err(err(format!("joints[{j}].name"), Problem::EmptyName));
            }
            if !joint_names.insert(&joint.name) {
                return Err(err(
                    format!("joints[{j}].name"),
                    Problem::DuplicateName(joint.name.clone()),
                ));
            }
            let field = format!("joint \"{}\"", joint.name);
            joint.origin.check(origin, &format!("{field}.origin"))?;
            check_kind(origin, &field, &joint.kind)?;
            let Some(&p) = link_index.get(joint.parent.as_str()) else {
                return Err(err(
                    format!("{field}.parent"),
                    Problem::UnknownLink(joint.parent.clone()),
                ));
            };
            let Some(&c) = link_index.get(joint.child.as_str()) else {
                return Err(err(
                    format!("{field}.child"),
                    Problem::UnknownLink(joint.child.clone()),
                ));
            };
            if let Some((first, _)) = parent[c] {
                return Err(err(
                    format!("{field}.child"),
                    Problem::TwoParents {
                        link: joint.child.clone(),
                        first: self.joints[first].name.clone(),
                    },
                ));
            }
            parent[c] = Some((j, p));
        }

        // Cycles: walk up from every link; `done` marks links known to reach a root.
        let mut done = vec![false; self.links.len()];
        for start in 0..self.links.len() {
            let mut path: Vec<usize> = Vec::new();
            let mut on_path = vec![false; self.links.len()];
            let mut cur = start;
            loop {
                if done[cur] {
                    break;
                }
                if on_path[cur] {
                    let at = path.iter().position(|&l| l == cur).unwrap_or(0);
                    let mut cycle: Vec<usize> = path[at..].to_vec();
                    // Report it starting from its first link in file order, walking
                    // child → parent, as a list of link names.
                    let min = cycle
                        .iter()
                        .enumerate()
                        .min_by_key(|&(_, &l)| l)
                        .map_or(0, |(k, _)| k);
                    cycle.rotate_left(min);
                    let names = cycle.iter().map(|&l| self.links[l].name.clone()).collect();
                    let joint = parent[cycle[0]].map_or(0, |(j, _)| j);
                    return Err(err(
                        format!("joint \"{}\"", self.joints[joint].name),
                        Problem::Cycle(names),
                    ));
                }
                on_path[cur] = true;
                path.push(cur);
                match parent[cur] {
                    Some((_, p)) => cur = p,
                    None => break,
                }
            }
            for l in path {
                done[l] = true;
            }
        }
        let roots: Vec<String> = (0..self.links.len())
            .filter(|&l| parent[l].is_none())
            .map(|l| self.links[l].name.clone())
            .collect();
        if roots.len() != 1 {
            return Err(err("links".to_owned(), Problem::RootCount(roots)));
        }

        let mimic_roots = self.check_mimics(origin)?;

        for joint in &self.joints {
            if joint.initial.is_empty() {
                continue;
            }
            let field = format!("joint \"{}\".initial", joint.name);
            let dof = joint.kind.dof();
            if joint.initial.len() != dof {
                return Err(err(
                    field,
                    Problem::InitialCount {
                        expected: dof,
                        got: joint.initial.len(),
                    },
                ));
            }
            for (i, &value) in joint.initial.iter().enumerate() {
                let field = format!("{field}[{i}]");
                check_finite(origin, &field, &[value])?;
                let (lower, upper) = joint.kind.limits(i);
                if !(lower..=upper).contains(&value) {
                    return Err(err(
                        field,
                        Problem::InitialOutsideLimits {
                            value,
                            lower,
                            upper,
                        },
                    ));
                }
            }
        }

        // Groups may overlap; coupled groups are blocks, so disjoint.
        for (list, key, label, disjoint) in [
            (&self.groups, "groups", "group", false),
            (&self.coupled, "coupled", "coupled", true),
        ] {
            let mut group_names: HashSet<&str> = HashSet::new();
            let mut in_block: HashSet<&str> = HashSet::new();
            for (g, group) in list.iter().enumerate() {
                if group.name.is_empty() {
                    return Err(err(format!("{key}[{g}].name"), Problem::EmptyName));
                }
                if !group_names.insert(&group.name) {
                    return Err(err(
                        format!("{key}[{g}].name"),
                        Problem::DuplicateName(group.name.clone()),
                    ));
                }
                let mut seen: HashSet<&str> = HashSet::new();
                for (k, name) in group.joints.iter().enumerate() {
                    let field = format!("{label} \"{}\".joints[{k}]", group.name);
                    if !joint_names.contains(name.as_str()) {
                        return Err(err(field, Problem::UnknownJoint(name.clone())));
                    }
                    if !seen.insert(name) || (disjoint && !in_block.insert(name)) {
                        return Err(err(field, Problem::RepeatedJoint(name.clone())));
                    }
                    if let Some(root) = mimic_roots.get(name.as_str()) {
                        return Err(err(
                            field,
                            Problem::MimicInGroup {
                                joint: name.clone(),
                                follows: (*root).to_owned(),
                            },
                        ));
                    }
                }
            }
        }

        let mut point_names: HashSet<&str> = HashSet::new();
        for (k, point) in self.points.iter().enumerate() {
            if point.name.is_empty() {
                return Err(err(format!("points[{k}].name"), Problem::EmptyName));
            }
            if !point_names.insert(&point.name) {
                return Err(err(
                    format!("points[{k}].name"),
                    Problem::DuplicateName(point.name.clone()),
                ));
            }
            let field = format!("point \"{}\"", point.name);
            if !link_index.contains_key(point.link.as_str()) {
                return Err(err(
                    format!("{field}.link"),
                    Problem::UnknownLink(point.link.clone()),
                ));
            }
            check_finite(origin, &format!("{field}.xyz"), &point.xyz)?;
        }
        Ok(())
    }
}

impl RobotDescription {
    /// The mimic-joint rules of [`validate`](Self::validate) (after the tree
    /// shape, before the initial values). Returns, for each mimic joint, the
    /// name of the coordinate joint its chain ends at.
    fn check_mimics<'a>(&'a self, origin: &str) -> Result<HashMap<&'a str, &'a str>, RobotError> {
        let err = |field: String, problem: Problem| RobotError::invalid(origin, field, problem);
        let index: HashMap<&str, usize> = self
            .joints
            .iter()
            .enumerate()
            .map(|(j, joint)| (joint.name.as_str(), j))
            .collect();
        // source[j]: the joint that joint j follows.
        let mut source: Vec<Option<usize>> = vec![None; self.joints.len()];
        for (j, joint) in self.joints.iter().enumerate() {
            let Some(mimic) = &joint.mimic else {
                continue;
            };
            let field = format!("joint \"{}\".mimic", joint.name);
            if joint.kind.dof() != 1 {
                return Err(err(
                    field,
                    Problem::MimicKind {
                        kind: joint.kind.name(),
                        dof: joint.kind.dof(),
                    },
                ));
            }
            check_finite(origin, &format!("{field}.multiplier"), &[mimic.multiplier])?;
            check_finite(origin, &format!("{field}.offset"), &[mimic.offset])?;
            let Some(&s) = index.get(mimic.joint.as_str()) else {
                return Err(err(
                    format!("{field}.joint"),
                    Problem::UnknownJoint(mimic.joint.clone()),
                ));
            };
            let followed = &self.joints[s].kind;
            if followed.dof() != 1 {
                return Err(err(
                    format!("{field}.joint"),
                    Problem::MimickedKind {
                        joint: mimic.joint.clone(),
                        kind: followed.name(),
                        dof: followed.dof(),
                    },
                ));
            }
            if !joint.initial.is_empty() {
                return Err(err(
                    format!("joint \"{}\".initial", joint.name),
                    Problem::MimicInitial(mimic.joint.clone()),
                ));
            }
            source[j] = Some(s);
        }

        // Each joint follows at most one other, so walking the chain from a
        // joint either ends at a coordinate joint or runs into a cycle.
        let mut roots = HashMap::new();
        for start in 0..self.joints.len() {
            if source[start].is_none() {
                continue;
            }
            let mut path = vec![start];
            let mut cur = start;
            while let Some(s) = source[cur] {
                if let Some(at) = path.iter().position(|&p| p == s) {
                    let mut cycle = path[at..].to_vec();
                    // Start from its first joint in file order, in follow order.
                    let min = cycle
                        .iter()
                        .enumerate()
                        .min_by_key(|&(_, &j)| j)
                        .map_or(0, |(k, _)| k);
                    cycle.rotate_left(min);
                    return Err(err(
                        format!("joint \"{}\".mimic.joint", self.joints[cycle[0]].name),
                        Problem::MimicCycle(
                            cycle.iter().map(|&j| self.joints[j].name.clone()).collect(),
                        ),
                    ));
                }
                path.push(s);
                cur = s;
            }
            roots.insert(
                self.joints[start].name.as_str(),
                self.joints[cur].name.as_str(),
            );
        }
        Ok(roots)
    }
}

fn check_kind(origin: &str, field: &str, kind: &JointKind) -> Result<(), RobotError> {
    if let Some(axis) = kind.axis() {
        let f = format!("{field}.kind.axis");
        check_finite(origin, &f, &axis)?;
        let norm = axis.iter().map(|a| a * a).sum::<f64>().sqrt();
        if norm < MIN_AXIS_NORM {
            return Err(RobotError::invalid(origin, f, Problem::ZeroAxis(axis)));
        }
    }
    if let JointKind::Revolute { lower, upper, .. } | JointKind::Prismatic { lower, upper, .. } =
        *kind
    {
        check_finite(origin, &format!("{field}.kind.lower"), &[lower])?;
        check_finite(origin, &format!("{field}.kind.upper"), &[upper])?;
        if lower > upper {
            return Err(RobotError::invalid(
                origin,
                format!("{field}.kind.lower"),
                Problem::InvertedLimits { lower, upper },
            ));
        }
    }
    Ok(())
}

pub(crate) fn read_text(path: &Path) -> Result<String, RobotError> {
    std::fs::read_to_string(path).map_err(|source| RobotError::Io {
        path: path.to_owned(),
        source,
    })
}
