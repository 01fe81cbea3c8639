//! `gyrostar example -o FILE`: a short deterministic log with the catalogue's input
//! channels ([`crate::pipeline::example`]).

use std::path::PathBuf;

use crate::error::Result;
use crate::io::{LogWriter, Provenance};
use crate::pipeline::example::write_example;

/// Arguments of `gyrostar example`.
#[derive(Debug, clap::Args)]
// A negative number is a value, so that its own check says what is wrong with it.
#[command(allow_negative_numbers = true)]
pub struct Args {
    /// Output log.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Length of the log, seconds.
    #[arg(long, default_value_t = 120.0)]
    pub duration_s: f64,
}

/// Writes the example log.
pub fn run(args: &Args) -> Result<()> {
    crate::validate::require_positive("--duration-s", args.duration_s)?;
    let config = serde_json::json!({ "duration_s": args.duration_s }).to_string();
    let mut log = LogWriter::create(&args.output, &[], Provenance::from_env(config, None))?;
    write_example(&mut log, args.duration_s)?;
    log.finish()?;
    eprintln!("wrote {}", args.output.display());
    Ok(())
}
