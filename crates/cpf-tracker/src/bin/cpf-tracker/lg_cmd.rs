//! `cpf-tracker experiment linear-gaussian`: the paper's linear-Gaussian
//! study (Kalman vs PF vs CPF exact/Dirac over a D × ρ grid).

use crate::common::parse_list;
use std::path::PathBuf;
use std::time::Instant;

use cpf_tracker::experiments::linear_gaussian::{self, LgConfig, LgError};
use cpf_tracker::experiments::store::StoreError;

/// Flags of `experiment linear-gaussian`.
#[derive(clap::Args)]
pub struct Args {
    /// State dimensions D, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "1,2,3,5,10,20,50")]
    dims: Vec<String>,
    /// Observation-noise correlations rho, comma-separated; each must lie in
    /// (-1/(D-1), 1) for every D.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "0,0.1,0.2,0.3,0.4,0.5,0.6,0.7,0.8,0.9",
        allow_hyphen_values = true
    )]
    rhos: Vec<String>,
    /// Independent trajectories per (D, rho) cell.
    #[arg(long, default_value_t = 10)]
    runs: usize,
    /// Time steps per trajectory.
    #[arg(long, default_value_t = 100)]
    steps: usize,
    /// Likelihood evaluations per time step, shared equally: the PF gets this
    /// many particles, the CPF evals / D (must be at least the largest D).
    #[arg(long, default_value_t = 2000)]
    evals: usize,
    #[command(flatten)]
    resampling: crate::filter_args::ResamplingArgs,
    /// Seed of every random draw.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output directory (created if missing): params.ron, cells/ (one file
    /// per trajectory), summary.csv, p_better.csv and four PNG plots.
    /// Rerunning with the same flags resumes: finished trajectories are kept.
    #[arg(long)]
    out: PathBuf,
    /// Start over when DIR holds a run with other parameters (deletes its
    /// cells/ and summaries). Refused with --shard and --merge.
    #[arg(long)]
    force: bool,
    /// Compute only shard K of N (1 <= K <= N) of the missing trajectories,
    /// for cluster jobs sharing one --out: trajectory i (numbered D, then
    /// rho, then run, from 0) belongs to the shard with i mod N = K-1.
    /// Shards may run at the same time. Writes no summary: run --merge (or a
    /// plain rerun) afterwards.
    #[arg(long, value_name = "K/N")]
    shard: Option<String>,
    /// Compute nothing: write the summaries and plots from the trajectories
    /// in DIR (give the same flags as the shards), identical to a
    /// one-process run. If some are missing, says how many, writes nothing
    /// and exits with code 2.
    #[arg(long)]
    merge: bool,
}

/// Runs the study and writes its files.
pub fn run(args: Args) -> anyhow::Result<()> {
    let mode = crate::common::mode(args.shard.as_deref(), args.merge, args.force)?;
    let rhos: Vec<f64> = parse_list("rhos", &args.rhos)?;
    let config = LgConfig {
        dims: parse_list("dims", &args.dims)?,
        rhos,
        runs: args.runs,
        steps: args.steps,
        evals: args.evals,
        seed: args.seed,
        scheme: args.resampling.scheme_or(LgConfig::default().scheme),
        criterion: args.resampling.criterion_or(LgConfig::default().criterion),
    };
    config.validate().map_err(flag_error)?;
    let bar = crate::common::progress_bar(
        false,
        "{spinner} linear-Gaussian study [{elapsed_precise}] {bar:40} {pos}/{len} runs (eta {eta})",
    );
    let start = Instant::now();
    let outcome = linear_gaussian::run_in(&config, &args.out, mode, args.force, &bar);
    bar.finish_and_clear();
    // The library's errors name the file or flag concerned.
    let outcome = outcome.map_err(flag_error)?;
    crate::console::say(format_args!(
        "{}: {} cells x {} runs x {} steps: {} trajectories computed, {} skipped (already in {}), in {:.1} s",
        crate::common::run_name("linear-Gaussian study", mode),
        config.dims.len() * config.rhos.len(),
        config.runs,
        config.steps,
        outcome.computed,
        outcome.skipped,
        args.out.join("cells").display(),
        start.elapsed().as_secs_f64()
    ))?;
    crate::common::print_shard_note(mode, outcome.left_to_others, "trajectories")?;
    crate::common::print_written(&outcome.written)?;
    Ok(())
}

/// Turns a config error into a message naming the CLI flag.
fn flag_error(e: LgError) -> anyhow::Error {
    match e {
        LgError::Invalid { field, message } => anyhow::anyhow!("--{field}: {message}"),
        LgError::Store(StoreError::Mismatch { .. })
        | LgError::Shard(_)
        | LgError::Incomplete(_) => {
            anyhow::anyhow!("--{e}")
        }
        other => anyhow::Error::new(other),
    }
}
