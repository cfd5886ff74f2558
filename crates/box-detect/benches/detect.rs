//! Detection speed: one 640×480 Kinect-simulated frame of twelve different
//! boxes on a table in front of a wall (the scene of `tests/crowd.rs`),
//! detected with the default configuration (downsampled to 320×240,
//! RANSAC background, the default scorer), on the machine's rayon pool.
//!
//! ```sh
//! cargo bench -p box-detect --bench detect -- --warm-up-time 2 --measurement-time 10
//! ```

#[path = "../tests/common/mod.rs"]
mod common;

use std::hint::black_box;

use box_detect::{DetectConfig, detect};
use common::{TWELVE, frame, render, twelve};
use criterion::{Criterion, criterion_group, criterion_main};

fn bench(c: &mut Criterion) {
    let sizes = TWELVE.to_vec();
    let world = twelve(500);
    let (cam, depth, _) = render(&sizes, &world, 1, Some(61));
    let config = DetectConfig::default();
    let mut group = c.benchmark_group("detect");
    group.sample_size(10);
    group.bench_function("640x480_12_boxes", |b| {
        b.iter(|| {
            let d = detect(&frame(&cam, &depth), &sizes, &config, None).expect("detect");
            black_box(d)
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
