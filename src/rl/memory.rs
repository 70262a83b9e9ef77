//! What a training config will hold in memory, checked before anything is allocated.
//!
//! A slip such as `--set num_envs=10000000` or `--set hidden=[100000000]` used to have the trainer allocate
//! until the machine ran out: an abort ("memory allocation of … bytes failed") or the OOM killer, sometimes
//! after minutes of building environments. [`MemoryEstimate`] adds up the large arrays a run fills, from the
//! config alone; [`check_fits`] refuses a config when that exceeds the machine's memory and swap, and names
//! the keys that drive the largest part.
//!
//! The estimate counts each array at the size a long run reaches: replay buffers at capacity, and every
//! environment's episode in progress at `sim.horizon` steps, which each timed-out episode reaches. It
//! leaves out the environments' own state and allocator slack. On `configs/ppo.toml` after one iteration it
//! came within 5 % of the measured resident set (docs/training.md, "Configuration"). A config is refused
//! only when the estimate exceeds memory and swap together, so what is refused could not run here.

use super::config::{ConfigError, TrainConfig};

/// Bytes of one `f32`.
const F32: f64 = 4.0;

/// The large allocations of one training run, in bytes (as `f64`: products of config values such as
/// `usize::MAX × usize::MAX` stay finite and ordered, and every realistic size is an exact integer).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MemoryEstimate {
    /// Rollout storage: `num_envs × rollout_len` samples (observation, action, log-prob, value, reward,
    /// advantage, return, final value, two flags).
    pub rollout: f64,
    /// The episode in progress of every environment, kept for PSIL/FAL: `num_envs × sim.horizon` steps
    /// (observation, action, reward, velocity).
    pub trajectories: f64,
    /// Actor and critic parameters, their gradients and Adam's two moments (`hidden`).
    pub networks: f64,
    /// One update's largest batch with the activations and deltas of both networks: the PPO minibatch
    /// (`minibatch_size`, at most the rollout) or a module's batch (`*_batch_size`, at most its buffer).
    pub update: f64,
    /// PSIL, FAL and SIL replay buffers at capacity (`*_buffer_size`), for the modules the config enables.
    pub replay: f64,
}

impl MemoryEstimate {
    /// The estimate for `cfg`.
    pub fn of(cfg: &TrainConfig) -> Self {
        let n = |v: usize| v as f64;
        let d = n(cfg.sim.contract.obs_dim());
        let envs = n(cfg.num_envs);
        let samples = envs * n(cfg.rollout_len);
        // Obs (d), action (2), six scalar columns, two flags.
        let rollout = samples * ((d + 2.0 + 6.0) * F32 + 2.0);
        // Obs (d), action (2), reward, velocity (2).
        let trajectories = envs * n(cfg.sim.horizon as usize) * ((d + 5.0) * F32);

        let widths = |out: usize| -> Vec<f64> {
            std::iter::once(d).chain(cfg.hidden.iter().map(|&h| n(h))).chain(std::iter::once(n(out))).collect()
        };
        let (actor, critic) = (widths(2), widths(1));
        let params = |w: &[f64]| -> f64 { w.windows(2).map(|p| p[0] * p[1] + p[1]).sum() };
        let networks = 4.0 * F32 * (params(&actor) + params(&critic));

        // Per batch row: the observation and action, then activations and deltas of every layer.
        let outputs = |w: &[f64]| -> f64 { w[1..].iter().sum() };
        let per_row = (d + 2.0) * F32 + 2.0 * F32 * (outputs(&actor) + outputs(&critic));
        let modules = cfg.experience_modules_on();
        let rows = modules
            .iter()
            .map(|m| n(m.buffer_size).min(n(m.batch_size)))
            .chain(std::iter::once(n(cfg.minibatch_size).min(samples)))
            .fold(0.0, f64::max);
        let update = rows * per_row;

        // Replay samples are compact: goal and velocity as f16, action as f16, one byte a LiDAR range.
        let replay_sample = 6.0 * 2.0 + n(cfg.sim.contract.scan_len());
        let replay = modules.iter().map(|m| n(m.buffer_size) * replay_sample).sum();
        Self { rollout, trajectories, networks, update, replay }
    }

    /// All parts together.
    pub fn total(&self) -> f64 {
        self.rollout + self.trajectories + self.networks + self.update + self.replay
    }

    /// Each part with the config keys that set its size, largest first.
    pub fn parts(&self) -> Vec<(&'static str, &'static str, f64)> {
        let mut p = vec![
            ("rollout storage", "num_envs or rollout_len", self.rollout),
            ("episode trajectories", "num_envs or sim.horizon", self.trajectories),
            ("networks and optimiser", "hidden", self.networks),
            ("update batch", "minibatch_size, *_batch_size or hidden", self.update),
            ("replay buffers", "psil/fal/sil_buffer_size", self.replay),
        ];
        p.sort_by(|a, b| b.2.total_cmp(&a.2));
        p
    }
}

/// Refuse `cfg` when its [`MemoryEstimate`] exceeds `machine_bytes` (memory and swap), naming the largest
/// part and the keys to lower.
pub fn check_fits(cfg: &TrainConfig, machine_bytes: u64) -> Result<MemoryEstimate, ConfigError> {
    let est = MemoryEstimate::of(cfg);
    if est.total() <= machine_bytes as f64 {
        return Ok(est);
    }
    let gb = |b: f64| b / 1e9;
    let all = est.parts();
    // The parts that matter (at least 1 % of the total), largest first.
    let parts: Vec<String> = all
        .iter()
        .filter(|p| p.2 >= est.total() / 100.0)
        .map(|(what, keys, b)| format!("{what} {:.1} GB ({keys})", gb(*b)))
        .collect();
    let (_, keys, _) = all[0];
    Err(ConfigError::Invalid(format!(
        "this config needs about {:.1} GB, more than this machine's {:.1} GB of memory and swap: {}; lower {keys}",
        gb(est.total()),
        gb(machine_bytes as f64),
        parts.join(", ")
    )))
}

/// Memory plus swap of this machine, bytes (`/proc/meminfo`); `None` where it cannot be read (then no
/// check is made).
pub fn machine_bytes() -> Option<u64> {
    let info = std::fs::read_to_string("/proc/meminfo").ok()?;
    let kb = |key: &str| -> Option<u64> {
        info.lines().find(|l| l.starts_with(key))?.split_whitespace().nth(1)?.parse::<u64>().ok()
    };
    Some((kb("MemTotal:")? + kb("SwapTotal:").unwrap_or(0)) * 1024)
}

/// [`check_fits`] against this machine, where its memory can be read: the estimate and the machine's
/// bytes, or `None` where `/proc/meminfo` cannot be read (then nothing is checked).
pub fn check_this_machine(cfg: &TrainConfig) -> Result<Option<(MemoryEstimate, u64)>, ConfigError> {
    match machine_bytes() {
        Some(m) => check_fits(cfg, m).map(|e| Some((e, m))),
        None => Ok(None),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GB: u64 = 1_000_000_000;

    /// The paper's DFPS-Nav: PPO's defaults with PSIL and FAL on.
    fn dfps() -> TrainConfig {
        TrainConfig { lambda_psil: 1.0, lambda_fal: 0.1, ..Default::default() }
    }

    #[test]
    fn the_paper_config_is_counted_part_by_part() {
        let c = dfps();
        let e = MemoryEstimate::of(&c);
        // 600 envs × 200 steps of 184-float observations, and 600 × 1000-step trajectories.
        assert_eq!(e.rollout, (600 * 200 * ((184 + 8) * 4 + 2)) as f64);
        assert_eq!(e.trajectories, (600 * 1000 * (189 * 4u64)) as f64);
        // 184→256→256→128→2 and →1: 146,306 and 146,177 parameters, four copies of each.
        assert_eq!(e.networks, (16 * (146_306 + 146_177)) as f64);
        // PSIL and FAL at 2×10⁷ samples of 12 + 180 bytes.
        assert_eq!(e.replay, (2 * 20_000_000 * 192u64) as f64);
        // The largest batch is the 6×10⁴ minibatch (modules draw 6×10⁴ too).
        assert_eq!(e.update, (60_000 * (186 * 4 + 8 * (642 + 641u64))) as f64);
        assert!(check_fits(&c, 24 * GB).is_ok());
    }

    #[test]
    fn every_bundled_config_fits_a_16_gb_machine() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs");
        let mut n = 0;
        for entry in std::fs::read_dir(&dir).unwrap() {
            let p = entry.unwrap().path();
            if p.extension().is_some_and(|e| e == "toml") {
                let c = TrainConfig::load(&p, &[]).unwrap();
                let e = check_fits(&c, 16 * GB).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
                assert!(e.total() > 1e8, "{}: {e:?} counts almost nothing", p.display());
                n += 1;
            }
        }
        assert!(n >= 5, "found only {n} configs in {}", dir.display());
    }

    #[test]
    fn a_mistyped_size_is_refused_with_the_key_to_lower() {
        let cases: [(&str, TrainConfig); 6] = [
            ("num_envs or rollout_len", TrainConfig { num_envs: 100_000, rollout_len: 1000, ..dfps() }),
            ("num_envs or sim.horizon", TrainConfig { num_envs: 10_000_000, rollout_len: 1, ..dfps() }),
            // Wide layers make the update's activations the largest part.
            ("hidden", TrainConfig { hidden: vec![100_000_000], ..dfps() }),
            ("hidden", TrainConfig { hidden: vec![100_000_000], minibatch_size: 1, ..Default::default() }),
            ("*_batch_size", TrainConfig { psil_batch_size: usize::MAX, ..dfps() }),
            ("psil/fal/sil_buffer_size", TrainConfig { fal_buffer_size: 200_000_000_000, ..dfps() }),
        ];
        for (key, c) in cases {
            let e = check_fits(&c, 24 * GB).unwrap_err().to_string();
            let lower = e.split("; lower ").nth(1).unwrap_or_default();
            assert!(lower.contains(key) && e.contains("24.0 GB"), "{key}: {e}");
        }
        // A module that is off allocates nothing, whatever its sizes.
        assert!(check_fits(&TrainConfig { psil_buffer_size: usize::MAX, ..Default::default() }, 24 * GB).is_ok());
        // Products of huge values do not wrap around into something that fits.
        let c = TrainConfig {
            num_envs: usize::MAX,
            rollout_len: usize::MAX,
            hidden: vec![usize::MAX],
            ..Default::default()
        };
        assert!(check_fits(&c, u64::MAX).is_err());
    }

    #[test]
    fn this_machine_reports_its_memory() {
        if cfg!(target_os = "linux") {
            let m = machine_bytes().expect("/proc/meminfo");
            assert!(m > GB / 2, "{m} bytes");
        }
    }
}
