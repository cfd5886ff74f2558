//! Realism against the real Kinect frames in `assets/reference-depth/` and
//! the published noise law: the quantisation ladder and the noise σ.

mod common;

use common::{AnalyticScene, ladder_constant, load_reference_mm, plane_fit_rms};
use depth_render::Camera;
use kinect_sim::{KinectConfig, KinectSim};

/// Depths written to a 16-bit millimetre PNG, as the real frames were.
fn to_mm(z: f32) -> f64 {
    if z.is_finite() {
        (z as f64 * 1000.0).round()
    } else {
        0.0
    }
}

#[test]
fn quantisation_ladder_matches_the_real_frames() {
    // The real frames: distinct millimetre values are the sensor's levels.
    let mut real = Vec::new();
    for (file, unit, lo, hi) in [
        ("pcl_floor_frame0_mm.png", 0.001, 1000.0, 1500.0),
        ("pcl_floor_frame2_mm.png", 0.001, 1000.0, 1500.0),
        ("tum_office_depth_5000.png", 0.0002, 1500.0, 2500.0),
    ] {
        let (mm, w, h) = load_reference_mm(file, unit);
        assert_eq!((w, h), (640, 480), "{file}");
        let (k, n, worst_gap) = ladder_constant(mm.iter().copied().filter(|&z| z > 0.0), lo, hi);
        eprintln!(
            "{file}: K = {k:.0} mm from {n} levels in [{lo}, {hi}] mm, worst gap {worst_gap:.2}"
        );
        assert!(
            worst_gap < 1.6,
            "{file}: a level is missing (gap {worst_gap:.2}), the estimate would be biased"
        );
        real.push(k);
    }
    let k_real = real.iter().sum::<f64>() / real.len() as f64;
    for k in &real {
        assert!(
            (k / k_real - 1.0).abs() < 0.05,
            "real frames disagree: {real:?}"
        );
    }

    // The simulator on a slanted flat wall from 1 m to 1.5 m, defaults
    // (noise included: it moves pixels between levels, never off them).
    let cam = Camera::KINECT_V1;
    let scene = AnalyticScene::slanted_wall(&cam, 1.0, 1.5);
    let sim = KinectSim::new(KinectConfig::default(), cam).unwrap();
    let out = sim.simulate(&scene.render(&cam), 5, 0).unwrap();
    let (k_sim_mm, n_mm, gap_mm) = ladder_constant(out.iter().map(|&z| to_mm(z)), 1000.0, 1500.0);
    let (k_sim, n_f, _) = ladder_constant(out.iter().map(|&z| z as f64 * 1000.0), 1000.0, 1500.0);
    eprintln!(
        "simulated: K = {k_sim_mm:.0} mm from {n_mm} mm levels (worst gap {gap_mm:.2}), \
         {k_sim:.0} mm from {n_f} float levels; real mean K = {k_real:.0} mm"
    );
    // 1/8 px with f = 580, b = 0.075: K = 8·f·b = 348 m exactly.
    assert!((k_sim / 348_000.0 - 1.0).abs() < 1e-3, "{k_sim}");
    assert!(gap_mm < 1.6, "simulated ladder has a missing level");
    let rel = k_sim_mm / k_real - 1.0;
    assert!(
        rel.abs() < 0.05,
        "simulated ladder {k_sim_mm:.0} mm vs real {k_real:.0} mm ({:+.1} %)",
        rel * 100.0
    );
}

/// Nguyen, Izadi & Lovell (2012): axial noise of the Kinect v1.
fn nguyen_sigma(z: f64) -> f64 {
    0.0012 + 0.0019 * (z - 0.4).powi(2)
}

/// Mean plane-fit RMS over 24×24 patches of a flat wall at `z`, over
/// several frames (the measure behind Nguyen's law and behind the figures
/// of the reference README).
fn wall_noise(cfg: KinectConfig, z: f64) -> f64 {
    let cam = Camera::KINECT_V1;
    let ideal = AnalyticScene::wall(z).render(&cam);
    let sim = KinectSim::new(cfg, cam).unwrap();
    let mut rms = Vec::new();
    for frame in 0..6 {
        let out = sim.simulate(&ideal, 11, frame).unwrap();
        for py in 0..8 {
            for px in 0..12 {
                if let Some(r) = plane_fit_rms(&out, 640, 20 + px * 50, 20 + py * 55, 24) {
                    rms.push(r);
                }
            }
        }
    }
    assert!(rms.len() > 500, "too few patches with readings at {z} m");
    rms.iter().sum::<f64>() / rms.len() as f64
}

#[test]
fn noise_on_a_flat_wall_grows_like_z_squared_and_follows_nguyen() {
    let cfg = KinectConfig::default();
    let zs = [1.0, 2.0, 3.0];
    let s: Vec<f64> = zs.iter().map(|&z| wall_noise(cfg, z)).collect();
    for (z, s) in zs.iter().zip(&s) {
        eprintln!(
            "defaults: z = {z} m: sigma = {:.2} mm, Nguyen {:.2} mm, ratio {:.2}",
            s * 1e3,
            nguyen_sigma(*z) * 1e3,
            s / nguyen_sigma(*z)
        );
    }
    let s1 = s[0];
    for (z, s) in zs.iter().zip(&s) {
        let ratio = s / nguyen_sigma(*z);
        assert!(
            (0.5..=2.0).contains(&ratio),
            "z = {z}: sigma {s} vs Nguyen {} (x{ratio:.2})",
            nguyen_sigma(*z)
        );
        // Growth like z²: sigma/z² the same at every distance within 25 %.
        let g = (s / (z * z)) / s1;
        assert!(
            (g - 1.0).abs() < 0.25,
            "sigma/z² at {z} m is {g:.2} times that at 1 m"
        );
    }
    // For the record: the authors' Gaussian alone.
    let mut g = KinectConfig::default();
    g.perlin_noise.enabled = false;
    g.gaussian_noise.enabled = true;
    for z in zs {
        let s = wall_noise(g, z);
        eprintln!(
            "gaussian 0.15 px only: z = {z} m: sigma = {:.2} mm, Nguyen {:.2} mm, ratio {:.2}",
            s * 1e3,
            nguyen_sigma(z) * 1e3,
            s / nguyen_sigma(z)
        );
    }
}

/// RMS of (simulated − true depth) over every pixel with a reading of a
/// flat fronto-parallel wall at `z`, over several frames. Unlike a plane
/// fit, this sees a low-frequency bias (a slowly varying warp) as error.
fn wall_error_vs_truth(cfg: KinectConfig, z: f64) -> f64 {
    let cam = Camera::KINECT_V1;
    let ideal = AnalyticScene::wall(z).render(&cam);
    let sim = KinectSim::new(cfg, cam).unwrap();
    let (mut n, mut ss) = (0usize, 0.0f64);
    for frame in 0..4 {
        let out = sim.simulate(&ideal, 13, frame).unwrap();
        for &o in out.iter().filter(|o| o.is_finite()) {
            n += 1;
            ss += (o as f64 - z).powi(2);
        }
    }
    assert!(
        n > 4 * cam.pixel_count() * 9 / 10,
        "too few readings at {z} m: {n}"
    );
    (ss / n as f64).sqrt()
}

#[test]
fn error_against_the_true_depth_follows_nguyen_and_grows_like_z_squared() {
    let zs = [1.0, 2.0, 3.0];
    let cfg = KinectConfig::default();
    let e: Vec<f64> = zs.iter().map(|&z| wall_error_vs_truth(cfg, z)).collect();
    for (z, e) in zs.iter().zip(&e) {
        eprintln!(
            "defaults: z = {z} m: RMS vs truth = {:.2} mm, Nguyen {:.2} mm, ratio {:.2}, \
             RMS/z² = {:.2} mm/m²",
            e * 1e3,
            nguyen_sigma(*z) * 1e3,
            e / nguyen_sigma(*z),
            e / (z * z) * 1e3
        );
    }
    let e1 = e[0];
    for (z, e) in zs.iter().zip(&e) {
        let ratio = e / nguyen_sigma(*z);
        assert!(
            (0.5..=2.0).contains(&ratio),
            "z = {z}: RMS vs truth {e} vs Nguyen {} (x{ratio:.2})",
            nguyen_sigma(*z)
        );
        let g = (e / (z * z)) / e1;
        assert!(
            (g - 1.0).abs() < 0.25,
            "RMS/z² at {z} m is {g:.2} times that at 1 m"
        );
    }
    // For the record: the authors' scale 0.4, their Gaussian, and both
    // noises together.
    let mut a = KinectConfig::default();
    a.perlin_noise.scale_px = 0.4;
    let mut g = KinectConfig::default();
    g.perlin_noise.enabled = false;
    g.gaussian_noise.enabled = true;
    let mut both = KinectConfig::default();
    both.gaussian_noise.enabled = true;
    let mut none = KinectConfig::default();
    none.perlin_noise.enabled = false;
    for (name, c) in [
        ("perlin scale 0.4", a),
        ("gaussian 0.15 px only", g),
        ("defaults + gaussian 0.15 px", both),
        ("no noise (quantisation only)", none),
    ] {
        for z in zs {
            let e = wall_error_vs_truth(c, z);
            eprintln!(
                "{name}: z = {z} m: RMS vs truth = {:.2} mm, ratio to Nguyen {:.2}",
                e * 1e3,
                e / nguyen_sigma(z)
            );
        }
    }
}
