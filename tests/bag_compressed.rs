//! rosbag2's zstd compression (`ros2 bag record --compression-mode file|message --compression-format zstd`)
//! read through the same `Bag` API and replay as an uncompressed bag. The compressed fixtures are
//! `corridor_sqlite3` rewritten by the independent `rosbags` library (tests/fixtures/bags/make_compressed.py,
//! PROVENANCE.md), so they check this reader against another writer's layout.
#![cfg(feature = "replay")]

mod common;

use common::{copy_dir, dir_contents as snapshot};
use std::fs;
use std::path::{Path, PathBuf};

use dfps_nav::replay::bag::{Bag, BagError, RawMessage, TopicSelection};

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/bags")
}

fn all(bag: &Bag) -> Vec<RawMessage> {
    bag.messages(&TopicSelection::All).unwrap().collect::<Result<Vec<_>, _>>().unwrap()
}

fn keys(msgs: &[RawMessage]) -> Vec<(String, i64, Vec<u8>)> {
    msgs.iter().map(|m| (m.topic.to_string(), m.log_time_ns, m.data.clone())).collect()
}

const COMPRESSED: [(&str, &str, &str); 3] = [
    ("corridor_sqlite3_zstd_file", "sqlite3", "zstd, file mode"),
    ("corridor_sqlite3_zstd_message", "sqlite3", "zstd, message mode"),
    ("corridor_mcap_zstd_file", "mcap", "zstd, file mode"),
];

#[test]
fn every_compressed_copy_yields_the_uncompressed_bags_messages_byte_for_byte() {
    let plain = Bag::open(fixtures().join("corridor_sqlite3")).unwrap();
    assert_eq!(plain.compression(), None);
    let want = keys(&all(&plain));
    assert_eq!(want.len(), 1198);
    for (name, storage, compression) in COMPRESSED {
        let dir = fixtures().join(name);
        let before = snapshot(&dir);
        let bag = Bag::open(&dir).unwrap();
        assert_eq!(bag.storage_id(), storage, "{name}");
        assert_eq!(bag.compression(), Some(compression), "{name}");
        assert!(bag.warnings().is_empty(), "{name}: {:?}", bag.warnings());
        assert_eq!(bag.files().len(), 1);
        assert_eq!(bag.files()[0].parent().unwrap(), dir, "{name}: files() names the bag's own file");
        for (a, b) in bag.topics().iter().zip(plain.topics()) {
            assert_eq!((&a.name, &a.type_name, a.message_count), (&b.name, &b.type_name, b.message_count), "{name}");
        }
        assert_eq!(bag.message_count(), 1198, "{name}");
        assert_eq!((bag.start_time_ns(), bag.end_time_ns()), (plain.start_time_ns(), plain.end_time_ns()), "{name}");
        assert!(keys(&all(&bag)) == want, "{name}: messages differ from the uncompressed bag");
        // One topic alone, as the replay's plan pass reads it.
        let scans: Vec<_> =
            bag.messages(&TopicSelection::topics(["/scan"])).unwrap().collect::<Result<Vec<_>, _>>().unwrap();
        assert_eq!(scans.len(), 169, "{name}");
        drop(bag);
        assert!(snapshot(&dir) == before, "{name}: reading the bag changed its directory");
    }
}

#[test]
fn rosbag2s_upper_case_modes_read_the_same() {
    // rosbag2 itself writes `FILE` / `MESSAGE`; rosbags writes lower case.
    let tmp = tempfile::tempdir().unwrap();
    for (name, mode) in [("corridor_sqlite3_zstd_file", "file"), ("corridor_sqlite3_zstd_message", "message")] {
        let dir = tmp.path().join(name);
        copy_dir(&fixtures().join(name), &dir);
        let meta = dir.join("metadata.yaml");
        let text = fs::read_to_string(&meta).unwrap();
        let old = format!("compression_mode: {mode}");
        assert!(text.contains(&old));
        fs::write(&meta, text.replace(&old, &format!("compression_mode: {}", mode.to_uppercase()))).unwrap();
        let bag = Bag::open(&dir).unwrap();
        assert_eq!(all(&bag).len(), 1198, "{name}");
    }
}

#[test]
fn a_bare_zstd_storage_file_opens_like_its_bag() {
    let want = keys(&all(&Bag::open(fixtures().join("corridor_sqlite3")).unwrap()));
    for (name, ext, storage) in
        [("corridor_sqlite3_zstd_file", "db3", "sqlite3"), ("corridor_mcap_zstd_file", "mcap", "mcap")]
    {
        let file = fixtures().join(name).join(format!("{name}.{ext}.zstd"));
        let bag = Bag::open(&file).unwrap();
        assert_eq!(bag.storage_id(), storage);
        assert_eq!(bag.compression(), Some("zstd, file mode"));
        assert_eq!(bag.files(), std::slice::from_ref(&file));
        assert!(keys(&all(&bag)) == want, "{name}");
    }
}

#[test]
fn damaged_compressed_files_are_errors_or_warnings_naming_the_users_file() {
    let tmp = tempfile::tempdir().unwrap();

    // An MCAP copy cut short reads up to the cut, as an unfinished recording does, and says so.
    let dir = tmp.path().join("mcap_cut");
    copy_dir(&fixtures().join("corridor_mcap_zstd_file"), &dir);
    let file = dir.join("corridor_mcap_zstd_file.mcap.zstd");
    let bytes = fs::read(&file).unwrap();
    fs::write(&file, &bytes[..bytes.len() / 2]).unwrap();
    let bag = Bag::open(&dir).unwrap();
    for w in bag.warnings() {
        assert!(w.path == file || w.path == dir.join("metadata.yaml"), "a warning names the temporary copy: {w}");
    }
    assert!(bag.warnings().iter().any(|w| w.path == file && w.message.contains("cut short")), "{:?}", bag.warnings());
    let got = keys(&all(&bag));
    let want = keys(&all(&Bag::open(fixtures().join("corridor_mcap")).unwrap()));
    assert!(!got.is_empty() && got.len() < want.len(), "{} of {}", got.len(), want.len());
    assert!(want.starts_with(&got), "what is read of a cut file is the recording's beginning");

    // An SQLite copy cut short cannot be read past its header; the error names the file.
    let dir = tmp.path().join("sqlite_cut");
    copy_dir(&fixtures().join("corridor_sqlite3_zstd_file"), &dir);
    let file = dir.join("corridor_sqlite3_zstd_file.db3.zstd");
    let bytes = fs::read(&file).unwrap();
    fs::write(&file, &bytes[..bytes.len() / 3]).unwrap();
    match Bag::open(&dir).and_then(|b| b.messages(&TopicSelection::All)?.collect::<Result<Vec<_>, _>>()) {
        Ok(msgs) => panic!("a third of a database read as {} messages", msgs.len()),
        Err(e) => {
            let text = e.to_string();
            assert!(text.contains(&file.display().to_string()), "{text}");
            assert!(!text.contains("dfps-nav-bag-"), "the error names the temporary copy: {text}");
        }
    }

    // Not zstd at all.
    fs::write(&file, b"this is not a zstd stream").unwrap();
    let e = Bag::open(&dir).unwrap_err();
    assert!(matches!(e, BagError::Decompress { .. }), "{e}");
    assert!(e.to_string().contains(&file.display().to_string()), "{e}");
}

/// rosbag2 compresses a file-mode split when it closes it, so a recording that was cut off leaves its last
/// split plain, and a user may decompress one by hand (`zstd -d --rm`). Both read, with a warning.
#[test]
fn a_file_mode_split_that_is_not_compressed_reads_as_it_is_with_a_warning() {
    let want = keys(&all(&Bag::open(fixtures().join("corridor_sqlite3")).unwrap()));
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("bag");
    copy_dir(&fixtures().join("corridor_sqlite3_zstd_file"), &dir);
    let listed = dir.join("corridor_sqlite3_zstd_file.db3.zstd");
    let plain = zstd::stream::decode_all(&fs::read(&listed).unwrap()[..]).unwrap();

    // The listed name, plain contents.
    fs::write(&listed, &plain).unwrap();
    let bag = Bag::open(&dir).unwrap();
    assert_eq!(bag.files(), std::slice::from_ref(&listed));
    let [w] = bag.warnings() else { panic!("one warning expected: {:?}", bag.warnings()) };
    assert_eq!(w.path, listed);
    assert!(w.message.contains("plain sqlite3 file, not zstd"), "{w}");
    assert!(keys(&all(&bag)) == want);

    // Decompressed by hand: the listed `.zstd` is gone, the plain file has its name less the suffix.
    let by_hand = dir.join("corridor_sqlite3_zstd_file.db3");
    fs::rename(&listed, &by_hand).unwrap();
    let bag = Bag::open(&dir).unwrap();
    assert_eq!(bag.files(), std::slice::from_ref(&by_hand));
    let texts: Vec<String> = bag.warnings().iter().map(|w| w.to_string()).collect();
    assert!(texts.iter().any(|t| t.contains("metadata.yaml") && t.contains("which is missing")), "{texts:?}");
    assert!(keys(&all(&bag)) == want);

    // Neither name there: still the missing-file error, naming what metadata.yaml lists.
    fs::remove_file(&by_hand).unwrap();
    let e = Bag::open(&dir).unwrap_err();
    assert!(matches!(&e, BagError::MissingFile { path, .. } if *path == listed), "{e}");
}

#[test]
fn a_damaged_message_frame_is_an_error_naming_topic_time_and_file() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("bag");
    copy_dir(&fixtures().join("corridor_sqlite3_zstd_message"), &dir);
    let db = dir.join("corridor_sqlite3_zstd_message.db3");
    let conn = rusqlite::Connection::open(&db).unwrap();
    let (id, ts): (i64, i64) = conn
        .query_row(
            "SELECT m.id, m.timestamp FROM messages m JOIN topics t ON t.id = m.topic_id \
             WHERE t.name = '/odom' ORDER BY m.timestamp LIMIT 1 OFFSET 100",
            [],
            |r| Ok((r.get(0)?, r.get(1)?)),
        )
        .unwrap();
    conn.execute(
        "UPDATE messages SET data = ?1 WHERE id = ?2",
        rusqlite::params![&b"\x28\xb5\x2f\xfd garbage"[..], id],
    )
    .unwrap();
    drop(conn);
    let bag = Bag::open(&dir).unwrap();
    let mut n = 0;
    let mut err = None;
    for m in bag.messages(&TopicSelection::All).unwrap() {
        match m {
            Ok(_) => n += 1,
            Err(e) => err = Some(e),
        }
    }
    let e = err.expect("the damaged frame is reported");
    assert!(
        matches!(&e, BagError::MessageDecompress { topic, log_time_ns, .. } if topic == "/odom" && *log_time_ns == ts),
        "{e}"
    );
    assert!(e.to_string().contains(&db.display().to_string()), "{e}");
    assert!(n > 100, "every message before it was read ({n})");
}

#[test]
fn compressions_the_reader_does_not_decode_say_what_to_do() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("bag");
    copy_dir(&fixtures().join("corridor_sqlite3_zstd_file"), &dir);
    let meta = dir.join("metadata.yaml");
    let text = fs::read_to_string(&meta).unwrap();
    fs::write(&meta, text.replace("compression_format: zstd", "compression_format: lz4")).unwrap();
    let e = Bag::open(&dir).unwrap_err();
    assert!(matches!(&e, BagError::UnsupportedCompression { format, .. } if format == "lz4"), "{e}");
    assert!(e.to_string().contains("ros2 bag convert"), "{e}");
}

/// The CLI on a compressed bag gives the same replay as on the uncompressed one, and its decompressed copies
/// (in `$TMPDIR`) are gone when it exits.
#[test]
fn replay_of_a_compressed_bag_matches_the_uncompressed_one_and_leaves_no_files_behind() {
    let tmp = tempfile::tempdir().unwrap();
    let scratch = tmp.path().join("tmpdir");
    fs::create_dir(&scratch).unwrap();
    let run = |bag: &str, out: &str| {
        let out_dir = tmp.path().join(out);
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_dfps-nav"))
            .args(["replay", &format!("tests/fixtures/bags/{bag}"), "--out"])
            .arg(&out_dir)
            .arg("--mcap")
            .env("TMPDIR", &scratch)
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .output()
            .unwrap();
        assert!(o.status.success(), "{bag}: {}", String::from_utf8_lossy(&o.stderr));
        snapshot(&out_dir)
    };
    let plain = run("corridor_sqlite3", "plain");
    let names: Vec<_> = plain.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, ["commands.csv", "replayed.mcap", "report.json"]);
    let replayed = |out: &str| keys(&all(&Bag::open(tmp.path().join(out).join("replayed.mcap")).unwrap()));
    let plain_mcap = replayed("plain");
    for (name, _, _) in COMPRESSED {
        let got = run(name, name);
        assert_eq!(got.len(), plain.len(), "{name}");
        for ((n, a), (_, b)) in got.iter().zip(&plain) {
            // The replayed MCAP copies each topic's offered-QoS text, which rosbags rewrote in its own YAML
            // style, so its bytes differ; its messages must not.
            if n == "replayed.mcap" {
                assert!(replayed(name) == plain_mcap, "{name}: the replayed MCAP's messages differ");
            } else {
                assert!(a == b, "{name}: {n} differs from the uncompressed bag's replay");
            }
        }
    }
    let left: Vec<_> = fs::read_dir(&scratch).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert!(left.is_empty(), "decompressed files left in TMPDIR: {left:?}");
}

/// `file` mode needs somewhere to decompress to: without it, the error says which setting to change.
#[test]
fn a_file_mode_bag_with_no_usable_tmpdir_says_to_set_tmpdir() {
    let tmp = tempfile::tempdir().unwrap();
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_dfps-nav"))
        .args(["replay", "tests/fixtures/bags/corridor_sqlite3_zstd_file"])
        .env("TMPDIR", tmp.path().join("does_not_exist"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(stderr.contains("set TMPDIR"), "{stderr}");
    // It names the bag that needed the space and the directory it could not use, not a read of either.
    assert!(stderr.contains("corridor_sqlite3_zstd_file") && stderr.contains("does_not_exist"), "{stderr}");
    assert!(!stderr.contains("I/O error reading"), "{stderr}");
    // A message-mode bag decompresses in memory and needs no TMPDIR.
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_dfps-nav"))
        .args(["replay", "tests/fixtures/bags/corridor_sqlite3_zstd_message"])
        .env("TMPDIR", tmp.path().join("does_not_exist"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// A `TMPDIR` that fills up while a `file`-mode split is decompressed: the error names the bag's file, says what
/// to do, and the partial copy is removed. Runs the CLI on a 200 KB tmpfs in a private mount namespace
/// (`unshare -rm`); the decompressed split is 1.2 MB.
#[test]
fn a_tmpdir_that_fills_up_is_an_error_that_says_so_and_leaves_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let mnt = tmp.path().join("small");
    fs::create_dir(&mnt).unwrap();
    let usable = std::process::Command::new("unshare")
        .args(["-rm", "sh", "-c", "mount -t tmpfs -o size=200k tmpfs \"$0\""])
        .arg(&mnt)
        .status()
        .is_ok_and(|s| s.success());
    if !usable {
        eprintln!("SKIPPED: `unshare -rm` cannot mount a tmpfs here");
        return;
    }
    let script = "mount -t tmpfs -o size=200k tmpfs \"$0\" && TMPDIR=\"$0\" \"$1\" replay \
                  tests/fixtures/bags/corridor_sqlite3_zstd_file; rc=$?; ls -A \"$0\"; exit $rc";
    let o = std::process::Command::new("unshare")
        .args(["-rm", "sh", "-c", script])
        .arg(&mnt)
        .arg(env!("CARGO_BIN_EXE_dfps-nav"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    let (stdout, stderr) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(!o.status.success());
    assert!(stderr.contains("corridor_sqlite3_zstd_file.db3.zstd") && stderr.contains("set TMPDIR"), "{stderr}");
    assert!(stderr.contains("No space left"), "{stderr}");
    assert!(stdout.trim().is_empty(), "left in TMPDIR: {stdout}");
}
