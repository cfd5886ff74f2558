//! Typed errors of the sequence format.

use std::path::{Path, PathBuf};

use depth_render::RenderError;
use robot::RobotError;
use thiserror::Error;

/// Everything that can go wrong reading, validating or writing a sequence.
///
/// Every variant names the file (and, where it applies, the field) so that
/// the CLI can print it as one line; the underlying error, where there is
/// one, is kept as the [`source`](std::error::Error::source).
#[derive(Debug, Error)]
pub enum SequenceError {
    /// A file or directory that cannot be read, written or created.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A `sequence.ron` that is not valid RON of the documented shape.
    #[error("{}: not a valid sequence: {source}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// The parser's error (with line and column), boxed: the error stays small.
        #[source]
        source: Box<ron::error::SpannedError>,
    },
    /// A sequence description that cannot be serialised to RON.
    #[error("{}: cannot serialise: {source}", path.display())]
    Serialise {
        /// The `sequence.ron` being written.
        path: PathBuf,
        /// The serialiser's error (boxed: the error stays small).
        #[source]
        source: Box<ron::Error>,
    },
    /// A depth PNG that cannot be written.
    #[error("{}: {}", path.display(), source.reason())]
    Write {
        /// The PNG file.
        path: PathBuf,
        /// The PNG writer's error (boxed: the error stays small).
        #[source]
        source: Box<RenderError>,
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
        /// The PNG reader's or quantiser's error, where there is one
        /// (boxed: the error stays small).
        #[source]
        source: Option<Box<RenderError>>,
    },
    /// A robot description that is missing, unreadable or not a valid robot
    /// (the `robot` crate's error, which names the description file, is the
    /// source and ends the message).
    #[error("{path}: {field}: {source}")]
    Robot {
        /// The sequence file (or `<memory>`).
        path: String,
        /// The field naming the description, e.g. `robots[0].description`.
        field: String,
        /// The robot crate's error (boxed: the error stays small).
        #[source]
        source: Box<RobotError>,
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
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        SequenceError::Io {
            path: path.to_path_buf(),
            source,
        }
    }

    /// A [`SequenceError::Depth`] about frame `frame` of `path` that has no
    /// underlying error.
    pub fn depth(path: impl Into<String>, frame: usize, reason: impl Into<String>) -> Self {
        SequenceError::Depth {
            path: path.into(),
            frame,
            reason: reason.into(),
            source: None,
        }
    }
}
