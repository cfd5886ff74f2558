//! The rigid-body process model: a damped velocity random walk per box, and
//! the two-state Markov chain of per-pixel occlusion.
//!
//! Defaults are the defaults of the authors' later published tracker (their
//! public C++ depth-tracking code): per step of 1/30 s,
//! `v' = 0.8·v + σ⊙w`, `pose' = pose + v'` with σ = 2.5 mm per translation
//! axis and 0.02 rad per rotation axis; the rotation acts as a rotation
//! vector about the object's centre ([`crate::pose::apply_delta`]).
//!
//! **Other frame intervals.** Velocity is kept per second. For an interval
//! `dt = k · nominal_dt` the damping becomes `0.8^k` and the velocity kick's
//! standard deviation scales with `√k` (a random walk's variance grows
//! linearly in time); the pose moves by `v'·dt`. At `k = 1` this is exactly
//! the published per-step law.

use nalgebra::{Isometry3, Vector6};

use crate::pose::apply_delta;

/// Noise coordinates per box: x, y, z, rx, ry, rz (in this order).
pub const NOISE_PER_BODY: usize = 6;

/// Error for impossible parameter values.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {reason}")]
pub struct ParamError {
    /// Which parameter.
    pub field: &'static str,
    /// The command-line flag that sets it, where one does (e.g.
    /// `p-occlude` for `occlusion.p_occ_given_vis`).
    pub flag: Option<&'static str>,
    /// What is wrong.
    pub reason: String,
}

impl ParamError {
    /// The error with the flag that sets its parameter.
    pub fn with_flag(self, flag: &'static str) -> Self {
        ParamError {
            flag: Some(flag),
            ..self
        }
    }
}

pub(crate) fn check(field: &'static str, v: f64, ok: bool, what: &str) -> Result<(), ParamError> {
    if v.is_finite() && ok {
        Ok(())
    } else {
        Err(ParamError {
            field,
            flag: None,
            reason: format!("must be {what}, got {v}"),
        })
    }
}

/// Parameters of the damped velocity random walk.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProcessConfig {
    /// Velocity kept per nominal step (published default 0.8).
    pub damping_per_step: f64,
    /// Std. dev. of the per-step displacement kick per axis, metres
    /// (published default 0.0025).
    pub sigma_translation: f64,
    /// Std. dev. of the per-step rotation kick per axis, radians
    /// (published default 0.02).
    pub sigma_rotation: f64,
    /// The step the constants refer to, seconds (1/30).
    pub nominal_dt: f64,
    /// The camera's own motion (`--camera-motion on`): one shared 6-DOF
    /// body sampled before the boxes that moves every box about the camera
    /// origin ([`CameraProcess`]); `None` (the default): a still camera,
    /// every box on its own.
    pub camera: Option<CameraProcess>,
}

impl Default for ProcessConfig {
    fn default() -> Self {
        ProcessConfig {
            damping_per_step: 0.8,
            sigma_translation: 0.0025,
            sigma_rotation: 0.02,
            nominal_dt: 1.0 / 30.0,
            camera: None,
        }
    }
}

/// The process model of a moving camera: a damped velocity random walk
/// like a box's (`v' = a·v + σ⊙w` per nominal step, the same scaling with
/// the frame interval, [`ProcessConfig::step`]), whose pose increment ΔC
/// moves every box about the camera origin: `box' = ΔC · box` (the
/// camera-from-object poses of a static scene seen by a camera moving by
/// C are C⁻¹·box).
///
/// The default ([`CameraProcess::HANDHELD`]) keeps the authors' damping
/// (0.8 per 1/30 s) and sets σ so that the velocity's stationary spread,
/// σ/√(1 − a²) per axis, is a hand-held camera's typical speed: 0.35 m/s
/// and 60°/s in norm (the middle of 0.2–0.5 m/s and 30–90°/s), i.e.
/// 0.2 m/s and 35°/s per axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraProcess {
    /// Velocity kept per nominal step.
    pub damping_per_step: f64,
    /// Std. dev. of the per-step displacement kick per axis, metres.
    pub sigma_translation: f64,
    /// Std. dev. of the per-step rotation kick per axis, radians (about
    /// the camera origin: at 1.5 m, 0.01 rad moves a box by 15 mm).
    pub sigma_rotation: f64,
}

impl CameraProcess {
    /// A hand-held camera (see the type's docs): damping 0.8,
    /// σ = 0.6 · 0.35/√3 m/s · 1/30 s ≈ 4.0 mm and
    /// 0.6 · 60°/√3 /s · 1/30 s ≈ 0.0121 rad per axis per step.
    pub const HANDHELD: CameraProcess = CameraProcess {
        damping_per_step: 0.8,
        sigma_translation: 0.6 * 0.35 / 1.732_050_807_568_877_2 / 30.0,
        sigma_rotation: 0.6 * (60.0 * std::f64::consts::PI / 180.0)
            / 1.732_050_807_568_877_2
            / 30.0,
    };

    /// Checks every field.
    pub fn validate(&self) -> Result<(), ParamError> {
        let d = self.damping_per_step;
        check(
            "camera.damping_per_step",
            d,
            (0.0..=1.0).contains(&d),
            "in [0, 1]",
        )?;
        let s = self.sigma_translation;
        check("camera.sigma_translation", s, s >= 0.0, "≥ 0")?;
        let s = self.sigma_rotation;
        check("camera.sigma_rotation", s, s >= 0.0, "≥ 0")
    }

    /// As a box process at the nominal interval `nominal_dt` (for its
    /// [`ProcessConfig::step`]).
    pub fn as_process(&self, nominal_dt: f64) -> ProcessConfig {
        ProcessConfig {
            damping_per_step: self.damping_per_step,
            sigma_translation: self.sigma_translation,
            sigma_rotation: self.sigma_rotation,
            nominal_dt,
            camera: None,
        }
    }
}

/// `--camera-motion`: whether the tracker samples the camera's motion as
/// one block shared by every box ([`ProcessConfig::camera`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CameraMotion {
    /// A still camera (the default): each box moves on its own.
    #[default]
    Off,
    /// A moving camera: [`CameraProcess::HANDHELD`].
    On,
}

impl CameraMotion {
    /// The flag's value: `on` or `off`.
    pub fn name(self) -> &'static str {
        match self {
            CameraMotion::Off => "off",
            CameraMotion::On => "on",
        }
    }

    /// The camera process it stands for.
    pub fn process(self) -> Option<CameraProcess> {
        match self {
            CameraMotion::Off => None,
            CameraMotion::On => Some(CameraProcess::HANDHELD),
        }
    }

    /// The setting of `process` (`On` for any camera process).
    pub fn of(process: &ProcessConfig) -> CameraMotion {
        match process.camera {
            None => CameraMotion::Off,
            Some(_) => CameraMotion::On,
        }
    }
}

impl std::fmt::Display for CameraMotion {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for CameraMotion {
    type Err = ParamError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim() {
            "on" => Ok(CameraMotion::On),
            "off" => Ok(CameraMotion::Off),
            _ => Err(ParamError {
                field: "camera-motion",
                flag: None,
                reason: format!("unknown value {s:?} (expected on or off)"),
            }),
        }
    }
}

/// The process models a user can pick (`--process`): named presets of
/// [`ProcessConfig`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ProcessModel {
    /// The authors' later published tracker (the default):
    /// `v' = 0.8·v + σ⊙w`, σ = 2.5 mm and 0.02 rad per step.
    #[default]
    Damped,
    /// The paper era (ICRA 2015): an integrated Wiener process whose
    /// velocity damping (1000 s⁻¹) resets the velocity every frame, so each
    /// frame is an independent pose kick of about 2.7 mm and 0.041 rad per
    /// axis ([`ProcessConfig::paper`]).
    Paper,
}

impl ProcessModel {
    /// Every model, in flag order.
    pub const ALL: [ProcessModel; 2] = [ProcessModel::Damped, ProcessModel::Paper];

    /// The name used in flags and files.
    pub fn name(self) -> &'static str {
        match self {
            ProcessModel::Damped => "damped",
            ProcessModel::Paper => "paper",
        }
    }

    /// The model called `name`, if any.
    pub fn from_name(name: &str) -> Option<ProcessModel> {
        Self::ALL.into_iter().find(|m| m.name() == name)
    }

    /// Its parameters, with both noise standard deviations multiplied by
    /// `noise_scale`.
    pub fn config(self, noise_scale: f64) -> ProcessConfig {
        let base = match self {
            ProcessModel::Damped => ProcessConfig::default(),
            ProcessModel::Paper => ProcessConfig::paper(),
        };
        base.scaled(noise_scale)
    }
}

impl std::fmt::Display for ProcessModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for ProcessModel {
    type Err = ParamError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        ProcessModel::from_name(s.trim()).ok_or_else(|| ParamError {
            field: "process",
            flag: None,
            reason: format!("unknown process model {s:?} (expected damped or paper)"),
        })
    }
}

impl ProcessConfig {
    /// Checks every field is finite and in range.
    pub fn validate(&self) -> Result<(), ParamError> {
        let d = self.damping_per_step;
        check(
            "process.damping_per_step",
            d,
            (0.0..=1.0).contains(&d),
            "in [0, 1]",
        )?;
        let s = self.sigma_translation;
        check("process.sigma_translation", s, s >= 0.0, "≥ 0")?;
        let s = self.sigma_rotation;
        check("process.sigma_rotation", s, s >= 0.0, "≥ 0")?;
        let t = self.nominal_dt;
        check("process.nominal_dt", t, t > 0.0, "> 0")?;
        match &self.camera {
            Some(c) => c.validate(),
            None => Ok(()),
        }
    }

    /// The paper-era model as a per-frame law: no velocity carried over
    /// (damping 0) and a pose kick of 2.7 mm and 0.041 rad per axis per
    /// 1/30 s, what the authors' integrated damped Wiener process
    /// (damping 1000 s⁻¹, acceleration sigmas 2.0 and 30.0) amounts to per
    /// frame. At other intervals the kick scales as for every
    /// [`ProcessConfig`] ([`ProcessConfig::step`]), not as a Wiener process.
    pub fn paper() -> Self {
        ProcessConfig {
            damping_per_step: 0.0,
            sigma_translation: 0.0027,
            sigma_rotation: 0.041,
            nominal_dt: 1.0 / 30.0,
            camera: None,
        }
    }

    /// This model with both noise standard deviations multiplied by `s`.
    pub fn scaled(&self, s: f64) -> Self {
        ProcessConfig {
            sigma_translation: self.sigma_translation * s,
            sigma_rotation: self.sigma_rotation * s,
            ..*self
        }
    }

    /// The per-interval coefficients for an interval `dt` (seconds, ≥ 0).
    pub fn step(&self, dt: f64) -> ProcessStep {
        let k = (dt / self.nominal_dt).max(0.0);
        let damping = self.damping_per_step.powf(k);
        let kick = k.sqrt() / self.nominal_dt;
        ProcessStep {
            dt,
            damping,
            sigma: Vector6::new(
                self.sigma_translation * kick,
                self.sigma_translation * kick,
                self.sigma_translation * kick,
                self.sigma_rotation * kick,
                self.sigma_rotation * kick,
                self.sigma_rotation * kick,
            ),
        }
    }
}

/// How joint coordinates move from frame to frame (`--joint-process`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum JointProcess {
    /// An independent Wiener process per coordinate, `q' = q + σ·√dt·w`:
    /// the authors' robot tracker (the paper's), and the default.
    #[default]
    Wiener,
    /// A damped velocity per coordinate, as the boxes have:
    /// `v' = a·v + σ·√dt·w/dt`, `q' = q + v'·dt`, with `a` the damping per
    /// 1/30 s; the fresh noise moves a coordinate as far per frame as the
    /// Wiener step, and the velocity carries a joint's motion on. It
    /// halved the arm-joint and palm errors of the Wiener process on
    /// simulated sinusoidal and point-to-point arm motion, but not yet the
    /// default (see `docs/robots.md`).
    Velocity,
}

impl JointProcess {
    /// Every kind, in flag order.
    pub const ALL: [JointProcess; 2] = [JointProcess::Wiener, JointProcess::Velocity];

    /// The name used in flags and files.
    pub fn name(self) -> &'static str {
        match self {
            JointProcess::Wiener => "wiener",
            JointProcess::Velocity => "velocity",
        }
    }

    /// The default σ of rotational coordinates for this process, rad/√s:
    /// the authors' 0.2 for the Wiener process, 0.07 for the damped
    /// velocity (whose carried velocity adds to the fresh kick; 0.07 was
    /// the best of 0.07, 0.1 and 0.2 measured).
    pub fn default_sigma(self) -> f64 {
        match self {
            JointProcess::Wiener => 0.2,
            JointProcess::Velocity => 0.07,
        }
    }
}

impl std::fmt::Display for JointProcess {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for JointProcess {
    type Err = ParamError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let s = s.trim();
        Self::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| ParamError {
                field: "joint-process",
                flag: None,
                reason: format!("unknown joint process {s:?} (expected wiener or velocity)"),
            })
    }
}

/// The process model of joint coordinates ([`JointProcess`]): by default
/// the authors' independent Wiener process per coordinate,
/// `q' = q + σ·√dt·w` (variance `dt·σ²`), or a damped velocity per
/// coordinate (σ = 0.07 rad/√s by default); either kept inside the joint
/// limits by **reflection** at the limits (see
/// [`crate::articulated::reflect`]), the velocity reversed with the
/// coordinate.
///
/// σ = 0.2 rad/√s for rotational coordinates is the authors' value for
/// every arm and hand joint of their robot tracker (≈ 0.036 rad ≈ 2.1° per
/// frame at 30 Hz). The linear σ (prismatic joints and the translation of
/// free joints) is ours: the robots here have none.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointProcessConfig {
    /// σ of rotational coordinates (revolute, continuous, a free joint's
    /// rotation vector), rad/√s.
    pub sigma_angle: f64,
    /// σ of linear coordinates (prismatic, a free joint's translation), m/√s.
    pub sigma_linear: f64,
    /// Wiener or damped velocity.
    pub kind: JointProcess,
    /// [`JointProcess::Velocity`]: the velocity factor per 1/30 s, in
    /// [0, 1] (0.8, the boxes').
    pub damping_per_step: f64,
}

impl Default for JointProcessConfig {
    /// The tracker's default: the authors' Wiener process, σ = 0.2 rad/√s.
    fn default() -> Self {
        JointProcessConfig::of(JointProcess::default())
    }
}

impl JointProcessConfig {
    /// `kind` with its default σ ([`JointProcess::default_sigma`]).
    pub fn of(kind: JointProcess) -> Self {
        JointProcessConfig {
            sigma_angle: kind.default_sigma(),
            sigma_linear: 0.05,
            kind,
            damping_per_step: 0.8,
        }
    }

    /// The authors' Wiener process, σ = 0.2 rad/√s.
    pub fn wiener() -> Self {
        JointProcessConfig::of(JointProcess::Wiener)
    }

    /// Checks both σ are finite and ≥ 0 and the damping is in [0, 1].
    pub fn validate(&self) -> Result<(), ParamError> {
        let a = self.sigma_angle;
        check("joints.sigma_angle", a, a >= 0.0, "≥ 0")?;
        let l = self.sigma_linear;
        check("joints.sigma_linear", l, l >= 0.0, "≥ 0")?;
        let d = self.damping_per_step;
        check(
            "joints.damping_per_step",
            d,
            (0.0..=1.0).contains(&d),
            "in [0, 1]",
        )
    }
}

/// The process coefficients for one frame interval (see [`ProcessConfig::step`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProcessStep {
    /// The interval, seconds.
    pub dt: f64,
    /// Velocity factor `damping_per_step^(dt/nominal_dt)`.
    pub damping: f64,
    /// Velocity kick std. dev. per coordinate, per second.
    pub sigma: Vector6<f64>,
}

/// One rigid body's state: pose and velocity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyState {
    /// Camera-from-object pose.
    pub pose: Isometry3<f64>,
    /// Velocity (m/s for x, y, z; rad/s rotation-vector rate for rx, ry, rz,
    /// camera-frame axes about the object's centre).
    pub velocity: Vector6<f64>,
}

impl BodyState {
    /// A body at rest at `pose`.
    pub fn at_rest(pose: Isometry3<f64>) -> Self {
        BodyState {
            pose,
            velocity: Vector6::zeros(),
        }
    }

    /// This body with velocity `velocity`.
    pub fn with_velocity(self, velocity: Vector6<f64>) -> Self {
        BodyState { velocity, ..self }
    }

    /// Propagates over one interval with the standard-normal noise `w`
    /// (x, y, z, rx, ry, rz): `v' = a·v + σ⊙w`, `pose' = pose ⊕ v'·dt`.
    pub fn propagate(&self, step: &ProcessStep, w: &[f64]) -> BodyState {
        let mut v = self.velocity * step.damping;
        for i in 0..NOISE_PER_BODY {
            v[i] += step.sigma[i] * w[i];
        }
        BodyState {
            pose: apply_delta(&self.pose, &(v * step.dt)),
            velocity: v,
        }
    }
}

/// The per-pixel occlusion chain: two states (visible, occluded).
///
/// Published defaults per 1/30 s: p(occluded | visible) = 0.1,
/// p(occluded | occluded) = 0.7, initial p(occluded) = 0.1 (the stationary
/// probability is 0.25). For `dt = k · nominal_dt` the transition is the
/// k-th matrix power, computed in closed form.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OcclusionConfig {
    /// p(occluded at t+1 | visible at t) per nominal step.
    pub p_occ_given_vis: f64,
    /// p(occluded at t+1 | occluded at t) per nominal step.
    pub p_occ_given_occ: f64,
    /// p(occluded) before the first frame.
    pub initial: f64,
    /// The step the probabilities refer to, seconds (1/30).
    pub nominal_dt: f64,
}

impl Default for OcclusionConfig {
    fn default() -> Self {
        OcclusionConfig {
            p_occ_given_vis: 0.1,
            p_occ_given_occ: 0.7,
            initial: 0.1,
            nominal_dt: 1.0 / 30.0,
        }
    }
}

impl OcclusionConfig {
    /// Checks the probabilities are in range and the chain is not periodic.
    pub fn validate(&self) -> Result<(), ParamError> {
        let a = self.p_occ_given_vis;
        check(
            "occlusion.p_occ_given_vis",
            a,
            (0.0..=1.0).contains(&a),
            "in [0, 1]",
        )
        .map_err(|e| e.with_flag("p-occlude"))?;
        let b = self.p_occ_given_occ;
        check(
            "occlusion.p_occ_given_occ",
            b,
            (0.0..=1.0).contains(&b),
            "in [0, 1]",
        )
        .map_err(|e| e.with_flag("p-stay-occluded"))?;
        let i = self.initial;
        check(
            "occlusion.initial",
            i,
            (0.0..=1.0).contains(&i),
            "in [0, 1]",
        )?;
        let t = self.nominal_dt;
        check("occlusion.nominal_dt", t, t > 0.0, "> 0")?;
        // The second eigenvalue b − a must be > 0 for fractional powers.
        check(
            "occlusion.p_occ_given_occ",
            b,
            b > a,
            "> p_occ_given_vis (a non-oscillating chain)",
        )
        .map_err(|e| e.with_flag("p-stay-occluded"))
    }

    /// `(p(occ | vis), p(occ | occ))` over an interval `dt` (≥ 0).
    pub fn transition(&self, dt: f64) -> (f64, f64) {
        let a = self.p_occ_given_vis;
        let b = self.p_occ_given_occ;
        let k = (dt / self.nominal_dt).max(0.0);
        let stationary = a / (1.0 - b + a);
        let mu = (b - a).powf(k);
        (
            stationary * (1.0 - mu),
            stationary + (1.0 - stationary) * mu,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    #[test]
    fn nominal_step_is_the_published_law() {
        let cfg = ProcessConfig::default();
        let step = cfg.step(1.0 / 30.0);
        assert!((step.damping - 0.8).abs() < 1e-12);
        let s = BodyState {
            pose: Isometry3::from_parts(
                Translation3::new(0.0, 0.0, 1.0),
                UnitQuaternion::identity(),
            ),
            // 1 mm per step along x, expressed per second.
            velocity: Vector6::new(0.03, 0.0, 0.0, 0.0, 0.0, 0.0),
        };
        let w = [1.0, 0.0, -2.0, 0.0, 0.0, 1.0];
        let n = s.propagate(&step, &w);
        // Displacement per step: 0.8·1 mm + 2.5 mm·w.
        let d = n.pose.translation.vector - s.pose.translation.vector;
        assert!(
            (d - Vector3::new(0.0008 + 0.0025, 0.0, -0.005)).norm() < 1e-12,
            "{d}"
        );
        assert!((n.pose.rotation.angle() - 0.02).abs() < 1e-12);
    }

    #[test]
    fn two_half_steps_have_the_variance_of_one() {
        let cfg = ProcessConfig::default();
        let half = cfg.step(0.5 / 30.0);
        let full = cfg.step(1.0 / 30.0);
        // Velocity variance after two half steps from rest: σh²(a_h² + 1).
        let var2 = half.sigma[0].powi(2) * (half.damping.powi(2) + 1.0);
        let var1 = full.sigma[0].powi(2);
        assert!((var2 / var1 - 1.0).abs() < 0.15, "{}", var2 / var1);
        assert!((half.damping * half.damping - full.damping).abs() < 1e-12);
    }

    #[test]
    fn occlusion_chain_powers() {
        let c = OcclusionConfig::default();
        let (a, b) = c.transition(1.0 / 30.0);
        assert!((a - 0.1).abs() < 1e-12 && (b - 0.7).abs() < 1e-12);
        // Two steps = matrix square: p(occ|vis) = 0.9·0.1 + 0.1·0.7.
        let (a2, b2) = c.transition(2.0 / 30.0);
        assert!((a2 - (0.9 * 0.1 + 0.1 * 0.7)).abs() < 1e-12);
        assert!((b2 - (0.3 * 0.1 + 0.7 * 0.7)).abs() < 1e-12);
        let (a0, b0) = c.transition(0.0);
        assert!(a0.abs() < 1e-15 && (b0 - 1.0).abs() < 1e-15);
    }

    #[test]
    fn paper_model_forgets_velocity() {
        let cfg = ProcessModel::Paper.config(1.0);
        let step = cfg.step(1.0 / 30.0);
        let s = BodyState {
            pose: Isometry3::identity(),
            velocity: Vector6::new(1.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        };
        let n = s.propagate(&step, &[1.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        // The old 1 m/s is gone: the displacement is the kick alone.
        assert!((n.pose.translation.vector.x - 0.0027).abs() < 1e-12);
        let half = ProcessModel::Damped.config(0.5);
        assert_eq!(half.sigma_translation, 0.00125);
        assert_eq!(half.sigma_rotation, 0.01);
        assert_eq!("paper".parse::<ProcessModel>(), Ok(ProcessModel::Paper));
        assert_eq!(
            "bogus".parse::<ProcessModel>().unwrap_err().field,
            "process"
        );
    }

    #[test]
    fn camera_motion_parses_and_validates() {
        assert_eq!("on".parse::<CameraMotion>(), Ok(CameraMotion::On));
        assert_eq!("off".parse::<CameraMotion>(), Ok(CameraMotion::Off));
        assert_eq!(
            "yes".parse::<CameraMotion>().unwrap_err().field,
            "camera-motion"
        );
        assert_eq!(
            CameraMotion::of(&ProcessConfig::default()),
            CameraMotion::Off
        );
        let on = ProcessConfig {
            camera: CameraMotion::On.process(),
            ..ProcessConfig::default()
        };
        assert_eq!(CameraMotion::of(&on), CameraMotion::On);
        assert!(on.validate().is_ok());
        // The hand-held camera's stationary speed per axis is what the
        // docs say: 0.35 m/s and 60°/s in norm.
        let c = CameraProcess::HANDHELD;
        let k = (1.0 - c.damping_per_step * c.damping_per_step).sqrt();
        let v = c.sigma_translation / k * 30.0 * 3f64.sqrt();
        let w = (c.sigma_rotation / k * 30.0 * 3f64.sqrt()).to_degrees();
        assert!(
            (v - 0.35).abs() < 1e-9 && (w - 60.0).abs() < 1e-9,
            "{v} {w}"
        );
        let bad = ProcessConfig {
            camera: Some(CameraProcess {
                sigma_rotation: f64::NAN,
                ..c
            }),
            ..ProcessConfig::default()
        };
        assert_eq!(bad.validate().unwrap_err().field, "camera.sigma_rotation");
    }

    #[test]
    fn validation_names_fields() {
        let cfg = ProcessConfig {
            sigma_translation: f64::NAN,
            ..Default::default()
        };
        assert_eq!(
            cfg.validate().unwrap_err().field,
            "process.sigma_translation"
        );
        let occ = OcclusionConfig {
            initial: 1.5,
            ..Default::default()
        };
        assert_eq!(occ.validate().unwrap_err().field, "occlusion.initial");
    }
}
