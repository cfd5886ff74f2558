//! Loads a robot description (RON or URDF), prints its tree, coordinate
//! layout and named points at the initial joint values, and optionally
//! renders it with the CPU renderer.
//!
//! ```sh
//! cargo run -p robot --example robot_demo -- assets/robots/two_arm.ron \
//!     --depth out/two_arm_depth.png --preview out/two_arm_preview.png
//! ```
//!
//! `--depth` writes the workspace's depth PNG (millimetres); `--preview` a
//! 16-bit PNG scaled for viewing (near is bright). The camera is Kinect v1
//! (640×480, f = 525). A URDF robot has no camera pose: it is placed 1.5 m
//! in front of the camera, its z axis pointing up (camera −y).

use std::error::Error;
use std::path::PathBuf;

use depth_render::camera::Camera;
use depth_render::png::{write_depth_png, write_u16_png};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use robot::{KinematicTree, RobotDescription};

fn main() -> Result<(), Box<dyn Error>> {
    let mut args = std::env::args().skip(1);
    let mut file = PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../assets/robots/three_link.urdf"
    ));
    let (mut depth_out, mut preview_out) = (None, None);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--depth" => depth_out = args.next().map(PathBuf::from),
            "--preview" => preview_out = args.next().map(PathBuf::from),
            _ => file = PathBuf::from(a),
        }
    }
    let desc = RobotDescription::load(&file)?;
    let mut tree = KinematicTree::new(&desc)?;
    if file
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("urdf"))
    {
        // z up (camera −y), x towards the camera (camera −z), 1.5 m away.
        let rot = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2)
            * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -std::f64::consts::FRAC_PI_2);
        tree.set_root_pose(Isometry3::from_parts(Translation3::new(0.0, 0.3, 1.5), rot));
    }
    println!(
        "robot \"{}\": {} links, {} joints, {} coordinates, {} boxes",
        tree.name(),
        tree.links().len(),
        tree.joints().len(),
        tree.dof(),
        tree.boxes().len()
    );
    let q = tree.initial_q().to_vec();
    let poses = tree.link_poses(&q)?;
    println!("\nlinks (tree order), camera-frame origin at the initial joint values:");
    for (l, link) in tree.links().iter().enumerate() {
        let t = poses[l].translation.vector;
        let parent = link.parent_joint.map_or("(root)".to_owned(), |j| {
            format!("via {}", tree.joints()[j].name)
        });
        println!(
            "  {l:>3} {:<18} {parent:<22} ({:+.3}, {:+.3}, {:+.3})",
            link.name, t.x, t.y, t.z
        );
    }
    println!("\ncoordinates:");
    for (c, q0) in q.iter().enumerate() {
        println!(
            "  {c:>3} {:<18} [{:+.3}, {:+.3}]  q0 = {q0:+.3}",
            tree.coordinate_names()[c],
            tree.lower_limits()[c],
            tree.upper_limits()[c]
        );
    }
    for joint in tree.joints() {
        if let Some(m) = &joint.mimic {
            println!(
                "mimic {:<18} = {} · {} {:+}  (= {:+.3})",
                joint.name,
                m.multiplier,
                tree.coordinate_names()[m.coordinate],
                m.offset,
                m.value(&q)
            );
        }
    }
    for g in tree.groups() {
        println!("group {:<12} coordinates {:?}", g.name, g.coordinates);
    }
    for (k, p) in tree.points().iter().enumerate() {
        let at = tree.point_position(k, &poses)?;
        println!(
            "point {:<18} ({:+.3}, {:+.3}, {:+.3})",
            p.name, at.x, at.y, at.z
        );
    }

    if depth_out.is_some() || preview_out.is_some() {
        let camera = Camera {
            width: 640,
            height: 480,
            fx: 525.0,
            fy: 525.0,
            cx: 319.5,
            cy: 239.5,
        };
        let mut box_poses = vec![Isometry3::identity(); tree.boxes().len()];
        tree.box_poses(&poses, &mut box_poses)?;
        let mut depth = vec![0.0f32; camera.pixel_count()];
        depth_render::cpu::render_batch(&camera, &tree.shapes(), &box_poses, &mut depth)?;
        if let Some(path) = depth_out {
            write_depth_png(&path, camera.width, camera.height, &depth, 0.001)?;
            println!("wrote {}", path.display());
        }
        if let Some(path) = preview_out {
            let finite = depth.iter().filter(|d| d.is_finite());
            let near = finite.clone().fold(f32::MAX, |a, &b| a.min(b));
            let far = finite.fold(f32::MIN, |a, &b| a.max(b));
            let values = depth
                .iter()
                .map(|&d| {
                    if d.is_finite() {
                        (65535.0 - 50000.0 * (d - near) / (far - near).max(1e-6)) as u16
                    } else {
                        0
                    }
                })
                .collect();
            write_u16_png(&path, camera.width, camera.height, values)?;
            println!(
                "wrote {} (depth {near:.2}..{far:.2} m, near bright)",
                path.display()
            );
        }
    }
    Ok(())
}
