//! `cpf-tracker experiment boxes`: the paper's 1–12 box experiment (PF vs
//! CPF at an equal budget of likelihood evaluations, see
//! `cpf_tracker::experiments::boxes`).

use std::path::PathBuf;
use std::time::Instant;

use cpf_tracker::experiments::boxes::{self, BoxesConfig, BoxesError};
use cpf_tracker::experiments::store::StoreError;
use scene_sim::SimError;

use crate::common;
use crate::common::parse_list;

/// Flags of `experiment boxes`. Without `--paper` the defaults are the README
/// scale (about 4 minutes on 2 cores); `--paper` selects the paper's grid.
/// Flags given explicitly override either preset.
#[derive(clap::Args)]
pub struct Args {
    /// Box counts, comma-separated; the state has 6 dimensions per box
    /// [default: 1,3,6,12; with --paper 1,3,6,9,12].
    #[arg(long, value_delimiter = ',')]
    boxes: Option<Vec<String>>,
    /// Tracking runs per (box count, filter), each with its own seed, all on
    /// the same simulated sequence [default: 3; with --paper 10].
    #[arg(long)]
    runs: Option<usize>,
    /// Frames of each simulated sequence, at 30 Hz [default: 100; with
    /// --paper 300].
    #[arg(long)]
    frames: Option<usize>,
    /// Likelihood evaluations per frame, shared equally: pf gets this many
    /// particles, cpf evals / (6·boxes), cpf-object evals / boxes.
    #[arg(long, default_value_t = 2000)]
    evals: usize,
    #[command(flatten)]
    resampling: crate::filter_args::ResamplingArgs,
    #[command(flatten)]
    order: crate::filter_args::OrderArgs,
    #[command(flatten)]
    scene: crate::filter_args::SceneArgs,
    #[command(flatten)]
    model: crate::filter_args::ModelArgs,
    #[command(flatten)]
    camera: crate::filter_args::CameraArgs,
    /// Filters to compare, comma-separated: pf (bootstrap particle filter),
    /// cpf (one block per coordinate, the paper), cpf-object (one block per
    /// box), cpf-split (two blocks per box: translation, then rotation).
    #[arg(long, value_delimiter = ',', default_value = "pf,cpf,cpf-object")]
    filters: Vec<String>,
    /// Seed of every random draw (the sequences and every tracking run).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Keep every k-th pixel of the 640×480 depth images (8: 80×60, as the
    /// paper).
    #[arg(long, default_value_t = 8)]
    downsample: u32,
    /// The paper's full grid and the authors' settings: boxes 1,3,6,9,12, 10
    /// runs, 300 frames (hours on 2 cores); multinomial resampling at kl:2,
    /// fixed block order, the paper-era process model (see `track --help`).
    /// Flags given explicitly override it.
    #[arg(long)]
    paper: bool,
    /// Start over when DIR holds a run with other parameters (deletes its
    /// cells/, sequences/ and summaries). Refused with --shard and --merge.
    #[arg(long)]
    force: bool,
    /// Compute only shard K of N (1 <= K <= N) of the missing cells, for
    /// cluster jobs sharing one --out: cell i (numbered boxes, then filter,
    /// then run, from 0) belongs to the shard with i mod N = K-1. Only the
    /// sequences those cells need are simulated; shards may run at the same
    /// time. Writes no summary: run --merge (or a plain rerun) afterwards.
    #[arg(long, value_name = "K/N")]
    shard: Option<String>,
    /// Compute nothing: write summary.csv, summary.md and the plot from the
    /// cells in DIR (give the same flags as the shards). If cells are
    /// missing, says how many, writes nothing and exits with code 2.
    #[arg(long)]
    merge: bool,
    /// Output directory: params.ron, sequences/, cells/, summary.csv,
    /// summary.md and rmse_vs_dims.png. Rerunning with the same flags
    /// resumes: finished cells and sequences are kept.
    #[arg(long)]
    out: PathBuf,
    /// No progress bar.
    #[arg(long, short)]
    quiet: bool,
}

/// The configuration the flags describe.
fn config(args: &Args) -> anyhow::Result<BoxesConfig> {
    let base = if args.paper {
        BoxesConfig::paper()
    } else {
        BoxesConfig::default()
    };
    let boxes = match &args.boxes {
        Some(list) => parse_list("boxes", list)?,
        None => base.boxes,
    };
    let filters = crate::filter_args::parse_filters(&args.filters)?;
    Ok(BoxesConfig {
        boxes,
        runs: args.runs.unwrap_or(base.runs),
        frames: args.frames.unwrap_or(base.frames),
        evals: args.evals,
        filters,
        seed: args.seed,
        downsample: args.downsample,
        scheme: args.resampling.scheme_or(base.scheme),
        criterion: args.resampling.criterion_or(base.criterion),
        order: args.order.order_or(base.order),
        scenario: args.scene.scenario,
        min_visible: args.scene.min_visible,
        model: args.model.settings(base.model)?,
        camera_motion: args.camera.camera_motion,
    })
}

/// Runs the experiment and writes its files.
pub fn run(args: Args) -> anyhow::Result<()> {
    let mode = common::mode(args.shard.as_deref(), args.merge, args.force)?;
    let cfg = config(&args)?;
    cfg.validate().map_err(flag_error)?;
    let bar = common::progress_bar(
        args.quiet,
        "box experiment [{elapsed_precise}] {bar:40} {pos}/{len} frames (eta {eta}) {msg}",
    );
    let start = Instant::now();
    let outcome = boxes::run_mode(&cfg, &args.out, mode, args.force, &bar);
    bar.finish_and_clear();
    let outcome = outcome.map_err(flag_error)?;
    crate::console::say(format_args!(
        "{}: {} cells computed, {} skipped (already in {}), {} sequences simulated, {} reused, in {:.1} s",
        common::run_name("box experiment", mode),
        outcome.computed,
        outcome.skipped,
        args.out.join("cells").display(),
        outcome.simulated,
        outcome.reused_sequences,
        start.elapsed().as_secs_f64()
    ))?;
    common::print_shard_note(mode, outcome.left_to_others, "cells")?;
    common::print_written(&outcome.written)?;
    Ok(())
}

/// Turns a library error into a message naming the CLI flag.
fn flag_error(e: BoxesError) -> anyhow::Error {
    match e {
        BoxesError::Invalid { field, message } => anyhow::anyhow!("--{field}: {message}"),
        BoxesError::Store(StoreError::Mismatch { .. })
        | BoxesError::Shard(_)
        | BoxesError::Incomplete(_) => {
            anyhow::anyhow!("--{e}")
        }
        BoxesError::Simulate {
            source: SimError::Placement { boxes, placed, .. },
            ..
        } => anyhow::anyhow!(
            "--boxes: cannot place {boxes} boxes without collisions (only {placed} fit); use fewer boxes"
        ),
        other => anyhow::Error::new(other),
    }
}
