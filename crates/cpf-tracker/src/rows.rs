//! The rows of the experiments' CSV files (cells, runs and summaries),
//! each defined once, with the number format of every column
//! ([`crate::csv_io`]): the box metrics of a tracking run ([`BoxMetrics`]),
//! shared by the box experiment's cells ([`CellRow`]) and the ablation's
//! summary ([`AblationRow`]); the block-order summary ([`OrderRow`]); the
//! consistency experiment's run files ([`RunPoseRow`]) and summary
//! ([`DeviationRow`]); the linear-Gaussian cells ([`LgStepRow`]) and
//! summaries ([`LgSummaryRow`], [`PBetterRow`]); the arm experiment's cells
//! ([`ArmCellRow`]) and summary ([`ArmSummaryRow`]).
//!
//! A row made of a key and metrics is a [`Row`]: the `csv` crate writes the
//! pair as one line, the key's columns first (the header joins both
//! structs' field names).

use cpf::BlockOrder;
use serde::{Deserialize, Serialize, Serializer};
use tracker::filter_spec::FilterSpec;
use tracker::metrics::TrackingMetrics;

use crate::csv_io::{display, fixed, opt_fixed};

/// Serialises a filter as its [`FilterSpec::name`].
pub fn filter_name<S: Serializer>(f: &FilterSpec, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(f.name())
}

/// Serialises a block order as its [`BlockOrder::name`].
pub fn order_name<S: Serializer>(o: &BlockOrder, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(o.name())
}

/// A row of a key's columns followed by its metrics' columns.
#[derive(Debug, Clone, PartialEq)]
pub struct Row<K, M> {
    /// What the row is about (e.g. box count, filter, run).
    pub key: K,
    /// Its results.
    pub metrics: M,
}

impl<K: Serialize, M: Serialize> Serialize for Row<K, M> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        (&self.key, &self.metrics).serialize(s)
    }
}

/// The box metrics of one tracking run, as every box CSV writes them:
/// fixed decimals (4 for the errors and the share, 3 for the time), so that
/// equal results give equal text; the optional ones empty when there is
/// nothing to measure.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BoxMetrics {
    /// Translation RMSE over every frame and box, millimetres.
    #[serde(serialize_with = "fixed::<4, _>")]
    pub trans_rmse_mm: f64,
    /// Rotation RMSE over every frame and box, degrees (box symmetries
    /// factored out).
    #[serde(serialize_with = "fixed::<4, _>")]
    pub rot_rmse_deg: f64,
    /// Translation RMSE over the box-frames at least 30 % visible
    /// ([`tracker::metrics::VISIBLE_FOR_RMSE`]), mm; empty when none is.
    #[serde(serialize_with = "opt_fixed::<4, _>")]
    pub visible_trans_rmse_mm: Option<f64>,
    /// Rotation RMSE over the same box-frames, degrees.
    #[serde(serialize_with = "opt_fixed::<4, _>")]
    pub visible_rot_rmse_deg: Option<f64>,
    /// Share of the box-frames at least 50 % visible that are off by more
    /// than 30 mm ([`TrackingMetrics::lost`]); empty when none is that
    /// visible.
    #[serde(serialize_with = "opt_fixed::<4, _>")]
    pub lost_share: Option<f64>,
    /// Tracking time per frame, milliseconds (machine-dependent).
    #[serde(serialize_with = "fixed::<3, _>")]
    pub ms_per_frame: f64,
}

impl BoxMetrics {
    /// The columns of `m`, tracked at `ms_per_frame`.
    pub fn of(m: &TrackingMetrics, ms_per_frame: f64) -> BoxMetrics {
        let seen = m.visible.samples > 0;
        BoxMetrics {
            trans_rmse_mm: m.all.trans_rmse_m * 1e3,
            rot_rmse_deg: m.all.rot_rmse_rad.to_degrees(),
            visible_trans_rmse_mm: seen.then_some(m.visible.trans_rmse_m * 1e3),
            visible_rot_rmse_deg: seen.then_some(m.visible.rot_rmse_rad.to_degrees()),
            lost_share: (m.lost.visible > 0).then(|| m.lost.share()),
            ms_per_frame,
        }
    }

    /// Whether every value present is a finite number.
    pub fn is_finite(&self) -> bool {
        [self.trans_rmse_mm, self.rot_rmse_deg, self.ms_per_frame]
            .into_iter()
            .chain(self.visible_trans_rmse_mm)
            .chain(self.visible_rot_rmse_deg)
            .chain(self.lost_share)
            .all(f64::is_finite)
    }
}

/// The key of a box-experiment cell: (boxes, filter, run), with the state
/// dimensions and the filter's sampling blocks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct BoxCell {
    /// Box count.
    pub boxes: usize,
    /// State dimensions, 6·boxes.
    pub dims: usize,
    /// The filter.
    #[serde(serialize_with = "filter_name")]
    pub filter: FilterSpec,
    /// Sampling blocks per frame.
    pub blocks: usize,
    /// Run index (0-based).
    pub run: usize,
}

/// One row of the box experiment's `summary.csv` and the one row of a cell
/// file: `boxes,dims,filter,blocks,run` and the [`BoxMetrics`].
pub type CellRow = Row<BoxCell, BoxMetrics>;

/// The key of an ablation row: the scenario, the variant, the filter and
/// the run.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct VariantRun {
    /// The scenario.
    pub scenario: String,
    /// The variant's name.
    pub variant: String,
    /// The filter.
    pub filter: &'static str,
    /// Run index.
    pub run: usize,
}

/// One row of the ablation's `summary.csv`:
/// `scenario,variant,filter,run` and the [`BoxMetrics`].
pub type AblationRow = Row<VariantRun, BoxMetrics>;

/// One row of the block-order study's `summary.csv`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OrderRow {
    /// The block order.
    #[serde(serialize_with = "order_name")]
    pub order: BlockOrder,
    /// The filter.
    pub filter: &'static str,
    /// The sequence seed.
    pub seed: u64,
    /// Run index on that sequence.
    pub run: usize,
    /// Translation RMSE, mm.
    #[serde(serialize_with = "fixed::<4, _>")]
    pub trans_rmse_mm: f64,
    /// Rotation RMSE, degrees.
    #[serde(serialize_with = "fixed::<4, _>")]
    pub rot_rmse_deg: f64,
    /// Tracking time per frame, ms (machine-dependent).
    #[serde(serialize_with = "fixed::<3, _>")]
    pub ms_per_frame: f64,
}

/// One row of the consistency experiment's `summary.csv`: the deviation of
/// one run. In the file the metrics have 4 decimals, so equal results give
/// equal text.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DeviationRow {
    /// The sequence directory as given.
    pub sequence: String,
    /// The filter.
    #[serde(serialize_with = "filter_name")]
    pub filter: FilterSpec,
    /// Run index (0-based).
    pub run: usize,
    /// Translation RMSE against the reference over every frame and box, mm.
    #[serde(serialize_with = "fixed::<4, _>")]
    pub trans_dev_mm: f64,
    /// Rotation RMSE against the reference over every frame and box,
    /// degrees (box symmetries factored out).
    #[serde(serialize_with = "fixed::<4, _>")]
    pub rot_dev_deg: f64,
}

/// One row of a consistency run file: one object's estimated pose in one
/// frame, every number as Rust prints it (so that it reads back exactly).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunPoseRow {
    /// The frame.
    pub frame: usize,
    /// The object's name.
    pub object: String,
    /// Translation x, metres.
    #[serde(serialize_with = "display")]
    pub tx: f64,
    /// Translation y, metres.
    #[serde(serialize_with = "display")]
    pub ty: f64,
    /// Translation z, metres.
    #[serde(serialize_with = "display")]
    pub tz: f64,
    /// Rotation quaternion, x.
    #[serde(serialize_with = "display")]
    pub qx: f64,
    /// Rotation quaternion, y.
    #[serde(serialize_with = "display")]
    pub qy: f64,
    /// Rotation quaternion, z.
    #[serde(serialize_with = "display")]
    pub qz: f64,
    /// Rotation quaternion, w.
    #[serde(serialize_with = "display")]
    pub qw: f64,
}

/// One row of a linear-Gaussian cell file: one time step of one
/// trajectory, each filter's RMS error as Rust prints an `f64` (the
/// shortest text that reads back to the same number).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LgStepRow {
    /// State dimension.
    pub dim: usize,
    /// Observation correlation.
    #[serde(serialize_with = "display")]
    pub rho: f64,
    /// Run index.
    pub run: usize,
    /// Time step.
    pub step: usize,
    /// The Kalman filter's error.
    #[serde(serialize_with = "display")]
    pub kalman: f64,
    /// The bootstrap PF's error.
    #[serde(serialize_with = "display")]
    pub pf: f64,
    /// The CPF's error with exact partial likelihoods.
    #[serde(serialize_with = "display")]
    pub cpf_exact: f64,
    /// The CPF's error with Dirac partial likelihoods.
    #[serde(serialize_with = "display")]
    pub cpf_approx: f64,
}

/// One row of the linear-Gaussian `summary.csv`:
/// `dim,rho,filter,rmse_mean,rmse_std`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LgSummaryRow {
    /// State dimension.
    pub dim: usize,
    /// Observation correlation.
    #[serde(serialize_with = "display")]
    pub rho: f64,
    /// The filter's name.
    pub filter: &'static str,
    /// Mean RMS error (6 decimals in the file).
    #[serde(serialize_with = "fixed::<6, _>")]
    pub rmse_mean: f64,
    /// Standard deviation of the RMS error (6 decimals in the file).
    #[serde(serialize_with = "fixed::<6, _>")]
    pub rmse_std: f64,
}

/// One row of the linear-Gaussian `p_better.csv`: `dim,rho,exact,approx`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PBetterRow {
    /// State dimension.
    pub dim: usize,
    /// Observation correlation.
    #[serde(serialize_with = "display")]
    pub rho: f64,
    /// P(err_cpf_exact < err_pf) (4 decimals in the file).
    #[serde(serialize_with = "fixed::<4, _>")]
    pub exact: f64,
    /// P(err_cpf_approx < err_pf) (4 decimals in the file).
    #[serde(serialize_with = "fixed::<4, _>")]
    pub approx: f64,
}

/// One row of an arm cell file: the `summary` row (index 0: the joint and
/// end-effector RMSE and the time), then a `joint` row per joint and a
/// `frame` row per frame (index and RMSE, degrees; the other columns empty).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ArmCellRow {
    /// `summary`, `joint` or `frame`.
    pub kind: &'static str,
    /// The joint or frame index (0 for the summary).
    pub index: usize,
    /// The RMSE, degrees.
    #[serde(serialize_with = "fixed::<6, _>")]
    pub joint_rmse_deg: f64,
    /// The end effectors' position RMSE, mm (summary only).
    #[serde(serialize_with = "opt_fixed::<6, _>")]
    pub ee_rmse_mm: Option<f64>,
    /// Tracking time per frame, ms (summary only).
    #[serde(serialize_with = "opt_fixed::<3, _>")]
    pub ms_per_frame: Option<f64>,
}

/// One row of the arm experiment's `summary.csv`: one run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ArmSummaryRow {
    /// The filter.
    #[serde(serialize_with = "filter_name")]
    pub filter: FilterSpec,
    /// What its blocks are (`1`, `joint`, `limb`).
    pub blocks: &'static str,
    /// The run.
    pub run: usize,
    /// RMSE over every joint and frame, degrees.
    #[serde(serialize_with = "fixed::<4, _>")]
    pub joint_rmse_deg: f64,
    /// Palm-centre position RMSE, mm.
    #[serde(serialize_with = "fixed::<4, _>")]
    pub ee_rmse_mm: f64,
    /// Tracker time per frame, ms.
    #[serde(serialize_with = "fixed::<3, _>")]
    pub ms_per_frame: f64,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::csv_io::to_csv;

    #[test]
    fn a_row_writes_its_key_then_its_metrics() {
        let row = CellRow {
            key: BoxCell {
                boxes: 2,
                dims: 12,
                filter: FilterSpec::CpfObject,
                blocks: 2,
                run: 1,
            },
            metrics: BoxMetrics {
                trans_rmse_mm: 1.0,
                rot_rmse_deg: 2.5,
                visible_trans_rmse_mm: None,
                visible_rot_rmse_deg: Some(0.125),
                lost_share: None,
                ms_per_frame: 3.0,
            },
        };
        let text = String::from_utf8(to_csv([&row]).unwrap()).unwrap();
        assert_eq!(
            text,
            "boxes,dims,filter,blocks,run,trans_rmse_mm,rot_rmse_deg,visible_trans_rmse_mm,visible_rot_rmse_deg,lost_share,ms_per_frame\n\
             2,12,cpf-object,2,1,1.0000,2.5000,,0.1250,,3.000\n"
        );
        assert!(row.metrics.is_finite());
        let nan = BoxMetrics {
            visible_rot_rmse_deg: Some(f64::NAN),
            ..row.metrics
        };
        assert!(!nan.is_finite());
    }

    #[test]
    fn arm_rows_leave_the_summary_columns_empty() {
        let rows = [
            ArmCellRow {
                kind: "summary",
                index: 0,
                joint_rmse_deg: 1.5,
                ee_rmse_mm: Some(f64::NAN),
                ms_per_frame: Some(2.0),
            },
            ArmCellRow {
                kind: "joint",
                index: 3,
                joint_rmse_deg: 0.25,
                ee_rmse_mm: None,
                ms_per_frame: None,
            },
        ];
        let text = String::from_utf8(to_csv(rows).unwrap()).unwrap();
        assert_eq!(
            text,
            "kind,index,joint_rmse_deg,ee_rmse_mm,ms_per_frame\nsummary,0,1.500000,NaN,2.000\njoint,3,0.250000,,\n"
        );
    }
}
