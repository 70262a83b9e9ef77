//! The node's view of the planner core: one trait with the calls the node makes.
//!
//! The node drives the planner only through [`PlannerCore`], so its DDS plumbing and safety logic can be
//! tested with a scripted planner, and the real [`crate::planner::Planner`] plugs in through the impl
//! below. Times are ROS time in seconds (`f64`), converted to `msgs::Time` at this boundary.

use super::params::NodeParams;
use super::run::NodeSetup;
use crate::planner::{Planner, PlannerConfig};
use msg_bridge::msgs;

pub use crate::planner::{Command, Decision, StopReason};

/// What the node needs from a planner (the Nav2 controller-plugin calls, in ROS-free form).
pub trait PlannerCore {
    /// Install a new global plan (Nav2 `setPlan`). An error means the path is unusable (empty, wrong
    /// frame, NaN) and is reported to an action client as `INVALID_PATH`.
    fn set_plan(&mut self, path: msgs::Path) -> Result<(), String>;
    /// Drop the plan; the next steps stop with [`StopReason::NoPlan`].
    fn clear_plan(&mut self);
    /// A new scan arrived at ROS time `now` (s).
    fn on_scan(&mut self, scan: &msgs::LaserScan, now: f64);
    /// New odometry at ROS time `now` (s).
    fn on_odom(&mut self, odom: &msgs::Odometry, now: f64);
    /// New transforms from `/tf` (`is_static == false`) or `/tf_static`.
    fn on_tf(&mut self, tf: &msgs::TFMessage, is_static: bool);
    /// A Nav2 speed limit; an error says why it was ignored.
    fn on_speed_limit(&mut self, lim: &msgs::SpeedLimit) -> Result<(), String>;
    /// Malformed transforms skipped since the last call (the node logs them, throttled).
    fn take_tf_errors(&mut self) -> Vec<String> {
        Vec::new()
    }
    /// One control step at ROS time `now` (Nav2 `computeVelocityCommands`).
    fn step(&mut self, now: f64) -> Decision;
    /// After a step that drove: the policy rolled out `steps` control periods ahead, as a path in the
    /// odometry frame written into `out` (`local_plan`; see `planner::rollout`). `false`: nothing to show
    /// (the step stopped, or the planner has no rollout). Must not change what the next `step` returns.
    fn local_plan(&mut self, _steps: usize, _out: &mut msgs::Path) -> bool {
        false
    }
    /// After a step that drove: the scan bins the policy saw, as a LaserScan in the base frame written into
    /// `out` (`~/policy_scan`). `false`: nothing to show.
    fn policy_scan(&self, _out: &mut msgs::LaserScan) -> bool {
        false
    }
    /// The path being followed with a number that changes whenever a new one is accepted
    /// (`received_global_plan`); `None` when none is, or the planner does not say.
    fn followed_plan(&self) -> Option<(u64, &msgs::Path)> {
        None
    }
}

fn ros_time(now: f64) -> msgs::Time {
    msgs::Time::from_nanos((now * 1e9).round() as i64)
}

impl PlannerCore for Planner {
    fn set_plan(&mut self, path: msgs::Path) -> Result<(), String> {
        Planner::set_plan(self, path).map_err(|e| e.to_string())
    }
    fn clear_plan(&mut self) {
        Planner::clear_plan(self)
    }
    fn on_scan(&mut self, scan: &msgs::LaserScan, now: f64) {
        Planner::on_scan(self, scan, ros_time(now))
    }
    fn on_odom(&mut self, odom: &msgs::Odometry, now: f64) {
        Planner::on_odom(self, odom, ros_time(now))
    }
    fn on_tf(&mut self, tf: &msgs::TFMessage, is_static: bool) {
        Planner::on_tf(self, tf, is_static)
    }
    fn on_speed_limit(&mut self, lim: &msgs::SpeedLimit) -> Result<(), String> {
        Planner::on_speed_limit(self, lim)
    }
    fn take_tf_errors(&mut self) -> Vec<String> {
        Planner::take_tf_errors(self)
    }
    fn step(&mut self, now: f64) -> Decision {
        Planner::step(self, ros_time(now))
    }
    fn local_plan(&mut self, steps: usize, out: &mut msgs::Path) -> bool {
        Planner::local_plan(self, steps, out)
    }
    fn policy_scan(&self, out: &mut msgs::LaserScan) -> bool {
        Planner::policy_scan(self, out)
    }
    fn followed_plan(&self) -> Option<(u64, &msgs::Path)> {
        Planner::plan(self).map(|p| (self.plan_seq(), p))
    }
}

/// The planner configuration the node's parameters describe.
pub fn planner_config(p: &NodeParams) -> PlannerConfig {
    PlannerConfig {
        lookahead_distance: p.lookahead_distance,
        xy_goal_tolerance: p.xy_goal_tolerance,
        scan_timeout: p.scan_timeout,
        odom_timeout: p.odom_timeout,
        tf_timeout: p.tf_timeout,
        max_speed: p.max_speed as f32,
        robot_radius: p.robot_radius as f32,
        footprint_inflation: p.footprint_inflation,
        base_frame: p.base_frame.clone(),
        odom_frame: p.odom_frame.clone(),
        global_frame: p.global_frame.clone(),
        stall_escape: p.stall_escape,
        stall_time: p.stall_time,
        stall_radius: p.stall_radius,
        escape_time: p.escape_time,
        escape_seed: p.escape_seed,
        collision_guard: p.collision_guard,
        guard_margin: p.guard_margin as f32,
        guard_decel: p.guard_decel as f32,
        motion_shield: p.motion_shield,
        shield_horizon: p.shield_horizon as f32,
        shield_margin: p.shield_margin as f32,
        tracker_fit_tolerance: p.tracker_fit_tolerance as f32,
    }
}

/// Build the real planner from the node's parameters: load `model_path` (or the shipped model), check
/// that `max_accel` is the model's, and validate the planner config against the model's contract.
pub fn load_planner(setup: &NodeSetup) -> Result<Planner, String> {
    let p = &setup.params;
    let path = p.resolve_model_path();
    let planner = Planner::load(&path, planner_config(p)).map_err(|e| e.to_string())?;
    let a_max = planner.contract().a_max as f64;
    if (p.max_accel - a_max).abs() > 1e-6 {
        return Err(format!(
            "parameter `max_accel` = {} differs from the model's a_max = {a_max} m/s^2: the policy's actions are \
             integrated with the acceleration limit it was trained with; set max_accel to {a_max}",
            p.max_accel
        ));
    }
    log::info!(
        "loaded policy model {} (trained as a {} m disc; robot_radius {} m, footprint inflation {} m)",
        path.display(),
        planner.contract().agent_radius,
        p.robot_radius,
        planner.footprint_inflation()
    );
    if let Some(w) = planner.goal_protocol_warning() {
        log::warn!("{}: {w}", path.display());
    }
    Ok(planner)
}
