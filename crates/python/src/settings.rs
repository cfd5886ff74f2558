//! The tracker's settings as keyword arguments: one keyword per flag of
//! `cpf-tracker track` (the flag without its dashes, `-` as `_`), turned
//! into the same [`TrackConfig`] the CLI builds for those flags (this
//! mirrors `track_cmd::run` and its flag structs line by line; the pytest
//! suite checks that the tracks agree with the CLI's).

use cpf::{BlockOrder, Criterion, Scheme};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict};
use tracker::acquire::InitMode;
use tracker::depth_model::ModelSettings;
use tracker::fine::{FineConfig, FineMode};
use tracker::process::{CameraMotion, JointProcess, ProcessModel};
use tracker::recovery::{RecoveryConfig, SearchMethod};
use tracker::track::{BlockKind, FilterKind, ScoringKind, TrackConfig};

use crate::convert::value_error;

/// Every keyword [`Settings::from_kwargs`] accepts.
pub const NAMES: &[&str] = &[
    "filter",
    "blocks",
    "evals",
    "scheme",
    "resample_when",
    "order",
    "process",
    "noise_scale",
    "p_occlude",
    "p_stay_occluded",
    "joint_sigma",
    "joint_process",
    "pixel_sigma",
    "pixel_sigma_quad",
    "tail_weight",
    "fine",
    "fine_downsample",
    "fine_weight",
    "fine_max_area",
    "recover",
    "recover_below",
    "recover_after",
    "recover_found",
    "recover_sigmas",
    "recover_min_pixels",
    "recover_spread_mm",
    "recover_spread_deg",
    "recover_max_spread_mm",
    "recover_max_spread_deg",
    "recover_margin_mm",
    "recover_region_share",
    "recover_widen",
    "recover_hidden",
    "recover_max_speed",
    "recover_search",
    "camera_motion",
    "init",
    "paper",
    "init_iterations",
    "metrics_from",
    "downsample",
    "renderer",
    "likelihood",
    "seed",
];

/// `--renderer`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum RendererArg {
    Auto,
    Cpu,
    Wgpu,
}

/// `--likelihood`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum LikelihoodArg {
    Incremental,
    Full,
}

/// The recovery flags, with the CLI's defaults.
#[derive(Debug, Clone, Copy)]
struct RecoveryArgs {
    recover: bool,
    recover_below: f64,
    recover_after: usize,
    recover_found: f64,
    recover_sigmas: f64,
    recover_min_pixels: usize,
    recover_spread_mm: f64,
    recover_spread_deg: f64,
    recover_max_spread_mm: f64,
    recover_max_spread_deg: f64,
    recover_margin_mm: f64,
    recover_region_share: f64,
    recover_widen: bool,
    recover_hidden: bool,
    recover_max_speed: f64,
    recover_search: SearchMethod,
}

/// Radians as degrees, rounded to 1e-9 (the CLI's `--help` defaults).
fn degrees(rad: f64) -> f64 {
    (rad.to_degrees() * 1e9).round() / 1e9
}

/// Metres as millimetres, rounded to 1e-9 (the CLI's `--help` defaults).
fn millis(m: f64) -> f64 {
    (m * 1e12).round() / 1e9
}

impl Default for RecoveryArgs {
    /// The CLI's defaults, exactly as its flags give them (the mm and
    /// degree defaults are rounded as the CLI rounds them).
    fn default() -> Self {
        let d = RecoveryConfig::default();
        RecoveryArgs {
            recover: false,
            recover_below: d.lost_below,
            recover_after: d.lost_after,
            recover_found: d.found_above,
            recover_sigmas: d.agree_sigmas,
            recover_min_pixels: d.min_pixels,
            recover_spread_mm: millis(d.spread_translation),
            recover_spread_deg: degrees(d.spread_rotation),
            recover_max_spread_mm: millis(d.max_spread_translation),
            recover_max_spread_deg: degrees(d.max_spread_rotation),
            recover_margin_mm: millis(d.foreground_margin),
            recover_region_share: d.region_share,
            recover_widen: false,
            recover_hidden: true,
            recover_max_speed: d.max_speed,
            recover_search: d.search,
        }
    }
}

impl RecoveryArgs {
    /// `RecoveryArgs::config` of the CLI.
    fn config(&self) -> RecoveryConfig {
        RecoveryConfig {
            enabled: self.recover,
            agree_sigmas: self.recover_sigmas,
            min_pixels: self.recover_min_pixels,
            lost_below: self.recover_below,
            lost_after: self.recover_after,
            found_above: self.recover_found,
            spread_translation: self.recover_spread_mm * 1e-3,
            spread_rotation: self.recover_spread_deg.to_radians(),
            max_spread_translation: self.recover_max_spread_mm * 1e-3,
            max_spread_rotation: self.recover_max_spread_deg.to_radians(),
            foreground_margin: self.recover_margin_mm * 1e-3,
            region_share: self.recover_region_share,
            widen: self.recover_widen,
            search_hidden: self.recover_hidden,
            max_speed: self.recover_max_speed,
            search: self.recover_search,
        }
    }
}

/// The settings given (unset ones take the CLI's defaults).
#[derive(Debug, Clone)]
pub struct Settings {
    filter: FilterKind,
    blocks: BlockKind,
    evals: usize,
    scheme: Option<Scheme>,
    resample_when: Option<Criterion>,
    order: Option<BlockOrder>,
    process: Option<ProcessModel>,
    noise_scale: Option<f64>,
    p_occlude: Option<f64>,
    p_stay_occluded: Option<f64>,
    joint_sigma: Option<f64>,
    joint_process: Option<JointProcess>,
    pixel_sigma: Option<f64>,
    pixel_sigma_quad: Option<f64>,
    tail_weight: Option<f64>,
    fine: FineConfig,
    recovery: RecoveryArgs,
    camera_motion: CameraMotion,
    init: InitMode,
    paper: bool,
    init_iterations: Option<usize>,
    /// Score only the frames from this index on ([`crate::track`]).
    pub metrics_from: usize,
    downsample: u32,
    renderer: RendererArg,
    likelihood: Option<LikelihoodArg>,
    seed: u64,
}

impl Default for Settings {
    /// The CLI's defaults.
    fn default() -> Self {
        Settings {
            filter: FilterKind::Cpf,
            blocks: BlockKind::Coordinate,
            evals: 2000,
            scheme: None,
            resample_when: None,
            order: None,
            process: None,
            noise_scale: None,
            p_occlude: None,
            p_stay_occluded: None,
            joint_sigma: None,
            joint_process: None,
            pixel_sigma: None,
            pixel_sigma_quad: None,
            tail_weight: None,
            fine: FineConfig::default(),
            recovery: RecoveryArgs::default(),
            camera_motion: CameraMotion::Off,
            init: InitMode::Auto,
            paper: false,
            init_iterations: None,
            metrics_from: 0,
            downsample: 8,
            renderer: RendererArg::Auto,
            likelihood: None,
            seed: 0,
        }
    }
}

/// A whole number ≥ 0 (Python `int`, not `bool`).
fn count(v: &Bound<'_, PyAny>, name: &str) -> PyResult<u64> {
    if v.is_instance_of::<PyBool>() {
        return Err(value_error(format!(
            "{name}: expected an integer, got a bool"
        )));
    }
    let i: i128 = v
        .extract()
        .map_err(|_| value_error(format!("{name}: expected an integer, got {v}")))?;
    u64::try_from(i).map_err(|_| value_error(format!("{name}: must be ≥ 0, got {i}")))
}

/// A `usize` keyword.
fn usize_of(v: &Bound<'_, PyAny>, name: &str) -> PyResult<usize> {
    let n = count(v, name)?;
    usize::try_from(n).map_err(|_| value_error(format!("{name}: {n} is too large")))
}

/// A float keyword (ints accepted).
fn float(v: &Bound<'_, PyAny>, name: &str) -> PyResult<f64> {
    if v.is_instance_of::<PyBool>() {
        return Err(value_error(format!(
            "{name}: expected a number, got a bool"
        )));
    }
    v.extract()
        .map_err(|_| value_error(format!("{name}: expected a number, got {v}")))
}

/// A string keyword.
fn string(v: &Bound<'_, PyAny>, name: &str) -> PyResult<String> {
    v.extract()
        .map_err(|_| value_error(format!("{name}: expected a string, got {v}")))
}

/// An on/off keyword: a bool, or `"on"` / `"off"` as the CLI spells it.
fn on_off(v: &Bound<'_, PyAny>, name: &str) -> PyResult<bool> {
    if let Ok(b) = v.cast::<PyBool>() {
        return Ok(b.is_true());
    }
    match v.extract::<String>().as_deref() {
        Ok("on") => Ok(true),
        Ok("off") => Ok(false),
        _ => Err(value_error(format!(
            "{name}: expected True/False (or \"on\"/\"off\"), got {v}"
        ))),
    }
}

/// A bool keyword.
fn boolean(v: &Bound<'_, PyAny>, name: &str) -> PyResult<bool> {
    v.cast::<PyBool>()
        .map(|b| b.is_true())
        .map_err(|_| value_error(format!("{name}: expected True or False, got {v}")))
}

/// One of `choices` (`(name, value)`), else an error listing them.
fn choice<T: Copy>(v: &Bound<'_, PyAny>, name: &str, choices: &[(&str, T)]) -> PyResult<T> {
    let s = string(v, name)?;
    choices
        .iter()
        .find(|(n, _)| *n == s)
        .map(|(_, t)| *t)
        .ok_or_else(|| {
            let names: Vec<&str> = choices.iter().map(|(n, _)| *n).collect();
            value_error(format!(
                "{name}: unknown value {s:?} (expected one of {})",
                names.join(", ")
            ))
        })
}

/// A value parsed by the library's `FromStr` (the CLI's value parser),
/// its message on error.
fn parsed<T: std::str::FromStr<Err = cpf::FilterError>>(
    v: &Bound<'_, PyAny>,
    name: &str,
) -> PyResult<T> {
    let s = string(v, name)?;
    s.parse::<T>().map_err(|e| {
        let m = match e {
            cpf::FilterError::InvalidParameter(m) => m,
            other => other.to_string(),
        };
        value_error(format!("{name}: {m}"))
    })
}

impl Settings {
    /// The settings given as keywords; an unknown keyword is a TypeError,
    /// a bad value a ValueError naming the keyword.
    pub fn from_kwargs(kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<Settings> {
        let mut s = Settings::default();
        let Some(kwargs) = kwargs else {
            return Ok(s);
        };
        for (k, v) in kwargs.iter() {
            let key: String = k.extract()?;
            s.set(&key, &v)?;
        }
        Ok(s)
    }

    /// Sets the keyword `key` to `v`.
    pub fn set(&mut self, key: &str, v: &Bound<'_, PyAny>) -> PyResult<()> {
        let r = &mut self.recovery;
        match key {
            "filter" => {
                self.filter = choice(v, key, &[("cpf", FilterKind::Cpf), ("pf", FilterKind::Pf)])?
            }
            "blocks" => {
                self.blocks = choice(
                    v,
                    key,
                    &[
                        ("coordinate", BlockKind::Coordinate),
                        ("object", BlockKind::Object),
                        ("split", BlockKind::Split),
                        ("limb", BlockKind::Limb),
                        ("coupled", BlockKind::Coupled),
                    ],
                )?
            }
            "evals" => self.evals = usize_of(v, key)?,
            "scheme" => self.scheme = Some(parsed(v, key)?),
            "resample_when" => self.resample_when = Some(parsed(v, key)?),
            "order" => self.order = Some(parsed(v, key)?),
            "process" => {
                let name = string(v, key)?;
                self.process = Some(
                    name.parse::<ProcessModel>()
                        .map_err(|e| value_error(format!("{key}: {}", e.reason)))?,
                )
            }
            "noise_scale" => self.noise_scale = Some(float(v, key)?),
            "p_occlude" => self.p_occlude = Some(float(v, key)?),
            "p_stay_occluded" => self.p_stay_occluded = Some(float(v, key)?),
            "joint_sigma" => self.joint_sigma = Some(float(v, key)?),
            "joint_process" => {
                let name = string(v, key)?;
                self.joint_process = Some(
                    name.parse::<JointProcess>()
                        .map_err(|e| value_error(format!("{key}: {}", e.reason)))?,
                )
            }
            "pixel_sigma" => self.pixel_sigma = Some(float(v, key)?),
            "pixel_sigma_quad" => self.pixel_sigma_quad = Some(float(v, key)?),
            "tail_weight" => self.tail_weight = Some(float(v, key)?),
            "fine" => {
                let name = string(v, key)?;
                self.fine.mode = name
                    .parse::<FineMode>()
                    .map_err(|e| value_error(format!("{key}: {e}")))?
            }
            "fine_downsample" => {
                let k = usize_of(v, key)?;
                self.fine.downsample = u32::try_from(k)
                    .ok()
                    .filter(|&k| k >= 1)
                    .ok_or_else(|| value_error(format!("{key}: {k} is not a whole number ≥ 1")))?
            }
            "fine_weight" => self.fine.weight = Some(float(v, key)?),
            "fine_max_area" => self.fine.max_area = float(v, key)?,
            "recover" => r.recover = on_off(v, key)?,
            "recover_below" => r.recover_below = float(v, key)?,
            "recover_after" => r.recover_after = usize_of(v, key)?,
            "recover_found" => r.recover_found = float(v, key)?,
            "recover_sigmas" => r.recover_sigmas = float(v, key)?,
            "recover_min_pixels" => r.recover_min_pixels = usize_of(v, key)?,
            "recover_spread_mm" => r.recover_spread_mm = float(v, key)?,
            "recover_spread_deg" => r.recover_spread_deg = float(v, key)?,
            "recover_max_spread_mm" => r.recover_max_spread_mm = float(v, key)?,
            "recover_max_spread_deg" => r.recover_max_spread_deg = float(v, key)?,
            "recover_margin_mm" => r.recover_margin_mm = float(v, key)?,
            "recover_region_share" => r.recover_region_share = float(v, key)?,
            "recover_widen" => r.recover_widen = on_off(v, key)?,
            "recover_hidden" => r.recover_hidden = on_off(v, key)?,
            "recover_max_speed" => r.recover_max_speed = float(v, key)?,
            "recover_search" => {
                r.recover_search = choice(
                    v,
                    key,
                    &[
                        ("regions", SearchMethod::Regions),
                        ("detect", SearchMethod::Detect),
                    ],
                )?
            }
            "camera_motion" => {
                self.camera_motion = if on_off(v, key)? {
                    CameraMotion::On
                } else {
                    CameraMotion::Off
                }
            }
            "init" => {
                self.init = choice(
                    v,
                    key,
                    &[
                        ("auto", InitMode::Auto),
                        ("given", InitMode::Given),
                        ("detect", InitMode::Detect),
                    ],
                )?
            }
            "paper" => self.paper = boolean(v, key)?,
            "init_iterations" => self.init_iterations = Some(usize_of(v, key)?),
            "metrics_from" => self.metrics_from = usize_of(v, key)?,
            "downsample" => {
                let n = count(v, key)?;
                self.downsample =
                    u32::try_from(n).map_err(|_| value_error(format!("{key}: {n} is too large")))?
            }
            "renderer" => {
                self.renderer = choice(
                    v,
                    key,
                    &[
                        ("auto", RendererArg::Auto),
                        ("cpu", RendererArg::Cpu),
                        ("wgpu", RendererArg::Wgpu),
                    ],
                )?
            }
            "likelihood" => {
                self.likelihood = Some(choice(
                    v,
                    key,
                    &[
                        ("incremental", LikelihoodArg::Incremental),
                        ("full", LikelihoodArg::Full),
                    ],
                )?)
            }
            "seed" => self.seed = count(v, key)?,
            other => {
                return Err(pyo3::exceptions::PyTypeError::new_err(format!(
                    "unknown setting {other:?} (expected one of {})",
                    NAMES.join(", ")
                )));
            }
        }
        Ok(())
    }

    /// The scoring path (the CLI's `scoring`).
    fn scoring(&self) -> PyResult<ScoringKind> {
        Ok(match (self.renderer, self.likelihood) {
            (RendererArg::Wgpu, Some(LikelihoodArg::Incremental)) => {
                return Err(value_error(
                    "renderer=\"wgpu\", likelihood=\"incremental\": the wgpu renderer scores with the full likelihood only; drop likelihood (or pass \"full\"), or use renderer=\"cpu\"",
                ));
            }
            (RendererArg::Wgpu, _) => ScoringKind::Wgpu,
            (_, Some(LikelihoodArg::Full)) => ScoringKind::Full,
            (_, None | Some(LikelihoodArg::Incremental)) => ScoringKind::Incremental,
        })
    }

    /// The [`TrackConfig`] `cpf-tracker track` builds for the same flags
    /// (the order of the checks is the CLI's too).
    pub fn config(&self) -> PyResult<TrackConfig> {
        let scoring = self.scoring()?;
        if self.downsample == 0 {
            return Err(value_error("downsample: must be ≥ 1"));
        }
        if self.evals == 0 {
            return Err(value_error("evals: must be ≥ 1"));
        }
        let base = if self.paper {
            TrackConfig::paper()
        } else {
            TrackConfig::default()
        };
        let model_base = if self.paper {
            ModelSettings::paper()
        } else {
            ModelSettings::default()
        };
        let model = validated(ModelSettings {
            process: self.process.unwrap_or(model_base.process),
            noise_scale: self.noise_scale.unwrap_or(model_base.noise_scale),
            p_occlude: self.p_occlude.unwrap_or(model_base.p_occlude),
            p_stay_occluded: self.p_stay_occluded.unwrap_or(model_base.p_stay_occluded),
            ..model_base
        })?;
        let model = validated(model.with_joints(self.joint_process, self.joint_sigma))?;
        let model = validated(ModelSettings {
            pixel_sigma: self.pixel_sigma.unwrap_or(model.pixel_sigma),
            pixel_sigma_quad: self.pixel_sigma_quad.unwrap_or(model.pixel_sigma_quad),
            tail_weight: self.tail_weight.unwrap_or(model.tail_weight),
            ..model
        })?;
        Ok(TrackConfig {
            filter: self.filter,
            blocks: self.blocks,
            scheme: self.scheme.unwrap_or(base.scheme),
            criterion: self.resample_when.unwrap_or(base.criterion),
            order: self.order.unwrap_or(base.order),
            model: {
                let mut m = model.config();
                m.process.camera = self.camera_motion.process();
                m
            },
            init: self.init,
            init_iterations: self.init_iterations.unwrap_or(base.init_iterations),
            metrics_from: self.metrics_from,
            evals: self.evals,
            downsample: self.downsample,
            seed: self.seed,
            scoring,
            recovery: self.recovery.config(),
            fine: self.fine,
            ..base
        })
    }
}

/// `s` if it validates, else a ValueError naming the keyword.
fn validated(s: ModelSettings) -> PyResult<ModelSettings> {
    s.validate()
        .map_err(|e| value_error(format!("{}: {}", e.field.replace('-', "_"), e.reason)))?;
    Ok(s)
}
