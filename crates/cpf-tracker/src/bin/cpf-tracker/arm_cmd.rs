//! `cpf-tracker experiment arm`: PF vs CPF per joint vs CPF per limb on the
//! 30-joint two-arm robot (see `cpf_tracker::experiments::arm`).

use std::path::PathBuf;
use std::time::Instant;

use cpf_tracker::experiments::arm::{ArmConfig, ArmError, OUTPUT_FILES, arm_filter, run_arm};

/// Flags of `experiment arm`. The defaults (3 runs × 3 filters, 60 frames)
/// take a few minutes on 2 cores; `--paper` runs 10 runs of 300 frames.
#[derive(clap::Args)]
pub struct Args {
    /// Seed of the simulated sequence.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Frames of the sequence, at 30 Hz [default: 60; 300 with --paper].
    #[arg(long)]
    frames: Option<usize>,
    /// Tracking runs per filter (run k tracks with seed k) [default: 3; 10
    /// with --paper].
    #[arg(long)]
    runs: Option<usize>,
    #[command(flatten)]
    resampling: crate::filter_args::ResamplingArgs,
    #[command(flatten)]
    joints: crate::filter_args::JointArgs,
    #[command(flatten)]
    pixel: crate::filter_args::PixelArgs,
    #[command(flatten)]
    fine: crate::filter_args::FineArgs,
    /// The robot to simulate and track: a robot description (RON, or URDF
    /// for .urdf), e.g. assets/robots/two_arm_coupled.ron (the hands
    /// coupled as a BarrettHand's) [default: the shipped two-arm robot,
    /// assets/robots/two_arm.ron].
    #[arg(long, value_name = "FILE")]
    robot: Option<std::path::PathBuf>,
    /// How the simulator moves the arm joints: sinusoids (smooth, the arms
    /// crossing) or point-to-point (pauses and minimum-jerk moves peaking
    /// at 51–60°/s; see simulate --help).
    #[arg(long, value_name = "sinusoids|point-to-point", default_value = "sinusoids", value_parser = parse_motion)]
    motion: scene_sim::robot_scene::RobotMotionLaw,
    /// The paper's scale and the authors' resampling and joint process: 10
    /// runs of 300 frames, multinomial at kl:2, the Wiener process at σ =
    /// 0.2; flags given explicitly override it.
    #[arg(long)]
    paper: bool,
    /// Likelihood evaluations per frame, shared equally by the blocks.
    #[arg(long, default_value_t = 2000)]
    evals: usize,
    /// Filters, comma-separated: pf, cpf (one block per joint), cpf-limb
    /// (one block per arm and per hand), cpf-coupled (one block per
    /// coupled group of the robot file: shoulder, elbow, wrist, spreads,
    /// fingers).
    #[arg(long, value_delimiter = ',', default_value = "pf,cpf,cpf-limb")]
    filters: Vec<String>,
    /// Keep every k-th pixel of the 640×480 depth images.
    #[arg(long, default_value_t = 8)]
    downsample: u32,
    /// Ideal rendered depth instead of the Kinect v1 simulator.
    #[arg(long)]
    no_kinect: bool,
    /// Start over in a directory that holds a run with other parameters.
    /// Refused with --shard and --merge.
    #[arg(long)]
    force: bool,
    /// Compute only shard K of N of the missing cells (cell i, filters then
    /// runs from 0, belongs to the shard with i mod N = K-1); writes no
    /// summary.
    #[arg(long, value_name = "K/N")]
    shard: Option<String>,
    /// Compute nothing: write the summaries from the cells in OUT.
    #[arg(long)]
    merge: bool,
    /// Output directory (resumable): params.ron, cells/, summary.csv,
    /// summary.md, joint_rmse_over_time.png, per_joint.png.
    #[arg(long)]
    out: PathBuf,
    /// No progress bar.
    #[arg(long, short)]
    quiet: bool,
}

/// Runs the experiment.
pub fn run(args: Args) -> anyhow::Result<()> {
    let filters = args
        .filters
        .iter()
        .map(|s| {
            arm_filter(s.trim()).ok_or_else(|| {
                anyhow::anyhow!("--filters: unknown filter {s:?} (pf, cpf, cpf-limb, cpf-coupled)")
            })
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let preset = if args.paper {
        tracker::track::TrackConfig::paper()
    } else {
        tracker::track::TrackConfig::default()
    };
    let model_base = if args.paper {
        tracker::depth_model::ModelSettings::paper()
    } else {
        tracker::depth_model::ModelSettings::default()
    };
    let model = args.pixel.settings(args.joints.settings(model_base)?)?;
    let cfg = ArmConfig {
        seed: args.seed,
        frames: args.frames.unwrap_or(if args.paper { 300 } else { 60 }),
        runs: args.runs.unwrap_or(if args.paper { 10 } else { 3 }),
        evals: args.evals,
        downsample: args.downsample,
        kinect: !args.no_kinect,
        filters,
        scheme: args.resampling.scheme_or(preset.scheme),
        criterion: args.resampling.criterion_or(preset.criterion),
        joint_sigma: model.joint_sigma,
        joint_process: model.joint_process,
        pixel_sigma: model.pixel_sigma,
        pixel_sigma_quad: model.pixel_sigma_quad,
        tail_weight: model.tail_weight,
        robot: args.robot.clone(),
        motion: args.motion,
        // Settings of the regions are not recorded while they are off.
        fine: match args.fine.config(Default::default()) {
            f if f.mode == tracker::fine::FineMode::Off => Default::default(),
            f => f,
        },
    };
    cfg.validate().map_err(|e| anyhow::anyhow!("--{e}"))?;
    let mode = crate::common::mode(args.shard.as_deref(), args.merge, args.force)?;
    let bar = crate::common::progress_bar(
        args.quiet,
        "arm {bar:40} {pos}/{len} runs {elapsed} (eta {eta})",
    );
    let t0 = Instant::now();
    let cells = run_arm(&cfg, &args.out, mode, args.force, &bar);
    bar.finish_and_clear();
    let cells = cells.map_err(|e| match e {
        // As every experiment's merge: the line names the flag.
        ArmError::Incomplete(_) => anyhow::anyhow!("--{e}"),
        other => anyhow::Error::new(other),
    })?;
    if !args.quiet {
        crate::console::say(format_args!(
            "arm: {} runs in {:.1} s",
            cells.len(),
            t0.elapsed().as_secs_f64()
        ))?;
        if mode.summarises() {
            let paths: Vec<PathBuf> = OUTPUT_FILES.iter().map(|f| args.out.join(f)).collect();
            crate::common::print_written(&paths)?;
        }
    }
    Ok(())
}

/// A clap value parser for `--motion`.
fn parse_motion(s: &str) -> Result<scene_sim::robot_scene::RobotMotionLaw, String> {
    s.parse()
}
