//! What the filter reads: gyro samples, star-camera solutions and the gyro model, as
//! plain values, and the checks that refuse what the filter cannot use.

use nalgebra::{Matrix3, Vector3};

use super::error::FilterError;

pub use crate::model::sensor::{GyroSample, StarCameraSolution};

/// How the gyro biases behave, from the instrument record.
#[derive(Copy, Clone, Debug, PartialEq)]
pub enum BiasModel {
    /// The gyros carry no bias (the paper's white-noise reference case): a 3-state filter.
    None,
    /// Each bias is a random walk: a 6-state filter with the bias in gyro units.
    RandomWalk {
        /// Growth of the bias σ, per √s.
        sigma_rad_s_per_sqrt_s: f64,
    },
}

/// The gyro box as the reconstruction knows it: `ω_C = camera_from_gyro_scaled·(g − b)`.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct GyroModel {
    /// `R·O·diag(1/k)` ([`crate::model::gyro::GyroInverse`]).
    pub camera_from_gyro_scaled: Matrix3<f64>,
    /// The readout lag: the reading logged at `t_k` describes the interval starting at
    /// `t_k − lag`.
    pub readout_lag_s: f64,
    /// Each gyro's white-noise density `d` as read out (gyro units), rad/s/√Hz: the angle
    /// random walk, rad/√s. A reading held over a step of `Δt` s carries an angle error of
    /// variance `d²·Δt`, so a per-sample σ at `f_s` is `d·√f_s` (`docs/channels.md`).
    pub white_noise_rad_s_per_sqrt_hz: Vector3<f64>,
    /// The bias model.
    pub bias_model: BiasModel,
}

/// Everything one reconstruction reads.
#[derive(Copy, Clone, Debug)]
pub struct FilterInputs<'a> {
    /// The gyro samples of one box, in strictly increasing time.
    pub gyro: &'a [GyroSample],
    /// The star-camera solutions, in any order (the filter sorts them by time).
    pub fixes: &'a [StarCameraSolution],
    /// The gyro model.
    pub model: &'a GyroModel,
}

const SIGMA_REASON: &str = "a σ must be finite and positive";

/// Refuses a solution whose angles are not finite or whose σ's are not finite and > 0,
/// naming its time and the field.
pub fn validate_fix(fix: &StarCameraSolution) -> Result<(), FilterError> {
    let angles = [
        ("ra_rad", fix.attitude.ra_rad),
        ("dec_rad", fix.attitude.dec_rad),
        ("roll_rad", fix.attitude.roll_rad),
    ];
    for (field, value) in angles {
        if !value.is_finite() {
            return Err(FilterError::InvalidSolution {
                t: fix.t,
                camera: fix.camera,
                field,
                value,
                reason: "an angle must be finite",
            });
        }
    }
    let sigmas = [
        ("sigma_ra_rad", fix.sigma_ra_rad),
        ("sigma_dec_rad", fix.sigma_dec_rad),
        ("sigma_roll_rad", fix.sigma_roll_rad),
    ];
    for (field, value) in sigmas {
        if !(value.is_finite() && value > 0.0) {
            return Err(FilterError::InvalidSolution {
                t: fix.t,
                camera: fix.camera,
                field,
                value,
                reason: SIGMA_REASON,
            });
        }
    }
    Ok(())
}

/// Refuses gyro samples out of strict time order or with non-finite rates.
pub fn validate_gyro(gyro: &[GyroSample]) -> Result<(), FilterError> {
    for (index, sample) in gyro.iter().enumerate() {
        if !sample.rate_rad_s.iter().all(|r| r.is_finite()) {
            return Err(FilterError::InvalidGyroSample {
                index,
                t: sample.t,
                field: "rate_rad_s",
                reason: format!("not finite: {:?}", sample.rate_rad_s.as_slice()),
            });
        }
        if index > 0 && sample.t <= gyro[index - 1].t {
            return Err(FilterError::InvalidGyroSample {
                index,
                t: sample.t,
                field: "t",
                reason: format!("not after the previous sample at {}", gyro[index - 1].t),
            });
        }
    }
    Ok(())
}

/// Refuses a gyro model with non-finite entries or negative noise levels.
pub fn validate_model(model: &GyroModel) -> Result<(), FilterError> {
    let invalid = |field, reason: &str| FilterError::InvalidSetting {
        what: "gyro model",
        field,
        reason: reason.to_owned(),
    };
    if !model.camera_from_gyro_scaled.iter().all(|m| m.is_finite()) {
        return Err(invalid("camera_from_gyro_scaled", "must be finite"));
    }
    if !model.readout_lag_s.is_finite() {
        return Err(invalid("readout_lag_s", "must be finite"));
    }
    if !model
        .white_noise_rad_s_per_sqrt_hz
        .iter()
        .all(|s| s.is_finite() && *s >= 0.0)
    {
        return Err(invalid(
            "white_noise_rad_s_per_sqrt_hz",
            "must be finite and ≥ 0",
        ));
    }
    if let BiasModel::RandomWalk {
        sigma_rad_s_per_sqrt_s,
    } = model.bias_model
        && !(sigma_rad_s_per_sqrt_s.is_finite() && sigma_rad_s_per_sqrt_s >= 0.0)
    {
        return Err(invalid(
            "bias_model.sigma_rad_s_per_sqrt_s",
            "must be finite and ≥ 0",
        ));
    }
    Ok(())
}
