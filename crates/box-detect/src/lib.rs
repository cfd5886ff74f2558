//! `box-detect`: where may boxes of known sizes be, given one depth frame?
//!
//! A user knows the sizes of the boxes in a recording (tape measure, CAD)
//! but not their poses. [`detect`] finds pose hypotheses for every box
//! globally — from the frame alone, not by diffusing particles — to start
//! tracking without initial poses, or to re-acquire a lost box from the
//! pixels the other boxes do not explain ([`Frame::explained`]). Boxes of
//! different sizes are told apart by their sizes.
//!
//! # Method
//! 1. The frame is downsampled by an integer factor to at most
//!    [`DetectConfig::max_pixels`] pixels (every `k`-th pixel, as
//!    `Camera::downsample`), back-projected, and given normals by PCA over a
//!    small window (≈ [`DetectConfig::normal_radius`] at 1 m) that leaves
//!    out neighbours across depth jumps.
//! 2. Background: with [`Frame::background`], pixels within
//!    `background_tolerance·z²` of it (or behind it); without, dominant
//!    planes found by seeded RANSAC (inliers agree in distance *and*
//!    normal; support weighted by the area a pixel covers), removed when a
//!    plane covers more than `plane_area_factor` times the largest box
//!    face (smaller planes are box faces: kept, and not drawn from again).
//! 3. Segments: connected components of the remaining pixels (explained
//!    pixels removed first); 4-neighbours join unless a depth jump
//!    (> `discontinuity·z` + 2.5 pixels) separates them. Concave creases —
//!    where two boxes meet; a box's own edges are convex — are found
//!    between pixels one normal window apart (normals blur a crease over
//!    the window, so neighbouring normals alone leak across it) whose
//!    normals converge faster than `concavity`; the pixels between form a
//!    barrier, and rejoin afterwards the segment whose surface they continue.
//! 4. Per segment, a box frame: face normals clustered into up to three
//!    near-orthogonal directions (mean-shift modes) and orthonormalised by
//!    weighted Procrustes; a single visible face takes its in-plane axes
//!    from the smallest bounding rectangle. Robust (1–99 %) extents along
//!    the axes, each axis pointing towards the camera.
//! 5. Candidates: every box × segment × axis permutation whose extents are
//!    not longer than the edges (by more than `size_tolerance` plus two
//!    pixels); an extent shorter than its edge (a partly hidden box)
//!    leaves two centres — the visible face pushed back by the half edge,
//!    or the box extending from the far end towards the camera (behind an
//!    occluder; not tried along axes close to the line of sight).
//! 6. Every candidate is fitted to its segment's points by Levenberg–
//!    Marquardt on the points' signed distances to the box surface (Huber
//!    weights; an ICP with exact correspondences) and scored by the
//!    [`Scorer`] (default [`DepthScorer`]); the best
//!    [`DetectConfig::refine_per_segment`] per box and segment are refined
//!    by a coordinate search on the score; per box the best
//!    [`DetectConfig::max_hypotheses`] distinct ones are kept, each as the
//!    box's symmetric representative closest to the camera's axes.
//! 7. The joint assignment of boxes to segments (each used at most once)
//!    maximises the summed score with the Hungarian method
//!    (`pathfinding::kuhn_munkres`, scores scaled to integers), with one
//!    "unassigned" column per box worth [`DetectConfig::min_score`].
//!
//! The geometry proposes, the scorer decides: segments and extents only
//! have to be good enough to start the fit, and every choice the geometry
//! cannot make (axis permutation, which way a hidden box extends, which
//! box a segment is) is left to the score of a rendered box.
//!
//! # Limitations
//! - Boxes that touch with coplanar faces and no crease or depth step
//!   between them merge into one segment: only one of them is assigned.
//! - Boxes within about 1 cm of each other in every edge are confused at
//!   320×240 with sensor noise (the sizes are the only identity).
//! - A box seen as a small fragment (mostly hidden) may be placed off by
//!   its hidden extent; its hypotheses still list the alternatives.
//! - The background must be planar (RANSAC) or learnt; clutter that is
//!   neither becomes segments the boxes may be assigned to if they fit.
//!   On a real kitchen recording (one plastic tub modelled as a box, no
//!   learnt background) the tub was assigned (within 1 cm / 5.3°) in one
//!   of six frames checked and was among the hypotheses in two: the box
//!   model fits the tub loosely (it can score below zero at the reference
//!   pose) while cupboard and counter segments score well. Pass a learnt
//!   background there; a larger `depth_noise` (0.007) found it in two of
//!   the six, but tells similar simulated boxes apart less well.
//! - A half-hidden box at 80×60 with sensor noise is a few dozen ragged
//!   pixels and may be lost.
//!
//! Everything is deterministic: RANSAC draws from `ChaCha8Rng` seeded by
//! [`DetectConfig::seed`], and the parallel loops (rayon) only map.
//!
//! ```
//! use box_detect::{Camera, DetectConfig, Frame, detect};
//! let camera = Camera::KINECT_V1.downsample(8);
//! let depth = vec![f32::INFINITY; camera.pixel_count()];
//! let frame = Frame { depth: &depth, camera: &camera, explained: None, background: None };
//! let d = detect(&frame, &[[0.1, 0.2, 0.3]], &DetectConfig::default(), None)?;
//! assert!(d.hypotheses[0].is_empty() && d.assigned[0].is_none());
//! # Ok::<(), box_detect::DetectError>(())
//! ```

mod axes;
mod error;
mod fit;
mod grid;
mod scorer;
mod segment;
mod symmetry;

pub use depth_render::Camera;
pub use error::DetectError;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use pathfinding::prelude::{Matrix, kuhn_munkres};
use rayon::prelude::*;
pub use scorer::DepthScorer;
pub use symmetry::symmetric_error;

/// One depth frame as the tracker sees it.
#[derive(Debug, Clone, Copy)]
pub struct Frame<'a> {
    /// Row-major depth in metres, camera.width*camera.height values;
    /// no reading = +inf (depth_render::NO_SURFACE), NaN or <= 0 (treat all as none).
    pub depth: &'a [f32],
    /// The pinhole camera of `depth`.
    pub camera: &'a Camera,
    /// Pixels already explained by other (tracked) objects: excluded from
    /// segmentation. None = nothing explained.
    pub explained: Option<&'a [bool]>,
    /// A learnt static background depth (same size; +inf where unknown):
    /// a pixel within a few sigma of it is background. None = find the
    /// background on this frame alone (dominant planes by RANSAC).
    pub background: Option<&'a [f32]>,
}

/// The detector's settings. Depth tolerances named "at 1 m" scale with
/// the square of depth (as a structured-light sensor's noise does).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DetectConfig {
    /// Fixes every random draw (RANSAC). Default 0.
    pub seed: u64,
    /// Hypotheses kept per box, ranked. Default 8.
    pub max_hypotheses: usize,
    /// The frame is downsampled (by an integer factor) to at most this many
    /// pixels before segmentation and scoring. Default 320·240.
    pub max_pixels: usize,
    /// Plane inlier distance at 1 m (RANSAC). Default 0.01 m.
    pub plane_tolerance: f64,
    /// Largest normal difference of a plane inlier, degrees. Default 30.
    pub plane_normal_angle: f64,
    /// RANSAC draws per plane. Default 200.
    pub ransac_iterations: usize,
    /// Most background planes removed. Default 4.
    pub max_planes: usize,
    /// A plane is background when its inliers cover more than this many
    /// times the largest box face. Default 3.
    pub plane_area_factor: f64,
    /// With a learnt background: a pixel within this distance (at 1 m) of
    /// it, or behind it, is background. Default 0.02 m.
    pub background_tolerance: f64,
    /// Neighbours whose depths differ by more than `discontinuity · z`
    /// (plus 2.5 pixel sizes) are on different surfaces. Default 0.02.
    pub discontinuity: f64,
    /// Two pixels the normal window's radius apart whose normals converge
    /// faster than this (the change of normal along the step between them,
    /// per unit step: ≈ the sine of the turn) straddle a concave crease —
    /// where two boxes meet — and the pixels between them split segments.
    /// A box's own edges are convex. Default 0.2.
    pub concavity: f64,
    /// Radius of the normal-fitting window at 1 m (metres; 1–4 grid
    /// pixels). Default 0.012.
    pub normal_radius: f64,
    /// Segments smaller than this fraction of the smallest box face are
    /// dropped. Default 0.25.
    pub min_segment_fraction: f64,
    /// How much longer than an edge a visible extent may be (fraction;
    /// plus two pixels), and how much shorter it may be and still be taken
    /// as the whole edge. Default 0.15.
    pub size_tolerance: f64,
    /// Depth noise σ at 1 m of [`DepthScorer`] (the scale of its fit
    /// term). Default 0.0055 m: about a Kinect's noise and disparity steps
    /// plus some room for boxes that are not quite boxes. Larger values
    /// forgive real objects more and tell similar boxes apart less.
    pub depth_noise: f64,
    /// [`DepthScorer`]'s cost of a pixel hidden by an occluder. Default 0.1.
    pub occlusion_penalty: f64,
    /// How many of the best candidates of each box and segment are
    /// refined by a coordinate search on the score (0 = none). Default 2.
    pub refine_per_segment: usize,
    /// Hypotheses scoring at or below this are dropped, and a box is left
    /// unassigned rather than given one worth less. Default 0 (the
    /// [`DepthScorer`]'s "explains nothing"); set it to suit another
    /// scorer — `f64::MIN` keeps every hypothesis and assigns whatever fits
    /// (for a log-likelihood that is not centred on 0).
    pub min_score: f64,
}

impl Default for DetectConfig {
    fn default() -> Self {
        DetectConfig {
            seed: 0,
            max_hypotheses: 8,
            max_pixels: 320 * 240,
            plane_tolerance: 0.01,
            plane_normal_angle: 30.0,
            ransac_iterations: 200,
            max_planes: 4,
            plane_area_factor: 3.0,
            background_tolerance: 0.02,
            discontinuity: 0.02,
            concavity: 0.2,
            normal_radius: 0.012,
            min_segment_fraction: 0.25,
            size_tolerance: 0.15,
            depth_noise: 0.0055,
            occlusion_penalty: 0.1,
            refine_per_segment: 2,
            min_score: 0.0,
        }
    }
}

impl DetectConfig {
    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), DetectError> {
        let bad = |field: &'static str, requirement: &'static str, value: String| {
            Err(DetectError::Config {
                field,
                requirement,
                value,
            })
        };
        if self.max_hypotheses < 1 {
            return bad("max_hypotheses", "≥ 1", self.max_hypotheses.to_string());
        }
        if self.max_pixels < 1 {
            return bad("max_pixels", "≥ 1", self.max_pixels.to_string());
        }
        if self.ransac_iterations < 1 {
            return bad(
                "ransac_iterations",
                "≥ 1",
                self.ransac_iterations.to_string(),
            );
        }
        let positive = [
            ("plane_tolerance", self.plane_tolerance),
            ("plane_area_factor", self.plane_area_factor),
            ("background_tolerance", self.background_tolerance),
            ("discontinuity", self.discontinuity),
            ("normal_radius", self.normal_radius),
            ("depth_noise", self.depth_noise),
        ];
        for (field, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return bad(field, "finite and > 0", v.to_string());
            }
        }
        let non_negative = [
            ("min_segment_fraction", self.min_segment_fraction),
            ("size_tolerance", self.size_tolerance),
            ("concavity", self.concavity),
            ("occlusion_penalty", self.occlusion_penalty),
        ];
        for (field, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return bad(field, "finite and ≥ 0", v.to_string());
            }
        }
        for (field, v) in [("plane_normal_angle", self.plane_normal_angle)] {
            if !(v.is_finite() && v > 0.0 && v < 90.0) {
                return bad(field, "in (0, 90) degrees", v.to_string());
            }
        }
        if !self.min_score.is_finite() {
            return bad("min_score", "finite", self.min_score.to_string());
        }
        Ok(())
    }
}

/// One pose hypothesis for one box.
#[derive(Debug, Clone, PartialEq)]
pub struct Hypothesis {
    /// Camera-from-box, box centred on its origin, edges along its axes
    /// (the symmetric representative closest to the camera's axes).
    pub pose: Isometry3<f64>,
    /// Higher is better (the scorer's value).
    pub score: f64,
    /// Segment pixels supporting it, at full resolution (grid pixels times
    /// the downsampling factor squared).
    pub pixels: usize,
}

/// Scores a hypothesis of box `object` — the tracker passes its own pixel
/// likelihood here (rendering with the other boxes' estimates as occluders).
pub trait Scorer: Sync {
    /// The score of box `object` (index into `sizes`) at `pose`; higher is
    /// better. Non-finite values count as "impossible".
    fn score(&self, object: usize, pose: &Isometry3<f64>) -> f64;
}

/// What [`detect`] found.
#[derive(Debug, Clone, PartialEq)]
pub struct Detection {
    /// Per box (input order), its ranked hypotheses, best first (may be empty).
    pub hypotheses: Vec<Vec<Hypothesis>>,
    /// The joint assignment: per box, the hypothesis it was given (a segment
    /// used at most once), or None when no segment fits it.
    pub assigned: Vec<Option<Hypothesis>>,
}

/// Checks the box sizes: at least one box, every edge finite and > 0.
pub(crate) fn check_sizes(sizes: &[[f64; 3]]) -> Result<(), DetectError> {
    if sizes.is_empty() {
        return Err(DetectError::NoBoxes);
    }
    for (index, s) in sizes.iter().enumerate() {
        if let Some(&edge) = s.iter().find(|e| !(e.is_finite() && **e > 0.0)) {
            return Err(DetectError::BadSize { index, edge });
        }
    }
    Ok(())
}

/// A scored candidate: box, segment, pose.
#[derive(Clone)]
struct Candidate {
    object: usize,
    segment: usize,
    pose: Isometry3<f64>,
    score: f64,
}

/// A finite score or −∞.
fn finite(s: f64) -> f64 {
    if s.is_finite() { s } else { f64::NEG_INFINITY }
}

/// Coordinate search on the score: ±step along each translation axis and
/// about each rotation axis (through the box centre), from 6 mm / 3°,
/// steps halved twice.
fn refine(
    scorer: &dyn Scorer,
    object: usize,
    pose: Isometry3<f64>,
    score: f64,
) -> (Isometry3<f64>, f64) {
    let (mut pose, mut score) = (pose, score);
    let mut ts = 0.006;
    let mut rs = 3f64.to_radians();
    for _ in 0..3 {
        for dof in 0..6 {
            for sign in [1.0, -1.0] {
                let mut v = Vector3::zeros();
                v[dof % 3] = sign;
                let trial = if dof < 3 {
                    Isometry3::from_parts(
                        Translation3::from(pose.translation.vector + v * ts),
                        pose.rotation,
                    )
                } else {
                    Isometry3::from_parts(
                        pose.translation,
                        UnitQuaternion::from_scaled_axis(v * rs) * pose.rotation,
                    )
                };
                let s = finite(scorer.score(object, &trial));
                if s > score {
                    pose = trial;
                    score = s;
                    break;
                }
            }
        }
        ts *= 0.5;
        rs *= 0.5;
    }
    (pose, score)
}

/// Detects the boxes `sizes` (full edge lengths, metres, like
/// `depth_render::Shape::Box`) in `frame`: ranked pose hypotheses per box
/// and a joint assignment of boxes to segments. `scorer`: None = a
/// [`DepthScorer`] of this frame (with the background this detection finds).
///
/// Errors on malformed input (slice lengths, sizes, config); a frame with
/// no readings, or a box too large to fit the view, gives empty results
/// for the boxes concerned.
pub fn detect(
    frame: &Frame<'_>,
    sizes: &[[f64; 3]],
    config: &DetectConfig,
    scorer: Option<&dyn Scorer>,
) -> Result<Detection, DetectError> {
    grid::check_frame(frame)?;
    check_sizes(sizes)?;
    config.validate()?;
    let grid = grid::Grid::new(frame, config.max_pixels);
    let cloud = segment::cloud(&grid, config);
    let faces = |s: &[f64; 3]| {
        let mut e = *s;
        e.sort_by(f64::total_cmp);
        (e[0] * e[1], e[1] * e[2])
    };
    let max_face = sizes.iter().map(|s| faces(s).1).fold(0.0, f64::max);
    let min_face = sizes
        .iter()
        .map(|s| faces(s).0)
        .fold(f64::INFINITY, f64::min);
    let bg = match &grid.background {
        Some(b) => segment::learnt_background(&grid, config, b),
        None => segment::ransac_background(&grid, &cloud, config, max_face),
    };
    let segs = segment::segments(
        &grid,
        &cloud,
        &bg,
        config,
        config.min_segment_fraction * min_face,
    );
    let frames: Vec<Option<axes::SegmentFrame>> = segs
        .par_iter()
        .map(|s| axes::segment_frame(&grid, &cloud, s))
        .collect();

    // A box whose smallest face, at the farthest reading, would still
    // cover more than the whole view cannot be told from the background.
    let far = grid
        .depth
        .iter()
        .filter(|d| d.is_finite())
        .fold(0.0f64, |a, &d| a.max(d as f64));
    let view_w = grid.w as f64 * grid.pixel_size(far.max(1e-9));
    let view_h = grid.h as f64 * grid.pixel_size(far.max(1e-9));
    let fits_view = |s: &[f64; 3]| {
        let mut e = *s;
        e.sort_by(f64::total_cmp);
        !(e[0] > view_w.max(view_h) || (e[0] > view_w.min(view_h) && e[1] > view_w.max(view_h)))
    };

    let mut cands: Vec<Candidate> = Vec::new();
    for (object, size) in sizes.iter().enumerate() {
        if !fits_view(size) {
            continue;
        }
        for (segment, f) in frames.iter().enumerate() {
            let Some(f) = f else { continue };
            let mut poses: Vec<Isometry3<f64>> = Vec::new();
            for pose in axes::candidates(f, *size, config) {
                // Equal edges make some permutations the same pose.
                if poses.iter().any(|p| {
                    let (dt, dr) = symmetric_error(p, &pose, *size);
                    dt < 1e-3 && dr < 1e-2
                }) {
                    continue;
                }
                poses.push(pose);
            }
            for pose in poses {
                cands.push(Candidate {
                    object,
                    segment,
                    pose,
                    score: 0.0,
                });
            }
        }
    }
    let own;
    let scorer: &dyn Scorer = match scorer {
        Some(s) => s,
        None => {
            own = DepthScorer::from_grid(
                grid::Grid::new(frame, config.max_pixels),
                sizes,
                config,
                bg,
            )?;
            &own
        }
    };
    // Each candidate fitted to its segment's points, then scored.
    let seg_pts: Vec<Vec<Vector3<f64>>> = segs
        .iter()
        .map(|s| {
            let stride = s.pixels.len().div_ceil(300).max(1);
            s.pixels
                .iter()
                .step_by(stride)
                .map(|&i| cloud.pts[i])
                .collect()
        })
        .collect();
    cands.par_iter_mut().for_each(|c| {
        let size = sizes[c.object];
        let half = Vector3::new(size[0], size[1], size[2]) * 0.5;
        let z = c.pose.translation.vector.z.max(0.1);
        let huber = (config.depth_noise * z * z).max(0.002);
        let p = fit::fit_box(&seg_pts[c.segment], &half, &c.pose, huber);
        let r = symmetry::canonical(&p.rotation.to_rotation_matrix().into_inner(), size);
        c.pose = Isometry3::from_parts(p.translation, UnitQuaternion::from_matrix(&r));
        c.score = finite(scorer.score(c.object, &c.pose));
    });

    // The best few candidates per (box, segment), refined on the score.
    let mut order: Vec<usize> = (0..cands.len()).collect();
    let by_pair_then_score = |cands: &[Candidate], a: usize, b: usize| {
        let (ca, cb) = (&cands[a], &cands[b]);
        (ca.object, ca.segment)
            .cmp(&(cb.object, cb.segment))
            .then(cb.score.total_cmp(&ca.score))
            .then(a.cmp(&b))
    };
    order.sort_by(|&a, &b| by_pair_then_score(&cands, a, b));
    let mut to_refine: Vec<usize> = Vec::new();
    let mut rank = 0;
    for (n, &i) in order.iter().enumerate() {
        let same = n > 0 && {
            let p = &cands[order[n - 1]];
            (p.object, p.segment) == (cands[i].object, cands[i].segment)
        };
        rank = if same { rank + 1 } else { 0 };
        if rank < config.refine_per_segment && cands[i].score.is_finite() {
            to_refine.push(i);
        }
    }
    let refined: Vec<(usize, Isometry3<f64>, f64)> = to_refine
        .par_iter()
        .map(|&i| {
            let c = &cands[i];
            let (p, s) = refine(scorer, c.object, c.pose, c.score);
            (i, p, s)
        })
        .collect();
    for (i, p, s) in refined {
        let size = sizes[cands[i].object];
        let r = symmetry::canonical(&p.rotation.to_rotation_matrix().into_inner(), size);
        cands[i].pose = Isometry3::from_parts(p.translation, UnitQuaternion::from_matrix(&r));
        cands[i].score = s;
    }
    cands.retain(|c| c.score > config.min_score);
    let mut order: Vec<usize> = (0..cands.len()).collect();
    order.sort_by(|&a, &b| by_pair_then_score(&cands, a, b));
    let best_of_pair: Vec<usize> = order
        .iter()
        .enumerate()
        .filter(|&(n, &i)| {
            n == 0 || {
                let p = &cands[order[n - 1]];
                (p.object, p.segment) != (cands[i].object, cands[i].segment)
            }
        })
        .map(|(_, &i)| i)
        .collect();
    let scale = grid.k as usize * grid.k as usize;
    let hyp = |c: &Candidate| Hypothesis {
        pose: c.pose,
        score: c.score,
        pixels: segs[c.segment].pixels.len() * scale,
    };
    let mut hypotheses: Vec<Vec<Hypothesis>> = vec![Vec::new(); sizes.len()];
    let mut per_box: Vec<Vec<usize>> = vec![Vec::new(); sizes.len()];
    for (i, c) in cands.iter().enumerate() {
        per_box[c.object].push(i);
    }
    for (object, idx) in per_box.iter_mut().enumerate() {
        idx.sort_by(|&a, &b| cands[b].score.total_cmp(&cands[a].score).then(a.cmp(&b)));
        for &i in idx.iter() {
            let c = &cands[i];
            let dup = hypotheses[object].iter().any(|h| {
                let (dt, dr) = symmetric_error(&h.pose, &c.pose, sizes[object]);
                dt < 0.01 && dr < 5f64.to_radians()
            });
            if !dup {
                hypotheses[object].push(hyp(c));
                if hypotheses[object].len() == config.max_hypotheses {
                    break;
                }
            }
        }
    }

    // Joint assignment: rows = boxes, columns = segments + one
    // "unassigned" column per box.
    let nb = sizes.len();
    let ns = segs.len();
    let pair: Vec<Option<usize>> = {
        let mut m = vec![None; nb * ns];
        for &i in &best_of_pair {
            let c = &cands[i];
            m[c.object * ns + c.segment] = Some(i);
        }
        m
    };
    // "Unassigned" is worth min_score, or, when every pair beats that by
    // far (a log-likelihood scorer with min_score = f64::MIN), a little
    // less than the worst pair: the integer scale then stays fine.
    let lowest = best_of_pair
        .iter()
        .map(|&i| cands[i].score)
        .fold(f64::INFINITY, f64::min);
    let unassigned = if lowest.is_finite() {
        config.min_score.max(lowest - (lowest.abs() + 1.0))
    } else {
        config.min_score
    };
    let top = best_of_pair
        .iter()
        .map(|&i| cands[i].score.abs())
        .fold(unassigned.abs(), f64::max)
        .max(1e-12);
    let to_int = |s: f64| (s / top * 1e9).round() as i64;
    let forbidden = -4_000_000_000i64;
    let mut weights = Vec::with_capacity(nb * (ns + nb));
    for b in 0..nb {
        for s in 0..ns {
            weights.push(pair[b * ns + s].map_or(forbidden, |i| to_int(cands[i].score)));
        }
        for _ in 0..nb {
            weights.push(to_int(unassigned));
        }
    }
    let mut assigned = vec![None; nb];
    if let Ok(matrix) = Matrix::from_vec(nb, ns + nb, weights) {
        let (_, cols) = kuhn_munkres(&matrix);
        for (b, &col) in cols.iter().enumerate() {
            if col < ns
                && let Some(i) = pair[b * ns + col]
            {
                assigned[b] = Some(hyp(&cands[i]));
            }
        }
    }
    Ok(Detection {
        hypotheses,
        assigned,
    })
}
