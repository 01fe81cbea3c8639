//! The crate's error type. Every variant names what a user needs to find the fault:
//! the file, the channel, the field, the time.

use std::path::PathBuf;

use crate::model::time::Timestamp;

/// Result with the crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// What can go wrong, with enough context to act on it.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// An operating-system error on a file.
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },

    /// The file is not an MCAP file at all.
    #[error("{}: not an MCAP file ({reason})", path.display())]
    NotMcap { path: PathBuf, reason: String },

    /// The file is damaged: a record, a CRC or an index is wrong.
    #[error("{}: damaged at byte {offset}: {reason}", path.display())]
    Damaged {
        path: PathBuf,
        offset: u64,
        reason: String,
    },

    /// The file ends before its footer: the recording stopped or the copy is partial.
    #[error("{}: cut short at byte {offset} of {size}: {reason}", path.display())]
    CutShort {
        path: PathBuf,
        offset: u64,
        size: u64,
        reason: String,
    },

    /// The MCAP library refused a record.
    #[error("{}: {context}: {source}", path.display())]
    Mcap {
        path: PathBuf,
        context: String,
        #[source]
        source: mcap::McapError,
    },

    /// A message's JSON does not decode into its wire type.
    #[error("{}: topic {topic} at log time {log_time}: field `{field}`: {reason}", path.display())]
    Decode {
        path: PathBuf,
        topic: String,
        log_time: Timestamp,
        field: String,
        reason: String,
    },

    /// A message decoded but holds a value the method cannot use (NaN, a negative σ, …).
    #[error("{}: topic {topic} at log time {log_time}: field `{field}`: {reason}", path.display())]
    InvalidValue {
        path: PathBuf,
        topic: String,
        log_time: Timestamp,
        field: String,
        reason: String,
    },

    /// A channel's log times go back or jump in a way no re-sorting repairs (a clock
    /// set back or jumped forward: [`crate::io::timeline`]).
    #[error("{}: topic {topic} at log time {log_time}: field `log_time`: {reason}", path.display())]
    Time {
        path: PathBuf,
        topic: String,
        log_time: Timestamp,
        reason: String,
    },

    /// A channel the command needs is not in the log.
    #[error("{}: no channel `{topic}` ({hint})", path.display())]
    MissingTopic {
        path: PathBuf,
        topic: String,
        hint: String,
    },

    /// A channel the command needs is in the log but holds nothing it can use.
    #[error("{}: `{topic}` holds no messages: {need}", path.display())]
    NoMessages {
        path: PathBuf,
        topic: String,
        need: String,
    },

    /// A metadata record or key the command needs is missing or malformed.
    #[error("{}: metadata `{record}` key `{key}`: {reason}", path.display())]
    Metadata {
        path: PathBuf,
        record: String,
        key: String,
        reason: String,
    },

    /// A metadata record asked for by name is not in the log.
    #[error("{}: no metadata record `{record}` (the log's records: {present})", path.display())]
    MissingRecord {
        path: PathBuf,
        record: String,
        /// The names present, or `none`.
        present: String,
    },

    /// The output path is one of the inputs.
    #[error("{}: refusing to write the output over an input file", path.display())]
    WouldOverwriteInput { path: PathBuf },

    /// A configuration value is invalid.
    #[error("config field `{field}`: {reason}")]
    Config { field: String, reason: String },

    /// A config file does not parse or decode: where in the user's own file, and which
    /// field (empty for a syntax error).
    #[error("{}: line {line} column {column}: {}{reason}", path.display(), field_part(field))]
    ConfigFile {
        path: PathBuf,
        line: usize,
        column: usize,
        field: String,
        reason: String,
    },

    /// The directory an output is to go in does not exist.
    #[error("output directory {} does not exist (for {})", dir.display(), output.display())]
    OutputDirectoryMissing { dir: PathBuf, output: PathBuf },

    /// A foreign recording (`import`) or its spec holds something the import cannot use:
    /// `origin` names the file (and topic, field, column, row).
    #[error("{origin}: {reason}")]
    Import { origin: String, reason: String },

    /// `doctor` found something wrong with a log; its report (on stdout) says what and where.
    #[error("{}: doctor found {problems} problem(s): see its report on stdout", path.display())]
    Unhealthy { path: PathBuf, problems: usize },

    /// A numeric method failed in a way the caller must hear about.
    #[error("{stage} at {time}: {reason}")]
    Numeric {
        stage: String,
        time: Timestamp,
        reason: String,
    },
}

/// `config field `F`: ` before a reason, or nothing when there is no field.
fn field_part(field: &str) -> String {
    if field.is_empty() {
        String::new()
    } else {
        format!("config field `{field}`: ")
    }
}

impl Error {
    /// Wraps an I/O error with the path it happened on.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }

    /// Wraps an MCAP error with the path and what was being done.
    pub fn mcap(
        path: impl Into<PathBuf>,
        context: impl Into<String>,
        source: mcap::McapError,
    ) -> Self {
        Error::Mcap {
            path: path.into(),
            context: context.into(),
            source,
        }
    }
}
