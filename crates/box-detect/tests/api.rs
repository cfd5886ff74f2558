//! Bad input, degenerate frames and determinism.

mod common;

use box_detect::{DepthScorer, DetectConfig, DetectError, Frame, Scorer, detect};
use common::*;
use depth_render::Camera;

fn small() -> Camera {
    Camera::KINECT_V1.downsample(8)
}

fn err(frame: &Frame<'_>, sizes: &[[f64; 3]], config: &DetectConfig) -> String {
    let e: DetectError = detect(frame, sizes, config, None).unwrap_err();
    let line = e.to_string();
    assert!(!line.contains('\n'), "{line}");
    line
}

#[test]
fn wrong_slice_lengths_name_the_slice() {
    let cam = small();
    let short = vec![1.0f32; 100];
    let f = frame(&cam, &short);
    assert_eq!(
        err(&f, &[[0.1, 0.1, 0.1]], &DetectConfig::default()),
        "depth: 100 values, the 80×60 camera needs 4800"
    );
    let depth = vec![1.0f32; 4800];
    let explained = vec![false; 10];
    let f = Frame {
        explained: Some(&explained),
        ..frame(&cam, &depth)
    };
    assert!(
        err(&f, &[[0.1, 0.1, 0.1]], &DetectConfig::default()).starts_with("explained: 10 values")
    );
    let bg = vec![1.0f32; 4801];
    let f = Frame {
        background: Some(&bg),
        ..frame(&cam, &depth)
    };
    assert!(
        err(&f, &[[0.1, 0.1, 0.1]], &DetectConfig::default())
            .starts_with("background: 4801 values")
    );
    // The scorer checks the same.
    let f = frame(&cam, &short);
    assert!(DepthScorer::new(&f, &[[0.1, 0.1, 0.1]]).is_err());
}

#[test]
fn bad_sizes_and_config_name_the_field() {
    let cam = small();
    let depth = vec![1.0f32; cam.pixel_count()];
    let f = frame(&cam, &depth);
    let c = DetectConfig::default();
    assert_eq!(err(&f, &[], &c), "sizes: no boxes listed");
    assert_eq!(
        err(
            &f,
            &[[0.1, 0.1, 0.1], [0.1, 0.2, 0.3], [0.2, -0.1, 0.3]],
            &c
        ),
        "sizes: box 2 has edge -0.1"
    );
    assert_eq!(
        err(&f, &[[f64::NAN, 0.1, 0.1]], &c),
        "sizes: box 0 has edge NaN"
    );
    assert_eq!(err(&f, &[[0.0, 0.1, 0.1]], &c), "sizes: box 0 has edge 0");
    let bad = DetectConfig {
        max_hypotheses: 0,
        ..c
    };
    assert_eq!(
        err(&f, &[[0.1, 0.1, 0.1]], &bad),
        "max_hypotheses must be ≥ 1, got 0"
    );
    let bad = DetectConfig { max_pixels: 0, ..c };
    assert!(err(&f, &[[0.1, 0.1, 0.1]], &bad).starts_with("max_pixels must be"));
    let bad = DetectConfig {
        plane_tolerance: f64::NAN,
        ..c
    };
    assert!(err(&f, &[[0.1, 0.1, 0.1]], &bad).starts_with("plane_tolerance must be"));
    let bad = DetectConfig {
        min_score: f64::INFINITY,
        ..c
    };
    assert!(err(&f, &[[0.1, 0.1, 0.1]], &bad).starts_with("min_score must be"));
    let mut cam2 = cam;
    cam2.fx = -1.0;
    let f = frame(&cam2, &depth);
    assert!(err(&f, &[[0.1, 0.1, 0.1]], &c).contains("camera.fx"));
}

#[test]
fn a_frame_without_readings_gives_nothing() {
    let cam = small();
    let n = cam.pixel_count();
    // +inf, NaN, zero and negative all mean "no reading".
    let depth: Vec<f32> = (0..n)
        .map(|i| [f32::INFINITY, f32::NAN, 0.0, -1.0][i % 4])
        .collect();
    let det = detect(&frame(&cam, &depth), &SIZES, &DetectConfig::default(), None).unwrap();
    assert_eq!(det.hypotheses.len(), SIZES.len());
    assert!(det.hypotheses.iter().all(|h| h.is_empty()));
    assert!(det.assigned.iter().all(|a| a.is_none()));
}

#[test]
fn a_box_larger_than_the_view_gets_no_hypotheses() {
    let sizes = [SIZES[0], [20.0, 20.0, 20.0]];
    let world = [resting(sizes[0], 2, 0.0, 1.0, 0.3)];
    let (cam, d, truth) = render(&sizes[..1], &world, 8, None);
    let det = detect(&frame(&cam, &d), &sizes, &DetectConfig::default(), None).unwrap();
    assert!(det.hypotheses[1].is_empty(), "{:?}", det.hypotheses[1]);
    assert!(det.assigned[1].is_none());
    // The box that fits is still found.
    check_assigned(&det, &sizes, &truth, &[0], 0.02, 5.0, "beside a huge box");
}

#[test]
fn same_seed_same_output_on_any_thread_count() {
    let sizes = [SIZES[0], SIZES[1], SIZES[2]];
    let world = [
        resting(sizes[0], 2, -0.3, 1.0, 0.2),
        resting(sizes[1], 0, 0.0, 1.05, 1.2),
        resting(sizes[2], 1, 0.3, 0.95, 2.0),
    ];
    let (cam, d, _) = render(&sizes, &world, 2, Some(7));
    let c = DetectConfig::default();
    let a = detect(&frame(&cam, &d), &sizes, &c, None).unwrap();
    let b = detect(&frame(&cam, &d), &sizes, &c, None).unwrap();
    assert_eq!(a, b);
    // On another thread count too.
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let one = pool.install(|| detect(&frame(&cam, &d), &sizes, &c, None).unwrap());
    assert_eq!(a, one);
    assert!(a.assigned.iter().all(|x| x.is_some()));
}

#[test]
fn hypotheses_are_ranked_capped_and_scored_by_the_given_scorer() {
    let sizes = [SIZES[3], SIZES[4]];
    let world = [
        resting(sizes[0], 2, -0.25, 1.0, 0.7),
        resting(sizes[1], 2, 0.25, 1.0, 2.2),
    ];
    let (cam, d, truth) = render(&sizes, &world, 2, None);
    let f = frame(&cam, &d);
    let c = DetectConfig {
        max_hypotheses: 2,
        ..DetectConfig::default()
    };
    let scorer = DepthScorer::with_config(&f, &sizes, &c).unwrap();
    let det = detect(&f, &sizes, &c, Some(&scorer)).unwrap();
    for (b, hs) in det.hypotheses.iter().enumerate() {
        assert!(!hs.is_empty() && hs.len() <= 2);
        assert!(hs.windows(2).all(|w| w[0].score >= w[1].score));
        // The reported score is the scorer's value at the reported pose.
        let s = scorer.score(b, &hs[0].pose);
        assert!(
            (s - hs[0].score).abs() < 1e-9 * s.abs().max(1.0),
            "{s} vs {}",
            hs[0].score
        );
        assert!(hs[0].pixels > 0);
    }
    check_assigned(&det, &sizes, &truth, &[0, 1], 0.01, 3.0, "own scorer");
    // A scorer that likes nothing leaves every box unassigned.
    struct Never;
    impl Scorer for Never {
        fn score(&self, _: usize, _: &nalgebra::Isometry3<f64>) -> f64 {
            -1.0
        }
    }
    let det = detect(&f, &sizes, &c, Some(&Never)).unwrap();
    assert!(det.assigned.iter().all(|a| a.is_none()));
    assert!(det.hypotheses.iter().all(|h| h.is_empty()));
    // A log-likelihood-like scorer (large negative values) with
    // min_score = f64::MIN: the boxes are assigned by its ranking.
    struct Shifted<'a>(&'a DepthScorer<'a>);
    impl Scorer for Shifted<'_> {
        fn score(&self, object: usize, pose: &nalgebra::Isometry3<f64>) -> f64 {
            self.0.score(object, pose) - 1.0e6
        }
    }
    let c = DetectConfig {
        min_score: f64::MIN,
        ..c
    };
    let det = detect(&f, &sizes, &c, Some(&Shifted(&scorer))).unwrap();
    check_assigned(&det, &sizes, &truth, &[0, 1], 0.01, 3.0, "shifted scorer");
}

#[test]
fn two_boxes_of_one_segment_get_one_assignment() {
    // The same box listed twice: one segment, so only one is assigned.
    let sizes = [SIZES[4], SIZES[4]];
    let world = [resting(sizes[0], 2, 0.0, 1.0, 0.7)];
    let (cam, d, truth) = render(&sizes[..1], &world, 2, None);
    let det = detect(&frame(&cam, &d), &sizes, &DetectConfig::default(), None).unwrap();
    let n = det.assigned.iter().filter(|a| a.is_some()).count();
    assert_eq!(n, 1, "{:?}", det.assigned);
    let h = det.assigned.iter().flatten().next().unwrap();
    let (dt, dr) = box_detect::symmetric_error(&h.pose, &truth[0], sizes[0]);
    assert!(dt < 0.01 && dr < 3f64.to_radians());
}
