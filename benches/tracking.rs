//! Tracking speed on a simulated 12-box sequence, 2000 evaluations per frame
//! (issue 5's targets: ≥ 200 frames/s at 80×60, ≥ 30 frames/s at 320×240).
//!
//! Each iteration tracks the whole sequence; the time measured is the
//! tracker's own (`TrackResult::tracking_seconds`: filter steps and pose
//! estimates, not PNG decoding), reported per frame via criterion's
//! throughput in elements = frames.
//!
//! ```sh
//! cargo bench --bench tracking -- --warm-up-time 1 --measurement-time 5
//! ```

use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use indicatif::ProgressBar;
use tracker::rigid_model::LikelihoodMode;
use tracker::simulate::{SimConfig, simulate_in_memory};
use tracker::track::{TrackConfig, track_sequence};

const FRAMES: usize = 20;

fn bench(c: &mut Criterion) {
    let sim = SimConfig {
        boxes: 12,
        frames: FRAMES,
        seed: 11,
        ..SimConfig::default()
    };
    let seq = simulate_in_memory(&sim, &ProgressBar::hidden()).expect("simulate");
    let mut group = c.benchmark_group("track_12_boxes_2000_evals");
    group.throughput(Throughput::Elements(FRAMES as u64));
    group.sample_size(10);
    for (k, label) in [(8u32, "80x60"), (2, "320x240")] {
        for mode in [LikelihoodMode::Incremental, LikelihoodMode::Full] {
            let mut cfg = TrackConfig {
                downsample: k,
                ..TrackConfig::default()
            };
            cfg.model.mode = mode;
            let name = format!(
                "{label}/{}",
                match mode {
                    LikelihoodMode::Incremental => "incremental",
                    LikelihoodMode::Full => "full",
                }
            );
            group.bench_function(name, |b| {
                b.iter_custom(|iters| {
                    let mut total = 0.0;
                    for _ in 0..iters {
                        let r = track_sequence(&seq, &cfg, &mut |_, _| {}).expect("track");
                        total += r.tracking_seconds;
                    }
                    Duration::from_secs_f64(total)
                })
            });
        }
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
