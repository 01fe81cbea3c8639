//! `gyrostar evaluate`: a reconstruction by the paper's three methods (§7), with the
//! theory of appendices A–B and a consistency check.
//!
//! ```text
//! gyrostar evaluate RECON.mcap [--truth FLIGHT.mcap | --flight FLIGHT.mcap] [--throw 40] [--throw-tolerance 1]
//!     [--warm-up 120] [--json REPORT.json] [--plots DIR] [-o EVAL.mcap]
//! ```
//!
//! RECON.mcap holds `/reconstruction/attitude` at every gyro sample and
//! `/reconstruction/residuals`; FLIGHT.mcap (simulations) `/truth/attitude` at the same log
//! times and the `instrument` record. Without `--truth` the instrument is looked for in
//! RECON.mcap. Samples are matched by log time exactly. What cannot be computed is said
//! in the report's `unavailable`.

use std::path::PathBuf;

use crate::error::Result;
use crate::io::topics::GyroBoxId;
use crate::pipeline::evaluate::{
    EvaluateRequest, evaluate_logs, write_mcap, write_plots, write_report_json,
};

/// Arguments of `gyrostar evaluate`.
#[derive(Clone, Debug, clap::Args)]
// A negative number is a value, so that its own check says what is wrong with it.
#[command(allow_negative_numbers = true)]
pub struct Args {
    /// The reconstruction (`/reconstruction/attitude`, `/reconstruction/residuals`).
    pub recon: PathBuf,
    /// The simulated flight (`/truth/attitude` at the same log times): the parent difference.
    #[arg(long)]
    pub truth: Option<PathBuf>,
    /// The flight log RECON.mcap was reconstructed from, for its solutions' own σ's and
    /// its `instrument` record, without reading any truth in it (`--truth` serves as
    /// it too).
    #[arg(long, conflicts_with = "truth")]
    pub flight: Option<PathBuf>,
    /// Nominal throw length, s.
    #[arg(long = "throw", default_value_t = 40.0)]
    pub throw_s: f64,
    /// Accepted deviation from it, s (±5 s suits the LD motion's uneven turnarounds).
    #[arg(long = "throw-tolerance", default_value_t = 1.0)]
    pub throw_tolerance_s: f64,
    /// Throws and residuals within this time of either end are left out (filter settling), s.
    #[arg(long = "warm-up", default_value_t = 120.0)]
    pub warm_up_s: f64,
    /// Width of the star-camera bins, s.
    #[arg(long = "bin-width", default_value_t = 2.5)]
    pub bin_width_s: f64,
    /// Residuals a bin needs to count as measured (fewer: the fitted growth law).
    #[arg(long, default_value_t = 3)]
    pub min_per_bin: usize,
    /// Appendix B: hits per map pixel.
    #[arg(long, default_value_t = 1600.0)]
    pub hits_per_pixel: f64,
    /// Appendix B: consecutive hits per crossing of a pixel.
    #[arg(long, default_value_t = 53.0)]
    pub consecutive_hits: f64,
    /// The gyro box whose white level the theory uses.
    #[arg(long, default_value = "A")]
    pub gyro_box: GyroBoxId,
    /// Write the report as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write the figures (SVG, after the paper's figs. 7–10) into this directory.
    #[arg(long)]
    pub plots: Option<PathBuf>,
    /// Write the results as MCAP channels (`/evaluation/…`).
    #[arg(short, long)]
    pub output: Option<PathBuf>,
}

impl Args {
    /// The pipeline's request: the logs and settings, without the outputs.
    pub fn request(&self) -> EvaluateRequest {
        EvaluateRequest {
            recon: self.recon.clone(),
            truth: self.truth.clone(),
            flight: self.flight.clone(),
            throw_s: self.throw_s,
            throw_tolerance_s: self.throw_tolerance_s,
            warm_up_s: self.warm_up_s,
            bin_width_s: self.bin_width_s,
            min_per_bin: self.min_per_bin,
            hits_per_pixel: self.hits_per_pixel,
            consecutive_hits: self.consecutive_hits,
            gyro_box: self.gyro_box,
        }
    }
}

/// Runs `gyrostar evaluate`.
pub fn run(args: &Args) -> Result<()> {
    let request = args.request();
    let outcome = evaluate_logs(&request)?;
    println!(
        "gyrostar evaluate: {} ({} samples, {} residuals used){}",
        args.recon.display(),
        outcome.loaded.sample_times.len(),
        outcome.loaded.residuals.len(),
        args.truth
            .as_ref()
            .map(|t| format!(", truth {}", t.display()))
            .unwrap_or_default()
    );
    print!("{}", outcome.report.table());
    if let Some(path) = &args.json {
        write_report_json(path, &request, &outcome)?;
    }
    if let Some(dir) = &args.plots {
        for path in write_plots(dir, &request, &outcome)? {
            eprintln!("wrote {}", path.display());
        }
    }
    if let Some(path) = &args.output {
        write_mcap(path, &request, &outcome)?;
        eprintln!("wrote {}", path.display());
    }
    Ok(())
}
