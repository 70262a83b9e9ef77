//! Baselines for the learned planner (issue #33): a sampling model-predictive controller in the way of Nav2's
//! MPPI controller, on exactly the policy's inputs, and the same optimiser with privileged information, the
//! *oracle*, whose success rate bounds what any local planner can reach in this world.
//!
//! Model Predictive Path Integral control (Williams et al., 2017; Nav2 `nav2_mppi_controller`): keep a nominal
//! acceleration sequence over a horizon, perturb it with Gaussian noise into `samples` candidate sequences,
//! roll each out through the contract's own holonomic double integrator (`integrate_velocity`: every axis
//! clipped to `a_max`, the speed to `v_max`), score each with the critics below, and move the nominal to the
//! exponentially weighted average, `U ← Σ_k w_k u_k` with `w_k ∝ exp(−(S_k − min S)/λ)`. The first
//! acceleration is executed; the rest, shifted by one step, warm-starts the next decision.
//!
//! Critics (each a term of `S_k`, in Nav2's spirit):
//! * **goal**: the distance still to go at every step of the rollout, so arriving sooner is cheaper; zero
//!   after the goal is reached. Under `direct` the straight distance to the episode's goal (what the policy
//!   is shown); under `plan` the distance along the global plan (remaining length plus cross-track error:
//!   Nav2's path-follow and path-align critics in one); the oracle uses the geodesic distance on the static
//!   map;
//! * **obstacle**: a collision (a surface closer than the contract's `agent_radius`, the simulator's test) costs
//!   `collision_cost` and ends the rollout; within `inflation` of it, a quadratic penalty (Nav2's
//!   `ObstaclesCritic` with its inflation);
//! * **smoothness**: the squared change of acceleration between steps.
//!
//! The MPPI sees what the policy sees: the 180-beam scan as obstacle points in the robot frame, held still over
//! the horizon — like Nav2's MPPI, moving discs are only points in the current scan. The oracle sees the exact
//! static geometry and the moving discs' future positions (the simulator's own `World::step_dynamic`, so the
//! prediction is exact, reflections included).
//!
//! Sizing for this world (Nav2's defaults are 2,000 samples × 56 steps at 0.05 s, for a 2.8 s horizon on a
//! larger robot): the policy acts at 10 Hz, so the model steps at the contract's `dt` = 0.1 s; 20 steps (2 s)
//! cover the 1 m LiDAR at v_max = 0.5 m/s; 256 samples keep a decision near a millisecond on one core.

use crate::sim::global_plan::{moves, Open};
use crate::sim::grid::OccupancyGrid;
use crate::sim::World;
use msg_bridge::contract::{ObservationContract, GOAL_OFFSET, LIDAR_OFFSET, VEL_OFFSET};
use msg_bridge::path::{local_goal, LocalGoalConfig};
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::Serialize;
use std::collections::BinaryHeap;

/// The optimiser's settings. Defaults are sized for the Table I world (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MppiConfig {
    /// Candidate sequences per decision (Nav2: `batch_size`).
    pub samples: usize,
    /// Steps of `dt` per rollout (Nav2: `time_steps`).
    pub horizon: usize,
    /// λ of the weights `exp(−(S − min S)/λ)` (Nav2: `temperature`), in cost units.
    pub temperature: f32,
    /// Standard deviation of the acceleration noise, as a fraction of `a_max` (Nav2: `ax_std`, `ay_std`).
    pub noise: f32,
    /// Weight of the goal critic, per metre to go per step.
    pub goal_weight: f32,
    /// Weight of the last step's distance to go (a terminal cost).
    pub terminal_weight: f32,
    /// Cost of a rollout that collides.
    pub collision_cost: f32,
    /// Clearance beyond the agent's edge (`agent_radius`) within which nearness is penalised, m.
    pub inflation: f32,
    /// Weight of the inflation penalty.
    pub obstacle_weight: f32,
    /// Weight of the squared acceleration change, per (m/s²)².
    pub smooth_weight: f32,
    /// The oracle only: moving discs farther than this from the agent's surface at decision time are ignored,
    /// m (`None`: all are known). With the LiDAR's range it knows only the discs the robot can see, whose
    /// motion a policy with a scan history can infer: a teacher whose decisions the student's input can
    /// determine (`rl::distill`).
    pub sensing_range: Option<f32>,
    /// The oracle only: moving discs count this much larger, m, so it passes them with room to spare. A
    /// teacher's margin (`rl::distill`): a student that estimates a disc's motion from two scans cannot copy
    /// the near misses that exact foresight allows.
    pub dynamic_margin: f32,
    /// The oracle only: how it predicts the moving discs it knows over its horizon. `exact` is the simulator's
    /// own motion (wall reflections included); the others bound what a robot could get from its sensor.
    pub prediction: DiscPrediction,
    /// The oracle only: standard deviation of an error added to each known disc's velocity per axis at each
    /// decision, m/s (drawn from the optimiser's generator): the oracle with a tracker's velocity error.
    pub velocity_noise: f32,
}

/// How the oracle extrapolates the moving discs it knows ([`MppiConfig::prediction`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, serde::Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum DiscPrediction {
    /// The simulator's motion, `World::step_dynamic`: exact foresight.
    #[default]
    Exact,
    /// Straight lines at the current velocity, no reflection: what a tracker that measured the velocity
    /// could predict.
    ConstantVelocity,
    /// Where they are now, held: a planner that sees the discs but not their motion.
    Static,
}

impl Default for MppiConfig {
    fn default() -> Self {
        Self {
            samples: 256,
            horizon: 20,
            temperature: 0.3,
            noise: 0.6,
            goal_weight: 1.0,
            terminal_weight: 5.0,
            collision_cost: 1000.0,
            inflation: 0.1,
            obstacle_weight: 5.0,
            smooth_weight: 0.01,
            sensing_range: None,
            dynamic_margin: 0.0,
            prediction: DiscPrediction::Exact,
            velocity_noise: 0.0,
        }
    }
}

impl MppiConfig {
    /// Reject settings that cannot mean what they say.
    pub fn validate(&self) -> Result<(), String> {
        if self.samples < 2 || self.horizon == 0 {
            return Err(format!("mppi needs samples >= 2 and horizon >= 1, got {} / {}", self.samples, self.horizon));
        }
        let pos = [
            ("temperature", self.temperature),
            ("noise", self.noise),
            ("inflation", self.inflation),
            ("collision_cost", self.collision_cost),
        ];
        for (name, v) in pos {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("mppi {name} must be > 0, got {v}"));
            }
        }
        for (name, v) in [
            ("goal_weight", self.goal_weight),
            ("terminal_weight", self.terminal_weight),
            ("obstacle_weight", self.obstacle_weight),
            ("smooth_weight", self.smooth_weight),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("mppi {name} must be >= 0, got {v}"));
            }
        }
        if !(self.dynamic_margin.is_finite() && self.dynamic_margin >= 0.0) {
            return Err(format!("mppi dynamic_margin must be >= 0 m, got {}", self.dynamic_margin));
        }
        if !(self.velocity_noise.is_finite() && self.velocity_noise >= 0.0) {
            return Err(format!("mppi velocity_noise must be >= 0 m/s, got {}", self.velocity_noise));
        }
        if let Some(r) = self.sensing_range {
            if !(r.is_finite() && r >= 0.0) {
                return Err(format!("mppi sensing_range must be >= 0 m, got {r}"));
            }
        }
        Ok(())
    }
}

/// What one rollout step is scored against.
trait Scene {
    /// Surface distance at rollout step `t` (1-based: after `t` steps) from point `p`, m.
    fn clearance(&self, t: usize, p: [f32; 2]) -> f32;
    /// Distance still to go from `p`, m.
    fn to_go(&self, p: [f32; 2]) -> f32;
}

/// The MPPI's view: the scan's hits in the robot frame, held still; the goal the policy is shown, or under
/// the plan protocol the plan itself.
struct ScanScene<'a> {
    points: Vec<[f32; 2]>,
    goal: [f32; 2],
    far: f32,
    /// The global plan in the robot frame, with the planner core's look-ahead settings.
    path: Option<(&'a [[f64; 2]], LocalGoalConfig)>,
    scratch: std::cell::RefCell<Vec<[f64; 2]>>,
}

impl Scene for ScanScene<'_> {
    fn clearance(&self, _t: usize, p: [f32; 2]) -> f32 {
        let mut d2 = self.far * self.far;
        for q in &self.points {
            let (dx, dy) = (q[0] - p[0], q[1] - p[1]);
            d2 = d2.min(dx * dx + dy * dy);
        }
        d2.sqrt()
    }

    fn to_go(&self, p: [f32; 2]) -> f32 {
        if let Some((path, cfg)) = &self.path {
            // Nav2 MPPI's path-follow critics in one: the distance still to go along the plan from `p`
            // (remaining length plus cross-track error, the potential the plan protocol's reward uses).
            let mut rel = self.scratch.borrow_mut();
            rel.clear();
            rel.extend(path.iter().map(|q| [q[0] - p[0] as f64, q[1] - p[1] as f64]));
            if let Ok(lg) = local_goal(&rel, cfg) {
                let end = lg.final_position;
                if end[0].hypot(end[1]) < cfg.xy_goal_tolerance {
                    return 0.0;
                }
                return (lg.remaining_length + lg.cross_track) as f32;
            }
        }
        (self.goal[0] - p[0]).hypot(self.goal[1] - p[1])
    }
}

/// The oracle's view, in world coordinates: the exact world with the moving discs where they will be.
struct OracleScene<'a> {
    world: &'a World,
    /// Moving-disc positions after `t` steps, `t = 1..=horizon`, flattened.
    future: &'a [[f32; 2]],
    radii: Vec<f32>,
    field: &'a CostToGo,
}

impl Scene for OracleScene<'_> {
    fn clearance(&self, t: usize, p: [f32; 2]) -> f32 {
        let mut d = self.world.static_surface_distance(p[0], p[1]);
        let n = self.radii.len();
        for (q, r) in self.future[(t - 1) * n..t * n].iter().zip(&self.radii) {
            d = d.min((q[0] - p[0]).hypot(q[1] - p[1]) - r);
        }
        d
    }

    fn to_go(&self, p: [f32; 2]) -> f32 {
        self.field.at(p)
    }
}

/// The cost to go to the goal on the static map: 8-connected Dijkstra from the exact goal over the occupancy
/// grid the world generator uses, each cell's length weighted by the global planner's inflation cost
/// (`sim::global_plan::inflation_penalty`), so the way leads through gaps a sampled trajectory can pass, not
/// those only the cell centres clear. Read continuously as the best of the nine nearest cell centres plus the
/// straight distance to it. The oracle's goal critic: no local minimum behind a trap.
pub struct CostToGo {
    grid: OccupancyGrid,
    dist: Vec<f32>,
    goal: [f32; 2],
}

impl CostToGo {
    /// The field for `world`'s goal with the simulator's own radius, grid and inflation: what the oracle uses.
    pub fn for_sim(world: &World, sim: &crate::sim::SimConfig) -> Self {
        Self::new(world, sim.agent_radius(), sim.grid_resolution, sim.plan_clearance)
    }

    /// The field for `world`'s goal, for an agent of `agent_radius`, on a grid of `resolution`, with the
    /// inflation cost of `clearance` (the simulator's `plan_clearance`).
    pub fn new(world: &World, agent_radius: f32, resolution: f32, clearance: f32) -> Self {
        let mut grid = OccupancyGrid::new(world.half_size, resolution);
        grid.rasterise(world, agent_radius);
        let penalty = crate::sim::global_plan::inflation_penalty(world, &grid, clearance.max(1e-3));
        let n = grid.side();
        let mut dist = vec![f32::INFINITY; n * n];
        let (gx, gy) = grid.cell_of(world.goal);
        let g = gy * n + gx;
        let c = grid.cell_centre(gx, gy);
        dist[g] = (c[0] - world.goal[0]).hypot(c[1] - world.goal[1]);
        let mut heap = BinaryHeap::new();
        heap.push(Open { f: dist[g], cell: g });
        let (straight, diagonal) = (resolution, std::f32::consts::SQRT_2 * resolution);
        let free = |c: usize| c == g || grid.is_free(c % n, c / n);
        while let Some(Open { f: d, cell }) = heap.pop() {
            if d > dist[cell] {
                continue;
            }
            for (next, diag) in moves(n, cell, free) {
                let len = if diag { diagonal } else { straight };
                let nd = d + len * 0.5 * (penalty[cell] + penalty[next]);
                if nd < dist[next] {
                    dist[next] = nd;
                    heap.push(Open { f: nd, cell: next });
                }
            }
        }
        Self { grid, dist, goal: world.goal }
    }

    /// Distance to go from `p`, m (the map's diagonal plus the straight distance where no free cell is near).
    pub fn at(&self, p: [f32; 2]) -> f32 {
        let straight = (self.goal[0] - p[0]).hypot(self.goal[1] - p[1]);
        let n = self.grid.side();
        let r = self.grid.resolution();
        let (cx, cy) = self.grid.cell_of(p);
        if self.dist[cy * n + cx] <= 1.5 * r {
            return straight; // in the goal's own neighbourhood the straight line is the way
        }
        let mut best = f32::INFINITY;
        for iy in cy.saturating_sub(1)..=(cy + 1).min(n - 1) {
            for ix in cx.saturating_sub(1)..=(cx + 1).min(n - 1) {
                let d = self.dist[iy * n + ix];
                if d.is_finite() {
                    let c = self.grid.cell_centre(ix, iy);
                    best = best.min(d + (c[0] - p[0]).hypot(c[1] - p[1]));
                }
            }
        }
        if best.is_finite() {
            best
        } else {
            straight + 2.0 * n as f32 * r
        }
    }
}

/// The optimiser with its warm start and noise stream. One per episode: a new one starts cold.
pub struct Mppi {
    cfg: MppiConfig,
    contract: ObservationContract,
    /// Distance to the goal under which it is reached (the simulator's `reward.r_safe`), m.
    goal_tolerance: f32,
    nominal: Vec<[f32; 2]>,
    rng: Xoshiro256PlusPlus,
    candidates: Vec<[f32; 2]>,
    costs: Vec<f32>,
    future: Vec<[f32; 2]>,
}

impl Mppi {
    /// An optimiser for the dynamics, limits and agent radius (a collision) of `contract`, the goal reached
    /// within `goal_tolerance` (the simulator's `reward.r_safe`), its
    /// noise seeded by `seed` (same seed, same decisions).
    pub fn new(cfg: MppiConfig, contract: ObservationContract, goal_tolerance: f32, seed: u64) -> Result<Self, String> {
        cfg.validate()?;
        Ok(Self {
            nominal: vec![[0.0; 2]; cfg.horizon],
            candidates: vec![[0.0; 2]; cfg.samples * cfg.horizon],
            costs: vec![0.0; cfg.samples],
            future: Vec::new(),
            rng: Xoshiro256PlusPlus::seed_from_u64(seed),
            cfg,
            contract,
            goal_tolerance,
        })
    }

    /// The acceleration for the policy's observation (`msg_bridge::contract` layout: the goal it is shown,
    /// its velocity and the newest scan, robot frame), and under the plan protocol the global `path` in the
    /// robot frame (then the goal critic measures the distance to go along it).
    pub fn decide_from_observation(&mut self, obs: &[f32], path: Option<&[[f64; 2]]>) -> [f32; 2] {
        let c = self.contract;
        let goal = [obs[GOAL_OFFSET], obs[GOAL_OFFSET + 1]];
        let vel = [obs[VEL_OFFSET], obs[VEL_OFFSET + 1]];
        let scan = &obs[LIDAR_OFFSET..LIDAR_OFFSET + c.n_beams];
        let points = scan
            .iter()
            .enumerate()
            .filter(|(_, &r)| r < c.lidar_range - 1e-4)
            .map(|(i, &r)| {
                let a = c.beam_angle(i);
                [r * a.cos(), r * a.sin()]
            })
            .collect();
        let cfg = LocalGoalConfig {
            lookahead_distance: c.lookahead_distance as f64,
            xy_goal_tolerance: self.goal_tolerance as f64,
        };
        let scene = ScanScene {
            points,
            goal,
            far: 2.0 * c.lidar_range,
            path: path.map(|p| (p, cfg)),
            scratch: Default::default(),
        };
        self.optimise(&scene, [0.0; 2], vel)
    }

    /// The oracle's acceleration at `pos`, `vel` in `world` (moving discs at their current positions), with the
    /// static map's cost-to-go `field`.
    pub fn decide_oracle(&mut self, world: &World, field: &CostToGo, pos: [f32; 2], vel: [f32; 2]) -> [f32; 2] {
        let mut ahead = world.clone();
        if let Some(range) = self.cfg.sensing_range {
            ahead.dynamic.retain(|d| (d.disc.x - pos[0]).hypot(d.disc.y - pos[1]) - d.disc.r <= range);
        }
        if self.cfg.velocity_noise > 0.0 {
            for d in &mut ahead.dynamic {
                let (z0, z1) = crate::rl::rollout::standard_normal_pair(&mut self.rng);
                d.vx += self.cfg.velocity_noise * z0;
                d.vy += self.cfg.velocity_noise * z1;
            }
        }
        self.future.clear();
        let dt = self.contract.dt;
        for _ in 0..self.cfg.horizon {
            match self.cfg.prediction {
                DiscPrediction::Exact => ahead.step_dynamic(dt),
                DiscPrediction::ConstantVelocity => {
                    for d in &mut ahead.dynamic {
                        d.disc.x += d.vx * dt;
                        d.disc.y += d.vy * dt;
                    }
                }
                DiscPrediction::Static => {}
            }
            self.future.extend(ahead.dynamic.iter().map(|d| [d.disc.x, d.disc.y]));
        }
        let future = std::mem::take(&mut self.future);
        let scene = OracleScene {
            world,
            future: &future,
            radii: ahead.dynamic.iter().map(|d| d.disc.r + self.cfg.dynamic_margin).collect(),
            field,
        };
        let a = self.optimise(&scene, pos, vel);
        self.future = future;
        a
    }

    /// The moving discs' positions the last oracle decision predicted, after `t = 1..=horizon` steps (with a
    /// `sensing_range`, `disc` counts only the discs it knew, in the world's order).
    pub fn predicted(&self, t: usize, disc: usize) -> Option<[f32; 2]> {
        let n = self.future.len() / self.cfg.horizon.max(1);
        (t >= 1 && t <= self.cfg.horizon && disc < n).then(|| self.future[(t - 1) * n + disc])
    }

    fn optimise(&mut self, scene: &dyn Scene, p0: [f32; 2], v0: [f32; 2]) -> [f32; 2] {
        let (k_n, h) = (self.cfg.samples, self.cfg.horizon);
        let a_max = self.contract.a_max;
        let sigma = self.cfg.noise * a_max;
        // Sample 0 is the nominal itself, sample 1 brakes as hard as the limits allow: both always compete.
        for k in 0..k_n {
            let mut v = v0;
            for t in 0..h {
                let u = match k {
                    0 => self.nominal[t],
                    1 => {
                        let a = self.contract.acceleration_to_reach(v, [0.0; 2]);
                        v = self.contract.integrate_velocity(v, a, self.contract.v_max);
                        a
                    }
                    _ => {
                        let (z0, z1) = crate::rl::rollout::standard_normal_pair(&mut self.rng);
                        [self.nominal[t][0] + sigma * z0, self.nominal[t][1] + sigma * z1]
                    }
                };
                self.candidates[k * h + t] = [u[0].clamp(-a_max, a_max), u[1].clamp(-a_max, a_max)];
            }
        }
        for k in 0..k_n {
            self.costs[k] = self.score(scene, &self.candidates[k * h..(k + 1) * h], p0, v0);
        }
        let best = self.costs.iter().copied().fold(f32::INFINITY, f32::min);
        let lambda = self.cfg.temperature;
        let mut total = 0.0f64;
        let mut next = vec![[0.0f64; 2]; h];
        for k in 0..k_n {
            let w = (-((self.costs[k] - best) / lambda) as f64).exp();
            total += w;
            for (n, u) in next.iter_mut().zip(&self.candidates[k * h..(k + 1) * h]) {
                n[0] += w * u[0] as f64;
                n[1] += w * u[1] as f64;
            }
        }
        for (dst, n) in self.nominal.iter_mut().zip(&next) {
            *dst = [(n[0] / total) as f32, (n[1] / total) as f32];
        }
        let a = self.nominal[0];
        // Warm start: shift by one step; the last step stays, repeated.
        self.nominal.copy_within(1.., 0);
        [a[0].clamp(-a_max, a_max), a[1].clamp(-a_max, a_max)]
    }

    /// `S_k` of one acceleration sequence from `p0`, `v0`.
    fn score(&self, scene: &dyn Scene, us: &[[f32; 2]], p0: [f32; 2], v0: [f32; 2]) -> f32 {
        let c = &self.contract;
        let cfg = &self.cfg;
        let (mut p, mut v) = (p0, v0);
        let mut s = 0.0;
        let mut prev = us[0];
        for (t, &u) in us.iter().enumerate() {
            v = c.integrate_velocity(v, u, c.v_max);
            p = [p[0] + v[0] * c.dt, p[1] + v[1] * c.dt];
            let d = scene.clearance(t + 1, p) - c.agent_radius;
            if d < 0.0 {
                return s + cfg.collision_cost * (1.0 + (us.len() - t) as f32 / us.len() as f32);
            }
            if d < cfg.inflation {
                let x = 1.0 - d / cfg.inflation;
                s += cfg.obstacle_weight * x * x;
            }
            let du = [u[0] - prev[0], u[1] - prev[1]];
            s += cfg.smooth_weight * (du[0] * du[0] + du[1] * du[1]);
            prev = u;
            let to_go = scene.to_go(p);
            if to_go < self.goal_tolerance {
                return s; // arrived: the rest of the horizon is free
            }
            s += cfg.goal_weight * to_go;
            if t + 1 == us.len() {
                s += cfg.terminal_weight * to_go;
            }
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::geometry::Disc;
    use crate::sim::world::DynamicDisc;
    use crate::sim::{Env, Scenario, SimConfig};
    use msg_bridge::contract::ObservationContract;

    fn empty_world(goal: [f32; 2]) -> World {
        World { half_size: 1.0, discs: vec![], rects: vec![], dynamic: vec![], start: [-0.7, 0.0], goal }
    }

    /// Every candidate of every decision respects a_max per axis, and every rollout v_max; so does the command.
    #[test]
    fn no_sample_exceeds_the_limits() {
        let c = ObservationContract::default();
        let mut m = Mppi::new(MppiConfig::default(), c, 0.05, 3).unwrap();
        let mut obs = vec![1.0; c.obs_dim()];
        obs[..4].copy_from_slice(&[0.9, -0.4, 0.45, 0.2]);
        for _ in 0..10 {
            let a = m.decide_from_observation(&obs, None);
            assert!(a.iter().all(|x| x.abs() <= c.a_max));
            assert!(m.candidates.iter().all(|u| u[0].abs() <= c.a_max && u[1].abs() <= c.a_max));
            for seq in m.candidates.chunks(m.cfg.horizon) {
                let mut v = [0.45, 0.2];
                for &u in seq {
                    v = c.integrate_velocity(v, u, c.v_max);
                    assert!(v[0].hypot(v[1]) <= c.v_max * (1.0 + 1e-6));
                }
            }
        }
    }

    #[test]
    fn the_same_seed_gives_the_same_decisions() {
        let sim = SimConfig::default();
        let run = |seed| {
            let mut env = Env::new(&sim, Scenario::Dynamic, 9, 0).unwrap();
            let mut m = Mppi::new(MppiConfig::default(), sim.contract, sim.reward.r_safe, seed).unwrap();
            let mut obs = vec![0.0; sim.contract.obs_dim()];
            (0..15)
                .map(|_| {
                    env.observe(&mut obs);
                    let a = m.decide_from_observation(&obs, None);
                    env.step(a);
                    a
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(run(7), run(7));
        assert_ne!(run(7), run(8));
    }

    /// A wall of disc straight between the robot and the goal: the MPPI, from the scan alone, goes round it
    /// (or waits) but never drives into it, on every start speed toward it.
    #[test]
    fn an_obstacle_straight_ahead_is_never_driven_into() {
        let sim = SimConfig::default();
        for v0 in [0.0, 0.25, 0.5] {
            let mut w = empty_world([0.8, 0.0]);
            w.discs = vec![Disc { x: 0.0, y: 0.0, r: 0.25 }];
            let mut env = Env::new(&sim, Scenario::StaticNoH, 1, 0).unwrap();
            env.set_world(w);
            env.set_agent_state([-0.6, 0.0], [v0, 0.0]);
            let mut m = Mppi::new(MppiConfig::default(), sim.contract, sim.reward.r_safe, 1).unwrap();
            let mut obs = vec![0.0; sim.contract.obs_dim()];
            let mut outcome = None;
            for _ in 0..300 {
                env.observe(&mut obs);
                let a = m.decide_from_observation(&obs, None);
                if let Some(r) = env.step(a).record {
                    outcome = Some(r.outcome);
                    break;
                }
            }
            assert_eq!(outcome, Some(crate::sim::Outcome::Success), "from {v0} m/s toward the disc");
        }
    }

    /// With a sensing range the oracle predicts only the discs within it of the agent's position, and those
    /// exactly as without one.
    #[test]
    fn a_sensing_range_hides_only_the_far_discs() {
        let sim = SimConfig::default();
        let mut w = empty_world([0.8, 0.5]);
        w.dynamic = vec![
            DynamicDisc { disc: Disc { x: 0.8, y: 0.8, r: 0.1 }, vx: 0.2, vy: -0.3 },
            DynamicDisc { disc: Disc { x: -0.3, y: 0.0, r: 0.1 }, vx: -0.1, vy: 0.4 },
        ];
        let field = CostToGo::for_sim(&w, &sim);
        let cfg = MppiConfig { sensing_range: Some(1.0), ..MppiConfig::default() };
        let mut near = Mppi::new(cfg, sim.contract, sim.reward.r_safe, 1).unwrap();
        let mut all = Mppi::new(MppiConfig::default(), sim.contract, sim.reward.r_safe, 1).unwrap();
        // The agent at the start (-0.7, 0): disc 1 is 0.3 m from it, disc 0 about 1.6 m.
        near.decide_oracle(&w, &field, w.start, [0.0; 2]);
        all.decide_oracle(&w, &field, w.start, [0.0; 2]);
        for t in 1..=cfg.horizon {
            assert_eq!(near.predicted(t, 0), all.predicted(t, 1), "the near disc after {t} steps");
            assert_eq!(near.predicted(t, 1), None, "the far disc is unknown");
        }
        let bad = MppiConfig { sensing_range: Some(f32::NAN), ..MppiConfig::default() };
        assert!(bad.validate().is_err());
    }

    /// `constant-velocity` runs the discs on straight lines through where a wall would reflect them, `static`
    /// holds them, and a velocity error moves the prediction off the exact one.
    #[test]
    fn the_oracles_weaker_predictions_are_what_they_say() {
        let sim = SimConfig::default();
        let mut w = empty_world([0.8, 0.5]);
        // Heading for the right wall: the exact prediction reflects it within the horizon.
        w.dynamic = vec![DynamicDisc { disc: Disc { x: 0.7, y: 0.2, r: 0.1 }, vx: 0.5, vy: -0.3 }];
        let field = CostToGo::for_sim(&w, &sim);
        let decide = |cfg: MppiConfig| {
            let mut m = Mppi::new(cfg, sim.contract, sim.reward.r_safe, 3).unwrap();
            m.decide_oracle(&w, &field, w.start, [0.0; 2]);
            (1..=cfg.horizon).map(|t| m.predicted(t, 0).unwrap()).collect::<Vec<_>>()
        };
        let base = MppiConfig::default();
        let exact = decide(base);
        let cv = decide(MppiConfig { prediction: DiscPrediction::ConstantVelocity, ..base });
        let held = decide(MppiConfig { prediction: DiscPrediction::Static, ..base });
        let noisy = decide(MppiConfig { velocity_noise: 0.2, ..base });
        let dt = sim.contract.dt;
        for (t, p) in cv.iter().enumerate() {
            let s = (t + 1) as f32 * dt;
            assert!((p[0] - (0.7 + 0.5 * s)).abs() < 1e-4 && (p[1] - (0.2 - 0.3 * s)).abs() < 1e-4, "step {t}: {p:?}");
        }
        assert!(exact.iter().all(|p| p[0] <= 0.9 + 1e-5), "the exact prediction stays inside the wall");
        assert!(cv.last().unwrap()[0] > 0.9, "the straight line goes through it");
        assert!(held.iter().all(|p| *p == [0.7, 0.2]));
        assert_ne!(noisy, exact);
        assert!(MppiConfig { velocity_noise: -0.1, ..base }.validate().is_err());
    }

    /// The oracle's prediction of the moving discs is the simulator's trajectory, exactly, over its horizon
    /// (wall reflections included).
    #[test]
    fn the_oracles_prediction_is_the_simulators_trajectory() {
        let sim = SimConfig::default();
        let mut w = empty_world([0.8, 0.5]);
        w.dynamic = vec![
            DynamicDisc { disc: Disc { x: 0.8, y: 0.1, r: 0.1 }, vx: 0.5, vy: -0.3 },
            DynamicDisc { disc: Disc { x: -0.2, y: -0.85, r: 0.1 }, vx: -0.45, vy: -0.5 },
        ];
        let field = CostToGo::for_sim(&w, &sim);
        let mut m = Mppi::new(MppiConfig::default(), sim.contract, sim.reward.r_safe, 1).unwrap();
        let mut env = Env::new(&sim, Scenario::DynamicNoH, 1, 0).unwrap();
        env.set_world(w.clone());
        m.decide_oracle(env.world(), &field, env.position(), env.velocity());
        for t in 1..=m.cfg.horizon {
            env.step([0.0, 0.0]);
            for (i, d) in env.world().dynamic.iter().enumerate() {
                assert_eq!(m.predicted(t, i), Some([d.disc.x, d.disc.y]), "disc {i} after {t} steps");
            }
        }
    }

    /// On an open map both controllers reach the goal.
    #[test]
    fn both_reach_a_goal_in_the_open() {
        let sim = SimConfig::default();
        for oracle in [false, true] {
            let w = empty_world([0.7, 0.6]);
            let field = CostToGo::for_sim(&w, &sim);
            let mut env = Env::new(&sim, Scenario::StaticNoH, 1, 0).unwrap();
            env.set_world(w);
            let mut m = Mppi::new(MppiConfig::default(), sim.contract, sim.reward.r_safe, 2).unwrap();
            let mut obs = vec![0.0; sim.contract.obs_dim()];
            let mut ended = None;
            for _ in 0..200 {
                env.observe(&mut obs);
                let a = if oracle {
                    m.decide_oracle(env.world(), &field, env.position(), env.velocity())
                } else {
                    m.decide_from_observation(&obs, None)
                };
                if let Some(r) = env.step(a).record {
                    ended = Some(r.outcome);
                    break;
                }
            }
            assert_eq!(ended, Some(crate::sim::Outcome::Success), "oracle = {oracle}");
        }
    }
}
