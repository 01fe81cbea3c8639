//! `gyrostar export LOG --format parquet|csv|ndjson -o DIR`: JSON channels as tables.

use std::path::PathBuf;

use crate::error::Result;
use crate::io::span::TimeBound;

/// Arguments of `gyrostar export`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The MCAP log to export.
    pub log: PathBuf,
    /// The table format.
    #[arg(long, default_value = "parquet")]
    pub format: String,
    /// Only these topics (several may follow one flag, or repeat it).
    #[arg(long, num_args = 1..)]
    pub topics: Vec<String>,
    /// Keep messages from this time: seconds from the log's first message, or RFC 3339.
    #[arg(long)]
    pub start: Option<TimeBound>,
    /// Keep messages before this time: seconds from the log's first message, or RFC 3339.
    #[arg(long)]
    pub end: Option<TimeBound>,
    /// The output directory (one file per topic); it must not exist.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Runs `gyrostar export`.
pub fn run(_args: &Args) -> Result<()> {
    Err(crate::validate::config_error("export", "not built yet"))
}
