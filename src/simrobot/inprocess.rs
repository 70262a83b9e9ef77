//! The in-process reference of the DDS loop: the same robot, the same messages and the node's own control
//! logic ([`Controller`] around the planner), called directly instead of over DDS.
//!
//! The sequence of calls is the one the node makes when [`super::dds`] drives it in lock-step: a new goal
//! per episode (a `follow_path` goal, a path on `/plan` or a pose on `/goal_pose`, as [`GoalSource`] says),
//! then per step `/tf`, `/odom`, `/scan` and one control tick at the step's sim time, and at the end a cancel
//! (action) or an empty `/plan` followed by one more tick on the last sensors (topics). One planner and one
//! controller serve all jobs in order, as one node does. So any difference between this and the DDS run is
//! the transport's doing, and a difference between this and `dfps-nav eval` is the deployment stack's
//! (global plan and look-ahead goal instead of the true goal, the 360-beam scan binned to 180 beams, the base
//! controller).

use super::robot::{EpisodeRun, RobotError, SimRobot, SimRobotConfig};
use super::{GoalSource, Job, SimClock};
use crate::node::control::{Controller, GoalLimits};
use crate::node::planner_api::PlannerCore;
use crate::sim::SimConfig;

/// Run `jobs` with `planner` in the loop, each goal given as `goal` says.
pub fn run_episodes<P: PlannerCore>(
    planner: &mut P,
    limits: GoalLimits,
    goal: GoalSource,
    sim: &SimConfig,
    robot_cfg: &SimRobotConfig,
    jobs: &[Job],
    mut on_episode: impl FnMut(&EpisodeRun),
) -> Result<Vec<EpisodeRun>, RobotError> {
    let mut ctl = Controller::<u64>::new(limits);
    let mut clock = SimClock::new(sim.contract.dt);
    let mut runs = Vec::with_capacity(jobs.len());
    for (key, job) in jobs.iter().enumerate() {
        let key = key as u64;
        let mut robot = SimRobot::new(sim, robot_cfg, job.scenario, job.seed, job.episode)?;
        if key == 0 {
            planner.on_tf(&robot.tf_static(), true);
        }
        match goal {
            GoalSource::FollowPath => {
                ctl.on_new_goal(planner, key, robot.plan(clock.now()), clock.last_seconds());
            }
            GoalSource::PlanTopic => {
                ctl.on_plan_topic(planner, robot.plan(clock.now()));
            }
            GoalSource::GoalPose => {
                ctl.on_goal_pose(planner, robot.goal_pose(clock.now()));
            }
        }
        while !robot.done() {
            let now = feed_step(planner, &robot, &clock);
            // No command (the goal ended and the node went quiet): the robot stands still.
            let cmd = ctl.tick(planner, now).cmd_vel.unwrap_or([0.0, 0.0]);
            robot.apply([cmd[0] as f64, cmd[1] as f64]);
            clock.advance();
        }
        if goal.is_topic() {
            // The DDS loop's end of a topic goal: an empty path, then the sensors once more and a tick (the
            // node's stop), on a step of its own so no later command can carry this stamp.
            ctl.on_plan_topic(planner, super::empty_plan(clock.now()));
            let now = feed_step(planner, &robot, &clock);
            ctl.tick(planner, now);
            clock.advance();
        } else if ctl.on_cancel(planner, key).is_some() {
            ctl.tick(planner, clock.last_seconds());
        }
        let run = robot.finish().expect("the episode ended");
        on_episode(&run);
        runs.push(run);
    }
    Ok(runs)
}

/// The current step's `/tf`, `/odom` and `/scan` into the planner, as the DDS loop publishes them; returns
/// the step's sim time in seconds, the time of its control tick.
fn feed_step<P: PlannerCore>(planner: &mut P, robot: &SimRobot, clock: &SimClock) -> f64 {
    let (stamp, now) = (clock.now(), clock.seconds());
    planner.on_tf(&robot.tf(stamp), false);
    planner.on_odom(&robot.odom(stamp), now);
    planner.on_scan(&robot.scan(stamp), now);
    now
}
