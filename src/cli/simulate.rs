//! `gyrostar simulate`: a flight into MCAP (paper §5).
//!
//! ```text
//! gyrostar simulate [--preset NAME] [--config FILE.json] [--duration SECONDS] [--seed N] [--full-truth] -o FLIGHT.mcap
//! gyrostar simulate --preset NAME --print-config
//! ```

use std::path::PathBuf;

use crate::cli::print_json;
use crate::error::{Error, Result};
use crate::io::Provenance;
use crate::io::detector_times::TimeSpec;
use crate::io::topics;
use crate::pipeline::simulate::{DEFAULT_PRESET, SimRequest, parse_duration_s, write_flight_with};

/// Arguments of `gyrostar simulate`.
#[derive(Debug, clap::Args)]
// A negative number is a value, so that its own check says what is wrong with it.
#[command(allow_negative_numbers = true)]
pub struct Args {
    /// Preset: white-noise, full-noise (default), ld-flight, raster, ground.
    #[arg(long, default_value = DEFAULT_PRESET)]
    pub preset: String,
    /// A JSON config (as `--print-config` prints) applied over the preset.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Flight length: seconds, or with a unit (90m, 2h, 11d).
    #[arg(long, value_parser = parse_duration_s, allow_hyphen_values = true)]
    pub duration: Option<f64>,
    /// Random seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Output log.
    #[arg(short, long, required_unless_present = "print_config")]
    pub output: Option<PathBuf>,
    /// Print the full config and exit.
    #[arg(long)]
    pub print_config: bool,
    /// Print the summary as JSON on stdout.
    #[arg(long)]
    pub json: bool,
    /// Take the parent pointing from an attitude channel of this log (smoothed); the
    /// flight then starts at its first sample and lasts its span unless --duration says.
    #[arg(long)]
    pub parent_from: Option<PathBuf>,
    /// The attitude channel of --parent-from (fields ra_rad, dec_rad, roll_rad).
    #[arg(long, default_value = topics::RECONSTRUCTION_ATTITUDE)]
    pub topic: String,
    /// Moving-average window applied to the --parent-from attitude, seconds.
    #[arg(long, default_value_t = 0.5)]
    pub parent_smoothing_s: f64,
    /// Take each camera's image times from this log's /star_camera/N/trigger channels.
    #[arg(long)]
    pub triggers_from: Option<PathBuf>,
    /// Every truth channel at every gyro sample: /truth/gyro_bias/* (by default about
    /// 1 Hz), /truth/horizontal and /tf (10 Hz).
    #[arg(long)]
    pub full_truth: bool,
    /// Also write the exact parent attitude at these times (`/truth/attitude_at_times`):
    /// a `.npy`, `.parquet` or `.csv` of int64 ns since the Unix epoch (`t_ns`), as
    /// `pointing --times` reads.
    #[arg(long)]
    pub truth_at: Option<PathBuf>,
}

/// Runs `gyrostar simulate`.
pub fn run(args: &Args) -> Result<()> {
    let request = SimRequest {
        preset: args.preset.clone(),
        config_path: args.config.clone(),
        duration_s: args.duration,
        seed: args.seed,
        parent_from: args.parent_from.clone(),
        parent_topic: args.topic.clone(),
        parent_smoothing_s: args.parent_smoothing_s,
        triggers_from: args.triggers_from.clone(),
        full_truth: args.full_truth,
        truth_at: args.truth_at.clone().map(|path| TimeSpec::File {
            path,
            epoch_ns: None,
        }),
    };
    let (config, sim_inputs) = request.resolve()?;
    if args.print_config {
        return print_json(&config);
    }
    let config_json = serde_json::to_string_pretty(&config).map_err(|e| Error::Config {
        field: "config".into(),
        reason: e.to_string(),
    })?;
    let Some(output) = &args.output else {
        return Err(Error::Config {
            field: "--output".into(),
            reason: "required".into(),
        });
    };
    let inputs = request.input_paths();
    let started = std::time::Instant::now();
    let provenance = Provenance::from_env(config_json, Some(config.seed));
    let summary = write_flight_with(&config, sim_inputs, output, &inputs, provenance, true)?;
    let elapsed_s = started.elapsed().as_secs_f64();
    if args.json {
        let value = serde_json::json!({
            "output": output.display().to_string(),
            "samples": summary.samples,
            "images": summary.images,
            "solutions": summary.solutions,
            "start": summary.start,
            "end": summary.end,
            "elapsed_s": elapsed_s,
            "samples_per_s": summary.samples as f64 / elapsed_s.max(1e-9),
        });
        println!("{value}");
    } else {
        println!(
            "simulated {} samples ({} → {}), {} images, {} solutions, into {} in {:.1} s ({:.0} samples/s)",
            summary.samples,
            summary.start,
            summary.end,
            summary.images,
            summary.solutions,
            output.display(),
            elapsed_s,
            summary.samples as f64 / elapsed_s.max(1e-9)
        );
    }
    Ok(())
}
