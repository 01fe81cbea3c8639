//! Reading MCAP logs: a streaming reader (every message in file order) and an indexed
//! reader (some topics, optionally a log-time range, through the summary's chunk
//! indexes, chunks decoded in parallel). Nothing of a file is trusted before
//! [`Layout::scan`](crate::io::structure::Layout::scan) has checked its records, lengths,
//! CRCs and indexes; each chunk's size and CRC are checked where it is decompressed, and a
//! message on a channel id no channel record declares is damage. Decode errors name the
//! file, topic, log time and field.
//!
//! A reader opens a file under a [`ReadPolicy`]: [`Strict`](ReadPolicy::Strict) (what
//! `reconstruct`, `calibrate` and `evaluate` use) refuses a damaged or cut-short file
//! with an error that names the byte and the cause; [`IntactPart`](ReadPolicy::IntactPart)
//! (what `info` uses, and the others when asked) reads as far as the file is intact,
//! skips a chunk that fails its checks, and says so in [`LogFile::take_findings`] and the
//! stream report.

use std::collections::{BTreeSet, HashMap};
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use crate::error::{Error, Result};
use crate::io::messages::WireMessage;
use crate::io::metadata::Record;
use crate::io::structure::{self, Chunk, End, Layout, MAGIC, MessageRecord, RawRecord};
use crate::model::time::Timestamp;

/// A decoded message with its MCAP times.
#[derive(Clone, Debug, PartialEq)]
pub struct Stamped<M> {
    /// The time of the sample the message holds.
    pub log_time: Timestamp,
    /// When it was published (for star-camera solutions: when the solution arrived).
    pub publish_time: Timestamp,
    pub message: M,
}

/// One message as read, before decoding.
pub struct RawMessage<'a> {
    pub channel: &'a mcap::Channel<'static>,
    pub sequence: u32,
    pub log_time: Timestamp,
    pub publish_time: Timestamp,
    pub data: &'a [u8],
    /// The byte offset of the top-level record that holds it: its chunk, or the message
    /// record itself outside chunks (what orders it among metadata records and
    /// attachments, [`crate::io::copy`]).
    pub record_offset: u64,
}

impl RawMessage<'_> {
    /// The channel's topic.
    pub fn topic(&self) -> &str {
        &self.channel.topic
    }

    /// The channel's schema name (empty when it has none).
    pub fn schema_name(&self) -> &str {
        self.channel
            .schema
            .as_ref()
            .map(|s| s.name.as_str())
            .unwrap_or("")
    }
}

/// How much of a damaged file a reader uses.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ReadPolicy {
    /// Any damage, and a file cut short, is an error.
    #[default]
    Strict,
    /// Read as far as the file is intact: a cut-short file to its last complete record,
    /// a damaged one to the damage (or, when only the summary is damaged, all of its data
    /// section), skipping a chunk that fails its checks; each finding reported.
    IntactPart,
}

impl ReadPolicy {
    /// The policy of a command's `--salvage` flag: the intact part when set, else strict.
    pub fn salvage_if(salvage: bool) -> Self {
        if salvage {
            ReadPolicy::IntactPart
        } else {
            ReadPolicy::Strict
        }
    }
}

/// How a streaming read ended.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StreamReport {
    /// Messages read.
    pub messages: u64,
    /// The last log time read (in file order).
    pub last_log_time: Option<Timestamp>,
    /// What was wrong with the file and what was left out (only under
    /// [`ReadPolicy::IntactPart`]; under `Strict` any of it is an error).
    pub findings: Vec<String>,
}

/// The schemas and channels a stream has met so far, by id, and how it reads.
#[derive(Default)]
struct Declared {
    policy: ReadPolicy,
    schemas: HashMap<u16, Arc<mcap::Schema<'static>>>,
    channels: HashMap<u16, Arc<mcap::Channel<'static>>>,
    /// Messages on undeclared channel ids: (count, first log time) by id.
    unknown: HashMap<u16, (u64, u64)>,
}

/// Which topic, if any, each channel id of a read is for: a table by id (looked up for
/// every message, so not hashed).
struct Wanted {
    /// 0: no channel has the id; 1: a channel not asked for; k + 2: topic k.
    by_id: Vec<u16>,
    /// Whether a channel of any of the topics exists.
    any: bool,
}

impl Wanted {
    fn new(summary: &mcap::Summary, topics: &[&str]) -> Wanted {
        let mut by_id = vec![0u16; usize::from(u16::MAX) + 1];
        let mut any = false;
        for c in summary.channels.values() {
            let topic = topics.iter().position(|t| *t == c.topic);
            any |= topic.is_some();
            // Topic lists are short (a box and its cameras): the index fits.
            by_id[usize::from(c.id)] = topic.map_or(1, |k| (k + 2) as u16);
        }
        Wanted { by_id, any }
    }

    /// `None`: no channel has `id`; `Some(None)`: one not asked for; `Some(Some(k))`:
    /// topic k.
    fn get(&self, id: u16) -> Option<Option<usize>> {
        match self.by_id[usize::from(id)] {
            0 => None,
            1 => Some(None),
            k => Some(Some(usize::from(k) - 2)),
        }
    }
}

/// One chunk's messages per topic, `None` when it was left out.
type ChunkLists<T> = Option<Vec<Vec<Stamped<T>>>>;

/// An MCAP log opened for reading (memory-mapped), its structure checked.
pub struct LogFile {
    path: PathBuf,
    map: memmap2::Mmap,
    layout: Layout,
    policy: ReadPolicy,
    /// The layout's chunks by their offset.
    chunk_at: HashMap<u64, usize>,
    /// Findings of the reads so far (chunks skipped under `IntactPart`).
    findings: Mutex<Vec<String>>,
}

/// A one-line summary of what is wrong with a file that is not a readable MCAP.
fn check_magic(path: &Path, bytes: &[u8]) -> Result<()> {
    if bytes.len() < MAGIC.len() {
        return Err(Error::NotMcap {
            path: path.to_path_buf(),
            reason: format!("{} bytes long, shorter than the MCAP magic", bytes.len()),
        });
    }
    if &bytes[..MAGIC.len()] != MAGIC {
        return Err(Error::NotMcap {
            path: path.to_path_buf(),
            reason: "it does not start with the MCAP magic bytes".into(),
        });
    }
    Ok(())
}

impl LogFile {
    /// Opens `path` under [`ReadPolicy::Strict`]: a damaged or cut-short file is an error.
    pub fn open(path: &Path) -> Result<Self> {
        Self::open_with(path, ReadPolicy::Strict)
    }

    /// Opens `path` under `policy`.
    pub fn open_with(path: &Path, policy: ReadPolicy) -> Result<Self> {
        let file = File::open(path).map_err(|e| Error::io(path, e))?;
        let meta = file.metadata().map_err(|e| Error::io(path, e))?;
        if meta.is_dir() {
            return Err(Error::NotMcap {
                path: path.to_path_buf(),
                reason: "it is a directory".into(),
            });
        }
        // SAFETY: the map is read-only and private to this process; gyrostar never
        // writes a file it is reading (the writer refuses its inputs and writes to a
        // `.partial` file it renames). A file changed underneath by another program is
        // not safe to read this way: bytes rewritten in place can yield garbage (which
        // the structure and CRC checks reject with an error), and a file truncated
        // underneath makes the access past its new end raise SIGBUS, which kills the
        // process. Reading a log while another program still writes or cuts it is not
        // supported.
        let map = unsafe { memmap2::Mmap::map(&file) }.map_err(|e| Error::io(path, e))?;
        check_magic(path, &map)?;
        let layout = Layout::scan(&map);
        let chunk_at = layout
            .chunks
            .iter()
            .enumerate()
            .map(|(i, c)| (c.offset, i))
            .collect();
        let log = LogFile {
            path: path.to_path_buf(),
            map,
            layout,
            policy,
            chunk_at,
            findings: Mutex::new(Vec::new()),
        };
        if policy == ReadPolicy::Strict {
            log.refuse_damage()?;
        }
        Ok(log)
    }

    /// Under `Strict`: the error for a file that is not complete and intact.
    fn refuse_damage(&self) -> Result<()> {
        match &self.layout.end {
            End::Complete => Ok(()),
            End::CutShort { at, reason } => {
                // How much is readable: the intact part read once, to say so.
                let (messages, last) = self.intact_extent();
                let last = match last {
                    Some(t) => format!("last complete message at {t}"),
                    None => "no complete message".into(),
                };
                Err(Error::CutShort {
                    path: self.path.clone(),
                    offset: *at,
                    size: self.map.len() as u64,
                    reason: format!(
                        "{reason}; {last}; {messages} messages readable (reading the intact part must be asked for: --salvage)"
                    ),
                })
            }
            End::Damaged { at, reason } => {
                // A data-section CRC names no chunk: find the one that fails its own.
                let located = self.layout.chunks.iter().find_map(|chunk| {
                    let mut buffer = Vec::new();
                    structure::chunk_records(
                        &self.map,
                        chunk,
                        &mut buffer,
                        self.layout.data_crc_failed,
                    )
                    .err()
                    .map(|e| {
                        (
                            chunk.offset,
                            format!("{reason}: the chunk at byte {}: {e}", chunk.offset),
                        )
                    })
                });
                let (offset, reason) = match located {
                    Some(found) if reason.contains("data section") => found,
                    _ => (*at, reason.clone()),
                };
                Err(Error::Damaged {
                    path: self.path.clone(),
                    offset,
                    reason,
                })
            }
        }
    }

    /// The messages of the intact part and the last one's log time.
    fn intact_extent(&self) -> (u64, Option<Timestamp>) {
        let mut messages = 0u64;
        let mut last = None;
        let _ = self.stream(ReadPolicy::IntactPart, &mut |m| {
            messages += 1;
            last = Some(m.log_time);
            Ok(())
        });
        (messages, last)
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The file's bytes.
    pub fn bytes(&self) -> &[u8] {
        &self.map
    }

    /// The checked record structure.
    pub fn layout(&self) -> &Layout {
        &self.layout
    }

    /// The policy the file was opened under.
    pub fn policy(&self) -> ReadPolicy {
        self.policy
    }

    /// Whether the file ends properly and every structural check passed.
    pub fn is_complete(&self) -> bool {
        self.layout.end == End::Complete
    }

    /// What is wrong with the file's structure, if anything (how it ends), as a sentence
    /// naming the file.
    pub fn damage(&self) -> Option<String> {
        let size = self.map.len();
        match &self.layout.end {
            End::Complete => None,
            End::CutShort { at, reason } => Some(format!(
                "{}: cut short at byte {at} of {size}: {reason}",
                self.path.display()
            )),
            End::Damaged { at, reason } => Some(format!(
                "{}: damaged at byte {at} of {size}: {reason}",
                self.path.display()
            )),
        }
    }

    /// What the reads so far left out (under [`ReadPolicy::IntactPart`]), each once, and
    /// not told yet: each call hands over the findings since the last.
    pub fn take_findings(&self) -> Vec<String> {
        self.findings
            .lock()
            .map(|mut f| std::mem::take(&mut *f))
            .unwrap_or_default()
    }

    /// Keeps a finding (once).
    fn note(&self, finding: String) {
        if let Ok(mut f) = self.findings.lock()
            && !f.contains(&finding)
        {
            f.push(finding);
        }
    }

    /// The summary section, when the file has one and every check passed.
    pub fn summary(&self) -> Option<&mcap::Summary> {
        self.layout
            .summary
            .as_ref()
            .filter(|_| self.layout.end == End::Complete)
    }

    /// The summary when it indexes chunks.
    fn indexed(&self) -> Option<&mcap::Summary> {
        self.summary().filter(|s| !s.chunk_indexes.is_empty())
    }

    /// Streams every message in file order into `visit`. Under `Strict` any damage is an
    /// error; under `IntactPart` the read goes as far as the file is intact and the
    /// report's findings say what was left out.
    pub fn for_each_message<F>(&self, mut visit: F) -> Result<StreamReport>
    where
        F: FnMut(RawMessage<'_>) -> Result<()>,
    {
        self.stream(self.policy, &mut visit)
    }

    fn stream(
        &self,
        policy: ReadPolicy,
        visit: &mut dyn FnMut(RawMessage<'_>) -> Result<()>,
    ) -> Result<StreamReport> {
        let mut report = StreamReport::default();
        if let Some(damage) = self.damage() {
            report.findings.push(damage);
        }
        let mut declared = Declared {
            policy,
            ..Declared::default()
        };
        // A sound summary names the channels even where the data section is damaged.
        if let Some(summary) = &self.layout.summary {
            declared
                .schemas
                .extend(summary.schemas.iter().map(|(k, v)| (*k, v.clone())));
            declared
                .channels
                .extend(summary.channels.iter().map(|(k, v)| (*k, v.clone())));
        }
        let mut buffer = Vec::new();
        let mut unverified = 0u64;
        let bytes: &[u8] = &self.map;
        let limit = self.layout.data_end as usize;
        let mut pos = MAGIC.len();
        // Every record before `data_end` passed the structure scan.
        while let Ok(Some(record)) = structure::record_at(bytes, pos, limit) {
            pos = record.end() as usize;
            let record_offset = record.offset;
            let mut take = |offset: String, opcode: u8, body: &[u8]| -> Result<()> {
                let at = (offset.as_str(), record_offset);
                self.take_streamed(at, opcode, body, &mut declared, &mut report, visit)
            };
            if record.opcode == mcap::records::op::CHUNK {
                let Some(&i) = self.chunk_at.get(&record.offset) else {
                    continue;
                };
                let chunk = &self.layout.chunks[i];
                let records = match structure::chunk_records(
                    bytes,
                    chunk,
                    &mut buffer,
                    self.layout.data_crc_failed,
                ) {
                    Ok(records) => records,
                    Err(e) => {
                        let what = format!("the chunk at byte {}: {e}", chunk.offset);
                        match policy {
                            ReadPolicy::Strict => {
                                return Err(self.damaged_at(chunk.offset, e));
                            }
                            ReadPolicy::IntactPart => {
                                report.findings.push(format!(
                                    "{}: {what}; its messages ({} to {}) are left out",
                                    self.path.display(),
                                    Timestamp::from_nanos(chunk.message_start_time),
                                    Timestamp::from_nanos(chunk.message_end_time)
                                ));
                                continue;
                            }
                        }
                    }
                };
                let inner = structure::for_each_inner(records, |r| {
                    take(
                        format!("byte {} of the chunk at byte {}", r.offset, chunk.offset),
                        r.opcode,
                        r.body,
                    )
                    .map_err(|e| e.to_string())
                });
                if let Err(e) = inner {
                    match policy {
                        ReadPolicy::Strict => {
                            return Err(self.damaged_at(chunk.offset, e));
                        }
                        ReadPolicy::IntactPart => report.findings.push(format!(
                            "{}: the chunk at byte {}: {e}; the rest of it is left out",
                            self.path.display(),
                            chunk.offset
                        )),
                    }
                }
            } else if matches!(
                record.opcode,
                mcap::records::op::SCHEMA | mcap::records::op::CHANNEL | mcap::records::op::MESSAGE
            ) {
                // Outside chunks only the data-section CRC vouches for a record.
                if self.layout.data_crc_failed {
                    unverified += 1;
                    continue;
                }
                take(
                    format!("byte {}", record.offset),
                    record.opcode,
                    record.body,
                )?;
            }
        }
        if unverified > 0 {
            report.findings.push(format!(
                "{}: {unverified} records outside chunks are left out: the data section fails its CRC and they have none of their own",
                self.path.display()
            ));
        }
        let mut unknown: Vec<_> = declared.unknown.into_iter().collect();
        unknown.sort_unstable();
        for (id, (count, first)) in unknown {
            let what = format!(
                "{}: {count} message(s) on channel id {id}, which no channel record declares (the first at log time {}); left out",
                self.path.display(),
                Timestamp::from_nanos(first)
            );
            report.findings.push(what);
        }
        Ok(report)
    }

    /// One schema, channel or message record of a stream; `(at, record_offset)`: where
    /// it is, in words, and the offset of the top-level record holding it.
    fn take_streamed(
        &self,
        (at, record_offset): (&str, u64),
        opcode: u8,
        body: &[u8],
        declared: &mut Declared,
        report: &mut StreamReport,
        visit: &mut dyn FnMut(RawMessage<'_>) -> Result<()>,
    ) -> Result<()> {
        use mcap::records::{Record as R, op};
        let raw = RawRecord {
            offset: 0,
            opcode,
            body,
        };
        let bad = |what: String| Error::Damaged {
            path: self.path.clone(),
            offset: 0,
            reason: format!("{at}: {what}"),
        };
        match opcode {
            op::SCHEMA => {
                if let Ok(R::Schema { header, data }) = structure::parse(&raw) {
                    declared
                        .schemas
                        .insert(header.id, structure::schema_of(header, data));
                } else {
                    return Err(bad("a schema record does not parse".into()));
                }
            }
            op::CHANNEL => {
                let Ok(R::Channel(c)) = structure::parse(&raw) else {
                    return Err(bad("a channel record does not parse".into()));
                };
                let schema = match c.schema_id {
                    0 => None,
                    id => Some(declared.schemas.get(&id).cloned().ok_or_else(|| {
                        bad(format!(
                            "channel `{}` names schema {id}, not declared before it",
                            c.topic
                        ))
                    })?),
                };
                declared
                    .channels
                    .insert(c.id, structure::channel_of(c, schema));
            }
            op::MESSAGE => {
                let Some(m) = MessageRecord::parse(body) else {
                    return Err(bad(format!("a message record of {} bytes", body.len())));
                };
                let Some(channel) = declared.channels.get(&m.channel_id) else {
                    if declared.policy == ReadPolicy::Strict {
                        return Err(bad(format!(
                            "a message at log time {} is on channel id {}, which no channel record declares",
                            Timestamp::from_nanos(m.log_time),
                            m.channel_id
                        )));
                    }
                    let entry = declared
                        .unknown
                        .entry(m.channel_id)
                        .or_insert((0, m.log_time));
                    entry.0 += 1;
                    return Ok(());
                };
                let log_time = Timestamp::from_nanos(m.log_time);
                visit(RawMessage {
                    channel,
                    sequence: m.sequence,
                    log_time,
                    publish_time: Timestamp::from_nanos(m.publish_time),
                    data: m.data,
                    record_offset,
                })?;
                report.messages += 1;
                report.last_log_time = Some(log_time);
            }
            _ => {}
        }
        Ok(())
    }

    fn damaged_at(&self, chunk: u64, reason: String) -> Error {
        Error::Damaged {
            path: self.path.clone(),
            offset: chunk,
            reason: format!("the chunk at byte {chunk}: {reason}"),
        }
    }

    /// The topics present (from the summary, or by scanning a file without one).
    pub fn topics(&self) -> Result<BTreeSet<String>> {
        if let Some(summary) = &self.layout.summary {
            return Ok(summary.channels.values().map(|c| c.topic.clone()).collect());
        }
        let mut topics = BTreeSet::new();
        self.for_each_message(|m| {
            topics.insert(m.topic().to_string());
            Ok(())
        })?;
        Ok(topics)
    }

    /// The log's topics, each of `asked` checked to be one of them: the topics asked for
    /// (`--topics`) that the log lacks are an error naming them all and listing the log's.
    pub fn require_topics(&self, asked: &[String]) -> Result<BTreeSet<String>> {
        let present = self.topics()?;
        let missing: Vec<&str> = asked
            .iter()
            .filter(|t| !present.contains(*t))
            .map(String::as_str)
            .collect();
        if missing.is_empty() {
            return Ok(present);
        }
        let names: Vec<&str> = present.iter().map(String::as_str).collect();
        Err(Error::MissingTopic {
            path: self.path.clone(),
            topic: missing.join(", "),
            hint: format!(
                "--topics asked for it; the log's topics: {}",
                if names.is_empty() {
                    "none".to_string()
                } else {
                    names.join(", ")
                }
            ),
        })
    }

    /// Reads every message of `topic`, optionally within `[start, end]` of log time,
    /// decoded as `M`, in log-time order. Uses the chunk indexes when the file has them.
    pub fn read_topic<M: WireMessage>(
        &self,
        topic: &str,
        range: Option<(Timestamp, Timestamp)>,
    ) -> Result<Vec<Stamped<M>>> {
        let full = (Timestamp::from_nanos(0), Timestamp::from_nanos(u64::MAX));
        let path = &self.path;
        if let Some(mut lists) =
            self.read_topics_parallel(&[topic], range.unwrap_or(full), |_, t, data| {
                decode::<M>(path, topic, t, data)
            })?
        {
            return Ok(lists.pop().unwrap_or_default());
        }
        let in_range = |t: Timestamp| range.is_none_or(|(a, b)| t >= a && t <= b);
        let mut out = Vec::new();
        let report = self.for_each_message(|m| {
            if m.topic() == topic && in_range(m.log_time) {
                let message = decode::<M>(&self.path, topic, m.log_time, m.data)?;
                out.push(Stamped {
                    log_time: m.log_time,
                    publish_time: m.publish_time,
                    message,
                });
            }
            Ok(())
        })?;
        // The damage itself is the file's (`damage`); what the read left out is noted.
        let damage = self.damage();
        for finding in report.findings {
            if Some(&finding) != damage.as_ref() {
                self.note(finding);
            }
        }
        out.sort_by_key(|s| s.log_time);
        Ok(out)
    }

    /// Reads every message of `topics` with a log time in `[start, end]` (both included),
    /// decoded by `decode(topic_index, log_time, data)`, through the chunk indexes: the
    /// chunks that overlap the range and hold one of the topics are decompressed and
    /// decoded in parallel (rayon; chunks are independent), each chunk once however many
    /// of the topics it holds. Returns one list per topic, in log-time order — the same
    /// messages, in the same order, as [`read_topic`](Self::read_topic) with that range.
    ///
    /// `Ok(None)` when the file has no chunk index: the caller then streams it. The mapped
    /// pages of each chunk are released once it is decoded, so the resident memory of a
    /// long read does not grow with the file.
    pub fn read_topics_parallel<T, F>(
        &self,
        topics: &[&str],
        range: (Timestamp, Timestamp),
        decode: F,
    ) -> Result<Option<Vec<Vec<Stamped<T>>>>>
    where
        T: Send,
        F: Fn(usize, Timestamp, &[u8]) -> Result<T> + Sync,
    {
        use rayon::prelude::*;
        let Some(summary) = self.indexed() else {
            return Ok(None);
        };
        let wanted = Wanted::new(summary, topics);
        let (start, end) = (range.0.as_nanos(), range.1.as_nanos());
        let mut chunks: Vec<&Chunk> = Vec::new();
        for index in &summary.chunk_indexes {
            let overlaps = index.message_end_time >= start && index.message_start_time <= end;
            // Without message indexes a chunk cannot say what it holds: read it.
            let holds = index.message_index_offsets.is_empty()
                || index
                    .message_index_offsets
                    .keys()
                    .any(|&id| matches!(wanted.get(id), Some(Some(_))));
            if overlaps && holds {
                let i = self.chunk_at[&index.chunk_start_offset];
                chunks.push(&self.layout.chunks[i]);
            }
        }
        if !wanted.any {
            return Ok(Some(topics.iter().map(|_| Vec::new()).collect()));
        }
        let per_chunk: Vec<Result<ChunkLists<T>>> = chunks
            .par_iter()
            .map(|chunk| self.decode_chunk(chunk, topics.len(), &wanted, (start, end), &decode))
            .collect();
        let mut out: Vec<Vec<Stamped<T>>> = topics.iter().map(|_| Vec::new()).collect();
        for chunk in per_chunk {
            let Some(lists) = chunk? else { continue };
            for (all, mut part) in out.iter_mut().zip(lists) {
                all.append(&mut part);
            }
        }
        for list in &mut out {
            if !list.is_sorted_by_key(|s| s.log_time) {
                list.sort_by_key(|s| s.log_time);
            }
        }
        Ok(Some(out))
    }

    /// Decompresses one chunk and decodes its messages of the `wanted` channels within
    /// `[start, end]`; see [`read_topics_parallel`](Self::read_topics_parallel). `None`:
    /// the chunk failed its checks and the policy is `IntactPart` (noted in findings).
    fn decode_chunk<T, F>(
        &self,
        chunk: &Chunk,
        topic_count: usize,
        wanted: &Wanted,
        (start, end): (u64, u64),
        decode: &F,
    ) -> Result<ChunkLists<T>>
    where
        F: Fn(usize, Timestamp, &[u8]) -> Result<T>,
    {
        thread_local! {
            static BUFFER: std::cell::RefCell<Vec<u8>> = const { std::cell::RefCell::new(Vec::new()) };
        }
        let mut out: Vec<Vec<Stamped<T>>> = (0..topic_count).map(|_| Vec::new()).collect();
        // A damaged chunk is a `String` error; a decode error passes through as it is.
        let mut decoded: Option<Error> = None;
        let checked = BUFFER.with_borrow_mut(|buffer| -> std::result::Result<(), String> {
            let records =
                structure::chunk_records(&self.map, chunk, buffer, self.layout.data_crc_failed)?;
            structure::for_each_inner(records, |record| {
                if record.opcode != mcap::records::op::MESSAGE {
                    return Ok(()); // schemas, channels: the summary has them
                }
                let m = MessageRecord::parse(record.body).ok_or_else(|| {
                    format!(
                        "byte {} of its records: a message record of {} bytes",
                        record.offset,
                        record.body.len()
                    )
                })?;
                let Some(topic) = wanted.get(m.channel_id) else {
                    return Err(format!(
                        "byte {} of its records: a message at log time {} is on channel id {}, which no channel record declares",
                        record.offset,
                        Timestamp::from_nanos(m.log_time),
                        m.channel_id
                    ));
                };
                if m.log_time < chunk.message_start_time || m.log_time > chunk.message_end_time {
                    return Err(format!(
                        "byte {} of its records: a message at log time {} is outside the chunk's {} to {}",
                        record.offset,
                        Timestamp::from_nanos(m.log_time),
                        Timestamp::from_nanos(chunk.message_start_time),
                        Timestamp::from_nanos(chunk.message_end_time)
                    ));
                }
                let Some(topic) = topic else { return Ok(()) };
                if m.log_time < start || m.log_time > end || decoded.is_some() {
                    return Ok(());
                }
                let log_time = Timestamp::from_nanos(m.log_time);
                match decode(topic, log_time, m.data) {
                    Ok(message) => out[topic].push(Stamped {
                        log_time,
                        publish_time: Timestamp::from_nanos(m.publish_time),
                        message,
                    }),
                    Err(e) => decoded = Some(e),
                }
                Ok(())
            })
        });
        // The chunk is decoded: give its mapped pages back (they are read again from the
        // page cache if anything needs them).
        // SAFETY: the map is read-only; MADV_DONTNEED on it only drops this process's view
        // of the pages, which a later access faults in again from the unchanged file.
        let _ = unsafe {
            self.map.unchecked_advise_range(
                memmap2::UncheckedAdvice::DontNeed,
                chunk.data.start,
                chunk.data.len(),
            )
        };
        match checked {
            Err(reason) => match self.policy {
                ReadPolicy::Strict => Err(self.damaged_at(chunk.offset, reason)),
                ReadPolicy::IntactPart => {
                    self.note(format!(
                        "{}: the chunk at byte {}: {reason}; its messages ({} to {}) are left out",
                        self.path.display(),
                        chunk.offset,
                        Timestamp::from_nanos(chunk.message_start_time),
                        Timestamp::from_nanos(chunk.message_end_time)
                    ));
                    Ok(None)
                }
            },
            Ok(()) => match decoded {
                Some(e) => Err(e),
                None => Ok(Some(out)),
            },
        }
    }

    /// The first and last log time of `topic`'s chunks, from the summary (`None` for a
    /// file without one, or without the topic). The bounds of the chunks that hold the
    /// topic, so they may be a little wider than its own messages.
    pub fn topic_time_bounds(&self, topic: &str) -> Option<(Timestamp, Timestamp)> {
        let summary = self.summary()?;
        let ids: Vec<u16> = summary
            .channels
            .values()
            .filter(|c| c.topic == topic)
            .map(|c| c.id)
            .collect();
        let mut bounds: Option<(u64, u64)> = None;
        for index in &summary.chunk_indexes {
            if ids
                .iter()
                .any(|id| index.message_index_offsets.contains_key(id))
            {
                let (a, b) = (index.message_start_time, index.message_end_time);
                bounds = Some(bounds.map_or((a, b), |(x, y)| (x.min(a), y.max(b))));
            }
        }
        bounds.map(|(a, b)| (Timestamp::from_nanos(a), Timestamp::from_nanos(b)))
    }

    /// Like [`read_topic`](Self::read_topic), but a missing topic is an error that says so.
    pub fn require_topic<M: WireMessage>(
        &self,
        topic: &str,
        hint: &str,
    ) -> Result<Vec<Stamped<M>>> {
        if !self.topics()?.contains(topic) {
            return Err(Error::MissingTopic {
                path: self.path.clone(),
                topic: topic.to_string(),
                hint: hint.to_string(),
            });
        }
        self.read_topic(topic, None)
    }

    /// Every metadata record of the data section (as far as it is intact), in file order.
    /// None when the data-section CRC fails: metadata records have no CRC of their own,
    /// so any of them may be the damaged part (a finding says so).
    pub fn metadata_records(&self) -> Result<Vec<(String, Record)>> {
        if self.layout.data_crc_failed {
            self.note_unverified("metadata", self.layout.metadata.iter().map(|m| &m.name));
            return Ok(Vec::new());
        }
        Ok(self
            .layout
            .metadata
            .iter()
            .map(|m| (m.name.clone(), m.metadata.clone()))
            .collect())
    }

    /// Notes the records outside chunks that a failed data-section CRC leaves unverified.
    fn note_unverified<'a>(&self, what: &str, names: impl Iterator<Item = &'a String>) {
        let names: Vec<&str> = names.map(String::as_str).collect();
        if !names.is_empty() {
            self.note(format!(
                "{}: its {what} records ({}) are not used: the data section fails its CRC and they have none of their own",
                self.path.display(),
                names.join(", ")
            ));
        }
    }

    /// The metadata record `name` (the last one, if written more than once).
    pub fn metadata(&self, name: &str) -> Result<Option<Record>> {
        Ok(self
            .metadata_records()?
            .into_iter()
            .rev()
            .find(|(n, _)| n == name)
            .map(|(_, r)| r))
    }

    /// `(name, media type, size in bytes)` of every attachment.
    pub fn attachments(&self) -> Result<Vec<(String, String, u64)>> {
        if self.layout.data_crc_failed {
            self.note_unverified(
                "attachment",
                self.layout.attachments.iter().map(|a| &a.name),
            );
            return Ok(Vec::new());
        }
        Ok(self
            .layout
            .attachments
            .iter()
            .map(|a| (a.name.clone(), a.media_type.clone(), a.bytes))
            .collect())
    }
}

/// Decodes one JSON message as `M`; the error names the file, topic, log time and the
/// field path where decoding failed.
pub fn decode<M: WireMessage>(
    path: &Path,
    topic: &str,
    log_time: Timestamp,
    data: &[u8],
) -> Result<M> {
    // The fast path; only a message that fails is decoded again to find the field.
    if let Ok(message) = serde_json::from_slice(data) {
        return Ok(message);
    }
    let mut deserializer = serde_json::Deserializer::from_slice(data);
    serde_path_to_error::deserialize(&mut deserializer).map_err(|e| {
        let field = e.path().to_string();
        Error::Decode {
            path: path.to_path_buf(),
            topic: topic.to_string(),
            log_time,
            field: if field == "." {
                "(message)".into()
            } else {
                field
            },
            reason: e.into_inner().to_string(),
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::messages::{GyroRatesMsg, StarCameraSolutionMsg};
    use crate::io::writer::{LogWriter, Provenance, WriterOptions};

    /// A log of two interleaved topics over many small chunks, as the simulator writes.
    fn interleaved_log(dir: &Path) -> PathBuf {
        let path = dir.join("two.mcap");
        let options = WriterOptions {
            chunk_size_bytes: 4096,
            ..WriterOptions::default()
        };
        let mut log =
            LogWriter::create_with(&path, &[], Provenance::default(), options).expect("create");
        let mut gyro = log.channel::<GyroRatesMsg>("/gyro/A").expect("channel");
        let mut solution = log
            .channel::<StarCameraSolutionMsg>("/star_camera/0/solution")
            .expect("channel");
        for k in 0..5000u64 {
            let t = Timestamp::from_nanos(1_000_000_000 + k * 9_984_026);
            let rate = [
                k as f64 * 1e-7,
                -(k as f64).sqrt() * 1e-6,
                0.1 / (k + 1) as f64,
            ];
            log.write(&mut gyro, t, t, &GyroRatesMsg { rate_rad_s: rate })
                .expect("write");
            if k % 37 == 5 {
                let m = StarCameraSolutionMsg {
                    ra_rad: k as f64 * 1e-3,
                    sigma_ra_rad: 1e-5,
                    ..StarCameraSolutionMsg::default()
                };
                let arrived = Timestamp::from_nanos(t.as_nanos() + 500_000_000);
                log.write(&mut solution, t, arrived, &m).expect("write");
            }
        }
        log.finish().expect("finish");
        path
    }

    #[test]
    fn the_parallel_read_equals_one_indexed_read_per_topic() {
        let dir = tempfile::tempdir().expect("tempdir");
        let log = LogFile::open(&interleaved_log(dir.path())).expect("open");
        assert!(log.summary().is_some_and(|s| s.chunk_indexes.len() > 20));
        let topics = ["/gyro/A", "/star_camera/0/solution", "/not/there"];
        let t = |k: u64| Timestamp::from_nanos(1_000_000_000 + k * 9_984_026);
        let ranges = [
            (Timestamp::from_nanos(0), Timestamp::from_nanos(u64::MAX)),
            // bounds exactly on messages (both included), inside chunks
            (t(5), t(4005)),
            (t(1234), t(1234)),
            (t(4999), Timestamp::from_nanos(u64::MAX)),
            (Timestamp::from_nanos(0), Timestamp::from_nanos(1)),
        ];
        for range in ranges {
            let read = log
                .read_topics_parallel(&topics, range, |i, t, data| {
                    Ok(match i {
                        0 => (
                            Some(decode::<GyroRatesMsg>(&log.path, topics[i], t, data)?),
                            None,
                        ),
                        _ => (
                            None,
                            Some(decode::<StarCameraSolutionMsg>(
                                &log.path, topics[i], t, data,
                            )?),
                        ),
                    })
                })
                .expect("read")
                .expect("indexed");
            let gyro: Vec<Stamped<GyroRatesMsg>> =
                log.read_topic("/gyro/A", Some(range)).expect("read");
            let solutions: Vec<Stamped<StarCameraSolutionMsg>> = log
                .read_topic("/star_camera/0/solution", Some(range))
                .expect("read");
            let strip = |s: &Stamped<(Option<GyroRatesMsg>, Option<StarCameraSolutionMsg>)>| {
                (s.log_time, s.publish_time, s.message.0, s.message.1)
            };
            let expected_gyro: Vec<_> = gyro
                .iter()
                .map(|s| (s.log_time, s.publish_time, Some(s.message), None))
                .collect();
            let expected_solutions: Vec<_> = solutions
                .iter()
                .map(|s| (s.log_time, s.publish_time, None, Some(s.message)))
                .collect();
            assert_eq!(read[0].iter().map(strip).collect::<Vec<_>>(), expected_gyro);
            assert_eq!(
                read[1].iter().map(strip).collect::<Vec<_>>(),
                expected_solutions
            );
            assert!(read[2].is_empty());
        }
        // The ranges above are not trivially empty or full.
        let some = log
            .read_topic::<GyroRatesMsg>("/gyro/A", Some(ranges[1]))
            .expect("read");
        assert_eq!(some.len(), 4001);
    }

    #[test]
    fn a_damaged_chunk_is_an_error_naming_the_file_and_chunk_or_left_out_when_asked() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = interleaved_log(dir.path());
        let mut bytes = std::fs::read(&path).expect("read");
        let (chunk, offset, gyro_in_chunk) = {
            let log = LogFile::open(&path).expect("open");
            let index = &log.summary().expect("summary").chunk_indexes[3];
            let range = (
                Timestamp::from_nanos(index.message_start_time),
                Timestamp::from_nanos(index.message_end_time),
            );
            let gyro = log
                .read_topic::<GyroRatesMsg>("/gyro/A", Some(range))
                .expect("read");
            (
                index.chunk_start_offset,
                index.compressed_data_offset().expect("offset") as usize,
                gyro.len(),
            )
        };
        for b in &mut bytes[offset..offset + 64] {
            *b = !*b;
        }
        let damaged = dir.path().join("damaged.mcap");
        std::fs::write(&damaged, &bytes).expect("write");
        let err = LogFile::open(&damaged)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(
            err.contains("damaged.mcap") && err.contains(&format!("the chunk at byte {chunk}")),
            "{err}"
        );
        // Asked for the intact part: every chunk but the damaged one, and a finding.
        let log = LogFile::open_with(&damaged, ReadPolicy::IntactPart).expect("open");
        let all: Vec<Stamped<GyroRatesMsg>> = log.read_topic("/gyro/A", None).expect("read");
        assert_eq!(all.len(), 5000 - gyro_in_chunk);
        let report = log.for_each_message(|_| Ok(())).expect("stream");
        assert!(
            report.findings.iter().any(
                |f| f.contains(&format!("the chunk at byte {chunk}")) && f.contains("left out")
            ),
            "{:?}",
            report.findings
        );
    }
}
