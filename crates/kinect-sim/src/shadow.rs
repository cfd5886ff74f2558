//! Projector shadows from the camera depth alone.
//!
//! The projector sits `b` metres along +x from the camera with the same
//! intrinsics, so epipolar lines are image rows: the surface point seen at
//! pixel column `u` with depth `z` lies at projector column
//! `u_p = u − fx·b/z = u − d` on the same row (`d` is its disparity).
//!
//! Each row is forward-warped into a one-row depth buffer of the projector
//! (a shadow map) that keeps the nearest surface, i.e. the largest
//! disparity, per projector column. Consecutive camera samples of one
//! surface (depth jump below [`CONNECT_REL`]) are joined by a chord so that
//! warped samples leave no gaps. A pixel is in shadow when, at its own
//! projector column, the shadow map holds a surface nearer than itself by
//! more than the tolerance. The map has [`SUB`] cells per column. The winning surface is extrapolated to the
//! pixel's exact sub-column with its local slope, so samples of one slanted
//! plane never shadow each other. Every object and the background take part,
//! so they shadow each other.
//!
//! The work is linear in the number of pixels: each sample writes at most a
//! few columns.

use depth_render::Camera;

use crate::fastmath::{ceil_i64, floor_i64, round_i64};

/// Consecutive samples of a row are taken to lie on one surface (and are
/// joined by a chord in the shadow map) when their depths differ by at most
/// this fraction of the nearer one; larger jumps are depth discontinuities.
pub const CONNECT_REL: f64 = 0.05;

/// Cells of the shadow map per projector column: shadow edges are placed to
/// a quarter of a pixel.
pub const SUB: i64 = 4;

/// Reusable per-row buffers of the shadow computation.
#[derive(Debug, Default, Clone)]
pub struct ShadowMapper {
    disp: Vec<f64>,
    proj_col: Vec<f64>,
    slope: Vec<f64>,
    connected: Vec<bool>,
    /// Per shadow-map cell: (nearest disparity, its slope per column).
    best: Vec<(f32, f32)>,
}

impl ShadowMapper {
    /// Empty buffers; they grow to the image width on first use.
    pub fn new() -> Self {
        Self::default()
    }

    /// Writes into `shadowed` (one flag per pixel, row-major) whether the
    /// projector at `baseline_m` along +x cannot see the pixel's surface.
    /// Pixels without a surface (non-finite or non-positive depth) are
    /// never flagged. `depth` and `shadowed` must hold
    /// `camera.pixel_count()` values.
    pub fn shadow_mask_into(
        &mut self,
        depth: &[f32],
        camera: &Camera,
        baseline_m: f64,
        tolerance_px: f64,
        shadowed: &mut [bool],
    ) {
        let w = camera.width as usize;
        let h = camera.height as usize;
        assert_eq!(depth.len(), w * h, "depth size");
        assert_eq!(shadowed.len(), w * h, "mask size");
        let fb = camera.fx * baseline_m;
        self.disp.resize(w, 0.0);
        self.proj_col.resize(w, 0.0);
        self.slope.resize(w, 0.0);
        self.connected.resize(w, false);
        // Projector columns below this are too near to matter (z < f·b/(8w)):
        // they neither shadow nor get shadowed.
        let lowest = -(8.0 * w as f64);
        for r in 0..h {
            let row = &depth[r * w..(r + 1) * w];
            let out = &mut shadowed[r * w..(r + 1) * w];
            out.fill(false);
            self.row(row, fb, lowest, tolerance_px, out);
        }
    }

    fn row(&mut self, row: &[f32], fb: f64, lowest: f64, tol: f64, out: &mut [bool]) {
        let w = row.len();
        let mut min_col = f64::INFINITY;
        for (u, &z) in row.iter().enumerate() {
            if z.is_finite() && z > 0.0 {
                let d = fb / z as f64;
                let up = u as f64 - d;
                self.disp[u] = d;
                self.proj_col[u] = up;
                if up >= lowest {
                    min_col = min_col.min(up);
                }
            } else {
                self.disp[u] = f64::NAN;
                self.proj_col[u] = f64::NAN;
            }
        }
        if min_col == f64::INFINITY {
            return; // nothing to warp in this row
        }
        // connected[u]: samples u and u+1 lie on one surface.
        for u in 0..w {
            self.connected[u] = u + 1 < w && {
                let (za, zb) = (row[u] as f64, row[u + 1] as f64);
                self.disp[u].is_finite()
                    && self.disp[u + 1].is_finite()
                    && (za - zb).abs() <= CONNECT_REL * za.min(zb)
                    && self.proj_col[u] >= lowest
                    && self.proj_col[u + 1] >= lowest
            };
        }
        // Local slope of disparity per projector column (0 for isolated
        // samples or where the warp folds).
        for u in 0..w {
            let mut s = 0.0;
            let mut n = 0.0;
            if self.connected[u] {
                let dc = self.proj_col[u + 1] - self.proj_col[u];
                if dc.abs() > 1e-6 {
                    s += (self.disp[u + 1] - self.disp[u]) / dc;
                    n += 1.0;
                }
            }
            if u > 0 && self.connected[u - 1] {
                let dc = self.proj_col[u] - self.proj_col[u - 1];
                if dc.abs() > 1e-6 {
                    s += (self.disp[u] - self.disp[u - 1]) / dc;
                    n += 1.0;
                }
            }
            self.slope[u] = if n > 0.0 { s / n } else { 0.0 };
        }
        // Shadow map over projector columns [lo, w + 1), SUB cells per
        // column.
        let sub = SUB as f64;
        let lo = (floor_i64(min_col) - 1) * SUB;
        let len = ((w as i64 + 2) * SUB - lo) as usize;
        self.best.clear();
        self.best.resize(len, (f32::NEG_INFINITY, 0.0));
        let best = &mut self.best;
        // Writes the segment through projector column `anchor` (disparity
        // da) with slope s (disparity per column) over columns [a, b].
        let mut span = |a: f64, b: f64, anchor: f64, da: f64, s: f64| {
            let k0 = ceil_i64(a * sub);
            let k1 = floor_i64(b * sub);
            let cells = &mut best[(k0 - lo) as usize..=(k1 - lo) as usize];
            let (s32, step) = (s as f32, (s / sub) as f32);
            let mut value = (da + s * (k0 as f64 / sub - anchor)) as f32;
            for cell in cells {
                if value > cell.0 {
                    *cell = (value, s32);
                }
                value += step;
            }
        };
        for u in 0..w {
            let (d, up) = (self.disp[u], self.proj_col[u]);
            if !d.is_finite() || up < lowest {
                continue;
            }
            // The sample's own footprint: half a column either side (at a
            // depth edge the surface ends half-way between two samples).
            span(up - 0.5, up + 0.5, up, d, self.slope[u]);
            // The chord to the next sample of the same surface, where the
            // two footprints leave a gap.
            if self.connected[u] && (self.proj_col[u + 1] - up).abs() > 1.0 {
                let (d2, up2) = (self.disp[u + 1], self.proj_col[u + 1]);
                let (a, da, b, db) = if up <= up2 {
                    (up, d, up2, d2)
                } else {
                    (up2, d2, up, d)
                };
                if b - a > 1e-9 {
                    span(a, b, a, da, (db - da) / (b - a));
                }
            }
        }
        for ((o, &d), &up) in out.iter_mut().zip(&self.disp).zip(&self.proj_col) {
            if !d.is_finite() || up < lowest {
                continue;
            }
            let k = round_i64(up * sub);
            let i = (k - lo) as usize;
            let (b, bs) = self.best[i];
            let nearest = b as f64 + bs as f64 * (up - k as f64 / sub);
            *o = nearest - d > tol;
        }
    }
}

/// One flag per pixel (row-major): true where the projector, `baseline_m`
/// along +x from the camera with the same intrinsics, cannot see the
/// pixel's surface. See the module docs for the method.
pub fn projector_shadow_mask(
    depth: &[f32],
    camera: &Camera,
    baseline_m: f64,
    tolerance_px: f64,
) -> Vec<bool> {
    let mut mask = vec![false; depth.len()];
    ShadowMapper::new().shadow_mask_into(depth, camera, baseline_m, tolerance_px, &mut mask);
    mask
}

#[cfg(test)]
mod tests {
    use super::*;
    use depth_render::NO_SURFACE;

    fn cam(w: u32, h: u32) -> Camera {
        Camera {
            width: w,
            height: h,
            fx: 580.0,
            fy: 580.0,
            cx: w as f64 / 2.0,
            cy: h as f64 / 2.0,
        }
    }

    #[test]
    fn flat_and_slanted_planes_are_fully_lit() {
        let c = cam(200, 4);
        // Fronto-parallel wall.
        let d = vec![1.3f32; 800];
        assert!(
            !projector_shadow_mask(&d, &c, 0.075, 0.05)
                .iter()
                .any(|&s| s)
        );
        // A plane slanted in x: inverse depth affine in the column, from 1 m
        // to 3 m across the row.
        let d: Vec<f32> = (0..800)
            .map(|i| {
                let u = (i % 200) as f64;
                (1.0 / (1.0 - u / 200.0 * (1.0 - 1.0 / 3.0))) as f32
            })
            .collect();
        assert!(
            !projector_shadow_mask(&d, &c, 0.075, 0.05)
                .iter()
                .any(|&s| s)
        );
    }

    #[test]
    fn nothing_is_never_shadowed() {
        let c = cam(50, 2);
        let mut d = vec![NO_SURFACE; 100];
        d[10] = 1.0;
        let m = projector_shadow_mask(&d, &c, 0.075, 0.05);
        assert!(!m.iter().any(|&s| s));
    }
}
