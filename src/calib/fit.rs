//! The calibration: the closed-form first guess, Levenberg–Marquardt on the metric in
//! coordinates scaled by the prior σ's, and the uncertainties at the solution.
//!
//! The fit works in `z = (p − p₀)/σ_prior` (p₀: the given value — the `instrument`
//! record's, or a config's over it, zero when neither says — for the angles, gains and lag;
//! the rotation as a small rotation applied to the first guess, see `Coordinates`, its prior
//! on the rotation `R·R₀ᵀ` between the fitted and the given R, so that a box mounted at 90°
//! or 180° is refined about its mount), within `|z| ≤ bound_sigmas`, and minimises
//! `Σ νᵀS⁻¹ν + w·|(p − p₀)/σ|²`: the metric ([`super::problem`]) plus the prior, which holds the
//! directions the motion does not excite ([`super::uncertainty`]) and is negligible in
//! the others. Each evaluation is one forward and one backward pass per run, which give
//! the residuals and their Jacobian together ([`super::sensitivity`]).

use nalgebra::{DMatrix, DVector, Matrix3, Rotation3, SymmetricEigen, Vector3};

use super::config::{CalibConfig, FirstGuessKind};
use super::error::CalibError;
use super::first_guess::{fit_rotation, rotation_pairs};
use super::lm::{self, Damping, Iteration, Linearisation, LmSettings, Termination};
use super::params::{ALL_PARAMS, BoxParams, Param, rotation_angles_of};
use super::problem::{Evaluation, NoiseModel, Problem, Window};
use super::uncertainty::{Thresholds, Uncertainty, analyse};
use crate::filter::FilterConfig;
use crate::model::gyro::{MisalignmentAngles, RotationAngles, box_from_gyro, camera_from_box};
use crate::model::kinematics::{exp_so3, log_so3};

/// The motion's principal axis in the camera frame.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct MotionAxis {
    /// Unit vector, camera frame (largest component positive).
    pub axis: Vector3<f64>,
    /// Share of `Σ|ω|²·dt` about that axis (1: all motion about one axis).
    pub fraction: f64,
}

/// What a calibration found.
#[derive(Clone, Debug, PartialEq)]
pub struct Calibration {
    /// The parameters fitted, in the order of the σ's and correlations.
    pub params: Vec<Param>,
    /// The model at the solution (the parameters not fitted as given).
    pub fitted: BoxParams,
    /// Where the fit started.
    pub first_guess: BoxParams,
    /// Intervals the closed-form guess used (0 when it was not used).
    pub first_guess_pairs: usize,
    /// Its RMS misfit `|a − R·b|`, rad.
    pub first_guess_residual_rms_rad: f64,
    /// σ's and correlations of `params`; the directions are in the coordinates named by
    /// [`Calibration::direction_names`] ([`Calibration::offset_to`]).
    pub uncertainty: Uncertainty,
    /// The prior σ of each parameter fitted.
    pub prior_sigma: Vec<f64>,
    /// Levenberg–Marquardt iterations (each one evaluation, i.e. one pass).
    pub iterations: u32,
    /// Why it stopped.
    pub termination: Termination,
    /// `Σ νᵀS⁻¹ν` at the solution.
    pub cost: f64,
    /// The prior term at the solution.
    pub prior_cost: f64,
    /// `Σ νᵀS⁻¹ν` at the first guess.
    pub cost_first_guess: f64,
    /// Innovations in the cost: forward, backward.
    pub innovations: (usize, usize),
    /// Solutions within the data used.
    pub solutions: usize,
    /// Seconds of gyro data used.
    pub data_span_s: f64,
    /// The motion's principal axis (with the fitted model).
    pub motion: MotionAxis,
    /// The effective orientation error the σ's predict for this flight's own motion,
    /// `√(Σ_ij Cov_ij·tr(A_i·M·A_jᵀ)/tr M)` with `A_i = ∂Cs/∂p_i·Cs⁻¹`, `M = Σω·ωᵀ·dt` and the
    /// posterior covariance (data, prior, held parameters): what the pointing feels of
    /// the angles' uncertainty, unseen directions included.
    pub predicted_orientation_error_rad: f64,
    /// Every iteration.
    pub history: Vec<Iteration>,
    /// The rotation angles' prior σ (the unit of the rotation coordinates).
    pub rotation_prior_sigma_rad: f64,
}

impl Calibration {
    /// Names of the coordinates the directions are given in: the parameters, but for
    /// the rotation a camera-frame rotation vector about the fitted R (`rot_x`, `rot_y`,
    /// `rot_z`, in units of the rotation prior σ), in which a rotation about the motion's
    /// axis is one direction.
    pub fn direction_names(&self) -> Vec<&'static str> {
        self.params
            .iter()
            .map(|p| match p {
                Param::R1 => "rot_x",
                Param::R2 => "rot_y",
                Param::R3 => "rot_z",
                other => other.name(),
            })
            .collect()
    }

    /// `other − fitted` in the directions' coordinates, prior-scaled: the misalignments,
    /// gains and lag as differences over their prior σ, the rotation as
    /// `log(R_other·R_fittedᵀ)` over the rotation prior σ. Project it on a direction to
    /// compare a known truth with that direction's σ.
    pub fn offset_to(&self, other: &BoxParams) -> DVector<f64> {
        let r_fit = camera_from_box(&RotationAngles::from_array(self.fitted.rotation_rad));
        let r_other = camera_from_box(&RotationAngles::from_array(other.rotation_rad));
        let rotation = log_so3(&(r_other * r_fit.inverse())) / self.rotation_prior_sigma_rad;
        DVector::from_iterator(
            self.params.len(),
            self.params.iter().enumerate().map(|(i, &p)| match p {
                Param::R1 => rotation.x,
                Param::R2 => rotation.y,
                Param::R3 => rotation.z,
                _ => (other.get(p) - self.fitted.get(p)) / self.prior_sigma[i],
            }),
        )
    }
}

/// The prior's centre and σ of one parameter.
fn prior(param: Param, given: &BoxParams, config: &CalibConfig) -> (f64, f64) {
    match param {
        Param::Theta1 | Param::Theta2 | Param::Phi2 => {
            (given.get(param), config.misalignment_prior_sigma_rad)
        }
        // The centre of the rotation's prior is the given R as a whole (`Coordinates`).
        Param::R1 | Param::R2 | Param::R3 => (given.get(param), config.rotation_prior_sigma_rad),
        Param::Gain(_) => (given.get(param), config.gain_prior_sigma),
        Param::ReadoutLag => (given.get(param), config.readout_lag_prior_sigma_s),
    }
}

/// The fit's coordinates `z`: the misalignments, gains and lag as `(p − p₀)/σ`; the
/// rotation as a camera-frame rotation vector δ applied to the first guess,
/// `R = exp([δ]×)·R_ref`, in units of the rotation prior σ. A rotation about the motion's
/// axis — the direction one-axis motion leaves unseen — is then a straight line for the
/// fit, where in Euler angles it is a curve that Levenberg–Marquardt could only creep
/// along.
struct Coordinates<'a> {
    params: &'a [Param],
    centre: &'a [f64],
    sigma: &'a [f64],
    given: &'a BoxParams,
    reference: Rotation3<f64>,
    /// `R₀ᵀ`, the given rotation's inverse: the prior is on `R·R₀ᵀ`.
    prior_centre_inverse: Rotation3<f64>,
    rotation_sigma_rad: f64,
}

impl Coordinates<'_> {
    fn delta(&self, z: &DVector<f64>) -> Vector3<f64> {
        Vector3::new(z[3], z[4], z[5]) * self.rotation_sigma_rad
    }

    /// The rotation angles of `exp([δ]×)·R_ref`.
    fn euler(&self, delta: &Vector3<f64>) -> [f64; 3] {
        rotation_angles_of((exp_so3(delta) * self.reference).matrix())
    }

    /// The rotation angles of the prior's residual rotation `exp([δ]×)·R_ref·R₀ᵀ` (the
    /// angles themselves when `R₀` is the identity, to the bit).
    fn prior_euler(&self, delta: &Vector3<f64>) -> [f64; 3] {
        rotation_angles_of((exp_so3(delta) * self.reference * self.prior_centre_inverse).matrix())
    }

    /// `∂(r1, r2, r3)/∂δ` by central differences (a few matrix products).
    fn euler_per_delta(&self, z: &DVector<f64>) -> Matrix3<f64> {
        self.per_delta(z, |delta| self.euler(delta))
    }

    /// The same for the prior's residual rotation ([`Coordinates::prior_euler`]).
    fn prior_euler_per_delta(&self, z: &DVector<f64>) -> Matrix3<f64> {
        self.per_delta(z, |delta| self.prior_euler(delta))
    }

    fn per_delta(
        &self,
        z: &DVector<f64>,
        angles: impl Fn(&Vector3<f64>) -> [f64; 3],
    ) -> Matrix3<f64> {
        let delta = self.delta(z);
        let h = 1e-6;
        let mut out = Matrix3::zeros();
        for c in 0..3 {
            let mut step = Vector3::zeros();
            step[c] = h;
            let (plus, minus) = (angles(&(delta + step)), angles(&(delta - step)));
            for e in 0..3 {
                out[(e, c)] = (plus[e] - minus[e]) / (2.0 * h);
            }
        }
        out
    }

    fn box_params(&self, z: &DVector<f64>) -> BoxParams {
        let mut p = *self.given;
        for (i, &q) in self.params.iter().enumerate() {
            if !q.is_angle() || i < 3 {
                p.set(q, self.centre[i] + self.sigma[i] * z[i]);
            }
        }
        p.rotation_rad = self.euler(&self.delta(z));
        p
    }

    /// The prior's residuals before the weight: `(p − p₀)/σ`, for the rotation the Euler
    /// angles of `R·R₀ᵀ` over σ (with `R₀` the identity: the Euler angles of R).
    fn prior_z(&self, z: &DVector<f64>) -> DVector<f64> {
        let p = self.box_params(z);
        let rotation = self.prior_euler(&self.delta(z));
        DVector::from_iterator(
            self.params.len(),
            self.params.iter().enumerate().map(|(i, &q)| {
                if (3..6).contains(&i) {
                    rotation[i - 3] / self.sigma[i]
                } else {
                    (p.get(q) - self.centre[i]) / self.sigma[i]
                }
            }),
        )
    }

    /// `z` of a start whose rotation is the reference (δ = 0).
    fn start(&self, start: &BoxParams) -> DVector<f64> {
        DVector::from_iterator(
            self.params.len(),
            self.params.iter().enumerate().map(|(i, &q)| {
                if (3..6).contains(&i) {
                    0.0
                } else {
                    (start.get(q) - self.centre[i]) / self.sigma[i]
                }
            }),
        )
    }

    /// `∂r/∂z` of the innovations, from their derivatives by the parameters: `σ`-scaled,
    /// and for the rotation `∂r/∂(r1, r2, r3) · ∂(r1, r2, r3)/∂δ · σ_r`.
    fn data_jacobian(
        &self,
        evaluation: &Evaluation,
        euler_per_delta: &Matrix3<f64>,
    ) -> DMatrix<f64> {
        DMatrix::from_fn(3 * evaluation.rows.len(), self.params.len(), |r, c| {
            let row = &evaluation.rows[r / 3].jacobian;
            if (3..6).contains(&c) {
                (0..3)
                    .map(|e| row[(r % 3, 3 + e)] * euler_per_delta[(e, c - 3)])
                    .sum::<f64>()
                    * self.rotation_sigma_rad
            } else {
                row[(r % 3, self.params[c].index())] * self.sigma[c]
            }
        })
    }

    /// The residuals and Jacobian the fit sees at `z`: the innovations, then the prior
    /// `√w·(p − p₀)/σ` (its rotation part through the Euler angles of `R(δ)`).
    fn linearise(&self, evaluation: &Evaluation, z: &DVector<f64>, weight: f64) -> Linearisation {
        let n = self.params.len();
        let m = 3 * evaluation.rows.len();
        let euler_per_delta = self.euler_per_delta(z);
        let prior_per_delta = self.prior_euler_per_delta(z);
        let mut residuals = DVector::zeros(m + n);
        let mut jacobian = DMatrix::zeros(m + n, n);
        for (i, row) in evaluation.rows.iter().enumerate() {
            residuals
                .fixed_rows_mut::<3>(3 * i)
                .copy_from(&row.residual);
        }
        jacobian
            .view_mut((0, 0), (m, n))
            .copy_from(&self.data_jacobian(evaluation, &euler_per_delta));
        let prior_z = self.prior_z(z);
        for c in 0..n {
            residuals[m + c] = weight * prior_z[c];
            if (3..6).contains(&c) {
                for d in 0..3 {
                    jacobian[(m + c, 3 + d)] = weight * prior_per_delta[(c - 3, d)];
                }
            } else {
                jacobian[(m + c, c)] = weight;
            }
        }
        Linearisation {
            residuals,
            jacobian,
        }
    }
}

/// Calibrates the gyro model on `windows` of the flight, starting from `given` (its
/// angles are the start when `first_guess` is `config`; its gains and lag are the
/// prior's centre, and are kept unless fitted).
pub fn calibrate(
    windows: &[Window],
    given: &BoxParams,
    noise: NoiseModel,
    config: &CalibConfig,
    filter: &FilterConfig,
) -> Result<Calibration, CalibError> {
    config.validate()?;
    let params = Param::set(config.fit_gains, config.fit_readout_lag);
    let n = params.len();
    // Every column, also of the parameters held: their σ enters the uncertainties.
    let problem = Problem::new(windows, noise, filter, config.warmup_s, ALL_PARAMS)?;
    let (centre, sigma): (Vec<f64>, Vec<f64>) =
        params.iter().map(|&p| prior(p, given, config)).unzip();
    let bound = config.bound_sigmas;

    // Where to start: the closed form, within the bounds about the given R (each angle of
    // `R·R₀ᵀ` clamped to ±bound·σ), or the given R.
    let mut start = *given;
    let given_rotation = camera_from_box(&RotationAngles::from_array(given.rotation_rad));
    let (mut pairs_used, mut guess_rms_rad) = (0, 0.0);
    if config.first_guess == FirstGuessKind::ClosedForm
        && let Some((rotation, rms)) = closed_form_rotation(&problem, given, config)
    {
        let limit = bound * config.rotation_prior_sigma_rad;
        start.rotation_rad = if given.rotation_rad == [0.0; 3] {
            rotation.0.map(|r| r.clamp(-limit, limit))
        } else {
            let found = camera_from_box(&RotationAngles::from_array(rotation.0));
            let offset = rotation_angles_of((found * given_rotation.inverse()).matrix())
                .map(|r| r.clamp(-limit, limit));
            rotation_angles_of(
                (camera_from_box(&RotationAngles::from_array(offset)) * given_rotation).matrix(),
            )
        };
        pairs_used = rotation.1;
        guess_rms_rad = rms;
    }
    let coordinates = Coordinates {
        params: &params,
        centre: &centre,
        sigma: &sigma,
        given,
        reference: camera_from_box(&RotationAngles::from_array(start.rotation_rad)),
        prior_centre_inverse: given_rotation.inverse(),
        rotation_sigma_rad: config.rotation_prior_sigma_rad,
    };
    let weight = config.prior_weight.sqrt();
    let mut log: Vec<(DVector<f64>, Evaluation)> = Vec::new();
    let evaluate = |z: &DVector<f64>| -> Result<Linearisation, CalibError> {
        let evaluation = problem.evaluate(&coordinates.box_params(z))?;
        let m = 3 * evaluation.rows.len();
        if m < 2 * n {
            return Err(CalibError::TooFewResiduals {
                residuals: m,
                params: n,
                warmup_s: config.warmup_s,
            });
        }
        let linearisation = coordinates.linearise(&evaluation, z, weight);
        log.push((z.clone(), evaluation));
        Ok(linearisation)
    };
    let settings = LmSettings {
        damping: Damping::Identity,
        // Prior units: a damping of the prior's own size for the first step.
        initial_damping: 0.3,
        max_iterations: config.max_iterations,
        cost_tolerance: config.cost_tolerance,
        step_tolerance: 1e-9,
        ..LmSettings::default()
    };
    let lo = DVector::from_element(n, -bound);
    let hi = DVector::from_element(n, bound);
    let z0 = coordinates.start(&start);
    let outcome = lm::minimise(&z0, &lo, &hi, &settings, evaluate)?;
    let cost_first_guess = log.first().map_or(f64::NAN, |e| e.1.cost);
    let fitted = coordinates.box_params(&outcome.x);
    let Some((_, at_solution)) = log.iter().rev().find(|e| e.0 == outcome.x) else {
        return Err(CalibError::SingularModel {
            what: "the solution (no evaluation recorded there)".into(),
        });
    };
    let (cost, forward, backward) = (at_solution.cost, at_solution.forward, at_solution.backward);
    // The analysis, in the fit's coordinates re-anchored at the solution (δ = 0 at the
    // fitted R), reported in the Euler angles through T = ∂(r1, r2, r3)/∂δ.
    let anchored = Coordinates {
        reference: camera_from_box(&RotationAngles::from_array(fitted.rotation_rad)),
        ..coordinates
    };
    let euler_per_delta = anchored.euler_per_delta(&anchored.start(&fitted));
    let data_jacobian = anchored.data_jacobian(at_solution, &euler_per_delta);
    let held: Vec<Param> = Param::set(true, true)
        .into_iter()
        .filter(|p| !params.contains(p))
        .collect();
    let consider = DMatrix::from_fn(3 * at_solution.rows.len(), held.len(), |r, c| {
        let (_, sigma_held) = prior(held[c], given, config);
        at_solution.rows[r / 3].jacobian[(r % 3, held[c].index())] * sigma_held
    });
    let mut report = DMatrix::identity(n, n);
    report.view_mut((3, 3), (3, 3)).copy_from(&euler_per_delta);
    let uncertainty = analyse(
        &data_jacobian,
        &consider,
        cost,
        &report,
        &params,
        &sigma,
        &Thresholds {
            constrained_sigma_rad: config.constrained_sigma_rad,
            constrained_fraction: config.constrained_fraction,
            prior_weight: config.prior_weight,
        },
    );
    let moment = problem.rate_moment(&fitted)?;
    let motion = motion_axis(&moment);
    let predicted_orientation_error_rad =
        predicted_orientation_error(&fitted, &params, &uncertainty, &moment);
    Ok(Calibration {
        rotation_prior_sigma_rad: config.rotation_prior_sigma_rad,
        params,
        fitted,
        first_guess: start,
        first_guess_pairs: pairs_used,
        first_guess_residual_rms_rad: guess_rms_rad,
        uncertainty,
        prior_sigma: sigma,
        iterations: outcome.iterations,
        termination: outcome.termination,
        cost,
        prior_cost: outcome.cost - cost,
        cost_first_guess,
        innovations: (forward, backward),
        solutions: problem.solutions(),
        data_span_s: problem.data_span_s(),
        motion,
        predicted_orientation_error_rad,
        history: outcome.history,
    })
}

/// `([r1, r2, r3], pairs)` and the RMS misfit from Wahba's problem, the box frame taken
/// with the given misalignments and gains.
fn closed_form_rotation(
    problem: &Problem,
    given: &BoxParams,
    config: &CalibConfig,
) -> Option<(([f64; 3], usize), f64)> {
    let bias_prior_sigma_rad_s = problem.filter_config().initial_bias_sigma_rad_s;
    let o = box_from_gyro(&MisalignmentAngles::from_array(given.misalignment_rad))?;
    let inverse_gains = Matrix3::from_diagonal(&Vector3::from(given.gains.map(|k| 1.0 / k)));
    let box_from_gyro_scaled = o * inverse_gains;
    let lag_ns = (given.readout_lag_s * 1e9).round() as i64;
    let mut pairs = Vec::new();
    for (gyro, fixes, runs) in problem.windows() {
        pairs.extend(rotation_pairs(
            gyro,
            fixes,
            runs,
            &box_from_gyro_scaled,
            lag_ns,
        ));
    }
    let (rotation, rms) = fit_rotation(
        &pairs,
        &camera_from_box(&RotationAngles::from_array(given.rotation_rad)),
        config.first_guess_bias_block_s,
        config.rotation_prior_sigma_rad,
        bias_prior_sigma_rad_s,
        // The gyros' own white noise over ~40 s between solutions: the least misfit to
        // expect (4″/√s·√40 s ≈ 25″).
        1.2e-4,
    )?;
    Some(((rotation_angles_of(rotation.matrix()), pairs.len()), rms))
}

/// [`Calibration::predicted_orientation_error_rad`].
fn predicted_orientation_error(
    fitted: &BoxParams,
    params: &[Param],
    uncertainty: &Uncertainty,
    moment: &Matrix3<f64>,
) -> f64 {
    let (Some(derivatives), Some(inverse)) = (
        fitted.scaled_derivatives(),
        fitted
            .camera_from_gyro_scaled()
            .and_then(|c| c.try_inverse()),
    ) else {
        return f64::NAN;
    };
    let a: Vec<Matrix3<f64>> = params
        .iter()
        .map(|p| derivatives[p.index()] * inverse)
        .collect();
    let trace = moment.trace();
    if trace <= 0.0 {
        return f64::NAN;
    }
    let u = uncertainty;
    let mut variance = 0.0;
    for i in 0..params.len() {
        for j in 0..params.len() {
            let covariance = u.correlation[(i, j)] * u.posterior_sigma[i] * u.posterior_sigma[j];
            if covariance != 0.0 {
                variance += covariance * (a[i] * moment * a[j].transpose()).trace();
            }
        }
    }
    (variance.max(0.0) / trace).sqrt()
}

/// The principal axis of `Σ ω·ωᵀ·dt` and its share of the trace.
fn motion_axis(moment: &Matrix3<f64>) -> MotionAxis {
    let eigen = SymmetricEigen::new(*moment);
    let (mut best, mut value) = (0, f64::NEG_INFINITY);
    for k in 0..3 {
        if eigen.eigenvalues[k] > value {
            value = eigen.eigenvalues[k];
            best = k;
        }
    }
    let mut axis: Vector3<f64> = eigen.eigenvectors.column(best).into_owned();
    let largest = axis
        .iter()
        .copied()
        .fold(0.0f64, |a, c| if c.abs() > a.abs() { c } else { a });
    if largest < 0.0 {
        axis = -axis;
    }
    let trace = moment.trace();
    MotionAxis {
        axis,
        fraction: if trace > 0.0 { value / trace } else { 0.0 },
    }
}

/// The effective orientation error of a fitted `camera_from_gyro` against the true one,
/// `√(Σ|(C_fit·C_true⁻¹ − I)·ω|² / Σ|ω|²)` over true body rates ω (camera frame): what the
/// pointing feels of the angles' error on this motion. `None` if `truth` is singular.
pub fn orientation_error(
    fitted: &Matrix3<f64>,
    truth: &Matrix3<f64>,
    rates_rad_s: &[Vector3<f64>],
) -> Option<f64> {
    let error = fitted * truth.try_inverse()? - Matrix3::identity();
    let (mut num, mut den) = (0.0, 0.0);
    for omega in rates_rad_s {
        num += (error * omega).norm_squared();
        den += omega.norm_squared();
    }
    (den > 0.0).then(|| (num / den).sqrt())
}
