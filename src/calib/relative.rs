//! Box B against box A (issue #19, `calibrate --gyro-box both`): box B's six orientation
//! angles (and its gains and readout lag when asked) fitted to box A's camera-frame rates,
//! with A's model already calibrated against the star cameras. Pure numerics.
//!
//! **The model.** With `C_X = R·O·diag(1/k)` (conventions §2), A's calibrated rates are
//! `ρ_A = C_A·g_A = ω + C_A·b_A + noise`, and box B, read at A's step (`t_k − lag_A +
//! lag_B`, [`crate::filter::fusion::aligned_camera_rates`]), must satisfy
//!
//! ```text
//! C_B·g_B,k ≈ ρ_A,k + c_w          c_w = C_B·b_B − C_A·b_A, one constant per window w
//! ```
//!
//! (the bias difference drifts slowly: a constant per window of [`RelativeSettings::window_s`]
//! ≈ 40 s absorbs it; within a window its drift is left in the residual). In the matrix
//! `C = C_B` the problem is linear: after demeaning both sides per window, `Σ_k |C·x_k −
//! y_k|²` (x the demeaned B readings, y the demeaned A rates) is the quadratic
//! `tr(C·N·Cᵀ) − 2·tr(C·P) + Σ|y|²` in `N = Σ x·xᵀ`, `P = Σ x·yᵀ`. Its minimum over the
//! nine entries is `C = Pᵀ·N⁻¹`, which [`decompose`] splits into the nine parameters
//! (6 angles and 3 gains). The fit itself is the bounded Levenberg–Marquardt
//! ([`super::lm`]) on the parameters asked for (the six angles, and the gains with
//! `fit_gains`; the others held), with the single-box fit's prior about the given values
//! ([`CalibConfig`]'s σ's and `prior_weight`), on the nine residuals
//! `vec(C(p)·N^½ − Pᵀ·N^-½)/s` (whose square is the data cost up to a constant: one
//! cheap evaluation whatever the flight's length), started from the linear solution.
//!
//! **Blocks.** Both sides are averaged over blocks of [`RelativeSettings::block_s`]
//! (0.5 s) before the fit: the white noise of `g_B` (d·√f_s ≈ 40″/s per sample) against
//! scan rates of 0.1–1°/s would bias a least-squares gain by `σ²/var(ω)` (an errors-in-
//! variables attenuation, 1e-5..1e-4, comparable with the gains' own σ of 7e-5); the block
//! average divides the noise variance by ~50 while the scan motion (periods of tens of
//! seconds) survives. What is left of the bias is removed to first order by subtracting
//! the blocks' expected noise, `Σ_k (1 − 1/m_w)·d_B²/T_k`, from N's diagonal ("corrected
//! least squares", with B's white density as the model gives it). The residual bias is
//! that correction's error: the density's error (10 % of it leaves 10 % of a 1e-6..1e-5
//! effect) and the readout filter's colouring of the noise within a block (the box-car's
//! few-sample memory changes a 0.5 s block's variance by a few per cent): below 1e-6 in
//! the gains and under 0.1″ in the angles on scan rates above 0.1°/s.
//!
//! **The lag** (with `fit_readout_lag`): a 1-D golden-section search over `±lag_search_s`
//! (5 ms) about the given lag of the profile cost — the data cost minimised over the
//! nine entries of C at each trial lag (the linear fit inside) — to `lag_tolerance_s`. Its
//! σ comes from the slope term: `∂(C·x_k)/∂lag_B = C·ẋ_k`, ẋ from B's blocks realigned at
//! `lag ± lag_step_s`. No prior bounds the lag.
//!
//! **Uncertainty.** The blocks' residuals are taken as independent with the per-component
//! σ `s` the noise model gives (`s² = (d̄_A² + d̄_B²)/T_block`); when they scatter more
//! (`χ²/dof > 1`: the bias drifting within the windows, a wrong density) the information
//! is divided by χ²/dof. The information of all ten parameters (prior-σ units, Euler
//! angles as coordinates) goes through [`uncertainty::analyse_information`]: data-only
//! σ's, the principal directions and which of them the motion does not constrain, the
//! posterior correlations, and the held gains (and lag) as consider parameters, as the
//! single-box report has them.

use nalgebra::{DMatrix, DVector, Matrix3, SymmetricEigen, Vector3};

use super::config::CalibConfig;
use super::error::CalibError;
use super::lm::{self, Damping, Linearisation, LmSettings, Termination};
use super::params::{ALL_PARAMS, BoxParams, Param, rotation_angles_of};
use super::uncertainty::{self, Thresholds, Uncertainty};
use crate::filter::GyroModel;
use crate::filter::fusion::aligned_camera_rates;
use crate::model::sensor::GyroSample;
use crate::model::time::Timestamp;

/// How the relative fit blocks the data and searches the lag.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct RelativeSettings {
    /// Length of a block both sides are averaged over, s.
    pub block_s: f64,
    /// Length of a window with one bias-difference constant, s (a whole number of blocks).
    pub window_s: f64,
    /// The lag search spans the given lag ± this, s.
    pub lag_search_s: f64,
    /// The search stops when its bracket is this narrow, s.
    pub lag_tolerance_s: f64,
    /// Half the step of the lag slope's central difference, s.
    pub lag_step_s: f64,
}

impl Default for RelativeSettings {
    fn default() -> Self {
        Self {
            block_s: 0.5,
            window_s: 40.0,
            lag_search_s: 5e-3,
            lag_tolerance_s: 1e-6,
            lag_step_s: 2e-4,
        }
    }
}

/// What the relative fit reads.
#[derive(Copy, Clone, Debug)]
pub struct RelativeInput<'a> {
    /// Box A's readings, strictly increasing in time.
    pub a: &'a [GyroSample],
    /// Box A's calibrated model (its `camera_from_gyro_scaled`, lag and white density).
    pub model_a: &'a GyroModel,
    /// Box B's readings, strictly increasing in time.
    pub b: &'a [GyroSample],
    /// Box B's given parameters: the prior's centre and the held values.
    pub given_b: BoxParams,
    /// Box B's white density per gyro, rad/s/√Hz.
    pub white_noise_b_rad_s_per_sqrt_hz: Vector3<f64>,
}

/// What the relative fit found.
#[derive(Clone, Debug, PartialEq)]
pub struct RelativeFit {
    /// Box B's parameters: fitted where asked, given elsewhere.
    pub fitted: BoxParams,
    /// The parameters fitted, in [`Param::index`] order.
    pub params: Vec<Param>,
    /// Their prior σ's.
    pub prior_sigma: Vec<f64>,
    /// σ's, directions, correlations.
    pub uncertainty: Uncertainty,
    /// The unconstrained linear solution's parameters (the LM's start), when regular.
    pub linear: Option<BoxParams>,
    /// RMS per component of the block residual `C_B·x − y` at the solution, rad/s.
    pub residual_rms_rad_s: f64,
    /// The σ per component the noise model gives a block residual, rad/s.
    pub expected_rms_rad_s: f64,
    /// Blocks used.
    pub blocks: usize,
    /// Windows (bias-difference constants) used.
    pub windows: usize,
    /// Seconds of data in the blocks.
    pub data_span_s: f64,
    /// With the lag fitted: the searched interval, s, and the profile-cost evaluations.
    pub lag_search: Option<([f64; 2], u32)>,
    /// LM iterations.
    pub iterations: u32,
    /// Why the LM stopped.
    pub termination: Termination,
    /// The data cost (χ², in units of `s²`) at the solution.
    pub cost: f64,
}

/// `C = R·O·diag(1/k)` split into `[θ1, θ2, φ2]`, `[r1, r2, r3]` and the gains (module
/// docs): `C⁻¹ = diag(k)·M·Rᵀ`, so row i of `C⁻¹` is `k_i·u_i`, gyro i's axis in the
/// camera frame. Gyro 3 is the box's z axis, gyro 1 lies in its xz plane; `M = U·R`.
/// `None` when C is singular or two axes are parallel. The readout lag is left at 0.
pub fn decompose(c: &Matrix3<f64>) -> Option<BoxParams> {
    let inverse = c.try_inverse()?;
    let mut gains = [0.0; 3];
    let mut axes = [Vector3::zeros(); 3];
    for i in 0..3 {
        let row = inverse.row(i).transpose();
        gains[i] = row.norm();
        if !(gains[i].is_finite() && gains[i] > 0.0) {
            return None;
        }
        axes[i] = row / gains[i];
    }
    let z = axes[2];
    let x = (axes[0] - z * axes[0].dot(&z)).try_normalize(1e-12)?;
    let y = z.cross(&x);
    let camera_from_box = Matrix3::from_columns(&[x, y, z]);
    let u = Matrix3::from_rows(&[
        axes[0].transpose(),
        axes[1].transpose(),
        axes[2].transpose(),
    ]);
    let m = u * camera_from_box;
    Some(BoxParams {
        misalignment_rad: [
            m[(0, 2)].clamp(-1.0, 1.0).asin(),
            m[(1, 2)].clamp(-1.0, 1.0).asin(),
            m[(1, 0)].atan2(m[(1, 1)]),
        ],
        rotation_rad: rotation_angles_of(&camera_from_box),
        gains,
        readout_lag_s: 0.0,
    })
}

/// One block's means: B's readings and A's camera rates.
#[derive(Copy, Clone, Debug)]
struct RawBlock {
    index: u64,
    count: usize,
    x: Vector3<f64>,
    y: Vector3<f64>,
}

/// The block means of the aligned samples, blocks counted from `t0` (A's first sample:
/// the same blocks at every trial lag); blocks of fewer than `min_count` samples are left
/// out.
fn raw_blocks(
    aligned: &[(Timestamp, Vector3<f64>, Vector3<f64>)],
    t0: Timestamp,
    block_ns: u64,
    min_count: usize,
) -> Vec<RawBlock> {
    let mut out = Vec::new();
    let mut current: Option<RawBlock> = None;
    let close = |b: RawBlock, out: &mut Vec<RawBlock>| {
        if b.count >= min_count {
            let n = b.count as f64;
            out.push(RawBlock {
                x: b.x / n,
                y: b.y / n,
                ..b
            });
        }
    };
    for &(t, rho_a, g_b) in aligned {
        let index = t.as_nanos().saturating_sub(t0.as_nanos()) / block_ns;
        match current.as_mut() {
            Some(b) if b.index == index => {
                b.count += 1;
                b.x += g_b;
                b.y += rho_a;
            }
            _ => {
                if let Some(b) = current.take() {
                    close(b, &mut out);
                }
                current = Some(RawBlock {
                    index,
                    count: 1,
                    x: g_b,
                    y: rho_a,
                });
            }
        }
    }
    if let Some(b) = current {
        close(b, &mut out);
    }
    out
}

/// The window-demeaned blocks and their sums.
#[derive(Clone, Debug)]
struct Design {
    /// Block indices kept.
    index: Vec<u64>,
    x: Vec<Vector3<f64>>,
    y: Vec<Vector3<f64>>,
    windows: usize,
    /// `Σ_k (1 − 1/m_w)/count_k`: times `d²·f_s` the noise variance summed into N's diagonal.
    noise_weight: f64,
}

impl Design {
    /// Groups blocks into windows of `blocks_per_window` (a gap of more than two blocks
    /// also starts one) and demeans each; windows of one block are left out.
    fn new(blocks: &[RawBlock], blocks_per_window: u64) -> Design {
        let mut design = Design {
            index: Vec::new(),
            x: Vec::new(),
            y: Vec::new(),
            windows: 0,
            noise_weight: 0.0,
        };
        let mut start = 0;
        while start < blocks.len() {
            let window = blocks[start].index / blocks_per_window;
            let mut end = start + 1;
            while end < blocks.len()
                && blocks[end].index / blocks_per_window == window
                && blocks[end].index - blocks[end - 1].index <= 3
            {
                end += 1;
            }
            let members = &blocks[start..end];
            if members.len() >= 2 {
                let m = members.len() as f64;
                let mean_x = members.iter().map(|b| b.x).sum::<Vector3<f64>>() / m;
                let mean_y = members.iter().map(|b| b.y).sum::<Vector3<f64>>() / m;
                for b in members {
                    design.index.push(b.index);
                    design.x.push(b.x - mean_x);
                    design.y.push(b.y - mean_y);
                    design.noise_weight += (1.0 - 1.0 / m) / b.count as f64;
                }
                design.windows += 1;
            }
            start = end;
        }
        design
    }

    /// `N = Σ x·xᵀ`, `P = Σ x·yᵀ`, `Σ|y|²`.
    fn sums(&self) -> (Matrix3<f64>, Matrix3<f64>, f64) {
        let mut n = Matrix3::zeros();
        let mut p = Matrix3::zeros();
        let mut yy = 0.0;
        for (x, y) in self.x.iter().zip(&self.y) {
            n += x * x.transpose();
            p += x * y.transpose();
            yy += y.norm_squared();
        }
        (n, p, yy)
    }
}

/// `f(N)` for a symmetric N through its eigenvalues floored at `1e-12·λ_max`.
fn symmetric_function(n: &Matrix3<f64>, f: impl Fn(f64) -> f64) -> Matrix3<f64> {
    let eigen = SymmetricEigen::new(*n);
    let largest = eigen.eigenvalues.max().max(f64::MIN_POSITIVE);
    let values = eigen.eigenvalues.map(|l| f(l.max(largest * 1e-12)));
    eigen.eigenvectors * Matrix3::from_diagonal(&values) * eigen.eigenvectors.transpose()
}

/// The data cost minimised over the nine entries of C: `Σ|y|² − tr(Pᵀ·N⁻¹·P)`.
fn profile_cost(design: &Design) -> f64 {
    let (n, p, yy) = design.sums();
    let inverse = symmetric_function(&n, |l| 1.0 / l);
    yy - (p.transpose() * inverse * p).trace()
}

/// Minimises `f` over `[lo, hi]` by golden section to `tolerance`: the minimiser and the
/// evaluations spent.
fn golden_section(lo: f64, hi: f64, tolerance: f64, mut f: impl FnMut(f64) -> f64) -> (f64, u32) {
    let ratio = (5f64.sqrt() - 1.0) / 2.0;
    let (mut a, mut b) = (lo, hi);
    let mut c = b - ratio * (b - a);
    let mut d = a + ratio * (b - a);
    let (mut fc, mut fd) = (f(c), f(d));
    let mut evaluations = 2;
    while b - a > tolerance {
        if fc < fd {
            b = d;
            d = c;
            fd = fc;
            c = b - ratio * (b - a);
            fc = f(c);
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + ratio * (b - a);
            fd = f(d);
        }
        evaluations += 1;
    }
    (0.5 * (a + b), evaluations)
}

/// The relative fit's reading of the data at one trial lag of B.
struct Reader<'a> {
    input: &'a RelativeInput<'a>,
    t0: Timestamp,
    block_ns: u64,
    min_count: usize,
    blocks_per_window: u64,
}

impl Reader<'_> {
    fn blocks_at(&self, lag_b_s: f64) -> Vec<RawBlock> {
        // C_B = I: the third element is B's raw reading at A's step.
        let identity = GyroModel {
            camera_from_gyro_scaled: Matrix3::identity(),
            readout_lag_s: lag_b_s,
            ..*self.input.model_a
        };
        let aligned =
            aligned_camera_rates(self.input.a, self.input.model_a, self.input.b, &identity);
        raw_blocks(&aligned, self.t0, self.block_ns, self.min_count)
    }

    fn design_at(&self, lag_b_s: f64) -> Design {
        Design::new(&self.blocks_at(lag_b_s), self.blocks_per_window)
    }
}

/// The fit of box B against box A (module docs).
pub fn fit_relative(
    input: &RelativeInput<'_>,
    config: &CalibConfig,
    settings: &RelativeSettings,
) -> Result<RelativeFit, CalibError> {
    config.validate()?;
    let invalid = |field: &'static str, reason: &str| CalibError::InvalidSetting {
        field,
        reason: reason.to_owned(),
    };
    if !(settings.block_s > 0.0 && settings.window_s >= 2.0 * settings.block_s) {
        return Err(invalid(
            "relative.block_s",
            "blocks must be > 0 s and a window at least two blocks",
        ));
    }
    let (Some(first), Some(last)) = (input.a.first(), input.a.last()) else {
        return Err(CalibError::TooFewResiduals {
            residuals: 0,
            params: 6,
            warmup_s: 0.0,
        });
    };
    let dt_s = last.t.seconds_since(first.t) / (input.a.len().max(2) - 1) as f64;
    let per_block = settings.block_s / dt_s.max(1e-9);
    let reader = Reader {
        input,
        t0: first.t,
        block_ns: (settings.block_s * 1e9).round() as u64,
        min_count: ((per_block / 2.0).ceil() as usize).max(1),
        blocks_per_window: (settings.window_s / settings.block_s).round().max(2.0) as u64,
    };
    let given = input.given_b;
    let mut fitted = given;
    let lag_search = if config.fit_readout_lag {
        let lo = given.readout_lag_s - settings.lag_search_s;
        let hi = given.readout_lag_s + settings.lag_search_s;
        let (lag_s, evaluations) = golden_section(lo, hi, settings.lag_tolerance_s, |lag| {
            profile_cost(&reader.design_at(lag))
        });
        fitted.readout_lag_s = lag_s;
        Some(([lo, hi], evaluations))
    } else {
        None
    };
    let design = reader.design_at(fitted.readout_lag_s);
    let params = Param::set(config.fit_gains, false);
    let rows = 3 * design.x.len();
    let dof = rows.saturating_sub(3 * design.windows + params.len() + 1);
    if dof == 0 {
        return Err(CalibError::TooFewResiduals {
            residuals: rows,
            params: params.len(),
            warmup_s: 0.0,
        });
    }
    let (n, p, yy) = design.sums();
    // Corrected least squares: N less the blocks' expected noise (module docs).
    let d2_b = input
        .white_noise_b_rad_s_per_sqrt_hz
        .component_mul(&input.white_noise_b_rad_s_per_sqrt_hz);
    let noise = Matrix3::from_diagonal(&(d2_b * (design.noise_weight / dt_s)));
    let corrected = n - noise;
    let d2_a = input.model_a.white_noise_rad_s_per_sqrt_hz.norm_squared() / 3.0;
    let s2 = (d2_a + d2_b.sum() / 3.0) / settings.block_s;
    let s = s2.sqrt();
    let root = symmetric_function(&corrected, f64::sqrt);
    let inverse_root = symmetric_function(&corrected, |l| 1.0 / l.sqrt());
    let target = p.transpose() * inverse_root;
    let linear_c = p.transpose() * symmetric_function(&corrected, |l| 1.0 / l);
    let linear = decompose(&linear_c).map(|d| BoxParams {
        readout_lag_s: fitted.readout_lag_s,
        ..d
    });

    let prior: Vec<(f64, f64)> = params
        .iter()
        .map(|&q| prior_of(q, &given, config))
        .collect();
    let sigma: Vec<f64> = prior.iter().map(|&(_, s)| s).collect();
    let bound = config.bound_sigmas;
    let prior_root = config.prior_weight.sqrt();
    let at = |z: &DVector<f64>| {
        let mut b = fitted;
        for (i, &q) in params.iter().enumerate() {
            b.set(q, prior[i].0 + sigma[i] * z[i]);
        }
        b
    };
    let evaluate = |z: &DVector<f64>| -> Result<Linearisation, CalibError> {
        let b = at(z);
        let singular = || CalibError::SingularModel {
            what: format!("box B {b:?}"),
        };
        let c = b.camera_from_gyro_scaled().ok_or_else(singular)?;
        let derivatives = b.scaled_derivatives().ok_or_else(singular)?;
        let k = params.len();
        let data = (c * root - target) / s;
        let mut residuals = DVector::zeros(9 + k);
        let mut jacobian = DMatrix::zeros(9 + k, k);
        for (e, value) in data.iter().enumerate() {
            residuals[e] = *value;
        }
        for (j, &q) in params.iter().enumerate() {
            let column = derivatives[q.index()] * root * (sigma[j] / s);
            for (e, value) in column.iter().enumerate() {
                jacobian[(e, j)] = *value;
            }
            residuals[9 + j] = prior_root * z[j];
            jacobian[(9 + j, j)] = prior_root;
        }
        Ok(Linearisation {
            residuals,
            jacobian,
        })
    };
    let start = linear
        .map(|l| {
            DVector::from_iterator(
                params.len(),
                params
                    .iter()
                    .enumerate()
                    .map(|(i, &q)| ((l.get(q) - prior[i].0) / sigma[i]).clamp(-bound, bound)),
            )
        })
        .unwrap_or_else(|| DVector::zeros(params.len()));
    let lm_settings = LmSettings {
        damping: Damping::Identity,
        max_iterations: config.max_iterations.max(20),
        cost_tolerance: 1e-6,
        step_tolerance: 1e-10,
        ..LmSettings::default()
    };
    let lo = DVector::from_element(params.len(), -bound);
    let hi = DVector::from_element(params.len(), bound);
    let outcome = lm::minimise(&start, &lo, &hi, &lm_settings, evaluate)?;
    fitted = at(&outcome.x);

    let c = fitted
        .camera_from_gyro_scaled()
        .ok_or_else(|| CalibError::SingularModel {
            what: "box B at the solution".into(),
        })?;
    let data_cost = ((c * n * c.transpose()).trace() - 2.0 * (c * p).trace() + yy).max(0.0);
    let residual_rms_rad_s = (data_cost / rows as f64).sqrt();
    let reduced_chi2 = data_cost / s2 / dof as f64;
    let uncertainty = analyse(
        &reader,
        &design,
        &fitted,
        &corrected,
        config,
        s2 * reduced_chi2.max(1.0),
        reduced_chi2,
        settings.lag_step_s,
    )?;
    let mut all_params = params.clone();
    let mut prior_sigma = sigma;
    if config.fit_readout_lag {
        all_params.push(Param::ReadoutLag);
        prior_sigma.push(config.readout_lag_prior_sigma_s);
    }
    Ok(RelativeFit {
        fitted,
        params: all_params,
        prior_sigma,
        uncertainty,
        linear,
        residual_rms_rad_s,
        expected_rms_rad_s: s,
        blocks: design.x.len(),
        windows: design.windows,
        data_span_s: design.x.len() as f64 * settings.block_s,
        lag_search,
        iterations: outcome.iterations,
        termination: outcome.termination,
        cost: data_cost / s2,
    })
}

/// The prior of one parameter: centred on the given value, with the config's σ.
fn prior_of(param: Param, given: &BoxParams, config: &CalibConfig) -> (f64, f64) {
    let sigma = match param {
        Param::Theta1 | Param::Theta2 | Param::Phi2 => config.misalignment_prior_sigma_rad,
        Param::R1 | Param::R2 | Param::R3 => config.rotation_prior_sigma_rad,
        Param::Gain(_) => config.gain_prior_sigma,
        Param::ReadoutLag => config.readout_lag_prior_sigma_s,
    };
    (given.get(param), sigma)
}

/// The information of all ten parameters at the solution (prior-σ units, residual
/// variance `s2`), split into the fitted ones and the held ones, through
/// [`uncertainty::analyse_information`].
#[allow(clippy::too_many_arguments)]
fn analyse(
    reader: &Reader<'_>,
    design: &Design,
    fitted: &BoxParams,
    n: &Matrix3<f64>,
    config: &CalibConfig,
    s2: f64,
    reduced_chi2: f64,
    lag_step_s: f64,
) -> Result<Uncertainty, CalibError> {
    let singular = || CalibError::SingularModel {
        what: "box B at the solution".into(),
    };
    let c = fitted.camera_from_gyro_scaled().ok_or_else(singular)?;
    let derivatives = fitted.scaled_derivatives().ok_or_else(singular)?;
    // ẋ_k by a central difference of the blocks realigned at lag ± h, on the blocks all
    // three share, demeaned per window as the design is.
    let plus = reader.design_at(fitted.readout_lag_s + lag_step_s);
    let minus = reader.design_at(fitted.readout_lag_s - lag_step_s);
    let lookup = |d: &Design| -> std::collections::HashMap<u64, Vector3<f64>> {
        d.index.iter().copied().zip(d.x.iter().copied()).collect()
    };
    let (plus, minus) = (lookup(&plus), lookup(&minus));
    let mut cross_x = Matrix3::zeros(); // Σ x·ẋᵀ
    let mut slope = Matrix3::zeros(); // Σ ẋ·ẋᵀ
    for (index, x) in design.index.iter().zip(&design.x) {
        if let (Some(xp), Some(xm)) = (plus.get(index), minus.get(index)) {
            let rate = (xp - xm) / (2.0 * lag_step_s);
            cross_x += x * rate.transpose();
            slope += rate * rate.transpose();
        }
    }
    let prior_sigma: Vec<f64> = Param::set(true, true)
        .iter()
        .map(|&q| prior_of(q, fitted, config).1)
        .collect();
    // F_pq = Σ_k (D_p·x_k)·(D_q·x_k)/s², the lag's column C·ẋ_k.
    let mut full = DMatrix::zeros(ALL_PARAMS, ALL_PARAMS);
    for p in 0..ALL_PARAMS {
        for q in 0..ALL_PARAMS {
            let value = match (p == 9, q == 9) {
                (false, false) => (derivatives[p] * n * derivatives[q].transpose()).trace(),
                (false, true) => (derivatives[p] * cross_x * c.transpose()).trace(),
                (true, false) => (derivatives[q] * cross_x * c.transpose()).trace(),
                (true, true) => (c * slope * c.transpose()).trace(),
            };
            full[(p, q)] = value * prior_sigma[p] * prior_sigma[q] / s2;
        }
    }
    let fitted_params = Param::set(config.fit_gains, config.fit_readout_lag);
    let held: Vec<usize> = (0..ALL_PARAMS)
        .filter(|i| !fitted_params.iter().any(|q| q.index() == *i))
        .collect();
    let fitted_index: Vec<usize> = fitted_params.iter().map(|q| q.index()).collect();
    let information = full
        .select_rows(&fitted_index)
        .select_columns(&fitted_index);
    let cross = full.select_rows(&fitted_index).select_columns(&held);
    let sigma: Vec<f64> = fitted_index.iter().map(|&i| prior_sigma[i]).collect();
    let thresholds = Thresholds {
        constrained_sigma_rad: config.constrained_sigma_rad,
        constrained_fraction: config.constrained_fraction,
        prior_weight: config.prior_weight,
    };
    Ok(uncertainty::analyse_information(
        information,
        &cross,
        reduced_chi2,
        &DMatrix::identity(fitted_params.len(), fitted_params.len()),
        &fitted_params,
        &sigma,
        &thresholds,
    ))
}

#[cfg(test)]
#[path = "relative_tests.rs"]
mod tests;
