//! Mimic joints: the coordinate layout, forward kinematics against the same
//! robot with the follower's value set by hand, incremental updates through
//! followers, the moved link and box ranges, every validation error, URDF
//! and RON round trips, and the coupled two-arm asset.

// The moved ranges are compared with lists that often hold one range.
#![allow(clippy::single_range_in_vec_init)]

use nalgebra::Isometry3;
use robot::{
    BoxDef, Joint, JointGroup, JointKind, KinematicTree, Link, Mimic, Problem, RobotDescription,
    RobotError, RpyPoseDef, TreeMimic,
};

use crate::{Rng, assert_poses_eq, asset, two_arm};

fn link(name: &str, boxes: usize) -> Link {
    Link {
        name: name.into(),
        boxes: (0..boxes)
            .map(|b| BoxDef {
                size: [0.1, 0.1, 0.3],
                offset: RpyPoseDef::new([0.0, 0.01 * b as f64, 0.15], [0.0; 3]),
            })
            .collect(),
    }
}

fn joint(name: &str, parent: &str, child: &str, kind: JointKind) -> Joint {
    Joint {
        name: name.into(),
        parent: parent.into(),
        child: child.into(),
        origin: RpyPoseDef::new([0.05, 0.0, 0.3], [0.1, 0.0, 0.2]),
        kind,
        initial: vec![],
        mimic: None,
    }
}

fn revolute(name: &str, parent: &str, child: &str) -> Joint {
    joint(
        name,
        parent,
        child,
        JointKind::Revolute {
            axis: [0.0, 1.0, 0.0],
            lower: -1.0,
            upper: 1.0,
        },
    )
}

fn mimic(joint: &str, multiplier: f64, offset: f64) -> Option<Mimic> {
    Some(Mimic {
        joint: joint.into(),
        multiplier,
        offset,
    })
}

/// base → a (`ja`) → b (`jb`, prismatic); base → c (`jc`, fixed) → d (`jd`).
/// No mimic joints: `jb` and `jd` are set up to follow `ja` in the tests.
fn plain() -> RobotDescription {
    RobotDescription {
        name: "branches".into(),
        root_pose: RpyPoseDef::new([0.0, 0.0, 1.5], [0.3, 0.0, 0.0]),
        links: vec![
            link("base", 1),
            link("a", 1),
            link("b", 1),
            link("c", 2),
            link("d", 1),
        ],
        joints: vec![
            revolute("ja", "base", "a"),
            joint(
                "jb",
                "a",
                "b",
                JointKind::Prismatic {
                    axis: [0.0, 0.0, 1.0],
                    lower: 0.0,
                    upper: 0.2,
                },
            ),
            joint("jc", "base", "c", JointKind::Fixed),
            joint(
                "jd",
                "c",
                "d",
                JointKind::Continuous {
                    axis: [1.0, 0.0, 1.0],
                },
            ),
        ],
        groups: vec![],
        coupled: vec![],
        points: vec![],
    }
}

/// [`plain`] with `jb` = 0.1 · ja + 0.05 (inside ja's subtree) and
/// `jd` = −2 · ja + 0.3 (in a sibling subtree).
fn coupled() -> RobotDescription {
    let mut d = plain();
    d.joints[1].mimic = mimic("ja", 0.1, 0.05);
    d.joints[3].mimic = mimic("ja", -2.0, 0.3);
    d
}

#[test]
fn mimic_joints_have_no_coordinates() {
    let tree = KinematicTree::new(&coupled()).unwrap();
    assert_eq!(tree.dof(), 1);
    assert_eq!(coupled().dof(), 1);
    assert_eq!(plain().dof(), 3);
    assert_eq!(tree.coordinate_names(), ["ja"]);
    assert_eq!(tree.coordinate_joints(), [0]);
    assert_eq!(tree.lower_limits(), [-1.0]);
    assert_eq!(tree.upper_limits(), [1.0]);
    assert_eq!(tree.initial_q(), [0.0]);
    assert!(tree.joint_coordinates(1).is_empty());
    assert!(tree.joint_coordinates(3).is_empty());
    assert_eq!(
        (0..4).map(|j| tree.is_mimic(j)).collect::<Vec<_>>(),
        [false, true, false, true]
    );
    assert_eq!(
        tree.joints()[3].mimic,
        Some(TreeMimic {
            joint: 0,
            source_joint: 0,
            coordinate: 0,
            multiplier: -2.0,
            offset: 0.3
        })
    );
    assert_eq!(tree.joints()[0].followers, [1, 3]);
    assert!(tree.joints()[1].followers.is_empty());
    assert_eq!(tree.joint_value_names(), ["ja", "jb", "jd"]);
    assert_eq!(
        tree.joint_values(&[0.5]).unwrap(),
        [0.5, 0.1 * 0.5 + 0.05, 0.3 - 1.0]
    );
    assert!(tree.joint_values(&[0.5, 0.1]).is_err());
    // Without mimic joints, joint_values is q itself.
    let (_, arm) = two_arm();
    let q = Rng::new(5).q(&arm);
    assert_eq!(arm.joint_values(&q).unwrap(), q);
    assert_eq!(arm.joint_value_names(), arm.coordinate_names());
}

#[test]
fn fk_with_mimic_equals_fk_with_the_follower_set_by_hand() {
    let tree = KinematicTree::new(&coupled()).unwrap();
    let by_hand = KinematicTree::new(&plain()).unwrap();
    let mut rng = Rng::new(11);
    for _ in 0..20 {
        let a = rng.range(-1.0, 1.0);
        let full = [a, 0.1 * a + 0.05, -2.0 * a + 0.3];
        assert_eq!(tree.joint_values(&[a]).unwrap(), full);
        // The same arithmetic: equal to the last bit.
        assert_poses_eq(
            &tree.link_poses(&[a]).unwrap(),
            &by_hand.link_poses(&full).unwrap(),
            0.0,
            "mimic vs by hand",
        );
    }
    // The followers really move with ja (the comparison is not vacuous).
    let p0 = tree.link_poses(&[0.0]).unwrap();
    let p1 = tree.link_poses(&[0.5]).unwrap();
    let moved = |t: usize| crate::pose_diff(&p0[t], &p1[t]) > 1e-3;
    assert!(moved(4), "d follows ja");
    let b_in_a = |p: &[Isometry3<f64>]| p[1].inverse() * p[2];
    assert!(
        crate::pose_diff(&b_in_a(&p0), &b_in_a(&p1)) > 1e-3,
        "b slides"
    );
}

#[test]
fn mimic_chains_compose_multipliers_and_offsets() {
    // jd follows jb, which follows ja: jd = -2 (0.1 ja + 0.05) + 0.3.
    let mut d = coupled();
    d.joints[3].mimic = mimic("jb", -2.0, 0.3);
    let tree = KinematicTree::new(&d).unwrap();
    let m = tree.joints()[3].mimic.unwrap();
    assert_eq!((m.joint, m.source_joint, m.coordinate), (1, 0, 0));
    assert!((m.multiplier - -0.2).abs() < 1e-15);
    assert!((m.offset - 0.2).abs() < 1e-15);
    assert_eq!(tree.joints()[0].followers, [1, 3]);
    assert_eq!(tree.joints()[1].followers, [3]);
    assert_eq!(tree.joint_moved_links(1), [2..3, 4..5]);
    let by_hand = KinematicTree::new(&plain()).unwrap();
    for a in [-0.7, 0.0, 0.4] {
        let b = 0.1 * a + 0.05;
        let full = [a, b, -2.0 * b + 0.3];
        let got = tree.joint_values(&[a]).unwrap();
        assert!((got[2] - full[2]).abs() < 1e-15);
        assert_poses_eq(
            &tree.link_poses(&[a]).unwrap(),
            &by_hand.link_poses(&full).unwrap(),
            1e-14,
            "chain",
        );
    }
}

#[test]
fn moved_ranges_include_the_followers_subtrees() {
    // Links: base 0, a 1, b 2, c 3, d 4. Boxes: base 0, a 1, b 2, c 3..5, d 5.
    let tree = KinematicTree::new(&coupled()).unwrap();
    assert_eq!(tree.joint_subtree(0), [1, 2]);
    assert_eq!(tree.joint_subtree_boxes(0), 1..3);
    assert_eq!(tree.joint_moved_links(0), [1..3, 4..5]);
    assert_eq!(tree.joint_moved_boxes(0), [1..3, 5..6]);
    // Joints without followers: their own subtree.
    assert_eq!(tree.joint_moved_links(1), [2..3]);
    assert_eq!(tree.joint_moved_boxes(1), [2..3]);
    assert_eq!(tree.joint_moved_links(2), [3..5]);
    assert_eq!(tree.joint_moved_boxes(2), [3..6]);
    // Box ranges that touch are merged although the link ranges are not: c
    // without boxes.
    let mut d = coupled();
    d.links[3].boxes.clear();
    let tree = KinematicTree::new(&d).unwrap();
    assert_eq!(tree.joint_moved_links(0), [1..3, 4..5]);
    assert_eq!(tree.joint_moved_boxes(0), [1..4]);
    // A link without boxes moves no box range.
    let mut d = coupled();
    d.links[4].boxes.clear();
    let tree = KinematicTree::new(&d).unwrap();
    assert!(tree.joint_moved_boxes(3).is_empty());
    assert_eq!(tree.joint_moved_boxes(0), [1..3]);
    // Nested: a follower inside the subtree adds nothing.
    let mut d = plain();
    d.joints[1].mimic = mimic("ja", 1.0, 0.0);
    let tree = KinematicTree::new(&d).unwrap();
    assert_eq!(tree.joint_moved_links(0), [1..3]);
    // Adjacent subtrees merge: jc (base → c) follows ja, and c's subtree
    // 3..5 starts where a's 1..3 ends.
    let mut d = plain();
    d.joints[2] = revolute("jc", "base", "c");
    d.joints[2].mimic = mimic("ja", 1.0, 0.0);
    let tree = KinematicTree::new(&d).unwrap();
    assert_eq!(tree.joint_moved_links(0), [1..5]);
    assert_eq!(tree.joint_moved_boxes(0), [1..6]);
}

/// update_subtree after changing each coordinate equals full FK, bit for bit.
fn check_updates(tree: &KinematicTree, seed: u64, what: &str) {
    let mut rng = Rng::new(seed);
    for _ in 0..10 {
        let q0 = rng.q(tree);
        for c in 0..tree.dof() {
            let j = tree.coordinate_joints()[c];
            let mut q1 = q0.clone();
            q1[c] = rng.range(
                tree.lower_limits()[c].max(-3.0),
                tree.upper_limits()[c].min(3.0),
            );
            let mut poses = tree.link_poses(&q0).unwrap();
            tree.update_subtree(j, &q1, &mut poses).unwrap();
            let full = tree.link_poses(&q1).unwrap();
            assert_poses_eq(&poses, &full, 0.0, &format!("{what}: coordinate {c}"));
            // Links outside the moved ranges did not move.
            let before = tree.link_poses(&q0).unwrap();
            for t in 0..tree.links().len() {
                if !tree.joint_moved_links(j).iter().any(|r| r.contains(&t)) {
                    assert_eq!(before[t], full[t], "{what}: link {t} moved");
                }
            }
        }
    }
}

#[test]
fn update_subtree_through_followers_equals_full_fk() {
    let tree = KinematicTree::new(&coupled()).unwrap();
    check_updates(&tree, 1, "branches");
    // Updating ja's own subtree alone would leave d stale: the followers'
    // subtrees are needed.
    let (q0, q1) = ([0.1], [0.6]);
    let mut poses = tree.link_poses(&q0).unwrap();
    for t in tree.joint_subtree(0) {
        poses[*t] = tree.link_poses(&q1).unwrap()[*t];
    }
    assert_ne!(poses, tree.link_poses(&q1).unwrap());

    let (_, coupled) = two_arm_coupled();
    check_updates(&coupled, 2, "two_arm_coupled");
    let (_, arm) = two_arm();
    check_updates(&arm, 3, "two_arm");
}

#[test]
fn two_arm_coupled_moved_ranges() {
    let (_, tree) = two_arm_coupled();
    let j = |name: &str| tree.joint_index(name).unwrap();
    let l = |name: &str| tree.link_index(name).unwrap();
    // f2 spread follows f1 spread: sibling subtrees, adjacent in link order.
    let f1 = tree.links()[l("left_f1_knuckle")].subtree.clone();
    let f2 = tree.links()[l("left_f2_knuckle")].subtree.clone();
    assert_eq!(f1.end, f2.start);
    assert_eq!(
        tree.joint_moved_links(j("left_f1_spread")),
        [f1.start..f2.end]
    );
    let boxes = tree.links()[f1.start].boxes.start..tree.links()[f2.end - 1].boxes.end;
    assert_eq!(tree.joint_moved_boxes(j("left_f1_spread")), [boxes]);
    assert_eq!(
        tree.joints()[j("left_f1_spread")].followers,
        [j("left_f2_spread")]
    );
    // The outer joint is inside the inner joint's subtree.
    let inner = j("left_f1_inner");
    assert_eq!(tree.joints()[inner].followers, [j("left_f1_outer")]);
    let sub = tree.joint_subtree(inner);
    assert_eq!(
        tree.joint_moved_links(inner),
        [sub[0]..sub[sub.len() - 1] + 1]
    );
    assert_eq!(
        tree.joint_moved_boxes(inner),
        [tree.joint_subtree_boxes(inner)]
    );
    // Every joint's moved links contain its own subtree.
    for k in 0..tree.joints().len() {
        for t in tree.joint_subtree(k) {
            assert!(tree.joint_moved_links(k).iter().any(|r| r.contains(t)));
        }
    }
}

fn two_arm_coupled() -> (RobotDescription, KinematicTree) {
    let desc = RobotDescription::load(&asset("two_arm_coupled.ron")).expect("loads");
    let tree = KinematicTree::new(&desc).expect("builds");
    (desc, tree)
}

#[test]
fn two_arm_coupled_has_22_coordinates_and_two_arms_kinematics() {
    let (desc, tree) = two_arm_coupled();
    let (arm_desc, arm) = two_arm();
    assert_eq!(tree.dof(), 22);
    let groups: Vec<(&str, Vec<&str>)> = tree
        .groups()
        .iter()
        .map(|g| {
            (
                g.name.as_str(),
                g.coordinates
                    .iter()
                    .map(|&c| tree.coordinate_names()[c].as_str())
                    .collect(),
            )
        })
        .collect();
    assert_eq!(groups[0].1.len(), 7);
    assert_eq!(
        groups[1],
        (
            "left_hand",
            vec![
                "left_f1_spread",
                "left_f1_inner",
                "left_f2_inner",
                "left_f3_inner"
            ]
        )
    );
    assert_eq!(groups[3].1.len(), 4);
    let all: Vec<usize> = tree
        .groups()
        .iter()
        .flat_map(|g| g.coordinates.clone())
        .collect();
    assert_eq!(all, (0..22).collect::<Vec<_>>());
    // The same robot otherwise: links, points, joints up to mimic/initial.
    assert_eq!(desc.links, arm_desc.links);
    assert_eq!(desc.points, arm_desc.points);
    assert_eq!(desc.root_pose, arm_desc.root_pose);
    for (a, b) in desc.joints.iter().zip(&arm_desc.joints) {
        assert_eq!(
            (&a.name, &a.parent, &a.child, a.origin, a.kind),
            (&b.name, &b.parent, &b.child, b.origin, b.kind)
        );
        match &a.mimic {
            None => assert_eq!(a.initial, b.initial, "{}", a.name),
            Some(m) => {
                let want = if a.name.ends_with("_f2_spread") {
                    (a.name.replace("f2", "f1"), 1.0)
                } else {
                    (a.name.replace("outer", "inner"), 0.344)
                };
                assert_eq!(
                    (m.joint.clone(), m.multiplier, m.offset),
                    (want.0, want.1, 0.0)
                );
            }
        }
    }
    assert_eq!(desc.joints.iter().filter(|j| j.mimic.is_some()).count(), 8);
    assert_eq!(arm.joint_value_names(), tree.joint_value_names());
    // FK at its initial q equals two_arm's FK at the 30 joint values.
    let full = tree.joint_values(tree.initial_q()).unwrap();
    assert_eq!(full.len(), 30);
    let outer = arm.joint_index("left_f1_outer").unwrap();
    assert_eq!(full[arm.joint_coordinates(outer).start], 0.344 * 0.7);
    assert_poses_eq(
        &tree.link_poses(tree.initial_q()).unwrap(),
        &arm.link_poses(&full).unwrap(),
        0.0,
        "two_arm_coupled at its initial q",
    );
    // And anywhere within its limits, with the followers within theirs.
    let mut rng = Rng::new(7);
    for _ in 0..10 {
        let q = rng.q(&tree);
        let full = tree.joint_values(&q).unwrap();
        assert!(arm.within_limits(&full));
        assert_poses_eq(
            &tree.link_poses(&q).unwrap(),
            &arm.link_poses(&full).unwrap(),
            0.0,
            "two_arm_coupled",
        );
    }
}

#[test]
fn coupled_fingers_1_and_2_move_symmetrically_about_the_palm() {
    let (_, tree) = two_arm_coupled();
    let mut rng = Rng::new(9);
    for side in ["left", "right"] {
        let c = |name: &str| {
            tree.joint_coordinates(tree.joint_index(&format!("{side}_{name}")).unwrap())
                .start
        };
        for _ in 0..5 {
            let mut q = rng.q(&tree);
            // Finger 2's inner joint is independent: curl it like finger 1's.
            q[c("f2_inner")] = q[c("f1_inner")];
            let poses = tree.link_poses(&q).unwrap();
            let palm = poses[tree.link_index(&format!("{side}_palm")).unwrap()];
            let in_palm = |link: &str| {
                let t = tree.link_index(&format!("{side}_{link}")).unwrap();
                (palm.inverse() * poses[t]).translation.vector
            };
            let tip = |f: &str| {
                let k = tree.point_index(&format!("{side}_{f}_tip")).unwrap();
                palm.inverse() * tree.point_position(k, &poses).unwrap()
            };
            let (t1, t2) = (tip("f1"), tip("f2"));
            assert!((t1.x + t2.x).abs() < 1e-12, "{t1} vs {t2}");
            assert!((t1.y - t2.y).abs() < 1e-12 && (t1.z - t2.z).abs() < 1e-12);
            for link in ["knuckle", "inner", "outer"] {
                let (a, b) = (
                    in_palm(&format!("f1_{link}")),
                    in_palm(&format!("f2_{link}")),
                );
                assert!(
                    (a.x + b.x).abs() < 1e-12 && (a.y - b.y).abs() < 1e-12,
                    "{link}"
                );
                assert!((a.z - b.z).abs() < 1e-12, "{link}");
            }
        }
    }
}

#[test]
fn mimic_round_trips_through_ron_and_urdf() {
    // RON: the explicit Some(..) written by to_ron_string reads back, as does
    // the implicit form the asset uses.
    let (desc, tree) = two_arm_coupled();
    let ron = desc.to_ron_string().unwrap();
    assert_eq!(RobotDescription::from_ron_str(&ron, "again").unwrap(), desc);
    let explicit = r#"(name: "r", links: [(name: "a"), (name: "b"), (name: "c")], joints: [
        (name: "j1", parent: "a", child: "b", kind: Continuous(axis: (0, 0, 1))),
        (name: "j2", parent: "b", child: "c", kind: Continuous(axis: (0, 0, 1)), mimic: Some((joint: "j1"))),
    ])"#;
    let d = RobotDescription::from_ron_str(explicit, "r.ron").unwrap();
    assert_eq!(d.joints[1].mimic, Some(Mimic::new("j1")));
    let implicit = explicit.replace("Some((joint: \"j1\"))", "(joint: \"j1\", offset: 0.0)");
    assert_eq!(
        RobotDescription::from_ron_str(&implicit, "r.ron").unwrap(),
        d
    );
    let unknown = explicit.replace("Some((joint: \"j1\"))", "(joint: \"j1\", ratio: 2.0)");
    assert!(matches!(
        RobotDescription::from_ron_str(&unknown, "r.ron"),
        Err(RobotError::Ron { .. })
    ));

    // URDF: export and import give the same joints (mimic included), so the
    // same kinematics.
    let mut back = RobotDescription::from_urdf_str(&desc.to_urdf(), "coupled.urdf").unwrap();
    for (a, b) in back.joints.iter().zip(&desc.joints) {
        assert_eq!(
            (&a.name, &a.parent, &a.child, a.origin, a.kind, &a.mimic),
            (&b.name, &b.parent, &b.child, b.origin, b.kind, &b.mimic)
        );
    }
    back.root_pose = desc.root_pose;
    back.groups = desc.groups.clone();
    let back_tree = KinematicTree::new(&back).unwrap();
    assert_eq!(back_tree.dof(), 22);
    let q = Rng::new(4).q(&tree);
    assert_poses_eq(
        &back_tree.link_poses(&q).unwrap(),
        &tree.link_poses(&q).unwrap(),
        0.0,
        "two_arm_coupled via URDF",
    );
    // A description without groups, points or initial values comes back equal.
    let mut d = coupled();
    d.root_pose = RpyPoseDef::IDENTITY;
    d.joints[3].mimic = mimic("jb", -2.5, 0.125);
    let urdf = d.to_urdf();
    assert!(urdf.contains(r#"<mimic joint="jb" multiplier="-2.5" offset="0.125"/>"#));
    assert_eq!(RobotDescription::from_urdf_str(&urdf, "export").unwrap(), d);
}

#[test]
fn urdf_mimic_imports_with_defaults() {
    let urdf = |m: &str| {
        format!(
            r#"<robot name="r"><link name="a"/><link name="b"/><link name="c"/>
            <joint name="j1" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 1 0"/>
                <limit lower="0" upper="1" effort="1" velocity="1"/></joint>
            <joint name="j2" type="revolute"><parent link="b"/><child link="c"/><axis xyz="0 1 0"/>
                <origin xyz="0 0 0.3"/><limit lower="0" upper="1" effort="1" velocity="1"/>{m}</joint>
            </robot>"#
        )
    };
    let d = RobotDescription::from_urdf_str(&urdf(r#"<mimic joint="j1"/>"#), "m.urdf").unwrap();
    assert_eq!(d.joints[1].mimic, Some(Mimic::new("j1")));
    let d = RobotDescription::from_urdf_str(
        &urdf(r#"<mimic joint="j1" multiplier="0.33" offset="0.1"/>"#),
        "m.urdf",
    )
    .unwrap();
    assert_eq!(d.joints[1].mimic, mimic("j1", 0.33, 0.1));
    let tree = KinematicTree::new(&d).unwrap();
    assert_eq!(tree.dof(), 1);
    let plain = RobotDescription::from_urdf_str(&urdf(""), "p.urdf").unwrap();
    let by_hand = KinematicTree::new(&plain).unwrap();
    for a in [0.0, 0.3, 0.9] {
        assert_poses_eq(
            &tree.link_poses(&[a]).unwrap(),
            &by_hand.link_poses(&[a, 0.33 * a + 0.1]).unwrap(),
            0.0,
            "URDF mimic",
        );
    }
    // Validated like RON: an unknown joint names the URDF joint.
    let err =
        RobotDescription::from_urdf_str(&urdf(r#"<mimic joint="ghost"/>"#), "m.urdf").unwrap_err();
    assert_eq!(err.field(), Some("joint \"j2\".mimic.joint"));
    assert_eq!(err.problem(), Some(&Problem::UnknownJoint("ghost".into())));
    assert!(
        err.to_string()
            .starts_with("m.urdf: joint \"j2\".mimic.joint: ")
    );
}

type Mutation = fn(&mut RobotDescription);
type Expect = fn(&Problem) -> bool;

#[test]
fn each_bad_mimic_names_the_joint_and_problem() {
    let cases: Vec<(&str, Mutation, &str, Expect)> = vec![
        (
            "unknown joint",
            |d| d.joints[1].mimic = mimic("jz", 1.0, 0.0),
            "joint \"jb\".mimic.joint",
            |p| *p == Problem::UnknownJoint("jz".into()),
        ),
        (
            "cycle",
            |d| {
                d.joints[0].mimic = mimic("jd", 1.0, 0.0);
                d.joints[3].mimic = mimic("jb", 1.0, 0.0);
                d.joints[1].mimic = mimic("ja", 1.0, 0.0);
            },
            "joint \"ja\".mimic.joint",
            |p| matches!(p, Problem::MimicCycle(c) if c == &["ja", "jd", "jb"]),
        ),
        (
            "cycle behind a chain",
            |d| {
                d.joints[0].mimic = mimic("jb", 1.0, 0.0);
                d.joints[1].mimic = mimic("jd", 1.0, 0.0);
                d.joints[3].mimic = mimic("jb", 1.0, 0.0);
            },
            "joint \"jb\".mimic.joint",
            |p| matches!(p, Problem::MimicCycle(c) if c == &["jb", "jd"]),
        ),
        (
            "mimics itself",
            |d| d.joints[1].mimic = mimic("jb", 1.0, 0.0),
            "joint \"jb\".mimic.joint",
            |p| matches!(p, Problem::MimicCycle(c) if c == &["jb"]),
        ),
        (
            "fixed joint mimics",
            |d| d.joints[2].mimic = mimic("ja", 1.0, 0.0),
            "joint \"jc\".mimic",
            |p| {
                *p == Problem::MimicKind {
                    kind: "fixed",
                    dof: 0,
                }
            },
        ),
        (
            "free joint mimics",
            |d| {
                d.joints[3].kind = JointKind::Free;
                d.joints[3].mimic = mimic("ja", 1.0, 0.0);
            },
            "joint \"jd\".mimic",
            |p| {
                *p == Problem::MimicKind {
                    kind: "free",
                    dof: 6,
                }
            },
        ),
        (
            "mimics a fixed joint",
            |d| d.joints[3].mimic = mimic("jc", 1.0, 0.0),
            "joint \"jd\".mimic.joint",
            |p| {
                *p == Problem::MimickedKind {
                    joint: "jc".into(),
                    kind: "fixed",
                    dof: 0,
                }
            },
        ),
        (
            "mimics a free joint",
            |d| {
                d.joints[0].kind = JointKind::Free;
                d.joints[3].mimic = mimic("ja", 1.0, 0.0);
            },
            "joint \"jd\".mimic.joint",
            |p| {
                *p == Problem::MimickedKind {
                    joint: "ja".into(),
                    kind: "free",
                    dof: 6,
                }
            },
        ),
        (
            "NaN multiplier",
            |d| d.joints[3].mimic = mimic("ja", f64::NAN, 0.0),
            "joint \"jd\".mimic.multiplier",
            |p| matches!(p, Problem::NonFinite(v) if v.is_nan()),
        ),
        (
            "infinite offset",
            |d| d.joints[3].mimic = mimic("ja", 1.0, f64::INFINITY),
            "joint \"jd\".mimic.offset",
            |p| *p == Problem::NonFinite(f64::INFINITY),
        ),
        (
            "initial values on a mimic joint",
            |d| {
                d.joints[3].mimic = mimic("ja", 1.0, 0.0);
                d.joints[3].initial = vec![0.2];
            },
            "joint \"jd\".initial",
            |p| *p == Problem::MimicInitial("ja".into()),
        ),
        (
            "mimic joint in a group",
            |d| {
                d.joints[1].mimic = mimic("ja", 1.0, 0.0);
                d.joints[3].mimic = mimic("jb", 1.0, 0.0);
                d.groups.push(JointGroup {
                    name: "hand".into(),
                    joints: vec!["ja".into(), "jd".into()],
                });
            },
            "group \"hand\".joints[1]",
            |p| {
                *p == Problem::MimicInGroup {
                    joint: "jd".into(),
                    follows: "ja".into(),
                }
            },
        ),
    ];
    assert!(coupled().validate("chain.ron").is_ok());
    for (what, mutate, field, problem) in cases {
        let mut d = plain();
        mutate(&mut d);
        let err = d.validate("chain.ron").unwrap_err();
        let RobotError::Invalid {
            origin,
            field: got,
            problem: p,
        } = &err
        else {
            panic!("{what}: not an Invalid error: {err}");
        };
        assert_eq!(origin, "chain.ron", "{what}");
        assert_eq!(got, field, "{what}: {err}");
        assert!(problem(p), "{what}: unexpected problem {p:?}");
        assert!(
            err.to_string()
                .starts_with(&format!("chain.ron: {field}: ")),
            "{err}"
        );
        println!("{what}: {err}");
        let err = KinematicTree::new(&d).unwrap_err();
        assert!(
            err.to_string().starts_with("robot \"branches\": "),
            "{what}: {err}"
        );
    }
}
