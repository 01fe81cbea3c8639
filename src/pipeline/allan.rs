//! `allan`: the Allan deviation of gyro channels (paper §4, fig. 3), with the
//! white-noise level and the bias-instability minimum read off.
//!
//! ```text
//! gyrostar allan LOG.mcap [--topic /gyro/A]... [--raw] [--json F.json] [--plot F.svg]
//! ```
//!
//! The deviation is meaningful on the gyro noise: on a still instrument (the `ground`
//! preset), or with the motion removed. When the log is a simulation (`/truth/attitude`
//! and the `truth` record's geometry, gains and lag) the motion is removed by default —
//! the readings minus what the truth's own rates would read, `k∘(M·Rᵀ·ω)` at the readout's
//! lag; `--raw` takes the readings as they are. The report says which was used.

use std::path::{Path, PathBuf};

use nalgebra::Vector3;
use serde::Serialize;

use crate::error::{Error, Result};
use crate::eval::allan::{
    AllanPoint, MIN_INDEPENDENT_PAIRS, minimum, overlapping_adev, regularise, white_level,
};
use crate::eval::plots;
use crate::io::convert;
use crate::io::instrument::Instrument;
use crate::io::messages::{AttitudeMsg, GyroRatesMsg};
use crate::io::metadata;
use crate::io::topics::{self, GyroBoxId};
use crate::io::writer::write_file;
use crate::io::{LogFile, Stamped};
use crate::model::attitude::Attitude;
use crate::model::gyro::{GyroBox, GyroGeometry, MisalignmentAngles, RotationAngles};
use crate::model::kinematics::body_rate_between;
use crate::model::time::Timestamp;
use crate::model::units::rad_to_arcsec;

/// The gyro specification's white noise per sample at the paper's 100.16 Hz (fig. 3), ″/s.
pub const SPEC_WHITE_NOISE_ARCSEC_S: f64 = 40.0;

/// The same as a density, ″/√s (= ″/s/√Hz, the angle random walk): 40/√100.16 ≈ 3.997.
pub fn spec_white_density_arcsec_per_sqrt_s() -> f64 {
    SPEC_WHITE_NOISE_ARCSEC_S / crate::io::instrument::PER_SAMPLE_KEY_RATE_HZ.sqrt()
}

/// What to compute, checked by [`allan_report`].
#[derive(Clone, Debug)]
pub struct AllanOptions {
    /// The log with the gyro channels.
    pub log: PathBuf,
    /// The gyro channels.
    pub topics: Vec<String>,
    /// Take the readings as they are, even when the log could remove the motion.
    pub raw: bool,
    /// The τ range the white level is read on, s.
    pub white_from_s: f64,
    /// Its upper end, s (the bias-instability minimum is searched beyond it).
    pub white_to_s: f64,
    /// τ values per decade.
    pub points_per_decade: usize,
}

/// One curve point, for people.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PointReport {
    pub tau_s: f64,
    pub adev_arcsec_s: f64,
    pub n_pairs: usize,
}

/// One gyro of a channel.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GyroReport {
    /// 1, 2 or 3.
    pub gyro: usize,
    /// The white level read at τ = one sample (τ0, the log's median interval) off the
    /// −1/2 slope, ″/s per sample at the log's rate.
    pub white_level_arcsec_s: Option<f64>,
    /// The same as a density d = level·√τ0, ″/√s (= ″/s/√Hz): the deviation the −1/2
    /// slope gives at τ = 1 s, the angle random walk; the instrument key
    /// `gyro_box.X.white_noise_rad_s_per_sqrt_hz` in arcseconds.
    pub white_density_arcsec_per_sqrt_s: Option<f64>,
    /// The log-log slope over the range read (−0.5 for white noise).
    pub white_slope: Option<f64>,
    pub white_tau_range_s: [f64; 2],
    /// The lowest point beyond the white range: the bias instability.
    pub minimum_tau_s: Option<f64>,
    pub minimum_arcsec_s: Option<f64>,
    /// False when the curve still falls at the longest τ searched (a twentieth of the
    /// series, so that ten independent chunk pairs average): no floor in the series.
    pub minimum_interior: Option<bool>,
    /// Where the curve stays within 10 % of its minimum, s.
    pub floor_tau_range_s: Option<[f64; 2]>,
    pub points: Vec<PointReport>,
}

/// One channel.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ChannelReport {
    pub topic: String,
    /// What the deviation is of.
    pub series: String,
    pub n_samples: usize,
    pub tau0_s: f64,
    pub n_missing: usize,
    pub n_gaps: usize,
    pub gyros: Vec<GyroReport>,
}

/// `--json`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AllanReport {
    pub tool: String,
    pub log: String,
    pub channels: Vec<ChannelReport>,
}

/// What a box would read of the truth's own rates, per reading (None where the truth
/// does not reach), and the readout lag it was shifted by.
struct ExpectedReadings {
    per_reading: Vec<Option<Vector3<f64>>>,
    lag_s: f64,
}

/// The truth's own rates as this box would read them, at the readout's lag: `k∘(M·Rᵀ·ω)`
/// for each reading, None where the truth does not reach. Needs `/truth/attitude` at the
/// gyro times and the `truth` record; None (with the reason) when the log lacks them.
fn expected_readings(
    log: &LogFile,
    gyro_box: GyroBoxId,
    readings: &[Stamped<GyroRatesMsg>],
) -> Result<std::result::Result<ExpectedReadings, String>> {
    if !log.topics()?.contains(topics::TRUTH_ATTITUDE) {
        return Ok(Err(format!("no {} in the log", topics::TRUTH_ATTITUDE)));
    }
    let Some(record) = log.metadata(metadata::TRUTH)? else {
        return Ok(Err("no `truth` record in the log".into()));
    };
    let truth_box = Instrument::from_record(log.path(), metadata::TRUTH, &record)?
        .boxes
        .remove(&gyro_box)
        .unwrap_or_default();
    let geometry = GyroGeometry {
        misalignment: MisalignmentAngles::from_array(
            truth_box.misalignment_rad.unwrap_or([0.0; 3]),
        ),
        rotation: RotationAngles::from_array(truth_box.rotation_rad.unwrap_or([0.0; 3])),
    };
    let gyro = GyroBox::new(geometry, truth_box.gains.unwrap_or([1.0; 3]));
    let lag_s = truth_box.readout_lag_s.unwrap_or(0.0);
    let truth = log.read_topic::<AttitudeMsg>(topics::TRUTH_ATTITUDE, None)?;
    // The truth at each reading's time, exactly.
    let mut rotations = Vec::with_capacity(readings.len());
    let mut j = 0;
    for r in readings {
        while j < truth.len() && truth[j].log_time < r.log_time {
            j += 1;
        }
        match truth.get(j) {
            Some(s) if s.log_time == r.log_time => {
                let m = &s.message;
                rotations
                    .push(Attitude::new(m.ra_rad, m.dec_rad, m.roll_rad).equatorial_from_camera());
            }
            _ => {
                return Err(Error::InvalidValue {
                    path: log.path().to_path_buf(),
                    topic: topics::TRUTH_ATTITUDE.into(),
                    log_time: r.log_time,
                    field: "log_time".into(),
                    reason: "no truth sample at this gyro reading's log time; use --raw to take the readings as they are".into(),
                });
            }
        }
    }
    // ω_k over [t_k, t_k+1), held at the middle of the interval.
    let rates: Vec<Vector3<f64>> = rotations
        .windows(2)
        .zip(readings.windows(2))
        .map(|(a, r)| body_rate_between(&a[0], &a[1], r[1].log_time.seconds_since(r[0].log_time)))
        .collect();
    let period_s = median_period_s(readings);
    let shift = lag_s / period_s;
    let expected: Vec<Option<Vector3<f64>>> = (0..readings.len())
        .map(|k| {
            // The reading at t_k holds the rate at t_k + dt/2 − lag: index k − lag/dt.
            let x = k as f64 - shift;
            let i = x.floor();
            if i < 0.0 || i as usize + 1 >= rates.len() {
                return None;
            }
            let (i, f) = (i as usize, x - i);
            let omega = rates[i] * (1.0 - f) + rates[i + 1] * f;
            Some(gyro.read(&omega, &Vector3::zeros()))
        })
        .collect();
    Ok(Ok(ExpectedReadings {
        per_reading: expected,
        lag_s,
    }))
}

fn median_period_s(readings: &[Stamped<GyroRatesMsg>]) -> f64 {
    let mut d: Vec<u64> = readings
        .windows(2)
        .map(|w| w[1].log_time.0.saturating_sub(w[0].log_time.0))
        .collect();
    if d.is_empty() {
        return 1.0;
    }
    let middle = d.len() / 2;
    (*d.select_nth_unstable(middle).1 as f64 * 1e-9).max(1e-9)
}

/// The deviation of one channel's three gyros.
fn channel(args: &AllanOptions, log: &LogFile, topic: &str) -> Result<ChannelReport> {
    let readings = log.require_topic::<GyroRatesMsg>(topic, "a gyro channel with `rate_rad_s`")?;
    let gyro_box = topic
        .rsplit('/')
        .next()
        .and_then(|s| s.parse::<GyroBoxId>().ok());
    let mut series = "the readings as they are (meaningful only when the instrument is still, e.g. the `ground` preset)".to_string();
    let mut expected: Option<Vec<Option<Vector3<f64>>>> = None;
    if args.raw {
        series.push_str(", by --raw");
    } else if let Some(id) = gyro_box {
        match expected_readings(log, id, &readings)? {
            Ok(e) => {
                series = format!(
                    "the gyro noise with the motion removed: the readings minus the truth's own rates as box {id} reads them (truth geometry and gains, readout lag {:.2} ms)",
                    e.lag_s * 1e3
                );
                expected = Some(e.per_reading);
            }
            Err(reason) => series.push_str(&format!("; the motion could not be removed: {reason}")),
        }
    } else {
        series.push_str(&format!(
            "; the motion could not be removed: `{topic}` names no gyro box"
        ));
    }
    let mut times: Vec<Timestamp> = Vec::with_capacity(readings.len());
    let mut values: [Vec<f64>; 3] = Default::default();
    for (k, r) in readings.iter().enumerate() {
        let base = match &expected {
            Some(e) => match e[k] {
                Some(v) => [v.x, v.y, v.z],
                None => continue,
            },
            None => [0.0; 3],
        };
        let g = r.message.rate_rad_s;
        if g.iter().any(|v| !v.is_finite()) {
            continue;
        }
        // A finite reading no gyro can make (1e300 rad/s) is an error, not a sample.
        convert::gyro_sample(log.path(), topic, r.log_time, &r.message)?;
        times.push(r.log_time);
        for i in 0..3 {
            values[i].push(rad_to_arcsec(g[i] - base[i]));
        }
    }
    let mut gyros = Vec::new();
    let mut grid_info = (0.0, 0, 0);
    for (i, v) in values.iter().enumerate() {
        let grid = regularise(&times, v)?;
        grid_info = (grid.tau0_s, grid.n_missing, grid.n_gaps);
        let curve = overlapping_adev(&grid, args.points_per_decade);
        let white = white_level(&curve, grid.tau0_s, args.white_from_s, args.white_to_s);
        let span_s = grid.tau0_s * grid.values.len() as f64;
        let lowest = minimum(
            &curve,
            args.white_to_s,
            span_s / (2.0 * MIN_INDEPENDENT_PAIRS),
        );
        gyros.push(GyroReport {
            gyro: i + 1,
            white_level_arcsec_s: white.map(|w| w.per_sample),
            white_density_arcsec_per_sqrt_s: white.map(|w| w.per_sample * grid.tau0_s.sqrt()),
            white_slope: white.map(|w| w.slope),
            white_tau_range_s: [args.white_from_s, args.white_to_s],
            minimum_tau_s: lowest.map(|m| m.tau_s),
            minimum_arcsec_s: lowest.map(|m| m.adev),
            minimum_interior: lowest.map(|m| m.interior),
            floor_tau_range_s: lowest.map(|m| [m.floor_tau_lo_s, m.floor_tau_hi_s]),
            points: curve
                .iter()
                .map(|p| PointReport {
                    tau_s: p.tau_s,
                    adev_arcsec_s: p.adev,
                    n_pairs: p.n_pairs,
                })
                .collect(),
        });
    }
    Ok(ChannelReport {
        topic: topic.to_string(),
        series,
        n_samples: times.len(),
        tau0_s: grid_info.0,
        n_missing: grid_info.1,
        n_gaps: grid_info.2,
        gyros,
    })
}

/// Computes the report.
pub fn allan_report(args: &AllanOptions) -> Result<AllanReport> {
    if !(args.white_from_s > 0.0 && args.white_to_s > args.white_from_s) {
        return Err(Error::Config {
            field: "--white-from/--white-to".into(),
            reason: "need 0 < from < to".into(),
        });
    }
    let log = LogFile::open(&args.log)?;
    let channels = args
        .topics
        .iter()
        .map(|topic| channel(args, &log, topic))
        .collect::<Result<Vec<_>>>()?;
    Ok(AllanReport {
        tool: format!("gyrostar {}", env!("CARGO_PKG_VERSION")),
        log: args.log.display().to_string(),
        channels,
    })
}

/// The table for stdout, beside the paper's fig. 3.
pub fn table(report: &AllanReport) -> String {
    let mut out = String::new();
    for c in &report.channels {
        out.push_str(&format!(
            "{} — {} samples (τ0 {:.5} s, {} missing in {} gaps): {}\n",
            c.topic, c.n_samples, c.tau0_s, c.n_missing, c.n_gaps, c.series
        ));
        out.push_str(
            "gyro  white level: density, per sample (−1/2 slope)  minimum (bias instability; within 10 %)  paper\n",
        );
        for g in &c.gyros {
            let white = match (
                g.white_density_arcsec_per_sqrt_s,
                g.white_level_arcsec_s,
                g.white_slope,
            ) {
                (Some(d), Some(w), Some(s)) => {
                    format!("{d:6.3}″/√s, {w:6.2}″/s (slope {s:+.2})")
                }
                _ => "unavailable".into(),
            };
            let floor = match (g.minimum_arcsec_s, g.minimum_tau_s, g.minimum_interior) {
                (Some(a), Some(t), Some(true)) => match g.floor_tau_range_s {
                    Some([lo, hi]) => format!("{a:.3}″/s at τ = {t:.0} s ({lo:.0}–{hi:.0} s)"),
                    None => format!("{a:.3}″/s at τ = {t:.0} s"),
                },
                (Some(a), Some(t), Some(false)) => {
                    format!("none: still {a:.3}″/s at τ = {t:.0} s (the longest searched)")
                }
                _ => "unavailable".into(),
            };
            out.push_str(&format!(
                "{:>4}  {white:<43}  {floor:<40}  {:.3}″/√s spec ({SPEC_WHITE_NOISE_ARCSEC_S}″/s at 100.16 Hz), floor ≈ 200 s\n",
                g.gyro,
                spec_white_density_arcsec_per_sqrt_s()
            ));
        }
    }
    out
}

/// Writes the report as JSON (whole or not at all).
pub fn write_json(path: &Path, report: &AllanReport, log: &Path) -> Result<()> {
    let text = serde_json::to_string_pretty(report).map_err(|e| Error::Config {
        field: "--json".into(),
        reason: e.to_string(),
    })?;
    write_file(path, (text + "\n").as_bytes(), &[log])
}

/// Fig. 3 of every channel's gyros.
pub fn write_plot(path: &Path, report: &AllanReport, log: &Path) -> Result<()> {
    let mut curves = Vec::new();
    for c in &report.channels {
        for g in &c.gyros {
            let points: Vec<AllanPoint> = g
                .points
                .iter()
                .map(|p| AllanPoint {
                    tau_s: p.tau_s,
                    adev: p.adev_arcsec_s,
                    n_pairs: p.n_pairs,
                })
                .collect();
            let white = g
                .white_density_arcsec_per_sqrt_s
                .map(|d| format!(" ({d:.2}″/√s)"))
                .unwrap_or_default();
            curves.push((format!("{} gyro {}{white}", c.topic, g.gyro), points));
        }
    }
    let removed = report
        .channels
        .iter()
        .all(|c| c.series.contains("motion removed"));
    let title = format!(
        "Allan deviation, {} (fig. 3)",
        if removed {
            "motion removed"
        } else {
            "readings as they are"
        }
    );
    let text = plots::allan(&curves, spec_white_density_arcsec_per_sqrt_s(), &title);
    write_file(path, text.as_bytes(), &[log])
}
