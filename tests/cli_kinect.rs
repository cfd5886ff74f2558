//! `cpf-tracker render SCENE.ron --kinect [--seed S] [--kinect-config FILE]`:
//! the rendered scene passes through kinect-sim before it is written.

use std::path::Path;
use std::process::Command;

use depth_render::png::read_depth_png;

const SCENE: &str = include_str!("../crates/kinect-sim/examples/demo_scene.ron");

fn cli(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_cpf-tracker"))
        .args(args)
        .output()
        .expect("run cpf-tracker")
}

fn render(dir: &Path, name: &str, extra: &[&str]) -> Vec<f32> {
    let out = dir.join(name);
    let scene = dir.join("scene.ron");
    let mut args = vec![
        "render",
        scene.to_str().unwrap(),
        "--backend",
        "cpu",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    let o = cli(&args);
    assert!(
        o.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let (w, h, depth) = read_depth_png(&out, 0.001).expect("read png");
    assert_eq!((w, h), (640, 480));
    depth
}

#[test]
fn render_with_kinect_simulation() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("scene.ron"), SCENE).unwrap();
    let ideal = render(dir.path(), "ideal.png", &[]);
    let a = render(dir.path(), "a.png", &["--kinect", "--seed", "3"]);
    let a2 = render(dir.path(), "a2.png", &["--kinect", "--seed", "3"]);
    let b = render(dir.path(), "b.png", &["--kinect", "--seed", "4"]);
    assert_eq!(
        std::fs::read(dir.path().join("a.png")).unwrap(),
        std::fs::read(dir.path().join("a2.png")).unwrap(),
        "same seed, same file"
    );
    assert_eq!(a, a2);
    assert_ne!(a, b, "another seed, other noise");
    let holes = |d: &[f32]| d.iter().filter(|z| !z.is_finite()).count();
    assert!(
        holes(&a) > holes(&ideal) + 1000,
        "shadows and dropout add holes: {} vs {}",
        holes(&a),
        holes(&ideal)
    );
    // Depth comes in disparity levels: distinct millimetre values between
    // 1.0 and 1.5 m are about z²/348 m apart (K = 8·f·b = 348 m).
    let mut levels: Vec<f32> = a
        .iter()
        .copied()
        .filter(|z| (1.0..=1.5).contains(z))
        .collect();
    levels.sort_by(f32::total_cmp);
    levels.dedup();
    let (z0, z1) = (levels[0] as f64, levels[levels.len() - 1] as f64);
    let k = (levels.len() - 1) as f64 / (1.0 / z0 - 1.0 / z1);
    assert!(
        (k / 348.0 - 1.0).abs() < 0.03,
        "ladder constant {k} m from {} levels",
        levels.len()
    );
    let mut ideal_levels: Vec<f32> = ideal
        .iter()
        .copied()
        .filter(|z| (1.0..=1.5).contains(z))
        .collect();
    ideal_levels.sort_by(f32::total_cmp);
    ideal_levels.dedup();
    assert!(
        ideal_levels.len() > 3 * levels.len(),
        "the plain render is not quantised"
    );

    // A config file: all effects off except the range gives the plain render.
    let cfg = dir.path().join("off.ron");
    std::fs::write(
        &cfg,
        "(shadows: (enabled: false), quantisation: (enabled: false), dropout: (enabled: false), perlin_noise: (enabled: false))",
    )
    .unwrap();
    let off = render(
        dir.path(),
        "off.png",
        &["--kinect-config", cfg.to_str().unwrap()],
    );
    assert_eq!(off, ideal);
}

#[test]
fn bad_kinect_flags_and_configs_exit_2_with_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("scene.ron");
    std::fs::write(&scene, SCENE).unwrap();
    let out = dir.path().join("x.png");
    let bad = dir.path().join("bad.ron");
    std::fs::write(&bad, "(baseline_m: -0.075)").unwrap();
    let o = cli(&[
        "render",
        scene.to_str().unwrap(),
        "--backend",
        "cpu",
        "--out",
        out.to_str().unwrap(),
        "--kinect-config",
        bad.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(
        err.starts_with("error: ") && err.contains("bad.ron") && err.contains("baseline_m"),
        "{err}"
    );
    assert!(!out.exists(), "no output on error");

    std::fs::write(&bad, "(dropout: (window: 8))").unwrap();
    let o = cli(&[
        "render",
        scene.to_str().unwrap(),
        "--backend",
        "cpu",
        "--out",
        out.to_str().unwrap(),
        "--kinect-config",
        bad.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("dropout.window"));

    // --seed needs --kinect.
    let o = cli(&[
        "render",
        scene.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--seed",
        "3",
    ]);
    assert_eq!(o.status.code(), Some(2));
}
