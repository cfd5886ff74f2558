//! A particle of free boxes: [`RigidState`], the pose and velocity of every
//! box.

use nalgebra::Isometry3;

use crate::process::BodyState;

/// One particle: the state of every box.
#[derive(Debug, PartialEq)]
pub struct RigidState {
    pub(super) bodies: Vec<BodyState>,
}

impl Clone for RigidState {
    fn clone(&self) -> Self {
        RigidState {
            bodies: self.bodies.clone(),
        }
    }

    /// Reuses `self`'s allocation (resampling copies states into states).
    fn clone_from(&mut self, src: &Self) {
        self.bodies.clone_from(&src.bodies);
    }
}

impl RigidState {
    /// Every body at rest at `poses`.
    pub fn at_rest(poses: &[Isometry3<f64>]) -> Self {
        RigidState {
            bodies: poses.iter().map(|p| BodyState::at_rest(*p)).collect(),
        }
    }

    /// The bodies, in object order.
    pub fn bodies(&self) -> &[BodyState] {
        &self.bodies
    }

    /// Pose of object `i`.
    #[inline]
    pub fn pose(&self, i: usize) -> &Isometry3<f64> {
        &self.bodies[i].pose
    }

    /// Body `i`, to change between frames (e.g. a lost box's re-spread,
    /// [`crate::recovery::respread`]).
    pub fn body_mut(&mut self, i: usize) -> &mut BodyState {
        &mut self.bodies[i]
    }

    /// The bodies, writable (for the process model).
    pub(crate) fn bodies_mut(&mut self) -> &mut Vec<BodyState> {
        &mut self.bodies
    }

    /// Sets every body's velocity to zero (keeping the poses).
    pub fn stop(&mut self) {
        for b in &mut self.bodies {
            b.velocity = nalgebra::Vector6::zeros();
        }
    }
}
