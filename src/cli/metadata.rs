//! `gyrostar metadata LOG [get NAME | set NAME KEY=VALUE... -o OUT.mcap]`.

use std::path::PathBuf;

use crate::error::Result;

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

/// Runs `gyrostar metadata`.
pub fn run(_args: &Args) -> Result<()> {
    Err(crate::validate::config_error("metadata", "not built yet"))
}
