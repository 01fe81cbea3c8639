//! `gyrostar realtime`: the in-flight real-time attitude from every sensor (issue #7,
//! paper §2 and fig. 2).
//!
//! ```text
//! gyrostar realtime FLIGHT.mcap -o RT.mcap [--no-star-cameras] [--config FILE.json]
//! gyrostar realtime FLIGHT.mcap --truth [--json] [-o RT.mcap]
//! gyrostar realtime --print-config
//! ```
//!
//! Reads the gyro box, coarse sensors, GPS and star-camera solutions of a flight log and
//! the pre-flight knowledge in its `instrument` record, runs the causal estimator
//! sample by sample, and writes `/realtime/attitude` and `/realtime/sensor/<name>`.
//! With `--truth` (a simulated flight: its `/truth/horizontal` and `/truth/attitude`) it
//! also reports each sensor's stream against the truth (fig. 2) and the real-time error
//! against the 0.5° requirement, with and without the star cameras.

use std::path::PathBuf;

use crate::error::{Error, Result};
use crate::pipeline::realtime::{self, RealtimeOptions, render_text};

/// Arguments of `gyrostar realtime`.
#[derive(Debug, clap::Args)]
// A negative number is a value, so that its own check says what is wrong with it.
#[command(allow_negative_numbers = true)]
pub struct Args {
    /// The flight log.
    #[arg(required_unless_present = "print_config")]
    pub flight: Option<PathBuf>,
    /// Output log (`/realtime/attitude`, `/realtime/sensor/<name>`).
    #[arg(short, long)]
    pub output: Option<PathBuf>,
    /// Leave the star-camera solutions out ("had the star cameras not solved").
    #[arg(long)]
    pub no_star_cameras: bool,
    /// A JSON config (as `--print-config` prints) applied over the defaults.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Compare with the truth of a simulated flight: per-sensor histograms (fig. 2) and
    /// the error against the 0.5° requirement, with and without star cameras.
    #[arg(long)]
    pub truth: bool,
    /// Seconds left out of the report at the start.
    #[arg(long, default_value_t = 60.0)]
    pub warmup: f64,
    /// Print the summary (and report) as JSON on stdout.
    #[arg(long)]
    pub json: bool,
    /// Print the full config and exit.
    #[arg(long)]
    pub print_config: bool,
}

/// Runs `gyrostar realtime`.
pub fn run(args: &Args) -> Result<()> {
    let mut config = match &args.config {
        Some(path) => realtime::load_config(path)?,
        None => realtime::Config::default(),
    };
    if args.no_star_cameras {
        config.use_star_cameras = false;
    }
    if args.print_config {
        crate::cli::print_json(&config)?;
        return Ok(());
    }
    let Some(flight) = &args.flight else {
        return Err(Error::Config {
            field: "FLIGHT".into(),
            reason: "a flight log is required".into(),
        });
    };
    let options = RealtimeOptions::new(
        config,
        args.config.clone(),
        args.output.clone(),
        args.truth,
        args.warmup,
        !args.json,
    )?;
    let outcome = realtime::realtime(flight, &options)?;
    if args.json {
        let value = serde_json::json!({
            "summary": outcome.summary,
            "notes": outcome.notes,
            "report": outcome.reports,
        });
        println!("{value}");
    } else {
        print!("{}", outcome.summary.text());
        for note in &outcome.notes {
            println!("  note: {note}");
        }
        if !outcome.reports.is_empty() {
            print!("{}", render_text(&outcome.reports));
        }
    }
    Ok(())
}
