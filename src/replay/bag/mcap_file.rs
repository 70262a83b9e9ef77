//! rosbag2's `mcap` storage.
//!
//! A complete file is read through its summary (chunk indexes), which gives log-time order and topic
//! filtering without decompressing unwanted chunks. A file without a readable summary — typically a
//! recorder that was killed before writing the footer — is read linearly from the start, which
//! recovers every complete message before the damage.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use mcap::records::{ChunkHeader, Record};
use mcap::sans_io::{
    IndexedReadEvent, IndexedReader, IndexedReaderOptions, LinearReadEvent, LinearReader, LinearReaderOptions,
    SummaryReadEvent, SummaryReader, SummaryReaderOptions,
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
    move |source| BagError::Io { path: path.to_owned(), source }
}

fn mcap_err<'a>(path: &'a Path, context: &str) -> impl FnOnce(McapError) -> BagError + 'a {
    let context = context.to_owned();
    move |source| BagError::Mcap { path: path.to_owned(), context, source }
}

fn log_time_ns(path: &Path, log_time: u64) -> Result<i64, BagError> {
    i64::try_from(log_time).map_err(|_| BagError::Corrupt {
        path: path.to_owned(),
        reason: format!("message log time {log_time} ns does not fit rosbag2's int64 timestamps"),
    })
}

fn read_summary(file: &mut File, file_len: u64) -> Result<Option<Summary>, McapError> {
    let mut reader = SummaryReader::new_with_options(
        SummaryReaderOptions::default().with_file_size(file_len).with_record_length_limit(record_limit(file_len)),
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

/// What a channel record says, with its schema name resolved.
struct ChannelInfo {
    topic: String,
    type_name: String,
    encoding: String,
    offered_qos: String,
}

impl ChannelInfo {
    fn topic(&self) -> FileTopic {
        FileTopic {
            name: self.topic.clone(),
            type_name: self.type_name.clone(),
            serialization_format: self.encoding.clone(),
            offered_qos: self.offered_qos.clone(),
            message_count: 0,
        }
    }
}

/// Where a linear pass stopped on damage.
struct Damage {
    /// Offset of the first record that could not be read.
    record_offset: u64,
    /// Messages recovered from a chunk cut short at `record_offset`.
    salvaged: u64,
    error: String,
}

/// Schema and channel records seen so far, which messages refer to by id.
#[derive(Default)]
struct Linker {
    schemas: HashMap<u16, String>,
    channels: HashMap<u16, Arc<ChannelInfo>>,
}

/// What to do with each message found by a linear pass: (channel id, channel, log time, payload).
type OnMessage<'a> = dyn FnMut(u16, &ChannelInfo, u64, &[u8]) -> Result<(), BagError> + 'a;

impl Linker {
    /// Handles one record; `Ok(false)` means the data section ended.
    fn record(&mut self, record: Record<'_>, on_message: &mut OnMessage<'_>) -> Result<bool, String> {
        match record {
            Record::Schema { header, .. } => {
                self.schemas.insert(header.id, header.name);
            }
            Record::Channel(c) => {
                let type_name = self.schemas.get(&c.schema_id).cloned().unwrap_or_default();
                let info = ChannelInfo {
                    offered_qos: c.metadata.get("offered_qos_profiles").cloned().unwrap_or_default(),
                    topic: c.topic,
                    type_name,
                    encoding: c.message_encoding,
                };
                self.channels.insert(c.id, Arc::new(info));
            }
            Record::Message { header, data } => {
                let Some(channel) = self.channels.get(&header.channel_id) else {
                    return Err(format!(
                        "message {} references channel {}, which no earlier channel record defines",
                        header.sequence, header.channel_id
                    ));
                };
                on_message(header.channel_id, channel, header.log_time, &data).map_err(|e| e.to_string())?;
            }
            Record::DataEnd(_) => return Ok(false),
            _ => {}
        }
        Ok(true)
    }

    /// Handles every record of a complete chunk.
    fn chunk(
        &mut self,
        header: ChunkHeader,
        data: &[u8],
        limit: usize,
        on_message: &mut OnMessage<'_>,
    ) -> Result<(), String> {
        // The claimed size bounds what is decoded; a damaged one must not let that exceed the limit.
        let claimed = header.uncompressed_size;
        if claimed > limit as u64 || (header.compression.is_empty() && claimed != data.len() as u64) {
            return Err(format!(
                "chunk claims {claimed} uncompressed bytes for {} stored ({} compression)",
                data.len(),
                if header.compression.is_empty() { "no" } else { &header.compression }
            ));
        }
        let records = match header.compression.as_str() {
            "" => std::borrow::Cow::Borrowed(data),
            name => {
                let out = decompress(name, data, claimed as usize, false)?;
                if out.len() as u64 != claimed {
                    return Err(format!("chunk decompresses to {} bytes, not the {claimed} it claims", out.len()));
                }
                std::borrow::Cow::Owned(out)
            }
        };
        self.records(&records, on_message)
    }

    /// Handles the records laid end to end in `buf` (a chunk's content). `sans_magic` bounds every
    /// record by the buffer's length, so a damaged length cannot make it allocate.
    fn records(&mut self, buf: &[u8], on_message: &mut OnMessage<'_>) -> Result<(), String> {
        for record in mcap::read::LinearReader::sans_magic(buf) {
            if !self.record(record.map_err(|e| e.to_string())?, on_message)? {
                return Err("a data end record inside a chunk".into());
            }
        }
        Ok(())
    }
}

/// Decompresses a chunk's records, producing at most `cap` bytes. With `partial`, a stream cut short
/// yields what precedes the cut instead of an error (for salvaging the chunk a killed recorder left).
fn decompress(name: &str, data: &[u8], cap: usize, partial: bool) -> Result<Vec<u8>, String> {
    let mut reader: Box<dyn Read + '_> = match name {
        "zstd" => Box::new(zstd::stream::read::Decoder::with_buffer(data).map_err(|e| e.to_string())?),
        "lz4" => Box::new(lz4::Decoder::new(data).map_err(|e| e.to_string())?),
        other => return Err(format!("unsupported chunk compression `{other}`")),
    };
    let mut out = Vec::new();
    let mut block = vec![0u8; 1 << 16];
    while out.len() <= cap {
        match reader.read(&mut block) {
            Ok(0) => break,
            Ok(n) => out.extend_from_slice(&block[..n]),
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(_) if partial => break,
            Err(e) => return Err(format!("{name} decompression failed: {e}")),
        }
    }
    if out.len() > cap && !partial {
        return Err(format!("chunk decompresses to more than the {cap} bytes it claims"));
    }
    out.truncate(cap);
    Ok(out)
}

/// Reads the data section from the start, calling `on_message` for each complete message in file
/// order. Records are walked one by one so the offset of any damage is known exactly; a chunk that was
/// cut off is decoded as far as its bytes go, since a killed recorder typically leaves one behind.
fn linear_pass(path: &Path, file_len: u64, on_message: &mut OnMessage<'_>) -> Result<Option<Damage>, BagError> {
    let mut file = BufReader::with_capacity(1 << 16, File::open(path).map_err(io_err(path))?);
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_emit_chunks(true)
            .with_skip_end_magic(true)
            .with_record_length_limit(record_limit(file_len)),
    );
    let mut linker = Linker::default();
    // The reader checks the 8 magic bytes before the first record.
    let mut offset = mcap::MAGIC.len() as u64;
    let damage = |record_offset: u64, error: String| Damage { record_offset, salvaged: 0, error };
    while let Some(event) = reader.next_event() {
        let (opcode, data) = match event {
            Ok(LinearReadEvent::ReadRequest(n)) => {
                let read = file.read(reader.insert(n)).map_err(io_err(path))?;
                reader.notify_read(read);
                continue;
            }
            Ok(LinearReadEvent::Record { opcode, data }) => (opcode, data),
            Err(McapError::BadMagic) => {
                return Ok(Some(damage(0, "the file does not start with the MCAP magic".into())))
            }
            Err(McapError::UnexpectedEof) => {
                let mut d = damage(offset, "the file ends in the middle of a record".into());
                d.salvaged = salvage_cut_chunk(path, offset, &mut linker, on_message)?;
                return Ok(Some(d));
            }
            Err(e) => return Ok(Some(damage(offset, e.to_string()))),
        };
        let record_len = 9 + data.len() as u64;
        let result = match mcap::parse_record(opcode, data) {
            Ok(Record::Chunk { header, data }) => {
                linker.chunk(header, &data, record_limit(file_len), on_message).map(|()| true)
            }
            Ok(record) => linker.record(record, on_message),
            Err(e) => Err(e.to_string()),
        };
        match result {
            Ok(true) => offset += record_len,
            Ok(false) => return Ok(None),
            Err(e) => return Ok(Some(damage(offset, e))),
        }
    }
    Ok(None)
}

/// Decodes what is left of a chunk record that starts at `offset` but runs past the end of the file.
/// Returns how many messages it recovered. Anything unreadable just ends the salvage: this is best
/// effort on top of the messages already read.
fn salvage_cut_chunk(
    path: &Path,
    offset: u64,
    linker: &mut Linker,
    on_message: &mut OnMessage<'_>,
) -> Result<u64, BagError> {
    let mut file = File::open(path).map_err(io_err(path))?;
    file.seek(SeekFrom::Start(offset)).map_err(io_err(path))?;
    let mut tail = Vec::new();
    file.take(record_limit(0) as u64).read_to_end(&mut tail).map_err(io_err(path))?;
    let Some(records) = cut_chunk_records(&tail) else {
        return Ok(0);
    };
    let mut count = 0u64;
    let mut counting = |id: u16, c: &ChannelInfo, t: u64, d: &[u8]| {
        count += 1;
        on_message(id, c, t, d)
    };
    // Stops at the first incomplete record, which is where the cut is.
    let _ = linker.records(&records, &mut counting);
    Ok(count)
}

/// The decompressed records of a truncated chunk record (`tail` starts at its opcode), as far as
/// they can be recovered.
fn cut_chunk_records(tail: &[u8]) -> Option<Vec<u8>> {
    fn take<'a>(buf: &mut &'a [u8], n: usize) -> Option<&'a [u8]> {
        if buf.len() < n {
            return None;
        }
        let (head, rest) = buf.split_at(n);
        *buf = rest;
        Some(head)
    }
    let mut buf = tail;
    if take(&mut buf, 1)? != [mcap::records::op::CHUNK] {
        return None;
    }
    // Record length, message start/end time, uncompressed size, uncompressed CRC.
    take(&mut buf, 8 + 8 + 8 + 8 + 4)?;
    let name_len = u32::from_le_bytes(take(&mut buf, 4)?.try_into().ok()?) as usize;
    let compression = std::str::from_utf8(take(&mut buf, name_len)?).ok()?.to_owned();
    take(&mut buf, 8)?; // compressed size
    match compression.as_str() {
        "" => Some(buf.to_vec()),
        name => decompress(name, buf, record_limit(tail.len() as u64), true).ok(),
    }
}

impl McapFile {
    pub(crate) fn open(path: &Path) -> Result<(Self, FileSummary), BagError> {
        let mut file = File::open(path).map_err(io_err(path))?;
        let file_len = file.metadata().map_err(io_err(path))?.len();
        // A file cut inside the magic is a (hopeless) truncated MCAP; anything else is not MCAP at all.
        let mut head = Vec::with_capacity(mcap::MAGIC.len());
        (&mut file).take(mcap::MAGIC.len() as u64).read_to_end(&mut head).map_err(io_err(path))?;
        if !mcap::MAGIC.starts_with(&head) {
            return Err(BagError::Corrupt {
                path: path.to_owned(),
                reason: "not an MCAP file (it does not start with the MCAP magic bytes)".into(),
            });
        }
        file.seek(SeekFrom::Start(0)).map_err(io_err(path))?;
        let summary_error = match read_summary(&mut file, file_len) {
            Ok(Some(summary)) if !summary.chunk_indexes.is_empty() && summary.stats.is_some() => {
                return Ok(Self::indexed(path, file_len, summary));
            }
            // A valid file without a summary or chunks (allowed by the MCAP spec): read it linearly.
            Ok(_) => None,
            Err(e) => Some(e),
        };
        let mut topics: BTreeMap<u16, FileTopic> = BTreeMap::new();
        let (mut start, mut end): (Option<i64>, Option<i64>) = (None, None);
        let mut count = 0u64;
        let damage = linear_pass(path, file_len, &mut |id, channel, log_time, _| {
            let t = log_time_ns(path, log_time)?;
            start = Some(start.map_or(t, |s| s.min(t)));
            end = Some(end.map_or(t, |e| e.max(t)));
            topics.entry(id).or_insert_with(|| channel.topic()).message_count += 1;
            count += 1;
            Ok(())
        })?;
        let mut warnings = Vec::new();
        let damaged = damage.is_some();
        match (damage, summary_error) {
            (Some(d), summary_error) => {
                let at = d.record_offset;
                let salvaged = match d.salvaged {
                    0 => String::new(),
                    n => format!(", {n} of them from the partly written chunk there"),
                };
                let summary = match summary_error {
                    Some(_) => "the file has no footer or summary (was the recorder killed?); ",
                    None => "",
                };
                warnings.push(BagWarning {
                    path: path.to_owned(),
                    byte_offset: Some(at),
                    message: format!(
                        "{summary}the record at byte {at} of {file_len} is unreadable ({}). Read the {count} \
                         complete messages before it{salvaged}; anything after is lost",
                        d.error
                    ),
                });
            }
            // The data section is whole but the footer at the end of the file is not: the recorder
            // stopped while finishing the file. Nothing is lost, only the index.
            (None, Some(e)) => warnings.push(BagWarning {
                path: path.to_owned(),
                byte_offset: Some(file_len),
                message: format!(
                    "the footer/summary that should end the file at byte {file_len} is unreadable ({e}); \
                     the data section is complete and all {count} messages were read linearly"
                ),
            }),
            (None, None) => {}
        }
        let summary =
            FileSummary { topics: merge_same_topic(topics.into_values()), start_ns: start, end_ns: end, warnings };
        Ok((Self { path: path.to_owned(), file_len, summary: None, damaged }, summary))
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
        (Self { path: path.to_owned(), file_len, summary: Some(Arc::new(summary)), damaged: false }, file_summary)
    }

    pub(crate) fn source(&self, wanted: &HashMap<String, usize>) -> Result<Box<dyn MessageSource>, BagError> {
        match &self.summary {
            Some(summary) => {
                let options = IndexedReaderOptions::new()
                    .include_topics(wanted.keys().cloned())
                    .with_record_length_limit(record_limit(self.file_len));
                let reader = IndexedReader::new_with_options(summary, options)
                    .map_err(mcap_err(&self.path, "reading the chunk indexes"))?;
                let channel_topic =
                    summary.channels.iter().filter_map(|(id, c)| wanted.get(&c.topic).map(|&ix| (*id, ix))).collect();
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
                let damage = linear_pass(&self.path, self.file_len, &mut |_, channel, log_time, data| {
                    if let Some(&topic) = wanted.get(&channel.topic) {
                        messages.push(FileMessage {
                            topic,
                            log_time_ns: log_time_ns(&self.path, log_time)?,
                            data: data.to_vec(),
                        });
                    }
                    Ok(())
                })?;
                messages.sort_by_key(|m| m.log_time_ns);
                let trailing_error = match damage {
                    // Already reported by `warnings()` when the bag was opened.
                    Some(_) if self.damaged => None,
                    Some(d) => Some(BagError::Corrupt {
                        path: self.path.clone(),
                        reason: format!("the record at byte {} is unreadable ({})", d.record_offset, d.error),
                    }),
                    None => None,
                };
                Ok(Box::new(VecSource { messages: messages.into_iter(), trailing_error }))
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
