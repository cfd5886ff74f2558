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

use cpf_tracker::csv_io::{self, fixed, opt_fixed};
use sequence::Sequence;
use serde::Serialize;
use tracker::track::TrackConfig;
use tracker::track_robot::{RobotTrackResult, track_robot_sequence};

use crate::track_cmd::{
    Args, PoseRow, SummaryRow, flagged, write_box_metrics, write_csv, write_overlay_frames,
};

/// One row of `joints.csv`.
#[derive(Serialize)]
struct JointRow<'a> {
    frame: usize,
    #[serde(serialize_with = "csv_io::display")]
    time: f64,
    robot: &'a str,
    joint: &'a str,
    #[serde(serialize_with = "fixed::<6, _>")]
    value: f64,
}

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
    let bar = crate::track_cmd::frame_bar(args.quiet, seq.frame_count());
    let result = {
        let bar = bar.clone();
        track_robot_sequence(seq, config, &mut move |done, _| {
            bar.set_position(done as u64)
        })
    }
    .map_err(flagged)?;
    bar.finish_and_clear();

    if args.overlay {
        let mut shapes: Vec<_> = seq.objects().iter().map(|o| o.shape).collect();
        shapes.extend(seq.robots().iter().flat_map(|rb| rb.tree().shapes()));
        write_overlay_frames(seq, &shapes, &result.box_poses, &args.out, args.quiet)?;
    }
    write_joints(&args.out, seq, &result)?;
    write_poses(&args.out, seq, &result)?;
    if let Some(m) = &result.box_metrics {
        write_box_metrics(&args.out.join("box_metrics.csv"), seq, m)?;
    }
    if let Some(m) = &result.metrics {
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
            .metrics
            .as_ref()
            .map(|m| m.joint_rmse_rad.to_degrees()),
        ee_rmse_mm: result
            .metrics
            .as_ref()
            .and_then(|m| m.ee_rmse_m)
            .map(|v| v * 1e3),
        ..SummaryRow::new(
            config,
            result.particles,
            result.joints.len(),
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
        println!(
            "tracked {} frames of {} robot(s) ({} joint coordinates){} with {} particles, {} blocks ({} likelihood, {}): {acc}, {:.2} ms/frame -> {}",
            result.joints.len(),
            seq.robots().len(),
            result.joints.first().map_or(0, |q| q.len()),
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
        );
    }
    Ok(())
}

/// `joints.csv`: every robot's coordinates at every frame.
fn write_joints(out: &std::path::Path, seq: &Sequence, r: &RobotTrackResult) -> anyhow::Result<()> {
    let names: Vec<(&str, &str)> = seq
        .robots()
        .iter()
        .flat_map(|rb| {
            rb.tree()
                .coordinate_names()
                .iter()
                .map(move |c| (rb.name(), c.as_str()))
        })
        .collect();
    let names = &names;
    let rows = r
        .joints
        .iter()
        .zip(&r.times)
        .enumerate()
        .flat_map(|(frame, (q, &time))| {
            names
                .iter()
                .zip(q)
                .map(move |(&(robot, joint), &value)| JointRow {
                    frame,
                    time,
                    robot,
                    joint,
                    value,
                })
        });
    write_csv(&out.join("joints.csv"), rows)
}

/// `poses.csv`: every box, then every link of every robot, at every frame.
fn write_poses(out: &std::path::Path, seq: &Sequence, r: &RobotTrackResult) -> anyhow::Result<()> {
    let boxes: Vec<String> = seq.objects().iter().map(|o| o.name.clone()).collect();
    let links: Vec<String> = seq
        .robots()
        .iter()
        .flat_map(|rb| {
            rb.tree()
                .links()
                .iter()
                .map(move |l| format!("{}/{}", rb.name(), l.name))
        })
        .collect();
    let (boxes, links) = (&boxes, &links);
    let rows = r
        .object_poses
        .iter()
        .zip(&r.link_poses)
        .zip(&r.times)
        .zip(&r.status)
        .enumerate()
        .flat_map(|(frame, (((objects, poses), &time), status))| {
            let detected = status.iter().map(|s| (s.confidence, Some(s.lost as u8)));
            let boxes = boxes.iter().zip(objects).zip(detected);
            let links = links.iter().zip(poses).zip(std::iter::repeat((None, None)));
            boxes
                .chain(links)
                .map(move |((name, p), (confidence, lost))| {
                    PoseRow::new(frame, time, name, p, confidence, lost)
                })
        });
    write_csv(&out.join("poses.csv"), rows)
}
