//! `dfps-nav bench train` and `dfps-nav bench infer`: throughput of the full training loop and of the update
//! alone, and batch-1 latency of the paper's actor, as one JSON object each.

use std::time::Instant;

use serde::Serialize;

use super::config::TrainConfig;
use super::train::{TrainError, Trainer};
use crate::model::PolicyModel;

/// Result of `bench train`.
#[derive(Debug, Clone, Serialize)]
pub struct TrainBench {
    /// Full loop (rollout + update) environment steps per second.
    pub env_steps_per_s: f64,
    /// Update samples (rollout samples × epochs) per second.
    pub update_samples_per_s: f64,
    /// Rollout alone, environment steps per second (simulator + policy forward).
    pub rollout_steps_per_s: f64,
    /// PPO epochs per update.
    pub epochs: usize,
    /// Parallel environments.
    pub num_envs: usize,
    /// Steps per env per rollout.
    pub rollout_len: usize,
    /// Minibatch size.
    pub minibatch_size: usize,
    /// Timed iterations (after one warm-up iteration).
    pub iterations: usize,
    /// Hidden layer widths.
    pub hidden: Vec<usize>,
    /// rayon threads.
    pub threads: usize,
    /// Build features that change numerics speed.
    pub features: Vec<&'static str>,
}

/// Compiled-in features relevant to speed.
pub fn features() -> Vec<&'static str> {
    let mut f = vec![];
    if cfg!(feature = "blas") {
        f.push("blas");
    }
    f
}

/// Time `iterations` training iterations after one warm-up, with the experience modules the config enables.
pub fn bench_train(cfg: TrainConfig, iterations: usize) -> Result<TrainBench, TrainError> {
    let modules = super::psil::experience_modules(&cfg).map_err(|e| TrainError::Other(e.to_string()))?;
    let mut t = Trainer::new(cfg.clone(), modules)?;
    t.iterate()?;
    let (mut roll, mut upd, mut n) = (0.0, 0.0, 0usize);
    for _ in 0..iterations.max(1) {
        let r = t.iterate()?;
        roll += r.rollout_s;
        upd += r.update_s;
        n += r.samples;
    }
    Ok(TrainBench {
        env_steps_per_s: n as f64 / (roll + upd),
        update_samples_per_s: (n * cfg.epochs) as f64 / upd,
        rollout_steps_per_s: n as f64 / roll,
        epochs: cfg.epochs,
        num_envs: cfg.num_envs,
        rollout_len: cfg.rollout_len,
        minibatch_size: cfg.minibatch_size,
        iterations: iterations.max(1),
        hidden: cfg.hidden.clone(),
        threads: rayon::current_num_threads(),
        features: features(),
    })
}

/// The paper-sized actor (`184 → 256 → 256 → 128 → 2`, tanh) with fixed random weights, as benchmarked;
/// `symmetric`: averaged over the square's 8 symmetries (`PolicyModel::symmetric`), as the shipped model is.
pub fn bench_model(symmetric: bool) -> PolicyModel {
    PolicyModel { symmetric, ..PolicyModel::random(0, 0.01) }
}

/// Result of `bench infer`.
#[derive(Debug, Clone, Serialize)]
pub struct InferBench {
    /// Median latency of one `PolicyModel::act` (µs).
    pub infer_us_p50: f64,
    /// 99th percentile (µs).
    pub infer_us_p99: f64,
    /// Calls timed.
    pub calls: usize,
    /// Actor widths.
    pub layer_sizes: Vec<usize>,
    /// Whether `act` averaged the actor over the 8 symmetries (8 passes).
    pub symmetric_actor: bool,
}

/// Batch-1 latency of the paper's actor (`184 → 256 → 256 → 128 → 2`, tanh) through `PolicyModel::act`,
/// on the calling thread.
pub fn bench_infer(calls: usize, symmetric: bool) -> InferBench {
    let model = bench_model(symmetric);
    let c = model.contract;
    let mut s = model.scratch();
    let obs: Vec<f32> = (0..c.obs_dim()).map(|i| ((i * 37 % 101) as f32) / 101.0).collect();
    for _ in 0..200 {
        std::hint::black_box(model.act(&obs, &mut s).ok());
    }
    let mut us: Vec<f64> = (0..calls.max(1))
        .map(|_| {
            let t = Instant::now();
            std::hint::black_box(model.act(std::hint::black_box(&obs), &mut s).ok());
            t.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    us.sort_by(|a, b| a.total_cmp(b));
    let q = |p: f64| us[((us.len() - 1) as f64 * p).round() as usize];
    InferBench {
        infer_us_p50: q(0.5),
        infer_us_p99: q(0.99),
        calls: us.len(),
        layer_sizes: model.actor.sizes(),
        symmetric_actor: model.symmetric,
    }
}
