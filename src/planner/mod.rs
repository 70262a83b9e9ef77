//! The planner core: sensors → observation → policy → velocity command, as one pure, synchronous object.
//!
//! Shaped like a Nav2 controller — [`Planner::set_plan`] is `setPlan`, [`Planner::step`] is
//! `computeVelocityCommands` — and shared verbatim by the ROS 2 node, the rosbag replay harness and the
//! sim-in-the-loop, so what a bag test or the demo shows is what the robot does. No DDS, files (beyond loading
//! the model), threads or clocks in here: callers pass each message with the time it arrived and ask for a
//! decision at a time of their choosing (wall clock, `/clock`, or bag time).
//!
//! Every input fault stops the robot with a [`StopReason`] instead of guessing: stale or missing sensors, no
//! plan, a TF gap, NaN anywhere, a model that does not fit the contract.

pub mod bench;
pub mod continuity;
pub mod escape;
pub mod footprint;
pub mod guard;
pub mod rollout;
pub mod shield;
pub mod tracker;

use crate::model::{ActScratch, ModelError, PolicyModel};
use continuity::Continuity;
use escape::{EscapeConfig, StallEscape};
use guard::{CollisionGuard, GuardConfig};
use msg_bridge::command::{next_velocity, SpeedLimit};
use msg_bridge::contract::{FrameStack, GoalProtocol, ObservationContract};
use msg_bridge::msgs::{LaserScan, Odometry, Path, SpeedLimit as SpeedLimitMsg, TFMessage, Time};
use msg_bridge::odom::velocity_in_base_tf;
use msg_bridge::path::{local_goal_from_path, LocalGoalConfig, PathError};
use msg_bridge::scan::{downsample_scan, downsample_scan_with_bearings, LaserMount, ScanConfig};
use msg_bridge::tf::TfBuffer;
use rollout::{DriveState, RolloutScratch};
use serde::{Deserialize, Serialize};
use shield::{MotionShield, ShieldConfig};
use std::fmt;
use tracker::{Tracker, TrackerConfig};

/// The planner's parameters (the node declares each as a ROS parameter of the same name).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlannerConfig {
    /// Distance walked along the global path from its closest point to pick the local goal, m.
    pub lookahead_distance: f64,
    /// Distance to the path's final pose under which the goal counts as reached, m.
    pub xy_goal_tolerance: f64,
    /// A scan older than this (by arrival time) stops the robot, s.
    pub scan_timeout: f64,
    /// An odometry message older than this stops the robot, s.
    pub odom_timeout: f64,
    /// Every dynamic TF link used (map→odom→base_link) must be at most this old, s.
    pub tf_timeout: f64,
    /// Speed limit, m/s (≤ the model's v_max, 0.5).
    pub max_speed: f32,
    /// The real robot's radius, m. Larger than the model's `agent_radius` (the disc it was trained as) only
    /// with `footprint_inflation`: the policy would otherwise steer a body wider than it knows.
    pub robot_radius: f32,
    /// Subtract `robot_radius − agent_radius` (the model's) from every range so a robot larger than the
    /// trained disc keeps the clearance the policy learned.
    pub footprint_inflation: bool,
    /// Robot body frame.
    pub base_frame: String,
    /// Odometry frame.
    pub odom_frame: String,
    /// Frame of the global plan, normally `map`.
    pub global_frame: String,
    /// Stall escape ([`escape`]): when the robot has stayed within `stall_radius` of one spot for
    /// `stall_time` while driving, drive the policy's own samples (mean + σ·z) for `escape_time`, then the
    /// mean again. Off: always the mean (the paper's deterministic policy).
    pub stall_escape: bool,
    /// Seconds within `stall_radius` that count as a stall.
    pub stall_time: f64,
    /// Metres the robot must stay within for a stall.
    pub stall_radius: f64,
    /// Seconds of sampled actions per escape.
    pub escape_time: f64,
    /// Seed of the escape's noise (same seed and inputs, same commands).
    pub escape_seed: u64,
    /// Collision guard ([`guard`]): cut the command to the nearest velocity that can still stop, at
    /// `guard_decel`, `guard_margin` short of every obstacle the scan shows. Off: the policy's command as is.
    pub collision_guard: bool,
    /// Clearance the guard keeps beyond `robot_radius`, m.
    pub guard_margin: f32,
    /// Deceleration the guard's braking distance assumes, m/s² (at most what the base can brake with).
    pub guard_decel: f32,
    /// Motion shield ([`shield`], fed by the LiDAR [`tracker`]): keep the policy's action only while a way
    /// out of every moving obstacle's straight-line path remains, else the nearest action that keeps one.
    /// Runs before the collision guard, which keeps the last word.
    pub motion_shield: bool,
    /// How far ahead the shield predicts the moving obstacles, s.
    pub shield_horizon: f32,
    /// Clearance the shield keeps from a moving obstacle beyond touching it, m.
    pub shield_margin: f32,
    /// The tracker's circle-fit tolerance, m (RMS of the returns about the fitted circle): the LiDAR's
    /// range noise. 0.001 suits the simulator's exact LiDAR; a real 2D LiDAR wants about 0.01.
    pub tracker_fit_tolerance: f32,
}

impl Default for PlannerConfig {
    fn default() -> Self {
        Self {
            lookahead_distance: 0.8,
            xy_goal_tolerance: 0.1,
            scan_timeout: 0.3,
            odom_timeout: 0.3,
            tf_timeout: 0.3,
            max_speed: 0.5,
            robot_radius: 0.05,
            footprint_inflation: false,
            base_frame: "base_link".into(),
            odom_frame: "odom".into(),
            global_frame: "map".into(),
            stall_escape: false,
            stall_time: EscapeConfig::default().stall_time,
            stall_radius: EscapeConfig::default().stall_radius,
            escape_time: EscapeConfig::default().escape_time,
            escape_seed: 0,
            collision_guard: true,
            guard_margin: GuardConfig::default().margin,
            guard_decel: GuardConfig::default().decel,
            motion_shield: true,
            shield_horizon: ShieldConfig::default().horizon_s,
            shield_margin: ShieldConfig::default().margin,
            tracker_fit_tolerance: TrackerConfig::default().fit_tolerance,
        }
    }
}

impl PlannerConfig {
    /// The stall-escape timing.
    pub fn escape_config(&self) -> EscapeConfig {
        EscapeConfig { stall_time: self.stall_time, stall_radius: self.stall_radius, escape_time: self.escape_time }
    }

    /// The collision guard's parameters.
    pub fn guard_config(&self) -> GuardConfig {
        GuardConfig { margin: self.guard_margin, decel: self.guard_decel }
    }

    /// The motion shield's parameters.
    pub fn shield_config(&self) -> ShieldConfig {
        ShieldConfig { horizon_s: self.shield_horizon, margin: self.shield_margin, ..ShieldConfig::default() }
    }

    /// The LiDAR tracker's parameters.
    pub fn tracker_config(&self) -> TrackerConfig {
        TrackerConfig { fit_tolerance: self.tracker_fit_tolerance, ..TrackerConfig::default() }
    }

    /// Check every parameter against `contract`; the message names the parameter and what to do.
    pub fn validate(&self, contract: &ObservationContract) -> Result<(), PlannerError> {
        let bad = |name: &'static str, why: String| Err(PlannerError::Param { name, why });
        if let Err((name, value, rule)) = self.escape_config().validate() {
            return bad(name, format!("{rule}, got {value}"));
        }
        if !(self.lookahead_distance.is_finite() && self.lookahead_distance > 0.0) {
            return bad("lookahead_distance", format!("must be > 0, got {}", self.lookahead_distance));
        }
        if self.lookahead_distance > contract.lidar_range as f64 {
            return bad(
                "lookahead_distance",
                format!(
                    "{} exceeds the model's LiDAR range {} m: the policy never saw goals it could not see past",
                    self.lookahead_distance, contract.lidar_range
                ),
            );
        }
        if !(self.xy_goal_tolerance.is_finite() && self.xy_goal_tolerance > 0.0) {
            return bad("xy_goal_tolerance", format!("must be > 0, got {}", self.xy_goal_tolerance));
        }
        for (name, v) in
            [("scan_timeout", self.scan_timeout), ("odom_timeout", self.odom_timeout), ("tf_timeout", self.tf_timeout)]
        {
            if !(v.is_finite() && v > 0.0) {
                return bad(name, format!("must be > 0 s, got {v}"));
            }
        }
        if !(self.max_speed.is_finite() && self.max_speed > 0.0 && self.max_speed <= contract.v_max) {
            return bad(
                "max_speed",
                format!("must be in (0, {}] m/s (the model's v_max), got {}", contract.v_max, self.max_speed),
            );
        }
        if !(self.robot_radius.is_finite() && self.robot_radius > 0.0) {
            return bad("robot_radius", format!("must be > 0 m, got {}", self.robot_radius));
        }
        if let Some(why) = footprint::refusal(self, contract) {
            return bad("robot_radius", why);
        }
        if let Err((name, value, rule)) = self.guard_config().validate() {
            return bad(name, format!("{rule}, got {value}"));
        }
        if self.guard_margin >= contract.lidar_range {
            return bad(
                "guard_margin",
                format!(
                    "{} m is beyond the model's LiDAR range {} m: every obstacle in sight would stop the robot",
                    self.guard_margin, contract.lidar_range
                ),
            );
        }
        if let Err((name, rule)) = self.shield_config().validate() {
            return bad(name, rule.into());
        }
        if let Err((name, rule)) = self.tracker_config().validate() {
            return bad(name, rule.into());
        }
        for (name, v) in
            [("base_frame", &self.base_frame), ("odom_frame", &self.odom_frame), ("global_frame", &self.global_frame)]
        {
            if v.trim().is_empty() {
                return bad(name, "must not be empty".into());
            }
        }
        Ok(())
    }
}

/// Why a planner could not be built or a plan not accepted.
#[derive(Debug, thiserror::Error)]
pub enum PlannerError {
    /// A parameter is out of range.
    #[error("parameter '{name}' is invalid: {why}")]
    Param {
        /// Parameter name.
        name: &'static str,
        /// What is wrong.
        why: String,
    },
    /// The model file could not be used.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The plan cannot be followed.
    #[error("plan rejected: {0}")]
    Plan(#[from] PathError),
}

/// Why the planner commands zero velocity.
#[derive(Debug, Clone, PartialEq)]
pub enum StopReason {
    /// No global plan has been set.
    NoPlan,
    /// The robot is within `xy_goal_tolerance` of the plan's end.
    GoalReached,
    /// No scan yet, or the last one arrived too long ago (age in s; infinite when none ever came).
    StaleScan(f64),
    /// No odometry yet, or too old (age in s).
    StaleOdom(f64),
    /// A transform needed for the path, the laser or the odometry is missing or stale.
    Tf(String),
    /// The plan cannot be followed (empty, degenerate, non-finite).
    InvalidPlan(String),
    /// A sensor message or the policy output is unusable (NaN, blind laser, bad scan geometry).
    InvalidInput(String),
}

impl StopReason {
    /// A short machine-readable label (CSV columns, logs).
    pub fn label(&self) -> &'static str {
        match self {
            StopReason::NoPlan => "no_plan",
            StopReason::GoalReached => "goal_reached",
            StopReason::StaleScan(_) => "stale_scan",
            StopReason::StaleOdom(_) => "stale_odom",
            StopReason::Tf(_) => "tf_error",
            StopReason::InvalidPlan(_) => "invalid_plan",
            StopReason::InvalidInput(_) => "invalid_input",
        }
    }

    /// Whether the robot stopped because something is wrong (an input, a transform, the plan), not because
    /// it has nothing to do: what `/diagnostics` reports as an error.
    pub fn is_fault(&self) -> bool {
        match self {
            StopReason::NoPlan | StopReason::GoalReached => false,
            StopReason::StaleScan(_)
            | StopReason::StaleOdom(_)
            | StopReason::Tf(_)
            | StopReason::InvalidPlan(_)
            | StopReason::InvalidInput(_) => true,
        }
    }
}

impl fmt::Display for StopReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StopReason::NoPlan => write!(f, "no global plan: waiting for a path on `plan` or a follow_path goal"),
            StopReason::GoalReached => write!(f, "goal reached"),
            StopReason::StaleScan(a) if a.is_infinite() => write!(f, "no scan received yet: check the `scan` topic"),
            StopReason::StaleScan(a) => write!(f, "last scan is {a:.2} s old: is the LiDAR driver running?"),
            StopReason::StaleOdom(a) if a.is_infinite() => write!(f, "no odometry received yet: check `odom`"),
            StopReason::StaleOdom(a) => write!(f, "last odometry is {a:.2} s old"),
            StopReason::Tf(e) => write!(f, "TF: {e}"),
            StopReason::InvalidPlan(e) => write!(f, "invalid plan: {e}"),
            StopReason::InvalidInput(e) => write!(f, "invalid input: {e}"),
        }
    }
}

/// A velocity command and what it was computed from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command {
    /// Planar velocity in the base frame, m/s (norm ≤ max_speed and any Nav2 speed limit).
    pub velocity: [f32; 2],
    /// The policy's action (body-frame acceleration, m/s²).
    pub action: [f32; 2],
    /// The local goal in the base frame (the observation's goal).
    pub local_goal: [f64; 2],
    /// Remaining path length to the goal, m (FollowPath feedback).
    pub distance_to_goal: f64,
    /// Commanded speed, m/s.
    pub speed: f32,
    /// Smallest range in the downsampled scan, m.
    pub min_clearance: f32,
    /// The action is a sample of the policy (a stall escape is in progress), not its mean.
    pub escaping: bool,
    /// The collision guard cut the velocity the policy's action gave (`velocity` is the guarded one;
    /// `action` stays the policy's).
    pub guard_limited: bool,
    /// The motion shield replaced the policy's action (`velocity` follows the shield's; `action` stays the
    /// policy's).
    pub shielded: bool,
    /// Moving obstacles the tracker reports this tick.
    pub moving_obstacles: usize,
}

/// The outcome of one control tick.
#[derive(Debug, Clone, PartialEq)]
pub enum Decision {
    /// Drive with this command.
    Drive(Command),
    /// Command zero velocity, for this reason.
    Stop(StopReason),
}

impl Decision {
    /// The velocity to publish: the command's, or zero on a stop.
    pub fn velocity(&self) -> [f32; 2] {
        match self {
            Decision::Drive(c) => c.velocity,
            Decision::Stop(_) => [0.0, 0.0],
        }
    }
}

/// The DFPS-Nav local planner.
#[derive(Debug)]
pub struct Planner {
    model: PolicyModel,
    act_scratch: ActScratch,
    cfg: PlannerConfig,
    scan_cfg: ScanConfig,
    goal_cfg: LocalGoalConfig,
    tf: TfBuffer,
    scan: Option<(LaserScan, Time)>,
    odom: Option<(Odometry, Time)>,
    plan: Option<Path>,
    speed_limit: SpeedLimit,
    v_cmd: Option<[f32; 2]>,
    ranges: Vec<f32>,
    /// The exact bearing of the reading each bin of `ranges` kept (filled only with the motion shield on).
    bearings: Vec<f32>,
    /// The observation's LiDAR block, newest first: this tick's `ranges`, then those of the ticks before, for
    /// a model that stacks `scan_history` frames. One tick is one control period, the spacing the
    /// simulator's frames have; a LiDAR slower than the control loop repeats a frame (`launch_docs/README.md`,
    /// "Models that stack scans"). Cleared after a stop, so driving again starts from frames that all repeat
    /// the first scan, as an episode does in the simulator.
    frames: FrameStack,
    obs: Vec<f32>,
    path_scratch: Vec<[f64; 2]>,
    tf_errors: Vec<String>,
    escape: Option<StallEscape>,
    guard: Option<CollisionGuard>,
    /// The motion shield and the tracker that feeds it; `None` with `motion_shield: false`.
    shield: Option<(MotionShield, Tracker)>,
    /// Time (its stamp, else its arrival) of the scan the tracker last took: a LiDAR slower than the loop
    /// repeats a scan, and the tracker must take each only once.
    tracked_scan: Option<Time>,
    /// What the last step read, when it drove (for [`Planner::rollout`] and the views); `None` after a
    /// stop or a cleared plan.
    drive: Option<DriveState>,
    rollout: RolloutScratch,
    /// Plans accepted so far ([`Planner::plan_seq`]).
    plan_seq: u64,
    /// Odometry jumps and ROS time running backwards ([`continuity`]).
    continuity: Continuity,
}

impl Planner {
    /// A planner running `model` with `cfg` (validated against the model's contract).
    pub fn new(model: PolicyModel, cfg: PlannerConfig) -> Result<Self, PlannerError> {
        let contract = model.contract;
        cfg.validate(&contract)?;
        if model.actor.inputs() != contract.obs_dim() {
            return Err(ModelError::ObsLen { got: model.actor.inputs(), expected: contract.obs_dim() }.into());
        }
        let scan_cfg = ScanConfig {
            footprint_inflation: footprint::inflation(&cfg, &contract),
            ..ScanConfig::from_contract(&contract)
        };
        let goal_cfg =
            LocalGoalConfig { lookahead_distance: cfg.lookahead_distance, xy_goal_tolerance: cfg.xy_goal_tolerance };
        // The ranges are measured against what footprint inflation leaves of the robot's radius.
        let guard = cfg.collision_guard.then(|| {
            CollisionGuard::new(cfg.guard_config(), &contract, cfg.robot_radius - scan_cfg.footprint_inflation)
        });
        Ok(Self {
            rollout: RolloutScratch::new(model.scratch(), contract.obs_dim(), contract.scan_len(), guard.clone()),
            drive: None,
            plan_seq: 0,
            continuity: Continuity::default(),
            act_scratch: model.scratch(),
            ranges: vec![0.0; contract.n_beams],
            bearings: vec![0.0; contract.n_beams],
            frames: FrameStack::new(&contract),
            obs: vec![0.0; contract.obs_dim()],
            model,
            scan_cfg,
            goal_cfg,
            tf: TfBuffer::new(),
            scan: None,
            odom: None,
            plan: None,
            speed_limit: SpeedLimit::None,
            v_cmd: None,
            path_scratch: Vec::new(),
            tf_errors: Vec::new(),
            escape: cfg.stall_escape.then(|| StallEscape::new(cfg.escape_config(), cfg.escape_seed)),
            guard,
            shield: cfg.motion_shield.then(|| {
                let radius = cfg.robot_radius - scan_cfg.footprint_inflation;
                (
                    MotionShield::new(cfg.shield_config(), &contract, radius),
                    Tracker::new(cfg.tracker_config(), &contract),
                )
            }),
            tracked_scan: None,
            cfg,
        })
    }

    /// A warning when the model was not trained on what this planner shows it: the planner always feeds the
    /// carrot `lookahead_distance` along the path (the plan goal protocol), so a model trained on direct goals,
    /// or on a carrot at another distance, drives worse than its model card says. Nothing is refused.
    pub fn goal_protocol_warning(&self) -> Option<String> {
        self.model.goal_protocol_warning(GoalProtocol::Plan, self.cfg.lookahead_distance as f32)
    }

    /// Load the model file at `path` and build a planner.
    pub fn load(path: &std::path::Path, cfg: PlannerConfig) -> Result<Self, PlannerError> {
        Self::new(PolicyModel::load(path)?, cfg)
    }

    /// The model's observation contract.
    pub fn contract(&self) -> &ObservationContract {
        &self.model.contract
    }

    /// The parameters.
    pub fn config(&self) -> &PlannerConfig {
        &self.cfg
    }

    /// Metres taken off every measured range for a robot wider than the model's disc
    /// (`footprint_inflation`: `robot_radius − agent_radius`); 0 without it.
    pub fn footprint_inflation(&self) -> f32 {
        self.scan_cfg.footprint_inflation
    }

    /// The TF buffer (for callers that need other lookups, e.g. the robot pose for logging).
    pub fn tf(&self) -> &TfBuffer {
        &self.tf
    }

    /// Nav2 `setPlan`: follow `path` from now on. An empty or degenerate path is rejected and the previous plan
    /// is dropped (the robot stops rather than following a stale plan).
    pub fn set_plan(&mut self, path: Path) -> Result<(), PlannerError> {
        self.plan = None;
        if path.poses.is_empty() {
            return Err(PathError::Empty.into());
        }
        if path.poses.iter().any(|p| !(p.pose.position.x.is_finite() && p.pose.position.y.is_finite())) {
            return Err(PlannerError::Plan(PathError::NonFinite(0)));
        }
        let first = path.poses[0].pose.position;
        if path.poses.iter().all(|p| {
            let q = p.pose.position;
            (q.x - first.x).abs() < 1e-9 && (q.y - first.y).abs() < 1e-9
        }) && path.poses.len() > 1
        {
            return Err(PathError::Degenerate(path.poses.len()).into());
        }
        self.plan = Some(path);
        self.plan_seq += 1;
        // A new plan may come with the robot placed anew (relocalised, a new episode in simulation).
        self.continuity.reset_odom();
        Ok(())
    }

    /// The plan being followed (what [`set_plan`](Self::set_plan) accepted last), if any.
    pub fn plan(&self) -> Option<&Path> {
        self.plan.as_ref()
    }

    /// How many plans [`set_plan`](Self::set_plan) has accepted: it changes exactly when a new one is
    /// followed (the node republishes it as `received_global_plan` then).
    pub fn plan_seq(&self) -> u64 {
        self.plan_seq
    }

    /// Forget the plan (the robot stops with [`StopReason::NoPlan`]). The next plan's first command
    /// integrates from the measured velocity, not from the last command before the stop: after a cancel or a
    /// finished goal the robot has been told to stop, and a new goal must not start at the old speed.
    pub fn clear_plan(&mut self) {
        self.plan = None;
        self.drive = None;
        self.v_cmd = None;
        self.frames.clear();
        if let Some(e) = &mut self.escape {
            e.reset();
        }
    }

    /// Stall escapes started so far (0 with `stall_escape` off).
    pub fn escapes(&self) -> u64 {
        self.escape.as_ref().map_or(0, StallEscape::escapes)
    }

    /// Whether a plan is set.
    pub fn has_plan(&self) -> bool {
        self.plan.is_some()
    }

    /// A scan arrived at `now`.
    pub fn on_scan(&mut self, scan: &LaserScan, now: Time) {
        match &mut self.scan {
            Some((s, t)) => {
                s.clone_from(scan);
                *t = now;
            }
            None => self.scan = Some((scan.clone(), now)),
        }
    }

    /// An odometry message arrived at `now`.
    pub fn on_odom(&mut self, odom: &Odometry, now: Time) {
        self.continuity.on_odom(odom, now, self.model.contract.v_max as f64);
        self.odom = Some((odom.clone(), now));
    }

    /// A `/tf` (`is_static = false`) or `/tf_static` message arrived. Malformed transforms are skipped and
    /// remembered (see [`Planner::take_tf_errors`]); the rest of the message is kept.
    pub fn on_tf(&mut self, tf: &TFMessage, is_static: bool) {
        for t in &tf.transforms {
            if let Err(e) = self.tf.set_transform(t, is_static) {
                if self.tf_errors.len() < 16 {
                    self.tf_errors.push(e.to_string());
                }
            }
        }
    }

    /// Transform errors seen since the last call (for throttled logging by the caller).
    pub fn take_tf_errors(&mut self) -> Vec<String> {
        std::mem::take(&mut self.tf_errors)
    }

    /// A Nav2 `speed_limit` message. An invalid one is ignored (the previous limit stays) and reported.
    pub fn on_speed_limit(&mut self, lim: &SpeedLimitMsg) -> Result<(), String> {
        let l = SpeedLimit::from_msg(lim).map_err(|e| e.to_string())?;
        self.speed_limit = l;
        Ok(())
    }

    /// Nav2 `computeVelocityCommands`: decide the command for time `now` from the freshest inputs.
    pub fn step(&mut self, now: Time) -> Decision {
        if self.continuity.time_went_back(now) {
            self.forget_after(now);
        }
        self.drive = None;
        let d = self.decide(now);
        match &d {
            Decision::Drive(c) => self.v_cmd = Some(c.velocity),
            // After any stop the next command integrates from the measured velocity again, and standing
            // still on purpose is not a stall.
            Decision::Stop(_) => {
                self.v_cmd = None;
                self.frames.clear();
                if let Some(e) = &mut self.escape {
                    e.reset();
                }
            }
        }
        d
    }

    /// ROS time jumped back to `now`: drop what arrived or is stamped after it (it would look fresh, or
    /// outrank every new transform), as tf2 clears its buffer on a backward jump.
    fn forget_after(&mut self, now: Time) {
        self.tf.forget_after(now);
        if self.scan.as_ref().is_some_and(|(_, t)| *t > now) {
            self.scan = None;
        }
        if self.odom.as_ref().is_some_and(|(_, t)| *t > now) {
            self.odom = None;
        }
        self.continuity.reset_odom();
        self.reset_tracker();
    }

    /// Forget every track: after time ran back or the odometry jumped, the tracks' centres are in a frame
    /// or at times that no longer hold.
    fn reset_tracker(&mut self) {
        if let Some((_, t)) = &mut self.shield {
            t.reset();
        }
        self.tracked_scan = None;
    }

    fn decide(&mut self, now: Time) -> Decision {
        let Some(plan) = &self.plan else { return Decision::Stop(StopReason::NoPlan) };
        let scan_age = self.scan.as_ref().map_or(f64::INFINITY, |(_, t)| now.seconds_since(*t));
        if scan_age > self.cfg.scan_timeout {
            return Decision::Stop(StopReason::StaleScan(scan_age));
        }
        let odom_age = self.odom.as_ref().map_or(f64::INFINITY, |(_, t)| now.seconds_since(*t));
        if odom_age > self.cfg.odom_timeout {
            return Decision::Stop(StopReason::StaleOdom(odom_age));
        }
        if let Some(d) = self.continuity.odom_jump() {
            self.reset_tracker();
            return Decision::Stop(StopReason::InvalidInput(format!(
                "odometry jumped {d:.2} m between two messages, faster than the robot can move; waiting for \
                 consistent odometry"
            )));
        }
        let (scan, _) = self.scan.as_ref().expect("checked above");
        let (odom, _) = self.odom.as_ref().expect("checked above");
        let base = self.cfg.base_frame.as_str();

        let goal = match local_goal_from_path(
            plan,
            &self.tf,
            base,
            now,
            self.cfg.tf_timeout,
            &self.goal_cfg,
            &mut self.path_scratch,
        ) {
            Ok(g) => g,
            Err(PathError::Tf(e)) => return Decision::Stop(StopReason::Tf(format!("plan frame: {e}"))),
            Err(e) => return Decision::Stop(StopReason::InvalidPlan(e.to_string())),
        };
        if goal.goal_reached {
            return Decision::Stop(StopReason::GoalReached);
        }

        let mount = match LaserMount::lookup(&self.tf, base, scan, now, self.cfg.tf_timeout) {
            Ok(m) => m,
            Err(e) => return Decision::Stop(StopReason::Tf(format!("laser frame: {e}"))),
        };
        // With the shield on, also the exact bearing of each bin's reading, for the tracker's circle fits.
        let binned = match self.shield.is_some() {
            true => downsample_scan_with_bearings(scan, &mount, &self.scan_cfg, &mut self.ranges, &mut self.bearings),
            false => downsample_scan(scan, &mount, &self.scan_cfg, &mut self.ranges),
        };
        let used = match binned {
            Ok(u) => u,
            Err(e) => return Decision::Stop(StopReason::InvalidInput(e.to_string())),
        };
        // +inf readings mean "nothing within range" and are not counted as used; a scan with neither hits nor
        // +inf readings is blind (all NaN or all below range_min).
        // NaN among nothing but +inf is no open space either: a laser that returns errors and no hit at all
        // (the soak's NaN/inf burst drove on an all-clear observation before this).
        if used == 0 && (!scan.ranges.contains(&f32::INFINITY) || scan.ranges.iter().any(|r| r.is_nan())) {
            return Decision::Stop(StopReason::InvalidInput(
                "the LiDAR is blind: no valid reading in the last scan (all NaN or below range_min, or NaN among \
                 +inf)"
                    .into(),
            ));
        }
        let vel = match velocity_in_base_tf(odom, base, &self.tf, now, self.cfg.tf_timeout) {
            Ok(v) => [v[0] as f32, v[1] as f32],
            Err(e) => return Decision::Stop(StopReason::InvalidInput(format!("odometry: {e}"))),
        };
        let goal_rel = [goal.goal[0] as f32, goal.goal[1] as f32];
        if !goal_rel.iter().all(|g| g.is_finite()) {
            return Decision::Stop(StopReason::InvalidPlan("local goal is not finite".into()));
        }
        let contract = self.model.contract;
        self.frames.push(&self.ranges);
        contract.write_observation(goal_rel, vel, self.frames.frames(), &mut self.obs);
        let here = odom.pose.pose.position;
        let noise = match &mut self.escape {
            Some(e) if here.x.is_finite() && here.y.is_finite() => e.noise(now.as_secs_f64(), [here.x, here.y]),
            _ => None,
        };
        let act = match noise {
            Some(z) => self.model.act_sampled(&self.obs, &mut self.act_scratch, z),
            None => self.model.act(&self.obs, &mut self.act_scratch),
        };
        let action = match act {
            Ok(a) => a,
            Err(e) => return Decision::Stop(StopReason::InvalidInput(format!("policy: {e}"))),
        };
        let limit = SpeedLimit::Absolute(self.speed_limit.effective(contract.v_max).min(self.cfg.max_speed));
        let v_prev = self.v_cmd.unwrap_or(vel);
        // The shield sees the moving obstacles in the odometry frame, so the robot's own motion drops out.
        let (action, shielded, moving_obstacles) = match &mut self.shield {
            Some((shield, tracker)) => {
                // The scan's own acquisition stamp, when it has one: the time its points were seen, the same
                // whenever it is delivered (over DDS or in process); else when it arrived.
                let (msg, arrived) = self.scan.as_ref().expect("checked above");
                let scan_at = if msg.header.stamp == Time::default() { *arrived } else { msg.header.stamp };
                if self.tracked_scan != Some(scan_at) {
                    let yaw = odom.pose.pose.orientation.yaw();
                    tracker.update(scan_at.as_secs_f64(), (here.x, here.y, yaw), &self.ranges, Some(&self.bearings));
                    self.tracked_scan = Some(scan_at);
                }
                let (a, changed) = shield.shield(v_prev, action, tracker.static_points(), tracker.moving());
                (a, changed, tracker.moving().len())
            }
            None => (action, false, 0),
        };
        let velocity = match next_velocity(&contract, v_prev, action, limit) {
            Ok(v) => v,
            Err(e) => return Decision::Stop(StopReason::InvalidInput(e.to_string())),
        };
        // After the speed limit: the guard's projection never lengthens a command (0 is feasible), so both
        // bounds hold. `step` then keeps the guarded velocity as `v_cmd`, what the robot was told.
        let (velocity, guard_limited) = match &mut self.guard {
            Some(g) => {
                let out = g.guard_bins(velocity, &self.ranges);
                (out.velocity, out.limited)
            }
            None => (velocity, false),
        };
        // The rollout starts from this decision when it is the policy's mean (not a stall escape's sample).
        let first = noise.is_none().then_some(velocity);
        self.drive = Some(DriveState { now, vel, v_prev, limit: limit.effective(contract.v_max), first });
        let speed = (velocity[0] * velocity[0] + velocity[1] * velocity[1]).sqrt();
        let min_clearance = self.ranges.iter().copied().fold(f32::INFINITY, f32::min);
        Decision::Drive(Command {
            velocity,
            action,
            local_goal: goal.goal,
            distance_to_goal: goal.remaining_length,
            speed,
            min_clearance,
            escaping: noise.is_some(),
            guard_limited,
            shielded,
            moving_obstacles,
        })
    }

    /// The last observation fed to the policy (for logging and replay reports).
    pub fn last_observation(&self) -> &[f32] {
        &self.obs
    }
}
