//! The tracker's estimates as a ROS 2 MCAP that Foxglove and RViz 2 open
//! directly: on each frame's time stamp, `/tf` (`tf2_msgs/msg/TFMessage`:
//! camera frame → each box, and → each robot link), `/estimates/boxes`
//! (`visualization_msgs/msg/MarkerArray`: a cube per box, coloured by its
//! confidence from red (0) to green (1), grey without one; grey cubes for
//! the links' boxes) and the observed depth as `/camera/depth/image`
//! (`16UC1` millimetres) with its `/camera/depth/camera_info`.

use std::path::Path;

use depth_render::{Camera, Shape};
use nalgebra::Isometry3;

use crate::BagError;
use crate::msg::{
    CameraInfo, ColorRgba, Header, Image, Marker, MarkerArray, Point, Pose, Quaternion, TfMessage,
    Time, Transform, TransformStamped, Vector3,
};
use crate::write::{BagWriter, Compression, StorageKind, TopicId};

/// The topics [`EstimateWriter`] writes.
pub const TOPICS: [&str; 4] = [
    "/tf",
    "/estimates/boxes",
    "/camera/depth/image",
    "/camera/depth/camera_info",
];

/// Writes the estimates of a run, frame by frame (see the module docs).
#[derive(Debug)]
pub struct EstimateWriter {
    out: BagWriter,
    camera: Camera,
    frame_id: String,
    names: Vec<String>,
    shapes: Vec<Shape>,
    boxes: usize,
    topics: [TopicId; 4],
}

/// One frame's estimate for [`EstimateWriter::write`].
#[derive(Debug, Clone, Copy)]
pub struct FrameEstimate<'a> {
    /// Nanoseconds since the epoch (the recording's stamp).
    pub stamp: i64,
    /// Camera-from-object of every named frame: the boxes, then the links.
    pub poses: &'a [Isometry3<f64>],
    /// Each box's confidence (0–1), where it has one.
    pub confidences: &'a [Option<f64>],
    /// Camera-from-shape of every shape (the boxes, then the links' boxes).
    pub shape_poses: &'a [Isometry3<f64>],
    /// The observed depth (metres, +∞ = no reading) at the camera's size.
    pub depth: &'a [f32],
}

fn pose(p: &Isometry3<f64>) -> (Vector3, Quaternion) {
    let t = p.translation.vector;
    let q = p.rotation.quaternion();
    (
        Vector3 {
            x: t.x,
            y: t.y,
            z: t.z,
        },
        Quaternion {
            x: q.i,
            y: q.j,
            z: q.k,
            w: q.w,
        },
    )
}

impl EstimateWriter {
    /// Starts `path` for a camera whose frame is `frame_id`; `names` are the
    /// TF child frames (the first `boxes` are boxes, the rest robot links),
    /// `shapes` the shapes drawn as cubes (the first `boxes` are the boxes).
    pub fn create(
        path: &Path,
        camera: Camera,
        frame_id: &str,
        names: Vec<String>,
        shapes: Vec<Shape>,
        boxes: usize,
    ) -> Result<EstimateWriter, BagError> {
        let mut out = BagWriter::create(path, StorageKind::Mcap(Compression::Zstd))?;
        let topics = [
            out.add_topic::<TfMessage>(TOPICS[0])?,
            out.add_topic::<MarkerArray>(TOPICS[1])?,
            out.add_topic::<Image>(TOPICS[2])?,
            out.add_topic::<CameraInfo>(TOPICS[3])?,
        ];
        Ok(EstimateWriter {
            out,
            camera,
            frame_id: if frame_id.is_empty() {
                "camera".into()
            } else {
                frame_id.into()
            },
            names,
            shapes,
            boxes,
            topics,
        })
    }

    /// Writes one frame's messages.
    pub fn write(&mut self, f: &FrameEstimate<'_>) -> Result<(), BagError> {
        let stamp = Time::from_nanos(f.stamp);
        let log_time = f.stamp.max(0) as u64;
        let header = Header {
            stamp,
            frame_id: self.frame_id.clone(),
        };
        let tf = TfMessage {
            transforms: self
                .names
                .iter()
                .zip(f.poses)
                .map(|(name, p)| {
                    let (translation, rotation) = pose(p);
                    TransformStamped {
                        header: header.clone(),
                        child_frame_id: name.clone(),
                        transform: Transform {
                            translation,
                            rotation,
                        },
                    }
                })
                .collect(),
        };
        self.out.write(self.topics[0], log_time, &tf)?;
        let mut markers = vec![Marker {
            header: header.clone(),
            action: Marker::DELETEALL,
            ..Marker::default()
        }];
        for (i, (shape, p)) in self.shapes.iter().zip(f.shape_poses).enumerate() {
            let Shape::Box { size } = shape;
            let (t, rotation) = pose(p);
            let is_box = i < self.boxes;
            let color = match f.confidences.get(i).copied().flatten().filter(|_| is_box) {
                Some(c) => {
                    let c = c.clamp(0.0, 1.0) as f32;
                    ColorRgba {
                        r: 1.0 - c,
                        g: c,
                        b: 0.1,
                        a: 0.7,
                    }
                }
                None => ColorRgba {
                    r: 0.6,
                    g: 0.6,
                    b: 0.6,
                    a: 0.6,
                },
            };
            markers.push(Marker {
                header: header.clone(),
                ns: if is_box {
                    "boxes".into()
                } else {
                    "links".into()
                },
                id: if is_box {
                    i as i32
                } else {
                    (i - self.boxes) as i32
                },
                kind: Marker::CUBE,
                action: Marker::ADD,
                pose: Pose {
                    position: Point {
                        x: t.x,
                        y: t.y,
                        z: t.z,
                    },
                    orientation: rotation,
                },
                scale: Vector3 {
                    x: size[0],
                    y: size[1],
                    z: size[2],
                },
                color,
                text: self
                    .names
                    .get(i)
                    .cloned()
                    .filter(|_| is_box)
                    .unwrap_or_default(),
                ..Marker::default()
            });
        }
        self.out
            .write(self.topics[1], log_time, &MarkerArray { markers })?;
        let (w, h) = (self.camera.width, self.camera.height);
        let mut data = Vec::with_capacity(f.depth.len() * 2);
        for &d in f.depth {
            let mm = if d.is_finite() && d > 0.0 {
                (d as f64 * 1e3).round()
            } else {
                0.0
            };
            let v = if mm > u16::MAX as f64 { 0 } else { mm as u16 };
            data.extend_from_slice(&v.to_le_bytes());
        }
        let image = Image {
            header: header.clone(),
            height: h,
            width: w,
            encoding: "16UC1".into(),
            is_bigendian: 0,
            step: 2 * w,
            data,
        };
        self.out.write(self.topics[2], log_time, &image)?;
        let c = &self.camera;
        let info = CameraInfo {
            header,
            height: h,
            width: w,
            distortion_model: "plumb_bob".into(),
            d: vec![0.0; 5],
            k: [c.fx, 0.0, c.cx, 0.0, c.fy, c.cy, 0.0, 0.0, 1.0],
            r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            p: [
                c.fx, 0.0, c.cx, 0.0, 0.0, c.fy, c.cy, 0.0, 0.0, 0.0, 1.0, 0.0,
            ],
            ..CameraInfo::default()
        };
        self.out.write(self.topics[3], log_time, &info)
    }

    /// Finishes the file and renames it to its final name.
    pub fn finish(self) -> Result<(), BagError> {
        self.out.finish()
    }
}
