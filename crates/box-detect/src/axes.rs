//! Box orientations and extents from one segment, and the candidate poses
//! they give for a box of known size.

use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};

use crate::DetectConfig;
use crate::grid::Grid;
use crate::segment::{Cloud, Segment};
use crate::symmetry::canonical;

/// A segment's box frame: three orthonormal axes, each pointing towards
/// the camera, and the visible extent of the segment along each.
pub(crate) struct SegmentFrame {
    pub axes: [Vector3<f64>; 3],
    pub lo: [f64; 3],
    pub hi: [f64; 3],
    /// Grid pixel size at the segment's mean depth (m).
    pub pixel: f64,
    /// |cos| of the angle between each axis and the line of sight.
    pub facing: [f64; 3],
}

/// The dominant direction among `normals` (within ~15°), refined by
/// mean shift; `None` if there are no normals. Returns it with its support.
fn mode(normals: &[Vector3<f64>]) -> Option<(Vector3<f64>, usize)> {
    if normals.is_empty() {
        return None;
    }
    let cos = 15f64.to_radians().cos();
    let stride = normals.len().div_ceil(48).max(1);
    let count = |c: &Vector3<f64>| normals.iter().filter(|n| n.dot(c) > cos).count();
    let mut best = normals[0];
    let mut best_n = 0;
    for c in normals.iter().step_by(stride) {
        let k = count(c);
        if k > best_n {
            best_n = k;
            best = *c;
        }
    }
    for _ in 0..3 {
        let s: Vector3<f64> = normals.iter().filter(|n| n.dot(&best) > cos).sum();
        if s.norm() < 1e-12 {
            break;
        }
        best = s.normalize();
    }
    Some((best, count(&best)))
}

/// The rotation (columns = axes) nearest, in the weighted least-squares
/// sense, to mapping the canonical axes onto the cluster means.
fn procrustes(pairs: &[(Vector3<f64>, usize, f64)]) -> Option<Matrix3<f64>> {
    let mut m = Matrix3::zeros();
    for (v, axis, wgt) in pairs {
        let mut e = Vector3::zeros();
        e[*axis] = 1.0;
        m += *wgt * v * e.transpose();
    }
    let svd = m.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let mut d = Matrix3::identity();
    if (u * vt).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    Some(u * d * vt)
}

/// In-plane axes of a single visible face: the rotation about `n` whose
/// bounding rectangle of the points is smallest.
fn min_area_axes(pts: &[Vector3<f64>], n: &Vector3<f64>) -> Vector3<f64> {
    let u = if n.x.abs() < 0.9 {
        n.cross(&Vector3::x()).normalize()
    } else {
        n.cross(&Vector3::y()).normalize()
    };
    let v = n.cross(&u);
    let stride = pts.len().div_ceil(400).max(1);
    let uv: Vec<(f64, f64)> = pts
        .iter()
        .step_by(stride)
        .map(|p| (p.dot(&u), p.dot(&v)))
        .collect();
    let area = |t: f64| {
        let (c, s) = (t.cos(), t.sin());
        let (mut a0, mut a1, mut b0, mut b1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for &(x, y) in &uv {
            let a = c * x + s * y;
            let b = -s * x + c * y;
            a0 = a0.min(a);
            a1 = a1.max(a);
            b0 = b0.min(b);
            b1 = b1.max(b);
        }
        (a1 - a0) * (b1 - b0)
    };
    let mut best = (f64::MAX, 0.0);
    for i in 0..45 {
        let t = (i as f64 * 2.0).to_radians();
        let a = area(t);
        if a < best.0 {
            best = (a, t);
        }
    }
    let t0 = best.1;
    for i in -8..=8 {
        let t = t0 + (i as f64 * 0.25).to_radians();
        let a = area(t);
        if a < best.0 {
            best = (a, t);
        }
    }
    u * best.1.cos() + v * best.1.sin()
}

/// The `q`-quantile of `values` (sorted in place).
fn quantile(values: &mut [f64], q: f64) -> f64 {
    let i = ((values.len() - 1) as f64 * q).round() as usize;
    *values.select_nth_unstable_by(i, f64::total_cmp).1
}

/// The box frame of one segment: axes from its face normals (up to three
/// near-orthogonal clusters, orthonormalised by Procrustes; a single face
/// takes its in-plane axes from the smallest bounding rectangle), and the
/// robust (1–99 %) extents along them.
pub(crate) fn segment_frame(grid: &Grid, cloud: &Cloud, seg: &Segment) -> Option<SegmentFrame> {
    let pts: Vec<Vector3<f64>> = seg.pixels.iter().map(|&i| cloud.pts[i]).collect();
    let with_n: Vec<usize> = seg
        .pixels
        .iter()
        .copied()
        .filter(|&i| cloud.normals[i] != Vector3::zeros())
        .collect();
    let flat: Vec<Vector3<f64>> = with_n
        .iter()
        .filter(|&&i| cloud.curvature[i] < 0.03)
        .map(|&i| cloud.normals[i])
        .collect();
    let normals: Vec<Vector3<f64>> = if flat.len() >= 5.max(with_n.len() / 5) {
        flat
    } else {
        with_n.iter().map(|&i| cloud.normals[i]).collect()
    };
    let (a1, n1) = mode(&normals)?;
    let ortho: Vec<Vector3<f64>> = normals
        .iter()
        .copied()
        .filter(|n| n.dot(&a1).abs() < 0.34)
        .collect();
    let min_support = 3.max(n1 / 12);
    let second = mode(&ortho).filter(|(_, k)| *k >= min_support);
    let rot = match second {
        None => {
            let a2 = min_area_axes(&pts, &a1);
            let a3 = a1.cross(&a2);
            Matrix3::from_columns(&[a1, a2, a3])
        }
        Some((a2, n2)) => {
            let a2o = (a2 - a1 * a1.dot(&a2)).normalize();
            let a3 = a1.cross(&a2o);
            let cos = 20f64.to_radians().cos();
            let mut pairs = vec![(a1, 0, n1 as f64), (a2, 1, n2 as f64)];
            let s3: Vector3<f64> = normals
                .iter()
                .filter(|n| n.dot(&a3).abs() > cos)
                .map(|n| if n.dot(&a3) > 0.0 { *n } else { -*n })
                .sum();
            let n3 = normals.iter().filter(|n| n.dot(&a3).abs() > cos).count();
            if n3 >= min_support {
                pairs.push((s3.normalize(), 2, n3 as f64));
            }
            procrustes(&pairs)?
        }
    };
    let centroid: Vector3<f64> = pts.iter().sum::<Vector3<f64>>() / pts.len() as f64;
    let pixel = grid.pixel_size(centroid.z);
    let view = centroid.normalize();
    let mut axes = [
        rot.column(0).into_owned(),
        rot.column(1).into_owned(),
        rot.column(2).into_owned(),
    ];
    let mut lo = [0.0; 3];
    let mut hi = [0.0; 3];
    let mut t = vec![0.0; pts.len()];
    for j in 0..3 {
        if axes[j].dot(&centroid) > 0.0 {
            axes[j] = -axes[j];
        }
        for (ti, p) in t.iter_mut().zip(&pts) {
            *ti = axes[j].dot(p);
        }
        // Pixel centres under-cover a face by half a pixel each side
        // (along directions across the line of sight).
        let pad = 0.5 * pixel * axes[j].cross(&view).norm();
        lo[j] = quantile(&mut t, 0.01) - pad;
        hi[j] = quantile(&mut t, 0.99) + pad;
    }
    let facing = [0, 1, 2].map(|j| axes[j].dot(&view).abs());
    Some(SegmentFrame {
        axes,
        lo,
        hi,
        pixel,
        facing,
    })
}

/// Candidate poses of a box of `size` explaining the segment: every axis
/// permutation whose visible extents are not much longer than the edges
/// they would be; along an axis seen shorter than its edge the box may
/// extend either way (behind the visible end or from the far one).
pub(crate) fn candidates(
    frame: &SegmentFrame,
    size: [f64; 3],
    cfg: &DetectConfig,
) -> Vec<Isometry3<f64>> {
    let mut out = Vec::new();
    for perm in depth_render::scene::AXIS_PERMUTATIONS {
        // Segment axis j is box axis perm[j].
        let mut options: [Vec<f64>; 3] = Default::default();
        let mut fits = true;
        for j in 0..3 {
            let edge = size[perm[j]];
            let ext = frame.hi[j] - frame.lo[j];
            if ext > edge * (1.0 + cfg.size_tolerance) + 2.0 * frame.pixel {
                fits = false;
                break;
            }
            let mid = 0.5 * (frame.lo[j] + frame.hi[j]);
            if ext >= edge * (1.0 - cfg.size_tolerance) {
                options[j].push(mid);
            } else {
                options[j].push(frame.hi[j] - 0.5 * edge);
                // Extending towards the camera past the visible end needs
                // an occluder in front; along an axis close to the line of
                // sight (|cos| ≥ 0.85) the near face would show: not tried.
                if frame.facing[j] < 0.85 {
                    options[j].push(frame.lo[j] + 0.5 * edge);
                }
            }
        }
        if !fits {
            continue;
        }
        let mut cols = [Vector3::zeros(); 3];
        for j in 0..3 {
            cols[perm[j]] = frame.axes[j];
        }
        let mut r = Matrix3::from_columns(&cols);
        if r.determinant() < 0.0 {
            r.set_column(2, &(-cols[2]));
        }
        let r = canonical(&r, size);
        let q = UnitQuaternion::from_matrix(&r);
        for &c0 in &options[0] {
            for &c1 in &options[1] {
                for &c2 in &options[2] {
                    let c = frame.axes[0] * c0 + frame.axes[1] * c1 + frame.axes[2] * c2;
                    out.push(Isometry3::from_parts(Translation3::from(c), q));
                }
            }
        }
    }
    out
}
