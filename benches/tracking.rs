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
use scene_sim::{SimConfig, simulate_in_memory};
use tracker::likelihood::{FrameTerms, PixelModel, TermTables};
use tracker::track::{ScoringKind, TrackConfig, track_sequence};

const FRAMES: usize = 20;

fn bench(c: &mut Criterion) {
    let sim = SimConfig {
        boxes: 12,
        frames: FRAMES,
        seed: 11,
        ..SimConfig::default()
    };
    let seq = simulate_in_memory(&sim, &|_, _| {}).expect("simulate");
    let mut group = c.benchmark_group("track_12_boxes_2000_evals");
    group.throughput(Throughput::Elements(FRAMES as u64));
    group.sample_size(10);
    for (k, label) in [(8u32, "80x60"), (2, "320x240")] {
        for scoring in [ScoringKind::Incremental, ScoringKind::Full] {
            let cfg = TrackConfig {
                downsample: k,
                scoring,
                ..TrackConfig::default()
            };
            let name = format!("{label}/{}", scoring.likelihood_name());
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

/// The cost of one pixel term: 76 800 pixels (320×240) of a synthetic frame,
/// rendered depths within a few σ of the observation and some far from it,
/// as the incremental evaluation sees them.
fn pixel_term(c: &mut Criterion) {
    let (w, h) = (320usize, 240usize);
    let model = PixelModel::default();
    let tables = TermTables::new(&model);
    let mut state = 0x9e37_79b9_u32;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 17;
        state ^= state << 5;
        state as f32 / u32::MAX as f32
    };
    let ys: Vec<f32> = (0..w * h).map(|_| 0.8 + 1.7 * next()).collect();
    let ds: Vec<f32> = ys
        .iter()
        .map(|&y| {
            if next() < 0.7 {
                y + 0.02 * (next() - 0.5)
            } else {
                0.8 + 1.7 * next()
            }
        })
        .collect();
    let occ: Vec<f32> = (0..w * h).map(|_| 0.1 * next()).collect();
    let frame = FrameTerms::new(&model, &tables, w, h, &ys);
    let mut group = c.benchmark_group("pixel_term");
    group.throughput(Throughput::Elements((w * h) as u64));
    group.bench_function("log_term_320x240", |b| {
        b.iter(|| {
            let mut total = 0.0f64;
            for (i, (&d, &o)) in ds.iter().zip(&occ).enumerate() {
                total += frame.log_term(i, d, o) as f64;
            }
            std::hint::black_box(total)
        })
    });
    let mut out = vec![0.0f32; w * h];
    group.bench_function("log_terms_row_320x240", |b| {
        b.iter(|| {
            let mut total = 0.0f64;
            for r in 0..h {
                let span = r * w..(r + 1) * w;
                total += frame.log_terms_row(
                    r * w,
                    &ds[span.clone()],
                    &occ[span.clone()],
                    &mut out[span],
                );
            }
            std::hint::black_box(total)
        })
    });
    // The scattered form over every pixel in a shuffled order (what the
    // incremental evaluation hands it: the changed pixels of a rectangle).
    let mut idx: Vec<u32> = (0..(w * h) as u32).collect();
    for i in (1..idx.len()).rev() {
        let j = (next() * i as f32) as usize;
        idx.swap(i, j.min(i));
    }
    let dg: Vec<f32> = idx.iter().map(|&i| ds[i as usize]).collect();
    let og: Vec<f32> = idx.iter().map(|&i| occ[i as usize]).collect();
    group.bench_function("log_terms_at_320x240", |b| {
        b.iter(|| {
            frame.log_terms_at(&idx, &dg, &og, &mut out);
            std::hint::black_box(out[0])
        })
    });
    group.finish();
}

criterion_group!(benches, bench, pixel_term);
criterion_main!(benches);
