//! Times the CPU batch renderer on one thread and on all threads: 2048
//! hypotheses of `N` boxes (default 12) at 80×60.
//!
//! ```text
//! cargo run --release -p depth-render --example raster_timing -- 12
//! ```

use std::time::Instant;

use depth_render::{Camera, Rasterizer, Shape, cpu};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let n: usize = std::env::args()
        .nth(1)
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(12);
    let cam = Camera::KINECT_V1.downsample(8);
    let shapes = vec![
        Shape::Box {
            size: [0.12, 0.1, 0.14]
        };
        n
    ];
    let hyps = 2048;
    let cols = (n as f64).sqrt().ceil() as usize;
    let mut poses = Vec::with_capacity(hyps * n);
    for h in 0..hyps {
        for i in 0..n {
            let (r, c) = (i / cols, i % cols);
            let x = -0.4 + 0.8 / cols as f64 * (c as f64 + 0.5);
            let y = -0.3 + 0.6 / cols as f64 * (r as f64 + 0.5);
            let a =
                Vector3::new(0.3, 1.0, 0.2 + h as f64 * 1e-3).normalize() * (0.5 + i as f64 * 0.2);
            poses.push(
                Isometry3::from_parts(
                    Translation3::new(x, y, 1.2),
                    UnitQuaternion::from_scaled_axis(a),
                )
                .cast::<f32>(),
            );
        }
    }
    let tile = cam.pixel_count();
    let mut out = vec![0.0f32; hyps * tile];
    // Single thread.
    let r = Rasterizer::new(&cam)?;
    let full = r.full_rect();
    for round in 0..3 {
        let t = Instant::now();
        for (h, t) in out.chunks_mut(tile).enumerate() {
            t.fill(f32::INFINITY);
            for (o, s) in shapes.iter().enumerate() {
                r.draw_box(s, &poses[h * n + o], full, t);
            }
        }
        let dt = t.elapsed().as_secs_f64();
        let covered = out.iter().filter(|v| v.is_finite()).count() as f64 / out.len() as f64;
        println!(
            "1 thread, round {round}: {:.2} ms, {:.0} Mpix/s, {:.0} ns per box, {:.0} % covered",
            dt * 1e3,
            out.len() as f64 / dt / 1e6,
            dt * 1e9 / (hyps * n) as f64,
            covered * 100.0
        );
    }
    for round in 0..3 {
        let t = Instant::now();
        cpu::render_batch(&cam, &shapes, &poses, &mut out)?;
        let dt = t.elapsed().as_secs_f64();
        println!(
            "rayon ({} threads), round {round}: {:.2} ms, {:.0} Mpix/s",
            rayon::current_num_threads(),
            dt * 1e3,
            out.len() as f64 / dt / 1e6
        );
    }
    // CPU time (all threads; Linux only): robust to other processes' load.
    if let Some(c0) = cpu_seconds() {
        let t = Instant::now();
        let reps = 30;
        for _ in 0..reps {
            cpu::render_batch(&cam, &shapes, &poses, &mut out)?;
        }
        let wall = t.elapsed().as_secs_f64();
        if let Some(c1) = cpu_seconds() {
            let pix = (reps * out.len()) as f64;
            println!(
                "{reps} batches: wall {:.0} Mpix/s; CPU time {:.2} s = {:.0} Mpix per CPU-second \
                 ({:.0} ns of CPU per box)",
                pix / wall / 1e6,
                c1 - c0,
                pix / (c1 - c0) / 1e6,
                (c1 - c0) * 1e9 / (reps * hyps * n) as f64
            );
        }
    }
    Ok(())
}

/// User + system CPU seconds of this process, from `/proc/self/stat`.
fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}
