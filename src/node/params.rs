//! The node's ROS parameters: names, types, defaults, documentation and validation.
//!
//! Every parameter is declared on the ROS node (so `ros2 param list/get/describe` work through the standard
//! parameter services) and read once at start-up. Invalid values stop the node before it opens any DDS
//! entity, with a message naming the parameter, the bad value and where it came from — a robot that starts
//! with `max_speed: 5.0` from a typo must not move.
//!
//! Changing a parameter at run time through `ros2 param set` is refused with a reason ("restart the
//! node"): the planner is built from these values once, and silently accepting a value that has no effect
//! would be worse than refusing it.

use super::args::{ParamSource, ParamValue};
use std::collections::BTreeMap;
use std::path::PathBuf;

/// Hard speed limit of the policy (paper: v_max = 0.5 m/s); `max_speed` may only lower it.
pub const POLICY_MAX_SPEED: f64 = 0.5;

/// Name of the model file the node loads by default, installed under `share/dfps_nav/models/`: the deployment
/// model, trained on the carrot the node shows it (`goal_protocol = plan`). `dfps_nav.safetensors`, trained on
/// the paper's direct goals for its tables, is installed beside it.
pub const SHIPPED_MODEL_FILE: &str = "dfps_nav_plan.safetensors";

/// Typed values of all parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeParams {
    /// Policy model (safetensors). Empty: the model shipped with the package.
    pub model_path: String,
    /// Control loop rate, Hz.
    pub control_frequency: f64,
    /// Speed limit, m/s, `0 < max_speed ≤ 0.5`.
    pub max_speed: f64,
    /// Per-axis acceleration limit, m/s².
    pub max_accel: f64,
    /// Distance along the plan to the local goal, m.
    pub lookahead_distance: f64,
    /// Goal reached within this distance, m.
    pub xy_goal_tolerance: f64,
    /// A scan older than this stops the robot, s.
    pub scan_timeout: f64,
    /// Odometry older than this stops the robot, s.
    pub odom_timeout: f64,
    /// Robot radius, m. Above the model's `agent_radius` (the disc it was trained as; 0.05 m for the shipped
    /// models) the node refuses to start unless `footprint_inflation` is on.
    pub robot_radius: f64,
    /// Shrink every range by `robot_radius − agent_radius` (the model's), so a robot larger than the disc the
    /// model was trained as keeps the clearance the policy learned.
    pub footprint_inflation: bool,
    /// Every dynamic TF link used (map→odom→base_link) must be at most this old, s.
    pub tf_timeout: f64,
    /// Robot body frame.
    pub base_frame: String,
    /// Odometry frame.
    pub odom_frame: String,
    /// Frame of the global plan.
    pub global_frame: String,
    /// Follow `/clock` instead of the wall clock.
    pub use_sim_time: bool,
    /// Publish `geometry_msgs/TwistStamped` instead of `Twist` on `cmd_vel`.
    pub enable_stamped_cmd_vel: bool,
    /// A `follow_path` goal that sees no valid control for this long is aborted, s.
    pub failure_tolerance: f64,
    /// A `follow_path` goal not reached within this time is aborted (0: no limit), s. A path on `plan` or
    /// `goal_pose` is given up (the robot stops) after as long.
    pub goal_timeout: f64,
    /// A `follow_path` goal whose remaining distance has not shrunk by `progress_distance` for this long is
    /// aborted with FAILED_TO_MAKE_PROGRESS (0: off), s. The job of Nav2's progress checker, which this node
    /// replaces along with the controller server. A path on `plan` or `goal_pose` is given up likewise.
    pub progress_timeout: f64,
    /// Progress that resets the `progress_timeout` clock: this much less distance to the goal, m.
    pub progress_distance: f64,
    /// FollowPath action layout: `jazzy` (also Iron, Kilted) or `humble`; defaults to the build's distribution
    /// ([`super::BUILD_DISTRO`]).
    pub nav2_distro: String,
    /// Stall escape (`planner::escape`): after `stall_time` within `stall_radius`, drive the policy's own
    /// samples for `escape_time`. Off by default: the robot then always runs the policy's mean.
    pub stall_escape: bool,
    /// Seconds within `stall_radius` that count as a stall.
    pub stall_time: f64,
    /// Metres the robot must stay within for a stall.
    pub stall_radius: f64,
    /// Seconds of sampled actions per escape.
    pub escape_time: f64,
    /// Seed of the escape's noise (≥ 0).
    pub escape_seed: u64,
    /// Drive straight toward each `geometry_msgs/PoseStamped` on `goal_pose` (RViz's "2D Goal Pose") while no
    /// `follow_path` goal is active. Off by default: under Nav2, bt_navigator takes `goal_pose` and plans.
    pub accept_goal_pose: bool,
    /// Seconds between `/diagnostics` reports (a change of state is reported at once); 0 turns them off.
    pub diagnostic_period: f64,
    /// Collision guard (`planner::guard`): cut each command to the nearest velocity that can still stop,
    /// at `guard_decel`, `guard_margin` short of every obstacle the scan shows.
    pub collision_guard: bool,
    /// Clearance the guard keeps beyond `robot_radius`, m.
    pub guard_margin: f64,
    /// Deceleration the guard's braking distance assumes, m/s².
    pub guard_decel: f64,
    /// Motion shield (`planner::shield`, fed by the LiDAR tracker `planner::tracker`): keep the policy's
    /// action only while a way out of every moving obstacle's predicted path remains.
    pub motion_shield: bool,
    /// How far ahead the shield predicts moving obstacles, s.
    pub shield_horizon: f64,
    /// Clearance the shield keeps from a moving obstacle, m.
    pub shield_margin: f64,
    /// The tracker's circle-fit tolerance (the LiDAR's range noise, RMS), m.
    pub tracker_fit_tolerance: f64,
    /// Control periods the policy is rolled out ahead for `local_plan` (`planner::rollout`), 0..=100; 0
    /// publishes no `local_plan`.
    pub local_plan_steps: u32,
}

/// Default of `local_plan_steps`: one second ahead at 10 Hz.
pub const DEFAULT_LOCAL_PLAN_STEPS: u32 = 10;

impl Default for NodeParams {
    /// The planner core's defaults, except `scan_timeout` and `tf_timeout`: 0.2 s (planner: 0.3 s) so that,
    /// with a 10 Hz loop, the robot is commanded to stop within 0.3 s of the last scan or transform. (The soak,
    /// docs/soak.md, measured TF gaps and stale TF stopping it 0.21–0.30 s after their onset at 0.3 s.)
    fn default() -> Self {
        let pc = crate::planner::PlannerConfig::default();
        Self {
            model_path: String::new(),
            control_frequency: 10.0,
            max_speed: f32_decimal(pc.max_speed),
            max_accel: 1.0,
            lookahead_distance: pc.lookahead_distance,
            xy_goal_tolerance: pc.xy_goal_tolerance,
            scan_timeout: 0.2,
            odom_timeout: pc.odom_timeout,
            robot_radius: f32_decimal(pc.robot_radius),
            footprint_inflation: pc.footprint_inflation,
            tf_timeout: 0.2,
            base_frame: pc.base_frame,
            odom_frame: pc.odom_frame,
            global_frame: pc.global_frame,
            use_sim_time: false,
            enable_stamped_cmd_vel: false,
            failure_tolerance: 0.5,
            goal_timeout: 0.0,
            progress_timeout: 0.0,
            progress_distance: 0.25,
            nav2_distro: super::BUILD_DISTRO.into(),
            stall_escape: pc.stall_escape,
            stall_time: pc.stall_time,
            stall_radius: pc.stall_radius,
            escape_time: pc.escape_time,
            escape_seed: pc.escape_seed,
            accept_goal_pose: false,
            diagnostic_period: 1.0,
            collision_guard: pc.collision_guard,
            guard_margin: f32_decimal(pc.guard_margin),
            guard_decel: f32_decimal(pc.guard_decel),
            motion_shield: pc.motion_shield,
            shield_horizon: f32_decimal(pc.shield_horizon),
            shield_margin: f32_decimal(pc.shield_margin),
            tracker_fit_tolerance: f32_decimal(pc.tracker_fit_tolerance),
            local_plan_steps: DEFAULT_LOCAL_PLAN_STEPS,
        }
    }
}

/// The `f64` with the same shortest decimal form as `x` (`0.05f32` → `0.05`, not `0.0500000007…`), so a
/// default printed in a params file reads back as the same value.
fn f32_decimal(x: f32) -> f64 {
    x.to_string().parse().unwrap_or(x as f64)
}

/// One parameter's declaration: name, documentation, default (as a [`ParamValue`]).
#[derive(Debug, Clone)]
pub struct ParamSpec {
    /// ROS parameter name.
    pub name: &'static str,
    /// What it does and its unit.
    pub doc: &'static str,
    /// Default value (its variant is the parameter's type).
    pub default: ParamValue,
}

/// Why the parameters cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ParamError {
    /// Wrong type.
    #[error("parameter `{name}` must be a {expected}, but {source_} gives {value} ({got}); fix it there")]
    WrongType {
        /// Parameter.
        name: String,
        /// Expected type.
        expected: &'static str,
        /// Given type.
        got: &'static str,
        /// Given value.
        value: String,
        /// Where it came from.
        source_: ParamSource,
    },
    /// Out of range or otherwise unusable.
    #[error("parameter `{name}` = {value} (from {source_}) is invalid: {reason}")]
    Invalid {
        /// Parameter.
        name: String,
        /// Given value.
        value: String,
        /// What is wrong and what is allowed.
        reason: String,
        /// Where it came from.
        source_: ParamSource,
    },
}

impl NodeParams {
    /// Declarations of every parameter, in the order `ros2 param list` shows them.
    pub fn specs() -> Vec<ParamSpec> {
        let d = NodeParams::default();
        let f = ParamValue::Double;
        let s = |v: &str| ParamValue::Str(v.to_string());
        vec![
            ParamSpec {
                name: "model_path",
                doc: "policy model (.safetensors); empty = the model installed with the package",
                default: s(&d.model_path),
            },
            ParamSpec {
                name: "control_frequency",
                doc: "control loop rate in Hz (the policy was trained at 10 Hz)",
                default: f(d.control_frequency),
            },
            ParamSpec {
                name: "max_speed",
                doc: "speed limit in m/s, 0 < max_speed <= 0.5 (the policy's v_max)",
                default: f(d.max_speed),
            },
            ParamSpec {
                name: "max_accel",
                doc: "per-axis acceleration limit in m/s^2 (<= the model's a_max)",
                default: f(d.max_accel),
            },
            ParamSpec {
                name: "lookahead_distance",
                doc: "distance along the plan to the local goal, m",
                default: f(d.lookahead_distance),
            },
            ParamSpec {
                name: "xy_goal_tolerance",
                doc: "goal reached within this distance, m",
                default: f(d.xy_goal_tolerance),
            },
            ParamSpec {
                name: "scan_timeout",
                doc: "a LaserScan older than this stops the robot, s",
                default: f(d.scan_timeout),
            },
            ParamSpec {
                name: "odom_timeout",
                doc: "odometry older than this stops the robot, s",
                default: f(d.odom_timeout),
            },
            ParamSpec {
                name: "robot_radius",
                doc: "robot radius, m; above the model's agent_radius only with footprint_inflation",
                default: f(d.robot_radius),
            },
            ParamSpec {
                name: "footprint_inflation",
                doc: "shrink ranges by robot_radius - the model's agent_radius (the disc it was trained as)",
                default: ParamValue::Bool(d.footprint_inflation),
            },
            ParamSpec {
                name: "tf_timeout",
                doc: "every dynamic TF link used must be at most this old, s",
                default: f(d.tf_timeout),
            },
            ParamSpec { name: "base_frame", doc: "robot body frame", default: s(&d.base_frame) },
            ParamSpec { name: "odom_frame", doc: "odometry frame", default: s(&d.odom_frame) },
            ParamSpec { name: "global_frame", doc: "frame of the global plan", default: s(&d.global_frame) },
            ParamSpec {
                name: "use_sim_time",
                doc: "follow /clock instead of the wall clock",
                default: ParamValue::Bool(d.use_sim_time),
            },
            ParamSpec {
                name: "enable_stamped_cmd_vel",
                doc: "publish TwistStamped instead of Twist on cmd_vel",
                default: ParamValue::Bool(d.enable_stamped_cmd_vel),
            },
            ParamSpec {
                name: "failure_tolerance",
                doc: "follow_path aborts after this long without valid control, s",
                default: f(d.failure_tolerance),
            },
            ParamSpec {
                name: "goal_timeout",
                doc: "follow_path aborts (a plan/goal_pose path is given up) if the goal is not reached in this \
                      time (0 = no limit), s",
                default: f(d.goal_timeout),
            },
            ParamSpec {
                name: "progress_timeout",
                doc: "follow_path aborts (FAILED_TO_MAKE_PROGRESS; a plan/goal_pose path is given up) if the \
                      distance to the goal has not shrunk by progress_distance in this time (0 = off), s",
                default: f(d.progress_timeout),
            },
            ParamSpec {
                name: "progress_distance",
                doc: "how much closer to the goal counts as progress for progress_timeout, m",
                default: f(d.progress_distance),
            },
            ParamSpec {
                name: "nav2_distro",
                doc: "FollowPath action layout: jazzy (also iron, kilted) or humble; defaults to the distribution the binary was built for",
                default: s(&d.nav2_distro),
            },
            ParamSpec {
                name: "stall_escape",
                doc: "after stall_time within stall_radius, drive the policy's own samples for escape_time \
                      (false = always the policy's mean)",
                default: ParamValue::Bool(d.stall_escape),
            },
            ParamSpec {
                name: "stall_time",
                doc: "seconds within stall_radius that count as a stall (stall_escape), s",
                default: f(d.stall_time),
            },
            ParamSpec {
                name: "stall_radius",
                doc: "the robot must stay within this distance to be stalled (stall_escape), m",
                default: f(d.stall_radius),
            },
            ParamSpec {
                name: "escape_time",
                doc: "seconds of sampled actions per stall escape, s",
                default: f(d.escape_time),
            },
            ParamSpec {
                name: "escape_seed",
                doc: "seed of the stall escape's noise (same seed and inputs, same commands)",
                default: ParamValue::Int(d.escape_seed as i64),
            },
            ParamSpec {
                name: "accept_goal_pose",
                doc: "drive straight toward each PoseStamped on goal_pose (RViz 2D Goal Pose) while no follow_path \
                      goal is active; leave off under Nav2, whose bt_navigator takes goal_pose",
                default: ParamValue::Bool(d.accept_goal_pose),
            },
            ParamSpec {
                name: "diagnostic_period",
                doc: "seconds between /diagnostics reports; a change of state (a stop and its reason) is reported \
                      at once (0 = no /diagnostics), s",
                default: f(d.diagnostic_period),
            },
            ParamSpec {
                name: "collision_guard",
                doc: "cut each command to the nearest velocity that can still stop, at guard_decel, guard_margin \
                      short of every obstacle the scan shows (sideways motion along a wall survives)",
                default: ParamValue::Bool(d.collision_guard),
            },
            ParamSpec {
                name: "guard_margin",
                doc: "clearance the collision guard keeps beyond robot_radius, m",
                default: f(d.guard_margin),
            },
            ParamSpec {
                name: "guard_decel",
                doc: "deceleration the collision guard's braking distance assumes (at most what the base can \
                      brake with), m/s^2",
                default: f(d.guard_decel),
            },
            ParamSpec {
                name: "motion_shield",
                doc: "keep the policy's action only while a way out of every moving obstacle's straight-line path \
                      remains (obstacles from the LiDAR tracker), else the nearest action that keeps one",
                default: ParamValue::Bool(d.motion_shield),
            },
            ParamSpec {
                name: "shield_horizon",
                doc: "how far ahead the motion shield predicts moving obstacles, s",
                default: f(d.shield_horizon),
            },
            ParamSpec {
                name: "shield_margin",
                doc: "clearance the motion shield keeps from a moving obstacle beyond touching it, m",
                default: f(d.shield_margin),
            },
            ParamSpec {
                name: "tracker_fit_tolerance",
                doc: "RMS distance of an object's returns from its fitted circle, the LiDAR's range noise (0.001 for \
                      the simulator, about 0.01 for a real 2D LiDAR), m",
                default: f(d.tracker_fit_tolerance),
            },
            ParamSpec {
                name: "local_plan_steps",
                doc: "control periods the policy is rolled out ahead (scan held static) for local_plan, 0..=100 \
                      (0 = no local_plan)",
                default: ParamValue::Int(d.local_plan_steps as i64),
            },
        ]
    }

    /// Build from resolved values (see [`super::args::RosArgs::resolve_params`]). Unknown names are
    /// returned as warnings (a shared params file may hold other nodes' keys under `/**`), wrong types and
    /// out-of-range values are errors.
    pub fn from_values(
        values: &BTreeMap<String, (ParamValue, ParamSource)>,
    ) -> Result<(NodeParams, Vec<String>), ParamError> {
        let mut p = NodeParams::default();
        let mut warnings = Vec::new();
        for (name, (v, src)) in values {
            let wrong = |expected: &'static str| ParamError::WrongType {
                name: name.clone(),
                expected,
                got: v.type_name(),
                value: v.to_string(),
                source_: src.clone(),
            };
            let as_f64 = || match v {
                ParamValue::Double(d) => Ok(*d),
                // rclcpp would refuse an integer for a double parameter; accepting `max_speed: 1` is kinder.
                ParamValue::Int(i) => Ok(*i as f64),
                _ => Err(wrong("double")),
            };
            let as_str = || match v {
                ParamValue::Str(s) => Ok(s.clone()),
                _ => Err(wrong("string")),
            };
            let as_bool = || match v {
                ParamValue::Bool(b) => Ok(*b),
                _ => Err(wrong("bool")),
            };
            match name.as_str() {
                "model_path" => p.model_path = as_str()?,
                "control_frequency" => p.control_frequency = as_f64()?,
                "max_speed" => p.max_speed = as_f64()?,
                "max_accel" => p.max_accel = as_f64()?,
                "lookahead_distance" => p.lookahead_distance = as_f64()?,
                "xy_goal_tolerance" => p.xy_goal_tolerance = as_f64()?,
                "scan_timeout" => p.scan_timeout = as_f64()?,
                "odom_timeout" => p.odom_timeout = as_f64()?,
                "robot_radius" => p.robot_radius = as_f64()?,
                "footprint_inflation" => p.footprint_inflation = as_bool()?,
                "tf_timeout" => p.tf_timeout = as_f64()?,
                "base_frame" => p.base_frame = as_str()?,
                "odom_frame" => p.odom_frame = as_str()?,
                "global_frame" => p.global_frame = as_str()?,
                "use_sim_time" => p.use_sim_time = as_bool()?,
                "enable_stamped_cmd_vel" => p.enable_stamped_cmd_vel = as_bool()?,
                "failure_tolerance" => p.failure_tolerance = as_f64()?,
                "goal_timeout" => p.goal_timeout = as_f64()?,
                "progress_timeout" => p.progress_timeout = as_f64()?,
                "progress_distance" => p.progress_distance = as_f64()?,
                "nav2_distro" => p.nav2_distro = as_str()?.to_ascii_lowercase(),
                "stall_escape" => p.stall_escape = as_bool()?,
                "accept_goal_pose" => p.accept_goal_pose = as_bool()?,
                "stall_time" => p.stall_time = as_f64()?,
                "stall_radius" => p.stall_radius = as_f64()?,
                "escape_time" => p.escape_time = as_f64()?,
                "diagnostic_period" => p.diagnostic_period = as_f64()?,
                "collision_guard" => p.collision_guard = as_bool()?,
                "guard_margin" => p.guard_margin = as_f64()?,
                "guard_decel" => p.guard_decel = as_f64()?,
                "motion_shield" => p.motion_shield = as_bool()?,
                "shield_horizon" => p.shield_horizon = as_f64()?,
                "shield_margin" => p.shield_margin = as_f64()?,
                "tracker_fit_tolerance" => p.tracker_fit_tolerance = as_f64()?,
                "local_plan_steps" => {
                    p.local_plan_steps = match v {
                        ParamValue::Int(i) if (0..=crate::planner::rollout::MAX_ROLLOUT_STEPS as i64).contains(i) => {
                            *i as u32
                        }
                        ParamValue::Int(i) => {
                            return Err(ParamError::Invalid {
                                name: name.clone(),
                                value: i.to_string(),
                                reason: format!(
                                    "must be in 0..={} control periods (0 = no local_plan)",
                                    crate::planner::rollout::MAX_ROLLOUT_STEPS
                                ),
                                source_: src.clone(),
                            })
                        }
                        _ => return Err(wrong("integer")),
                    }
                }
                "escape_seed" => {
                    p.escape_seed = match v {
                        ParamValue::Int(i) if *i >= 0 => *i as u64,
                        ParamValue::Int(i) => {
                            return Err(ParamError::Invalid {
                                name: name.clone(),
                                value: i.to_string(),
                                reason: "must be >= 0".into(),
                                source_: src.clone(),
                            })
                        }
                        _ => return Err(wrong("integer")),
                    }
                }
                other => {
                    warnings.push(format!("parameter `{other}` (from {src}) is not a parameter of this node; ignored"))
                }
            }
        }
        p.validate(values)?;
        Ok((p, warnings))
    }

    fn validate(&self, values: &BTreeMap<String, (ParamValue, ParamSource)>) -> Result<(), ParamError> {
        let bad = |name: &str, value: String, reason: &str| ParamError::Invalid {
            name: name.to_string(),
            value,
            reason: reason.to_string(),
            source_: values.get(name).map(|(_, s)| s.clone()).unwrap_or(ParamSource::Default),
        };
        let pos = |name: &str, v: f64, max: f64, unit: &str| {
            if v.is_finite() && v > 0.0 && v <= max {
                Ok(())
            } else {
                Err(bad(name, format!("{v:?}"), &format!("must be > 0 and <= {max} {unit}")))
            }
        };
        let nonneg = |name: &str, v: f64, max: f64, unit: &str| {
            if v.is_finite() && (0.0..=max).contains(&v) {
                Ok(())
            } else {
                Err(bad(name, format!("{v:?}"), &format!("must be >= 0 and <= {max} {unit}")))
            }
        };
        pos("control_frequency", self.control_frequency, 50.0, "Hz")?;
        pos("max_speed", self.max_speed, POLICY_MAX_SPEED, "m/s (the policy was trained with v_max = 0.5 m/s)")?;
        pos("max_accel", self.max_accel, 10.0, "m/s^2")?;
        pos("lookahead_distance", self.lookahead_distance, 10.0, "m")?;
        pos("xy_goal_tolerance", self.xy_goal_tolerance, 5.0, "m")?;
        pos("scan_timeout", self.scan_timeout, 10.0, "s")?;
        pos("odom_timeout", self.odom_timeout, 10.0, "s")?;
        pos("robot_radius", self.robot_radius, 5.0, "m")?;
        pos("tf_timeout", self.tf_timeout, 10.0, "s")?;
        nonneg("failure_tolerance", self.failure_tolerance, 60.0, "s")?;
        nonneg("goal_timeout", self.goal_timeout, 86_400.0, "s")?;
        nonneg("progress_timeout", self.progress_timeout, 3_600.0, "s")?;
        pos("progress_distance", self.progress_distance, 10.0, "m")?;
        nonneg("diagnostic_period", self.diagnostic_period, 3_600.0, "s")?;
        // Below the model's 1 m LiDAR range, or every obstacle in sight would stop the robot.
        nonneg("guard_margin", self.guard_margin, 0.5, "m")?;
        pos("guard_decel", self.guard_decel, 10.0, "m/s^2")?;
        pos("shield_horizon", self.shield_horizon, 10.0, "s")?;
        nonneg("shield_margin", self.shield_margin, 0.5, "m")?;
        pos("tracker_fit_tolerance", self.tracker_fit_tolerance, 0.1, "m")?;
        // The escape's bounds are the planner's own (`EscapeConfig::validate`); here they gain the value's source.
        if let Err((name, value, rule)) = crate::node::planner_api::planner_config(self).escape_config().validate() {
            return Err(bad(name, value.to_string(), &rule));
        }
        for (name, v) in
            [("base_frame", &self.base_frame), ("odom_frame", &self.odom_frame), ("global_frame", &self.global_frame)]
        {
            if v.is_empty() || v.starts_with('/') {
                return Err(bad(name, format!("{v:?}"), "must be a non-empty tf2 frame id without a leading '/'"));
            }
        }
        if !matches!(self.nav2_distro.as_str(), "jazzy" | "iron" | "kilted" | "rolling" | "humble") {
            return Err(bad(
                "nav2_distro",
                format!("{:?}", self.nav2_distro),
                "must be one of humble, iron, jazzy, kilted, rolling",
            ));
        }
        Ok(())
    }

    /// Whether the FollowPath action uses Humble's message layout.
    pub fn humble_action(&self) -> bool {
        self.nav2_distro == "humble"
    }

    /// The model file to load: `model_path` if set, else the shipped model found next to the executable
    /// in an ament install (`<prefix>/lib/dfps_nav/local_planner` → `<prefix>/share/dfps_nav/models/`), in
    /// `$AMENT_PREFIX_PATH`, or in `./models/` of a source checkout.
    pub fn resolve_model_path(&self) -> PathBuf {
        if !self.model_path.is_empty() {
            return PathBuf::from(&self.model_path);
        }
        let mut candidates = Vec::new();
        if let Ok(exe) = std::env::current_exe() {
            if let Some(prefix) = exe.parent().and_then(|p| p.parent()).and_then(|p| p.parent()) {
                candidates.push(prefix.join("share/dfps_nav/models").join(SHIPPED_MODEL_FILE));
            }
        }
        if let Ok(paths) = std::env::var("AMENT_PREFIX_PATH") {
            for p in paths.split(':').filter(|p| !p.is_empty()) {
                candidates.push(PathBuf::from(p).join("share/dfps_nav/models").join(SHIPPED_MODEL_FILE));
            }
        }
        candidates.push(PathBuf::from("models").join(SHIPPED_MODEL_FILE));
        candidates.iter().find(|c| c.is_file()).cloned().unwrap_or_else(|| candidates.pop().unwrap_or_default())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn vals(items: &[(&str, ParamValue)]) -> BTreeMap<String, (ParamValue, ParamSource)> {
        items.iter().map(|(k, v)| (k.to_string(), (v.clone(), ParamSource::CommandLine))).collect()
    }

    #[test]
    fn defaults_are_valid_and_cover_every_spec() {
        let (p, w) = NodeParams::from_values(&BTreeMap::new()).unwrap();
        assert_eq!(p, NodeParams::default());
        assert!(w.is_empty());
        // Every declared name is accepted by from_values (no spec without a reader).
        let all: BTreeMap<_, _> =
            NodeParams::specs().into_iter().map(|s| (s.name.to_string(), (s.default, ParamSource::Default))).collect();
        let (p2, w2) = NodeParams::from_values(&all).unwrap();
        assert!(w2.is_empty(), "{w2:?}");
        assert_eq!(p2, NodeParams::default());
    }

    #[test]
    fn speed_above_policy_limit_is_rejected_naming_the_param() {
        let e = NodeParams::from_values(&vals(&[("max_speed", ParamValue::Double(0.8))])).unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains("max_speed") && msg.contains("0.8") && msg.contains("-p"), "{msg}");
    }

    #[test]
    fn wrong_type_and_bad_frame_are_rejected() {
        let e = NodeParams::from_values(&vals(&[("use_sim_time", ParamValue::Str("yes".into()))])).unwrap_err();
        assert!(matches!(e, ParamError::WrongType { .. }), "{e}");
        let e = NodeParams::from_values(&vals(&[("base_frame", ParamValue::Str("/base".into()))])).unwrap_err();
        assert!(e.to_string().contains("base_frame"), "{e}");
        let e = NodeParams::from_values(&vals(&[("scan_timeout", ParamValue::Double(-1.0))])).unwrap_err();
        assert!(e.to_string().contains("scan_timeout"), "{e}");
        let e = NodeParams::from_values(&vals(&[("stall_radius", ParamValue::Double(0.0))])).unwrap_err();
        assert!(e.to_string().contains("stall_radius"), "{e}");
        let e = NodeParams::from_values(&vals(&[("escape_seed", ParamValue::Int(-3))])).unwrap_err();
        assert!(e.to_string().contains("escape_seed") && e.to_string().contains(">= 0"), "{e}");
    }

    #[test]
    fn stall_escape_parameters_reach_the_planner() {
        let (p, w) = NodeParams::from_values(&vals(&[
            ("stall_escape", ParamValue::Bool(true)),
            ("stall_time", ParamValue::Double(4.0)),
            ("stall_radius", ParamValue::Double(0.2)),
            ("escape_time", ParamValue::Int(2)),
            ("escape_seed", ParamValue::Int(42)),
        ]))
        .unwrap();
        assert!(w.is_empty(), "{w:?}");
        let c = crate::node::planner_api::planner_config(&p);
        assert!(c.stall_escape && c.escape_seed == 42);
        assert_eq!((c.stall_time, c.stall_radius, c.escape_time), (4.0, 0.2, 2.0));
        assert!(!NodeParams::default().stall_escape, "off unless asked for");
    }

    #[test]
    fn collision_guard_parameters_reach_the_planner() {
        let (p, w) = NodeParams::from_values(&vals(&[
            ("collision_guard", ParamValue::Bool(true)),
            ("guard_margin", ParamValue::Double(0.1)),
            ("guard_decel", ParamValue::Int(2)),
        ]))
        .unwrap();
        assert!(w.is_empty(), "{w:?}");
        let c = crate::node::planner_api::planner_config(&p);
        assert!(c.collision_guard);
        assert_eq!((c.guard_margin, c.guard_decel), (0.1, 2.0));
        for (name, v) in [("guard_margin", -0.01), ("guard_margin", 0.8), ("guard_decel", 0.0)] {
            let e = NodeParams::from_values(&vals(&[(name, ParamValue::Double(v))])).unwrap_err();
            assert!(e.to_string().contains(name), "{e}");
        }
    }

    #[test]
    fn local_plan_steps_is_an_integer_in_0_to_100() {
        assert_eq!(NodeParams::default().local_plan_steps, 10);
        for n in [0, 1, 100] {
            let (p, w) = NodeParams::from_values(&vals(&[("local_plan_steps", ParamValue::Int(n))])).unwrap();
            assert!(w.is_empty(), "{w:?}");
            assert_eq!(p.local_plan_steps as i64, n);
        }
        for n in [-1, 101] {
            let e = NodeParams::from_values(&vals(&[("local_plan_steps", ParamValue::Int(n))])).unwrap_err();
            assert!(e.to_string().contains("local_plan_steps") && e.to_string().contains("0..=100"), "{e}");
        }
        let e = NodeParams::from_values(&vals(&[("local_plan_steps", ParamValue::Double(2.5))])).unwrap_err();
        assert!(matches!(e, ParamError::WrongType { .. }), "{e}");
    }

    #[test]
    fn integers_coerce_and_unknown_names_warn() {
        let (p, w) = NodeParams::from_values(&vals(&[
            ("control_frequency", ParamValue::Int(20)),
            ("bogus", ParamValue::Int(1)),
        ]))
        .unwrap();
        assert_eq!(p.control_frequency, 20.0);
        assert_eq!(w.len(), 1);
    }
}
