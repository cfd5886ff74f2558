//! `cpf-tracker track` on a robot sequence: the outputs (joints, every
//! link's pose, joint and end-effector metrics, summary with the joint
//! columns, overlays), determinism, and bad input failing cleanly.
//!
//! The sequence is the two-arm robot (`assets/robots/two_arm.ron`) moving
//! smoothly ([`tracker::synthetic`]), ideal depth, 8 frames. Accuracy bound:
//! 8 frames from the true initial joints, palm centres within 15 mm (half
//! an 80×60 pixel at the arms' 2 m) — a lost arm is centimetres off.

use std::path::{Path, PathBuf};

use depth_render::Shape;
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use sequence::{ObjectDef, Sequence, SequenceMeta, SequenceRobot};
use tracker::articulated::Articulated;
use tracker::process::JointProcessConfig;
use tracker::synthetic::{joint_motion, render_depth_with};

mod common;

use common::{assert_fails_cleanly, read, track};

const FRAMES: usize = 8;

/// Writes the robot sequence into `tmp/seq`.
fn robot_sequence(tmp: &tempfile::TempDir) -> PathBuf {
    sequence_with_boxes(tmp, &[])
}

/// Two boxes in front of the robot (at 1.3 and 1.5 m, the arms at 1.7–2.1 m),
/// drifting sideways at 0.15 m/s and turning.
fn two_boxes(frames: usize) -> Vec<Vec<Isometry3<f64>>> {
    (0..frames)
        .map(|f| {
            let t = f as f64 / 30.0;
            vec![
                Isometry3::from_parts(
                    Translation3::new(-0.1 + 0.15 * t, 0.05, 1.3),
                    UnitQuaternion::from_euler_angles(0.3, 0.2 + 0.5 * t, 0.1),
                ),
                Isometry3::from_parts(
                    Translation3::new(0.3, -0.1 - 0.15 * t, 1.5),
                    UnitQuaternion::from_euler_angles(-0.2, 0.4, 0.6 * t),
                ),
            ]
        })
        .collect()
}

/// Writes the robot sequence into `tmp/seq`, with the free boxes `shapes`
/// moving as [`two_boxes`] (the first `shapes.len()` of them).
fn sequence_with_boxes(tmp: &tempfile::TempDir, shapes: &[Shape]) -> PathBuf {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/robots/two_arm.ron");
    let robot = SequenceRobot::from_file("two_arm", &path, None, Vec::new()).unwrap();
    let q0 = robot.tree().initial_q().to_vec();
    let robot = robot.with_initial_joints(q0.clone());
    let kin = Articulated::new(vec![robot.tree().clone()], JointProcessConfig::default()).unwrap();
    let gt = joint_motion(&kin, &q0, FRAMES, 30.0, 0.3, 3);
    let poses: Vec<Vec<Isometry3<f64>>> = two_boxes(FRAMES)
        .into_iter()
        .map(|p| p[..shapes.len()].to_vec())
        .collect();
    let cam = depth_render::Camera::KINECT_V1;
    let depths: Vec<Vec<f32>> = gt
        .iter()
        .zip(&poses)
        .map(|(q, p)| {
            let boxes: Vec<_> = shapes.iter().copied().zip(p.iter().copied()).collect();
            render_depth_with(&kin, q, &boxes, &cam).unwrap()
        })
        .collect();
    let meta = SequenceMeta {
        camera: cam,
        depth_scale: 0.001,
        objects: shapes
            .iter()
            .enumerate()
            .map(|(i, &shape)| ObjectDef {
                name: format!("box{i}"),
                shape,
            })
            .collect(),
        times: (0..FRAMES).map(|i| i as f64 / 30.0).collect(),
        initial_poses: poses[0].clone(),
        ground_truth: (!shapes.is_empty()).then(|| poses.clone()),
        robots: vec![robot],
        ground_truth_joints: Some(gt.into_iter().map(|q| vec![q]).collect()),
    };
    let dir = tmp.path().join("seq");
    Sequence::in_memory(meta, &depths)
        .unwrap()
        .save(&dir)
        .unwrap();
    dir
}

#[test]
fn track_writes_joints_link_poses_metrics_summary_and_overlays() {
    let tmp = tempfile::tempdir().unwrap();
    let seq = robot_sequence(&tmp);
    let out = tmp.path().join("out");
    let o = track(&seq, &out, &["--evals", "600", "--overlay", "--seed", "2"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let joints = read(&out.join("joints.csv"));
    let lines: Vec<&str> = joints.lines().collect();
    assert_eq!(lines[0], "frame,time,robot,joint,value");
    assert_eq!(lines.len(), 1 + FRAMES * 30);
    assert!(lines[1].starts_with("0,0,two_arm,left_j1,"), "{}", lines[1]);

    let poses = read(&out.join("poses.csv"));
    let two_arm = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/robots/two_arm.ron");
    let links = SequenceRobot::from_file("two_arm", &two_arm, None, Vec::new())
        .unwrap()
        .tree()
        .links()
        .len();
    let pl: Vec<&str> = poses.lines().collect();
    // The box schema; lost-track detection is for boxes, so a link's
    // confidence and lost flag are empty.
    assert_eq!(
        pl[0],
        "frame,time,object,tx,ty,tz,qx,qy,qz,qw,confidence,lost"
    );
    assert!(pl[1].ends_with(",,"), "{}", pl[1]);
    assert_eq!(pl.len(), 1 + FRAMES * links);
    assert!(pl[1].starts_with("0,0,two_arm/world,"), "{}", pl[1]);

    let metrics = read(&out.join("metrics.csv"));
    let ml: Vec<&str> = metrics.lines().collect();
    assert_eq!(ml[0], "joint,rmse_deg,ee_rmse_mm");
    assert_eq!(ml.len(), 1 + 30 + 2 + 1);
    assert!(ml[1].starts_with("two_arm/left_j1,"));
    assert!(
        ml[31].starts_with("two_arm/left_palm_centre,,"),
        "{}",
        ml[31]
    );
    let all: Vec<&str> = ml[33].split(',').collect();
    assert_eq!(all[0], "all");
    let ee: f64 = all[2].parse().unwrap();
    assert!(ee < 15.0, "{ee} mm");

    let summary = read(&out.join("summary.csv"));
    let s: Vec<&str> = summary.lines().collect();
    assert_eq!(
        s[0],
        "filter,blocks,evals,particles,frames,trans_rmse_mm,rot_rmse_deg,visible_trans_rmse_mm,visible_rot_rmse_deg,lost_share,ms_per_frame,joint_rmse_deg,ee_rmse_mm"
    );
    let f: Vec<&str> = s[1].split(',').collect();
    assert_eq!(
        &f[..10],
        &["cpf", "coordinate", "600", "20", "8", "", "", "", "", ""]
    );
    assert!(f[11].parse::<f64>().unwrap() >= 0.0);
    assert_eq!(f[12], all[2]);

    for i in 0..FRAMES {
        assert!(out.join("overlay").join(format!("{i:06}.png")).exists());
    }

    // Same seed, same joints; limb blocks run.
    let out2 = tmp.path().join("out2");
    let o = track(&seq, &out2, &["--evals", "600", "--seed", "2"]);
    assert!(o.status.success());
    assert_eq!(read(&out2.join("joints.csv")), joints);
    let out3 = tmp.path().join("out3");
    let o = track(&seq, &out3, &["--evals", "600", "--blocks", "limb"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        read(&out3.join("summary.csv"))
            .lines()
            .nth(1)
            .unwrap()
            .starts_with("cpf,limb,600,150,")
    );
}

/// Boxes in front of the robot: one model tracks both; `poses.csv` lists
/// each frame's boxes, then the links; `box_metrics.csv` scores the boxes
/// as `metrics.csv` does for box sequences, and the summary has both the
/// box and the joint columns. Bounds: boxes on ideal depth as in
/// `crates/tracker/tests/tracking_accuracy.rs` (8 mm), palms as above (15 mm).
#[test]
fn boxes_in_front_of_a_robot_are_tracked_with_it() {
    let tmp = tempfile::tempdir().unwrap();
    let shapes = [
        Shape::Box {
            size: [0.12, 0.16, 0.08],
        },
        Shape::Box {
            size: [0.18, 0.10, 0.12],
        },
    ];
    let seq = sequence_with_boxes(&tmp, &shapes);
    let out = tmp.path().join("out");
    let o = track(&seq, &out, &["--evals", "1000", "--overlay", "--seed", "2"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(
        said.contains("(30 joint coordinates) and 2 boxes"),
        "{said}"
    );

    let poses = read(&out.join("poses.csv"));
    let pl: Vec<&str> = poses.lines().collect();
    assert!(pl[1].starts_with("0,0,box0,"), "{}", pl[1]);
    assert!(pl[2].starts_with("0,0,box1,"), "{}", pl[2]);
    assert!(pl[3].starts_with("0,0,two_arm/world,"), "{}", pl[3]);
    // Box rows carry lost-box detection (confident, not lost); link rows
    // leave it empty.
    let conf: f64 = pl[1].split(',').nth(10).unwrap().parse().unwrap();
    assert!(conf > 0.5 && pl[1].ends_with(",0"), "{}", pl[1]);
    assert!(pl[3].ends_with(",,"), "{}", pl[3]);
    let per_frame = (pl.len() - 1) / FRAMES;
    assert_eq!(pl.len(), 1 + FRAMES * per_frame);
    assert!(pl[1 + per_frame].starts_with("1,"), "{}", pl[1 + per_frame]);

    let bm = read(&out.join("box_metrics.csv"));
    let bl: Vec<&str> = bm.lines().collect();
    assert_eq!(
        bl[0],
        "object,trans_rmse_mm,rot_rmse_deg,visible_trans_rmse_mm,visible_rot_rmse_deg,visible_frames,lost_share"
    );
    assert_eq!(bl.len(), 1 + 2 + 1);
    assert!(bl[1].starts_with("box0,") && bl[3].starts_with("all,"));
    let summary = read(&out.join("summary.csv"));
    eprintln!("{summary}{bm}");
    let f: Vec<&str> = summary.lines().nth(1).unwrap().split(',').collect();
    assert_eq!(&f[..5], &["cpf", "coordinate", "1000", "23", "8"]);
    let trans: f64 = f[5].parse().unwrap();
    let all: Vec<&str> = bl[3].split(',').collect();
    assert_eq!(f[5], all[1]);
    let ee: f64 = f[12].parse().unwrap();
    assert!(f[11].parse::<f64>().is_ok());
    let rot: f64 = f[6].parse().unwrap();
    assert!(
        trans < 8.0 && rot < 4.0 && ee < 15.0,
        "boxes {trans} mm {rot}°, palms {ee} mm"
    );
    assert!(read(&out.join("metrics.csv")).starts_with("joint,rmse_deg,ee_rmse_mm\n"));
    assert!(out.join("overlay").join("000007.png").exists());

    // Limb blocks: one per box and one per limb; recovery is for boxes only.
    let o = track(
        &seq,
        &tmp.path().join("limb"),
        &["--evals", "600", "--blocks", "limb", "-q"],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = read(&tmp.path().join("limb").join("summary.csv"));
    assert!(
        s.lines().nth(1).unwrap().starts_with("cpf,limb,600,100,"),
        "{s}"
    );
    let bad = tmp.path().join("bad");
    let o = track(&seq, &bad, &["--recover", "on"]);
    assert_fails_cleanly(&o, &["--recover", "robots"], &bad);
}

#[test]
fn bad_robot_input_fails_cleanly() {
    let tmp = tempfile::tempdir().unwrap();
    let seq = robot_sequence(&tmp);
    let out = tmp.path().join("out");
    let o = track(&seq, &out, &["--blocks", "split"]);
    assert_fails_cleanly(&o, &["--blocks", "robots"], &out);
    let o = track(&seq, &out, &["--joint-sigma", "0"]);
    assert_fails_cleanly(&o, &["--joint-sigma", "> 0"], &out);
    // A wider process noise changes the track.
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    assert!(track(&seq, &a, &["--evals", "300", "-q"]).status.success());
    let o = track(&seq, &b, &["--evals", "300", "-q", "--joint-sigma", "0.4"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_ne!(read(&a.join("joints.csv")), read(&b.join("joints.csv")));
    // The joints' velocity process and the pixel model's flags change it too.
    for (k, flags) in [
        &["--joint-process", "velocity"][..],
        &["--pixel-sigma", "0.015", "--pixel-sigma-quad", "0"],
        &["--tail-weight", "0.05"],
        &["--fine", "auto"],
        &["--blocks", "coupled"],
    ]
    .iter()
    .enumerate()
    {
        let c = tmp.path().join(format!("c{k}"));
        let mut args = vec!["--evals", "300", "-q"];
        args.extend_from_slice(flags);
        let o = track(&seq, &c, &args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert_ne!(
            read(&a.join("joints.csv")),
            read(&c.join("joints.csv")),
            "{flags:?}"
        );
    }
    for (flags, says) in [
        (
            &["--joint-process", "ballistic"][..],
            &["--joint-process", "wiener or velocity"][..],
        ),
        (&["--pixel-sigma", "0"], &["--pixel-sigma", "> 0"]),
        (&["--pixel-sigma", "NaN"], &["--pixel-sigma", "> 0"]),
        (
            &["--pixel-sigma-quad", "-0.001"],
            &["--pixel-sigma-quad", "≥ 0"],
        ),
        (&["--tail-weight", "1"], &["--tail-weight", "(0, 1)"]),
        (
            &["--fine", "auto", "--fine-weight", "0"],
            &["--fine-weight", "> 0"],
        ),
        (
            &["--fine", "auto", "--fine-max-area", "NaN"],
            &["--fine-max-area", "> 0"],
        ),
        (&["--fine", "on"], &["--fine", "off or auto"]),
    ] {
        let o = track(&seq, &out, flags);
        assert_fails_cleanly(&o, says, &out);
    }

    // One initial joint value too few.
    let file = seq.join("sequence.ron");
    let text = std::fs::read_to_string(&file).unwrap();
    let start = text.find("initial_joints: [").unwrap() + "initial_joints: [".len();
    let comma = start + text[start..].find(',').unwrap();
    let bad = format!("{}{}", &text[..start], &text[comma + 1..]);
    std::fs::write(&file, bad).unwrap();
    let o = track(&seq, &out, &[]);
    assert_fails_cleanly(&o, &["sequence.ron", "robots[0].initial_joints"], &out);
}

/// The simulator's robot sequences are what `track` reads: simulate a few
/// frames with `simulate --robot`, track them, get every output.
#[test]
fn simulated_robot_sequences_are_tracked() {
    let tmp = tempfile::tempdir().unwrap();
    let seq = tmp.path().join("sim");
    let desc = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/robots/two_arm.ron");
    let o = common::bin()
        .args(["simulate", "--frames", "4", "--quiet", "--robot"])
        .arg(&desc)
        .arg("--out")
        .arg(&seq)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = tmp.path().join("out");
    let o = track(&seq, &out, &["--evals", "300", "-q"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(read(&out.join("joints.csv")).lines().count(), 1 + 4 * 30);
    let summary = read(&out.join("summary.csv"));
    let f: Vec<&str> = summary.lines().nth(1).unwrap().split(',').collect();
    assert!(
        f[11].parse::<f64>().is_ok() && f[12].parse::<f64>().is_ok(),
        "{summary}"
    );
    assert!(!out.join("box_metrics.csv").exists());

    // The coupled hands (mimic joints): 22 coordinates, the fingers' outer
    // joints and finger 2's spread following others.
    let coupled = tmp.path().join("coupled");
    let desc_c =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/robots/two_arm_coupled.ron");
    let o = common::bin()
        .args(["simulate", "--frames", "4", "--quiet", "--robot"])
        .arg(&desc_c)
        .arg("--out")
        .arg(&coupled)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out_c = tmp.path().join("out-coupled");
    let o = track(&coupled, &out_c, &["--evals", "300", "-q"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let joints = read(&out_c.join("joints.csv"));
    assert_eq!(joints.lines().count(), 1 + 4 * 22);
    assert!(!joints.contains("f1_outer") && joints.contains("f1_inner"));

    // With boxes in front of the robot (`simulate --robot … --boxes 2`).
    let mixed = tmp.path().join("mixed");
    let o = common::bin()
        .args([
            "simulate", "--frames", "4", "--quiet", "--boxes", "2", "--robot",
        ])
        .arg(&desc)
        .arg("--out")
        .arg(&mixed)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = tmp.path().join("out-mixed");
    let o = track(&mixed, &out, &["--evals", "300", "-q"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let bm = read(&out.join("box_metrics.csv"));
    let names: Vec<&str> = bm.lines().skip(1).map(|l| &l[..4]).collect();
    assert_eq!(names, ["box0", "box1", "all,"]);
    let summary = read(&out.join("summary.csv"));
    let f: Vec<&str> = summary.lines().nth(1).unwrap().split(',').collect();
    assert!(
        f[5..7]
            .iter()
            .chain(&f[11..13])
            .all(|v| v.parse::<f64>().is_ok()),
        "{summary}"
    );
}
