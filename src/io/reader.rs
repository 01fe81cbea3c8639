//! Reading MCAP logs: a streaming reader (every message in file order, tolerant of a
//! truncated file, which is read as far as it is intact) and an indexed reader (one topic,
//! optionally a log-time range, through the summary's chunk indexes). Decode errors name
//! the file, topic, log time and field.

use std::collections::BTreeSet;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use mcap::read::Options;
use mcap::sans_io::indexed_reader::{IndexedReadEvent, IndexedReader, IndexedReaderOptions};

use crate::error::{Error, Result};
use crate::io::messages::WireMessage;
use crate::io::metadata::Record;
use crate::model::time::Timestamp;

const MAGIC: &[u8] = b"\x89MCAP0\r\n";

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
    pub log_time: Timestamp,
    pub publish_time: Timestamp,
    pub data: &'a [u8],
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

/// How a streaming read ended.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StreamReport {
    /// Messages read.
    pub messages: u64,
    /// Set when the file is truncated or damaged: how far it was read.
    pub truncated: Option<String>,
}

/// An MCAP log opened for reading (memory-mapped).
pub struct LogFile {
    path: PathBuf,
    map: memmap2::Mmap,
    summary: Option<mcap::Summary>,
    complete: bool,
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
    /// Opens `path`. A file without a readable summary (truncated, or written by a
    /// streaming writer) opens too: [`LogFile::is_complete`] says which.
    pub fn open(path: &Path) -> Result<Self> {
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
        // the MCAP parser and the CRC checks reject with an error), and a file truncated
        // underneath makes the access past its new end raise SIGBUS, which kills the
        // process. Reading a log while another program still writes or cuts it is not
        // supported.
        let map = unsafe { memmap2::Mmap::map(&file) }.map_err(|e| Error::io(path, e))?;
        check_magic(path, &map)?;
        let complete = map.len() >= 2 * MAGIC.len() && &map[map.len() - MAGIC.len()..] == MAGIC;
        let summary = if complete {
            mcap::Summary::read(&map).map_err(|e| Error::mcap(path, "reading the summary", e))?
        } else {
            None
        };
        Ok(LogFile {
            path: path.to_path_buf(),
            map,
            summary,
            complete,
        })
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The file's bytes.
    pub fn bytes(&self) -> &[u8] {
        &self.map
    }

    /// Whether the file ends properly (footer and end magic).
    pub fn is_complete(&self) -> bool {
        self.complete
    }

    /// The summary section, when the file has one.
    pub fn summary(&self) -> Option<&mcap::Summary> {
        self.summary.as_ref()
    }

    /// Streams every message in file order into `visit`. On a truncated file, reads as
    /// far as it is intact and says how far in the report; on a complete file any damage
    /// (a bad CRC, a bad record) is an error.
    pub fn for_each_message<F>(&self, mut visit: F) -> Result<StreamReport>
    where
        F: FnMut(RawMessage<'_>) -> Result<()>,
    {
        let mut options = enumset_options();
        if !self.complete {
            options |= Options::IgnoreEndMagic;
        }
        let stream = mcap::MessageStream::new_with_options(&self.map, options)
            .map_err(|e| Error::mcap(&self.path, "starting to read", e))?;
        let mut report = StreamReport::default();
        let mut last_time: Option<Timestamp> = None;
        for item in stream {
            match item {
                Ok(message) => {
                    let log_time = Timestamp::from_nanos(message.log_time);
                    let channel: Arc<mcap::Channel<'static>> = message.channel.clone();
                    visit(RawMessage {
                        channel: &channel,
                        log_time,
                        publish_time: Timestamp::from_nanos(message.publish_time),
                        data: &message.data,
                    })?;
                    report.messages += 1;
                    last_time = Some(log_time);
                }
                Err(e) if !self.complete => {
                    let upto = match last_time {
                        Some(t) => format!("up to log time {t}"),
                        None => "no messages".to_string(),
                    };
                    report.truncated = Some(format!(
                        "{}: truncated or damaged ({e}); read {} messages, {upto}",
                        self.path.display(),
                        report.messages
                    ));
                    break;
                }
                Err(e) => return Err(Error::mcap(&self.path, "reading messages", e)),
            }
        }
        if !self.complete && report.truncated.is_none() {
            report.truncated = Some(format!(
                "{}: the file has no footer (truncated, or still being written); read {} messages",
                self.path.display(),
                report.messages
            ));
        }
        Ok(report)
    }

    /// The topics present (from the summary, or by scanning a file without one).
    pub fn topics(&self) -> Result<BTreeSet<String>> {
        if let Some(summary) = &self.summary {
            return Ok(summary.channels.values().map(|c| c.topic.clone()).collect());
        }
        let mut topics = BTreeSet::new();
        self.for_each_message(|m| {
            topics.insert(m.topic().to_string());
            Ok(())
        })?;
        Ok(topics)
    }

    /// Reads every message of `topic`, optionally within `[start, end]` of log time,
    /// decoded as `M`, in log-time order. Uses the chunk indexes when the file has them.
    pub fn read_topic<M: WireMessage>(
        &self,
        topic: &str,
        range: Option<(Timestamp, Timestamp)>,
    ) -> Result<Vec<Stamped<M>>> {
        let in_range = |t: Timestamp| range.is_none_or(|(a, b)| t >= a && t <= b);
        let mut out = Vec::new();
        let indexed = self
            .summary
            .as_ref()
            .filter(|s| !s.chunk_indexes.is_empty());
        if let Some(summary) = indexed {
            let mut options = IndexedReaderOptions::new().include_topics([topic.to_string()]);
            if let Some((start, end)) = range {
                options = options
                    .starting_at(start.as_nanos())
                    .ending_at(end.as_nanos());
            }
            let mut reader = IndexedReader::new_with_options(summary, options)
                .map_err(|e| Error::mcap(&self.path, format!("indexing {topic}"), e))?;
            while let Some(event) = reader.next_event() {
                let event =
                    event.map_err(|e| Error::mcap(&self.path, format!("reading {topic}"), e))?;
                match event {
                    IndexedReadEvent::ReadChunkRequest { offset, length } => {
                        let start = usize::try_from(offset).unwrap_or(usize::MAX);
                        let end = start.saturating_add(length);
                        let Some(bytes) = self.map.get(start..end) else {
                            return Err(Error::NotMcap {
                                path: self.path.clone(),
                                reason: format!(
                                    "a chunk index points past the end of the file (offset {offset})"
                                ),
                            });
                        };
                        reader
                            .insert_chunk_record_data(offset, bytes)
                            .map_err(|e| {
                                Error::mcap(&self.path, format!("chunk at offset {offset}"), e)
                            })?;
                    }
                    IndexedReadEvent::Message { header, data } => {
                        let log_time = Timestamp::from_nanos(header.log_time);
                        let message = decode::<M>(&self.path, topic, log_time, data)?;
                        out.push(Stamped {
                            log_time,
                            publish_time: Timestamp::from_nanos(header.publish_time),
                            message,
                        });
                    }
                }
            }
        } else {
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
            if let Some(warning) = report.truncated {
                eprintln!("warning: {warning}");
            }
            out.sort_by_key(|s| s.log_time);
        }
        Ok(out)
    }

    /// Reads every message of `topics` with a log time in `[start, end]` (both included),
    /// decoded by `decode(topic_index, log_time, data)`, through the chunk indexes: the
    /// chunks that overlap the range and hold one of the topics are decompressed and
    /// decoded in parallel (rayon; chunks are independent), each chunk once however many
    /// of the topics it holds. Returns one list per topic, in log-time order — the same
    /// messages, in the same order, as [`read_topic`](Self::read_topic) with that range.
    ///
    /// `Ok(None)` when the file has no chunk index, or a chunk uses a compression other
    /// than zstd or none: the caller then reads with `read_topic`. The mapped pages of
    /// each chunk are released once it is decoded, so the resident memory of a long read
    /// does not grow with the file.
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
        let Some(summary) = self
            .summary
            .as_ref()
            .filter(|s| !s.chunk_indexes.is_empty())
        else {
            return Ok(None);
        };
        // channel id -> topic index
        let wanted: Vec<(u16, usize)> = summary
            .channels
            .values()
            .filter_map(|c| topics.iter().position(|t| *t == c.topic).map(|i| (c.id, i)))
            .collect();
        let (start, end) = (range.0.as_nanos(), range.1.as_nanos());
        let chunks: Vec<&mcap::records::ChunkIndex> = summary
            .chunk_indexes
            .iter()
            .filter(|c| c.message_end_time >= start && c.message_start_time <= end)
            .filter(|c| {
                // Without message indexes a chunk cannot say what it holds: read it.
                c.message_index_offsets.is_empty()
                    || c.message_index_offsets
                        .keys()
                        .any(|id| wanted.iter().any(|(w, _)| w == id))
            })
            .collect();
        if wanted.is_empty() {
            return Ok(Some(topics.iter().map(|_| Vec::new()).collect()));
        }
        if chunks
            .iter()
            .any(|c| c.compression != "zstd" && !c.compression.is_empty())
        {
            return Ok(None);
        }
        let per_chunk: Vec<Result<Vec<Vec<Stamped<T>>>>> = chunks
            .par_iter()
            .map(|index| self.decode_chunk(index, topics.len(), &wanted, (start, end), &decode))
            .collect();
        let mut out: Vec<Vec<Stamped<T>>> = topics.iter().map(|_| Vec::new()).collect();
        for chunk in per_chunk {
            for (all, mut part) in out.iter_mut().zip(chunk?) {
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
    /// `[start, end]`; see [`read_topics_parallel`](Self::read_topics_parallel).
    fn decode_chunk<T, F>(
        &self,
        index: &mcap::records::ChunkIndex,
        topic_count: usize,
        wanted: &[(u16, usize)],
        (start, end): (u64, u64),
        decode: &F,
    ) -> Result<Vec<Vec<Stamped<T>>>>
    where
        F: Fn(usize, Timestamp, &[u8]) -> Result<T>,
    {
        thread_local! {
            static BUFFER: std::cell::RefCell<Vec<u8>> = const { std::cell::RefCell::new(Vec::new()) };
        }
        let offset = index.chunk_start_offset;
        let bad = |reason: String| Error::NotMcap {
            path: self.path.clone(),
            reason: format!("the chunk at offset {offset}: {reason}"),
        };
        let data_offset = index
            .compressed_data_offset()
            .map_err(|e| Error::mcap(&self.path, format!("chunk at offset {offset}"), e))?;
        let from = usize::try_from(data_offset).unwrap_or(usize::MAX);
        let to = from.saturating_add(usize::try_from(index.compressed_size).unwrap_or(usize::MAX));
        let Some(compressed) = self.map.get(from..to) else {
            return Err(bad("its index points past the end of the file".into()));
        };
        let uncompressed_size = usize::try_from(index.uncompressed_size)
            .ok()
            .filter(|&n| n <= 1 << 32)
            .ok_or_else(|| {
                bad(format!(
                    "{} bytes uncompressed is too large",
                    index.uncompressed_size
                ))
            })?;
        let mut out: Vec<Vec<Stamped<T>>> = (0..topic_count).map(|_| Vec::new()).collect();
        BUFFER.with_borrow_mut(|buffer| -> Result<()> {
            let records: &[u8] = if index.compression.is_empty() {
                compressed
            } else {
                buffer.clear();
                buffer.reserve(uncompressed_size);
                let n = zstd::bulk::Decompressor::new()
                    .and_then(|mut d| d.decompress_to_buffer(compressed, buffer))
                    .map_err(|e| bad(format!("zstd: {e}")))?;
                if n != uncompressed_size {
                    return Err(bad(format!(
                        "{n} bytes decompressed where the chunk says {uncompressed_size}"
                    )));
                }
                buffer
            };
            let mut pos = 0usize;
            while pos < records.len() {
                let Some(head) = records.get(pos..pos + 9) else {
                    return Err(bad(format!("a record cut short at byte {pos}")));
                };
                let opcode = head[0];
                let len = u64::from_le_bytes(head[1..9].try_into().unwrap_or_default());
                let body_start = pos + 9;
                let body_end = usize::try_from(len)
                    .ok()
                    .and_then(|l| body_start.checked_add(l))
                    .filter(|&e| e <= records.len())
                    .ok_or_else(|| bad(format!("a record at byte {pos} runs past the chunk")))?;
                let body = &records[body_start..body_end];
                pos = body_end;
                if opcode != 0x05 {
                    continue; // schemas, channels: the summary has them
                }
                if body.len() < 22 {
                    return Err(bad(format!("a message record of {} bytes", body.len())));
                }
                let le64 = |b: &[u8]| u64::from_le_bytes(b.try_into().unwrap_or_default());
                let channel = u16::from_le_bytes([body[0], body[1]]);
                let Some(&(_, topic)) = wanted.iter().find(|(id, _)| *id == channel) else {
                    continue;
                };
                let log_time = le64(&body[6..14]);
                if log_time < start || log_time > end {
                    continue;
                }
                let log_time = Timestamp::from_nanos(log_time);
                let message = decode(topic, log_time, &body[22..])?;
                out[topic].push(Stamped {
                    log_time,
                    publish_time: Timestamp::from_nanos(le64(&body[14..22])),
                    message,
                });
            }
            Ok(())
        })?;
        // The chunk is decoded: give its mapped pages back (they are read again from the
        // page cache if anything needs them).
        // SAFETY: the map is read-only; MADV_DONTNEED on it only drops this process's view
        // of the pages, which a later access faults in again from the unchanged file.
        let _ = unsafe {
            self.map
                .unchecked_advise_range(memmap2::UncheckedAdvice::DontNeed, from, to - from)
        };
        Ok(out)
    }

    /// The first and last log time of `topic`'s chunks, from the summary (`None` for a
    /// file without one, or without the topic). The bounds of the chunks that hold the
    /// topic, so they may be a little wider than its own messages.
    pub fn topic_time_bounds(&self, topic: &str) -> Option<(Timestamp, Timestamp)> {
        let summary = self.summary.as_ref()?;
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

    /// Every metadata record, in file order.
    pub fn metadata_records(&self) -> Result<Vec<(String, Record)>> {
        let mut out = Vec::new();
        if let Some(summary) = &self.summary
            && !summary.metadata_indexes.is_empty()
        {
            for index in &summary.metadata_indexes {
                let m = mcap::read::metadata(&self.map, index)
                    .map_err(|e| Error::mcap(&self.path, format!("metadata {}", index.name), e))?;
                out.push((m.name, m.metadata));
            }
            return Ok(out);
        }
        for_each_record(&self.map, !self.complete, |record| {
            if let mcap::records::Record::Metadata(m) = record {
                out.push((m.name, m.metadata));
            }
        })
        .map_err(|e| Error::mcap(&self.path, "scanning for metadata", e))?;
        Ok(out)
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
        if let Some(summary) = &self.summary
            && !summary.attachment_indexes.is_empty()
        {
            return Ok(summary
                .attachment_indexes
                .iter()
                .map(|a| (a.name.clone(), a.media_type.clone(), a.data_size))
                .collect());
        }
        let mut out = Vec::new();
        for_each_record(&self.map, !self.complete, |record| {
            if let mcap::records::Record::Attachment { header, data, .. } = record {
                out.push((header.name, header.media_type, data.len() as u64));
            }
        })
        .map_err(|e| Error::mcap(&self.path, "scanning for attachments", e))?;
        Ok(out)
    }
}

fn enumset_options() -> enumset::EnumSet<Options> {
    Options::ValidateChunkCrcs.into()
}

/// Visits the top-level records (metadata, attachments) in file order; on a truncated
/// file stops quietly at the first damaged record.
fn for_each_record<F>(bytes: &[u8], truncated: bool, mut visit: F) -> mcap::McapResult<()>
where
    F: FnMut(mcap::records::Record<'_>),
{
    let mut options = enumset::EnumSet::new();
    if truncated {
        options |= Options::IgnoreEndMagic;
    }
    for record in mcap::read::LinearReader::new_with_options(bytes, options)? {
        match record {
            Ok(r) => visit(r),
            Err(_) if truncated => break,
            Err(e) => return Err(e),
        }
    }
    Ok(())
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
    fn a_damaged_chunk_is_an_error_naming_the_file() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = interleaved_log(dir.path());
        let mut bytes = std::fs::read(&path).expect("read");
        let offset = {
            let log = LogFile::open(&path).expect("open");
            let index = &log.summary().expect("summary").chunk_indexes[3];
            index.compressed_data_offset().expect("offset") as usize
        };
        for b in &mut bytes[offset..offset + 64] {
            *b = !*b;
        }
        let damaged = dir.path().join("damaged.mcap");
        std::fs::write(&damaged, &bytes).expect("write");
        let log = LogFile::open(&damaged).expect("open");
        let range = (Timestamp::from_nanos(0), Timestamp::from_nanos(u64::MAX));
        let err = log
            .read_topics_parallel(&["/gyro/A"], range, |_, _, _| Ok(()))
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(
            err.contains("damaged.mcap") && err.contains("chunk at offset"),
            "{err}"
        );
    }
}
