//! The log tools that write a copy of a log ([`crate::io::copy`]): [`cut`] keeps some
//! topics and a span of log time, with every metadata record and attachment of the
//! input (the mcap CLI's `filter` dropped them for years); [`set_metadata`] writes one
//! metadata record into a copy that is otherwise the input as it is (an `instrument`
//! record added to a log someone else wrote). Messages are copied in file order, bytes,
//! sequence numbers and times unchanged; the input is never written.

use std::collections::{BTreeSet, HashSet};
use std::path::Path;

use serde::Serialize;

use crate::error::{Error, Result};
use crate::io::LogFile;
use crate::io::copy::{AFTER_MESSAGES, LogCopy, SideRecord, side_records};
use crate::io::instrument::Instrument;
use crate::io::metadata::{INSTRUMENT, Record};
use crate::io::reader::RawMessage;
use crate::io::span::Span;
use crate::io::writer::WriterOptions;
use crate::model::time::Timestamp;
use crate::pipeline::progress::Progress;

/// What [`cut`] wrote.
#[derive(Clone, Debug, Serialize)]
pub struct CutSummary {
    pub input: String,
    pub output: String,
    /// The topics kept (every topic of the log when none was asked for).
    pub topics: Vec<String>,
    /// The span's bounds (start ≤ log time < end), `None` where it is open.
    pub start: Option<String>,
    pub end: Option<String>,
    /// Messages of the input read, and kept.
    pub messages_read: u64,
    pub messages_kept: u64,
    /// The first and last log time kept.
    pub first_kept: Option<String>,
    pub last_kept: Option<String>,
    pub channels: u64,
    pub schemas: u64,
    pub metadata_records: u64,
    pub attachments: u64,
    /// What the read left out (under `--salvage`), as the reader found it.
    pub warnings: Vec<String>,
}

/// What [`set_metadata`] wrote.
#[derive(Clone, Debug, Serialize)]
pub struct SetMetadataSummary {
    pub input: String,
    pub output: String,
    /// The record written, and the keys it holds.
    pub name: String,
    pub metadata: Record,
    /// How many records of that name the input had (merged into this one).
    pub replaced_records: usize,
    pub messages: u64,
    pub channels: u64,
    pub metadata_records: u64,
    pub attachments: u64,
    pub warnings: Vec<String>,
}

/// What one pass of a copy did.
struct Copied {
    read: u64,
    /// Log times of the kept messages.
    kept_bounds: Option<(u64, u64)>,
    /// Log times of the messages of kept channels, in the span or not.
    channel_bounds: Option<(u64, u64)>,
    warnings: Vec<String>,
}

/// Widens `bounds` by `t`.
fn widen(bounds: &mut Option<(u64, u64)>, t: u64) {
    *bounds = Some(bounds.map_or((t, t), |(a, b)| (a.min(t), b.max(t))));
}

/// Copies `log` into `copy`: the channels `keep_channel` accepts are declared up front
/// (from the summary, so that one without messages is kept too), and each message of
/// them in `span` is copied, in file order.
fn copy_messages<'a>(
    log: &'a LogFile,
    mut copy: LogCopy<'a>,
    keep_channel: &dyn Fn(&mcap::Channel<'_>) -> bool,
    span: Span,
    what: &str,
    show_progress: bool,
) -> Result<(LogCopy<'a>, Copied)> {
    let mut copied = Copied {
        read: 0,
        kept_bounds: None,
        channel_bounds: None,
        warnings: Vec::new(),
    };
    let mut total = 0;
    if let Some(summary) = log.summary() {
        let mut channels: Vec<_> = summary.channels.values().collect();
        channels.sort_by_key(|c| c.id);
        for channel in channels.into_iter().filter(|c| keep_channel(c)) {
            copy.channel(channel)?;
        }
        total = summary.stats.as_ref().map_or(0, |s| s.message_count);
    }
    let mut bar = Progress::new(what, show_progress);
    let report = log.for_each_message(|m: RawMessage<'_>| {
        copy.reached(m.record_offset)?;
        copied.read += 1;
        if copied.read.is_multiple_of(1 << 16) {
            bar.update(copied.read, total.max(copied.read));
        }
        if !keep_channel(m.channel) {
            return Ok(());
        }
        let t = m.log_time.as_nanos();
        widen(&mut copied.channel_bounds, t);
        if span.contains(t) {
            copy.message(&m)?;
            widen(&mut copied.kept_bounds, t);
        }
        Ok(())
    });
    bar.finish();
    let report = report?;
    copied.warnings = report.findings;
    copied.warnings.extend(log.take_findings());
    Ok((copy, copied))
}

/// A time as the summaries print it.
fn time_text(ns: u64) -> String {
    Timestamp::from_nanos(ns).to_string()
}

/// Writes to `output` a copy of `log` with only `topics` (every topic when empty) and only
/// the messages with a log time in `span`; every metadata record and attachment of the
/// input is kept, in file order, and the channels (with their schemas) of the kept topics,
/// also one without a message in the span. A topic the log does not have is an error
/// naming it and listing the log's topics; so is a cut that keeps no message (nothing is
/// written then).
pub fn cut(
    log: &LogFile,
    topics: &[String],
    span: Span,
    output: &Path,
    show_progress: bool,
) -> Result<CutSummary> {
    let present = log.require_topics(topics)?;
    let wanted: HashSet<&str> = topics.iter().map(String::as_str).collect();
    let keep = |c: &mcap::Channel<'_>| wanted.is_empty() || wanted.contains(c.topic.as_str());
    let copy = LogCopy::create(log, output, side_records(log)?, WriterOptions::default())?;
    let (copy, copied) = copy_messages(log, copy, &keep, span, "cut", show_progress)?;
    let Some((first, last)) = copied.kept_bounds else {
        // `copy` is dropped: its partial file is removed.
        return Err(nothing_kept(log, topics, span, copied.channel_bounds));
    };
    let counts = copy.finish()?;
    let kept_topics = if topics.is_empty() {
        present.into_iter().collect()
    } else {
        topics
            .iter()
            .cloned()
            .collect::<BTreeSet<_>>()
            .into_iter()
            .collect()
    };
    Ok(CutSummary {
        input: log.path().display().to_string(),
        output: output.display().to_string(),
        topics: kept_topics,
        start: span.start().map(time_text),
        end: span.end().map(time_text),
        messages_read: copied.read,
        messages_kept: counts.messages,
        first_kept: Some(time_text(first)),
        last_kept: Some(time_text(last)),
        channels: counts.channels,
        schemas: counts.schemas,
        metadata_records: counts.metadata_records,
        attachments: counts.attachments,
        warnings: copied.warnings,
    })
}

/// `a, b, c`.
fn list<'a>(names: impl IntoIterator<Item = &'a String>) -> String {
    let names: Vec<&str> = names.into_iter().map(String::as_str).collect();
    if names.is_empty() {
        "none".into()
    } else {
        names.join(", ")
    }
}

/// The error of a cut that keeps no message: which topics, which span, and when the
/// topics' messages are.
fn nothing_kept(
    log: &LogFile,
    topics: &[String],
    span: Span,
    channel_bounds: Option<(u64, u64)>,
) -> Error {
    let Some((first, last)) = channel_bounds else {
        // No message of the topics at all, whatever the span.
        return Error::NoMessages {
            path: log.path().to_path_buf(),
            topic: list(topics),
            need: "nothing to cut, no output written".into(),
        };
    };
    let which = if topics.is_empty() {
        "the log".to_string()
    } else {
        list(topics)
    };
    let from = span.start().map_or("the start".to_string(), time_text);
    let to = span.end().map_or("the end".to_string(), |t| {
        format!("before {}", time_text(t))
    });
    Error::Config {
        field: "--start/--end".into(),
        reason: format!(
            "{}: {which} holds messages from {} to {}, none from {from} to {to}: nothing to cut, no output written",
            log.path().display(),
            time_text(first),
            time_text(last)
        ),
    }
}

/// `KEY=VALUE` as a pair: the key is what precedes the first `=` and must not be empty;
/// the value may be (and may hold `=`).
pub fn parse_pair(text: &str) -> Result<(String, String)> {
    let bad = |reason: &str| Error::Config {
        field: "KEY=VALUE".into(),
        reason: format!("`{text}`: {reason}"),
    };
    let (key, value) = text.split_once('=').ok_or_else(|| bad("no `=` in it"))?;
    if key.trim().is_empty() {
        return Err(bad("the key before `=` is empty"));
    }
    Ok((key.to_string(), value.to_string()))
}

/// The record `name` of `log` (its records of that name merged in file order, a later
/// key winning), with `pairs` added or replacing.
fn merged_record(log: &LogFile, name: &str, pairs: &[(String, String)]) -> Result<(Record, usize)> {
    let mut merged = Record::new();
    let mut found = 0;
    for (n, record) in log.metadata_records()? {
        if n == name {
            merged.extend(record);
            found += 1;
        }
    }
    merged.extend(pairs.iter().cloned());
    Ok((merged, found))
}

/// Writes to `output` a copy of `log` in which the metadata record `name` holds the keys
/// of the input's record of that name (several merged in file order into one, at the
/// first one's place; a new record goes after the messages) with `pairs` added or
/// replacing. Every other record, attachment, channel and message is copied as it is.
/// An `instrument` record is read as `reconstruct` reads it first, so that a value it
/// would refuse is refused now, naming the key.
pub fn set_metadata(
    log: &LogFile,
    name: &str,
    pairs: &[(String, String)],
    output: &Path,
    show_progress: bool,
) -> Result<SetMetadataSummary> {
    if name.is_empty() {
        return Err(Error::Config {
            field: "NAME".into(),
            reason: "a metadata record needs a name".into(),
        });
    }
    let (merged, replaced_records) = merged_record(log, name, pairs)?;
    if name == INSTRUMENT {
        Instrument::from_record(log.path(), name, &merged)?;
    }
    let mut side = side_records(log)?;
    let mut first_at = None;
    side.retain(|s| match s {
        SideRecord::Metadata { at, name: n, .. } if n == name => {
            first_at.get_or_insert(*at);
            false
        }
        _ => true,
    });
    side.push(SideRecord::Metadata {
        at: first_at.unwrap_or(AFTER_MESSAGES),
        name: name.to_string(),
        record: merged.clone(),
    });
    let copy = LogCopy::create(log, output, side, WriterOptions::default())?;
    let (copy, copied) = copy_messages(log, copy, &|_| true, Span::ALL, "copy", show_progress)?;
    let counts = copy.finish()?;
    Ok(SetMetadataSummary {
        input: log.path().display().to_string(),
        output: output.display().to_string(),
        name: name.to_string(),
        metadata: merged,
        replaced_records,
        messages: counts.messages,
        channels: counts.channels,
        metadata_records: counts.metadata_records,
        attachments: counts.attachments,
        warnings: copied.warnings,
    })
}
