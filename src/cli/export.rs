//! `gyrostar export LOG --format parquet|csv|ndjson [--topics ...] [--start T] [--end T]
//! -o DIR`: a log's JSON channels as tables, one file per topic
//! ([`crate::pipeline::export`]).

use std::path::PathBuf;

use crate::cli::print_json;
use crate::error::Result;
use crate::io::export::Format;
use crate::io::span::TimeBound;
use crate::pipeline::export::{ExportRequest, export, table};

/// Arguments of `gyrostar export`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The MCAP log to export.
    pub log: PathBuf,
    /// The table format: parquet, csv or ndjson.
    #[arg(long, default_value = "parquet")]
    pub format: Format,
    /// Only these topics (several may follow one flag, or repeat it).
    #[arg(long, num_args = 1..)]
    pub topics: Vec<String>,
    /// Keep messages from this time: seconds from the log's first message, or RFC 3339.
    #[arg(long)]
    pub start: Option<TimeBound>,
    /// Keep messages before this time: seconds from the log's first message, or RFC 3339.
    #[arg(long)]
    pub end: Option<TimeBound>,
    /// The output directory (one file per topic, and export.json); it must not exist.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Read a damaged or cut-short log as far as it is intact.
    #[arg(long)]
    pub salvage: bool,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Runs `gyrostar export`.
pub fn run(args: &Args) -> Result<()> {
    let request = ExportRequest {
        log: args.log.clone(),
        format: args.format,
        topics: args.topics.clone(),
        start: args.start,
        end: args.end,
        output: args.output.clone(),
        salvage: args.salvage,
        progress: true,
    };
    let exported = export(&request)?;
    for warning in &exported.summary.warnings {
        eprintln!("warning: {warning}");
    }
    if args.json {
        print_json(&exported)
    } else {
        print!("{}", table(&exported));
        Ok(())
    }
}
