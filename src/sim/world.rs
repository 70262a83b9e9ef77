//! One episode's world: static discs, H-shaped traps, dynamic discs, start and goal — and its generation by
//! rejection sampling that never spawns in a collision and fails loudly instead of looping forever.

use super::config::{Scenario, SimConfig};
use super::geometry::{boundary_distance, Disc, Rect};
use super::grid::OccupancyGrid;
use rand::Rng;
use serde::{Deserialize, Serialize};

/// A moving disc with constant velocity that reflects off the map boundary.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DynamicDisc {
    /// Shape and current position.
    pub disc: Disc,
    /// Velocity x (m/s).
    pub vx: f32,
    /// Velocity y (m/s).
    pub vy: f32,
}

/// Why a world could not be generated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// The configuration is inconsistent.
    #[error("invalid simulator config: {0}")]
    Config(String),
    /// Rejection sampling gave up.
    #[error(
        "could not generate a {scenario} world after {attempts} attempts (start/goal clearance {clearance} m from the centre, \
         min start-goal distance {min_dist} m, agent radius {agent_radius} m): the map is too crowded for this \
         agent — lower static_count / static_radius, the clearances or contract.agent_radius"
    )]
    SpawnFailed {
        /// Scenario family.
        scenario: Scenario,
        /// Worlds tried.
        attempts: u32,
        /// The least static surface distance from a start or goal's centre ([`SimConfig::spawn_surface_distance`]).
        clearance: f32,
        /// Configured minimum start–goal distance.
        min_dist: f32,
        /// The agent's radius (its contract's).
        agent_radius: f32,
    },
}

/// The geometry of one episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct World {
    /// Half side of the square map.
    pub half_size: f32,
    /// Static discs.
    pub discs: Vec<Disc>,
    /// Bars of the H-shaped traps (three per trap).
    pub rects: Vec<Rect>,
    /// Dynamic discs (positions at the current time).
    pub dynamic: Vec<DynamicDisc>,
    /// Agent start position.
    pub start: [f32; 2],
    /// Goal position.
    pub goal: [f32; 2],
}

impl World {
    /// Signed distance from a point to the nearest static surface: discs, trap bars and the boundary walls.
    pub fn static_surface_distance(&self, px: f32, py: f32) -> f32 {
        let mut d = boundary_distance(self.half_size, px, py);
        for disc in &self.discs {
            d = d.min(disc.surface_distance(px, py));
        }
        for r in &self.rects {
            d = d.min(r.surface_distance(px, py));
        }
        d
    }

    /// Signed distance from a point to the nearest surface of anything, dynamic discs included (d^obs).
    pub fn surface_distance(&self, px: f32, py: f32) -> f32 {
        let mut d = self.static_surface_distance(px, py);
        for dd in &self.dynamic {
            d = d.min(dd.disc.surface_distance(px, py));
        }
        d
    }

    /// Advance the dynamic discs by `dt`, reflecting their velocity off the map boundary.
    pub fn step_dynamic(&mut self, dt: f32) {
        let h = self.half_size;
        for dd in &mut self.dynamic {
            let lim = h - dd.disc.r;
            dd.disc.x += dd.vx * dt;
            dd.disc.y += dd.vy * dt;
            if dd.disc.x > lim {
                dd.disc.x = 2.0 * lim - dd.disc.x;
                dd.vx = -dd.vx;
            } else if dd.disc.x < -lim {
                dd.disc.x = -2.0 * lim - dd.disc.x;
                dd.vx = -dd.vx;
            }
            if dd.disc.y > lim {
                dd.disc.y = 2.0 * lim - dd.disc.y;
                dd.vy = -dd.vy;
            } else if dd.disc.y < -lim {
                dd.disc.y = -2.0 * lim - dd.disc.y;
                dd.vy = -dd.vy;
            }
        }
    }

    /// Generate a world for `scenario` from `rng`, or explain why it cannot be done.
    pub fn generate(cfg: &SimConfig, scenario: Scenario, rng: &mut impl Rng) -> Result<World, SimError> {
        Self::generate_counted(cfg, scenario, rng).map(|(w, _)| w)
    }

    /// [`World::generate`], also returning how many candidate worlds were drawn (1 = first try).
    pub fn generate_counted(cfg: &SimConfig, scenario: Scenario, rng: &mut impl Rng) -> Result<(World, u32), SimError> {
        let h = cfg.map_half_size;
        let mut grid = OccupancyGrid::new(h, cfg.grid_resolution);
        // A near-goal episode (training only): the goal a short way from the start in a random direction.
        // Drawn once per episode, not per attempt, so rejected worlds do not skew the fraction; and only when
        // the fraction is set, so the paper's worlds are unchanged draw for draw.
        let near = cfg.near_goal_start_fraction > 0.0 && rng.random::<f32>() < cfg.near_goal_start_fraction;
        for attempt in 1..=cfg.max_world_attempts {
            let mut w = World {
                half_size: h,
                discs: Vec::new(),
                rects: Vec::new(),
                dynamic: Vec::new(),
                start: [0.0; 2],
                goal: [0.0; 2],
            };
            let n_static = rng.random_range(cfg.static_count.lo..=cfg.static_count.hi);
            for _ in 0..n_static {
                let r = uniform(rng, cfg.static_radius.lo, cfg.static_radius.hi);
                let lim = (h - r).max(0.0);
                w.discs.push(Disc { x: uniform(rng, -lim, lim), y: uniform(rng, -lim, lim), r });
            }
            if scenario.has_traps() {
                for _ in 0..cfg.trap_count {
                    push_h_trap(&mut w.rects, cfg, rng);
                }
            }
            let clearance = cfg.spawn_surface_distance();
            let free = |w: &World, p: [f32; 2]| w.static_surface_distance(p[0], p[1]) >= clearance;
            // Start first, then a goal far enough from it: drawing them separately wastes no start draws.
            let sample_free = |rng: &mut _, ok: &dyn Fn([f32; 2]) -> bool| {
                (0..cfg.max_spawn_samples).map(|_| [uniform(rng, -h, h), uniform(rng, -h, h)]).find(|&p| ok(p))
            };
            let placed = sample_free(rng, &|p| free(&w, p)).and_then(|s| {
                if near {
                    let ng = cfg.near_goal_start_distance;
                    (0..cfg.max_spawn_samples)
                        .map(|_| {
                            let (d, th) = (uniform(rng, ng.lo, ng.hi), uniform(rng, 0.0, std::f32::consts::TAU));
                            [s[0] + d * th.cos(), s[1] + d * th.sin()]
                        })
                        .find(|&g| g[0].abs() <= h && g[1].abs() <= h && free(&w, g))
                        .map(|g| (s, g))
                } else {
                    sample_free(rng, &|g| dist(s, g) >= cfg.min_start_goal_distance && free(&w, g)).map(|g| (s, g))
                }
            });
            let Some((start, goal)) = placed else { continue };
            w.start = start;
            w.goal = goal;
            if cfg.require_reachable {
                grid.rasterise(&w, cfg.agent_radius());
                if !grid.connected(start, goal) {
                    continue;
                }
            }
            if scenario.has_dynamic() && !place_dynamic(&mut w, cfg, rng) {
                continue;
            }
            return Ok((w, attempt));
        }
        Err(SimError::SpawnFailed {
            scenario,
            attempts: cfg.max_world_attempts,
            clearance: cfg.spawn_surface_distance(),
            min_dist: cfg.min_start_goal_distance,
            agent_radius: cfg.agent_radius(),
        })
    }
}

/// An "H" of two parallel bars of length L joined at their middles by a crossbar of length L, at a random
/// pose, fully inside the map. Its two U-shaped pockets catch greedy policies.
fn push_h_trap(rects: &mut Vec<Rect>, cfg: &SimConfig, rng: &mut impl Rng) {
    let h = cfg.map_half_size;
    let len = uniform(rng, cfg.trap_length.lo, cfg.trap_length.hi);
    let t = cfg.trap_thickness;
    let theta = uniform(rng, 0.0, std::f32::consts::PI);
    // The H's bounding box is (L + t) × L; keep its circumscribed circle inside the map.
    let extent = 0.5 * ((len + t).powi(2) + len.powi(2)).sqrt();
    let lim = (h - extent).max(0.0);
    let (cx, cy) = (uniform(rng, -lim, lim), uniform(rng, -lim, lim));
    let (c, s) = (theta.cos(), theta.sin());
    // In the H's frame: bars at x = ±L/2 running along y, crossbar along x at y = 0.
    let half = 0.5 * len;
    for bx in [-half, half] {
        rects.push(Rect::new(cx + bx * c, cy + bx * s, 0.5 * t, half, theta));
    }
    rects.push(Rect::new(cx, cy, half, 0.5 * t, theta));
}

fn place_dynamic(w: &mut World, cfg: &SimConfig, rng: &mut impl Rng) -> bool {
    let n = rng.random_range(cfg.dynamic_count.lo..=cfg.dynamic_count.hi);
    let r = cfg.dynamic_radius;
    let lim = (w.half_size - r).max(0.0);
    for _ in 0..n {
        let mut ok = false;
        for _ in 0..cfg.max_spawn_samples {
            let (x, y) = (uniform(rng, -lim, lim), uniform(rng, -lim, lim));
            let surface = dist([x, y], w.start) - r;
            if surface >= cfg.dynamic_spawn_clearance + cfg.agent_radius() {
                let s = cfg.dynamic_speed;
                let (vx, vy) = (uniform(rng, -s, s), uniform(rng, -s, s));
                w.dynamic.push(DynamicDisc { disc: Disc { x, y, r }, vx, vy });
                ok = true;
                break;
            }
        }
        if !ok {
            return false;
        }
    }
    true
}

#[inline]
fn uniform(rng: &mut impl Rng, lo: f32, hi: f32) -> f32 {
    if hi > lo {
        rng.random_range(lo..hi)
    } else {
        lo
    }
}

#[inline]
fn dist(a: [f32; 2], b: [f32; 2]) -> f32 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}
