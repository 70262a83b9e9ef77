//! `replayed.mcap`: the original topics plus the planner's command and local goal, for Foxglove or RViz.
//!
//! Schemas use the `ros2msg` encoding with message definitions written here for the types the planner reads
//! and writes (the reader does not carry the bag's own definitions, and Humble sqlite bags have none). Topics
//! of other types are copied with their type name as schema name and an empty definition, so a viewer lists
//! them but cannot decode them.

use super::bag::{RawMessage, TopicInfo};
use super::harness::{ReplayError, TickRecord};
use msg_bridge::msgs::{encode, Header, Point, Pose, PoseStamped, Quaternion, Time, Twist, Vector3};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// (type, definition body, dependencies), fully qualified so no package-relative lookup is needed.
const DEFS: &[(&str, &str, &[&str])] = &[
    ("builtin_interfaces/msg/Time", "int32 sec\nuint32 nanosec\n", &[]),
    ("std_msgs/msg/Header", "builtin_interfaces/Time stamp\nstring frame_id\n", &["builtin_interfaces/msg/Time"]),
    ("geometry_msgs/msg/Vector3", "float64 x\nfloat64 y\nfloat64 z\n", &[]),
    ("geometry_msgs/msg/Point", "float64 x\nfloat64 y\nfloat64 z\n", &[]),
    ("geometry_msgs/msg/Quaternion", "float64 x\nfloat64 y\nfloat64 z\nfloat64 w\n", &[]),
    (
        "geometry_msgs/msg/Pose",
        "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n",
        &["geometry_msgs/msg/Point", "geometry_msgs/msg/Quaternion"],
    ),
    (
        "geometry_msgs/msg/PoseStamped",
        "std_msgs/Header header\ngeometry_msgs/Pose pose\n",
        &["std_msgs/msg/Header", "geometry_msgs/msg/Pose"],
    ),
    (
        "geometry_msgs/msg/PoseWithCovariance",
        "geometry_msgs/Pose pose\nfloat64[36] covariance\n",
        &["geometry_msgs/msg/Pose"],
    ),
    (
        "geometry_msgs/msg/Twist",
        "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n",
        &["geometry_msgs/msg/Vector3"],
    ),
    (
        "geometry_msgs/msg/TwistStamped",
        "std_msgs/Header header\ngeometry_msgs/Twist twist\n",
        &["std_msgs/msg/Header", "geometry_msgs/msg/Twist"],
    ),
    (
        "geometry_msgs/msg/TwistWithCovariance",
        "geometry_msgs/Twist twist\nfloat64[36] covariance\n",
        &["geometry_msgs/msg/Twist"],
    ),
    (
        "geometry_msgs/msg/Transform",
        "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n",
        &["geometry_msgs/msg/Vector3", "geometry_msgs/msg/Quaternion"],
    ),
    (
        "geometry_msgs/msg/TransformStamped",
        "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform\n",
        &["std_msgs/msg/Header", "geometry_msgs/msg/Transform"],
    ),
    (
        "tf2_msgs/msg/TFMessage",
        "geometry_msgs/TransformStamped[] transforms\n",
        &["geometry_msgs/msg/TransformStamped"],
    ),
    (
        "sensor_msgs/msg/LaserScan",
        "std_msgs/Header header\nfloat32 angle_min\nfloat32 angle_max\nfloat32 angle_increment\n\
         float32 time_increment\nfloat32 scan_time\nfloat32 range_min\nfloat32 range_max\nfloat32[] ranges\n\
         float32[] intensities\n",
        &["std_msgs/msg/Header"],
    ),
    (
        "nav_msgs/msg/Odometry",
        "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\n\
         geometry_msgs/TwistWithCovariance twist\n",
        &["std_msgs/msg/Header", "geometry_msgs/msg/PoseWithCovariance", "geometry_msgs/msg/TwistWithCovariance"],
    ),
    (
        "nav_msgs/msg/Path",
        "std_msgs/Header header\ngeometry_msgs/PoseStamped[] poses\n",
        &["std_msgs/msg/Header", "geometry_msgs/msg/PoseStamped"],
    ),
];

/// The `ros2msg` schema text for `type_name` with its dependencies, or `None` for a type this module has no schema for.
pub fn ros2msg_definition(type_name: &str) -> Option<String> {
    let find = |t: &str| DEFS.iter().find(|d| d.0 == t);
    let root = find(type_name)?;
    let mut out = root.1.to_owned();
    // Depth-first, each dependency once, in first-use order.
    let mut seen: Vec<&str> = vec![root.0];
    let mut stack: Vec<&str> = root.2.iter().rev().copied().collect();
    while let Some(t) = stack.pop() {
        if seen.contains(&t) {
            continue;
        }
        seen.push(t);
        let d = find(t)?;
        out.push_str(&"=".repeat(80));
        out.push('\n');
        out.push_str(&format!("MSG: {}\n", t.replacen("/msg/", "/", 1)));
        out.push_str(d.1);
        stack.extend(d.2.iter().rev().copied());
    }
    Some(out)
}

/// An MCAP being written alongside the replay.
pub struct ReplayedMcap {
    path: PathBuf,
    w: mcap::Writer<BufWriter<File>>,
    /// Channel of each original topic (by topic index).
    channels: Vec<u16>,
    cmd_vel: u16,
    local_goal: u16,
    seq: BTreeMap<u16, u32>,
}

impl std::fmt::Debug for ReplayedMcap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ReplayedMcap").field("path", &self.path).finish_non_exhaustive()
    }
}

impl ReplayedMcap {
    /// Create `path` with a channel for every topic of the input and the planner's two outputs.
    pub fn create(path: &Path, topics: &[TopicInfo]) -> Result<Self, ReplayError> {
        let merr = |e: mcap::McapError| ReplayError::Mcap { path: path.to_owned(), why: e.to_string() };
        let f = File::create(path).map_err(|source| ReplayError::Output { path: path.to_owned(), source })?;
        let mut w = mcap::WriteOptions::new().profile("ros2").create(BufWriter::new(f)).map_err(merr)?;
        let schema = |w: &mut mcap::Writer<_>, t: &str| -> Result<u16, ReplayError> {
            let def = ros2msg_definition(t).unwrap_or_default();
            w.add_schema(t, "ros2msg", def.as_bytes()).map_err(merr)
        };
        let mut channels = Vec::with_capacity(topics.len());
        for t in topics {
            let s = schema(&mut w, &t.type_name)?;
            let mut meta = BTreeMap::new();
            if !t.offered_qos.is_empty() {
                meta.insert("offered_qos_profiles".to_owned(), t.offered_qos.clone());
            }
            channels.push(w.add_channel(s, &t.name, "cdr", &meta).map_err(merr)?);
        }
        let taken = |n: &str| topics.iter().any(|t| t.name == n);
        let goal_topic = if taken("/local_goal") { "/dfps_nav/local_goal" } else { "/local_goal" };
        let s = schema(&mut w, "geometry_msgs/msg/Twist")?;
        let cmd_vel = w.add_channel(s, "/dfps_nav/cmd_vel", "cdr", &BTreeMap::new()).map_err(merr)?;
        let s = schema(&mut w, "geometry_msgs/msg/PoseStamped")?;
        let local_goal = w.add_channel(s, goal_topic, "cdr", &BTreeMap::new()).map_err(merr)?;
        Ok(Self { path: path.to_owned(), w, channels, cmd_vel, local_goal, seq: BTreeMap::new() })
    }

    fn put(&mut self, channel: u16, log_time_ns: i64, data: &[u8]) -> Result<(), ReplayError> {
        let seq = self.seq.entry(channel).or_insert(0);
        *seq = seq.wrapping_add(1);
        let t = log_time_ns.max(0) as u64;
        let header = mcap::records::MessageHeader { channel_id: channel, sequence: *seq, log_time: t, publish_time: t };
        self.w
            .write_to_known_channel(&header, data)
            .map_err(|e| ReplayError::Mcap { path: self.path.clone(), why: e.to_string() })
    }

    /// Copy one original message.
    pub fn write_original(&mut self, m: &RawMessage) -> Result<(), ReplayError> {
        self.put(self.channels[m.topic_index], m.log_time_ns, &m.data)
    }

    /// The planner's command (zero on a stop) and, when it drove, the local goal in `base_frame`.
    pub fn write_tick(&mut self, t: &TickRecord, base_frame: &str) -> Result<(), ReplayError> {
        let tw = Twist {
            linear: Vector3 { x: t.velocity[0] as f64, y: t.velocity[1] as f64, z: 0.0 },
            angular: Vector3::default(),
        };
        self.put(self.cmd_vel, t.time_ns, &encode(&tw))?;
        if let Some(g) = t.local_goal {
            let p = PoseStamped {
                header: Header::new(Time::from_nanos(t.time_ns), base_frame),
                pose: Pose { position: Point { x: g[0], y: g[1], z: 0.0 }, orientation: Quaternion::default() },
            };
            self.put(self.local_goal, t.time_ns, &encode(&p))?;
        }
        Ok(())
    }

    /// Write the summary and footer.
    pub fn finish(mut self) -> Result<(), ReplayError> {
        self.w.finish().map_err(|e| ReplayError::Mcap { path: self.path.clone(), why: e.to_string() })?;
        Ok(())
    }
}
