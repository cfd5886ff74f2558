//! `cpf-tracker track`: its flags and the tracker configuration they make;
//! tracking a recorded sequence of boxes, robots or both and writing
//! `poses.csv`, `metrics.csv` (with ground truth), `summary.csv` and, with
//! `--overlay`, PNGs of the observed depth with the estimates drawn is
//! [`crate::track_out`]'s.

use std::path::PathBuf;

use anyhow::bail;
use clap::ValueEnum;
use tracker::acquire::InitMode;
use tracker::recovery::{RecoveryConfig, SearchMethod};
use tracker::track::{BlockKind, FilterKind, ScoringKind, TrackConfig};

use crate::track_out::{OutputFlags, track_boxes, track_robots};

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
    /// With robots: one block per coupled group of the robot file (joints
    /// that move together: a shoulder's or a wrist's three axes, a finger's
    /// two joints), one per other joint, and boxes per coordinate.
    Coupled,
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
    pub camera: crate::filter_args::CameraArgs,
    #[command(flatten)]
    pub joints: crate::filter_args::JointArgs,
    #[command(flatten)]
    pub pixel: crate::filter_args::PixelArgs,
    #[command(flatten)]
    pub fine: crate::filter_args::FineArgs,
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
    /// Where the boxes start: `given` takes the sequence's initial_poses;
    /// `detect` finds every box in the first frame by its size (a box the
    /// first frame does not show is searched for in later ones, its rows of
    /// poses.csv empty until then), then refines the poses with at least 10
    /// first-frame iterations; `auto` detects when the sequence gives no
    /// initial_poses.
    #[arg(long, value_enum, default_value = "auto")]
    pub init: InitArg,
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
    let truth = input.truth;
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
        tracker::depth_model::ModelSettings::paper()
    } else {
        tracker::depth_model::ModelSettings::default()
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
            BlocksArg::Coupled => BlockKind::Coupled,
        },
        scheme: args.resampling.scheme_or(base.scheme),
        criterion: args.resampling.criterion_or(base.criterion),
        order: args.order.order_or(base.order),
        model: args.camera.apply(
            args.pixel
                .settings(args.joints.settings(args.model.settings(model_base)?)?)?
                .config(),
        ),
        init_iterations: args.init_iterations.unwrap_or(base.init_iterations),
        metrics_from: args.metrics_from,
        evals: args.evals,
        downsample: args.downsample,
        seed: args.seed,
        scoring,
        recovery: args.recovery.config(),
        init: match args.init {
            InitArg::Auto => InitMode::Auto,
            InitArg::Given => InitMode::Given,
            InitArg::Detect => InitMode::Detect,
        },
        fine: args.fine.config(base.fine),
        ..base
    };
    let flags = OutputFlags {
        out: &args.out,
        overlay: args.overlay,
        quiet: args.quiet,
        bag_out: match (&args.bag_out, &args.stamps) {
            (Some(path), Some((stamps, frame_id))) => Some((path, stamps, frame_id)),
            _ => None,
        },
        truth: truth.as_ref(),
    };
    if seq.robots().is_empty() {
        track_boxes(&flags, &seq, &config)
    } else {
        track_robots(&flags, &seq, &config)
    }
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

/// `--init`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum InitArg {
    /// The sequence's initial poses when it has them, else detect.
    Auto,
    /// The sequence's initial poses.
    Given,
    /// Detect the boxes in the first frame.
    Detect,
}

/// `--recover-search`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SearchArg {
    /// The box detector on the pixels the other boxes do not explain; half
    /// the box's particles drawn about its hypotheses, weights corrected.
    Detect,
    /// The nearest unexplained region of a plausible size; every particle
    /// redrawn about it with the box's last orientation.
    Regions,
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
    /// --recover-after frames) and for boxes hidden that long, as
    /// --recover-search says (see docs/recovery.md). The confidence and lost
    /// columns of poses.csv are written either way, and a box the first
    /// frame did not show (--init detect) is searched for whatever this
    /// flag says.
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
    /// How a searched box is looked for (see --recover); a box never found
    /// yet (--init detect) is always looked for by the detector. `regions`
    /// measured better than `detect` on the crowded, fast and hidden
    /// scenes (docs/detection.md).
    #[arg(long, value_enum, default_value = "regions")]
    pub recover_search: SearchArg,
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
            search: match self.recover_search {
                SearchArg::Detect => SearchMethod::Detect,
                SearchArg::Regions => SearchMethod::Regions,
            },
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
