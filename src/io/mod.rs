//! Everything that touches files or serde: the message wire types and their schemas, the
//! topic catalogue, metadata records, config files, the MCAP writer and readers (the
//! file's structure checked first), the raw copy of a log (`cut`, `metadata set`), the
//! tables of `export`, the time audit of a log's channels in file order, and `doctor`'s
//! checks of a whole log.

pub mod columns_parquet;
pub mod config_file;
pub mod convert;
pub mod copy;
pub mod detector_times;
pub mod doctor;
pub mod export;
pub mod inspect;
pub mod instrument;
pub mod messages;
pub mod metadata;
pub mod reader;
pub mod schemas;
pub mod span;
pub mod structure;
pub mod timeline;
pub mod topics;
pub mod writer;

pub use messages::WireMessage;
pub use reader::{LogFile, Stamped};
pub use writer::{LogWriter, Provenance};
