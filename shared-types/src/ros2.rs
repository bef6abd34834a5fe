//! The ROS 2 messages DreamToNav records (the planner's `run.mcap`, the robot's `dtn-robot
//! record`), as serde structs in CDR field order, with their `ros2msg` schema texts (the message
//! definition followed by every dependency, the form the MCAP ROS 2 profile and
//! `mcap-ros2-support` read). Field names and types follow the ROS 2 interface definitions
//! (`builtin_interfaces`, `std_msgs`, `geometry_msgs`, `nav_msgs`, `sensor_msgs`, `tf2_msgs`;
//! the same in Humble, Jazzy and Kilted), plus the robot's two status messages under a package
//! of our own, `dreamtonav_msgs` ([`DriverStatus`], [`FollowerStatus`]).
//!
//! Encoding: [`encode`] / [`encode_into`] write the 4-byte CDR encapsulation header
//! (little-endian CDR, `00 01 00 00`) and the body through the `cdr-encoding` crate.
//!
//! Behind the `ros2` feature (it needs `std`): the robot runtime and the planner use it, the
//! `no_std` build of this crate does not carry it.

use serde::Serialize;

/// `builtin_interfaces/msg/Time`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Time {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds, `0..1e9`.
    pub nanosec: u32,
}

impl Time {
    /// From nanoseconds since the Unix epoch (clamped to what `int32` seconds hold).
    pub fn from_ns(ns: u64) -> Self {
        let sec = (ns / 1_000_000_000).min(i32::MAX as u64) as i32;
        Self { sec, nanosec: (ns % 1_000_000_000) as u32 }
    }
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Header {
    /// Time stamp.
    pub stamp: Time,
    /// Frame id.
    pub frame_id: String,
}

/// `geometry_msgs/msg/Point`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Point {
    /// m.
    pub x: f64,
    /// m.
    pub y: f64,
    /// m.
    pub z: f64,
}

/// `geometry_msgs/msg/Quaternion`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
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

impl Quaternion {
    /// A rotation by `yaw` rad about +z.
    pub fn from_yaw(yaw: f64) -> Self {
        let (s, c) = (0.5 * yaw).sin_cos();
        Self { x: 0.0, y: 0.0, z: s, w: c }
    }
}

/// `geometry_msgs/msg/Pose`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Pose {
    /// Position, m.
    pub position: Point,
    /// Orientation.
    pub orientation: Quaternion,
}

/// `geometry_msgs/msg/PoseStamped`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PoseStamped {
    /// Header.
    pub header: Header,
    /// Pose.
    pub pose: Pose,
}

/// `nav_msgs/msg/Path`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Path {
    /// Header.
    pub header: Header,
    /// Poses.
    pub poses: Vec<PoseStamped>,
}

/// `geometry_msgs/msg/PointStamped`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PointStamped {
    /// Header.
    pub header: Header,
    /// Point, m.
    pub point: Point,
}

/// `sensor_msgs/msg/CompressedImage`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CompressedImage {
    /// Header (`frame_id`: the camera's optical frame).
    pub header: Header,
    /// `"jpeg"` or `"png"`.
    pub format: String,
    /// The encoded image (`uint8[]`: a length and the bytes, written in one piece).
    #[serde(serialize_with = "byte_sequence")]
    pub data: Vec<u8>,
}

/// A `uint8[]` as CDR writes it (a `u32` length, then the bytes), in one call rather than one per byte.
fn byte_sequence<S: serde::Serializer>(v: &[u8], s: S) -> Result<S::Ok, S::Error> {
    s.serialize_bytes(v)
}

/// `geometry_msgs/msg/Vector3`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `geometry_msgs/msg/Transform`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Transform {
    /// Translation, m.
    pub translation: Vector3,
    /// Rotation.
    pub rotation: Quaternion,
}

/// `geometry_msgs/msg/TransformStamped`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TransformStamped {
    /// Header (`frame_id`: the parent).
    pub header: Header,
    /// The child frame.
    pub child_frame_id: String,
    /// parent ← child.
    pub transform: Transform,
}

/// `tf2_msgs/msg/TFMessage`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TfMessage {
    /// Transforms.
    pub transforms: Vec<TransformStamped>,
}

/// `sensor_msgs/msg/PointField`: one field of a [`PointCloud2`]'s points.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PointField {
    /// The field's name (`x`, `y`, `z`, …).
    pub name: String,
    /// Its byte offset in a point.
    pub offset: u32,
    /// Its type ([`PointField::FLOAT32`], …).
    pub datatype: u8,
    /// Elements per point.
    pub count: u32,
}

impl PointField {
    /// `datatype` of a 32-bit float.
    pub const FLOAT32: u8 = 7;
}

/// `sensor_msgs/msg/PointCloud2`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PointCloud2 {
    /// Header.
    pub header: Header,
    /// Rows (1: unordered).
    pub height: u32,
    /// Points per row.
    pub width: u32,
    /// The fields of a point.
    pub fields: Vec<PointField>,
    /// Whether `data` is big-endian.
    pub is_bigendian: bool,
    /// Bytes per point.
    pub point_step: u32,
    /// Bytes per row.
    pub row_step: u32,
    /// The points.
    #[serde(serialize_with = "byte_sequence")]
    pub data: Vec<u8>,
    /// No invalid (NaN) points.
    pub is_dense: bool,
}

impl PointCloud2 {
    /// An unordered cloud of `points` (x, y, z in m, stored as little-endian `float32`).
    pub fn xyz(header: Header, points: &[(f64, f64, f64)]) -> Self {
        let fields = ["x", "y", "z"].iter().zip(0u32..).map(|(n, i)| PointField { name: (*n).into(), offset: 4 * i, datatype: PointField::FLOAT32, count: 1 }).collect();
        let data: Vec<u8> = points.iter().flat_map(|&(x, y, z)| [x as f32, y as f32, z as f32]).flat_map(f32::to_le_bytes).collect();
        let n = points.len() as u32;
        let is_dense = points.iter().all(|&(x, y, z)| x.is_finite() && y.is_finite() && z.is_finite());
        Self { header, height: 1, width: n, fields, is_bigendian: false, point_step: 12, row_step: 12 * n, data, is_dense }
    }
}

/// `sensor_msgs/msg/RegionOfInterest`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct RegionOfInterest {
    /// px.
    pub x_offset: u32,
    /// px.
    pub y_offset: u32,
    /// px.
    pub height: u32,
    /// px.
    pub width: u32,
    /// Whether to rectify.
    pub do_rectify: bool,
}

/// `sensor_msgs/msg/CameraInfo`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CameraInfo {
    /// Header.
    pub header: Header,
    /// px.
    pub height: u32,
    /// px.
    pub width: u32,
    /// `"plumb_bob"`.
    pub distortion_model: String,
    /// Distortion coefficients.
    pub d: Vec<f64>,
    /// Intrinsics, row-major 3×3.
    pub k: [f64; 9],
    /// Rectification, row-major 3×3.
    pub r: [f64; 9],
    /// Projection, row-major 3×4.
    pub p: [f64; 12],
    /// Binning.
    pub binning_x: u32,
    /// Binning.
    pub binning_y: u32,
    /// Region of interest.
    pub roi: RegionOfInterest,
}

/// A `float64[36]` (a row-major 6×6 covariance) as CDR writes a fixed array: the 36 values, no
/// length (serde derives stop at 32 elements).
fn covariance<S: serde::Serializer>(v: &[f64; 36], s: S) -> Result<S::Ok, S::Error> {
    use serde::ser::SerializeTuple;
    let mut t = s.serialize_tuple(36)?;
    for x in v {
        t.serialize_element(x)?;
    }
    t.end()
}

/// `geometry_msgs/msg/Twist`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Twist {
    /// m/s.
    pub linear: Vector3,
    /// rad/s.
    pub angular: Vector3,
}

/// `geometry_msgs/msg/TwistStamped`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TwistStamped {
    /// Header (`frame_id`: the frame the twist is expressed in).
    pub header: Header,
    /// Twist.
    pub twist: Twist,
}

/// `geometry_msgs/msg/PoseWithCovariance`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PoseWithCovariance {
    /// Pose.
    pub pose: Pose,
    /// Row-major 6×6 over (x, y, z, rot x, rot y, rot z); all zero: not estimated.
    #[serde(serialize_with = "covariance")]
    pub covariance: [f64; 36],
}

/// `geometry_msgs/msg/TwistWithCovariance`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TwistWithCovariance {
    /// Twist.
    pub twist: Twist,
    /// Row-major 6×6; all zero: not estimated.
    #[serde(serialize_with = "covariance")]
    pub covariance: [f64; 36],
}

/// `nav_msgs/msg/Odometry`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Odometry {
    /// Header (`frame_id`: the pose's frame, `odom`).
    pub header: Header,
    /// The twist's frame (`base_link`).
    pub child_frame_id: String,
    /// Pose in `header.frame_id`.
    pub pose: PoseWithCovariance,
    /// Twist in `child_frame_id`.
    pub twist: TwistWithCovariance,
}

/// `dreamtonav_msgs/msg/DriverStatus`: the driver's health and counters (the IPC payload
/// `shared_types::ipc::DriverStatus`, with its state and faults also as text).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DriverStatus {
    /// Header (`frame_id`: `base_link`).
    pub header: Header,
    /// `DriverState` as a number (0 starting … 6 off).
    pub state: u8,
    /// Its name (`Ready`, `Fault`, …).
    pub state_name: String,
    /// Fault bits.
    pub faults: u32,
    /// The faults as text (`none`, `bus_down|…`).
    pub faults_text: String,
    /// Commands received.
    pub commands_received: u64,
    /// Command watchdog stops.
    pub watchdog_stops: u64,
    /// Frames / packets / lines sent to the platform.
    pub frames_sent: u64,
    /// … received from it.
    pub frames_received: u64,
    /// Transmit or receive errors.
    pub io_errors: u64,
    /// V; NaN when unknown.
    pub battery_v: f32,
}

/// `dreamtonav_msgs/msg/FollowerStatus`: the follower's progress (the IPC payload
/// `shared_types::ipc::FollowerStatus`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FollowerStatus {
    /// Header (`frame_id`: `map`, the frame of `pose`).
    pub header: Header,
    /// `FollowState` as a number (0 idle … 5 fault).
    pub state: u8,
    /// Its name (`Following`, `Reached`, …).
    pub state_name: String,
    /// Whether `plan_id` is meaningful.
    pub has_plan: bool,
    /// The active (or last) plan.
    pub plan_id: u32,
    /// Fault bits.
    pub faults: u32,
    /// The faults as text.
    pub faults_text: String,
    /// The robot's pose in the plan frame (`map`).
    pub pose: Pose,
    /// Fraction of the path done, 0..1.
    pub progress: f32,
    /// Distance from the path, m.
    pub tracking_error_m: f32,
    /// Commanded forward speed, m/s.
    pub speed_m_s: f32,
    /// Commanded yaw rate, rad/s.
    pub yaw_rate_rad_s: f32,
    /// Commands published.
    pub commands_sent: u64,
    /// Loop iterations that overran their period.
    pub overruns: u64,
}

/// Why a message could not be encoded.
#[derive(Debug, thiserror::Error)]
#[error("CDR encoding failed: {0}")]
pub struct EncodeError(String);

/// The CDR encapsulation header (little-endian CDR) and the message.
pub fn encode<T: Serialize>(msg: &T) -> Result<Vec<u8>, EncodeError> {
    let mut out = Vec::new();
    encode_into(msg, &mut out)?;
    Ok(out)
}

/// As [`encode`], into `out` (cleared first; its allocation is reused).
pub fn encode_into<T: Serialize>(msg: &T, out: &mut Vec<u8>) -> Result<(), EncodeError> {
    out.clear();
    out.extend_from_slice(&[0x00, 0x01, 0x00, 0x00]);
    cdr_encoding::to_writer::<T, byteorder::LittleEndian, _>(&mut *out, msg).map_err(|e| EncodeError(e.to_string()))
}

const SEP: &str = "================================================================================\n";
const TIME: &str = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n";
const HEADER: &str = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n";
const POINT: &str = "MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n";
const QUATERNION: &str = "MSG: geometry_msgs/Quaternion\nfloat64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n";
const POSE: &str = "MSG: geometry_msgs/Pose\nPoint position\nQuaternion orientation\n";
const POSE_STAMPED: &str = "MSG: geometry_msgs/PoseStamped\nstd_msgs/Header header\nPose pose\n";
const VECTOR3: &str = "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n";
const TRANSFORM: &str = "MSG: geometry_msgs/Transform\nVector3 translation\nQuaternion rotation\n";
const TRANSFORM_STAMPED: &str = "MSG: geometry_msgs/TransformStamped\nstd_msgs/Header header\nstring child_frame_id\nTransform transform\n";
const TWIST: &str = "MSG: geometry_msgs/Twist\nVector3 linear\nVector3 angular\n";
const POSE_COV: &str = "MSG: geometry_msgs/PoseWithCovariance\nPose pose\nfloat64[36] covariance\n";
const TWIST_COV: &str = "MSG: geometry_msgs/TwistWithCovariance\nTwist twist\nfloat64[36] covariance\n";
const POINT_FIELD: &str = "MSG: sensor_msgs/PointField\nuint8 INT8    = 1\nuint8 UINT8   = 2\nuint8 INT16   = 3\nuint8 UINT16  = 4\nuint8 INT32   = 5\nuint8 UINT32  = 6\nuint8 FLOAT32 = 7\nuint8 FLOAT64 = 8\nstring name\nuint32 offset\nuint8  datatype\nuint32 count\n";
const ROI: &str = "MSG: sensor_msgs/RegionOfInterest\nuint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify\n";

fn schema(main: &str, deps: &[&str]) -> String {
    let mut s = main.to_string();
    for d in deps {
        s.push_str(SEP);
        s.push_str(d);
    }
    s
}

/// The `ros2msg` schema of a message type by its ROS 2 name (`nav_msgs/msg/Path`, …).
pub fn schema_text(type_name: &str) -> Option<String> {
    Some(match type_name {
        "nav_msgs/msg/Path" => schema("std_msgs/Header header\ngeometry_msgs/PoseStamped[] poses\n", &[HEADER, TIME, POSE_STAMPED, POSE, POINT, QUATERNION]),
        "geometry_msgs/msg/PointStamped" => schema("std_msgs/Header header\ngeometry_msgs/Point point\n", &[HEADER, TIME, POINT]),
        "sensor_msgs/msg/CompressedImage" => schema("std_msgs/Header header\nstring format\nuint8[] data\n", &[HEADER, TIME]),
        "tf2_msgs/msg/TFMessage" => schema("geometry_msgs/TransformStamped[] transforms\n", &[TRANSFORM_STAMPED, HEADER, TIME, TRANSFORM, VECTOR3, QUATERNION]),
        "sensor_msgs/msg/CameraInfo" => schema(
            "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\nfloat64[] d\nfloat64[9] k\nfloat64[9] r\nfloat64[12] p\nuint32 binning_x\nuint32 binning_y\nRegionOfInterest roi\n",
            &[HEADER, TIME, ROI],
        ),
        "sensor_msgs/msg/PointCloud2" => schema(
            "std_msgs/Header header\nuint32 height\nuint32 width\nPointField[] fields\nbool is_bigendian\nuint32 point_step\nuint32 row_step\nuint8[] data\nbool is_dense\n",
            &[HEADER, TIME, POINT_FIELD],
        ),
        "geometry_msgs/msg/Twist" => schema("Vector3 linear\nVector3 angular\n", &[VECTOR3]),
        "geometry_msgs/msg/TwistStamped" => schema("std_msgs/Header header\nTwist twist\n", &[HEADER, TIME, TWIST, VECTOR3]),
        "geometry_msgs/msg/PoseStamped" => schema("std_msgs/Header header\nPose pose\n", &[HEADER, TIME, POSE, POINT, QUATERNION]),
        "nav_msgs/msg/Odometry" => schema(
            "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist\n",
            &[HEADER, TIME, POSE_COV, POSE, POINT, QUATERNION, TWIST_COV, TWIST, VECTOR3],
        ),
        "dreamtonav_msgs/msg/DriverStatus" => schema(
            "std_msgs/Header header\nuint8 state\nstring state_name\nuint32 faults\nstring faults_text\nuint64 commands_received\nuint64 watchdog_stops\nuint64 frames_sent\nuint64 frames_received\nuint64 io_errors\nfloat32 battery_v\n",
            &[HEADER, TIME],
        ),
        "dreamtonav_msgs/msg/FollowerStatus" => schema(
            "std_msgs/Header header\nuint8 state\nstring state_name\nbool has_plan\nuint32 plan_id\nuint32 faults\nstring faults_text\ngeometry_msgs/Pose pose\nfloat32 progress\nfloat32 tracking_error_m\nfloat32 speed_m_s\nfloat32 yaw_rate_rad_s\nuint64 commands_sent\nuint64 overruns\n",
            &[HEADER, TIME, POSE, POINT, QUATERNION],
        ),
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_header_encodes_as_little_endian_cdr() {
        let h = Header { stamp: Time { sec: 1, nanosec: 2 }, frame_id: "ab".into() };
        let b = encode(&h).unwrap();
        // encapsulation, sec, nanosec, string length 3 (with the NUL), "ab\0".
        assert_eq!(b, [0, 1, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0, 3, 0, 0, 0, b'a', b'b', 0]);
        assert!(schema_text("nav_msgs/msg/Path").unwrap().contains("MSG: geometry_msgs/PoseStamped"));
        assert_eq!(Time::from_ns(1_500_000_000), Time { sec: 1, nanosec: 500_000_000 });
    }

    #[test]
    fn a_covariance_is_36_values_without_a_length() {
        let p = PoseWithCovariance { pose: Pose { position: Point { x: 0.0, y: 0.0, z: 0.0 }, orientation: Quaternion::from_yaw(0.0) }, covariance: [0.5; 36] };
        let b = encode(&p).unwrap();
        // header, 7 f64 of the pose, 36 f64.
        assert_eq!(b.len(), 4 + 8 * 7 + 8 * 36);
        assert_eq!(&b[4 + 8 * 7..4 + 8 * 8], &0.5f64.to_le_bytes());
        // The buffer is reused: a second encode leaves only the new message.
        let mut buf = b;
        encode_into(&Time { sec: 3, nanosec: 4 }, &mut buf).unwrap();
        assert_eq!(buf, [0, 1, 0, 0, 3, 0, 0, 0, 4, 0, 0, 0]);
    }

    #[test]
    fn a_point_cloud_is_float32_xyz_in_one_byte_sequence() {
        let c = PointCloud2::xyz(Header { stamp: Time { sec: 0, nanosec: 0 }, frame_id: "plan".into() }, &[(1.0, -2.0, 0.5), (3.0, 4.0, 0.0)]);
        assert_eq!((c.width, c.row_step, c.data.len()), (2, 24, 24));
        assert_eq!(&c.data[4..8], &(-2.0f32).to_le_bytes());
        let b = encode(&c).unwrap();
        // The data's length (24) right before its bytes, and is_dense (true) last.
        let at = b.windows(4).position(|w| w == 1.0f32.to_le_bytes()).unwrap();
        assert_eq!(&b[at - 4..at], &24u32.to_le_bytes());
        assert_eq!(*b.last().unwrap(), 1);
        assert!(!PointCloud2::xyz(c.header.clone(), &[(f64::NAN, 0.0, 0.0)]).is_dense);
    }

    #[test]
    fn every_schema_names_each_dependency_once() {
        for ty in ["sensor_msgs/msg/PointCloud2", "nav_msgs/msg/Path", "nav_msgs/msg/Odometry", "geometry_msgs/msg/TwistStamped", "geometry_msgs/msg/Twist", "geometry_msgs/msg/PoseStamped", "tf2_msgs/msg/TFMessage", "dreamtonav_msgs/msg/DriverStatus", "dreamtonav_msgs/msg/FollowerStatus"] {
            let s = schema_text(ty).unwrap();
            let mut names: Vec<&str> = s.lines().filter_map(|l| l.strip_prefix("MSG: ")).collect();
            let n = names.len();
            names.sort_unstable();
            names.dedup();
            assert_eq!(names.len(), n, "{ty}: {s}");
        }
        assert!(schema_text("nav_msgs/msg/Nope").is_none());
    }
}
