//! `dfps-nav bench controller`: what one decision of each controller costs, on the observations and worlds of
//! a real `dynamic` episode set, alone on one core and with every core busy doing the same.

use super::{Controller, EVAL_ENV_INDEX};
use crate::model::PolicyModel;
use crate::mppi::{CostToGo, Mppi};
use crate::sim::{Env, Scenario, SimConfig};
use rayon::prelude::*;
use serde::Serialize;
use std::time::Instant;

/// The figures `bench controller --json` prints.
#[derive(Debug, Clone, Serialize)]
pub struct ControllerBench {
    /// `policy`, `mppi` or `oracle`.
    pub controller: &'static str,
    /// Decisions timed per thread.
    pub decisions: usize,
    /// One thread alone: median and 99th percentile of one decision, µs.
    pub decision_us_p50: f64,
    /// See `decision_us_p50`.
    pub decision_us_p99: f64,
    /// Every core deciding at once (one controller per thread), µs.
    pub all_cores_decision_us_p50: f64,
    /// See `all_cores_decision_us_p50`.
    pub all_cores_decision_us_p99: f64,
    /// Threads in the all-cores phase.
    pub threads: usize,
}

/// Time `decisions` decisions of `controller` (the model's policy for `Controller::Policy`) along episodes of
/// `dynamic` driven by that controller, first on one thread, then on every rayon thread at once.
pub fn bench_controller(
    model: &PolicyModel,
    controller: Controller,
    sim: &SimConfig,
    decisions: usize,
) -> Result<ControllerBench, String> {
    let one = time_decisions(model, controller, sim, decisions, 0)?;
    let threads = rayon::current_num_threads();
    let all: Vec<Vec<f64>> = (0..threads)
        .into_par_iter()
        .map(|t| time_decisions(model, controller, sim, decisions, t as u64 + 1))
        .collect::<Result<_, _>>()?;
    let (p50, p99) = percentiles(one);
    let (a50, a99) = percentiles(all.into_iter().flatten().collect());
    Ok(ControllerBench {
        controller: controller.name(),
        decisions,
        decision_us_p50: p50,
        decision_us_p99: p99,
        all_cores_decision_us_p50: a50,
        all_cores_decision_us_p99: a99,
        threads,
    })
}

fn time_decisions(
    model: &PolicyModel,
    controller: Controller,
    sim: &SimConfig,
    decisions: usize,
    stream: u64,
) -> Result<Vec<f64>, String> {
    let mut env = Env::new(sim, Scenario::Dynamic, 4040 + stream, EVAL_ENV_INDEX).map_err(|e| e.to_string())?;
    let mut scratch = model.scratch();
    let mut obs = vec![0.0; sim.contract.obs_dim()];
    let mut out = Vec::with_capacity(decisions);
    let new_mppi = |seed| match controller {
        Controller::Mppi(c) | Controller::Oracle(c) => Mppi::new(c, sim.contract, sim.reward.r_safe, seed).map(Some),
        Controller::Policy => Ok(None),
    };
    let mut mppi = new_mppi(stream)?;
    let mut field = CostToGo::for_sim(env.world(), sim);
    while out.len() < decisions {
        env.observe(&mut obs);
        let t0 = Instant::now();
        let a = match (&mut mppi, controller) {
            (Some(m), Controller::Oracle(_)) => m.decide_oracle(env.world(), &field, env.position(), env.velocity()),
            (Some(m), _) => m.decide_from_observation(&obs, None),
            (None, _) => model.act(&obs, &mut scratch).map_err(|e| e.to_string())?,
        };
        out.push(t0.elapsed().as_secs_f64() * 1e6);
        if env.step(a).record.is_some() {
            env.reset_next().map_err(|e| e.to_string())?;
            field = CostToGo::for_sim(env.world(), sim);
            mppi = new_mppi(stream + out.len() as u64)?;
        }
    }
    Ok(out)
}

fn percentiles(mut v: Vec<f64>) -> (f64, f64) {
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    (at(0.5), at(0.99))
}
