//! `cpf-tracker track` on a sequence with robots: tracks their joints with
//! the articulated model and writes `joints.csv`
//! (`frame,time,robot,joint,value`), `poses.csv` (every link's pose, the
//! object named `robot/link`, columns as for boxes), with ground truth
//! `metrics.csv` (`joint,rmse_deg,ee_rmse_mm`: one row per joint
//! coordinate, one per end effector, then `all`), `summary.csv` (the box
//! columns empty, `joint_rmse_deg` and `ee_rmse_mm` filled) and, with
//! `--overlay`, PNGs with the estimated links drawn. Every file is written
//! atomically; `summary.csv` last.

use anyhow::Context;
use cpf_tracker::csv_io::{self, fixed, opt_fixed};
use cpf_tracker::overlay::{draw_overlay, write_png_atomic};
use sequence::Sequence;
use serde::Serialize;
use tracker::track::{FilterKind, TrackConfig};
use tracker::track_robot::{RobotTrackResult, track_robot_sequence};

use crate::track_cmd::{Args, PoseRow, SummaryRow, flagged, write_csv};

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

/// Runs `track` for the robots of `seq` (no boxes) with `config`.
pub fn run(args: &Args, seq: &Sequence, config: &TrackConfig) -> anyhow::Result<()> {
    crate::track_cmd::prepare_out(
        &args.out,
        &["summary.csv", "poses.csv", "metrics.csv", "joints.csv"],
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
        write_overlays(seq, &result, &args.out)?;
    }
    write_joints(&args.out, seq, &result)?;
    write_link_poses(&args.out, seq, &result)?;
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
        filter: config.filter.name(),
        blocks: match config.filter {
            FilterKind::Pf => "single",
            FilterKind::Cpf => config.blocks.name(),
        },
        evals: config.evals,
        particles: result.particles,
        frames: result.joints.len(),
        trans_rmse_mm: None,
        rot_rmse_deg: None,
        visible_trans_rmse_mm: None,
        visible_rot_rmse_deg: None,
        lost_share: None,
        ms_per_frame: result.ms_per_frame(),
        joint_rmse_deg: result
            .metrics
            .as_ref()
            .map(|m| m.joint_rmse_rad.to_degrees()),
        ee_rmse_mm: result
            .metrics
            .as_ref()
            .and_then(|m| m.ee_rmse_m)
            .map(|v| v * 1e3),
    };
    write_csv(&args.out.join("summary.csv"), [&summary])?;
    if !args.quiet {
        let acc = match (summary.joint_rmse_deg, summary.ee_rmse_mm) {
            (Some(j), Some(e)) => format!("joint RMSE {j:.3}°, end effector {e:.2} mm"),
            (Some(j), None) => format!("joint RMSE {j:.3}°"),
            _ => String::from("no ground truth"),
        };
        println!(
            "tracked {} frames of {} robot(s) ({} joint coordinates) with {} particles, {} blocks ({} likelihood, {}): {acc}, {:.2} ms/frame -> {}",
            result.joints.len(),
            seq.robots().len(),
            result.joints.first().map_or(0, |q| q.len()),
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

/// `poses.csv`: every link of every robot at every frame.
fn write_link_poses(
    out: &std::path::Path,
    seq: &Sequence,
    r: &RobotTrackResult,
) -> anyhow::Result<()> {
    let names: Vec<String> = seq
        .robots()
        .iter()
        .flat_map(|rb| {
            rb.tree()
                .links()
                .iter()
                .map(move |l| format!("{}/{}", rb.name(), l.name))
        })
        .collect();
    let names = &names;
    let rows = r
        .link_poses
        .iter()
        .zip(&r.times)
        .enumerate()
        .flat_map(|(frame, (poses, &time))| {
            names.iter().zip(poses).map(move |(name, p)| {
                let t = p.translation.vector;
                let q = p.rotation.quaternion();
                PoseRow {
                    frame,
                    time,
                    object: name,
                    tx: t.x,
                    ty: t.y,
                    tz: t.z,
                    qx: q.i,
                    qy: q.j,
                    qz: q.k,
                    qw: q.w,
                    confidence: None,
                    lost: None,
                }
            })
        });
    write_csv(&out.join("poses.csv"), rows)
}

/// `overlay/NNNNNN.png`: the observed depth with every estimated link box.
fn write_overlays(
    seq: &Sequence,
    r: &RobotTrackResult,
    out: &std::path::Path,
) -> anyhow::Result<()> {
    let dir = out.join("overlay");
    std::fs::create_dir_all(&dir).with_context(|| format!("{}: cannot create", dir.display()))?;
    let shapes: Vec<_> = seq
        .robots()
        .iter()
        .flat_map(|rb| rb.tree().shapes())
        .collect();
    for (f, poses) in r.box_poses.iter().enumerate() {
        let depth = seq.load_frame(f)?;
        let img = draw_overlay(&depth, seq.camera(), &shapes, poses)?;
        write_png_atomic(&img, &dir.join(format!("{f:06}.png")))?;
    }
    Ok(())
}
