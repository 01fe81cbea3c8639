//! `calibrate --gyro-box both`: the twelve orientation angles of the two boxes (and their
//! gains and lags with `--fit`).
//!
//! Box A is fitted to the star cameras by the single-box calibration
//! ([`calibrate`](mod@crate::pipeline::calibrate)); box B is then fitted to box A's
//! calibrated rates ([`crate::calib::relative`]) over the same windows of the flight, so
//! B's angles are relative to A's frame (A's own error is B's too, plus the relative
//! fit's). The result is one reconstruction config: the input with `gyro_box.A` and
//! `gyro_box.B` overrides, A's report in `calibration`, B's in `relative_calibration`.
//!
//! `--fit noise` fits box A's noise model as the single-box calibration does; box B's is
//! left as given (the relative fit does not see it), and the report says so.

use std::time::Instant;

use crate::calib::relative::{self, RelativeInput, RelativeSettings};
use crate::calib::{BoxParams, RelativeCalibrationReport};
use crate::error::{Error, Result};
use crate::io::topics::GyroBoxId;
use crate::model::time::Timestamp;
use crate::pipeline::calibrate::{Fitted, calibrate, plan_windows};
use crate::pipeline::camera_alignment::{fit_camera_alignment, require_aligned_camera};
use crate::pipeline::config::{CameraChoice, GyroChoice, ReconstructConfig, resolve_box_in};
use crate::pipeline::flight::Flight;

/// What `calibrate` and `reconstruct --calibrate` do for one box or both; then, with
/// `--fit camera-alignment`, camera 1's alignment with the first box as fitted
/// ([`crate::pipeline::camera_alignment`]), the boxes then calibrated on camera 0 alone
/// (`camera` both or 0; 1 is refused).
pub fn calibrate_boxes(
    flight: &Flight,
    config: &ReconstructConfig,
    boxes: GyroChoice,
    camera: CameraChoice,
) -> Result<Fitted> {
    // Camera 0 is the alignment's reference: the box is calibrated on it alone, so that
    // camera 1's given alignment (what the fit replaces) does not pull the box fit.
    let camera = if config.calibrate.fit_camera_alignment {
        if camera == CameraChoice::One {
            return Err(Error::Config {
                field: "--camera".into(),
                reason: "--fit camera-alignment fits camera 1 to camera 0: the box is calibrated on camera 0 (--camera 0 or both)".into(),
            });
        }
        require_aligned_camera(flight)?;
        CameraChoice::Zero
    } else {
        camera
    };
    let mut fitted = match boxes {
        GyroChoice::One(id) => calibrate(flight, config, id, camera)?,
        GyroChoice::Both => calibrate_both(flight, config, camera)?,
    };
    if config.calibrate.fit_camera_alignment {
        let report = fit_camera_alignment(flight, &fitted.config, boxes.boxes()[0])?;
        fitted
            .config
            .camera_alignment_rad
            .insert(report.camera, report.fit.alignment_rad);
        fitted.config.camera_alignment_calibration = Some(report.clone());
        fitted.camera_alignment = Some(report);
    }
    Ok(fitted)
}

const NOISE_NOTE: &str = "--fit noise fitted box A's noise model only: box B's is left as given";

/// Box A against the star cameras, then box B against box A (module docs).
fn calibrate_both(
    flight: &Flight,
    config: &ReconstructConfig,
    camera: CameraChoice,
) -> Result<Fitted> {
    let fitted_a = calibrate(flight, config, GyroBoxId::A, camera)?;
    let started = Instant::now();
    let (_, model_a) = resolve_box_in(flight, &fitted_a.config, GyroBoxId::A)?;
    let (resolved_b, model_b) = resolve_box_in(flight, &fitted_a.config, GyroBoxId::B)?;
    let topic_a = flight.gyro_topic(GyroBoxId::A)?;
    let topic_b = flight.gyro_topic(GyroBoxId::B)?;
    let settings = &config.calibrate;
    let plan = match flight.log().topic_time_bounds(topic_a) {
        Some((first, last)) => plan_windows(first, last, settings.max_data_s, settings.window_s),
        None => vec![(Timestamp::from_nanos(0), Timestamp::from_nanos(u64::MAX))],
    };
    let (mut a, mut b) = (Vec::new(), Vec::new());
    for &(start, end) in &plan {
        // B a little beyond A's ends, for the lag-shifted interpolation.
        let margin_ns = 1_000_000_000;
        let wide = (
            Timestamp::from_nanos(start.as_nanos().saturating_sub(margin_ns)),
            Timestamp::from_nanos(end.as_nanos().saturating_add(margin_ns)),
        );
        a.extend(flight.read_gyro(topic_a, (start, end))?);
        b.extend(flight.read_gyro(topic_b, wide)?);
    }
    let read_s = started.elapsed().as_secs_f64();
    let fitting = Instant::now();
    let given_b = BoxParams {
        misalignment_rad: resolved_b.geometry.misalignment.to_array(),
        rotation_rad: resolved_b.geometry.rotation.to_array(),
        gains: resolved_b.gains,
        readout_lag_s: resolved_b.readout_lag_s,
    };
    let input = RelativeInput {
        a: &a,
        model_a: &model_a,
        b: &b,
        given_b,
        white_noise_b_rad_s_per_sqrt_hz: model_b.white_noise_rad_s_per_sqrt_hz,
    };
    let relative_settings = RelativeSettings::default();
    let fit = relative::fit_relative(&input, settings, &relative_settings)?;
    let noise_note = settings.fit_noise.then_some(NOISE_NOTE);
    if let Some(note) = noise_note {
        eprintln!("note: {}: {note}", flight.path().display());
    }
    let report = RelativeCalibrationReport::new(
        &fit,
        &relative_settings,
        noise_note,
        read_s,
        fitting.elapsed().as_secs_f64(),
    );
    if !report.unconstrained.is_empty() {
        eprintln!(
            "warning: {}: box B's {} not constrained by this flight's motion against box A",
            flight.path().display(),
            report.unconstrained.join(", ")
        );
    }
    let mut out = fitted_a.config.clone();
    let overrides = out
        .gyro_box
        .entry(GyroBoxId::B.letter().to_string())
        .or_default();
    overrides.misalignment_rad = Some(fit.fitted.misalignment_rad);
    overrides.rotation_rad = Some(fit.fitted.rotation_rad);
    if settings.fit_gains {
        overrides.gains = Some(fit.fitted.gains);
    }
    if settings.fit_readout_lag {
        overrides.readout_lag_s = Some(fit.fitted.readout_lag_s);
    }
    out.relative_calibration = Some(report.clone());
    Ok(Fitted {
        config: out,
        relative: Some(report),
        ..fitted_a
    })
}
