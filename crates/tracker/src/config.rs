//! What a tracking run is set up from and the pieces every run is made of:
//! the settings ([`TrackConfig`], with [`FilterKind`], [`BlockKind`] and
//! [`ScoringKind`]), what can go wrong ([`TrackError`]), the free boxes'
//! sampling blocks and the particle budget, the particle filter, and one
//! frame's filter step with the first frame's annealing. A whole run is
//! [`crate::track`]'s, the per-frame loop [`crate::stream`]'s; both are
//! built from these.

use cpf::{
    BlockOrder, Blocks, CoordinateParticleFilter, Criterion, DegeneratePolicy, FilterConfig,
    FilterError, Scheme, StepReport, equal_budget,
};
use depth_render::{BackendChoice, Camera, Renderer};

use crate::acquire::{AcquireConfig, InitMode};
use crate::depth_model::{DepthModel, ModelConfig, ParticleCache, Scoring};
use crate::fine::FineConfig;
use crate::process::NOISE_PER_BODY;
use crate::recovery::RecoveryConfig;
use sequence::SequenceError;

/// How much nearer than a box (metres) the observed depth must be for a
/// pixel of it to count as hidden by something untracked (visible-only
/// metrics).
pub const OCCLUDER_MARGIN: f32 = 0.05;

/// Largest interval, in nominal frame intervals, of the first annealing
/// iteration ([`TrackConfig::init_iterations`]): with the default process
/// noise the pose kick of an interval of k nominal ones has a standard
/// deviation of σ·k^1.5 per axis; at k = 5 that is 2.8 cm and 12.8° per
/// axis, about 5 cm and 22° in norm: the size of error the annealing is
/// for (5 cm, 25°). Larger first kicks were measured to lose boxes (k = 8:
/// boxes jumped away from a 5 cm error), smaller ones to converge less.
pub const ANNEAL_MAX_SCALE: f64 = 5.0;

/// The frame interval, in nominal intervals, of annealing iteration `i` of
/// `n`: from [`ANNEAL_MAX_SCALE`] down towards 1, quadratically.
pub fn anneal_scale(i: usize, n: usize) -> f64 {
    let u = 1.0 - i as f64 / n.max(1) as f64;
    1.0 + (ANNEAL_MAX_SCALE - 1.0) * u * u
}

/// The tracker's default resampling scheme: systematic, chosen by the
/// ablation (`cpf-tracker experiment ablation`, docs/ablation.md) over the
/// authors' multinomial, with [`DEFAULT_CRITERION`]: the best combination on
/// the default, crowded and fast scenes, neutral on hidden.
/// [`TrackConfig::paper`] keeps the authors' multinomial at KL > 2.
pub const DEFAULT_SCHEME: Scheme = Scheme::Systematic;

/// The tracker's default resampling criterion: effective sample size below
/// N/2 (see [`DEFAULT_SCHEME`]).
pub const DEFAULT_CRITERION: Criterion = Criterion::EssBelow(0.5);

/// Which filter runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FilterKind {
    /// The coordinate particle filter (the default).
    #[default]
    Cpf,
    /// The bootstrap particle filter (one block of everything).
    Pf,
}

impl FilterKind {
    /// The name used in CSV files and flags.
    pub fn name(&self) -> &'static str {
        match self {
            FilterKind::Cpf => "cpf",
            FilterKind::Pf => "pf",
        }
    }
}

/// How the CPF splits the noise coordinates into sampling blocks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum BlockKind {
    /// One block per scalar coordinate (the paper; 6 per box).
    #[default]
    Coordinate,
    /// One block per box (6 coordinates; the authors' later tracker).
    Object,
    /// Two blocks per box: its translation (x, y, z), then its rotation
    /// (rx, ry, rz).
    Split,
    /// Robots only: one block per limb (each group of the robot file: each
    /// arm, each hand; see [`crate::articulated::JointBlocks::Limb`]).
    Limb,
    /// Robots only: one block per coupled group of the robot file (see
    /// [`crate::articulated::JointBlocks::Coupled`]); boxes per coordinate.
    Coupled,
}

impl BlockKind {
    /// The name used in CSV files and flags.
    pub fn name(&self) -> &'static str {
        match self {
            BlockKind::Coordinate => "coordinate",
            BlockKind::Object => "object",
            BlockKind::Split => "split",
            BlockKind::Limb => "limb",
            BlockKind::Coupled => "coupled",
        }
    }
}

/// Which scoring path the model runs (see [`crate::depth_model::Scoring`]).
/// The incremental likelihood runs on the CPU rasteriser only, so there is
/// no way to ask for it on wgpu.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ScoringKind {
    /// CPU rasteriser, re-rendering only what a block moved (the default).
    #[default]
    Incremental,
    /// CPU rasteriser, re-rendering everything at every evaluation.
    Full,
    /// wgpu (any adapter, software included): every particle's whole image
    /// rendered in one batch per block, read back, and scored on the CPU
    /// with the full likelihood.
    Wgpu,
}

impl ScoringKind {
    /// The likelihood's name in CSV files: `incremental` or `full` (wgpu
    /// scores with the full one).
    pub fn likelihood_name(&self) -> &'static str {
        match self {
            ScoringKind::Incremental => "incremental",
            ScoringKind::Full | ScoringKind::Wgpu => "full",
        }
    }
}

/// Everything that configures a tracking run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackConfig {
    /// CPF or PF.
    pub filter: FilterKind,
    /// CPF blocks (ignored for the PF).
    pub blocks: BlockKind,
    /// Likelihood evaluations per frame; particles = evals / blocks.
    pub evals: usize,
    /// Keep every k-th pixel of the observation (8: 640×480 → 80×60).
    pub downsample: u32,
    /// Seed of every random draw.
    pub seed: u64,
    /// Model parameters (process, occlusion, pixel likelihood).
    pub model: ModelConfig,
    /// Run the filter's own loops with rayon (results are identical either way).
    pub parallel: bool,
    /// The scoring path (incremental or full on the CPU rasteriser, or wgpu).
    pub scoring: ScoringKind,
    /// Resampling scheme (default [`DEFAULT_SCHEME`]).
    pub scheme: Scheme,
    /// When to resample after a block (default [`DEFAULT_CRITERION`]).
    pub criterion: Criterion,
    /// Order of the CPF's blocks in each frame (default fixed, as the paper).
    pub order: BlockOrder,
    /// Filter iterations on the first frame before tracking starts, with
    /// annealed process noise ([`anneal_scale`]), so that rough initial
    /// poses converge (0, the default: none).
    pub init_iterations: usize,
    /// Score only frames from this index on (0: all), e.g. to judge a
    /// rough initialisation after it has converged.
    pub metrics_from: usize,
    /// Lost-track detection (always) and recovery (when enabled), see
    /// [`crate::recovery`].
    pub recovery: RecoveryConfig,
    /// Where the boxes start: the given poses or detected ones
    /// ([`crate::acquire`]).
    pub init: InitMode,
    /// Detection at the start and re-acquisition ([`crate::acquire`]).
    pub acquire: AcquireConfig,
    /// Finer observations where a robot's links are small
    /// ([`crate::fine`]; off by default).
    pub fine: FineConfig,
}

impl Default for TrackConfig {
    fn default() -> Self {
        TrackConfig {
            filter: FilterKind::Cpf,
            blocks: BlockKind::Coordinate,
            evals: 2000,
            downsample: 8,
            seed: 0,
            model: ModelConfig::default(),
            parallel: true,
            scoring: ScoringKind::Incremental,
            scheme: DEFAULT_SCHEME,
            criterion: DEFAULT_CRITERION,
            order: BlockOrder::default(),
            init_iterations: 0,
            metrics_from: 0,
            recovery: RecoveryConfig::default(),
            init: InitMode::Auto,
            acquire: AcquireConfig::default(),
            fine: FineConfig::default(),
        }
    }
}

impl TrackConfig {
    /// The authors' exact paper-era settings (ICRA 2015), so the
    /// reproduction stays available whatever the defaults become: one
    /// block per coordinate in a fixed order, multinomial resampling at
    /// KL > 2, the paper-era process model
    /// ([`crate::process::ProcessModel::Paper`]), the published occlusion
    /// chain, the initial poses trusted as given, and no lost-track
    /// recovery.
    pub fn paper() -> Self {
        TrackConfig {
            filter: FilterKind::Cpf,
            blocks: BlockKind::Coordinate,
            model: crate::depth_model::ModelSettings::paper().config(),
            scheme: Scheme::Multinomial,
            criterion: Criterion::KlAbove(2.0),
            order: BlockOrder::Fixed,
            init_iterations: 0,
            recovery: RecoveryConfig {
                enabled: false,
                ..RecoveryConfig::default()
            },
            ..TrackConfig::default()
        }
    }
}

/// Everything that can stop a tracking run.
#[derive(Debug, thiserror::Error)]
pub enum TrackError {
    /// An impossible setting or an inconsistent input: `field` says which.
    #[error("{field}: {reason}")]
    Config {
        /// The setting (by its flag) or the part of the input.
        field: ConfigField,
        /// What is wrong.
        reason: String,
        /// The error this one was found through, if any.
        #[source]
        source: Option<Box<dyn std::error::Error + Send + Sync>>,
    },
    /// The sequence (or one of its frames) could not be read.
    #[error(transparent)]
    Sequence(#[from] SequenceError),
    /// The model could not be built.
    #[error(transparent)]
    Model(#[from] crate::depth_model::ModelError),
    /// The wgpu renderer could not be opened (no adapter, or no device).
    #[error("renderer: {0}")]
    Renderer(#[source] depth_render::RenderError),
    /// What the caller does with each frame's estimate failed (e.g.
    /// writing it to a file; see [`crate::stream::track`]).
    #[error("{what}: {source}")]
    Output {
        /// What was being done, e.g. the file being written.
        what: String,
        /// The underlying error.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// The filter failed.
    #[error("frame {frame}: {source}")]
    Filter {
        /// The frame.
        frame: usize,
        /// The filter's error.
        source: cpf::FilterError,
    },
}

/// What a [`TrackError::Config`] is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ConfigField {
    /// A tracking setting, named as its `track` flag without the dashes
    /// (`evals`, `blocks`, `resample-when`).
    Setting(&'static str),
    /// A part of the scene or of the frames (`initial_poses`,
    /// `ground_truth`, `time`).
    Input(&'static str),
}

impl ConfigField {
    /// The setting's flag or the input's field name.
    pub fn name(self) -> &'static str {
        match self {
            ConfigField::Setting(n) | ConfigField::Input(n) => n,
        }
    }
}

impl std::fmt::Display for ConfigField {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl TrackError {
    /// An impossible setting, named by its flag (without the dashes).
    pub(crate) fn setting(flag: &'static str, reason: impl Into<String>) -> TrackError {
        TrackError::Config {
            field: ConfigField::Setting(flag),
            reason: reason.into(),
            source: None,
        }
    }

    /// A setting refused by `source` (whose message is the reason).
    pub(crate) fn setting_because(
        flag: &'static str,
        source: impl std::error::Error + Send + Sync + 'static,
    ) -> TrackError {
        TrackError::Config {
            field: ConfigField::Setting(flag),
            reason: source.to_string(),
            source: Some(Box::new(source)),
        }
    }

    /// A scene or frame input that does not fit.
    pub fn input(field: &'static str, reason: impl Into<String>) -> TrackError {
        TrackError::Config {
            field: ConfigField::Input(field),
            reason: reason.into(),
            source: None,
        }
    }

    /// An input refused by `source` (whose message is the reason).
    pub(crate) fn input_because(
        field: &'static str,
        source: impl std::error::Error + Send + Sync + 'static,
    ) -> TrackError {
        TrackError::Config {
            field: ConfigField::Input(field),
            reason: source.to_string(),
            source: Some(Box::new(source)),
        }
    }

    /// Frame `frame`'s input refused by `source`.
    pub(crate) fn frame_input_because(
        field: &'static str,
        frame: usize,
        source: impl std::error::Error + Send + Sync + 'static,
    ) -> TrackError {
        TrackError::Config {
            field: ConfigField::Input(field),
            reason: format!("frame {frame}: {source}"),
            source: Some(Box::new(source)),
        }
    }

    /// An impossible model or recovery parameter: the setting its flag
    /// names (the [`crate::process::ParamError`] is carried whole: its
    /// field and reason).
    pub(crate) fn parameter(e: crate::process::ParamError) -> TrackError {
        TrackError::setting(e.field, e.reason)
    }

    /// The `track` flag (without the dashes) this error is about, if it is
    /// about a setting: the CLI names it as `--flag`.
    pub fn flag(&self) -> Option<&'static str> {
        match self {
            TrackError::Config {
                field: ConfigField::Setting(flag),
                ..
            } => Some(flag),
            TrackError::Renderer(_) => Some("renderer"),
            _ => None,
        }
    }
}

/// Keeps pixel (k·col, k·row) of a `width × height` depth image; the
/// result is `ceil(width/k) × ceil(height/k)`, matching [`Camera::downsample`]
/// ([`depth_render::camera::downsample_image`]).
///
/// # Panics
/// If `k == 0` or the image size does not match.
pub fn downsample_depth(depth: &[f32], width: usize, height: usize, k: usize) -> Vec<f32> {
    depth_render::camera::downsample_image(depth, width, height, k)
}

/// How a scene's free boxes are split into sampling blocks (the robots'
/// split is a [`JointBlocks`](crate::articulated::JointBlocks)).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BoxBlocks {
    /// One block per pose coordinate (6 per box).
    Coordinate,
    /// One block per box.
    Object,
    /// Two blocks per box: translation, then rotation.
    Split,
}

/// The boxes' sampling blocks: `None` gives the PF's single block, else one
/// block per pose coordinate, per box, or per box half (translation, then
/// rotation), box after box. A reordering (`--order random|auto`) keeps
/// each box's blocks together: the group of a block is its box.
///
/// With `camera` (camera motion tracked) the noise has 6 more coordinates
/// after the boxes' (`6n..6n+6`, [`crate::kinematics::FreeBoxes`]); the
/// CPFs sample them as ONE block, first (group `n`), so the motion every
/// box shares is drawn once and each box's blocks then draw only its
/// residual; the PF's single block holds them too.
pub(crate) fn box_blocks(
    kind: Option<BoxBlocks>,
    objects: usize,
    camera: bool,
) -> Result<Blocks, FilterError> {
    let dim = NOISE_PER_BODY * objects;
    let boxes = match kind {
        None => Blocks::single(dim),
        Some(BoxBlocks::Coordinate) => Blocks::per_coordinate(dim),
        Some(BoxBlocks::Object) => Blocks::grouped(dim, NOISE_PER_BODY),
        Some(BoxBlocks::Split) => Blocks::grouped(dim, NOISE_PER_BODY / 2),
    }?;
    let per_box = (boxes.len() / objects.max(1)).max(1);
    let mut groups: Vec<usize> = (0..boxes.len()).map(|k| k / per_box).collect();
    if !camera {
        return boxes.with_groups(groups);
    }
    let cam: Vec<usize> = (dim..dim + NOISE_PER_BODY).collect();
    let list: Vec<Vec<usize>> = match kind {
        None => vec![(0..dim + NOISE_PER_BODY).collect()],
        Some(_) => {
            groups.insert(0, objects);
            std::iter::once(cam)
                .chain(boxes.iter().map(<[usize]>::to_vec))
                .collect()
        }
    };
    if kind.is_none() {
        groups = vec![0];
    }
    Blocks::new(dim + NOISE_PER_BODY, list)?.with_groups(groups)
}

/// The sampling blocks and particle count for `config` and `objects` boxes
/// (with the camera's block when `config.model.process.camera` is set).
pub fn blocks_and_particles(
    config: &TrackConfig,
    objects: usize,
) -> Result<(Blocks, usize), TrackError> {
    let kind = match (config.filter, config.blocks) {
        (FilterKind::Pf, _) => None,
        (FilterKind::Cpf, BlockKind::Coordinate) => Some(BoxBlocks::Coordinate),
        (FilterKind::Cpf, BlockKind::Object) => Some(BoxBlocks::Object),
        (FilterKind::Cpf, BlockKind::Split) => Some(BoxBlocks::Split),
        (FilterKind::Cpf, b @ (BlockKind::Limb | BlockKind::Coupled)) => {
            return Err(TrackError::setting(
                "blocks",
                format!(
                    "{} blocks need a robot; this sequence has only boxes",
                    b.name()
                ),
            ));
        }
    };
    let camera = config.model.process.camera.is_some();
    let blocks =
        box_blocks(kind, objects, camera).map_err(|e| TrackError::setting_because("blocks", e))?;
    let particles = equal_budget(config.evals, &blocks).map_err(|_| {
        TrackError::setting(
            "evals",
            format!(
                "{} evaluations per frame is fewer than the {} sampling blocks ({} boxes, {} blocks{})",
                config.evals,
                blocks.len(),
                objects,
                config.blocks.name(),
                if camera { ", and the camera's" } else { "" }
            ),
        )
    })?;
    Ok((blocks, particles))
}

/// Checks the settings every tracking run shares against the full-size
/// camera `full_cam`.
pub(crate) fn check_config(config: &TrackConfig, full_cam: &Camera) -> Result<(), TrackError> {
    if config.downsample == 0 {
        return Err(TrackError::setting("downsample", "must be ≥ 1"));
    }
    config
        .criterion
        .validate()
        .map_err(|e| TrackError::setting_because("resample-when", e))?;
    if config.downsample > full_cam.width.min(full_cam.height) {
        return Err(TrackError::setting(
            "downsample",
            format!(
                "{} is larger than the {}×{} image",
                config.downsample, full_cam.width, full_cam.height
            ),
        ));
    }
    config.model.validate().map_err(TrackError::parameter)?;
    config
        .fine
        .validate()
        .map_err(|(flag, reason)| TrackError::setting(flag, reason))?;
    Ok(())
}

/// The model's scoring path for `config` (opens the wgpu renderer if asked).
pub(crate) fn scoring_of(config: &TrackConfig) -> Result<Scoring, TrackError> {
    Ok(match config.scoring {
        ScoringKind::Incremental => Scoring::Incremental,
        ScoringKind::Full => Scoring::Full,
        ScoringKind::Wgpu => {
            Scoring::Batch(Renderer::new(BackendChoice::Wgpu).map_err(TrackError::Renderer)?)
        }
    })
}

/// The filter of `config` over `blocks`: `particles` copies of `init`,
/// each with its cache from `aux`.
pub(crate) fn new_filter<S, A>(
    config: &TrackConfig,
    blocks: Blocks,
    init: S,
    particles: usize,
    aux: Vec<A>,
) -> Result<CoordinateParticleFilter<S, A>, TrackError>
where
    S: Clone + Send + Sync,
    A: Clone + Send + Sync,
{
    let filter_config = FilterConfig::new(blocks)
        .with_seed(config.seed)
        .with_degenerate(DegeneratePolicy::ResetUniform)
        .with_resampling(config.scheme, config.criterion)
        .with_order(config.order)
        .with_parallel(config.parallel);
    CoordinateParticleFilter::new(filter_config, vec![init; particles], aux).map_err(|e| {
        TrackError::Filter {
            frame: 0,
            source: e,
        }
    })
}

/// One frame of tracking: `small` (the downsampled depth of frame `f`)
/// observed, the filter stepped over `interval`, the time since the
/// previous frame (`None`: the first frame, stepped over the nominal
/// interval), and before that, on the
/// first frame, the annealing iterations of
/// [`TrackConfig::init_iterations`]: filter steps with the process noise of
/// a longer, shrinking interval ([`anneal_scale`]), after each of which the
/// particles `stop` (the kicks are not a velocity) and start from fresh
/// caches (the per-pixel occlusion must not learn from one frame n times,
/// or it explains a misplaced box away).
pub(crate) fn filter_frame<K: crate::kinematics::Kinematics>(
    filter: &mut CoordinateParticleFilter<K::State, ParticleCache>,
    model: &mut DepthModel<K>,
    small: &[f32],
    f: usize,
    interval: Option<f64>,
    config: &TrackConfig,
    stop: impl Fn(&mut K::State),
) -> Result<StepReport, TrackError> {
    let nominal = config.model.process.nominal_dt;
    let step_err = |e| TrackError::Filter {
        frame: f,
        source: e,
    };
    let obs = model.observe(small)?;
    if f == 0 {
        for i in 0..config.init_iterations {
            model.begin_frame(nominal * anneal_scale(i, config.init_iterations));
            filter.step(&*model, &obs).map_err(step_err)?;
            for s in filter.states_mut() {
                stop(s);
            }
            let fresh = model.initial_aux(filter.len());
            for (a, b) in filter.aux_mut().iter_mut().zip(fresh) {
                *a = b;
            }
        }
    }
    model.begin_frame(interval.unwrap_or(nominal));
    filter.step(&*model, &obs).map_err(step_err)
}
