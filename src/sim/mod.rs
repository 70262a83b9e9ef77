//! The paper's Table I navigation world (see `docs/simulator.md`): a 2 m × 2 m map with static discs,
//! H-shaped traps and dynamic discs, a holonomic disc agent driven by 2-D accelerations, a 180-beam LiDAR and
//! the Section III-A reward — vectorised over many environments.

pub mod config;
pub mod env;
pub mod geometry;
pub mod global_plan;
pub mod grid;
pub mod lidar;
pub mod reward;
pub mod world;

#[cfg(feature = "train")]
pub mod bench;
#[cfg(feature = "train")]
pub mod render;
#[cfg(feature = "train")]
pub mod vec_env;

pub use config::{RewardConfig, Scenario, SimConfig};
pub use env::{episode_seed, Env, EpisodeRecord, StepResult};
pub use world::{SimError, World};

#[cfg(feature = "train")]
pub use vec_env::VecEnv;

/// How an episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// Goal distance fell below `r_safe`.
    Success,
    /// An obstacle or wall surface came closer to the agent's centre than its radius (`contract.agent_radius`).
    Collision,
    /// The horizon T ran out.
    Timeout,
}
