//! Typed errors of the simulator.

use thiserror::Error;

/// Everything that can go wrong configuring or running the simulator.
#[derive(Debug, Error)]
pub enum KinectError {
    /// A configuration value that cannot be used; `field` names it with its
    /// dotted path (e.g. `dropout.window`, `baseline_m`).
    #[error("{field}: {reason}")]
    Invalid {
        /// Dotted path of the offending field.
        field: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A configuration file that cannot be read or parsed.
    #[error("{path}: {reason}")]
    File {
        /// The file (or other origin) of the text.
        path: String,
        /// What went wrong.
        reason: String,
    },
    /// An input depth image that does not fit the camera or holds values
    /// that are not depths (NaN, zero, negative).
    #[error("input depth: {0}")]
    Input(String),
}

impl KinectError {
    /// A [`KinectError::Invalid`] for `field`.
    pub fn invalid(field: impl Into<String>, reason: impl Into<String>) -> Self {
        KinectError::Invalid {
            field: field.into(),
            reason: reason.into(),
        }
    }
}
