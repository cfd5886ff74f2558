//! Articulated scenes: kinematic trees (robots) tracked by their joint
//! coordinates with the same model as the boxes.
//!
//! # One model
//! A robot is "many rigid bodies whose poses come from the joint angles".
//! [`Articulated`] is the [`Kinematics`] of a set of [`KinematicTree`]s:
//! the state ([`ArticulatedState`]) is every tree's joint vector, with the
//! link and box poses forward kinematics gives for it; the boxes of every
//! link of every tree are the boxes the model draws. The likelihood, the
//! per-particle caches, the occlusion chain and the incremental evaluation
//! are those of [`DepthModel`] unchanged: `DepthModel<Articulated>` is the
//! articulated tracker, `DepthModel` (= `DepthModel<FreeBoxes>`) the box
//! tracker. What differs is only the state layout and the process model.
//! Scenes mixing free boxes and robots put [`crate::kinematics::FreeBoxes`]
//! and `Articulated` side by side ([`crate::scene::Scene`]) rather than
//! making a free box a one-link tree, because the box process model — a
//! damped velocity with the rotation about the box centre in camera axes —
//! is not a joint-space Wiener process, and a box must be tracked the same
//! with or without a robot beside it.
//!
//! # Noise layout and blocks
//! The noise vector has one coordinate per joint coordinate: tree after
//! tree, each tree's in its [`KinematicTree::coordinate_names`] order. Blocks
//! ([`JointBlocks`]): one per coordinate (the paper), one per limb (the
//! robot file's groups), one per tree, or one of everything (the PF).
//!
//! # Process model
//! By default the authors' Wiener process per coordinate, `q' = q + σ·√dt·w`
//! ([`JointProcessConfig::wiener`], σ = 0.2 rad/√s),
//! kept inside the joint limits by **reflection** ([`reflect`]): the
//! excess over a limit is folded back inside. Reflection keeps the proposal
//! a continuous density (clamping would put a point mass on the limit, and
//! many particles on exactly the same value), and for a symmetric random
//! walk it is the exact transition density of the reflected process, so no
//! weight correction is needed.
//!
//! Or ([`JointProcess::Velocity`], σ = 0.07 rad/√s by default) a damped
//! velocity per coordinate, as the boxes have: `v' = a·v + σ·w/√dt`, `q' = q + v'·dt`, so that the fresh
//! noise moves a coordinate as far per frame as the Wiener step and the
//! velocity carries a motion on. A coordinate reflected at a limit has its
//! velocity reversed (an odd number of folds), as a ball off a wall. The
//! velocities are part of the state only in this mode.
//!
//! # What a block moves
//! A block's coordinates belong to joints; the links a joint moves are its
//! child's subtree ([`KinematicTree::update_subtree`]), and their boxes a
//! contiguous box range. [`Articulated::propagate_block`](Kinematics::propagate_block)
//! recomputes only those link and box poses, and the incremental likelihood
//! — which re-renders the old ∪ new footprint of every box whose pose
//! changed — then re-renders and re-scores only them: a finger joint moves
//! one or two links, a shoulder joint the whole arm and hand.

use std::ops::Range;

use cpf::{Blocks, FilterError};
use depth_render::{Camera, Shape};
use nalgebra::Isometry3;
use robot::KinematicTree;

use crate::depth_model::{DepthModel, ModelConfig, ModelError, Scoring};
use crate::kinematics::{Kinematics, PosedBoxes};
use crate::process::{JointProcess, JointProcessConfig};

/// [`reflect`], and whether the folded value runs the other way (an odd
/// number of folds: a velocity along `x` is reversed there).
#[inline]
pub fn reflect_direction(x: f64, lo: f64, hi: f64) -> (f64, bool) {
    if (x >= lo && x <= hi) || x.is_nan() {
        return (x, false);
    }
    let flipped = match (lo.is_finite(), hi.is_finite()) {
        (true, true) => {
            let w = hi - lo;
            w > 0.0 && (x - lo).rem_euclid(2.0 * w) > w
        }
        (true, false) | (false, true) => true,
        (false, false) => false,
    };
    (reflect(x, lo, hi), flipped)
}

/// Reflects `x` into `[lo, hi]`: the part beyond a limit is folded back
/// from it, repeatedly (so any `x` lands inside). Infinite limits do not
/// reflect; `lo == hi` gives `lo`. NaN stays NaN.
#[inline]
pub fn reflect(x: f64, lo: f64, hi: f64) -> f64 {
    if x >= lo && x <= hi {
        return x;
    }
    if x.is_nan() {
        return x;
    }
    match (lo.is_finite(), hi.is_finite()) {
        (true, true) => {
            let w = hi - lo;
            if w <= 0.0 {
                return lo;
            }
            let y = (x - lo).rem_euclid(2.0 * w);
            let y = if y > w { 2.0 * w - y } else { y };
            (lo + y).clamp(lo, hi)
        }
        (true, false) => 2.0 * lo - x,
        (false, true) => 2.0 * hi - x,
        (false, false) => x,
    }
}

/// One particle of an articulated scene: every tree's joint coordinates
/// (and, with [`JointProcess::Velocity`], their velocities) and the link and
/// box poses forward kinematics gives for them.
#[derive(Debug, PartialEq)]
pub struct ArticulatedState {
    q: Vec<f64>,
    /// Per coordinate, per second; empty for the Wiener process.
    v: Vec<f64>,
    links: Vec<Isometry3<f64>>,
    boxes: Vec<Isometry3<f64>>,
}

impl Clone for ArticulatedState {
    fn clone(&self) -> Self {
        ArticulatedState {
            q: self.q.clone(),
            v: self.v.clone(),
            links: self.links.clone(),
            boxes: self.boxes.clone(),
        }
    }

    /// Reuses `self`'s allocations (resampling copies states into states).
    fn clone_from(&mut self, src: &Self) {
        self.q.clone_from(&src.q);
        self.v.clone_from(&src.v);
        self.links.clone_from(&src.links);
        self.boxes.clone_from(&src.boxes);
    }
}

impl ArticulatedState {
    /// Every tree's joint coordinates, tree after tree.
    pub fn joints(&self) -> &[f64] {
        &self.q
    }

    /// Their velocities per second ([`JointProcess::Velocity`]; empty for
    /// the Wiener process).
    pub fn joint_velocities(&self) -> &[f64] {
        &self.v
    }

    /// Camera-from-link of every link, tree after tree.
    pub fn link_poses(&self) -> &[Isometry3<f64>] {
        &self.links
    }

    /// Camera-from-box of every box, tree after tree.
    pub fn box_poses(&self) -> &[Isometry3<f64>] {
        &self.boxes
    }
}

impl PosedBoxes for ArticulatedState {
    #[inline]
    fn box_count(&self) -> usize {
        self.boxes.len()
    }

    #[inline]
    fn box_pose(&self, i: usize) -> &Isometry3<f64> {
        &self.boxes[i]
    }
}

/// How the noise coordinates of an articulated scene are split into CPF
/// sampling blocks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointBlocks {
    /// One block per joint coordinate (the paper).
    Coordinate,
    /// One block per group of the robot file (each arm, each hand), in the
    /// file's order; a coordinate in several groups goes with the first, and
    /// a tree's coordinates in no group form one more block.
    Limb,
    /// One block per coupled group of the robot file (e.g. a shoulder's
    /// three axes, a finger's two joints), in the file's order, and one
    /// block per coordinate in none; every robot must declare some.
    Coupled,
    /// One block per tree.
    Object,
    /// One block of everything: the bootstrap PF.
    Single,
}

/// Where one tree's pieces lie in the scene-wide vectors.
#[derive(Debug, Clone)]
struct TreeSpan {
    q: Range<usize>,
    links: Range<usize>,
    boxes: Range<usize>,
}

/// The kinematics of a set of kinematic trees (see the module docs).
#[derive(Debug, Clone)]
pub struct Articulated {
    trees: Vec<KinematicTree>,
    spans: Vec<TreeSpan>,
    /// Per scene coordinate: its tree and the joint (in that tree) it moves.
    coord_joint: Vec<(usize, usize)>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    /// Per coordinate: an angle without limits (a continuous joint), which
    /// is averaged on the circle and whose errors are wrapped.
    circular: Vec<bool>,
    sigma: Vec<f64>,
    /// Per coordinate for the current interval: σ·√dt (Wiener), the
    /// velocity kick σ/√dt (velocity).
    scale: Vec<f64>,
    kind: JointProcess,
    /// The velocity factor per 1/30 s, and for the current interval.
    damping_per_step: f64,
    damping: f64,
    /// The current interval, seconds.
    dt: f64,
}

impl Articulated {
    /// The kinematics of `trees` moved by `process`, at an interval of 1/30 s
    /// until [`Kinematics::set_interval`] is called.
    pub fn new(trees: Vec<KinematicTree>, process: JointProcessConfig) -> Result<Self, ModelError> {
        process.validate()?;
        if trees.is_empty() {
            return Err(ModelError::Mismatch("there are no robots to track".into()));
        }
        let mut spans = Vec::with_capacity(trees.len());
        let (mut coord_joint, mut lower, mut upper, mut sigma) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let mut circular = Vec::new();
        let (mut q0, mut l0, mut b0) = (0, 0, 0);
        for (t, tree) in trees.iter().enumerate() {
            let (q1, l1, b1) = (
                q0 + tree.dof(),
                l0 + tree.links().len(),
                b0 + tree.boxes().len(),
            );
            spans.push(TreeSpan {
                q: q0..q1,
                links: l0..l1,
                boxes: b0..b1,
            });
            for (c, &j) in tree.coordinate_joints().iter().enumerate() {
                coord_joint.push((t, j));
                let (lo, hi) = (tree.lower_limits()[c], tree.upper_limits()[c]);
                lower.push(lo);
                upper.push(hi);
                circular.push(
                    matches!(tree.joints()[j].motion, robot::Motion::Revolute(_))
                        && lo == f64::NEG_INFINITY
                        && hi == f64::INFINITY,
                );
                let first = tree.joint_coordinates(j).start;
                let linear = match tree.joints()[j].motion {
                    robot::Motion::Prismatic(_) => true,
                    robot::Motion::Free => c - first < 3,
                    robot::Motion::Revolute(_) | robot::Motion::Fixed => false,
                };
                sigma.push(if linear {
                    process.sigma_linear
                } else {
                    process.sigma_angle
                });
            }
            (q0, l0, b0) = (q1, l1, b1);
        }
        if b0 == 0 {
            return Err(ModelError::Mismatch(
                "the robots have no boxes to render".into(),
            ));
        }
        let mut kin = Articulated {
            trees,
            spans,
            coord_joint,
            lower,
            upper,
            circular,
            scale: sigma.clone(),
            sigma,
            kind: process.kind,
            damping_per_step: process.damping_per_step,
            damping: process.damping_per_step,
            dt: 1.0 / 30.0,
        };
        kin.set_interval(1.0 / 30.0);
        Ok(kin)
    }

    /// The trees, in scene order.
    pub fn trees(&self) -> &[KinematicTree] {
        &self.trees
    }

    /// Per scene coordinate: whether it is an angle without limits (a
    /// continuous joint), averaged on the circle ([`Articulated::mean_joints`])
    /// and compared modulo a turn ([`joint_difference`]).
    pub fn circular(&self) -> &[bool] {
        &self.circular
    }

    /// Number of joint coordinates of the scene (all trees).
    pub fn dof(&self) -> usize {
        self.coord_joint.len()
    }

    /// Tree `t`'s coordinates in the scene's joint vector.
    pub fn tree_coordinates(&self, t: usize) -> Range<usize> {
        self.spans[t].q.clone()
    }

    /// Tree `t`'s links in [`ArticulatedState::link_poses`].
    pub fn tree_links(&self, t: usize) -> Range<usize> {
        self.spans[t].links.clone()
    }

    /// Tree `t`'s boxes among the robots' boxes ([`Articulated::shapes`]
    /// order).
    pub fn tree_boxes(&self, t: usize) -> Range<usize> {
        self.spans[t].boxes.clone()
    }

    /// Every box's shape, tree after tree (what the model draws).
    pub fn shapes(&self) -> Vec<Shape> {
        self.trees.iter().flat_map(|t| t.shapes()).collect()
    }

    /// The scene's initial joint vector from the descriptions.
    pub fn initial_q(&self) -> Vec<f64> {
        self.trees
            .iter()
            .flat_map(|t| t.initial_q().iter().copied())
            .collect()
    }

    /// The state at joint vector `q` (one value per scene coordinate, within
    /// the limits; errors name the coordinate).
    pub fn state_at(&self, q: &[f64]) -> Result<ArticulatedState, ModelError> {
        if q.len() != self.dof() {
            return Err(ModelError::Mismatch(format!(
                "{} joint values for the {} joint coordinates of the scene",
                q.len(),
                self.dof()
            )));
        }
        for (c, &v) in q.iter().enumerate() {
            if !(v.is_finite() && v >= self.lower[c] && v <= self.upper[c]) {
                let (t, _) = self.coord_joint[c];
                let local = c - self.spans[t].q.start;
                return Err(ModelError::Mismatch(format!(
                    "robot \"{}\" joint {}: value {v} is outside its limits [{}, {}]",
                    self.trees[t].name(),
                    self.trees[t].coordinate_names()[local],
                    self.lower[c],
                    self.upper[c]
                )));
            }
        }
        let mut s = ArticulatedState {
            q: q.to_vec(),
            v: match self.kind {
                JointProcess::Wiener => Vec::new(),
                JointProcess::Velocity => vec![0.0; q.len()],
            },
            links: Vec::new(),
            boxes: Vec::new(),
        };
        self.pose_all(&mut s)?;
        Ok(s)
    }

    /// Forward kinematics of every tree at `s.q` into `s.links`, `s.boxes`.
    fn pose_all(&self, s: &mut ArticulatedState) -> Result<(), robot::KinematicsError> {
        let last = self.spans.last().map_or(0..0, |sp| sp.links.clone());
        s.links.resize(last.end, Isometry3::identity());
        let nb = self.spans.last().map_or(0, |sp| sp.boxes.end);
        s.boxes.resize(nb, Isometry3::identity());
        for (tree, sp) in self.trees.iter().zip(&self.spans) {
            let links = &mut s.links[sp.links.clone()];
            tree.forward_kinematics(&s.q[sp.q.clone()], links)?;
            tree.box_poses(links, &mut s.boxes[sp.boxes.clone()])?;
        }
        Ok(())
    }

    /// Recomputes the links and boxes that joint `joint` of tree `t` moves:
    /// its subtree and those of the joints that mimic it
    /// ([`KinematicTree::joint_moved_boxes`]).
    fn pose_subtree(&self, t: usize, joint: usize, s: &mut ArticulatedState) {
        let (tree, sp) = (&self.trees[t], &self.spans[t]);
        let links = &mut s.links[sp.links.clone()];
        // The buffers are sized by `pose_all` for these trees, so the sizes
        // forward kinematics checks always agree.
        let fk = tree.update_subtree(joint, &s.q[sp.q.clone()], links);
        debug_assert!(fk.is_ok(), "{fk:?}");
        for boxes in tree.joint_moved_boxes(joint) {
            for k in boxes.clone() {
                let b = &tree.boxes()[k];
                s.boxes[sp.boxes.start + k] = links[b.link] * b.offset;
            }
        }
    }

    /// The sampling blocks of `kind` for this scene.
    pub fn blocks(&self, kind: JointBlocks) -> Result<Blocks, FilterError> {
        let d = self.dof();
        match kind {
            JointBlocks::Coordinate => Blocks::per_coordinate(d),
            JointBlocks::Single => Blocks::single(d),
            JointBlocks::Object => Blocks::new(
                d,
                self.spans
                    .iter()
                    .filter(|sp| !sp.q.is_empty())
                    .map(|sp| sp.q.clone().collect())
                    .collect(),
            ),
            JointBlocks::Limb => {
                let mut taken = vec![false; d];
                let mut blocks = Vec::new();
                for (tree, sp) in self.trees.iter().zip(&self.spans) {
                    for g in tree.groups() {
                        let b: Vec<usize> = g
                            .coordinates
                            .iter()
                            .map(|&c| sp.q.start + c)
                            .filter(|&c| !std::mem::replace(&mut taken[c], true))
                            .collect();
                        if !b.is_empty() {
                            blocks.push(b);
                        }
                    }
                    let rest: Vec<usize> = sp.q.clone().filter(|&c| !taken[c]).collect();
                    if !rest.is_empty() {
                        blocks.push(rest);
                    }
                }
                Blocks::new(d, blocks)
            }
            JointBlocks::Coupled => {
                let mut blocks = Vec::new();
                for (tree, sp) in self.trees.iter().zip(&self.spans) {
                    if tree.coupled().is_empty() && !sp.q.is_empty() {
                        return Err(FilterError::InvalidBlocks(format!(
                            "robot {:?} declares no coupled joints (a `coupled` list in its description)",
                            tree.name()
                        )));
                    }
                    let mut taken = vec![false; sp.q.len()];
                    let mut tree_blocks: Vec<Vec<usize>> = Vec::new();
                    for g in tree.coupled() {
                        for &c in &g.coordinates {
                            taken[c] = true;
                        }
                        tree_blocks.push(g.coordinates.iter().map(|&c| sp.q.start + c).collect());
                    }
                    tree_blocks.extend(
                        (0..sp.q.len())
                            .filter(|&c| !taken[c])
                            .map(|c| vec![sp.q.start + c]),
                    );
                    // In the order of the coordinates (a shoulder, then its
                    // elbow, wrist and hand), whatever the file's order.
                    tree_blocks.sort_by_key(|b| b.iter().copied().min());
                    blocks.extend(tree_blocks);
                }
                Blocks::new(d, blocks)
            }
        }
    }

    /// The importance-weighted mean joint vector of `states` (weights need
    /// not be normalised; `None` when they cannot be averaged). Joints with
    /// limits are averaged as numbers (and clamped into them); continuous
    /// joints ([`Articulated::circular`]) on the circle, as the direction of
    /// the weighted mean of their unit vectors, in (−π, π].
    pub fn mean_joints<'a>(
        &self,
        states: impl ExactSizeIterator<Item = &'a ArticulatedState>,
        weights: &[f64],
    ) -> Option<Vec<f64>> {
        if states.len() == 0 || states.len() != weights.len() {
            return None;
        }
        let total: f64 = weights.iter().sum();
        if !(total.is_finite() && total > 0.0) || weights.iter().any(|w| *w < 0.0) {
            return None;
        }
        let d = self.dof();
        let mut q = vec![0.0; d];
        let any_circular = self.circular.iter().any(|&c| c);
        // Σ w·sin q for the circular coordinates (their `q` entry holds
        // Σ w·cos q).
        let mut sin = vec![0.0; if any_circular { d } else { 0 }];
        for (s, &w) in states.zip(weights) {
            if any_circular {
                for c in 0..d {
                    if self.circular[c] {
                        q[c] += w * s.q[c].cos();
                        sin[c] += w * s.q[c].sin();
                    } else {
                        q[c] += w * s.q[c];
                    }
                }
            } else {
                for (m, v) in q.iter_mut().zip(&s.q) {
                    *m += w * v;
                }
            }
        }
        for (c, m) in q.iter_mut().enumerate() {
            *m = if any_circular && self.circular[c] {
                sin[c].atan2(*m)
            } else {
                (*m / total).clamp(self.lower[c], self.upper[c])
            };
        }
        Some(q)
    }
}

/// `a − b` for joint coordinates: for a circular one (a continuous joint,
/// [`Articulated::circular`]) wrapped into [−π, π), so 3.1 against −3.1 is
/// 0.08 rad, not 6.2; for every other coordinate the plain difference.
pub fn joint_difference(a: f64, b: f64, circular: bool) -> f64 {
    let d = a - b;
    if circular {
        (d + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
    } else {
        d
    }
}

impl Kinematics for Articulated {
    type State = ArticulatedState;

    fn noise_dim(&self) -> usize {
        self.dof()
    }

    fn set_interval(&mut self, dt: f64) {
        let dt = dt.max(0.0);
        self.dt = dt;
        let r = match self.kind {
            JointProcess::Wiener => dt.sqrt(),
            // σ·√dt of displacement from a kick held for dt.
            JointProcess::Velocity if dt > 0.0 => 1.0 / dt.sqrt(),
            JointProcess::Velocity => 0.0,
        };
        for (s, sigma) in self.scale.iter_mut().zip(&self.sigma) {
            *s = sigma * r;
        }
        self.damping = self.damping_per_step.powf(dt * 30.0);
    }

    fn propagate_into(
        &self,
        previous: &ArticulatedState,
        noise: &[f64],
        out: &mut ArticulatedState,
    ) {
        out.q.clear();
        match self.kind {
            JointProcess::Wiener => {
                out.v.clear();
                out.q.extend(
                    previous
                        .q
                        .iter()
                        .zip(noise)
                        .enumerate()
                        .map(|(c, (&q, &w))| {
                            reflect(q + self.scale[c] * w, self.lower[c], self.upper[c])
                        }),
                );
            }
            JointProcess::Velocity => {
                out.v.clear();
                for (c, &w) in noise.iter().enumerate().take(previous.q.len()) {
                    let (q, v) = self.velocity_step(c, previous, w);
                    out.q.push(q);
                    out.v.push(v);
                }
            }
        }
        let fk = self.pose_all(out);
        debug_assert!(fk.is_ok(), "{fk:?}");
    }

    /// Moves the block's coordinates and recomputes only the subtrees of
    /// their joints (an ancestor's subtree once, covering its descendants').
    fn propagate_block(
        &self,
        previous: &ArticulatedState,
        noise: &[f64],
        coords: &[usize],
        out: &mut ArticulatedState,
    ) {
        self.propagate_block_shifted(previous, noise, coords, 0, out);
    }
}

impl Articulated {
    /// Coordinate `c`'s damped-velocity step from `previous` with noise `w`:
    /// the new value and velocity (reversed when reflected an odd number of
    /// times). A state without velocities starts at rest.
    #[inline]
    fn velocity_step(&self, c: usize, previous: &ArticulatedState, w: f64) -> (f64, f64) {
        let v0 = previous.v.get(c).copied().unwrap_or(0.0);
        let v = self.damping * v0 + self.scale[c] * w;
        let (q, flipped) =
            reflect_direction(previous.q[c] + v * self.dt, self.lower[c], self.upper[c]);
        (q, if flipped { -v } else { v })
    }

    /// [`Kinematics::propagate_block`] for a block whose coordinates are
    /// numbered `shift` past this scene's (the robots' part of a larger
    /// noise vector, [`crate::scene::Scene`]): coordinate `c` of `coords` is
    /// joint coordinate `c - shift`, its noise `noise[c - shift]`.
    pub(crate) fn propagate_block_shifted(
        &self,
        previous: &ArticulatedState,
        noise: &[f64],
        coords: &[usize],
        shift: usize,
        out: &mut ArticulatedState,
    ) {
        if out.q.len() != previous.q.len()
            || out.boxes.len() != previous.boxes.len()
            || out.v.len() != previous.v.len()
        {
            return self.propagate_into(previous, noise, out);
        }
        for &c in coords {
            let c = c - shift;
            match self.kind {
                JointProcess::Wiener => {
                    out.q[c] = reflect(
                        previous.q[c] + self.scale[c] * noise[c],
                        self.lower[c],
                        self.upper[c],
                    );
                }
                JointProcess::Velocity => {
                    (out.q[c], out.v[c]) = self.velocity_step(c, previous, noise[c]);
                }
            }
        }
        if let [c] = coords {
            let (t, j) = self.coord_joint[*c - shift];
            return self.pose_subtree(t, j, out);
        }
        // Joints by (tree, child link): in pre-order an ancestor comes before
        // its descendants, whose subtrees it contains.
        let mut joints: Vec<(usize, usize, usize)> = coords
            .iter()
            .map(|&c| {
                let (t, j) = self.coord_joint[c - shift];
                (t, self.trees[t].joints()[j].child, j)
            })
            .collect();
        joints.sort_unstable();
        joints.dedup();
        let mut covered: Option<(usize, Range<usize>)> = None;
        for (t, _, j) in joints {
            // Inside an ancestor's subtree, and so are the joints mimicking it.
            if let Some((ct, r)) = &covered
                && *ct == t
                && self.trees[t]
                    .joint_moved_links(j)
                    .iter()
                    .all(|m| r.start <= m.start && m.end <= r.end)
            {
                continue;
            }
            let child = self.trees[t].joints()[j].child;
            self.pose_subtree(t, j, out);
            covered = Some((t, self.trees[t].links()[child].subtree.clone()));
        }
    }
}

impl DepthModel<Articulated> {
    /// A model of the robots `trees` seen by `camera` (already downsampled),
    /// their joints moved by `config.joints` (`config.process`, the box
    /// process model, is not used), scored along `scoring`. Make the
    /// particles with [`Articulated::state_at`] via
    /// [`kinematics`](DepthModel::kinematics), their aux data with
    /// [`DepthModel::initial_aux`].
    pub fn articulated(
        trees: Vec<KinematicTree>,
        camera: &Camera,
        config: ModelConfig,
        scoring: Scoring,
    ) -> Result<Self, ModelError> {
        let kin = Articulated::new(trees, config.joints)?;
        let shapes = kin.shapes();
        DepthModel::build(&shapes, camera, config, scoring, kin)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::depth_model::ParticleCache;
    use crate::likelihood::FrameTerms;
    use crate::test_scene::{batch_call, chain, observation, two_arm, two_arm_coupled};
    use cpf::{CoordinateParticleFilter, Criterion, FilterConfig, Model, Scheme};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, StandardNormal};

    fn cam() -> Camera {
        Camera::KINECT_V1.downsample(8)
    }

    fn model(tree: KinematicTree, scoring: Scoring) -> DepthModel<Articulated> {
        DepthModel::articulated(vec![tree], &cam(), ModelConfig::default(), scoring).unwrap()
    }

    fn normals(rng: &mut ChaCha8Rng, n: usize) -> Vec<f64> {
        (0..n).map(|_| StandardNormal.sample(rng)).collect()
    }

    /// The observation of `kin` at `q` (wall, unmodelled occluder, noise).
    fn observe_at(kin: &Articulated, q: &[f64], seed: u64) -> Vec<f32> {
        let s = kin.state_at(q).unwrap();
        observation(&kin.shapes(), s.box_poses(), &cam(), seed)
    }

    /// A two-link arm whose first joint is continuous (no limits).
    fn continuous_arm() -> KinematicTree {
        let text = r#"(
            name: "wheel",
            root_pose: (xyz: (0.0, 0.0, 1.2)),
            links: [
                (name: "base", boxes: [(size: (0.08, 0.08, 0.08))]),
                (name: "l1", boxes: [(size: (0.16, 0.05, 0.05), offset: (xyz: (0.08, 0.0, 0.0)))]),
                (name: "l2", boxes: [(size: (0.14, 0.045, 0.045), offset: (xyz: (0.07, 0.0, 0.0)))]),
            ],
            joints: [
                (name: "spin", parent: "base", child: "l1", origin: (xyz: (0.04, 0.0, 0.0)),
                 kind: Continuous(axis: (0.0, 0.0, 1.0)), initial: [3.0]),
                (name: "bend", parent: "l1", child: "l2", origin: (xyz: (0.16, 0.0, 0.0)),
                 kind: Revolute(axis: (0.0, 1.0, 0.0), lower: -1.5, upper: 1.5), initial: [0.2]),
            ],
        )"#;
        let desc = robot::RobotDescription::from_ron_str(text, "wheel.ron").unwrap();
        KinematicTree::new(&desc).unwrap()
    }

    #[test]
    fn continuous_joints_are_averaged_on_the_circle_and_their_errors_wrapped() {
        let kin = Articulated::new(vec![continuous_arm()], JointProcessConfig::default()).unwrap();
        assert_eq!(kin.circular(), &[true, false]);
        // Two particles either side of ±π: the mean is π (not 0); the
        // limited joint is averaged as a number.
        let a = kin.state_at(&[3.1, 0.1]).unwrap();
        let b = kin.state_at(&[-3.1, 0.3]).unwrap();
        let m = kin.mean_joints([&a, &b].into_iter(), &[1.0, 1.0]).unwrap();
        assert!((m[0].abs() - std::f64::consts::PI).abs() < 1e-12, "{m:?}");
        assert!((m[1] - 0.2).abs() < 1e-12, "{m:?}");
        // Weighted 3:1 towards 3.1: the mean lies on the short arc, nearer 3.1.
        let m = kin.mean_joints([&a, &b].into_iter(), &[3.0, 1.0]).unwrap();
        let off = joint_difference(m[0], 3.1, true);
        assert!(off > 0.0 && off < 0.05, "{m:?}");
        // A joint vector a turn away is the same configuration.
        let c = kin.state_at(&[3.1 + std::f64::consts::TAU, 0.1]).unwrap();
        let m = kin.mean_joints([&a, &c].into_iter(), &[1.0, 1.0]).unwrap();
        assert!(joint_difference(m[0], 3.1, true).abs() < 1e-9, "{m:?}");
        // Errors: wrapped for the continuous joint only.
        assert!((joint_difference(3.1, -3.1, true) - (6.2 - std::f64::consts::TAU)).abs() < 1e-12);
        assert!((joint_difference(-3.1, 3.1, true) + (6.2 - std::f64::consts::TAU)).abs() < 1e-12);
        assert_eq!(joint_difference(3.1, -3.1, false), 3.1 + 3.1);
        assert!((joint_difference(0.5, 0.5 + 4.0 * std::f64::consts::PI, true)).abs() < 1e-12);
        // And the metrics use it: estimate 3.1 against truth −3.1 scores 0.08 rad.
        let mut acc = crate::track_robot::JointMetricsAccumulator::new(&kin);
        acc.add_frame(0, &[3.1, 0.2], &[-3.1, 0.2]).unwrap();
        let jm = acc.finish().unwrap();
        let err = 6.2 - std::f64::consts::TAU;
        assert!((jm.joints[0].rmse - err.abs()).abs() < 1e-9, "{jm:?}");
        assert_eq!(jm.joints[1].rmse, 0.0);
    }

    #[test]
    fn reflection_folds_into_the_limits() {
        assert_eq!(reflect(0.5, 0.0, 1.0), 0.5);
        assert!((reflect(1.2, 0.0, 1.0) - 0.8).abs() < 1e-12);
        assert!((reflect(-0.3, 0.0, 1.0) - 0.3).abs() < 1e-12);
        // Past both limits: 2.3 → 1.7 (fold at 1) → 0.3 (fold at 0).
        assert!((reflect(2.3, 0.0, 1.0) - 0.3).abs() < 1e-12);
        assert!((reflect(-1.6, -1.0, 1.0) + 0.4).abs() < 1e-12);
        assert_eq!(reflect(5.0, f64::NEG_INFINITY, f64::INFINITY), 5.0);
        assert_eq!(reflect(-2.0, 0.0, f64::INFINITY), 2.0);
        assert_eq!(reflect(3.0, 1.0, 1.0), 1.0);
        assert!(reflect(f64::NAN, 0.0, 1.0).is_nan());
        for i in 0..1000 {
            let x = -10.0 + 0.02 * i as f64;
            let y = reflect(x, -0.9, 3.0);
            assert!((-0.9..=3.0).contains(&y), "{x} → {y}");
        }
    }

    #[test]
    fn reflection_says_when_it_reverses() {
        assert_eq!(reflect_direction(0.5, 0.0, 1.0), (0.5, false));
        let (y, f) = reflect_direction(1.2, 0.0, 1.0);
        assert!((y - 0.8).abs() < 1e-12 && f);
        let (y, f) = reflect_direction(-0.3, 0.0, 1.0);
        assert!((y - 0.3).abs() < 1e-12 && f);
        // Two folds: running the original way again.
        let (y, f) = reflect_direction(2.3, 0.0, 1.0);
        assert!((y - 0.3).abs() < 1e-12 && !f);
        assert_eq!(reflect_direction(-2.0, 0.0, f64::INFINITY), (2.0, true));
        assert_eq!(
            reflect_direction(9.0, f64::NEG_INFINITY, f64::INFINITY),
            (9.0, false)
        );
    }

    #[test]
    fn joint_velocities_carry_on_damped_and_reverse_at_limits() {
        let cfg = JointProcessConfig {
            kind: JointProcess::Velocity,
            sigma_angle: 0.2,
            ..JointProcessConfig::default()
        };
        let mut kin = Articulated::new(vec![chain()], cfg).unwrap();
        let dt = 1.0 / 30.0;
        kin.set_interval(dt);
        let mut prev = kin.state_at(&[0.0, 0.0, 0.0]).unwrap();
        assert_eq!(prev.joint_velocities(), &[0.0; 3]);
        prev.v = vec![0.3, 0.0, -0.6];
        let mut out = prev.clone();
        // Without noise: v' = 0.8·v, q' = q + v'·dt.
        kin.propagate_into(&prev, &[0.0; 3], &mut out);
        for c in 0..3 {
            assert!((out.v[c] - 0.8 * prev.v[c]).abs() < 1e-15);
            assert!((out.q[c] - 0.8 * prev.v[c] * dt).abs() < 1e-15);
        }
        // The fresh noise alone moves a joint σ·√dt, as the Wiener step.
        let mut rest = prev.clone();
        rest.v = vec![0.0; 3];
        kin.propagate_into(&rest, &[1.0, 0.0, 0.0], &mut out);
        assert!((out.q[0] - 0.2 * dt.sqrt()).abs() < 1e-12, "{}", out.q[0]);
        // At a limit the velocity reverses: joint 0's upper limit.
        let hi = kin.upper[0];
        let mut near = kin.state_at(&[hi - 0.001, 0.0, 0.0]).unwrap();
        near.v = vec![0.6, 0.0, 0.0];
        kin.propagate_into(&near, &[0.0; 3], &mut out);
        assert!(out.q[0] < hi && out.v[0] < 0.0, "{:?} {:?}", out.q, out.v);
        // Half the interval: the damping is the square root.
        kin.set_interval(dt / 2.0);
        kin.propagate_into(&prev, &[0.0; 3], &mut out);
        assert!((out.v[0] - 0.8f64.sqrt() * 0.3).abs() < 1e-12);
        // The Wiener process keeps no velocities.
        let w = Articulated::new(vec![chain()], JointProcessConfig::wiener()).unwrap();
        assert!(w.state_at(&[0.0; 3]).unwrap().joint_velocities().is_empty());
    }

    #[test]
    fn process_noise_has_variance_dt_sigma_squared() {
        // Far from the limits the reflected walk is the plain Wiener step.
        let mut kin = Articulated::new(vec![chain()], JointProcessConfig::wiener()).unwrap();
        let dt = 1.0 / 30.0;
        kin.set_interval(dt);
        let prev = kin.state_at(&[0.0, 0.0, 0.0]).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut out = prev.clone();
        let n = 20000;
        let mut sum2 = 0.0;
        for _ in 0..n {
            kin.propagate_into(&prev, &normals(&mut rng, 3), &mut out);
            sum2 += out.joints()[1].powi(2);
        }
        let var = sum2 / n as f64;
        let expected = dt * 0.2f64.powi(2);
        assert!((var / expected - 1.0).abs() < 0.05, "{var} vs {expected}");
    }

    #[test]
    fn block_propagation_equals_full_propagation() {
        for (tree, process) in [chain(), two_arm(), two_arm_coupled()]
            .into_iter()
            .flat_map(|t| JointProcess::ALL.map(|p| (t.clone(), p)))
        {
            let cfg = JointProcessConfig {
                kind: process,
                ..JointProcessConfig::default()
            };
            let kin = Articulated::new(vec![tree], cfg).unwrap();
            let d = kin.dof();
            let mut prev = kin.state_at(&kin.initial_q()).unwrap();
            if process == JointProcess::Velocity {
                // Moving joints, some fast enough to reflect.
                prev.v = (0..d).map(|c| 4.0 * ((c as f64) * 1.7).sin()).collect();
            }
            let mut rng = ChaCha8Rng::seed_from_u64(2);
            let mut noise = vec![0.0; d];
            let mut out = prev.clone();
            kin.propagate_into(&prev, &noise, &mut out);
            for kind in [
                JointBlocks::Coordinate,
                JointBlocks::Limb,
                JointBlocks::Object,
            ] {
                let blocks = kin.blocks(kind).unwrap();
                for b in blocks.iter() {
                    let w = normals(&mut rng, b.len());
                    for (&c, &v) in b.iter().zip(&w) {
                        noise[c] = 3.0 * v; // large, so limits reflect too
                    }
                    let before = out.clone();
                    kin.propagate_block(&prev, &noise, b, &mut out);
                    let mut full = prev.clone();
                    kin.propagate_into(&prev, &noise, &mut full);
                    assert_eq!(out, full, "{kind:?} block {b:?}");
                    assert!(kin.state_at(out.joints()).is_ok(), "within limits");
                    // Only the block's joints' subtrees moved.
                    let mut moved = vec![false; out.box_count()];
                    for &c in b {
                        let (t, j) = kin.coord_joint[c];
                        for r in kin.trees[t].joint_moved_boxes(j) {
                            for k in r.clone() {
                                moved[kin.spans[t].boxes.start + k] = true;
                            }
                        }
                    }
                    for (k, m) in moved.iter().enumerate() {
                        if !m {
                            assert_eq!(before.boxes[k], out.boxes[k], "box {k}");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn blocks_of_each_kind() {
        let kin = Articulated::new(vec![two_arm()], JointProcessConfig::default()).unwrap();
        assert_eq!(kin.dof(), 30);
        assert_eq!(kin.blocks(JointBlocks::Coordinate).unwrap().len(), 30);
        let limb = kin.blocks(JointBlocks::Limb).unwrap();
        let sizes: Vec<usize> = limb.iter().map(|b| b.len()).collect();
        assert_eq!(sizes, vec![7, 8, 7, 8]);
        assert_eq!(kin.blocks(JointBlocks::Object).unwrap().len(), 1);
        assert_eq!(kin.blocks(JointBlocks::Single).unwrap().len(), 1);
        // Two trees: per-tree blocks, and the chain's groups.
        let kin =
            Articulated::new(vec![chain(), two_arm()], JointProcessConfig::default()).unwrap();
        let obj = kin.blocks(JointBlocks::Object).unwrap();
        assert_eq!(obj.block(0), &[0, 1, 2]);
        assert_eq!(obj.block(1).len(), 30);
        let limb = kin.blocks(JointBlocks::Limb).unwrap();
        assert_eq!(
            (limb.block(0), limb.block(1)),
            (&[0usize, 1][..], &[2usize][..])
        );
        assert_eq!(limb.block(2)[0], 3);
        // The chain declares no coupled joints: refused, naming it.
        let e = kin.blocks(JointBlocks::Coupled).unwrap_err().to_string();
        assert!(e.contains("chain") && e.contains("coupled"), "{e}");
    }

    /// Coupled blocks: the robot file's coupled groups and every other
    /// coordinate alone, in coordinate order, each coordinate once.
    #[test]
    fn coupled_blocks_follow_the_robot_file() {
        let kin = Articulated::new(vec![two_arm()], JointProcessConfig::default()).unwrap();
        let b = kin.blocks(JointBlocks::Coupled).unwrap();
        // Per arm: shoulder (3), elbow, wrist (3), the spreads, three
        // fingers (2 each).
        assert_eq!(b.len(), 14);
        assert_eq!(b.block(0), &[0, 1, 2]);
        assert_eq!(b.block(1), &[3]);
        assert_eq!(b.block(2), &[4, 5, 6]);
        let mut all: Vec<usize> = (0..b.len()).flat_map(|k| b.block(k).to_vec()).collect();
        all.sort_unstable();
        assert_eq!(all, (0..30).collect::<Vec<_>>());
        // The coupled hand: its mimic joints already couple the fingers, so
        // its 4 coordinates are sampled one by one.
        let kin = Articulated::new(vec![two_arm_coupled()], JointProcessConfig::default()).unwrap();
        let b = kin.blocks(JointBlocks::Coupled).unwrap();
        assert_eq!(b.len(), 14);
        assert_eq!(b.block(3).len(), 1);
        let starts: Vec<usize> = (0..b.len()).map(|k| b.block(k)[0]).collect();
        assert!(starts.windows(2).all(|w| w[0] < w[1]), "{starts:?}");
    }

    /// What a block moves on the two-arm robot: a finger's outer joint one
    /// link, its inner joint two, a shoulder the whole arm and hand (and
    /// nothing of the other arm).
    #[test]
    fn a_block_moves_its_joints_subtree() {
        let tree = two_arm();
        let j = |n: &str| tree.joint_index(n).unwrap();
        assert_eq!(tree.joint_subtree(j("left_f1_outer")).len(), 1);
        assert_eq!(tree.joint_subtree(j("left_f1_inner")).len(), 2);
        let arm = tree.joint_subtree(j("left_j1"));
        let names: Vec<&str> = arm.iter().map(|&l| tree.links()[l].name.as_str()).collect();
        assert!(names.contains(&"left_link7") && names.contains(&"left_f3_outer"));
        assert!(names.iter().all(|n| n.starts_with("left_")), "{names:?}");
        // Boxes re-placed per particle and frame by per-joint blocks (one
        // block per coordinate): Σ over joints of the subtree's boxes.
        let per_frame: usize = (0..tree.joints().len())
            .filter(|&k| !tree.joint_coordinates(k).is_empty())
            .map(|k| tree.joint_subtree_boxes(k).len())
            .sum();
        eprintln!(
            "two_arm: {} boxes; per-joint blocks re-place {per_frame} boxes per particle and frame (12 boxes, per-coordinate blocks: 72)",
            tree.boxes().len()
        );
        assert!(per_frame > 72);
    }

    #[test]
    fn bad_joint_values_are_errors_naming_the_joint() {
        let kin = Articulated::new(vec![chain()], JointProcessConfig::default()).unwrap();
        let e = kin.state_at(&[0.0, 0.0]).unwrap_err().to_string();
        assert!(e.contains("2 joint values") && e.contains('3'), "{e}");
        let e = kin.state_at(&[0.0, 2.0, 0.0]).unwrap_err().to_string();
        assert!(e.contains("j2") && e.contains("chain"), "{e}");
    }

    /// Incremental and full scoring of the same particles agree to rounding
    /// through blocks that move one joint (or one limb) per particle, a
    /// resampling, and three frames with their occlusion posteriors.
    #[test]
    fn incremental_and_full_log_likelihoods_agree_for_chains() {
        for (tree, kind) in [
            (chain(), JointBlocks::Coordinate),
            (two_arm(), JointBlocks::Coordinate),
            (two_arm(), JointBlocks::Limb),
            (two_arm_coupled(), JointBlocks::Coordinate),
            (two_arm_coupled(), JointBlocks::Limb),
        ] {
            let mut inc = model(tree.clone(), Scoring::Incremental);
            let mut full = model(tree, Scoring::Full);
            let kin = inc.kinematics().clone();
            let blocks = kin.blocks(kind).unwrap();
            let n = 8;
            let mut rng = ChaCha8Rng::seed_from_u64(4);
            let q0 = kin.initial_q();
            let gt = kin.state_at(&q0).unwrap();
            let mut prev = vec![gt.clone(); n];
            let mut states = prev.clone();
            let mut aux_i = inc.initial_aux(n);
            let mut aux_f = full.initial_aux(n);
            let mut checked = 0;
            for frame in 0..3u64 {
                inc.begin_frame(1.0 / 30.0);
                full.begin_frame(1.0 / 30.0);
                let depth = observe_at(&kin, &q0, frame);
                let (oi, of): (FrameTerms, FrameTerms) =
                    (inc.observe(&depth).unwrap(), full.observe(&depth).unwrap());
                let mut noise = vec![vec![0.0; kin.dof()]; n];
                for (pos, b) in blocks.iter().enumerate() {
                    for i in 0..n {
                        for &c in b {
                            noise[i][c] = StandardNormal.sample(&mut rng);
                        }
                        if pos == 0 {
                            kin.propagate_into(&prev[i], &noise[i], &mut states[i]);
                        } else {
                            kin.propagate_block(&prev[i], &noise[i], b, &mut states[i]);
                        }
                    }
                    let li = batch_call(&inc, &oi, frame, pos, &states, &mut aux_i);
                    let lf = batch_call(&full, &of, frame, pos, &states, &mut aux_f);
                    for (a, c) in li.iter().zip(&lf) {
                        assert!(c.is_finite());
                        assert!((a - c).abs() <= 1e-9 * c.abs().max(1.0), "{a} vs {c}");
                        checked += 1;
                    }
                    if pos == 1 {
                        let parents: Vec<usize> = (0..n).map(|i| i / 2).collect();
                        states = parents.iter().map(|&p| states[p].clone()).collect();
                        prev = parents.iter().map(|&p| prev[p].clone()).collect();
                        noise = parents.iter().map(|&p| noise[p].clone()).collect();
                        aux_i = parents.iter().map(|&p| aux_i[p].clone()).collect();
                        aux_f = parents.iter().map(|&p| aux_f[p].clone()).collect();
                    }
                }
                inc.end_frame(&oi, &states, &mut aux_i).unwrap();
                full.end_frame(&of, &states, &mut aux_f).unwrap();
                for (a, b) in aux_i.iter().zip(&aux_f) {
                    assert_eq!(inc.occlusion(a), full.occlusion(b));
                }
                prev.clone_from(&states);
            }
            assert_eq!(checked, 3 * blocks.len() * n);
        }
    }

    #[test]
    fn cpf_without_resampling_weighs_like_the_pf() {
        // With no resampling the CPF's weights after a frame are those the
        // bootstrap PF gives its final particles: w ∝ exp(L(final state)).
        let tree = chain();
        let mut m = model(tree.clone(), Scoring::Incremental);
        let kin = m.kinematics().clone();
        let n = 16;
        let init = kin.state_at(&kin.initial_q()).unwrap();
        let cfg = FilterConfig::new(kin.blocks(JointBlocks::Coordinate).unwrap())
            .with_seed(5)
            .with_resampling(Scheme::default(), Criterion::Never);
        let mut filter: CoordinateParticleFilter<ArticulatedState, ParticleCache> =
            CoordinateParticleFilter::new(cfg, vec![init; n], m.initial_aux(n)).unwrap();
        let depth = observe_at(&kin, &[0.25, -0.25, 0.35], 1);
        m.begin_frame(1.0 / 30.0);
        let obs = m.observe(&depth).unwrap();
        filter.step(&m, &obs).unwrap();
        let mut pf = model(tree, Scoring::Full);
        pf.begin_frame(1.0 / 30.0);
        let obs_pf = pf.observe(&depth).unwrap();
        let mut aux = pf.initial_aux(n);
        let l = batch_call(&pf, &obs_pf, 0, 0, filter.states(), &mut aux);
        let mx = l.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let z: f64 = l.iter().map(|v| (v - mx).exp()).sum();
        for (w, v) in filter.weights().iter().zip(&l) {
            let pf_w = (v - mx).exp() / z;
            assert!((w - pf_w).abs() < 1e-9, "{w} vs {pf_w}");
        }
        assert!(filter.weights().iter().any(|&w| w < 0.5 / n as f64));
    }
}
