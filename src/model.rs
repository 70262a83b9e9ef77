//! The exported policy file: actor MLP + observation normaliser + log-std + the observation contract, in one
//! `.safetensors` file that the robot node loads.
//!
//! Why one self-describing file: the node must refuse a policy trained against a different observation
//! layout (beam count, LiDAR range, speed/acceleration limits, control period) instead of silently driving
//! with it, so the contract travels in the metadata and is checked on load. The normaliser statistics are
//! part of the model because the network was trained on normalised inputs.
//!
//! Tensors (all `F32`, row-major): `actor.{i}.weight` (`in × out`), `actor.{i}.bias` (`out`),
//! `obs_norm.mean`, `obs_norm.var` (`obs_dim`), `log_std` (`2`). Metadata keys: see [`keys`].

use std::collections::HashMap;
use std::io::Write;
use std::path::{Path, PathBuf};

use msg_bridge::contract::{ActionSquash, GoalProtocol, ObservationContract, ACT_DIM, CONTRACT_VERSION};
use ndarray::{Array1, Array2};
use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use thiserror::Error;

use crate::nn::{Activation, Layer, Mlp, MlpWork, Scratch};

/// Value of the `format` metadata key.
pub const FORMAT: &str = "dfps-nav-policy";
/// `format` of a trainer checkpoint (`rl::checkpoint`): a safetensors file too, but not loadable as a policy.
pub const CHECKPOINT_FORMAT: &str = "dfps-nav-checkpoint";
/// The policy file a training run directory holds (`dfps-nav train --out DIR` writes `DIR/policy.safetensors`).
pub const RUN_POLICY_FILE: &str = "policy.safetensors";
/// Version of this file layout.
pub const FORMAT_VERSION: u32 = 1;

/// Metadata keys written into every model file.
pub mod keys {
    /// Always [`super::FORMAT`].
    pub const FORMAT: &str = "format";
    /// [`super::FORMAT_VERSION`].
    pub const FORMAT_VERSION: &str = "format_version";
    /// `msg_bridge::contract::CONTRACT_VERSION` at export time.
    pub const CONTRACT_VERSION: &str = "contract_version";
    /// Number of LiDAR beams.
    pub const N_BEAMS: &str = "n_beams";
    /// LiDAR range (m).
    pub const LIDAR_RANGE: &str = "lidar_range";
    /// Speed limit (m/s).
    pub const V_MAX: &str = "v_max";
    /// Acceleration limit (m/s²).
    pub const A_MAX: &str = "a_max";
    /// Control period (s).
    pub const DT: &str = "dt";
    /// Velocity damping per step; files written before it existed lack the key and were trained with 0.
    pub const DRAG: &str = "drag";
    /// LiDAR frames per observation; files written before it existed lack the key and have 1.
    pub const SCAN_HISTORY: &str = "scan_history";
    /// Observation length.
    pub const OBS_DIM: &str = "obs_dim";
    /// Comma-separated actor widths, e.g. `184,256,256,128,2`.
    pub const LAYER_SIZES: &str = "layer_sizes";
    /// `tanh` or `relu`.
    pub const ACTIVATION: &str = "activation";
    /// Normalised observations are clipped to ±this.
    pub const OBS_CLIP: &str = "obs_clip";
    /// Variance epsilon of the normaliser.
    pub const NORM_EPS: &str = "norm_eps";
    /// The training config (TOML text), for provenance.
    pub const CONFIG: &str = "config";
    /// Environment steps trained.
    pub const ENV_STEPS: &str = "env_steps";
    /// `git rev-parse HEAD` of the trainer, or `unknown`.
    pub const GIT_COMMIT: &str = "git_commit";
    /// `clip` or `tanh` (`msg_bridge::ActionSquash`); files written before it existed lack the key and clip.
    pub const ACTION_SQUASH: &str = "action_squash";
    /// `true`: the deterministic action averages the actor over the square's 8 symmetries
    /// ([`super::PolicyModel::symmetric`]); files written before it existed lack the key and do not.
    pub const SYMMETRIC: &str = "symmetric_actor";
    /// `direct` or `plan` (`msg_bridge::GoalProtocol`): what the observation's goal was in training; files
    /// written before it existed lack the key and were trained on direct goals.
    pub const GOAL_PROTOCOL: &str = "goal_protocol";
    /// The plan protocol's carrot distance, m; files written before it existed lack the key (0.8 m).
    pub const LOOKAHEAD_DISTANCE: &str = "lookahead_distance";
    /// The radius of the disc the policy was trained as, m; files written before it existed lack the key and
    /// were trained as the paper's 0.05 m disc.
    pub const AGENT_RADIUS: &str = "agent_radius";
}

/// Why a model file could not be used. Messages say what to do.
#[derive(Debug, Error)]
pub enum ModelError {
    /// File system error.
    #[error("model file {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// Not a safetensors file at all.
    #[error("model file {path} is not a valid safetensors file ({reason}); export one with `dfps-nav train` or check the path")]
    Format {
        /// The file.
        path: PathBuf,
        /// Parser message.
        reason: String,
    },
    /// A safetensors file, but not a dfps-nav policy or an incompatible one.
    #[error("model file {path}: {reason}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong and what to do.
        reason: String,
    },
    /// The model's contract is not the one the caller provides.
    #[error("model was trained for {model:?} but this robot provides {expected:?}; retrain or export a policy for this contract")]
    ContractMismatch {
        /// Contract in the file.
        model: ObservationContract,
        /// Contract the caller has.
        expected: ObservationContract,
    },
    /// The model was trained as a disc of another radius than the caller's simulated agent.
    #[error(
        "model was trained as a disc of radius {model} m but this simulator's agent has radius {expected} m; evaluate \
         it at its own radius (`agent_radius = {model}` under `[contract]` in the simulator config, or leave \
         --sim-config out to take the model's contract), or train one for {expected} m with \
         `--set sim.contract.agent_radius={expected}`"
    )]
    RadiusMismatch {
        /// The model's `agent_radius`, m.
        model: f32,
        /// The caller's, m.
        expected: f32,
    },
    /// `act` got an observation of the wrong length.
    #[error("observation has {got} values but the model expects {expected} (see msg_bridge::contract)")]
    ObsLen {
        /// Provided length.
        got: usize,
        /// Required length.
        expected: usize,
    },
    /// `act` got a NaN or infinity.
    #[error("observation value {index} is not finite ({value}); sanitise sensor data before calling act")]
    NonFinite {
        /// Index in the observation.
        index: usize,
        /// The bad value.
        value: f32,
    },
}

/// Provenance recorded with a model.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ModelInfo {
    /// Training config text (TOML).
    pub config: String,
    /// Environment steps trained.
    pub env_steps: u64,
    /// Trainer git commit.
    pub git_commit: String,
}

/// A deployable policy: normalise → actor MLP → Gaussian mean (optionally averaged over the square's
/// symmetries) → the contract's squash to ±a_max.
#[derive(Debug, Clone, PartialEq)]
pub struct PolicyModel {
    /// The actor network (`obs_dim → … → 2`).
    pub actor: Mlp,
    /// Running observation mean used in training.
    pub obs_mean: Vec<f32>,
    /// Running observation variance used in training.
    pub obs_var: Vec<f32>,
    /// Normalised inputs are clipped to ±`obs_clip` (CleanRL: 10).
    pub obs_clip: f32,
    /// Normaliser epsilon: `(x − μ)/√(σ² + eps)`.
    pub norm_eps: f32,
    /// State-independent log standard deviation of the Gaussian (not used by `act`, kept for evaluation of
    /// stochastic policies and for resuming from an export).
    pub log_std: [f32; 2],
    /// The observation/action contract the model was trained with.
    pub contract: ObservationContract,
    /// Average the actor's mean over the 8 symmetries of the square map (`msg_bridge::Symmetry`): transform the
    /// observation, run the actor, transform its output back, average. The result commutes exactly with every
    /// symmetry of the world, which removes the position-dependent bias a single network carries at rest; it
    /// costs 8 forward passes per decision (`dfps-nav bench infer`).
    pub symmetric: bool,
    /// Provenance.
    pub info: ModelInfo,
}

/// Reusable buffers for [`PolicyModel::act`], so inference does not allocate.
#[derive(Debug, Clone)]
pub struct ActScratch {
    input: Vec<f32>,
    transformed: Vec<f32>,
    mlp: Scratch,
    /// The 8 transformed, normalised observations of the symmetrised actor, run as one batch (a matrix
    /// product is several times cheaper than 8 vector products).
    batch: Array2<f32>,
    work: MlpWork,
}

impl PolicyModel {
    /// A randomly initialised actor of the paper's size (184 → 256 → 256 → 128 → 2, tanh) with an identity
    /// normaliser: the same inference cost as a trained policy, for benchmarks and tests. `out_scale` scales
    /// the output layer's initialisation (the trainer uses 0.01; 1.0 gives commands that vary with the input).
    pub fn random(seed: u64, out_scale: f32) -> Self {
        use rand::SeedableRng;
        let contract = ObservationContract::default();
        let d = contract.obs_dim();
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(seed);
        Self {
            actor: Mlp::new(&[d, 256, 256, 128, 2], Activation::Tanh, out_scale, &mut rng),
            obs_mean: vec![0.0; d],
            obs_var: vec![1.0; d],
            obs_clip: 10.0,
            norm_eps: 1e-8,
            log_std: [0.0; 2],
            contract,
            symmetric: false,
            info: ModelInfo::default(),
        }
    }

    /// Turn the symmetrised actor ([`PolicyModel::symmetric`]) on or off; on needs a beam count divisible by 4
    /// (a quarter turn must be a whole number of beams).
    pub fn set_symmetric(&mut self, on: bool) -> Result<(), String> {
        if on && !self.contract.supports_symmetry() {
            return Err(format!(
                "the symmetrised actor needs n_beams divisible by 4; this model has {}",
                self.contract.n_beams
            ));
        }
        self.symmetric = on;
        Ok(())
    }

    /// Buffers for [`PolicyModel::act`].
    pub fn scratch(&self) -> ActScratch {
        let d = self.actor.inputs();
        let rows = if self.symmetric { msg_bridge::Symmetry::ALL.len() } else { 0 };
        let mut s = ActScratch {
            input: vec![0.0; d],
            transformed: vec![0.0; d],
            mlp: self.actor.scratch(),
            batch: Array2::zeros((rows, d)),
            work: MlpWork::default(),
        };
        if self.symmetric {
            // Shape the work buffers now, so `act` does not allocate.
            let _ = self.actor.forward(s.batch.view(), &mut s.work);
        }
        s
    }

    /// Deterministic action (the Gaussian mean through the contract's squash, within ±a_max per axis) for one
    /// raw observation laid out as in `msg_bridge::contract`. Allocation-free; rejects wrong lengths and
    /// non-finite values.
    pub fn act(&self, obs: &[f32], scratch: &mut ActScratch) -> Result<[f32; 2], ModelError> {
        let m = self.mean(obs, scratch)?;
        Ok(self.contract.squash(m))
    }

    /// [`PolicyModel::act`] with the plain actor even when the model is [`symmetric`](Self::symmetric): one
    /// forward pass instead of 8. The node's `local_plan` preview uses it past its first step.
    pub fn act_plain(&self, obs: &[f32], scratch: &mut ActScratch) -> Result<[f32; 2], ModelError> {
        self.check_observation(obs)?;
        let m = self.raw_mean(obs, &mut scratch.input, &mut scratch.mlp);
        Ok(self.contract.squash(m))
    }

    /// A sample of the Gaussian policy, `mean + σ·z` for standard-normal `z`, clipped like [`PolicyModel::act`]:
    /// the actions the trainer explores with. Used by the planner's stall escape (`planner::escape`) and by
    /// `dfps-nav eval --stochastic`; everywhere else the node and the reported evaluations use
    /// [`PolicyModel::act`].
    pub fn act_sampled(&self, obs: &[f32], scratch: &mut ActScratch, z: [f32; 2]) -> Result<[f32; 2], ModelError> {
        let m = self.mean(obs, scratch)?;
        let s = |i: usize| m[i] + self.log_std[i].exp() * z[i];
        Ok(self.contract.squash([s(0), s(1)]))
    }

    /// The Gaussian mean for one raw observation: the actor's raw output, or with [`symmetric`](Self::symmetric)
    /// its average over the 8 symmetries of the square.
    pub fn mean(&self, obs: &[f32], scratch: &mut ActScratch) -> Result<[f32; 2], ModelError> {
        self.check_observation(obs)?;
        if !self.symmetric {
            return Ok(self.raw_mean(obs, &mut scratch.input, &mut scratch.mlp));
        }
        let ActScratch { transformed, batch, work, .. } = scratch;
        for (g, mut row) in msg_bridge::Symmetry::ALL.into_iter().zip(batch.rows_mut()) {
            self.contract.transform_observation(g, obs, transformed);
            self.normalize_into(transformed, row.as_slice_mut().expect("standard layout"));
        }
        let out = self.actor.forward(batch.view(), work);
        let mut sum = [0.0f32; 2];
        for (g, m) in msg_bridge::Symmetry::ALL.into_iter().zip(out.rows()) {
            let m = g.invert([m[0], m[1]]);
            sum = [sum[0] + m[0], sum[1] + m[1]];
        }
        let n = msg_bridge::Symmetry::ALL.len() as f32;
        Ok([sum[0] / n, sum[1] / n])
    }

    /// Reject an observation of the wrong length or with a non-finite value.
    fn check_observation(&self, obs: &[f32]) -> Result<(), ModelError> {
        let d = self.actor.inputs();
        if obs.len() != d {
            return Err(ModelError::ObsLen { got: obs.len(), expected: d });
        }
        if let Some((i, &x)) = obs.iter().enumerate().find(|(_, x)| !x.is_finite()) {
            return Err(ModelError::NonFinite { index: i, value: x });
        }
        Ok(())
    }

    /// The normaliser: `clip((x − mean)/√(var + eps), ±obs_clip)`.
    pub(crate) fn normalize_into(&self, obs: &[f32], out: &mut [f32]) {
        for (dst, (&x, (&m, &v))) in out.iter_mut().zip(obs.iter().zip(self.obs_mean.iter().zip(&self.obs_var))) {
            *dst = ((x - m) / (v + self.norm_eps).sqrt()).clamp(-self.obs_clip, self.obs_clip);
        }
    }

    /// Normalise a checked raw observation into `input` and run the actor once.
    fn raw_mean(&self, obs: &[f32], input: &mut [f32], mlp: &mut Scratch) -> [f32; 2] {
        self.normalize_into(obs, input);
        let out = self.actor.forward_one(input, mlp);
        [out[0], out[1]]
    }

    /// Error unless this model was trained for `expected`.
    /// The action squash is the model's own (the world does not depend on it), so it is not compared; nor is
    /// the goal protocol, which a caller may change on purpose (see [`goal_protocol_warning`](Self::goal_protocol_warning)).
    pub fn check_contract(&self, expected: &ObservationContract) -> Result<(), ModelError> {
        let expected = ObservationContract {
            action_squash: self.contract.action_squash,
            goal: self.contract.goal,
            lookahead_distance: self.contract.lookahead_distance,
            ..*expected
        };
        if self.contract.agent_radius != expected.agent_radius
            && self.contract == (ObservationContract { agent_radius: self.contract.agent_radius, ..expected })
        {
            return Err(ModelError::RadiusMismatch {
                model: self.contract.agent_radius,
                expected: expected.agent_radius,
            });
        }
        if self.contract != expected {
            return Err(ModelError::ContractMismatch { model: self.contract, expected });
        }
        Ok(())
    }

    /// A warning when the policy is fed goals other than those it was trained on: the protocol `goal`, or
    /// under the plan protocol a carrot `lookahead_distance` m ahead instead of the trained distance. `None`
    /// when they match. The caller logs it and goes on: a user may evaluate across protocols on purpose.
    pub fn goal_protocol_warning(&self, goal: GoalProtocol, lookahead_distance: f32) -> Option<String> {
        let trained = (self.contract.goal, self.contract.lookahead_distance);
        if goal != trained.0 {
            return Some(format!(
                "this model was trained with goal protocol `{}` but is fed `{goal}` goals, so its model card's figures do \
                 not apply; use a model trained for `{goal}` goals (`dfps-nav eval --goal {}` measures this one as trained)",
                trained.0, trained.0
            ));
        }
        if goal == GoalProtocol::Plan && (lookahead_distance - trained.1).abs() > 1e-3 {
            return Some(format!(
                "this model was trained with the carrot {} m along the plan, but lookahead_distance is {lookahead_distance} \
                 m; set lookahead_distance to {} to feed it what it was trained on",
                trained.1, trained.1
            ));
        }
        None
    }

    /// Write the model atomically (temp file, fsync, rename).
    pub fn save(&self, path: &Path) -> Result<(), ModelError> {
        let mut t = TensorWriter::default();
        for (i, l) in self.actor.layers.iter().enumerate() {
            t.add(format!("actor.{i}.weight"), vec![l.inputs(), l.outputs()], l.w.as_slice().expect("standard"));
            t.add(format!("actor.{i}.bias"), vec![l.outputs()], l.b.as_slice().expect("standard"));
        }
        t.add("obs_norm.mean".into(), vec![self.obs_mean.len()], &self.obs_mean);
        t.add("obs_norm.var".into(), vec![self.obs_var.len()], &self.obs_var);
        t.add("log_std".into(), vec![ACT_DIM], &self.log_std);
        let c = &self.contract;
        let sizes = self.actor.sizes().iter().map(|s| s.to_string()).collect::<Vec<_>>().join(",");
        let meta: HashMap<String, String> = [
            (keys::FORMAT, FORMAT.to_string()),
            (keys::FORMAT_VERSION, FORMAT_VERSION.to_string()),
            (keys::CONTRACT_VERSION, CONTRACT_VERSION.to_string()),
            (keys::N_BEAMS, c.n_beams.to_string()),
            (keys::LIDAR_RANGE, c.lidar_range.to_string()),
            (keys::V_MAX, c.v_max.to_string()),
            (keys::A_MAX, c.a_max.to_string()),
            (keys::DT, c.dt.to_string()),
            (keys::DRAG, c.drag.to_string()),
            (keys::SCAN_HISTORY, c.scan_history.to_string()),
            (keys::OBS_DIM, c.obs_dim().to_string()),
            (keys::LAYER_SIZES, sizes),
            (keys::ACTIVATION, self.actor.activation.as_str().to_string()),
            (keys::OBS_CLIP, self.obs_clip.to_string()),
            (keys::NORM_EPS, self.norm_eps.to_string()),
            (keys::CONFIG, self.info.config.clone()),
            (keys::ENV_STEPS, self.info.env_steps.to_string()),
            (keys::GIT_COMMIT, self.info.git_commit.clone()),
            (keys::ACTION_SQUASH, c.action_squash.as_str().to_string()),
            (keys::SYMMETRIC, self.symmetric.to_string()),
            (keys::GOAL_PROTOCOL, c.goal.as_str().to_string()),
            (keys::LOOKAHEAD_DISTANCE, c.lookahead_distance.to_string()),
            (keys::AGENT_RADIUS, c.agent_radius.to_string()),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect();
        let bytes = t.serialize(meta).map_err(|reason| ModelError::Invalid { path: path.into(), reason })?;
        atomic_write(path, &bytes).map_err(|source| ModelError::Io { path: path.into(), source })
    }

    /// Load and validate a model file. A training run's directory stands for the policy it exported
    /// ([`RUN_POLICY_FILE`] inside it), so `eval --model runs/ship` works as users type it.
    pub fn load(path: &Path) -> Result<Self, ModelError> {
        if path.is_dir() {
            let run_policy = path.join(RUN_POLICY_FILE);
            if !run_policy.is_file() {
                return Err(ModelError::Invalid {
                    path: path.into(),
                    reason: format!(
                        "is a directory without a {RUN_POLICY_FILE}; pass a policy file, or write one from a run \
                         that is still training with `dfps-nav export {} --out {RUN_POLICY_FILE}`",
                        path.display()
                    ),
                });
            }
            return Self::load(&run_policy);
        }
        let bytes = std::fs::read(path).map_err(|source| ModelError::Io { path: path.into(), source })?;
        Self::from_bytes(&bytes, path)
    }

    /// Parse and validate model bytes (`path` is only used in error messages).
    pub fn from_bytes(bytes: &[u8], path: &Path) -> Result<Self, ModelError> {
        let invalid = |reason: String| ModelError::Invalid { path: path.into(), reason };
        let (_, header) = SafeTensors::read_metadata(bytes)
            .map_err(|e| ModelError::Format { path: path.into(), reason: e.to_string() })?;
        let st = SafeTensors::deserialize(bytes)
            .map_err(|e| ModelError::Format { path: path.into(), reason: e.to_string() })?;
        let meta = header.metadata().clone().unwrap_or_default();
        let get = |k: &str| -> Result<&str, ModelError> {
            meta.get(k)
                .map(String::as_str)
                .ok_or_else(|| invalid(format!("metadata key `{k}` is missing; this is not a dfps-nav policy export")))
        };
        fn num<T: std::str::FromStr>(k: &str, v: &str, path: &Path) -> Result<T, ModelError> {
            v.parse().map_err(|_| ModelError::Invalid {
                path: path.into(),
                reason: format!("metadata `{k}` = {v:?} is not a number"),
            })
        }
        match get(keys::FORMAT)? {
            FORMAT => {}
            CHECKPOINT_FORMAT => {
                let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
                return Err(invalid(format!(
                    "this is a training checkpoint, not a policy; use the run's policy file ({}) or write one \
                     with `dfps-nav export {} --out {RUN_POLICY_FILE}`",
                    dir.join(RUN_POLICY_FILE).display(),
                    dir.display()
                )));
            }
            other => return Err(invalid(format!("format is {other:?}, expected {FORMAT:?}"))),
        }
        let fv: u32 = num(keys::FORMAT_VERSION, get(keys::FORMAT_VERSION)?, path)?;
        if fv != FORMAT_VERSION {
            return Err(invalid(format!(
                "file format version {fv}, this build reads {FORMAT_VERSION}; use a matching dfps-nav build"
            )));
        }
        let cv: u32 = num(keys::CONTRACT_VERSION, get(keys::CONTRACT_VERSION)?, path)?;
        if cv != CONTRACT_VERSION {
            return Err(invalid(format!(
                "observation contract version {cv}, this build uses {CONTRACT_VERSION}; retrain or use the matching build"
            )));
        }
        let contract = ObservationContract {
            n_beams: num(keys::N_BEAMS, get(keys::N_BEAMS)?, path)?,
            lidar_range: num(keys::LIDAR_RANGE, get(keys::LIDAR_RANGE)?, path)?,
            v_max: num(keys::V_MAX, get(keys::V_MAX)?, path)?,
            a_max: num(keys::A_MAX, get(keys::A_MAX)?, path)?,
            dt: num(keys::DT, get(keys::DT)?, path)?,
            // Optional: every model exported before the key existed was trained without drag.
            drag: meta.get(keys::DRAG).map(|v| num(keys::DRAG, v, path)).transpose()?.unwrap_or(0.0),
            // Optional too: files from before it existed see one LiDAR frame.
            scan_history: meta
                .get(keys::SCAN_HISTORY)
                .map(|v| num(keys::SCAN_HISTORY, v, path))
                .transpose()?
                .unwrap_or(1),
            // Optional: files from before it existed clip the Gaussian mean.
            action_squash: match meta.get(keys::ACTION_SQUASH) {
                None => ActionSquash::Clip,
                Some(v) => ActionSquash::parse(v).ok_or_else(|| {
                    invalid(format!("metadata `{}` = {v:?} is not `clip` or `tanh`", keys::ACTION_SQUASH))
                })?,
            },
            // Optional: files from before it existed were trained on direct goals.
            goal: match meta.get(keys::GOAL_PROTOCOL) {
                None => GoalProtocol::Direct,
                Some(v) => GoalProtocol::parse(v).ok_or_else(|| {
                    invalid(format!("metadata `{}` = {v:?} is not `direct` or `plan`", keys::GOAL_PROTOCOL))
                })?,
            },
            lookahead_distance: meta
                .get(keys::LOOKAHEAD_DISTANCE)
                .map(|v| num(keys::LOOKAHEAD_DISTANCE, v, path))
                .transpose()?
                .unwrap_or(msg_bridge::contract::DEFAULT_LOOKAHEAD_DISTANCE),
            // Optional: files from before it existed were trained as the paper's 5 cm disc.
            agent_radius: meta
                .get(keys::AGENT_RADIUS)
                .map(|v| num(keys::AGENT_RADIUS, v, path))
                .transpose()?
                .unwrap_or(msg_bridge::contract::DEFAULT_AGENT_RADIUS),
        };
        contract.validate().map_err(|e| invalid(format!("metadata: {e}")))?;
        let obs_dim: usize = num(keys::OBS_DIM, get(keys::OBS_DIM)?, path)?;
        if obs_dim != contract.obs_dim() {
            return Err(invalid(format!(
                "obs_dim {obs_dim} does not match n_beams {} × scan_history {} (+4)",
                contract.n_beams, contract.scan_history
            )));
        }
        let sizes: Vec<usize> = get(keys::LAYER_SIZES)?
            .split(',')
            .map(|s| num(keys::LAYER_SIZES, s.trim(), path))
            .collect::<Result<_, _>>()?;
        if sizes.len() < 2 || sizes[0] != obs_dim || *sizes.last().unwrap_or(&0) != ACT_DIM {
            return Err(invalid(format!("layer_sizes {sizes:?} must start at obs_dim {obs_dim} and end at {ACT_DIM}")));
        }
        let act_name = get(keys::ACTIVATION)?;
        let activation = Activation::parse(act_name)
            .ok_or_else(|| invalid(format!("unknown activation {act_name:?} (tanh|relu)")))?;
        let mut layers = Vec::with_capacity(sizes.len() - 1);
        for i in 0..sizes.len() - 1 {
            let w = read_tensor(&st, &format!("actor.{i}.weight"), &[sizes[i], sizes[i + 1]]).map_err(invalid)?;
            let b = read_tensor(&st, &format!("actor.{i}.bias"), &[sizes[i + 1]]).map_err(invalid)?;
            layers.push(Layer {
                w: Array2::from_shape_vec((sizes[i], sizes[i + 1]), w).expect("shape checked"),
                b: Array1::from_vec(b),
            });
        }
        if st.tensor(&format!("actor.{}.weight", sizes.len() - 1)).is_ok() {
            return Err(invalid("file has more actor layers than layer_sizes describes".into()));
        }
        let obs_mean = read_tensor(&st, "obs_norm.mean", &[obs_dim]).map_err(invalid)?;
        let obs_var = read_tensor(&st, "obs_norm.var", &[obs_dim]).map_err(invalid)?;
        if obs_var.iter().any(|&v| v < 0.0) {
            return Err(invalid("obs_norm.var has negative entries".into()));
        }
        let ls = read_tensor(&st, "log_std", &[ACT_DIM]).map_err(invalid)?;
        let mut model = PolicyModel {
            actor: Mlp { layers, activation },
            obs_mean,
            obs_var,
            obs_clip: num(keys::OBS_CLIP, get(keys::OBS_CLIP)?, path)?,
            norm_eps: num(keys::NORM_EPS, get(keys::NORM_EPS)?, path)?,
            log_std: [ls[0], ls[1]],
            contract,
            symmetric: false,
            info: ModelInfo {
                config: meta.get(keys::CONFIG).cloned().unwrap_or_default(),
                env_steps: num(keys::ENV_STEPS, get(keys::ENV_STEPS)?, path)?,
                git_commit: meta.get(keys::GIT_COMMIT).cloned().unwrap_or_default(),
            },
        };
        let symmetric = match meta.get(keys::SYMMETRIC).map(String::as_str) {
            None | Some("false") => false,
            Some("true") => true,
            Some(v) => return Err(invalid(format!("metadata `{}` = {v:?} is not `true` or `false`", keys::SYMMETRIC))),
        };
        model.set_symmetric(symmetric).map_err(|e| invalid(format!("metadata `{}`: {e}", keys::SYMMETRIC)))?;
        Ok(model)
    }
}

/// Collects named f32 tensors (as little-endian bytes) for one safetensors file; shared with the trainer's
/// checkpoints.
#[derive(Debug, Default)]
pub struct TensorWriter {
    items: Vec<(String, Vec<usize>, Vec<u8>)>,
}

impl TensorWriter {
    /// Add a tensor; `data.len()` must equal the product of `shape`.
    pub fn add(&mut self, name: String, shape: Vec<usize>, data: &[f32]) {
        debug_assert_eq!(shape.iter().product::<usize>(), data.len());
        let bytes = data.iter().flat_map(|v| v.to_le_bytes()).collect();
        self.items.push((name, shape, bytes));
    }

    /// Serialise with the given metadata.
    pub fn serialize(&self, meta: HashMap<String, String>) -> Result<Vec<u8>, String> {
        let views = self
            .items
            .iter()
            .map(|(n, s, b)| TensorView::new(Dtype::F32, s.clone(), b).map(|v| (n.clone(), v)))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| e.to_string())?;
        safetensors::serialize(views, Some(meta)).map_err(|e| e.to_string())
    }
}

/// Read a finite `F32` tensor of exactly `shape`; the error string names the tensor and the problem.
pub fn read_tensor(st: &SafeTensors<'_>, name: &str, shape: &[usize]) -> Result<Vec<f32>, String> {
    let t = st.tensor(name).map_err(|_| format!("tensor `{name}` is missing"))?;
    if t.dtype() != Dtype::F32 {
        return Err(format!("tensor `{name}` has dtype {:?}, expected F32", t.dtype()));
    }
    if t.shape() != shape {
        return Err(format!("tensor `{name}` has shape {:?}, expected {shape:?}", t.shape()));
    }
    let v: Vec<f32> = t.data().chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(format!("tensor `{name}` has a non-finite value at {i}; the training run diverged"));
    }
    Ok(v)
}

/// Write `bytes` to `path` so that a crash leaves either the old file or the new one, never a torn one:
/// write a sibling temp file, fsync it, rename over `path`, fsync the directory.
pub fn atomic_write(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "out".into());
    let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
    {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
    }
    std::fs::rename(&tmp, path)?;
    if let Ok(d) = std::fs::File::open(&dir) {
        let _ = d.sync_all();
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_xoshiro::Xoshiro256PlusPlus;

    fn model() -> PolicyModel {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(5);
        let c = ObservationContract::default();
        PolicyModel {
            actor: Mlp::new(&[c.obs_dim(), 16, 2], Activation::Tanh, 1.0, &mut rng),
            obs_mean: (0..c.obs_dim()).map(|i| i as f32 * 0.01).collect(),
            obs_var: vec![0.5; c.obs_dim()],
            obs_clip: 10.0,
            norm_eps: 1e-8,
            log_std: [-0.5, -0.25],
            contract: c,
            symmetric: false,
            info: ModelInfo { config: "x = 1\n".into(), env_steps: 1234, git_commit: "abc".into() },
        }
    }

    /// `m` saved, then read back from a file whose metadata lacks `drop` (as files written before those keys).
    fn saved_without_keys(m: &PolicyModel, dir: &Path, drop: &[&str]) -> PolicyModel {
        let p = dir.join("without.safetensors");
        m.save(&p).unwrap();
        let bytes = std::fs::read(&p).unwrap();
        let (_, header) = SafeTensors::read_metadata(&bytes).unwrap();
        let mut meta = header.metadata().clone().unwrap();
        for k in drop {
            assert!(meta.remove(*k).is_some(), "{k} is written");
        }
        let mut t = TensorWriter::default();
        let st = SafeTensors::deserialize(&bytes).unwrap();
        for (name, view) in st.tensors() {
            let v: Vec<f32> =
                view.data().chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
            t.add(name, view.shape().to_vec(), &v);
        }
        PolicyModel::from_bytes(&t.serialize(meta).unwrap(), Path::new("old")).unwrap()
    }

    #[test]
    fn the_goal_protocol_is_recorded_and_read_back_old_files_are_direct_and_a_mismatch_warns() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("plan.safetensors");
        let mut m = model();
        m.contract.goal = GoalProtocol::Plan;
        m.contract.lookahead_distance = 0.6;
        m.save(&p).unwrap();
        let back = PolicyModel::load(&p).unwrap();
        assert_eq!((back.contract.goal, back.contract.lookahead_distance), (GoalProtocol::Plan, 0.6));
        assert_eq!(back.goal_protocol_warning(GoalProtocol::Plan, 0.6), None);
        let w = back.goal_protocol_warning(GoalProtocol::Plan, 0.8).expect("another carrot distance warns");
        assert!(w.contains("0.6") && w.contains("lookahead_distance"), "{w}");
        let w = back.goal_protocol_warning(GoalProtocol::Direct, 0.6).expect("direct goals on a plan model warn");
        assert!(w.contains("`plan`") && w.contains("--goal plan"), "{w}");
        // The protocol never stops a model from running in the other one (check_contract ignores it).
        assert!(back.check_contract(&ObservationContract::default()).is_ok());

        // A file from before the keys existed: direct goals, the planner's default distance.
        let l = saved_without_keys(&model(), dir.path(), &[keys::GOAL_PROTOCOL, keys::LOOKAHEAD_DISTANCE]);
        assert_eq!(l, model());
        assert_eq!((l.contract.goal, l.contract.lookahead_distance), (GoalProtocol::Direct, 0.8));
        assert!(l.goal_protocol_warning(GoalProtocol::Plan, 0.8).is_some());
        assert_eq!(l.goal_protocol_warning(GoalProtocol::Direct, 0.3), None);
    }

    #[test]
    fn squash_and_symmetry_are_recorded_and_read_back_and_old_files_clip() {
        let dir = tempfile::tempdir().unwrap();
        let obs: Vec<f32> = (0..184).map(|i| ((i * 7) % 13) as f32 * 0.08).collect();
        let mut m = model();
        m.contract.action_squash = ActionSquash::Tanh;
        m.symmetric = true;
        let p = dir.path().join("t.safetensors");
        m.save(&p).unwrap();
        let back = PolicyModel::load(&p).unwrap();
        assert_eq!(back, m);
        let mut sc = back.scratch();
        let a = back.act(&obs, &mut sc).unwrap();
        let mu = back.mean(&obs, &mut sc).unwrap();
        assert_eq!(a, [mu[0].tanh(), mu[1].tanh()]);

        // A file without the keys (every export before them) loads as a clipped, plain Gaussian and acts as
        // before: the clip of the raw actor output.
        let plain = model();
        let old = saved_without_keys(&plain, dir.path(), &[keys::ACTION_SQUASH, keys::SYMMETRIC]);
        assert_eq!(old, plain);
        assert_eq!((old.contract.action_squash, old.symmetric), (ActionSquash::Clip, false));
        let mut sc = old.scratch();
        let raw = old.mean(&obs, &mut sc).unwrap();
        assert_eq!(old.act(&obs, &mut sc).unwrap(), [raw[0].clamp(-1.0, 1.0), raw[1].clamp(-1.0, 1.0)]);
    }

    #[test]
    fn the_symmetric_actor_commutes_with_every_symmetry_of_the_square() {
        let mut m = model();
        m.symmetric = true;
        let c = m.contract;
        let obs: Vec<f32> = (0..184).map(|i| ((i * 7) % 13) as f32 * 0.08).collect();
        let mut sc = m.scratch();
        let a = m.mean(&obs, &mut sc).unwrap();
        let mut t = vec![0.0; 184];
        for g in msg_bridge::Symmetry::ALL {
            c.transform_observation(g, &obs, &mut t);
            let b = m.mean(&t, &mut sc).unwrap();
            let ga = g.apply(a);
            assert!((b[0] - ga[0]).abs() < 1e-5 && (b[1] - ga[1]).abs() < 1e-5, "{g:?}: {b:?} vs {ga:?}");
        }
        // The plain actor does not (so the test can fail).
        m.symmetric = false;
        let a = m.mean(&obs, &mut sc).unwrap();
        c.transform_observation(msg_bridge::Symmetry::ALL[1], &obs, &mut t);
        let b = m.mean(&t, &mut sc).unwrap();
        assert!((b[0] - msg_bridge::Symmetry::ALL[1].apply(a)[0]).abs() > 1e-4);
    }

    #[test]
    fn save_load_roundtrip_and_act_is_deterministic() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.safetensors");
        let m = model();
        m.save(&p).unwrap();
        let l = PolicyModel::load(&p).unwrap();
        assert_eq!(m, l);
        let obs = vec![0.3f32; 184];
        let (mut s1, mut s2) = (m.scratch(), l.scratch());
        let a = m.act(&obs, &mut s1).unwrap();
        assert_eq!(a, l.act(&obs, &mut s2).unwrap());
        assert!(a.iter().all(|v| v.abs() <= m.contract.a_max));
        l.check_contract(&ObservationContract::default()).unwrap();
        let other = ObservationContract { n_beams: 360, ..Default::default() };
        assert!(matches!(l.check_contract(&other), Err(ModelError::ContractMismatch { .. })));
    }

    #[test]
    fn drag_travels_in_the_file_and_files_without_it_read_as_no_drag() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.safetensors");
        let mut m = model();
        m.contract.drag = 0.25;
        m.save(&p).unwrap();
        assert_eq!(PolicyModel::load(&p).unwrap().contract.drag, 0.25);
        // A file exported before the key existed (e.g. the session-1..7 models): same file minus the key.
        let bytes = std::fs::read(&p).unwrap();
        let (_, header) = SafeTensors::read_metadata(&bytes).unwrap();
        let mut meta = header.metadata().clone().unwrap();
        assert_eq!(meta.remove(keys::DRAG).as_deref(), Some("0.25"));
        let st = SafeTensors::deserialize(&bytes).unwrap();
        std::fs::write(&p, safetensors::serialize(st.tensors(), Some(meta)).unwrap()).unwrap();
        let old = PolicyModel::load(&p).unwrap();
        assert_eq!(old.contract, ObservationContract::default());
        assert_eq!(old.contract.drag, 0.0);
        // Out of range: the robot would never slow down (< 0) or never move (>= 1).
        m.contract.drag = 1.0;
        m.save(&p).unwrap();
        let e = PolicyModel::load(&p).unwrap_err().to_string();
        assert!(e.contains("drag"), "{e}");
    }

    #[test]
    fn the_radius_travels_in_the_file_and_files_without_it_read_as_the_papers_disc() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.safetensors");
        let mut m = model();
        m.contract.agent_radius = 0.2;
        m.save(&p).unwrap();
        let l = PolicyModel::load(&p).unwrap();
        assert_eq!(l.contract.agent_radius, 0.2);
        // A simulator of another radius is refused with the fix named; only the radius differs.
        let e = l.check_contract(&ObservationContract::default()).unwrap_err().to_string();
        assert!(e.contains("radius 0.2 m") && e.contains("agent_radius = 0.2"), "{e}");
        l.check_contract(&ObservationContract { agent_radius: 0.2, ..Default::default() }).unwrap();
        // A file exported before the key existed (the shipped models): same file minus the key.
        let bytes = std::fs::read(&p).unwrap();
        let (_, header) = SafeTensors::read_metadata(&bytes).unwrap();
        let mut meta = header.metadata().clone().unwrap();
        assert_eq!(meta.remove(keys::AGENT_RADIUS).as_deref(), Some("0.2"));
        let st = SafeTensors::deserialize(&bytes).unwrap();
        std::fs::write(&p, safetensors::serialize(st.tensors(), Some(meta)).unwrap()).unwrap();
        assert_eq!(PolicyModel::load(&p).unwrap().contract, ObservationContract::default());
        // The shipped models have no key: the paper's 5 cm disc.
        for f in ["dfps_nav.safetensors", "dfps_nav_plan.safetensors"] {
            let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("models").join(f);
            let bytes = std::fs::read(&path).unwrap();
            let (_, header) = SafeTensors::read_metadata(&bytes).unwrap();
            assert!(!header.metadata().as_ref().unwrap().contains_key(keys::AGENT_RADIUS), "{f}");
            assert_eq!(PolicyModel::load(&path).unwrap().contract.agent_radius, 0.05, "{f}");
        }
        // A radius the contract cannot mean is refused at load.
        m.contract.agent_radius = -0.1;
        m.save(&p).unwrap();
        let e = PolicyModel::load(&p).unwrap_err().to_string();
        assert!(e.contains("contract.agent_radius"), "{e}");
    }

    #[test]
    fn a_file_whose_limits_are_not_positive_numbers_is_refused() {
        // a_max = NaN would clip every action to NaN; v_max = 0 would never let the robot move.
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.safetensors");
        for (field, c) in [
            ("a_max", ObservationContract { a_max: f32::NAN, ..Default::default() }),
            ("v_max", ObservationContract { v_max: 0.0, ..Default::default() }),
            ("dt", ObservationContract { dt: f32::INFINITY, ..Default::default() }),
        ] {
            let mut m = model();
            m.contract = c;
            m.save(&p).unwrap();
            let e = PolicyModel::load(&p).unwrap_err().to_string();
            assert!(e.contains(&format!("contract.{field}")), "{e}");
        }
    }

    #[test]
    fn scan_history_travels_in_the_file_and_files_without_it_read_as_one_frame() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.safetensors");
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(6);
        let c = ObservationContract { scan_history: 2, ..Default::default() };
        let mut m = model();
        m.actor = Mlp::new(&[c.obs_dim(), 16, 2], Activation::Tanh, 1.0, &mut rng);
        m.obs_mean = vec![0.0; c.obs_dim()];
        m.obs_var = vec![1.0; c.obs_dim()];
        m.contract = c;
        m.save(&p).unwrap();
        let l = PolicyModel::load(&p).unwrap();
        assert_eq!((l.contract.scan_history, l.actor.inputs()), (2, 364));
        // The node's one-frame contract is refused with both contracts named.
        assert!(matches!(l.check_contract(&ObservationContract::default()), Err(ModelError::ContractMismatch { .. })));
        // A file without the key is a one-frame model: here its 364 inputs then contradict obs_dim 184.
        let bytes = std::fs::read(&p).unwrap();
        let (_, header) = SafeTensors::read_metadata(&bytes).unwrap();
        let mut meta = header.metadata().clone().unwrap();
        assert_eq!(meta.remove(keys::SCAN_HISTORY).as_deref(), Some("2"));
        let st = SafeTensors::deserialize(&bytes).unwrap();
        std::fs::write(&p, safetensors::serialize(st.tensors(), Some(meta)).unwrap()).unwrap();
        let e = PolicyModel::load(&p).unwrap_err().to_string();
        assert!(e.contains("obs_dim 364") && e.contains("scan_history 1"), "{e}");
        // Out of range.
        m.contract.scan_history = 0;
        m.save(&p).unwrap();
        let e = PolicyModel::load(&p).unwrap_err().to_string();
        assert!(e.contains("scan_history"), "{e}");
    }

    #[test]
    fn act_normalises_like_the_formula() {
        let m = model();
        let obs: Vec<f32> = (0..184).map(|i| (i as f32 * 0.37).sin()).collect();
        let norm: Vec<f32> = obs
            .iter()
            .zip(&m.obs_mean)
            .map(|(&x, &mu)| ((x - mu) / (0.5f32 + 1e-8).sqrt()).clamp(-10.0, 10.0))
            .collect();
        let mut s = m.actor.scratch();
        let raw = m.actor.forward_one(&norm, &mut s).to_vec();
        let a = m.act(&obs, &mut m.scratch()).unwrap();
        assert!((a[0] - raw[0].clamp(-1.0, 1.0)).abs() < 1e-6 && (a[1] - raw[1].clamp(-1.0, 1.0)).abs() < 1e-6);
    }

    #[test]
    fn act_rejects_bad_input() {
        let m = model();
        let mut s = m.scratch();
        assert!(matches!(m.act(&[0.0; 10], &mut s), Err(ModelError::ObsLen { got: 10, expected: 184 })));
        let mut obs = vec![0.0f32; 184];
        obs[7] = f32::NAN;
        assert!(matches!(m.act(&obs, &mut s), Err(ModelError::NonFinite { index: 7, .. })));
    }

    #[test]
    fn load_rejects_wrong_files() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("junk.safetensors");
        std::fs::write(&p, b"not a model").unwrap();
        assert!(matches!(PolicyModel::load(&p), Err(ModelError::Format { .. })));
        assert!(matches!(PolicyModel::load(&dir.path().join("missing")), Err(ModelError::Io { .. })));
        // A safetensors file without our metadata.
        let mut t = TensorWriter::default();
        t.add("x".into(), vec![1], &[1.0]);
        std::fs::write(&p, t.serialize(HashMap::new()).unwrap()).unwrap();
        let e = PolicyModel::load(&p).unwrap_err().to_string();
        assert!(e.contains("not a dfps-nav policy"), "{e}");
        // A trainer checkpoint given where a policy belongs: say which file to use instead.
        let ck = dir.path().join("checkpoint.safetensors");
        let meta = HashMap::from([(keys::FORMAT.to_string(), CHECKPOINT_FORMAT.to_string())]);
        std::fs::write(&ck, t.serialize(meta).unwrap()).unwrap();
        let e = PolicyModel::load(&ck).unwrap_err().to_string();
        assert!(e.contains("training checkpoint") && e.contains("policy.safetensors"), "{e}");
        assert!(e.contains(&format!("dfps-nav export {}", dir.path().display())), "{e}");
        // A run directory stands for its policy file; one without it says how to get one.
        let e = PolicyModel::load(dir.path()).unwrap_err().to_string();
        assert!(e.contains("directory without a policy.safetensors") && e.contains("dfps-nav export"), "{e}");
        let run = dir.path().join("run");
        std::fs::create_dir(&run).unwrap();
        model().save(&run.join(RUN_POLICY_FILE)).unwrap();
        assert_eq!(PolicyModel::load(&run).unwrap(), PolicyModel::load(&run.join(RUN_POLICY_FILE)).unwrap());
        // A policy whose weights disagree with its declared layer sizes.
        let mut m = model();
        m.actor.layers[0] = Layer::zeros(184, 8);
        m.save(&p).unwrap();
        let e = PolicyModel::load(&p).unwrap_err().to_string();
        assert!(e.contains("shape"), "{e}");
        // Diverged weights.
        let mut m = model();
        m.actor.layers[1].b[0] = f32::NAN;
        m.save(&p).unwrap();
        let e = PolicyModel::load(&p).unwrap_err().to_string();
        assert!(e.contains("non-finite"), "{e}");
    }

    #[test]
    fn atomic_write_replaces_and_leaves_no_temp() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("f.bin");
        atomic_write(&p, b"one").unwrap();
        atomic_write(&p, b"two").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }
}
