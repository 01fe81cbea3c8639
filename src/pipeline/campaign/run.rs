//! One run of a campaign: simulate the point's flight with the run's seed, reconstruct it
//! (calibrating first if the chain says so), evaluate it against the flight's truth, and
//! write the shard's `report.json` (the whole evaluation) and `result.json` (its
//! figures, the run's parameters and the campaign's hash: what `merge` reads).
//!
//! `result.json` holds nothing of where or when the run happened (no paths, no times),
//! so it is the same file whichever machine, thread count or scheduler ran it. Outputs
//! are written whole (temporary file, then rename); the logs are removed after the
//! evaluation unless the campaign keeps them.

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::{Campaign, RunSpec, parameter_map};
use crate::error::{Error, Result};
use crate::io::topics::GyroBoxId;
use crate::io::writer::{Provenance, write_file};
use crate::pipeline::config::GyroChoice;
use crate::pipeline::evaluate::{EvaluateRequest, evaluate_logs};
use crate::pipeline::progress::Progress;
use crate::pipeline::reconstruct::ReconstructOptions;
use crate::pipeline::simulate::write_flight;
use crate::pipeline::{Flight, calibrate_boxes, write_reconstruction};

/// The figures a run reports, each from the evaluation report by its JSON pointer:
/// `(column, pointer)`. Unavailable figures are `null` (NaN in the table).
pub const FIGURES: &[(&str, &str)] = &[
    (
        "parent_difference_rms_arcsec",
        "/parent_difference/rms_arcsec",
    ),
    (
        "parent_difference_dec_rms_arcsec",
        "/parent_difference/dec_rms_arcsec",
    ),
    (
        "parent_difference_cross_dec_rms_arcsec",
        "/parent_difference/cross_dec_rms_arcsec",
    ),
    (
        "star_camera_difference_rms_arcsec",
        "/star_camera_difference/rms_arcsec",
    ),
    (
        "star_camera_eq4_rms_arcsec",
        "/star_camera_difference/paper_eq4/rms_arcsec",
    ),
    ("ukf_estimate_rms_arcsec", "/ukf_estimate/rms_arcsec"),
    (
        "theory_white_noise_rms_arcsec",
        "/theory/white_noise_rms_arcsec",
    ),
];

/// Figures derived from a run's counts at merge time: `(column, numerator, denominator)`.
pub const DERIVED: &[(&str, &str, &str)] = &[(
    "solutions_rejected_fraction",
    "solutions_rejected",
    "solutions",
)];

/// Every figure column of the table: [`FIGURES`], then [`DERIVED`].
pub fn figure_names() -> Vec<&'static str> {
    FIGURES
        .iter()
        .map(|f| f.0)
        .chain(DERIVED.iter().map(|d| d.0))
        .collect()
}

/// The counts a run reports.
pub const COUNTS: &[&str] = &[
    "throws",
    "solutions",
    "solutions_used",
    "solutions_rejected",
];

/// What `result.json` holds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShardResult {
    pub campaign: String,
    pub campaign_sha256: String,
    pub gyrostar_version: String,
    pub shard: usize,
    pub point: usize,
    pub seed: u64,
    pub parameters: std::collections::BTreeMap<String, Value>,
    /// Each of [`FIGURES`], `None` where the evaluation could not give it.
    pub figures: std::collections::BTreeMap<String, Option<f64>>,
    /// Each of [`COUNTS`].
    pub counts: std::collections::BTreeMap<String, u64>,
    /// Why figures are missing, as the evaluation says.
    pub unavailable: Vec<String>,
}

impl ShardResult {
    /// The figure `name` (one of [`figure_names`]), `None` where the run has none.
    pub fn figure(&self, name: &str) -> Option<f64> {
        if let Some(&(_, num, den)) = DERIVED.iter().find(|d| d.0 == name) {
            let den = *self.counts.get(den)?;
            return (den > 0).then(|| *self.counts.get(num).unwrap_or(&0) as f64 / den as f64);
        }
        self.figures.get(name).copied().flatten()
    }
}

/// The shard's directory under the campaign's output directory.
pub fn shard_dir(out: &Path, shard: usize) -> PathBuf {
    out.join("shards").join(format!("shard-{shard:05}"))
}

/// The shard's `result.json`.
pub fn result_path(out: &Path, shard: usize) -> PathBuf {
    shard_dir(out, shard).join("result.json")
}

/// Reads a shard's result, if it has one from this campaign file.
pub fn read_result(campaign: &Campaign, out: &Path, shard: usize) -> Result<Option<ShardResult>> {
    let path = result_path(out, shard);
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(Error::io(&path, e)),
    };
    let result: ShardResult = serde_json::from_str(&text).map_err(|e| Error::Config {
        field: path.display().to_string(),
        reason: format!("not a shard result: {e}"),
    })?;
    if result.campaign_sha256 != campaign.sha256 || result.shard != shard {
        return Err(Error::Config {
            field: path.display().to_string(),
            reason: format!(
                "the result of another campaign file (sha256 {}…, shard {}; this file is {}…): give another --out, or remove it",
                &result.campaign_sha256.get(..12).unwrap_or(""),
                result.shard,
                &campaign.sha256[..12]
            ),
        });
    }
    Ok(Some(result))
}

/// The shards with no result yet.
pub fn missing_shards(campaign: &Campaign, out: &Path) -> Result<Vec<usize>> {
    let mut missing = Vec::new();
    for run in &campaign.runs {
        if read_result(campaign, out, run.shard)?.is_none() {
            missing.push(run.shard);
        }
    }
    Ok(missing)
}

/// Runs one shard into `out`, replacing any earlier result of it; returns its result.
pub fn run_shard(campaign: &Campaign, out: &Path, shard: usize) -> Result<ShardResult> {
    let spec = campaign.run_spec(shard)?;
    let dir = shard_dir(out, shard);
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    let error_path = dir.join("error.txt");
    let outcome = run_in(campaign, spec, &dir);
    match &outcome {
        Ok(_) => {
            let _ = std::fs::remove_file(&error_path);
        }
        Err(e) => {
            // What went wrong, for `merge` and whoever reads the task logs.
            let _ = write_file(&error_path, format!("{e}\n").as_bytes(), &[]);
        }
    }
    if !campaign.file.keep_logs {
        for name in ["flight.mcap", "recon.mcap"] {
            let _ = std::fs::remove_file(dir.join(name));
        }
    }
    outcome
}

fn run_in(campaign: &Campaign, spec: &RunSpec, dir: &Path) -> Result<ShardResult> {
    let resolved = campaign.resolve(spec)?;
    let flight_path = dir.join("flight.mcap");
    let recon_path = dir.join("recon.mcap");
    let config_json = serde_json::to_string(&resolved.sim).map_err(|e| Error::Config {
        field: "simulate".into(),
        reason: e.to_string(),
    })?;
    let provenance = Provenance::from_env(config_json, Some(resolved.sim.seed));
    write_flight(&resolved.sim, &flight_path, &[], provenance, false)?;

    let flight = Flight::open(&flight_path)?;
    let mut config = resolved.reconstruct.clone();
    if resolved.calibrate {
        config = calibrate_boxes(&flight, &config, resolved.gyro_box, resolved.camera)?.config;
    }
    let mut options =
        ReconstructOptions::new(config, None, resolved.gyro_box, resolved.camera, false)?;
    options.progress = false;
    let summary = write_reconstruction(&flight, &options, &recon_path, Instant::now())?;
    drop(flight);

    let e = &resolved.evaluate;
    let request = EvaluateRequest {
        recon: recon_path.clone(),
        truth: Some(flight_path.clone()),
        flight: None,
        throw_s: e.throw_s,
        throw_tolerance_s: e.throw_tolerance_s,
        warm_up_s: e.warm_up_s,
        bin_width_s: e.bin_width_s,
        min_per_bin: e.min_per_bin,
        hits_per_pixel: e.hits_per_pixel,
        consecutive_hits: e.consecutive_hits,
        gyro_box: match resolved.gyro_box {
            GyroChoice::One(b) => b,
            GyroChoice::Both => GyroBoxId::A,
        },
    };
    let outcome = evaluate_logs(&request)?;
    let report = serde_json::to_value(&outcome.report).map_err(|e| Error::Config {
        field: "evaluate".into(),
        reason: e.to_string(),
    })?;
    let report_text = serde_json::to_string_pretty(&report).unwrap_or_default() + "\n";
    write_file(&dir.join("report.json"), report_text.as_bytes(), &[])?;

    let figures = FIGURES
        .iter()
        .map(|&(name, pointer)| {
            (
                name.to_string(),
                report.pointer(pointer).and_then(Value::as_f64),
            )
        })
        .collect();
    let counts = [
        ("throws", outcome.report.throws.n_selected as u64),
        ("solutions", summary.solutions as u64),
        ("solutions_used", summary.solutions_used as u64),
        ("solutions_rejected", summary.rejected as u64),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    // The evaluation's reasons, without the shard's own directory (so the result does
    // not depend on where it ran).
    let prefix = format!("{}/", dir.display());
    let unavailable = outcome
        .report
        .inputs
        .unavailable
        .iter()
        .map(|s| s.replace(&prefix, ""))
        .collect();
    let result = ShardResult {
        campaign: campaign.file.name.clone(),
        campaign_sha256: campaign.sha256.clone(),
        gyrostar_version: env!("CARGO_PKG_VERSION").to_string(),
        shard: spec.shard,
        point: spec.point,
        seed: spec.seed,
        parameters: parameter_map(&spec.parameters),
        figures,
        counts,
        unavailable,
    };
    let text = serde_json::to_string_pretty(&result).map_err(|e| Error::Config {
        field: "result".into(),
        reason: e.to_string(),
    })? + "\n";
    write_file(&result_path_in(dir), text.as_bytes(), &[])?;
    Ok(result)
}

fn result_path_in(dir: &Path) -> PathBuf {
    dir.join("result.json")
}

/// What `run --all` did.
#[derive(Clone, Debug, Serialize)]
pub struct AllSummary {
    pub runs: usize,
    /// Shards run now.
    pub ran: Vec<usize>,
    /// Shards that had a result already (not run again without `force`).
    pub kept: Vec<usize>,
    /// Shards that failed, with the error.
    pub failed: Vec<(usize, String)>,
    pub elapsed_s: f64,
}

/// Runs every shard on the current rayon pool (shards in parallel), skipping those with
/// a result unless `force`; a failed shard does not stop the others.
pub fn run_all(campaign: &Campaign, out: &Path, force: bool, progress: bool) -> Result<AllSummary> {
    let started = Instant::now();
    let mut todo = Vec::new();
    let mut kept = Vec::new();
    for run in &campaign.runs {
        if !force && read_result(campaign, out, run.shard)?.is_some() {
            kept.push(run.shard);
        } else {
            todo.push(run.shard);
        }
    }
    let bar = Mutex::new(Progress::counting("campaign", "runs", progress));
    let done = Mutex::new(0u64);
    let total = todo.len() as u64;
    let outcomes: Vec<(usize, Result<ShardResult>)> = todo
        .par_iter()
        .map(|&shard| {
            let outcome = run_shard(campaign, out, shard);
            let mut n = done.lock().unwrap_or_else(|e| e.into_inner());
            *n += 1;
            bar.lock()
                .unwrap_or_else(|e| e.into_inner())
                .update(*n, total);
            (shard, outcome)
        })
        .collect();
    bar.lock().unwrap_or_else(|e| e.into_inner()).finish();
    let mut summary = AllSummary {
        runs: campaign.runs.len(),
        ran: Vec::new(),
        kept,
        failed: Vec::new(),
        elapsed_s: 0.0,
    };
    for (shard, outcome) in outcomes {
        match outcome {
            Ok(_) => summary.ran.push(shard),
            Err(e) => summary.failed.push((shard, e.to_string())),
        }
    }
    summary.elapsed_s = started.elapsed().as_secs_f64();
    Ok(summary)
}
