//! ROS 2 message types and the sensor → observation bridge of dfps-nav.
//!
//! Everything here is pure and synchronous: no DDS, no files, no threads. The ROS node, the rosbag replay
//! harness and the sim-in-the-loop all go through these functions, so they cannot drift apart.
//!
//! - [`msgs`]: ROS 2 message structs with exact CDR (de)serialisation ([`msgs::encode`], [`msgs::decode`]).
//! - [`scan`]: any `LaserScan` → the contract's beam grid in `base_link`.
//! - [`tf`]: a small TF buffer (`/tf`, `/tf_static`) with age-checked lookups.
//! - [`path`]: local goal (lookahead point) from the global plan.
//! - [`odom`]: robot velocity in `base_link` from `nav_msgs/Odometry`.
//! - [`command`]: policy action → velocity command (`integrate_velocity` + Nav2 speed limits) → `Twist`.

pub mod command;
pub mod contract;
pub mod msgs;
pub mod odom;
pub mod path;
pub mod scan;
pub mod tf;

pub use contract::ObservationContract;
