//! `cpf-tracker render SCENE.ron --out depth.png`: renders a scene file to a
//! 16-bit grey depth PNG (value = round(depth / depth-scale), 0 = no
//! surface) and prints which backend and adapter rendered it.
//!
//! Rendering ([`render_scene`]) and writing ([`write_png`]) are separate
//! steps so that sensor simulation can be slotted in between.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use depth_render::{BackendChoice, BackendInfo, BatchRenderer, NO_SURFACE, Renderer, Scene};

/// Flags of `cpf-tracker render`.
#[derive(clap::Args)]
pub struct Args {
    /// Scene file (RON): a camera and a list of boxes with camera-from-object poses.
    pub scene: PathBuf,
    /// Output depth image: 16-bit grey PNG, value = round(depth / depth-scale), 0 = no surface.
    #[arg(long)]
    pub out: PathBuf,
    /// Renderer backend: auto (wgpu on a hardware GPU, else cpu), cpu or wgpu (any adapter,
    /// software ones included).
    #[arg(long, default_value = "auto", value_parser = parse_backend)]
    pub backend: BackendChoice,
    /// Metres per PNG unit (0.001 = millimetres; TUM RGB-D uses 0.0002). Depths beyond
    /// 65535 units are written as 0 (no reading), not clamped.
    #[arg(long, default_value_t = 0.001)]
    pub depth_scale: f64,
    /// Pass the rendered depth through the Kinect v1 simulator (kinect-sim): projector
    /// shadows, 1/8-pixel disparity quantisation, edge dropout, disparity noise.
    #[arg(long)]
    pub kinect: bool,
    /// Seed of the simulator's random draws (with --kinect); the same seed gives the same image.
    #[arg(long, default_value_t = 0, requires = "kinect")]
    pub seed: u64,
    /// Simulator configuration file (RON, any subset of kinect-sim's KinectConfig fields; the
    /// rest take the defaults). Implies --kinect.
    #[arg(long, value_name = "FILE.ron")]
    pub kinect_config: Option<PathBuf>,
}

/// Parses `--backend`.
fn parse_backend(s: &str) -> Result<BackendChoice, String> {
    s.parse::<BackendChoice>().map_err(|e| e.to_string())
}

/// Renders `scene` on the chosen backend: the depth image (row-major,
/// metres, [`NO_SURFACE`] where nothing renders) and what rendered it.
pub fn render_scene(
    scene: &Scene,
    backend: BackendChoice,
) -> anyhow::Result<(Vec<f32>, BackendInfo)> {
    let mut renderer = Renderer::new(backend)?;
    let info = renderer.info();
    let cam = &scene.camera;
    let max = renderer.max_dimension();
    for (field, v) in [("camera.width", cam.width), ("camera.height", cam.height)] {
        if v > max {
            bail!(
                "{field}: {v} exceeds the {} backend's maximum image side {max}",
                backend_name(&info)
            );
        }
    }
    let mut depth = vec![0.0f32; cam.pixel_count()];
    renderer.render_batch(cam, &scene.shapes, &scene.poses, &mut depth)?;
    Ok((depth, info))
}

/// Short name of a backend for messages.
fn backend_name(info: &BackendInfo) -> &'static str {
    match info.backend {
        depth_render::Backend::Cpu => "cpu",
        depth_render::Backend::Wgpu => "wgpu",
    }
}

/// Writes a depth image as a 16-bit PNG, atomically (`depth_render::atomic`).
pub fn write_png(
    path: &Path,
    width: u32,
    height: u32,
    depth: &[f32],
    depth_scale: f64,
) -> anyhow::Result<()> {
    depth_render::png::write_depth_png(path, width, height, depth, depth_scale)?;
    Ok(())
}

/// Runs `cpf-tracker render`.
pub fn run(args: Args) -> anyhow::Result<()> {
    if !(args.depth_scale.is_finite() && args.depth_scale > 0.0) {
        bail!(
            "--depth-scale: must be finite and > 0, got {}",
            args.depth_scale
        );
    }
    let scene = Scene::load(&args.scene)?;
    let (depth, info) =
        render_scene(&scene, args.backend).with_context(|| format!("{}", args.scene.display()))?;
    let cam = scene.camera;
    // Optional sensor simulation between rendering and writing.
    let kinect = match &args.kinect_config {
        Some(path) => Some(kinect_sim::KinectConfig::load(path)?),
        None => args.kinect.then(kinect_sim::KinectConfig::default),
    };
    let depth = match kinect {
        Some(cfg) => kinect_sim::KinectSim::new(cfg, cam)
            .and_then(|sim| sim.simulate(&depth, args.seed, 0))
            .with_context(|| format!("{}: Kinect simulation", args.scene.display()))?,
        None => depth,
    };
    write_png(&args.out, cam.width, cam.height, &depth, args.depth_scale)?;
    let covered = depth.iter().filter(|d| **d != NO_SURFACE).count();
    let too_far = depth
        .iter()
        .filter(|d| d.is_finite() && (**d as f64 / args.depth_scale).round() > u16::MAX as f64)
        .count();
    crate::console::say(format_args!("rendered with {info}"))?;
    if let Some(cfg) = &kinect {
        let read = depth.iter().filter(|d| d.is_finite()).count();
        crate::console::say(format_args!(
            "Kinect simulation (seed {}, baseline {} m): {read} of {} pixels with a reading",
            args.seed,
            cfg.baseline_m,
            cam.pixel_count()
        ))?;
    }
    crate::console::say(format_args!(
        "{} → {}: {}×{}, {} objects, {covered} of {} pixels with a surface",
        args.scene.display(),
        args.out.display(),
        cam.width,
        cam.height,
        scene.shapes.len(),
        cam.pixel_count()
    ))?;
    if too_far > 0 {
        crate::console::say(format_args!(
            "note: {too_far} pixels lie beyond 65535 × {} m and were written as 0 (no reading)",
            args.depth_scale
        ))?;
    }
    Ok(())
}
