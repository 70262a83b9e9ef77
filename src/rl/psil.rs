//! PSIL — Prioritized Self-Imitation Learning (paper Section III-C, Eq. 7–8), and the weighted-log-prob loss
//! core that PSIL, FAL (Eq. 6) and SIL share.
//!
//! Successful trajectories are scored by efficiency and smoothness (Eq. 7); every `(s, a)` of a trajectory
//! enters B_PSIL with priority `S(τ)^α`; minibatches are drawn proportionally from a sum tree and corrected
//! with PER importance weights `(N·P(i))^−β / max` (Schaul et al. 2016), β annealed to 1; the loss is the
//! weighted behaviour-cloning term `L_PSIL = −E[w·log π(a|s)]` (Eq. 8). In the unified objective (Eq. 9) it is
//! added to the PPO actor loss with `λ_PSIL` ([`PsilConfig::lambda`]).
//!
//! **Mean only (optional).** Maximum-likelihood cloning of earlier policies' actions pulls σ towards their
//! spread around the current mean: `∂(−log π)/∂log σ = 1 − z²`, so σ can only grow while the mean moves. In our
//! runs this, not FAL, kept the entropy rising with `ent_coef = 0` (docs/fal_psil.md). With
//! [`PsilConfig::detach_std`] PSIL moves the mean towards the imitated actions and leaves σ to PPO.

use msg_bridge::contract::ObservationContract;
use ndarray::{ArrayView1, ArrayView2};
use rand::Rng;
use serde::{Deserialize, Serialize};

use super::buffer::{CompactStore, ReplayBatch, ReplayError, ScalarKind};
use super::config::{ExperienceKind, TrainConfig};
use super::experience::{ExperienceBatch, ExperienceModule, ModuleLoss, TrainRng};
use super::experience_state::{StateReader, StateWriter};
use super::fal::{FalConfig, FalModule};
use super::gaussian::{log_prob, log_prob_grad, HeadGrad};
use super::sil::{SilConfig, SilModule};
use super::sum_tree::SumTree;
use super::trajectory::Trajectory;
use crate::sim::Outcome;

/// PSIL hyperparameters; defaults are the paper's (Section IV) plus PER's α and β₀.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PsilConfig {
    /// Buffer capacity in samples (paper: 2×10⁷).
    pub capacity: usize,
    /// Samples drawn per PPO iteration (paper: 6×10⁴).
    pub batch_size: usize,
    /// λ_PSIL in Eq. 9 (paper: 1).
    pub lambda: f64,
    /// w_eff in Eq. 7 (paper: 1).
    pub w_eff: f64,
    /// w_smooth in Eq. 7 (paper: 0.5).
    pub w_smooth: f64,
    /// η in Eq. 7. It caps the smoothness term at `w_smooth/η`; the paper only calls it "small", 10⁻³ keeps a
    /// degenerate one-step success from outweighing a whole buffer of real ones.
    pub eta: f64,
    /// PER priority exponent α: priority = S(τ)^α (0 = uniform, 1 = fully proportional; PER: 0.6).
    pub alpha: f64,
    /// PER IS-correction exponent at the start of training, annealed linearly to 1 (PER: 0.4).
    pub beta0: f64,
    /// PSIL's gradient reaches the mean only, not log σ (off: the paper's Eq. 8 in full). See the module docs.
    pub detach_std: bool,
}

impl Default for PsilConfig {
    fn default() -> Self {
        Self {
            capacity: 20_000_000,
            batch_size: 60_000,
            lambda: 1.0,
            w_eff: 1.0,
            w_smooth: 0.5,
            eta: 1e-3,
            alpha: 0.6,
            beta0: 0.4,
            detach_std: false,
        }
    }
}

impl PsilConfig {
    /// Reject values that would make sampling or the score meaningless.
    pub fn validate(&self) -> Result<(), ReplayError> {
        let bad = |m: String| Err(ReplayError::Config(format!("[psil] {m}")));
        if self.capacity == 0 || self.batch_size == 0 {
            return bad("capacity and batch_size must be positive".into());
        }
        if !(self.eta > 0.0 && self.eta.is_finite()) {
            return bad(format!("eta must be positive, got {}", self.eta));
        }
        if !(self.w_eff >= 0.0 && self.w_smooth >= 0.0 && self.w_eff + self.w_smooth > 0.0) {
            return bad("w_eff and w_smooth must be non-negative and not both zero".into());
        }
        if !(0.0..=1.0).contains(&self.alpha) || !(0.0..=1.0).contains(&self.beta0) {
            return bad(format!("alpha ({}) and beta0 ({}) must lie in [0, 1]", self.alpha, self.beta0));
        }
        if !(self.lambda >= 0.0 && self.lambda.is_finite()) {
            return bad(format!("lambda must be non-negative, got {}", self.lambda));
        }
        Ok(())
    }

    /// The PSIL settings of a training config (`psil_buffer_size`, `psil_batch_size`, `lambda_psil`,
    /// `psil_w_eff`, `psil_w_smooth`, `psil_alpha`, `psil_eta`, `psil_beta0`).
    pub fn from_train(cfg: &TrainConfig) -> Self {
        Self {
            capacity: cfg.psil_buffer_size,
            batch_size: cfg.psil_batch_size,
            lambda: cfg.lambda_psil,
            w_eff: cfg.psil_w_eff,
            w_smooth: cfg.psil_w_smooth,
            alpha: cfg.psil_alpha,
            eta: cfg.psil_eta,
            beta0: cfg.psil_beta0,
            detach_std: cfg.psil_detach_std,
        }
    }

    /// β at training progress `progress ∈ [0, 1]` (fraction of total env steps).
    pub fn beta_at(&self, progress: f64) -> f64 {
        anneal_beta(self.beta0, progress)
    }
}

/// PER's linear β schedule: `β₀ + (1 − β₀)·clamp(progress, 0, 1)`, reaching 1 at the end of training, when
/// unbiased updates matter most (Schaul et al. 2016, Sec. 3.4).
pub fn anneal_beta(beta0: f64, progress: f64) -> f64 {
    let p = if progress.is_nan() { 0.0 } else { progress.clamp(0.0, 1.0) };
    beta0 + (1.0 - beta0) * p
}

/// Eq. 7: `S(τ) = w_eff/T + w_smooth·(Σ_{t=1}^{T−1} ‖v_t − v_{t−1}‖₂ + η)⁻¹` from the trajectory's velocities.
/// Shorter (more efficient) and smoother successes score higher. Errors on an empty trajectory.
pub fn trajectory_score(traj: &Trajectory, w_eff: f64, w_smooth: f64, eta: f64) -> Result<f64, ReplayError> {
    let t = traj.velocities.len();
    if t == 0 {
        return Err(ReplayError::BadTrajectory("an empty trajectory has no PSIL score".into()));
    }
    let jerk: f64 = traj
        .velocities
        .windows(2)
        .map(|w| {
            let dx = w[1][0] as f64 - w[0][0] as f64;
            let dy = w[1][1] as f64 - w[0][1] as f64;
            (dx * dx + dy * dy).sqrt()
        })
        .sum();
    let s = w_eff / t as f64 + w_smooth / (jerk + eta);
    if !s.is_finite() {
        return Err(ReplayError::NonFinite { what: "PSIL score (velocities)", value: s as f32 });
    }
    Ok(s)
}

/// PER importance weights for a batch: `w_i = (N·P(i))^−β / max_j w_j`, where `N` is the number of samples in
/// the buffer and `P(i)` the probability that one draw returns row `i`. Normalising by the batch maximum (as
/// in common PER implementations) bounds every weight by 1, so prioritisation can only scale updates down.
/// Rows with `P(i) = 0` (impossible under proportional sampling) get weight 0.
pub fn importance_weights(probs: &[f64], n_live: usize, beta: f64) -> Vec<f32> {
    let raw: Vec<f64> = probs.iter().map(|&p| if p > 0.0 { (n_live as f64 * p).powf(-beta) } else { 0.0 }).collect();
    let max = raw.iter().cloned().fold(0.0f64, f64::max);
    if max <= 0.0 {
        return vec![0.0; probs.len()];
    }
    raw.iter().map(|&w| (w / max) as f32).collect()
}

/// Check the common loss inputs and return `n`.
pub(crate) fn check_loss_shapes(
    means: &ArrayView2<f32>,
    log_std: &[f32],
    actions: &ArrayView2<f32>,
    weights: &ArrayView1<f32>,
) -> Result<usize, ReplayError> {
    let n = means.nrows();
    if means.ncols() != 2 || actions.ncols() != 2 || log_std.len() != 2 {
        return Err(ReplayError::Shape(format!(
            "means {:?}, actions {:?}, log_std {} — all must be 2-D actions",
            means.dim(),
            actions.dim(),
            log_std.len()
        )));
    }
    if actions.nrows() != n || weights.len() != n {
        return Err(ReplayError::Shape(format!("{n} means, {} actions, {} weights", actions.nrows(), weights.len())));
    }
    if n == 0 {
        return Err(ReplayError::Shape("empty batch".into()));
    }
    Ok(n)
}

/// The shared core of every replay loss: `L = (1/n)·Σ_i f_i(log π(a_i|s_i))`, where `term(i, logπ)` returns
/// `(f_i, ∂f_i/∂logπ)`; the gradient is `(1/n)·f_i'·∇logπ_i`. Rows must be 2-D (checked by the callers).
pub(crate) fn log_prob_loss(
    means: &ArrayView2<f32>,
    log_std: &[f32],
    actions: &ArrayView2<f32>,
    mut term: impl FnMut(usize, f64) -> (f64, f64),
) -> (f64, HeadGrad) {
    let n = means.nrows();
    let inv_n = 1.0 / n as f64;
    let mut grad = HeadGrad::zeros(n);
    let mut loss = 0.0f64;
    let mut m = [0.0f32; 2];
    let mut a = [0.0f32; 2];
    let mut dm = [0.0f32; 2];
    for i in 0..n {
        m[0] = means[[i, 0]];
        m[1] = means[[i, 1]];
        a[0] = actions[[i, 0]];
        a[1] = actions[[i, 1]];
        let lp = log_prob(&m, log_std, &a);
        let (f, df) = term(i, lp);
        loss += f;
        let scale = df * inv_n;
        if scale != 0.0 {
            log_prob_grad(&m, log_std, &a, scale, &mut dm, &mut grad.d_log_std);
            grad.d_mean[[i, 0]] = dm[0];
            grad.d_mean[[i, 1]] = dm[1];
        }
    }
    (loss * inv_n, grad)
}

/// Eq. 8: `L_PSIL = −(1/n)·Σ_i w_i·log π(a_i|s_i)` with `w_i` the importance weights of the batch. Minimising
/// it raises the log-probability of the stored successful actions. Returns the loss and its gradient with
/// respect to the Gaussian head (`means` n × 2, shared `log_std`).
pub fn psil_loss(
    means: ArrayView2<f32>,
    log_std: &[f32],
    actions: ArrayView2<f32>,
    weights: ArrayView1<f32>,
) -> Result<(f64, HeadGrad), ReplayError> {
    check_loss_shapes(&means, log_std, &actions, &weights)?;
    Ok(log_prob_loss(&means, log_std, &actions, |i, lp| {
        let w = weights[i] as f64;
        (-w * lp, -w)
    }))
}

/// B_PSIL: compact FIFO storage plus a sum tree of per-sample priorities `S(τ)^α`.
#[derive(Debug, Clone)]
pub struct PsilBuffer {
    cfg: PsilConfig,
    store: CompactStore,
    tree: SumTree,
    trajectories: u64,
}

impl PsilBuffer {
    /// An empty buffer; capacity and scoring from `cfg`, observation layout from `contract`.
    pub fn new(cfg: PsilConfig, contract: &ObservationContract) -> Result<Self, ReplayError> {
        cfg.validate()?;
        let store = CompactStore::new(cfg.capacity, contract, ScalarKind::None)?;
        let tree = SumTree::new(cfg.capacity)?;
        Ok(Self { cfg, store, tree, trajectories: 0 })
    }

    /// The configuration.
    pub fn config(&self) -> &PsilConfig {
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

    /// Successful trajectories added so far.
    pub fn trajectories(&self) -> u64 {
        self.trajectories
    }

    /// The underlying storage (fill level, bytes).
    pub fn store(&self) -> &CompactStore {
        &self.store
    }

    /// Bytes reserved by storage and tree at full capacity.
    pub fn reserved_bytes(&self) -> usize {
        self.store.reserved_bytes() + self.tree.allocated_bytes()
    }

    /// Score a successful trajectory (Eq. 7) and store all its `(s, a)` pairs with priority `S(τ)^α`,
    /// evicting the oldest samples when full. A trajectory longer than the capacity keeps its last
    /// `capacity` steps. Returns the score. Nothing is stored if any step is invalid.
    pub fn add_trajectory(&mut self, traj: &Trajectory) -> Result<f64, ReplayError> {
        check_trajectory(traj, self.store.obs_dim())?;
        let score = trajectory_score(traj, self.cfg.w_eff, self.cfg.w_smooth, self.cfg.eta)?;
        let t = traj.len();
        for k in 0..t {
            self.store.validate(traj.obs_at(k), traj.action_at(k), score as f32)?;
        }
        let skip = t.saturating_sub(self.store.capacity());
        let first = self.store.head();
        for k in skip..t {
            self.store.push(traj.obs_at(k), traj.action_at(k), score as f32)?;
        }
        self.tree.set_run(first, t - skip, score.powf(self.cfg.alpha))?;
        self.trajectories += 1;
        Ok(score)
    }

    /// Draw `n` samples proportionally to priority (stratified), with importance weights at exponent `beta`
    /// (use [`PsilConfig::beta_at`]). The batch's `weights` are the `w_PSIL` of Eq. 8.
    pub fn sample(&self, n: usize, beta: f64, rng: &mut impl Rng) -> Result<ReplayBatch, ReplayError> {
        if self.store.is_empty() {
            return Err(ReplayError::Empty);
        }
        let slots = self.tree.sample_stratified(n, rng)?;
        let probs: Vec<f64> = slots.iter().map(|&s| self.tree.probability(s)).collect();
        let w = importance_weights(&probs, self.store.len(), beta);
        let mut batch = self.store.gather(slots, w)?;
        // The store keeps no score column: S(τ) is the priority's α-th root (unrecoverable, so left 0, at α = 0).
        if self.cfg.alpha > 0.0 {
            let inv_alpha = 1.0 / self.cfg.alpha;
            for (s, &slot) in batch.scalars.iter_mut().zip(&batch.slots) {
                *s = (self.tree.get(slot) as f64).powf(inv_alpha) as f32;
            }
        }
        Ok(batch)
    }

    /// Add samples, priorities and counters to the experience file under `prefix`.
    pub fn save_state<'a>(&'a self, w: &mut StateWriter<'a>, prefix: &str) {
        self.store.save_state(w, &format!("{prefix}.store"));
        self.tree.save_state(w, &format!("{prefix}.tree"));
        w.counter(&format!("{prefix}.trajectories"), self.trajectories);
    }

    /// Restore what [`PsilBuffer::save_state`] wrote.
    pub fn load_state(&mut self, r: &mut StateReader, prefix: &str) -> Result<(), String> {
        self.store.load_state(r, &format!("{prefix}.store"))?;
        self.tree.load_state(r, &format!("{prefix}.tree"))?;
        self.trajectories = r.u64(&format!("{prefix}.trajectories"))?;
        Ok(())
    }

    /// Probability that one draw returns `slot` (for diagnostics and tests).
    pub fn probability(&self, slot: usize) -> f64 {
        self.tree.probability(slot)
    }
}

/// The experience modules a training config switches on, in the order the trainer applies them: PSIL when
/// `lambda_psil > 0`, FAL when `lambda_fal > 0`, SIL when `sil_coef > 0`. `configs/ppo.toml` gets none,
/// `configs/dfps.toml` PSIL and FAL. Pass it to `rl::train::run` as the module factory.
pub fn experience_modules(cfg: &TrainConfig) -> Result<Vec<Box<dyn ExperienceModule>>, ReplayError> {
    let contract = &cfg.sim.contract;
    let mut out: Vec<Box<dyn ExperienceModule>> = Vec::new();
    for m in cfg.experience_modules_on() {
        out.push(match m.kind {
            ExperienceKind::Psil => Box::new(PsilModule::new(PsilConfig::from_train(cfg), contract, cfg.total_steps)?),
            ExperienceKind::Fal => Box::new(FalModule::new(FalConfig::from_train(cfg), contract)?),
            ExperienceKind::Sil => Box::new(SilModule::new(SilConfig::from_train(cfg), contract)?),
        });
    }
    Ok(out)
}

/// PSIL as a trainer [`ExperienceModule`]: keeps successes, samples with β annealed over `total_steps`.
#[derive(Debug)]
pub struct PsilModule {
    buf: PsilBuffer,
    total_steps: u64,
    steps_seen: u64,
    samples_drawn: u64,
    rejected: u64,
    last_score: f64,
}

impl PsilModule {
    /// A module with an empty buffer; `total_steps` is the run length β is annealed over.
    pub fn new(cfg: PsilConfig, contract: &ObservationContract, total_steps: u64) -> Result<Self, ReplayError> {
        Ok(Self {
            buf: PsilBuffer::new(cfg, contract)?,
            total_steps: total_steps.max(1),
            steps_seen: 0,
            samples_drawn: 0,
            rejected: 0,
            last_score: 0.0,
        })
    }

    /// The buffer.
    pub fn buffer(&self) -> &PsilBuffer {
        &self.buf
    }

    /// Current β: annealed by the env steps of all finished episodes seen, over `total_steps`.
    pub fn beta(&self) -> f64 {
        self.buf.config().beta_at(self.steps_seen as f64 / self.total_steps as f64)
    }

    /// Values for the metrics CSV: buffer fill, trajectories, samples drawn so far, β, last score, and
    /// successes refused as invalid (non-finite values, wrong width).
    pub fn metrics(&self) -> Vec<(&'static str, f64)> {
        vec![
            ("psil_fill", self.buf.len() as f64),
            ("psil_trajectories", self.buf.trajectories() as f64),
            ("psil_drawn", self.samples_drawn as f64),
            ("psil_beta", self.beta()),
            ("psil_last_score", self.last_score),
            ("psil_rejected", self.rejected as f64),
        ]
    }
}

impl ExperienceModule for PsilModule {
    fn name(&self) -> &'static str {
        "psil"
    }

    fn save_state<'a>(&'a self, w: &mut StateWriter<'a>) {
        self.buf.save_state(w, "psil");
        w.counter("psil.steps_seen", self.steps_seen);
        w.counter("psil.samples_drawn", self.samples_drawn);
        w.counter("psil.rejected", self.rejected);
        w.counter("psil.last_score", self.last_score);
    }

    fn load_state(&mut self, r: &mut StateReader) -> Result<(), String> {
        self.buf.load_state(r, "psil")?;
        self.steps_seen = r.u64("psil.steps_seen")?;
        self.samples_drawn = r.u64("psil.samples_drawn")?;
        self.rejected = r.u64("psil.rejected")?;
        self.last_score = r.f64("psil.last_score")?;
        Ok(())
    }

    fn metrics(&self) -> Vec<(&'static str, f64)> {
        PsilModule::metrics(self)
    }

    fn weight(&self) -> f64 {
        self.buf.config().lambda
    }

    fn batch_size(&self) -> Option<usize> {
        Some(self.buf.config().batch_size)
    }

    fn on_trajectory(&mut self, t: &Trajectory) {
        self.steps_seen += t.len() as u64;
        if t.outcome == Some(Outcome::Success) && !t.is_empty() {
            match self.buf.add_trajectory(t) {
                Ok(s) => self.last_score = s,
                Err(_) => self.rejected += 1,
            }
        }
    }

    /// Up to `n` draws: never more than the buffer holds, so early on a few successes are not replayed
    /// thousands of times per minibatch.
    fn sample(&mut self, n: usize, rng: &mut TrainRng) -> Option<ExperienceBatch> {
        let n = n.min(self.buf.len());
        if n == 0 {
            return None;
        }
        let b = self.buf.sample(n, self.beta(), rng).ok()?;
        self.samples_drawn += b.len() as u64;
        Some(b.into_experience(false))
    }

    fn loss(
        &mut self,
        batch: &ExperienceBatch,
        mean: ArrayView2<'_, f32>,
        log_std: [f32; 2],
        _values: Option<ArrayView1<'_, f32>>,
    ) -> ModuleLoss {
        let (value, mut head) = psil_loss(mean, &log_std, batch.actions.view(), batch.coef.view())
            .expect("trainer passed a PSIL batch and means of different shapes");
        if self.buf.config().detach_std {
            head.d_log_std = [0.0; 2];
        }
        ModuleLoss { value, head, value_loss: 0.0, d_value: None }
    }

    fn len(&self) -> usize {
        self.buf.len()
    }
}

/// Check a trajectory's columns agree and match the buffer's observation width.
pub(crate) fn check_trajectory(traj: &Trajectory, obs_dim: usize) -> Result<(), ReplayError> {
    let t = traj.rewards.len();
    if traj.obs_dim != obs_dim {
        return Err(ReplayError::ObsDim { expected: obs_dim, got: traj.obs_dim });
    }
    if traj.obs.len() != t * obs_dim || traj.actions.len() != t * 2 || traj.velocities.len() != t {
        return Err(ReplayError::BadTrajectory(format!(
            "{t} rewards but {} obs values ({} expected), {} actions values, {} velocities",
            traj.obs.len(),
            t * obs_dim,
            traj.actions.len(),
            traj.velocities.len()
        )));
    }
    if t == 0 {
        return Err(ReplayError::BadTrajectory("empty trajectory".into()));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn beta_anneals_linearly_to_one() {
        assert_eq!(anneal_beta(0.4, 0.0), 0.4);
        assert!((anneal_beta(0.4, 0.5) - 0.7).abs() < 1e-12);
        assert_eq!(anneal_beta(0.4, 1.0), 1.0);
        assert_eq!(anneal_beta(0.4, 7.0), 1.0);
        assert_eq!(anneal_beta(0.4, f64::NAN), 0.4);
    }

    #[test]
    fn each_module_asks_for_its_own_batch_size() {
        let cfg = TrainConfig {
            lambda_psil: 0.5,
            lambda_fal: 0.5,
            sil_coef: 0.5,
            psil_buffer_size: 1000,
            fal_buffer_size: 1000,
            sil_buffer_size: 1000,
            psil_batch_size: 111,
            fal_batch_size: 222,
            sil_batch_size: 333,
            ..Default::default()
        };
        let modules = experience_modules(&cfg).unwrap();
        let got: Vec<_> = modules.iter().map(|m| (m.name(), m.batch_size())).collect();
        assert_eq!(got, [("psil", Some(111)), ("fal", Some(222)), ("sil", Some(333))]);
        let on: Vec<_> = cfg.experience_modules_on().iter().map(|m| m.batch_size).collect();
        assert_eq!(on, [111, 222, 333], "the memory estimate counts the same batches");
    }

    #[test]
    fn config_validation_names_the_field() {
        let c = PsilConfig { eta: 0.0, ..Default::default() };
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("eta"), "{e}");
        assert!(PsilConfig::default().validate().is_ok());
    }
}
