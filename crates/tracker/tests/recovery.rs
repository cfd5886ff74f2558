//! Lost-track detection and recovery end to end: a box that is teleported
//! out from under its estimate is found lost (low confidence, lost flag)
//! and, with recovery on, found again where it went; a box that moves on
//! while hidden behind a screen is searched for and found when it comes
//! out. With recovery off both stay lost. Deterministic for a seed.

use depth_render::{Camera, NO_SURFACE, Rasterizer, Shape};
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sequence::{ObjectDef, Sequence, SequenceMeta};
use tracker::metrics::translation_error;
use tracker::recovery::RecoveryConfig;
use tracker::track::{TrackConfig, TrackResult, track_sequence};

/// Frames of the sequence.
const FRAMES: usize = 40;
/// The frame from which box `b` stands at its second place.
const TELEPORT: usize = 10;

fn shapes() -> Vec<Shape> {
    vec![
        Shape::Box {
            size: [0.14, 0.10, 0.12],
        },
        Shape::Box {
            size: [0.12, 0.16, 0.10],
        },
    ]
}

fn pose(x: f64, y: f64, z: f64, r: (f64, f64, f64)) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(r.0, r.1, r.2),
    )
}

/// Ground truth: box `a` still, box `b` 25 cm to the side from frame
/// [`TELEPORT`] on (a jump no process noise follows).
fn truth(f: usize) -> Vec<Isometry3<f64>> {
    let a = pose(-0.2, 0.0, 1.2, (0.3, 0.4, 0.1));
    let bx = if f < TELEPORT { 0.05 } else { 0.30 };
    let b = pose(bx, 0.02, 1.25, (-0.2, 0.3, 0.5));
    vec![a, b]
}

/// The boxes in front of a wall 2 m away, at 80×60 with a little noise and
/// a few missing readings.
fn sequence(seed: u64) -> Sequence {
    scene(seed, FRAMES, &truth, &[])
}

/// `frames` frames of the boxes at `truth(f)` and the untracked `statics`
/// in front of a wall 2 m away, at 80×60 with a little noise and a few
/// missing readings.
fn scene(
    seed: u64,
    frames: usize,
    truth: &dyn Fn(usize) -> Vec<Isometry3<f64>>,
    statics: &[(Shape, Isometry3<f64>)],
) -> Sequence {
    let cam = Camera::KINECT_V1.downsample(8);
    let r = Rasterizer::new(&cam).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut all = shapes();
    all.push(Shape::Box {
        size: [5.0, 5.0, 0.1],
    });
    all.extend(statics.iter().map(|s| s.0));
    let depths: Vec<Vec<f32>> = (0..frames)
        .map(|f| {
            let mut poses = truth(f);
            poses.push(Isometry3::translation(0.0, 0.0, 2.05));
            poses.extend(statics.iter().map(|s| s.1));
            let mut d = vec![0.0; cam.pixel_count()];
            r.render(&all, &poses, &mut d).unwrap();
            for v in &mut d {
                if rng.random_range(0.0..1.0) < 0.03 {
                    *v = NO_SURFACE;
                } else {
                    *v += rng.random_range(-0.003f32..0.003);
                }
            }
            d
        })
        .collect();
    let meta = SequenceMeta {
        camera: cam,
        depth_scale: 0.001,
        objects: shapes()
            .into_iter()
            .enumerate()
            .map(|(i, shape)| ObjectDef {
                name: format!("box{i}"),
                shape,
            })
            .collect(),
        times: (0..frames).map(|f| f as f64 / 30.0).collect(),
        initial_poses: truth(0),
        ground_truth: Some((0..frames).map(truth).collect()),
        robots: Vec::new(),
        ground_truth_joints: None,
    };
    Sequence::in_memory(meta, &depths).unwrap()
}

fn track(seq: &Sequence, enabled: bool, parallel: bool) -> TrackResult {
    let cfg = TrackConfig {
        downsample: 1,
        evals: 600,
        seed: 5,
        parallel,
        recovery: RecoveryConfig {
            enabled,
            ..Default::default()
        },
        ..Default::default()
    };
    track_sequence(seq, &cfg, &mut |_, _| {}).unwrap()
}

/// Box `b`'s translation error (metres) at each frame.
fn errors(r: &TrackResult) -> Vec<f64> {
    (0..FRAMES)
        .map(|f| translation_error(&r.poses[f][1], &truth(f)[1]))
        .collect()
}

#[test]
fn a_teleported_box_is_found_lost_and_then_recovered() {
    let seq = sequence(1);
    let on = track(&seq, true, true);
    let err = errors(&on);
    let st: Vec<_> = on.status.iter().map(|s| s[1]).collect();
    // Tracked before the jump: confident, not lost, within 5 mm (it tracks
    // to about 1 mm here; at 1.25 m one pixel of the 80×60 image is 1.7 cm).
    for f in 0..TELEPORT {
        assert!(!st[f].lost, "frame {f}: {:?}", st[f]);
        assert!(st[f].confidence.unwrap() >= 0.7, "frame {f}: {:?}", st[f]);
        assert!(err[f] < 0.005, "frame {f}: {} m", err[f]);
    }
    // Right after the jump the estimate is where the box was: the camera
    // sees the wall through it, so its confidence is low and, after
    // `lost_after` such frames, it is declared lost.
    let lost_after = RecoveryConfig::default().lost_after;
    assert!(st[TELEPORT].confidence.unwrap() < 0.5, "{:?}", st[TELEPORT]);
    let first_lost = st.iter().position(|s| s.lost).expect("never declared lost");
    assert_eq!(first_lost, TELEPORT + lost_after - 1, "{st:?}");
    // The other box is never lost.
    assert!(on.status.iter().all(|s| !s[0].lost));
    // Recovered: from some frame on, found again (not lost) and back within
    // the 5 mm it was tracked to before the jump, until the end.
    let back = (first_lost..FRAMES)
        .find(|&f| (f..FRAMES).all(|g| !st[g].lost && err[g] < 0.005))
        .unwrap_or_else(|| panic!("not recovered: errors {err:?}, status {st:?}"));
    eprintln!(
        "lost at frame {first_lost}, back within 5 mm from frame {back}; errors (mm) {:?}",
        err.iter().map(|e| (e * 1e3).round()).collect::<Vec<_>>()
    );
    assert!(back < FRAMES - 10, "recovered only at frame {back}");
    assert!(
        st[FRAMES - 1].confidence.unwrap() >= 0.7,
        "{:?}",
        st[FRAMES - 1]
    );
    assert!(on.recovery.seeded > 0);

    // Without recovery the same box is found lost and stays lost, far off.
    let off = track(&seq, false, true);
    let st_off: Vec<_> = off.status.iter().map(|s| s[1]).collect();
    assert!(st_off[FRAMES - 1].lost, "{:?}", st_off[FRAMES - 1]);
    assert!(errors(&off)[FRAMES - 1] > 0.1);
    assert_eq!(off.recovery.seeded, 0);
    // Detection is the same either way until recovery first acts.
    assert_eq!(
        &off.status[..=first_lost],
        &on.status[..=first_lost],
        "detection differs"
    );
}

#[test]
fn recovery_is_deterministic_and_thread_count_free() {
    let seq = sequence(2);
    let a = track(&seq, true, true);
    let b = track(&seq, true, true);
    // One thread instead of the machine's, and the filter's loops serial.
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let c = pool.install(|| track(&seq, true, false));
    assert_eq!(a.poses, b.poses);
    assert_eq!(a.status, b.status);
    assert_eq!(a.poses, c.poses);
    assert_eq!(a.status, c.status);
}

/// Frames of the hidden-box sequence.
const HIDDEN_FRAMES: usize = 90;

/// Box `a` still; box `b` still until frame 5, then 1 cm a frame to the
/// right for 70 frames (0.3 m/s), from x = −0.05 to 0.65 m: hidden behind
/// the screen for about 35 frames on the way, then still.
fn hidden_truth(f: usize) -> Vec<Isometry3<f64>> {
    let a = pose(-0.3, 0.1, 1.2, (0.3, 0.4, 0.1));
    let step = f.clamp(5, 75) - 5;
    let b = pose(-0.05 + 0.01 * step as f64, 0.0, 1.3, (-0.2, 0.3, 0.5));
    vec![a, b]
}

#[test]
fn a_box_that_moves_on_behind_a_screen_is_found_when_it_comes_out() {
    // A screen 0.9 m away covering x ∈ [0.02, 0.32] m at 0.9 m: at b's
    // depth (1.3 m) about x ∈ [0.03, 0.46], wider than b.
    let screen = (
        Shape::Box {
            size: [0.3, 0.6, 0.02],
        },
        Isometry3::translation(0.17, 0.0, 0.9),
    );
    let seq = scene(3, HIDDEN_FRAMES, &hidden_truth, &[screen]);
    let run = |enabled| {
        let cfg = TrackConfig {
            downsample: 1,
            evals: 600,
            seed: 5,
            recovery: RecoveryConfig {
                enabled,
                ..Default::default()
            },
            ..Default::default()
        };
        track_sequence(&seq, &cfg, &mut |_, _| {}).unwrap()
    };
    let err = |r: &TrackResult| -> Vec<f64> {
        (0..HIDDEN_FRAMES)
            .map(|f| translation_error(&r.poses[f][1], &hidden_truth(f)[1]))
            .collect()
    };
    let on = run(true);
    let e = err(&on);
    let st: Vec<_> = on.status.iter().map(|s| s[1]).collect();
    eprintln!(
        "errors (mm) {:?}\nconfidence {:?}",
        e.iter().map(|v| (v * 1e3).round()).collect::<Vec<_>>(),
        st.iter()
            .map(|s| s.confidence.map(|c| (c * 100.0).round()))
            .collect::<Vec<_>>()
    );
    // Hidden for a while: no confidence.
    assert!(st.iter().any(|s| s.unseen_frames >= 3), "{st:?}");
    // Out and still from frame 75: tracked within 5 mm over the last 10
    // frames, confidently.
    for f in HIDDEN_FRAMES - 10..HIDDEN_FRAMES {
        assert!(e[f] < 0.005, "frame {f}: {} m", e[f]);
        assert!(
            !st[f].lost && st[f].confidence.unwrap() >= 0.7,
            "{:?}",
            st[f]
        );
    }
    assert!(on.recovery.seeded > 0);
    // Without recovery the estimate stays behind the screen, far off.
    let off = run(false);
    assert!(err(&off)[HIDDEN_FRAMES - 1] > 0.1, "{:?}", err(&off));
}
