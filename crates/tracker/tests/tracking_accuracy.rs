//! Tracking accuracy on small simulated sequences generated in the test
//! (30 frames at 30 Hz, 640×480 observed at 80×60), and tracker-level
//! differential tests (incremental = full likelihood, thread-count
//! independence).
//!
//! Where the bounds come from:
//! - At 80×60 (f = 72.5 px) one pixel spans 11–35 mm at the simulator's
//!   0.8–2.5 m. A box covers tens to hundreds of pixels and its depth is
//!   known to σ(y) = 3–12 mm per pixel, so a held track is sub-pixel.
//!   Boxes move up to 0.3 m/s = 10 mm per frame and 3° per frame: a lost
//!   box drifts by several centimetres within a few frames and ends 5–30 cm
//!   away after 30 frames. So the bounds below separate "holds the track"
//!   from "lost it", with the sensor's own error floor in mind.
//! - Ideal depth: the floor is the process noise (2.5 mm, 0.02 rad per
//!   step) and the pixel grid: bound 8 mm / 4° (measured 1.4–4.4 mm,
//!   0.8–1.6° per box for 3 boxes, seed 2).
//! - Kinect artefacts (kinect-sim defaults): disparity noise of 0.15 px with
//!   Perlin (spatially correlated, so it does not average out over a box's
//!   pixels) is 8 mm at 1.5 m and 22 mm at 2.5 m per pixel, plus 1/8-px
//!   quantisation and dropped edges: bound 30 mm / 12°, still well below a
//!   lost box (measured: 1 box ≈ 6 mm; 3 boxes, seed 2: 14, 20 and 46 mm —
//!   the last is over the bound, see `three_boxes_kinect`).

use scene_sim::{SimConfig, simulate_in_memory};
use sequence::Sequence;
use tracker::track::{FilterKind, ScoringKind, TrackConfig, TrackResult, track_sequence};

fn sequence(boxes: usize, frames: usize, seed: u64, kinect: bool) -> Sequence {
    let mut sim = SimConfig {
        boxes,
        frames,
        seed,
        ..SimConfig::default()
    };
    if !kinect {
        sim.kinect = None;
    }
    simulate_in_memory(&sim, &|_, _| {}).expect("simulate")
}

fn run(seq: &Sequence, cfg: &TrackConfig) -> TrackResult {
    track_sequence(seq, cfg, &mut |_, _| {}).expect("track")
}

/// Asserts every object's and the pooled RMSE are below the bounds.
fn check(name: &str, r: &TrackResult, max_mm: f64, max_deg: f64) {
    let m = r.metrics.as_ref().expect("ground truth");
    for (i, o) in m.per_object.iter().chain([&m.all]).enumerate() {
        let t = o.trans_rmse_m * 1e3;
        let a = o.rot_rmse_rad.to_degrees();
        eprintln!(
            "{name} [{i}]: {t:.2} mm, {a:.2} deg ({:.1} ms/frame)",
            r.ms_per_frame()
        );
        assert!(
            t < max_mm && a < max_deg,
            "{name} object {i}: {t:.2} mm, {a:.2} deg"
        );
    }
}

#[test]
fn one_box_ideal_depth() {
    let r = run(&sequence(1, 30, 1, false), &TrackConfig::default());
    check("1 box ideal", &r, 8.0, 4.0);
}

#[test]
fn three_boxes_ideal_depth() {
    let r = run(&sequence(3, 30, 2, false), &TrackConfig::default());
    check("3 boxes ideal", &r, 8.0, 4.0);
}

#[test]
fn one_box_kinect() {
    let r = run(&sequence(1, 30, 1, true), &TrackConfig::default());
    check("1 box kinect", &r, 30.0, 12.0);
}

/// Three boxes through the Kinect v1 simulator. (Ignored while kinect-sim's
/// noise was too strong, when box 2 of seed 2 drifted to ≈ 46 mm; with the
/// corrected noise every box stays within 2–4 mm and 1–3°.)
#[test]
fn three_boxes_kinect() {
    let r = run(&sequence(3, 30, 2, true), &TrackConfig::default());
    check("3 boxes kinect", &r, 30.0, 12.0);
}

#[test]
fn one_box_pf_ideal_depth() {
    let cfg = TrackConfig {
        filter: FilterKind::Pf,
        ..Default::default()
    };
    let r = run(&sequence(1, 30, 1, false), &cfg);
    check("1 box pf ideal", &r, 8.0, 4.0);
}

#[test]
fn incremental_and_full_track_identically() {
    let seq = sequence(2, 8, 5, true);
    let inc = TrackConfig {
        evals: 600,
        ..Default::default()
    };
    let full = TrackConfig {
        scoring: ScoringKind::Full,
        ..inc
    };
    let a = run(&seq, &inc);
    let b = run(&seq, &full);
    // Same terms, summed in another order (f64): the weights agree to
    // ~1e-12, so every resampling draw picks the same parents.
    for (pa, pb) in a.poses.iter().flatten().zip(b.poses.iter().flatten()) {
        assert!((pa.translation.vector - pb.translation.vector).norm() < 1e-9);
        assert!(pa.rotation.angle_to(&pb.rotation) < 1e-9);
    }
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let seq = sequence(2, 6, 6, true);
    let cfg = TrackConfig {
        evals: 600,
        ..Default::default()
    };
    let in_pool = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| run(&seq, &cfg))
    };
    let one = in_pool(1);
    let three = in_pool(3);
    assert_eq!(one.poses, three.poses);
}
