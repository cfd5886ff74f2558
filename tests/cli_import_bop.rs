//! End-to-end tests of `cpf-tracker import bop`: a small BOP-format scene
//! written here (scene_camera.json, scene_gt.json, models_info.json, depth
//! PNGs) is imported; the sequence refers to the dataset's PNGs in place and
//! its ground truth is the fixture's; non-box objects are refused unless
//! `--as-boxes`; intrinsics that change within the scene are an error.

use std::path::Path;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use sequence::Sequence;

mod common;

use common::{assert_one_error_line, bin, ok};

/// Camera-from-model of object `k` in image `i` (row-major R, t in mm).
fn pose(k: usize, i: usize) -> Isometry3<f64> {
    let rot = UnitQuaternion::from_euler_angles(0.1 * i as f64, 0.2 + k as f64, -0.05 * i as f64);
    Isometry3::from_parts(
        Translation3::new(
            0.05 * k as f64 - 0.02,
            0.01 * i as f64,
            0.9 + 0.1 * k as f64,
        ),
        rot,
    )
}

fn r_t(p: &Isometry3<f64>) -> (Vec<f64>, Vec<f64>) {
    let m = p.rotation.to_rotation_matrix();
    let r = (0..3)
        .flat_map(|a| (0..3).map(move |b| m[(a, b)]))
        .collect();
    let t = p.translation.vector.iter().map(|v| v * 1e3).collect();
    (r, t)
}

/// Writes `root/test/000003/…` and `root/models/models_info.json`: object 1
/// a box whose bounding box is off its origin, object 7 a bowl.
fn fixture(root: &Path, change_k: bool) {
    let scene = root.join("test/000003");
    std::fs::create_dir_all(scene.join("depth")).unwrap();
    std::fs::create_dir_all(root.join("models")).unwrap();
    let mut cams = serde_json::Map::new();
    let mut gts = serde_json::Map::new();
    for i in 0..3usize {
        let fx = if change_k && i == 2 { 600.0 } else { 570.0 };
        cams.insert(
            i.to_string(),
            serde_json::json!({"cam_K": [fx, 0.0, 32.0, 0.0, 571.0, 24.0, 0.0, 0.0, 1.0], "depth_scale": 0.1}),
        );
        let row: Vec<_> = [1u32, 7]
            .iter()
            .enumerate()
            .map(|(k, id)| {
                let (r, t) = r_t(&pose(k, i));
                serde_json::json!({"cam_R_m2c": r, "cam_t_m2c": t, "obj_id": id})
            })
            .collect();
        gts.insert(i.to_string(), serde_json::Value::Array(row));
        let depth = vec![9000u16; 64 * 48];
        depth_render::png::write_u16_png(&scene.join(format!("depth/{i:06}.png")), 64, 48, depth)
            .unwrap();
    }
    std::fs::write(
        scene.join("scene_camera.json"),
        serde_json::Value::Object(cams).to_string(),
    )
    .unwrap();
    std::fs::write(
        scene.join("scene_gt.json"),
        serde_json::Value::Object(gts).to_string(),
    )
    .unwrap();
    let diag = (40f64.powi(2) + 60f64.powi(2) + 80f64.powi(2)).sqrt();
    let info = serde_json::json!({
        "1": {"diameter": diag, "min_x": -10.0, "min_y": -30.0, "min_z": -40.0, "size_x": 40.0, "size_y": 60.0, "size_z": 80.0},
        "7": {"diameter": 100.0, "min_x": -50.0, "min_y": -50.0, "min_z": -20.0, "size_x": 100.0, "size_y": 100.0, "size_z": 40.0},
    });
    std::fs::write(root.join("models/models_info.json"), info.to_string()).unwrap();
}

fn import(root: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    bin()
        .args(["import", "bop"])
        .arg(root.join("test"))
        .args(["--scene", "3", "--out"])
        .arg(out)
        .args(extra)
        .output()
        .unwrap()
}

#[test]
fn a_bop_scene_imports_with_its_ground_truth_and_the_pngs_in_place() {
    let tmp = tempfile::tempdir().unwrap();
    fixture(tmp.path(), false);
    let out = tmp.path().join("seq");
    // Object 7 is a bowl by its models_info: refused, named.
    let o = import(tmp.path(), &out, &[]);
    assert_one_error_line(&o, &["models_info.json", "obj 7", "--as-boxes"]);
    assert!(!out.join("sequence.ron").exists());
    let o = import(tmp.path(), &out, &["--objects", "1"]);
    let stdout = ok(&o);
    assert!(
        stdout.contains("imported 3 frames of BOP scene 3 with 1 objects"),
        "{stdout}"
    );
    assert!(
        String::from_utf8_lossy(&o.stderr)
            .contains("obj 1: the bounding box's centre is (10.0, 0.0, 0.0) mm")
    );
    let seq = Sequence::load(&out).unwrap();
    assert_eq!(seq.camera().fx, 570.0);
    assert_eq!(seq.camera().width, 64);
    assert_eq!(seq.depth_scale(), 0.1 * 1e-3);
    assert_eq!(seq.times(), &[0.0, 1.0 / 30.0, 2.0 / 30.0]);
    assert!(!out.join("depth").exists(), "the PNGs are used in place");
    assert!((seq.load_frame(1).unwrap()[0] - 0.9).abs() < 1e-6);
    let gt = seq.ground_truth().unwrap();
    let centre = Translation3::from(Vector3::new(0.01, 0.0, 0.0));
    for (i, row) in gt.iter().enumerate() {
        let want = pose(0, i) * centre;
        assert!(
            (row[0].translation.vector - want.translation.vector).norm() < 1e-9,
            "frame {i}"
        );
        assert!(row[0].rotation.angle_to(&want.rotation) < 1e-6, "frame {i}");
    }
    assert_eq!(seq.initial_poses()[0], gt[0][0]);
    assert_eq!(seq.objects()[0].name, "obj_000001");

    let out2 = tmp.path().join("seq2");
    ok(&import(tmp.path(), &out2, &["--as-boxes", "--quiet"]));
    let seq = Sequence::load(&out2).unwrap();
    assert_eq!(seq.objects().len(), 2);
    let g = &seq.ground_truth().unwrap()[2][1];
    assert!((g.translation.vector - pose(1, 2).translation.vector).norm() < 1e-9);
}

#[test]
fn intrinsics_that_change_within_a_scene_are_an_error() {
    let tmp = tempfile::tempdir().unwrap();
    fixture(tmp.path(), true);
    let out = tmp.path().join("seq");
    let o = import(tmp.path(), &out, &["--as-boxes"]);
    assert_one_error_line(
        &o,
        &["scene_camera.json", "\"2\".cam_K", "intrinsics change"],
    );
    assert!(!out.join("sequence.ron").exists());
}
