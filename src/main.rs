//! `dfps-nav`: the workstation CLI — simulator benchmarks and rendering, training, evaluation, rosbag
//! replay and the closed-loop demo.

use clap::{Parser, Subcommand};
use dfps_nav::rl;
use dfps_nav::sim::{self, render, Env, Scenario, SimConfig};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "dfps-nav",
    version,
    about = "DFPS-Nav: failure-aversion learning for robot navigation",
    long_about = "DFPS-Nav: train, evaluate and benchmark the paper's navigation policy on a fast Rust simulator of the paper's Table I world.\n\nStart with `dfps-nav render` to see a scene, `dfps-nav bench sim` to measure the simulator, and the README for training and deployment."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Measure throughput (simulator, trainer, inference).
    #[command(subcommand)]
    Bench(BenchCommand),
    /// Draw a generated scene (obstacles, traps, start, goal, LiDAR rays) as SVG.
    Render(RenderArgs),
    /// Train a policy with PPO (+ PSIL/FAL when the config enables them).
    Train(TrainArgs),
    /// Overlay the Fig. 4 training curves of one or more runs.
    Plot(PlotArgs),
    /// Distil the privileged oracle (`eval --controller oracle`) into the actor by DAgger, a warm start not in the
    /// paper (`rl::distill`, docs/training.md): writes OUT/policy.safetensors and OUT/distill.csv.
    Distill(DistillArgs),
    /// Export the policy of a run's latest checkpoint as a model file, without stopping or resuming the run.
    Export(ExportArgs),
    /// Evaluate a policy file on fixed-seed episodes: SR, CR, SPL, SCT with 95% intervals.
    Eval(EvalArgs),
    /// Run a whole study (train, export, evaluate every run; write Tables II–VI and Figs. 4–5), resumable,
    /// e.g. `dfps-nav experiment configs/experiments/paper.toml`.
    Experiment(ExperimentArgs),
    /// Replay a rosbag2 recording (directory, .db3 or .mcap) through the planner on bag time and report what it
    /// would have commanded, whether it was safe, and how it compares with the recorded /cmd_vel.
    #[cfg(feature = "replay")]
    Replay(ReplayArgs),
    /// Run the ROS 2 local-planner node (same code as the `local_planner` binary); takes ROS arguments,
    /// e.g. `dfps-nav node --ros-args --params-file launch_docs/config/local_planner.yaml`.
    #[cfg(feature = "node")]
    Node(NodeArgs),
    /// The simulator as a ROS 2 robot: publishes /scan (360 beams), /odom, /tf, /tf_static, /clock and an A*
    /// /plan, sends follow_path goals and drives on /cmd_vel, in lock-step on sim time, against a running node.
    #[cfg(feature = "node")]
    SimRobot(SimRobotArgs),
    /// The closed loop in one process: the model in the local_planner node drives the sim-robot over DDS
    /// (loopback only); prints SR/CR/SPL/SCT next to in-process runs and `eval` of the same episodes and
    /// draws demo/episodes.svg.
    #[cfg(feature = "node")]
    Demo(DemoArgs),
}

#[cfg(feature = "node")]
#[derive(clap::Args)]
struct SimRobotArgs {
    /// Scenario family: static, dynamic, static-noh, dynamic-noh.
    #[arg(long, default_value = "dynamic")]
    scenario: Scenario,
    /// Number of episodes.
    #[arg(long, default_value_t = 10, value_parser = at_least_one::<usize>)]
    episodes: usize,
    /// Seed of the episode set (the worlds `dfps-nav eval --seed S` runs).
    #[arg(long, default_value_t = 777)]
    seed: u64,
    /// Simulator config TOML (defaults: the paper's Table I).
    #[arg(long)]
    sim_config: Option<PathBuf>,
    /// Laser mount yaw in base_link (/tf_static), rad.
    #[arg(long, default_value_t = std::f64::consts::PI, value_parser = finite)]
    laser_mount_yaw: f64,
    /// Expect geometry_msgs/Twist on /cmd_vel (node default) instead of TwistStamped (Jazzy's Nav2 default;
    /// matched to each step by its stamp).
    #[arg(long)]
    twist: bool,
    /// Seconds to wait for a step's cmd_vel before publishing the step again.
    #[arg(long, default_value_t = 0.5, value_parser = positive::<f64>)]
    step_timeout: f64,
    /// How to give each episode's goal: `follow-path` (the action, as Nav2's bt_navigator), `plan` (the path
    /// on /plan only) or `goal-pose` (the goal alone on /goal_pose, as RViz; the node needs
    /// `-p accept_goal_pose:=true`).
    #[arg(long, default_value = "follow-path")]
    goal: dfps_nav::simrobot::GoalSource,
    /// Write episodes.svg and episodes.json here (with --faults: soak.json).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Fault-injection soak: drive the node in real time, goal after goal on /plan, while this schedule breaks
    /// its inputs (a TOML file, or the built-in `default` (31 min) or `ci` (2 min); docs/soak.md), and check
    /// that every fault stops the robot in time, driving resumes, and the node neither dies nor grows. The
    /// node needs use_sim_time:=true. Exits non-zero if a criterion fails.
    #[arg(long, value_name = "SPEC", conflicts_with_all = ["episodes", "goal", "step_timeout"])]
    faults: Option<String>,
    /// With --faults: the node's process id, to sample its memory (/proc/PID/status) and check it is alive.
    #[arg(long, value_name = "PID", requires = "faults")]
    node_pid: Option<u32>,
    /// With --faults: end the soak after this many seconds instead of the schedule's duration_s.
    #[arg(long, value_name = "SECONDS", value_parser = positive::<f64>, requires = "faults")]
    duration: Option<f64>,
    /// Take the simulator's contract from this policy file (what the node runs), as `demo` does; else
    /// --sim-config or the defaults.
    #[arg(long)]
    model: Option<PathBuf>,
}

#[cfg(feature = "node")]
#[derive(clap::Args)]
struct DemoArgs {
    /// Policy file (safetensors), or a training run's directory for its policy.safetensors.
    #[arg(long, default_value = "models/dfps_nav_plan.safetensors")]
    model: PathBuf,
    /// Scenario families, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "static,dynamic")]
    scenarios: Vec<Scenario>,
    /// Episodes per scenario.
    #[arg(long, default_value_t = 20, value_parser = at_least_one::<usize>)]
    episodes: usize,
    /// Seed of the episode set (the worlds `dfps-nav eval --seed S` runs).
    #[arg(long, default_value_t = 777)]
    seed: u64,
    /// Output directory (episodes.svg, report.json).
    #[arg(long, default_value = "demo")]
    out: PathBuf,
    /// DDS domain of the node and the sim-robot (always loopback only).
    #[arg(long, default_value_t = 97, value_parser = domain_id)]
    domain: u16,
    /// Simulator config TOML (default: the paper's Table I in the model's own contract, drag and agent radius
    /// included; a file's `[contract]` must match the model's, its `agent_radius` too).
    #[arg(long)]
    sim_config: Option<PathBuf>,
    /// How the sim-robot gives each goal: `follow-path` (the action), `plan` (the /plan topic) or
    /// `goal-pose` (/goal_pose, with the node's `accept_goal_pose`; `eval` then sees the goal at the
    /// node's look-ahead, `--goal-lookahead`).
    #[arg(long, default_value = "follow-path")]
    goal: dfps_nav::simrobot::GoalSource,
    /// An extra node parameter `name:=value` for both loops, e.g. `--node-param stall_escape:=true`
    /// (repeatable).
    #[arg(long = "node-param", value_name = "NAME:=VALUE")]
    node_params: Vec<String>,
    /// Print the report as one JSON object.
    #[arg(long)]
    json: bool,
}

#[cfg(feature = "replay")]
#[derive(clap::Args)]
struct ReplayArgs {
    /// The bag: a rosbag2 directory (metadata.yaml + splits; zstd file or message compression is decoded) or a
    /// bare .db3 / .mcap file (or its .zstd). Several bags are replayed one after another with the same
    /// settings, each into its own subdirectory of --out (named after the bag), and a table compares them; a
    /// bag that fails is reported and the rest still run.
    #[arg(required = true, num_args = 1.., value_name = "BAG")]
    bags: Vec<PathBuf>,
    /// Policy file (safetensors) exported by `dfps-nav train`, or a run directory for its policy.safetensors
    /// [default: the node's `model_path` when the ROS arguments set it, else models/dfps_nav_plan.safetensors].
    #[arg(long)]
    model: Option<PathBuf>,
    /// Write commands.csv and report.json (and path.svg / replayed.mcap) here; with several bags, into
    /// DIR/<bag name>/.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print the report (plus replay speed) as one JSON object instead of the summary; with several bags, one
    /// line per bag (`{"bag": …, "error": …}` for one that failed).
    #[arg(long)]
    json: bool,
    /// Draw DIR/path.svg: robot path from TF, local goals, commanded velocity arrows.
    #[arg(long)]
    plot: bool,
    /// Write DIR/replayed.mcap: the original topics plus /dfps_nav/cmd_vel and /local_goal.
    #[arg(long)]
    mcap: bool,
    /// LaserScan topic (default: found by type, preferring /scan).
    #[arg(long)]
    scan_topic: Option<String>,
    /// Odometry topic (default: found by type, preferring /odom).
    #[arg(long)]
    odom_topic: Option<String>,
    /// Path topic (default: found by type, preferring /plan).
    #[arg(long)]
    plan_topic: Option<String>,
    /// Recorded Twist/TwistStamped command topic to compare with (default: found by type, preferring /cmd_vel).
    #[arg(long)]
    cmd_vel_topic: Option<String>,
    /// TFMessage topic of the transforms (default: /tf, else the first TFMessage topic not ending in tf_static).
    #[arg(long)]
    tf_topic: Option<String>,
    /// TFMessage topic of the static transforms (default: /tf_static, else the first ending in tf_static).
    #[arg(long)]
    tf_static_topic: Option<String>,
    /// Drive toward the goals on this PoseStamped topic, as the node with `accept_goal_pose` does [default:
    /// with `-p accept_goal_pose:=true` in the ROS arguments, found by type, preferring /goal_pose].
    #[arg(long)]
    goal_pose_topic: Option<String>,
    /// Control rate on bag time, Hz [default: the node's `control_frequency`, 10].
    #[arg(long, value_parser = positive::<f64>)]
    rate: Option<f64>,
    /// After `--`: the node's ROS arguments, e.g. `-- --ros-args --params-file
    /// launch_docs/config/local_planner.yaml -r scan:=/robot/scan -p stall_escape:=true`, so the bag runs
    /// through the planner configured as the robot's node is (frames, look-ahead, tolerances, timeouts, stall
    /// escape), reading the topics the node would subscribe after remaps and namespace, at its
    /// `control_frequency`, with its `model_path`. The flags above win over the ROS arguments.
    #[cfg(feature = "node")]
    #[arg(last = true, value_name = "ROS_ARGS")]
    ros_args: Vec<String>,
}

#[cfg(feature = "node")]
#[derive(clap::Args)]
struct NodeArgs {
    /// ROS arguments (`--ros-args -p name:=value --params-file FILE -r from:=to …`), passed through.
    #[arg(trailing_var_arg = true, allow_hyphen_values = true, num_args = 0..)]
    ros_args: Vec<String>,
}

#[derive(clap::Args)]
struct TrainArgs {
    /// Experiment config (TOML), e.g. configs/ppo.toml [default: configs/ppo.toml]. Not with --resume: a
    /// resumed run keeps the config stored in its checkpoint.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Run directory (metrics.csv, curves.svg, checkpoint.safetensors, policy.safetensors).
    #[arg(long)]
    out: PathBuf,
    /// Seed (overrides the config).
    #[arg(long)]
    seed: Option<u64>,
    /// Total environment steps (overrides `total_steps`).
    #[arg(long)]
    steps: Option<u64>,
    /// Continue from OUT/checkpoint.safetensors exactly where it stopped.
    #[arg(long)]
    resume: bool,
    /// Fine-tune: start this new run from the actor, critic and observation normaliser of a checkpoint, e.g.
    /// models/runs/ship/checkpoint.safetensors (overrides `init_from`; log σ, optimiser, counters and buffers
    /// start fresh). Not with --resume.
    #[arg(long, value_name = "CHECKPOINT")]
    init_from: Option<PathBuf>,
    /// Override a config key, e.g. --set lr=1e-4 --set sim.horizon=500 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

#[derive(clap::Args)]
struct ExperimentArgs {
    /// Study spec (TOML): budget, evaluation protocol and the list of runs.
    spec: PathBuf,
    /// Only these runs (by name; repeatable).
    #[arg(long)]
    only: Vec<String>,
    /// Train at most this many runs now (the rest on the next invocation).
    #[arg(long)]
    max_runs: Option<usize>,
    /// Rewrite the report and figures from the finished runs without training.
    #[arg(long)]
    report_only: bool,
    /// No progress bars.
    #[arg(long)]
    quiet: bool,
    /// Train and evaluate this one run alone (by name) and write no report: one task of a cluster job.
    #[arg(long, conflicts_with_all = ["only", "max_runs", "report_only", "run_index", "emit"])]
    run: Option<String>,
    /// The same as `--run`, the run given by its 0-based position in the spec (`$SLURM_ARRAY_TASK_ID`).
    #[arg(long, conflicts_with_all = ["only", "max_runs", "report_only", "emit"])]
    run_index: Option<usize>,
    /// Print a job script instead of training: `slurm`, a job array with one task per run (the report is
    /// gathered afterwards with `--report-only`; see the script's comments).
    #[arg(long, value_enum, conflicts_with_all = ["only", "max_runs", "report_only"])]
    emit: Option<EmitKind>,
    /// With `--emit slurm`: CPUs per task (`--cpus-per-task`).
    #[arg(long, default_value_t = 2, requires = "emit", value_parser = clap::value_parser!(u16).range(1..))]
    slurm_cpus: u16,
    /// With `--emit slurm`: time limit per task, `[D-]HH:MM:SS`.
    #[arg(long, default_value = "24:00:00", requires = "emit")]
    slurm_time: String,
    /// With `--emit slurm`: the partition to queue in (the cluster's default if unset).
    #[arg(long, requires = "emit")]
    slurm_partition: Option<String>,
    /// With `--emit slurm`: memory per task, e.g. `8G` (the cluster's default if unset).
    #[arg(long, requires = "emit")]
    slurm_mem: Option<String>,
}

/// What `dfps-nav experiment --emit` writes.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
enum EmitKind {
    /// A Slurm job-array script (`sbatch`).
    Slurm,
}

#[derive(clap::Args)]
struct DistillArgs {
    /// Distillation config (TOML, `rl::distill::DistillConfig`), e.g. configs/distill/plan.toml.
    #[arg(long)]
    config: PathBuf,
    /// Override a config key, e.g. `--set iterations=4 --set 'sim.contract.goal="plan"'` (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Output directory (config.toml, distill.csv, policy.safetensors after every iteration).
    #[arg(long)]
    out: PathBuf,
}

#[derive(clap::Args)]
struct ExportArgs {
    /// Run directory holding checkpoint.safetensors.
    run: PathBuf,
    /// Output model file (safetensors), e.g. models/dfps_nav.safetensors.
    #[arg(long)]
    out: PathBuf,
    /// Export with the symmetrised actor (`true`) or the plain one (`false`) instead of the run config's
    /// `symmetric_actor`: the weights are the same, the deterministic action averages them over the square's
    /// 8 symmetries.
    #[arg(long)]
    symmetric: Option<bool>,
}

#[derive(clap::Args)]
struct PlotArgs {
    /// Run directories to overlay.
    #[arg(required = true)]
    runs: Vec<PathBuf>,
    /// Output SVG.
    #[arg(long, default_value = "fig.svg")]
    out: PathBuf,
}

#[derive(clap::Args)]
struct BenchTrainArgs {
    /// Experiment config (TOML).
    #[arg(long, default_value = "configs/ppo.toml")]
    config: PathBuf,
    /// Timed iterations after one warm-up.
    #[arg(long, default_value_t = 2, value_parser = at_least_one::<usize>)]
    iterations: usize,
    /// Override a config key (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

#[derive(clap::Args)]
struct BenchControllerArgs {
    /// `policy` (the model), `mppi` or `oracle` (as `eval --controller`).
    #[arg(long, default_value = "policy", value_parser = ["policy", "mppi", "oracle"])]
    controller: String,
    /// Policy file (its contract and goal protocol also size the baselines' worlds).
    #[arg(long, default_value = "models/dfps_nav.safetensors")]
    model: PathBuf,
    /// Decisions timed per thread.
    #[arg(long, default_value_t = 2000, value_parser = at_least_one::<usize>)]
    decisions: usize,
    #[command(flatten)]
    mppi: MppiArgs,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

#[derive(clap::Args)]
struct BenchInferArgs {
    /// Calls timed.
    #[arg(long, default_value_t = 20000, value_parser = at_least_one::<usize>)]
    calls: usize,
    /// Planner steps timed after a 100 ms sleep each (the node's situation: one step per control period).
    #[arg(long, default_value_t = 50, value_parser = at_least_one::<usize>)]
    sleep_calls: usize,
    /// Time the symmetrised actor (`true`, 8 passes per decision, as the shipped model runs) or the plain one.
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    symmetric: bool,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

#[derive(clap::Args)]
struct EvalArgs {
    /// Policy file (safetensors) exported by `dfps-nav train`, or a run directory for its policy.safetensors.
    #[arg(long, default_value = "models/dfps_nav.safetensors")]
    model: PathBuf,
    /// Scenario family: static, dynamic, static-noh, dynamic-noh.
    #[arg(long, default_value = "static")]
    scenario: Scenario,
    /// Number of episodes (the paper uses 200).
    #[arg(long, default_value_t = 200, value_parser = at_least_one::<usize>)]
    episodes: usize,
    /// Seed of the episode set (evaluation worlds never coincide with training worlds).
    #[arg(long, default_value_t = 777)]
    seed: u64,
    /// Simulator config TOML (default: the paper's Table I in the model's own contract, drag and agent radius
    /// included; a file's `[contract]` must match the model's, its `agent_radius` too).
    #[arg(long)]
    sim_config: Option<PathBuf>,
    /// Draw successful and failed episodes' trajectories (SVG) into this directory.
    #[arg(long)]
    render: Option<PathBuf>,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    json: bool,
    /// Diagnostic: sample actions from the Gaussian policy instead of taking its mean (the node and the
    /// reported numbers use the mean). Reproducible: the noise is seeded per episode.
    #[arg(long, conflicts_with = "stall_escape")]
    stochastic: bool,
    /// Run the mean policy with the planner's stall escape, as the node does with `stall_escape: true`: after
    /// 5 s within 0.15 m of one spot, 3 s of the policy's own samples (seeded per episode)
    #[arg(long)]
    stall_escape: bool,
    /// Show the policy the goal at most this far away (m), on the straight line to it: the node's view with
    /// `accept_goal_pose` (no global plan) at its `lookahead_distance`, e.g. 0.8
    #[arg(long, value_parser = positive::<f32>)]
    goal_lookahead: Option<f32>,
    /// Average the actor over the square map's 8 symmetries (`true`) or not (`false`), whatever the model file
    /// says (its `symmetric_actor`); echoed in the JSON.
    #[arg(long)]
    symmetric: Option<bool>,
    /// Goal protocol: `direct` (the episode's goal, the paper's tables) or `plan` (the carrot on the simulator's
    /// A* plan at the model's lookahead_distance, as the node feeds it) [default: the model's own]. SR, SPL and
    /// SCT are measured against the episode's goal either way; echoed in the JSON.
    #[arg(long, value_parser = parse_goal_protocol)]
    goal: Option<msg_bridge::GoalProtocol>,
    /// Under `--goal plan`: the carrot's distance along the plan, m, as the node's `lookahead_distance`
    /// [default: the model's own].
    #[arg(long, value_parser = positive::<f32>)]
    lookahead_distance: Option<f32>,
    /// What drives: `policy` (the model), `mppi` (a sampling MPC on the policy's observation, Nav2 MPPI's way)
    /// or `oracle` (the same optimiser with exact geometry and the moving discs' future; the ceiling of this
    /// world). The baselines take the model's contract and goal protocol; echoed in the JSON.
    #[arg(long, default_value = "policy", value_parser = ["policy", "mppi", "oracle"])]
    controller: String,
    #[command(flatten)]
    mppi: MppiArgs,
    /// The planner's collision guard after the controller, as the node's `collision_guard`: each velocity is
    /// cut to what can still stop short of every beam's obstacle; echoed in the JSON with the fraction of
    /// decisions it cut. [default: on for the policy under plan goals (the planner core's default, what the
    /// robot runs), off under direct goals (the paper's protocol) and for the baselines]; `--collision-guard`
    /// alone turns it on.
    #[arg(long, num_args = 0..=1, default_missing_value = "true", value_name = "BOOL")]
    collision_guard: Option<bool>,
    /// The guard's clearance beyond the robot's radius, m [default: 0.01].
    #[arg(long, value_parser = non_negative_f32)]
    guard_margin: Option<f32>,
    /// The deceleration the guard's braking distance assumes, m/s² [default: 1, the contract's a_max].
    #[arg(long, value_parser = positive::<f32>)]
    guard_decel: Option<f32>,
    /// The planner's motion shield before the guard, as the node's `motion_shield`: the action is kept only
    /// while a way out of every moving obstacle's straight-line path remains. `tracked`: the obstacles from
    /// the LiDAR tracker, as the node runs it; `truth`: the simulator's moving discs within the LiDAR's range
    /// (an upper bound for the tracker); `off`. [default: `tracked` for the policy under plan goals, `off`
    /// under direct goals and for the baselines]
    #[arg(long, value_parser = ["tracked", "truth", "off"])]
    motion_shield: Option<String>,
    /// The shield's prediction horizon, s [default: 1.5].
    #[arg(long, value_parser = positive::<f32>)]
    shield_horizon: Option<f32>,
    /// The shield's clearance from a moving obstacle, m [default: 0.03].
    #[arg(long, value_parser = non_negative_f32)]
    shield_margin: Option<f32>,
    /// The tracker's circle-fit tolerance (the LiDAR's range noise, RMS), m [default: 0.001, the
    /// simulator's exact LiDAR].
    #[arg(long, value_parser = positive::<f32>)]
    tracker_fit_tolerance: Option<f32>,
}

/// A finite number ≥ 0 (`--guard-margin`).
fn non_negative_f32(s: &str) -> Result<f32, String> {
    let x: f32 = s.parse().map_err(|e: std::num::ParseFloatError| e.to_string())?;
    if !(x.is_finite() && x >= 0.0) {
        return Err("must be a finite number >= 0".into());
    }
    Ok(x)
}

/// The sampling MPC's size (`dfps-nav eval --controller mppi|oracle`, `bench controller`).
#[derive(clap::Args, Clone, Copy)]
struct MppiArgs {
    /// Candidate acceleration sequences per decision (Nav2 MPPI: batch_size).
    #[arg(long, default_value_t = dfps_nav::mppi::MppiConfig::default().samples)]
    mppi_samples: usize,
    /// Rollout steps of the contract's dt (Nav2 MPPI: time_steps).
    #[arg(long, default_value_t = dfps_nav::mppi::MppiConfig::default().horizon)]
    mppi_horizon: usize,
    /// Temperature λ of the sample weights (Nav2 MPPI: temperature).
    #[arg(long, default_value_t = dfps_nav::mppi::MppiConfig::default().temperature)]
    mppi_temperature: f32,
    /// Standard deviation of the acceleration noise as a fraction of a_max (Nav2 MPPI: ax_std, ay_std).
    #[arg(long, default_value_t = dfps_nav::mppi::MppiConfig::default().noise)]
    mppi_noise: f32,
    /// The oracle knows only the moving discs within this distance of the robot, m (e.g. the LiDAR's 1 m);
    /// unset: all of them.
    #[arg(long)]
    oracle_sensing_range: Option<f32>,
    /// The oracle treats moving discs as this much larger, m (a margin for the moving discs only).
    #[arg(long, default_value_t = 0.0)]
    oracle_dynamic_margin: f32,
    /// How the oracle predicts the moving discs: exact (the simulator's motion), constant-velocity (straight
    /// lines, no wall reflection) or static (held where they are).
    #[arg(long, value_enum, default_value_t = dfps_nav::mppi::DiscPrediction::Exact)]
    oracle_prediction: dfps_nav::mppi::DiscPrediction,
    /// Error added to each known disc's velocity per axis and decision, m/s (a tracker's error), standard
    /// deviation.
    #[arg(long, default_value_t = 0.0)]
    oracle_velocity_noise: f32,
}

impl MppiArgs {
    fn config(&self) -> Result<dfps_nav::mppi::MppiConfig, String> {
        let c = dfps_nav::mppi::MppiConfig {
            samples: self.mppi_samples,
            horizon: self.mppi_horizon,
            temperature: self.mppi_temperature,
            noise: self.mppi_noise,
            sensing_range: self.oracle_sensing_range,
            dynamic_margin: self.oracle_dynamic_margin,
            prediction: self.oracle_prediction,
            velocity_noise: self.oracle_velocity_noise,
            ..Default::default()
        };
        c.validate()?;
        Ok(c)
    }

    fn controller(&self, name: &str) -> Result<dfps_nav::eval::Controller, String> {
        use dfps_nav::eval::Controller;
        Ok(match name {
            "mppi" => Controller::Mppi(self.config()?),
            "oracle" => Controller::Oracle(self.config()?),
            _ => Controller::Policy,
        })
    }
}

fn parse_goal_protocol(s: &str) -> Result<msg_bridge::GoalProtocol, String> {
    msg_bridge::GoalProtocol::parse(s).ok_or_else(|| format!("`{s}` is not a goal protocol; use `direct` or `plan`"))
}

#[derive(Subcommand)]
enum BenchCommand {
    /// Simulator env-steps per second with random actions, LiDAR on, all obstacles.
    Sim(BenchSimArgs),
    /// Trainer throughput: full loop env-steps/s and update samples/s on the config's network.
    Train(BenchTrainArgs),
    /// Batch-1 latency of the paper's actor through `PolicyModel::act`.
    Infer(BenchInferArgs),
    /// One decision of the policy, the MPPI baseline or the oracle: p50/p99 on one core and on all cores.
    Controller(BenchControllerArgs),
    /// ROS node timing over DDS loopback: scan→cmd_vel latency, 10 Hz period jitter, CPU and RSS.
    #[cfg(feature = "node")]
    Node(BenchNodeArgs),
}

#[cfg(feature = "node")]
#[derive(clap::Args)]
struct BenchNodeArgs {
    /// Scan-triggered control steps timed for the scan→cmd_vel latency (in-process, DDS loopback).
    #[arg(long, default_value_t = 5000, value_parser = at_least_one::<usize>)]
    ticks: usize,
    /// Rate of the synthetic scans during the latency phase, Hz.
    #[arg(long, default_value_t = 200.0, value_parser = positive::<f64>)]
    scan_hz: f64,
    /// Seconds of the 10 Hz phase (period jitter, CPU, RSS of a separate node process).
    #[arg(long, default_value_t = 60.0, value_parser = positive::<f64>)]
    jitter_secs: f64,
    /// Rate of /odom and /tf during the 10 Hz phase, Hz (scans stay at 10 Hz). Robots often publish them at
    /// 30–100 Hz: set yours to see what they cost the node.
    #[arg(long, default_value_t = 10.0, value_parser = positive::<f64>)]
    odom_hz: f64,
    /// Policy model; default: a randomly initialised actor written to a temp file.
    #[arg(long)]
    model: Option<PathBuf>,
    /// DDS domain for the benchmark's participants (loopback only).
    #[arg(long, default_value_t = 90, value_parser = domain_id)]
    domain: u16,
    /// Print one JSON object instead of a sentence.
    #[arg(long)]
    json: bool,
}

#[derive(clap::Args)]
struct BenchSimArgs {
    /// Scenario family: static, dynamic, static-noh, dynamic-noh.
    #[arg(long, default_value = "dynamic")]
    scenario: Scenario,
    /// Parallel environments.
    #[arg(long, default_value_t = 600, value_parser = at_least_one::<usize>)]
    envs: usize,
    /// Timed steps per environment.
    #[arg(long, default_value_t = 200, value_parser = at_least_one::<usize>)]
    steps: usize,
    /// Seed of the generated worlds and the random actions.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Simulator config TOML (defaults: the paper's Table I).
    #[arg(long)]
    sim_config: Option<PathBuf>,
    /// Print one JSON object instead of a sentence.
    #[arg(long)]
    json: bool,
}

#[derive(clap::Args)]
struct RenderArgs {
    /// Scenario family: static, dynamic, static-noh, dynamic-noh.
    #[arg(long, default_value = "static")]
    scenario: Scenario,
    /// Seed of the scene (the run seed of environment 0, episode `--episode`).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Episode index within the seed.
    #[arg(long, default_value_t = 0)]
    episode: u64,
    /// Simulator config TOML (defaults: the paper's Table I).
    #[arg(long)]
    sim_config: Option<PathBuf>,
    /// Output SVG path.
    #[arg(long, default_value = "scene.svg")]
    out: PathBuf,
}

/// Clap parser for a count that must be at least 1 (`--episodes`, `--ticks`, …): zero would run nothing and
/// print 0/0 ratios.
fn at_least_one<T>(s: &str) -> Result<T, String>
where
    T: std::str::FromStr + PartialOrd + From<u8>,
    T::Err: std::fmt::Display,
{
    let n: T = s.parse().map_err(|e: T::Err| e.to_string())?;
    if n < T::from(1) {
        return Err("must be at least 1".into());
    }
    Ok(n)
}

/// Clap parser for a rate, a duration or a distance: finite and > 0.
fn positive<T>(s: &str) -> Result<T, String>
where
    T: std::str::FromStr + Into<f64> + Copy,
    T::Err: std::fmt::Display,
{
    let x: T = s.parse().map_err(|e: T::Err| e.to_string())?;
    if !(x.into().is_finite() && x.into() > 0.0) {
        return Err("must be a finite number > 0".into());
    }
    Ok(x)
}

/// Clap parser for a DDS domain id (`--domain`): 0 to 232, as `ROS_DOMAIN_ID` allows.
#[cfg(feature = "node")]
fn domain_id(s: &str) -> Result<u16, String> {
    use dfps_nav::node::dds_env::{parse_domain_id, MAX_DOMAIN_ID};
    parse_domain_id(s).ok_or_else(|| format!("must be a DDS domain id, 0 to {MAX_DOMAIN_ID} (as ROS_DOMAIN_ID)"))
}

/// Clap parser for an angle: any finite number.
fn finite(s: &str) -> Result<f64, String> {
    let x: f64 = s.parse().map_err(|e: std::num::ParseFloatError| e.to_string())?;
    if !x.is_finite() {
        return Err("must be a finite number".into());
    }
    Ok(x)
}

/// `dfps-nav sim-robot --faults SPEC`: the fault-injection soak against a running node.
#[cfg(feature = "node")]
fn soak(a: SimRobotArgs) -> Result<(), String> {
    use dfps_nav::simrobot::faults::Schedule;
    use dfps_nav::simrobot::soak::{run_soak, SoakOptions};
    use dfps_nav::simrobot::SimRobotConfig;
    let mut schedule = Schedule::load(a.faults.as_deref().unwrap_or("default")).map_err(|e| e.to_string())?;
    if let Some(d) = a.duration {
        schedule.duration_s = d;
    }
    let sim = match &a.model {
        Some(m) => sim_config_for_model(a.sim_config.as_ref(), m)?,
        None => load_sim_config(a.sim_config.as_ref())?,
    };
    let opts = SoakOptions {
        dds: dfps_nav::node::dds_env::DdsEnv::from_env().map_err(|e| e.to_string())?,
        stamped_cmd_vel: !a.twist,
        schedule,
        scenarios: vec![a.scenario],
        seed: a.seed,
        node_pid: a.node_pid,
        discovery_timeout: std::time::Duration::from_secs(30),
    };
    let robot = SimRobotConfig { laser_mount_yaw: a.laser_mount_yaw, ..Default::default() };
    let mut next_note = 60.0;
    let rep = dfps_nav::node::run::block_on_local(run_soak(&opts, &sim, &robot, |t, goals| {
        if t >= next_note {
            eprintln!("soak: {t:.0} s, {goals} goals reached");
            next_note += 60.0;
        }
    }))
    .map_err(|e| e.to_string())?
    .map_err(|e| e.to_string())?;
    print!("{}", rep.summary());
    if let Some(dir) = &a.out {
        std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
        let path = dir.join("soak.json");
        let text = serde_json::to_string_pretty(&rep).map_err(|e| e.to_string())?;
        std::fs::write(&path, text).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
        println!("wrote {}", path.display());
    }
    if rep.passed() {
        Ok(())
    } else {
        Err(format!("soak failed {} criteria (see above)", rep.failures.len()))
    }
}

fn load_sim_config(path: Option<&PathBuf>) -> Result<SimConfig, String> {
    match path {
        None => Ok(SimConfig::default()),
        Some(p) => {
            let text = std::fs::read_to_string(p).map_err(|e| format!("cannot read {}: {e}", p.display()))?;
            let table: toml::Table = toml::from_str(&text).map_err(|e| format!("{}: {e}", p.display()))?;
            dfps_nav::rl::config::refuse_moved_sim_keys(&table, "").map_err(|e| format!("{}: {e}", p.display()))?;
            let cfg: SimConfig = table.try_into().map_err(|e| format!("{}: {e}", p.display()))?;
            cfg.validate().map_err(|e| format!("{}: {e}", p.display()))?;
            Ok(cfg)
        }
    }
}

/// The simulator config to evaluate `model` in: the file's, or by default Table I in the model's own
/// observation contract (beam count, limits, drag), so a model trained with other dynamics is scored in them.
fn sim_config_for_model(path: Option<&PathBuf>, model: &Path) -> Result<SimConfig, String> {
    match path {
        Some(_) => load_sim_config(path),
        None => {
            let m = dfps_nav::model::PolicyModel::load(model).map_err(|e| format!("{}: {e}", model.display()))?;
            Ok(SimConfig { contract: m.contract, ..SimConfig::default() })
        }
    }
}

/// What a replay takes from the node's command line (`ros_args`, after `--`): the planner parameters, the
/// topics the node would subscribe after remaps and namespace, its `control_frequency` and `model_path`. Values
/// the node leaves at their defaults are `None` here, so the replay's own choices (topics found by type, the
/// shipped model) stand. Warnings (unknown parameters, …) go to stderr as the node would log them.
#[cfg(feature = "replay")]
#[derive(Default)]
struct ReplayFromNode {
    planner: dfps_nav::planner::PlannerConfig,
    rate_hz: Option<f64>,
    model: Option<PathBuf>,
    scan_topic: Option<String>,
    odom_topic: Option<String>,
    plan_topic: Option<String>,
    cmd_vel_topic: Option<String>,
    tf_topic: Option<String>,
    tf_static_topic: Option<String>,
    accept_goal_pose: bool,
    goal_pose_topic: Option<String>,
}

#[cfg(all(feature = "node", feature = "replay"))]
fn replay_from_node(ros_args: &[String]) -> Result<ReplayFromNode, String> {
    use dfps_nav::node::{dds_env::DdsEnv, planner_api::planner_config, run::NodeSetup};
    if ros_args.is_empty() {
        return Ok(ReplayFromNode::default());
    }
    // No DDS participant is created; the environment is only read so the setup is the node's.
    let dds = DdsEnv::from_env().map_err(|e| e.to_string())?;
    let setup = NodeSetup::from_args_and_env(ros_args.iter().cloned(), dds.clone())
        .map_err(|e| format!("the ROS arguments after `--`: {e}"))?;
    let defaults =
        NodeSetup::from_args_and_env(Vec::<String>::new(), dds).map_err(|e| format!("the node's defaults: {e}"))?;
    for w in &setup.warnings {
        eprintln!("warning: {w}");
    }
    // A topic counts as chosen by the ROS arguments when a remap or namespace moved it off the node's default.
    let moved = |t: &String, d: &String| (t != d).then(|| t.clone());
    let (t, d) = (&setup.topics, &defaults.topics);
    let p = &setup.params;
    Ok(ReplayFromNode {
        planner: planner_config(p),
        rate_hz: (p.control_frequency != defaults.params.control_frequency).then_some(p.control_frequency),
        model: (!p.model_path.is_empty()).then(|| PathBuf::from(&p.model_path)),
        scan_topic: moved(&t.scan, &d.scan),
        odom_topic: moved(&t.odom, &d.odom),
        plan_topic: moved(&t.plan, &d.plan),
        cmd_vel_topic: moved(&t.cmd_vel, &d.cmd_vel),
        tf_topic: moved(&t.tf, &d.tf),
        tf_static_topic: moved(&t.tf_static, &d.tf_static),
        accept_goal_pose: p.accept_goal_pose,
        // The goal topic is read only with accept_goal_pose, so only then can a remap choose it.
        goal_pose_topic: moved(&t.goal_pose, &d.goal_pose).filter(|_| p.accept_goal_pose),
    })
}

fn run(cli: Cli) -> Result<(), String> {
    match cli.command {
        #[cfg(feature = "node")]
        Command::Node(a) => {
            dfps_nav::node::run::run_main(a.ros_args, dfps_nav::node::planner_api::load_planner)
                .map_err(|e| e.to_string())?;
        }
        #[cfg(feature = "node")]
        Command::SimRobot(a) if a.faults.is_some() => soak(a)?,
        #[cfg(feature = "node")]
        Command::SimRobot(a) => {
            use dfps_nav::simrobot::{dds::DdsOptions, demo, SimRobotConfig};
            let dds = dfps_nav::node::dds_env::DdsEnv::from_env().map_err(|e| e.to_string())?;
            let mut opts = DdsOptions::new(dds);
            opts.stamped_cmd_vel = !a.twist;
            opts.goal = a.goal;
            opts.step_timeout = std::time::Duration::from_secs_f64(a.step_timeout.clamp(0.01, 3600.0));
            let o = demo::StandaloneOptions {
                scenario: a.scenario,
                episodes: a.episodes,
                seed: a.seed,
                sim: load_sim_config(a.sim_config.as_ref())?,
                robot: SimRobotConfig { laser_mount_yaw: a.laser_mount_yaw, ..Default::default() },
                dds: opts,
                out: a.out,
                progress: true,
            };
            print!("{}", demo::run_standalone(&o).map_err(|e| e.to_string())?);
        }
        #[cfg(feature = "node")]
        Command::Demo(a) => {
            // RustDDS reports entities dropped after their participant at shutdown as errors, and the node's
            // slow-poll watchdog guards a 10 Hz wall timer the demo's /clock-driven node does not use (at
            // thousands of steps per second one poll handles many steps): noise here. RUST_LOG overrides.
            let _ = env_logger::Builder::from_env(
                env_logger::Env::default()
                    .default_filter_or("warn,dfps_nav::node::run=error,rustdds=off,ros2_client=off"),
            )
            .try_init();
            let sim = sim_config_for_model(a.sim_config.as_ref(), &a.model)?;
            let o = dfps_nav::simrobot::demo::DemoOptions {
                model: a.model,
                scenarios: a.scenarios,
                episodes: a.episodes,
                seed: a.seed,
                out: a.out,
                domain: a.domain,
                sim,
                node_params: a.node_params,
                goal: a.goal,
                progress: !a.json,
                ..Default::default()
            };
            let r = dfps_nav::simrobot::demo::run_demo(&o).map_err(|e| e.to_string())?;
            if a.json {
                println!("{}", serde_json::to_string(&r).map_err(|e| e.to_string())?);
            } else {
                print!("{}", r.summary());
            }
        }
        #[cfg(feature = "node")]
        Command::Bench(BenchCommand::Node(a)) => {
            // The in-process node's warnings (slow polls) go to stderr; RUST_LOG overrides.
            let _ = env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("warn,rustdds=off"))
                .try_init();
            let cfg = dfps_nav::node::bench::BenchConfig {
                ticks: a.ticks,
                scan_hz: a.scan_hz,
                jitter_secs: a.jitter_secs,
                odom_hz: a.odom_hz,
                model: a.model,
                domain: a.domain,
            };
            let r = dfps_nav::node::bench::run(&cfg).map_err(|e| e.to_string())?;
            if a.json {
                println!("{}", serde_json::to_string(&r).map_err(|e| e.to_string())?);
            } else {
                println!("{}", r.summary());
            }
        }
        Command::Bench(BenchCommand::Sim(a)) => {
            let cfg = load_sim_config(a.sim_config.as_ref())?;
            let r = sim::bench::run(&cfg, a.scenario, a.envs, a.steps, a.seed).map_err(|e| e.to_string())?;
            if a.json {
                println!("{}", serde_json::to_string(&r).map_err(|e| e.to_string())?);
            } else {
                println!(
                    "{}: {:.0} env-steps/s ({} envs × {} steps in {:.2} s on {} threads, {} episodes ended)",
                    r.scenario, r.env_steps_per_s, r.envs, r.steps, r.seconds, r.threads, r.episodes
                );
            }
        }
        Command::Bench(BenchCommand::Train(a)) => {
            let cfg = rl::config::TrainConfig::load(&a.config, &a.set).map_err(|e| e.to_string())?;
            let r = rl::bench::bench_train(cfg, a.iterations).map_err(|e| e.to_string())?;
            if a.json {
                println!("{}", serde_json::to_string(&r).map_err(|e| e.to_string())?);
            } else {
                println!(
                    "full loop {:.0} env-steps/s, update {:.0} samples/s, rollout {:.0} steps/s (epochs {}, {} envs)",
                    r.env_steps_per_s, r.update_samples_per_s, r.rollout_steps_per_s, r.epochs, r.num_envs
                );
            }
        }
        Command::Bench(BenchCommand::Controller(a)) => {
            let model =
                dfps_nav::model::PolicyModel::load(&a.model).map_err(|e| format!("{}: {e}", a.model.display()))?;
            let sim = SimConfig { contract: model.contract, ..SimConfig::default() };
            let r = dfps_nav::eval::controller_bench::bench_controller(
                &model,
                a.mppi.controller(&a.controller)?,
                &sim,
                a.decisions,
            )?;
            if a.json {
                println!("{}", serde_json::to_string(&r).map_err(|e| e.to_string())?);
            } else {
                println!(
                    "{}: one decision p50 {:.1} µs, p99 {:.1} µs on one core; p50 {:.1} µs, p99 {:.1} µs with all {} cores busy ({} decisions each)",
                    r.controller,
                    r.decision_us_p50,
                    r.decision_us_p99,
                    r.all_cores_decision_us_p50,
                    r.all_cores_decision_us_p99,
                    r.threads,
                    r.decisions
                );
            }
        }
        Command::Bench(BenchCommand::Infer(a)) => {
            let r = rl::bench::bench_infer(a.calls, a.symmetric);
            let s = dfps_nav::planner::bench::bench_step(rl::bench::bench_model(a.symmetric), a.calls, a.sleep_calls);
            if a.json {
                let mut v = serde_json::to_value(&r).map_err(|e| e.to_string())?;
                if let (Some(o), serde_json::Value::Object(extra)) =
                    (v.as_object_mut(), serde_json::to_value(&s).map_err(|e| e.to_string())?)
                {
                    o.extend(extra);
                }
                println!("{v}");
            } else {
                println!("act(): p50 {:.2} µs, p99 {:.2} µs over {} calls", r.infer_us_p50, r.infer_us_p99, r.calls);
                println!(
                    "Planner::step (360-beam scan): p50 {:.2} µs, p99 {:.2} µs over {} calls ({:.0}% drove)",
                    s.step_us_p50,
                    s.step_us_p99,
                    s.step_calls,
                    100.0 * s.step_drive_fraction
                );
                println!(
                    "Planner::step after a 100 ms sleep (as in the node): p50 {:.2} µs, p99 {:.2} µs over {} calls",
                    s.step_after_sleep_us_p50, s.step_after_sleep_us_p99, s.step_after_sleep_calls
                );
                println!(
                    "Planner::rollout(10), the local_plan preview: p50 {:.2} µs, p99 {:.2} µs",
                    s.rollout10_us_p50, s.rollout10_us_p99
                );
                println!(
                    "collision guard (180 bins, a command it cuts): p50 {:.2} µs, p99 {:.2} µs",
                    s.guard_us_p50, s.guard_us_p99
                );
            }
        }
        Command::Train(a) => {
            if a.resume && a.config.is_some() {
                eprintln!("note: --config is ignored with --resume; the run continues with its checkpoint's config");
            }
            let opts = rl::train::TrainOptions {
                config: a.config.unwrap_or_else(|| PathBuf::from("configs/ppo.toml")),
                out: a.out.clone(),
                seed: a.seed,
                steps: a.steps,
                init_from: a.init_from,
                resume: a.resume,
                overrides: a.set,
                progress: !a.quiet,
            };
            let modules = |c: &rl::config::TrainConfig| rl::psil::experience_modules(c).map_err(|e| e.to_string());
            let t = rl::train::run(&opts, &modules).map_err(|e| e.to_string())?;
            let recent = t.collector.stats.recent.len();
            let sr = if recent == 0 {
                "no episode has finished yet".to_string()
            } else {
                format!("success rate {:.1}% over the last {recent} episodes", 100.0 * t.success_rate())
            };
            eprintln!(
                "stopped at {} env steps ({} iterations); {sr}; wrote {}",
                t.env_steps,
                t.iteration,
                a.out.display()
            );
            if let Some(b) = t.best_eval {
                let best = a.out.join(rl::train::files::BEST_POLICY);
                // A run directory copied without it (a committed run, resumed elsewhere) has the record but not
                // the file; a later evaluation that beats the record writes it again.
                let file = if best.exists() {
                    format!("its policy is {}", best.display())
                } else {
                    format!("its policy file {} is not in this run directory", best.display())
                };
                eprintln!(
                    "best evaluation of the mean policy: SR {:.1}% CR {:.1}% at {} env steps ({} validation episodes); \
                     {file}",
                    100.0 * b.sr,
                    100.0 * b.cr,
                    b.env_steps,
                    t.cfg.eval_episodes,
                );
            }
        }
        Command::Experiment(a) => {
            use dfps_nav::experiment as ex;
            let spec = ex::Spec::load(&a.spec)?;
            if let Some(EmitKind::Slurm) = a.emit {
                let exe = std::env::current_exe().map_err(|e| format!("where is this binary? {e}"))?;
                let workdir = std::env::current_dir().map_err(|e| e.to_string())?;
                let opts = ex::slurm::SlurmOptions {
                    cpus_per_task: a.slurm_cpus as usize,
                    time: a.slurm_time,
                    partition: a.slurm_partition,
                    mem: a.slurm_mem,
                };
                // Slurm does not create the log directory, and a task without it fails before it starts.
                let logs = spec.out.join("slurm");
                std::fs::create_dir_all(&logs).map_err(|e| format!("{}: {e}", logs.display()))?;
                print!("{}", ex::slurm::job_array_script(&spec, &a.spec, &exe, &workdir, &opts));
                return Ok(());
            }
            let selector = match (a.run, a.run_index) {
                (Some(name), _) => Some(ex::RunSelector::Name(name)),
                (None, Some(i)) => Some(ex::RunSelector::Index(i)),
                (None, None) => None,
            };
            if let Some(sel) = selector {
                let r = ex::run_single(&spec, &sel, !a.quiet).map_err(|e| e.to_string())?;
                eprintln!(
                    "run {} finished: {} env steps; {}; gather the report with `dfps-nav experiment {} --report-only`",
                    r.run.name,
                    r.env_steps,
                    spec.run_dir(&r.run).join("result.json").display(),
                    a.spec.display()
                );
                return Ok(());
            }
            let opts =
                ex::StudyOptions { only: a.only, max_runs: a.max_runs, report_only: a.report_only, progress: !a.quiet };
            let (results, complete) = ex::run_study(&spec, &opts)?;
            eprintln!(
                "{} of {} runs finished{}; report: {}",
                results.len(),
                spec.runs.len(),
                if complete { "" } else { " (run the same command again to continue)" },
                spec.out.join("README.md").display()
            );
        }
        Command::Distill(a) => {
            let cfg = rl::distill::DistillConfig::load(&a.config, &a.set).map_err(|e| e.to_string())?;
            let model = cfg.initial_model().map_err(|e| e.to_string())?;
            let started = std::time::Instant::now();
            rl::distill::distill(model, &cfg, &a.out, true, |s| {
                eprintln!(
                    "distill {}/{} β {:.2}: {}/{} successes, {} collisions, {} labels ({} in all), loss {:.4}, {:.0} s",
                    s.iteration + 1,
                    cfg.iterations,
                    s.beta,
                    s.successes,
                    s.episodes,
                    s.collisions,
                    s.labels,
                    s.dataset,
                    s.loss,
                    started.elapsed().as_secs_f64()
                )
            })
            .map_err(|e| e.to_string())?;
            eprintln!("wrote {}", a.out.join("policy.safetensors").display());
        }
        Command::Export(a) => {
            let ck_path = a.run.join(rl::train::files::CHECKPOINT);
            let ck = rl::checkpoint::Checkpoint::load(&ck_path).map_err(|e| format!("{}: {e}", ck_path.display()))?;
            let trainer = rl::train::Trainer::from_checkpoint(ck, None, Vec::new()).map_err(|e| e.to_string())?;
            let mut model = trainer.policy_model();
            if let Some(sym) = a.symmetric {
                model.set_symmetric(sym).map_err(|e| format!("--symmetric: {e}"))?;
            }
            model.save(&a.out).map_err(|e| e.to_string())?;
            eprintln!("wrote {} ({} env steps)", a.out.display(), trainer.env_steps);
        }
        Command::Plot(a) => {
            rl::plot::plot_runs(&a.runs, &a.out).map_err(|e| e.to_string())?;
            eprintln!("wrote {}", a.out.display());
        }
        Command::Render(a) => {
            let cfg = load_sim_config(a.sim_config.as_ref())?;
            let mut env = Env::new(&cfg, a.scenario, a.seed, 0).map_err(|e| e.to_string())?;
            env.reset_to(a.episode).map_err(|e| e.to_string())?;
            let mut obs = vec![0.0; cfg.contract.obs_dim()];
            env.observe(&mut obs);
            let lidar = sim::lidar::Lidar::new(cfg.contract.n_beams, cfg.contract.lidar_range);
            let drawing =
                render::SceneDrawing { rays: Some((&lidar, env.position(), env.last_scan())), traces: vec![] };
            render::render_svg(&a.out, env.world(), &drawing)?;
            eprintln!("wrote {}", a.out.display());
        }
        Command::Eval(a) => {
            let mut opts = dfps_nav::eval::EvalOptions {
                scenario: a.scenario,
                episodes: a.episodes,
                seed: a.seed,
                sim: sim_config_for_model(a.sim_config.as_ref(), &a.model)?,
                render_dir: a.render.clone(),
                progress: !a.json,
                stochastic: a.stochastic,
                stall_escape: a.stall_escape.then(dfps_nav::planner::escape::EscapeConfig::default),
                goal_lookahead: a.goal_lookahead,
                controller: a.mppi.controller(&a.controller)?,
                ..Default::default()
            };
            if a.goal_lookahead.is_some_and(|l| !(l.is_finite() && l > 0.0)) {
                return Err("--goal-lookahead must be a distance > 0 in metres".into());
            }
            let mut model =
                dfps_nav::model::PolicyModel::load(&a.model).map_err(|e| format!("{}: {e}", a.model.display()))?;
            if let Some(sym) = a.symmetric {
                model.set_symmetric(sym).map_err(|e| format!("--symmetric: {e}"))?;
            }
            // The goal protocol is the model's own unless asked otherwise, whatever --sim-config says.
            opts.sim.contract.goal = a.goal.unwrap_or(model.contract.goal);
            opts.sim.contract.lookahead_distance = a.lookahead_distance.unwrap_or(model.contract.lookahead_distance);
            // Under plan goals the policy is evaluated as the planner core runs it, with its safety layers.
            let deployed = opts.sim.contract.goal == msg_bridge::GoalProtocol::Plan && a.controller == "policy";
            let planner = dfps_nav::planner::PlannerConfig::default();
            let guard_on = a.collision_guard.unwrap_or(deployed && planner.collision_guard);
            if !guard_on && (a.guard_margin.is_some() || a.guard_decel.is_some()) {
                return Err(
                    "--guard-margin and --guard-decel set the collision guard, which is off here (direct goals, \
                            a baseline, or --collision-guard false): add --collision-guard"
                        .into(),
                );
            }
            opts.collision_guard = guard_on.then(|| {
                let d = planner.guard_config();
                dfps_nav::planner::guard::GuardConfig {
                    margin: a.guard_margin.unwrap_or(d.margin),
                    decel: a.guard_decel.unwrap_or(d.decel),
                }
            });
            let source = match a.motion_shield.as_deref() {
                Some("truth") => Some(dfps_nav::eval::ShieldSource::Truth),
                Some("tracked") => Some(dfps_nav::eval::ShieldSource::Tracked),
                Some(_) => None,
                None => (deployed && planner.motion_shield).then_some(dfps_nav::eval::ShieldSource::Tracked),
            };
            if source.is_none()
                && (a.shield_horizon.is_some() || a.shield_margin.is_some() || a.tracker_fit_tolerance.is_some())
            {
                return Err("--shield-horizon, --shield-margin and --tracker-fit-tolerance set the motion shield, which \
                            is off here (direct goals, a baseline, or --motion-shield off): add --motion-shield tracked"
                    .into());
            }
            opts.motion_shield = source.map(|source| {
                let mut m = dfps_nav::eval::ShieldOptions::planner(&planner);
                m.source = source;
                m.shield.horizon_s = a.shield_horizon.unwrap_or(m.shield.horizon_s);
                m.shield.margin = a.shield_margin.unwrap_or(m.shield.margin);
                m.tracker.fit_tolerance = a.tracker_fit_tolerance.unwrap_or(m.tracker.fit_tolerance);
                m
            });
            let r = dfps_nav::eval::evaluate(&model, &opts).map_err(|e| format!("{}: {e}", a.model.display()))?;
            if let Some(w) = &r.goal_warning {
                eprintln!("warning: {w}");
            }
            if a.json {
                println!("{}", serde_json::to_string(&r).map_err(|e| e.to_string())?);
            } else {
                let m = &r.metrics;
                let pct = |x: f64| 100.0 * x;
                println!(
                    "{} on {} ({} episodes, seed {}, {} policy, agent radius {} m)",
                    a.model.display(),
                    r.scenario,
                    m.episodes,
                    r.seed,
                    r.policy,
                    r.agent_radius
                );
                println!("  SR  {:5.1}%  (95% CI {:.1}–{:.1})", pct(m.sr), pct(m.sr_ci[0]), pct(m.sr_ci[1]));
                println!("  CR  {:5.1}%  (95% CI {:.1}–{:.1})", pct(m.cr), pct(m.cr_ci[0]), pct(m.cr_ci[1]));
                let c = &r.collisions;
                if m.cr > 0.0 {
                    println!(
                        "      (wall {:.1}%, disc {:.1}%, trap {:.1}%, moving disc {:.1}% + ran down while not closing {:.1}%)",
                        pct(c.wall),
                        pct(c.disc),
                        pct(c.trap),
                        pct(c.dynamic),
                        pct(c.dynamic_run_down)
                    );
                }
                let t = &r.timeouts;
                println!(
                    "  timeout {:5.1}%  (parked {:.1}%, confined {:.1}%, wandering {:.1}%{})",
                    pct(m.timeout),
                    pct(t.parked),
                    pct(t.confined),
                    pct(t.wandering),
                    t.parked_goal_distance_median
                        .map(|d| format!("; parked a median {d:.2} m from the goal"))
                        .unwrap_or_default()
                );
                println!("  SPL {:.3}   SCT {:.3}", m.spl, m.sct);
                println!("  mean path {:.2} m, mean time {:.1} s", m.mean_path_length, m.mean_time_s);
                if let Some(d) = &a.render {
                    println!("  trajectories drawn in {}", d.display());
                }
            }
        }
        #[cfg(feature = "replay")]
        Command::Replay(a) => {
            if (a.plot || a.mcap) && a.out.is_none() {
                return Err("--plot and --mcap write into the output directory: pass --out DIR".into());
            }
            #[cfg(feature = "node")]
            let node = replay_from_node(&a.ros_args)?;
            #[cfg(not(feature = "node"))]
            let node = ReplayFromNode::default();
            let model = a.model.or(node.model).unwrap_or_else(|| PathBuf::from("models/dfps_nav_plan.safetensors"));
            // Roles whose topic the ROS arguments chose (no flag), so an error can say where the name came from.
            let from_node: Vec<&str> = [
                ("scan", a.scan_topic.is_none() && node.scan_topic.is_some()),
                ("odom", a.odom_topic.is_none() && node.odom_topic.is_some()),
                ("plan", a.plan_topic.is_none() && node.plan_topic.is_some()),
                ("cmd-vel", a.cmd_vel_topic.is_none() && node.cmd_vel_topic.is_some()),
                ("tf", a.tf_topic.is_none() && node.tf_topic.is_some()),
                ("tf-static", a.tf_static_topic.is_none() && node.tf_static_topic.is_some()),
                ("goal-pose", a.goal_pose_topic.is_none() && node.goal_pose_topic.is_some()),
            ]
            .into_iter()
            .filter_map(|(role, yes)| yes.then_some(role))
            .collect();
            let mut opts = dfps_nav::replay::ReplayOptions {
                planner: node.planner,
                control_rate_hz: a.rate.or(node.rate_hz).unwrap_or(10.0),
                scan_topic: a.scan_topic.or(node.scan_topic),
                odom_topic: a.odom_topic.or(node.odom_topic),
                plan_topic: a.plan_topic.or(node.plan_topic),
                cmd_vel_topic: a.cmd_vel_topic.or(node.cmd_vel_topic),
                tf_topic: a.tf_topic.or(node.tf_topic),
                tf_static_topic: a.tf_static_topic.or(node.tf_static_topic),
                accept_goal_pose: a.goal_pose_topic.is_some() || node.accept_goal_pose,
                goal_pose_topic: a.goal_pose_topic.or(node.goal_pose_topic),
                out_dir: a.out.clone(),
                plot: a.plot,
                write_mcap: a.mcap,
                progress: !a.json,
            };
            let explain = |e: dfps_nav::replay::ReplayError| match e {
                dfps_nav::replay::ReplayError::Topic { role, topic, why } if from_node.contains(&role) => format!(
                    "{topic}, the node's {} topic after the remaps and namespace in the ROS arguments: {why}; \
                     fix the remap or pass --{role}-topic",
                    role.replace('-', "_")
                ),
                e => e.to_string(),
            };
            #[derive(serde::Serialize)]
            struct Out<'a> {
                #[serde(flatten)]
                report: &'a dfps_nav::replay::Report,
                timing: &'a dfps_nav::replay::Timing,
            }
            let json_line = |r: &dfps_nav::replay::Report| {
                serde_json::to_string(&Out { report: r, timing: &r.timing }).map_err(|e| e.to_string())
            };
            // One bag's report: a JSON line, or the summary and where its files went.
            let show = |r: &dfps_nav::replay::Report, dir: Option<&std::path::Path>| -> Result<(), String> {
                if a.json {
                    println!("{}", json_line(r)?);
                } else {
                    print!("{}", r.summary());
                    if let Some(d) = dir {
                        println!("  wrote {}", d.display());
                    }
                }
                Ok(())
            };
            let policy = dfps_nav::replay::load_model(&model).map_err(|e| e.to_string())?;
            if let [bag] = a.bags.as_slice() {
                return show(&dfps_nav::replay::run(bag, &policy, &opts).map_err(explain)?, a.out.as_deref());
            }
            use dfps_nav::replay::batch::{self, BagOutcome};
            let dirs = a.out.as_deref().map(|out| batch::out_dirs(&a.bags, out));
            let mut outcomes = Vec::new();
            for (i, bag) in a.bags.iter().enumerate() {
                opts.out_dir = dirs.as_ref().map(|d| d[i].clone());
                let result = dfps_nav::replay::run(bag, &policy, &opts).map_err(explain);
                match &result {
                    Ok(r) => show(r, opts.out_dir.as_deref())?,
                    Err(e) if a.json => {
                        println!("{}", serde_json::json!({ "bag": bag.display().to_string(), "error": e }))
                    }
                    Err(e) => eprintln!("error: {}: {e}", bag.display()),
                }
                outcomes.push(BagOutcome { bag: bag.clone(), result });
            }
            if !a.json {
                print!("\n{}", batch::table(&outcomes));
            }
            if let Some(out) = &a.out {
                let path = out.join(batch::SUMMARY_CSV);
                std::fs::create_dir_all(out)
                    .and_then(|()| std::fs::write(&path, batch::summary_csv(&outcomes)))
                    .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
                if !a.json {
                    println!("wrote {}", path.display());
                }
            }
            let failed = outcomes.iter().filter(|o| o.result.is_err()).count();
            if failed > 0 {
                return Err(format!("{failed} of {} bags failed (each named above)", outcomes.len()));
            }
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
