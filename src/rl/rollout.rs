//! Rollout collection on the simulator's `VecEnv`: `num_envs × rollout_len` steps of the stochastic policy,
//! stored time-major for GAE and the update, plus per-environment trajectory bookkeeping that survives across
//! rollouts and hands every finished episode to the experience modules.

use std::collections::VecDeque;
use std::sync::Arc;

use ndarray::{s, Array2, ArrayView2};
use rayon::prelude::*;

use super::experience::{ExperienceModule, TrainRng};
use super::gae::{gae, GaeInput};
use super::gaussian;
use super::normalizer::RunningNorm;
use super::ppo::Agent;
use super::trajectory::Trajectory;
use crate::nn::MlpWork;
use crate::sim::{Env, Outcome, Scenario, SimConfig, SimError};

/// One rollout's samples, time-major: row/index `t·num_envs + e`.
#[derive(Debug, Clone, Default)]
pub struct RolloutBuffer {
    /// Environments per step.
    pub num_envs: usize,
    /// Normalised observations (as the policy saw them), `n × obs_dim`.
    pub obs: Array2<f32>,
    /// Sampled actions before the contract's squash (`u`, unclipped), `n × 2`: their Gaussian log-prob is
    /// the policy's, and a saturated executed action keeps a finite one.
    pub actions: Array2<f32>,
    /// `log π_old(a|s)` of each action.
    pub logp: Vec<f32>,
    /// `V(s_t)`.
    pub values: Vec<f32>,
    /// Reward after each step.
    pub rewards: Vec<f32>,
    /// Terminal (success/collision) at this step.
    pub terminated: Vec<bool>,
    /// Horizon reached at this step.
    pub truncated: Vec<bool>,
    /// `V(s_T)` of the final observation where truncated.
    pub final_values: Vec<f32>,
    /// `V` of each env's observation after the last step.
    pub last_values: Vec<f32>,
    /// GAE advantages.
    pub adv: Vec<f32>,
    /// Value targets `adv + V`.
    pub returns: Vec<f32>,
}

impl RolloutBuffer {
    /// Storage for `len_t` steps of `num_envs` environments.
    pub fn new(num_envs: usize, len_t: usize, obs_dim: usize) -> Self {
        let n = num_envs * len_t;
        Self {
            num_envs,
            obs: Array2::zeros((n, obs_dim)),
            actions: Array2::zeros((n, 2)),
            logp: vec![0.0; n],
            values: vec![0.0; n],
            rewards: vec![0.0; n],
            terminated: vec![false; n],
            truncated: vec![false; n],
            final_values: vec![0.0; n],
            last_values: vec![0.0; num_envs],
            adv: vec![0.0; n],
            returns: vec![0.0; n],
        }
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.logp.len()
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.logp.is_empty()
    }

    /// Fill `adv` and `returns` with GAE(γ, λ).
    pub fn compute_gae(&mut self, gamma: f32, lambda: f32) {
        let inp = GaeInput {
            num_envs: self.num_envs,
            rewards: &self.rewards,
            values: &self.values,
            terminated: &self.terminated,
            truncated: &self.truncated,
            final_values: &self.final_values,
            last_values: &self.last_values,
        };
        gae(&inp, gamma, lambda, &mut self.adv, &mut self.returns);
    }
}

/// A finished episode as the statistics keep it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeSummary {
    /// How it ended.
    pub outcome: Outcome,
    /// Undiscounted return.
    pub episode_return: f32,
    /// Length in steps.
    pub steps: u32,
}

/// Rolling statistics over the most recently finished episodes.
#[derive(Debug, Clone, Default)]
pub struct EpisodeStats {
    /// Window size.
    pub window: usize,
    /// Most recent episodes, oldest first.
    pub recent: VecDeque<EpisodeSummary>,
    /// Episodes finished since the start of the run.
    pub total: u64,
}

impl EpisodeStats {
    /// Empty statistics with a window of `window` episodes.
    pub fn new(window: usize) -> Self {
        Self { window: window.max(1), recent: VecDeque::new(), total: 0 }
    }

    fn push(&mut self, e: EpisodeSummary) {
        if self.recent.len() == self.window {
            self.recent.pop_front();
        }
        self.recent.push_back(e);
        self.total += 1;
    }

    /// Mean undiscounted return over the window (NaN before any episode finished).
    pub fn mean_return(&self) -> f64 {
        if self.recent.is_empty() {
            return f64::NAN;
        }
        self.recent.iter().map(|e| e.episode_return as f64).sum::<f64>() / self.recent.len() as f64
    }

    /// Fraction of the window that ended in `outcome`.
    pub fn rate(&self, outcome: Outcome) -> f64 {
        if self.recent.is_empty() {
            return f64::NAN;
        }
        self.recent.iter().filter(|e| e.outcome == outcome).count() as f64 / self.recent.len() as f64
    }
}

/// Result of one environment step, gathered from the parallel loop.
#[derive(Debug, Clone, Copy, Default)]
struct Slot {
    reward: f32,
    terminated: bool,
    truncated: bool,
    velocity: [f32; 2],
    outcome: Option<Outcome>,
    episode_return: f32,
    steps: u32,
    failed: bool,
}

/// Persistent rollout state: the environments, each env's ongoing trajectory, and reusable buffers.
///
/// The collector steps `sim::Env`s itself (in parallel with rayon, auto-resetting like `sim::VecEnv`) rather
/// than through `VecEnv`, because a checkpoint must be able to put every environment back mid-episode: an
/// episode is fully determined by `(run seed, env index, episode index)` and the actions taken, so
/// [`Collector::restore`] regenerates the episode and replays the stored actions of the ongoing trajectory.
pub struct Collector {
    /// The environments.
    pub envs: Vec<Env>,
    /// Ongoing trajectory of each environment (raw observations), across rollout boundaries.
    pub trajs: Vec<Trajectory>,
    /// Rolling episode statistics.
    pub stats: EpisodeStats,
    /// The full-density world (curriculum level 1).
    base_cfg: SimConfig,
    /// Density level new episodes are generated at ([`SimConfig::at_density`]), and its config.
    level: f32,
    level_cfg: Arc<SimConfig>,
    /// Level each env's current episode was generated at (checkpointed, so a resumed episode is the same world).
    env_level: Vec<f32>,
    obs_dim: usize,
    obs: Vec<f32>,
    final_obs: Vec<f32>,
    slots: Vec<Slot>,
    trunc_idx: Vec<usize>,
    /// Raw observations the current step's actions were taken in (kept for the trajectories).
    step_raw: Vec<f32>,
    final_raw: Vec<f32>,
    final_norm: Vec<f32>,
    last_norm: Array2<f32>,
    actor_work: MlpWork,
    critic_work: MlpWork,
    final_work: MlpWork,
}

impl Collector {
    /// `num_envs` environments of `scenario`, env `i`'s episode `k` seeded from `(seed, i, k)`.
    pub fn new(
        cfg: &SimConfig,
        scenario: Scenario,
        num_envs: usize,
        seed: u64,
        stats_window: usize,
    ) -> Result<Self, SimError> {
        let envs =
            (0..num_envs).into_par_iter().map(|i| Env::new(cfg, scenario, seed, i)).collect::<Result<Vec<_>, _>>()?;
        let d = cfg.contract.obs_dim();
        let mut c = Self {
            trajs: (0..num_envs).map(|_| Trajectory::new(d)).collect(),
            stats: EpisodeStats::new(stats_window),
            base_cfg: cfg.clone(),
            level: 1.0,
            level_cfg: Arc::new(cfg.clone()),
            env_level: vec![1.0; num_envs],
            obs_dim: d,
            obs: vec![0.0; num_envs * d],
            final_obs: vec![0.0; num_envs * d],
            slots: vec![Slot::default(); num_envs],
            trunc_idx: Vec::with_capacity(num_envs),
            step_raw: Vec::new(),
            final_raw: Vec::new(),
            final_norm: Vec::new(),
            last_norm: Array2::zeros((num_envs, d)),
            actor_work: MlpWork::default(),
            critic_work: MlpWork::default(),
            final_work: MlpWork::default(),
            envs,
        };
        c.observe_all();
        Ok(c)
    }

    /// Number of environments.
    pub fn num_envs(&self) -> usize {
        self.envs.len()
    }

    /// Observation length.
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Current raw observation of every env, `num_envs × obs_dim`.
    pub fn observations(&self) -> &[f32] {
        &self.obs
    }

    fn observe_all(&mut self) {
        let d = self.obs_dim;
        self.envs.par_iter_mut().zip(self.obs.par_chunks_mut(d)).for_each(|(e, o)| e.observe(o));
    }

    /// Generate episodes that start from now on at curriculum density `level` (see [`SimConfig::at_density`]);
    /// ongoing episodes keep their worlds.
    pub fn set_level(&mut self, level: f32) {
        if level != self.level {
            self.level = level;
            self.level_cfg = Arc::new(self.base_cfg.at_density(level));
        }
    }

    /// The density level new episodes are generated at.
    pub fn level(&self) -> f32 {
        self.level
    }

    /// The level each env's current episode was generated at.
    pub fn env_levels(&self) -> &[f32] {
        &self.env_level
    }

    /// Put env `e` back at episode `episode`, generated at density `level`, after `actions` (`k × 2`, the
    /// ongoing trajectory's actions), rebuilding its trajectory. Bit-identical to the original run because
    /// episodes are deterministic.
    pub fn restore(&mut self, e: usize, episode: u64, level: f32, actions: &[f32]) -> Result<(), SimError> {
        let d = self.obs_dim;
        let env = &mut self.envs[e];
        env.set_config(Arc::new(self.base_cfg.at_density(level)))?;
        self.env_level[e] = level;
        env.reset_to(episode)?;
        let t = &mut self.trajs[e];
        t.clear();
        let mut o = vec![0.0f32; d];
        let contract = self.base_cfg.contract;
        for a in actions.chunks_exact(2) {
            env.observe(&mut o);
            let r = env.step(contract.squash([a[0], a[1]]));
            t.push(&o, a, r.reward, r.velocity);
        }
        env.observe(&mut self.obs[e * d..(e + 1) * d]);
        Ok(())
    }

    /// Step every env with `actions` (`num_envs × 2`), auto-resetting finished episodes.
    fn step_all(&mut self, actions: &[f32]) -> Result<(), SimError> {
        let d = self.obs_dim;
        let (level, level_cfg) = (self.level, &self.level_cfg);
        // The buffer keeps the policy's raw sample u; the robot executes the contract's squash of it.
        let contract = self.base_cfg.contract;
        self.envs
            .par_iter_mut()
            .zip(self.obs.par_chunks_mut(d))
            .zip(self.final_obs.par_chunks_mut(d))
            .zip(self.slots.par_iter_mut())
            .zip(self.env_level.par_iter_mut())
            .zip(actions.par_chunks(2))
            .with_min_len(8)
            .for_each(|(((((env, obs), fin), slot), env_level), a)| {
                let r = env.step(contract.squash([a[0], a[1]]));
                *slot = Slot {
                    reward: r.reward,
                    terminated: r.terminated,
                    truncated: r.truncated && !r.terminated,
                    velocity: r.velocity,
                    outcome: r.record.map(|x| x.outcome),
                    episode_return: r.record.map(|x| x.episode_return).unwrap_or(0.0),
                    steps: r.record.map(|x| x.steps).unwrap_or(0),
                    failed: false,
                };
                if r.terminated || r.truncated {
                    env.observe(fin);
                    if *env_level != level {
                        // Same contract by construction, so this cannot fail.
                        let _ = env.set_config(Arc::clone(level_cfg));
                        *env_level = level;
                    }
                    if env.reset_next().is_err() {
                        slot.failed = true;
                        return;
                    }
                }
                env.observe(obs);
            });
        for (i, s) in self.slots.iter().enumerate() {
            if s.failed {
                // Regenerate serially to surface the error itself.
                self.envs[i].reset_next()?;
            }
        }
        Ok(())
    }

    /// Collect one rollout into `buf` (whose shape fixes the length), updating the normaliser with every
    /// observation seen, and hand finished trajectories to `modules`. Computes GAE at the end.
    #[allow(clippy::too_many_arguments)]
    pub fn collect(
        &mut self,
        agent: &Agent,
        norm: &mut RunningNorm,
        rng: &mut TrainRng,
        buf: &mut RolloutBuffer,
        modules: &mut [Box<dyn ExperienceModule>],
        gamma: f32,
        lambda: f32,
        reward_scale: f32,
    ) -> Result<(), SimError> {
        let e_n = self.num_envs();
        let d = self.obs_dim;
        assert_eq!(buf.num_envs, e_n, "rollout buffer was sized for another env count");
        let t_n = buf.len() / e_n;
        let std = [agent.log_std[0].exp(), agent.log_std[1].exp()];
        // The raw observations the actions were taken in, kept for the trajectories.
        let mut raw = std::mem::take(&mut self.step_raw);
        for t in 0..t_n {
            let r0 = t * e_n;
            norm.update(&self.obs);
            {
                let mut rows = buf.obs.slice_mut(s![r0..r0 + e_n, ..]);
                norm.normalize(&self.obs, rows.as_slice_mut().expect("contiguous rows"));
            }
            let rows = buf.obs.slice(s![r0..r0 + e_n, ..]);
            let (aw, cw) = (&mut self.actor_work, &mut self.critic_work);
            let (mean, values) = rayon::join(|| agent.actor.forward(rows, aw), || agent.critic.forward(rows, cw));
            for e in 0..e_n {
                let i = r0 + e;
                let (z0, z1) = standard_normal_pair(rng);
                let m = [mean[[e, 0]], mean[[e, 1]]];
                let a = [m[0] + std[0] * z0, m[1] + std[1] * z1];
                buf.actions[[i, 0]] = a[0];
                buf.actions[[i, 1]] = a[1];
                buf.logp[i] = gaussian::log_prob(&m, &agent.log_std, &a) as f32;
                buf.values[i] = values[[e, 0]];
            }
            raw.clear();
            raw.extend_from_slice(&self.obs);
            let acts = buf.actions.slice(s![r0..r0 + e_n, ..]);
            self.step_all(acts.as_slice().expect("contiguous rows"))?;

            // Bootstrap values of episodes cut by the horizon, from the observation where they ended.
            self.trunc_idx.clear();
            self.trunc_idx.extend((0..e_n).filter(|&e| self.slots[e].truncated));
            if !self.trunc_idx.is_empty() {
                self.final_raw.clear();
                for &e in &self.trunc_idx {
                    self.final_raw.extend_from_slice(&self.final_obs[e * d..(e + 1) * d]);
                }
                self.final_norm.resize(self.final_raw.len(), 0.0);
                norm.normalize(&self.final_raw, &mut self.final_norm);
                let x = ArrayView2::from_shape((self.trunc_idx.len(), d), &self.final_norm).expect("shape");
                let fv = agent.critic.forward(x, &mut self.final_work);
                for (k, &e) in self.trunc_idx.iter().enumerate() {
                    buf.final_values[r0 + e] = fv[[k, 0]];
                }
            }
            for e in 0..e_n {
                let i = r0 + e;
                let sl = self.slots[e];
                buf.rewards[i] = sl.reward * reward_scale;
                buf.terminated[i] = sl.terminated;
                buf.truncated[i] = sl.truncated;
                if !sl.truncated {
                    buf.final_values[i] = 0.0;
                }
                let a = [buf.actions[[i, 0]], buf.actions[[i, 1]]];
                self.trajs[e].push(&raw[e * d..(e + 1) * d], &a, sl.reward, sl.velocity);
                if sl.terminated || sl.truncated {
                    let outcome = sl.outcome.unwrap_or(Outcome::Timeout);
                    self.stats.push(EpisodeSummary { outcome, episode_return: sl.episode_return, steps: sl.steps });
                    self.trajs[e].outcome = Some(outcome);
                    for m in modules.iter_mut() {
                        m.on_trajectory(&self.trajs[e]);
                    }
                    self.trajs[e].clear();
                }
            }
        }
        self.step_raw = raw;
        // Values of the observations the next rollout starts from (normalised without updating the stats; the
        // next rollout's first step counts them).
        norm.normalize(&self.obs, self.last_norm.as_slice_mut().expect("standard layout"));
        let lv = agent.critic.forward(self.last_norm.view(), &mut self.critic_work);
        buf.last_values.iter_mut().zip(lv.column(0)).for_each(|(d, &v)| *d = v);
        buf.compute_gae(gamma, lambda);
        Ok(())
    }
}

/// Two independent N(0, 1) samples per action; shared with the planner's stall escape.
pub use crate::planner::escape::standard_normal_pair;

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn box_muller_moments() {
        let mut rng = TrainRng::seed_from_u64(3);
        let n = 20000;
        let (mut s, mut s2, mut c) = (0.0f64, 0.0f64, 0.0f64);
        for _ in 0..n {
            let (a, b) = standard_normal_pair(&mut rng);
            s += a as f64 + b as f64;
            s2 += (a as f64).powi(2) + (b as f64).powi(2);
            c += a as f64 * b as f64;
        }
        let m = s / (2 * n) as f64;
        let v = s2 / (2 * n) as f64 - m * m;
        assert!(m.abs() < 0.02 && (v - 1.0).abs() < 0.03 && (c / n as f64).abs() < 0.02, "{m} {v} {c}");
    }

    #[test]
    fn episode_stats_window() {
        let mut st = EpisodeStats::new(2);
        for (o, r) in [(Outcome::Collision, 1.0), (Outcome::Success, 3.0), (Outcome::Success, 5.0)] {
            st.push(EpisodeSummary { outcome: o, episode_return: r, steps: 1 });
        }
        assert_eq!(st.total, 3);
        assert_eq!(st.rate(Outcome::Success), 1.0);
        assert_eq!(st.mean_return(), 4.0);
    }
}
