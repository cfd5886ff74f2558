//! `cpf-tracker track` on a sequence with robots (and possibly free boxes
//! beside them): tracks the robots' joints and the boxes' poses with one
//! model and writes `joints.csv` (`frame,time,robot,joint,value`),
//! `poses.csv` (each frame's boxes as for box sequences, with their
//! `confidence,lost` from lost-box detection, then every link, the object
//! named `robot/link`, with those two empty), with
//! ground truth `metrics.csv` (`joint,rmse_deg,ee_rmse_mm`: one row per
//! joint coordinate, one per end effector, then `all`) and, when there are
//! boxes, `box_metrics.csv` (the box sequences' `metrics.csv` columns),
//! `summary.csv` (`joint_rmse_deg`, `ee_rmse_mm` and, with boxes, the box
//! columns filled) and, with `--overlay`, PNGs with the estimated boxes and
//! links drawn. Every file is written atomically; `summary.csv` last.

use cpf_tracker::csv_io::opt_fixed;
use sequence::Sequence;
use serde::Serialize;
use tracker::track::TrackConfig;

use crate::track_cmd::{Args, SummaryRow, track_streaming, write_box_metrics, write_csv};

/// One row of `metrics.csv` for robots: a joint coordinate's RMSE (degrees;
/// linear coordinates in `ee_rmse_mm`'s unit, millimetres, in that column),
/// an end effector's position RMSE, or `all` (both pooled).
#[derive(Serialize)]
struct JointMetricsRow<'a> {
    joint: &'a str,
    #[serde(serialize_with = "opt_fixed::<4, _>")]
    rmse_deg: Option<f64>,
    #[serde(serialize_with = "opt_fixed::<4, _>")]
    ee_rmse_mm: Option<f64>,
}

/// Runs `track` for the robots and boxes of `seq` with `config`.
pub fn run(args: &Args, seq: &Sequence, config: &TrackConfig) -> anyhow::Result<()> {
    crate::track_cmd::prepare_out(
        &args.out,
        &[
            "summary.csv",
            "poses.csv",
            "metrics.csv",
            "box_metrics.csv",
            "joints.csv",
        ],
    )?;
    let result = track_streaming(args, seq, config)?;
    if let Some(m) = &result.box_metrics {
        write_box_metrics(&args.out.join("box_metrics.csv"), seq, m)?;
    }
    if let Some(m) = &result.joint_metrics {
        let joints = m.joints.iter().map(|j| JointMetricsRow {
            joint: &j.name,
            rmse_deg: j.angular.then(|| j.rmse.to_degrees()),
            ee_rmse_mm: (!j.angular).then_some(j.rmse * 1e3),
        });
        let ees = m.end_effectors.iter().map(|e| JointMetricsRow {
            joint: &e.name,
            rmse_deg: None,
            ee_rmse_mm: Some(e.rmse * 1e3),
        });
        let all = JointMetricsRow {
            joint: "all",
            rmse_deg: Some(m.joint_rmse_rad.to_degrees()),
            ee_rmse_mm: m.ee_rmse_m.map(|v| v * 1e3),
        };
        write_csv(
            &args.out.join("metrics.csv"),
            joints.chain(ees).chain([all]),
        )?;
    }
    let summary = SummaryRow {
        joint_rmse_deg: result
            .joint_metrics
            .as_ref()
            .map(|m| m.joint_rmse_rad.to_degrees()),
        ee_rmse_mm: result
            .joint_metrics
            .as_ref()
            .and_then(|m| m.ee_rmse_m)
            .map(|v| v * 1e3),
        ..SummaryRow::new(
            config,
            result.particles,
            result.frames,
            result.ms_per_frame(),
            result.box_metrics.as_ref(),
        )
    };
    write_csv(&args.out.join("summary.csv"), [&summary])?;
    if !args.quiet {
        let mut acc = match (summary.joint_rmse_deg, summary.ee_rmse_mm) {
            (Some(j), Some(e)) => format!("joint RMSE {j:.3}°, end effector {e:.2} mm"),
            (Some(j), None) => format!("joint RMSE {j:.3}°"),
            _ => String::from("no ground truth"),
        };
        let boxes = seq.objects().len();
        if boxes > 0 {
            acc += &format!(
                "; {boxes} boxes: {}",
                summary
                    .box_accuracy()
                    .unwrap_or_else(|| String::from("no ground truth"))
            );
        }
        let coordinates: usize = seq.robots().iter().map(|r| r.initial_joints().len()).sum();
        crate::say(format_args!(
            "tracked {} frames of {} robot(s) ({} joint coordinates){} with {} particles, {} blocks ({} likelihood, {}): {acc}, {:.2} ms/frame -> {}",
            result.frames,
            seq.robots().len(),
            coordinates,
            if boxes > 0 {
                format!(" and {boxes} boxes")
            } else {
                String::new()
            },
            result.particles,
            result.blocks,
            config.scoring.likelihood_name(),
            result.renderer,
            result.ms_per_frame(),
            args.out.display()
        ))?;
    }
    Ok(())
}
