//! Sequences with robots: round trip, backwards compatibility with box-only
//! files, and every bad-input case naming the file and the field.

use std::path::{Path, PathBuf};

use depth_render::{Camera, NO_SURFACE};
use nalgebra::Isometry3;
use robot::RobotError;
use sequence::{SEQUENCE_FILE, Sequence, SequenceError, SequenceMeta, SequenceRobot};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn two_arm_path() -> PathBuf {
    repo().join("assets/robots/two_arm.ron")
}

/// A 3-frame robot-only sequence of the two-arm robot at 80×60, its joints
/// moving a little.
fn robot_meta() -> SequenceMeta {
    let robot = SequenceRobot::from_file("two_arm", &two_arm_path(), None, Vec::new()).unwrap();
    let q0 = robot.tree().initial_q().to_vec();
    let robot = robot.with_initial_joints(q0.clone());
    let gt: Vec<Vec<Vec<f64>>> = (0..3)
        .map(|f| {
            let mut q = q0.clone();
            q[0] += 0.01 * f as f64;
            q[29] = 0.1 * f as f64;
            vec![q]
        })
        .collect();
    SequenceMeta {
        camera: Camera::KINECT_V1.downsample(8),
        depth_scale: 0.001,
        objects: Vec::new(),
        times: vec![0.0, 1.0 / 30.0, 2.0 / 30.0],
        initial_poses: Vec::new(),
        ground_truth: None,
        robots: vec![robot],
        ground_truth_joints: Some(gt),
    }
}

fn depths(meta: &SequenceMeta) -> Vec<Vec<f32>> {
    (0..meta.times.len())
        .map(|f| {
            (0..meta.camera.pixel_count())
                .map(|p| {
                    if (p + f) % 5 == 0 {
                        NO_SURFACE
                    } else {
                        1.0 + 0.001 * p as f32
                    }
                })
                .collect()
        })
        .collect()
}

/// Writes the robot sequence to a new directory and returns it.
fn written() -> (tempfile::TempDir, Sequence) {
    let meta = robot_meta();
    let seq = Sequence::in_memory(meta.clone(), &depths(&meta)).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let loaded = seq.save(dir.path()).unwrap();
    (dir, loaded)
}

#[test]
fn robot_sequences_round_trip_with_their_description_copied() {
    let meta = robot_meta();
    let (dir, loaded) = written();
    // The description is copied verbatim beside sequence.ron.
    let copied = std::fs::read_to_string(dir.path().join("two_arm.ron")).unwrap();
    assert_eq!(copied, std::fs::read_to_string(two_arm_path()).unwrap());
    assert_eq!(loaded.robots().len(), 1);
    let r = &loaded.robots()[0];
    assert_eq!(r.name(), "two_arm");
    assert_eq!(r.description_file(), "two_arm.ron");
    assert_eq!(r.dof(), 30);
    assert_eq!(r.tree().dof(), 30);
    assert_eq!(r.initial_joints(), meta.robots[0].initial_joints());
    assert_eq!(
        loaded.ground_truth_joints().unwrap(),
        meta.ground_truth_joints.as_deref().unwrap()
    );
    assert!(loaded.robot("two_arm").is_some() && loaded.robot("x").is_none());
    assert!(loaded.objects().is_empty() && loaded.ground_truth().is_none());
    // Saving again gives identical files.
    let text = std::fs::read_to_string(dir.path().join(SEQUENCE_FILE)).unwrap();
    assert!(text.contains("robots: ["), "{text}");
    assert!(text.contains("ground_truth_joints: Some(["), "{text}");
    let again = tempfile::tempdir().unwrap();
    let twice = loaded.save(again.path()).unwrap();
    assert_eq!(
        std::fs::read_to_string(again.path().join(SEQUENCE_FILE)).unwrap(),
        text
    );
    assert_eq!(
        twice.load_frame_raw(2).unwrap(),
        loaded.load_frame_raw(2).unwrap()
    );
    // Forward kinematics of the loaded tree are the description's.
    let fk = r.tree().link_poses(r.initial_joints()).unwrap();
    let direct =
        robot::KinematicTree::new(&robot::RobotDescription::load(&two_arm_path()).unwrap())
            .unwrap()
            .link_poses(r.initial_joints())
            .unwrap();
    assert_eq!(fk, direct);
}

#[test]
fn a_root_pose_override_is_applied_and_written() {
    let mut meta = robot_meta();
    let root = Isometry3::translation(0.1, 0.2, 1.4);
    let r = meta.robots.remove(0);
    meta.robots.push(
        SequenceRobot::from_file("two_arm", &two_arm_path(), Some(root), Vec::new())
            .unwrap()
            .with_initial_joints(r.initial_joints().to_vec()),
    );
    let seq = Sequence::in_memory(meta.clone(), &depths(&meta)).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let loaded = seq.save(dir.path()).unwrap();
    let r = &loaded.robots()[0];
    assert!((r.root_pose().translation.vector - root.translation.vector).norm() < 1e-12);
    assert_eq!(
        r.tree().link_poses(r.initial_joints()).unwrap()[0],
        *r.root_pose()
    );
    let text = std::fs::read_to_string(dir.path().join(SEQUENCE_FILE)).unwrap();
    assert!(text.contains("root_pose: Some("), "{text}");
}

#[test]
fn box_sequences_load_and_save_byte_for_byte() {
    let src = repo().join("datasets/sample-1box");
    let seq = Sequence::load(&src).unwrap();
    assert!(seq.robots().is_empty());
    assert!(seq.ground_truth_joints().is_none());
    let dir = tempfile::tempdir().unwrap();
    let saved = seq.save(dir.path()).unwrap();
    let orig = std::fs::read_to_string(src.join(SEQUENCE_FILE)).unwrap();
    let once = std::fs::read_to_string(dir.path().join(SEQUENCE_FILE)).unwrap();
    // No robot fields are written for a box sequence; loading normalises
    // the stored quaternions (the last digits of rotations may change), so
    // every line but those is the dataset's, byte for byte.
    assert!(!once.contains("robots") && !once.contains("ground_truth_joints"));
    assert_eq!(orig.lines().count(), once.lines().count());
    for (a, b) in orig.lines().zip(once.lines()) {
        if !a.contains("rotation") {
            assert_eq!(a, b);
        }
    }
    // And saving is idempotent, byte for byte.
    let again = tempfile::tempdir().unwrap();
    saved.save(again.path()).unwrap();
    let twice = std::fs::read_to_string(again.path().join(SEQUENCE_FILE)).unwrap();
    assert!(once == twice, "{twice}");
    for i in 0..seq.frame_count() {
        let f = sequence::frame_file_name(i);
        assert_eq!(
            std::fs::read(src.join(&f)).unwrap(),
            std::fs::read(dir.path().join(&f)).unwrap(),
            "{f}"
        );
    }
}

/// Edits the written robot sequence's text (`from` must occur), loads it
/// and returns the error.
fn load_edited(from: &str, to: &str) -> (PathBuf, SequenceError) {
    let (dir, _) = written();
    let path = dir.path().join(SEQUENCE_FILE);
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.contains(from), "{from:?} not in {text}");
    std::fs::write(&path, text.replacen(from, to, 1)).unwrap();
    let e = Sequence::load(dir.path()).unwrap_err();
    // Keep the directory alive until the error is built.
    let p = dir.path().to_path_buf();
    drop(dir);
    (p, e)
}

/// The first line of initial_joints as written (first value onwards).
fn first_initial_value() -> String {
    let (dir, loaded) = written();
    let text = std::fs::read_to_string(dir.path().join(SEQUENCE_FILE)).unwrap();
    let v = loaded.robots()[0].initial_joints()[0];
    let needle = format!("initial_joints: [{v:?}");
    assert!(text.contains(&needle), "{needle} not in {text}");
    needle
}

#[test]
fn bad_robot_fields_name_the_file_and_the_field() {
    let first = first_initial_value();
    let cases: Vec<(&str, String, &str)> = vec![
        (
            "description: \"two_arm.ron\"",
            "description: \"missing.ron\"".into(),
            "robots[0].description: ",
        ),
        (
            "description: \"two_arm.ron\"",
            "description: \"\"".into(),
            "robots[0].description: must name",
        ),
        (
            first.as_str(),
            "initial_joints: [NaN".into(),
            "robots[0].initial_joints[0]: joint \"left_j1\" must be finite",
        ),
        (
            first.as_str(),
            "initial_joints: [3.0".into(),
            "robots[0].initial_joints[0]: joint \"left_j1\" value 3 is outside its limits [-2.6, 2.6]",
        ),
        (
            first.as_str(),
            "initial_joints: [0.0, 0.0".into(),
            "robots[0].initial_joints: has 31 values but robot \"two_arm\" (two_arm.ron) has 30 joint coordinates",
        ),
        (
            "name: \"two_arm\"",
            "name: \"\"".into(),
            "robots[0].name: must not be empty",
        ),
    ];
    for (from, to, want) in &cases {
        let (dir, e) = load_edited(from, to);
        let msg = e.to_string();
        let file = dir.join(SEQUENCE_FILE).display().to_string();
        assert!(msg.starts_with(&file), "{msg}");
        assert!(msg.contains(want), "{to}: {msg}");
        assert!(!msg.contains('\n'), "{msg}");
    }
    // A missing description keeps the I/O error and names both files.
    let (dir, e) = load_edited(
        "description: \"two_arm.ron\"",
        "description: \"missing.ron\"",
    );
    match &e {
        SequenceError::Robot { field, source, .. } => {
            assert_eq!(field, "robots[0].description");
            assert!(matches!(**source, RobotError::Io { .. }), "{source:?}");
        }
        other => panic!("{other:?}"),
    }
    assert!(
        e.to_string()
            .contains(&dir.join("missing.ron").display().to_string())
    );
}

#[test]
fn bad_ground_truth_joints_name_the_frame() {
    let (dir, loaded) = written();
    let path = dir.path().join(SEQUENCE_FILE);
    let text = std::fs::read_to_string(&path).unwrap();
    let gt = loaded.ground_truth_joints().unwrap();
    let row1 = format!("{:?}", gt[1][0]);
    // ron writes floats like Rust's Debug does.
    assert!(text.contains(&row1[..20]), "{row1} vs {text}");
    let cases = [
        // A value too many in frame 1.
        (
            row1.clone(),
            format!("[0.0, {}", &row1[1..]),
            "ground_truth_joints[1][0]: has 31 values",
        ),
        // NaN in frame 1.
        (
            row1.clone(),
            format!("[NaN, {}", &row1[row1.find(", ").unwrap() + 2..]),
            "ground_truth_joints[1][0][0]: joint \"left_j1\" must be finite",
        ),
        // A missing robot in frame 1.
        (
            format!("[{row1}]"),
            "[]".to_string(),
            "ground_truth_joints[1]: has 0 joint vectors but there are 1 robots",
        ),
        // A missing frame.
        (
            format!("[{row1}],"),
            String::new(),
            "ground_truth_joints: has 2 rows but there are 3 frames",
        ),
    ];
    for (from, to, want) in cases {
        assert!(text.contains(&from), "{from}");
        std::fs::write(&path, text.replacen(&from, &to, 1)).unwrap();
        let msg = Sequence::load(dir.path()).unwrap_err().to_string();
        assert!(msg.starts_with(&path.display().to_string()), "{msg}");
        assert!(msg.contains(want), "{msg}");
    }
}

#[test]
fn invalid_descriptions_are_errors_of_the_sequence() {
    let (dir, _) = written();
    let desc = dir.path().join("two_arm.ron");
    let text = std::fs::read_to_string(&desc).unwrap();
    let cases = [
        // Inverted limits.
        (
            "lower: -2.6, upper: 2.6",
            "lower: 2.6, upper: -2.6",
            "kind.lower",
        ),
        // An unknown parent.
        (
            "parent: \"left_base\", child: \"left_link1\"",
            "parent: \"nowhere\", child: \"left_link1\"",
            "unknown link \"nowhere\"",
        ),
        // Not RON.
        ("(\n    name: \"two_arm\"", "(oops", ""),
    ];
    for (from, to, want) in cases {
        assert!(text.contains(from), "{from}");
        std::fs::write(&desc, text.replacen(from, to, 1)).unwrap();
        let e = Sequence::load(dir.path()).unwrap_err();
        let msg = e.to_string();
        assert!(matches!(e, SequenceError::Robot { .. }), "{e:?}");
        assert!(msg.contains("robots[0].description: "), "{msg}");
        assert!(msg.contains(&desc.display().to_string()), "{msg}");
        assert!(msg.contains(want), "{msg}");
    }
    // A URDF with unsupported geometry.
    let urdf = r#"<robot name="r"><link name="a"><visual><geometry><cylinder radius="0.1" length="0.2"/></geometry></visual></link></robot>"#;
    std::fs::write(dir.path().join("r.urdf"), urdf).unwrap();
    std::fs::write(&desc, &text).unwrap();
    let path = dir.path().join(SEQUENCE_FILE);
    let seq = std::fs::read_to_string(&path).unwrap();
    std::fs::write(&path, seq.replacen("\"two_arm.ron\"", "\"r.urdf\"", 1)).unwrap();
    let msg = Sequence::load(dir.path()).unwrap_err().to_string();
    assert!(msg.contains("cylinder geometry is not supported"), "{msg}");
    assert!(msg.contains("r.urdf"), "{msg}");
}

#[test]
fn in_memory_robot_sequences_are_validated() {
    let mut meta = robot_meta();
    let mut q = meta.robots[0].initial_joints().to_vec();
    q[3] = 10.0;
    let r = meta.robots.remove(0).with_initial_joints(q);
    meta.robots.push(r);
    let e = Sequence::in_memory(meta.clone(), &depths(&meta)).unwrap_err();
    assert!(
        e.to_string()
            .starts_with("<memory>: robots[0].initial_joints[3]: joint \"left_j4\" value 10"),
        "{e}"
    );
    // No objects and no robots.
    let mut meta = robot_meta();
    meta.robots.clear();
    meta.ground_truth_joints = None;
    let e = Sequence::in_memory(meta.clone(), &depths(&meta)).unwrap_err();
    assert!(
        e.to_string()
            .contains("objects: must list at least one object"),
        "{e}"
    );
    // A description path that would escape the sequence directory.
    let mut meta = robot_meta();
    let r = meta.robots.remove(0);
    let text = r.description_text().to_string();
    meta.robots.push(
        SequenceRobot::from_text(
            "two_arm",
            "../x.ron",
            text,
            "x",
            None,
            r.initial_joints().to_vec(),
        )
        .unwrap(),
    );
    let seq = Sequence::in_memory(meta.clone(), &depths(&meta)).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let e = seq.save(dir.path()).unwrap_err().to_string();
    assert!(
        e.contains("robots[0].description: \"../x.ron\" must be a relative path"),
        "{e}"
    );
    assert!(!dir.path().join(SEQUENCE_FILE).exists());
}
