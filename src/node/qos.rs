//! QoS of every endpoint, and why. DDS only connects a reader and a writer whose QoS are compatible:
//! a reliable reader never matches a best-effort writer, and a transient-local reader never matches a
//! volatile writer. Each reader here asks for the least it needs so it matches every publisher it will
//! meet in a Nav2 system; each writer offers what its usual readers demand.
//!
//! | endpoint            | reliability | durability      | history | matches                                   |
//! |---------------------|-------------|-----------------|---------|-------------------------------------------|
//! | `scan` (reader)     | best effort | volatile        | last 5  | SensorDataQoS drivers *and* reliable ones |
//! | `odom` (reader)     | best effort | volatile        | last 10 | reliable (Nav2/robot_localization) and best-effort (micro-ROS) odometry |
//! | `plan` (reader)     | reliable    | volatile        | last 1  | Nav2 planner_server's `plan` (reliable, volatile) |
//! | `/tf` (reader)      | reliable    | volatile        | last 100| tf2 `TransformBroadcaster` (reliable, volatile, 100) |
//! | `/tf_static` (reader)| reliable   | transient local | last 100| tf2 `StaticTransformBroadcaster` (reliable, transient local): a late joiner gets the latched transforms |
//! | `speed_limit` (reader)| reliable  | volatile        | last 10 | Nav2 speed filter (`QoS(10)`)             |
//! | `/clock` (reader, use_sim_time) | best effort | volatile | last 1 | rclcpp ClockQoS; Gazebo/ros_gz bridges |
//! | `cmd_vel` (writer)  | reliable    | volatile        | last 1  | base controllers (default reliable readers) and best-effort readers |
//! | `local_goal` (writer)| reliable   | volatile        | last 1  | RViz (either reliability)                 |
//! | `local_plan`, `~/policy_scan` (writers) | reliable | volatile | last 1 | RViz, Foxglove (either reliability) |
//! | `received_global_plan` (writer) | reliable | transient local | last 1 | RViz, Foxglove: a view opened later still gets the plan (volatile readers match too) |
//! | `/diagnostics` (writer)| reliable | volatile        | last 10 | diagnostic_aggregator, rqt_robot_monitor (as diagnostic_updater publishes) |
//! | services (parameters, `follow_path`) | reliable | volatile | last 10 | rclcpp's service clients (`ServicesQoS`) |

use ros2_client::qos::{Durability, History, QosProfile, Reliability, WhenFull};
use std::time::Duration;

/// A reliable writer blocks at most this long when its history is full; with keep-last histories it never
/// is, but a stuck reader must never stall the control loop.
const MAX_BLOCK: WhenFull = WhenFull::Wait(Duration::from_millis(5));

const fn reader(reliable: bool, durability: Durability, depth: usize) -> QosProfile {
    let base = QosProfile::subscription_default().durability(durability).history(History::KeepLast { depth });
    if reliable {
        base.reliability(Reliability::Reliable { when_full: MAX_BLOCK })
    } else {
        base.reliability(Reliability::BestEffort)
    }
}

/// `scan`: rclcpp's `SensorDataQoS` (best effort, volatile, keep last 5).
pub const SCAN: QosProfile = reader(false, Durability::Volatile, 5);
/// `odom`: best effort so that both reliable and best-effort publishers match; a lost sample is replaced
/// by the next one 20–50 ms later.
pub const ODOM: QosProfile = reader(false, Durability::Volatile, 10);
/// `plan`: reliable volatile, as Nav2 publishes it (a transient-local reader would not match).
pub const PLAN: QosProfile = reader(true, Durability::Volatile, 1);
/// `/tf`: tf2's dynamic listener QoS.
pub const TF: QosProfile = reader(true, Durability::Volatile, 100);
/// `/tf_static`: tf2's static listener QoS; transient local so a node started after the static
/// broadcaster still receives the transforms.
pub const TF_STATIC: QosProfile = reader(true, Durability::TransientLocal, 100);
/// `goal_pose` (with `accept_goal_pose`): reliable volatile keep last 5, what RViz's goal tool and
/// `ros2 topic pub` offer (bt_navigator reads it with the same).
pub const GOAL_POSE: QosProfile = reader(true, Durability::Volatile, 5);
/// `speed_limit`: Nav2's `QoS(10)`.
pub const SPEED_LIMIT: QosProfile = reader(true, Durability::Volatile, 10);
/// `/clock` (with `use_sim_time`): rclcpp's `ClockQoS` (best effort, keep last 1), which matches both
/// reliable and best-effort simulator publishers.
pub const CLOCK: QosProfile = reader(false, Durability::Volatile, 1);
/// `cmd_vel` and `local_goal`: reliable (base controllers subscribe reliable, which a best-effort writer
/// would not match), volatile, keep last 1.
pub const COMMAND: QosProfile = reader(true, Durability::Volatile, 1);

/// `local_plan` and `~/policy_scan`: as `cmd_vel` (a reliable writer matches readers of either reliability).
pub const VIEW: QosProfile = reader(true, Durability::Volatile, 1);
/// `received_global_plan`: published only when a plan is accepted, so latched (transient local, last 1)
/// for a view that subscribes later; volatile readers match it too.
pub const PLAN_VIEW: QosProfile = reader(true, Durability::TransientLocal, 1);

/// `/diagnostics`: reliable volatile, as `diagnostic_updater` publishes; keep last 10 so a reader that
/// lags one report behind still gets the stop report that came right after it.
pub const DIAGNOSTICS: QosProfile = reader(true, Durability::Volatile, 10);

/// Services (the parameter services): rclcpp's `ServicesQoS` (reliable, volatile, keep last 10).
pub const SERVICE: QosProfile = reader(true, Durability::Volatile, 10);

/// The `follow_path` action's endpoints, as rclcpp's action defaults: services reliable volatile, feedback
/// reliable volatile, status reliable transient local (action clients read status transient local).
pub fn action_server() -> ros2_client::action::ActionServerQosPolicies {
    let service = SERVICE;
    ros2_client::action::ActionServerQosPolicies {
        goal_service: service.clone(),
        result_service: service.clone(),
        cancel_service: service,
        feedback_publisher: reader(true, Durability::Volatile, 10),
        status_publisher: reader(true, Durability::TransientLocal, 1),
    }
}

/// Client-side counterpart of [`action_server`], for tests and tools.
pub fn action_client() -> ros2_client::action::ActionClientQosPolicies {
    let service = SERVICE;
    ros2_client::action::ActionClientQosPolicies {
        goal_service: service.clone(),
        result_service: service.clone(),
        cancel_service: service,
        feedback_subscription: reader(true, Durability::Volatile, 10),
        status_subscription: reader(true, Durability::TransientLocal, 1),
    }
}
