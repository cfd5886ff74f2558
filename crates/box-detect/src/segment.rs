//! From the downsampled frame to box-shaped segments: back-projection,
//! normals, background removal and connected components.

use nalgebra::{Matrix3, SymmetricEigen, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::DetectConfig;
use crate::grid::Grid;

/// Back-projected points with normals.
pub(crate) struct Cloud {
    /// Camera-frame point per grid pixel (meaningless where `!valid`).
    pub pts: Vec<Vector3<f64>>,
    pub valid: Vec<bool>,
    /// Unit normal towards the camera, or zero where none could be fitted.
    pub normals: Vec<Vector3<f64>>,
    /// Surface variation λ₀/(λ₀+λ₁+λ₂) of the normal's neighbourhood
    /// (0 on a plane, ≈ 0.1–0.3 at an edge or corner).
    pub curvature: Vec<f64>,
}

/// The largest depth jump between two 4-neighbours of the same surface,
/// at depth `z`.
pub(crate) fn jump(grid: &Grid, cfg: &DetectConfig, z: f64) -> f64 {
    cfg.discontinuity * z + 2.5 * grid.pixel_size(z)
}

/// The depth noise tolerance at depth `z` (plane inliers, surface fits).
pub(crate) fn plane_tol(cfg: &DetectConfig, z: f64) -> f64 {
    cfg.plane_tolerance * z.max(0.5).powi(2)
}

/// The normal window's radius in grid pixels: `normal_radius` at 1 m, 1 to 4.
pub(crate) fn normal_window(grid: &Grid, cfg: &DetectConfig) -> usize {
    let f = grid.camera.fx.min(grid.camera.fy);
    ((cfg.normal_radius * f).round() as usize).clamp(1, 4)
}

/// The smallest eigenvalue of a symmetric 3×3 matrix and its unit
/// eigenvector, in closed form (trigonometric eigenvalues, the eigenvector
/// as the best cross product of two rows of `A − λI`); `None` if isotropic.
pub(crate) fn smallest_eigen(a: &Matrix3<f64>) -> Option<(f64, Vector3<f64>)> {
    let p1 = a[(0, 1)].powi(2) + a[(0, 2)].powi(2) + a[(1, 2)].powi(2);
    let q = a.trace() / 3.0;
    let p2 = (a[(0, 0)] - q).powi(2) + (a[(1, 1)] - q).powi(2) + (a[(2, 2)] - q).powi(2) + 2.0 * p1;
    let p = (p2 / 6.0).sqrt();
    if !(p > 0.0 && p.is_finite()) {
        return None;
    }
    let b = (a - Matrix3::identity() * q) / p;
    let r = (b.determinant() * 0.5).clamp(-1.0, 1.0);
    let phi = r.acos() / 3.0;
    let lmin = q + 2.0 * p * (phi + 2.0 * std::f64::consts::FRAC_PI_3).cos();
    let m = a - Matrix3::identity() * lmin;
    let (r0, r1, r2) = (
        m.row(0).transpose(),
        m.row(1).transpose(),
        m.row(2).transpose(),
    );
    let cands = [r0.cross(&r1), r0.cross(&r2), r1.cross(&r2)];
    let best = cands
        .iter()
        .max_by(|x, y| x.norm_squared().total_cmp(&y.norm_squared()))?;
    let n = best.norm();
    (n > 0.0).then(|| (lmin, best / n))
}

/// Back-projects the grid and fits a normal per pixel by PCA over its
/// `(2r+1)²` neighbourhood (neighbours across a depth jump left out).
pub(crate) fn cloud(grid: &Grid, cfg: &DetectConfig) -> Cloud {
    let (w, h) = (grid.w, grid.h);
    let cam = &grid.camera;
    let mut pts = Vec::with_capacity(w * h);
    let mut valid = Vec::with_capacity(w * h);
    for row in 0..h {
        for col in 0..w {
            let d = grid.depth[row * w + col];
            let ok = d.is_finite() && !grid.explained[row * w + col];
            valid.push(ok);
            let p = cam.unproject(col as f64, row as f64, if ok { d as f64 } else { 0.0 });
            pts.push(p.coords);
        }
    }
    let r = normal_window(grid, cfg) as isize;
    let rows: Vec<(Vec<Vector3<f64>>, Vec<f64>)> = (0..h)
        .into_par_iter()
        .map(|row| {
            let mut ns = vec![Vector3::zeros(); w];
            let mut cs = vec![1.0; w];
            for col in 0..w {
                let i = row * w + col;
                if !valid[i] {
                    continue;
                }
                let p = pts[i];
                let j1 = jump(grid, cfg, p.z);
                let mut n = 0usize;
                let mut sum = Vector3::zeros();
                let mut sq = Matrix3::zeros();
                for dr in -r..=r {
                    let rr = row as isize + dr;
                    if rr < 0 || rr >= h as isize {
                        continue;
                    }
                    for dc in -r..=r {
                        let cc = col as isize + dc;
                        if cc < 0 || cc >= w as isize {
                            continue;
                        }
                        let j = rr as usize * w + cc as usize;
                        if !valid[j] {
                            continue;
                        }
                        let q = pts[j];
                        let steps = dr.abs().max(dc.abs()) as f64;
                        if (q.z - p.z).abs() > j1 * steps {
                            continue;
                        }
                        n += 1;
                        sum += q;
                        sq += q * q.transpose();
                    }
                }
                if n < 5 {
                    continue;
                }
                let mean = sum / n as f64;
                let cov = sq / n as f64 - mean * mean.transpose();
                let Some((lmin, mut nrm)) = smallest_eigen(&cov) else {
                    continue;
                };
                let total = cov.trace();
                if nrm.dot(&p) > 0.0 {
                    nrm = -nrm;
                }
                ns[col] = nrm;
                cs[col] = if total > 0.0 {
                    lmin.max(0.0) / total
                } else {
                    1.0
                };
            }
            (ns, cs)
        })
        .collect();
    let mut normals = Vec::with_capacity(w * h);
    let mut curvature = Vec::with_capacity(w * h);
    for (ns, cs) in rows {
        normals.extend(ns);
        curvature.extend(cs);
    }
    Cloud {
        pts,
        valid,
        normals,
        curvature,
    }
}

/// Background from a learnt background depth: within
/// `background_tolerance · z²` of it, or behind it.
pub(crate) fn learnt_background(grid: &Grid, cfg: &DetectConfig, bg: &[f32]) -> Vec<bool> {
    grid.depth
        .iter()
        .zip(bg)
        .map(|(&d, &b)| {
            if !d.is_finite() || !b.is_finite() {
                return false;
            }
            let (d, b) = (d as f64, b as f64);
            d - b > -cfg.background_tolerance * b.max(0.5).powi(2)
        })
        .collect()
}

/// Surface area (m²) one grid pixel at `p` with normal `n` covers.
fn pixel_area(grid: &Grid, p: &Vector3<f64>, n: &Vector3<f64>) -> f64 {
    let s = grid.pixel_size(p.z);
    let ray = p.normalize();
    s * s / n.dot(&ray).abs().max(0.25)
}

/// Dominant planes by seeded RANSAC: planes whose inliers cover more than
/// `plane_area_factor` times the largest box face are background.
pub(crate) fn ransac_background(
    grid: &Grid,
    cloud: &Cloud,
    cfg: &DetectConfig,
    max_face_area: f64,
) -> Vec<bool> {
    let n = cloud.pts.len();
    let mut bg = vec![false; n];
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let cos_n = cfg.plane_normal_angle.to_radians().cos();
    // Pixels of planes too small to be background: not background, but
    // not drawn again either.
    let mut small = vec![false; n];
    let mut removed = 0;
    for _ in 0..2 * cfg.max_planes + 2 {
        if removed == cfg.max_planes {
            break;
        }
        let cand: Vec<usize> = (0..n)
            .filter(|&i| {
                cloud.valid[i] && !bg[i] && !small[i] && cloud.normals[i] != Vector3::zeros()
            })
            .collect();
        if cand.len() < 3 {
            break;
        }
        let stride = cand.len().div_ceil(2000).max(1);
        let sample: Vec<usize> = cand.iter().copied().step_by(stride).collect();
        let inlier = |i: usize, nrm: &Vector3<f64>, off: f64| {
            let p = &cloud.pts[i];
            (nrm.dot(p) + off).abs() < plane_tol(cfg, p.z)
                && nrm.dot(&cloud.normals[i]).abs() > cos_n
        };
        let mut best: Option<(f64, Vector3<f64>, f64)> = None;
        for _ in 0..cfg.ransac_iterations {
            let a = cand[rng.random_range(0..cand.len())];
            let b = cand[rng.random_range(0..cand.len())];
            let c = cand[rng.random_range(0..cand.len())];
            let (pa, pb, pc) = (cloud.pts[a], cloud.pts[b], cloud.pts[c]);
            let nrm = (pb - pa).cross(&(pc - pa));
            let len = nrm.norm();
            if len < 1e-9 {
                continue;
            }
            let nrm = nrm / len;
            let off = -nrm.dot(&pa);
            // Support by area: far planes (a wall) weigh what they cover.
            let count: f64 = sample
                .iter()
                .filter(|&&i| inlier(i, &nrm, off))
                .map(|&i| cloud.pts[i].z * cloud.pts[i].z)
                .sum();
            if best.as_ref().is_none_or(|b| count > b.0) {
                best = Some((count, nrm, off));
            }
        }
        let Some((_, mut nrm, mut off)) = best else {
            break;
        };
        // Least-squares refit on all inliers, twice.
        for _ in 0..2 {
            let ins: Vec<usize> = cand
                .iter()
                .copied()
                .filter(|&i| inlier(i, &nrm, off))
                .collect();
            if ins.len() < 3 {
                break;
            }
            let mean = ins.iter().map(|&i| cloud.pts[i]).sum::<Vector3<f64>>() / ins.len() as f64;
            let cov = ins
                .iter()
                .map(|&i| {
                    let d = cloud.pts[i] - mean;
                    d * d.transpose()
                })
                .sum::<Matrix3<f64>>();
            let eig = SymmetricEigen::new(cov);
            let imin = eig.eigenvalues.imin();
            nrm = eig.eigenvectors.column(imin).into_owned();
            off = -nrm.dot(&mean);
        }
        // The plane's pixels: every valid pixel near it, whatever its
        // normal (normals blur where a box stands on the plane).
        let ins: Vec<usize> = (0..n)
            .filter(|&i| {
                cloud.valid[i] && !bg[i] && {
                    let p = &cloud.pts[i];
                    (nrm.dot(p) + off).abs() < plane_tol(cfg, p.z)
                }
            })
            .collect();
        let area: f64 = ins
            .iter()
            .map(|&i| pixel_area(grid, &cloud.pts[i], &nrm))
            .sum();
        let target = if area > cfg.plane_area_factor * max_face_area {
            removed += 1;
            &mut bg
        } else {
            &mut small
        };
        for i in ins {
            target[i] = true;
        }
    }
    bg
}

/// One connected foreground region.
pub(crate) struct Segment {
    /// Grid pixel indices.
    pub pixels: Vec<usize>,
}

fn find(parent: &mut [usize], mut i: usize) -> usize {
    while parent[i] != i {
        parent[i] = parent[parent[i]];
        i = parent[i];
    }
    i
}

/// Connected components of foreground pixels: 4-neighbours join unless a
/// depth jump separates them, or a concave crease (where two boxes meet).
/// Components under `min_area` m² are dropped.
pub(crate) fn segments(
    grid: &Grid,
    cloud: &Cloud,
    bg: &[bool],
    cfg: &DetectConfig,
    min_area: f64,
) -> Vec<Segment> {
    let (w, h) = (grid.w, grid.h);
    let fg: Vec<bool> = (0..w * h).map(|i| cloud.valid[i] && !bg[i]).collect();
    let r = normal_window(grid, cfg);
    let no_jump = |i: usize, j: usize, steps: f64| {
        let (p, q) = (cloud.pts[i], cloud.pts[j]);
        (p.z - q.z).abs() <= jump(grid, cfg, p.z.min(q.z)) * steps
    };
    let has_normal = |i: usize| cloud.normals[i] != Vector3::zeros();
    // Concave creases, tested between pixels r apart (normals blur a
    // crease over their (2r+1)-pixel window): the pixels between two that
    // converge form a barrier r+1 pixels wide.
    let mut crease = vec![false; w * h];
    for row in 0..h {
        for col in 0..w {
            let i = row * w + col;
            if !fg[i] || !has_normal(i) {
                continue;
            }
            for (dc, dr) in [(r, 0), (0, r)] {
                if col + dc >= w || row + dr >= h {
                    continue;
                }
                let j = (row + dr) * w + col + dc;
                if !fg[j] || !has_normal(j) || !no_jump(i, j, r as f64) {
                    continue;
                }
                let d = cloud.pts[i] - cloud.pts[j];
                if (cloud.normals[i] - cloud.normals[j]).dot(&d) < -cfg.concavity * d.norm() {
                    for s in 0..=r {
                        crease[(row + s * dr / r) * w + col + s * dc / r] = true;
                    }
                }
            }
        }
    }
    let mut parent: Vec<usize> = (0..w * h).collect();
    for row in 0..h {
        for col in 0..w {
            let i = row * w + col;
            if !fg[i] || crease[i] {
                continue;
            }
            for j in [(col + 1 < w).then(|| i + 1), (row + 1 < h).then(|| i + w)]
                .into_iter()
                .flatten()
            {
                if fg[j] && !crease[j] && no_jump(i, j, 1.0) {
                    let (a, b) = (find(&mut parent, i), find(&mut parent, j));
                    if a != b {
                        parent[a.max(b)] = a.min(b);
                    }
                }
            }
        }
    }
    let mut label = vec![usize::MAX; w * h];
    let mut segs: Vec<Segment> = Vec::new();
    {
        let mut index = vec![usize::MAX; w * h];
        for i in 0..w * h {
            if !fg[i] || crease[i] {
                continue;
            }
            let root = find(&mut parent, i);
            if index[root] == usize::MAX {
                index[root] = segs.len();
                segs.push(Segment { pixels: Vec::new() });
            }
            label[i] = index[root];
        }
    }
    // Crease pixels rejoin a neighbouring segment whose surface they
    // continue (no depth jump, normals within ~25°), growing r+1 rings.
    for _ in 0..=r {
        let prev = label.clone();
        for row in 0..h {
            for col in 0..w {
                let i = row * w + col;
                if !crease[i] || prev[i] != usize::MAX {
                    continue;
                }
                let nbrs = [
                    (col > 0).then(|| i - 1),
                    (col + 1 < w).then(|| i + 1),
                    (row > 0).then(|| i - w),
                    (row + 1 < h).then(|| i + w),
                ];
                for j in nbrs.into_iter().flatten() {
                    if prev[j] != usize::MAX
                        && no_jump(i, j, 1.0)
                        && (!has_normal(i)
                            || !has_normal(j)
                            || cloud.normals[i].dot(&cloud.normals[j]) > 0.9)
                    {
                        label[i] = prev[j];
                        break;
                    }
                }
            }
        }
    }
    for (i, &l) in label.iter().enumerate() {
        if l != usize::MAX {
            segs[l].pixels.push(i);
        }
    }
    segs.retain(|s| {
        s.pixels.len() >= 4 && {
            let area: f64 = s
                .pixels
                .iter()
                .map(|&i| {
                    let nrm = if cloud.normals[i] == Vector3::zeros() {
                        -cloud.pts[i].normalize()
                    } else {
                        cloud.normals[i]
                    };
                    pixel_area(grid, &cloud.pts[i], &nrm)
                })
                .sum();
            area >= min_area
        }
    });
    segs
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closed_form_eigen_matches_nalgebra() {
        let m = Matrix3::new(4.0, 1.0, 0.5, 1.0, 3.0, 0.2, 0.5, 0.2, 0.01);
        let (l, v) = smallest_eigen(&m).unwrap();
        let e = SymmetricEigen::new(m);
        let i = e.eigenvalues.imin();
        assert!(
            (l - e.eigenvalues[i]).abs() < 1e-9,
            "{l} {}",
            e.eigenvalues[i]
        );
        assert!(v.dot(&e.eigenvectors.column(i)).abs() > 1.0 - 1e-9);
        assert!(smallest_eigen(&Matrix3::identity()).is_none());
    }
}
