//! `dfps-nav bench infer`'s planner figure: the whole [`Planner::step`] — TF lookups, lookahead on a 2 m plan,
//! downsampling a 360-beam scan, normalisation, the actor, command integration — on a synthetic robot scene.

use super::{Planner, PlannerConfig};
use crate::model::PolicyModel;
use msg_bridge::msgs::{
    Header, LaserScan, Odometry, Path, Point, Pose, PoseStamped, Quaternion, TFMessage, Time, Transform,
    TransformStamped, Vector3,
};
use serde::Serialize;
use std::time::Instant;

/// Latency of `Planner::step`.
#[derive(Debug, Clone, Serialize)]
pub struct StepBench {
    /// Median, µs.
    pub step_us_p50: f64,
    /// 99th percentile, µs.
    pub step_us_p99: f64,
    /// Timed calls.
    pub step_calls: usize,
    /// Fraction of timed calls that produced a drive command (1.0: every call ran the full pipeline).
    pub step_drive_fraction: f64,
    /// Median of the same step when the thread slept one 100 ms control period before it, µs: what a
    /// step costs in the node, where caches and branch predictors have gone cold in between.
    pub step_after_sleep_us_p50: f64,
    /// 99th percentile of that, µs.
    pub step_after_sleep_us_p99: f64,
    /// Steps timed after a sleep.
    pub step_after_sleep_calls: usize,
    /// Median of [`Planner::rollout`] with 10 steps after a step that drove (the node's default
    /// `local_plan_steps`), µs: what `local_plan` adds to a tick before it is published.
    pub rollout10_us_p50: f64,
    /// 99th percentile of that, µs.
    pub rollout10_us_p99: f64,
    /// Median of the collision guard alone ([`super::guard::CollisionGuard::guard_bins`]) on a cluttered
    /// 180-bin scan with a command it must cut, µs: what `collision_guard: true` adds to a step.
    pub guard_us_p50: f64,
    /// 99th percentile of that, µs.
    pub guard_us_p99: f64,
}

fn tf(stamp: Time, parent: &str, child: &str, x: f64, y: f64, yaw: f64) -> TransformStamped {
    TransformStamped {
        header: Header::new(stamp, parent),
        child_frame_id: child.into(),
        transform: Transform { translation: Vector3 { x, y, z: 0.0 }, rotation: Quaternion::from_yaw(yaw) },
    }
}

/// Time `calls` planner steps with `model` back to back, then `sleep_calls` steps each after a 100 ms sleep,
/// feeding a fresh 360-beam scan, odometry and TF before each.
pub fn bench_step(model: PolicyModel, calls: usize, sleep_calls: usize) -> StepBench {
    let contract = model.contract;
    let mut p = Planner::new(model, PlannerConfig::default()).expect("default config is valid");
    p.on_tf(
        &TFMessage { transforms: vec![tf(Time::default(), "base_link", "laser", 0.05, 0.0, std::f64::consts::PI)] },
        true,
    );
    let path = Path {
        header: Header::new(Time::default(), "map"),
        poses: (0..=40)
            .map(|i| PoseStamped {
                header: Header::new(Time::default(), "map"),
                pose: Pose {
                    position: Point { x: i as f64 * 0.05, y: 0.3 * (i as f64 * 0.1).sin(), z: 0.0 },
                    orientation: Quaternion::default(),
                },
            })
            .collect(),
    };
    p.set_plan(path).expect("valid plan");
    let mut scan = LaserScan {
        header: Header::new(Time::default(), "laser"),
        angle_min: -std::f32::consts::PI,
        angle_max: std::f32::consts::PI,
        angle_increment: std::f32::consts::TAU / 360.0,
        time_increment: 0.0,
        scan_time: 0.1,
        range_min: 0.15,
        range_max: 12.0,
        ranges: (0..360)
            .map(|i| if i % 7 == 0 { f32::INFINITY } else { 0.5 + (i as f32 * 0.05).sin().abs() })
            .collect(),
        intensities: vec![],
    };
    let mut odom = Odometry {
        header: Header::new(Time::default(), "odom"),
        child_frame_id: "base_link".into(),
        ..Default::default()
    };
    let mut us = Vec::with_capacity(calls);
    let mut slept = Vec::with_capacity(sleep_calls);
    let mut drives = 0usize;
    let mut rollout_us = Vec::with_capacity(calls);
    for k in 0..calls + 100 + sleep_calls {
        if k >= calls + 100 {
            std::thread::sleep(std::time::Duration::from_millis(100));
        }
        let now = Time::from_nanos(k as i64 * 100_000_000);
        let x = (k % 20) as f64 * 0.02;
        p.on_tf(
            &TFMessage {
                transforms: vec![tf(now, "map", "odom", 0.0, 0.0, 0.0), tf(now, "odom", "base_link", x, 0.0, 0.1)],
            },
            false,
        );
        scan.header.stamp = now;
        p.on_scan(&scan, now);
        odom.header.stamp = now;
        odom.twist.twist.linear.x = 0.2;
        p.on_odom(&odom, now);
        let t0 = Instant::now();
        let d = p.step(now);
        let dt = t0.elapsed().as_secs_f64() * 1e6;
        if k >= calls + 100 {
            slept.push(dt);
        } else if k >= 100 {
            us.push(dt);
            drives += matches!(d, super::Decision::Drive(_)) as usize;
            let t0 = Instant::now();
            std::hint::black_box(p.rollout(10).len());
            rollout_us.push(t0.elapsed().as_secs_f64() * 1e6);
        }
        std::hint::black_box(d);
    }
    fn q(v: &mut [f64], f: f64) -> f64 {
        v.sort_by(|a, b| a.total_cmp(b));
        v.get(((v.len() as f64 - 1.0) * f).round() as usize).copied().unwrap_or(f64::NAN)
    }
    // The guard's worst case is many binding beams: obstacles 0.1–0.5 m away all round, a fast diagonal command.
    let mut guard = super::guard::CollisionGuard::new(super::guard::GuardConfig::default(), &contract, 0.05);
    let bins: Vec<f32> = (0..contract.n_beams).map(|i| 0.1 + 0.4 * (i as f32 * 0.05).sin().abs()).collect();
    let mut guard_us = Vec::with_capacity(calls);
    for k in 0..calls + 100 {
        let v = [0.5 * (k as f32 * 0.1).cos(), 0.5 * (k as f32 * 0.1).sin()];
        let t0 = Instant::now();
        let out = guard.guard_bins(std::hint::black_box(v), &bins);
        let dt = t0.elapsed().as_secs_f64() * 1e6;
        std::hint::black_box(out);
        if k >= 100 {
            guard_us.push(dt);
        }
    }
    StepBench {
        rollout10_us_p50: q(&mut rollout_us, 0.5),
        rollout10_us_p99: q(&mut rollout_us, 0.99),
        guard_us_p50: q(&mut guard_us, 0.5),
        guard_us_p99: q(&mut guard_us, 0.99),
        step_us_p50: q(&mut us, 0.5),
        step_us_p99: q(&mut us, 0.99),
        step_calls: us.len(),
        step_drive_fraction: drives as f64 / us.len().max(1) as f64,
        step_after_sleep_us_p50: q(&mut slept, 0.5),
        step_after_sleep_us_p99: q(&mut slept, 0.99),
        step_after_sleep_calls: slept.len(),
    }
}
