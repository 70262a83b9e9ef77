//! The collision guard: the last word on the velocity command before it leaves the planner core.
//!
//! The policy is learned and has no guarantee; this is a small, checkable rule in the spirit of Nav2
//! collision_monitor's "approach" mode. Beam `i` (unit direction `u_i`, range `r_i` from the robot's centre)
//! allows approaching its obstacle only as fast as the robot can still stop in front of it at `decel`.
//! With `g_i = max(0, r_i − robot_radius − margin)` and `h = decel · dt / 2` (`dt` the contract's control
//! period, for which each command is held):
//!
//! ```text
//! v · u_i ≤ b_i = sqrt(h² + 2 · decel · g_i) − h
//! ```
//!
//! This is the continuous rule `sqrt(2 · decel · g_i)` of Nav2's "approach" mode made exact for a command held
//! for `dt`: a robot that travels `v · dt` at the commanded speed and then brakes by `decel · dt` per period
//! covers `v · dt / 2 + v² / (2 · decel)`, so the continuous rule would overshoot by up to `v · dt / 2`
//! (2.5 cm at 0.5 m/s and 10 Hz; `tests/collision_guard.rs` hit the disc with it at a 1 cm margin).
//!
//! The command is replaced by its Euclidean projection onto the intersection of these half-planes: the
//! nearest velocity that satisfies all of them, not a uniform slow-down, so motion along a wall (sideways to
//! the beams that see it) survives and only the component toward the obstacle is cut. A beam at or beyond
//! the LiDAR's range, or one that is not finite, sees nothing and constrains nothing.
//!
//! **Algorithm** (exact, deterministic, bounded): every `b_i ≥ 0`, so the feasible set `P` is a convex
//! polygon (possibly unbounded) containing 0. A command already in `P` is returned bit for bit. Otherwise
//! the projection `p*` satisfies `|p*| ≤ |v|` (projection onto a convex set holding 0 moves nothing
//! farther from 0), so only half-planes with `b_i < |v|` can matter, and intersecting them with a box of
//! half-size `|v| + 1` changes nothing. That box is clipped by each such half-plane in turn
//! (Sutherland–Hodgman: O(k · m) for k half-planes and m ≤ k + 4 vertices, at most 180 × 184 steps), and
//! `p*` is the nearest point on the resulting polygon's edges. Everything runs in `f64`; a last check in the
//! command's own `f32` pushes the result back across any boundary rounding left it outside of (shrinking it
//! toward 0, always feasible, only as a last resort). The buffers are sized at construction, so a tick
//! allocates nothing.
//!
//! The guard limits velocity, not acceleration: a command the guard cuts may need more deceleration than
//! the base has, which is why `decel` should not exceed what the robot can brake with (the contract's
//! `a_max` by default); `margin` is for range noise and the base's lag.

use msg_bridge::contract::ObservationContract;
use serde::{Deserialize, Serialize};

/// The guard's two parameters (`guard_margin`, `guard_decel`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GuardConfig {
    /// Clearance kept beyond the robot's radius, m: the robot aims to stop this far from the obstacle.
    pub margin: f32,
    /// Deceleration the braking distance assumes, m/s² (at most what the base can brake with).
    pub decel: f32,
}

impl Default for GuardConfig {
    /// 1 cm of margin and the contract's `a_max`, 1 m/s². The bound already stops the discrete robot short of
    /// the margin; the margin is for range noise. A wider one closes the gaps the global plan threads: over 600
    /// `static-noh` episodes the deployment model kept 99.7 % SR with 1 cm and fell to 94.7 % with 2 cm, parked in front of those gaps
    /// (`eval --collision-guard --guard-margin M`; models/MODEL_CARD.md).
    fn default() -> Self {
        Self { margin: 0.01, decel: 1.0 }
    }
}

impl GuardConfig {
    /// `Err((parameter, value, rule))` when a value is unusable.
    pub fn validate(&self) -> Result<(), (&'static str, f32, &'static str)> {
        if !(self.margin.is_finite() && self.margin >= 0.0) {
            return Err(("guard_margin", self.margin, "must be >= 0 m"));
        }
        if !(self.decel.is_finite() && self.decel > 0.0) {
            return Err(("guard_decel", self.decel, "must be > 0 m/s^2"));
        }
        Ok(())
    }

    /// The fastest approach beam range `range` allows when each command is held for `dt` seconds, m/s (∞ for
    /// a beam that sees nothing within `max_range`; `dt = 0` gives the continuous `sqrt(2 · decel · gap)`).
    pub fn speed_bound(&self, range: f32, max_range: f32, robot_radius: f32, dt: f32) -> f64 {
        if !range.is_finite() || range >= max_range {
            return f64::INFINITY;
        }
        let gap = (range as f64 - robot_radius as f64 - self.margin as f64).max(0.0);
        let h = self.decel as f64 * dt as f64 / 2.0;
        (h * h + 2.0 * self.decel as f64 * gap).sqrt() - h
    }
}

/// A guarded command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Guarded {
    /// The velocity to command, m/s (the input itself when nothing was violated).
    pub velocity: [f32; 2],
    /// The guard changed the command.
    pub limited: bool,
}

/// One half-plane `v · u ≤ b`.
#[derive(Debug, Clone, Copy)]
struct HalfPlane {
    u: [f64; 2],
    b: f64,
}

/// The guard with its buffers: build once, call every tick.
#[derive(Debug, Clone)]
pub struct CollisionGuard {
    cfg: GuardConfig,
    robot_radius: f32,
    max_range: f32,
    /// The contract's control period: each command is held this long.
    dt: f32,
    /// Unit directions of the contract's beams (`i·2π/n` CCW from +x), for [`CollisionGuard::guard_bins`].
    dirs: Vec<[f64; 2]>,
    planes: Vec<HalfPlane>,
    poly: Vec<[f64; 2]>,
    next: Vec<[f64; 2]>,
}

impl CollisionGuard {
    /// A guard for `contract`'s beams and range around a disc of `robot_radius` (the radius the ranges are
    /// measured against: with footprint inflation, the planner passes what is left after it).
    pub fn new(cfg: GuardConfig, contract: &ObservationContract, robot_radius: f32) -> Self {
        let n = contract.n_beams;
        // The contract's own beam angles (in f32, as `guard_beams` receives them), so both entry points and
        // every user of `beam_angle` agree on each direction to the last bit.
        let dirs = (0..n)
            .map(|i| {
                let (s, c) = (contract.beam_angle(i) as f64).sin_cos();
                [c, s]
            })
            .collect();
        Self {
            cfg,
            robot_radius,
            max_range: contract.lidar_range,
            dt: contract.dt,
            dirs,
            planes: Vec::with_capacity(n),
            poly: Vec::with_capacity(n + 4),
            next: Vec::with_capacity(n + 4),
        }
    }

    /// The parameters.
    pub fn config(&self) -> GuardConfig {
        self.cfg
    }

    /// Guard `v` against the policy's bins: `ranges[i]` is beam `i` of the contract (only the newest frame;
    /// extra entries are ignored).
    pub fn guard_bins(&mut self, v: [f32; 2], ranges: &[f32]) -> Guarded {
        self.planes.clear();
        for (d, &r) in self.dirs.iter().zip(ranges) {
            let b = self.cfg.speed_bound(r, self.max_range, self.robot_radius, self.dt);
            if b.is_finite() {
                self.planes.push(HalfPlane { u: *d, b });
            }
        }
        self.solve(v)
    }

    /// Guard an *acceleration* `a` of a robot moving at `v` under `contract`'s integrator, as the simulator
    /// runs it (`eval --collision-guard`): the velocity `a` would give is guarded against `ranges`, and a cut
    /// one is turned back into the acceleration that reaches it (still within `a_max`, so a large cut takes
    /// more than one step). Returns the acceleration to apply and whether the guard cut it.
    pub fn guard_acceleration(
        &mut self,
        contract: &ObservationContract,
        v: [f32; 2],
        a: [f32; 2],
        ranges: &[f32],
    ) -> ([f32; 2], bool) {
        let out = self.guard_bins(contract.integrate_velocity(v, a, contract.v_max), ranges);
        if out.limited {
            (contract.acceleration_to_reach(v, out.velocity), true)
        } else {
            (a, false)
        }
    }

    /// Guard `v` against a scan given as `(beam angle CCW from +x in rad, range in m)` pairs in the frame
    /// of `v`.
    pub fn guard_beams(&mut self, v: [f32; 2], beams: impl IntoIterator<Item = (f32, f32)>) -> Guarded {
        self.planes.clear();
        for (angle, r) in beams {
            let b = self.cfg.speed_bound(r, self.max_range, self.robot_radius, self.dt);
            if b.is_finite() && angle.is_finite() {
                let (s, c) = (angle as f64).sin_cos();
                self.planes.push(HalfPlane { u: [c, s], b });
            }
        }
        self.solve(v)
    }

    fn solve(&mut self, v: [f32; 2]) -> Guarded {
        let vd = [v[0] as f64, v[1] as f64];
        if !(vd[0].is_finite() && vd[1].is_finite()) {
            // Not the guard's call to make up a velocity: the planner refuses non-finite commands earlier.
            return Guarded { velocity: [0.0, 0.0], limited: true };
        }
        if self.planes.iter().all(|h| dot(h.u, vd) <= h.b) {
            return Guarded { velocity: v, limited: false };
        }
        let p = self.project(vd);
        Guarded { velocity: self.make_feasible(p), limited: true }
    }

    /// The nearest point to `v` (infeasible) of the polygon cut from a box around 0 by the half-planes
    /// that can bind (`b < |v|`).
    fn project(&mut self, v: [f64; 2]) -> [f64; 2] {
        let norm = v[0].hypot(v[1]);
        let l = norm + 1.0;
        let Self { planes, poly, next, .. } = self;
        poly.clear();
        poly.extend_from_slice(&[[-l, -l], [l, -l], [l, l], [-l, l]]);
        for h in planes.iter().filter(|h| h.b < norm) {
            next.clear();
            let m = poly.len();
            for i in 0..m {
                let (a, c) = (poly[i], poly[(i + 1) % m]);
                let (sa, sc) = (dot(h.u, a) - h.b, dot(h.u, c) - h.b);
                if sa <= 0.0 {
                    next.push(a);
                }
                if (sa <= 0.0) != (sc <= 0.0) {
                    let t = sa / (sa - sc);
                    next.push([a[0] + t * (c[0] - a[0]), a[1] + t * (c[1] - a[1])]);
                }
            }
            std::mem::swap(poly, next);
            if poly.is_empty() {
                // Only rounding can empty a set that holds 0; 0 satisfies every half-plane.
                return [0.0, 0.0];
            }
        }
        let m = poly.len();
        let mut best = poly[0];
        let mut best_d = f64::INFINITY;
        for i in 0..m {
            let q = nearest_on_segment(v, poly[i], poly[(i + 1) % m]);
            let d = (q[0] - v[0]).powi(2) + (q[1] - v[1]).powi(2);
            if d < best_d {
                best_d = d;
                best = q;
            }
        }
        best
    }

    /// `p` in `f32`, pushed back inside should rounding have left it just outside a half-plane. The push goes
    /// along the violated half-plane's normal, so a point on a boundary through 0 (a beam at the margin) stays
    /// where it is instead of collapsing to 0; shrinking toward 0 (always feasible) is the last resort.
    fn make_feasible(&self, p: [f64; 2]) -> [f32; 2] {
        let mut q = p;
        for _ in 0..4 {
            let out = [q[0] as f32, q[1] as f32];
            let od = [out[0] as f64, out[1] as f64];
            let worst = self.planes.iter().map(|h| (dot(h.u, od) - h.b, h.u)).max_by(|a, b| a.0.total_cmp(&b.0));
            match worst {
                Some((excess, u)) if excess > 0.0 => {
                    // Past the boundary by what f32 can resolve at this magnitude.
                    let step = excess + 1e-7 * (1.0 + od[0].abs() + od[1].abs());
                    q = [od[0] - step * u[0], od[1] - step * u[1]];
                }
                _ => return out,
            }
        }
        let od = [q[0] as f32 as f64, q[1] as f32 as f64];
        let mut scale = 1.0f64;
        for h in &self.planes {
            let s = dot(h.u, od);
            if s > h.b {
                scale = scale.min(h.b / s);
            }
        }
        // Just inside: the f32 product may round up again.
        let s = scale * (1.0 - 1e-6);
        [(od[0] * s) as f32, (od[1] * s) as f32]
    }
}

fn dot(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

fn nearest_on_segment(p: [f64; 2], a: [f64; 2], c: [f64; 2]) -> [f64; 2] {
    let e = [c[0] - a[0], c[1] - a[1]];
    let len2 = dot(e, e);
    if len2 <= 0.0 {
        return a;
    }
    let t = (dot([p[0] - a[0], p[1] - a[1]], e) / len2).clamp(0.0, 1.0);
    [a[0] + t * e[0], a[1] + t * e[1]]
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_xoshiro::Xoshiro256PlusPlus;

    const RADIUS: f32 = 0.05;

    /// A 5 cm margin keeps the numbers below round, whatever the default.
    fn guard() -> CollisionGuard {
        CollisionGuard::new(GuardConfig { margin: 0.05, decel: 1.0 }, &ObservationContract::default(), RADIUS)
    }

    /// The constraints written out again, independently of the guard's code: `(u_i, b_i)` per beam.
    fn constraints(cfg: GuardConfig, ranges: &[f32]) -> Vec<([f64; 2], f64)> {
        let c = ObservationContract::default();
        ranges
            .iter()
            .enumerate()
            .filter(|(_, r)| r.is_finite() && **r < c.lidar_range)
            .map(|(i, &r)| {
                let a = c.beam_angle(i) as f64;
                let gap = (r as f64 - RADIUS as f64 - cfg.margin as f64).max(0.0);
                let h = cfg.decel as f64 * c.dt as f64 / 2.0;
                ([a.cos(), a.sin()], (h * h + 2.0 * cfg.decel as f64 * gap).sqrt() - h)
            })
            .collect()
    }

    fn worst_violation(v: [f32; 2], cons: &[([f64; 2], f64)]) -> f64 {
        cons.iter().map(|(u, b)| u[0] * v[0] as f64 + u[1] * v[1] as f64 - b).fold(f64::NEG_INFINITY, f64::max)
    }

    /// A random scan: open space, one to three discs or walls at random bearings, some NaN and ∞ readings.
    fn random_scan(rng: &mut Xoshiro256PlusPlus) -> Vec<f32> {
        let mut r = vec![1.0f32; 180];
        for _ in 0..rng.random_range(1..4) {
            let centre = rng.random_range(0..180usize);
            let width = rng.random_range(1..60usize);
            let dist = rng.random_range(0.0..0.6f32);
            for k in 0..width {
                let i = (centre + k + 180 - width / 2) % 180;
                let off = (k as f32 - width as f32 / 2.0) * 2f32.to_radians();
                r[i] = r[i].min(dist / off.cos().abs().max(0.2));
            }
        }
        for _ in 0..rng.random_range(0..5) {
            let i = rng.random_range(0..180usize);
            r[i] = if rng.random_bool(0.5) { f32::NAN } else { f32::INFINITY };
        }
        r
    }

    #[test]
    fn guarded_command_never_violates_the_braking_constraint() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(34);
        let mut g = guard();
        let mut limited = 0;
        for case in 0..4000 {
            let ranges = random_scan(&mut rng);
            let cfg = GuardConfig { margin: rng.random_range(0.0..0.1), decel: rng.random_range(0.2..2.0) };
            g.cfg = cfg;
            let v = [rng.random_range(-0.6..0.6f32), rng.random_range(-0.6..0.6f32)];
            let out = g.guard_bins(v, &ranges);
            let cons = constraints(cfg, &ranges);
            let worst = worst_violation(out.velocity, &cons);
            assert!(worst <= 1e-6, "case {case}: {v:?} -> {out:?} violates a beam by {worst}");
            // Never faster than asked (projection onto a set holding 0), and a change is reported.
            let n = |a: [f32; 2]| (a[0] as f64).hypot(a[1] as f64);
            assert!(n(out.velocity) <= n(v) + 1e-6, "case {case}: {v:?} -> {out:?}");
            assert_eq!(out.limited, out.velocity != v, "case {case}");
            if out.limited {
                limited += 1;
                assert!(worst_violation(v, &cons) > 0.0, "case {case}: limited a feasible command");
            }
            // A command inside the set comes back unchanged, bit for bit.
            let inside = [out.velocity[0] * 0.999, out.velocity[1] * 0.999];
            if worst_violation(inside, &cons) <= 0.0 {
                assert_eq!(g.guard_bins(inside, &ranges), Guarded { velocity: inside, limited: false }, "case {case}");
            }
        }
        assert!(limited > 1000, "the scans should often bind: {limited} of 4000");
    }

    #[test]
    fn the_result_is_the_nearest_feasible_velocity() {
        // Compare with a brute-force search on a fine grid of feasible velocities.
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(7);
        let mut g = guard();
        for case in 0..40 {
            let ranges = random_scan(&mut rng);
            let v = [rng.random_range(-0.5..0.5f32), rng.random_range(-0.5..0.5f32)];
            let out = g.guard_bins(v, &ranges);
            let cons = constraints(g.cfg, &ranges);
            let dist = |p: [f32; 2]| ((p[0] - v[0]) as f64).hypot((p[1] - v[1]) as f64);
            let mut best = f64::INFINITY;
            for i in -100..=100 {
                for j in -100..=100 {
                    let p = [i as f32 * 0.005, j as f32 * 0.005];
                    if worst_violation(p, &cons) <= 0.0 {
                        best = best.min(dist(p));
                    }
                }
            }
            assert!(dist(out.velocity) <= best + 1e-6, "case {case}: {} > grid {best}", dist(out.velocity));
        }
    }

    #[test]
    fn a_wall_ahead_cuts_the_approach_and_keeps_the_sideways_motion() {
        // A flat wall 0.2 m ahead (x = 0.2): beam i at angle θ sees it at 0.2 / cos θ.
        let c = ObservationContract::default();
        let ranges: Vec<f32> = (0..180)
            .map(|i| {
                let cos = c.beam_angle(i).cos();
                if cos > 0.0 {
                    (0.2 / cos).min(1.0)
                } else {
                    1.0
                }
            })
            .collect();
        let mut g = guard();
        let ahead = g.cfg.speed_bound(0.2, 1.0, RADIUS, c.dt) as f32; // sqrt(0.05² + 2 · 1 · 0.1) − 0.05 ≈ 0.40
                                                                      // Straight at the wall: cut to the braking speed of the beam that sees it nearest.
        let out = g.guard_bins([0.5, 0.0], &ranges);
        assert!(out.limited && (out.velocity[0] - ahead).abs() < 1e-3 && out.velocity[1].abs() < 1e-6, "{out:?}");
        // Diagonally: the oblique beams, which see the wall farther but bind the diagonal sooner, cut a little
        // more than the forward component, and most of the sideways motion survives.
        let out = g.guard_bins([0.5, 0.3], &ranges);
        assert!(out.limited);
        assert!(out.velocity[0] < ahead && out.velocity[0] > 0.3, "forward cut below {ahead}: {out:?}");
        assert!(out.velocity[1] > 0.25, "sideways motion survives: {out:?}");
        // Sliding along the wall is not touched at all; backing away neither.
        assert_eq!(g.guard_bins([0.0, 0.4], &ranges), Guarded { velocity: [0.0, 0.4], limited: false });
        assert_eq!(g.guard_bins([-0.5, 0.0], &ranges), Guarded { velocity: [-0.5, 0.0], limited: false });
        // Touching the margin: no approach left, sideways still free.
        let touching: Vec<f32> = ranges.iter().map(|r| if *r < 1.0 { r * 0.5 } else { *r }).collect();
        let out = g.guard_bins([0.4, 0.2], &touching);
        assert!(out.velocity[0] <= 1e-6 && out.velocity[1] > 0.15, "{out:?}");
    }

    #[test]
    fn beams_as_angle_range_pairs_match_the_bins() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
        let c = ObservationContract::default();
        let mut g = guard();
        for _ in 0..200 {
            let ranges = random_scan(&mut rng);
            let v = [rng.random_range(-0.5..0.5f32), rng.random_range(-0.5..0.5f32)];
            let a = g.guard_bins(v, &ranges);
            let b = g.guard_beams(v, ranges.iter().enumerate().map(|(i, &r)| (c.beam_angle(i), r)));
            assert!((a.velocity[0] - b.velocity[0]).abs() < 1e-5 && (a.velocity[1] - b.velocity[1]).abs() < 1e-5);
        }
    }

    #[test]
    fn open_space_and_blind_beams_impose_nothing() {
        let mut g = guard();
        let v = [0.5, -0.1];
        assert_eq!(g.guard_bins(v, &[1.0; 180]), Guarded { velocity: v, limited: false });
        assert_eq!(g.guard_bins(v, &[f32::NAN; 180]), Guarded { velocity: v, limited: false });
        assert_eq!(g.guard_bins(v, &[f32::INFINITY; 180]), Guarded { velocity: v, limited: false });
        // Boxed in on all sides at the margin: only standing still is left.
        let out = g.guard_bins(v, &[0.08; 180]);
        assert!(out.limited && out.velocity[0].hypot(out.velocity[1]) < 1e-6, "{out:?}");
        assert!(GuardConfig { margin: -0.1, decel: 1.0 }.validate().is_err());
        assert!(GuardConfig { margin: 0.05, decel: 0.0 }.validate().is_err());
        assert!(GuardConfig::default().validate().is_ok());
    }
}
