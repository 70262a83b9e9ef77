//! Every simulator default in one typed, serde-(de)serialisable place, so an experiment TOML can change any
//! of them. Defaults follow the paper's Table I and Section III-A; where the paper is silent the choice is
//! documented here and in `docs/simulator.md` / `docs/reward.md`.

use msg_bridge::contract::{ObservationContract, DEFAULT_AGENT_RADIUS};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// A scenario family, selectable by name on the command line and in configs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
pub enum Scenario {
    /// Static discs + H-shaped traps.
    #[default]
    #[serde(rename = "static")]
    Static,
    /// Static discs + traps + dynamic discs.
    #[serde(rename = "dynamic")]
    Dynamic,
    /// Static discs, no traps (the paper's † rows).
    #[serde(rename = "static-noh")]
    StaticNoH,
    /// Static + dynamic discs, no traps (the paper's † rows).
    #[serde(rename = "dynamic-noh")]
    DynamicNoH,
}

impl Scenario {
    /// All scenario families, in the paper's order.
    pub const ALL: [Scenario; 4] = [Scenario::Static, Scenario::Dynamic, Scenario::StaticNoH, Scenario::DynamicNoH];

    /// Whether this family spawns H-shaped traps.
    pub fn has_traps(self) -> bool {
        matches!(self, Scenario::Static | Scenario::Dynamic)
    }

    /// Whether this family spawns dynamic discs.
    pub fn has_dynamic(self) -> bool {
        matches!(self, Scenario::Dynamic | Scenario::DynamicNoH)
    }

    /// The name used on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Scenario::Static => "static",
            Scenario::Dynamic => "dynamic",
            Scenario::StaticNoH => "static-noh",
            Scenario::DynamicNoH => "dynamic-noh",
        }
    }
}

impl fmt::Display for Scenario {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Scenario {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Scenario::ALL
            .into_iter()
            .find(|sc| sc.name() == s)
            .ok_or_else(|| format!("unknown scenario '{s}': expected one of static, dynamic, static-noh, dynamic-noh"))
    }
}

/// An inclusive range `[lo, hi]` sampled uniformly.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Range<T> {
    /// Lower bound.
    pub lo: T,
    /// Upper bound.
    pub hi: T,
}

impl<T> Range<T> {
    /// `[lo, hi]`.
    pub const fn new(lo: T, hi: T) -> Self {
        Self { lo, hi }
    }
}

/// The reward of Section III-A. `k1…k6, rho0, r_safe, n_r, delta_max` are the paper's; `r_step`, `r_succ`,
/// `r_coll` and the definitions of θ_dir and θ_v are ours (see `docs/reward.md`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RewardConfig {
    /// Goal-progress weight (per Δmax of progress).
    pub k1: f32,
    /// Heading-improvement weight (θ_dir).
    pub k2: f32,
    /// Heading-error weight (θ_v).
    pub k3: f32,
    /// Obstacle-proximity weight (r_o1).
    pub k4: f32,
    /// Obstacle-approach weight (r_o2).
    pub k5: f32,
    /// Speed reward weight.
    pub k6: f32,
    /// Distance below which the obstacle terms act (m).
    pub rho0: f32,
    /// Success radius around the goal (m), and the collision distance the obstacle terms are written for: the
    /// paper's, whose agent is a disc of this radius (a collision itself is at `contract.agent_radius`).
    pub r_safe: f32,
    /// Exponent of r_o1.
    pub n_r: f32,
    /// Normalising step length Δmax (m).
    pub delta_max: f32,
    /// Constant per-step reward (negative: a cost of time).
    pub r_step: f32,
    /// Terminal reward on success.
    pub r_succ: f32,
    /// Terminal reward on collision.
    pub r_coll: f32,
}

impl Default for RewardConfig {
    fn default() -> Self {
        Self {
            k1: 5.0,
            k2: 3.0,
            k3: 1.0,
            k4: 3.0,
            k5: 2.0,
            k6: 0.1,
            rho0: 0.3,
            r_safe: 0.05,
            n_r: 1.8,
            delta_max: 0.1,
            r_step: -0.05,
            r_succ: 200.0,
            r_coll: -400.0,
        }
    }
}

/// The longest episode [`SimConfig::validate`] accepts, in steps: 100× Table I's 1000. Evaluation runs
/// every episode to its end, so a horizon in the billions (a typo, or `u32::MAX`) would never finish on a
/// policy that stalls.
pub const MAX_HORIZON: u32 = 100_000;

/// The world of Table I.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimConfig {
    /// Half the side of the square map: the map is `[-h, h]²` (Table I: 1.0 → 2 m × 2 m).
    pub map_half_size: f32,
    /// Number of static discs (Table I: 5–15).
    pub static_count: Range<u32>,
    /// Radius of static discs (Table I: 0.15–0.3 m).
    pub static_radius: Range<f32>,
    /// Number of H-shaped traps in families with traps (Table I: 2).
    pub trap_count: u32,
    /// Length of each H bar and of its crossbar (Table I: 0.3–0.5 m).
    pub trap_length: Range<f32>,
    /// Thickness of the H bars (Table I: 0.08 m).
    pub trap_thickness: f32,
    /// Number of dynamic discs in dynamic families (Table I: 1–3).
    pub dynamic_count: Range<u32>,
    /// Radius of dynamic discs (paper silent; 0.1 m).
    pub dynamic_radius: f32,
    /// Each velocity axis of a dynamic disc is drawn from `U[-s, s]` (Table I: 0.5 m/s).
    pub dynamic_speed: f32,
    /// Episode horizon in steps (Table I: 1000; at most [`MAX_HORIZON`]).
    pub horizon: u32,
    /// Minimum straight-line start–goal distance (paper silent; 1.0 m).
    pub min_start_goal_distance: f32,
    /// Minimum free space around start and goal, surface distance from the centre of Table I's 5 cm agent
    /// (0.15 m); a wider agent (`contract.agent_radius`) adds its excess, so the space beyond its edge stays
    /// the same ([`SimConfig::spawn_surface_distance`]).
    pub spawn_clearance: f32,
    /// Minimum initial distance between the agent's edge and a dynamic disc's (0.3 m).
    pub dynamic_spawn_clearance: f32,
    /// Reject worlds in which the goal cannot be reached from the start around the static obstacles
    /// (grid flood fill at `grid_resolution`). The paper is silent; an unreachable goal would only teach timeouts.
    pub require_reachable: bool,
    /// Cell size of the occupancy grid used for reachability (and for the sim-robot's global planner).
    pub grid_resolution: f32,
    /// World generation gives up with an error after this many rejected worlds.
    pub max_world_attempts: u32,
    /// Start/goal samples tried per world before the world is rejected.
    pub max_spawn_samples: u32,
    /// Fraction of episodes (not in the paper; 0 = off, the paper's setting) whose goal is drawn only
    /// `near_goal_start_distance` from the start, the robot at rest there. A sampled policy almost never rests
    /// near the goal, so without these the mean action at rest beside the goal is never trained; the trainer
    /// uses them, evaluations never do.
    pub near_goal_start_fraction: f32,
    /// Start–goal distance of those episodes, in metres (0.1–0.4).
    pub near_goal_start_distance: Range<f32>,
    /// The global planner ([`super::global_plan`]) charges cells closer than this to a static surface more, as
    /// a Nav2 costmap's inflation layer does, m (0.25). Used by the plan goal protocol and the sim-robot.
    pub plan_clearance: f32,
    /// The global planner keeps the plan's cells this much further from every static surface than the agent
    /// radius when it can (Nav2's inscribed radius with a safety margin), m (0 = the cells the agent fits in,
    /// the reachability grid). A plan through a gap only the cell centres clear is one neither the policy nor
    /// a sampling controller can follow; when no path keeps the margin, the plan falls back to none.
    pub plan_margin: f32,
    /// Beam count, LiDAR range, v_max, a_max, dt and the agent's radius: the observation contract shared
    /// with the robot, which every part of the world (collisions, spawns, plans) takes them from.
    pub contract: ObservationContract,
    /// The reward.
    pub reward: RewardConfig,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            map_half_size: 1.0,
            static_count: Range::new(5, 15),
            static_radius: Range::new(0.15, 0.3),
            trap_count: 2,
            trap_length: Range::new(0.3, 0.5),
            trap_thickness: 0.08,
            dynamic_count: Range::new(1, 3),
            dynamic_radius: 0.1,
            dynamic_speed: 0.5,
            horizon: 1000,
            min_start_goal_distance: 1.0,
            spawn_clearance: 0.15,
            dynamic_spawn_clearance: 0.3,
            require_reachable: true,
            grid_resolution: 0.05,
            max_world_attempts: 1000,
            max_spawn_samples: 200,
            near_goal_start_fraction: 0.0,
            near_goal_start_distance: Range::new(0.1, 0.4),
            plan_clearance: 0.25,
            plan_margin: 0.0,
            contract: ObservationContract::default(),
            reward: RewardConfig::default(),
        }
    }
}

impl SimConfig {
    /// The agent's radius, m: its contract's ([`ObservationContract::agent_radius`]), the one source of truth.
    pub fn agent_radius(&self) -> f32 {
        self.contract.agent_radius
    }

    /// The least static surface distance from a start or goal's centre: [`spawn_clearance`](Self::spawn_clearance)
    /// plus the agent's radius beyond Table I's (0 for the paper's disc, so its worlds are unchanged).
    pub fn spawn_surface_distance(&self) -> f32 {
        self.spawn_clearance + (self.contract.agent_radius - DEFAULT_AGENT_RADIUS)
    }

    /// The reward's obstacle distance for a surface `surface` m from the agent's centre: the paper's reward
    /// is written for a disc that collides at `reward.r_safe`, so a wider agent's distance is shortened by the
    /// difference (0 for the paper's disc) and the obstacle terms reach their collision value at its edge.
    pub fn reward_obstacle_distance(&self, surface: f32) -> f32 {
        surface - (self.contract.agent_radius - self.reward.r_safe)
    }

    /// This world with its obstacle counts scaled by a curriculum `level` in `[0, 1]` (clamped): static discs,
    /// traps and dynamic discs each become `round(n · level)` (both ends of a range), so level 0 is an empty
    /// map and level 1 is `self`. Everything else (sizes, reward, contract) is unchanged. Used by the
    /// trainer's density curriculum (`curriculum_steps` in a training config); the paper trains on level 1
    /// throughout.
    pub fn at_density(&self, level: f32) -> SimConfig {
        let l = if level.is_nan() { 1.0 } else { level.clamp(0.0, 1.0) };
        let scale = |n: u32| (n as f32 * l).round() as u32;
        let mut c = self.clone();
        c.static_count = Range::new(scale(self.static_count.lo), scale(self.static_count.hi));
        c.trap_count = scale(self.trap_count);
        c.dynamic_count = Range::new(scale(self.dynamic_count.lo), scale(self.dynamic_count.hi));
        c
    }

    /// Check that the configuration describes a world that can exist; called by every constructor.
    pub fn validate(&self) -> Result<(), String> {
        let h = self.map_half_size;
        let pos = |name: &str, v: f32| {
            if v > 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err(format!("{name} must be > 0, got {v}"))
            }
        };
        self.contract.validate()?;
        if !(0.0..=1.0).contains(&self.near_goal_start_fraction) {
            return Err(format!("near_goal_start_fraction must be in [0, 1], got {}", self.near_goal_start_fraction));
        }
        let ng = self.near_goal_start_distance;
        if !(ng.lo > 0.0 && ng.lo <= ng.hi && ng.hi.is_finite()) {
            return Err(format!("near_goal_start_distance must be 0 < lo ≤ hi, got {}–{}", ng.lo, ng.hi));
        }
        pos("map_half_size", h)?;
        // A disc a quarter of the map's side across leaves no room to pass an obstacle (Table I's map generates
        // reliably up to about 0.2 m; launch_docs/README.md, "A policy for your robot's size").
        if self.contract.agent_radius >= 0.5 * h {
            return Err(format!(
                "contract.agent_radius {} m must be below half of map_half_size ({} m): the agent would fill the map",
                self.contract.agent_radius,
                0.5 * h
            ));
        }
        pos("trap_thickness", self.trap_thickness)?;
        pos("dynamic_radius", self.dynamic_radius)?;
        pos("grid_resolution", self.grid_resolution)?;
        if !(self.plan_clearance.is_finite() && self.plan_clearance >= 0.0) {
            return Err(format!("plan_clearance must be >= 0 m, got {}", self.plan_clearance));
        }
        if !(self.plan_margin.is_finite() && self.plan_margin >= 0.0) {
            return Err(format!("plan_margin must be >= 0 m, got {}", self.plan_margin));
        }
        pos("reward.delta_max", self.reward.delta_max)?;
        pos("reward.r_safe", self.reward.r_safe)?;
        pos("reward.n_r", self.reward.n_r)?;
        let finite_at_least_zero = |name: &str, v: f32| {
            if v >= 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err(format!("{name} must be ≥ 0 and finite, got {v}"))
            }
        };
        finite_at_least_zero("dynamic_speed", self.dynamic_speed)?;
        finite_at_least_zero("min_start_goal_distance", self.min_start_goal_distance)?;
        finite_at_least_zero("spawn_clearance", self.spawn_clearance)?;
        finite_at_least_zero("dynamic_spawn_clearance", self.dynamic_spawn_clearance)?;
        // A NaN or infinite constant makes every return NaN: training would run and learn nothing.
        let r = &self.reward;
        for (name, v) in [
            ("k1", r.k1),
            ("k2", r.k2),
            ("k3", r.k3),
            ("k4", r.k4),
            ("k5", r.k5),
            ("k6", r.k6),
            ("rho0", r.rho0),
            ("r_step", r.r_step),
            ("r_succ", r.r_succ),
            ("r_coll", r.r_coll),
        ] {
            if !v.is_finite() {
                return Err(format!("reward.{name} must be a finite number, got {v}"));
            }
        }
        if self.reward.rho0 <= self.reward.r_safe {
            return Err(format!(
                "reward.rho0 ({}) must exceed reward.r_safe ({})",
                self.reward.rho0, self.reward.r_safe
            ));
        }
        if self.static_count.lo > self.static_count.hi || self.dynamic_count.lo > self.dynamic_count.hi {
            return Err("count ranges need lo <= hi".into());
        }
        if self.static_radius.lo > self.static_radius.hi || self.trap_length.lo > self.trap_length.hi {
            return Err("radius/length ranges need lo <= hi".into());
        }
        let (r, l) = (&self.static_radius, &self.trap_length);
        if !(r.lo > 0.0 && l.lo > 0.0 && r.hi.is_finite() && l.hi.is_finite()) {
            return Err("static_radius and trap_length must be > 0 and finite".into());
        }
        // The least area the obstacles could take: a count no world can hold fails here at once, not after
        // `max_world_attempts` of rejection sampling (100,000 discs took 90 s to be refused).
        let pi = std::f32::consts::PI;
        let least = self.static_count.lo as f64 * (pi * r.lo * r.lo) as f64
            + self.dynamic_count.lo as f64 * (pi * self.dynamic_radius * self.dynamic_radius) as f64
            + self.trap_count as f64 * 3.0 * (l.lo * self.trap_thickness) as f64;
        let map_area = (2.0 * h as f64).powi(2);
        if least > map_area {
            return Err(format!(
                "the obstacles cannot fit: static_count.lo = {} discs of radius ≥ {} m, dynamic_count.lo = {} of radius \
                 {} m and {} traps cover at least {least:.1} m², more than the {map_area:.1} m² map; lower the counts or sizes",
                self.static_count.lo, r.lo, self.dynamic_count.lo, self.dynamic_radius, self.trap_count
            ));
        }
        if self.min_start_goal_distance >= 2.0 * std::f32::consts::SQRT_2 * h {
            return Err(format!(
                "min_start_goal_distance {} cannot fit in a {}-m map",
                self.min_start_goal_distance,
                2.0 * h
            ));
        }
        let side = super::grid::OccupancyGrid::side_for(h, self.grid_resolution);
        if side > super::grid::MAX_SIDE {
            return Err(format!(
                "grid_resolution {} gives a {side}-cell grid side for a {}-m map; the limit is {}: raise grid_resolution",
                self.grid_resolution,
                2.0 * h,
                super::grid::MAX_SIDE
            ));
        }
        if self.horizon == 0 || self.max_world_attempts == 0 || self.max_spawn_samples == 0 {
            return Err("horizon, max_world_attempts and max_spawn_samples must be > 0".into());
        }
        if self.horizon > MAX_HORIZON {
            return Err(format!(
                "horizon {} steps is over the limit of {MAX_HORIZON} ({} s at the contract's dt, 100× Table I's horizon): a policy that \
                 stalls would make every evaluation episode run that long",
                self.horizon,
                MAX_HORIZON as f32 * self.contract.dt
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn obstacle_counts_no_map_can_hold_are_refused_at_once() {
        let c = SimConfig { static_count: Range::new(100_000, 100_000), ..Default::default() };
        let e = c.validate().unwrap_err();
        assert!(e.contains("static_count.lo = 100000") && e.contains("4.0 m² map"), "{e}");
        // Every density the curriculum uses still fits.
        for level in [0.0, 0.25, 0.5, 1.0] {
            SimConfig::default().at_density(level).validate().unwrap();
        }
    }

    #[test]
    fn density_scales_obstacle_counts_only() {
        let full = SimConfig::default();
        assert_eq!(full.at_density(1.0), full);
        assert_eq!(full.at_density(7.0), full, "clamped");
        let empty = full.at_density(0.0);
        assert_eq!(
            (empty.static_count, empty.trap_count, empty.dynamic_count),
            (Range::new(0, 0), 0, Range::new(0, 0))
        );
        let half = full.at_density(0.5);
        // Table I's 5–15 discs, 2 traps, 1–3 dynamic discs, halved and rounded (half away from zero).
        assert_eq!((half.static_count, half.trap_count, half.dynamic_count), (Range::new(3, 8), 1, Range::new(1, 2)));
        assert_eq!((half.static_radius, half.reward, half.contract), (full.static_radius, full.reward, full.contract));
        assert!(empty.validate().is_ok() && half.validate().is_ok());
    }

    #[test]
    fn scenario_names_round_trip() {
        for s in Scenario::ALL {
            assert_eq!(s.name().parse::<Scenario>().unwrap(), s);
        }
        assert!("nope".parse::<Scenario>().is_err());
    }

    #[test]
    fn default_is_valid_and_paper_values() {
        let c = SimConfig::default();
        c.validate().unwrap();
        assert_eq!(c.horizon, 1000);
        assert_eq!(c.contract.n_beams, 180);
        assert_eq!(c.reward.k1, 5.0);
        assert_eq!(c.reward.n_r, 1.8);
    }

    #[test]
    fn values_that_would_make_nan_returns_or_a_frozen_agent_are_refused() {
        let d = SimConfig::default();
        let mut cases: Vec<(SimConfig, &str)> = Vec::new();
        let mut c = d.clone();
        c.contract.a_max = 0.0;
        cases.push((c, "contract.a_max"));
        let mut c = d.clone();
        c.reward.r_coll = f32::NAN;
        cases.push((c, "reward.r_coll"));
        let mut c = d.clone();
        c.reward.k1 = f32::INFINITY;
        cases.push((c, "reward.k1"));
        let mut c = d.clone();
        c.dynamic_speed = -0.1;
        cases.push((c, "dynamic_speed"));
        let mut c = d.clone();
        c.static_radius.hi = f32::INFINITY;
        cases.push((c, "static_radius"));
        // A horizon a stalled policy would never end (u32::MAX steps is 13 years simulated).
        let mut c = d.clone();
        c.horizon = u32::MAX;
        cases.push((c, "horizon 4294967295 steps is over the limit of 100000"));
        for (c, name) in cases {
            let e = c.validate().unwrap_err();
            assert!(e.contains(name), "{name}: {e}");
        }
    }
}
