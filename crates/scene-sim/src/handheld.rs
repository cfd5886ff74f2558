//! The *handheld* scenario: a still scene filmed by a camera held in a
//! hand.
//!
//! The boxes stand still in the world: about two thirds rest on a table
//! top, the others hang on the wall behind it, flush with it. The table
//! and the wall are static, rendered, not tracked ([`StaticBox`]). The
//! camera moves as a hand moves it: a smooth wander of its position
//! (±[`WANDER`] m) while it keeps looking at the boxes (at a point that
//! wanders about their centroid), at a typical speed drawn per sequence in
//! [`SPEED_RANGE`] and a typical angular speed in [`ANGULAR_RANGE`], with
//! pauses (the hand holds still, on average every [`PAUSE_INTERVAL`] s),
//! a small tremor at all times and short shakes. The boxes are mostly in
//! view; near the image borders some leave it and come back.
//!
//! The sequence stores camera-from-object poses, so every box's (and every
//! static's) pose in frame `f` is `C_f⁻¹ · world pose`, with `C_f` the
//! world-from-camera pose of frame `f` ([`Handheld::camera`]).

use std::f64::consts::PI;

use depth_render::Shape;
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rand::RngExt;

use crate::layout::{self, StaticBox};
use crate::{SimConfig, SimError};

/// Typical camera speed (the median over the moving frames) is drawn per
/// sequence in this range, m/s.
pub const SPEED_RANGE: (f64, f64) = (0.2, 0.5);

/// Typical camera angular speed is drawn per sequence in this range,
/// degrees per second.
pub const ANGULAR_RANGE: (f64, f64) = (30.0, 90.0);

/// Mean time between the starts of two pauses, seconds.
pub const PAUSE_INTERVAL: f64 = 2.5;

/// Largest wander of the camera position from its start, per axis
/// (x, y, z), metres, before the speed scaling.
pub const WANDER: [f64; 3] = [0.3, 0.12, 0.2];

/// Camera y (down) of the table top in the world (the first camera's
/// frame, up to its tilt), metres.
pub const TABLE_Y: f64 = 0.35;

/// World z of the wall's front face, metres.
pub const WALL_Z: f64 = 2.2;

/// Nearest and farthest z of a box resting on the table, metres.
const TABLE_Z: (f64, f64) = (1.0, 1.9);

/// Half the width of the part of the table and wall the boxes use, metres.
const HALF_WIDTH: f64 = 0.55;

/// Gap left between a box and the surface it rests on, metres (touching
/// counts as a collision).
const REST_GAP: f64 = 0.001;

/// Tremor: angular amplitude (radians) and frequency range (Hz).
const TREMOR: (f64, (f64, f64)) = (0.004, (3.0, 6.0));

/// A shake: duration (seconds) and angular amplitude (radians).
const SHAKE: (f64, f64) = (0.35, 0.03);

/// Sinusoids `Σ a sin(2π f t + φ)` per coordinate of a vector signal.
#[derive(Debug, Clone)]
struct Wave {
    terms: Vec<[(f64, f64, f64); 3]>,
}

impl Wave {
    /// `k` terms per axis, amplitudes up to `amp[axis]` in total,
    /// frequencies in `freq` (Hz).
    fn random<R: rand::Rng>(rng: &mut R, k: usize, amp: [f64; 3], freq: (f64, f64)) -> Self {
        let terms = (0..k)
            .map(|_| {
                std::array::from_fn(|a| {
                    (
                        amp[a] / k as f64 * rng.random_range(0.5..1.0),
                        rng.random_range(freq.0..freq.1),
                        rng.random_range(0.0..2.0 * PI),
                    )
                })
            })
            .collect();
        Wave { terms }
    }

    fn at(&self, t: f64) -> Vector3<f64> {
        let mut v = Vector3::zeros();
        for term in &self.terms {
            for (a, &(amp, f, ph)) in term.iter().enumerate() {
                v[a] += amp * (2.0 * PI * f * t + ph).sin();
            }
        }
        v
    }
}

/// Raised-cosine windows at random times: the pauses (value 1 inside) or
/// the shakes.
#[derive(Debug, Clone)]
struct Windows {
    /// (start, end) of each window, seconds.
    spans: Vec<(f64, f64)>,
    /// Ramp at either end, seconds.
    ramp: f64,
}

impl Windows {
    fn random<R: rand::Rng>(
        rng: &mut R,
        duration: f64,
        interval: f64,
        length: (f64, f64),
        ramp: f64,
    ) -> Self {
        let mut spans = Vec::new();
        let mut t = rng.random_range(0.3 * interval..interval);
        while t < duration {
            let len = rng.random_range(length.0..length.1);
            spans.push((t, t + len));
            let u: f64 = rng.random_range(f64::EPSILON..1.0);
            t += len - interval * u.ln();
        }
        Windows { spans, ramp }
    }

    /// 0 outside the windows, 1 inside, raised-cosine ramps at the ends.
    fn level(&self, t: f64) -> f64 {
        self.spans
            .iter()
            .map(|&(a, b)| {
                if t <= a - self.ramp || t >= b + self.ramp {
                    0.0
                } else if t < a {
                    0.5 * (1.0 + (PI * (a - t) / self.ramp).cos())
                } else if t > b {
                    0.5 * (1.0 + (PI * (t - b) / self.ramp).cos())
                } else {
                    1.0
                }
            })
            .fold(0.0, f64::max)
    }
}

/// The hand's motion law: position wander and look-at target wander over
/// a warped time that stands still in the pauses, plus tremor and shakes.
#[derive(Debug, Clone)]
struct Hand {
    start: Vector3<f64>,
    target: Vector3<f64>,
    wander: Wave,
    look: Wave,
    roll: Wave,
    tremor: Wave,
    shake: Wave,
    pauses: Windows,
    shakes: Windows,
    /// Scale on the position wander and on the target wander.
    gain: (f64, f64),
}

impl Hand {
    /// World-from-camera poses at `times` (`warped`: the time the smooth
    /// paths are evaluated at, which stops in the pauses).
    fn poses(&self, times: &[f64], warped: &[f64]) -> Vec<Isometry3<f64>> {
        times
            .iter()
            .zip(warped)
            .map(|(&t, &u)| {
                let p = self.start
                    + self
                        .wander
                        .at(u)
                        .component_mul(&Vector3::repeat(self.gain.0));
                let q = self.target + self.look.at(u) * self.gain.1;
                let look = look_at(&p, &q);
                let roll = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), self.roll.at(u).x);
                let shake = self.tremor.at(t) + self.shake.at(t) * self.shakes.level(t);
                let jitter = UnitQuaternion::from_scaled_axis(shake);
                Isometry3::from_parts(Translation3::from(p), look * roll * jitter)
            })
            .collect()
    }
}

/// The rotation of a camera at `p` looking at `q` with the world's y
/// (down) as its image's down direction (columns: camera x, y, z in world
/// coordinates).
fn look_at(p: &Vector3<f64>, q: &Vector3<f64>) -> UnitQuaternion<f64> {
    let z = (q - p).normalize();
    let x = Vector3::y().cross(&z).normalize();
    let y = z.cross(&x);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(Matrix3::from_columns(
        &[x, y, z],
    )))
}

/// The time the smooth paths are evaluated at: `∫ (1 − pause level)`, by
/// the midpoint rule per frame (exact enough at 30 Hz; what matters is
/// that it stops in a pause).
fn warp(times: &[f64], pauses: &Windows) -> Vec<f64> {
    let mut out = Vec::with_capacity(times.len());
    let mut u = 0.0;
    for (f, &t) in times.iter().enumerate() {
        if f > 0 {
            let t0 = times[f - 1];
            u += (t - t0) * (1.0 - pauses.level(0.5 * (t0 + t)));
        }
        out.push(u);
    }
    out
}

/// Speed (m/s) and angular speed (degrees/s) of `poses` between frames.
pub fn speeds(times: &[f64], poses: &[Isometry3<f64>]) -> (Vec<f64>, Vec<f64>) {
    let mut v = Vec::new();
    let mut w = Vec::new();
    for f in 1..poses.len() {
        let h = times[f] - times[f - 1];
        if h > 0.0 {
            let (a, b) = (poses[f - 1], poses[f]);
            v.push((b.translation.vector - a.translation.vector).norm() / h);
            w.push(a.rotation.angle_to(&b.rotation).to_degrees() / h);
        }
    }
    (v, w)
}

fn median(v: &[f64]) -> f64 {
    crate::percentiles::Percentiles::of(v).p50
}

/// A *handheld* scene: boxes and statics in the world, the camera's path.
#[derive(Debug, Clone)]
pub struct Handheld {
    /// The boxes' shapes.
    pub shapes: Vec<Shape>,
    /// World poses of the boxes (they stand still).
    pub world: Vec<Isometry3<f64>>,
    /// The wall and the table top, world poses.
    pub statics: Vec<StaticBox>,
    /// World-from-camera pose of each frame.
    pub camera: Vec<Isometry3<f64>>,
}

impl Handheld {
    /// Camera-from-box poses, `[frame][box]`.
    pub fn box_poses(&self) -> Vec<Vec<Isometry3<f64>>> {
        self.camera
            .iter()
            .map(|c| {
                let inv = c.inverse();
                self.world.iter().map(|w| inv * w).collect()
            })
            .collect()
    }

    /// Camera-from-world pose of each frame (what moves the statics).
    pub fn views(&self) -> Vec<Isometry3<f64>> {
        self.camera.iter().map(|c| c.inverse()).collect()
    }
}

/// The wall and the table top of the handheld set (world poses).
fn set() -> Vec<StaticBox> {
    let (w, h, thick) = (6.0, 4.0, 0.2);
    vec![
        StaticBox {
            shape: Shape::Box {
                size: [w, h, thick],
            },
            pose: Isometry3::translation(0.0, 0.0, WALL_Z + 0.5 * thick),
        },
        StaticBox {
            shape: Shape::Box {
                size: [2.0, 0.05, WALL_Z - 0.4],
            },
            pose: Isometry3::translation(0.0, TABLE_Y + 0.025, 0.5 * (0.4 + WALL_Z)),
        },
    ]
}

/// One of the 24 rotations that map the box's axes onto the world's, with
/// `up` (0, 1, 2) the box axis that ends up vertical (world y) or, for a
/// box on the wall, along the wall's normal (world z), and a random turn
/// about that direction.
fn resting_rotation<R: rand::Rng>(
    rng: &mut R,
    up: usize,
    normal: Vector3<f64>,
) -> UnitQuaternion<f64> {
    // Box axis `up` → world `normal`.
    let axis = [Vector3::x(), Vector3::y(), Vector3::z()][up];
    let align = UnitQuaternion::rotation_between(&axis, &normal)
        .unwrap_or_else(|| UnitQuaternion::from_axis_angle(&Vector3::x_axis(), PI));
    let turn = UnitQuaternion::from_scaled_axis(normal * rng.random_range(0.0..2.0 * PI));
    turn * align
}

/// Places the boxes: about two thirds on the table, the rest on the wall.
fn place<R: rand::Rng>(
    rng: &mut R,
    n: usize,
    statics: &[StaticBox],
) -> Result<(Vec<Shape>, Vec<Isometry3<f64>>), SimError> {
    let mut placed: Vec<(Shape, Isometry3<f64>)> = Vec::with_capacity(n);
    for i in 0..n {
        let on_wall = i % 3 == 2;
        let mut ok = false;
        for _ in 0..layout::PLACEMENT_ATTEMPTS {
            let shape = layout::random_box(rng);
            let Shape::Box { size } = shape;
            let up = rng.random_range(0..3usize);
            let half = 0.5 * size[up];
            let pose = if on_wall {
                let rot = resting_rotation(rng, up, Vector3::z());
                let c = Vector3::new(
                    rng.random_range(-HALF_WIDTH..HALF_WIDTH),
                    rng.random_range(-0.45..TABLE_Y - 0.2),
                    WALL_Z - half - REST_GAP,
                );
                Isometry3::from_parts(Translation3::from(c), rot)
            } else {
                let rot = resting_rotation(rng, up, Vector3::y());
                let c = Vector3::new(
                    rng.random_range(-HALF_WIDTH..HALF_WIDTH),
                    TABLE_Y - half - REST_GAP,
                    rng.random_range(TABLE_Z.0..TABLE_Z.1),
                );
                Isometry3::from_parts(Translation3::from(c), rot)
            };
            // Resting on the table or the wall: no clearance from the
            // statics, the usual one from the other boxes.
            if layout::is_free(&shape, &pose, statics, [], 0.0)
                && layout::is_free(
                    &shape,
                    &pose,
                    &[],
                    placed.iter().copied(),
                    layout::PLACEMENT_CLEARANCE,
                )
            {
                placed.push((shape, pose));
                ok = true;
                break;
            }
        }
        if !ok {
            return Err(SimError::Placement {
                boxes: n,
                placed: placed.len(),
                attempts: layout::PLACEMENT_ATTEMPTS,
            });
        }
    }
    Ok(placed.into_iter().unzip())
}

/// Simulates a *handheld* scene for `cfg` at `times` (see the module
/// docs). Deterministic for `rng`'s state.
pub fn simulate<R: rand::Rng>(
    rng: &mut R,
    cfg: &SimConfig,
    times: &[f64],
) -> Result<Handheld, SimError> {
    let statics = set();
    let (shapes, world) = place(rng, cfg.boxes, &statics)?;
    let centroid = world
        .iter()
        .map(|p| p.translation.vector)
        .sum::<Vector3<f64>>()
        / world.len().max(1) as f64;
    let duration = times.last().copied().unwrap_or(0.0);
    let speed = rng.random_range(SPEED_RANGE.0..SPEED_RANGE.1);
    let angular = rng.random_range(ANGULAR_RANGE.0..ANGULAR_RANGE.1);
    let mut hand = Hand {
        start: Vector3::new(
            rng.random_range(-0.1..0.1),
            rng.random_range(-0.15..0.0),
            rng.random_range(-0.1..0.1),
        ),
        target: centroid,
        wander: Wave::random(rng, 3, WANDER, (0.1, 0.4)),
        look: Wave::random(rng, 3, [0.3, 0.15, 0.2], (0.15, 0.5)),
        roll: Wave::random(rng, 2, [0.08, 0.0, 0.0], (0.1, 0.4)),
        tremor: Wave::random(rng, 3, [TREMOR.0; 3], TREMOR.1),
        shake: Wave::random(rng, 2, [SHAKE.1; 3], (4.0, 7.0)),
        pauses: Windows::random(rng, duration, PAUSE_INTERVAL, (0.4, 1.0), 0.2),
        shakes: Windows::random(rng, duration, 3.0, (0.1, SHAKE.0), 0.08),
        gain: (1.0, 1.0),
    };
    let warped = warp(times, &hand.pauses);
    // Scale the wanders so that the typical (median, over the frames that
    // move) speed and angular speed are the ones drawn: a few fixed-point
    // steps (speed is linear in the position gain; the angular speed
    // mostly follows the target's wander).
    let moving: Vec<bool> = (1..times.len())
        .map(|f| hand.pauses.level(0.5 * (times[f - 1] + times[f])) < 0.5)
        .collect();
    if moving.iter().any(|&m| m) {
        for _ in 0..8 {
            let (v, w) = speeds(times, &hand.poses(times, &warped));
            let pick = |x: &[f64]| -> Vec<f64> {
                x.iter()
                    .zip(&moving)
                    .filter(|(_, m)| **m)
                    .map(|(a, _)| *a)
                    .collect()
            };
            let (mv, mw) = (median(&pick(&v)), median(&pick(&w)));
            if mv > 0.0 {
                hand.gain.0 = (hand.gain.0 * speed / mv).clamp(0.05, 3.0);
            }
            if mw > 0.0 {
                hand.gain.1 = (hand.gain.1 * angular / mw).clamp(0.05, 4.0);
            }
        }
    }
    let camera = hand.poses(times, &warped);
    Ok(Handheld {
        shapes,
        world,
        statics,
        camera,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn look_at_keeps_the_target_on_the_optical_axis() {
        let p = Vector3::new(0.1, -0.2, 0.0);
        let q = Vector3::new(-0.3, 0.3, 1.5);
        let r = look_at(&p, &q);
        let in_cam = r.inverse() * (q - p);
        assert!(in_cam.x.abs() < 1e-12 && in_cam.y.abs() < 1e-12 && in_cam.z > 0.0);
        // Image down stays world down-ish (no roll).
        let down = r * Vector3::y();
        assert!(down.y > 0.9, "{down}");
        assert!(look_at(&Vector3::zeros(), &Vector3::z()).angle() < 1e-12);
    }

    #[test]
    fn windows_ramp_up_hold_and_ramp_down() {
        let w = Windows {
            spans: vec![(1.0, 2.0)],
            ramp: 0.2,
        };
        assert_eq!(w.level(0.5), 0.0);
        assert_eq!(w.level(1.5), 1.0);
        assert!((w.level(0.9) - 0.5).abs() < 1e-12);
        assert!((w.level(2.1) - 0.5).abs() < 1e-12);
        assert_eq!(w.level(2.3), 0.0);
    }
}
