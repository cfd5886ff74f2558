//! The simulated set: a wall (and optionally a table), the working volume
//! the boxes move in, random box sizes and collision-free initial placement.

use depth_render::{Camera, Shape};
use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion};
use rand::RngExt;
use rand_distr::StandardNormal;

use super::collision::boxes_intersect;
use super::visibility::{Posed, VisibilityCheck};

/// Shortest and longest box edge, metres.
pub const EDGE_RANGE: (f64, f64) = (0.06, 0.25);
/// Least difference between two edges of one box, metres: with distinct
/// edges a box's only symmetries are the 180° turns about its axes.
pub const EDGE_GAP: f64 = 0.015;
/// Nearest and farthest box centre depth (camera z), metres: the default
/// of [`crate::SimConfig::depth_range`].
pub const DEPTH_RANGE: (f64, f64) = (0.8, 2.5);
/// Depth margin of a new box centre from either end of the depth range
/// when placing boxes, metres.
pub const DEPTH_MARGIN: f64 = 0.1;
/// Camera z of the wall's front face, metres.
pub const WALL_Z: f64 = 3.0;
/// Camera y of the table top (y points down), metres.
pub const TABLE_TOP_Y: f64 = 0.3;
/// Clearance kept between boxes (and to the wall/table) when placing them.
pub const PLACEMENT_CLEARANCE: f64 = 0.02;
/// Clearance kept while moving.
pub const MOTION_CLEARANCE: f64 = 0.002;
/// Placement attempts per box before giving up.
pub const PLACEMENT_ATTEMPTS: usize = 2000;
/// Least visible fraction of every box at the first frame, whatever
/// `min_visible` is (with `min_visible = 0` later frames may hide a box
/// completely).
pub const MIN_INITIAL_VISIBLE: f64 = 0.3;
/// Depth offset (nearest, farthest) of a box placed in front of or behind
/// an earlier one, metres (capped by the depth range's width).
const OVERLAP_DZ: (f64, f64) = (0.25, 0.6);
/// Fraction of the image kept free at each border for box centres.
const IMAGE_MARGIN: f64 = 0.08;

/// A static box of the set (not tracked): the wall or the table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StaticBox {
    /// Its shape.
    pub shape: Shape,
    /// Camera-from-object pose.
    pub pose: Isometry3<f64>,
}

/// The static set: the wall behind the boxes and an optional table below.
/// The statics as (shape, pose) pairs, as [`VisibilityCheck`] takes them.
pub fn posed(statics: &[StaticBox]) -> Vec<Posed> {
    statics.iter().map(|s| (s.shape, s.pose)).collect()
}

pub fn environment(camera: &Camera, table: bool) -> Vec<StaticBox> {
    // Cover the frustum at the wall's depth with room to spare.
    let half_w = WALL_Z * camera.cx.max(camera.width as f64 - 1.0 - camera.cx) / camera.fx;
    let half_h = WALL_Z * camera.cy.max(camera.height as f64 - 1.0 - camera.cy) / camera.fy;
    let (sx, sy, thick) = (2.0 * half_w * 1.5 + 1.0, 2.0 * half_h * 1.5 + 1.0, 0.2);
    let mut set = vec![StaticBox {
        shape: Shape::Box {
            size: [sx, sy, thick],
        },
        pose: Isometry3::translation(0.0, 0.0, WALL_Z + 0.5 * thick),
    }];
    if table {
        let (near, far, t) = (0.5, WALL_Z, 0.05);
        set.push(StaticBox {
            shape: Shape::Box {
                size: [sx, t, far - near],
            },
            pose: Isometry3::translation(0.0, TABLE_TOP_Y + 0.5 * t, 0.5 * (near + far)),
        });
    }
    set
}

/// The volume box centres stay in: depth (camera z) in a range —
/// [`DEPTH_RANGE`] by default, a narrower slab in front of the robot in a
/// mixed robot scene ([`crate::robot_scene`]) — and projecting inside the
/// image less a border of 8 %.
#[derive(Debug, Clone, Copy)]
pub struct Workspace {
    camera: Camera,
    depth: (f64, f64),
}

impl Workspace {
    /// The workspace of `camera`, depths in [`DEPTH_RANGE`].
    pub fn new(camera: Camera) -> Self {
        Self::with_depth(camera, DEPTH_RANGE)
    }

    /// The workspace of `camera` with centre depths in `depth` (nearest,
    /// farthest), metres.
    pub fn with_depth(camera: Camera, depth: (f64, f64)) -> Self {
        Workspace { camera, depth }
    }

    /// The camera.
    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    /// The range of centre depths (nearest, farthest), metres.
    pub fn depth(&self) -> (f64, f64) {
        self.depth
    }

    /// Whether a box centre at `p` (camera frame) is inside.
    pub fn contains(&self, p: &Point3<f64>) -> bool {
        if !(p.z >= self.depth.0 && p.z <= self.depth.1) {
            return false;
        }
        let q = self.camera.project(p);
        let (w, h) = (
            self.camera.width as f64 - 1.0,
            self.camera.height as f64 - 1.0,
        );
        q.x >= IMAGE_MARGIN * w
            && q.x <= (1.0 - IMAGE_MARGIN) * w
            && q.y >= IMAGE_MARGIN * h
            && q.y <= (1.0 - IMAGE_MARGIN) * h
    }

    /// A uniformly random depth for a new box centre: the depth range less
    /// [`DEPTH_MARGIN`] at each end (less a quarter of the range each end
    /// when the range is narrower than four margins).
    fn random_depth<R: rand::Rng>(&self, rng: &mut R) -> f64 {
        let (near, far) = self.depth;
        let m = DEPTH_MARGIN.min(0.25 * (far - near));
        rng.random_range(near + m..=far - m)
    }

    /// A uniformly random centre pixel inside the margins.
    fn random_pixel<R: rand::Rng>(&self, rng: &mut R) -> (f64, f64) {
        let (w, h) = (
            self.camera.width as f64 - 1.0,
            self.camera.height as f64 - 1.0,
        );
        (
            rng.random_range(IMAGE_MARGIN * w..=(1.0 - IMAGE_MARGIN) * w),
            rng.random_range(IMAGE_MARGIN * h..=(1.0 - IMAGE_MARGIN) * h),
        )
    }
}

/// A random box: three edges in [`EDGE_RANGE`], pairwise at least
/// [`EDGE_GAP`] apart, in random axis order.
pub fn random_box<R: rand::Rng>(rng: &mut R) -> Shape {
    let span = EDGE_RANGE.1 - EDGE_RANGE.0 - 2.0 * EDGE_GAP;
    let mut u: [f64; 3] = std::array::from_fn(|_| rng.random_range(0.0..=span));
    u.sort_by(f64::total_cmp);
    let mut edges: [f64; 3] = std::array::from_fn(|k| EDGE_RANGE.0 + u[k] + k as f64 * EDGE_GAP);
    // Random axis order (Fisher–Yates on three).
    for k in (1..3).rev() {
        let j = rng.random_range(0..=k);
        edges.swap(k, j);
    }
    Shape::Box { size: edges }
}

/// Half the space diagonal of the largest box [`random_box`] can draw
/// (edges 25, 23.5 and 22 cm): no point of a box is farther than this from
/// its centre, metres.
pub fn max_half_diagonal() -> f64 {
    let e = [
        EDGE_RANGE.1,
        EDGE_RANGE.1 - EDGE_GAP,
        EDGE_RANGE.1 - 2.0 * EDGE_GAP,
    ];
    0.5 * (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt()
}

/// A uniformly random rotation (normalised 4-D Gaussian).
pub fn random_rotation<R: rand::Rng>(rng: &mut R) -> UnitQuaternion<f64> {
    loop {
        let q: [f64; 4] = std::array::from_fn(|_| rng.sample(StandardNormal));
        let q = Quaternion::new(q[0], q[1], q[2], q[3]);
        if q.norm() > 1e-6 {
            return UnitQuaternion::from_quaternion(q);
        }
    }
}

/// Whether `shape` at `pose` keeps `clearance` from every static box and
/// from every `(shape, pose)` in `others`.
pub fn is_free(
    shape: &Shape,
    pose: &Isometry3<f64>,
    statics: &[StaticBox],
    others: impl IntoIterator<Item = (Shape, Isometry3<f64>)>,
    clearance: f64,
) -> bool {
    statics
        .iter()
        .all(|s| !boxes_intersect(shape, pose, &s.shape, &s.pose, clearance))
        && others
            .into_iter()
            .all(|(s, p)| !boxes_intersect(shape, pose, &s, &p, clearance))
}

/// For every box, its visible fraction in the full scene (boxes and
/// statics) as seen by `camera`: the pixels it covers in the image over the
/// pixels of its whole silhouette, inside the image or not (see
/// [`super::visibility`]). A box too small to cover any pixel counts as
/// fully visible (nothing can be said about it at this resolution).
pub fn visible_fractions(
    camera: &Camera,
    boxes: &[(Shape, Isometry3<f64>)],
    statics: &[StaticBox],
) -> Vec<f64> {
    match VisibilityCheck::new(camera) {
        Ok(mut check) => check.fractions(boxes, &posed(statics)),
        Err(_) => vec![0.0; boxes.len()],
    }
}

/// Places `count` random boxes in `ws` without collisions. About half of the boxes
/// after the first are put in front of or behind an earlier one with
/// overlapping image footprints, so that they occlude one another; but
/// every box keeps at least `min_visible` (and at least
/// [`MIN_INITIAL_VISIBLE`]) of its silhouette visible in the first frame,
/// as measured by `check`, so that it can be told where it starts.
///
/// Returns `Err(placed)` with the number placed when a box could not be put
/// anywhere in [`PLACEMENT_ATTEMPTS`] tries.
pub fn place_boxes<R: rand::Rng>(
    rng: &mut R,
    count: usize,
    ws: &Workspace,
    statics: &[StaticBox],
    check: &mut VisibilityCheck,
    min_visible: f64,
) -> Result<Vec<(Shape, Isometry3<f64>)>, usize> {
    let fixed = posed(statics);
    let camera = ws.camera();
    // The depth offset of a box put in front of or behind an earlier one:
    // 0.25–0.6 m, or less in a depth range narrower than that (the slab of
    // a mixed robot scene).
    let width = ws.depth.1 - ws.depth.0;
    let overlap_dz = (OVERLAP_DZ.0.min(0.25 * width), OVERLAP_DZ.1.min(width));
    let min_visible = min_visible.max(MIN_INITIAL_VISIBLE);
    let mut placed: Vec<(Shape, Isometry3<f64>)> = Vec::with_capacity(count);
    for i in 0..count {
        let mut found = None;
        for _ in 0..PLACEMENT_ATTEMPTS {
            let shape = random_box(rng);
            let rotation = random_rotation(rng);
            let centre = if i > 0 && rng.random_bool(0.5) {
                // Overlap an earlier box's footprint at another depth.
                let (_, other) = placed[rng.random_range(0..i)];
                let c = other.translation.vector;
                let dz = rng.random_range(overlap_dz.0..overlap_dz.1)
                    * if rng.random_bool(0.5) { 1.0 } else { -1.0 };
                let z = c.z + dz;
                let px = camera.project(&Point3::from(c));
                let reach = 0.12 * camera.fx / c.z; // about a box size in pixels
                let col = px.x + rng.random_range(-reach..=reach);
                let row = px.y + rng.random_range(-reach..=reach);
                camera.unproject(col, row, z)
            } else {
                let (col, row) = ws.random_pixel(rng);
                let z = ws.random_depth(rng);
                camera.unproject(col, row, z)
            };
            if !ws.contains(&centre) {
                continue;
            }
            let pose = Isometry3::from_parts(Translation3::from(centre.coords), rotation);
            if !is_free(
                &shape,
                &pose,
                statics,
                placed.iter().copied(),
                PLACEMENT_CLEARANCE,
            ) {
                continue;
            }
            placed.push((shape, pose));
            let visible = check.all_at_least(&placed, &fixed, min_visible, i);
            placed.pop();
            if visible {
                found = Some((shape, pose));
                break;
            }
        }
        match found {
            Some(b) => placed.push(b),
            None => return Err(i),
        }
    }
    Ok(placed)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn boxes_have_distinct_edges_in_range() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..500 {
            let Shape::Box { size } = random_box(&mut rng);
            for (k, &e) in size.iter().enumerate() {
                assert!(
                    (EDGE_RANGE.0..=EDGE_RANGE.1 + 1e-12).contains(&e),
                    "{size:?}"
                );
                for &f in &size[k + 1..] {
                    assert!((e - f).abs() >= EDGE_GAP - 1e-12, "{size:?}");
                }
            }
        }
    }

    #[test]
    fn no_box_reaches_past_the_largest_half_diagonal() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let h = max_half_diagonal();
        assert!((h - 0.2038).abs() < 1e-4, "{h}");
        for _ in 0..500 {
            assert!(random_box(&mut rng).half_extents().norm() <= h + 1e-12);
        }
    }

    #[test]
    fn twelve_boxes_fit_and_too_many_do_not() {
        let cam = Camera::KINECT_V1;
        let set = environment(&cam, true);
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let mut check = VisibilityCheck::reduced(&cam).unwrap();
        let boxes = place_boxes(&mut rng, 12, &Workspace::new(cam), &set, &mut check, 0.0).unwrap();
        for (i, (s, p)) in boxes.iter().enumerate() {
            assert!(Workspace::new(cam).contains(&Point3::from(p.translation.vector)));
            assert!(is_free(s, p, &set, boxes[..i].iter().copied(), 0.0));
        }
        // Every box is visible enough at full resolution too (the check ran
        // at a quarter; allow for the coarser sampling).
        let vis = visible_fractions(&cam, &boxes, &set);
        assert!(
            vis.iter().all(|&v| v >= MIN_INITIAL_VISIBLE - 0.1),
            "{vis:?}"
        );
        // Some boxes do occlude others.
        assert!(vis.iter().any(|&v| v < 0.99), "{vis:?}");
        // The working volume has no room for a thousand boxes.
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        assert!(place_boxes(&mut rng, 1000, &Workspace::new(cam), &set, &mut check, 0.0).is_err());
    }
}
