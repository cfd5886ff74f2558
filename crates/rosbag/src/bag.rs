//! Reading rosbag2 recordings: a bag directory (`metadata.yaml` and its
//! `.mcap` or `.db3` files) or a single `.mcap` or `.db3` file, as a list of
//! topics and their raw CDR messages.
//!
//! An MCAP with a summary (what `ros2 bag record` writes) is read through
//! its chunk index: [`Bag::scan`] decompresses only the chunks that hold a
//! wanted topic, and [`Bag::fetch`] reads one message back later (keeping
//! the last decompressed chunk, so reading frames in order decompresses each
//! chunk once). An MCAP without a usable summary is read front to back in
//! memory, which also reports where a truncated file ends.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use mcap::records::ChunkIndex;
use mcap::sans_io::{SummaryReadEvent, SummaryReader, SummaryReaderOptions};
use serde::Deserialize;

use crate::BagError;

/// The rosbag2 metadata file in a bag directory.
pub const METADATA_FILE: &str = "metadata.yaml";

/// One topic of a bag.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicInfo {
    /// Topic name, e.g. `/camera/depth/image_raw`.
    pub name: String,
    /// Message type, e.g. `sensor_msgs/msg/Image`.
    pub type_name: String,
    /// Message encoding (`cdr` for ROS 2).
    pub encoding: String,
}

/// Where a message lies, for [`Bag::fetch`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MessageLoc {
    /// The `nth` message of chunk `chunk` of MCAP file `file`, on channel `channel`.
    Chunk {
        /// Index of the storage file.
        file: usize,
        /// Index of the chunk in file order.
        chunk: usize,
        /// Index of the message in the chunk.
        nth: usize,
        /// The MCAP channel.
        channel: u16,
    },
    /// The row `id` of the `messages` table of SQLite file `file`.
    Row {
        /// Index of the storage file.
        file: usize,
        /// Row id.
        id: i64,
    },
    /// Only in memory while scanning (an MCAP read front to back): keep the
    /// bytes if they are needed later.
    Inline,
}

/// One message handed to the [`Bag::scan`] callback.
#[derive(Debug)]
pub struct BagMessage<'a> {
    /// Its topic.
    pub topic: &'a str,
    /// When it was recorded (nanoseconds since the epoch).
    pub log_time: u64,
    /// The CDR bytes.
    pub data: &'a [u8],
    /// Where to [`Bag::fetch`] it again.
    pub loc: MessageLoc,
}

/// One storage file.
enum Storage {
    /// An MCAP with a summary: read chunk by chunk.
    McapIndexed {
        path: PathBuf,
        file: Mutex<File>,
        summary: Box<mcap::Summary>,
        chunks: Vec<ChunkIndex>,
    },
    /// An MCAP read whole into memory.
    McapLinear { path: PathBuf, bytes: Vec<u8> },
    /// A rosbag2 SQLite file.
    Db3 {
        path: PathBuf,
        conn: Mutex<rusqlite::Connection>,
        topics: HashMap<i64, String>,
    },
}

/// The last chunk [`Bag::fetch`] decompressed: `(file, chunk, channel)` and
/// that channel's messages in it by index.
type ChunkCache = Option<((usize, usize, u16), HashMap<usize, Arc<[u8]>>)>;

/// An open rosbag2 recording (see the module docs).
pub struct Bag {
    origin: PathBuf,
    files: Vec<Storage>,
    topics: Vec<TopicInfo>,
    cache: Mutex<ChunkCache>,
}

impl std::fmt::Debug for Bag {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Bag")
            .field("origin", &self.origin)
            .field("topics", &self.topics)
            .finish_non_exhaustive()
    }
}

#[derive(Deserialize)]
struct MetadataFile {
    rosbag2_bagfile_information: BagInfo,
}

#[derive(Deserialize)]
struct BagInfo {
    storage_identifier: String,
    #[serde(default)]
    relative_file_paths: Vec<String>,
    #[serde(default)]
    compression_mode: String,
    #[serde(default)]
    compression_format: String,
}

/// Whether `path` looks like a bag: a `.mcap` or `.db3` file, or a
/// directory with a `metadata.yaml`.
pub fn is_bag(path: &Path) -> bool {
    if path.is_dir() {
        return path.join(METADATA_FILE).is_file();
    }
    matches!(extension(path).as_deref(), Some("mcap" | "db3"))
}

fn extension(path: &Path) -> Option<String> {
    path.extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase())
}

impl Bag {
    /// Opens a bag directory or a single `.mcap` / `.db3` file and lists
    /// its topics. Errors name the file.
    pub fn open(path: &Path) -> Result<Bag, BagError> {
        let files: Vec<PathBuf> = if path.is_dir() {
            let meta_path = path.join(METADATA_FILE);
            let text =
                std::fs::read_to_string(&meta_path).map_err(|e| BagError::io(&meta_path, e))?;
            let meta: MetadataFile =
                serde_yaml_ng::from_str(&text).map_err(|e| BagError::Yaml {
                    path: meta_path.clone(),
                    source: Box::new(e),
                })?;
            let info = meta.rosbag2_bagfile_information;
            if !info.compression_mode.is_empty()
                && !info.compression_mode.eq_ignore_ascii_case("none")
            {
                return Err(BagError::invalid(
                    &meta_path,
                    "compression_mode",
                    format!(
                        "{} ({}) is not supported: rosbag2's own compression; write the bag with MCAP chunk compression instead, or decompress it with `ros2 bag convert`",
                        info.compression_mode, info.compression_format
                    ),
                ));
            }
            if !matches!(info.storage_identifier.as_str(), "mcap" | "sqlite3") {
                return Err(BagError::invalid(
                    &meta_path,
                    "storage_identifier",
                    format!(
                        "`{}`: only mcap and sqlite3 are supported",
                        info.storage_identifier
                    ),
                ));
            }
            if info.relative_file_paths.is_empty() {
                return Err(BagError::invalid(
                    &meta_path,
                    "relative_file_paths",
                    "lists no file",
                ));
            }
            info.relative_file_paths
                .iter()
                .map(|f| path.join(f))
                .collect()
        } else {
            vec![path.to_path_buf()]
        };
        let mut storages = Vec::with_capacity(files.len());
        for f in &files {
            storages.push(match extension(f).as_deref() {
                Some("mcap") => open_mcap(f)?,
                Some("db3") => open_db3(f)?,
                _ => {
                    return Err(BagError::invalid(
                        f,
                        "file",
                        "not a bag: expected a .mcap or .db3 file, or a directory with a metadata.yaml",
                    ));
                }
            });
        }
        let mut topics: Vec<TopicInfo> = Vec::new();
        for s in &storages {
            for t in storage_topics(s)? {
                match topics.iter().find(|o| o.name == t.name) {
                    Some(o) if o.type_name != t.type_name => {
                        return Err(BagError::invalid(
                            storage_path(s),
                            format!("topic {}", t.name),
                            format!(
                                "has type {} here but {} in an earlier file",
                                t.type_name, o.type_name
                            ),
                        ));
                    }
                    Some(_) => {}
                    None => topics.push(t),
                }
            }
        }
        Ok(Bag {
            origin: path.to_path_buf(),
            files: storages,
            topics,
            cache: Mutex::new(None),
        })
    }

    /// The path the bag was opened from.
    pub fn path(&self) -> &Path {
        &self.origin
    }

    /// The topics, in the order the storage lists them.
    pub fn topics(&self) -> &[TopicInfo] {
        &self.topics
    }

    /// The topic called `name`.
    pub fn topic(&self, name: &str) -> Option<&TopicInfo> {
        self.topics.iter().find(|t| t.name == name)
    }

    /// The storage file holding messages at `loc` (for errors).
    pub fn file_of(&self, loc: MessageLoc) -> &Path {
        match loc {
            MessageLoc::Chunk { file, .. } | MessageLoc::Row { file, .. } => {
                storage_path(&self.files[file])
            }
            MessageLoc::Inline => &self.origin,
        }
    }

    /// Calls `f` with every message of the topics in `wanted`, file by file
    /// in storage order (chunks in file order, rows by time stamp), until
    /// `f` says [`ControlFlow::Break`].
    pub fn scan(
        &self,
        wanted: &[&str],
        f: &mut dyn FnMut(BagMessage<'_>) -> Result<ControlFlow<()>, BagError>,
    ) -> Result<(), BagError> {
        for (fi, s) in self.files.iter().enumerate() {
            match s {
                Storage::McapIndexed {
                    path,
                    file,
                    summary,
                    chunks,
                } => {
                    let ids: Vec<u16> = summary
                        .channels
                        .values()
                        .filter(|c| wanted.contains(&c.topic.as_str()))
                        .map(|c| c.id)
                        .collect();
                    for (ci, chunk) in chunks.iter().enumerate() {
                        if !chunk.message_index_offsets.is_empty()
                            && !ids
                                .iter()
                                .any(|id| chunk.message_index_offsets.contains_key(id))
                        {
                            continue;
                        }
                        let buf = read_chunk(path, file, chunk)?;
                        for (nth, m) in stream_chunk(path, summary, chunk, &buf)?.enumerate() {
                            let m = m.map_err(|e| BagError::mcap(path, e))?;
                            if ids.contains(&m.channel.id)
                                && f(BagMessage {
                                    topic: &m.channel.topic,
                                    log_time: m.log_time,
                                    data: &m.data,
                                    loc: MessageLoc::Chunk {
                                        file: fi,
                                        chunk: ci,
                                        nth,
                                        channel: m.channel.id,
                                    },
                                })?
                                .is_break()
                            {
                                return Ok(());
                            }
                        }
                    }
                }
                Storage::McapLinear { path, bytes } => {
                    for m in mcap::MessageStream::new(bytes).map_err(|e| BagError::mcap(path, e))? {
                        let m = m.map_err(|e| BagError::mcap(path, e))?;
                        if wanted.contains(&m.channel.topic.as_str())
                            && f(BagMessage {
                                topic: &m.channel.topic,
                                log_time: m.log_time,
                                data: &m.data,
                                loc: MessageLoc::Inline,
                            })?
                            .is_break()
                        {
                            return Ok(());
                        }
                    }
                }
                Storage::Db3 { path, conn, topics } => {
                    let ids: Vec<String> = topics
                        .iter()
                        .filter(|(_, n)| wanted.contains(&n.as_str()))
                        .map(|(id, _)| id.to_string())
                        .collect();
                    if ids.is_empty() {
                        continue;
                    }
                    let conn = conn.lock().unwrap_or_else(|p| p.into_inner());
                    let sql = format!(
                        "SELECT id, topic_id, timestamp, data FROM messages WHERE topic_id IN ({}) ORDER BY timestamp, id",
                        ids.join(",")
                    );
                    let sq = |e| BagError::sqlite(path, e);
                    let mut stmt = conn.prepare(&sql).map_err(sq)?;
                    let mut rows = stmt.query([]).map_err(sq)?;
                    while let Some(row) = rows.next().map_err(sq)? {
                        let id: i64 = row.get(0).map_err(sq)?;
                        let topic_id: i64 = row.get(1).map_err(sq)?;
                        let stamp: i64 = row.get(2).map_err(sq)?;
                        let data = row
                            .get_ref(3)
                            .map_err(sq)?
                            .as_blob()
                            .map_err(|e| sq(e.into()))?;
                        if f(BagMessage {
                            topic: &topics[&topic_id],
                            log_time: stamp.max(0) as u64,
                            data,
                            loc: MessageLoc::Row { file: fi, id },
                        })?
                        .is_break()
                        {
                            return Ok(());
                        }
                    }
                }
            }
        }
        Ok(())
    }

    /// The bytes of the message at `loc` (from [`Bag::scan`]; not
    /// [`MessageLoc::Inline`]).
    pub fn fetch(&self, loc: MessageLoc) -> Result<Arc<[u8]>, BagError> {
        match loc {
            MessageLoc::Chunk {
                file: fi,
                chunk: ci,
                nth,
                channel,
            } => {
                let mut cache = self.cache.lock().unwrap_or_else(|p| p.into_inner());
                let key = (fi, ci, channel);
                if cache.as_ref().map(|c| c.0) != Some(key) {
                    let Storage::McapIndexed {
                        path,
                        file,
                        summary,
                        chunks,
                    } = &self.files[fi]
                    else {
                        return Err(BagError::invalid(
                            &self.origin,
                            "message",
                            "not in an indexed MCAP",
                        ));
                    };
                    let chunk = &chunks[ci];
                    let buf = read_chunk(path, file, chunk)?;
                    let mut msgs = HashMap::new();
                    for (n, m) in stream_chunk(path, summary, chunk, &buf)?.enumerate() {
                        let m = m.map_err(|e| BagError::mcap(path, e))?;
                        if m.channel.id == channel {
                            msgs.insert(n, Arc::from(&m.data[..]));
                        }
                    }
                    *cache = Some((key, msgs));
                }
                let msgs = &cache.as_ref().map(|c| &c.1);
                msgs.and_then(|m| m.get(&nth)).cloned().ok_or_else(|| {
                    BagError::invalid(
                        storage_path(&self.files[fi]),
                        "chunk",
                        "a message changed since the bag was read",
                    )
                })
            }
            MessageLoc::Row { file: fi, id } => {
                let Storage::Db3 { path, conn, .. } = &self.files[fi] else {
                    return Err(BagError::invalid(
                        &self.origin,
                        "message",
                        "not in a SQLite file",
                    ));
                };
                let conn = conn.lock().unwrap_or_else(|p| p.into_inner());
                let data: Vec<u8> = conn
                    .query_row("SELECT data FROM messages WHERE id = ?1", [id], |r| {
                        r.get(0)
                    })
                    .map_err(|e| BagError::sqlite(path, e))?;
                Ok(Arc::from(data))
            }
            MessageLoc::Inline => Err(BagError::invalid(
                &self.origin,
                "message",
                "was only in memory while scanning",
            )),
        }
    }
}

fn storage_path(s: &Storage) -> &Path {
    match s {
        Storage::McapIndexed { path, .. }
        | Storage::McapLinear { path, .. }
        | Storage::Db3 { path, .. } => path,
    }
}

fn storage_topics(s: &Storage) -> Result<Vec<TopicInfo>, BagError> {
    let info = |c: &mcap::Channel<'_>| TopicInfo {
        name: c.topic.clone(),
        type_name: c
            .schema
            .as_ref()
            .map(|s| s.name.clone())
            .unwrap_or_default(),
        encoding: c.message_encoding.clone(),
    };
    Ok(match s {
        Storage::McapIndexed { summary, .. } => {
            let mut chans: Vec<_> = summary.channels.values().collect();
            chans.sort_by_key(|c| c.id);
            chans.into_iter().map(|c| info(c)).collect()
        }
        Storage::McapLinear { path, bytes } => {
            // Every channel record, in file order (a truncated file fails here).
            let mut seen = BTreeMap::new();
            for m in mcap::MessageStream::new(bytes).map_err(|e| BagError::mcap(path, e))? {
                let m = m.map_err(|e| BagError::mcap(path, e))?;
                seen.entry(m.channel.id).or_insert_with(|| info(&m.channel));
            }
            seen.into_values().collect()
        }
        Storage::Db3 { path, conn, .. } => {
            let conn = conn.lock().unwrap_or_else(|p| p.into_inner());
            let sq = |e| BagError::sqlite(path, e);
            let mut stmt = conn
                .prepare("SELECT name, type, serialization_format FROM topics ORDER BY id")
                .map_err(sq)?;
            let rows = stmt
                .query_map([], |r| {
                    Ok(TopicInfo {
                        name: r.get(0)?,
                        type_name: r.get(1)?,
                        encoding: r.get(2)?,
                    })
                })
                .map_err(sq)?;
            rows.collect::<Result<Vec<_>, _>>().map_err(sq)?
        }
    })
}

/// Opens an MCAP: through its summary when it has one with a chunk index,
/// else whole into memory.
fn open_mcap(path: &Path) -> Result<Storage, BagError> {
    let mut file = File::open(path).map_err(|e| BagError::io(path, e))?;
    let len = file.metadata().map_err(|e| BagError::io(path, e))?.len();
    if let Ok(Some(summary)) = read_summary(&mut file, len) {
        let chunked = !summary.chunk_indexes.is_empty();
        let counted = summary.stats.as_ref().map(|s| s.message_count);
        let indexed: u64 = summary
            .chunk_indexes
            .iter()
            .map(|c| c.message_index_offsets.len() as u64)
            .sum();
        // Messages outside chunks (or an empty summary) need the linear read.
        if chunked
            && (counted.is_none() || indexed > 0)
            && summary
                .chunk_indexes
                .iter()
                .all(|c| c.chunk_start_offset + c.chunk_length <= len)
        {
            let mut chunks = summary.chunk_indexes.clone();
            chunks.sort_by_key(|c| c.chunk_start_offset);
            return Ok(Storage::McapIndexed {
                path: path.to_path_buf(),
                file: Mutex::new(file),
                summary: Box::new(summary),
                chunks,
            });
        }
    }
    let mut bytes = Vec::with_capacity(len as usize);
    file.seek(SeekFrom::Start(0))
        .map_err(|e| BagError::io(path, e))?;
    file.read_to_end(&mut bytes)
        .map_err(|e| BagError::io(path, e))?;
    Ok(Storage::McapLinear {
        path: path.to_path_buf(),
        bytes,
    })
}

/// [`mcap::Summary::read`] over a file instead of a slice.
fn read_summary(file: &mut File, len: u64) -> Result<Option<mcap::Summary>, mcap::McapError> {
    let mut reader =
        SummaryReader::new_with_options(SummaryReaderOptions::default().with_file_size(len));
    while let Some(event) = reader.next_event() {
        match event? {
            SummaryReadEvent::ReadRequest(n) => {
                let read = file.read(reader.insert(n))?;
                reader.notify_read(read);
            }
            SummaryReadEvent::SeekRequest(to) => {
                let pos = file.seek(to)?;
                reader.notify_seeked(pos);
            }
        }
    }
    Ok(reader.finish())
}

/// The chunk record's bytes (opcode and length included).
fn read_chunk(path: &Path, file: &Mutex<File>, chunk: &ChunkIndex) -> Result<Vec<u8>, BagError> {
    let mut file = file.lock().unwrap_or_else(|p| p.into_inner());
    let mut buf = vec![0u8; chunk.chunk_length as usize];
    file.seek(SeekFrom::Start(chunk.chunk_start_offset))
        .and_then(|_| file.read_exact(&mut buf))
        .map_err(|e| BagError::io(path, e))?;
    Ok(buf)
}

/// The messages of a chunk read by [`read_chunk`].
fn stream_chunk<'a>(
    path: &Path,
    summary: &'a mcap::Summary,
    chunk: &ChunkIndex,
    buf: &'a [u8],
) -> Result<impl Iterator<Item = mcap::McapResult<mcap::Message<'a>>> + 'a, BagError> {
    let at_start = ChunkIndex {
        chunk_start_offset: 0,
        ..chunk.clone()
    };
    summary
        .stream_chunk(buf, &at_start)
        .map_err(|e| BagError::mcap(path, e))
}

fn open_db3(path: &Path) -> Result<Storage, BagError> {
    if !path.is_file() {
        return Err(BagError::io(
            path,
            std::io::Error::from(std::io::ErrorKind::NotFound),
        ));
    }
    let sq = |e| BagError::sqlite(path, e);
    let conn = rusqlite::Connection::open_with_flags(
        path,
        rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY | rusqlite::OpenFlags::SQLITE_OPEN_NO_MUTEX,
    )
    .map_err(sq)?;
    let topics = {
        let mut stmt = conn.prepare("SELECT id, name FROM topics").map_err(sq)?;
        let rows = stmt
            .query_map([], |r| Ok((r.get::<_, i64>(0)?, r.get::<_, String>(1)?)))
            .map_err(sq)?;
        rows.collect::<Result<HashMap<_, _>, _>>().map_err(sq)?
    };
    Ok(Storage::Db3 {
        path: path.to_path_buf(),
        conn: Mutex::new(conn),
        topics,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::{Header, JointState, Time};
    use crate::write::{BagWriter, Compression, StorageKind};

    fn js(i: i32) -> JointState {
        JointState {
            header: Header {
                stamp: Time { sec: i, nanosec: 0 },
                frame_id: String::new(),
            },
            name: vec!["j".into()],
            position: vec![i as f64],
            ..JointState::default()
        }
    }

    /// Writes 40 messages on /a and /b through `kind`, reads them back by
    /// scanning and fetching.
    fn round_trip(kind: StorageKind, dir: bool) {
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join(if dir {
            "bag".to_string()
        } else {
            match kind {
                StorageKind::Db3 => "b.db3".to_string(),
                StorageKind::Mcap(_) => "b.mcap".to_string(),
            }
        });
        let mut w = if dir {
            BagWriter::create_dir(&path, kind).unwrap()
        } else {
            BagWriter::create(&path, kind).unwrap()
        };
        let a = w.add_topic::<JointState>("/a").unwrap();
        let b = w.add_topic::<JointState>("/b").unwrap();
        for i in 0..40 {
            w.write(if i % 3 == 0 { b } else { a }, i as u64 * 10, &js(i))
                .unwrap();
        }
        w.finish().unwrap();
        assert!(is_bag(&path));
        let bag = Bag::open(&path).unwrap();
        assert_eq!(bag.topics().len(), 2);
        assert_eq!(
            bag.topic("/a").unwrap().type_name,
            "sensor_msgs/msg/JointState"
        );
        let mut got = Vec::new();
        bag.scan(&["/a"], &mut |m| {
            assert_eq!(m.topic, "/a");
            let j: JointState = crate::msg::decode(m.data).unwrap();
            got.push((j.header.stamp.sec, m.log_time, m.loc));
            Ok(ControlFlow::Continue(()))
        })
        .unwrap();
        let want: Vec<i32> = (0..40).filter(|i| i % 3 != 0).collect();
        assert_eq!(got.iter().map(|g| g.0).collect::<Vec<_>>(), want);
        for (sec, log, loc) in got.iter().rev() {
            assert_eq!(*log, *sec as u64 * 10);
            if *loc != MessageLoc::Inline {
                let j: JointState = crate::msg::decode(&bag.fetch(*loc).unwrap()).unwrap();
                assert_eq!(j.header.stamp.sec, *sec);
            }
        }
    }

    #[test]
    fn every_storage_reads_back_what_was_written() {
        round_trip(StorageKind::Mcap(Compression::None), false);
        round_trip(StorageKind::Mcap(Compression::Zstd), true);
        round_trip(StorageKind::Mcap(Compression::Lz4), false);
        round_trip(StorageKind::Db3, false);
        round_trip(StorageKind::Db3, true);
    }

    #[test]
    fn bad_files_are_named() {
        let tmp = tempfile::tempdir().unwrap();
        let p = tmp.path().join("x.mcap");
        std::fs::write(&p, b"not an mcap at all, not at all").unwrap();
        let e = Bag::open(&p).unwrap_err();
        assert!(
            e.to_string()
                .starts_with(&format!("{}: not a readable MCAP", p.display())),
            "{e}"
        );
        let p = tmp.path().join("x.db3");
        std::fs::write(&p, b"not a database, not at all, no").unwrap();
        let e = Bag::open(&p).unwrap_err();
        assert!(
            e.to_string()
                .contains("x.db3: not a readable rosbag2 SQLite"),
            "{e}"
        );
        let d = tmp.path().join("dir");
        std::fs::create_dir(&d).unwrap();
        std::fs::write(
            d.join(METADATA_FILE),
            "rosbag2_bagfile_information:\n  storage_identifier: foo\n",
        )
        .unwrap();
        let e = Bag::open(&d).unwrap_err();
        assert!(e.to_string().contains("storage_identifier"), "{e}");
        let p = tmp.path().join("x.bag");
        std::fs::write(&p, b"").unwrap();
        assert!(Bag::open(&p).unwrap_err().to_string().contains("not a bag"));
    }
}
