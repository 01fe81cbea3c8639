//! A description of any MCAP log, in the manner of `mcap info`: channels with schema,
//! counts, rates, time span and the largest gap per channel, metadata and attachments.

use std::collections::BTreeMap;

use serde::Serialize;

use crate::error::Result;
use crate::io::LogFile;
use crate::io::metadata::Record;
use crate::model::time::Timestamp;

/// One channel's statistics.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct ChannelInfo {
    pub topic: String,
    pub schema: String,
    pub schema_encoding: String,
    pub message_encoding: String,
    pub messages: u64,
    pub start: Option<String>,
    pub end: Option<String>,
    pub duration_s: f64,
    /// Mean rate, (messages − 1) / duration.
    pub rate_hz: Option<f64>,
    /// The largest interval between consecutive messages.
    pub largest_gap_s: Option<f64>,
    /// Where that gap starts.
    pub largest_gap_at: Option<String>,
    /// Messages whose log time is earlier than the one before on the channel.
    pub out_of_order: u64,
}

/// What `info` reports about a file.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct LogInfo {
    pub file: String,
    pub library: String,
    pub profile: String,
    pub complete: bool,
    /// What is damaged or left out, each naming the file (empty for an intact file).
    pub warnings: Vec<String>,
    pub messages: u64,
    pub start: Option<String>,
    pub end: Option<String>,
    pub start_ns: Option<u64>,
    pub end_ns: Option<u64>,
    pub duration_s: f64,
    pub chunks: usize,
    pub compression: BTreeMap<String, usize>,
    pub compressed_bytes: u64,
    pub uncompressed_bytes: u64,
    pub channels: Vec<ChannelInfo>,
    pub metadata: Vec<MetadataInfo>,
    pub attachments: Vec<AttachmentInfo>,
    /// For a flight log (one with a gyro or star-camera channel): what `reconstruct`
    /// needs and the log does not hold (empty: nothing); `None` for other logs.
    pub reconstruct_needs: Option<Vec<String>>,
}

/// A metadata record.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct MetadataInfo {
    pub name: String,
    pub record: Record,
}

/// An attachment.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct AttachmentInfo {
    pub name: String,
    pub media_type: String,
    pub bytes: u64,
}

#[derive(Default)]
struct Accumulator {
    schema: String,
    schema_encoding: String,
    message_encoding: String,
    messages: u64,
    first: Option<Timestamp>,
    last: Option<Timestamp>,
    gap: Option<(u64, Timestamp)>,
    out_of_order: u64,
}

/// Reads the whole file once and gathers [`LogInfo`].
pub fn inspect(log: &LogFile) -> Result<LogInfo> {
    let mut per_topic: BTreeMap<String, Accumulator> = BTreeMap::new();
    let report = log.for_each_message(|m| {
        let acc = per_topic.entry(m.topic().to_string()).or_default();
        if acc.messages == 0 {
            acc.schema = m.schema_name().to_string();
            acc.schema_encoding = m
                .channel
                .schema
                .as_ref()
                .map(|s| s.encoding.clone())
                .unwrap_or_default();
            acc.message_encoding = m.channel.message_encoding.clone();
        }
        acc.messages += 1;
        match acc.last {
            Some(last) if m.log_time < last => acc.out_of_order += 1,
            Some(last) => {
                let gap_ns = m.log_time.as_nanos() - last.as_nanos();
                if acc.gap.is_none_or(|(g, _)| gap_ns > g) {
                    acc.gap = Some((gap_ns, last));
                }
            }
            None => {}
        }
        acc.first = Some(acc.first.map_or(m.log_time, |f| f.min(m.log_time)));
        acc.last = Some(acc.last.map_or(m.log_time, |l| l.max(m.log_time)));
        Ok(())
    })?;
    // Channels declared but without messages still show, from the summary.
    if let Some(summary) = log.summary() {
        for channel in summary.channels.values() {
            let acc = per_topic.entry(channel.topic.clone()).or_default();
            if acc.messages == 0 {
                acc.schema = channel
                    .schema
                    .as_ref()
                    .map(|s| s.name.clone())
                    .unwrap_or_default();
                acc.message_encoding = channel.message_encoding.clone();
            }
        }
    }

    let mut channels = Vec::new();
    let (mut start, mut end): (Option<Timestamp>, Option<Timestamp>) = (None, None);
    for (topic, acc) in per_topic {
        let duration_s = match (acc.first, acc.last) {
            (Some(f), Some(l)) => l.seconds_since(f),
            _ => 0.0,
        };
        if let Some(f) = acc.first {
            start = Some(start.map_or(f, |s| s.min(f)));
        }
        if let Some(l) = acc.last {
            end = Some(end.map_or(l, |e| e.max(l)));
        }
        channels.push(ChannelInfo {
            topic,
            schema: acc.schema,
            schema_encoding: acc.schema_encoding,
            message_encoding: acc.message_encoding,
            messages: acc.messages,
            start: acc.first.map(|t| t.to_string()),
            end: acc.last.map(|t| t.to_string()),
            duration_s,
            rate_hz: (acc.messages > 1 && duration_s > 0.0)
                .then(|| (acc.messages - 1) as f64 / duration_s),
            largest_gap_s: acc.gap.map(|(g, _)| g as f64 * 1e-9),
            largest_gap_at: acc.gap.map(|(_, t)| t.to_string()),
            out_of_order: acc.out_of_order,
        });
    }

    // The header has no CRC of its own: withheld when the data section's fails.
    let (library, profile) = if log.layout().data_crc_failed {
        (String::new(), String::new())
    } else {
        (log.layout().library.clone(), log.layout().profile.clone())
    };
    let mut warnings = report.findings;
    // The summary's count of messages per channel, against what was read.
    if let Some(stats) = log.summary().and_then(|s| s.stats.as_ref()) {
        let read: u64 = channels.iter().map(|c| c.messages).sum();
        if stats.message_count != read {
            warnings.push(format!(
                "{}: the summary counts {} messages and {read} were read",
                log.path().display(),
                stats.message_count
            ));
        }
    }
    let mut compression = BTreeMap::new();
    let (mut compressed_bytes, mut uncompressed_bytes, mut chunks) = (0, 0, 0);
    if let Some(summary) = log.summary() {
        for index in &summary.chunk_indexes {
            chunks += 1;
            let name = if index.compression.is_empty() {
                "none".to_string()
            } else {
                index.compression.clone()
            };
            *compression.entry(name).or_insert(0) += 1;
            compressed_bytes += index.compressed_size;
            uncompressed_bytes += index.uncompressed_size;
        }
    }
    let metadata: Vec<MetadataInfo> = log
        .metadata_records()?
        .into_iter()
        .map(|(name, record)| MetadataInfo { name, record })
        .collect();
    let reconstruct_needs = reconstruct_needs(&channels, &metadata);
    let attachments = log
        .attachments()?
        .into_iter()
        .map(|(name, media_type, bytes)| AttachmentInfo {
            name,
            media_type,
            bytes,
        })
        .collect();
    Ok(LogInfo {
        file: log.path().display().to_string(),
        library,
        profile,
        complete: log.is_complete(),
        warnings: {
            // What the metadata and attachment reads left out, after the stream's own.
            let mut all = warnings;
            all.extend(log.take_findings());
            all
        },
        messages: report.messages,
        start: start.map(|t| t.to_string()),
        end: end.map(|t| t.to_string()),
        start_ns: start.map(Timestamp::as_nanos),
        end_ns: end.map(Timestamp::as_nanos),
        duration_s: match (start, end) {
            (Some(s), Some(e)) => e.seconds_since(s),
            _ => 0.0,
        },
        chunks,
        compression,
        compressed_bytes,
        uncompressed_bytes,
        reconstruct_needs,
        channels,
        metadata,
        attachments,
    })
}

/// The `instrument` keys of gyro box `gyro_box` (`A`, `B`) that `reconstruct` has no
/// default for and `record` lacks: the readout lag, and the white noise (the density, or
/// the old per-sample key).
pub fn missing_instrument_keys(record: Option<&Record>, gyro_box: &str) -> Vec<String> {
    let has = |q: &str| record.is_some_and(|r| r.contains_key(&format!("gyro_box.{gyro_box}.{q}")));
    let mut missing = Vec::new();
    if !has("readout_lag_s") {
        missing.push(format!("gyro_box.{gyro_box}.readout_lag_s"));
    }
    if !has("white_noise_rad_s_per_sqrt_hz") && !has("white_noise_rad_s") {
        missing.push(format!("gyro_box.{gyro_box}.white_noise_rad_s_per_sqrt_hz"));
    }
    missing
}

/// What `reconstruct` needs that a flight log lacks: gyro rates, star-camera solutions,
/// and the `instrument` keys it has no default for (docs/channels.md). `None` when the
/// log holds no input channel at all (a reconstruction, an evaluation, a foreign file).
pub fn reconstruct_needs(
    channels: &[ChannelInfo],
    metadata: &[MetadataInfo],
) -> Option<Vec<String>> {
    let mut messages_by_topic: BTreeMap<String, u64> = BTreeMap::new();
    for c in channels {
        *messages_by_topic.entry(c.topic.clone()).or_insert(0) += c.messages;
    }
    let mut needs = missing_inputs(&messages_by_topic)?;
    let instrument = metadata
        .iter()
        .find(|m| m.name == "instrument")
        .map(|m| &m.record);
    if let Some(b) = reconstruct_box(&messages_by_topic) {
        for key in missing_instrument_keys(instrument, b) {
            needs.push(if key.ends_with("readout_lag_s") {
                format!("instrument `{key}` (or --config)")
            } else {
                format!("instrument `{key}` (or --config; `allan` measures it)")
            });
        }
    }
    Some(needs)
}

/// The gyro box whose `instrument` keys `reconstruct` reads by default: the first of `A`,
/// `B` with messages (`None`: neither has any). `messages_by_topic` counts every declared
/// channel, empty ones as 0.
pub fn reconstruct_box(messages_by_topic: &BTreeMap<String, u64>) -> Option<&'static str> {
    ["A", "B"].into_iter().find(|b| {
        messages_by_topic
            .get(&format!("/gyro/{b}"))
            .is_some_and(|&n| n > 0)
    })
}

/// The input channels `reconstruct` needs that a flight log lacks (gyro rates, star-camera
/// solutions), from the messages of each topic (declared channels without messages as 0).
/// `None` when the log is not a flight log: it holds no gyro channel and no solution.
pub fn missing_inputs(messages_by_topic: &BTreeMap<String, u64>) -> Option<Vec<String>> {
    let count = |topic: &str| messages_by_topic.get(topic).copied().unwrap_or(0);
    let boxes: Vec<&str> = ["A", "B"]
        .into_iter()
        .filter(|b| count(&format!("/gyro/{b}")) > 0)
        .collect();
    let solutions: u64 = messages_by_topic
        .iter()
        .filter(|(topic, _)| topic.starts_with("/star_camera/") && topic.ends_with("/solution"))
        .map(|(_, n)| n)
        .sum();
    let declared_gyro = messages_by_topic.keys().any(|t| t.starts_with("/gyro/"));
    if boxes.is_empty() && solutions == 0 && !declared_gyro {
        return None;
    }
    let mut needs = Vec::new();
    if boxes.is_empty() {
        needs.push("gyro rates: no messages on /gyro/A or /gyro/B".to_string());
    } else if boxes.iter().all(|b| count(&format!("/gyro/{b}")) < 2) {
        needs.push("gyro rates: at least 2 samples".to_string());
    }
    if solutions == 0 {
        needs.push(
            "star-camera solutions (/star_camera/N/solution): none, and each filter pass starts \
             at one; a gyro-only log serves `info` and `allan` (import fixes with the spec's \
             `fixes`)"
                .to_string(),
        );
    }
    Some(needs)
}
