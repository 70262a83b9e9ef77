//! The observation/action contract between the simulator, the trainer, the model file and the robot node.
//!
//! This module is the single source of truth for the policy's input layout. Everything that builds or
//! consumes an observation — `sim`, `rl`, the safetensors metadata and the ROS bridge — reads it from here,
//! so a change in beam count or ordering cannot silently diverge between training and deployment.
//!
//! Layout of one observation (all in the robot body frame, SI units, *not* normalised — the model carries
//! its own running mean/variance and normalises internally):
//!
//! | index            | meaning                                                        |
//! |------------------|----------------------------------------------------------------|
//! | `0..2`           | goal position relative to the robot, `[x, y]` in metres        |
//! | `2..4`           | robot velocity `[v_x, v_y]` in m/s                             |
//! | `4..4+n_beams`   | LiDAR range of beam `i` at angle `i·2π/n_beams` CCW from +x, clipped to `lidar_range` |

use serde::{Deserialize, Serialize};

/// Version of the layout below; bump it when the meaning of any index changes.
pub const CONTRACT_VERSION: u32 = 1;
/// Paper (Table I / VMAS): 180 LiDAR beams.
pub const N_BEAMS: usize = 180;
/// Goal-relative position components.
pub const GOAL_DIM: usize = 2;
/// Velocity components.
pub const VEL_DIM: usize = 2;
/// Offset of the goal block.
pub const GOAL_OFFSET: usize = 0;
/// Offset of the velocity block.
pub const VEL_OFFSET: usize = GOAL_OFFSET + GOAL_DIM;
/// Offset of the first LiDAR beam.
pub const LIDAR_OFFSET: usize = VEL_OFFSET + VEL_DIM;
/// Observation length for the default contract: 184.
pub const OBS_DIM: usize = LIDAR_OFFSET + N_BEAMS;
/// Action: a 2-D body-frame acceleration `[a_x, a_y]` in m/s².
pub const ACT_DIM: usize = 2;

/// The physical parameters that give the observation and action their meaning.
///
/// A model file records these; the node refuses a model whose contract differs from what it can provide.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ObservationContract {
    /// Number of LiDAR beams in the observation.
    pub n_beams: usize,
    /// LiDAR maximum range R in metres; longer or missing readings read as R (VMAS default 1.0 m).
    pub lidar_range: f32,
    /// Speed limit v_max in m/s (paper: 0.5).
    pub v_max: f32,
    /// Per-axis acceleration limit a_max in m/s² (VMAS `u_range` 1.0).
    pub a_max: f32,
    /// Control period in seconds (paper: 0.1 s, 10 Hz).
    pub dt: f32,
}

impl Default for ObservationContract {
    fn default() -> Self {
        Self { n_beams: N_BEAMS, lidar_range: 1.0, v_max: 0.5, a_max: 1.0, dt: 0.1 }
    }
}

impl ObservationContract {
    /// Length of one observation vector.
    pub fn obs_dim(&self) -> usize {
        LIDAR_OFFSET + self.n_beams
    }

    /// Angle of beam `i` in radians, counter-clockwise from the body +x axis, in `[0, 2π)`.
    pub fn beam_angle(&self, i: usize) -> f32 {
        i as f32 * std::f32::consts::TAU / self.n_beams as f32
    }

    /// Angular spacing of the beams.
    pub fn beam_increment(&self) -> f32 {
        std::f32::consts::TAU / self.n_beams as f32
    }

    /// Assemble an observation in place. `ranges` must hold `n_beams` values; each is clipped to
    /// `[0, lidar_range]` (NaN reads as `lidar_range`, the conservative "nothing seen" is *not* used for NaN by
    /// the ROS bridge, which handles invalid readings before calling this).
    pub fn write_observation(&self, goal_rel: [f32; 2], vel: [f32; 2], ranges: &[f32], out: &mut [f32]) {
        assert_eq!(ranges.len(), self.n_beams, "ranges must have n_beams entries");
        assert_eq!(out.len(), self.obs_dim(), "out must have obs_dim entries");
        out[GOAL_OFFSET..GOAL_OFFSET + GOAL_DIM].copy_from_slice(&goal_rel);
        out[VEL_OFFSET..VEL_OFFSET + VEL_DIM].copy_from_slice(&vel);
        for (o, &r) in out[LIDAR_OFFSET..].iter_mut().zip(ranges) {
            *o = if r.is_nan() { self.lidar_range } else { r.clamp(0.0, self.lidar_range) };
        }
    }

    /// Integrate a body-frame acceleration into a velocity command: `v ← clamp_norm(v + a·dt, v_max)`,
    /// with each acceleration axis first clipped to `±a_max` (the simulator's actuator model). Shared by the
    /// simulator and the robot so both see exactly the same dynamics.
    pub fn integrate_velocity(&self, v: [f32; 2], a: [f32; 2], v_limit: f32) -> [f32; 2] {
        let ax = a[0].clamp(-self.a_max, self.a_max);
        let ay = a[1].clamp(-self.a_max, self.a_max);
        let mut nv = [v[0] + ax * self.dt, v[1] + ay * self.dt];
        let lim = v_limit.min(self.v_max);
        let n = (nv[0] * nv[0] + nv[1] * nv[1]).sqrt();
        if n > lim && n > 0.0 {
            let s = lim / n;
            nv = [nv[0] * s, nv[1] * s];
        }
        nv
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_is_184() {
        assert_eq!(OBS_DIM, 184);
        assert_eq!(ObservationContract::default().obs_dim(), 184);
    }

    #[test]
    fn beam_angles_ccw_two_degrees() {
        let c = ObservationContract::default();
        assert_eq!(c.beam_angle(0), 0.0);
        assert!((c.beam_angle(45) - std::f32::consts::FRAC_PI_2).abs() < 1e-6);
    }

    #[test]
    fn integrate_never_exceeds_vmax() {
        let c = ObservationContract::default();
        let mut v = [0.0f32, 0.0];
        for k in 0..100 {
            let a = [((k * 37) % 11) as f32 - 5.0, ((k * 13) % 7) as f32 - 3.0];
            v = c.integrate_velocity(v, a, 0.5);
            assert!((v[0] * v[0] + v[1] * v[1]).sqrt() <= 0.5 + 1e-6);
        }
    }

    #[test]
    fn write_observation_clips_and_orders() {
        let c = ObservationContract::default();
        let mut r = vec![2.0f32; 180];
        r[0] = 0.5;
        r[1] = f32::NAN;
        let mut o = vec![0.0; 184];
        c.write_observation([1.0, -1.0], [0.1, 0.2], &r, &mut o);
        assert_eq!(&o[..4], &[1.0, -1.0, 0.1, 0.2]);
        assert_eq!(o[4], 0.5);
        assert_eq!(o[5], 1.0);
        assert_eq!(o[6], 1.0);
    }
}
