//! Geometric refinement: a box of known size fitted to a segment's points
//! by robust Gauss–Newton on the box's signed distance (an ICP against
//! the exact box surface, no correspondences to search).

use nalgebra::{Isometry3, Matrix6, Translation3, UnitQuaternion, Vector3, Vector6};

/// Signed distance of `q` (box frame) to the surface of the box with half
/// extents `h`: positive outside, negative inside.
fn sdf(q: &Vector3<f64>, h: &Vector3<f64>) -> f64 {
    let d = q.abs() - h;
    let outside = Vector3::new(d.x.max(0.0), d.y.max(0.0), d.z.max(0.0)).norm();
    outside + d.x.max(d.y).max(d.z).min(0.0)
}

/// `pose` moved by `x` = (translation, rotation vector), the rotation
/// about the box centre in the camera frame.
fn moved(pose: &Isometry3<f64>, x: &Vector6<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(pose.translation.vector + Vector3::new(x[0], x[1], x[2])),
        UnitQuaternion::from_scaled_axis(Vector3::new(x[3], x[4], x[5])) * pose.rotation,
    )
}

/// Signed distance and its gradient (box frame).
fn sdf_grad(q: &Vector3<f64>, h: &Vector3<f64>) -> (f64, Vector3<f64>) {
    let d = q.abs() - h;
    let sign = Vector3::new(q.x.signum(), q.y.signum(), q.z.signum());
    let out = Vector3::new(d.x.max(0.0), d.y.max(0.0), d.z.max(0.0));
    let n = out.norm();
    if n > 0.0 {
        (n, sign.component_mul(&out) / n)
    } else {
        let i = d.imax();
        let mut g = Vector3::zeros();
        g[i] = sign[i];
        (d[i], g)
    }
}

/// Huber cost of residual `e` with scale `c`, constant beyond `4c`.
fn huber_cost(e: f64, c: f64) -> f64 {
    let a = e.abs().min(4.0 * c);
    if a <= c {
        0.5 * a * a
    } else {
        c * (a - 0.5 * c)
    }
}

/// Total robust cost of `pts` against the box at `pose`.
fn cost(pts: &[Vector3<f64>], half: &Vector3<f64>, pose: &Isometry3<f64>, c: f64) -> f64 {
    let rinv = pose.rotation.inverse();
    let t = pose.translation.vector;
    pts.iter()
        .map(|p| huber_cost(sdf(&(rinv * (p - t)), half), c))
        .sum()
}

/// Fits the box (`half` extents) to `pts` starting from `pose`:
/// Levenberg–Marquardt on the points' signed distances to the box surface
/// (analytic Jacobian), Huber weights with scale `huber` (metres), points
/// further than `4·huber` ignored.
pub(crate) fn fit_box(
    pts: &[Vector3<f64>],
    half: &Vector3<f64>,
    pose: &Isometry3<f64>,
    huber: f64,
) -> Isometry3<f64> {
    if pts.len() < 6 {
        return *pose;
    }
    let mut pose = *pose;
    let mut c0 = cost(pts, half, &pose, huber);
    let mut lambda = 1e-3;
    for _ in 0..15 {
        let rot = pose.rotation;
        let rinv = rot.inverse();
        let t = pose.translation.vector;
        let mut jtj = Matrix6::zeros();
        let mut jtr = Vector6::zeros();
        for p in pts {
            let v = p - t;
            let (e, g) = sdf_grad(&(rinv * v), half);
            let a = e.abs();
            let w = if a > 4.0 * huber {
                continue;
            } else if a <= huber {
                1.0
            } else {
                huber / a
            };
            // q = Rᵀ·exp(−ω)(p − t − δt): ∂e/∂δt = −R·g, ∂e/∂ω = (R·g) × v.
            let rg = rot * g;
            let jt = -rg;
            let jw = rg.cross(&v);
            let j = Vector6::new(jt.x, jt.y, jt.z, jw.x, jw.y, jw.z);
            jtj += w * j * j.transpose();
            jtr += w * e * j;
        }
        let mut improved = false;
        for _ in 0..4 {
            let mut a = jtj;
            for k in 0..6 {
                a[(k, k)] += lambda * jtj[(k, k)] + 1e-12;
            }
            let Some(step) = a.cholesky().map(|ch| ch.solve(&(-jtr))) else {
                lambda *= 10.0;
                continue;
            };
            let trial = moved(&pose, &step);
            let c1 = cost(pts, half, &trial, huber);
            if c1 < c0 {
                // Converged below 0.1 mm / 0.1 mrad.
                let tiny =
                    step.fixed_rows::<3>(0).norm() < 1e-4 && step.fixed_rows::<3>(3).norm() < 1e-4;
                pose = trial;
                c0 = c1;
                lambda = (lambda * 0.3).max(1e-7);
                improved = !tiny;
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    pose
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sdf_signs() {
        let h = Vector3::new(0.1, 0.2, 0.3);
        assert!((sdf(&Vector3::new(0.15, 0.0, 0.0), &h) - 0.05).abs() < 1e-12);
        assert!((sdf(&Vector3::new(0.05, 0.0, 0.0), &h) + 0.05).abs() < 1e-12);
    }

    #[test]
    fn recovers_a_shifted_box_from_its_faces() {
        let h = Vector3::new(0.1, 0.07, 0.05);
        let truth = Isometry3::from_parts(
            Translation3::new(0.05, -0.02, 1.2),
            UnitQuaternion::from_euler_angles(0.5, 0.3, -0.2),
        );
        // Points on the three faces with normals facing the camera.
        let mut pts = Vec::new();
        for (axis, sign) in [
            (0usize, 1.0f64),
            (1, 1.0),
            (2, 1.0),
            (0, -1.0),
            (1, -1.0),
            (2, -1.0),
        ] {
            let n = truth.rotation * {
                let mut v = Vector3::zeros();
                v[axis] = sign;
                v
            };
            if n.dot(&truth.translation.vector) > 0.0 {
                continue;
            }
            let (a, b) = ((axis + 1) % 3, (axis + 2) % 3);
            for i in 0..15 {
                for j in 0..15 {
                    let mut q = Vector3::zeros();
                    q[axis] = sign * h[axis];
                    q[a] = h[a] * (i as f64 / 7.0 - 1.0);
                    q[b] = h[b] * (j as f64 / 7.0 - 1.0);
                    pts.push(truth.transform_vector(&q) + truth.translation.vector);
                }
            }
        }
        let start = moved(&truth, &Vector6::new(0.01, -0.01, 0.015, 0.05, -0.05, 0.03));
        let fit = fit_box(&pts, &h, &start, 0.01);
        let dt = (fit.translation.vector - truth.translation.vector).norm();
        let dr = fit.rotation.angle_to(&truth.rotation);
        assert!(dt < 1e-4 && dr < 1e-3, "{dt} {dr}");
    }
}
