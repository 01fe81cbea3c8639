//! The filter's forward and backward passes, each carrying the sensitivity of its state
//! to the gyro-model parameters, so that one pass gives both the residuals of the
//! calibration metric and their Jacobian (one pass per iteration, not one per parameter).
//!
//! The passes are those of [`crate::filter::pass`] step for step — the same
//! [`UkfState::predict`] and [`UkfState::update`] in the same order, split at the same
//! solutions — with the gate off (the metric at a poor guess would look like outliers
//! everywhere), so the innovations are the filter's own (tested against
//! [`crate::filter::reconstruct()`]). Alongside the mean `x` each pass carries
//! `Σ = ∂x/∂p` (`N` states × `P` parameters):
//!
//! ```text
//! step:    φ = Cs·(g̃ − b)·dt,   Δ(dec, roll, φ) ≈ T(dec, roll)·φ   (eq. 1's matrix, at mid-step)
//!          ∂φ/∂pⱼ = (∂Cs/∂pⱼ·(g̃ − b) + Cs·∂g̃/∂pⱼ)·dt − Cs·dt·Σ_b,ⱼ       (∂g̃/∂lag: the reading's slope)
//!          Σ_a,ⱼ += T·∂φ/∂pⱼ + (∂T/∂dec·φ)·Σ_dec,ⱼ + (∂T/∂roll·φ)·Σ_roll,ⱼ ;  Σ_b unchanged
//! update:  ν = z − x_a,   S = P_aa + R = L·Lᵀ,   K = P·Hᵀ·S⁻¹
//!          residual r = L⁻¹·ν,   ∂r/∂p = −L⁻¹·Σ_a,   then Σ ← Σ − K·Σ_a
//! start:   Σ = 0 (the state is the solution itself)
//! ```
//!
//! The gain and covariances are held fixed in the derivative (they depend on the
//! parameters only through the small change of the rate-noise covariance and of eq. 1's
//! matrix along the path), and the step is linearised to first order in φ about its
//! midpoint; both make the Jacobian accurate to ~1e-4 relative, which moves a
//! Gauss–Newton solution by that fraction of its own statistical error. The residual and
//! the cost are exact.

use std::ops::Range;

use nalgebra::{Matrix3, SMatrix, Vector3};

use super::params::ALL_PARAMS;
use crate::filter::pass::{lagged_reading, seconds_between};
use crate::filter::ukf::{DEC, RA, ROLL, StepModel, UkfState};
use crate::filter::{FilterError, GyroSample, Pass, StarCameraSolution};
use crate::model::time::Timestamp;
use crate::model::units::wrap_pi;

/// One innovation of the metric: a solution minus a pass's prediction before its update,
/// whitened, with its derivatives.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Row {
    /// Index of the solution in the sorted solutions.
    pub fix: usize,
    /// The solution's time.
    pub t: Timestamp,
    /// The pass.
    pub pass: Pass,
    /// `ν = z − x` in the state's order (dec, roll, ra), ra and roll wrapped.
    pub innovation_rad: Vector3<f64>,
    /// `L⁻¹·ν` with `S = L·Lᵀ`: `|r|² = νᵀ·S⁻¹·ν`.
    pub residual: Vector3<f64>,
    /// `∂r/∂p` for the parameters of the full set ([`super::params::Param::index`] order);
    /// columns past the pass's parameter count are zero.
    pub jacobian: SMatrix<f64, 3, ALL_PARAMS>,
    /// `νᵀ·S⁻¹·ν` as the filter computes it.
    pub chi2: f64,
}

/// A run of gyro data (no hard gap inside) and the solutions within it.
#[derive(Clone, Debug, PartialEq)]
pub struct Run {
    /// Samples `start..end` of the gyro slice.
    pub samples: Range<usize>,
    /// Solutions `start..end` of the sorted solutions.
    pub fixes: Range<usize>,
}

/// Cuts the gyro samples at steps longer than `hard_gap_limit_s`, as
/// [`crate::filter::reconstruct()`] does, with the solutions inside each run.
pub fn runs(gyro: &[GyroSample], fixes: &[StarCameraSolution], hard_gap_limit_s: f64) -> Vec<Run> {
    let mut out = Vec::new();
    let mut start = 0;
    while start < gyro.len() {
        let mut end = start + 1;
        while end < gyro.len() && gyro[end].t.seconds_since(gyro[end - 1].t) <= hard_gap_limit_s {
            end += 1;
        }
        let (t_first, t_last) = (gyro[start].t, gyro[end - 1].t);
        let first = fixes.partition_point(|f| f.t < t_first);
        let last = fixes.partition_point(|f| f.t <= t_last);
        out.push(Run {
            samples: start..end,
            fixes: first..last,
        });
        start = end;
    }
    out
}

/// What the sensitivity passes share: the data, the filter's step model for the
/// parameters at which the passes run, and `∂Cs/∂p`.
pub struct SensitivityContext<'a> {
    /// The gyro samples, strictly increasing in time.
    pub gyro: &'a [GyroSample],
    /// The solutions, sorted by time (and camera), validated.
    pub fixes: &'a [StarCameraSolution],
    /// The prediction model at the current parameters.
    pub step_model: StepModel,
    /// The bias σ a pass starts with.
    pub initial_bias_sigma_rad_s: f64,
    /// The readout lag, ns (as the filter rounds it).
    pub lag_ns: i64,
    /// `∂Cs/∂p` for the full parameter set ([`super::params::BoxParams::scaled_derivatives`]).
    pub scaled_derivatives: [Matrix3<f64>; ALL_PARAMS],
}

/// The slope `∂g̃/∂lag` of the lag-corrected reading for the step `[t_k, t_k+1)`: the
/// difference quotient of the two readings [`lagged_reading`] interpolates between (the
/// forward one when it falls exactly on a reading), zero beyond the ends of the data.
pub fn reading_slope(gyro: &[GyroSample], k: usize, lag_ns: i64) -> Vector3<f64> {
    let origin = gyro[k].t.as_nanos();
    let at = |j: usize| gyro[j].t.as_nanos().wrapping_sub(origin) as i64;
    let mut j = k;
    while j + 1 < gyro.len() && at(j + 1) <= lag_ns {
        j += 1;
    }
    while j > 0 && at(j) > lag_ns {
        j -= 1;
    }
    if j + 1 == gyro.len() || at(j) > lag_ns {
        return Vector3::zeros();
    }
    let span_s = (at(j + 1) - at(j)) as f64 * 1e-9;
    (gyro[j + 1].rate_rad_s - gyro[j].rate_rad_s) / span_s
}

impl SensitivityContext<'_> {
    /// The forward pass over `run` with the solutions `fixes`.
    pub fn forward<const N: usize, const P: usize>(
        &self,
        run: Range<usize>,
        fixes: Range<usize>,
    ) -> Result<Vec<Row>, FilterError> {
        let mut rows = Vec::with_capacity(fixes.len());
        let mut state: Option<UkfState<N>> = None;
        let mut sens = SMatrix::<f64, N, P>::zeros();
        let mut next = fixes.start;
        let Some(last) = run.end.checked_sub(1) else {
            return Ok(rows);
        };
        for k in run.clone() {
            let t_k = self.gyro[k].t;
            while next < fixes.end && self.fixes[next].t <= t_k {
                self.apply_fix(&mut state, &mut sens, next, Pass::Forward, &mut rows)?;
                next += 1;
            }
            if k == last {
                break;
            }
            let t_next = self.gyro[k + 1].t;
            let dt_full_s = seconds_between(t_k, t_next);
            let reading = lagged_reading(self.gyro, k, self.lag_ns);
            let slope = reading_slope(self.gyro, k, self.lag_ns);
            let mut t_now = t_k;
            while next < fixes.end && self.fixes[next].t < t_next {
                let t_fix = self.fixes[next].t;
                let dt_s = seconds_between(t_now, t_fix);
                self.predict(
                    &mut state, &mut sens, &reading, &slope, dt_s, dt_full_s, t_fix,
                )?;
                self.apply_fix(&mut state, &mut sens, next, Pass::Forward, &mut rows)?;
                t_now = t_fix;
                next += 1;
            }
            let dt_s = seconds_between(t_now, t_next);
            self.predict(
                &mut state, &mut sens, &reading, &slope, dt_s, dt_full_s, t_next,
            )?;
        }
        Ok(rows)
    }

    /// The backward pass: time reversed, readings negated (its bias states estimate −b).
    pub fn backward<const N: usize, const P: usize>(
        &self,
        run: Range<usize>,
        fixes: Range<usize>,
    ) -> Result<Vec<Row>, FilterError> {
        let mut rows = Vec::with_capacity(fixes.len());
        let mut state: Option<UkfState<N>> = None;
        let mut sens = SMatrix::<f64, N, P>::zeros();
        let mut next = fixes.end;
        for k in run.clone().rev() {
            let t_k = self.gyro[k].t;
            while next > fixes.start && self.fixes[next - 1].t >= t_k {
                next -= 1;
                self.apply_fix(&mut state, &mut sens, next, Pass::Backward, &mut rows)?;
            }
            if k == run.start {
                break;
            }
            let t_prev = self.gyro[k - 1].t;
            let dt_full_s = seconds_between(t_prev, t_k);
            let reading = -lagged_reading(self.gyro, k - 1, self.lag_ns);
            let slope = -reading_slope(self.gyro, k - 1, self.lag_ns);
            let mut t_now = t_k;
            while next > fixes.start && self.fixes[next - 1].t > t_prev {
                next -= 1;
                let t_fix = self.fixes[next].t;
                let dt_s = seconds_between(t_fix, t_now);
                self.predict(
                    &mut state, &mut sens, &reading, &slope, dt_s, dt_full_s, t_fix,
                )?;
                self.apply_fix(&mut state, &mut sens, next, Pass::Backward, &mut rows)?;
                t_now = t_fix;
            }
            let dt_s = seconds_between(t_prev, t_now);
            self.predict(
                &mut state, &mut sens, &reading, &slope, dt_s, dt_full_s, t_prev,
            )?;
        }
        rows.reverse();
        Ok(rows)
    }

    /// Starts the pass at a solution, or records its innovation and updates.
    fn apply_fix<const N: usize, const P: usize>(
        &self,
        state: &mut Option<UkfState<N>>,
        sens: &mut SMatrix<f64, N, P>,
        index: usize,
        pass: Pass,
        rows: &mut Vec<Row>,
    ) -> Result<(), FilterError> {
        let fix = &self.fixes[index];
        let Some(current) = state else {
            *state = Some(UkfState::from_fix(fix, self.initial_bias_sigma_rad_s));
            *sens = SMatrix::zeros();
            return Ok(());
        };
        let failed = FilterError::NotPositiveDefinite {
            t: fix.t,
            stage: "star-camera update (calibration)",
        };
        let x = &current.x;
        let innovation_rad = Vector3::new(
            fix.attitude.dec_rad - x[DEC],
            wrap_pi(fix.attitude.roll_rad - x[ROLL]),
            wrap_pi(fix.attitude.ra_rad - x[RA]),
        );
        let noise = Matrix3::from_diagonal(&Vector3::new(
            fix.sigma_dec_rad * fix.sigma_dec_rad,
            fix.sigma_roll_rad * fix.sigma_roll_rad,
            fix.sigma_ra_rad * fix.sigma_ra_rad,
        ));
        let s: Matrix3<f64> = current.p.fixed_view::<3, 3>(0, 0) + noise;
        let chol = s.cholesky().ok_or(failed.clone())?;
        let l = chol.l();
        let residual = l
            .solve_lower_triangular(&innovation_rad)
            .ok_or(failed.clone())?;
        let sens_angles: SMatrix<f64, 3, P> = sens.fixed_rows::<3>(0).into_owned();
        let whitened = l
            .solve_lower_triangular(&sens_angles)
            .ok_or(failed.clone())?;
        let mut jacobian = SMatrix::<f64, 3, ALL_PARAMS>::zeros();
        jacobian.fixed_columns_mut::<P>(0).copy_from(&(-whitened));
        // The gain as the update computes it, K = P·Hᵀ·S⁻¹, held fixed in the derivative.
        let p_ht: SMatrix<f64, N, 3> = current.p.fixed_view::<N, 3>(0, 0).into_owned();
        let gain: SMatrix<f64, N, 3> = chol.solve(&p_ht.transpose()).transpose();
        *sens -= gain * sens_angles;
        let update = current.update(fix, None).map_err(|_| failed)?;
        rows.push(Row {
            fix: index,
            t: fix.t,
            pass,
            innovation_rad,
            residual,
            jacobian,
            chi2: update.chi2,
        });
        Ok(())
    }

    /// One prediction step of the state and of its sensitivities.
    #[allow(clippy::too_many_arguments)]
    #[inline]
    fn predict<const N: usize, const P: usize>(
        &self,
        state: &mut Option<UkfState<N>>,
        sens: &mut SMatrix<f64, N, P>,
        reading: &Vector3<f64>,
        slope: &Vector3<f64>,
        dt_s: f64,
        dt_full_s: f64,
        t: Timestamp,
    ) -> Result<(), FilterError> {
        let Some(current) = state else {
            return Ok(());
        };
        if dt_s <= 0.0 {
            return Ok(());
        }
        let (dec_before, roll_before) = (current.x[DEC], current.x[ROLL]);
        let debiased = reading - current.bias();
        current
            .predict(&self.step_model, reading, dt_s, dt_full_s)
            .map_err(|_| FilterError::NotPositiveDefinite {
                t,
                stage: "prediction (calibration)",
            })?;
        let dec_mid = 0.5 * (dec_before + current.x[DEC]);
        let roll_mid = roll_before + 0.5 * wrap_pi(current.x[ROLL] - roll_before);
        self.propagate(sens, dec_mid, roll_mid, &debiased, slope, dt_s);
        Ok(())
    }

    /// `Σ_a += T·∂φ/∂p + (∂T/∂dec·φ)·Σ_dec + (∂T/∂roll·φ)·Σ_roll` (module docs).
    #[inline]
    fn propagate<const N: usize, const P: usize>(
        &self,
        sens: &mut SMatrix<f64, N, P>,
        dec_rad: f64,
        roll_rad: f64,
        debiased: &Vector3<f64>,
        slope: &Vector3<f64>,
        dt_s: f64,
    ) {
        let cs_dt = self.step_model.camera_from_gyro_scaled * dt_s;
        let phi = cs_dt * debiased;
        let (s_dec, c_dec) = dec_rad.sin_cos();
        let (s_roll, c_roll) = roll_rad.sin_cos();
        let sec = 1.0 / c_dec;
        let tan = s_dec * sec;
        // a, q: φ turned by the roll; T·φ = (a, φ₂ − tan·q, sec·q).
        let a = c_roll * phi.x + s_roll * phi.z;
        let q = -s_roll * phi.x + c_roll * phi.z;
        #[rustfmt::skip]
        let t = Matrix3::new(
            c_roll,       0.0, s_roll,
            s_roll * tan, 1.0, -c_roll * tan,
            -s_roll * sec, 0.0, c_roll * sec,
        );
        let by_dec = Vector3::new(0.0, -sec * sec * q, sec * tan * q);
        let by_roll = Vector3::new(q, tan * a, -sec * a);
        for j in 0..P {
            let mut dphi = self.scaled_derivatives[j] * (debiased * dt_s);
            if j == ALL_PARAMS - 1 {
                dphi += cs_dt * slope;
            }
            if N > 3 {
                let bias_sens = Vector3::new(sens[(3, j)], sens[(4, j)], sens[(5, j)]);
                dphi -= cs_dt * bias_sens;
            }
            let change = t * dphi + by_dec * sens[(DEC, j)] + by_roll * sens[(ROLL, j)];
            for r in 0..3 {
                sens[(r, j)] += change[r];
            }
        }
    }
}
