//! The rosbag2 reader against the fixtures in `tests/fixtures/bags/` (see PROVENANCE.md there): topic
//! lists and counts against `corridor_truth.json`, sqlite3 vs MCAP byte equality, the Humble layout,
//! damaged inputs, and a mutation fuzz harness.
#![cfg(feature = "replay")]

mod common;

use common::copy_dir;
use std::collections::{BTreeMap, HashMap};
use std::fs;
use std::path::{Path, PathBuf};

use dfps_nav::replay::bag::{Bag, BagError, RawMessage, TopicSelection};
use proptest::prelude::*;

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/bags")
}

fn truth() -> serde_json::Value {
    serde_json::from_str(&fs::read_to_string(fixtures().join("corridor_truth.json")).unwrap()).unwrap()
}

fn all(bag: &Bag) -> Vec<RawMessage> {
    bag.messages(&TopicSelection::All).unwrap().collect::<Result<Vec<_>, _>>().unwrap()
}

type Key = (String, i64, Vec<u8>);

fn keys(msgs: &[RawMessage]) -> Vec<Key> {
    msgs.iter().map(|m| (m.topic.to_string(), m.log_time_ns, m.data.clone())).collect()
}

const CORRIDOR_TYPES: [(&str, &str); 7] = [
    ("/tf_static", "tf2_msgs/msg/TFMessage"),
    ("/tf", "tf2_msgs/msg/TFMessage"),
    ("/odom", "nav_msgs/msg/Odometry"),
    ("/scan", "sensor_msgs/msg/LaserScan"),
    ("/goal_pose", "geometry_msgs/msg/PoseStamped"),
    ("/plan", "nav_msgs/msg/Path"),
    ("/cmd_vel", "geometry_msgs/msg/Twist"),
];

/// Little-endian CDR: a `std_msgs/Header` right after the 4-byte encapsulation header.
fn header_of(data: &[u8]) -> (i32, u32, String) {
    assert_eq!(&data[..2], &[0, 1], "CDR_LE encapsulation expected");
    let sec = i32::from_le_bytes(data[4..8].try_into().unwrap());
    let nsec = u32::from_le_bytes(data[8..12].try_into().unwrap());
    let len = u32::from_le_bytes(data[12..16].try_into().unwrap()) as usize;
    let frame = String::from_utf8(data[16..16 + len - 1].to_vec()).unwrap();
    (sec, nsec, frame)
}

#[test]
fn corridor_topics_and_counts_match_truth_for_both_storages() {
    let truth = truth();
    for (name, storage) in [("corridor_sqlite3", "sqlite3"), ("corridor_mcap", "mcap")] {
        let bag = Bag::open(fixtures().join(name)).unwrap();
        assert_eq!(bag.storage_id(), storage);
        assert_eq!(bag.metadata_version(), Some(9));
        assert!(bag.warnings().is_empty(), "{name}: {:?}", bag.warnings());
        let counts = &truth["bags"][name]["counts"];
        assert_eq!(bag.topics().len(), 7, "{name}");
        for (topic, ty) in CORRIDOR_TYPES {
            let info = bag.topic(topic).unwrap_or_else(|| panic!("{name} lacks {topic}"));
            assert_eq!(info.type_name, ty);
            assert_eq!(info.serialization_format, "cdr");
            assert_eq!(info.message_count, counts[topic].as_u64().unwrap(), "{name} {topic}");
            let durability = truth["qos_offered"][topic]["durability"].as_str().unwrap();
            assert!(
                info.offered_qos.contains(&format!("durability: {durability}")),
                "{name} {topic}: {}",
                info.offered_qos
            );
        }
        assert_eq!(bag.message_count(), truth["bags"][name]["message_count"].as_u64().unwrap());
        assert_eq!(bag.start_time_ns(), Some(1_718_000_000_000_000_000));
        assert_eq!(bag.duration_ns(), 16_806_075_291);
        let scans: Vec<_> =
            bag.find_topic_by_type("sensor_msgs/msg/LaserScan").iter().map(|t| t.name.clone()).collect();
        assert_eq!(scans, ["/scan"]);
        assert_eq!(bag.find_topic_by_type("tf2_msgs/msg/TFMessage").len(), 2);

        let msgs = all(&bag);
        let mut seen: HashMap<&str, u64> = HashMap::new();
        for m in &msgs {
            *seen.entry(&m.topic).or_default() += 1;
            assert_eq!(bag.topics()[m.topic_index].name, *m.topic);
        }
        for (topic, _) in CORRIDOR_TYPES {
            assert_eq!(seen[topic], counts[topic].as_u64().unwrap(), "{name} stream {topic}");
        }
        assert!(msgs.windows(2).all(|w| w[0].log_time_ns <= w[1].log_time_ns), "{name} not in log-time order");
        assert_eq!(msgs.first().unwrap().log_time_ns, bag.start_time_ns().unwrap());
        assert_eq!(msgs.last().unwrap().log_time_ns, bag.end_time_ns().unwrap());
    }
}

#[test]
fn scan_payload_is_raw_cdr_with_the_recorded_header_and_latency() {
    let truth = truth();
    let bag = Bag::open(fixtures().join("corridor_mcap")).unwrap();
    let scans: Vec<_> = bag.messages(&TopicSelection::topics(["/scan"])).unwrap().collect::<Result<_, _>>().unwrap();
    assert_eq!(scans.len(), 169);
    let [lo, hi] = [0, 1].map(|i| truth["latency_ns_uniform"]["/scan"][i].as_i64().unwrap());
    for (k, m) in scans.iter().enumerate() {
        assert_eq!(&*m.topic, "/scan");
        let (sec, nsec, frame) = header_of(&m.data);
        assert_eq!(frame, "laser");
        let stamp = sec as i64 * 1_000_000_000 + nsec as i64;
        // header.stamp = start + k * 0.1 s exactly; the log time trails it by the simulated latency.
        assert_eq!(stamp, 1_718_000_000_000_000_000 + k as i64 * 100_000_000);
        assert!((lo..=hi).contains(&(m.log_time_ns - stamp)), "scan {k} latency {}", m.log_time_ns - stamp);
    }
}

#[test]
fn sqlite3_and_mcap_yield_byte_identical_streams() {
    let a = all(&Bag::open(fixtures().join("corridor_sqlite3")).unwrap());
    let b = all(&Bag::open(fixtures().join("corridor_mcap")).unwrap());
    assert_eq!(a.len(), 1198);
    assert_eq!(keys(&a), keys(&b));
    // A subset selection is the same stream filtered.
    let sel = TopicSelection::topics(["/odom", "/cmd_vel"]);
    let sub = Bag::open(fixtures().join("corridor_mcap")).unwrap().messages(&sel).unwrap();
    let sub: Vec<_> = sub.collect::<Result<_, _>>().unwrap();
    let want: Vec<_> = a.iter().filter(|m| &*m.topic == "/odom" || &*m.topic == "/cmd_vel").cloned().collect();
    assert_eq!(keys(&sub), keys(&want));
}

#[test]
fn bare_files_open_without_metadata() {
    let dir = fixtures();
    let from_dir = keys(&all(&Bag::open(dir.join("corridor_sqlite3")).unwrap()));
    for file in ["corridor_sqlite3/corridor_sqlite3.db3", "corridor_mcap/corridor_mcap.mcap"] {
        let bag = Bag::open(dir.join(file)).unwrap();
        assert_eq!(bag.metadata_version(), None);
        assert_eq!(bag.message_count(), 1198, "{file}");
        assert_eq!(bag.topic("/scan").unwrap().type_name, "sensor_msgs/msg/LaserScan");
        assert_eq!(bag.topic("/tf").unwrap().message_count, 506);
        assert_eq!(bag.start_time_ns(), Some(from_dir[0].1));
        assert_eq!(keys(&all(&bag)), from_dir, "{file}");
    }
}

#[test]
fn humble_v5_bag_without_message_definitions_opens() {
    let bag = Bag::open(fixtures().join("mumble_straight")).unwrap();
    assert_eq!(bag.metadata_version(), Some(5));
    assert_eq!(bag.storage_id(), "sqlite3");
    assert!(bag.warnings().is_empty(), "{:?}", bag.warnings());
    assert_eq!(bag.topic("/scan").unwrap().message_count, 147);
    assert_eq!(bag.topic("/imu_data").unwrap().message_count, 590);
    assert_eq!(bag.topic("/imu_data").unwrap().type_name, "sensor_msgs/msg/Imu");
    assert_eq!(bag.topic("/scan").unwrap().offered_qos, "");
    assert_eq!(bag.duration_ns(), 19_627_177_515);
    let msgs = all(&bag);
    assert_eq!(msgs.len(), 737);
    assert!(msgs.windows(2).all(|w| w[0].log_time_ns <= w[1].log_time_ns));
    let scan = msgs.iter().find(|m| &*m.topic == "/scan").unwrap();
    assert_eq!(header_of(&scan.data).2, "laser_frame");
}

#[test]
fn truncated_mcap_yields_a_prefix_and_a_warning_with_the_offset() {
    let original = fs::read(fixtures().join("corridor_mcap/corridor_mcap.mcap")).unwrap();
    let full = keys(&all(&Bag::open(fixtures().join("corridor_mcap")).unwrap()));
    let tmp = tempfile::tempdir().unwrap();
    let len = original.len();
    let mut recovered = BTreeMap::new();
    for cut in [len - 1, len - 200, len * 9 / 10, len / 2, len / 4, 40_000, 5000, 100, 9] {
        let path = tmp.path().join(format!("cut_{cut}.mcap"));
        fs::write(&path, &original[..cut]).unwrap();
        let bag = Bag::open(&path).unwrap_or_else(|e| panic!("cut at {cut}: {e}"));
        let w = bag.warnings().iter().find(|w| w.byte_offset.is_some()).expect("a warning with an offset");
        assert_eq!(w.path, path);
        assert!(w.byte_offset.unwrap() <= cut as u64, "{w}");
        assert!(w.to_string().contains(&format!("{cut}")), "{w}");
        let got = keys(&all(&bag));
        assert_eq!(got[..], full[..got.len()], "cut at {cut}: not a prefix");
        assert_eq!(bag.message_count(), got.len() as u64);
        recovered.insert(cut, got.len());
    }
    // The fixture's chunks are uncompressed, so each payload lies verbatim in the file: a message is
    // complete before a cut exactly when its payload ends before it. Every such message must come back,
    // including those in the chunk the cut went through.
    let mut payload_ends = Vec::new();
    let mut from = 0;
    for (_, _, data) in &full {
        let at = from + original[from..].windows(data.len()).position(|w| w == &data[..]).unwrap();
        payload_ends.push(at + data.len());
        from = at + data.len();
    }
    for (&cut, &n) in &recovered {
        let complete = payload_ends.iter().filter(|&&end| end <= cut).count();
        assert_eq!(n, complete, "cut at {cut}");
    }
    assert_eq!(recovered[&(len - 200)], full.len());
    assert!(recovered[&40_000] > 0, "{recovered:?}");

    // Inside a bag directory the stale metadata.yaml is noticed too.
    let dir = tmp.path().join("bag");
    copy_dir(&fixtures().join("corridor_mcap"), &dir);
    fs::write(dir.join("corridor_mcap.mcap"), &original[..len / 2]).unwrap();
    let bag = Bag::open(&dir).unwrap();
    assert!(bag.warnings().iter().any(|w| w.message.contains("metadata.yaml lists")), "{:?}", bag.warnings());
    assert_eq!(all(&bag).len(), recovered[&(len / 2)]);
}

#[test]
fn truncated_compressed_chunk_is_decoded_up_to_the_cut() {
    let bag = Bag::open(fixtures().join("corridor_sqlite3")).unwrap();
    let msgs = all(&bag);
    let tmp = tempfile::tempdir().unwrap();
    for (name, compression) in [("zstd", mcap::Compression::Zstd), ("lz4", mcap::Compression::Lz4)] {
        let path = tmp.path().join(format!("{name}.mcap"));
        // One chunk per 4 MiB: the whole recording sits in a single compressed chunk.
        write_mcap_chunked(&path, &bag, &msgs, Some(compression), true, 4 << 20);
        let bytes = fs::read(&path).unwrap();
        let cut = bytes.len() * 6 / 10;
        fs::write(&path, &bytes[..cut]).unwrap();
        let back = Bag::open(&path).unwrap();
        let got = keys(&all(&back));
        assert!(got.len() > msgs.len() / 4, "{name}: only {} messages from the cut chunk", got.len());
        assert!(got.len() < msgs.len());
        assert_eq!(got[..], keys(&msgs)[..got.len()], "{name}");
        assert!(back.warnings()[0].message.contains("partly written chunk"), "{:?}", back.warnings());
    }
}

fn assert_err_names(err: BagError, what: &Path) {
    let text = err.to_string();
    assert!(text.contains(&what.display().to_string()), "error `{text}` does not name {}", what.display());
}

#[test]
fn corrupt_db3_is_an_error_naming_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("bag");
    copy_dir(&fixtures().join("corridor_sqlite3"), &dir);
    let db = dir.join("corridor_sqlite3.db3");
    let mut bytes = fs::read(&db).unwrap();
    // Keep SQLite's file header but scribble over the schema and topic pages.
    for (i, b) in bytes[100..16384].iter_mut().enumerate() {
        *b = (i * 7 + 3) as u8;
    }
    fs::write(&db, &bytes).unwrap();
    assert_err_names(Bag::open(&dir).unwrap_err(), &db);
    assert_err_names(Bag::open(&db).unwrap_err(), &db);
    // A file that is not SQLite at all.
    fs::write(&db, b"definitely not a database").unwrap();
    assert!(matches!(Bag::open(&db), Err(BagError::UnknownFormat { .. })));
    assert_err_names(Bag::open(&dir).unwrap_err(), &db);
}

#[test]
fn bad_metadata_gives_clear_errors() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("bag");
    copy_dir(&fixtures().join("corridor_sqlite3"), &dir);
    let meta = dir.join("metadata.yaml");
    let good = fs::read_to_string(&meta).unwrap();

    fs::write(&meta, "rosbag2_bagfile_information: [unclosed\n  : : :").unwrap();
    let err = Bag::open(&dir).unwrap_err();
    assert!(matches!(err, BagError::Metadata { .. }), "{err}");
    assert_err_names(err, &meta);

    fs::write(&meta, "just: a mapping\n").unwrap();
    assert!(matches!(Bag::open(&dir), Err(BagError::Metadata { .. })));

    fs::write(&meta, good.replace("storage_identifier: sqlite3", "storage_identifier: rosbag_v2")).unwrap();
    let err = Bag::open(&dir).unwrap_err();
    assert!(matches!(&err, BagError::UnsupportedStorage { storage_id, .. } if storage_id == "rosbag_v2"), "{err}");

    fs::write(&meta, good.replace("compression_format: ''", "compression_format: zstd")).unwrap();
    assert!(matches!(Bag::open(&dir), Err(BagError::UnsupportedCompression { .. })));

    fs::write(&meta, good.replace("- corridor_sqlite3.db3", "- corridor_sqlite3.db3\n  - corridor_sqlite3_1.db3"))
        .unwrap();
    let err = Bag::open(&dir).unwrap_err();
    assert!(matches!(err, BagError::MissingFile { .. }), "{err}");
    assert_err_names(err, &dir.join("corridor_sqlite3_1.db3"));

    fs::remove_file(&meta).unwrap();
    assert!(matches!(Bag::open(&dir), Err(BagError::NoMetadata { .. })));
    assert!(matches!(Bag::open(tmp.path().join("nope")), Err(BagError::Open { .. })));

    let bag = Bag::open(fixtures().join("corridor_sqlite3")).unwrap();
    let err = bag.messages(&TopicSelection::topics(["/scan", "/lidar"])).unwrap_err();
    assert!(err.to_string().contains("/lidar") && err.to_string().contains("/scan"), "{err}");
}

/// Writes `msgs` as a rosbag2 sqlite3 file with the Humble schema.
fn write_db3(path: &Path, bag: &Bag, msgs: &[RawMessage]) {
    let mut conn = rusqlite::Connection::open(path).unwrap();
    conn.execute_batch(
        "CREATE TABLE schema(schema_version INTEGER PRIMARY KEY,ros_distro TEXT NOT NULL);
         CREATE TABLE metadata(id INTEGER PRIMARY KEY,metadata_version INTEGER NOT NULL,metadata TEXT NOT NULL);
         CREATE TABLE topics(id INTEGER PRIMARY KEY,name TEXT NOT NULL,type TEXT NOT NULL,serialization_format TEXT NOT NULL,offered_qos_profiles TEXT NOT NULL);
         CREATE TABLE messages(id INTEGER PRIMARY KEY,topic_id INTEGER NOT NULL,timestamp INTEGER NOT NULL, data BLOB NOT NULL);
         CREATE INDEX timestamp_idx ON messages (timestamp ASC);",
    )
    .unwrap();
    // One transaction: row-by-row autocommit would fsync per message.
    let conn = conn.transaction().unwrap();
    for (i, t) in bag.topics().iter().enumerate() {
        conn.execute(
            "INSERT INTO topics VALUES (?1, ?2, ?3, ?4, ?5)",
            rusqlite::params![i as i64 + 1, t.name, t.type_name, t.serialization_format, t.offered_qos],
        )
        .unwrap();
    }
    for m in msgs {
        conn.execute(
            "INSERT INTO messages (topic_id, timestamp, data) VALUES (?1, ?2, ?3)",
            rusqlite::params![m.topic_index as i64 + 1, m.log_time_ns, m.data],
        )
        .unwrap();
    }
    conn.commit().unwrap();
}

/// Writes `msgs` as an MCAP file the way rosbag2 does (one ros2msg schema and one cdr channel per
/// topic), with the given chunking.
fn write_mcap(path: &Path, bag: &Bag, msgs: &[RawMessage], compression: Option<mcap::Compression>, chunks: bool) {
    write_mcap_chunked(path, bag, msgs, compression, chunks, 16 * 1024);
}

fn write_mcap_chunked(
    path: &Path,
    bag: &Bag,
    msgs: &[RawMessage],
    compression: Option<mcap::Compression>,
    chunks: bool,
    chunk_size: u64,
) {
    let file = std::io::BufWriter::new(fs::File::create(path).unwrap());
    let mut w = mcap::WriteOptions::new()
        .compression(compression)
        .use_chunks(chunks)
        .chunk_size(Some(chunk_size))
        .profile("ros2")
        .create(file)
        .unwrap();
    let mut channels = Vec::new();
    for t in bag.topics() {
        let schema = w.add_schema(&t.type_name, "ros2msg", b"").unwrap();
        let meta = BTreeMap::from([("offered_qos_profiles".to_string(), t.offered_qos.clone())]);
        channels.push(w.add_channel(schema, &t.name, "cdr", &meta).unwrap());
    }
    for (seq, m) in msgs.iter().enumerate() {
        let header = mcap::records::MessageHeader {
            channel_id: channels[m.topic_index],
            sequence: seq as u32,
            log_time: m.log_time_ns as u64,
            publish_time: m.log_time_ns as u64,
        };
        w.write_to_known_channel(&header, &m.data).unwrap();
    }
    w.finish().unwrap();
}

#[test]
fn zstd_lz4_and_unchunked_mcap_read_the_same_as_sqlite() {
    let bag = Bag::open(fixtures().join("corridor_sqlite3")).unwrap();
    let msgs = all(&bag);
    let tmp = tempfile::tempdir().unwrap();
    for (name, compression, chunks) in [
        ("zstd", Some(mcap::Compression::Zstd), true),
        ("lz4", Some(mcap::Compression::Lz4), true),
        ("unchunked", None, false),
    ] {
        let path = tmp.path().join(format!("{name}.mcap"));
        write_mcap(&path, &bag, &msgs, compression, chunks);
        let back = Bag::open(&path).unwrap();
        assert!(back.warnings().is_empty(), "{name}: {:?}", back.warnings());
        assert_eq!(back.topic("/scan").unwrap().message_count, 169, "{name}");
        assert_eq!(keys(&all(&back)), keys(&msgs), "{name}");
    }
}

#[test]
fn split_bags_merge_in_log_time_order() {
    let src = Bag::open(fixtures().join("corridor_sqlite3")).unwrap();
    let msgs = all(&src);
    let tmp = tempfile::tempdir().unwrap();
    let meta = fs::read_to_string(fixtures().join("corridor_sqlite3/metadata.yaml")).unwrap();
    for storage in ["sqlite3", "mcap"] {
        let dir = tmp.path().join(storage);
        fs::create_dir(&dir).unwrap();
        let ext = if storage == "mcap" { "mcap" } else { "db3" };
        // Interleave the messages over three splits so the merge, not the file order, sorts them.
        let names: Vec<String> = (0..3).map(|i| format!("split_{i}.{ext}")).collect();
        for (i, name) in names.iter().enumerate() {
            let part: Vec<_> = msgs.iter().enumerate().filter(|(k, _)| k % 3 == i).map(|(_, m)| m.clone()).collect();
            if storage == "mcap" {
                write_mcap(&dir.join(name), &src, &part, Some(mcap::Compression::Zstd), true);
            } else {
                write_db3(&dir.join(name), &src, &part);
            }
        }
        let list: String = names.iter().map(|n| format!("\n  - {n}")).collect();
        let m = meta
            .replace("storage_identifier: sqlite3", &format!("storage_identifier: {storage}"))
            .replace("relative_file_paths:\n  - corridor_sqlite3.db3", &format!("relative_file_paths:{list}"));
        fs::write(dir.join("metadata.yaml"), m).unwrap();
        let bag = Bag::open(&dir).unwrap();
        assert_eq!(bag.files().len(), 3);
        assert_eq!(bag.message_count(), 1198);
        assert!(bag.warnings().is_empty(), "{storage}: {:?}", bag.warnings());
        let got = all(&bag);
        assert!(got.windows(2).all(|w| w[0].log_time_ns <= w[1].log_time_ns), "{storage}");
        // Same multiset of messages; with distinct stamps that means the same sequence.
        let mut a = keys(&got);
        let mut b = keys(&msgs);
        a.sort();
        b.sort();
        assert_eq!(a, b, "{storage}");
    }
}

#[test]
fn reading_never_touches_the_input() {
    let tmp = tempfile::tempdir().unwrap();
    for name in ["corridor_sqlite3", "mumble_straight", "corridor_mcap"] {
        let dir = tmp.path().join(name);
        copy_dir(&fixtures().join(name), &dir);
        let snapshot = || -> BTreeMap<PathBuf, (Vec<u8>, std::time::SystemTime)> {
            fs::read_dir(&dir)
                .unwrap()
                .map(|e| {
                    let p = e.unwrap().path();
                    let mtime = fs::metadata(&p).unwrap().modified().unwrap();
                    (p.clone(), (fs::read(&p).unwrap(), mtime))
                })
                .collect()
        };
        let before = snapshot();
        let bag = Bag::open(&dir).unwrap();
        let n = all(&bag).len();
        assert!(n > 0);
        drop(bag);
        assert!(before == snapshot(), "{name}: files changed or appeared (journal/wal/shm?)");
    }
}

#[test]
fn bag_and_stream_can_move_to_a_worker_thread() {
    fn send<T: Send>(_: &T) {}
    let bag = Bag::open(fixtures().join("corridor_mcap")).unwrap();
    let msgs = bag.messages(&TopicSelection::All).unwrap();
    send(&bag);
    send(&msgs);
    let n = std::thread::spawn(move || msgs.count()).join().unwrap();
    assert_eq!(n, 1198);
}

// ---- fuzzing ------------------------------------------------------------------------------------

/// Small seed files, so random mutations land in headers and indexes rather than payload bytes.
fn seeds() -> &'static [(String, Vec<u8>)] {
    static SEEDS: std::sync::OnceLock<Vec<(String, Vec<u8>)>> = std::sync::OnceLock::new();
    SEEDS.get_or_init(|| {
        let bag = Bag::open(fixtures().join("corridor_sqlite3")).unwrap();
        let msgs: Vec<_> = all(&bag).into_iter().take(40).collect();
        let tmp = tempfile::tempdir().unwrap();
        let mut out = Vec::new();
        for (name, compression, chunks) in [
            ("zstd.mcap", Some(mcap::Compression::Zstd), true),
            ("lz4.mcap", Some(mcap::Compression::Lz4), true),
            ("plain.mcap", None, true),
            ("unchunked.mcap", None, false),
        ] {
            let p = tmp.path().join(name);
            write_mcap(&p, &bag, &msgs, compression, chunks);
            out.push((name.to_string(), fs::read(&p).unwrap()));
        }
        let p = tmp.path().join("small.db3");
        write_db3(&p, &bag, &msgs);
        out.push(("small.db3".to_string(), fs::read(&p).unwrap()));
        out.push((
            "mumble.db3".to_string(),
            fs::read(fixtures().join("mumble_straight/mumble_imu_lidar_bag_0.db3")).unwrap(),
        ));
        out
    })
}

fn fuzz_cases() -> u32 {
    std::env::var("BAG_FUZZ_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(48)
}

#[derive(Debug, Clone)]
enum Mutation {
    Set(usize, u8),
    Xor(usize, u8),
    Truncate(usize),
    Splice(usize, usize, usize),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        4 => (any::<usize>(), any::<u8>()).prop_map(|(i, b)| Mutation::Set(i, b)),
        4 => (any::<usize>(), 1u8..).prop_map(|(i, b)| Mutation::Xor(i, b)),
        1 => any::<usize>().prop_map(Mutation::Truncate),
        1 => (any::<usize>(), any::<usize>(), 1usize..64).prop_map(|(a, b, n)| Mutation::Splice(a, b, n)),
    ]
}

fn apply(mut bytes: Vec<u8>, muts: &[Mutation]) -> Vec<u8> {
    for m in muts {
        let len = bytes.len().max(1);
        match *m {
            Mutation::Set(i, b) if !bytes.is_empty() => bytes[i % len] = b,
            Mutation::Xor(i, b) if !bytes.is_empty() => bytes[i % len] ^= b,
            Mutation::Truncate(i) => bytes.truncate(i % len),
            Mutation::Splice(a, b, n) if !bytes.is_empty() => {
                let (a, b) = (a % len, b % len);
                let n = n.min(bytes.len() - a.max(b));
                bytes.copy_within(a..a + n, b);
            }
            _ => {}
        }
    }
    bytes
}

/// Open and drain; any result is fine, a panic is not.
fn exercise(path: &Path) {
    if let Ok(bag) = Bag::open(path) {
        let _ = (bag.topics(), bag.warnings(), bag.duration_ns(), bag.message_count());
        if let Ok(msgs) = bag.messages(&TopicSelection::All) {
            for m in msgs.take(100_000) {
                if m.is_err() {
                    break;
                }
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: fuzz_cases(), failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn fuzz_mutated_files_never_panic(seed in 0usize..6, muts in prop::collection::vec(mutation(), 1..12)) {
        let (name, bytes) = &seeds()[seed];
        let tmp = tempfile::tempdir().unwrap();
        let path = tmp.path().join(name);
        fs::write(&path, apply(bytes.clone(), &muts)).unwrap();
        exercise(&path);
    }
}
