//! `doctor`: what is wrong with a log, in plain words, as a serialisable [`DoctorReport`].
//!
//! The checks, each a [`Check`] with its own summary line:
//! - **structure**: how the file ends ([`End`] of
//!   [`Layout::scan`](structure::Layout::scan): complete, cut short, damaged at a byte),
//!   the data-section CRC and the header;
//! - **chunks**: every chunk decompressed, its size and CRC checked
//!   ([`structure::chunk_records`]) and its records framed, its messages inside its time
//!   bounds; attachments against their own CRCs;
//! - **summary**: present or not (none is a note: readers then scan the whole file), its
//!   CRC;
//! - **indexes**: the chunk indexes against the chunks (the structure scan), and every
//!   message index entry against the message it points at (channel, log time), each
//!   channel's entries against its messages in the chunk;
//! - **statistics**: the summary's message count, per-channel counts, start and end times
//!   and record counts against what the file holds;
//! - **schemas**: every message of a `json` channel parsed, and validated against its
//!   channel's JSON Schema when the schema encoding is `jsonschema` (each schema compiled
//!   once); channels of other encodings are noted as not checked; messages on a channel id
//!   no channel record declares are a problem;
//! - **catalogue**: for a flight log, what `reconstruct` needs (docs/channels.md) and
//!   whether the log holds it, and catalogue topics carried under another schema name.
//!
//! Chunks are checked in parallel (rayon); their results are merged in file order, so the
//! report does not depend on the thread count. Nothing here panics on a bad file: every
//! length was bounded by the structure scan, and each chunk is decompressed into at most
//! [`structure::MAX_UNCOMPRESSED_CHUNK`] bytes.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use mcap::records::{self, Record, op};
use serde::Serialize;

use crate::error::Result;
use crate::io::LogFile;
use crate::io::inspect::{missing_inputs, missing_instrument_keys, reconstruct_box};
use crate::io::messages::*;
use crate::io::reader::ReadPolicy;
use crate::io::structure::{self, Chunk, End, MessageRecord};
use crate::io::{WireMessage, topics};
use crate::model::time::Timestamp;

/// How many findings of one check the report keeps (the rest are counted).
const FINDINGS_PER_CHECK: usize = 20;
/// How many schema violations of one channel the report quotes.
const VIOLATIONS_PER_CHANNEL: usize = 3;

/// Whether a finding makes the log fail.
#[derive(Clone, Copy, Debug, Serialize, PartialEq, Eq, PartialOrd, Ord, Hash)]
#[serde(rename_all = "snake_case")]
pub enum Severity {
    /// Something is wrong: the log fails.
    Problem,
    /// Worth knowing, not wrong.
    Note,
}

/// The checks, in the order the report lists them.
#[derive(Clone, Copy, Debug, Serialize, PartialEq, Eq, PartialOrd, Ord, Hash)]
#[serde(rename_all = "snake_case")]
pub enum Check {
    Structure,
    Chunks,
    Summary,
    Indexes,
    Statistics,
    Schemas,
    Catalogue,
}

impl Check {
    /// Every check, in report order.
    pub const ALL: [Check; 7] = [
        Check::Structure,
        Check::Chunks,
        Check::Summary,
        Check::Indexes,
        Check::Statistics,
        Check::Schemas,
        Check::Catalogue,
    ];

    /// Its name in the report.
    pub fn name(self) -> &'static str {
        match self {
            Check::Structure => "structure",
            Check::Chunks => "chunks",
            Check::Summary => "summary",
            Check::Indexes => "indexes",
            Check::Statistics => "statistics",
            Check::Schemas => "schemas",
            Check::Catalogue => "catalogue",
        }
    }
}

/// One thing the doctor found, in plain words naming the file and where.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Finding {
    pub check: Check,
    pub severity: Severity,
    pub message: String,
}

/// One check's outcome.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct CheckSummary {
    pub check: Check,
    /// No problem found (notes allowed).
    pub passed: bool,
    pub problems: usize,
    pub notes: usize,
    /// What was looked at, e.g. "41 chunks, 41 with a CRC".
    pub checked: String,
}

/// One channel as the schema check saw it.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct ChannelReport {
    pub id: u16,
    pub topic: String,
    pub schema: String,
    pub schema_encoding: String,
    pub message_encoding: String,
    pub messages: u64,
    /// Whether its messages were validated against a JSON Schema.
    pub validated: bool,
    /// Messages that are JSON and break the schema.
    pub invalid: u64,
    /// Messages of a `json` channel that are not JSON.
    pub not_json: u64,
    /// The first few violations.
    pub violations: Vec<Violation>,
}

/// A message that breaks its schema, or is not JSON.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Violation {
    pub log_time: String,
    pub log_time_ns: u64,
    /// The JSON pointer of the offending value ("" for the whole message).
    pub instance_path: String,
    pub message: String,
}

/// What `doctor` reports about a file.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct DoctorReport {
    pub file: String,
    /// No problem found.
    pub passed: bool,
    /// One line: passed or failed, with the counts.
    pub verdict: String,
    pub problems: usize,
    pub notes: usize,
    /// Whether the log is a flight log (a gyro or star-camera solution channel).
    pub flight_log: bool,
    /// Messages read (on declared channels).
    pub messages: u64,
    pub checks: Vec<CheckSummary>,
    pub channels: Vec<ChannelReport>,
    /// Problems and notes, by check, in file order within a check.
    pub findings: Vec<Finding>,
}

/// The findings gathered so far, a bounded number per check.
struct Findings {
    file: String,
    kept: Vec<Finding>,
    counts: HashMap<(Check, Severity), usize>,
    checked: HashMap<Check, String>,
}

impl Findings {
    fn new(path: &Path) -> Self {
        Findings {
            file: path.display().to_string(),
            kept: Vec::new(),
            counts: HashMap::new(),
            checked: HashMap::new(),
        }
    }

    /// A problem, its message prefixed with the file.
    fn problem(&mut self, check: Check, message: impl AsRef<str>) {
        self.push(check, Severity::Problem, message.as_ref());
    }

    fn note(&mut self, check: Check, message: impl AsRef<str>) {
        self.push(check, Severity::Note, message.as_ref());
    }

    fn push(&mut self, check: Check, severity: Severity, message: &str) {
        let count = self.counts.entry((check, severity)).or_insert(0);
        *count += 1;
        if *count <= FINDINGS_PER_CHECK {
            self.kept.push(Finding {
                check,
                severity,
                message: format!("{}: {message}", self.file),
            });
        }
    }

    fn checked(&mut self, check: Check, what: String) {
        self.checked.insert(check, what);
    }

    fn count(&self, check: Check, severity: Severity) -> usize {
        self.counts.get(&(check, severity)).copied().unwrap_or(0)
    }

    /// The report's checks and findings (problems first within a check, then notes).
    fn finish(mut self) -> (Vec<CheckSummary>, Vec<Finding>) {
        let mut checks = Vec::new();
        for check in Check::ALL {
            for severity in [Severity::Problem, Severity::Note] {
                let left_out = self
                    .count(check, severity)
                    .saturating_sub(FINDINGS_PER_CHECK);
                if left_out > 0 {
                    let kind = if severity == Severity::Problem {
                        "problems"
                    } else {
                        "notes"
                    };
                    self.kept.push(Finding {
                        check,
                        severity,
                        message: format!(
                            "{}: and {left_out} more {kind} of the {} check",
                            self.file,
                            check.name()
                        ),
                    });
                }
            }
            let problems = self.count(check, Severity::Problem);
            checks.push(CheckSummary {
                check,
                passed: problems == 0,
                problems,
                notes: self.count(check, Severity::Note),
                checked: self.checked.remove(&check).unwrap_or_default(),
            });
        }
        // Stable: file order kept within each check and severity.
        self.kept.sort_by_key(|f| (f.check, f.severity));
        (checks, self.kept)
    }
}

/// Checks the log at `path`; `progress(done, total)` is told as chunks are checked (from
/// any thread). An error only when the file cannot be opened or is not MCAP at all; every
/// other fault is a finding of the report.
pub fn diagnose(path: &Path, progress: &(dyn Fn(u64, u64) + Sync)) -> Result<DoctorReport> {
    let log = LogFile::open_with(path, ReadPolicy::IntactPart)?;
    let mut findings = Findings::new(path);
    check_structure(&log, &mut findings);
    check_summary(&log, &mut findings);
    check_attachments(&log, &mut findings);
    let channels = declared_channels(&log);
    let validators = compile_schemas(&channels, &mut findings);
    let scans = scan_chunks(&log, &channels, &validators, progress);
    let tally = merge(&log, scans, &mut findings);
    check_statistics(&log, &tally, &mut findings);
    let channel_reports = report_channels(&channels, &validators, &tally, &mut findings);
    let flight_log = check_catalogue(&log, &channel_reports, &mut findings);
    let messages = tally.per_channel.values().map(|c| c.messages).sum();
    let (checks, findings) = findings.finish();
    let problems: usize = checks.iter().map(|c| c.problems).sum();
    let notes: usize = checks.iter().map(|c| c.notes).sum();
    let verdict = if problems == 0 {
        format!(
            "{}: passed ({notes} note(s)), {messages} messages checked",
            path.display()
        )
    } else {
        let failed: Vec<&str> = checks
            .iter()
            .filter(|c| !c.passed)
            .map(|c| c.check.name())
            .collect();
        format!(
            "{}: FAILED: {problems} problem(s) ({}), {notes} note(s)",
            path.display(),
            failed.join(", ")
        )
    };
    Ok(DoctorReport {
        file: path.display().to_string(),
        passed: problems == 0,
        verdict,
        problems,
        notes,
        flight_log,
        messages,
        checks,
        channels: channel_reports,
        findings,
    })
}

/// How the file ends, and its data-section CRC.
fn check_structure(log: &LogFile, findings: &mut Findings) {
    let layout = log.layout();
    let size = log.bytes().len();
    match &layout.end {
        End::Complete => {}
        End::CutShort { at, reason } => findings.problem(
            Check::Structure,
            format!(
                "cut short at byte {at} of {size}: {reason} (the recording stopped, or the copy is partial)"
            ),
        ),
        End::Damaged { at, reason } => findings.problem(
            Check::Structure,
            format!("damaged at byte {at} of {size}: {reason}"),
        ),
    }
    let data_crc = structure::record_at(log.bytes(), layout.data_end as usize, size)
        .ok()
        .flatten()
        .filter(|r| r.opcode == op::DATA_END)
        .and_then(|r| match structure::parse(&r) {
            Ok(Record::DataEnd(end)) => Some(end.data_section_crc),
            _ => None,
        });
    let crc = match data_crc {
        None => "no data end record",
        Some(0) => {
            findings.note(
                Check::Structure,
                "the data section has no CRC (its writer stored 0): damage outside chunks cannot be detected",
            );
            "no data-section CRC"
        }
        Some(_) if layout.data_crc_failed => "the data-section CRC fails",
        Some(_) => "the data-section CRC holds",
    };
    let end = match &layout.end {
        End::Complete => "complete".to_string(),
        End::CutShort { at, .. } => format!("cut short at byte {at}"),
        End::Damaged { at, .. } => format!("damaged at byte {at}"),
    };
    findings.checked(
        Check::Structure,
        format!(
            "{size} bytes, {end}, {crc}; library `{}`",
            if layout.library.is_empty() {
                "(none)"
            } else {
                &layout.library
            }
        ),
    );
}

/// The summary section: present, and its CRC.
fn check_summary(log: &LogFile, findings: &mut Findings) {
    let layout = log.layout();
    let bytes = log.bytes();
    // The footer is the last record: opcode, length, two offsets and the CRC.
    const FOOTER: usize = 1 + 8 + 8 + 8 + 4;
    let footer_at = bytes.len().checked_sub(structure::MAGIC.len() + FOOTER);
    let footer = footer_at
        .and_then(|at| {
            structure::record_at(bytes, at, bytes.len() - structure::MAGIC.len())
                .ok()
                .flatten()
        })
        .filter(|r| r.opcode == op::FOOTER)
        .and_then(|r| match structure::parse(&r) {
            Ok(Record::Footer(f)) => Some(f),
            _ => None,
        });
    let checked = match (&layout.summary, &layout.end, footer) {
        (_, End::CutShort { .. }, _) | (_, _, None) => {
            findings.note(
                Check::Summary,
                "no footer, so no summary: not checked (see the structure check)",
            );
            "no footer".to_string()
        }
        (None, End::Complete, Some(_)) => {
            findings.note(
                Check::Summary,
                "no summary section: readers must scan the whole file, and there are no indexes or statistics to check",
            );
            "no summary".to_string()
        }
        (None, _, Some(_)) => "the summary is not usable (see the structure check)".to_string(),
        (Some(summary), _, Some(footer)) => {
            if footer.summary_crc == 0 {
                findings.note(
                    Check::Summary,
                    "the summary has no CRC (its writer stored 0)",
                );
            }
            format!(
                "{} schemas, {} channels, {} chunk indexes, statistics {}; CRC {}",
                summary.schemas.len(),
                summary.channels.len(),
                summary.chunk_indexes.len(),
                if summary.stats.is_some() {
                    "present"
                } else {
                    "absent"
                },
                if footer.summary_crc == 0 {
                    "absent"
                } else {
                    "holds"
                }
            )
        }
    };
    findings.checked(Check::Summary, checked);
}

/// Every attachment against its own CRC (the structure scan checks only their framing).
fn check_attachments(log: &LogFile, findings: &mut Findings) {
    let layout = log.layout();
    let bytes = log.bytes();
    let mut with_crc = 0usize;
    for attachment in &layout.attachments {
        let Ok(Some(record)) =
            structure::record_at(bytes, attachment.offset as usize, layout.data_end as usize)
        else {
            continue;
        };
        let Some((body, stored)) = record.body.split_last_chunk::<4>() else {
            continue;
        };
        let stored = u32::from_le_bytes(*stored);
        if stored == 0 {
            continue;
        }
        with_crc += 1;
        let computed = crc32fast::hash(body);
        if computed != stored {
            findings.problem(
                Check::Chunks,
                format!(
                    "the attachment `{}` at byte {} fails its CRC (stored {stored:08x}, computed {computed:08x})",
                    attachment.name, attachment.offset
                ),
            );
        }
    }
    if !layout.attachments.is_empty() {
        findings.checked(
            Check::Chunks,
            format!(
                "{} attachments, {with_crc} with a CRC",
                layout.attachments.len()
            ),
        );
    }
}

/// The channels of the file by id: the summary's, or (without one) every channel record
/// of the data section, in or outside chunks; the first record of an id wins.
fn declared_channels(log: &LogFile) -> BTreeMap<u16, Arc<mcap::Channel<'static>>> {
    use rayon::prelude::*;
    let layout = log.layout();
    if let Some(summary) = &layout.summary {
        return summary
            .channels
            .iter()
            .map(|(k, v)| (*k, v.clone()))
            .collect();
    }
    let bytes = log.bytes();
    // Each chunk's schema and channel records, in record order.
    let per_chunk: Vec<Vec<(u8, Vec<u8>)>> = layout
        .chunks
        .par_iter()
        .map(|chunk| {
            let mut buffer = Vec::new();
            let mut found = Vec::new();
            if let Ok(records) =
                structure::chunk_records(bytes, chunk, &mut buffer, layout.data_crc_failed)
            {
                let _ = structure::for_each_inner(records, |r| {
                    if r.opcode == op::SCHEMA || r.opcode == op::CHANNEL {
                        found.push((r.opcode, r.body.to_vec()));
                    }
                    Ok(())
                });
            }
            found
        })
        .collect();
    let mut by_chunk_offset: HashMap<u64, Vec<(u8, Vec<u8>)>> = layout
        .chunks
        .iter()
        .map(|c| c.offset)
        .zip(per_chunk)
        .collect();
    let mut schemas: HashMap<u16, Arc<mcap::Schema<'static>>> = HashMap::new();
    let mut channels = BTreeMap::new();
    let mut take = |opcode: u8, body: &[u8]| {
        let raw = structure::RawRecord {
            offset: 0,
            opcode,
            body,
        };
        match structure::parse(&raw) {
            Ok(Record::Schema { header, data }) => {
                schemas
                    .entry(header.id)
                    .or_insert_with(|| structure::schema_of(header, data));
            }
            Ok(Record::Channel(c)) => {
                let schema = schemas.get(&c.schema_id).cloned();
                channels
                    .entry(c.id)
                    .or_insert_with(|| structure::channel_of(c, schema));
            }
            _ => {}
        }
    };
    let mut pos = structure::MAGIC.len();
    while let Ok(Some(record)) = structure::record_at(bytes, pos, layout.data_end as usize) {
        pos = record.end() as usize;
        match record.opcode {
            op::CHUNK => {
                for (opcode, body) in by_chunk_offset.remove(&record.offset).unwrap_or_default() {
                    take(opcode, &body);
                }
            }
            op::SCHEMA | op::CHANNEL if !layout.data_crc_failed => take(record.opcode, record.body),
            _ => {}
        }
    }
    channels
}

/// A channel's compiled schema, or why it has none.
enum Validation {
    /// Parsed and validated.
    Schema(jsonschema::Validator),
    /// A `json` channel without a JSON Schema: parsed only.
    JsonOnly,
    /// Another encoding: not checked.
    NotChecked,
    /// The schema does not compile (a problem already told): parsed only.
    Broken,
}

/// Each channel's validation, each schema compiled once.
fn compile_schemas(
    channels: &BTreeMap<u16, Arc<mcap::Channel<'static>>>,
    findings: &mut Findings,
) -> HashMap<u16, Arc<Validation>> {
    let mut by_schema: HashMap<u16, Arc<Validation>> = HashMap::new();
    let mut out = HashMap::new();
    for (&id, channel) in channels {
        let validation = match (&channel.schema, channel.message_encoding.as_str()) {
            (Some(schema), "json") if schema.encoding == "jsonschema" => by_schema
                .entry(schema.id)
                .or_insert_with(|| Arc::new(compile(schema, findings)))
                .clone(),
            (_, "json") => Arc::new(Validation::JsonOnly),
            _ => Arc::new(Validation::NotChecked),
        };
        out.insert(id, validation);
    }
    out
}

/// Compiles one JSON Schema record; a schema that does not is a problem naming it.
fn compile(schema: &mcap::Schema<'static>, findings: &mut Findings) -> Validation {
    let compiled = serde_json::from_slice::<serde_json::Value>(&schema.data)
        .map_err(|e| format!("it is not JSON: {e}"))
        .and_then(|value| jsonschema::validator_for(&value).map_err(|e| e.to_string()));
    match compiled {
        Ok(validator) => Validation::Schema(validator),
        Err(reason) => {
            findings.problem(
                Check::Schemas,
                format!(
                    "the schema `{}` (id {}) does not compile as a JSON Schema: {reason}; its channels' messages are checked as JSON only",
                    schema.name, schema.id
                ),
            );
            Validation::Broken
        }
    }
}

/// One channel's messages as counted in a part of the file.
#[derive(Clone, Debug, Default)]
struct ChannelTally {
    messages: u64,
    first_ns: Option<u64>,
    last_ns: Option<u64>,
    invalid: u64,
    not_json: u64,
    violations: Vec<Violation>,
}

impl ChannelTally {
    fn count(&mut self, log_time: u64) {
        self.messages += 1;
        self.first_ns = Some(self.first_ns.map_or(log_time, |t| t.min(log_time)));
        self.last_ns = Some(self.last_ns.map_or(log_time, |t| t.max(log_time)));
    }

    fn violation(&mut self, log_time: u64, instance_path: String, message: String) {
        if self.violations.len() < VIOLATIONS_PER_CHANNEL {
            self.violations.push(Violation {
                log_time: Timestamp::from_nanos(log_time).to_string(),
                log_time_ns: log_time,
                instance_path,
                message,
            });
        }
    }

    /// Adds a later part of the file.
    fn absorb(&mut self, later: ChannelTally) {
        self.messages += later.messages;
        for t in [later.first_ns, later.last_ns].into_iter().flatten() {
            self.first_ns = Some(self.first_ns.map_or(t, |f| f.min(t)));
            self.last_ns = Some(self.last_ns.map_or(t, |l| l.max(t)));
        }
        self.invalid += later.invalid;
        self.not_json += later.not_json;
        let room = VIOLATIONS_PER_CHANNEL.saturating_sub(self.violations.len());
        self.violations
            .extend(later.violations.into_iter().take(room));
    }
}

/// What one part of the file (a chunk, or the messages outside chunks) holds.
#[derive(Default)]
struct PartScan {
    per_channel: BTreeMap<u16, ChannelTally>,
    /// Messages on undeclared channel ids: (count, first log time) by id.
    undeclared: BTreeMap<u16, (u64, u64)>,
    /// Problems of the chunk itself (CRC, framing, time bounds), by check.
    problems: Vec<(Check, String)>,
    /// Message-index entries checked.
    index_entries: u64,
}

/// Every chunk scanned in parallel, then the messages outside chunks: the parts in file
/// order (chunks first, then the loose messages).
fn scan_chunks(
    log: &LogFile,
    channels: &BTreeMap<u16, Arc<mcap::Channel<'static>>>,
    validators: &HashMap<u16, Arc<Validation>>,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Vec<PartScan> {
    use rayon::prelude::*;
    let layout = log.layout();
    let indexes: HashMap<u64, &records::ChunkIndex> = log
        .summary()
        .map(|s| {
            s.chunk_indexes
                .iter()
                .map(|i| (i.chunk_start_offset, i))
                .collect()
        })
        .unwrap_or_default();
    let total = layout.chunks.len() as u64;
    let done = AtomicU64::new(0);
    let mut parts: Vec<PartScan> = layout
        .chunks
        .par_iter()
        .map(|chunk| {
            let scan = scan_chunk(
                log,
                chunk,
                indexes.get(&chunk.offset).copied(),
                channels,
                validators,
            );
            progress(done.fetch_add(1, Ordering::Relaxed) + 1, total);
            scan
        })
        .collect();
    if layout.unchunked_records && !layout.data_crc_failed {
        let mut loose = PartScan::default();
        let bytes = log.bytes();
        let mut pos = structure::MAGIC.len();
        while let Ok(Some(record)) = structure::record_at(bytes, pos, layout.data_end as usize) {
            pos = record.end() as usize;
            if record.opcode == op::MESSAGE {
                match MessageRecord::parse(record.body) {
                    Some(m) => check_message(&m, channels, validators, &mut loose),
                    None => loose.problems.push((
                        Check::Chunks,
                        format!(
                            "the message record at byte {} is {} bytes, shorter than a message header",
                            record.offset,
                            record.body.len()
                        ),
                    )),
                }
            }
        }
        parts.push(loose);
    }
    parts
}

/// One message counted, parsed and validated into `scan`.
fn check_message(
    m: &MessageRecord<'_>,
    channels: &BTreeMap<u16, Arc<mcap::Channel<'static>>>,
    validators: &HashMap<u16, Arc<Validation>>,
    scan: &mut PartScan,
) {
    if !channels.contains_key(&m.channel_id) {
        let entry = scan
            .undeclared
            .entry(m.channel_id)
            .or_insert((0, m.log_time));
        entry.0 += 1;
        return;
    }
    let tally = scan.per_channel.entry(m.channel_id).or_default();
    tally.count(m.log_time);
    let validation = validators.get(&m.channel_id).map(|v| &**v);
    if matches!(validation, None | Some(Validation::NotChecked)) {
        return;
    }
    let value = match serde_json::from_slice::<serde_json::Value>(m.data) {
        Ok(value) => value,
        Err(e) => {
            tally.not_json += 1;
            tally.violation(m.log_time, String::new(), format!("not JSON: {e}"));
            return;
        }
    };
    let Some(Validation::Schema(validator)) = validation else {
        return;
    };
    if validator.is_valid(&value) {
        return;
    }
    tally.invalid += 1;
    if tally.violations.len() < VIOLATIONS_PER_CHANNEL
        && let Some(error) = validator.iter_errors(&value).next()
    {
        let path = error.instance_path().to_string();
        tally.violation(m.log_time, path, error.to_string());
    }
}

/// One chunk: decompressed and its CRC checked, its messages checked, its message indexes
/// (when the summary indexes it) against its messages.
fn scan_chunk(
    log: &LogFile,
    chunk: &Chunk,
    index: Option<&records::ChunkIndex>,
    channels: &BTreeMap<u16, Arc<mcap::Channel<'static>>>,
    validators: &HashMap<u16, Arc<Validation>>,
) -> PartScan {
    let mut scan = PartScan::default();
    let at = chunk.offset;
    let bytes = log.bytes();
    let mut buffer = Vec::new();
    let records =
        match structure::chunk_records(bytes, chunk, &mut buffer, log.layout().data_crc_failed) {
            Ok(records) => records,
            Err(e) => {
                scan.problems.push((
                    Check::Chunks,
                    format!(
                        "the chunk at byte {at}: {e}; its messages ({} to {}) are not checked",
                        Timestamp::from_nanos(chunk.message_start_time),
                        Timestamp::from_nanos(chunk.message_end_time)
                    ),
                ));
                return scan;
            }
        };
    // (offset within the chunk, channel, log time) of every message, in record order.
    let mut messages: Vec<(u64, u16, u64)> = Vec::new();
    let mut outside = 0u64;
    let framing = structure::for_each_inner(records, |r| {
        if r.opcode != op::MESSAGE {
            return Ok(());
        }
        let m = MessageRecord::parse(r.body).ok_or_else(|| {
            format!(
                "byte {} of its records: a message record of {} bytes",
                r.offset,
                r.body.len()
            )
        })?;
        if m.log_time < chunk.message_start_time || m.log_time > chunk.message_end_time {
            outside += 1;
        }
        messages.push((r.offset as u64, m.channel_id, m.log_time));
        check_message(&m, channels, validators, &mut scan);
        Ok(())
    });
    if let Err(e) = framing {
        scan.problems.push((
            Check::Chunks,
            format!("the chunk at byte {at}: {e}; the rest of it is not checked"),
        ));
    }
    if outside > 0 {
        scan.problems.push((
            Check::Chunks,
            format!(
                "the chunk at byte {at}: {outside} message(s) outside its time bounds {} to {}",
                Timestamp::from_nanos(chunk.message_start_time),
                Timestamp::from_nanos(chunk.message_end_time)
            ),
        ));
    }
    if let Some(index) = index {
        check_message_indexes(log, at, index, &messages, &mut scan);
    }
    scan
}

/// A chunk's message indexes against its messages: each entry at a message of its channel
/// and log time, and as many entries per channel as the chunk has messages.
fn check_message_indexes(
    log: &LogFile,
    at: u64,
    index: &records::ChunkIndex,
    messages: &[(u64, u16, u64)],
    scan: &mut PartScan,
) {
    if index.message_index_offsets.is_empty() {
        return;
    }
    let mut per_channel: BTreeMap<u16, u64> = BTreeMap::new();
    for &(_, channel, _) in messages {
        *per_channel.entry(channel).or_insert(0) += 1;
    }
    let bytes = log.bytes();
    let limit = log.layout().data_end as usize;
    for (&channel, &offset) in &index.message_index_offsets {
        let parsed = structure::record_at(bytes, offset as usize, limit)
            .ok()
            .flatten()
            .map(|r| structure::parse(&r));
        let entries = match parsed {
            Some(Ok(Record::MessageIndex(mi))) if mi.channel_id == channel => mi.records,
            Some(Ok(Record::MessageIndex(mi))) => {
                scan.problems.push((
                    Check::Indexes,
                    format!(
                        "the chunk at byte {at}: the message index at byte {offset} is for channel {} where the chunk index says {channel}",
                        mi.channel_id
                    ),
                ));
                continue;
            }
            Some(Err(e)) => {
                scan.problems.push((Check::Indexes, e));
                continue;
            }
            _ => {
                scan.problems.push((
                    Check::Indexes,
                    format!(
                        "the chunk at byte {at}: no message index at byte {offset} (channel {channel})"
                    ),
                ));
                continue;
            }
        };
        scan.index_entries += entries.len() as u64;
        let wrong = entries.iter().find(|e| {
            messages
                .binary_search_by_key(&e.offset, |&(o, _, _)| o)
                .map_or(true, |k| {
                    messages[k].1 != channel || messages[k].2 != e.log_time
                })
        });
        if let Some(e) = wrong {
            scan.problems.push((
                Check::Indexes,
                format!(
                    "the chunk at byte {at}: the message index of channel {channel} (at byte {offset}) has an entry at byte {} of the chunk's records, log time {}, where no message of that channel and time is",
                    e.offset,
                    Timestamp::from_nanos(e.log_time)
                ),
            ));
        }
        let held = per_channel.remove(&channel).unwrap_or(0);
        if held != entries.len() as u64 {
            scan.problems.push((
                Check::Indexes,
                format!(
                    "the chunk at byte {at}: the message index of channel {channel} lists {} messages and the chunk holds {held}",
                    entries.len()
                ),
            ));
        }
    }
    for (channel, held) in per_channel {
        scan.problems.push((
            Check::Indexes,
            format!(
                "the chunk at byte {at}: {held} message(s) of channel {channel} and no message index for it"
            ),
        ));
    }
}

/// The parts merged in file order.
#[derive(Default)]
struct Tally {
    per_channel: BTreeMap<u16, ChannelTally>,
    /// Every part was read whole.
    all_read: bool,
}

fn merge(log: &LogFile, parts: Vec<PartScan>, findings: &mut Findings) -> Tally {
    let mut tally = Tally {
        all_read: true,
        ..Tally::default()
    };
    let mut undeclared: BTreeMap<u16, (u64, u64)> = BTreeMap::new();
    let mut index_entries = 0u64;
    for part in parts {
        for (check, problem) in part.problems {
            tally.all_read &= check != Check::Chunks;
            findings.problem(check, problem);
        }
        for (id, t) in part.per_channel {
            tally.per_channel.entry(id).or_default().absorb(t);
        }
        for (id, (n, first)) in part.undeclared {
            let entry = undeclared.entry(id).or_insert((0, first));
            entry.0 += n;
        }
        index_entries += part.index_entries;
    }
    for (id, (n, first)) in undeclared {
        findings.problem(
            Check::Schemas,
            format!(
                "{n} message(s) on channel id {id}, which no channel record declares (the first at log time {}): their topic and schema are unknown, so they are not checked",
                Timestamp::from_nanos(first)
            ),
        );
    }
    let layout = log.layout();
    let with_crc = layout
        .chunks
        .iter()
        .filter(|c| c.uncompressed_crc != 0)
        .count();
    if with_crc < layout.chunks.len() {
        findings.note(
            Check::Chunks,
            format!(
                "{} of {} chunks have no CRC of their own (their writer stored 0)",
                layout.chunks.len() - with_crc,
                layout.chunks.len()
            ),
        );
    }
    let attachments = findings.checked.remove(&Check::Chunks);
    let mut chunks = format!(
        "{} chunks decompressed, {with_crc} with a CRC",
        layout.chunks.len()
    );
    if let Some(a) = attachments {
        chunks = format!("{chunks}; {a}");
    }
    findings.checked(Check::Chunks, chunks);
    let indexes = match log.summary() {
        Some(s) if !s.chunk_indexes.is_empty() => format!(
            "{} chunk indexes, {index_entries} message-index entries",
            s.chunk_indexes.len()
        ),
        Some(_) if !layout.chunks.is_empty() => {
            findings.note(
                Check::Indexes,
                "the summary has no chunk indexes: readers cannot seek by time or topic",
            );
            "no chunk indexes".into()
        }
        _ => "no indexes".into(),
    };
    findings.checked(Check::Indexes, indexes);
    tally
}

/// The summary's statistics against what the chunks hold.
fn check_statistics(log: &LogFile, tally: &Tally, findings: &mut Findings) {
    let Some(summary) = log.summary() else {
        findings.checked(Check::Statistics, "no summary".into());
        return;
    };
    let Some(stats) = &summary.stats else {
        findings.note(Check::Statistics, "the summary has no statistics record");
        findings.checked(Check::Statistics, "no statistics".into());
        return;
    };
    if !tally.all_read {
        findings.note(
            Check::Statistics,
            "not checked: some chunks could not be read (see the chunks check)",
        );
        findings.checked(Check::Statistics, "not checked".into());
        return;
    }
    let mut wrong = |what: &str, says: String, holds: String| {
        findings.problem(
            Check::Statistics,
            format!("the statistics give {what} as {says} and the file holds {holds}"),
        )
    };
    let messages: u64 = tally.per_channel.values().map(|c| c.messages).sum();
    if stats.message_count != messages {
        wrong(
            "the message count",
            stats.message_count.to_string(),
            messages.to_string(),
        );
    }
    let layout = log.layout();
    let counts = [
        (
            "the chunk count",
            stats.chunk_count as usize,
            layout.chunks.len(),
        ),
        (
            "the channel count",
            stats.channel_count as usize,
            summary.channels.len(),
        ),
        (
            "the schema count",
            stats.schema_count as usize,
            summary.schemas.len(),
        ),
        (
            "the attachment count",
            stats.attachment_count as usize,
            layout.attachments.len(),
        ),
        (
            "the metadata count",
            stats.metadata_count as usize,
            layout.metadata.len(),
        ),
    ];
    for (what, says, holds) in counts {
        if says != holds {
            wrong(what, says.to_string(), holds.to_string());
        }
    }
    let first = tally.per_channel.values().filter_map(|c| c.first_ns).min();
    let last = tally.per_channel.values().filter_map(|c| c.last_ns).max();
    if messages > 0 {
        let show = |t: u64| Timestamp::from_nanos(t).to_string();
        if Some(stats.message_start_time) != first {
            wrong(
                "the first log time",
                show(stats.message_start_time),
                first.map(show).unwrap_or_default(),
            );
        }
        if Some(stats.message_end_time) != last {
            wrong(
                "the last log time",
                show(stats.message_end_time),
                last.map(show).unwrap_or_default(),
            );
        }
    }
    if !stats.channel_message_counts.is_empty() {
        for (&id, channel) in &summary.channels {
            let says = stats.channel_message_counts.get(&id).copied().unwrap_or(0);
            let holds = tally.per_channel.get(&id).map_or(0, |c| c.messages);
            if says != holds {
                wrong(
                    &format!("the message count of `{}` (channel {id})", channel.topic),
                    says.to_string(),
                    holds.to_string(),
                );
            }
        }
    }
    findings.checked(
        Check::Statistics,
        format!(
            "{} messages, {} channel counts, times and record counts",
            stats.message_count,
            stats.channel_message_counts.len()
        ),
    );
}

/// Each channel's schema check, and its findings.
fn report_channels(
    channels: &BTreeMap<u16, Arc<mcap::Channel<'static>>>,
    validators: &HashMap<u16, Arc<Validation>>,
    tally: &Tally,
    findings: &mut Findings,
) -> Vec<ChannelReport> {
    let mut reports = Vec::new();
    let (mut validated_messages, mut validated_channels) = (0u64, 0usize);
    for (&id, channel) in channels {
        let t = tally.per_channel.get(&id).cloned().unwrap_or_default();
        let (schema, schema_encoding) = channel
            .schema
            .as_ref()
            .map(|s| (s.name.clone(), s.encoding.clone()))
            .unwrap_or_default();
        let validation = validators.get(&id).map(|v| &**v);
        let validated = matches!(validation, Some(Validation::Schema(_)));
        let topic = &channel.topic;
        let named = format!("`{topic}` (channel {id}, schema `{schema}`)");
        match validation {
            Some(Validation::NotChecked) | None => findings.note(
                Check::Schemas,
                format!(
                    "{named}: not schema-checked: message encoding `{}`, schema encoding `{schema_encoding}` (only json with jsonschema is)",
                    channel.message_encoding
                ),
            ),
            Some(Validation::JsonOnly) => findings.note(
                Check::Schemas,
                format!("{named}: JSON without a JSON Schema: parsed, not validated"),
            ),
            _ => {}
        }
        if validated {
            validated_channels += 1;
            validated_messages += t.messages;
        }
        if t.invalid > 0 || t.not_json > 0 {
            let mut parts = Vec::new();
            if t.invalid > 0 {
                parts.push(format!("{} break the schema", t.invalid));
            }
            if t.not_json > 0 {
                parts.push(format!("{} are not JSON", t.not_json));
            }
            let first: Vec<String> = t
                .violations
                .iter()
                .map(|v| {
                    let field = if v.instance_path.is_empty() {
                        "(message)".to_string()
                    } else {
                        format!("`{}`", v.instance_path)
                    };
                    format!("at log time {}: field {field}: {}", v.log_time, v.message)
                })
                .collect();
            findings.problem(
                Check::Schemas,
                format!(
                    "{named}: of {} messages, {}; {}",
                    t.messages,
                    parts.join(" and "),
                    first.join("; ")
                ),
            );
        }
        reports.push(ChannelReport {
            id,
            topic: topic.clone(),
            schema,
            schema_encoding,
            message_encoding: channel.message_encoding.clone(),
            messages: t.messages,
            validated,
            invalid: t.invalid,
            not_json: t.not_json,
            violations: t.violations,
        });
    }
    findings.checked(
        Check::Schemas,
        format!(
            "{validated_messages} messages of {validated_channels} of {} channels validated",
            channels.len()
        ),
    );
    reports
}

/// The schema name the catalogue gives `topic` (docs/channels.md), `None` for a topic it
/// does not list.
pub fn catalogue_schema(topic: &str) -> Option<&'static str> {
    let fixed = match topic {
        topics::TRUTH_ATTITUDE | topics::TRUTH_ATTITUDE_AT_TIMES => AttitudeMsg::SCHEMA_NAME,
        topics::TRUTH_HORIZONTAL => HorizontalAttitudeMsg::SCHEMA_NAME,
        topics::TRUTH_GYRO_BIAS_A | topics::TRUTH_GYRO_BIAS_B => GyroBiasTruthMsg::SCHEMA_NAME,
        topics::GPS => GpsPositionMsg::SCHEMA_NAME,
        topics::GPS_FIX => LocationFixMsg::SCHEMA_NAME,
        topics::GYRO_A | topics::GYRO_B => GyroRatesMsg::SCHEMA_NAME,
        topics::RECONSTRUCTION_ATTITUDE
        | topics::RECONSTRUCTION_FORWARD
        | topics::RECONSTRUCTION_BACKWARD => AttitudeEstimateMsg::SCHEMA_NAME,
        topics::RECONSTRUCTION_RESIDUALS => ResidualMsg::SCHEMA_NAME,
        topics::RECONSTRUCTION_GYRO_BIAS => GyroBiasMsg::SCHEMA_NAME,
        topics::TF => FrameTransformMsg::SCHEMA_NAME,
        topics::EVALUATION_PARENT_DIFFERENCE => EvaluationDifferenceMsg::SCHEMA_NAME,
        topics::EVALUATION_THROWS => EvaluationThrowMsg::SCHEMA_NAME,
        topics::REALTIME_ATTITUDE => RealtimeAttitudeMsg::SCHEMA_NAME,
        _ => "",
    };
    if !fixed.is_empty() {
        return Some(fixed);
    }
    if topic.starts_with("/coarse/") {
        return Some(CoarseReadingMsg::SCHEMA_NAME);
    }
    if topic.starts_with("/realtime/sensor/") {
        return Some(RealtimeSensorMsg::SCHEMA_NAME);
    }
    let camera = topic
        .strip_prefix("/star_camera/")
        .and_then(|rest| rest.split_once('/'))
        .filter(|(n, _)| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()));
    match camera {
        Some((_, "solution")) => Some(StarCameraSolutionMsg::SCHEMA_NAME),
        Some((_, "trigger")) => Some(StarCameraTriggerMsg::SCHEMA_NAME),
        _ => None,
    }
}

/// For a flight log: what `reconstruct` needs and the log lacks, and catalogue topics
/// under another schema. Returns whether the log is a flight log.
fn check_catalogue(log: &LogFile, channels: &[ChannelReport], findings: &mut Findings) -> bool {
    let mut messages_by_topic: BTreeMap<String, u64> = BTreeMap::new();
    for c in channels {
        *messages_by_topic.entry(c.topic.clone()).or_insert(0) += c.messages;
    }
    let Some(missing) = missing_inputs(&messages_by_topic) else {
        findings.note(
            Check::Catalogue,
            "not a flight log (no gyro or star-camera solution channel): the catalogue is not checked",
        );
        findings.checked(Check::Catalogue, "not a flight log".into());
        return false;
    };
    for need in &missing {
        findings.problem(Check::Catalogue, format!("reconstruct needs {need}"));
    }
    for c in channels {
        if let Some(expected) = catalogue_schema(&c.topic)
            && (c.schema != expected || c.message_encoding != "json")
        {
            findings.problem(
                Check::Catalogue,
                format!(
                    "`{}` is carried with schema `{}` ({}), where the catalogue (docs/channels.md) gives `{expected}` (json): gyrostar cannot read it",
                    c.topic, c.schema, c.message_encoding
                ),
            );
        }
    }
    // The metadata record of the data section; none when its CRC fails (the reader says so).
    let metadata = log.metadata_records().unwrap_or_default();
    let file = format!("{}: ", log.path().display());
    for finding in log.take_findings() {
        let said = finding.strip_prefix(&file).unwrap_or(&finding);
        findings.note(Check::Catalogue, said);
    }
    let instrument = metadata
        .iter()
        .rev()
        .find(|(name, _)| name == "instrument")
        .map(|(_, r)| r);
    let mut keys = 0;
    if let Some(gyro_box) = reconstruct_box(&messages_by_topic) {
        let lacking = missing_instrument_keys(instrument, gyro_box);
        keys = lacking.len();
        if !lacking.is_empty() {
            let what = if instrument.is_none() {
                "no `instrument` record".to_string()
            } else {
                "the `instrument` record lacks keys".to_string()
            };
            findings.problem(
                Check::Catalogue,
                format!(
                    "{what}: reconstruct needs {} (or a --config that sets them) — add it with `gyrostar metadata LOG set instrument KEY=VALUE… -o OUT`",
                    lacking.join(", ")
                ),
            );
        }
    }
    findings.checked(
        Check::Catalogue,
        format!(
            "a flight log: {} input(s) and {keys} instrument key(s) missing",
            missing.len()
        ),
    );
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::writer::{LogWriter, Provenance, WriterOptions};

    fn no_progress(_: u64, _: u64) {}

    /// A log of gyro rates on `/team/rates` (not a flight log: no catalogue topic) over many
    /// 4 KiB chunks (seconds 1 to 51 at 100 Hz).
    fn many_chunks(dir: &Path) -> std::path::PathBuf {
        let path = dir.join("chunks.mcap");
        let options = WriterOptions {
            chunk_size_bytes: 4096,
            ..WriterOptions::default()
        };
        let mut log =
            LogWriter::create_with(&path, &[], Provenance::default(), options).expect("create");
        let mut gyro = log.channel::<GyroRatesMsg>("/team/rates").expect("channel");
        for k in 0..5000u64 {
            let t = Timestamp::from_nanos(1_000_000_000 + k * 10_000_000);
            let rate_rad_s = [k as f64 * 1e-7, -1e-6, 0.1 / (k + 1) as f64];
            log.write(&mut gyro, t, t, &GyroRatesMsg { rate_rad_s })
                .expect("write");
        }
        log.finish().expect("finish");
        path
    }

    #[test]
    fn the_catalogue_names_each_topics_schema() {
        assert_eq!(catalogue_schema("/gyro/B"), Some("gyrostar.GyroRates"));
        assert_eq!(
            catalogue_schema("/star_camera/12/solution"),
            Some("gyrostar.StarCameraSolution")
        );
        assert_eq!(
            catalogue_schema("/star_camera/0/trigger"),
            Some("gyrostar.StarCameraTrigger")
        );
        assert_eq!(
            catalogue_schema("/coarse/sun_sensor"),
            Some("gyrostar.CoarseReading")
        );
        assert_eq!(catalogue_schema("/tf"), Some("foxglove.FrameTransform"));
        assert_eq!(catalogue_schema("/star_camera/x/solution"), None);
        assert_eq!(catalogue_schema("/star_camera//solution"), None);
        assert_eq!(catalogue_schema("/diagnostics"), None);
        // Every fixed topic of the catalogue has one.
        for topic in topics::catalogue() {
            assert!(catalogue_schema(&topic).is_some(), "{topic}");
        }
    }

    #[test]
    fn findings_are_bounded_per_check_and_ordered_by_check() {
        let mut findings = Findings::new(Path::new("f.mcap"));
        findings.note(Check::Catalogue, "a note");
        for k in 0..(FINDINGS_PER_CHECK + 5) {
            findings.problem(Check::Chunks, format!("chunk {k}"));
        }
        findings.problem(Check::Structure, "cut short");
        let (checks, kept) = findings.finish();
        let chunks = checks
            .iter()
            .find(|c| c.check == Check::Chunks)
            .expect("chunks");
        assert_eq!(chunks.problems, FINDINGS_PER_CHECK + 5);
        assert!(!chunks.passed);
        assert!(
            checks
                .iter()
                .find(|c| c.check == Check::Catalogue)
                .is_some_and(|c| c.passed && c.notes == 1)
        );
        assert_eq!(kept[0].message, "f.mcap: cut short");
        assert_eq!(kept[1].message, "f.mcap: chunk 0");
        assert_eq!(
            kept[FINDINGS_PER_CHECK].message,
            format!("f.mcap: chunk {}", FINDINGS_PER_CHECK - 1)
        );
        assert_eq!(
            kept[FINDINGS_PER_CHECK + 1].message,
            "f.mcap: and 5 more problems of the chunks check"
        );
        assert_eq!(kept.last().map(|f| f.severity), Some(Severity::Note));
    }

    #[test]
    fn messages_are_counted_parsed_and_validated() {
        let schema = Arc::new(mcap::Schema {
            id: 1,
            name: GyroRatesMsg::SCHEMA_NAME.into(),
            encoding: "jsonschema".into(),
            data: GyroRatesMsg::SCHEMA_JSON.as_bytes().to_vec().into(),
        });
        let channel = Arc::new(mcap::Channel {
            id: 3,
            topic: topics::GYRO_A.into(),
            schema: Some(schema),
            message_encoding: "json".into(),
            metadata: BTreeMap::new(),
        });
        let channels = BTreeMap::from([(3u16, channel)]);
        let mut findings = Findings::new(Path::new("f.mcap"));
        let validators = compile_schemas(&channels, &mut findings);
        let mut scan = PartScan::default();
        let bodies: [(u16, u64, &[u8]); 5] = [
            (3, 10, br#"{"rate_rad_s":[0.0,1.0,2.0]}"#),
            (3, 20, br#"{"rate_rad_s":[0.0,"x",2.0]}"#),
            (3, 30, br#"{"rate_rad_s":[0.0,1.0]}"#),
            (3, 40, b"{not json"),
            (9, 50, br#"{"rate_rad_s":[0.0,1.0,2.0]}"#),
        ];
        for (channel_id, log_time, data) in bodies {
            let m = MessageRecord {
                channel_id,
                sequence: 0,
                log_time,
                publish_time: log_time,
                data,
            };
            check_message(&m, &channels, &validators, &mut scan);
        }
        let t = &scan.per_channel[&3];
        assert_eq!((t.messages, t.invalid, t.not_json), (4, 2, 1));
        assert_eq!((t.first_ns, t.last_ns), (Some(10), Some(40)));
        assert_eq!(t.violations.len(), VIOLATIONS_PER_CHANNEL);
        assert_eq!(t.violations[0].instance_path, "/rate_rad_s/1");
        assert_eq!(t.violations[0].log_time_ns, 20);
        assert_eq!(t.violations[1].instance_path, "/rate_rad_s");
        assert!(
            t.violations[2].message.starts_with("not JSON"),
            "{:?}",
            t.violations
        );
        assert_eq!(scan.undeclared[&9], (1, 50));
    }

    #[test]
    fn a_schema_that_does_not_compile_is_a_problem_naming_it() {
        let schema = mcap::Schema {
            id: 4,
            name: "team.Broken".into(),
            encoding: "jsonschema".into(),
            data: br#"{"type": "no-such-type"}"#.to_vec().into(),
        };
        let mut findings = Findings::new(Path::new("f.mcap"));
        assert!(matches!(
            compile(&schema, &mut findings),
            Validation::Broken
        ));
        let (_, kept) = findings.finish();
        assert_eq!(kept.len(), 1);
        assert!(
            kept[0].severity == Severity::Problem
                && kept[0]
                    .message
                    .contains("`team.Broken` (id 4) does not compile"),
            "{kept:?}"
        );
    }

    #[test]
    fn damaged_chunks_are_reported_in_file_order_whatever_the_thread_count() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = many_chunks(dir.path());
        let clean = diagnose(&path, &no_progress).expect("diagnose");
        assert!(clean.passed, "{:#?}", clean.findings);
        assert_eq!(clean.messages, 5000);
        let chunks = LogFile::open(&path).expect("open").layout().chunks.clone();
        assert!(chunks.len() > 20);
        let mut bytes = std::fs::read(&path).expect("read");
        for chunk in [&chunks[3], &chunks[17]] {
            for b in &mut bytes[chunk.data.start + 40..chunk.data.start + 104] {
                *b = !*b;
            }
        }
        let damaged = dir.path().join("damaged.mcap");
        std::fs::write(&damaged, &bytes).expect("write");
        let run = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .expect("pool")
                .install(|| diagnose(&damaged, &no_progress))
                .expect("diagnose")
        };
        let one = run(1);
        assert_eq!(one, run(3));
        assert!(!one.passed);
        let chunk_problems: Vec<&str> = one
            .findings
            .iter()
            .filter(|f| f.check == Check::Chunks && f.severity == Severity::Problem)
            .map(|f| f.message.as_str())
            .collect();
        assert_eq!(chunk_problems.len(), 2, "{chunk_problems:#?}");
        for (problem, chunk) in chunk_problems.iter().zip([&chunks[3], &chunks[17]]) {
            assert!(
                problem.contains(&format!("the chunk at byte {}:", chunk.offset)),
                "{problem}"
            );
        }
        // The chunks left unread are not counted again as statistics that disagree.
        let statistics = one
            .checks
            .iter()
            .find(|c| c.check == Check::Statistics)
            .expect("statistics");
        assert_eq!(statistics.problems, 0, "{statistics:?}");
    }
}
