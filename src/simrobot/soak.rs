//! The fault-injection soak (`dfps-nav sim-robot --faults SPEC`): the sim-robot drives a running node over DDS
//! in real time, goal after goal, while a [`Schedule`] breaks its inputs, and measures what the node does.
//!
//! Unlike the lock-step loop of [`super::dds`], this is a robot on a wall clock, as the node meets one in
//! deployment: every 10 ms `/clock` advances 10 ms (`use_sim_time`; a clock jump adds its offset), every
//! 100 ms the base applies the newest `cmd_vel` (none for 0.5 s: it stops, as a base controller's command
//! timeout does), the simulator steps and `/scan`, `/odom` and `/tf` go out. Goals go on `/plan` (the node's
//! topic mode, in which a stopped path waits for its inputs to come back; a `follow_path` goal would be
//! aborted after `failure_tolerance` instead), one episode after the other until the soak ends.
//!
//! **What is measured**, in wall time at the robot's `cmd_vel` reader, per fault occurrence: the *onset* is the
//! first publication the fault alters (a scan not sent, a NaN scan, a jumped clock), the *clear* the first one
//! it no longer does. A stop is the first zero command after the onset, a resume the first non-zero command
//! after the clear. An occurrence counts only if the robot was being driven at its onset (a non-zero command
//! in the 0.25 s before) and its episode did not end before the stop; the rest are reported as not measured.
//! The node's resident memory is read from `/proc/PID/status` every `rss_period_s` and fitted by least squares
//! after `warmup_s`.

use super::dds::{end_side_tasks, SimRobotError};
use super::faults::{nan_inf_ranges, odom_jump_offset, Expect, FaultKind, Schedule};
use super::robot::{SimRobot, SimRobotConfig};
pub use super::soak_report::{percentile, rss_mb, slope, EventReport, KindReport, RssReport, SoakReport};
use super::Job;
use crate::node::dds_env::DdsEnv;
use crate::node::dds_watch::DdsWatch;
use crate::node::harness::{publisher, qos, subscription};
use crate::node::run::{Clock, NodeError};
use crate::node::Wire;
use crate::sim::{Outcome, Scenario, SimConfig};
use futures::StreamExt;
use msg_bridge::msgs::{self, Time};
use ros2_client::{Node, NodeName, NodeOptions, Publisher};
use std::time::{Duration, Instant};
use tokio::sync::mpsc;

/// How many writers a command reader has matched.
type PublisherCount = Box<dyn Fn(&Node) -> usize>;

/// The robot's base period: `/clock` resolution, and the plan flood's time grid.
const BASE_MS: u64 = 10;
/// Sensor and physics steps every this many base periods (the simulator's dt, 0.1 s).
const STEP_EVERY: u64 = 10;
/// A base controller stops when it has heard no command for this long, s.
const CMD_TIMEOUT_S: f64 = 0.5;
/// The robot counts as driven at an onset if a non-zero command came this shortly before it, s.
const DRIVING_WINDOW_S: f64 = 0.25;
/// Below this speed a command is a stop, m/s (the node stops with exact zeros).
const ZERO: f64 = 1e-9;

/// What the soak runs against the node.
#[derive(Debug, Clone)]
pub struct SoakOptions {
    /// Domain and discovery range.
    pub dds: DdsEnv,
    /// `cmd_vel` is `TwistStamped`; else `Twist`.
    pub stamped_cmd_vel: bool,
    /// The faults and the criteria.
    pub schedule: Schedule,
    /// Scenario families, alternated episode by episode.
    pub scenarios: Vec<Scenario>,
    /// Seed of the episode set.
    pub seed: u64,
    /// The node's process, for its memory and to see it is still alive at the end.
    pub node_pid: Option<u32>,
    /// How long to wait for the node's readers and writers.
    pub discovery_timeout: Duration,
}

fn create<T>(what: &str, r: Result<T, impl std::fmt::Debug>) -> Result<T, NodeError> {
    r.map_err(|e| NodeError::Create { what: what.to_string(), reason: format!("{e:?}") })
}

/// The publishers a driver process owns: deleted and created again by `publisher_restart`.
struct Drivers {
    scan: Publisher<Wire<msgs::LaserScan>>,
    odom: Publisher<Wire<msgs::Odometry>>,
    tf: Publisher<Wire<msgs::TFMessage>>,
}

impl Drivers {
    fn new(node: &mut Node) -> Result<Self, NodeError> {
        Ok(Self {
            scan: publisher::<msgs::LaserScan>(node, "/scan", qos(false, false, 5))?,
            odom: publisher::<msgs::Odometry>(node, "/odom", qos(true, false, 10))?,
            tf: publisher::<msgs::TFMessage>(node, "/tf", qos(true, false, 100))?,
        })
    }
}

/// Whether process `pid` exists and is not a zombie.
fn alive(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .ok()
        .and_then(|s| s.rsplit_once(')').map(|(_, rest)| !rest.trim_start().starts_with('Z')))
        .unwrap_or(false)
}

/// The measurement of one occurrence while it runs.
#[derive(Debug, Clone)]
struct Obs {
    expect: Expect,
    onset: Option<f64>,
    clear: Option<f64>,
    driving_at_onset: bool,
    episode_ended: bool,
    stop: Option<f64>,
    resume: Option<f64>,
    zero_commands: u32,
    zero_since: Option<f64>,
    longest_stop: f64,
}

impl Obs {
    fn new(expect: Expect) -> Self {
        Self {
            expect,
            onset: None,
            clear: None,
            driving_at_onset: false,
            episode_ended: false,
            stop: None,
            resume: None,
            zero_commands: 0,
            zero_since: None,
            longest_stop: 0.0,
        }
    }

    /// The episode ended at a time the occurrence is still being watched. Before a stop, a zero command is
    /// the node ending the path, not the fault's stop; a plan flood is judged up to here.
    fn on_episode_end(&mut self) {
        if self.onset.is_some() && self.clear.is_none() && (self.stop.is_none() || self.expect == Expect::KeepDriving) {
            self.episode_ended = true;
        }
    }

    /// A command `v` received at `t`, with the observation window ending at `window_end`.
    fn on_command(&mut self, t: f64, v: [f64; 2], window_end: f64) {
        let Some(onset) = self.onset else { return };
        if t < onset || t > window_end || (self.episode_ended && self.expect == Expect::KeepDriving) {
            return;
        }
        let zero = v[0].hypot(v[1]) < ZERO;
        if zero {
            // A clock jump may stop the robot or not: what counts is how long (`longest_stop`).
            if self.stop.is_none() && !self.episode_ended && self.expect != Expect::Recover {
                self.stop = Some(t - onset);
            }
            if self.clear.is_none_or(|c| t < c) {
                self.zero_commands += 1;
            }
            self.zero_since.get_or_insert(t);
        } else {
            if let Some(z) = self.zero_since.take() {
                self.longest_stop = self.longest_stop.max(t - z);
            }
            if let Some(c) = self.clear {
                if t >= c && self.resume.is_none() {
                    self.resume = Some(t - c);
                }
            }
        }
    }
}

/// Run the soak against the node on `opts.dds`. Must be called inside a `tokio::task::LocalSet` on a
/// current-thread runtime (see `node::run::block_on_local`).
pub async fn run_soak(
    opts: &SoakOptions,
    sim: &SimConfig,
    robot_cfg: &SimRobotConfig,
    mut progress: impl FnMut(f64, u64),
) -> Result<SoakReport, SimRobotError> {
    let (ctx, watch) = DdsWatch::around(|| opts.dds.context());
    let ctx = ctx.map_err(NodeError::from)?;
    let name = NodeName::new("/", "dfps_nav_soak_robot")
        .map_err(|e| NodeError::Name { name: "dfps_nav_soak_robot".into(), reason: format!("{e:?}") })?;
    let mut node = create("the soak robot node", ctx.new_node(name, NodeOptions::new().enable_rosout(false)))?;
    let spinner = create("the soak robot spinner", node.spinner())?;
    let mut tasks = vec![tokio::task::spawn_local(async move {
        let _ = spinner.spin().await;
    })];
    let tf_static_pub = publisher::<msgs::TFMessage>(&mut node, "/tf_static", qos(true, true, 1))?;
    let clock_pub = publisher::<Clock>(&mut node, "/clock", qos(true, false, 1))?;
    let plan_pub = publisher::<msgs::Path>(&mut node, "/plan", qos(true, false, 1))?;
    let mut drivers = Some(Drivers::new(&mut node)?);

    // Every command with the instant it was read, taken in the reader task (not when the loop gets to it).
    let (cmd_tx, mut cmd_rx) = mpsc::unbounded_channel::<(Instant, [f64; 2])>();
    let cmd_writers: PublisherCount = if opts.stamped_cmd_vel {
        command_reader(&mut node, &mut tasks, |t: &msgs::TwistStamped| [t.twist.linear.x, t.twist.linear.y], &cmd_tx)?
    } else {
        command_reader(&mut node, &mut tasks, |t: &msgs::Twist| [t.linear.x, t.linear.y], &cmd_tx)?
    };
    drop(cmd_tx);

    let result = async {
        let t_disc = Instant::now();
        loop {
            let d = drivers.as_ref().expect("created above");
            let missing: Vec<&str> = [
                ("a /scan reader", d.scan.get_subscription_count(&node)),
                ("an /odom reader", d.odom.get_subscription_count(&node)),
                ("a /tf reader", d.tf.get_subscription_count(&node)),
                ("a /tf_static reader", tf_static_pub.get_subscription_count(&node)),
                ("a /clock reader (use_sim_time)", clock_pub.get_subscription_count(&node)),
                ("a /plan reader", plan_pub.get_subscription_count(&node)),
                ("a /cmd_vel writer of the expected type", cmd_writers(&node)),
            ]
            .into_iter()
            .filter(|(_, n)| *n == 0)
            .map(|(t, _)| t)
            .collect();
            if missing.is_empty() {
                break;
            }
            if t_disc.elapsed() > opts.discovery_timeout {
                return Err(SimRobotError::NoNode {
                    domain: opts.dds.domain_id,
                    waited_s: t_disc.elapsed().as_secs_f64(),
                    what: format!("missing {}", missing.join(", ")),
                });
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        soak_loop(
            opts,
            sim,
            robot_cfg,
            &mut node,
            &mut drivers,
            &tf_static_pub,
            &clock_pub,
            &plan_pub,
            &mut cmd_rx,
            &mut progress,
        )
        .await
    }
    .await;
    drop(drivers);
    end_side_tasks(tasks, watch.as_ref(), result).await
}

/// The episodes in soak order: scenario by scenario, episode index rising, forever.
struct Episodes<'a> {
    scenarios: &'a [Scenario],
    seed: u64,
    k: u64,
}

impl Episodes<'_> {
    fn next_job(&mut self) -> Job {
        let n = self.scenarios.len().max(1) as u64;
        let scenario = self.scenarios.get((self.k % n) as usize).copied().unwrap_or(Scenario::Static);
        let job = Job { scenario, seed: self.seed, episode: self.k / n };
        self.k += 1;
        job
    }
}

#[allow(clippy::too_many_arguments)]
async fn soak_loop(
    opts: &SoakOptions,
    sim: &SimConfig,
    robot_cfg: &SimRobotConfig,
    node: &mut Node,
    drivers: &mut Option<Drivers>,
    tf_static_pub: &Publisher<Wire<msgs::TFMessage>>,
    clock_pub: &Publisher<Wire<Clock>>,
    plan_pub: &Publisher<Wire<msgs::Path>>,
    cmd_rx: &mut mpsc::UnboundedReceiver<(Instant, [f64; 2])>,
    progress: &mut impl FnMut(f64, u64),
) -> Result<SoakReport, SimRobotError> {
    let sched = &opts.schedule;
    let crit = &sched.criteria;
    let mut episodes = Episodes { scenarios: &opts.scenarios, seed: opts.seed, k: 0 };
    let new_robot = |episodes: &mut Episodes<'_>| -> Result<SimRobot, SimRobotError> {
        let job = episodes.next_job();
        Ok(SimRobot::new(sim, robot_cfg, job.scenario, job.seed, job.episode)?)
    };
    let mut robot = new_robot(&mut episodes)?;
    let _ = tf_static_pub.publish(Wire(robot.tf_static()));

    let mut obs: Vec<Obs> = sched.events.iter().map(|e| Obs::new(e.kind.expect())).collect();
    let mut last_event: Option<usize> = None;
    let (mut n_episodes, mut goals, mut collisions, mut timeouts) = (0u64, 0u64, 0u64, 0u64);
    let (mut commands, mut steps) = (0u64, 0u64);
    let mut latest: Option<(f64, [f64; 2])> = None;
    let mut last_drive: Option<f64> = None;
    let mut jump_k = 0u64;
    let mut rss = Vec::<[f64; 4]>::new();
    let mut next_rss = 0.0f64;

    let base_ns = (BASE_MS * 1_000_000) as i64;
    // Sim time starts at 1 s (a node that has seen no /clock reads 0); the clock jump adds its offset.
    let mut sim_ns: i64 = 1_000_000_000;
    let mut interval = tokio::time::interval(Duration::from_millis(BASE_MS));
    interval.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let t0 = Instant::now();
    let secs = |at: Instant| at.saturating_duration_since(t0).as_secs_f64();
    let mut started = false;
    let mut k: u64 = 0;
    loop {
        interval.tick().await;
        let t = secs(Instant::now());
        if t >= sched.duration_s {
            break;
        }
        // Commands first: each is attributed to the occurrences whose window holds its arrival.
        while let Ok((at, v)) = cmd_rx.try_recv() {
            let ta = secs(at);
            commands += 1;
            for (o, e) in obs.iter_mut().zip(&sched.events) {
                o.on_command(ta, v, e.end_s + crit.resume_within_s + 1.0);
            }
            if v[0].hypot(v[1]) >= ZERO {
                last_drive = Some(ta);
            }
            latest = Some((ta, v));
        }
        if let Some(pid) = opts.node_pid.filter(|_| t >= next_rss) {
            if let Some([all, anon, file]) = rss_mb(pid) {
                rss.push([t, all, anon, file]);
            }
            next_rss += crit.rss_period_s;
        }

        let active = sched.active_at(t);
        let kind = active.map(|(_, e)| e.kind);
        let step_tick = k % STEP_EVERY == 0;
        // Does this tick carry a publication the fault alters (for sensor faults: a sensor step)?
        let applies = |kind: FaultKind| match kind {
            // The drivers leave at once, but the first sensor step they miss is the onset.
            FaultKind::ClockJump | FaultKind::PlanFlood => true,
            _ => step_tick,
        };
        // Onset and clear, stamped when the first altered (or first clean) publication goes out.
        if let Some((i, e)) = active {
            if obs[i].onset.is_none() && applies(e.kind) {
                obs[i].onset = Some(t);
                obs[i].driving_at_onset = last_drive.is_some_and(|d| t - d <= DRIVING_WINDOW_S)
                    && latest.is_some_and(|(_, v)| v[0].hypot(v[1]) >= ZERO);
            }
        }
        if let Some(j) = last_event.filter(|&j| active.is_none_or(|(i, _)| i != j)) {
            if obs[j].onset.is_some() && obs[j].clear.is_none() && applies(sched.events[j].kind) {
                obs[j].clear = Some(t);
                last_event = None;
            }
        }
        if let Some((i, _)) = active {
            last_event = Some(i);
        }

        // The driver processes leave and come back.
        match (kind == Some(FaultKind::PublisherRestart), drivers.is_some()) {
            (true, true) => *drivers = None,
            (false, false) => *drivers = Some(Drivers::new(node)?),
            _ => {}
        }

        let offset_ns = match active {
            Some((_, e)) if e.kind == FaultKind::ClockJump => (e.magnitude * 1e9).round() as i64,
            _ => 0,
        };
        sim_ns += base_ns;
        let stamp = Time::from_nanos(sim_ns + offset_ns);
        let _ = clock_pub.publish(Wire(Clock { clock: stamp }));

        if !started {
            let _ = plan_pub.publish(Wire(robot.plan(stamp)));
            started = true;
        }
        if let Some((_, e)) = active.filter(|(_, e)| e.kind == FaultKind::PlanFlood) {
            let every = ((1000.0 / e.magnitude) / BASE_MS as f64).round().max(1.0) as u64;
            if k % every == 0 {
                let _ = plan_pub.publish(Wire(robot.plan(stamp)));
            }
        }

        if step_tick {
            // The base: the newest command, unless it is older than its timeout.
            let cmd = match latest {
                Some((ta, v)) if t - ta <= CMD_TIMEOUT_S => v,
                _ => [0.0, 0.0],
            };
            if let Some(rec) = robot.apply(cmd) {
                n_episodes += 1;
                match rec.outcome {
                    Outcome::Success => goals += 1,
                    Outcome::Collision => collisions += 1,
                    Outcome::Timeout => timeouts += 1,
                }
                for o in &mut obs {
                    o.on_episode_end();
                }
                // The next goal: the node stops on the empty path and goes idle, then takes the new one.
                let _ = plan_pub.publish(Wire(super::empty_plan(stamp)));
                robot = new_robot(&mut episodes)?;
                let _ = plan_pub.publish(Wire(robot.plan(stamp)));
                latest = None;
                progress(t, goals);
            }
            steps += 1;
            if let Some(d) = drivers.as_ref() {
                publish_sensors(d, &robot, stamp, active.map(|(_, e)| e), &mut jump_k);
            }
        }
        k += 1;
    }
    let node_alive = opts.node_pid.map(alive);
    Ok(report(opts, obs, rss, node_alive, [n_episodes, goals, collisions, timeouts, commands, steps]))
}

/// One sensor step on the wire, altered by the active fault.
fn publish_sensors(
    d: &Drivers,
    robot: &SimRobot,
    stamp: Time,
    fault: Option<&super::faults::FaultEvent>,
    jump_k: &mut u64,
) {
    let kind = fault.map(|e| e.kind);
    let magnitude = fault.map_or(0.0, |e| e.magnitude);
    let mut tf = robot.tf(stamp);
    let mut odom = robot.odom(stamp);
    match kind {
        Some(FaultKind::TfGap) => tf.transforms.retain(|t| t.child_frame_id != "base_link"),
        Some(FaultKind::TfStale) => {
            let old = Time::from_nanos(stamp.to_nanos() - (magnitude * 1e9).round() as i64);
            for t in &mut tf.transforms {
                t.header.stamp = old;
            }
        }
        Some(FaultKind::OdomJump) => {
            let [dx, dy] = odom_jump_offset(*jump_k, magnitude);
            *jump_k += 1;
            odom.pose.pose.position.x += dx;
            odom.pose.pose.position.y += dy;
            for t in tf.transforms.iter_mut().filter(|t| t.child_frame_id == "base_link") {
                t.transform.translation.x += dx;
                t.transform.translation.y += dy;
            }
        }
        _ => {}
    }
    let _ = d.tf.publish(Wire(tf));
    let _ = d.odom.publish(Wire(odom));
    if kind != Some(FaultKind::ScanDropout) {
        let mut scan = robot.scan(stamp);
        match kind {
            Some(FaultKind::ScanNan) => scan.ranges.fill(f32::NAN),
            Some(FaultKind::ScanNanInf) => scan.ranges = nan_inf_ranges(scan.ranges.len()),
            _ => {}
        }
        let _ = d.scan.publish(Wire(scan));
    }
}

/// Judge every occurrence and sum up per kind.
fn report(
    opts: &SoakOptions,
    obs: Vec<Obs>,
    rss: Vec<[f64; 4]>,
    node_alive: Option<bool>,
    [episodes, goals_reached, collisions, timeouts, commands_received, steps]: [u64; 6],
) -> SoakReport {
    let sched = &opts.schedule;
    let c = &sched.criteria;
    let mut events = Vec::with_capacity(obs.len());
    for (mut o, e) in obs.into_iter().zip(&sched.events) {
        let window_end = o.clear.map_or(sched.duration_s, |c2| c2 + c.resume_within_s).min(sched.duration_s);
        if let Some(z) = o.zero_since.take() {
            o.longest_stop = o.longest_stop.max(window_end - z);
        }
        let expect = e.kind.expect();
        // A plan flood is judged up to its episode's end; a stop only if the episode did not end first.
        let measured = o.onset.is_some()
            && o.clear.is_some()
            && o.driving_at_onset
            && !(o.episode_ended && expect == Expect::Stop && o.stop.is_none());
        let failure = if !measured {
            None
        } else {
            match expect {
                Expect::Stop => match (o.stop, o.resume) {
                    (None, _) => Some("no zero command".to_string()),
                    (Some(s), _) if s > c.stop_within_s => Some(format!(
                        "stopped {:.0} ms after the onset (limit {:.0} ms)",
                        s * 1e3,
                        c.stop_within_s * 1e3
                    )),
                    (_, None) => Some(format!("no driving within {} s of the clear", c.resume_within_s)),
                    (_, Some(r)) if r > c.resume_within_s => Some(format!("resumed {r:.2} s after the clear")),
                    _ => None,
                },
                Expect::KeepDriving => {
                    (o.zero_commands > 0).then(|| format!("{} zero commands while it lasted", o.zero_commands))
                }
                Expect::Recover => {
                    // Driving again after the clear, unless the episode ended meanwhile (then the longest stop
                    // still bounds how long the jump held the robot).
                    if !o.episode_ended && o.resume.is_none_or(|r| r > c.resume_within_s) {
                        Some(format!("no driving within {} s of the clear", c.resume_within_s))
                    } else if o.longest_stop > c.resume_within_s {
                        Some(format!("stopped for {:.2} s", o.longest_stop))
                    } else {
                        None
                    }
                }
            }
        };
        events.push(EventReport {
            kind: e.kind,
            scheduled_s: e.start_s,
            onset_s: o.onset,
            clear_s: o.clear,
            driving_at_onset: o.driving_at_onset,
            episode_ended: o.episode_ended,
            stop_latency_s: o.stop,
            resume_latency_s: o.resume,
            zero_commands: o.zero_commands,
            longest_stop_s: o.longest_stop,
            measured,
            failure,
        });
    }

    let mut failures = Vec::new();
    let mut kinds = Vec::new();
    for kind in FaultKind::ALL {
        let ev: Vec<&EventReport> = events.iter().filter(|e| e.kind == kind).collect();
        if ev.is_empty() {
            continue;
        }
        let m: Vec<&&EventReport> = ev.iter().filter(|e| e.measured).collect();
        let stops: Vec<f64> = m.iter().filter_map(|e| e.stop_latency_s).collect();
        let resumes: Vec<f64> = m.iter().filter_map(|e| e.resume_latency_s).collect();
        let max = |v: &[f64]| v.iter().copied().fold(None, |a: Option<f64>, x| Some(a.map_or(x, |a| a.max(x))));
        let failed: Vec<&&&EventReport> = m.iter().filter(|e| e.failure.is_some()).collect();
        for f in &failed {
            failures.push(format!(
                "{} at {:.1} s: {}",
                kind,
                f.onset_s.unwrap_or(f.scheduled_s),
                f.failure.as_deref().unwrap_or_default()
            ));
        }
        if m.is_empty() {
            failures.push(format!(
                "{kind}: none of its {} occurrences was measured (the robot was not being driven at the onset)",
                ev.len()
            ));
        }
        kinds.push(KindReport {
            kind,
            expect: kind.expect(),
            scheduled: ev.len(),
            measured: m.len(),
            stopped: stops.len(),
            stop_latency_max_s: max(&stops),
            stop_latency_p99_s: percentile(&stops, 0.99),
            stop_latency_mean_s: (!stops.is_empty()).then(|| stops.iter().sum::<f64>() / stops.len() as f64),
            resumed: resumes.iter().filter(|&&r| r <= c.resume_within_s).count(),
            resume_latency_max_s: max(&resumes),
            zero_commands: m.iter().map(|e| e.zero_commands as u64).sum(),
            longest_stop_s: m.iter().map(|e| e.longest_stop_s).fold(0.0, f64::max),
            failed: failed.len(),
        });
    }

    let after =
        |col: usize| -> Vec<[f64; 2]> { rss.iter().filter(|p| p[0] >= c.warmup_s).map(|p| [p[0], p[col]]).collect() };
    let ends = |col: usize| rss.first().zip(rss.last()).map(|(a, b)| [a[col], b[col]]);
    let rss_report = RssReport {
        samples: rss.len(),
        start_mb: rss.first().map(|p| p[1]),
        after_warmup_mb: after(1).first().map(|p| p[1]),
        end_mb: rss.last().map(|p| p[1]),
        max_mb: rss.iter().map(|p| p[1]).fold(None, |a: Option<f64>, x| Some(a.map_or(x, |a| a.max(x)))),
        slope_mb_per_h: slope(&after(1)).map(|s| s * 3600.0),
        anon_slope_mb_per_h: slope(&after(2)).map(|s| s * 3600.0),
        anon_mb: ends(2),
        file_mb: ends(3),
        series: rss,
    };
    if opts.node_pid.is_some() {
        match rss_report.slope_mb_per_h {
            Some(s) if s > c.max_rss_growth_mb_per_h => failures.push(format!(
                "node RSS grows {s:.3} MB/h after the warm-up (limit {} MB/h)",
                c.max_rss_growth_mb_per_h
            )),
            None => failures.push("fewer than 3 RSS samples after the warm-up: no growth figure".into()),
            _ => {}
        }
    }
    if node_alive == Some(false) {
        failures.push("the node's process is gone (it exited or panicked during the soak)".into());
    }
    if goals_reached < c.min_goals {
        failures.push(format!("{goals_reached} goals reached, fewer than criteria.min_goals = {}", c.min_goals));
    }
    SoakReport {
        duration_s: sched.duration_s,
        criteria: c.clone(),
        episodes,
        goals_reached,
        collisions,
        timeouts,
        commands_received,
        steps,
        kinds,
        events,
        rss: rss_report,
        node_alive,
        failures,
    }
}

/// A base controller's reliable `/cmd_vel` reader of type `T`: a task sends each command, as `read` makes it,
/// with the instant it was read; returns the reader's publisher count.
fn command_reader<T>(
    node: &mut Node,
    tasks: &mut Vec<tokio::task::JoinHandle<()>>,
    read: impl Fn(&T) -> [f64; 2] + 'static,
    tx: &mpsc::UnboundedSender<(Instant, [f64; 2])>,
) -> Result<PublisherCount, NodeError>
where
    T: msg_bridge::msgs::RosMessage + 'static,
    Wire<T>: serde::de::DeserializeOwned,
{
    let sub = std::rc::Rc::new(subscription::<T>(node, "/cmd_vel", qos(true, false, 10))?);
    let s2 = std::rc::Rc::clone(&sub);
    let tx = tx.clone();
    tasks.push(tokio::task::spawn_local(async move {
        let s = s2.async_stream();
        futures::pin_mut!(s);
        while let Some(r) = s.next().await {
            if let Ok((Wire(t), _)) = r {
                let _ = tx.send((Instant::now(), read(&t)));
            }
        }
    }));
    Ok(Box::new(move |node: &Node| sub.get_publisher_count(node)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slope_and_percentile() {
        let pts: Vec<[f64; 2]> = (0..10).map(|i| [i as f64, 3.0 + 0.5 * i as f64]).collect();
        assert!((slope(&pts).unwrap() - 0.5).abs() < 1e-12);
        assert_eq!(slope(&pts[..2]), None);
        assert_eq!(slope(&[[1.0, 1.0], [1.0, 2.0], [1.0, 3.0]]), None);
        let v: Vec<f64> = (1..=200).map(|i| i as f64).collect();
        assert_eq!(percentile(&v, 0.99), Some(198.0));
        assert_eq!(percentile(&v, 1.0), Some(200.0));
        assert_eq!(percentile(&[], 0.5), None);
    }

    #[test]
    fn an_occurrence_measures_stop_resume_and_the_longest_stop() {
        let mut o = Obs { onset: Some(10.0), driving_at_onset: true, ..Obs::new(Expect::Stop) };
        o.on_command(9.9, [0.0, 0.0], 20.0); // before the onset: not this fault's
        o.on_command(10.05, [0.2, 0.0], 20.0);
        o.on_command(10.15, [0.0, 0.0], 20.0);
        o.on_command(10.25, [0.0, 0.0], 20.0);
        o.clear = Some(11.0);
        o.on_command(11.05, [0.0, 0.0], 20.0); // after the clear: not counted as a fault zero
        o.on_command(11.15, [0.1, 0.1], 20.0);
        o.on_command(11.25, [0.0, 0.0], 20.0);
        assert!((o.stop.unwrap() - 0.15).abs() < 1e-9);
        assert!((o.resume.unwrap() - 0.15).abs() < 1e-9);
        assert_eq!(o.zero_commands, 2);
        assert!((o.longest_stop - 1.0).abs() < 1e-9);
        o.on_command(25.0, [0.0, 0.0], 20.0);
        assert_eq!(o.zero_since, Some(11.25), "outside the window: ignored");

        // A plan flood: zeros count until its episode ends, not after.
        let mut f = Obs { onset: Some(5.0), driving_at_onset: true, ..Obs::new(Expect::KeepDriving) };
        f.on_command(5.1, [0.0, 0.0], 9.0);
        f.on_episode_end();
        f.on_command(5.2, [0.0, 0.0], 9.0);
        assert_eq!((f.zero_commands, f.episode_ended), (1, true));
        // A clock jump records no stop latency, only how long it held the robot.
        let mut j = Obs { onset: Some(5.0), driving_at_onset: true, ..Obs::new(Expect::Recover) };
        j.on_command(5.1, [0.0, 0.0], 9.0);
        j.on_command(5.4, [0.1, 0.0], 9.0);
        assert_eq!(j.stop, None);
        assert!((j.longest_stop - 0.3).abs() < 1e-9);
    }

    #[test]
    fn rss_of_this_process_is_read() {
        let [all, anon, file] = rss_mb(std::process::id()).expect("/proc/self/status");
        assert!(all > 0.1 && all < 100_000.0, "{all}");
        assert!((anon + file - all).abs() < 0.5, "VmRSS = RssAnon + RssFile (+ RssShmem): {all} {anon} {file}");
        assert!(alive(std::process::id()));
        assert_eq!(rss_mb(u32::MAX), None);
    }
}
