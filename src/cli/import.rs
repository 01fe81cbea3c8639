//! `gyrostar import FORMAT SOURCE --spec SPEC.json -o FLIGHT.mcap`: a team's own
//! recording as a flight log ([`crate::pipeline::import`]; the spec is documented in
//! `docs/import.md`).

use std::path::PathBuf;

use crate::cli::print_json;
use crate::error::Result;
use crate::pipeline::import::{ImportFormat, ImportOptions, ImportSummary, import, rate_text};

/// Arguments of `gyrostar import`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The recording's format: csv, dirfile or ros2.
    pub format: ImportFormat,
    /// The recording: a CSV file (or a directory of them, each stream naming its `file`), a
    /// dirfile directory, a ROS 2 bag (.mcap, or its directory).
    pub source: PathBuf,
    /// The spec: what the recording leaves implicit (time base, units, mount, fixes).
    #[arg(long)]
    pub spec: PathBuf,
    /// The flight log to write.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Runs `gyrostar import`.
pub fn run(args: &Args) -> Result<()> {
    let summary = import(&ImportOptions {
        format: args.format,
        source: args.source.clone(),
        spec: args.spec.clone(),
        output: args.output.clone(),
    })?;
    for note in &summary.notes {
        eprintln!("note: {note}");
    }
    if args.json {
        return print_json(&summary);
    }
    print_summary(&summary);
    Ok(())
}

fn print_summary(s: &ImportSummary) {
    println!("wrote {}", s.output);
    println!(
        "  {}: {} samples at {} Hz (median step), {} to {} ({:.1} s); {} steps over 1.5 \
         intervals, largest {:.3} s",
        s.gyro_topic,
        s.gyro_samples,
        rate_text(s.gyro_rate_hz),
        s.start,
        s.end,
        s.span_s,
        s.gyro_gaps,
        s.largest_step_s
    );
    let cameras: Vec<String> = s
        .fixes_per_camera
        .iter()
        .map(|(c, n)| format!("{n} from camera {c}"))
        .collect();
    println!(
        "  fixes: {}{}",
        s.fixes,
        if cameras.is_empty() {
            String::new()
        } else {
            format!(" ({})", cameras.join(", "))
        }
    );
    println!("  gps: {} positions; truth: {} attitudes", s.gps, s.truth);
    if s.reconstruct_needs.is_empty() {
        println!("  reconstruct: has what it needs");
    } else {
        println!("  reconstruct needs: {}", s.reconstruct_needs.join("; "));
    }
}
