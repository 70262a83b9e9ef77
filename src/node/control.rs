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

/// The controller's state for `/diagnostics` (see [`Controller::health`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Health<'a> {
    /// `idle`, `topic` (a path on `plan` or `goal_pose`) or `follow_path` (an action goal).
    pub mode: &'static str,
    /// `starting` (no tick yet), `idle`, `driving`, `escaping`, `gave_up` (a topic path abandoned at a
    /// limit) or a stop reason's [`StopReason::label`] (`stale_scan`, `tf_error`, …).
    pub state: &'a str,
    /// The line logged when the state last changed.
    pub message: &'a str,
    /// The last tick stopped for a fault ([`StopReason::is_fault`]).
    pub fault: bool,
    /// The last tick's command, when it drove.
    pub drive: Option<DriveSummary>,
}

/// [`Health::state`] of a topic-mode path given up at `goal_timeout` or `progress_timeout`.
pub const GAVE_UP: &str = "gave_up";

/// What a driving tick commanded.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveSummary {
    /// Commanded speed, m/s.
    pub speed: f32,
    /// Remaining path length, m.
    pub distance_to_goal: f64,
    /// Smallest range in the downsampled scan, m.
    pub min_clearance: f32,
    /// The collision guard cut the command (`planner::guard`).
    pub guard_limited: bool,
    /// The motion shield replaced the policy's action (`planner::shield`).
    pub shielded: bool,
    /// Moving obstacles the tracker reports (`planner::tracker`).
    pub moving_obstacles: usize,
}

#[derive(Debug, Clone)]
enum Mode<H> {
    /// No goal, or the last one ended.
    Idle,
    /// Following a path received on the `plan` or `goal_pose` topic.
    Topic {
        /// Where the path ends.
        goal: TopicGoal,
        /// Started at the first tick after the goal arrived (the topic callbacks have no clock).
        clock: Option<GoalClock>,
    },
    /// Executing a `follow_path` goal.
    Action {
        goal: H,
        clock: GoalClock,
        /// Since when the planner has produced no valid control (stale inputs, TF, invalid input).
        failing_since: Option<f64>,
    },
}

/// The end of a topic-mode path, so that Nav2's planner republishing a path to the same goal (about once a
/// second) keeps the goal's clocks running, and a goal given up on is not taken up again by its next replan.
#[derive(Debug, Clone, PartialEq)]
struct TopicGoal {
    frame: String,
    xy: [f64; 2],
}

impl TopicGoal {
    fn of(path: &msgs::Path) -> Self {
        let last = path.poses.last().map(|p| p.pose.position).unwrap_or_default();
        Self { frame: path.header.frame_id.clone(), xy: [last.x, last.y] }
    }

    /// Same frame and within `tolerance` m: a replan, not a new goal.
    fn same_as(&self, other: &TopicGoal, tolerance: f64) -> bool {
        self.frame == other.frame && (self.xy[0] - other.xy[0]).hypot(self.xy[1] - other.xy[1]) <= tolerance
    }
}

/// The clocks behind `goal_timeout` and `progress_timeout`, shared by action goals and topic mode.
#[derive(Debug, Clone, Copy)]
struct GoalClock {
    started: f64,
    /// The progress checkpoint `(time, distance to goal)`: reset whenever the distance has shrunk by
    /// `progress_distance`, and cleared while the robot is stopped (progress is measured while driving).
    progress: Option<(f64, f64)>,
}

impl GoalClock {
    fn new(now: f64) -> Self {
        Self { started: now, progress: None }
    }

    /// A tick that drove, `distance` m from the goal: the limit it ran into, if any, as `(error code, why)`.
    fn on_drive(&mut self, limits: &GoalLimits, distance: f64, now: f64) -> Option<(u16, String)> {
        let (t0, d0) = *self.progress.get_or_insert((now, distance));
        if distance <= d0 - limits.progress_distance {
            self.progress = Some((now, distance));
        } else if limits.progress_timeout > 0.0 && now - t0 > limits.progress_timeout {
            // Nav2's progress checker, folded into the controller it replaces: the BT then runs its recovery
            // (back up, spin, replan) instead of waiting for the goal timeout.
            return Some((
                FollowPathResult::FAILED_TO_MAKE_PROGRESS,
                format!(
                    "no progress: {distance:.2} m from the goal, {d0:.2} m {:.1} s ago (progress_distance = {} m, \
                     progress_timeout = {} s)",
                    now - t0,
                    limits.progress_distance,
                    limits.progress_timeout
                ),
            ));
        }
        self.timed_out(limits, now)
    }

    /// A tick that stopped: the progress clock restarts at the next drive; only `goal_timeout` runs on.
    fn on_stop(&mut self, limits: &GoalLimits, now: f64) -> Option<(u16, String)> {
        self.progress = None;
        self.timed_out(limits, now)
    }

    fn timed_out(&self, limits: &GoalLimits, now: f64) -> Option<(u16, String)> {
        (limits.goal_timeout > 0.0 && now - self.started > limits.goal_timeout).then(|| {
            (
                FollowPathResult::CONTROLLER_TIMED_OUT,
                format!("goal not reached within goal_timeout = {} s", limits.goal_timeout),
            )
        })
    }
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

/// The control state machine.
#[derive(Debug)]
pub struct Controller<H> {
    mode: Mode<H>,
    limits: GoalLimits,
    /// A zero twist must still be published (after a stop, cancel or goal end) before going silent.
    owe_stop: bool,
    last_status: String,
    /// The line logged when `last_status` last changed (the `/diagnostics` message).
    last_message: String,
    /// The last tick's command, when it drove.
    last_drive: Option<DriveSummary>,
    /// The last tick stopped for a fault.
    last_fault: bool,
    /// The "ignoring `plan`" message was logged for the current goal.
    plan_ignored_logged: bool,
    /// The topic-mode goal last given up (`goal_timeout` / `progress_timeout`): paths to it on `plan` are
    /// ignored until another goal comes, or the same one on `goal_pose` (a person asking again).
    abandoned: Option<TopicGoal>,
}

impl<H: Copy + PartialEq + std::fmt::Debug> Controller<H> {
    /// Idle controller.
    pub fn new(limits: GoalLimits) -> Self {
        Self {
            mode: Mode::Idle,
            limits,
            owe_stop: false,
            last_status: String::new(),
            last_message: String::new(),
            last_drive: None,
            last_fault: false,
            plan_ignored_logged: false,
            abandoned: None,
        }
    }

    /// The active action goal, if any.
    pub fn active_goal(&self) -> Option<H> {
        match self.mode {
            Mode::Action { goal, .. } => Some(goal),
            _ => None,
        }
    }

    /// What the controller is doing since its last tick, for `/diagnostics`.
    pub fn health(&self) -> Health<'_> {
        Health {
            mode: match self.mode {
                Mode::Idle => "idle",
                Mode::Topic { .. } => "topic",
                Mode::Action { .. } => "follow_path",
            },
            state: if self.last_status.is_empty() { "starting" } else { &self.last_status },
            message: &self.last_message,
            fault: self.last_fault,
            drive: self.last_drive,
        }
    }

    /// Whether a plan (topic or action) is being followed.
    pub fn is_active(&self) -> bool {
        !matches!(self.mode, Mode::Idle)
    }

    /// A path arrived on the `plan` topic. Ignored while an action goal runs (the action owns the robot);
    /// an empty path clears the plan and stops the robot. A path that ends where the current one does (within
    /// `progress_distance`) is a replan: the goal's `goal_timeout` and `progress_timeout` clocks run on.
    pub fn on_plan_topic(&mut self, planner: &mut impl PlannerCore, path: msgs::Path) -> Option<String> {
        if let Some(gone) = &self.abandoned {
            if !path.poses.is_empty() && TopicGoal::of(&path).same_as(gone, self.limits.progress_distance) {
                return self.say_ignored_once(|| {
                    "ignoring `plan` to the goal given up on; send a path to another goal or a goal_pose to try again"
                        .to_string()
                });
            }
        }
        self.topic_plan(planner, path, "plan", None, true)
    }

    /// `message()` the first time a topic path is ignored for the current goal, then `None`: Nav2 republishes.
    fn say_ignored_once(&mut self, message: impl FnOnce() -> String) -> Option<String> {
        (!std::mem::replace(&mut self.plan_ignored_logged, true)).then(message)
    }

    /// A pose on `goal_pose` (with `accept_goal_pose`): drive straight toward it in topic mode, as a one-pose
    /// path (the local goal is `lookahead_distance` along the line from the robot). Ignored while a
    /// `follow_path` goal is active, like a path on `plan`. Each pose is a new goal, with fresh clocks.
    pub fn on_goal_pose(&mut self, planner: &mut impl PlannerCore, pose: msgs::PoseStamped) -> Option<String> {
        let p = pose.pose.position;
        let said = format!("goal_pose: driving straight toward ({:.2}, {:.2}) in {}", p.x, p.y, pose.header.frame_id);
        self.topic_plan(planner, msg_bridge::path::goal_as_path(pose), "goal_pose", Some(said), false)
    }

    /// Topic mode from a path on `topic`; `accepted` is what to log when it is taken. With `replan`, a path
    /// to the current goal keeps its clocks; without, every path is a fresh start (even to a goal given up).
    fn topic_plan(
        &mut self,
        planner: &mut impl PlannerCore,
        path: msgs::Path,
        topic: &str,
        accepted: Option<String>,
        replan: bool,
    ) -> Option<String> {
        if matches!(self.mode, Mode::Action { .. }) {
            // Nav2's planner republishes `plan` on every replan while bt_navigator runs the action: say it once.
            return self.say_ignored_once(|| format!("ignoring `{topic}` while a follow_path goal is active"));
        }
        let was_topic = matches!(self.mode, Mode::Topic { .. });
        if path.poses.is_empty() {
            planner.clear_plan();
            self.owe_stop |= was_topic;
            self.mode = Mode::Idle;
            return Some(format!("empty path on `{topic}`: stopping"));
        }
        let goal = TopicGoal::of(&path);
        match planner.set_plan(path) {
            Ok(()) => {
                self.abandoned = None;
                self.plan_ignored_logged = false;
                // A replan to the same goal keeps its clocks; a new goal starts them at the next tick.
                let clock = match &self.mode {
                    Mode::Topic { goal: g, clock } if replan && g.same_as(&goal, self.limits.progress_distance) => {
                        *clock
                    }
                    _ => None,
                };
                self.mode = Mode::Topic { goal, clock };
                accepted
            }
            Err(e) => {
                planner.clear_plan();
                self.owe_stop |= was_topic;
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
            Ok(()) => self.mode = Mode::Action { goal, clock: GoalClock::new(now), failing_since: None },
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
        self.last_drive = None;
        self.last_fault = false;
        if matches!(self.mode, Mode::Idle) {
            if std::mem::take(&mut self.owe_stop) {
                out.cmd_vel = Some([0.0, 0.0]);
            }
            self.status(&mut out, "idle", || "idle: waiting for a path on `plan` or a follow_path goal".into());
            return out;
        }
        let limits = self.limits;
        // The limit the goal ran into this tick, `(error code, why)`: an action goal is aborted with it, a
        // topic-mode path given up.
        let mut limit_hit = None;
        let decision = planner.step(now);
        match decision {
            Decision::Drive(cmd) => {
                let v = cmd.velocity;
                // Defence in depth: the planner clamps already; a non-finite command must never reach a motor.
                out.cmd_vel = Some(if v[0].is_finite() && v[1].is_finite() { v } else { [0.0, 0.0] });
                out.local_goal = Some(cmd.local_goal);
                self.last_drive = Some(DriveSummary {
                    speed: cmd.speed,
                    distance_to_goal: cmd.distance_to_goal,
                    min_clearance: cmd.min_clearance,
                    guard_limited: cmd.guard_limited,
                    shielded: cmd.shielded,
                    moving_obstacles: cmd.moving_obstacles,
                });
                if cmd.escaping {
                    self.status(&mut out, "escaping", || {
                        "stall escape: the robot has stayed within stall_radius for stall_time; driving the policy's \
                         own samples for escape_time"
                            .into()
                    });
                } else {
                    self.status(&mut out, "driving", || "driving".into());
                }
                let d = cmd.distance_to_goal;
                match &mut self.mode {
                    Mode::Action { goal, clock, failing_since } => {
                        *failing_since = None;
                        out.feedback = Some((*goal, d as f32, cmd.speed));
                        limit_hit = clock.on_drive(&limits, d, now);
                    }
                    Mode::Topic { clock, .. } => {
                        limit_hit = clock.get_or_insert(GoalClock::new(now)).on_drive(&limits, d, now);
                    }
                    Mode::Idle => {}
                }
            }
            Decision::Stop(reason) => {
                out.cmd_vel = Some([0.0, 0.0]);
                self.last_fault = reason.is_fault();
                // Keyed by the reason's kind, so a stale scan whose age grows every tick is logged once.
                self.status(&mut out, reason.label(), || format!("stopped: {reason}"));
                match (&mut self.mode, &reason) {
                    (Mode::Topic { .. }, StopReason::GoalReached) => {
                        planner.clear_plan();
                        self.mode = Mode::Idle;
                    }
                    (Mode::Topic { clock, .. }, _) => {
                        // Stopped for a fault: the path waits for the inputs to come back, within goal_timeout.
                        limit_hit = clock.get_or_insert(GoalClock::new(now)).on_stop(&limits, now);
                    }
                    (Mode::Action { goal, .. }, StopReason::GoalReached) => {
                        out.finished = Some(Finished { goal: *goal, end: GoalEnd::Succeeded });
                        out.feedback = Some((*goal, 0.0, 0.0));
                    }
                    (Mode::Action { goal, clock, failing_since }, r) => {
                        let since = *failing_since.get_or_insert(now);
                        let code = match r {
                            StopReason::Tf(_) => FollowPathResult::TF_ERROR,
                            StopReason::NoPlan | StopReason::InvalidPlan(_) => FollowPathResult::INVALID_PATH,
                            _ => FollowPathResult::NO_VALID_CONTROL,
                        };
                        limit_hit = clock.on_stop(&limits, now);
                        if now - since >= limits.failure_tolerance {
                            out.finished = Some(Finished {
                                goal: *goal,
                                end: GoalEnd::Aborted {
                                    code,
                                    message: format!(
                                        "no valid control for {:.2} s (failure_tolerance = {} s): {r}",
                                        now - since,
                                        limits.failure_tolerance
                                    ),
                                },
                            });
                        }
                    }
                    (Mode::Idle, _) => {}
                }
            }
        }
        if let Some((code, message)) = limit_hit {
            match std::mem::replace(&mut self.mode, Mode::Idle) {
                Mode::Action { goal, .. } => {
                    out.finished.get_or_insert(Finished { goal, end: GoalEnd::Aborted { code, message } });
                }
                Mode::Topic { goal, .. } => {
                    let line = format!(
                        "giving up the path to ({:.2}, {:.2}) in {}: {message}; stopped. Send a path to another \
                         goal, or a goal_pose, to try again",
                        goal.xy[0], goal.xy[1], goal.frame
                    );
                    self.last_message.clone_from(&line);
                    out.log = Some(line);
                    self.last_status = GAVE_UP.into();
                    self.last_drive = None;
                    self.last_fault = false;
                    self.plan_ignored_logged = false;
                    self.abandoned = Some(goal);
                    planner.clear_plan();
                    out.cmd_vel = Some([0.0, 0.0]);
                }
                Mode::Idle => {}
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
            let line = message();
            self.last_message.clone_from(&line);
            out.log = Some(line);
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
            guard_limited: false,
            shielded: false,
            moving_obstacles: 0,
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
    fn health_names_the_mode_the_state_and_the_last_command() {
        let mut p = Scripted { next: Some(drive(0.3)), ..Default::default() };
        let mut c = Controller::<u32>::new(LIM);
        assert_eq!((c.health().mode, c.health().state), ("idle", "starting"));
        c.tick(&mut p, 0.0);
        assert_eq!((c.health().mode, c.health().state, c.health().drive), ("idle", "idle", None));
        c.on_new_goal(&mut p, 3, path(), 0.0);
        c.tick(&mut p, 0.1);
        let h = c.health();
        assert_eq!((h.mode, h.state, h.message), ("follow_path", "driving", "driving"));
        assert_eq!(h.drive.map(|d| (d.speed, d.distance_to_goal)), Some((0.3, 2.0)));
        p.next = Some(Decision::Stop(StopReason::StaleOdom(0.4)));
        c.tick(&mut p, 0.2);
        let h = c.health();
        assert_eq!((h.state, h.fault, h.drive), ("stale_odom", true, None));
        assert!(h.message.contains("odometry is 0.40 s old"), "{}", h.message);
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

    fn path_to(x: f64, y: f64) -> msgs::Path {
        let mut pose = msgs::PoseStamped::default();
        pose.pose.position.x = x;
        pose.pose.position.y = y;
        let header = msgs::Header { frame_id: "map".into(), ..Default::default() };
        msgs::Path { header, poses: vec![pose] }
    }

    #[test]
    fn topic_mode_gives_up_without_progress_and_ignores_replans_to_that_goal() {
        let lim = GoalLimits { progress_timeout: 5.0, ..LIM };
        let mut p = Scripted { next: Some(drive_at(0.9)), ..Default::default() };
        let mut c = Controller::<u32>::new(lim);
        c.on_plan_topic(&mut p, path_to(1.0, 0.0));
        for t in 0..=5 {
            assert_eq!(c.tick(&mut p, f64::from(t)).cmd_vel, Some([0.3, 0.0]), "still driving at {t} s");
        }
        let o = c.tick(&mut p, 5.5);
        assert_eq!(o.cmd_vel, Some([0.0, 0.0]), "giving up stops the robot in the same tick");
        let log = o.log.expect("giving up is logged");
        assert!(log.contains("giving up the path to (1.00, 0.00) in map") && log.contains("no progress"), "{log}");
        assert!(!c.is_active() && !p.plan, "the plan is cleared");
        assert_eq!(c.tick(&mut p, 5.6).cmd_vel, None, "then silent");
        // Nav2's planner republishing the same goal (a few cm off) does not start the robot again; said once.
        let said = c.on_plan_topic(&mut p, path_to(1.02, 0.0)).expect("the ignored replan is said");
        assert!(said.contains("given up"), "{said}");
        assert_eq!(c.on_plan_topic(&mut p, path_to(1.0, 0.0)), None);
        assert!(!c.is_active());
        assert_eq!(c.tick(&mut p, 6.0).cmd_vel, None);
        // Another goal drives again, and so does the same goal asked for on goal_pose.
        c.on_plan_topic(&mut p, path_to(2.0, 0.0));
        assert!(c.is_active());
        assert_eq!(c.tick(&mut p, 7.0).cmd_vel, Some([0.3, 0.0]));
        assert!(c.tick(&mut p, 12.5).log.unwrap().contains("giving up the path to (2.00, 0.00)"));
        let mut pose = msgs::PoseStamped::default();
        pose.header.frame_id = "map".into();
        pose.pose.position.x = 2.0;
        c.on_goal_pose(&mut p, pose);
        assert!(c.is_active());
        assert_eq!(c.tick(&mut p, 13.0).cmd_vel, Some([0.3, 0.0]), "goal_pose retries a goal given up");
    }

    #[test]
    fn topic_mode_goal_timeout_runs_on_through_replans_and_restarts_for_a_new_goal() {
        let lim = GoalLimits { goal_timeout: 5.0, ..LIM };
        let mut p = Scripted { next: Some(drive(0.2)), ..Default::default() };
        let mut c = Controller::<u32>::new(lim);
        c.on_plan_topic(&mut p, path_to(1.0, 1.0));
        assert!(c.tick(&mut p, 0.0).log.is_some());
        c.on_plan_topic(&mut p, path_to(1.0, 1.0));
        // A stale scan stops the robot; the topic path waits for it (no failure_tolerance), the clock runs on.
        p.next = Some(Decision::Stop(StopReason::StaleScan(0.5)));
        assert_eq!(c.tick(&mut p, 3.0).cmd_vel, Some([0.0, 0.0]));
        assert!(c.is_active(), "a fault in topic mode stops the robot but keeps the path");
        p.next = Some(drive(0.2));
        assert_eq!(c.tick(&mut p, 4.9).cmd_vel, Some([0.2, 0.0]));
        let o = c.tick(&mut p, 5.1);
        assert_eq!(o.cmd_vel, Some([0.0, 0.0]));
        assert!(o.log.unwrap().contains("goal_timeout = 5 s"), "the replan at 0 s did not restart the clock");
        // A new goal: a fresh 5 s, started at its first tick.
        c.on_plan_topic(&mut p, path_to(-1.0, 0.0));
        assert_eq!(c.tick(&mut p, 6.0).cmd_vel, Some([0.2, 0.0]));
        assert_eq!(c.tick(&mut p, 10.9).cmd_vel, Some([0.2, 0.0]));
        assert_eq!(c.tick(&mut p, 11.1).cmd_vel, Some([0.0, 0.0]));
        assert!(!c.is_active());
        // Off (both 0, the defaults): a topic path is followed for as long as it takes.
        let mut c = Controller::<u32>::new(LIM);
        c.on_plan_topic(&mut p, path_to(1.0, 1.0));
        assert_eq!(c.tick(&mut p, 0.0).cmd_vel, Some([0.2, 0.0]));
        assert_eq!(c.tick(&mut p, 1.0e4).cmd_vel, Some([0.2, 0.0]));
    }

    #[test]
    fn non_finite_command_becomes_zero() {
        let mut p = Scripted { next: Some(drive(f32::NAN)), ..Default::default() };
        let mut c = Controller::<u32>::new(LIM);
        c.on_plan_topic(&mut p, path());
        assert_eq!(c.tick(&mut p, 0.1).cmd_vel, Some([0.0, 0.0]));
    }
}
