//! Training checkpoints: everything needed to continue a run bit-for-bit — both networks, log-std, Adam
//! moments and step, the normaliser (f64), the RNG, step counters, episode statistics, and for every
//! environment its current episode index plus the actions of its ongoing trajectory (the episode is replayed
//! on resume, see `rollout::Collector::restore`). One safetensors file, written atomically.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use ndarray::{Array1, Array2};
use safetensors::SafeTensors;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::experience::TrainRng;
use super::normalizer::RunningNorm;
use super::ppo::Agent;
use super::rollout::EpisodeSummary;
use crate::model::{atomic_write, read_tensor, TensorWriter};
use crate::nn::{Layer, Mlp};
use crate::sim::Outcome;

/// Checkpoint errors.
#[derive(Debug, Error)]
pub enum CheckpointError {
    /// File system error.
    #[error("checkpoint {path}: {source}")]
    Io {
        /// File.
        path: PathBuf,
        /// OS error.
        source: std::io::Error,
    },
    /// Corrupt or incompatible file.
    #[error(
        "checkpoint {path} is unusable: {reason}; start a fresh run (without --resume) or point --out at the right run"
    )]
    Invalid {
        /// File.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
}

/// Scalar and small state, stored as JSON in the safetensors metadata (serde_json's `float_roundtrip` makes
/// f64 values round-trip exactly; the resume test checks it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckpointMeta {
    /// Config TOML of the run.
    pub config: String,
    /// Completed iterations.
    pub iteration: u64,
    /// Environment steps taken.
    pub env_steps: u64,
    /// Wall-clock seconds trained so far (over all sessions).
    pub wall_s: f64,
    /// RNG state.
    pub rng: TrainRng,
    /// Adam step count, learning rate and hyper-parameters.
    pub adam_t: u64,
    /// Adam learning rate at save time.
    pub adam_lr: f32,
    /// Normaliser.
    pub norm: RunningNorm,
    /// Rolling episode window `(outcome, return, steps)`.
    pub recent: Vec<(Outcome, f32, u32)>,
    /// Episodes finished.
    pub episodes_total: u64,
    /// Current episode index per environment.
    pub env_episode: Vec<u64>,
    /// Curriculum density level each environment's current episode was generated at (absent in checkpoints
    /// written before the curriculum existed: all 1).
    #[serde(default)]
    pub env_level: Vec<f32>,
    /// Steps of each environment's ongoing trajectory (rows of `traj.actions`).
    pub traj_len: Vec<usize>,
    /// Actor/critic widths.
    pub actor_sizes: Vec<usize>,
    /// Critic widths.
    pub critic_sizes: Vec<usize>,
    /// Activation name.
    pub activation: String,
    /// The best periodic evaluation so far (the one `best_policy.safetensors` holds); absent before the first
    /// and in checkpoints from before `eval_every`.
    #[serde(default)]
    pub best_eval: Option<BestEval>,
}

/// A periodic evaluation of the mean policy, as kept for `best_policy.safetensors`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BestEval {
    /// Iteration it was taken at.
    pub iteration: u64,
    /// Env steps then.
    pub env_steps: u64,
    /// Success rate on the validation episodes.
    pub sr: f64,
    /// Collision rate on them.
    pub cr: f64,
}

impl BestEval {
    /// Whether `self` beats `other`: higher success, then fewer collisions; a tie keeps the earlier one.
    pub fn beats(&self, other: &BestEval) -> bool {
        self.sr > other.sr || (self.sr == other.sr && self.cr < other.cr)
    }
}

/// All trainer state that a checkpoint restores.
#[derive(Debug, Clone, PartialEq)]
pub struct Checkpoint {
    /// Networks and optimiser.
    pub agent: Agent,
    /// Small state.
    pub meta: CheckpointMeta,
    /// Concatenated ongoing-trajectory actions of all envs (`Σ traj_len × 2`).
    pub traj_actions: Vec<f32>,
}

fn mlp_tensors(t: &mut TensorWriter, prefix: &str, m: &Mlp) {
    for (i, l) in m.layers.iter().enumerate() {
        t.add(format!("{prefix}.{i}.weight"), vec![l.inputs(), l.outputs()], l.w.as_slice().expect("standard"));
        t.add(format!("{prefix}.{i}.bias"), vec![l.outputs()], l.b.as_slice().expect("standard"));
    }
}

fn read_mlp(st: &SafeTensors<'_>, prefix: &str, sizes: &[usize], act: crate::nn::Activation) -> Result<Mlp, String> {
    let mut layers = Vec::new();
    for i in 0..sizes.len().saturating_sub(1) {
        let w = read_tensor(st, &format!("{prefix}.{i}.weight"), &[sizes[i], sizes[i + 1]])?;
        let b = read_tensor(st, &format!("{prefix}.{i}.bias"), &[sizes[i + 1]])?;
        layers.push(Layer {
            w: Array2::from_shape_vec((sizes[i], sizes[i + 1]), w).expect("shape"),
            b: Array1::from_vec(b),
        });
    }
    Ok(Mlp { layers, activation: act })
}

impl Checkpoint {
    /// Write atomically to `path`.
    pub fn save(&self, path: &Path) -> Result<(), CheckpointError> {
        let mut t = TensorWriter::default();
        mlp_tensors(&mut t, "actor", &self.agent.actor);
        mlp_tensors(&mut t, "critic", &self.agent.critic);
        t.add("log_std".into(), vec![2], &self.agent.log_std);
        for (k, (m, v)) in self.agent.adam.m.iter().zip(&self.agent.adam.v).enumerate() {
            t.add(format!("adam.m.{k}"), vec![m.len()], m);
            t.add(format!("adam.v.{k}"), vec![v.len()], v);
        }
        t.add("traj.actions".into(), vec![self.traj_actions.len() / 2, 2], &self.traj_actions);
        let json = serde_json::to_string(&self.meta)
            .map_err(|e| CheckpointError::Invalid { path: path.into(), reason: e.to_string() })?;
        let mut meta = HashMap::new();
        meta.insert("format".to_string(), crate::model::CHECKPOINT_FORMAT.to_string());
        meta.insert("state".to_string(), json);
        let bytes = t.serialize(meta).map_err(|reason| CheckpointError::Invalid { path: path.into(), reason })?;
        atomic_write(path, &bytes).map_err(|source| CheckpointError::Io { path: path.into(), source })
    }

    /// Read a checkpoint written by [`Checkpoint::save`].
    pub fn load(path: &Path) -> Result<Self, CheckpointError> {
        let invalid = |reason: String| CheckpointError::Invalid { path: path.into(), reason };
        let bytes = std::fs::read(path).map_err(|source| CheckpointError::Io { path: path.into(), source })?;
        let (_, header) = SafeTensors::read_metadata(&bytes).map_err(|e| invalid(e.to_string()))?;
        let st = SafeTensors::deserialize(&bytes).map_err(|e| invalid(e.to_string()))?;
        let md = header.metadata().clone().unwrap_or_default();
        if md.get("format").map(String::as_str) != Some(crate::model::CHECKPOINT_FORMAT) {
            return Err(invalid("not a dfps-nav checkpoint".into()));
        }
        let mut meta: CheckpointMeta = serde_json::from_str(md.get("state").ok_or_else(|| invalid("no state".into()))?)
            .map_err(|e| invalid(e.to_string()))?;
        meta.norm.refresh();
        let act = crate::nn::Activation::parse(&meta.activation).ok_or_else(|| invalid("unknown activation".into()))?;
        let actor = read_mlp(&st, "actor", &meta.actor_sizes, act).map_err(invalid)?;
        let critic = read_mlp(&st, "critic", &meta.critic_sizes, act).map_err(invalid)?;
        let ls = read_tensor(&st, "log_std", &[2]).map_err(invalid)?;
        let mut adam = crate::nn::Adam::new(meta.adam_lr, 0.9, 0.999, 1e-5);
        adam.t = meta.adam_t;
        let n_tensors = actor.layers.len() * 2 + 1 + critic.layers.len() * 2;
        if meta.adam_t > 0 {
            let mut shapes: Vec<usize> = actor.tensors().iter().map(|t| t.len()).collect();
            shapes.push(2);
            shapes.extend(critic.tensors().iter().map(|t| t.len()));
            for (k, &len) in shapes.iter().enumerate().take(n_tensors) {
                adam.m.push(read_tensor(&st, &format!("adam.m.{k}"), &[len]).map_err(invalid)?);
                adam.v.push(read_tensor(&st, &format!("adam.v.{k}"), &[len]).map_err(invalid)?);
            }
        }
        let total: usize = meta.traj_len.iter().sum();
        let traj_actions = read_tensor(&st, "traj.actions", &[total, 2]).map_err(invalid)?;
        Ok(Self { agent: Agent { actor, critic, log_std: [ls[0], ls[1]], adam }, meta, traj_actions })
    }

    /// The training config stored in the checkpoint (the run's own, which a resume continues).
    pub fn config(&self) -> Result<super::config::TrainConfig, super::config::ConfigError> {
        super::config::TrainConfig::from_stored_toml(&self.meta.config, "checkpoint")
    }

    /// The rolling window as summaries.
    pub fn recent(&self) -> impl Iterator<Item = EpisodeSummary> + '_ {
        self.meta.recent.iter().map(|&(outcome, episode_return, steps)| EpisodeSummary {
            outcome,
            episode_return,
            steps,
        })
    }
}
