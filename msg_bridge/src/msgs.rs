//! ROS 2 message types as serde structs whose serialisation is byte-for-byte the CDR that the ROS 2 wire and
//! rosbag2 carry.
//!
//! The field order, field types and nesting of every struct below follow the `.msg` / `.action` definitions
//! exactly, because plain CDR is not self-describing: the bytes only make sense read in declaration order,
//! with each primitive aligned to its own size relative to the start of the body (after the 4-byte
//! encapsulation header). `cdr-encoding` (the serialiser RustDDS uses) does that alignment; [`encode`] and
//! [`decode`] add and check the encapsulation header.
//!
//! Every type implements [`RosMessage`], whose [`RosMessage::TYPE_NAME`] is the fully qualified ROS type
//! string (`"sensor_msgs/msg/LaserScan"`) as it appears in `ros2 topic info` and in a rosbag2 `topics` table,
//! so the replay harness can pick topics by type.
//!
//! # Nav2 distro differences
//! `nav2_msgs/action/FollowPath` changed between distros, and the CDR layouts are not compatible:
//! - **Humble**: Goal = `path, controller_id, goal_checker_id`; Result = `std_msgs/Empty result` only.
//! - **Jazzy**: Goal adds `progress_checker_id`; Result = `std_msgs/Empty result, uint16 error_code,
//!   string error_msg` with the error-code constants in [`FollowPathResult`].
//!
//! The default types ([`FollowPathGoal`], [`FollowPathResult`]) are Jazzy's; [`FollowPathGoalHumble`] and
//! [`FollowPathResultHumble`] are Humble's. The feedback is the same in both. The action protocol wrappers
//! ([`FollowPathSendGoalRequest`], [`FollowPathGetResultResponse`], [`FollowPathFeedbackMessage`], …) are
//! generic over the goal / result layout where it differs.

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use serde_big_array::BigArray;

/// A ROS 2 message type with its fully qualified type name.
pub trait RosMessage: Serialize + DeserializeOwned {
    /// Fully qualified ROS 2 type name, e.g. `"sensor_msgs/msg/LaserScan"`.
    const TYPE_NAME: &'static str;
}

macro_rules! ros_type {
    ($t:ty, $name:literal) => {
        impl RosMessage for $t {
            const TYPE_NAME: &'static str = $name;
        }
    };
}

/// Encapsulation identifier of plain CDR, big-endian (`CDR_BE`).
pub const CDR_BE: [u8; 2] = [0x00, 0x00];
/// Encapsulation identifier of plain CDR, little-endian (`CDR_LE`), what ROS 2 on x86/ARM writes.
pub const CDR_LE: [u8; 2] = [0x00, 0x01];

/// Why a byte buffer could not be decoded as the requested message type.
#[derive(Debug, thiserror::Error)]
pub enum DecodeError {
    /// Fewer bytes than the 4-byte encapsulation header.
    #[error(
        "{type_name}: buffer is {len} bytes, shorter than the 4-byte CDR encapsulation header; \
         pass the whole serialized message (rosbag2 `messages.data`, or the DDS payload)"
    )]
    TooShort {
        /// Requested type.
        type_name: &'static str,
        /// Buffer length.
        len: usize,
    },
    /// The encapsulation header names something other than plain CDR.
    #[error(
        "{type_name}: unsupported encapsulation {kind:#06x}; only plain CDR (0x0000 big-endian, 0x0001 \
         little-endian) is supported — XCDR2 or parameter-list payloads need a different decoder"
    )]
    UnsupportedEncapsulation {
        /// Requested type.
        type_name: &'static str,
        /// The first two bytes as a big-endian number.
        kind: u16,
    },
    /// The body does not parse as the requested type.
    #[error("{type_name}: malformed CDR body ({source}); check that the topic really has this type")]
    Malformed {
        /// Requested type.
        type_name: &'static str,
        /// What the CDR reader reported.
        #[source]
        source: cdr_encoding::Error,
    },
    /// The body parsed but left more bytes than end-of-message alignment padding can explain.
    #[error(
        "{type_name}: {trailing} bytes left over after the message; the data is probably a different \
         (larger) message type"
    )]
    TrailingBytes {
        /// Requested type.
        type_name: &'static str,
        /// Unconsumed byte count.
        trailing: usize,
    },
}

/// Serialise `msg` as a ROS 2 serialized message: `CDR_LE` encapsulation header, two option bytes (zero),
/// then the little-endian CDR body — exactly what rosbag2 stores in `messages.data`.
pub fn encode<T: RosMessage>(msg: &T) -> Vec<u8> {
    let mut out = Vec::with_capacity(64);
    encode_into(msg, &mut out);
    out
}

/// Like [`encode`], but reuses `out` (cleared first), so a node publishing at a fixed rate does not allocate.
pub fn encode_into<T: RosMessage>(msg: &T, out: &mut Vec<u8>) {
    out.clear();
    out.extend_from_slice(&CDR_LE);
    out.extend_from_slice(&[0, 0]);
    // Writing into a Vec cannot fail with an I/O error, and every field of the types in this module has a
    // CDR representation with a known length, so the serialiser has no error to report; a failure here
    // would be a bug in this module's type definitions, not bad input.
    if let Err(e) = cdr_encoding::to_writer::<T, byteorder::LittleEndian, _>(&mut *out, msg) {
        unreachable!("CDR serialisation of {} cannot fail: {e}", T::TYPE_NAME);
    }
}

/// Decode a ROS 2 serialized message (encapsulation header + CDR body) as `T`.
///
/// Accepts little- and big-endian plain CDR and up to 3 bytes of trailing alignment padding (some RMWs
/// pad the payload to a multiple of 4). Never panics and never allocates more than the input can hold:
/// a sequence or string length prefix larger than the remaining bytes fails with
/// [`DecodeError::Malformed`] before any element is stored.
pub fn decode<T: RosMessage>(bytes: &[u8]) -> Result<T, DecodeError> {
    let type_name = T::TYPE_NAME;
    if bytes.len() < 4 {
        return Err(DecodeError::TooShort { type_name, len: bytes.len() });
    }
    let (head, body) = bytes.split_at(4);
    let result = match [head[0], head[1]] {
        CDR_LE => cdr_encoding::from_bytes::<T, byteorder::LittleEndian>(body),
        CDR_BE => cdr_encoding::from_bytes::<T, byteorder::BigEndian>(body),
        _ => {
            return Err(DecodeError::UnsupportedEncapsulation {
                type_name,
                kind: u16::from_be_bytes([head[0], head[1]]),
            })
        }
    };
    let (msg, used) = result.map_err(|source| DecodeError::Malformed { type_name, source })?;
    let trailing = body.len() - used;
    if trailing > 3 {
        return Err(DecodeError::TrailingBytes { type_name, trailing });
    }
    Ok(msg)
}

// ---------------------------------------------------------------------------------------------------------
// builtin_interfaces, std_msgs
// ---------------------------------------------------------------------------------------------------------

/// `builtin_interfaces/msg/Time`: seconds and nanoseconds since the epoch (or since sim start).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default, Serialize, Deserialize)]
pub struct Time {
    /// Whole seconds.
    pub sec: i32,
    /// Nanoseconds, `0..1_000_000_000`.
    pub nanosec: u32,
}
ros_type!(Time, "builtin_interfaces/msg/Time");

impl Time {
    /// Build from nanoseconds; saturates outside the `i32` seconds range.
    pub fn from_nanos(ns: i64) -> Self {
        let sec = ns.div_euclid(1_000_000_000).clamp(i32::MIN as i64, i32::MAX as i64);
        let nanosec = ns.rem_euclid(1_000_000_000) as u32;
        Self { sec: sec as i32, nanosec }
    }

    /// Total nanoseconds.
    pub fn to_nanos(self) -> i64 {
        self.sec as i64 * 1_000_000_000 + self.nanosec as i64
    }

    /// Seconds as `f64` (nanosecond resolution is kept for times within ~100 days of the epoch origin;
    /// differences between nearby stamps should use [`Time::to_nanos`]).
    pub fn as_secs_f64(self) -> f64 {
        self.sec as f64 + self.nanosec as f64 * 1e-9
    }

    /// `self − earlier` in seconds (negative when `earlier` is later).
    pub fn seconds_since(self, earlier: Time) -> f64 {
        (self.to_nanos() - earlier.to_nanos()) as f64 * 1e-9
    }
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Header {
    /// Acquisition time.
    pub stamp: Time,
    /// Coordinate frame the data is expressed in.
    pub frame_id: String,
}
ros_type!(Header, "std_msgs/msg/Header");

impl Header {
    /// Header with the given stamp and frame.
    pub fn new(stamp: Time, frame_id: impl Into<String>) -> Self {
        Self { stamp, frame_id: frame_id.into() }
    }
}

/// `std_msgs/msg/Empty`. ROS 2's IDL generator gives every empty message a dummy `uint8` member
/// (`structure_needs_at_least_one_member`), so on the wire it is one byte, not zero.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Empty {
    /// Always 0; exists only because C/IDL structs cannot be empty.
    pub structure_needs_at_least_one_member: u8,
}
ros_type!(Empty, "std_msgs/msg/Empty");

// ---------------------------------------------------------------------------------------------------------
// geometry_msgs
// ---------------------------------------------------------------------------------------------------------

/// `geometry_msgs/msg/Vector3`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Vector3 {
    /// x component.
    pub x: f64,
    /// y component.
    pub y: f64,
    /// z component.
    pub z: f64,
}
ros_type!(Vector3, "geometry_msgs/msg/Vector3");

/// `geometry_msgs/msg/Point`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Point {
    /// x in metres.
    pub x: f64,
    /// y in metres.
    pub y: f64,
    /// z in metres.
    pub z: f64,
}
ros_type!(Point, "geometry_msgs/msg/Point");

/// `geometry_msgs/msg/Quaternion` (`x, y, z, w`; the ROS default is the identity `w = 1`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// i component.
    pub x: f64,
    /// j component.
    pub y: f64,
    /// k component.
    pub z: f64,
    /// Real part.
    pub w: f64,
}
ros_type!(Quaternion, "geometry_msgs/msg/Quaternion");

impl Default for Quaternion {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Quaternion {
    /// No rotation.
    pub const IDENTITY: Quaternion = Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 };

    /// Rotation by `yaw` radians about +z.
    pub fn from_yaw(yaw: f64) -> Self {
        let (s, c) = (yaw * 0.5).sin_cos();
        Self { x: 0.0, y: 0.0, z: s, w: c }
    }

    /// Yaw (rotation about +z) of this rotation, in `(−π, π]`, ZYX convention as tf2's `getYaw`.
    pub fn yaw(&self) -> f64 {
        let Quaternion { x, y, z, w } = *self;
        (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
    }
}

/// `geometry_msgs/msg/Pose`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose {
    /// Position.
    pub position: Point,
    /// Orientation.
    pub orientation: Quaternion,
}
ros_type!(Pose, "geometry_msgs/msg/Pose");

/// `geometry_msgs/msg/PoseStamped`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct PoseStamped {
    /// Stamp and frame of the pose.
    pub header: Header,
    /// The pose.
    pub pose: Pose,
}
ros_type!(PoseStamped, "geometry_msgs/msg/PoseStamped");

/// `geometry_msgs/msg/Twist`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Twist {
    /// Linear velocity, m/s.
    pub linear: Vector3,
    /// Angular velocity, rad/s.
    pub angular: Vector3,
}
ros_type!(Twist, "geometry_msgs/msg/Twist");

/// `geometry_msgs/msg/TwistStamped` (Nav2 Jazzy can publish `cmd_vel` stamped).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TwistStamped {
    /// Stamp and frame of the twist.
    pub header: Header,
    /// The twist.
    pub twist: Twist,
}
ros_type!(TwistStamped, "geometry_msgs/msg/TwistStamped");

/// `geometry_msgs/msg/Transform`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Transform {
    /// Translation of the child origin in the parent frame.
    pub translation: Vector3,
    /// Rotation of the child axes in the parent frame.
    pub rotation: Quaternion,
}
ros_type!(Transform, "geometry_msgs/msg/Transform");

/// `geometry_msgs/msg/TransformStamped`: pose of `child_frame_id` in `header.frame_id`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TransformStamped {
    /// Stamp and parent frame.
    pub header: Header,
    /// Child frame.
    pub child_frame_id: String,
    /// Pose of the child in the parent.
    pub transform: Transform,
}
ros_type!(TransformStamped, "geometry_msgs/msg/TransformStamped");

/// `geometry_msgs/msg/PoseWithCovariance` (row-major 6×6 covariance over x, y, z, rot x, rot y, rot z).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseWithCovariance {
    /// The pose.
    pub pose: Pose,
    /// Row-major 6×6 covariance.
    #[serde(with = "BigArray")]
    pub covariance: [f64; 36],
}
ros_type!(PoseWithCovariance, "geometry_msgs/msg/PoseWithCovariance");

impl Default for PoseWithCovariance {
    fn default() -> Self {
        Self { pose: Pose::default(), covariance: [0.0; 36] }
    }
}

/// `geometry_msgs/msg/TwistWithCovariance`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TwistWithCovariance {
    /// The twist.
    pub twist: Twist,
    /// Row-major 6×6 covariance.
    #[serde(with = "BigArray")]
    pub covariance: [f64; 36],
}
ros_type!(TwistWithCovariance, "geometry_msgs/msg/TwistWithCovariance");

impl Default for TwistWithCovariance {
    fn default() -> Self {
        Self { twist: Twist::default(), covariance: [0.0; 36] }
    }
}

// ---------------------------------------------------------------------------------------------------------
// sensor_msgs, nav_msgs, tf2_msgs
// ---------------------------------------------------------------------------------------------------------

/// `sensor_msgs/msg/LaserScan`. Readings follow REP-117: `+inf` = nothing within `range_max`, `-inf` =
/// too close to measure, NaN = invalid.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct LaserScan {
    /// Stamp of the first reading; frame of the laser.
    pub header: Header,
    /// Angle of the first reading, rad (CCW about the laser's +z from its +x).
    pub angle_min: f32,
    /// Nominal angle of the last reading, rad.
    pub angle_max: f32,
    /// Angle between consecutive readings, rad; negative for clockwise scanners.
    pub angle_increment: f32,
    /// Time between readings, s.
    pub time_increment: f32,
    /// Time between scans, s.
    pub scan_time: f32,
    /// Minimum valid range, m.
    pub range_min: f32,
    /// Maximum valid range, m.
    pub range_max: f32,
    /// Ranges, m.
    pub ranges: Vec<f32>,
    /// Intensities (device-specific units); may be empty.
    pub intensities: Vec<f32>,
}
ros_type!(LaserScan, "sensor_msgs/msg/LaserScan");

/// `nav_msgs/msg/Odometry`: pose in `header.frame_id`, twist in `child_frame_id`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Odometry {
    /// Stamp; frame of the pose (usually `odom`).
    pub header: Header,
    /// Frame of the twist (usually `base_link`).
    pub child_frame_id: String,
    /// Pose of `child_frame_id` in `header.frame_id`.
    pub pose: PoseWithCovariance,
    /// Velocity expressed in `child_frame_id`.
    pub twist: TwistWithCovariance,
}
ros_type!(Odometry, "nav_msgs/msg/Odometry");

/// `nav_msgs/msg/Path`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Path {
    /// Stamp and frame of the path (each pose also carries a header; Nav2 uses the outer one).
    pub header: Header,
    /// Poses from start to goal.
    pub poses: Vec<PoseStamped>,
}
ros_type!(Path, "nav_msgs/msg/Path");

/// `tf2_msgs/msg/TFMessage`, the type of `/tf` and `/tf_static`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TFMessage {
    /// Transforms.
    pub transforms: Vec<TransformStamped>,
}
ros_type!(TFMessage, "tf2_msgs/msg/TFMessage");

// ---------------------------------------------------------------------------------------------------------
// nav2_msgs
// ---------------------------------------------------------------------------------------------------------

/// `nav2_msgs/msg/SpeedLimit` (same layout in Humble and Jazzy).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct SpeedLimit {
    /// Stamp of the limit.
    pub header: Header,
    /// `true`: `speed_limit` is a percentage of the robot's maximum speed; `false`: an absolute m/s value.
    pub percentage: bool,
    /// The limit; [`SpeedLimit::NO_SPEED_LIMIT`] (0.0) means no limit.
    pub speed_limit: f64,
}
ros_type!(SpeedLimit, "nav2_msgs/msg/SpeedLimit");

impl SpeedLimit {
    /// Value of `speed_limit` that lifts the limit (as in Nav2's `nav2_costmap_2d` speed filter).
    pub const NO_SPEED_LIMIT: f64 = 0.0;
}

/// `nav2_msgs/action/FollowPath` goal, **Jazzy** layout.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct FollowPathGoal {
    /// Global path to follow.
    pub path: Path,
    /// Controller plugin to use (empty: the only/default one).
    pub controller_id: String,
    /// Goal checker plugin to use.
    pub goal_checker_id: String,
    /// Progress checker plugin to use (added after Humble).
    pub progress_checker_id: String,
}
ros_type!(FollowPathGoal, "nav2_msgs/action/FollowPath_Goal");

/// `nav2_msgs/action/FollowPath` goal, **Humble** layout (no `progress_checker_id`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct FollowPathGoalHumble {
    /// Global path to follow.
    pub path: Path,
    /// Controller plugin to use.
    pub controller_id: String,
    /// Goal checker plugin to use.
    pub goal_checker_id: String,
}
ros_type!(FollowPathGoalHumble, "nav2_msgs/action/FollowPath_Goal");

/// `nav2_msgs/action/FollowPath` result, **Jazzy** layout.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct FollowPathResult {
    /// Placeholder kept from Humble for compatibility.
    pub result: Empty,
    /// One of the `FollowPathResult::*` codes.
    pub error_code: u16,
    /// Human-readable reason.
    pub error_msg: String,
}
ros_type!(FollowPathResult, "nav2_msgs/action/FollowPath_Result");

impl FollowPathResult {
    /// Success.
    pub const NONE: u16 = 0;
    /// Unclassified failure.
    pub const UNKNOWN: u16 = 100;
    /// `controller_id` names no loaded controller.
    pub const INVALID_CONTROLLER: u16 = 101;
    /// A transform was missing or stale.
    pub const TF_ERROR: u16 = 102;
    /// The path was empty or unusable.
    pub const INVALID_PATH: u16 = 103;
    /// The controller gave up waiting.
    pub const PATIENCE_EXCEEDED: u16 = 104;
    /// The progress checker saw no progress.
    pub const FAILED_TO_MAKE_PROGRESS: u16 = 105;
    /// The controller produced no valid command.
    pub const NO_VALID_CONTROL: u16 = 106;
    /// The controller exceeded its time budget.
    pub const CONTROLLER_TIMED_OUT: u16 = 107;
}

/// `nav2_msgs/action/FollowPath` result, **Humble** layout: only an empty placeholder; failures are
/// signalled by the action status (ABORTED) alone.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct FollowPathResultHumble {
    /// Placeholder.
    pub result: Empty,
}
ros_type!(FollowPathResultHumble, "nav2_msgs/action/FollowPath_Result");

/// `nav2_msgs/action/FollowPath` feedback (same in Humble and Jazzy).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct FollowPathFeedback {
    /// Remaining distance to the path's end, m.
    pub distance_to_goal: f32,
    /// Current speed, m/s.
    pub speed: f32,
}
ros_type!(FollowPathFeedback, "nav2_msgs/action/FollowPath_Feedback");

// ---------------------------------------------------------------------------------------------------------
// Action protocol wrappers (what an action server actually sends and receives on the wire)
// ---------------------------------------------------------------------------------------------------------

/// `unique_identifier_msgs/msg/UUID`: the goal id of an action (16 raw bytes, no length prefix).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub struct Uuid {
    /// The bytes.
    pub uuid: [u8; 16],
}
ros_type!(Uuid, "unique_identifier_msgs/msg/UUID");

/// `action_msgs/msg/GoalStatus` status codes, as carried by `GetResult` responses.
pub mod goal_status {
    /// Unknown.
    pub const STATUS_UNKNOWN: i8 = 0;
    /// Accepted, not yet executing.
    pub const STATUS_ACCEPTED: i8 = 1;
    /// Executing.
    pub const STATUS_EXECUTING: i8 = 2;
    /// Cancel requested.
    pub const STATUS_CANCELING: i8 = 3;
    /// Finished successfully.
    pub const STATUS_SUCCEEDED: i8 = 4;
    /// Cancelled.
    pub const STATUS_CANCELED: i8 = 5;
    /// Aborted by the server.
    pub const STATUS_ABORTED: i8 = 6;
}

/// `FollowPath_SendGoal_Request`: goal id + goal. `G` is [`FollowPathGoal`] (Jazzy) or
/// [`FollowPathGoalHumble`].
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct FollowPathSendGoalRequest<G = FollowPathGoal> {
    /// Client-chosen goal id.
    pub goal_id: Uuid,
    /// The goal.
    pub goal: G,
}

/// `FollowPath_SendGoal_Response`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct FollowPathSendGoalResponse {
    /// Whether the server accepted the goal.
    pub accepted: bool,
    /// When it was accepted.
    pub stamp: Time,
}
ros_type!(FollowPathSendGoalResponse, "nav2_msgs/action/FollowPath_SendGoal_Response");

/// `FollowPath_GetResult_Request`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct FollowPathGetResultRequest {
    /// Goal whose result is wanted.
    pub goal_id: Uuid,
}
ros_type!(FollowPathGetResultRequest, "nav2_msgs/action/FollowPath_GetResult_Request");

/// `FollowPath_GetResult_Response`: a [`goal_status`] code + the result. `R` is [`FollowPathResult`]
/// (Jazzy) or [`FollowPathResultHumble`].
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct FollowPathGetResultResponse<R = FollowPathResult> {
    /// Final status, one of [`goal_status`].
    pub status: i8,
    /// The result.
    pub result: R,
}

/// `FollowPath_FeedbackMessage`: goal id + feedback, published on the action's feedback topic.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct FollowPathFeedbackMessage {
    /// Goal the feedback belongs to.
    pub goal_id: Uuid,
    /// The feedback.
    pub feedback: FollowPathFeedback,
}
ros_type!(FollowPathFeedbackMessage, "nav2_msgs/action/FollowPath_FeedbackMessage");

ros_type!(FollowPathSendGoalRequest<FollowPathGoal>, "nav2_msgs/action/FollowPath_SendGoal_Request");
ros_type!(FollowPathSendGoalRequest<FollowPathGoalHumble>, "nav2_msgs/action/FollowPath_SendGoal_Request");
ros_type!(FollowPathGetResultResponse<FollowPathResult>, "nav2_msgs/action/FollowPath_GetResult_Response");
ros_type!(FollowPathGetResultResponse<FollowPathResultHumble>, "nav2_msgs/action/FollowPath_GetResult_Response");

// ---------------------------------------------------------------------------------------------------------
// diagnostic_msgs
// ---------------------------------------------------------------------------------------------------------

/// `diagnostic_msgs/msg/KeyValue`: one named value of a [`DiagnosticStatus`].
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct KeyValue {
    /// What the value is.
    pub key: String,
    /// The value, as text.
    pub value: String,
}
ros_type!(KeyValue, "diagnostic_msgs/msg/KeyValue");

/// `diagnostic_msgs/msg/DiagnosticStatus`: the state of one component, as `rqt_robot_monitor` and
/// `diagnostic_aggregator` read it.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct DiagnosticStatus {
    /// One of [`DiagnosticStatus::OK`], [`DiagnosticStatus::WARN`], [`DiagnosticStatus::ERROR`],
    /// [`DiagnosticStatus::STALE`] (a `byte` on the wire).
    pub level: u8,
    /// Component name, by convention `"<node name>: <component>"`.
    pub name: String,
    /// One line for a person.
    pub message: String,
    /// Which hardware (or software unit) the status is about.
    pub hardware_id: String,
    /// Named values.
    pub values: Vec<KeyValue>,
}
ros_type!(DiagnosticStatus, "diagnostic_msgs/msg/DiagnosticStatus");

impl DiagnosticStatus {
    /// Working as intended.
    pub const OK: u8 = 0;
    /// Working, but something needs attention.
    pub const WARN: u8 = 1;
    /// Not doing its job.
    pub const ERROR: u8 = 2;
    /// No recent report (set by monitors, not by the component).
    pub const STALE: u8 = 3;

    /// The value under `key`, if any.
    pub fn value(&self, key: &str) -> Option<&str> {
        self.values.iter().find(|kv| kv.key == key).map(|kv| kv.value.as_str())
    }
}

/// `diagnostic_msgs/msg/DiagnosticArray`, the type of `/diagnostics`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct DiagnosticArray {
    /// Stamp of the report.
    pub header: Header,
    /// One entry per component.
    pub status: Vec<DiagnosticStatus>,
}
ros_type!(DiagnosticArray, "diagnostic_msgs/msg/DiagnosticArray");

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_nanos_round_trip_and_negative() {
        let t = Time::from_nanos(1_718_000_000_100_000_000);
        assert_eq!(t, Time { sec: 1_718_000_000, nanosec: 100_000_000 });
        assert_eq!(t.to_nanos(), 1_718_000_000_100_000_000);
        let n = Time::from_nanos(-1);
        assert_eq!(n, Time { sec: -1, nanosec: 999_999_999 });
        assert_eq!(n.to_nanos(), -1);
        assert!((Time { sec: 2, nanosec: 0 }.seconds_since(Time { sec: 1, nanosec: 500_000_000 }) - 0.5).abs() < 1e-12);
    }

    #[test]
    fn quaternion_yaw_round_trip() {
        for yaw in [-3.0, -1.0, 0.0, 0.05, 1.5, 3.1] {
            assert!((Quaternion::from_yaw(yaw).yaw() - yaw).abs() < 1e-12);
        }
        assert_eq!(Quaternion::default(), Quaternion::IDENTITY);
    }

    #[test]
    fn header_bytes_match_hand_layout() {
        // Time (8 bytes) + string length 5 ("base" + NUL) + bytes.
        let h = Header::new(Time { sec: 1, nanosec: 2 }, "base");
        let b = encode(&h);
        assert_eq!(b, [0, 1, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0, 5, 0, 0, 0, b'b', b'a', b's', b'e', 0]);
    }

    #[test]
    fn diagnostic_array_bytes_match_hand_layout() {
        let a = DiagnosticArray {
            header: Header::new(Time { sec: 3, nanosec: 0 }, ""),
            status: vec![DiagnosticStatus {
                level: DiagnosticStatus::ERROR,
                name: "n".into(),
                message: "m".into(),
                hardware_id: String::new(),
                values: vec![KeyValue { key: "k".into(), value: "v".into() }],
            }],
        };
        let b = encode(&a);
        #[rustfmt::skip]
        let want: [u8; 70] = [
            0, 1, 0, 0,                                 // CDR_LE
            3, 0, 0, 0, 0, 0, 0, 0,  1, 0, 0, 0, 0,     // stamp, frame_id "" (length 1: the NUL)
            0, 0, 0,  1, 0, 0, 0,                       // pad to 4, one status
            2,  0, 0, 0,  2, 0, 0, 0, b'n', 0,          // level byte, pad, name "n"
            0, 0,  2, 0, 0, 0, b'm', 0,                 // pad, message "m"
            0, 0,  1, 0, 0, 0, 0,                       // pad, hardware_id ""
            0, 0, 0,  1, 0, 0, 0,                       // pad, one value
            2, 0, 0, 0, b'k', 0,  0, 0,  2, 0, 0, 0, b'v', 0, // key "k", pad, value "v"
        ];
        assert_eq!(b, want);
        assert_eq!(decode::<DiagnosticArray>(&b).unwrap(), a);
        assert_eq!(a.status[0].value("k"), Some("v"));
    }

    #[test]
    fn rejects_short_foreign_and_trailing() {
        assert!(matches!(decode::<Twist>(&[0, 1]), Err(DecodeError::TooShort { len: 2, .. })));
        let mut b = encode(&Twist::default());
        b[1] = 0x07; // PL_CDR2_LE
        assert!(matches!(decode::<Twist>(&b), Err(DecodeError::UnsupportedEncapsulation { kind: 7, .. })));
        let mut b = encode(&Twist::default());
        b.extend_from_slice(&[0; 8]);
        assert!(matches!(decode::<Twist>(&b), Err(DecodeError::TrailingBytes { trailing: 8, .. })));
        // Up to 3 bytes of end padding are what some RMWs add; accepted.
        let mut b = encode(&Header::new(Time::default(), "ab"));
        b.extend_from_slice(&[0; 3]);
        assert!(decode::<Header>(&b).is_ok());
    }

    #[test]
    fn big_endian_payload_decodes() {
        let mut b = vec![0u8, 0, 0, 0];
        b.extend_from_slice(&1.5f32.to_be_bytes());
        b.extend_from_slice(&(-2.0f32).to_be_bytes());
        let f: FollowPathFeedback = decode(&b).unwrap();
        assert_eq!(f, FollowPathFeedback { distance_to_goal: 1.5, speed: -2.0 });
    }

    #[test]
    fn huge_length_prefix_fails_without_allocating() {
        // A LaserScan whose `ranges` claims u32::MAX elements in a 100-byte buffer.
        let mut b = encode(&LaserScan { header: Header::new(Time::default(), "l"), ..Default::default() });
        let n = b.len();
        // The last 8 bytes are the two empty sequence lengths; corrupt the first.
        b[n - 8..n - 4].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(matches!(decode::<LaserScan>(&b), Err(DecodeError::Malformed { .. })));
    }
}
