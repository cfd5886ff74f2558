//! Typed errors of the sequence format.

use thiserror::Error;

/// Everything that can go wrong reading, validating or writing a sequence.
///
/// Every variant names the file (and, where it applies, the field) so that
/// the CLI can print it as one line.
#[derive(Debug, Error)]
pub enum SequenceError {
    /// A file or directory that cannot be read, written or created.
    #[error("{path}: {reason}")]
    Io {
        /// The file or directory.
        path: String,
        /// What went wrong.
        reason: String,
    },
    /// A `sequence.ron` that is not valid RON of the documented shape.
    #[error("{path}: not a valid sequence: {reason}")]
    Parse {
        /// The file.
        path: String,
        /// The parser's message (with line and column).
        reason: String,
    },
    /// A field with an unusable value (NaN, non-unit quaternion, counts that
    /// do not match, times that go backwards, …).
    #[error("{path}: {field}: {reason}")]
    Invalid {
        /// The sequence file (or `<memory>` for in-memory sequences).
        path: String,
        /// Dotted path of the offending field, e.g. `ground_truth[3][1].rotation`.
        field: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A depth image that is missing, corrupt, not 16-bit grey or the wrong size.
    #[error("{path}: frame {frame}: {reason}")]
    Depth {
        /// The PNG file (or `<memory>`).
        path: String,
        /// Index of the frame in `frames`.
        frame: usize,
        /// What is wrong with it.
        reason: String,
    },
    /// A frame index past the end of the sequence.
    #[error("frame {index} is out of range: the sequence has {count} frames")]
    FrameIndex {
        /// The index asked for.
        index: usize,
        /// How many frames there are.
        count: usize,
    },
}

impl SequenceError {
    /// An [`SequenceError::Invalid`] for `field` of the file `path`.
    pub fn invalid(
        path: impl Into<String>,
        field: impl Into<String>,
        reason: impl Into<String>,
    ) -> Self {
        SequenceError::Invalid {
            path: path.into(),
            field: field.into(),
            reason: reason.into(),
        }
    }

    /// An [`SequenceError::Io`] from an I/O error on `path`.
    pub fn io(path: &std::path::Path, e: impl std::fmt::Display) -> Self {
        SequenceError::Io {
            path: path.display().to_string(),
            reason: e.to_string(),
        }
    }
}
