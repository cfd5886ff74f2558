//! Switches, reproducibility and bad input.

mod common;

use common::{AnalyticScene, Rect};
use depth_render::{Camera, NO_SURFACE};
use kinect_sim::{KinectConfig, KinectError, KinectSim, Workspace};

fn box_scene(cam: &Camera) -> Vec<f32> {
    AnalyticScene::wall_tilted_in_x(cam, 1.2, 2.5)
        .with_rect(Rect {
            z: 0.9,
            x: [-0.1, 0.12],
            y: [-0.15, 0.1],
        })
        .with_rect(Rect {
            z: 0.4,
            x: [0.2, 0.25],
            y: [-0.3, 0.3],
        }) // nearer than the valid range
        .render(cam)
}

#[test]
fn all_effects_off_returns_the_input_exactly() {
    let cam = Camera::KINECT_V1;
    let mut ideal = box_scene(&cam);
    // Some empty pixels and odd depths too.
    for (i, z) in ideal.iter_mut().enumerate() {
        if i % 97 == 0 {
            *z = NO_SURFACE;
        } else if i % 89 == 0 {
            *z = 1e-3 + (i as f32) * 1e-4;
        }
    }
    let sim = KinectSim::new(KinectConfig::all_off(), cam).unwrap();
    let out = sim.simulate(&ideal, 3, 7).unwrap();
    assert_eq!(out.len(), ideal.len());
    for (a, b) in out.iter().zip(&ideal) {
        assert_eq!(a.to_bits(), b.to_bits());
    }
}

#[test]
fn same_seed_same_output_other_frames_and_seeds_differ() {
    let cam = Camera::KINECT_V1;
    let ideal = box_scene(&cam);
    let mut cfg = KinectConfig::default();
    cfg.gaussian_noise.enabled = true;
    cfg.lateral_jitter.enabled = true;
    let sim = KinectSim::new(cfg, cam).unwrap();
    let a = sim.simulate(&ideal, 42, 3).unwrap();
    // A reused workspace (after another frame) gives the same result.
    let mut ws = Workspace::new();
    let mut b = vec![0.0; a.len()];
    sim.simulate_into(&ideal, 42, 9, &mut b, &mut ws).unwrap();
    sim.simulate_into(&ideal, 42, 3, &mut b, &mut ws).unwrap();
    assert_eq!(a, b);
    let c = sim.simulate(&ideal, 42, 4).unwrap();
    let d = sim.simulate(&ideal, 43, 3).unwrap();
    let differ = |x: &[f32], y: &[f32]| x.iter().zip(y).filter(|(p, q)| p != q).count();
    assert!(differ(&a, &c) > 10_000, "frames must differ");
    assert!(differ(&a, &d) > 10_000, "seeds must differ");
}

#[test]
fn each_effect_does_its_own_thing() {
    let cam = Camera::KINECT_V1;
    let ideal = box_scene(&cam);
    let run = |cfg: KinectConfig| {
        KinectSim::new(cfg, cam)
            .unwrap()
            .simulate(&ideal, 1, 0)
            .unwrap()
    };
    let holes = |v: &[f32]| v.iter().filter(|z| !z.is_finite()).count();
    let base = holes(&ideal);

    // Quantisation alone: every depth on the ladder fx·b/(k/8), no holes.
    let mut c = KinectConfig::all_off();
    c.quantisation.enabled = true;
    let q = run(c);
    assert_eq!(holes(&q), base);
    for &z in q.iter().filter(|z| z.is_finite()) {
        let k = 8.0 * 580.0 * 0.075 / z as f64;
        assert!((k - k.round()).abs() < 1e-3, "{z} is not on the ladder");
    }

    // Range alone drops the pole at 0.4 m and nothing else.
    let mut c = KinectConfig::all_off();
    c.range.enabled = true;
    let r = run(c);
    let dropped = ideal
        .iter()
        .zip(&r)
        .filter(|(a, b)| a.is_finite() && !b.is_finite())
        .count();
    let near = ideal.iter().filter(|&&z| z < 0.5).count();
    assert_eq!(dropped, near);
    assert!(near > 1000);

    // The authors' fill over invalid pixels shrinks the shadows.
    let def = run(KinectConfig::default());
    let mut c = KinectConfig::default();
    c.dropout.fill_invalid = true;
    let filled = run(c);
    assert!(
        holes(&filled) < holes(&def),
        "{} vs {}",
        holes(&filled),
        holes(&def)
    );

    // Lateral jitter keeps every reading one of the input depths.
    let mut c = KinectConfig::all_off();
    c.lateral_jitter.enabled = true;
    let j = run(c);
    let mut values: Vec<u32> = ideal.iter().map(|z| z.to_bits()).collect();
    values.sort_unstable();
    values.dedup();
    assert!(j.iter().all(|z| values.binary_search(&z.to_bits()).is_ok()));
    assert!(j.iter().zip(&ideal).filter(|(a, b)| a != b).count() > 1000);
}

#[test]
fn bad_input_and_bad_configs_give_one_clear_error() {
    let cam = Camera::KINECT_V1;
    let sim = KinectSim::new(KinectConfig::default(), cam).unwrap();
    let mut ideal = vec![1.0f32; cam.pixel_count()];
    let e = sim.simulate(&ideal[..100], 0, 0).unwrap_err();
    assert!(
        matches!(e, KinectError::Input(_)) && e.to_string().contains("640x480"),
        "{e}"
    );
    ideal[640 * 3 + 5] = f32::NAN;
    let e = sim.simulate(&ideal, 0, 0).unwrap_err().to_string();
    assert!(e.contains("col 5, row 3") && e.contains("NaN"), "{e}");
    ideal[640 * 3 + 5] = -1.0;
    assert!(sim.simulate(&ideal, 0, 0).is_err());
    ideal[640 * 3 + 5] = 0.0;
    assert!(sim.simulate(&ideal, 0, 0).is_err());

    let c = KinectConfig {
        baseline_m: -0.075,
        ..KinectConfig::default()
    };
    let e = KinectSim::new(c, cam).unwrap_err().to_string();
    assert!(e.starts_with("baseline_m:"), "{e}");
    let mut c = KinectConfig::default();
    c.dropout.window = 101;
    let small = Camera {
        width: 80,
        height: 60,
        fx: 72.5,
        fy: 72.5,
        cx: 40.0,
        cy: 30.0,
    };
    let e = KinectSim::new(c, small).unwrap_err().to_string();
    assert!(e.starts_with("dropout.window:"), "{e}");
    let mut c = KinectConfig::default();
    c.dropout.window = 61;
    let e = KinectSim::new(c, small).unwrap_err().to_string();
    assert!(
        e.starts_with("dropout.window:") && e.contains("80x60"),
        "{e}"
    );
    let mut c = KinectConfig::default();
    c.gaussian_noise.sigma_px = f64::NAN;
    let e = KinectSim::new(c, cam).unwrap_err().to_string();
    assert!(e.starts_with("gaussian_noise.sigma_px:"), "{e}");
    let mut bad_cam = cam;
    bad_cam.fx = f64::NAN;
    let e = KinectSim::new(KinectConfig::default(), bad_cam)
        .unwrap_err()
        .to_string();
    assert!(e.contains("camera.fx"), "{e}");
    // From a file: the file name leads.
    let e = KinectConfig::from_ron_str("(quantisation: (steps_per_px: 0.0))", "kinect.ron")
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("kinect.ron: quantisation.steps_per_px:"),
        "{e}"
    );
    let e = KinectConfig::load(std::path::Path::new("/nonexistent/k.ron"))
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("/nonexistent/k.ron:"), "{e}");
}

#[test]
fn works_on_a_downsampled_camera() {
    let cam = Camera::KINECT_V1.downsample(4);
    let ideal = box_scene(&cam);
    let out = KinectSim::new(KinectConfig::default(), cam)
        .unwrap()
        .simulate(&ideal, 2, 0)
        .unwrap();
    let seen = out.iter().filter(|z| z.is_finite()).count();
    assert!(seen > cam.pixel_count() / 2, "{seen}");
}
