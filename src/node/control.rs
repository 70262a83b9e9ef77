//! The node's control logic without DDS: which goal is active, what to publish each tick, when an action
//! goal succeeds or fails and with which Nav2 error code, and which log lines to print.
//!
//! Kept free of I/O so the safety rules ("every stop publishes zero", "a stale scan stops the robot",
//! "a new goal preempts the old one") are unit-tested directly; the async runtime in `run.rs` only moves
//! messages between DDS and this state machine.

use super::planner_api::{Decision, PlannerCore, StopReason};
use msg_bridge::msgs::{self, FollowPathResult};

/// How a `follow_path` goal ended.
#[derive(Debug, Clone, PartialEq)]
pub enum GoalEnd {
    /// Within `xy_goal_tolerance` of the path's end.
    Succeeded,
    /// Cancelled by the client; the robot has been stopped.
    Canceled,
    /// Failed; `code` is a `nav2_msgs/action/FollowPath` result error code.
    Aborted {
        /// One of the [`FollowPathResult`] constants.
        code: u16,
        /// Human-readable reason.
        message: String,
    },
}

/// A finished goal to report to the action client.
#[derive(Debug, Clone, PartialEq)]
pub struct Finished<H> {
    /// The goal handle.
    pub goal: H,
    /// How it ended.
    pub end: GoalEnd,
}

/// What one tick asks the runtime to publish.
#[derive(Debug, Clone, PartialEq)]
pub struct TickOutput<H> {
    /// Velocity for `cmd_vel` in `base_frame` (m/s); `Some([0, 0])` is an explicit stop; `None` publishes
    /// nothing (idle: no plan and the stop has already been sent, so teleop or a mux can take over).
    pub cmd_vel: Option<[f32; 2]>,
    /// Local goal in `base_frame` for RViz.
    pub local_goal: Option<[f64; 2]>,
    /// `follow_path` feedback `(goal, distance_to_goal, speed)`.
    pub feedback: Option<(H, f32, f32)>,
    /// A goal that finished this tick.
    pub finished: Option<Finished<H>>,
    /// A line to log (only when the stop reason or mode changed).
    pub log: Option<String>,
}

#[derive(Debug, Clone)]
enum Mode<H> {
    /// No goal, or the last one ended.
    Idle,
    /// Following a path received on the `plan` topic.
    Topic,
    /// Executing a `follow_path` goal.
    Action {
        goal: H,
        started: f64,
        /// Since when the planner has produced no valid control (stale inputs, TF, invalid input).
        failing_since: Option<f64>,
        /// The progress checkpoint `(time, distance to goal)`: reset whenever the distance has shrunk by
        /// `progress_distance`, and cleared while the robot is stopped (progress is measured while driving).
        progress: Option<(f64, f64)>,
    },
}

/// Limits that decide when an action goal fails.
#[derive(Debug, Clone, Copy)]
pub struct GoalLimits {
    /// Seconds without valid control before a goal is aborted.
    pub failure_tolerance: f64,
    /// Seconds before an unfinished goal is aborted (0: never).
    pub goal_timeout: f64,
    /// Seconds of driving without `progress_distance` of progress before a goal is aborted (0: never).
    pub progress_timeout: f64,
    /// Metres the distance to the goal must shrink to count as progress.
    pub progress_distance: f64,
}

impl GoalLimits {
    /// The limits the node's parameters ask for.
    pub fn from_params(p: &super::params::NodeParams) -> Self {
        Self {
            failure_tolerance: p.failure_tolerance,
            goal_timeout: p.goal_timeout,
            progress_timeout: p.progress_timeout,
            progress_distance: p.progress_distance,
        }
    }
}

/// The `goal_timeout` abort of `goal` (started at `started`), if that much time has passed by `now`.
fn timed_out<H>(limits: &GoalLimits, goal: H, started: f64, now: f64) -> Option<Finished<H>> {
    (limits.goal_timeout > 0.0 && now - started > limits.goal_timeout).then(|| Finished {
        goal,
        end: GoalEnd::Aborted {
            code: FollowPathResult::CONTROLLER_TIMED_OUT,
            message: format!("goal not reached within goal_timeout = {} s", limits.goal_timeout),
        },
    })
}

/// The control state machine.
#[derive(Debug)]
pub struct Controller<H> {
    mode: Mode<H>,
    limits: GoalLimits,
    /// A zero twist must still be published (after a stop, cancel or goal end) before going silent.
    owe_stop: bool,
    last_status: String,
    /// The "ignoring `plan`" message was logged for the current goal.
    plan_ignored_logged: bool,
}

impl<H: Copy + PartialEq + std::fmt::Debug> Controller<H> {
    /// Idle controller.
    pub fn new(limits: GoalLimits) -> Self {
        Self { mode: Mode::Idle, limits, owe_stop: false, last_status: String::new(), plan_ignored_logged: false }
    }

    /// The active action goal, if any.
    pub fn active_goal(&self) -> Option<H> {
        match self.mode {
            Mode::Action { goal, .. } => Some(goal),
            _ => None,
        }
    }

    /// Whether a plan (topic or action) is being followed.
    pub fn is_active(&self) -> bool {
        !matches!(self.mode, Mode::Idle)
    }

    /// A path arrived on the `plan` topic. Ignored while an action goal runs (the action owns the robot);
    /// an empty path clears the plan and stops the robot.
    pub fn on_plan_topic(&mut self, planner: &mut impl PlannerCore, path: msgs::Path) -> Option<String> {
        self.topic_plan(planner, path, "plan", None)
    }

    /// A pose on `goal_pose` (with `accept_goal_pose`): drive straight toward it in topic mode, as a one-pose
    /// path (the local goal is `lookahead_distance` along the line from the robot). Ignored while a
    /// `follow_path` goal is active, like a path on `plan`.
    pub fn on_goal_pose(&mut self, planner: &mut impl PlannerCore, pose: msgs::PoseStamped) -> Option<String> {
        let p = pose.pose.position;
        let said = format!("goal_pose: driving straight toward ({:.2}, {:.2}) in {}", p.x, p.y, pose.header.frame_id);
        self.topic_plan(planner, msg_bridge::path::goal_as_path(pose), "goal_pose", Some(said))
    }

    /// Topic mode from a path on `topic`; `accepted` is what to log when it is taken.
    fn topic_plan(
        &mut self,
        planner: &mut impl PlannerCore,
        path: msgs::Path,
        topic: &str,
        accepted: Option<String>,
    ) -> Option<String> {
        if matches!(self.mode, Mode::Action { .. }) {
            // Nav2's planner republishes `plan` on every replan while bt_navigator runs the action: say it once.
            return (!std::mem::replace(&mut self.plan_ignored_logged, true))
                .then(|| format!("ignoring `{topic}` while a follow_path goal is active"));
        }
        if path.poses.is_empty() {
            planner.clear_plan();
            if matches!(self.mode, Mode::Topic) {
                self.owe_stop = true;
            }
            self.mode = Mode::Idle;
            return Some(format!("empty path on `{topic}`: stopping"));
        }
        match planner.set_plan(path) {
            Ok(()) => {
                self.mode = Mode::Topic;
                accepted
            }
            Err(e) => {
                planner.clear_plan();
                if matches!(self.mode, Mode::Topic) {
                    self.owe_stop = true;
                }
                self.mode = Mode::Idle;
                Some(format!("rejected {topic}: {e}"))
            }
        }
    }

    /// A new `follow_path` goal (already accepted). Returns the goals that end because of it: the preempted
    /// previous goal (aborted, as Nav2's action server does) and, if the path is unusable, the new goal
    /// itself with `INVALID_PATH`.
    pub fn on_new_goal(
        &mut self,
        planner: &mut impl PlannerCore,
        goal: H,
        path: msgs::Path,
        now: f64,
    ) -> Vec<Finished<H>> {
        let mut ended = Vec::new();
        self.plan_ignored_logged = false;
        if let Mode::Action { goal: old, .. } = self.mode {
            if old != goal {
                ended.push(Finished {
                    goal: old,
                    end: GoalEnd::Aborted { code: FollowPathResult::NONE, message: "preempted by a new goal".into() },
                });
            }
        }
        let res = if path.poses.is_empty() { Err("the path has no poses".to_string()) } else { planner.set_plan(path) };
        match res {
            Ok(()) => self.mode = Mode::Action { goal, started: now, failing_since: None, progress: None },
            Err(e) => {
                planner.clear_plan();
                self.owe_stop |= self.is_active();
                self.mode = Mode::Idle;
                ended.push(Finished {
                    goal,
                    end: GoalEnd::Aborted {
                        code: FollowPathResult::INVALID_PATH,
                        message: format!("invalid path: {e}"),
                    },
                });
            }
        }
        ended
    }

    /// The client cancelled `goal`. Returns the finished goal when it was the active one.
    pub fn on_cancel(&mut self, planner: &mut impl PlannerCore, goal: H) -> Option<Finished<H>> {
        match self.mode {
            Mode::Action { goal: g, .. } if g == goal => {
                planner.clear_plan();
                self.mode = Mode::Idle;
                self.owe_stop = true;
                Some(Finished { goal, end: GoalEnd::Canceled })
            }
            _ => None,
        }
    }

    /// Shutting down: end the active goal (aborted) and owe a final stop.
    pub fn on_shutdown(&mut self, planner: &mut impl PlannerCore) -> Option<Finished<H>> {
        let ended = self.active_goal().map(|goal| Finished {
            goal,
            end: GoalEnd::Aborted { code: FollowPathResult::UNKNOWN, message: "local planner shutting down".into() },
        });
        planner.clear_plan();
        self.mode = Mode::Idle;
        self.owe_stop = true;
        ended
    }

    /// One control tick at ROS time `now`.
    pub fn tick(&mut self, planner: &mut impl PlannerCore, now: f64) -> TickOutput<H> {
        let mut out = TickOutput { cmd_vel: None, local_goal: None, feedback: None, finished: None, log: None };
        if matches!(self.mode, Mode::Idle) {
            if std::mem::take(&mut self.owe_stop) {
                out.cmd_vel = Some([0.0, 0.0]);
            }
            self.status(&mut out, "idle", || "idle: waiting for a path on `plan` or a follow_path goal".into());
            return out;
        }
        let decision = planner.step(now);
        match decision {
            Decision::Drive(cmd) => {
                let v = cmd.velocity;
                // Defence in depth: the planner clamps already; a non-finite command must never reach a motor.
                out.cmd_vel = Some(if v[0].is_finite() && v[1].is_finite() { v } else { [0.0, 0.0] });
                out.local_goal = Some(cmd.local_goal);
                if cmd.escaping {
                    self.status(&mut out, "escaping", || {
                        "stall escape: the robot has stayed within stall_radius for stall_time; driving the policy's \
                         own samples for escape_time"
                            .into()
                    });
                } else {
                    self.status(&mut out, "driving", || "driving".into());
                }
                if let Mode::Action { goal, started, ref mut failing_since, ref mut progress } = self.mode {
                    *failing_since = None;
                    let d = cmd.distance_to_goal;
                    out.feedback = Some((goal, d as f32, cmd.speed));
                    let (t0, d0) = *progress.get_or_insert((now, d));
                    let stalled = self.limits.progress_timeout > 0.0 && now - t0 > self.limits.progress_timeout;
                    if d <= d0 - self.limits.progress_distance {
                        *progress = Some((now, d));
                    } else if stalled {
                        // Nav2's progress checker, folded into the controller it replaces: the BT then runs
                        // its recovery (back up, spin, replan) instead of waiting for the goal timeout.
                        out.finished = Some(Finished {
                            goal,
                            end: GoalEnd::Aborted {
                                code: FollowPathResult::FAILED_TO_MAKE_PROGRESS,
                                message: format!(
                                    "no progress: {:.2} m from the goal, {:.2} m {:.1} s ago (progress_distance = \
                                     {} m, progress_timeout = {} s)",
                                    d,
                                    d0,
                                    now - t0,
                                    self.limits.progress_distance,
                                    self.limits.progress_timeout
                                ),
                            },
                        });
                    }
                    if out.finished.is_none() {
                        out.finished = timed_out(&self.limits, goal, started, now);
                    }
                }
            }
            Decision::Stop(reason) => {
                out.cmd_vel = Some([0.0, 0.0]);
                // Keyed by the reason's kind, so a stale scan whose age grows every tick is logged once.
                self.status(&mut out, reason.label(), || format!("stopped: {reason}"));
                match (&mut self.mode, &reason) {
                    (Mode::Topic, StopReason::GoalReached) => {
                        planner.clear_plan();
                        self.mode = Mode::Idle;
                    }
                    (Mode::Action { goal, .. }, StopReason::GoalReached) => {
                        out.finished = Some(Finished { goal: *goal, end: GoalEnd::Succeeded });
                        out.feedback = Some((*goal, 0.0, 0.0));
                    }
                    (Mode::Action { goal, started, failing_since, progress }, r) => {
                        *progress = None;
                        let since = *failing_since.get_or_insert(now);
                        let code = match r {
                            StopReason::Tf(_) => FollowPathResult::TF_ERROR,
                            StopReason::NoPlan | StopReason::InvalidPlan(_) => FollowPathResult::INVALID_PATH,
                            _ => FollowPathResult::NO_VALID_CONTROL,
                        };
                        if now - since >= self.limits.failure_tolerance {
                            out.finished = Some(Finished {
                                goal: *goal,
                                end: GoalEnd::Aborted {
                                    code,
                                    message: format!(
                                        "no valid control for {:.2} s (failure_tolerance = {} s): {r}",
                                        now - since,
                                        self.limits.failure_tolerance
                                    ),
                                },
                            });
                        } else {
                            out.finished = timed_out(&self.limits, *goal, *started, now);
                        }
                    }
                    _ => {}
                }
            }
        }
        if out.finished.is_some() {
            planner.clear_plan();
            self.mode = Mode::Idle;
            // The zero is published this tick already when stopping; a success while driving (timeout) or
            // any end still owes one explicit zero if this tick drove.
            self.owe_stop = out.cmd_vel != Some([0.0, 0.0]);
            if self.owe_stop {
                out.cmd_vel = Some([0.0, 0.0]);
                self.owe_stop = false;
            }
        }
        out
    }

    fn status(&mut self, out: &mut TickOutput<H>, key: &str, message: impl FnOnce() -> String) {
        if key != self.last_status {
            out.log = Some(message());
            self.last_status = key.to_string();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::node::planner_api::Command;

    /// A planner that returns a scripted decision.
    #[derive(Default)]
    struct Scripted {
        next: Option<Decision>,
        plan: bool,
        reject: bool,
    }
    impl PlannerCore for Scripted {
        fn set_plan(&mut self, _p: msgs::Path) -> Result<(), String> {
            if self.reject {
                return Err("frame mismatch".into());
            }
            self.plan = true;
            Ok(())
        }
        fn clear_plan(&mut self) {
            self.plan = false;
        }
        fn on_scan(&mut self, _: &msgs::LaserScan, _: f64) {}
        fn on_odom(&mut self, _: &msgs::Odometry, _: f64) {}
        fn on_tf(&mut self, _: &msgs::TFMessage, _: bool) {}
        fn on_speed_limit(&mut self, _: &msgs::SpeedLimit) -> Result<(), String> {
            Ok(())
        }
        fn step(&mut self, _now: f64) -> Decision {
            if !self.plan {
                return Decision::Stop(StopReason::NoPlan);
            }
            self.next.clone().unwrap_or(Decision::Stop(StopReason::NoPlan))
        }
    }

    fn drive(v: f32) -> Decision {
        Decision::Drive(Command {
            velocity: [v, 0.0],
            action: [0.0, 0.0],
            local_goal: [1.0, 0.0],
            distance_to_goal: 2.0,
            speed: v,
            min_clearance: 1.0,
            escaping: false,
        })
    }

    fn path() -> msgs::Path {
        msgs::Path { poses: vec![msgs::PoseStamped::default()], ..Default::default() }
    }

    const LIM: GoalLimits =
        GoalLimits { failure_tolerance: 0.3, goal_timeout: 0.0, progress_timeout: 0.0, progress_distance: 0.25 };

    #[test]
    fn topic_mode_drives_then_stops_once_at_goal() {
        let mut p = Scripted { next: Some(drive(0.3)), ..Default::default() };
        let mut c = Controller::<u32>::new(LIM);
        assert_eq!(c.tick(&mut p, 0.0).cmd_vel, None, "idle publishes nothing");
        c.on_plan_topic(&mut p, path());
        assert_eq!(c.tick(&mut p, 0.1).cmd_vel, Some([0.3, 0.0]));
        p.next = Some(Decision::Stop(StopReason::GoalReached));
        let o = c.tick(&mut p, 0.2);
        assert_eq!(o.cmd_vel, Some([0.0, 0.0]));
        assert!(o.log.unwrap().contains("stopped"));
        assert!(!c.is_active());
        assert_eq!(c.tick(&mut p, 0.3).cmd_vel, None, "after the stop the node goes silent");
    }

    #[test]
    fn stale_scan_stops_every_tick_and_aborts_goal_after_tolerance() {
        let mut p = Scripted { next: Some(Decision::Stop(StopReason::StaleScan(0.5))), ..Default::default() };
        let mut c = Controller::<u32>::new(LIM);
        assert!(c.on_new_goal(&mut p, 7, path(), 0.0).is_empty());
        let o1 = c.tick(&mut p, 0.1);
        assert_eq!(o1.cmd_vel, Some([0.0, 0.0]));
        assert!(o1.finished.is_none() && o1.log.is_some());
        p.next = Some(Decision::Stop(StopReason::StaleScan(0.6)));
        let o2 = c.tick(&mut p, 0.2);
        assert_eq!(o2.cmd_vel, Some([0.0, 0.0]));
        assert!(o2.log.is_none(), "the same fault (with a growing age) is logged once");
        let o3 = c.tick(&mut p, 0.45);
        let f = o3.finished.unwrap();
        assert_eq!(f.goal, 7);
        assert!(matches!(f.end, GoalEnd::Aborted { code: FollowPathResult::NO_VALID_CONTROL, .. }));
    }

    #[test]
    fn tf_fault_maps_to_tf_error_and_goal_success() {
        let mut p =
            Scripted { next: Some(Decision::Stop(StopReason::Tf("no map->odom".into()))), ..Default::default() };
        let mut c = Controller::<u32>::new(GoalLimits { failure_tolerance: 0.0, ..LIM });
        c.on_new_goal(&mut p, 1, path(), 0.0);
        let f = c.tick(&mut p, 0.1).finished.unwrap();
        assert!(matches!(f.end, GoalEnd::Aborted { code: FollowPathResult::TF_ERROR, .. }));
        c.on_new_goal(&mut p, 2, path(), 1.0);
        p.next = Some(Decision::Stop(StopReason::GoalReached));
        let o = c.tick(&mut p, 1.1);
        assert_eq!(o.finished, Some(Finished { goal: 2, end: GoalEnd::Succeeded }));
        assert_eq!(o.cmd_vel, Some([0.0, 0.0]));
    }

    #[test]
    fn preempt_cancel_invalid_path_and_timeout() {
        let mut p = Scripted { next: Some(drive(0.2)), ..Default::default() };
        let mut c = Controller::<u32>::new(GoalLimits { goal_timeout: 5.0, ..LIM });
        c.on_new_goal(&mut p, 1, path(), 0.0);
        let ended = c.on_new_goal(&mut p, 2, path(), 0.5);
        assert_eq!(ended.len(), 1);
        assert_eq!(ended[0].goal, 1);
        assert_eq!(c.active_goal(), Some(2));
        // A topic path does not steal the robot from the action.
        assert!(c.on_plan_topic(&mut p, path()).is_some());
        assert!(c.on_plan_topic(&mut p, path()).is_none(), "said once per goal");
        assert_eq!(c.active_goal(), Some(2));
        assert_eq!(c.on_cancel(&mut p, 1), None, "cancel of a finished goal changes nothing");
        assert_eq!(c.on_cancel(&mut p, 2).unwrap().end, GoalEnd::Canceled);
        assert_eq!(c.tick(&mut p, 0.6).cmd_vel, Some([0.0, 0.0]), "cancel publishes a stop");
        p.reject = true;
        let ended = c.on_new_goal(&mut p, 3, path(), 1.0);
        assert!(matches!(ended[0].end, GoalEnd::Aborted { code: FollowPathResult::INVALID_PATH, .. }));
        p.reject = false;
        c.on_new_goal(&mut p, 4, path(), 1.0);
        assert!(c.tick(&mut p, 2.0).finished.is_none());
        let o = c.tick(&mut p, 6.5);
        assert!(matches!(
            o.finished.unwrap().end,
            GoalEnd::Aborted { code: FollowPathResult::CONTROLLER_TIMED_OUT, .. }
        ));
        assert_eq!(o.cmd_vel, Some([0.0, 0.0]), "a timed-out goal stops the robot in the same tick");
    }

    fn drive_at(distance: f64) -> Decision {
        match drive(0.3) {
            Decision::Drive(c) => Decision::Drive(Command { distance_to_goal: distance, ..c }),
            d => d,
        }
    }

    #[test]
    fn no_progress_aborts_with_failed_to_make_progress() {
        let lim = GoalLimits { progress_timeout: 5.0, progress_distance: 0.25, ..LIM };
        let mut p = Scripted { next: Some(drive_at(2.0)), ..Default::default() };
        let mut c = Controller::<u32>::new(lim);
        c.on_new_goal(&mut p, 1, path(), 0.0);
        // Closing in by 0.1 m per second: progress (0.25 m) every 2.5 s, never aborted.
        for i in 0..12 {
            p.next = Some(drive_at(2.0 - 0.1 * f64::from(i)));
            assert!(c.tick(&mut p, f64::from(i)).finished.is_none(), "aborted at {i} s despite progress");
        }
        // Stuck at 0.9 m (the last checkpoint: 1.1 m at 9 s): aborted once more than 5 s pass without progress.
        p.next = Some(drive_at(0.9));
        assert!(c.tick(&mut p, 13.0).finished.is_none());
        assert!(c.tick(&mut p, 14.0).finished.is_none());
        let o = c.tick(&mut p, 14.5);
        let end = o.finished.expect("no progress for 5.5 s").end;
        assert!(matches!(end, GoalEnd::Aborted { code: FollowPathResult::FAILED_TO_MAKE_PROGRESS, .. }), "{end:?}");
        assert_eq!(o.cmd_vel, Some([0.0, 0.0]), "the abort stops the robot in the same tick");
        // A stop (here a stale scan) restarts the clock: progress is measured while driving.
        c.on_new_goal(&mut p, 2, path(), 20.0);
        assert!(c.tick(&mut p, 20.0).finished.is_none());
        p.next = Some(Decision::Stop(StopReason::StaleScan(0.25)));
        assert!(c.tick(&mut p, 24.0).finished.is_none());
        p.next = Some(drive_at(0.9));
        assert!(c.tick(&mut p, 26.0).finished.is_none(), "the clock restarted at 26 s");
        // Off (0): never aborted for lack of progress.
        let mut c = Controller::<u32>::new(LIM);
        c.on_new_goal(&mut p, 3, path(), 0.0);
        assert!(c.tick(&mut p, 0.0).finished.is_none() && c.tick(&mut p, 1000.0).finished.is_none());
    }

    #[test]
    fn non_finite_command_becomes_zero() {
        let mut p = Scripted { next: Some(drive(f32::NAN)), ..Default::default() };
        let mut c = Controller::<u32>::new(LIM);
        c.on_plan_topic(&mut p, path());
        assert_eq!(c.tick(&mut p, 0.1).cmd_vel, Some([0.0, 0.0]));
    }
}
