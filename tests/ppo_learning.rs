//! Evidence that the PPO loop learns, not just runs: on an easy scenario (`static-noh` with no discs — only
//! the map walls — and a 200-step horizon) a small network must reach ≥ 90% success over a 200-episode window
//! within 500k environment steps (measured: 89.5% at 160k, 99% at 240k steps with this seed). Seeded, so the outcome is reproducible; runs in the test profile (opt-level 2) in about a minute.

use dfps_nav::rl::config::TrainConfig;
use dfps_nav::rl::train::Trainer;
use dfps_nav::sim::Outcome;

/// Budget and settings are stated here and in docs/training.md.
pub const CONFIG: &str = r#"
scenario = "static-noh"
seed = 3
total_steps = 500000
num_envs = 32
rollout_len = 64
minibatch_size = 512
epochs = 4
hidden = [64, 64]
lr = 1e-3
anneal_lr = false
stats_window = 200
[sim]
horizon = 200
static_count = { lo = 0, hi = 0 }
"#;

#[test]
fn ppo_reaches_90_percent_success_on_easy_scenario() {
    let cfg = TrainConfig::from_toml_str(CONFIG, &[], "ppo_learning").unwrap();
    let budget = cfg.total_steps;
    let mut t = Trainer::new(cfg, Vec::new()).unwrap();
    let mut best = 0.0f64;
    while t.env_steps < budget {
        t.iterate().unwrap();
        let s = &t.collector.stats;
        if s.recent.len() == s.window {
            best = best.max(s.rate(Outcome::Success));
            if best >= 0.9 {
                break;
            }
        }
    }
    eprintln!("success {:.1}% after {} env steps ({} episodes)", 100.0 * best, t.env_steps, t.collector.stats.total);
    assert!(best >= 0.9, "PPO reached only {:.1}% success in {budget} env steps", 100.0 * best);
}
