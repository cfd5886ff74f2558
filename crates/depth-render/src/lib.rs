//! `depth-render`: a headless batch depth renderer for box scenes.
//!
//! (Crate docs, the CPU rasteriser and the wgpu backend are being written;
//! this file currently exports the shared vocabulary.)

pub mod camera;
pub mod error;
pub mod scene;

pub use camera::Camera;
pub use error::RenderError;
pub use scene::{PoseDef, Scene, SceneDef, SceneObjectDef, Shape};

/// The depth value meaning "no surface" in in-memory depth images
/// (`f32::INFINITY`). On disk (16-bit PNG) "no surface" is 0.
pub const NO_SURFACE: f32 = f32::INFINITY;
