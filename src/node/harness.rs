//! A synthetic robot on DDS for the node's tests and `dfps-nav bench node`: publishers of `/scan` (360
//! beams), `/odom`, `/tf`, `/tf_static` and a `cmd_vel` recorder, with ROS-style QoS.
//!
//! Everything here must run inside a `tokio::task::LocalSet` (the publishers and recorders are local tasks).

use super::dds_env::{DdsEnv, DiscoveryRange};
use super::run::NodeError;
use super::Wire;
use futures::StreamExt;
use msg_bridge::msgs::{self, RosMessage};
use ros2_client::{Node, NodeName, NodeOptions, QosProfile};
use std::cell::RefCell;
use std::rc::Rc;
use std::time::{Duration, Instant};

/// Loopback-only DDS settings on `domain`.
pub fn dds(domain: u16) -> DdsEnv {
    DdsEnv {
        domain_id: domain,
        range: DiscoveryRange::Localhost,
        service_mapping: ros2_client::ServiceMapping::Enhanced,
        warnings: Vec::new(),
    }
}

/// A reliable/best-effort, volatile/transient-local QoS.
pub fn qos(reliable: bool, transient_local: bool, depth: usize) -> QosProfile {
    use ros2_client::qos::{Durability, History, Reliability, WhenFull};
    QosProfile::publisher_default()
        .reliability(if reliable {
            Reliability::Reliable { when_full: WhenFull::Wait(Duration::from_millis(50)) }
        } else {
            Reliability::BestEffort
        })
        .durability(if transient_local { Durability::TransientLocal } else { Durability::Volatile })
        .history(History::KeepLast { depth })
}

/// A publisher of `T` on `topic` (fully qualified).
pub fn publisher<T: RosMessage + 'static>(
    node: &mut Node,
    topic: &str,
    q: QosProfile,
) -> Result<ros2_client::Publisher<Wire<T>>, NodeError> {
    super::run::publisher::<T>(node, topic, q)
}

/// A subscription to `T` on `topic` (fully qualified).
pub fn subscription<T: RosMessage + 'static>(
    node: &mut Node,
    topic: &str,
    q: QosProfile,
) -> Result<ros2_client::Subscription<Wire<T>>, NodeError> {
    super::run::subscribe::<T>(node, topic, q)
}

/// A harness node on `domain` (loopback only) with its spinner running; call inside a `LocalSet`.
pub fn harness_node(domain: u16, name: &str) -> Result<Node, NodeError> {
    let ctx = dds(domain).context()?;
    let node_name =
        NodeName::new("/", name).map_err(|e| NodeError::Name { name: name.into(), reason: format!("{e:?}") })?;
    let mut node = ctx
        .new_node(node_name, NodeOptions::new().enable_rosout(false))
        .map_err(|e| NodeError::Create { what: "harness node".into(), reason: format!("{e:?}") })?;
    let spinner =
        node.spinner().map_err(|e| NodeError::Create { what: "harness spinner".into(), reason: format!("{e:?}") })?;
    tokio::task::spawn_local(async move {
        let _ = spinner.spin().await;
    });
    Ok(node)
}

/// The synthetic robot's state, shared between the test body and the publisher task.
#[derive(Debug, Clone)]
pub struct World {
    /// Robot position in `odom` (= `map`, identity transform).
    pub pose: [f64; 2],
    /// Publish scans?
    pub scans_on: bool,
    /// Free-space range of every beam, m.
    pub range: f32,
}

impl Default for World {
    fn default() -> Self {
        Self { pose: [0.0, 0.0], scans_on: true, range: 3.0 }
    }
}

/// The wall clock as a ROS stamp, as a real driver writes (the node does not use sim time here).
pub fn wall_stamp() -> msgs::Time {
    let now = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap_or_default();
    msgs::Time::from_nanos(now.as_nanos() as i64)
}

/// A full-circle scan in frame `laser` with `n` beams (CCW from +x), every range `range`.
pub fn scan_msg(n: usize, range: f32) -> msgs::LaserScan {
    msgs::LaserScan {
        header: msgs::Header::new(wall_stamp(), "laser"),
        angle_min: 0.0,
        angle_max: std::f32::consts::TAU * (n - 1) as f32 / n as f32,
        angle_increment: std::f32::consts::TAU / n as f32,
        time_increment: 0.0,
        scan_time: 0.1,
        range_min: 0.05,
        range_max: 12.0,
        ranges: vec![range; n],
        intensities: vec![],
    }
}

fn tf(parent: &str, child: &str, x: f64, y: f64, t: msgs::Time) -> msgs::TransformStamped {
    msgs::TransformStamped {
        header: msgs::Header::new(t, parent),
        child_frame_id: child.into(),
        transform: msgs::Transform {
            translation: msgs::Vector3 { x, y, z: 0.0 },
            rotation: msgs::Quaternion::IDENTITY,
        },
    }
}

/// A straight `map`-frame path from the origin to `goal`, one pose every 5 cm.
pub fn straight_path(goal: [f64; 2]) -> msgs::Path {
    let n = ((goal[0].hypot(goal[1])) / 0.05).ceil().max(1.0) as usize;
    let poses = (0..=n)
        .map(|i| {
            let s = i as f64 / n as f64;
            msgs::PoseStamped {
                header: msgs::Header::new(msgs::Time::default(), "map"),
                pose: msgs::Pose {
                    position: msgs::Point { x: goal[0] * s, y: goal[1] * s, z: 0.0 },
                    orientation: msgs::Quaternion::IDENTITY,
                },
            }
        })
        .collect();
    msgs::Path { header: msgs::Header::new(msgs::Time::default(), "map"), poses }
}

/// Start the synthetic robot publishing scans at 20 Hz (see [`spawn_robot_at`]).
pub fn spawn_robot(node: &mut Node, world: Rc<RefCell<World>>) -> Result<(), NodeError> {
    spawn_robot_at(node, world, 20.0)
}

/// Start the synthetic robot: `/tf_static` once (transient local, before anyone listens: the node must get
/// it as a late joiner), then at `hz` `/scan` (360 beams, while `scans_on`), `/odom` and `/tf`.
pub fn spawn_robot_at(node: &mut Node, world: Rc<RefCell<World>>, hz: f64) -> Result<(), NodeError> {
    spawn_robot_rates(node, world, hz, hz)
}

/// [`spawn_robot_at`] with `/odom` and `/tf` at their own rate, as on a robot whose base controller and
/// state estimator publish at 30–100 Hz while the LiDAR runs at 10. Equal rates publish in one burst.
pub fn spawn_robot_rates(
    node: &mut Node,
    world: Rc<RefCell<World>>,
    scan_hz: f64,
    odom_hz: f64,
) -> Result<(), NodeError> {
    let scan_pub = publisher::<msgs::LaserScan>(node, "/scan", qos(false, false, 5))?;
    let odom_pub = publisher::<msgs::Odometry>(node, "/odom", qos(true, false, 10))?;
    let tf_pub = publisher::<msgs::TFMessage>(node, "/tf", qos(true, false, 100))?;
    let tf_static_pub = publisher::<msgs::TFMessage>(node, "/tf_static", qos(true, true, 1))?;
    tf_static_pub
        .publish(Wire(msgs::TFMessage { transforms: vec![tf("base_link", "laser", 0.0, 0.0, wall_stamp())] }))
        .map_err(|e| NodeError::Create { what: "/tf_static sample".into(), reason: format!("{e:?}") })?;
    let scan_world = Rc::clone(&world);
    let scans = async move {
        let mut iv = tokio::time::interval(Duration::from_secs_f64(1.0 / scan_hz));
        loop {
            iv.tick().await;
            let (on, range) = {
                let w = scan_world.borrow();
                (w.scans_on, w.range)
            };
            if on {
                let mut scan = scan_msg(360, range);
                scan.header.stamp = wall_stamp();
                let _ = scan_pub.publish(Wire(scan));
            }
        }
    };
    let motion = async move {
        let mut iv = tokio::time::interval(Duration::from_secs_f64(1.0 / odom_hz));
        loop {
            iv.tick().await;
            let pose = world.borrow().pose;
            let t = wall_stamp();
            let mut odom = msgs::Odometry {
                header: msgs::Header::new(t, "odom"),
                child_frame_id: "base_link".into(),
                ..Default::default()
            };
            odom.pose.pose.position = msgs::Point { x: pose[0], y: pose[1], z: 0.0 };
            let _ = odom_pub.publish(Wire(odom));
            let tfs = vec![tf("map", "odom", 0.0, 0.0, t), tf("odom", "base_link", pose[0], pose[1], t)];
            let _ = tf_pub.publish(Wire(msgs::TFMessage { transforms: tfs }));
        }
    };
    tokio::task::spawn_local(async move {
        let _keep = tf_static_pub;
        futures::future::join(scans, motion).await;
    });
    Ok(())
}

/// Every `cmd_vel` received, with its arrival time.
pub type CmdLog = Rc<RefCell<Vec<(Instant, [f64; 2])>>>;

/// Record `cmd_vel` (Twist, reliable reader as base controllers use) on `topic`.
pub fn record_cmd_vel(node: &mut Node, topic: &str) -> Result<CmdLog, NodeError> {
    record_with::<msgs::Twist, _>(node, topic, |t, _| Some((Instant::now(), [t.linear.x, t.linear.y])))
}

/// Messages with their arrival times, in arrival order.
pub type Recording<T> = Rc<RefCell<Vec<(Instant, T)>>>;

/// Every `T` that arrives on `topic` (reliable volatile reader, keep last 10), with its arrival time.
pub fn record<T: RosMessage + 'static>(node: &mut Node, topic: &str) -> Result<Recording<T>, NodeError> {
    record_with::<T, _>(node, topic, |m, _| Some((Instant::now(), m)))
}

/// What `keep` makes of each `T` that arrives on `topic` (reliable volatile reader, keep last 10), in
/// arrival order; `None` keeps nothing. The one reader task behind the recorders here and in the benchmark.
pub fn record_with<T: RosMessage + 'static, V: 'static>(
    node: &mut Node,
    topic: &str,
    keep: impl Fn(T, &ros2_client::MessageInfo) -> Option<V> + 'static,
) -> Result<Rc<RefCell<Vec<V>>>, NodeError> {
    let sub = subscription::<T>(node, topic, qos(true, false, 10))?;
    let log = Rc::new(RefCell::new(Vec::new()));
    let l = Rc::clone(&log);
    tokio::task::spawn_local(async move {
        let s = sub.async_stream();
        futures::pin_mut!(s);
        while let Some(r) = s.next().await {
            if let Some(v) = r.ok().and_then(|(Wire(m), info)| keep(m, &info)) {
                l.borrow_mut().push(v);
            }
        }
    });
    Ok(log)
}

/// Wait up to `total` for `ready()` to resolve — e.g. `|| client.goal_client().wait_for_service(&node)` —
/// calling it afresh with 100 ms timeouts. ros2-client 0.12's `wait_for_service` learns of matches through a
/// small event queue that can drop events in a discovery burst, so one long wait can miss a server that is
/// there; each new call re-checks the match table. Returns whether it resolved in time.
pub async fn poll_until_ready<F, Fut>(total: Duration, mut ready: F) -> bool
where
    F: FnMut() -> Fut,
    Fut: std::future::Future,
{
    let end = Instant::now() + total;
    loop {
        if tokio::time::timeout(Duration::from_millis(100), ready()).await.is_ok() {
            return true;
        }
        if Instant::now() >= end {
            return false;
        }
    }
}

/// Wait (polling) until `cond` holds or `timeout` passes; returns whether it held.
pub async fn wait_until(timeout: Duration, mut cond: impl FnMut() -> bool) -> bool {
    let end = Instant::now() + timeout;
    while Instant::now() < end {
        if cond() {
            return true;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    cond()
}

/// Speed of a command.
pub fn norm(v: [f64; 2]) -> f64 {
    v[0].hypot(v[1])
}

/// Messages received in `[from, to)`.
pub fn between(log: &CmdLog, from: Instant, to: Instant) -> Vec<(Instant, [f64; 2])> {
    log.borrow().iter().filter(|(t, _)| *t >= from && *t < to).cloned().collect()
}
