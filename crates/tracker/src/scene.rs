//! Scenes of free boxes and robots together: [`Scene`], the [`Kinematics`]
//! that puts [`FreeBoxes`] and [`Articulated`] side by side.
//!
//! # One state, two parts
//! A particle ([`SceneState`]) is the boxes' [`RigidState`] (pose and
//! damped velocity per box, [`crate::process`]) followed by the robots'
//! [`ArticulatedState`] (every joint coordinate, links posed by forward
//! kinematics). The boxes it renders are the free boxes first, then every
//! robot link box, so one likelihood, one per-pixel occlusion chain and
//! one incremental evaluation score them together: a box in front of an
//! arm hides it exactly as it hides another box.
//!
//! # Noise layout and blocks
//! The noise vector is the boxes' (6 per box, box after box) followed by
//! the robots' (one per joint coordinate): robot coordinate `c` is scene
//! coordinate `6·boxes + c`. [`Scene::blocks`] lays the boxes' blocks
//! (per coordinate, per box, or split) before the robots' (per joint, per
//! limb or per robot); the PF is one block of everything.
//!
//! Why not one-link trees with a free joint for the boxes? The box process
//! model — a damped velocity, the rotation about the box centre in camera
//! axes — is not a joint-space Wiener process, and a box must be tracked
//! the same whether or not a robot shares its scene. A scene without
//! boxes behaves exactly as [`Articulated`] alone (the same noise, blocks
//! and arithmetic), and box-only scenes are tracked by
//! [`crate::track::track_sequence`] with [`FreeBoxes`], unchanged.

use std::ops::Range;

use cpf::{Blocks, FilterError};
use depth_render::{Camera, Shape};
use nalgebra::Isometry3;
use robot::KinematicTree;

use crate::articulated::{Articulated, ArticulatedState, JointBlocks};
pub use crate::config::BoxBlocks;
use crate::depth_model::{DepthModel, ModelConfig, ModelError, RigidState, Scoring};
use crate::kinematics::{FreeBoxes, Kinematics, PosedBoxes};
use crate::process::NOISE_PER_BODY;

/// One particle of a [`Scene`]: the free boxes, then the robots.
#[derive(Debug, PartialEq)]
pub struct SceneState {
    boxes: RigidState,
    robots: ArticulatedState,
}

impl Clone for SceneState {
    fn clone(&self) -> Self {
        SceneState {
            boxes: self.boxes.clone(),
            robots: self.robots.clone(),
        }
    }

    /// Reuses `self`'s allocations (resampling copies states into states).
    fn clone_from(&mut self, src: &Self) {
        self.boxes.clone_from(&src.boxes);
        self.robots.clone_from(&src.robots);
    }
}

impl SceneState {
    /// The free boxes' part.
    pub fn boxes(&self) -> &RigidState {
        &self.boxes
    }

    /// The robots' part.
    pub fn robots(&self) -> &ArticulatedState {
        &self.robots
    }

    /// Sets every box's velocity to zero (the joints carry none).
    pub fn stop(&mut self) {
        self.boxes.stop();
    }
}

impl PosedBoxes for SceneState {
    #[inline]
    fn box_count(&self) -> usize {
        self.boxes.bodies().len() + self.robots.box_count()
    }

    #[inline]
    fn box_pose(&self, i: usize) -> &Isometry3<f64> {
        let n = self.boxes.bodies().len();
        if i < n {
            self.boxes.pose(i)
        } else {
            self.robots.box_pose(i - n)
        }
    }
}

/// The kinematics of free boxes and robots in one scene (see the module
/// docs).
#[derive(Debug, Clone)]
pub struct Scene {
    boxes: FreeBoxes,
    box_shapes: Vec<Shape>,
    robots: Articulated,
}

impl Scene {
    /// Free boxes of `box_shapes` moved by `config.process` and the robots
    /// `trees` moved by `config.joints`.
    pub fn new(
        box_shapes: Vec<Shape>,
        trees: Vec<KinematicTree>,
        config: &ModelConfig,
    ) -> Result<Self, ModelError> {
        Ok(Scene {
            boxes: FreeBoxes::new(box_shapes.len(), config.process),
            box_shapes,
            robots: Articulated::new(trees, config.joints)?,
        })
    }

    /// Number of free boxes.
    pub fn box_count(&self) -> usize {
        self.box_shapes.len()
    }

    /// The robots' kinematics.
    pub fn robots(&self) -> &Articulated {
        &self.robots
    }

    /// The scene coordinates of the robots' joints (after the boxes').
    pub fn robot_coordinates(&self) -> Range<usize> {
        let s = self.shift();
        s..s + self.robots.dof()
    }

    /// Index of the first robot coordinate in the noise vector.
    fn shift(&self) -> usize {
        NOISE_PER_BODY * self.box_shapes.len()
    }

    /// Every rendered box's shape: the free boxes, then the robots' links.
    pub fn shapes(&self) -> Vec<Shape> {
        let mut s = self.box_shapes.clone();
        s.extend(self.robots.shapes());
        s
    }

    /// The state with the free boxes at rest at `poses` and the robots at
    /// joint vector `q` (errors name what is wrong).
    pub fn state_at(&self, poses: &[Isometry3<f64>], q: &[f64]) -> Result<SceneState, ModelError> {
        if poses.len() != self.box_count() {
            return Err(ModelError::Mismatch(format!(
                "{} box poses for the {} boxes of the scene",
                poses.len(),
                self.box_count()
            )));
        }
        Ok(SceneState {
            boxes: RigidState::at_rest(poses),
            robots: self.robots.state_at(q)?,
        })
    }

    /// The sampling blocks: the boxes' of `boxes` kind, then the robots' of
    /// `robots` kind; `None` for both gives the PF's single block. Every
    /// block is its own group except a box's blocks, which share the box's
    /// (a reordering keeps them together, as for box scenes:
    /// [`crate::config::box_blocks`] lays them out).
    pub fn blocks(&self, split: Option<(BoxBlocks, JointBlocks)>) -> Result<Blocks, FilterError> {
        let (nb, shift) = (self.box_count(), self.shift());
        let dim = shift + self.robots.dof();
        let Some((boxes, robots)) = split else {
            return Blocks::single(dim);
        };
        let (mut list, mut groups) = (Vec::new(), Vec::new());
        if nb > 0 {
            let b = crate::config::box_blocks(Some(boxes), nb, false)?;
            list.extend(b.iter().map(<[usize]>::to_vec));
            groups.extend((0..b.len()).map(|k| b.group(k)));
        }
        let joint = self.robots.blocks(robots)?;
        for (k, b) in joint.iter().enumerate() {
            list.push(b.iter().map(|&c| c + shift).collect());
            groups.push(nb + k);
        }
        Blocks::new(dim, list)?.with_groups(groups)
    }

    /// The importance-weighted mean box poses and joint vector of `states`
    /// (`None` when the weights cannot be averaged).
    pub fn mean(
        &self,
        states: &[SceneState],
        weights: &[f64],
    ) -> Option<(Vec<Isometry3<f64>>, Vec<f64>)> {
        let q = self
            .robots
            .mean_joints(states.iter().map(|s| &s.robots), weights)?;
        let poses = crate::pose::weighted_mean_poses(
            states,
            self.box_count(),
            |s, j| *s.boxes.pose(j),
            weights,
        )?;
        Some((poses, q))
    }
}

impl Kinematics for Scene {
    type State = SceneState;

    fn noise_dim(&self) -> usize {
        self.shift() + self.robots.dof()
    }

    fn set_interval(&mut self, dt: f64) {
        self.boxes.set_interval(dt);
        self.robots.set_interval(dt);
    }

    fn propagate_into(&self, previous: &SceneState, noise: &[f64], out: &mut SceneState) {
        let (b, r) = noise.split_at(self.shift());
        self.boxes
            .propagate_into(&previous.boxes, b, &mut out.boxes);
        self.robots
            .propagate_into(&previous.robots, r, &mut out.robots);
    }

    /// A block of box coordinates moves only its boxes, one of joint
    /// coordinates only its joints' subtrees; a block of both (the PF's)
    /// moves both parts.
    fn propagate_block(
        &self,
        previous: &SceneState,
        noise: &[f64],
        coords: &[usize],
        out: &mut SceneState,
    ) {
        let shift = self.shift();
        let (b, r) = noise.split_at(shift);
        if coords.iter().all(|&c| c >= shift) {
            self.robots.propagate_block_shifted(
                &previous.robots,
                r,
                coords,
                shift,
                &mut out.robots,
            );
        } else if coords.iter().all(|&c| c < shift) {
            self.boxes
                .propagate_block(&previous.boxes, b, coords, &mut out.boxes);
        } else {
            let (bc, rc): (Vec<usize>, Vec<usize>) = coords.iter().partition(|&&c| c < shift);
            self.boxes
                .propagate_block(&previous.boxes, b, &bc, &mut out.boxes);
            self.robots
                .propagate_block_shifted(&previous.robots, r, &rc, shift, &mut out.robots);
        }
    }

    /// The boxes nearest first, as in box scenes; each robot block group
    /// after the boxes nearer than the robot's mean box depth.
    fn group_priorities(&self, states: &[SceneState], weights: &[f64]) -> Option<Vec<f64>> {
        let mut p = self
            .boxes
            .depth_priorities(states.iter().map(|s| &s.boxes), weights);
        let mut depth = 0.0;
        for (s, &w) in states.iter().zip(weights) {
            let poses = s.robots.box_poses();
            let z: f64 = poses.iter().map(|b| b.translation.vector.z).sum();
            depth += w * z / poses.len().max(1) as f64;
        }
        // One priority per possible robot block (there are at most as many
        // as joint coordinates).
        p.extend(std::iter::repeat_n(-depth, self.robots.dof()));
        Some(p)
    }
}

impl DepthModel<Scene> {
    /// A model of the free boxes `box_shapes` and the robots `trees` seen by
    /// `camera` (already downsampled), the boxes moved by `config.process`,
    /// the joints by `config.joints`, scored along `scoring`. Make the
    /// particles with [`Scene::state_at`] via
    /// [`kinematics`](DepthModel::kinematics), their aux data with
    /// [`DepthModel::initial_aux`].
    pub fn scene(
        box_shapes: Vec<Shape>,
        trees: Vec<KinematicTree>,
        camera: &Camera,
        config: ModelConfig,
        scoring: Scoring,
    ) -> Result<Self, ModelError> {
        config.validate()?;
        if config.process.camera.is_some() {
            return Err(ModelError::Mismatch(
                "camera-motion: the camera's motion is tracked in scenes of boxes only, not with robots"
                    .into(),
            ));
        }
        let kin = Scene::new(box_shapes, trees, &config)?;
        let shapes = kin.shapes();
        DepthModel::build(&shapes, camera, config, scoring, kin)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::depth_model::ParticleCache;
    use crate::test_scene::{chain, observation, scene, two_arm};
    use cpf::{CoordinateParticleFilter, Criterion, FilterConfig, Scheme};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, StandardNormal};

    /// The three test boxes and the chain.
    fn mixed(scoring: Scoring) -> (DepthModel<Scene>, Vec<Isometry3<f64>>) {
        let (shapes, poses, cam) = scene();
        let m = DepthModel::scene(shapes, vec![chain()], &cam, ModelConfig::default(), scoring)
            .unwrap();
        (m, poses)
    }

    #[test]
    fn blocks_put_the_boxes_before_the_robots() {
        let (m, _) = mixed(Scoring::Full);
        let kin = m.kinematics();
        assert_eq!(kin.noise_dim(), 18 + 3);
        assert_eq!(kin.robot_coordinates(), 18..21);
        let per = kin
            .blocks(Some((BoxBlocks::Coordinate, JointBlocks::Coordinate)))
            .unwrap();
        assert_eq!(per.len(), 21);
        assert_eq!(
            (per.block(17), per.block(18)),
            (&[17usize][..], &[18usize][..])
        );
        // A box's six blocks share its group; each joint is its own.
        assert_eq!((per.group(0), per.group(5), per.group(6)), (0, 0, 1));
        assert_eq!((per.group(18), per.group(20)), (3, 5));
        let limb = kin
            .blocks(Some((BoxBlocks::Object, JointBlocks::Limb)))
            .unwrap();
        let sizes: Vec<usize> = limb.iter().map(|b| b.len()).collect();
        assert_eq!(sizes, vec![6, 6, 6, 2, 1]);
        assert_eq!(limb.block(3), &[18, 19]);
        let split = kin
            .blocks(Some((BoxBlocks::Split, JointBlocks::Object)))
            .unwrap();
        assert_eq!(split.len(), 7);
        assert_eq!(split.block(1), &[3, 4, 5]);
        assert_eq!(kin.blocks(None).unwrap().len(), 1);
    }

    #[test]
    fn block_propagation_equals_full_propagation() {
        let (m, poses) = mixed(Scoring::Full);
        let kin = m.kinematics().clone();
        let prev = kin.state_at(&poses, chain().initial_q()).unwrap();
        let d = kin.noise_dim();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for split in [
            None,
            Some((BoxBlocks::Coordinate, JointBlocks::Coordinate)),
            Some((BoxBlocks::Split, JointBlocks::Limb)),
        ] {
            let mut noise = vec![0.0; d];
            let mut out = prev.clone();
            kin.propagate_into(&prev, &noise, &mut out);
            for b in kin.blocks(split).unwrap().iter() {
                for &c in b {
                    let w: f64 = StandardNormal.sample(&mut rng);
                    noise[c] = 2.0 * w;
                }
                let before = out.clone();
                kin.propagate_block(&prev, &noise, b, &mut out);
                let mut full = prev.clone();
                kin.propagate_into(&prev, &noise, &mut full);
                assert_eq!(out, full, "{split:?} block {b:?}");
                // A box block leaves the robot alone and the other way round.
                if b.iter().all(|&c| c < 18) {
                    assert_eq!(out.robots, before.robots);
                }
                if b.iter().all(|&c| c >= 18) {
                    assert_eq!(out.boxes, before.boxes);
                }
            }
        }
    }

    /// One frame of the CPF without resampling: the weights are the
    /// likelihoods of the final states, so the incremental scoring (boxes in
    /// front of links, links moved by joint blocks) must give the full
    /// scoring's weights to rounding, and the states are the same.
    #[test]
    fn incremental_and_full_scoring_agree_on_boxes_and_links() {
        let run = |scoring| {
            let (mut m, poses) = mixed(scoring);
            let kin = m.kinematics().clone();
            let init = kin.state_at(&poses, chain().initial_q()).unwrap();
            let blocks = kin
                .blocks(Some((BoxBlocks::Coordinate, JointBlocks::Coordinate)))
                .unwrap();
            let cfg = FilterConfig::new(blocks)
                .with_seed(4)
                .with_resampling(Scheme::default(), Criterion::Never);
            let n = 12;
            let mut f: CoordinateParticleFilter<SceneState, ParticleCache> =
                CoordinateParticleFilter::new(cfg, vec![init; n], m.initial_aux(n)).unwrap();
            let shapes = kin.shapes();
            let truth = kin.state_at(&poses, &[0.3, -0.2, 0.5]).unwrap();
            let posed: Vec<Isometry3<f64>> =
                (0..shapes.len()).map(|i| *truth.box_pose(i)).collect();
            for frame in 0..3 {
                let depth = observation(&shapes, &posed, &Camera::KINECT_V1.downsample(8), frame);
                m.begin_frame(1.0 / 30.0);
                let obs = m.observe(&depth).unwrap();
                f.step(&m, &obs).unwrap();
            }
            (f.states().to_vec(), f.weights().to_vec())
        };
        let (si, wi) = run(Scoring::Incremental);
        let (sf, wf) = run(Scoring::Full);
        assert_eq!(si, sf);
        for (a, b) in wi.iter().zip(&wf) {
            assert!((a - b).abs() <= 1e-9, "{a} vs {b}");
        }
        assert!(wi.iter().any(|&w| w < 0.5 / wi.len() as f64), "not flat");
    }

    /// A scene without boxes is the robots' own model: the same states and
    /// bit-identical weights through two frames of the CPF.
    #[test]
    fn a_scene_without_boxes_tracks_as_the_robots_alone() {
        let cam = Camera::KINECT_V1.downsample(8);
        let tree = two_arm();
        let cfg = ModelConfig::default();
        let mut alone =
            DepthModel::articulated(vec![tree.clone()], &cam, cfg, Scoring::Incremental).unwrap();
        let mut both = DepthModel::scene(
            Vec::new(),
            vec![tree.clone()],
            &cam,
            cfg,
            Scoring::Incremental,
        )
        .unwrap();
        let ka = alone.kinematics().clone();
        let kb = both.kinematics().clone();
        let q0 = ka.initial_q();
        let blocks = ka.blocks(JointBlocks::Coordinate).unwrap();
        assert_eq!(
            kb.blocks(Some((BoxBlocks::Coordinate, JointBlocks::Coordinate)))
                .unwrap()
                .iter()
                .collect::<Vec<_>>(),
            blocks.iter().collect::<Vec<_>>()
        );
        let fc = |b: Blocks| {
            FilterConfig::new(b)
                .with_seed(8)
                .with_resampling(Scheme::Systematic, Criterion::EssBelow(0.5))
        };
        let n = 40;
        let mut fa: CoordinateParticleFilter<ArticulatedState, ParticleCache> =
            CoordinateParticleFilter::new(
                fc(blocks.clone()),
                vec![ka.state_at(&q0).unwrap(); n],
                alone.initial_aux(n),
            )
            .unwrap();
        let mut fb: CoordinateParticleFilter<SceneState, ParticleCache> =
            CoordinateParticleFilter::new(
                fc(blocks),
                vec![kb.state_at(&[], &q0).unwrap(); n],
                both.initial_aux(n),
            )
            .unwrap();
        let mut q = q0.clone();
        q[0] += 0.05;
        q[3] -= 0.05;
        let depth = crate::synthetic::render_depth(&ka, &q, &Camera::KINECT_V1).unwrap();
        let small = crate::config::downsample_depth(&depth, 640, 480, 8);
        for _ in 0..2 {
            alone.begin_frame(1.0 / 30.0);
            both.begin_frame(1.0 / 30.0);
            let (oa, ob) = (
                alone.observe(&small).unwrap(),
                both.observe(&small).unwrap(),
            );
            fa.step(&alone, &oa).unwrap();
            fb.step(&both, &ob).unwrap();
        }
        assert_eq!(fa.weights(), fb.weights());
        for (a, b) in fa.states().iter().zip(fb.states()) {
            assert_eq!(a, b.robots());
        }
    }
}
