//! The reward of Section III-A:
//! `r_{t+1} = r_target + r_obstacle + r_velocity + r_step + r_terminated`.
//!
//! The paper defines the structure and k1…k6, ρ0, r_safe, n_r, Δmax, v_max; it leaves θ_dir, θ_v, r_step,
//! R_succ and R_coll open. Our choices and the reasoning are in `docs/reward.md`; in short:
//! * θ_v is the angle between the agent's velocity and the direction to the goal (0 = heading straight at it),
//!   and its penalty is weighted by the distance travelled in the step over Δmax (‖v‖·dt/Δmax ≤ ½), the same
//!   unit as the progress term: it measures travel off-direction, so standing still carries no heading
//!   penalty (it pays the step cost instead) and the penalty of a 1000-step detour stays below a collision;
//! * θ_dir is the *reduction* of that angle during the step (θ_v,t−1 − θ_v,t): turning toward the goal is
//!   rewarded, turning away penalised; it telescopes over an episode, so it cannot be farmed by wiggling;
//! * the obstacle terms act inside ρ0: r_o1 on the current distance (clamped at r_safe, so it tops out at
//!   −k4) and r_o2 on the change of the distance clamped at ρ0 (so it too telescopes).

use super::config::RewardConfig;
use std::f32::consts::PI;

/// The kinematic state the reward looks at, before and after one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RewardState {
    /// Distance from the agent centre to the goal, d_t.
    pub goal_distance: f32,
    /// Distance to the nearest obstacle or wall surface, d^obs_t, as the paper measures it for a disc of
    /// radius `r_safe` (its collision distance): from the centre, less the agent's radius beyond `r_safe`
    /// ([`super::SimConfig::reward_obstacle_distance`]), so the obstacle terms keep their clearance from a
    /// wider agent's edge.
    pub obstacle_distance: f32,
    /// Heading error θ_v ∈ [0, π] (see the module docs).
    pub heading_error: f32,
    /// Agent speed ‖v_t‖.
    pub speed: f32,
}

/// What the step ended in, as far as the reward is concerned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Terminal {
    /// The episode goes on (or ran out of time: a timeout carries no terminal reward).
    None,
    /// d_t < r_safe.
    Success,
    /// An obstacle surface closer than the agent's radius to its centre (d^obs_t < r_safe).
    Collision,
}

/// Each term of one step's reward, kept apart so tests and diagnostics can look at them.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RewardTerms {
    /// k1·(d_{t−1} − d_t)/Δmax.
    pub progress: f32,
    /// k2·θ_dir/π.
    pub heading_gain: f32,
    /// −k3·θ_v/π·‖v‖·dt/Δmax.
    pub heading_error: f32,
    /// r_o1.
    pub obstacle_proximity: f32,
    /// r_o2.
    pub obstacle_approach: f32,
    /// k6·‖v‖/v_max.
    pub velocity: f32,
    /// r_step.
    pub step: f32,
    /// R_succ or R_coll or 0.
    pub terminal: f32,
}

impl RewardTerms {
    /// r_{t+1}, the sum of all terms.
    pub fn total(&self) -> f32 {
        self.progress
            + self.heading_gain
            + self.heading_error
            + self.obstacle_proximity
            + self.obstacle_approach
            + self.velocity
            + self.step
            + self.terminal
    }
}

/// Heading error θ_v ∈ [0, π] between velocity `v` and the direction from the agent to the goal `to_goal`.
/// A (near-)zero velocity or a (near-)zero goal vector has no direction and reads π/2, the neutral value.
pub fn heading_error(v: [f32; 2], to_goal: [f32; 2]) -> f32 {
    let nv = (v[0] * v[0] + v[1] * v[1]).sqrt();
    let ng = (to_goal[0] * to_goal[0] + to_goal[1] * to_goal[1]).sqrt();
    if nv < 1e-4 || ng < 1e-6 {
        return 0.5 * PI;
    }
    let c = ((v[0] * to_goal[0] + v[1] * to_goal[1]) / (nv * ng)).clamp(-1.0, 1.0);
    c.acos()
}

/// r_o1 = −k4·((1/d − 1/ρ0)/(1/r_safe − 1/ρ0))^{n_r} for d < ρ0, with d clamped at r_safe; 0 beyond ρ0.
pub fn obstacle_proximity(cfg: &RewardConfig, d_obs: f32) -> f32 {
    if d_obs >= cfg.rho0 {
        return 0.0;
    }
    let d = d_obs.max(cfg.r_safe);
    let x = (1.0 / d - 1.0 / cfg.rho0) / (1.0 / cfg.r_safe - 1.0 / cfg.rho0);
    -cfg.k4 * x.powf(cfg.n_r)
}

/// r_o2 = −k5·(d_{t−1} − d_t)/Δmax with both distances clamped at ρ0 (so it acts only inside ρ0).
pub fn obstacle_approach(cfg: &RewardConfig, d_prev: f32, d_now: f32) -> f32 {
    -cfg.k5 * (d_prev.min(cfg.rho0) - d_now.min(cfg.rho0)) / cfg.delta_max
}

/// All reward terms of one step from `prev` to `now`.
pub fn reward_terms(
    cfg: &RewardConfig,
    v_max: f32,
    dt: f32,
    prev: &RewardState,
    now: &RewardState,
    terminal: Terminal,
) -> RewardTerms {
    let speed_frac = (now.speed / v_max).min(1.0);
    let travel = now.speed * dt / cfg.delta_max;
    RewardTerms {
        progress: cfg.k1 * (prev.goal_distance - now.goal_distance) / cfg.delta_max,
        heading_gain: cfg.k2 * (prev.heading_error - now.heading_error) / PI,
        heading_error: -cfg.k3 * now.heading_error / PI * travel,
        obstacle_proximity: obstacle_proximity(cfg, now.obstacle_distance),
        obstacle_approach: obstacle_approach(cfg, prev.obstacle_distance, now.obstacle_distance),
        velocity: cfg.k6 * speed_frac,
        step: cfg.r_step,
        terminal: match terminal {
            Terminal::None => 0.0,
            Terminal::Success => cfg.r_succ,
            Terminal::Collision => cfg.r_coll,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> RewardConfig {
        RewardConfig::default()
    }

    #[test]
    fn progress_term_hand_worked() {
        // 5 cm closer with Δmax 0.1 m and k1 = 5: +2.5.
        let p = RewardState { goal_distance: 1.0, obstacle_distance: 1.0, heading_error: 0.0, speed: 0.5 };
        let n = RewardState { goal_distance: 0.95, ..p };
        let t = reward_terms(&cfg(), 0.5, 0.1, &p, &n, Terminal::None);
        assert!((t.progress - 2.5).abs() < 1e-5);
        assert_eq!(t.heading_gain, 0.0);
        assert_eq!(t.heading_error, 0.0);
        assert!((t.velocity - 0.1).abs() < 1e-6);
        assert_eq!(t.step, -0.05);
        assert_eq!(t.obstacle_proximity, 0.0);
        assert_eq!(t.obstacle_approach, 0.0);
        assert_eq!(t.terminal, 0.0);
    }

    #[test]
    fn heading_terms_hand_worked() {
        // Velocity perpendicular to the goal: θ_v = π/2; at 0.25 m/s a step travels 0.025 m = ¼Δmax, so the
        // penalty is k3·½·¼ = 0.125.
        let th = heading_error([0.0, 0.25], [1.0, 0.0]);
        assert!((th - PI / 2.0).abs() < 1e-5);
        assert!((heading_error([-1.0, 0.0], [1.0, 0.0]) - PI).abs() < 1e-5);
        let p = RewardState { goal_distance: 1.0, obstacle_distance: 1.0, heading_error: PI, speed: 0.25 };
        let n = RewardState { heading_error: th, ..p };
        let t = reward_terms(&cfg(), 0.5, 0.1, &p, &n, Terminal::None);
        assert!((t.heading_error + 0.125).abs() < 1e-5);
        // Turned from π to π/2: θ_dir = π/2 → k2·½ = 1.5.
        assert!((t.heading_gain - 1.5).abs() < 1e-5);
    }

    #[test]
    fn obstacle_proximity_hand_worked() {
        let c = cfg();
        assert_eq!(obstacle_proximity(&c, 0.3), 0.0);
        assert!((obstacle_proximity(&c, 0.05) + 3.0).abs() < 1e-5, "touching: −k4");
        // d = 0.1: (10 − 3.333)/(20 − 3.333) = 0.4 → −3·0.4^1.8.
        let expect = -3.0 * 0.4f32.powf(1.8);
        assert!((obstacle_proximity(&c, 0.1) - expect).abs() < 1e-4);
        assert!((obstacle_proximity(&c, 0.0) + 3.0).abs() < 1e-5, "clamped inside r_safe");
    }

    #[test]
    fn obstacle_approach_hand_worked() {
        let c = cfg();
        // From 0.2 to 0.15 m: −2·0.05/0.1 = −1.
        assert!((obstacle_approach(&c, 0.2, 0.15) + 1.0).abs() < 1e-5);
        // Moving away gives the mirror image; outside ρ0 nothing.
        assert!((obstacle_approach(&c, 0.15, 0.2) - 1.0).abs() < 1e-5);
        assert_eq!(obstacle_approach(&c, 0.5, 0.4), 0.0);
        // Crossing ρ0 counts only the part inside.
        assert!((obstacle_approach(&c, 0.35, 0.25) + 1.0).abs() < 1e-5);
    }

    #[test]
    fn terminal_rewards() {
        let s = RewardState { goal_distance: 0.04, obstacle_distance: 1.0, heading_error: 0.0, speed: 0.0 };
        assert_eq!(reward_terms(&cfg(), 0.5, 0.1, &s, &s, Terminal::Success).terminal, 200.0);
        assert_eq!(reward_terms(&cfg(), 0.5, 0.1, &s, &s, Terminal::Collision).terminal, -400.0);
    }
}
