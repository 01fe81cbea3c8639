//! `calibrate`: the Levenberg–Marquardt fit of a gyro box's orientation angles (paper
//! §3, §4, §7) on the filter's residual metric, alone.
//!
//! What it reads is what `reconstruct` reads (the box's gyros, the chosen cameras'
//! solutions, the `instrument` record, the config), after the same time audit
//! ([`Flight::audit_time`]), in windows of the flight
//! (`calibrate.max_data_s`, `calibrate.window_s`). What it returns beside the fit is a
//! reconstruction config — the input config with the fitted values as its
//! `gyro_box.<X>` overrides and the fit's report in its `calibration` field — so that a
//! reconstruction with it uses the angles, and writes the report into its output's
//! `calibration` metadata record.

use std::time::Instant;

use crate::calib::noise_fit::{BiasPrior, NoiseFit, NoisePrior};
use crate::calib::white_level::WhiteLevelEstimator;
use crate::calib::{
    self, BoxParams, Calibration, CalibrationReport, NoiseModel, RelativeCalibrationReport, Window,
};
use crate::error::{Error, Result};
use crate::io::instrument::BiasModelKind;
use crate::io::topics::GyroBoxId;
use crate::model::time::Timestamp;
use crate::pipeline::camera_alignment::CameraAlignmentReport;
use crate::pipeline::config::{CameraChoice, ReconstructConfig, resolve_box_in};
use crate::pipeline::flight::Flight;

/// What [`calibrate`] returns.
pub struct Fitted {
    /// The pure result.
    pub calibration: Calibration,
    /// The report.
    pub report: CalibrationReport,
    /// The input config with the fitted values as overrides and the report attached.
    pub config: ReconstructConfig,
    /// With both boxes: the relative fit of box B against box A.
    pub relative: Option<RelativeCalibrationReport>,
    /// With `--fit camera-alignment`: camera 1's alignment to camera 0.
    pub camera_alignment: Option<CameraAlignmentReport>,
}

/// The windows of `[first, last]` to use: all of it, or `max_data_s` in windows of about
/// `window_s` spread evenly from the first to the last sample.
pub fn plan_windows(
    first: Timestamp,
    last: Timestamp,
    max_data_s: Option<f64>,
    window_s: f64,
) -> Vec<(Timestamp, Timestamp)> {
    let span_s = last.seconds_since(first);
    let Some(max_s) = max_data_s.filter(|&m| m < span_s) else {
        return vec![(first, last)];
    };
    let count = (max_s / window_s).ceil().max(1.0) as u64;
    let length_ns = (max_s / count as f64 * 1e9) as u64;
    let free_ns = last.as_nanos() - first.as_nanos() - length_ns;
    (0..count)
        .map(|i| {
            let offset = if count == 1 {
                free_ns / 2
            } else {
                (free_ns as u128 * i as u128 / (count - 1) as u128) as u64
            };
            let start = Timestamp::from_nanos(first.as_nanos() + offset);
            (start, Timestamp::from_nanos(start.as_nanos() + length_ns))
        })
        .collect()
}

/// The noise fit ([`calib::noise_fit`]) on the calibration's windows, with the box as
/// `config` (the fitted angles) resolves it; the white level measured from the windows'
/// gyros. Tells on stderr what it found and what it held.
fn fit_noise_of(
    flight: &Flight,
    config: &ReconstructConfig,
    gyro_box: GyroBoxId,
    windows: &[Window],
    resolved: &crate::pipeline::config::ResolvedBox,
) -> Result<NoiseFit> {
    let (_, model) = resolve_box_in(flight, config, gyro_box)?;
    let mut white = WhiteLevelEstimator::new();
    for window in windows {
        white.add(&window.gyro);
    }
    let bias = match resolved.bias_kind {
        BiasModelKind::None => BiasPrior::None,
        BiasModelKind::RandomWalk => match model.bias_model {
            crate::filter::BiasModel::RandomWalk {
                sigma_rad_s_per_sqrt_s,
            } => BiasPrior::RandomWalk {
                sigma_rad_s_per_sqrt_s,
            },
            _ => BiasPrior::None,
        },
        BiasModelKind::PowerLaw => BiasPrior::PowerLaw {
            f_knee_hz: resolved.bias_f_knee_hz.unwrap_or(5e-3),
            alpha: resolved.bias_alpha.unwrap_or(1.25),
        },
        BiasModelKind::SimulatedBank => {
            return Err(Error::Config {
                field: format!("gyro_box.{gyro_box}.bias_model"),
                reason: "--fit noise fits a random_walk or power_law bias, not the simulated_bank oracle".into(),
            });
        }
    };
    let prior = NoisePrior {
        white_noise_rad_s_per_sqrt_hz: resolved.white_noise_rad_s_per_sqrt_hz,
        bias,
        measured_white: white.finish(),
    };
    let fit = calib::noise_fit::fit_noise(windows, &model, &prior, &config.filter)?;
    for warning in &fit.report.warnings {
        eprintln!("warning: {}: {warning}", flight.path().display());
    }
    Ok(fit)
}

/// The fitted noise as the config's overrides: the box's white density and bias
/// parameters, the filter's solution σ scale.
fn apply_noise(config: &mut ReconstructConfig, gyro_box: GyroBoxId, noise: &NoiseFit) {
    let overrides = config
        .gyro_box
        .entry(gyro_box.letter().to_string())
        .or_default();
    overrides.white_noise_rad_s_per_sqrt_hz = Some(noise.white_noise_rad_s_per_sqrt_hz);
    overrides.white_noise_rad_s = None;
    match noise.bias {
        BiasPrior::None => {}
        BiasPrior::RandomWalk {
            sigma_rad_s_per_sqrt_s,
        } => overrides.bias_random_walk_rad_s_per_sqrt_s = Some(sigma_rad_s_per_sqrt_s),
        BiasPrior::PowerLaw { f_knee_hz, alpha } => {
            overrides.bias_f_knee_hz = Some(f_knee_hz);
            overrides.bias_alpha = Some(alpha);
        }
    }
    config.filter.solution_sigma_scale *= noise.solution_sigma_scale;
}

/// Reads the flight in the windows its `calibrate` settings ask for and fits the box's
/// angles (and the gains and lag, if asked): what `calibrate` and `reconstruct
/// --calibrate` do.
pub fn calibrate(
    flight: &Flight,
    config: &ReconstructConfig,
    gyro_box: GyroBoxId,
    camera: CameraChoice,
) -> Result<Fitted> {
    let started = Instant::now();
    let (resolved, model) = resolve_box_in(flight, config, gyro_box)?;
    let gyro_topic = flight.gyro_topic(gyro_box)?;
    let sources = flight.camera_sources(config, camera)?;
    let settings = &config.calibrate;
    settings.validate()?;
    flight.audit_time(gyro_topic, &sources, config.filter.gap_limit_s)?;
    let plan = match flight.log().topic_time_bounds(gyro_topic) {
        Some((first, last)) => plan_windows(first, last, settings.max_data_s, settings.window_s),
        None => vec![(Timestamp::from_nanos(0), Timestamp::from_nanos(u64::MAX))],
    };
    let mut windows = Vec::with_capacity(plan.len());
    let mut used = Vec::with_capacity(plan.len());
    for &(start, end) in &plan {
        let gyro = flight.read_gyro(gyro_topic, (start, end))?;
        let (Some(first), Some(last)) = (gyro.first(), gyro.last()) else {
            continue;
        };
        used.push((first.t, last.t));
        let fixes = flight.read_solutions(&sources, Some((first.t, last.t)))?;
        windows.push(Window { gyro, fixes });
    }
    let read_s = started.elapsed().as_secs_f64();
    let given = BoxParams {
        misalignment_rad: resolved.geometry.misalignment.to_array(),
        rotation_rad: resolved.geometry.rotation.to_array(),
        gains: resolved.gains,
        readout_lag_s: resolved.readout_lag_s,
    };
    let noise = NoiseModel {
        white_noise_rad_s_per_sqrt_hz: model.white_noise_rad_s_per_sqrt_hz,
        bias_model: model.bias_model,
    };
    let fitting = Instant::now();
    let calibration = calib::calibrate(&windows, &given, noise, settings, &config.filter)?;
    let fit_s = fitting.elapsed().as_secs_f64();
    let method = match settings.first_guess {
        calib::FirstGuessKind::ClosedForm => "closed_form",
        calib::FirstGuessKind::Config => "config",
    };
    let report = CalibrationReport::new(gyro_box, &calibration, &used, method, read_s, fit_s);
    if report
        .predicted_orientation_error_rad
        .is_none_or(|e| e > settings.constrained_sigma_rad)
    {
        eprintln!(
            "warning: {}: the calibration does not hold the angles well enough for this flight's motion (predicted orientation error {:.1e} rad): use more of the flight, or motion about more axes",
            flight.path().display(),
            calibration.predicted_orientation_error_rad
        );
    }
    let mut out = config.clone();
    let overrides = out
        .gyro_box
        .entry(gyro_box.letter().to_string())
        .or_default();
    overrides.misalignment_rad = Some(calibration.fitted.misalignment_rad);
    overrides.rotation_rad = Some(calibration.fitted.rotation_rad);
    if settings.fit_gains {
        overrides.gains = Some(calibration.fitted.gains);
    }
    if settings.fit_readout_lag {
        overrides.readout_lag_s = Some(calibration.fitted.readout_lag_s);
    }
    let mut report = report;
    if settings.fit_noise {
        let noise = fit_noise_of(flight, &out, gyro_box, &windows, &resolved)?;
        apply_noise(&mut out, gyro_box, &noise);
        report.noise = Some(noise.report);
    }
    out.calibration = Some(report.clone());
    Ok(Fitted {
        calibration,
        report,
        config: out,
        relative: None,
        camera_alignment: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn windows_cover_a_short_flight_whole_and_spread_over_a_long_one() {
        let first = Timestamp::from_nanos(1_356_804_000_000_000_000);
        let at = |s: f64| Timestamp::from_nanos(first.as_nanos() + (s * 1e9) as u64);
        assert_eq!(
            plan_windows(first, at(3600.0), Some(21_600.0), 7200.0),
            vec![(first, at(3600.0))]
        );
        assert_eq!(
            plan_windows(first, at(86_400.0), None, 7200.0),
            vec![(first, at(86_400.0))]
        );
        let windows = plan_windows(first, at(86_400.0), Some(21_600.0), 7200.0);
        assert_eq!(windows.len(), 3);
        assert_eq!(windows[0].0, first);
        assert_eq!(windows[2].1, at(86_400.0));
        let total_s: f64 = windows.iter().map(|(a, b)| b.seconds_since(*a)).sum();
        assert!((total_s - 21_600.0).abs() < 1e-6, "{total_s}");
        assert!(windows[1].0 > windows[0].1 && windows[2].0 > windows[1].1);
    }
}
