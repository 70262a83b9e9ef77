//! Errors and warnings of the bag reader.

use std::path::PathBuf;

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
    /// A compressed bag (rosbag2 `compression_format` set).
    #[error(
        "`{path}`: bag is compressed (`{format}`, mode `{mode}`), which this reader does not decode; \
         decompress it first with `ros2 bag convert`"
    )]
    UnsupportedCompression { path: PathBuf, format: String, mode: String },
    /// A file listed in metadata.yaml is not on disk.
    #[error("split file `{path}` (listed in {metadata}) is missing")]
    MissingFile { path: PathBuf, metadata: PathBuf },
    /// A bare file that is neither SQLite nor MCAP.
    #[error("`{path}` is neither an SQLite (.db3) nor an MCAP file (its first bytes match neither format)")]
    UnknownFormat { path: PathBuf },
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
