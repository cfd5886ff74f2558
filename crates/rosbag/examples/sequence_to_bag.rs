//! Writes a sequence directory's depth frames as a ROS 2 bag: a rosbag2
//! directory with one zstd MCAP (or a `.db3` when OUT ends so), the frames
//! as `16UC1` images on `/camera/depth/image_raw` and their CameraInfo on
//! `/camera/depth/camera_info`, stamped from 1.7e9 s on.
//!
//! ```sh
//! cargo run --release -p rosbag --example sequence_to_bag -- SEQ_DIR OUT
//! ```

use std::path::PathBuf;

use rosbag::msg::{CameraInfo, Header, Image, Time};
use rosbag::write::{BagWriter, Compression, StorageKind};
use sequence::Sequence;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let [_, seq, out] = args.as_slice() else {
        return Err("usage: sequence_to_bag SEQ_DIR OUT".into());
    };
    let seq = Sequence::load(&PathBuf::from(seq))?;
    if (seq.depth_scale() - 0.001).abs() > 1e-12 {
        return Err("the sequence's depth_scale must be 0.001 (millimetres)".into());
    }
    let out = PathBuf::from(out);
    let kind = if out.extension().is_some_and(|e| e == "db3") {
        StorageKind::Db3
    } else {
        StorageKind::Mcap(Compression::Zstd)
    };
    let mut w = BagWriter::create_dir(&out, kind)?;
    let img = w.add_topic::<Image>("/camera/depth/image_raw")?;
    let info = w.add_topic::<CameraInfo>("/camera/depth/camera_info")?;
    let c = *seq.camera();
    for i in 0..seq.frame_count() {
        let ns = 1_700_000_000_000_000_000i64 + (seq.times()[i] * 1e9).round() as i64;
        let header = Header {
            stamp: Time::from_nanos(ns),
            frame_id: "camera_depth_optical_frame".into(),
        };
        let raw = seq.load_frame_raw(i)?;
        let data = raw.iter().flat_map(|v| v.to_le_bytes()).collect();
        w.write(
            info,
            ns as u64,
            &CameraInfo {
                header: header.clone(),
                height: c.height,
                width: c.width,
                distortion_model: "plumb_bob".into(),
                d: vec![0.0; 5],
                k: [c.fx, 0.0, c.cx, 0.0, c.fy, c.cy, 0.0, 0.0, 1.0],
                ..CameraInfo::default()
            },
        )?;
        w.write(
            img,
            ns as u64,
            &Image {
                header,
                height: c.height,
                width: c.width,
                encoding: "16UC1".into(),
                is_bigendian: 0,
                step: 2 * c.width,
                data,
            },
        )?;
    }
    w.finish()?;
    println!("wrote {} frames to {}", seq.frame_count(), out.display());
    Ok(())
}
