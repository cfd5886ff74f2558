//! Tracking speed on a simulated 12-box sequence, 2000 evaluations per frame
//! (the tracker's speed goals: ≥ 200 frames/s at 80×60, ≥ 30 frames/s at
//! 320×240).
//!
//! Each iteration tracks the whole sequence; the time measured is the
//! tracker's own (`TrackResult::tracking_seconds`: filter steps and pose
//! estimates, not PNG decoding), reported per frame via criterion's
//! throughput in elements = frames.
//!
//! `joints_vs_boxes` (the goal: the robot tracked at least half as fast as
//! the 12 boxes) measures, in one run, the
//! 12-box case and the two-arm robot (30 joints, `assets/robots/two_arm.ron`,
//! synthetic smooth joint motion rendered as ideal depth in front of a
//! wall, [`tracker::synthetic`]), both per-coordinate CPF at 2000
//! evaluations, 80×60, incremental likelihood.
//!
//! ```sh
//! cargo bench --bench tracking -- --warm-up-time 1 --measurement-time 5
//! cargo bench --bench tracking -- joints_vs_boxes
//! ```

use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use scene_sim::{SimConfig, simulate_in_memory};
use sequence::InMemoryFrames;
use tracker::articulated::Articulated;
use tracker::likelihood::{FrameTerms, PixelModel, TermTables};
use tracker::process::JointProcessConfig;
use tracker::stream::{GroundTruth, TrackScene};
use tracker::synthetic::{joint_motion, render_depth};
use tracker::track::{ScoringKind, TrackConfig, track_frames, track_sequence};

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

/// 12 boxes against the 30-joint two-arm robot, same settings, one run.
fn joints_vs_boxes(c: &mut Criterion) {
    let sim = SimConfig {
        boxes: 12,
        frames: FRAMES,
        seed: 11,
        ..SimConfig::default()
    };
    let seq = simulate_in_memory(&sim, &|_, _| {}).expect("simulate");
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/robots/two_arm.ron");
    let desc = robot::RobotDescription::load(std::path::Path::new(path)).expect("two_arm.ron");
    let tree = robot::KinematicTree::new(&desc).expect("two_arm tree");
    let kin = Articulated::new(vec![tree.clone()], JointProcessConfig::default()).expect("kin");
    let q0 = kin.initial_q();
    let gt = joint_motion(&kin, &q0, FRAMES, 30.0, 0.3, 11);
    let cam = depth_render::Camera::KINECT_V1;
    let frames: Vec<Vec<f32>> = gt
        .iter()
        .map(|q| render_depth(&kin, q, &cam).expect("render"))
        .collect();
    let scene = TrackScene {
        camera: cam,
        box_names: Vec::new(),
        box_shapes: Vec::new(),
        initial_poses: Vec::new(),
        robots: vec![tree],
        initial_q: q0,
    };
    let times = (0..FRAMES).map(|i| i as f64 / 30.0).collect();
    let frames = InMemoryFrames::new(cam, times, frames).expect("frames");
    let cfg = TrackConfig::default();
    let mut group = c.benchmark_group("joints_vs_boxes_2000_evals_80x60_incremental");
    group.throughput(Throughput::Elements(FRAMES as u64));
    group.sample_size(10);
    group.bench_function("12_boxes", |b| {
        b.iter_custom(|iters| {
            let mut total = 0.0;
            for _ in 0..iters {
                let r = track_sequence(&seq, &cfg, &mut |_, _| {}).expect("track");
                total += r.tracking_seconds;
            }
            Duration::from_secs_f64(total)
        })
    });
    group.bench_function("30_joints", |b| {
        b.iter_custom(|iters| {
            let mut total = 0.0;
            for _ in 0..iters {
                let r = track_frames(
                    &frames,
                    &scene,
                    &GroundTruth::default(),
                    &cfg,
                    &mut |_, _| {},
                )
                .expect("track");
                total += r.tracking_seconds;
            }
            Duration::from_secs_f64(total)
        })
    });
    group.finish();
}

criterion_group!(benches, bench, pixel_term, joints_vs_boxes);
criterion_main!(benches);
