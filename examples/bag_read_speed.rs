//! How fast `replay::bag` reads: messages/s and MB/s of payload for each bag given (default: the test
//! fixtures). Each bag is opened and drained repeatedly for at least one second; the reported figure is
//! the mean over those passes, open included.
//!
//! ```text
//! cargo run --release --example bag_read_speed [BAG ...]
//! ```

use std::path::PathBuf;
use std::time::{Duration, Instant};

use dfps_nav::replay::bag::{Bag, BagError, TopicSelection};

fn main() -> Result<(), BagError> {
    let mut bags: Vec<PathBuf> = std::env::args_os().skip(1).map(PathBuf::from).collect();
    if bags.is_empty() {
        let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/bags");
        bags = [
            "corridor_sqlite3",
            "corridor_mcap",
            "mumble_straight",
            "corridor_sqlite3_zstd_file",
            "corridor_sqlite3_zstd_message",
            "corridor_mcap_zstd_file",
        ]
        .iter()
        .map(|b| root.join(b))
        .collect();
    }
    println!("{:<30} {:>7} {:>9} {:>6} {:>12} {:>10}", "bag", "storage", "messages", "MB", "messages/s", "MB/s");
    for path in bags {
        let (mut passes, mut messages, mut bytes) = (0u64, 0u64, 0u64);
        let mut storage = "";
        let start = Instant::now();
        while passes < 3 || start.elapsed() < Duration::from_secs(1) {
            let bag = Bag::open(&path)?;
            storage = bag.storage_id();
            for m in bag.messages(&TopicSelection::All)? {
                let m = m?;
                messages += 1;
                bytes += m.data.len() as u64;
            }
            passes += 1;
        }
        let secs = start.elapsed().as_secs_f64();
        let name = path.file_name().map_or_else(|| path.display().to_string(), |n| n.to_string_lossy().into());
        println!(
            "{:<30} {:>7} {:>9} {:>6.2} {:>12.0} {:>10.1}",
            name,
            storage,
            messages / passes,
            bytes as f64 / passes as f64 / 1e6,
            messages as f64 / secs,
            bytes as f64 / secs / 1e6
        );
    }
    Ok(())
}
