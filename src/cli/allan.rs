//! `gyrostar allan LOG.mcap [--topic /gyro/A]... [--raw] [--json F.json] [--plot F.svg]`:
//! the Allan deviation of gyro channels (paper §4, fig. 3;
//! [`crate::pipeline::allan`]).

use std::path::PathBuf;

use crate::error::Result;
use crate::pipeline::allan::{AllanOptions, allan_report, table, write_json, write_plot};

/// Arguments of `gyrostar allan`.
#[derive(Clone, Debug, clap::Args)]
// A negative number is a value, so that its own check says what is wrong with it.
#[command(allow_negative_numbers = true)]
pub struct Args {
    /// The log with the gyro channels.
    pub log: PathBuf,
    /// A gyro channel (repeat for more: `--topic /gyro/A --topic /gyro/B`).
    #[arg(long = "topic", default_value = "/gyro/A")]
    pub topics: Vec<String>,
    /// Take the readings as they are, even when the log could remove the motion.
    #[arg(long)]
    pub raw: bool,
    /// The τ range the white level is read on, s.
    #[arg(long = "white-from", default_value_t = 0.3)]
    pub white_from_s: f64,
    /// Its upper end, s (the bias-instability minimum is searched beyond it).
    #[arg(long = "white-to", default_value_t = 3.0)]
    pub white_to_s: f64,
    /// τ values per decade.
    #[arg(long, default_value_t = 10)]
    pub points_per_decade: usize,
    /// Write the result as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write fig. 3 as SVG.
    #[arg(long)]
    pub plot: Option<PathBuf>,
}

/// Runs `gyrostar allan`.
pub fn run(args: &Args) -> Result<()> {
    let options = AllanOptions {
        log: args.log.clone(),
        topics: args.topics.clone(),
        raw: args.raw,
        white_from_s: args.white_from_s,
        white_to_s: args.white_to_s,
        points_per_decade: args.points_per_decade,
    };
    let report = allan_report(&options)?;
    print!("{}", table(&report));
    if let Some(path) = &args.json {
        write_json(path, &report, &args.log)?;
    }
    if let Some(path) = &args.plot {
        write_plot(path, &report, &args.log)?;
        eprintln!("wrote {}", path.display());
    }
    Ok(())
}
