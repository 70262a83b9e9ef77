//! dfps-nav: a Rust reimplementation of DFPS-Nav ("Robust Robot Navigation through Failure-Aversion
//! Learning") — simulator, trainer, evaluation, and the planner core shared by the ROS 2 node and the
//! rosbag replay harness.

// Links the BLAS provider that ndarray's `blas` feature calls into.
#[cfg(feature = "blas")]
extern crate blas_src;

pub mod model;
pub mod nn;
pub mod planner;
pub mod sim;

#[cfg(feature = "node")]
pub mod node;

#[cfg(feature = "train")]
pub mod eval;
#[cfg(feature = "train")]
pub mod experiment;
#[cfg(feature = "train")]
pub mod mppi;
#[cfg(feature = "train")]
pub mod rl;

#[cfg(feature = "replay")]
pub mod replay;

#[cfg(all(feature = "node", feature = "train"))]
pub mod simrobot;

pub use msg_bridge::contract;
