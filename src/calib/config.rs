//! The calibration's settings: the one serde type of the calibration (the CLI reads it as
//! the `calibrate` section of the reconstruction config), unknown fields refused, every
//! field defaulted.

use serde::{Deserialize, Serialize};

use super::error::CalibError;
use crate::model::units::deg_to_rad;

/// Where the fit starts.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FirstGuessKind {
    /// The rotation from Wahba's problem on the star-camera rotations against the
    /// integrated gyro rotations ([`super::first_guess`]); misalignments from the config
    /// (zero by default).
    ClosedForm,
    /// The angles the config gives (zero by default).
    Config,
}

/// The calibration's configuration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CalibConfig {
    /// Also fit the three gains (`--fit gains`). Default false.
    pub fit_gains: bool,
    /// Also fit the readout lag (`--fit lag`). Default false.
    pub fit_readout_lag: bool,
    /// Also fit the filter's noise model (`--fit noise`, [`super::noise_fit`]): the gyro
    /// white density, the bias process, the solutions' σ scale. Default false.
    pub fit_noise: bool,
    /// Also fit camera 1's alignment to camera 0 (`--fit camera-alignment`,
    /// [`super::camera_alignment`]). Default false.
    pub fit_camera_alignment: bool,
    /// Where the fit starts. Default `closed_form`.
    pub first_guess: FirstGuessKind,
    /// Prior σ of each misalignment angle, centred on 0 (paper §5: 0.5°).
    pub misalignment_prior_sigma_rad: f64,
    /// Prior σ of each rotation angle, centred on 0 (paper §5: 10°).
    pub rotation_prior_sigma_rad: f64,
    /// Prior σ of each gain about the given one (paper §4: 7e-5).
    pub gain_prior_sigma: f64,
    /// Prior σ of the readout lag about the given one, s. Default 0.1 ms.
    pub readout_lag_prior_sigma_s: f64,
    /// The bounds of the fit, in prior σ's about the prior's centre. Default 4
    /// (|θ| ≤ 2°, |r| ≤ 40°).
    pub bound_sigmas: f64,
    /// Weight of the prior as a term of the cost, `w·Σ((p − p₀)/σ)²`: it holds the
    /// directions the motion does not excite where the prior puts them (it is negligible
    /// against the data in the others). 0 leaves the bounds alone. Default 1.
    pub prior_weight: f64,
    /// The first (forward pass) and last (backward pass) this many seconds of each run are
    /// left out of the cost: the bias is still settling there. Default 600 s.
    pub warmup_s: f64,
    /// At most this much of the flight is used, in windows spread evenly over it
    /// (`None`: all of it). Default 6 h.
    pub max_data_s: Option<f64>,
    /// The length of each window when the flight is longer than `max_data_s`. Default 2 h.
    pub window_s: f64,
    /// Levenberg–Marquardt iterations at most. Default 30.
    pub max_iterations: u32,
    /// Stop when an iteration lowers the cost (Σ χ²) by less than this. Default 0.01.
    pub cost_tolerance: f64,
    /// An angle is reported as constrained when its σ from the data alone is at most
    /// this, rad. Default 1e-3 (the paper's "found to ~0.001 rad").
    pub constrained_sigma_rad: f64,
    /// A direction of the parameter space counts as constrained when the data alone
    /// hold it to this fraction of its prior σ or better. Default 0.1.
    pub constrained_fraction: f64,
    /// The first guess fits one gyro bias per block of this many seconds. Default 1800 s.
    pub first_guess_bias_block_s: f64,
}

impl Default for CalibConfig {
    fn default() -> Self {
        Self {
            fit_gains: false,
            fit_readout_lag: false,
            fit_noise: false,
            fit_camera_alignment: false,
            first_guess: FirstGuessKind::ClosedForm,
            misalignment_prior_sigma_rad: deg_to_rad(0.5),
            rotation_prior_sigma_rad: deg_to_rad(10.0),
            gain_prior_sigma: 7e-5,
            readout_lag_prior_sigma_s: 1e-4,
            bound_sigmas: 4.0,
            prior_weight: 1.0,
            warmup_s: 600.0,
            max_data_s: Some(21_600.0),
            window_s: 7200.0,
            max_iterations: 30,
            cost_tolerance: 0.01,
            constrained_sigma_rad: 1e-3,
            constrained_fraction: 0.1,
            first_guess_bias_block_s: 1800.0,
        }
    }
}

impl CalibConfig {
    /// Refuses settings the fit cannot run with, naming the field.
    pub fn validate(&self) -> Result<(), CalibError> {
        let invalid = |field: &'static str, reason: &str| CalibError::InvalidSetting {
            field,
            reason: reason.to_owned(),
        };
        let positive = |x: f64| x.is_finite() && x > 0.0;
        let non_negative = |x: f64| x.is_finite() && x >= 0.0;
        for (field, value) in [
            (
                "misalignment_prior_sigma_rad",
                self.misalignment_prior_sigma_rad,
            ),
            ("rotation_prior_sigma_rad", self.rotation_prior_sigma_rad),
            ("gain_prior_sigma", self.gain_prior_sigma),
            ("readout_lag_prior_sigma_s", self.readout_lag_prior_sigma_s),
            ("bound_sigmas", self.bound_sigmas),
            ("window_s", self.window_s),
            ("constrained_sigma_rad", self.constrained_sigma_rad),
            ("constrained_fraction", self.constrained_fraction),
            ("first_guess_bias_block_s", self.first_guess_bias_block_s),
        ] {
            if !positive(value) {
                return Err(invalid(field, "must be finite and > 0"));
            }
        }
        for (field, value) in [
            ("prior_weight", self.prior_weight),
            ("warmup_s", self.warmup_s),
            ("cost_tolerance", self.cost_tolerance),
        ] {
            if !non_negative(value) {
                return Err(invalid(field, "must be finite and ≥ 0"));
            }
        }
        if let Some(max) = self.max_data_s
            && !positive(max)
        {
            return Err(invalid(
                "max_data_s",
                "must be finite and > 0 (or null: all)",
            ));
        }
        if self.max_iterations == 0 {
            return Err(invalid("max_iterations", "must be at least 1"));
        }
        // sin/cos of the misalignment bound must stay away from a singular M.
        if self.misalignment_prior_sigma_rad * self.bound_sigmas >= deg_to_rad(45.0) {
            return Err(invalid(
                "misalignment_prior_sigma_rad",
                "times bound_sigmas must stay under 45° (misalignments are small angles)",
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_fill_in_and_unknown_fields_are_refused() {
        let config: CalibConfig =
            serde_json::from_str(r#"{"fit_gains": true, "first_guess": "config"}"#)
                .expect("parses");
        assert!(config.fit_gains);
        assert_eq!(config.first_guess, FirstGuessKind::Config);
        assert_eq!(config.warmup_s, 600.0);
        assert!(serde_json::from_str::<CalibConfig>(r#"{"gains": true}"#).is_err());
        assert!(CalibConfig::default().validate().is_ok());
        let bad = CalibConfig {
            window_s: -1.0,
            ..CalibConfig::default()
        };
        assert!(
            bad.validate()
                .expect_err("refused")
                .to_string()
                .contains("window_s")
        );
        // The default bounds are the issue's: 2° and 40°.
        let d = CalibConfig::default();
        assert!((d.misalignment_prior_sigma_rad * d.bound_sigmas - deg_to_rad(2.0)).abs() < 1e-15);
        assert!((d.rotation_prior_sigma_rad * d.bound_sigmas - deg_to_rad(40.0)).abs() < 1e-15);
    }
}
