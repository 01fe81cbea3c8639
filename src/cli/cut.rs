//! `gyrostar cut LOG [--topics ...] [--start T] [--end T] -o OUT.mcap`: a copy of a log
//! with only some topics and a span of log time, every metadata record and attachment
//! kept ([`crate::pipeline::cut::cut`]).

use std::path::PathBuf;

use crate::cli::{SelectArgs, print_json};
use crate::error::Result;
use crate::io::LogFile;
use crate::io::reader::ReadPolicy;
use crate::io::span::span_of;
use crate::pipeline::cut::{CutSummary, cut};

/// Arguments of `gyrostar cut`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The MCAP log to cut.
    pub log: PathBuf,
    #[command(flatten)]
    pub select: SelectArgs,
    /// The output log.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
    /// Cut a log that is cut short or damaged as far as it is intact: what is left out
    /// (a chunk that fails its checks, messages on undeclared channel ids) is reported.
    /// Without it such a log is refused.
    #[arg(long)]
    pub salvage: bool,
}

/// Runs `gyrostar cut`.
pub fn run(args: &Args) -> Result<()> {
    let policy = ReadPolicy::salvage_if(args.salvage);
    let log = LogFile::open_with(&args.log, policy)?;
    let span = span_of(&log, args.select.start, args.select.end)?;
    let summary = cut(&log, &args.select.topics, span, &args.output, true)?;
    for warning in &summary.warnings {
        eprintln!("warning: {warning}");
    }
    if args.json {
        print_json(&summary)
    } else {
        println!("{}", render(&summary));
        Ok(())
    }
}

/// The summary in one line.
fn render(s: &CutSummary) -> String {
    let times = match (&s.first_kept, &s.last_kept) {
        (Some(a), Some(b)) => format!(" ({a} to {b})"),
        _ => String::new(),
    };
    format!(
        "{}: {} of {} messages{times} on {} channel(s) ({}), {} schema(s), {} metadata record(s), {} attachment(s)",
        s.output,
        s.messages_kept,
        s.messages_read,
        s.channels,
        s.topics.join(", "),
        s.schemas,
        s.metadata_records,
        s.attachments
    )
}
