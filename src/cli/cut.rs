//! `gyrostar cut LOG [--topics ...] [--start T] [--end T] -o OUT.mcap`.

use std::path::PathBuf;

use crate::error::Result;
use crate::io::span::TimeBound;

/// Arguments of `gyrostar cut`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The MCAP log to cut.
    pub log: PathBuf,
    /// Only these topics (several may follow one flag, or repeat it).
    #[arg(long, num_args = 1..)]
    pub topics: Vec<String>,
    /// Keep messages from this time: seconds from the log's first message, or RFC 3339.
    #[arg(long)]
    pub start: Option<TimeBound>,
    /// Keep messages before this time: seconds from the log's first message, or RFC 3339.
    #[arg(long)]
    pub end: Option<TimeBound>,
    /// The output log.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Runs `gyrostar cut`.
pub fn run(_args: &Args) -> Result<()> {
    Err(crate::validate::config_error("cut", "not built yet"))
}
