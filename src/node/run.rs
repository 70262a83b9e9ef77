//! The async node: DDS entities, the control loop, the `follow_path` action server and shutdown.
//!
//! Everything runs on one thread (a tokio current-thread runtime with a `LocalSet`): the control loop owns
//! the planner, so no locks are needed. It wakes once per control period (a kernel timer, see
//! [`super::ticker`]), drains every input reader, steps the planner on the freshest inputs and publishes;
//! it does not wake per incoming message (that doubled the node's wake-ups and CPU time at 10 Hz). Side
//! tasks only do what may block on a remote peer: accepting goals, answering cancel requests and
//! delivering results (a result is sent only after the client asks for it).

use super::args::{self, RosArgs, RosArgsError};
use super::control::{Controller, Finished, GoalEnd, GoalLimits, Health, TickOutput};
use super::dds_env::{DdsEnv, DdsEnvError};
use super::dds_watch::DdsWatch;
use super::diagnostics::{Diagnostics, LoopCounters};
use super::param_services::{ParamServices, ParamTable};
use super::params::{NodeParams, ParamError};
use super::planner_api::PlannerCore;
use super::views::Views;
use super::{qos, Wire};
use futures::{FutureExt, StreamExt};
use log::{debug, error, info, warn};
use msg_bridge::msgs::{self, RosMessage};
use ros2_client::action::{AsyncActionServer, ExecutingGoalHandle, GoalEndStatus, GoalId};
use ros2_client::{ActionTypeName, MessageTypeName, Name, Node, NodeName, NodeOptions, ParameterValue};
use std::cell::RefCell;
use std::collections::BTreeMap;
use std::future::Future;
use std::rc::Rc;
use std::time::{Duration, Instant};
use tokio::sync::mpsc;

/// Default node name, as in `ros2 node list`.
pub const DEFAULT_NODE_NAME: &str = "dfps_nav_local_planner";

/// Why the node could not start or had to stop.
#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    /// Bad command line.
    #[error(transparent)]
    Args(#[from] RosArgsError),
    /// Bad parameter.
    #[error(transparent)]
    Param(#[from] ParamError),
    /// Bad DDS environment or participant failure.
    #[error(transparent)]
    Dds(#[from] DdsEnvError),
    /// A name (node, namespace, topic) ROS would not accept.
    #[error("invalid ROS name {name:?}: {reason}; names use letters, digits and '_', separated by '/'")]
    Name {
        /// The name.
        name: String,
        /// ros2-client's complaint.
        reason: String,
    },
    /// A DDS entity could not be created.
    #[error("cannot create {what}: {reason}")]
    Create {
        /// Which entity.
        what: String,
        /// ros2-client's error.
        reason: String,
    },
    /// The planner could not be built (model file, config).
    #[error("cannot build the planner: {0}")]
    Planner(String),
    /// The async runtime could not start.
    #[error("cannot start the async runtime: {0}")]
    Runtime(#[from] std::io::Error),
}

/// Fully qualified topic names after remapping.
#[derive(Debug, Clone, PartialEq)]
pub struct Topics {
    /// `scan`.
    pub scan: String,
    /// `odom`.
    pub odom: String,
    /// `plan`.
    pub plan: String,
    /// `/tf`.
    pub tf: String,
    /// `/tf_static`.
    pub tf_static: String,
    /// `speed_limit`.
    pub speed_limit: String,
    /// `goal_pose` (read only with `accept_goal_pose`).
    pub goal_pose: String,
    /// `cmd_vel`.
    pub cmd_vel: String,
    /// `local_goal`.
    pub local_goal: String,
    /// `/diagnostics`.
    pub diagnostics: String,
    /// The `follow_path` action.
    pub follow_path: String,
    /// `local_plan` (with `local_plan_steps` > 0).
    pub local_plan: String,
    /// `received_global_plan`.
    pub received_global_plan: String,
    /// `~/policy_scan`: `<node>/policy_scan`.
    pub policy_scan: String,
}

/// Everything the node needs to start, resolved from the command line, params files and environment.
#[derive(Debug, Clone)]
pub struct NodeSetup {
    /// Node name.
    pub name: String,
    /// Namespace, `/`-prefixed.
    pub namespace: String,
    /// Parameters.
    pub params: NodeParams,
    /// Topic names.
    pub topics: Topics,
    /// DDS domain and range.
    pub dds: DdsEnv,
    /// Warnings to log at start (ignored arguments, unknown parameters).
    pub warnings: Vec<String>,
    /// Arguments that were not ROS arguments.
    pub user_args: Vec<String>,
}

impl NodeSetup {
    /// Resolve from command-line arguments (without the program name) and the process environment.
    pub fn from_args<I, S>(argv: I) -> Result<NodeSetup, NodeError>
    where
        I: IntoIterator<Item = S>,
        S: Into<String>,
    {
        Self::from_args_and_env(argv, DdsEnv::from_env()?)
    }

    /// [`NodeSetup::from_args`] with explicit DDS settings.
    pub fn from_args_and_env<I, S>(argv: I, dds: DdsEnv) -> Result<NodeSetup, NodeError>
    where
        I: IntoIterator<Item = S>,
        S: Into<String>,
    {
        let ra = RosArgs::parse(argv)?;
        let name = ra.node_name.clone().unwrap_or_else(|| DEFAULT_NODE_NAME.to_string());
        let namespace = args::normalise_namespace(ra.namespace.as_deref().unwrap_or("/"));
        NodeName::new(&namespace, &name).map_err(|e| NodeError::Name {
            name: args::fully_qualified(&name, &namespace),
            reason: format!("{e:?}"),
        })?;
        let values = ra.resolve_params(&name, &namespace)?;
        let (params, pwarn) = NodeParams::from_values(&values)?;
        let t = |topic: &str| ra.remap_topic(topic, &name, &namespace);
        let topics = Topics {
            scan: t("scan"),
            odom: t("odom"),
            plan: t("plan"),
            tf: t("/tf"),
            tf_static: t("/tf_static"),
            speed_limit: t("speed_limit"),
            goal_pose: t("goal_pose"),
            cmd_vel: t("cmd_vel"),
            local_goal: t("local_goal"),
            diagnostics: t("/diagnostics"),
            follow_path: t("follow_path"),
            local_plan: t("local_plan"),
            received_global_plan: t("received_global_plan"),
            policy_scan: t("~/policy_scan"),
        };
        let mut warnings = ra.warnings.clone();
        warnings.extend(pwarn);
        warnings.extend(dds.warnings.iter().cloned());
        if (params.control_frequency - 10.0).abs() > 1e-9 {
            warnings.push(format!(
                "control_frequency = {} Hz, but the policy was trained at 10 Hz; its dynamics assume dt = 0.1 s",
                params.control_frequency
            ));
        }
        Ok(NodeSetup { name, namespace, params, topics, dds, warnings, user_args: ra.user_args })
    }
}

/// Options of [`run`] that are not ROS parameters (used by tests and `dfps-nav bench node`).
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Run a control step right after every scan instead of on the timer (the timer still runs, so
    /// staleness is still detected). Used by the latency benchmark.
    pub tick_on_scan: bool,
    /// Record per-tick timings into [`RunStats`].
    pub record_timing: bool,
    /// With `use_sim_time`: run one control step per `/clock` sample instead of on the wall-clock timer,
    /// once a scan, odometry and TF stamped at that time have arrived (waiting up to [`LOCKSTEP_WAIT`] for
    /// them: DDS does not order samples across topics). A simulator that publishes a step's scan, odometry
    /// and TF, then its `/clock`, and waits for that step's `cmd_vel` (the sim-robot of `dfps-nav demo`)
    /// then gets exactly one command per simulated step at whatever speed it runs — the lock-step that lets
    /// a closed loop over DDS reproduce an in-process run. Ignored without `use_sim_time`.
    pub tick_on_clock: bool,
}

/// What happened during a run (returned when the node stops).
#[derive(Debug, Clone, Default)]
pub struct RunStats {
    /// Control ticks executed.
    pub ticks: u64,
    /// `cmd_vel` messages published.
    pub cmd_vel_published: u64,
    /// Scans received.
    pub scans: u64,
    /// With `record_timing`: monotonic start time of every timer tick, seconds since the run started.
    pub tick_times_s: Vec<f64>,
    /// With `record_timing`: for every scan-triggered tick, microseconds from the scan sample being taken
    /// from the DDS reader to `cmd_vel` having been written.
    pub scan_to_cmd_us: Vec<f64>,
    /// With `record_timing`: for the same ticks, microseconds from the scan sample being taken to the
    /// tick's views (`local_plan` with its rollout, `~/policy_scan`) having been written after `cmd_vel`:
    /// the whole tick.
    pub scan_to_views_us: Vec<f64>,
    /// Polls that held the node's thread longer than [`SLOW_POLL`], per task: (count, longest in ms). The
    /// 10 Hz timer can only fire late when something blocks the one thread, so this names the culprit.
    pub slow_polls: BTreeMap<&'static str, (u64, f64)>,
    /// Control periods skipped because the thread woke late (missed ticks are skipped, not bunched).
    pub ticks_missed: u64,
    /// With `tick_on_clock`: steps whose scan, odometry or TF had not arrived with their `/clock` sample,
    /// so the step waited for them (DDS does not order samples across topics).
    pub lockstep_waits: u64,
    /// With `tick_on_clock`: steps that ran without one of their inputs after [`LOCKSTEP_WAIT`].
    pub lockstep_incomplete: u64,
    /// Times the DDS participant was rebuilt because RustDDS's threads had ended (see [`run`]).
    pub transport_restarts: u64,
}

/// With `tick_on_clock`, how long a step waits for the scan, odometry and TF stamped at its `/clock` time
/// before it runs on what it has. Longer than the sim-robot's step timeout (0.5 s), so a best-effort scan
/// lost on the way is made good by the step's republication; a simulator that publishes no `/tf` would step
/// at this pace.
pub const LOCKSTEP_WAIT: Duration = Duration::from_secs(1);

/// A single poll longer than this is logged and counted in [`RunStats::slow_polls`].
pub const SLOW_POLL: Duration = Duration::from_millis(10);

/// Slow polls seen so far, shared by the tasks of one run (single-threaded, hence `Rc<RefCell>`).
type PollLog = Rc<RefCell<BTreeMap<&'static str, (u64, f64)>>>;

/// A future that times each of its polls and reports the ones longer than [`SLOW_POLL`] under `name`.
struct Watched<F> {
    name: &'static str,
    inner: std::pin::Pin<Box<F>>,
    log: PollLog,
}

impl<F: Future> Future for Watched<F> {
    type Output = F::Output;
    fn poll(mut self: std::pin::Pin<&mut Self>, cx: &mut std::task::Context<'_>) -> std::task::Poll<F::Output> {
        let t0 = Instant::now();
        let out = self.inner.as_mut().poll(cx);
        let took = t0.elapsed();
        if took > SLOW_POLL {
            let ms = took.as_secs_f64() * 1e3;
            let mut log = self.log.borrow_mut();
            let e = log.entry(self.name).or_insert((0, 0.0));
            e.0 += 1;
            e.1 = e.1.max(ms);
            if e.0.is_power_of_two() {
                warn!(
                    "{}: one poll held the node's thread for {ms:.1} ms ({} so far); the control timer runs late",
                    self.name, e.0
                );
            }
        }
        out
    }
}

/// [`tokio::task::spawn_local`] of a [`Watched`] future.
fn spawn_watched<F: Future + 'static>(name: &'static str, log: &PollLog, f: F) -> tokio::task::JoinHandle<F::Output>
where
    F::Output: 'static,
{
    tokio::task::spawn_local(Watched { name, inner: Box::pin(f), log: Rc::clone(log) })
}

/// The two `nav2_msgs/action/FollowPath` layouts.
pub trait FollowPathLayout: 'static {
    /// Goal message.
    type Goal: ros2_client::Message + Clone + 'static;
    /// Result message.
    type Result: ros2_client::Message + Clone + 'static;
    /// The path of a goal.
    fn path(goal: Self::Goal) -> msgs::Path;
    /// A result with a Nav2 error code.
    fn result(code: u16, message: &str) -> Self::Result;
}

/// Jazzy (and Iron/Kilted) layout: the result carries `error_code` and `error_msg`.
pub struct Jazzy;
impl FollowPathLayout for Jazzy {
    type Goal = Wire<msgs::FollowPathGoal>;
    type Result = Wire<msgs::FollowPathResult>;
    fn path(goal: Self::Goal) -> msgs::Path {
        goal.0.path
    }
    fn result(code: u16, message: &str) -> Self::Result {
        Wire(msgs::FollowPathResult {
            result: msgs::Empty::default(),
            error_code: code,
            error_msg: message.to_string(),
        })
    }
}

/// Humble layout: no `progress_checker_id`; the result is empty, failures show only as ABORTED.
pub struct Humble;
impl FollowPathLayout for Humble {
    type Goal = Wire<msgs::FollowPathGoalHumble>;
    type Result = Wire<msgs::FollowPathResultHumble>;
    fn path(goal: Self::Goal) -> msgs::Path {
        goal.0.path
    }
    fn result(_code: u16, _message: &str) -> Self::Result {
        Wire(msgs::FollowPathResultHumble::default())
    }
}

type Feedback = Wire<msgs::FollowPathFeedback>;

/// `rosgraph_msgs/msg/Clock`, the type of `/clock`.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Clock {
    /// Simulation time.
    pub clock: msgs::Time,
}
impl RosMessage for Clock {
    const TYPE_NAME: &'static str = "rosgraph_msgs/msg/Clock";
}
impl Clock {
    /// The simulated time in seconds, the node's ROS time with `use_sim_time`.
    fn seconds(&self) -> f64 {
        self.clock.to_nanos() as f64 * 1e-9
    }
}

enum ActionEvent<G> {
    Goal { handle: ExecutingGoalHandle<G>, path: msgs::Path },
    Cancel(Vec<GoalId>),
}

enum CmdVelPub {
    Plain(ros2_client::Publisher<Wire<msgs::Twist>>),
    Stamped(ros2_client::Publisher<Wire<msgs::TwistStamped>>),
}

impl CmdVelPub {
    /// Resolves once a reader has matched the writer.
    fn wait_for_subscription<'a>(&'a self, node: &'a Node) -> futures::future::LocalBoxFuture<'a, ()> {
        match self {
            CmdVelPub::Plain(p) => p.wait_for_subscription(node).boxed_local(),
            CmdVelPub::Stamped(p) => p.wait_for_subscription(node).boxed_local(),
        }
    }
}

fn type_name<T: RosMessage>() -> MessageTypeName {
    // "pkg/msg/Type" → ("pkg", "Type")
    let pkg = T::TYPE_NAME.split('/').next().unwrap_or_default();
    let ty = T::TYPE_NAME.rsplit('/').next().unwrap_or_default();
    MessageTypeName::new(pkg, ty)
}

fn ros_name(full: &str) -> Result<Name, NodeError> {
    Name::parse(full).map_err(|e| NodeError::Name { name: full.to_string(), reason: format!("{e:?}") })
}

fn create<T>(what: &str, r: Result<T, impl std::fmt::Debug>) -> Result<T, NodeError> {
    r.map_err(|e| NodeError::Create { what: what.to_string(), reason: format!("{e:?}") })
}

pub(crate) fn subscribe<T: RosMessage + 'static>(
    node: &mut Node,
    topic: &str,
    qos: ros2_client::QosProfile,
) -> Result<ros2_client::Subscription<Wire<T>>, NodeError> {
    let t = create(&format!("topic {topic}"), node.create_topic(&ros_name(topic)?, type_name::<T>(), &qos))?;
    create(&format!("subscription to {topic}"), node.create_subscription::<Wire<T>>(&t, Some(qos)))
}

pub(crate) fn publisher<T: RosMessage + 'static>(
    node: &mut Node,
    topic: &str,
    qos: ros2_client::QosProfile,
) -> Result<ros2_client::Publisher<Wire<T>>, NodeError> {
    let t = create(&format!("topic {topic}"), node.create_topic(&ros_name(topic)?, type_name::<T>(), &qos))?;
    create(&format!("publisher on {topic}"), node.create_publisher::<Wire<T>>(&t, Some(qos)))
}

/// The ROS node's options. Its parameter services are this crate's own ([`ParamServices`]): ros2-client's
/// would always use Fast DDS's service mapping.
fn node_options() -> NodeOptions {
    NodeOptions::new().enable_rosout(false).start_parameter_services(false)
}

fn current_values(p: &NodeParams) -> BTreeMap<String, ParameterValue> {
    use ParameterValue::{Boolean as B, Double as D, String as S};
    [
        ("model_path", S(p.model_path.clone())),
        ("control_frequency", D(p.control_frequency)),
        ("max_speed", D(p.max_speed)),
        ("max_accel", D(p.max_accel)),
        ("lookahead_distance", D(p.lookahead_distance)),
        ("xy_goal_tolerance", D(p.xy_goal_tolerance)),
        ("scan_timeout", D(p.scan_timeout)),
        ("odom_timeout", D(p.odom_timeout)),
        ("robot_radius", D(p.robot_radius)),
        ("footprint_inflation", B(p.footprint_inflation)),
        ("tf_timeout", D(p.tf_timeout)),
        ("base_frame", S(p.base_frame.clone())),
        ("odom_frame", S(p.odom_frame.clone())),
        ("global_frame", S(p.global_frame.clone())),
        ("use_sim_time", B(p.use_sim_time)),
        ("enable_stamped_cmd_vel", B(p.enable_stamped_cmd_vel)),
        ("failure_tolerance", D(p.failure_tolerance)),
        ("goal_timeout", D(p.goal_timeout)),
        ("progress_timeout", D(p.progress_timeout)),
        ("progress_distance", D(p.progress_distance)),
        ("nav2_distro", S(p.nav2_distro.clone())),
        ("stall_escape", B(p.stall_escape)),
        ("stall_time", D(p.stall_time)),
        ("stall_radius", D(p.stall_radius)),
        ("escape_time", D(p.escape_time)),
        ("escape_seed", ParameterValue::Integer(p.escape_seed as i64)),
        ("accept_goal_pose", B(p.accept_goal_pose)),
        ("diagnostic_period", D(p.diagnostic_period)),
        ("collision_guard", B(p.collision_guard)),
        ("guard_margin", D(p.guard_margin)),
        ("guard_decel", D(p.guard_decel)),
        ("motion_shield", B(p.motion_shield)),
        ("shield_horizon", D(p.shield_horizon)),
        ("shield_margin", D(p.shield_margin)),
        ("tracker_fit_tolerance", D(p.tracker_fit_tolerance)),
        ("local_plan_steps", ParameterValue::Integer(p.local_plan_steps as i64)),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect()
}

/// Rate-limits per-topic warnings (receive errors, malformed transforms, ignored speed limits): a new
/// message at most once a second, a repeated one every 30 s, so a mistyped publisher at 100 Hz cannot flood
/// the log, and a persisting fault is still visible.
#[derive(Default)]
struct Throttle(BTreeMap<&'static str, (String, Instant, u64)>);
impl Throttle {
    fn report(&mut self, topic: &'static str, msg: String) {
        let now = Instant::now();
        match self.0.get_mut(topic) {
            Some((last, at, suppressed)) => {
                let since = now.duration_since(*at);
                let due = if *last == msg { since >= Duration::from_secs(30) } else { since >= Duration::from_secs(1) };
                if due {
                    if *suppressed > 0 {
                        warn!("{topic}: {msg} ({suppressed} similar messages suppressed)");
                    } else {
                        warn!("{topic}: {msg}");
                    }
                    *last = msg;
                    *at = now;
                    *suppressed = 0;
                } else {
                    *suppressed += 1;
                }
            }
            None => {
                warn!("{topic}: {msg}");
                self.0.insert(topic, (msg, now, 0));
            }
        }
    }
}

/// Run the node until `shutdown` resolves, then publish a final zero twist and return.
///
/// Must be called inside a `tokio::task::LocalSet` on a current-thread runtime (see [`block_on_local`]).
///
/// Should RustDDS's threads end under the node (they do after a stop and continue, see
/// [`super::dds_watch`]), the node drops the dead participant and everything on it, clears the path it
/// was following (a `follow_path` goal in flight gets no result), builds a new participant
/// and carries on; once a `cmd_vel` reader matches again it publishes a zero twist, so a base that kept
/// the last command stops.
pub async fn run<P: PlannerCore>(
    setup: &NodeSetup,
    mut planner: P,
    opts: RunOptions,
    shutdown: impl Future<Output = ()>,
) -> Result<RunStats, NodeError> {
    let log = PollLog::default();
    let shutdown = shutdown.fuse();
    futures::pin_mut!(shutdown);
    let mut stats = if setup.params.humble_action() {
        run_rebuilding::<P, Humble, _>(setup, &mut planner, &opts, shutdown, &log).await
    } else {
        run_rebuilding::<P, Jazzy, _>(setup, &mut planner, &opts, shutdown, &log).await
    }?;
    stats.slow_polls = log.take();
    Ok(stats)
}

/// [`run`] with one `follow_path` layout: a participant, and a new one each time RustDDS's threads end.
async fn run_rebuilding<P: PlannerCore, L: FollowPathLayout, S: Future<Output = ()>>(
    setup: &NodeSetup,
    planner: &mut P,
    opts: &RunOptions,
    mut shutdown: std::pin::Pin<&mut futures::future::Fuse<S>>,
    log: &PollLog,
) -> Result<RunStats, NodeError> {
    let mut stats = RunStats::default();
    let start = Instant::now();
    let mut last_build: Option<Instant> = None;
    loop {
        // Rebuilding at most once a second: a participant that dies at once again must not spin.
        if let Some(t) = last_build.filter(|t| t.elapsed() < REBUILD_INTERVAL) {
            tokio::select! {
                _ = shutdown.as_mut() => break,
                _ = tokio::time::sleep(REBUILD_INTERVAL.saturating_sub(t.elapsed())) => {}
            }
        }
        last_build = Some(Instant::now());
        let (ctx, watch) = DdsWatch::around(|| setup.dds.context());
        let ctx = ctx?;
        if watch.is_none() && stats.transport_restarts == 0 {
            debug!("RustDDS's threads are not watched here (no /proc, or another participant started meanwhile)");
        }
        let attempt = Attempt { start, watch };
        let ending = Watched {
            name: "control loop",
            inner: Box::pin(run_with::<P, L, S>(
                &ctx,
                setup,
                planner,
                opts,
                shutdown.as_mut(),
                log,
                &mut stats,
                attempt,
            )),
            log: Rc::clone(log),
        }
        .await?;
        match ending {
            Ending::Shutdown => break,
            Ending::TransportLost => stats.transport_restarts += 1,
        }
    }
    Ok(stats)
}

/// Least time between two participant builds (see [`run`]).
const REBUILD_INTERVAL: Duration = Duration::from_secs(1);

/// What one participant's run needs from the ones before it.
struct Attempt {
    /// When the node started (the clock of [`RunStats::tick_times_s`] and the diagnostics' rate).
    start: Instant,
    /// The participant's threads, when they can be watched.
    watch: Option<DdsWatch>,
}

/// Why one participant's run ended.
enum Ending {
    /// Shutdown was asked for; the final zero twist is out.
    Shutdown,
    /// RustDDS's threads ended: build a new participant.
    TransportLost,
}

#[allow(clippy::too_many_arguments)]
async fn run_with<P: PlannerCore, L: FollowPathLayout, S: Future<Output = ()>>(
    ctx: &ros2_client::Context,
    setup: &NodeSetup,
    planner: &mut P,
    opts: &RunOptions,
    mut shutdown: std::pin::Pin<&mut futures::future::Fuse<S>>,
    log: &PollLog,
    stats: &mut RunStats,
    attempt: Attempt,
) -> Result<Ending, NodeError> {
    let Attempt { start, mut watch } = attempt;
    // Participants rebuilt before this one.
    let restart = stats.transport_restarts;
    let p = &setup.params;
    let tp = &setup.topics;
    let node_name = NodeName::new(&setup.namespace, &setup.name)
        .map_err(|e| NodeError::Name { name: setup.name.clone(), reason: format!("{e:?}") })?;
    let mut node = create("the ROS node", ctx.new_node(node_name, node_options()))?;

    let scan_sub = subscribe::<msgs::LaserScan>(&mut node, &tp.scan, qos::SCAN)?;
    let odom_sub = subscribe::<msgs::Odometry>(&mut node, &tp.odom, qos::ODOM)?;
    let plan_sub = subscribe::<msgs::Path>(&mut node, &tp.plan, qos::PLAN)?;
    let tf_sub = subscribe::<msgs::TFMessage>(&mut node, &tp.tf, qos::TF)?;
    let tf_static_sub = subscribe::<msgs::TFMessage>(&mut node, &tp.tf_static, qos::TF_STATIC)?;
    let limit_sub = subscribe::<msgs::SpeedLimit>(&mut node, &tp.speed_limit, qos::SPEED_LIMIT)?;
    let goal_pose_sub = match p.accept_goal_pose {
        true => Some(subscribe::<msgs::PoseStamped>(&mut node, &tp.goal_pose, qos::GOAL_POSE)?),
        false => None,
    };
    let cmd_pub = if p.enable_stamped_cmd_vel {
        CmdVelPub::Stamped(publisher::<msgs::TwistStamped>(&mut node, &tp.cmd_vel, qos::COMMAND)?)
    } else {
        CmdVelPub::Plain(publisher::<msgs::Twist>(&mut node, &tp.cmd_vel, qos::COMMAND)?)
    };
    let goal_pub = publisher::<msgs::PoseStamped>(&mut node, &tp.local_goal, qos::COMMAND)?;
    let mut views = Views::new(
        match p.local_plan_steps > 0 {
            true => Some(publisher::<msgs::Path>(&mut node, &tp.local_plan, qos::VIEW)?),
            false => None,
        },
        publisher::<msgs::Path>(&mut node, &tp.received_global_plan, qos::PLAN_VIEW)?,
        publisher::<msgs::LaserScan>(&mut node, &tp.policy_scan, qos::VIEW)?,
        p.local_plan_steps as usize,
        &p.odom_frame,
    );
    let diag = match p.diagnostic_period > 0.0 {
        true => Some((
            publisher::<msgs::DiagnosticArray>(&mut node, &tp.diagnostics, qos::DIAGNOSTICS)?,
            RefCell::new(
                Diagnostics::new(
                    &setup.name,
                    &args::fully_qualified(&setup.name, &setup.namespace),
                    p.diagnostic_period,
                )
                .with_collision_guard(p.collision_guard)
                .with_motion_shield(p.motion_shield),
            ),
        )),
        false => None,
    };
    let server = create(
        &format!("action server {}", tp.follow_path),
        node.create_action_server::<L::Goal, L::Result, Feedback>(
            setup.dds.service_mapping,
            &ros_name(&tp.follow_path)?,
            &ActionTypeName::new("nav2_msgs", "FollowPath"),
            qos::action_server(),
        ),
    )?;
    let server = Rc::new(AsyncActionServer::new(server));
    let params =
        create("the parameter services", ParamServices::create(&mut node, setup.dds.service_mapping, qos::SERVICE))?;
    // Tasks that hold DDS entities; they end before the node does (see the end of this function).
    let mut background =
        vec![spawn_watched("parameter services", log, params.serve(ParamTable::new(current_values(p))))];
    let spinner = create("the node spinner", node.spinner())?;
    let spinner = spawn_watched("ROS spinner", log, async move {
        if let Err(e) = spinner.spin().await {
            error!("ROS spinner stopped: {e:?}");
        }
    });

    // Goal reception: accept every well-formed goal at once (as Nav2's controller server does) and hand
    // it to the control loop, which preempts the previous one.
    let (ev_tx, mut ev_rx) = mpsc::unbounded_channel::<ActionEvent<L::Goal>>();
    {
        let server = Rc::clone(&server);
        let tx = ev_tx.clone();
        let distro = p.nav2_distro.clone();
        background.push(spawn_watched("follow_path goals", log, async move {
            loop {
                let h = match server.receive_new_goal().await {
                    Ok(h) => h,
                    Err(ros2_client::ReadError::Deserialization { reason }) => {
                        // The usual cause: Humble's FollowPath goal lacks Jazzy's `progress_checker_id`.
                        warn!(
                            "follow_path: a goal could not be decoded ({reason}) and was dropped; the node expects \
                             the {distro} FollowPath layout: set the parameter nav2_distro to the Nav2 release \
                             that sends the goals (humble or jazzy) and check RMW_IMPLEMENTATION"
                        );
                        continue;
                    }
                    Err(e) => {
                        warn!("follow_path: receiving a goal failed: {e:?}");
                        continue;
                    }
                };
                let Some(goal) = server.get_new_goal(h.clone()) else { continue };
                let accepted = match server.accept_goal(h).await {
                    Ok(a) => a,
                    Err(e) => {
                        warn!("follow_path: accepting a goal failed: {e:?}");
                        continue;
                    }
                };
                match server.start_executing_goal(accepted).await {
                    Ok(handle) => {
                        if tx.send(ActionEvent::Goal { handle, path: L::path(goal) }).is_err() {
                            break;
                        }
                    }
                    Err(e) => warn!("follow_path: starting a goal failed: {e:?}"),
                }
            }
        }));
    }
    // Goals whose cancel has been accepted (ros2-client moves them to CANCELING) but that the control loop has
    // not ended yet: no feedback may go out for them, which ros2-client would refuse with an ERROR.
    let canceling: Rc<RefCell<Vec<GoalId>>> = Rc::default();
    {
        let server = Rc::clone(&server);
        let tx = ev_tx.clone();
        let canceling = Rc::clone(&canceling);
        background.push(spawn_watched("follow_path cancels", log, async move {
            loop {
                match server.receive_cancel_request().await {
                    Ok(c) => {
                        let goals: Vec<GoalId> = c.goals().collect();
                        canceling.borrow_mut().extend(goals.iter().copied());
                        if let Err(e) = server.respond_to_cancel_requests(&c, goals.iter().copied()).await {
                            warn!("follow_path: answering a cancel request failed: {e:?}");
                        }
                        if tx.send(ActionEvent::Cancel(goals)).is_err() {
                            break;
                        }
                    }
                    Err(e) => warn!("follow_path: receiving a cancel request failed: {e:?}"),
                }
            }
        }));
    }
    // Results go out one at a time: ros2-client's send_result_response waits for the client's
    // get_result request, and concurrent waits could swallow each other's requests.
    let (res_tx, mut res_rx) = mpsc::unbounded_channel::<(ExecutingGoalHandle<L::Goal>, GoalEnd)>();
    let mut results_done = {
        let server = Rc::clone(&server);
        spawn_watched("follow_path results", log, async move {
            while let Some((handle, end)) = res_rx.recv().await {
                let (status, result) = match &end {
                    GoalEnd::Succeeded => (GoalEndStatus::Succeeded, L::result(msgs::FollowPathResult::NONE, "")),
                    GoalEnd::Canceled => (GoalEndStatus::Canceled, L::result(msgs::FollowPathResult::NONE, "canceled")),
                    GoalEnd::Aborted { code, message } => (GoalEndStatus::Aborted, L::result(*code, message)),
                };
                let send = server.send_result_response(handle, status, result);
                match tokio::time::timeout(Duration::from_secs(10), send).await {
                    Ok(Ok(())) => debug!("follow_path: result {end:?} delivered"),
                    Ok(Err(e)) => warn!("follow_path: sending the result failed: {e:?}"),
                    Err(_) => warn!("follow_path: the client did not ask for the result within 10 s; dropped"),
                }
            }
        })
    };

    if restart == 0 {
        for w in &setup.warnings {
            warn!("{w}");
        }
    }
    info!(
        "{} on domain {} ({}): scan={} odom={} plan={} cmd_vel={}{} action={} ({}), {} Hz",
        args::fully_qualified(&setup.name, &setup.namespace),
        setup.dds.domain_id,
        if setup.dds.localhost_only() { "localhost only" } else { "all interfaces" },
        tp.scan,
        tp.odom,
        tp.plan,
        tp.cmd_vel,
        if p.enable_stamped_cmd_vel { " (TwistStamped)" } else { "" },
        tp.follow_path,
        p.nav2_distro,
        p.control_frequency
    );
    if restart == 0 && p.humble_action() != (super::BUILD_DISTRO == "humble") {
        let (distro, build) = (&p.nav2_distro, super::BUILD_DISTRO);
        let rebuild = if p.humble_action() { "--no-default-features --features humble" } else { "--features jazzy" };
        warn!(
            "nav2_distro is {distro} but this binary was built for {build}: follow_path speaks {distro}'s layout, \
             while ros_discovery_info (what `ros2 node list` reads) has {build}'s GIDs; rebuild with `{rebuild}` \
             so both match the robot's ROS 2"
        );
    }

    let mut ctl = Controller::<u64>::new(GoalLimits::from_params(p));
    let mut goals: Vec<(u64, ExecutingGoalHandle<L::Goal>)> = Vec::new();
    let mut next_key = 0u64;
    let mut throttle = Throttle::default();
    // ROS time: the wall clock, or with use_sim_time the last `/clock` sample (none yet: no control).
    // /clock is read here rather than through ros2-client's built-in time source, which subscribes with
    // the type name builtin_interfaces/Time where simulators publish rosgraph_msgs/Clock.
    let sim_clock: Rc<std::cell::Cell<Option<f64>>> = Rc::new(std::cell::Cell::new(None));
    // Signalled on every /clock sample (drives the control steps with `tick_on_clock`).
    let clock_sample = Rc::new(tokio::sync::Notify::new());
    // Without lock-step the latest /clock sample is read at each tick (simulators publish /clock at up to
    // 1 kHz; waking for each would cost more than the control loop); with it, every sample wakes the loop.
    let mut clock_reader = None;
    if p.use_sim_time {
        let clock_sub = subscribe::<Clock>(&mut node, "/clock", qos::CLOCK)?;
        if opts.tick_on_clock {
            let cell = Rc::clone(&sim_clock);
            let sample = Rc::clone(&clock_sample);
            background.push(spawn_watched("/clock", log, async move {
                let s = clock_sub.async_stream();
                futures::pin_mut!(s);
                while let Some(r) = s.next().await {
                    match r {
                        Ok((Wire(c), _)) => {
                            cell.set(Some(c.seconds()));
                            sample.notify_one();
                        }
                        Err(e) => debug!("/clock: {e:?}"),
                    }
                }
            }));
        } else {
            clock_reader = Some(clock_sub);
        }
    }
    // Bring the simulated clock up to the newest /clock sample received (no-op without a reader).
    let refresh_clock = || {
        if let Some(sub) = &clock_reader {
            drain_reader(sub, |c, _| sim_clock.set(Some(c.seconds())), |e| debug!("/clock: {e:?}"));
        }
    };
    let use_sim_time = p.use_sim_time;
    let tick_on_clock = use_sim_time && opts.tick_on_clock;
    let mut waiting_for_clock_logged = false;
    let now_s = |node: &Node| {
        if use_sim_time {
            sim_clock.get().unwrap_or(0.0)
        } else {
            node.time_now_not_simulated().to_nanos() as f64 * 1e-9
        }
    };
    let publish = Publisher {
        cmd: cmd_pub,
        goal: goal_pub,
        base_frame: p.base_frame.clone(),
        goal_matched: std::cell::Cell::new(false),
        goal_unheard: std::cell::Cell::new(0),
        diag,
    };
    // Until a `local_goal` subscriber has matched once, ros2-client does not know the writer and logs an
    // error for every subscriber count asked; so ask only after this resolves.
    let mut goal_heard = Box::pin(publish.goal.wait_for_subscription(&node).fuse());
    // After a rebuild: a zero twist once a `cmd_vel` reader has matched the new writer (sooner, it would
    // reach nobody).
    let mut owe_restart_zero = restart > 0;
    let mut cmd_heard = publish.cmd.wait_for_subscription(&node).fuse();
    let mut lost: Option<Vec<String>> = None;

    let mut ticker = super::ticker::Ticker::new(Duration::from_secs_f64(1.0 / p.control_frequency));
    debug!("control tick: {}", if ticker.is_timerfd() { "timerfd" } else { "tokio interval" });
    let inputs = Inputs {
        scan: scan_sub,
        odom: odom_sub,
        plan: plan_sub,
        tf: tf_sub,
        tf_static: tf_static_sub,
        limit: limit_sub,
        goal_pose: goal_pose_sub,
        wall_arrival: !use_sim_time,
        newest: Default::default(),
    };
    // Only the latency benchmark wakes per scan; otherwise the readers are drained once per step.
    let scan_stream = inputs.scan.async_stream();
    futures::pin_mut!(scan_stream);

    // Apply one tick's output: publish, forward feedback and results.
    let apply = |out: TickOutput<u64>,
                 goals: &mut Vec<(u64, ExecutingGoalHandle<L::Goal>)>,
                 stats: &mut RunStats,
                 now: f64|
     -> Option<(ExecutingGoalHandle<L::Goal>, f32, f32)> {
        if let Some(l) = out.log {
            info!("{l}");
        }
        if let Some(v) = out.cmd_vel {
            if publish.cmd_vel(v, now) {
                stats.cmd_vel_published += 1;
            }
        }
        if let Some(g) = out.local_goal {
            publish.local_goal(g, now, &node);
        }
        let fb =
            out.feedback.and_then(|(k, d, s)| goals.iter().find(|(gk, _)| *gk == k).map(|(_, h)| (h.clone(), d, s)));
        if let Some(f) = out.finished {
            finish(goals, &res_tx, f);
        }
        fb
    };

    loop {
        let mut scan_tick = None;
        let mut timed_tick = false;
        tokio::select! {
            biased;
            _ = shutdown.as_mut() => break,
            missed = ticker.tick(), if !tick_on_clock => {
                refresh_clock();
                if use_sim_time && sim_clock.get().is_none() {
                    if !std::mem::replace(&mut waiting_for_clock_logged, true) {
                        info!("use_sim_time: waiting for /clock before controlling");
                    }
                    continue;
                }
                stats.ticks_missed += missed - 1;
                timed_tick = true;
            }
            Some(r) = scan_stream.next(), if opts.tick_on_scan => match r {
                Ok((Wire(scan), info)) => {
                    let taken = Instant::now();
                    inputs.on_scan(&mut *planner, &mut *stats, &scan, &info, now_s(&node));
                    scan_tick = Some(taken);
                }
                Err(e) => throttle.report("scan", format!("{e:?}")),
            },
            () = &mut goal_heard, if !publish.goal_matched.get() => publish.goal_matched.set(true),
            () = &mut cmd_heard, if owe_restart_zero => {
                owe_restart_zero = false;
                if !ctl.is_active() && publish.cmd_vel([0.0, 0.0], now_s(&node)) {
                    stats.cmd_vel_published += 1;
                    info!("{}: matched again after the rebuild; published a zero twist", tp.cmd_vel);
                }
            }
            Some(ev) = ev_rx.recv() => {
                refresh_clock();
                inputs.drain(&mut *planner, &mut ctl, now_s(&node), &mut throttle, &mut *stats);
                match ev {
                    ActionEvent::Goal { handle, path } => {
                        let key = next_key;
                        next_key += 1;
                        info!("follow_path: new goal {:?} with {} poses", handle.goal_id(), path.poses.len());
                        goals.push((key, handle));
                        for f in ctl.on_new_goal(&mut *planner, key, path, now_s(&node)) {
                            info!("follow_path: goal ended: {:?}", f.end);
                            finish(&mut goals, &res_tx, f);
                        }
                    }
                    ActionEvent::Cancel(ids) => {
                        canceling.borrow_mut().retain(|c| !ids.contains(c));
                        for id in ids {
                            if let Some(key) = goals.iter().find(|(_, h)| h.goal_id() == id).map(|(k, _)| *k) {
                                if let Some(f) = ctl.on_cancel(&mut *planner, key) {
                                    info!("follow_path: goal {id:?} canceled; stopping");
                                    finish(&mut goals, &res_tx, f);
                                }
                            }
                        }
                        // Stop now rather than at the next tick.
                        let now = now_s(&node);
                        let out = ctl.tick(&mut *planner, now);
                        apply(out, &mut goals, &mut *stats, now);
                        views.after_tick(&mut *planner);
                        publish.diagnostics(&ctl.health(), stats, start.elapsed().as_secs_f64(), now);
                    }
                }
            },
            // With tick_on_clock the simulator has published the step's sensor samples before its /clock
            // sample; the step below waits for any that DDS delivers after it.
            _ = clock_sample.notified(), if tick_on_clock => timed_tick = true,
        }
        if timed_tick {
            if let Some(dead) = watch.as_mut().and_then(|w| w.check(Instant::now())) {
                lost = Some(dead);
                break;
            }
            let now = now_s(&node);
            inputs.drain(&mut *planner, &mut ctl, now, &mut throttle, &mut *stats);
            if tick_on_clock && !inputs.newest.all_at(now) {
                // The simulator wrote this step's sensors before its /clock, but DDS keeps no order across
                // topics (a loaded machine delivers the clock first now and then): wait for them, so the
                // step is computed from its own sensors, as in-process.
                stats.lockstep_waits += 1;
                let t0 = Instant::now();
                while !inputs.newest.all_at(now) {
                    if t0.elapsed() >= LOCKSTEP_WAIT {
                        stats.lockstep_incomplete += 1;
                        throttle.report(
                            "lock-step",
                            format!(
                                "the /clock step at {now:.3} s ran without its {} after {} ms",
                                inputs.newest.missing(now),
                                LOCKSTEP_WAIT.as_millis()
                            ),
                        );
                        break;
                    }
                    tokio::time::sleep(Duration::from_millis(1)).await;
                    inputs.drain(&mut *planner, &mut ctl, now, &mut throttle, &mut *stats);
                }
            }
            if opts.record_timing {
                stats.tick_times_s.push(start.elapsed().as_secs_f64());
            }
            stats.ticks += 1;
            let out = ctl.tick(&mut *planner, now);
            let fb = apply(out, &mut goals, &mut *stats, now);
            views.after_tick(&mut *planner);
            publish.diagnostics(&ctl.health(), stats, start.elapsed().as_secs_f64(), now);
            if let Some((h, d, s)) = fb.filter(|(h, ..)| !canceling.borrow().contains(&h.goal_id())) {
                let fb = Wire(msgs::FollowPathFeedback { distance_to_goal: d, speed: s });
                if let Err(e) = server.publish_feedback(h, fb).await {
                    debug!("follow_path: feedback not sent: {e:?}");
                }
            }
        }
        if let Some(taken) = scan_tick {
            let now = now_s(&node);
            inputs.drain(&mut *planner, &mut ctl, now, &mut throttle, &mut *stats);
            stats.ticks += 1;
            let out = ctl.tick(&mut *planner, now);
            apply(out, &mut goals, &mut *stats, now);
            if opts.record_timing {
                stats.scan_to_cmd_us.push(taken.elapsed().as_secs_f64() * 1e6);
            }
            views.after_tick(&mut *planner);
            if opts.record_timing {
                stats.scan_to_views_us.push(taken.elapsed().as_secs_f64() * 1e6);
            }
            // After the command is out (and out of the benchmark's scan → cmd_vel span).
            publish.diagnostics(&ctl.health(), stats, start.elapsed().as_secs_f64(), now);
        }
        // A plan accepted in this turn (an input drain or a goal): `received_global_plan`.
        views.after_inputs(&*planner);
    }

    let ending = match lost {
        None => {
            // Shutdown: end any goal, then the final zero twist.
            if let Some(f) = ctl.on_shutdown(planner) {
                finish(&mut goals, &res_tx, f);
            }
            let now = now_s(&node);
            if publish.cmd_vel([0.0, 0.0], now) {
                stats.cmd_vel_published += 1;
            }
            info!("shutting down: published a final zero twist on {}", tp.cmd_vel);
            publish.diagnostics_shutdown(stats, now);
            drop(res_tx);
            // Give a pending result (for the aborted goal) a moment to reach its client.
            let _ = tokio::time::timeout(Duration::from_millis(500), &mut results_done).await;
            // Let the reliable writer deliver the final stop before the participant goes away.
            tokio::time::sleep(Duration::from_millis(100)).await;
            Ending::Shutdown
        }
        Some(dead) => {
            // Nothing can be sent on this participant any more: forget the path and the goals, which
            // the new participant cannot answer.
            let goal = ctl.on_shutdown(planner).map(|_| " and its follow_path goal");
            error!(
                "DDS transport lost: RustDDS's {} ended, so the node could neither hear its sensors nor \
                 command the robot. RustDDS ends them when a poll is interrupted, which stopping and continuing \
                 the process does (Ctrl-Z then fg, kill -STOP/-CONT, a debugger or strace attaching, a system \
                 suspend). Dropped the path{}; building a new participant (rebuild {}).",
                dead.join(" and "),
                goal.unwrap_or(""),
                restart + 1
            );
            Ending::TransportLost
        }
    };
    // End the tasks, so that their readers, writers and servers go before the participant:
    // an entity dropped after its participant makes RustDDS log an error for each.
    if !results_done.is_finished() {
        background.push(results_done); // polled to completion above would panic if awaited again
    }
    for task in &background {
        task.abort();
    }
    for task in background {
        let _ = task.await;
    }
    // Dropping the node tells its spinner to stop.
    drop(goal_heard);
    drop(cmd_heard);
    drop(node);
    let _ = tokio::time::timeout(Duration::from_secs(1), spinner).await;
    Ok(ending)
}

/// Hand every sample waiting in `sub` to `f` (errors to `on_err`; the reader has then moved past the bad
/// sample), at most [`MAX_DRAIN`] of them.
fn drain_reader<T: 'static>(
    sub: &ros2_client::Subscription<Wire<T>>,
    mut f: impl FnMut(T, ros2_client::MessageInfo),
    mut on_err: impl FnMut(ros2_client::ReadError),
) where
    Wire<T>: serde::de::DeserializeOwned,
{
    for _ in 0..MAX_DRAIN {
        match sub.take() {
            Ok(Some((Wire(m), info))) => f(m, info),
            Ok(None) => return,
            Err(e) => on_err(e),
        }
    }
}

/// Samples taken from one reader per drain at most; more than a reader's history holds, so a drain always
/// empties it, and a bound in case a publisher outruns the loop.
const MAX_DRAIN: usize = 256;

/// The node's input subscriptions. The control loop does not wake for each sample: it drains every reader
/// just before each control step (and before handling an action event), so the thread wakes once per tick
/// however many sensors publish. Each sample keeps the time it arrived (its DDS receive timestamp), so the
/// planner's `scan_timeout` and `odom_timeout` still count from arrival, not from the drain.
struct Inputs {
    scan: ros2_client::Subscription<Wire<msgs::LaserScan>>,
    odom: ros2_client::Subscription<Wire<msgs::Odometry>>,
    plan: ros2_client::Subscription<Wire<msgs::Path>>,
    tf: ros2_client::Subscription<Wire<msgs::TFMessage>>,
    tf_static: ros2_client::Subscription<Wire<msgs::TFMessage>>,
    limit: ros2_client::Subscription<Wire<msgs::SpeedLimit>>,
    /// `goal_pose`, with `accept_goal_pose`.
    goal_pose: Option<ros2_client::Subscription<Wire<msgs::PoseStamped>>>,
    /// ROS time is the wall clock, the clock of DDS receive timestamps (false with `use_sim_time`: a
    /// sample's arrival is then the simulated time of the drain).
    wall_arrival: bool,
    /// The newest header stamps drained, for the lock-step on `/clock`.
    newest: NewestStamps,
}

/// The newest header stamp (seconds) of the scans, odometry and transforms drained so far.
struct NewestStamps {
    scan: std::cell::Cell<f64>,
    odom: std::cell::Cell<f64>,
    tf: std::cell::Cell<f64>,
}

impl Default for NewestStamps {
    fn default() -> Self {
        let none = || std::cell::Cell::new(f64::NEG_INFINITY);
        Self { scan: none(), odom: none(), tf: none() }
    }
}

impl NewestStamps {
    /// A stamp this close below `now` counts as `now` (stamps travel as integer nanoseconds).
    const SLACK_S: f64 = 1e-6;

    fn note(cell: &std::cell::Cell<f64>, stamp: msgs::Time) {
        cell.set(cell.get().max(stamp.to_nanos() as f64 * 1e-9));
    }

    /// The inputs not yet drained at ROS time `now`, by name.
    fn missing(&self, now: f64) -> String {
        let late: Vec<&str> = [("scan", &self.scan), ("odometry", &self.odom), ("TF", &self.tf)]
            .into_iter()
            .filter(|(_, c)| c.get() < now - Self::SLACK_S)
            .map(|(n, _)| n)
            .collect();
        late.join(", ")
    }

    /// Whether a scan, odometry and a transform stamped `now` (or later) have all been drained.
    fn all_at(&self, now: f64) -> bool {
        [&self.scan, &self.odom, &self.tf].iter().all(|c| c.get() >= now - Self::SLACK_S)
    }
}

impl Inputs {
    /// The ROS time a sample arrived: its receive timestamp when that is on the node's clock, never later
    /// than `now`.
    fn arrival(&self, now: f64, info: &ros2_client::MessageInfo) -> f64 {
        match info.received_timestamp() {
            Some(t) if self.wall_arrival => (t.to_nanos() as f64 * 1e-9).min(now),
            // Sim time: the receive timestamp is on the wall clock, and the sample has waited for this drain
            // (up to a control period) as long as it says. Taken as arriving at the drain, a scan that stops
            // coming looked up to one period younger, so the stop came up to a period after scan_timeout
            // promises (the soak, docs/soak.md, saw 0.22 s from a dropout's onset where 0.1 to 0.2 s are due).
            // Counting the wait as sim time assumes a real-time factor of about 1 while it lasts; capped at 1 s.
            Some(t) => {
                let wall =
                    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64());
                now - (wall - t.to_nanos() as f64 * 1e-9).clamp(0.0, 1.0)
            }
            None => now,
        }
    }

    /// Hand one scan to the planner, stamped with its arrival, and count it.
    fn on_scan<P: PlannerCore>(
        &self,
        planner: &mut P,
        stats: &mut RunStats,
        scan: &msgs::LaserScan,
        info: &ros2_client::MessageInfo,
        now: f64,
    ) {
        stats.scans += 1;
        NewestStamps::note(&self.newest.scan, scan.header.stamp);
        planner.on_scan(scan, self.arrival(now, info));
    }

    /// Apply every sample received since the last drain, oldest first: static transforms and transforms
    /// (a scan's or a plan's frame may need them), odometry, scans, speed limits, then the plan and goal poses.
    fn drain<P: PlannerCore>(
        &self,
        planner: &mut P,
        ctl: &mut Controller<u64>,
        now: f64,
        throttle: &mut Throttle,
        stats: &mut RunStats,
    ) {
        drain_reader(
            &self.tf_static,
            |tf, _| planner.on_tf(&tf, true),
            |e| throttle.report("tf_static", format!("{e:?}")),
        );
        for e in planner.take_tf_errors() {
            throttle.report("tf_static", e);
        }
        drain_reader(
            &self.tf,
            |tf, _| {
                for t in &tf.transforms {
                    NewestStamps::note(&self.newest.tf, t.header.stamp);
                }
                planner.on_tf(&tf, false)
            },
            |e| throttle.report("tf", format!("{e:?}")),
        );
        for e in planner.take_tf_errors() {
            throttle.report("tf", e);
        }
        drain_reader(
            &self.odom,
            |odom, info| {
                NewestStamps::note(&self.newest.odom, odom.header.stamp);
                planner.on_odom(&odom, self.arrival(now, &info))
            },
            |e| throttle.report("odom", format!("{e:?}")),
        );
        drain_reader(
            &self.scan,
            |scan, info| self.on_scan(planner, stats, &scan, &info, now),
            |e| throttle.report("scan", format!("{e:?}")),
        );
        let mut rejected = Vec::new();
        drain_reader(
            &self.limit,
            |l, _| {
                if let Err(e) = planner.on_speed_limit(&l) {
                    rejected.push(e);
                }
            },
            |e| throttle.report("speed_limit", format!("{e:?}")),
        );
        for e in rejected {
            throttle.report("speed_limit", format!("ignored: {e}"));
        }
        drain_reader(
            &self.plan,
            |path, _| {
                if let Some(l) = ctl.on_plan_topic(planner, path) {
                    info!("{l}");
                }
            },
            |e| throttle.report("plan", format!("{e:?}")),
        );
        if let Some(sub) = &self.goal_pose {
            drain_reader(
                sub,
                |pose, _| {
                    if let Some(l) = ctl.on_goal_pose(planner, pose) {
                        info!("{l}");
                    }
                },
                |e| throttle.report("goal_pose", format!("{e:?}")),
            );
        }
    }
}

fn finish<G: Clone>(
    goals: &mut Vec<(u64, ExecutingGoalHandle<G>)>,
    res_tx: &mpsc::UnboundedSender<(ExecutingGoalHandle<G>, GoalEnd)>,
    f: Finished<u64>,
) {
    if let Some(i) = goals.iter().position(|(k, _)| *k == f.goal) {
        let (_, h) = goals.swap_remove(i);
        let _ = res_tx.send((h, f.end));
    }
}

struct Publisher {
    cmd: CmdVelPub,
    goal: ros2_client::Publisher<Wire<msgs::PoseStamped>>,
    base_frame: String,
    /// Whether a `local_goal` subscriber has matched at least once.
    goal_matched: std::cell::Cell<bool>,
    /// `local_goal`s skipped since the last one written while no subscriber was matched.
    goal_unheard: std::cell::Cell<u32>,
    /// The `/diagnostics` writer and its reporter (none with `diagnostic_period = 0`).
    diag: Option<(ros2_client::Publisher<Wire<msgs::DiagnosticArray>>, RefCell<Diagnostics>)>,
}

/// With no matched `local_goal` subscriber, write one in this many (a DDS write wakes RustDDS's event loop
/// even when nobody listens; the occasional write keeps RViz fed should a match event be missed).
const UNHEARD_GOAL_EVERY: u32 = 10;

impl Publisher {
    /// Publish a body-frame velocity; returns whether the write succeeded (failures are logged).
    fn cmd_vel(&self, v: [f32; 2], now: f64) -> bool {
        let twist = msgs::Twist {
            linear: msgs::Vector3 { x: v[0] as f64, y: v[1] as f64, z: 0.0 },
            angular: msgs::Vector3::default(),
        };
        let r = match &self.cmd {
            CmdVelPub::Plain(p) => p.publish(Wire(twist)).map_err(|e| format!("{e:?}")),
            CmdVelPub::Stamped(p) => {
                p.publish(Wire(msgs::TwistStamped { header: self.header(now), twist })).map_err(|e| format!("{e:?}"))
            }
        };
        match r {
            Ok(()) => true,
            Err(e) => {
                warn!("cmd_vel: write failed: {e}");
                false
            }
        }
    }

    /// Publish the lookahead point for RViz: every tick while someone subscribes, else one tick in
    /// [`UNHEARD_GOAL_EVERY`].
    fn local_goal(&self, g: [f64; 2], now: f64, node: &Node) {
        if !self.goal_matched.get() || self.goal.get_subscription_count(node) == 0 {
            let n = self.goal_unheard.get();
            self.goal_unheard.set((n + 1) % UNHEARD_GOAL_EVERY);
            if n != 0 {
                return;
            }
        }
        let msg = msgs::PoseStamped {
            header: self.header(now),
            pose: msgs::Pose {
                position: msgs::Point { x: g[0], y: g[1], z: 0.0 },
                orientation: msgs::Quaternion::IDENTITY,
            },
        };
        if let Err(e) = self.goal.publish(Wire(msg)) {
            debug!("local_goal: write failed: {e:?}");
        }
    }

    /// After a tick: the `/diagnostics` report, when it is due or the controller's state changed.
    fn diagnostics(&self, health: &Health<'_>, stats: &RunStats, mono: f64, now: f64) {
        let Some((writer, reporter)) = &self.diag else { return };
        if let Some(report) = reporter.borrow_mut().after_tick(health, loop_counters(stats), mono, ros_time(now)) {
            if let Err(e) = writer.publish(Wire(report)) {
                debug!("/diagnostics: write failed: {e:?}");
            }
        }
    }

    /// The last `/diagnostics` report: the node is shutting down.
    fn diagnostics_shutdown(&self, stats: &RunStats, now: f64) {
        let Some((writer, reporter)) = &self.diag else { return };
        if let Err(e) = writer.publish(Wire(reporter.borrow().shutdown(loop_counters(stats), ros_time(now)))) {
            debug!("/diagnostics: write failed: {e:?}");
        }
    }

    fn header(&self, now: f64) -> msgs::Header {
        msgs::Header::new(ros_time(now), self.base_frame.clone())
    }
}

/// The counters `/diagnostics` reports, from the run's statistics.
fn loop_counters(stats: &RunStats) -> LoopCounters {
    LoopCounters { ticks: stats.ticks, ticks_missed: stats.ticks_missed, dds_rebuilds: stats.transport_restarts }
}

/// ROS time in seconds as a message stamp.
fn ros_time(now: f64) -> msgs::Time {
    msgs::Time::from_nanos((now * 1e9) as i64)
}

/// A future that resolves on Ctrl-C (SIGINT) or SIGTERM (what `ros2 launch` and systemd send).
pub async fn shutdown_signal() {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        match signal(SignalKind::terminate()) {
            Ok(mut term) => {
                tokio::select! {
                    _ = tokio::signal::ctrl_c() => {}
                    _ = term.recv() => {}
                }
            }
            Err(e) => {
                warn!("cannot install a SIGTERM handler ({e}); only Ctrl-C stops the node cleanly");
                let _ = tokio::signal::ctrl_c().await;
            }
        }
    }
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
    }
    info!("signal received");
}

/// Build the single-threaded runtime and run `f` in a `LocalSet` to completion.
pub fn block_on_local<F: Future>(f: F) -> Result<F::Output, NodeError> {
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    let local = tokio::task::LocalSet::new();
    Ok(local.block_on(&rt, f))
}

/// Set up logging, resolve the command line, build the planner with `make`, and run until SIGINT/SIGTERM.
pub fn run_main<P, F>(argv: Vec<String>, make: F) -> Result<RunStats, NodeError>
where
    P: PlannerCore,
    F: FnOnce(&NodeSetup) -> Result<P, String>,
{
    // RustDDS and ros2-client log routine events (large datagrams, requests without a related sample
    // identity) at warn level; keep the node's own log readable unless the user asks for them via RUST_LOG.
    // udp_listener's only error is at exit with a loopback-only config: RustDDS 0.15 leaves the multicast
    // group on INADDR_ANY after joining it on 127.0.0.1, which fails harmlessly.
    let _ = env_logger::Builder::from_env(
        env_logger::Env::default()
            .default_filter_or("info,rustdds=error,rustdds::network::udp_listener=off,ros2_client=error"),
    )
    .try_init();
    let setup = NodeSetup::from_args(argv)?;
    let planner = make(&setup).map_err(NodeError::Planner)?;
    let stats = block_on_local(run(&setup, planner, RunOptions::default(), shutdown_signal()))??;
    info!(
        "stopped after {} ticks, {} cmd_vel messages; {} control periods skipped because a tick came late",
        stats.ticks, stats.cmd_vel_published, stats.ticks_missed
    );
    Ok(stats)
}

/// What `local_planner --help` prints: the command line, the topics and every declared parameter with its
/// type, default and meaning (from [`NodeParams::specs`], so it cannot drift from the code).
pub fn usage() -> String {
    use super::args::ParamValue as V;
    let mut s = String::from(
        "local_planner: the DFPS-Nav ROS 2 local planner (node dfps_nav_local_planner)\n\n\
         Usage: ros2 run dfps_nav local_planner [--ros-args [-p NAME:=VALUE]... [--params-file FILE]... \
         [-r FROM:=TO]...]\n\n\
         Topics (relative names follow the namespace; remap any with -r NAME:=NEW):\n  \
         in:  scan (sensor_msgs/LaserScan), odom (nav_msgs/Odometry), plan (nav_msgs/Path), /tf, /tf_static,\n       \
         speed_limit (nav2_msgs/SpeedLimit), goal_pose (geometry_msgs/PoseStamped, with accept_goal_pose)\n  \
         out: cmd_vel (geometry_msgs/Twist, or TwistStamped), local_goal (geometry_msgs/PoseStamped),\n       \
         /diagnostics (diagnostic_msgs/DiagnosticArray), local_plan and received_global_plan (nav_msgs/Path),\n       \
         ~/policy_scan (sensor_msgs/LaserScan: the bins the policy sees)\n  \
         action server: follow_path (nav2_msgs/action/FollowPath)\n\n\
         Parameters (-p NAME:=VALUE or a params file; launch_docs/config/local_planner.yaml lists them all):\n",
    );
    for p in NodeParams::specs() {
        let (ty, default) = match &p.default {
            V::Bool(b) => ("bool", b.to_string()),
            V::Int(i) => ("int", i.to_string()),
            V::Double(d) => ("double", format!("{d:?}")),
            V::Str(t) => ("string", format!("{t:?}")),
            V::Other(t) => ("other", t.clone()),
        };
        s += &format!("  {} ({ty}, default {default})\n      {}\n", p.name, p.doc);
    }
    s += "\nEnvironment: ROS_DOMAIN_ID, ROS_LOCALHOST_ONLY=1, ROS_AUTOMATIC_DISCOVERY_RANGE (LOCALHOST | SUBNET | OFF).\n\
          More: launch_docs/README.md (install, Nav2 without controller_server, behaviour, errors).\n";
    s
}

/// Entry point of the `local_planner` binary: `--help` / `-h` (before any `--ros-args`) prints [`usage`];
/// otherwise [`run_main`], errors printed as one line, exit code 1.
pub fn main_with<P, F>(argv: Vec<String>, make: F) -> std::process::ExitCode
where
    P: PlannerCore,
    F: FnOnce(&NodeSetup) -> Result<P, String>,
{
    if argv.iter().take_while(|a| *a != "--ros-args").any(|a| a == "--help" || a == "-h") {
        print!("{}", usage());
        return std::process::ExitCode::SUCCESS;
    }
    match run_main(argv, make) {
        Ok(_) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::node::args::ParamValue as Declared;

    /// `--help` names every declared parameter with its default.
    #[test]
    fn usage_lists_every_parameter_and_topic() {
        let u = usage();
        for s in NodeParams::specs() {
            assert!(u.contains(&format!("  {} (", s.name)), "`{}` missing from --help", s.name);
        }
        for t in [
            "scan",
            "odom",
            "plan",
            "/tf_static",
            "goal_pose",
            "cmd_vel",
            "/diagnostics",
            "follow_path",
            "local_plan",
            "received_global_plan",
            "~/policy_scan",
        ] {
            assert!(u.contains(t), "{t}");
        }
        assert!(u.contains("max_speed (double, default 0.5)"), "{u}");
    }

    /// `ros2 param get/list` see every declared parameter, with its declared type and, at the defaults, its
    /// declared default (three lists name the parameters: specs, from_values and this one).
    #[test]
    fn the_parameter_services_serve_every_declared_parameter() {
        let served = current_values(&NodeParams::default());
        let specs = NodeParams::specs();
        let declared: Vec<&str> = specs.iter().map(|s| s.name).collect();
        assert_eq!(served.len(), declared.len(), "served {:?}, declared {declared:?}", served.keys());
        for s in &specs {
            let v = served.get(s.name).unwrap_or_else(|| panic!("`{}` is declared but not served", s.name));
            let same = match (&s.default, v) {
                (Declared::Double(a), ParameterValue::Double(b)) => a == b,
                (Declared::Int(a), ParameterValue::Integer(b)) => a == b,
                (Declared::Bool(a), ParameterValue::Boolean(b)) => a == b,
                (Declared::Str(a), ParameterValue::String(b)) => a == b,
                _ => false,
            };
            assert!(same, "`{}`: declared {:?}, served {v:?}", s.name, s.default);
        }
    }
}
