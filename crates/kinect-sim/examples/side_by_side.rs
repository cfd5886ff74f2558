//! Renders `examples/demo_scene.ron` with depth-render's CPU rasteriser,
//! passes it through the simulator, and writes a picture with the simulated
//! frame next to a real Kinect-class frame from `assets/reference-depth/`
//! (same colour map; black = no reading), plus 3× crops of both.
//!
//! ```sh
//! cargo run --release -p kinect-sim --example side_by_side -- crates/kinect-sim/docs/side_by_side.png
//! ```

use std::path::{Path, PathBuf};

use depth_render::{BatchRenderer, Renderer, Scene};
use image::{Rgb, RgbImage};
use kinect_sim::{KinectConfig, KinectSim};

/// A blue–green–yellow–red ramp over [lo, hi] metres; black = no reading.
fn colour(z: f32, lo: f32, hi: f32) -> Rgb<u8> {
    if !z.is_finite() || z <= 0.0 {
        return Rgb([0, 0, 0]);
    }
    let t = ((z - lo) / (hi - lo)).clamp(0.0, 1.0);
    let stops = [
        (0.0, [48.0, 18.0, 160.0]),
        (0.25, [30.0, 130.0, 230.0]),
        (0.5, [40.0, 200.0, 120.0]),
        (0.75, [240.0, 220.0, 40.0]),
        (1.0, [220.0, 50.0, 30.0]),
    ];
    let i = stops
        .iter()
        .rposition(|s| s.0 <= t)
        .unwrap_or(0)
        .min(stops.len() - 2);
    let (a, b) = (stops[i], stops[i + 1]);
    let f = (t - a.0) / (b.0 - a.0);
    let c = |k: usize| (a.1[k] + f * (b.1[k] - a.1[k])) as u8;
    Rgb([c(0), c(1), c(2)])
}

fn paint(img: &mut RgbImage, depth: &[f32], w: u32, ox: u32, oy: u32, lo: f32, hi: f32) {
    for (i, &z) in depth.iter().enumerate() {
        img.put_pixel(ox + i as u32 % w, oy + i as u32 / w, colour(z, lo, hi));
    }
}

/// A `scale`× crop with the colour map stretched to the crop's own depth
/// range (2nd to 98th percentile), so that levels and noise show.
fn paint_crop(
    img: &mut RgbImage,
    depth: &[f32],
    w: u32,
    crop: (u32, u32, u32, u32),
    scale: u32,
    ox: u32,
    oy: u32,
) {
    let (cx, cy, cw, ch) = crop;
    let mut vals: Vec<f32> = (cy..cy + ch)
        .flat_map(|y| (cx..cx + cw).map(move |x| (y, x)))
        .map(|(y, x)| depth[(y * w + x) as usize])
        .filter(|z| z.is_finite())
        .collect();
    vals.sort_by(f32::total_cmp);
    let (lo, hi) = (vals[vals.len() / 50], vals[vals.len() * 49 / 50]);
    for y in 0..ch * scale {
        for x in 0..cw * scale {
            let z = depth[((cy + y / scale) * w + cx + x / scale) as usize];
            img.put_pixel(ox + x, oy + y, colour(z, lo, hi));
        }
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("side_by_side.png"));
    let here = Path::new(env!("CARGO_MANIFEST_DIR"));
    let scene = Scene::load(&here.join("examples/demo_scene.ron"))?;
    let cam = scene.camera;
    let mut ideal = vec![0.0f32; cam.pixel_count()];
    Renderer::cpu().render_batch(&cam, &scene.shapes, &scene.poses, &mut ideal)?;
    let sim = KinectSim::new(KinectConfig::default(), cam)?;
    let simulated = sim.simulate(&ideal, 1, 0)?;

    let real_path = here.join("../../assets/reference-depth/pcl_floor_frame0_mm.png");
    let real_img = image::open(&real_path)
        .map_err(|e| format!("{}: {e}", real_path.display()))?
        .into_luma16();
    let (rw, rh) = real_img.dimensions();
    let real: Vec<f32> = real_img
        .into_raw()
        .into_iter()
        .map(|v| {
            if v == 0 {
                f32::INFINITY
            } else {
                v as f32 / 1000.0
            }
        })
        .collect();

    let (w, h) = (cam.width, cam.height);
    assert_eq!((rw, rh), (w, h), "the reference frame is 640x480");
    let gap = 8;
    let scale = 3;
    let (crop_sim, crop_real) = ((80, 110, 106, 80), (100, 190, 106, 80));
    let crop_h = crop_sim.3 * scale;
    let mut img = RgbImage::from_pixel(2 * w + gap, h + gap + crop_h, Rgb([255, 255, 255]));
    let (lo, hi) = (0.6, 1.8);
    paint(&mut img, &simulated, w, 0, 0, lo, hi);
    paint(&mut img, &real, w, w + gap, 0, lo, hi);
    paint_crop(&mut img, &simulated, w, crop_sim, scale, 0, h + gap);
    paint_crop(&mut img, &real, w, crop_real, scale, w + gap, h + gap);
    // Mark the cropped regions.
    for (crop, ox) in [(crop_sim, 0), (crop_real, w + gap)] {
        let (cx, cy, cw, ch) = crop;
        for x in cx..cx + cw {
            img.put_pixel(ox + x, cy, Rgb([255, 255, 255]));
            img.put_pixel(ox + x, cy + ch - 1, Rgb([255, 255, 255]));
        }
        for y in cy..cy + ch {
            img.put_pixel(ox + cx, y, Rgb([255, 255, 255]));
            img.put_pixel(ox + cx + cw - 1, y, Rgb([255, 255, 255]));
        }
    }
    if let Some(dir) = out.parent() {
        std::fs::create_dir_all(dir)?;
    }
    img.save(&out)?;
    let holes =
        |d: &[f32]| d.iter().filter(|z| !z.is_finite()).count() as f64 / d.len() as f64 * 100.0;
    println!(
        "wrote {}: simulated frame {:.1} % no reading (ideal render {:.1} % empty), real frame {:.1} %",
        out.display(),
        holes(&simulated),
        holes(&ideal),
        holes(&real)
    );
    Ok(())
}
