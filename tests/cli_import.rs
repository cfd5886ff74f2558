//! End-to-end tests of `cpf-tracker import rosbag`, `track BAG` and
//! `track --bag-out`: bags are written in rosbag2's layout (schemas
//! `ros2msg`, messages `cdr`) from a tiny simulated sequence — MCAP
//! uncompressed, zstd and lz4, and `.db3`; `16UC1` and `32FC1`; a padded
//! `step`; a big-endian image; an unrelated topic between the images — and
//! importing each, or tracking it directly, gives the tracks of the PNG
//! sequence. Bad input fails with one line naming the file and the topic,
//! exit code 2, and no finished-looking output.

use std::path::{Path, PathBuf};
use std::process::Output;

use rosbag::msg::{CameraInfo, Header, Image, JointState, RosMessage, TfMessage, Time, decode};
use rosbag::write::{BagWriter, Compression, StorageKind};
use sequence::{SceneDef, Sequence};

mod common;

use common::{assert_one_error_line, bin, ok, read, simulate};

const FRAMES: usize = 5;
/// The recording's first stamp: an epoch time, as a real bag has.
const T0_NS: i64 = 1_700_000_000_123_456_789;

/// How the test bag stores its images.
#[derive(Clone, Copy)]
struct Enc {
    float: bool,
    pad: u32,
    big_endian: bool,
}

const MM: Enc = Enc {
    float: false,
    pad: 0,
    big_endian: false,
};

fn stamp(t: f64) -> i64 {
    T0_NS + (t * 1e9).round() as i64
}

fn header(ns: i64) -> Header {
    Header {
        stamp: Time::from_nanos(ns),
        frame_id: "camera_depth_optical_frame".into(),
    }
}

/// The image of raw millimetres `raw` encoded as `enc` says.
fn image(raw: &[u16], w: u32, h: u32, ns: i64, enc: Enc) -> Image {
    let bpp = if enc.float { 4 } else { 2 };
    let step = w * bpp + enc.pad;
    let mut data = Vec::with_capacity((step * h) as usize);
    for r in 0..h as usize {
        for &v in &raw[r * w as usize..(r + 1) * w as usize] {
            if enc.float {
                let m = if v == 0 {
                    f32::NAN
                } else {
                    (v as f64 * 1e-3) as f32
                };
                data.extend(if enc.big_endian {
                    m.to_be_bytes()
                } else {
                    m.to_le_bytes()
                });
            } else {
                data.extend(if enc.big_endian {
                    v.to_be_bytes()
                } else {
                    v.to_le_bytes()
                });
            }
        }
        data.extend(std::iter::repeat_n(0xAB, enc.pad as usize));
    }
    Image {
        header: header(ns),
        height: h,
        width: w,
        encoding: if enc.float { "32FC1" } else { "16UC1" }.into(),
        is_bigendian: enc.big_endian as u8,
        step,
        data,
    }
}

fn camera_info(seq: &Sequence, ns: i64) -> CameraInfo {
    let c = seq.camera();
    CameraInfo {
        header: header(ns),
        height: c.height,
        width: c.width,
        distortion_model: "plumb_bob".into(),
        d: vec![0.0; 5],
        k: [c.fx, 0.0, c.cx, 0.0, c.fy, c.cy, 0.0, 0.0, 1.0],
        ..CameraInfo::default()
    }
}

/// Writes the frames of `seq` as a bag (a rosbag2 directory when `dir`,
/// else one file at `path`): the depth images on
/// `/camera/depth/image_raw`, their CameraInfo beside them, and an
/// unrelated `/tf` message between the images.
fn write_bag(seq: &Sequence, path: &Path, kind: StorageKind, dir: bool, enc: Enc) {
    let mut w = if dir {
        BagWriter::create_dir(path, kind).unwrap()
    } else {
        BagWriter::create(path, kind).unwrap()
    };
    let img = w.add_topic::<Image>("/camera/depth/image_raw").unwrap();
    let tf = w.add_topic::<TfMessage>("/tf").unwrap();
    let info = w
        .add_topic::<CameraInfo>("/camera/depth/camera_info")
        .unwrap();
    let c = seq.camera();
    for i in 0..seq.frame_count() {
        let ns = stamp(seq.times()[i]);
        let raw = seq.load_frame_raw(i).unwrap();
        w.write(info, ns as u64, &camera_info(seq, ns)).unwrap();
        w.write(img, ns as u64, &image(&raw, c.width, c.height, ns, enc))
            .unwrap();
        w.write(tf, ns as u64 + 1000, &TfMessage::default())
            .unwrap();
    }
    w.finish().unwrap();
}

/// The scene file of `seq`: its objects and initial poses.
fn write_scene(seq: &Sequence, path: &Path) {
    let def = SceneDef {
        objects: seq.objects().to_vec(),
        initial_poses: seq
            .initial_poses()
            .iter()
            .map(depth_render::QuaternionPoseDef::from_isometry)
            .collect(),
        robots: Vec::new(),
    };
    std::fs::write(
        path,
        ron::ser::to_string_pretty(&def, Default::default()).unwrap(),
    )
    .unwrap();
}

fn import(bag: &Path, out: &Path, extra: &[&str]) -> Output {
    bin()
        .args(["import", "rosbag"])
        .arg(bag)
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .unwrap()
}

const TRACK: [&str; 6] = ["--evals", "300", "--seed", "5", "--quiet", "--downsample"];

fn track(input: &Path, out: &Path, extra: &[&str]) -> String {
    let o = common::track(input, out, &[&TRACK[..], &["16"], extra].concat());
    ok(&o);
    read(&out.join("poses.csv"))
}

/// A simulated sequence whose times are put on the nanosecond grid of a
/// bag's stamps (a particle filter's tracks depend on every bit of the
/// frame intervals, and 1/30 s is not a whole number of nanoseconds).
fn sim(tmp: &Path) -> (PathBuf, Sequence) {
    let raw = tmp.join("sim");
    simulate(&raw, 1, FRAMES);
    let sim = Sequence::load(&raw).unwrap();
    let mut meta = sim.meta();
    meta.times = meta
        .times
        .iter()
        .map(|&t| (stamp(t) - T0_NS) as f64 * 1e-9)
        .collect();
    let dir = tmp.join("seq");
    let w = sequence::SequenceWriter::create(&dir, meta.camera, meta.depth_scale).unwrap();
    for i in 0..sim.frame_count() {
        w.write_raw_frame(i, sim.load_frame_raw(i).unwrap())
            .unwrap();
    }
    let seq = w.finish(&meta).unwrap();
    (dir, seq)
}

#[test]
fn every_bag_layout_imports_and_tracks_like_the_png_sequence() {
    let tmp = tempfile::tempdir().unwrap();
    let (dir, seq) = sim(tmp.path());
    let scene = tmp.path().join("scene.ron");
    write_scene(&seq, &scene);
    let reference = track(&dir, &tmp.path().join("ref"), &[]);
    let cases: [(&str, StorageKind, bool, Enc); 5] = [
        ("plain_mcap", StorageKind::Mcap(Compression::None), true, MM),
        (
            "zstd.mcap",
            StorageKind::Mcap(Compression::Zstd),
            false,
            Enc {
                float: true,
                pad: 6,
                big_endian: false,
            },
        ),
        (
            "lz4.mcap",
            StorageKind::Mcap(Compression::Lz4),
            false,
            Enc {
                float: false,
                pad: 2,
                big_endian: true,
            },
        ),
        (
            "sqlite",
            StorageKind::Db3,
            true,
            Enc {
                float: true,
                pad: 0,
                big_endian: true,
            },
        ),
        ("single.db3", StorageKind::Db3, false, MM),
    ];
    for (name, kind, as_dir, enc) in cases {
        let bag = tmp.path().join(name);
        write_bag(&seq, &bag, kind, as_dir, enc);
        let imported = tmp.path().join(format!("{name}-seq"));
        let s = ok(&import(
            &bag,
            &imported,
            &["--scene", scene.to_str().unwrap()],
        ));
        assert!(
            s.contains(&format!(
                "imported {FRAMES} frames of /camera/depth/image_raw"
            )),
            "{s}"
        );
        let back = Sequence::load(&imported).unwrap();
        assert_eq!(back.camera(), seq.camera());
        for i in 0..FRAMES {
            assert_eq!(
                back.load_frame(i).unwrap(),
                seq.load_frame(i).unwrap(),
                "{name} frame {i}"
            );
        }
        assert_eq!(back.times(), seq.times());
        let via_import = track(&imported, &tmp.path().join(format!("{name}-out")), &[]);
        assert_eq!(via_import, reference, "{name}: the PNG sequence's tracks");
        // Tracking the bag directly gives exactly the imported sequence's tracks.
        let direct = track(
            &bag,
            &tmp.path().join(format!("{name}-direct")),
            &["--scene", scene.to_str().unwrap()],
        );
        assert_eq!(direct, via_import, "{name}");
    }
}

#[test]
fn start_duration_and_every_pick_frames_and_times_restart_at_zero() {
    let tmp = tempfile::tempdir().unwrap();
    let (_, seq) = sim(tmp.path());
    let bag = tmp.path().join("b.mcap");
    write_bag(&seq, &bag, StorageKind::Mcap(Compression::Zstd), false, MM);
    let out = tmp.path().join("o");
    // Frames at 1/30 s: from 0.03 s on, within 0.1 s, every 2nd: frames 1 and 3.
    ok(&import(
        &bag,
        &out,
        &[
            "--start",
            "0.03",
            "--duration",
            "0.1",
            "--every",
            "2",
            "--quiet",
        ],
    ));
    let text = read(&out.join("sequence.ron"));
    assert!(text.contains("objects: []"), "{text}");
    let def: sequence::SequenceDef = ron::from_str(&text).unwrap();
    assert_eq!(def.frames.len(), 2);
    assert_eq!(def.frames[0].time, 0.0);
    let dt = (stamp(seq.times()[3]) - stamp(seq.times()[1])) as f64 * 1e-9;
    assert_eq!(def.frames[1].time, dt);
    // Without objects, track says how to add them, on one line.
    let o = common::track(&out, &tmp.path().join("t"), &[]);
    assert_one_error_line(&o, &["objects", "--scene"]);
    let o = common::track(&bag, &tmp.path().join("t"), &[]);
    assert_one_error_line(&o, &["b.mcap", "--scene"]);
}

#[test]
fn bag_out_writes_tf_markers_and_depth_that_decode() {
    let tmp = tempfile::tempdir().unwrap();
    let (_, seq) = sim(tmp.path());
    let scene = tmp.path().join("scene.ron");
    write_scene(&seq, &scene);
    let bag = tmp.path().join("b.mcap");
    write_bag(&seq, &bag, StorageKind::Mcap(Compression::Zstd), false, MM);
    let est = tmp.path().join("est.mcap");
    let out = tmp.path().join("o");
    track(
        &bag,
        &out,
        &[
            "--scene",
            scene.to_str().unwrap(),
            "--bag-out",
            est.to_str().unwrap(),
        ],
    );
    let bytes = std::fs::read(&est).unwrap();
    let mut counts = std::collections::BTreeMap::<String, usize>::new();
    let mut stamps = Vec::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let schema = m.channel.schema.as_ref().unwrap();
        assert_eq!(schema.encoding, "ros2msg");
        assert_eq!(m.channel.message_encoding, "cdr");
        let def = std::str::from_utf8(&schema.data).unwrap();
        *counts.entry(m.channel.topic.clone()).or_default() += 1;
        match schema.name.as_str() {
            "tf2_msgs/msg/TFMessage" => {
                assert_eq!(def, TfMessage::DEFINITION);
                let tf: TfMessage = decode(&m.data).unwrap();
                assert_eq!(tf.transforms.len(), 1);
                assert_eq!(
                    tf.transforms[0].header.frame_id,
                    "camera_depth_optical_frame"
                );
                assert_eq!(tf.transforms[0].child_frame_id, seq.objects()[0].name);
                stamps.push(tf.transforms[0].header.stamp.nanos());
                assert_eq!(m.log_time as i64, tf.transforms[0].header.stamp.nanos());
            }
            "visualization_msgs/msg/MarkerArray" => {
                let a: rosbag::msg::MarkerArray = decode(&m.data).unwrap();
                assert_eq!(a.markers.len(), 2, "DELETEALL, then the box");
                assert_eq!(a.markers[1].kind, rosbag::msg::Marker::CUBE);
            }
            "sensor_msgs/msg/Image" => {
                let img: Image = decode(&m.data).unwrap();
                assert_eq!(
                    (img.width, img.height, img.encoding.as_str()),
                    (seq.camera().width, seq.camera().height, "16UC1")
                );
            }
            "sensor_msgs/msg/CameraInfo" => {
                let _: CameraInfo = decode(&m.data).unwrap();
            }
            other => panic!("unexpected schema {other}"),
        }
    }
    for t in rosbag::estimates::TOPICS {
        assert_eq!(counts.get(t), Some(&FRAMES), "{t}: {counts:?}");
    }
    let want: Vec<i64> = seq.times().iter().map(|&t| stamp(t)).collect();
    assert_eq!(stamps, want, "the recording's stamps");
}

/// A bag from explicit messages: `(topic, messages)` with images given as `Image`.
fn custom_bag(
    path: &Path,
    images: &[(&str, Image)],
    info: Option<CameraInfo>,
    joints: &[JointState],
) {
    let mut w = BagWriter::create(path, StorageKind::Mcap(Compression::Zstd)).unwrap();
    let mut ids = Vec::new();
    for (topic, _) in images {
        ids.push(w.add_topic::<Image>(topic).unwrap());
    }
    if let Some(i) = &info {
        let t = w
            .add_topic::<CameraInfo>("/camera/depth/camera_info")
            .unwrap();
        w.write(t, 1, i).unwrap();
    }
    if !joints.is_empty() {
        let t = w.add_topic::<JointState>("/joint_states").unwrap();
        for j in joints {
            w.write(t, j.header.stamp.nanos() as u64, j).unwrap();
        }
    }
    for (k, (_, img)) in images.iter().enumerate() {
        w.write(ids[k], img.header.stamp.nanos() as u64, img)
            .unwrap();
    }
    w.finish().unwrap();
}

fn small_image(encoding: &str, ns: i64) -> Image {
    let bpp = if encoding == "16UC1" { 2 } else { 3 };
    Image {
        header: header(ns),
        height: 4,
        width: 6,
        encoding: encoding.into(),
        is_bigendian: 0,
        step: 6 * bpp,
        data: vec![1; 4 * 6 * bpp as usize],
    }
}

fn small_info() -> CameraInfo {
    CameraInfo {
        header: header(0),
        height: 4,
        width: 6,
        k: [5.0, 0.0, 3.0, 0.0, 5.0, 2.0, 0.0, 0.0, 1.0],
        ..CameraInfo::default()
    }
}

fn assert_import_fails(bag: &Path, extra: &[&str], needles: &[&str]) {
    let out = bag.with_extension("out");
    let o = import(bag, &out, extra);
    assert_one_error_line(&o, needles);
    assert!(
        !out.join("sequence.ron").exists(),
        "nothing finished-looking"
    );
}

#[test]
fn bad_bags_fail_with_one_line_naming_the_file_and_topic() {
    let tmp = tempfile::tempdir().unwrap();
    let p = |n: &str| tmp.path().join(n);
    let depth = "/camera/depth/image_raw";

    custom_bag(&p("noimage.mcap"), &[], Some(small_info()), &[]);
    assert_import_fails(
        &p("noimage.mcap"),
        &[],
        &["noimage.mcap", "no sensor_msgs/msg/Image topic"],
    );

    custom_bag(
        &p("two.mcap"),
        &[
            (depth, small_image("16UC1", 1)),
            ("/other/depth", small_image("16UC1", 1)),
        ],
        Some(small_info()),
        &[],
    );
    assert_import_fails(
        &p("two.mcap"),
        &[],
        &["two.mcap", "--depth-topic", depth, "/other/depth"],
    );

    custom_bag(
        &p("rgb.mcap"),
        &[(depth, small_image("rgb8", 1))],
        Some(small_info()),
        &[],
    );
    assert_import_fails(&p("rgb.mcap"), &[], &["rgb.mcap", depth, "rgb8"]);
    assert_import_fails(
        &p("rgb.mcap"),
        &["--depth-topic", depth],
        &["rgb.mcap", depth, "`rgb8`"],
    );

    let mut short = small_image("16UC1", 1);
    short.data.truncate(30);
    custom_bag(&p("short.mcap"), &[(depth, short)], Some(small_info()), &[]);
    assert_import_fails(
        &p("short.mcap"),
        &[],
        &["short.mcap", depth, "height × step"],
    );

    custom_bag(
        &p("noinfo.mcap"),
        &[(depth, small_image("16UC1", 1))],
        None,
        &[],
    );
    assert_import_fails(
        &p("noinfo.mcap"),
        &[],
        &["noinfo.mcap", "/camera/depth/camera_info", "CameraInfo"],
    );

    let mut wrong = small_info();
    wrong.width = 8;
    custom_bag(
        &p("size.mcap"),
        &[(depth, small_image("16UC1", 1))],
        Some(wrong),
        &[],
    );
    assert_import_fails(&p("size.mcap"), &[], &["size.mcap", "8×4", "6×4"]);

    // A truncated MCAP (a recording cut off).
    let (_, seq) = sim(tmp.path());
    write_bag(
        &seq,
        &p("cut.mcap"),
        StorageKind::Mcap(Compression::Zstd),
        false,
        MM,
    );
    let bytes = std::fs::read(p("cut.mcap")).unwrap();
    std::fs::write(p("cut.mcap"), &bytes[..bytes.len() * 2 / 3]).unwrap();
    assert_import_fails(&p("cut.mcap"), &[], &["cut.mcap", "not a readable MCAP"]);

    assert_import_fails(&p("nothing.mcap"), &[], &["nothing.mcap"]);
}

#[test]
fn joint_states_give_initial_joints_and_interpolated_ground_truth() {
    let tmp = tempfile::tempdir().unwrap();
    let urdf = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/robots/three_link.urdf");
    std::fs::copy(&urdf, tmp.path().join("three_link.urdf")).unwrap();
    let scene = tmp.path().join("scene.ron");
    std::fs::write(
        &scene,
        "(robots: [(name: \"arm\", description: \"three_link.urdf\", root_pose: Some((translation: (0.0, 0.0, 1.5), rotation: (0.0, 0.0, 0.0, 1.0))))])",
    )
    .unwrap();
    let depth = "/camera/depth/image_raw";
    let js = |ns: i64, names: &[&str], q: f64| JointState {
        header: header(ns),
        name: names.iter().map(|s| s.to_string()).collect(),
        position: vec![q; names.len()],
        ..JointState::default()
    };
    let names = ["yaw", "shoulder", "elbow"];
    let images = [
        (depth, small_image("16UC1", 1_000)),
        (depth, small_image("16UC1", 2_000)),
    ];
    custom_bag(
        &p(&tmp, "j.mcap"),
        &images,
        Some(small_info()),
        &[js(0, &names, 0.0), js(4_000, &names, 0.4)],
    );
    let out = tmp.path().join("o");
    ok(&import(
        &p(&tmp, "j.mcap"),
        &out,
        &[
            "--scene",
            scene.to_str().unwrap(),
            "--joint-topic",
            "/joint_states",
            "--quiet",
        ],
    ));
    let back = Sequence::load(&out).unwrap();
    assert_eq!(back.robots()[0].initial_joints(), &[0.0; 3]);
    let gt = back.ground_truth_joints().unwrap();
    assert_eq!(gt.len(), 2);
    for (f, want) in [(0, 0.1), (1, 0.2)] {
        for v in &gt[f][0] {
            assert!((v - want).abs() < 1e-12, "frame {f}: {v}");
        }
    }
    custom_bag(
        &p(&tmp, "jbad.mcap"),
        &images,
        Some(small_info()),
        &[js(0, &["yaw", "shoulder", "elbow", "wrist"], 0.0)],
    );
    assert_import_fails(
        &p(&tmp, "jbad.mcap"),
        &[
            "--scene",
            scene.to_str().unwrap(),
            "--joint-topic",
            "/joint_states",
        ],
        &["jbad.mcap", "/joint_states", "`wrist`"],
    );
}

fn p(tmp: &tempfile::TempDir, n: &str) -> PathBuf {
    tmp.path().join(n)
}
