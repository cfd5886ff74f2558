//! The sequence format on disk (`sequence`): the documented example
//! loads, round trips are exact, and every kind of bad input gives an error
//! naming the file or field.

use std::path::Path;

use depth_render::png::write_depth_png;
use depth_render::{Camera, NO_SURFACE, Shape};
use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use sequence::{ObjectDef, Sequence, SequenceMeta, SequenceWriter};

/// The example of `datasets/README.md`, verbatim.
const EXAMPLE: &str = r#"(
    camera: (width: 640, height: 480, fx: 580.0, fy: 580.0, cx: 320.0, cy: 240.0),
    depth_scale: 0.001,
    objects: [(name: "box0", shape: Box(size: (0.10, 0.15, 0.20)))],
    frames: [(time: 0.0, depth: "depth/000000.png"), (time: 0.0333, depth: "depth/000001.png")],
    initial_poses: [(translation: (0.0, 0.0, 1.2), rotation: (0.0, 0.0, 0.0, 1.0))],
    ground_truth: Some([
        [(translation: (0.0, 0.0, 1.2), rotation: (0.0, 0.0, 0.0, 1.0))],
        [(translation: (0.001, 0.0, 1.2), rotation: (0.0, 0.0, 0.0, 1.0))],
    ]),
)
"#;

/// A 640×480 depth image: a wall at 2 m, a 1.1 m square in the middle,
/// and a hole (no reading) in the top-left corner.
fn example_depth(shift: usize) -> Vec<f32> {
    let (w, h) = (640, 480);
    let mut d = vec![2.0f32; w * h];
    for row in 200..280 {
        for col in 280 + shift..360 + shift {
            d[row * w + col] = 1.1;
        }
    }
    for row in 0..10 {
        for col in 0..10 {
            d[row * w + col] = NO_SURFACE;
        }
    }
    d
}

/// Writes the example (with `ron` as its sequence.ron) into `dir`.
fn write_example(dir: &Path, ron: &str) {
    std::fs::create_dir_all(dir.join("depth")).unwrap();
    for i in 0..2 {
        write_depth_png(
            &dir.join(format!("depth/{i:06}.png")),
            640,
            480,
            &example_depth(i),
            0.001,
        )
        .unwrap();
    }
    std::fs::write(dir.join("sequence.ron"), ron).unwrap();
}

/// The error message of loading `ron` (with the example's PNGs).
fn load_error(ron: &str) -> String {
    let tmp = tempfile::tempdir().unwrap();
    write_example(tmp.path(), ron);
    match Sequence::load(tmp.path()) {
        Ok(_) => panic!("expected an error for\n{ron}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn the_documented_example_loads() {
    let tmp = tempfile::tempdir().unwrap();
    write_example(tmp.path(), EXAMPLE);
    let seq = Sequence::load(tmp.path()).unwrap();
    assert_eq!(*seq.camera(), Camera::KINECT_V1);
    assert_eq!(seq.depth_scale(), 0.001);
    assert_eq!(seq.objects().len(), 1);
    assert_eq!(seq.objects()[0].name, "box0");
    assert_eq!(
        seq.objects()[0].shape,
        Shape::Box {
            size: [0.10, 0.15, 0.20]
        }
    );
    assert_eq!(seq.times(), &[0.0, 0.0333]);
    assert_eq!(
        seq.initial_poses()[0].translation.vector,
        Vector3::new(0.0, 0.0, 1.2)
    );
    let gt = seq.ground_truth().unwrap();
    assert_eq!(gt.len(), 2);
    assert_eq!(gt[1][0].translation.vector, Vector3::new(0.001, 0.0, 1.2));
    let d = seq.load_frame(1).unwrap();
    assert_eq!(d.len(), 640 * 480);
    assert_eq!(d[0], NO_SURFACE); // the hole: PNG value 0
    assert!((d[240 * 640 + 300] - 1.1).abs() < 1e-6);
    assert!((d[240 * 640 + 500] - 2.0).abs() < 1e-6);
    // Frame 1 is shifted one column right of frame 0.
    let d0 = seq.load_frame(0).unwrap();
    assert!((d0[240 * 640 + 280] - 1.1).abs() < 1e-6 && (d[240 * 640 + 280] - 2.0).abs() < 1e-6);
    assert!(
        seq.load_frame(2)
            .unwrap_err()
            .to_string()
            .contains("out of range")
    );
    // Without ground truth (the field left out) it loads too.
    let start = EXAMPLE.find("    ground_truth").unwrap();
    let no_gt = format!("{})\n", &EXAMPLE[..start]);
    std::fs::write(tmp.path().join("sequence.ron"), no_gt).unwrap();
    assert!(Sequence::load(tmp.path()).unwrap().ground_truth().is_none());
}

/// A 3-object, 4-frame in-memory sequence with awkward values.
fn memory_sequence() -> (SequenceMeta, Vec<Vec<f32>>) {
    let camera = Camera {
        width: 32,
        height: 24,
        fx: 29.0,
        fy: 29.5,
        cx: 15.5,
        cy: 12.0,
    };
    let pose = |k: f64| {
        Isometry3::from_parts(
            Vector3::new(0.1 * k, -0.05 * k, 1.0 + 0.3 * k).into(),
            UnitQuaternion::from_euler_angles(0.3 * k, -1.1 + k, 2.0 * k),
        )
    };
    let objects = (0..3)
        .map(|i| ObjectDef {
            name: format!("crate {i}"),
            shape: Shape::Box {
                size: [0.06 + 0.01 * i as f64, 0.123456789, 0.25],
            },
        })
        .collect();
    let times = vec![0.0, 1.0 / 30.0, 2.0 / 30.0, 0.1 + 1e-9];
    let gt: Vec<Vec<Isometry3<f64>>> = (0..4)
        .map(|f| (0..3).map(|i| pose(f as f64 * 0.1 + i as f64)).collect())
        .collect();
    let meta = SequenceMeta {
        camera,
        depth_scale: 0.0002,
        objects,
        times,
        initial_poses: gt[0].clone(),
        ground_truth: Some(gt),
        robots: Vec::new(),
        ground_truth_joints: None,
    };
    let depths = (0..4)
        .map(|f| {
            (0..camera.pixel_count())
                .map(|p| match (p + f) % 7 {
                    0 => NO_SURFACE,
                    1 => 70.0, // beyond 16 bits at 0.2 mm: no reading
                    k => 0.5 + 0.37 * k as f32 + 0.001 * p as f32,
                })
                .collect()
        })
        .collect();
    (meta, depths)
}

#[test]
fn round_trip_is_exact() {
    let (meta, depths) = memory_sequence();
    let mem = Sequence::in_memory(meta.clone(), &depths).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("seq");
    let saved = mem.save(&dir).unwrap();
    let loaded = Sequence::load(&dir).unwrap();
    for seq in [&saved, &loaded] {
        assert_eq!(seq.camera(), mem.camera());
        assert_eq!(seq.depth_scale(), mem.depth_scale());
        assert_eq!(seq.objects(), mem.objects());
        assert_eq!(seq.times(), mem.times());
        let (a, b) = (seq.ground_truth().unwrap(), mem.ground_truth().unwrap());
        for (ra, rb) in a
            .iter()
            .zip(b)
            .chain([(&seq.initial_poses().to_vec(), &mem.initial_poses().to_vec())])
        {
            for (pa, pb) in ra.iter().zip(rb) {
                assert!((pa.translation.vector - pb.translation.vector).norm() < 1e-15);
                assert!(pa.rotation.angle_to(&pb.rotation) < 1e-9);
            }
        }
        for f in 0..4 {
            let (x, y) = (seq.load_frame(f).unwrap(), mem.load_frame(f).unwrap());
            assert_eq!(x, y, "frame {f}");
        }
    }
    // The in-memory copy is quantised as the PNG is: 0.2 mm steps, no reading
    // beyond range or where nothing was seen.
    let d = mem.load_frame(0).unwrap();
    assert_eq!(d[0], NO_SURFACE);
    assert_eq!(d[1], NO_SURFACE);
    assert!((d[2] - depths[0][2]).abs() <= 0.0001 + 1e-6);
    // Saving the loaded copy again writes the same depth bytes (the RON text
    // may differ in the last digit of re-normalised quaternions).
    let dir2 = tmp.path().join("again");
    let again = loaded.save(&dir2).unwrap();
    assert_eq!(again.objects(), mem.objects());
    assert_eq!(again.times(), mem.times());
    for name in ["depth/000000.png", "depth/000003.png"] {
        let same =
            std::fs::read(dir.join(name)).unwrap() == std::fs::read(dir2.join(name)).unwrap();
        assert!(same, "{name} differs after a second save");
    }
    // And nothing but the sequence is left in the directory (no temp files).
    let mut names: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    names.sort();
    assert_eq!(names, ["depth", "sequence.ron"]);
    assert_eq!(std::fs::read_dir(dir.join("depth")).unwrap().count(), 4);
}

#[test]
fn an_unfinished_write_does_not_look_finished() {
    let (meta, depths) = memory_sequence();
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    Sequence::in_memory(meta.clone(), &depths)
        .unwrap()
        .save(dir)
        .unwrap();
    assert!(Sequence::load(dir).is_ok());
    // Start overwriting, write one frame, then give up.
    let w = SequenceWriter::create(dir, meta.camera, meta.depth_scale).unwrap();
    w.write_frame(0, &depths[0]).unwrap();
    drop(w);
    let e = Sequence::load(dir).unwrap_err().to_string();
    assert!(e.contains("sequence.ron"), "{e}");
    // Finishing with a frame missing is refused, naming the frame file.
    let w = SequenceWriter::create(dir, meta.camera, meta.depth_scale).unwrap();
    for f in [0, 1, 3] {
        w.write_frame(f, &depths[f]).unwrap();
    }
    let e = w.finish(&meta).unwrap_err().to_string();
    assert!(e.contains("000002.png"), "{e}");
    assert!(Sequence::load(dir).is_err());
}

#[test]
fn initial_poses_may_be_left_out() {
    let line = "initial_poses: [(translation: (0.0, 0.0, 1.2), rotation: (0.0, 0.0, 0.0, 1.0))],";
    assert!(EXAMPLE.contains(line));
    let tmp = tempfile::tempdir().unwrap();
    write_example(tmp.path(), EXAMPLE);
    assert!(Sequence::load(tmp.path()).unwrap().has_initial_poses());
    for without in [
        EXAMPLE.replace(line, ""),
        EXAMPLE.replace(line, "initial_poses: [],"),
    ] {
        write_example(tmp.path(), &without);
        let seq = Sequence::load(tmp.path()).unwrap();
        assert!(!seq.has_initial_poses());
        assert!(seq.initial_poses().is_empty());
        assert_eq!(seq.objects().len(), 1);
    }
}

#[test]
fn bad_sequence_files_name_the_field() {
    let cases: &[(&str, &str, &str)] = &[
        // (replace this, with this, error must contain)
        (
            "(name: \"box0\"",
            "(nme: \"box0\"",
            "sequence.ron: not a valid sequence",
        ),
        (
            "initial_poses: [(translation: (0.0, 0.0, 1.2), rotation: (0.0, 0.0, 0.0, 1.0))]",
            "initial_poses: [(translation: (0.0, 0.0, 1.2), rotation: (0.0, 0.0, 0.0, 1.0)), (translation: (0.0, 0.0, 1.5), rotation: (0.0, 0.0, 0.0, 1.0))]",
            "initial_poses: has 2 poses but there are 1 objects",
        ),
        (
            "[(translation: (0.001, 0.0, 1.2), rotation: (0.0, 0.0, 0.0, 1.0))],",
            "[(translation: (0.001, 0.0, 1.2), rotation: (0.0, 0.0, 0.0, 1.0)), (translation: (0.001, 0.0, 1.2), rotation: (0.0, 0.0, 0.0, 1.0))],",
            "ground_truth[1]: has 2 poses but there are 1 objects",
        ),
        (
            "[(translation: (0.001, 0.0, 1.2), rotation: (0.0, 0.0, 0.0, 1.0))],",
            "",
            "ground_truth: has 1 rows but there are 2 frames",
        ),
        (
            "(time: 0.0333,",
            "(time: -0.5,",
            "frames[1].time: times must increase",
        ),
        (
            "(time: 0.0333,",
            "(time: NaN,",
            "frames[1].time: must be finite",
        ),
        (
            "initial_poses: [(translation: (0.0, 0.0, 1.2)",
            "initial_poses: [(translation: (NaN, 0.0, 1.2)",
            "initial_poses[0].translation",
        ),
        (
            "initial_poses: [(translation: (0.0, 0.0, 1.2), rotation: (0.0, 0.0, 0.0, 1.0))]",
            "initial_poses: [(translation: (0.0, 0.0, 1.2), rotation: (0.0, 0.0, 0.5, 1.0))]",
            "initial_poses[0].rotation: must be a unit quaternion",
        ),
        (
            "[(translation: (0.001, 0.0, 1.2), rotation: (0.0, 0.0, 0.0, 1.0))],",
            "[(translation: (0.001, 0.0, 1.2), rotation: (0.0, NaN, 0.0, 1.0))],",
            "ground_truth[1][0].rotation",
        ),
        (
            "depth_scale: 0.001",
            "depth_scale: 0.0",
            "depth_scale: must be finite and > 0",
        ),
        (
            "depth_scale: 0.001",
            "depth_scale: -0.001",
            "depth_scale: must be finite and > 0",
        ),
        (
            "depth_scale: 0.001",
            "depth_scale: NaN",
            "depth_scale: must be finite and > 0",
        ),
        (
            "objects: [(name: \"box0\", shape: Box(size: (0.10, 0.15, 0.20)))]",
            "objects: []",
            "objects: must list at least one object",
        ),
        (
            "size: (0.10, 0.15, 0.20)",
            "size: (0.10, -0.15, 0.20)",
            "objects[0].shape.size",
        ),
        ("fx: 580.0", "fx: 0.0", "camera.fx"),
        (
            "(name: \"box0\"",
            "(name: \"\"",
            "objects[0].name: must not be empty",
        ),
        (
            "\"depth/000001.png\"",
            "\"depth/000007.png\"",
            "000007.png: frame 1: frames[1].depth: no such file",
        ),
    ];
    for (from, to, want) in cases {
        assert!(EXAMPLE.contains(from), "{from}");
        let e = load_error(&EXAMPLE.replacen(from, to, 1));
        assert!(
            e.contains(want),
            "replacing {from:?} by {to:?}: got {e:?}, want {want:?}"
        );
        assert!(e.contains("sequence.ron") || e.contains(".png"), "{e}");
        assert!(!e.contains('\n'), "one line: {e:?}");
    }
    // Zero frames (and then, necessarily, zero ground-truth rows).
    let zero = EXAMPLE
        .replace(
            r#"frames: [(time: 0.0, depth: "depth/000000.png"), (time: 0.0333, depth: "depth/000001.png")]"#,
            "frames: []",
        )
        .replace(
            EXAMPLE
                .get(EXAMPLE.find("    ground_truth").unwrap()..EXAMPLE.rfind(')').unwrap())
                .unwrap(),
            "",
        );
    let e = load_error(&zero);
    assert!(e.contains("frames: must list at least one frame"), "{e}");
    // Two objects with the same name.
    let two = EXAMPLE
        .replace(
            "objects: [(name: \"box0\", shape: Box(size: (0.10, 0.15, 0.20)))]",
            "objects: [(name: \"box0\", shape: Box(size: (0.10, 0.15, 0.20))), (name: \"box0\", shape: Box(size: (0.1, 0.1, 0.1)))]",
        )
        .replace(
            "rotation: (0.0, 0.0, 0.0, 1.0))],\n    ground",
            "rotation: (0.0, 0.0, 0.0, 1.0)), (translation: (0.3, 0.0, 1.2), rotation: (0.0, 0.0, 0.0, 1.0))],\n    ground",
        );
    let e = load_error(&two);
    assert!(e.contains("objects[1].name"), "{e}");
}

#[test]
fn missing_sequence_file_is_named() {
    let tmp = tempfile::tempdir().unwrap();
    let e = Sequence::load(&tmp.path().join("nowhere"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("nowhere") && e.contains("sequence.ron"), "{e}");
}

#[test]
fn bad_depth_images_name_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    write_example(dir, EXAMPLE);
    let seq = Sequence::load(dir).unwrap();
    let png1 = dir.join("depth/000001.png");
    // 8-bit grey.
    image::GrayImage::new(640, 480).save(&png1).unwrap();
    let e = seq.load_frame(1).unwrap_err().to_string();
    assert!(
        e.contains("000001.png") && e.contains("frame 1") && e.contains("16-bit"),
        "{e}"
    );
    // Corrupt.
    std::fs::write(&png1, b"\x89PNG\r\n\x1a\ngarbage").unwrap();
    let e = seq.load_frame(1).unwrap_err().to_string();
    assert!(e.contains("000001.png") && e.contains("PNG"), "{e}");
    // Wrong size.
    write_depth_png(&png1, 320, 240, &vec![1.0; 320 * 240], 0.001).unwrap();
    let e = seq.load_frame(1).unwrap_err().to_string();
    assert!(
        e.contains("000001.png") && e.contains("320×240") && e.contains("640×480"),
        "{e}"
    );
    // Deleted after loading.
    std::fs::remove_file(&png1).unwrap();
    let e = seq.load_frame(1).unwrap_err().to_string();
    assert!(e.contains("000001.png"), "{e}");
    // Frame 0 is still fine.
    assert_eq!(seq.load_frame(0).unwrap().len(), 640 * 480);
}

#[test]
fn bad_in_memory_sequences_are_rejected() {
    let (meta, depths) = memory_sequence();
    let mut m = meta.clone();
    m.times[2] = m.times[1];
    let e = Sequence::in_memory(m, &depths).unwrap_err().to_string();
    assert!(e.contains("frames[2].time"), "{e}");
    let mut d = depths.clone();
    d[3].pop();
    let e = Sequence::in_memory(meta.clone(), &d)
        .unwrap_err()
        .to_string();
    assert!(e.contains("frame 3"), "{e}");
    let mut d = depths.clone();
    d[1][5] = f32::NAN;
    let e = Sequence::in_memory(meta.clone(), &d)
        .unwrap_err()
        .to_string();
    assert!(e.contains("frame 1") && e.contains("depth[5]"), "{e}");
    let mut m = meta;
    m.initial_poses[1].translation.vector.y = f64::NAN;
    let e = Sequence::in_memory(m, &depths).unwrap_err().to_string();
    assert!(e.contains("initial_poses[1].translation"), "{e}");
}

#[test]
fn the_committed_sample_loads() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../datasets/sample-1box");
    let seq = Sequence::load(&dir).unwrap();
    assert_eq!(seq.objects().len(), 1);
    assert_eq!(seq.ground_truth().unwrap().len(), seq.frame_count());
    for f in 0..seq.frame_count() {
        let d = seq.load_frame(f).unwrap();
        assert_eq!(d.len(), seq.camera().pixel_count());
    }
}
