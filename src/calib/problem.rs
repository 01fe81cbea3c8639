//! The calibration metric over a flight (paper §3, "Least squares optimizer"): every
//! star-camera solution minus the forward and the backward prediction before that
//! solution's update, whitened by the filter's own innovation covariance, so that the
//! cost is `Σ νᵀ·S⁻¹·ν` over both passes. The gate is off (at a poor guess every solution
//! would look like an outlier) and the passes never restart; the first `warmup_s` of each
//! forward pass and the last `warmup_s` of each backward pass are left out (the bias is
//! still settling there).
//!
//! The flight may be given as several windows (each filtered on its own, runs split at
//! hard gaps as the filter splits them); every window's forward and backward pass of
//! every run is one parallel task, and the rows come back in task order whatever the
//! number of threads.

use nalgebra::{Matrix3, Vector3};
use rayon::prelude::*;

use super::error::CalibError;
use super::params::{ALL_PARAMS, BoxParams};
use super::sensitivity::{Row, Run, SensitivityContext, runs};
use crate::filter::inputs::{validate_fix, validate_gyro, validate_model};
use crate::filter::pass::lagged_reading;
use crate::filter::ukf::StepModel;
use crate::filter::{
    BiasModel, FilterConfig, FilterError, GyroModel, GyroSample, Pass, StarCameraSolution,
};

/// One stretch of the flight: its gyro samples and the solutions within it.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Window {
    /// Gyro samples, strictly increasing in time.
    pub gyro: Vec<GyroSample>,
    /// Star-camera solutions (any order), in camera 0's frame.
    pub fixes: Vec<StarCameraSolution>,
}

/// What the fit does not vary: the noise model the filter runs with.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct NoiseModel {
    /// White-noise density of each gyro, rad/s/√Hz (the filter's
    /// [`crate::filter::GyroModel::white_noise_rad_s_per_sqrt_hz`]).
    pub white_noise_rad_s_per_sqrt_hz: Vector3<f64>,
    /// The bias model (3 or 6 states).
    pub bias_model: BiasModel,
}

/// The residuals of one evaluation.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Evaluation {
    /// The innovations in the cost, window by window, in time order.
    pub rows: Vec<Row>,
    /// `Σ |r|²` over them.
    pub cost: f64,
    /// How many are forward-pass innovations.
    pub forward: usize,
    /// How many are backward-pass innovations.
    pub backward: usize,
}

struct Prepared<'a> {
    gyro: &'a [GyroSample],
    fixes: Vec<StarCameraSolution>,
    runs: Vec<Run>,
}

/// The metric over a flight, for any parameters.
pub struct Problem<'a> {
    windows: Vec<Prepared<'a>>,
    noise: NoiseModel,
    filter: FilterConfig,
    warmup_s: f64,
    columns: usize,
}

impl<'a> Problem<'a> {
    /// Checks the data and prepares the runs. `filter`'s gate and restarts are turned
    /// off; `columns` is 6 (the angles) or 10 (angles, gains and lag).
    pub fn new(
        windows: &'a [Window],
        noise: NoiseModel,
        filter: &FilterConfig,
        warmup_s: f64,
        columns: usize,
    ) -> Result<Self, CalibError> {
        let filter = FilterConfig {
            gate_chi2: None,
            restart_after_rejections: None,
            ..filter.clone()
        };
        filter.validate()?;
        let mut prepared = Vec::with_capacity(windows.len());
        for window in windows {
            validate_gyro(&window.gyro)?;
            for fix in &window.fixes {
                validate_fix(fix)?;
            }
            let mut fixes = window.fixes.clone();
            fixes.sort_by_key(|f| (f.t, f.camera));
            let runs = runs(&window.gyro, &fixes, filter.hard_gap_limit_s);
            prepared.push(Prepared {
                gyro: &window.gyro,
                fixes,
                runs,
            });
        }
        Ok(Self {
            windows: prepared,
            noise,
            filter,
            warmup_s,
            columns: if columns > 6 { ALL_PARAMS } else { 6 },
        })
    }

    /// The filter's gyro model at these parameters.
    pub fn gyro_model(&self, params: &BoxParams) -> Result<GyroModel, CalibError> {
        let camera_from_gyro_scaled =
            params
                .camera_from_gyro_scaled()
                .ok_or_else(|| CalibError::SingularModel {
                    what: format!("{params:?}"),
                })?;
        let model = GyroModel {
            camera_from_gyro_scaled,
            readout_lag_s: params.readout_lag_s,
            white_noise_rad_s_per_sqrt_hz: self.noise.white_noise_rad_s_per_sqrt_hz,
            bias_model: self.noise.bias_model,
        };
        validate_model(&model)?;
        Ok(model)
    }

    /// The filter configuration the passes run with (gate and restarts off).
    pub fn filter_config(&self) -> &FilterConfig {
        &self.filter
    }

    /// The windows' gyro samples, sorted solutions and runs.
    pub fn windows(&self) -> impl Iterator<Item = (&[GyroSample], &[StarCameraSolution], &[Run])> {
        self.windows
            .iter()
            .map(|w| (w.gyro, w.fixes.as_slice(), w.runs.as_slice()))
    }

    /// Solutions within a run of gyro data, over all windows.
    pub fn solutions(&self) -> usize {
        self.windows
            .iter()
            .flat_map(|w| w.runs.iter().map(|r| r.fixes.len()))
            .sum()
    }

    /// Seconds of gyro data, over all windows.
    pub fn data_span_s(&self) -> f64 {
        self.windows
            .iter()
            .flat_map(|w| {
                w.runs.iter().map(|r| {
                    w.gyro[r.samples.end - 1]
                        .t
                        .seconds_since(w.gyro[r.samples.start].t)
                })
            })
            .sum()
    }

    /// The residuals and their Jacobian at `params`: one forward and one backward pass
    /// per run, in parallel.
    pub fn evaluate(&self, params: &BoxParams) -> Result<Evaluation, CalibError> {
        let mut model = self.gyro_model(params)?;
        model.bias_model = model.bias_model.for_calibration();
        let states = model.bias_model.states();
        let step_model = StepModel::new(&model, &self.filter, states);
        let scaled_derivatives =
            params
                .scaled_derivatives()
                .ok_or_else(|| CalibError::SingularModel {
                    what: format!("{params:?}"),
                })?;
        let lag_ns = (params.readout_lag_s * 1e9).round() as i64;
        let tasks: Vec<(usize, usize, Pass)> = self
            .windows
            .iter()
            .enumerate()
            .flat_map(|(w, window)| {
                (0..window.runs.len())
                    .flat_map(move |r| [(w, r, Pass::Forward), (w, r, Pass::Backward)])
            })
            .collect();
        let parts: Vec<Vec<Row>> = tasks
            .par_iter()
            .map(|&(w, r, pass)| {
                let window = &self.windows[w];
                let ctx = SensitivityContext {
                    gyro: window.gyro,
                    fixes: &window.fixes,
                    step_model,
                    initial_bias_sigma_rad_s: self.filter.initial_bias_sigma_rad_s,
                    lag_ns,
                    scaled_derivatives,
                };
                let run = &window.runs[r];
                let mut rows = run_pass(&ctx, run, pass, states, self.columns)?;
                let t_first = window.gyro[run.samples.start].t;
                let t_last = window.gyro[run.samples.end - 1].t;
                rows.retain(|row| match pass {
                    Pass::Forward => row.t.seconds_since(t_first) >= self.warmup_s,
                    Pass::Backward => t_last.seconds_since(row.t) >= self.warmup_s,
                });
                Ok(rows)
            })
            .collect::<Result<_, FilterError>>()?;
        let mut evaluation = Evaluation::default();
        for rows in parts {
            for row in rows {
                evaluation.cost += row.residual.norm_squared();
                match row.pass {
                    Pass::Forward => evaluation.forward += 1,
                    Pass::Backward => evaluation.backward += 1,
                }
                evaluation.rows.push(row);
            }
        }
        Ok(evaluation)
    }

    /// `Σ ω·ωᵀ·dt` of the camera-frame rates `Cs·g̃` over the data (bias left in: it is
    /// tiny against the motion), for the motion's principal axes.
    pub fn rate_moment(&self, params: &BoxParams) -> Result<Matrix3<f64>, CalibError> {
        let model = self.gyro_model(params)?;
        let lag_ns = (params.readout_lag_s * 1e9).round() as i64;
        let parts: Vec<Matrix3<f64>> = self
            .windows
            .par_iter()
            .map(|w| {
                let mut sum = Matrix3::zeros();
                for k in 0..w.gyro.len().saturating_sub(1) {
                    let dt_s = w.gyro[k + 1].t.seconds_since(w.gyro[k].t);
                    if dt_s > self.filter.gap_limit_s {
                        continue;
                    }
                    let omega = model.camera_from_gyro_scaled * lagged_reading(w.gyro, k, lag_ns);
                    sum += omega * omega.transpose() * dt_s;
                }
                sum
            })
            .collect();
        Ok(parts.into_iter().sum())
    }
}

fn run_pass(
    ctx: &SensitivityContext,
    run: &Run,
    pass: Pass,
    states: usize,
    columns: usize,
) -> Result<Vec<Row>, FilterError> {
    let (samples, fixes) = (run.samples.clone(), run.fixes.clone());
    let rows = match (pass, states, columns) {
        (Pass::Forward, 3, 6) => ctx.forward::<3, 6>(samples, fixes),
        (Pass::Forward, 3, _) => ctx.forward::<3, ALL_PARAMS>(samples, fixes),
        (Pass::Forward, _, 6) => ctx.forward::<6, 6>(samples, fixes),
        (Pass::Forward, _, _) => ctx.forward::<6, ALL_PARAMS>(samples, fixes),
        (Pass::Backward, 3, 6) => ctx.backward::<3, 6>(samples, fixes),
        (Pass::Backward, 3, _) => ctx.backward::<3, ALL_PARAMS>(samples, fixes),
        (Pass::Backward, _, 6) => ctx.backward::<6, 6>(samples, fixes),
        (Pass::Backward, _, _) => ctx.backward::<6, ALL_PARAMS>(samples, fixes),
    }?;
    Ok(rows)
}
