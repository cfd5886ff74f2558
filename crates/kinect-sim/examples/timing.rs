//! Minimum wall time per frame of the simulator on the demo scene, per
//! configuration (a quick check; the criterion bench is `benches/kinect.rs`).
//!
//! ```sh
//! cargo run --release -p kinect-sim --example timing
//! ```

use std::path::Path;
use std::time::Instant;

use depth_render::{BatchRenderer, Renderer, Scene};
use kinect_sim::{KinectConfig, KinectSim, Workspace};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/demo_scene.ron");
    let scene = Scene::load(&path)?;
    let cam = scene.camera;
    let mut ideal = vec![0.0f32; cam.pixel_count()];
    Renderer::cpu().render_batch(&cam, &scene.shapes, &scene.poses, &mut ideal)?;
    let mut cfgs = vec![
        ("defaults", KinectConfig::default()),
        ("all off", KinectConfig::all_off()),
    ];
    let mut c = KinectConfig::all_off();
    c.shadows.enabled = true;
    cfgs.push(("shadows", c));
    let mut c = KinectConfig::all_off();
    c.quantisation.enabled = true;
    c.dropout.enabled = true;
    cfgs.push(("quantisation + dropout", c));
    let mut c = KinectConfig::default();
    c.perlin_noise.enabled = false;
    cfgs.push(("defaults without noise", c));
    // `timing NAME` runs only the configuration whose name starts with NAME.
    let only = std::env::args().nth(1);
    for (name, cfg) in cfgs {
        if only.as_ref().is_some_and(|o| !name.starts_with(o.as_str())) {
            continue;
        }
        let sim = KinectSim::new(cfg, cam)?;
        let mut ws = Workspace::new();
        let mut out = vec![0.0f32; cam.pixel_count()];
        let mut best = f64::INFINITY;
        for frame in 0..100 {
            let t = Instant::now();
            sim.simulate_into(&ideal, 7, frame, &mut out, &mut ws)?;
            best = best.min(t.elapsed().as_secs_f64());
        }
        println!("{name:>24}: {:.2} ms (minimum of 100 frames)", best * 1e3);
    }
    Ok(())
}
