//! Renders a scene file with the renderer's public API and writes both the
//! 16-bit depth PNG and an 8-bit preview (near = bright, no surface = black).
//!
//! ```text
//! cargo run -p depth-render --example render_scene -- assets/scenes/twelve_boxes.ron /tmp/twelve
//! ```
//! writes `/tmp/twelve.png` (depth, millimetres) and `/tmp/twelve_preview.png`.

use std::path::{Path, PathBuf};

use depth_render::{BackendChoice, BatchRenderer, NO_SURFACE, Renderer, Scene};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let scene_path = PathBuf::from(
        args.next()
            .unwrap_or_else(|| "assets/scenes/three_boxes_table.ron".into()),
    );
    let stem = PathBuf::from(args.next().unwrap_or_else(|| "/tmp/depth".into()));
    let backend: BackendChoice = args.next().as_deref().unwrap_or("auto").parse()?;

    let scene = Scene::load(&scene_path)?;
    let mut renderer = Renderer::new(backend)?;
    println!("{}", renderer.info());
    let cam = scene.camera;
    let mut depth = vec![0.0f32; cam.pixel_count()];
    renderer.render_batch(&cam, &scene.shapes, &scene.poses, &mut depth)?;

    let depth_path = stem.with_extension("png");
    depth_render::png::write_depth_png(&depth_path, cam.width, cam.height, &depth, 0.001)?;
    let finite: Vec<f32> = depth.iter().copied().filter(|d| *d != NO_SURFACE).collect();
    let lo = finite.iter().copied().fold(f32::INFINITY, f32::min);
    let hi = finite.iter().copied().fold(0.0f32, f32::max);
    println!(
        "{} pixels of {} covered, depth {lo:.3}..{hi:.3} m → {}",
        finite.len(),
        depth.len(),
        depth_path.display()
    );
    write_preview(&preview_path(&stem), cam.width, cam.height, &depth, lo, hi)?;
    Ok(())
}

fn preview_path(stem: &Path) -> PathBuf {
    let name = stem
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    stem.with_file_name(format!("{name}_preview.png"))
}

fn write_preview(
    path: &Path,
    w: u32,
    h: u32,
    depth: &[f32],
    lo: f32,
    hi: f32,
) -> Result<(), Box<dyn std::error::Error>> {
    let span = (hi - lo).max(1e-6);
    let px: Vec<u8> = depth
        .iter()
        .map(|&d| {
            if d == NO_SURFACE {
                0
            } else {
                (255.0 - 200.0 * (d - lo) / span) as u8
            }
        })
        .collect();
    image::GrayImage::from_raw(w, h, px)
        .ok_or("preview size")?
        .save(path)?;
    println!("preview → {}", path.display());
    Ok(())
}
