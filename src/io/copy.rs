//! A raw copy of an MCAP log, for the log tools (`cut`, `metadata set`): schemas and
//! channels as the input declares them (the same ids, names, encodings, schema data and
//! channel metadata), messages verbatim (the same bytes, sequence number, log and
//! publish time), metadata records and attachments as they are (the same names, keys,
//! media types, times and bytes), and the input's profile; in zstd chunks like
//! [`LogWriter`](crate::io::LogWriter). Nothing is decoded, so a copy works on any
//! log, whatever its message encoding.
//!
//! A copy adds no record of its own: no `gyrostar` provenance record and no
//! `config.json` attachment, as [`LogWriter`](crate::io::LogWriter) writes. A copy is
//! its input's content, and a provenance record would claim the input was written by
//! the command that only copied it.
//!
//! Metadata records and attachments go out among the messages where the input has them:
//! each [`SideRecord`] carries the input offset it came from, and is written before the
//! first message of a later top-level record ([`RawMessage::record_offset`]). The output
//! is written whole or not at all, as [`LogWriter`](crate::io::LogWriter) writes (to
//! `OUT.partial`, registered for an interruption, renamed on [`LogCopy::finish`],
//! removed if dropped unfinished), and never over its input.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::io::LogFile;
use crate::io::metadata::Record;
use crate::io::reader::RawMessage;
use crate::io::structure::{self, RawRecord};
use crate::io::writer::{self, McapFile, WriterOptions};

/// A metadata record or an attachment to copy, with where it goes among the messages.
#[derive(Clone, Debug, PartialEq)]
pub enum SideRecord {
    /// A metadata record (the input's, or one a tool made).
    Metadata {
        /// The input offset it is written at ([`AFTER_MESSAGES`] for a new one).
        at: u64,
        name: String,
        record: Record,
    },
    /// The input's attachment record at byte `at`, copied from the input when written.
    Attachment { at: u64, name: String },
}

/// The offset of a side record that goes after every message.
pub const AFTER_MESSAGES: u64 = u64::MAX;

impl SideRecord {
    /// Its offset in the input ([`AFTER_MESSAGES`] for a new record).
    pub fn at(&self) -> u64 {
        match self {
            SideRecord::Metadata { at, .. } | SideRecord::Attachment { at, .. } => *at,
        }
    }
}

/// Every metadata record and attachment of `log` in file order, as the reader trusts
/// them: none when the data-section CRC fails (they have no CRC of their own; the
/// reader's findings say so).
pub fn side_records(log: &LogFile) -> Result<Vec<SideRecord>> {
    let layout = log.layout();
    if layout.data_crc_failed {
        // The reader notes what it leaves out.
        log.metadata_records()?;
        log.attachments()?;
        return Ok(Vec::new());
    }
    let metadata = layout.metadata.iter().map(|m| SideRecord::Metadata {
        at: m.offset,
        name: m.name.clone(),
        record: m.metadata.clone(),
    });
    let attachments = layout.attachments.iter().map(|a| SideRecord::Attachment {
        at: a.offset,
        name: a.name.clone(),
    });
    let mut all: Vec<SideRecord> = metadata.chain(attachments).collect();
    all.sort_by_key(SideRecord::at);
    Ok(all)
}

/// What a finished copy holds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CopyCounts {
    pub messages: u64,
    pub channels: u64,
    pub schemas: u64,
    pub metadata_records: u64,
    pub attachments: u64,
}

/// A copy of `input` being written. See the module docs.
pub struct LogCopy<'a> {
    input: &'a LogFile,
    writer: Option<McapFile>,
    partial_path: PathBuf,
    final_path: PathBuf,
    schemas: HashSet<u16>,
    channels: HashSet<u16>,
    /// The side records to write, in the order they go out; `next` is the first unwritten.
    side: Vec<SideRecord>,
    next: usize,
    counts: CopyCounts,
}

impl<'a> LogCopy<'a> {
    /// Starts a copy of `input` at `output` (refused if it is the input), with `side`
    /// the metadata records and attachments it is to hold (the input's are
    /// [`side_records`]). They are written in the order of their offsets, stable.
    pub fn create(
        input: &'a LogFile,
        output: &Path,
        mut side: Vec<SideRecord>,
        options: WriterOptions,
    ) -> Result<Self> {
        side.sort_by_key(SideRecord::at);
        let profile = input.layout().profile.clone();
        let (partial_path, writer) =
            writer::start_mcap(output, &[input.path()], options, &profile)?;
        Ok(LogCopy {
            input,
            writer: Some(writer),
            partial_path,
            final_path: output.to_path_buf(),
            schemas: HashSet::new(),
            channels: HashSet::new(),
            side,
            next: 0,
            counts: CopyCounts::default(),
        })
    }

    fn inner(&mut self) -> &mut McapFile {
        // `writer` is only taken by `finish`, which consumes `self`.
        match self.writer.as_mut() {
            Some(w) => w,
            None => unreachable!("LogCopy used after finish"),
        }
    }

    /// Declares `channel` (and its schema) with the input's ids, if not yet declared.
    pub fn channel(&mut self, channel: &mcap::Channel<'_>) -> Result<()> {
        if self.channels.contains(&channel.id) {
            return Ok(());
        }
        let path = self.partial_path.clone();
        let schema_id = match &channel.schema {
            None => 0,
            Some(schema) => {
                if !self.schemas.contains(&schema.id) {
                    self.inner()
                        .add_schema_with_id(schema.id, &schema.name, &schema.encoding, &schema.data)
                        .map_err(|e| {
                            Error::mcap(
                                &path,
                                format!("schema {} (id {})", schema.name, schema.id),
                                e,
                            )
                        })?;
                    self.schemas.insert(schema.id);
                    self.counts.schemas += 1;
                }
                schema.id
            }
        };
        self.inner()
            .add_channel_with_id(
                channel.id,
                schema_id,
                &channel.topic,
                &channel.message_encoding,
                &channel.metadata,
            )
            .map_err(|e| {
                Error::mcap(
                    &path,
                    format!("channel {} (id {})", channel.topic, channel.id),
                    e,
                )
            })?;
        self.channels.insert(channel.id);
        self.counts.channels += 1;
        Ok(())
    }

    /// The stream has reached a message of the input's top-level record at
    /// `record_offset`: the side records before it go out now.
    pub fn reached(&mut self, record_offset: u64) -> Result<()> {
        while self
            .side
            .get(self.next)
            .is_some_and(|s| s.at() < record_offset)
        {
            self.write_side(self.next)?;
            self.next += 1;
        }
        Ok(())
    }

    /// Copies one message verbatim (declaring its channel first if needed).
    pub fn message(&mut self, message: &RawMessage<'_>) -> Result<()> {
        self.reached(message.record_offset)?;
        self.channel(message.channel)?;
        let header = mcap::records::MessageHeader {
            channel_id: message.channel.id,
            sequence: message.sequence,
            log_time: message.log_time.as_nanos(),
            publish_time: message.publish_time.as_nanos(),
        };
        let path = self.partial_path.clone();
        self.inner()
            .write_to_known_channel(&header, message.data)
            .map_err(|e| {
                Error::mcap(
                    &path,
                    format!("message on {} at {}", message.topic(), message.log_time),
                    e,
                )
            })?;
        self.counts.messages += 1;
        Ok(())
    }

    /// Writes side record `i`.
    fn write_side(&mut self, i: usize) -> Result<()> {
        let path = self.partial_path.clone();
        match self.side[i].clone() {
            SideRecord::Metadata { name, record, .. } => {
                let metadata = mcap::records::Metadata {
                    name: name.clone(),
                    metadata: record,
                };
                self.inner()
                    .write_metadata(&metadata)
                    .map_err(|e| Error::mcap(&path, format!("metadata {name}"), e))?;
                self.counts.metadata_records += 1;
            }
            SideRecord::Attachment { at, name } => {
                let input = self.input;
                let attachment = input_attachment(input, at, &name)?;
                self.inner()
                    .attach(&attachment)
                    .map_err(|e| Error::mcap(&path, format!("attachment {name}"), e))?;
                self.counts.attachments += 1;
            }
        }
        Ok(())
    }

    /// Writes the side records still due, closes the file and moves it into place.
    pub fn finish(mut self) -> Result<CopyCounts> {
        self.reached(AFTER_MESSAGES)?;
        // `AFTER_MESSAGES` itself is not before `AFTER_MESSAGES`: the new records.
        while self.next < self.side.len() {
            self.write_side(self.next)?;
            self.next += 1;
        }
        let Some(writer) = self.writer.take() else {
            unreachable!("LogCopy finished twice")
        };
        writer::finish_mcap(writer, &self.partial_path, &self.final_path)?;
        Ok(self.counts)
    }

    /// Where the finished copy will be.
    pub fn path(&self) -> &Path {
        &self.final_path
    }
}

impl Drop for LogCopy<'_> {
    fn drop(&mut self) {
        if self.writer.is_some() {
            // Unfinished: an error or a panic happened. Leave no half-written output.
            writer::abandon_partial(&self.partial_path);
        }
    }
}

/// The input's attachment record at byte `at`, borrowing its bytes from the file.
fn input_attachment<'f>(input: &'f LogFile, at: u64, name: &str) -> Result<mcap::Attachment<'f>> {
    let bytes = input.bytes();
    let damaged = |reason: String| Error::Damaged {
        path: input.path().to_path_buf(),
        offset: at,
        reason: format!("attachment `{name}`: {reason}"),
    };
    let record: RawRecord<'f> = usize::try_from(at)
        .ok()
        .and_then(|pos| structure::record_at(bytes, pos, bytes.len()).ok().flatten())
        .ok_or_else(|| damaged("no record at its offset".into()))?;
    match structure::parse(&record).map_err(damaged)? {
        mcap::records::Record::Attachment { header, data, .. } => Ok(mcap::Attachment {
            log_time: header.log_time,
            create_time: header.create_time,
            name: header.name,
            media_type: header.media_type,
            data,
        }),
        _ => Err(damaged("the record there is not an attachment".into())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::BTreeMap;

    /// What a file holds, in file order, chunks flattened (by the `mcap` crate): the
    /// messages, metadata records and attachments, every field.
    #[derive(Debug, PartialEq)]
    enum Event {
        Message(u16, u32, u64, u64, Vec<u8>),
        Metadata(String, BTreeMap<String, String>),
        Attachment(String, String, u64, u64, Vec<u8>),
    }

    fn events(path: &Path) -> Vec<Event> {
        use mcap::records::Record as R;
        let bytes = std::fs::read(path).expect("read");
        let mut out = Vec::new();
        for record in mcap::read::ChunkFlattener::new(&bytes).expect("mcap") {
            match record.expect("record") {
                R::Message { header, data } => out.push(Event::Message(
                    header.channel_id,
                    header.sequence,
                    header.log_time,
                    header.publish_time,
                    data.into_owned(),
                )),
                R::Metadata(m) => out.push(Event::Metadata(m.name, m.metadata)),
                R::Attachment { header, data, .. } => out.push(Event::Attachment(
                    header.name,
                    header.media_type,
                    header.log_time,
                    header.create_time,
                    data.into_owned(),
                )),
                _ => {}
            }
        }
        out
    }

    /// Channels as the summary declares them, with their schemas, and the header's
    /// profile.
    fn declared(path: &Path) -> (String, Vec<String>) {
        let bytes = std::fs::read(path).expect("read");
        let summary = mcap::Summary::read(&bytes).expect("summary").expect("some");
        let mut channels: Vec<String> = summary
            .channels
            .values()
            .map(|c| {
                let schema = c
                    .schema
                    .as_ref()
                    .map(|s| format!("{} {} {} {:?}", s.id, s.name, s.encoding, s.data));
                format!(
                    "{} {} {} {:?} {schema:?}",
                    c.id, c.topic, c.message_encoding, c.metadata
                )
            })
            .collect();
        channels.sort();
        let profile = match mcap::read::LinearReader::new(&bytes).expect("mcap").next() {
            Some(Ok(mcap::records::Record::Header(h))) => h.profile,
            other => panic!("no header: {other:?}"),
        };
        (profile, channels)
    }

    /// A log as another writer makes it: explicit ids (a channel 0, schema 7), two
    /// channels of one schema, a schema-less channel, channel metadata, records and
    /// attachments between the messages, small chunks, a profile.
    fn foreign(path: &Path) {
        let file = std::io::BufWriter::new(std::fs::File::create(path).expect("create"));
        let mut w = mcap::WriteOptions::new()
            .profile("ros1")
            .chunk_size(Some(1024))
            .create(file)
            .expect("writer");
        w.add_schema_with_id(7, "pose", "ros1msg", b"float64 x")
            .expect("schema");
        let meta: BTreeMap<String, String> = [("md5sum".to_string(), "abc".to_string())].into();
        w.add_channel_with_id(0, 7, "/pose", "ros1", &meta)
            .expect("channel");
        w.add_channel_with_id(42, 7, "/pose2", "ros1", &BTreeMap::new())
            .expect("channel");
        w.add_channel_with_id(5, 0, "/bytes", "raw", &BTreeMap::new())
            .expect("channel");
        for k in 0..600u64 {
            let channel_id = [0, 42, 5][(k % 3) as usize];
            let header = mcap::records::MessageHeader {
                channel_id,
                sequence: (k * 7) as u32,
                // Not in time order: a copy keeps file order.
                log_time: 1_000_000_000 + (k ^ 5) * 1_000_000,
                publish_time: 2_000_000_000 + k,
            };
            w.write_to_known_channel(&header, &k.to_le_bytes())
                .expect("message");
            if k == 100 || k == 400 {
                w.write_metadata(&mcap::records::Metadata {
                    name: format!("m{k}"),
                    metadata: [("k".to_string(), k.to_string())].into(),
                })
                .expect("metadata");
            }
            if k == 250 {
                w.attach(&mcap::Attachment {
                    log_time: 3,
                    create_time: 4,
                    name: "a.bin".into(),
                    media_type: "application/x-test".into(),
                    data: vec![9u8; 300].into(),
                })
                .expect("attach");
            }
        }
        w.finish().expect("finish");
    }

    fn copy_all(input: &LogFile, output: &Path) -> Result<CopyCounts> {
        let mut copy = LogCopy::create(
            input,
            output,
            side_records(input)?,
            WriterOptions::default(),
        )?;
        input.for_each_message(|m| copy.message(&m))?;
        copy.finish()
    }

    #[test]
    fn a_copy_holds_the_input_as_it_is_in_file_order() {
        let dir = tempfile::tempdir().expect("tempdir");
        let (input_path, output) = (dir.path().join("in.mcap"), dir.path().join("out.mcap"));
        foreign(&input_path);
        let input = LogFile::open(&input_path).expect("open");
        let counts = copy_all(&input, &output).expect("copy");
        assert_eq!(
            counts,
            CopyCounts {
                messages: 600,
                channels: 3,
                schemas: 1,
                metadata_records: 2,
                attachments: 1,
            }
        );
        let (want, got) = (events(&input_path), events(&output));
        assert_eq!(want.len(), 603);
        assert_eq!(
            got, want,
            "messages, records and attachments, interleaved as in the input"
        );
        assert_eq!(declared(&output), declared(&input_path));
        assert_eq!(declared(&output).0, "ros1");
        // The copy adds nothing: no provenance record, no config attachment.
        let copied = LogFile::open(&output).expect("open the copy");
        assert!(copied.metadata("gyrostar").expect("metadata").is_none());
    }

    #[test]
    fn a_copy_refuses_its_input_and_leaves_nothing_when_dropped() {
        let dir = tempfile::tempdir().expect("tempdir");
        let input_path = dir.path().join("in.mcap");
        foreign(&input_path);
        let before = std::fs::read(&input_path).expect("read");
        let input = LogFile::open(&input_path).expect("open");
        let same = dir.path().join(".").join("in.mcap");
        let e = LogCopy::create(&input, &same, Vec::new(), WriterOptions::default())
            .err()
            .expect("refused");
        assert!(matches!(e, Error::WouldOverwriteInput { .. }), "{e}");
        assert_eq!(std::fs::read(&input_path).expect("read"), before);
        let output = dir.path().join("out.mcap");
        let partial = dir.path().join("out.mcap.partial");
        let mut copy = LogCopy::create(
            &input,
            &output,
            side_records(&input).expect("side"),
            WriterOptions::default(),
        )
        .expect("create");
        assert!(writer::partials_being_written().contains(&partial));
        input.for_each_message(|m| copy.message(&m)).expect("copy");
        drop(copy);
        assert!(!output.exists() && !partial.exists());
        assert!(!writer::partials_being_written().contains(&partial));
    }

    #[test]
    fn a_new_record_goes_after_the_messages_and_a_replacing_one_in_its_place() {
        let dir = tempfile::tempdir().expect("tempdir");
        let (input_path, output) = (dir.path().join("in.mcap"), dir.path().join("out.mcap"));
        foreign(&input_path);
        let input = LogFile::open(&input_path).expect("open");
        let mut side = side_records(&input).expect("side");
        let record: Record = [("x".to_string(), "1".to_string())].into();
        // Given before the input's: the order of offsets decides, not the list's.
        side.insert(
            0,
            SideRecord::Metadata {
                at: AFTER_MESSAGES,
                name: "new".into(),
                record: record.clone(),
            },
        );
        let mut copy =
            LogCopy::create(&input, &output, side, WriterOptions::default()).expect("create");
        input.for_each_message(|m| copy.message(&m)).expect("copy");
        copy.finish().expect("finish");
        let mut want = events(&input_path);
        want.push(Event::Metadata("new".into(), record));
        assert_eq!(events(&output), want);
    }
}
