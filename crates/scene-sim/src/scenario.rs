//! Harder scenes than the default ([`Scenario`]), and the statistics every
//! simulated sequence records about itself ([`SequenceStats`]), so that a
//! tracking result can be read against how fast the boxes moved and how
//! long they were hidden.
//!
//! * **default**: the boxes float independently (sums of sinusoids,
//!   [`crate::motion`]), never colliding and, with
//!   [`SimConfig::min_visible`](crate::SimConfig::min_visible), never hidden
//!   below that fraction.
//! * **crowded**: the boxes stand in two depth layers
//!   ([`CROWDED_DEPTHS`], about 1.05 m and 1.6 m) that sweep sideways past
//!   each other in opposite directions (±[`SWEEP_AMPLITUDE`], peak speed
//!   [`SimConfig::max_speed`](crate::SimConfig::max_speed)), each box
//!   tumbling on its own, so that the near boxes hide the far ones, partly
//!   or fully, for long stretches. The motion is scripted: the visibility
//!   constraint does not apply.
//! * **fast**: the default layout and motion law with speed bursts: for
//!   about half a second at random times (on average every
//!   [`BURST_INTERVAL`] s) each box speeds up along its current motion
//!   until, at the burst's peak, it moves at [`BURST_GAIN`] times the speed
//!   bounds (0.6 m/s and 180°/s with the defaults).
//! * **hidden**: a thin vertical screen ([`SCREEN_WIDTH`] wide,
//!   [`SCREEN_DEPTH`] from the camera; rendered, not tracked) stands in the
//!   middle of the view, and the boxes sweep sideways behind it at three
//!   depths and four heights, each crossing it once at its peak speed at
//!   its own time, fully hidden for up to about a second behind it (longer
//!   when a nearer box passes in front at the same time) and then visible
//!   again; in long sequences they cross again every half period. At most
//!   12 boxes. Scripted like *crowded*.
//! * **handheld**: a still scene (boxes on a table and on the wall behind
//!   it) filmed by a camera moving as a hand holds it, 0.2–0.5 m/s and
//!   30–90°/s typically, with pauses, tremor and shakes, looking at the
//!   boxes ([`crate::handheld`]). Every box moves in the camera's frame,
//!   all by the same rigid motion. Its `stats.ron` also reports the
//!   camera's speeds.

use depth_render::{Camera, Shape};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::RngExt;
use serde::{Deserialize, Serialize};

use crate::layout::{self, StaticBox};
use crate::motion::SmoothSignal;
pub use crate::motion::{BURST_DURATION, BURST_INTERVAL, Bursts, MAX_BOOST};
pub use crate::percentiles::Percentiles;
use crate::visibility::VisibilityCheck;
use crate::{SimConfig, SimError};

/// Depths of the *crowded* scenario's two layers, metres.
pub const CROWDED_DEPTHS: [f64; 2] = [1.05, 1.6];

/// Sideways sweep amplitude of *crowded*, metres.
pub const SWEEP_AMPLITUDE: f64 = 0.17;

/// Peak speed of a *fast* burst, as a multiple of the speed bounds.
pub const BURST_GAIN: f64 = 2.0;

/// Width of the *hidden* scenario's screen, metres.
pub const SCREEN_WIDTH: f64 = 0.12;

/// Distance of the *hidden* scenario's screen from the camera, metres.
pub const SCREEN_DEPTH: f64 = 0.8;

/// Depths at which the *hidden* boxes sweep, metres.
pub const HIDDEN_DEPTHS: [f64; 3] = [1.3, 1.8, 2.3];

/// Heights (camera y, as a fraction of the half-height visible at the
/// box's depth) of the *hidden* boxes' rows.
const HIDDEN_ROWS: [f64; 4] = [-0.6, -0.2, 0.2, 0.6];

/// Sideways sweep amplitude of *hidden*, metres.
const HIDDEN_SWEEP: f64 = 0.4;

/// Which kind of scene to simulate (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Scenario {
    /// Independent smooth motion (the project's original simulator).
    #[default]
    Default,
    /// Two depth layers sweeping past each other.
    Crowded,
    /// The default with speed bursts.
    Fast,
    /// Boxes crossing behind a screen.
    Hidden,
    /// A still scene filmed by a hand-held, moving camera.
    Handheld,
}

impl Scenario {
    /// Every scenario.
    pub const ALL: [Scenario; 5] = [
        Scenario::Default,
        Scenario::Crowded,
        Scenario::Fast,
        Scenario::Hidden,
        Scenario::Handheld,
    ];

    /// Lower-case name, as in flags and `stats.ron`.
    pub fn name(self) -> &'static str {
        match self {
            Scenario::Default => "default",
            Scenario::Crowded => "crowded",
            Scenario::Fast => "fast",
            Scenario::Hidden => "hidden",
            Scenario::Handheld => "handheld",
        }
    }

    /// The scenario of this name, if any.
    pub fn from_name(name: &str) -> Option<Scenario> {
        Scenario::ALL.into_iter().find(|s| s.name() == name)
    }
}

impl std::fmt::Display for Scenario {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A box whose pose is a scripted function of time.
#[derive(Debug, Clone)]
struct Scripted {
    centre: Vector3<f64>,
    /// Sideways sweep: amplitude (m, signed), angular frequency, phase.
    sweep: (f64, f64, f64),
    /// Small vertical drift.
    drift: SmoothSignal,
    /// Tumbling (angular velocity).
    tumble: SmoothSignal,
    rotation: UnitQuaternion<f64>,
}

impl Scripted {
    fn position(&self, t: f64) -> Vector3<f64> {
        let (a, w, p) = self.sweep;
        self.centre
            + Vector3::new(a * (w * t + p).sin(), 0.0, 0.0)
            + Vector3::new(0.0, self.drift.integral(0.0, t).y, 0.0)
    }

    /// Advances the rotation from `t0` to `t1` and returns the pose at `t1`.
    fn step(&mut self, t0: f64, t1: f64) -> Isometry3<f64> {
        let dr = self.tumble.integral(t0, t1);
        self.rotation *= UnitQuaternion::from_scaled_axis(dr);
        self.pose(t1)
    }

    fn pose(&self, t: f64) -> Isometry3<f64> {
        Isometry3::from_parts(Translation3::from(self.position(t)), self.rotation)
    }
}

/// A random box whose circumscribed sphere fits in `diameter` (edges
/// scaled down if needed).
fn box_within<R: rand::Rng>(rng: &mut R, diameter: f64) -> Shape {
    let Shape::Box { size } = layout::random_box(rng);
    let diag = (size[0] * size[0] + size[1] * size[1] + size[2] * size[2]).sqrt();
    let k = (diameter / diag).min(1.0);
    Shape::Box {
        size: [size[0] * k, size[1] * k, size[2] * k],
    }
}

/// Half-width and half-height of the view at depth `z`, metres.
fn half_view(camera: &Camera, z: f64) -> (f64, f64) {
    (
        z * camera.cx.min(camera.width as f64 - 1.0 - camera.cx) / camera.fx,
        z * camera.cy.min(camera.height as f64 - 1.0 - camera.cy) / camera.fy,
    )
}

/// The boxes, the extra statics and the scripted motion of a *crowded* or
/// *hidden* scene; `None` for the other scenarios.
#[allow(clippy::type_complexity)]
pub(crate) fn scripted_motion<R: rand::Rng>(
    rng: &mut R,
    cfg: &SimConfig,
    times: &[f64],
) -> Result<Option<(Vec<Shape>, Vec<StaticBox>, Vec<Vec<Isometry3<f64>>>)>, SimError> {
    let mut boxes = match cfg.scenario {
        Scenario::Crowded => crowded(rng, cfg)?,
        Scenario::Hidden => hidden(rng, cfg, times.last().copied().unwrap_or(0.0))?,
        Scenario::Default | Scenario::Fast | Scenario::Handheld => return Ok(None),
    };
    let statics = match cfg.scenario {
        Scenario::Hidden => vec![StaticBox {
            shape: Shape::Box {
                size: [
                    SCREEN_WIDTH,
                    2.0 * half_view(&cfg.camera, SCREEN_DEPTH).1 + 1.0,
                    0.02,
                ],
            },
            pose: Isometry3::translation(0.0, 0.0, SCREEN_DEPTH),
        }],
        _ => Vec::new(),
    };
    let shapes: Vec<Shape> = boxes.iter().map(|(s, _)| *s).collect();
    let mut poses = Vec::with_capacity(times.len());
    poses.push(boxes.iter().map(|(_, b)| b.pose(times[0])).collect());
    for f in 1..times.len() {
        poses.push(
            boxes
                .iter_mut()
                .map(|(_, b)| b.step(times[f - 1], times[f]))
                .collect(),
        );
    }
    Ok(Some((shapes, statics, poses)))
}

/// Two layers in a grid each, sweeping in opposite directions.
fn crowded<R: rand::Rng>(rng: &mut R, cfg: &SimConfig) -> Result<Vec<(Shape, Scripted)>, SimError> {
    let n = cfg.boxes;
    let per_layer = [n / 2, n - n / 2];
    let omega = if SWEEP_AMPLITUDE > 0.0 {
        cfg.max_speed / SWEEP_AMPLITUDE
    } else {
        0.0
    };
    let phase = rng.random_range(0.0..2.0 * std::f64::consts::PI);
    let mut out = Vec::with_capacity(n);
    for (layer, (&z, &k)) in CROWDED_DEPTHS.iter().zip(&per_layer).enumerate() {
        if k == 0 {
            continue;
        }
        let (hw, hh) = half_view(&cfg.camera, z);
        let cols = ((k as f64 * 1.5).sqrt().ceil() as usize).clamp(1, k);
        let rows = k.div_ceil(cols);
        let (cw, ch) = (1.6 * hw / cols as f64, 1.6 * hh / rows as f64);
        // Boxes of one layer move together; their spheres must not touch.
        let diameter = 0.95 * cw.min(ch).min(layer_gap());
        if diameter < 2.0 * layout::EDGE_RANGE.0 {
            return Err(SimError::invalid(
                "boxes",
                format!(
                    "{n} boxes do not fit in the crowded scenario's two layers at this camera; use fewer"
                ),
            ));
        }
        let dir = if layer == 0 { 1.0 } else { -1.0 };
        for j in 0..k {
            let (c, r) = (j % cols, j / cols);
            let centre = Vector3::new(
                -0.8 * hw + (c as f64 + 0.5) * cw,
                -0.8 * hh + (r as f64 + 0.5) * ch,
                z,
            );
            out.push((
                box_within(rng, diameter),
                Scripted {
                    centre,
                    sweep: (dir * SWEEP_AMPLITUDE, omega, phase),
                    drift: SmoothSignal::random(rng, 0.02),
                    tumble: SmoothSignal::random(rng, cfg.max_angular_speed),
                    rotation: layout::random_rotation(rng),
                },
            ));
        }
    }
    Ok(out)
}

/// The depth gap between the crowded layers bounds a box's size too.
fn layer_gap() -> f64 {
    CROWDED_DEPTHS[1] - CROWDED_DEPTHS[0]
}

/// Boxes in rows at three depths, each crossing behind the screen once.
fn hidden<R: rand::Rng>(
    rng: &mut R,
    cfg: &SimConfig,
    duration: f64,
) -> Result<Vec<(Shape, Scripted)>, SimError> {
    let slots = HIDDEN_DEPTHS.len() * HIDDEN_ROWS.len();
    if cfg.boxes > slots {
        return Err(SimError::invalid(
            "boxes",
            format!("the hidden scenario has room for at most {slots} boxes"),
        ));
    }
    let omega = cfg.max_speed / HIDDEN_SWEEP;
    let n = cfg.boxes;
    // The first crossings are spread over the part of the first half
    // period in which every box starts well to the side of the screen
    // (|x(0)| ≥ 0.75 of the sweep); later ones follow every half period.
    let _ = duration;
    let (first, last) = if omega > 0.0 {
        (
            0.75f64.asin() / omega,
            (std::f64::consts::PI - 0.75f64.asin()) / omega,
        )
    } else {
        (0.0, 0.0)
    };
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let (d, r) = (i % HIDDEN_DEPTHS.len(), i / HIDDEN_DEPTHS.len());
        let z = HIDDEN_DEPTHS[d];
        let (_, hh) = half_view(&cfg.camera, z);
        let row_gap = 0.4 * hh;
        let t_cross = first + (i as f64 + 0.5) / n as f64 * (last - first);
        let dir = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
        out.push((
            box_within(rng, 0.95 * row_gap.min(0.3)),
            Scripted {
                centre: Vector3::new(0.0, HIDDEN_ROWS[r] * hh, z),
                sweep: (dir * HIDDEN_SWEEP, omega, -omega * t_cross),
                drift: SmoothSignal::random(rng, 0.01),
                tumble: SmoothSignal::random(rng, 0.5 * cfg.max_angular_speed),
                rotation: layout::random_rotation(rng),
            },
        ));
    }
    Ok(out)
}

/// What one box did in a sequence.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BoxStats {
    /// The object's name in the sequence (`box0`, …).
    pub name: String,
    /// Centre speed between frames, m/s.
    pub speed_mps: Percentiles,
    /// Angular speed between frames, degrees per second.
    pub angular_speed_dps: Percentiles,
    /// Smallest visible fraction over the frames.
    pub visible_min: f64,
    /// Mean visible fraction.
    pub visible_mean: f64,
    /// Frames in which less than 30 % of the box is visible.
    pub frames_below_30: usize,
    /// Frames in which less than 1 % is visible (hidden).
    pub frames_hidden: usize,
    /// The longest run of hidden frames, seconds (frames × frame interval).
    pub longest_hidden_s: f64,
}

/// The statistics a simulated sequence records about itself
/// (`stats.ron` beside `sequence.ron`). Visible fraction = the pixels of
/// the box that are seen over the pixels of its whole silhouette (in the
/// image or not), measured on the camera downsampled as in
/// [`crate::visibility`], with every box and static rendered.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SequenceStats {
    /// The scenario simulated.
    pub scenario: Scenario,
    /// Frames.
    pub frames: usize,
    /// Speed over every box and frame, m/s.
    pub speed_mps: Percentiles,
    /// Angular speed over every box and frame, degrees per second.
    pub angular_speed_dps: Percentiles,
    /// Share of box-frames less than 30 % visible.
    pub share_below_30: f64,
    /// Per box.
    pub boxes: Vec<BoxStats>,
    /// The camera's speed between frames, m/s (*handheld* only; absent
    /// for a still camera).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera_speed_mps: Option<Percentiles>,
    /// The camera's angular speed between frames, degrees per second
    /// (*handheld* only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera_angular_speed_dps: Option<Percentiles>,
}

/// Measures `poses` (`[frame][box]`, at `times`) of `shapes` among
/// `statics` seen by `camera`.
pub fn measure(
    scenario: Scenario,
    camera: &Camera,
    shapes: &[Shape],
    statics: &[StaticBox],
    times: &[f64],
    poses: &[Vec<Isometry3<f64>>],
) -> Result<SequenceStats, SimError> {
    measure_seen(scenario, camera, shapes, statics, None, times, poses)
}

/// [`measure`] for a moving camera too: with `views` (camera-from-world of
/// each frame) the statics' poses are world poses, seen as `views[f] ·
/// pose` in frame `f`, and the camera's own speeds are reported
/// ([`SequenceStats::camera_speed_mps`]).
pub fn measure_seen(
    scenario: Scenario,
    camera: &Camera,
    shapes: &[Shape],
    statics: &[StaticBox],
    views: Option<&[Isometry3<f64>]>,
    times: &[f64],
    poses: &[Vec<Isometry3<f64>>],
) -> Result<SequenceStats, SimError> {
    let mut check =
        VisibilityCheck::reduced(camera).map_err(|e| SimError::Render(e.to_string()))?;
    let n = shapes.len();
    let frames = poses.len();
    let fixed = layout::posed(statics);
    let mut visible = vec![Vec::with_capacity(frames); n];
    for (f, row) in poses.iter().enumerate() {
        let scene: Vec<(Shape, Isometry3<f64>)> =
            shapes.iter().copied().zip(row.iter().copied()).collect();
        let seen: Vec<_> = match views {
            Some(v) => fixed.iter().map(|(s, p)| (*s, v[f] * p)).collect(),
            None => fixed.clone(),
        };
        for (v, x) in visible.iter_mut().zip(check.fractions(&scene, &seen)) {
            v.push(x);
        }
    }
    let (camera_speed_mps, camera_angular_speed_dps) = match views {
        Some(v) => {
            let centres: Vec<Isometry3<f64>> = v.iter().map(|c| c.inverse()).collect();
            let (sv, sw) = crate::handheld::speeds(times, &centres);
            (Some(Percentiles::of(&sv)), Some(Percentiles::of(&sw)))
        }
        None => (None, None),
    };
    let mut all_v = Vec::new();
    let mut all_w = Vec::new();
    let mut boxes = Vec::with_capacity(n);
    let dt = if times.len() > 1 {
        (times[times.len() - 1] - times[0]) / (times.len() - 1) as f64
    } else {
        0.0
    };
    for i in 0..n {
        let mut v = Vec::new();
        let mut w = Vec::new();
        for f in 1..frames {
            let h = times[f] - times[f - 1];
            if h > 0.0 {
                let (a, b) = (poses[f - 1][i], poses[f][i]);
                v.push((b.translation.vector - a.translation.vector).norm() / h);
                w.push(a.rotation.angle_to(&b.rotation).to_degrees() / h);
            }
        }
        let vis = &visible[i];
        let (mut longest, mut run) = (0usize, 0usize);
        for &x in vis {
            run = if x < 0.01 { run + 1 } else { 0 };
            longest = longest.max(run);
        }
        boxes.push(BoxStats {
            name: format!("box{i}"),
            speed_mps: Percentiles::of(&v),
            angular_speed_dps: Percentiles::of(&w),
            visible_min: vis.iter().copied().fold(f64::INFINITY, f64::min),
            visible_mean: vis.iter().sum::<f64>() / vis.len().max(1) as f64,
            frames_below_30: vis.iter().filter(|&&x| x < 0.3).count(),
            frames_hidden: vis.iter().filter(|&&x| x < 0.01).count(),
            longest_hidden_s: longest as f64 * dt,
        });
        all_v.extend(v);
        all_w.extend(w);
    }
    let below: usize = boxes.iter().map(|b| b.frames_below_30).sum();
    Ok(SequenceStats {
        scenario,
        frames,
        speed_mps: Percentiles::of(&all_v),
        angular_speed_dps: Percentiles::of(&all_w),
        share_below_30: below as f64 / (n * frames).max(1) as f64,
        boxes,
        camera_speed_mps,
        camera_angular_speed_dps,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_are_nearest_rank() {
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        let p = Percentiles::of(&v);
        assert_eq!((p.p50, p.p90, p.p99, p.max), (50.0, 90.0, 99.0, 100.0));
        assert_eq!(Percentiles::of(&[]), Percentiles::default());
    }

    #[test]
    fn names_parse_back() {
        for s in Scenario::ALL {
            assert_eq!(Scenario::from_name(s.name()), Some(s));
        }
        assert_eq!(Scenario::from_name("busy"), None);
    }
}
