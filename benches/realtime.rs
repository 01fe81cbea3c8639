//! Benchmark of the real-time estimator in memory (no file I/O): samples/s, best of 5
//! passes over a simulated 30 min full-noise flight (seed 1), on whatever core it is given
//! (`tools/bench-realtime` pins it to one). A timing, so no assertions: it was an ignored
//! test before.
//!
//! ```text
//! cargo bench --bench realtime [-- MINUTES]
//! ```
//!
//! The flight is simulated through the public API into a temporary log and read back as
//! `gyrostar realtime` reads it. Results go to stdout.

use std::process::ExitCode;
use std::time::Instant;

use gyrostar::io::{LogFile, Provenance};
use gyrostar::pipeline::realtime::{load_inputs, read_preflight};
use gyrostar::pipeline::simulate::write_flight;
use gyrostar::realtime::RealtimeConfig;
use gyrostar::realtime::estimator::RealtimeEstimator;
use gyrostar::realtime::replay::replay;
use gyrostar::sim::config::SimConfig;

fn main() -> ExitCode {
    // `cargo bench` adds `--bench`; the flight's length in minutes is the one other argument.
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    let minutes = match args.as_slice() {
        [] => 30.0,
        [m] => match m.parse::<f64>() {
            Ok(m) if m > 0.0 => m,
            _ => return usage(),
        },
        _ => return usage(),
    };
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("flight.mcap");
    let mut sim = SimConfig::preset("full-noise").expect("preset");
    sim.duration_s = minutes * 60.0;
    sim.seed = 1;
    write_flight(&sim, &path, &[], Provenance::default(), false).expect("simulate");
    let log = LogFile::open(&path).expect("open");
    let config = RealtimeConfig::default();
    let preflight = read_preflight(&log, &config).expect("instrument");
    let inputs = load_inputs(&log, &config).expect("inputs");
    let settings = config.settings(&preflight).expect("settings");

    let mut best_s = f64::INFINITY;
    let mut checksum = 0.0;
    for _ in 0..5 {
        let mut estimator = RealtimeEstimator::new(settings.clone()).expect("estimator");
        let started = Instant::now();
        replay(&inputs, &mut estimator, |e| -> Result<(), ()> {
            if let Some(h) = &e.estimate().horizontal {
                checksum += h.az_rad;
            }
            Ok(())
        })
        .expect("replay");
        best_s = best_s.min(started.elapsed().as_secs_f64());
    }
    let samples = inputs.gyro.len() as f64;
    println!(
        "realtime estimator: {samples} samples in {best_s:.4} s (best of 5): {:.2} M samples/s (checksum {checksum:.3})",
        samples / best_s / 1e6
    );
    ExitCode::SUCCESS
}

fn usage() -> ExitCode {
    eprintln!("usage: cargo bench --bench realtime [-- MINUTES]");
    ExitCode::from(2)
}
