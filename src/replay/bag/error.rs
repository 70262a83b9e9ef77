//! Errors and warnings of the bag reader.

use std::path::{Path, PathBuf};

/// Why a bag could not be opened or read. Every variant names the file involved so a user can tell
/// which split of a multi-file bag is at fault.
#[derive(Debug, thiserror::Error)]
pub enum BagError {
    /// The path given to [`super::Bag::open`] does not exist or cannot be inspected.
    #[error("cannot open bag `{path}`: {source} (pass a rosbag2 directory, a `.db3` or a `.mcap` file)")]
    Open {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A directory without `metadata.yaml`.
    #[error(
        "`{dir}` has no metadata.yaml, so it is not a complete rosbag2 directory; open one of its \
         `.db3`/`.mcap` files directly, or run `ros2 bag reindex {dir}` to rebuild the metadata"
    )]
    NoMetadata { dir: PathBuf },
    /// metadata.yaml exists but is not valid rosbag2 metadata.
    #[error("malformed rosbag2 metadata `{path}`: {reason}")]
    Metadata { path: PathBuf, reason: String },
    /// A storage plugin this reader does not implement.
    #[error(
        "`{path}`: storage `{storage_id}` is not supported (this reader handles `sqlite3` and `mcap`; \
         convert the bag with `ros2 bag convert`)"
    )]
    UnsupportedStorage { path: PathBuf, storage_id: String },
    /// A compression rosbag2's metadata names that this reader does not decode (it decodes zstd in `file`
    /// and `message` mode, the compressor rosbag2 ships).
    #[error(
        "`{path}`: bag is compressed with `{format}`, mode `{mode}`; this reader decodes zstd in file and \
         message mode only: decompress the bag first with `ros2 bag convert`"
    )]
    UnsupportedCompression { path: PathBuf, format: String, mode: String },
    /// A zstd-compressed storage file (`file` mode) that yields nothing readable.
    #[error("`{path}`: cannot decompress this zstd storage file: {reason}")]
    Decompress { path: PathBuf, reason: String },
    /// One message of a `message`-mode bag whose zstd frame is damaged.
    #[error(
        "message on `{topic}` at log time {log_time_ns} ns in `{path}`: cannot decompress its zstd frame: {reason}"
    )]
    MessageDecompress { path: PathBuf, topic: String, log_time_ns: i64, reason: String },
    /// A file listed in metadata.yaml is not on disk.
    #[error("split file `{path}` (listed in {metadata}) is missing")]
    MissingFile { path: PathBuf, metadata: PathBuf },
    /// A bare file that is neither SQLite nor MCAP.
    #[error("`{path}` is neither an SQLite (.db3) nor an MCAP file (its first bytes match neither format)")]
    UnknownFormat { path: PathBuf },
    /// `file` mode decompresses to a private directory under `$TMPDIR`, and it could not be made.
    #[error(
        "`{bag}` is compressed in file mode and must be decompressed to disk first, but no directory could be \
         made for that under `{tmpdir}`: {source}; set TMPDIR to a writable directory with room for the \
         uncompressed bag"
    )]
    Scratch {
        bag: PathBuf,
        tmpdir: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// An I/O error while reading a storage file.
    #[error("I/O error reading `{path}`: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// SQLite refused the file or a query on it (a corrupt or non-rosbag2 `.db3`).
    #[error("`{path}`: sqlite3 storage is unreadable ({context}): {source}")]
    Sqlite {
        path: PathBuf,
        context: String,
        #[source]
        source: rusqlite::Error,
    },
    /// The MCAP library reported damage it could not read past.
    #[error("`{path}`: MCAP storage is unreadable ({context}): {source}")]
    Mcap {
        path: PathBuf,
        context: String,
        #[source]
        source: mcap::McapError,
    },
    /// A structurally valid file whose contents break the rosbag2 layout.
    #[error("`{path}`: {reason}")]
    Corrupt { path: PathBuf, reason: String },
    /// [`super::TopicSelection`] names a topic the bag does not have.
    #[error("topic `{topic}` is not in the bag (it has: {available})")]
    UnknownTopic { topic: String, available: String },
}

impl BagError {
    /// The same error with `from` replaced by `to` wherever it names a file: errors about a decompressed
    /// copy name the compressed file the user has.
    pub(crate) fn renamed(self, from: &Path, to: &Path) -> Self {
        let swap = |p: PathBuf| if p == from { to.to_owned() } else { p };
        match self {
            BagError::Open { path, source } => BagError::Open { path: swap(path), source },
            BagError::Io { path, source } => BagError::Io { path: swap(path), source },
            BagError::Sqlite { path, context, source } => BagError::Sqlite { path: swap(path), context, source },
            BagError::Mcap { path, context, source } => BagError::Mcap { path: swap(path), context, source },
            BagError::Corrupt { path, reason } => BagError::Corrupt { path: swap(path), reason },
            BagError::UnknownFormat { path } => BagError::UnknownFormat { path: swap(path) },
            other => other,
        }
    }
}

/// Damage the reader worked around. The bag is still readable, but a user replaying it should know
/// that it is not the whole recording.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BagWarning {
    /// The storage file concerned.
    pub path: PathBuf,
    /// Byte offset of the damage inside `path`, where one is known.
    pub byte_offset: Option<u64>,
    /// What happened and what the reader did about it.
    pub message: String,
}

impl std::fmt::Display for BagWarning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.byte_offset {
            Some(off) => write!(f, "`{}` at byte {off}: {}", self.path.display(), self.message),
            None => write!(f, "`{}`: {}", self.path.display(), self.message),
        }
    }
}
