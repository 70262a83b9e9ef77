//! rosbag2's `sqlite3` storage: one `.db3` per split with `topics` and `messages` tables.
//!
//! Both layouts are read: Humble (schema without `message_definitions`, topics without
//! `type_description_hash`) and Jazzy and later. Only the columns common to both are queried.

use std::collections::{HashMap, VecDeque};
use std::path::{Path, PathBuf};

use rusqlite::{Connection, OpenFlags};

use super::error::{BagError, BagWarning};
use super::{FileMessage, FileSummary, FileTopic, MessageSource};

/// Rows fetched per query while streaming. Big enough that the per-query cost vanishes, small enough
/// that a paused replay holds little memory.
const PAGE_ROWS: usize = 512;

pub(crate) struct SqliteFile {
    path: PathBuf,
    /// `topics.id` → topic name.
    topic_names: HashMap<i64, String>,
}

/// Opens `path` strictly read-only: `immutable=1` tells SQLite the file cannot change, so it takes no
/// locks and never creates `-journal`/`-wal`/`-shm` files next to the bag.
fn connect(path: &Path) -> Result<Connection, BagError> {
    let uri = format!("file:{}?mode=ro&immutable=1", uri_escape(path));
    let flags = OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_URI | OpenFlags::SQLITE_OPEN_NO_MUTEX;
    Connection::open_with_flags(uri, flags).map_err(|source| BagError::Sqlite {
        path: path.to_owned(),
        context: "opening the database".into(),
        source,
    })
}

/// Percent-encodes everything but unreserved characters and `/`, as SQLite's URI filenames require
/// (a `?` or `#` or `%` in a directory name would otherwise be misread).
fn uri_escape(path: &Path) -> String {
    let raw = path.as_os_str().as_encoded_bytes();
    let mut out = String::with_capacity(raw.len());
    for &b in raw {
        if b.is_ascii_alphanumeric() || matches!(b, b'/' | b'-' | b'_' | b'.' | b'~') {
            out.push(b as char);
        } else {
            out.push_str(&format!("%{b:02X}"));
        }
    }
    out
}

fn sql_err<'a>(path: &'a Path, context: &str) -> impl FnOnce(rusqlite::Error) -> BagError + 'a {
    let context = context.to_owned();
    move |source| BagError::Sqlite { path: path.to_owned(), context, source }
}

impl SqliteFile {
    /// Opens the file and reads its topic table, per-topic counts and time span. Corrupt files fail
    /// here rather than halfway through a replay.
    pub(crate) fn open(path: &Path) -> Result<(Self, FileSummary), BagError> {
        let conn = connect(path)?;
        let mut warnings = Vec::new();
        let wal = PathBuf::from(format!("{}-wal", path.display()));
        if wal.exists() {
            warnings.push(BagWarning {
                path: path.to_owned(),
                byte_offset: None,
                message: format!(
                    "a write-ahead log `{}` lies next to the database; messages only in it are not read \
                     (the reader never writes to a bag: checkpoint a copy with `sqlite3 COPY 'PRAGMA wal_checkpoint'` to include them)",
                    wal.display()
                ),
            });
        }
        let mut topics = Vec::new();
        let mut topic_names = HashMap::new();
        {
            let mut stmt = conn
                .prepare("SELECT id, name, type, serialization_format, offered_qos_profiles FROM topics ORDER BY id")
                .map_err(sql_err(path, "reading the topics table"))?;
            let rows = stmt
                .query_map([], |r| {
                    Ok((
                        r.get::<_, i64>(0)?,
                        r.get::<_, String>(1)?,
                        r.get::<_, String>(2)?,
                        r.get::<_, String>(3)?,
                        r.get::<_, Option<String>>(4)?,
                    ))
                })
                .map_err(sql_err(path, "reading the topics table"))?;
            for row in rows {
                let (id, name, type_name, fmt, qos) = row.map_err(sql_err(path, "reading the topics table"))?;
                topic_names.insert(id, name.clone());
                topics.push((
                    id,
                    FileTopic {
                        name,
                        type_name,
                        serialization_format: fmt,
                        offered_qos: qos.unwrap_or_default(),
                        message_count: 0,
                    },
                ));
            }
        }
        let ctx = "counting messages";
        let mut stmt = conn
            .prepare("SELECT topic_id, COUNT(*), MIN(timestamp), MAX(timestamp) FROM messages GROUP BY topic_id")
            .map_err(sql_err(path, ctx))?;
        let mut rows = stmt.query([]).map_err(sql_err(path, ctx))?;
        let (mut start, mut end): (Option<i64>, Option<i64>) = (None, None);
        while let Some(r) = rows.next().map_err(sql_err(path, ctx))? {
            let id: i64 = r.get(0).map_err(sql_err(path, ctx))?;
            let count: i64 = r.get(1).map_err(sql_err(path, ctx))?;
            let lo: i64 = r.get(2).map_err(sql_err(path, ctx))?;
            let hi: i64 = r.get(3).map_err(sql_err(path, ctx))?;
            let Some((_, topic)) = topics.iter_mut().find(|(tid, _)| *tid == id) else {
                return Err(BagError::Corrupt {
                    path: path.to_owned(),
                    reason: format!("{count} messages reference topic_id {id}, which the topics table lacks"),
                });
            };
            topic.message_count = u64::try_from(count).unwrap_or(0);
            start = Some(start.map_or(lo, |s| s.min(lo)));
            end = Some(end.map_or(hi, |e| e.max(hi)));
        }
        let has_index: bool = conn
            .query_row(
                "SELECT EXISTS(SELECT 1 FROM sqlite_master WHERE type = 'index' AND tbl_name = 'messages' AND sql LIKE '%timestamp%')",
                [],
                |r| r.get(0),
            )
            .map_err(sql_err(path, "inspecting the schema"))?;
        if !has_index {
            warnings.push(BagWarning {
                path: path.to_owned(),
                byte_offset: None,
                message: "the messages table has no timestamp index; reading in time order will be slow".into(),
            });
        }
        let summary = FileSummary {
            topics: topics.into_iter().map(|(_, t)| t).collect(),
            start_ns: start,
            end_ns: end,
            warnings,
        };
        Ok((Self { path: path.to_owned(), topic_names }, summary))
    }

    /// A log-time-ordered stream of this file's messages on the topics in `wanted` (topic name → bag
    /// topic index).
    pub(crate) fn source(&self, wanted: &HashMap<String, usize>) -> Result<Box<dyn MessageSource>, BagError> {
        let conn = connect(&self.path)?;
        let mut ids: Vec<(i64, usize)> =
            self.topic_names.iter().filter_map(|(id, name)| wanted.get(name).map(|&ix| (*id, ix))).collect();
        ids.sort_unstable();
        let filter = if ids.len() == self.topic_names.len() {
            String::new()
        } else {
            let list: Vec<String> = ids.iter().map(|(id, _)| id.to_string()).collect();
            format!("AND topic_id IN ({})", list.join(","))
        };
        // Keyset paging on (timestamp, id): the timestamp index stores rowids, so each page is an index
        // range scan and the whole read stays linear in the file size.
        let sql = format!(
            "SELECT id, topic_id, timestamp, data FROM messages \
             WHERE (timestamp, id) > (?1, ?2) {filter} \
             ORDER BY timestamp, id LIMIT {PAGE_ROWS}"
        );
        Ok(Box::new(SqliteSource {
            path: self.path.clone(),
            conn,
            sql,
            topic_index: ids.into_iter().collect(),
            cursor: (i64::MIN, i64::MIN),
            page: VecDeque::new(),
            exhausted: ids_is_empty_guard(&self.topic_names, wanted),
        }))
    }
}

/// True when nothing in this file is wanted, so the source need not query at all.
fn ids_is_empty_guard(names: &HashMap<i64, String>, wanted: &HashMap<String, usize>) -> bool {
    !names.values().any(|n| wanted.contains_key(n))
}

struct SqliteSource {
    path: PathBuf,
    conn: Connection,
    sql: String,
    topic_index: HashMap<i64, usize>,
    /// (timestamp, id) of the last row fetched.
    cursor: (i64, i64),
    page: VecDeque<FileMessage>,
    exhausted: bool,
}

impl SqliteSource {
    fn fetch_page(&mut self) -> Result<(), BagError> {
        let ctx = "reading messages";
        let mut stmt = self.conn.prepare_cached(&self.sql).map_err(sql_err(&self.path, ctx))?;
        let mut rows = stmt.query(rusqlite::params![self.cursor.0, self.cursor.1]).map_err(sql_err(&self.path, ctx))?;
        let mut n = 0;
        while let Some(r) = rows.next().map_err(sql_err(&self.path, ctx))? {
            n += 1;
            let id: i64 = r.get(0).map_err(sql_err(&self.path, ctx))?;
            let topic_id: i64 = r.get(1).map_err(sql_err(&self.path, ctx))?;
            let ts: i64 = r.get(2).map_err(sql_err(&self.path, ctx))?;
            let data: Vec<u8> = r.get(3).map_err(sql_err(&self.path, &format!("reading message row id {id}")))?;
            self.cursor = (ts, id);
            let Some(&topic) = self.topic_index.get(&topic_id) else {
                return Err(BagError::Corrupt {
                    path: self.path.clone(),
                    reason: format!("message row id {id} references unknown topic_id {topic_id}"),
                });
            };
            self.page.push_back(FileMessage { topic, log_time_ns: ts, data });
        }
        if n < PAGE_ROWS {
            self.exhausted = true;
        }
        Ok(())
    }
}

impl MessageSource for SqliteSource {
    fn next_message(&mut self) -> Option<Result<FileMessage, BagError>> {
        if self.page.is_empty() && !self.exhausted {
            if let Err(e) = self.fetch_page() {
                self.exhausted = true;
                self.page.clear();
                return Some(Err(e));
            }
        }
        self.page.pop_front().map(Ok)
    }
}
