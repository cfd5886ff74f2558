//! What a [`DepthModel`](super::DepthModel) is built from: its parameters
//! ([`ModelConfig`], and [`ModelSettings`], the knobs a user sets by flag
//! from which they are made), its scoring path ([`Scoring`]) and what can
//! go wrong building it ([`ModelError`]).

use depth_render::Renderer;

use crate::likelihood::PixelModel;
use crate::process::{
    JointProcess, JointProcessConfig, OcclusionConfig, ParamError, ProcessConfig, ProcessModel,
    check,
};

/// How a model scores its particles: chosen once, when it is built (see
/// the module docs).
#[derive(Debug, Default)]
pub enum Scoring {
    /// CPU rasteriser; re-render and re-score only what a block changed
    /// (the default).
    #[default]
    Incremental,
    /// CPU rasteriser; re-render and re-score every object's footprints
    /// at every evaluation (the reference).
    Full,
    /// Every particle's whole image rendered in one batch per block by this
    /// renderer (normally wgpu), and scored as [`Scoring::Full`] scores.
    Batch(Renderer),
}

/// Every parameter of the tracking model.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ModelConfig {
    /// The process model.
    pub process: ProcessConfig,
    /// The per-pixel occlusion chain.
    pub occlusion: OcclusionConfig,
    /// The pixel likelihood.
    pub pixel: PixelModel,
    /// The joint process model (articulated scenes only).
    pub joints: JointProcessConfig,
}

impl ModelConfig {
    /// Validates every part.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.process.validate()?;
        self.occlusion.validate()?;
        self.joints.validate()?;
        self.pixel.validate()
    }
}

/// Errors building the model.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// A parameter out of range.
    #[error(transparent)]
    Param(#[from] ParamError),
    /// The camera or a shape is unusable.
    #[error(transparent)]
    Render(#[from] depth_render::RenderError),
    /// Sizes that must agree do not.
    #[error("{0}")]
    Mismatch(String),
    /// Forward kinematics refused the joint values (articulated scenes).
    #[error(transparent)]
    Kinematics(#[from] robot::KinematicsError),
}

/// The model's knobs a user sets by flag (`--process`, `--noise-scale`,
/// `--p-occlude`, `--p-stay-occluded`, the joints' and the pixel
/// likelihood's), from which the full
/// [`ModelConfig`] is made; the rest of
/// the pixel likelihood keeps its published constants.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModelSettings {
    /// The process model.
    pub process: ProcessModel,
    /// Factor on both of its noise standard deviations.
    pub noise_scale: f64,
    /// p(occluded | visible) per 1/30 s of the per-pixel occlusion chain.
    pub p_occlude: f64,
    /// p(occluded | occluded) per 1/30 s.
    pub p_stay_occluded: f64,
    /// σ of the joints' process noise for rotational coordinates, rad/√s
    /// ([`JointProcessConfig::sigma_angle`]; robots only; the default is
    /// [`JointProcess::default_sigma`] of the default process).
    pub joint_sigma: f64,
    /// The joints' process model (robots only).
    pub joint_process: JointProcess,
    /// The pixel likelihood's σ(y) = `pixel_sigma` + `pixel_sigma_quad`·y²
    /// (metres; published 0.003) ...
    pub pixel_sigma: f64,
    /// ... and its depth factor, per metre (published 0.00142478).
    pub pixel_sigma_quad: f64,
    /// The weight of the pixel likelihood's uniform tail, in (0, 1)
    /// (published 0.01).
    pub tail_weight: f64,
}

impl Default for ModelSettings {
    /// The tracker's defaults: [`ProcessModel::Damped`] at scale 1 and the
    /// published occlusion chain (0.1, 0.7).
    fn default() -> Self {
        let occ = OcclusionConfig::default();
        let pixel = PixelModel::default();
        ModelSettings {
            process: ProcessModel::Damped,
            noise_scale: 1.0,
            p_occlude: occ.p_occ_given_vis,
            p_stay_occluded: occ.p_occ_given_occ,
            joint_sigma: JointProcessConfig::default().sigma_angle,
            joint_process: JointProcess::default(),
            pixel_sigma: pixel.sigma_const,
            pixel_sigma_quad: pixel.sigma_quad,
            tail_weight: pixel.tail_weight,
        }
    }
}

impl ModelSettings {
    /// The authors' paper-era settings: [`ProcessModel::Paper`], the
    /// published occlusion chain.
    pub fn paper() -> Self {
        ModelSettings {
            process: ProcessModel::Paper,
            joint_process: JointProcess::Wiener,
            joint_sigma: JointProcess::Wiener.default_sigma(),
            ..ModelSettings::default()
        }
    }

    /// Checks every knob; the error's field is the flag's name.
    pub fn validate(&self) -> Result<(), ParamError> {
        let s = self.noise_scale;
        check("noise-scale", s, s > 0.0, "> 0")?;
        let j = self.joint_sigma;
        check("joint-sigma", j, j > 0.0, "> 0")?;
        // The error names the flag that sets the parameter.
        self.config().validate().map_err(|e| ParamError {
            field: e.flag.unwrap_or(e.field),
            ..e
        })
    }

    /// These settings with the joints' process and σ given (flags or
    /// keywords), each unset one kept; an unset σ with another process than
    /// these settings' is that process's own default
    /// ([`JointProcess::default_sigma`]). Not validated.
    pub fn with_joints(self, process: Option<JointProcess>, sigma: Option<f64>) -> ModelSettings {
        let joint_process = process.unwrap_or(self.joint_process);
        let joint_sigma = sigma.unwrap_or(if joint_process == self.joint_process {
            self.joint_sigma
        } else {
            joint_process.default_sigma()
        });
        ModelSettings {
            joint_process,
            joint_sigma,
            ..self
        }
    }

    /// The model configuration these settings describe.
    pub fn config(&self) -> ModelConfig {
        ModelConfig {
            process: self.process.config(self.noise_scale),
            occlusion: OcclusionConfig {
                p_occ_given_vis: self.p_occlude,
                p_occ_given_occ: self.p_stay_occluded,
                ..OcclusionConfig::default()
            },
            joints: JointProcessConfig {
                sigma_angle: self.joint_sigma,
                kind: self.joint_process,
                ..JointProcessConfig::default()
            },
            pixel: PixelModel {
                sigma_const: self.pixel_sigma,
                sigma_quad: self.pixel_sigma_quad,
                tail_weight: self.tail_weight,
                ..PixelModel::default()
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_settings_are_the_default_model() {
        assert_eq!(ModelSettings::default().config(), ModelConfig::default());
        let bad = ModelSettings {
            p_stay_occluded: 0.05,
            ..Default::default()
        };
        assert_eq!(bad.validate().unwrap_err().field, "p-stay-occluded");
        let bad = ModelSettings {
            joint_sigma: f64::NAN,
            ..Default::default()
        };
        assert_eq!(bad.validate().unwrap_err().field, "joint-sigma");
        let wide = ModelSettings {
            joint_sigma: 0.4,
            ..Default::default()
        };
        assert_eq!(wide.config().joints.sigma_angle, 0.4);
        assert_eq!(wide.config().joints.sigma_linear, 0.05);
        let bad = ModelSettings {
            noise_scale: 0.0,
            ..Default::default()
        };
        assert_eq!(bad.validate().unwrap_err().field, "noise-scale");
    }
}
