//! The MCAP writer: zstd chunks, JSON messages with their embedded schemas, the
//! `gyrostar` provenance record and the config attachment. Output is written whole or
//! not at all: to `NAME.partial`, renamed on [`LogWriter::finish`], removed if dropped
//! unfinished. It refuses to write over any of its inputs.
//!
//! Every `.partial` file being written is in a process-wide registry, so that an
//! interruption (SIGINT, SIGTERM: `cli::interrupt`) can remove them all before the
//! process exits, from another thread while the writers write ([`remove_partials_then`];
//! unlinking an open file is safe on Unix). A file is created and registered, and
//! renamed or removed and deregistered, under the registry's lock: the handler sees
//! every partial file that exists, and none appears after it ran.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::marker::PhantomData;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, MutexGuard, PoisonError};

use mcap::records::MessageHeader;

use crate::error::{Error, Result};
use crate::io::messages::WireMessage;
use crate::io::metadata::{self, Record};
use crate::io::schemas::{MESSAGE_ENCODING, SCHEMA_ENCODING};
use crate::model::time::Timestamp;

/// Who wrote a file, how, and with what configuration.
#[derive(Clone, Debug, Default)]
pub struct Provenance {
    /// The command line, as typed.
    pub command_line: String,
    /// The full configuration the command ran with, as JSON.
    pub config_json: String,
    /// The random seed, where there is one.
    pub seed: Option<u64>,
}

impl Provenance {
    /// Provenance of the running process, with its config and seed.
    pub fn from_env(config_json: String, seed: Option<u64>) -> Self {
        let command_line = std::env::args().collect::<Vec<_>>().join(" ");
        Provenance {
            command_line,
            config_json,
            seed,
        }
    }

    fn record(&self) -> Record {
        let mut record = Record::new();
        record.insert("version".into(), env!("CARGO_PKG_VERSION").into());
        record.insert("tool".into(), "gyrostar".into());
        record.insert("command_line".into(), self.command_line.clone());
        record.insert("config".into(), self.config_json.clone());
        if let Some(seed) = self.seed {
            record.insert("seed".into(), seed.to_string());
        }
        record
    }
}

/// Writer settings.
#[derive(Copy, Clone, Debug)]
pub struct WriterOptions {
    /// zstd level (3 is fast; 19 for fixtures).
    pub zstd_level: u32,
    /// Uncompressed chunk size, bytes.
    pub chunk_size_bytes: u64,
    /// zstd worker threads (0: compress on the writing thread). The bytes may differ
    /// with the count; the decoded messages never do.
    pub compression_threads: u32,
}

impl Default for WriterOptions {
    fn default() -> Self {
        WriterOptions {
            zstd_level: 3,
            chunk_size_bytes: 4 << 20,
            compression_threads: std::thread::available_parallelism()
                .map(|n| n.get() as u32)
                .unwrap_or(1)
                .min(4),
        }
    }
}

/// A typed handle on a channel of the file being written.
pub struct Channel<M> {
    id: u16,
    sequence: u32,
    _message: PhantomData<fn(M)>,
}

impl<M> Channel<M> {
    /// `count` messages the publisher numbered were lost before the next one (a telemetry
    /// gap): the next message's sequence number is that much later, so the log shows the
    /// loss ([`crate::io::timeline`] reads it as a gap, not a clock jump).
    pub fn lost(&mut self, count: u32) {
        self.sequence = self.sequence.wrapping_add(count);
    }
}

/// Writes one MCAP log. See the module docs.
pub struct LogWriter {
    writer: Option<McapFile>,
    partial_path: PathBuf,
    final_path: PathBuf,
    schemas: HashMap<&'static str, u16>,
    topics: HashMap<String, u16>,
    provenance: Provenance,
    first_log_time: Option<Timestamp>,
    buffer: Vec<u8>,
}

/// Appends `message`'s encoding (JSON, as every gyrostar message) to `buffer`.
pub fn encode<M: WireMessage>(
    buffer: &mut Vec<u8>,
    log_time: Timestamp,
    message: &M,
) -> Result<()> {
    message.encode_json(buffer).map_err(|e| Error::Numeric {
        stage: format!("encoding {}", M::SCHEMA_NAME),
        time: log_time,
        reason: e.to_string(),
    })
}

/// Resolves a path for comparison, also when the file does not exist yet.
fn comparable(path: &Path) -> PathBuf {
    if let Ok(p) = path.canonicalize() {
        return p;
    }
    let parent = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    match (parent.canonicalize(), path.file_name()) {
        (Ok(dir), Some(name)) => dir.join(name),
        _ => path.to_path_buf(),
    }
}

/// The `.partial` files being written (one entry per writer; see the module docs).
static PARTIALS: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

/// The registry, also after a panic elsewhere while it was held (it stays a list).
fn partials() -> MutexGuard<'static, Vec<PathBuf>> {
    PARTIALS.lock().unwrap_or_else(PoisonError::into_inner)
}

/// `output` + `.partial`.
fn partial_path_of(output: &Path) -> PathBuf {
    let mut name = output.as_os_str().to_owned();
    name.push(".partial");
    PathBuf::from(name)
}

/// The error of a failed creation of `output`'s partial file or directory: it names
/// `output` (what the user asked for), and a missing directory is said in plain words.
fn creation_error(output: &Path, e: std::io::Error) -> Error {
    let dir = output
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    if e.kind() == std::io::ErrorKind::NotFound && !dir.exists() {
        return Error::OutputDirectoryMissing {
            dir: dir.to_path_buf(),
            output: output.to_path_buf(),
        };
    }
    Error::io(output, e)
}

/// Creates `output.partial` and registers it. A failure names `output` (the file the
/// user asked for), and a missing directory says so in plain words.
pub(crate) fn create_partial(output: &Path) -> Result<(PathBuf, File)> {
    let partial = partial_path_of(output);
    let mut registry = partials();
    match File::create(&partial) {
        Ok(file) => {
            registry.push(partial.clone());
            Ok((partial, file))
        }
        Err(e) => {
            drop(registry);
            Err(creation_error(output, e))
        }
    }
}

/// Drops one registration of `partial` (the registry is held by the caller).
fn deregister(registry: &mut Vec<PathBuf>, partial: &Path) {
    if let Some(i) = registry.iter().position(|p| p == partial) {
        registry.swap_remove(i);
    }
}

/// Moves a finished `partial` into place as `output` and deregisters it.
pub(crate) fn commit_partial(partial: &Path, output: &Path) -> Result<()> {
    let mut registry = partials();
    let renamed = std::fs::rename(partial, output).map_err(|e| Error::io(output, e));
    if renamed.is_err() {
        let _ = std::fs::remove_file(partial);
    }
    deregister(&mut registry, partial);
    renamed
}

/// Removes an unfinished `partial` and deregisters it.
pub(crate) fn abandon_partial(partial: &Path) {
    let mut registry = partials();
    let _ = std::fs::remove_file(partial);
    deregister(&mut registry, partial);
}

/// Removes every `.partial` file being written, then runs `then` with the paths it
/// removed, the registry still locked: no writer can create, rename or register a
/// file until `then` returns (an interruption handler exits the process in it). For
/// the signal handler; a writer thread may still be writing to a removed file, which on
/// Unix only writes to an unlinked inode.
pub fn remove_partials_then<T>(then: impl FnOnce(&[PathBuf]) -> T) -> T {
    let registry = partials();
    let mut removed = Vec::with_capacity(registry.len());
    for partial in registry.iter() {
        // A partial output directory ([`PartialDir`]) goes with its contents.
        if std::fs::remove_file(partial).is_ok() || std::fs::remove_dir_all(partial).is_ok() {
            removed.push(partial.clone());
        }
    }
    then(&removed)
}

/// The `.partial` files being written now.
pub fn partials_being_written() -> Vec<PathBuf> {
    partials().clone()
}

/// `Err` when `path` is one of `inputs`, by whatever spelling (`./a`, `dir/../a`).
pub fn refuse_inputs(path: &Path, inputs: &[&Path]) -> Result<()> {
    let target = comparable(path);
    if inputs.iter().any(|input| comparable(input) == target) {
        return Err(Error::WouldOverwriteInput {
            path: path.to_path_buf(),
        });
    }
    Ok(())
}

/// Writes a small non-MCAP output (a JSON report, an SVG figure, a calibration) whole or
/// not at all: to `path.partial`, then renamed. Refuses to write over any of `inputs`.
pub fn write_file(path: &Path, bytes: &[u8], inputs: &[&Path]) -> Result<()> {
    refuse_inputs(path, inputs)?;
    let (partial_path, mut file) = create_partial(path)?;
    let written = file
        .write_all(bytes)
        .and_then(|()| file.sync_all())
        .map_err(|e| Error::io(&partial_path, e));
    drop(file);
    match written {
        Ok(()) => commit_partial(&partial_path, path),
        Err(e) => {
            abandon_partial(&partial_path);
            Err(e)
        }
    }
}

/// An output directory written whole or not at all: its files go into `OUT.partial/`,
/// renamed to `OUT` by [`commit`](Self::commit) and removed with its contents if dropped
/// before (or by an interruption: it is in the registry of partial outputs). `OUT` must
/// not exist yet: a directory is never merged into or written over.
pub struct PartialDir {
    partial: PathBuf,
    output: PathBuf,
    committed: bool,
}

impl PartialDir {
    /// Creates `output.partial/`; refuses an `output` that exists or is one of `inputs`.
    pub fn create(output: &Path, inputs: &[&Path]) -> Result<Self> {
        refuse_inputs(output, inputs)?;
        if output.exists() {
            return Err(Error::Config {
                field: "--output".into(),
                reason: format!(
                    "{} exists; the output directory is written whole and must not exist yet",
                    output.display()
                ),
            });
        }
        let partial = partial_path_of(output);
        let mut registry = partials();
        // A partial directory left by a process that was killed is stale: start afresh.
        if partial.is_dir() {
            let _ = std::fs::remove_dir_all(&partial);
        }
        match std::fs::create_dir(&partial) {
            Ok(()) => {
                registry.push(partial.clone());
                Ok(PartialDir {
                    partial,
                    output: output.to_path_buf(),
                    committed: false,
                })
            }
            Err(e) => {
                drop(registry);
                Err(creation_error(output, e))
            }
        }
    }

    /// Where the files go until the commit.
    pub fn path(&self) -> &Path {
        &self.partial
    }

    /// Moves the finished directory into place.
    pub fn commit(mut self) -> Result<()> {
        let mut registry = partials();
        let renamed =
            std::fs::rename(&self.partial, &self.output).map_err(|e| Error::io(&self.output, e));
        if renamed.is_err() {
            let _ = std::fs::remove_dir_all(&self.partial);
        }
        deregister(&mut registry, &self.partial);
        self.committed = true;
        renamed
    }
}

impl Drop for PartialDir {
    fn drop(&mut self) {
        if !self.committed {
            let mut registry = partials();
            let _ = std::fs::remove_dir_all(&self.partial);
            deregister(&mut registry, &self.partial);
        }
    }
}

/// The MCAP writer of a file being written (to its `.partial` path).
pub(crate) type McapFile = mcap::Writer<BufWriter<File>>;

/// Starts the MCAP file `path` as `path.partial`, registered (see the module docs), in
/// zstd chunks with `options` and the header's `profile`; refuses to write over any of
/// `inputs`. The caller finishes it with [`finish_mcap`], or removes it with
/// [`abandon_partial`].
pub(crate) fn start_mcap(
    path: &Path,
    inputs: &[&Path],
    options: WriterOptions,
    profile: &str,
) -> Result<(PathBuf, McapFile)> {
    refuse_inputs(path, inputs)?;
    let (partial_path, file) = create_partial(path)?;
    let started = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .compression_level(options.zstd_level)
        .compression_threads(options.compression_threads)
        .chunk_size(Some(options.chunk_size_bytes))
        .library(concat!("gyrostar ", env!("CARGO_PKG_VERSION")))
        .profile(profile)
        .create(BufWriter::with_capacity(1 << 20, file))
        .map_err(|e| Error::mcap(&partial_path, "starting the file", e));
    match started {
        Ok(writer) => Ok((partial_path, writer)),
        Err(e) => {
            abandon_partial(&partial_path);
            Err(e)
        }
    }
}

/// Closes `writer` (its summary and footer), syncs it and moves `partial` into place as
/// `output`. Every failure removes `partial`.
pub(crate) fn finish_mcap(mut writer: McapFile, partial: &Path, output: &Path) -> Result<()> {
    let closed = writer
        .finish()
        .map_err(|e| Error::mcap(partial, "finishing the file", e))
        .and_then(|_| {
            let file = writer
                .into_inner()
                .into_inner()
                .map_err(|e| Error::io(partial, e.into_error()))?;
            file.sync_all().map_err(|e| Error::io(partial, e))
        });
    match closed {
        Ok(()) => commit_partial(partial, output),
        Err(e) => {
            abandon_partial(partial);
            Err(e)
        }
    }
}

impl LogWriter {
    /// Starts `path` (written as `path.partial` until [`finish`](Self::finish)); `inputs`
    /// are the files the command reads, none of which may be `path`.
    pub fn create(path: &Path, inputs: &[&Path], provenance: Provenance) -> Result<Self> {
        Self::create_with(path, inputs, provenance, WriterOptions::default())
    }

    /// As [`create`](Self::create), with explicit options.
    pub fn create_with(
        path: &Path,
        inputs: &[&Path],
        provenance: Provenance,
        options: WriterOptions,
    ) -> Result<Self> {
        let (partial_path, writer) = start_mcap(path, inputs, options, "")?;
        let mut log = LogWriter {
            writer: Some(writer),
            partial_path,
            final_path: path.to_path_buf(),
            schemas: HashMap::new(),
            topics: HashMap::new(),
            provenance,
            first_log_time: None,
            buffer: Vec::with_capacity(512),
        };
        let record = log.provenance.record();
        log.metadata(metadata::PROVENANCE, &record)?;
        Ok(log)
    }

    fn inner(&mut self) -> &mut McapFile {
        // `writer` is only taken by `finish`, which consumes `self`.
        match self.writer.as_mut() {
            Some(w) => w,
            None => unreachable!("LogWriter used after finish"),
        }
    }

    /// Adds (or returns) the channel `topic` carrying messages of type `M`.
    pub fn channel<M: WireMessage>(&mut self, topic: &str) -> Result<Channel<M>> {
        if let Some(&id) = self.topics.get(topic) {
            return Ok(Channel {
                id,
                sequence: 0,
                _message: PhantomData,
            });
        }
        let path = self.partial_path.clone();
        let schema_id = match self.schemas.get(M::SCHEMA_NAME) {
            Some(&id) => id,
            None => {
                let id = self
                    .inner()
                    .add_schema(M::SCHEMA_NAME, SCHEMA_ENCODING, M::SCHEMA_JSON.as_bytes())
                    .map_err(|e| Error::mcap(&path, format!("schema {}", M::SCHEMA_NAME), e))?;
                self.schemas.insert(M::SCHEMA_NAME, id);
                id
            }
        };
        let id = self
            .inner()
            .add_channel(schema_id, topic, MESSAGE_ENCODING, &BTreeMap::new())
            .map_err(|e| Error::mcap(&path, format!("channel {topic}"), e))?;
        self.topics.insert(topic.to_string(), id);
        Ok(Channel {
            id,
            sequence: 0,
            _message: PhantomData,
        })
    }

    /// Writes one message. `log_time` is the time of the sample it holds.
    pub fn write<M: WireMessage>(
        &mut self,
        channel: &mut Channel<M>,
        log_time: Timestamp,
        publish_time: Timestamp,
        message: &M,
    ) -> Result<()> {
        let mut buffer = std::mem::take(&mut self.buffer);
        buffer.clear();
        let encoded = encode(&mut buffer, log_time, message)
            .and_then(|()| self.write_encoded(channel, log_time, publish_time, &buffer));
        self.buffer = buffer;
        encoded
    }

    /// Writes one message already encoded by [`encode`] (so that messages can be encoded
    /// on other threads than the one writing). `data` must be an `M` as [`encode`] wrote it.
    pub fn write_encoded<M: WireMessage>(
        &mut self,
        channel: &mut Channel<M>,
        log_time: Timestamp,
        publish_time: Timestamp,
        data: &[u8],
    ) -> Result<()> {
        self.first_log_time.get_or_insert(log_time);
        let header = MessageHeader {
            channel_id: channel.id,
            sequence: channel.sequence,
            log_time: log_time.as_nanos(),
            publish_time: publish_time.as_nanos(),
        };
        channel.sequence = channel.sequence.wrapping_add(1);
        let result = self.inner().write_to_known_channel(&header, data);
        result.map_err(|e| Error::mcap(&self.partial_path, format!("message at {log_time}"), e))
    }

    /// Writes a metadata record.
    pub fn metadata(&mut self, name: &str, record: &Record) -> Result<()> {
        let path = self.partial_path.clone();
        let metadata = mcap::records::Metadata {
            name: name.to_string(),
            metadata: record.clone(),
        };
        self.inner()
            .write_metadata(&metadata)
            .map_err(|e| Error::mcap(&path, format!("metadata {name}"), e))
    }

    /// Closes the file and moves it into place. The `gyrostar` config goes in as the
    /// attachment `config.json`, stamped with the first message's log time.
    pub fn finish(mut self) -> Result<()> {
        let stamp = self.first_log_time.unwrap_or_default().as_nanos();
        let config = self.provenance.config_json.clone().into_bytes();
        let path = self.partial_path.clone();
        let attachment = mcap::Attachment {
            log_time: stamp,
            create_time: stamp,
            name: "config.json".to_string(),
            media_type: "application/json".to_string(),
            data: std::borrow::Cow::Owned(config),
        };
        self.inner()
            .attach(&attachment)
            .map_err(|e| Error::mcap(&path, "config attachment", e))?;
        let Some(writer) = self.writer.take() else {
            unreachable!("LogWriter finished twice")
        };
        finish_mcap(writer, &self.partial_path, &self.final_path)
    }

    /// Where the finished file will be.
    pub fn path(&self) -> &Path {
        &self.final_path
    }
}

impl Drop for LogWriter {
    fn drop(&mut self) {
        if self.writer.is_some() {
            // Unfinished: an error or a panic happened. Leave no half-written output.
            abandon_partial(&self.partial_path);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir() -> tempfile::TempDir {
        tempfile::tempdir().expect("temporary directory")
    }

    #[test]
    fn a_partial_file_is_registered_while_it_is_written() {
        let dir = dir();
        let out = dir.path().join("out.mcap");
        let partial = partial_path_of(&out);
        let log = LogWriter::create(&out, &[], Provenance::default()).expect("create");
        assert!(partial.exists() && partials_being_written().contains(&partial));
        log.finish().expect("finish");
        assert!(out.exists() && !partial.exists());
        assert!(!partials_being_written().contains(&partial));
        let unfinished = LogWriter::create(&out, &[], Provenance::default()).expect("create");
        drop(unfinished);
        assert!(!partial.exists() && !partials_being_written().contains(&partial));
        assert!(out.exists(), "the previous output stays");
    }

    #[test]
    fn a_missing_output_directory_is_named_in_plain_words() {
        let dir = dir();
        let out = dir.path().join("no/such/out.json");
        let e = write_file(&out, b"{}", &[]).expect_err("no directory");
        let text = e.to_string();
        assert!(
            matches!(e, Error::OutputDirectoryMissing { .. })
                && text.contains("does not exist")
                && !text.contains(".partial"),
            "{text}"
        );
        let e = LogWriter::create(&out, &[], Provenance::default())
            .err()
            .expect("no directory")
            .to_string();
        assert!(e.starts_with("output directory"), "{e}");
    }
}
