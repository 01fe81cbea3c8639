//! The filter's noise model from the flight itself (`--fit noise`): maximum likelihood
//! of the forward pass's innovations over the gyro white density, the bias process and
//! one scale on the solutions' σ's, so that the UKF weighs its data as they are and its
//! own σ's tell the truth (EBEX's filter claimed 11.7″ where the star cameras showed 25″:
//! the noise it was given was not the gyros').
//!
//! **The likelihood.** For parameters θ the forward pass runs over the data and every
//! solution's innovation `ν` (solution minus prediction) with its covariance `S` adds
//! `½(νᵀS⁻¹ν + ln det S)` ([`crate::filter::forward_innovations`]); a solution the gate
//! refuses adds the gate's χ² instead of its own (an outlier neither drags the noise up
//! nor, refused, drops out and drags it down). The data are cut into
//! [`CHUNK_S`]-long pieces filtered in parallel, each from its own first solution (the
//! likelihood of each piece given its start: the cut is fixed by the data, not by the
//! threads). The gyros' own spectrum ([`super::white_level`], 0.2–3 Hz) is a second,
//! independent measurement of the white density, and enters as the Gaussian term
//! `½((ln d − ln d_spectrum)/σ)²` with σ its statistical error or [`SPECTRUM_FLOOR`],
//! whichever is larger (the 1/f part and the readout's response move it by about that):
//! the innovations alone hold the white level only loosely against the solutions' σ
//! scale, the spectrum holds it well.
//!
//! **The parameters**, each relative to its prior (the record's value): `ln(d/d₀)`;
//! the bias process — for a random walk `ln(σ_rw/σ_rw₀)`, for the power law
//! `ln(f_knee/f_knee₀)` and `α` (through `α = 1 + 0.95·tanh u`, in (0.05, 1.95)); and
//! `ln k`, the solutions' σ scale. Nelder–Mead ([`crate::model::search`]) from the prior
//! (the white level from the spectrum), then the curvature of the NLL by central
//! differences gives the σ's. A parameter whose σ exceeds [`DETERMINED_SIGMA`] is not
//! determined by this flight: it is held at its prior, with a warning, and the others
//! are fitted again.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::error::CalibError;
use super::problem::Window;
use super::white_level::WhiteLevel;
use crate::filter::{
    BiasModel, FilterConfig, FilterError, FilterInputs, GyroModel, forward_innovations,
};
use crate::model::search::nelder_mead;

/// The length of the pieces the data are cut into, s.
pub const CHUNK_S: f64 = 3600.0;
/// A parameter whose σ (of its log, or of α) is above this is not determined.
pub const DETERMINED_SIGMA: f64 = 0.25;
/// The smallest σ of `ln d` the spectrum is given (its systematic error).
pub const SPECTRUM_FLOOR: f64 = 0.02;
/// The finite-difference step of the curvature, in the parameters' own units.
const CURVATURE_STEP: f64 = 0.05;
/// Nelder–Mead's budget and stop (NLL units: 1e-3 moves no estimate).
const MAX_EVALUATIONS: usize = 160;
const TOLERANCE: f64 = 1e-3;

/// The bias process the fit varies, at its prior.
#[derive(Copy, Clone, Debug, PartialEq)]
pub enum BiasPrior {
    /// No bias: nothing to fit.
    None,
    /// A random walk of σ per √s.
    RandomWalk { sigma_rad_s_per_sqrt_s: f64 },
    /// Eq. 2's power law ([`BiasModel::power_law`]).
    PowerLaw { f_knee_hz: f64, alpha: f64 },
}

/// Where the fit starts: the record's noise model.
#[derive(Clone, Debug)]
pub struct NoisePrior {
    /// The gyros' white density, rad/s/√Hz (the model's per-gyro values are scaled).
    pub white_noise_rad_s_per_sqrt_hz: f64,
    pub bias: BiasPrior,
    /// The gyros' white level from their spectrum, when measured.
    pub measured_white: Option<WhiteLevel>,
}

/// One fitted parameter, as the `calibration` record reports it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NoiseParameter {
    /// `white_noise_rad_s_per_sqrt_hz`, `bias_random_walk_rad_s_per_sqrt_s`,
    /// `bias_f_knee_hz`, `bias_alpha` or `solution_sigma_scale`.
    pub name: String,
    /// The value the reconstruction uses (the prior where not determined).
    pub value: f64,
    /// The record's value.
    pub prior: f64,
    /// 1σ of the fitted value (relative for all but α, which is absolute); `None` where
    /// the curvature does not bound it.
    pub sigma: Option<f64>,
    /// Whether the data determine it (σ ≤ [`DETERMINED_SIGMA`]); if not, `value` is the prior.
    pub determined: bool,
}

/// What the noise fit found.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NoiseFitReport {
    /// `random_walk`, `power_law` or `none`.
    pub bias_model: String,
    pub parameters: Vec<NoiseParameter>,
    /// The NLL at the fit and at the prior (lower is better; differences matter).
    pub nll: f64,
    pub nll_prior: f64,
    /// Innovations in the likelihood, and pieces of data.
    pub innovations: usize,
    pub chunks: usize,
    /// Filter runs made.
    pub evaluations: usize,
    /// The spectrum's white density, rad/s/√Hz, and the σ of its log it was given.
    pub spectrum_white_rad_s_per_sqrt_hz: Option<f64>,
    pub spectrum_sigma_ln: Option<f64>,
    /// Parameters held at their prior, and why, in words.
    pub warnings: Vec<String>,
    /// Seconds of fitting.
    pub fit_s: f64,
}

/// The fitted noise model.
#[derive(Clone, Debug)]
pub struct NoiseFit {
    pub white_noise_rad_s_per_sqrt_hz: f64,
    pub bias: BiasPrior,
    pub solution_sigma_scale: f64,
    pub report: NoiseFitReport,
}

impl NoiseFit {
    /// The gyro model `model` with the fitted noise.
    pub fn apply(&self, model: &GyroModel, prior: &NoisePrior) -> Result<GyroModel, CalibError> {
        model_at(model, prior, self.white_noise_rad_s_per_sqrt_hz, &self.bias)
    }
}

/// What one parameter is.
#[derive(Copy, Clone, Debug, PartialEq)]
enum Kind {
    White,
    RandomWalk,
    Knee,
    Alpha,
    SigmaScale,
}

impl Kind {
    fn name(self) -> &'static str {
        match self {
            Kind::White => "white_noise_rad_s_per_sqrt_hz",
            Kind::RandomWalk => "bias_random_walk_rad_s_per_sqrt_s",
            Kind::Knee => "bias_f_knee_hz",
            Kind::Alpha => "bias_alpha",
            Kind::SigmaScale => "solution_sigma_scale",
        }
    }
}

/// `α` of the unconstrained `u`, and back.
fn alpha_of(u: f64) -> f64 {
    1.0 + 0.95 * u.tanh()
}

fn u_of(alpha: f64) -> f64 {
    ((alpha - 1.0) / 0.95).clamp(-0.999_999, 0.999_999).atanh()
}

/// The noise values at parameters `theta` (in `kinds` order; absent kinds at their prior
/// `base`).
struct Point {
    white: f64,
    bias: BiasPrior,
    sigma_scale: f64,
}

fn point(kinds: &[Kind], theta: &[f64], prior: &NoisePrior, base: &[f64]) -> Point {
    let value = |kind: Kind| -> f64 {
        let i = KINDS.iter().position(|k| *k == kind).unwrap_or(0);
        kinds
            .iter()
            .position(|k| *k == kind)
            .map_or(base[i], |j| theta[j])
    };
    let white = prior.white_noise_rad_s_per_sqrt_hz * value(Kind::White).exp();
    let bias = match prior.bias {
        BiasPrior::None => BiasPrior::None,
        BiasPrior::RandomWalk {
            sigma_rad_s_per_sqrt_s,
        } => BiasPrior::RandomWalk {
            sigma_rad_s_per_sqrt_s: sigma_rad_s_per_sqrt_s * value(Kind::RandomWalk).exp(),
        },
        BiasPrior::PowerLaw { f_knee_hz, .. } => BiasPrior::PowerLaw {
            f_knee_hz: f_knee_hz * value(Kind::Knee).exp(),
            alpha: alpha_of(value(Kind::Alpha)),
        },
    };
    Point {
        white,
        bias,
        sigma_scale: value(Kind::SigmaScale).exp(),
    }
}

/// Every kind, in the report's order.
const KINDS: [Kind; 5] = [
    Kind::White,
    Kind::RandomWalk,
    Kind::Knee,
    Kind::Alpha,
    Kind::SigmaScale,
];

/// The gyro model with white density `white` (the model's per-gyro values scaled to it)
/// and bias `bias`.
fn model_at(
    model: &GyroModel,
    prior: &NoisePrior,
    white: f64,
    bias: &BiasPrior,
) -> Result<GyroModel, CalibError> {
    let scale = white / prior.white_noise_rad_s_per_sqrt_hz;
    let mut out = *model;
    out.white_noise_rad_s_per_sqrt_hz = model.white_noise_rad_s_per_sqrt_hz * scale;
    out.bias_model = match *bias {
        BiasPrior::None => BiasModel::None,
        BiasPrior::RandomWalk {
            sigma_rad_s_per_sqrt_s,
        } => BiasModel::RandomWalk {
            sigma_rad_s_per_sqrt_s,
        },
        BiasPrior::PowerLaw { f_knee_hz, alpha } => BiasModel::power_law(white, f_knee_hz, alpha)
            .map_err(|reason| {
            CalibError::Filter(FilterError::InvalidSetting {
                what: "noise fit",
                field: "bias_model",
                reason,
            })
        })?,
    };
    Ok(out)
}

/// One piece of the data.
struct Chunk<'a> {
    gyro: &'a [crate::filter::GyroSample],
    fixes: Vec<crate::filter::StarCameraSolution>,
}

/// The windows cut into pieces of [`CHUNK_S`], each with its solutions.
fn chunks(windows: &[Window]) -> Vec<Chunk<'_>> {
    let mut out = Vec::new();
    for window in windows {
        let gyro = &window.gyro[..];
        let mut start = 0;
        while start < gyro.len() {
            let t0 = gyro[start].t;
            let mut end = gyro.partition_point(|s| s.t.seconds_since(t0) < CHUNK_S);
            // A last piece shorter than half a chunk joins this one.
            if gyro.len() - end < gyro.len().min(end - start) / 2 {
                end = gyro.len();
            }
            let (first, last) = (gyro[start].t, gyro[end - 1].t);
            let fixes = window
                .fixes
                .iter()
                .filter(|f| f.t >= first && f.t <= last)
                .copied()
                .collect();
            out.push(Chunk {
                gyro: &gyro[start..end],
                fixes,
            });
            start = end;
        }
    }
    out
}

/// The innovations' NLL of the noise at `p`, and how many innovations it counted.
fn innovations_nll(
    chunks: &[Chunk],
    model: &GyroModel,
    prior: &NoisePrior,
    p: &Point,
    filter: &FilterConfig,
) -> Result<(f64, usize), CalibError> {
    let model = model_at(model, prior, p.white, &p.bias)?;
    let config = FilterConfig {
        solution_sigma_scale: filter.solution_sigma_scale * p.sigma_scale,
        ..filter.clone()
    };
    let gate = filter.gate_chi2.unwrap_or(f64::INFINITY);
    let parts: Vec<(f64, usize)> = chunks
        .par_iter()
        .map(|chunk| {
            let inputs = FilterInputs {
                gyro: chunk.gyro,
                fixes: &chunk.fixes,
                model: &model,
            };
            let innovations = forward_innovations(&inputs, &config)?;
            let mut nll = 0.0;
            let mut count = 0;
            for v in innovations.iter().flatten() {
                let chi2 = if v.rejected || v.chi2.is_nan() {
                    gate
                } else {
                    v.chi2.min(gate)
                };
                nll += 0.5 * (chi2 + v.log_det_s);
                count += 1;
            }
            Ok((nll, count))
        })
        .collect::<Result<_, FilterError>>()?;
    Ok(parts.iter().fold((0.0, 0), |(a, n), (b, m)| (a + b, n + m)))
}

/// The spectrum's white density (root mean of the three gyros' `d²`) and the σ of its
/// log: the Welch average's statistical error for the bins of its band, at least
/// [`SPECTRUM_FLOOR`].
fn spectrum(level: &WhiteLevel) -> (f64, f64) {
    let d = level.mean_variance_rad2_per_s().sqrt();
    // Bins of the band at the segment length of `white_level` (4096 samples), Hann
    // windowed (half of them independent); the median's error ≈ 1.25× the mean's.
    let bin_hz = level.rate_hz / 4096.0;
    let bins = ((level.band_hz.1 - level.band_hz.0) / bin_hz / 2.0).max(1.0);
    let sigma_ln = 0.5 * 1.25 / (level.segments as f64 * bins * 3.0).sqrt();
    (d, sigma_ln.max(SPECTRUM_FLOOR))
}

/// Fits the noise model of `model` (its geometry, gains and lag as calibrated) to the
/// windows' data, from `prior`; the filter's other settings from `filter`.
pub fn fit_noise(
    windows: &[Window],
    model: &GyroModel,
    prior: &NoisePrior,
    filter: &FilterConfig,
) -> Result<NoiseFit, CalibError> {
    let started = std::time::Instant::now();
    let chunks = chunks(windows);
    if chunks.iter().all(|c| c.fixes.len() < 3) {
        return Err(CalibError::Filter(FilterError::InvalidSetting {
            what: "noise fit",
            field: "solutions",
            reason: "fewer than three solutions in every piece of the data: nothing to fit".into(),
        }));
    }
    let measured = prior.measured_white.as_ref().map(spectrum);
    let all: Vec<Kind> = match prior.bias {
        BiasPrior::None => vec![Kind::White, Kind::SigmaScale],
        BiasPrior::RandomWalk { .. } => vec![Kind::White, Kind::RandomWalk, Kind::SigmaScale],
        BiasPrior::PowerLaw { .. } => {
            vec![Kind::White, Kind::Knee, Kind::Alpha, Kind::SigmaScale]
        }
    };
    // The prior in the parameters' units (`base`, by KINDS): the record's values, α's u.
    let mut base = [0.0; 5];
    if let BiasPrior::PowerLaw { alpha, .. } = prior.bias {
        base[3] = u_of(alpha);
    }
    let prior_base = base;
    // The spectrum's white level is where the fit starts.
    if let Some((d, _)) = measured {
        base[0] = (d / prior.white_noise_rad_s_per_sqrt_hz).ln();
    }
    let mut evaluations = 0;
    let mut innovations = 0;
    let mut failure: Option<CalibError> = None;
    let mut nll = |kinds: &[Kind], theta: &[f64], base: &[f64; 5]| -> f64 {
        let p = point(kinds, theta, prior, base);
        evaluations += 1;
        match innovations_nll(&chunks, model, prior, &p, filter) {
            Ok((value, count)) => {
                innovations = count;
                let spectral =
                    measured.map_or(0.0, |(d, sigma)| 0.5 * ((p.white / d).ln() / sigma).powi(2));
                value + spectral
            }
            Err(e) => {
                // A point the filter cannot run (a covariance lost): refused.
                if failure.is_none() {
                    failure = Some(e);
                }
                f64::INFINITY
            }
        }
    };
    let prior_theta: Vec<f64> = all
        .iter()
        .map(|k| prior_base[KINDS.iter().position(|x| x == k).unwrap_or(0)])
        .collect();
    let nll_prior = nll(&all, &prior_theta, &prior_base);
    let mut free = all.clone();
    let mut warnings = Vec::new();
    let (theta, value, sigmas) = loop {
        let start: Vec<f64> = free
            .iter()
            .map(|k| base[KINDS.iter().position(|x| x == k).unwrap_or(0)])
            .collect();
        let (theta, value) = minimize(&mut |t: &[f64]| nll(&free, t, &base), &start);
        let sigmas = curvature_sigmas(&mut |t: &[f64]| nll(&free, t, &base), &theta, value);
        let undetermined: Vec<usize> = (0..free.len())
            .filter(|&i| sigmas[i].is_none_or(|s| s > DETERMINED_SIGMA))
            .collect();
        if undetermined.is_empty() {
            break (theta, value, sigmas);
        }
        for &i in undetermined.iter().rev() {
            let kind = free[i];
            let index = KINDS.iter().position(|x| *x == kind).unwrap_or(0);
            base[index] = prior_base[index];
            warnings.push(format!(
                "{} is not determined by this flight (σ {}): held at the record's value",
                kind.name(),
                sigmas[i].map_or("unbounded".to_string(), |s| format!("{s:.2}"))
            ));
            free.remove(i);
        }
        if free.is_empty() {
            // Nothing the flight determines: the record's model, and its NLL.
            let at_prior = nll(&[], &[], &base);
            break (Vec::new(), at_prior, Vec::new());
        }
    };
    if !value.is_finite() {
        return Err(
            failure.unwrap_or(CalibError::Filter(FilterError::InvalidSetting {
                what: "noise fit",
                field: "likelihood",
                reason: "not finite at any point tried".into(),
            })),
        );
    }
    for (i, kind) in free.iter().enumerate() {
        base[KINDS.iter().position(|x| x == kind).unwrap_or(0)] = theta[i];
    }
    let fitted = point(&[], &[], prior, &base);
    let prior_point = point(&[], &[], prior, &prior_base);
    let mut parameters = Vec::new();
    for kind in &all {
        let determined_at = free.iter().position(|k| k == kind);
        let (value, prior_value) = match kind {
            Kind::White => (fitted.white, prior_point.white),
            Kind::SigmaScale => (fitted.sigma_scale, 1.0),
            Kind::RandomWalk => match (fitted.bias, prior_point.bias) {
                (
                    BiasPrior::RandomWalk {
                        sigma_rad_s_per_sqrt_s: a,
                    },
                    BiasPrior::RandomWalk {
                        sigma_rad_s_per_sqrt_s: b,
                    },
                ) => (a, b),
                _ => continue,
            },
            Kind::Knee | Kind::Alpha => match (fitted.bias, prior_point.bias) {
                (
                    BiasPrior::PowerLaw { f_knee_hz: f, .. },
                    BiasPrior::PowerLaw { f_knee_hz: f0, .. },
                ) if *kind == Kind::Knee => (f, f0),
                (BiasPrior::PowerLaw { alpha: a, .. }, BiasPrior::PowerLaw { alpha: a0, .. }) => {
                    (a, a0)
                }
                _ => continue,
            },
        };
        let sigma = determined_at.and_then(|i| sigmas[i]).map(|s| {
            if *kind == Kind::Alpha {
                // dα/du at the fit.
                s * 0.95 * (1.0 - ((value - 1.0) / 0.95).powi(2))
            } else {
                s
            }
        });
        parameters.push(NoiseParameter {
            name: kind.name().to_string(),
            value,
            prior: prior_value,
            sigma,
            determined: determined_at.is_some(),
        });
    }
    let report = NoiseFitReport {
        bias_model: match prior.bias {
            BiasPrior::None => "none",
            BiasPrior::RandomWalk { .. } => "random_walk",
            BiasPrior::PowerLaw { .. } => "power_law",
        }
        .to_string(),
        parameters,
        nll: value,
        nll_prior,
        innovations,
        chunks: chunks.len(),
        evaluations,
        spectrum_white_rad_s_per_sqrt_hz: measured.map(|m| m.0),
        spectrum_sigma_ln: measured.map(|m| m.1),
        warnings,
        fit_s: started.elapsed().as_secs_f64(),
    };
    Ok(NoiseFit {
        white_noise_rad_s_per_sqrt_hz: fitted.white,
        bias: fitted.bias,
        solution_sigma_scale: fitted.sigma_scale,
        report,
    })
}

/// Nelder–Mead in 1 to 4 dimensions (steps 0.3, then 0.1 from the best point).
fn minimize(f: &mut dyn FnMut(&[f64]) -> f64, start: &[f64]) -> (Vec<f64>, f64) {
    fn run<const D: usize>(f: &mut dyn FnMut(&[f64]) -> f64, start: &[f64]) -> (Vec<f64>, f64) {
        let mut g = |x: &[f64; D]| f(x);
        let mut best: [f64; D] = std::array::from_fn(|i| start[i]);
        let mut best_value = f64::INFINITY;
        for step in [0.3, 0.1] {
            let (x, value, _) = nelder_mead(&mut g, best, step, MAX_EVALUATIONS, TOLERANCE);
            if value < best_value {
                (best, best_value) = (x, value);
            }
        }
        (best.to_vec(), best_value)
    }
    match start.len() {
        1 => run::<1>(f, start),
        2 => run::<2>(f, start),
        3 => run::<3>(f, start),
        _ => run::<4>(f, start),
    }
}

/// The σ's of the parameters from the NLL's curvature at its minimum `x` (value `fx`):
/// the Hessian by central differences, inverted; `None` for a parameter where the
/// Hessian is not positive definite.
fn curvature_sigmas(f: &mut dyn FnMut(&[f64]) -> f64, x: &[f64], fx: f64) -> Vec<Option<f64>> {
    let n = x.len();
    let h = CURVATURE_STEP;
    let at = |f: &mut dyn FnMut(&[f64]) -> f64, moves: &[(usize, f64)]| {
        let mut y = x.to_vec();
        for &(i, d) in moves {
            y[i] += d;
        }
        f(&y)
    };
    let mut hessian = nalgebra::DMatrix::<f64>::zeros(n, n);
    for i in 0..n {
        let plus = at(f, &[(i, h)]);
        let minus = at(f, &[(i, -h)]);
        hessian[(i, i)] = (plus - 2.0 * fx + minus) / (h * h);
        for j in 0..i {
            let pp = at(f, &[(i, h), (j, h)]);
            let pm = at(f, &[(i, h), (j, -h)]);
            let mp = at(f, &[(i, -h), (j, h)]);
            let mm = at(f, &[(i, -h), (j, -h)]);
            let value = (pp - pm - mp + mm) / (4.0 * h * h);
            hessian[(i, j)] = value;
            hessian[(j, i)] = value;
        }
    }
    match hessian.clone().cholesky() {
        Some(c) => {
            let covariance = c.inverse();
            (0..n)
                .map(|i| {
                    let v = covariance[(i, i)];
                    (v.is_finite() && v > 0.0).then(|| v.sqrt())
                })
                .collect()
        }
        None => vec![None; n],
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::filter::scan_flight::{Scenario, simulate};
    use crate::model::units::arcsec_to_rad;

    /// Gyros twice as noisy as the model says, no spectrum to lean on: the innovations
    /// alone find the white density within 10 % or 2σ (2.22× at σ 6 % on this 40 min
    /// flight); every parameter reported as determined
    /// has a σ of at most [`DETERMINED_SIGMA`], and one that is not keeps its prior.
    #[test]
    fn the_innovations_find_a_white_level_twice_the_records() {
        let walk = 1e-9;
        let sim = simulate(&Scenario {
            duration_s: 2400.0,
            gyro_noise_rad_s: arcsec_to_rad(80.0),
            bias_model: BiasModel::RandomWalk {
                sigma_rad_s_per_sqrt_s: walk,
            },
            seed: 17,
            ..Scenario::default()
        });
        // The record: half the real level.
        let mut model = sim.model;
        model.white_noise_rad_s_per_sqrt_hz *= 0.5;
        let record = model.white_noise_rad_s_per_sqrt_hz[0];
        let prior = NoisePrior {
            white_noise_rad_s_per_sqrt_hz: record,
            bias: BiasPrior::RandomWalk {
                sigma_rad_s_per_sqrt_s: walk,
            },
            measured_white: None,
        };
        let windows = [Window {
            gyro: sim.gyro.clone(),
            fixes: sim.fixes.clone(),
        }];
        let fit = fit_noise(&windows, &model, &prior, &FilterConfig::default()).expect("fit");
        let report = &fit.report;
        // Issue #17's criterion: within 10 % or 2σ (59 innovations give σ ≈ 6 %).
        let ratio = fit.white_noise_rad_s_per_sqrt_hz / record;
        let white = &report.parameters[0];
        assert_eq!(white.name, "white_noise_rad_s_per_sqrt_hz");
        assert!(white.determined, "{white:?}");
        let sigma = white.sigma.expect("σ");
        assert!(sigma < 0.1, "{white:?}");
        let off = (ratio / 2.0 - 1.0).abs();
        assert!(
            off < 0.1 || off < 2.0 * sigma,
            "white {ratio:.3}× the record (σ {sigma:.3}): {report:?}"
        );
        assert!(report.nll < report.nll_prior, "{report:?}");
        assert_eq!(report.chunks, 1);
        for p in &report.parameters {
            if p.determined {
                let sigma = p.sigma.expect("a determined parameter has a σ");
                assert!(sigma <= DETERMINED_SIGMA, "{p:?}");
            } else {
                assert_eq!(p.value, p.prior, "{p:?}");
                assert!(
                    report.warnings.iter().any(|w| w.contains(&p.name)),
                    "{report:?}"
                );
            }
        }
    }
}
