//! The kinematic tree built from a description: link order, coordinate
//! layout, limits, mimic joints, forward kinematics (full and per subtree),
//! box poses and named points.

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
    /// Its coordinates in the joint vector (empty for fixed and mimic
    /// joints).
    pub coordinates: Range<usize>,
    /// For a mimic joint, the coordinate it follows and how (resolved through
    /// mimic chains); `None` for the others.
    pub mimic: Option<TreeMimic>,
    /// The mimic joints that follow this joint, directly or through a chain
    /// of mimic joints, in ascending index order (empty for most joints).
    /// Changing this joint's value moves their subtrees too.
    pub followers: Vec<usize>,
}

/// How a mimic joint of the tree follows a coordinate: its value is
/// `multiplier · q[coordinate] + offset`.
///
/// For a chain (a follows b, b follows c) the multipliers and offsets are
/// composed: a's value is `m_a · (m_b · q_c + o_b) + o_a`, stored as
/// multiplier `m_a · m_b` and offset `m_a · o_b + o_a`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TreeMimic {
    /// The joint named in the description's [`Mimic`](crate::Mimic) (itself
    /// possibly a mimic joint).
    pub joint: usize,
    /// The coordinate joint at the end of the chain: the joint that owns
    /// `coordinate`.
    pub source_joint: usize,
    /// The coordinate (index into `q`) it follows.
    pub coordinate: usize,
    /// The composed multiplier.
    pub multiplier: f64,
    /// The composed offset.
    pub offset: f64,
}

impl TreeMimic {
    /// The mimic joint's value for joint vector `q`.
    ///
    /// # Panics
    /// If `q` is shorter than `coordinate + 1`.
    #[inline]
    pub fn value(&self, q: &[f64]) -> f64 {
        self.multiplier * q[self.coordinate] + self.offset
    }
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
/// none for fixed ones and none for **mimic joints**, which follow another
/// joint's coordinate ([`TreeJoint::mimic`]). **Boxes** are numbered link by link (in link order),
/// each link's boxes in file order. All poses are camera-from-frame
/// (`root_pose` included).
#[derive(Debug, Clone)]
pub struct KinematicTree {
    name: String,
    root_pose: Isometry3<f64>,
    links: Vec<TreeLink>,
    joints: Vec<TreeJoint>,
    boxes: Vec<LinkBox>,
    moved_links: Vec<Vec<Range<usize>>>,
    moved_boxes: Vec<Vec<Range<usize>>>,
    coordinate_joint: Vec<usize>,
    coordinate_names: Vec<String>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    initial: Vec<f64>,
    groups: Vec<TreeGroup>,
    coupled: Vec<TreeGroup>,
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
            let dof = joint.dof();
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

        // Mimic joints: resolve each chain to the coordinate at its end
        // (validation guarantees it ends, at a one-coordinate joint).
        let file_joint: HashMap<&str, usize> = desc
            .joints
            .iter()
            .enumerate()
            .map(|(j, joint)| (joint.name.as_str(), j))
            .collect();
        let direct: Vec<Option<usize>> = desc
            .joints
            .iter()
            .map(|joint| {
                joint
                    .mimic
                    .as_ref()
                    .and_then(|m| file_joint.get(m.joint.as_str()).copied())
            })
            .collect();
        let mut mimics: Vec<Option<TreeMimic>> = vec![None; desc.joints.len()];
        let mut followers: Vec<Vec<usize>> = vec![Vec::new(); desc.joints.len()];
        for (j, joint) in desc.joints.iter().enumerate() {
            let (Some(m), Some(first)) = (&joint.mimic, direct[j]) else {
                continue;
            };
            let (mut multiplier, mut offset) = (m.multiplier, m.offset);
            let mut cur = first;
            // A chain visits each joint at most once (validation rules out
            // cycles), so the joint count bounds the walk.
            for _ in 0..desc.joints.len() {
                followers[cur].push(j);
                let (Some(next), Some(mm)) = (direct[cur], &desc.joints[cur].mimic) else {
                    break;
                };
                offset += multiplier * mm.offset;
                multiplier *= mm.multiplier;
                cur = next;
            }
            mimics[j] = Some(TreeMimic {
                joint: first,
                source_joint: cur,
                coordinate: coordinates[cur].start,
                multiplier,
                offset,
            });
        }
        for f in &mut followers {
            f.sort_unstable();
        }

        let joints: Vec<TreeJoint> = desc
            .joints
            .iter()
            .zip(coordinates)
            .zip(mimics.into_iter().zip(followers))
            .map(|((joint, coordinates), (mimic, followers))| {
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
                    mimic,
                    followers,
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

        // What each joint's value moves: its subtree and its followers'.
        let mut moved_links = Vec::with_capacity(joints.len());
        let mut moved_boxes = Vec::with_capacity(joints.len());
        for joint in &joints {
            let mut ranges: Vec<Range<usize>> = std::iter::once(joint.child)
                .chain(joint.followers.iter().map(|&f| joints[f].child))
                .map(|c| links[c].subtree.clone())
                .collect();
            ranges.sort_unstable_by_key(|r| (r.start, r.end));
            let ranges = merge_ranges(ranges);
            let boxes = merge_ranges(
                ranges
                    .iter()
                    .map(|r| links[r.start].boxes.start..links[r.end - 1].boxes.end)
                    .filter(|r| !r.is_empty())
                    .collect(),
            );
            moved_links.push(ranges);
            moved_boxes.push(boxes);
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
        let tree_groups = |list: &[crate::description::JointGroup]| -> Vec<TreeGroup> {
            list.iter()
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
                .collect()
        };
        let groups = tree_groups(&desc.groups);
        let coupled = tree_groups(&desc.coupled);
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
            moved_links,
            moved_boxes,
            coordinate_joint,
            coordinate_names,
            lower,
            upper,
            initial,
            groups,
            coupled,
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

    /// The coupled groups (the blocks of `--blocks coupled`), in
    /// description order; disjoint.
    pub fn coupled(&self) -> &[TreeGroup] {
        &self.coupled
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

    /// Whether joint `joint` is a mimic joint (it follows another joint's
    /// coordinate and has none of its own; see [`TreeJoint::mimic`]).
    ///
    /// # Panics
    /// If `joint >= joints().len()`.
    pub fn is_mimic(&self, joint: usize) -> bool {
        self.joints[joint].mimic.is_some()
    }

    /// Joint `joint`'s own subtree: its child link and the child's
    /// descendants, as ascending link indices (a contiguous run).
    ///
    /// These are the links the joint's motion moves *itself*; when other
    /// joints mimic it, changing its coordinate also moves their subtrees,
    /// which [`joint_moved_links`](Self::joint_moved_links) includes. The two
    /// agree for a joint without followers.
    ///
    /// # Panics
    /// If `joint >= joints().len()`.
    pub fn joint_subtree(&self, joint: usize) -> &[usize] {
        &self.link_ids[self.links[self.joints[joint].child].subtree.clone()]
    }

    /// The boxes of [`joint_subtree`](Self::joint_subtree)'s links: a
    /// contiguous range of box indices (the joint's own subtree; see
    /// [`joint_moved_boxes`](Self::joint_moved_boxes) for everything a change
    /// of its coordinate moves).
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

    /// Every link that changing joint `joint`'s value moves: its own subtree
    /// and the subtrees of its [followers](TreeJoint::followers), as sorted,
    /// disjoint, non-adjacent link ranges (adjacent and nested ones merged).
    /// For a joint without followers this is the one range of
    /// [`joint_subtree`](Self::joint_subtree). Precomputed.
    ///
    /// # Panics
    /// If `joint >= joints().len()`.
    pub fn joint_moved_links(&self, joint: usize) -> &[Range<usize>] {
        &self.moved_links[joint]
    }

    /// The boxes of [`joint_moved_links`](Self::joint_moved_links)' links:
    /// sorted, disjoint, non-adjacent, non-empty box ranges (empty when none
    /// of those links has a box). For a joint without followers this is
    /// [`joint_subtree_boxes`](Self::joint_subtree_boxes) (or nothing when
    /// that is empty). Precomputed.
    ///
    /// # Panics
    /// If `joint >= joints().len()`.
    pub fn joint_moved_boxes(&self, joint: usize) -> &[Range<usize>] {
        &self.moved_boxes[joint]
    }

    /// Every joint's values for joint vector `q`, in joint order, as if no
    /// joint were a mimic joint: a coordinate joint contributes its
    /// coordinates (copied from `q`), a mimic joint its value
    /// `multiplier · q[coordinate] + offset`, a fixed joint nothing. Names in
    /// [`joint_value_names`](Self::joint_value_names). Equals `q` for a robot
    /// without mimic joints; for one with, it is the joint vector of the same
    /// robot with the mimic couplings removed (and so, for example, what a
    /// URDF consumer that ignores `<mimic>` takes).
    pub fn joint_values(&self, q: &[f64]) -> Result<Vec<f64>, KinematicsError> {
        if q.len() != self.dof() {
            return Err(KinematicsError::JointCount {
                expected: self.dof(),
                got: q.len(),
            });
        }
        let mut out = Vec::with_capacity(self.dof());
        for joint in &self.joints {
            match &joint.mimic {
                Some(m) => out.push(m.value(q)),
                None => out.extend_from_slice(&q[joint.coordinates.clone()]),
            }
        }
        Ok(out)
    }

    /// The names of [`joint_values`](Self::joint_values)' entries: the
    /// [`coordinate_names`](Self::coordinate_names) with each mimic joint's
    /// name in its place in joint order.
    pub fn joint_value_names(&self) -> Vec<String> {
        let mut out = Vec::with_capacity(self.dof());
        for joint in &self.joints {
            if joint.mimic.is_some() {
                out.push(joint.name.clone());
            } else {
                out.extend_from_slice(&self.coordinate_names[joint.coordinates.clone()]);
            }
        }
        out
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
                match &joint.mimic {
                    None => {
                        link_poses[joint.parent]
                            * joint.origin
                            * joint.motion.transform(&q[joint.coordinates.clone()])
                    }
                    Some(m) => {
                        link_poses[joint.parent]
                            * joint.origin
                            * joint.motion.transform(&[m.value(q)])
                    }
                }
            }
        }
    }

    /// Forward kinematics: camera-from-link for every link (tree order) at
    /// joint vector `q`. The values of `q` are used as given (not clamped);
    /// a mimic joint moves by `multiplier · q[coordinate] + offset`
    /// ([`TreeMimic`]), whatever its own limits.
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

    /// Recomputes only the links that `joint`'s value moves, in place: its
    /// subtree and its followers' ([`joint_moved_links`](Self::joint_moved_links)),
    /// each link once, in ascending order.
    ///
    /// `link_poses` must hold forward kinematics of a joint vector that
    /// differs from `q` only in coordinates whose links moved all lie in
    /// `joint_moved_links(joint)`: `joint`'s own coordinates, or those of
    /// joints inside its subtree whose followers (if any) are inside it too.
    /// The result then equals full forward kinematics of `q`. Costs one
    /// transform per moved link.
    pub fn update_subtree(
        &self,
        joint: usize,
        q: &[f64],
        link_poses: &mut [Isometry3<f64>],
    ) -> Result<(), KinematicsError> {
        self.check(q, link_poses)?;
        let Some(moved) = self.moved_links.get(joint) else {
            return Err(KinematicsError::Index {
                what: "joint",
                index: joint,
                len: self.joints.len(),
            });
        };
        for range in moved {
            for t in range.clone() {
                link_poses[t] = self.pose_of(t, q, link_poses);
            }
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

/// Merges sorted (by start) ranges that overlap or touch.
fn merge_ranges(ranges: Vec<Range<usize>>) -> Vec<Range<usize>> {
    let mut out: Vec<Range<usize>> = Vec::with_capacity(ranges.len());
    for r in ranges {
        match out.last_mut() {
            Some(last) if r.start <= last.end => last.end = last.end.max(r.end),
            _ => out.push(r),
        }
    }
    out
}

/// Coordinate suffixes of a free joint.
pub const FREE_COORDINATES: [&str; 6] = ["tx", "ty", "tz", "rx", "ry", "rz"];
