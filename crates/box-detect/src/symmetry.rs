//! The rotational symmetries of a cuboid and the symmetry-aware pose error.

use nalgebra::{Isometry3, Matrix3};

/// Relative tolerance under which two edges count as equal.
const EQUAL_EDGES: f64 = 1e-3;

/// The rotations `S` (box frame) that map a box of `size` onto itself:
/// the identity and the 180° turns about its three axes, plus, when edges
/// are equal, the signed axis permutations that swap those edges. Always
/// starts with the identity.
pub(crate) fn box_symmetries(size: [f64; 3]) -> Vec<Matrix3<f64>> {
    depth_render::scene::box_symmetries(size, |a, b| {
        (a - b).abs() <= EQUAL_EDGES * a.abs().max(b.abs())
    })
}

/// The representative of `rotation` modulo the box's symmetries that is
/// closest to the identity (largest trace): one canonical pose per box.
pub(crate) fn canonical(rotation: &Matrix3<f64>, size: [f64; 3]) -> Matrix3<f64> {
    let mut best = *rotation;
    let mut best_trace = f64::NEG_INFINITY;
    for s in box_symmetries(size) {
        let r = rotation * s;
        let t = r.trace();
        if t > best_trace + 1e-12 {
            best_trace = t;
            best = r;
        }
    }
    best
}

/// Symmetry-aware errors of `estimate` against `truth` for a box of `size`
/// (full edge lengths): the translation error in metres and the rotation
/// error in radians, minimised over the box's symmetries — the 180° turns
/// about its axes, and the quarter turns and axis swaps that map equal
/// edges onto each other.
pub fn symmetric_error(
    estimate: &Isometry3<f64>,
    truth: &Isometry3<f64>,
    size: [f64; 3],
) -> (f64, f64) {
    let dt = (estimate.translation.vector - truth.translation.vector).norm();
    let re = estimate.rotation.to_rotation_matrix().into_inner();
    let rt = truth.rotation.to_rotation_matrix().into_inner();
    let rel = rt.transpose() * re;
    let angle = box_symmetries(size)
        .iter()
        .map(|s| {
            // acos of the clamped trace: rounding may push it past 3.
            let c = (((rel * s).trace() - 1.0) * 0.5).clamp(-1.0, 1.0);
            c.acos()
        })
        .fold(f64::INFINITY, f64::min);
    (dt, angle)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    #[test]
    fn group_sizes() {
        assert_eq!(box_symmetries([0.1, 0.2, 0.3]).len(), 4);
        assert_eq!(box_symmetries([0.2, 0.2, 0.3]).len(), 8);
        assert_eq!(box_symmetries([0.2, 0.2, 0.2]).len(), 24);
    }

    #[test]
    fn half_turn_is_no_error_but_quarter_turn_is() {
        let truth = Isometry3::from_parts(
            Translation3::new(0.1, 0.0, 1.0),
            UnitQuaternion::from_euler_angles(0.3, 0.2, 0.1),
        );
        let half =
            truth * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::PI);
        let (dt, dr) = symmetric_error(&half, &truth, [0.1, 0.2, 0.3]);
        assert!(dt < 1e-12 && dr < 1e-9, "{dt} {dr}");
        let quarter = truth
            * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2);
        let (_, dr) = symmetric_error(&quarter, &truth, [0.1, 0.2, 0.3]);
        assert!((dr - std::f64::consts::FRAC_PI_2).abs() < 1e-9, "{dr}");
        let (_, dr) = symmetric_error(&quarter, &truth, [0.2, 0.2, 0.3]);
        assert!(dr < 1e-9, "{dr}");
    }

    #[test]
    fn canonical_is_a_symmetric_equivalent() {
        let size = [0.1, 0.2, 0.3];
        let r = UnitQuaternion::from_euler_angles(2.5, -0.4, 1.9);
        let c = canonical(&r.to_rotation_matrix().into_inner(), size);
        let ci = Isometry3::from_parts(Translation3::identity(), UnitQuaternion::from_matrix(&c));
        let ri = Isometry3::from_parts(Translation3::identity(), r);
        assert!(symmetric_error(&ci, &ri, size).1 < 1e-9);
        assert!(c.trace() >= r.to_rotation_matrix().into_inner().trace() - 1e-12);
    }
}
