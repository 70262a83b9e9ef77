//! `N` independent environments stepped in parallel (rayon) with automatic reset — the trainer's view of the
//! simulator. Observations live in one contiguous `N × obs_dim` buffer so the trainer can hand them to the
//! network without copying.

use super::config::{Scenario, SimConfig};
use super::env::{Env, EpisodeRecord};
use super::lidar::Lidar;
use super::world::SimError;
use rayon::prelude::*;
use std::sync::Arc;

#[derive(Debug, Clone, Copy, Default)]
struct Slot {
    reward: f32,
    terminated: bool,
    truncated: bool,
    velocity: [f32; 2],
    record: Option<EpisodeRecord>,
    error: Option<()>,
}

/// A vector of environments with auto-reset.
#[derive(Debug)]
pub struct VecEnv {
    envs: Vec<Env>,
    obs_dim: usize,
    obs: Vec<f32>,
    final_obs: Vec<f32>,
    slots: Vec<Slot>,
    rewards: Vec<f32>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    velocities: Vec<[f32; 2]>,
    finished: Vec<EpisodeRecord>,
    cfg: Arc<SimConfig>,
    scenario: Scenario,
}

impl VecEnv {
    /// `num_envs` environments of `scenario`; environment `i`'s episode `k` is seeded from `(seed, i, k)`.
    pub fn new(cfg: &SimConfig, scenario: Scenario, num_envs: usize, seed: u64) -> Result<Self, SimError> {
        cfg.validate().map_err(SimError::Config)?;
        if num_envs == 0 {
            return Err(SimError::Config("num_envs must be > 0".into()));
        }
        let shared = Arc::new(cfg.clone());
        let lidar = Arc::new(Lidar::new(cfg.contract.n_beams, cfg.contract.lidar_range));
        let envs = (0..num_envs)
            .into_par_iter()
            .map(|i| Env::with_shared(shared.clone(), lidar.clone(), scenario, seed, i))
            .collect::<Result<Vec<_>, _>>()?;
        let obs_dim = cfg.contract.obs_dim();
        let mut v = Self {
            envs,
            obs_dim,
            obs: vec![0.0; num_envs * obs_dim],
            final_obs: vec![0.0; num_envs * obs_dim],
            slots: vec![Slot::default(); num_envs],
            rewards: vec![0.0; num_envs],
            terminated: vec![false; num_envs],
            truncated: vec![false; num_envs],
            velocities: vec![[0.0; 2]; num_envs],
            finished: Vec::new(),
            cfg: shared,
            scenario,
        };
        v.envs.par_iter_mut().zip(v.obs.par_chunks_mut(obs_dim)).for_each(|(e, o)| e.observe(o));
        Ok(v)
    }

    /// Number of environments.
    pub fn num_envs(&self) -> usize {
        self.envs.len()
    }

    /// Observation length (184 for the paper's contract).
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// Current observation of every environment (after auto-reset), `num_envs × obs_dim`, row-major.
    pub fn observations(&self) -> &[f32] {
        &self.obs
    }

    /// Step every environment with its 2-D acceleration (`actions` is `num_envs × 2`). Environments whose
    /// episode ended are reset to their next episode; the ended episode's last observation is kept in
    /// [`VecEnv::final_observation`]. Fails only if a new world cannot be generated.
    pub fn step(&mut self, actions: &[f32]) -> Result<(), SimError> {
        assert_eq!(actions.len(), 2 * self.envs.len(), "actions must be num_envs × 2");
        let d = self.obs_dim;
        self.envs
            .par_iter_mut()
            .zip(self.obs.par_chunks_mut(d))
            .zip(self.final_obs.par_chunks_mut(d))
            .zip(self.slots.par_iter_mut())
            .zip(actions.par_chunks(2))
            .with_min_len(8)
            .for_each(|((((env, obs), fin), slot), a)| {
                let r = env.step([a[0], a[1]]);
                *slot = Slot {
                    reward: r.reward,
                    terminated: r.terminated,
                    truncated: r.truncated,
                    velocity: r.velocity,
                    record: r.record,
                    error: None,
                };
                if r.terminated || r.truncated {
                    env.observe(fin);
                    if env.reset_next().is_err() {
                        slot.error = Some(());
                        return;
                    }
                }
                env.observe(obs);
            });
        self.finished.clear();
        for (i, s) in self.slots.iter().enumerate() {
            if s.error.is_some() {
                // Regenerate serially to get the error value itself.
                self.envs[i].reset_next()?;
            }
            self.rewards[i] = s.reward;
            self.terminated[i] = s.terminated;
            self.truncated[i] = s.truncated;
            self.velocities[i] = s.velocity;
            if let Some(rec) = s.record {
                self.finished.push(rec);
            }
        }
        Ok(())
    }

    /// Reward of the last step, per environment.
    pub fn rewards(&self) -> &[f32] {
        &self.rewards
    }

    /// Whether the last step ended in success or collision, per environment.
    pub fn terminated(&self) -> &[bool] {
        &self.terminated
    }

    /// Whether the last step hit the horizon, per environment (not terminal: bootstrap from V(s_T)).
    pub fn truncated(&self) -> &[bool] {
        &self.truncated
    }

    /// The observation at which environment `env`'s episode ended on the last step (valid when
    /// `terminated[env] || truncated[env]`).
    pub fn final_observation(&self, env: usize) -> &[f32] {
        &self.final_obs[env * self.obs_dim..(env + 1) * self.obs_dim]
    }

    /// Agent velocity after the last step (before any reset), per environment.
    pub fn velocities(&self) -> &[[f32; 2]] {
        &self.velocities
    }

    /// Episodes that ended on the last step.
    pub fn finished(&self) -> &[EpisodeRecord] {
        &self.finished
    }

    /// The environments, for inspection (rendering, tests).
    pub fn envs(&self) -> &[Env] {
        &self.envs
    }

    /// The configuration every environment runs.
    pub fn config(&self) -> &SimConfig {
        &self.cfg
    }

    /// The scenario family.
    pub fn scenario(&self) -> Scenario {
        self.scenario
    }
}
