//! A particle of free boxes: [`RigidState`], the pose and velocity of every
//! box, and with camera motion on (`--camera-motion on`) the camera's own
//! velocity and last pose increment.

use nalgebra::Isometry3;

use crate::process::BodyState;

/// One particle: the state of every box, and the camera's when its motion
/// is tracked ([`crate::process::ProcessConfig::camera`]).
#[derive(Debug, PartialEq)]
pub struct RigidState {
    pub(super) bodies: Vec<BodyState>,
    /// The camera: `pose` is the increment ΔC of the last propagation
    /// (old-camera-to-new-camera, applied to every box), `velocity` its
    /// velocity. `None` for a still camera, and before the first
    /// propagation (a camera at rest).
    pub(super) camera: Option<BodyState>,
}

impl Clone for RigidState {
    fn clone(&self) -> Self {
        RigidState {
            bodies: self.bodies.clone(),
            camera: self.camera,
        }
    }

    /// Reuses `self`'s allocation (resampling copies states into states).
    fn clone_from(&mut self, src: &Self) {
        self.bodies.clone_from(&src.bodies);
        self.camera = src.camera;
    }
}

impl RigidState {
    /// Every body at rest at `poses` (and the camera, if tracked, at rest).
    pub fn at_rest(poses: &[Isometry3<f64>]) -> Self {
        RigidState {
            bodies: poses.iter().map(|p| BodyState::at_rest(*p)).collect(),
            camera: None,
        }
    }

    /// The bodies, in object order (the camera is not one of them).
    pub fn bodies(&self) -> &[BodyState] {
        &self.bodies
    }

    /// The camera's state when its motion is tracked and the particle has
    /// been propagated: its last increment ΔC and its velocity.
    pub fn camera(&self) -> Option<&BodyState> {
        self.camera.as_ref()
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

    /// The camera, writable (for the process model).
    pub(crate) fn camera_mut(&mut self) -> &mut Option<BodyState> {
        &mut self.camera
    }

    /// Sets every body's velocity to zero (keeping the poses), the
    /// camera's too.
    pub fn stop(&mut self) {
        for b in &mut self.bodies {
            b.velocity = nalgebra::Vector6::zeros();
        }
        if let Some(c) = &mut self.camera {
            *c = BodyState::at_rest(Isometry3::identity());
        }
    }
}
