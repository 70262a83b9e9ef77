//! Experiment configuration: one TOML file per experiment under `configs/`, hyper-parameters named as in the
//! paper (Section IV-A) with the paper's values where it gives them, and `--set key=value` overrides.
//!
//! Unknown keys are rejected so a typo in a config cannot silently fall back to a default.

use std::path::Path;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::nn::Activation;
use crate::sim::{Scenario, SimConfig};

/// Config loading errors.
#[derive(Debug, Error)]
pub enum ConfigError {
    /// File could not be read.
    #[error("cannot read config {path}: {source}")]
    Io {
        /// File.
        path: String,
        /// OS error.
        source: std::io::Error,
    },
    /// Not valid TOML / wrong keys or types.
    #[error("config {path}: {message}")]
    Parse {
        /// File (or `--set`).
        path: String,
        /// Parser message, naming the offending key.
        message: String,
    },
    /// A `--set` argument without `=`.
    #[error("--set expects key=value (e.g. --set lr=1e-4 or --set sim.horizon=500), got {0:?}")]
    BadOverride(String),
    /// Semantically invalid values.
    #[error("invalid config: {0}")]
    Invalid(String),
}

/// When the experience buffers are written beside the checkpoint (`TrainConfig::save_experience`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SaveExperience {
    /// Never: a resumed run refills its buffers from empty.
    Never,
    /// At the end of the run and on Ctrl-C.
    Exit,
    /// At every checkpoint too.
    Checkpoint,
}

/// All trainer hyper-parameters. Field names are the config keys.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// Scenario trained on (`static`, `dynamic`, `static-noh`, `dynamic-noh`).
    pub scenario: Scenario,
    /// Run seed (networks, sampling, and the simulator's episode seeds).
    pub seed: u64,
    /// Total environment steps (paper: 1.2×10⁸).
    pub total_steps: u64,
    /// Parallel environments (paper: 600).
    pub num_envs: usize,
    /// Steps per environment per rollout (not given by the paper; 200 gives 1.2×10⁵ samples per update).
    pub rollout_len: usize,
    /// Discount γ (paper: 0.99).
    pub gamma: f32,
    /// GAE λ (paper: 0.95).
    pub gae_lambda: f32,
    /// PPO minibatch size (paper: 6×10⁴).
    pub minibatch_size: usize,
    /// Passes over the rollout per update.
    pub epochs: usize,
    /// PPO clip range ε.
    pub clip_eps: f32,
    /// Entropy bonus coefficient (the S(θ) term of Eq. 9).
    pub ent_coef: f64,
    /// Critic loss coefficient (Eq. 10).
    pub vf_coef: f64,
    /// Rewards are multiplied by this before GAE (the paper is silent; the Section III-A terminal rewards of
    /// ±hundreds make the critic's targets large, and scaling them keeps the value loss and its gradient in a
    /// range Adam and the gradient clip handle well). Episode returns in logs are unscaled.
    pub reward_scale: f32,
    /// Adam learning rate.
    pub lr: f32,
    /// Linearly anneal the learning rate to 0 over `total_steps`.
    pub anneal_lr: bool,
    /// Adam ε (CleanRL: 1e-5).
    pub adam_eps: f32,
    /// Global gradient-norm clip.
    pub max_grad_norm: f64,
    /// Normalise advantages per minibatch.
    pub norm_adv: bool,
    /// Hidden layer widths of actor and critic (paper: [256, 256, 128]).
    pub hidden: Vec<usize>,
    /// Hidden activation.
    pub activation: Activation,
    /// Initial log standard deviation of the Gaussian policy.
    pub init_log_std: f32,
    /// Scheduled exploration noise (not in the paper, which learns log σ; unset: learned). When set, log σ is
    /// not trained: it moves linearly from `init_log_std` at step 0 to this at `total_steps`
    /// ([`TrainConfig::log_std_at`]), so the sampled policy that PPO improves approaches the Gaussian mean that
    /// the robot runs.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub final_log_std: Option<f32>,
    /// Normalised observations are clipped to ±this.
    pub obs_clip: f32,
    /// Episodes in the rolling window of success/collision rates and mean return.
    pub stats_window: usize,
    /// Checkpoint every this many iterations (0: only at the end / on Ctrl-C).
    pub checkpoint_every: u64,
    /// When the PSIL/FAL/SIL buffers are saved beside the checkpoint (`experience.safetensors`), so that
    /// `--resume` continues bit-for-bit: `exit` (default: at the end and on Ctrl-C), `checkpoint` (also at every
    /// checkpoint, so a crash loses nothing either; each save writes the whole buffers, ≈ 192 bytes a sample)
    /// or `never` (a resumed run refills them from empty).
    pub save_experience: SaveExperience,
    /// Evaluate the mean (deterministic) policy, the one the robot runs, every this many iterations and at the
    /// end, on `eval_episodes` fixed episodes of the run's scenario at full Table I density (0: never). The
    /// training success rate is the sampled policy's on the curriculum's current maps, which can be far from
    /// it (results/FINDINGS.md §4). Logged as `eval_*` columns of metrics.csv and drawn dashed in curves.svg.
    pub eval_every: u64,
    /// Episodes of each periodic evaluation (100 take about half a second).
    pub eval_episodes: usize,
    /// Episode-set seed of the periodic evaluation: a validation set, kept apart from the seeds the model card
    /// reports (777–779), so choosing a checkpoint by it does not tune on the test episodes.
    pub eval_seed: u64,
    /// λ_PSIL of Eq. 9 (paper: 1; 0 turns PSIL off).
    pub lambda_psil: f64,
    /// λ_FAL of Eq. 9 (paper: 0.1; 0 turns FAL off).
    pub lambda_fal: f64,
    /// PSIL buffer capacity in samples (paper: 2×10⁷).
    pub psil_buffer_size: usize,
    /// Samples drawn from the PSIL buffer per minibatch update (paper: 6×10⁴).
    pub psil_batch_size: usize,
    /// PSIL efficiency weight w_eff (paper: 1).
    pub psil_w_eff: f64,
    /// PSIL smoothness weight w_smooth (paper: 0.5).
    pub psil_w_smooth: f64,
    /// PSIL priority exponent α (PER style).
    pub psil_alpha: f64,
    /// FAL buffer capacity in samples (paper: 2×10⁷).
    pub fal_buffer_size: usize,
    /// Samples drawn from the FAL buffer per minibatch update (paper: 6×10⁴).
    pub fal_batch_size: usize,
    /// FAL segment length (paper Section IV-C: 10 was chosen; Table IV sweeps 5/10/15/20).
    pub fal_segment_len: usize,
    /// SIL loss coefficient (0: off).
    pub sil_coef: f64,
    /// SIL critic-term coefficient β.
    pub sil_value_coef: f64,
    /// SIL buffer capacity in samples.
    pub sil_buffer_size: usize,
    /// PSIL η of Eq. 7 (numerical stability of the smoothness term).
    pub psil_eta: f64,
    /// PSIL importance-sampling exponent β at the start, annealed linearly to 1 over `total_steps` (PER).
    pub psil_beta0: f64,
    /// FAL avoid-term guard: clamp `log π` of avoided actions at `fal_logp_floor` (docs/fal_psil.md).
    pub fal_guard: bool,
    /// The floor of the FAL guard.
    pub fal_logp_floor: f64,
    /// FAL's gradient reaches the policy mean only, not log σ (`rl::fal` module docs). Off by default, as in the
    /// paper, whose Eq. 6 differentiates `log π` in full.
    pub fal_detach_std: bool,
    /// PSIL's gradient reaches the policy mean only, not log σ (`rl::psil` module docs). Off by default, as in
    /// the paper, whose Eq. 8 differentiates `log π` in full.
    pub psil_detach_std: bool,
    /// Samples drawn from the SIL buffer per minibatch update.
    pub sil_batch_size: usize,
    /// Obstacle-density curriculum (not in the paper; 0 = off, the paper's setting): new episodes are generated
    /// at density level `curriculum_start`, rising linearly to 1 (the full Table I world) over this many env
    /// steps, in steps of 0.05 ([`TrainConfig::curriculum_level`], `SimConfig::at_density`).
    pub curriculum_steps: u64,
    /// Density level at step 0 when `curriculum_steps > 0` (0: empty map).
    pub curriculum_start: f32,
    /// Warm start (fine-tuning, not in the paper): a new run takes the actor, the critic and the observation
    /// normaliser from this `dfps-nav train` checkpoint (a path relative to the working directory), whose
    /// network sizes and observation contract must match this config, except that `sim.contract.drag` and
    /// `sim.contract.agent_radius` may differ and `sim.contract.scan_history` may be larger (the older LiDAR
    /// frames enter with zero weights, so the policy starts out exactly the checkpoint's). Everything else starts fresh: log σ from
    /// `init_log_std` (or the checkpoint's with `keep_log_std`), the optimiser, the counters, the lr schedule and the PSIL/FAL buffers. A resumed
    /// run does not apply it again. Unset: networks start from random weights.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub init_from: Option<std::path::PathBuf>,
    /// With `init_from`: keep the checkpoint's log σ instead of starting from `init_log_std`, so the warm
    /// start explores as the checkpoint's run did.
    pub keep_log_std: bool,
    /// Export the policy with the symmetrised actor (`PolicyModel::symmetric`, not in the paper): the robot's
    /// deterministic action averages the actor over the square's 8 symmetries. Training itself is unchanged;
    /// the periodic evaluation scores the symmetrised policy.
    pub symmetric_actor: bool,
    /// Augment the PSIL/FAL/SIL batches with the square's 8 symmetries (not in the paper): each stored sample is
    /// seen under a random rotation/reflection of the map (`rl::ppo::augment_by_symmetry`). PPO's rollout
    /// samples are not transformed (its ratio would be wrong for them).
    pub symmetry_augment: bool,
    /// Simulator settings (defaults: paper Table I).
    pub sim: SimConfig,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            scenario: Scenario::Static,
            seed: 1,
            total_steps: 120_000_000,
            num_envs: 600,
            rollout_len: 200,
            gamma: 0.99,
            gae_lambda: 0.95,
            minibatch_size: 60_000,
            epochs: 4,
            clip_eps: 0.2,
            ent_coef: 0.0,
            vf_coef: 0.5,
            reward_scale: 1.0,
            lr: 3e-4,
            anneal_lr: true,
            adam_eps: 1e-5,
            max_grad_norm: 0.5,
            norm_adv: true,
            hidden: vec![256, 256, 128],
            activation: Activation::Tanh,
            init_log_std: 0.0,
            final_log_std: None,
            keep_log_std: false,
            symmetric_actor: false,
            symmetry_augment: false,
            obs_clip: 10.0,
            stats_window: 500,
            checkpoint_every: 10,
            save_experience: SaveExperience::Exit,
            eval_every: 20,
            eval_episodes: 100,
            eval_seed: 1000,
            lambda_psil: 0.0,
            lambda_fal: 0.0,
            psil_buffer_size: 20_000_000,
            psil_batch_size: 60_000,
            psil_w_eff: 1.0,
            psil_w_smooth: 0.5,
            psil_alpha: 0.6,
            fal_buffer_size: 20_000_000,
            fal_batch_size: 60_000,
            fal_segment_len: 10,
            sil_coef: 0.0,
            sil_value_coef: 0.01,
            sil_buffer_size: 1_000_000,
            psil_eta: 1e-3,
            psil_beta0: 0.4,
            fal_guard: true,
            fal_logp_floor: -5.0,
            fal_detach_std: false,
            psil_detach_std: false,
            sil_batch_size: 512,
            curriculum_steps: 0,
            curriculum_start: 0.0,
            init_from: None,
            sim: SimConfig::default(),
        }
    }
}

impl TrainConfig {
    /// Curriculum density level for episodes starting after `env_steps` steps: 1 when the curriculum is off,
    /// else `start + (1 − start)·t/curriculum_steps` clamped to 1 and rounded down to a multiple of 0.05, so
    /// the world changes in 20 visible stages rather than every iteration.
    pub fn curriculum_level(&self, env_steps: u64) -> f32 {
        if self.curriculum_steps == 0 {
            return 1.0;
        }
        let start = self.curriculum_start.clamp(0.0, 1.0) as f64;
        let frac = (env_steps as f64 / self.curriculum_steps as f64).min(1.0);
        let raw = start + (1.0 - start) * frac;
        ((raw * 20.0 + 1e-9).floor() / 20.0) as f32
    }

    /// Load `path` and apply `--set` overrides (`key=value`, dotted keys for nested tables, value parsed as
    /// TOML and otherwise taken as a string).
    pub fn load(path: &Path, overrides: &[String]) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path)
            .map_err(|source| ConfigError::Io { path: path.display().to_string(), source })?;
        Self::from_toml_str(&text, overrides, &path.display().to_string())
    }

    /// Parse TOML text and apply overrides (`origin` names the source in errors).
    pub fn from_toml_str(text: &str, overrides: &[String], origin: &str) -> Result<Self, ConfigError> {
        Self::from_table(toml_with_overrides(text, overrides, origin)?, origin)
    }

    /// A config an earlier build stored (a checkpoint's): keys that have moved since are moved
    /// ([`migrate_moved_keys`]), so old runs still resume and warm-start.
    pub fn from_stored_toml(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let mut table: toml::Table = text
            .parse()
            .map_err(|e: toml::de::Error| ConfigError::Parse { path: origin.into(), message: e.to_string() })?;
        migrate_moved_keys(&mut table);
        Self::from_table(table, origin)
    }

    fn from_table(table: toml::Table, origin: &str) -> Result<Self, ConfigError> {
        let cfg: TrainConfig = table
            .try_into()
            .map_err(|e: toml::de::Error| ConfigError::Parse { path: origin.into(), message: e.to_string() })?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// The config as TOML text (stored in checkpoints and model metadata).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_default()
    }

    /// Check values that would make training meaningless or crash.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |m: String| Err(ConfigError::Invalid(m));
        if self.num_envs == 0 || self.rollout_len == 0 {
            return bad("num_envs and rollout_len must be ≥ 1".into());
        }
        if self.minibatch_size == 0 || self.epochs == 0 {
            return bad("minibatch_size and epochs must be ≥ 1".into());
        }
        if self.eval_every > 0 && self.eval_episodes == 0 {
            return bad(
                "eval_episodes must be ≥ 1 when eval_every > 0 (eval_every = 0 turns the evaluation off)".into()
            );
        }
        if !(0.0..1.0).contains(&self.gamma) || !(0.0..=1.0).contains(&self.gae_lambda) {
            return bad(format!(
                "gamma must be in [0,1) and gae_lambda in [0,1], got {} and {}",
                self.gamma, self.gae_lambda
            ));
        }
        if self.clip_eps <= 0.0 || self.lr <= 0.0 {
            return bad("clip_eps and lr must be > 0".into());
        }
        if !self.init_log_std.is_finite() || self.final_log_std.is_some_and(|v| !v.is_finite()) {
            return bad("init_log_std and final_log_std must be finite".into());
        }
        if (self.symmetric_actor || self.symmetry_augment) && !self.sim.contract.supports_symmetry() {
            return bad(format!(
                "symmetric_actor and symmetry_augment need sim.contract.n_beams divisible by 4, got {}",
                self.sim.contract.n_beams
            ));
        }
        if self.keep_log_std && self.final_log_std.is_some() {
            return bad("keep_log_std keeps the init_from checkpoint's log σ: leave final_log_std unset (a σ \
                 schedule would override it)"
                .into());
        }
        if self.hidden.is_empty() || self.hidden.contains(&0) {
            return bad("hidden must list at least one non-zero layer width".into());
        }
        // The simulator checks its own settings too, but only once the environments are being built.
        self.sim.validate().map_err(|m| ConfigError::Invalid(format!("sim: {m}")))?;
        Ok(())
    }

    /// The scheduled log σ for an iteration starting after `env_steps` steps (`None`: log σ is learned).
    pub fn log_std_at(&self, env_steps: u64) -> Option<f32> {
        let end = self.final_log_std?;
        let t = (env_steps as f64 / self.total_steps.max(1) as f64).clamp(0.0, 1.0) as f32;
        Some(self.init_log_std + (end - self.init_log_std) * t)
    }

    /// Samples per rollout (`num_envs × rollout_len`).
    pub fn batch_size(&self) -> usize {
        self.num_envs * self.rollout_len
    }

    /// The experience modules this config switches on, in the order the trainer applies them, each with its
    /// buffer capacity and batch size: PSIL when `lambda_psil > 0`, FAL when `lambda_fal > 0`, SIL when
    /// `sil_coef > 0`. The one place that decides it, for the modules themselves
    /// (`rl::psil::experience_modules`) and for the memory they will take (`rl::memory`).
    pub fn experience_modules_on(&self) -> Vec<ExperienceModuleOn> {
        [
            (ExperienceKind::Psil, self.lambda_psil > 0.0, self.psil_buffer_size, self.psil_batch_size),
            (ExperienceKind::Fal, self.lambda_fal > 0.0, self.fal_buffer_size, self.fal_batch_size),
            (ExperienceKind::Sil, self.sil_coef > 0.0, self.sil_buffer_size, self.sil_batch_size),
        ]
        .into_iter()
        .filter(|&(_, on, ..)| on)
        .map(|(kind, _, buffer_size, batch_size)| ExperienceModuleOn { kind, buffer_size, batch_size })
        .collect()
    }
}

/// The experience modules of Eq. 9, and SIL (the PPO+SIL baseline).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExperienceKind {
    /// Prioritized self-imitation (Eq. 7–8).
    Psil,
    /// Failure-aversion learning (Eq. 3–6).
    Fal,
    /// Self-imitation learning.
    Sil,
}

/// One module a config switches on ([`TrainConfig::experience_modules_on`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ExperienceModuleOn {
    /// Which module.
    pub kind: ExperienceKind,
    /// Its buffer capacity, samples.
    pub buffer_size: usize,
    /// Samples it draws per minibatch update.
    pub batch_size: usize,
}

/// Parse TOML `text` and apply `--set` overrides (`key=value`, dotted keys for nested tables, the value parsed
/// as TOML and otherwise taken as a string): the config loading of `train` and `distill`.
pub fn toml_with_overrides(text: &str, overrides: &[String], origin: &str) -> Result<toml::Table, ConfigError> {
    let mut table: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| ConfigError::Parse { path: origin.into(), message: e.to_string() })?;
    for o in overrides {
        let (k, v) = o.split_once('=').ok_or_else(|| ConfigError::BadOverride(o.clone()))?;
        let value: toml::Value = match format!("x = {v}").parse::<toml::Table>() {
            Ok(mut t) => t.remove("x").unwrap_or(toml::Value::String(v.into())),
            Err(_) => toml::Value::String(v.into()),
        };
        let mut cur = &mut table;
        let parts: Vec<&str> = k.trim().split('.').collect();
        for p in &parts[..parts.len() - 1] {
            cur = cur
                .entry(p.to_string())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()))
                .as_table_mut()
                .ok_or_else(|| ConfigError::Invalid(format!("--set {k}: `{p}` is not a table")))?;
        }
        cur.insert(parts[parts.len() - 1].to_string(), value);
    }
    if let Some(sim) = table.get("sim").and_then(toml::Value::as_table) {
        refuse_moved_sim_keys(sim, "sim.").map_err(|m| ConfigError::Invalid(format!("{origin}: {m}")))?;
    }
    Ok(table)
}

/// Refuse a simulator table (`[sim]` of a training or distillation config, keys prefixed `prefix`, or a
/// `--sim-config` file) that sets a key which has moved: `agent_radius` is the observation contract's now,
/// so that the model file records it and the node can check it.
pub fn refuse_moved_sim_keys(sim: &toml::Table, prefix: &str) -> Result<(), String> {
    if sim.contains_key("agent_radius") {
        let set = if prefix.is_empty() { "" } else { ", or `--set sim.contract.agent_radius=…`" };
        return Err(format!(
            "`{prefix}agent_radius` has moved into the observation contract, which the model file records: write \
             `{prefix}contract.agent_radius` instead (`agent_radius = …` under `[{prefix}contract]`{set})"
        ));
    }
    Ok(())
}

/// Move keys of a config written before they moved (a checkpoint's stored config) to where they are now:
/// `sim.agent_radius` becomes `sim.contract.agent_radius` (every such run trained Table I's 5 cm disc).
pub fn migrate_moved_keys(table: &mut toml::Table) {
    let Some(sim) = table.get_mut("sim").and_then(toml::Value::as_table_mut) else { return };
    let Some(r) = sim.remove("agent_radius") else { return };
    let contract = sim.entry("contract").or_insert_with(|| toml::Value::Table(toml::Table::new()));
    if let Some(c) = contract.as_table_mut() {
        c.entry("agent_radius").or_insert(r);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn curriculum_level_ramps_in_twentieths_and_is_off_by_default() {
        assert_eq!(TrainConfig::default().curriculum_level(0), 1.0, "off: the paper's world from step 0");
        let c = TrainConfig { curriculum_steps: 1000, curriculum_start: 0.0, ..Default::default() };
        let levels: Vec<f32> = [0, 49, 50, 500, 579, 999, 1000, 5000].iter().map(|&t| c.curriculum_level(t)).collect();
        assert_eq!(levels, vec![0.0, 0.0, 0.05, 0.5, 0.55, 0.95, 1.0, 1.0]);
        let c = TrainConfig { curriculum_steps: 1000, curriculum_start: 0.5, ..Default::default() };
        assert_eq!((c.curriculum_level(0), c.curriculum_level(500), c.curriculum_level(1000)), (0.5, 0.75, 1.0));
    }

    #[test]
    fn overrides_apply_and_typos_are_rejected() {
        let c =
            TrainConfig::from_toml_str("lr = 1e-3\nepochs = 2\n", &["epochs=7".into(), "hidden=[32, 32]".into()], "t")
                .unwrap();
        assert_eq!((c.lr, c.epochs, c.hidden.clone()), (1e-3, 7, vec![32, 32]));
        assert_eq!(c.gamma, 0.99);
        let e = TrainConfig::from_toml_str("lerning_rate = 1\n", &[], "t").unwrap_err().to_string();
        assert!(e.contains("lerning_rate"), "{e}");
        assert!(matches!(TrainConfig::from_toml_str("", &["epochs".into()], "t"), Err(ConfigError::BadOverride(_))));
        assert!(matches!(TrainConfig::from_toml_str("gamma = 1.5", &[], "t"), Err(ConfigError::Invalid(_))));
    }

    #[test]
    fn the_agent_radius_is_the_contracts_and_the_old_key_is_refused_or_migrated() {
        let c = TrainConfig::from_toml_str("", &["sim.contract.agent_radius=0.1".into()], "t").unwrap();
        assert_eq!(c.sim.agent_radius(), 0.1);
        let e = TrainConfig::from_toml_str("[sim]\nagent_radius = 0.1\n", &[], "t").unwrap_err().to_string();
        assert!(e.contains("`sim.contract.agent_radius`") && e.contains("--set sim.contract.agent_radius="), "{e}");
        let e = TrainConfig::from_toml_str("", &["sim.agent_radius=0.1".into()], "t").unwrap_err().to_string();
        assert!(e.contains("has moved into the observation contract"), "{e}");
        // A checkpoint stored before the move resumes as the 5 cm disc it trained.
        let old = "[sim]\nagent_radius = 0.05000000074505806\n[sim.contract]\nv_max = 0.5\n";
        assert_eq!(TrainConfig::from_stored_toml(old, "ck").unwrap(), TrainConfig::default());
        let old = "[sim]\nagent_radius = 0.2\n";
        assert_eq!(TrainConfig::from_stored_toml(old, "ck").unwrap().sim.contract.agent_radius, 0.2);
    }

    #[test]
    fn roundtrips_through_toml() {
        let c = TrainConfig::default();
        let back = TrainConfig::from_toml_str(&c.to_toml(), &[], "t").unwrap();
        assert_eq!(c, back);
    }
}
