//! `cpf-tracker simulate`: write a simulated multi-box depth sequence with
//! ground truth (see the `scene-sim` crate).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use depth_render::Camera;
use indicatif::{ProgressBar, ProgressStyle};
use kinect_sim::KinectConfig;
use scene_sim::{Scenario, SequenceStats, SimConfig, SimError, simulate_sequence};

/// Flags of `cpf-tracker simulate`.
#[derive(clap::Args)]
pub struct Args {
    /// Number of boxes (edges 6–25 cm, distinct within each box).
    #[arg(long, default_value_t = 3)]
    pub boxes: usize,
    /// Number of frames.
    #[arg(long, default_value_t = 90)]
    pub frames: usize,
    /// Seed of every random choice: box sizes, placement, motion, sensor noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Put a table below the boxes (the wall is always there).
    #[arg(long)]
    pub table: bool,
    /// Output directory (created; an existing sequence there is replaced).
    #[arg(long)]
    pub out: PathBuf,
    /// Frame rate in Hz (frame i is at time i / fps).
    #[arg(long, default_value_t = 30.0)]
    pub fps: f64,
    /// Image width in pixels; the intrinsics are scaled to keep the Kinect v1
    /// field of view (fx = 580·width/640, cx = width/2).
    #[arg(long, default_value_t = 640)]
    pub width: u32,
    /// Image height in pixels (fy = 580·height/480, cy = height/2).
    #[arg(long, default_value_t = 480)]
    pub height: u32,
    /// Write the ideal rendered depth instead of passing it through the
    /// Kinect v1 simulator.
    #[arg(long, conflicts_with = "kinect_config")]
    pub no_kinect: bool,
    /// Kinect simulator configuration (RON; fields left out take the
    /// defaults of kinect-sim).
    #[arg(long, value_name = "FILE")]
    pub kinect_config: Option<PathBuf>,
    /// Metres per PNG unit of the written depth (0.001 = millimetres).
    #[arg(long, default_value_t = 0.001)]
    pub depth_scale: f64,
    /// Largest box speed in m/s.
    #[arg(long, default_value_t = 0.3)]
    pub max_speed: f64,
    /// Largest box angular speed in degrees per second.
    #[arg(long, default_value_t = 90.0)]
    pub max_angular_speed: f64,
    /// Least visible fraction of every box in every frame, 0–1: pixels it
    /// covers in the image over the pixels of its whole silhouette (parts
    /// behind other boxes or outside the image count as hidden), checked on
    /// the image downsampled to about 160 pixels wide (a quarter of 640×480).
    /// A step that would hide any box
    /// more is retried reversed, then the box waits a frame, as for
    /// collisions. 0 turns the check off (boxes then only start ≥ 30 %
    /// visible).
    #[arg(long, default_value_t = 0.5)]
    pub min_visible: f64,
    /// Kind of scene: default (boxes floating independently), crowded (two
    /// depth layers, about 1.05 m and 1.6 m, sweeping sideways past each
    /// other at up to --max-speed, so near boxes hide far ones for long
    /// stretches), fast (the default with speed bursts to twice
    /// --max-speed and --max-angular-speed) or hidden (boxes crossing
    /// behind a thin screen, fully hidden for up to about a second; at most
    /// 12 boxes). crowded and hidden follow a scripted motion and ignore
    /// --min-visible. Every sequence records its speeds and visible
    /// fractions in OUT/stats.ron.
    #[arg(long, default_value = "default", value_parser = crate::filter_args::parse_scenario)]
    pub scenario: Scenario,
    /// Rough initial poses: T,R writes every box's initial pose T metres
    /// off (in a random direction) and R degrees turned (about a random
    /// axis) from its true first pose; the ground truth stays exact. For
    /// testing `track --init-iterations`.
    #[arg(long, value_name = "T,R", default_value = "0,0", value_parser = parse_init_error, allow_hyphen_values = true)]
    pub init_error: (f64, f64),
    /// Do not show a progress bar or the summary line.
    #[arg(long, short)]
    pub quiet: bool,
}

/// The camera of `width × height` with the Kinect v1 field of view.
fn camera(width: u32, height: u32) -> Camera {
    let k = Camera::KINECT_V1;
    Camera {
        width,
        height,
        fx: k.fx * width as f64 / k.width as f64,
        fy: k.fy * height as f64 / k.height as f64,
        cx: width as f64 / 2.0,
        cy: height as f64 / 2.0,
    }
}

/// Turns a configuration field name into its flag (`max_speed` → `--max-speed`).
fn flag(field: &str) -> String {
    match field {
        "camera.width" => "--width".into(),
        "camera.height" => "--height".into(),
        "kinect" => "--kinect-config".into(),
        f => format!("--{}", f.replace('_', "-")),
    }
}

/// Runs `cpf-tracker simulate`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let kinect = if args.no_kinect {
        None
    } else if let Some(path) = &args.kinect_config {
        Some(KinectConfig::load(path)?)
    } else {
        Some(KinectConfig::default())
    };
    let cfg = SimConfig {
        boxes: args.boxes,
        frames: args.frames,
        seed: args.seed,
        fps: args.fps,
        camera: camera(args.width, args.height),
        table: args.table,
        kinect,
        depth_scale: args.depth_scale,
        max_speed: args.max_speed,
        max_angular_speed: args.max_angular_speed.to_radians(),
        min_visible: args.min_visible,
        scenario: args.scenario,
        init_error: (args.init_error.0, args.init_error.1.to_radians()),
    };
    let progress = if args.quiet {
        ProgressBar::hidden()
    } else {
        let pb = ProgressBar::new(cfg.frames as u64);
        pb.set_style(
            ProgressStyle::with_template(
                "simulating {bar:40} {pos}/{len} frames [{elapsed_precise}, eta {eta}]",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        pb
    };
    let start = Instant::now();
    let result = simulate_sequence(&cfg, &args.out, &|done, total| {
        progress.set_length(total as u64);
        progress.set_position(done as u64);
    });
    progress.finish_and_clear();
    let seq = match result {
        Ok(seq) => seq,
        Err(SimError::Invalid { field, reason }) => {
            anyhow::bail!("{}: {reason}", flag(&field))
        }
        Err(SimError::Placement { boxes, placed, .. }) => anyhow::bail!(
            "--boxes: cannot place {boxes} boxes without collisions (only {placed} fit); use fewer boxes"
        ),
        Err(e) => return Err(e).with_context(|| format!("simulating into {}", args.out.display())),
    };
    if !args.quiet {
        eprintln!(
            "wrote {} frames of {} boxes ({}×{}, {} scenario) to {} in {:.1} s",
            seq.frame_count(),
            seq.objects().len(),
            cfg.camera.width,
            cfg.camera.height,
            cfg.scenario,
            args.out.display(),
            start.elapsed().as_secs_f64()
        );
        let stats_path = args.out.join(scene_sim::STATS_FILE);
        if let Ok(stats) = std::fs::read_to_string(&stats_path)
            .map_err(|e| e.to_string())
            .and_then(|t| ron::from_str::<SequenceStats>(&t).map_err(|e| e.to_string()))
        {
            let hidden = stats
                .boxes
                .iter()
                .map(|b| b.longest_hidden_s)
                .fold(0.0, f64::max);
            eprintln!(
                "speed p50/p90/max {:.2}/{:.2}/{:.2} m/s, angular p90/max {:.0}/{:.0} °/s, {:.1} % of box-frames under 30 % visible, longest fully hidden {:.2} s ({})",
                stats.speed_mps.p50,
                stats.speed_mps.p90,
                stats.speed_mps.max,
                stats.angular_speed_dps.p90,
                stats.angular_speed_dps.max,
                100.0 * stats.share_below_30,
                hidden,
                stats_path.display()
            );
        }
    }
    Ok(())
}

/// `--init-error T,R` (metres, degrees).
fn parse_init_error(s: &str) -> Result<(f64, f64), String> {
    let bad = || format!("expected T,R (metres, degrees), e.g. 0.05,25; got {s:?}");
    let (t, r) = s.split_once(',').ok_or_else(bad)?;
    let t: f64 = t.trim().parse().map_err(|_| bad())?;
    let r: f64 = r.trim().parse().map_err(|_| bad())?;
    if !(t.is_finite() && t >= 0.0 && r.is_finite() && (0.0..=180.0).contains(&r)) {
        return Err(format!(
            "needs a distance ≥ 0 and an angle in [0, 180], got {s:?}"
        ));
    }
    Ok((t, r))
}
