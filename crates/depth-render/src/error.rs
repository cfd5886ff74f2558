//! Typed errors of the renderer.

use thiserror::Error;

/// Everything that can go wrong loading scenes or rendering them.
#[derive(Debug, Error)]
pub enum RenderError {
    /// A value that cannot be used: `field` names it (e.g. `camera.fx`,
    /// `objects[2].shape.size`).
    #[error("{field}: {reason}")]
    Invalid {
        /// Dotted path of the offending field.
        field: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A scene file that cannot be read or parsed.
    #[error("{path}: {reason}")]
    File {
        /// The file.
        path: String,
        /// What went wrong.
        reason: String,
    },
    /// The GPU backend could not be used or failed.
    #[error("wgpu: {0}")]
    Gpu(String),
}

impl RenderError {
    /// An [`RenderError::Invalid`] for `field`.
    pub fn invalid(field: impl Into<String>, reason: impl Into<String>) -> Self {
        RenderError::Invalid {
            field: field.into(),
            reason: reason.into(),
        }
    }
}
