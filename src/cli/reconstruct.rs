//! `gyrostar reconstruct FLIGHT.mcap -o RECON.mcap`: the paper's UKF forward and
//! backward, averaged by inverse covariance (paper §3), from any log written by
//! `docs/channels.md` ([`crate::pipeline::reconstruct`](mod@crate::pipeline::reconstruct)).
//! `--calibrate` fits the box's orientation angles first
//! ([`crate::pipeline::calibrate`](mod@crate::pipeline::calibrate)); a `calibrate`
//! output is itself a config.

use std::path::PathBuf;
use std::time::Instant;

use crate::cli::{FlightArgs, print_json};
use crate::error::Result;
use crate::pipeline::reconstruct::CalibrationSummary;
use crate::pipeline::{self, FitExtra, Flight, ReconstructOptions};

/// Arguments of `gyrostar reconstruct`.
#[derive(Debug, clap::Args)]
// A negative number is a value, so that its own check says what is wrong with it.
#[command(allow_negative_numbers = true)]
pub struct Args {
    #[command(flatten)]
    pub common: FlightArgs,
    /// Output log.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Write the forward, backward and bias streams at every sample, not decimated.
    #[arg(long)]
    pub full_rate: bool,
    /// Fit the box's orientation angles first (`gyrostar calibrate`), then reconstruct with them.
    #[arg(long)]
    pub calibrate: bool,
    /// With --calibrate, also fit these (comma-separated): gains, lag, noise (the filter's noise model: gyro white density, bias process, solutions' σ scale), camera-alignment (camera 1's alignment to camera 0).
    #[arg(long, value_delimiter = ',', requires = "calibrate")]
    pub fit: Vec<FitExtra>,
}

/// Runs `gyrostar reconstruct`.
pub fn run(args: &Args) -> Result<()> {
    let started = Instant::now();
    let common = &args.common;
    let config = common.config()?;
    let pool = pipeline::thread_pool(common.threads)?;
    let summary = pool.install(|| {
        let flight = Flight::open_with(&common.flight, common.read_policy())?;
        if !args.calibrate {
            let options = ReconstructOptions::new(
                config,
                common.config.clone(),
                common.gyro_box,
                common.camera,
                args.full_rate,
            )?;
            return pipeline::write_reconstruction(&flight, &options, &args.output, started);
        }
        let config = config.with_fit(&args.fit);
        let fitted = pipeline::calibrate_boxes(&flight, &config, common.gyro_box, common.camera)?;
        if !common.json {
            eprint!("{}", crate::cli::calibrate::summary_text(&fitted.report));
            if let Some(relative) = &fitted.relative {
                eprint!("{}", crate::cli::calibrate::relative_summary_text(relative));
            }
            if let Some(alignment) = &fitted.camera_alignment {
                eprint!(
                    "{}",
                    crate::cli::calibrate::alignment_summary_text(alignment)
                );
            }
        }
        let options = ReconstructOptions::new(
            fitted.config,
            common.config.clone(),
            common.gyro_box,
            common.camera,
            args.full_rate,
        )?;
        let mut summary =
            pipeline::write_reconstruction(&flight, &options, &args.output, Instant::now())?;
        summary.calibration = Some(CalibrationSummary::of(&fitted.report));
        Ok(summary)
    })?;
    if common.json {
        print_json(&summary)?;
    } else {
        let t = &summary.timing;
        println!(
            "reconstructed {} samples: {} solutions, {} used, {} rejected, {} gaps ({} restarts){}; read {:.1} s, filter {:.1} s, write {:.1} s ({:.0} samples/s overall)",
            summary.samples,
            summary.solutions,
            summary.solutions_used,
            summary.rejected,
            summary.gaps,
            summary.restarts,
            time_findings(&summary),
            t.read_s,
            t.filter_s,
            t.write_s,
            summary.samples as f64 / t.total_s.max(1e-9)
        );
    }
    Ok(())
}

/// The time audit's findings for the summary line (empty for a clean log).
fn time_findings(s: &pipeline::Summary) -> String {
    let findings: Vec<String> = [
        (s.gyro_out_of_order, "gyro samples out of order (re-sorted)"),
        (s.gyro_duplicates, "duplicate gyro samples (used once)"),
        (
            s.solutions_out_of_order,
            "solutions out of order (re-sorted)",
        ),
        (s.solution_duplicates, "duplicate solutions (used once)"),
        (
            s.solutions_outside_gyro_span,
            "solutions outside the gyro span (not used)",
        ),
    ]
    .into_iter()
    .filter(|(n, _)| *n > 0)
    .map(|(n, what)| format!("{n} {what}"))
    .collect();
    if findings.is_empty() {
        String::new()
    } else {
        format!(", {}", findings.join(", "))
    }
}
