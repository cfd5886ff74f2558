//! `cpf-tracker track`: track the boxes of a recorded sequence and write
//! `poses.csv`, `metrics.csv` (with ground truth), `summary.csv` and, with
//! `--overlay`, PNGs of the observed depth with the estimated boxes drawn.
//! Sequences with robots (alone or with boxes beside them) go to
//! [`crate::track_robot_cmd`]. Both stream their per-frame files
//! ([`track_streaming`]: rows written as frames are tracked, to temporary
//! files renamed when the run succeeded, so memory stays flat however long
//! the sequence); every other file is written atomically
//! (`depth_render::atomic`), the CSVs through serde rows and the `csv`
//! crate; `summary.csv` is written last.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use clap::ValueEnum;
use cpf_tracker::csv_io::{self, CsvStream, fixed, opt_fixed};
use cpf_tracker::overlay::{draw_overlay, write_png_atomic};
use indicatif::{ProgressBar, ProgressStyle};
use sequence::Sequence;
use serde::Serialize;
use tracker::metrics::TrackingMetrics;
use tracker::recovery::RecoveryConfig;
use tracker::stream::{Estimate, GroundTruth, RunSummary, TrackScene};
use tracker::track::{BlockKind, FilterKind, ScoringKind, TrackConfig, TrackError};

/// `--filter`.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum FilterArg {
    /// Coordinate particle filter.
    Cpf,
    /// Bootstrap particle filter.
    Pf,
}

/// `--blocks`.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum BlocksArg {
    /// One block per scalar coordinate: 6 per box, one per robot joint
    /// coordinate (the paper).
    Coordinate,
    /// One block per box; with robots, one per robot as well.
    Object,
    /// Two blocks per box: translation, then rotation (boxes only).
    Split,
    /// With robots: one block per limb (each group of the robot file: each
    /// arm, each hand), and one per box beside them.
    Limb,
}

/// `--renderer`.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum RendererArg {
    /// The CPU rasteriser, with the incremental likelihood by default: it
    /// re-renders only the moved box's rectangle per block, while the wgpu
    /// path re-renders every particle's whole image and reads it back at
    /// every block (72 times a frame for 12 boxes). wgpu speed on real GPU
    /// hardware has not been measured (none was available), so auto does
    /// not pick it.
    Auto,
    /// The CPU rasteriser.
    Cpu,
    /// wgpu (any adapter, software included): all particles rendered in one
    /// batch per block, read back, and scored on the CPU with the full
    /// likelihood; an error if no adapter exists.
    Wgpu,
}

/// `--likelihood`.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum LikelihoodArg {
    /// Re-render and re-score only what each block changed.
    Incremental,
    /// Re-render and re-score the whole image at every evaluation.
    Full,
}

/// Flags of `cpf-tracker track`.
#[derive(clap::Args)]
pub struct Args {
    /// The sequence directory (holding sequence.ron and the depth PNGs), or
    /// a ROS 2 bag (a rosbag2 directory, or one .mcap or .db3 file; see the
    /// bag flags and docs/ros.md).
    pub dir: PathBuf,
    #[command(flatten)]
    pub bag: crate::import_cmd::BagArgs,
    /// Also write the estimates as a ROS 2 MCAP for Foxglove or RViz 2: /tf
    /// (camera → each box and link), /estimates/boxes (markers coloured by
    /// confidence) and the observed depth, on the recording's time stamps.
    #[arg(long, value_name = "FILE.mcap")]
    pub bag_out: Option<PathBuf>,
    /// Each frame's stamp (ns) and the camera frame, from the input.
    #[arg(skip)]
    pub stamps: Option<(Vec<i64>, String)>,
    /// Which filter runs.
    #[arg(long, value_enum, default_value = "cpf")]
    pub filter: FilterArg,
    /// CPF sampling blocks (ignored by --filter pf).
    #[arg(long, value_enum, default_value = "coordinate")]
    pub blocks: BlocksArg,
    /// Likelihood evaluations per frame; particles = evals / blocks.
    #[arg(long, default_value_t = 2000)]
    pub evals: usize,
    #[command(flatten)]
    pub resampling: crate::filter_args::ResamplingArgs,
    #[command(flatten)]
    pub order: crate::filter_args::OrderArgs,
    #[command(flatten)]
    pub model: crate::filter_args::ModelArgs,
    #[command(flatten)]
    pub joints: crate::filter_args::JointArgs,
    #[command(flatten)]
    pub recovery: RecoveryArgs,
    /// The authors' exact paper-era settings (ICRA 2015): multinomial
    /// resampling at kl:2, fixed block order, the paper-era process model,
    /// no first-frame iterations, no lost-track recovery. Flags given
    /// explicitly override it.
    #[arg(long)]
    pub paper: bool,
    /// Filter iterations on the first frame before tracking, with process
    /// noise annealed from 5 frame intervals' worth down to one, so that
    /// initial poses several centimetres and tens of degrees off (and robot
    /// joints tens of degrees off) converge (0: trust the initial state, as
    /// the paper) [default: 0].
    #[arg(long)]
    pub init_iterations: Option<usize>,
    /// Score (metrics.csv, summary.csv) only the frames from this index on,
    /// e.g. 30 to judge a rough initialisation after it converged.
    #[arg(long, default_value_t = 0)]
    pub metrics_from: usize,
    /// Keep every k-th pixel of the depth images (8: 640×480 → 80×60).
    #[arg(long, default_value_t = 8)]
    pub downsample: u32,
    /// Depth renderer for the likelihood. `auto` is the CPU rasteriser with
    /// the incremental likelihood (fastest on the machines measured); `wgpu`
    /// renders every particle's whole image per block on the GPU and scores
    /// it with the full likelihood (its speed on real GPU hardware has not
    /// been measured).
    #[arg(long, value_enum, default_value = "auto")]
    pub renderer: RendererArg,
    /// How each evaluation is computed [default: incremental; full with
    /// --renderer wgpu, which supports only full].
    #[arg(long, value_enum)]
    pub likelihood: Option<LikelihoodArg>,
    /// Seed of every random draw.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Also write OUT/overlay/NNNNNN.png: observed depth with the estimated
    /// boxes (and robot links).
    #[arg(long)]
    pub overlay: bool,
    /// Output directory (created if needed).
    #[arg(long)]
    pub out: PathBuf,
    /// No progress bar and no summary line.
    #[arg(long, short)]
    pub quiet: bool,
}

/// Runs the subcommand.
pub fn run(mut args: Args) -> anyhow::Result<()> {
    let scoring = scoring(args.renderer, args.likelihood)?;
    if args.downsample == 0 {
        bail!("--downsample: must be ≥ 1");
    }
    if args.evals == 0 {
        bail!("--evals: must be ≥ 1");
    }
    let input = crate::import_cmd::track_input(&args.dir, &args.bag)?;
    let seq = input.seq;
    args.stamps = Some((input.stamps, input.frame_id));
    if args.metrics_from >= seq.frame_count() {
        bail!(
            "--metrics-from: {} is not below the sequence's {} frames",
            args.metrics_from,
            seq.frame_count()
        );
    }
    let base = if args.paper {
        TrackConfig::paper()
    } else {
        TrackConfig::default()
    };
    let model_base = if args.paper {
        tracker::process::ModelSettings::paper()
    } else {
        tracker::process::ModelSettings::default()
    };
    let config = TrackConfig {
        filter: match args.filter {
            FilterArg::Cpf => FilterKind::Cpf,
            FilterArg::Pf => FilterKind::Pf,
        },
        blocks: match args.blocks {
            BlocksArg::Coordinate => BlockKind::Coordinate,
            BlocksArg::Object => BlockKind::Object,
            BlocksArg::Split => BlockKind::Split,
            BlocksArg::Limb => BlockKind::Limb,
        },
        scheme: args.resampling.scheme_or(base.scheme),
        criterion: args.resampling.criterion_or(base.criterion),
        order: args.order.order_or(base.order),
        model: args
            .joints
            .settings(args.model.settings(model_base)?)?
            .config(),
        init_iterations: args.init_iterations.unwrap_or(base.init_iterations),
        metrics_from: args.metrics_from,
        evals: args.evals,
        downsample: args.downsample,
        seed: args.seed,
        scoring,
        recovery: args.recovery.config(),
        ..base
    };
    if !seq.robots().is_empty() {
        return crate::track_robot_cmd::run(&args, &seq, &config);
    }
    // Check the settings before creating anything.
    tracker::track::blocks_and_particles(&config, seq.objects().len()).map_err(flagged)?;
    prepare_out(&args.out, &["summary.csv", "poses.csv", "metrics.csv"])?;
    let run = track_streaming(&args, &seq, &config)?;
    if let Some(m) = &run.box_metrics {
        write_box_metrics(&args.out.join("metrics.csv"), &seq, m)?;
    }
    let summary = SummaryRow::new(
        &config,
        run.particles,
        run.frames,
        run.ms_per_frame(),
        run.box_metrics.as_ref(),
    );
    write_csv(&args.out.join("summary.csv"), [&summary])?;
    if !args.quiet {
        let acc = summary
            .box_accuracy()
            .unwrap_or_else(|| String::from("no ground truth"));
        let likelihood = config.scoring.likelihood_name();
        crate::say(format_args!(
            "tracked {} frames of {} boxes with {} particles ({likelihood} likelihood, {}): {acc}, {:.2} ms/frame -> {}",
            run.frames,
            seq.objects().len(),
            run.particles,
            run.renderer,
            run.ms_per_frame(),
            args.out.display()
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
pub(crate) fn track_streaming(
    args: &Args,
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
        let path = args.out.join(name);
        CsvStream::create(&path)
            .map(|s| (s, path.clone()))
            .with_context(|| format!("{}: cannot write", path.display()))
    };
    let mut poses = stream("poses.csv")?;
    let mut joints = match seq.robots().is_empty() {
        true => None,
        false => Some(stream("joints.csv")?),
    };
    let overlay = match args.overlay {
        false => None,
        true => {
            let dir = args.out.join("overlay");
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
    let mut bag_out = match (&args.bag_out, &args.stamps) {
        (Some(path), Some((stamps, frame_id))) => Some(crate::import_cmd::BagOut::create(
            path,
            seq,
            &scene,
            stamps.clone(),
            frame_id,
        )?),
        _ => None,
    };
    let mut on_frame = |est: &Estimate, depth: &[f32]| -> Result<(), TrackError> {
        let (f, time) = (est.frame, est.time);
        if let Some(b) = bag_out.as_mut() {
            b.frame(est, depth)?;
        }
        let boxes = scene.box_names.iter().zip(&est.boxes).zip(&est.status);
        for ((name, p), st) in boxes {
            let row = PoseRow::new(f, time, name, p, st.confidence, Some(st.lost as u8));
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
    let bar = frame_bar(args.quiet, seq.frame_count());
    let run = {
        let bar = bar.clone();
        tracker::stream::track(
            seq,
            &scene,
            &GroundTruth::from_sequence(seq),
            config,
            &mut on_frame,
            &mut move |done, _| bar.set_position(done as u64),
        )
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

/// The scoring path `--renderer` and `--likelihood` ask for: the one place
/// the combination is checked (the library cannot express wgpu with the
/// incremental likelihood).
fn scoring(
    renderer: RendererArg,
    likelihood: Option<LikelihoodArg>,
) -> anyhow::Result<ScoringKind> {
    Ok(match (renderer, likelihood) {
        (RendererArg::Wgpu, Some(LikelihoodArg::Incremental)) => bail!(
            "--renderer wgpu --likelihood incremental: the wgpu renderer scores with the full likelihood only; drop --likelihood (or pass full), or use --renderer cpu"
        ),
        (RendererArg::Wgpu, _) => ScoringKind::Wgpu,
        (_, Some(LikelihoodArg::Full)) => ScoringKind::Full,
        (_, None | Some(LikelihoodArg::Incremental)) => ScoringKind::Incremental,
    })
}

/// Names the flag in errors about one (`evals: …` becomes `--evals: …`);
/// every other error is passed on with its causes.
pub(crate) fn flagged(e: TrackError) -> anyhow::Error {
    let field = match &e {
        TrackError::Config { field, .. } => field.as_str(),
        TrackError::Renderer(_) => "renderer",
        _ => "",
    };
    if ["evals", "downsample", "blocks", "renderer", "resample-when"].contains(&field)
        || field.starts_with("recover")
    {
        anyhow::anyhow!("--{e}")
    } else {
        e.into()
    }
}

/// Writes `rows` as CSV to `path` atomically (`csv_io::write_csv`).
pub(crate) fn write_csv<R: Serialize>(
    path: &Path,
    rows: impl IntoIterator<Item = R>,
) -> anyhow::Result<()> {
    csv_io::write_csv(path, rows).with_context(|| format!("{}: cannot write", path.display()))
}

/// Creates the output directory and removes the files a run writes, so
/// that a previous run's finished marker cannot survive a failed rerun.
pub(crate) fn prepare_out(out: &Path, names: &[&str]) -> anyhow::Result<()> {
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
pub(crate) fn frame_bar(quiet: bool, frames: usize) -> ProgressBar {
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
pub(crate) struct PoseRow<'a> {
    pub frame: usize,
    #[serde(serialize_with = "csv_io::display")]
    pub time: f64,
    pub object: &'a str,
    #[serde(serialize_with = "fixed::<6, _>")]
    pub tx: f64,
    #[serde(serialize_with = "fixed::<6, _>")]
    pub ty: f64,
    #[serde(serialize_with = "fixed::<6, _>")]
    pub tz: f64,
    #[serde(serialize_with = "fixed::<7, _>")]
    pub qx: f64,
    #[serde(serialize_with = "fixed::<7, _>")]
    pub qy: f64,
    #[serde(serialize_with = "fixed::<7, _>")]
    pub qz: f64,
    #[serde(serialize_with = "fixed::<7, _>")]
    pub qw: f64,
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
        let t = p.translation.vector;
        let q = p.rotation.quaternion();
        PoseRow {
            frame,
            time,
            object,
            tx: t.x,
            ty: t.y,
            tz: t.z,
            qx: q.i,
            qy: q.j,
            qz: q.k,
            qw: q.w,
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
pub(crate) struct SummaryRow {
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
pub(crate) fn write_box_metrics(
    path: &Path,
    seq: &Sequence,
    m: &TrackingMetrics,
) -> anyhow::Result<()> {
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

/// `--recover`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum OnOff {
    /// Enabled.
    On,
    /// Disabled.
    Off,
}

/// Lost-track detection and recovery flags of `track` (see
/// `tracker::recovery` and docs/recovery.md).
#[derive(clap::Args, Clone, Debug)]
pub struct RecoveryArgs {
    /// Search for lost boxes (confidence below --recover-below for
    /// --recover-after frames) and for boxes hidden that long: redraw their
    /// particles about the nearest fitting region of the observation that no
    /// tracked box explains (see docs/recovery.md). The confidence and lost
    /// columns of poses.csv are written either way. Off by default: on
    /// lowers the lost share on fast, hidden and crowded scenes but raises
    /// the visible-only RMSE on hidden and crowded ones.
    #[arg(long, value_enum, default_value = "off")]
    pub recover: OnOff,
    /// A box's confidence below this (0–1) counts towards losing it.
    #[arg(long, allow_negative_numbers = true, default_value_t = RecoveryConfig::default().lost_below)]
    pub recover_below: f64,
    /// Frames in a row with a confidence below --recover-below before a box
    /// is declared lost (frames without a confidence do not count).
    #[arg(long, default_value_t = RecoveryConfig::default().lost_after)]
    pub recover_after: usize,
    /// A lost box is found again once its confidence reaches this (0–1, at
    /// least --recover-below).
    #[arg(long, allow_negative_numbers = true, default_value_t = RecoveryConfig::default().found_above)]
    pub recover_found: f64,
    /// Half-width of the agreement band, in σ(depth) of the pixel model: an
    /// observation within it of the rendered estimate agrees, beyond it
    /// behind is seen-through, in front is occluded.
    #[arg(long, allow_negative_numbers = true, default_value_t = RecoveryConfig::default().agree_sigmas)]
    pub recover_sigmas: f64,
    /// Least agreeing plus seen-through pixels (at the tracking resolution)
    /// for a box's confidence to be defined.
    #[arg(long, default_value_t = RecoveryConfig::default().min_pixels)]
    pub recover_min_pixels: usize,
    /// Translation spread per axis (mm) of the particles redrawn about a
    /// region (and of the first --recover-widen re-spread, which grows with
    /// the square root of the frames lost).
    #[arg(long, allow_negative_numbers = true, default_value_t = millis(RecoveryConfig::default().spread_translation))]
    pub recover_spread_mm: f64,
    /// Rotation spread per axis (degrees), as --recover-spread-mm.
    #[arg(long, allow_negative_numbers = true, default_value_t = degrees(RecoveryConfig::default().spread_rotation))]
    pub recover_spread_deg: f64,
    /// Cap on the growing --recover-widen translation spread (mm).
    #[arg(long, allow_negative_numbers = true, default_value_t = millis(RecoveryConfig::default().max_spread_translation))]
    pub recover_max_spread_mm: f64,
    /// Cap on the growing --recover-widen rotation spread (degrees).
    #[arg(long, allow_negative_numbers = true, default_value_t = degrees(RecoveryConfig::default().max_spread_rotation))]
    pub recover_max_spread_deg: f64,
    /// How far (mm) in front of the learnt background (the farthest depth
    /// seen at each pixel) an observation no well-tracked box explains must
    /// be to count as a place to search a box in.
    #[arg(long, allow_negative_numbers = true, default_value_t = millis(RecoveryConfig::default().foreground_margin))]
    pub recover_margin_mm: f64,
    /// Least size of such an unexplained region to search a box in, as a
    /// share (0–1, above 0) of the box's rendered area at the region's depth;
    /// the largest region is that area over this share.
    #[arg(long, allow_negative_numbers = true, default_value_t = RecoveryConfig::default().region_share)]
    pub recover_region_share: f64,
    /// Also re-spread a lost box about its own estimate when no region
    /// fits it.
    #[arg(long, value_enum, default_value = "off")]
    pub recover_widen: OnOff,
    /// Also search for boxes that have had no confidence (hidden behind
    /// something) for --recover-after frames, not only for lost ones.
    #[arg(long, value_enum, default_value = "on")]
    pub recover_hidden: OnOff,
    /// Fastest a box is assumed to move (m/s): a lost or long-hidden box is
    /// searched for only within this speed times the time since it was last
    /// tracked confidently of where it was then.
    #[arg(long, allow_negative_numbers = true, default_value_t = RecoveryConfig::default().max_speed)]
    pub recover_max_speed: f64,
}

impl RecoveryArgs {
    /// The library's configuration (validated by `tracker::stream::Tracker::new`, whose
    /// errors name these flags).
    pub fn config(&self) -> RecoveryConfig {
        RecoveryConfig {
            enabled: self.recover == OnOff::On,
            agree_sigmas: self.recover_sigmas,
            min_pixels: self.recover_min_pixels,
            lost_below: self.recover_below,
            lost_after: self.recover_after,
            found_above: self.recover_found,
            spread_translation: self.recover_spread_mm * 1e-3,
            spread_rotation: self.recover_spread_deg.to_radians(),
            max_spread_translation: self.recover_max_spread_mm * 1e-3,
            max_spread_rotation: self.recover_max_spread_deg.to_radians(),
            foreground_margin: self.recover_margin_mm * 1e-3,
            region_share: self.recover_region_share,
            widen: self.recover_widen == OnOff::On,
            search_hidden: self.recover_hidden == OnOff::On,
            max_speed: self.recover_max_speed,
        }
    }
}

/// Radians as degrees, rounded to 1e-9 (for `--help` defaults).
fn degrees(rad: f64) -> f64 {
    (rad.to_degrees() * 1e9).round() / 1e9
}

/// Metres as millimetres, rounded to 1e-9 (for `--help` defaults).
fn millis(m: f64) -> f64 {
    (m * 1e12).round() / 1e9
}
