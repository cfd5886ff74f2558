//! The detector's typed errors: one line each, naming the offending input.

use thiserror::Error;

/// Everything [`crate::detect`] and [`crate::DepthScorer::new`] reject.
#[derive(Debug, Error)]
pub enum DetectError {
    /// A per-pixel slice whose length does not match the camera
    /// (`field` is `depth`, `explained` or `background`).
    #[error("{field}: {got} values, the {width}×{height} camera needs {need}")]
    SliceLength {
        /// Which slice of the frame.
        field: &'static str,
        /// Its length.
        got: usize,
        /// Camera width in pixels.
        width: u32,
        /// Camera height in pixels.
        height: u32,
        /// `width · height`.
        need: usize,
    },
    /// The camera's sizes or intrinsics are unusable.
    #[error("camera: {0}")]
    Camera(#[source] depth_render::RenderError),
    /// `sizes` is empty.
    #[error("sizes: no boxes listed")]
    NoBoxes,
    /// A box edge that is NaN, infinite or not positive.
    #[error("sizes: box {index} has edge {edge}")]
    BadSize {
        /// Index of the box in `sizes`.
        index: usize,
        /// The offending edge length.
        edge: f64,
    },
    /// A [`crate::DetectConfig`] field out of range.
    #[error("{field} must be {requirement}, got {value}")]
    Config {
        /// The field's name.
        field: &'static str,
        /// What it must be (e.g. `≥ 1`).
        requirement: &'static str,
        /// The value given, formatted.
        value: String,
    },
    /// The rasteriser refused the (downsampled) camera.
    #[error("rendering: {0}")]
    Render(#[source] depth_render::RenderError),
}
