//! Sim-in-the-loop over DDS: the `local_planner` node (in-process, its own thread and DDS participant) drives
//! the simulated robot (`dfps_nav::simrobot`) through the real ROS interfaces — 360-beam `/scan`, `/odom`,
//! `/tf`, `/tf_static`, `/clock`, an A* plan sent as a `follow_path` goal, `cmd_vel` back — and the result is
//! compared with the same episodes run in-process (the node's control logic called directly) and with
//! `dfps-nav eval` (the policy on the simulator's own observation).
//!
//! The policy is the hand-made goal seeker (a PD law toward the local goal), not the shipped model: it
//! succeeds in some episodes and fails in others, so agreement between the runs is not agreement on "always
//! fails". Runs inside `unshare -rn` (loopback only) on ROS_DOMAIN_ID 65, like the node tests.

mod common;
// Only its network-namespace helper is used here, not the harness it re-exports.
#[allow(unused_imports)]
mod node_support;

use dfps_nav::sim::{Outcome, Scenario, SimConfig};
use dfps_nav::simrobot::demo::{run_loops, LoopSpec};
use dfps_nav::simrobot::report::metrics;
use dfps_nav::simrobot::{GoalSource, Job, SimRobotConfig};
use node_support::enter_netns;
use std::time::Instant;

const DOMAIN: u16 = 65;

/// One closed loop at a time: each compares timing-sensitive DDS runs step for step, and on two cores a
/// second loop beside it (plus its node and the re-executed test process) delays DDS enough to matter.
static ONE_LOOP_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Run the test `name` inside its own network namespace, one at a time; `Some(guard)` when the body should
/// run here.
fn enter_alone(name: &str, domain: u16) -> Option<std::sync::MutexGuard<'static, ()>> {
    let guard = ONE_LOOP_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    enter_netns(name, domain).then_some(guard)
}

#[test]
fn closed_loop_over_dds_matches_in_process_runs() {
    let Some(_alone) = enter_alone("closed_loop_over_dds_matches_in_process_runs", DOMAIN) else {
        return;
    };
    let t0 = Instant::now();
    let (_dir, model_path) = common::goal_seeking_model_file(2.0, 1.5);
    let sim = SimConfig::default();
    let robot = SimRobotConfig::default();
    let seed = 2026;
    let per_scenario = 10;
    let jobs = Job::set(&[Scenario::Static, Scenario::Dynamic], seed, per_scenario);

    // A short look-ahead keeps the PD law on the A* path (at the default 0.8 m it cuts corners into obstacles
    // and nearly always collides); the in-process run gets the same node parameters.
    let params = ["lookahead_distance:=0.3".to_string()];
    let mut seen = 0usize;
    let spec = LoopSpec {
        model: &model_path,
        domain: DOMAIN,
        sim: &sim,
        robot: &robot,
        jobs: &jobs,
        node_params: &params,
        tick_on_clock: true,
        goal: GoalSource::FollowPath,
    };
    let loops = run_loops(&spec, |_| seen += 1).unwrap();
    let dds = &loops.dds.runs;
    let in_process = &loops.in_process;

    // `dfps-nav eval --goal plan` on the same seeds and episodes, at the node's look-ahead: the policy sees the
    // carrot on the same A* plan, from the simulator's own 180-beam scan instead of the binned 360-beam one,
    // with the planner core's shield and guard as the node runs them by default.
    let planner = dfps_nav::planner::PlannerConfig::default();
    let model = dfps_nav::model::PolicyModel::load(&model_path).unwrap();
    let mut eval_sim = sim.clone();
    eval_sim.contract.goal = msg_bridge::GoalProtocol::Plan;
    eval_sim.contract.lookahead_distance = 0.3;
    let mut eval_records = Vec::new();
    for scenario in [Scenario::Static, Scenario::Dynamic] {
        let opts = dfps_nav::eval::EvalOptions {
            scenario,
            episodes: per_scenario,
            seed,
            sim: eval_sim.clone(),
            collision_guard: planner.collision_guard.then(|| planner.guard_config()),
            motion_shield: planner.motion_shield.then(|| dfps_nav::eval::ShieldOptions::planner(&planner)),
            ..Default::default()
        };
        eval_records.extend(dfps_nav::eval::evaluate(&model, &opts).unwrap().records);
    }
    let v_max = sim.contract.v_max;
    let (m_dds, m_in) = (metrics(dds, v_max), metrics(in_process, v_max));
    let m_eval = dfps_nav::eval::compute(&eval_records, v_max);
    let outcomes = |r: &[dfps_nav::simrobot::EpisodeRun]| r.iter().map(|e| e.record.outcome).collect::<Vec<_>>();
    eprintln!(
        "DDS        SR {:.3} CR {:.3} SPL {:.3} SCT {:.3} {:?}",
        m_dds.sr,
        m_dds.cr,
        m_dds.spl,
        m_dds.sct,
        outcomes(dds)
    );
    eprintln!(
        "in-process SR {:.3} CR {:.3} SPL {:.3} SCT {:.3} {:?}",
        m_in.sr,
        m_in.cr,
        m_in.spl,
        m_in.sct,
        outcomes(in_process)
    );
    eprintln!(
        "eval       SR {:.3} CR {:.3} SPL {:.3} SCT {:.3} {:?}",
        m_eval.sr,
        m_eval.cr,
        m_eval.spl,
        m_eval.sct,
        eval_records.iter().map(|r| r.outcome).collect::<Vec<_>>()
    );
    eprintln!(
        "{} DDS steps in {:.1} s, {} commands, fastest {:.3} m/s, {} republished; test {:.1} s",
        dds.iter().map(|r| r.record.steps).sum::<u32>(),
        loops.dds_wall_s,
        loops.dds.commands_received,
        loops.dds.max_cmd_speed,
        loops.dds.republished_steps,
        t0.elapsed().as_secs_f64()
    );

    // Every episode ended, and as what it says.
    assert_eq!((dds.len(), in_process.len(), seen), (jobs.len(), jobs.len(), jobs.len()));
    for (job, run) in jobs.iter().zip(dds) {
        assert_eq!((run.scenario, run.record.episode), (job.scenario, job.episode));
        let r = run.record;
        match r.outcome {
            Outcome::Timeout => assert_eq!(r.steps, sim.horizon, "{job:?}"),
            Outcome::Success | Outcome::Collision => assert!(r.steps < sim.horizon, "{job:?}"),
        }
        assert_eq!(run.commands, r.steps, "{job:?}: one command applied per simulated step");
        assert_eq!(run.trajectory.len(), r.steps as usize + 1);
        // Each episode starts at rest: its first command is one acceleration step, not the previous episode's
        // last speed (the planner integrates from the measured velocity after a cancel).
        let a_dt = (sim.contract.a_max * sim.contract.dt) as f64 + 1e-6;
        let first = run.first_command.unwrap();
        assert!(first[0].abs() <= a_dt && first[1].abs() <= a_dt, "{job:?}: first command {first:?}");
    }
    // No command, applied or not, exceeded the policy's speed limit. The planner clamps in f32, so a command
    // at the limit may read 0.5 + 1 ulp (6e-8) once widened to the message's f64.
    assert!(loops.dds.commands_received >= dds.iter().map(|r| r.commands as u64).sum::<u64>());
    assert!(loops.dds.max_cmd_speed <= 0.5 + 1e-6, "a cmd_vel of {} m/s", loops.dds.max_cmd_speed);
    assert!(loops.dds.max_cmd_speed > 0.3, "the robot never drove fast: {} m/s", loops.dds.max_cmd_speed);
    assert!(dds.iter().all(|r| r.max_cmd_speed <= 0.5 + 1e-6));
    // The comparison means something: the policy both succeeds and fails on this set.
    assert!(m_in.sr > 0.0 && m_in.sr < 1.0, "in-process SR {} leaves nothing to compare", m_in.sr);
    // The criterion: SR over DDS within 10 points of in-process SR on the same seeds.
    assert!((m_dds.sr - m_in.sr).abs() <= 0.10, "SR over DDS {} vs in-process {}", m_dds.sr, m_in.sr);
    assert!((m_dds.cr - m_in.cr).abs() <= 0.10, "CR over DDS {} vs in-process {}", m_dds.cr, m_in.cr);
    // Stronger: lock-step makes the DDS loop reproduce the in-process one step by step, also on a loaded
    // machine (the node waits for a step's sensors when DDS delivers its /clock first).
    for (job, (a, b)) in jobs.iter().zip(dds.iter().zip(in_process)) {
        assert_eq!(
            (a.record.outcome, a.record.steps),
            (b.record.outcome, b.record.steps),
            "{job:?}: DDS vs in-process ({} lock-step waits in the run)",
            loops.node.lockstep_waits
        );
        assert_eq!(a.trajectory, b.trajectory, "{job:?}: the DDS trajectory left the in-process one");
    }
    assert_eq!(loops.node.lockstep_incomplete, 0, "a step ran without its own sensors");
    // And `eval --goal plan` is the deployment loop episode for episode, up to the scan's binning.
    let agree = in_process.iter().zip(&eval_records).filter(|(a, b)| a.record.outcome == b.outcome).count();
    assert!(agree * 10 >= jobs.len() * 9, "eval --goal plan agrees with the in-process loop on {agree}/{}", jobs.len());
    // The node stepped once per simulated step (lock-step on /clock), plus one for each cancel.
    let steps: u64 = dds.iter().map(|r| r.record.steps as u64).sum();
    assert!(loops.node.ticks >= steps, "node ran {} ticks for {steps} steps", loops.node.ticks);
    assert!(t0.elapsed().as_secs() < 60, "took {:.1} s", t0.elapsed().as_secs_f64());
}

/// `dfps-nav sim-robot` against a node on its ordinary 10 Hz wall-clock timer (as a separately started
/// `local_planner` with `use_sim_time` runs): the loop runs in real time, and each simulated step still gets
/// exactly one command computed from that step's sensors, so the outcome is the in-process one. (A timer
/// tick can, rarely, fall between the arrival of a step's scan and of its clock; that tick's command is
/// discarded by its stamp but its integration carries into the next, so steps may differ by a few.)
#[test]
fn sim_robot_drives_a_wall_clock_node_in_real_time() {
    const DOMAIN_RT: u16 = 66;
    let Some(_alone) = enter_alone("sim_robot_drives_a_wall_clock_node_in_real_time", DOMAIN_RT) else {
        return;
    };
    let (_dir, model_path) = common::goal_seeking_model_file(2.0, 1.5);
    let sim = SimConfig { horizon: 120, ..Default::default() };
    let jobs = [
        Job { scenario: Scenario::Static, seed: 2026, episode: 0 },
        Job { scenario: Scenario::Static, seed: 2026, episode: 1 },
    ];
    let params = ["lookahead_distance:=0.3".to_string()];
    let spec = LoopSpec {
        model: &model_path,
        domain: DOMAIN_RT,
        sim: &sim,
        robot: &SimRobotConfig::default(),
        jobs: &jobs,
        node_params: &params,
        tick_on_clock: false,
        goal: GoalSource::FollowPath,
    };
    let t0 = Instant::now();
    let loops = run_loops(&spec, |_| {}).unwrap();
    let wall = loops.dds_wall_s;
    let steps: u32 = loops.dds.runs.iter().map(|r| r.record.steps).sum();
    eprintln!(
        "{steps} steps in {wall:.1} s; {:?}",
        loops.dds.runs.iter().map(|r| r.record.outcome).collect::<Vec<_>>()
    );
    for (a, b) in loops.dds.runs.iter().zip(&loops.in_process) {
        assert_eq!(a.record.outcome, b.record.outcome);
        assert!(a.record.steps.abs_diff(b.record.steps) <= 3, "{} vs {} steps", a.record.steps, b.record.steps);
        assert_eq!(a.commands, a.record.steps);
    }
    assert!(loops.dds.max_cmd_speed <= 0.5 + 1e-6);
    // About 10 steps per second of wall time: the node's timer sets the pace.
    let rate = steps as f64 / wall;
    assert!((5.0..=12.0).contains(&rate), "{rate:.1} steps/s");
    assert!(t0.elapsed().as_secs() < 40);
}

/// The node's two topic modes, driven like the action: the plan on `/plan` alone, and the goal alone on
/// `/goal_pose` (as RViz sends it, with `accept_goal_pose`; the node steers straight at it). Each is
/// reproduced step for step by the in-process reference, every step gets exactly one command, and no
/// episode starts under the previous episode's goal (its first command is one acceleration step from rest).
#[test]
fn topic_goals_over_dds_match_in_process_runs() {
    const DOMAIN_TOPIC: u16 = 68;
    let Some(_alone) = enter_alone("topic_goals_over_dds_match_in_process_runs", DOMAIN_TOPIC) else {
        return;
    };
    let t0 = Instant::now();
    let (_dir, model_path) = common::goal_seeking_model_file(2.0, 1.5);
    let sim = SimConfig { horizon: 400, ..Default::default() };
    let jobs = Job::set(&[Scenario::Static, Scenario::Dynamic], 2026, 4);
    let params = ["lookahead_distance:=0.3".to_string()];
    let a_dt = (sim.contract.a_max * sim.contract.dt) as f64 + 1e-6;
    let mut outcomes = Vec::new();
    for goal in [GoalSource::PlanTopic, GoalSource::GoalPose] {
        let spec = LoopSpec {
            model: &model_path,
            domain: DOMAIN_TOPIC,
            sim: &sim,
            robot: &SimRobotConfig::default(),
            jobs: &jobs,
            node_params: &params,
            tick_on_clock: true,
            goal,
        };
        let loops = run_loops(&spec, |_| {}).unwrap();
        let (dds, in_process) = (&loops.dds.runs, &loops.in_process);
        eprintln!(
            "{goal}: {:?} in {:.1} s, {} republished",
            dds.iter().map(|r| r.record.outcome).collect::<Vec<_>>(),
            loops.dds_wall_s,
            loops.dds.republished_steps
        );
        assert_eq!((dds.len(), in_process.len()), (jobs.len(), jobs.len()), "{goal}");
        for (job, (a, b)) in jobs.iter().zip(dds.iter().zip(in_process)) {
            assert_eq!(a.commands, a.record.steps, "{goal} {job:?}: one command applied per simulated step");
            let first = a.first_command.unwrap();
            assert!(first[0].abs() <= a_dt && first[1].abs() <= a_dt, "{goal} {job:?}: first command {first:?}");
            assert_eq!(
                (a.record.outcome, a.record.steps),
                (b.record.outcome, b.record.steps),
                "{goal} {job:?}: DDS vs in-process"
            );
            assert_eq!(a.trajectory, b.trajectory, "{goal} {job:?}: the DDS trajectory left the in-process one");
        }
        assert!(loops.dds.max_cmd_speed <= 0.5 + 1e-6 && loops.dds.max_cmd_speed > 0.3, "{goal}");
        assert_eq!(loops.node.lockstep_incomplete, 0, "{goal}: a step ran without its own sensors");
        outcomes.push(dds.iter().map(|r| r.record.outcome).collect::<Vec<_>>());
    }
    // The comparison means something: the runs both reach goals and fail.
    let all: Vec<Outcome> = outcomes.concat();
    assert!(all.contains(&Outcome::Success) && all.iter().any(|o| *o != Outcome::Success), "{all:?}");
    assert!(t0.elapsed().as_secs() < 60, "took {:.1} s", t0.elapsed().as_secs_f64());
}

/// `dfps-nav demo --goal goal-pose --json` from the command line: the binary starts the node with
/// `accept_goal_pose`, the sim-robot sends goal poses, and the report says which goal source it ran.
#[test]
fn demo_cli_runs_goal_poses_and_reports_the_source() {
    const DOMAIN_CLI: u16 = 69;
    let Some(_alone) = enter_alone("demo_cli_runs_goal_poses_and_reports_the_source", DOMAIN_CLI) else {
        return;
    };
    let out_dir = tempfile::tempdir().unwrap();
    let domain = DOMAIN_CLI.to_string();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_dfps-nav"))
        .args(["demo", "--goal", "goal-pose", "--scenarios", "static", "--episodes", "2", "--json"])
        .args(["--domain", domain.as_str(), "--out"])
        .arg(out_dir.path())
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "demo failed:\n{stderr}");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let rep: serde_json::Value = serde_json::from_str(stdout.lines().last().unwrap()).unwrap();
    assert_eq!(rep["goal"], "goal-pose");
    let s = &rep["scenarios"][0];
    assert_eq!((s["episodes"].as_u64(), s["identical_to_in_process"].as_u64()), (Some(2), Some(2)), "{s}");
    assert!(out_dir.path().join("report.json").exists() && out_dir.path().join("episodes.svg").exists());
}

/// Kills a child process when dropped, so a failing test leaves no node or sim-robot behind.
struct Child(std::process::Child);

impl Drop for Child {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A stop and continue (Ctrl-Z then `fg`) ends RustDDS's threads in the sim-robot, which cannot go on without
/// them: it used to fail blaming the node ("is the node running with use_sim_time:=true?"). It now says
/// that its own DDS threads ended, and why.
#[test]
fn sim_robot_says_its_dds_ended_after_a_stop_and_continue() {
    const DOMAIN_STOP: u16 = 82;
    let Some(_alone) = enter_alone("sim_robot_says_its_dds_ended_after_a_stop_and_continue", DOMAIN_STOP) else {
        return;
    };
    // Their stderr goes to files: a pipe nobody reads while they run could fill and block them.
    let logs = tempfile::tempdir().unwrap();
    let cli = |args: &[&str], log: &str| {
        std::process::Command::new(env!("CARGO_BIN_EXE_dfps-nav"))
            .args(args)
            .env("ROS_DOMAIN_ID", DOMAIN_STOP.to_string())
            .env("ROS_LOCALHOST_ONLY", "1")
            .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .stdout(std::process::Stdio::null())
            .stderr(std::fs::File::create(logs.path().join(log)).unwrap())
            .spawn()
            .unwrap()
    };
    let _node = Child(cli(
        &[
            "node",
            "--ros-args",
            "-p",
            "use_sim_time:=true",
            "-p",
            "enable_stamped_cmd_vel:=true",
            "-p",
            "xy_goal_tolerance:=0.04",
        ],
        "node.log",
    ));
    let mut robot = Child(cli(&["sim-robot", "--scenario", "static", "--episodes", "50", "--seed", "1"], "robot.log"));
    // Mid-run: the node found and the first episode driving (each episode runs in real time).
    std::thread::sleep(std::time::Duration::from_secs(6));
    assert!(robot.0.try_wait().unwrap().is_none(), "the sim-robot ended before it was stopped");
    let pid = robot.0.id().to_string();
    for sig in ["-STOP", "-CONT"] {
        assert!(std::process::Command::new("kill").args([sig, pid.as_str()]).status().unwrap().success());
        std::thread::sleep(std::time::Duration::from_millis(300));
    }
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = robot.0.try_wait().unwrap() {
            break s;
        }
        assert!(t0.elapsed().as_secs() < 60, "the sim-robot still runs 60 s after a stop and continue");
        std::thread::sleep(std::time::Duration::from_millis(200));
    };
    let stderr = std::fs::read_to_string(logs.path().join("robot.log")).unwrap();
    assert!(!status.success());
    assert!(stderr.contains("this process's DDS") && stderr.contains("stopped and continued"), "{stderr}");
}
