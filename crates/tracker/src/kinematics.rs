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
//!   state is their joint coordinates, a Wiener process on each, and whose
//!   boxes are posed by forward kinematics.
//!
//! Whatever the kinematics, a block moves only the boxes whose pose
//! changed, and the incremental likelihood re-renders and re-scores only
//! their old ∪ new footprint: for a box, that box; for a joint, the boxes
//! of its subtree.

use nalgebra::Isometry3;

use crate::depth_model::RigidState;
use crate::process::{BodyState, NOISE_PER_BODY, ProcessConfig, ProcessStep};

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
pub trait Kinematics: Send + Sync {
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
#[derive(Debug, Clone)]
pub struct FreeBoxes {
    boxes: usize,
    process: ProcessConfig,
    step: ProcessStep,
}

impl FreeBoxes {
    /// `boxes` boxes moved by `process`, at its nominal interval.
    pub fn new(boxes: usize, process: ProcessConfig) -> Self {
        FreeBoxes {
            boxes,
            process,
            step: process.step(process.nominal_dt),
        }
    }

    /// The current frame interval's coefficients.
    pub fn step(&self) -> &ProcessStep {
        &self.step
    }
}

impl Kinematics for FreeBoxes {
    type State = RigidState;

    fn noise_dim(&self) -> usize {
        NOISE_PER_BODY * self.boxes
    }

    fn set_interval(&mut self, dt: f64) {
        self.step = self.process.step(dt);
    }

    fn propagate_into(&self, previous: &RigidState, noise: &[f64], out: &mut RigidState) {
        let bodies = out.bodies_mut();
        bodies.clear();
        bodies.extend(
            previous
                .bodies()
                .iter()
                .zip(noise.chunks_exact(NOISE_PER_BODY))
                .map(|(b, w)| b.propagate(&self.step, w)),
        );
    }

    /// Only the bodies that own a coordinate of `coords` move (the noise of
    /// body `j` is coordinates `6j..6j+6`): one body per block for the
    /// CPF's per-coordinate and per-object blocks.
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
            bodies[j] = prev[j].propagate(&self.step, w);
        }
    }

    /// Nearest box first (the negated weighted mean depth of each box's
    /// centre), so a box is sampled before the boxes it may hide. The group
    /// ids are the box indices ([`crate::track::blocks_and_particles`]).
    fn group_priorities(&self, states: &[RigidState], weights: &[f64]) -> Option<Vec<f64>> {
        Some(self.depth_priorities(states.iter(), weights))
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
