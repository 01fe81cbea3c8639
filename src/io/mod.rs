//! Everything that touches files or serde: the message wire types and their schemas, the
//! topic catalogue, metadata records, config files, and the MCAP writer and readers.

pub mod config_file;
pub mod convert;
pub mod inspect;
pub mod instrument;
pub mod messages;
pub mod metadata;
pub mod reader;
pub mod schemas;
pub mod structure;
pub mod topics;
pub mod writer;

pub use messages::WireMessage;
pub use reader::{LogFile, Stamped};
pub use writer::{LogWriter, Provenance};
