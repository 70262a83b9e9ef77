//! rosbag2's `mcap` storage.
//!
//! A complete file is read through its summary (chunk indexes), which gives log-time order and topic
//! filtering without decompressing unwanted chunks. A file without a readable summary — typically a
//! recorder that was killed before writing the footer — is read linearly from the start, which
//! recovers every complete message before the damage.

use std::cell::Cell;
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::rc::Rc;
use std::sync::Arc;

use mcap::sans_io::{
    IndexedReadEvent, IndexedReader, IndexedReaderOptions, LinearReaderOptions, SummaryReadEvent, SummaryReader,
    SummaryReaderOptions,
};
use mcap::{McapError, Summary};

use super::error::{BagError, BagWarning};
use super::{FileMessage, FileSummary, FileTopic, MessageSource};

/// The largest record the reader will buffer. A damaged length field can claim exabytes; nothing
/// larger than the file itself (or, for a compressed chunk, a generous 256 MiB) can be genuine.
fn record_limit(file_len: u64) -> usize {
    usize::try_from(file_len).unwrap_or(usize::MAX).max(256 << 20)
}

pub(crate) struct McapFile {
    path: PathBuf,
    file_len: u64,
    /// `Some` when the file has a summary with chunk indexes, which is then used for reading.
    summary: Option<Arc<Summary>>,
    /// Whether opening already reported damage (so a linear read stops quietly at the same spot).
    damaged: bool,
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> BagError + '_ {
    move |source| BagError::Io {
        path: path.to_owned(),
        source,
    }
}

fn mcap_err<'a>(path: &'a Path, context: &str) -> impl FnOnce(McapError) -> BagError + 'a {
    let context = context.to_owned();
    move |source| BagError::Mcap {
        path: path.to_owned(),
        context,
        source,
    }
}

fn log_time_ns(path: &Path, log_time: u64) -> Result<i64, BagError> {
    i64::try_from(log_time).map_err(|_| BagError::Corrupt {
        path: path.to_owned(),
        reason: format!("message log time {log_time} ns does not fit rosbag2's int64 timestamps"),
    })
}

fn read_summary(file: &mut File, file_len: u64) -> Result<Option<Summary>, McapError> {
    let mut reader = SummaryReader::new_with_options(
        SummaryReaderOptions::default()
            .with_file_size(file_len)
            .with_record_length_limit(record_limit(file_len)),
    );
    while let Some(event) = reader.next_event() {
        match event? {
            SummaryReadEvent::ReadRequest(n) => {
                let read = file.read(reader.insert(n))?;
                reader.notify_read(read);
            }
            SummaryReadEvent::SeekRequest(to) => {
                let pos = file.seek(to)?;
                reader.notify_seeked(pos);
            }
        }
    }
    Ok(reader.finish())
}

fn topic_of(channel: &mcap::Channel<'_>) -> FileTopic {
    FileTopic {
        name: channel.topic.clone(),
        type_name: channel.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default(),
        serialization_format: channel.message_encoding.clone(),
        offered_qos: channel.metadata.get("offered_qos_profiles").cloned().unwrap_or_default(),
        message_count: 0,
    }
}

/// A `Read` that counts the bytes it hands out, so damage can be located in the file.
struct Counting<R> {
    inner: R,
    pos: Rc<Cell<u64>>,
}

impl<R: Read> Read for Counting<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        self.pos.set(self.pos.get() + n as u64);
        Ok(n)
    }
}

/// What a linear pass over the file found.
struct LinearPass {
    /// Where the reader stopped on damage: (bytes consumed when it failed, bytes consumed at the last
    /// complete message, the error).
    damage: Option<(u64, u64, McapError)>,
}

/// Reads the file from the start, calling `on_message` for each complete message in file order.
fn linear_pass(
    path: &Path,
    file_len: u64,
    mut on_message: impl FnMut(mcap::Message<'static>) -> Result<(), BagError>,
) -> Result<LinearPass, BagError> {
    let file = File::open(path).map_err(io_err(path))?;
    let pos = Rc::new(Cell::new(0));
    let source = Counting {
        inner: BufReader::with_capacity(1 << 16, file),
        pos: Rc::clone(&pos),
    };
    let options = LinearReaderOptions::default().with_record_length_limit(record_limit(file_len));
    let mut last_good = 0;
    for message in mcap::io::MessageReader::new_with_options(source, options) {
        match message {
            Ok(m) => {
                on_message(m)?;
                last_good = pos.get();
            }
            Err(e) => {
                return Ok(LinearPass {
                    damage: Some((pos.get(), last_good, e)),
                })
            }
        }
    }
    Ok(LinearPass { damage: None })
}

impl McapFile {
    pub(crate) fn open(path: &Path) -> Result<(Self, FileSummary), BagError> {
        let mut file = File::open(path).map_err(io_err(path))?;
        let file_len = file.metadata().map_err(io_err(path))?.len();
        let mut warnings = Vec::new();
        match read_summary(&mut file, file_len) {
            Ok(Some(summary)) if !summary.chunk_indexes.is_empty() && summary.stats.is_some() => {
                return Ok(Self::indexed(path, file_len, summary));
            }
            // A valid file without a summary or chunks (allowed by the MCAP spec): read it linearly.
            Ok(_) => {}
            Err(e) => warnings.push(BagWarning {
                path: path.to_owned(),
                byte_offset: Some(file_len),
                message: format!(
                    "no readable footer/summary ({e}) — was the recorder killed? Reading the file linearly"
                ),
            }),
        }
        let mut topics: BTreeMap<u16, FileTopic> = BTreeMap::new();
        let (mut start, mut end): (Option<i64>, Option<i64>) = (None, None);
        let mut count = 0u64;
        let pass = linear_pass(path, file_len, |m| {
            let t = log_time_ns(path, m.log_time)?;
            start = Some(start.map_or(t, |s| s.min(t)));
            end = Some(end.map_or(t, |e| e.max(t)));
            topics.entry(m.channel.id).or_insert_with(|| topic_of(&m.channel)).message_count += 1;
            count += 1;
            Ok(())
        })?;
        let damaged = pass.damage.is_some();
        if let Some((at, last_good, e)) = pass.damage {
            warnings.push(BagWarning {
                path: path.to_owned(),
                byte_offset: Some(at),
                message: format!(
                    "MCAP data stops being readable at byte {at} of {file_len} ({e}); the {count} complete \
                     messages before it (the last one ending by byte {last_good}) are read, anything after is lost"
                ),
            });
        }
        let summary = FileSummary {
            topics: merge_same_topic(topics.into_values()),
            start_ns: start,
            end_ns: end,
            warnings,
        };
        Ok((
            Self {
                path: path.to_owned(),
                file_len,
                summary: None,
                damaged,
            },
            summary,
        ))
    }

    fn indexed(path: &Path, file_len: u64, summary: Summary) -> (Self, FileSummary) {
        let stats = summary.stats.as_ref();
        let mut topics = BTreeMap::new();
        for (id, channel) in &summary.channels {
            let mut t = topic_of(channel);
            t.message_count = stats.and_then(|s| s.channel_message_counts.get(id)).copied().unwrap_or(0);
            topics.insert(*id, t);
        }
        let span = stats
            .filter(|s| s.message_count > 0)
            .map(|s| (i64::try_from(s.message_start_time).ok(), i64::try_from(s.message_end_time).ok()));
        let file_summary = FileSummary {
            topics: merge_same_topic(topics.into_values()),
            start_ns: span.and_then(|s| s.0),
            end_ns: span.and_then(|s| s.1),
            warnings: Vec::new(),
        };
        (
            Self {
                path: path.to_owned(),
                file_len,
                summary: Some(Arc::new(summary)),
                damaged: false,
            },
            file_summary,
        )
    }

    pub(crate) fn source(&self, wanted: &HashMap<String, usize>) -> Result<Box<dyn MessageSource>, BagError> {
        match &self.summary {
            Some(summary) => {
                let options = IndexedReaderOptions::new()
                    .include_topics(wanted.keys().cloned())
                    .with_record_length_limit(record_limit(self.file_len));
                let reader = IndexedReader::new_with_options(summary, options)
                    .map_err(mcap_err(&self.path, "reading the chunk indexes"))?;
                let channel_topic = summary
                    .channels
                    .iter()
                    .filter_map(|(id, c)| wanted.get(&c.topic).map(|&ix| (*id, ix)))
                    .collect();
                Ok(Box::new(IndexedSource {
                    path: self.path.clone(),
                    file: File::open(&self.path).map_err(io_err(&self.path))?,
                    reader,
                    channel_topic,
                    buf: Vec::new(),
                    done: false,
                }))
            }
            None => {
                // No index to sort by: gather the wanted messages and order them by log time. A stable
                // sort keeps file order for equal stamps, matching what the indexed path yields.
                let mut messages = Vec::new();
                let pass = linear_pass(&self.path, self.file_len, |m| {
                    if let Some(&topic) = wanted.get(&m.channel.topic) {
                        messages.push(FileMessage {
                            topic,
                            log_time_ns: log_time_ns(&self.path, m.log_time)?,
                            data: m.data.into_owned(),
                        });
                    }
                    Ok(())
                })?;
                messages.sort_by_key(|m| m.log_time_ns);
                let trailing_error = match pass.damage {
                    // Already reported by `warnings()` when the bag was opened.
                    Some(_) if self.damaged => None,
                    Some((_, _, e)) => Some(mcap_err(&self.path, "reading messages")(e)),
                    None => None,
                };
                Ok(Box::new(VecSource {
                    messages: messages.into_iter(),
                    trailing_error,
                }))
            }
        }
    }
}

/// rosbag2 records one channel per topic; should a file hold several for one topic, report it once.
fn merge_same_topic(topics: impl Iterator<Item = FileTopic>) -> Vec<FileTopic> {
    let mut out: Vec<FileTopic> = Vec::new();
    for t in topics {
        match out.iter_mut().find(|o| o.name == t.name) {
            Some(o) => o.message_count += t.message_count,
            None => out.push(t),
        }
    }
    out
}

struct IndexedSource {
    path: PathBuf,
    file: File,
    reader: IndexedReader,
    channel_topic: HashMap<u16, usize>,
    buf: Vec<u8>,
    done: bool,
}

impl IndexedSource {
    fn step(&mut self) -> Result<Option<FileMessage>, BagError> {
        loop {
            let Some(event) = self.reader.next_event() else {
                return Ok(None);
            };
            match event.map_err(mcap_err(&self.path, "reading messages"))? {
                IndexedReadEvent::ReadChunkRequest { offset, length } => {
                    self.file.seek(SeekFrom::Start(offset)).map_err(io_err(&self.path))?;
                    self.buf.resize(length, 0);
                    self.file.read_exact(&mut self.buf).map_err(io_err(&self.path))?;
                    self.reader
                        .insert_chunk_record_data(offset, &self.buf)
                        .map_err(mcap_err(&self.path, &format!("decoding the chunk at byte {offset}")))?;
                }
                IndexedReadEvent::Message { header, data } => {
                    let Some(&topic) = self.channel_topic.get(&header.channel_id) else {
                        return Err(BagError::Corrupt {
                            path: self.path.clone(),
                            reason: format!(
                                "message {} references channel {}, which the summary lacks",
                                header.sequence, header.channel_id
                            ),
                        });
                    };
                    return Ok(Some(FileMessage {
                        topic,
                        log_time_ns: log_time_ns(&self.path, header.log_time)?,
                        data: data.to_vec(),
                    }));
                }
            }
        }
    }
}

impl MessageSource for IndexedSource {
    fn next_message(&mut self) -> Option<Result<FileMessage, BagError>> {
        if self.done {
            return None;
        }
        match self.step() {
            Ok(Some(m)) => Some(Ok(m)),
            Ok(None) => {
                self.done = true;
                None
            }
            Err(e) => {
                self.done = true;
                Some(Err(e))
            }
        }
    }
}

struct VecSource {
    messages: std::vec::IntoIter<FileMessage>,
    trailing_error: Option<BagError>,
}

impl MessageSource for VecSource {
    fn next_message(&mut self) -> Option<Result<FileMessage, BagError>> {
        match self.messages.next() {
            Some(m) => Some(Ok(m)),
            None => self.trailing_error.take().map(Err),
        }
    }
}
