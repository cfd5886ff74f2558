//! Forward kinematics against hand-computed and DH-table poses, subtree
//! updates against full FK, and the buffer-length errors.

use std::f64::consts::FRAC_PI_2;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use robot::{KinematicTree, KinematicsError, RobotDescription};

use crate::{Rng, assert_poses_eq, pose_diff, two_arm};

const PLANAR: &str = r#"(
    name: "planar",
    root_pose: (xyz: (0.1, -0.2, 1.5), rpy: (0.3, 0.0, 0.0)),
    links: [
        (name: "base"),
        (name: "upper", boxes: [(size: (0.5, 0.05, 0.05), offset: (xyz: (0.25, 0.0, 0.0)))]),
        (name: "lower", boxes: [(size: (0.3, 0.05, 0.05), offset: (xyz: (0.15, 0.0, 0.0)))]),
    ],
    joints: [
        (name: "shoulder", parent: "base", child: "upper",
         kind: Revolute(axis: (0.0, 0.0, 1.0), lower: -3.0, upper: 3.0)),
        (name: "elbow", parent: "upper", child: "lower", origin: (xyz: (0.5, 0.0, 0.0)),
         kind: Revolute(axis: (0.0, 0.0, 2.0), lower: -3.0, upper: 3.0)),
    ],
    points: [(name: "tip", link: "lower", xyz: (0.3, 0.0, 0.0))],
)"#;

fn rz(a: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), a)
}

#[test]
fn planar_two_link_chain_matches_hand_computed_poses() {
    let desc = RobotDescription::from_ron_str(PLANAR, "planar").unwrap();
    let tree = KinematicTree::new(&desc).unwrap();
    assert_eq!(tree.dof(), 2);
    let root = Isometry3::from_parts(
        Translation3::new(0.1, -0.2, 1.5),
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.3),
    );
    for &(q1, q2) in &[(0.0, 0.0), (0.5, -0.25), (-1.2, 2.0), (3.0, -3.0)] {
        let poses = tree.link_poses(&[q1, q2]).unwrap();
        let (l1, l2) = (0.5, 0.3);
        let upper = root * Isometry3::from_parts(Translation3::identity(), rz(q1));
        let lower = root
            * Isometry3::from_parts(
                Translation3::new(l1 * q1.cos(), l1 * q1.sin(), 0.0),
                rz(q1 + q2),
            );
        assert_poses_eq(&poses, &[root, upper, lower], 1e-12, "planar");
        let tip_local = Point3::new(
            l1 * q1.cos() + l2 * (q1 + q2).cos(),
            l1 * q1.sin() + l2 * (q1 + q2).sin(),
            0.0,
        );
        let tip = tree.point_position(0, &poses).unwrap();
        assert!((tip - root * tip_local).norm() < 1e-12);
        // Box poses: link pose times the box offset.
        let mut boxes = vec![Isometry3::identity(); tree.boxes().len()];
        tree.box_poses(&poses, &mut boxes).unwrap();
        let centre = root
            * Point3::new(
                l1 * q1.cos() + 0.15 * (q1 + q2).cos(),
                l1 * q1.sin() + 0.15 * (q1 + q2).sin(),
                0.0,
            );
        assert!((boxes[1].translation.vector - centre.coords).norm() < 1e-12);
    }
}

#[test]
fn prismatic_continuous_and_free_joints_move_as_documented() {
    let text = r#"(
        name: "mixed",
        links: [(name: "world"), (name: "slider"), (name: "wheel"), (name: "floater")],
        joints: [
            (name: "slide", parent: "world", child: "slider", origin: (xyz: (1.0, 0.0, 0.0)),
             kind: Prismatic(axis: (0.0, 3.0, 0.0), lower: -0.5, upper: 0.5)),
            (name: "spin", parent: "slider", child: "wheel", kind: Continuous(axis: (0.0, 0.0, 1.0))),
            (name: "float", parent: "world", child: "floater", origin: (xyz: (0.0, 0.0, 2.0)), kind: Free,
             initial: [0.0, 0.0, 0.1, 0.0, 0.0, 0.0]),
        ],
    )"#;
    let tree = KinematicTree::new(&RobotDescription::from_ron_str(text, "mixed").unwrap()).unwrap();
    assert_eq!(tree.dof(), 8);
    assert_eq!(tree.joint_coordinates(2), 2..8);
    assert_eq!(tree.coordinate_joints(), &[0, 1, 2, 2, 2, 2, 2, 2]);
    assert_eq!(tree.coordinate_names()[2], "float.tx");
    assert_eq!(tree.coordinate_names()[7], "float.rz");
    assert_eq!(tree.initial_q(), &[0.0, 0.0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0]);
    assert_eq!(tree.lower_limits()[0], -0.5);
    assert_eq!(tree.lower_limits()[1], f64::NEG_INFINITY);
    assert!(tree.upper_limits()[2..].iter().all(|u| *u == f64::INFINITY));
    let r = Vector3::new(0.3, -0.2, 0.9);
    let q = [0.25, 7.0, 0.1, 0.2, 0.3, r.x, r.y, r.z];
    let poses = tree.link_poses(&q).unwrap();
    assert!((poses[1].translation.vector - Vector3::new(1.0, 0.25, 0.0)).norm() < 1e-12);
    assert!(
        pose_diff(
            &poses[2],
            &(poses[1] * Isometry3::from_parts(Translation3::identity(), rz(7.0)))
        ) < 1e-12
    );
    let floater = Isometry3::from_parts(
        Translation3::new(0.1, 0.2, 2.3),
        UnitQuaternion::from_scaled_axis(r),
    );
    assert!(pose_diff(&poses[3], &floater) < 1e-12);
    let mut clamped = q.to_vec();
    clamped[0] = 9.0;
    assert!(!tree.within_limits(&clamped));
    tree.clamp_to_limits(&mut clamped);
    assert_eq!(clamped[0], 0.5);
    assert!(tree.within_limits(&clamped));
}

/// Standard DH: Rz(θ) · Tz(d) · Tx(a) · Rx(α).
fn dh(theta: f64, d: f64, a: f64, alpha: f64) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::identity(), rz(theta))
        * Isometry3::translation(0.0, 0.0, d)
        * Isometry3::translation(a, 0.0, 0.0)
        * Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), alpha),
        )
}

/// The WAM-like arm's DH table (α, a, d, lower, upper), standard convention.
const WAM_DH: [(f64, f64, f64, f64, f64); 7] = [
    (-FRAC_PI_2, 0.0, 0.0, -2.6, 2.6),
    (FRAC_PI_2, 0.0, 0.0, -1.985, 1.985),
    (-FRAC_PI_2, 0.045, 0.55, -2.8, 2.8),
    (FRAC_PI_2, -0.045, 0.0, -0.9, std::f64::consts::PI),
    (-FRAC_PI_2, 0.0, 0.30, -4.8, 1.3),
    (FRAC_PI_2, 0.0, 0.0, -1.571, 1.571),
    (-FRAC_PI_2, 0.0, 0.0609, -2.95, 2.95),
];

#[test]
fn two_arm_wam_chain_matches_the_dh_table() {
    let (_, tree) = two_arm();
    let mut rng = Rng::new(7);
    for side in ["left", "right"] {
        // The limits are the table's.
        for (i, row) in WAM_DH.iter().enumerate() {
            let j = tree.joint_index(&format!("{side}_j{}", i + 1)).unwrap();
            let c = tree.joint_coordinates(j).start;
            assert!(
                (tree.lower_limits()[c] - row.3).abs() < 1e-9,
                "{side} j{} lower",
                i + 1
            );
            assert!(
                (tree.upper_limits()[c] - row.4).abs() < 1e-9,
                "{side} j{} upper",
                i + 1
            );
        }
        let base = tree.link_index(&format!("{side}_base")).unwrap();
        let palm = tree.link_index(&format!("{side}_palm")).unwrap();
        let flange = tree.point_index(&format!("{side}_flange")).unwrap();
        let palm_centre = tree.point_index(&format!("{side}_palm_centre")).unwrap();
        for trial in 0..8 {
            let mut q = match trial {
                0 => vec![0.0; tree.dof()],
                1 => tree.initial_q().to_vec(),
                _ => rng.q(&tree),
            };
            if trial == 2 {
                tree.lower_limits().clone_into(&mut q);
            }
            let poses = tree.link_poses(&q).unwrap();
            // Frame 0: the shoulder, 0.346 m above the base.
            let mut frame = poses[base] * Isometry3::translation(0.0, 0.0, 0.346);
            for (i, &(alpha, a, d, _, _)) in WAM_DH.iter().enumerate() {
                let j = tree.joint_index(&format!("{side}_j{}", i + 1)).unwrap();
                let theta = q[tree.joint_coordinates(j).start];
                // Link i+1 is frame i rotated by θ (before the row's constant part).
                let link = tree.link_index(&format!("{side}_link{}", i + 1)).unwrap();
                let expected = frame * Isometry3::from_parts(Translation3::identity(), rz(theta));
                let diff = pose_diff(&poses[link], &expected);
                assert!(diff < 1e-9, "{side} link{} trial {trial}: {diff}", i + 1);
                frame *= dh(theta, d, a, alpha);
            }
            // Frame 7's origin is the flange point; the palm is frame 7 · Rx(π/2) · Tz(0.045).
            let flange_at = tree.point_position(flange, &poses).unwrap();
            assert!((flange_at.coords - frame.translation.vector).norm() < 1e-9);
            let palm_expected = frame
                * Isometry3::from_parts(
                    Translation3::identity(),
                    UnitQuaternion::from_axis_angle(&Vector3::x_axis(), FRAC_PI_2),
                )
                * Isometry3::translation(0.0, 0.0, 0.045);
            let diff = pose_diff(&poses[palm], &palm_expected);
            assert!(diff < 1e-9, "{side} palm trial {trial}: {diff}");
            let centre = tree.point_position(palm_centre, &poses).unwrap();
            assert!((centre.coords - palm_expected.translation.vector).norm() < 1e-9);
        }
    }
}

#[test]
fn subtree_update_equals_full_forward_kinematics() {
    let (_, tree) = two_arm();
    let mut rng = Rng::new(11);
    let mut q = rng.q(&tree);
    let mut poses = tree.link_poses(&q).unwrap();
    let mut full = tree.pose_buffer();
    for round in 0..3 {
        for j in 0..tree.joints().len() {
            let fresh = rng.q(&tree);
            for c in tree.joint_coordinates(j) {
                q[c] = fresh[c];
            }
            let before = poses.clone();
            tree.update_subtree(j, &q, &mut poses).unwrap();
            tree.forward_kinematics(&q, &mut full).unwrap();
            assert_poses_eq(&poses, &full, 1e-12, &format!("round {round} joint {j}"));
            // Links outside the subtree are untouched.
            let sub = tree.joint_subtree(j);
            for (l, (a, b)) in before.iter().zip(&poses).enumerate() {
                if !sub.contains(&l) {
                    assert_eq!(a, b, "joint {j} touched link {l}");
                }
            }
        }
    }
}

#[test]
fn subtrees_and_layout_of_two_arm() {
    let (desc, tree) = two_arm();
    let names = |links: &[usize]| -> Vec<String> {
        links
            .iter()
            .map(|&l| tree.links()[l].name.clone())
            .collect()
    };
    // The file is written parent-first, depth-first: link numbering is file order.
    for (l, link) in desc.links.iter().enumerate() {
        assert_eq!(tree.links()[l].name, link.name);
    }
    let j = tree.joint_index("left_f1_inner").unwrap();
    assert_eq!(
        names(tree.joint_subtree(j)),
        ["left_f1_inner", "left_f1_outer"]
    );
    let j1 = tree.joint_index("left_j1").unwrap();
    let sub = names(tree.joint_subtree(j1));
    assert_eq!(sub.len(), 17);
    assert!(
        sub.iter()
            .all(|n| n.starts_with("left_") && n != "left_base")
    );
    // The boxes a joint moves are those of its subtree's links.
    let r = tree.joint_subtree_boxes(j1);
    let expected: usize = tree
        .joint_subtree(j1)
        .iter()
        .map(|&l| tree.links()[l].boxes.len())
        .sum();
    assert_eq!(r.len(), expected);
    assert!(
        r.clone()
            .all(|b| tree.joint_subtree(j1).contains(&tree.boxes()[b].link))
    );
    // Every parent precedes its child.
    for (l, link) in tree.links().iter().enumerate() {
        if let Some(p) = link.parent {
            assert!(p < l);
        }
    }
}

#[test]
fn wrong_lengths_are_errors() {
    let (_, tree) = two_arm();
    let mut poses = tree.pose_buffer();
    let q = vec![0.0; tree.dof() - 1];
    assert_eq!(
        tree.forward_kinematics(&q, &mut poses),
        Err(KinematicsError::JointCount {
            expected: 30,
            got: 29
        })
    );
    let q = vec![0.0; tree.dof()];
    let mut short = vec![Isometry3::identity(); 3];
    assert!(matches!(
        tree.forward_kinematics(&q, &mut short),
        Err(KinematicsError::PoseCount { got: 3, .. })
    ));
    assert!(matches!(
        tree.update_subtree(999, &q, &mut poses),
        Err(KinematicsError::Index { what: "joint", .. })
    ));
    let mut boxes = vec![Isometry3::identity(); 1];
    tree.forward_kinematics(&q, &mut poses).unwrap();
    assert!(matches!(
        tree.box_poses(&poses, &mut boxes),
        Err(KinematicsError::PoseCount { got: 1, .. })
    ));
    assert!(matches!(
        tree.point_position(99, &poses),
        Err(KinematicsError::Index { what: "point", .. })
    ));
}
