//! The sim-robot on DDS: publishes what a robot's drivers publish, sends each episode's global plan as a
//! `follow_path` goal (as Nav2's bt_navigator does) and applies the `cmd_vel` it gets back. It can give the
//! goal on a topic instead ([`GoalSource`]): the plan on `/plan`, or the goal alone on `/goal_pose`.
//!
//! **Lock-step on sim time.** Step `k` publishes `/tf`, `/odom`, `/scan` stamped `t_k`, then `/clock = t_k`,
//! and waits for the `cmd_vel` computed for it before simulating 0.1 s. With `TwistStamped` commands the
//! step's command is recognised by its stamp (the node stamps with its ROS time, which is `t_k`), so a late
//! or duplicate command can never be applied to the wrong step; with plain `Twist` the first command after
//! the clock is taken. A node whose control steps follow `/clock` (`RunOptions::tick_on_clock`, used by
//! `dfps-nav demo`) answers each step at once and the loop runs as fast as DDS allows; a standard node on its
//! 10 Hz wall timer answers at its next tick, so the loop runs in real time. Either way every simulated step
//! gets exactly one command, computed from that step's sensors.
//!
//! Nothing here can hang: every wait has a timeout. A step without an answer is republished; when the goal
//! has ended on the node's side (it stopped commanding), the robot stands still until the episode ends.
//!
//! **Topic goals** have no status to ask and no cancel. An episode's goal is published while the node is
//! idle and silent, so until it arrives the first step goes unanswered and is republished: no step is
//! commanded under the previous goal. After the first command, silence means the node has stopped (goal
//! reached or given up). The episode ends with an empty `/plan`; then its last sensors are published at one
//! more sim-time step until the node has sent its stop and gone quiet.

use super::robot::{EpisodeRun, RobotError, SimRobot, SimRobotConfig};
use super::{GoalSource, Job, SimClock};
use crate::node::dds_env::DdsEnv;
use crate::node::dds_watch::DdsWatch;
use crate::node::harness::{publisher, qos, subscription};
use crate::node::run::{Clock, NodeError};
use crate::node::{qos as node_qos, Wire};
use crate::sim::{Scenario, SimConfig};
use futures::StreamExt;
use msg_bridge::msgs::{self, Time};
use ros2_client::action::{ActionClient, GoalId, GoalStatusEnum};
use ros2_client::{ActionTypeName, Name, Node, NodeName, NodeOptions};
use std::cell::{Cell, RefCell};
use std::rc::Rc;
use std::time::{Duration, Instant};
use tokio::sync::mpsc;

/// Topics and timeouts of the DDS loop.
#[derive(Debug, Clone)]
pub struct DdsOptions {
    /// Domain and discovery range.
    pub dds: DdsEnv,
    /// `cmd_vel` is `geometry_msgs/TwistStamped` (node parameter `enable_stamped_cmd_vel: true`); else `Twist`.
    pub stamped_cmd_vel: bool,
    /// How long to wait for a step's command before republishing the step.
    pub step_timeout: Duration,
    /// Republications of one step before giving up with [`SimRobotError::NoCommand`].
    pub max_retries: u32,
    /// How long to wait for the node's `follow_path` server and subscriptions.
    pub discovery_timeout: Duration,
    /// Name of this ROS node.
    pub node_name: String,
    /// How each episode's goal is given.
    pub goal: GoalSource,
}

impl DdsOptions {
    /// Defaults for `dds`: stamped commands, 0.5 s per step (a 10 Hz node answers within 0.1 s), 10 retries,
    /// 30 s of discovery.
    pub fn new(dds: DdsEnv) -> Self {
        Self {
            dds,
            stamped_cmd_vel: true,
            step_timeout: Duration::from_millis(500),
            max_retries: 10,
            discovery_timeout: Duration::from_secs(30),
            node_name: "dfps_nav_sim_robot".into(),
            goal: GoalSource::FollowPath,
        }
    }
}

/// Why the DDS loop stopped.
#[derive(Debug, thiserror::Error)]
pub enum SimRobotError {
    /// An episode could not be set up.
    #[error(transparent)]
    Robot(#[from] RobotError),
    /// A DDS entity could not be created.
    #[error(transparent)]
    Node(#[from] NodeError),
    /// No node answered.
    #[error(
        "no local planner found on domain {domain} within {waited_s:.0} s ({what}); start one, e.g. `dfps-nav node \
         --ros-args -p use_sim_time:=true -p enable_stamped_cmd_vel:=true -p xy_goal_tolerance:=0.04`, on the same \
         ROS_DOMAIN_ID and ROS_LOCALHOST_ONLY"
    )]
    NoNode {
        /// DDS domain.
        domain: u16,
        /// Seconds waited.
        waited_s: f64,
        /// What was missing.
        what: String,
    },
    /// The node refused or failed a goal request.
    #[error("follow_path goal for {scenario} episode {episode}: {why}")]
    Goal {
        /// Scenario.
        scenario: Scenario,
        /// Episode index.
        episode: u64,
        /// What went wrong.
        why: String,
    },
    /// RustDDS's threads in this process ended (the process was stopped and continued), so whatever failed
    /// next failed for that reason.
    #[error(
        "this process's DDS {threads} ended, so the sim-robot could neither publish nor hear the node (RustDDS \
         ends them when a process is stopped and continued: Ctrl-Z then fg, kill -STOP and -CONT, a debugger or \
         strace attaching); run the sim-robot again and leave it running. What failed then: {cause}"
    )]
    DdsEnded {
        /// Which of its threads ended.
        threads: String,
        /// The error that followed.
        cause: String,
    },
    /// The node stopped answering while its goal was active.
    #[error(
        "no cmd_vel for step {step} of {scenario} episode {episode} within {waited_s:.1} s although the goal is \
         active: is the node running with use_sim_time:=true{stamped}?"
    )]
    NoCommand {
        /// Scenario.
        scenario: Scenario,
        /// Episode index.
        episode: u64,
        /// Step within the episode.
        step: u32,
        /// Seconds waited.
        waited_s: f64,
        /// Hint about the command type.
        stamped: &'static str,
    },
}

/// What a DDS run produced.
#[derive(Debug, Clone)]
pub struct DdsRun {
    /// The episodes, in job order.
    pub runs: Vec<EpisodeRun>,
    /// Every `cmd_vel` received (applied or not).
    pub commands_received: u64,
    /// The fastest of them, m/s.
    pub max_cmd_speed: f64,
    /// Steps that had to be republished because no command came in time.
    pub republished_steps: u64,
    /// Episodes whose goal the node ended before the simulator did (the robot then stood still); with a
    /// node `xy_goal_tolerance` below the simulator's success radius this only happens on a node-side failure.
    pub goals_ended_by_node: u64,
}

type Goal = Wire<msgs::FollowPathGoal>;
type GoalResult = Wire<msgs::FollowPathResult>;
type Feedback = Wire<msgs::FollowPathFeedback>;

fn create<T>(what: &str, r: Result<T, impl std::fmt::Debug>) -> Result<T, NodeError> {
    r.map_err(|e| NodeError::Create { what: what.to_string(), reason: format!("{e:?}") })
}

/// A received command: its stamp (stamped commands only) and its planar velocity.
type Received = (Option<i64>, [f64; 2]);

/// How many writers a command reader has matched.
type PublisherCount = Box<dyn Fn(&Node) -> usize>;

/// Run `jobs` over DDS against whatever local planner serves `follow_path` on the domain. Must be called
/// inside a `tokio::task::LocalSet` on a current-thread runtime (see `node::run::block_on_local`).
pub async fn run_episodes(
    opts: &DdsOptions,
    sim: &SimConfig,
    robot_cfg: &SimRobotConfig,
    jobs: &[Job],
    mut on_episode: impl FnMut(&EpisodeRun),
) -> Result<DdsRun, SimRobotError> {
    // RustDDS's threads end for good when the process is stopped and continued; the sim-robot cannot go on
    // without them, but it can say why it failed (see `node::dds_watch`).
    let (ctx, watch) = DdsWatch::around(|| opts.dds.context());
    let ctx = ctx.map_err(NodeError::from)?;
    let name = NodeName::new("/", &opts.node_name)
        .map_err(|e| NodeError::Name { name: opts.node_name.clone(), reason: format!("{e:?}") })?;
    let mut node = create("the sim-robot node", ctx.new_node(name, NodeOptions::new().enable_rosout(false)))?;
    let spinner = create("the sim-robot spinner", node.spinner())?;
    // The side tasks hold DDS entities; they are ended before the participant goes (see `stop`).
    let mut tasks = vec![tokio::task::spawn_local(async move {
        let _ = spinner.spin().await;
    })];

    // What a robot's drivers publish, with their usual QoS: SensorDataQoS scans, reliable odometry and TF,
    // latched static TF; the simulator's clock and the planner's path as Gazebo and Nav2 publish them.
    let scan_pub = publisher::<msgs::LaserScan>(&mut node, "/scan", qos(false, false, 5))?;
    let odom_pub = publisher::<msgs::Odometry>(&mut node, "/odom", qos(true, false, 10))?;
    let tf_pub = publisher::<msgs::TFMessage>(&mut node, "/tf", qos(true, false, 100))?;
    let tf_static_pub = publisher::<msgs::TFMessage>(&mut node, "/tf_static", qos(true, true, 1))?;
    let clock_pub = publisher::<Clock>(&mut node, "/clock", qos(true, false, 1))?;
    let plan_pub = publisher::<msgs::Path>(&mut node, "/plan", qos(true, false, 1))?;
    // RViz's "2D Goal Pose" publisher: reliable, volatile.
    let goal_pose_pub = match opts.goal {
        GoalSource::GoalPose => Some(publisher::<msgs::PoseStamped>(&mut node, "/goal_pose", qos(true, false, 5))?),
        _ => None,
    };

    // Commands: a base controller's reliable reader; every sample goes to the step loop.
    let (cmd_tx, mut cmd_rx) = mpsc::unbounded_channel::<Received>();
    let max_speed = Rc::new(Cell::new(0.0f64));
    let received = Rc::new(Cell::new(0u64));
    let cmd_counts: PublisherCount = if opts.stamped_cmd_vel {
        let read = |t: &msgs::TwistStamped| (Some(t.header.stamp.to_nanos()), [t.twist.linear.x, t.twist.linear.y]);
        command_reader(&mut node, &mut tasks, read, &cmd_tx, &max_speed, &received)?
    } else {
        let read = |t: &msgs::Twist| (None, [t.linear.x, t.linear.y]);
        command_reader(&mut node, &mut tasks, read, &cmd_tx, &max_speed, &received)?
    };
    drop(cmd_tx);

    let action_name = create("the follow_path name", Name::parse("/follow_path"))?;
    let client: Rc<ActionClient<Goal, GoalResult, Feedback>> = Rc::new(create(
        "the follow_path action client",
        node.create_action_client::<Goal, GoalResult, Feedback>(
            opts.dds.service_mapping,
            &action_name,
            &ActionTypeName::new("nav2_msgs", "FollowPath"),
            node_qos::action_client(),
        ),
    )?);
    // The latest status of every goal, from the server's status topic.
    let statuses: Rc<RefCell<Vec<(GoalId, GoalStatusEnum)>>> = Rc::new(RefCell::new(Vec::new()));
    {
        let (c, st) = (Rc::clone(&client), Rc::clone(&statuses));
        tasks.push(tokio::task::spawn_local(async move {
            let s = c.all_statuses_stream();
            futures::pin_mut!(s);
            while let Some(r) = s.next().await {
                if let Ok(gsa) = r {
                    let mut st = st.borrow_mut();
                    for g in gsa.status_list {
                        match st.iter_mut().find(|(id, _)| *id == g.goal_info.goal_id) {
                            Some(e) => e.1 = g.status,
                            None => st.push((g.goal_info.goal_id, g.status)),
                        }
                    }
                    let excess = st.len().saturating_sub(64);
                    st.drain(..excess);
                }
            }
        }));
    }
    let status_of = |id: GoalId| statuses.borrow().iter().find(|(g, _)| *g == id).map(|(_, s)| *s);

    let result = async {
        // Discovery: the action server, and a matched reader for every topic the node needs each step.
        let domain = opts.dds.domain_id;
        let t0 = Instant::now();
        let no_node =
            |what: &str| SimRobotError::NoNode { domain, waited_s: t0.elapsed().as_secs_f64(), what: what.to_string() };
        // ros2-client's wait_for_service learns of matches through a small event queue that drops events in
        // a discovery burst; each new call also checks the match table, so poll it with short waits.
        let short = Duration::from_millis(100);
        let topic = opts.goal.is_topic();
        // Topic goals need no action server.
        let mut found = topic;
        while !found {
            found = tokio::time::timeout(short, client.goal_client().wait_for_service(&node)).await.is_ok()
                && tokio::time::timeout(short, client.result_client().wait_for_service(&node)).await.is_ok()
                && tokio::time::timeout(short, client.cancel_client().wait_for_service(&node)).await.is_ok();
            if !found && t0.elapsed() > opts.discovery_timeout {
                return Err(no_node("no follow_path action server"));
            }
        }
        loop {
            let missing: Vec<&str> = [
                ("a /scan reader", scan_pub.get_subscription_count(&node)),
                ("an /odom reader", odom_pub.get_subscription_count(&node)),
                ("a /tf reader", tf_pub.get_subscription_count(&node)),
                // Without it the node could see step 0 before the laser's mount, stop for a missing frame
                // and fall one step behind the in-process run (transient local would deliver it, but late).
                ("a /tf_static reader", tf_static_pub.get_subscription_count(&node)),
                ("a /clock reader (use_sim_time)", clock_pub.get_subscription_count(&node)),
                ("a /cmd_vel writer of the expected type", cmd_counts(&node)),
                ("a /plan reader", if topic { plan_pub.get_subscription_count(&node) } else { 1 }),
                (
                    "a /goal_pose reader (start the node with -p accept_goal_pose:=true)",
                    goal_pose_pub.as_ref().map_or(1, |p| p.get_subscription_count(&node)),
                ),
            ]
            .into_iter()
            .filter(|(_, n)| *n == 0)
            .map(|(t, _)| t)
            .collect();
            if missing.is_empty() {
                break;
            }
            if t0.elapsed() > opts.discovery_timeout {
                return Err(no_node(&format!("missing {}", missing.join(", "))));
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }

        let mut clock = SimClock::new(sim.contract.dt);
        // One step on the wire: the robot's sensors stamped `stamp`, then the clock that lets the node act.
        let publish_step = |robot: &SimRobot, stamp: Time| {
            let _ = tf_pub.publish(Wire(robot.tf(stamp)));
            let _ = odom_pub.publish(Wire(robot.odom(stamp)));
            let _ = scan_pub.publish(Wire(robot.scan(stamp)));
            let _ = clock_pub.publish(Wire(Clock { clock: stamp }));
        };
        let stamped_hint = if opts.stamped_cmd_vel { " and enable_stamped_cmd_vel:=true" } else { "" };
        let mut runs = Vec::with_capacity(jobs.len());
        let mut republished = 0u64;
        let mut ended_by_node = 0u64;
        let mut sent_static = false;
        for job in jobs {
            let mut robot = SimRobot::new(sim, robot_cfg, job.scenario, job.seed, job.episode)?;
            if !sent_static {
                // Transient local: the node receives it whenever it (re)joins.
                let _ = tf_static_pub.publish(Wire(robot.tf_static()));
                sent_static = true;
            }
            let goal_err = |why: String| SimRobotError::Goal { scenario: job.scenario, episode: job.episode, why };
            let path = robot.plan(clock.now());
            let goal_id = match opts.goal {
                GoalSource::FollowPath => {
                    let _ = plan_pub.publish(Wire(path.clone()));
                    let goal = Wire(msgs::FollowPathGoal { path, ..Default::default() });
                    let (goal_id, resp) = tokio::time::timeout(Duration::from_secs(10), client.async_send_goal(goal))
                        .await
                        .map_err(|_| goal_err("no answer to the goal request within 10 s".into()))?
                        .map_err(|e| goal_err(format!("{e:?}")))?;
                    if !resp.accepted {
                        return Err(goal_err("rejected by the local planner".into()));
                    }
                    // The node hands an accepted goal to its control loop before it reports it executing;
                    // waiting for that status makes sure the first step is controlled under this goal.
                    let t_exec = Instant::now();
                    while status_of(goal_id)
                        .is_none_or(|s| matches!(s, GoalStatusEnum::Unknown | GoalStatusEnum::Accepted))
                        && t_exec.elapsed() < Duration::from_secs(2)
                    {
                        tokio::time::sleep(Duration::from_millis(1)).await;
                    }
                    Some(goal_id)
                }
                GoalSource::PlanTopic => {
                    let _ = plan_pub.publish(Wire(path));
                    None
                }
                GoalSource::GoalPose => {
                    if let Some(p) = &goal_pose_pub {
                        let _ = p.publish(Wire(robot.goal_pose(clock.now())));
                    }
                    None
                }
            };

            let mut goal_over = false;
            let mut commanded = false;
            let mut retries = 0u32;
            while !robot.done() {
                let stamp = clock.now();
                // Commands left over from before this step (the stop after a cancel, a duplicate) never apply.
                while cmd_rx.try_recv().is_ok() {}
                publish_step(&robot, stamp);
                let cmd = if goal_over {
                    Some([0.0, 0.0])
                } else {
                    wait_command(&mut cmd_rx, stamp, opts.stamped_cmd_vel, opts.step_timeout).await
                };
                match cmd {
                    Some(v) => {
                        robot.apply(v);
                        clock.advance();
                        retries = 0;
                        commanded = true;
                    }
                    None => {
                        let active = match goal_id {
                            Some(id) => status_of(id).is_none_or(|s| {
                                matches!(
                                    s,
                                    GoalStatusEnum::Accepted | GoalStatusEnum::Executing | GoalStatusEnum::Unknown
                                )
                            }),
                            // A topic goal: silence before the first command is the goal still on its way.
                            None => !commanded,
                        };
                        if !active {
                            // The node ended the goal and went quiet: a robot without commands stands still.
                            goal_over = true;
                            ended_by_node += 1;
                            continue;
                        }
                        retries += 1;
                        republished += 1;
                        if retries > opts.max_retries {
                            return Err(SimRobotError::NoCommand {
                                scenario: job.scenario,
                                episode: job.episode,
                                step: robot.steps(),
                                waited_s: opts.step_timeout.as_secs_f64() * retries as f64,
                                stamped: stamped_hint,
                            });
                        }
                    }
                }
            }
            match goal_id {
                // End the goal as bt_navigator would, and collect its result (the node delivers results one
                // at a time and waits for the request).
                Some(id) => {
                    if !goal_over {
                        let _ = tokio::time::timeout(
                            Duration::from_secs(5),
                            client.async_cancel_goal(id, ros2_client::builtin_interfaces::Time::ZERO),
                        )
                        .await;
                    }
                    let _ = tokio::time::timeout(Duration::from_secs(5), client.async_request_result(id)).await;
                }
                // A topic goal: clear it, and step on the last sensors until the node is quiet (it has sent
                // its stop), so that the next goal finds it idle.
                None => {
                    let _ = plan_pub.publish(Wire(super::empty_plan(clock.now())));
                    let quiet = opts.step_timeout.min(Duration::from_millis(200));
                    let stamp = clock.now();
                    let mut tries = 0u32;
                    loop {
                        while cmd_rx.try_recv().is_ok() {}
                        publish_step(&robot, stamp);
                        if wait_command(&mut cmd_rx, stamp, false, quiet).await.is_none() {
                            break;
                        }
                        tries += 1;
                        if tries > opts.max_retries {
                            return Err(goal_err(format!(
                                "the node still commands {} s after an empty /plan; a node in topic mode \
                                 must stop on an empty path",
                                (quiet.as_secs_f64() * tries as f64).round()
                            )));
                        }
                    }
                    clock.advance();
                }
            }
            let run = robot.finish().expect("the episode ended");
            on_episode(&run);
            runs.push(run);
        }
        Ok::<_, SimRobotError>(DdsRun {
            runs,
            commands_received: received.get(),
            max_cmd_speed: max_speed.get(),
            republished_steps: republished,
            goals_ended_by_node: ended_by_node,
        })
    }
    .await;
    end_side_tasks(tasks, watch.as_ref(), result).await
}

/// End a robot's side tasks (and the DDS entities they hold) while its participant is still alive, then
/// name the DDS threads that died if the run failed: the sim-robot's and the soak's shared shutdown.
pub(super) async fn end_side_tasks<T>(
    tasks: Vec<tokio::task::JoinHandle<()>>,
    watch: Option<&DdsWatch>,
    result: Result<T, SimRobotError>,
) -> Result<T, SimRobotError> {
    for t in &tasks {
        t.abort();
    }
    for t in tasks {
        let _ = t.await;
    }
    match (result, watch.map(DdsWatch::dead)) {
        (Err(e), Some(dead)) if !dead.is_empty() => {
            Err(SimRobotError::DdsEnded { threads: dead.join(" and "), cause: e.to_string() })
        }
        (result, _) => result,
    }
}

/// A base controller's reliable `/cmd_vel` reader of type `T`: a task hands every sample, as `read` makes
/// it a [`Received`], to `tx` and keeps the count and the fastest speed; returns the reader's publisher count.
fn command_reader<T>(
    node: &mut Node,
    tasks: &mut Vec<tokio::task::JoinHandle<()>>,
    read: impl Fn(&T) -> Received + 'static,
    tx: &mpsc::UnboundedSender<Received>,
    max_speed: &Rc<Cell<f64>>,
    received: &Rc<Cell<u64>>,
) -> Result<PublisherCount, NodeError>
where
    T: msg_bridge::msgs::RosMessage + 'static,
    Wire<T>: serde::de::DeserializeOwned,
{
    let sub = Rc::new(subscription::<T>(node, "/cmd_vel", qos(true, false, 10))?);
    let s2 = Rc::clone(&sub);
    let (tx, ms, n) = (tx.clone(), Rc::clone(max_speed), Rc::clone(received));
    tasks.push(tokio::task::spawn_local(async move {
        let s = s2.async_stream();
        futures::pin_mut!(s);
        while let Some(r) = s.next().await {
            if let Ok((Wire(t), _)) = r {
                let (stamp, v) = read(&t);
                ms.set(ms.get().max(v[0].hypot(v[1])));
                n.set(n.get() + 1);
                let _ = tx.send((stamp, v));
            }
        }
    }));
    Ok(Box::new(move |node: &Node| sub.get_publisher_count(node)))
}

/// The command for the step stamped `stamp`, or `None` after `timeout`.
async fn wait_command(
    rx: &mut mpsc::UnboundedReceiver<Received>,
    stamp: Time,
    stamped: bool,
    timeout: Duration,
) -> Option<[f64; 2]> {
    let end = tokio::time::Instant::now() + timeout;
    loop {
        let (st, v) = tokio::time::timeout_at(end, rx.recv()).await.ok()??;
        // The node's stamp is its ROS time, `t_k` as f64 seconds converted back: within a microsecond.
        if !stamped || st.is_some_and(|s| (s - stamp.to_nanos()).abs() < 1_000) {
            return Some(v);
        }
    }
}
