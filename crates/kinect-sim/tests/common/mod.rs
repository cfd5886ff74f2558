//! Analytic test scenes (ray-cast exactly, no renderer) and the real
//! reference frames.

#![allow(dead_code)]

use std::path::PathBuf;

use depth_render::{Camera, NO_SURFACE};

/// A plane `n · X = c` (camera frame, metres) seen where it lies in front.
#[derive(Clone, Copy, Debug)]
pub struct Plane {
    pub n: [f64; 3],
    pub c: f64,
}

/// A fronto-parallel rectangle at depth `z`: x in [x0, x1], y in [y0, y1].
#[derive(Clone, Copy, Debug)]
pub struct Rect {
    pub z: f64,
    pub x: [f64; 2],
    pub y: [f64; 2],
}

/// Rectangles in front of a background plane.
#[derive(Clone, Debug, Default)]
pub struct AnalyticScene {
    pub background: Option<Plane>,
    pub rects: Vec<Rect>,
}

impl AnalyticScene {
    /// Fronto-parallel wall at depth `z`.
    pub fn wall(z: f64) -> Self {
        AnalyticScene {
            background: Some(Plane {
                n: [0.0, 0.0, 1.0],
                c: z,
            }),
            rects: Vec::new(),
        }
    }

    /// A wall tilted about the x axis: depth `z_top` at the top row of the
    /// camera and `z_bottom` at the bottom row (inverse depth affine in the
    /// row, as for any plane).
    pub fn slanted_wall(cam: &Camera, z_top: f64, z_bottom: f64) -> Self {
        // 1/z = a + b·(row − cy)/fy  <=>  plane  z·a + y·b = 1.
        let (t, bt) = (
            (0.0 - cam.cy) / cam.fy,
            (cam.height as f64 - 1.0 - cam.cy) / cam.fy,
        );
        let b = (1.0 / z_bottom - 1.0 / z_top) / (bt - t);
        let a = 1.0 / z_top - b * t;
        AnalyticScene {
            background: Some(Plane {
                n: [0.0, b, a],
                c: 1.0,
            }),
            rects: Vec::new(),
        }
    }

    pub fn with_rect(mut self, r: Rect) -> Self {
        self.rects.push(r);
        self
    }

    /// Depth (camera z) along the ray ((u − cx)/fx, (v − cy)/fy, 1).
    pub fn depth_at(&self, cam: &Camera, u: f64, v: f64) -> f64 {
        let (rx, ry) = ((u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy);
        let mut best = f64::INFINITY;
        for r in &self.rects {
            let (x, y) = (rx * r.z, ry * r.z);
            if r.z > 0.0 && x >= r.x[0] && x <= r.x[1] && y >= r.y[0] && y <= r.y[1] {
                best = best.min(r.z);
            }
        }
        if let Some(p) = self.background {
            let den = p.n[0] * rx + p.n[1] * ry + p.n[2];
            if den.abs() > 1e-12 {
                let t = p.c / den;
                if t > 0.0 {
                    best = best.min(t);
                }
            }
        }
        best
    }

    /// The ideal depth image.
    pub fn render(&self, cam: &Camera) -> Vec<f32> {
        let mut out = Vec::with_capacity(cam.pixel_count());
        for v in 0..cam.height {
            for u in 0..cam.width {
                let z = self.depth_at(cam, u as f64, v as f64);
                out.push(if z.is_finite() { z as f32 } else { NO_SURFACE });
            }
        }
        out
    }

    /// Ray-cast shadow test: is the segment from the projector at
    /// (baseline, 0, 0) to the surface point of pixel (u, v) blocked by a
    /// rectangle nearer than the point by more than 0.1 mm?
    pub fn shadowed_by_ray_cast(&self, cam: &Camera, baseline: f64, u: f64, v: f64) -> bool {
        let z = self.depth_at(cam, u, v);
        if !z.is_finite() {
            return false;
        }
        let p = [(u - cam.cx) / cam.fx * z, (v - cam.cy) / cam.fy * z, z];
        self.rects.iter().any(|r| {
            if r.z >= z - 1e-4 {
                return false;
            }
            let s = r.z / p[2];
            let x = baseline + s * (p[0] - baseline);
            let y = s * p[1];
            x >= r.x[0] && x <= r.x[1] && y >= r.y[0] && y <= r.y[1]
        })
    }
}

/// Path of a file of the reference frames checked into the repository
/// (`assets/reference-depth/` at the workspace root); panics (fails the
/// test) if it is missing: these tests must not skip.
pub fn reference_path(name: &str) -> PathBuf {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../assets/reference-depth")
        .join(name);
    assert!(
        p.is_file(),
        "reference frame {} is missing: the realism tests need assets/reference-depth/",
        p.display()
    );
    p
}

/// A 16-bit reference PNG as depth in millimetres (0 = no reading), with
/// its width and height.
pub fn load_reference_mm(name: &str, metres_per_unit: f64) -> (Vec<f64>, u32, u32) {
    let p = reference_path(name);
    let img = image::open(&p)
        .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
        .into_luma16();
    let (w, h) = img.dimensions();
    let mm = img
        .into_raw()
        .into_iter()
        .map(|v| v as f64 * metres_per_unit * 1000.0)
        .collect();
    (mm, w, h)
}

/// The quantisation ladder constant K = z1·z2/(z2 − z1) (same unit as the
/// depths) estimated from the distinct depth values in [lo, hi]: with n
/// consecutive levels, 1/z falls by 1/K per level, so
/// K = (n − 1) / (1/z_min − 1/z_max). Also returns the number of levels and
/// the largest gap between neighbouring levels relative to z²/K (a level
/// missing from the data would show as a gap near 2).
pub fn ladder_constant(
    depths: impl IntoIterator<Item = f64>,
    lo: f64,
    hi: f64,
) -> (f64, usize, f64) {
    let mut levels: Vec<f64> = depths
        .into_iter()
        .filter(|z| z.is_finite() && *z >= lo && *z <= hi)
        .collect();
    levels.sort_by(|a, b| a.partial_cmp(b).unwrap());
    levels.dedup();
    let n = levels.len();
    assert!(n >= 3, "too few levels in [{lo}, {hi}]: {levels:?}");
    let k = (n - 1) as f64 / (1.0 / levels[0] - 1.0 / levels[n - 1]);
    let worst = levels
        .windows(2)
        .map(|p| (p[1] - p[0]) / (p[0] * p[1] / k))
        .fold(0.0, f64::max);
    (k, n, worst)
}

/// Root-mean-square residual of a least-squares plane z = a + b·x + c·y
/// fitted to the valid samples of a square patch of a depth image.
pub fn plane_fit_rms(depth: &[f32], w: usize, x0: usize, y0: usize, side: usize) -> Option<f64> {
    let mut pts = Vec::new();
    for y in y0..y0 + side {
        for x in x0..x0 + side {
            let z = depth[y * w + x];
            if z.is_finite() {
                pts.push((x as f64 - x0 as f64, y as f64 - y0 as f64, z as f64));
            }
        }
    }
    if pts.len() < side * side / 2 {
        return None;
    }
    // Normal equations, 3x3.
    let mut m = [[0.0f64; 3]; 3];
    let mut r = [0.0f64; 3];
    for &(x, y, z) in &pts {
        let f = [1.0, x, y];
        for i in 0..3 {
            for j in 0..3 {
                m[i][j] += f[i] * f[j];
            }
            r[i] += f[i] * z;
        }
    }
    let c = solve3(m, r);
    let ss: f64 = pts
        .iter()
        .map(|&(x, y, z)| (z - (c[0] + c[1] * x + c[2] * y)).powi(2))
        .sum();
    Some((ss / pts.len() as f64).sqrt())
}

fn solve3(m: [[f64; 3]; 3], r: [f64; 3]) -> [f64; 3] {
    let det = |a: [[f64; 3]; 3]| {
        a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
            - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
            + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0])
    };
    let d = det(m);
    let mut out = [0.0; 3];
    for (k, o) in out.iter_mut().enumerate() {
        let mut a = m;
        for i in 0..3 {
            a[i][k] = r[i];
        }
        *o = det(a) / d;
    }
    out
}

impl AnalyticScene {
    /// A wall tilted about the y axis: depth `z_left` at column 0 and
    /// `z_right` at the last column.
    pub fn wall_tilted_in_x(cam: &Camera, z_left: f64, z_right: f64) -> Self {
        let (l, r) = (
            (0.0 - cam.cx) / cam.fx,
            (cam.width as f64 - 1.0 - cam.cx) / cam.fx,
        );
        let b = (1.0 / z_right - 1.0 / z_left) / (r - l);
        let a = 1.0 / z_left - b * l;
        AnalyticScene {
            background: Some(Plane {
                n: [b, 0.0, a],
                c: 1.0,
            }),
            rects: Vec::new(),
        }
    }
}
