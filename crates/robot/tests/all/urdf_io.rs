//! URDF import, export and the import ∘ export round trip.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use robot::{JointKind, KinematicTree, Problem, RobotDescription, RobotError};

use crate::{Rng, assert_poses_eq, asset, two_arm};

#[test]
fn three_link_urdf_imports() {
    let desc = RobotDescription::load(&asset("three_link.urdf")).unwrap();
    assert_eq!(desc.name, "three_link");
    let names: Vec<&str> = desc.links.iter().map(|l| l.name.as_str()).collect();
    assert_eq!(names, ["base", "link1", "link2", "link3"]);
    assert_eq!(
        desc.links[3].boxes.len(),
        1,
        "link3's collision box is used"
    );
    assert_eq!(desc.links[3].boxes[0].size, [0.04, 0.04, 0.2]);
    assert_eq!(desc.links[1].boxes[0].offset.xyz, [0.0, 0.0, 0.1]);
    assert_eq!(
        desc.joints[1].kind,
        JointKind::Revolute {
            axis: [0.0, 1.0, 0.0],
            lower: -1.5,
            upper: 1.5
        }
    );
    let mut tree = KinematicTree::new(&desc).unwrap();
    assert_eq!(tree.dof(), 3);
    assert_eq!(tree.root_pose(), &Isometry3::identity());
    // Place it in front of the camera and check the elbow's position by hand:
    // yaw a about z, then pitches b, c about y; links 0.2 and 0.3 long.
    let root = Isometry3::translation(0.0, 0.0, 1.5);
    tree.set_root_pose(root);
    let (a, b, c) = (0.4, 0.3, -0.5);
    let poses = tree.link_poses(&[a, b, c]).unwrap();
    let rot = |axis, angle| {
        Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_axis_angle(&axis, angle),
        )
    };
    let l1 = root * Isometry3::translation(0.0, 0.0, 0.05) * rot(Vector3::z_axis(), a);
    let l2 = l1 * Isometry3::translation(0.0, 0.0, 0.2) * rot(Vector3::y_axis(), b);
    let l3 = l2 * Isometry3::translation(0.0, 0.0, 0.3) * rot(Vector3::y_axis(), c);
    assert_poses_eq(&poses, &[root, l1, l2, l3], 1e-12, "three_link");
    // Elbow height: 0.05 + 0.2 + 0.3 cos b above the base.
    let elbow_z = poses[3].translation.vector - root.translation.vector;
    assert!((elbow_z.z - (0.25 + 0.3 * b.cos())).abs() < 1e-12);
}

#[test]
fn export_then_import_round_trips() {
    let three = RobotDescription::load(&asset("three_link.urdf")).unwrap();
    let back = RobotDescription::from_urdf_str(&three.to_urdf(), "export").unwrap();
    assert_eq!(back, three);

    let (desc, tree) = two_arm();
    let urdf = desc.to_urdf();
    let mut back = RobotDescription::from_urdf_str(&urdf, "two_arm.urdf").unwrap();
    assert_eq!(back.links, desc.links);
    assert_eq!(back.joints.len(), desc.joints.len());
    for (a, b) in back.joints.iter().zip(&desc.joints) {
        assert_eq!(
            (&a.name, &a.parent, &a.child, a.origin, a.kind),
            (&b.name, &b.parent, &b.child, b.origin, b.kind)
        );
    }
    // URDF has no camera: the root pose comes back as the identity.
    assert_eq!(back.root_pose, robot::RpyPoseDef::IDENTITY);
    back.root_pose = desc.root_pose;
    let back_tree = KinematicTree::new(&back).unwrap();
    assert_eq!(back_tree.dof(), tree.dof());
    let mut rng = Rng::new(3);
    for _ in 0..10 {
        let q = rng.q(&tree);
        assert_poses_eq(
            &back_tree.link_poses(&q).unwrap(),
            &tree.link_poses(&q).unwrap(),
            1e-12,
            "two_arm",
        );
    }
}

#[test]
fn continuous_prismatic_and_free_joints_round_trip() {
    let text = r#"(
        name: "mixed & <odd> \"names\"",
        links: [(name: "world"), (name: "slider", boxes: [(size: (0.1, 0.1, 0.1), offset: (rpy: (0.1, 0.2, 0.3)))]),
                (name: "wheel"), (name: "floater")],
        joints: [
            (name: "slide", parent: "world", child: "slider", origin: (xyz: (1.0, 0.0, 0.0)),
             kind: Prismatic(axis: (0.0, 1.0, 0.0), lower: -0.5, upper: 0.5)),
            (name: "spin", parent: "slider", child: "wheel", kind: Continuous(axis: (0.0, 0.0, 1.0))),
            (name: "float", parent: "world", child: "floater", kind: Free),
        ],
    )"#;
    let desc = RobotDescription::from_ron_str(text, "mixed").unwrap();
    let back = RobotDescription::from_urdf_str(&desc.to_urdf(), "export").unwrap();
    assert_eq!(back, desc);
}

#[test]
fn urdf_continuous_and_unbounded_revolute_joints_are_unbounded() {
    let urdf = r#"<robot name="r" version="1.2">
        <link name="a"/><link name="b"/><link name="c"/>
        <joint name="wheel" type="continuous"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/></joint>
        <joint name="free_rev" type="revolute"><parent link="b"/><child link="c"/><axis xyz="1 0 0"/>
            <limit effort="1" velocity="1"/></joint>
    </robot>"#;
    let desc = RobotDescription::from_urdf_str(urdf, "r.urdf").unwrap();
    assert_eq!(
        desc.joints[0].kind,
        JointKind::Continuous {
            axis: [0.0, 0.0, 1.0]
        }
    );
    assert_eq!(
        desc.joints[1].kind,
        JointKind::Continuous {
            axis: [1.0, 0.0, 0.0]
        }
    );
    let tree = KinematicTree::new(&desc).unwrap();
    assert_eq!(tree.lower_limits(), &[f64::NEG_INFINITY; 2]);
    assert_eq!(tree.upper_limits(), &[f64::INFINITY; 2]);
}

fn urdf_with_geometry(geometry: &str) -> String {
    format!(
        r#"<robot name="r">
            <link name="base"><visual><geometry><box size="1 1 1"/></geometry></visual></link>
            <link name="forearm"><visual><geometry>{geometry}</geometry></visual></link>
            <joint name="j" type="fixed"><parent link="base"/><child link="forearm"/></joint>
        </robot>"#
    )
}

#[test]
fn non_box_geometry_is_a_clear_error() {
    for (geometry, name) in [
        (r#"<cylinder radius="0.05" length="0.3"/>"#, "cylinder"),
        (r#"<sphere radius="0.05"/>"#, "sphere"),
        (r#"<mesh filename="package://arm/forearm.stl"/>"#, "mesh"),
        (r#"<capsule radius="0.05" length="0.3"/>"#, "capsule"),
    ] {
        let err =
            RobotDescription::from_urdf_str(&urdf_with_geometry(geometry), "arm.urdf").unwrap_err();
        assert_eq!(err.field(), Some("link \"forearm\""), "{geometry}");
        assert_eq!(err.problem(), Some(&Problem::UnsupportedGeometry(name)));
        assert_eq!(
            err.to_string(),
            format!("arm.urdf: link \"forearm\": {name} geometry is not supported (only <box>)")
        );
    }
    // A visual box with a mesh collision is fine: visuals win.
    let ok = r#"<robot name="r"><link name="a"><visual><geometry><box size="1 1 1"/></geometry></visual>
        <collision><geometry><mesh filename="a.stl"/></geometry></collision></link></robot>"#;
    assert!(RobotDescription::from_urdf_str(ok, "ok").is_ok());
}

#[test]
fn planar_and_malformed_urdf_are_errors() {
    let planar = r#"<robot name="r"><link name="a"/><link name="b"/>
        <joint name="p" type="planar"><parent link="a"/><child link="b"/></joint></robot>"#;
    let err = RobotDescription::from_urdf_str(planar, "p.urdf").unwrap_err();
    assert_eq!(
        err.problem(),
        Some(&Problem::UnsupportedJointType("planar".into()))
    );

    let err = RobotDescription::from_urdf_str("<robot name=\"r\"><link", "bad.urdf").unwrap_err();
    assert!(
        matches!(err, RobotError::Urdf { ref origin, .. } if origin == "bad.urdf"),
        "{err}"
    );
    assert!(std::error::Error::source(&err).is_some());

    // URDF joints are validated like RON ones.
    let unknown = r#"<robot name="r"><link name="a"/>
        <joint name="j" type="fixed"><parent link="a"/><child link="ghost"/></joint></robot>"#;
    let err = RobotDescription::from_urdf_str(unknown, "u.urdf").unwrap_err();
    assert_eq!(err.field(), Some("joint \"j\".child"));
    assert_eq!(err.problem(), Some(&Problem::UnknownLink("ghost".into())));
}
