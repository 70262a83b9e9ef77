//! The node's view of the planner core: one trait with the calls the node makes.
//!
//! The node drives the planner only through [`PlannerCore`], so its DDS plumbing and safety logic can be
//! tested with a scripted planner, and the real [`crate::planner::Planner`] plugs in through the impl
//! at the bottom of this file.

use msg_bridge::msgs;

// TODO(merge): `pub use crate::planner::{Command, Decision, StopReason};`
pub use super::planner_shim::{Command, Decision, StopReason};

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
    /// A Nav2 speed limit.
    fn on_speed_limit(&mut self, lim: &msgs::SpeedLimit);
    /// One control step at ROS time `now` (Nav2 `computeVelocityCommands`).
    fn step(&mut self, now: f64) -> Decision;
}

/* TODO(merge): enable once src/planner lands
impl PlannerCore for crate::planner::Planner {
    fn set_plan(&mut self, path: msgs::Path) -> Result<(), String> {
        crate::planner::Planner::set_plan(self, path).map_err(|e| e.to_string())
    }
    fn clear_plan(&mut self) {
        crate::planner::Planner::clear_plan(self)
    }
    fn on_scan(&mut self, scan: &msgs::LaserScan, now: f64) {
        crate::planner::Planner::on_scan(self, scan, now)
    }
    fn on_odom(&mut self, odom: &msgs::Odometry, now: f64) {
        crate::planner::Planner::on_odom(self, odom, now)
    }
    fn on_tf(&mut self, tf: &msgs::TFMessage, is_static: bool) {
        crate::planner::Planner::on_tf(self, tf, is_static)
    }
    fn on_speed_limit(&mut self, lim: &msgs::SpeedLimit) {
        crate::planner::Planner::on_speed_limit(self, lim)
    }
    fn step(&mut self, now: f64) -> Decision {
        crate::planner::Planner::step(self, now)
    }
}
*/

/// Build the real planner from the node's parameters (model file + planner config).
pub fn load_planner(setup: &super::run::NodeSetup) -> Result<NoPlannerYet, String> {
    let _ = setup;
    Err("TODO(merge): the planner core (src/planner) has not been merged into this branch yet".into())
}

/// TODO(merge): placeholder until `crate::planner::Planner` is available.
pub struct NoPlannerYet;
impl PlannerCore for NoPlannerYet {
    fn set_plan(&mut self, _: msgs::Path) -> Result<(), String> {
        Err("no planner".into())
    }
    fn clear_plan(&mut self) {}
    fn on_scan(&mut self, _: &msgs::LaserScan, _: f64) {}
    fn on_odom(&mut self, _: &msgs::Odometry, _: f64) {}
    fn on_tf(&mut self, _: &msgs::TFMessage, _: bool) {}
    fn on_speed_limit(&mut self, _: &msgs::SpeedLimit) {}
    fn step(&mut self, _: f64) -> Decision {
        Decision::Stop(StopReason::NoPlan)
    }
}
