//! The ROS 2 local-planner node: `ros2 run dfps_nav local_planner`, a drop-in for Nav2's controller server.
//!
//! Built on [ros2-client](https://crates.io/crates/ros2-client) (RustDDS) on a single-threaded tokio
//! runtime. The pieces:
//!
//! - [`args`]: the ROS command line (`--ros-args`, `-p`, `--params-file`, `-r`, `__node:=`, `__ns:=`).
//! - [`params`]: typed, validated, documented parameters.
//! - [`param_services`]: the ROS parameter services (`ros2 param`), with the RMW's service mapping.
//! - [`dds_env`]: `ROS_DOMAIN_ID`, `ROS_LOCALHOST_ONLY`, `ROS_AUTOMATIC_DISCOVERY_RANGE`.
//! - [`dds_watch`]: notices RustDDS's threads ending (after a stop and continue), so the participant is rebuilt.
//! - [`qos`]: the QoS of every topic, chosen to match Nav2's and the usual drivers' endpoints.
//! - [`control`]: goal handling and the per-tick safety rules, free of I/O.
//! - [`diagnostics`]: the `/diagnostics` report (state, stop reason, loop rate), free of I/O.
//! - [`views`]: publishes `local_plan`, `received_global_plan` and `~/policy_scan` (computed by the planner core).
//! - [`run`]: the async node itself (subscriptions, 10 Hz loop, `follow_path` action server, signals).

#[cfg(not(any(feature = "jazzy", feature = "humble")))]
compile_error!(
    "the node needs a ROS 2 distribution: build with `--features jazzy` (Jazzy, Iron, Kilted, Rolling) or \
     `--no-default-features --features humble` instead of `--features node`"
);
#[cfg(all(feature = "jazzy", feature = "humble"))]
compile_error!(
    "features `jazzy` and `humble` exclude each other (they fix the GID layout of ros_discovery_info): \
     build Humble with `--no-default-features --features humble`"
);

/// The ROS 2 distribution this binary was built for (`--features jazzy` or `humble`). It fixes the GID
/// layout of `ros_discovery_info`, so only nodes of that layout list this one (`ros2 node list`), and it
/// is the default of the `nav2_distro` parameter.
pub const BUILD_DISTRO: &str = if cfg!(feature = "humble") { "humble" } else { "jazzy" };

pub mod args;
pub mod bench;
pub mod control;
pub mod dds_env;
pub mod dds_watch;
pub mod diagnostics;
pub mod harness;
pub mod param_services;
pub mod params;
pub mod planner_api;
pub mod qos;
pub mod run;
pub mod ticker;
pub mod views;

use serde::{Deserialize, Serialize};

/// A `msg_bridge` message type as a ros2-client message.
///
/// ros2-client (de)serialises any `serde` type with RustDDS's CDR adapter, which is the same plain-CDR
/// encoding `msg_bridge::msgs` is written for; ros2-client only requires its own marker trait
/// [`ros2_client::Message`], which the orphan rule does not let this crate implement on `msg_bridge`'s
/// types directly. `#[serde(transparent)]` makes the wrapper invisible on the wire.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Wire<T>(pub T);

impl<T: msg_bridge::msgs::RosMessage> ros2_client::Message for Wire<T> {}
