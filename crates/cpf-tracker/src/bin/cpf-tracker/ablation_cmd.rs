//! `cpf-tracker experiment ablation`: which of the tracker's knobs matter
//! (see `cpf_tracker::experiments::ablation` and docs/ablation.md)?

use std::path::PathBuf;
use std::time::Instant;

use cpf_tracker::experiments::ablation::{self, AblationConfig, AblationError, Variant};
use cpf_tracker::experiments::boxes::{BoxesConfig, BoxesError};
use cpf_tracker::experiments::store::StoreError;

use crate::common::parse_list;

/// Flags of `experiment ablation`. The defaults (13 variants × 4 scenarios
/// × 5 runs of 12 boxes) take about 15–40 minutes on 2 cores.
#[derive(clap::Args)]
pub struct Args {
    /// Boxes in every sequence (6 state dimensions each).
    #[arg(long, default_value_t = 12)]
    boxes: usize,
    /// Scenes, comma-separated: default, crowded, fast, hidden, handheld
    /// (see `cpf-tracker simulate --help`); one simulated sequence each,
    /// shared by every variant.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "default,crowded,fast,hidden"
    )]
    scenarios: Vec<String>,
    /// Variants, separated by spaces or given as repeated flags: `base` (no
    /// change) or key=value pairs joined by `+`, keys scheme,
    /// resample-when, process, noise-scale, p-occlude, p-stay-occluded
    /// (values as for `track`), e.g. `scheme=systematic+resample-when=ess:0.5`
    /// [default: base, the 4 schemes × kl:2 and ess:0.5, process=paper,
    /// noise-scale=0.5 and 2, p-occlude=0.02, p-occlude=0.3+p-stay-occluded=0.9].
    #[arg(long, value_delimiter = ' ', num_args = 1..)]
    variants: Option<Vec<String>>,
    /// Tracking runs per (scenario, variant, filter); run k has the same
    /// tracking seed under every variant.
    #[arg(long, default_value_t = 5)]
    runs: usize,
    /// Frames of each simulated sequence, at 30 Hz.
    #[arg(long, default_value_t = 100)]
    frames: usize,
    /// Likelihood evaluations per frame, shared equally by the blocks.
    #[arg(long, default_value_t = 2000)]
    evals: usize,
    /// Filters, comma-separated (see `experiment boxes --help`).
    #[arg(long, value_delimiter = ',', default_value = "cpf")]
    filters: Vec<String>,
    /// Seed of the sequences and of every tracking run.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// The simulator's least visible fraction of every box in the default
    /// and fast scenes, 0–1 (0 turns it off; crowded and hidden ignore it).
    #[arg(long, default_value_t = 0.5)]
    min_visible: f64,
    /// Keep every k-th pixel of the 640×480 depth images.
    #[arg(long, default_value_t = 8)]
    downsample: u32,
    #[command(flatten)]
    resampling: crate::filter_args::ResamplingArgs,
    #[command(flatten)]
    model: crate::filter_args::ModelArgs,
    #[command(flatten)]
    camera: crate::filter_args::CameraArgs,
    /// The base is the authors' paper-era settings (see `track --help`)
    /// instead of the tracker's defaults; flags given explicitly override it.
    #[arg(long)]
    paper: bool,
    /// Start over in a sub-directory that holds a run with other
    /// parameters.
    #[arg(long)]
    force: bool,
    /// Output directory: sequences/, one box experiment per (scenario,
    /// variant) in <scenario>/<variant>/ (resumable), then summary.csv,
    /// summary.md and ablation.png.
    #[arg(long)]
    out: PathBuf,
    /// No progress bar.
    #[arg(long, short)]
    quiet: bool,
}

/// Runs the study.
pub fn run(args: Args) -> anyhow::Result<()> {
    let scenarios = parse_list::<String>("scenarios", &args.scenarios)?
        .iter()
        .map(|s| {
            crate::filter_args::parse_scenario(s).map_err(|e| anyhow::anyhow!("--scenarios: {e}"))
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let variants = match &args.variants {
        None => ablation::default_variants(),
        Some(list) => list
            .iter()
            .filter(|s| !s.trim().is_empty())
            .map(|s| Variant::parse(s).map_err(|e| anyhow::anyhow!("--variants: {e}")))
            .collect::<anyhow::Result<Vec<_>>>()?,
    };
    let preset = if args.paper {
        BoxesConfig::paper()
    } else {
        BoxesConfig::default()
    };
    let base = BoxesConfig {
        boxes: vec![args.boxes],
        runs: args.runs,
        frames: args.frames,
        evals: args.evals,
        filters: crate::filter_args::parse_filters(&args.filters)?,
        seed: args.seed,
        downsample: args.downsample,
        scheme: args.resampling.scheme_or(preset.scheme),
        criterion: args.resampling.criterion_or(preset.criterion),
        order: preset.order,
        scenario: preset.scenario,
        min_visible: args.min_visible,
        model: args.model.settings(preset.model)?,
        camera_motion: args.camera.camera_motion,
    };
    let cfg = AblationConfig {
        base,
        scenarios,
        variants,
    };
    cfg.validate().map_err(flag_error)?;
    let bar = crate::common::progress_bar(
        args.quiet,
        "{prefix} [{elapsed_precise}] {bar:30} {pos}/{len} frames (eta {eta}) {msg}",
    );
    let start = Instant::now();
    let result = ablation::run(&cfg, &args.out, args.force, &bar);
    bar.finish_and_clear();
    let (rows, written) = result.map_err(flag_error)?;
    crate::console::say(format_args!(
        "ablation: {} runs in {:.1} s",
        rows.len(),
        start.elapsed().as_secs_f64()
    ))?;
    crate::common::print_written(&written)?;
    Ok(())
}

/// Turns a configuration error into a message naming the flag.
fn flag_error(e: AblationError) -> anyhow::Error {
    match e {
        AblationError::Invalid { field, message } => anyhow::anyhow!("--{field}: {message}"),
        AblationError::Boxes { source, .. }
            if matches!(*source, BoxesError::Store(StoreError::Mismatch { .. })) =>
        {
            anyhow::anyhow!("--{source} (or use --force)")
        }
        other => anyhow::Error::new(other),
    }
}
