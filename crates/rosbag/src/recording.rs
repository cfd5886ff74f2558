//! A depth recording in a bag: the depth image topic, its camera, the
//! frames kept (`start`, `duration`, `every`), optionally a joint-state
//! topic, and the frames as [`DepthFrames`] (and as raw millimetres for
//! [`sequence::Sequence::with_source`]).
//!
//! Depth is carried as millimetres on a 16-bit grid, [`DEPTH_SCALE`]:
//! `16UC1` / `mono16` values are kept exactly; `32FC1` metres are rounded to
//! the nearest millimetre (NaN, ±∞, 0, negative or beyond 65.535 m: no
//! reading). Importing to PNGs and tracking the bag directly so read the
//! same `f32` values.

use std::ops::ControlFlow;
use std::path::Path;
use std::sync::Arc;

use depth_render::Camera;
use depth_render::png::u16_to_depth;
use sequence::{DepthFrames, RawDepthSource, SequenceError, SequenceRobot};

use crate::BagError;
use crate::bag::{Bag, MessageLoc};
use crate::msg::{CameraInfo, Image, ImageHead, JointState, RosMessage, decode};

/// Metres per depth unit of an imported recording (millimetres).
pub const DEPTH_SCALE: f64 = 0.001;

/// The image encodings read as depth.
pub const DEPTH_ENCODINGS: [&str; 3] = ["16UC1", "mono16", "32FC1"];

/// Which topics and frames of a bag to read.
#[derive(Debug, Clone)]
pub struct Selection {
    /// The depth image topic (default: the only `Image` topic with a depth encoding).
    pub depth_topic: Option<String>,
    /// The `CameraInfo` topic (default: `camera_info` beside the image topic).
    pub info_topic: Option<String>,
    /// A `JointState` topic for robot scenes.
    pub joint_topic: Option<String>,
    /// Skip the frames before this many seconds after the first image.
    pub start: f64,
    /// Keep only the frames within this many seconds from `start`.
    pub duration: Option<f64>,
    /// Keep every k-th frame of those (k ≥ 1).
    pub every: usize,
}

impl Default for Selection {
    fn default() -> Self {
        Selection {
            depth_topic: None,
            info_topic: None,
            joint_topic: None,
            start: 0.0,
            duration: None,
            every: 1,
        }
    }
}

/// One kept frame.
#[derive(Debug, Clone)]
struct FrameRef {
    stamp: i64,
    /// Index of the message on its topic (for errors).
    index: usize,
    loc: MessageLoc,
    inline: Option<Arc<[u8]>>,
}

/// The joint-state messages of a topic, by time stamp.
#[derive(Debug, Clone)]
struct JointSamples {
    topic: String,
    samples: Vec<(i64, JointState)>,
}

/// A depth recording of a bag (see the module docs).
#[derive(Debug)]
pub struct DepthRecording {
    bag: Bag,
    depth_topic: String,
    info_topic: String,
    camera: Camera,
    frame_id: String,
    frames: Vec<FrameRef>,
    times: Vec<f64>,
    warnings: Vec<String>,
    joints: Option<JointSamples>,
}

fn bytes_per_pixel(encoding: &str) -> Option<u32> {
    match encoding {
        "16UC1" | "mono16" => Some(2),
        "32FC1" => Some(4),
        _ => None,
    }
}

impl DepthRecording {
    /// Opens the bag at `path` and reads the topics and frames `sel` names,
    /// checking every kept image's encoding and size and the camera. Errors
    /// name the file and the topic.
    pub fn open(path: &Path, sel: &Selection) -> Result<DepthRecording, BagError> {
        if sel.every == 0 {
            return Err(BagError::invalid(path, "every", "must be ≥ 1"));
        }
        if !(sel.start.is_finite() && sel.start >= 0.0) {
            return Err(BagError::invalid(
                path,
                "start",
                format!("must be ≥ 0 seconds, got {}", sel.start),
            ));
        }
        if let Some(d) = sel.duration
            && !(d.is_finite() && d > 0.0)
        {
            return Err(BagError::invalid(
                path,
                "duration",
                format!("must be > 0 seconds, got {d}"),
            ));
        }
        let bag = Bag::open(path)?;
        let depth_topic = match &sel.depth_topic {
            Some(t) => {
                check_type(&bag, t, Image::TYPE)?;
                t.clone()
            }
            None => find_depth_topic(&bag)?,
        };
        let info_topic = match &sel.info_topic {
            Some(t) => t.clone(),
            None => match depth_topic.rfind('/') {
                Some(i) => format!("{}/camera_info", &depth_topic[..i]),
                None => "camera_info".into(),
            },
        };
        if bag.topic(&info_topic).is_none() {
            let infos: Vec<&str> = bag
                .topics()
                .iter()
                .filter(|t| t.type_name == CameraInfo::TYPE)
                .map(|t| t.name.as_str())
                .collect();
            return Err(BagError::invalid(
                bag.path(),
                format!("topic {info_topic}"),
                format!(
                    "no such topic, so no CameraInfo for {depth_topic}; CameraInfo topics in the bag: {} (pick one with --info-topic)",
                    list(&infos)
                ),
            ));
        }
        check_type(&bag, &info_topic, CameraInfo::TYPE)?;
        if let Some(j) = &sel.joint_topic {
            check_type(&bag, j, JointState::TYPE)?;
        }
        let mut frames = Vec::new();
        let mut first: Option<(u32, u32, String)> = None;
        let mut info: Option<CameraInfo> = None;
        let mut joint_msgs: Vec<(i64, JointState)> = Vec::new();
        let (mut n_img, mut n_info, mut n_joint) = (0usize, 0usize, 0usize);
        let mut wanted = vec![depth_topic.as_str(), info_topic.as_str()];
        if let Some(j) = &sel.joint_topic {
            wanted.push(j);
        }
        bag.scan(&wanted, &mut |m| {
            let file = bag.file_of(m.loc).to_path_buf();
            if m.topic == depth_topic {
                let index = n_img;
                n_img += 1;
                let img = ImageHead::decode(m.data)
                    .map_err(|e| decode_error::<Image>(&file, m.topic, index, e))?;
                check_image(&img, &file, m.topic, index, &mut first)?;
                frames.push(FrameRef {
                    stamp: img.header.stamp.nanos(),
                    index,
                    loc: m.loc,
                    inline: matches!(m.loc, MessageLoc::Inline).then(|| Arc::from(m.data)),
                });
            } else if m.topic == info_topic {
                if info.is_none() {
                    info = Some(decode_at(&file, m.topic, n_info, m.data)?);
                }
                n_info += 1;
            } else {
                let js: JointState = decode_at(&file, m.topic, n_joint, m.data)?;
                if js.position.len() != js.name.len() {
                    return Err(BagError::invalid(
                        &file,
                        format!("topic {}: message {n_joint}", m.topic),
                        format!(
                            "has {} names but {} positions",
                            js.name.len(),
                            js.position.len()
                        ),
                    ));
                }
                n_joint += 1;
                joint_msgs.push((js.header.stamp.nanos(), js));
            }
            Ok(ControlFlow::Continue(()))
        })?;
        let origin = bag.path().to_path_buf();
        let Some((width, height, _)) = first else {
            return Err(BagError::invalid(
                &origin,
                format!("topic {depth_topic}"),
                "has no messages",
            ));
        };
        let Some(info) = info else {
            return Err(BagError::invalid(
                &origin,
                format!("topic {info_topic}"),
                format!("has no CameraInfo message, so {depth_topic} has no camera"),
            ));
        };
        frames.sort_by_key(|f| f.stamp);
        if let Some(w) = frames.windows(2).find(|w| w[0].stamp == w[1].stamp) {
            return Err(BagError::invalid(
                &origin,
                format!("topic {depth_topic}: message {}", w[1].index),
                format!(
                    "has the same header stamp as message {} ({} ns)",
                    w[0].index, w[0].stamp
                ),
            ));
        }
        let t0 = frames[0].stamp;
        let span = (frames[frames.len() - 1].stamp - t0) as f64 * 1e-9;
        let kept: Vec<FrameRef> = frames
            .into_iter()
            .filter(|f| {
                let t = (f.stamp - t0) as f64 * 1e-9;
                t >= sel.start - 1e-9 && sel.duration.is_none_or(|d| t < sel.start + d - 1e-9)
            })
            .step_by(sel.every)
            .collect();
        if kept.is_empty() {
            return Err(BagError::invalid(
                &origin,
                format!("topic {depth_topic}"),
                format!(
                    "--start {} --duration {} select no image: the images span {span:.3} s",
                    sel.start,
                    sel.duration.map_or("(all)".into(), |d| d.to_string())
                ),
            ));
        }
        let k0 = kept[0].stamp;
        let times = kept.iter().map(|f| (f.stamp - k0) as f64 * 1e-9).collect();
        let what = format!("topic {info_topic}");
        if (info.width, info.height) != (width, height) {
            return Err(BagError::invalid(
                &origin,
                what,
                format!(
                    "CameraInfo is {}×{} but the images of {depth_topic} are {width}×{height}",
                    info.width, info.height
                ),
            ));
        }
        let k = info.k;
        let camera = Camera {
            width,
            height,
            fx: k[0],
            fy: k[4],
            cx: k[2],
            cy: k[5],
        };
        camera
            .validate()
            .map_err(|e| BagError::invalid(&origin, format!("{what}: K"), e.to_string()))?;
        let mut warnings = Vec::new();
        if info.d.iter().any(|&d| d != 0.0) {
            warnings.push(format!(
                "{}: {what}: distortion {} D = {:?} ignored: the tracker models a pinhole camera (track a rectified depth image where there is one)",
                origin.display(),
                info.distortion_model,
                info.d
            ));
        }
        if k[1] != 0.0 {
            warnings.push(format!(
                "{}: {what}: K has a skew of {} that the pinhole camera ignores",
                origin.display(),
                k[1]
            ));
        }
        if info.binning_x > 1 || info.binning_y > 1 || info.roi.width > 0 || info.roi.height > 0 {
            warnings.push(format!(
                "{}: {what}: binning and region of interest are ignored; K is taken for the full image",
                origin.display()
            ));
        }
        let frame_id = match &kept[0].inline {
            Some(b) => decode::<Image>(b)
                .map(|i| i.header.frame_id)
                .unwrap_or_default(),
            None => decode::<Image>(&bag.fetch(kept[0].loc)?)
                .map(|i| i.header.frame_id)
                .unwrap_or_default(),
        };
        joint_msgs.sort_by_key(|j| j.0);
        let joints = sel.joint_topic.as_ref().map(|t| JointSamples {
            topic: t.clone(),
            samples: joint_msgs,
        });
        if let Some(j) = &joints
            && j.samples.is_empty()
        {
            return Err(BagError::invalid(
                &origin,
                format!("topic {}", j.topic),
                "has no JointState message",
            ));
        }
        Ok(DepthRecording {
            bag,
            depth_topic,
            info_topic,
            camera,
            frame_id,
            frames: kept,
            times,
            warnings,
            joints,
        })
    }

    /// The bag.
    pub fn bag(&self) -> &Bag {
        &self.bag
    }

    /// The depth image topic read.
    pub fn depth_topic(&self) -> &str {
        &self.depth_topic
    }

    /// The CameraInfo topic read.
    pub fn info_topic(&self) -> &str {
        &self.info_topic
    }

    /// The images' `frame_id` (the camera's optical frame).
    pub fn frame_id(&self) -> &str {
        &self.frame_id
    }

    /// What was read but cannot be used (distortion, skew, binning), one
    /// line each, naming the file and the topic.
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// Each kept frame's header stamp, nanoseconds since the epoch.
    pub fn stamps(&self) -> Vec<i64> {
        self.frames.iter().map(|f| f.stamp).collect()
    }

    /// Frame times in seconds after the first kept frame.
    pub fn times(&self) -> &[f64] {
        &self.times
    }

    /// Frame `i` as millimetres (0 = no reading), row-major at the camera's size.
    pub fn raw_frame(&self, i: usize) -> Result<Vec<u16>, BagError> {
        let f = self.frames.get(i).ok_or_else(|| {
            BagError::invalid(
                self.bag.path(),
                format!("topic {}", self.depth_topic),
                format!("frame {i} is out of range"),
            )
        })?;
        let bytes = match &f.inline {
            Some(b) => b.clone(),
            None => self.bag.fetch(f.loc)?,
        };
        let file = self.bag.file_of(f.loc);
        let img: Image = decode_at(file, &self.depth_topic, f.index, &bytes)?;
        let mut first = Some((self.camera.width, self.camera.height, img.encoding.clone()));
        check_image(&head_of(&img), file, &self.depth_topic, f.index, &mut first)?;
        Ok(image_to_mm(&img))
    }

    /// The robots' joints from the joint topic: each robot's joint vector
    /// at the first message, and the ground truth per kept frame
    /// (`[frame][robot][coordinate]`, linearly interpolated to the frame's
    /// stamp, held at the ends). `None` without a joint topic. A JointState
    /// name that no robot has, or a robot coordinate never published, is an
    /// error naming it.
    #[allow(clippy::type_complexity)]
    pub fn joints_for(
        &self,
        robots: &[SequenceRobot],
    ) -> Result<Option<(Vec<Vec<f64>>, Vec<Vec<Vec<f64>>>)>, BagError> {
        let Some(js) = &self.joints else {
            return Ok(None);
        };
        let origin = self.bag.path();
        let what = format!("topic {}", js.topic);
        if robots.is_empty() {
            return Err(BagError::invalid(
                origin,
                what,
                "a joint topic needs a robot in the scene",
            ));
        }
        // Name → (robot, coordinate): `joint` or `robot/joint`.
        let locate = |name: &str| -> Option<(usize, usize)> {
            robots.iter().enumerate().find_map(|(r, rb)| {
                let plain = name
                    .strip_prefix(&format!("{}/", rb.name()))
                    .unwrap_or(name);
                rb.tree()
                    .coordinate_names()
                    .iter()
                    .position(|c| c == plain)
                    .map(|c| (r, c))
            })
        };
        let mut current: Vec<Vec<Option<f64>>> =
            robots.iter().map(|r| vec![None; r.tree().dof()]).collect();
        let mut samples: Vec<(i64, Vec<Vec<f64>>)> = Vec::with_capacity(js.samples.len());
        for (k, (stamp, msg)) in js.samples.iter().enumerate() {
            for (name, &v) in msg.name.iter().zip(&msg.position) {
                let Some((r, c)) = locate(name) else {
                    let known: Vec<String> = robots
                        .iter()
                        .map(|rb| {
                            format!(
                                "robot {} has {}",
                                rb.name(),
                                rb.tree().coordinate_names().join(", ")
                            )
                        })
                        .collect();
                    return Err(BagError::invalid(
                        origin,
                        format!("{what}: message {k}"),
                        format!(
                            "joint `{name}` is not in the robot description ({})",
                            known.join("; ")
                        ),
                    ));
                };
                if !v.is_finite() {
                    return Err(BagError::invalid(
                        origin,
                        format!("{what}: message {k}"),
                        format!("joint `{name}` is {v}"),
                    ));
                }
                current[r][c] = Some(v);
            }
            let full: Option<Vec<Vec<f64>>> = current
                .iter()
                .map(|q| q.iter().copied().collect())
                .collect();
            match full {
                Some(q) => samples.push((*stamp, q)),
                None if k == 0 => {
                    let (r, c) = current
                        .iter()
                        .enumerate()
                        .find_map(|(r, q)| q.iter().position(|v| v.is_none()).map(|c| (r, c)))
                        .unwrap_or((0, 0));
                    return Err(BagError::invalid(
                        origin,
                        format!("{what}: message 0"),
                        format!(
                            "has no value for joint `{}` of robot {}: the first message gives the initial joints",
                            robots[r].tree().coordinate_names()[c],
                            robots[r].name()
                        ),
                    ));
                }
                None => unreachable!("values are only ever added"),
            }
        }
        let initial = samples[0].1.clone();
        let truth = self
            .frames
            .iter()
            .map(|f| interpolate(&samples, f.stamp))
            .collect();
        Ok(Some((initial, truth)))
    }
}

/// The joint vectors at `t`: linear between the samples around it, held
/// at the ends.
fn interpolate(samples: &[(i64, Vec<Vec<f64>>)], t: i64) -> Vec<Vec<f64>> {
    let i = samples.partition_point(|s| s.0 <= t);
    if i == 0 {
        return samples[0].1.clone();
    }
    if i == samples.len() {
        return samples[i - 1].1.clone();
    }
    let (a, b) = (&samples[i - 1], &samples[i]);
    let w = (t - a.0) as f64 / (b.0 - a.0) as f64;
    a.1.iter()
        .zip(&b.1)
        .map(|(qa, qb)| qa.iter().zip(qb).map(|(x, y)| x + w * (y - x)).collect())
        .collect()
}

fn list(items: &[&str]) -> String {
    if items.is_empty() {
        "none".into()
    } else {
        items.join(", ")
    }
}

fn check_type(bag: &Bag, topic: &str, type_name: &str) -> Result<(), BagError> {
    match bag.topic(topic) {
        None => {
            let all: Vec<String> = bag
                .topics()
                .iter()
                .map(|t| format!("{} ({})", t.name, t.type_name))
                .collect();
            Err(BagError::invalid(
                bag.path(),
                format!("topic {topic}"),
                format!(
                    "no such topic; the bag has {}",
                    if all.is_empty() {
                        "none".into()
                    } else {
                        all.join(", ")
                    }
                ),
            ))
        }
        Some(t) if t.type_name != type_name => Err(BagError::invalid(
            bag.path(),
            format!("topic {topic}"),
            format!("is {}, not {type_name}", t.type_name),
        )),
        Some(t) if t.encoding != "cdr" => Err(BagError::invalid(
            bag.path(),
            format!("topic {topic}"),
            format!("messages are `{}`, not cdr", t.encoding),
        )),
        Some(_) => Ok(()),
    }
}

/// The only Image topic whose first message has a depth encoding.
fn find_depth_topic(bag: &Bag) -> Result<String, BagError> {
    let images: Vec<&str> = bag
        .topics()
        .iter()
        .filter(|t| t.type_name == Image::TYPE)
        .map(|t| t.name.as_str())
        .collect();
    if images.is_empty() {
        let all: Vec<String> = bag
            .topics()
            .iter()
            .map(|t| format!("{} ({})", t.name, t.type_name))
            .collect();
        return Err(BagError::invalid(
            bag.path(),
            "depth topic",
            format!(
                "no {} topic in the bag (it has {})",
                Image::TYPE,
                if all.is_empty() {
                    "no topics".into()
                } else {
                    all.join(", ")
                }
            ),
        ));
    }
    let mut encodings: Vec<(String, Option<String>)> =
        images.iter().map(|t| (t.to_string(), None)).collect();
    bag.scan(&images, &mut |m| {
        if let Some(e) = encodings
            .iter_mut()
            .find(|e| e.0 == m.topic && e.1.is_none())
        {
            let file = bag.file_of(m.loc).to_path_buf();
            let img = ImageHead::decode(m.data)
                .map_err(|e| decode_error::<Image>(&file, m.topic, 0, e))?;
            e.1 = Some(img.encoding);
        }
        Ok(if encodings.iter().all(|e| e.1.is_some()) {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        })
    })?;
    let depth: Vec<&(String, Option<String>)> = encodings
        .iter()
        .filter(|e| e.1.as_deref().is_some_and(|x| DEPTH_ENCODINGS.contains(&x)))
        .collect();
    let described: Vec<String> = encodings
        .iter()
        .map(|(t, e)| format!("{t} ({})", e.as_deref().unwrap_or("no messages")))
        .collect();
    match depth.as_slice() {
        [one] => Ok(one.0.clone()),
        [] => Err(BagError::invalid(
            bag.path(),
            "depth topic",
            format!(
                "no Image topic has a depth encoding ({}): {}",
                DEPTH_ENCODINGS.join(", "),
                described.join(", ")
            ),
        )),
        many => Err(BagError::invalid(
            bag.path(),
            "depth topic",
            format!(
                "{} Image topics have a depth encoding, pick one with --depth-topic: {}",
                many.len(),
                many.iter()
                    .map(|e| format!("{} ({})", e.0, e.1.as_deref().unwrap_or("")))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        )),
    }
}

fn decode_at<M: RosMessage>(
    file: &Path,
    topic: &str,
    index: usize,
    data: &[u8],
) -> Result<M, BagError> {
    decode(data).map_err(|e| decode_error::<M>(file, topic, index, e))
}

fn decode_error<M: RosMessage>(file: &Path, topic: &str, index: usize, e: cdr::Error) -> BagError {
    BagError::Decode {
        path: file.to_path_buf(),
        topic: topic.to_string(),
        index,
        type_name: M::TYPE.to_string(),
        source: Box::new(e),
    }
}

/// The [`ImageHead`] of a decoded image.
fn head_of(img: &Image) -> ImageHead {
    ImageHead {
        header: img.header.clone(),
        height: img.height,
        width: img.width,
        encoding: img.encoding.clone(),
        is_bigendian: img.is_bigendian,
        step: img.step,
        data_len: img.data.len() as u32,
    }
}

/// Checks one depth image: a depth encoding, the size and encoding of the
/// first (`first`, set from this one when `None`), `step` and the data length.
fn check_image(
    img: &ImageHead,
    file: &Path,
    topic: &str,
    index: usize,
    first: &mut Option<(u32, u32, String)>,
) -> Result<(), BagError> {
    let what = format!("topic {topic}: message {index}");
    let bad = |reason: String| BagError::invalid(file, &what, reason);
    let Some(bpp) = bytes_per_pixel(&img.encoding) else {
        return Err(bad(format!(
            "encoding `{}` is not a depth encoding ({})",
            img.encoding,
            DEPTH_ENCODINGS.join(", ")
        )));
    };
    if img.width == 0 || img.height == 0 {
        return Err(bad(format!("image is {}×{}", img.width, img.height)));
    }
    match first {
        None => *first = Some((img.width, img.height, img.encoding.clone())),
        Some((w, h, e)) => {
            if (img.width, img.height) != (*w, *h) || img.encoding != *e {
                return Err(bad(format!(
                    "is {}×{} {} but the first image is {w}×{h} {e}",
                    img.width, img.height, img.encoding
                )));
            }
        }
    }
    let row = img.width as u64 * bpp as u64;
    if (img.step as u64) < row {
        return Err(bad(format!(
            "step {} is less than width × {bpp} bytes = {row}",
            img.step
        )));
    }
    let need = img.height as u64 * img.step as u64;
    // The last row's padding may be left out.
    let least = need - (img.step as u64 - row);
    if (img.data_len as u64) < least {
        return Err(bad(format!(
            "data has {} bytes, less than height × step = {} × {} = {need}",
            img.data_len, img.height, img.step
        )));
    }
    Ok(())
}

/// A checked depth image as millimetres (see the module docs).
fn image_to_mm(img: &Image) -> Vec<u16> {
    let (w, h, step) = (img.width as usize, img.height as usize, img.step as usize);
    let be = img.is_bigendian != 0;
    let mut out = Vec::with_capacity(w * h);
    match img.encoding.as_str() {
        "32FC1" => {
            let inv = 1.0 / DEPTH_SCALE;
            for r in 0..h {
                let row = &img.data[r * step..r * step + 4 * w];
                out.extend(row.chunks_exact(4).map(|b| {
                    let b = [b[0], b[1], b[2], b[3]];
                    let m = if be {
                        f32::from_be_bytes(b)
                    } else {
                        f32::from_le_bytes(b)
                    };
                    if !(m.is_finite() && m > 0.0) {
                        return 0;
                    }
                    let v = (m as f64 * inv).round();
                    if v > u16::MAX as f64 { 0 } else { v as u16 }
                }));
            }
        }
        _ => {
            for r in 0..h {
                let row = &img.data[r * step..r * step + 2 * w];
                out.extend(row.chunks_exact(2).map(|b| {
                    if be {
                        u16::from_be_bytes([b[0], b[1]])
                    } else {
                        u16::from_le_bytes([b[0], b[1]])
                    }
                }));
            }
        }
    }
    out
}

fn to_sequence_error(origin: &Path, i: usize, e: BagError) -> SequenceError {
    let origin = origin.display().to_string();
    let text = e.to_string();
    let reason = text
        .strip_prefix(&format!("{origin}: "))
        .unwrap_or(&text)
        .to_string();
    SequenceError::depth(origin, i, reason)
}

impl RawDepthSource for DepthRecording {
    fn raw_frame(&self, i: usize) -> Result<Vec<u16>, SequenceError> {
        DepthRecording::raw_frame(self, i).map_err(|e| to_sequence_error(self.bag.path(), i, e))
    }
}

impl DepthFrames for DepthRecording {
    fn camera(&self) -> &Camera {
        &self.camera
    }

    fn frame_count(&self) -> usize {
        self.frames.len()
    }

    fn time(&self, i: usize) -> f64 {
        self.times[i]
    }

    fn frame(&self, i: usize) -> Result<Vec<f32>, SequenceError> {
        let raw = DepthRecording::raw_frame(self, i)
            .map_err(|e| to_sequence_error(self.bag.path(), i, e))?;
        u16_to_depth(&raw, DEPTH_SCALE).map_err(|e| {
            SequenceError::depth(self.bag.path().display().to_string(), i, e.to_string())
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::Header;

    fn img(encoding: &str, be: bool, step: u32, data: Vec<u8>) -> Image {
        Image {
            header: Header::default(),
            height: 2,
            width: 2,
            encoding: encoding.into(),
            is_bigendian: be as u8,
            step,
            data,
        }
    }

    #[test]
    fn depth_encodings_convert_to_millimetres() {
        // 16UC1 little-endian with 2 bytes of row padding.
        let d = vec![1, 0, 2, 0, 9, 9, 3, 0, 0, 1, 9, 9];
        assert_eq!(image_to_mm(&img("16UC1", false, 6, d)), vec![1, 2, 3, 256]);
        // mono16 big-endian.
        let d = vec![0, 1, 0, 2, 0, 3, 1, 0];
        assert_eq!(image_to_mm(&img("mono16", true, 4, d)), vec![1, 2, 3, 256]);
        // 32FC1: metres to mm; NaN, 0, negative and too far are no reading.
        let vals = [1.2344f32, f32::NAN, -1.0, 70.0];
        let le: Vec<u8> = vals.iter().flat_map(|v| v.to_le_bytes()).collect();
        let be: Vec<u8> = vals.iter().flat_map(|v| v.to_be_bytes()).collect();
        assert_eq!(
            image_to_mm(&img("32FC1", false, 8, le)),
            vec![1234, 0, 0, 0]
        );
        assert_eq!(image_to_mm(&img("32FC1", true, 8, be)), vec![1234, 0, 0, 0]);
    }

    #[test]
    fn image_checks_name_the_topic_and_message() {
        let p = Path::new("x.mcap");
        let mut first = None;
        let e = check_image(
            &head_of(&img("rgb8", false, 6, vec![0; 12])),
            p,
            "/d",
            3,
            &mut first,
        )
        .unwrap_err();
        assert!(
            e.to_string()
                .contains("x.mcap: topic /d: message 3: encoding `rgb8`"),
            "{e}"
        );
        let e = check_image(
            &head_of(&img("16UC1", false, 4, vec![0; 7])),
            p,
            "/d",
            0,
            &mut first,
        )
        .unwrap_err();
        assert!(e.to_string().contains("less than height × step"), "{e}");
        let e = check_image(
            &head_of(&img("16UC1", false, 3, vec![0; 8])),
            p,
            "/d",
            0,
            &mut first,
        )
        .unwrap_err();
        assert!(e.to_string().contains("step 3"), "{e}");
        check_image(
            &head_of(&img("16UC1", false, 4, vec![0; 8])),
            p,
            "/d",
            0,
            &mut first,
        )
        .unwrap();
        let e = check_image(
            &head_of(&img("32FC1", false, 8, vec![0; 16])),
            p,
            "/d",
            1,
            &mut first,
        )
        .unwrap_err();
        assert!(
            e.to_string().contains("the first image is 2×2 16UC1"),
            "{e}"
        );
    }

    #[test]
    fn joints_interpolate_linearly_and_hold_at_the_ends() {
        let s = vec![(10, vec![vec![0.0, 1.0]]), (20, vec![vec![1.0, 3.0]])];
        assert_eq!(interpolate(&s, 5), vec![vec![0.0, 1.0]]);
        assert_eq!(interpolate(&s, 15), vec![vec![0.5, 2.0]]);
        assert_eq!(interpolate(&s, 20), vec![vec![1.0, 3.0]]);
        assert_eq!(interpolate(&s, 25), vec![vec![1.0, 3.0]]);
    }
}
