//! Kinect simulation speed: one 640×480 frame of the demo scene (floor and
//! four boxes, `crates/kinect-sim/examples/demo_scene.ron`) through the
//! default simulator, single-threaded (the simulator's speed goal: ≤ 20 ms
//! per frame on one core). Also each effect alone, to see where the time goes.
//!
//! ```sh
//! cargo bench --bench kinect -- --warm-up-time 1 --measurement-time 3
//! ```

use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use depth_render::{BatchRenderer, Renderer, Scene};
use kinect_sim::{KinectConfig, KinectSim, Workspace};

fn bench(c: &mut Criterion) {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("crates/kinect-sim/examples/demo_scene.ron");
    let scene = Scene::load(&path).expect("demo scene");
    let cam = scene.camera;
    let mut ideal = vec![0.0f32; cam.pixel_count()];
    Renderer::cpu()
        .render_batch(&cam, &scene.shapes, &scene.poses, &mut ideal)
        .expect("render");

    let only = |name: &str, f: fn(&mut KinectConfig)| {
        let mut cfg = KinectConfig::all_off();
        f(&mut cfg);
        (name.to_string(), cfg)
    };
    let configs = vec![
        ("defaults".to_string(), KinectConfig::default()),
        only("shadows_only", |c| c.shadows.enabled = true),
        only("quantisation_only", |c| c.quantisation.enabled = true),
        only("dropout_only", |c| {
            c.quantisation.enabled = true;
            c.dropout.enabled = true
        }),
        only("perlin_only", |c| c.perlin_noise.enabled = true),
        only("gaussian_only", |c| c.gaussian_noise.enabled = true),
    ];
    let mut group = c.benchmark_group("kinect_640x480");
    for (name, cfg) in configs {
        let sim = KinectSim::new(cfg, cam).expect("config");
        let mut ws = Workspace::new();
        let mut out = vec![0.0f32; cam.pixel_count()];
        let mut frame = 0u64;
        group.bench_function(name, |b| {
            b.iter(|| {
                frame += 1;
                sim.simulate_into(&ideal, 7, frame, &mut out, &mut ws)
                    .expect("simulate");
                std::hint::black_box(&out);
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
