//! Offline replay of recorded robot data.
//!
//! [`bag`] reads rosbag2 recordings (sqlite3 and MCAP storage) into a single log-time-ordered stream
//! of raw CDR messages. [`harness`] decodes them with `msg_bridge::msgs` and drives the node's own
//! [`crate::planner::Planner`] on bag time: [`run`] is the library entry point that bag-based tests and
//! `dfps-nav replay` call. [`batch`] sets several bags' replays side by side.

pub mod bag;
pub mod batch;
pub mod harness;
pub mod mcap_out;
pub mod output;

pub use harness::{
    load_model, run, run_file, run_with, Agreement, ReplayError, ReplayOptions, Report, SpeedStats, TickRecord, Timing,
    TopicCount, TopicRoles,
};
