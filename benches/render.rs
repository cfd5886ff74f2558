//! Batch rendering throughput of the depth renderer: 1, 3 and 12 boxes at
//! 80×60, 160×120 and 320×240, batches of 2048 hypotheses, on the CPU
//! backend and (if an adapter exists) the wgpu backend, render-only with
//! readback and with the GPU-side reduction.
//!
//! Throughput is reported in tile pixels (Mpix/s = pixels / µs) by
//! criterion's `Elements` (so "Melem/s" reads as Mpix/s); hypotheses/s =
//! Mpix/s · 10⁶ / (width · height).
//!
//! ```text
//! cargo bench --bench render -- --warm-up-time 1 --measurement-time 3
//! CPF_BENCH_WGPU=0 cargo bench --bench render   # CPU only
//! ```

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use depth_render::{BatchRenderer, Camera, CpuRenderer, Shape, WgpuRenderer};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

const BATCH: usize = 2048;

/// `n` boxes spread over the view ~1.2 m away, jittered per hypothesis
/// (about a quarter of each tile covered with 12 boxes).
fn scene(n: usize, seed: u64) -> (Vec<Shape>, Vec<Isometry3<f32>>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let shapes: Vec<Shape> = (0..n)
        .map(|_| Shape::Box {
            size: [
                rng.random_range(0.08..0.16),
                rng.random_range(0.08..0.16),
                rng.random_range(0.08..0.16),
            ],
        })
        .collect();
    let cols = (n as f64).sqrt().ceil() as usize;
    let mut poses = Vec::with_capacity(BATCH * n);
    for _ in 0..BATCH {
        for i in 0..n {
            let (r, c) = (i / cols, i % cols);
            let spread = 0.8 / cols as f64;
            let x = -0.4 + spread * (c as f64 + 0.5) + rng.random_range(-0.01..0.01);
            let y = -0.3 + 0.6 / cols as f64 * (r as f64 + 0.5) + rng.random_range(-0.01..0.01);
            let axis = Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            );
            let rot =
                UnitQuaternion::from_scaled_axis(axis.normalize() * rng.random_range(0.0..3.0));
            let p = Isometry3::from_parts(
                Translation3::new(x, y, 1.2 + rng.random_range(-0.05..0.05)),
                rot,
            );
            poses.push(p.cast::<f32>());
        }
    }
    (shapes, poses)
}

fn sizes() -> [(u32, Camera); 3] {
    [8, 4, 2].map(|k| (k, Camera::KINECT_V1.downsample(k)))
}

fn bench_cpu(c: &mut Criterion) {
    let mut g = c.benchmark_group("render_cpu");
    g.sample_size(20);
    let mut r = CpuRenderer::new();
    for (_, cam) in sizes() {
        for n in [1, 3, 12] {
            let (shapes, poses) = scene(n, 1);
            let mut out = vec![0.0f32; BATCH * cam.pixel_count()];
            g.throughput(Throughput::Elements((BATCH * cam.pixel_count()) as u64));
            g.bench_function(
                BenchmarkId::new(
                    format!("{}x{}", cam.width, cam.height),
                    format!("{n}_boxes"),
                ),
                |b| b.iter(|| r.render_batch(&cam, &shapes, &poses, &mut out).unwrap()),
            );
        }
    }
    g.finish();
}

fn bench_wgpu(c: &mut Criterion) {
    if std::env::var("CPF_BENCH_WGPU").is_ok_and(|v| v == "0") {
        return;
    }
    let mut gpu = match WgpuRenderer::new() {
        Ok(g) => g,
        Err(e) => {
            eprintln!("skipping wgpu benchmarks: {e}");
            return;
        }
    };
    eprintln!("wgpu benchmarks on {}", gpu.info());
    let mut g = c.benchmark_group("render_wgpu");
    g.sample_size(10);
    for (_, cam) in sizes() {
        for n in [1, 3, 12] {
            let (shapes, poses) = scene(n, 1);
            let mut out = vec![0.0f32; BATCH * cam.pixel_count()];
            let size = format!("{}x{}", cam.width, cam.height);
            g.throughput(Throughput::Elements((BATCH * cam.pixel_count()) as u64));
            g.bench_function(
                BenchmarkId::new(format!("readback_{size}"), format!("{n}_boxes")),
                |b| b.iter(|| gpu.render_batch(&cam, &shapes, &poses, &mut out).unwrap()),
            );
        }
    }
    g.finish();
}

criterion_group!(benches, bench_cpu, bench_wgpu);
criterion_main!(benches);
