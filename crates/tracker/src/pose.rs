//! Pose maths for the tracker: applying 6-vector deltas to rigid poses, and
//! every average of poses in the workspace — the weighted mean of a
//! particle set ([`weighted_mean_pose`]) and the symmetry-aware mean of
//! estimates of one box ([`symmetric_mean_pose`]).
//!
//! A pose is camera-from-object, `Isometry3<f64>`. A *delta* is a 6-vector
//! `(dx, dy, dz, rx, ry, rz)`: a translation of the object's centre in the
//! camera frame and a rotation vector (axis · angle, radians, camera-frame
//! axes) applied about the object's centre.

use nalgebra::{
    Isometry3, Matrix4, Quaternion, Translation3, UnitQuaternion, Vector3, Vector4, Vector6,
};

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

/// The most rounds of [`symmetric_mean_rotation`].
pub const MEAN_ITERATIONS: usize = 20;

/// The rotation among `r·s` (`s` in `symmetries`) closest to `target`,
/// with its quaternion in `target`'s hemisphere; and the index of `s`.
fn closest_equivalent(
    r: &UnitQuaternion<f64>,
    target: &UnitQuaternion<f64>,
    symmetries: &[UnitQuaternion<f64>],
) -> (usize, Vector4<f64>) {
    let mut best = (0, f64::INFINITY, *r);
    for (k, s) in symmetries.iter().enumerate() {
        let q = r * s;
        let a = target.angle_to(&q);
        if a < best.1 {
            best = (k, a, q);
        }
    }
    let mut c = best.2.quaternion().coords;
    if c.dot(&target.quaternion().coords) < 0.0 {
        c = -c;
    }
    (best.0, c)
}

/// The symmetry-aware mean of `rotations`: each
/// rotation is mapped to its equivalent under `symmetries` (from
/// [`crate::metrics::symmetry_rotations`]; just the identity for none) closest to the
/// current mean, sign-aligned, averaged and normalised, starting from the
/// first rotation and repeating until the chosen equivalents no longer
/// change (at most [`MEAN_ITERATIONS`] rounds). `None` when `rotations` is
/// empty or the aligned quaternions cancel out.
pub fn symmetric_mean_rotation(
    rotations: &[UnitQuaternion<f64>],
    symmetries: &[UnitQuaternion<f64>],
) -> Option<UnitQuaternion<f64>> {
    let identity = [UnitQuaternion::identity()];
    let symmetries = if symmetries.is_empty() {
        &identity[..]
    } else {
        symmetries
    };
    let mut mean = *rotations.first()?;
    let mut picks: Vec<usize> = Vec::new();
    for _ in 0..MEAN_ITERATIONS {
        let mut sum = Vector4::zeros();
        let mut now = Vec::with_capacity(rotations.len());
        for r in rotations {
            let (k, c) = closest_equivalent(r, &mean, symmetries);
            sum += c;
            now.push(k);
        }
        mean = UnitQuaternion::try_new(Quaternion::from(sum), 1e-12)?;
        if now == picks {
            break;
        }
        picks = now;
    }
    let finite = mean.quaternion().coords.iter().all(|v| v.is_finite());
    finite.then_some(mean)
}

/// The mean pose of `poses` with the symmetries of their shape: the
/// arithmetic mean of the translations and the [`symmetric_mean_rotation`]
/// of the rotations. `None` when there are no
/// poses or they cannot be averaged.
pub fn symmetric_mean_pose(
    poses: &[Isometry3<f64>],
    symmetries: &[UnitQuaternion<f64>],
) -> Option<Isometry3<f64>> {
    if poses.is_empty() {
        return None;
    }
    let t = poses
        .iter()
        .fold(Vector3::zeros(), |acc, p| acc + p.translation.vector)
        / poses.len() as f64;
    if !t.iter().all(|v| v.is_finite()) {
        return None;
    }
    let rotations: Vec<UnitQuaternion<f64>> = poses.iter().map(|p| p.rotation).collect();
    let r = symmetric_mean_rotation(&rotations, symmetries)?;
    Some(Isometry3::from_parts(Translation3::from(t), r))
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

    mod symmetric {
        use super::super::*;
        use crate::metrics::{rotation_error, symmetry_rotations};
        use depth_render::Shape;
        use std::f64::consts::PI;

        fn boxed(a: f64, b: f64, c: f64) -> Shape {
            Shape::Box { size: [a, b, c] }
        }

        fn rot(v: [f64; 3]) -> UnitQuaternion<f64> {
            UnitQuaternion::from_scaled_axis(Vector3::from(v))
        }

        fn pose(t: [f64; 3], r: [f64; 3]) -> Isometry3<f64> {
            Isometry3::from_parts(Translation3::new(t[0], t[1], t[2]), rot(r))
        }

        #[test]
        fn symmetric_mean_undoes_box_symmetries() {
            let shape = boxed(0.1, 0.2, 0.3);
            let sym = symmetry_rotations(&shape);
            let base = rot([0.3, -0.2, 0.9]);
            let flip_y = rot([0.0, PI, 0.0]);
            let flip_z = rot([0.0, 0.0, PI]);
            // Rotations ±0.1 rad about x from `base`, reported in different
            // symmetric forms: the mean is `base` (up to a symmetry).
            let a = base * rot([0.1, 0.0, 0.0]);
            let b = base * rot([-0.1, 0.0, 0.0]);
            let rots = [a, b * flip_y, a * flip_z, b];
            let m = symmetric_mean_rotation(&rots, &sym).unwrap();
            assert!(rotation_error(&m, &base, &sym) < 1e-9, "{m:?}");
            // Without symmetries, the flipped ones pull the mean far away.
            let plain = symmetric_mean_rotation(&rots, &[]).unwrap();
            assert!(rotation_error(&plain, &base, &sym) > 0.05);
            // Starting from a flipped first run changes nothing.
            let rots2 = [b * flip_y, a, b, a * flip_z];
            let m2 = symmetric_mean_rotation(&rots2, &sym).unwrap();
            assert!(rotation_error(&m2, &base, &sym) < 1e-9);
            // q and -q are the same rotation.
            let neg = UnitQuaternion::new_unchecked(-a.into_inner());
            let m3 = symmetric_mean_rotation(&[a, neg, b], &[]).unwrap();
            let want = symmetric_mean_rotation(&[a, a, b], &[]).unwrap();
            assert!(m3.angle_to(&want) < 1e-12);
            // A cube: 90° turns are symmetries too.
            let cube = symmetry_rotations(&boxed(0.2, 0.2, 0.2));
            let quarter = rot([PI / 2.0, 0.0, 0.0]);
            let m4 = symmetric_mean_rotation(&[a, b * quarter], &cube).unwrap();
            assert!(rotation_error(&m4, &base, &cube) < 1e-9);
            assert!(symmetric_mean_rotation(&[], &sym).is_none());
        }

        #[test]
        fn mean_pose_averages_translations() {
            let sym = symmetry_rotations(&boxed(0.1, 0.2, 0.3));
            let m = symmetric_mean_pose(
                &[
                    pose([0.0, 0.0, 1.0], [0.0; 3]),
                    pose([0.2, 0.4, 1.2], [0.0, PI, 0.0]),
                ],
                &sym,
            )
            .unwrap();
            assert!((m.translation.vector - Vector3::new(0.1, 0.2, 1.1)).norm() < 1e-12);
            assert!(rotation_error(&m.rotation, &UnitQuaternion::identity(), &sym) < 1e-9);
            assert!(symmetric_mean_pose(&[], &sym).is_none());
            let nan = pose([f64::NAN, 0.0, 1.0], [0.0; 3]);
            assert!(symmetric_mean_pose(&[nan], &sym).is_none());
        }
    }
}
