//! Shared fixtures for integration tests: small policy models, ROS message builders and directory helpers.
#![allow(dead_code)]

use dfps_nav::model::{ModelInfo, PolicyModel};
use dfps_nav::nn::{Activation, Layer, Mlp};
use msg_bridge::contract::ObservationContract;
use msg_bridge::msgs::{
    Header, LaserScan, Odometry, Path, Point, Pose, PoseStamped, Quaternion, TFMessage, Time, Transform,
    TransformStamped, Vector3,
};

/// [`goal_seeking_model`] saved as a model file in a fresh temporary directory, which is removed when the
/// returned [`tempfile::TempDir`] drops (also when the test panics).
pub fn goal_seeking_model_file(k_goal: f32, k_vel: f32) -> (tempfile::TempDir, std::path::PathBuf) {
    let dir = tempfile::tempdir().expect("create a temporary directory");
    let path = dir.path().join("goal_seeking.safetensors");
    goal_seeking_model(k_goal, k_vel).save(&path).expect("write the goal-seeking model");
    (dir, path)
}

/// A hand-built linear "policy": `a = k_goal · goal_rel − k_vel · v`, i.e. a PD controller toward the local
/// goal. Not a trained model — a deterministic stand-in that lets plumbing tests check direction of travel.
pub fn goal_seeking_model(k_goal: f32, k_vel: f32) -> PolicyModel {
    let contract = ObservationContract::default();
    let d = contract.obs_dim();
    let mut l = Layer::zeros(d, 2);
    l.w[[0, 0]] = k_goal;
    l.w[[1, 1]] = k_goal;
    l.w[[2, 0]] = -k_vel;
    l.w[[3, 1]] = -k_vel;
    PolicyModel {
        actor: Mlp { layers: vec![l], activation: Activation::Tanh },
        obs_mean: vec![0.0; d],
        obs_var: vec![1.0; d],
        obs_clip: 10.0,
        norm_eps: 0.0,
        log_std: [0.0; 2],
        contract,
        symmetric: false,
        info: ModelInfo::default(),
    }
}

/// A randomly initialised actor of the paper's size.
pub fn random_model(seed: u64) -> PolicyModel {
    PolicyModel::random(seed, 1.0)
}

pub fn t(secs: f64) -> Time {
    Time::from_nanos((secs * 1e9) as i64)
}

pub fn header(stamp: Time, frame: &str) -> Header {
    Header::new(stamp, frame)
}

/// A scan whose reading i is `f(angle_i)`.
pub fn scan(stamp: Time, frame: &str, n: usize, angle_min: f32, inc: f32, f: impl Fn(f32) -> f32) -> LaserScan {
    LaserScan {
        header: header(stamp, frame),
        angle_min,
        angle_max: angle_min + inc * (n as f32 - 1.0),
        angle_increment: inc,
        time_increment: 0.0,
        scan_time: 0.1,
        range_min: 0.1,
        range_max: 12.0,
        ranges: (0..n).map(|i| f(angle_min + inc * i as f32)).collect(),
        intensities: vec![],
    }
}

/// An open-space 360-beam scan (all +inf), laser frame `laser`.
pub fn open_scan(stamp: Time) -> LaserScan {
    scan(stamp, "laser", 360, -std::f32::consts::PI, std::f32::consts::TAU / 360.0, |_| f32::INFINITY)
}

pub fn odom(stamp: Time, x: f64, y: f64, vx: f64, vy: f64) -> Odometry {
    let mut o = Odometry { header: header(stamp, "odom"), child_frame_id: "base_link".into(), ..Default::default() };
    o.pose.pose.position = Point { x, y, z: 0.0 };
    o.twist.twist.linear = Vector3 { x: vx, y: vy, z: 0.0 };
    o
}

pub fn tf(stamp: Time, parent: &str, child: &str, x: f64, y: f64, yaw: f64) -> TransformStamped {
    TransformStamped {
        header: header(stamp, parent),
        child_frame_id: child.into(),
        transform: Transform { translation: Vector3 { x, y, z: 0.0 }, rotation: Quaternion::from_yaw(yaw) },
    }
}

/// `/tf`: map→odom identity and odom→base_link at (x, y, yaw).
pub fn tf_dynamic(stamp: Time, x: f64, y: f64, yaw: f64) -> TFMessage {
    TFMessage { transforms: vec![tf(stamp, "map", "odom", 0.0, 0.0, 0.0), tf(stamp, "odom", "base_link", x, y, yaw)] }
}

/// `/tf_static`: base_link→laser at the origin with the given mount yaw.
pub fn tf_static(mount_yaw: f64) -> TFMessage {
    TFMessage { transforms: vec![tf(Time::default(), "base_link", "laser", 0.0, 0.0, mount_yaw)] }
}

/// A straight `map`-frame path from `a` to `b` with poses every 5 cm.
pub fn straight_path(stamp: Time, a: [f64; 2], b: [f64; 2]) -> Path {
    let n = ((((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt() / 0.05).ceil() as usize).max(1);
    Path {
        header: header(stamp, "map"),
        poses: (0..=n)
            .map(|i| {
                let s = i as f64 / n as f64;
                PoseStamped {
                    header: header(stamp, "map"),
                    pose: Pose {
                        position: Point { x: a[0] + s * (b[0] - a[0]), y: a[1] + s * (b[1] - a[1]), z: 0.0 },
                        orientation: Quaternion::default(),
                    },
                }
            })
            .collect(),
    }
}

/// Copies the files of `from` (one level, as a bag directory is) into `to`, creating it.
pub fn copy_dir(from: &std::path::Path, to: &std::path::Path) {
    std::fs::create_dir_all(to).expect("create the copy's directory");
    for e in std::fs::read_dir(from).expect("list the directory to copy") {
        let e = e.expect("a directory entry");
        std::fs::copy(e.path(), to.join(e.file_name())).expect("copy a file");
    }
}

/// Names and contents of the files in `dir`, sorted by name: compare two of these to show that outputs are
/// byte-identical, or that reading a directory changed nothing in it.
pub fn dir_contents(dir: &std::path::Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<_> = std::fs::read_dir(dir)
        .expect("list the directory")
        .map(|e| {
            let e = e.expect("a directory entry");
            (e.file_name().to_string_lossy().into_owned(), std::fs::read(e.path()).expect("read a file"))
        })
        .collect();
    v.sort();
    v
}
