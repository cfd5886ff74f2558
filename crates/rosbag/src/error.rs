//! Typed errors of reading bags and BOP scenes and of writing outputs.

use std::path::{Path, PathBuf};

use sequence::SequenceError;
use thiserror::Error;

/// Everything that can go wrong with a bag or a BOP scene.
///
/// Every variant names the file and, where it applies, the topic or field,
/// so that the CLI prints it as one line; the underlying error is kept as
/// the [`source`](std::error::Error::source).
#[derive(Debug, Error)]
pub enum BagError {
    /// A file or directory that cannot be read, written or created.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// An MCAP file that cannot be read (truncated, corrupt chunks, …).
    #[error("{}: not a readable MCAP file: {source}", path.display())]
    Mcap {
        /// The file.
        path: PathBuf,
        /// The MCAP reader's or writer's error.
        #[source]
        source: Box<mcap::McapError>,
    },
    /// A rosbag2 SQLite (`.db3`) file that cannot be read or written.
    #[error("{}: not a readable rosbag2 SQLite file: {source}", path.display())]
    Sqlite {
        /// The file.
        path: PathBuf,
        /// The SQLite error.
        #[source]
        source: Box<rusqlite::Error>,
    },
    /// A rosbag2 `metadata.yaml` of the wrong shape.
    #[error("{}: not a valid rosbag2 metadata file: {source}", path.display())]
    Yaml {
        /// The file.
        path: PathBuf,
        /// The YAML parser's error.
        #[source]
        source: Box<serde_yaml_ng::Error>,
    },
    /// A JSON file (BOP) of the wrong shape.
    #[error("{}: not valid: {source}", path.display())]
    Json {
        /// The file.
        path: PathBuf,
        /// The JSON parser's error (with line and column).
        #[source]
        source: Box<serde_json::Error>,
    },
    /// A message that is not valid CDR of its type.
    #[error("{}: topic {topic}: message {index}: not a valid {type_name}: {source}", path.display())]
    Decode {
        /// The bag file.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// Index of the message on its topic.
        index: usize,
        /// The message type.
        type_name: String,
        /// The CDR decoder's error.
        #[source]
        source: Box<cdr::Error>,
    },
    /// A message that cannot be encoded (a string too long, …).
    #[error("{}: topic {topic}: cannot encode: {source}", path.display())]
    Encode {
        /// The file being written.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// The CDR encoder's error.
        #[source]
        source: Box<cdr::Error>,
    },
    /// Content that is readable but unusable: no or several depth topics,
    /// a wrong encoding, sizes that do not match, unknown joints, ….
    #[error("{path}: {what}: {reason}")]
    Invalid {
        /// The file (bag, scene, BOP JSON).
        path: String,
        /// The topic (`topic /camera/depth/image_raw`) or field.
        what: String,
        /// What is wrong.
        reason: String,
    },
    /// An error of the sequence format (reading a scene's robots, writing
    /// the imported sequence).
    #[error(transparent)]
    Sequence(#[from] SequenceError),
}

impl BagError {
    /// An [`BagError::Invalid`] about `what` in `path`.
    pub fn invalid(
        path: impl AsRef<Path>,
        what: impl Into<String>,
        reason: impl Into<String>,
    ) -> Self {
        BagError::Invalid {
            path: path.as_ref().display().to_string(),
            what: what.into(),
            reason: reason.into(),
        }
    }

    /// An [`BagError::Io`] on `path`.
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        BagError::Io {
            path: path.to_path_buf(),
            source,
        }
    }

    pub(crate) fn mcap(path: &Path, source: mcap::McapError) -> Self {
        BagError::Mcap {
            path: path.to_path_buf(),
            source: Box::new(source),
        }
    }

    pub(crate) fn sqlite(path: &Path, source: rusqlite::Error) -> Self {
        BagError::Sqlite {
            path: path.to_path_buf(),
            source: Box::new(source),
        }
    }
}
