//! One navigation environment: a holonomic double-integrator disc in a [`World`], the LiDAR, and the
//! reward. `sim::VecEnv` (feature `train`) runs many of these in parallel; evaluation and rendering use one
//! directly.

use super::config::{Scenario, SimConfig};
use super::lidar::Lidar;
use super::reward::{heading_error, reward_terms, RewardState, RewardTerms, Terminal};
use super::world::{SimError, World};
use super::Outcome;
use msg_bridge::contract::{FrameStack, GoalProtocol};
use msg_bridge::path::{local_goal, LocalGoal, LocalGoalConfig};
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// What an episode was, for evaluation (SPL, SCT) and logs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRecord {
    /// Environment index within its `VecEnv` (0 for a lone `Env`).
    pub env: usize,
    /// Episode index within that environment (with the run seed, it regenerates the episode exactly).
    pub episode: u64,
    /// How it ended.
    pub outcome: Outcome,
    /// Steps taken.
    pub steps: u32,
    /// Distance travelled P (m).
    pub path_length: f32,
    /// Straight start–goal distance L (m).
    pub start_goal_distance: f32,
    /// Episode time T_act = steps·dt (s).
    pub time_s: f32,
    /// Undiscounted return.
    pub episode_return: f32,
}

/// The result of one [`Env::step`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepResult {
    /// r_{t+1}.
    pub reward: f32,
    /// The reward broken into its terms.
    pub terms: RewardTerms,
    /// Success or collision (a true terminal state: no bootstrap).
    pub terminated: bool,
    /// The horizon ran out (not terminal: bootstrap from V(s_T)).
    pub truncated: bool,
    /// Agent velocity after the step.
    pub velocity: [f32; 2],
    /// Set when the episode ended on this step.
    pub record: Option<EpisodeRecord>,
}

/// The seed of episode `episode` of environment `env` in a run seeded `run_seed` (splitmix64 mixing, so
/// neighbouring indices give unrelated streams).
pub fn episode_seed(run_seed: u64, env: usize, episode: u64) -> u64 {
    fn splitmix(mut z: u64) -> u64 {
        z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    splitmix(splitmix(splitmix(run_seed) ^ env as u64) ^ episode)
}

/// A single environment.
#[derive(Debug, Clone)]
pub struct Env {
    cfg: Arc<SimConfig>,
    lidar: Arc<Lidar>,
    scenario: Scenario,
    run_seed: u64,
    index: usize,
    episode: u64,
    world: World,
    pos: [f32; 2],
    vel: [f32; 2],
    steps: u32,
    path_length: f32,
    episode_return: f32,
    state: RewardState,
    /// The observation's LiDAR block, newest frame first: the last scan taken, then those of the previous
    /// control periods (`contract.scan_history`). Cleared at each episode's start, so its first observation
    /// repeats the first scan into the older frames, as if the robot had stood there.
    frames: FrameStack,
    /// The step count at which the newest frame was scanned, if it still shows the agent's position.
    scanned_at: Option<u32>,
    /// Under the plan goal protocol: the episode's global plan in the world frame (planned at reset), and a
    /// buffer for it relative to the agent. Empty under `direct`.
    plan: Vec<[f64; 2]>,
    plan_rel: Vec<[f64; 2]>,
    /// The local goal at the agent's current position, once computed (the reward's measure after a step and
    /// the next observation both need it).
    plan_goal_cache: Option<LocalGoal>,
}

impl Env {
    /// Environment `index` of a run seeded `run_seed`, at its first episode.
    pub fn new(cfg: &SimConfig, scenario: Scenario, run_seed: u64, index: usize) -> Result<Self, SimError> {
        cfg.validate().map_err(SimError::Config)?;
        let lidar = Arc::new(Lidar::new(cfg.contract.n_beams, cfg.contract.lidar_range));
        Self::with_shared(Arc::new(cfg.clone()), lidar, scenario, run_seed, index)
    }

    pub(crate) fn with_shared(
        cfg: Arc<SimConfig>,
        lidar: Arc<Lidar>,
        scenario: Scenario,
        run_seed: u64,
        index: usize,
    ) -> Result<Self, SimError> {
        let frames = FrameStack::new(&cfg.contract);
        let world = World {
            half_size: cfg.map_half_size,
            discs: vec![],
            rects: vec![],
            dynamic: vec![],
            start: [0.0; 2],
            goal: [0.0; 2],
        };
        let state = RewardState { goal_distance: 0.0, obstacle_distance: 0.0, heading_error: 0.0, speed: 0.0 };
        let mut env = Self {
            cfg,
            lidar,
            scenario,
            run_seed,
            index,
            episode: 0,
            world,
            pos: [0.0; 2],
            vel: [0.0; 2],
            steps: 0,
            path_length: 0.0,
            episode_return: 0.0,
            state,
            frames,
            scanned_at: None,
            plan: Vec::new(),
            plan_rel: Vec::new(),
            plan_goal_cache: None,
        };
        env.reset_to(0)?;
        Ok(env)
    }

    /// Regenerate episode `episode` of this environment exactly.
    pub fn reset_to(&mut self, episode: u64) -> Result<(), SimError> {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(episode_seed(self.run_seed, self.index, episode));
        let world = World::generate(&self.cfg, self.scenario, &mut rng)?;
        self.episode = episode;
        self.set_world(world);
        Ok(())
    }

    /// Generate this environment's episodes from `cfg` from the next reset on (the current episode keeps its
    /// world). `cfg` must share the observation contract, which fixes the LiDAR and observation layout; the
    /// trainer's density curriculum swaps obstacle counts this way.
    pub fn set_config(&mut self, cfg: Arc<SimConfig>) -> Result<(), SimError> {
        if cfg.contract != self.cfg.contract {
            return Err(SimError::Config("set_config cannot change the observation contract".into()));
        }
        cfg.validate().map_err(SimError::Config)?;
        self.cfg = cfg;
        Ok(())
    }

    /// Move on to the next episode.
    pub fn reset_next(&mut self) -> Result<(), SimError> {
        self.reset_to(self.episode + 1)
    }

    /// The reward's view of the state. Under the plan protocol the goal distance is the distance still to go
    /// along the plan (remaining length plus cross-track error, a potential the progress term telescopes) and
    /// the heading error is measured against the carrot, so the reward pays for following what the policy is
    /// shown; success is always the episode's goal (see [`Env::step`]).
    fn measure(&mut self) -> RewardState {
        let (goal_distance, to_goal) = match self.plan_goal() {
            Some(lg) => ((lg.remaining_length + lg.cross_track) as f32, [lg.goal[0] as f32, lg.goal[1] as f32]),
            None => {
                let to_goal = self.direct_goal();
                ((to_goal[0] * to_goal[0] + to_goal[1] * to_goal[1]).sqrt(), to_goal)
            }
        };
        RewardState {
            goal_distance,
            obstacle_distance: self.cfg.reward_obstacle_distance(self.world.surface_distance(self.pos[0], self.pos[1])),
            heading_error: heading_error(self.vel, to_goal),
            speed: (self.vel[0] * self.vel[0] + self.vel[1] * self.vel[1]).sqrt(),
        }
    }

    /// The episode's goal relative to the agent.
    fn direct_goal(&self) -> [f32; 2] {
        [self.world.goal[0] - self.pos[0], self.world.goal[1] - self.pos[1]]
    }

    /// Under the plan protocol, the planner core's local goal on this episode's plan from where the agent
    /// stands: the same function ([`msg_bridge::path::local_goal`]) on the plan relative to the agent (the
    /// simulator's world and body axes coincide). `None` under `direct`.
    pub fn plan_goal(&mut self) -> Option<LocalGoal> {
        if self.plan.is_empty() {
            return None;
        }
        if let Some(lg) = self.plan_goal_cache {
            return Some(lg);
        }
        let p = [self.pos[0] as f64, self.pos[1] as f64];
        self.plan_rel.clear();
        self.plan_rel.extend(self.plan.iter().map(|q| [q[0] - p[0], q[1] - p[1]]));
        let cfg = LocalGoalConfig {
            lookahead_distance: self.cfg.contract.lookahead_distance as f64,
            xy_goal_tolerance: self.cfg.reward.r_safe as f64,
        };
        // The plan is finite and has a start distinct from its goal (min_start_goal_distance, spawn
        // clearances), so local_goal cannot fail; a degenerate one falls back to the direct goal.
        self.plan_goal_cache = local_goal(&self.plan_rel, &cfg).ok();
        self.plan_goal_cache
    }

    /// This episode's global plan in the world frame (empty under the direct goal protocol).
    pub fn plan(&self) -> &[[f64; 2]] {
        &self.plan
    }

    /// Write the current observation (layout: `msg_bridge::contract`) into `out`.
    pub fn observe(&mut self, out: &mut [f32]) {
        self.scan_now();
        let goal_rel = match self.plan_goal() {
            Some(lg) => [lg.goal[0] as f32, lg.goal[1] as f32],
            None => self.direct_goal(),
        };
        self.cfg.contract.write_observation(goal_rel, self.vel, self.frames.frames(), out);
    }

    /// Scan from the current position into the newest frame (all of them at an episode's start).
    fn scan_now(&mut self) {
        let (lidar, world, pos) = (&self.lidar, &self.world, self.pos);
        self.frames.set_newest(|f| lidar.scan(world, pos[0], pos[1], f));
        self.scanned_at = Some(self.steps);
    }

    /// Age the LiDAR frames by one control period before the agent moves: the scan from where it stands
    /// becomes the second-newest frame. Free when the observation holds one frame, and costs no extra scan
    /// when [`Env::observe`] ran since the last step (as in training and evaluation).
    fn age_frames(&mut self) {
        if !self.frames.stacks() {
            return;
        }
        if self.scanned_at != Some(self.steps) {
            self.scan_now();
        }
        self.frames.age();
        self.scanned_at = None;
    }

    /// Apply a 2-D acceleration for one `dt` (clipped to ±a_max per axis, speed clamped to v_max), move the
    /// dynamic obstacles, and score the step. Does not reset: call [`Env::reset_next`] when the step ended the
    /// episode.
    pub fn step(&mut self, action: [f32; 2]) -> StepResult {
        let a = [sanitize(action[0]), sanitize(action[1])];
        self.age_frames();
        let c = self.cfg.contract;
        self.vel = c.integrate_velocity(self.vel, a, c.v_max);
        let old = self.pos;
        self.pos = [old[0] + self.vel[0] * c.dt, old[1] + self.vel[1] * c.dt];
        self.plan_goal_cache = None;
        self.path_length += ((self.pos[0] - old[0]).powi(2) + (self.pos[1] - old[1]).powi(2)).sqrt();
        self.world.step_dynamic(c.dt);
        self.steps += 1;

        let now = self.measure();
        let r_safe = self.cfg.reward.r_safe;
        let g = self.direct_goal();
        // A collision: a surface closer to the centre than the agent's radius (the contract's).
        let terminal = if self.world.surface_distance(self.pos[0], self.pos[1]) < c.agent_radius {
            Terminal::Collision
        } else if (g[0] * g[0] + g[1] * g[1]).sqrt() < r_safe {
            Terminal::Success
        } else {
            Terminal::None
        };
        let terms = reward_terms(&self.cfg.reward, c.v_max, c.dt, &self.state, &now, terminal);
        let reward = terms.total();
        self.state = now;
        self.episode_return += reward;
        let terminated = terminal != Terminal::None;
        let truncated = !terminated && self.steps >= self.cfg.horizon;
        let record = (terminated || truncated).then(|| EpisodeRecord {
            env: self.index,
            episode: self.episode,
            outcome: match terminal {
                Terminal::Success => Outcome::Success,
                Terminal::Collision => Outcome::Collision,
                Terminal::None => Outcome::Timeout,
            },
            steps: self.steps,
            path_length: self.path_length,
            start_goal_distance: ((self.world.goal[0] - self.world.start[0]).powi(2)
                + (self.world.goal[1] - self.world.start[1]).powi(2))
            .sqrt(),
            time_s: self.steps as f32 * c.dt,
            episode_return: self.episode_return,
        });
        StepResult { reward, terms, terminated, truncated, velocity: self.vel, record }
    }

    /// The current world (obstacles at their current positions, start, goal).
    pub fn world(&self) -> &World {
        &self.world
    }

    /// Agent position.
    pub fn position(&self) -> [f32; 2] {
        self.pos
    }

    /// Agent velocity.
    pub fn velocity(&self) -> [f32; 2] {
        self.vel
    }

    /// Steps taken in this episode.
    pub fn steps(&self) -> u32 {
        self.steps
    }

    /// Index of the current episode.
    pub fn episode(&self) -> u64 {
        self.episode
    }

    /// The configuration.
    pub fn config(&self) -> &SimConfig {
        &self.cfg
    }

    /// The scenario family.
    pub fn scenario(&self) -> Scenario {
        self.scenario
    }

    /// The last LiDAR scan taken by [`Env::observe`].
    pub fn last_scan(&self) -> &[f32] {
        self.frames.newest()
    }

    /// Put the agent at an exact state (for scripted tests and the sim-robot).
    pub fn set_agent_state(&mut self, pos: [f32; 2], vel: [f32; 2]) {
        self.pos = pos;
        self.vel = vel;
        self.scanned_at = None;
        self.plan_goal_cache = None;
        self.state = self.measure();
    }

    /// Replace the world (for scripted tests); the agent is put at its start at rest.
    pub fn set_world(&mut self, world: World) {
        self.plan.clear();
        if self.cfg.contract.goal == GoalProtocol::Plan {
            let plan = super::global_plan::episode_plan(&world, &self.cfg);
            self.plan.extend(plan.iter().map(|q| [q[0] as f64, q[1] as f64]));
        }
        self.world = world;
        self.plan_goal_cache = None;
        self.pos = self.world.start;
        self.vel = [0.0; 2];
        self.steps = 0;
        self.path_length = 0.0;
        self.episode_return = 0.0;
        self.scanned_at = None;
        self.frames.clear();
        self.state = self.measure();
    }
}

/// A NaN/inf action component becomes 0 (no acceleration) rather than poisoning the state.
#[inline]
fn sanitize(a: f32) -> f32 {
    if a.is_finite() {
        a
    } else {
        0.0
    }
}
