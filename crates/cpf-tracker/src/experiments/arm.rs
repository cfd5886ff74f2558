//! The articulated experiment: PF vs CPF with one block per
//! joint vs CPF with one block per limb, at the same likelihood budget,
//! tracking the 30 joints of the two-arm robot (`assets/robots/two_arm.ron`),
//! or the joints of another robot ([`ArmConfig::robot`]), moved by the
//! simulator's sinusoids or point-to-point moves ([`ArmConfig::motion`]).
//!
//! **The sequence.** One simulated sequence per experiment: the
//! simulator's robot sequence (`scene_sim::robot_scene`, what `cpf-tracker
//! simulate --robot assets/robots/two_arm.ron --seed S` writes, with its
//! defaults: sinusoid joint motion within the limits, arm joints up to
//! 90°/s, finger flexion up to 180°/s, the arms crossing, wall and table,
//! 640×480, Kinect v1 model unless `--no-kinect`), generated in memory from
//! `--seed` (deterministic), not written to disk.
//!
//! **Cells.** One tracking run per (filter, run), in that order (filters in
//! the order given, runs 0‥N−1); run k tracks with seed k. Each finished
//! cell is `OUT/cells/<filter>-run<k>.csv` (written atomically), so an
//! interrupted experiment resumes where it stopped (`OUT/params.ron`
//! records the parameters, as for `experiment boxes`), and `--shard K/N`,
//! `--merge` split the cells over processes ([`ArmExperiment`], driven by
//! [`experiments::run`]).
//!
//! **Outputs.** `summary.csv`
//! (`filter,blocks,run,joint_rmse_deg,ee_rmse_mm,ms_per_frame`; joint RMSE
//! over every joint and frame, end-effector error over both palm centres),
//! `summary.md` (mean ± sample std over runs), `joint_rmse_over_time.png`
//! (per-frame RMSE over the 30 joints, mean ± std over runs, per filter),
//! and `per_joint.png` (each joint's RMSE, mean ± std over runs, per filter;
//! drawn as points with error bars against the joint index).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use cpf::{Criterion, Scheme};
use indicatif::ProgressBar;
use scene_sim::robot_scene::{RobotMotionLaw, RobotSimConfig, simulate_robot_in_memory};
use sequence::{Sequence, SequenceRobot};
use serde::{Deserialize, Serialize};
use tracker::depth_model::ModelSettings;
use tracker::filter_spec::FilterSpec;
use tracker::fine::{FineConfig, FineMode};
use tracker::process::JointProcess;
use tracker::track::{FilterKind, TrackConfig, TrackError};

use crate::csv_io;
use crate::experiments::shard::{Mode, ShardError};
use crate::experiments::store::{Record, Store, StoreError, cell_reader, list, write_atomic};
use crate::experiments::{self, Experiment, Incomplete, Shared};
use crate::plot::{LinePlot, PlotError, Series, line_plot};
use crate::rows::{ArmCellRow, ArmSummaryRow};

/// The files the experiment writes besides its cells.
pub const OUTPUT_FILES: [&str; 4] = [
    "summary.csv",
    "summary.md",
    "joint_rmse_over_time.png",
    "per_joint.png",
];

/// The cell directory.
const CELLS: &str = "cells";

/// Header of a cell file: one summary line, then one `joint` line per
/// joint (`joint,<index>,rmse_deg`) and one `frame` line per frame.
const CELL_HEADER: &str = "kind,index,joint_rmse_deg,ee_rmse_mm,ms_per_frame";

/// The filters of the experiment: the PF, the CPF per joint (the paper)
/// and per limb.
pub const ARM_FILTERS: [FilterSpec; 4] = [
    FilterSpec::Pf,
    FilterSpec::Cpf,
    FilterSpec::CpfLimb,
    FilterSpec::CpfCoupled,
];

/// The arm filter of this name, if it is one of [`ARM_FILTERS`].
pub fn arm_filter(name: &str) -> Option<FilterSpec> {
    name.parse().ok().filter(|f| ARM_FILTERS.contains(f))
}

/// The `blocks` column of the experiment's files.
fn blocks_name(f: FilterSpec) -> &'static str {
    match f.kinds() {
        (FilterKind::Pf, _) => "single",
        (FilterKind::Cpf, blocks) => blocks.name(),
    }
}

/// The experiment's parameters (recorded in `OUT/params.ron`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArmConfig {
    /// Seed of the simulated sequence.
    pub seed: u64,
    /// Frames at 30 Hz.
    pub frames: usize,
    /// Tracking runs per filter.
    pub runs: usize,
    /// Likelihood evaluations per frame.
    pub evals: usize,
    /// Keep every k-th pixel.
    pub downsample: u32,
    /// Pass the depth through the Kinect simulator.
    pub kinect: bool,
    /// The filters, in cell order.
    pub filters: Vec<FilterSpec>,
    /// Resampling scheme of every filter (absent in older records: the
    /// multinomial they were made with).
    #[serde(with = "as_text", default = "authors_scheme")]
    pub scheme: Scheme,
    /// When every filter resamples after a block (absent in older records:
    /// kl:2).
    #[serde(with = "as_text", default = "authors_criterion")]
    pub criterion: Criterion,
    /// σ of the rotational joints' process noise, rad/√s (absent in older
    /// records: the authors' 0.2 they were made with).
    #[serde(default = "authors_joint_sigma")]
    pub joint_sigma: f64,
    /// The joints' process model (absent in older records: the Wiener
    /// process they were made with).
    #[serde(with = "as_text", default = "authors_joint_process")]
    pub joint_process: JointProcess,
    /// Constant part of the pixel depth noise, metres (absent in older
    /// records: the published 0.003).
    #[serde(default = "published_pixel_sigma")]
    pub pixel_sigma: f64,
    /// Depth factor of the pixel depth noise, per metre (absent: 0.00142478).
    #[serde(default = "published_pixel_sigma_quad")]
    pub pixel_sigma_quad: f64,
    /// Weight of the pixel likelihood's uniform tail (absent: 0.01).
    #[serde(default = "published_tail_weight")]
    pub tail_weight: f64,
    /// The robot description simulated and tracked (absent: the shipped
    /// two-arm robot, `assets/robots/two_arm.ron`).
    #[serde(default)]
    pub robot: Option<PathBuf>,
    /// How the simulator moves the arm joints (absent: sinusoids).
    #[serde(with = "as_text", default)]
    pub motion: RobotMotionLaw,
    /// The hands' finer observations (absent, and not recorded, when
    /// off).
    #[serde(default, skip_serializing_if = "fine_is_off")]
    pub fine: FineConfig,
}

/// Whether `fine` is off (then not recorded in `params.ron`).
fn fine_is_off(fine: &FineConfig) -> bool {
    fine.mode == FineMode::Off
}

impl ArmConfig {
    /// The tracking model these parameters describe.
    pub fn model(&self) -> ModelSettings {
        ModelSettings {
            joint_sigma: self.joint_sigma,
            joint_process: self.joint_process,
            pixel_sigma: self.pixel_sigma,
            pixel_sigma_quad: self.pixel_sigma_quad,
            tail_weight: self.tail_weight,
            ..ModelSettings::default()
        }
    }

    /// Checks the fields; the error names the flag ([`ArmError::Config`]).
    pub fn validate(&self) -> Result<(), ArmError> {
        let bad = |field, reason: &str| {
            Err(ArmError::Config {
                field,
                reason: reason.into(),
            })
        };
        if self.downsample == 0 {
            return bad("downsample", "must be ≥ 1");
        }
        if let Err(e) = self.criterion.validate() {
            return bad("resample-when", &e.to_string());
        }
        if self.frames == 0 {
            return bad("frames", "must be ≥ 1");
        }
        if self.runs == 0 {
            return bad("runs", "must be ≥ 1");
        }
        if self.filters.is_empty() {
            return bad("filters", "the list is empty");
        }
        if let Err((flag, reason)) = self.fine.validate() {
            return bad(flag, &reason);
        }
        Ok(())
    }
}

fn authors_joint_sigma() -> f64 {
    0.2
}

fn authors_joint_process() -> JointProcess {
    JointProcess::Wiener
}

fn published_pixel_sigma() -> f64 {
    tracker::likelihood::PixelModel::default().sigma_const
}

fn published_pixel_sigma_quad() -> f64 {
    tracker::likelihood::PixelModel::default().sigma_quad
}

fn published_tail_weight() -> f64 {
    tracker::likelihood::PixelModel::default().tail_weight
}

fn authors_scheme() -> Scheme {
    Scheme::Multinomial
}

fn authors_criterion() -> Criterion {
    Criterion::KlAbove(2.0)
}

/// (De)serialises a value as its `Display` / `FromStr` text.
mod as_text {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<T: std::fmt::Display, S: Serializer>(v: &T, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&v.to_string())
    }

    pub fn deserialize<'de, T, D>(d: D) -> Result<T, D::Error>
    where
        T: std::str::FromStr,
        T::Err: std::fmt::Display,
        D: Deserializer<'de>,
    {
        let text = String::deserialize(d)?;
        text.parse().map_err(serde::de::Error::custom)
    }
}

impl Record for ArmConfig {
    fn fields(&self) -> Vec<(&'static str, String)> {
        let names: Vec<&str> = self.filters.iter().map(|f| f.name()).collect();
        let mut rows = vec![
            ("seed", self.seed.to_string()),
            ("frames", self.frames.to_string()),
            ("runs", self.runs.to_string()),
            ("evals", self.evals.to_string()),
            ("downsample", self.downsample.to_string()),
            ("kinect", self.kinect.to_string()),
            ("filters", list(&names)),
            ("scheme", self.scheme.to_string()),
            ("resample-when", self.criterion.to_string()),
            ("joint-sigma", self.joint_sigma.to_string()),
            ("joint-process", self.joint_process.to_string()),
            ("pixel-sigma", self.pixel_sigma.to_string()),
            ("pixel-sigma-quad", self.pixel_sigma_quad.to_string()),
            ("tail-weight", self.tail_weight.to_string()),
            (
                "robot",
                self.robot
                    .as_ref()
                    .map_or("two_arm".into(), |p| p.display().to_string()),
            ),
            ("motion", self.motion.to_string()),
        ];
        if !fine_is_off(&self.fine) {
            let f = &self.fine;
            rows.push(("fine", f.mode.to_string()));
            rows.push((
                "fine-downsample",
                f.downsample_for(self.downsample).to_string(),
            ));
            rows.push(("fine-weight", f.weight_for(self.downsample).to_string()));
            rows.push(("fine-max-area", f.max_area.to_string()));
        }
        rows
    }
}

/// Errors of the experiment.
#[derive(Debug, thiserror::Error)]
pub enum ArmError {
    /// A flag out of range.
    #[error("{field}: {reason}")]
    Config {
        /// The flag.
        field: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// The robot description.
    #[error(transparent)]
    Robot(#[from] robot::RobotError),
    /// The simulator.
    #[error(transparent)]
    Sim(#[from] scene_sim::SimError),
    /// Tracking (or building the model).
    #[error(transparent)]
    Track(#[from] TrackError),
    /// The cell store.
    #[error(transparent)]
    Store(#[from] StoreError),
    /// A plot.
    #[error(transparent)]
    Plot(#[from] PlotError),
    /// `--shard` / `--merge` misused.
    #[error(transparent)]
    Shard(#[from] ShardError),
    /// A merge found cells missing: nothing was written.
    #[error(transparent)]
    Incomplete(#[from] Incomplete),
}

/// One finished cell.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmCell {
    /// The filter.
    pub filter: FilterSpec,
    /// The run (its tracking seed).
    pub run: usize,
    /// RMSE over every joint and frame, degrees.
    pub joint_rmse_deg: f64,
    /// Palm-centre position RMSE, mm.
    pub ee_rmse_mm: f64,
    /// Tracker time per frame, ms.
    pub ms_per_frame: f64,
    /// Each joint's RMSE, degrees.
    pub per_joint_deg: Vec<f64>,
    /// Each frame's RMSE over the joints, degrees.
    pub per_frame_deg: Vec<f64>,
}

/// The two-arm robot shipped with the workspace.
pub fn two_arm() -> Result<SequenceRobot, robot::RobotError> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/robots/two_arm.ron");
    SequenceRobot::from_file("two_arm", &path, None, Vec::new())
}

/// The simulated sequence of `cfg` (the simulator's defaults otherwise).
fn simulate(cfg: &ArmConfig, robot: &SequenceRobot) -> Result<Sequence, ArmError> {
    let sim = RobotSimConfig {
        frames: cfg.frames,
        seed: cfg.seed,
        kinect: if cfg.kinect {
            RobotSimConfig::default().kinect
        } else {
            None
        },
        motion: cfg.motion,
        ..RobotSimConfig::default()
    };
    Ok(simulate_robot_in_memory(&sim, robot, &|_, _| {})?)
}

/// The robot of `cfg`: its description file, or the shipped two-arm robot.
fn robot_of(cfg: &ArmConfig) -> Result<SequenceRobot, robot::RobotError> {
    match &cfg.robot {
        None => two_arm(),
        Some(path) => {
            let name = robot::RobotDescription::load(path)?.name;
            SequenceRobot::from_file(name, path, None, Vec::new())
        }
    }
}

/// "name c0–c1, …" over the robot's groups (coordinate index ranges), for
/// the per-joint plot.
fn group_ranges(tree: &robot::KinematicTree) -> String {
    let parts: Vec<String> = tree
        .groups()
        .iter()
        .filter_map(|g| {
            let (lo, hi) = (g.coordinates.iter().min()?, g.coordinates.iter().max()?);
            Some(format!("{lo}–{hi} {}", g.name.replace('_', " ")))
        })
        .collect();
    parts.join(", ")
}

/// Per-frame RMSE over every rotational joint, degrees.
fn per_frame_rmse(est: &[Vec<f64>], gt: &[Vec<f64>]) -> Vec<f64> {
    est.iter()
        .zip(gt)
        .map(|(e, g)| {
            let s: f64 = e.iter().zip(g).map(|(a, b)| (a - b).powi(2)).sum();
            (s / e.len().max(1) as f64).sqrt().to_degrees()
        })
        .collect()
}

fn cell_path(out: &Path, f: FilterSpec, run: usize) -> PathBuf {
    out.join(CELLS).join(format!("{}-run{run}.csv", f.name()))
}

/// The contents of a cell file ([`ArmCellRow`]s: the summary, then a row
/// per joint and per frame).
fn cell_bytes(path: &Path, c: &ArmCell) -> Result<Vec<u8>, StoreError> {
    let summary = ArmCellRow {
        kind: "summary",
        index: 0,
        joint_rmse_deg: c.joint_rmse_deg,
        ee_rmse_mm: Some(c.ee_rmse_mm),
        ms_per_frame: Some(c.ms_per_frame),
    };
    let series = |kind, values: &[f64]| {
        let rows = values
            .iter()
            .enumerate()
            .map(move |(index, &v)| ArmCellRow {
                kind,
                index,
                joint_rmse_deg: v,
                ee_rmse_mm: None,
                ms_per_frame: None,
            });
        rows.collect::<Vec<_>>()
    };
    let rows = std::iter::once(summary)
        .chain(series("joint", &c.per_joint_deg))
        .chain(series("frame", &c.per_frame_deg));
    csv_io::to_csv(rows).map_err(|e| StoreError::Cell {
        path: path.to_path_buf(),
        reason: e.to_string(),
        source: Some(e),
    })
}

fn bad_cell(path: &Path, reason: impl Into<String>) -> StoreError {
    StoreError::Cell {
        path: path.to_path_buf(),
        reason: reason.into(),
        source: None,
    }
}

/// Parses the contents `bytes` of the cell file `path` of (`f`, `run`).
fn parse_cell(path: &Path, bytes: &[u8], f: FilterSpec, run: usize) -> Result<ArmCell, StoreError> {
    let mut reader = cell_reader(path, bytes, CELL_HEADER)?;
    let mut cell = ArmCell {
        filter: f,
        run,
        joint_rmse_deg: f64::NAN,
        ee_rmse_mm: f64::NAN,
        ms_per_frame: f64::NAN,
        per_joint_deg: Vec::new(),
        per_frame_deg: Vec::new(),
    };
    let num = |s: &str| -> Result<f64, StoreError> {
        s.parse::<f64>()
            .map_err(|_| bad_cell(path, format!("{s:?} is not a number")))
    };
    for rec in reader.records() {
        let rec = rec.map_err(|e| bad_cell(path, e.to_string()))?;
        match rec.get(0) {
            Some("summary") => {
                cell.joint_rmse_deg = num(&rec[2])?;
                cell.ee_rmse_mm = num(&rec[3])?;
                cell.ms_per_frame = num(&rec[4])?;
            }
            Some("joint") => cell.per_joint_deg.push(num(&rec[2])?),
            Some("frame") => cell.per_frame_deg.push(num(&rec[2])?),
            other => return Err(bad_cell(path, format!("unknown row kind {other:?}"))),
        }
    }
    if cell.joint_rmse_deg.is_nan() {
        return Err(bad_cell(path, "has no summary row"));
    }
    Ok(cell)
}

/// The experiment as an [`Experiment`]: its configuration, its robot (read
/// once, before anything is written) and the simulated sequence every cell
/// tracks (simulated in memory when the first cell needs it).
#[derive(Debug)]
pub struct ArmExperiment {
    cfg: ArmConfig,
    robot: SequenceRobot,
    sequence: Shared<(), Sequence>,
}

impl ArmExperiment {
    /// The experiment of `cfg`: checked ([`ArmConfig::validate`]), and its
    /// robot read (a robot file that cannot be read fails before anything
    /// is written).
    pub fn new(cfg: ArmConfig) -> Result<ArmExperiment, ArmError> {
        cfg.validate()?;
        let robot = robot_of(&cfg)?;
        Ok(ArmExperiment {
            cfg,
            robot,
            sequence: Shared::default(),
        })
    }
}

impl Experiment for ArmExperiment {
    type Params = ArmConfig;
    type Key = (FilterSpec, usize);
    type Cell = ArmCell;
    type Summary = Vec<PathBuf>;
    type Error = ArmError;

    /// The summaries use the cells as computed (a resumed run, the values
    /// its files hold).
    const READ_BACK: bool = false;

    fn store<'a>(&'a self, out: &'a Path) -> Store<'a> {
        Store {
            dir: out,
            experiment: "arm",
            leftovers: &[CELLS],
            outputs: &OUTPUT_FILES,
        }
    }

    fn params(&self) -> ArmConfig {
        self.cfg.clone()
    }

    fn cells(&self) -> Vec<(FilterSpec, usize)> {
        let runs = self.cfg.runs;
        self.cfg
            .filters
            .iter()
            .flat_map(|&f| (0..runs).map(move |r| (f, r)))
            .collect()
    }

    fn cell_path(&self, out: &Path, &(f, run): &(FilterSpec, usize)) -> PathBuf {
        cell_path(out, f, run)
    }

    fn decode(
        &self,
        path: &Path,
        bytes: &[u8],
        &(f, run): &(FilterSpec, usize),
    ) -> Result<ArmCell, ArmError> {
        Ok(parse_cell(path, bytes, f, run)?)
    }

    fn encode(
        &self,
        path: &Path,
        _: &(FilterSpec, usize),
        c: &ArmCell,
    ) -> Result<Vec<u8>, ArmError> {
        Ok(cell_bytes(path, c)?)
    }

    fn compute(
        &self,
        _: &Path,
        &(f, run): &(FilterSpec, usize),
        progress: &ProgressBar,
    ) -> Result<ArmCell, ArmError> {
        let cfg = &self.cfg;
        let seq = self
            .sequence
            .get_or_try_build(&(), || simulate(cfg, &self.robot))?;
        let (filter, blocks) = f.kinds();
        let tc = TrackConfig {
            filter,
            blocks,
            evals: cfg.evals,
            downsample: cfg.downsample,
            seed: run as u64,
            scheme: cfg.scheme,
            criterion: cfg.criterion,
            model: cfg.model().config(),
            fine: cfg.fine,
            ..TrackConfig::default()
        };
        let r = tracker::track::track_sequence(&seq, &tc, &mut |_, _| {})?;
        let m = r
            .joint_metrics
            .as_ref()
            .expect("the scene has ground truth");
        let gt: Vec<Vec<f64>> = seq
            .ground_truth_joints()
            .expect("ground truth")
            .iter()
            .map(|row| row.concat())
            .collect();
        progress.inc(1);
        Ok(ArmCell {
            filter: f,
            run,
            joint_rmse_deg: m.joint_rmse_rad.to_degrees(),
            ee_rmse_mm: m.ee_rmse_m.unwrap_or(f64::NAN) * 1e3,
            ms_per_frame: r.ms_per_frame(),
            per_joint_deg: m.joints.iter().map(|j| j.rmse.to_degrees()).collect(),
            per_frame_deg: per_frame_rmse(&r.joints, &gt),
        })
    }

    fn summarise(&self, out: &Path, cells: &[ArmCell]) -> Result<Vec<PathBuf>, ArmError> {
        write_summaries(&self.cfg, &self.robot, out, cells)?;
        Ok(OUTPUT_FILES.iter().map(|f| out.join(f)).collect())
    }
}

/// Runs the experiment into `out` (see the module docs and
/// [`experiments::run`]): computes the missing cells `mode` asks for, then
/// (unless a shard) writes the summaries. `progress` counts the cells this
/// call computes. Returns the cells (for a shard, those it owns).
pub fn run_arm(
    cfg: &ArmConfig,
    out: &Path,
    mode: Mode,
    force: bool,
    progress: &ProgressBar,
) -> Result<Vec<ArmCell>, ArmError> {
    let exp = ArmExperiment::new(cfg.clone())?;
    Ok(experiments::run(&exp, out, mode, force, progress)?.cells)
}

fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let s = if v.len() > 1 {
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
    } else {
        0.0
    };
    (m, s)
}

fn write_summaries(
    cfg: &ArmConfig,
    robot: &SequenceRobot,
    out: &Path,
    cells: &[ArmCell],
) -> Result<(), ArmError> {
    let tree = robot.tree();
    let dof = tree.dof();
    let rows = cells.iter().map(|c| ArmSummaryRow {
        filter: c.filter,
        blocks: blocks_name(c.filter),
        run: c.run,
        joint_rmse_deg: c.joint_rmse_deg,
        ee_rmse_mm: c.ee_rmse_mm,
        ms_per_frame: c.ms_per_frame,
    });
    let csv_path = out.join("summary.csv");
    csv_io::write_csv(&csv_path, rows).map_err(crate::experiments::store::io_err(&csv_path))?;
    let mut md = format!(
        "Robot {}, {dof} joints, {} frames, {} runs, {} evaluations per frame, {}×{} observations{}{}; mean ± sample std over runs.\n\n| filter | blocks | joint RMSE (deg) | end effector RMSE (mm) | ms/frame |\n|---|---|---:|---:|---:|\n",
        tree.name(),
        cfg.frames,
        cfg.runs,
        cfg.evals,
        640u32.div_ceil(cfg.downsample),
        480u32.div_ceil(cfg.downsample),
        if cfg.kinect {
            ", the simulator's robot sequence with the Kinect model"
        } else {
            ", the simulator's robot sequence, ideal depth"
        },
        match cfg.motion {
            RobotMotionLaw::Sinusoids => "",
            RobotMotionLaw::PointToPoint => ", point-to-point arm moves",
        }
    );
    let mut over_time = Vec::new();
    let mut per_joint = Vec::new();
    for &f in &cfg.filters {
        let mine: Vec<&ArmCell> = cells.iter().filter(|c| c.filter == f).collect();
        let col =
            |g: &dyn Fn(&ArmCell) -> f64| mean_std(&mine.iter().map(|c| g(c)).collect::<Vec<_>>());
        let (j, js) = col(&|c| c.joint_rmse_deg);
        let (e, es) = col(&|c| c.ee_rmse_mm);
        let (t, _) = col(&|c| c.ms_per_frame);
        let _ = writeln!(
            md,
            "| {} | {} | {j:.2} ± {js:.2} | {e:.2} ± {es:.2} | {t:.1} |",
            f.name(),
            blocks_name(f)
        );
        let series = |get: &dyn Fn(&ArmCell) -> &Vec<f64>| {
            let n = mine.first().map_or(0, |c| get(c).len());
            let (m, s): (Vec<f64>, Vec<f64>) = (0..n)
                .map(|k| mean_std(&mine.iter().map(|c| get(c)[k]).collect::<Vec<_>>()))
                .unzip();
            Series {
                name: f.name().to_string(),
                mean: m,
                std: Some(s),
            }
        };
        over_time.push(series(&|c| &c.per_frame_deg));
        per_joint.push(series(&|c| &c.per_joint_deg));
    }
    write_atomic(&out.join("summary.md"), md.as_bytes())?;
    line_plot(
        &out.join("joint_rmse_over_time.png"),
        &LinePlot {
            title: format!("Joint RMSE over time ({dof} joints, mean ± std over runs)"),
            x_label: "frame".into(),
            y_label: "joint RMSE (deg)".into(),
            x: (0..cfg.frames).map(|f| f as f64).collect(),
            log_x: false,
            series: over_time,
        },
        (900, 500),
    )?;
    line_plot(
        &out.join("per_joint.png"),
        &LinePlot {
            title: format!("RMSE per joint ({})", group_ranges(tree)),
            x_label: "joint index".into(),
            y_label: "RMSE (deg)".into(),
            x: (0..dof).map(|j| j as f64).collect(),
            log_x: false,
            series: per_joint,
        },
        (900, 500),
    )?;
    Ok(())
}
