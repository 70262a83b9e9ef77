//! The seam between the PPO trainer and the off-policy experience modules (PSIL, FAL, SIL).
//!
//! The trainer owns the networks and the single backward pass; a module owns its replay buffer and its loss.
//! Per PPO update the trainer, for each module:
//! 1. hands every finished [`Trajectory`] to [`ExperienceModule::on_trajectory`] as episodes end (the module
//!    keeps what it wants by outcome: success → PSIL, collision → FAL);
//! 2. asks [`ExperienceModule::sample`] for a batch of raw observations, actions and per-sample coefficients;
//! 3. normalises the observations with the running normaliser, runs the actor (and the critic when
//!    [`ExperienceModule::needs_values`]) forward, and calls [`ExperienceModule::loss`] with the batch means,
//!    the shared log-std and the values;
//! 4. adds `weight() × HeadGrad` (and `weight() × d_value`) into the same backward pass as the PPO terms, and
//!    logs the term under [`ExperienceModule::name`].
//!
//! Keeping the module's side in terms of Gaussian-head quantities means the MLP backward pass is written (and
//! gradient-checked) once; a module only has to get `∂L/∂μ`, `∂L/∂logσ` and `∂L/∂V` right, which it can check
//! with `rl::gaussian` in f64.

use ndarray::{Array1, Array2, ArrayView1, ArrayView2};
use rand_xoshiro::Xoshiro256PlusPlus;

use super::experience_state::{StateReader, StateWriter};
use super::gaussian::HeadGrad;
use super::trajectory::Trajectory;

/// The trainer's RNG type; modules sample with it so runs are reproducible from the seed.
pub type TrainRng = Xoshiro256PlusPlus;

/// A minibatch drawn from a module's buffer.
#[derive(Debug, Clone, PartialEq)]
pub struct ExperienceBatch {
    /// `n × obs_dim` raw (un-normalised) observations.
    pub obs: Array2<f32>,
    /// `n × 2` actions as stored (unclipped samples).
    pub actions: Array2<f32>,
    /// Per-sample coefficients, meaning defined by the module (importance weight, guidance weight w_guide,
    /// priority, …).
    pub coef: Array1<f32>,
    /// Per-sample return targets (SIL's `R`), if the module uses them.
    pub returns: Option<Array1<f32>>,
    /// Buffer indices of the samples, for priority updates after the loss is known.
    pub indices: Vec<usize>,
}

impl ExperienceBatch {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.obs.nrows()
    }

    /// True for an empty batch.
    pub fn is_empty(&self) -> bool {
        self.obs.nrows() == 0
    }
}

/// One module's loss on a batch, *unweighted* (the trainer multiplies by [`ExperienceModule::weight`]).
#[derive(Debug, Clone, PartialEq)]
pub struct ModuleLoss {
    /// Actor-side loss value.
    pub value: f64,
    /// Gradient of `value` w.r.t. the batch means and the shared log-std.
    pub head: HeadGrad,
    /// Critic-side loss (SIL's value term), 0 when unused.
    pub value_loss: f64,
    /// ∂(value_loss)/∂V per sample, when the module trains the critic.
    pub d_value: Option<Array1<f32>>,
}

/// A source of extra actor (and optionally critic) loss terms fed by finished trajectories.
pub trait ExperienceModule: Send {
    /// Name used for the loss column in `metrics.csv` (e.g. `psil`, `fal`, `sil`).
    fn name(&self) -> &'static str;

    /// Coefficient of this term in the actor objective (λ_PSIL, λ_FAL, …).
    fn weight(&self) -> f64;

    /// Samples this module asks for per update (`psil_batch_size`, `fal_batch_size`, …); `None` takes the PPO
    /// minibatch size.
    fn batch_size(&self) -> Option<usize> {
        None
    }

    /// A finished trajectory, with `outcome` set, handed over as its episode ends.
    fn on_trajectory(&mut self, t: &Trajectory);

    /// Draw a batch of up to `n` samples; `None` while the buffer is too empty to train on.
    fn sample(&mut self, n: usize, rng: &mut TrainRng) -> Option<ExperienceBatch>;

    /// Diagnostics logged as extra `metrics.csv` columns every iteration (buffer fill, samples drawn,
    /// imitate/avoid fractions, …). The names must not change during a run: they form the CSV header.
    fn metrics(&self) -> Vec<(&'static str, f64)> {
        Vec::new()
    }

    /// Whether [`ExperienceModule::loss`] needs the critic's values of the batch (SIL does).
    fn needs_values(&self) -> bool {
        false
    }

    /// Loss and gradients for `batch`, given the actor means (`n × 2`), the shared log-std and, when
    /// [`ExperienceModule::needs_values`], the critic values (`n`). May update priorities.
    fn loss(
        &mut self,
        batch: &ExperienceBatch,
        mean: ArrayView2<'_, f32>,
        log_std: [f32; 2],
        values: Option<ArrayView1<'_, f32>>,
    ) -> ModuleLoss;

    /// Add this module's buffer and counters to the experience file ([`super::experience_state`]) that lets
    /// `--resume` continue bit-for-bit. A module that keeps nothing between calls keeps the default.
    fn save_state<'a>(&'a self, _w: &mut StateWriter<'a>) {}

    /// Restore what [`ExperienceModule::save_state`] wrote, into a module built from the same config.
    fn load_state(&mut self, _r: &mut StateReader) -> Result<(), String> {
        Ok(())
    }

    /// Number of samples currently stored (logged).
    fn len(&self) -> usize;

    /// True when nothing is stored.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
}
