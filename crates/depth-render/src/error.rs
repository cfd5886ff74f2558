//! Typed errors of the renderer.

use std::path::PathBuf;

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
    /// A PNG of the wrong kind (no underlying error to keep).
    #[error("{path}: {reason}")]
    File {
        /// The file.
        path: String,
        /// What went wrong.
        reason: String,
    },
    /// A file that cannot be opened, created or written: `action` says
    /// which (e.g. `cannot open`), `source` is the I/O error.
    #[error("{}: {action}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What was being done, e.g. `cannot write PNG`.
        action: &'static str,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A file that cannot be decoded as an image.
    #[error("{}: {action}: {source}", path.display())]
    Image {
        /// The file.
        path: PathBuf,
        /// What was being done, e.g. `not a readable PNG`.
        action: &'static str,
        /// The decoder's error (boxed: it is large).
        #[source]
        source: Box<image::ImageError>,
    },
    /// A scene file that is not valid RON for a scene.
    #[error("{path}: not a valid scene: {source}")]
    Parse {
        /// The file (or the origin given for text).
        path: String,
        /// The parser's error, with its line and column (boxed: it is large).
        #[source]
        source: Box<ron::error::SpannedError>,
    },
    /// A scene file whose content is refused (`source` names the field).
    #[error("{path}: {source}")]
    InFile {
        /// The file (or the origin given for text).
        path: String,
        /// What is wrong in it.
        #[source]
        source: Box<RenderError>,
    },
    /// The GPU backend could not be used or failed.
    #[error("wgpu: {0}")]
    Gpu(String),
}

impl RenderError {
    /// The message without the leading `path: ` of the file variants (for
    /// callers that name the file themselves); other variants in full.
    pub fn reason(&self) -> String {
        match self {
            RenderError::File { reason, .. } => reason.clone(),
            RenderError::Parse { source, .. } => format!("not a valid scene: {source}"),
            RenderError::InFile { source, .. } => source.to_string(),
            RenderError::Io { action, source, .. } => format!("{action}: {source}"),
            RenderError::Image { action, source, .. } => format!("{action}: {source}"),
            other => other.to_string(),
        }
    }

    /// An [`RenderError::Invalid`] for `field`.
    pub fn invalid(field: impl Into<String>, reason: impl Into<String>) -> Self {
        RenderError::Invalid {
            field: field.into(),
            reason: reason.into(),
        }
    }
}
