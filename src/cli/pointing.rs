//! `gyrostar pointing RECON.mcap --times TIMES --focal-plane FP.json -o POINTING.parquet`:
//! every detector at its own sample times ([`crate::pipeline::pointing`]).

use std::path::PathBuf;

use crate::cli::print_json;
use crate::error::{Error, Result};
use crate::io::detector_times::TimeSpec;
use crate::io::reader::ReadPolicy;
use crate::model::interpolate::Interpolation;
use crate::model::time::Timestamp;
use crate::pipeline::pointing::{PointingOptions, PointingSummary, pointing};

/// Arguments of `gyrostar pointing`.
#[derive(Debug, clap::Args)]
#[command(allow_negative_numbers = true)]
pub struct Args {
    /// The reconstruction (`/reconstruction/attitude`), or any log with the `--topic`.
    pub recon: PathBuf,
    /// The detector times: `.npy` (int64 ns since the Unix epoch, or float64 seconds
    /// since `--times-epoch`), `.parquet` or `.csv` with a `t_ns` (or `t_s`) column.
    #[arg(long, required_unless_present = "rate_hz", conflicts_with = "rate_hz")]
    pub times: Option<PathBuf>,
    /// The epoch that times in seconds count from: RFC 3339 or ns since the Unix epoch.
    #[arg(long, value_parser = parse_epoch_ns)]
    pub times_epoch: Option<i64>,
    /// Instead of `--times`: detector samples at this rate (Hz) from `--start` …
    #[arg(long, requires = "start")]
    pub rate_hz: Option<f64>,
    /// … (RFC 3339 or ns since the Unix epoch) …
    #[arg(long, value_parser = parse_epoch_ns)]
    pub start: Option<i64>,
    /// … for this long (s).
    #[arg(long, requires = "rate_hz")]
    pub duration_s: Option<f64>,
    /// The focal plane: `{"detectors": [{"name", "offset_rad": [x, y],
    /// "polarization_rad"}, …], "telescope_from_camera_rad": [r1, r2, r3]}`.
    #[arg(long)]
    pub focal_plane: PathBuf,
    /// The Parquet table to write.
    #[arg(short, long)]
    pub output: PathBuf,
    /// The attitude channel: a `gyrostar.AttitudeEstimate` (σ's carried) or
    /// `/truth/attitude` of a simulated flight (σ's 0).
    #[arg(long, default_value = crate::io::topics::RECONSTRUCTION_ATTITUDE)]
    pub topic: String,
    /// Between gyro samples: `cubic` (four samples, fourth order) or `slerp` (the
    /// interval's constant rate).
    #[arg(long, default_value = "cubic", value_parser = parse_interpolation)]
    pub interpolation: Interpolation,
    /// Write the boresight's quaternion per time in TOAST's convention instead.
    #[arg(long)]
    pub quaternions: bool,
    /// The detector clock: `t_gyro = t_ref + rate·(t_det − t_ref) + offset` (overrides
    /// FP.json's `clock_offset_s`).
    #[arg(long)]
    pub clock_offset_s: Option<f64>,
    /// The clock's rate (overrides FP.json's `clock_rate`).
    #[arg(long)]
    pub clock_rate: Option<f64>,
    /// t_ref: RFC 3339 or ns since the Unix epoch (default: the first detector time).
    #[arg(long, value_parser = parse_epoch_ns)]
    pub clock_reference: Option<i64>,
    /// Two attitude samples further apart than this hold a gap, s (default 2.5 steps).
    #[arg(long)]
    pub max_gap_s: Option<f64>,
    /// zstd level of the Parquet pages (0: uncompressed).
    #[arg(long, default_value_t = 1)]
    pub zstd_level: i32,
    /// Worker threads (default: all cores). The output does not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
    /// Read a reconstruction that is cut short or damaged as far as it is intact.
    #[arg(long)]
    pub salvage: bool,
}

fn parse_interpolation(s: &str) -> std::result::Result<Interpolation, String> {
    match s {
        "cubic" => Ok(Interpolation::Cubic),
        "slerp" => Ok(Interpolation::Slerp),
        _ => Err(format!("`{s}`: cubic or slerp")),
    }
}

fn parse_epoch_ns(s: &str) -> std::result::Result<i64, String> {
    if let Ok(ns) = s.parse::<i64>() {
        return Ok(ns);
    }
    Timestamp::parse_utc(s)
        .and_then(|t| i64::try_from(t.as_nanos()).ok())
        .ok_or_else(|| {
            format!("`{s}`: an RFC 3339 time (2013-01-01T00:00:00Z) or ns since the Unix epoch")
        })
}

/// Runs `gyrostar pointing`.
pub fn run(args: &Args) -> Result<()> {
    let times = match (&args.times, args.rate_hz, args.start) {
        (Some(path), _, _) => TimeSpec::File {
            path: path.clone(),
            epoch_ns: args.times_epoch,
        },
        (None, Some(rate_hz), Some(start_ns)) => {
            let Some(duration_s) = args.duration_s.filter(|d| d.is_finite() && *d > 0.0) else {
                return Err(Error::Config {
                    field: "--duration-s".into(),
                    reason: "a positive duration goes with --rate-hz".into(),
                });
            };
            TimeSpec::Rate {
                start_ns,
                rate_hz,
                count: (duration_s * rate_hz).floor() as u64,
            }
        }
        _ => {
            return Err(Error::Config {
                field: "--times".into(),
                reason: "give --times, or --rate-hz with --start and --duration-s".into(),
            });
        }
    };
    let mut options = PointingOptions::new(
        args.recon.clone(),
        times,
        args.focal_plane.clone(),
        args.output.clone(),
    );
    options.topic = args.topic.clone();
    options.interpolation = args.interpolation;
    options.quaternions = args.quaternions;
    options.clock_offset_s = args.clock_offset_s;
    options.clock_rate = args.clock_rate;
    options.clock_reference_ns = args.clock_reference;
    options.max_gap_s = args.max_gap_s;
    options.zstd_level = args.zstd_level;
    options.policy = ReadPolicy::salvage_if(args.salvage);
    options.progress = !args.json;
    let summary = crate::pipeline::thread_pool(args.threads)?.install(|| pointing(&options))?;
    warn_left_out(&summary);
    if args.json {
        print_json(&summary)
    } else {
        let what = if summary.quaternions {
            "boresight quaternions".to_string()
        } else {
            format!("{} detectors", summary.detectors)
        };
        println!(
            "{}: {} rows ({what} at {} of {} times, {} interpolation) in {:.2} s, {:.2} M rows/s",
            summary.output,
            summary.rows,
            summary.times_written,
            summary.times,
            summary.interpolation,
            summary.seconds,
            summary.rows_per_s / 1e6
        );
        Ok(())
    }
}

fn warn_left_out(s: &PointingSummary) {
    if s.left_out_outside + s.left_out_in_gaps > 0 {
        eprintln!(
            "warning: {} detector times left out: {} outside {}'s span, {} in its gaps (steps over {:.4} s); the first at {}",
            s.left_out_outside + s.left_out_in_gaps,
            s.left_out_outside,
            s.topic,
            s.left_out_in_gaps,
            s.max_gap_s,
            s.first_left_out.as_deref().unwrap_or("?")
        );
    }
}
