//! Every bad-input case gives its error variant and names its field.

use std::path::Path;

use robot::{
    BoxDef, Joint, JointGroup, JointKind, KinematicTree, Link, NamedPoint, Problem,
    RobotDescription, RobotError, RpyPoseDef,
};

use crate::asset;

fn link(name: &str) -> Link {
    Link {
        name: name.into(),
        boxes: vec![BoxDef {
            size: [0.1, 0.1, 0.3],
            offset: RpyPoseDef::new([0.0, 0.0, 0.15], [0.0; 3]),
        }],
    }
}

fn revolute(name: &str, parent: &str, child: &str) -> Joint {
    Joint {
        name: name.into(),
        parent: parent.into(),
        child: child.into(),
        origin: RpyPoseDef::new([0.0, 0.0, 0.3], [0.0; 3]),
        kind: JointKind::Revolute {
            axis: [0.0, 1.0, 0.0],
            lower: -1.0,
            upper: 1.0,
        },
        initial: vec![],
        mimic: None,
    }
}

/// base → a → b, plus c hanging off base.
fn valid() -> RobotDescription {
    RobotDescription {
        name: "chain".into(),
        root_pose: RpyPoseDef::new([0.0, 0.0, 1.5], [0.0; 3]),
        links: vec![link("base"), link("a"), link("b"), link("c")],
        joints: vec![
            revolute("j1", "base", "a"),
            revolute("j2", "a", "b"),
            revolute("j3", "base", "c"),
        ],
        groups: vec![JointGroup {
            name: "arm".into(),
            joints: vec!["j1".into(), "j2".into()],
        }],
        coupled: vec![
            JointGroup {
                name: "pair".into(),
                joints: vec!["j1".into(), "j2".into()],
            },
            JointGroup {
                name: "single".into(),
                joints: vec!["j3".into()],
            },
        ],
        points: vec![NamedPoint {
            name: "tip".into(),
            link: "b".into(),
            xyz: [0.0, 0.0, 0.3],
        }],
    }
}

type Mutation = fn(&mut RobotDescription);
type Expect = fn(&Problem) -> bool;

#[test]
fn each_bad_input_names_its_field_and_problem() {
    let cases: Vec<(&str, Mutation, &str, Expect)> = vec![
        (
            "cycle",
            |d| {
                // base → a; b ⇄ c form a loop detached from the root.
                d.joints[1] = revolute("j2", "c", "b");
                d.joints[2] = revolute("j3", "b", "c");
            },
            "joint \"j2\"",
            |p| matches!(p, Problem::Cycle(l) if l == &["b", "c"]),
        ),
        (
            "self loop",
            |d| d.joints[2] = revolute("j3", "c", "c"),
            "joint \"j3\"",
            |p| matches!(p, Problem::Cycle(l) if l == &["c"]),
        ),
        (
            "unknown parent",
            |d| d.joints[1].parent = "nowhere".into(),
            "joint \"j2\".parent",
            |p| *p == Problem::UnknownLink("nowhere".into()),
        ),
        (
            "unknown child",
            |d| d.joints[1].child = "nowhere".into(),
            "joint \"j2\".child",
            |p| *p == Problem::UnknownLink("nowhere".into()),
        ),
        (
            "duplicate link",
            |d| d.links[2].name = "a".into(),
            "links[2].name",
            |p| *p == Problem::DuplicateName("a".into()),
        ),
        (
            "duplicate joint",
            |d| d.joints[2].name = "j1".into(),
            "joints[2].name",
            |p| *p == Problem::DuplicateName("j1".into()),
        ),
        (
            "empty link name",
            |d| d.links[0].name.clear(),
            "links[0].name",
            |p| *p == Problem::EmptyName,
        ),
        (
            "two roots",
            |d| {
                d.joints.pop();
                d.groups.clear();
            },
            "links",
            |p| matches!(p, Problem::RootCount(r) if r == &["base", "c"]),
        ),
        (
            "no root",
            |d| d.joints.push(revolute("j4", "b", "base")),
            "joint \"j4\"",
            |p| matches!(p, Problem::Cycle(_)),
        ),
        (
            "two parents",
            |d| d.joints[2].child = "b".into(),
            "joint \"j3\".child",
            |p| {
                *p == Problem::TwoParents {
                    link: "b".into(),
                    first: "j2".into(),
                }
            },
        ),
        (
            "inverted limits",
            |d| {
                d.joints[0].kind = JointKind::Prismatic {
                    axis: [1.0, 0.0, 0.0],
                    lower: 0.5,
                    upper: -0.5,
                }
            },
            "joint \"j1\".kind.lower",
            |p| {
                *p == Problem::InvertedLimits {
                    lower: 0.5,
                    upper: -0.5,
                }
            },
        ),
        (
            "NaN limit",
            |d| {
                d.joints[0].kind = JointKind::Revolute {
                    axis: [1.0, 0.0, 0.0],
                    lower: f64::NAN,
                    upper: 1.0,
                }
            },
            "joint \"j1\".kind.lower",
            |p| matches!(p, Problem::NonFinite(v) if v.is_nan()),
        ),
        (
            "infinite limit",
            |d| {
                d.joints[0].kind = JointKind::Revolute {
                    axis: [1.0, 0.0, 0.0],
                    lower: -1.0,
                    upper: f64::INFINITY,
                }
            },
            "joint \"j1\".kind.upper",
            |p| *p == Problem::NonFinite(f64::INFINITY),
        ),
        (
            "NaN origin",
            |d| d.joints[1].origin.rpy[2] = f64::NAN,
            "joint \"j2\".origin.rpy",
            |p| matches!(p, Problem::NonFinite(_)),
        ),
        (
            "infinite root pose",
            |d| d.root_pose.xyz[0] = f64::NEG_INFINITY,
            "root_pose.xyz",
            |p| *p == Problem::NonFinite(f64::NEG_INFINITY),
        ),
        (
            "NaN box size",
            |d| d.links[1].boxes[0].size[1] = f64::NAN,
            "link \"a\".boxes[0].size",
            |p| matches!(p, Problem::NonFinite(_)),
        ),
        (
            "NaN box offset",
            |d| d.links[1].boxes[0].offset.xyz[1] = f64::NAN,
            "link \"a\".boxes[0].offset.xyz",
            |p| matches!(p, Problem::NonFinite(_)),
        ),
        (
            "NaN axis",
            |d| {
                d.joints[2].kind = JointKind::Continuous {
                    axis: [f64::NAN, 0.0, 1.0],
                }
            },
            "joint \"j3\".kind.axis",
            |p| matches!(p, Problem::NonFinite(_)),
        ),
        (
            "NaN point",
            |d| d.points[0].xyz[2] = f64::INFINITY,
            "point \"tip\".xyz",
            |p| matches!(p, Problem::NonFinite(_)),
        ),
        (
            "zero axis",
            |d| {
                d.joints[1].kind = JointKind::Revolute {
                    axis: [0.0, 0.0, 0.0],
                    lower: -1.0,
                    upper: 1.0,
                }
            },
            "joint \"j2\".kind.axis",
            |p| *p == Problem::ZeroAxis([0.0; 3]),
        ),
        (
            "zero box edge",
            |d| d.links[2].boxes[0].size = [0.1, 0.0, 0.1],
            "link \"b\".boxes[0].size",
            |p| *p == Problem::NonPositiveSize([0.1, 0.0, 0.1]),
        ),
        (
            "negative box edge",
            |d| d.links[2].boxes[0].size = [-0.1, 0.1, 0.1],
            "link \"b\".boxes[0].size",
            |p| matches!(p, Problem::NonPositiveSize(_)),
        ),
        (
            "initial outside limits",
            |d| d.joints[1].initial = vec![1.5],
            "joint \"j2\".initial[0]",
            |p| {
                *p == Problem::InitialOutsideLimits {
                    value: 1.5,
                    lower: -1.0,
                    upper: 1.0,
                }
            },
        ),
        (
            "initial count",
            |d| d.joints[1].initial = vec![0.1, 0.2],
            "joint \"j2\".initial",
            |p| {
                *p == Problem::InitialCount {
                    expected: 1,
                    got: 2,
                }
            },
        ),
        (
            "initial NaN",
            |d| d.joints[1].initial = vec![f64::NAN],
            "joint \"j2\".initial[0]",
            |p| matches!(p, Problem::NonFinite(_)),
        ),
        (
            "group with unknown joint",
            |d| d.groups[0].joints.push("elbow".into()),
            "group \"arm\".joints[2]",
            |p| *p == Problem::UnknownJoint("elbow".into()),
        ),
        (
            "group repeats a joint",
            |d| d.groups[0].joints.push("j1".into()),
            "group \"arm\".joints[2]",
            |p| *p == Problem::RepeatedJoint("j1".into()),
        ),
        (
            "coupled groups share a joint",
            |d| d.coupled[1].joints.push("j2".into()),
            "coupled \"single\".joints[1]",
            |p| *p == Problem::RepeatedJoint("j2".into()),
        ),
        (
            "coupled group with unknown joint",
            |d| d.coupled[0].joints.push("elbow".into()),
            "coupled \"pair\".joints[2]",
            |p| *p == Problem::UnknownJoint("elbow".into()),
        ),
        (
            "coupled group without a name",
            |d| d.coupled[0].name.clear(),
            "coupled[0].name",
            |p| *p == Problem::EmptyName,
        ),
        (
            "duplicate group",
            |d| {
                let g = d.groups[0].clone();
                d.groups.push(g);
            },
            "groups[1].name",
            |p| *p == Problem::DuplicateName("arm".into()),
        ),
        (
            "point on unknown link",
            |d| d.points[0].link = "hand".into(),
            "point \"tip\".link",
            |p| *p == Problem::UnknownLink("hand".into()),
        ),
    ];
    assert!(valid().validate("chain.ron").is_ok());
    assert!(KinematicTree::new(&valid()).is_ok());
    for (what, mutate, field, problem) in cases {
        let mut d = valid();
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
        // KinematicTree::new validates too, naming the robot.
        let err = KinematicTree::new(&d).unwrap_err();
        assert!(
            err.to_string().starts_with("robot \"chain\": "),
            "{what}: {err}"
        );
    }
}

#[test]
fn ron_files_are_parsed_strictly_and_errors_name_the_file() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    // A missing file: an Io error with the path.
    let missing = dir.join("no-such-robot.ron");
    let err = RobotDescription::load(&missing).unwrap_err();
    assert!(matches!(&err, RobotError::Io { path, .. } if path == &missing));
    assert!(err.to_string().contains("no-such-robot.ron"));
    assert!(std::error::Error::source(&err).is_some());

    // Unknown fields are refused, with the position.
    let text = r#"(name: "x", links: [(name: "a", colour: "red")])"#;
    let err = RobotDescription::from_ron_str(text, "x.ron").unwrap_err();
    assert!(matches!(err, RobotError::Ron { .. }), "{err}");
    assert!(err.to_string().starts_with("x.ron: 1:"), "{err}");
    let text = r#"(name: "x", links: [(name: "a"), (name: "b")],
        joints: [(name: "j", parent: "a", child: "b", kind: Revolute(axis: (1, 0, 0), lower: 0, upper: 1, speed: 2))])"#;
    assert!(matches!(
        RobotDescription::from_ron_str(text, "x.ron"),
        Err(RobotError::Ron { .. })
    ));

    // Validation errors from text name the file and field.
    let text = r#"(name: "x", links: [(name: "a"), (name: "b")],
        joints: [(name: "j", parent: "a", child: "b", kind: Revolute(axis: (0, 0, 0), lower: 0, upper: 1))])"#;
    let err = RobotDescription::from_ron_str(text, "x.ron").unwrap_err();
    assert_eq!(
        err.to_string(),
        "x.ron: joint \"j\".kind.axis: the axis [0.0, 0.0, 0.0] has (near) zero length"
    );

    // A RON round trip of the asset gives the same description.
    let desc = RobotDescription::load(&asset("two_arm.ron")).unwrap();
    let back = RobotDescription::from_ron_str(&desc.to_ron_string().unwrap(), "again").unwrap();
    assert_eq!(back, desc);
}
