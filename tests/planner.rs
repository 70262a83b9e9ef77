//! The planner core: every stop reason, the speed bound, and driving toward the goal.

mod common;

use common::*;
use dfps_nav::planner::{Decision, Planner, PlannerConfig, StopReason};
use msg_bridge::msgs::{Path, SpeedLimit, Time};

fn ready_planner(model: dfps_nav::model::PolicyModel) -> Planner {
    let mut p = Planner::new(model, PlannerConfig::default()).unwrap();
    p.on_tf(&tf_static(std::f64::consts::PI), true);
    p.on_tf(&tf_dynamic(t(10.0), 0.0, 0.0, 0.0), false);
    p.on_scan(&open_scan(t(10.0)), t(10.0));
    p.on_odom(&odom(t(10.0), 0.0, 0.0, 0.0, 0.0), t(10.0));
    p.set_plan(straight_path(t(10.0), [0.0, 0.0], [2.0, 0.0])).unwrap();
    p
}

/// Fresh scan, odometry (at the origin, moving at `vx` m/s along x) and TF for a tick at `now`.
fn feed(p: &mut Planner, now: Time, vx: f64) {
    p.on_scan(&open_scan(now), now);
    p.on_odom(&odom(now, 0.0, 0.0, vx, 0.0), now);
    p.on_tf(&tf_dynamic(now, 0.0, 0.0, 0.0), false);
}

fn stop_reason(d: Decision) -> StopReason {
    match d {
        Decision::Stop(r) => r,
        Decision::Drive(c) => panic!("expected a stop, got {c:?}"),
    }
}

#[test]
fn drives_toward_the_goal_in_free_space() {
    let mut p = ready_planner(goal_seeking_model(2.0, 1.0));
    let Decision::Drive(c) = p.step(t(10.05)) else { panic!("should drive") };
    assert!(c.velocity[0] > 0.0 && c.velocity[1].abs() < 1e-6, "{c:?}");
    assert!((c.local_goal[0] - 0.8).abs() < 1e-6, "lookahead 0.8 m along +x: {:?}", c.local_goal);
    // The robot is yawed +90°: the goal (+x in map) is at −y in base_link, so the policy accelerates to −y.
    p.on_tf(&tf_dynamic(t(10.1), 0.0, 0.0, std::f64::consts::FRAC_PI_2), false);
    let Decision::Drive(c) = p.step(t(10.1)) else { panic!("should drive") };
    assert!((c.local_goal[1] + 0.8).abs() < 1e-6 && c.local_goal[0].abs() < 1e-6, "{c:?}");
    assert!(c.action[1] < 0.0 && c.action[0].abs() < 1e-3, "{c:?}");
    assert!(c.velocity[1] < 0.0, "{c:?}");
}

#[test]
fn each_stop_reason_is_produced() {
    // No plan.
    let mut p = Planner::new(goal_seeking_model(2.0, 1.0), PlannerConfig::default()).unwrap();
    assert_eq!(stop_reason(p.step(t(0.0))), StopReason::NoPlan);

    // Stale / missing scan, then stale odometry.
    let mut p = ready_planner(goal_seeking_model(2.0, 1.0));
    assert!(matches!(stop_reason(p.step(t(10.31))), StopReason::StaleScan(a) if a > 0.3));
    p.on_scan(&open_scan(t(10.5)), t(10.5));
    assert!(matches!(stop_reason(p.step(t(10.5))), StopReason::StaleOdom(_)));

    // TF: the dynamic link goes stale.
    let mut p = ready_planner(goal_seeking_model(2.0, 1.0));
    p.on_scan(&open_scan(t(11.0)), t(11.0));
    p.on_odom(&odom(t(11.0), 0.0, 0.0, 0.0, 0.0), t(11.0));
    assert!(matches!(stop_reason(p.step(t(11.0))), StopReason::Tf(_)));

    // TF: the laser frame is unknown.
    let mut p = ready_planner(goal_seeking_model(2.0, 1.0));
    let mut s = open_scan(t(10.0));
    s.header.frame_id = "laser_nowhere".into();
    p.on_scan(&s, t(10.0));
    assert!(matches!(stop_reason(p.step(t(10.0))), StopReason::Tf(e) if e.contains("laser")));

    // A blind laser (all NaN).
    let mut p = ready_planner(goal_seeking_model(2.0, 1.0));
    let s = scan(t(10.0), "laser", 360, -std::f32::consts::PI, std::f32::consts::TAU / 360.0, |_| f32::NAN);
    p.on_scan(&s, t(10.0));
    assert!(matches!(stop_reason(p.step(t(10.0))), StopReason::InvalidInput(e) if e.contains("blind")));

    // NaN odometry.
    let mut p = ready_planner(goal_seeking_model(2.0, 1.0));
    p.on_odom(&odom(t(10.0), 0.0, 0.0, f64::NAN, 0.0), t(10.0));
    assert!(matches!(stop_reason(p.step(t(10.0))), StopReason::InvalidInput(_)));

    // Goal reached.
    let mut p = ready_planner(goal_seeking_model(2.0, 1.0));
    p.on_tf(&tf_dynamic(t(10.0), 1.95, 0.0, 0.0), false);
    assert_eq!(stop_reason(p.step(t(10.0))), StopReason::GoalReached);

    // Empty and degenerate plans are rejected and leave no plan behind.
    let mut p = ready_planner(goal_seeking_model(2.0, 1.0));
    assert!(p.set_plan(Path::default()).is_err());
    assert_eq!(stop_reason(p.step(t(10.0))), StopReason::NoPlan);
    assert!(p.set_plan(straight_path(t(10.0), [1.0, 1.0], [1.0, 1.0])).is_err());

    // A plan in a frame TF does not know.
    let mut p = ready_planner(goal_seeking_model(2.0, 1.0));
    let mut path = straight_path(t(10.0), [0.0, 0.0], [2.0, 0.0]);
    path.header.frame_id = "elsewhere".into();
    p.set_plan(path).unwrap();
    assert!(matches!(stop_reason(p.step(t(10.0))), StopReason::Tf(e) if e.contains("plan")));
}

#[test]
fn invalid_parameters_are_rejected_by_name() {
    let bad = |f: fn(&mut PlannerConfig), name: &str| {
        let mut c = PlannerConfig::default();
        f(&mut c);
        let e = Planner::new(goal_seeking_model(1.0, 1.0), c).unwrap_err().to_string();
        assert!(e.contains(name), "{e}");
    };
    bad(|c| c.max_speed = 0.7, "max_speed");
    bad(|c| c.lookahead_distance = 1.5, "lookahead_distance");
    bad(|c| c.scan_timeout = -1.0, "scan_timeout");
    bad(|c| c.base_frame = String::new(), "base_frame");
}

#[test]
fn command_never_exceeds_the_speed_limits() {
    // Random actors give arbitrary actions; the command must stay within v_max, max_speed and speed_limit.
    for seed in 0..20 {
        let cfg = PlannerConfig { max_speed: if seed % 2 == 0 { 0.5 } else { 0.3 }, ..Default::default() };
        let mut p = Planner::new(random_model(seed), cfg.clone()).unwrap();
        p.on_tf(&tf_static(0.0), true);
        p.set_plan(straight_path(t(0.0), [0.0, 0.0], [0.0, -3.0])).unwrap();
        if seed % 3 == 0 {
            p.on_speed_limit(&SpeedLimit { percentage: true, speed_limit: 40.0, ..Default::default() }).unwrap();
        }
        let limit = if seed % 3 == 0 { cfg.max_speed.min(0.2) } else { cfg.max_speed };
        for k in 0..50 {
            let now = t(k as f64 * 0.1);
            p.on_tf(&tf_dynamic(now, 0.0, 0.0, k as f64 * 0.3), false);
            p.on_scan(&scan(now, "laser", 360, 0.0, 0.017453, |a| 0.3 + a.sin().abs()), now);
            p.on_odom(&odom(now, 0.0, 0.0, 0.4 * (k as f64).cos(), 0.4 * (k as f64).sin()), now);
            let v = p.step(now).velocity();
            let n = (v[0] * v[0] + v[1] * v[1]).sqrt();
            assert!(n <= limit + 1e-6, "seed {seed} tick {k}: |v| = {n} > {limit}");
        }
    }
}

#[test]
fn a_stop_restarts_integration_from_the_measured_velocity() {
    let mut p = ready_planner(goal_seeking_model(2.0, 0.0));
    // Drive a few ticks: the command accelerates from rest by at most a_max·dt per tick.
    let mut last = 0.0;
    for k in 1..=3 {
        let now = t(10.0 + 0.1 * k as f64);
        feed(&mut p, now, 0.0);
        let v = p.step(now).velocity()[0];
        assert!(v > last && v - last <= 0.1 + 1e-6, "tick {k}: {last} -> {v}");
        last = v;
    }
    // After a stop, the next command starts from odometry (here 0.05 m/s), not from the old command.
    let now = t(11.0);
    assert!(matches!(p.step(now), Decision::Stop(_)));
    feed(&mut p, now, 0.05);
    let v = p.step(now).velocity()[0];
    assert!(v <= 0.05 + 0.1 + 1e-6, "restarted from the measured 0.05 m/s: {v}");
}

#[test]
fn the_command_integrates_with_the_models_drag() {
    // A model trained in VMAS's damped dynamics (contract drag 0.25) that outputs no acceleration: the
    // commanded velocity coasts down by a quarter per tick, from the measured 0.4 m/s, as in training.
    let mut m = goal_seeking_model(0.0, 0.0);
    m.contract.drag = 0.25;
    let mut p = ready_planner(m);
    let mut expected = 0.4;
    for k in 1..=3 {
        let now = t(10.0 + 0.1 * k as f64);
        feed(&mut p, now, 0.4);
        expected *= 0.75;
        let v = p.step(now).velocity();
        assert!((v[0] - expected).abs() < 1e-6 && v[1].abs() < 1e-9, "tick {k}: {v:?}, expected {expected}");
    }
}

/// Drive a planner whose policy mean is zero (a robot parked in front of nothing) for `secs` at 10 Hz with
/// odometry that never moves; returns each tick's command.
fn parked_ticks(cfg: PlannerConfig, secs: f64) -> Vec<dfps_nav::planner::Command> {
    let mut p = Planner::new(goal_seeking_model(0.0, 0.0), cfg).unwrap();
    p.on_tf(&tf_static(std::f64::consts::PI), true);
    p.set_plan(straight_path(t(10.0), [0.0, 0.0], [2.0, 0.0])).unwrap();
    (1..=(secs * 10.0).round() as usize)
        .map(|k| {
            let now = t(10.0 + 0.1 * k as f64);
            feed(&mut p, now, 0.0);
            match p.step(now) {
                Decision::Drive(c) => c,
                d => panic!("tick {k}: {d:?}"),
            }
        })
        .collect()
}

#[test]
fn stall_escape_samples_the_policy_only_while_the_robot_is_stuck() {
    // Off (the default): the mean, zero, for ever.
    let off = parked_ticks(PlannerConfig::default(), 10.0);
    assert!(off.iter().all(|c| c.action == [0.0, 0.0] && !c.escaping));

    // On: 5 s of standing still, then 3 s of the policy's samples (σ = 1 here), then, still stuck, again.
    let cfg = PlannerConfig { stall_escape: true, escape_seed: 5, ..Default::default() };
    let on = parked_ticks(cfg.clone(), 10.0);
    let first = on.iter().position(|c| c.escaping).expect("an escape started");
    assert!((49..=51).contains(&first), "after 5 s of ticks, not at tick {first}");
    assert!(on[..first].iter().all(|c| c.action == [0.0, 0.0]));
    let escaping: Vec<_> = on[first..].iter().take_while(|c| c.escaping).collect();
    assert!(escaping.len() >= 30, "3 s of samples, got {} ticks", escaping.len());
    assert!(escaping.iter().all(|c| c.action != [0.0, 0.0] && c.action.iter().all(|a| a.abs() <= 1.0)));
    assert!(escaping.iter().any(|c| c.velocity[0].hypot(c.velocity[1]) > 0.0), "the samples move the robot");
    // Seeded: the same seed gives the same commands.
    assert_eq!(parked_ticks(cfg.clone(), 10.0), on);

    // A stop is not a stall: a scan gap at 4 s restarts the 5 s window.
    let mut p = Planner::new(goal_seeking_model(0.0, 0.0), cfg).unwrap();
    p.on_tf(&tf_static(std::f64::consts::PI), true);
    p.set_plan(straight_path(t(10.0), [0.0, 0.0], [2.0, 0.0])).unwrap();
    let mut escaped_at = None;
    for k in 1..=100 {
        let now = t(10.0 + 0.1 * k as f64);
        p.on_tf(&tf_dynamic(now, 0.0, 0.0, 0.0), false);
        p.on_odom(&odom(now, 0.0, 0.0, 0.0, 0.0), now);
        if k != 40 {
            p.on_scan(&open_scan(now), now);
        }
        if k == 40 {
            // No scan for this tick and the last one is 0.1 s old: make it stale by asking later.
            assert!(matches!(p.step(t(10.0 + 0.1 * k as f64 + 0.25)), Decision::Stop(StopReason::StaleScan(_))));
            continue;
        }
        if let Decision::Drive(c) = p.step(now) {
            if c.escaping && escaped_at.is_none() {
                escaped_at = Some(k);
            }
        }
    }
    let k = escaped_at.expect("an escape after the stop");
    assert!(k >= 90, "the window restarted at the stop (tick 40): escape at tick {k}");
    assert_eq!(p.escapes(), 1);
}

#[test]
fn a_model_that_stacks_scans_sees_the_previous_ticks_scan_behind_this_ones() {
    // The goal-seeking actor widened to two LiDAR frames (364 inputs); its weights on the LiDAR are zero, so
    // only the observation is under test.
    let mut m = goal_seeking_model(2.0, 1.0);
    m.contract.scan_history = 2;
    let d = m.contract.obs_dim();
    assert_eq!(d, 364);
    let mut l = dfps_nav::nn::Layer::zeros(d, 2);
    for (i, j) in [(0, 0), (1, 1)] {
        l.w[[i, j]] = 2.0;
    }
    m.actor.layers = vec![l];
    m.obs_mean = vec![0.0; d];
    m.obs_var = vec![1.0; d];
    let mut p = ready_planner(m);
    // A wall 0.5 m away all round at first, then 0.3 m: the LiDAR block of the second tick is
    // [0.3 …, 0.5 …].
    let ring = |now, r: f32| scan(now, "laser", 360, -std::f32::consts::PI, std::f32::consts::TAU / 360.0, move |_| r);
    let tick = |p: &mut Planner, now: f64, r: f32| {
        feed(p, t(now), 0.0);
        p.on_scan(&ring(t(now), r), t(now));
        assert!(matches!(p.step(t(now)), Decision::Drive(_)), "drives at {now}");
        p.last_observation().to_vec()
    };
    let o1 = tick(&mut p, 10.1, 0.5);
    assert_eq!(o1[4..184], o1[184..], "the first tick repeats its scan into both frames");
    let o2 = tick(&mut p, 10.2, 0.3);
    assert!(o2[4..184].iter().zip(&o1[4..184]).all(|(a, b)| a < b), "newest frame first: the nearer wall");
    assert_eq!(o2[184..], o1[4..184], "then the tick before");
    // A stop (here the scan goes stale) forgets the frames: driving again starts from the new scan alone.
    assert!(matches!(p.step(t(10.6)), Decision::Stop(_)));
    let o3 = tick(&mut p, 10.7, 0.4);
    assert_eq!(o3[4..184], o3[184..]);
    assert!(o3[4..184].iter().zip(&o2[4..184]).all(|(a, b)| a > b));
}

/// Found by the fault-injection soak (docs/soak.md): a scan of nothing but NaN and +inf, odometry that
/// teleports, and ROS time jumping back each made the planner drive blind, drive on a wrong pose, or stand
/// still for as long as the jump. Each now stops at once and drives again as soon as the inputs are consistent.
#[test]
fn soak_faults_stop_at_once_and_clear_with_consistent_inputs() {
    // NaN among +inf, not one reading: blind (open_scan, all +inf, is open space and drives).
    let mut p = ready_planner(goal_seeking_model(2.0, 1.0));
    let mut s = open_scan(t(10.0));
    s.ranges = (0..360).map(|i| if i % 2 == 0 { f32::NAN } else { f32::INFINITY }).collect();
    p.on_scan(&s, t(10.0));
    assert!(matches!(stop_reason(p.step(t(10.0))), StopReason::InvalidInput(e) if e.contains("blind")));
    p.on_scan(&open_scan(t(10.1)), t(10.1));
    assert!(matches!(p.step(t(10.1)), Decision::Drive(_)), "all +inf is open space");

    // Odometry that jumps 0.5 m in 0.1 s: stop; the next consistent message clears it.
    let mut p = ready_planner(goal_seeking_model(2.0, 1.0));
    feed(&mut p, t(10.1), 0.0);
    assert!(matches!(p.step(t(10.1)), Decision::Drive(_)));
    p.on_odom(&odom(t(10.2), 0.5, 0.0, 0.0, 0.0), t(10.2));
    p.on_scan(&open_scan(t(10.2)), t(10.2));
    p.on_tf(&tf_dynamic(t(10.2), 0.0, 0.0, 0.0), false);
    assert!(matches!(stop_reason(p.step(t(10.2))), StopReason::InvalidInput(e) if e.contains("odometry jumped")));
    p.on_odom(&odom(t(10.3), 0.52, 0.0, 0.0, 0.0), t(10.3));
    p.on_scan(&open_scan(t(10.3)), t(10.3));
    p.on_tf(&tf_dynamic(t(10.3), 0.0, 0.0, 0.0), false);
    assert!(matches!(p.step(t(10.3)), Decision::Drive(_)), "consistent again");
    // A new plan places the robot anew: its first odometry is no jump.
    p.set_plan(straight_path(t(10.4), [0.0, 0.0], [2.0, 0.0])).unwrap();
    p.on_odom(&odom(t(10.4), 7.0, 7.0, 0.0, 0.0), t(10.4));
    p.on_scan(&open_scan(t(10.4)), t(10.4));
    p.on_tf(&tf_dynamic(t(10.4), 0.0, 0.0, 0.0), false);
    assert!(matches!(p.step(t(10.4)), Decision::Drive(_)));

    // ROS time jumps back 5 s (use_sim_time): the transforms from before the jump must not outrank the new ones.
    let mut p = ready_planner(goal_seeking_model(2.0, 1.0));
    feed(&mut p, t(10.1), 0.0);
    assert!(matches!(p.step(t(10.1)), Decision::Drive(_)));
    feed(&mut p, t(5.2), 0.0);
    assert!(matches!(stop_reason(p.step(t(5.2))), StopReason::Tf(_)), "this tick's TF was ignored as older");
    feed(&mut p, t(5.3), 0.0);
    assert!(matches!(p.step(t(5.3)), Decision::Drive(_)), "driving one tick after the jump, not 5 s");
}
