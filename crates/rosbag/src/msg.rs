//! The ROS 2 message types this crate reads and writes, each defined once:
//! a serde struct whose fields are the message's fields in order (what the
//! `cdr` crate encodes and decodes), and [`RosMessage::DEFINITION`], the
//! full `ros2msg` definition (the message, then every type it uses) that an
//! MCAP schema carries, so that Foxglove and RViz 2 decode them.
//!
//! Layouts follow ROS 2 Jazzy (the `visualization_msgs/Marker` fields
//! `texture_resource` … `mesh_use_embedded_materials` arrived in Iron).

use serde::{Deserialize, Serialize, de::DeserializeOwned};

/// A ROS 2 message type: its name and its full `ros2msg` definition.
pub trait RosMessage: Serialize + DeserializeOwned {
    /// The type name as rosbag2 writes it, e.g. `sensor_msgs/msg/Image`.
    const TYPE: &'static str;
    /// The `ros2msg` schema text: the message's fields, then, after a line
    /// of `=` and `MSG: pkg/Type`, each type it uses.
    const DEFINITION: &'static str;
}

/// Encodes `msg` as little-endian CDR with its encapsulation header (what
/// rosbag2 stores).
pub fn encode<M: RosMessage>(msg: &M) -> Result<Vec<u8>, cdr::Error> {
    cdr::serialize::<_, _, cdr::CdrLe>(msg, cdr::Infinite)
}

/// Decodes one CDR message (either byte order, from its encapsulation header).
pub fn decode<M: RosMessage>(bytes: &[u8]) -> Result<M, cdr::Error> {
    cdr::deserialize(bytes)
}

/// `builtin_interfaces/msg/Time`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Time {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds, below 1e9.
    pub nanosec: u32,
}

impl Time {
    /// Nanoseconds since the epoch.
    pub fn nanos(&self) -> i64 {
        self.sec as i64 * 1_000_000_000 + self.nanosec as i64
    }

    /// The time `ns` nanoseconds after the epoch (saturating at i32 seconds).
    pub fn from_nanos(ns: i64) -> Time {
        let sec = ns.div_euclid(1_000_000_000);
        Time {
            sec: sec.clamp(i32::MIN as i64, i32::MAX as i64) as i32,
            nanosec: ns.rem_euclid(1_000_000_000) as u32,
        }
    }
}

/// `builtin_interfaces/msg/Duration`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Duration {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds.
    pub nanosec: u32,
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// Time stamp of the data.
    pub stamp: Time,
    /// The coordinate frame the data is in.
    pub frame_id: String,
}

/// `sensor_msgs/msg/Image`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Image {
    /// Stamp and camera frame.
    pub header: Header,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// Pixel encoding (`16UC1`, `mono16`, `32FC1`, `rgb8`, …).
    pub encoding: String,
    /// Whether multi-byte pixels are big-endian.
    pub is_bigendian: u8,
    /// Bytes per row (at least width × bytes per pixel).
    pub step: u32,
    /// `height × step` bytes.
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
}

/// The leading fields of a `sensor_msgs/msg/Image` up to the length of
/// `data` (decoding only these skips copying the pixels, for scanning a
/// bag). Not a message of its own: decode [`Image`] bytes with it.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
pub struct ImageHead {
    /// As [`Image::header`].
    pub header: Header,
    /// As [`Image::height`].
    pub height: u32,
    /// As [`Image::width`].
    pub width: u32,
    /// As [`Image::encoding`].
    pub encoding: String,
    /// As [`Image::is_bigendian`].
    pub is_bigendian: u8,
    /// As [`Image::step`].
    pub step: u32,
    /// The length of [`Image::data`].
    pub data_len: u32,
}

impl ImageHead {
    /// Decodes the head of CDR-encoded [`Image`] bytes.
    pub fn decode(bytes: &[u8]) -> Result<ImageHead, cdr::Error> {
        cdr::deserialize(bytes)
    }
}

/// `sensor_msgs/msg/RegionOfInterest`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RegionOfInterest {
    /// Leftmost column.
    pub x_offset: u32,
    /// Top row.
    pub y_offset: u32,
    /// Rows (0: the full image).
    pub height: u32,
    /// Columns (0: the full image).
    pub width: u32,
    /// Whether the region should be rectified.
    pub do_rectify: bool,
}

/// `sensor_msgs/msg/CameraInfo`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CameraInfo {
    /// Stamp and camera frame.
    pub header: Header,
    /// Image rows.
    pub height: u32,
    /// Image columns.
    pub width: u32,
    /// `plumb_bob`, `rational_polynomial`, `equidistant`, ….
    pub distortion_model: String,
    /// Distortion coefficients (`D`).
    pub d: Vec<f64>,
    /// Intrinsics, row-major 3×3 (`K`): fx 0 cx / 0 fy cy / 0 0 1.
    pub k: [f64; 9],
    /// Rectification rotation (`R`).
    pub r: [f64; 9],
    /// Projection, row-major 3×4 (`P`).
    pub p: [f64; 12],
    /// Horizontal binning.
    pub binning_x: u32,
    /// Vertical binning.
    pub binning_y: u32,
    /// Region of interest.
    pub roi: RegionOfInterest,
}

/// `sensor_msgs/msg/JointState`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct JointState {
    /// Stamp.
    pub header: Header,
    /// Joint names.
    pub name: Vec<String>,
    /// Positions (radians or metres), one per name.
    pub position: Vec<f64>,
    /// Velocities (may be empty).
    pub velocity: Vec<f64>,
    /// Efforts (may be empty).
    pub effort: Vec<f64>,
}

/// `geometry_msgs/msg/Vector3`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `geometry_msgs/msg/Point`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Point {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `geometry_msgs/msg/Quaternion`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

/// `geometry_msgs/msg/Transform`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Transform {
    /// Translation.
    pub translation: Vector3,
    /// Rotation.
    pub rotation: Quaternion,
}

/// `geometry_msgs/msg/TransformStamped`: `header.frame_id` from `child_frame_id`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TransformStamped {
    /// Stamp and parent frame.
    pub header: Header,
    /// The child frame.
    pub child_frame_id: String,
    /// Parent-from-child.
    pub transform: Transform,
}

/// `tf2_msgs/msg/TFMessage`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TfMessage {
    /// The transforms.
    pub transforms: Vec<TransformStamped>,
}

/// `geometry_msgs/msg/Pose`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Position.
    pub position: Point,
    /// Orientation.
    pub orientation: Quaternion,
}

/// `std_msgs/msg/ColorRGBA`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct ColorRgba {
    /// Red, 0–1.
    pub r: f32,
    /// Green, 0–1.
    pub g: f32,
    /// Blue, 0–1.
    pub b: f32,
    /// Opacity, 0–1.
    pub a: f32,
}

/// `sensor_msgs/msg/CompressedImage`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CompressedImage {
    /// Stamp and frame.
    pub header: Header,
    /// `jpeg`, `png`, ….
    pub format: String,
    /// The compressed bytes.
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
}

/// `visualization_msgs/msg/UVCoordinate`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct UvCoordinate {
    /// u.
    pub u: f32,
    /// v.
    pub v: f32,
}

/// `visualization_msgs/msg/MeshFile`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MeshFile {
    /// File name.
    pub filename: String,
    /// File contents.
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
}

/// `visualization_msgs/msg/Marker`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Marker {
    /// Stamp and frame of `pose`.
    pub header: Header,
    /// Namespace.
    pub ns: String,
    /// Id within the namespace.
    pub id: i32,
    /// Shape ([`Marker::CUBE`], …).
    #[serde(rename = "type")]
    pub kind: i32,
    /// [`Marker::ADD`], `DELETE` (2), `DELETEALL` (3).
    pub action: i32,
    /// Frame-from-marker.
    pub pose: Pose,
    /// Size (for a cube: full edge lengths).
    pub scale: Vector3,
    /// Colour.
    pub color: ColorRgba,
    /// How long the marker lasts (0: until replaced).
    pub lifetime: Duration,
    /// Whether the marker follows its frame.
    pub frame_locked: bool,
    /// Points (lists and strips).
    pub points: Vec<Point>,
    /// Per-point colours.
    pub colors: Vec<ColorRgba>,
    /// Texture resource.
    pub texture_resource: String,
    /// Texture.
    pub texture: CompressedImage,
    /// Texture coordinates.
    pub uv_coordinates: Vec<UvCoordinate>,
    /// Text (text markers).
    pub text: String,
    /// Mesh resource.
    pub mesh_resource: String,
    /// Embedded mesh.
    pub mesh_file: MeshFile,
    /// Whether the mesh's own materials are used.
    pub mesh_use_embedded_materials: bool,
}

impl Marker {
    /// `type` of a cube.
    pub const CUBE: i32 = 1;
    /// `action` that adds or replaces a marker.
    pub const ADD: i32 = 0;
    /// `action` that deletes every marker.
    pub const DELETEALL: i32 = 3;
}

/// `visualization_msgs/msg/MarkerArray`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MarkerArray {
    /// The markers.
    pub markers: Vec<Marker>,
}

macro_rules! definition {
    ($body:expr $(, $dep:literal => $text:expr)* $(,)?) => {
        concat!($body $(, "================================================================================\nMSG: ", $dep, "\n", $text)*)
    };
}

macro_rules! time_def {
    () => {
        "int32 sec\nuint32 nanosec\n"
    };
}
macro_rules! header_def {
    () => {
        "builtin_interfaces/Time stamp\nstring frame_id\n"
    };
}
macro_rules! vector3_def {
    () => {
        "float64 x\nfloat64 y\nfloat64 z\n"
    };
}
macro_rules! quaternion_def {
    () => {
        "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"
    };
}

impl RosMessage for Image {
    const TYPE: &'static str = "sensor_msgs/msg/Image";
    const DEFINITION: &'static str = definition!(
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\nuint8 is_bigendian\nuint32 step\nuint8[] data\n",
        "std_msgs/Header" => header_def!(),
        "builtin_interfaces/Time" => time_def!(),
    );
}

impl RosMessage for CameraInfo {
    const TYPE: &'static str = "sensor_msgs/msg/CameraInfo";
    const DEFINITION: &'static str = definition!(
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\nfloat64[] d\nfloat64[9] k\nfloat64[9] r\nfloat64[12] p\nuint32 binning_x\nuint32 binning_y\nRegionOfInterest roi\n",
        "std_msgs/Header" => header_def!(),
        "builtin_interfaces/Time" => time_def!(),
        "sensor_msgs/RegionOfInterest" => "uint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify\n",
    );
}

impl RosMessage for JointState {
    const TYPE: &'static str = "sensor_msgs/msg/JointState";
    const DEFINITION: &'static str = definition!(
        "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n",
        "std_msgs/Header" => header_def!(),
        "builtin_interfaces/Time" => time_def!(),
    );
}

impl RosMessage for TfMessage {
    const TYPE: &'static str = "tf2_msgs/msg/TFMessage";
    const DEFINITION: &'static str = definition!(
        "geometry_msgs/TransformStamped[] transforms\n",
        "geometry_msgs/TransformStamped" => "std_msgs/Header header\nstring child_frame_id\nTransform transform\n",
        "std_msgs/Header" => header_def!(),
        "builtin_interfaces/Time" => time_def!(),
        "geometry_msgs/Transform" => "Vector3 translation\nQuaternion rotation\n",
        "geometry_msgs/Vector3" => vector3_def!(),
        "geometry_msgs/Quaternion" => quaternion_def!(),
    );
}

impl RosMessage for MarkerArray {
    const TYPE: &'static str = "visualization_msgs/msg/MarkerArray";
    const DEFINITION: &'static str = definition!(
        "Marker[] markers\n",
        "visualization_msgs/Marker" => "int32 ARROW=0\nint32 CUBE=1\nint32 SPHERE=2\nint32 CYLINDER=3\nint32 LINE_STRIP=4\nint32 LINE_LIST=5\nint32 CUBE_LIST=6\nint32 SPHERE_LIST=7\nint32 POINTS=8\nint32 TEXT_VIEW_FACING=9\nint32 MESH_RESOURCE=10\nint32 TRIANGLE_LIST=11\nint32 ARROW_STRIP=12\nint32 ADD=0\nint32 MODIFY=0\nint32 DELETE=2\nint32 DELETEALL=3\nstd_msgs/Header header\nstring ns\nint32 id\nint32 type\nint32 action\ngeometry_msgs/Pose pose\ngeometry_msgs/Vector3 scale\nstd_msgs/ColorRGBA color\nbuiltin_interfaces/Duration lifetime\nbool frame_locked\ngeometry_msgs/Point[] points\nstd_msgs/ColorRGBA[] colors\nstring texture_resource\nsensor_msgs/CompressedImage texture\nUVCoordinate[] uv_coordinates\nstring text\nstring mesh_resource\nMeshFile mesh_file\nbool mesh_use_embedded_materials\n",
        "std_msgs/Header" => header_def!(),
        "builtin_interfaces/Time" => time_def!(),
        "geometry_msgs/Pose" => "Point position\nQuaternion orientation\n",
        "geometry_msgs/Point" => vector3_def!(),
        "geometry_msgs/Quaternion" => quaternion_def!(),
        "geometry_msgs/Vector3" => vector3_def!(),
        "std_msgs/ColorRGBA" => "float32 r\nfloat32 g\nfloat32 b\nfloat32 a\n",
        "builtin_interfaces/Duration" => time_def!(),
        "sensor_msgs/CompressedImage" => "std_msgs/Header header\nstring format\nuint8[] data\n",
        "visualization_msgs/UVCoordinate" => "float32 u\nfloat32 v\n",
        "visualization_msgs/MeshFile" => "string filename\nuint8[] data\n",
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    const SEP: &str =
        "================================================================================\n";

    #[test]
    fn definitions_name_every_dependency_once() {
        for (def, deps) in [
            (Image::DEFINITION, 2),
            (CameraInfo::DEFINITION, 3),
            (JointState::DEFINITION, 2),
            (TfMessage::DEFINITION, 6),
            (MarkerArray::DEFINITION, 12),
        ] {
            assert_eq!(def.matches(SEP).count(), deps, "{def}");
            let names: Vec<&str> = def
                .lines()
                .filter_map(|l| l.strip_prefix("MSG: "))
                .collect();
            let mut unique = names.clone();
            unique.sort();
            unique.dedup();
            assert_eq!(unique.len(), names.len(), "{names:?}");
        }
    }

    #[test]
    fn cdr_round_trips_and_matches_the_ros_layout() {
        let img = Image {
            header: Header {
                stamp: Time { sec: 3, nanosec: 5 },
                frame_id: "cam".into(),
            },
            height: 1,
            width: 2,
            encoding: "16UC1".into(),
            is_bigendian: 0,
            step: 4,
            data: vec![1, 0, 2, 0],
        };
        let bytes = encode(&img).unwrap();
        // Encapsulation CDR_LE, then sec, nanosec, "cam\0" with its length.
        assert_eq!(&bytes[..4], &[0, 1, 0, 0]);
        assert_eq!(&bytes[4..12], &[3, 0, 0, 0, 5, 0, 0, 0]);
        assert_eq!(&bytes[12..20], &[4, 0, 0, 0, b'c', b'a', b'm', 0]);
        assert_eq!(decode::<Image>(&bytes).unwrap(), img);
        let head = ImageHead::decode(&bytes).unwrap();
        assert_eq!(
            (head.width, head.step, head.data_len, head.encoding.as_str()),
            (2, 4, 4, "16UC1")
        );
        let m = MarkerArray {
            markers: vec![Marker {
                kind: Marker::CUBE,
                text: "x".into(),
                ..Marker::default()
            }],
        };
        assert_eq!(decode::<MarkerArray>(&encode(&m).unwrap()).unwrap(), m);
        // Big-endian CDR decodes too.
        let be = cdr::serialize::<_, _, cdr::CdrBe>(&img, cdr::Infinite).unwrap();
        assert_eq!(decode::<Image>(&be).unwrap(), img);
        assert!(decode::<Image>(&bytes[..bytes.len() - 1]).is_err());
    }
}
