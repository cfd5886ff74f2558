//! Tracking time per frame in the box experiment, by box count and filter, at
//! the experiment's defaults (2000 evaluations per frame, 80×60 observation):
//! PF (2000 particles), CPF with per-coordinate blocks (2000 / (6·boxes)
//! particles) and CPF with per-box blocks (2000 / boxes particles).
//!
//! Each iteration tracks a short simulated sequence; the time measured is the
//! tracker's own (`TrackResult::tracking_seconds`, no PNG decoding), reported
//! per frame via criterion's throughput in elements = frames. The wall time of
//! the whole default grid is measured by running it (see docs/boxes_summary.md).
//!
//! ```sh
//! cargo bench --bench experiment_boxes -- --warm-up-time 1 --measurement-time 3
//! ```

use std::time::Duration;

use cpf_tracker::experiments::boxes::BoxesConfig;
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use scene_sim::simulate_in_memory;
use tracker::track::track_sequence;

const FRAMES: usize = 6;

fn bench(c: &mut Criterion) {
    let cfg = BoxesConfig {
        frames: FRAMES,
        ..BoxesConfig::default()
    };
    let mut group = c.benchmark_group("experiment_boxes_per_frame");
    group.throughput(Throughput::Elements(FRAMES as u64));
    group.sample_size(10);
    for &n in &cfg.boxes {
        let seq = simulate_in_memory(&cfg.sim_config(n), &|_, _| {}).expect("simulate");
        for &f in &cfg.filters {
            let tc = cfg.track_config(f, n, 0);
            group.bench_function(format!("{n}boxes/{}", f.name()), |b| {
                b.iter_custom(|iters| {
                    let mut total = 0.0;
                    for _ in 0..iters {
                        let r = track_sequence(&seq, &tc, &mut |_, _| {}).expect("track");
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
