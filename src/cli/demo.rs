//! `gyrostar demo [--out DIR] [--duration SECONDS]`: the README's main job on a built-in
//! default — simulate a 2 h full-noise LD flight, calibrate and reconstruct it, evaluate
//! it against the paper, and say how to open the logs in Foxglove.
//!
//! Each step runs the same subcommand a user would type (its `run`, on the arguments
//! that command line parses to), so the demo is also a worked example of the command
//! line; the commands are printed as they run.

use std::path::PathBuf;

use crate::cli::{FlightArgs, evaluate, reconstruct, simulate};
use crate::error::{Error, Result};
use crate::io::topics::{self, GyroBoxId};
use crate::pipeline::CameraChoice;
use crate::pipeline::simulate::parse_duration_s;

/// Arguments of `gyrostar demo`.
#[derive(Debug, clap::Args)]
// A negative number is a value, so that its own check says what is wrong with it.
#[command(allow_negative_numbers = true)]
pub struct Args {
    /// Where the logs, the report and the plots go.
    #[arg(long, default_value = "gyrostar-demo")]
    pub out: PathBuf,
    /// Flight length: seconds, or with a unit (90m, 2h).
    #[arg(long, default_value = "2h", value_parser = parse_duration_s, allow_hyphen_values = true)]
    pub duration: f64,
    /// Random seed of the simulated flight.
    #[arg(long, default_value_t = 20121229)]
    pub seed: u64,
}

/// Says what the step does and the command line a user would type for it.
fn announce(what: &str, command: &[&str]) {
    eprintln!("\n== {what}\n$ gyrostar {}", command.join(" "));
}

/// Runs the demo: each step is the subcommand's own `run` on the arguments shown.
pub fn run_demo(args: &Args) -> Result<()> {
    std::fs::create_dir_all(&args.out).map_err(|e| Error::io(&args.out, e))?;
    let started = std::time::Instant::now();
    let flight = args.out.join("flight.mcap");
    let recon = args.out.join("recon.mcap");
    let report = args.out.join("report.json");
    let plots = args.out.join("plots");
    let (flight_s, recon_s) = (flight.display().to_string(), recon.display().to_string());
    let (report_s, plots_s) = (report.display().to_string(), plots.display().to_string());
    let (duration, seed) = (args.duration.to_string(), args.seed.to_string());

    announce(
        "simulate a full-noise LD flight (paper §5)",
        &[
            "simulate",
            "--preset",
            "full-noise",
            "--duration",
            &duration,
            "--seed",
            &seed,
            "-o",
            &flight_s,
        ],
    );
    simulate::run(&simulate::Args {
        preset: "full-noise".into(),
        config: None,
        duration: Some(args.duration),
        seed: Some(args.seed),
        output: Some(flight.clone()),
        print_config: false,
        json: false,
        parent_from: None,
        topic: topics::RECONSTRUCTION_ATTITUDE.into(),
        parent_smoothing_s: 0.5,
        triggers_from: None,
        full_truth: false,
        truth_at: None,
    })?;

    announce(
        "calibrate the gyro angles and reconstruct (paper §3–4)",
        &["reconstruct", &flight_s, "--calibrate", "-o", &recon_s],
    );
    reconstruct::run(&reconstruct::Args {
        common: FlightArgs {
            flight: flight.clone(),
            config: None,
            gyro_box: GyroBoxId::A.into(),
            camera: CameraChoice::Zero,
            threads: None,
            json: false,
            salvage: false,
        },
        output: recon.clone(),
        full_rate: false,
        calibrate: true,
        fit: Vec::new(),
    })?;

    announce(
        "evaluate by the paper's three methods (paper §7)",
        &[
            "evaluate",
            &recon_s,
            "--truth",
            &flight_s,
            "--throw-tolerance",
            "5",
            "--json",
            &report_s,
            "--plots",
            &plots_s,
        ],
    );
    evaluate::run(&evaluate::Args {
        recon,
        truth: Some(flight),
        flight: None,
        throw_s: 40.0,
        throw_tolerance_s: 5.0,
        warm_up_s: 120.0,
        bin_width_s: 2.5,
        min_per_bin: 3,
        hits_per_pixel: 1600.0,
        consecutive_hits: 53.0,
        gyro_box: GyroBoxId::A,
        json: Some(report),
        plots: Some(plots),
        output: None,
    })?;
    println!(
        "\nDone in {:.0} s. In {}:\n  flight.mcap  the simulated flight (truth, gyros, star cameras, coarse sensors)\n  recon.mcap   the reconstruction (attitude, passes, biases, residuals, /tf)\n  report.json  the figures above; plots/ the paper's figures 7–10\n\nOpen the logs in Foxglove: File → Open local file → flight.mcap and recon.mcap,\nthen Layouts → Import from file → tools/foxglove-layout.json (README: Opening a log in Foxglove).",
        started.elapsed().as_secs_f64(),
        args.out.display()
    );
    Ok(())
}
