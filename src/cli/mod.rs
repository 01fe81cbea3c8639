//! The command line: one module per subcommand, `run` dispatches. Results go to stdout,
//! diagnostics and progress to stderr.

use std::path::PathBuf;

use clap::{Parser, Subcommand};

use crate::error::Result;
use crate::io::reader::ReadPolicy;
use crate::io::span::TimeBound;
use crate::pipeline::{CameraChoice, GyroChoice, ReconstructConfig};

pub mod allan;
pub mod boxes;
pub mod calibrate;
pub mod campaign;
pub mod cut;
pub mod demo;
pub mod doctor;
pub mod evaluate;
pub mod example;
pub mod export;
pub mod import;
pub mod info;
pub mod interrupt;
pub mod metadata;
pub mod pointing;
pub mod realtime;
pub mod reconstruct;
pub mod simulate;

/// Telescope pointing from gyroscopes and star cameras, kept as MCAP logs.
#[derive(Debug, Parser)]
#[command(name = "gyrostar", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Describe a log: channels, schemas, counts, rates, time span, gaps, metadata.
    Info(info::Args),
    /// Simulate a flight into MCAP (paper §5): parent pointing, gyros, star cameras, coarse sensors.
    Simulate(simulate::Args),
    /// Reconstruct the attitude with the forward/backward UKF, averaged by inverse covariance (paper §3).
    Reconstruct(reconstruct::Args),
    /// Fit a gyro box's orientation angles by Levenberg–Marquardt on the filter's residuals (paper §3, §7).
    Calibrate(calibrate::Args),
    /// Evaluate a reconstruction by the paper's three methods (§7), with the theory of appendices A–B.
    Evaluate(evaluate::Args),
    /// Allan deviation of gyro channels (fig. 3): white level and bias-instability minimum.
    Allan(allan::Args),
    /// The in-flight real-time estimate from all sensors (paper §2, fig. 2).
    Realtime(realtime::Args),
    /// The main job: simulate a 2 h full-noise flight, calibrate, reconstruct and evaluate it.
    Demo(demo::Args),
    /// Bring a team's own recording in: CSV, a GetData dirfile or a ROS 2 bag, by a spec.
    Import(import::Args),
    /// Write a short synthetic log with the catalogue's input channels (a format example).
    Example(example::Args),
    /// JSON channels as tables: Parquet, CSV or NDJSON, one file per topic.
    Export(export::Args),
    /// A copy of a log with only some topics or a time span, metadata and attachments kept.
    Cut(cut::Args),
    /// List, read or write a log's metadata records (a copy is written; the input stays).
    Metadata(metadata::Args),
    /// Check a log: CRCs, summary and indexes, messages against their schemas, and what
    /// `reconstruct` needs.
    Doctor(doctor::Args),
    /// Box A against box B: the difference of their camera-frame rates, its Allan
    /// deviation and what the motion leaves in it (no star camera needed).
    Boxes(boxes::Args),
    /// Every detector of a focal plane at its own sample times (RA, Dec, polarisation
    /// angle and σ's) from a reconstruction, as Parquet for the map-maker.
    Pointing(pointing::Args),
    /// Monte-Carlo campaigns: plan, run (one shard or all), Slurm job arrays, merge.
    Campaign(campaign::Args),
}

/// The messages a log tool (`export`, `cut`) keeps: some topics and a span of log time.
#[derive(Debug, clap::Args)]
pub struct SelectArgs {
    /// Only these topics (several may follow one flag, or repeat it).
    #[arg(long, num_args = 1..)]
    pub topics: Vec<String>,
    /// Keep messages from this time: seconds from the log's first message, or RFC 3339.
    #[arg(long)]
    pub start: Option<TimeBound>,
    /// Keep messages before this time: seconds from the log's first message, or RFC 3339.
    #[arg(long)]
    pub end: Option<TimeBound>,
}

/// The arguments `reconstruct` and `calibrate` share: which flight, config, box and
/// cameras, how many threads, and JSON output.
#[derive(Debug, clap::Args)]
pub struct FlightArgs {
    /// The flight log.
    pub flight: PathBuf,
    /// A JSON reconstruction config (`ReconstructConfig`; a `calibrate` result works too;
    /// its `calibrate` section sets the fit).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Gyro box: A, B, or both (fused by their noise into one reconstruction).
    #[arg(long, default_value = "A")]
    pub gyro_box: GyroChoice,
    /// Star camera(s): 0, 1 or both.
    #[arg(long, default_value = "0")]
    pub camera: CameraChoice,
    /// Worker threads (default: all cores). The output does not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
    /// Read a flight that is cut short or damaged as far as it is intact: a chunk that
    /// fails its checks is left out (a gap), each finding reported. Without it such a
    /// flight is refused.
    #[arg(long)]
    pub salvage: bool,
}

impl FlightArgs {
    /// How the flight is read: strict, or its intact part with `--salvage`.
    pub fn read_policy(&self) -> ReadPolicy {
        ReadPolicy::salvage_if(self.salvage)
    }

    /// The config file's contents, or the defaults.
    pub fn config(&self) -> Result<ReconstructConfig> {
        match &self.config {
            Some(path) => ReconstructConfig::from_file(path),
            None => Ok(ReconstructConfig::default()),
        }
    }
}

/// Prints `value` as pretty JSON on stdout; a value that cannot be printed is an error.
pub fn print_json<T: serde::Serialize>(value: &T) -> Result<()> {
    let text = serde_json::to_string_pretty(value).map_err(|e| crate::Error::Config {
        field: "--json".into(),
        reason: format!("the result could not be written as JSON: {e}"),
    })?;
    println!("{text}");
    Ok(())
}

/// Runs one parsed command line.
pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Info(args) => info::run(&args),
        Command::Example(args) => example::run(&args),
        Command::Import(args) => import::run(&args),
        Command::Simulate(args) => simulate::run(&args),
        Command::Reconstruct(args) => reconstruct::run(&args),
        Command::Calibrate(args) => calibrate::run(&args),
        Command::Evaluate(args) => evaluate::run(&args),
        Command::Allan(args) => allan::run(&args),
        Command::Realtime(args) => realtime::run(&args),
        Command::Demo(args) => demo::run_demo(&args),
        Command::Export(args) => export::run(&args),
        Command::Cut(args) => cut::run(&args),
        Command::Metadata(args) => metadata::run(&args),
        Command::Doctor(args) => doctor::run(&args),
        Command::Boxes(args) => boxes::run(&args),
        Command::Pointing(args) => pointing::run(&args),
        Command::Campaign(args) => campaign::run(&args),
    }
}
