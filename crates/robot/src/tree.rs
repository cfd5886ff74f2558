//! The kinematic tree built from a description: link order, coordinate
//! layout, limits, forward kinematics (full and per subtree), box poses and
//! named points.

use std::collections::HashMap;
use std::ops::Range;

use depth_render::scene::Shape;
use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};

use crate::description::{JointKind, RobotDescription};
use crate::error::{KinematicsError, RobotError};

/// How a joint moves, with its axis normalised.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Motion {
    /// No coordinates.
    Fixed,
    /// Rotation by `q` about the unit axis (revolute and continuous joints).
    Revolute(Unit<Vector3<f64>>),
    /// Translation by `q` along the unit axis.
    Prismatic(Unit<Vector3<f64>>),
    /// Translation `(q0, q1, q2)` · rotation by the rotation vector `(q3, q4, q5)`.
    Free,
}

impl Motion {
    /// The motion's transform (joint-from-child) for the joint's coordinates
    /// `q` (`q.len()` is the joint's number of coordinates).
    #[inline]
    pub fn transform(&self, q: &[f64]) -> Isometry3<f64> {
        match self {
            Motion::Fixed => Isometry3::identity(),
            Motion::Revolute(axis) => Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_axis_angle(axis, q[0]),
            ),
            Motion::Prismatic(axis) => Isometry3::from_parts(
                Translation3::from(axis.into_inner() * q[0]),
                UnitQuaternion::identity(),
            ),
            Motion::Free => Isometry3::from_parts(
                Translation3::new(q[0], q[1], q[2]),
                UnitQuaternion::from_scaled_axis(Vector3::new(q[3], q[4], q[5])),
            ),
        }
    }
}

/// A link of the tree.
#[derive(Debug, Clone, PartialEq)]
pub struct TreeLink {
    /// Its name.
    pub name: String,
    /// The joint whose child it is (`None` for the root, link 0).
    pub parent_joint: Option<usize>,
    /// Its parent link (`None` for the root); always a smaller index.
    pub parent: Option<usize>,
    /// Its boxes: indices into [`KinematicTree::boxes`].
    pub boxes: Range<usize>,
    /// Its subtree (itself and its descendants): a contiguous link range
    /// starting at itself.
    pub subtree: Range<usize>,
}

/// A joint of the tree.
#[derive(Debug, Clone, PartialEq)]
pub struct TreeJoint {
    /// Its name.
    pub name: String,
    /// The kind as written in the description.
    pub kind: JointKind,
    /// The motion, axis normalised.
    pub motion: Motion,
    /// Parent link index.
    pub parent: usize,
    /// Child link index.
    pub child: usize,
    /// Parent-from-joint at zero motion.
    pub origin: Isometry3<f64>,
    /// Its coordinates in the joint vector (empty for fixed joints).
    pub coordinates: Range<usize>,
}

/// A box of a link, for rendering.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkBox {
    /// The link it belongs to.
    pub link: usize,
    /// Its shape (`Shape::Box { size }`, full edge lengths).
    pub shape: Shape,
    /// Link-from-box.
    pub offset: Isometry3<f64>,
}

/// A named group of joints with its coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct TreeGroup {
    /// Its name.
    pub name: String,
    /// Its joints (indices), in the description's order.
    pub joints: Vec<usize>,
    /// The coordinates of those joints, in that order.
    pub coordinates: Vec<usize>,
}

/// A named point in a link frame.
#[derive(Debug, Clone, PartialEq)]
pub struct TreePoint {
    /// Its name.
    pub name: String,
    /// The link it is fixed to.
    pub link: usize,
    /// Its position in the link frame.
    pub position: Point3<f64>,
}

/// A validated robot ready for forward kinematics.
///
/// **Links** are numbered in depth-first pre-order from the root (link 0),
/// children in the order of their links in the description, so every link's
/// parent has a smaller index and every subtree is a contiguous index range
/// (a description already written in that order keeps its link numbering).
/// **Joints** keep the description's order, and so does the **joint vector**
/// `q`: joint `j`'s coordinates are [`joint_coordinates(j)`](Self::joint_coordinates),
/// one for revolute, continuous and prismatic joints, six for free ones,
/// none for fixed ones. **Boxes** are numbered link by link (in link order),
/// each link's boxes in file order. All poses are camera-from-frame
/// (`root_pose` included).
#[derive(Debug, Clone)]
pub struct KinematicTree {
    name: String,
    root_pose: Isometry3<f64>,
    links: Vec<TreeLink>,
    joints: Vec<TreeJoint>,
    boxes: Vec<LinkBox>,
    coordinate_joint: Vec<usize>,
    coordinate_names: Vec<String>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    initial: Vec<f64>,
    groups: Vec<TreeGroup>,
    points: Vec<TreePoint>,
    link_ids: Vec<usize>,
    link_by_name: HashMap<String, usize>,
    joint_by_name: HashMap<String, usize>,
}

impl KinematicTree {
    /// Validates `desc` (errors name it as `robot "NAME"`) and builds its tree.
    pub fn new(desc: &RobotDescription) -> Result<Self, RobotError> {
        desc.validate(&format!("robot \"{}\"", desc.name))?;
        let n = desc.links.len();
        let file_link: HashMap<&str, usize> = desc
            .links
            .iter()
            .enumerate()
            .map(|(i, l)| (l.name.as_str(), i))
            .collect();
        // Children per file link, in file order of the child link.
        let mut children: Vec<Vec<(usize, usize)>> = vec![Vec::new(); n];
        let mut has_parent = vec![false; n];
        for (j, joint) in desc.joints.iter().enumerate() {
            let p = file_link[joint.parent.as_str()];
            let c = file_link[joint.child.as_str()];
            children[p].push((c, j));
            has_parent[c] = true;
        }
        for c in &mut children {
            c.sort_unstable();
        }
        let root = (0..n).find(|&l| !has_parent[l]).unwrap_or(0);

        // Depth-first pre-order.
        let mut order: Vec<(usize, Option<usize>)> = Vec::with_capacity(n); // (file link, parent joint)
        let mut stack = vec![(root, None)];
        while let Some((l, j)) = stack.pop() {
            order.push((l, j));
            for &(c, cj) in children[l].iter().rev() {
                stack.push((c, Some(cj)));
            }
        }
        let mut tree_index = vec![0usize; n];
        for (t, &(l, _)) in order.iter().enumerate() {
            tree_index[l] = t;
        }

        let mut coordinates = Vec::with_capacity(desc.joints.len());
        let mut coordinate_joint = Vec::new();
        let mut coordinate_names = Vec::new();
        let mut lower = Vec::new();
        let mut upper = Vec::new();
        let mut initial = Vec::new();
        for (j, joint) in desc.joints.iter().enumerate() {
            let start = coordinate_joint.len();
            let dof = joint.kind.dof();
            for (i, suffix) in FREE_COORDINATES.iter().enumerate().take(dof) {
                coordinate_joint.push(j);
                coordinate_names.push(if dof == 1 {
                    joint.name.clone()
                } else {
                    format!("{}.{suffix}", joint.name)
                });
                let (lo, hi) = joint.kind.limits(i);
                lower.push(lo);
                upper.push(hi);
                initial.push(
                    joint
                        .initial
                        .get(i)
                        .copied()
                        .unwrap_or(0.0_f64.clamp(lo, hi)),
                );
            }
            coordinates.push(start..start + dof);
        }

        let joints: Vec<TreeJoint> = desc
            .joints
            .iter()
            .zip(coordinates)
            .map(|(joint, coordinates)| {
                let unit = |a: [f64; 3]| Unit::new_normalize(Vector3::from(a));
                let motion = match joint.kind {
                    JointKind::Fixed => Motion::Fixed,
                    JointKind::Revolute { axis, .. } | JointKind::Continuous { axis } => {
                        Motion::Revolute(unit(axis))
                    }
                    JointKind::Prismatic { axis, .. } => Motion::Prismatic(unit(axis)),
                    JointKind::Free => Motion::Free,
                };
                TreeJoint {
                    name: joint.name.clone(),
                    kind: joint.kind,
                    motion,
                    parent: tree_index[file_link[joint.parent.as_str()]],
                    child: tree_index[file_link[joint.child.as_str()]],
                    origin: joint.origin.to_isometry(),
                    coordinates,
                }
            })
            .collect();

        // Subtree ends: a pre-order subtree is [t, t + size).
        let mut size = vec![1usize; n];
        for t in (1..n).rev() {
            let j = order[t].1.unwrap_or(0);
            let p = joints[j].parent;
            size[p] += size[t];
        }

        let mut boxes = Vec::new();
        let mut links = Vec::with_capacity(n);
        for (t, &(l, j)) in order.iter().enumerate() {
            let link = &desc.links[l];
            let start = boxes.len();
            boxes.extend(link.boxes.iter().map(|b| LinkBox {
                link: t,
                shape: Shape::Box { size: b.size },
                offset: b.offset.to_isometry(),
            }));
            links.push(TreeLink {
                name: link.name.clone(),
                parent_joint: j,
                parent: j.map(|j| joints[j].parent),
                boxes: start..boxes.len(),
                subtree: t..t + size[t],
            });
        }

        let joint_by_name: HashMap<String, usize> = joints
            .iter()
            .enumerate()
            .map(|(j, joint)| (joint.name.clone(), j))
            .collect();
        let link_by_name: HashMap<String, usize> = links
            .iter()
            .enumerate()
            .map(|(t, link)| (link.name.clone(), t))
            .collect();
        let groups = desc
            .groups
            .iter()
            .map(|g| {
                let js: Vec<usize> = g.joints.iter().map(|name| joint_by_name[name]).collect();
                let coordinates = js
                    .iter()
                    .flat_map(|&j| joints[j].coordinates.clone())
                    .collect();
                TreeGroup {
                    name: g.name.clone(),
                    joints: js,
                    coordinates,
                }
            })
            .collect();
        let points = desc
            .points
            .iter()
            .map(|p| TreePoint {
                name: p.name.clone(),
                link: link_by_name[&p.link],
                position: Point3::from(p.xyz),
            })
            .collect();

        Ok(KinematicTree {
            name: desc.name.clone(),
            root_pose: desc.root_pose.to_isometry(),
            links,
            joints,
            boxes,
            coordinate_joint,
            coordinate_names,
            lower,
            upper,
            initial,
            groups,
            points,
            link_ids: (0..n).collect(),
            link_by_name,
            joint_by_name,
        })
    }

    /// The robot's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Camera-from-root.
    pub fn root_pose(&self) -> &Isometry3<f64> {
        &self.root_pose
    }

    /// Moves the whole robot: sets camera-from-root.
    pub fn set_root_pose(&mut self, pose: Isometry3<f64>) {
        self.root_pose = pose;
    }

    /// The links in tree order (root first, depth-first pre-order).
    pub fn links(&self) -> &[TreeLink] {
        &self.links
    }

    /// The joints in description order.
    pub fn joints(&self) -> &[TreeJoint] {
        &self.joints
    }

    /// Every box of every link, link by link.
    pub fn boxes(&self) -> &[LinkBox] {
        &self.boxes
    }

    /// The boxes' shapes, in [`boxes`](Self::boxes) order (what a renderer takes).
    pub fn shapes(&self) -> Vec<Shape> {
        self.boxes.iter().map(|b| b.shape).collect()
    }

    /// The named groups, in description order.
    pub fn groups(&self) -> &[TreeGroup] {
        &self.groups
    }

    /// The group called `name`.
    pub fn group(&self, name: &str) -> Option<&TreeGroup> {
        self.groups.iter().find(|g| g.name == name)
    }

    /// The named points, in description order.
    pub fn points(&self) -> &[TreePoint] {
        &self.points
    }

    /// The index of the link called `name`.
    pub fn link_index(&self, name: &str) -> Option<usize> {
        self.link_by_name.get(name).copied()
    }

    /// The index of the joint called `name`.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joint_by_name.get(name).copied()
    }

    /// The index of the point called `name`.
    pub fn point_index(&self, name: &str) -> Option<usize> {
        self.points.iter().position(|p| p.name == name)
    }

    /// Number of joint coordinates (length of `q`).
    pub fn dof(&self) -> usize {
        self.coordinate_joint.len()
    }

    /// Joint `joint`'s coordinates in `q`.
    ///
    /// # Panics
    /// If `joint >= joints().len()`.
    pub fn joint_coordinates(&self, joint: usize) -> Range<usize> {
        self.joints[joint].coordinates.clone()
    }

    /// For each coordinate, the joint it belongs to.
    pub fn coordinate_joints(&self) -> &[usize] {
        &self.coordinate_joint
    }

    /// A name per coordinate: the joint name, or `joint.tx` … `joint.rz`
    /// for a free joint's six.
    pub fn coordinate_names(&self) -> &[String] {
        &self.coordinate_names
    }

    /// Lower limit per coordinate (−∞ where unbounded: continuous and free joints).
    pub fn lower_limits(&self) -> &[f64] {
        &self.lower
    }

    /// Upper limit per coordinate (+∞ where unbounded).
    pub fn upper_limits(&self) -> &[f64] {
        &self.upper
    }

    /// The initial joint vector from the description (within the limits).
    pub fn initial_q(&self) -> &[f64] {
        &self.initial
    }

    /// Clamps each coordinate of `q` into its limits (NaN stays NaN).
    pub fn clamp_to_limits(&self, q: &mut [f64]) {
        for ((v, &lo), &hi) in q.iter_mut().zip(&self.lower).zip(&self.upper) {
            *v = v.clamp(lo, hi);
        }
    }

    /// Whether `q` has [`dof`](Self::dof) entries, each within its limits.
    pub fn within_limits(&self, q: &[f64]) -> bool {
        q.len() == self.dof()
            && q.iter()
                .zip(self.lower.iter().zip(&self.upper))
                .all(|(v, (&lo, &hi))| (lo..=hi).contains(v))
    }

    /// The links a joint moves: its child's subtree, as ascending link
    /// indices (a contiguous run).
    ///
    /// # Panics
    /// If `joint >= joints().len()`.
    pub fn joint_subtree(&self, joint: usize) -> &[usize] {
        &self.link_ids[self.links[self.joints[joint].child].subtree.clone()]
    }

    /// The boxes a joint moves (those of its subtree's links): a contiguous
    /// range of box indices.
    ///
    /// # Panics
    /// If `joint >= joints().len()`.
    pub fn joint_subtree_boxes(&self, joint: usize) -> Range<usize> {
        let links = &self.links[self.links[self.joints[joint].child].subtree.clone()];
        match (links.first(), links.last()) {
            (Some(a), Some(b)) => a.boxes.start..b.boxes.end,
            _ => 0..0,
        }
    }

    /// A zeroed buffer of one pose per link.
    pub fn pose_buffer(&self) -> Vec<Isometry3<f64>> {
        vec![Isometry3::identity(); self.links.len()]
    }

    fn check(&self, q: &[f64], link_poses: &[Isometry3<f64>]) -> Result<(), KinematicsError> {
        if q.len() != self.dof() {
            return Err(KinematicsError::JointCount {
                expected: self.dof(),
                got: q.len(),
            });
        }
        if link_poses.len() != self.links.len() {
            return Err(KinematicsError::PoseCount {
                expected: self.links.len(),
                got: link_poses.len(),
            });
        }
        Ok(())
    }

    #[inline]
    fn pose_of(&self, t: usize, q: &[f64], link_poses: &[Isometry3<f64>]) -> Isometry3<f64> {
        match self.links[t].parent_joint {
            None => self.root_pose,
            Some(j) => {
                let joint = &self.joints[j];
                link_poses[joint.parent]
                    * joint.origin
                    * joint.motion.transform(&q[joint.coordinates.clone()])
            }
        }
    }

    /// Forward kinematics: camera-from-link for every link (tree order) at
    /// joint vector `q`. The values of `q` are used as given (not clamped).
    pub fn forward_kinematics(
        &self,
        q: &[f64],
        link_poses: &mut [Isometry3<f64>],
    ) -> Result<(), KinematicsError> {
        self.check(q, link_poses)?;
        for t in 0..self.links.len() {
            link_poses[t] = self.pose_of(t, q, link_poses);
        }
        Ok(())
    }

    /// [`forward_kinematics`](Self::forward_kinematics) into a new vector.
    pub fn link_poses(&self, q: &[f64]) -> Result<Vec<Isometry3<f64>>, KinematicsError> {
        let mut poses = self.pose_buffer();
        self.forward_kinematics(q, &mut poses)?;
        Ok(poses)
    }

    /// Recomputes only the links that `joint` moves (its subtree), in place.
    ///
    /// `link_poses` must hold forward kinematics of a joint vector that
    /// differs from `q` only in coordinates of `joint` or of joints inside
    /// its subtree; the result then equals full forward kinematics of `q`.
    /// Costs one transform per subtree link.
    pub fn update_subtree(
        &self,
        joint: usize,
        q: &[f64],
        link_poses: &mut [Isometry3<f64>],
    ) -> Result<(), KinematicsError> {
        self.check(q, link_poses)?;
        let Some(j) = self.joints.get(joint) else {
            return Err(KinematicsError::Index {
                what: "joint",
                index: joint,
                len: self.joints.len(),
            });
        };
        for t in self.links[j.child].subtree.clone() {
            link_poses[t] = self.pose_of(t, q, link_poses);
        }
        Ok(())
    }

    /// Camera-from-box for every box ([`boxes`](Self::boxes) order) from the
    /// link poses.
    pub fn box_poses(
        &self,
        link_poses: &[Isometry3<f64>],
        box_poses: &mut [Isometry3<f64>],
    ) -> Result<(), KinematicsError> {
        if link_poses.len() != self.links.len() {
            return Err(KinematicsError::PoseCount {
                expected: self.links.len(),
                got: link_poses.len(),
            });
        }
        if box_poses.len() != self.boxes.len() {
            return Err(KinematicsError::PoseCount {
                expected: self.boxes.len(),
                got: box_poses.len(),
            });
        }
        for (out, b) in box_poses.iter_mut().zip(&self.boxes) {
            *out = link_poses[b.link] * b.offset;
        }
        Ok(())
    }

    /// A point given in link `link`'s frame, in the camera frame.
    pub fn link_point(
        &self,
        link: usize,
        point: &Point3<f64>,
        link_poses: &[Isometry3<f64>],
    ) -> Result<Point3<f64>, KinematicsError> {
        if link_poses.len() != self.links.len() {
            return Err(KinematicsError::PoseCount {
                expected: self.links.len(),
                got: link_poses.len(),
            });
        }
        match link_poses.get(link) {
            Some(pose) => Ok(pose * point),
            None => Err(KinematicsError::Index {
                what: "link",
                index: link,
                len: self.links.len(),
            }),
        }
    }

    /// Named point `point` (index into [`points`](Self::points)) in the
    /// camera frame — an end effector's position.
    pub fn point_position(
        &self,
        point: usize,
        link_poses: &[Isometry3<f64>],
    ) -> Result<Point3<f64>, KinematicsError> {
        let Some(p) = self.points.get(point) else {
            return Err(KinematicsError::Index {
                what: "point",
                index: point,
                len: self.points.len(),
            });
        };
        self.link_point(p.link, &p.position, link_poses)
    }
}

/// Coordinate suffixes of a free joint.
pub const FREE_COORDINATES: [&str; 6] = ["tx", "ty", "tz", "rx", "ry", "rz"];
