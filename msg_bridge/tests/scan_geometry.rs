//! Scan downsampling against synthetic scans of known geometry: a wall at x = 1 m in `base_link` must show
//! at beam 0 (and at 1/cos θ on the beams beside it) whatever the laser's beam count, start angle, direction
//! of rotation and mounting pose. Plus the real corridor scan through the real `tf_static` mount.

use msg_bridge::msgs::{decode, Header, LaserScan, TFMessage, Time};
use msg_bridge::scan::{downsample_scan, LaserMount, ScanConfig};
use msg_bridge::tf::TfBuffer;
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use proptest::prelude::*;
use std::f64::consts::PI;

const WALL_X: f64 = 1.0;

/// Ray-cast the wall `x = WALL_X` (base_link) for a laser at `mount` with `n` readings from `angle_min`
/// stepping `inc`; misses read +inf.
fn wall_scan(n: usize, angle_min: f32, inc: f32, mount: &LaserMount) -> LaserScan {
    let ranges = (0..n)
        .map(|k| {
            let th = angle_min as f64 + k as f64 * inc as f64;
            let (lx, ly) = (th.cos(), th.sin());
            let dx = mount.m[0][0] * lx + mount.m[0][1] * ly; // ray direction in base_link
            if dx <= 1e-9 {
                return f32::INFINITY;
            }
            let t = (WALL_X - mount.x) / dx;
            if t > 30.0 {
                f32::INFINITY
            } else {
                t as f32
            }
        })
        .collect::<Vec<_>>();
    LaserScan {
        header: Header::new(Time::default(), "laser"),
        angle_min,
        angle_max: angle_min + inc * (n as f32 - 1.0),
        angle_increment: inc,
        range_min: 0.05,
        range_max: 30.0,
        ranges,
        ..Default::default()
    }
}

/// Every beam within ±60° of +x reads the wall at 1/cos θ (within its 2° bin), the rest read R.
fn check_wall(out: &[f32], r: f32) {
    let n = out.len();
    let half_bin = PI / n as f64;
    assert!((out[0] as f64 - WALL_X).abs() < 2e-3, "beam 0 = {}", out[0]);
    for (i, &v) in out.iter().enumerate() {
        let a = i as f64 * 2.0 * PI / n as f64;
        let a = if a > PI { a - 2.0 * PI } else { a };
        if a.abs() < PI / 3.0 {
            let lo = WALL_X / (a.abs() - half_bin).max(0.0).cos() - 1e-4;
            let hi = WALL_X / (a.abs() + half_bin).cos() + 1e-4;
            assert!((lo..=hi).contains(&(v as f64)), "beam {i} ({:.1}°) = {v}, want [{lo}, {hi}]", a.to_degrees());
        } else if a.abs() > PI / 2.0 + 0.2 {
            assert_eq!(v, r, "beam {i} looks away from the wall");
        }
    }
}

fn run(scan: &LaserScan, mount: &LaserMount) -> Vec<f32> {
    let cfg = ScanConfig { n_beams: 180, lidar_range: 2.5, footprint_inflation: 0.0 };
    let mut out = vec![0.0; 180];
    let used = downsample_scan(scan, mount, &cfg, &mut out).unwrap();
    assert!(used > 0);
    out
}

#[test]
fn wall_ahead_360_720_1147_beams() {
    let m = LaserMount::default();
    for n in [360usize, 720, 1147] {
        let inc = (2.0 * PI / n as f64) as f32;
        check_wall(&run(&wall_scan(n, -std::f32::consts::PI, inc, &m), &m), 2.5);
        check_wall(&run(&wall_scan(n, 0.0, inc, &m), &m), 2.5);
    }
}

#[test]
fn wall_ahead_reversed_increment() {
    let m = LaserMount::default();
    let inc = -(2.0 * PI / 360.0) as f32;
    check_wall(&run(&wall_scan(360, std::f32::consts::PI, inc, &m), &m), 2.5);
}

#[test]
fn wall_ahead_laser_yaw_pi_and_offset() {
    for m in [LaserMount::planar(0.0, 0.0, PI), LaserMount::planar(0.05, 0.0, PI), LaserMount::planar(-0.2, 0.15, 2.0)]
    {
        let inc = (2.0 * PI / 360.0) as f32;
        check_wall(&run(&wall_scan(360, -std::f32::consts::PI, inc, &m), &m), 2.5);
    }
}

#[test]
fn upside_down_laser_from_tf() {
    // Roll π: the laser's +y points to base_link −y, so its CCW scan turns clockwise in base_link.
    let iso = Isometry3::from_parts(Translation3::new(0.1, 0.0, 0.3), UnitQuaternion::from_euler_angles(PI, 0.0, 0.0));
    let m = LaserMount::from_isometry(&iso);
    assert!((m.m[1][1] + 1.0).abs() < 1e-12);
    let inc = (2.0 * PI / 720.0) as f32;
    check_wall(&run(&wall_scan(720, 0.0, inc, &m), &m), 2.5);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn wall_ahead_any_laser(
        n in 360usize..1500,
        angle_min in -7.0f32..7.0,
        reversed in any::<bool>(),
        x in -0.3f64..0.3,
        y in -0.3f64..0.3,
        yaw in -4.0f64..4.0,
    ) {
        let inc = (2.0 * PI / n as f64) as f32 * if reversed { -1.0 } else { 1.0 };
        let m = LaserMount::planar(x, y, yaw);
        check_wall(&run(&wall_scan(n, angle_min, inc, &m), &m), 2.5);
    }
}

fn fixture(name: &str) -> Vec<u8> {
    std::fs::read(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures").join(name)).unwrap()
}

#[test]
fn corridor_scan_through_tf_static_mount() {
    // corridor_truth.json at t = 0: robot at (0.5, 0) yaw 0; walls y = ±1; open ends; pillar (1.6, 0.45) r 0.2.
    let mut tf = TfBuffer::new();
    let tf_static: TFMessage = decode(&fixture("corridor_tf_static.cdr")).unwrap();
    tf.add_message(&tf_static, true).unwrap();
    let scan: LaserScan = decode(&fixture("corridor_scan_t0.cdr")).unwrap();
    let mount = LaserMount::lookup(&tf, "base_link", &scan, scan.header.stamp, 0.1).unwrap();
    assert!((mount.x - 0.05).abs() < 1e-12 && (mount.m[0][0] + 1.0).abs() < 1e-12);
    let cfg = ScanConfig { n_beams: 180, lidar_range: 3.0, footprint_inflation: 0.0 };
    let mut out = vec![0.0; 180];
    downsample_scan(&scan, &mount, &cfg, &mut out).unwrap();
    assert_eq!(out[0], 3.0, "open corridor straight ahead");
    assert_eq!(out[90], 3.0, "open end 0.5 m behind");
    for i in [45, 135] {
        assert!((out[i] - 1.0).abs() < 0.04, "side wall beam {i} = {}", out[i]);
    }
    // The pillar ahead-left: bearing atan2(0.45, 1.1) = 22.2°, surface ≈ 0.988 m from base_link. Had the
    // yaw-π mount been ignored it would appear behind-right (beam 101), which is open.
    let expect = (1.1f32).hypot(0.45) - 0.2;
    assert!((out[11] - expect).abs() < 0.05, "pillar beam 11 = {} want {expect}", out[11]);
    assert_eq!(out[101], 3.0);
}
