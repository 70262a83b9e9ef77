//! Reinforcement learning: PPO + GAE (paper Eq. 1, 2, 10), PSIL (Eq. 7–8), FAL (Eq. 3–6), SIL, and the
//! unified objective (Eq. 9).

pub mod bench;
pub mod buffer;
pub mod checkpoint;
pub mod config;
pub mod distill;
pub mod experience;
pub mod experience_state;
pub mod fal;
pub mod gae;
pub mod gaussian;
pub mod memory;
pub mod metrics_csv;
pub mod normalizer;
pub mod plot;
pub mod ppo;
pub mod psil;
pub mod rollout;
pub mod sil;
pub mod sum_tree;
pub mod train;
pub mod trajectory;
