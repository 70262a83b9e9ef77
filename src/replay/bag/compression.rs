//! rosbag2's own compression (`ros2 bag record --compression-mode file|message --compression-format zstd`).
//!
//! rosbag2 ships one compressor, zstd, in two modes, named in `metadata.yaml`:
//! - `file`: each storage file is zstd-compressed whole once it is closed (`bag_0.db3.zstd`,
//!   `bag_0.mcap.zstd`). SQLite can only open a file on disk, so each one is decompressed into a private
//!   temporary directory ([`Scratch`], under `$TMPDIR`) that is deleted when the [`super::Bag`] and every
//!   [`super::Messages`] read from it are dropped. The bag's own directory is never written to.
//! - `message`: each message's CDR bytes are a zstd frame inside an otherwise plain storage file; they are
//!   decompressed as they are read ([`decompress_message`]).
//!
//! MCAP's chunk compression (zstd or lz4 inside the file, metadata `compression_format: ''`) is a different
//! thing, handled by the MCAP reader itself.

use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use super::error::{BagError, BagWarning};

/// The four bytes every zstd frame starts with.
const ZSTD_MAGIC: [u8; 4] = [0x28, 0xb5, 0x2f, 0xfd];

/// The largest message `message` mode will decompress, bytes. A ROS message above this is not plausible
/// (a 4K RGB image is 25 MB); a frame that claims more is damaged, and stopping keeps memory bounded.
pub(crate) const MAX_MESSAGE_BYTES: u64 = 1 << 30;

/// How a bag's files and messages are compressed, from `metadata.yaml`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Compression {
    None,
    /// Each storage file is one zstd stream.
    ZstdFile,
    /// Each message's data is one zstd frame.
    ZstdMessage,
}

impl Compression {
    /// Reads `compression_format` and `compression_mode` as rosbag2 writes them (`zstd`, `FILE` /
    /// `MESSAGE`; other writers use lower case). An empty format means uncompressed, whatever the mode.
    pub(crate) fn from_metadata(format: &str, mode: &str, meta_path: &Path) -> Result<Self, BagError> {
        if format.is_empty() {
            return Ok(Compression::None);
        }
        let unsupported = || BagError::UnsupportedCompression {
            path: meta_path.to_owned(),
            format: format.into(),
            mode: mode.into(),
        };
        if !format.eq_ignore_ascii_case("zstd") {
            return Err(unsupported());
        }
        if mode.eq_ignore_ascii_case("file") {
            Ok(Compression::ZstdFile)
        } else if mode.eq_ignore_ascii_case("message") {
            Ok(Compression::ZstdMessage)
        } else {
            Err(unsupported())
        }
    }

    /// How `Bag::compression` reports it.
    pub(crate) fn describe(self) -> Option<&'static str> {
        match self {
            Compression::None => None,
            Compression::ZstdFile => Some("zstd, file mode"),
            Compression::ZstdMessage => Some("zstd, message mode"),
        }
    }
}

/// `bag_0.db3` for `bag_0.db3.zstd` (or `.zst`): the name a split has once decompressed by hand.
pub(crate) fn uncompressed_name(path: &Path) -> Option<PathBuf> {
    let ext = path.extension()?;
    (ext.eq_ignore_ascii_case("zstd") || ext.eq_ignore_ascii_case("zst")).then(|| path.with_extension(""))
}

/// Whether `path` starts with a zstd frame (a bare `bag_0.db3.zstd` given without its directory).
pub(crate) fn is_zstd_file(path: &Path) -> Result<bool, BagError> {
    let mut head = [0u8; 4];
    let mut file = std::fs::File::open(path).map_err(|source| BagError::Open { path: path.to_owned(), source })?;
    match file.read_exact(&mut head) {
        Ok(()) => Ok(head == ZSTD_MAGIC),
        Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => Ok(false),
        Err(source) => Err(BagError::Io { path: path.to_owned(), source }),
    }
}

/// Decompresses one message's data (`message` mode).
pub(crate) fn decompress_message(data: &[u8]) -> Result<Vec<u8>, String> {
    let mut decoder = zstd::stream::read::Decoder::with_buffer(data).map_err(|e| e.to_string())?;
    let mut out = Vec::with_capacity(data.len().saturating_mul(3));
    (&mut decoder).take(MAX_MESSAGE_BYTES + 1).read_to_end(&mut out).map_err(|e| e.to_string())?;
    if out.len() as u64 > MAX_MESSAGE_BYTES {
        return Err(format!("it decompresses to more than {} MiB, which no ROS message is", MAX_MESSAGE_BYTES >> 20));
    }
    Ok(out)
}

/// A private temporary directory for decompressed storage files, removed on drop.
#[derive(Debug)]
pub(crate) struct Scratch {
    dir: tempfile::TempDir,
}

impl Scratch {
    /// `bag` is the bag being opened, named in the error so a user knows which input needed the space.
    pub(crate) fn new(bag: &Path) -> Result<Self, BagError> {
        let dir = tempfile::Builder::new().prefix("dfps-nav-bag-").tempdir().map_err(|source| BagError::Scratch {
            bag: bag.to_owned(),
            tmpdir: std::env::temp_dir(),
            source,
        })?;
        Ok(Scratch { dir })
    }

    /// Decompresses `src` (a zstd-compressed storage file) into this directory and returns the new file's
    /// path. A stream cut short (a copy that did not finish) keeps every byte before the cut and says so in
    /// the warning: an MCAP file then reads up to its last whole chunk, as an unfinished recording does.
    pub(crate) fn decompress_file(&self, src: &Path) -> Result<(PathBuf, Option<BagWarning>), BagError> {
        let name = src.file_name().map(Path::new).unwrap_or(Path::new("storage"));
        let stem = uncompressed_name(name).unwrap_or_else(|| PathBuf::from(format!("{}.decompressed", name.display())));
        let dst = self.dir.path().join(stem);
        // Writing the copy is what fails on a full disk: say where, and what to do.
        let io_err = |dst: &Path, e: std::io::Error| BagError::Decompress {
            path: src.to_owned(),
            reason: format!(
                "cannot write its decompressed copy `{}` ({e}); set TMPDIR to a directory with room for the \
                 uncompressed bag",
                dst.display()
            ),
        };
        let input = std::fs::File::open(src).map_err(|source| BagError::Open { path: src.to_owned(), source })?;
        let output = std::fs::File::create(&dst).map_err(|e| io_err(&dst, e))?;
        let mut writer = std::io::BufWriter::new(output);
        let mut decoder = zstd::stream::read::Decoder::new(input)
            .map_err(|e| BagError::Decompress { path: src.to_owned(), reason: e.to_string() })?;
        let mut buf = vec![0u8; 1 << 20];
        let mut written: u64 = 0;
        let mut warning = None;
        loop {
            match decoder.read(&mut buf) {
                Ok(0) => break,
                Ok(n) => {
                    writer.write_all(&buf[..n]).map_err(|e| io_err(&dst, e))?;
                    written += n as u64;
                }
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => {
                    warning = Some(BagWarning {
                        path: src.to_owned(),
                        byte_offset: None,
                        message: format!(
                            "zstd stream is damaged or cut short ({e}); reading the {written} bytes decompressed before it"
                        ),
                    });
                    break;
                }
            }
        }
        writer.flush().map_err(|e| io_err(&dst, e))?;
        if written == 0 {
            let why = warning.map_or_else(|| "it decompresses to nothing".to_owned(), |w| w.message);
            return Err(BagError::Decompress { path: src.to_owned(), reason: why });
        }
        Ok((dst, warning))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metadata_modes_are_read_in_either_case_and_others_refused() {
        let p = Path::new("metadata.yaml");
        assert_eq!(Compression::from_metadata("", "", p).unwrap(), Compression::None);
        assert_eq!(Compression::from_metadata("", "FILE", p).unwrap(), Compression::None);
        assert_eq!(Compression::from_metadata("zstd", "FILE", p).unwrap(), Compression::ZstdFile);
        assert_eq!(Compression::from_metadata("zstd", "file", p).unwrap(), Compression::ZstdFile);
        assert_eq!(Compression::from_metadata("zstd", "MESSAGE", p).unwrap(), Compression::ZstdMessage);
        for (format, mode) in [("lz4", "FILE"), ("zstd", ""), ("zstd", "STORAGE"), ("fake_comp", "message")] {
            let e = Compression::from_metadata(format, mode, p).unwrap_err().to_string();
            assert!(e.contains(format) && e.contains("zstd"), "{e}");
        }
    }

    #[test]
    fn a_message_round_trips_and_garbage_is_an_error() {
        let data: Vec<u8> = (0..5000u32).map(|i| (i % 251) as u8).collect();
        let packed = zstd::bulk::compress(&data, 3).unwrap();
        assert_eq!(decompress_message(&packed).unwrap(), data);
        assert!(decompress_message(&data[..100]).is_err());
        assert!(decompress_message(&packed[..packed.len() / 2]).is_err());
    }

    #[test]
    fn a_file_cut_short_keeps_what_came_before_the_cut() {
        let src_dir = tempfile::tempdir().unwrap();
        let data: Vec<u8> = (0..3_000_000u32).map(|i| (i.wrapping_mul(2_654_435_761) >> 24) as u8).collect();
        let packed = zstd::stream::encode_all(&data[..], 3).unwrap();
        let whole = src_dir.path().join("bag_0.db3.zstd");
        std::fs::write(&whole, &packed).unwrap();
        let cut = src_dir.path().join("cut_0.mcap.zstd");
        std::fs::write(&cut, &packed[..packed.len() * 2 / 3]).unwrap();
        let junk = src_dir.path().join("junk.zstd");
        std::fs::write(&junk, b"not zstd at all").unwrap();

        let scratch = Scratch::new(Path::new("test.bag")).unwrap();
        let (out, warning) = scratch.decompress_file(&whole).unwrap();
        assert_eq!(out.file_name().unwrap(), "bag_0.db3");
        assert!(warning.is_none());
        assert_eq!(std::fs::read(&out).unwrap(), data);

        let (out, warning) = scratch.decompress_file(&cut).unwrap();
        let got = std::fs::read(&out).unwrap();
        assert!(!got.is_empty() && got.len() < data.len() && data.starts_with(&got));
        let warning = warning.expect("a cut stream is reported");
        assert_eq!(warning.path, cut);
        assert!(warning.message.contains("cut short"), "{}", warning.message);

        let e = scratch.decompress_file(&junk).unwrap_err().to_string();
        assert!(e.contains("junk.zstd"), "{e}");

        let dir = scratch.dir.path().to_owned();
        assert!(dir.is_dir());
        drop(scratch);
        assert!(!dir.exists(), "the scratch directory is removed on drop");
        // The input is never touched.
        assert_eq!(std::fs::read(&whole).unwrap(), packed);
    }
}
