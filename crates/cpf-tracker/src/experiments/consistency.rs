//! The real-data half of the paper's box experiment: recorded sequences
//! *without* ground truth, where each tracking run is scored against the
//! mean estimate over all runs ("consistency").
//!
//! Every sequence directory is tracked `runs` times by every filter (the
//! filters of [`FilterSpec`], at the same budget of likelihood evaluations per
//! frame as in [`crate::experiments::boxes`]), each run with its own seed
//! ([`consistency_seed`]: the experiment seed, the sequence's index in the
//! list, the filter and the run). Ground truth is never used: a sequence's
//! `ground_truth` is dropped as soon as it is loaded ([`load_sequence`]), so
//! a recording with ground truth gives exactly the numbers of the same
//! recording without it.
//!
//! # The reference and the deviations
//!
//! The *reference* is, per frame and per object, the mean pose over every
//! run of every filter ([`reference()`]):
//!
//! - translation: the arithmetic mean of the runs' box centres;
//! - rotation ([`tracker::pose::symmetric_mean_rotation`]): a box looks the same after any
//!   of its symmetry rotations S ([`tracker::metrics::symmetry_rotations`],
//!   4 for distinct edges, up to 24 for a cube), so two runs can report
//!   rotations R and R·S that are the same estimate. Starting from the
//!   first run's rotation as the reference R̄, each run's rotation R is
//!   replaced by the equivalent R·S closest to R̄ (smallest angle of
//!   R̄⁻¹·R·S), its quaternion's sign is flipped to lie in R̄'s hemisphere
//!   (q and −q are the same rotation), the quaternions are averaged and the
//!   mean normalised to give the new R̄. This repeats until no run changes
//!   its chosen equivalent (at most
//!   [`tracker::pose::MEAN_ITERATIONS`] rounds).
//!
//! A run's *deviation* ([`deviation`]) is the root-mean-square over every
//! frame and object of its translation error (mm) and its symmetry-aware
//! rotation error (degrees, [`tracker::metrics::rotation_error`]) against
//! the reference — the same RMSE as `experiment boxes` computes against
//! ground truth. The reference includes the run itself, so with few runs
//! the deviations are smaller than the errors against a truth; what the
//! protocol measures is how much the filters disagree with the consensus,
//! and a filter whose runs scatter (the PF in high dimensions) deviates
//! more than one whose runs agree.
//!
//! # Files
//!
//! [`run`] writes into an output directory:
//!
//! - `params.ron`: the parameters ([`PARAMS_FILE`]); a rerun with other
//!   parameters is refused, naming the first field that differs, unless
//!   `force` (which deletes `runs/` and the summaries first);
//! - `runs/<index>-<filter>-<run>.csv`: the estimated poses of one run
//!   ([`run_file_name`], header [`RUN_HEADER`]: frame, object name,
//!   translation in metres, quaternion x, y, z, w, every number printed in
//!   full so it reads back exactly); a rerun reads finished runs back
//!   instead of tracking them again;
//! - `summary.csv` ([`CSV_HEADER`]), `summary.md` and `deviation.png`
//!   ([`OUTPUT_FILES`]), deleted when a run starts and written at its end,
//!   so they exist only for a finished experiment.
//!
//! The `sequence` column of `summary.csv` is the directory *as given*
//! (`Path::display`), which is unambiguous because the same directory may
//! not be listed twice (two spellings of one directory are refused too);
//! `summary.md` and the plot also give each sequence's index in the list.
//! Every file is written atomically ([`depth_render::atomic`]). [`run`] is
//! [`experiments::run`] over [`ConsistencyExperiment`], one cell per run.

use std::path::{Path, PathBuf};

use depth_render::Shape;
use indicatif::ProgressBar;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use serde::{Deserialize, Serialize};

use cpf::{BlockOrder, Criterion, Scheme};

use crate::csv_io;
use crate::experiments::boxes::{DEFAULT_FILTERS, filter_lines};
use crate::experiments::linear_gaussian::{self, ErrorStats};
use crate::experiments::shard::{Mode, ShardError};
use crate::experiments::store::{self, Record, Store, StoreError};
use crate::experiments::{self, Experiment, Incomplete};
use crate::plot::{self, PlotError, TransRotText};
use crate::rows::RunPoseRow;
use sequence::{Sequence, SequenceDef, SequenceError};
use tracker::filter_spec::FilterSpec;
use tracker::metrics::{rotation_error, symmetry_rotations};
use tracker::pose::symmetric_mean_pose;
use tracker::track::{TrackConfig, TrackError, blocks_and_particles, track_sequence};

/// The header of `summary.csv` (the field names of [`DeviationRow`]).
pub const CSV_HEADER: &str = "sequence,filter,run,trans_dev_mm,rot_dev_deg";

/// The header of every run file under `runs/` (the field names of the
/// pose rows).
pub const RUN_HEADER: &str = "frame,object,tx,ty,tz,qx,qy,qz,qw";

/// The name of the parameter record inside the output directory.
pub use crate::experiments::store::PARAMS_FILE;

/// The directory of the run files inside the output directory.
pub const RUNS_DIR: &str = "runs";

/// The files [`write_outputs`] writes, relative to the output directory.
pub const OUTPUT_FILES: [&str; 3] = ["summary.csv", "summary.md", "deviation.png"];

/// A quaternion read back from a run file may be off unit length by at most
/// this much (it is then normalised).
pub const QUATERNION_TOLERANCE: f64 = 1e-6;

/// What can go wrong in the experiment.
#[derive(Debug, thiserror::Error)]
pub enum ConsistencyError {
    /// A configuration value out of its domain; `field` is the
    /// [`ConsistencyConfig`] field (the CLI flag of the same name, or the
    /// DIR arguments for `sequences`).
    #[error("{field}: {message}")]
    Invalid {
        /// Field (flag) name, e.g. `runs`.
        field: &'static str,
        /// What is wrong with it.
        message: String,
    },
    /// A sequence directory that cannot be loaded.
    #[error("{}: not a readable sequence: {source}", dir.display())]
    Sequence {
        /// The directory as given.
        dir: PathBuf,
        /// The sequence reader's error.
        #[source]
        source: SequenceError,
    },
    /// The store (`params.ron`, `runs/`) or one of its files: other
    /// parameters, an unreadable record, or an I/O error.
    #[error(transparent)]
    Store(#[from] StoreError),
    /// A run file under `runs/` that cannot be read back.
    #[error("{}: {reason} (delete it to track the run again)", path.display())]
    RunFile {
        /// The run file.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
        /// The CSV reader's error, where there is one.
        #[source]
        source: Option<csv::Error>,
    },
    /// Rows could not be turned into CSV.
    #[error("{}: cannot write CSV: {source}", path.display())]
    Csv {
        /// The file being written.
        path: PathBuf,
        /// The CSV writer's error.
        #[source]
        source: csv::Error,
    },
    /// Tracking failed.
    #[error("tracking {} with {filter}, run {run}: {source}", dir.display())]
    Track {
        /// The sequence directory as given.
        dir: PathBuf,
        /// The filter's name.
        filter: &'static str,
        /// The run index.
        run: usize,
        /// The tracker's error.
        #[source]
        source: TrackError,
    },
    /// The runs' poses of one frame and object cannot be averaged (they
    /// cancel out, or are not finite).
    #[error("{}: frame {frame}, object {object}: the runs' poses cannot be averaged", dir.display())]
    Mean {
        /// The sequence directory as given.
        dir: PathBuf,
        /// The frame.
        frame: usize,
        /// The object's name.
        object: String,
    },
    /// Drawing the plot failed.
    #[error(transparent)]
    Plot(#[from] PlotError),
    /// `--shard` / `--merge` misused.
    #[error(transparent)]
    Shard(#[from] ShardError),
    /// Runs are missing.
    #[error(transparent)]
    Incomplete(#[from] Incomplete),
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> ConsistencyError + '_ {
    move |source| store::io_err(path)(source).into()
}

/// The experiment's inputs and budget.
#[derive(Debug, Clone, PartialEq)]
pub struct ConsistencyConfig {
    /// The recorded sequence directories, in output order.
    pub sequences: Vec<PathBuf>,
    /// Tracking runs per (sequence, filter), each with its own seed.
    pub runs: usize,
    /// The filters compared, in output order.
    pub filters: Vec<FilterSpec>,
    /// Likelihood evaluations per frame, shared equally by every filter.
    pub evals: usize,
    /// Keep every k-th pixel of the observation.
    pub downsample: u32,
    /// Seed of every tracking run.
    pub seed: u64,
    /// Resampling scheme of every filter.
    pub scheme: Scheme,
    /// When every filter resamples after a block.
    pub criterion: Criterion,
    /// Block order of the CPFs.
    pub order: BlockOrder,
    /// The tracking model's knobs.
    pub model: tracker::depth_model::ModelSettings,
}

impl Default for ConsistencyConfig {
    /// No sequences yet; 5 runs; PF, CPF and CPF with object blocks; 2000
    /// evaluations per frame; images downsampled by 8; seed 0.
    fn default() -> Self {
        ConsistencyConfig {
            sequences: Vec::new(),
            runs: 5,
            filters: DEFAULT_FILTERS.to_vec(),
            evals: 2000,
            downsample: 8,
            seed: 0,
            scheme: TrackConfig::default().scheme,
            criterion: TrackConfig::default().criterion,
            order: TrackConfig::default().order,
            model: tracker::depth_model::ModelSettings::default(),
        }
    }
}

impl ConsistencyConfig {
    /// Checks every field that needs no sequence (see [`load_sequences`]
    /// for the rest); the error names the field.
    pub fn validate(&self) -> Result<(), ConsistencyError> {
        let bad = |field, message: String| Err(ConsistencyError::Invalid { field, message });
        if let Err(e) = self.criterion.validate() {
            return bad("resample-when", e.to_string());
        }
        if let Err(e) = self.model.validate() {
            return bad(e.field, e.reason);
        }
        if self.sequences.is_empty() {
            return bad("sequences", "no sequence directory given".into());
        }
        if let Some(d) = store::first_duplicate(&self.sequences) {
            return bad("sequences", format!("{} is listed twice", d.display()));
        }
        if self.runs == 0 {
            return bad("runs", "must be at least 1".into());
        }
        if self.filters.is_empty() {
            return bad("filters", "the list is empty".into());
        }
        if let Some(f) = store::first_duplicate(&self.filters) {
            return bad("filters", format!("{} is listed twice", f.name()));
        }
        if self.evals == 0 {
            return bad("evals", "must be at least 1".into());
        }
        if self.downsample == 0 {
            return bad("downsample", "must be at least 1".into());
        }
        Ok(())
    }

    /// The tracker configuration of one run of sequence number `index`.
    pub fn track_config(&self, filter: FilterSpec, index: usize, run: usize) -> TrackConfig {
        let (kind, blocks) = filter.kinds();
        TrackConfig {
            filter: kind,
            blocks,
            evals: self.evals,
            downsample: self.downsample,
            seed: consistency_seed(self.seed, index, filter, run),
            scheme: self.scheme,
            criterion: self.criterion,
            order: self.order,
            model: self.model.config(),
            ..TrackConfig::default()
        }
    }

    /// Number of (sequence, filter, run) runs.
    pub fn run_count(&self) -> usize {
        self.sequences.len() * self.filters.len() * self.runs
    }
}

/// The tracking seed of run `run` of `filter` on sequence number `index`
/// (0-based position in [`ConsistencyConfig::sequences`]).
pub fn consistency_seed(seed: u64, index: usize, filter: FilterSpec, run: usize) -> u64 {
    let h = cpf::rng::hash2(cpf::rng::hash2(seed, 0x00C0_5157), index as u64);
    cpf::rng::hash2(cpf::rng::hash2(h, filter.seed_word()), run as u64)
}

/// The file name of a run under `DIR/runs/`.
pub fn run_file_name(index: usize, filter: FilterSpec, run: usize) -> String {
    format!("{index}-{}-{run}.csv", filter.name())
}

/// Loads the sequence in `dir` and drops its ground truth, if any: the
/// protocol must not see it.
pub fn load_sequence(dir: &Path) -> Result<Sequence, ConsistencyError> {
    let wrap = |source| ConsistencyError::Sequence {
        dir: dir.to_path_buf(),
        source,
    };
    // `Sequence::load` validates (and names the file in its errors); the
    // description is then read again to rebuild it without ground truth.
    let seq = Sequence::load(dir).map_err(wrap)?;
    if seq.ground_truth().is_none() {
        return Ok(seq);
    }
    let path = dir.join(sequence::SEQUENCE_FILE);
    let text = std::fs::read_to_string(&path).map_err(|e| wrap(SequenceError::io(&path, e)))?;
    let mut def: SequenceDef = ron::from_str(&text).map_err(|e| {
        wrap(SequenceError::Parse {
            path: path.clone(),
            source: Box::new(e),
        })
    })?;
    def.ground_truth = None;
    Sequence::from_def(&def, dir, &path.display().to_string()).map_err(wrap)
}

/// Loads every sequence of `cfg` (without ground truth, [`load_sequence`])
/// and checks the budget and image size against each: `evals` must cover
/// every filter's blocks and `downsample` must not exceed the image.
pub fn load_sequences(cfg: &ConsistencyConfig) -> Result<Vec<Sequence>, ConsistencyError> {
    let mut canonical: Vec<PathBuf> = Vec::new();
    let mut out = Vec::with_capacity(cfg.sequences.len());
    for (i, dir) in cfg.sequences.iter().enumerate() {
        let seq = load_sequence(dir)?;
        if let Ok(c) = dir.canonicalize() {
            if let Some(j) = canonical.iter().position(|p| *p == c) {
                return Err(ConsistencyError::Invalid {
                    field: "sequences",
                    message: format!(
                        "{} and {} are the same directory",
                        cfg.sequences[j].display(),
                        dir.display()
                    ),
                });
            }
            canonical.push(c);
        }
        let cam = seq.camera();
        if cfg.downsample > cam.width.min(cam.height) {
            return Err(ConsistencyError::Invalid {
                field: "downsample",
                message: format!(
                    "{} is larger than the {}×{} images of {}",
                    cfg.downsample,
                    cam.width,
                    cam.height,
                    dir.display()
                ),
            });
        }
        let n = seq.objects().len();
        for &f in &cfg.filters {
            if blocks_and_particles(&cfg.track_config(f, i, 0), n).is_err() {
                return Err(ConsistencyError::Invalid {
                    field: "evals",
                    message: format!(
                        "{} evaluations per frame is fewer than the {} blocks of {} for the {n} boxes of {}",
                        cfg.evals,
                        crate::experiments::boxes::blocks_of(f, n),
                        f.name(),
                        dir.display()
                    ),
                });
            }
        }
        out.push(seq);
    }
    Ok(out)
}

/// The estimated poses of one run, `[frame][object]`.
pub type Trajectory = Vec<Vec<Isometry3<f64>>>;

/// The reference of one sequence: per frame and object the
/// [`symmetric_mean_pose`]
/// over `runs` (every run of every filter), with the symmetries of
/// `shapes`. Every run must have the same frames and objects as the first;
/// on an error the `(frame, object)` that cannot be averaged is returned.
pub fn reference(runs: &[&Trajectory], shapes: &[Shape]) -> Result<Trajectory, (usize, usize)> {
    let symmetries: Vec<Vec<UnitQuaternion<f64>>> = shapes.iter().map(symmetry_rotations).collect();
    let frames = runs.first().map_or(0, |r| r.len());
    let mut out = Vec::with_capacity(frames);
    let mut poses = Vec::with_capacity(runs.len());
    for f in 0..frames {
        let mut row = Vec::with_capacity(shapes.len());
        for (j, sym) in symmetries.iter().enumerate() {
            poses.clear();
            poses.extend(runs.iter().filter_map(|r| r.get(f)?.get(j).copied()));
            if poses.len() != runs.len() {
                return Err((f, j));
            }
            row.push(symmetric_mean_pose(&poses, sym).ok_or((f, j))?);
        }
        out.push(row);
    }
    Ok(out)
}

/// The deviation of `run` from `reference` (same frames and objects):
/// RMSE over every frame and object of the translation error in mm and of
/// the rotation error in degrees ([`rotation_error`] with the symmetries of
/// `shapes`). NaN when there are no samples.
pub fn deviation(run: &Trajectory, reference: &Trajectory, shapes: &[Shape]) -> (f64, f64) {
    let symmetries: Vec<Vec<UnitQuaternion<f64>>> = shapes.iter().map(symmetry_rotations).collect();
    let (mut t2, mut r2, mut n) = (0.0, 0.0, 0usize);
    for (est_row, ref_row) in run.iter().zip(reference) {
        for ((e, r), sym) in est_row.iter().zip(ref_row).zip(&symmetries) {
            let t = (e.translation.vector - r.translation.vector).norm();
            let a = rotation_error(&e.rotation, &r.rotation, sym);
            t2 += t * t;
            r2 += a * a;
            n += 1;
        }
    }
    let n = n as f64;
    ((t2 / n).sqrt() * 1e3, (r2 / n).sqrt().to_degrees())
}

/// One row of `summary.csv`: the deviation of one run ([`crate::rows`]).
pub use crate::rows::DeviationRow;

/// The run file's text for `poses` of the objects `names`.
fn run_csv(path: &Path, poses: &Trajectory, names: &[&str]) -> Result<Vec<u8>, ConsistencyError> {
    let rows = poses.iter().enumerate().flat_map(|(f, row)| {
        row.iter().zip(names).map(move |(p, name)| {
            let t = p.translation.vector;
            let q = p.rotation.quaternion();
            RunPoseRow {
                frame: f,
                object: name.to_string(),
                tx: t.x,
                ty: t.y,
                tz: t.z,
                qx: q.i,
                qy: q.j,
                qz: q.k,
                qw: q.w,
            }
        })
    });
    csv_io::to_csv(rows).map_err(|source| ConsistencyError::Csv {
        path: path.to_path_buf(),
        source,
    })
}

/// Parses a run file (`bytes`, read from `path`) of a sequence with
/// `frames` frames and the objects `names`: the header [`RUN_HEADER`], then
/// one row per frame and object in order, finite numbers, unit quaternions.
fn parse_run(
    path: &Path,
    bytes: &[u8],
    frames: usize,
    names: &[&str],
) -> Result<Trajectory, ConsistencyError> {
    let bad = |reason: String, source: Option<csv::Error>| ConsistencyError::RunFile {
        path: path.to_path_buf(),
        reason,
        source,
    };
    let mut reader = csv::Reader::from_reader(bytes);
    let header_ok = reader
        .headers()
        .is_ok_and(|h| h.iter().eq(RUN_HEADER.split(',')));
    if !header_ok {
        return Err(bad(
            format!("the first line is not the header {RUN_HEADER}"),
            None,
        ));
    }
    let mut out: Trajectory = Vec::with_capacity(frames);
    let mut rows = reader.deserialize::<RunPoseRow>();
    for f in 0..frames {
        let mut poses = Vec::with_capacity(names.len());
        for name in names {
            let row = match rows.next() {
                Some(Ok(row)) => row,
                Some(Err(e)) => return Err(bad(e.to_string(), Some(e))),
                None => {
                    return Err(bad(format!("ends before frame {f}, object {name}"), None));
                }
            };
            if row.frame != f || row.object != *name {
                return Err(bad(
                    format!(
                        "holds frame {}, object {} where frame {f}, object {name} belongs",
                        row.frame, row.object
                    ),
                    None,
                ));
            }
            let values = [row.tx, row.ty, row.tz, row.qx, row.qy, row.qz, row.qw];
            if !values.iter().all(|v| v.is_finite()) {
                return Err(bad(
                    format!("frame {f}, object {name}: a number is not finite"),
                    None,
                ));
            }
            let q = Quaternion::new(row.qw, row.qx, row.qy, row.qz);
            if (q.norm() - 1.0).abs() > QUATERNION_TOLERANCE {
                return Err(bad(
                    format!("frame {f}, object {name}: the quaternion is not of unit length"),
                    None,
                ));
            }
            poses.push(Isometry3::from_parts(
                Translation3::new(row.tx, row.ty, row.tz),
                UnitQuaternion::from_quaternion(q),
            ));
        }
        out.push(poses);
    }
    match rows.next() {
        None => Ok(out),
        Some(Err(e)) => Err(bad(e.to_string(), Some(e))),
        Some(Ok(_)) => Err(bad(
            format!(
                "has more rows than the {frames} frames × {} objects of the sequence",
                names.len()
            ),
            None,
        )),
    }
}

/// The on-disk form of the parameters (`DIR/params.ron`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParamsFile {
    sequences: Vec<String>,
    runs: usize,
    filters: Vec<String>,
    evals: usize,
    downsample: u32,
    seed: u64,
    scheme: String,
    resample_when: String,
    order: String,
    // Absent in stores written before the flags existed: the settings those
    // were made with.
    #[serde(default = "store::legacy::process")]
    process: String,
    #[serde(default = "store::legacy::noise_scale")]
    noise_scale: f64,
    #[serde(default = "store::legacy::p_occlude")]
    p_occlude: f64,
    #[serde(default = "store::legacy::p_stay_occluded")]
    p_stay_occluded: f64,
}

impl ParamsFile {
    fn of(cfg: &ConsistencyConfig) -> Self {
        ParamsFile {
            sequences: cfg
                .sequences
                .iter()
                .map(|p| p.display().to_string())
                .collect(),
            runs: cfg.runs,
            filters: cfg.filters.iter().map(|f| f.name().to_string()).collect(),
            evals: cfg.evals,
            downsample: cfg.downsample,
            seed: cfg.seed,
            scheme: cfg.scheme.to_string(),
            resample_when: cfg.criterion.to_string(),
            order: cfg.order.to_string(),
            process: cfg.model.process.to_string(),
            noise_scale: cfg.model.noise_scale,
            p_occlude: cfg.model.p_occlude,
            p_stay_occluded: cfg.model.p_stay_occluded,
        }
    }
}

impl Record for ParamsFile {
    fn fields(&self) -> Vec<(&'static str, String)> {
        vec![
            ("sequences", self.sequences.join(" ")),
            ("runs", self.runs.to_string()),
            ("filters", self.filters.join(",")),
            ("evals", self.evals.to_string()),
            ("downsample", self.downsample.to_string()),
            ("seed", self.seed.to_string()),
            ("scheme", self.scheme.clone()),
            ("resample-when", self.resample_when.clone()),
            ("order", self.order.clone()),
            ("process", self.process.clone()),
            ("noise-scale", self.noise_scale.to_string()),
            ("p-occlude", self.p_occlude.to_string()),
            ("p-stay-occluded", self.p_stay_occluded.to_string()),
        ]
    }
}

/// Writes `bytes` to `path` atomically ([`depth_render::atomic`]).
fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), ConsistencyError> {
    Ok(store::write_atomic(path, bytes)?)
}

/// Refuses an output path that exists but is not a directory.
fn check_out(out: &Path) -> Result<(), ConsistencyError> {
    if out.exists() && !out.is_dir() {
        return Err(ConsistencyError::Invalid {
            field: "out",
            message: format!("{} exists and is not a directory", out.display()),
        });
    }
    Ok(())
}

/// Checks `DIR/params.ron` against `cfg` and (re)writes it. Without
/// `force`, a recorded run with other parameters is an error naming the
/// first field that differs, and a `runs/` without `params.ron` is an error
/// too. With `force`, `runs/` is deleted and the run starts over. The
/// summaries are deleted either way: they are rewritten at the end.
fn prepare_dir(store: &Store<'_>, want: &ParamsFile, force: bool) -> Result<(), ConsistencyError> {
    let out = store.dir;
    check_out(out)?;
    let start_over = match store.recorded(want) {
        Ok(_) => false,
        Err(e) if force && e.starts_over() => true,
        Err(e) => return Err(e.into()),
    };
    std::fs::create_dir_all(out).map_err(io_err(out))?;
    store.remove_outputs()?;
    if start_over {
        store.remove_leftovers()?;
    }
    // Always (re)written, even when it records these parameters already.
    store.write_params(want, None)?;
    let runs_dir = out.join(RUNS_DIR);
    std::fs::create_dir_all(&runs_dir).map_err(io_err(&runs_dir))
}

/// One sequence of the experiment, as [`run`] saw it.
#[derive(Debug, Clone, PartialEq)]
pub struct SequenceInfo {
    /// The directory as given (the `sequence` column).
    pub name: String,
    /// Frames.
    pub frames: usize,
    /// Boxes.
    pub boxes: usize,
}

/// What [`run`] did.
#[derive(Debug, Clone)]
pub struct ConsistencyOutcome {
    /// The sequences, in input order.
    pub sequences: Vec<SequenceInfo>,
    /// Every run's deviation, in order (sequence, then filter, then run).
    pub rows: Vec<DeviationRow>,
    /// Runs tracked in this call.
    pub tracked: usize,
    /// Runs read back from `DIR/runs/` (finished by an earlier call).
    pub reused: usize,
    /// The files written by [`write_outputs`].
    pub written: Vec<PathBuf>,
}

/// One run of the experiment: (sequence index, filter, run).
pub type RunKey = (usize, FilterSpec, usize);

/// The experiment as an [`Experiment`]: its configuration and its
/// sequences (loaded without ground truth), one cell per run.
#[derive(Debug)]
pub struct ConsistencyExperiment {
    cfg: ConsistencyConfig,
    seqs: Vec<Sequence>,
}

impl ConsistencyExperiment {
    /// The experiment of `cfg`: validated, and every sequence loaded and
    /// checked ([`load_sequences`]) before anything is created.
    pub fn new(cfg: ConsistencyConfig) -> Result<ConsistencyExperiment, ConsistencyError> {
        cfg.validate()?;
        let seqs = load_sequences(&cfg)?;
        Ok(ConsistencyExperiment { cfg, seqs })
    }

    /// The object names of sequence `i`.
    fn names(&self, i: usize) -> Vec<&str> {
        self.seqs[i]
            .objects()
            .iter()
            .map(|o| o.name.as_str())
            .collect()
    }
}

impl Experiment for ConsistencyExperiment {
    type Params = ParamsFile;
    type Key = RunKey;
    type Cell = Trajectory;
    type Summary = (Vec<SequenceInfo>, Vec<DeviationRow>, Vec<PathBuf>);
    type Error = ConsistencyError;

    const UNIT: &'static str = "runs";

    fn store<'a>(&'a self, out: &'a Path) -> Store<'a> {
        Store {
            dir: out,
            experiment: "consistency",
            leftovers: &[RUNS_DIR],
            outputs: &OUTPUT_FILES,
        }
    }

    fn params(&self) -> ParamsFile {
        ParamsFile::of(&self.cfg)
    }

    fn cells(&self) -> Vec<RunKey> {
        let cfg = &self.cfg;
        (0..self.seqs.len())
            .flat_map(|i| {
                cfg.filters
                    .iter()
                    .flat_map(move |&f| (0..cfg.runs).map(move |r| (i, f, r)))
            })
            .collect()
    }

    fn cells_dir(&self, out: &Path) -> PathBuf {
        out.join(RUNS_DIR)
    }

    fn cell_path(&self, out: &Path, &(i, f, r): &RunKey) -> PathBuf {
        out.join(RUNS_DIR).join(run_file_name(i, f, r))
    }

    /// Checks `DIR/params.ron` and (re)writes it; the summaries are deleted
    /// first, as they are rewritten at the end (see `prepare_dir`).
    fn prepare(&self, out: &Path, _: Mode, force: bool) -> Result<(), ConsistencyError> {
        prepare_dir(&self.store(out), &self.params(), force)
    }

    fn decode(
        &self,
        path: &Path,
        bytes: &[u8],
        &(i, _, _): &RunKey,
    ) -> Result<Trajectory, ConsistencyError> {
        parse_run(path, bytes, self.seqs[i].frame_count(), &self.names(i))
    }

    fn encode(
        &self,
        path: &Path,
        &(i, _, _): &RunKey,
        poses: &Trajectory,
    ) -> Result<Vec<u8>, ConsistencyError> {
        run_csv(path, poses, &self.names(i))
    }

    fn compute(
        &self,
        _: &Path,
        &(i, f, r): &RunKey,
        progress: &ProgressBar,
    ) -> Result<Trajectory, ConsistencyError> {
        let dir = &self.cfg.sequences[i];
        progress.set_message(format!(
            "{}, {}, run {}/{}",
            dir.display(),
            f.name(),
            r + 1,
            self.cfg.runs
        ));
        let tc = self.cfg.track_config(f, i, r);
        let result =
            track_sequence(&self.seqs[i], &tc, &mut |_, _| progress.inc(1)).map_err(|source| {
                ConsistencyError::Track {
                    dir: dir.clone(),
                    filter: f.name(),
                    run: r,
                    source,
                }
            })?;
        Ok(result.poses)
    }

    /// Counted in frames: each run its sequence's.
    fn plan(&self, todo: &[&RunKey], progress: &ProgressBar) {
        let frames: usize = todo.iter().map(|k| self.seqs[k.0].frame_count()).sum();
        progress.set_length(frames as u64);
        progress.set_position(0);
    }

    /// Per sequence, the reference over every run and each run's
    /// deviation from it; then [`write_outputs`].
    fn summarise(
        &self,
        out: &Path,
        runs: &[Trajectory],
    ) -> Result<Self::Summary, ConsistencyError> {
        let keys = self.cells();
        let mut rows = Vec::with_capacity(keys.len());
        let mut infos = Vec::with_capacity(self.seqs.len());
        for (i, (seq, dir)) in self.seqs.iter().zip(&self.cfg.sequences).enumerate() {
            let name = dir.display().to_string();
            let names = self.names(i);
            let shapes: Vec<Shape> = seq.objects().iter().map(|o| o.shape).collect();
            let mine: Vec<(&RunKey, &Trajectory)> =
                keys.iter().zip(runs).filter(|(k, _)| k.0 == i).collect();
            let all: Vec<&Trajectory> = mine.iter().map(|(_, t)| *t).collect();
            let refs = reference(&all, &shapes).map_err(|(frame, j)| ConsistencyError::Mean {
                dir: dir.clone(),
                frame,
                object: names[j].to_string(),
            })?;
            for (&(_, f, r), t) in mine {
                let (trans_dev_mm, rot_dev_deg) = deviation(t, &refs, &shapes);
                rows.push(DeviationRow {
                    sequence: name.clone(),
                    filter: f,
                    run: r,
                    trans_dev_mm,
                    rot_dev_deg,
                });
            }
            infos.push(SequenceInfo {
                name,
                frames: seq.frame_count(),
                boxes: shapes.len(),
            });
        }
        let written = write_outputs(&self.cfg, &infos, &rows, out)?;
        Ok((infos, rows, written))
    }
}

/// Runs the experiment into `out` (see the module docs and
/// [`experiments::run`]), resuming an earlier run with the same
/// configuration, and writes the outputs.
///
/// Everything about the input (the configuration and every sequence) is
/// checked before anything is created. `progress` is one bar for the whole
/// experiment, counted in frames (each run to track counts its sequence's
/// frames); its message names the current run. Pass [`ProgressBar::hidden`]
/// for none.
pub fn run(
    cfg: &ConsistencyConfig,
    out: &Path,
    force: bool,
    progress: &ProgressBar,
) -> Result<ConsistencyOutcome, ConsistencyError> {
    let exp = ConsistencyExperiment::new(cfg.clone())?;
    let outcome = experiments::run(&exp, out, Mode::All, force, progress)?;
    let (sequences, rows, written) = outcome.summary.unwrap_or_default();
    Ok(ConsistencyOutcome {
        sequences,
        rows,
        tracked: outcome.computed,
        reused: outcome.skipped,
        written,
    })
}

/// Mean and sample standard deviation over the runs of one (sequence,
/// filter).
#[derive(Debug, Clone, PartialEq)]
pub struct Aggregate {
    /// Index of the sequence in the input list.
    pub index: usize,
    /// The filter.
    pub filter: FilterSpec,
    /// Translation deviation over runs, mm.
    pub trans_mm: ErrorStats,
    /// Rotation deviation over runs, degrees.
    pub rot_deg: ErrorStats,
    /// Runs aggregated.
    pub runs: usize,
}

/// Aggregates `rows` per (sequence, filter), in input order.
pub fn aggregate(
    cfg: &ConsistencyConfig,
    sequences: &[SequenceInfo],
    rows: &[DeviationRow],
) -> Vec<Aggregate> {
    let mut out = Vec::new();
    for (index, s) in sequences.iter().enumerate() {
        for &f in &cfg.filters {
            let cell: Vec<&DeviationRow> = rows
                .iter()
                .filter(|r| r.sequence == s.name && r.filter == f)
                .collect();
            if cell.is_empty() {
                continue;
            }
            let t: Vec<f64> = cell.iter().map(|r| r.trans_dev_mm).collect();
            let a: Vec<f64> = cell.iter().map(|r| r.rot_dev_deg).collect();
            out.push(Aggregate {
                index,
                filter: f,
                trans_mm: linear_gaussian::stats(&t),
                rot_deg: linear_gaussian::stats(&a),
                runs: cell.len(),
            });
        }
    }
    out
}

/// The contents of `summary.md`: the configuration and the method, then a
/// Markdown table of mean ± std over runs per (sequence, filter).
pub fn summary_md(
    cfg: &ConsistencyConfig,
    sequences: &[SequenceInfo],
    rows: &[DeviationRow],
) -> String {
    let filters: Vec<&str> = cfg.filters.iter().map(|f| f.name()).collect();
    let mut s = format!(
        "Consistency experiment (no ground truth used): {} sequence(s), {} runs per filter, {} likelihood evaluations \
         per frame, filters {}, observation downsampled by {}, seed {}. Each run's deviation is its RMSE over every \
         frame and box against the mean pose of all runs of all filters (box symmetries factored out); \
         mean ± sample std over runs.\n\n",
        sequences.len(),
        cfg.runs,
        cfg.evals,
        filters.join(", "),
        cfg.downsample,
        cfg.seed
    );
    s += "| # | sequence | boxes | frames | filter | blocks | particles | translation deviation (mm) | rotation deviation (deg) |\n";
    s += "|---:|---|---:|---:|---|---:|---:|---:|---:|\n";
    for a in aggregate(cfg, sequences, rows) {
        let seq = &sequences[a.index];
        let (blocks, particles) =
            blocks_and_particles(&cfg.track_config(a.filter, a.index, 0), seq.boxes)
                .map_or((0, 0), |(b, p)| (b.len(), p));
        s += &format!(
            "| {} | {} | {} | {} | {} | {} | {} | {:.2} ± {:.2} | {:.2} ± {:.2} |\n",
            a.index,
            seq.name.replace('|', "\\|"),
            seq.boxes,
            seq.frames,
            a.filter.name(),
            blocks,
            particles,
            a.trans_mm.mean,
            a.trans_mm.std,
            a.rot_deg.mean,
            a.rot_deg.std
        );
    }
    s
}

/// Draws `deviation.png`: translation (left) and rotation (right)
/// deviation, mean ± std over runs, per sequence (by index), one line per
/// filter.
pub fn plot_deviation(
    cfg: &ConsistencyConfig,
    sequences: &[SequenceInfo],
    rows: &[DeviationRow],
    path: &Path,
) -> Result<(), ConsistencyError> {
    let agg = aggregate(cfg, sequences, rows);
    let x: Vec<f64> = (0..sequences.len()).map(|i| i as f64).collect();
    let lines = filter_lines(
        &cfg.filters,
        sequences.len(),
        ErrorStats::MISSING,
        |f, i| {
            agg.iter()
                .find(|a| a.index == i && a.filter == f)
                .map(|a| ErrorStats::pair(a.trans_mm, a.rot_deg))
        },
    );
    let text = TransRotText {
        titles: [
            format!("Translation deviation, {} evals/frame", cfg.evals),
            format!("Rotation deviation, {} evals/frame", cfg.evals),
        ],
        x_label: "sequence (# in summary.md)".into(),
        y_labels: [
            "deviation from the all-run mean (mm)".into(),
            "deviation from the all-run mean (deg)".into(),
        ],
    };
    plot::trans_rot_plot(path, text, x, &lines)?;
    Ok(())
}

/// Writes `summary.md`, `deviation.png` and, last, `summary.csv` into
/// `out`; returns their paths.
pub fn write_outputs(
    cfg: &ConsistencyConfig,
    sequences: &[SequenceInfo],
    rows: &[DeviationRow],
    out: &Path,
) -> Result<Vec<PathBuf>, ConsistencyError> {
    std::fs::create_dir_all(out).map_err(io_err(out))?;
    write_atomic(
        &out.join(OUTPUT_FILES[1]),
        summary_md(cfg, sequences, rows).as_bytes(),
    )?;
    plot_deviation(cfg, sequences, rows, &out.join(OUTPUT_FILES[2]))?;
    let csv_path = out.join(OUTPUT_FILES[0]);
    let bytes = csv_io::to_csv(rows).map_err(|source| ConsistencyError::Csv {
        path: csv_path.clone(),
        source,
    })?;
    write_atomic(&csv_path, &bytes)?;
    Ok(OUTPUT_FILES.iter().map(|n| out.join(n)).collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;
    use std::f64::consts::PI;

    fn boxed(a: f64, b: f64, c: f64) -> Shape {
        Shape::Box { size: [a, b, c] }
    }

    fn rot(v: [f64; 3]) -> UnitQuaternion<f64> {
        UnitQuaternion::from_scaled_axis(Vector3::from(v))
    }

    fn pose(t: [f64; 3], r: [f64; 3]) -> Isometry3<f64> {
        Isometry3::from_parts(Translation3::new(t[0], t[1], t[2]), rot(r))
    }

    #[test]
    fn identical_runs_deviate_by_zero_and_offsets_are_measured() {
        let shapes = [boxed(0.1, 0.2, 0.3), boxed(0.2, 0.2, 0.2)];
        let run: Trajectory = (0..4)
            .map(|f| {
                let x = f as f64 * 0.01;
                vec![
                    pose([x, 0.0, 1.0], [0.1 * x, 0.2, 0.0]),
                    pose([0.0, x, 1.2], [0.0, 0.3, x]),
                ]
            })
            .collect();
        let refs = reference(&[&run, &run, &run], &shapes).unwrap();
        let (t, r) = deviation(&run, &refs, &shapes);
        assert!(t < 1e-9 && r < 1e-6, "{t} {r}");
        // The same run in symmetric form: still no deviation.
        let flipped: Trajectory = run
            .iter()
            .map(|row| {
                row.iter()
                    .map(|p| Isometry3::from_parts(p.translation, p.rotation * rot([PI, 0.0, 0.0])))
                    .collect()
            })
            .collect();
        let refs = reference(&[&run, &flipped], &shapes).unwrap();
        for t in [&run, &flipped] {
            let (dt, dr) = deviation(t, &refs, &shapes);
            assert!(dt < 1e-9 && dr < 1e-6, "{dt} {dr}");
        }
        // Two runs 4 mm apart along x: each deviates by 2 mm.
        let shifted: Trajectory = run
            .iter()
            .map(|row| {
                row.iter()
                    .map(|p| {
                        Isometry3::from_parts(
                            Translation3::from(
                                p.translation.vector + Vector3::new(0.004, 0.0, 0.0),
                            ),
                            p.rotation,
                        )
                    })
                    .collect()
            })
            .collect();
        let refs = reference(&[&run, &shifted], &shapes).unwrap();
        let (dt, dr) = deviation(&shifted, &refs, &shapes);
        assert!((dt - 2.0).abs() < 1e-9 && dr < 1e-6, "{dt} {dr}");
        // Runs of different lengths cannot be averaged.
        let short: Trajectory = run[..2].to_vec();
        assert_eq!(reference(&[&run, &short], &shapes), Err((2, 0)));
    }

    #[test]
    fn run_files_round_trip_exactly_and_bad_ones_are_refused() {
        let names = ["a", "b,c"];
        let run: Trajectory = (0..3)
            .map(|f| {
                vec![
                    pose([0.1 / 3.0, f as f64, 1.0], [0.1, 0.2, 0.3]),
                    pose([1e-17, -0.5, 1.1], [PI / 7.0, 0.0, 0.0]),
                ]
            })
            .collect();
        let p = Path::new("runs/0-pf-0.csv");
        let bytes = run_csv(p, &run, &names).unwrap();
        let text = String::from_utf8(bytes.clone()).unwrap();
        assert!(text.starts_with(&format!("{RUN_HEADER}\n0,a,")), "{text}");
        let back = parse_run(p, &bytes, 3, &names).unwrap();
        for (x, y) in run.iter().flatten().zip(back.iter().flatten()) {
            assert_eq!(x.translation, y.translation);
            assert!(x.rotation.angle_to(&y.rotation) < 1e-15);
        }
        // Reading back what was read back is exact.
        let again = run_csv(p, &back, &names).unwrap();
        assert_eq!(parse_run(p, &again, 3, &names).unwrap(), back);
        let err =
            |bytes: &[u8], frames| parse_run(p, bytes, frames, &names).unwrap_err().to_string();
        assert!(err(&bytes, 4).contains("ends before frame 3"));
        assert!(err(&bytes, 2).contains("more rows"));
        assert!(err(b"frame,object\n", 1).contains("not the header"));
        let swapped = text.replacen("0,a,", "1,a,", 1);
        assert!(err(swapped.as_bytes(), 3).contains("where frame 0, object a belongs"));
        let lines: Vec<&str> = text.lines().collect();
        let bad_q = format!("{}\n0,a,0,0,1,0,0,0,2\n", lines[0]);
        assert!(err(bad_q.as_bytes(), 1).contains("unit length"));
        let nan = format!("{}\n0,a,NaN,0,1,0,0,0,1\n", lines[0]);
        assert!(err(nan.as_bytes(), 1).contains("not finite"));
        let junk = format!("{}\n0,a,x,0,1,0,0,0,1\n", lines[0]);
        let e = err(junk.as_bytes(), 1);
        assert!(
            e.starts_with("runs/0-pf-0.csv: ") && e.ends_with("(delete it to track the run again)"),
            "{e}"
        );
    }

    #[test]
    fn validation_names_the_field_and_seeds_differ() {
        let base = ConsistencyConfig {
            sequences: vec!["a".into(), "b".into()],
            ..ConsistencyConfig::default()
        };
        assert!(base.validate().is_ok());
        let field = |c: ConsistencyConfig| match c.validate() {
            Err(ConsistencyError::Invalid { field, .. }) => field,
            other => panic!("expected an error, got {other:?}"),
        };
        let with = |f: &dyn Fn(&mut ConsistencyConfig)| {
            let mut c = base.clone();
            f(&mut c);
            c
        };
        assert_eq!(field(with(&|c| c.sequences.clear())), "sequences");
        assert_eq!(field(with(&|c| c.sequences.push("a".into()))), "sequences");
        assert_eq!(field(with(&|c| c.runs = 0)), "runs");
        assert_eq!(field(with(&|c| c.filters.clear())), "filters");
        assert_eq!(field(with(&|c| c.filters.push(FilterSpec::Pf))), "filters");
        assert_eq!(field(with(&|c| c.evals = 0)), "evals");
        assert_eq!(field(with(&|c| c.downsample = 0)), "downsample");
        let s = |i, f, r| consistency_seed(0, i, f, r);
        assert_ne!(s(0, FilterSpec::Pf, 0), s(0, FilterSpec::Pf, 1));
        assert_ne!(s(0, FilterSpec::Pf, 0), s(0, FilterSpec::Cpf, 0));
        assert_ne!(s(0, FilterSpec::Pf, 0), s(1, FilterSpec::Pf, 0));
        assert_ne!(
            s(0, FilterSpec::Pf, 0),
            consistency_seed(1, 0, FilterSpec::Pf, 0)
        );
        assert_eq!(
            run_file_name(2, FilterSpec::CpfObject, 3),
            "2-cpf-object-3.csv"
        );
    }

    /// A tiny simulated sequence with ground truth, saved to `dir`.
    fn tiny_sequence(dir: &Path, boxes: usize, frames: usize) -> Sequence {
        let sim = scene_sim::SimConfig {
            boxes,
            frames,
            seed: 11,
            ..scene_sim::SimConfig::default()
        };
        scene_sim::simulate_sequence(&sim, dir, &|_, _| {}).unwrap()
    }

    #[test]
    fn ground_truth_is_dropped_and_runs_resume() {
        let tmp = tempfile::tempdir().unwrap();
        let seq_dir = tmp.path().join("seq");
        let with_gt = tiny_sequence(&seq_dir, 1, 3);
        assert!(with_gt.ground_truth().is_some());
        let loaded = load_sequence(&seq_dir).unwrap();
        assert!(loaded.ground_truth().is_none());
        assert_eq!(loaded.frame_count(), 3);
        assert_eq!(loaded.initial_poses(), with_gt.initial_poses());

        let cfg = ConsistencyConfig {
            sequences: vec![seq_dir.clone()],
            runs: 2,
            filters: vec![FilterSpec::Pf, FilterSpec::CpfObject],
            evals: 60,
            downsample: 16,
            seed: 1,
            ..ConsistencyConfig::default()
        };
        let out = tmp.path().join("out");
        let hidden = ProgressBar::hidden();
        let a = run(&cfg, &out, false, &hidden).unwrap();
        assert_eq!((a.tracked, a.reused, a.rows.len()), (4, 0, 4));
        for name in OUTPUT_FILES {
            assert!(out.join(name).is_file(), "{name}");
        }
        let b = run(&cfg, &out, false, &hidden).unwrap();
        assert_eq!((b.tracked, b.reused), (0, 4));
        assert_eq!(a.rows, b.rows);
        std::fs::remove_file(out.join(RUNS_DIR).join(run_file_name(0, FilterSpec::Pf, 1))).unwrap();
        let c = run(&cfg, &out, false, &hidden).unwrap();
        assert_eq!((c.tracked, c.reused), (1, 3));
        assert_eq!(a.rows, c.rows);
        let other = ConsistencyConfig {
            evals: 61,
            ..cfg.clone()
        };
        match run(&other, &out, false, &hidden) {
            Err(ConsistencyError::Store(StoreError::Mismatch { field: "evals", .. })) => {}
            r => panic!("expected an evals mismatch, got {r:?}"),
        }
        // The refusal left the finished outputs alone.
        assert!(out.join("summary.csv").is_file());
        let d = run(&other, &out, true, &hidden).unwrap();
        assert_eq!((d.tracked, d.reused), (4, 0));
    }
}
