//! A reader for rosbag2 recordings: a bag directory (`metadata.yaml` plus one or more split files) or a
//! bare `.db3` / `.mcap` file.
//!
//! The reader hands out raw messages — the CDR bytes exactly as recorded, encapsulation header
//! included — in log-time order across all topics and split files. It never writes to the input:
//! SQLite files are opened `mode=ro&immutable=1`, MCAP files with plain reads.
//!
//! ```no_run
//! use dfps_nav::replay::bag::{Bag, TopicSelection};
//! # fn main() -> Result<(), dfps_nav::replay::bag::BagError> {
//! let bag = Bag::open("recording/")?;
//! for w in bag.warnings() {
//!     eprintln!("warning: {w}");
//! }
//! let scans: Vec<String> =
//!     bag.find_topic_by_type("sensor_msgs/msg/LaserScan").iter().map(|t| t.name.clone()).collect();
//! for msg in bag.messages(&TopicSelection::topics(scans))? {
//!     let msg = msg?;
//!     println!("{} {} {} bytes", msg.log_time_ns, msg.topic, msg.data.len());
//! }
//! # Ok(()) }
//! ```
//!
//! Compressed bags: rosbag2's zstd compression in `file` and `message` mode is decoded (docs/replay.md,
//! "Compressed bags"); MCAP's own chunk compression (zstd, lz4) too.
//!
//! Damage handling: a file that cannot be read at all is a [`BagError`] from [`Bag::open`] naming the
//! file. An MCAP file that was cut short (recorder killed before it wrote the footer) opens, yields every
//! complete message before the cut, and reports a [`BagWarning`] with the byte offset.

mod compression;
mod error;
mod mcap_file;
mod metadata;
mod sqlite;

use std::collections::HashMap;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use compression::{Compression, Scratch};
pub use error::{BagError, BagWarning};

/// One topic of the bag, as rosbag2 describes it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicInfo {
    /// Topic name, e.g. `/scan`.
    pub name: String,
    /// ROS type, e.g. `sensor_msgs/msg/LaserScan`.
    pub type_name: String,
    /// Serialization of the payload; `cdr` for every ROS 2 bag in practice.
    pub serialization_format: String,
    /// Messages the storage files hold on this topic (what [`Bag::messages`] yields for it).
    pub message_count: u64,
    /// The recorder's offered QoS profiles, as the raw YAML text rosbag2 stores (may be empty).
    pub offered_qos: String,
}

/// Which topics [`Bag::messages`] yields.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum TopicSelection {
    /// Every topic in the bag.
    #[default]
    All,
    /// Only these topic names; each must exist in the bag.
    Topics(Vec<String>),
}

impl TopicSelection {
    /// Selects the named topics.
    pub fn topics<S: Into<String>>(names: impl IntoIterator<Item = S>) -> Self {
        Self::Topics(names.into_iter().map(Into::into).collect())
    }
}

/// One recorded message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RawMessage {
    /// Topic name (shared, so cloning a message is cheap).
    pub topic: Arc<str>,
    /// Index of the topic in [`Bag::topics`].
    pub topic_index: usize,
    /// The bag's log (receive) time, ns since the Unix epoch.
    pub log_time_ns: i64,
    /// The serialized message: CDR including its 4-byte encapsulation header.
    pub data: Vec<u8>,
}

/// Which storage plugin wrote a file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Storage {
    Sqlite3,
    Mcap,
}

impl Storage {
    fn id(self) -> &'static str {
        match self {
            Storage::Sqlite3 => "sqlite3",
            Storage::Mcap => "mcap",
        }
    }

    /// Recognises a bare file by its first bytes, not its extension.
    fn sniff(path: &Path) -> Result<Self, BagError> {
        let mut head = [0u8; 16];
        let mut file = std::fs::File::open(path).map_err(|source| BagError::Open { path: path.to_owned(), source })?;
        let mut filled = 0;
        while filled < head.len() {
            match file.read(&mut head[filled..]) {
                Ok(0) => break,
                Ok(n) => filled += n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(source) => return Err(BagError::Io { path: path.to_owned(), source }),
            }
        }
        let head = &head[..filled];
        if head.starts_with(b"SQLite format 3\0") {
            Ok(Storage::Sqlite3)
        } else if head.starts_with(mcap::MAGIC) {
            Ok(Storage::Mcap)
        } else {
            Err(BagError::UnknownFormat { path: path.to_owned() })
        }
    }
}

/// A topic as one storage file reports it.
pub(crate) struct FileTopic {
    name: String,
    type_name: String,
    serialization_format: String,
    offered_qos: String,
    message_count: u64,
}

/// What opening one storage file found out.
pub(crate) struct FileSummary {
    topics: Vec<FileTopic>,
    start_ns: Option<i64>,
    end_ns: Option<i64>,
    warnings: Vec<BagWarning>,
}

/// A message of one file, its topic already mapped to the bag's topic index.
pub(crate) struct FileMessage {
    topic: usize,
    log_time_ns: i64,
    data: Vec<u8>,
}

/// A log-time-ordered stream of one storage file's messages.
pub(crate) trait MessageSource: Send {
    fn next_message(&mut self) -> Option<Result<FileMessage, BagError>>;
}

enum StorageFile {
    Sqlite(sqlite::SqliteFile),
    Mcap(mcap_file::McapFile),
}

impl StorageFile {
    fn open(path: &Path, storage: Storage) -> Result<(Self, FileSummary), BagError> {
        Ok(match storage {
            Storage::Sqlite3 => {
                let (f, s) = sqlite::SqliteFile::open(path)?;
                (StorageFile::Sqlite(f), s)
            }
            Storage::Mcap => {
                let (f, s) = mcap_file::McapFile::open(path)?;
                (StorageFile::Mcap(f), s)
            }
        })
    }

    fn source(&self, wanted: &HashMap<String, usize>) -> Result<Box<dyn MessageSource>, BagError> {
        match self {
            StorageFile::Sqlite(f) => f.source(wanted),
            StorageFile::Mcap(f) => f.source(wanted),
        }
    }
}

/// An opened rosbag2 recording.
pub struct Bag {
    path: PathBuf,
    storage: Storage,
    metadata_version: Option<u32>,
    topics: Vec<TopicInfo>,
    topic_names: Arc<[Arc<str>]>,
    file_paths: Vec<PathBuf>,
    files: Vec<StorageFile>,
    start_ns: Option<i64>,
    end_ns: Option<i64>,
    warnings: Vec<BagWarning>,
    compression: Compression,
    /// Where `file` mode's storage files were decompressed to.
    scratch: Option<Arc<Scratch>>,
    /// Each file's decompressed copy in `scratch`, which `files` reads (`file` mode only).
    copies: Vec<Option<PathBuf>>,
}

impl std::fmt::Debug for Bag {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Bag")
            .field("path", &self.path)
            .field("storage", &self.storage.id())
            .field("files", &self.file_paths)
            .field("compression", &self.compression)
            .field("topics", &self.topics)
            .field("warnings", &self.warnings)
            .finish_non_exhaustive()
    }
}

impl Bag {
    /// Opens a rosbag2 directory (reads its `metadata.yaml`, then every split file it lists, in order)
    /// or a bare `.db3` / `.mcap` file (recognised by content). Every file is opened and checked here,
    /// so a corrupt or missing split fails now, not midway through a replay.
    pub fn open(path: impl AsRef<Path>) -> Result<Bag, BagError> {
        let path = path.as_ref();
        let meta = std::fs::metadata(path).map_err(|source| BagError::Open { path: path.to_owned(), source })?;
        if meta.is_dir() {
            Self::open_dir(path)
        } else {
            Self::open_file(path)
        }
    }

    fn open_file(path: &Path) -> Result<Bag, BagError> {
        // A bare `bag_0.db3.zstd` (file mode without its metadata.yaml) is decompressed first.
        let (scratch, compression) = if compression::is_zstd_file(path)? {
            (Some(Scratch::new(path)?), Compression::ZstdFile)
        } else {
            (None, Compression::None)
        };
        let (file, summary, storage, copy) = open_storage(path, None, scratch.as_ref())?;
        let topics: Vec<TopicInfo> = summary.topics.into_iter().map(topic_info).collect();
        Ok(Bag {
            compression,
            scratch: scratch.map(Arc::new),
            copies: vec![copy],
            path: path.to_owned(),
            storage,
            metadata_version: None,
            topic_names: topics.iter().map(|t| Arc::from(t.name.as_str())).collect(),
            topics,
            file_paths: vec![path.to_owned()],
            files: vec![file],
            start_ns: summary.start_ns,
            end_ns: summary.end_ns,
            warnings: summary.warnings,
        })
    }

    fn open_dir(dir: &Path) -> Result<Bag, BagError> {
        let meta_path = dir.join("metadata.yaml");
        if !meta_path.is_file() {
            return Err(BagError::NoMetadata { dir: dir.to_owned() });
        }
        let meta = metadata::read(&meta_path)?;
        let mut warnings = Vec::new();
        if !metadata::KNOWN_VERSIONS.contains(&meta.version) {
            warnings.push(BagWarning {
                path: meta_path.clone(),
                byte_offset: None,
                message: format!(
                    "metadata version {} is newer than this reader knows ({}); reading the fields it knows",
                    meta.version,
                    metadata::KNOWN_VERSIONS.end()
                ),
            });
        }
        let compression = Compression::from_metadata(
            meta.compression_format.as_deref().unwrap_or_default(),
            meta.compression_mode.as_deref().unwrap_or_default(),
            &meta_path,
        )?;
        let scratch = if compression == Compression::ZstdFile { Some(Scratch::new(dir)?) } else { None };
        let storage = match meta.storage_identifier.as_str() {
            "sqlite3" => Storage::Sqlite3,
            "mcap" => Storage::Mcap,
            other => return Err(BagError::UnsupportedStorage { path: meta_path, storage_id: other.to_owned() }),
        };

        // Topics in metadata order; the counts are replaced by what the files actually hold.
        let mut topics: Vec<TopicInfo> = meta
            .topics_with_message_count
            .iter()
            .map(|t| TopicInfo {
                name: t.topic_metadata.name.clone(),
                type_name: t.topic_metadata.type_name.clone(),
                serialization_format: t.topic_metadata.serialization_format.clone(),
                message_count: 0,
                offered_qos: t.topic_metadata.offered_qos_raw(),
            })
            .collect();
        let (mut start, mut end) = (None::<i64>, None::<i64>);
        let mut files = Vec::new();
        let mut file_paths = Vec::new();
        let mut copies = Vec::new();
        for rel in &meta.relative_file_paths {
            let mut path = dir.join(rel);
            if !path.is_file() {
                // `zstd -d --rm bag_0.db3.zstd` leaves `bag_0.db3`: read that in its place.
                match compression::uncompressed_name(&path)
                    .filter(|p| compression == Compression::ZstdFile && p.is_file())
                {
                    Some(plain) => {
                        warnings.push(BagWarning {
                            path: meta_path.clone(),
                            byte_offset: None,
                            message: format!(
                                "it lists `{rel}`, which is missing; reading `{}` in its place",
                                plain.display()
                            ),
                        });
                        path = plain;
                    }
                    None => return Err(BagError::MissingFile { path, metadata: meta_path }),
                }
            }
            let (file, summary, _, copy) = open_storage(&path, Some(storage), scratch.as_ref())?;
            copies.push(copy);
            for ft in summary.topics {
                match topics.iter_mut().find(|t| t.name == ft.name) {
                    Some(t) => t.message_count += ft.message_count,
                    None => {
                        warnings.push(BagWarning {
                            path: path.clone(),
                            byte_offset: None,
                            message: format!("topic `{}` is in the file but not in metadata.yaml", ft.name),
                        });
                        topics.push(topic_info(ft));
                    }
                }
            }
            start = min_opt(start, summary.start_ns);
            end = max_opt(end, summary.end_ns);
            warnings.extend(summary.warnings);
            files.push(file);
            file_paths.push(path);
        }
        for t in &meta.topics_with_message_count {
            let actual = topics.iter().find(|x| x.name == t.topic_metadata.name).map_or(0, |x| x.message_count);
            if actual != t.message_count {
                warnings.push(BagWarning {
                    path: meta_path.clone(),
                    byte_offset: None,
                    message: format!(
                        "metadata.yaml lists {} messages on `{}` but the storage files hold {actual}",
                        t.message_count, t.topic_metadata.name
                    ),
                });
            }
        }
        // metadata.yaml's span is what `ros2 bag info` shows; fall back to the files' own when absent.
        if let Some(st) = &meta.starting_time {
            start = Some(st.nanoseconds_since_epoch);
            if let Some(d) = &meta.duration {
                end = Some(st.nanoseconds_since_epoch.saturating_add(d.nanoseconds));
            }
        }
        Ok(Bag {
            compression,
            scratch: scratch.map(Arc::new),
            copies,
            path: dir.to_owned(),
            storage,
            metadata_version: Some(meta.version),
            topic_names: topics.iter().map(|t| Arc::from(t.name.as_str())).collect(),
            topics,
            file_paths,
            files,
            start_ns: start,
            end_ns: end,
            warnings,
        })
    }

    /// The path given to [`Bag::open`].
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The rosbag2 storage plugin id: `sqlite3` or `mcap`.
    pub fn storage_id(&self) -> &'static str {
        self.storage.id()
    }

    /// rosbag2 compression the reader decodes for you: `Some("zstd, file mode")`, `Some("zstd, message
    /// mode")`, or `None` (MCAP's own chunk compression is not counted: it is part of the storage format).
    pub fn compression(&self) -> Option<&'static str> {
        self.compression.describe()
    }

    /// `metadata.yaml`'s version (5 for Humble, 8/9 for Jazzy), or `None` for a bare file.
    pub fn metadata_version(&self) -> Option<u32> {
        self.metadata_version
    }

    /// The storage files, in reading order, as the bag names them (a `file`-mode bag's `.zstd` files).
    pub fn files(&self) -> &[PathBuf] {
        &self.file_paths
    }

    /// All topics, in metadata order (file order for a bare file).
    pub fn topics(&self) -> &[TopicInfo] {
        &self.topics
    }

    /// The topic called `name`, if any.
    pub fn topic(&self, name: &str) -> Option<&TopicInfo> {
        self.topics.iter().find(|t| t.name == name)
    }

    /// Every topic of ROS type `type_name` (e.g. `sensor_msgs/msg/LaserScan`), in topic order.
    pub fn find_topic_by_type(&self, type_name: &str) -> Vec<&TopicInfo> {
        self.topics.iter().filter(|t| t.type_name == type_name).collect()
    }

    /// Total number of messages over all topics.
    pub fn message_count(&self) -> u64 {
        self.topics.iter().map(|t| t.message_count).sum()
    }

    /// First log time, ns since the epoch (`None` for an empty bag).
    pub fn start_time_ns(&self) -> Option<i64> {
        self.start_ns
    }

    /// Last log time, ns since the epoch (`None` for an empty bag).
    pub fn end_time_ns(&self) -> Option<i64> {
        self.end_ns
    }

    /// `end - start` in ns; 0 for an empty bag.
    pub fn duration_ns(&self) -> i64 {
        match (self.start_ns, self.end_ns) {
            (Some(s), Some(e)) => e.saturating_sub(s).max(0),
            _ => 0,
        }
    }

    /// Damage found while opening that the reader worked around (e.g. a truncated MCAP file).
    pub fn warnings(&self) -> &[BagWarning] {
        &self.warnings
    }

    /// Messages on the selected topics in log-time order across all files; equal stamps keep file
    /// order (split order first, then the order within the file). The stream ends after the first
    /// error, since anything after it could no longer be guaranteed to be in order.
    pub fn messages(&self, selection: &TopicSelection) -> Result<Messages, BagError> {
        let wanted: HashMap<String, usize> = match selection {
            TopicSelection::All => self.topics.iter().enumerate().map(|(i, t)| (t.name.clone(), i)).collect(),
            TopicSelection::Topics(names) => {
                let mut wanted = HashMap::new();
                for name in names {
                    let Some(i) = self.topics.iter().position(|t| &t.name == name) else {
                        return Err(BagError::UnknownTopic {
                            topic: name.clone(),
                            available: self.topics.iter().map(|t| t.name.as_str()).collect::<Vec<_>>().join(", "),
                        });
                    };
                    wanted.insert(name.clone(), i);
                }
                wanted
            }
        };
        let sources = self
            .files
            .iter()
            .zip(self.copies.iter().zip(&self.file_paths))
            .map(|(f, (copy, path))| f.source(&wanted).map_err(|e| naming_users_file(e, copy.as_deref(), path)))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Messages {
            decompress: self.compression == Compression::ZstdMessage,
            file_paths: self.file_paths.clone(),
            copies: self.copies.clone(),
            _scratch: self.scratch.clone(),
            heads: sources.iter().map(|_| None).collect(),
            live: vec![true; sources.len()],
            sources,
            topic_names: Arc::clone(&self.topic_names),
            failed: false,
        })
    }
}

/// `e` naming `path`, the file the user has, where it names `copy`, the decompressed copy read in its place
/// (`file` mode); `e` itself when nothing was decompressed.
fn naming_users_file(e: BagError, copy: Option<&Path>, path: &Path) -> BagError {
    match copy {
        Some(copy) => e.renamed(copy, path),
        None => e,
    }
}

/// Opens one storage file, decompressing it into `scratch` first when the bag is in `file` mode. The
/// storage is `storage`, or recognised by content when `None` (a bare file). Errors and warnings name
/// `path`, the file the user has, not its decompressed copy.
fn open_storage(
    path: &Path,
    storage: Option<Storage>,
    scratch: Option<&Scratch>,
) -> Result<(StorageFile, FileSummary, Storage, Option<PathBuf>), BagError> {
    let Some(scratch) = scratch else {
        let storage = match storage {
            Some(s) => s,
            None => Storage::sniff(path)?,
        };
        let (file, summary) = StorageFile::open(path, storage)?;
        return Ok((file, summary, storage, None));
    };
    // rosbag2 compresses a split only once it closes it, so the last split of a recording that was cut off
    // is a plain storage file; so is one a user decompressed by hand. Read such a file as it is, and say so.
    if !compression::is_zstd_file(path)? {
        if let Ok(found) = Storage::sniff(path) {
            let storage = storage.unwrap_or(found);
            let (file, mut summary) = StorageFile::open(path, storage)?;
            summary.warnings.push(BagWarning {
                path: path.to_owned(),
                byte_offset: None,
                message: format!(
                    "the bag is compressed in file mode, but this split is a plain {} file, not zstd: reading it as it is",
                    found.id()
                ),
            });
            return Ok((file, summary, storage, None));
        }
    }
    let (copy, cut) = scratch.decompress_file(path)?;
    // Errors about the copy name the user's file; a cut stream says so first, since that is the cause.
    let unreadable = |e: BagError| match &cut {
        Some(w) => BagError::Decompress {
            path: path.to_owned(),
            reason: format!("{}, and that is not a readable storage file ({})", w.message, e.renamed(&copy, path)),
        },
        None => e.renamed(&copy, path),
    };
    let storage = match storage {
        Some(s) => s,
        None => Storage::sniff(&copy).map_err(unreadable)?,
    };
    let (file, mut summary) = StorageFile::open(&copy, storage).map_err(unreadable)?;
    for w in &mut summary.warnings {
        if w.path == copy {
            w.path = path.to_owned();
        }
    }
    summary.warnings.extend(cut);
    Ok((file, summary, storage, Some(copy)))
}

fn topic_info(t: FileTopic) -> TopicInfo {
    TopicInfo {
        name: t.name,
        type_name: t.type_name,
        serialization_format: t.serialization_format,
        message_count: t.message_count,
        offered_qos: t.offered_qos,
    }
}

fn min_opt(a: Option<i64>, b: Option<i64>) -> Option<i64> {
    match (a, b) {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, b) => a.or(b),
    }
}

fn max_opt(a: Option<i64>, b: Option<i64>) -> Option<i64> {
    match (a, b) {
        (Some(a), Some(b)) => Some(a.max(b)),
        (a, b) => a.or(b),
    }
}

/// The iterator [`Bag::messages`] returns: a k-way merge of the per-file streams by log time.
pub struct Messages {
    sources: Vec<Box<dyn MessageSource>>,
    /// The next message of each source, once pulled.
    heads: Vec<Option<FileMessage>>,
    /// Whether each source may still yield.
    live: Vec<bool>,
    topic_names: Arc<[Arc<str>]>,
    failed: bool,
    /// `message` mode: every message is a zstd frame.
    decompress: bool,
    /// Each source's file as the bag names it, and its decompressed copy (`file` mode), for errors.
    file_paths: Vec<PathBuf>,
    copies: Vec<Option<PathBuf>>,
    /// Keeps `file` mode's decompressed files until the last reader of them is gone.
    _scratch: Option<Arc<Scratch>>,
}

impl Iterator for Messages {
    type Item = Result<RawMessage, BagError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.failed {
            return None;
        }
        for i in 0..self.sources.len() {
            if self.heads[i].is_none() && self.live[i] {
                match self.sources[i].next_message() {
                    Some(Ok(m)) => self.heads[i] = Some(m),
                    Some(Err(e)) => {
                        self.failed = true;
                        return Some(Err(naming_users_file(e, self.copies[i].as_deref(), &self.file_paths[i])));
                    }
                    None => self.live[i] = false,
                }
            }
        }
        // Strict `<` keeps the earliest file on ties. Split counts are small, so a scan beats a heap.
        let mut best: Option<usize> = None;
        for (i, head) in self.heads.iter().enumerate() {
            if let Some(m) = head {
                if best.is_none_or(|b| m.log_time_ns < self.heads[b].as_ref().map_or(i64::MAX, |x| x.log_time_ns)) {
                    best = Some(i);
                }
            }
        }
        let best = best?;
        let mut m = self.heads[best].take()?;
        if self.decompress {
            match compression::decompress_message(&m.data) {
                Ok(data) => m.data = data,
                Err(reason) => {
                    self.failed = true;
                    return Some(Err(BagError::MessageDecompress {
                        path: self.file_paths[best].clone(),
                        topic: self.topic_names[m.topic].to_string(),
                        log_time_ns: m.log_time_ns,
                        reason,
                    }));
                }
            }
        }
        Some(Ok(RawMessage {
            topic: Arc::clone(&self.topic_names[m.topic]),
            topic_index: m.topic,
            log_time_ns: m.log_time_ns,
            data: m.data,
        }))
    }
}

impl std::iter::FusedIterator for Messages {}

impl std::fmt::Debug for Messages {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Messages")
            .field("files", &self.sources.len())
            .field("failed", &self.failed)
            .finish_non_exhaustive()
    }
}
