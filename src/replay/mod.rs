//! Offline replay of recorded robot data.
//!
//! [`bag`] reads rosbag2 recordings (sqlite3 and MCAP storage) into a single log-time-ordered stream
//! of raw CDR messages. Decoding those bytes into typed messages is `msg_bridge::msgs`' job; the planner
//! replay harness sits on top of both.

pub mod bag;
