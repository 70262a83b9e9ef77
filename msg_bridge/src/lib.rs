//! ROS 2 message types and the sensor → observation bridge of dfps-nav.
//!
//! Everything here is pure and synchronous: no DDS, no files, no threads. The ROS node, the rosbag replay
//! harness and the sim-in-the-loop all go through these functions, so they cannot drift apart.

pub mod contract;

pub use contract::ObservationContract;
