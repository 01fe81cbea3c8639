//! What the relative fit of box B against box A found, as a value: the
//! `relative_calibration` field of a `calibrate --gyro-box both` output. Built from a
//! [`RelativeFit`] by [`RelativeCalibrationReport::new`], in the style of
//! [`super::CalibrationReport`].

use serde::{Deserialize, Serialize};

use super::params::Param;
use super::relative::{RelativeFit, RelativeSettings};
use super::report::{DirectionReport, ParameterReport};

/// The relative fit's report. Unknown fields are accepted (a later version may add).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RelativeCalibrationReport {
    /// The box fitted (`B`).
    pub gyro_box: String,
    /// The box it was fitted against (`A`, itself fitted to the star cameras).
    pub reference: String,
    /// `[θ1, θ2, φ2]`, rad.
    pub misalignment_rad: [f64; 3],
    /// `[r1, r2, r3]`, rad.
    pub rotation_rad: [f64; 3],
    /// Their 1σ from the data; `null` where the motion does not constrain it.
    pub misalignment_sigma_rad: [Option<f64>; 3],
    /// As above for the rotation angles.
    pub rotation_sigma_rad: [Option<f64>; 3],
    /// The gains used (fitted with `--fit gains`, else as given).
    pub gains: [f64; 3],
    /// The readout lag used, s (fitted with `--fit lag`, else as given).
    pub readout_lag_s: f64,
    /// Every parameter fitted, in the order of `correlation`.
    pub parameters: Vec<ParameterReport>,
    /// Correlations (data and prior).
    pub correlation: Vec<Vec<Option<f64>>>,
    /// Principal directions of the data's information (prior-σ units, the Euler angles as
    /// coordinates), best constrained first.
    pub directions: Vec<DirectionReport>,
    /// Names of the parameters the data do not constrain.
    pub unconstrained: Vec<String>,
    /// RMS per component of the block residual `C_B·g_B − ρ_A` (window constants
    /// removed), rad/s.
    pub residual_rms_rad_s: f64,
    /// What the white-noise model expects of it, rad/s.
    pub expected_rms_rad_s: f64,
    /// `χ²/dof` of the block residuals (σ's are scaled by its root when > 1).
    pub reduced_chi2: f64,
    /// Blocks used, and their length, s.
    pub blocks: usize,
    pub block_s: f64,
    /// Windows (one bias-difference constant each), and their length, s.
    pub windows: usize,
    pub window_s: f64,
    /// Seconds of data in the blocks.
    pub data_span_s: f64,
    /// With `--fit lag`: the lag interval searched, s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lag_searched_s: Option<[f64; 2]>,
    /// Profile-cost evaluations of the lag search.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lag_evaluations: Option<u32>,
    /// Levenberg–Marquardt iterations and why it stopped.
    pub iterations: u32,
    pub termination: String,
    pub converged: bool,
    /// What the numbers mean, in words.
    pub note: String,
    /// Seconds reading both boxes, and fitting.
    pub read_s: f64,
    pub fit_s: f64,
}

fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

impl RelativeCalibrationReport {
    /// The report of a relative fit; `noise_note` says what became of B's noise model.
    pub fn new(
        fit: &RelativeFit,
        settings: &RelativeSettings,
        noise_note: Option<&str>,
        read_s: f64,
        fit_s: f64,
    ) -> Self {
        let u = &fit.uncertainty;
        let parameters = ParameterReport::list(&fit.params, &fit.fitted, u, &fit.prior_sigma);
        let sigma_of = |param: Param| {
            fit.params
                .iter()
                .position(|p| *p == param)
                .and_then(|i| parameters[i].sigma)
        };
        let n = parameters.len();
        let correlation = (0..n)
            .map(|i| (0..n).map(|j| finite(u.correlation[(i, j)])).collect())
            .collect();
        let names: Vec<&str> = fit.params.iter().map(|p| p.name()).collect();
        let directions = DirectionReport::list(&names, &u.directions);
        let unconstrained: Vec<String> = parameters
            .iter()
            .filter(|p| !p.constrained)
            .map(|p| p.name.clone())
            .collect();
        let unseen = u.directions.iter().filter(|d| !d.constrained).count();
        let mut note = if unseen == 0 {
            format!(
                "box B fitted to box A's calibrated rates on {} blocks of {} s in {} windows: every direction of the parameter space is constrained by the motion",
                fit.blocks, settings.block_s, fit.windows
            )
        } else {
            format!(
                "box B fitted to box A's calibrated rates on {} blocks of {} s in {} windows: {unseen} of {} directions of the parameter space are not constrained by the motion (they stay where the prior holds them); {} have no σ (null)",
                fit.blocks,
                settings.block_s,
                fit.windows,
                u.directions.len(),
                if unconstrained.is_empty() {
                    "no single parameter".to_string()
                } else {
                    unconstrained.join(", ")
                }
            )
        };
        note.push_str(
            "; the σ's take the blocks as independent and box A's model as exact: B's angles are relative to A's frame, so A's own errors add to them",
        );
        if let Some(noise) = noise_note {
            note.push_str("; ");
            note.push_str(noise);
        }
        RelativeCalibrationReport {
            gyro_box: "B".into(),
            reference: "A".into(),
            misalignment_rad: fit.fitted.misalignment_rad,
            rotation_rad: fit.fitted.rotation_rad,
            misalignment_sigma_rad: [Param::Theta1, Param::Theta2, Param::Phi2].map(sigma_of),
            rotation_sigma_rad: [Param::R1, Param::R2, Param::R3].map(sigma_of),
            gains: fit.fitted.gains,
            readout_lag_s: fit.fitted.readout_lag_s,
            parameters,
            correlation,
            directions,
            unconstrained,
            residual_rms_rad_s: fit.residual_rms_rad_s,
            expected_rms_rad_s: fit.expected_rms_rad_s,
            reduced_chi2: u.reduced_chi2,
            blocks: fit.blocks,
            block_s: settings.block_s,
            windows: fit.windows,
            window_s: settings.window_s,
            data_span_s: fit.data_span_s,
            lag_searched_s: fit.lag_search.map(|(range, _)| range),
            lag_evaluations: fit.lag_search.map(|(_, n)| n),
            iterations: fit.iterations,
            termination: fit.termination.name().into(),
            converged: fit.termination.converged(),
            note,
            read_s,
            fit_s,
        }
    }
}
