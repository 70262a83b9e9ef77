//! Reinforcement learning: PPO + GAE (paper Eq. 1, 2, 10), PSIL (Eq. 7–8), FAL (Eq. 3–6), SIL, and the
//! unified objective (Eq. 9).

pub mod experience;
pub mod gaussian;
pub mod trajectory;
