//! `cpf-tracker simulate`: write a simulated multi-box depth sequence with
//! ground truth, or with `--robot FILE` a robot sequence with ground-truth
//! joint values, and with `--robot FILE --boxes N` a mixed one: N free
//! boxes moving in front of the robot (see the `scene-sim` crate).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use depth_render::Camera;
use indicatif::{ProgressBar, ProgressStyle};
use kinect_sim::KinectConfig;
use robot::RobotDescription;
use scene_sim::robot_scene::{RobotSimConfig, RobotStats, simulate_robot_sequence};
use scene_sim::{Scenario, SequenceStats, SimConfig, SimError, simulate_sequence};
use sequence::{Sequence, SequenceRobot};

/// `--max-angular-speed` when not given, degrees per second.
const DEFAULT_MAX_ANGULAR_SPEED_DPS: f64 = 90.0;

/// Flags of `cpf-tracker simulate`.
#[derive(clap::Args)]
pub struct Args {
    /// Simulate this robot instead of boxes: a robot description (the
    /// robot crate's RON, or URDF for a .urdf extension; e.g.
    /// assets/robots/two_arm.ron). The robot stands on a table in front of
    /// a wall, seen from its description's root pose (URDF: 1.75 m in
    /// front, 1.05 m up); every joint moves smoothly and independently
    /// within its limits (sums of sinusoids), fingers open and close, and
    /// arms in groups left_arm/right_arm swing across each other every 4 s
    /// (first crossing at 2 s). The description is copied into OUT; the
    /// sequence holds the ground-truth joint values of every frame and
    /// OUT/stats.ron the joint speeds and per-link visible fractions. With
    /// --boxes N, N free boxes (box0, …) also move in front of the robot,
    /// hiding parts of it (see --boxes). --table, --scenario and
    /// --init-error are for box sequences only.
    #[arg(long, value_name = "FILE", conflicts_with_all = ["table", "scenario", "init_error"])]
    pub robot: Option<PathBuf>,
    /// With --robot: largest speed of any joint but finger flexion, degrees
    /// per second.
    #[arg(long, default_value_t = 90.0, requires = "robot")]
    pub max_joint_speed: f64,
    /// With --robot: largest speed of a finger flexion joint, degrees per
    /// second.
    #[arg(long, default_value_t = 180.0, requires = "robot")]
    pub max_finger_speed: f64,
    /// With --robot: do not swing the arms across each other (every joint
    /// then moves on its own only).
    #[arg(long, requires = "robot")]
    pub no_cross: bool,
    /// With --robot: how the arm joints move. sinusoids: every joint a
    /// smooth sum of sinusoids, the arms crossing. point-to-point: each arm
    /// pauses (up to 0.3 s), then moves all its joints at once to a random
    /// target (each joint by 0.35–0.7 rad, within 0.7 rad of the
    /// description's initial value) along a minimum-jerk profile whose
    /// fastest joint peaks at 51–60°/s (at most --max-joint-speed), as a
    /// manipulator moves between grasps; the
    /// fingers move as with sinusoids and the arms do not cross on purpose.
    #[arg(long, value_name = "sinusoids|point-to-point", default_value = "sinusoids", requires = "robot", value_parser = parse_motion)]
    pub motion: scene_sim::robot_scene::RobotMotionLaw,
    /// Number of boxes (edges 6–25 cm, distinct within each box) [default:
    /// 3; with --robot: 0]. With --robot the boxes move by the same rules
    /// in a depth slab in front of the robot: centres from 0.8 m to the
    /// robot's nearest point over the sequence less 22 cm (the largest
    /// box's half-diagonal and 2 cm), so they never touch it but may hide
    /// it; the sequence then holds both the boxes' ground-truth poses and
    /// the robot's joints, and OUT/stats.ron the boxes' speeds and visible
    /// fractions too (link visible fractions count the boxes as occluders).
    #[arg(long)]
    pub boxes: Option<usize>,
    /// Number of frames.
    #[arg(long, default_value_t = 90)]
    pub frames: usize,
    /// Seed of every random choice: box sizes, placement, motion (with
    /// --robot: the joint motion and the boxes'), sensor noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Put a table below the boxes (the wall is always there). Box
    /// sequences only: a --robot scene always has its table.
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
    /// Largest box speed in m/s [default: 0.3]. With --robot: of the free
    /// boxes (needs --boxes N ≥ 1).
    #[arg(long)]
    pub max_speed: Option<f64>,
    /// Largest box angular speed in degrees per second [default: 90]. With
    /// --robot: of the free boxes (needs --boxes N ≥ 1).
    #[arg(long)]
    pub max_angular_speed: Option<f64>,
    /// Least visible fraction of every box in every frame, 0–1: pixels it
    /// covers in the image over the pixels of its whole silhouette (parts
    /// behind other boxes or outside the image count as hidden), checked on
    /// the image downsampled to about 160 pixels wide (a quarter of 640×480).
    /// A step that would hide any box
    /// more is retried reversed, then the box waits a frame, as for
    /// collisions. 0 turns the check off (boxes then only start ≥ 30 %
    /// visible). [default: 0.5] With --robot (needs --boxes N ≥ 1): the
    /// same rule among the free boxes, the wall and the table (the robot is
    /// always behind the boxes, so it never hides one); the robot's links
    /// have no such bound.
    #[arg(long)]
    pub min_visible: Option<f64>,
    /// Kind of scene: default (boxes floating independently), crowded (two
    /// depth layers, about 1.05 m and 1.6 m, sweeping sideways past each
    /// other at up to --max-speed, so near boxes hide far ones for long
    /// stretches), fast (the default with speed bursts to twice
    /// --max-speed and --max-angular-speed) or hidden (boxes crossing
    /// behind a thin screen, fully hidden for up to about a second; at most
    /// 12 boxes) or handheld (still boxes on a table and on the wall behind
    /// it, filmed by a hand-held camera moving at typically 0.2–0.5 m/s and
    /// 30–90°/s with pauses and shakes; OUT/stats.ron adds the camera's
    /// speeds). crowded, hidden and handheld follow a scripted motion and
    /// ignore --min-visible (handheld also --table, --max-speed and
    /// --max-angular-speed). Every sequence records its speeds and visible
    /// fractions in OUT/stats.ron. Box sequences only.
    #[arg(long, default_value = "default", value_parser = crate::filter_args::parse_scenario)]
    pub scenario: Scenario,
    /// Rough initial poses: T,R writes every box's initial pose T metres
    /// off (in a random direction) and R degrees turned (about a random
    /// axis) from its true first pose; the ground truth stays exact. For
    /// testing `track --init-iterations`. Box sequences only.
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

/// The progress bar (hidden with `--quiet`).
fn progress_bar(quiet: bool, frames: usize) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(frames as u64);
    pb.set_style(
        ProgressStyle::with_template(
            "simulating {bar:40} {pos}/{len} frames [{elapsed_precise}, eta {eta}]",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    pb
}

/// Runs `simulate` (given the progress callback) under a progress bar and
/// turns its errors into one line naming the flag; `place` says where the
/// boxes did not fit (`""`, or `" in front of the robot"`).
fn with_progress(
    args: &Args,
    frames: usize,
    place: &str,
    simulate: impl FnOnce(scene_sim::Progress<'_>) -> Result<Sequence, SimError>,
) -> anyhow::Result<Sequence> {
    let progress = progress_bar(args.quiet, frames);
    let result = simulate(&|done, total| {
        progress.set_length(total as u64);
        progress.set_position(done as u64);
    });
    progress.finish_and_clear();
    match result {
        Ok(seq) => Ok(seq),
        Err(SimError::Invalid { field, reason }) => {
            anyhow::bail!("{}: {reason}", flag(&field))
        }
        Err(SimError::Placement { boxes, placed, .. }) => anyhow::bail!(
            "--boxes: cannot place {boxes} boxes{place} without collisions (only {placed} fit); use fewer boxes"
        ),
        Err(e) => Err(e).with_context(|| format!("simulating into {}", args.out.display())),
    }
}

/// The `stats.ron` the simulator wrote at `path`, if it reads (the summary
/// lines are skipped otherwise).
fn read_stats<T: serde::de::DeserializeOwned>(path: &std::path::Path) -> Option<T> {
    let text = std::fs::read_to_string(path).ok()?;
    ron::from_str(&text).ok()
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
    if let Some(path) = &args.robot {
        return run_robot(&args, path, kinect);
    }
    let box_defaults = SimConfig::default();
    let cfg = SimConfig {
        boxes: args.boxes.unwrap_or(box_defaults.boxes),
        frames: args.frames,
        seed: args.seed,
        fps: args.fps,
        camera: camera(args.width, args.height),
        table: args.table,
        kinect,
        depth_scale: args.depth_scale,
        max_speed: args.max_speed.unwrap_or(box_defaults.max_speed),
        max_angular_speed: args
            .max_angular_speed
            .unwrap_or(DEFAULT_MAX_ANGULAR_SPEED_DPS)
            .to_radians(),
        min_visible: args.min_visible.unwrap_or(box_defaults.min_visible),
        scenario: args.scenario,
        init_error: (args.init_error.0, args.init_error.1.to_radians()),
        ..box_defaults
    };
    let start = Instant::now();
    let seq = with_progress(&args, cfg.frames, "", |p| {
        simulate_sequence(&cfg, &args.out, p)
    })?;
    if !args.quiet {
        crate::console::note(format_args!(
            "wrote {} frames of {} boxes ({}×{}, {} scenario) to {} in {:.1} s",
            seq.frame_count(),
            seq.objects().len(),
            cfg.camera.width,
            cfg.camera.height,
            cfg.scenario,
            args.out.display(),
            start.elapsed().as_secs_f64()
        ));
        let stats_path = args.out.join(scene_sim::STATS_FILE);
        if let Some(stats) = read_stats::<SequenceStats>(&stats_path) {
            let hidden = stats
                .boxes
                .iter()
                .map(|b| b.longest_hidden_s)
                .fold(0.0, f64::max);
            crate::console::note(format_args!(
                "speed p50/p90/max {:.2}/{:.2}/{:.2} m/s, angular p90/max {:.0}/{:.0} °/s, {:.1} % of box-frames under 30 % visible, longest fully hidden {:.2} s ({})",
                stats.speed_mps.p50,
                stats.speed_mps.p90,
                stats.speed_mps.max,
                stats.angular_speed_dps.p90,
                stats.angular_speed_dps.max,
                100.0 * stats.share_below_30,
                hidden,
                stats_path.display()
            ));
        }
    }
    Ok(())
}

/// `cpf-tracker simulate --robot FILE`.
fn run_robot(
    args: &Args,
    path: &std::path::Path,
    kinect: Option<KinectConfig>,
) -> anyhow::Result<()> {
    // The robot crate's errors name the file and the field.
    let defaults = RobotSimConfig::default();
    let boxes = args.boxes.unwrap_or(defaults.boxes);
    if boxes == 0 {
        for (given, flag) in [
            (args.max_speed.is_some(), "--max-speed"),
            (args.max_angular_speed.is_some(), "--max-angular-speed"),
            (args.min_visible.is_some(), "--min-visible"),
        ] {
            if given {
                anyhow::bail!(
                    "{flag}: with --robot it applies to the free boxes; give --boxes N (N ≥ 1) too"
                );
            }
        }
    }
    let name = RobotDescription::load(path)?.name;
    let robot = SequenceRobot::from_file(name, path, None, Vec::new())?;
    let cfg = RobotSimConfig {
        frames: args.frames,
        seed: args.seed,
        fps: args.fps,
        camera: camera(args.width, args.height),
        kinect,
        depth_scale: args.depth_scale,
        max_joint_speed: args.max_joint_speed.to_radians(),
        max_finger_speed: args.max_finger_speed.to_radians(),
        cross: !args.no_cross,
        motion: args.motion,
        boxes,
        max_speed: args.max_speed.unwrap_or(defaults.max_speed),
        max_angular_speed: args
            .max_angular_speed
            .unwrap_or(DEFAULT_MAX_ANGULAR_SPEED_DPS)
            .to_radians(),
        min_visible: args.min_visible.unwrap_or(defaults.min_visible),
        ..defaults
    };
    let start = Instant::now();
    let seq = with_progress(args, cfg.frames, " in front of the robot", |p| {
        simulate_robot_sequence(&cfg, &robot, &args.out, p)
    })?;
    if !args.quiet {
        let stats_path = args.out.join(scene_sim::STATS_FILE);
        let stats = read_stats::<RobotStats>(&stats_path);
        let with_boxes = match stats.as_ref().and_then(|s| s.boxes.as_ref()) {
            Some(b) => format!(
                " and {} boxes (centres {:.2}–{:.2} m from the camera, the robot's nearest point at {:.2} m)",
                seq.objects().len(),
                b.depth_slab_m.0,
                b.depth_slab_m.1,
                b.robot_nearest_m
            ),
            None if !seq.objects().is_empty() => format!(" and {} boxes", seq.objects().len()),
            None => String::new(),
        };
        crate::console::note(format_args!(
            "wrote {} frames of robot \"{}\" ({} joints, {}×{}){with_boxes} to {} in {:.1} s",
            seq.frame_count(),
            robot.name(),
            robot.dof(),
            cfg.camera.width,
            cfg.camera.height,
            args.out.display(),
            start.elapsed().as_secs_f64()
        ));
        if let Some(stats) = stats {
            let least = stats
                .links
                .iter()
                .min_by(|a, b| a.visible_mean.total_cmp(&b.visible_mean));
            let count = |n: Option<usize>| n.map_or("-".to_string(), |n| n.to_string());
            crate::console::note(format_args!(
                "joint speed p50/p90/max {:.0}/{:.0}/{:.0} °/s, palms crossed in {} frames, arms touching in {} frames, least visible link {} ({:.0} % on average) ({})",
                stats.joint_speed_dps.p50,
                stats.joint_speed_dps.p90,
                stats.joint_speed_dps.max,
                count(stats.crossed_frames),
                count(stats.arm_contact_frames),
                least.map_or("-", |l| l.name.as_str()),
                100.0 * least.map_or(0.0, |l| l.visible_mean),
                stats_path.display()
            ));
            if let Some(b) = &stats.boxes {
                crate::console::note(format_args!(
                    "boxes: speed p50/p90/max {:.2}/{:.2}/{:.2} m/s, angular p90/max {:.0}/{:.0} °/s, {:.1} % of box-frames under 30 % visible, {} box-frames held still",
                    b.speed_mps.p50,
                    b.speed_mps.p90,
                    b.speed_mps.max,
                    b.angular_speed_dps.p90,
                    b.angular_speed_dps.max,
                    100.0 * b.share_below_30,
                    b.held
                ));
            }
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

/// A clap value parser for `--motion`.
fn parse_motion(s: &str) -> Result<scene_sim::robot_scene::RobotMotionLaw, String> {
    s.parse()
}
