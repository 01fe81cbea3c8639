//! `gyrostar doctor LOG [--json]`: what is wrong with a log, in plain words.

use std::path::PathBuf;

use crate::error::Result;

/// Arguments of `gyrostar doctor`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The MCAP log to check.
    pub log: PathBuf,
    /// Print the findings as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Runs `gyrostar doctor`.
pub fn run(_args: &Args) -> Result<()> {
    Err(crate::validate::config_error("doctor", "not built yet"))
}
