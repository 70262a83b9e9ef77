//! `dfps-nav bench sim`: raw simulator throughput with random actions, LiDAR on, all obstacles.

use super::{Scenario, SimConfig, SimError, VecEnv};
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::Serialize;
use std::time::Instant;

/// Result of one simulator benchmark, printed as JSON by the CLI.
#[derive(Debug, Clone, Serialize)]
pub struct SimBench {
    /// Scenario family.
    pub scenario: String,
    /// Environments stepped in parallel.
    pub envs: usize,
    /// Steps per environment (timed).
    pub steps: usize,
    /// Rayon worker threads.
    pub threads: usize,
    /// Total environment steps per wall-clock second.
    pub env_steps_per_s: f64,
    /// Wall-clock seconds of the timed loop.
    pub seconds: f64,
    /// Episodes that ended during the timed loop.
    pub episodes: usize,
}

/// Step `envs` environments `steps` times with uniform random accelerations in `±a_max` (after a short
/// warm-up that is not timed).
pub fn run(cfg: &SimConfig, scenario: Scenario, envs: usize, steps: usize, seed: u64) -> Result<SimBench, SimError> {
    let mut venv = VecEnv::new(cfg, scenario, envs, seed)?;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed ^ 0xBE4C);
    let a_max = cfg.contract.a_max;
    let mut actions = vec![0.0f32; envs * 2];
    let fill =
        |rng: &mut Xoshiro256PlusPlus, a: &mut [f32]| a.iter_mut().for_each(|x| *x = rng.random_range(-a_max..a_max));
    for _ in 0..10 {
        fill(&mut rng, &mut actions);
        venv.step(&actions)?;
    }
    let mut episodes = 0;
    let t0 = Instant::now();
    for _ in 0..steps {
        fill(&mut rng, &mut actions);
        venv.step(&actions)?;
        episodes += venv.finished().len();
    }
    let seconds = t0.elapsed().as_secs_f64();
    Ok(SimBench {
        scenario: scenario.to_string(),
        envs,
        steps,
        threads: rayon::current_num_threads(),
        env_steps_per_s: (envs * steps) as f64 / seconds,
        seconds,
        episodes,
    })
}
