//! The CPU z-buffer rasteriser for one hypothesis, and the footprint query.
//!
//! This is the building block of the CPU backend and of the tracker's
//! incremental likelihood: [`Rasterizer::render_rect`] re-renders only a
//! pixel rectangle of a full-size depth buffer, and [`footprint`] says which
//! rectangle an object covers. Nothing here allocates or spawns threads, so
//! it can be called from the caller's own rayon loops.
//!
//! # How a box is drawn
//! - Its 8 corners are transformed to the camera frame once.
//! - If the whole box is in front of the near plane ([`Z_NEAR`]), only its
//!   front faces are drawn (a closed convex box: back faces are always
//!   hidden). If it crosses the near plane (a box partly behind the camera,
//!   or the camera inside a box) all faces are drawn, each clipped against
//!   `z = Z_NEAR` in camera space before projection, so that what the cut
//!   opens (the inner walls) is seen, as a GPU without culling shows it.
//! - Each face is a convex polygon (4 corners, 5 after clipping) filled
//!   scanline by scanline. A pixel is covered iff its centre (integer
//!   coordinates) lies inside the projected polygon, with the top-left fill
//!   rule on the boundary: pixels exactly on a left or top edge are in,
//!   on a right or bottom edge out, so faces sharing an edge never both
//!   draw, nor both miss, a pixel.
//! - Depth is exact: camera z of the face plane along the pixel's ray,
//!   `z = d / (n · r)`, evaluated as `1/z`, which is linear in pixel
//!   coordinates; the z-buffer keeps the minimum.

use nalgebra::{Point3, Vector3};

use crate::NO_SURFACE;
use crate::camera::Camera;
use crate::error::RenderError;
use crate::geometry::{BOX_EDGES, BOX_FACES, box_corners_camera};
use crate::pose::{PoseMatrix, RenderPose};
use crate::rect::PixelRect;
use crate::scene::Shape;

/// The near plane (metres, camera z) both backends clip against: surfaces
/// closer than 1 mm to the camera plane are cut away. (The authors' CPU
/// renderer dropped whole triangles with a vertex closer than 1 mm; clipping
/// keeps the part in front.)
pub const Z_NEAR: f64 = 1e-3;

/// Most vertices a clipped face can have (a quad cut by one plane has ≤ 5).
const MAX_POLY: usize = 8;

/// A projected polygon vertex: pixel coordinates and camera z.
#[derive(Debug, Clone, Copy, Default)]
struct Vert {
    x: f64,
    y: f64,
}

/// `1/z = a·col + b·row + c` of a plane along the pixel rays.
#[derive(Debug, Clone, Copy, Default)]
struct InvDepthPlane {
    a: f64,
    b: f64,
    c: f64,
}

/// A box projected for drawing ([`Rasterizer::prepare_box_matrix`]): its
/// image hull and front-face depth planes, so that drawing it into several
/// rectangles transforms and projects it once. The default draws nothing.
#[derive(Debug, Clone, Copy, Default)]
pub struct PreparedBox(Prepared);

#[derive(Debug, Clone, Copy, Default)]
enum Prepared {
    /// Off-screen behind the camera, degenerate, or not finite.
    #[default]
    Nothing,
    /// Entirely in front of the near plane: one convex polygon.
    Convex {
        hull: [Vert; MAX_POLY],
        m: u8,
        planes: [InvDepthPlane; 3],
        np: u8,
        zmin: f64,
        zmax: f64,
    },
    /// Crosses the near plane: drawn face by face, clipped.
    NearClipped {
        half: Vector3<f64>,
        pose: PoseMatrix,
    },
}

/// A camera-space polygon vertex.
#[derive(Debug, Clone, Copy, Default)]
struct CamVert {
    p: [f64; 3],
}

/// A non-horizontal polygon edge as `x(row) = ax + (row − ay)·dxdy`, with
/// its endpoints in canonical order so that two faces sharing the edge
/// compute bit-identical boundaries.
#[derive(Debug, Clone, Copy, Default)]
struct Edge {
    ax: f64,
    ay: f64,
    dxdy: f64,
}

impl Edge {
    #[inline(always)]
    fn x_at(&self, row: f64) -> f64 {
        self.ax + (row - self.ay) * self.dxdy
    }
}

/// A single-hypothesis CPU rasteriser for one camera: cheap to create and
/// `Copy`; all methods take `&self` and never allocate.
#[derive(Debug, Clone, Copy)]
pub struct Rasterizer {
    camera: Camera,
    width: usize,
    height: usize,
    /// 1/fx, 1/fy, cx/fx, cy/fy: ray direction of pixel (col, row) is
    /// (col·ifx − cxf, row·ify − cyf, 1).
    ifx: f64,
    ify: f64,
    cxf: f64,
    cyf: f64,
}

impl Rasterizer {
    /// A rasteriser for `camera` (validated: positive sizes and focal
    /// lengths, finite intrinsics).
    pub fn new(camera: &Camera) -> Result<Rasterizer, RenderError> {
        camera.validate()?;
        Ok(Rasterizer {
            camera: *camera,
            width: camera.width as usize,
            height: camera.height as usize,
            ifx: 1.0 / camera.fx,
            ify: 1.0 / camera.fy,
            cxf: camera.cx / camera.fx,
            cyf: camera.cy / camera.fy,
        })
    }

    /// The camera.
    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    /// The whole image as a rectangle.
    pub fn full_rect(&self) -> PixelRect {
        PixelRect::full(&self.camera)
    }

    /// Checks that `depth` has `width · height` values.
    pub fn check_buffer(&self, depth: &[f32]) -> Result<(), RenderError> {
        let n = self.width * self.height;
        if depth.len() == n {
            Ok(())
        } else {
            Err(RenderError::invalid(
                "depth",
                format!(
                    "buffer has {} values, the {}×{} camera needs {n}",
                    depth.len(),
                    self.width,
                    self.height
                ),
            ))
        }
    }

    /// Sets every pixel of `rect` (clipped to the image) to [`NO_SURFACE`].
    ///
    /// # Panics
    /// If `depth.len() != width · height`.
    pub fn clear(&self, rect: PixelRect, depth: &mut [f32]) {
        assert_eq!(depth.len(), self.width * self.height, "depth buffer size");
        let Some(r) = rect.intersect(&self.full_rect()) else {
            return;
        };
        for row in r.y0 as usize..=r.y1 as usize {
            let off = row * self.width;
            depth[off + r.x0 as usize..=off + r.x1 as usize].fill(NO_SURFACE);
        }
    }

    /// Clears `rect` and draws every object into it; pixels outside `rect`
    /// are untouched. `shapes[i]` is drawn at `poses[i]`.
    ///
    /// Inside `rect` the result equals the same region of a full render.
    pub fn render_rect<P: RenderPose>(
        &self,
        shapes: &[Shape],
        poses: &[P],
        rect: PixelRect,
        depth: &mut [f32],
    ) -> Result<(), RenderError> {
        self.check_buffer(depth)?;
        if shapes.len() != poses.len() {
            return Err(RenderError::invalid(
                "poses",
                format!("{} poses for {} shapes", poses.len(), shapes.len()),
            ));
        }
        self.clear(rect, depth);
        for (s, p) in shapes.iter().zip(poses) {
            self.draw_box(s, p, rect, depth);
        }
        Ok(())
    }

    /// Renders the whole image: [`Rasterizer::render_rect`] on the full rectangle.
    pub fn render<P: RenderPose>(
        &self,
        shapes: &[Shape],
        poses: &[P],
        depth: &mut [f32],
    ) -> Result<(), RenderError> {
        self.render_rect(shapes, poses, self.full_rect(), depth)
    }

    /// Draws one box into `depth` (z-buffer minimum) touching only pixels of
    /// `rect`. Does not clear. Non-finite poses or sizes draw nothing.
    ///
    /// # Panics
    /// If `depth.len() != width · height`.
    #[inline]
    pub fn draw_box<P: RenderPose>(
        &self,
        shape: &Shape,
        pose: &P,
        rect: PixelRect,
        depth: &mut [f32],
    ) {
        self.draw_box_matrix(&shape.half_extents(), &pose.pose_matrix(), rect, depth);
    }

    /// [`Rasterizer::draw_box`] with half extents and a pose already
    /// converted (the form to use when drawing many boxes).
    ///
    /// # Panics
    /// If `depth.len() != width · height`.
    pub fn draw_box_matrix(
        &self,
        half: &Vector3<f64>,
        pose: &PoseMatrix,
        rect: PixelRect,
        depth: &mut [f32],
    ) {
        self.draw_prepared(&self.prepare_box_matrix(half, pose), rect, depth);
    }

    /// Projects a box once for drawing it many times (into different
    /// rectangles, as an incremental renderer redraws the unmoved boxes
    /// around a moved one): the work of [`Rasterizer::draw_box_matrix`]
    /// that does not depend on the rectangle. Non-finite poses or sizes
    /// prepare a box that draws nothing.
    pub fn prepare_box_matrix(&self, half: &Vector3<f64>, pose: &PoseMatrix) -> PreparedBox {
        if !drawable(half, pose) {
            return PreparedBox::default();
        }
        self.prepare_corners(half, pose, &box_corners_camera(half, pose))
    }

    /// [`footprint_matrix`] and [`Rasterizer::prepare_box_matrix`] of one
    /// box at once, its corners transformed once: the same rectangle, and
    /// the same prepared box where the rectangle exists (a box with no
    /// footprint gets the default, which draws nothing, as the prepared box
    /// would draw nothing in the image either).
    pub fn place_box_matrix(
        &self,
        half: &Vector3<f64>,
        pose: &PoseMatrix,
    ) -> (Option<PixelRect>, PreparedBox) {
        if !drawable(half, pose) {
            return (None, PreparedBox::default());
        }
        let corners = box_corners_camera(half, pose);
        let r = footprint_corners(&self.camera, &corners);
        let b = match r {
            Some(_) => self.prepare_corners(half, pose, &corners),
            None => PreparedBox::default(),
        };
        (r, b)
    }

    /// [`Rasterizer::prepare_box_matrix`] of a drawable box whose camera-frame
    /// corners are `corners`.
    #[inline]
    fn prepare_corners(
        &self,
        half: &Vector3<f64>,
        pose: &PoseMatrix,
        corners: &[Point3<f64>; 8],
    ) -> PreparedBox {
        if corners.iter().all(|c| c.z < Z_NEAR) {
            return PreparedBox::default();
        }
        if !corners.iter().all(|c| c.z >= Z_NEAR) {
            return PreparedBox(Prepared::NearClipped {
                half: *half,
                pose: *pose,
            });
        }
        // The box's image is the convex hull of its projected corners; the
        // visible depth along a ray is where it enters the box: the largest
        // z over the front-face planes, i.e. the smallest 1/z.
        let t = pose.translation();
        let c = &self.camera;
        let mut proj = [Vert::default(); 8];
        let (mut zmin, mut zmax) = (f64::INFINITY, f64::NEG_INFINITY);
        for (o, p) in proj.iter_mut().zip(corners) {
            let iz = 1.0 / p.z;
            *o = Vert {
                x: c.fx * p.x * iz + c.cx,
                y: c.fy * p.y * iz + c.cy,
            };
            zmin = fmin(zmin, p.z);
            zmax = fmax(zmax, p.z);
        }
        let mut planes = [InvDepthPlane::default(); 3];
        let mut np = 0;
        for face in &BOX_FACES {
            let n = pose.column(face.axis) * if face.positive { 1.0 } else { -1.0 };
            let d = n.dot(&t) + half[face.axis];
            if d < 0.0 && np < 3 {
                planes[np] = self.inv_depth_plane(&n, d);
                np += 1;
            }
        }
        let (hull, m) = convex_hull8(&proj);
        if np == 0 || m < 3 {
            return PreparedBox::default();
        }
        PreparedBox(Prepared::Convex {
            hull,
            m: m as u8,
            planes,
            np: np as u8,
            zmin,
            zmax,
        })
    }

    /// Draws a [`PreparedBox`] into `depth` (z-buffer minimum) touching only
    /// pixels of `rect`; the same pixels as [`Rasterizer::draw_box_matrix`]
    /// with the box and pose it was prepared from. Does not clear.
    ///
    /// # Panics
    /// If `depth.len() != width · height`.
    pub fn draw_prepared(&self, b: &PreparedBox, rect: PixelRect, depth: &mut [f32]) {
        assert_eq!(depth.len(), self.width * self.height, "depth buffer size");
        let Some(rect) = rect.intersect(&self.full_rect()) else {
            return;
        };
        match &b.0 {
            Prepared::Nothing => {}
            Prepared::Convex {
                hull,
                m,
                planes,
                np,
                zmin,
                zmax,
            } => self.fill_polygon(
                &hull[..*m as usize],
                &planes[..*np as usize],
                *zmin,
                *zmax,
                rect,
                depth,
            ),
            Prepared::NearClipped { half, pose } => self.draw_near_clipped(half, pose, rect, depth),
        }
    }

    /// A box that crosses the near plane: every face, clipped, culling off.
    fn draw_near_clipped(
        &self,
        half: &Vector3<f64>,
        pose: &PoseMatrix,
        rect: PixelRect,
        depth: &mut [f32],
    ) {
        let corners = box_corners_camera(half, pose);
        let t = pose.translation();
        let c = &self.camera;
        for face in &BOX_FACES {
            let n = pose.column(face.axis) * if face.positive { 1.0 } else { -1.0 };
            let d = n.dot(&t) + half[face.axis];
            if d.abs() < 1e-12 {
                continue; // plane through the camera centre: seen edge-on
            }
            let mut cam = [CamVert::default(); MAX_POLY];
            for (o, &ci) in cam.iter_mut().zip(&face.corners) {
                *o = CamVert {
                    p: [corners[ci].x, corners[ci].y, corners[ci].z],
                };
            }
            let (cam, m) = clip_near(&cam[..4]);
            if m < 3 {
                continue;
            }
            let mut v = [Vert::default(); MAX_POLY];
            let (mut zmin, mut zmax) = (f64::INFINITY, f64::NEG_INFINITY);
            for (o, p) in v.iter_mut().zip(&cam[..m]) {
                let [x, y, z] = p.p;
                let iz = 1.0 / z;
                *o = Vert {
                    x: c.fx * x * iz + c.cx,
                    y: c.fy * y * iz + c.cy,
                };
                zmin = fmin(zmin, z);
                zmax = fmax(zmax, z);
            }
            let plane = [self.inv_depth_plane(&n, d)];
            self.fill_polygon(&v[..m], &plane, zmin, zmax, rect, depth);
        }
    }

    /// `1/z` of the camera-space plane `n·p = d` along pixel rays, as a
    /// linear function of (col, row).
    #[inline]
    fn inv_depth_plane(&self, n: &Vector3<f64>, d: f64) -> InvDepthPlane {
        let inv_d = 1.0 / d;
        InvDepthPlane {
            a: n.x * self.ifx * inv_d,
            b: n.y * self.ify * inv_d,
            c: (n.z - n.x * self.cxf - n.y * self.cyf) * inv_d,
        }
    }

    /// Fills one projected convex polygon; the depth at a pixel is `1 /`
    /// the smallest of the `planes`' `1/z` there, clamped to `[zmin, zmax]`.
    #[inline]
    fn fill_polygon(
        &self,
        v: &[Vert],
        planes: &[InvDepthPlane],
        zmin: f64,
        zmax: f64,
        rect: PixelRect,
        depth: &mut [f32],
    ) {
        let m = v.len();
        let (mut ymin, mut ymax) = (f64::INFINITY, f64::NEG_INFINITY);
        let (mut xmin, mut xmax) = (f64::INFINITY, f64::NEG_INFINITY);
        for o in v {
            xmin = fmin(xmin, o.x);
            xmax = fmax(xmax, o.x);
            ymin = fmin(ymin, o.y);
            ymax = fmax(ymax, o.y);
        }
        // Quick reject against the rectangle.
        if xmax < rect.x0 as f64 - 1.0
            || xmin > rect.x1 as f64 + 1.0
            || ymax < rect.y0 as f64 - 1.0
            || ymin > rect.y1 as f64 + 1.0
        {
            return;
        }
        // Signed area (twice), in pixel coordinates.
        let mut area = 0.0;
        for i in 0..m {
            let p = v[i];
            let q = v[(i + 1) % m];
            area += p.x * q.y - q.x * p.y;
        }
        if area.is_nan() || area.abs() <= 1e-12 {
            return;
        }
        let mut left = [Edge::default(); MAX_POLY];
        let mut right = [Edge::default(); MAX_POLY];
        let (mut nl, mut nr) = (0, 0);
        let mut row_lo = fast_ceil(ymin.max(rect.y0 as f64 - 1.0)).max(rect.y0 as f64);
        let mut row_hi = (-fast_ceil(-ymax.min(rect.y1 as f64 + 1.0))).min(rect.y1 as f64);
        for i in 0..m {
            let p = v[i];
            let q = v[(i + 1) % m];
            let dy = q.y - p.y;
            if dy == 0.0 {
                let dx = q.x - p.x;
                if dx * area > 0.0 {
                    // interior below: top edge, rows on it are in
                    row_lo = row_lo.max(fast_ceil(p.y.clamp(-1.0, self.height as f64 + 1.0)));
                } else {
                    // bottom edge, rows on it are out
                    row_hi = row_hi.min(fast_ceil(p.y.clamp(-1.0, self.height as f64 + 1.0)) - 1.0);
                }
                continue;
            }
            let (a, b) = if (p.y, p.x) < (q.y, q.x) {
                (p, q)
            } else {
                (q, p)
            };
            let e = Edge {
                ax: a.x,
                ay: a.y,
                dxdy: (b.x - a.x) / (b.y - a.y),
            };
            if -dy * area > 0.0 {
                left[nl] = e;
                nl += 1;
            } else {
                right[nr] = e;
                nr += 1;
            }
        }
        if row_lo.is_nan() || row_hi.is_nan() || row_lo > row_hi {
            return;
        }
        let (zmin32, zmax32) = (zmin as f32, zmax as f32);
        // Unused plane slots never win the minimum.
        let mut a32 = [0.0f32; 3];
        for (o, p) in a32.iter_mut().zip(planes) {
            *o = p.a as f32;
        }
        let (left, right) = (&left[..nl], &right[..nr]);
        let col_lo_r = rect.x0 as f64;
        let col_hi_r = rect.x1 as f64;
        let w = self.width;
        // Depth is evaluated relative to a reference column that depends on
        // the polygon only (not on `rect`), so a rect-limited render is
        // bit-identical to the full render.
        let col_ref = -fast_ceil(-xmin.clamp(0.0, (w - 1) as f64));
        let mut row = row_lo;
        while row <= row_hi {
            // Left edges: col >= ceil(x); right edges: col <= ceil(x) - 1.
            let mut xl = f64::NEG_INFINITY;
            for e in left {
                xl = fmax(xl, e.x_at(row));
            }
            let mut xr = f64::INFINITY;
            for e in right {
                xr = fmin(xr, e.x_at(row));
            }
            let lo = fmax(fast_ceil(fmax(xl, col_lo_r - 1.0)), col_lo_r);
            let hi = fmin(fast_ceil(fmin(xr, col_hi_r + 1.0)) - 1.0, col_hi_r);
            if lo <= hi {
                let mut base = [f32::MAX; 3];
                for (o, p) in base.iter_mut().zip(planes) {
                    *o = (p.a * col_ref + p.b * row + p.c) as f32;
                }
                let off = row as usize * w;
                let span = &mut depth[off + lo as usize..=off + hi as usize];
                let k0 = (lo - col_ref) as i32;
                match planes.len() {
                    1 => fill_span::<1>(span, [base[0]], [a32[0]], k0, zmin32, zmax32),
                    2 => fill_span::<2>(
                        span,
                        [base[0], base[1]],
                        [a32[0], a32[1]],
                        k0,
                        zmin32,
                        zmax32,
                    ),
                    _ => fill_span::<3>(span, base, a32, k0, zmin32, zmax32),
                }
            }
            row += 1.0;
        }
    }

    /// The inclusive pixel rectangle `shape` at `pose` may cover: every pixel
    /// the rasteriser can draw for it lies inside (conservative), clipped to
    /// the image. `None` if it is entirely off-screen or behind the near
    /// plane, or the pose is not finite.
    pub fn footprint<P: RenderPose>(&self, shape: &Shape, pose: &P) -> Option<PixelRect> {
        footprint_matrix(&self.camera, &shape.half_extents(), &pose.pose_matrix())
    }
}

/// Fills one span: `depth[k] = min(depth[k], 1 / min_i(base_i + a_i·(k0 + k)))`,
/// the depth clamped to `[zmin, zmax]` (guards rounding at grazing angles).
#[inline(always)]
fn fill_span<const N: usize>(
    span: &mut [f32],
    base: [f32; N],
    a: [f32; N],
    k0: i32,
    zmin: f32,
    zmax: f32,
) {
    for (k, d) in span.iter_mut().enumerate() {
        let kf = (k0 + k as i32) as f32;
        let mut iz = base[0] + a[0] * kf;
        for i in 1..N {
            let v = base[i] + a[i] * kf;
            iz = if v < iz { v } else { iz };
        }
        let z = 1.0 / iz;
        let z = if z > zmin { z } else { zmin };
        let z = if z < zmax { z } else { zmax };
        *d = if z < *d { z } else { *d };
    }
}

/// The convex hull of 8 projected points, counter-clockwise in (x, y)
/// (Andrew's monotone chain; collinear points dropped).
fn convex_hull8(p: &[Vert; 8]) -> ([Vert; MAX_POLY], usize) {
    let mut s = *p;
    // Insertion sort by (x, y).
    for i in 1..8 {
        let mut j = i;
        while j > 0 && (s[j].x < s[j - 1].x || (s[j].x == s[j - 1].x && s[j].y < s[j - 1].y)) {
            s.swap(j, j - 1);
            j -= 1;
        }
    }
    let cross =
        |o: &Vert, a: &Vert, b: &Vert| (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x);
    let mut h = [Vert::default(); 17];
    let mut k = 0;
    for q in &s {
        while k >= 2 && cross(&h[k - 2], &h[k - 1], q) <= 0.0 {
            k -= 1;
        }
        h[k] = *q;
        k += 1;
    }
    let lower = k + 1;
    for q in s.iter().rev().skip(1) {
        while k >= lower && cross(&h[k - 2], &h[k - 1], q) <= 0.0 {
            k -= 1;
        }
        h[k] = *q;
        k += 1;
    }
    let m = (k - 1).min(MAX_POLY); // the last point repeats the first
    let mut out = [Vert::default(); MAX_POLY];
    out[..m].copy_from_slice(&h[..m]);
    (out, m)
}

/// `min` without NaN handling (a NaN `b` yields `a`): compiles to `minsd`.
#[inline(always)]
fn fmin(a: f64, b: f64) -> f64 {
    if b < a { b } else { a }
}

/// `max` without NaN handling (a NaN `b` yields `a`): compiles to `maxsd`.
#[inline(always)]
fn fmax(a: f64, b: f64) -> f64 {
    if b > a { b } else { a }
}

/// `ceil(x)` for |x| < 2⁶³ without a libm call (baseline x86-64 has no
/// rounding instruction); callers clamp `x` to the image range first.
#[inline(always)]
fn fast_ceil(x: f64) -> f64 {
    let t = x as i64 as f64;
    if t < x { t + 1.0 } else { t }
}

/// Sutherland–Hodgman clip of a convex polygon against `z >= Z_NEAR`. The
/// crossing point of an edge is computed from its in-front endpoint, so two
/// faces sharing the edge get the same point.
fn clip_near(poly: &[CamVert]) -> ([CamVert; MAX_POLY], usize) {
    let mut out = [CamVert::default(); MAX_POLY];
    let mut m = 0;
    let n = poly.len();
    for i in 0..n {
        let p = poly[i];
        let q = poly[(i + 1) % n];
        let p_in = p.p[2] >= Z_NEAR;
        let q_in = q.p[2] >= Z_NEAR;
        if p_in {
            out[m] = p;
            m += 1;
        }
        if p_in != q_in && m < MAX_POLY {
            let (a, b) = if p_in { (p, q) } else { (q, p) };
            out[m] = cross_near(&a.p, &b.p);
            m += 1;
        }
    }
    (out, m)
}

/// The point where segment a→b (a in front, b behind) crosses `z = Z_NEAR`.
#[inline]
fn cross_near(a: &[f64; 3], b: &[f64; 3]) -> CamVert {
    let t = (a[2] - Z_NEAR) / (a[2] - b[2]);
    CamVert {
        p: [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), Z_NEAR],
    }
}

/// The inclusive pixel rectangle a box covers (see [`Rasterizer::footprint`]).
pub fn footprint<P: RenderPose>(camera: &Camera, shape: &Shape, pose: &P) -> Option<PixelRect> {
    footprint_matrix(camera, &shape.half_extents(), &pose.pose_matrix())
}

/// [`footprint`] with half extents and a pose already converted.
pub fn footprint_matrix(
    camera: &Camera,
    half: &Vector3<f64>,
    pose: &PoseMatrix,
) -> Option<PixelRect> {
    if !drawable(half, pose) {
        return None;
    }
    footprint_corners(camera, &box_corners_camera(half, pose))
}

/// Whether a box of half extents `half` at `pose` can be drawn at all
/// (finite pose, finite positive sizes).
#[inline]
fn drawable(half: &Vector3<f64>, pose: &PoseMatrix) -> bool {
    half.iter().all(|h| h.is_finite() && *h > 0.0) && pose.is_finite()
}

/// [`footprint_matrix`] of a drawable box whose camera-frame corners are
/// `corners`.
#[inline]
fn footprint_corners(camera: &Camera, corners: &[Point3<f64>; 8]) -> Option<PixelRect> {
    let (mut xmin, mut xmax) = (f64::INFINITY, f64::NEG_INFINITY);
    let (mut ymin, mut ymax) = (f64::INFINITY, f64::NEG_INFINITY);
    let mut add = |p: &[f64; 3]| {
        let x = camera.fx * p[0] / p[2] + camera.cx;
        let y = camera.fy * p[1] / p[2] + camera.cy;
        xmin = xmin.min(x);
        xmax = xmax.max(x);
        ymin = ymin.min(y);
        ymax = ymax.max(y);
    };
    let mut any = false;
    for c in corners {
        if c.z >= Z_NEAR {
            add(&[c.x, c.y, c.z]);
            any = true;
        }
    }
    if !any {
        return None;
    }
    for [i, j] in BOX_EDGES {
        let (a, b) = (corners[i], corners[j]);
        let (a_in, b_in) = (a.z >= Z_NEAR, b.z >= Z_NEAR);
        if a_in != b_in {
            let (f, r) = if a_in { (a, b) } else { (b, a) };
            add(&cross_near(&[f.x, f.y, f.z], &[r.x, r.y, r.z]).p);
        }
    }
    // Pixel centres the rasteriser may cover lie in [ceil(min), floor(max)];
    // a small margin absorbs rounding in the span computation.
    const MARGIN: f64 = 1e-3;
    let w = camera.width as f64 - 1.0;
    let h = camera.height as f64 - 1.0;
    let x0 = (xmin - MARGIN).ceil().max(0.0);
    let x1 = (xmax + MARGIN).floor().min(w);
    let y0 = (ymin - MARGIN).ceil().max(0.0);
    let y1 = (ymax + MARGIN).floor().min(h);
    if x0.is_nan() || x1.is_nan() || y0.is_nan() || y1.is_nan() || x0 > x1 || y0 > y1 {
        return None;
    }
    PixelRect::new(x0 as u32, y0 as u32, x1 as u32, y1 as u32)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Isometry3, Translation3, UnitQuaternion};

    fn cam(w: u32, h: u32) -> Camera {
        Camera {
            width: w,
            height: h,
            fx: 100.0,
            fy: 100.0,
            cx: (w as f64 - 1.0) / 2.0,
            cy: (h as f64 - 1.0) / 2.0,
        }
    }

    #[test]
    fn face_on_box_depth_and_edges() {
        // Camera with c = (40, 30); a box whose front face at z = 1 spans
        // x ∈ [-0.105, 0.105], y ∈ [-0.055, 0.055] → columns 40 ± 10.5,
        // rows 30 ± 5.5: columns 30..=50, rows 25..=35.
        let camera = Camera {
            width: 80,
            height: 60,
            fx: 100.0,
            fy: 100.0,
            cx: 40.0,
            cy: 30.0,
        };
        let r = Rasterizer::new(&camera).unwrap();
        let shape = Shape::Box {
            size: [0.21, 0.11, 0.4],
        };
        let pose = Isometry3::translation(0.0, 0.0, 1.2);
        let mut d = vec![0.0; camera.pixel_count()];
        r.render(&[shape], &[pose], &mut d).unwrap();
        for row in 0..60 {
            for col in 0..80 {
                let v = d[row * 80 + col];
                let inside = (30..=50).contains(&col) && (25..=35).contains(&row);
                if inside {
                    assert!((v - 1.0).abs() < 1e-6, "({col},{row}) {v}");
                } else {
                    assert_eq!(v, NO_SURFACE, "({col},{row})");
                }
            }
        }
    }

    #[test]
    fn exact_integer_edges_follow_top_left_rule() {
        // Face edges exactly on pixel centres: x ∈ [30, 50], y ∈ [25, 35].
        let camera = Camera {
            width: 80,
            height: 60,
            fx: 100.0,
            fy: 100.0,
            cx: 40.0,
            cy: 30.0,
        };
        let r = Rasterizer::new(&camera).unwrap();
        let mut d = vec![0.0; camera.pixel_count()];
        // A face spanning exactly [30, 50] × [25, 35] at z = 1:
        let shape = Shape::Box {
            size: [0.2, 0.1, 0.2],
        };
        let pose = Isometry3::translation(0.0, 0.0, 1.1);
        r.render(&[shape], &[pose], &mut d).unwrap();
        for row in 0..60 {
            for col in 0..80 {
                let v = d[row * 80 + col];
                // left/top edges in, right/bottom out
                let inside = (30..50).contains(&col) && (25..35).contains(&row);
                assert_eq!(v.is_finite(), inside, "({col},{row}) {v}");
            }
        }
    }

    #[test]
    fn rect_render_matches_full_render_inside() {
        let camera = cam(64, 48);
        let r = Rasterizer::new(&camera).unwrap();
        let shapes = [
            Shape::Box {
                size: [0.2, 0.3, 0.1],
            },
            Shape::Box {
                size: [0.5, 0.1, 0.3],
            },
        ];
        let poses = [
            Isometry3::from_parts(
                Translation3::new(0.05, 0.02, 1.0),
                UnitQuaternion::from_euler_angles(0.3, 0.5, 0.1),
            ),
            Isometry3::from_parts(
                Translation3::new(-0.1, 0.0, 1.3),
                UnitQuaternion::from_euler_angles(-0.2, 0.1, 0.7),
            ),
        ];
        let mut full = vec![0.0; camera.pixel_count()];
        r.render(&shapes, &poses, &mut full).unwrap();
        let rect = PixelRect::new(10, 7, 40, 30).unwrap();
        let mut part = vec![-1.0; camera.pixel_count()];
        r.render_rect(&shapes, &poses, rect, &mut part).unwrap();
        for row in 0..48 {
            for col in 0..64 {
                let i = row * 64 + col;
                if rect.contains(col as u32, row as u32) {
                    assert_eq!(part[i], full[i]);
                } else {
                    assert_eq!(part[i], -1.0);
                }
            }
        }
        // Footprints are conservative.
        for (s, p) in shapes.iter().zip(&poses) {
            let fp = r.footprint(s, p).unwrap();
            let mut one = vec![0.0; camera.pixel_count()];
            r.render(&[*s], &[*p], &mut one).unwrap();
            for (i, v) in one.iter().enumerate() {
                if v.is_finite() {
                    assert!(fp.contains((i % 64) as u32, (i / 64) as u32));
                }
            }
        }
    }

    #[test]
    fn boxes_behind_and_around_the_camera_do_not_explode() {
        let camera = cam(40, 30);
        let r = Rasterizer::new(&camera).unwrap();
        let mut d = vec![0.0; camera.pixel_count()];
        // Entirely behind.
        let behind = Isometry3::translation(0.0, 0.0, -2.0);
        r.render(&[Shape::Box { size: [1.0; 3] }], &[behind], &mut d)
            .unwrap();
        assert!(d.iter().all(|v| *v == NO_SURFACE));
        assert!(
            r.footprint(&Shape::Box { size: [1.0; 3] }, &behind)
                .is_none()
        );
        // Camera inside a 2 m cube: sees the inner far wall at z = 1.
        let inside = Isometry3::translation(0.0, 0.0, 0.0);
        r.render(&[Shape::Box { size: [2.0; 3] }], &[inside], &mut d)
            .unwrap();
        assert!(d.iter().all(|v| (v - 1.0).abs() < 1e-5), "{:?}", &d[..5]);
        // A long box crossing the camera plane: finite, positive depths only.
        let cross = Isometry3::from_parts(
            Translation3::new(0.0, 0.08, 0.3),
            UnitQuaternion::from_euler_angles(0.02, 0.03, 0.0),
        );
        r.render(
            &[Shape::Box {
                size: [0.1, 0.1, 3.0],
            }],
            &[cross],
            &mut d,
        )
        .unwrap();
        assert!(
            d.iter()
                .all(|v| *v == NO_SURFACE || (*v >= Z_NEAR as f32 && v.is_finite()))
        );
        assert!(d.iter().any(|v| v.is_finite()));
        // NaN pose: nothing drawn, no panic.
        let nan = Isometry3::translation(f64::NAN, 0.0, 1.0);
        r.render(&[Shape::Box { size: [1.0; 3] }], &[nan], &mut d)
            .unwrap();
        assert!(d.iter().all(|v| *v == NO_SURFACE));
    }

    /// The fused placement gives the footprint and prepared box of the two
    /// separate calls, bit for bit.
    #[test]
    fn place_equals_footprint_and_prepare() {
        let camera = cam(80, 60);
        let r = Rasterizer::new(&camera).unwrap();
        let half = Vector3::new(0.05, 0.1, 0.02);
        for k in 0..200 {
            let a = k as f64 * 0.173;
            let pose = Isometry3::from_parts(
                Translation3::new(0.3 * a.sin(), 0.2 * a.cos(), 0.05 + 0.01 * k as f64),
                UnitQuaternion::from_euler_angles(a, 0.7 * a, 1.3 * a),
            );
            let m = pose.pose_matrix();
            let (rect, b) = r.place_box_matrix(&half, &m);
            assert_eq!(rect, footprint_matrix(&camera, &half, &m));
            let (mut d1, mut d2) = (vec![NO_SURFACE; 4800], vec![NO_SURFACE; 4800]);
            if rect.is_some() {
                r.draw_prepared(&r.prepare_box_matrix(&half, &m), r.full_rect(), &mut d1);
            }
            r.draw_prepared(&b, r.full_rect(), &mut d2);
            assert!(d1.iter().zip(&d2).all(|(x, y)| x.to_bits() == y.to_bits()));
        }
    }
}
