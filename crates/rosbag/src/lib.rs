//! `rosbag`: ROS 2 recordings and BOP scenes as input for the tracker, and
//! the tracker's estimates as a ROS 2 bag.
//!
//! - [`bag`]: a rosbag2 recording (a directory with `metadata.yaml`, or a
//!   single `.mcap` or `.db3`) as topics and raw CDR messages; MCAP chunks
//!   uncompressed, zstd or lz4 (the `mcap` crate), SQLite through
//!   `rusqlite`.
//! - [`msg`]: the ROS 2 message types read and written, each defined once
//!   (a serde struct for the `cdr` crate and its `ros2msg` definition), so
//!   the reader and the writer cannot disagree.
//! - [`recording`]: a depth topic with its camera (and a joint-state
//!   topic) as [`sequence::DepthFrames`]; what `cpf-tracker import rosbag`
//!   writes as a sequence and `cpf-tracker track BAG` tracks directly.
//! - [`write`]: writing bags (MCAP or `.db3`, alone or as a rosbag2
//!   directory); [`estimates`]: the estimates as an MCAP for Foxglove and
//!   RViz 2.
//! - [`bop`]: a scene of a BOP dataset split as a sequence that references
//!   the dataset's depth PNGs in place.
//!
//! BOP lives here rather than in a crate of its own: it is the other
//! "recorded dataset in, sequence out" importer, it shares this crate's
//! error type and its way of building sequences, and it is a few hundred
//! lines with one dependency (`serde_json`) — a crate of its own would add
//! a manifest and no separation worth having.
//!
//! Start with [`recording::DepthRecording::open`]:
//!
//! ```no_run
//! use rosbag::recording::{DepthRecording, Selection};
//! use sequence::DepthFrames;
//! # fn main() -> Result<(), rosbag::BagError> {
//! let rec = DepthRecording::open(std::path::Path::new("my_bag"), &Selection::default())?;
//! println!("{} frames of {}", rec.frame_count(), rec.depth_topic());
//! let depth = rec.frame(0)?; // metres, +inf = no reading
//! # Ok(()) }
//! ```

#![forbid(unsafe_code)]

pub mod bag;
pub mod bop;
mod error;
pub mod estimates;
pub mod msg;
pub mod recording;
pub mod write;

pub use error::BagError;
