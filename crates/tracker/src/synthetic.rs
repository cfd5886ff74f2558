//! A small synthetic robot scene for tests and benchmarks: smooth joint
//! motion and ideal rendered depth in front of a wall. Not the workspace's
//! simulator (`scene-sim` makes the recorded sequences, with the Kinect
//! model); this exists so the tracker's own tests and benches can exercise
//! the articulated model without files.

use depth_render::{Camera, NO_SURFACE, Rasterizer, Shape};
use nalgebra::Isometry3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::articulated::{Articulated, reflect};
use crate::depth_model::ModelError;

/// Distance of the background wall behind the scene, metres.
pub const WALL_DEPTH: f64 = 2.6;

/// A joint trajectory of `frames` frames at `fps` Hz starting at `q0`: each
/// coordinate is `q0 + A·sin(2π·f·t + φ) − A·sin φ` with amplitude `A`
/// uniform in [0.1, `amplitude`] rad (or × 0.1 m for linear coordinates —
/// the same numbers), frequency `f` uniform in [0.15, 0.5] Hz and phase φ
/// uniform, all drawn from `seed`; reflected into the joint limits. With
/// `amplitude` = 0.3 the fastest joint turns at about 0.9 rad/s (1.8° per
/// frame at 30 Hz), a little under the process model's 0.2 rad/√s per-frame
/// spread (2.1°).
pub fn joint_motion(
    kin: &Articulated,
    q0: &[f64],
    frames: usize,
    fps: f64,
    amplitude: f64,
    seed: u64,
) -> Vec<Vec<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (lo, hi) = limits(kin);
    let params: Vec<(f64, f64, f64)> = (0..kin.dof())
        .map(|_| {
            let a = rng.random_range(0.1..=amplitude.max(0.1));
            let f = rng.random_range(0.15..=0.5);
            let phi = rng.random_range(0.0..std::f64::consts::TAU);
            (a, f, phi)
        })
        .collect();
    (0..frames)
        .map(|i| {
            let t = i as f64 / fps;
            params
                .iter()
                .enumerate()
                .map(|(c, &(a, f, phi))| {
                    let v = q0[c] + a * (std::f64::consts::TAU * f * t + phi).sin() - a * phi.sin();
                    reflect(v, lo[c], hi[c])
                })
                .collect()
        })
        .collect()
}

fn limits(kin: &Articulated) -> (Vec<f64>, Vec<f64>) {
    let mut lo = Vec::new();
    let mut hi = Vec::new();
    for t in kin.trees() {
        lo.extend_from_slice(t.lower_limits());
        hi.extend_from_slice(t.upper_limits());
    }
    (lo, hi)
}

/// Ideal depth (camera z, metres; [`NO_SURFACE`] nowhere, since the wall
/// fills the view) of the robots of `kin` at joint vector `q`, with a wall at
/// [`WALL_DEPTH`] behind them, seen by `camera`.
pub fn render_depth(kin: &Articulated, q: &[f64], camera: &Camera) -> Result<Vec<f32>, ModelError> {
    render_depth_with(kin, q, &[], camera)
}

/// [`render_depth`] with the boxes `boxes` (shape, camera-from-box) in the
/// scene as well.
pub fn render_depth_with(
    kin: &Articulated,
    q: &[f64],
    boxes: &[(Shape, Isometry3<f64>)],
    camera: &Camera,
) -> Result<Vec<f32>, ModelError> {
    let state = kin.state_at(q)?;
    let mut shapes: Vec<Shape> = boxes.iter().map(|b| b.0).collect();
    let mut poses: Vec<Isometry3<f64>> = boxes.iter().map(|b| b.1).collect();
    shapes.extend(kin.shapes());
    poses.extend_from_slice(state.box_poses());
    shapes.push(Shape::Box {
        size: [20.0, 20.0, 0.1],
    });
    poses.push(Isometry3::translation(0.0, 0.0, WALL_DEPTH + 0.05));
    let raster = Rasterizer::new(camera)?;
    let mut depth = vec![NO_SURFACE; camera.pixel_count()];
    raster.render(&shapes, &poses, &mut depth)?;
    Ok(depth)
}
