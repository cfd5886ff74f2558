//! End-to-end tests of `cpf-tracker render`: example scenes, an analytic
//! face-on box, CPU vs wgpu through the CLI, and bad input (one line, exit 2).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use depth_render::png::read_u16_png;

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_cpf-tracker"));
    c.env("XDG_RUNTIME_DIR", std::env::temp_dir());
    c
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn render(scene: &Path, out: &Path, extra: &[&str]) -> Output {
    bin()
        .arg("render")
        .arg(scene)
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .expect("run cpf-tracker")
}

/// Asserts a user error: exit code 2, one `error:` line naming `needle`.
fn assert_user_error(o: &Output, needle: &str) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "stderr: {err}");
    let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "expected one line, got: {err}");
    assert!(lines[0].starts_with("error:"), "{err}");
    assert!(lines[0].contains(needle), "expected {needle:?} in: {err}");
    assert!(!err.contains("panicked"), "{err}");
}

const FACE_ON: &str = "(
    camera: (width: 80, height: 60, fx: 100.0, fy: 100.0, cx: 40.0, cy: 30.0),
    objects: [
        (shape: Box(size: (0.21, 0.11, 0.4)),
         pose: (translation: (0.0, 0.0, 1.2), rotation: (0.0, 0.0, 0.0, 1.0))),
    ],
)";

#[test]
fn face_on_box_gives_the_predicted_png() {
    let dir = tempfile::tempdir().unwrap();
    let scene = dir.path().join("face.ron");
    std::fs::write(&scene, FACE_ON).unwrap();
    let out = dir.path().join("face.png");
    let o = render(
        &scene,
        &out,
        &["--backend", "cpu", "--depth-scale", "0.0005"],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("backend cpu") && stdout.contains("adapter"),
        "{stdout}"
    );
    let (w, h, v) = read_u16_png(&out).unwrap();
    assert_eq!((w, h), (80, 60));
    // Front face at z = 1.0 m → 2000 units of 0.5 mm; columns 30..=50, rows 25..=35.
    for row in 0..60 {
        for col in 0..80 {
            let expect = if (30..=50).contains(&col) && (25..=35).contains(&row) {
                2000
            } else {
                0
            };
            assert_eq!(v[row * 80 + col], expect, "({col},{row})");
        }
    }
    // Nothing but the PNG is left in the directory (no temporary files).
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 2);
}

#[test]
fn example_scenes_render_on_cpu_and_wgpu() {
    let dir = tempfile::tempdir().unwrap();
    let require = std::env::var("CPF_REQUIRE_WGPU").is_ok_and(|v| !v.is_empty() && v != "0");
    for name in ["one_box", "three_boxes_table", "twelve_boxes"] {
        let scene = repo().join("assets/scenes").join(format!("{name}.ron"));
        let cpu_png = dir.path().join(format!("{name}_cpu.png"));
        let o = render(&scene, &cpu_png, &["--backend", "cpu"]);
        assert!(
            o.status.success(),
            "{name}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let (w, h, a) = read_u16_png(&cpu_png).unwrap();
        assert_eq!((w, h), (640, 480));
        let covered = a.iter().filter(|v| **v != 0).count();
        assert!(covered > 5000, "{name}: {covered}");
        let stdout = String::from_utf8_lossy(&o.stdout);
        assert!(
            stdout.contains(&format!("{covered} of 307200 pixels")),
            "{stdout}"
        );
        // Depths in millimetres lie within the scenes' range (0.5–2.1 m).
        assert!(
            a.iter().all(|v| *v == 0 || (500..=2100).contains(v)),
            "{name}"
        );

        let gpu_png = dir.path().join(format!("{name}_wgpu.png"));
        let o = render(&scene, &gpu_png, &["--backend", "wgpu"]);
        if !o.status.success() {
            assert!(
                !require,
                "{name}: wgpu required but failed: {}",
                String::from_utf8_lossy(&o.stderr)
            );
            assert_user_error(&o, "wgpu");
            eprintln!("!!!! SKIPPING the wgpu half of the CLI test: no adapter !!!!");
            continue;
        }
        let stdout = String::from_utf8_lossy(&o.stdout);
        assert!(stdout.contains("backend wgpu"), "{stdout}");
        let (_, _, b) = read_u16_png(&gpu_png).unwrap();
        let differ = a
            .iter()
            .zip(&b)
            .filter(|(x, y)| x.abs_diff(**y) > 1)
            .count();
        assert!(
            differ * 2000 <= a.len(),
            "{name}: {differ} pixels differ between cpu and wgpu"
        );
    }
}

#[test]
fn bad_input_is_one_line_and_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out.png");
    let write = |name: &str, text: &str| {
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    let o = render(&write("malformed.ron", "(camera: (width: 80,"), &out, &[]);
    assert_user_error(&o, "malformed.ron");
    let o = render(
        &write(
            "quat.ron",
            &FACE_ON.replace("0.0, 0.0, 1.0)))", "0.0, 0.0, 1.5)))"),
        ),
        &out,
        &[],
    );
    assert_user_error(&o, "objects[0].pose.rotation");
    let o = render(
        &write("size.ron", &FACE_ON.replace("0.21, 0.11", "0.21, 0.0")),
        &out,
        &[],
    );
    assert_user_error(&o, "objects[0].shape.size");
    let o = render(
        &write("neg.ron", &FACE_ON.replace("0.21, 0.11", "-0.21, 0.11")),
        &out,
        &[],
    );
    assert_user_error(&o, "objects[0].shape.size");
    let o = render(
        &write("fx.ron", &FACE_ON.replace("fx: 100.0", "fx: -100.0")),
        &out,
        &[],
    );
    assert_user_error(&o, "camera.fx");
    let o = render(
        &write("zero.ron", &FACE_ON.replace("height: 60", "height: 0")),
        &out,
        &[],
    );
    assert_user_error(&o, "camera.height");
    let o = render(
        &write("big.ron", &FACE_ON.replace("width: 80", "width: 4000000")),
        &out,
        &["--backend", "cpu"],
    );
    assert_user_error(&o, "camera.width");
    let o = render(&dir.path().join("missing.ron"), &out, &[]);
    assert_user_error(&o, "missing.ron");
    let face = write("face.ron", FACE_ON);
    let o = render(&face, &out, &["--depth-scale", "0"]);
    assert_user_error(&o, "--depth-scale");
    let o = render(&face, &out, &["--backend", "vulkan"]);
    assert_eq!(o.status.code(), Some(2));
    let unwritable = dir.path().join("no/such/dir/out.png");
    let o = render(&face, &unwritable, &["--backend", "cpu"]);
    assert_user_error(&o, "out.png");
    assert!(!out.exists(), "no output may be written on errors");
    // A quaternion within 1e-3 of unit length is normalised and accepted.
    let o = render(
        &write(
            "nearly.ron",
            &FACE_ON.replace("0.0, 0.0, 1.0)))", "0.0, 0.0, 1.0004)))"),
        ),
        &out,
        &["--backend", "cpu"],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}
