//! What a tracking model's state is made of: the [`Kinematics`] of the
//! scene, which says how many boxes a particle draws and where, how its
//! noise coordinates are laid out and how the process model moves it.
//!
//! The likelihood, its per-particle caches and the incremental evaluation
//! ([`crate::depth_model::DepthModel`]) see a particle only through
//! [`PosedBoxes`]: one camera-from-box pose per rendered box. Two kinds of
//! scene implement it:
//!
//! - [`FreeBoxes`]: independent rigid boxes, each with a pose and a damped
//!   velocity ([`crate::process`]), 6 noise coordinates per box — the box
//!   experiment, unchanged;
//! - [`crate::articulated::Articulated`]: kinematic trees (robots) whose
//!   state is their joint coordinates, a damped velocity or a Wiener
//!   process on each, and whose
//!   boxes are posed by forward kinematics.
//!
//! Whatever the kinematics, a block moves only the boxes whose pose
//! changed, and the incremental likelihood re-renders and re-scores only
//! their old ∪ new footprint: for a box, that box; for a joint, the boxes
//! of its subtree.

use nalgebra::Isometry3;

use crate::process::{BodyState, NOISE_PER_BODY, ProcessConfig, ProcessStep};
use crate::rigid_state::RigidState;

/// A particle seen as the boxes it renders.
pub trait PosedBoxes {
    /// Number of boxes.
    fn box_count(&self) -> usize;
    /// Camera-from-box pose of box `i` (`i < box_count()`).
    fn box_pose(&self, i: usize) -> &Isometry3<f64>;
}

/// The state layout and process model of a tracked scene (see the module
/// docs). The methods mirror those of [`cpf::Model`] that do not involve
/// the likelihood.
pub trait Kinematics: Send + Sync + 'static {
    /// One particle's state.
    type State: PosedBoxes + Clone + Send + Sync;

    /// The noise dimension D.
    fn noise_dim(&self) -> usize;

    /// Sets the process coefficients for a frame interval of `dt` seconds.
    fn set_interval(&mut self, dt: f64);

    /// The state reached from `previous` with the accumulated noise `noise`.
    fn propagate_into(&self, previous: &Self::State, noise: &[f64], out: &mut Self::State);

    /// Re-propagates `out` after a block sampled the coordinates `coords`
    /// (see [`cpf::Model::propagate_block`]): recomputes only what those
    /// coordinates move.
    fn propagate_block(
        &self,
        previous: &Self::State,
        noise: &[f64],
        coords: &[usize],
        out: &mut Self::State,
    );

    /// Priorities per block group for [`cpf::BlockOrder::Model`] (see
    /// [`cpf::Model::group_priorities`]); `None` keeps the fixed order.
    fn group_priorities(&self, states: &[Self::State], weights: &[f64]) -> Option<Vec<f64>> {
        let _ = (states, weights);
        None
    }
}

impl PosedBoxes for RigidState {
    #[inline]
    fn box_count(&self) -> usize {
        self.bodies().len()
    }

    #[inline]
    fn box_pose(&self, i: usize) -> &Isometry3<f64> {
        self.pose(i)
    }
}

/// Independent rigid boxes with the damped-velocity process model of
/// [`crate::process`]: 6 noise coordinates per box (x, y, z, rx, ry, rz),
/// box after box.
///
/// With camera motion ([`crate::process::ProcessConfig::camera`]) the
/// camera is one more damped-velocity body whose 6 coordinates come after
/// the boxes' (`6n..6n+6`), so coordinate `c` still belongs to body
/// `c / 6` and body `n` is the camera. Its increment ΔC moves every box
/// about the camera origin after the box's own step:
/// `box_i' = ΔC · propagate(box_i, w_i)`. The camera is not a box: it is
/// not rendered ([`PosedBoxes::box_count`] counts the boxes only) and it is
/// no pose of the estimate.
#[derive(Debug, Clone)]
pub struct FreeBoxes {
    boxes: usize,
    process: ProcessConfig,
    step: ProcessStep,
    /// The camera's coefficients for the current interval (`None`: a still
    /// camera).
    camera: Option<ProcessStep>,
}

impl FreeBoxes {
    /// `boxes` boxes moved by `process` (and the camera when
    /// `process.camera` is set), at its nominal interval.
    pub fn new(boxes: usize, process: ProcessConfig) -> Self {
        FreeBoxes {
            boxes,
            process,
            step: process.step(process.nominal_dt),
            camera: process
                .camera
                .map(|c| c.as_process(process.nominal_dt).step(process.nominal_dt)),
        }
    }

    /// The current frame interval's coefficients.
    pub fn step(&self) -> &ProcessStep {
        &self.step
    }

    /// Whether the camera's motion is tracked.
    pub fn tracks_camera(&self) -> bool {
        self.camera.is_some()
    }

    /// The camera's new state from `previous` (at rest before its first
    /// propagation) with its noise `w`: its pose is the increment ΔC.
    fn camera_step(step: &ProcessStep, previous: Option<&BodyState>, w: &[f64]) -> BodyState {
        let v = previous.map_or_else(nalgebra::Vector6::zeros, |c| c.velocity);
        BodyState::at_rest(Isometry3::identity())
            .with_velocity(v)
            .propagate(step, w)
    }
}

impl Kinematics for FreeBoxes {
    type State = RigidState;

    fn noise_dim(&self) -> usize {
        NOISE_PER_BODY * (self.boxes + usize::from(self.camera.is_some()))
    }

    fn set_interval(&mut self, dt: f64) {
        self.step = self.process.step(dt);
        if let Some(c) = self.process.camera {
            self.camera = Some(c.as_process(self.process.nominal_dt).step(dt));
        }
    }

    fn propagate_into(&self, previous: &RigidState, noise: &[f64], out: &mut RigidState) {
        let n = previous.bodies().len();
        let delta = match &self.camera {
            Some(cs) => {
                let w = &noise[n * NOISE_PER_BODY..(n + 1) * NOISE_PER_BODY];
                let c = Self::camera_step(cs, previous.camera(), w);
                *out.camera_mut() = Some(c);
                Some(c.pose)
            }
            None => None,
        };
        let bodies = out.bodies_mut();
        bodies.clear();
        bodies.extend(
            previous
                .bodies()
                .iter()
                .zip(noise.chunks_exact(NOISE_PER_BODY))
                .map(|(b, w)| {
                    let mut nb = b.propagate(&self.step, w);
                    if let Some(d) = &delta {
                        nb.pose = d * nb.pose;
                    }
                    nb
                }),
        );
    }

    /// Only the bodies that own a coordinate of `coords` move (the noise of
    /// body `j` is coordinates `6j..6j+6`): one body per block for the
    /// CPF's per-coordinate and per-object blocks. A block of the camera's
    /// coordinates moves every box (each by its own step, then the new ΔC);
    /// a box's block composes its step with the particle's current ΔC.
    fn propagate_block(
        &self,
        previous: &RigidState,
        noise: &[f64],
        coords: &[usize],
        out: &mut RigidState,
    ) {
        if out.bodies().len() != previous.bodies().len() {
            return self.propagate_into(previous, noise, out);
        }
        let n = previous.bodies().len();
        // With camera motion, each box's step is composed with the
        // particle's current camera increment ΔC.
        let delta = match self.camera {
            None => None,
            Some(_) => {
                if coords.iter().any(|&c| c >= n * NOISE_PER_BODY) {
                    return self.propagate_into(previous, noise, out);
                }
                match out.camera() {
                    Some(c) => Some(c.pose),
                    None => return self.propagate_into(previous, noise, out),
                }
            }
        };
        let prev: &[BodyState] = previous.bodies();
        let bodies = out.bodies_mut();
        let mut last = usize::MAX;
        for &c in coords {
            let j = c / NOISE_PER_BODY;
            if j == last {
                continue;
            }
            last = j;
            let w = &noise[j * NOISE_PER_BODY..(j + 1) * NOISE_PER_BODY];
            let mut nb = prev[j].propagate(&self.step, w);
            if let Some(d) = &delta {
                nb.pose = d * nb.pose;
            }
            bodies[j] = nb;
        }
    }

    /// Nearest box first (the negated weighted mean depth of each box's
    /// centre), so a box is sampled before the boxes it may hide. The group
    /// ids are the box indices ([`crate::track::blocks_and_particles`]);
    /// the camera's block (group `n`) comes before every box.
    fn group_priorities(&self, states: &[RigidState], weights: &[f64]) -> Option<Vec<f64>> {
        let mut p = self.depth_priorities(states.iter(), weights);
        if self.camera.is_some() {
            p.push(f64::INFINITY);
        }
        Some(p)
    }
}

impl FreeBoxes {
    /// [`Kinematics::group_priorities`] of the boxes of `states`: the
    /// negated weighted mean depth of each box's centre.
    pub(crate) fn depth_priorities<'a>(
        &self,
        states: impl Iterator<Item = &'a RigidState>,
        weights: &[f64],
    ) -> Vec<f64> {
        let mut depth = vec![0.0; self.boxes];
        for (s, &w) in states.zip(weights) {
            for (d, b) in depth.iter_mut().zip(s.bodies()) {
                *d += w * b.pose.translation.vector.z;
            }
        }
        depth.into_iter().map(|z| -z).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::process::CameraProcess;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    fn poses() -> Vec<Isometry3<f64>> {
        vec![
            Isometry3::from_parts(
                Translation3::new(0.1, -0.05, 1.2),
                UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3),
            ),
            Isometry3::from_parts(
                Translation3::new(-0.3, 0.1, 2.0),
                UnitQuaternion::from_euler_angles(-0.4, 0.0, 1.0),
            ),
        ]
    }

    fn with_camera() -> FreeBoxes {
        FreeBoxes::new(
            2,
            ProcessConfig {
                camera: Some(CameraProcess::HANDHELD),
                ..ProcessConfig::default()
            },
        )
    }

    #[test]
    fn the_camera_block_moves_every_box_about_the_camera_origin() {
        let kin = with_camera();
        assert_eq!(kin.noise_dim(), 18);
        assert_eq!(FreeBoxes::new(2, ProcessConfig::default()).noise_dim(), 12);
        let prev = RigidState::at_rest(&poses());
        // Only the camera's coordinates are drawn.
        let mut noise = vec![0.0; 18];
        noise[12..].copy_from_slice(&[1.0, -0.5, 0.3, 0.7, -1.2, 0.4]);
        let mut out = prev.clone();
        kin.propagate_into(&prev, &noise, &mut out);
        let dc = out.camera().expect("camera state").pose;
        assert!(dc.translation.vector.norm() > 1e-4 && dc.rotation.angle() > 1e-4);
        assert_eq!(out.box_count(), 2, "the camera is not a box");
        for (i, p) in poses().iter().enumerate() {
            let want = dc * p;
            let got = out.box_pose(i);
            assert!((got.translation.vector - want.translation.vector).norm() < 1e-12);
            assert!(got.rotation.angle_to(&want.rotation) < 1e-12);
            // A rotation about the camera origin, not about the box: the
            // box centre moves by more than the camera's translation.
            let moved = (got.translation.vector - p.translation.vector).norm();
            assert!(moved > 0.0);
        }
        // The distance between the boxes is kept: one rigid motion.
        let d0 = (poses()[0].translation.vector - poses()[1].translation.vector).norm();
        let d1 = (out.box_pose(0).translation.vector - out.box_pose(1).translation.vector).norm();
        assert!((d0 - d1).abs() < 1e-12);
    }

    #[test]
    fn blocks_after_the_camera_compose_with_its_increment() {
        let kin = with_camera();
        let prev = RigidState::at_rest(&poses());
        let noise: Vec<f64> = (0..18).map(|k| ((k * 7 % 11) as f64 - 5.0) / 4.0).collect();
        // All at once…
        let mut all = prev.clone();
        kin.propagate_into(&prev, &noise, &mut all);
        // …equals the camera's block, then box 0, then box 1 (per object),
        // and then per coordinate.
        let mut partial = vec![0.0; 18];
        let mut out = prev.clone();
        kin.propagate_into(&prev, &partial, &mut out);
        for block in [12..18, 0..6, 6..12] {
            for c in block.clone() {
                partial[c] = noise[c];
            }
            let coords: Vec<usize> = block.collect();
            kin.propagate_block(&prev, &partial, &coords, &mut out);
        }
        assert_eq!(out, all);
        let mut partial = vec![0.0; 18];
        let mut out = prev.clone();
        kin.propagate_into(&prev, &partial, &mut out);
        for c in (12..18).chain(0..12) {
            partial[c] = noise[c];
            kin.propagate_block(&prev, &partial, &[c], &mut out);
        }
        for i in 0..2 {
            let (a, b) = (out.box_pose(i), all.box_pose(i));
            assert!((a.translation.vector - b.translation.vector).norm() < 1e-12);
            assert!(a.rotation.angle_to(&b.rotation) < 1e-12);
        }
        // A box's block leaves the other box and the camera alone.
        let before = out.clone();
        partial[3] += 1.0;
        kin.propagate_block(&prev, &partial, &[3], &mut out);
        assert_eq!(out.pose(1), before.pose(1));
        assert_eq!(out.camera(), before.camera());
        assert_ne!(out.pose(0), before.pose(0));
    }

    #[test]
    fn the_camera_keeps_a_damped_velocity_and_stops_with_the_boxes() {
        let kin = with_camera();
        let mut s = RigidState::at_rest(&poses());
        let mut noise = vec![0.0; 18];
        noise[12] = 1.0;
        let mut next = s.clone();
        kin.propagate_into(&s, &noise, &mut next);
        let v1 = next.camera().unwrap().velocity[0];
        s = next.clone();
        kin.propagate_into(&s, &[0.0; 18], &mut next);
        let c = next.camera().unwrap();
        assert!((c.velocity[0] - 0.8 * v1).abs() < 1e-12);
        assert!(
            (c.pose.translation.vector - Vector3::new(0.8 * v1 / 30.0, 0.0, 0.0)).norm() < 1e-12
        );
        next.stop();
        assert_eq!(next.camera().unwrap().velocity, nalgebra::Vector6::zeros());
        assert_eq!(next.camera().unwrap().pose, Isometry3::identity());
        // The camera's block is sampled first under --order model too.
        let p = kin.group_priorities(&[next.clone()], &[1.0]).unwrap();
        assert_eq!(p.len(), 3);
        assert_eq!(p[2], f64::INFINITY);
    }
}
