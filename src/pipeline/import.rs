//! `import`: a team's own recording (CSV, GetData dirfile, ROS 2 MCAP bag) written as a
//! gyrostar flight log that `info`, `reconstruct`, `evaluate` and `allan` take.
//!
//! The spec ([`crate::import::spec`]) is read and checked first, then every stream it
//! names is read from the source ([`crate::import::build`]), and only then is the log
//! written: whole, or not at all. A recording without fixes still makes a log (a
//! gyro-only recording, for `allan`); `info` says what `reconstruct` would need.

use std::path::PathBuf;

use serde::Serialize;

use crate::error::{Error, Result};
use crate::import::build::{Imported, build};
use crate::import::csv::CsvSource;
use crate::import::spec::ImportSpec;
use crate::import::table::Source;
use crate::io::config_file::ConfigText;
use crate::io::messages::{
    AttitudeMsg, FrameTransformMsg, GpsPositionMsg, GyroRatesMsg, LocationFixMsg,
    StarCameraSolutionMsg,
};
use crate::io::metadata::{self, Record, format_f64};
use crate::io::{LogWriter, Provenance, topics};
use crate::model::time::Timestamp;

/// The recording's format.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ImportFormat {
    /// Delimited text.
    Csv,
    /// A GetData dirfile (cargo feature `dirfile`).
    Dirfile,
    /// A ROS 2 bag in MCAP storage, CDR messages.
    Ros2,
}

impl ImportFormat {
    /// The format's name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            ImportFormat::Csv => "csv",
            ImportFormat::Dirfile => "dirfile",
            ImportFormat::Ros2 => "ros2",
        }
    }
}

impl std::str::FromStr for ImportFormat {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "csv" => Ok(ImportFormat::Csv),
            "dirfile" => Ok(ImportFormat::Dirfile),
            "ros2" => Ok(ImportFormat::Ros2),
            other => Err(format!(
                "unknown format `{other}`: expected csv, dirfile or ros2"
            )),
        }
    }
}

/// What to import.
#[derive(Clone, Debug)]
pub struct ImportOptions {
    /// The recording's format.
    pub format: ImportFormat,
    /// The recording: a CSV file, a dirfile directory, a ROS 2 bag (`.mcap`, or the
    /// bag's directory holding one).
    pub source: PathBuf,
    /// The spec (JSON).
    pub spec: PathBuf,
    /// The flight log to write.
    pub output: PathBuf,
}

/// What an import wrote.
#[derive(Clone, Debug, Serialize)]
pub struct ImportSummary {
    pub output: String,
    pub format: ImportFormat,
    pub gyro_topic: String,
    pub gyro_samples: usize,
    /// The median sample interval's rate.
    pub gyro_rate_hz: f64,
    pub start: String,
    pub end: String,
    pub span_s: f64,
    /// Steps longer than 1.5 median intervals (the filter's gaps are its own choice).
    pub gyro_gaps: usize,
    pub largest_step_s: f64,
    pub fixes: usize,
    pub fixes_per_camera: Vec<(u32, usize)>,
    pub gps: usize,
    pub truth: usize,
    /// What was repaired or left out.
    pub notes: Vec<String>,
    /// What `reconstruct` would still need (empty: nothing).
    pub reconstruct_needs: Vec<String>,
}

/// Reads the spec, then the source, then writes the log.
pub fn import(options: &ImportOptions) -> Result<ImportSummary> {
    let spec_text = ConfigText::read(&options.spec)?;
    let spec: ImportSpec = spec_text.decode()?;
    let mut source = open_source(options, &spec)?;
    let imported = build(&spec, source.as_mut())?;
    write_log(options, &spec_text.text, source.describe(), &imported)?;
    let summary = summarize(options, &imported);
    Ok(summary)
}

/// The source of `options.format`.
pub fn open_source(options: &ImportOptions, spec: &ImportSpec) -> Result<Box<dyn Source>> {
    if !options.source.exists() {
        return Err(Error::Import {
            origin: options.source.display().to_string(),
            reason: "no such file or directory".into(),
        });
    }
    match options.format {
        ImportFormat::Csv => Ok(Box::new(CsvSource::new(&options.source, &spec.csv)?)),
        ImportFormat::Dirfile => crate::import::open_dirfile(&options.source),
        ImportFormat::Ros2 => Ok(Box::new(crate::import::ros2::Ros2Source::open(
            &options.source,
        )?)),
    }
}

/// The `import` record: where the log came from and what was done to it.
fn import_record(options: &ImportOptions, described: &str, imported: &Imported) -> Record {
    let mut record = Record::new();
    record.insert("format".into(), options.format.name().into());
    record.insert("source".into(), described.to_string());
    record.insert(
        "spec".into(),
        options
            .spec
            .file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into()),
    );
    record.insert(
        "notes".into(),
        serde_json::to_string(&imported.notes).unwrap_or_else(|_| "[]".into()),
    );
    record
}

/// Writes every stream, interleaved by log time, and the records.
fn write_log(
    options: &ImportOptions,
    spec_json: &str,
    described: String,
    imported: &Imported,
) -> Result<()> {
    let config = serde_json::json!({
        "format": options.format.name(),
        "spec": serde_json::from_str::<serde_json::Value>(spec_json).unwrap_or_default(),
    })
    .to_string();
    let inputs = [options.source.as_path(), options.spec.as_path()];
    let mut log = LogWriter::create(&options.output, &inputs, Provenance::from_env(config, None))?;
    let mut gyro = log.channel::<GyroRatesMsg>(topics::gyro(imported.gyro_box))?;
    let mut cameras: Vec<u32> = imported.solutions.iter().map(|s| s.2.camera).collect();
    cameras.sort_unstable();
    cameras.dedup();
    let mut solution_channels = Vec::new();
    for camera in &cameras {
        solution_channels
            .push(log.channel::<StarCameraSolutionMsg>(&topics::star_camera_solution(*camera))?);
    }
    let mut gps = (!imported.gps.is_empty())
        .then(|| -> Result<_> {
            Ok((
                log.channel::<GpsPositionMsg>(topics::GPS)?,
                log.channel::<LocationFixMsg>(topics::GPS_FIX)?,
            ))
        })
        .transpose()?;
    let mut truth = (!imported.truth.is_empty())
        .then(|| -> Result<_> {
            Ok((
                log.channel::<AttitudeMsg>(topics::TRUTH_ATTITUDE)?,
                log.channel::<FrameTransformMsg>(topics::TF)?,
            ))
        })
        .transpose()?;

    // Merge the streams by time, so a streaming reader sees them in order.
    let (mut s, mut g, mut t) = (0, 0, 0);
    let mut last_tf: Option<Timestamp> = None;
    for (k, (time, rate)) in imported.gyro.iter().enumerate() {
        let until = imported.gyro.get(k + 1).map(|n| n.0);
        while t < imported.truth.len() && until.is_none_or(|u| imported.truth[t].0 < u) {
            if let Some((attitude, tf)) = truth.as_mut() {
                let (at, a) = &imported.truth[t];
                log.write(
                    attitude,
                    *at,
                    *at,
                    &AttitudeMsg {
                        ra_rad: a.ra_rad,
                        dec_rad: a.dec_rad,
                        roll_rad: a.roll_rad,
                    },
                )?;
                // /tf for Foxglove's 3D panel, at 10 Hz.
                if last_tf.is_none_or(|l| at.seconds_since(l) >= 0.1) {
                    log.write(
                        tf,
                        *at,
                        *at,
                        &FrameTransformMsg::equatorial(*at, "truth", a),
                    )?;
                    last_tf = Some(*at);
                }
            }
            t += 1;
        }
        log.write(&mut gyro, *time, *time, &GyroRatesMsg { rate_rad_s: *rate })?;
        while s < imported.solutions.len() && until.is_none_or(|u| imported.solutions[s].0 < u) {
            let (at, published, msg) = &imported.solutions[s];
            let index = cameras.iter().position(|c| *c == msg.camera).unwrap_or(0);
            log.write(&mut solution_channels[index], *at, *published, msg)?;
            s += 1;
        }
        while g < imported.gps.len() && until.is_none_or(|u| imported.gps[g].0 < u) {
            if let Some((position, fix)) = gps.as_mut() {
                let (at, lat, lon, alt) = imported.gps[g];
                log.write(
                    position,
                    at,
                    at,
                    &GpsPositionMsg {
                        lat_deg: lat,
                        lon_deg: lon,
                        alt_m: alt,
                    },
                )?;
                log.write(fix, at, at, &LocationFixMsg::gondola(at, lat, lon, alt))?;
            }
            g += 1;
        }
    }
    log.metadata(metadata::INSTRUMENT, &imported.instrument)?;
    log.metadata("import", &import_record(options, &described, imported))?;
    log.finish()
}

/// The summary of what was written.
fn summarize(options: &ImportOptions, imported: &Imported) -> ImportSummary {
    let gyro = &imported.gyro;
    let mut steps_ns: Vec<u64> = gyro
        .windows(2)
        .map(|w| w[1].0.as_nanos() - w[0].0.as_nanos())
        .collect();
    let largest_ns = steps_ns.iter().copied().max().unwrap_or(0);
    steps_ns.sort_unstable();
    let median_ns = steps_ns.get(steps_ns.len() / 2).copied().unwrap_or(0);
    let gyro_gaps = steps_ns.iter().filter(|s| **s * 2 > median_ns * 3).count();
    let (first, last) = (gyro[0].0, gyro[gyro.len() - 1].0);
    let mut per_camera: Vec<(u32, usize)> = Vec::new();
    for (_, _, msg) in &imported.solutions {
        match per_camera.iter_mut().find(|(c, _)| *c == msg.camera) {
            Some((_, n)) => *n += 1,
            None => per_camera.push((msg.camera, 1)),
        }
    }
    ImportSummary {
        output: options.output.display().to_string(),
        format: options.format,
        gyro_topic: topics::gyro(imported.gyro_box).to_string(),
        gyro_samples: gyro.len(),
        gyro_rate_hz: if median_ns > 0 {
            1e9 / median_ns as f64
        } else {
            0.0
        },
        start: first.to_string(),
        end: last.to_string(),
        span_s: last.seconds_since(first),
        gyro_gaps,
        largest_step_s: largest_ns as f64 * 1e-9,
        fixes: imported.solutions.len(),
        fixes_per_camera: per_camera,
        gps: imported.gps.len(),
        truth: imported.truth.len(),
        notes: imported.notes.clone(),
        reconstruct_needs: reconstruct_needs(imported),
    }
}

/// What `reconstruct` would need that the import did not give.
fn reconstruct_needs(imported: &Imported) -> Vec<String> {
    let mut needs = Vec::new();
    if imported.solutions.is_empty() {
        needs.push(
            "absolute attitude fixes (star-camera solutions): the spec's `fixes` gave none"
                .to_string(),
        );
    }
    let gyro_box = imported.gyro_box.letter();
    for key in crate::io::inspect::missing_instrument_keys(Some(&imported.instrument), gyro_box) {
        needs.push(format!("instrument `{key}`"));
    }
    needs
}

/// Formats `value` for the summary.
pub fn rate_text(rate_hz: f64) -> String {
    format_f64((rate_hz * 1000.0).round() / 1000.0)
}
