//! The time audit of a log's channels: their log times in **file order**, which the
//! readers hide (they hand every topic over sorted by log time). A reader that sorts
//! repairs a message written late, but it also interleaves two stretches of flight when a
//! clock was set back, and propagates across time that never passed when a clock jumped
//! forward. This module tells the cases apart and refuses the ones no sort can repair.
//!
//! **How it reads.** For a log with chunk indexes, from the channel's message indexes
//! alone (16 bytes a message, nothing decompressed): each chunk's entries in the order of
//! their offsets, the chunks in the order of their offsets, so file order. A log without
//! them (truncated, or written by a streaming writer) is streamed once. The few sequence
//! numbers the rules need are read from the message records themselves.
//!
//! **The rules** (also in `docs/channels.md`, "Time"). For a sampled channel (the gyros):
//!
//! - (a) **Out of order.** A message whose log time is earlier than its predecessor's
//!   in file order opens a *disputed span*, from its time to the latest time before it.
//!   The messages of a span (with two sampling intervals either side) are split into the
//!   longest non-decreasing subsequence in file order, the *main stream*, and the rest,
//!   the *displaced* messages: one message late, or one early, is one displaced message.
//!   Displaced messages that fill holes of the main stream — each hole, once filled,
//!   still spaced at least 3/4 of the channel's sampling interval (the median interval)
//!   — or extend it at an end of the channel without a gap, are **out of order**:
//!   counted, re-sorted by the read, reported.
//! - (b) **Clock set back.** Displaced messages that crowd a hole (they cover time the
//!   main stream already covers: the stream went on from the earlier time) or lie beyond
//!   the main stream with a gap are a clock set back: [`Error::Time`] naming the file,
//!   topic, the log time where time goes back, by how much (the step plus one sampling
//!   interval: the clock's own set-back) and the message's position in file order.
//! - (c) **Duplicates.** A message at the same log time as another of its channel is a
//!   duplicate; the readers of `pipeline` use it once when its content is the same and
//!   refuse two different messages at one log time. The audit counts them.
//! - (d) **Forward steps.** A step forward larger than the filter's gap limit is a gap
//!   (the filter's own gap handling applies), unless the messages' MCAP sequence numbers
//!   say otherwise: when they increase across the step and the messages they leave
//!   missing (at the channel's interval) account for less than half of the step, and the
//!   rest is over the gap limit, the clock jumped forward: [`Error::Time`] with the time
//!   and size. Sequence numbers that do not increase (many writers leave them 0) are no
//!   evidence, and the step stays a gap.
//!
//! For an event channel (star-camera solutions) only the counts: out of order (the same
//! longest-subsequence count), duplicates, and, given the gyro channel's span, the
//! messages outside it ([`Audit::outside_gyro_span`]), which the filter does not use.
//!
//! Limits: a set-back that happens to land the rest of the stream exactly against one end
//! of the channel, with neither a gap nor an overlap, looks like a block of messages out
//! of order. Disputed spans holding more than [`MAX_EXAMINED`] messages are refused
//! rather than classified.

use std::path::Path;

use crate::error::{Error, Result};
use crate::io::LogFile;
use crate::io::structure;
use crate::model::time::Timestamp;

const MESSAGE_INDEX_OPCODE: u8 = mcap::records::op::MESSAGE_INDEX;
const MESSAGE_OPCODE: u8 = mcap::records::op::MESSAGE;
/// Opcode and length.
const RECORD_HEAD: usize = 9;
/// `(log_time, offset)`.
const INDEX_ENTRY: usize = 16;
/// Positive intervals sampled (from the start) for the channel's sampling interval.
const INTERVAL_SAMPLE: usize = 1 << 16;
/// Backward steps kept per disputed span (the first ones, for the report).
const STEPS_PER_SPAN: usize = 8;
/// The most messages examined around backward steps before the audit refuses the log.
pub const MAX_EXAMINED: usize = 1 << 22;
/// A hole of the main stream filled with displaced messages keeps at least this
/// fraction of the sampling interval between messages (rule a).
const MIN_FILLED_SPACING: f64 = 0.75;
/// Displaced messages beyond an end of the main stream extend it by at most this
/// many sampling intervals per message (rule a).
const MAX_EXTENSION_SPACING: f64 = 1.25;
/// A forward step is a clock jump when the missing sequence numbers explain less than
/// this fraction of it (rule d).
const MIN_EXPLAINED_FRACTION: f64 = 0.5;

/// What the audit found on one channel.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ChannelTime {
    /// The channel's topic.
    pub topic: String,
    /// Messages on it.
    pub messages: u64,
    /// Its earliest log time.
    pub first: Option<Timestamp>,
    /// Its latest log time.
    pub last: Option<Timestamp>,
    /// Messages out of log-time order in file order (rule a), which the read re-sorts.
    pub out_of_order: u64,
    /// Messages at the log time of another of the channel (rule c).
    pub duplicates: u64,
    /// The median interval between consecutive messages, s (sampled channels).
    pub interval_s: Option<f64>,
}

/// The audit of a flight's gyro channel and its event channels.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Audit {
    /// The gyro channel.
    pub gyro: ChannelTime,
    /// The event channels, in the order asked for.
    pub events: Vec<ChannelTime>,
    /// `(event channel, log time)` of every event message before the first gyro sample
    /// or after the last, in time order.
    pub outside_gyro_span: Vec<(usize, Timestamp)>,
}

/// Audits `gyro_topic` as a sampled channel (rules a–d, `gap_limit_s` the filter's gap
/// limit) and each of `event_topics` as an event channel. Refuses a clock set back or
/// jumped forward on the gyro channel; a topic not in the log audits as empty.
pub fn audit(
    log: &LogFile,
    gyro_topic: &str,
    event_topics: &[&str],
    gap_limit_s: f64,
) -> Result<Audit> {
    let gap_limit_ns = (gap_limit_s.max(0.0) * 1e9).round() as u64;
    let (gyro, events) = match Indexed::new(log) {
        Some(indexed) => {
            let gyro = audit_sampled(&indexed.channel(gyro_topic), gyro_topic, gap_limit_ns)?;
            let mut events = Vec::with_capacity(event_topics.len());
            for topic in event_topics {
                let mut times = Vec::new();
                indexed.channel(topic).visit(&mut |t, _| times.push(t))?;
                events.push(times);
            }
            (gyro, events)
        }
        None => {
            let mut topics = vec![gyro_topic];
            topics.extend_from_slice(event_topics);
            let mut streamed = stream(log, &topics)?;
            let gyro = Recorded {
                path: log.path(),
                messages: std::mem::take(&mut streamed[0]),
            };
            let gyro = audit_sampled(&gyro, gyro_topic, gap_limit_ns)?;
            let events = streamed
                .into_iter()
                .skip(1)
                .map(|m| m.into_iter().map(|(t, _)| t).collect())
                .collect();
            (gyro, events)
        }
    };
    let mut audit = Audit {
        gyro,
        ..Audit::default()
    };
    for (i, (topic, times)) in event_topics.iter().zip(events).enumerate() {
        if let (Some(first), Some(last)) = (audit.gyro.first, audit.gyro.last) {
            audit.outside_gyro_span.extend(
                times
                    .iter()
                    .filter(|&&t| t < first.as_nanos() || t > last.as_nanos())
                    .map(|&t| (i, Timestamp::from_nanos(t))),
            );
        }
        audit.events.push(event_channel(topic, &times));
    }
    audit.outside_gyro_span.sort_by_key(|&(i, t)| (t, i));
    Ok(audit)
}

/// The counts of an event channel from its log times in file order.
fn event_channel(topic: &str, times: &[u64]) -> ChannelTime {
    let main = longest_non_decreasing(times);
    let mut sorted = times.to_vec();
    sorted.sort_unstable();
    let unique =
        |t: u64| sorted.partition_point(|&s| s <= t) - sorted.partition_point(|&s| s < t) == 1;
    let out_of_order = times
        .iter()
        .zip(&main)
        .filter(|&(&t, &in_main)| !in_main && unique(t))
        .count();
    let distinct = count_distinct(&sorted);
    ChannelTime {
        topic: topic.to_string(),
        messages: times.len() as u64,
        first: sorted.first().map(|&t| Timestamp::from_nanos(t)),
        last: sorted.last().map(|&t| Timestamp::from_nanos(t)),
        out_of_order: out_of_order as u64,
        duplicates: (sorted.len() - distinct) as u64,
        interval_s: None,
    }
}

fn count_distinct(sorted: &[u64]) -> usize {
    if sorted.is_empty() {
        0
    } else {
        1 + sorted.windows(2).filter(|w| w[1] != w[0]).count()
    }
}

/// Where a message is, to read its sequence number when a rule needs it.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Locator {
    /// At `offset` in the uncompressed records of the file's `chunk`-th chunk (file order).
    Chunk { chunk: u32, offset: u64 },
    /// Already read.
    Sequence(u32),
}

/// A channel's messages in file order.
trait Source {
    /// The file.
    fn path(&self) -> &Path;
    /// Calls `visit(log_time_ns, locator)` for every message in file order.
    fn visit(&self, visit: &mut dyn FnMut(u64, Locator)) -> Result<()>;
    /// The sequence numbers at `locators` (`None` where they cannot be read).
    fn sequences(&self, locators: &[Locator]) -> Result<Vec<Option<u32>>>;
}

/// Messages already read: `(log_time_ns, sequence)` in file order.
struct Recorded<'a> {
    path: &'a Path,
    messages: Vec<(u64, u32)>,
}

impl Source for Recorded<'_> {
    fn path(&self) -> &Path {
        self.path
    }

    fn visit(&self, visit: &mut dyn FnMut(u64, Locator)) -> Result<()> {
        for &(t, sequence) in &self.messages {
            visit(t, Locator::Sequence(sequence));
        }
        Ok(())
    }

    fn sequences(&self, locators: &[Locator]) -> Result<Vec<Option<u32>>> {
        Ok(locators
            .iter()
            .map(|l| match l {
                Locator::Sequence(s) => Some(*s),
                Locator::Chunk { .. } => None,
            })
            .collect())
    }
}

/// Streams `topics`' `(log_time, sequence)` in file order from a log without indexes,
/// through the checked stream (as far as it is intact, when the log was opened for its
/// intact part: the reader's findings say what it left out).
fn stream(log: &LogFile, topics: &[&str]) -> Result<Vec<Vec<(u64, u32)>>> {
    let mut out: Vec<Vec<(u64, u32)>> = topics.iter().map(|_| Vec::new()).collect();
    log.for_each_message(|m| {
        if let Some(i) = topics.iter().position(|t| *t == m.topic()) {
            out[i].push((m.log_time.as_nanos(), m.sequence));
        }
        Ok(())
    })?;
    Ok(out)
}

/// A log's chunk and message indexes.
struct Indexed<'a> {
    log: &'a LogFile,
    /// In file order.
    chunks: Vec<&'a mcap::records::ChunkIndex>,
}

impl<'a> Indexed<'a> {
    /// `None` for a log without a summary, chunk indexes, or message indexes in a chunk.
    fn new(log: &'a LogFile) -> Option<Indexed<'a>> {
        let summary = log.summary()?;
        if summary.chunk_indexes.is_empty()
            || summary
                .chunk_indexes
                .iter()
                .any(|c| c.message_index_offsets.is_empty())
        {
            return None;
        }
        let mut chunks: Vec<_> = summary.chunk_indexes.iter().collect();
        chunks.sort_by_key(|c| c.chunk_start_offset);
        Some(Indexed { log, chunks })
    }

    fn channel(&self, topic: &str) -> IndexedChannel<'_> {
        let ids = self
            .log
            .summary()
            .map(|s| {
                s.channels
                    .values()
                    .filter(|c| c.topic == topic)
                    .map(|c| c.id)
                    .collect()
            })
            .unwrap_or_default();
        IndexedChannel { index: self, ids }
    }
}

/// One topic's messages through the message indexes.
struct IndexedChannel<'a> {
    index: &'a Indexed<'a>,
    ids: Vec<u16>,
}

impl IndexedChannel<'_> {
    fn damaged(&self, reason: String) -> Error {
        Error::NotMcap {
            path: self.index.log.path().to_path_buf(),
            reason,
        }
    }

    /// The entries of the message index record at `offset` for channel `id`, checked
    /// against the file's size before any length is trusted.
    fn entries(&self, offset: u64, id: u16) -> Result<&[u8]> {
        let bytes = self.index.log.bytes();
        let bad = |what: &str| self.damaged(format!("the message index at offset {offset} {what}"));
        let start = usize::try_from(offset)
            .ok()
            .filter(|&s| s < bytes.len())
            .ok_or_else(|| bad("is past the end of the file"))?;
        let record = structure::record_at(bytes, start, bytes.len())
            .ok()
            .flatten()
            .ok_or_else(|| bad("runs past the end of the file"))?;
        if record.opcode != MESSAGE_INDEX_OPCODE {
            return Err(bad(&format!(
                "is a record of opcode {:#04x}",
                record.opcode
            )));
        }
        let body = record.body;
        if body.len() < 6 || u16::from_le_bytes([body[0], body[1]]) != id {
            return Err(bad(&format!("is not channel {id}'s")));
        }
        let records = le_u32(&body[2..6]) as usize;
        body.get(6..6 + records)
            .filter(|r| r.len() % INDEX_ENTRY == 0)
            .ok_or_else(|| bad("has a records list longer than itself"))
    }
}

impl Source for IndexedChannel<'_> {
    fn path(&self) -> &Path {
        self.index.log.path()
    }

    fn visit(&self, visit: &mut dyn FnMut(u64, Locator)) -> Result<()> {
        // (offset in the chunk, log time) of one chunk's messages.
        let mut buffer: Vec<(u64, u64)> = Vec::new();
        for (chunk, index) in self.index.chunks.iter().enumerate() {
            let chunk_no = chunk as u32;
            // The common case, one channel whose entries are in file order already: no copy.
            if let [id] = self.ids[..]
                && let Some(&offset) = index.message_index_offsets.get(&id)
            {
                let entries = self.entries(offset, id)?;
                let in_order = entries
                    .chunks_exact(INDEX_ENTRY)
                    .map(|e| le_u64(&e[8..16]))
                    .is_sorted();
                if in_order {
                    for entry in entries.chunks_exact(INDEX_ENTRY) {
                        let at = Locator::Chunk {
                            chunk: chunk_no,
                            offset: le_u64(&entry[8..16]),
                        };
                        visit(le_u64(&entry[0..8]), at);
                    }
                    continue;
                }
            }
            buffer.clear();
            for &id in &self.ids {
                let Some(&offset) = index.message_index_offsets.get(&id) else {
                    continue;
                };
                for entry in self.entries(offset, id)?.chunks_exact(INDEX_ENTRY) {
                    buffer.push((le_u64(&entry[8..16]), le_u64(&entry[0..8])));
                }
            }
            if !buffer.is_sorted_by_key(|e| e.0) {
                buffer.sort_unstable_by_key(|e| e.0);
            }
            for &(offset, t) in &buffer {
                visit(
                    t,
                    Locator::Chunk {
                        chunk: chunk_no,
                        offset,
                    },
                );
            }
        }
        Ok(())
    }

    fn sequences(&self, locators: &[Locator]) -> Result<Vec<Option<u32>>> {
        let mut order: Vec<usize> = (0..locators.len()).collect();
        order.sort_by_key(|&i| match locators[i] {
            Locator::Chunk { chunk, offset } => (chunk, offset),
            Locator::Sequence(_) => (u32::MAX, 0),
        });
        let mut out = vec![None; locators.len()];
        let mut records: Option<(u32, Option<std::borrow::Cow<'_, [u8]>>)> = None;
        for i in order {
            let (chunk, offset) = match locators[i] {
                Locator::Chunk { chunk, offset } => (chunk, offset),
                Locator::Sequence(s) => {
                    out[i] = Some(s);
                    continue;
                }
            };
            if records.as_ref().is_none_or(|(c, _)| *c != chunk) {
                records = Some((chunk, self.chunk_records(chunk as usize)?));
            }
            let Some((_, Some(data))) = &records else {
                continue; // a compression this build cannot read: no evidence
            };
            out[i] = Some(self.sequence_at(data, chunk, offset)?);
        }
        Ok(out)
    }
}

impl IndexedChannel<'_> {
    /// The uncompressed records of the `chunk`-th chunk, checked as every read checks a
    /// chunk ([`structure::chunk_records`]: size, CRC); `None` for a compression other
    /// than zstd or none.
    fn chunk_records(&self, chunk: usize) -> Result<Option<std::borrow::Cow<'_, [u8]>>> {
        let Some(index) = self.index.chunks.get(chunk) else {
            return Ok(None);
        };
        let offset = index.chunk_start_offset;
        let log = self.index.log;
        let layout = log.layout();
        let Ok(found) = layout.chunks.binary_search_by_key(&offset, |c| c.offset) else {
            return Err(self.damaged(format!("no chunk starts at offset {offset}")));
        };
        let chunk = &layout.chunks[found];
        if !matches!(chunk.compression.as_str(), "" | "zstd") {
            return Ok(None);
        }
        let mut buffer = Vec::new();
        let records =
            structure::chunk_records(log.bytes(), chunk, &mut buffer, layout.data_crc_failed)
                .map_err(|reason| {
                    self.damaged(format!("the chunk at offset {offset}: {reason}"))
                })?;
        Ok(Some(std::borrow::Cow::Owned(records.to_vec())))
    }

    /// The sequence number of the message record at `offset` of a chunk's records.
    fn sequence_at(&self, records: &[u8], chunk: u32, offset: u64) -> Result<u32> {
        let start = usize::try_from(offset).unwrap_or(usize::MAX);
        let head = records.get(start..start.saturating_add(RECORD_HEAD + 6));
        match head {
            Some(h)
                if h[0] == MESSAGE_OPCODE
                    && le_u64(&h[1..9]) >= 22
                    && self.ids.contains(&u16::from_le_bytes([h[9], h[10]])) =>
            {
                Ok(le_u32(&h[11..15]))
            }
            _ => Err(self.damaged(format!(
                "the message index of the chunk at offset {} points at offset {offset} of its records, which holds no message of the channel",
                self.index
                    .chunks
                    .get(chunk as usize)
                    .map_or(0, |c| c.chunk_start_offset)
            ))),
        }
    }
}

fn le_u64(b: &[u8]) -> u64 {
    b.try_into().map(u64::from_le_bytes).unwrap_or_default()
}

fn le_u32(b: &[u8]) -> u32 {
    b.try_into().map(u32::from_le_bytes).unwrap_or_default()
}

/// A step between two messages consecutive in file order.
#[derive(Clone, Copy, Debug)]
struct Step {
    /// The later message's position in file order (0-based).
    position: u64,
    before_ns: u64,
    after_ns: u64,
    before: Locator,
    after: Locator,
}

/// A disputed span of log time (rule a) and the first backward steps that opened it.
#[derive(Clone, Debug)]
struct Span {
    lo_ns: u64,
    hi_ns: u64,
    steps: Vec<Step>,
}

/// The first pass over a sampled channel: counts, steps, and spans.
#[derive(Default)]
struct FirstPass {
    messages: u64,
    min_ns: u64,
    max_ns: u64,
    previous: Option<(u64, Locator)>,
    adjacent_equal: u64,
    /// Disjoint, in time order.
    spans: Vec<Span>,
    forward: Vec<Step>,
    intervals: Vec<u64>,
    gap_limit_ns: u64,
}

impl FirstPass {
    fn push(&mut self, t: u64, here: Locator) {
        if let Some((before_ns, before)) = self.previous {
            let step = Step {
                position: self.messages,
                before_ns,
                after_ns: t,
                before,
                after: here,
            };
            if t < before_ns {
                self.dispute(t, self.max_ns, step);
            } else if t == before_ns {
                self.adjacent_equal += 1;
            } else {
                if self.intervals.len() < INTERVAL_SAMPLE {
                    self.intervals.push(t - before_ns);
                }
                if t - before_ns > self.gap_limit_ns {
                    self.forward.push(step);
                }
            }
            self.min_ns = self.min_ns.min(t);
            self.max_ns = self.max_ns.max(t);
        } else {
            (self.min_ns, self.max_ns) = (t, t);
        }
        self.previous = Some((t, here));
        self.messages += 1;
    }

    /// Adds `[lo, hi]` to the disputed spans. `hi` is the running maximum, so the new
    /// span reaches at least as late as every span before: merging from the back keeps
    /// them disjoint and in order.
    fn dispute(&mut self, lo_ns: u64, hi_ns: u64, step: Step) {
        let mut span = Span {
            lo_ns,
            hi_ns,
            steps: vec![step],
        };
        while let Some(top) = self.spans.last()
            && top.hi_ns >= span.lo_ns
        {
            let Some(mut top) = self.spans.pop() else {
                break;
            };
            span.lo_ns = span.lo_ns.min(top.lo_ns);
            span.hi_ns = span.hi_ns.max(top.hi_ns);
            top.steps.append(&mut span.steps);
            top.steps.truncate(STEPS_PER_SPAN);
            span.steps = top.steps;
        }
        self.spans.push(span);
    }

    /// The median positive interval, ns; the mean over the channel if none was sampled.
    fn interval_ns(&mut self) -> Option<f64> {
        if !self.intervals.is_empty() {
            let middle = self.intervals.len() / 2;
            return Some(*self.intervals.select_nth_unstable(middle).1 as f64);
        }
        (self.messages > 1 && self.max_ns > self.min_ns)
            .then(|| (self.max_ns - self.min_ns) as f64 / (self.messages - 1) as f64)
    }
}

/// Audits a sampled channel (rules a–d).
fn audit_sampled(source: &dyn Source, topic: &str, gap_limit_ns: u64) -> Result<ChannelTime> {
    let mut pass = FirstPass {
        gap_limit_ns,
        ..FirstPass::default()
    };
    source.visit(&mut |t, at| pass.push(t, at))?;
    let interval_ns = pass.interval_ns();
    let mut out = ChannelTime {
        topic: topic.to_string(),
        messages: pass.messages,
        first: (pass.messages > 0).then(|| Timestamp::from_nanos(pass.min_ns)),
        last: (pass.messages > 0).then(|| Timestamp::from_nanos(pass.max_ns)),
        duplicates: pass.adjacent_equal,
        interval_s: interval_ns.map(|ns| ns * 1e-9),
        ..ChannelTime::default()
    };
    let fault = |step: &Step, reason: String| Error::Time {
        path: source.path().to_path_buf(),
        topic: topic.to_string(),
        log_time: Timestamp::from_nanos(step.before_ns),
        reason,
    };
    if let Some(interval_ns) = interval_ns {
        check_forward_steps(source, &pass.forward, interval_ns, gap_limit_ns, &fault)?;
        if !pass.spans.is_empty() {
            let windows = examine(source, &pass.spans, interval_ns, &fault)?;
            for window in &windows {
                let verdict = classify(&window.messages, interval_ns);
                if let Some(problem) = verdict.problem {
                    let step = window.steps.first().copied();
                    let Some(step) = step else { continue };
                    let back_s =
                        (step.before_ns - step.after_ns) as f64 * 1e-9 + interval_ns * 1e-9;
                    return Err(fault(
                        &step,
                        format!(
                            "time goes back {back_s:.1} s: message #{} of the channel in file order is at {}, after {}; {problem} — a clock set back, which re-sorting would turn into two stretches of flight interleaved (docs/channels.md, \"Time\")",
                            step.position + 1,
                            Timestamp::from_nanos(step.after_ns),
                            Timestamp::from_nanos(step.before_ns),
                        ),
                    ));
                }
                out.out_of_order += verdict.out_of_order;
                out.duplicates = out.duplicates - verdict.adjacent_equal.min(out.duplicates)
                    + verdict.duplicates;
            }
        }
    }
    Ok(out)
}

/// Rule d: refuses a forward step whose sequence numbers say the clock jumped.
fn check_forward_steps(
    source: &dyn Source,
    steps: &[Step],
    interval_ns: f64,
    gap_limit_ns: u64,
    fault: &dyn Fn(&Step, String) -> Error,
) -> Result<()> {
    if steps.is_empty() {
        return Ok(());
    }
    let locators: Vec<Locator> = steps.iter().flat_map(|s| [s.before, s.after]).collect();
    let sequences = source.sequences(&locators)?;
    for (step, pair) in steps.iter().zip(sequences.chunks_exact(2)) {
        let (Some(a), Some(b)) = (pair[0], pair[1]) else {
            continue;
        };
        if b <= a {
            continue; // not numbered (or restarted): no evidence
        }
        let step_ns = (step.after_ns - step.before_ns) as f64;
        let explained_ns = f64::from(b - a) * interval_ns;
        let jump_ns = step_ns - explained_ns;
        if jump_ns > gap_limit_ns as f64 && explained_ns < MIN_EXPLAINED_FRACTION * step_ns {
            let missing = match b - a - 1 {
                0 => "no message is missing".to_string(),
                n => format!(
                    "{n} messages are missing ({:.1} s at the channel's interval)",
                    (explained_ns - interval_ns) * 1e-9
                ),
            };
            return Err(fault(
                step,
                format!(
                    "the clock jumps forward {:.1} s: message #{} of the channel in file order is at {}, {:.1} s after the one before, but their sequence numbers ({a}, {b}) say {missing} — refusing to propagate across time that did not pass (docs/channels.md, \"Time\")",
                    jump_ns * 1e-9,
                    step.position + 1,
                    Timestamp::from_nanos(step.after_ns),
                    step_ns * 1e-9,
                ),
            ));
        }
    }
    Ok(())
}

/// The messages around disputed spans: the spans widened by two sampling intervals,
/// merged where they meet, each with its messages in file order.
struct Window {
    lo_ns: u64,
    hi_ns: u64,
    steps: Vec<Step>,
    /// `(position, log time)` in file order.
    messages: Vec<(u64, u64)>,
}

/// The second pass: the messages inside the windows around `spans`.
fn examine(
    source: &dyn Source,
    spans: &[Span],
    interval_ns: f64,
    fault: &dyn Fn(&Step, String) -> Error,
) -> Result<Vec<Window>> {
    let margin_ns = (2.0 * interval_ns).ceil() as u64;
    let mut windows: Vec<Window> = Vec::new();
    for span in spans {
        let lo_ns = span.lo_ns.saturating_sub(margin_ns);
        let hi_ns = span.hi_ns.saturating_add(margin_ns);
        match windows.last_mut() {
            Some(last) if last.hi_ns >= lo_ns => {
                last.hi_ns = last.hi_ns.max(hi_ns);
                last.steps.extend(span.steps.iter().copied());
            }
            _ => windows.push(Window {
                lo_ns,
                hi_ns,
                steps: span.steps.clone(),
                messages: Vec::new(),
            }),
        }
    }
    let mut position = 0u64;
    let mut examined = 0usize;
    let mut too_many = false;
    source.visit(&mut |t, _| {
        let w = windows.partition_point(|w| w.lo_ns <= t);
        if w > 0 && t <= windows[w - 1].hi_ns && !too_many {
            examined += 1;
            too_many = examined > MAX_EXAMINED;
            windows[w - 1].messages.push((position, t));
        }
        position += 1;
    })?;
    if too_many && let Some(step) = windows.first().and_then(|w| w.steps.first()) {
        return Err(fault(
            step,
            format!(
                "time goes back at message #{} of the channel in file order, over more than {MAX_EXAMINED} messages: too many to tell messages out of order from a clock set back",
                step.position + 1
            ),
        ));
    }
    Ok(windows)
}

/// What the messages of one window are.
#[derive(Debug, Default, PartialEq)]
struct Verdict {
    /// Displaced messages that fit (rule a).
    out_of_order: u64,
    /// Messages at the time of another (rule c).
    duplicates: u64,
    /// Of those, the ones right after their twin in file order (counted by the first pass).
    adjacent_equal: u64,
    /// Why the displaced messages are a clock set back (rule b).
    problem: Option<String>,
}

/// Rules a–c on one window's `(position, log time)` in file order.
fn classify(messages: &[(u64, u64)], interval_ns: f64) -> Verdict {
    let times: Vec<u64> = messages.iter().map(|m| m.1).collect();
    let main = longest_non_decreasing(&times);
    let mut sorted = times.clone();
    sorted.sort_unstable();
    let count_at =
        |t: u64| sorted.partition_point(|&s| s <= t) - sorted.partition_point(|&s| s < t);
    let mut verdict = Verdict {
        duplicates: (sorted.len() - count_distinct(&sorted)) as u64,
        adjacent_equal: messages
            .windows(2)
            .filter(|w| w[1].0 == w[0].0 + 1 && w[1].1 == w[0].1)
            .count() as u64,
        ..Verdict::default()
    };
    let mut main_times: Vec<u64> = times
        .iter()
        .zip(&main)
        .filter(|(_, in_main)| **in_main)
        .map(|(&t, _)| t)
        .collect();
    main_times.dedup();
    // Displaced messages alone at their time (the others are duplicates), by the hole of
    // the main stream they fall in: 0 before it, main_times.len() after it.
    let mut displaced: Vec<(usize, u64)> = times
        .iter()
        .zip(&main)
        .filter(|&(&t, &in_main)| !in_main && count_at(t) == 1)
        .map(|(&t, _)| (main_times.partition_point(|&m| m < t), t))
        .collect();
    displaced.sort_unstable();
    verdict.out_of_order = displaced.len() as u64;
    let (Some(&main_first), Some(&main_last)) = (main_times.first(), main_times.last()) else {
        return verdict;
    };
    let mut crowded = 0usize;
    let mut beyond: Option<f64> = None;
    for group in displaced.chunk_by(|a, b| a.0 == b.0) {
        let (hole, count) = (group[0].0, group.len() as f64);
        let (min_t, max_t) = (group[0].1, group[group.len() - 1].1);
        if hole == 0 || hole == main_times.len() {
            let reach_ns = if hole == 0 {
                main_first - min_t
            } else {
                max_t - main_last
            };
            if reach_ns as f64 > (count + 0.5) * MAX_EXTENSION_SPACING * interval_ns {
                beyond = Some(beyond.unwrap_or(0.0).max(reach_ns as f64 * 1e-9));
            }
        } else {
            let width_ns = (main_times[hole] - main_times[hole - 1]) as f64;
            if width_ns / (count + 1.0) < MIN_FILLED_SPACING * interval_ns {
                crowded += group.len();
            }
        }
    }
    if crowded > 0 {
        verdict.problem = Some(format!(
            "the stream goes on from the earlier time: {crowded} messages cover time the channel already covers"
        ));
    } else if let Some(reach_s) = beyond {
        verdict.problem = Some(format!(
            "the messages from there on lie up to {reach_s:.1} s beyond the rest of the channel, with a gap"
        ));
    }
    verdict
}

/// Which of `times` (in file order) belong to one longest non-decreasing subsequence
/// (patience sorting, O(n log n)); ties go to the earliest such subsequence.
fn longest_non_decreasing(times: &[u64]) -> Vec<bool> {
    // tails[k]: index of the smallest last element of a subsequence of length k + 1.
    let mut tails: Vec<usize> = Vec::new();
    let mut previous: Vec<usize> = vec![usize::MAX; times.len()];
    for (i, &t) in times.iter().enumerate() {
        let k = tails.partition_point(|&j| times[j] <= t);
        if k > 0 {
            previous[i] = tails[k - 1];
        }
        if k == tails.len() {
            tails.push(i);
        } else {
            tails[k] = i;
        }
    }
    let mut member = vec![false; times.len()];
    let mut at = tails.last().copied().unwrap_or(usize::MAX);
    while at != usize::MAX {
        member[at] = true;
        at = previous[at];
    }
    member
}

#[cfg(test)]
mod tests;
