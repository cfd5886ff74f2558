//! The paper's box experiment ("Tracking 1 to 12 boxes"): the bootstrap PF
//! against the CPF at an equal budget of likelihood evaluations per frame, as
//! the tracked state grows from 6 (one box) to 72 (twelve boxes) dimensions.
//!
//! For each box count one sequence is simulated (all runs share it, as in the
//! paper) and tracked `runs` times per filter with different seeds:
//!
//! | filter       | blocks          | particles            |
//! |--------------|-----------------|----------------------|
//! | `pf`         | 1               | evals                |
//! | `cpf`        | 6·boxes (paper) | evals / (6·boxes)    |
//! | `cpf-object` | boxes           | evals / boxes        |
//!
//! Start with [`BoxesConfig::default`] (the README scale) or
//! [`BoxesConfig::paper`] (the full grid), then [`run`] with an output
//! directory. The run is resumable: every finished (boxes, filter, run) cell
//! is written atomically to `DIR/cells/` and skipped when the same
//! configuration (recorded in `DIR/params.ron`) is run again; finished
//! sequences under `DIR/sequences/<n>boxes/` are reused. [`run`] finishes by
//! writing `summary.csv`, `summary.md` and `rmse_vs_dims.png`
//! ([`write_outputs`]).
//!
//! [`run_mode`] spreads the grid over processes ([`shard`]): the cells are
//! numbered in grid order (boxes, then filter, then run, as in
//! `summary.csv`), cell `i = (box index · filters + filter index) · runs +
//! run`, and shard `K/N` computes the missing cells with `i mod N = K − 1`,
//! simulating only the sequences those need, and writes no summary (a
//! summary only ever describes the whole grid). [`Mode::Merge`] computes
//! nothing and writes the summary from the cells present, or fails with
//! [`BoxesError::Incomplete`] (writing nothing) when some are missing.
//! Shards may run at the same time into one directory: `params.ron` and the
//! cells are written atomically, and a sequence is simulated into a
//! temporary directory beside `sequences/<n>boxes/` and renamed into place
//! ([`shard::build_dir_atomically`]; when two shards race, one copy is
//! dropped). A sequence under its final name is therefore always complete.
//!
//! The experiment is a [`BoxesExperiment`] driven by [`experiments::run`]
//! (which [`run_mode`] wraps); studies made of several box experiments run
//! them as one [`BoxesFamily`] ([`BoxesStudy`]).

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

use indicatif::ProgressBar;
use serde::{Deserialize, Serialize};

use crate::csv_io;
use crate::experiments::linear_gaussian::{self, ErrorStats};
use crate::experiments::shard::{self, Mode, Published, ShardError};
use crate::experiments::store::{self, Record, Store, StoreError};
use crate::experiments::{self, Experiment, Incomplete, Shared};
use crate::plot::{self, PlotError, TransRotLine, TransRotText};
use crate::rows::{BoxCell, BoxMetrics};
use cpf::{BlockOrder, Criterion, Scheme};
use scene_sim::{Scenario, SimConfig, SimError, simulate_sequence};
use sequence::{SEQUENCE_FILE, Sequence};
use tracker::depth_model::ModelSettings;
use tracker::filter_spec::FilterSpec;
use tracker::process::{CameraMotion, NOISE_PER_BODY};
use tracker::track::{TrackConfig, TrackError, blocks_and_particles, track_sequence};

/// The header of `summary.csv` and of every cell file (the field names of
/// [`CellRow`]).
pub const CSV_HEADER: &str = "boxes,dims,filter,blocks,run,trans_rmse_mm,rot_rmse_deg,visible_trans_rmse_mm,visible_rot_rmse_deg,lost_share,ms_per_frame";

/// The header of cells written before the visible-only columns existed:
/// such a store is refused with a hint to start over with `--force`.
const OLD_CSV_HEADER: &str = "boxes,dims,filter,blocks,run,trans_rmse_mm,rot_rmse_deg,ms_per_frame";

/// Whether a cell file's contents start with [`OLD_CSV_HEADER`].
fn is_old_cell(bytes: &[u8]) -> bool {
    bytes
        .strip_prefix(OLD_CSV_HEADER.as_bytes())
        .is_some_and(|rest| rest.starts_with(b"\n"))
}

/// The name of the parameter record inside the output directory.
pub use crate::experiments::store::PARAMS_FILE;

/// The files [`write_outputs`] writes, relative to the output directory.
pub const OUTPUT_FILES: [&str; 3] = ["summary.csv", "summary.md", "rmse_vs_dims.png"];

/// What can go wrong in the experiment.
#[derive(Debug, thiserror::Error)]
pub enum BoxesError {
    /// A configuration value out of its domain; `field` is the
    /// [`BoxesConfig`] field (the CLI flag of the same name).
    #[error("{field}: {message}")]
    Invalid {
        /// Field (flag) name, e.g. `boxes`.
        field: &'static str,
        /// What is wrong with it.
        message: String,
    },
    /// The store (`params.ron`, `cells/`, `sequences/`) or one of its
    /// files: other parameters, an unreadable record or cell, or an I/O
    /// error.
    #[error(transparent)]
    Store(#[from] StoreError),
    /// Simulating a sequence failed.
    #[error("simulating {boxes} boxes: {source}")]
    Simulate {
        /// The box count.
        boxes: usize,
        /// The simulator's error.
        source: SimError,
    },
    /// Tracking failed.
    #[error("tracking {boxes} boxes with {filter}, run {run}: {source}")]
    Track {
        /// The box count.
        boxes: usize,
        /// The filter's name.
        filter: &'static str,
        /// The run index.
        run: usize,
        /// The tracker's error.
        source: TrackError,
    },
    /// Drawing the plot failed.
    #[error(transparent)]
    Plot(#[from] PlotError),
    /// `--shard` / `--merge` misused (a bad value, or with `--force`).
    #[error(transparent)]
    Shard(#[from] ShardError),
    /// A merge found cells missing: nothing was written.
    #[error(transparent)]
    Incomplete(#[from] Incomplete),
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> BoxesError + '_ {
    move |source| store::io_err(path)(source).into()
}

/// The filters a box experiment can run (every [`FilterSpec`] but the
/// robots' `cpf-limb`), in output order.
pub const BOX_FILTERS: [FilterSpec; 4] = [
    FilterSpec::Pf,
    FilterSpec::Cpf,
    FilterSpec::CpfObject,
    FilterSpec::CpfSplit,
];

/// The box experiments' default filters: the paper's two and the authors'
/// later per-object CPF.
pub const DEFAULT_FILTERS: [FilterSpec; 3] =
    [FilterSpec::Pf, FilterSpec::Cpf, FilterSpec::CpfObject];

/// The box filter of this name, if it is one of [`BOX_FILTERS`].
pub fn box_filter(name: &str) -> Option<FilterSpec> {
    name.parse().ok().filter(|f| BOX_FILTERS.contains(f))
}

/// The experiment's grid and budget.
#[derive(Debug, Clone, PartialEq)]
pub struct BoxesConfig {
    /// Box counts; the state has 6 dimensions per box.
    pub boxes: Vec<usize>,
    /// Tracking runs per (box count, filter), each with its own seed.
    pub runs: usize,
    /// Frames of every simulated sequence (30 Hz).
    pub frames: usize,
    /// Likelihood evaluations per frame, shared equally by every filter.
    pub evals: usize,
    /// The filters compared, in output order.
    pub filters: Vec<FilterSpec>,
    /// Seed of every random draw (sequences and tracking).
    pub seed: u64,
    /// Keep every k-th pixel of the 640×480 observation.
    pub downsample: u32,
    /// Resampling scheme of every filter.
    pub scheme: Scheme,
    /// When every filter resamples after a block.
    pub criterion: Criterion,
    /// Block order of the CPFs.
    pub order: BlockOrder,
    /// Which kind of scene every sequence is (`scene_sim::Scenario`).
    pub scenario: Scenario,
    /// The simulator's least visible fraction of every box (0: off).
    pub min_visible: f64,
    /// The tracking model's knobs (process model, noise scale, occlusion
    /// chain).
    pub model: ModelSettings,
    /// Whether every filter also tracks the camera's motion, as one block
    /// shared by every box (`--camera-motion`).
    pub camera_motion: CameraMotion,
}

impl Default for BoxesConfig {
    /// The README scale: boxes 1, 3, 6, 12; 3 runs of 100 frames; 2000
    /// evaluations per frame; PF, CPF and CPF with object blocks; images
    /// downsampled by 8 (80×60); seed 0.
    fn default() -> Self {
        let tracker_default = TrackConfig::default();
        BoxesConfig {
            boxes: vec![1, 3, 6, 12],
            runs: 3,
            frames: 100,
            evals: 2000,
            filters: DEFAULT_FILTERS.to_vec(),
            seed: 0,
            downsample: 8,
            scheme: tracker_default.scheme,
            criterion: tracker_default.criterion,
            order: tracker_default.order,
            scenario: Scenario::Default,
            min_visible: SimConfig::default().min_visible,
            model: ModelSettings::default(),
            camera_motion: CameraMotion::Off,
        }
    }
}

impl BoxesConfig {
    /// The paper's grid and the authors' settings: boxes 1, 3, 6, 9, 12;
    /// 10 runs of 300 frames; resampling, block order and model as
    /// [`TrackConfig::paper`]; the other fields as in
    /// [`BoxesConfig::default`].
    pub fn paper() -> Self {
        let authors = TrackConfig::paper();
        BoxesConfig {
            boxes: vec![1, 3, 6, 9, 12],
            runs: 10,
            frames: 300,
            scheme: authors.scheme,
            criterion: authors.criterion,
            order: authors.order,
            model: ModelSettings::paper(),
            ..BoxesConfig::default()
        }
    }

    /// Checks every field; the error names the field.
    pub fn validate(&self) -> Result<(), BoxesError> {
        let bad = |field, message: String| Err(BoxesError::Invalid { field, message });
        if self.boxes.is_empty() {
            return bad("boxes", "the list is empty".into());
        }
        if self.boxes.contains(&0) {
            return bad("boxes", "box counts must be at least 1".into());
        }
        if let Some(n) = store::first_duplicate(&self.boxes) {
            return bad("boxes", format!("{n} is listed twice"));
        }
        if self.filters.is_empty() {
            return bad("filters", "the list is empty".into());
        }
        if let Some(f) = store::first_duplicate(&self.filters) {
            return bad("filters", format!("{} is listed twice", f.name()));
        }
        if self.runs == 0 {
            return bad("runs", "must be at least 1".into());
        }
        if self.frames == 0 {
            return bad("frames", "must be at least 1".into());
        }
        if self.downsample == 0 {
            return bad("downsample", "must be at least 1".into());
        }
        if self.evals == 0 {
            return bad("evals", "must be at least 1".into());
        }
        if let Err(e) = self.criterion.validate() {
            return bad("resample-when", e.to_string());
        }
        if let Err(e) = self.model.validate() {
            return bad(e.field, e.reason);
        }
        if !(0.0..=1.0).contains(&self.min_visible) {
            return bad(
                "min-visible",
                format!("must be in [0, 1], got {}", self.min_visible),
            );
        }
        for &n in &self.boxes {
            for &f in &self.filters {
                let cfg = self.track_config(f, n, 0);
                if blocks_and_particles(&cfg, n).is_err() {
                    let blocks = blocks_of(f, n);
                    return bad(
                        "evals",
                        format!(
                            "{} evaluations per frame is fewer than the {blocks} blocks of {} at {n} boxes",
                            self.evals,
                            f.name()
                        ),
                    );
                }
            }
        }
        Ok(())
    }

    /// The tracker configuration of one cell (seed derived from the
    /// experiment seed, the box count, the filter and the run).
    pub fn track_config(&self, filter: FilterSpec, boxes: usize, run: usize) -> TrackConfig {
        let (kind, blocks) = filter.kinds();
        TrackConfig {
            filter: kind,
            blocks,
            evals: self.evals,
            downsample: self.downsample,
            seed: track_seed(self.seed, boxes, filter, run),
            scheme: self.scheme,
            criterion: self.criterion,
            order: self.order,
            model: {
                let mut m = self.model.config();
                m.process.camera = self.camera_motion.process();
                m
            },
            ..TrackConfig::default()
        }
    }

    /// The simulator configuration of the sequence of `boxes` boxes.
    pub fn sim_config(&self, boxes: usize) -> SimConfig {
        SimConfig {
            boxes,
            frames: self.frames,
            seed: sequence_seed(self.seed, boxes),
            scenario: self.scenario,
            min_visible: self.min_visible,
            ..SimConfig::default()
        }
    }

    /// Number of (boxes, filter, run) cells.
    pub fn cell_count(&self) -> usize {
        self.boxes.len() * self.filters.len() * self.runs
    }
}

/// Sampling blocks of `filter` for `boxes` boxes (0 for `cpf-limb`, which
/// scenes of boxes alone refuse: it is not one of [`BOX_FILTERS`]).
pub fn blocks_of(filter: FilterSpec, boxes: usize) -> usize {
    match filter {
        FilterSpec::Pf => 1,
        FilterSpec::Cpf => NOISE_PER_BODY * boxes,
        FilterSpec::CpfSplit => 2 * boxes,
        FilterSpec::CpfObject => boxes,
        FilterSpec::CpfLimb | FilterSpec::CpfCoupled => 0,
    }
}

/// The simulator seed of the sequence of `boxes` boxes.
pub fn sequence_seed(seed: u64, boxes: usize) -> u64 {
    cpf::rng::hash2(cpf::rng::hash2(seed, 0x00B0_E5E9), boxes as u64)
}

/// The tracking seed of one cell.
pub fn track_seed(seed: u64, boxes: usize, filter: FilterSpec, run: usize) -> u64 {
    let h = cpf::rng::hash2(cpf::rng::hash2(seed, 0x0007_EAC4), boxes as u64);
    cpf::rng::hash2(cpf::rng::hash2(h, filter.seed_word()), run as u64)
}

/// One row of `summary.csv` (and the one row of a cell file): the result
/// of one (boxes, filter, run) cell ([`crate::rows`]).
pub use crate::rows::CellRow;

/// A cell file's row, field by field (in [`CSV_HEADER`] order).
type CellFields = (
    usize,
    usize,
    String,
    usize,
    usize,
    f64,
    f64,
    Option<f64>,
    Option<f64>,
    Option<f64>,
    f64,
);

/// Parses the contents of a cell file (`bytes`, read from `path`): the
/// header [`CSV_HEADER`], then one row with finite metrics.
fn parse_cell(path: &Path, bytes: &[u8]) -> Result<CellRow, BoxesError> {
    let bad = |reason: String, source: Option<csv::Error>| -> BoxesError {
        StoreError::Cell {
            path: path.to_path_buf(),
            reason,
            source,
        }
        .into()
    };
    if is_old_cell(bytes) {
        return Err(bad(
            "was written by an older version, without the visible-only columns".into(),
            None,
        ));
    }
    let mut reader = store::cell_reader(path, bytes, CSV_HEADER)?;
    let (boxes, dims, filter, blocks, run, t, r, vt, vr, lost, ms): CellFields =
        match reader.deserialize().next() {
            Some(Ok(fields)) => fields,
            Some(Err(e)) => return Err(bad(e.to_string(), Some(e))),
            None => return Err(bad("has no row after the header".into(), None)),
        };
    let Some(filter) = box_filter(&filter) else {
        return Err(bad(format!("unknown filter {filter:?}"), None));
    };
    let row = CellRow {
        key: BoxCell {
            boxes,
            dims,
            filter,
            blocks,
            run,
        },
        metrics: BoxMetrics {
            trans_rmse_mm: t,
            rot_rmse_deg: r,
            visible_trans_rmse_mm: vt,
            visible_rot_rmse_deg: vr,
            lost_share: lost,
            ms_per_frame: ms,
        },
    };
    if !row.metrics.is_finite() {
        return Err(bad("a metric is not a finite number".into(), None));
    }
    Ok(row)
}

/// The file name of a cell under `DIR/cells/`.
pub fn cell_file_name(boxes: usize, filter: FilterSpec, run: usize) -> String {
    format!("{boxes}boxes_{}_run{run}.csv", filter.name())
}

/// The directory of the sequence of `boxes` boxes under the output directory.
pub fn sequence_dir(out: &Path, boxes: usize) -> PathBuf {
    out.join("sequences").join(format!("{boxes}boxes"))
}

/// What [`run`] (or [`run_mode`]) did.
#[derive(Debug, Clone)]
pub struct BoxesOutcome {
    /// Every cell, in grid order (boxes, then filter, then run); for a
    /// shard, only the cells it owns.
    pub rows: Vec<CellRow>,
    /// Cells tracked in this call.
    pub computed: usize,
    /// Cells read back from `DIR/cells/` (finished by an earlier call).
    pub skipped: usize,
    /// Sequences simulated in this call.
    pub simulated: usize,
    /// Finished sequences found on disk and reused.
    pub reused_sequences: usize,
    /// Missing cells left to the other shards (0 unless a shard).
    pub left_to_others: usize,
    /// The files written by [`write_outputs`] (none for a shard).
    pub written: Vec<PathBuf>,
}

/// The on-disk form of the parameters (`DIR/params.ron`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParamsFile {
    boxes: Vec<usize>,
    runs: usize,
    frames: usize,
    evals: usize,
    filters: Vec<String>,
    seed: u64,
    downsample: u32,
    /// Absent in stores written before the flag existed: the default.
    #[serde(default = "default_scheme")]
    scheme: String,
    #[serde(default = "default_criterion")]
    resample_when: String,
    #[serde(default = "default_order")]
    order: String,
    #[serde(default = "default_scenario")]
    scenario: String,
    #[serde(default = "default_min_visible")]
    min_visible: f64,
    #[serde(default = "store::legacy::process")]
    process: String,
    #[serde(default = "store::legacy::noise_scale")]
    noise_scale: f64,
    #[serde(default = "store::legacy::p_occlude")]
    p_occlude: f64,
    #[serde(default = "store::legacy::p_stay_occluded")]
    p_stay_occluded: f64,
    #[serde(default = "default_camera_motion")]
    camera_motion: String,
}

fn default_camera_motion() -> String {
    CameraMotion::Off.to_string()
}

fn default_scenario() -> String {
    Scenario::Default.to_string()
}

fn default_min_visible() -> f64 {
    SimConfig::default().min_visible
}

fn default_scheme() -> String {
    "multinomial".into()
}

fn default_criterion() -> String {
    "kl:2".into()
}

fn default_order() -> String {
    "fixed".into()
}

impl ParamsFile {
    fn of(cfg: &BoxesConfig) -> Self {
        ParamsFile {
            boxes: cfg.boxes.clone(),
            runs: cfg.runs,
            frames: cfg.frames,
            evals: cfg.evals,
            filters: cfg.filters.iter().map(|f| f.name().to_string()).collect(),
            seed: cfg.seed,
            downsample: cfg.downsample,
            scheme: cfg.scheme.to_string(),
            resample_when: cfg.criterion.to_string(),
            order: cfg.order.to_string(),
            scenario: cfg.scenario.to_string(),
            min_visible: cfg.min_visible,
            process: cfg.model.process.to_string(),
            noise_scale: cfg.model.noise_scale,
            p_occlude: cfg.model.p_occlude,
            p_stay_occluded: cfg.model.p_stay_occluded,
            camera_motion: cfg.camera_motion.to_string(),
        }
    }
}

impl Record for ParamsFile {
    fn fields(&self) -> Vec<(&'static str, String)> {
        vec![
            ("boxes", store::list(&self.boxes)),
            ("runs", self.runs.to_string()),
            ("frames", self.frames.to_string()),
            ("evals", self.evals.to_string()),
            ("filters", self.filters.join(",")),
            ("seed", self.seed.to_string()),
            ("downsample", self.downsample.to_string()),
            ("scheme", self.scheme.clone()),
            ("resample-when", self.resample_when.clone()),
            ("order", self.order.clone()),
            ("scenario", self.scenario.clone()),
            ("min-visible", self.min_visible.to_string()),
            ("process", self.process.clone()),
            ("noise-scale", self.noise_scale.to_string()),
            ("p-occlude", self.p_occlude.to_string()),
            ("p-stay-occluded", self.p_stay_occluded.to_string()),
            ("camera-motion", self.camera_motion.clone()),
        ]
    }
}

/// Writes `bytes` to `path` atomically ([`depth_render::atomic`]).
fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), BoxesError> {
    Ok(store::write_atomic(path, bytes)?)
}

/// The store in `out`: `params.ron`, the leftovers `cells/` and
/// `sequences/`, and the summaries.
fn store_in(out: &Path) -> Store<'_> {
    Store {
        dir: out,
        experiment: "boxes",
        leftovers: &["cells", "sequences"],
        outputs: &OUTPUT_FILES,
    }
}
/// A cell file under `cells` with the header of an older version, if any.
fn old_cell(cells: &Path) -> Option<PathBuf> {
    std::fs::read_dir(cells)
        .ok()?
        .flatten()
        .map(|e| e.path())
        .find(|p| std::fs::read(p).is_ok_and(|b| is_old_cell(&b)))
}

/// Loads the finished sequence in `dir` if it matches `sim`, else `None`.
fn existing_sequence(dir: &Path, sim: &SimConfig) -> Option<Sequence> {
    if !dir.join(SEQUENCE_FILE).is_file() {
        return None;
    }
    let seq = Sequence::load(dir).ok()?;
    let ok = seq.frame_count() == sim.frames
        && seq.objects().len() == sim.boxes
        && seq.ground_truth().is_some()
        && *seq.camera() == sim.camera;
    ok.then_some(seq)
}

/// Runs the whole grid into `out` (see the module docs), resuming an
/// earlier run with the same configuration, and writes the outputs: the
/// one-process run, [`run_mode`] with [`Mode::All`].
///
/// `progress` is one bar for the whole grid, counted in frames (each
/// simulated sequence counts its frames once, each tracked cell its
/// frames); its message names the current cell. Pass
/// [`ProgressBar::hidden`] for none.
pub fn run(
    cfg: &BoxesConfig,
    out: &Path,
    force: bool,
    progress: &ProgressBar,
) -> Result<BoxesOutcome, BoxesError> {
    run_mode(cfg, out, Mode::All, force, progress)
}

/// The index of a cell in grid order (see the module docs), which decides
/// the shard that owns it.
pub fn cell_index(cfg: &BoxesConfig, box_index: usize, filter_index: usize, run: usize) -> usize {
    (box_index * cfg.filters.len() + filter_index) * cfg.runs + run
}

/// Runs the grid into `out` as `mode` asks (see the module docs and
/// [`experiments::run`]): every missing cell and the outputs
/// ([`Mode::All`], as [`run`]); only a shard's missing cells and no outputs
/// ([`Mode::Shard`]); or only the outputs, from the cells present
/// ([`Mode::Merge`]: an error naming how many cells are missing, and
/// writing nothing, unless all are there). `force` is refused with a shard
/// (another shard may be using the store) and with a merge.
pub fn run_mode(
    cfg: &BoxesConfig,
    out: &Path,
    mode: Mode,
    force: bool,
    progress: &ProgressBar,
) -> Result<BoxesOutcome, BoxesError> {
    let exp = BoxesExperiment::new(cfg.clone())?;
    let outcome = experiments::run(&exp, out, mode, force, progress)?;
    Ok(BoxesOutcome {
        rows: outcome.cells,
        computed: outcome.computed,
        skipped: outcome.skipped,
        simulated: exp.simulated.load(Ordering::Relaxed),
        reused_sequences: exp.reused.load(Ordering::Relaxed),
        left_to_others: outcome.left_to_others,
        written: outcome.summary.unwrap_or_default(),
    })
}

/// One cell of the grid: (box count, filter, run), with the box count's
/// index in [`BoxesConfig::boxes`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CellKey {
    /// The box count's index in [`BoxesConfig::boxes`].
    pub box_index: usize,
    /// Box count.
    pub boxes: usize,
    /// The filter.
    pub filter: FilterSpec,
    /// Run index.
    pub run: usize,
}

/// The box experiment as an [`Experiment`]: a validated configuration,
/// where its sequences live, and the sequence its cells share (simulated
/// or loaded once per box count, kept while its cells are tracked).
#[derive(Debug)]
pub struct BoxesExperiment {
    cfg: BoxesConfig,
    /// Where `sequences/<n>boxes` lives; `None`: in the store itself.
    sequences: Option<PathBuf>,
    /// The sequence of the current box count (shared by the experiments of
    /// one family, see [`BoxesExperiment::sharing`]).
    sequence: Arc<Shared<PathBuf, Sequence>>,
    /// Sequences simulated so far.
    pub simulated: AtomicUsize,
    /// Finished sequences found on disk so far.
    pub reused: AtomicUsize,
}

impl BoxesExperiment {
    /// The experiment of `cfg` (validated), its sequences in its store.
    pub fn new(cfg: BoxesConfig) -> Result<BoxesExperiment, BoxesError> {
        cfg.validate()?;
        Ok(BoxesExperiment {
            cfg,
            sequences: None,
            sequence: Arc::default(),
            simulated: AtomicUsize::new(0),
            reused: AtomicUsize::new(0),
        })
    }

    /// The experiment of `cfg` with its sequences under `sequences`
    /// (`sequences/sequences/<n>boxes`) instead of its store (`None`: in its
    /// store), so that several experiments on the same scenes (the
    /// ablation's variants) simulate each scene once; `shared` is the
    /// in-memory slot the experiments of one family share, so that they
    /// hold one sequence at a time between them. A sequence found there is
    /// used if it matches; `force` does not delete it.
    pub fn sharing(
        cfg: BoxesConfig,
        sequences: Option<PathBuf>,
        shared: Arc<Shared<PathBuf, Sequence>>,
    ) -> Result<BoxesExperiment, BoxesError> {
        Ok(BoxesExperiment {
            sequences,
            sequence: shared,
            ..BoxesExperiment::new(cfg)?
        })
    }

    /// The configuration.
    pub fn config(&self) -> &BoxesConfig {
        &self.cfg
    }

    /// The directory of the sequence of `boxes` boxes for the store `out`.
    fn sequence_dir(&self, out: &Path, boxes: usize) -> PathBuf {
        sequence_dir(self.sequences.as_deref().unwrap_or(out), boxes)
    }

    /// The sequence of `boxes` boxes: kept in memory, found on disk, or
    /// simulated (see [`obtain_sequence`]); the frames count on `progress`
    /// unless it was in memory.
    fn sequence(
        &self,
        out: &Path,
        boxes: usize,
        progress: &ProgressBar,
    ) -> Result<Arc<Sequence>, BoxesError> {
        let dir = self.sequence_dir(out, boxes);
        self.sequence.get_or_try_build(&dir, || {
            progress.set_message(format!("simulating {boxes} boxes"));
            let seq = match obtain_sequence(&self.cfg.sim_config(boxes), &dir)? {
                Published::Built(seq) => {
                    self.simulated.fetch_add(1, Ordering::Relaxed);
                    seq
                }
                Published::Found(seq) => {
                    self.reused.fetch_add(1, Ordering::Relaxed);
                    seq
                }
            };
            progress.inc(self.cfg.frames as u64);
            Ok(seq)
        })
    }
}

/// Sets `progress` up for `cells` cells of `frames` frames that need
/// `sequences` sequences (each counts its frames once).
fn count_frames(progress: &ProgressBar, cells: usize, sequences: usize, frames: usize) {
    progress.set_length(((cells + sequences) * frames) as u64);
    progress.set_position(0);
}

impl Experiment for BoxesExperiment {
    type Params = ParamsFile;
    type Key = CellKey;
    type Cell = CellRow;
    type Summary = Vec<PathBuf>;
    type Error = BoxesError;

    fn store<'a>(&'a self, out: &'a Path) -> Store<'a> {
        store_in(out)
    }

    fn params(&self) -> ParamsFile {
        ParamsFile::of(&self.cfg)
    }

    fn cells(&self) -> Vec<CellKey> {
        let cfg = &self.cfg;
        let mut keys = Vec::with_capacity(cfg.cell_count());
        for (box_index, &boxes) in cfg.boxes.iter().enumerate() {
            for &filter in &cfg.filters {
                for run in 0..cfg.runs {
                    keys.push(CellKey {
                        box_index,
                        boxes,
                        filter,
                        run,
                    });
                }
            }
        }
        keys
    }

    fn cell_path(&self, out: &Path, k: &CellKey) -> PathBuf {
        out.join("cells")
            .join(cell_file_name(k.boxes, k.filter, k.run))
    }

    /// Checks `DIR/params.ron` against the configuration and writes it if
    /// missing or different ([`Store::prepare`]); cells of an older version
    /// (without the visible-only columns) are refused, or with `force`
    /// deleted with the rest of the store. Safe for several shards at once.
    fn prepare(&self, out: &Path, mode: Mode, force: bool) -> Result<(), BoxesError> {
        let store = store_in(out);
        if mode != Mode::Merge
            && let Some(old) = old_cell(&out.join("cells"))
        {
            if !force {
                return Err(StoreError::BadFile {
                    path: old,
                    message: "was written by an older version, without the visible-only columns \
                              (use --force to start over, or another --out)"
                        .into(),
                }
                .into());
            }
            store.remove_leftovers()?;
            store.remove_outputs()?;
        }
        experiments::prepare_store(&store, &self.params(), &out.join("cells"), mode, force)?;
        Ok(())
    }

    /// Parses a finished cell file, checking it belongs to this cell.
    fn decode(&self, path: &Path, bytes: &[u8], k: &CellKey) -> Result<CellRow, BoxesError> {
        let row = parse_cell(path, bytes)?;
        let (boxes, filter, run) = (k.boxes, k.filter, k.run);
        let have = &row.key;
        if (have.boxes, have.filter, have.run) != (boxes, filter, run)
            || have.dims != NOISE_PER_BODY * boxes
            || have.blocks != blocks_of(filter, boxes)
        {
            return Err(StoreError::Cell {
                path: path.to_path_buf(),
                reason: format!(
                    "holds the cell ({} boxes, {}, run {}), not ({boxes} boxes, {}, run {run})",
                    have.boxes,
                    have.filter.name(),
                    have.run,
                    filter.name()
                ),
                source: None,
            }
            .into());
        }
        Ok(row)
    }

    fn encode(&self, path: &Path, _: &CellKey, row: &CellRow) -> Result<Vec<u8>, BoxesError> {
        csv_io::to_csv([row]).map_err(|e| cell_error(path, e))
    }

    fn compute(
        &self,
        out: &Path,
        k: &CellKey,
        progress: &ProgressBar,
    ) -> Result<CellRow, BoxesError> {
        let seq = self.sequence(out, k.boxes, progress)?;
        progress.set_message(format!(
            "{} boxes, {}, run {}/{}",
            k.boxes,
            k.filter.name(),
            k.run + 1,
            self.cfg.runs
        ));
        track_cell(&self.cfg, &seq, k.boxes, k.filter, k.run, progress)
    }

    fn summarise(&self, out: &Path, rows: &[CellRow]) -> Result<Vec<PathBuf>, BoxesError> {
        write_outputs(&self.cfg, rows, out)
    }

    /// One bar for the grid, counted in frames: each cell's, and each
    /// sequence it needs once.
    fn plan(&self, todo: &[&CellKey], progress: &ProgressBar) {
        let mut seqs: Vec<usize> = todo.iter().map(|k| k.boxes).collect();
        seqs.sort_unstable();
        seqs.dedup();
        count_frames(progress, todo.len(), seqs.len(), self.cfg.frames);
    }

    /// A shard starts at its own box count, so that shards starting
    /// together mostly simulate different sequences (the results do not
    /// depend on the order: every cell has its own seed).
    fn schedule(&self, keys: &[CellKey], todo: &mut [usize], mode: Mode) {
        let n = self.cfg.boxes.len();
        let first = match mode {
            Mode::Shard(s) => (s.index() - 1) % n,
            _ => 0,
        };
        todo.sort_by_key(|&i| ((keys[i].box_index + n - first) % n, i));
    }
}

/// A cell that cannot be serialised.
fn cell_error(path: &Path, e: csv::Error) -> BoxesError {
    StoreError::Cell {
        path: path.to_path_buf(),
        reason: e.to_string(),
        source: Some(e),
    }
    .into()
}

/// A study made of several box experiments (the ablation's variants, the
/// block-order study's orders): what it labels each member with, how it
/// names a member's errors, its row for each cell and its own summary of
/// those rows. [`BoxesFamily`] runs it as one [`Experiment`].
pub trait BoxesStudy: Sync {
    /// What names a member (e.g. scenario and variant).
    type Label: Sync;
    /// A row of the study's `summary.csv`.
    type Row;
    /// The study's error.
    type Error: From<StoreError> + From<ShardError> + From<Incomplete> + Send;

    /// The study's subcommand (e.g. `ablation`).
    const NAME: &'static str;
    /// The summary files the study writes into its output directory.
    const OUTPUTS: &'static [&'static str];

    /// A member's error, naming the member.
    fn member_error(label: &Self::Label, source: BoxesError) -> Self::Error;

    /// The progress bar's prefix while member `index` of `count` runs.
    fn prefix(label: &Self::Label, index: usize, count: usize) -> String;

    /// The study's row of the cell `cell` of the member `label`.
    fn row(label: &Self::Label, cell: &CellRow) -> Self::Row;

    /// Writes the study's summary into `out` from every row (members in
    /// order, each with its cells in grid order); returns the files.
    fn write_outputs(&self, out: &Path, rows: &[Self::Row]) -> Result<Vec<PathBuf>, Self::Error>;
}

/// A [`BoxesStudy`] run as one [`Experiment`]: each member a box experiment
/// in its own store, the cells numbered member by member, members' sequences
/// shared where they live in one directory ([`BoxesExperiment::sharing`]).
/// The summary writes every member's own summary into its store, then the
/// study's.
#[derive(Debug)]
pub struct BoxesFamily<S: BoxesStudy> {
    /// The study.
    pub study: S,
    /// The members: label, store directory and experiment.
    pub members: Vec<(S::Label, PathBuf, BoxesExperiment)>,
}

/// The record of a [`BoxesFamily`]: none of its own (every member keeps
/// its own `params.ron`).
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct NoRecord;

impl Record for NoRecord {
    fn fields(&self) -> Vec<(&'static str, String)> {
        Vec::new()
    }
}

impl<S: BoxesStudy> BoxesFamily<S> {
    fn member(&self, m: usize) -> &(S::Label, PathBuf, BoxesExperiment) {
        &self.members[m]
    }

    fn wrap<T>(&self, m: usize, r: Result<T, BoxesError>) -> Result<T, S::Error> {
        r.map_err(|e| S::member_error(&self.members[m].0, e))
    }
}

impl<S: BoxesStudy> Experiment for BoxesFamily<S> {
    type Params = NoRecord;
    type Key = (usize, CellKey);
    type Cell = CellRow;
    /// The study's rows and the files written.
    type Summary = (Vec<S::Row>, Vec<PathBuf>);
    type Error = S::Error;

    fn store<'a>(&'a self, out: &'a Path) -> Store<'a> {
        Store {
            dir: out,
            experiment: S::NAME,
            leftovers: &[],
            outputs: S::OUTPUTS,
        }
    }

    fn params(&self) -> NoRecord {
        NoRecord
    }

    fn cells(&self) -> Vec<(usize, CellKey)> {
        self.members
            .iter()
            .enumerate()
            .flat_map(|(m, (_, _, exp))| exp.cells().into_iter().map(move |k| (m, k)))
            .collect()
    }

    fn cells_dir(&self, out: &Path) -> PathBuf {
        out.to_path_buf()
    }

    fn cell_path(&self, _: &Path, (m, k): &(usize, CellKey)) -> PathBuf {
        let (_, dir, exp) = self.member(*m);
        exp.cell_path(dir, k)
    }

    /// Prepares every member's store.
    fn prepare(&self, _: &Path, mode: Mode, force: bool) -> Result<(), S::Error> {
        for (m, (_, dir, exp)) in self.members.iter().enumerate() {
            self.wrap(m, exp.prepare(dir, mode, force))?;
        }
        Ok(())
    }

    fn decode(
        &self,
        path: &Path,
        bytes: &[u8],
        (m, k): &(usize, CellKey),
    ) -> Result<CellRow, S::Error> {
        self.wrap(*m, self.member(*m).2.decode(path, bytes, k))
    }

    fn encode(
        &self,
        path: &Path,
        (m, k): &(usize, CellKey),
        row: &CellRow,
    ) -> Result<Vec<u8>, S::Error> {
        self.wrap(*m, self.member(*m).2.encode(path, k, row))
    }

    fn compute(
        &self,
        _: &Path,
        (m, k): &(usize, CellKey),
        progress: &ProgressBar,
    ) -> Result<CellRow, S::Error> {
        let (label, dir, exp) = self.member(*m);
        progress.set_prefix(S::prefix(label, *m, self.members.len()));
        self.wrap(*m, exp.compute(dir, k, progress))
    }

    fn summarise(&self, out: &Path, cells: &[CellRow]) -> Result<Self::Summary, S::Error> {
        let mut rest = cells;
        let mut rows = Vec::with_capacity(cells.len());
        for (m, (label, dir, exp)) in self.members.iter().enumerate() {
            let (mine, others) = rest.split_at(exp.cfg.cell_count().min(rest.len()));
            self.wrap(m, exp.summarise(dir, mine))?;
            rows.extend(mine.iter().map(|c| S::row(label, c)));
            rest = others;
        }
        let written = self.study.write_outputs(out, &rows)?;
        Ok((rows, written))
    }

    /// One bar for every member, counted in frames: each cell's, and each
    /// sequence it needs once.
    fn plan(&self, todo: &[&(usize, CellKey)], progress: &ProgressBar) {
        let mut seqs: Vec<PathBuf> = todo
            .iter()
            .map(|(m, k)| {
                let (_, dir, exp) = self.member(*m);
                exp.sequence_dir(dir, k.boxes)
            })
            .collect();
        seqs.sort_unstable();
        seqs.dedup();
        let frames = self.members.first().map_or(0, |(_, _, exp)| exp.cfg.frames);
        count_frames(progress, todo.len(), seqs.len(), frames);
    }
}

/// The finished sequence in `dir` if it matches `sim`, else one simulated
/// into a temporary directory beside it and renamed into place (if another
/// process finishes first, its sequence is used and this one dropped).
fn obtain_sequence(sim: &SimConfig, dir: &Path) -> Result<Published<Sequence>, BoxesError> {
    shard::build_dir_atomically(
        dir,
        |d| existing_sequence(d, sim),
        |tmp| {
            simulate_sequence(sim, tmp, &|_, _| {})
                .map(drop)
                .map_err(|source| BoxesError::Simulate {
                    boxes: sim.boxes,
                    source,
                })
        },
        |path, source| io_err(path)(source),
    )
}

/// Tracks one cell.
fn track_cell(
    cfg: &BoxesConfig,
    seq: &Sequence,
    boxes: usize,
    filter: FilterSpec,
    run: usize,
    progress: &ProgressBar,
) -> Result<CellRow, BoxesError> {
    let tc = cfg.track_config(filter, boxes, run);
    let wrap = |source| BoxesError::Track {
        boxes,
        filter: filter.name(),
        run,
        source,
    };
    let result = track_sequence(seq, &tc, &mut |_, _| progress.inc(1)).map_err(wrap)?;
    let metrics = result
        .metrics
        .as_ref()
        .ok_or_else(|| wrap(TrackError::input("sequence", "has no ground truth")))?;
    Ok(CellRow {
        key: BoxCell {
            boxes,
            dims: NOISE_PER_BODY * boxes,
            filter,
            blocks: result.blocks,
            run,
        },
        metrics: BoxMetrics::of(metrics, result.ms_per_frame()),
    })
}

/// Mean and sample standard deviation over the runs of one (boxes, filter).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aggregate {
    /// Box count.
    pub boxes: usize,
    /// The filter.
    pub filter: FilterSpec,
    /// Sampling blocks.
    pub blocks: usize,
    /// Particles (evals / blocks).
    pub particles: usize,
    /// Translation RMSE over runs, mm.
    pub trans_mm: ErrorStats,
    /// Rotation RMSE over runs, degrees.
    pub rot_deg: ErrorStats,
    /// Visible-only translation RMSE over the runs that have it, mm.
    pub visible_trans_mm: Option<ErrorStats>,
    /// Visible-only rotation RMSE over the runs that have it, degrees.
    pub visible_rot_deg: Option<ErrorStats>,
    /// Lost share over the runs that have it.
    pub lost_share: Option<ErrorStats>,
    /// Mean tracking time per frame, ms.
    pub ms_per_frame: f64,
    /// Runs aggregated.
    pub runs: usize,
}

/// Aggregates `rows` per (boxes, filter), in `cfg` order.
pub fn aggregate(cfg: &BoxesConfig, rows: &[CellRow]) -> Vec<Aggregate> {
    let mut out = Vec::new();
    for &n in &cfg.boxes {
        for &f in &cfg.filters {
            let cell: Vec<&CellRow> = rows
                .iter()
                .filter(|r| r.key.boxes == n && r.key.filter == f)
                .collect();
            if cell.is_empty() {
                continue;
            }
            let t: Vec<f64> = cell.iter().map(|r| r.metrics.trans_rmse_mm).collect();
            let a: Vec<f64> = cell.iter().map(|r| r.metrics.rot_rmse_deg).collect();
            let ms = cell.iter().map(|r| r.metrics.ms_per_frame).sum::<f64>() / cell.len() as f64;
            let particles = blocks_and_particles(&cfg.track_config(f, n, 0), n)
                .map(|(_, p)| p)
                .unwrap_or(0);
            out.push(Aggregate {
                boxes: n,
                filter: f,
                blocks: cell[0].key.blocks,
                particles,
                trans_mm: linear_gaussian::stats(&t),
                rot_deg: linear_gaussian::stats(&a),
                visible_trans_mm: optional_stats(
                    cell.iter().map(|r| r.metrics.visible_trans_rmse_mm),
                ),
                visible_rot_deg: optional_stats(
                    cell.iter().map(|r| r.metrics.visible_rot_rmse_deg),
                ),
                lost_share: optional_stats(cell.iter().map(|r| r.metrics.lost_share)),
                ms_per_frame: ms,
                runs: cell.len(),
            });
        }
    }
    out
}

/// Mean and std of the values present (`None` when none is).
pub fn optional_stats(values: impl Iterator<Item = Option<f64>>) -> Option<ErrorStats> {
    let v: Vec<f64> = values.flatten().collect();
    (!v.is_empty()).then(|| linear_gaussian::stats(&v))
}

/// `mean ± std` with `digits` decimals, or `–` for none.
pub fn fmt_stats(s: Option<ErrorStats>, digits: usize, factor: f64) -> String {
    match s {
        Some(s) => format!(
            "{:.*} ± {:.*}",
            digits,
            s.mean * factor,
            digits,
            s.std * factor
        ),
        None => "–".into(),
    }
}

/// The contents of `summary.md`: the configuration, then a Markdown table of
/// mean ± std over runs per (boxes, filter).
pub fn summary_md(cfg: &BoxesConfig, rows: &[CellRow]) -> String {
    let filters: Vec<&str> = cfg.filters.iter().map(|f| f.name()).collect();
    let boxes: Vec<String> = cfg.boxes.iter().map(|b| b.to_string()).collect();
    let mut s = format!(
        "Box experiment: boxes {}, {} runs per cell, {} frames per sequence, {} likelihood evaluations per frame, \
         filters {}, observation downsampled by {}, seed {}. RMSE is over every frame and box of a run; \
         mean ± sample std over runs. ms/frame is the tracker's own time (machine-dependent).\n\n",
        boxes.join(", "),
        cfg.runs,
        cfg.frames,
        cfg.evals,
        filters.join(", "),
        cfg.downsample,
        cfg.seed
    );
    s += "| boxes | dims | filter | blocks | particles | translation RMSE (mm) | rotation RMSE (deg) | where ≥ 30 % visible (mm) | (deg) | lost (%) | ms/frame |\n";
    s += "|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|\n";
    for a in aggregate(cfg, rows) {
        s += &format!(
            "| {} | {} | {} | {} | {} | {:.2} ± {:.2} | {:.2} ± {:.2} | {} | {} | {} | {:.1} |\n",
            a.boxes,
            NOISE_PER_BODY * a.boxes,
            a.filter.name(),
            a.blocks,
            a.particles,
            a.trans_mm.mean,
            a.trans_mm.std,
            a.rot_deg.mean,
            a.rot_deg.std,
            fmt_stats(a.visible_trans_mm, 2, 1.0),
            fmt_stats(a.visible_rot_deg, 2, 1.0),
            fmt_stats(a.lost_share, 1, 100.0),
            a.ms_per_frame
        );
    }
    s += "\nLost: the share of box-frames at least 50 % visible whose estimate is more than 30 mm off. \
          Visibility is measured by rendering the ground truth with and without the other boxes.\n";
    s
}

/// Draws `rmse_vs_dims.png`: translation (left) and rotation (right) RMSE,
/// mean ± std over runs, against the state dimension, one line per filter.
pub fn plot_rmse_vs_dims(
    cfg: &BoxesConfig,
    rows: &[CellRow],
    path: &Path,
) -> Result<(), BoxesError> {
    let agg = aggregate(cfg, rows);
    let x: Vec<f64> = cfg
        .boxes
        .iter()
        .map(|&n| (NOISE_PER_BODY * n) as f64)
        .collect();
    let lines = filter_lines(
        &cfg.filters,
        cfg.boxes.len(),
        ErrorStats::MISSING,
        |f, i| {
            agg.iter()
                .find(|a| a.boxes == cfg.boxes[i] && a.filter == f)
                .map(|a| ErrorStats::pair(a.trans_mm, a.rot_deg))
        },
    );
    let text = TransRotText {
        titles: [
            format!("Translation RMSE, {} evals/frame", cfg.evals),
            format!("Rotation RMSE, {} evals/frame", cfg.evals),
        ],
        x_label: "state dimensions (6 x boxes)".into(),
        y_labels: [
            "translation RMSE (mm), mean ± std".into(),
            "rotation RMSE (deg), mean ± std".into(),
        ],
    };
    plot::trans_rot_plot(path, text, x, &lines)?;
    Ok(())
}

/// The lines of a [`plot::trans_rot_plot`], one per filter (named as the
/// filter): at each of the `positions` x positions the point `point` gives
/// for (filter, position), or `missing` where it gives none.
pub(crate) fn filter_lines(
    filters: &[FilterSpec],
    positions: usize,
    missing: [(f64, f64); 2],
    point: impl Fn(FilterSpec, usize) -> Option<[(f64, f64); 2]>,
) -> Vec<TransRotLine> {
    filters
        .iter()
        .map(|&f| {
            let points = (0..positions)
                .map(|i| point(f, i).unwrap_or(missing))
                .collect();
            (f.name().to_string(), points)
        })
        .collect()
}

/// Writes `summary.csv`, `summary.md` and `rmse_vs_dims.png` into `out`;
/// returns their paths.
pub fn write_outputs(
    cfg: &BoxesConfig,
    rows: &[CellRow],
    out: &Path,
) -> Result<Vec<PathBuf>, BoxesError> {
    std::fs::create_dir_all(out).map_err(io_err(out))?;
    let csv_path = out.join(OUTPUT_FILES[0]);
    csv_io::write_csv(&csv_path, rows).map_err(io_err(&csv_path))?;
    write_atomic(&out.join(OUTPUT_FILES[1]), summary_md(cfg, rows).as_bytes())?;
    plot_rmse_vs_dims(cfg, rows, &out.join(OUTPUT_FILES[2]))?;
    Ok(OUTPUT_FILES.iter().map(|n| out.join(n)).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny() -> BoxesConfig {
        BoxesConfig {
            boxes: vec![1, 2],
            runs: 1,
            frames: 3,
            evals: 60,
            filters: DEFAULT_FILTERS.to_vec(),
            seed: 5,
            downsample: 16,
            ..BoxesConfig::default()
        }
    }

    #[test]
    fn validation_names_the_field() {
        let field = |c: BoxesConfig| match c.validate() {
            Err(BoxesError::Invalid { field, .. }) => field,
            other => panic!("expected an error, got {other:?}"),
        };
        let base = BoxesConfig::default();
        assert!(base.validate().is_ok());
        assert!(BoxesConfig::paper().validate().is_ok());
        assert_eq!(
            field(BoxesConfig {
                boxes: vec![],
                ..base.clone()
            }),
            "boxes"
        );
        assert_eq!(
            field(BoxesConfig {
                boxes: vec![1, 0],
                ..base.clone()
            }),
            "boxes"
        );
        assert_eq!(
            field(BoxesConfig {
                boxes: vec![2, 2],
                ..base.clone()
            }),
            "boxes"
        );
        assert_eq!(
            field(BoxesConfig {
                filters: vec![],
                ..base.clone()
            }),
            "filters"
        );
        assert_eq!(
            field(BoxesConfig {
                runs: 0,
                ..base.clone()
            }),
            "runs"
        );
        assert_eq!(
            field(BoxesConfig {
                frames: 0,
                ..base.clone()
            }),
            "frames"
        );
        assert_eq!(
            field(BoxesConfig {
                downsample: 0,
                ..base.clone()
            }),
            "downsample"
        );
        // 12 boxes need 72 blocks for the per-coordinate CPF.
        assert_eq!(
            field(BoxesConfig {
                evals: 71,
                ..base.clone()
            }),
            "evals"
        );
        assert!(
            BoxesConfig {
                evals: 72,
                ..base.clone()
            }
            .validate()
            .is_ok()
        );
        // ... but only 12 with object blocks.
        let obj = BoxesConfig {
            evals: 12,
            filters: vec![FilterSpec::Pf, FilterSpec::CpfObject],
            ..base
        };
        assert!(obj.validate().is_ok());
    }

    #[test]
    fn csv_rows_round_trip_and_budgets_match_the_paper() {
        let row = CellRow {
            key: BoxCell {
                boxes: 12,
                dims: 72,
                filter: FilterSpec::CpfObject,
                blocks: 12,
                run: 2,
            },
            metrics: BoxMetrics {
                trans_rmse_mm: 3.25,
                rot_rmse_deg: 1.5,
                visible_trans_rmse_mm: Some(3.0),
                visible_rot_rmse_deg: None,
                lost_share: Some(0.125),
                ms_per_frame: 4.0,
            },
        };
        let bytes = csv_io::to_csv([&row]).unwrap();
        assert_eq!(
            String::from_utf8(bytes.clone()).unwrap(),
            format!("{CSV_HEADER}\n12,72,cpf-object,12,2,3.2500,1.5000,3.0000,,0.1250,4.000\n")
        );
        let p = Path::new("cells/x.csv");
        assert_eq!(parse_cell(p, &bytes).unwrap(), row);
        let parse = |body: &str| parse_cell(p, format!("{CSV_HEADER}\n{body}\n").as_bytes());
        for (body, want) in [
            ("1,6,pf,1,0,nan,1,,,,1", "a metric is not a finite number"),
            (
                "1,6,pf,1,0,1,1,1,inf,0,1",
                "a metric is not a finite number",
            ),
            ("1,6,kf,1,0,1,1,,,,1", "unknown filter \"kf\""),
            ("1,6,pf,1,0,1,1", "found record with 7 fields"),
            ("1,6,pf,1,0,x,1,,,,1", "field 5"),
        ] {
            let e = parse(body).unwrap_err().to_string();
            assert!(
                e.starts_with("cells/x.csv: ")
                    && e.contains(want)
                    && e.ends_with("(delete it to recompute the cell)"),
                "{body}: {e}"
            );
        }
        let e = parse_cell(p, b"boxes,dims\n1,6\n").unwrap_err().to_string();
        assert!(e.contains("the first line is not the header"), "{e}");
        let e = parse_cell(p, format!("{CSV_HEADER}\n").as_bytes())
            .unwrap_err()
            .to_string();
        assert!(e.contains("no row after the header"), "{e}");
        let cfg = BoxesConfig::default();
        let particles = |f, n| {
            blocks_and_particles(&cfg.track_config(f, n, 0), n)
                .unwrap()
                .1
        };
        assert_eq!(particles(FilterSpec::Pf, 12), 2000);
        assert_eq!(particles(FilterSpec::Cpf, 1), 333);
        assert_eq!(particles(FilterSpec::Cpf, 12), 27);
        assert_eq!(particles(FilterSpec::CpfObject, 12), 166);
        // Seeds differ between runs, filters and box counts.
        let s = |n, f, r| track_seed(0, n, f, r);
        assert_ne!(s(1, FilterSpec::Pf, 0), s(1, FilterSpec::Pf, 1));
        assert_ne!(s(1, FilterSpec::Pf, 0), s(1, FilterSpec::Cpf, 0));
        assert_ne!(s(1, FilterSpec::Pf, 0), s(2, FilterSpec::Pf, 0));
        assert_ne!(sequence_seed(0, 1), sequence_seed(0, 2));
    }

    #[test]
    fn runs_resumes_and_refuses_other_parameters() {
        let dir = tempfile::tempdir().unwrap();
        let cfg = tiny();
        let hidden = ProgressBar::hidden();
        let a = run(&cfg, dir.path(), false, &hidden).unwrap();
        assert_eq!((a.computed, a.skipped, a.simulated), (6, 0, 2));
        assert_eq!(a.rows.len(), 6);
        for r in &a.rows {
            assert_eq!(r.key.dims, 6 * r.key.boxes);
            assert_eq!(r.key.blocks, blocks_of(r.key.filter, r.key.boxes));
            let t = r.metrics.trans_rmse_mm;
            assert!(t.is_finite() && t >= 0.0);
        }
        for name in OUTPUT_FILES {
            assert!(dir.path().join(name).is_file(), "{name}");
        }
        let img = image::open(dir.path().join("rmse_vs_dims.png")).unwrap();
        assert_eq!((img.width(), img.height()), (1440, 520));
        // Rerun: nothing recomputed, same rows.
        let b = run(&cfg, dir.path(), false, &hidden).unwrap();
        assert_eq!((b.computed, b.skipped, b.simulated), (0, 6, 0));
        assert_eq!(a.rows, b.rows);
        // Delete one cell: only it is recomputed, with the same metrics,
        // on the reused sequence.
        std::fs::remove_file(
            dir.path()
                .join("cells")
                .join(cell_file_name(2, FilterSpec::Cpf, 0)),
        )
        .unwrap();
        let c = run(&cfg, dir.path(), false, &hidden).unwrap();
        assert_eq!(
            (c.computed, c.skipped, c.simulated, c.reused_sequences),
            (1, 5, 0, 1)
        );
        let strip = |rows: &[CellRow]| -> Vec<CellRow> {
            rows.iter()
                .map(|r| CellRow {
                    metrics: BoxMetrics {
                        ms_per_frame: 0.0,
                        ..r.metrics
                    },
                    ..r.clone()
                })
                .collect()
        };
        assert_eq!(strip(&a.rows), strip(&c.rows));
        // The cells read back are exactly the ones computed before.
        assert_eq!(a.rows[..4], c.rows[..4]);
        // Other parameters: refused, naming the field; --force starts over.
        let other = BoxesConfig {
            frames: 4,
            ..cfg.clone()
        };
        match run(&other, dir.path(), false, &hidden) {
            Err(BoxesError::Store(StoreError::Mismatch {
                field: "frames", ..
            })) => {}
            r => panic!("expected a frames mismatch, got {r:?}"),
        }
        let d = run(&other, dir.path(), true, &hidden).unwrap();
        assert_eq!((d.computed, d.skipped, d.simulated), (6, 0, 2));
    }

    #[test]
    fn a_shard_simulates_only_what_its_cells_need() {
        let dir = tempfile::tempdir().unwrap();
        let cfg = tiny();
        let hidden = ProgressBar::hidden();
        // 6 cells (1 box: 0..3, 2 boxes: 3..6); shard 1/6 owns cell 0 only.
        let one = Mode::Shard(shard::Shard::new(1, 6).unwrap());
        let a = run_mode(&cfg, dir.path(), one, false, &hidden).unwrap();
        assert_eq!((a.computed, a.simulated, a.left_to_others), (1, 1, 5));
        assert_eq!(a.rows.len(), 1);
        assert!(a.written.is_empty());
        assert!(sequence_dir(dir.path(), 1).join(SEQUENCE_FILE).is_file());
        assert!(!sequence_dir(dir.path(), 2).exists());
        for name in OUTPUT_FILES {
            assert!(!dir.path().join(name).exists(), "{name}");
        }
        match run_mode(&cfg, dir.path(), Mode::Merge, false, &hidden) {
            Err(BoxesError::Incomplete(Incomplete {
                missing: 5,
                total: 6,
                first,
                ..
            })) => assert_eq!(first, cell_file_name(1, FilterSpec::Cpf, 0)),
            r => panic!("expected 5 of 6 missing, got {r:?}"),
        }
        // A half-written sequence left by an older, in-place writer is
        // replaced, not trusted.
        let stale = sequence_dir(dir.path(), 2);
        std::fs::create_dir_all(stale.join("depth")).unwrap();
        std::fs::write(stale.join("depth").join("000000.png"), b"torn").unwrap();
        let b = run(&cfg, dir.path(), false, &hidden).unwrap();
        assert_eq!(
            (b.computed, b.skipped, b.simulated, b.reused_sequences),
            (5, 1, 1, 1)
        );
        assert!(stale.join(SEQUENCE_FILE).is_file());
        let names: Vec<_> = std::fs::read_dir(dir.path().join("sequences"))
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names.len(), 2, "no temporary left: {names:?}");
        let merged = run_mode(&cfg, dir.path(), Mode::Merge, false, &hidden).unwrap();
        assert_eq!(merged.rows, b.rows);
        assert_eq!(merged.written.len(), 3);
        assert!(matches!(
            run_mode(&cfg, dir.path(), Mode::Merge, true, &hidden),
            Err(BoxesError::Shard(ShardError::MergeWithForce))
        ));
    }
}
