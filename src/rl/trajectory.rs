//! A finished episode as the experience modules see it.
//!
//! The rollout keeps one growing `Trajectory` per environment across rollout boundaries (episodes are up to
//! 1000 steps, longer than a rollout) and hands it over when the episode ends. The outcome decides where it
//! goes (paper Fig. 2b): success → PSIL, collision → FAL, timeout → PPO only.

use crate::sim::Outcome;

/// One finished trajectory `{(s_t, a_t, r_t, v_t)}_{t=0}^{T-1}`.
#[derive(Debug, Clone, Default)]
pub struct Trajectory {
    /// Observation length (row width of `obs`).
    pub obs_dim: usize,
    /// `T × obs_dim` raw (un-normalised) observations, row-major.
    pub obs: Vec<f32>,
    /// `T × 2` sampled actions (unclipped, as their log-prob was computed).
    pub actions: Vec<f32>,
    /// `T` rewards `r_t` received after `a_t`.
    pub rewards: Vec<f32>,
    /// `T` agent velocities `v_t` after each step (PSIL's smoothness term, Eq. 7).
    pub velocities: Vec<[f32; 2]>,
    /// How the episode ended; `None` while it is still running.
    pub outcome: Option<Outcome>,
}

impl Trajectory {
    /// An empty trajectory for observations of length `obs_dim`.
    pub fn new(obs_dim: usize) -> Self {
        Self { obs_dim, ..Default::default() }
    }

    /// Number of steps T.
    pub fn len(&self) -> usize {
        self.rewards.len()
    }

    /// True when no step has been recorded.
    pub fn is_empty(&self) -> bool {
        self.rewards.is_empty()
    }

    /// Append one step.
    pub fn push(&mut self, obs: &[f32], action: &[f32], reward: f32, velocity: [f32; 2]) {
        debug_assert_eq!(obs.len(), self.obs_dim);
        self.obs.extend_from_slice(obs);
        self.actions.extend_from_slice(action);
        self.rewards.push(reward);
        self.velocities.push(velocity);
    }

    /// Observation of step `t`.
    pub fn obs_at(&self, t: usize) -> &[f32] {
        &self.obs[t * self.obs_dim..(t + 1) * self.obs_dim]
    }

    /// Action of step `t`.
    pub fn action_at(&self, t: usize) -> &[f32] {
        &self.actions[t * 2..t * 2 + 2]
    }

    /// Forget all steps, keeping the allocations (for reuse after hand-over).
    pub fn clear(&mut self) {
        self.obs.clear();
        self.actions.clear();
        self.rewards.clear();
        self.velocities.clear();
        self.outcome = None;
    }
}
