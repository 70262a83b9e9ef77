//! The motion shield and its LiDAR tracker (`planner::shield`, `planner::tracker`; issue #32): in the
//! planner core a disc that crosses the robot's path is tracked from the scans alone and dodged, where the
//! collision guard alone stops in its way and is run down; `eval` runs the shield by default under plan
//! goals, reports it, and refuses bad parameters by name.

mod common;

use common::*;
use dfps_nav::eval::{evaluate, EvalOptions, ShieldOptions, ShieldSource};
use dfps_nav::planner::{Decision, Planner, PlannerConfig};
use dfps_nav::sim::config::Range;
use dfps_nav::sim::{Scenario, SimConfig};

/// Where the ray from `o` at angle `phi` meets the disc (centre `c`, radius `r`), if it does.
fn ray_disc(o: [f64; 2], phi: f64, c: [f64; 2], r: f64) -> Option<f64> {
    let d = [phi.cos(), phi.sin()];
    let m = [o[0] - c[0], o[1] - c[1]];
    let b = m[0] * d[0] + m[1] * d[1];
    let disc = b * b - (m[0] * m[0] + m[1] * m[1] - r * r);
    (disc >= 0.0).then(|| -b - disc.sqrt()).filter(|&s| s > 0.0)
}

/// The PD "policy" drives along +x toward a goal 2 m ahead at up to 0.5 m/s while a disc of radius 0.1
/// comes down from the left to cross its path; the robot moves as commanded. Returns the smallest gap
/// between the robot (radius 0.05) and the disc, and whether the shield acted.
fn crossing(cfg: PlannerConfig) -> (f64, bool) {
    let mut p = Planner::new(goal_seeking_model(2.0, 1.0), cfg).unwrap();
    p.on_tf(&tf_static(0.0), true);
    p.set_plan(straight_path(t(10.0), [0.0, 0.0], [2.0, 0.0])).unwrap();
    let (mut x, mut v) = ([0.0f64, 0.0], [0.0f64, 0.0]);
    // Aimed so that the robot, left alone, meets it about 0.9 m ahead after about 2 s.
    let (mut disc, w) = ([0.9, 0.8], [0.0, -0.4]);
    let (mut min_gap, mut shielded) = (f64::INFINITY, false);
    for k in 0..50 {
        let now = 10.0 + 0.1 * k as f64;
        p.on_tf(&tf_dynamic(t(now), x[0], x[1], 0.0), false);
        let sc = scan(t(now), "laser", 360, -std::f32::consts::PI, std::f32::consts::TAU / 360.0, |phi| {
            ray_disc(x, phi as f64, disc, 0.1).map_or(f32::INFINITY, |s| s as f32)
        });
        p.on_scan(&sc, t(now));
        p.on_odom(&odom(t(now), x[0], x[1], v[0], v[1]), t(now));
        let c = match p.step(t(now)) {
            Decision::Drive(c) => c,
            Decision::Stop(r) => panic!("tick {k}: stopped: {r}"),
        };
        shielded |= c.shielded;
        v = [c.velocity[0] as f64, c.velocity[1] as f64];
        x = [x[0] + v[0] * 0.1, x[1] + v[1] * 0.1];
        disc = [disc[0] + w[0] * 0.1, disc[1] + w[1] * 0.1];
        min_gap = min_gap.min((x[0] - disc[0]).hypot(x[1] - disc[1]) - 0.15);
        if x[0] > 1.6 {
            break;
        }
    }
    (min_gap, shielded)
}

#[test]
fn a_crossing_disc_is_dodged_from_the_scans_alone() {
    let none = PlannerConfig { collision_guard: false, motion_shield: false, ..Default::default() };
    let (gap, _) = crossing(none.clone());
    assert!(gap < 0.0, "the scenario must be a collision when nothing intervenes: gap {gap}");
    // The guard alone treats the disc as standing still: it stops in the disc's way, or too late.
    let (gap, _) = crossing(PlannerConfig { collision_guard: true, ..none.clone() });
    assert!(gap < 0.0, "the guard alone should not save it: gap {gap}");
    // The planner's defaults: shield, then guard.
    let (gap, shielded) = crossing(PlannerConfig::default());
    assert!(shielded, "the shield never acted");
    assert!(gap > 0.0, "the shielded robot touched the disc: gap {gap}");
}

#[test]
fn bad_shield_parameters_are_refused_by_name() {
    for (cfg, name) in [
        (PlannerConfig { shield_horizon: 0.0, ..Default::default() }, "shield_horizon"),
        (PlannerConfig { shield_horizon: f32::NAN, ..Default::default() }, "shield_horizon"),
        (PlannerConfig { shield_margin: -0.01, ..Default::default() }, "shield_margin"),
        (PlannerConfig { tracker_fit_tolerance: 0.0, ..Default::default() }, "tracker_fit_tolerance"),
    ] {
        let e = Planner::new(goal_seeking_model(2.0, 1.0), cfg).unwrap_err().to_string();
        assert!(e.contains(name), "{e}");
    }
}

#[test]
fn eval_with_the_tracked_shield_collides_less_with_moving_discs_and_says_so() {
    // The PD "policy" ignores obstacles; on a map of moving discs only (3 of them) they run into it.
    let model = goal_seeking_model(2.0, 1.5);
    let sim = SimConfig { static_count: Range::new(0, 0), dynamic_count: Range::new(3, 3), ..Default::default() };
    let base = EvalOptions { scenario: Scenario::DynamicNoH, episodes: 40, seed: 777, sim, ..Default::default() };
    let off = evaluate(&model, &base).unwrap();
    let shield = ShieldOptions::planner(&PlannerConfig::default());
    assert_eq!(shield.source, ShieldSource::Tracked);
    let on = evaluate(&model, &EvalOptions { motion_shield: Some(shield), ..base.clone() }).unwrap();
    let moving = |r: &dfps_nav::eval::EvalReport| r.collisions.dynamic + r.collisions.dynamic_run_down;
    assert!(moving(&off) > 0.1, "the PD controller should meet moving discs: {:?}", off.collisions);
    assert!(moving(&on) < moving(&off) / 2.0, "with the shield {:?}, without {:?}", on.collisions, off.collisions);
    let json: serde_json::Value = serde_json::to_value(&on).unwrap();
    assert_eq!(json["motion_shield"]["source"], "tracked");
    let f = json["motion_shield"]["changed_fraction"].as_f64().unwrap();
    assert!(f > 0.0 && f < 1.0, "changed_fraction {f}");
    assert!(serde_json::to_value(&off).unwrap().get("motion_shield").is_none());
    // The same episodes, deterministic.
    let again = evaluate(&model, &EvalOptions { motion_shield: Some(shield), ..base }).unwrap();
    assert_eq!(again.records, on.records);
}
