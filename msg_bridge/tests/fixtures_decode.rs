//! Decode real CDR blobs taken from the repository's rosbag2 files (see `tests/fixtures/README.md`) and
//! check the values against the generator's ground truth (`tests/fixtures/bags/corridor_truth.json`), then
//! re-encode them and demand the exact same bytes — the proof that our structs match the ROS wire layout.

use msg_bridge::msgs::*;

const BAG_START_NS: i64 = 1_718_000_000_000_000_000; // corridor_truth.json: bag_start_time_ns

fn fixture(name: &str) -> Vec<u8> {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures").join(name);
    std::fs::read(&p).unwrap_or_else(|e| panic!("reading {}: {e}", p.display()))
}

/// Decode, then re-encode and compare bytes.
fn decode_exact<T: RosMessage + std::fmt::Debug>(name: &str) -> T {
    let bytes = fixture(name);
    let msg: T = decode(&bytes).unwrap_or_else(|e| panic!("{name}: {e}"));
    assert_eq!(encode(&msg), bytes, "{name}: re-encoding differs from the bag's bytes");
    msg
}

fn stamp_at(t_s: f64) -> Time {
    Time::from_nanos(BAG_START_NS + (t_s * 1e9).round() as i64)
}

#[test]
fn corridor_scan_matches_truth() {
    let s: LaserScan = decode_exact("corridor_scan_t0.cdr");
    assert_eq!(s.header.frame_id, "laser");
    assert_eq!(s.header.stamp, stamp_at(0.0));
    assert_eq!(s.ranges.len(), 360);
    assert_eq!(s.intensities.len(), 360);
    assert_eq!(s.angle_min, -std::f32::consts::PI); // -3.1415927410125732 as f32
    assert_eq!(s.angle_increment, 0.017_453_292_f32);
    assert_eq!(s.angle_max, 3.124_139_3_f32);
    assert_eq!((s.range_min, s.range_max), (0.15, 12.0));
    assert_eq!(s.scan_time, 0.1);
    // At t = 0 the robot is at (0.5, 0) yaw 0 and the laser is mounted yaw π, so reading i looks along world
    // angle i·1°: reading 0 runs down the open corridor (+inf), 90 and 270 hit the walls 1 m away (σ 0.01).
    assert_eq!(s.ranges[0], f32::INFINITY);
    assert_eq!(s.ranges[180], f32::INFINITY);
    for i in [90, 270] {
        assert!((s.ranges[i] - 1.0).abs() < 0.05, "reading {i} = {}", s.ranges[i]);
        assert_eq!(s.intensities[i], 47.0);
    }
    let s5: LaserScan = decode_exact("corridor_scan_t5.cdr");
    assert_eq!(s5.header.stamp, stamp_at(5.0));
}

#[test]
fn corridor_tf_static_is_laser_mount_yaw_pi() {
    let m: TFMessage = decode_exact("corridor_tf_static.cdr");
    assert_eq!(m.transforms.len(), 1);
    let t = &m.transforms[0];
    assert_eq!(t.header.frame_id, "base_link");
    assert_eq!(t.child_frame_id, "laser");
    // stamp_offset_s: -2.0 relative to the bag start
    assert_eq!(t.header.stamp, stamp_at(-2.0));
    let tr = t.transform.translation;
    assert_eq!((tr.x, tr.y, tr.z), (0.05, 0.0, 0.15));
    assert!((t.transform.rotation.yaw().abs() - std::f64::consts::PI).abs() < 1e-9);
}

#[test]
fn corridor_tf_map_odom_offset_and_odom_base() {
    let m: TFMessage = decode_exact("corridor_tf_map_odom_t5.cdr");
    let t = &m.transforms[0];
    assert_eq!((t.header.frame_id.as_str(), t.child_frame_id.as_str()), ("map", "odom"));
    let tr = t.transform.translation;
    assert!((tr.x - 0.3).abs() < 1e-12 && (tr.y + 0.2).abs() < 1e-12 && tr.z == 0.0);
    assert!((t.transform.rotation.yaw() - 0.05).abs() < 1e-12);

    let m: TFMessage = decode_exact("corridor_tf_odom_base_t5.cdr");
    let t = &m.transforms[0];
    assert_eq!((t.header.frame_id.as_str(), t.child_frame_id.as_str()), ("odom", "base_link"));
    assert_eq!(t.header.stamp, stamp_at(5.0));
    // trajectory_10hz row t=5.0: map pose (2.100072, -0.161128, yaw 0.001572); T_odom_base = T_map_odom⁻¹ T_map_base.
    let (c, s) = (0.05f64.cos(), 0.05f64.sin());
    let (dx, dy) = (2.100072 - 0.3, -0.161128 + 0.2);
    let (ox, oy) = (c * dx + s * dy, -s * dx + c * dy);
    let tr = t.transform.translation;
    assert!((tr.x - ox).abs() < 1e-5 && (tr.y - oy).abs() < 1e-5, "{tr:?} vs ({ox}, {oy})");
    assert!((t.transform.rotation.yaw() - (0.001572 - 0.05)).abs() < 1e-5);
}

#[test]
fn corridor_odom_twist_in_base_link() {
    let o: Odometry = decode_exact("corridor_odom_t5.cdr");
    assert_eq!(o.header.frame_id, "odom");
    assert_eq!(o.child_frame_id, "base_link");
    assert_eq!(o.header.stamp, stamp_at(5.0));
    // The robot slows for the person around t = 5 s but still moves forward at ~0.2 m/s (cmd_vel rows).
    let v = o.twist.twist.linear;
    assert!(v.x > 0.1 && v.x < 0.4, "{v:?}");
    assert_eq!(o.twist.twist.angular.x, 0.0);
    assert!(o.pose.covariance.iter().all(|c| c.is_finite()));
}

#[test]
fn corridor_plan_and_goal() {
    let p: Path = decode_exact("corridor_plan_t0.2.cdr");
    assert_eq!(p.header.frame_id, "map");
    assert_eq!(p.header.stamp, stamp_at(0.2));
    assert_eq!(p.poses.len(), 106); // plan.messages[0].n_poses
    let first = p.poses[0].pose.position;
    let last = p.poses.last().unwrap().pose.position;
    assert!((first.x - 0.5).abs() < 1e-6 && first.y.abs() < 1e-6);
    assert!((last.x - 5.5).abs() < 1e-6 && last.y.abs() < 1e-6);
    // spacing_m 0.05
    let d = (p.poses[1].pose.position.x - first.x).hypot(p.poses[1].pose.position.y - first.y);
    assert!((d - 0.05).abs() < 0.01, "spacing {d}");

    let p: Path = decode_exact("corridor_plan_t14.2.cdr");
    assert_eq!(p.poses.len(), 5);

    let g: PoseStamped = decode_exact("corridor_goal_pose.cdr");
    assert_eq!(g.header.frame_id, "map");
    assert_eq!(g.header.stamp, stamp_at(0.1));
    assert_eq!((g.pose.position.x, g.pose.position.y), (5.5, 0.0));
}

#[test]
fn corridor_cmd_vel_is_planar() {
    let t: Twist = decode_exact("corridor_cmd_vel_51.cdr");
    assert!(t.linear.x > 0.1 && t.linear.x <= 0.4);
    assert_eq!(t.angular.z, 0.0); // "angular.z command is always 0"
}

#[test]
fn real_humble_scan_decodes() {
    for name in ["mumble_scan_0.cdr", "mumble_scan_73.cdr"] {
        let s: LaserScan = decode_exact(name);
        assert_eq!(s.header.frame_id, "laser_frame");
        assert_eq!(s.ranges.len(), 360);
        assert!(s.intensities.is_empty());
        assert!(s.angle_increment > 0.0);
        assert!((s.angle_min + s.angle_increment * 360.0 - std::f32::consts::TAU).abs() < 0.05);
        assert!(s.ranges.iter().any(|r| r.is_finite()));
    }
}

#[test]
fn corridor_tf_chain_gives_truth_pose() {
    use msg_bridge::tf::{planar, TfBuffer};
    let mut tf = TfBuffer::new();
    tf.add_message(&decode_exact::<TFMessage>("corridor_tf_static.cdr"), true).unwrap();
    tf.add_message(&decode_exact::<TFMessage>("corridor_tf_map_odom_t5.cdr"), false).unwrap();
    tf.add_message(&decode_exact::<TFMessage>("corridor_tf_odom_base_t5.cdr"), false).unwrap();
    // trajectory_10hz row t = 5.0: (2.100072, -0.161128, yaw 0.001572) in map.
    let (x, y, yaw) = planar(&tf.lookup("map", "base_link", stamp_at(5.05), 0.1).unwrap());
    assert!((x - 2.100072).abs() < 1e-5 && (y + 0.161128).abs() < 1e-5 && (yaw - 0.001572).abs() < 1e-5);
    // The laser is 0.05 m ahead of base_link, looking backwards.
    let (lx, ly, lyaw) = planar(&tf.lookup("map", "laser", stamp_at(5.05), 0.1).unwrap());
    assert!((lx - (x + 0.05 * yaw.cos())).abs() < 1e-6 && (ly - (y + 0.05 * yaw.sin())).abs() < 1e-6);
    assert!(((lyaw - yaw).abs() - std::f64::consts::PI).abs() < 1e-6);
    // 0.5 s later nothing new arrived: the odometry link is stale.
    assert!(matches!(tf.lookup("map", "base_link", stamp_at(5.5), 0.1), Err(msg_bridge::tf::TfError::Stale { .. })));
}
