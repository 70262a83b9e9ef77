//! Stall escape: drive the policy's own samples for a while when the robot has stopped getting anywhere.
//!
//! The robot runs the Gaussian policy's mean. The mean is a memoryless, deterministic function of the
//! observation, so where it brings the robot to a halt (or to circling in place) the next observation is the
//! same and so is the next action: the robot stays there until the goal times out. The trained policy does
//! this in front of obstacles, inside H-traps and a few centimetres short of the goal, where the sampled
//! policy it was trained as gets through (results/FINDINGS.md §4). When the robot has stayed within
//! `stall_radius` of where it is now for `stall_time`, [`StallEscape`] hands out standard-normal noise for
//! `escape_time`; the planner then drives `mean + σ·z`, the exploration distribution the policy was trained
//! under, and the mean again afterwards. The noise is seeded, so a run (and a replay) is reproducible.

use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// When a stall is declared, and how long the escape lasts.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EscapeConfig {
    /// Seconds the robot must have stayed within `stall_radius` of its current position.
    pub stall_time: f64,
    /// Metres; the radius that counts as "not getting anywhere" (circling or dithering included).
    pub stall_radius: f64,
    /// Seconds of sampled actions once a stall is declared.
    pub escape_time: f64,
}

impl Default for EscapeConfig {
    fn default() -> Self {
        // Measured on the shipped model (models/MODEL_CARD.md, "Stall escape").
        Self { stall_time: 5.0, stall_radius: 0.15, escape_time: 3.0 }
    }
}

impl EscapeConfig {
    /// Why the values cannot work: the parameter, its value and the rule it breaks.
    pub fn validate(&self) -> Result<(), (&'static str, f64, String)> {
        let check = |name: &'static str, v: f64, max: f64, unit: &str| {
            if v.is_finite() && v > 0.0 && v <= max {
                Ok(())
            } else {
                Err((name, v, format!("must be in (0, {max}] {unit}")))
            }
        };
        check("stall_time", self.stall_time, 600.0, "s")?;
        check("stall_radius", self.stall_radius, 2.0, "m")?;
        check("escape_time", self.escape_time, 60.0, "s")
    }
}

/// Stall detector and noise source; fed one position per control tick.
#[derive(Debug, Clone)]
pub struct StallEscape {
    cfg: EscapeConfig,
    rng: Xoshiro256PlusPlus,
    /// `(time, position)` of the last `stall_time` seconds, oldest first, plus one sample older than that.
    history: VecDeque<(f64, [f64; 2])>,
    escaping_until: Option<f64>,
    escapes: u64,
}

impl StallEscape {
    /// A detector with `cfg`, its noise seeded with `seed`.
    pub fn new(cfg: EscapeConfig, seed: u64) -> Self {
        Self {
            cfg,
            rng: Xoshiro256PlusPlus::seed_from_u64(seed),
            history: VecDeque::new(),
            escaping_until: None,
            escapes: 0,
        }
    }

    /// Forget the positions seen so far (the robot was stopped on purpose, or a new goal began); an escape in
    /// progress ends. The noise stream goes on, so a reset does not replay the same noise.
    pub fn reset(&mut self) {
        self.history.clear();
        self.escaping_until = None;
    }

    /// The robot is at `position` (metres, in a frame that does not jump, e.g. odom) at `t` seconds. Returns
    /// the standard-normal pair to perturb the policy's mean with while an escape lasts, `None` otherwise.
    pub fn noise(&mut self, t: f64, position: [f64; 2]) -> Option<[f32; 2]> {
        // Time went backwards (a restarted /clock or bag): what came before says nothing about now.
        if self.history.back().is_some_and(|&(last, _)| t < last) {
            self.reset();
        }
        self.history.push_back((t, position));
        // Keep the newest sample at or before t − stall_time: it is what proves the window is covered.
        while self.history.len() > 1 && self.history[1].0 <= t - self.cfg.stall_time {
            self.history.pop_front();
        }
        match self.escaping_until {
            Some(until) if t < until => return Some(self.sample()),
            Some(_) => self.escaping_until = None,
            None => {}
        }
        let covered = self.history.front().is_some_and(|&(t0, _)| t0 <= t - self.cfg.stall_time);
        let r = self.cfg.stall_radius;
        let stalled = covered && self.history.iter().all(|&(_, p)| (p[0] - position[0]).hypot(p[1] - position[1]) <= r);
        if !stalled {
            return None;
        }
        self.escaping_until = Some(t + self.cfg.escape_time);
        self.escapes += 1;
        Some(self.sample())
    }

    /// Whether an escape is in progress (as of the last [`StallEscape::noise`] call).
    pub fn escaping(&self) -> bool {
        self.escaping_until.is_some()
    }

    /// Escapes started so far.
    pub fn escapes(&self) -> u64 {
        self.escapes
    }

    fn sample(&mut self) -> [f32; 2] {
        let (a, b) = standard_normal_pair(&mut self.rng);
        [a, b]
    }
}

/// Two independent N(0, 1) samples (Box–Muller), from one pair of uniforms so the RNG stream advances by a
/// fixed amount per action (the trainer relies on this for bit-identical resumed runs).
pub fn standard_normal_pair(rng: &mut impl Rng) -> (f32, f32) {
    let u1: f64 = 1.0 - rng.random::<f64>(); // (0, 1]
    let u2: f64 = rng.random::<f64>();
    let r = (-2.0 * u1.ln()).sqrt();
    let th = std::f64::consts::TAU * u2;
    ((r * th.cos()) as f32, (r * th.sin()) as f32)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Feed `n` ticks of 0.1 s starting at `t0`, at positions `pos(k)`; returns how many ticks got noise.
    fn feed(e: &mut StallEscape, t0: f64, n: usize, pos: impl Fn(usize) -> [f64; 2]) -> usize {
        (0..n).filter(|&k| e.noise(t0 + 0.1 * k as f64, pos(k)).is_some()).count()
    }

    #[test]
    fn a_stall_starts_an_escape_after_stall_time_and_it_lasts_escape_time() {
        let mut e = StallEscape::new(EscapeConfig::default(), 1);
        // 4.9 s standing still: not yet.
        assert_eq!(feed(&mut e, 0.0, 50, |_| [1.0, 2.0]), 0);
        // At 5.0 s it is a stall; the escape then runs 3 s (30 ticks) whatever the robot does.
        assert!(e.noise(5.0, [1.0, 2.0]).is_some() && e.escaping() && e.escapes() == 1);
        assert_eq!(feed(&mut e, 5.1, 29, |k| [1.0 + 0.05 * k as f64, 2.0]), 29);
        // Afterwards the robot is 1.5 m away and moving: no new escape.
        assert_eq!(feed(&mut e, 8.0, 100, |k| [2.5 + 0.05 * k as f64, 2.0]), 0);
        assert!(!e.escaping());
        assert_eq!(e.escapes(), 1);
    }

    #[test]
    fn circling_in_place_is_a_stall_and_driving_is_not() {
        let mut e = StallEscape::new(EscapeConfig::default(), 2);
        // A 0.05 m-radius orbit: every point within 0.1 m of the current one.
        let orbit = |k: usize| [0.05 * (0.3 * k as f64).cos(), 0.05 * (0.3 * k as f64).sin()];
        assert!(feed(&mut e, 0.0, 60, orbit) > 0, "a tight orbit is a stall");
        let mut e = StallEscape::new(EscapeConfig::default(), 2);
        assert_eq!(feed(&mut e, 0.0, 600, |k| [0.02 * k as f64, 0.0]), 0, "0.2 m/s is progress");
        // Slow progress under the radius per stall_time is a stall: 0.02 m/s covers 0.1 m in 5 s.
        let mut e = StallEscape::new(EscapeConfig::default(), 2);
        assert!(feed(&mut e, 0.0, 60, |k| [0.002 * k as f64, 0.0]) > 0);
    }

    #[test]
    fn reset_forgets_the_window_and_the_noise_is_seeded() {
        let mut e = StallEscape::new(EscapeConfig::default(), 3);
        assert_eq!(feed(&mut e, 0.0, 40, |_| [0.0, 0.0]), 0);
        e.reset();
        // The 4 s before the reset do not count.
        assert_eq!(feed(&mut e, 4.0, 50, |_| [0.0, 0.0]), 0);
        assert_eq!(feed(&mut e, 9.0, 1, |_| [0.0, 0.0]), 1);
        // Same seed, same noise; another seed, other noise.
        let run = |seed| {
            let mut e = StallEscape::new(EscapeConfig::default(), seed);
            (0..80).filter_map(|k| e.noise(0.1 * k as f64, [0.0, 0.0])).collect::<Vec<_>>()
        };
        assert_eq!(run(7), run(7));
        assert_ne!(run(7), run(8));
        assert_eq!(run(7).len(), 30);
    }

    #[test]
    fn time_running_backwards_starts_over() {
        let mut e = StallEscape::new(EscapeConfig::default(), 4);
        assert_eq!(feed(&mut e, 100.0, 45, |_| [0.0, 0.0]), 0);
        // The clock restarts at 0: the 4.5 s before do not count, and the window is rebuilt, not grown.
        assert_eq!(feed(&mut e, 0.0, 50, |_| [0.0, 0.0]), 0);
        assert!(e.history.len() <= 52, "{}", e.history.len());
        assert_eq!(feed(&mut e, 5.0, 1, |_| [0.0, 0.0]), 1);
    }

    #[test]
    fn invalid_settings_name_the_parameter() {
        assert!(EscapeConfig::default().validate().is_ok());
        let bad = EscapeConfig { stall_radius: f64::NAN, ..Default::default() };
        assert_eq!(bad.validate().unwrap_err().0, "stall_radius");
        let bad = EscapeConfig { escape_time: 0.0, ..Default::default() };
        assert_eq!(bad.validate().unwrap_err().0, "escape_time");
        let bad = EscapeConfig { stall_time: -1.0, ..Default::default() };
        assert_eq!(bad.validate().unwrap_err().0, "stall_time");
    }
}
