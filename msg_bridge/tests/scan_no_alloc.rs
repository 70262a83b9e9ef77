//! The scan bridge is on the control loop's hot path: it must not allocate. A counting global allocator
//! (this test binary only) checks that `downsample_scan` makes zero allocations per call.

use msg_bridge::msgs::{decode, LaserScan};
use msg_bridge::scan::{downsample_scan, LaserMount, ScanConfig};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
}

#[global_allocator]
static A: Counting = Counting;

#[test]
fn downsample_does_not_allocate() {
    let bytes = std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/corridor_scan_t0.cdr")).unwrap();
    let scan: LaserScan = decode(&bytes).unwrap();
    let mount = LaserMount::planar(0.05, 0.0, std::f64::consts::PI);
    let cfg = ScanConfig { n_beams: 180, lidar_range: 1.0, footprint_inflation: 0.15 };
    let mut out = [0.0f32; 180];
    let before = ALLOCS.load(Ordering::SeqCst);
    for _ in 0..100 {
        downsample_scan(&scan, &mount, &cfg, &mut out).unwrap();
    }
    assert_eq!(ALLOCS.load(Ordering::SeqCst) - before, 0);
}
