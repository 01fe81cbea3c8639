//! `gyrostar pointing`: every detector of a focal plane at its own sample times, from a
//! reconstruction, as a Parquet table for the map-maker ([`crate::pointing`]).
//!
//! Streamed: the detector times are read a block at a time, the reconstruction's
//! attitude for each block's span is read through the chunk indexes, and each block is
//! one row group. Memory does not grow with the flight. Rows are time-major (at each
//! time, the detectors in the focal plane's order); times outside the attitude's span
//! or in a gap of it (two samples further apart than the gap limit) are left out and
//! counted.

use std::path::{Path, PathBuf};

use nalgebra::UnitQuaternion;
use serde::Serialize;

use crate::error::{Error, Result};
use crate::io::WireMessage;
use crate::io::columns_parquet::{ColumnData, ColumnKind, ColumnsParquet};
use crate::io::convert;
use crate::io::detector_times::{TimeReader, TimeSpec};
use crate::io::messages::{AttitudeEstimateMsg, AttitudeMsg};
use crate::io::reader::{LogFile, ReadPolicy};
use crate::io::topics;
use crate::model::interpolate::Interpolation;
use crate::model::time::Timestamp;
use crate::pipeline::progress::Progress;
use crate::pointing::focal_plane::FocalPlane;
use crate::pointing::series::AttitudeSeries;
use crate::pointing::{
    ClockModel, DetectorColumns, QuaternionColumns, compute_block, compute_quaternions,
};

/// The rows of one block (one row group).
pub const BLOCK_ROWS: usize = 1 << 20;

/// What `pointing` is asked.
#[derive(Clone, Debug)]
pub struct PointingOptions {
    /// The log with the attitude (a reconstruction, or a simulated flight's truth).
    pub log: PathBuf,
    /// The attitude's topic: `/reconstruction/attitude` (with σ's) or a
    /// `gyrostar.Attitude` channel such as `/truth/attitude` (σ's 0).
    pub topic: String,
    pub times: TimeSpec,
    pub focal_plane: PathBuf,
    pub output: PathBuf,
    pub interpolation: Interpolation,
    /// The boresight's TOAST quaternion per time instead of the detectors' angles.
    pub quaternions: bool,
    /// Overrides of the focal plane file's clock fields.
    pub clock_offset_s: Option<f64>,
    pub clock_rate: Option<f64>,
    pub clock_reference_ns: Option<i64>,
    /// Two attitude samples further apart than this hold a gap (s); by default 2.5 of
    /// the log's median step (one lost sample is bridged, two are not).
    pub max_gap_s: Option<f64>,
    /// zstd level of the pages (0: uncompressed).
    pub zstd_level: i32,
    pub policy: ReadPolicy,
    pub progress: bool,
}

impl PointingOptions {
    /// The defaults for these inputs and output.
    pub fn new(log: PathBuf, times: TimeSpec, focal_plane: PathBuf, output: PathBuf) -> Self {
        PointingOptions {
            log,
            topic: topics::RECONSTRUCTION_ATTITUDE.to_string(),
            times,
            focal_plane,
            output,
            interpolation: Interpolation::Cubic,
            quaternions: false,
            clock_offset_s: None,
            clock_rate: None,
            clock_reference_ns: None,
            max_gap_s: None,
            zstd_level: 1,
            policy: ReadPolicy::Strict,
            progress: false,
        }
    }
}

/// One computed block, on its way to the writer.
enum Computed {
    Detectors(Vec<DetectorColumns>),
    Quaternions(QuaternionColumns),
}

impl Computed {
    fn write(&self, table: &mut ColumnsParquet) -> Result<()> {
        match self {
            Computed::Detectors(parts) => {
                let doubles = |f: fn(&DetectorColumns) -> &Vec<f64>| {
                    ColumnData::Double(parts.iter().map(|c| f(c).as_slice()).collect())
                };
                table.write_group(&[
                    ColumnData::Int64(parts.iter().map(|c| c.t_ns.as_slice()).collect()),
                    ColumnData::Label(parts.iter().map(|c| c.detector.as_slice()).collect()),
                    doubles(|c| &c.ra_rad),
                    doubles(|c| &c.dec_rad),
                    doubles(|c| &c.psi_rad),
                    doubles(|c| &c.sigma_ra_rad),
                    doubles(|c| &c.sigma_dec_rad),
                    doubles(|c| &c.sigma_psi_rad),
                ])
            }
            Computed::Quaternions(c) => table.write_group(&[
                ColumnData::Int64(vec![&c.t_ns]),
                ColumnData::Double(vec![&c.q[0]]),
                ColumnData::Double(vec![&c.q[1]]),
                ColumnData::Double(vec![&c.q[2]]),
                ColumnData::Double(vec![&c.q[3]]),
                ColumnData::Double(vec![&c.sigma_ra_rad]),
                ColumnData::Double(vec![&c.sigma_dec_rad]),
                ColumnData::Double(vec![&c.sigma_roll_rad]),
            ]),
        }
    }
}

/// What `pointing` did.
#[derive(Clone, Debug, Serialize)]
pub struct PointingSummary {
    pub output: String,
    pub topic: String,
    pub interpolation: &'static str,
    pub quaternions: bool,
    pub detectors: usize,
    /// Detector times read.
    pub times: u64,
    /// Times written (each with a row per detector, or one quaternion row).
    pub times_written: u64,
    pub rows: u64,
    /// Times before the attitude's first sample or after its last.
    pub left_out_outside: u64,
    /// Times in a gap of the attitude.
    pub left_out_in_gaps: u64,
    /// The first time left out (detector clock, RFC 3339), if any.
    pub first_left_out: Option<String>,
    /// The attitude's median sample step and the gap limit, s.
    pub attitude_step_s: f64,
    pub max_gap_s: f64,
    pub clock_offset_s: f64,
    pub clock_rate: f64,
    pub clock_reference_ns: Option<i64>,
    pub seconds: f64,
    /// Rows per second of wall time, the whole command.
    pub rows_per_s: f64,
}

/// The attitude of `topic` in `[start, end]` as a series; values checked, duplicates
/// (the same sample twice) dropped, two different samples at one time refused.
fn read_series(
    log: &LogFile,
    topic: &str,
    range: (Timestamp, Timestamp),
    gap_ns: i64,
) -> Result<AttitudeSeries> {
    let path = log.path();
    // A `gyrostar.Attitude` channel (a simulation's truth) has no σ's; anything else is
    // read as the reconstruction's `gyrostar.AttitudeEstimate`.
    let with_sigma = log.summary().is_none_or(|summary| {
        !summary.channels.values().any(|c| {
            c.topic == topic
                && c.schema
                    .as_ref()
                    .is_some_and(|s| s.name == AttitudeMsg::SCHEMA_NAME)
        })
    });
    let samples: Vec<(Timestamp, [f64; 6])> = if with_sigma {
        log.read_topic::<AttitudeEstimateMsg>(topic, Some(range))?
            .into_iter()
            .map(|m| {
                let a = m.message;
                let v = [
                    a.ra_rad,
                    a.dec_rad,
                    a.roll_rad,
                    a.sigma_ra_rad,
                    a.sigma_dec_rad,
                    a.sigma_roll_rad,
                ];
                (m.log_time, v)
            })
            .collect()
    } else {
        log.read_topic::<AttitudeMsg>(topic, Some(range))?
            .into_iter()
            .map(|m| {
                let a = m.message;
                (m.log_time, [a.ra_rad, a.dec_rad, a.roll_rad, 0.0, 0.0, 0.0])
            })
            .collect()
    };
    let mut series = AttitudeSeries {
        gap_ns,
        ..AttitudeSeries::default()
    };
    let mut last: Option<(Timestamp, [f64; 6])> = None;
    for (t, v) in samples {
        if let Some((lt, lv)) = last
            && lt == t
        {
            if lv == v {
                continue;
            }
            return Err(Error::Time {
                path: path.to_path_buf(),
                topic: topic.to_string(),
                log_time: t,
                reason: "two different attitudes at the same log time".into(),
            });
        }
        let attitude = convert::attitude(
            path,
            topic,
            t,
            &AttitudeMsg {
                ra_rad: v[0],
                dec_rad: v[1],
                roll_rad: v[2],
            },
        )?;
        for (field, s) in [
            ("sigma_ra_rad", v[3]),
            ("sigma_dec_rad", v[4]),
            ("sigma_roll_rad", v[5]),
        ] {
            if !(s.is_finite() && s >= 0.0) {
                return Err(Error::InvalidValue {
                    path: path.to_path_buf(),
                    topic: topic.to_string(),
                    log_time: t,
                    field: field.into(),
                    reason: format!("σ {s} must be finite and ≥ 0"),
                });
            }
        }
        let t_ns = i64::try_from(t.as_nanos()).map_err(|_| Error::Time {
            path: path.to_path_buf(),
            topic: topic.to_string(),
            log_time: t,
            reason: "beyond int64 ns".into(),
        })?;
        let mut q = attitude.to_quaternion();
        // One sign along the series, so that neighbours are near each other.
        if let Some(prev) = series.q.last()
            && prev.coords.dot(&q.coords) < 0.0
        {
            q = UnitQuaternion::new_unchecked(-q.into_inner());
        }
        series.t_ns.push(t_ns);
        series.q.push(q);
        series.sigma.push([v[3], v[4], v[5]]);
        last = Some((t, v));
    }
    Ok(series)
}

/// The median step of the first samples of `topic` (ns), and the times of its first and
/// last samples (the chunk bounds `first` and `last` may be a little wider).
fn median_step_ns(
    log: &LogFile,
    topic: &str,
    first: Timestamp,
    last: Timestamp,
) -> Result<(i64, (i64, i64))> {
    let until = Timestamp::from_nanos(first.as_nanos().saturating_add(20_000_000_000));
    let head = read_series(log, topic, (first, until), i64::MAX)?;
    let from = Timestamp::from_nanos(last.as_nanos().saturating_sub(20_000_000_000));
    let tail = read_series(log, topic, (from, last), i64::MAX)?;
    let mut steps: Vec<i64> = head.t_ns.windows(2).map(|w| w[1] - w[0]).collect();
    if steps.is_empty() {
        return Err(Error::NoMessages {
            path: log.path().to_path_buf(),
            topic: topic.to_string(),
            need: "at least two attitude samples in its first 20 s, to interpolate between".into(),
        });
    }
    steps.sort_unstable();
    let bounds = (
        head.t_ns[0],
        tail.t_ns
            .last()
            .copied()
            .unwrap_or(head.t_ns[head.t_ns.len() - 1]),
    );
    Ok((steps[steps.len() / 2], bounds))
}

fn ns_time(ns: i64) -> String {
    u64::try_from(ns).map_or_else(
        |_| format!("{ns} ns"),
        |n| Timestamp::from_nanos(n).to_string(),
    )
}

/// Runs `pointing`.
pub fn pointing(options: &PointingOptions) -> Result<PointingSummary> {
    let started = std::time::Instant::now();
    let plane = FocalPlane::read(&options.focal_plane)?;
    let clock = ClockModel {
        offset_s: options
            .clock_offset_s
            .or(plane.spec.clock_offset_s)
            .unwrap_or(0.0),
        rate: options.clock_rate.or(plane.spec.clock_rate).unwrap_or(1.0),
        reference_ns: options.clock_reference_ns.or(plane.spec.clock_reference_ns),
    };
    if !(clock.offset_s.is_finite()
        && clock.rate.is_finite()
        && clock.rate > 0.5
        && clock.rate < 2.0)
    {
        return Err(Error::Config {
            field: "--clock-offset-s / --clock-rate".into(),
            reason: format!(
                "offset {} s and rate {} must be finite, the rate near 1",
                clock.offset_s, clock.rate
            ),
        });
    }
    let log = LogFile::open_with(&options.log, options.policy)?;
    let topic = options.topic.as_str();
    if !log.topics()?.contains(topic) {
        return Err(Error::MissingTopic {
            path: options.log.clone(),
            topic: topic.to_string(),
            hint:
                "the attitude to point with: `gyrostar reconstruct` writes /reconstruction/attitude"
                    .into(),
        });
    }
    let Some((first, last)) = log.topic_time_bounds(topic) else {
        return Err(Error::NoMessages {
            path: options.log.clone(),
            topic: topic.to_string(),
            need: "an indexed log (the summary's chunk indexes), as gyrostar writes".into(),
        });
    };
    let (step_ns, bounds) = median_step_ns(&log, topic, first, last)?;
    let gap_ns = match options.max_gap_s {
        Some(s) if s.is_finite() && s > 0.0 => (s * 1e9).round() as i64,
        Some(s) => {
            return Err(Error::Config {
                field: "--max-gap-s".into(),
                reason: format!("{s} must be a positive time"),
            });
        }
        None => step_ns * 5 / 2,
    };

    let mut reader = TimeReader::open(&options.times)?;
    let total = reader.total();
    let names: Vec<String> = plane.detectors.iter().map(|d| d.name.clone()).collect();
    let focal_json = serde_json::json!({
        "convention": "rows time-major: at each t_ns the detectors in this order; ra/dec J2000 (ICRS) of the line of sight, psi the polarisation angle from north through east (IAU); sigmas from the attitude's own, as if its angles were independent",
        "toast_quaternions": "boresight quaternion [x, y, z, w] (scalar last, as TOAST): the rotation from the boresight frame (z the line of sight, x image-up) to equatorial; a detector's [x, y, z, w] rotates the boresight frame to the detector's (z its line of sight, x its polarisation direction)",
        "detectors": plane.detectors.iter().map(|d| serde_json::json!({
            "name": d.name,
            "toast_quaternion_xyzw": d.toast_quaternion_xyzw,
        })).collect::<Vec<_>>(),
        "telescope_from_camera_rad": plane.spec.telescope_from_camera_rad,
    });
    let metadata = vec![
        (
            "gyrostar.version".to_string(),
            env!("CARGO_PKG_VERSION").to_string(),
        ),
        (
            "gyrostar.command_line".to_string(),
            std::env::args().collect::<Vec<_>>().join(" "),
        ),
        (
            "gyrostar.attitude".to_string(),
            format!("{} {topic}", options.log.display()),
        ),
        (
            "gyrostar.interpolation".to_string(),
            options.interpolation.name().to_string(),
        ),
        ("gyrostar.focal_plane".to_string(), focal_json.to_string()),
    ];
    let inputs: Vec<&Path> = match &options.times {
        TimeSpec::File { path, .. } => vec![&options.log, &options.focal_plane, path],
        TimeSpec::Rate { .. } => vec![&options.log, &options.focal_plane],
    };
    let columns: Vec<(&str, ColumnKind)> = if options.quaternions {
        vec![
            ("t_ns", ColumnKind::Int64),
            ("q_x", ColumnKind::Double),
            ("q_y", ColumnKind::Double),
            ("q_z", ColumnKind::Double),
            ("q_w", ColumnKind::Double),
            ("sigma_ra_rad", ColumnKind::Double),
            ("sigma_dec_rad", ColumnKind::Double),
            ("sigma_roll_rad", ColumnKind::Double),
        ]
    } else {
        vec![
            ("t_ns", ColumnKind::Int64),
            ("detector", ColumnKind::Label),
            ("ra_rad", ColumnKind::Double),
            ("dec_rad", ColumnKind::Double),
            ("psi_rad", ColumnKind::Double),
            ("sigma_ra_rad", ColumnKind::Double),
            ("sigma_dec_rad", ColumnKind::Double),
            ("sigma_psi_rad", ColumnKind::Double),
        ]
    };
    let mut table = ColumnsParquet::create(
        &options.output,
        &inputs,
        "pointing",
        &columns,
        &names,
        metadata,
        options.zstd_level,
    )?;
    let times_per_block = if options.quaternions {
        BLOCK_ROWS
    } else {
        (BLOCK_ROWS / plane.detectors.len()).max(1)
    };
    let mut progress = Progress::counting("pointing", "times", options.progress);
    let mut summary = PointingSummary {
        output: options.output.display().to_string(),
        topic: topic.to_string(),
        interpolation: options.interpolation.name(),
        quaternions: options.quaternions,
        detectors: plane.detectors.len(),
        times: 0,
        times_written: 0,
        rows: 0,
        left_out_outside: 0,
        left_out_in_gaps: 0,
        first_left_out: None,
        attitude_step_s: step_ns as f64 * 1e-9,
        max_gap_s: gap_ns as f64 * 1e-9,
        clock_offset_s: clock.offset_s,
        clock_rate: clock.rate,
        clock_reference_ns: clock.reference_ns,
        seconds: 0.0,
        rows_per_s: 0.0,
    };
    let mut reference = clock.reference_ns;
    let margin = 4 * gap_ns;
    // The blocks are computed here and written by a thread of their own, so that the
    // next block's reading and computing overlap the last one's encoding.
    let (sender, receiver) = std::sync::mpsc::sync_channel::<Computed>(1);
    let writer = std::thread::scope(|scope| -> Result<()> {
        let table = &mut table;
        let handle = std::thread::Builder::new()
            .name("parquet-writer".into())
            .spawn_scoped(scope, move || -> Result<()> {
                for computed in receiver {
                    computed.write(table)?;
                }
                Ok(())
            })
            .map_err(|e| Error::io(&options.output, e))?;
        let computing = (|| -> Result<()> {
            loop {
                let times = reader.next_block(times_per_block)?;
                if times.is_empty() {
                    return Ok(());
                }
                let reference = *reference.get_or_insert(times[0]);
                let gyro_times: Vec<i64> = times
                    .iter()
                    .map(|&t| clock.gyro_time(t, reference))
                    .collect();
                let lo = gyro_times[0] - margin;
                let hi = gyro_times[gyro_times.len() - 1] + margin;
                let range = (
                    Timestamp::from_nanos(lo.max(0) as u64),
                    Timestamp::from_nanos(hi.max(0) as u64),
                );
                let series = read_series(&log, topic, range, gap_ns)?;
                let method = options.interpolation;
                let (computed, written, outside, in_gap, first_left) = if options.quaternions {
                    let b =
                        compute_quaternions(&series, &plane, &times, &gyro_times, method, bounds);
                    let written = b.columns.t_ns.len() as u64;
                    (
                        Computed::Quaternions(b.columns),
                        written,
                        b.outside,
                        b.in_gap,
                        b.first_left_out,
                    )
                } else {
                    let b = compute_block(&series, &plane, &times, &gyro_times, method, bounds);
                    let rows: usize = b.columns.iter().map(|c| c.t_ns.len()).sum();
                    let written = (rows / plane.detectors.len()) as u64;
                    (
                        Computed::Detectors(b.columns),
                        written,
                        b.outside,
                        b.in_gap,
                        b.first_left_out,
                    )
                };
                summary.times += times.len() as u64;
                summary.times_written += written;
                summary.left_out_outside += outside;
                summary.left_out_in_gaps += in_gap;
                if summary.first_left_out.is_none() {
                    summary.first_left_out = first_left.map(ns_time);
                }
                if sender.send(computed).is_err() {
                    // The writer stopped on an error, which its join returns.
                    return Ok(());
                }
                progress.update(
                    summary.times,
                    total.unwrap_or(summary.times).max(summary.times),
                );
            }
        })();
        drop(sender);
        let written = handle.join().unwrap_or_else(|_| {
            Err(Error::Config {
                field: "--output".into(),
                reason: "the Parquet writer thread panicked".into(),
            })
        });
        computing.and(written)
    });
    writer?;
    progress.finish();
    if summary.times_written == 0 {
        return Err(Error::Import {
            origin: reader.origin().to_string(),
            reason: format!(
                "none of its {} times falls within {topic} of {} ({} to {}, gyro clock): is the clock model right?",
                summary.times,
                options.log.display(),
                first,
                last
            ),
        });
    }
    summary.rows = table.rows();
    summary.clock_reference_ns = reference;
    table.finish()?;
    summary.seconds = started.elapsed().as_secs_f64();
    summary.rows_per_s = summary.rows as f64 / summary.seconds.max(1e-9);
    Ok(summary)
}
