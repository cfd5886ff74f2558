//! Tracking error metrics: translation and symmetry-aware rotation errors of
//! boxes, and their root-mean-square over frames and objects.
//!
//! Translation error = |t_est − t_gt| of the box centre. Rotation error = the
//! angle of R_est⁻¹·R_gt·S minimised over the box's symmetry rotations S (the
//! rotations of the object frame that map the box onto itself: 180° about
//! each axis for distinct edges, more when edges are equal).
//!
//! Hidden is not lost: with each box-frame's visible fraction
//! ([`MetricsAccumulator::add_frame_visible`]), the metrics also give the
//! RMSE over the box-frames at least [`VISIBLE_FOR_RMSE`] visible, and the
//! share of the box-frames at least [`VISIBLE_FOR_LOST`] visible whose
//! translation error exceeds [`LOST_DISTANCE`] (boxes that could be seen
//! but were not tracked).

use depth_render::Shape;
use nalgebra::{Isometry3, Rotation3, UnitQuaternion};

/// Least visible fraction of a box-frame counted in the visible-only RMSE.
pub const VISIBLE_FOR_RMSE: f64 = 0.3;

/// Least visible fraction of a box-frame counted in the lost share.
pub const VISIBLE_FOR_LOST: f64 = 0.5;

/// Translation error (metres) beyond which a visible box-frame counts as
/// lost.
pub const LOST_DISTANCE: f64 = 0.03;

/// Two edge lengths closer than this (metres) count as equal for symmetry.
pub const EQUAL_EDGE_TOLERANCE: f64 = 1e-9;

/// The proper rotations (object frame) that map `shape` onto itself,
/// identity first: 4 for distinct edges, 8 with two equal edges, 24 for a
/// cube. They are the signed permutation matrices of determinant +1 that
/// preserve the edge lengths.
pub fn symmetry_rotations(shape: &Shape) -> Vec<UnitQuaternion<f64>> {
    let Shape::Box { size } = shape;
    depth_render::scene::box_symmetries(*size, |a, b| (a - b).abs() <= EQUAL_EDGE_TOLERANCE)
        .into_iter()
        .map(|m| UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m)))
        .collect()
}

/// |t_est − t_gt| in metres.
pub fn translation_error(est: &Isometry3<f64>, gt: &Isometry3<f64>) -> f64 {
    (est.translation.vector - gt.translation.vector).norm()
}

/// The rotation error in radians: the smallest angle of R_est⁻¹·R_gt·S over
/// `symmetries` (from [`symmetry_rotations`]; pass just the identity for
/// no symmetry).
pub fn rotation_error(
    est: &UnitQuaternion<f64>,
    gt: &UnitQuaternion<f64>,
    symmetries: &[UnitQuaternion<f64>],
) -> f64 {
    let rel = est.inverse() * gt;
    symmetries
        .iter()
        .map(|s| (rel * s).angle())
        .fold(f64::INFINITY, f64::min)
}

/// RMSE of one object (or of all objects pooled).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ErrorSummary {
    /// Root-mean-square translation error, metres.
    pub trans_rmse_m: f64,
    /// Root-mean-square rotation error, radians.
    pub rot_rmse_rad: f64,
    /// Number of (frame, object) samples pooled.
    pub samples: usize,
}

/// Per-object RMSE and the pooled `all` row.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackingMetrics {
    /// One summary per object, in object order.
    pub per_object: Vec<ErrorSummary>,
    /// Pooled over every frame and object.
    pub all: ErrorSummary,
    /// Per object, over its box-frames at least [`VISIBLE_FOR_RMSE`]
    /// visible (`samples` 0 and NaN errors without visibility).
    pub per_object_visible: Vec<ErrorSummary>,
    /// Pooled over the box-frames at least [`VISIBLE_FOR_RMSE`] visible.
    pub visible: ErrorSummary,
    /// Per object, the lost share (see [`TrackingMetrics::lost`]).
    pub per_object_lost: Vec<LostShare>,
    /// Of the box-frames at least [`VISIBLE_FOR_LOST`] visible, those off
    /// by more than [`LOST_DISTANCE`].
    pub lost: LostShare,
}

/// How many well-visible box-frames were off by more than
/// [`LOST_DISTANCE`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LostShare {
    /// Box-frames at least [`VISIBLE_FOR_LOST`] visible.
    pub visible: usize,
    /// Of those, off by more than [`LOST_DISTANCE`].
    pub off: usize,
}

impl LostShare {
    /// `off / visible` (NaN when nothing was visible enough).
    pub fn share(&self) -> f64 {
        self.off as f64 / self.visible as f64
    }
}

/// Accumulates squared errors per object over frames.
#[derive(Debug, Clone)]
pub struct MetricsAccumulator {
    symmetries: Vec<Vec<UnitQuaternion<f64>>>,
    sum_t2: Vec<f64>,
    sum_r2: Vec<f64>,
    count: Vec<usize>,
    vis_t2: Vec<f64>,
    vis_r2: Vec<f64>,
    vis_count: Vec<usize>,
    lost: Vec<LostShare>,
}

impl MetricsAccumulator {
    /// An empty accumulator for these shapes (object order).
    pub fn new(shapes: &[Shape]) -> Self {
        let n = shapes.len();
        MetricsAccumulator {
            symmetries: shapes.iter().map(symmetry_rotations).collect(),
            sum_t2: vec![0.0; n],
            sum_r2: vec![0.0; n],
            count: vec![0; n],
            vis_t2: vec![0.0; n],
            vis_r2: vec![0.0; n],
            vis_count: vec![0; n],
            lost: vec![LostShare::default(); n],
        }
    }

    /// Adds one frame: estimates and ground truth, one pose per object.
    ///
    /// # Panics
    /// If the slices do not have one pose per object.
    pub fn add_frame(&mut self, est: &[Isometry3<f64>], gt: &[Isometry3<f64>]) {
        self.add(est, gt, None);
    }

    /// Adds one frame with each object's visible fraction in it (from
    /// [`depth_render::visibility::VisibilityCheck`]), for the visible-only
    /// metrics.
    ///
    /// # Panics
    /// If the slices do not have one entry per object.
    pub fn add_frame_visible(
        &mut self,
        est: &[Isometry3<f64>],
        gt: &[Isometry3<f64>],
        visible: &[f64],
    ) {
        assert_eq!(visible.len(), self.count.len(), "one fraction per object");
        self.add(est, gt, Some(visible));
    }

    fn add(&mut self, est: &[Isometry3<f64>], gt: &[Isometry3<f64>], visible: Option<&[f64]>) {
        assert_eq!(est.len(), self.count.len(), "one estimate per object");
        assert_eq!(
            gt.len(),
            self.count.len(),
            "one ground-truth pose per object"
        );
        for (i, (e, g)) in est.iter().zip(gt).enumerate() {
            let te = translation_error(e, g);
            let re = rotation_error(&e.rotation, &g.rotation, &self.symmetries[i]);
            self.sum_t2[i] += te * te;
            self.sum_r2[i] += re * re;
            self.count[i] += 1;
            let Some(v) = visible.map(|v| v[i]) else {
                continue;
            };
            if v >= VISIBLE_FOR_RMSE {
                self.vis_t2[i] += te * te;
                self.vis_r2[i] += re * re;
                self.vis_count[i] += 1;
            }
            if v >= VISIBLE_FOR_LOST {
                self.lost[i].visible += 1;
                self.lost[i].off += usize::from(te > LOST_DISTANCE);
            }
        }
    }

    /// The RMSE per object and pooled (NaN where there were no samples).
    pub fn finish(&self) -> TrackingMetrics {
        let summary = |t2: f64, r2: f64, n: usize| ErrorSummary {
            trans_rmse_m: (t2 / n as f64).sqrt(),
            rot_rmse_rad: (r2 / n as f64).sqrt(),
            samples: n,
        };
        let per_object = (0..self.count.len())
            .map(|i| summary(self.sum_t2[i], self.sum_r2[i], self.count[i]))
            .collect();
        let all = summary(
            self.sum_t2.iter().sum(),
            self.sum_r2.iter().sum(),
            self.count.iter().sum(),
        );
        let per_object_visible = (0..self.count.len())
            .map(|i| summary(self.vis_t2[i], self.vis_r2[i], self.vis_count[i]))
            .collect();
        let visible = summary(
            self.vis_t2.iter().sum(),
            self.vis_r2.iter().sum(),
            self.vis_count.iter().sum(),
        );
        let lost = LostShare {
            visible: self.lost.iter().map(|l| l.visible).sum(),
            off: self.lost.iter().map(|l| l.off).sum(),
        };
        TrackingMetrics {
            per_object,
            all,
            per_object_visible,
            visible,
            per_object_lost: self.lost.clone(),
            lost,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, Vector3};
    use std::f64::consts::PI;

    fn boxed(a: f64, b: f64, c: f64) -> Shape {
        Shape::Box { size: [a, b, c] }
    }

    #[test]
    fn symmetry_group_sizes() {
        assert_eq!(symmetry_rotations(&boxed(0.1, 0.2, 0.3)).len(), 4);
        assert_eq!(symmetry_rotations(&boxed(0.1, 0.2, 0.1)).len(), 8);
        assert_eq!(symmetry_rotations(&boxed(0.2, 0.2, 0.2)).len(), 24);
    }

    #[test]
    fn symmetries_map_the_box_onto_itself() {
        for shape in [
            boxed(0.1, 0.2, 0.3),
            boxed(0.1, 0.1, 0.3),
            boxed(0.2, 0.2, 0.2),
        ] {
            let Shape::Box { size } = shape;
            let h = Vector3::from(size) * 0.5;
            for s in symmetry_rotations(&shape) {
                let r = s.to_rotation_matrix();
                let img = r.matrix().abs() * h;
                assert!((img - h).norm() < 1e-12, "{shape:?} {s:?}");
            }
        }
    }

    #[test]
    fn rotation_error_ignores_box_symmetry_but_not_other_turns() {
        let shape = boxed(0.1, 0.2, 0.3);
        let sym = symmetry_rotations(&shape);
        let gt = UnitQuaternion::from_scaled_axis(Vector3::new(0.3, -0.2, 0.9));
        let flipped = gt * UnitQuaternion::from_scaled_axis(Vector3::y() * PI);
        assert!(rotation_error(&flipped, &gt, &sym) < 1e-9);
        // Without symmetry it is 180°.
        let e = rotation_error(&flipped, &gt, &[UnitQuaternion::identity()]);
        assert!((e - PI).abs() < 1e-9);
        // A 90° turn about z is not a symmetry of a box with distinct edges.
        let quarter = gt * UnitQuaternion::from_scaled_axis(Vector3::z() * PI / 2.0);
        assert!((rotation_error(&quarter, &gt, &sym) - PI / 2.0).abs() < 1e-9);
        // ... but is for a box with equal x and y edges.
        let sq = symmetry_rotations(&boxed(0.2, 0.2, 0.3));
        assert!(rotation_error(&quarter, &gt, &sq) < 1e-9);
        // A small error stays what it is.
        let small = gt * UnitQuaternion::from_scaled_axis(Vector3::x() * 0.05);
        assert!((rotation_error(&small, &gt, &sym) - 0.05).abs() < 1e-12);
    }

    #[test]
    fn rmse_over_frames_and_objects() {
        let shapes = [boxed(0.1, 0.2, 0.3), boxed(0.1, 0.2, 0.3)];
        let mut acc = MetricsAccumulator::new(&shapes);
        let at = |x: f64| {
            Isometry3::from_parts(Translation3::new(x, 0.0, 1.0), UnitQuaternion::identity())
        };
        acc.add_frame(&[at(0.003), at(0.0)], &[at(0.0), at(0.0)]);
        acc.add_frame(&[at(0.004), at(0.0)], &[at(0.0), at(0.0)]);
        let m = acc.finish();
        assert!((m.per_object[0].trans_rmse_m - (12.5e-6f64).sqrt()).abs() < 1e-12);
        assert_eq!(m.per_object[1].trans_rmse_m, 0.0);
        assert!((m.all.trans_rmse_m - (25e-6f64 / 4.0).sqrt()).abs() < 1e-12);
        assert_eq!(m.all.samples, 4);
        // Without visibility there are no visible-only samples.
        assert_eq!(m.visible.samples, 0);
        assert_eq!(m.lost, LostShare::default());
    }

    #[test]
    fn hidden_box_frames_are_left_out_and_lost_ones_counted() {
        let shapes = [boxed(0.1, 0.2, 0.3), boxed(0.1, 0.2, 0.3)];
        let mut acc = MetricsAccumulator::new(&shapes);
        let at = |x: f64| {
            Isometry3::from_parts(Translation3::new(x, 0.0, 1.0), UnitQuaternion::identity())
        };
        let gt = [at(0.0), at(0.0)];
        // Box 0: 10 cm off while hidden (10 % visible), then 1 cm off at
        // 40 % and 4 cm off at 90 %. Box 1 exact and fully visible.
        acc.add_frame_visible(&[at(0.1), at(0.0)], &gt, &[0.1, 1.0]);
        acc.add_frame_visible(&[at(0.01), at(0.0)], &gt, &[0.4, 1.0]);
        acc.add_frame_visible(&[at(0.04), at(0.0)], &gt, &[0.9, 1.0]);
        let m = acc.finish();
        assert_eq!(m.all.samples, 6);
        assert_eq!(m.per_object_visible[0].samples, 2);
        let want = ((0.01f64.powi(2) + 0.04f64.powi(2)) / 2.0).sqrt();
        assert!((m.per_object_visible[0].trans_rmse_m - want).abs() < 1e-12);
        assert_eq!(m.visible.samples, 5);
        // At ≥ 50 %: box 0 once (off by 4 cm > 3 cm), box 1 three times.
        assert_eq!(m.per_object_lost[0], LostShare { visible: 1, off: 1 });
        assert_eq!(m.lost, LostShare { visible: 4, off: 1 });
        assert!((m.lost.share() - 0.25).abs() < 1e-12);
    }
}
