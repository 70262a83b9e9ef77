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
//!
//! # One control tick, end to end
//! ```
//! use msg_bridge::{command, msgs, odom, path, scan, tf::TfBuffer, ObservationContract};
//! # fn fx(name: &str) -> Vec<u8> {
//! #     std::fs::read(format!("{}/tests/fixtures/{name}", env!("CARGO_MANIFEST_DIR"))).unwrap()
//! # }
//! let contract = ObservationContract::default();
//! let mut tf = TfBuffer::new();
//! tf.add_message(&msgs::decode(&fx("corridor_tf_static.cdr"))?, true)?;
//! tf.add_message(&msgs::decode(&fx("corridor_tf_map_odom_t5.cdr"))?, false)?;
//! tf.add_message(&msgs::decode(&fx("corridor_tf_odom_base_t5.cdr"))?, false)?;
//! let laser: msgs::LaserScan = msgs::decode(&fx("corridor_scan_t5.cdr"))?;
//! let plan: msgs::Path = msgs::decode(&fx("corridor_plan_t0.2.cdr"))?;
//! let odometry: msgs::Odometry = msgs::decode(&fx("corridor_odom_t5.cdr"))?;
//! let now = laser.header.stamp;
//!
//! // Beams in base_link, goal from the plan, velocity from odometry.
//! let mount = scan::LaserMount::lookup(&tf, "base_link", &laser, now, 0.2)?;
//! let cfg = scan::ScanConfig::from_contract(&contract).with_robot_radius(0.2, contract.agent_radius);
//! let mut beams = vec![0.0f32; contract.n_beams];
//! scan::downsample_scan(&laser, &mount, &cfg, &mut beams)?;
//! let mut scratch = Vec::new();
//! let goal = path::local_goal_from_path(
//!     &plan, &tf, "base_link", now, 0.2, &path::LocalGoalConfig::default(), &mut scratch)?;
//! let v = odom::velocity_in_base(&odometry, "base_link", None)?;
//!
//! let mut obs = vec![0.0f32; contract.obs_dim()];
//! let g = [goal.goal[0] as f32, goal.goal[1] as f32];
//! contract.write_observation(g, [v[0] as f32, v[1] as f32], &beams, &mut obs);
//!
//! // ... the policy maps `obs` to an acceleration; then:
//! let cmd = command::next_velocity(&contract, [v[0] as f32, v[1] as f32], [0.3, -0.1],
//!                                  command::SpeedLimit::None)?;
//! let bytes = msgs::encode(&command::twist(cmd));
//! assert_eq!(bytes.len(), 4 + 48);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod command;
pub mod contract;
pub mod msgs;
pub mod odom;
pub mod path;
pub mod scan;
pub mod tf;

pub use contract::{ActionSquash, FrameStack, GoalProtocol, ObservationContract, Symmetry};
