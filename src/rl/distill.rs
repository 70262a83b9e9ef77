//! Distillation of the privileged oracle into the actor by DAgger (Ross, Gordon & Bagnell, 2011): not in the
//! paper, a warm start for it.
//!
//! Why: the oracle (`crate::mppi`, `eval --controller oracle`) succeeds in 99 % of `static` and `dynamic`
//! episodes with no collisions, while PPO with PSIL and FAL on this machine's budget stalls near 60 % (the
//! recipe issue, results/recipe). The student is the deployable actor — the same network, observation and
//! model file — so it sees only the scan, the goal and its velocity; the teacher sees the exact map, the moving
//! discs' futures and the geodesic distance to go. What the student cannot see it learns as an average over
//! what it cannot tell apart, so its SR is bounded by the oracle's and by how much of the teacher's decision
//! the observation determines.
//!
//! One iteration `k`:
//! 1. **Collect.** Run `episodes_per_iteration` training episodes (never evaluation worlds: the environment
//!    indices are below `eval::EVAL_ENV_INDEX`). At every step label the observation with the oracle's
//!    action; execute the oracle's action with probability `β_k = beta0 · beta_decay^k`, else the student's
//!    deterministic action (`PolicyModel::act`, what the robot runs). With β = 0 the states are exactly the
//!    ones the deployed student visits, which is DAgger's point: plain behaviour cloning (β = 1) never sees the
//!    student's own mistakes. At most `max_episode_steps` steps of an episode are labelled (a parked student
//!    would otherwise fill the set with one state).
//! 2. **Aggregate** the labels into one data set (all iterations).
//! 3. **Fit** the actor's mean to the labels by mean-squared error, `L = mean ‖u(o) − ā(o*)‖²`, where `ā`
//!    inverts the contract's squash (`clip`: the label itself, within ±a_max; `tanh`: atanh of it, clamped), over
//!    `epochs` passes of shuffled minibatches with Adam; with `symmetry_augment` each sample is seen under a
//!    random one of the square's 8 symmetries (the oracle commutes with them, so the label transforms with the
//!    observation). The observation normaliser is the initial model's, frozen.
//!
//! The student's own outcomes in the collection of an iteration with β = 0 are its on-policy success rate on
//! fresh training worlds: the progress figure of `distill.csv`.

use crate::eval::EVAL_ENV_INDEX;
use crate::model::{ModelError, PolicyModel};
use crate::mppi::{CostToGo, DiscPrediction, Mppi, MppiConfig};
use crate::nn::{clip_global_norm, zero_grads, Adam, MlpWork};
use crate::sim::{Env, Outcome, Scenario, SimConfig, SimError};
use indicatif::{ProgressBar, ProgressStyle};
use msg_bridge::contract::ActionSquash;
use msg_bridge::Symmetry;
use ndarray::Array2;
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};

/// Every setting of a distillation run (`dfps-nav distill --config`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DistillConfig {
    /// The simulator (its contract must match the initial model's; `goal` may differ, as in `init_from`).
    pub sim: SimConfig,
    /// Scenarios the episodes are drawn from, in turn.
    pub scenarios: Vec<Scenario>,
    /// DAgger iterations.
    pub iterations: usize,
    /// Episodes collected per iteration.
    pub episodes_per_iteration: usize,
    /// Labelled steps per episode at most (the episode is cut there).
    pub max_episode_steps: u32,
    /// Probability that the oracle, not the student, acts in iteration 0.
    pub beta0: f64,
    /// β's factor per iteration (0: the student drives from iteration 1 on, the usual DAgger choice).
    pub beta_decay: f64,
    /// Passes over the aggregated data set per iteration.
    pub epochs: usize,
    /// Minibatch size.
    pub minibatch_size: usize,
    /// Adam learning rate.
    pub lr: f32,
    /// Global gradient-norm clip.
    pub max_grad_norm: f64,
    /// See each sample under a random symmetry of the square.
    pub symmetry_augment: bool,
    /// The teacher's optimiser (the oracle of `eval --controller oracle`).
    pub mppi: MppiDistillConfig,
    /// Run seed: worlds, β draws, shuffling.
    pub seed: u64,
    /// Export with the symmetrised actor (`PolicyModel::symmetric`) or not; unset: the initial model's (a fresh
    /// actor: plain). With `symmetry_augment` the two are nearly the same function.
    pub symmetric_actor: Option<bool>,
    /// The initial student: a model file (its actor, log σ and normaliser). Unset: a fresh actor of the paper's
    /// size whose normaliser is fitted to iteration 0's observations. Its contract must be the run's but for
    /// the goal protocol and `agent_radius`, which become the run's.
    pub init: Option<PathBuf>,
}

/// The oracle's settings in a distillation config (`crate::mppi::MppiConfig`, whose defaults they are).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MppiDistillConfig {
    /// Candidate sequences per decision.
    pub samples: usize,
    /// Steps per rollout.
    pub horizon: usize,
    /// Moving discs the teacher knows: those within this distance, m (`MppiConfig::sensing_range`).
    pub sensing_range: Option<f32>,
    /// Extra radius of the moving discs for the teacher, m (`MppiConfig::dynamic_margin`).
    pub dynamic_margin: f32,
    /// How the teacher predicts the moving discs (`MppiConfig::prediction`): `exact`, `constant-velocity`
    /// (a tracker's straight lines) or `static`.
    pub prediction: DiscPrediction,
    /// Error on the teacher's disc velocities, m/s per axis (`MppiConfig::velocity_noise`).
    pub velocity_noise: f32,
}

impl Default for MppiDistillConfig {
    fn default() -> Self {
        let d = MppiConfig::default();
        Self {
            samples: d.samples,
            horizon: d.horizon,
            sensing_range: d.sensing_range,
            dynamic_margin: d.dynamic_margin,
            prediction: d.prediction,
            velocity_noise: d.velocity_noise,
        }
    }
}

impl Default for DistillConfig {
    fn default() -> Self {
        Self {
            sim: SimConfig::default(),
            scenarios: vec![Scenario::Static, Scenario::Dynamic],
            iterations: 8,
            episodes_per_iteration: 400,
            max_episode_steps: 400,
            beta0: 1.0,
            beta_decay: 0.0,
            epochs: 4,
            minibatch_size: 256,
            lr: 3e-4,
            max_grad_norm: 1.0,
            symmetry_augment: true,
            mppi: MppiDistillConfig::default(),
            seed: 1,
            symmetric_actor: None,
            init: None,
        }
    }
}

/// Why distillation could not run.
#[derive(Debug, thiserror::Error)]
pub enum DistillError {
    /// The initial model is unusable or does not fit the simulator.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The simulator could not generate an episode.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// The config asks for nothing or for something contradictory.
    #[error("invalid distillation config: {0}")]
    Config(String),
    /// The learning curve could not be drawn.
    #[error("drawing distill.svg: {0}")]
    Plot(String),
    /// The output could not be written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The error.
        source: std::io::Error,
    },
}

impl DistillConfig {
    /// Load `path` and apply `--set` overrides, as `train` does.
    pub fn load(path: &Path, overrides: &[String]) -> Result<Self, DistillError> {
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| DistillError::Io { path: origin.clone(), source })?;
        let table = super::config::toml_with_overrides(&text, overrides, &origin)
            .map_err(|e| DistillError::Config(e.to_string()))?;
        let cfg: Self =
            table.try_into().map_err(|e: toml::de::Error| DistillError::Config(format!("{origin}: {e}")))?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// The initial student ([`DistillConfig::init`]).
    pub fn initial_model(&self) -> Result<PolicyModel, DistillError> {
        match &self.init {
            Some(p) => Ok(PolicyModel::load(p)?),
            None => {
                let c = self.sim.contract;
                let mut rng = Xoshiro256PlusPlus::seed_from_u64(self.seed);
                let sizes = [c.obs_dim(), 256, 256, 128, 2];
                Ok(PolicyModel {
                    actor: crate::nn::Mlp::new(&sizes, crate::nn::Activation::Tanh, 0.01, &mut rng),
                    obs_mean: vec![0.0; c.obs_dim()],
                    obs_var: vec![1.0; c.obs_dim()],
                    contract: c,
                    ..PolicyModel::random(self.seed, 0.01)
                })
            }
        }
    }

    /// Reject settings that cannot mean what they say.
    pub fn validate(&self) -> Result<(), DistillError> {
        let bad = |m: &str| Err(DistillError::Config(m.into()));
        if self.scenarios.is_empty() {
            return bad("scenarios is empty: name at least one of static, dynamic, static-noh, dynamic-noh");
        }
        if self.iterations == 0 || self.episodes_per_iteration == 0 || self.max_episode_steps == 0 {
            return bad("iterations, episodes_per_iteration and max_episode_steps must be >= 1");
        }
        if self.epochs == 0 || self.minibatch_size == 0 {
            return bad("epochs and minibatch_size must be >= 1");
        }
        if !(0.0..=1.0).contains(&self.beta0) || !(0.0..=1.0).contains(&self.beta_decay) {
            return bad("beta0 and beta_decay must be in [0, 1]");
        }
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return bad("lr must be > 0");
        }
        if self.symmetry_augment && !self.sim.contract.supports_symmetry() {
            return bad("symmetry_augment needs sim.contract.n_beams divisible by 4");
        }
        self.sim.validate().map_err(DistillError::Config)?;
        self.oracle().validate().map_err(DistillError::Config)
    }

    /// The teacher's full settings.
    pub fn oracle(&self) -> MppiConfig {
        MppiConfig {
            samples: self.mppi.samples,
            horizon: self.mppi.horizon,
            sensing_range: self.mppi.sensing_range,
            dynamic_margin: self.mppi.dynamic_margin,
            prediction: self.mppi.prediction,
            velocity_noise: self.mppi.velocity_noise,
            ..MppiConfig::default()
        }
    }

    /// β of iteration `k`.
    pub fn beta(&self, k: usize) -> f64 {
        if k == 0 {
            self.beta0
        } else {
            self.beta0 * self.beta_decay.powi(k as i32)
        }
    }
}

/// The labelled states of one or more episodes: raw observations (row-major) and the oracle's actions.
#[derive(Debug, Default, Clone)]
pub struct Labels {
    /// Observations, `obs_dim` floats each.
    pub obs: Vec<f32>,
    /// The oracle's action for each.
    pub actions: Vec<[f32; 2]>,
}

impl Labels {
    /// Number of labelled states.
    pub fn len(&self) -> usize {
        self.actions.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }

    fn extend(&mut self, other: Labels) {
        self.obs.extend(other.obs);
        self.actions.extend(other.actions);
    }
}

/// One iteration's collection, as `distill.csv` records it.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct IterationStats {
    /// Iteration, from 0.
    pub iteration: usize,
    /// β of the collection.
    pub beta: f64,
    /// Episodes that ended in success / collision within `max_episode_steps`.
    pub successes: usize,
    /// See `successes`.
    pub collisions: usize,
    /// Episodes collected.
    pub episodes: usize,
    /// States labelled this iteration.
    pub labels: usize,
    /// Size of the aggregated set.
    pub dataset: usize,
    /// Mean-squared error over the last epoch.
    pub loss: f64,
}

/// Run episode `e` of iteration `k` and label its states.
fn collect_episode(
    model: &PolicyModel,
    cfg: &DistillConfig,
    k: usize,
    e: usize,
) -> Result<(Labels, Option<Outcome>), DistillError> {
    let n = cfg.episodes_per_iteration;
    let index = k * n + e;
    debug_assert!(index < EVAL_ENV_INDEX);
    let scenario = cfg.scenarios[e % cfg.scenarios.len()];
    let mut env = Env::new(&cfg.sim, scenario, cfg.seed, index)?;
    env.reset_to(0)?;
    let world = env.world().clone();
    let seed = cfg.seed ^ (index as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut oracle =
        Mppi::new(cfg.oracle(), cfg.sim.contract, cfg.sim.reward.r_safe, seed).map_err(DistillError::Config)?;
    let field = CostToGo::for_sim(&world, &cfg.sim);
    let beta = cfg.beta(k);
    let mut scratch = model.scratch();
    let mut obs = vec![0.0; cfg.sim.contract.obs_dim()];
    let mut labels = Labels::default();
    for _ in 0..cfg.max_episode_steps {
        env.observe(&mut obs);
        let teacher = oracle.decide_oracle(env.world(), &field, env.position(), env.velocity());
        labels.obs.extend_from_slice(&obs);
        labels.actions.push(teacher);
        let a = if beta >= 1.0 || (beta > 0.0 && rng.random::<f64>() < beta) {
            teacher
        } else {
            model.act(&obs, &mut scratch)?
        };
        if let Some(record) = env.step(a).record {
            return Ok((labels, Some(record.outcome)));
        }
    }
    Ok((labels, None))
}

/// The actor's target pre-squash output for an executed action `a` (module docs, step 3).
fn unsquash(squash: ActionSquash, a_max: f32, a: [f32; 2]) -> [f32; 2] {
    match squash {
        ActionSquash::Clip => [a[0].clamp(-a_max, a_max), a[1].clamp(-a_max, a_max)],
        ActionSquash::Tanh => a.map(|x| (x / a_max).clamp(-0.995, 0.995).atanh()),
    }
}

/// Fit `model`'s actor to `data` for `cfg.epochs` passes; returns the last pass's mean-squared error.
fn fit(
    model: &mut PolicyModel,
    data: &Labels,
    cfg: &DistillConfig,
    adam: &mut Adam,
    rng: &mut Xoshiro256PlusPlus,
) -> f64 {
    let d = model.actor.inputs();
    let c = model.contract;
    let mb = cfg.minibatch_size.min(data.len()).max(1);
    let mut order: Vec<usize> = (0..data.len()).collect();
    let mut x = Array2::<f32>::zeros((mb, d));
    let mut d_out = Array2::<f32>::zeros((mb, 2));
    let mut raw = vec![0.0f32; d];
    let mut work = MlpWork::default();
    let mut grads = model.actor.zeros_like();
    let mut last = 0.0;
    for _ in 0..cfg.epochs {
        // Fisher–Yates with the run's generator: the same seed gives the same passes.
        for i in (1..order.len()).rev() {
            order.swap(i, rng.random_range(0..=i));
        }
        let (mut sum, mut count) = (0.0f64, 0usize);
        for chunk in order.chunks_exact(mb) {
            let mut targets = Vec::with_capacity(mb);
            for (row, &i) in chunk.iter().enumerate() {
                let o = &data.obs[i * d..(i + 1) * d];
                let mut a = data.actions[i];
                let g = if cfg.symmetry_augment {
                    Symmetry::ALL[rng.random_range(0..Symmetry::ALL.len())]
                } else {
                    Symmetry::IDENTITY
                };
                if g == Symmetry::IDENTITY {
                    raw.copy_from_slice(o);
                } else {
                    c.transform_observation(g, o, &mut raw);
                    a = g.apply(a);
                }
                model.normalize_into(&raw, x.row_mut(row).as_slice_mut().expect("standard layout"));
                targets.push(unsquash(c.action_squash, c.a_max, a));
            }
            let out = model.actor.forward(x.view(), &mut work);
            for (row, t) in targets.iter().enumerate() {
                for j in 0..2 {
                    let mut e = out[[row, j]] - t[j];
                    // A label at the clip bound is met by any output beyond it: the executed action is the same.
                    if c.action_squash == ActionSquash::Clip && t[j].abs() >= c.a_max - 1e-6 && e * t[j] > 0.0 {
                        e = 0.0;
                    }
                    sum += (e * e) as f64;
                    d_out[[row, j]] = 2.0 * e / mb as f32;
                }
            }
            count += mb;
            zero_grads(&mut grads);
            model.actor.backward(x.view(), d_out.view(), &mut work, &mut grads);
            let mut g = crate::nn::layer_tensors_mut(&mut grads);
            clip_global_norm(&mut g, cfg.max_grad_norm);
            let g: Vec<&[f32]> = g.into_iter().map(|t| &*t).collect();
            adam.step(&mut model.actor.tensors_mut(), &g);
        }
        last = sum / (count.max(1) * 2) as f64;
    }
    last
}

/// Set a fresh model's normaliser to the mean and variance of `data`'s observations (in f64).
fn fit_normalizer(model: &mut PolicyModel, data: &Labels) {
    let d = model.actor.inputs();
    let n = data.len().max(1) as f64;
    let mut mean = vec![0.0f64; d];
    let mut sq = vec![0.0f64; d];
    for row in data.obs.chunks_exact(d) {
        for ((m, s), &x) in mean.iter_mut().zip(&mut sq).zip(row) {
            *m += x as f64;
            *s += (x as f64) * (x as f64);
        }
    }
    model.obs_mean = mean.iter().map(|m| (m / n) as f32).collect();
    model.obs_var = mean.iter().zip(&sq).map(|(m, s)| ((s / n) - (m / n) * (m / n)).max(0.0) as f32).collect();
}

/// One curve of `distill.svg`: label, points, colour.
type Series<'a> = (&'a str, Vec<(f64, f64)>, plotters::style::RGBColor);

/// Draw the student's on-policy success and collision rates and the fit's error against the iteration
/// (`distill.svg`): the run's learning curve.
fn plot(rows: &[IterationStats], path: &Path) -> Result<(), String> {
    use plotters::prelude::*;
    let root = SVGBackend::new(path, (800, 500)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let n = rows.len().max(2) as f64 - 1.0;
    let mut chart = ChartBuilder::on(&root)
        .caption("DAgger: the student's own episodes (β = 0) and the fit's error", ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(45)
        .build_cartesian_2d(0.0..n, 0.0..1.0)
        .map_err(|e| e.to_string())?;
    chart.configure_mesh().x_desc("iteration").draw().map_err(|e| e.to_string())?;
    let rate = |f: fn(&IterationStats) -> usize| -> Vec<(f64, f64)> {
        rows.iter().map(|r| (r.iteration as f64, f(r) as f64 / r.episodes.max(1) as f64)).collect()
    };
    let series: [Series<'_>; 3] = [
        ("success rate", rate(|r| r.successes), GREEN),
        ("collision rate", rate(|r| r.collisions), RED),
        ("MSE of the fit", rows.iter().map(|r| (r.iteration as f64, r.loss.min(1.0))).collect(), BLUE),
    ];
    for (label, pts, color) in series {
        chart
            .draw_series(LineSeries::new(pts, color.stroke_width(2)))
            .map_err(|e| e.to_string())?
            .label(label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| e.to_string())?;
    root.present().map_err(|e| e.to_string())
}

/// Distil the oracle into `model` (the initial actor and its frozen normaliser) for `cfg.iterations`
/// iterations, writing `out/policy.safetensors`, a row of `out/distill.csv` and the curve `out/distill.svg`
/// after each. With `progress`, a bar on stderr counts each collection's episodes; `on_iteration` sees each
/// iteration's figures (the CLI's summary line).
pub fn distill(
    mut model: PolicyModel,
    cfg: &DistillConfig,
    out: &Path,
    progress: bool,
    mut on_iteration: impl FnMut(&IterationStats),
) -> Result<PolicyModel, DistillError> {
    cfg.validate()?;
    // The agent's radius is the run's, as with `init_from`: the ranges keep their meaning, the world changes.
    model.contract.agent_radius = cfg.sim.contract.agent_radius;
    model.check_contract(&cfg.sim.contract)?;
    // The goal protocol and look-ahead are the run's, as with `init_from`.
    model.contract.goal = cfg.sim.contract.goal;
    model.contract.lookahead_distance = cfg.sim.contract.lookahead_distance;
    if let Some(on) = cfg.symmetric_actor {
        model.set_symmetric(on).map_err(DistillError::Config)?;
    }
    let io = |p: &Path| {
        let path = p.display().to_string();
        move |source| DistillError::Io { path, source }
    };
    std::fs::create_dir_all(out).map_err(io(out))?;
    let toml = toml::to_string(cfg).map_err(|e| DistillError::Config(e.to_string()))?;
    model.info.config = toml.clone();
    model.info.git_commit = super::train::git_commit();
    std::fs::write(out.join("config.toml"), toml).map_err(io(&out.join("config.toml")))?;
    let csv_path = out.join("distill.csv");
    let mut csv = std::fs::File::create(&csv_path).map_err(io(&csv_path))?;
    writeln!(csv, "iteration,beta,episodes,successes,collisions,labels,dataset,loss").map_err(io(&csv_path))?;
    let mut data = Labels::default();
    let mut rows = Vec::new();
    let mut adam = Adam::new(cfg.lr, 0.9, 0.999, 1e-8);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(cfg.seed);
    for k in 0..cfg.iterations {
        let bar = if progress { ProgressBar::new(cfg.episodes_per_iteration as u64) } else { ProgressBar::hidden() };
        bar.set_style(
            ProgressStyle::with_template("distill {msg} [{bar:30}] {pos}/{len} episodes ({eta})")
                .expect("valid template")
                .progress_chars("=> "),
        );
        bar.set_message(format!("{}/{}", k + 1, cfg.iterations));
        let episodes: Vec<(Labels, Option<Outcome>)> = (0..cfg.episodes_per_iteration)
            .into_par_iter()
            .map(|e| {
                let r = collect_episode(&model, cfg, k, e);
                bar.inc(1);
                r
            })
            .collect::<Result<_, _>>()?;
        bar.finish_and_clear();
        let mut stats =
            IterationStats { iteration: k, beta: cfg.beta(k), episodes: episodes.len(), ..Default::default() };
        for (labels, outcome) in episodes {
            stats.successes += usize::from(outcome == Some(Outcome::Success));
            stats.collisions += usize::from(outcome == Some(Outcome::Collision));
            stats.labels += labels.len();
            model.info.env_steps += labels.len() as u64;
            data.extend(labels);
        }
        stats.dataset = data.len();
        if k == 0 && cfg.init.is_none() {
            fit_normalizer(&mut model, &data);
        }
        stats.loss = fit(&mut model, &data, cfg, &mut adam, &mut rng);
        let s = &stats;
        writeln!(
            csv,
            "{},{},{},{},{},{},{},{:.6}",
            s.iteration, s.beta, s.episodes, s.successes, s.collisions, s.labels, s.dataset, s.loss
        )
        .map_err(io(&csv_path))?;
        model.save(&out.join("policy.safetensors"))?;
        rows.push(stats);
        plot(&rows, &out.join("distill.svg")).map_err(DistillError::Plot)?;
        on_iteration(&stats);
    }
    Ok(model)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A run small enough for a unit test: two iterations of four short episodes.
    fn tiny(out_seed: u64) -> DistillConfig {
        DistillConfig {
            iterations: 2,
            episodes_per_iteration: 4,
            max_episode_steps: 25,
            epochs: 2,
            minibatch_size: 32,
            mppi: MppiDistillConfig { samples: 16, horizon: 5, ..Default::default() },
            seed: out_seed,
            ..DistillConfig::default()
        }
    }

    #[test]
    fn labels_are_the_squashs_inverse() {
        assert_eq!(unsquash(ActionSquash::Clip, 1.0, [0.3, -1.0]), [0.3, -1.0]);
        let t = unsquash(ActionSquash::Tanh, 2.0, [1.0, -2.0]);
        assert!((2.0 * t[0].tanh() - 1.0).abs() < 1e-6);
        // A saturated label gets a finite target near the bound.
        assert!(t[1].is_finite() && 2.0 * t[1].tanh() < -1.98);
    }

    #[test]
    fn beta_is_beta0_then_decays() {
        let c = DistillConfig { beta0: 0.8, beta_decay: 0.5, ..DistillConfig::default() };
        assert_eq!([c.beta(0), c.beta(1), c.beta(2)], [0.8, 0.4, 0.2]);
        // The default is DAgger's usual choice: the teacher drives only the first collection.
        let d = DistillConfig::default();
        assert_eq!([d.beta(0), d.beta(1)], [1.0, 0.0]);
    }

    #[test]
    fn the_teachers_prediction_comes_from_the_config() {
        let path = std::env::temp_dir().join(format!("dfps_distill_prediction_{}.toml", std::process::id()));
        std::fs::write(&path, "[mppi]\nprediction = \"constant-velocity\"\nsensing_range = 1.0\n").unwrap();
        let c = DistillConfig::load(&path, &["mppi.velocity_noise=0.1".into()]).unwrap();
        let o = c.oracle();
        assert_eq!(
            (o.prediction, o.sensing_range, o.velocity_noise),
            (DiscPrediction::ConstantVelocity, Some(1.0), 0.1)
        );
        assert!(DistillConfig::load(&path, &["mppi.prediction=\"sideways\"".into()]).is_err());
        assert!(DistillConfig::load(&path, &["mppi.velocity_noise=-1.0".into()]).is_err());
        std::fs::remove_file(&path).ok();
        assert_eq!(DistillConfig::default().oracle().prediction, DiscPrediction::Exact);
    }

    #[test]
    fn configs_that_mean_nothing_are_refused() {
        for bad in [
            DistillConfig { scenarios: vec![], ..DistillConfig::default() },
            DistillConfig { iterations: 0, ..DistillConfig::default() },
            DistillConfig { beta0: 1.5, ..DistillConfig::default() },
            DistillConfig { lr: f32::NAN, ..DistillConfig::default() },
            DistillConfig { mppi: MppiDistillConfig { samples: 1, ..Default::default() }, ..DistillConfig::default() },
        ] {
            assert!(matches!(bad.validate(), Err(DistillError::Config(_))), "{bad:?}");
        }
    }

    /// Fitting pulls the actor toward the oracle's labels: the mean-squared error on a fixed set falls.
    #[test]
    fn fitting_lowers_the_error_on_the_labels() {
        // Without the symmetry augmentation each pass sees the same samples, so the fit can be checked alone.
        let cfg = DistillConfig { epochs: 1, minibatch_size: 64, lr: 1e-3, symmetry_augment: false, ..tiny(3) };
        let mut model = cfg.initial_model().unwrap();
        let mut data = Labels::default();
        for e in 0..4 {
            data.extend(collect_episode(&model, &cfg, 0, e).unwrap().0);
        }
        assert!(data.len() >= 64, "{} labels", data.len());
        fit_normalizer(&mut model, &data);
        let mut adam = Adam::new(cfg.lr, 0.9, 0.999, 1e-8);
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
        let first = fit(&mut model, &data, &cfg, &mut adam, &mut rng);
        let mut last = first;
        for _ in 0..30 {
            last = fit(&mut model, &data, &cfg, &mut adam, &mut rng);
        }
        assert!(last < 0.5 * first, "MSE {first} -> {last}");
    }

    /// A run writes its files after every iteration, and the same seed gives the same model, byte for byte.
    #[test]
    fn a_run_is_reproducible_and_writes_its_files() {
        let run = |seed: u64| {
            let dir = tempfile::tempdir().unwrap();
            let cfg = tiny(seed);
            let mut seen = Vec::new();
            distill(cfg.initial_model().unwrap(), &cfg, dir.path(), false, |s| seen.push(*s)).unwrap();
            assert!(std::fs::read_to_string(dir.path().join("distill.svg")).unwrap().contains("<svg"));
            assert_eq!(seen.len(), 2);
            assert_eq!(seen[0].beta, 1.0);
            assert!(seen[1].dataset > seen[0].dataset);
            let csv = std::fs::read_to_string(dir.path().join("distill.csv")).unwrap();
            assert_eq!(csv.lines().count(), 3, "{csv}");
            let cfg_back: DistillConfig =
                toml::from_str(&std::fs::read_to_string(dir.path().join("config.toml")).unwrap()).unwrap();
            assert_eq!(cfg_back, cfg);
            let model = PolicyModel::load(&dir.path().join("policy.safetensors")).unwrap();
            (model.actor, model.obs_mean)
        };
        let a = run(5);
        assert_eq!(a, run(5));
        assert_ne!(a.0, run(6).0);
    }
}
