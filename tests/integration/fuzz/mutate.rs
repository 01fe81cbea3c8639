//! The mutations: what each kind damages, drawn from one seeded stream per mutant, with a
//! description exact enough to redo it by hand (byte offsets, bits, old and new values).

use rand::RngExt;
use rand_chacha::ChaCha8Rng;

use super::layout::{Field, Layout, MAGIC, Rec, op};

/// The kinds of damage, in the order the mutants cycle through them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Kind {
    /// One bit anywhere in the file.
    FlipAny,
    /// 2–16 bits anywhere.
    FlipsAny,
    /// One bit in a chunk's records (compressed or not).
    FlipChunkData,
    /// One bit in a chunk's header fields (times, sizes, CRC, compression).
    FlipChunkHeader,
    /// One bit in the header of a message inside an uncompressed chunk (channel,
    /// sequence, log and publish time).
    FlipMessageHeader,
    /// One bit in a MessageIndex record.
    FlipMessageIndex,
    /// One bit in a ChunkIndex record.
    FlipChunkIndex,
    /// One bit anywhere in the summary section.
    FlipSummary,
    /// One bit in the footer record or the end magic.
    FlipFooter,
    /// One bit in the length field of a record (top level or inside an uncompressed chunk).
    FlipLength,
    /// One bit in a Metadata or Attachment record.
    FlipMetadata,
    /// A length, size or offset field set to a huge or off-by-one value.
    HugeLength,
    /// The file cut at a random byte.
    TruncateRandom,
    /// The file cut at, or one byte either side of, a record boundary.
    TruncateBoundary,
    /// A region of a chunk's records overwritten with random bytes.
    OverwriteRandom,
    /// A region of a chunk's records overwritten with zeros.
    OverwriteZeros,
}

impl Kind {
    pub const ALL: [Kind; 16] = [
        Kind::FlipAny,
        Kind::FlipsAny,
        Kind::FlipChunkData,
        Kind::FlipChunkHeader,
        Kind::FlipMessageHeader,
        Kind::FlipMessageIndex,
        Kind::FlipChunkIndex,
        Kind::FlipSummary,
        Kind::FlipFooter,
        Kind::FlipLength,
        Kind::FlipMetadata,
        Kind::HugeLength,
        Kind::TruncateRandom,
        Kind::TruncateBoundary,
        Kind::OverwriteRandom,
        Kind::OverwriteZeros,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Kind::FlipAny => "flip-any",
            Kind::FlipsAny => "flips-any",
            Kind::FlipChunkData => "flip-chunk-data",
            Kind::FlipChunkHeader => "flip-chunk-header",
            Kind::FlipMessageHeader => "flip-message-header",
            Kind::FlipMessageIndex => "flip-message-index",
            Kind::FlipChunkIndex => "flip-chunk-index",
            Kind::FlipSummary => "flip-summary",
            Kind::FlipFooter => "flip-footer",
            Kind::FlipLength => "flip-length",
            Kind::FlipMetadata => "flip-metadata",
            Kind::HugeLength => "huge-length",
            Kind::TruncateRandom => "truncate-random",
            Kind::TruncateBoundary => "truncate-boundary",
            Kind::OverwriteRandom => "overwrite-random",
            Kind::OverwriteZeros => "overwrite-zeros",
        }
    }

    /// Whether the file has what this kind damages.
    pub fn applies_to(self, layout: &Layout) -> bool {
        match self {
            Kind::FlipMessageHeader => !layout.inner_messages().is_empty(),
            Kind::FlipMessageIndex => !layout.records_with(&[op::MESSAGE_INDEX]).is_empty(),
            Kind::FlipChunkIndex => !layout.records_with(&[op::CHUNK_INDEX]).is_empty(),
            Kind::FlipSummary => !layout.summary.is_empty(),
            Kind::FlipMetadata => !layout
                .records_with(&[op::METADATA, op::ATTACHMENT])
                .is_empty(),
            Kind::FlipChunkData
            | Kind::FlipChunkHeader
            | Kind::OverwriteRandom
            | Kind::OverwriteZeros => !layout.chunks.is_empty(),
            _ => true,
        }
    }
}

/// A damaged copy of a file and what was done to it.
pub struct Mutation {
    pub description: String,
    pub bytes: Vec<u8>,
}

fn flip(bytes: &mut [u8], layout: &Layout, pos: usize, rng: &mut ChaCha8Rng) -> String {
    let bit = rng.random_range(0..8u32);
    bytes[pos] ^= 1 << bit;
    format!("bit {bit} of byte {pos} ({})", layout.locate(pos))
}

fn flip_in(
    bytes: &mut [u8],
    layout: &Layout,
    range: std::ops::Range<usize>,
    rng: &mut ChaCha8Rng,
) -> String {
    let pos = rng.random_range(range);
    flip(bytes, layout, pos, rng)
}

fn pick<'a, T>(items: &'a [T], rng: &mut ChaCha8Rng) -> &'a T {
    &items[rng.random_range(0..items.len())]
}

fn record_range(rec: &Rec) -> std::ops::Range<usize> {
    rec.offset..rec.end()
}

/// Sets `field` to a huge, zero or off-by-one value.
fn set_field(bytes: &mut [u8], layout: &Layout, field: &Field, rng: &mut ChaCha8Rng) -> String {
    let old = field.read(bytes);
    let file_len = layout.len as u64;
    let value = if field.width == 8 {
        *pick(
            &[
                u64::MAX,
                1 << 63,
                u64::MAX - 8,
                file_len + 1,
                1 << 32,
                1 << 40,
                old.wrapping_add(1),
                old.wrapping_sub(1),
                old.wrapping_mul(2),
                0,
            ],
            rng,
        )
    } else {
        *pick(
            &[
                u64::from(u32::MAX),
                1 << 31,
                (file_len + 1).min(u64::from(u32::MAX)),
                u64::from((old as u32).wrapping_add(1)),
                u64::from((old as u32).wrapping_sub(1)),
                0,
            ],
            rng,
        )
    };
    let at = field.offset;
    if field.width == 8 {
        bytes[at..at + 8].copy_from_slice(&value.to_le_bytes());
    } else {
        bytes[at..at + 4].copy_from_slice(&(value as u32).to_le_bytes());
    }
    format!(
        "{} (u{} at byte {at}) {old} → {value}",
        field.name,
        field.width * 8
    )
}

/// Damages a copy of `base` by `kind`, drawing every choice from `rng`.
pub fn mutate(kind: Kind, base: &[u8], layout: &Layout, rng: &mut ChaCha8Rng) -> Mutation {
    let mut bytes = base.to_vec();
    let len = bytes.len();
    let description = match kind {
        Kind::FlipAny => flip_in(&mut bytes, layout, 0..len, rng),
        Kind::FlipsAny => {
            let n = rng.random_range(2..=16);
            let flips: Vec<String> = (0..n)
                .map(|_| flip_in(&mut bytes, layout, 0..len, rng))
                .collect();
            format!("{n} flips: {}", flips.join("; "))
        }
        Kind::FlipChunkData => {
            let chunk = pick(&layout.chunks, rng);
            flip_in(&mut bytes, layout, chunk.data.clone(), rng)
        }
        Kind::FlipChunkHeader => {
            let chunk = pick(&layout.chunks, rng);
            flip_in(&mut bytes, layout, chunk.header.clone(), rng)
        }
        Kind::FlipMessageHeader => {
            let message = *pick(&layout.inner_messages(), rng);
            // opcode, length, channel id, sequence, log time, publish time
            flip_in(&mut bytes, layout, message.offset..message.offset + 31, rng)
        }
        Kind::FlipMessageIndex => {
            let rec = *pick(&layout.records_with(&[op::MESSAGE_INDEX]), rng);
            flip_in(&mut bytes, layout, record_range(rec), rng)
        }
        Kind::FlipChunkIndex => {
            let rec = *pick(&layout.records_with(&[op::CHUNK_INDEX]), rng);
            flip_in(&mut bytes, layout, record_range(rec), rng)
        }
        Kind::FlipSummary => flip_in(&mut bytes, layout, layout.summary.clone(), rng),
        Kind::FlipFooter => flip_in(&mut bytes, layout, layout.footer.clone(), rng),
        Kind::FlipLength => {
            let lengths: Vec<&Field> = layout
                .fields
                .iter()
                .filter(|f| f.name.ends_with("record length"))
                .collect();
            let field = *pick(&lengths, rng);
            let desc = flip_in(&mut bytes, layout, field.offset..field.offset + 8, rng);
            format!("{}: {desc}", field.name)
        }
        Kind::FlipMetadata => {
            let rec = *pick(&layout.records_with(&[op::METADATA, op::ATTACHMENT]), rng);
            flip_in(&mut bytes, layout, record_range(rec), rng)
        }
        Kind::HugeLength => {
            let field = pick(&layout.fields, rng);
            set_field(&mut bytes, layout, field, rng)
        }
        Kind::TruncateRandom => {
            let cut = rng.random_range(0..len);
            bytes.truncate(cut);
            format!("cut to {cut} of {len} bytes ({})", layout.locate(cut))
        }
        Kind::TruncateBoundary => {
            let rec = pick(&layout.records, rng);
            let boundaries = [rec.offset, rec.end(), len - MAGIC.len()];
            let at = *pick(&boundaries, rng);
            let cut = (at as i64 + rng.random_range(-1..=1i64)).clamp(0, len as i64 - 1) as usize;
            bytes.truncate(cut);
            format!(
                "cut to {cut} of {len} bytes (boundary {at}, of {})",
                rec.name()
            )
        }
        Kind::OverwriteRandom | Kind::OverwriteZeros => {
            let chunk = pick(&layout.chunks, rng);
            let data = chunk.data.clone();
            let n = rng.random_range(1..=4096.min(data.len()));
            let start = rng.random_range(data.start..=data.end - n);
            let what = if kind == Kind::OverwriteZeros {
                bytes[start..start + n].fill(0);
                "zeros"
            } else {
                rng.fill(&mut bytes[start..start + n]);
                "random bytes"
            };
            format!(
                "bytes {start}..{} ({n}) set to {what} ({})",
                start + n,
                layout.locate(start)
            )
        }
    };
    Mutation { description, bytes }
}
