//! Poses as written in robot files: a translation and URDF roll-pitch-yaw.

use nalgebra::{Isometry3, Rotation3, Translation3, UnitQuaternion};
use serde::{Deserialize, Serialize};

use crate::error::{Problem, RobotError};

/// A rigid transform as written in robot files, with its rotation as URDF
/// roll-pitch-yaw: `(xyz: (x, y, z), rpy: (r, p, y))`. (Scene and sequence
/// files write quaternions instead: `depth_render::QuaternionPoseDef`.)
///
/// `xyz` is in metres, `rpy` in radians, both default to zero (so `()` is the
/// identity). The rotation follows URDF: **fixed-axis roll, pitch, yaw** —
/// rotate by `r` about the parent's x axis, then by `p` about the parent's
/// (fixed) y axis, then by `y` about the parent's fixed z axis, i.e.
/// `R = Rz(y) · Ry(p) · Rx(r)` (nalgebra's `Rotation3::from_euler_angles(r, p, y)`).
/// The transform maps child coordinates to parent coordinates:
/// `p_parent = R · p_child + xyz`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RpyPoseDef {
    /// Translation (metres).
    #[serde(default)]
    pub xyz: [f64; 3],
    /// Fixed-axis roll, pitch, yaw (radians), as in URDF.
    #[serde(default)]
    pub rpy: [f64; 3],
}

impl RpyPoseDef {
    /// The identity.
    pub const IDENTITY: RpyPoseDef = RpyPoseDef {
        xyz: [0.0; 3],
        rpy: [0.0; 3],
    };

    /// A pose from a translation and roll-pitch-yaw.
    pub fn new(xyz: [f64; 3], rpy: [f64; 3]) -> Self {
        RpyPoseDef { xyz, rpy }
    }

    /// The transform as an isometry (parent-from-child). Does not validate:
    /// use [`RpyPoseDef::check`] first for file input.
    pub fn to_isometry(&self) -> Isometry3<f64> {
        let [x, y, z] = self.xyz;
        let [r, p, yaw] = self.rpy;
        Isometry3::from_parts(
            Translation3::new(x, y, z),
            UnitQuaternion::from_rotation_matrix(&Rotation3::from_euler_angles(r, p, yaw)),
        )
    }

    /// The file form of an isometry (roll-pitch-yaw from nalgebra's
    /// `euler_angles`, so `from_isometry(p).to_isometry()` equals `p` up to
    /// rounding).
    pub fn from_isometry(iso: &Isometry3<f64>) -> Self {
        let t = iso.translation.vector;
        let (r, p, y) = iso.rotation.euler_angles();
        RpyPoseDef {
            xyz: [t.x, t.y, t.z],
            rpy: [r, p, y],
        }
    }

    /// Checks every number is finite; `field` names the pose in the error.
    pub fn check(&self, origin: &str, field: &str) -> Result<(), RobotError> {
        check_finite(origin, &format!("{field}.xyz"), &self.xyz)?;
        check_finite(origin, &format!("{field}.rpy"), &self.rpy)
    }
}

/// Errors with [`Problem::NonFinite`] on the first non-finite value.
pub(crate) fn check_finite(origin: &str, field: &str, values: &[f64]) -> Result<(), RobotError> {
    match values.iter().find(|v| !v.is_finite()) {
        Some(&v) => Err(RobotError::invalid(origin, field, Problem::NonFinite(v))),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Point3, Vector3};

    #[test]
    fn rpy_is_fixed_axis_roll_then_pitch_then_yaw() {
        let (r, p, y) = (0.3, -0.7, 1.9);
        let pose = RpyPoseDef::new([0.1, 0.2, 0.3], [r, p, y]).to_isometry();
        let rx = Rotation3::from_axis_angle(&Vector3::x_axis(), r);
        let ry = Rotation3::from_axis_angle(&Vector3::y_axis(), p);
        let rz = Rotation3::from_axis_angle(&Vector3::z_axis(), y);
        let expected = rz * ry * rx;
        let q = Point3::new(0.4, -0.5, 0.6);
        let got = pose * q;
        let want = expected * q + Vector3::new(0.1, 0.2, 0.3);
        assert!((got - want).norm() < 1e-12, "{got} vs {want}");
        let back = RpyPoseDef::from_isometry(&pose).to_isometry();
        assert!((back * q - got).norm() < 1e-12);
    }
}
