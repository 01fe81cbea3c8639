//! The star-camera difference on a two-state model identified from the residuals, and
//! combined as the reconstruction combines its passes (the full state, angles and bias),
//! not as eq. 4 combines two independent angle errors.
//!
//! Why: eq. 4 is the error of an inverse-variance average of two *independent angle*
//! estimates. `reconstruct` averages the full state (angles and gyro biases, with their
//! correlations; `filter::combine`): what the two passes' biases say about the rate
//! error corrects the angles, so the averaged solution is better than eq. 4 of its own
//! passes. Measured on 6 h LD simulations with the truth (examples/
//! star_camera_diagnostic.rs): eq. 4 fed with the *true* forward and backward error
//! curves gives 10.95″ against a parent difference of 10.40″ (white noise) and 14.17″
//! against 11.48″ (full noise, calibrated); the passes' errors are nearly uncorrelated
//! (|ρ| < 0.2), so the excess is the combination, not the curves.
//!
//! What: per sky axis, a one-axis Kalman model of what the filter tracks, the angle θ
//! and a rate bias b:
//!
//! - θ' = b + w_θ (angle random walk, `a` rad²/s: the gyro white noise and whatever
//!   else grows like it), b' = w_b (rate random walk, `q` rad²/s³: the bias drift);
//! - a star-camera solution measures θ with the solution's own σsc at each time the
//!   filter used one (the residuals' own times, so missed solutions and uneven
//!   turnarounds are as in the flight);
//! - the forward model filter predicts each forward residual's variance `P_θθ⁻ + σsc²`,
//!   the backward one each backward residual's; `a` and `q` are the maximum-likelihood
//!   fit of those variances to the residuals themselves (Gaussian residuals; a grid in
//!   log a, log q refined by a pattern search);
//! - at every sample of a selected throw the two model passes are combined by inverse
//!   covariance over (θ, b), as `reconstruct` does, and eq. 3 is the mean of the
//!   combined `P_θθ` over the samples. With `q = 0` and a long flight this is appendix A.
//!
//! The same model combined over the angle alone (`P_F·P_B/(P_F+P_B)`, eq. 4 on the
//! model's curves) is kept beside it: what a reconstruction with `"combination":
//! "angles"` (the paper's average) should show.

use crate::eval::metrics::AxisRms;
use crate::eval::star_camera::ResidualSample;
use crate::eval::throws::Throw;
use crate::model::search::grid_pattern_newton;
use crate::model::time::Timestamp;

/// A symmetric 2×2 covariance of (θ, b): `[P_θθ, P_θb, P_bb]`.
type Cov = [f64; 3];

/// The model filter's prior: (0.1 rad)² on the angle, (100″/s)² on the bias.
const PRIOR: Cov = [1e-2, 0.0, 2.35e-7];

/// `F·P·Fᵀ + Q` for a step of `dt` (negative: the backward pass), with the white
/// angle noise `a` and the bias random walk `q`.
fn propagate(p: &Cov, dt: f64, a: f64, q: f64) -> Cov {
    let h = dt.abs();
    [
        p[0] + 2.0 * dt * p[1] + dt * dt * p[2] + a * h + q * h * h * h / 3.0,
        p[1] + dt * p[2] + dt.signum() * q * h * h / 2.0,
        p[2] + q * h,
    ]
}

/// The update by a measurement of θ with variance `r`: the posterior and the
/// innovation variance.
fn update(p: &Cov, r: f64) -> (Cov, f64) {
    let s = p[0] + r;
    let (k0, k1) = (p[0] / s, p[1] / s);
    ([p[0] - k0 * p[0], p[1] - k0 * p[1], p[2] - k1 * p[1]], s)
}

/// The inverse-covariance combination's `P_θθ` over (θ, b), and over θ alone.
fn combined(f: &Cov, b: &Cov) -> (f64, f64) {
    let s = [f[0] + b[0], f[1] + b[1], f[2] + b[2]];
    let det = s[0] * s[2] - s[1] * s[1];
    // (P_F·S⁻¹·P_F)_θθ with S⁻¹ = [s2, −s1; −s1, s0]/det and P_F's first row (f0, f1).
    let reduction = (f[0] * f[0] * s[2] - 2.0 * f[0] * f[1] * s[1] + f[1] * f[1] * s[0]) / det;
    let full = if det > 0.0 && det.is_finite() {
        (f[0] - reduction).max(0.0)
    } else {
        f[0] * b[0] / (f[0] + b[0])
    };
    (full, f[0] * b[0] / (f[0] + b[0]))
}

/// One solution as the model sees it on one axis.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct ModelSolution {
    /// Time, s from any origin, sorted.
    pub t_s: f64,
    /// The solution's own σsc², rad².
    pub sigma_sc2_rad2: f64,
    /// The forward residual (None: not counted, e.g. warm-up).
    pub forward_rad: Option<f64>,
    /// The backward residual.
    pub backward_rad: Option<f64>,
    /// A pass starts here (forward: the first solution or after a restart, i.e. the
    /// filter wrote no forward residual; backward likewise).
    pub forward_start: bool,
    pub backward_start: bool,
}

/// The model passes: posteriors after each solution, and the negative log-likelihood
/// of the residuals counted.
struct Passes {
    forward: Vec<Cov>,
    backward: Vec<Cov>,
    nll: f64,
    n: usize,
}

fn passes(solutions: &[ModelSolution], a: f64, q: f64) -> Passes {
    let n = solutions.len();
    let (mut forward, mut backward) = (vec![PRIOR; n], vec![PRIOR; n]);
    let (mut nll, mut count) = (0.0, 0);
    let mut term = |s: f64, d: f64| {
        nll += 0.5 * (s.ln() + d * d / s);
        count += 1;
    };
    let mut p = PRIOR;
    for (i, sol) in solutions.iter().enumerate() {
        p = if i == 0 || sol.forward_start {
            PRIOR
        } else {
            propagate(&p, sol.t_s - solutions[i - 1].t_s, a, q)
        };
        let (post, s) = update(&p, sol.sigma_sc2_rad2);
        if let Some(d) = sol.forward_rad {
            term(s, d);
        }
        p = post;
        forward[i] = post;
    }
    for i in (0..n).rev() {
        let sol = &solutions[i];
        p = if i == n - 1 || sol.backward_start {
            PRIOR
        } else {
            propagate(&p, sol.t_s - solutions[i + 1].t_s, a, q)
        };
        let (post, s) = update(&p, sol.sigma_sc2_rad2);
        if let Some(d) = sol.backward_rad {
            term(s, d);
        }
        p = post;
        backward[i] = post;
    }
    Passes {
        forward,
        backward,
        nll,
        n: count,
    }
}

/// The fitted model of one axis.
#[derive(Copy, Clone, Debug, PartialEq, serde::Serialize)]
pub struct AxisModel {
    /// Angle random walk, rad²/s.
    pub a_rad2_per_s: f64,
    /// Bias random walk, rad²/s³.
    pub q_rad2_per_s3: f64,
    /// Residuals fitted (forward and backward).
    pub n_residuals: usize,
    /// The fit's negative log-likelihood, and that of the best law without the bias
    /// drift (q → 0): their difference tells how strongly the residuals ask for it.
    pub nll: f64,
    pub nll_without_drift: f64,
}

/// The log-space bounds of the fit: a in [1e-4, 1e5] ″²/s, q in [1e-12, 1e3] ″²/s³.
pub(crate) const LN_ARCSEC2: f64 = -24.473_832_178_970_024; // ln((π/648000)²)
const LN_A: (f64, f64) = (
    -9.210_340_371_976_184 + LN_ARCSEC2,
    11.512_925_464_970_229 + LN_ARCSEC2,
);
const LN_Q: (f64, f64) = (
    -27.631_021_115_928_547 + LN_ARCSEC2,
    6.907_755_278_982_137 + LN_ARCSEC2,
);

/// Fits `a` and `q` of one axis to its residuals (maximum likelihood). None without
/// residuals.
pub fn fit_axis(solutions: &[ModelSolution]) -> Option<AxisModel> {
    let nll = |ln_a: f64, ln_q: f64| passes(solutions, ln_a.exp(), ln_q.exp()).nll;
    let n = passes(solutions, 1e-10, 0.0).n;
    if n == 0 {
        return None;
    }
    let (value, ln_a, ln_q) = grid_pattern_newton(&nll, LN_A, LN_Q);
    let (without, _, _) = grid_pattern_newton(&nll, LN_A, (LN_Q.0, LN_Q.0));
    Some(AxisModel {
        a_rad2_per_s: ln_a.exp(),
        q_rad2_per_s3: ln_q.exp(),
        n_residuals: n,
        nll: value,
        nll_without_drift: without,
    })
}

/// The model's mean combined variance over the samples of `throws`: `(Σ full-state,
/// Σ angles-only, n)`. `times` are the solutions' log times (as `solutions`).
fn throw_sums(
    solutions: &[ModelSolution],
    times: &[Timestamp],
    model: &AxisModel,
    sample_times: &[Timestamp],
    throws: &[Throw],
) -> (f64, f64, usize) {
    let p = passes(solutions, model.a_rad2_per_s, model.q_rad2_per_s3);
    let (a, q) = (model.a_rad2_per_s, model.q_rad2_per_s3);
    let (mut full, mut angles, mut n) = (0.0, 0.0, 0);
    for throw in throws {
        // The last solution at the throw's start, the first at its end.
        let Some(i) = times.partition_point(|&t| t <= throw.start).checked_sub(1) else {
            continue;
        };
        let j = times.partition_point(|&t| t < throw.end);
        if j >= times.len() || times[i] != throw.start || times[j] != throw.end {
            continue;
        }
        let length_s = throw.end.seconds_since(throw.start);
        for &t in &sample_times[throw.sample_range(sample_times)] {
            let s = throw.offset_s(t);
            let f = propagate(&p.forward[i], s, a, q);
            let b = propagate(&p.backward[j], s - length_s, a, q);
            let (v, w) = combined(&f, &b);
            full += v;
            angles += w;
            n += 1;
        }
    }
    (full, angles, n)
}

/// The two-state star-camera difference: per axis the fitted model, and eq. 3 of its
/// full-state (and angles-only) combination over the throws.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct TwoStateDifference {
    pub dec: AxisModel,
    pub cross_dec: AxisModel,
    /// The full-state combination (as `reconstruct` averages), rad.
    pub rms: AxisRms,
    /// The same model combined over the angle alone (eq. 4 on its curves), rad.
    pub rms_angles_only: AxisRms,
    pub n_samples: usize,
}

/// The model's solutions on one axis from the evaluation's residuals: `raw` as the
/// filter wrote them (a missing forward residual marks a pass start), `counted` with
/// the warm-up left out. Sorted by time; returns the times too.
pub fn model_solutions(
    times: &[Timestamp],
    raw: &[ResidualSample],
    counted: &[ResidualSample],
    axis: usize,
) -> (Vec<Timestamp>, Vec<ModelSolution>) {
    let mut order: Vec<usize> = (0..times.len().min(raw.len()).min(counted.len())).collect();
    order.sort_by_key(|&k| times[k]);
    let Some(&first) = order.first() else {
        return (Vec::new(), Vec::new());
    };
    let origin = times[first];
    let solutions = order
        .iter()
        .map(|&k| {
            let sc = raw[k].sigma_sc_rad[axis];
            ModelSolution {
                t_s: times[k].seconds_since(origin),
                sigma_sc2_rad2: sc * sc,
                forward_rad: counted[k].forward.map(|(_, d)| d[axis]),
                backward_rad: counted[k].backward.map(|(_, d)| d[axis]),
                forward_start: raw[k].forward.is_none(),
                backward_start: raw[k].backward.is_none(),
            }
        })
        .collect();
    (order.iter().map(|&k| times[k]).collect(), solutions)
}

/// Fits both axes and averages their combinations over the samples of `throws`. None
/// without residuals or samples.
pub fn two_state_difference(
    times: &[Timestamp],
    raw: &[ResidualSample],
    counted: &[ResidualSample],
    sample_times: &[Timestamp],
    throws: &[Throw],
) -> Option<TwoStateDifference> {
    let mut models = Vec::with_capacity(2);
    let mut sums = Vec::with_capacity(2);
    for axis in 0..2 {
        let (t, solutions) = model_solutions(times, raw, counted, axis);
        let model = fit_axis(&solutions)?;
        sums.push(throw_sums(&solutions, &t, &model, sample_times, throws));
        models.push(model);
    }
    let n = sums[0].2;
    Some(TwoStateDifference {
        dec: models[0],
        cross_dec: models[1],
        rms: AxisRms::from_sums(sums[0].0, sums[1].0, n)?,
        rms_angles_only: AxisRms::from_sums(sums[0].1, sums[1].1, n)?,
        n_samples: n,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::theory::appendix_a_rms_rad;
    use crate::model::units::arcsec_to_rad;
    use approx::assert_relative_eq;

    /// Solutions every `period_s` for `duration_s`, each σsc, with residuals of exactly
    /// the model's predicted σ (alternating sign) for `a` and `q`: the likelihood's
    /// optimum is then (a, q) itself.
    fn exact(period_s: f64, duration_s: f64, sc: f64, a: f64, q: f64) -> Vec<ModelSolution> {
        let n = (duration_s / period_s) as usize + 1;
        let mut solutions: Vec<ModelSolution> = (0..n)
            .map(|k| ModelSolution {
                // Uneven turnarounds: 37 s and 43 s alternately around the period.
                t_s: period_s * k as f64 + if k % 2 == 1 { -3.0 } else { 0.0 },
                sigma_sc2_rad2: sc * sc,
                forward_rad: None,
                backward_rad: None,
                forward_start: k == 0,
                backward_start: k == n - 1,
            })
            .collect();
        let mut p = PRIOR;
        for i in 0..n {
            if i > 0 {
                p = propagate(&p, solutions[i].t_s - solutions[i - 1].t_s, a, q);
                let (_, s) = update(&p, sc * sc);
                solutions[i].forward_rad = Some(if i % 2 == 0 { 1.0 } else { -1.0 } * s.sqrt());
            }
            p = update(&p, sc * sc).0;
        }
        p = PRIOR;
        for i in (0..n).rev() {
            if i < n - 1 {
                p = propagate(&p, solutions[i].t_s - solutions[i + 1].t_s, a, q);
                let (_, s) = update(&p, sc * sc);
                solutions[i].backward_rad = Some(if i % 2 == 0 { -1.0 } else { 1.0 } * s.sqrt());
            }
            p = update(&p, sc * sc).0;
        }
        solutions
    }

    #[test]
    fn the_fit_recovers_the_model_that_made_the_residuals() {
        let sc = arcsec_to_rad(1.5);
        let (a, q) = (arcsec_to_rad(4.0).powi(2), arcsec_to_rad(0.05).powi(2));
        let solutions = exact(40.0, 6.0 * 3600.0, sc, a, q);
        let model = fit_axis(&solutions).expect("residuals");
        assert_eq!(model.n_residuals, 2 * (solutions.len() - 1));
        assert_relative_eq!(model.a_rad2_per_s, a, max_relative = 1e-3);
        assert_relative_eq!(model.q_rad2_per_s3, q, max_relative = 1e-2);
        // Without the drift the fit is worse, but only just: with solutions only at
        // 37 s and 43 s the residuals barely tell a random walk from a drift (Δ ≈ 0.5).
        assert!(model.nll_without_drift > model.nll + 0.1);
        // White noise: the drift found adds nothing over a throw (q·T³/3 ≪ a·T).
        let white = fit_axis(&exact(40.0, 6.0 * 3600.0, sc, a, 0.0)).expect("residuals");
        assert_relative_eq!(white.a_rad2_per_s, a, max_relative = 1e-3);
        assert!(white.q_rad2_per_s3 * 40.0 * 40.0 / 3.0 < 1e-3 * a);
        assert!(white.nll_without_drift - white.nll < 1e-3);
    }

    #[test]
    fn white_noise_on_regular_throws_combines_to_appendix_a() {
        // a = σθ0²·f with σθ0 = 0.4″ at 100.16 Hz, solutions every 40 s: once the bias
        // is known (q = 0, hours of solutions), the full-state and the angles-only
        // combinations are the same and equal appendix A.
        let rate = 100.16;
        let sigma_theta0 = arcsec_to_rad(0.4);
        let a = sigma_theta0 * sigma_theta0 * rate;
        let sc = arcsec_to_rad(1.5);
        let start = Timestamp(1_356_739_200_000_000_000);
        let at = |s: f64| Timestamp(start.0 + (s * 1e9).round() as u64);
        let n = 541;
        let times: Vec<Timestamp> = (0..n).map(|k| at(40.0 * k as f64)).collect();
        let raw: Vec<ResidualSample> = (0..n)
            .map(|k| ResidualSample {
                forward: (k > 0).then_some((40.0, [0.0; 2])),
                backward: (k < n - 1).then_some((40.0, [0.0; 2])),
                sigma_sc_rad: [sc; 2],
                ..ResidualSample::default()
            })
            .collect();
        let (t, solutions) = model_solutions(&times, &raw, &raw, 0);
        assert_eq!(t, times);
        let model = AxisModel {
            a_rad2_per_s: a,
            q_rad2_per_s3: 0.0,
            n_residuals: 0,
            nll: 0.0,
            nll_without_drift: 0.0,
        };
        // The middle throw, sampled at 100.16 Hz.
        let k = n / 2;
        let throw = Throw {
            index: k,
            start: times[k],
            end: times[k + 1],
            length_s: 40.0,
        };
        let samples: Vec<Timestamp> = (1..4007)
            .map(|i| at(40.0 * k as f64 + i as f64 / rate))
            .collect();
        let (full, angles, m) = throw_sums(&solutions, &t, &model, &samples, &[throw]);
        assert_eq!(m, 4006);
        let want = appendix_a_rms_rad(40.0 * rate, sigma_theta0, sc);
        assert_relative_eq!((full / m as f64).sqrt(), want, max_relative = 2e-3);
        assert_relative_eq!((angles / m as f64).sqrt(), want, max_relative = 2e-3);
    }

    #[test]
    fn the_full_state_combination_beats_the_angles_alone_with_a_drifting_bias() {
        // Forward and backward both uncertain in the bias, correlated with the angle:
        // the full-state average is better than eq. 4 on the angles.
        let f = [4.0, 1.0, 1.0];
        let b = [4.0, -1.0, 1.0];
        let (full, angles) = combined(&f, &b);
        assert_relative_eq!(angles, 2.0);
        // S = [8, 0, 2]: reduction = (16·2 + 1·8)/16 = 2.5, so 4 − 2.5.
        assert_relative_eq!(full, 1.5);
        // Propagation: θ' = b, F·P·Fᵀ + Q over 2 s, and back.
        let p = propagate(&[1.0, 0.0, 1.0], 2.0, 0.5, 0.0);
        assert_relative_eq!(p[0], 1.0 + 4.0 + 1.0);
        assert_relative_eq!(p[1], 2.0);
        let back = propagate(&[1.0, 0.0, 1.0], -2.0, 0.5, 0.0);
        assert_relative_eq!(back[1], -2.0);
    }
}
