//! The filter's settings. The only serde type of the filter: the CLI reads it from the
//! run's configuration, unknown fields refused, every field defaulted.

use serde::{Deserialize, Serialize};

use super::error::FilterError;
use crate::model::units::arcsec_to_rad;

/// χ² of 3 degrees of freedom at 99.99 %.
pub const CHI2_3DOF_9999: f64 = 21.107_5;

/// Re-runs of one run's passes by the outlier consensus, at most.
pub const MAX_CONSENSUS_RERUNS: usize = 2;

/// How the forward and backward passes are combined at each sample.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Combination {
    /// The full state (angles and biases) by inverse covariance: the angle–bias
    /// correlations of each pass are used (recovers ~1.5″ on short spans, conventions §7).
    FullState,
    /// The three angles only, by inverse covariance (the paper's average).
    Angles,
}

/// The filter's configuration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FilterConfig {
    /// Innovation gate: a solution whose 3-dof χ² against the prediction exceeds this is
    /// rejected (and reported). `None` turns the gate off. Default 21.1 (99.99 %).
    pub gate_chi2: Option<f64>,
    /// After this many consecutive gate rejections a pass restarts from the next
    /// solution (its prediction, not the solutions, is then what is wrong: e.g. gyro
    /// angles not yet calibrated). `None`: never. Default 3.
    pub restart_after_rejections: Option<u32>,
    /// Consensus between the passes (see `reconstruct`): a solution rejected by a trusted
    /// prediction of one pass and accepted by no trusted prediction is left out and the
    /// run filtered again without it (at most [`MAX_CONSENSUS_RERUNS`] times). Catches the
    /// outliers a pass starts on, where it has no prediction to gate them. Needs the gate;
    /// default on.
    pub outlier_consensus: bool,
    /// A pass's prediction is trusted (its bias pinned) once it has used this many
    /// solutions since it (re)started, the starting one included. Default 2, at least 2
    /// (with 1 the prediction straight after a start, its bias unknown, would count).
    pub trusted_after_solutions: u32,
    /// …and while the σ of its prediction on the sky (Dec, cross-Dec, solution included)
    /// is at most this: a prediction across a gap that lost the angles (σ of thousands
    /// of ″) accepts anything and vouches for nothing. Default 300″.
    pub trusted_sigma_rad: f64,
    /// Prior σ of each gyro bias when a pass starts (6-state filter only). Default 30″/s.
    pub initial_bias_sigma_rad_s: f64,
    /// How the passes are combined. Default [`Combination::FullState`].
    pub combination: Combination,
    /// A gyro step longer than this is reported as a gap (and gets the gap process
    /// noise). Default 1 s.
    pub gap_limit_s: f64,
    /// A gyro step longer than this ends the run: both passes restart from the next
    /// solution on the far side. Default 60 s.
    pub hard_gap_limit_s: f64,
    /// σ of the rate error while a reading is held over a gap (the motion is unknown
    /// there); adds `(σ·dt)²` per axis to the angle noise of a step longer than
    /// `gap_limit_s`. A guess to set for the motion; default 0.01 rad/s.
    pub gap_rate_sigma_rad_s: f64,
    /// Unscented-transform spread α. Default 1.
    pub sigma_alpha: f64,
    /// Unscented-transform β (2 is optimal for Gaussians). Default 2.
    pub sigma_beta: f64,
    /// Unscented-transform κ. Default 0.
    pub sigma_kappa: f64,
    /// Every solution's σ's are multiplied by this before the filter uses them (a scale
    /// fitted by `--fit noise`, [`crate::calib::noise_fit`]). Default 1.
    pub solution_sigma_scale: f64,
    /// A bias bank's members with `τ` below this are "fast": the combination removes their
    /// stationary prior, which both passes hold ([`super::combine::combine_removing_prior`]).
    /// Default 300 s.
    pub bank_split_tau_s: f64,
    /// Core length of one segment of [`super::reconstruct_segmented`]. Default 3 h.
    pub segment_length_s: f64,
    /// Margin filtered on each side of a segment's core and then discarded; make it long
    /// against the bias timescale. Default 900 s.
    pub overlap_s: f64,
    /// Forward and backward pass estimates kept: `None` none, `Some(0)` every sample,
    /// `Some(x)` the first sample of every x seconds. Default `Some(0)`.
    pub pass_output_interval_s: Option<f64>,
    /// Bias estimates kept, as for the passes. Default `Some(1)`.
    pub bias_output_interval_s: Option<f64>,
}

impl Default for FilterConfig {
    fn default() -> Self {
        Self {
            gate_chi2: Some(CHI2_3DOF_9999),
            restart_after_rejections: Some(3),
            outlier_consensus: true,
            trusted_after_solutions: 2,
            trusted_sigma_rad: arcsec_to_rad(300.0),
            initial_bias_sigma_rad_s: arcsec_to_rad(30.0),
            combination: Combination::FullState,
            gap_limit_s: 1.0,
            hard_gap_limit_s: 60.0,
            gap_rate_sigma_rad_s: 0.01,
            sigma_alpha: 1.0,
            sigma_beta: 2.0,
            sigma_kappa: 0.0,
            solution_sigma_scale: 1.0,
            bank_split_tau_s: 300.0,
            segment_length_s: 10800.0,
            overlap_s: 900.0,
            pass_output_interval_s: Some(0.0),
            bias_output_interval_s: Some(1.0),
        }
    }
}

impl FilterConfig {
    /// Refuses settings the filter cannot run with, naming the field.
    pub fn validate(&self) -> Result<(), FilterError> {
        let invalid = |field, reason: &str| FilterError::InvalidSetting {
            what: "config",
            field,
            reason: reason.to_owned(),
        };
        let positive = |x: f64| x.is_finite() && x > 0.0;
        let non_negative = |x: f64| x.is_finite() && x >= 0.0;
        if let Some(gate) = self.gate_chi2
            && !positive(gate)
        {
            return Err(invalid(
                "gate_chi2",
                "must be finite and > 0 (or null: off)",
            ));
        }
        if !positive(self.solution_sigma_scale) {
            return Err(invalid("solution_sigma_scale", "must be finite and > 0"));
        }
        if !positive(self.bank_split_tau_s) {
            return Err(invalid("bank_split_tau_s", "must be finite and > 0"));
        }
        if self.trusted_after_solutions < 2 {
            return Err(invalid("trusted_after_solutions", "must be ≥ 2"));
        }
        if !positive(self.trusted_sigma_rad) {
            return Err(invalid("trusted_sigma_rad", "must be finite and > 0"));
        }
        if !positive(self.initial_bias_sigma_rad_s) {
            return Err(invalid(
                "initial_bias_sigma_rad_s",
                "must be finite and > 0",
            ));
        }
        if !positive(self.gap_limit_s) {
            return Err(invalid("gap_limit_s", "must be finite and > 0"));
        }
        if !(positive(self.hard_gap_limit_s) && self.hard_gap_limit_s >= self.gap_limit_s) {
            return Err(invalid(
                "hard_gap_limit_s",
                "must be finite and ≥ gap_limit_s",
            ));
        }
        if !non_negative(self.gap_rate_sigma_rad_s) {
            return Err(invalid("gap_rate_sigma_rad_s", "must be finite and ≥ 0"));
        }
        if !positive(self.sigma_alpha) {
            return Err(invalid("sigma_alpha", "must be finite and > 0"));
        }
        if !self.sigma_beta.is_finite() {
            return Err(invalid("sigma_beta", "must be finite"));
        }
        // n + λ = α²(n + κ) must be positive for both state sizes (n = 3 and 6).
        if !(self.sigma_kappa.is_finite() && 3.0 + self.sigma_kappa > 0.0) {
            return Err(invalid("sigma_kappa", "must be finite and > −3"));
        }
        if !positive(self.segment_length_s) {
            return Err(invalid("segment_length_s", "must be finite and > 0"));
        }
        if !non_negative(self.overlap_s) {
            return Err(invalid("overlap_s", "must be finite and ≥ 0"));
        }
        for (field, interval) in [
            ("pass_output_interval_s", self.pass_output_interval_s),
            ("bias_output_interval_s", self.bias_output_interval_s),
        ] {
            if let Some(x) = interval
                && !non_negative(x)
            {
                return Err(invalid(field, "must be finite and ≥ 0 (or null: none)"));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_fill_in_and_unknown_fields_are_refused() {
        let config: FilterConfig =
            serde_json::from_str(r#"{"gate_chi2": null, "combination": "angles"}"#)
                .expect("parses");
        assert_eq!(config.gate_chi2, None);
        assert_eq!(config.combination, Combination::Angles);
        assert_eq!(
            config.segment_length_s,
            FilterConfig::default().segment_length_s
        );
        assert!(serde_json::from_str::<FilterConfig>(r#"{"gate": 3.0}"#).is_err());
        let round_trip: FilterConfig =
            serde_json::from_str(&serde_json::to_string(&FilterConfig::default()).expect("writes"))
                .expect("parses");
        assert_eq!(round_trip, FilterConfig::default());
        assert!(FilterConfig::default().validate().is_ok());
        let bad = FilterConfig {
            hard_gap_limit_s: 0.5,
            ..FilterConfig::default()
        };
        let error = bad.validate().expect_err("refused");
        assert!(error.to_string().contains("hard_gap_limit_s"), "{error}");
    }
}
