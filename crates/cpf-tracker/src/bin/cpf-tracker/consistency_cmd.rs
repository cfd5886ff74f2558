//! `cpf-tracker experiment consistency`: the real-data half of the paper's
//! box experiment — recorded sequences tracked several times per filter,
//! each run scored against the mean of all runs, no ground truth (see
//! `cpf_tracker::experiments::consistency`).

use std::path::PathBuf;
use std::time::Instant;

use cpf_tracker::experiments::consistency::{self, ConsistencyConfig, ConsistencyError};
use cpf_tracker::experiments::store::StoreError;

/// Flags of `experiment consistency`.
#[derive(clap::Args)]
pub struct Args {
    /// Recorded sequence directories (each holding sequence.ron and its
    /// depth PNGs). Ground truth in them is ignored. In summary.csv a
    /// sequence is named by DIR exactly as given; the same directory may
    /// not be given twice. At least one.
    #[arg(value_name = "DIR")]
    dirs: Vec<PathBuf>,
    /// Tracking runs per (sequence, filter), each with its own seed.
    #[arg(long, default_value_t = 5)]
    runs: usize,
    /// Filters to compare, comma-separated: pf (bootstrap particle filter),
    /// cpf (one block per coordinate, the paper), cpf-object (one block per
    /// box), cpf-split (two blocks per box: translation, then rotation).
    #[arg(long, value_delimiter = ',', default_value = "pf,cpf,cpf-object")]
    filters: Vec<String>,
    /// Likelihood evaluations per frame, shared equally: pf gets this many
    /// particles, cpf evals / (6·boxes), cpf-object evals / boxes.
    #[arg(long, default_value_t = 2000)]
    evals: usize,
    #[command(flatten)]
    resampling: crate::filter_args::ResamplingArgs,
    #[command(flatten)]
    order: crate::filter_args::OrderArgs,
    #[command(flatten)]
    model: crate::filter_args::ModelArgs,
    /// The authors' paper-era settings (see `track --help`) instead of the
    /// tracker's defaults; flags given explicitly override it.
    #[arg(long)]
    paper: bool,
    /// Keep every k-th pixel of the depth images (8: 640×480 → 80×60, as
    /// the paper).
    #[arg(long, default_value_t = 8)]
    downsample: u32,
    /// Seed of every tracking run (each run's seed is derived from it, the
    /// sequence's position in the DIR list, the filter and the run).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Start over when OUT holds a run with other parameters (deletes its
    /// runs/ and summaries).
    #[arg(long)]
    force: bool,
    /// Output directory: params.ron, runs/ (each run's estimated poses),
    /// summary.csv, summary.md and deviation.png. Rerunning with the same
    /// flags resumes: finished runs are read back, not tracked again.
    #[arg(long)]
    out: PathBuf,
    /// No progress bar.
    #[arg(long, short)]
    quiet: bool,
}

/// The configuration the flags describe.
fn config(args: &Args) -> anyhow::Result<ConsistencyConfig> {
    let base = if args.paper {
        let p = tracker::track::TrackConfig::paper();
        ConsistencyConfig {
            scheme: p.scheme,
            criterion: p.criterion,
            order: p.order,
            model: tracker::depth_model::ModelSettings::paper(),
            ..ConsistencyConfig::default()
        }
    } else {
        ConsistencyConfig::default()
    };
    let filters = crate::filter_args::parse_filters(&args.filters)?;
    Ok(ConsistencyConfig {
        sequences: args.dirs.clone(),
        runs: args.runs,
        filters,
        evals: args.evals,
        downsample: args.downsample,
        seed: args.seed,
        scheme: args.resampling.scheme_or(base.scheme),
        criterion: args.resampling.criterion_or(base.criterion),
        order: args.order.order_or(base.order),
        model: args.model.settings(base.model)?,
    })
}

/// Runs the experiment and writes its files.
pub fn run(args: Args) -> anyhow::Result<()> {
    let cfg = config(&args)?;
    cfg.validate().map_err(flag_error)?;
    let bar = crate::common::progress_bar(
        args.quiet,
        "consistency [{elapsed_precise}] {bar:40} {pos}/{len} frames (eta {eta}) {msg}",
    );
    let start = Instant::now();
    let outcome = consistency::run(&cfg, &args.out, args.force, &bar);
    bar.finish_and_clear();
    let outcome = outcome.map_err(flag_error)?;
    crate::console::say(format_args!(
        "consistency experiment: {} runs tracked, {} reused (already in {}), in {:.1} s",
        outcome.tracked,
        outcome.reused,
        args.out.join(consistency::RUNS_DIR).display(),
        start.elapsed().as_secs_f64()
    ))?;
    crate::common::print_written(&outcome.written)?;
    Ok(())
}

/// Turns a library error into a message naming the CLI flag (or DIR).
fn flag_error(e: ConsistencyError) -> anyhow::Error {
    match e {
        ConsistencyError::Invalid {
            field: "sequences",
            message,
        } => anyhow::anyhow!("DIR: {message}"),
        ConsistencyError::Invalid { field, message } => anyhow::anyhow!("--{field}: {message}"),
        ConsistencyError::Store(StoreError::Mismatch {
            field: "sequences", ..
        }) => anyhow::anyhow!("DIR: {}", e.to_string().replacen("sequences: ", "", 1)),
        ConsistencyError::Store(StoreError::Mismatch { .. }) => anyhow::anyhow!("--{e}"),
        ConsistencyError::Sequence { .. } => anyhow::Error::new(e).context("DIR"),
        other => anyhow::Error::new(other),
    }
}
