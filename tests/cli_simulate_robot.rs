//! `cpf-tracker simulate --robot` end to end: the shipped two-arm robot
//! gives a loadable 640×480 sequence with the description copied and one
//! ground-truth joint vector per frame within the limits; with `--boxes N`
//! the sequence also holds N free boxes with their ground-truth poses; bad
//! robot files and flags exit 2 with one line naming the file or flag, and
//! leave nothing that looks finished.

mod common;

use std::path::{Path, PathBuf};
use std::process::Output;

use sequence::{SEQUENCE_FILE, Sequence};

fn two_arm() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/robots/two_arm.ron")
}

fn simulate(args: &[&str], robot: &Path, out: &Path) -> Output {
    common::bin()
        .arg("simulate")
        .arg("--robot")
        .arg(robot)
        .args(args)
        .arg("--out")
        .arg(out)
        .output()
        .expect("run cpf-tracker")
}

/// Exit code 2, one `error: ` line holding every needle, no panic, and no
/// `sequence.ron` under `out`.
fn assert_fails_cleanly(o: &Output, needles: &[&str], out: &Path) {
    common::assert_one_error_line(o, needles);
    assert!(
        !out.join(SEQUENCE_FILE).exists(),
        "nothing finished-looking"
    );
}

#[test]
fn simulate_robot_writes_a_loadable_sequence() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("seq");
    let o = simulate(&["--frames", "5", "--seed", "3"], &two_arm(), &out);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("wrote 5 frames of robot \"two_arm\" (30 joints, 640×480)"),
        "{err}"
    );
    assert!(err.contains("joint speed p50/p90/max"), "{err}");
    let seq = Sequence::load(&out).unwrap();
    assert_eq!(seq.frame_count(), 5);
    assert_eq!((seq.camera().width, seq.camera().height), (640, 480));
    assert!(seq.objects().is_empty());
    let robot = &seq.robots()[0];
    assert_eq!(robot.name(), "two_arm");
    assert_eq!(robot.dof(), 30);
    assert_eq!(
        std::fs::read(out.join("two_arm.ron")).unwrap(),
        std::fs::read(two_arm()).unwrap(),
        "the description is copied verbatim"
    );
    let gt = seq.ground_truth_joints().unwrap();
    assert_eq!(gt.len(), 5);
    assert_eq!(robot.initial_joints(), gt[0][0].as_slice());
    for row in gt {
        assert_eq!(row.len(), 1);
        assert!(robot.tree().within_limits(&row[0]));
    }
    assert!(gt[4][0] != gt[0][0], "the joints move");
    // Kinect-like depth: the robot and the wall, with holes.
    let d = seq.load_frame(2).unwrap();
    let valid = d.iter().filter(|z| z.is_finite()).count();
    assert!(
        valid > d.len() / 2 && valid < d.len(),
        "{valid} of {}",
        d.len()
    );
    assert!(out.join(scene_sim::STATS_FILE).is_file());

    // The same seed gives the same sequence file.
    let again = tmp.path().join("again");
    let o = simulate(
        &["--frames", "5", "--seed", "3", "--quiet"],
        &two_arm(),
        &again,
    );
    assert!(o.status.success());
    assert!(o.stderr.is_empty(), "--quiet");
    assert_eq!(
        std::fs::read(out.join(SEQUENCE_FILE)).unwrap(),
        std::fs::read(again.join(SEQUENCE_FILE)).unwrap()
    );
}

#[test]
fn bad_robot_files_and_flags_exit_2_with_one_line() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("seq");
    let text = std::fs::read_to_string(two_arm()).unwrap();
    let write = |name: &str, text: &str| {
        let p = tmp.path().join(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    let small = [
        "--frames",
        "2",
        "--width",
        "80",
        "--height",
        "60",
        "--no-kinect",
    ];
    let cases: Vec<(PathBuf, Vec<String>)> = vec![
        (tmp.path().join("missing.ron"), vec!["missing.ron".into()]),
        (
            write(
                "inverted.ron",
                &text.replacen("lower: -2.6, upper: 2.6", "lower: 2.6, upper: -2.6", 1),
            ),
            vec!["inverted.ron".into(), "joint \"left_j1\".kind.lower".into()],
        ),
        (
            write(
                "unknown_parent.ron",
                &text.replacen("parent: \"left_base\"", "parent: \"nowhere\"", 1),
            ),
            vec![
                "unknown_parent.ron".into(),
                "unknown link \"nowhere\"".into(),
            ],
        ),
        (
            write(
                "cycle.ron",
                &text.replacen(
                    "parent: \"world\", child: \"left_base\"",
                    "parent: \"left_link1\", child: \"left_base\"",
                    1,
                ),
            ),
            vec!["cycle.ron".into(), "cycle".into()],
        ),
        (
            write(
                "two_worlds.ron",
                &text.replacen("(name: \"left_base\", boxes", "(name: \"world\", boxes", 1),
            ),
            vec!["two_worlds.ron".into(), "duplicate name \"world\"".into()],
        ),
        (
            write(
                "outside.ron",
                &text.replacen("initial: [-0.45]", "initial: [-3.0]", 1),
            ),
            vec!["outside.ron".into(), "outside the limits".into()],
        ),
        (
            write(
                "cylinder.urdf",
                r#"<robot name="r"><link name="a"><visual><geometry><cylinder radius="0.1" length="0.2"/></geometry></visual></link></robot>"#,
            ),
            vec![
                "cylinder.urdf".into(),
                "cylinder geometry is not supported".into(),
            ],
        ),
    ];
    for (robot, needles) in &cases {
        let o = simulate(&small, robot, &out);
        let needles: Vec<&str> = needles.iter().map(String::as_str).collect();
        assert_fails_cleanly(&o, &needles, &out);
        assert!(!out.exists(), "nothing written for a bad robot");
    }
    let flags: [(&[&str], &str); 10] = [
        (&["--max-joint-speed", "0"], "--max-joint-speed"),
        (&["--max-finger-speed", "NaN"], "--max-finger-speed"),
        (&["--frames", "0"], "--frames"),
        (&["--boxes", "200"], "--boxes"),
        // Box flags apply to the free boxes, so they need some.
        (&["--max-speed", "0.2"], "--max-speed"),
        (&["--boxes", "0", "--min-visible", "0.3"], "--min-visible"),
        (
            &["--boxes", "2", "--max-angular-speed", "NaN"],
            "--max-angular-speed",
        ),
        // Box-sequence-only flags.
        (&["--boxes", "2", "--scenario", "crowded"], "--scenario"),
        (&["--table"], "--table"),
        (&["--init-error", "0.05,10"], "--init-error"),
    ];
    for (extra, needle) in flags {
        let o = simulate(extra, &two_arm(), &out);
        assert_fails_cleanly(&o, &[needle], &out);
    }
    // Robot-only flags need --robot.
    let o = common::bin()
        .args(["simulate", "--no-cross", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert_fails_cleanly(&o, &["--robot"], &out);
}

#[test]
fn simulate_robot_with_boxes_writes_boxes_and_robot() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("mixed");
    let o = simulate(&["--boxes", "3", "--frames", "4"], &two_arm(), &out);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("wrote 4 frames of robot \"two_arm\" (30 joints, 640×480) and 3 boxes"),
        "{err}"
    );
    assert!(err.contains("boxes: speed p50/p90/max"), "{err}");
    let seq = Sequence::load(&out).unwrap();
    let names: Vec<&str> = seq.objects().iter().map(|o| o.name.as_str()).collect();
    assert_eq!(names, ["box0", "box1", "box2"]);
    assert_eq!(seq.robots().len(), 1);
    assert_eq!(seq.robots()[0].name(), "two_arm");
    let gt = seq.ground_truth().unwrap();
    assert_eq!(gt.len(), 4);
    assert!(gt.iter().all(|row| row.len() == 3));
    assert_eq!(seq.initial_poses(), gt[0].as_slice());
    let joints = seq.ground_truth_joints().unwrap();
    assert_eq!(joints.len(), 4);
    let stats: scene_sim::robot_scene::RobotStats =
        ron::from_str(&std::fs::read_to_string(out.join(scene_sim::STATS_FILE)).unwrap()).unwrap();
    let b = stats.boxes.expect("box statistics");
    assert_eq!(b.per_box.len(), 3);
    // Every box centre is in the slab, in front of the robot.
    for row in gt {
        for p in row {
            let z = p.translation.z;
            assert!(b.depth_slab_m.0 <= z && z <= b.depth_slab_m.1, "{z}");
        }
    }
    assert!(b.depth_slab_m.1 < b.robot_nearest_m);

    // The robot moves as it does alone, and --boxes 0 is the robot alone.
    let alone = tmp.path().join("alone");
    let zero = tmp.path().join("zero");
    for (dir, extra) in [(&alone, &[][..]), (&zero, &["--boxes", "0"][..])] {
        let mut args = vec!["--frames", "4", "--quiet"];
        args.extend_from_slice(extra);
        let o = simulate(&args, &two_arm(), dir);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let a = Sequence::load(&alone).unwrap();
    assert_eq!(a.ground_truth_joints(), seq.ground_truth_joints());
    assert!(a.objects().is_empty() && a.ground_truth().is_none());
    for f in [SEQUENCE_FILE, scene_sim::STATS_FILE] {
        assert_eq!(
            std::fs::read(alone.join(f)).unwrap(),
            std::fs::read(zero.join(f)).unwrap(),
            "{f}"
        );
    }
}
