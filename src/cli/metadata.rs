//! `gyrostar metadata LOG [get NAME | set NAME KEY=VALUE... -o OUT.mcap]`: list a log's
//! metadata records, print one, or write a copy with one set
//! ([`crate::pipeline::cut::set_metadata`]); the input is never written.

use std::path::PathBuf;

use serde::Serialize;

use crate::cli::print_json;
use crate::error::{Error, Result};
use crate::io::LogFile;
use crate::io::metadata::Record;
use crate::io::reader::ReadPolicy;
use crate::pipeline::cut::{parse_pair, set_metadata};

/// Arguments of `gyrostar metadata`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The MCAP log.
    pub log: PathBuf,
    /// Without an action: list every record.
    #[command(subcommand)]
    pub action: Option<Action>,
    /// Print JSON.
    #[arg(long, global = true)]
    pub json: bool,
    /// Read a log that is cut short or damaged as far as it is intact (each finding
    /// reported). Without it such a log is refused.
    #[arg(long, global = true)]
    pub salvage: bool,
}

/// What `metadata` does with the log.
#[derive(Debug, clap::Subcommand)]
pub enum Action {
    /// Print one record's keys and values.
    Get {
        /// The record's name.
        name: String,
    },
    /// Write a copy of the log with the record `NAME` holding these keys.
    Set {
        /// The record's name.
        name: String,
        /// `KEY=VALUE` pairs.
        #[arg(required = true)]
        pairs: Vec<String>,
        /// The output log.
        #[arg(short, long)]
        output: PathBuf,
    },
}

/// One record as `--json` prints it.
#[derive(Serialize)]
struct Named<'a> {
    name: &'a str,
    metadata: &'a Record,
}

/// Runs `gyrostar metadata`.
pub fn run(args: &Args) -> Result<()> {
    let policy = ReadPolicy::salvage_if(args.salvage);
    let log = LogFile::open_with(&args.log, policy)?;
    let result = match &args.action {
        None => list(&log, args.json),
        Some(Action::Get { name }) => get(&log, name, args.json),
        Some(Action::Set {
            name,
            pairs,
            output,
        }) => set(&log, name, pairs, output, args.json),
    };
    for finding in log.take_findings() {
        eprintln!("warning: {finding}");
    }
    result
}

fn list(log: &LogFile, json: bool) -> Result<()> {
    let records = log.metadata_records()?;
    if json {
        let named: Vec<Named<'_>> = records
            .iter()
            .map(|(name, metadata)| Named { name, metadata })
            .collect();
        return print_json(&named);
    }
    for (name, record) in &records {
        print!("{}", render(name, record));
    }
    Ok(())
}

fn get(log: &LogFile, name: &str, json: bool) -> Result<()> {
    let Some(record) = log.metadata(name)? else {
        let mut present: Vec<String> = Vec::new();
        for (n, _) in log.metadata_records()? {
            if !present.contains(&n) {
                present.push(n);
            }
        }
        return Err(Error::MissingRecord {
            path: log.path().to_path_buf(),
            record: name.to_string(),
            present: if present.is_empty() {
                "none".into()
            } else {
                present.join(", ")
            },
        });
    };
    if json {
        print_json(&Named {
            name,
            metadata: &record,
        })
    } else {
        print!("{}", render(name, &record));
        Ok(())
    }
}

fn set(
    log: &LogFile,
    name: &str,
    pairs: &[String],
    output: &std::path::Path,
    json: bool,
) -> Result<()> {
    let pairs = pairs
        .iter()
        .map(|p| parse_pair(p))
        .collect::<Result<Vec<_>>>()?;
    let summary = set_metadata(log, name, &pairs, output, true)?;
    for warning in &summary.warnings {
        eprintln!("warning: {warning}");
    }
    if json {
        return print_json(&summary);
    }
    println!(
        "{}: record `{}` with {} key(s) ({} record(s) of that name in the input); {} messages on {} channel(s), {} metadata record(s), {} attachment(s)",
        summary.output,
        summary.name,
        summary.metadata.len(),
        summary.replaced_records,
        summary.messages,
        summary.channels,
        summary.metadata_records,
        summary.attachments
    );
    Ok(())
}

/// A record as text: its name, then `  key = value` lines (a value's later lines
/// indented under it).
fn render(name: &str, record: &Record) -> String {
    let mut s = format!("{name}\n");
    for (key, value) in record {
        let value = value.replace('\n', "\n      ");
        s.push_str(&format!("  {key} = {value}\n"));
    }
    s
}
