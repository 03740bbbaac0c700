//! The `ros2` output profile: the same run as a ROS 2 bag (MCAP, profile `ros2`) that `ros2 bag play`,
//! rosbags and `mcap-ros2-support` replay.
//!
//! Every channel has message encoding `cdr` and schema encoding `ros2msg`; its schema is the message's full
//! definition as `ros2 bag record` writes it (the message's own `.msg` text, then for each dependency a line
//! of 80 `=`, `MSG: pkg/Type` and its text), so readers need no ROS installation. Messages are CDR,
//! little-endian, with the 4-byte encapsulation header `00 01 00 00`; alignment counts from the byte after
//! that header (the `cdr` crate's serializer, driven by the serde structs in [`msg`]).
//!
//! | topic | type | frame (`header.frame_id`) |
//! |---|---|---|
//! | `/tf` | `tf2_msgs/msg/TFMessage` | `world → platform` at every capture, a pan scanner's `<pan> → <pan>_scanner` |
//! | `/tf_static` | `tf2_msgs/msg/TFMessage` (transient local) | the mounts `platform → <sensor>`, `<camera> → <camera>_optical` |
//! | `/sensors/<sensor>/points`, `/sensors/<pan>/swing` | `sensor_msgs/msg/PointCloud2` | the sensor's frame |
//! | `/sensors/<sensor>/scan` | `sensor_msgs/msg/LaserScan` | the sensor's (a pan scanner's: `<pan>_scanner`) |
//! | `/sensors/<camera>/image`, `depth`, `instance`, `part`, `normals` | `sensor_msgs/msg/Image` | `<camera>_optical` |
//! | `/sensors/<camera>/camera_info` | `sensor_msgs/msg/CameraInfo` | `<camera>_optical` |
//! | `/sensors/<imu>/imu` | `sensor_msgs/msg/Imu` | the IMU's name |
//! | `/scene` | `visualization_msgs/msg/MarkerArray` | `world` |
//! | `/labels/people`, `/sensors/<camera>/labels`, `/sensors/<pan>/scan_labels`, `/sensors/<imu>/imu_labels` | `std_msgs/msg/String` (the Foxglove profile's JSON) | — |
//!
//! Times: `header.stamp` is the sensor time of the measurement (a sweep's or scan's start, a frame's
//! exposure, an IMU sample) in nanoseconds since the scenario start, so a bag starts at the epoch as the
//! Foxglove profile's files do; log and publish time are the same instant. Frames follow REP-103 (x forward,
//! y left, z up; an optical frame z forward, x right, y down) and keep the Foxglove profile's names, so a tf
//! chain composes to the same pose in either file. Not written in this profile: a camera's `annotations`
//! (no standard ROS 2 message for 2D annotations; the camera's labels carry the same boxes and keypoints).

use std::collections::BTreeMap;
use std::sync::Arc;

use foxglove::{PartialMetadata, RawChannel, Schema};
use serde::{Deserialize, Serialize};

use crate::recorder::{FrameTransformRecord, Recorder};
use crate::ExportError;

/// Which message schemas a recording uses: the scenario key `output.profile`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Profile {
    /// Foxglove schemas (protobuf) and JSON labels: what the Foxglove app opens with no setup.
    #[default]
    Foxglove,
    /// ROS 2 messages (CDR, `ros2msg` schemas): a bag for `ros2 bag play` and ROS 2 tools.
    Ros2,
}

impl Profile {
    /// Every profile, as the scenario key spells it.
    pub const NAMES: [&'static str; 2] = ["foxglove", "ros2"];

    /// The value of `output.profile` that selects it.
    pub fn name(self) -> &'static str {
        match self {
            Profile::Foxglove => "foxglove",
            Profile::Ros2 => "ros2",
        }
    }
}

/// Topic of the static transforms (the mounts) in the ros2 profile.
pub const TF_STATIC_TOPIC: &str = "/tf_static";

/// A ROS 2 message type: its name, its `.msg` text and the types its fields use.
#[derive(Debug)]
pub struct MsgDef {
    /// Full name, `pkg/msg/Type`.
    pub name: &'static str,
    /// The `.msg` text (fields and constants; comments left out).
    pub text: &'static str,
    /// Message types of its fields (not transitively).
    pub deps: &'static [&'static MsgDef],
}

impl MsgDef {
    /// The concatenated definition `ros2 bag record` stores as a channel's `ros2msg` schema: the type's own
    /// text, then every type it depends on (transitively, each once, depth first) after a separator line of
    /// 80 `=` and `MSG: pkg/Type`.
    pub fn schema_text(&self) -> String {
        fn walk(def: &MsgDef, seen: &mut Vec<&'static str>, out: &mut String) {
            for dep in def.deps {
                if seen.contains(&dep.name) {
                    continue;
                }
                seen.push(dep.name);
                out.push('\n');
                out.push_str(&"=".repeat(80));
                out.push_str("\nMSG: ");
                // rosbag2 names dependencies without the `msg/` part.
                out.push_str(&dep.name.replace("/msg/", "/"));
                out.push('\n');
                out.push_str(dep.text);
                walk(dep, seen, out);
            }
        }
        let mut out = self.text.to_string();
        walk(self, &mut Vec::new(), &mut out);
        out
    }
}

/// The message definitions, as in ROS 2 Humble and Jazzy (the same text in both for every type here).
pub mod defs {
    use super::MsgDef;

    /// `builtin_interfaces/msg/Time`.
    pub static TIME: MsgDef = MsgDef {
        name: "builtin_interfaces/msg/Time",
        text: "int32 sec\nuint32 nanosec\n",
        deps: &[],
    };
    /// `std_msgs/msg/Header`.
    pub static HEADER: MsgDef = MsgDef {
        name: "std_msgs/msg/Header",
        text: "builtin_interfaces/Time stamp\nstring frame_id\n",
        deps: &[&TIME],
    };
    /// `std_msgs/msg/String`.
    pub static STRING: MsgDef = MsgDef {
        name: "std_msgs/msg/String",
        text: "string data\n",
        deps: &[],
    };
    /// `geometry_msgs/msg/Vector3`.
    pub static VECTOR3: MsgDef = MsgDef {
        name: "geometry_msgs/msg/Vector3",
        text: "float64 x\nfloat64 y\nfloat64 z\n",
        deps: &[],
    };
    /// `geometry_msgs/msg/Quaternion`.
    pub static QUATERNION: MsgDef = MsgDef {
        name: "geometry_msgs/msg/Quaternion",
        text: "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
        deps: &[],
    };
    /// `geometry_msgs/msg/Transform`.
    pub static TRANSFORM: MsgDef = MsgDef {
        name: "geometry_msgs/msg/Transform",
        text: "Vector3 translation\nQuaternion rotation\n",
        deps: &[&VECTOR3, &QUATERNION],
    };
    /// `geometry_msgs/msg/TransformStamped`.
    pub static TRANSFORM_STAMPED: MsgDef = MsgDef {
        name: "geometry_msgs/msg/TransformStamped",
        text: "std_msgs/Header header\nstring child_frame_id\nTransform transform\n",
        deps: &[&HEADER, &TRANSFORM],
    };
    /// `tf2_msgs/msg/TFMessage`.
    pub static TF_MESSAGE: MsgDef = MsgDef {
        name: "tf2_msgs/msg/TFMessage",
        text: "geometry_msgs/TransformStamped[] transforms\n",
        deps: &[&TRANSFORM_STAMPED],
    };
    /// `sensor_msgs/msg/PointField`.
    pub static POINT_FIELD: MsgDef = MsgDef {
        name: "sensor_msgs/msg/PointField",
        text: "uint8 INT8    = 1\nuint8 UINT8   = 2\nuint8 INT16   = 3\nuint8 UINT16  = 4\n\
               uint8 INT32   = 5\nuint8 UINT32  = 6\nuint8 FLOAT32 = 7\nuint8 FLOAT64 = 8\n\n\
               string name\nuint32 offset\nuint8  datatype\nuint32 count\n",
        deps: &[],
    };
    /// `sensor_msgs/msg/PointCloud2`.
    pub static POINT_CLOUD2: MsgDef = MsgDef {
        name: "sensor_msgs/msg/PointCloud2",
        text: "std_msgs/Header header\nuint32 height\nuint32 width\nPointField[] fields\n\
               bool    is_bigendian\nuint32  point_step\nuint32  row_step\nuint8[] data\nbool is_dense\n",
        deps: &[&HEADER, &POINT_FIELD],
    };
    /// `sensor_msgs/msg/LaserScan`.
    pub static LASER_SCAN: MsgDef = MsgDef {
        name: "sensor_msgs/msg/LaserScan",
        text: "std_msgs/Header header\nfloat32 angle_min\nfloat32 angle_max\nfloat32 angle_increment\n\
               float32 time_increment\nfloat32 scan_time\nfloat32 range_min\nfloat32 range_max\n\
               float32[] ranges\nfloat32[] intensities\n",
        deps: &[&HEADER],
    };
    /// `sensor_msgs/msg/Image`.
    pub static IMAGE: MsgDef = MsgDef {
        name: "sensor_msgs/msg/Image",
        text: "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\n\
               uint8 is_bigendian\nuint32 step\nuint8[] data\n",
        deps: &[&HEADER],
    };
    /// `sensor_msgs/msg/RegionOfInterest`.
    pub static REGION_OF_INTEREST: MsgDef = MsgDef {
        name: "sensor_msgs/msg/RegionOfInterest",
        text: "uint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify\n",
        deps: &[],
    };
    /// `sensor_msgs/msg/CameraInfo`.
    pub static CAMERA_INFO: MsgDef = MsgDef {
        name: "sensor_msgs/msg/CameraInfo",
        text: "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\n\
               float64[] d\nfloat64[9]  k\nfloat64[9]  r\nfloat64[12] p\nuint32 binning_x\n\
               uint32 binning_y\nRegionOfInterest roi\n",
        deps: &[&HEADER, &REGION_OF_INTEREST],
    };
    /// `builtin_interfaces/msg/Duration`.
    pub static DURATION: MsgDef = MsgDef {
        name: "builtin_interfaces/msg/Duration",
        text: "int32 sec\nuint32 nanosec\n",
        deps: &[],
    };
    /// `geometry_msgs/msg/Point`.
    pub static POINT: MsgDef = MsgDef {
        name: "geometry_msgs/msg/Point",
        text: "float64 x\nfloat64 y\nfloat64 z\n",
        deps: &[],
    };
    /// `geometry_msgs/msg/Pose`.
    pub static POSE: MsgDef = MsgDef {
        name: "geometry_msgs/msg/Pose",
        text: "Point position\nQuaternion orientation\n",
        deps: &[&POINT, &QUATERNION],
    };
    /// `std_msgs/msg/ColorRGBA`.
    pub static COLOR_RGBA: MsgDef = MsgDef {
        name: "std_msgs/msg/ColorRGBA",
        text: "float32 r\nfloat32 g\nfloat32 b\nfloat32 a\n",
        deps: &[],
    };
    /// `sensor_msgs/msg/CompressedImage`.
    pub static COMPRESSED_IMAGE: MsgDef = MsgDef {
        name: "sensor_msgs/msg/CompressedImage",
        text: "std_msgs/Header header\nstring format\nuint8[] data\n",
        deps: &[&HEADER],
    };
    /// `visualization_msgs/msg/UVCoordinate`.
    pub static UV_COORDINATE: MsgDef = MsgDef {
        name: "visualization_msgs/msg/UVCoordinate",
        text: "float32 u\nfloat32 v\n",
        deps: &[],
    };
    /// `visualization_msgs/msg/MeshFile`.
    pub static MESH_FILE: MsgDef = MsgDef {
        name: "visualization_msgs/msg/MeshFile",
        text: "string filename\nuint8[] data\n",
        deps: &[],
    };
    /// `visualization_msgs/msg/Marker`: the fields of current Humble and Jazzy (the texture and mesh-file
    /// fields included); the constants both have (Jazzy adds `ARROW_STRIP = 12`, which bodyscan does not use,
    /// and constants are not on the wire).
    pub static MARKER: MsgDef = MsgDef {
        name: "visualization_msgs/msg/Marker",
        text: "int32 ARROW=0\nint32 CUBE=1\nint32 SPHERE=2\nint32 CYLINDER=3\nint32 LINE_STRIP=4\n\
               int32 LINE_LIST=5\nint32 CUBE_LIST=6\nint32 SPHERE_LIST=7\nint32 POINTS=8\n\
               int32 TEXT_VIEW_FACING=9\nint32 MESH_RESOURCE=10\nint32 TRIANGLE_LIST=11\n\
               int32 ADD=0\nint32 MODIFY=0\nint32 DELETE=2\nint32 DELETEALL=3\n\
               std_msgs/Header header\nstring ns\nint32 id\nint32 type\nint32 action\n\
               geometry_msgs/Pose pose\ngeometry_msgs/Vector3 scale\nstd_msgs/ColorRGBA color\n\
               builtin_interfaces/Duration lifetime\nbool frame_locked\ngeometry_msgs/Point[] points\n\
               std_msgs/ColorRGBA[] colors\nstring texture_resource\nsensor_msgs/CompressedImage texture\n\
               UVCoordinate[] uv_coordinates\nstring text\nstring mesh_resource\nMeshFile mesh_file\n\
               bool mesh_use_embedded_materials\n",
        deps: &[
            &HEADER,
            &POSE,
            &VECTOR3,
            &COLOR_RGBA,
            &DURATION,
            &COMPRESSED_IMAGE,
            &UV_COORDINATE,
            &MESH_FILE,
        ],
    };
    /// `visualization_msgs/msg/MarkerArray`.
    pub static MARKER_ARRAY: MsgDef = MsgDef {
        name: "visualization_msgs/msg/MarkerArray",
        text: "Marker[] markers\n",
        deps: &[&MARKER],
    };
    /// `sensor_msgs/msg/Imu`.
    pub static IMU: MsgDef = MsgDef {
        name: "sensor_msgs/msg/Imu",
        text: "std_msgs/Header header\ngeometry_msgs/Quaternion orientation\n\
               float64[9] orientation_covariance\ngeometry_msgs/Vector3 angular_velocity\n\
               float64[9] angular_velocity_covariance\ngeometry_msgs/Vector3 linear_acceleration\n\
               float64[9] linear_acceleration_covariance\n",
        deps: &[&HEADER, &QUATERNION, &VECTOR3],
    };
}

/// Serde mirrors of the ROS 2 messages, field for field in definition order (CDR has no field names:
/// the order *is* the layout). Fixed-size arrays (`float64[9]`) are Rust arrays, which serde writes with
/// no length; sequences are `Vec`s (a `uint32` length first); byte buffers go through `serde_bytes`, one
/// length and one copy instead of a call per byte.
pub mod msg {
    use serde::Serialize;

    /// `builtin_interfaces/msg/Time`: seconds and nanoseconds (here since the scenario start).
    #[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
    pub struct Time {
        /// Whole seconds.
        pub sec: i32,
        /// Nanoseconds past `sec`, < 10⁹.
        pub nanosec: u32,
    }

    /// `std_msgs/msg/Header`.
    #[derive(Clone, Debug, PartialEq, Serialize)]
    pub struct Header {
        /// When the measurement was taken (sensor time).
        pub stamp: Time,
        /// The frame its geometry is in.
        pub frame_id: String,
    }

    /// `geometry_msgs/msg/Vector3`.
    #[derive(Clone, Copy, Debug, PartialEq, Serialize)]
    pub struct Vector3 {
        /// x.
        pub x: f64,
        /// y.
        pub y: f64,
        /// z.
        pub z: f64,
    }

    /// `geometry_msgs/msg/Quaternion`.
    #[derive(Clone, Copy, Debug, PartialEq, Serialize)]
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

    /// `geometry_msgs/msg/Transform`: translation in metres, rotation a unit quaternion.
    #[derive(Clone, Copy, Debug, PartialEq, Serialize)]
    pub struct Transform {
        /// Position of the child's origin in the parent frame, metres.
        pub translation: Vector3,
        /// Orientation of the child frame in the parent frame.
        pub rotation: Quaternion,
    }

    /// `geometry_msgs/msg/TransformStamped`: `header.frame_id` is the parent.
    #[derive(Clone, Debug, PartialEq, Serialize)]
    pub struct TransformStamped {
        /// Stamp and parent frame.
        pub header: Header,
        /// The child frame.
        pub child_frame_id: String,
        /// `parent_from_child`.
        pub transform: Transform,
    }

    /// `tf2_msgs/msg/TFMessage`.
    #[derive(Clone, Debug, PartialEq, Serialize)]
    pub struct TFMessage {
        /// The transforms.
        pub transforms: Vec<TransformStamped>,
    }

    /// `std_msgs/msg/String`.
    #[derive(Clone, Debug, PartialEq, Serialize)]
    pub struct StdString<'a> {
        /// The text (here a JSON document).
        pub data: &'a str,
    }

    /// `sensor_msgs/msg/PointField`.
    #[derive(Clone, Debug, PartialEq, Serialize)]
    pub struct PointField {
        /// Field name.
        pub name: String,
        /// Byte offset in the point record.
        pub offset: u32,
        /// ROS datatype code (`INT8 = 1` … `FLOAT64 = 8`).
        pub datatype: u8,
        /// Elements in the field.
        pub count: u32,
    }

    /// `sensor_msgs/msg/PointCloud2`.
    #[derive(Clone, Debug, PartialEq, Serialize)]
    pub struct PointCloud2<'a> {
        /// Stamp (the sweep's start) and the sensor's frame.
        pub header: Header,
        /// Rows (a LiDAR's rings; 1 for an unorganised cloud).
        pub height: u32,
        /// Points per row.
        pub width: u32,
        /// The point record's fields.
        pub fields: Vec<PointField>,
        /// Byte order of the data (always little-endian here).
        pub is_bigendian: bool,
        /// Bytes per point.
        pub point_step: u32,
        /// Bytes per row.
        pub row_step: u32,
        /// `height · row_step` bytes.
        #[serde(with = "serde_bytes")]
        pub data: &'a [u8],
        /// No invalid (NaN) point.
        pub is_dense: bool,
    }

    /// `sensor_msgs/msg/LaserScan`.
    #[derive(Clone, Debug, PartialEq, Serialize)]
    pub struct LaserScan<'a> {
        /// Stamp (the first measurement) and the scanner's frame.
        pub header: Header,
        /// Angle of the first range, radians about +z from +x.
        pub angle_min: f32,
        /// Angle of the last range, radians.
        pub angle_max: f32,
        /// Angle between ranges, radians.
        pub angle_increment: f32,
        /// Time between measurements, seconds.
        pub time_increment: f32,
        /// Time between scans, seconds.
        pub scan_time: f32,
        /// Minimum range, metres.
        pub range_min: f32,
        /// Maximum range, metres.
        pub range_max: f32,
        /// Ranges, metres.
        pub ranges: &'a [f32],
        /// Intensities (sensor-model units).
        pub intensities: &'a [f32],
    }

    /// `sensor_msgs/msg/Image`.
    #[derive(Clone, Debug, PartialEq, Serialize)]
    pub struct Image<'a> {
        /// Stamp (the exposure) and the optical frame.
        pub header: Header,
        /// Rows.
        pub height: u32,
        /// Columns.
        pub width: u32,
        /// `rgb8`, `32FC1`, `16UC1`.
        pub encoding: &'a str,
        /// 0: little-endian pixels.
        pub is_bigendian: u8,
        /// Bytes per row.
        pub step: u32,
        /// Pixels, row-major, top row first.
        #[serde(with = "serde_bytes")]
        pub data: &'a [u8],
    }

    /// `sensor_msgs/msg/RegionOfInterest`.
    #[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
    pub struct RegionOfInterest {
        /// Left column.
        pub x_offset: u32,
        /// Top row.
        pub y_offset: u32,
        /// Rows (0 = the full image).
        pub height: u32,
        /// Columns (0 = the full image).
        pub width: u32,
        /// Whether to rectify the region.
        pub do_rectify: bool,
    }

    /// `sensor_msgs/msg/CameraInfo`.
    #[derive(Clone, Debug, PartialEq, Serialize)]
    pub struct CameraInfo<'a> {
        /// Stamp and the optical frame.
        pub header: Header,
        /// Image rows.
        pub height: u32,
        /// Image columns.
        pub width: u32,
        /// `plumb_bob`.
        pub distortion_model: &'a str,
        /// `[k1, k2, t1, t2, k3]`.
        pub d: Vec<f64>,
        /// Intrinsic matrix, row-major.
        pub k: [f64; 9],
        /// Rectification rotation, row-major.
        pub r: [f64; 9],
        /// Projection matrix, row-major.
        pub p: [f64; 12],
        /// Binning (0 = none).
        pub binning_x: u32,
        /// Binning (0 = none).
        pub binning_y: u32,
        /// Region of interest (all zeros = the full image).
        pub roi: RegionOfInterest,
    }

    /// `geometry_msgs/msg/Pose`.
    #[derive(Clone, Copy, Debug, PartialEq, Serialize)]
    pub struct Pose {
        /// Position, metres (a `geometry_msgs/Point`: the same layout as [`Vector3`]).
        pub position: Vector3,
        /// Orientation.
        pub orientation: Quaternion,
    }

    /// `std_msgs/msg/ColorRGBA`, each in [0, 1].
    #[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
    pub struct ColorRgba {
        /// Red.
        pub r: f32,
        /// Green.
        pub g: f32,
        /// Blue.
        pub b: f32,
        /// Opacity.
        pub a: f32,
    }

    /// `sensor_msgs/msg/CompressedImage` (empty here: a marker's unused texture).
    #[derive(Clone, Debug, PartialEq, Serialize)]
    pub struct CompressedImage {
        /// Header.
        pub header: Header,
        /// Image format.
        pub format: String,
        /// Bytes.
        #[serde(with = "serde_bytes")]
        pub data: Vec<u8>,
    }

    /// `visualization_msgs/msg/UVCoordinate`.
    #[derive(Clone, Copy, Debug, PartialEq, Serialize)]
    pub struct UvCoordinate {
        /// u.
        pub u: f32,
        /// v.
        pub v: f32,
    }

    /// `visualization_msgs/msg/MeshFile` (empty here).
    #[derive(Clone, Debug, Default, PartialEq, Serialize)]
    pub struct MeshFile {
        /// File name.
        pub filename: String,
        /// Bytes.
        #[serde(with = "serde_bytes")]
        pub data: Vec<u8>,
    }

    /// `visualization_msgs/msg/Marker`.
    #[derive(Clone, Debug, PartialEq, Serialize)]
    pub struct Marker {
        /// Stamp and frame.
        pub header: Header,
        /// Namespace: with `id`, names the marker.
        pub ns: String,
        /// Id within the namespace.
        pub id: i32,
        /// Shape: `CUBE = 1`, `LINE_LIST = 5`, ….
        pub r#type: i32,
        /// `ADD = 0`, `DELETE = 2`, `DELETEALL = 3`.
        pub action: i32,
        /// Pose in `header.frame_id`.
        pub pose: Pose,
        /// Size, metres (a line list's width in `x`).
        pub scale: Vector3,
        /// Colour.
        pub color: ColorRgba,
        /// How long it stays (0 = until replaced).
        pub lifetime: Time,
        /// Whether it moves with its frame.
        pub frame_locked: bool,
        /// Points (a line list's pairs), in the marker's pose, metres.
        pub points: Vec<Vector3>,
        /// Per-point colours (empty = `color`).
        pub colors: Vec<ColorRgba>,
        /// Unused.
        pub texture_resource: String,
        /// Unused.
        pub texture: CompressedImage,
        /// Unused.
        pub uv_coordinates: Vec<UvCoordinate>,
        /// Unused.
        pub text: String,
        /// Unused.
        pub mesh_resource: String,
        /// Unused.
        pub mesh_file: MeshFile,
        /// Unused.
        pub mesh_use_embedded_materials: bool,
    }

    /// `visualization_msgs/msg/MarkerArray`.
    #[derive(Clone, Debug, PartialEq, Serialize)]
    pub struct MarkerArray {
        /// The markers, applied in order.
        pub markers: Vec<Marker>,
    }

    /// `sensor_msgs/msg/Imu`.
    #[derive(Clone, Debug, PartialEq, Serialize)]
    pub struct Imu {
        /// Stamp (the sample) and the IMU frame.
        pub header: Header,
        /// Orientation of the IMU frame in the world frame.
        pub orientation: Quaternion,
        /// Its covariance, rad², row-major about x, y, z.
        pub orientation_covariance: [f64; 9],
        /// rad/s in the IMU frame.
        pub angular_velocity: Vector3,
        /// Its covariance, (rad/s)².
        pub angular_velocity_covariance: [f64; 9],
        /// Specific force in the IMU frame, m/s².
        pub linear_acceleration: Vector3,
        /// Its covariance, (m/s²)².
        pub linear_acceleration_covariance: [f64; 9],
    }
}

/// `value` as a CDR message: the little-endian encapsulation header `00 01 00 00`, then the fields.
pub fn to_cdr<T: Serialize>(value: &T) -> Result<Vec<u8>, cdr::Error> {
    cdr::serialize::<_, _, cdr::CdrLe>(value, cdr::Infinite)
}

/// A time in nanoseconds as a ROS 2 stamp; `None` past `i32::MAX` seconds (the year 2038 from the epoch).
pub fn ros_time(t_nanos: u64) -> Option<msg::Time> {
    const NANOS_PER_S: u64 = 1_000_000_000;
    let sec = i32::try_from(t_nanos / NANOS_PER_S).ok()?;
    Some(msg::Time {
        sec,
        nanosec: (t_nanos % NANOS_PER_S) as u32,
    })
}

/// Whether `name` is a valid token of a ROS 2 topic name: a letter or `_` first, then letters, digits, `_`.
pub fn is_ros_name_token(name: &str) -> bool {
    let mut chars = name.chars();
    chars
        .next()
        .is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
}

/// Whether `topic` is an absolute ROS 2 topic name: `/` then tokens ([`is_ros_name_token`]) between `/`s.
pub fn is_ros_topic(topic: &str) -> bool {
    topic
        .strip_prefix('/')
        .is_some_and(|rest| rest.split('/').all(is_ros_name_token))
}

/// The QoS a channel was "offered" with, as rosbag2 stores it (channel metadata `offered_qos_profiles`),
/// so `ros2 bag play` publishes each topic as a live system would: reliable, keep-last; `/tf_static`
/// transient local with depth 1, as tf2's static broadcaster (a late subscriber still gets the mounts).
fn offered_qos(latched: bool) -> String {
    // rosbag2's enum values: history 1 = keep last, reliability 1 = reliable, durability 1 = transient
    // local / 2 = volatile, liveliness 1 = automatic; the "infinite" durations as rmw writes them.
    let (depth, durability) = if latched { (1, 1) } else { (100, 2) };
    let forever = "\n    sec: 2147483647\n    nsec: 4294967295";
    format!(
        "- history: 1\n  depth: {depth}\n  reliability: 1\n  durability: {durability}\n  deadline:{forever}\n  \
         lifespan:{forever}\n  liveliness: 1\n  liveliness_lease_duration:{forever}\n  \
         avoid_ros_namespace_conventions: false"
    )
}

/// What a recording in the ros2 profile keeps: its channels and the static transforms published so far.
#[derive(Default)]
pub(crate) struct Ros2State {
    /// Channels by topic, made on their first message.
    channels: BTreeMap<String, Arc<RawChannel>>,
    /// The mounts published on `/tf_static`, by child frame.
    static_tf: BTreeMap<String, msg::TransformStamped>,
}

fn vector3(v: glam::Vec3) -> msg::Vector3 {
    msg::Vector3 {
        x: v.x.into(),
        y: v.y.into(),
        z: v.z.into(),
    }
}

fn quaternion(q: glam::Quat) -> msg::Quaternion {
    msg::Quaternion {
        x: q.x.into(),
        y: q.y.into(),
        z: q.z.into(),
        w: q.w.into(),
    }
}

/// A ROS `sensor_msgs/PointField` datatype code for a Foxglove numeric type; the codes differ (UINT16 is
/// 3 in Foxglove and 4 in ROS), so the mapping is by name, never by number.
pub(crate) fn ros_point_datatype(
    ty: foxglove::messages::packed_element_field::NumericType,
) -> Option<u8> {
    use foxglove::messages::packed_element_field::NumericType as N;
    Some(match ty {
        N::Int8 => 1,
        N::Uint8 => 2,
        N::Int16 => 3,
        N::Uint16 => 4,
        N::Int32 => 5,
        N::Uint32 => 6,
        N::Float32 => 7,
        N::Float64 => 8,
        N::Unknown => return None,
    })
}

impl Recorder {
    /// A header at `t_nanos` in `frame_id`.
    pub(crate) fn ros2_header(
        &self,
        t_nanos: u64,
        frame_id: &str,
    ) -> Result<msg::Header, ExportError> {
        let stamp = ros_time(t_nanos).ok_or_else(|| {
            ExportError::invalid(
                self.path(),
                format!("time {t_nanos} ns does not fit a ROS 2 stamp's i32 seconds"),
            )
        })?;
        Ok(msg::Header {
            stamp,
            frame_id: frame_id.to_string(),
        })
    }

    /// Publishes `message` (of type `def`) as CDR on `topic`, log time = publish time = `t_nanos`; the
    /// channel is made on the topic's first message, with `metadata` beside its QoS.
    pub(crate) fn ros2_publish<T: Serialize>(
        &mut self,
        topic: &str,
        def: &'static MsgDef,
        t_nanos: u64,
        message: &T,
        metadata: &[(&str, &str)],
    ) -> Result<(), ExportError> {
        let bytes = to_cdr(message).map_err(|e| {
            ExportError::invalid(self.path(), format!("{topic}: CDR encoding failed: {e}"))
        })?;
        if !self.ros2_state().channels.contains_key(topic) {
            if !is_ros_topic(topic) {
                return Err(ExportError::invalid(
                    self.path(),
                    format!(
                        "{topic} is not a ROS 2 topic name, which the ros2 profile needs: every name \
                         between `/` must start with a letter or `_` and hold only letters, digits and `_` \
                         (rename the sensor, or record with output.profile = \"foxglove\")"
                    ),
                ));
            }
            let qos = offered_qos(topic == TF_STATIC_TOPIC);
            let builder = metadata.iter().fold(
                self.context
                    .channel_builder(topic)
                    .message_encoding("cdr")
                    .schema(Schema::new(
                        def.name,
                        "ros2msg",
                        def.schema_text().into_bytes(),
                    ))
                    .add_metadata("offered_qos_profiles", &qos),
                |b, (k, v)| b.add_metadata(k, v),
            );
            let channel = builder
                .build_raw()
                .map_err(|source| self.sdk_error(source))?;
            self.ros2_state()
                .channels
                .insert(topic.to_string(), channel);
        }
        self.ros2_state().channels[topic]
            .log_with_meta(&bytes, PartialMetadata::with_log_time(t_nanos));
        self.check_io(topic)
    }

    /// `/tf` as `tf2_msgs/TFMessage`, every transform stamped `t_nanos`.
    pub(crate) fn ros2_transforms(
        &mut self,
        t_nanos: u64,
        transforms: &[FrameTransformRecord],
    ) -> Result<(), ExportError> {
        let message = msg::TFMessage {
            transforms: transforms
                .iter()
                .map(|t| self.ros2_transform(t_nanos, t))
                .collect::<Result<_, _>>()?,
        };
        self.ros2_publish(crate::TF_TOPIC, &defs::TF_MESSAGE, t_nanos, &message, &[])
    }

    fn ros2_transform(
        &self,
        t_nanos: u64,
        t: &FrameTransformRecord,
    ) -> Result<msg::TransformStamped, ExportError> {
        Ok(msg::TransformStamped {
            header: self.ros2_header(t_nanos, t.parent)?,
            child_frame_id: t.child.to_string(),
            transform: msg::Transform {
                translation: vector3(t.translation),
                rotation: quaternion(t.rotation),
            },
        })
    }

    /// `/tf_static`: publishes the mounts not yet published (or changed). Each message carries *every*
    /// static transform so far, as tf2's static broadcaster does, because the topic keeps only its last
    /// message for late subscribers (transient local, depth 1).
    pub(crate) fn ros2_static_transforms(
        &mut self,
        t_nanos: u64,
        transforms: &[FrameTransformRecord],
    ) -> Result<(), ExportError> {
        let mut changed = false;
        for t in transforms {
            let mut stamped = self.ros2_transform(t_nanos, t)?;
            let state = self.ros2_state();
            match state.static_tf.get(t.child) {
                Some(old)
                    if old.header.frame_id == stamped.header.frame_id
                        && old.transform == stamped.transform => {}
                _ => {
                    // The stamp of the first time the mount was published: tf2 ignores a static
                    // transform's stamp, but a changed mount keeps a readable history.
                    stamped.header.stamp = ros_time(t_nanos).expect("checked by ros2_header");
                    state.static_tf.insert(t.child.to_string(), stamped);
                    changed = true;
                }
            }
        }
        if !changed {
            return Ok(());
        }
        let message = msg::TFMessage {
            transforms: self.ros2_state().static_tf.values().cloned().collect(),
        };
        self.ros2_publish(TF_STATIC_TOPIC, &defs::TF_MESSAGE, t_nanos, &message, &[])
    }

    /// A JSON document as `std_msgs/String` on `topic`; the channel's metadata names its JSON schema
    /// (`json_schema_name`) and carries the schema itself (`json_schema`).
    pub(crate) fn ros2_json(
        &mut self,
        topic: &str,
        (schema_name, schema): (&str, &serde_json::Value),
        t_nanos: u64,
        json: &[u8],
    ) -> Result<(), ExportError> {
        let text = std::str::from_utf8(json).expect("serde_json writes UTF-8");
        let schema_text = if self.ros2_state().channels.contains_key(topic) {
            String::new()
        } else {
            serde_json::to_string(schema).map_err(|source| ExportError::Json {
                path: self.path().to_path_buf(),
                source,
            })?
        };
        self.ros2_publish(
            topic,
            &defs::STRING,
            t_nanos,
            &msg::StdString { data: text },
            &[
                ("json_schema_name", schema_name),
                ("json_schema", &schema_text),
            ],
        )
    }
}

/// What a ROS 2 IMU message says about its noise: per-axis covariances, row-major 3 × 3 (all zeros =
/// unknown, as `sensor_msgs/Imu` has it).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ImuCovariance {
    /// Orientation, rad² (zeros: bodyscan's orientation is the true one).
    pub orientation: [f64; 9],
    /// Angular velocity, (rad/s)²: the gyroscope's white noise per sample.
    pub angular_velocity: [f64; 9],
    /// Specific force, (m/s²)²: the accelerometer's white noise per sample.
    pub linear_acceleration: [f64; 9],
}

impl ImuCovariance {
    /// The white noise of one sample at `rate_hz` from noise densities (σ = density · √rate, Kalibr's
    /// discrete-time noise), on the diagonal; the bias random walk is a drift, not per-sample noise, and
    /// is not in it.
    pub fn from_densities(gyro_density: f32, accel_density: f32, rate_hz: f64) -> ImuCovariance {
        let diagonal = |density: f32| {
            let variance = f64::from(density).powi(2) * rate_hz;
            [variance, 0.0, 0.0, 0.0, variance, 0.0, 0.0, 0.0, variance]
        };
        ImuCovariance {
            orientation: [0.0; 9],
            angular_velocity: diagonal(gyro_density),
            linear_acceleration: diagonal(accel_density),
        }
    }
}

/// A `sensor_msgs/PointCloud2` of the packed points `data` in `rows` rows.
pub(crate) fn point_cloud2<'a>(
    header: msg::Header,
    rows: usize,
    (point_stride, fields): (u32, &[foxglove::messages::PackedElementField]),
    data: &'a [u8],
) -> Result<msg::PointCloud2<'a>, String> {
    use foxglove::messages::packed_element_field::NumericType;
    let stride = point_stride as usize;
    let points = data.len() / stride.max(1);
    if stride == 0
        || !data.len().is_multiple_of(stride)
        || rows == 0
        || !points.is_multiple_of(rows)
    {
        return Err(format!(
            "{} bytes are not {rows} equal rows of {stride}-byte points",
            data.len()
        ));
    }
    let fields = fields
        .iter()
        .map(|f| {
            let ty = NumericType::try_from(f.r#type).unwrap_or(NumericType::Unknown);
            ros_point_datatype(ty)
                .map(|datatype| msg::PointField {
                    name: f.name.clone(),
                    offset: f.offset,
                    datatype,
                    count: 1,
                })
                .ok_or_else(|| format!("field {} has no ROS datatype", f.name))
        })
        .collect::<Result<Vec<_>, _>>()?;
    // A point is valid when its FLOAT32 x, y and z (those of them the layout has) are finite.
    let coordinates: Vec<usize> = fields
        .iter()
        .filter(|f| {
            matches!(f.name.as_str(), "x" | "y" | "z")
                && f.datatype == 7
                && f.offset as usize + 4 <= stride
        })
        .map(|f| f.offset as usize)
        .collect();
    let f32_at = |o: usize| f32::from_le_bytes([data[o], data[o + 1], data[o + 2], data[o + 3]]);
    let is_dense = (0..points).all(|i| {
        coordinates
            .iter()
            .all(|&o| f32_at(i * stride + o).is_finite())
    });
    let width = points / rows;
    Ok(msg::PointCloud2 {
        header,
        height: rows as u32,
        width: width as u32,
        fields,
        is_bigendian: false,
        point_step: point_stride,
        row_step: point_stride * width as u32,
        data,
        is_dense,
    })
}

impl Recorder {
    /// A packed cloud as `sensor_msgs/PointCloud2` (see [`point_cloud2`]).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn ros2_cloud(
        &mut self,
        topic: &str,
        frame_id: &str,
        t_nanos: u64,
        rows: usize,
        layout: (u32, &[foxglove::messages::PackedElementField]),
        data: &[u8],
        metadata: &[(&str, &str)],
    ) -> Result<(), ExportError> {
        let header = self.ros2_header(t_nanos, frame_id)?;
        let message = point_cloud2(header, rows, layout, data)
            .map_err(|e| ExportError::invalid(self.path(), format!("{topic}: {e}")))?;
        self.ros2_publish(topic, &defs::POINT_CLOUD2, t_nanos, &message, metadata)
    }

    /// A scan line as `sensor_msgs/LaserScan`; no return (NaN) becomes +∞ (REP-117).
    pub(crate) fn ros2_laser_scan(
        &mut self,
        topic: &str,
        frame_id: &str,
        t_nanos: u64,
        scan: &crate::LaserScanRecord,
    ) -> Result<(), ExportError> {
        let header = self.ros2_header(t_nanos, frame_id)?;
        let ranges: Vec<f32> = scan
            .ranges_m
            .iter()
            .map(|&r| if r.is_nan() { f32::INFINITY } else { r })
            .collect();
        let (angle_min, angle_max) = scan.angle_span_rad;
        let steps = ranges.len().saturating_sub(1).max(1) as f32;
        let message = msg::LaserScan {
            header,
            angle_min,
            angle_max,
            angle_increment: (angle_max - angle_min) / steps,
            time_increment: scan.time_increment_s,
            scan_time: scan.scan_time_s,
            range_min: scan.range_limits_m.0,
            range_max: scan.range_limits_m.1,
            ranges: &ranges,
            intensities: scan.intensities,
        };
        self.ros2_publish(topic, &defs::LASER_SCAN, t_nanos, &message, &[])
    }

    /// An image as `sensor_msgs/Image` (little-endian pixels).
    pub(crate) fn ros2_image(
        &mut self,
        topic: &str,
        frame_id: &str,
        t_nanos: u64,
        (width, height, step): (u32, u32, u32),
        encoding: &str,
        data: &[u8],
    ) -> Result<(), ExportError> {
        let message = msg::Image {
            header: self.ros2_header(t_nanos, frame_id)?,
            height,
            width,
            encoding,
            is_bigendian: 0,
            step,
            data,
        };
        self.ros2_publish(topic, &defs::IMAGE, t_nanos, &message, &[])
    }

    /// A calibration as `sensor_msgs/CameraInfo` on `/sensors/<camera>/camera_info`, beside the camera's
    /// images as ROS image pipelines and viewers look for it.
    pub(crate) fn ros2_camera_info(
        &mut self,
        camera: &str,
        frame_id: &str,
        t_nanos: u64,
        c: &crate::CameraCalibrationRecord,
    ) -> Result<(), ExportError> {
        let message = msg::CameraInfo {
            header: self.ros2_header(t_nanos, frame_id)?,
            height: c.height,
            width: c.width,
            distortion_model: "plumb_bob",
            d: c.d.to_vec(),
            k: c.k,
            r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            p: c.p,
            binning_x: 0,
            binning_y: 0,
            roi: msg::RegionOfInterest::default(),
        };
        let topic = crate::camera_topic(camera, "camera_info");
        self.ros2_publish(&topic, &defs::CAMERA_INFO, t_nanos, &message, &[])
    }

    /// `/scene` as `visualization_msgs/MarkerArray` in `world`: a `DELETEALL` first (each update replaces the
    /// whole scene, as the Foxglove profile's), then per person a `LINE_LIST` of its bones (namespace
    /// `skeleton`, id = person id) and a translucent `CUBE` for its box (namespace `box`). Markers have no
    /// lifetime: they stay until the next update.
    pub(crate) fn ros2_scene(
        &mut self,
        t_nanos: u64,
        people: &[crate::PersonGeometry],
    ) -> Result<(), ExportError> {
        use crate::recorder::{person_color, BONE_THICKNESS_M, BOX_ALPHA};
        let header = self.ros2_header(t_nanos, crate::WORLD_FRAME)?;
        let color = |id: u32, alpha: f64| {
            let c = person_color(id, alpha);
            msg::ColorRgba {
                r: c.r as f32,
                g: c.g as f32,
                b: c.b as f32,
                a: c.a as f32,
            }
        };
        let marker = |ns: &str, id: i32, kind: i32, action: i32| msg::Marker {
            header: header.clone(),
            ns: ns.to_string(),
            id,
            r#type: kind,
            action,
            pose: msg::Pose {
                position: vector3(glam::Vec3::ZERO),
                orientation: quaternion(glam::Quat::IDENTITY),
            },
            scale: vector3(glam::Vec3::ONE),
            color: msg::ColorRgba::default(),
            lifetime: msg::Time { sec: 0, nanosec: 0 },
            frame_locked: false,
            points: Vec::new(),
            colors: Vec::new(),
            texture_resource: String::new(),
            texture: msg::CompressedImage {
                header: header.clone(),
                format: String::new(),
                data: Vec::new(),
            },
            uv_coordinates: Vec::new(),
            text: String::new(),
            mesh_resource: String::new(),
            mesh_file: msg::MeshFile::default(),
            mesh_use_embedded_materials: false,
        };
        const CUBE: i32 = 1;
        const LINE_LIST: i32 = 5;
        const ADD: i32 = 0;
        const DELETEALL: i32 = 3;
        let mut markers = vec![marker("", 0, 0, DELETEALL)];
        for p in people {
            // Person ids are small (≥ 1, one per person of the world).
            let id = i32::try_from(p.id).unwrap_or(i32::MAX);
            let mut bones = marker("skeleton", id, LINE_LIST, ADD);
            bones.scale = vector3(glam::Vec3::new(BONE_THICKNESS_M as f32, 0.0, 0.0));
            bones.color = color(p.id, 1.0);
            bones.points = p
                .bones
                .iter()
                .flat_map(|&(a, b)| [vector3(p.joints[a].1), vector3(p.joints[b].1)])
                .collect();
            let mut cube = marker("box", id, CUBE, ADD);
            cube.pose = msg::Pose {
                position: vector3(p.box_center),
                orientation: quaternion(glam::Quat::from_rotation_z(p.yaw_rad)),
            };
            cube.scale = vector3(p.box_size);
            cube.color = color(p.id, BOX_ALPHA);
            markers.extend([bones, cube]);
        }
        self.ros2_publish(
            crate::SCENE_TOPIC,
            &defs::MARKER_ARRAY,
            t_nanos,
            &msg::MarkerArray { markers },
            &[],
        )
    }

    /// An IMU sample as `sensor_msgs/Imu` on `topic` (the measurement, with `covariance`), and the whole
    /// sample with its truth as JSON on `<topic>_labels`.
    pub(crate) fn ros2_imu(
        &mut self,
        topic: &str,
        sample: &crate::ImuMessage,
        covariance: &ImuCovariance,
    ) -> Result<(), ExportError> {
        let [x, y, z, w] = sample.orientation_xyzw.map(f64::from);
        let v = |a: [f32; 3]| msg::Vector3 {
            x: a[0].into(),
            y: a[1].into(),
            z: a[2].into(),
        };
        let message = msg::Imu {
            header: self.ros2_header(sample.t_ns, &sample.frame_id)?,
            orientation: msg::Quaternion { x, y, z, w },
            orientation_covariance: covariance.orientation,
            angular_velocity: v(sample.angular_velocity),
            angular_velocity_covariance: covariance.angular_velocity,
            linear_acceleration: v(sample.linear_acceleration),
            linear_acceleration_covariance: covariance.linear_acceleration,
        };
        self.ros2_publish(topic, &defs::IMU, sample.t_ns, &message, &[])?;
        let json = serde_json::to_vec(sample).map_err(|source| ExportError::Json {
            path: self.path().to_path_buf(),
            source,
        })?;
        self.ros2_json(
            &format!("{topic}_labels"),
            (crate::IMU_SCHEMA_NAME, &crate::imu_json_schema()),
            sample.t_ns,
            &json,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schema_text_lists_each_dependency_once_after_a_separator() {
        let text = defs::TF_MESSAGE.schema_text();
        let sections: Vec<&str> = text.split(&format!("\n{}\n", "=".repeat(80))).collect();
        let names: Vec<&str> = sections[1..]
            .iter()
            .map(|s| s.lines().next().unwrap())
            .collect();
        assert_eq!(
            names,
            [
                "MSG: geometry_msgs/TransformStamped",
                "MSG: std_msgs/Header",
                "MSG: builtin_interfaces/Time",
                "MSG: geometry_msgs/Transform",
                "MSG: geometry_msgs/Vector3",
                "MSG: geometry_msgs/Quaternion",
            ]
        );
        assert!(sections[0].starts_with("geometry_msgs/TransformStamped[] transforms"));
    }

    #[test]
    fn ros_names_and_times() {
        assert!(is_ros_name_token("hdl32e") && is_ros_name_token("_x1"));
        assert!(!is_ros_name_token("32e") && !is_ros_name_token("front-left"));
        assert!(!is_ros_name_token(""));
        assert!(is_ros_topic("/sensors/hdl32e/points") && is_ros_topic("/tf"));
        assert!(
            !is_ros_topic("sensors/x")
                && !is_ros_topic("/sensors/2d/scan")
                && !is_ros_topic("/a//b")
        );
        assert_eq!(
            ros_time(3_000_000_007),
            Some(msg::Time { sec: 3, nanosec: 7 })
        );
        assert_eq!(ros_time(u64::MAX), None);
    }

    fn header(sec: i32, nanosec: u32, frame: &str) -> msg::Header {
        msg::Header {
            stamp: msg::Time { sec, nanosec },
            frame_id: frame.to_string(),
        }
    }

    /// Little-endian bytes of each value, concatenated.
    fn le(parts: &[&[u8]]) -> Vec<u8> {
        parts.concat()
    }

    #[test]
    fn a_tf_message_has_cdr_layout_and_alignment() {
        let message = msg::TFMessage {
            transforms: vec![msg::TransformStamped {
                header: header(1, 2, "world"),
                child_frame_id: "platform".to_string(),
                transform: msg::Transform {
                    translation: msg::Vector3 {
                        x: 1.0,
                        y: 2.0,
                        z: 3.0,
                    },
                    rotation: msg::Quaternion {
                        x: 0.0,
                        y: 0.0,
                        z: 0.0,
                        w: 1.0,
                    },
                },
            }],
        };
        // Offsets count from the byte after the encapsulation header.
        let expected = le(&[
            &[0x00, 0x01, 0x00, 0x00],         // CDR little-endian, no options
            &1u32.to_le_bytes(),               // 0: transforms: 1 element
            &1i32.to_le_bytes(),               // 4: header.stamp.sec
            &2u32.to_le_bytes(),               // 8: header.stamp.nanosec
            &6u32.to_le_bytes(),               // 12: frame_id length, with its NUL
            b"world\0",                        // 16
            &[0, 0],                           // 22: pad to 4
            &9u32.to_le_bytes(),               // 24: child_frame_id length
            b"platform\0",                     // 28
            &[0, 0, 0],                        // 37: pad to 8 for float64
            &1f64.to_le_bytes(),               // 40: translation
            &2f64.to_le_bytes(),               // 48
            &3f64.to_le_bytes(),               // 56
            &[0f64.to_le_bytes(); 3].concat(), // 64: rotation x, y, z
            &1f64.to_le_bytes(),               // 88: rotation w
        ]);
        assert_eq!(to_cdr(&message).unwrap(), expected);
    }

    #[test]
    fn a_point_cloud2_has_cdr_layout_and_alignment() {
        use foxglove::messages::packed_element_field::NumericType;
        use foxglove::messages::PackedElementField;
        let data = 1f32.to_le_bytes();
        let fields = [PackedElementField {
            name: "x".to_string(),
            offset: 0,
            r#type: NumericType::Float32 as i32,
        }];
        let cloud = point_cloud2(header(0, 5, "s"), 1, (4, &fields), &data).unwrap();
        assert!(cloud.is_dense && cloud.height == 1 && cloud.width == 1);
        let expected = le(&[
            &[0x00, 0x01, 0x00, 0x00],
            &0i32.to_le_bytes(), // 0: stamp.sec
            &5u32.to_le_bytes(), // 4: stamp.nanosec
            &2u32.to_le_bytes(), // 8: frame_id length
            b"s\0",              // 12
            &[0, 0],             // 14: pad
            &1u32.to_le_bytes(), // 16: height
            &1u32.to_le_bytes(), // 20: width
            &1u32.to_le_bytes(), // 24: fields: 1 element
            &2u32.to_le_bytes(), // 28: name length
            b"x\0",              // 32
            &[0, 0],             // 34: pad
            &0u32.to_le_bytes(), // 36: offset
            &[7],                // 40: datatype FLOAT32
            &[0, 0, 0],          // 41: pad
            &1u32.to_le_bytes(), // 44: count
            &[0],                // 48: is_bigendian
            &[0, 0, 0],          // 49: pad
            &4u32.to_le_bytes(), // 52: point_step
            &4u32.to_le_bytes(), // 56: row_step
            &4u32.to_le_bytes(), // 60: data length
            &data,               // 64: data
            &[1],                // 68: is_dense
        ]);
        assert_eq!(to_cdr(&cloud).unwrap(), expected);
    }

    #[test]
    fn clouds_take_their_shape_and_density_from_the_data() {
        use foxglove::messages::packed_element_field::NumericType;
        use foxglove::messages::PackedElementField;
        let fields: Vec<PackedElementField> = ["x", "y", "z"]
            .iter()
            .enumerate()
            .map(|(i, n)| PackedElementField {
                name: n.to_string(),
                offset: 4 * i as u32,
                r#type: NumericType::Float32 as i32,
            })
            .collect();
        let point = |v: f32| [v, 1.0, 2.0].map(f32::to_le_bytes).concat();
        let data = [point(0.0), point(f32::NAN), point(3.0), point(4.0)].concat();
        let cloud = point_cloud2(header(0, 0, "s"), 2, (12, &fields), &data).unwrap();
        assert_eq!((cloud.height, cloud.width, cloud.row_step), (2, 2, 24));
        assert!(!cloud.is_dense);
        assert_eq!(
            cloud.fields.iter().map(|f| f.datatype).collect::<Vec<_>>(),
            [7, 7, 7]
        );
        assert!(point_cloud2(header(0, 0, "s"), 3, (12, &fields), &data).is_err());
        let uint16 = ros_point_datatype(NumericType::Uint16);
        assert_eq!(
            (uint16, ros_point_datatype(NumericType::Uint32)),
            (Some(4), Some(6))
        );
    }

    #[test]
    fn a_ros2_recording_is_a_ros2_bag() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("run.mcap");
        let options = crate::RecorderOptions {
            profile: Profile::Ros2,
            ..Default::default()
        };
        let mut rec = Recorder::create(&path, &options).unwrap();
        let mount = FrameTransformRecord {
            parent: "platform",
            child: "front",
            translation: glam::Vec3::new(0.0, 0.0, 1.0),
            rotation: glam::Quat::IDENTITY,
        };
        rec.log_static_transforms(0, &[mount]).unwrap();
        // The same mount again is not published again.
        rec.log_static_transforms(100, &[mount]).unwrap();
        let hit = bodyscan_sensors::SweepPoint {
            position: glam::Vec3::new(2.0, 0.0, 0.1),
            range_m: 2.0,
            intensity: 0.5,
            ring: 0,
            time_s: 0.0,
            instance: 1,
            part: 3,
        };
        rec.log_organised_cloud("front", "front", 100, 1, &[hit, hit])
            .unwrap();
        let e = rec
            .log_point_cloud("2d", "2d", 200, &[hit])
            .unwrap_err()
            .to_string();
        assert!(e.contains("not a ROS 2 topic name"), "{e}");
        let summary = rec.finish().unwrap();
        assert_eq!(summary.messages_per_topic[TF_STATIC_TOPIC], 1);
        let bytes = std::fs::read(&path).unwrap();
        let file = mcap::read::Summary::read(&bytes).unwrap().unwrap();
        for channel in file.channels.values() {
            let schema = channel.schema.as_ref().unwrap();
            assert_eq!(
                (channel.message_encoding.as_str(), schema.encoding.as_str()),
                ("cdr", "ros2msg")
            );
        }
        let static_channel = file
            .channels
            .values()
            .find(|c| c.topic == TF_STATIC_TOPIC)
            .unwrap();
        assert!(static_channel.metadata["offered_qos_profiles"].contains("durability: 1"));
        let header = mcap::read::LinearReader::new(&bytes)
            .unwrap()
            .find_map(|r| match r.unwrap() {
                mcap::records::Record::Header(h) => Some(h),
                _ => None,
            })
            .unwrap();
        assert_eq!(header.profile, "ros2");
    }

    #[test]
    fn profile_names_match_the_serde_spelling() {
        for (p, name) in [Profile::Foxglove, Profile::Ros2]
            .iter()
            .zip(Profile::NAMES)
        {
            assert_eq!(p.name(), name);
            let back: Profile = serde_json::from_value(serde_json::json!(name)).unwrap();
            assert_eq!(back, *p);
        }
    }
}
