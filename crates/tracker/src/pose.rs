//! Pose maths for the tracker: applying 6-vector deltas to rigid poses and
//! averaging weighted sets of poses with correct rotation averaging.
//!
//! A pose is camera-from-object, `Isometry3<f64>`. A *delta* is a 6-vector
//! `(dx, dy, dz, rx, ry, rz)`: a translation of the object's centre in the
//! camera frame and a rotation vector (axis · angle, radians, camera-frame
//! axes) applied about the object's centre.

use nalgebra::{Isometry3, Matrix4, Translation3, UnitQuaternion, Vector3, Vector6};

/// Applies `delta` to `pose`: the centre moves by `delta[0..3]` and the
/// orientation turns by the rotation vector `delta[3..6]` about the centre
/// (left-multiplied, so the axes are camera-frame axes).
pub fn apply_delta(pose: &Isometry3<f64>, delta: &Vector6<f64>) -> Isometry3<f64> {
    let dt = Vector3::new(delta[0], delta[1], delta[2]);
    let dr = Vector3::new(delta[3], delta[4], delta[5]);
    let rotation = UnitQuaternion::from_scaled_axis(dr) * pose.rotation;
    Isometry3::from_parts(Translation3::from(pose.translation.vector + dt), rotation)
}

/// The [`weighted_mean_pose`] of each of `count` objects over `states`:
/// object `j`'s pose in a state is `pose(state, j)`. `None` as for one
/// pose (the first object that cannot be averaged stops it).
pub fn weighted_mean_poses<S>(
    states: &[S],
    count: usize,
    pose: impl Fn(&S, usize) -> Isometry3<f64>,
    weights: &[f64],
) -> Option<Vec<Isometry3<f64>>> {
    let mut buf = Vec::with_capacity(states.len());
    (0..count)
        .map(|j| {
            buf.clear();
            buf.extend(states.iter().map(|s| pose(s, j)));
            weighted_mean_pose(&buf, weights)
        })
        .collect()
}

/// Weighted mean of poses: the weighted mean of the translations and the
/// weighted quaternion average of the rotations (the principal eigenvector
/// of `Σ wᵢ qᵢ qᵢᵀ`, Markley et al. 2007), which is independent of the
/// sign of each quaternion and exact for identical rotations.
///
/// Weights need not be normalised. Returns `None` when `poses` is empty,
/// the lengths differ, or the weights are negative, non-finite or sum to 0.
pub fn weighted_mean_pose(poses: &[Isometry3<f64>], weights: &[f64]) -> Option<Isometry3<f64>> {
    if poses.is_empty() || poses.len() != weights.len() {
        return None;
    }
    if weights.iter().any(|w| !w.is_finite() || *w < 0.0) {
        return None;
    }
    let total: f64 = weights.iter().sum();
    if !(total.is_finite() && total > 0.0) {
        return None;
    }
    let mut t = Vector3::zeros();
    let mut m = Matrix4::zeros();
    for (p, &w) in poses.iter().zip(weights) {
        let w = w / total;
        t += p.translation.vector * w;
        let q = p.rotation.quaternion().coords;
        m += q * q.transpose() * w;
    }
    let eig = m.symmetric_eigen();
    let (imax, _) =
        eig.eigenvalues
            .iter()
            .enumerate()
            .fold(
                (0, f64::NEG_INFINITY),
                |acc, (i, &v)| if v > acc.1 { (i, v) } else { acc },
            );
    let v = eig.eigenvectors.column(imax).into_owned();
    // Coordinates are (i, j, k, w) in nalgebra's storage order.
    let q = nalgebra::Quaternion::new(v[3], v[0], v[1], v[2]);
    if !(q.norm().is_finite() && q.norm() > 0.0) {
        return None;
    }
    Some(Isometry3::from_parts(
        Translation3::from(t),
        UnitQuaternion::from_quaternion(q),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn pose(t: [f64; 3], axis_angle: [f64; 3]) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(t[0], t[1], t[2]),
            UnitQuaternion::from_scaled_axis(Vector3::from(axis_angle)),
        )
    }

    #[test]
    fn delta_rotates_about_the_centre() {
        let p = pose([0.1, 0.2, 1.5], [0.0, 0.3, 0.0]);
        let q = apply_delta(&p, &Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.5));
        assert!((q.translation.vector - p.translation.vector).norm() < 1e-15);
        let expected = UnitQuaternion::from_scaled_axis(Vector3::z() * 0.5) * p.rotation;
        assert!(q.rotation.angle_to(&expected) < 1e-12);
        let r = apply_delta(&p, &Vector6::new(0.01, -0.02, 0.03, 0.0, 0.0, 0.0));
        assert!((r.translation.vector - Vector3::new(0.11, 0.18, 1.53)).norm() < 1e-12);
        assert!(r.rotation.angle_to(&p.rotation) < 1e-15);
    }

    #[test]
    fn mean_of_identical_poses_is_that_pose_whatever_the_signs() {
        let p = pose([0.1, -0.2, 1.3], [0.4, -0.1, 2.9]);
        let mut flipped = p;
        flipped.rotation = UnitQuaternion::new_unchecked(-p.rotation.into_inner());
        let m = weighted_mean_pose(&[p, flipped, p], &[0.2, 0.5, 0.3]).unwrap();
        assert!(m.rotation.angle_to(&p.rotation) < 1e-9);
        assert!((m.translation.vector - p.translation.vector).norm() < 1e-12);
    }

    #[test]
    fn mean_of_symmetric_spread_is_the_centre() {
        // Rotations ±a about one axis around a base rotation average to the
        // base; a naive average of quaternion components across the ±q
        // double cover (here the base is near 180°) would not.
        let base = UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.0, 3.1));
        let mut poses = Vec::new();
        for a in [-0.2, 0.2, -0.1, 0.1] {
            let r = UnitQuaternion::from_scaled_axis(Vector3::x() * a) * base;
            poses.push(Isometry3::from_parts(Translation3::new(a, 0.0, 1.0), r));
        }
        let m = weighted_mean_pose(&poses, &[1.0; 4]).unwrap();
        assert!(
            m.rotation.angle_to(&base) < 1e-9,
            "{}",
            m.rotation.angle_to(&base)
        );
        assert!((m.translation.vector - Vector3::new(0.0, 0.0, 1.0)).norm() < 1e-12);
    }

    #[test]
    fn mean_weights_pull_towards_heavier_poses_and_small_spread_matches_rotvec_mean() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let base = UnitQuaternion::from_scaled_axis(Vector3::new(1.0, -0.5, 0.3));
        let mut poses = Vec::new();
        let mut weights = Vec::new();
        let mut rv_mean = Vector3::zeros();
        let mut wsum = 0.0;
        for _ in 0..200 {
            let d = Vector3::new(
                rng.random_range(-0.02..0.02),
                rng.random_range(-0.02..0.02),
                rng.random_range(-0.02..0.02),
            );
            let w: f64 = rng.random_range(0.0..1.0);
            poses.push(Isometry3::from_parts(
                Translation3::new(0.0, 0.0, 1.0),
                UnitQuaternion::from_scaled_axis(d) * base,
            ));
            weights.push(w);
            rv_mean += d * w;
            wsum += w;
        }
        rv_mean /= wsum;
        let m = weighted_mean_pose(&poses, &weights).unwrap();
        let expected = UnitQuaternion::from_scaled_axis(rv_mean) * base;
        // For a spread of 0.02 rad the two means agree to second order.
        assert!(
            m.rotation.angle_to(&expected) < 1e-3,
            "{}",
            m.rotation.angle_to(&expected)
        );
    }

    #[test]
    fn mean_rejects_bad_weights() {
        let p = pose([0.0; 3], [0.0; 3]);
        assert!(weighted_mean_pose(&[], &[]).is_none());
        assert!(weighted_mean_pose(&[p], &[0.0]).is_none());
        assert!(weighted_mean_pose(&[p], &[f64::NAN]).is_none());
        assert!(weighted_mean_pose(&[p, p], &[1.0]).is_none());
        assert!(weighted_mean_pose(&[p, p], &[-1.0, 2.0]).is_none());
    }
}
