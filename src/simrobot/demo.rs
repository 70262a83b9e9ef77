//! `dfps-nav demo`: the policy in the `local_planner` node drives the simulated robot over DDS, in one
//! process — two DDS participants on loopback only — then the same episodes run in-process and through
//! `dfps-nav eval`, and the three are compared.
//!
//! The node runs on its own thread exactly as `dfps-nav node` runs it (same parameters, action server, QoS),
//! with `use_sim_time` and its control steps on `/clock` ([`RunOptions::tick_on_clock`]), so the loop runs
//! as fast as DDS answers instead of at 10 Hz of wall time.

use super::dds::{self, DdsOptions, DdsRun, SimRobotError};
use super::report::{self, ScenarioComparison};
use super::robot::{EpisodeRun, RobotError, SimRobotConfig};
use super::{inprocess, GoalSource, Job};
use crate::eval::{self, EvalError, EvalOptions};
use crate::model::{ModelError, PolicyModel};
use crate::node::control::GoalLimits;
use crate::node::dds_env::{DdsEnv, DiscoveryRange};
use crate::node::planner_api::{load_planner, planner_config};
use crate::node::run::{block_on_local, run, NodeError, NodeSetup, RunOptions, RunStats};
use crate::planner::{Planner, PlannerConfig};
use crate::sim::{Scenario, SimConfig};
use indicatif::{ProgressBar, ProgressStyle};
use msg_bridge::GoalProtocol;
use serde::Serialize;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// What the demo runs.
#[derive(Debug, Clone)]
pub struct DemoOptions {
    /// Policy file.
    pub model: PathBuf,
    /// Scenario families, run one after the other.
    pub scenarios: Vec<Scenario>,
    /// Episodes per scenario.
    pub episodes: usize,
    /// Seed of the evaluation episode set (the same seed given to `dfps-nav eval` gives the same worlds).
    pub seed: u64,
    /// Output directory (`episodes.svg`, `report.json`).
    pub out: PathBuf,
    /// DDS domain of the two participants (loopback only whatever the environment says).
    pub domain: u16,
    /// Simulator configuration.
    pub sim: SimConfig,
    /// How the robot looks on the wire.
    pub robot: SimRobotConfig,
    /// Extra `-p name:=value` parameters for the node.
    pub node_params: Vec<String>,
    /// How the sim-robot gives each goal (`goal-pose` also starts the node with `accept_goal_pose`).
    pub goal: GoalSource,
    /// Show a progress bar on stderr.
    pub progress: bool,
}

impl Default for DemoOptions {
    fn default() -> Self {
        Self {
            model: PathBuf::from("models/dfps_nav_plan.safetensors"),
            scenarios: vec![Scenario::Static, Scenario::Dynamic],
            episodes: 20,
            seed: 777,
            out: PathBuf::from("demo"),
            domain: 97,
            sim: SimConfig::default(),
            robot: SimRobotConfig::default(),
            node_params: Vec::new(),
            goal: GoalSource::FollowPath,
            progress: true,
        }
    }
}

/// Why the demo failed.
#[derive(Debug, thiserror::Error)]
pub enum DemoError {
    /// The model file.
    #[error("{path}: {source}")]
    Model {
        /// File.
        path: PathBuf,
        /// What is wrong with it.
        source: ModelError,
    },
    /// The node could not be set up or stopped with an error.
    #[error("local planner node: {0}")]
    Node(#[from] NodeError),
    /// The node's planner could not be built.
    #[error("local planner node: {0}")]
    Planner(String),
    /// The node stopped before the first episode without saying why.
    #[error("the local planner node stopped before the first episode; rerun with RUST_LOG=debug to see why")]
    NodeEnded,
    /// The node thread panicked.
    #[error("the local planner thread panicked; rerun with RUST_LOG=debug and report the log")]
    NodePanicked,
    /// The DDS loop failed.
    #[error(transparent)]
    SimRobot(#[from] SimRobotError),
    /// The in-process reference failed.
    #[error(transparent)]
    Robot(#[from] RobotError),
    /// `dfps-nav eval` failed.
    #[error(transparent)]
    Eval(#[from] EvalError),
    /// An output file.
    #[error("{0}")]
    Output(String),
    /// The options ask for no episodes.
    #[error("{0}")]
    Options(String),
}

/// The episode set must not be empty: every reported rate would be 0/0.
fn check_jobs(jobs: &[Job]) -> Result<(), DemoError> {
    if jobs.is_empty() {
        return Err(DemoError::Options("no episodes to run: give at least one scenario and --episodes ≥ 1".into()));
    }
    Ok(())
}

/// The demo's results.
#[derive(Debug, Clone, Serialize)]
pub struct DemoReport {
    /// How the goals were given (`follow-path`, `plan` or `goal-pose`), so reports of different runs compare.
    pub goal: String,
    /// Per scenario: DDS, in-process and eval metrics and how often they agree.
    pub scenarios: Vec<ScenarioComparison>,
    /// Wall time of the DDS episodes (discovery included), s.
    pub dds_wall_s: f64,
    /// Wall time of the whole demo, s.
    pub total_wall_s: f64,
    /// `cmd_vel` messages received over DDS.
    pub commands_received: u64,
    /// Fastest command received, m/s.
    pub max_cmd_speed: f64,
    /// Steps republished because no command came within the step timeout.
    pub republished_steps: u64,
    /// Control steps the node ran.
    pub node_ticks: u64,
    /// Steps whose scan, odometry or TF reached the node after their `/clock` sample, so it waited for them.
    pub node_lockstep_waits: u64,
    /// Steps the node ran without one of them (after `node::run::LOCKSTEP_WAIT`); 0 in a sound run.
    pub node_lockstep_incomplete: u64,
    /// The DDS episodes.
    pub dds_episodes: Vec<EpisodeRun>,
    /// The trajectory drawing.
    pub svg: PathBuf,
}

/// The node's command line in the demo: sim time with stamped commands (so each step's command is matched
/// by its stamp) and a goal tolerance inside the simulator's success radius, so the simulator, not the node,
/// decides success, as it does for `dfps-nav eval`.
pub fn node_args(model: &std::path::Path, sim: &SimConfig, extra: &[String]) -> Vec<String> {
    let mut a: Vec<String> = vec!["--ros-args".into()];
    let tol = 0.8 * sim.reward.r_safe as f64;
    for p in [
        "use_sim_time:=true".to_string(),
        "enable_stamped_cmd_vel:=true".to_string(),
        format!("xy_goal_tolerance:={tol:.4}"),
        format!("model_path:={}", model.display()),
    ]
    .into_iter()
    .chain(extra.iter().cloned())
    {
        a.push("-p".into());
        a.push(p);
    }
    a
}

/// Loopback-only DDS on `domain`: the demo's traffic never leaves 127.0.0.1.
pub fn loopback(domain: u16) -> DdsEnv {
    DdsEnv {
        domain_id: domain,
        range: DiscoveryRange::Localhost,
        service_mapping: ros2_client::ServiceMapping::Enhanced,
        warnings: vec![],
    }
}

/// The DDS run, and the in-process reference of the same jobs with the node's own parameters.
pub struct LoopRuns {
    /// Over DDS.
    pub dds: DdsRun,
    /// Without DDS.
    pub in_process: Vec<EpisodeRun>,
    /// Wall time of the DDS part, s.
    pub dds_wall_s: f64,
    /// The node's statistics.
    pub node: RunStats,
    /// The planner parameters both loops ran with (the node's, after `node_params`).
    pub planner: PlannerConfig,
}

/// A closed-loop run: which node, which robot, which episodes.
#[derive(Debug, Clone, Copy)]
pub struct LoopSpec<'a> {
    /// Policy file the node loads.
    pub model: &'a std::path::Path,
    /// DDS domain (loopback only).
    pub domain: u16,
    /// Simulator configuration.
    pub sim: &'a SimConfig,
    /// How the robot looks on the wire.
    pub robot: &'a SimRobotConfig,
    /// The episodes.
    pub jobs: &'a [Job],
    /// Extra node parameters (`name:=value`), given to the in-process reference too.
    pub node_params: &'a [String],
    /// The node steps on `/clock` (as fast as DDS answers); `false`: on its ordinary 10 Hz wall-clock timer,
    /// as a separately started `local_planner` does (the loop then runs in real time).
    pub tick_on_clock: bool,
    /// How the goals are given; [`GoalSource::GoalPose`] adds `accept_goal_pose:=true` to the node's
    /// parameters.
    pub goal: GoalSource,
}

/// Start the node on a thread, run the jobs over DDS, stop the node, and run the same jobs in-process.
/// `on_episode` sees each DDS episode as it ends.
pub fn run_loops(spec: &LoopSpec<'_>, on_episode: impl FnMut(&EpisodeRun)) -> Result<LoopRuns, DemoError> {
    let LoopSpec { model, domain, sim, robot, jobs, node_params, tick_on_clock, goal } = *spec;
    let dds_env = loopback(domain);
    let mut params = node_params.to_vec();
    if goal == GoalSource::GoalPose {
        params.push("accept_goal_pose:=true".into());
    }
    let setup = NodeSetup::from_args_and_env(node_args(model, sim, &params), dds_env.clone())?;
    let planner = load_planner(&setup).map_err(DemoError::Planner)?;
    let limits = GoalLimits::from_params(&setup.params);
    let mut reference =
        Planner::load(model, planner_config(&setup.params)).map_err(|e| DemoError::Planner(e.to_string()))?;

    let t0 = Instant::now();
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let node_setup = setup.clone();
    let node = std::thread::Builder::new()
        .name("local_planner".into())
        .spawn(move || {
            let opts = RunOptions { tick_on_clock, ..Default::default() };
            block_on_local(run(&node_setup, planner, opts, async {
                let _ = stop_rx.await;
            }))
        })
        .map_err(NodeError::Runtime)?;
    // The node's participant first, so that each side can watch its own RustDDS threads (a stop and continue
    // ends them; `node::dds_watch`). Without `/proc`, or if the node is slow to start, this goes on unwatched;
    // a node that fails at start ends the wait at once.
    crate::node::dds_watch::wait_for_participants(1, Duration::from_secs(10), || node.is_finished());
    if node.is_finished() {
        // It could not start: its error now, not after the sim-robot has waited for it in vain.
        return match node.join() {
            Ok(r) => {
                r??;
                Err(DemoError::NodeEnded)
            }
            Err(_) => Err(DemoError::NodePanicked),
        };
    }
    let opts = DdsOptions { goal, ..DdsOptions::new(dds_env) };
    let result = block_on_local(dds::run_episodes(&opts, sim, robot, jobs, on_episode));
    let _ = stop_tx.send(());
    let stats = match node.join() {
        Ok(r) => r??,
        Err(_) => return Err(DemoError::NodePanicked),
    };
    let dds = result??;
    let dds_wall_s = t0.elapsed().as_secs_f64();
    let in_process = inprocess::run_episodes(&mut reference, limits, goal, sim, robot, jobs, |_| {})?;
    Ok(LoopRuns { dds, in_process, dds_wall_s, node: stats, planner: planner_config(&setup.params) })
}

/// Run the demo.
pub fn run_demo(opts: &DemoOptions) -> Result<DemoReport, DemoError> {
    let t0 = Instant::now();
    let model =
        PolicyModel::load(&opts.model).map_err(|source| DemoError::Model { path: opts.model.clone(), source })?;
    model.check_contract(&opts.sim.contract).map_err(|source| DemoError::Model { path: opts.model.clone(), source })?;
    let jobs = Job::set(&opts.scenarios, opts.seed, opts.episodes);
    check_jobs(&jobs)?;
    let bar = if opts.progress { ProgressBar::new(jobs.len() as u64) } else { ProgressBar::hidden() };
    bar.set_style(
        ProgressStyle::with_template("demo [{bar:30}] {pos}/{len} episodes over DDS, {msg} ({elapsed})")
            .expect("valid template")
            .progress_chars("=> "),
    );
    bar.set_message("waiting for the node");
    let mut done: Vec<(Scenario, bool)> = Vec::new();
    let spec = LoopSpec {
        model: &opts.model,
        domain: opts.domain,
        sim: &opts.sim,
        robot: &opts.robot,
        jobs: &jobs,
        node_params: &opts.node_params,
        tick_on_clock: true,
        goal: opts.goal,
    };
    let loops = run_loops(&spec, |r| {
        done.push((r.scenario, r.record.outcome == crate::sim::Outcome::Success));
        let (n, k) =
            done.iter().filter(|(s, _)| *s == r.scenario).fold((0, 0), |(n, k), (_, ok)| (n + 1, k + *ok as usize));
        bar.set_message(format!("{} SR {k}/{n}", r.scenario));
        bar.inc(1);
    })?;
    bar.finish_and_clear();

    let v_max = opts.sim.contract.v_max;
    let mut scenarios = Vec::new();
    for &scenario in &opts.scenarios {
        let pick = |runs: &[EpisodeRun]| runs.iter().filter(|r| r.scenario == scenario).cloned().collect::<Vec<_>>();
        // Like for like: following a plan, the node shows the policy the carrot at its lookahead_distance on
        // the sim-robot's A* plan, which is `eval`'s plan goal protocol on the same plan.
        let mut sim = opts.sim.clone();
        if opts.goal != GoalSource::GoalPose {
            sim.contract.goal = GoalProtocol::Plan;
            sim.contract.lookahead_distance = loops.planner.lookahead_distance as f32;
        }
        let eval_opts = EvalOptions {
            scenario,
            episodes: opts.episodes,
            seed: opts.seed,
            sim,
            // With the node's stall escape on, `eval` runs the same escape; given only the goal pose, the node
            // steers at a point `lookahead_distance` along the straight line to it.
            stall_escape: loops.planner.stall_escape.then(|| loops.planner.escape_config()),
            goal_lookahead: (opts.goal == GoalSource::GoalPose).then_some(loops.planner.lookahead_distance as f32),
            // And the node's safety layers as its parameters have them (both on by default).
            collision_guard: loops.planner.collision_guard.then(|| loops.planner.guard_config()),
            motion_shield: loops.planner.motion_shield.then(|| eval::ShieldOptions::planner(&loops.planner)),
            ..Default::default()
        };
        let ev = eval::evaluate(&model, &eval_opts)?;
        scenarios.push(ScenarioComparison::new(
            scenario,
            &pick(&loops.dds.runs),
            &pick(&loops.in_process),
            &ev.records,
            v_max,
        ));
    }
    let svg = opts.out.join("episodes.svg");
    report::draw_episodes(&svg, &loops.dds.runs, opts.episodes).map_err(DemoError::Output)?;
    let rep = DemoReport {
        goal: opts.goal.to_string(),
        scenarios,
        dds_wall_s: loops.dds_wall_s,
        total_wall_s: t0.elapsed().as_secs_f64(),
        commands_received: loops.dds.commands_received,
        max_cmd_speed: loops.dds.max_cmd_speed,
        republished_steps: loops.dds.republished_steps,
        node_ticks: loops.node.ticks,
        node_lockstep_waits: loops.node.lockstep_waits,
        node_lockstep_incomplete: loops.node.lockstep_incomplete,
        dds_episodes: loops.dds.runs,
        svg,
    };
    let json = opts.out.join("report.json");
    let text = serde_json::to_string_pretty(&rep).map_err(|e| DemoError::Output(e.to_string()))?;
    std::fs::write(&json, text).map_err(|e| DemoError::Output(format!("cannot write {}: {e}", json.display())))?;
    Ok(rep)
}

impl DemoReport {
    /// What `dfps-nav demo` prints.
    pub fn summary(&self) -> String {
        let mut s = report::table(&self.scenarios);
        for r in &self.scenarios {
            s += &format!(
                "{}: DDS and in-process agree on {}/{} outcomes ({} identical to the step); DDS and eval on {}/{}\n",
                r.scenario,
                r.same_outcome_as_in_process,
                r.episodes,
                r.identical_to_in_process,
                r.same_outcome_as_eval,
                r.episodes
            );
        }
        let steps: u32 = self.dds_episodes.iter().map(|r| r.record.steps).sum();
        s += &format!(
            "{} episodes, {} steps over DDS in {:.1} s ({:.0} steps/s); {} cmd_vel received, fastest {:.3} m/s; {} steps republished\n",
            self.dds_episodes.len(),
            steps,
            self.dds_wall_s,
            steps as f64 / self.dds_wall_s.max(1e-9),
            self.commands_received,
            self.max_cmd_speed,
            self.republished_steps
        );
        s += &format!(
            "the node waited for a step's sensors {} times (they came after its /clock); {} steps ran without them\n",
            self.node_lockstep_waits, self.node_lockstep_incomplete
        );
        s += &format!("wrote {} (total {:.1} s)\n", self.svg.display(), self.total_wall_s);
        s
    }
}

/// `dfps-nav sim-robot`: what to run against an external node.
#[derive(Debug, Clone)]
pub struct StandaloneOptions {
    /// Scenario family.
    pub scenario: Scenario,
    /// Episodes.
    pub episodes: usize,
    /// Seed of the evaluation episode set.
    pub seed: u64,
    /// Simulator configuration.
    pub sim: SimConfig,
    /// How the robot looks on the wire.
    pub robot: SimRobotConfig,
    /// DDS settings, topics and timeouts.
    pub dds: DdsOptions,
    /// Write `episodes.svg` and `episodes.json` here.
    pub out: Option<PathBuf>,
    /// Show a progress bar on stderr.
    pub progress: bool,
}

/// Run the sim-robot against whatever node serves `follow_path` on the domain; returns the summary to print.
pub fn run_standalone(o: &StandaloneOptions) -> Result<String, DemoError> {
    let jobs = Job::set(&[o.scenario], o.seed, o.episodes);
    check_jobs(&jobs)?;
    let bar = if o.progress { ProgressBar::new(jobs.len() as u64) } else { ProgressBar::hidden() };
    bar.set_style(
        ProgressStyle::with_template("sim-robot {msg} [{bar:30}] {pos}/{len} episodes ({elapsed})")
            .expect("valid template")
            .progress_chars("=> "),
    );
    bar.set_message(o.scenario.to_string());
    let t0 = Instant::now();
    let run = block_on_local(dds::run_episodes(&o.dds, &o.sim, &o.robot, &jobs, |_| bar.inc(1)))??;
    bar.finish_and_clear();
    let wall = t0.elapsed().as_secs_f64();
    let m = report::metrics(&run.runs, o.sim.contract.v_max);
    let pct = |x: f64| 100.0 * x;
    let mut s = format!(
        "{} over DDS ({} episodes, seed {}, goals by {}, {:.1} s)\n  SR  {:5.1}%  (95% CI {:.1}–{:.1})\n  \
         CR  {:5.1}%  timeout {:5.1}%\n  SPL {:.3}   SCT {:.3}\n  {} cmd_vel received, fastest {:.3} m/s; {} steps republished\n",
        o.scenario,
        m.episodes,
        o.seed,
        o.dds.goal,
        wall,
        pct(m.sr),
        pct(m.sr_ci[0]),
        pct(m.sr_ci[1]),
        pct(m.cr),
        pct(m.timeout),
        m.spl,
        m.sct,
        run.commands_received,
        run.max_cmd_speed,
        run.republished_steps
    );
    if run.goals_ended_by_node > 0 {
        s += &format!(
            "  note: the node ended {} goals before the simulator ended the episode (the robot then stood still); \
             run it with xy_goal_tolerance below the success radius ({} m), e.g. 0.04\n",
            run.goals_ended_by_node, o.sim.reward.r_safe
        );
    }
    if let Some(dir) = &o.out {
        let svg = dir.join("episodes.svg");
        report::draw_episodes(&svg, &run.runs, 5).map_err(DemoError::Output)?;
        let json = dir.join("episodes.json");
        let text = serde_json::to_string_pretty(&run.runs).map_err(|e| DemoError::Output(e.to_string()))?;
        std::fs::write(&json, text).map_err(|e| DemoError::Output(format!("cannot write {}: {e}", json.display())))?;
        s += &format!("  wrote {} and {}\n", svg.display(), json.display());
    }
    Ok(s)
}
