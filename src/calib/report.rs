//! What a calibration found, as a value: the `calibration` field of a `calibrate`
//! output (a reconstruction config) and, flattened, the `calibration` metadata record of
//! a reconstruction. Built from a [`Calibration`] by [`CalibrationReport::new`].

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::calib::{Calibration, Param};
use crate::io::metadata::{Record, format_array, format_f64, gyro_box_key};
use crate::io::topics::GyroBoxId;
use crate::model::time::Timestamp;

/// One parameter of the report.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ParameterReport {
    /// `theta1`, `theta2`, `phi2`, `r1`, `r2`, `r3`, `k1`…`k3`, `readout_lag`.
    pub name: String,
    /// The fitted value (rad for angles, 1 for gains, s for the lag).
    pub value: f64,
    /// 1σ from the data alone; `null` when the data do not constrain it.
    pub sigma: Option<f64>,
    /// 1σ from data and prior together.
    pub posterior_sigma: Option<f64>,
    /// The prior's 1σ.
    pub prior_sigma: f64,
    /// Whether the data constrain it.
    pub constrained: bool,
}

impl ParameterReport {
    /// The parameters of a fit: each one's value, data-only σ (`None` where the data do
    /// not constrain it), posterior σ and prior σ.
    pub fn list(
        params: &[super::params::Param],
        fitted: &super::params::BoxParams,
        u: &super::uncertainty::Uncertainty,
        prior_sigma: &[f64],
    ) -> Vec<ParameterReport> {
        params
            .iter()
            .enumerate()
            .map(|(i, p)| ParameterReport {
                name: p.name().into(),
                value: fitted.get(*p),
                sigma: if u.constrained[i] {
                    finite(u.sigma[i])
                } else {
                    None
                },
                posterior_sigma: finite(u.posterior_sigma[i]),
                prior_sigma: prior_sigma[i],
                constrained: u.constrained[i],
            })
            .collect()
    }
}

impl DirectionReport {
    /// The principal directions of an analysis, their components named by `names`.
    pub fn list<N: ToString>(
        names: &[N],
        directions: &[super::uncertainty::Direction],
    ) -> Vec<DirectionReport> {
        directions
            .iter()
            .map(|d| DirectionReport {
                components: names
                    .iter()
                    .map(|n| n.to_string())
                    .zip(d.vector.iter().copied())
                    .collect(),
                sigma_fraction_of_prior: finite(d.sigma_fraction_of_prior),
                constrained: d.constrained,
            })
            .collect()
    }
}

/// A principal direction of the data's information.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DirectionReport {
    /// Unit vector in prior-σ units, by coordinate: `theta1`, `theta2`, `phi2`; `rot_x`,
    /// `rot_y`, `rot_z` (a camera-frame rotation applied to the fitted R, in units of the
    /// rotation prior σ); `k1`…`k3`, `readout_lag`.
    pub components: BTreeMap<String, f64>,
    /// Data-only σ along it in units of the prior σ (`null`: not seen at all).
    pub sigma_fraction_of_prior: Option<f64>,
    /// Whether the data constrain it.
    pub constrained: bool,
}

/// One Levenberg–Marquardt iteration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct IterationReport {
    /// Cost (data and prior) at the trial point.
    pub cost: f64,
    /// μ.
    pub damping: f64,
    /// Whether the step was taken.
    pub accepted: bool,
}

/// The closed-form first guess.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FirstGuessReport {
    /// `closed_form` (Wahba) or `config`.
    pub method: String,
    /// `[r1, r2, r3]` it gave, rad.
    pub rotation_rad: [f64; 3],
    /// Intervals between solutions it used.
    pub intervals: usize,
    /// RMS misfit of the rotation vectors, rad.
    pub residual_rms_rad: f64,
}

/// What a calibration found: the `calibration` field of CALIB.json and, flattened, the
/// `calibration` metadata record. Unknown fields are accepted (a later version may add).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CalibrationReport {
    /// The box.
    pub gyro_box: String,
    /// `[θ1, θ2, φ2]`, rad.
    pub misalignment_rad: [f64; 3],
    /// `[r1, r2, r3]`, rad (R = Rz(r3)·Ry(r2)·Rx(r1)).
    pub rotation_rad: [f64; 3],
    /// Their 1σ from the data; `null` where the flight's motion does not constrain it.
    pub misalignment_sigma_rad: [Option<f64>; 3],
    /// As above for the rotation angles.
    pub rotation_sigma_rad: [Option<f64>; 3],
    /// Every parameter fitted (angles, and gains and lag when asked), in the order of
    /// `correlation`.
    pub parameters: Vec<ParameterReport>,
    /// Correlations (data and prior), rows and columns in `parameters` order.
    pub correlation: Vec<Vec<Option<f64>>>,
    /// Principal directions, best constrained first.
    pub directions: Vec<DirectionReport>,
    /// Names of the parameters the data do not constrain.
    pub unconstrained: Vec<String>,
    /// The motion's principal axis in the camera frame, and its share of `Σ|ω|²`.
    pub motion_axis_camera: [f64; 3],
    /// Share of `Σ|ω|²·dt` about that axis.
    pub motion_axis_fraction: f64,
    /// The effective orientation error (rms `|δC·C⁻¹·ω|/|ω|` over this flight's motion) the
    /// uncertainties predict, unseen directions included: whether they matter here.
    pub predicted_orientation_error_rad: Option<f64>,
    /// What the numbers mean for this flight, in words.
    pub note: String,
    /// Levenberg–Marquardt iterations (one filter pass each).
    pub iterations: u32,
    /// Why it stopped: `cost_converged`, `step_converged`, `gradient_converged`,
    /// `max_iterations`, `no_progress`.
    pub termination: String,
    /// Whether it reached a minimum.
    pub converged: bool,
    /// `Σ νᵀS⁻¹ν` over the innovations used, at the solution.
    pub cost: f64,
    /// The prior term there.
    pub prior_cost: f64,
    /// `Σ νᵀS⁻¹ν` at the first guess.
    pub cost_first_guess: f64,
    /// `cost / (3·innovations − parameters)`.
    pub reduced_chi2: f64,
    /// Forward-pass innovations in the cost.
    pub innovations_forward: usize,
    /// Backward-pass innovations in the cost.
    pub innovations_backward: usize,
    /// Solutions within the data used.
    pub solutions: usize,
    /// Seconds of gyro data used.
    pub data_span_s: f64,
    /// The windows of the flight used, UTC `[start, end]`.
    pub windows: Vec<[String; 2]>,
    /// Where the fit started.
    pub first_guess: FirstGuessReport,
    /// Every iteration: the cost (data and prior) at the trial point, the damping μ,
    /// whether the step was taken.
    pub history: Vec<IterationReport>,
    /// Seconds reading the log.
    pub read_s: f64,
    /// Seconds fitting.
    pub fit_s: f64,
    /// With `--fit noise`: the filter's noise model from the flight ([`super::noise_fit`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise: Option<super::noise_fit::NoiseFitReport>,
}

fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

fn option_array(values: &[Option<f64>]) -> String {
    let items: Vec<String> = values
        .iter()
        .map(|v| v.map_or_else(|| "null".to_string(), format_f64))
        .collect();
    format!("[{}]", items.join(", "))
}

impl CalibrationReport {
    /// The report of a fit.
    pub fn new(
        gyro_box: GyroBoxId,
        calibration: &Calibration,
        windows: &[(Timestamp, Timestamp)],
        first_guess_method: &str,
        read_s: f64,
        fit_s: f64,
    ) -> Self {
        let u = &calibration.uncertainty;
        let names: Vec<String> = calibration.params.iter().map(|p| p.name().into()).collect();
        let parameters = ParameterReport::list(
            &calibration.params,
            &calibration.fitted,
            u,
            &calibration.prior_sigma,
        );
        let sigma_of = |param: Param| {
            calibration
                .params
                .iter()
                .position(|p| *p == param)
                .and_then(|i| parameters[i].sigma)
        };
        let correlation = (0..names.len())
            .map(|i| {
                (0..names.len())
                    .map(|j| finite(u.correlation[(i, j)]))
                    .collect()
            })
            .collect();
        let direction_names = calibration.direction_names();
        let directions = DirectionReport::list(&direction_names, &u.directions);
        let unconstrained: Vec<String> = parameters
            .iter()
            .filter(|p| !p.constrained)
            .map(|p| p.name.clone())
            .collect();
        let axis = calibration.motion.axis;
        let unseen = u.directions.iter().filter(|d| !d.constrained).count();
        let predicted = calibration.predicted_orientation_error_rad;
        let consequence = if predicted <= 1e-3 {
            format!(
                "the uncertainties predict an effective orientation error of {predicted:.1e} rad on this \
                 flight's motion: harmless to its pointing"
            )
        } else {
            format!(
                "the uncertainties predict an effective orientation error of {predicted:.1e} rad on this \
                 flight's motion: NOT harmless — too few solutions, or too little turning between them, \
                 to hold the angles (use more of the flight, or motion about more axes)"
            )
        };
        let note = if unseen == 0 {
            format!(
                "every direction of the parameter space is constrained by this flight's motion; {consequence}"
            )
        } else {
            format!(
                "{:.2} % of the motion (Σ|ω|²) is about the camera axis ({:.3}, {:.3}, {:.3}): \
                 {unseen} of {} directions of the parameter space are not constrained by the data \
                 (with one-axis motion: rotations about that axis, and misalignments that only tilt \
                 the rates across it); {} have no σ (null) and stay where the prior holds them, not \
                 measured; {consequence}",
                100.0 * calibration.motion.fraction,
                axis.x,
                axis.y,
                axis.z,
                u.directions.len(),
                if unconstrained.is_empty() {
                    "no single parameter".to_string()
                } else {
                    unconstrained.join(", ")
                },
            )
        };
        CalibrationReport {
            gyro_box: gyro_box.letter().into(),
            misalignment_rad: calibration.fitted.misalignment_rad,
            rotation_rad: calibration.fitted.rotation_rad,
            misalignment_sigma_rad: [Param::Theta1, Param::Theta2, Param::Phi2].map(sigma_of),
            rotation_sigma_rad: [Param::R1, Param::R2, Param::R3].map(sigma_of),
            parameters,
            correlation,
            directions,
            unconstrained,
            motion_axis_camera: [axis.x, axis.y, axis.z],
            motion_axis_fraction: calibration.motion.fraction,
            predicted_orientation_error_rad: finite(predicted),
            note,
            iterations: calibration.iterations,
            termination: calibration.termination.name().into(),
            converged: calibration.termination.converged(),
            cost: calibration.cost,
            prior_cost: calibration.prior_cost,
            cost_first_guess: calibration.cost_first_guess,
            reduced_chi2: calibration.uncertainty.reduced_chi2,
            innovations_forward: calibration.innovations.0,
            innovations_backward: calibration.innovations.1,
            solutions: calibration.solutions,
            data_span_s: calibration.data_span_s,
            windows: windows
                .iter()
                .map(|(a, b)| [a.to_string(), b.to_string()])
                .collect(),
            first_guess: FirstGuessReport {
                method: first_guess_method.into(),
                rotation_rad: calibration.first_guess.rotation_rad,
                intervals: calibration.first_guess_pairs,
                residual_rms_rad: calibration.first_guess_residual_rms_rad,
            },
            history: calibration
                .history
                .iter()
                .map(|h| IterationReport {
                    cost: h.cost,
                    damping: h.damping,
                    accepted: h.accepted,
                })
                .collect(),
            read_s,
            fit_s,
            noise: None,
        }
    }

    fn parameter(&self, name: &str) -> Option<&ParameterReport> {
        self.parameters.iter().find(|p| p.name == name)
    }

    /// The `calibration` metadata record (conventions §4): the values with `…_sigma_…`
    /// beside each (JSON `null` where not constrained), `iterations`, `cost` and the rest
    /// of the report.
    pub fn record(&self) -> Record {
        let id = if self.gyro_box == "B" {
            GyroBoxId::B
        } else {
            GyroBoxId::A
        };
        let key = |q: &str| gyro_box_key(id, q);
        let mut r = Record::new();
        r.insert(
            key("misalignment_rad"),
            format_array(&self.misalignment_rad),
        );
        r.insert(key("rotation_rad"), format_array(&self.rotation_rad));
        r.insert(
            key("misalignment_sigma_rad"),
            option_array(&self.misalignment_sigma_rad),
        );
        r.insert(
            key("rotation_sigma_rad"),
            option_array(&self.rotation_sigma_rad),
        );
        let gains: Vec<&ParameterReport> = ["k1", "k2", "k3"]
            .iter()
            .filter_map(|n| self.parameter(n))
            .collect();
        if gains.len() == 3 {
            let values: Vec<f64> = gains.iter().map(|p| p.value).collect();
            let sigmas: Vec<Option<f64>> = gains.iter().map(|p| p.sigma).collect();
            r.insert(key("gains"), format_array(&values));
            r.insert(key("gains_sigma"), option_array(&sigmas));
        }
        if let Some(lag) = self.parameter("readout_lag") {
            r.insert(key("readout_lag_s"), format_f64(lag.value));
            r.insert(
                key("readout_lag_sigma_s"),
                lag.sigma.map_or_else(|| "null".into(), format_f64),
            );
        }
        r.insert(key("unconstrained"), json(&self.unconstrained));
        r.insert("iterations".into(), self.iterations.to_string());
        r.insert("cost".into(), format_f64(self.cost));
        r.insert("prior_cost".into(), format_f64(self.prior_cost));
        r.insert("cost_first_guess".into(), format_f64(self.cost_first_guess));
        r.insert("reduced_chi2".into(), format_f64(self.reduced_chi2));
        r.insert("termination".into(), self.termination.clone());
        r.insert(
            "innovations".into(),
            (self.innovations_forward + self.innovations_backward).to_string(),
        );
        r.insert("solutions".into(), self.solutions.to_string());
        r.insert("data_span_s".into(), format_f64(self.data_span_s));
        r.insert(
            "motion_axis_camera".into(),
            format_array(&self.motion_axis_camera),
        );
        r.insert(
            "motion_axis_fraction".into(),
            format_f64(self.motion_axis_fraction),
        );
        if let Some(predicted) = self.predicted_orientation_error_rad {
            r.insert(
                "predicted_orientation_error_rad".into(),
                format_f64(predicted),
            );
        }
        r.insert("parameters".into(), json(&self.parameters));
        r.insert("correlation".into(), json(&self.correlation));
        r.insert("directions".into(), json(&self.directions));
        r.insert("first_guess".into(), json(&self.first_guess));
        r.insert("windows".into(), json(&self.windows));
        r.insert("note".into(), self.note.clone());
        if let Some(noise) = &self.noise {
            for p in &noise.parameters {
                let name = if p.name == "solution_sigma_scale" {
                    "solution_sigma_scale".to_string()
                } else {
                    key(&p.name)
                };
                r.insert(name.clone(), format_f64(p.value));
                r.insert(
                    format!("{name}_sigma"),
                    p.sigma.map_or_else(|| "null".into(), format_f64),
                );
            }
            r.insert("noise_fit".into(), json(noise));
        }
        r
    }
}

/// A value as JSON text for a metadata record.
fn json<T: Serialize>(value: &T) -> String {
    serde_json::to_string(value).unwrap_or_else(|_| "null".into())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unconstrained_sigmas_are_null_in_the_record() {
        assert_eq!(
            option_array(&[Some(1e-5), None, Some(0.25)]),
            "[0.00001, null, 0.25]"
        );
        let parsed: Vec<Option<f64>> =
            serde_json::from_str(&option_array(&[Some(1e-5), None])).expect("JSON");
        assert_eq!(parsed, vec![Some(1e-5), None]);
    }
}
