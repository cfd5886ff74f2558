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
use depth_render::{Rasterizer, Shape};
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use scene_sim::{SimConfig, simulate_in_memory};
use sequence::Sequence;
use tracker::acquire::InitMode;
use tracker::stream::{GroundTruth, TrackScene, Tracker};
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

/// A wall at 2.5 m, box A still in view, box B sliding in from beyond the
/// right border at 1.5 cm per frame, 0.45 m/s (rendered at 640×480, ideal
/// depth).
fn entering_scene(frames: usize) -> (TrackScene, Vec<Vec<f32>>, Vec<Isometry3<f64>>) {
    let cam = depth_render::Camera::KINECT_V1;
    let a = Shape::Box {
        size: [0.2, 0.15, 0.1],
    };
    let b = Shape::Box {
        size: [0.12, 0.25, 0.08],
    };
    let wall = Shape::Box {
        size: [6.0, 6.0, 0.1],
    };
    let pa = Isometry3::from_parts(
        Translation3::new(-0.25, 0.0, 1.4),
        UnitQuaternion::from_euler_angles(0.3, 0.4, 0.1),
    );
    let raster = Rasterizer::new(&cam).unwrap();
    let mut depths = Vec::new();
    let mut truth_b = Vec::new();
    for f in 0..frames {
        let pb = Isometry3::from_parts(
            Translation3::new(0.9 - 0.015 * f as f64, 0.05, 1.3),
            UnitQuaternion::from_euler_angles(-0.2, 0.5, 0.3),
        );
        let mut d = vec![0.0; cam.pixel_count()];
        raster
            .render(
                &[a, b, wall],
                &[pa, pb, Isometry3::translation(0.0, 0.0, 2.55)],
                &mut d,
            )
            .unwrap();
        depths.push(d);
        truth_b.push(pb);
    }
    let scene = TrackScene {
        camera: cam,
        box_names: vec!["a".into(), "b".into()],
        box_shapes: vec![a, b],
        initial_poses: Vec::new(),
        robots: Vec::new(),
        initial_q: Vec::new(),
    };
    (scene, depths, truth_b)
}

#[test]
fn a_box_not_in_the_first_frame_is_found_when_it_comes_into_view() {
    let (scene, depths, truth_b) = entering_scene(40);
    let mut t = Tracker::new(&scene, &TrackConfig::default()).unwrap();
    let mut found = None;
    for (f, d) in depths.iter().enumerate() {
        let e = t.step(d, f as f64 / 30.0).unwrap().clone();
        if f == 0 {
            assert_eq!(e.placed, vec![true, false], "B is out of view at first");
            assert!(e.status[1].lost);
        }
        if found.is_none() && e.placed[1] {
            found = Some(f);
        }
        if f == depths.len() - 1 {
            let (dt, da) = symmetric_error(&e.boxes[1], &truth_b[f], [0.12, 0.25, 0.08]);
            eprintln!(
                "B placed at frame {found:?}; last frame {:.1} mm, {:.1}°",
                dt * 1e3,
                da.to_degrees()
            );
            assert!(dt < 0.02 && da.to_degrees() < 10.0, "{dt} {da}");
        }
    }
    // B is wholly in view from frame 14 on (its right edge, ≤ 0.14 m from
    // its centre, at x < 0.5 m: the view's half-width at its depth is
    // 0.72 m).
    let f = found.expect("B found");
    assert!(f <= 20, "found at frame {f}");
}
