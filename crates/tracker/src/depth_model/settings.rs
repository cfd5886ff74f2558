//! What a [`DepthModel`](super::DepthModel) is built from: its parameters
//! ([`ModelConfig`]), its scoring path ([`Scoring`]) and what can go wrong
//! building it ([`ModelError`]).

use depth_render::Renderer;

use crate::likelihood::PixelModel;
use crate::process::{JointProcessConfig, OcclusionConfig, ParamError, ProcessConfig};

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
