//! FAL — Failure-Aversion Learning (paper Section III-B, Eq. 3–6).
//!
//! A collided trajectory is scored per step from its raw rewards (Eq. 3, no critic), cut into fixed-length
//! segments whose mean scores give a trend (Eq. 4); steps of a rising segment that beat its mean are marked
//! for imitation (`w = −1`), steps of a falling segment below its mean for avoidance (`w = +1`), everything
//! else is dropped (Eq. 5). Only the marked samples enter B_FAL, and `L_FAL = E[w·log π(a|s)]` (Eq. 6) is
//! added to the actor loss with weight λ_FAL = 0.1 (Eq. 9).
//!
//! **Segments.** Segment `k` covers steps `[k·seg_len, min((k+1)·seg_len, T))`: the partition starts at
//! `t = 0` and the *last* segment holds the `T mod seg_len` leftover steps when `T` is not a multiple. That
//! short tail is a segment like any other — its own mean and trend — because it holds the steps right before
//! the collision, whose `E` is dominated by the collision penalty, i.e. the most failure-inducing actions.
//! A one-step tail can carry no weight (Eq. 5's inequalities are strict and a single step equals its mean).
//!
//! **Guard.** Minimising `+log π(a|s)` for an avoid sample is unbounded below: the policy can always push
//! the action further into the tail or widen σ. With [`FalConfig::guard`] on (the default) an avoid term is
//! `max(log π, logp_floor)`, so once an avoided action's log-density is below the floor it stops contributing
//! gradient, like SIL's clamp of `−log π` at `max_nlogp` (floor −5 = SIL's default `max_nlogp` 5). Imitate
//! terms are the same behaviour-cloning term as PSIL's (Eq. 8) and are not clamped, as PSIL's is not.
//!
//! **Mean only (optional).** Even clamped, the avoid terms (≈ 98 % of B_FAL's samples in our runs) lower
//! `log π` most cheaply by widening σ: `∂log π/∂log σ = z² − 1 < 0` for any action within one σ of the mean.
//! The paper counts this as a feature ("FAL encourages valuable exploration, preventing premature entropy
//! convergence", Section IV-C, Fig. 4b), so by default FAL's gradient reaches log σ as Eq. 6 says. With
//! [`FalConfig::detach_std`] FAL's gradient reaches the mean only: it moves the policy away from avoided
//! actions and towards imitated ones and leaves exploration to PPO and PSIL (docs/fal_psil.md).
//!
use msg_bridge::contract::ObservationContract;
use ndarray::{ArrayView1, ArrayView2};
use rand::Rng;
use serde::{Deserialize, Serialize};

use super::buffer::{CompactStore, ReplayBatch, ReplayError, ScalarKind};
use super::config::TrainConfig;
use super::experience::{ExperienceBatch, ExperienceModule, ModuleLoss, TrainRng};
use super::experience_state::{StateReader, StateWriter};
use super::gaussian::HeadGrad;
use super::psil::{check_loss_shapes, check_trajectory, log_prob_loss};
use super::trajectory::Trajectory;
use crate::sim::Outcome;

/// FAL hyperparameters; defaults are the paper's (Section IV) plus the guard.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FalConfig {
    /// Buffer capacity in samples (paper: 2×10⁷).
    pub capacity: usize,
    /// Samples drawn per PPO iteration (paper: 6×10⁴).
    pub batch_size: usize,
    /// λ_FAL in Eq. 9 (paper: 0.1).
    pub lambda: f64,
    /// Steps per segment (paper: 10; Table IV sweeps 5, 10, 15, 20).
    pub seg_len: usize,
    /// Clamp avoid terms at `logp_floor` (see the module docs). On by default.
    pub guard: bool,
    /// Log-density below which an avoided action no longer contributes gradient.
    pub logp_floor: f64,
    /// Keep FAL's gradient off log σ (see the module docs). Off by default (the paper's Eq. 6).
    pub detach_std: bool,
}

impl Default for FalConfig {
    fn default() -> Self {
        Self {
            capacity: 20_000_000,
            batch_size: 60_000,
            lambda: 0.1,
            seg_len: 10,
            guard: true,
            logp_floor: -5.0,
            detach_std: false,
        }
    }
}

impl FalConfig {
    /// Reject values that make the segmentation or loss meaningless.
    pub fn validate(&self) -> Result<(), ReplayError> {
        let bad = |m: String| Err(ReplayError::Config(format!("[fal] {m}")));
        if self.capacity == 0 || self.batch_size == 0 {
            return bad("capacity and batch_size must be positive".into());
        }
        if self.seg_len < 2 {
            return bad(format!(
                "seg_len must be at least 2 (got {}); a one-step segment equals its own mean and marks nothing",
                self.seg_len
            ));
        }
        if !self.logp_floor.is_finite() {
            return bad(format!("logp_floor must be finite, got {}", self.logp_floor));
        }
        if !(self.lambda >= 0.0 && self.lambda.is_finite()) {
            return bad(format!("lambda must be non-negative, got {}", self.lambda));
        }
        Ok(())
    }

    /// The FAL settings of a training config (`fal_buffer_size`, `fal_batch_size`, `lambda_fal`,
    /// `fal_segment_len`, `fal_guard`, `fal_logp_floor`).
    pub fn from_train(cfg: &TrainConfig) -> Self {
        Self {
            capacity: cfg.fal_buffer_size,
            batch_size: cfg.fal_batch_size,
            lambda: cfg.lambda_fal,
            seg_len: cfg.fal_segment_len,
            guard: cfg.fal_guard,
            logp_floor: cfg.fal_logp_floor,
            detach_std: cfg.fal_detach_std,
        }
    }

    /// The floor handed to [`fal_loss`]: `Some(logp_floor)` when the guard is on.
    pub fn floor(&self) -> Option<f64> {
        self.guard.then_some(self.logp_floor)
    }
}

/// Eq. 3: `E(s_t, a_t) = (1/(T−t))·Σ_{i=t}^{T−1} r_i` — the mean of the raw rewards from `t` to the end,
/// computed from a suffix sum in f64. Deliberately critic-free: failed trajectories visit states the critic
/// knows least about.
pub fn evaluation_scores(traj: &Trajectory) -> Vec<f64> {
    let t = traj.rewards.len();
    let mut e = vec![0.0; t];
    let mut suffix = 0.0f64;
    for i in (0..t).rev() {
        suffix += traj.rewards[i] as f64;
        e[i] = suffix / (t - i) as f64;
    }
    e
}

/// One FAL segment: steps `start..end`, mean score `Ē_k`, and trend `ΔĒ_k` (`None` for the first segment).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    /// First step.
    pub start: usize,
    /// One past the last step.
    pub end: usize,
    /// `Ē_k`, the mean of `E` over the segment.
    pub mean: f64,
    /// Eq. 4: `ΔĒ_k = Ē_k − Ē_{k−1}`; the first segment has no predecessor and no trend.
    pub trend: Option<f64>,
}

/// Eq. 4: partition `scores` into segments of `seg_len` steps (the last may be shorter, see the module docs)
/// and compute each segment's mean and trend. `seg_len = 0` is treated as 1.
pub fn segments(scores: &[f64], seg_len: usize) -> Vec<Segment> {
    let seg_len = seg_len.max(1);
    let mut out: Vec<Segment> = Vec::with_capacity(scores.len().div_ceil(seg_len));
    for (k, chunk) in scores.chunks(seg_len).enumerate() {
        let mean = chunk.iter().sum::<f64>() / chunk.len() as f64;
        let trend = out.last().map(|p| mean - p.mean);
        out.push(Segment { start: k * seg_len, end: k * seg_len + chunk.len(), mean, trend });
    }
    out
}

/// Eq. 5: `w_guide = −1` (imitate) where the segment rises (`ΔĒ_k > 0`) and `E > Ē_k`, `+1` (avoid) where it
/// falls (`ΔĒ_k < 0`) and `E < Ē_k`, else 0. One weight per step of `scores`.
pub fn guidance_weights(scores: &[f64], segs: &[Segment]) -> Vec<i8> {
    let mut w = vec![0i8; scores.len()];
    for s in segs {
        let Some(trend) = s.trend else { continue };
        for t in s.start..s.end.min(scores.len()) {
            let e = scores[t];
            w[t] = if trend > 0.0 && e > s.mean {
                -1
            } else if trend < 0.0 && e < s.mean {
                1
            } else {
                0
            };
        }
    }
    w
}

/// Eq. 3–5 on a trajectory: the guidance weight of every step.
pub fn label_trajectory(traj: &Trajectory, seg_len: usize) -> Vec<i8> {
    let e = evaluation_scores(traj);
    let segs = segments(&e, seg_len);
    guidance_weights(&e, &segs)
}

/// Eq. 6: `L_FAL = (1/n)·Σ_i w_i·g_i(log π(a_i|s_i))` over a batch from B_FAL, `w_i ∈ {−1, +1}`.
/// With `floor = Some(f)`, avoid terms (`w_i > 0`) use `g = max(log π, f)` — zero gradient once the action is
/// already that unlikely — and imitate terms use `g = log π`; with `None`, `g = log π` for all (the paper's
/// unguarded form). Minimising raises `log π` of imitated actions and lowers it for avoided ones.
pub fn fal_loss(
    means: ArrayView2<f32>,
    log_std: &[f32],
    actions: ArrayView2<f32>,
    w_guide: ArrayView1<f32>,
    floor: Option<f64>,
) -> Result<(f64, HeadGrad), ReplayError> {
    check_loss_shapes(&means, log_std, &actions, &w_guide)?;
    Ok(log_prob_loss(&means, log_std, &actions, |i, lp| {
        let w = w_guide[i] as f64;
        match floor {
            Some(f) if w > 0.0 && lp < f => (w * f, 0.0),
            _ => (w * lp, w),
        }
    }))
}

/// What labelling one failed trajectory produced (for the metrics CSV).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FalLabelStats {
    /// Steps in the trajectory.
    pub steps: usize,
    /// Steps marked imitate (`w = −1`).
    pub imitate: usize,
    /// Steps marked avoid (`w = +1`).
    pub avoid: usize,
}

/// Fractions of imitate (`w < 0`) and avoid (`w > 0`) rows in a batch of guidance weights.
pub fn weight_fractions(w_guide: ArrayView1<f32>) -> (f64, f64) {
    let n = w_guide.len().max(1) as f64;
    let imitate = w_guide.iter().filter(|&&w| w < 0.0).count() as f64;
    let avoid = w_guide.iter().filter(|&&w| w > 0.0).count() as f64;
    (imitate / n, avoid / n)
}

/// B_FAL: the non-zero-weight samples of failed trajectories, sampled uniformly.
#[derive(Debug, Clone)]
pub struct FalBuffer {
    cfg: FalConfig,
    store: CompactStore,
    totals: FalLabelStats,
    trajectories: u64,
}

impl FalBuffer {
    /// An empty buffer.
    pub fn new(cfg: FalConfig, contract: &ObservationContract) -> Result<Self, ReplayError> {
        cfg.validate()?;
        let store = CompactStore::new(cfg.capacity, contract, ScalarKind::Sign)?;
        Ok(Self { cfg, store, totals: FalLabelStats::default(), trajectories: 0 })
    }

    /// The configuration.
    pub fn config(&self) -> &FalConfig {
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

    /// Failed trajectories labelled so far.
    pub fn trajectories(&self) -> u64 {
        self.trajectories
    }

    /// Cumulative labelling counts over all trajectories added.
    pub fn label_totals(&self) -> FalLabelStats {
        self.totals
    }

    /// The underlying storage.
    pub fn store(&self) -> &CompactStore {
        &self.store
    }

    /// Bytes reserved at full capacity.
    pub fn reserved_bytes(&self) -> usize {
        self.store.reserved_bytes()
    }

    /// Label a failed trajectory (Eq. 3–5) and store its non-zero-weight samples, evicting the oldest when
    /// full. Nothing is stored if any marked step is invalid.
    pub fn add_trajectory(&mut self, traj: &Trajectory) -> Result<FalLabelStats, ReplayError> {
        check_trajectory(traj, self.store.obs_dim())?;
        let w = label_trajectory(traj, self.cfg.seg_len);
        for (t, &wt) in w.iter().enumerate() {
            if wt != 0 {
                self.store.validate(traj.obs_at(t), traj.action_at(t), wt as f32)?;
            }
        }
        let mut stats = FalLabelStats { steps: w.len(), ..Default::default() };
        for (t, &wt) in w.iter().enumerate() {
            match wt {
                -1 => stats.imitate += 1,
                1 => stats.avoid += 1,
                _ => continue,
            }
            self.store.push(traj.obs_at(t), traj.action_at(t), wt as f32)?;
        }
        self.totals.steps += stats.steps;
        self.totals.imitate += stats.imitate;
        self.totals.avoid += stats.avoid;
        self.trajectories += 1;
        Ok(stats)
    }

    /// Add samples and counters to the experience file under `prefix`.
    pub fn save_state<'a>(&'a self, w: &mut StateWriter<'a>, prefix: &str) {
        self.store.save_state(w, &format!("{prefix}.store"));
        w.counter(&format!("{prefix}.trajectories"), self.trajectories);
        w.counter(&format!("{prefix}.totals.steps"), self.totals.steps as u64);
        w.counter(&format!("{prefix}.totals.imitate"), self.totals.imitate as u64);
        w.counter(&format!("{prefix}.totals.avoid"), self.totals.avoid as u64);
    }

    /// Restore what [`FalBuffer::save_state`] wrote.
    pub fn load_state(&mut self, r: &mut StateReader, prefix: &str) -> Result<(), String> {
        self.store.load_state(r, &format!("{prefix}.store"))?;
        self.trajectories = r.u64(&format!("{prefix}.trajectories"))?;
        self.totals = FalLabelStats {
            steps: r.usize(&format!("{prefix}.totals.steps"))?,
            imitate: r.usize(&format!("{prefix}.totals.imitate"))?,
            avoid: r.usize(&format!("{prefix}.totals.avoid"))?,
        };
        Ok(())
    }

    /// Draw `n` samples uniformly with replacement; the batch's `weights` are their `w_guide`.
    pub fn sample(&self, n: usize, rng: &mut impl Rng) -> Result<ReplayBatch, ReplayError> {
        let len = self.store.len();
        if len == 0 {
            return Err(ReplayError::Empty);
        }
        let slots: Vec<usize> = (0..n).map(|_| rng.random_range(0..len)).collect();
        let w: Vec<f32> = slots.iter().map(|&s| self.store.scalar(s)).collect();
        self.store.gather(slots, w)
    }
}

/// FAL as a trainer [`ExperienceModule`]: labels collisions, samples B_FAL uniformly.
#[derive(Debug)]
pub struct FalModule {
    buf: FalBuffer,
    samples_drawn: u64,
    rejected: u64,
    last_fractions: (f64, f64),
}

impl FalModule {
    /// A module with an empty buffer.
    pub fn new(cfg: FalConfig, contract: &ObservationContract) -> Result<Self, ReplayError> {
        Ok(Self { buf: FalBuffer::new(cfg, contract)?, samples_drawn: 0, rejected: 0, last_fractions: (0.0, 0.0) })
    }

    /// The buffer.
    pub fn buffer(&self) -> &FalBuffer {
        &self.buf
    }

    /// Values for the metrics CSV: buffer fill, trajectories, samples drawn, the imitate/avoid fractions of
    /// the last batch and of everything labelled, and collisions refused as invalid.
    pub fn metrics(&self) -> Vec<(&'static str, f64)> {
        let t = self.buf.label_totals();
        let steps = t.steps.max(1) as f64;
        vec![
            ("fal_fill", self.buf.len() as f64),
            ("fal_trajectories", self.buf.trajectories() as f64),
            ("fal_drawn", self.samples_drawn as f64),
            ("fal_imitate_frac", self.last_fractions.0),
            ("fal_avoid_frac", self.last_fractions.1),
            ("fal_labelled_imitate_frac", t.imitate as f64 / steps),
            ("fal_labelled_avoid_frac", t.avoid as f64 / steps),
            ("fal_rejected", self.rejected as f64),
        ]
    }
}

impl ExperienceModule for FalModule {
    fn name(&self) -> &'static str {
        "fal"
    }

    fn save_state<'a>(&'a self, w: &mut StateWriter<'a>) {
        self.buf.save_state(w, "fal");
        w.counter("fal.samples_drawn", self.samples_drawn);
        w.counter("fal.rejected", self.rejected);
        w.counter("fal.last_imitate", self.last_fractions.0);
        w.counter("fal.last_avoid", self.last_fractions.1);
    }

    fn load_state(&mut self, r: &mut StateReader) -> Result<(), String> {
        self.buf.load_state(r, "fal")?;
        self.samples_drawn = r.u64("fal.samples_drawn")?;
        self.rejected = r.u64("fal.rejected")?;
        self.last_fractions = (r.f64("fal.last_imitate")?, r.f64("fal.last_avoid")?);
        Ok(())
    }

    fn metrics(&self) -> Vec<(&'static str, f64)> {
        FalModule::metrics(self)
    }

    fn weight(&self) -> f64 {
        self.buf.config().lambda
    }

    fn batch_size(&self) -> Option<usize> {
        Some(self.buf.config().batch_size)
    }

    fn on_trajectory(&mut self, t: &Trajectory) {
        if t.outcome == Some(Outcome::Collision) && !t.is_empty() && self.buf.add_trajectory(t).is_err() {
            self.rejected += 1;
        }
    }

    /// Up to `n` uniform draws, never more than the buffer holds.
    fn sample(&mut self, n: usize, rng: &mut TrainRng) -> Option<ExperienceBatch> {
        let n = n.min(self.buf.len());
        if n == 0 {
            return None;
        }
        let b = self.buf.sample(n, rng).ok()?;
        self.samples_drawn += b.len() as u64;
        self.last_fractions = weight_fractions(b.weights.view());
        Some(b.into_experience(false))
    }

    fn loss(
        &mut self,
        batch: &ExperienceBatch,
        mean: ArrayView2<'_, f32>,
        log_std: [f32; 2],
        _values: Option<ArrayView1<'_, f32>>,
    ) -> ModuleLoss {
        let floor = self.buf.config().floor();
        let (value, mut head) = fal_loss(mean, &log_std, batch.actions.view(), batch.coef.view(), floor)
            .expect("trainer passed a FAL batch and means of different shapes");
        if self.buf.config().detach_std {
            head.d_log_std = [0.0; 2];
        }
        ModuleLoss { value, head, value_loss: 0.0, d_value: None }
    }

    fn len(&self) -> usize {
        self.buf.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segments_cover_every_step_once_with_short_tail() {
        let e: Vec<f64> = (0..23).map(|i| i as f64).collect();
        let s = segments(&e, 10);
        assert_eq!(s.len(), 3);
        assert_eq!((s[0].start, s[0].end, s[0].trend), (0, 10, None));
        assert_eq!((s[1].start, s[1].end), (10, 20));
        assert_eq!((s[2].start, s[2].end), (20, 23));
        assert!((s[2].mean - 21.0).abs() < 1e-12);
        assert!((s[1].trend.unwrap() - 10.0).abs() < 1e-12);
        assert!((s[2].trend.unwrap() - 6.5).abs() < 1e-12);
    }

    #[test]
    fn config_rejects_degenerate_segments() {
        let e = FalConfig { seg_len: 1, ..Default::default() }.validate().unwrap_err().to_string();
        assert!(e.contains("seg_len"), "{e}");
        assert_eq!(FalConfig::default().floor(), Some(-5.0));
        assert_eq!(FalConfig { guard: false, ..Default::default() }.floor(), None);
    }
}
