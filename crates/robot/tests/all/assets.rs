//! The shipped assets: two_arm.ron's layout and visibility, three_link.urdf.

use depth_render::camera::Camera;
use depth_render::geometry::box_corners_camera;
use depth_render::pose::RenderPose;
use nalgebra::Isometry3;
use robot::JointKind;

use crate::two_arm;

/// Kinect v1 as the articulated experiment's notes give it.
const KINECT: Camera = Camera {
    width: 640,
    height: 480,
    fx: 525.0,
    fy: 525.0,
    cx: 319.5,
    cy: 239.5,
};

#[test]
fn two_arm_has_30_coordinates_in_four_groups() {
    let (desc, tree) = two_arm();
    assert_eq!(tree.dof(), 30);
    let moving: Vec<_> = desc
        .joints
        .iter()
        .filter(|j| j.kind != JointKind::Fixed)
        .collect();
    assert_eq!(moving.len(), 30);
    assert!(
        moving
            .iter()
            .all(|j| matches!(j.kind, JointKind::Revolute { .. }))
    );
    let groups: Vec<(&str, usize)> = tree
        .groups()
        .iter()
        .map(|g| (g.name.as_str(), g.coordinates.len()))
        .collect();
    assert_eq!(
        groups,
        [
            ("left_arm", 7),
            ("left_hand", 8),
            ("right_arm", 7),
            ("right_hand", 8)
        ]
    );
    // The groups partition the coordinates, in order: left arm 0..7, left hand
    // 7..15, right arm 15..22, right hand 22..30.
    let all: Vec<usize> = tree
        .groups()
        .iter()
        .flat_map(|g| g.coordinates.clone())
        .collect();
    assert_eq!(all, (0..30).collect::<Vec<_>>());
    assert_eq!(tree.coordinate_names()[0], "left_j1");
    assert_eq!(tree.coordinate_names()[7], "left_f1_spread");
    assert_eq!(tree.coordinate_names()[15], "right_j1");
    assert!(tree.within_limits(tree.initial_q()));
    // Every link but the root has boxes.
    assert!(tree.links()[1..].iter().all(|l| !l.boxes.is_empty()));
}

#[test]
fn every_two_arm_link_projects_into_a_kinect_image_at_the_initial_pose() {
    let (_, tree) = two_arm();
    let poses = tree.link_poses(tree.initial_q()).unwrap();
    let mut box_poses = vec![Isometry3::identity(); tree.boxes().len()];
    tree.box_poses(&poses, &mut box_poses).unwrap();
    let (mut umin, mut umax, mut vmin, mut vmax) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    let (mut zmin, mut zmax) = (f64::MAX, f64::MIN);
    for (b, pose) in tree.boxes().iter().zip(&box_poses) {
        let link = &tree.links()[b.link].name;
        for c in box_corners_camera(&b.shape.half_extents(), &pose.pose_matrix()) {
            assert!(
                c.z > 0.3,
                "{link}: corner {c} behind or too near the camera"
            );
            let p = KINECT.project(&c);
            umin = umin.min(p.x);
            umax = umax.max(p.x);
            vmin = vmin.min(p.y);
            vmax = vmax.max(p.y);
            zmin = zmin.min(c.z);
            zmax = zmax.max(c.z);
            assert!(
                (0.0..=639.0).contains(&p.x) && (0.0..=479.0).contains(&p.y),
                "{link}: corner {c} projects to {p}, outside the 640×480 image"
            );
        }
    }
    println!(
        "two_arm at initial q: u {umin:.0}..{umax:.0}, v {vmin:.0}..{vmax:.0}, depth {zmin:.2}..{zmax:.2} m"
    );
    // The robot fills a good part of the view, 1.2–2.5 m away.
    assert!(umax - umin > 250.0 && vmax - vmin > 200.0);
    assert!(zmin > 1.0 && zmax < 2.6);
    // The hands are apart from the bases: the left hand is right of the right hand in the image.
    let lp = tree
        .point_position(tree.point_index("left_palm_centre").unwrap(), &poses)
        .unwrap();
    let rp = tree
        .point_position(tree.point_index("right_palm_centre").unwrap(), &poses)
        .unwrap();
    assert!(KINECT.project(&lp).x > KINECT.project(&rp).x);
}
