//! What the node shows an engineer besides its command, as Nav2 controllers do:
//!
//! | topic                  | type                   | frame         | when                                        |
//! |------------------------|------------------------|---------------|---------------------------------------------|
//! | `local_plan`           | nav_msgs/Path          | `odom_frame`  | every tick that drove: the policy rolled out `local_plan_steps` ahead (`planner::rollout`); one empty path when driving stops; never with `local_plan_steps = 0` |
//! | `received_global_plan` | nav_msgs/Path          | the plan's own (`global_frame` for Nav2's) | each time a plan is accepted (`plan`, `follow_path`, `goal_pose`) |
//! | `~/policy_scan`        | sensor_msgs/LaserScan  | `base_frame`  | every tick that drove: the `n_beams` bins the policy saw |
//!
//! The planner core computes all three (the rollout and the messages are in `planner::rollout`); this file
//! only publishes them, after the tick's `cmd_vel` is out, so the command's latency does not include them.
//! The writers are created by the runtime (`run.rs`) with the node's other endpoints and handed in here.

use super::planner_api::PlannerCore;
use super::Wire;
use log::debug;
use msg_bridge::msgs;

/// The views' writers and reusable messages.
pub struct Views {
    local_plan: Option<ros2_client::Publisher<Wire<msgs::Path>>>,
    received_global_plan: ros2_client::Publisher<Wire<msgs::Path>>,
    policy_scan: ros2_client::Publisher<Wire<msgs::LaserScan>>,
    steps: usize,
    odom_frame: String,
    path: msgs::Path,
    scan: msgs::LaserScan,
    /// [`PlannerCore::followed_plan`]'s number of the plan published last.
    plan_published: Option<u64>,
    /// The last `local_plan` written had poses (so a stop owes an empty one).
    showing: bool,
}

impl Views {
    /// Publish on these writers; `local_plan` is `None` with `local_plan_steps = 0`.
    pub fn new(
        local_plan: Option<ros2_client::Publisher<Wire<msgs::Path>>>,
        received_global_plan: ros2_client::Publisher<Wire<msgs::Path>>,
        policy_scan: ros2_client::Publisher<Wire<msgs::LaserScan>>,
        local_plan_steps: usize,
        odom_frame: &str,
    ) -> Self {
        Self {
            local_plan: local_plan.filter(|_| local_plan_steps > 0),
            received_global_plan,
            policy_scan,
            steps: local_plan_steps,
            odom_frame: odom_frame.to_owned(),
            path: msgs::Path::default(),
            scan: msgs::LaserScan::default(),
            plan_published: None,
            showing: false,
        }
    }

    /// After a control tick (its `cmd_vel` already written): `local_plan` and `~/policy_scan` when it drove.
    pub fn after_tick<P: PlannerCore>(&mut self, planner: &mut P) {
        if let Some(w) = &self.local_plan {
            if planner.local_plan(self.steps, &mut self.path) {
                self.showing = true;
                if let Err(e) = w.publish(Wire(self.path.clone())) {
                    debug!("local_plan: write failed: {e:?}");
                }
            } else if std::mem::take(&mut self.showing) {
                // Driving stopped: clear RViz's path rather than leave the last one standing.
                let empty = msgs::Path {
                    header: msgs::Header::new(self.path.header.stamp, self.odom_frame.clone()),
                    poses: vec![],
                };
                if let Err(e) = w.publish(Wire(empty)) {
                    debug!("local_plan: write failed: {e:?}");
                }
            }
        }
        if planner.policy_scan(&mut self.scan) {
            if let Err(e) = self.policy_scan.publish(Wire(self.scan.clone())) {
                debug!("policy_scan: write failed: {e:?}");
            }
        }
    }

    /// After inputs or goals were handled: `received_global_plan` when the planner follows a new plan.
    pub fn after_inputs<P: PlannerCore>(&mut self, planner: &P) {
        let Some((seq, path)) = planner.followed_plan() else { return };
        if self.plan_published == Some(seq) {
            return;
        }
        self.plan_published = Some(seq);
        if let Err(e) = self.received_global_plan.publish(Wire(path.clone())) {
            debug!("received_global_plan: write failed: {e:?}");
        }
    }
}
