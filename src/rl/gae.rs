//! Generalised Advantage Estimation (paper Eq. 1) over a time-major rollout of `num_envs` environments.
//!
//! Episode ends are handled per step:
//! - **terminated** (success / collision): the next state has no value, `δ_t = r_t − V(s_t)`, and the
//!   advantage does not flow back across the boundary;
//! - **truncated** (the horizon ran out): *not* a terminal state of the task, so we bootstrap from the value of
//!   the state where the episode was cut, `δ_t = r_t + γ·V(s_T) − V(s_t)`, again without flowing back;
//! - **cut by the end of the rollout** (episode still running): bootstrap from the value of the current
//!   observation, and the advantage continues normally.

/// Inputs of one GAE pass; all slices are time-major, index `t·num_envs + e`.
#[derive(Debug, Clone, Copy)]
pub struct GaeInput<'a> {
    /// Environments per step.
    pub num_envs: usize,
    /// Reward after each step.
    pub rewards: &'a [f32],
    /// `V(s_t)` of the state the action was taken in.
    pub values: &'a [f32],
    /// Episode reached a terminal state at this step.
    pub terminated: &'a [bool],
    /// Episode hit the horizon at this step.
    pub truncated: &'a [bool],
    /// `V(s_T)` of the final observation where `truncated`; ignored elsewhere.
    pub final_values: &'a [f32],
    /// `V` of each env's observation after the last rollout step.
    pub last_values: &'a [f32],
}

/// Compute advantages and returns (`advantage + value`), written into the output slices.
pub fn gae(inp: &GaeInput<'_>, gamma: f32, lambda: f32, adv: &mut [f32], returns: &mut [f32]) {
    let e_n = inp.num_envs;
    let n = inp.rewards.len();
    assert!(e_n > 0 && n % e_n == 0, "rollout length must be a multiple of num_envs");
    assert!(inp.values.len() == n && inp.terminated.len() == n && inp.truncated.len() == n);
    assert!(inp.final_values.len() == n && inp.last_values.len() == e_n && adv.len() == n && returns.len() == n);
    let t_n = n / e_n;
    let (g, gl) = (gamma as f64, (gamma * lambda) as f64);
    for e in 0..e_n {
        let mut next_adv = 0.0f64;
        let mut next_value = inp.last_values[e] as f64;
        for t in (0..t_n).rev() {
            let i = t * e_n + e;
            let r = inp.rewards[i] as f64;
            let v = inp.values[i] as f64;
            let a = if inp.terminated[i] {
                r - v
            } else if inp.truncated[i] {
                r + g * inp.final_values[i] as f64 - v
            } else {
                r + g * next_value - v + gl * next_adv
            };
            adv[i] = a as f32;
            returns[i] = (a + v) as f32;
            next_adv = a;
            next_value = v;
        }
    }
}

/// Normalise advantages to zero mean and unit standard deviation (CleanRL: `(A − mean)/(std + 1e-8)`,
/// sample std), in place; statistics in f64.
pub fn normalize_advantages(adv: &mut [f32]) {
    let n = adv.len();
    if n < 2 {
        return;
    }
    let mean = adv.iter().map(|&a| a as f64).sum::<f64>() / n as f64;
    let var = adv.iter().map(|&a| (a as f64 - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    let inv = 1.0 / (var.sqrt() + 1e-8);
    adv.iter_mut().for_each(|a| *a = ((*a as f64 - mean) * inv) as f32);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One env, 5 steps: terminal at t=1, timeout at t=3, and the rollout cuts a running episode at t=4.
    #[test]
    fn gae_hand_computed_terminal_timeout_and_cut() {
        let (g, l) = (0.9f32, 0.5f32);
        let rewards = [1.0, 2.0, 0.5, -1.0, 3.0];
        let values = [0.1, 0.2, 0.3, 0.4, 0.5];
        let terminated = [false, true, false, false, false];
        let truncated = [false, false, false, true, false];
        let final_values = [0.0, 0.0, 0.0, 10.0, 0.0];
        let last_values = [2.0];
        let mut adv = [0.0; 5];
        let mut ret = [0.0; 5];
        gae(
            &GaeInput {
                num_envs: 1,
                rewards: &rewards,
                values: &values,
                terminated: &terminated,
                truncated: &truncated,
                final_values: &final_values,
                last_values: &last_values,
            },
            g,
            l,
            &mut adv,
            &mut ret,
        );
        let (g, gl) = (0.9f64, 0.45f64);
        // t=4: cut by the rollout end, bootstrap from last value 2.0.
        let a4 = 3.0 + g * 2.0 - 0.5;
        // t=3: timeout, bootstrap from V(s_T) = 10, no flow from t=4.
        let a3 = -1.0 + g * 10.0 - 0.4;
        // t=2: ordinary, flows from t=3 (next value is V(s_3) = 0.4).
        let a2 = 0.5 + g * 0.4 - 0.3 + gl * a3;
        // t=1: terminal.
        let a1 = 2.0 - 0.2;
        // t=0: ordinary, next value V(s_1)=0.2, flows from t=1.
        let a0 = 1.0 + g * 0.2 - 0.1 + gl * a1;
        let expect = [a0, a1, a2, a3, a4];
        for t in 0..5 {
            assert!((adv[t] as f64 - expect[t]).abs() < 1e-5, "t={t}: {} vs {}", adv[t], expect[t]);
            assert!((ret[t] as f64 - (expect[t] + values[t] as f64)).abs() < 1e-5);
        }
    }

    #[test]
    fn gae_envs_are_independent_time_major() {
        // Two envs interleaved; env 1 terminates at t=0, env 0 never does.
        let rewards = [1.0, 5.0, 1.0, 7.0];
        let values = [0.0; 4];
        let terminated = [false, true, false, false];
        let truncated = [false; 4];
        let mut adv = [0.0; 4];
        let mut ret = [0.0; 4];
        gae(
            &GaeInput {
                num_envs: 2,
                rewards: &rewards,
                values: &values,
                terminated: &terminated,
                truncated: &truncated,
                final_values: &[0.0; 4],
                last_values: &[0.0, 0.0],
            },
            1.0,
            1.0,
            &mut adv,
            &mut ret,
        );
        assert_eq!(adv, [2.0, 5.0, 1.0, 7.0]);
    }

    #[test]
    fn advantage_normalisation() {
        let mut a = [1.0f32, 2.0, 3.0, 4.0];
        normalize_advantages(&mut a);
        let m: f32 = a.iter().sum::<f32>() / 4.0;
        let s = (a.iter().map(|x| (x - m).powi(2)).sum::<f32>() / 3.0).sqrt();
        assert!(m.abs() < 1e-6 && (s - 1.0).abs() < 1e-5);
    }
}
