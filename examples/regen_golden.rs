//! Regenerates the golden logs in `fixtures/golden/` and their expected values, and
//! prints what moved. Run through `tools/regen-fixtures` (which builds the release binary
//! first); the values are measured by the golden tests' own code
//! (`tests/integration/golden.rs`, compiled in here).
//!
//! ```text
//! cargo run --release --example regen_golden -- [--expected-only] [--bin target/release/gyrostar] [NAME ...]
//! ```

use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};

use gyrostar::io::LogFile;

#[path = "../tests/integration/golden.rs"]
mod golden;

fn sim_config(name: &str) -> PathBuf {
    golden::golden_dir().join(format!("{name}.sim.json"))
}

/// Simulates the fixture from its `.sim.json` with the release binary, into a temporary
/// file renamed over the fixture only when whole.
fn simulate(bin: &Path, name: &str, out: &Path) -> Result<(), String> {
    let config = sim_config(name);
    let text =
        std::fs::read_to_string(&config).map_err(|e| format!("{}: {e}", config.display()))?;
    let value: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| format!("{}: {e}", config.display()))?;
    let preset = value["preset"]
        .as_str()
        .ok_or_else(|| format!("{}: no preset", config.display()))?;
    let partial = out.with_extension("mcap.partial");
    // From the repository root with relative paths: the log's provenance record then
    // names `fixtures/golden/…`, not this checkout.
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let relative = |p: &Path| p.strip_prefix(root).unwrap_or(p).to_path_buf();
    let status = Command::new(bin)
        .current_dir(root)
        .args(["simulate", "--preset", preset, "--config"])
        .arg(relative(&config))
        .arg("-o")
        .arg(relative(&partial))
        .status()
        .map_err(|e| format!("{}: {e}", bin.display()))?;
    if !status.success() {
        return Err(format!("simulate {name}: {status}"));
    }
    std::fs::rename(&partial, out).map_err(|e| format!("{}: {e}", out.display()))
}

/// Writes the reconstruct config: gyro box A's true angles, gains and lag, from the
/// flight's `truth` record.
fn write_recon_config(flight: &Path, out: &Path) -> Result<(), String> {
    let log = LogFile::open(flight).map_err(|e| e.to_string())?;
    let truth = log
        .metadata("truth")
        .map_err(|e| e.to_string())?
        .ok_or_else(|| format!("{}: no truth record", flight.display()))?;
    let get = |k: &str| -> Result<serde_json::Value, String> {
        let text = truth
            .get(&format!("gyro_box.A.{k}"))
            .ok_or_else(|| format!("{}: truth has no gyro_box.A.{k}", flight.display()))?;
        serde_json::from_str(text).map_err(|e| format!("gyro_box.A.{k}: {e}"))
    };
    let config = serde_json::json!({
        "gyro_box": { "A": {
            "misalignment_rad": get("misalignment_rad")?,
            "rotation_rad": get("rotation_rad")?,
            "gains": get("gains")?,
            "readout_lag_s": get("readout_lag_s")?,
        }}
    });
    let text = serde_json::to_string_pretty(&config).map_err(|e| e.to_string())? + "\n";
    std::fs::write(out, text).map_err(|e| format!("{}: {e}", out.display()))
}

fn main() -> ExitCode {
    let mut expected_only = false;
    let mut bin = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/release/gyrostar");
    let mut names: Vec<&'static str> = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--expected-only" => expected_only = true,
            "--bin" => match args.next() {
                Some(b) => bin = PathBuf::from(b),
                None => {
                    eprintln!("--bin needs a path");
                    return ExitCode::from(2);
                }
            },
            other => match golden::FIXTURES.iter().find(|n| **n == other) {
                Some(n) => names.push(n),
                None => {
                    eprintln!(
                        "unknown argument `{other}`; fixtures: {}",
                        golden::FIXTURES.join(", ")
                    );
                    return ExitCode::from(2);
                }
            },
        }
    }
    if names.is_empty() {
        names = golden::FIXTURES.to_vec();
    }
    if !bin.is_file() {
        eprintln!("{}: not built (cargo build --release)", bin.display());
        return ExitCode::from(2);
    }
    let work = match tempfile::tempdir() {
        Ok(w) => w,
        Err(e) => {
            eprintln!("temporary directory: {e}");
            return ExitCode::FAILURE;
        }
    };
    let mut moved_total = 0usize;
    for name in names {
        let f = golden::fixture(name);
        if !expected_only {
            eprintln!("== {name}: simulate from {}", sim_config(name).display());
            if let Err(e) = simulate(&bin, name, &f.flight) {
                eprintln!("{e}");
                return ExitCode::FAILURE;
            }
        }
        if let Err(e) = write_recon_config(&f.flight, &f.config) {
            eprintln!("{e}");
            return ExitCode::FAILURE;
        }
        eprintln!("== {name}: reconstruct and evaluate");
        let new = golden::measure(&bin, name, &f.flight, &f.config, work.path());
        let old = std::fs::read_to_string(&f.expected)
            .ok()
            .and_then(|t| serde_json::from_str::<golden::Measured>(&t).ok());
        match &old {
            None => println!("{name}: no previous expected values; writing them"),
            Some(old) => {
                let comparisons = golden::compare(old, &new);
                let changed: Vec<&golden::Comparison> = comparisons
                    .iter()
                    .filter(|c| c.expected.to_bits() != c.got.to_bits())
                    .collect();
                let moved = changed.iter().filter(|c| c.failed()).count();
                moved_total += moved;
                println!(
                    "{name}: {} of {} values changed, {moved} beyond tolerance (old → new):",
                    changed.len(),
                    comparisons.len()
                );
                for c in &changed {
                    println!("  {} {}", if c.failed() { "MOVED " } else { "within" }, c);
                }
            }
        }
        let text = match serde_json::to_string_pretty(&new) {
            Ok(t) => t + "\n",
            Err(e) => {
                eprintln!("{e}");
                return ExitCode::FAILURE;
            }
        };
        let partial = f.expected.with_extension("json.partial");
        if let Err(e) =
            std::fs::write(&partial, text).and_then(|_| std::fs::rename(&partial, &f.expected))
        {
            eprintln!("{}: {e}", f.expected.display());
            return ExitCode::FAILURE;
        }
        println!(
            "{name}: {} reconstructed samples, {} solutions ({} used, {} rejected), {} gaps, {} restarts; parent difference {:.3}″, star-camera difference {:.3}″, UKF estimate {:.3}″",
            new.reconstruct.samples,
            new.reconstruct.solutions,
            new.reconstruct.solutions_used,
            new.reconstruct.rejected,
            new.reconstruct.gaps,
            new.reconstruct.restarts,
            new.metrics.parent_difference.rms_arcsec,
            new.metrics.star_camera_difference.rms_arcsec,
            new.metrics.ukf_estimate.rms_arcsec,
        );
    }
    println!(
        "regen_golden: {moved_total} values moved beyond tolerance; review `git diff fixtures/golden` before committing"
    );
    ExitCode::SUCCESS
}
