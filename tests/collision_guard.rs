//! The collision guard (`planner::guard`, issue #34): in the planner core it cuts the command and says so; in
//! a hand-built scene a robot told to drive flat out at a disc stops short of it, while sideways motion along
//! a wall survives; `eval --collision-guard` reports it.

mod common;

use common::*;
use dfps_nav::eval::{evaluate, EvalOptions};
use dfps_nav::planner::guard::{CollisionGuard, GuardConfig};
use dfps_nav::planner::{Decision, Planner, PlannerConfig};
use dfps_nav::sim::geometry::Disc;
use dfps_nav::sim::{Env, Outcome, Scenario, SimConfig, World};

/// Drive `steps` of the constant action `a` through the guard, as `eval --collision-guard` does; returns the
/// agent's positions, whether it collided, and the last speed.
fn drive(world: World, a: [f32; 2], guard: Option<GuardConfig>, steps: usize) -> (Vec<[f32; 2]>, bool, f32) {
    let sim = SimConfig::default();
    let c = sim.contract;
    let mut env = Env::new(&sim, Scenario::StaticNoH, 1, 0).unwrap();
    env.set_world(world);
    let mut g = guard.map(|cfg| CollisionGuard::new(cfg, &c, sim.agent_radius()));
    let mut obs = vec![0.0; c.obs_dim()];
    let mut path = vec![env.position()];
    let mut crashed = false;
    for _ in 0..steps {
        env.observe(&mut obs);
        let act = match g.as_mut() {
            Some(g) => g.guard_acceleration(&c, env.velocity(), a, env.last_scan()).0,
            None => a,
        };
        let r = env.step(act);
        path.push(env.position());
        if let Some(rec) = r.record {
            crashed = rec.outcome == Outcome::Collision;
            break;
        }
    }
    let v = env.velocity();
    (path, crashed, v[0].hypot(v[1]))
}

fn world(discs: Vec<Disc>, start: [f32; 2], goal: [f32; 2]) -> World {
    World { half_size: 1.0, discs, rects: vec![], dynamic: vec![], start, goal }
}

#[test]
fn a_disc_straight_ahead_stops_the_robot_short_of_it() {
    // The disc's surface is 0.7 m ahead of the start; the goal is behind it, out of reach.
    let disc = Disc { x: 0.2, y: 0.0, r: 0.2 };
    let w = world(vec![disc], [-0.7, 0.0], [0.8, 0.8]);
    let (_, crashed, _) = drive(w.clone(), [1.0, 0.0], None, 100);
    assert!(crashed, "flat out without the guard hits the disc");
    let (path, crashed, speed) = drive(w, [1.0, 0.0], Some(GuardConfig::default()), 100);
    assert!(!crashed, "the guard must stop the robot short of the disc");
    let end = *path.last().unwrap();
    let gap = disc.surface_distance(end[0], end[1]) - SimConfig::default().agent_radius();
    assert!(speed < 1e-3, "stopped: {speed} m/s");
    // It got close (the guard cuts only what it must) and kept the margin, less a millimetre for the LiDAR's
    // 2° beams, which meet the disc a little beyond its nearest point.
    let margin = GuardConfig::default().margin;
    assert!(gap > margin - 0.001 && gap < margin + 0.03, "stopped {gap} m from the disc");
    let top = path.windows(2).map(|p| (p[1][0] - p[0][0]) / 0.1).fold(0.0f32, f32::max);
    assert!(top > 0.45, "it still drove at nearly full speed on the way: {top} m/s");
}

#[test]
fn sideways_motion_along_a_wall_survives() {
    // Start 0.15 m from the map's right wall (x = 1) and push diagonally into it: the guard stops the motion
    // toward the wall and leaves the motion along it.
    let w = world(vec![], [0.85, -0.7], [0.8, 0.8]);
    let (path, crashed, _) = drive(w, [1.0, 1.0], Some(GuardConfig::default()), 20);
    assert!(!crashed);
    let end = *path.last().unwrap();
    assert!(end[0] < 1.0 - 0.05 - 0.02, "kept off the wall: x = {}", end[0]);
    assert!(end[1] - (-0.7) > 0.3, "slid along the wall: y {} -> {}", -0.7, end[1]);
}

fn wall_ahead_scan(now: msg_bridge::msgs::Time) -> msg_bridge::msgs::LaserScan {
    // The laser is mounted yawed by π (`tf_static(π)`): base angle θ = φ + π, so cos θ = −cos φ. A wall at
    // x = 0.12 m in base_link.
    scan(now, "laser", 360, -std::f32::consts::PI, std::f32::consts::TAU / 360.0, |phi| {
        let c = -phi.cos();
        if c > 0.05 {
            0.12 / c
        } else {
            f32::INFINITY
        }
    })
}

fn planner(guard: bool) -> Planner {
    let cfg = PlannerConfig { collision_guard: guard, ..Default::default() };
    let mut p = Planner::new(goal_seeking_model(2.0, 1.0), cfg).unwrap();
    p.on_tf(&tf_static(std::f64::consts::PI), true);
    p.set_plan(straight_path(t(10.0), [0.0, 0.0], [2.0, 0.0])).unwrap();
    p
}

fn tick(p: &mut Planner, now: f64, scan: msg_bridge::msgs::LaserScan) -> dfps_nav::planner::Command {
    p.on_tf(&tf_dynamic(t(now), 0.0, 0.0, 0.0), false);
    p.on_scan(&scan, t(now));
    p.on_odom(&odom(t(now), 0.0, 0.0, 0.4, 0.0), t(now));
    match p.step(t(now)) {
        Decision::Drive(c) => c,
        Decision::Stop(r) => panic!("expected to drive, stopped: {r}"),
    }
}

#[test]
fn the_planner_cuts_the_command_says_so_and_integrates_from_the_cut() {
    // Without the guard the policy accelerates from 0.4 m/s to v_max into the wall.
    let c = tick(&mut planner(false), 10.0, wall_ahead_scan(t(10.0)));
    assert!(!c.guard_limited && (c.velocity[0] - 0.5).abs() < 1e-6, "{c:?}");
    // With it: at most sqrt(h² + 2 · decel · (0.12 − robot_radius − margin)) − h toward the wall, h = decel·dt/2.
    let mut p = planner(true);
    let c = tick(&mut p, 10.0, wall_ahead_scan(t(10.0)));
    let g = GuardConfig::default();
    let h = g.decel * 0.1 / 2.0;
    let bound = (h * h + 2.0 * g.decel * (0.12 - 0.05 - g.margin)).sqrt() - h;
    assert!(bound < 0.4, "the wall must bind: {bound}");
    assert!(c.guard_limited && c.velocity[0] <= bound + 1e-5 && c.velocity[0] > bound - 0.01, "{c:?}");
    assert!((c.speed - c.velocity[0].hypot(c.velocity[1])).abs() < 1e-6, "speed is the guarded one");
    assert!(c.action[0] > 0.9, "the action stays the policy's: {c:?}");
    // The next command integrates from what was commanded (the cut + a_max·dt), not from the policy's 0.5.
    let c = tick(&mut p, 10.1, open_scan(t(10.1)));
    assert!(!c.guard_limited && (c.velocity[0] - (bound + 0.1)).abs() < 0.01, "{c:?}");
}

#[test]
fn bad_guard_parameters_are_refused_by_name() {
    for (cfg, name) in [
        (PlannerConfig { guard_margin: -0.1, ..Default::default() }, "guard_margin"),
        (PlannerConfig { guard_margin: 1.5, ..Default::default() }, "guard_margin"),
        (PlannerConfig { guard_decel: 0.0, ..Default::default() }, "guard_decel"),
        (PlannerConfig { guard_decel: f32::NAN, ..Default::default() }, "guard_decel"),
    ] {
        let e = Planner::new(goal_seeking_model(2.0, 1.0), cfg).unwrap_err().to_string();
        assert!(e.contains(name), "{e}");
    }
}

#[test]
fn eval_reports_the_guard_and_it_prevents_collisions() {
    // The PD "policy" ignores obstacles, so it collides often; the guard turns those into stops.
    let model = goal_seeking_model(2.0, 1.5);
    let base = EvalOptions { scenario: Scenario::StaticNoH, episodes: 30, seed: 777, ..Default::default() };
    let off = evaluate(&model, &base).unwrap();
    let on = evaluate(&model, &EvalOptions { collision_guard: Some(GuardConfig::default()), ..base }).unwrap();
    assert!(off.metrics.cr > 0.1, "the PD controller should collide: CR {}", off.metrics.cr);
    assert!(on.metrics.cr < off.metrics.cr / 2.0, "CR {} with the guard, {} without", on.metrics.cr, off.metrics.cr);
    let json: serde_json::Value = serde_json::to_value(&on).unwrap();
    assert_eq!(json["collision_guard"]["margin"].as_f64(), Some(GuardConfig::default().margin as f64));
    assert_eq!(json["collision_guard"]["decel"].as_f64(), Some(1.0));
    let f = json["guard_limited_fraction"].as_f64().unwrap();
    assert!(f > 0.0 && f < 1.0, "guard_limited_fraction {f}");
    let json: serde_json::Value = serde_json::to_value(&off).unwrap();
    assert!(json["collision_guard"].is_null() && json["guard_limited_fraction"].is_null(), "{json}");
    let bad = EvalOptions { collision_guard: Some(GuardConfig { margin: 0.05, decel: -1.0 }), ..Default::default() };
    assert!(evaluate(&model, &bad).unwrap_err().to_string().contains("guard_decel"));
}
