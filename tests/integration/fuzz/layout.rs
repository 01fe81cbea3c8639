//! The record structure of an undamaged MCAP file, parsed by hand (not by the `mcap`
//! crate, whose reader is under test): every top-level record (opcode u8, length u64 LE,
//! body) after the 8-byte magic, each chunk's header and records, the records inside an
//! uncompressed chunk, the summary section and footer, and every length, size and offset
//! field, so that a mutation can aim at them.

use std::ops::Range;

pub const MAGIC: &[u8] = b"\x89MCAP0\r\n";

/// MCAP opcodes (the specification's record table).
pub mod op {
    pub const HEADER: u8 = 0x01;
    pub const FOOTER: u8 = 0x02;
    pub const SCHEMA: u8 = 0x03;
    pub const CHANNEL: u8 = 0x04;
    pub const MESSAGE: u8 = 0x05;
    pub const CHUNK: u8 = 0x06;
    pub const MESSAGE_INDEX: u8 = 0x07;
    pub const CHUNK_INDEX: u8 = 0x08;
    pub const ATTACHMENT: u8 = 0x09;
    pub const ATTACHMENT_INDEX: u8 = 0x0A;
    pub const STATISTICS: u8 = 0x0B;
    pub const METADATA: u8 = 0x0C;
    pub const METADATA_INDEX: u8 = 0x0D;
    pub const SUMMARY_OFFSET: u8 = 0x0E;
    pub const DATA_END: u8 = 0x0F;
}

/// The record's name, for descriptions.
pub fn op_name(opcode: u8) -> &'static str {
    match opcode {
        op::HEADER => "Header",
        op::FOOTER => "Footer",
        op::SCHEMA => "Schema",
        op::CHANNEL => "Channel",
        op::MESSAGE => "Message",
        op::CHUNK => "Chunk",
        op::MESSAGE_INDEX => "MessageIndex",
        op::CHUNK_INDEX => "ChunkIndex",
        op::ATTACHMENT => "Attachment",
        op::ATTACHMENT_INDEX => "AttachmentIndex",
        op::STATISTICS => "Statistics",
        op::METADATA => "Metadata",
        op::METADATA_INDEX => "MetadataIndex",
        op::SUMMARY_OFFSET => "SummaryOffset",
        op::DATA_END => "DataEnd",
        _ => "unknown",
    }
}

/// One record: the opcode at `offset`, its length field at `offset + 1`, its body at
/// `offset + 9 .. offset + 9 + len`; `nth` counts the records of its opcode before it.
#[derive(Clone, Debug)]
pub struct Rec {
    pub offset: usize,
    pub opcode: u8,
    pub len: usize,
    pub nth: usize,
}

impl Rec {
    pub fn end(&self) -> usize {
        self.offset + 9 + self.len
    }

    /// "Chunk 3 (at byte 123456)".
    pub fn name(&self) -> String {
        format!(
            "{} {} (at byte {})",
            op_name(self.opcode),
            self.nth,
            self.offset
        )
    }
}

/// A chunk: its header fields (`header`, from the body's start to the records) and its
/// records (`data`, compressed unless the header names no compression).
#[derive(Clone, Debug)]
pub struct Chunk {
    pub record: Rec,
    pub header: Range<usize>,
    pub data: Range<usize>,
    /// The records inside an uncompressed chunk (absolute offsets).
    pub inner: Vec<Rec>,
}

/// A length, size, count or offset field that a mutation may set (`width` 4 or 8 bytes).
#[derive(Clone, Debug)]
pub struct Field {
    pub offset: usize,
    pub width: usize,
    pub name: String,
}

impl Field {
    pub fn read(&self, bytes: &[u8]) -> u64 {
        match self.width {
            4 => u64::from(u32_at(bytes, self.offset)),
            _ => u64_at(bytes, self.offset),
        }
    }
}

/// The parsed structure of one file.
#[derive(Clone, Debug)]
pub struct Layout {
    pub len: usize,
    /// Top-level records in file order, the footer last.
    pub records: Vec<Rec>,
    pub chunks: Vec<Chunk>,
    /// The summary section (empty when the file has none).
    pub summary: Range<usize>,
    /// The footer record and the end magic.
    pub footer: Range<usize>,
    pub fields: Vec<Field>,
}

pub fn u64_at(bytes: &[u8], at: usize) -> u64 {
    let mut word = [0u8; 8];
    word.copy_from_slice(&bytes[at..at + 8]);
    u64::from_le_bytes(word)
}

pub fn u32_at(bytes: &[u8], at: usize) -> u32 {
    let mut word = [0u8; 4];
    word.copy_from_slice(&bytes[at..at + 4]);
    u32::from_le_bytes(word)
}

/// The records of `bytes[range]`, back to back; stops at a footer or the range's end.
fn records_in(bytes: &[u8], range: Range<usize>) -> Result<Vec<Rec>, String> {
    let mut out = Vec::new();
    let mut seen = [0usize; 256];
    let mut pos = range.start;
    while pos + 9 <= range.end {
        let len = usize::try_from(u64_at(bytes, pos + 1)).map_err(|e| e.to_string())?;
        let opcode = bytes[pos];
        let rec = Rec {
            offset: pos,
            opcode,
            len,
            nth: seen[opcode as usize],
        };
        seen[opcode as usize] += 1;
        if rec.end() > range.end {
            return Err(format!("record at {pos} runs past {}", range.end));
        }
        pos = rec.end();
        let footer = rec.opcode == op::FOOTER;
        out.push(rec);
        if footer {
            break;
        }
    }
    Ok(out)
}

impl Layout {
    /// Parses an undamaged file.
    pub fn parse(bytes: &[u8]) -> Result<Layout, String> {
        if bytes.len() < 2 * MAGIC.len() || &bytes[..8] != MAGIC {
            return Err("not an MCAP file".into());
        }
        let records = records_in(bytes, MAGIC.len()..bytes.len() - MAGIC.len())?;
        let footer_rec = records
            .last()
            .filter(|r| r.opcode == op::FOOTER)
            .ok_or("no footer")?
            .clone();
        let summary_start =
            usize::try_from(u64_at(bytes, footer_rec.offset + 9)).map_err(|e| e.to_string())?;
        let summary = if summary_start == 0 {
            footer_rec.offset..footer_rec.offset
        } else {
            summary_start..footer_rec.offset
        };
        let mut layout = Layout {
            len: bytes.len(),
            records: records.clone(),
            chunks: Vec::new(),
            summary,
            footer: footer_rec.offset..bytes.len(),
            fields: Vec::new(),
        };
        for rec in &records {
            layout.field(rec.offset + 1, 8, format!("{} record length", rec.name()));
            layout.body_fields(bytes, rec)?;
        }
        Ok(layout)
    }

    fn field(&mut self, offset: usize, width: usize, name: String) {
        self.fields.push(Field {
            offset,
            width,
            name,
        });
    }

    /// The length, size and offset fields of one top-level record's body.
    fn body_fields(&mut self, bytes: &[u8], rec: &Rec) -> Result<(), String> {
        let b = rec.offset + 9;
        let name = |what: &str| format!("{} {what}", rec.name());
        match rec.opcode {
            op::CHUNK => {
                self.field(b + 16, 8, name("uncompressed_size"));
                let compression_len = u32_at(bytes, b + 28) as usize;
                self.field(b + 28, 4, name("compression length"));
                let records_len_at = b + 32 + compression_len;
                self.field(records_len_at, 8, name("records length"));
                let records_len = u64_at(bytes, records_len_at) as usize;
                let data = records_len_at + 8..records_len_at + 8 + records_len;
                let inner = if compression_len == 0 {
                    records_in(bytes, data.clone())?
                } else {
                    Vec::new()
                };
                for inner_rec in &inner {
                    self.field(
                        inner_rec.offset + 1,
                        8,
                        format!("{} in {} record length", inner_rec.name(), rec.name()),
                    );
                }
                self.chunks.push(Chunk {
                    record: rec.clone(),
                    header: b..records_len_at + 8,
                    data,
                    inner,
                });
            }
            op::CHUNK_INDEX => {
                self.field(b + 16, 8, name("chunk_start_offset"));
                self.field(b + 24, 8, name("chunk_length"));
                self.field(b + 32, 4, name("message_index_offsets length"));
                let map_len = u32_at(bytes, b + 32) as usize;
                if map_len >= 10 {
                    self.field(b + 36 + 2, 8, name("first message_index_offset"));
                }
                let p = b + 36 + map_len;
                self.field(p, 8, name("message_index_length"));
                self.field(p + 8, 4, name("compression length"));
                let p = p + 12 + u32_at(bytes, p + 8) as usize;
                self.field(p, 8, name("compressed_size"));
                self.field(p + 8, 8, name("uncompressed_size"));
            }
            op::MESSAGE_INDEX => {
                self.field(b + 2, 4, name("records length"));
                if u32_at(bytes, b + 2) >= 16 {
                    self.field(b + 6 + 8, 8, name("first offset"));
                }
            }
            op::SUMMARY_OFFSET => {
                self.field(b + 1, 8, name("group_start"));
                self.field(b + 9, 8, name("group_length"));
            }
            op::STATISTICS => {
                self.field(b, 8, name("message_count"));
                self.field(b + 42, 4, name("channel_message_counts length"));
            }
            op::METADATA_INDEX => {
                self.field(b, 8, name("offset"));
                self.field(b + 8, 8, name("length"));
            }
            op::ATTACHMENT_INDEX => {
                self.field(b, 8, name("offset"));
                self.field(b + 8, 8, name("length"));
                self.field(b + 32, 8, name("data_size"));
            }
            op::METADATA => {
                self.field(b, 4, name("name length"));
                let p = b + 4 + u32_at(bytes, b) as usize;
                self.field(p, 4, name("map length"));
            }
            op::ATTACHMENT => {
                self.field(b + 16, 4, name("name length"));
                let p = b + 20 + u32_at(bytes, b + 16) as usize;
                self.field(p, 4, name("media_type length"));
                let p = p + 4 + u32_at(bytes, p) as usize;
                self.field(p, 8, name("data length"));
            }
            op::FOOTER => {
                self.field(b, 8, name("summary_start"));
                self.field(b + 8, 8, name("summary_offset_start"));
            }
            _ => {}
        }
        Ok(())
    }

    /// Top-level records with one of `opcodes`.
    pub fn records_with(&self, opcodes: &[u8]) -> Vec<&Rec> {
        self.records
            .iter()
            .filter(|r| opcodes.contains(&r.opcode))
            .collect()
    }

    /// The message records inside uncompressed chunks.
    pub fn inner_messages(&self) -> Vec<&Rec> {
        self.chunks
            .iter()
            .flat_map(|c| c.inner.iter())
            .filter(|r| r.opcode == op::MESSAGE)
            .collect()
    }

    /// Where byte `pos` lies, for a description: "in Chunk #12 records (offset 3456)".
    pub fn locate(&self, pos: usize) -> String {
        if pos < MAGIC.len() {
            return "in the start magic".into();
        }
        if pos >= self.len - MAGIC.len() {
            return "in the end magic".into();
        }
        let Some(rec) = self
            .records
            .iter()
            .find(|r| (r.offset..r.end()).contains(&pos))
        else {
            return "outside every record".into();
        };
        let part = if pos == rec.offset {
            "opcode".to_string()
        } else if pos < rec.offset + 9 {
            "length field".to_string()
        } else if let Some(chunk) = self.chunks.iter().find(|c| c.record.offset == rec.offset) {
            if chunk.data.contains(&pos) {
                match chunk
                    .inner
                    .iter()
                    .find(|r| (r.offset..r.end()).contains(&pos))
                {
                    Some(inner) => format!("records, in {} +{}", inner.name(), pos - inner.offset),
                    None => format!("records (+{})", pos - chunk.data.start),
                }
            } else {
                format!("header (+{})", pos - chunk.header.start)
            }
        } else {
            format!("body (+{})", pos - rec.offset - 9)
        };
        let section = if self.summary.contains(&pos) {
            ", summary section"
        } else {
            ""
        };
        format!("in {} {part}{section}", rec.name())
    }
}
