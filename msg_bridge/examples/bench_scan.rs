//! Time `downsample_scan` on the corridor fixture scan (360 readings) and a synthetic 1147-reading scan.
//! `cargo run --release -p msg_bridge --example bench_scan`

use msg_bridge::msgs::{decode, LaserScan};
use msg_bridge::scan::{downsample_scan, LaserMount, ScanConfig};
use std::time::Instant;

fn time(name: &str, scan: &LaserScan) {
    let mount = LaserMount::planar(0.05, 0.0, std::f64::consts::PI);
    let cfg = ScanConfig { n_beams: 180, lidar_range: 1.0, footprint_inflation: 0.15 };
    let mut out = [0.0f32; 180];
    let iters = 20_000;
    for _ in 0..1000 {
        downsample_scan(scan, &mount, &cfg, &mut out).unwrap();
    }
    let t = Instant::now();
    for _ in 0..iters {
        downsample_scan(std::hint::black_box(scan), &mount, &cfg, &mut out).unwrap();
        std::hint::black_box(&out);
    }
    let per = t.elapsed().as_secs_f64() / iters as f64 * 1e6;
    println!("{name}: {} readings -> 180 beams: {per:.2} µs/scan", scan.ranges.len());
}

fn main() {
    let bytes =
        std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/corridor_scan_t0.cdr")).expect("fixture");
    let scan: LaserScan = decode(&bytes).expect("decode");
    time("corridor_scan_t0", &scan);
    let t = Instant::now();
    let n = 20_000;
    for _ in 0..n {
        std::hint::black_box(decode::<LaserScan>(std::hint::black_box(&bytes)).unwrap());
    }
    println!("decode LaserScan ({} bytes): {:.2} µs", bytes.len(), t.elapsed().as_secs_f64() / n as f64 * 1e6);
    let n = 1147;
    let inc = std::f32::consts::TAU / n as f32;
    let big = LaserScan {
        angle_min: -std::f32::consts::PI,
        angle_increment: inc,
        range_min: 0.05,
        range_max: 30.0,
        ranges: (0..n).map(|i| 0.5 + (i % 17) as f32 * 0.1).collect(),
        ..Default::default()
    };
    time("synthetic", &big);
}
