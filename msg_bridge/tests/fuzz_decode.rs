//! Fuzz the CDR decoder: arbitrary bytes and mutated real fixtures, decoded as LaserScan, Path and
//! TFMessage (and fed on through the scan bridge), must never panic, hang or allocate without bound —
//! a corrupt length prefix of 4 G elements must fail as `Malformed`, not abort the robot node.
//!
//! Default: a few hundred cases per strategy so `cargo test` stays fast. For a long run set
//! `MSG_BRIDGE_FUZZ_SECS` (see docs/msg_bridge.md), e.g.
//! `MSG_BRIDGE_FUZZ_SECS=300 cargo test --release -p msg_bridge --test fuzz_decode -- --nocapture`.

use msg_bridge::msgs::{decode, LaserScan, Path, TFMessage};
use msg_bridge::scan::{downsample_scan, LaserMount, ScanConfig};
use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use std::time::{Duration, Instant};

const FIXTURES: &[&str] = &[
    "corridor_scan_t0.cdr",
    "mumble_scan_0.cdr",
    "corridor_plan_t14.2.cdr",
    "corridor_plan_t0.2.cdr",
    "corridor_tf_static.cdr",
    "corridor_tf_odom_base_t5.cdr",
];

fn fixtures() -> Vec<Vec<u8>> {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures");
    FIXTURES.iter().map(|f| std::fs::read(dir.join(f)).unwrap()).collect()
}

/// Decode as every fuzzed type; push decoded scans through the bridge too.
fn exercise(bytes: &[u8]) {
    if let Ok(scan) = decode::<LaserScan>(bytes) {
        let mut out = [0.0f32; 180];
        let cfg = ScanConfig { n_beams: 180, lidar_range: 1.0, footprint_inflation: 0.1 };
        if downsample_scan(&scan, &LaserMount::planar(0.05, 0.0, std::f64::consts::PI), &cfg, &mut out).is_ok() {
            assert!(out.iter().all(|r| (0.0..=1.0).contains(r)), "scan bridge produced {out:?}");
        }
    }
    let _ = decode::<Path>(bytes);
    let _ = decode::<TFMessage>(bytes);
}

#[derive(Debug, Clone)]
enum Mutation {
    /// Overwrite one byte.
    Set(usize, u8),
    /// Overwrite an aligned u32 (length prefixes live there) with an extreme value.
    Len(usize, u32),
    /// Cut the buffer.
    Truncate(usize),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        (any::<usize>(), any::<u8>()).prop_map(|(i, b)| Mutation::Set(i, b)),
        (any::<usize>(), prop_oneof![Just(u32::MAX), Just(0x8000_0000), Just(0x0100_0000), any::<u32>()])
            .prop_map(|(i, v)| Mutation::Len(i, v)),
        any::<usize>().prop_map(Mutation::Truncate),
    ]
}

fn apply(mut b: Vec<u8>, muts: &[Mutation]) -> Vec<u8> {
    for m in muts {
        if b.is_empty() {
            break;
        }
        match *m {
            Mutation::Set(i, v) => {
                let i = i % b.len();
                b[i] = v;
            }
            Mutation::Len(i, v) => {
                if b.len() >= 8 {
                    // aligned to 4 within the body (after the 4-byte encapsulation header)
                    let i = 4 + ((i % (b.len() - 4)) & !3);
                    if i + 4 <= b.len() {
                        b[i..i + 4].copy_from_slice(&v.to_le_bytes());
                    }
                }
            }
            Mutation::Truncate(n) => {
                let n = n % (b.len() + 1);
                b.truncate(n);
            }
        }
    }
    b
}

fn budget() -> (u32, Option<Duration>) {
    match std::env::var("MSG_BRIDGE_FUZZ_SECS").ok().and_then(|s| s.parse::<u64>().ok()) {
        Some(s) => (10_000, Some(Duration::from_secs(s))),
        None => (300, None),
    }
}

/// Run `strategy` through `test` for `cases` cases, repeated until `deadline` if one is set.
fn run<S: Strategy>(strategy: S, test: impl Fn(S::Value) + Clone) -> u64
where
    S::Value: std::fmt::Debug,
{
    let (cases, dur) = budget();
    let deadline = dur.map(|d| Instant::now() + d);
    let mut total = 0u64;
    loop {
        let mut runner = TestRunner::new(Config { cases, failure_persistence: None, ..Config::default() });
        let t = test.clone();
        if let Err(e) = runner.run(&strategy, move |v| {
            t(v);
            Ok(())
        }) {
            panic!("fuzz failure: {e}");
        }
        total += cases as u64;
        match deadline {
            Some(d) if Instant::now() < d => continue,
            _ => break,
        }
    }
    total
}

#[test]
fn arbitrary_bytes_never_panic() {
    // Mostly a valid CDR_LE header so the body parser gets exercised, sometimes anything.
    let strat = (any::<bool>(), proptest::collection::vec(any::<u8>(), 0..512)).prop_map(|(hdr, mut b)| {
        if hdr && b.len() >= 4 {
            b[..4].copy_from_slice(&[0, 1, 0, 0]);
        }
        b
    });
    let n = run(strat, |b| exercise(&b));
    eprintln!("arbitrary_bytes_never_panic: {n} cases");
}

#[test]
fn mutated_fixtures_never_panic() {
    let fx = fixtures();
    let strat = (0..fx.len(), proptest::collection::vec(mutation(), 1..6));
    let n = run(strat, move |(i, muts)| exercise(&apply(fx[i].clone(), &muts)));
    eprintln!("mutated_fixtures_never_panic: {n} cases");
}

#[test]
fn every_truncation_of_every_fixture_fails_cleanly() {
    for b in fixtures() {
        for n in 0..b.len() {
            exercise(&b[..n]);
            assert!(decode::<LaserScan>(&b[..n]).is_err() || n + 3 >= b.len());
        }
    }
}
