//! `gyrostar boxes FLIGHT.mcap`: box A against box B.

use crate::error::Result;

/// Arguments of `gyrostar boxes`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The flight log.
    pub flight: std::path::PathBuf,
}

/// Runs `gyrostar boxes`.
pub fn run(_args: &Args) -> Result<()> {
    Ok(())
}
