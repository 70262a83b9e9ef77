//! The SIL baseline (Oh et al. 2018, "Self-Imitation Learning"), in its PPO variant, for `configs/ppo_sil.toml`.
//!
//! Every finished episode's `(s, a, R)` is stored, `R_t = Σ_k γ^k r_{t+k}` the discounted Monte-Carlo return.
//! Samples are replayed with priority `(R − V(s))₊^α` and the loss
//! `L_sil = E[ −log π(a|s)·(R − V)₊ + ½·β_sil·((R − V)₊)² ]`, i.e. imitate only actions whose return beat the
//! critic's estimate, and pull the critic up toward such returns. `(R − V)₊` is a constant in the policy term
//! (no gradient flows through the advantage into the policy). The PPO variant adds it to the PPO loss with
//! weight 0.1 ([`SilConfig::lambda`]).
//!
//! Choices that differ from, or are not fixed by, the paper, all configurable:
//! - `−log π` is clamped at `max_nlogp` (5, the reference implementation's default): a sample whose action is
//!   that unlikely contributes a constant, and no gradient, so a stale buffer cannot blow up the update.
//! - The reference code clips `(R − V)₊` at 1 for Atari's clipped rewards; our rewards are unclipped, so
//!   `adv_clip` defaults to none.
//! - Timed-out episodes are stored with the return of the rewards actually seen (no bootstrap, the critic is
//!   not available here); that underestimates `R`, which only makes SIL more conservative, since it learns
//!   only from `R > V`.
//! - New samples enter with the largest priority seen so far (PER's convention), so each is replayed before
//!   its advantage is known; call [`SilBuffer::update_priorities`] with the loss's advantages after each step.
//! - The loss is averaged over the whole batch, including rows with `R ≤ V` (which contribute zero).

use msg_bridge::contract::ObservationContract;
use ndarray::{Array1, ArrayView1, ArrayView2};
use rand::Rng;
use serde::{Deserialize, Serialize};

use super::buffer::{CompactStore, ReplayBatch, ReplayError, ScalarKind};
use super::config::TrainConfig;
use super::experience::{ExperienceBatch, ExperienceModule, ModuleLoss, TrainRng};
use super::experience_state::{StateReader, StateWriter};
use super::gaussian::HeadGrad;
use super::psil::{check_loss_shapes, check_trajectory, importance_weights, log_prob_loss};
use super::sum_tree::SumTree;
use super::trajectory::Trajectory;

/// Smallest priority a replayed sample keeps, so `R ≤ V` samples can still be revisited once V changes.
const MIN_PRIORITY: f64 = 1e-6;

/// SIL hyperparameters (defaults: Oh et al.'s PPO+SIL and reference-code values; capacity and batch match
/// PSIL's so the baselines compare at equal replay budget).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SilConfig {
    /// Buffer capacity in samples.
    pub capacity: usize,
    /// Samples drawn per PPO iteration.
    pub batch_size: usize,
    /// Loss weight in the PPO variant (Oh et al.: 0.1).
    pub lambda: f64,
    /// β_sil, the weight of the value term (Oh et al.: 0.01).
    pub value_weight: f64,
    /// Discount for the stored returns.
    pub gamma: f64,
    /// Priority exponent α (0.6).
    pub alpha: f64,
    /// IS-correction exponent β, fixed as in Oh et al. (0.1).
    pub beta: f64,
    /// Clamp for `−log π` in the policy term (5).
    pub max_nlogp: f64,
    /// Optional upper clip of `(R − V)₊` (reference code: 1 with clipped rewards; default none).
    pub adv_clip: Option<f64>,
}

impl Default for SilConfig {
    fn default() -> Self {
        Self {
            capacity: 20_000_000,
            batch_size: 60_000,
            lambda: 0.1,
            value_weight: 0.01,
            gamma: 0.99,
            alpha: 0.6,
            beta: 0.1,
            max_nlogp: 5.0,
            adv_clip: None,
        }
    }
}

impl SilConfig {
    /// The SIL settings of a training config (`sil_buffer_size`, `sil_batch_size`, `sil_coef`,
    /// `sil_value_coef`, `gamma`); the rest keep Oh et al.'s defaults.
    pub fn from_train(cfg: &TrainConfig) -> Self {
        Self {
            capacity: cfg.sil_buffer_size,
            batch_size: cfg.sil_batch_size,
            lambda: cfg.sil_coef,
            value_weight: cfg.sil_value_coef,
            gamma: cfg.gamma as f64,
            ..Self::default()
        }
    }

    /// Reject meaningless values.
    pub fn validate(&self) -> Result<(), ReplayError> {
        let bad = |m: String| Err(ReplayError::Config(format!("[sil] {m}")));
        if self.capacity == 0 || self.batch_size == 0 {
            return bad("capacity and batch_size must be positive".into());
        }
        if !(0.0..=1.0).contains(&self.gamma) {
            return bad(format!("gamma must lie in [0, 1], got {}", self.gamma));
        }
        if !(0.0..=1.0).contains(&self.alpha) || !(0.0..=1.0).contains(&self.beta) {
            return bad(format!("alpha ({}) and beta ({}) must lie in [0, 1]", self.alpha, self.beta));
        }
        if !(self.value_weight >= 0.0 && self.lambda >= 0.0 && self.max_nlogp.is_finite()) {
            return bad("value_weight and lambda must be non-negative, max_nlogp finite".into());
        }
        if let Some(c) = self.adv_clip {
            if c.is_nan() || c <= 0.0 {
                return bad(format!("adv_clip must be positive when set, got {c}"));
            }
        }
        Ok(())
    }
}

/// Discounted Monte-Carlo returns `R_t = r_t + γ·R_{t+1}`, `R_T = 0`, in f64.
pub fn discounted_returns(rewards: &[f32], gamma: f64) -> Vec<f64> {
    let mut out = vec![0.0; rewards.len()];
    let mut acc = 0.0f64;
    for t in (0..rewards.len()).rev() {
        acc = rewards[t] as f64 + gamma * acc;
        out[t] = acc;
    }
    out
}

/// Value and gradients of the SIL loss over one batch.
#[derive(Debug, Clone)]
pub struct SilLoss {
    /// `L_sil` (policy + β_sil·value term), before λ.
    pub loss: f64,
    /// The policy term alone.
    pub policy_loss: f64,
    /// The value term alone (already × β_sil).
    pub value_loss: f64,
    /// ∂L/∂(Gaussian head).
    pub head: HeadGrad,
    /// ∂L/∂V per row.
    pub d_value: Array1<f32>,
    /// `(R − V)₊` per row (after `adv_clip`): the new priorities to hand to [`SilBuffer::update_priorities`].
    pub advantages: Vec<f64>,
    /// Fraction of rows with `R > V`.
    pub valid_fraction: f64,
}

/// The SIL loss (Oh et al. 2018, Eq. 2–4) with importance weights: for row `i`, `A_i = (R_i − V_i)₊`,
/// `L = (1/n)·Σ_i w_i·[A_i·min(−log π_i, max_nlogp) + ½·β_sil·A_i²]`. `A_i` is a constant in the policy term;
/// the value term's gradient `∂L/∂V_i = −(1/n)·w_i·β_sil·A_i` pushes `V` up toward returns that beat it.
#[allow(clippy::too_many_arguments)]
pub fn sil_loss(
    means: ArrayView2<f32>,
    log_std: &[f32],
    actions: ArrayView2<f32>,
    returns: ArrayView1<f32>,
    values: ArrayView1<f32>,
    is_weights: ArrayView1<f32>,
    cfg: &SilConfig,
) -> Result<SilLoss, ReplayError> {
    let n = check_loss_shapes(&means, log_std, &actions, &is_weights)?;
    if returns.len() != n || values.len() != n {
        return Err(ReplayError::Shape(format!("{n} rows but {} returns and {} values", returns.len(), values.len())));
    }
    let inv_n = 1.0 / n as f64;
    let mut adv = Vec::with_capacity(n);
    let mut d_value = Array1::<f32>::zeros(n);
    let mut value_loss = 0.0;
    let mut valid = 0usize;
    for i in 0..n {
        let raw = returns[i] as f64 - values[i] as f64;
        let a = raw.max(0.0);
        let (a, clipped) = match cfg.adv_clip {
            Some(c) if a > c => (c, true),
            _ => (a, false),
        };
        if raw > 0.0 {
            valid += 1;
        }
        let w = is_weights[i] as f64;
        value_loss += w * 0.5 * cfg.value_weight * a * a;
        if !clipped {
            d_value[i] = (-inv_n * w * cfg.value_weight * a) as f32;
        }
        adv.push(a);
    }
    let (policy_loss, head) = log_prob_loss(&means, log_std, &actions, |i, lp| {
        let w = is_weights[i] as f64 * adv[i];
        if -lp > cfg.max_nlogp {
            (w * cfg.max_nlogp, 0.0)
        } else {
            (-w * lp, -w)
        }
    });
    let value_loss = value_loss * inv_n;
    Ok(SilLoss {
        loss: policy_loss + value_loss,
        policy_loss,
        value_loss,
        head,
        d_value,
        advantages: adv,
        valid_fraction: valid as f64 * inv_n,
    })
}

/// The SIL replay buffer: compact storage of `(s, a, R)` plus a sum tree of priorities `(R − V)₊^α`.
#[derive(Debug, Clone)]
pub struct SilBuffer {
    cfg: SilConfig,
    store: CompactStore,
    tree: SumTree,
    max_priority: f64,
}

impl SilBuffer {
    /// An empty buffer.
    pub fn new(cfg: SilConfig, contract: &ObservationContract) -> Result<Self, ReplayError> {
        cfg.validate()?;
        let store = CompactStore::new(cfg.capacity, contract, ScalarKind::F32)?;
        let tree = SumTree::new(cfg.capacity)?;
        Ok(Self { cfg, store, tree, max_priority: 1.0 })
    }

    /// The configuration.
    pub fn config(&self) -> &SilConfig {
        &self.cfg
    }

    /// Samples held.
    pub fn len(&self) -> usize {
        self.store.len()
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.store.is_empty()
    }

    /// The underlying storage.
    pub fn store(&self) -> &CompactStore {
        &self.store
    }

    /// Store every step of a finished episode with its discounted return; new samples get the largest
    /// priority seen so far. A trajectory longer than the capacity keeps its last `capacity` steps.
    pub fn add_trajectory(&mut self, traj: &Trajectory) -> Result<(), ReplayError> {
        check_trajectory(traj, self.store.obs_dim())?;
        let r = discounted_returns(&traj.rewards, self.cfg.gamma);
        for (t, &rt) in r.iter().enumerate() {
            self.store.validate(traj.obs_at(t), traj.action_at(t), rt as f32)?;
        }
        let skip = r.len().saturating_sub(self.store.capacity());
        let first = self.store.head();
        for (t, &rt) in r.iter().enumerate().skip(skip) {
            self.store.push(traj.obs_at(t), traj.action_at(t), rt as f32)?;
        }
        self.tree.set_run(first, r.len() - skip, self.max_priority.powf(self.cfg.alpha))?;
        Ok(())
    }

    /// Draw `n` samples by priority with IS weights at the fixed β; `scalars` are the returns `R`.
    pub fn sample(&self, n: usize, rng: &mut impl Rng) -> Result<ReplayBatch, ReplayError> {
        if self.store.is_empty() {
            return Err(ReplayError::Empty);
        }
        let slots = self.tree.sample_stratified(n, rng)?;
        let probs: Vec<f64> = slots.iter().map(|&s| self.tree.probability(s)).collect();
        let w = importance_weights(&probs, self.store.len(), self.cfg.beta);
        self.store.gather(slots, w)
    }

    /// Add samples, priorities and counters to the experience file under `prefix`.
    pub fn save_state<'a>(&'a self, w: &mut StateWriter<'a>, prefix: &str) {
        self.store.save_state(w, &format!("{prefix}.store"));
        self.tree.save_state(w, &format!("{prefix}.tree"));
        w.counter(&format!("{prefix}.max_priority"), self.max_priority);
    }

    /// Restore what [`SilBuffer::save_state`] wrote.
    pub fn load_state(&mut self, r: &mut StateReader, prefix: &str) -> Result<(), String> {
        self.store.load_state(r, &format!("{prefix}.store"))?;
        self.tree.load_state(r, &format!("{prefix}.tree"))?;
        self.max_priority = r.f64(&format!("{prefix}.max_priority"))?;
        Ok(())
    }

    /// Set the priorities of sampled `slots` to `max(A, 10⁻⁶)^α` from the loss's advantages. Call it before
    /// adding new trajectories, which may overwrite the sampled slots.
    pub fn update_priorities(&mut self, slots: &[usize], advantages: &[f64]) -> Result<(), ReplayError> {
        if slots.len() != advantages.len() {
            return Err(ReplayError::Shape(format!("{} slots but {} advantages", slots.len(), advantages.len())));
        }
        for (&s, &a) in slots.iter().zip(advantages) {
            if s >= self.store.len() {
                return Err(ReplayError::Shape(format!("slot {s} is not filled (buffer holds {})", self.store.len())));
            }
            let p = if a.is_nan() { MIN_PRIORITY } else { a.max(MIN_PRIORITY) };
            self.max_priority = self.max_priority.max(p);
            self.tree.set(s, p.powf(self.cfg.alpha))?;
        }
        Ok(())
    }
}

/// SIL as a trainer [`ExperienceModule`]: stores every finished episode, needs critic values, and updates
/// priorities from each loss.
#[derive(Debug)]
pub struct SilModule {
    buf: SilBuffer,
    samples_drawn: u64,
    rejected: u64,
    last_valid: f64,
}

impl SilModule {
    /// A module with an empty buffer.
    pub fn new(cfg: SilConfig, contract: &ObservationContract) -> Result<Self, ReplayError> {
        Ok(Self { buf: SilBuffer::new(cfg, contract)?, samples_drawn: 0, rejected: 0, last_valid: 0.0 })
    }

    /// The buffer.
    pub fn buffer(&self) -> &SilBuffer {
        &self.buf
    }

    /// Values for the metrics CSV.
    pub fn metrics(&self) -> Vec<(&'static str, f64)> {
        vec![
            ("sil_fill", self.buf.len() as f64),
            ("sil_drawn", self.samples_drawn as f64),
            ("sil_valid_frac", self.last_valid),
            ("sil_rejected", self.rejected as f64),
        ]
    }
}

impl ExperienceModule for SilModule {
    fn name(&self) -> &'static str {
        "sil"
    }

    fn save_state<'a>(&'a self, w: &mut StateWriter<'a>) {
        self.buf.save_state(w, "sil");
        w.counter("sil.samples_drawn", self.samples_drawn);
        w.counter("sil.rejected", self.rejected);
        w.counter("sil.last_valid", self.last_valid);
    }

    fn load_state(&mut self, r: &mut StateReader) -> Result<(), String> {
        self.buf.load_state(r, "sil")?;
        self.samples_drawn = r.u64("sil.samples_drawn")?;
        self.rejected = r.u64("sil.rejected")?;
        self.last_valid = r.f64("sil.last_valid")?;
        Ok(())
    }

    fn metrics(&self) -> Vec<(&'static str, f64)> {
        SilModule::metrics(self)
    }

    fn weight(&self) -> f64 {
        self.buf.config().lambda
    }

    fn batch_size(&self) -> Option<usize> {
        Some(self.buf.config().batch_size)
    }

    fn on_trajectory(&mut self, t: &Trajectory) {
        if !t.is_empty() && self.buf.add_trajectory(t).is_err() {
            self.rejected += 1;
        }
    }

    fn sample(&mut self, n: usize, rng: &mut TrainRng) -> Option<ExperienceBatch> {
        let n = n.min(self.buf.len());
        if n == 0 {
            return None;
        }
        let b = self.buf.sample(n, rng).ok()?;
        self.samples_drawn += b.len() as u64;
        Some(b.into_experience(true))
    }

    fn needs_values(&self) -> bool {
        true
    }

    /// Without critic values (a trainer bug) the term is skipped: zero loss and gradient.
    fn loss(
        &mut self,
        batch: &ExperienceBatch,
        mean: ArrayView2<'_, f32>,
        log_std: [f32; 2],
        values: Option<ArrayView1<'_, f32>>,
    ) -> ModuleLoss {
        let n = batch.len();
        let (Some(values), Some(returns)) = (values, batch.returns.as_ref()) else {
            return ModuleLoss { value: 0.0, head: HeadGrad::zeros(n), value_loss: 0.0, d_value: None };
        };
        let out = sil_loss(
            mean,
            &log_std,
            batch.actions.view(),
            returns.view(),
            values,
            batch.coef.view(),
            self.buf.config(),
        )
        .expect("trainer passed a SIL batch, means and values of different shapes");
        self.last_valid = out.valid_fraction;
        // The slots were sampled this minibatch and no trajectory has been added since.
        let _ = self.buf.update_priorities(&batch.indices, &out.advantages);
        ModuleLoss { value: out.policy_loss, head: out.head, value_loss: out.value_loss, d_value: Some(out.d_value) }
    }

    fn len(&self) -> usize {
        self.buf.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn returns_discount_backwards() {
        let r = discounted_returns(&[1.0, 0.0, 2.0], 0.5);
        assert_eq!(r, vec![1.0 + 0.25 * 2.0, 1.0, 2.0]);
    }
}
