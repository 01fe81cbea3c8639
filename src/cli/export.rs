//! `gyrostar export LOG --format parquet|csv|ndjson [--topics ...] [--start T] [--end T]
//! -o DIR`: a log's JSON channels as tables, one file per topic
//! ([`crate::pipeline::export`]).

use std::path::PathBuf;

use crate::cli::{SelectArgs, print_json};
use crate::error::Result;
use crate::io::export::Format;
use crate::pipeline::export::{ExportRequest, export, table};

/// Arguments of `gyrostar export`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The MCAP log to export.
    pub log: PathBuf,
    /// The table format: parquet, csv or ndjson.
    #[arg(long, default_value = "parquet")]
    pub format: Format,
    #[command(flatten)]
    pub select: SelectArgs,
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
        topics: args.select.topics.clone(),
        start: args.select.start,
        end: args.select.end,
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
