//! `cpf-tracker import rosbag|bop`: turn a ROS 2 recording or a BOP scene
//! into a sequence directory that `track` reads; and what `track` needs to
//! read a bag directly (the bag flags, [`track_input`]) and to write its
//! estimates as an MCAP (`--bag-out`, [`BagOut`]). The formats are the
//! `rosbag` crate's; this file only maps flags and prints.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context, bail};
use rayon::prelude::*;
use rosbag::estimates::{EstimateWriter, FrameEstimate};
use rosbag::recording::{DEPTH_SCALE, DepthRecording, Selection};
use sequence::{
    FrameDef, GroundTruthFile, Scene, Sequence, SequenceDef, SequenceError, SequenceMeta,
    SequenceWriter, frame_file_name,
};
use tracker::stream::{Estimate, TrackScene};
use tracker::track::TrackError;

/// `import` subcommands.
#[derive(clap::Subcommand)]
pub enum Command {
    /// A ROS 2 bag (a rosbag2 directory, or one .mcap or .db3 file): its depth images become the sequence's PNGs.
    Rosbag(RosbagArgs),
    /// A scene of a BOP dataset split: a sequence that uses the dataset's depth PNGs in place, with its ground truth.
    Bop(BopArgs),
}

/// What to read from a bag (`import rosbag` and `track BAG`).
#[derive(clap::Args, Clone, Debug, Default)]
pub struct BagArgs {
    /// Scene file for a bag: `objects`, `initial_poses` and `robots` as in
    /// sequence.ron (see docs/ros.md). Without it the sequence has no objects.
    #[arg(long, value_name = "SCENE.ron")]
    pub scene: Option<PathBuf>,
    /// Depth image topic of a bag [default: the only sensor_msgs/Image topic with a 16UC1, mono16 or 32FC1 image].
    #[arg(long, value_name = "TOPIC")]
    pub depth_topic: Option<String>,
    /// CameraInfo topic of a bag [default: camera_info beside the depth topic].
    #[arg(long, value_name = "TOPIC")]
    pub info_topic: Option<String>,
    /// JointState topic of a bag, for scenes with robots: its first message
    /// gives the initial joints, and every frame gets the joint values at
    /// its stamp as ground truth.
    #[arg(long, value_name = "TOPIC")]
    pub joint_topic: Option<String>,
    /// Skip a bag's frames before this many seconds after its first image.
    #[arg(long, value_name = "S")]
    pub start: Option<f64>,
    /// Keep a bag's frames within this many seconds from --start.
    #[arg(long, value_name = "D")]
    pub duration: Option<f64>,
    /// Keep every K-th of a bag's frames.
    #[arg(long, value_name = "K")]
    pub every: Option<usize>,
}

impl BagArgs {
    fn selection(&self) -> anyhow::Result<Selection> {
        if self.every == Some(0) {
            bail!("--every: must be ≥ 1");
        }
        if let Some(s) = self.start
            && !(s.is_finite() && s >= 0.0)
        {
            bail!("--start: must be ≥ 0 seconds, got {s}");
        }
        if let Some(d) = self.duration
            && !(d.is_finite() && d > 0.0)
        {
            bail!("--duration: must be > 0 seconds, got {d}");
        }
        Ok(Selection {
            depth_topic: self.depth_topic.clone(),
            info_topic: self.info_topic.clone(),
            joint_topic: self.joint_topic.clone(),
            start: self.start.unwrap_or(0.0),
            duration: self.duration,
            every: self.every.unwrap_or(1),
        })
    }

    /// The first flag given, for the error on a non-bag input.
    fn first_given(&self) -> Option<&'static str> {
        [
            (self.scene.is_some(), "--scene"),
            (self.depth_topic.is_some(), "--depth-topic"),
            (self.info_topic.is_some(), "--info-topic"),
            (self.joint_topic.is_some(), "--joint-topic"),
            (self.start.is_some(), "--start"),
            (self.duration.is_some(), "--duration"),
            (self.every.is_some(), "--every"),
        ]
        .into_iter()
        .find_map(|(given, flag)| given.then_some(flag))
    }
}

/// Flags of `import rosbag`.
#[derive(clap::Args)]
pub struct RosbagArgs {
    /// The bag: a rosbag2 directory (metadata.yaml and its .mcap or .db3 files), or one .mcap or .db3 file.
    pub bag: PathBuf,
    /// The sequence directory to write (created if needed).
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub bag_args: BagArgs,
    /// No summary line.
    #[arg(long, short)]
    pub quiet: bool,
}

/// Flags of `import bop`.
#[derive(clap::Args)]
pub struct BopArgs {
    /// The BOP split directory (holding one directory per scene, e.g. test/).
    pub dir: PathBuf,
    /// The scene number (the directory 000048 is scene 48).
    #[arg(long)]
    pub scene: u32,
    /// The sequence directory to write (its sequence.ron refers to the dataset's PNGs).
    #[arg(long)]
    pub out: PathBuf,
    /// Track only these object ids (comma-separated) [default: every object of the scene].
    #[arg(long, value_delimiter = ',', value_name = "ID,…")]
    pub objects: Vec<u32>,
    /// The file of the models' bounding boxes [default: models_info.json in DIR/../models, DIR/../models_eval or DIR/models].
    #[arg(long, value_name = "FILE")]
    pub models_info: Option<PathBuf>,
    /// Track the listed objects as their bounding boxes even though BOP cannot tell that they are boxes (see docs/ros.md).
    #[arg(long)]
    pub as_boxes: bool,
    /// No summary line.
    #[arg(long, short)]
    pub quiet: bool,
}

/// Runs `import`.
pub fn run(cmd: Command) -> anyhow::Result<()> {
    match cmd {
        Command::Rosbag(a) => import_rosbag(a),
        Command::Bop(a) => import_bop(a),
    }
}

/// A bag opened for tracking or importing: the recording and, with a
/// scene, the sequence's metadata.
struct OpenedBag {
    rec: Arc<DepthRecording>,
    meta: Option<SequenceMeta>,
}

/// Opens `bag` as `args` says, prints the recording's warnings and builds
/// the metadata from the scene file.
fn open_bag(bag: &Path, args: &BagArgs) -> anyhow::Result<OpenedBag> {
    let sel = args.selection()?;
    let rec = DepthRecording::open(bag, &sel)?;
    for w in rec.warnings() {
        crate::console::note(format_args!("warning: {w}"));
    }
    let meta = match &args.scene {
        None => {
            if args.joint_topic.is_some() {
                bail!("--joint-topic: needs a robot, from --scene");
            }
            None
        }
        Some(path) => {
            let scene = Scene::load(path)?;
            let mut robots = scene.robots;
            let mut gt_joints = None;
            if let Some((initial, truth)) = rec.joints_for(&robots)? {
                robots = robots
                    .into_iter()
                    .zip(initial)
                    .map(|(r, q)| r.with_initial_joints(q))
                    .collect();
                gt_joints = Some(truth);
            }
            Some(SequenceMeta {
                camera: *sequence::DepthFrames::camera(&rec),
                depth_scale: DEPTH_SCALE,
                objects: scene.objects,
                times: rec.times().to_vec(),
                initial_poses: scene.initial_poses,
                ground_truth: None,
                robots,
                ground_truth_joints: gt_joints,
            })
        }
    };
    Ok(OpenedBag {
        rec: Arc::new(rec),
        meta,
    })
}

fn import_rosbag(a: RosbagArgs) -> anyhow::Result<()> {
    let opened = open_bag(&a.bag, &a.bag_args)?;
    let rec = opened.rec;
    let camera = *sequence::DepthFrames::camera(&*rec);
    let origin = a.bag.display().to_string();
    // Check the whole description before writing anything.
    if let Some(meta) = &opened.meta {
        Sequence::with_source(meta.clone(), &origin, rec.clone())?;
    }
    let w = SequenceWriter::create(&a.out, camera, DEPTH_SCALE)?;
    let n = rec.times().len();
    // Read in order (each chunk is decompressed once), encode the PNGs in parallel.
    const BATCH: usize = 16;
    for start in (0..n).step_by(BATCH) {
        let raws = (start..n.min(start + BATCH))
            .map(|i| rec.raw_frame(i).map(|r| (i, r)))
            .collect::<Result<Vec<_>, _>>()?;
        raws.into_par_iter()
            .try_for_each(|(i, raw)| w.write_raw_frame(i, raw))?;
    }
    match &opened.meta {
        Some(meta) => {
            w.finish(meta)?;
        }
        None => {
            // No objects yet: a sequence.ron for the user to complete.
            let def = SequenceDef {
                camera,
                depth_scale: DEPTH_SCALE,
                objects: Vec::new(),
                frames: rec
                    .times()
                    .iter()
                    .enumerate()
                    .map(|(i, &time)| FrameDef {
                        time,
                        depth: frame_file_name(i),
                    })
                    .collect(),
                initial_poses: Vec::new(),
                ground_truth: None,
                robots: Vec::new(),
                ground_truth_joints: None,
            };
            let path = a.out.join(sequence::SEQUENCE_FILE);
            let text =
                ron::ser::to_string_pretty(&def, ron::ser::PrettyConfig::new().depth_limit(2))
                    .with_context(|| format!("{}: cannot serialise", path.display()))?;
            depth_render::atomic::write_atomic(&path, text.as_bytes())
                .with_context(|| format!("{}: cannot write", path.display()))?;
        }
    }
    if !a.quiet {
        crate::console::say(format_args!(
            "imported {n} frames of {} ({}×{}) from {} -> {}{}",
            rec.depth_topic(),
            camera.width,
            camera.height,
            a.bag.display(),
            a.out.display(),
            if opened.meta.is_none() {
                "; no objects yet: add them to sequence.ron, or import again with --scene SCENE.ron"
            } else {
                ""
            }
        ))?;
    }
    Ok(())
}

fn import_bop(a: BopArgs) -> anyhow::Result<()> {
    let opts = rosbag::bop::ImportOptions {
        scene: a.scene,
        objects: a.objects.clone(),
        models_info: a.models_info.clone(),
        as_boxes: a.as_boxes,
    };
    let (seq, notes) = rosbag::bop::import(&a.dir, &a.out, &opts)?;
    for n in notes {
        crate::console::note(format_args!("note: {n}"));
    }
    if !a.quiet {
        crate::console::say(format_args!(
            "imported {} frames of BOP scene {} with {} objects -> {}",
            seq.frame_count(),
            a.scene,
            seq.objects().len(),
            a.out.display()
        ))?;
    }
    Ok(())
}

/// What `track` reads: a sequence, and for a bag its stamps and camera frame.
pub struct TrackInput {
    /// The sequence (for a bag: its frames read from the bag on demand).
    pub seq: Sequence,
    /// Each frame's stamp, nanoseconds (a sequence's times for a directory).
    pub stamps: Vec<i64>,
    /// The camera's frame id.
    pub frame_id: String,
    /// A sequence directory's ground truth, left in its file to be read
    /// frame by frame (`None`: none, or it is in `seq`).
    pub truth: Option<GroundTruthFile>,
}

/// The sequence `track` tracks: `input` is a sequence directory or a bag.
pub fn track_input(input: &Path, args: &BagArgs) -> anyhow::Result<TrackInput> {
    if !rosbag::bag::is_bag(input) || input.join(sequence::SEQUENCE_FILE).is_file() {
        if let Some(flag) = args.first_given() {
            bail!(
                "{flag}: only for a ROS 2 bag, and {} is a sequence directory",
                input.display()
            );
        }
        let (seq, truth) = Sequence::load_streaming(input).map_err(|e| match &e {
            SequenceError::Invalid { field, .. } if field == "objects" => anyhow::anyhow!(
                "{e}: describe the objects in sequence.ron (as in a scene file, see docs/ros.md), or import the recording again with --scene SCENE.ron"
            ),
            _ => e.into(),
        })?;
        let stamps = seq
            .times()
            .iter()
            .map(|t| (t * 1e9).round() as i64)
            .collect();
        return Ok(TrackInput {
            seq,
            stamps,
            frame_id: "camera".into(),
            truth,
        });
    }
    let opened = open_bag(input, args)?;
    let Some(meta) = opened.meta else {
        bail!(
            "{}: no objects to track: describe them in a scene file and give it with --scene SCENE.ron (see docs/ros.md)",
            input.display()
        );
    };
    let rec = opened.rec;
    let stamps = rec.stamps();
    let frame_id = rec.frame_id().to_string();
    let seq = Sequence::with_source(meta, &input.display().to_string(), rec)?;
    Ok(TrackInput {
        seq,
        stamps,
        frame_id,
        truth: None,
    })
}

/// `--bag-out`: the estimates written frame by frame as an MCAP.
pub struct BagOut {
    writer: EstimateWriter,
    path: PathBuf,
    stamps: Vec<i64>,
    boxes: usize,
}

impl BagOut {
    /// Starts `path` for the estimates of `scene` (the sequence `seq`).
    pub fn create(
        path: &Path,
        seq: &Sequence,
        scene: &TrackScene,
        stamps: Vec<i64>,
        frame_id: &str,
    ) -> anyhow::Result<BagOut> {
        if path.exists() {
            std::fs::remove_file(path)
                .with_context(|| format!("{}: cannot replace", path.display()))?;
        }
        let mut names = scene.box_names.clone();
        let mut shapes = scene.box_shapes.clone();
        for rb in seq.robots() {
            names.extend(
                rb.tree()
                    .links()
                    .iter()
                    .map(|l| format!("{}/{}", rb.name(), l.name)),
            );
            shapes.extend(rb.tree().shapes());
        }
        let writer = EstimateWriter::create(
            path,
            *seq.camera(),
            frame_id,
            names,
            shapes,
            scene.box_names.len(),
        )
        .with_context(|| format!("--bag-out: {}", path.display()))?;
        Ok(BagOut {
            writer,
            path: path.to_path_buf(),
            stamps,
            boxes: scene.box_names.len(),
        })
    }

    /// Writes one frame's estimate and observed depth.
    pub fn frame(&mut self, est: &Estimate, depth: &[f32]) -> Result<(), TrackError> {
        let mut poses = est.boxes.clone();
        poses.extend(est.links.iter().copied());
        let confidences: Vec<Option<f64>> = est.status.iter().map(|s| s.confidence).collect();
        debug_assert_eq!(confidences.len(), self.boxes);
        let stamp = self
            .stamps
            .get(est.frame)
            .copied()
            .unwrap_or((est.time * 1e9) as i64);
        self.writer
            .write(&FrameEstimate {
                stamp,
                poses: &poses,
                confidences: &confidences,
                shape_poses: &est.shape_poses,
                depth,
            })
            .map_err(|e| TrackError::Output {
                what: format!("{}: cannot write", self.path.display()),
                source: Box::new(e),
            })
    }

    /// Finishes the file (renamed to its final name now).
    pub fn finish(self) -> anyhow::Result<()> {
        self.writer.finish()?;
        Ok(())
    }
}
