//! The motion shield: keeps the policy's action out of the way of obstacles that move.
//!
//! The policy sees one LiDAR frame and cannot tell a disc that stands from one that is about to run it down;
//! the collision guard (`planner::guard`) treats everything it sees as standing still. The shield is given
//! the moving obstacles near the robot, each as a disc with a position and a velocity (from the LiDAR
//! tracker, `planner::tracker`, on the robot; from the simulator's state in `eval --motion-shield truth`),
//! and predicts them along straight lines.
//!
//! **Rule.** An action is *safe* when, after holding it for one control period, the robot still has a way
//! out: one of a fixed set of recovery manoeuvres (braking, or a dodge: full acceleration in one of
//! `directions` headings for 2 or 5 periods or to the end, then braking), over the rest of `horizon_s`, keeps
//! it clear of every predicted moving disc by `margin` and of every static scan point (held still) by more
//! than zero. The policy's action is returned bit for bit
//! when it is safe. Otherwise the shield returns the safe candidate nearest to it (the candidates are braking,
//! coasting, and `directions` headings at full and half acceleration); if none is safe, the one that keeps
//! the most clearance. The same rollout as the simulator (`ObservationContract::integrate_velocity`,
//! semi-implicit Euler, obstacles moved after the robot) is used, so a prediction that is exact gives a
//! recovery that is exact.
//!
//! A robot that keeps a way out stays clear as long as the predictions hold, up to the coarseness of the
//! recovery set: the rest of one tick's recovery is close to one of the next tick's. Straight-line
//! prediction is wrong for a disc about to bounce off a wall; most of the collisions left in simulation are
//! those (models/MODEL_CARD.md, "Motion shield").
//!
//! Cost: at most `(2·directions + 3) · (3·directions + 1) · steps` robot states, each checked against the
//! obstacles within reach, with early exits; about 0.3 ms per decision on `dynamic` (docs/performance.md,
//! session 27), nothing when no moving obstacle is within reach.

use msg_bridge::contract::ObservationContract;
use serde::{Deserialize, Serialize};

/// The shield's parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ShieldConfig {
    /// How far ahead the moving obstacles are predicted and a way out must exist, s.
    pub horizon_s: f32,
    /// Clearance kept from a moving obstacle beyond touching it, m.
    pub margin: f32,
    /// Headings of the candidate and recovery accelerations (evenly spaced).
    pub directions: usize,
}

impl Default for ShieldConfig {
    fn default() -> Self {
        Self { horizon_s: 1.5, margin: 0.03, directions: 16 }
    }
}

impl ShieldConfig {
    /// `Err((parameter, rule))` when a value is unusable.
    pub fn validate(&self) -> Result<(), (&'static str, &'static str)> {
        if !(self.horizon_s.is_finite() && self.horizon_s > 0.0 && self.horizon_s <= 10.0) {
            return Err(("shield_horizon", "must be in (0, 10] s"));
        }
        if !(self.margin.is_finite() && self.margin >= 0.0) {
            return Err(("shield_margin", "must be >= 0 m"));
        }
        if !(4..=64).contains(&self.directions) {
            return Err(("shield_directions", "must be in 4..=64"));
        }
        Ok(())
    }
}

/// One moving obstacle, in the frame the robot's velocity is given in, relative to the robot's centre.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MovingObstacle {
    /// Centre relative to the robot's centre, m.
    pub pos: [f32; 2],
    /// Velocity over ground, m/s.
    pub vel: [f32; 2],
    /// Radius, m.
    pub radius: f32,
}

/// The shield with its buffers: build once, call every tick.
#[derive(Debug, Clone)]
pub struct MotionShield {
    cfg: ShieldConfig,
    contract: ObservationContract,
    robot_radius: f32,
    steps: usize,
    /// Unit headings of the candidate and recovery accelerations.
    dirs: Vec<[f32; 2]>,
    candidates: Vec<[f32; 2]>,
    near: Vec<[f32; 2]>,
    moving: Vec<MovingObstacle>,
    /// Predicted centre of moving obstacle `j` after `k` periods at `j · steps + k − 1`.
    paths: Vec<[f32; 2]>,
}

/// Which way out a first action leaves.
#[derive(Debug, Clone, Copy)]
enum Recovery {
    Brake,
    /// Full acceleration along heading `.0` for `.1` periods (all of the horizon with `usize::MAX`), then braking.
    Heading(usize, usize),
}

/// How long a dodge accelerates before it brakes, periods (`usize::MAX`: to the end of the horizon).
const DODGE_PERIODS: [usize; 3] = [2, 5, usize::MAX];

impl MotionShield {
    /// A shield for `contract`'s dynamics around a disc of `robot_radius`.
    pub fn new(cfg: ShieldConfig, contract: &ObservationContract, robot_radius: f32) -> Self {
        let steps = ((cfg.horizon_s / contract.dt).round() as usize).max(1);
        let dirs = (0..cfg.directions)
            .map(|i| {
                let t = i as f32 * std::f32::consts::TAU / cfg.directions as f32;
                [t.cos(), t.sin()]
            })
            .collect();
        Self {
            cfg,
            contract: *contract,
            robot_radius,
            steps,
            dirs,
            candidates: Vec::with_capacity(2 * cfg.directions + 3),
            near: Vec::with_capacity(contract.n_beams),
            moving: Vec::with_capacity(8),
            paths: Vec::with_capacity(8 * steps),
        }
    }

    /// The parameters.
    pub fn config(&self) -> ShieldConfig {
        self.cfg
    }

    /// Shield acceleration `a` of a robot moving at `v`, given the static points it sees (relative to its
    /// centre; moving obstacles' own returns left out) and the moving obstacles. Returns the acceleration to
    /// apply and whether the shield changed it.
    pub fn shield(
        &mut self,
        v: [f32; 2],
        a: [f32; 2],
        static_points: &[[f32; 2]],
        moving: &[MovingObstacle],
    ) -> ([f32; 2], bool) {
        if !(v[0].is_finite() && v[1].is_finite() && a[0].is_finite() && a[1].is_finite()) {
            return (a, false);
        }
        // Only what the robot can reach within the horizon matters.
        let t = self.steps as f32 * self.contract.dt;
        let reach = self.contract.v_max * t + self.robot_radius;
        self.moving.clear();
        for m in moving {
            let closest = closest_approach(m.pos, m.vel, t);
            if closest - m.radius < reach + self.cfg.margin {
                self.moving.push(*m);
            }
        }
        if self.moving.is_empty() {
            return (a, false);
        }
        self.predict();
        self.near.clear();
        self.near.extend(static_points.iter().copied().filter(|p| p[0].hypot(p[1]) < reach + 0.05));
        let a_max = self.contract.a_max;
        let a = [a[0].clamp(-a_max, a_max), a[1].clamp(-a_max, a_max)];
        let own = self.best_way_out(v, a);
        if own >= 0.0 {
            return (a, false);
        }
        self.candidates.clear();
        self.candidates.push(self.contract.acceleration_to_reach(v, [0.0, 0.0]));
        self.candidates.push([0.0, 0.0]);
        for d in &self.dirs {
            self.candidates.push([d[0] * a_max, d[1] * a_max]);
            self.candidates.push([d[0] * a_max * 0.5, d[1] * a_max * 0.5]);
        }
        let (mut best_safe, mut best_any) = (None::<([f32; 2], f32)>, (a, own));
        for i in 0..self.candidates.len() {
            let c = self.candidates[i];
            let c = [c[0].clamp(-a_max, a_max), c[1].clamp(-a_max, a_max)];
            let q = self.best_way_out(v, c);
            let dist = (c[0] - a[0]).powi(2) + (c[1] - a[1]).powi(2);
            if q >= 0.0 && best_safe.is_none_or(|(_, d)| dist < d) {
                best_safe = Some((c, dist));
            }
            if q > best_any.1 {
                best_any = (c, q);
            }
        }
        (best_safe.map(|(c, _)| c).unwrap_or(best_any.0), true)
    }

    /// The largest safety score over the recoveries after holding `first` for one period: ≥ 0 is safe. The
    /// score is the smallest of (static clearance − ε) and (moving clearance − margin) along the rollout.
    fn best_way_out(&self, v: [f32; 2], first: [f32; 2]) -> f32 {
        let c = &self.contract;
        let v1 = c.integrate_velocity(v, first, c.v_max);
        let p1 = [v1[0] * c.dt, v1[1] * c.dt];
        let s1 = self.score_at(p1, 1);
        if s1 < 0.0 {
            return s1;
        }
        let mut best = f32::NEG_INFINITY;
        let recoveries = std::iter::once(Recovery::Brake)
            .chain(DODGE_PERIODS.iter().flat_map(|&m| (0..self.dirs.len()).map(move |i| Recovery::Heading(i, m))));
        for r in recoveries {
            let (mut p, mut vk, mut worst) = (p1, v1, s1);
            for k in 2..=self.steps {
                let acc = match r {
                    Recovery::Heading(i, m) if k - 1 <= m => [self.dirs[i][0] * c.a_max, self.dirs[i][1] * c.a_max],
                    _ => c.acceleration_to_reach(vk, [0.0, 0.0]),
                };
                vk = c.integrate_velocity(vk, acc, c.v_max);
                p = [p[0] + vk[0] * c.dt, p[1] + vk[1] * c.dt];
                worst = worst.min(self.score_at(p, k));
                if worst <= best {
                    break;
                }
            }
            if worst > best {
                best = worst;
                if best >= 0.0 {
                    return best;
                }
            }
        }
        best
    }

    /// Where each moving obstacle will be: on its straight line. (Reflecting the line where it meets a static
    /// return, or keeping both lines, measured no better in the simulator, whose discs bounce off the map's
    /// walls but pass through everything else.)
    fn predict(&mut self) {
        let dt = self.contract.dt;
        self.paths.clear();
        for m in &self.moving {
            for k in 1..=self.steps {
                let t = k as f32 * dt;
                self.paths.push([m.pos[0] + m.vel[0] * t, m.pos[1] + m.vel[1] * t]);
            }
        }
    }

    /// Safety score of the robot at `p` at step `k`: negative when it comes within `margin` of a predicted
    /// moving obstacle, and below −[`STATIC_PENALTY`] when it touches a static point, so that when no way out
    /// is safe the shield still prefers being near a moving obstacle (which may yet turn) over a certain
    /// collision with a wall.
    fn score_at(&self, p: [f32; 2], k: usize) -> f32 {
        let mut s = f32::INFINITY;
        for (j, m) in self.moving.iter().enumerate() {
            let o = self.paths[j * self.steps + k - 1];
            s = s.min((p[0] - o[0]).hypot(p[1] - o[1]) - self.robot_radius - m.radius - self.cfg.margin);
        }
        let mut q_min = f32::INFINITY;
        for q in &self.near {
            // A hair of slack below zero so a point exactly at the radius counts as touching.
            q_min = q_min.min((p[0] - q[0]).hypot(p[1] - q[1]) - self.robot_radius - 1e-3);
        }
        if q_min < 0.0 {
            q_min - STATIC_PENALTY
        } else {
            s.min(q_min)
        }
    }
}

/// What touching a static point costs in the safety score beyond its depth: more than any moving obstacle's
/// overlap can (robot and obstacle radii are well below a metre).
const STATIC_PENALTY: f32 = 10.0;

/// The smallest distance from the origin of a point starting at `p` and moving at `w` over `[0, t]`.
fn closest_approach(p: [f32; 2], w: [f32; 2], t: f32) -> f32 {
    let ww = w[0] * w[0] + w[1] * w[1];
    let s = if ww > 0.0 { (-(p[0] * w[0] + p[1] * w[1]) / ww).clamp(0.0, t) } else { 0.0 };
    (p[0] + w[0] * s).hypot(p[1] + w[1] * s)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shield() -> MotionShield {
        MotionShield::new(ShieldConfig::default(), &ObservationContract::default(), 0.05)
    }

    #[test]
    fn nothing_moving_leaves_the_action_alone() {
        let mut s = shield();
        let a = [0.7, -0.3];
        assert_eq!(s.shield([0.2, 0.0], a, &[[0.2, 0.0]], &[]), (a, false));
        // A disc far away and moving away from the robot is no concern either.
        let far = MovingObstacle { pos: [3.0, 0.0], vel: [0.5, 0.0], radius: 0.1 };
        assert_eq!(s.shield([0.2, 0.0], a, &[], &[far]), (a, false));
    }

    /// Replays the simulator's own motion: a disc coming straight at a robot standing still and pushing
    /// on must be dodged, and the dodged rollout must never touch the disc.
    #[test]
    fn a_disc_running_at_the_robot_is_dodged() {
        let c = ObservationContract::default();
        let mut s = shield();
        let mut disc = MovingObstacle { pos: [0.8, 0.0], vel: [-0.6, 0.0], radius: 0.1 };
        let (mut p, mut v) = ([0.0f32, 0.0], [0.0f32, 0.0]);
        let mut changed = 0;
        for _ in 0..30 {
            let rel = MovingObstacle { pos: [disc.pos[0] - p[0], disc.pos[1] - p[1]], ..disc };
            // The "policy" pushes toward the disc.
            let (a, cut) = s.shield(v, [1.0, 0.0], &[], &[rel]);
            changed += usize::from(cut);
            v = c.integrate_velocity(v, a, c.v_max);
            p = [p[0] + v[0] * c.dt, p[1] + v[1] * c.dt];
            disc.pos = [disc.pos[0] + disc.vel[0] * c.dt, disc.pos[1] + disc.vel[1] * c.dt];
            let gap = (p[0] - disc.pos[0]).hypot(p[1] - disc.pos[1]) - 0.05 - 0.1;
            assert!(gap > 0.0, "touched the disc: gap {gap}");
        }
        assert!(changed > 0, "the shield never acted");
    }

    #[test]
    fn a_safe_action_is_returned_bit_for_bit() {
        let mut s = shield();
        // A disc crossing well ahead; the policy moves away from it.
        let d = MovingObstacle { pos: [0.6, 0.3], vel: [0.0, -0.3], radius: 0.1 };
        let a = [-0.25, 0.125];
        assert_eq!(s.shield([0.0, 0.0], a, &[], &[d]), (a, false));
    }

    /// Pushed toward a disc that comes at it, with a wall right behind: the way out goes neither through
    /// the disc nor through the wall, in closed loop.
    #[test]
    fn the_way_out_does_not_go_through_a_wall() {
        let c = ObservationContract::default();
        let mut s = shield();
        let wall_x = -0.08f32;
        let (mut p, mut v) = ([0.0f32, 0.0], [0.0f32, 0.0]);
        let mut disc = [0.45f32, 0.0];
        for _ in 0..20 {
            // The wall's returns as the robot sees them, relative to it.
            let wall: Vec<[f32; 2]> = (-25..=25).map(|i| [wall_x - p[0], i as f32 * 0.02 - p[1]]).collect();
            let d = MovingObstacle { pos: [disc[0] - p[0], disc[1] - p[1]], vel: [-0.5, 0.0], radius: 0.1 };
            let (a, _) = s.shield(v, [1.0, 0.0], &wall, &[d]);
            v = c.integrate_velocity(v, a, c.v_max);
            p = [p[0] + v[0] * c.dt, p[1] + v[1] * c.dt];
            disc[0] -= 0.5 * c.dt;
            assert!(p[0] - wall_x > 0.05, "into the wall: {p:?}");
            assert!((p[0] - disc[0]).hypot(p[1] - disc[1]) > 0.15, "into the disc: {p:?} {disc:?}");
        }
    }

    #[test]
    fn validate_names_the_parameter() {
        let bad = ShieldConfig { directions: 2, ..ShieldConfig::default() };
        assert_eq!(bad.validate().unwrap_err().0, "shield_directions");
        assert!(ShieldConfig::default().validate().is_ok());
    }
}
