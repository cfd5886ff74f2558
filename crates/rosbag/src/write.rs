//! Writing ROS 2 bags: an MCAP (schemas `ros2msg` with their full
//! definitions, messages `cdr`, the `ros2` profile) or a rosbag2 SQLite
//! `.db3`, alone or as a rosbag2 directory with its `metadata.yaml`.
//!
//! Every file is written under a temporary name beside it and renamed by
//! [`BagWriter::finish`]; dropped unfinished, the writer leaves nothing
//! under the final name.

use std::collections::BTreeMap;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::BagError;
use crate::bag::{METADATA_FILE, TopicInfo};
use crate::msg::{RosMessage, encode};

/// How an MCAP's chunks are compressed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Compression {
    /// Uncompressed chunks.
    None,
    /// zstd (what `ros2 bag record` uses by default for MCAP).
    Zstd,
    /// lz4.
    Lz4,
}

/// The storage a [`BagWriter`] writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StorageKind {
    /// MCAP with chunks compressed as given.
    Mcap(Compression),
    /// rosbag2's SQLite format.
    Db3,
}

/// A topic added to a [`BagWriter`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TopicId(usize);

enum Sink {
    Mcap(Box<mcap::Writer<BufWriter<std::fs::File>>>),
    Db3(rusqlite::Connection),
}

struct Topic {
    info: TopicInfo,
    channel: u16,
    count: u64,
}

/// Writes one bag (see the module docs).
pub struct BagWriter {
    path: PathBuf,
    tmp: tempfile::NamedTempFile,
    sink: Sink,
    topics: Vec<Topic>,
    /// The rosbag2 directory to describe in `metadata.yaml` on finish.
    dir: Option<PathBuf>,
    kind: StorageKind,
    times: Option<(u64, u64)>,
}

impl std::fmt::Debug for BagWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BagWriter")
            .field("path", &self.path)
            .finish_non_exhaustive()
    }
}

fn temp_beside(path: &Path) -> Result<tempfile::NamedTempFile, BagError> {
    depth_render::atomic::temp_beside(path).map_err(|e| BagError::io(path, e))
}

impl BagWriter {
    /// Starts the bag file `path` (`.mcap` or `.db3`, as `kind` says).
    pub fn create(path: &Path, kind: StorageKind) -> Result<BagWriter, BagError> {
        let tmp = temp_beside(path)?;
        let sink = match kind {
            StorageKind::Mcap(c) => {
                let file = tmp.reopen().map_err(|e| BagError::io(path, e))?;
                let compression = match c {
                    Compression::None => None,
                    Compression::Zstd => Some(mcap::Compression::Zstd),
                    Compression::Lz4 => Some(mcap::Compression::Lz4),
                };
                let w = mcap::WriteOptions::new()
                    .profile("ros2")
                    .library(concat!("cpf-tracker rosbag ", env!("CARGO_PKG_VERSION")))
                    .compression(compression)
                    .create(BufWriter::new(file))
                    .map_err(|e| BagError::mcap(path, e))?;
                Sink::Mcap(Box::new(w))
            }
            StorageKind::Db3 => {
                let sq = |e| BagError::sqlite(path, e);
                let conn = rusqlite::Connection::open(tmp.path()).map_err(sq)?;
                conn.execute_batch(
                    "PRAGMA journal_mode=OFF;
                     CREATE TABLE schema(schema_version INTEGER PRIMARY KEY, ros_distro TEXT NOT NULL);
                     INSERT INTO schema VALUES (3, 'jazzy');
                     CREATE TABLE metadata(id INTEGER PRIMARY KEY, metadata_version INTEGER NOT NULL, metadata TEXT NOT NULL);
                     CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL, serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL, type_description_hash TEXT NOT NULL);
                     CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL, timestamp INTEGER NOT NULL, data BLOB NOT NULL);
                     CREATE INDEX timestamp_idx ON messages (timestamp ASC);
                     BEGIN;",
                )
                .map_err(sq)?;
                Sink::Db3(conn)
            }
        };
        Ok(BagWriter {
            path: path.to_path_buf(),
            tmp,
            sink,
            topics: Vec::new(),
            dir: None,
            kind,
            times: None,
        })
    }

    /// Starts a rosbag2 directory `dir` (created if needed): one storage
    /// file `dir/<name>_0.mcap` or `.db3`, and `metadata.yaml`, written last
    /// by [`finish`](Self::finish).
    pub fn create_dir(dir: &Path, kind: StorageKind) -> Result<BagWriter, BagError> {
        std::fs::create_dir_all(dir).map_err(|e| BagError::io(dir, e))?;
        let meta = dir.join(METADATA_FILE);
        if meta.exists() {
            std::fs::remove_file(&meta).map_err(|e| BagError::io(&meta, e))?;
        }
        let stem = dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "bag".into());
        let ext = match kind {
            StorageKind::Mcap(_) => "mcap",
            StorageKind::Db3 => "db3",
        };
        let mut w = BagWriter::create(&dir.join(format!("{stem}_0.{ext}")), kind)?;
        w.dir = Some(dir.to_path_buf());
        Ok(w)
    }

    /// Adds a topic of message type `M`.
    pub fn add_topic<M: RosMessage>(&mut self, name: &str) -> Result<TopicId, BagError> {
        self.add_topic_raw(name, M::TYPE, M::DEFINITION)
    }

    /// Adds a topic of type `type_name` with the `ros2msg` schema `definition`.
    pub fn add_topic_raw(
        &mut self,
        name: &str,
        type_name: &str,
        definition: &str,
    ) -> Result<TopicId, BagError> {
        let id = self.topics.len();
        let channel = match &mut self.sink {
            Sink::Mcap(w) => {
                let schema = w
                    .add_schema(type_name, "ros2msg", definition.as_bytes())
                    .map_err(|e| BagError::mcap(&self.path, e))?;
                let meta = BTreeMap::from([("offered_qos_profiles".to_string(), String::new())]);
                w.add_channel(schema, name, "cdr", &meta)
                    .map_err(|e| BagError::mcap(&self.path, e))?
            }
            Sink::Db3(conn) => {
                conn.execute(
                    "INSERT INTO topics (id, name, type, serialization_format, offered_qos_profiles, type_description_hash) VALUES (?1, ?2, ?3, 'cdr', '', '')",
                    rusqlite::params![id as i64 + 1, name, type_name],
                )
                .map_err(|e| BagError::sqlite(&self.path, e))?;
                id as u16
            }
        };
        self.topics.push(Topic {
            info: TopicInfo {
                name: name.into(),
                type_name: type_name.into(),
                encoding: "cdr".into(),
            },
            channel,
            count: 0,
        });
        Ok(TopicId(id))
    }

    /// Writes `msg` on `topic`, recorded at `log_time` (ns since the epoch).
    pub fn write<M: RosMessage>(
        &mut self,
        topic: TopicId,
        log_time: u64,
        msg: &M,
    ) -> Result<(), BagError> {
        let bytes = encode(msg).map_err(|e| BagError::Encode {
            path: self.path.clone(),
            topic: self.topics[topic.0].info.name.clone(),
            source: Box::new(e),
        })?;
        self.write_raw(topic, log_time, &bytes)
    }

    /// Writes already encoded CDR bytes on `topic`.
    pub fn write_raw(
        &mut self,
        topic: TopicId,
        log_time: u64,
        data: &[u8],
    ) -> Result<(), BagError> {
        let t = &mut self.topics[topic.0];
        match &mut self.sink {
            Sink::Mcap(w) => w
                .write_to_known_channel(
                    &mcap::records::MessageHeader {
                        channel_id: t.channel,
                        sequence: t.count as u32,
                        log_time,
                        publish_time: log_time,
                    },
                    data,
                )
                .map_err(|e| BagError::mcap(&self.path, e))?,
            Sink::Db3(conn) => {
                conn.execute(
                    "INSERT INTO messages (topic_id, timestamp, data) VALUES (?1, ?2, ?3)",
                    rusqlite::params![topic.0 as i64 + 1, log_time as i64, data],
                )
                .map_err(|e| BagError::sqlite(&self.path, e))?;
            }
        }
        t.count += 1;
        self.times = Some(match self.times {
            None => (log_time, log_time),
            Some((a, b)) => (a.min(log_time), b.max(log_time)),
        });
        Ok(())
    }

    /// Finishes the file (the MCAP's summary and index), renames it to its
    /// final name and, for a directory, writes `metadata.yaml`.
    pub fn finish(self) -> Result<(), BagError> {
        let path = self.path;
        match self.sink {
            Sink::Mcap(mut w) => {
                w.finish().map_err(|e| BagError::mcap(&path, e))?;
                let mut out = w.into_inner();
                out.flush().map_err(|e| BagError::io(&path, e))?;
                let file = out
                    .into_inner()
                    .map_err(|e| BagError::io(&path, e.into_error()))?;
                file.sync_all().map_err(|e| BagError::io(&path, e))?;
            }
            Sink::Db3(conn) => {
                conn.execute_batch("COMMIT;")
                    .map_err(|e| BagError::sqlite(&path, e))?;
                conn.close().map_err(|(_, e)| BagError::sqlite(&path, e))?;
            }
        }
        self.tmp
            .persist(&path)
            .map_err(|e| BagError::io(&path, e.error))?;
        if let Some(dir) = self.dir {
            let (start, end) = self.times.unwrap_or((0, 0));
            let file = path
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            let count: u64 = self.topics.iter().map(|t| t.count).sum();
            let meta = MetadataOut {
                rosbag2_bagfile_information: InfoOut {
                    version: 5,
                    storage_identifier: match self.kind {
                        StorageKind::Mcap(_) => "mcap",
                        StorageKind::Db3 => "sqlite3",
                    },
                    duration: Nanos {
                        nanoseconds: end - start,
                    },
                    starting_time: NanosSinceEpoch {
                        nanoseconds_since_epoch: start,
                    },
                    message_count: count,
                    topics_with_message_count: self
                        .topics
                        .iter()
                        .map(|t| TopicCount {
                            topic_metadata: TopicMeta {
                                name: t.info.name.clone(),
                                r#type: t.info.type_name.clone(),
                                serialization_format: "cdr",
                                offered_qos_profiles: "",
                            },
                            message_count: t.count,
                        })
                        .collect(),
                    compression_format: "",
                    compression_mode: "",
                    relative_file_paths: vec![file.clone()],
                    files: vec![FileOut {
                        path: file,
                        starting_time: NanosSinceEpoch {
                            nanoseconds_since_epoch: start,
                        },
                        duration: Nanos {
                            nanoseconds: end - start,
                        },
                        message_count: count,
                    }],
                },
            };
            let meta_path = dir.join(METADATA_FILE);
            let text = serde_yaml_ng::to_string(&meta).map_err(|e| BagError::Yaml {
                path: meta_path.clone(),
                source: Box::new(e),
            })?;
            depth_render::atomic::write_atomic(&meta_path, text.as_bytes())
                .map_err(|e| BagError::io(&meta_path, e))?;
        }
        Ok(())
    }
}

#[derive(Serialize)]
struct MetadataOut {
    rosbag2_bagfile_information: InfoOut,
}

#[derive(Serialize)]
struct InfoOut {
    version: u32,
    storage_identifier: &'static str,
    duration: Nanos,
    starting_time: NanosSinceEpoch,
    message_count: u64,
    topics_with_message_count: Vec<TopicCount>,
    compression_format: &'static str,
    compression_mode: &'static str,
    relative_file_paths: Vec<String>,
    files: Vec<FileOut>,
}

#[derive(Serialize)]
struct Nanos {
    nanoseconds: u64,
}

#[derive(Serialize)]
struct NanosSinceEpoch {
    nanoseconds_since_epoch: u64,
}

#[derive(Serialize)]
struct TopicCount {
    topic_metadata: TopicMeta,
    message_count: u64,
}

#[derive(Serialize)]
struct TopicMeta {
    name: String,
    r#type: String,
    serialization_format: &'static str,
    offered_qos_profiles: &'static str,
}

#[derive(Serialize)]
struct FileOut {
    path: String,
    starting_time: NanosSinceEpoch,
    duration: Nanos,
    message_count: u64,
}
