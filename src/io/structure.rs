//! The record structure of an MCAP file, checked before anything trusts it.
//!
//! [`Layout::scan`] walks the top-level records from the start magic to the end magic:
//! every length against the bytes that remain (before anything is allocated from it),
//! the data-section CRC (data end record) and the summary-section CRC (footer) where the
//! file has them, and the summary's indexes against the records they point to: each chunk
//! index at a chunk record of the same length, sizes, compression and time bounds, each
//! message index offset at a message index record, each metadata and attachment index at
//! its record. What the summary holds (schemas, channels, chunk, metadata and attachment
//! indexes, statistics) is parsed from bounded record bodies with [`mcap::parse_record`].
//!
//! Chunk contents are checked where a chunk is decompressed ([`chunk_records`], [`for_each_inner`]): its size,
//! its CRC (when the writer stored one), and the framing of every record inside it.
//!
//! The result says how the file ends ([`End`]): complete, cut short (no end magic: the
//! recording stopped, or the copy is partial), or damaged at a byte, with the reason.
//! Readers decide what to do with that ([`crate::io::reader::ReadPolicy`]).

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::ops::Range;
use std::sync::Arc;

use mcap::records::{self, Record, op};

/// The MCAP magic, at both ends of a file.
pub const MAGIC: &[u8] = b"\x89MCAP0\r\n";

/// An opcode and a length: the head of every record.
const RECORD_HEAD: usize = 9;

/// The largest chunk gyrostar decompresses (its writer's chunks are a few MB; other
/// writers' up to some hundreds): a guard against a damaged size field.
pub const MAX_UNCOMPRESSED_CHUNK: u64 = 1 << 32;

/// One top-level record, its body bounded by the file.
#[derive(Clone, Copy, Debug)]
pub struct RawRecord<'a> {
    /// The byte offset of its opcode.
    pub offset: u64,
    pub opcode: u8,
    pub body: &'a [u8],
}

impl RawRecord<'_> {
    /// The offset just past it.
    pub fn end(&self) -> u64 {
        self.offset + (RECORD_HEAD + self.body.len()) as u64
    }
}

/// Why a walk of records stopped early.
#[derive(Clone, Debug, PartialEq)]
pub struct Stop {
    /// Where the record that could not be read starts.
    pub offset: u64,
    pub reason: String,
}

/// Reads the record at `pos` of `bytes[..limit]`: `Ok(None)` at exactly `limit`.
pub fn record_at(bytes: &[u8], pos: usize, limit: usize) -> Result<Option<RawRecord<'_>>, Stop> {
    if pos == limit {
        return Ok(None);
    }
    let stop = |reason: String| Stop {
        offset: pos as u64,
        reason,
    };
    let Some(head) = bytes
        .get(pos..pos + RECORD_HEAD)
        .filter(|_| pos + RECORD_HEAD <= limit)
    else {
        return Err(stop(format!(
            "a record head needs {RECORD_HEAD} bytes and {} remain",
            limit.saturating_sub(pos)
        )));
    };
    let opcode = head[0];
    let mut len_bytes = [0u8; 8];
    len_bytes.copy_from_slice(&head[1..]);
    let len = u64::from_le_bytes(len_bytes);
    let remaining = (limit - pos - RECORD_HEAD) as u64;
    if len > remaining {
        return Err(stop(format!(
            "a record (opcode 0x{opcode:02x}) says it is {len} bytes long and {remaining} remain"
        )));
    }
    let body_start = pos + RECORD_HEAD;
    Ok(Some(RawRecord {
        offset: pos as u64,
        opcode,
        body: &bytes[body_start..body_start + len as usize],
    }))
}

/// Parses a bounded record body with the `mcap` crate; a panic inside it (which should
/// not happen on a bounded body, but the crate is not ours) becomes an error.
pub fn parse<'a>(record: &RawRecord<'a>) -> Result<Record<'a>, String> {
    // Borrowed from the file: a chunk's data is not copied to read its header.
    let body = record.body;
    let parsed = std::panic::catch_unwind(|| mcap::parse_record(record.opcode, body));
    match parsed {
        Ok(Ok(r)) => Ok(r),
        Ok(Err(e)) => Err(format!(
            "the record at byte {} (opcode 0x{:02x}) does not parse: {e}",
            record.offset, record.opcode
        )),
        Err(_) => Err(format!(
            "the record at byte {} (opcode 0x{:02x}) made the MCAP parser panic",
            record.offset, record.opcode
        )),
    }
}

/// A chunk record as found in the data section.
#[derive(Clone, Debug, PartialEq)]
pub struct Chunk {
    /// The offset of the chunk record's opcode.
    pub offset: u64,
    /// The whole record's length (opcode and length prefix included).
    pub record_length: u64,
    pub message_start_time: u64,
    pub message_end_time: u64,
    pub uncompressed_size: u64,
    /// 0: the writer stored no CRC.
    pub uncompressed_crc: u32,
    /// "" (none), "zstd", "lz4", …
    pub compression: String,
    /// Where its compressed records are in the file.
    pub data: Range<usize>,
}

/// A metadata record found in the data section.
#[derive(Clone, Debug)]
pub struct MetadataRecord {
    pub offset: u64,
    pub record_length: u64,
    pub name: String,
    pub metadata: BTreeMap<String, String>,
}

/// An attachment found in the data section.
#[derive(Clone, Debug)]
pub struct AttachmentRecord {
    pub offset: u64,
    pub record_length: u64,
    pub name: String,
    pub media_type: String,
    pub bytes: u64,
}

/// How the file ends.
#[derive(Clone, Debug, PartialEq)]
pub enum End {
    /// Footer, summary (if any) and end magic, all consistent.
    Complete,
    /// No end magic: cut short, the records read as far as `at`.
    CutShort { at: u64, reason: String },
    /// The end magic is there but a record, a CRC or an index is wrong.
    Damaged { at: u64, reason: String },
}

/// What a scan of the top-level records found.
#[derive(Clone, Debug)]
pub struct Layout {
    /// The header's library and profile.
    pub library: String,
    pub profile: String,
    /// The data section's chunks, in file order.
    pub chunks: Vec<Chunk>,
    pub metadata: Vec<MetadataRecord>,
    pub attachments: Vec<AttachmentRecord>,
    /// Messages, schemas or channels outside chunks.
    pub unchunked_records: bool,
    /// The summary, when the file has one and it checks out (its CRC, and its indexes
    /// against the data section). With damage in the data section ([`Layout::end`]) its
    /// channels still name the intact part's messages, but its indexes are not used.
    pub summary: Option<mcap::Summary>,
    /// Where the records of the data section end (the data end record, or where the walk
    /// stopped).
    pub data_end: u64,
    pub end: End,
    /// The data-section CRC failed: the records outside chunks (metadata, attachments),
    /// which have no CRC of their own, cannot be trusted.
    pub data_crc_failed: bool,
}

impl Layout {
    /// Walks `bytes` (which start with the magic: the caller checked).
    pub fn scan(bytes: &[u8]) -> Layout {
        let complete_ends = bytes.len() >= 2 * MAGIC.len() && bytes.ends_with(MAGIC);
        let mut layout = Layout {
            library: String::new(),
            profile: String::new(),
            chunks: Vec::new(),
            metadata: Vec::new(),
            attachments: Vec::new(),
            unchunked_records: false,
            summary: None,
            data_end: MAGIC.len() as u64,
            end: End::Complete,
            data_crc_failed: false,
        };
        // Without the end magic the last record may be cut anywhere: walk to the file's
        // end. With it, the records stop before the end magic.
        let limit = if complete_ends {
            bytes.len() - MAGIC.len()
        } else {
            bytes.len()
        };
        let damaged = |at: u64, reason: String| {
            if complete_ends {
                End::Damaged { at, reason }
            } else {
                End::CutShort { at, reason }
            }
        };
        let mut message_indexes = BTreeSet::new();
        let mut pos = MAGIC.len();
        let mut first = true;
        let data_end = loop {
            let record = match record_at(bytes, pos, limit) {
                Ok(Some(r)) => r,
                Ok(None) => {
                    layout.data_end = pos as u64;
                    layout.end = damaged(
                        pos as u64,
                        "the records end without a data end record".into(),
                    );
                    return layout;
                }
                Err(stop) => {
                    layout.data_end = stop.offset;
                    layout.end = damaged(stop.offset, stop.reason);
                    return layout;
                }
            };
            if first && record.opcode != op::HEADER {
                layout.end = damaged(
                    record.offset,
                    format!(
                        "the first record is opcode 0x{:02x}, not a header",
                        record.opcode
                    ),
                );
                return layout;
            }
            first = false;
            if let Err(reason) = layout.take_data_record(&record, &mut message_indexes) {
                layout.data_end = record.offset;
                layout.end = damaged(record.offset, reason);
                return layout;
            }
            pos = record.end() as usize;
            if record.opcode == op::DATA_END {
                break record;
            }
        };
        layout.data_end = data_end.offset;
        if !complete_ends {
            layout.end = End::CutShort {
                at: bytes.len() as u64,
                reason: "the file ends after the data section, without footer and end magic".into(),
            };
            return layout;
        }
        // The data-section CRC: every byte from the start of the file to the data end
        // record.
        if let Ok(Record::DataEnd(end)) = parse(&data_end)
            && end.data_section_crc != 0
        {
            let computed = crc32(&bytes[..data_end.offset as usize]);
            if computed != end.data_section_crc {
                layout.data_crc_failed = true;
                // The first damage is the one reported; the summary may still be sound
                // (it has its own CRC), and then names the channels of the intact part.
                layout.end = End::Damaged {
                    at: data_end.offset,
                    reason: format!(
                        "the data section fails its CRC (stored {:08x}, computed {computed:08x})",
                        end.data_section_crc
                    ),
                };
            }
        }
        match read_summary(
            bytes,
            data_end.end() as usize,
            limit,
            &layout,
            &message_indexes,
        ) {
            Ok(summary) => layout.summary = summary,
            Err(stop) if layout.end == End::Complete => {
                layout.end = End::Damaged {
                    at: stop.offset,
                    reason: stop.reason,
                }
            }
            Err(_) => {}
        }
        layout
    }

    /// Takes one record of the data section.
    fn take_data_record(
        &mut self,
        record: &RawRecord<'_>,
        message_indexes: &mut BTreeSet<u64>,
    ) -> Result<(), String> {
        match record.opcode {
            op::HEADER => {
                if let Record::Header(h) = parse(record)? {
                    self.library = h.library;
                    self.profile = h.profile;
                }
            }
            op::CHUNK => {
                let Record::Chunk { header, .. } = parse(record)? else {
                    return Err("a chunk record that is not a chunk".into());
                };
                let data_len = usize::try_from(header.compressed_size).unwrap_or(usize::MAX);
                let data_end = record.end() as usize;
                let data_start = data_end
                    .checked_sub(data_len)
                    .ok_or_else(|| format!("the chunk at byte {} is too short", record.offset))?;
                self.chunks.push(Chunk {
                    offset: record.offset,
                    record_length: record.end() - record.offset,
                    message_start_time: header.message_start_time,
                    message_end_time: header.message_end_time,
                    uncompressed_size: header.uncompressed_size,
                    uncompressed_crc: header.uncompressed_crc,
                    compression: header.compression,
                    data: data_start..data_end,
                });
                // The compressed data ends the record: anything after it is not a chunk.
                let header_len = record.body.len() - data_len;
                if header_len < 8 + 8 + 8 + 4 + 4 + 8 {
                    return Err(format!("the chunk at byte {} is too short", record.offset));
                }
            }
            // Its entries are not read here (a reader that uses them bounds them itself).
            op::MESSAGE_INDEX => {
                message_indexes.insert(record.offset);
            }
            op::METADATA => {
                if let Record::Metadata(m) = parse(record)? {
                    self.metadata.push(MetadataRecord {
                        offset: record.offset,
                        record_length: record.end() - record.offset,
                        name: m.name,
                        metadata: m.metadata,
                    });
                }
            }
            op::ATTACHMENT => {
                if let Record::Attachment { header, data, .. } = parse(record)? {
                    self.attachments.push(AttachmentRecord {
                        offset: record.offset,
                        record_length: record.end() - record.offset,
                        name: header.name,
                        media_type: header.media_type,
                        bytes: data.len() as u64,
                    });
                }
            }
            op::SCHEMA | op::CHANNEL | op::MESSAGE => {
                parse(record)?;
                self.unchunked_records = true;
            }
            op::DATA_END => {
                parse(record)?;
            }
            op::FOOTER => return Err("a footer before the data end record".into()),
            // Summary records in the data section, and records of unknown opcodes (the
            // spec lets readers skip them).
            _ => {}
        }
        Ok(())
    }
}

/// Reads the summary section `bytes[start..limit]` (the footer is its last record) and
/// checks it against the data section. `Ok(None)`: the file has no summary.
fn read_summary(
    bytes: &[u8],
    start: usize,
    limit: usize,
    layout: &Layout,
    message_indexes: &BTreeSet<u64>,
) -> Result<Option<mcap::Summary>, Stop> {
    let mut schemas: HashMap<u16, Arc<mcap::Schema<'static>>> = HashMap::new();
    let mut channel_records: Vec<records::Channel> = Vec::new();
    let mut summary = mcap::Summary::default();
    let mut summary_records = 0usize;
    let mut pos = start;
    let footer = loop {
        let record = match record_at(bytes, pos, limit)? {
            Some(r) => r,
            None => {
                return Err(Stop {
                    offset: pos as u64,
                    reason: "the file has no footer before its end magic".into(),
                });
            }
        };
        let stop = |reason: String| Stop {
            offset: record.offset,
            reason,
        };
        pos = record.end() as usize;
        if record.opcode == op::FOOTER {
            if pos != limit {
                return Err(stop(format!(
                    "{} bytes between the footer and the end magic",
                    limit - pos
                )));
            }
            break record;
        }
        summary_records += 1;
        match parse(&record).map_err(stop)? {
            Record::Schema { header, data } => {
                schemas.insert(header.id, schema_of(header, data));
            }
            Record::Channel(c) => channel_records.push(c),
            Record::ChunkIndex(index) => summary.chunk_indexes.push(index),
            Record::AttachmentIndex(index) => summary.attachment_indexes.push(index),
            Record::MetadataIndex(index) => summary.metadata_indexes.push(index),
            Record::Statistics(stats) => summary.stats = Some(stats),
            _ => {}
        }
    };
    let Ok(Record::Footer(f)) = parse(&footer) else {
        return Err(Stop {
            offset: footer.offset,
            reason: "the footer does not parse".into(),
        });
    };
    if f.summary_crc != 0 {
        // From the start of the summary section to the footer's summary_offset_start.
        let crc_end = footer.offset as usize + RECORD_HEAD + 16;
        let computed = crc32(&bytes[start..crc_end]);
        if computed != f.summary_crc {
            return Err(Stop {
                offset: start as u64,
                reason: format!(
                    "the summary section fails its CRC (stored {:08x}, computed {computed:08x})",
                    f.summary_crc
                ),
            });
        }
    }
    let expected_start = if summary_records == 0 {
        0
    } else {
        start as u64
    };
    if f.summary_start != expected_start {
        return Err(Stop {
            offset: footer.offset,
            reason: format!(
                "the footer says the summary starts at byte {} and it starts at byte {expected_start}",
                f.summary_start
            ),
        });
    }
    if summary_records == 0 {
        return Ok(None);
    }
    for c in channel_records {
        let schema = if c.schema_id == 0 {
            None
        } else {
            Some(schemas.get(&c.schema_id).cloned().ok_or_else(|| Stop {
                offset: start as u64,
                reason: format!(
                    "channel {} (`{}`) names schema {}, which the summary does not hold",
                    c.id, c.topic, c.schema_id
                ),
            })?)
        };
        summary.channels.insert(c.id, channel_of(c, schema));
    }
    summary.schemas = schemas;
    check_indexes(&summary, layout, message_indexes)?;
    Ok(Some(summary))
}

/// A schema record as the `mcap` crate's shared schema.
pub fn schema_of(
    header: records::SchemaHeader,
    data: std::borrow::Cow<'_, [u8]>,
) -> Arc<mcap::Schema<'static>> {
    Arc::new(mcap::Schema {
        id: header.id,
        name: header.name,
        encoding: header.encoding,
        data: data.into_owned().into(),
    })
}

/// A channel record, with its schema, as the `mcap` crate's shared channel.
pub fn channel_of(
    c: records::Channel,
    schema: Option<Arc<mcap::Schema<'static>>>,
) -> Arc<mcap::Channel<'static>> {
    Arc::new(mcap::Channel {
        id: c.id,
        topic: c.topic,
        schema,
        message_encoding: c.message_encoding,
        metadata: c.metadata,
    })
}

/// Every index of the summary against the record it points to.
fn check_indexes(
    summary: &mcap::Summary,
    layout: &Layout,
    message_indexes: &BTreeSet<u64>,
) -> Result<(), Stop> {
    let bad = |offset: u64, reason: String| Err(Stop { offset, reason });
    if !summary.chunk_indexes.is_empty() && summary.chunk_indexes.len() != layout.chunks.len() {
        return bad(
            0,
            format!(
                "the summary indexes {} chunks and the data section holds {}",
                summary.chunk_indexes.len(),
                layout.chunks.len()
            ),
        );
    }
    let by_offset: HashMap<u64, &Chunk> = layout.chunks.iter().map(|c| (c.offset, c)).collect();
    for index in &summary.chunk_indexes {
        let at = index.chunk_start_offset;
        let Some(chunk) = by_offset.get(&at) else {
            return bad(
                at,
                format!("a chunk index points at byte {at}, where no chunk starts"),
            );
        };
        let same = chunk.record_length == index.chunk_length
            && chunk.data.len() as u64 == index.compressed_size
            && chunk.uncompressed_size == index.uncompressed_size
            && chunk.compression == index.compression
            && chunk.message_start_time == index.message_start_time
            && chunk.message_end_time == index.message_end_time;
        if !same {
            return bad(
                at,
                format!("the chunk at byte {at} differs from its index in the summary"),
            );
        }
        for (&channel, &offset) in &index.message_index_offsets {
            if !message_indexes.contains(&offset) {
                return bad(
                    at,
                    format!(
                        "the chunk at byte {at}: the message index of channel {channel} points at byte {offset}, where no message index starts"
                    ),
                );
            }
            if !summary.channels.contains_key(&channel) {
                return bad(
                    at,
                    format!(
                        "the chunk at byte {at} indexes channel {channel}, which the summary does not declare"
                    ),
                );
            }
        }
    }
    let metadata: HashMap<u64, &MetadataRecord> =
        layout.metadata.iter().map(|m| (m.offset, m)).collect();
    for index in &summary.metadata_indexes {
        match metadata.get(&index.offset) {
            Some(m) if m.record_length == index.length && m.name == index.name => {}
            _ => {
                return bad(
                    index.offset,
                    format!(
                        "the metadata index of `{}` points at byte {}, where that record is not",
                        index.name, index.offset
                    ),
                );
            }
        }
    }
    let attachments: HashMap<u64, &AttachmentRecord> =
        layout.attachments.iter().map(|a| (a.offset, a)).collect();
    for index in &summary.attachment_indexes {
        match attachments.get(&index.offset) {
            Some(a) if a.record_length == index.length && a.name == index.name => {}
            _ => {
                return bad(
                    index.offset,
                    format!(
                        "the attachment index of `{}` points at byte {}, where that record is not",
                        index.name, index.offset
                    ),
                );
            }
        }
    }
    Ok(())
}

/// CRC-32 (the MCAP one: ISO-HDLC, as `crc32fast`) of `bytes`, in parallel pieces.
pub fn crc32(bytes: &[u8]) -> u32 {
    use rayon::prelude::*;
    const PIECE: usize = 8 << 20;
    if bytes.len() <= PIECE {
        return crc32fast::hash(bytes);
    }
    let hashers: Vec<crc32fast::Hasher> = bytes
        .par_chunks(PIECE)
        .map(|piece| {
            let mut h = crc32fast::Hasher::new();
            h.update(piece);
            h
        })
        .collect();
    let mut total = crc32fast::Hasher::new();
    for h in hashers {
        total.combine(&h);
    }
    total.finalize()
}

/// One record inside a decompressed chunk.
#[derive(Clone, Copy, Debug)]
pub struct InnerRecord<'a> {
    /// Its offset within the chunk's records.
    pub offset: usize,
    pub opcode: u8,
    pub body: &'a [u8],
}

/// A message record's header and data, from a bounded body.
#[derive(Clone, Copy, Debug)]
pub struct MessageRecord<'a> {
    pub channel_id: u16,
    pub sequence: u32,
    pub log_time: u64,
    pub publish_time: u64,
    pub data: &'a [u8],
}

impl<'a> MessageRecord<'a> {
    /// The message in `body`, `None` if it is shorter than a message header.
    pub fn parse(body: &'a [u8]) -> Option<Self> {
        let head = body.get(..22)?;
        let le64 = |b: &[u8]| {
            let mut x = [0u8; 8];
            x.copy_from_slice(b);
            u64::from_le_bytes(x)
        };
        Some(MessageRecord {
            channel_id: u16::from_le_bytes([head[0], head[1]]),
            sequence: u32::from_le_bytes([head[2], head[3], head[4], head[5]]),
            log_time: le64(&head[6..14]),
            publish_time: le64(&head[14..22]),
            data: &body[22..],
        })
    }
}

/// Decompresses `chunk` from `bytes` into `buffer` (when compressed) and checks its size
/// and CRC; returns its records' bytes. `unverified_without_crc`: the data-section CRC
/// failed, so a chunk without a CRC of its own cannot be trusted.
pub fn chunk_records<'a>(
    bytes: &'a [u8],
    chunk: &Chunk,
    buffer: &'a mut Vec<u8>,
    unverified_without_crc: bool,
) -> Result<&'a [u8], String> {
    let compressed = bytes
        .get(chunk.data.clone())
        .ok_or_else(|| "its data runs past the end of the file".to_string())?;
    let records: &[u8] = match chunk.compression.as_str() {
        "" => compressed,
        "zstd" => {
            if chunk.uncompressed_size > MAX_UNCOMPRESSED_CHUNK {
                return Err(format!(
                    "it says it holds {} bytes uncompressed, more than gyrostar reads in one chunk ({MAX_UNCOMPRESSED_CHUNK})",
                    chunk.uncompressed_size
                ));
            }
            // The frame says its own size: a damaged size field does not allocate.
            if let Ok(Some(n)) = zstd::zstd_safe::get_frame_content_size(compressed)
                && n != chunk.uncompressed_size
            {
                return Err(format!(
                    "its zstd frame holds {n} bytes where the chunk says {}",
                    chunk.uncompressed_size
                ));
            }
            let size = chunk.uncompressed_size as usize;
            buffer.clear();
            buffer.reserve(size);
            let n = zstd::bulk::Decompressor::new()
                .and_then(|mut d| d.decompress_to_buffer(compressed, buffer))
                .map_err(|e| format!("zstd: {e}"))?;
            if n != size {
                return Err(format!(
                    "{n} bytes decompressed where the chunk says {size}"
                ));
            }
            buffer
        }
        other => {
            return Err(format!(
                "it is compressed with `{other}`, which gyrostar does not read (zstd or none)"
            ));
        }
    };
    if records.len() as u64 != chunk.uncompressed_size {
        return Err(format!(
            "it holds {} bytes where it says {}",
            records.len(),
            chunk.uncompressed_size
        ));
    }
    if chunk.uncompressed_crc == 0 && unverified_without_crc {
        return Err(
            "it has no CRC of its own and the data section fails its CRC: it cannot be verified"
                .into(),
        );
    }
    if chunk.uncompressed_crc != 0 {
        let computed = crc32fast::hash(records);
        if computed != chunk.uncompressed_crc {
            return Err(format!(
                "it fails its CRC (stored {:08x}, computed {computed:08x})",
                chunk.uncompressed_crc
            ));
        }
    }
    Ok(records)
}

/// The records of a chunk's `records`, each bounded; the error names the byte within the
/// chunk where the framing breaks.
pub fn for_each_inner<'a>(
    records: &'a [u8],
    mut visit: impl FnMut(InnerRecord<'a>) -> Result<(), String>,
) -> Result<(), String> {
    let mut pos = 0usize;
    while pos < records.len() {
        let record = record_at(records, pos, records.len())
            .map_err(|stop| format!("byte {} of its records: {}", stop.offset, stop.reason))?;
        let Some(record) = record else { break };
        pos = record.end() as usize;
        visit(InnerRecord {
            offset: record.offset as usize,
            opcode: record.opcode,
            body: record.body,
        })?;
    }
    Ok(())
}
