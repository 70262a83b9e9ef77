//! Every message type survives encode → decode unchanged, with non-default values in every field, and the
//! types whose alignment is easy to get wrong (bool/u8/u16 before wider fields) match hand-built bytes.

use msg_bridge::msgs::*;

fn rt<T: RosMessage + PartialEq + std::fmt::Debug>(v: &T) {
    let b = encode(v);
    assert_eq!(&b[..4], &[0, 1, 0, 0], "{}: CDR_LE header", T::TYPE_NAME);
    let back: T = decode(&b).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(&back, v, "{}", T::TYPE_NAME);
}

fn hdr(frame: &str) -> Header {
    Header::new(Time { sec: -3, nanosec: 999_999_999 }, frame)
}

fn pose(k: f64) -> Pose {
    Pose { position: Point { x: k, y: -k, z: 0.5 * k }, orientation: Quaternion::from_yaw(k) }
}

fn cov(k: f64) -> [f64; 36] {
    std::array::from_fn(|i| i as f64 * k)
}

fn twist(k: f64) -> Twist {
    Twist { linear: Vector3 { x: k, y: 2.0 * k, z: 3.0 * k }, angular: Vector3 { x: -k, y: -2.0 * k, z: -3.0 * k } }
}

fn tfs(parent: &str, child: &str, k: f64) -> TransformStamped {
    TransformStamped {
        header: hdr(parent),
        child_frame_id: child.into(),
        transform: Transform { translation: Vector3 { x: k, y: k, z: k }, rotation: Quaternion::from_yaw(k) },
    }
}

fn path(n: usize) -> Path {
    Path {
        header: hdr("map"),
        poses: (0..n)
            .map(|i| PoseStamped { header: hdr(if i % 2 == 0 { "map" } else { "m" }), pose: pose(i as f64) })
            .collect(),
    }
}

#[test]
fn all_types_round_trip() {
    rt(&Time { sec: i32::MIN, nanosec: 7 });
    rt(&hdr("base_link"));
    rt(&hdr(""));
    rt(&Empty::default());
    rt(&Vector3 { x: 1.0, y: -2.0, z: f64::MAX });
    rt(&Point { x: 0.1, y: 0.2, z: 0.3 });
    rt(&Quaternion::from_yaw(1.0));
    rt(&pose(1.5));
    rt(&PoseStamped { header: hdr("a"), pose: pose(2.0) });
    rt(&twist(0.25));
    rt(&TwistStamped { header: hdr("ab"), twist: twist(1.0) });
    rt(&tfs("odom", "base_link", 0.3).transform);
    rt(&tfs("odom", "base_link", 0.3));
    rt(&PoseWithCovariance { pose: pose(3.0), covariance: cov(0.5) });
    rt(&TwistWithCovariance { twist: twist(3.0), covariance: cov(-0.5) });
    rt(&LaserScan {
        header: hdr("laser"),
        angle_min: -3.0,
        angle_max: 3.0,
        angle_increment: -0.01,
        time_increment: 1e-5,
        scan_time: 0.1,
        range_min: 0.1,
        range_max: 30.0,
        ranges: vec![1.0, f32::INFINITY, f32::NEG_INFINITY, 0.0],
        intensities: vec![5.0; 3],
    });
    rt(&Odometry {
        header: hdr("odom"),
        child_frame_id: "base_link".into(),
        pose: PoseWithCovariance { pose: pose(1.0), covariance: cov(1.0) },
        twist: TwistWithCovariance { twist: twist(1.0), covariance: cov(2.0) },
    });
    rt(&path(0));
    rt(&path(7));
    rt(&TFMessage { transforms: vec![] });
    rt(&TFMessage { transforms: vec![tfs("map", "odom", 1.0), tfs("odom", "b", 2.0)] });
    rt(&SpeedLimit { header: hdr("map"), percentage: true, speed_limit: 55.5 });
    rt(&FollowPathGoal {
        path: path(3),
        controller_id: "FollowPath".into(),
        goal_checker_id: "general_goal_checker".into(),
        progress_checker_id: "progress_checker".into(),
    });
    rt(&FollowPathGoalHumble { path: path(2), controller_id: "c".into(), goal_checker_id: "".into() });
    rt(&FollowPathResult {
        result: Empty::default(),
        error_code: FollowPathResult::TF_ERROR,
        error_msg: "no transform".into(),
    });
    rt(&FollowPathResultHumble::default());
    rt(&FollowPathFeedback { distance_to_goal: 2.5, speed: 0.3 });
}

#[test]
fn action_wrappers_round_trip_and_layout() {
    let id = Uuid { uuid: std::array::from_fn(|i| i as u8 + 1) };
    rt(&FollowPathSendGoalRequest { goal_id: id, goal: FollowPathGoal { path: path(2), ..Default::default() } });
    rt(&FollowPathSendGoalRequest { goal_id: id, goal: FollowPathGoalHumble { path: path(1), ..Default::default() } });
    rt(&FollowPathSendGoalResponse { accepted: true, stamp: Time { sec: 5, nanosec: 6 } });
    rt(&FollowPathGetResultRequest { goal_id: id });
    rt(&FollowPathGetResultResponse {
        status: goal_status::STATUS_ABORTED,
        result: FollowPathResult { error_code: FollowPathResult::NO_VALID_CONTROL, ..Default::default() },
    });
    rt(&FollowPathGetResultResponse {
        status: goal_status::STATUS_SUCCEEDED,
        result: FollowPathResultHumble::default(),
    });
    rt(&FollowPathFeedbackMessage { goal_id: id, feedback: FollowPathFeedback { distance_to_goal: 1.0, speed: 0.2 } });
    // The UUID is a fixed array: 16 raw bytes, no length prefix.
    let b = encode(&FollowPathGetResultRequest { goal_id: id });
    assert_eq!(b.len(), 4 + 16);
    assert_eq!(&b[4..], &id.uuid);
    // Feedback message: 16-byte id, then two float32.
    assert_eq!(encode(&FollowPathFeedbackMessage::default()).len(), 4 + 16 + 8);
}

#[test]
fn type_names_are_fully_qualified() {
    assert_eq!(LaserScan::TYPE_NAME, "sensor_msgs/msg/LaserScan");
    assert_eq!(TFMessage::TYPE_NAME, "tf2_msgs/msg/TFMessage");
    assert_eq!(Odometry::TYPE_NAME, "nav_msgs/msg/Odometry");
    assert_eq!(Path::TYPE_NAME, "nav_msgs/msg/Path");
    assert_eq!(PoseStamped::TYPE_NAME, "geometry_msgs/msg/PoseStamped");
    assert_eq!(Twist::TYPE_NAME, "geometry_msgs/msg/Twist");
    assert_eq!(SpeedLimit::TYPE_NAME, "nav2_msgs/msg/SpeedLimit");
    assert_eq!(FollowPathGoal::TYPE_NAME, "nav2_msgs/action/FollowPath_Goal");
    assert_eq!(FollowPathResult::TYPE_NAME, "nav2_msgs/action/FollowPath_Result");
}

#[test]
fn speed_limit_layout_pads_bool_to_eight() {
    let m = SpeedLimit { header: Header::new(Time { sec: 1, nanosec: 2 }, "m"), percentage: true, speed_limit: 0.5 };
    let mut want = vec![0, 1, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0, 2, 0, 0, 0, b'm', 0];
    want.push(1); // bool at body offset 14
    want.push(0); // pad to body offset 16 (8-aligned)
    want.extend_from_slice(&0.5f64.to_le_bytes());
    assert_eq!(encode(&m), want);
}

#[test]
fn follow_path_result_layout() {
    // Jazzy: Empty (1 byte), pad 1, uint16 error_code, string error_msg (4-aligned length + bytes + NUL).
    let r = FollowPathResult { result: Empty::default(), error_code: 103, error_msg: "x".into() };
    assert_eq!(encode(&r), [0, 1, 0, 0, 0, 0, 103, 0, 2, 0, 0, 0, b'x', 0]);
    // Humble: only the Empty placeholder byte.
    assert_eq!(encode(&FollowPathResultHumble::default()), [0, 1, 0, 0, 0]);
    // A Humble result cannot be read as Jazzy's, nor the other way round (beyond padding).
    assert!(decode::<FollowPathResult>(&encode(&FollowPathResultHumble::default())).is_err());
    assert!(decode::<FollowPathResultHumble>(&encode(&r)).is_err());
}
