//! `cpf-tracker experiment block-order`: does the CPF's block order matter
//! (see `cpf_tracker::experiments::block_order` and docs/block-order.md)?

use std::path::PathBuf;
use std::time::Instant;

use cpf::BlockOrder;
use cpf_tracker::experiments::block_order::{self, OrderStudyConfig, OrderStudyError};
use cpf_tracker::experiments::boxes::BoxesError;
use cpf_tracker::experiments::store::StoreError;

use crate::common::parse_list;

/// Flags of `experiment block-order`. The defaults take about 15–30 minutes
/// on 2 cores.
#[derive(clap::Args)]
pub struct Args {
    /// Boxes in every sequence (6 state dimensions each).
    #[arg(long, default_value_t = 12)]
    boxes: usize,
    /// Sequence seeds, comma-separated: one simulated sequence each.
    #[arg(long, value_delimiter = ',', default_value = "0,1,2,3,4,5")]
    seeds: Vec<String>,
    /// Tracking runs per (sequence, filter, order); run k has the same
    /// tracking seed under every order.
    #[arg(long, default_value_t = 5)]
    runs: usize,
    /// Frames of each simulated sequence, at 30 Hz.
    #[arg(long, default_value_t = 100)]
    frames: usize,
    /// Likelihood evaluations per frame, shared equally by the blocks.
    #[arg(long, default_value_t = 2000)]
    evals: usize,
    /// Filters (block groupings) compared, comma-separated: cpf (one block
    /// per coordinate), cpf-object (one per box), cpf-split (translation,
    /// then rotation of each box), pf (one block; the order cannot matter).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "cpf,cpf-object,cpf-split"
    )]
    filters: Vec<String>,
    /// Block orders compared, comma-separated: fixed, random, auto, model
    /// (see `cpf-tracker track --help`, --order).
    #[arg(long, value_delimiter = ',', default_value = "fixed,random,auto,model")]
    orders: Vec<String>,
    /// Keep every k-th pixel of the 640×480 depth images.
    #[arg(long, default_value_t = 8)]
    downsample: u32,
    #[command(flatten)]
    resampling: crate::filter_args::ResamplingArgs,
    #[command(flatten)]
    scene: crate::filter_args::SceneArgs,
    #[command(flatten)]
    model: crate::filter_args::ModelArgs,
    /// The authors' paper-era settings (see `track --help`) instead of the
    /// tracker's defaults; flags given explicitly override it.
    #[arg(long)]
    paper: bool,
    /// Start over in a sub-directory that holds a run with other
    /// parameters.
    #[arg(long)]
    force: bool,
    /// Output directory: one box experiment per (seed, order) in
    /// seed<S>-<order>/ (resumable), then summary.csv, summary.md and
    /// block_order.png.
    #[arg(long)]
    out: PathBuf,
    /// No progress bar.
    #[arg(long, short)]
    quiet: bool,
}

/// Runs the study.
pub fn run(args: Args) -> anyhow::Result<()> {
    let orders = parse_list::<String>("orders", &args.orders)?
        .iter()
        .map(|o| {
            crate::filter_args::parse::<BlockOrder>(o).map_err(|e| anyhow::anyhow!("--orders: {e}"))
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let base = if args.paper {
        let p = cpf_tracker::experiments::boxes::BoxesConfig::paper();
        OrderStudyConfig {
            scheme: p.scheme,
            criterion: p.criterion,
            model: p.model,
            ..OrderStudyConfig::default()
        }
    } else {
        OrderStudyConfig::default()
    };
    let cfg = OrderStudyConfig {
        boxes: args.boxes,
        seeds: parse_list("seeds", &args.seeds)?,
        runs: args.runs,
        frames: args.frames,
        evals: args.evals,
        filters: crate::filter_args::parse_filters(&args.filters)?,
        orders,
        downsample: args.downsample,
        scheme: args.resampling.scheme_or(base.scheme),
        criterion: args.resampling.criterion_or(base.criterion),
        scenario: args.scene.scenario,
        min_visible: args.scene.min_visible,
        model: args.model.settings(base.model)?,
    };
    cfg.validate().map_err(flag_error)?;
    let bar = crate::common::progress_bar(
        args.quiet,
        "{prefix} [{elapsed_precise}] {bar:30} {pos}/{len} frames (eta {eta}) {msg}",
    );
    let start = Instant::now();
    let result = block_order::run(&cfg, &args.out, args.force, &bar);
    bar.finish_and_clear();
    let (rows, written) = result.map_err(flag_error)?;
    crate::console::say(format_args!(
        "block-order study: {} runs in {:.1} s",
        rows.len(),
        start.elapsed().as_secs_f64()
    ))?;
    crate::common::print_written(&written)?;
    Ok(())
}

/// Turns a configuration error into a message naming the flag.
fn flag_error(e: OrderStudyError) -> anyhow::Error {
    match e {
        OrderStudyError::Invalid { field, message } => anyhow::anyhow!("--{field}: {message}"),
        OrderStudyError::Boxes {
            source: source @ BoxesError::Store(StoreError::Mismatch { .. }),
            ..
        } => anyhow::anyhow!("--{source} (or use --force)"),
        other => anyhow::Error::new(other),
    }
}
