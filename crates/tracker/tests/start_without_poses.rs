//! Starting without initial poses: the boxes are detected in the first
//! frame and the first-frame iterations refine them; a box that is not in
//! view is searched for; the same seed gives the same tracks on 1 and 2
//! threads.
//!
//! Bounds: the targets users were promised — every box within 2 cm and 10°
//! (up to the box's symmetries) by frame 10 — on simulated 640×480 frames
//! tracked at 80×60, ideal depth (the detector's own tests cover the Kinect
//! model).

use box_detect::symmetric_error;
use depth_render::Shape;
use scene_sim::{SimConfig, simulate_in_memory};
use sequence::Sequence;
use tracker::acquire::InitMode;
use tracker::stream::{GroundTruth, TrackScene};
use tracker::track::{TrackConfig, TrackResult, track_frames};

fn sequence(boxes: usize, frames: usize, seed: u64) -> Sequence {
    let sim = SimConfig {
        boxes,
        frames,
        seed,
        kinect: None,
        ..SimConfig::default()
    };
    simulate_in_memory(&sim, &|_, _| {}).expect("simulate")
}

fn run_detected(seq: &Sequence, cfg: &TrackConfig) -> TrackResult {
    let mut scene = TrackScene::from_sequence(seq);
    scene.initial_poses.clear();
    track_frames(
        seq,
        &scene,
        &GroundTruth::from_sequence(seq),
        cfg,
        &mut |_, _| {},
    )
    .expect("track")
}

fn size(s: &Shape) -> [f64; 3] {
    match s {
        Shape::Box { size } => *size,
    }
}

/// The worst (translation mm, rotation deg) over boxes and frames ≥ `from`.
fn worst(seq: &Sequence, r: &TrackResult, from: usize) -> (f64, f64) {
    let gt = seq.ground_truth().expect("ground truth");
    let mut w: (f64, f64) = (0.0, 0.0);
    for (est, truth) in r.poses.iter().zip(gt).skip(from) {
        for (j, o) in seq.objects().iter().enumerate() {
            let (t, a) = symmetric_error(&est[j], &truth[j], size(&o.shape));
            w = (w.0.max(t * 1e3), w.1.max(a.to_degrees()));
        }
    }
    w
}

#[test]
fn three_boxes_are_found_in_the_first_frame() {
    for seed in [1, 2] {
        let seq = sequence(3, 15, seed);
        let r = run_detected(&seq, &TrackConfig::default());
        let (t, a) = worst(&seq, &r, 10);
        eprintln!("seed {seed}: worst over frames 10–14: {t:.1} mm, {a:.1}°");
        assert!(t < 20.0 && a < 10.0, "seed {seed}: {t:.1} mm, {a:.1}°");
        assert!(r.status[14].iter().all(|s| !s.lost), "seed {seed}");
    }
}

#[test]
fn detect_also_overrides_given_poses() {
    // With `--init detect` the given poses are ignored: shifting them by
    // 30 cm changes nothing.
    let seq = sequence(2, 3, 3);
    let cfg = TrackConfig {
        init: InitMode::Detect,
        ..TrackConfig::default()
    };
    let truth = GroundTruth::from_sequence(&seq);
    let mut a = TrackScene::from_sequence(&seq);
    let mut b = a.clone();
    for p in &mut b.initial_poses {
        p.translation.vector.x += 0.3;
    }
    let ra = track_frames(&seq, &a, &truth, &cfg, &mut |_, _| {}).unwrap();
    let rb = track_frames(&seq, &b, &truth, &cfg, &mut |_, _| {}).unwrap();
    assert_eq!(ra.poses, rb.poses);
    // `given` without poses is an error naming the flag.
    a.initial_poses.clear();
    let given = TrackConfig {
        init: InitMode::Given,
        ..TrackConfig::default()
    };
    let e = track_frames(&seq, &a, &truth, &given, &mut |_, _| {}).unwrap_err();
    assert!(e.to_string().starts_with("init: "), "{e}");
}

#[test]
fn detection_does_not_depend_on_the_thread_count() {
    let seq = sequence(3, 4, 4);
    let cfg = TrackConfig::default();
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(|| run_detected(&seq, &cfg));
    let two = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap()
        .install(|| run_detected(&seq, &cfg));
    assert_eq!(one.poses, two.poses);
}
