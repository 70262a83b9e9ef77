//! The training loop behind `dfps-nav train`: rollout → GAE → PPO update (+ experience-module terms),
//! per-iteration `metrics.csv`, `curves.svg`, atomic checkpoints, Ctrl-C handling, and the policy export.

use std::fs::OpenOptions;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

use msg_bridge::contract::ObservationContract;
use rand::SeedableRng;
use thiserror::Error;

use super::checkpoint::{BestEval, Checkpoint, CheckpointError, CheckpointMeta};
use super::config::{ConfigError, SaveExperience, TrainConfig};
use super::experience::{ExperienceModule, TrainRng};
use super::experience_state::{self, StateReader, StateWriter};
use super::normalizer::{RunningNorm, NORM_EPS};
use super::ppo::{update, Agent, UpdateStats, UpdateWork};
use super::rollout::{Collector, RolloutBuffer};
use crate::model::{ModelError, ModelInfo, PolicyModel};
use crate::sim::{Outcome, SimConfig, SimError};

/// Training errors.
#[derive(Debug, Error)]
pub enum TrainError {
    /// Bad config.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// Simulator failure.
    #[error("simulator: {0}")]
    Sim(#[from] SimError),
    /// Checkpoint failure.
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    /// Export failure.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// Output files.
    #[error("{path}: {source}")]
    Io {
        /// File.
        path: PathBuf,
        /// OS error.
        source: std::io::Error,
    },
    /// Anything else the user must act on.
    #[error("{0}")]
    Other(String),
}

/// What one iteration did.
#[derive(Debug, Clone, Default)]
pub struct IterationReport {
    /// Loss terms and diagnostics.
    pub update: UpdateStats,
    /// Seconds spent collecting.
    pub rollout_s: f64,
    /// Seconds spent updating.
    pub update_s: f64,
    /// Samples in the rollout.
    pub samples: usize,
}

/// The complete, resumable training state.
pub struct Trainer {
    /// Config.
    pub cfg: TrainConfig,
    /// Networks + optimiser.
    pub agent: Agent,
    /// Observation normaliser.
    pub norm: RunningNorm,
    /// The one RNG of the learner (sampling, shuffling, module sampling).
    pub rng: TrainRng,
    /// Environments and trajectories.
    pub collector: Collector,
    /// Rollout storage.
    pub buf: RolloutBuffer,
    /// Experience modules (PSIL, FAL, SIL).
    pub modules: Vec<Box<dyn ExperienceModule>>,
    /// Completed iterations.
    pub iteration: u64,
    /// Environment steps taken.
    pub env_steps: u64,
    /// Wall-clock seconds trained (all sessions).
    pub wall_s: f64,
    /// The best periodic evaluation of the mean policy so far (`eval_every`; `best_policy.safetensors`).
    pub best_eval: Option<BestEval>,
    work: UpdateWork,
}

impl Trainer {
    /// A fresh run.
    pub fn new(cfg: TrainConfig, modules: Vec<Box<dyn ExperienceModule>>) -> Result<Self, TrainError> {
        cfg.validate()?;
        super::memory::check_this_machine(&cfg)?;
        let collector = Collector::new(&cfg.sim, cfg.scenario, cfg.num_envs, cfg.seed, cfg.stats_window)?;
        let d = collector.obs_dim();
        // The learner RNG is seeded apart from the simulator's episode seeds.
        let mut rng = TrainRng::seed_from_u64(cfg.seed ^ 0x0005_EED0_F1EA_27E2);
        let mut agent = Agent::new(&cfg, d, &mut rng);
        let mut norm = RunningNorm::new(d, cfg.obs_clip);
        if let Some(path) = &cfg.init_from {
            warm_start(path, &cfg, &mut agent, &mut norm)?;
        } else if cfg.keep_log_std {
            return Err(TrainError::Other(
                "keep_log_std keeps an init_from checkpoint's log σ, but init_from is unset: set it or drop \
                 keep_log_std"
                    .into(),
            ));
        }
        Ok(Self {
            norm,
            buf: RolloutBuffer::new(cfg.num_envs, cfg.rollout_len, d),
            agent,
            rng,
            collector,
            modules,
            iteration: 0,
            env_steps: 0,
            wall_s: 0.0,
            best_eval: None,
            work: UpdateWork::default(),
            cfg,
        })
    }

    /// One rollout + update.
    pub fn iterate(&mut self) -> Result<IterationReport, TrainError> {
        if self.cfg.anneal_lr {
            let frac = 1.0 - (self.env_steps as f64 / self.cfg.total_steps.max(1) as f64);
            self.agent.adam.lr = (self.cfg.lr as f64 * frac.max(0.0)) as f32;
        } else {
            self.agent.adam.lr = self.cfg.lr;
        }
        if let Some(ls) = self.cfg.log_std_at(self.env_steps) {
            self.agent.log_std = [ls; 2];
        }
        self.collector.set_level(self.cfg.curriculum_level(self.env_steps));
        let t0 = Instant::now();
        self.collector.collect(
            &self.agent,
            &mut self.norm,
            &mut self.rng,
            &mut self.buf,
            &mut self.modules,
            self.cfg.gamma,
            self.cfg.gae_lambda,
            self.cfg.reward_scale,
        )?;
        let rollout_s = t0.elapsed().as_secs_f64();
        let t1 = Instant::now();
        let st =
            update(&mut self.agent, &self.cfg, &self.buf, &mut self.modules, &self.norm, &mut self.rng, &mut self.work);
        let update_s = t1.elapsed().as_secs_f64();
        self.iteration += 1;
        self.env_steps += self.buf.len() as u64;
        self.wall_s += rollout_s + update_s;
        Ok(IterationReport { update: st, rollout_s, update_s, samples: self.buf.len() })
    }

    /// The deployable policy (actor + normaliser + contract + provenance).
    pub fn policy_model(&self) -> PolicyModel {
        PolicyModel {
            actor: self.agent.actor.clone(),
            obs_mean: self.norm.mean_f32(),
            obs_var: self.norm.var_f32(),
            obs_clip: self.norm.clip,
            norm_eps: NORM_EPS,
            log_std: self.agent.log_std,
            contract: self.cfg.sim.contract,
            symmetric: self.cfg.symmetric_actor,
            info: ModelInfo { config: self.cfg.to_toml(), env_steps: self.env_steps, git_commit: git_commit() },
        }
    }

    /// Snapshot the whole state.
    pub fn checkpoint(&self) -> Checkpoint {
        let mut traj_actions = Vec::new();
        let mut traj_len = Vec::new();
        for t in &self.collector.trajs {
            traj_actions.extend_from_slice(&t.actions);
            traj_len.push(t.len());
        }
        Checkpoint {
            agent: self.agent.clone(),
            meta: CheckpointMeta {
                config: self.cfg.to_toml(),
                iteration: self.iteration,
                env_steps: self.env_steps,
                wall_s: self.wall_s,
                rng: self.rng.clone(),
                adam_t: self.agent.adam.t,
                adam_lr: self.agent.adam.lr,
                norm: self.norm.clone(),
                recent: self.collector.stats.recent.iter().map(|e| (e.outcome, e.episode_return, e.steps)).collect(),
                episodes_total: self.collector.stats.total,
                env_episode: self.collector.envs.iter().map(|e| e.episode()).collect(),
                env_level: self.collector.env_levels().to_vec(),
                traj_len,
                actor_sizes: self.agent.actor.sizes(),
                critic_sizes: self.agent.critic.sizes(),
                activation: self.agent.actor.activation.as_str().into(),
                best_eval: self.best_eval,
            },
            traj_actions,
        }
    }

    /// Write every experience module's buffers and counters to `path` (atomically), tagged with this
    /// trainer's iteration and env steps; returns the bytes of sample data written. Write it before the
    /// checkpoint of the same iteration: [`Trainer::load_experience`] only takes a file whose tag matches.
    pub fn save_experience(&self, path: &Path) -> Result<usize, TrainError> {
        let mut w = StateWriter::default();
        for m in &self.modules {
            m.save_state(&mut w);
        }
        w.counter("modules", self.module_names());
        let bytes = w.data_bytes();
        w.write(path, self.iteration, self.env_steps).map_err(TrainError::Other)?;
        Ok(bytes)
    }

    /// Restore the experience modules from a file [`Trainer::save_experience`] wrote at this trainer's
    /// iteration (after [`Trainer::from_checkpoint`]). On error, modules may be partly restored: rebuild them.
    pub fn load_experience(&mut self, path: &Path) -> Result<(), TrainError> {
        let mut r = StateReader::open(path).map_err(TrainError::Other)?;
        if (r.iteration, r.env_steps) != (self.iteration, self.env_steps) {
            return Err(TrainError::Other(format!(
                "{} was written at iteration {} ({} env steps), the checkpoint at iteration {} ({} env steps)",
                path.display(),
                r.iteration,
                r.env_steps,
                self.iteration,
                self.env_steps
            )));
        }
        let names = r.counter_str("modules").map_err(TrainError::Other)?;
        if names != self.module_names() {
            return Err(TrainError::Other(format!(
                "{} holds modules [{names}] but the run has [{}]",
                path.display(),
                self.module_names()
            )));
        }
        for m in &mut self.modules {
            m.load_state(&mut r).map_err(TrainError::Other)?;
        }
        Ok(())
    }

    fn module_names(&self) -> String {
        self.modules.iter().map(|m| m.name()).collect::<Vec<_>>().join(",")
    }

    /// Rebuild a trainer from a checkpoint: learner state is restored exactly and every environment is put
    /// back mid-episode by replaying its ongoing trajectory, so training continues as if never stopped.
    /// The config stored in the checkpoint is used (except `total_steps`, which `cfg` may extend).
    pub fn from_checkpoint(
        ck: Checkpoint,
        total_steps: Option<u64>,
        modules: Vec<Box<dyn ExperienceModule>>,
    ) -> Result<Self, TrainError> {
        let mut cfg = ck.config()?;
        if let Some(s) = total_steps {
            cfg.total_steps = s;
        }
        let mut collector = Collector::new(&cfg.sim, cfg.scenario, cfg.num_envs, cfg.seed, cfg.stats_window)?;
        if ck.meta.env_episode.len() != cfg.num_envs || ck.meta.traj_len.len() != cfg.num_envs {
            return Err(TrainError::Other("checkpoint env count does not match its config".into()));
        }
        let mut off = 0;
        for e in 0..cfg.num_envs {
            let k = ck.meta.traj_len[e];
            let level = ck.meta.env_level.get(e).copied().unwrap_or(1.0);
            collector.restore(e, ck.meta.env_episode[e], level, &ck.traj_actions[off * 2..(off + k) * 2])?;
            off += k;
        }
        collector.stats.recent = ck.recent().collect();
        collector.stats.total = ck.meta.episodes_total;
        let d = collector.obs_dim();
        let mut agent = ck.agent;
        agent.adam.eps = cfg.adam_eps;
        Ok(Self {
            norm: ck.meta.norm,
            buf: RolloutBuffer::new(cfg.num_envs, cfg.rollout_len, d),
            agent,
            rng: ck.meta.rng,
            collector,
            modules,
            iteration: ck.meta.iteration,
            env_steps: ck.meta.env_steps,
            wall_s: ck.meta.wall_s,
            best_eval: ck.meta.best_eval,
            work: UpdateWork::default(),
            cfg,
        })
    }

    /// Success rate over the rolling window.
    pub fn success_rate(&self) -> f64 {
        self.collector.stats.rate(Outcome::Success)
    }
}

/// `init_from`: copy actor, critic and observation normaliser of the checkpoint at `path` into a fresh
/// `agent`/`norm` built for `cfg`, after checking that they fit (so a fine-tune never silently trains a
/// different network or observation than it claims).
fn warm_start(path: &Path, cfg: &TrainConfig, agent: &mut Agent, norm: &mut RunningNorm) -> Result<(), TrainError> {
    let ck = Checkpoint::load(path)?;
    let from = ck.config()?;
    let fail = |what: String| {
        Err(TrainError::Other(format!(
            "init_from {}: {what}; give a checkpoint trained with the same network and observation contract, \
             or unset init_from",
            path.display()
        )))
    };
    // `drag` may change: every input keeps its meaning, only the dynamics the policy acts on change, which is
    // what a fine-tune can adapt to (e.g. moving a model to VMAS's damping). `scan_history` may grow: the
    // older LiDAR frames are new inputs, which start with zero weights, so the warm-started networks compute
    // exactly what the checkpoint's did until training finds a use for them. The goal protocol may change:
    // the goal inputs stay a relative position, only which point they show changes (a direct-goal model
    // fine-tuned on plan carrots). The agent's radius may change: the ranges are still from its centre, only
    // the world's collisions and plans move (a 5 cm model fine-tuned for a wider robot).
    let (c_from, c_to) = (&from.sim.contract, &cfg.sim.contract);
    let same_inputs = ObservationContract {
        drag: c_to.drag,
        agent_radius: c_to.agent_radius,
        scan_history: c_to.scan_history,
        goal: c_to.goal,
        lookahead_distance: c_to.lookahead_distance,
        ..*c_from
    };
    if same_inputs != *c_to || c_to.scan_history < c_from.scan_history {
        return fail(format!("its observation contract {c_from:?} differs from this config's {c_to:?}"));
    }
    let (d_from, d_to) = (c_from.obs_dim(), c_to.obs_dim());
    let inner = |sizes: Vec<usize>| sizes[1..].to_vec();
    if inner(ck.agent.actor.sizes()) != inner(agent.actor.sizes())
        || inner(ck.agent.critic.sizes()) != inner(agent.critic.sizes())
        || ck.agent.actor.inputs() != d_from
        || ck.meta.norm.mean.len() != d_from
    {
        return fail(format!(
            "its actor {:?} / critic {:?} do not match this config's {:?} / {:?} (`hidden`)",
            ck.agent.actor.sizes(),
            ck.agent.critic.sizes(),
            agent.actor.sizes(),
            agent.critic.sizes()
        ));
    }
    if ck.agent.actor.activation != agent.actor.activation {
        return fail(format!(
            "its activation {} differs from this config's {} (`activation`)",
            ck.agent.actor.activation.as_str(),
            agent.actor.activation.as_str()
        ));
    }
    agent.actor = widen_inputs(ck.agent.actor, d_to);
    agent.critic = widen_inputs(ck.agent.critic, d_to);
    if cfg.keep_log_std {
        agent.log_std = ck.agent.log_std;
    }
    let clip = norm.clip;
    *norm = ck.meta.norm;
    norm.clip = clip;
    // The new frames' statistics start as the newest frame's: the same beams, one period earlier.
    let n = c_from.n_beams;
    let frame0 = msg_bridge::contract::LIDAR_OFFSET..msg_bridge::contract::LIDAR_OFFSET + n;
    for _ in c_from.scan_history..c_to.scan_history {
        let (m, v) = (norm.mean[frame0.clone()].to_vec(), norm.var[frame0.clone()].to_vec());
        norm.mean.extend(m);
        norm.var.extend(v);
    }
    norm.refresh();
    Ok(())
}

/// `mlp` with its first layer widened to `inputs` inputs; the added inputs get zero weights, so the output
/// is unchanged for any values on them.
fn widen_inputs(mut mlp: crate::nn::Mlp, inputs: usize) -> crate::nn::Mlp {
    let first = &mut mlp.layers[0];
    let (old, out) = first.w.dim();
    if inputs > old {
        let mut w = ndarray::Array2::<f32>::zeros((inputs, out));
        w.slice_mut(ndarray::s![..old, ..]).assign(&first.w);
        first.w = w;
    }
    mlp
}

/// `git rev-parse HEAD`, or `unknown` outside a repository.
pub fn git_commit() -> String {
    std::process::Command::new("git")
        .args(["rev-parse", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_else(|| "unknown".into())
}

/// Options of `dfps-nav train`.
#[derive(Debug, Clone)]
pub struct TrainOptions {
    /// Config file.
    pub config: PathBuf,
    /// Run directory.
    pub out: PathBuf,
    /// Seed override.
    pub seed: Option<u64>,
    /// `total_steps` override.
    pub steps: Option<u64>,
    /// `init_from` override: warm-start a new run from this checkpoint.
    pub init_from: Option<PathBuf>,
    /// Continue from `out/checkpoint.safetensors`.
    pub resume: bool,
    /// `--set key=value` overrides.
    pub overrides: Vec<String>,
    /// Show the progress bar.
    pub progress: bool,
}

/// Files in a run directory.
pub mod files {
    /// Per-iteration metrics.
    pub const METRICS: &str = "metrics.csv";
    /// Fig. 4-style curves.
    pub const CURVES: &str = "curves.svg";
    /// Resumable state.
    pub const CHECKPOINT: &str = "checkpoint.safetensors";
    /// Exported policy.
    pub const POLICY: &str = crate::model::RUN_POLICY_FILE;
    /// The policy of the best periodic evaluation so far (`eval_every`).
    pub const BEST_POLICY: &str = "best_policy.safetensors";
    /// Config as used.
    pub const CONFIG: &str = "config.toml";
}

/// Column names of `metrics.csv` (module loss columns follow the fixed ones).
pub const METRIC_COLUMNS: &[&str] = &[
    "iteration",
    "env_steps",
    "wall_s",
    "mean_return",
    "entropy",
    "success_rate",
    "collision_rate",
    "timeout_rate",
    "episodes",
    "loss_policy",
    "loss_value",
    "loss_entropy",
    "approx_kl",
    "clip_frac",
    "grad_norm",
    "critic_grad_norm",
    "lr",
    "env_steps_per_s",
    "update_samples_per_s",
];

fn metrics_header(modules: &[Box<dyn ExperienceModule>]) -> String {
    let mut h: Vec<String> = METRIC_COLUMNS.iter().map(|s| s.to_string()).collect();
    h.extend(modules.iter().map(|m| format!("loss_{}", m.name())));
    h.extend(modules.iter().flat_map(|m| m.metrics()).map(|(k, _)| k.to_string()));
    // Last, so a run resumed from a checkpoint written before these columns existed keeps its columns aligned
    // (and `truncate_metrics` names them there).
    h.push("curriculum_level".to_string());
    h.extend(EVAL_COLUMNS.iter().map(|s| s.to_string()));
    // Appended after the columns of older builds, for the same reason.
    h.push("grad_norm_ppo".to_string());
    h.extend(modules.iter().map(|m| format!("grad_norm_{}", m.name())));
    h.join(",")
}

/// Columns of the periodic evaluation of the mean policy (`eval_every`); empty in rows without one.
pub const EVAL_COLUMNS: &[&str] = &["eval_success_rate", "eval_collision_rate", "eval_timeout_rate", "eval_spl"];

/// The periodic evaluation: `policy` (the trainer's mean policy) on the run's validation episodes at full density.
fn periodic_eval(t: &Trainer, policy: &PolicyModel) -> Result<crate::eval::Metrics, TrainError> {
    let opts = crate::eval::EvalOptions {
        scenario: t.cfg.scenario,
        episodes: t.cfg.eval_episodes,
        seed: t.cfg.eval_seed,
        // Evaluation worlds are the paper's: no near-goal starts.
        sim: SimConfig { near_goal_start_fraction: 0.0, ..t.cfg.sim.clone() },
        ..Default::default()
    };
    let r = crate::eval::evaluate(policy, &opts)
        .map_err(|e| TrainError::Other(format!("periodic evaluation (eval_every): {e}")))?;
    Ok(r.metrics)
}

fn metrics_row(t: &Trainer, r: &IterationReport, eval: Option<&crate::eval::Metrics>) -> String {
    let s = &t.collector.stats;
    let u = &r.update;
    let ent = u.term("entropy").unwrap_or(f64::NAN);
    let mut v: Vec<String> = vec![
        t.iteration.to_string(),
        t.env_steps.to_string(),
        format!("{:.3}", t.wall_s),
        format!("{:.6}", s.mean_return()),
        format!("{ent:.6}"),
        format!("{:.6}", s.rate(Outcome::Success)),
        format!("{:.6}", s.rate(Outcome::Collision)),
        format!("{:.6}", s.rate(Outcome::Timeout)),
        s.total.to_string(),
        format!("{:.6}", u.term("policy").unwrap_or(f64::NAN)),
        format!("{:.6}", u.term("value").unwrap_or(f64::NAN)),
        format!("{:.6}", -ent),
        format!("{:.6}", u.approx_kl),
        format!("{:.6}", u.clip_frac),
        format!("{:.6}", u.grad_norm),
        format!("{:.6}", u.critic_grad_norm),
        format!("{:.3e}", t.agent.adam.lr),
        format!("{:.1}", r.samples as f64 / (r.rollout_s + r.update_s).max(1e-9)),
        format!("{:.1}", (r.samples * t.cfg.epochs) as f64 / r.update_s.max(1e-9)),
    ];
    v.extend(t.modules.iter().map(|m| format!("{:.6}", u.term(m.name()).unwrap_or(0.0))));
    v.extend(t.modules.iter().flat_map(|m| m.metrics()).map(|(_, x)| format!("{x:.6}")));
    v.push(format!("{:.2}", t.collector.level()));
    match eval {
        Some(m) => v.extend([m.sr, m.cr, m.timeout, m.spl].iter().map(|x| format!("{x:.6}"))),
        None => v.extend(EVAL_COLUMNS.iter().map(|_| String::new())),
    }
    v.push(format!("{:.6}", u.term("grad_norm_ppo").unwrap_or(f64::NAN)));
    v.extend(t.modules.iter().map(|m| format!("{:.6}", u.term(&format!("grad_norm_{}", m.name())).unwrap_or(0.0))));
    v.join(",")
}

/// Keep header + rows with `iteration ≤ keep` (rows logged after the last checkpoint are replayed on resume).
/// A header written by an older build lacks the newest columns (always appended at the end): it becomes
/// `header`, so the resumed run's rows line up with a header again.
fn truncate_metrics(path: &Path, keep: u64, header: &str) -> std::io::Result<()> {
    let Ok(text) = std::fs::read_to_string(path) else { return Ok(()) };
    let mut out = String::new();
    for (i, line) in text.lines().enumerate() {
        let it: Option<u64> = line.split(',').next().and_then(|s| s.parse().ok());
        if i == 0 && line != header && header.starts_with(line) && header[line.len()..].starts_with(',') {
            out.push_str(header);
            out.push('\n');
        } else if i == 0 || it.is_some_and(|it| it <= keep) {
            out.push_str(line);
            out.push('\n');
        }
    }
    crate::model::atomic_write(path, out.as_bytes())
}

/// The process's Ctrl-C flag: set by the first SIGINT, registered once, so every `run` of a process (an
/// experiment trains several) sees it. After Ctrl-C, runs stop at their next iteration and checkpoint.
fn stop_flag() -> Arc<AtomicBool> {
    static FLAG: std::sync::OnceLock<Arc<AtomicBool>> = std::sync::OnceLock::new();
    Arc::clone(FLAG.get_or_init(|| {
        let flag = Arc::new(AtomicBool::new(false));
        let f = Arc::clone(&flag);
        // Fails only if another handler is installed already (e.g. by an embedding program); training then
        // simply cannot be interrupted gracefully.
        let _ = ctrlc::set_handler(move || f.store(true, Ordering::SeqCst));
        flag
    }))
}

/// On `--resume`, restore the experience buffers from `path` when it belongs to the checkpoint; otherwise say
/// why they start empty (the run then goes on, but not bit-exact with an uninterrupted one).
fn resume_experience(
    t: &mut Trainer,
    path: &Path,
    cfg: &TrainConfig,
    make_modules: &ModuleFactory,
) -> Result<(), TrainError> {
    if t.modules.is_empty() {
        return Ok(());
    }
    let why = if !path.exists() {
        format!(
            "there is no {} (it is not committed with a run, and not written with save_experience = \"never\" or \
             when a run is killed rather than stopped)",
            path.display()
        )
    } else {
        match t.load_experience(path) {
            Ok(()) => {
                let held: usize = t.modules.iter().map(|m| m.len()).sum();
                eprintln!("resumed the experience buffers ({held} samples) from {}", path.display());
                return Ok(());
            }
            Err(e) => {
                // A failed load may have restored some modules: start them all over.
                t.modules = make_modules(cfg).map_err(TrainError::Other)?;
                e.to_string()
            }
        }
    };
    eprintln!(
        "note: the experience buffers start empty, so this resumed run is not bit-exact with an uninterrupted \
         one: {why}"
    );
    Ok(())
}

/// Save the experience buffers into `out`. A failure is reported, not fatal: the checkpoint and the policy
/// still get written, and a later resume refills the buffers.
fn write_experience(t: &Trainer, out: &Path, announce: bool) {
    if t.modules.is_empty() {
        return;
    }
    let path = out.join(experience_state::FILE);
    let start = Instant::now();
    match t.save_experience(&path) {
        Ok(bytes) if announce => eprintln!(
            "saved the experience buffers for --resume: {:.1} MB in {:.1} s to {}",
            bytes as f64 / 1e6,
            start.elapsed().as_secs_f64(),
            path.display()
        ),
        Ok(_) => {}
        Err(e) => eprintln!("warning: the experience buffers were not saved ({e}); a resume will refill them"),
    }
}

/// Builds the experience modules a config switches on (e.g. `|c| rl::psil::experience_modules(c)`); the error
/// is shown to the user.
pub type ModuleFactory = dyn Fn(&TrainConfig) -> Result<Vec<Box<dyn ExperienceModule>>, String>;

/// Run `dfps-nav train`. Returns the trainer at the end (for tests and the CLI summary).
pub fn run(opts: &TrainOptions, make_modules: &ModuleFactory) -> Result<Trainer, TrainError> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| TrainError::Io { path: path.clone(), source }
    };
    std::fs::create_dir_all(&opts.out).map_err(io(&opts.out))?;
    let ck_path = opts.out.join(files::CHECKPOINT);
    let metrics_path = opts.out.join(files::METRICS);
    let mut trainer = if opts.resume {
        // A resumed run continues its own config (stored in the checkpoint); silently dropping a change the
        // user asked for would make the run look like something it is not.
        if !opts.overrides.is_empty() || opts.seed.is_some() || opts.init_from.is_some() {
            return Err(TrainError::Other(format!(
                "--resume continues {} with the config stored in its checkpoint; --set, --seed and --init-from \
                 cannot change a run half-way (only --steps can extend it). Start a new run in another --out \
                 directory instead",
                ck_path.display()
            )));
        }
        let ck = Checkpoint::load(&ck_path)?;
        let cfg = ck.config()?;
        super::memory::check_this_machine(&cfg)?;
        let mut t = Trainer::from_checkpoint(ck, opts.steps, make_modules(&cfg).map_err(TrainError::Other)?)?;
        truncate_metrics(&metrics_path, t.iteration, &metrics_header(&t.modules)).map_err(io(&metrics_path))?;
        resume_experience(&mut t, &opts.out.join(experience_state::FILE), &cfg, make_modules)?;
        t
    } else {
        // A fresh run would overwrite the checkpoint and truncate the log of whatever trained here before.
        if ck_path.exists() {
            let what = Checkpoint::load(&ck_path).map_or_else(
                |_| "a checkpoint".to_string(),
                |ck| format!("a checkpoint at {} env steps", ck.meta.env_steps),
            );
            return Err(TrainError::Other(format!(
                "{} already holds {what}; pass --resume to continue that run, or give a new run another --out \
                 directory (or delete this one to start over)",
                opts.out.display()
            )));
        }
        let mut cfg = TrainConfig::load(&opts.config, &opts.overrides)?;
        if let Some(s) = opts.seed {
            cfg.seed = s;
        }
        if let Some(s) = opts.steps {
            cfg.total_steps = s;
        }
        if let Some(p) = &opts.init_from {
            cfg.init_from = Some(p.clone());
        }
        // Before the replay buffers and the environments are built: a config too large for this machine
        // fails here with the key to lower, not in an allocation minutes later.
        if let Some((est, machine)) = super::memory::check_this_machine(&cfg)? {
            eprintln!(
                "memory: this config needs about {:.1} GB once its buffers are full (this machine: {:.1} GB with \
                 swap)",
                est.total() / 1e9,
                machine as f64 / 1e9
            );
        }
        let modules = make_modules(&cfg).map_err(TrainError::Other)?;
        Trainer::new(cfg, modules)?
    };
    std::fs::write(opts.out.join(files::CONFIG), trainer.cfg.to_toml()).map_err(io(&opts.out))?;
    let fresh_metrics = !opts.resume || !metrics_path.exists();
    let mut metrics = OpenOptions::new().create(true).append(true).open(&metrics_path).map_err(io(&metrics_path))?;
    if fresh_metrics {
        metrics.set_len(0).map_err(io(&metrics_path))?;
        writeln!(metrics, "{}", metrics_header(&trainer.modules)).map_err(io(&metrics_path))?;
    }

    let stop = stop_flag();
    let mut last_eval = String::new();
    let total = trainer.cfg.total_steps;
    let bar = if opts.progress {
        let b = indicatif::ProgressBar::new(total);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{elapsed_precise} [{bar:30}] {human_pos}/{human_len} steps · {msg}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
        );
        b.set_position(trainer.env_steps);
        b
    } else {
        indicatif::ProgressBar::hidden()
    };
    while trainer.env_steps < total && !stop.load(Ordering::SeqCst) {
        let r = trainer.iterate()?;
        let every = trainer.cfg.eval_every;
        let eval_now = every > 0 && (trainer.iteration % every == 0 || trainer.env_steps >= total);
        let mut eval = None;
        if eval_now {
            let policy = trainer.policy_model();
            let m = periodic_eval(&trainer, &policy)?;
            last_eval = format!(" · mean policy SR {:.1}% CR {:.1}%", 100.0 * m.sr, 100.0 * m.cr);
            let this = BestEval { iteration: trainer.iteration, env_steps: trainer.env_steps, sr: m.sr, cr: m.cr };
            if trainer.best_eval.is_none_or(|b| this.beats(&b)) {
                policy.save(&opts.out.join(files::BEST_POLICY))?;
                trainer.best_eval = Some(this);
            }
            eval = Some(m);
        }
        writeln!(metrics, "{}", metrics_row(&trainer, &r, eval.as_ref())).map_err(io(&metrics_path))?;
        metrics.flush().map_err(io(&metrics_path))?;
        let s = &trainer.collector.stats;
        bar.set_position(trainer.env_steps.min(total));
        bar.set_message(
            format!(
                "{:.0} steps/s · return {:.2} · success {:.1}% · collision {:.1}%",
                r.samples as f64 / (r.rollout_s + r.update_s).max(1e-9),
                s.mean_return(),
                100.0 * s.rate(Outcome::Success),
                100.0 * s.rate(Outcome::Collision)
            ) + &last_eval,
        );
        if trainer.cfg.checkpoint_every > 0 && trainer.iteration % trainer.cfg.checkpoint_every == 0 {
            if trainer.cfg.save_experience == SaveExperience::Checkpoint {
                write_experience(&trainer, &opts.out, false);
            }
            trainer.checkpoint().save(&ck_path)?;
            let _ = super::plot::plot_runs(std::slice::from_ref(&opts.out), &opts.out.join(files::CURVES));
        }
    }
    bar.finish();
    if trainer.cfg.save_experience != SaveExperience::Never {
        write_experience(&trainer, &opts.out, true);
    }
    trainer.checkpoint().save(&ck_path)?;
    trainer.policy_model().save(&opts.out.join(files::POLICY))?;
    super::plot::plot_runs(std::slice::from_ref(&opts.out), &opts.out.join(files::CURVES))
        .map_err(|e| TrainError::Other(format!("writing curves: {e}")))?;
    Ok(trainer)
}
