//! Evaluation: run a policy file deterministically (the Gaussian mean) on fixed-seed episodes and report the
//! paper's metrics; optionally draw the trajectories (the paper's Fig. 5).
//!
//! The policy is always loaded from its file and run through [`crate::model::PolicyModel::act`] — the same
//! inference the robot node uses — never through the trainer's in-memory networks.

pub mod controller_bench;
pub mod metrics;

use crate::model::{ModelError, PolicyModel};
use crate::mppi::{CostToGo, Mppi, MppiConfig};
use crate::planner::escape::{EscapeConfig, StallEscape};
use crate::planner::guard::{CollisionGuard, GuardConfig};
use crate::planner::shield::{MotionShield, MovingObstacle, ShieldConfig};
use crate::planner::tracker::{Tracker, TrackerConfig};
use crate::sim::render::{render_svg, SceneDrawing, Trace};
use crate::sim::{Env, EpisodeRecord, Outcome, Scenario, SimConfig, SimError, World};
use indicatif::{ProgressBar, ProgressStyle};
use msg_bridge::GoalProtocol;
use rayon::prelude::*;
use serde::Serialize;
use std::path::{Path, PathBuf};

pub use metrics::{
    compute, wilson_interval, CollisionBreakdown, CollisionKind, Metrics, TimeoutBreakdown, TimeoutKind,
};

/// Evaluation episodes use this environment index, far above any `VecEnv`'s, so `(seed, env, episode)`
/// never coincides with a training episode and evaluation worlds are never training worlds.
pub const EVAL_ENV_INDEX: usize = 1 << 40;

/// What to evaluate.
#[derive(Debug, Clone)]
pub struct EvalOptions {
    /// Scenario family.
    pub scenario: Scenario,
    /// Number of episodes (paper: 200).
    pub episodes: usize,
    /// Seed of the episode set.
    pub seed: u64,
    /// Simulator configuration (must match the model's observation contract).
    pub sim: SimConfig,
    /// Write trajectory drawings here.
    pub render_dir: Option<PathBuf>,
    /// How many successes and how many failures to draw.
    pub render_per_outcome: usize,
    /// Show a progress bar on stderr.
    pub progress: bool,
    /// Sample actions from the Gaussian policy instead of taking its mean: a diagnostic of how much the
    /// exploration noise the trainer saw is worth (`--stochastic`). Seeded per episode, so still reproducible.
    pub stochastic: bool,
    /// Run the mean policy with the planner's stall escape (`--stall-escape`, `planner::escape`): sampled
    /// actions only while the agent is stalled, as the node does with `stall_escape: true`. Seeded per episode.
    pub stall_escape: Option<EscapeConfig>,
    /// Show the policy the goal at most this far away, m, on the straight line to it (`--goal-lookahead`):
    /// what the node feeds it with `accept_goal_pose` (no global plan, `lookahead_distance` along the line
    /// from the robot). `None`: the true goal, as in training and the paper.
    pub goal_lookahead: Option<f32>,
    /// What drives: the model's policy (default), or a baseline in its place (`--controller`).
    pub controller: Controller,
    /// Put the planner's collision guard (`planner::guard`) after whatever drives (`--collision-guard`): the
    /// velocity the action would give is guarded against the current scan around a disc of the simulator's
    /// `agent_radius`, and a cut one is turned back into the acceleration that reaches it. That acceleration
    /// is still clipped to `a_max`, so a cut bigger than `a_max·dt` takes more than one step, as on a robot.
    pub collision_guard: Option<GuardConfig>,
    /// Put the planner's motion shield (`planner::shield`) between whatever drives and the guard
    /// (`--motion-shield`), fed with the moving obstacles from its `source`.
    pub motion_shield: Option<ShieldOptions>,
}

/// The motion shield as `eval` runs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShieldOptions {
    /// The shield's parameters.
    pub shield: ShieldConfig,
    /// The tracker's (with `ShieldSource::Tracked`).
    pub tracker: TrackerConfig,
    /// Where the moving obstacles come from.
    pub source: ShieldSource,
}

impl ShieldOptions {
    /// The planner core's shield and tracker, as the node runs them with `motion_shield: true`.
    pub fn planner(cfg: &crate::planner::PlannerConfig) -> Self {
        Self { shield: cfg.shield_config(), tracker: cfg.tracker_config(), source: ShieldSource::Tracked }
    }
}

/// The motion shield in the eval JSON.
#[derive(Debug, Clone, Serialize)]
pub struct ShieldReport {
    /// Its parameters.
    pub config: ShieldConfig,
    /// The tracker's tolerance of its circle fits, m (`tracked` only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tracker_fit_tolerance: Option<f32>,
    /// `tracked` or `truth`.
    pub source: &'static str,
    /// The fraction of all decisions whose action it changed.
    pub changed_fraction: f64,
}

/// Where `eval --motion-shield` takes the moving obstacles from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ShieldSource {
    /// The LiDAR tracker (`planner::tracker`) on the scans, as the robot runs it.
    Tracked,
    /// The simulator's moving discs within the LiDAR's range, exact (an upper bound for the tracker).
    Truth,
}

impl ShieldSource {
    /// The name on the command line and in the JSON.
    pub fn name(self) -> &'static str {
        match self {
            Self::Tracked => "tracked",
            Self::Truth => "truth",
        }
    }
}

/// What `dfps-nav eval` runs in the loop (`--controller`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Controller {
    /// The model's policy, as the robot runs it.
    #[default]
    Policy,
    /// A sampling MPC on the policy's own observation (`crate::mppi`, Nav2 MPPI's way).
    Mppi(MppiConfig),
    /// The same optimiser with privileged information: exact static geometry, the moving discs' future
    /// positions and the static map's geodesic distance to the goal. Its SR bounds what this world allows.
    Oracle(MppiConfig),
}

impl Controller {
    /// The name on the command line and in the JSON.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Policy => "policy",
            Self::Mppi(_) => "mppi",
            Self::Oracle(_) => "oracle",
        }
    }
}

impl Default for EvalOptions {
    fn default() -> Self {
        Self {
            scenario: Scenario::Static,
            episodes: 200,
            seed: 777,
            sim: SimConfig::default(),
            render_dir: None,
            render_per_outcome: 4,
            progress: false,
            stochastic: false,
            stall_escape: None,
            goal_lookahead: None,
            controller: Controller::Policy,
            collision_guard: None,
            motion_shield: None,
        }
    }
}

impl EvalOptions {
    /// Reject options whose metrics would be empty ratios (NaN) or whose look-ahead is not a distance.
    pub fn validate(&self) -> Result<(), EvalError> {
        if self.episodes == 0 {
            return Err(EvalError::Options("episodes must be at least 1 (the paper uses 200)".into()));
        }
        if let Some(d) = self.goal_lookahead {
            if !(d.is_finite() && d > 0.0) {
                return Err(EvalError::Options(format!("goal_lookahead must be a distance > 0 m, got {d}")));
            }
        }
        if let Some(Err((name, value, rule))) = self.collision_guard.map(|g| g.validate()) {
            return Err(EvalError::Options(format!("collision guard: {name} {rule}, got {value}")));
        }
        if let Some(m) = &self.motion_shield {
            if let Err((name, rule)) = m.shield.validate().and(m.tracker.validate()) {
                return Err(EvalError::Options(format!("motion shield: {name} {rule}")));
            }
        }
        Ok(())
    }
}

/// Why an evaluation could not run.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// The model file is unusable or does not fit the simulator.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The simulator could not generate an episode.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// A drawing could not be written.
    #[error("rendering failed: {0}")]
    Render(String),
    /// The options ask for nothing measurable (no episodes, a look-ahead that is not a distance).
    #[error("invalid evaluation options: {0}")]
    Options(String),
}

/// The result printed by `dfps-nav eval --json`.
#[derive(Debug, Clone, Serialize)]
pub struct EvalReport {
    /// The metrics (flattened: `sr, cr, timeout, spl, sct, sr_ci, cr_ci, episodes, …`).
    #[serde(flatten)]
    pub metrics: Metrics,
    /// Scenario family.
    pub scenario: String,
    /// Episode-set seed.
    pub seed: u64,
    /// `"mean"` (the deterministic policy, the paper's and the node's default), `"mean + stall escape"`
    /// (`--stall-escape`) or `"sampled"` (`--stochastic`).
    pub policy: &'static str,
    /// Whether the actor was averaged over the square's 8 symmetries (`PolicyModel::symmetric`).
    pub symmetric_actor: bool,
    /// How the executed action is bounded: `clip` or `tanh` (the model's `action_squash`).
    pub action_squash: &'static str,
    /// What drove: `policy` (the model), `mppi` or `oracle` (baselines in its place, `crate::mppi`).
    pub controller: &'static str,
    /// What the policy was shown as its goal: `direct` or `plan` (`msg_bridge::GoalProtocol`); SR, SPL and SCT
    /// are measured against the episode's goal either way.
    pub goal: &'static str,
    /// Under `plan`, the carrot's distance along the plan, m.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lookahead_distance: Option<f32>,
    /// The radius of the disc the agent is simulated as, m: the model's `agent_radius` (the contract's).
    pub agent_radius: f32,
    /// Set when the policy was fed goals other than those it was trained on
    /// ([`PolicyModel::goal_protocol_warning`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub goal_warning: Option<String>,
    /// How the timeouts ended: parked, confined (circling or dithering) or wandering.
    pub timeouts: TimeoutBreakdown,
    /// What the collisions were with: wall, static disc, trap bar, or a moving disc (driven into, or run down).
    pub collisions: CollisionBreakdown,
    /// The collision guard's parameters (`--collision-guard`), `null` without it.
    pub collision_guard: Option<GuardConfig>,
    /// With the guard: the fraction of all decisions whose action it cut; `null` without it.
    pub guard_limited_fraction: Option<f64>,
    /// The motion shield (`--motion-shield`): its parameters, source and the fraction of decisions it
    /// changed; absent without it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub motion_shield: Option<ShieldReport>,
    /// Per-episode records, in episode order.
    #[serde(skip)]
    pub records: Vec<EpisodeRecord>,
}

/// One evaluated episode with what is needed to draw it.
struct Rollout {
    record: EpisodeRecord,
    /// For a timeout: how it ended, and the final distance to the goal.
    timeout: Option<(TimeoutKind, f32)>,
    /// For a collision: what was hit.
    collision: Option<CollisionKind>,
    world: World,
    agent: Vec<[f32; 2]>,
    dynamic: Vec<Vec<[f32; 2]>>,
    /// Decisions whose action the collision guard cut.
    guard_limited: u64,
    /// Decisions whose action the motion shield changed.
    shield_changed: u64,
}

/// What `eval --motion-shield truth` gives the shield: the simulator's moving discs within the LiDAR's range
/// (relative to the agent at `p`), and the scan's returns that are not on one of them.
fn truth_obstacles(
    world: &World,
    p: [f32; 2],
    ranges: &[f32],
    contract: &msg_bridge::contract::ObservationContract,
    points: &mut Vec<[f32; 2]>,
    moving: &mut Vec<MovingObstacle>,
) {
    moving.clear();
    for d in &world.dynamic {
        let rel = [d.disc.x - p[0], d.disc.y - p[1]];
        if rel[0].hypot(rel[1]) - d.disc.r <= contract.lidar_range {
            moving.push(MovingObstacle { pos: rel, vel: [d.vx, d.vy], radius: d.disc.r });
        }
    }
    points.clear();
    for (i, &r) in ranges.iter().take(contract.n_beams).enumerate() {
        if !(r.is_finite() && r < contract.lidar_range) {
            continue;
        }
        let t = contract.beam_angle(i);
        let q = [r * t.cos(), r * t.sin()];
        let on_moving =
            world.dynamic.iter().any(|d| (q[0] + p[0] - d.disc.x).hypot(q[1] + p[1] - d.disc.y) < d.disc.r + 0.02);
        if !on_moving {
            points.push(q);
        }
    }
}

/// Run episode `i` of the set to its end with the deterministic policy (or a sampled one, `opts.stochastic`).
fn run_episode(model: &PolicyModel, opts: &EvalOptions, i: usize, keep_path: bool) -> Result<Rollout, EvalError> {
    use rand::SeedableRng;
    // One noise stream per episode, so the result does not depend on how rayon splits the episodes.
    let episode_seed = opts.seed ^ (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    let mut rng = opts.stochastic.then(|| crate::rl::experience::TrainRng::seed_from_u64(episode_seed));
    let mut escape = opts.stall_escape.map(|c| StallEscape::new(c, episode_seed));
    let dt = opts.sim.contract.dt as f64;
    let mut env = Env::new(&opts.sim, opts.scenario, opts.seed, EVAL_ENV_INDEX)?;
    env.reset_to(i as u64)?;
    let world = env.world().clone();
    let mut scratch = model.scratch();
    let mut obs = vec![0.0; opts.sim.contract.obs_dim()];
    let mut agent = vec![env.position()];
    let mut dynamic: Vec<Vec<[f32; 2]>> = world.dynamic.iter().map(|d| vec![[d.disc.x, d.disc.y]]).collect();
    let r_safe = opts.sim.reward.r_safe;
    let mut baseline = match opts.controller {
        Controller::Policy => None,
        Controller::Mppi(c) | Controller::Oracle(c) => {
            Some(Mppi::new(c, opts.sim.contract, r_safe, episode_seed).map_err(EvalError::Options)?)
        }
    };
    let field = matches!(opts.controller, Controller::Oracle(_)).then(|| CostToGo::for_sim(&world, &opts.sim));
    let contract = opts.sim.contract;
    let mut guard = opts.collision_guard.map(|g| CollisionGuard::new(g, &contract, opts.sim.agent_radius()));
    let mut guard_limited = 0u64;
    let mut shield = opts.motion_shield.map(|m| MotionShield::new(m.shield, &contract, opts.sim.agent_radius()));
    // The tracker feeds the shield with `tracked`; with `truth` the simulator's discs do.
    let mut tracker =
        opts.motion_shield.filter(|m| m.source == ShieldSource::Tracked).map(|m| Tracker::new(m.tracker, &contract));
    let mut shield_changed = 0u64;
    let mut points: Vec<[f32; 2]> = Vec::with_capacity(contract.n_beams);
    let mut moving: Vec<MovingObstacle> = Vec::new();
    loop {
        env.observe(&mut obs);
        if let Some(l) = opts.goal_lookahead {
            // The node's carrot on the straight line to the goal (`accept_goal_pose`).
            let g = &mut obs[msg_bridge::contract::GOAL_OFFSET..msg_bridge::contract::GOAL_OFFSET + 2];
            let c = msg_bridge::path::carrot_toward([g[0] as f64, g[1] as f64], l as f64);
            g.copy_from_slice(&[c[0] as f32, c[1] as f32]);
        }
        // What the planner does at each tick: the position before the action, at the tick's time.
        let p = env.position();
        let escape_noise = escape.as_mut().and_then(|e| e.noise(env.steps() as f64 * dt, [p[0] as f64, p[1] as f64]));
        let a = match (baseline.as_mut(), &field) {
            (Some(m), Some(f)) => m.decide_oracle(env.world(), f, p, env.velocity()),
            (Some(m), None) => {
                // Under the plan protocol the MPPI follows the plan itself, as Nav2's does with its path critics.
                let path: Vec<[f64; 2]> = env.plan().iter().map(|q| [q[0] - p[0] as f64, q[1] - p[1] as f64]).collect();
                m.decide_from_observation(&obs, (!path.is_empty()).then_some(path.as_slice()))
            }
            (None, _) => match (rng.as_mut(), escape_noise) {
                (Some(rng), _) => {
                    let (z0, z1) = crate::rl::rollout::standard_normal_pair(rng);
                    model.act_sampled(&obs, &mut scratch, [z0, z1])?
                }
                (None, Some(z)) => model.act_sampled(&obs, &mut scratch, z)?,
                (None, None) => model.act(&obs, &mut scratch)?,
            },
        };
        // The planner's order: the shield replaces an action that leaves no way out of a moving obstacle's
        // path, then the guard has the last word against what the scan shows.
        let a = match shield.as_mut() {
            Some(sh) => {
                let (statics, movers): (&[[f32; 2]], &[MovingObstacle]) = match tracker.as_mut() {
                    Some(tr) => {
                        tr.update(env.steps() as f64 * dt, (p[0] as f64, p[1] as f64, 0.0), env.last_scan(), None);
                        (tr.static_points(), tr.moving())
                    }
                    None => {
                        truth_obstacles(env.world(), p, env.last_scan(), &contract, &mut points, &mut moving);
                        (&points, &moving)
                    }
                };
                let (a, changed) = sh.shield(env.velocity(), a, statics, movers);
                shield_changed += u64::from(changed);
                a
            }
            None => a,
        };
        let a = match guard.as_mut() {
            Some(g) => {
                let (a, limited) = g.guard_acceleration(&contract, env.velocity(), a, env.last_scan());
                guard_limited += u64::from(limited);
                a
            }
            None => a,
        };
        let r = env.step(a);
        // The agent's path is always kept (≤ horizon points): it classifies a timeout.
        agent.push(env.position());
        if keep_path {
            for (trail, d) in dynamic.iter_mut().zip(&env.world().dynamic) {
                trail.push([d.disc.x, d.disc.y]);
            }
        }
        if let Some(mut record) = r.record {
            record.episode = i as u64;
            let timeout = (record.outcome == Outcome::Timeout).then(|| {
                let (p, g) = (env.position(), world.goal);
                (metrics::classify_timeout(&agent), (p[0] - g[0]).hypot(p[1] - g[1]))
            });
            let collision = (record.outcome == Outcome::Collision)
                .then(|| metrics::classify_collision(env.world(), env.position(), env.velocity()));
            return Ok(Rollout { record, timeout, collision, world, agent, dynamic, guard_limited, shield_changed });
        }
    }
}

/// Evaluate `model` on `opts.episodes` episodes.
pub fn evaluate(model: &PolicyModel, opts: &EvalOptions) -> Result<EvalReport, EvalError> {
    opts.validate()?;
    model.check_contract(&opts.sim.contract)?;
    let bar = if opts.progress { ProgressBar::new(opts.episodes as u64) } else { ProgressBar::hidden() };
    bar.set_style(
        ProgressStyle::with_template("eval {msg} [{bar:30}] {pos}/{len} episodes ({eta})")
            .expect("valid template")
            .progress_chars("=> "),
    );
    bar.set_message(opts.scenario.to_string());
    let keep = opts.render_dir.is_some();
    let rollouts: Vec<Rollout> = (0..opts.episodes)
        .into_par_iter()
        .map(|i| {
            let r = run_episode(model, opts, i, keep);
            bar.inc(1);
            r
        })
        .collect::<Result<_, _>>()?;
    bar.finish_and_clear();
    let records: Vec<EpisodeRecord> = rollouts.iter().map(|r| r.record).collect();
    // Every decision, for the layers' shares of them.
    let decisions: u64 = records.iter().map(|r| r.steps as u64).sum();
    let timeouts: Vec<(TimeoutKind, f32)> = rollouts.iter().filter_map(|r| r.timeout).collect();
    let collisions: Vec<CollisionKind> = rollouts.iter().filter_map(|r| r.collision).collect();
    if let Some(dir) = &opts.render_dir {
        render_rollouts(dir, opts, &rollouts)?;
    }
    Ok(EvalReport {
        metrics: compute(&records, opts.sim.contract.v_max),
        scenario: opts.scenario.to_string(),
        seed: opts.seed,
        policy: match (opts.stochastic, opts.stall_escape.is_some()) {
            (true, _) => "sampled",
            (false, true) => "mean + stall escape",
            (false, false) => "mean",
        },
        symmetric_actor: model.symmetric,
        action_squash: model.contract.action_squash.as_str(),
        controller: opts.controller.name(),
        goal: opts.sim.contract.goal.as_str(),
        lookahead_distance: (opts.sim.contract.goal == GoalProtocol::Plan)
            .then_some(opts.sim.contract.lookahead_distance),
        agent_radius: opts.sim.contract.agent_radius,
        // Only the model's own policy cares what goals it was trained on.
        goal_warning: (opts.controller == Controller::Policy)
            .then(|| model.goal_protocol_warning(opts.sim.contract.goal, opts.sim.contract.lookahead_distance))
            .flatten(),
        timeouts: metrics::timeout_breakdown(&timeouts, records.len()),
        collisions: metrics::collision_breakdown(&collisions, records.len()),
        collision_guard: opts.collision_guard,
        guard_limited_fraction: opts
            .collision_guard
            .map(|_| rollouts.iter().map(|r| r.guard_limited).sum::<u64>() as f64 / decisions.max(1) as f64),
        motion_shield: opts.motion_shield.map(|m| {
            let changed = rollouts.iter().map(|r| r.shield_changed).sum::<u64>() as f64 / decisions.max(1) as f64;
            ShieldReport {
                config: m.shield,
                tracker_fit_tolerance: (m.source == ShieldSource::Tracked).then_some(m.tracker.fit_tolerance),
                source: m.source.name(),
                changed_fraction: changed,
            }
        }),
        records,
    })
}

/// Load the model file at `path` and evaluate it.
pub fn evaluate_file(path: &Path, opts: &EvalOptions) -> Result<EvalReport, EvalError> {
    evaluate(&PolicyModel::load(path)?, opts)
}

fn render_rollouts(dir: &Path, opts: &EvalOptions, rollouts: &[Rollout]) -> Result<(), EvalError> {
    std::fs::create_dir_all(dir).map_err(|e| EvalError::Render(format!("{}: {e}", dir.display())))?;
    let pick = |ok: bool| {
        rollouts.iter().filter(move |r| (r.record.outcome == Outcome::Success) == ok).take(opts.render_per_outcome)
    };
    for r in pick(true).chain(pick(false)) {
        let mut traces: Vec<Trace> =
            r.dynamic.iter().map(|p| Trace { points: p.clone(), outcome: None, dashed: true }).collect();
        traces.push(Trace { points: r.agent.clone(), outcome: Some(r.record.outcome), dashed: false });
        let name = format!(
            "{}_ep{:03}_{}.svg",
            opts.scenario,
            r.record.episode,
            serde_json::to_value(r.record.outcome).ok().and_then(|v| v.as_str().map(String::from)).unwrap_or_default()
        );
        render_svg(&dir.join(name), &r.world, &SceneDrawing { rays: None, traces }).map_err(EvalError::Render)?;
    }
    Ok(())
}
