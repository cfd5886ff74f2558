//! Scenes for the detector's tests: boxes resting on a table in front of
//! a wall, seen by a Kinect-like camera from above, rendered at 640×480
//! (ideal, or through the Kinect simulator) and downsampled by keeping
//! every k-th pixel.
#![allow(dead_code)]

use std::f64::consts::{FRAC_PI_2, PI};

use box_detect::{Detection, Frame, symmetric_error};
use depth_render::{Camera, Rasterizer, Shape};
use kinect_sim::{KinectConfig, KinectSim};
use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Box sizes of the tests: all different, so identity is in the data.
pub const SIZES: [[f64; 3]; 6] = [
    [0.20, 0.14, 0.09],
    [0.12, 0.26, 0.16],
    [0.30, 0.10, 0.07],
    [0.16, 0.16, 0.22],
    [0.24, 0.18, 0.12],
    [0.10, 0.08, 0.30],
];

/// Camera-from-world: camera 0.8 m above the table top (world z = 0),
/// looking down at the point 1 m ahead of its foot.
pub fn camera_from_world() -> Isometry3<f64> {
    let eye = Point3::new(0.0, 0.0, 0.8);
    let target = Point3::new(0.0, 1.0, 0.0);
    let f = (target - eye).normalize();
    let x = f.cross(&Vector3::z()).normalize();
    let y = f.cross(&x);
    let world_from_cam = Isometry3::from_parts(
        Translation3::from(eye.coords),
        UnitQuaternion::from_matrix(&Matrix3::from_columns(&[x, y, f])),
    );
    world_from_cam.inverse()
}

/// The table (top at z = 0) and a wall behind it, camera frame.
pub fn background() -> (Vec<Shape>, Vec<Isometry3<f64>>) {
    let c = camera_from_world();
    (
        vec![
            Shape::Box {
                size: [3.0, 3.0, 0.04],
            },
            Shape::Box {
                size: [4.0, 0.04, 3.0],
            },
        ],
        vec![
            c * Isometry3::translation(0.0, 1.0, -0.02),
            c * Isometry3::translation(0.0, 2.2, 1.0),
        ],
    )
}

/// World pose of box `size` resting on the table at `(x, y)` with edge
/// `up` vertical and turned by `yaw` about the vertical.
pub fn resting(size: [f64; 3], up: usize, x: f64, y: f64, yaw: f64) -> Isometry3<f64> {
    // Rotation taking box axis `up` to world z.
    let base = match up {
        0 => UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -FRAC_PI_2),
        1 => UnitQuaternion::from_axis_angle(&Vector3::x_axis(), FRAC_PI_2),
        _ => UnitQuaternion::identity(),
    };
    let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw) * base;
    Isometry3::from_parts(Translation3::new(x, y, 0.5 * size[up]), rot)
}

/// A random resting pose (seeded) in the middle of the view.
pub fn random_resting(size: [f64; 3], rng: &mut ChaCha8Rng) -> Isometry3<f64> {
    let up = rng.random_range(0..3usize);
    let x = rng.random_range(-0.2..0.2);
    let y = rng.random_range(0.85..1.15);
    let yaw = rng.random_range(0.0..PI);
    resting(size, up, x, y, yaw)
}

/// Full-resolution camera.
pub fn full_camera() -> Camera {
    Camera::KINECT_V1
}

/// Renders boxes `sizes` at world poses `world` with the table and wall
/// at 640×480, optionally through the Kinect simulator (seeded), and
/// keeps every `k`-th pixel. Returns (camera, depth, camera-frame poses).
pub fn render(
    sizes: &[[f64; 3]],
    world: &[Isometry3<f64>],
    k: u32,
    kinect: Option<u64>,
) -> (Camera, Vec<f32>, Vec<Isometry3<f64>>) {
    let c = camera_from_world();
    let (mut shapes, mut poses) = background();
    let truth: Vec<Isometry3<f64>> = world.iter().map(|w| c * w).collect();
    shapes.extend(sizes.iter().map(|&size| Shape::Box { size }));
    poses.extend(truth.iter().copied());
    let full = full_camera();
    let mut d = vec![0.0f32; full.pixel_count()];
    Rasterizer::new(&full)
        .unwrap()
        .render(&shapes, &poses, &mut d)
        .unwrap();
    if let Some(seed) = kinect {
        let sim = KinectSim::new(KinectConfig::default(), full).unwrap();
        d = sim.simulate(&d, seed, 0).unwrap();
    }
    (full.downsample(k), downsample(&d, &full, k), truth)
}

/// Every `k`-th pixel of a full-resolution image.
pub fn downsample<T: Copy>(v: &[T], full: &Camera, k: u32) -> Vec<T> {
    let small = full.downsample(k);
    let mut out = Vec::with_capacity(small.pixel_count());
    for row in 0..small.height as usize {
        for col in 0..small.width as usize {
            out.push(v[row * k as usize * full.width as usize + col * k as usize]);
        }
    }
    out
}

/// The background alone (table and wall), as a learnt background depth.
pub fn background_depth(k: u32) -> Vec<f32> {
    let (shapes, poses) = background();
    let full = full_camera();
    let mut d = vec![0.0f32; full.pixel_count()];
    Rasterizer::new(&full)
        .unwrap()
        .render(&shapes, &poses, &mut d)
        .unwrap();
    downsample(&d, &full, k)
}

/// A frame with nothing explained and no learnt background.
pub fn frame<'a>(camera: &'a Camera, depth: &'a [f32]) -> Frame<'a> {
    Frame {
        depth,
        camera,
        explained: None,
        background: None,
    }
}

/// Checks that every box in `which` is assigned within (`max_t` m,
/// `max_r_deg`°) of its true pose; returns the errors (metres, degrees).
pub fn check_assigned(
    det: &Detection,
    sizes: &[[f64; 3]],
    truth: &[Isometry3<f64>],
    which: &[usize],
    max_t: f64,
    max_r_deg: f64,
    what: &str,
) -> Vec<(f64, f64)> {
    let mut errs = Vec::new();
    for &b in which {
        let h = det.assigned[b].as_ref().unwrap_or_else(|| {
            panic!(
                "{what}: box {b} not assigned; hypotheses {:?}",
                det.hypotheses[b]
            )
        });
        let (dt, dr) = symmetric_error(&h.pose, &truth[b], sizes[b]);
        let dr = dr.to_degrees();
        eprintln!(
            "{what}: box {b}: {:.1} mm, {:.2}°, score {:.1}",
            dt * 1e3,
            dr,
            h.score
        );
        assert!(
            dt <= max_t && dr <= max_r_deg,
            "{what}: box {b} off by {:.1} mm / {:.2}° (bounds {:.0} mm / {:.0}°)",
            dt * 1e3,
            dr,
            max_t * 1e3,
            max_r_deg
        );
        errs.push((dt, dr));
    }
    errs
}

/// A rotation about the camera's axis, for rotated-camera checks.
pub fn rot(angle: f64) -> Rotation3<f64> {
    Rotation3::from_axis_angle(&Vector3::z_axis(), angle)
}

/// Seeded RNG.
pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// Twelve different boxes for the crowded scene and the benchmark: any
/// two differ by at least 4 cm in some edge (sorted), well above what
/// noisy 320×240 depth resolves (boxes within 1 cm of each other in every
/// edge are confused; see the crate's weaknesses).
pub const TWELVE: [[f64; 3]; 12] = [
    [0.10, 0.06, 0.30],
    [0.20, 0.16, 0.08],
    [0.10, 0.24, 0.10],
    [0.26, 0.12, 0.18],
    [0.05, 0.28, 0.20],
    [0.14, 0.14, 0.14],
    [0.16, 0.07, 0.12],
    [0.25, 0.08, 0.25],
    [0.20, 0.20, 0.16],
    [0.08, 0.12, 0.05],
    [0.13, 0.30, 0.11],
    [0.20, 0.10, 0.20],
];

/// The twelve boxes on a 4×3 grid of the table (0.3 m apart), each with a
/// seeded random vertical edge, yaw and a little jitter.
pub fn twelve(seed: u64) -> Vec<Isometry3<f64>> {
    let mut r = rng(seed);
    (0..12)
        .map(|i| {
            let x = -0.45 + 0.3 * (i % 4) as f64 + r.random_range(-0.02..0.02);
            let y = 0.75 + 0.3 * (i / 4) as f64 + r.random_range(-0.02..0.02);
            let size = TWELVE[i];
            // Keep the footprint within the 0.3 m cell: the longest edge
            // vertical when the other two would not fit.
            let mut up = r.random_range(0..3usize);
            let flat: Vec<f64> = (0..3).filter(|&a| a != up).map(|a| size[a]).collect();
            if flat[0].hypot(flat[1]) > 0.27 {
                up = (0..3)
                    .max_by(|&a, &b| size[a].total_cmp(&size[b]))
                    .unwrap_or(2);
            }
            resting(size, up, x, y, r.random_range(0.0..PI))
        })
        .collect()
}
