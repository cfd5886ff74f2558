//! What `cpf-tracker track` writes: `poses.csv`, `joints.csv` and the
//! overlays streamed as frames are tracked ([`track_streaming`]: rows go to
//! temporary files renamed when the run succeeded, so memory stays flat
//! however long the sequence), then `metrics.csv` (and `box_metrics.csv`
//! for scenes with robots) and `summary.csv` last, each written atomically
//! (`depth_render::atomic`) through serde rows and the `csv` crate. Robot
//! scenes: `joints.csv` (`frame,time,robot,joint,value`), `poses.csv` with
//! the links (`robot/link`, `confidence,lost` empty), `metrics.csv`
//! (`joint,rmse_deg,ee_rmse_mm`: one row per joint coordinate, one per end
//! effector, then `all`) and `box_metrics.csv` when there are boxes.

use std::path::Path;

use anyhow::Context;
use cpf_tracker::csv_io::{self, CsvStream, fixed, opt_fixed};
use cpf_tracker::overlay::{draw_overlay, write_png_atomic};
use indicatif::{ProgressBar, ProgressStyle};
use sequence::{GroundTruthFile, Sequence};
use serde::Serialize;
use tracker::metrics::TrackingMetrics;
use tracker::stream::{Estimate, GroundTruth, RunSummary, TrackScene};
use tracker::track::{FilterKind, TrackConfig, TrackError};

/// Where and how `track` writes (its `--out`, `--overlay` and `--quiet`).
#[derive(Debug, Clone, Copy)]
pub struct OutputFlags<'a> {
    /// The output directory.
    pub out: &'a Path,
    /// Whether to write the overlay PNGs.
    pub overlay: bool,
    /// No progress bar and no summary line.
    pub quiet: bool,
    /// `--bag-out`: also write the estimates as a ROS 2 MCAP, with each
    /// frame's stamp (ns) and the camera frame of the input.
    pub bag_out: Option<(&'a Path, &'a [i64], &'a str)>,
    /// The sequence's ground truth when it is left in its file (read one
    /// frame at a time); `None`: the sequence's own, if any.
    pub truth: Option<&'a GroundTruthFile>,
}

/// `track` for the boxes of `seq` with `config`: tracks them
/// ([`track_streaming`]) and writes `metrics.csv` and `summary.csv`.
pub fn track_boxes(
    flags: &OutputFlags<'_>,
    seq: &Sequence,
    config: &TrackConfig,
) -> anyhow::Result<()> {
    // Check the settings before creating anything.
    tracker::track::blocks_and_particles(config, seq.objects().len()).map_err(flagged)?;
    prepare_out(flags.out, &["summary.csv", "poses.csv", "metrics.csv"])?;
    let run = track_streaming(flags, seq, config)?;
    if let Some(m) = &run.box_metrics {
        write_box_metrics(&flags.out.join("metrics.csv"), seq, m)?;
    }
    let summary = SummaryRow::new(
        config,
        run.particles,
        run.frames,
        run.ms_per_frame(),
        run.box_metrics.as_ref(),
    );
    write_csv(&flags.out.join("summary.csv"), [&summary])?;
    if !flags.quiet {
        let acc = summary
            .box_accuracy()
            .unwrap_or_else(|| String::from("no ground truth"));
        let likelihood = config.scoring.likelihood_name();
        crate::console::say(format_args!(
            "tracked {} frames of {} boxes with {} particles ({likelihood} likelihood, {}): {acc}, {:.2} ms/frame -> {}",
            run.frames,
            seq.objects().len(),
            run.particles,
            run.renderer,
            run.ms_per_frame(),
            flags.out.display()
        ))?;
    }
    Ok(())
}

/// Tracks the boxes and robots of `seq` with `config` ([`tracker::stream::track`]),
/// writing as each frame is tracked: `poses.csv` (every box with its
/// `confidence,lost`, then every robot link, `robot/link`, with those two
/// empty), for robots `joints.csv`, and with `--overlay` the overlay PNGs.
/// The CSVs go to temporary files renamed when the whole run has
/// succeeded; nothing per frame is kept in memory.
pub fn track_streaming(
    flags: &OutputFlags<'_>,
    seq: &Sequence,
    config: &TrackConfig,
) -> anyhow::Result<RunSummary> {
    let scene = TrackScene::from_sequence(seq);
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
    let coordinates: Vec<(&str, &str)> = seq
        .robots()
        .iter()
        .flat_map(|rb| {
            rb.tree()
                .coordinate_names()
                .iter()
                .map(move |c| (rb.name(), c.as_str()))
        })
        .collect();
    let stream = |name: &str| {
        let path = flags.out.join(name);
        CsvStream::create(&path)
            .map(|s| (s, path.clone()))
            .with_context(|| format!("{}: cannot write", path.display()))
    };
    let mut poses = stream("poses.csv")?;
    let mut joints = match seq.robots().is_empty() {
        true => None,
        false => Some(stream("joints.csv")?),
    };
    let overlay = match flags.overlay {
        false => None,
        true => {
            let dir = flags.out.join("overlay");
            std::fs::create_dir_all(&dir)
                .with_context(|| format!("{}: cannot create", dir.display()))?;
            let mut shapes: Vec<_> = scene.box_shapes.clone();
            shapes.extend(seq.robots().iter().flat_map(|rb| rb.tree().shapes()));
            Some((dir, shapes))
        }
    };
    let output = |path: &Path, e: Box<dyn std::error::Error + Send + Sync>| TrackError::Output {
        what: format!("{}: cannot write", path.display()),
        source: e,
    };
    let mut bag_out = match flags.bag_out {
        Some((path, stamps, frame_id)) => Some(crate::import_cmd::BagOut::create(
            path,
            seq,
            &scene,
            stamps.to_vec(),
            frame_id,
        )?),
        None => None,
    };
    let mut on_frame = |est: &Estimate, depth: &[f32]| -> Result<(), TrackError> {
        let (f, time) = (est.frame, est.time);
        if let Some(b) = bag_out.as_mut() {
            b.frame(est, depth)?;
        }
        if f == 0 {
            let missing: Vec<&str> = scene
                .box_names
                .iter()
                .zip(&est.placed)
                .filter(|(_, p)| !**p)
                .map(|(n, _)| n.as_str())
                .collect();
            if !missing.is_empty() {
                crate::console::note(format_args!(
                    "not found in the first frame, searched for in the next ones: {}",
                    missing.join(", ")
                ));
            }
        }
        let boxes = scene.box_names.iter().zip(&est.boxes).zip(&est.status);
        for (j, ((name, p), st)) in boxes.enumerate() {
            let placed = est.placed.get(j).copied().unwrap_or(true);
            let p = placed.then_some(p);
            let row = PoseRow::maybe(f, time, name, p, st.confidence, Some(st.lost as u8));
            poses.0.write(row).map_err(|e| output(&poses.1, e.into()))?;
        }
        for (name, p) in links.iter().zip(&est.links) {
            let row = PoseRow::new(f, time, name, p, None, None);
            poses.0.write(row).map_err(|e| output(&poses.1, e.into()))?;
        }
        if let Some((w, path)) = joints.as_mut() {
            for (&(robot, joint), &value) in coordinates.iter().zip(&est.joints) {
                let row = JointRow {
                    frame: f,
                    time,
                    robot,
                    joint,
                    value,
                };
                w.write(row).map_err(|e| output(path, e.into()))?;
            }
        }
        if let Some((dir, shapes)) = &overlay {
            let path = dir.join(format!("{f:06}.png"));
            draw_overlay(depth, seq.camera(), shapes, &est.shape_poses)
                .and_then(|img| write_png_atomic(&img, &path))
                .map_err(|e| output(&path, e.into()))?;
        }
        Ok(())
    };
    let bar = frame_bar(flags.quiet, seq.frame_count());
    let run = {
        let bar = bar.clone();
        let mut progress = move |done, _| bar.set_position(done as u64);
        match flags.truth {
            Some(file) => tracker::stream::track_rows(
                seq,
                &scene,
                &mut file.rows()?,
                config,
                &mut on_frame,
                &mut progress,
            ),
            None => tracker::stream::track(
                seq,
                &scene,
                &GroundTruth::from_sequence(seq),
                config,
                &mut on_frame,
                &mut progress,
            ),
        }
    }
    .map_err(flagged)?;
    bar.finish_and_clear();
    for (w, path) in [Some(poses), joints].into_iter().flatten() {
        w.finish()
            .with_context(|| format!("{}: cannot write", path.display()))?;
    }
    if let Some(b) = bag_out {
        b.finish()?;
    }
    Ok(run)
}

/// Names the flag in errors about one (`evals: …` becomes `--evals: …`);
/// every other error is passed on with its causes.
pub fn flagged(e: TrackError) -> anyhow::Error {
    if e.flag().is_some() {
        anyhow::anyhow!("--{e}")
    } else {
        e.into()
    }
}

/// Writes `rows` as CSV to `path` atomically (`csv_io::write_csv`).
pub fn write_csv<R: Serialize>(
    path: &Path,
    rows: impl IntoIterator<Item = R>,
) -> anyhow::Result<()> {
    csv_io::write_csv(path, rows).with_context(|| format!("{}: cannot write", path.display()))
}

/// Creates the output directory and removes the files a run writes, so
/// that a previous run's finished marker cannot survive a failed rerun.
pub fn prepare_out(out: &Path, names: &[&str]) -> anyhow::Result<()> {
    std::fs::create_dir_all(out)
        .with_context(|| format!("{}: cannot create the output directory", out.display()))?;
    for name in names {
        let p = out.join(name);
        if p.exists() {
            std::fs::remove_file(&p).with_context(|| format!("{}: cannot replace", p.display()))?;
        }
    }
    Ok(())
}

/// The tracking progress bar over `frames` frames (hidden when `quiet`).
pub fn frame_bar(quiet: bool, frames: usize) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let b = ProgressBar::new(frames as u64);
    b.set_style(
        ProgressStyle::with_template("tracking {bar:40} {pos}/{len} frames {elapsed} (eta {eta})")
            .expect("valid template"),
    );
    b
}

/// One row of `poses.csv`: the estimated pose of one object (or robot
/// link) at one frame.
#[derive(Serialize)]
pub struct PoseRow<'a> {
    pub frame: usize,
    #[serde(serialize_with = "csv_io::display")]
    pub time: f64,
    pub object: &'a str,
    // The pose: empty for a box not placed yet (started without its pose
    // and not detected so far).
    #[serde(serialize_with = "opt_fixed::<6, _>")]
    pub tx: Option<f64>,
    #[serde(serialize_with = "opt_fixed::<6, _>")]
    pub ty: Option<f64>,
    #[serde(serialize_with = "opt_fixed::<6, _>")]
    pub tz: Option<f64>,
    #[serde(serialize_with = "opt_fixed::<7, _>")]
    pub qx: Option<f64>,
    #[serde(serialize_with = "opt_fixed::<7, _>")]
    pub qy: Option<f64>,
    #[serde(serialize_with = "opt_fixed::<7, _>")]
    pub qz: Option<f64>,
    #[serde(serialize_with = "opt_fixed::<7, _>")]
    pub qw: Option<f64>,
    /// Agreeing over agreeing plus seen-through pixels of the estimate
    /// (`tracker::recovery`); empty when too few were unoccluded, and for
    /// robot links (no detection for robots yet).
    #[serde(serialize_with = "opt_fixed::<4, _>")]
    pub confidence: Option<f64>,
    /// 1 while the box is declared lost, else 0; empty for robot links
    /// (lost-track detection is for boxes only).
    pub lost: Option<u8>,
}

impl<'a> PoseRow<'a> {
    /// The row of `object` at pose `p` in `frame` (at `time`).
    pub fn new(
        frame: usize,
        time: f64,
        object: &'a str,
        p: &nalgebra::Isometry3<f64>,
        confidence: Option<f64>,
        lost: Option<u8>,
    ) -> Self {
        Self::maybe(frame, time, object, Some(p), confidence, lost)
    }

    /// As [`PoseRow::new`], the pose fields empty without a pose.
    pub fn maybe(
        frame: usize,
        time: f64,
        object: &'a str,
        p: Option<&nalgebra::Isometry3<f64>>,
        confidence: Option<f64>,
        lost: Option<u8>,
    ) -> Self {
        let t = p.map(|p| p.translation.vector);
        let q = p.map(|p| *p.rotation.quaternion());
        PoseRow {
            frame,
            time,
            object,
            tx: t.map(|t| t.x),
            ty: t.map(|t| t.y),
            tz: t.map(|t| t.z),
            qx: q.map(|q| q.i),
            qy: q.map(|q| q.j),
            qz: q.map(|q| q.k),
            qw: q.map(|q| q.w),
            confidence,
            lost,
        }
    }
}

/// One row of `metrics.csv`: one object's RMSE, or `all` objects'; then
/// the RMSE over its box-frames at least 30 % visible, how many those are,
/// and the share of its ≥ 50 %-visible box-frames off by more than 30 mm
/// (empty where there are none).
#[derive(Serialize)]
struct MetricsRow<'a> {
    object: &'a str,
    #[serde(serialize_with = "fixed::<4, _>")]
    trans_rmse_mm: f64,
    #[serde(serialize_with = "fixed::<4, _>")]
    rot_rmse_deg: f64,
    #[serde(serialize_with = "opt_fixed::<4, _>")]
    visible_trans_rmse_mm: Option<f64>,
    #[serde(serialize_with = "opt_fixed::<4, _>")]
    visible_rot_rmse_deg: Option<f64>,
    visible_frames: usize,
    #[serde(serialize_with = "opt_fixed::<4, _>")]
    lost_share: Option<f64>,
}

impl<'a> MetricsRow<'a> {
    fn new(
        object: &'a str,
        s: &tracker::metrics::ErrorSummary,
        visible: &tracker::metrics::ErrorSummary,
        lost: &tracker::metrics::LostShare,
    ) -> Self {
        let seen = visible.samples > 0;
        MetricsRow {
            object,
            trans_rmse_mm: s.trans_rmse_m * 1e3,
            rot_rmse_deg: s.rot_rmse_rad.to_degrees(),
            visible_trans_rmse_mm: seen.then_some(visible.trans_rmse_m * 1e3),
            visible_rot_rmse_deg: seen.then_some(visible.rot_rmse_rad.to_degrees()),
            visible_frames: visible.samples,
            lost_share: (lost.visible > 0).then(|| lost.share()),
        }
    }
}

/// The one row of `summary.csv`; the RMSE fields are empty without ground
/// truth, the box fields for robots and the joint fields for boxes.
#[derive(Serialize)]
pub struct SummaryRow {
    pub filter: &'static str,
    pub blocks: &'static str,
    pub evals: usize,
    pub particles: usize,
    pub frames: usize,
    #[serde(serialize_with = "opt_fixed::<4, _>")]
    pub trans_rmse_mm: Option<f64>,
    #[serde(serialize_with = "opt_fixed::<4, _>")]
    pub rot_rmse_deg: Option<f64>,
    #[serde(serialize_with = "opt_fixed::<4, _>")]
    pub visible_trans_rmse_mm: Option<f64>,
    #[serde(serialize_with = "opt_fixed::<4, _>")]
    pub visible_rot_rmse_deg: Option<f64>,
    #[serde(serialize_with = "opt_fixed::<4, _>")]
    pub lost_share: Option<f64>,
    #[serde(serialize_with = "fixed::<3, _>")]
    pub ms_per_frame: f64,
    /// Robots: RMSE over every rotational joint coordinate and frame.
    #[serde(serialize_with = "opt_fixed::<4, _>")]
    pub joint_rmse_deg: Option<f64>,
    /// Robots: position RMSE of the end effectors (palm centres).
    #[serde(serialize_with = "opt_fixed::<4, _>")]
    pub ee_rmse_mm: Option<f64>,
}

impl SummaryRow {
    /// The row of a run of `config` with `particles` particles over `frames`
    /// frames at `ms_per_frame`, the box columns from `boxes` (empty
    /// without) and the joint columns empty.
    pub fn new(
        config: &TrackConfig,
        particles: usize,
        frames: usize,
        ms_per_frame: f64,
        boxes: Option<&TrackingMetrics>,
    ) -> Self {
        let visible = boxes.map(|m| m.visible).filter(|v| v.samples > 0);
        SummaryRow {
            filter: config.filter.name(),
            blocks: match config.filter {
                FilterKind::Pf => "single",
                FilterKind::Cpf => config.blocks.name(),
            },
            evals: config.evals,
            particles,
            frames,
            trans_rmse_mm: boxes.map(|m| m.all.trans_rmse_m * 1e3),
            rot_rmse_deg: boxes.map(|m| m.all.rot_rmse_rad.to_degrees()),
            visible_trans_rmse_mm: visible.map(|v| v.trans_rmse_m * 1e3),
            visible_rot_rmse_deg: visible.map(|v| v.rot_rmse_rad.to_degrees()),
            lost_share: boxes.filter(|m| m.lost.visible > 0).map(|m| m.lost.share()),
            ms_per_frame,
            joint_rmse_deg: None,
            ee_rmse_mm: None,
        }
    }

    /// The boxes' figures for the summary line (`None` without them).
    pub fn box_accuracy(&self) -> Option<String> {
        let (t, r) = (self.trans_rmse_mm?, self.rot_rmse_deg?);
        let mut a = format!("RMSE {t:.4} mm, {r:.4}°");
        if let (Some(vt), Some(vr)) = (self.visible_trans_rmse_mm, self.visible_rot_rmse_deg) {
            a += &format!(" (where ≥ 30 % visible: {vt:.2} mm, {vr:.2}°");
            if let Some(l) = self.lost_share {
                a += &format!(
                    "; {:.1} % of ≥ 50 %-visible box-frames off by > 30 mm",
                    100.0 * l
                );
            }
            a += ")";
        }
        Some(a)
    }
}

/// The box metrics (`metrics.csv` of box sequences): one row per object of
/// `seq`, then `all`.
pub fn write_box_metrics(path: &Path, seq: &Sequence, m: &TrackingMetrics) -> anyhow::Result<()> {
    let per_object = seq.objects().iter().zip(&m.per_object);
    let rows = per_object
        .zip(m.per_object_visible.iter().zip(&m.per_object_lost))
        .map(|((o, s), (v, l))| MetricsRow::new(&o.name, s, v, l))
        .chain([MetricsRow::new("all", &m.all, &m.visible, &m.lost)]);
    write_csv(path, rows)
}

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

/// `track` for the robots and boxes of `seq` with `config`: tracks them
/// ([`track_streaming`]) and writes `box_metrics.csv`, `metrics.csv` and
/// `summary.csv`.
pub fn track_robots(
    flags: &OutputFlags<'_>,
    seq: &Sequence,
    config: &TrackConfig,
) -> anyhow::Result<()> {
    prepare_out(
        flags.out,
        &[
            "summary.csv",
            "poses.csv",
            "metrics.csv",
            "box_metrics.csv",
            "joints.csv",
        ],
    )?;
    let result = track_streaming(flags, seq, config)?;
    if let Some(m) = &result.box_metrics {
        write_box_metrics(&flags.out.join("box_metrics.csv"), seq, m)?;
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
            &flags.out.join("metrics.csv"),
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
    write_csv(&flags.out.join("summary.csv"), [&summary])?;
    if !flags.quiet {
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
        crate::console::say(format_args!(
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
            flags.out.display()
        ))?;
    }
    Ok(())
}
