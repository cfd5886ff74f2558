//! Test fixtures shared by the model tests (`depth_model`, `batch`):
//! a small box scene, its noisy observation, pose jitter and one batch call.

use cpf::{Batch, Model};
use depth_render::{Camera, NO_SURFACE, Rasterizer, Shape};
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::depth_model::{DepthModel, ParticleCache};
use crate::kinematics::Kinematics;
use crate::likelihood::FrameTerms;

/// Three boxes in front of a Kinect camera downsampled to 80×60.
pub fn scene() -> (Vec<Shape>, Vec<Isometry3<f64>>, Camera) {
    let shapes = vec![
        Shape::Box {
            size: [0.12, 0.18, 0.09],
        },
        Shape::Box {
            size: [0.20, 0.07, 0.15],
        },
        Shape::Box {
            size: [0.10, 0.25, 0.14],
        },
    ];
    let poses = vec![
        Isometry3::from_parts(
            Translation3::new(-0.12, 0.02, 1.1),
            UnitQuaternion::from_euler_angles(0.3, 0.4, 0.1),
        ),
        Isometry3::from_parts(
            Translation3::new(0.05, 0.05, 1.4),
            UnitQuaternion::from_euler_angles(-0.2, 0.1, 0.6),
        ),
        Isometry3::from_parts(
            Translation3::new(0.0, -0.05, 1.6),
            UnitQuaternion::from_euler_angles(0.1, -0.5, 0.2),
        ),
    ];
    (shapes, poses, Camera::KINECT_V1.downsample(8))
}

/// The scene rendered with a wall and an unmodelled occluder, some
/// noise and some missing readings.
pub fn observation(
    shapes: &[Shape],
    poses: &[Isometry3<f64>],
    cam: &Camera,
    seed: u64,
) -> Vec<f32> {
    let mut all = shapes.to_vec();
    let mut ps = poses.to_vec();
    all.push(Shape::Box {
        size: [4.0, 4.0, 0.1],
    });
    ps.push(Isometry3::translation(0.0, 0.0, 2.2));
    all.push(Shape::Box {
        size: [0.05, 0.3, 0.05],
    });
    ps.push(Isometry3::translation(0.02, 0.0, 0.9));
    let r = Rasterizer::new(cam).unwrap();
    let mut d = vec![0.0; cam.pixel_count()];
    r.render(&all, &ps, &mut d).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for v in &mut d {
        if rng.random_range(0.0..1.0) < 0.05 {
            *v = NO_SURFACE;
        } else {
            *v += rng.random_range(-0.004f32..0.004);
        }
    }
    d
}

/// Each pose moved by a uniform random delta of half-width `s` per coordinate.
pub fn jitter(poses: &[Isometry3<f64>], rng: &mut ChaCha8Rng, s: f64) -> Vec<Isometry3<f64>> {
    poses
        .iter()
        .map(|p| {
            let d = nalgebra::Vector6::from_fn(|_, _| rng.random_range(-s..s));
            crate::pose::apply_delta(p, &d)
        })
        .collect()
}

/// One `log_likelihoods` call of block `block` (zero noise), returning the scores.
pub fn batch_call<K: Kinematics>(
    model: &DepthModel<K>,
    obs: &FrameTerms,
    frame: u64,
    block: usize,
    states: &[K::State],
    aux: &mut [ParticleCache],
) -> Vec<f64> {
    try_batch_call(model, obs, frame, block, states, aux).unwrap()
}

/// [`batch_call`], returning the model's error instead of panicking on it.
pub fn try_batch_call<K: Kinematics>(
    model: &DepthModel<K>,
    obs: &FrameTerms,
    frame: u64,
    block: usize,
    states: &[K::State],
    aux: &mut [ParticleCache],
) -> Result<Vec<f64>, cpf::BoxError> {
    let d = model.noise_dim();
    let noise = vec![0.0; states.len() * d];
    let sampled = vec![false; d];
    let mut out = vec![f64::NAN; states.len()];
    model.log_likelihoods(
        obs,
        Batch {
            frame,
            block,
            num_blocks: 3,
            coords: &[0],
            sampled: &sampled,
            states,
            previous: states,
            noise: &noise,
            aux,
        },
        &mut out,
    )?;
    Ok(out)
}

/// A 3-link chain 1.2 m in front of the camera: a base cube, then links of
/// 16, 14 and 12 cm joined by revolute joints about the camera's z (in the
/// image plane), y (in depth) and z axes.
pub fn chain() -> robot::KinematicTree {
    let text = r#"(
        name: "chain",
        root_pose: (xyz: (-0.15, 0.0, 1.2)),
        links: [
            (name: "base", boxes: [(size: (0.08, 0.08, 0.08))]),
            (name: "l1", boxes: [(size: (0.16, 0.05, 0.05), offset: (xyz: (0.08, 0.0, 0.0)))]),
            (name: "l2", boxes: [(size: (0.14, 0.045, 0.045), offset: (xyz: (0.07, 0.0, 0.0)))]),
            (name: "l3", boxes: [(size: (0.12, 0.04, 0.04), offset: (xyz: (0.06, 0.0, 0.0)))]),
        ],
        joints: [
            (name: "j1", parent: "base", child: "l1", origin: (xyz: (0.04, 0.0, 0.0)),
             kind: Revolute(axis: (0.0, 0.0, 1.0), lower: -1.5, upper: 1.5), initial: [0.2]),
            (name: "j2", parent: "l1", child: "l2", origin: (xyz: (0.16, 0.0, 0.0)),
             kind: Revolute(axis: (0.0, 1.0, 0.0), lower: -1.5, upper: 1.5), initial: [-0.3]),
            (name: "j3", parent: "l2", child: "l3", origin: (xyz: (0.14, 0.0, 0.0)),
             kind: Revolute(axis: (0.0, 0.0, 1.0), lower: -1.5, upper: 1.5), initial: [0.4]),
        ],
        groups: [(name: "first", joints: ["j1", "j2"]), (name: "last", joints: ["j3"])],
        points: [(name: "tip", link: "l3", xyz: (0.12, 0.0, 0.0))],
    )"#;
    let desc = robot::RobotDescription::from_ron_str(text, "chain.ron").unwrap();
    robot::KinematicTree::new(&desc).unwrap()
}

/// The workspace's two-arm robot (`assets/robots/two_arm.ron`).
pub fn two_arm() -> robot::KinematicTree {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../assets/robots/two_arm.ron"
    );
    let desc = robot::RobotDescription::load(std::path::Path::new(path)).unwrap();
    robot::KinematicTree::new(&desc).unwrap()
}

/// The two-arm robot with coupled hands (`assets/robots/two_arm_coupled.ron`:
/// finger 2's spread and each outer finger joint mimic another joint).
pub fn two_arm_coupled() -> robot::KinematicTree {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../assets/robots/two_arm_coupled.ron"
    );
    let desc = robot::RobotDescription::load(std::path::Path::new(path)).unwrap();
    robot::KinematicTree::new(&desc).unwrap()
}

/// The two-arm robot alone in a scene at its initial joints: the scene,
/// every box's pose, and the tracking camera (Kinect at 80×60).
pub fn two_arm_scene_for_fine() -> (crate::scene::Scene, Vec<Isometry3<f64>>, Camera) {
    use crate::kinematics::PosedBoxes;
    let scene = crate::scene::Scene::new(
        Vec::new(),
        vec![two_arm()],
        &crate::depth_model::ModelConfig::default(),
    )
    .unwrap();
    let q = scene.robots().initial_q();
    let state = scene.state_at(&[], &q).unwrap();
    let poses = (0..state.box_count()).map(|i| *state.box_pose(i)).collect();
    (scene, poses, Camera::KINECT_V1.downsample(8))
}
