//! Sim-in-the-loop: the simulator as a ROS 2 robot, driven over DDS by the `local_planner` node exactly as
//! the node drives the Mecanum robot (`dfps-nav sim-robot`, `dfps-nav demo`; see `docs/sim_in_the_loop.md`).
//!
//! - [`robot`]: one evaluation episode as a robot — 360-beam `/scan`, `/odom`, `/tf`, `/tf_static`, the
//!   global `/plan` from [`crate::sim::global_plan`], and a base controller for `cmd_vel`. No DDS.
//! - [`dds`]: that robot on DDS in lock-step with the node (publish a step, wait for its `cmd_vel`).
//! - [`inprocess`]: the same loop with the node's control logic called directly — the reference the DDS run
//!   must reproduce.
//! - [`demo`]: the node and the sim-robot in one process, against `dfps-nav eval` on the same episodes.
//! - [`report`]: metrics (the eval module's), JSON and the trajectory drawing.
//! - [`faults`] and [`soak`]: the fault-injection soak, a real-time loop that breaks the node's inputs on a
//!   schedule and measures how it stops, resumes and holds its memory.

pub mod dds;
pub mod demo;
pub mod faults;
pub mod inprocess;
pub mod report;
pub mod robot;
pub mod soak;
pub mod soak_report;

pub use robot::{EpisodeRun, SimRobot, SimRobotConfig};

use crate::sim::Scenario;
use msg_bridge::msgs::Time;

/// How the sim-robot gives the node each episode's goal: the three ways the node takes one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum GoalSource {
    /// The A* plan as a `follow_path` action goal, as Nav2's bt_navigator sends it (also published on
    /// `/plan` for RViz); cancelled when the episode ends.
    #[default]
    FollowPath,
    /// The A* plan on the `/plan` topic only (the node's topic mode, e.g. Nav2's planner without a BT).
    PlanTopic,
    /// The goal alone as a `geometry_msgs/PoseStamped` on `/goal_pose`, as RViz's "2D Goal Pose" sends it;
    /// the node must run with `accept_goal_pose: true` and drives straight toward it.
    GoalPose,
}

impl GoalSource {
    /// Every source, in the order `--help` lists them.
    pub const ALL: [GoalSource; 3] = [GoalSource::FollowPath, GoalSource::PlanTopic, GoalSource::GoalPose];

    /// The command-line spelling.
    pub fn name(self) -> &'static str {
        match self {
            GoalSource::FollowPath => "follow-path",
            GoalSource::PlanTopic => "plan",
            GoalSource::GoalPose => "goal-pose",
        }
    }

    /// A topic, not the action: the episode ends with an empty path on `/plan`, and a silent node means it
    /// has stopped (there is no goal status to ask).
    pub fn is_topic(self) -> bool {
        self != GoalSource::FollowPath
    }
}

impl std::fmt::Display for GoalSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for GoalSource {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        GoalSource::ALL.into_iter().find(|g| g.name() == s).ok_or_else(|| {
            let names: Vec<&str> = GoalSource::ALL.iter().map(|g| g.name()).collect();
            format!("unknown goal source '{s}': expected one of {}", names.join(", "))
        })
    }
}

/// The empty `nav_msgs/Path` in `map` that ends a topic-mode goal (the node stops and goes idle).
pub fn empty_plan(stamp: Time) -> msg_bridge::msgs::Path {
    msg_bridge::msgs::Path { header: msg_bridge::msgs::Header::new(stamp, "map"), poses: Vec::new() }
}

/// One episode to run: episode `episode` of the evaluation set seeded `seed` (the world `dfps-nav eval
/// --seed SEED` runs as that episode).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Job {
    /// Scenario family.
    pub scenario: Scenario,
    /// Seed of the evaluation set.
    pub seed: u64,
    /// Episode index within it.
    pub episode: u64,
}

impl Job {
    /// Episodes `0..episodes` of each scenario, scenario by scenario.
    pub fn set(scenarios: &[Scenario], seed: u64, episodes: usize) -> Vec<Job> {
        scenarios
            .iter()
            .flat_map(|&scenario| (0..episodes as u64).map(move |episode| Job { scenario, seed, episode }))
            .collect()
    }
}

/// Simulation time: step `k` of a run is at `(k + 1)·dt` (the first step is not at zero: a node that has
/// not yet seen `/clock` reads time 0, and a scan it receives then must not look `dt·k` old at the first
/// control step). Integer nanoseconds, so stamps compare exactly across DDS.
#[derive(Debug, Clone, Copy)]
pub struct SimClock {
    dt_ns: i64,
    step: i64,
}

impl SimClock {
    /// A clock with period `dt` seconds, at its first step.
    pub fn new(dt: f32) -> Self {
        Self { dt_ns: (dt as f64 * 1e9).round() as i64, step: 0 }
    }

    /// The current step's time.
    pub fn now(&self) -> Time {
        Time::from_nanos((self.step + 1) * self.dt_ns)
    }

    /// The current step's time in seconds.
    pub fn seconds(&self) -> f64 {
        self.now().to_nanos() as f64 * 1e-9
    }

    /// The previous step's time in seconds (0 before the first step), what a node following `/clock` reads
    /// between steps.
    pub fn last_seconds(&self) -> f64 {
        (self.step * self.dt_ns) as f64 * 1e-9
    }

    /// Move to the next step.
    pub fn advance(&mut self) {
        self.step += 1;
    }
}
