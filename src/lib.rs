//! dfps-nav: a Rust reimplementation of DFPS-Nav ("Robust Robot Navigation through Failure-Aversion
//! Learning") — simulator, trainer, evaluation, and the planner core shared by the ROS 2 node and the
//! rosbag replay harness.

pub mod model;
pub mod nn;
pub mod planner;
pub mod sim;

/// The ROS 2 local-planner node (DDS plumbing around the planner core).
#[cfg(feature = "node")]
pub mod node;

#[cfg(feature = "train")]
pub mod eval;
#[cfg(feature = "train")]
pub mod rl;

pub use msg_bridge::contract;
