//! The replay harness: drive the very same [`Planner`] the ROS 2 node runs with a recorded bag, on bag time,
//! and report what it would have commanded.
//!
//! Every message of the bag is read in log-time order. Scans, odometry, TF and plans are handed to the planner
//! with `now` = their log (receive) time, exactly what the node's subscription callbacks do. The planner is
//! asked for a decision at 10 Hz of bag time (ticks at `bag start + k · period`), after every message logged at
//! or before the tick, so each tick sees the inputs the node would have had at that instant and the planner's
//! own staleness rules (scan/odom/TF timeouts) apply unchanged.
//!
//! The outputs (`commands.csv`, `report.json`, the optional plot and `replayed.mcap`) are a pure function of
//! the bag's messages and the model: the same recording in sqlite3 or MCAP storage gives byte-identical files.
//! Only the wall-clock figures ([`Timing`]) differ between runs, so they are kept out of `report.json`.

use super::bag::{Bag, BagError, TopicInfo, TopicSelection};
use crate::model::{ModelError, PolicyModel};
use crate::planner::{Decision, Planner, PlannerConfig, PlannerError, StopReason};
use msg_bridge::msgs::{
    decode, DecodeError, LaserScan, Odometry, Path as PathMsg, PoseStamped, TFMessage, Time, Twist, TwistStamped,
};
use msg_bridge::tf::planar;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// ROS type names the harness selects topics by.
pub const SCAN_TYPE: &str = "sensor_msgs/msg/LaserScan";
/// Odometry type.
pub const ODOM_TYPE: &str = "nav_msgs/msg/Odometry";
/// Global plan type.
pub const PATH_TYPE: &str = "nav_msgs/msg/Path";
/// `/tf` and `/tf_static` type.
pub const TF_TYPE: &str = "tf2_msgs/msg/TFMessage";
/// Recorded velocity command, unstamped.
pub const TWIST_TYPE: &str = "geometry_msgs/msg/Twist";
/// Recorded velocity command, stamped (Nav2 Jazzy `enable_stamped_cmd_vel`).
pub const TWIST_STAMPED_TYPE: &str = "geometry_msgs/msg/TwistStamped";
/// A goal (`goal_pose`, read with `accept_goal_pose`).
pub const POSE_STAMPED_TYPE: &str = "geometry_msgs/msg/PoseStamped";

/// Most ticks one replay runs: 10 million (about 11.6 days of bag time at 10 Hz).
pub const MAX_TICKS: i64 = 10_000_000;

/// How to replay a bag.
#[derive(Debug, Clone)]
pub struct ReplayOptions {
    /// The planner's parameters (the node's ROS parameters).
    pub planner: PlannerConfig,
    /// Decision rate on bag time, Hz (the node's controller frequency).
    pub control_rate_hz: f64,
    /// Scan topic; `None` picks the LaserScan topic (preferring `/scan`).
    pub scan_topic: Option<String>,
    /// Odometry topic; `None` picks the Odometry topic (preferring `/odom`).
    pub odom_topic: Option<String>,
    /// Plan topic; `None` picks the Path topic (preferring `/plan`).
    pub plan_topic: Option<String>,
    /// Recorded command topic to compare with; `None` picks a Twist/TwistStamped topic (preferring `/cmd_vel`).
    pub cmd_vel_topic: Option<String>,
    /// Transform topic; `None` picks a TFMessage topic whose name does not end in `tf_static` (preferring
    /// `/tf`). One topic only: a multi-robot bag holds one `…/tf` per robot, with the same frame names.
    pub tf_topic: Option<String>,
    /// Static transform topic; `None` picks a TFMessage topic whose name ends in `tf_static` (preferring
    /// `/tf_static`).
    pub tf_static_topic: Option<String>,
    /// Drive straight toward each pose on the goal topic, as the node does with `accept_goal_pose` (a goal
    /// pose and a plan each replace the other, latest first).
    pub accept_goal_pose: bool,
    /// Goal topic (with `accept_goal_pose`); `None` picks a PoseStamped topic (preferring `/goal_pose`).
    pub goal_pose_topic: Option<String>,
    /// Write `commands.csv`, `report.json` (and the plot / MCAP if asked) into this directory.
    pub out_dir: Option<PathBuf>,
    /// Also draw `path.svg` into `out_dir`.
    pub plot: bool,
    /// Also write `replayed.mcap` into `out_dir`.
    pub write_mcap: bool,
    /// Show a progress bar on stderr.
    pub progress: bool,
}

impl Default for ReplayOptions {
    fn default() -> Self {
        Self {
            planner: PlannerConfig::default(),
            control_rate_hz: 10.0,
            scan_topic: None,
            odom_topic: None,
            plan_topic: None,
            cmd_vel_topic: None,
            tf_topic: None,
            tf_static_topic: None,
            accept_goal_pose: false,
            goal_pose_topic: None,
            out_dir: None,
            plot: false,
            write_mcap: false,
            progress: false,
        }
    }
}

/// Why a replay could not run.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The bag could not be read.
    #[error(transparent)]
    Bag(#[from] BagError),
    /// A message on a topic the planner consumes does not decode as its type.
    #[error(
        "message #{index} on {topic} (log time {log_time_ns} ns) does not decode: {source}; \
         if the topic carries another type, pick the right one with --{role}-topic"
    )]
    Decode {
        /// Topic name.
        topic: String,
        /// 0-based index of the message within its topic.
        index: u64,
        /// Its log time.
        log_time_ns: i64,
        /// Which CLI override selects this role (`scan`, `odom`, `plan`, `cmd-vel`; `tf` has none).
        role: &'static str,
        /// The decoder's report.
        #[source]
        source: DecodeError,
    },
    /// No model at the given path.
    #[error(
        "no policy model at {path}: train one with `dfps-nav train` \
         or pass --model PATH"
    )]
    ModelMissing {
        /// The path tried.
        path: PathBuf,
    },
    /// The model file exists but cannot be used.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The planner rejected its parameters or the model.
    #[error(transparent)]
    Planner(#[from] PlannerError),
    /// A topic override names a topic the bag lacks or one of the wrong type.
    #[error("--{role}-topic {topic}: {why}")]
    Topic {
        /// Which override.
        role: &'static str,
        /// The topic given.
        topic: String,
        /// What is wrong, with the candidates.
        why: String,
    },
    /// The bag has no messages, so there is no bag time to replay on.
    #[error("{0}: the bag holds no messages, nothing to replay")]
    Empty(PathBuf),
    /// The bag's messages span more ticks than a replay will run.
    #[error(
        "{path}: messages span {span_s:.0} s, {ticks} ticks at the control rate (limit {MAX_TICKS}); a message \
         is probably mis-stamped: check `ros2 bag info`, or replay a cut of the bag"
    )]
    TooLong {
        /// The bag.
        path: PathBuf,
        /// First to last log time, s.
        span_s: f64,
        /// Ticks it would take.
        ticks: i64,
    },
    /// A replay option is out of range.
    #[error("invalid replay option: {0}")]
    Option(String),
    /// An output file could not be written.
    #[error("cannot write {path}: {source}")]
    Output {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The plot could not be drawn.
    #[error("cannot draw {path}: {why}")]
    Plot {
        /// The SVG file.
        path: PathBuf,
        /// What plotters reported.
        why: String,
    },
    /// The replayed MCAP could not be written.
    #[error("cannot write {path}: {why}")]
    Mcap {
        /// The MCAP file.
        path: PathBuf,
        /// What the MCAP writer reported.
        why: String,
    },
}

/// One control tick of the replay (one row of `commands.csv`).
#[derive(Debug, Clone, PartialEq)]
pub struct TickRecord {
    /// Tick time, seconds since the bag's first message.
    pub t: f64,
    /// Tick time, bag log time in ns.
    pub time_ns: i64,
    /// Commanded planar velocity in the base frame, m/s (zero on a stop).
    pub velocity: [f32; 2],
    /// Why the planner stopped, `None` when it drove.
    pub stop: Option<StopReason>,
    /// Local goal in the base frame (the observation's goal), when it drove.
    pub local_goal: Option<[f64; 2]>,
    /// Smallest range of the downsampled scan, m, when it drove.
    pub min_clearance: Option<f32>,
    /// Robot pose `(x, y, yaw)` in the global frame from TF at the tick, when TF had it fresh.
    pub robot_pose: Option<[f64; 3]>,
    /// The latest recorded command at or before the tick (linear x, y), when the bag has one.
    pub recorded_cmd: Option<[f64; 2]>,
    /// The command came from the planner's stall escape (sampled policy), not the mean.
    pub escaping: bool,
    /// The collision guard cut the command (`collision_guard`).
    pub guard_limited: bool,
}

/// The topics the harness used for each input.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct TopicRoles {
    /// LaserScan topic.
    pub scan: Option<String>,
    /// Odometry topic.
    pub odom: Option<String>,
    /// Global plan topic.
    pub plan: Option<String>,
    /// Recorded command topic.
    pub cmd_vel: Option<String>,
    /// Transform topic.
    pub tf: Option<String>,
    /// Static transform topic.
    pub tf_static: Option<String>,
    /// Goal topic (with `accept_goal_pose`).
    pub goal_pose: Option<String>,
}

/// Per-topic message counts.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TopicCount {
    /// ROS type.
    #[serde(rename = "type")]
    pub type_name: String,
    /// Messages read.
    pub messages: u64,
    /// Of those, decoded and fed to the planner (or the comparison).
    pub decoded: u64,
}

/// Commanded speed statistics, m/s.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct SpeedStats {
    /// Mean over all ticks (stops count as 0).
    pub mean: f64,
    /// Mean over the ticks that drove.
    pub mean_driving: f64,
    /// Largest commanded speed.
    pub max: f64,
}

/// Agreement of the planner's commands with the recorded `/cmd_vel`, over ticks that have a recorded command at
/// or before them.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Agreement {
    /// Recorded topic.
    pub topic: String,
    /// Ticks compared.
    pub pairs: u64,
    /// Mean absolute error per axis (x, y), m/s.
    pub mae: [f64; 2],
    /// Mean norm of the difference vector, m/s.
    pub mae_norm: f64,
    /// Mean cosine similarity over the pairs where both commands move (norm > 1 cm/s); `None` if none do.
    pub cosine_similarity: Option<f64>,
    /// Pairs that entered the cosine mean.
    pub cosine_pairs: u64,
    /// Pearson correlation per axis; `None` where either series is constant.
    pub correlation: [Option<f64>; 2],
}

/// What `report.json` holds: the deterministic outcome of a replay.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Report {
    /// Ticks run.
    pub ticks: u64,
    /// Control rate, Hz.
    pub control_rate_hz: f64,
    /// Bag time covered (first to last message), s.
    pub duration_s: f64,
    /// Messages read, all topics.
    pub messages: u64,
    /// Per topic.
    pub topics: BTreeMap<String, TopicCount>,
    /// The topics used for each input.
    pub roles: TopicRoles,
    /// Ticks on which the planner drove.
    pub driving_ticks: u64,
    /// Driving ticks whose command came from the stall escape (`stall_escape`; 0 when off).
    pub escape_ticks: u64,
    /// Driving ticks whose command the collision guard cut (`collision_guard`; 0 when off).
    pub guard_ticks: u64,
    /// Ticks stopped, by [`StopReason::label`].
    pub stopped: BTreeMap<String, u64>,
    /// The first full message of each stop reason (what to fix).
    pub first_stop_message: BTreeMap<String, String>,
    /// The last tick's outcome: `drive` or a stop label.
    pub final_decision: String,
    /// Commanded speed, m/s.
    pub speed: SpeedStats,
    /// Smallest scan clearance over the driving ticks, m, and the tick time (s) it occurred.
    pub min_clearance: Option<(f32, f64)>,
    /// Plans (and goal poses) received / rejected by `set_plan`.
    pub plans_received: u64,
    /// Plans rejected.
    pub plans_rejected: u64,
    /// The first few rejection messages.
    pub plan_rejections: Vec<String>,
    /// The first few malformed transforms.
    pub tf_errors: Vec<String>,
    /// Agreement with the recorded command, when the bag has one.
    pub agreement: Option<Agreement>,
    /// Damage the reader worked around (e.g. a truncated MCAP), without file paths.
    pub bag_warnings: Vec<String>,
    /// Every tick (what `commands.csv` holds); not in `report.json`.
    #[serde(skip)]
    pub tick_records: Vec<TickRecord>,
    /// Wall-clock figures; not in `report.json` because they differ from run to run.
    #[serde(skip)]
    pub timing: Timing,
}

/// How fast the replay ran (not deterministic, so kept apart from the rest of the report).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Timing {
    /// The bag replayed.
    pub bag: String,
    /// Its storage plugin.
    pub storage: String,
    /// The rosbag2 compression the reader decoded (`zstd, file mode` or `zstd, message mode`), if any.
    pub compression: Option<String>,
    /// Wall time of the whole replay (open, read, decode, plan, write outputs), s.
    pub wall_s: f64,
    /// Bag duration / wall time.
    pub speed_x_real_time: f64,
}

/// Replay `bag` through a planner running `model`.
pub fn run(bag: &Path, model: &PolicyModel, opts: &ReplayOptions) -> Result<Report, ReplayError> {
    run_with(bag, model, opts, |_, _| {})
}

/// Like [`run`], but load the model from `model_path` (with an error that says how to get one if it is
/// missing).
pub fn run_file(bag: &Path, model_path: &Path, opts: &ReplayOptions) -> Result<Report, ReplayError> {
    run(bag, &load_model(model_path)?, opts)
}

/// The policy file [`run_file`] loads, with an error that says how to get one if it is missing: for a caller
/// that replays several bags with one model.
pub fn load_model(model_path: &Path) -> Result<PolicyModel, ReplayError> {
    if !model_path.exists() {
        return Err(ReplayError::ModelMissing { path: model_path.to_owned() });
    }
    Ok(PolicyModel::load(model_path)?)
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Role {
    Scan,
    Odom,
    Plan,
    CmdVel { stamped: bool },
    Tf { is_static: bool },
    GoalPose,
    Other,
}

/// Pick the topic for one input: the override (checked), else the single topic of the wanted types, preferring
/// `preferred` by name, else the first by name.
fn pick(
    topics: &[TopicInfo],
    types: &[&str],
    preferred: &str,
    over: Option<&str>,
    role: &'static str,
) -> Result<Option<usize>, ReplayError> {
    pick_named(topics, types, |_| true, preferred, over, role)
}

/// [`pick`], where only topics whose name passes `by_name` are found without an override.
fn pick_named(
    topics: &[TopicInfo],
    types: &[&str],
    by_name: impl Fn(&str) -> bool,
    preferred: &str,
    over: Option<&str>,
    role: &'static str,
) -> Result<Option<usize>, ReplayError> {
    let candidates: Vec<usize> = (0..topics.len()).filter(|&i| types.contains(&topics[i].type_name.as_str())).collect();
    if let Some(name) = over {
        let Some(i) = topics.iter().position(|t| t.name == name) else {
            return Err(ReplayError::Topic {
                role,
                topic: name.into(),
                why: format!(
                    "not in the bag; topics of type {}: [{}]",
                    types.join(" or "),
                    candidates.iter().map(|&i| topics[i].name.as_str()).collect::<Vec<_>>().join(", ")
                ),
            });
        };
        if !candidates.contains(&i) {
            return Err(ReplayError::Topic {
                role,
                topic: name.into(),
                why: format!("has type {}, expected {}", topics[i].type_name, types.join(" or ")),
            });
        }
        return Ok(Some(i));
    }
    if let Some(&i) = candidates.iter().find(|&&i| topics[i].name == preferred) {
        return Ok(Some(i));
    }
    Ok(candidates
        .into_iter()
        .filter(|&i| by_name(&topics[i].name))
        .min_by(|&a, &b| topics[a].name.cmp(&topics[b].name)))
}

fn roles(bag: &Bag, opts: &ReplayOptions) -> Result<(Vec<Role>, TopicRoles), ReplayError> {
    let topics = bag.topics();
    let mut r = vec![Role::Other; topics.len()];
    let mut names = TopicRoles::default();
    if let Some(i) = pick(topics, &[SCAN_TYPE], "/scan", opts.scan_topic.as_deref(), "scan")? {
        r[i] = Role::Scan;
        names.scan = Some(topics[i].name.clone());
    }
    if let Some(i) = pick(topics, &[ODOM_TYPE], "/odom", opts.odom_topic.as_deref(), "odom")? {
        r[i] = Role::Odom;
        names.odom = Some(topics[i].name.clone());
    }
    if let Some(i) = pick(topics, &[PATH_TYPE], "/plan", opts.plan_topic.as_deref(), "plan")? {
        r[i] = Role::Plan;
        names.plan = Some(topics[i].name.clone());
    }
    let cmd_types = [TWIST_TYPE, TWIST_STAMPED_TYPE];
    if let Some(i) = pick(topics, &cmd_types, "/cmd_vel", opts.cmd_vel_topic.as_deref(), "cmd-vel")? {
        r[i] = Role::CmdVel { stamped: topics[i].type_name == TWIST_STAMPED_TYPE };
        names.cmd_vel = Some(topics[i].name.clone());
    }
    // rosbag2 records both as TFMessage; without an override only the name tells latched static transforms
    // apart.
    let is_static_name = |n: &str| n.ends_with("tf_static");
    let tf = pick_named(topics, &[TF_TYPE], |n| !is_static_name(n), "/tf", opts.tf_topic.as_deref(), "tf")?;
    let tf_static =
        pick_named(topics, &[TF_TYPE], is_static_name, "/tf_static", opts.tf_static_topic.as_deref(), "tf-static")?;
    if let (Some(a), Some(b)) = (tf, tf_static) {
        if a == b {
            return Err(ReplayError::Topic {
                role: "tf-static",
                topic: topics[a].name.clone(),
                why: "is also the transform topic; pass --tf-topic and --tf-static-topic with two topics".into(),
            });
        }
    }
    if let Some(i) = tf {
        r[i] = Role::Tf { is_static: false };
        names.tf = Some(topics[i].name.clone());
    }
    if let Some(i) = tf_static {
        r[i] = Role::Tf { is_static: true };
        names.tf_static = Some(topics[i].name.clone());
    }
    if opts.accept_goal_pose {
        let over = opts.goal_pose_topic.as_deref();
        if let Some(i) = pick(topics, &[POSE_STAMPED_TYPE], "/goal_pose", over, "goal-pose")? {
            r[i] = Role::GoalPose;
            names.goal_pose = Some(topics[i].name.clone());
        }
    }
    Ok((r, names))
}

fn decode_as<T: msg_bridge::msgs::RosMessage>(
    data: &[u8],
    topic: &str,
    index: u64,
    log_time_ns: i64,
    role: &'static str,
) -> Result<T, ReplayError> {
    decode::<T>(data).map_err(|source| ReplayError::Decode { topic: topic.into(), index, log_time_ns, role, source })
}

/// Like [`run`], calling `on_tick` after every tick with the tick's record and the planner (whose
/// [`Planner::last_observation`] is the observation of that tick when it drove, and whose TF buffer holds the
/// transforms as of the tick).
pub fn run_with(
    bag_path: &Path,
    model: &PolicyModel,
    opts: &ReplayOptions,
    mut on_tick: impl FnMut(&TickRecord, &Planner),
) -> Result<Report, ReplayError> {
    let wall = Instant::now();
    if !(opts.control_rate_hz.is_finite() && opts.control_rate_hz > 0.0 && opts.control_rate_hz <= 1000.0) {
        return Err(ReplayError::Option(format!("control_rate_hz must be in (0, 1000], got {}", opts.control_rate_hz)));
    }
    if (opts.plot || opts.write_mcap) && opts.out_dir.is_none() {
        return Err(ReplayError::Option("the plot and the replayed MCAP need an output directory (--out DIR)".into()));
    }
    let bag = Bag::open(bag_path)?;
    let (start, end) = match (bag.start_time_ns(), bag.end_time_ns()) {
        (Some(s), Some(e)) if bag.message_count() > 0 => (s, e),
        _ => return Err(ReplayError::Empty(bag_path.to_owned())),
    };
    let period_ns = (1e9 / opts.control_rate_hz).round() as i64;
    // A damaged or mis-stamped message far from the rest would otherwise ask for billions of ticks.
    let n_ticks = (end - start) / period_ns + 1;
    if n_ticks > MAX_TICKS {
        return Err(ReplayError::TooLong {
            path: bag_path.to_owned(),
            span_s: (end - start) as f64 * 1e-9,
            ticks: n_ticks,
        });
    }
    let (role_of, role_names) = roles(&bag, opts)?;
    let mut planner = Planner::new(model.clone(), opts.planner.clone())?;
    let global = opts.planner.global_frame.clone();
    let base = opts.planner.base_frame.clone();
    let tf_timeout = opts.planner.tf_timeout;

    if let Some(dir) = &opts.out_dir {
        std::fs::create_dir_all(dir).map_err(|source| ReplayError::Output { path: dir.clone(), source })?;
    }
    let mut mcap = match (&opts.out_dir, opts.write_mcap) {
        (Some(dir), true) => Some(super::mcap_out::ReplayedMcap::create(&dir.join("replayed.mcap"), bag.topics())?),
        _ => None,
    };

    let topics = bag.topics();
    let mut counts = vec![0u64; topics.len()];
    let mut decoded = vec![0u64; topics.len()];
    let mut k: i64 = 0;
    let mut recorded: Option<[f64; 2]> = None;
    let mut ticks: Vec<TickRecord> = Vec::with_capacity(n_ticks.max(0) as usize);
    let mut plans_received = 0u64;
    let mut plan_rejections = Vec::new();
    let mut plans_rejected = 0u64;
    let mut tf_errors = Vec::new();

    let bar = progress_bar(opts.progress, bag.message_count());

    let mut tick = |time_ns: i64,
                    planner: &mut Planner,
                    recorded: Option<[f64; 2]>,
                    mcap: &mut Option<super::mcap_out::ReplayedMcap>|
     -> Result<(), ReplayError> {
        let now = Time::from_nanos(time_ns);
        let d = planner.step(now);
        let robot_pose = planner.tf().lookup(&global, &base, now, tf_timeout).ok().map(|iso| {
            let (x, y, yaw) = planar(&iso);
            [x, y, yaw]
        });
        let rec = match &d {
            Decision::Drive(c) => TickRecord {
                t: (time_ns - start) as f64 * 1e-9,
                time_ns,
                velocity: c.velocity,
                stop: None,
                local_goal: Some(c.local_goal),
                min_clearance: Some(c.min_clearance),
                robot_pose,
                recorded_cmd: recorded,
                escaping: c.escaping,
                guard_limited: c.guard_limited,
            },
            Decision::Stop(r) => TickRecord {
                t: (time_ns - start) as f64 * 1e-9,
                time_ns,
                velocity: [0.0, 0.0],
                stop: Some(r.clone()),
                local_goal: None,
                min_clearance: None,
                robot_pose,
                recorded_cmd: recorded,
                escaping: false,
                guard_limited: false,
            },
        };
        if let Some(m) = mcap {
            m.write_tick(&rec, &base)?;
        }
        on_tick(&rec, planner);
        ticks.push(rec);
        Ok(())
    };

    for msg in bag.messages(&TopicSelection::All)? {
        let msg = msg?;
        while msg.log_time_ns > start + k * period_ns {
            tick(start + k * period_ns, &mut planner, recorded, &mut mcap)?;
            k += 1;
        }
        let i = msg.topic_index;
        let index = counts[i];
        counts[i] += 1;
        let now = Time::from_nanos(msg.log_time_ns);
        let (topic, data, lt) = (&*msg.topic, msg.data.as_slice(), msg.log_time_ns);
        match role_of[i] {
            Role::Scan => planner.on_scan(&decode_as::<LaserScan>(data, topic, index, lt, "scan")?, now),
            Role::Odom => planner.on_odom(&decode_as::<Odometry>(data, topic, index, lt, "odom")?, now),
            Role::Plan | Role::GoalPose => {
                let p = if role_of[i] == Role::Plan {
                    decode_as::<PathMsg>(data, topic, index, lt, "plan")?
                } else {
                    // The node's `accept_goal_pose`: a one-pose path, the straight line from the robot.
                    msg_bridge::path::goal_as_path(decode_as::<PoseStamped>(data, topic, index, lt, "goal-pose")?)
                };
                plans_received += 1;
                if let Err(e) = planner.set_plan(p) {
                    plans_rejected += 1;
                    if plan_rejections.len() < 8 {
                        plan_rejections.push(format!("message #{index} on {topic}: {e}"));
                    }
                }
            }
            Role::Tf { is_static } => {
                planner.on_tf(&decode_as::<TFMessage>(data, topic, index, lt, "tf")?, is_static);
                for e in planner.take_tf_errors() {
                    if tf_errors.len() < 8 {
                        tf_errors.push(format!("message #{index} on {topic}: {e}"));
                    }
                }
            }
            Role::CmdVel { stamped } => {
                let tw = if stamped {
                    decode_as::<TwistStamped>(data, topic, index, lt, "cmd-vel")?.twist
                } else {
                    decode_as::<Twist>(data, topic, index, lt, "cmd-vel")?
                };
                recorded = Some([tw.linear.x, tw.linear.y]);
            }
            Role::Other => {}
        }
        if role_of[i] != Role::Other {
            decoded[i] += 1;
        }
        if let Some(m) = &mut mcap {
            m.write_original(&msg)?;
        }
        if let Some(b) = &bar {
            b.inc(1);
        }
    }
    while start + k * period_ns <= end {
        tick(start + k * period_ns, &mut planner, recorded, &mut mcap)?;
        k += 1;
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    if let Some(m) = mcap {
        m.finish()?;
    }

    let mut report = summarise(&ticks, opts.control_rate_hz, role_names);
    report.duration_s = (end - start) as f64 * 1e-9;
    report.messages = counts.iter().sum();
    report.topics = topics
        .iter()
        .enumerate()
        .map(|(i, t)| {
            (t.name.clone(), TopicCount { type_name: t.type_name.clone(), messages: counts[i], decoded: decoded[i] })
        })
        .collect();
    report.plans_received = plans_received;
    report.plans_rejected = plans_rejected;
    report.plan_rejections = plan_rejections;
    report.tf_errors = tf_errors;
    report.bag_warnings = bag
        .warnings()
        .iter()
        .map(|w| match w.byte_offset {
            Some(o) => format!("at byte {o}: {}", w.message),
            None => w.message.clone(),
        })
        .collect();

    if let Some(dir) = &opts.out_dir {
        super::output::write_commands_csv(&dir.join("commands.csv"), &ticks)?;
        let json = serde_json::to_string_pretty(&report).expect("the report has only plain fields");
        let p = dir.join("report.json");
        std::fs::write(&p, json + "\n").map_err(|source| ReplayError::Output { path: p, source })?;
        if opts.plot {
            let plan = last_plan_in_map(&bag, &role_of)?;
            super::output::plot_path(&dir.join("path.svg"), &ticks, plan.as_deref())?;
        }
    }
    report.tick_records = ticks;
    let wall_s = wall.elapsed().as_secs_f64();
    report.timing = Timing {
        bag: bag_path.display().to_string(),
        storage: bag.storage_id().to_owned(),
        compression: bag.compression().map(str::to_owned),
        wall_s,
        speed_x_real_time: if wall_s > 0.0 { report.duration_s / wall_s } else { f64::INFINITY },
    };
    Ok(report)
}

/// Every plan of the bag's plan topic, as map-frame points, for the plot (read again: plans are few and small).
fn last_plan_in_map(bag: &Bag, role_of: &[Role]) -> Result<Option<Vec<[f64; 2]>>, ReplayError> {
    let Some(i) = role_of.iter().position(|r| *r == Role::Plan) else { return Ok(None) };
    let name = bag.topics()[i].name.clone();
    let mut first: Option<Vec<[f64; 2]>> = None;
    for (index, m) in bag.messages(&TopicSelection::topics([name.clone()]))?.enumerate() {
        let m = m?;
        let p = decode_as::<PathMsg>(&m.data, &name, index as u64, m.log_time_ns, "plan")?;
        // The first plan spans the whole route; later ones are its remainders.
        if first.is_none() && !p.poses.is_empty() {
            first = Some(p.poses.iter().map(|q| [q.pose.position.x, q.pose.position.y]).collect());
        }
    }
    Ok(first)
}

fn progress_bar(show: bool, total: u64) -> Option<indicatif::ProgressBar> {
    if !show {
        return None;
    }
    let b = indicatif::ProgressBar::new(total);
    if let Ok(style) = indicatif::ProgressStyle::with_template("replay {bar:40} {pos}/{len} messages ({per_sec})") {
        b.set_style(style);
    }
    Some(b)
}

/// Tick statistics (everything of [`Report`] that comes from the tick records).
fn summarise(ticks: &[TickRecord], control_rate_hz: f64, roles: TopicRoles) -> Report {
    let mut stopped = BTreeMap::new();
    let mut first_stop_message = BTreeMap::new();
    let mut driving = 0u64;
    let (mut sum, mut max) = (0.0f64, 0.0f64);
    let mut min_clearance: Option<(f32, f64)> = None;
    for t in ticks {
        match &t.stop {
            Some(r) => {
                *stopped.entry(r.label().to_owned()).or_insert(0) += 1;
                first_stop_message.entry(r.label().to_owned()).or_insert_with(|| r.to_string());
            }
            None => {
                driving += 1;
                let s = (t.velocity[0] as f64).hypot(t.velocity[1] as f64);
                sum += s;
                max = max.max(s);
                if let Some(c) = t.min_clearance {
                    if min_clearance.is_none_or(|(m, _)| c < m) {
                        min_clearance = Some((c, t.t));
                    }
                }
            }
        }
    }
    let n = ticks.len() as u64;
    Report {
        ticks: n,
        control_rate_hz,
        duration_s: 0.0,
        messages: 0,
        topics: BTreeMap::new(),
        roles: roles.clone(),
        driving_ticks: driving,
        escape_ticks: ticks.iter().filter(|t| t.escaping).count() as u64,
        guard_ticks: ticks.iter().filter(|t| t.guard_limited).count() as u64,
        stopped,
        first_stop_message,
        final_decision: ticks
            .last()
            .map_or("none".into(), |t| t.stop.as_ref().map_or("drive".into(), |r| r.label().to_owned())),
        speed: SpeedStats {
            mean: if n > 0 { sum / n as f64 } else { 0.0 },
            mean_driving: if driving > 0 { sum / driving as f64 } else { 0.0 },
            max,
        },
        min_clearance,
        plans_received: 0,
        plans_rejected: 0,
        plan_rejections: vec![],
        tf_errors: vec![],
        agreement: roles.cmd_vel.as_ref().and_then(|topic| agreement(ticks, topic)),
        bag_warnings: vec![],
        tick_records: vec![],
        timing: Timing::default(),
    }
}

/// Pearson correlation; `None` when either series has (near) zero variance.
fn correlation(a: &[f64], b: &[f64]) -> Option<f64> {
    let n = a.len() as f64;
    if a.len() < 2 {
        return None;
    }
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma) * (x - ma);
        sbb += (y - mb) * (y - mb);
    }
    if saa < 1e-12 || sbb < 1e-12 {
        return None;
    }
    Some(sab / (saa * sbb).sqrt())
}

fn agreement(ticks: &[TickRecord], topic: &str) -> Option<Agreement> {
    let pairs: Vec<([f64; 2], [f64; 2])> = ticks
        .iter()
        .filter_map(|t| t.recorded_cmd.map(|r| ([t.velocity[0] as f64, t.velocity[1] as f64], r)))
        .collect();
    if pairs.is_empty() {
        return None;
    }
    let n = pairs.len() as f64;
    let mut mae = [0.0; 2];
    let mut mae_norm = 0.0;
    let (mut cos_sum, mut cos_n) = (0.0, 0u64);
    for (p, r) in &pairs {
        mae[0] += (p[0] - r[0]).abs() / n;
        mae[1] += (p[1] - r[1]).abs() / n;
        mae_norm += (p[0] - r[0]).hypot(p[1] - r[1]) / n;
        let (np, nr) = (p[0].hypot(p[1]), r[0].hypot(r[1]));
        // Below 1 cm/s a direction means nothing (a stop against a stop agrees; it is in the MAE).
        if np > 0.01 && nr > 0.01 {
            cos_sum += (p[0] * r[0] + p[1] * r[1]) / (np * nr);
            cos_n += 1;
        }
    }
    let axis = |k: usize| -> (Vec<f64>, Vec<f64>) { pairs.iter().map(|(p, r)| (p[k], r[k])).unzip() };
    let (px, rx) = axis(0);
    let (py, ry) = axis(1);
    Some(Agreement {
        topic: topic.to_owned(),
        pairs: pairs.len() as u64,
        mae,
        mae_norm,
        cosine_similarity: (cos_n > 0).then(|| cos_sum / cos_n as f64),
        cosine_pairs: cos_n,
        correlation: [correlation(&px, &rx), correlation(&py, &ry)],
    })
}

impl Report {
    /// The human summary the CLI prints.
    pub fn summary(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let _ = writeln!(
            s,
            "replayed {} ({}{}, {:.1} s of bag time, {} messages)",
            self.timing.bag,
            self.timing.storage,
            self.timing.compression.as_ref().map(|c| format!(", {c}")).unwrap_or_default(),
            self.duration_s,
            self.messages
        );
        let r = &self.roles;
        let opt = |o: &Option<String>| o.clone().unwrap_or_else(|| "(none)".into());
        let goal = r.goal_pose.as_ref().map(|g| format!(", goal_pose {g}")).unwrap_or_default();
        let _ = writeln!(
            s,
            "  topics: scan {}, odom {}, plan {}{goal}, tf {}, tf_static {}, recorded cmd_vel {}",
            opt(&r.scan),
            opt(&r.odom),
            opt(&r.plan),
            opt(&r.tf),
            opt(&r.tf_static),
            opt(&r.cmd_vel)
        );
        let _ = writeln!(
            s,
            "  ticks: {} at {} Hz; driving {}; final: {}",
            self.ticks, self.control_rate_hz, self.driving_ticks, self.final_decision
        );
        if self.escape_ticks > 0 {
            let _ = writeln!(s, "    of which {} drove the stall escape's samples", self.escape_ticks);
        }
        if self.guard_ticks > 0 {
            let _ = writeln!(s, "    of which {} had their command cut by the collision guard", self.guard_ticks);
        }
        for (label, n) in &self.stopped {
            let _ =
                writeln!(s, "    stopped {n:>5} × {label}: {}", self.first_stop_message.get(label).map_or("", |m| m));
        }
        let _ = writeln!(
            s,
            "  speed: mean {:.3} m/s (driving {:.3}), max {:.3} m/s",
            self.speed.mean, self.speed.mean_driving, self.speed.max
        );
        match self.min_clearance {
            Some((c, t)) => {
                let _ = writeln!(s, "  min scan clearance while driving: {c:.3} m at t = {t:.1} s");
            }
            None => {
                let _ = writeln!(s, "  min scan clearance: n/a (never drove)");
            }
        }
        let _ = writeln!(s, "  plans: {} received, {} rejected", self.plans_received, self.plans_rejected);
        for e in self.plan_rejections.iter().chain(&self.tf_errors).chain(&self.bag_warnings) {
            let _ = writeln!(s, "    {e}");
        }
        if let Some(a) = &self.agreement {
            let f = |o: Option<f64>| o.map_or("n/a".into(), |v| format!("{v:.3}"));
            let _ = writeln!(
                s,
                "  vs recorded {} ({} ticks): MAE x {:.3}, y {:.3}, |Δv| {:.3} m/s; cosine {} ({} moving pairs); corr x {}, y {}",
                a.topic,
                a.pairs,
                a.mae[0],
                a.mae[1],
                a.mae_norm,
                f(a.cosine_similarity),
                a.cosine_pairs,
                f(a.correlation[0]),
                f(a.correlation[1])
            );
        }
        let _ = writeln!(
            s,
            "  replay speed: {:.0}× real time ({:.3} s wall)",
            self.timing.speed_x_real_time, self.timing.wall_s
        );
        s
    }
}
