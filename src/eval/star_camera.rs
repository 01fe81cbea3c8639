//! The star-camera difference method (paper §7, eqs. 4–6, figs. 9–10; conventions §5):
//! the RMS on a throw from the filter's residuals alone, never the truth, so it works on
//! flight data.
//!
//! 1. At each solution the filter used, the solution minus the forward prediction before
//!    the update is binned by the time t since the previous solution, the backward one by
//!    the time until the next, in 2.5 s bins.
//! 2. In a bin, σ_tF² is the mean square of the residuals less the solutions' own σsc²
//!    (the residual is prediction error plus solution error). The mean square is taken
//!    about zero, not about the bin's mean: a mean offset is an error too, and the two
//!    agree when the residuals average to zero (the paper's "standard deviation").
//! 3. Where bins are empty (on the LD motion solutions fall only near the turnarounds),
//!    σ_tF² comes from the growth law `σ_tF²(t) = σsc² + a·t + b·t²` (random walk, then
//!    bias-like) fitted to the bins there are by weighted least squares (bins beyond
//!    the throws, after a missed solution, included), with the random walk alone when b
//!    is not determined: fewer than three bins, a law that would dip below σsc², or b
//!    under twice its σ — on this curve, and on the four curves (Dec and cross-Dec,
//!    forward and backward) pooled, since a curve of a 6 h LD flight alone rarely tells
//!    a bias-like term of the size the full-noise case leaves from chance.
//! 4. The curve runs through the bins' values (at the mean t of a measured bin's
//!    residuals, at the centre of a fitted one), linearly in between.
//! 5. On a throw of length T, eq. 4 combines the forward and backward curves,
//!    `σ_t² = σ_tF²·σ_(T−t)B² / (σ_tF² + σ_(T−t)B²)`; eq. 6, the paper's stand-in with the
//!    forward curve for both, is kept beside it. The RMS is eq. 3 over the samples of the
//!    selected throws, each at its own length.
//!
//! This is conventions §5's definition, the paper's figure: the report keeps it as
//! `star_camera_difference.paper_eq4`, beside the headline of [`crate::eval::six_state`]
//! (all three axes' residuals through the filter's own gains, combined as
//! `reconstruct` averages; `star_camera_difference.rms_arcsec`), which models what the
//! table below says eq. 4 misses; the two-state figure of [`crate::eval::smoother`] is
//! under `star_camera_difference.diagnostics.two_state`.
//!
//! **How far it is from the parent difference, and why** (6 h LD flights, seed 4,
//! `--throw-tolerance 5`, 247 throws; decomposed with the truth by
//! `examples/star_camera_diagnostic.rs`, never inside the method):
//!
//! | | white noise | full noise, `--calibrate` |
//! |---|---|---|
//! | parent difference (full-state average, the default) | 10.40″ | 11.48″ |
//! | parent difference, `"combination": "angles"` | 10.40″ | 13.28″ |
//! | eq. 4 on the *true* forward/backward curves | 10.95″ | 14.17″ |
//! | this method (eq. 4 on the fitted curves) | 11.40″ | 16.55″ |
//! | two-state model ([`crate::eval::smoother`]) | 11.29″ | 15.61″ |
//!
//! - The residuals are right: per bin their mean square matches the true prediction
//!   error before the update to < 1 % (the σsc² subtracted is 2.25″² of ~800″²); none
//!   rejected, one warm-up residual left out each way.
//! - The passes are nearly independent per axis, |ρ(F, B)| < 0.2 at every t: eq. 4's
//!   independence is not what fails, and no cancellation of anti-correlated errors
//!   happens in the average (the per-throw rate error that would cause it would show as
//!   ρ ≈ −0.5 mid-throw).
//! - Eq. 4 is the error of a per-axis average of two independent angle errors; the
//!   reconstruction averages the 3 × 3 angle covariance (cross-Dec and roll residuals are
//!   correlated, ρ ≈ 0.56 at 40 s: a rate error about the scan axis moves both) and, by
//!   default, the bias states too. Even fed the true curves, eq. 4 overstates the
//!   average by 5 % (white noise: roll coupling) and 23 % (full noise: 7 % roll, 16 %
//!   the bias states' information).
//! - The growth law adds the rest: fitted where the residuals are (≈ 35–45 s, 80 s,
//!   120 s), its random-walk-like shape overstates the true curve early in the throw
//!   (full noise, Dec forward: 18.9″ vs 11.7″ at 5 s, 25.4″ vs 16.9″ at 10 s, right at
//!   40 s), +4 % (white) and +17 % (full).
//!
//! So 10 % is reached on white noise only just (+9.6 %, two-state +8.5 %; seed 5:
//! +10.1 % and +9.8 %), and not on full noise
//! (+44 %, two-state +36 %); the full-noise gap is mostly the reconstruction's use of
//! correlations eq. 4 has no place for, not a fault in the residuals.

use crate::eval::metrics::AxisRms;
use crate::eval::throws::Throw;
use crate::model::time::Timestamp;

/// The paper's bin width, s.
pub const BIN_WIDTH_S: f64 = 2.5;

/// One residual as the method reads it: both directions, both sky axes.
#[derive(Copy, Clone, Debug, Default, PartialEq)]
pub struct ResidualSample {
    /// Time since the previous solution used, s, and solution minus forward prediction
    /// `[dDec, dxDec]`, rad; None for the first solution or when left out (warm-up).
    pub forward: Option<(f64, [f64; 2])>,
    /// Time until the next solution used, s, and solution minus backward prediction.
    pub backward: Option<(f64, [f64; 2])>,
    /// The solution's own σ `[dec, cross-dec]`, rad.
    pub sigma_sc_rad: [f64; 2],
    /// The roll residuals (solution minus forward / backward prediction), rad, and the
    /// solution's own roll σ: read by [`crate::eval::six_state`] only.
    pub forward_roll_rad: Option<f64>,
    pub backward_roll_rad: Option<f64>,
    pub sigma_sc_roll_rad: Option<f64>,
}

/// One residual on one axis in one direction.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Innovation {
    /// Time since the previous (forward) or until the next (backward) solution, s.
    pub t_s: f64,
    /// The residual, rad.
    pub d_rad: f64,
    /// The solution's own σ on this axis, rad.
    pub sigma_sc_rad: f64,
}

/// Where a bin's value comes from.
#[derive(Copy, Clone, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BinSource {
    /// From the residuals in it.
    Measured,
    /// From the fitted growth law (too few residuals in it).
    Fitted,
}

/// One 2.5 s bin of a σ_tF (or σ_tB) curve.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Bin {
    /// The bin's span, s.
    pub t_lo_s: f64,
    pub t_hi_s: f64,
    /// Residuals in it.
    pub n: usize,
    /// Their mean t, s.
    pub mean_t_s: Option<f64>,
    /// Their mean, rad.
    pub mean_rad: Option<f64>,
    /// Their mean square, rad².
    pub mean_square_rad2: Option<f64>,
    /// Their solutions' mean σsc², rad².
    pub sigma_sc2_rad2: Option<f64>,
    /// Mean square less σsc², rad² (negative only by scatter).
    pub measured_rad2: Option<f64>,
    /// What the combination uses: the measured value (≥ 0), or the fit at mid-bin, rad².
    pub variance_rad2: f64,
    /// Which of the two it is.
    pub source: BinSource,
}

/// The growth law's terms.
#[derive(Copy, Clone, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum GrowthModel {
    /// `σsc² + a·t`: gyro white noise (σ ∝ √t).
    RandomWalk,
    /// `σsc² + a·t + b·t²`: white noise plus a bias-like error (σ ∝ t).
    RandomWalkAndBias,
}

/// One candidate of the growth law: a and b with their 1σ.
#[derive(Copy, Clone, Debug, PartialEq, serde::Serialize)]
pub struct Terms {
    /// rad²/s.
    pub a_rad2_per_s: f64,
    pub a_sigma_rad2_per_s: f64,
    /// rad²/s² (0 for the random walk).
    pub b_rad2_per_s2: f64,
    pub b_sigma_rad2_per_s2: f64,
}

impl Terms {
    /// A physical two-term law: b > 0 and a ≥ 0 (it never dips below σsc²).
    fn is_physical(&self) -> bool {
        self.b_rad2_per_s2 > 0.0 && self.a_rad2_per_s >= 0.0
    }

    /// Physical and b at least twice its σ.
    fn is_determined(&self) -> bool {
        self.is_physical() && self.b_rad2_per_s2 >= 2.0 * self.b_sigma_rad2_per_s2
    }
}

/// How the model of a curve was chosen.
#[derive(Copy, Clone, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ModelChoice {
    /// By this curve's own b (b ≥ 2σ_b).
    ThisCurve,
    /// By the four curves' pooled b (Dec and cross-Dec, forward and backward, share
    /// the gyros: together they tell a bias-like term from chance where one cannot).
    Pooled,
}

/// The fitted `σ_tF²(t) = σsc² + a·t + b·t²`.
#[derive(Copy, Clone, Debug, PartialEq, serde::Serialize)]
pub struct GrowthFit {
    pub model: GrowthModel,
    pub choice: ModelChoice,
    /// σsc², the mean over the residuals used, rad².
    pub intercept_rad2: f64,
    /// The terms in use.
    pub a_rad2_per_s: f64,
    pub a_sigma_rad2_per_s: f64,
    pub b_rad2_per_s2: f64,
    pub b_sigma_rad2_per_s2: f64,
    /// The random walk alone (always fitted).
    pub random_walk: Terms,
    /// The two-term fit (None with fewer than 3 bins at t > 0, or singular).
    pub two_term: Option<Terms>,
    /// Measured bins it was fitted to.
    pub bins_used: usize,
}

impl GrowthFit {
    /// `σsc² + a·t + b·t²`, rad².
    pub fn variance_rad2(&self, t_s: f64) -> f64 {
        self.intercept_rad2 + self.a_rad2_per_s * t_s + self.b_rad2_per_s2 * t_s * t_s
    }

    /// Uses the two-term law when `bias_like` and it is physical, else the random walk.
    fn select(&mut self, bias_like: bool, choice: ModelChoice) {
        let (model, terms) = match self.two_term {
            Some(t) if bias_like && t.is_physical() => (GrowthModel::RandomWalkAndBias, t),
            _ => (GrowthModel::RandomWalk, self.random_walk),
        };
        self.model = model;
        self.choice = choice;
        self.a_rad2_per_s = terms.a_rad2_per_s;
        self.a_sigma_rad2_per_s = terms.a_sigma_rad2_per_s;
        self.b_rad2_per_s2 = terms.b_rad2_per_s2;
        self.b_sigma_rad2_per_s2 = terms.b_sigma_rad2_per_s2;
    }
}

/// A σ_tF² (or σ_tB²) curve: bins of measured or fitted values.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct GrowthCurve {
    pub bin_width_s: f64,
    pub bins: Vec<Bin>,
    pub fit: GrowthFit,
    /// Residuals binned, and those beyond the last bin (left out).
    pub n_residuals: usize,
    pub n_beyond: usize,
    /// `(t, σ²)` through which the curve is interpolated: each bin's value at its
    /// residuals' mean t (measured) or at its centre (fitted).
    #[serde(skip)]
    nodes: Vec<(f64, f64)>,
}

impl GrowthCurve {
    /// σ² at `t_s`, rad²: linear between the bins' nodes; from the intercept σsc² at
    /// t = 0 up to the first node; beyond the last, the last node plus the fitted law's
    /// growth from there.
    pub fn variance_rad2(&self, t_s: f64) -> f64 {
        let t_s = t_s.max(0.0);
        let (Some(&first), Some(&last)) = (self.nodes.first(), self.nodes.last()) else {
            return self.fit.variance_rad2(t_s).max(0.0);
        };
        if t_s >= last.0 {
            let growth = self.fit.variance_rad2(t_s) - self.fit.variance_rad2(last.0);
            return (last.1 + growth).max(0.0);
        }
        let k = self.nodes.partition_point(|n| n.0 <= t_s);
        let (lo, hi) = if k == 0 {
            ((0.0, self.fit.intercept_rad2), first)
        } else {
            (self.nodes[k - 1], self.nodes[k])
        };
        let span = hi.0 - lo.0;
        if span <= 0.0 {
            return hi.1;
        }
        (lo.1 + (hi.1 - lo.1) * (t_s - lo.0) / span).max(0.0)
    }

    /// Re-chooses the model (`bias_like`: the two-term law where it is physical) and
    /// refills the fitted bins and the nodes.
    pub fn choose(&mut self, bias_like: bool, choice: ModelChoice) {
        self.fit.select(bias_like, choice);
        self.refill();
    }

    /// Fitted bins from the fit; nodes from the bins.
    fn refill(&mut self) {
        for bin in &mut self.bins {
            if bin.source == BinSource::Fitted {
                bin.variance_rad2 = self
                    .fit
                    .variance_rad2(0.5 * (bin.t_lo_s + bin.t_hi_s))
                    .max(0.0);
            }
        }
        self.nodes = self
            .bins
            .iter()
            .map(|b| {
                let t = match (b.source, b.mean_t_s) {
                    (BinSource::Measured, Some(t)) => t,
                    _ => 0.5 * (b.t_lo_s + b.t_hi_s),
                };
                (t, b.variance_rad2)
            })
            .collect();
    }

    /// Bins measured and fitted.
    pub fn counts(&self) -> (usize, usize) {
        let measured = self
            .bins
            .iter()
            .filter(|b| b.source == BinSource::Measured)
            .count();
        (measured, self.bins.len() - measured)
    }
}

/// How to bin.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct CurveOptions {
    /// Bin width, s (paper: 2.5 s).
    pub bin_width_s: f64,
    /// A bin with fewer residuals is treated as empty and fitted.
    pub min_per_bin: usize,
    /// The curve covers at least [0, t_max_s) (rounded up to whole bins), s.
    pub t_max_s: f64,
    /// Bins extend beyond `t_max_s` to the longest residual t up to this, s: residuals
    /// after a missed solution (~80 s on the LD motion) pin the growth law's curvature
    /// where solutions fall only at the turnarounds. They enter the fit, not the throws.
    pub fit_up_to_s: f64,
}

impl Default for CurveOptions {
    fn default() -> Self {
        CurveOptions {
            bin_width_s: BIN_WIDTH_S,
            min_per_bin: 3,
            t_max_s: 41.0,
            fit_up_to_s: 0.0,
        }
    }
}

/// Bins `innovations` and fits the growth law (steps 1–4 of the module docs). None
/// when no bin has enough residuals to measure.
pub fn growth_curve(innovations: &[Innovation], options: &CurveOptions) -> Option<GrowthCurve> {
    let width_s = options.bin_width_s;
    if !(width_s.is_finite() && width_s > 0.0 && options.t_max_s.is_finite()) {
        return None;
    }
    let beyond_bins = innovations
        .iter()
        .map(|i| i.t_s)
        .filter(|t| t.is_finite() && *t >= options.t_max_s && *t < options.fit_up_to_s)
        .map(|t| (t / width_s).floor() as usize + 1)
        .max()
        .unwrap_or(0);
    let n_bins = ((options.t_max_s / width_s).ceil() as usize)
        .max(beyond_bins)
        .max(1);
    // Per bin: n, Σt, Σd, Σd², Σσsc².
    let mut sums = vec![(0_usize, 0.0, 0.0, 0.0, 0.0); n_bins];
    let (mut n_residuals, mut n_beyond) = (0, 0);
    let mut sigma_sc2_sum = 0.0;
    for i in innovations {
        if !(i.t_s.is_finite() && i.d_rad.is_finite() && i.t_s >= 0.0) {
            continue;
        }
        let index = (i.t_s / width_s).floor() as usize;
        let Some(s) = sums.get_mut(index) else {
            n_beyond += 1;
            continue;
        };
        let sc2 = i.sigma_sc_rad * i.sigma_sc_rad;
        *s = (
            s.0 + 1,
            s.1 + i.t_s,
            s.2 + i.d_rad,
            s.3 + i.d_rad * i.d_rad,
            s.4 + sc2,
        );
        sigma_sc2_sum += sc2;
        n_residuals += 1;
    }
    let bins: Vec<Bin> = sums
        .iter()
        .enumerate()
        .map(|(k, &(n, st, sd, sd2, ssc))| {
            let per = |sum: f64| (n > 0).then(|| sum / n as f64);
            let measured_rad2 = per(sd2 - ssc);
            let enough = n >= options.min_per_bin.max(1);
            Bin {
                t_lo_s: width_s * k as f64,
                t_hi_s: width_s * (k + 1) as f64,
                n,
                mean_t_s: per(st),
                mean_rad: per(sd),
                mean_square_rad2: per(sd2),
                sigma_sc2_rad2: per(ssc),
                measured_rad2,
                variance_rad2: measured_rad2.unwrap_or(0.0).max(0.0),
                source: if enough {
                    BinSource::Measured
                } else {
                    BinSource::Fitted
                },
            }
        })
        .collect();
    let measured: Vec<&Bin> = bins
        .iter()
        .filter(|b| b.source == BinSource::Measured)
        .collect();
    if measured.is_empty() {
        return None;
    }
    let intercept_rad2 = sigma_sc2_sum / n_residuals.max(1) as f64;
    let fit = fit_growth(&measured, intercept_rad2);
    let mut curve = GrowthCurve {
        bin_width_s: width_s,
        bins,
        fit,
        n_residuals,
        n_beyond,
        nodes: Vec::new(),
    };
    let determined = curve.fit.two_term.is_some_and(|t| t.is_determined());
    curve.choose(determined, ModelChoice::ThisCurve);
    Some(curve)
}

/// One measured bin as the fit sees it: t, y = σ_tF² − σsc², n, and the raw residual
/// variance's σsc² part.
struct FitPoint {
    t_s: f64,
    y_rad2: f64,
    n: f64,
    sigma_sc2_rad2: f64,
}

/// Weighted least squares of `y = a·t + b·t²` (step 3). The weight of a bin is the
/// inverse variance of a mean square of n Gaussian residuals, `n / (2·V²)`, with V the
/// model's residual variance, iterated from the measured one.
fn fit_growth(measured: &[&Bin], intercept_rad2: f64) -> GrowthFit {
    let points: Vec<FitPoint> = measured
        .iter()
        .map(|b| FitPoint {
            t_s: b.mean_t_s.unwrap_or(0.5 * (b.t_lo_s + b.t_hi_s)),
            y_rad2: b.measured_rad2.unwrap_or(0.0) - intercept_rad2,
            n: b.n as f64,
            sigma_sc2_rad2: b.sigma_sc2_rad2.unwrap_or(0.0),
        })
        .collect();
    let floor_rad2 = 1e-6 * intercept_rad2.max(f64::MIN_POSITIVE)
        + points
            .iter()
            .map(|p| p.y_rad2.abs())
            .fold(0.0, f64::max)
            .max(f64::MIN_POSITIVE)
            * 1e-9;
    let weights = |model: &dyn Fn(f64) -> f64| -> Vec<f64> {
        points
            .iter()
            .map(|p| {
                let v = (model(p.t_s) + intercept_rad2 + p.sigma_sc2_rad2).max(floor_rad2);
                p.n / (2.0 * v * v)
            })
            .collect()
    };
    // The measured values start the iteration.
    let mut w: Vec<f64> = {
        let measured_y: Vec<f64> = points.iter().map(|p| p.y_rad2).collect();
        points
            .iter()
            .zip(&measured_y)
            .map(|(p, y)| {
                let v = (y + intercept_rad2 + p.sigma_sc2_rad2).max(floor_rad2);
                p.n / (2.0 * v * v)
            })
            .collect()
    };
    let distinct_t = points.iter().filter(|p| p.t_s > 0.0).count();
    let mut two_term: Option<(f64, f64, f64, f64)> = None;
    if distinct_t >= 3 {
        for _ in 0..4 {
            let Some((a, b, sa, sb)) = solve_two_term(&points, &w) else {
                two_term = None;
                break;
            };
            two_term = Some((a, b, sa, sb));
            w = weights(&|t| a * t + b * t * t);
        }
    }
    // The random walk alone.
    let mut random_walk = Terms {
        a_rad2_per_s: 0.0,
        a_sigma_rad2_per_s: f64::INFINITY,
        b_rad2_per_s2: 0.0,
        b_sigma_rad2_per_s2: 0.0,
    };
    let mut w = weights(&|_| 0.0);
    for _ in 0..4 {
        let (s_tt, s_ty) = points.iter().zip(&w).fold((0.0, 0.0), |(tt, ty), (p, w)| {
            (tt + w * p.t_s * p.t_s, ty + w * p.t_s * p.y_rad2)
        });
        if s_tt <= 0.0 {
            // Only a bin at t = 0: nothing grows.
            break;
        }
        random_walk.a_rad2_per_s = (s_ty / s_tt).max(0.0);
        random_walk.a_sigma_rad2_per_s = 1.0 / s_tt.sqrt();
        let a = random_walk.a_rad2_per_s;
        w = weights(&|t| a * t);
    }
    GrowthFit {
        model: GrowthModel::RandomWalk,
        choice: ModelChoice::ThisCurve,
        intercept_rad2,
        a_rad2_per_s: random_walk.a_rad2_per_s,
        a_sigma_rad2_per_s: random_walk.a_sigma_rad2_per_s,
        b_rad2_per_s2: 0.0,
        b_sigma_rad2_per_s2: 0.0,
        random_walk,
        two_term: two_term.map(|(a, b, sa, sb)| Terms {
            a_rad2_per_s: a,
            a_sigma_rad2_per_s: sa,
            b_rad2_per_s2: b,
            b_sigma_rad2_per_s2: sb,
        }),
        bins_used: points.len(),
    }
}

/// The two-term normal equations: `(a, b, σ_a, σ_b)`, None when singular.
fn solve_two_term(points: &[FitPoint], w: &[f64]) -> Option<(f64, f64, f64, f64)> {
    let (mut s2, mut s3, mut s4, mut r1, mut r2) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for (p, &w) in points.iter().zip(w) {
        let t = p.t_s;
        s2 += w * t * t;
        s3 += w * t * t * t;
        s4 += w * t * t * t * t;
        r1 += w * t * p.y_rad2;
        r2 += w * t * t * p.y_rad2;
    }
    let det = s2 * s4 - s3 * s3;
    if !(det.is_finite() && det > 1e-10 * s2 * s4) {
        return None;
    }
    let a = (s4 * r1 - s3 * r2) / det;
    let b = (s2 * r2 - s3 * r1) / det;
    Some((a, b, (s4 / det).sqrt(), (s2 / det).sqrt()))
}

/// Eq. 4: the averaged solution's variance at `t_s` into a throw of `length_s`, from the
/// forward curve at t and the backward curve at T − t, rad².
pub fn combined_variance_rad2(
    forward: &GrowthCurve,
    backward: &GrowthCurve,
    t_s: f64,
    length_s: f64,
) -> f64 {
    let f = forward.variance_rad2(t_s);
    let g = backward.variance_rad2(length_s - t_s);
    if f + g > 0.0 { f * g / (f + g) } else { 0.0 }
}

/// One sky axis of the method.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct AxisCurves {
    /// σ_tF² against the time since the previous solution.
    pub forward: GrowthCurve,
    /// σ_tB² against the time until the next solution.
    pub backward: GrowthCurve,
    /// Eq. 3 of eq. 4 (forward and backward curves) over the selected throws, rad.
    pub rms_rad: f64,
    /// Eq. 3 of eq. 6 (the forward curve standing in for the backward), rad.
    pub rms_forward_only_rad: f64,
}

/// The star-camera difference method's result.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct StarCameraDifference {
    pub dec: AxisCurves,
    pub cross_dec: AxisCurves,
    /// Per axis and pooled, from eq. 4.
    pub rms: AxisRms,
    /// The same from eq. 6.
    pub rms_forward_only: AxisRms,
    /// Throws and samples averaged over.
    pub n_throws: usize,
    pub n_samples: usize,
    /// Residuals binned (forward, backward).
    pub n_forward: usize,
    pub n_backward: usize,
}

/// The residuals of one axis (0 Dec, 1 cross-Dec) in one direction.
fn innovations(residuals: &[ResidualSample], axis: usize, forward: bool) -> Vec<Innovation> {
    residuals
        .iter()
        .filter_map(|r| {
            let (t_s, d) = if forward { r.forward? } else { r.backward? };
            Some(Innovation {
                t_s,
                d_rad: d[axis],
                sigma_sc_rad: r.sigma_sc_rad[axis],
            })
        })
        .collect()
}

/// The bias-like term decided over all `curves` together: their two-term b's pooled
/// by inverse variance. When the pooled b is at least twice its σ, every curve whose
/// own two-term law is physical takes it ([`ModelChoice::Pooled`]); a curve whose own b
/// is determined keeps it either way.
pub fn choose_jointly(curves: &mut [GrowthCurve]) {
    let (weight, weighted_b) = curves
        .iter()
        .filter_map(|c| c.fit.two_term)
        .filter(|t| t.b_sigma_rad2_per_s2 > 0.0 && t.b_sigma_rad2_per_s2.is_finite())
        .fold((0.0, 0.0), |(w, wb), t| {
            let wi = t.b_sigma_rad2_per_s2.powi(-2);
            (w + wi, wb + wi * t.b_rad2_per_s2)
        });
    if weight <= 0.0 {
        return;
    }
    let (pooled_b, pooled_sigma) = (weighted_b / weight, weight.powf(-0.5));
    if pooled_b > 0.0 && pooled_b >= 2.0 * pooled_sigma {
        for curve in curves.iter_mut() {
            if curve.fit.model == GrowthModel::RandomWalk {
                curve.choose(true, ModelChoice::Pooled);
            }
        }
    }
}

/// Mean of eq. 4 (and eq. 6) over the samples of `throws`: `(Σσ_t², Σσ_t²(eq. 6), n)`.
fn throw_sums(
    forward: &GrowthCurve,
    backward: &GrowthCurve,
    sample_times: &[Timestamp],
    throws: &[Throw],
) -> (f64, f64, usize) {
    let (mut sum, mut sum_forward_only, mut n) = (0.0, 0.0, 0);
    for throw in throws {
        for &t in &sample_times[throw.sample_range(sample_times)] {
            let t_s = throw.offset_s(t);
            sum += combined_variance_rad2(forward, backward, t_s, throw.length_s);
            sum_forward_only += combined_variance_rad2(forward, forward, t_s, throw.length_s);
            n += 1;
        }
    }
    (sum, sum_forward_only, n)
}

/// The star-camera difference (steps 1–5 of the module docs) of `residuals`, averaged
/// over the samples of `throws`. None without throws or without a measured bin.
pub fn star_camera_difference(
    residuals: &[ResidualSample],
    sample_times: &[Timestamp],
    throws: &[Throw],
    options: &CurveOptions,
) -> Option<StarCameraDifference> {
    let longest_s = throws.iter().map(|t| t.length_s).fold(0.0, f64::max);
    if longest_s <= 0.0 {
        return None;
    }
    let options = CurveOptions {
        t_max_s: options.t_max_s.max(longest_s),
        ..*options
    };
    let mut curves = Vec::with_capacity(4);
    for axis in 0..2 {
        for forward in [true, false] {
            curves.push(growth_curve(
                &innovations(residuals, axis, forward),
                &options,
            )?);
        }
    }
    choose_jointly(&mut curves);
    let mut curves = curves.into_iter();
    let mut axis = || -> Option<(AxisCurves, f64, f64, usize)> {
        let (forward, backward) = (curves.next()?, curves.next()?);
        let (sum, sum_forward_only, n) = throw_sums(&forward, &backward, sample_times, throws);
        let mean = |s: f64| if n > 0 { (s / n as f64).sqrt() } else { 0.0 };
        let curves = AxisCurves {
            rms_rad: mean(sum),
            rms_forward_only_rad: mean(sum_forward_only),
            forward,
            backward,
        };
        Some((curves, sum, sum_forward_only, n))
    };
    let (dec, dec_sum, dec_sum_f, n) = axis()?;
    let (cross_dec, cross_sum, cross_sum_f, _) = axis()?;
    let n_throws = throws
        .iter()
        .filter(|t| !t.sample_range(sample_times).is_empty())
        .count();
    Some(StarCameraDifference {
        rms: AxisRms::from_sums(dec_sum, cross_sum, n)?,
        rms_forward_only: AxisRms::from_sums(dec_sum_f, cross_sum_f, n)?,
        n_forward: dec.forward.n_residuals,
        n_backward: dec.backward.n_residuals,
        dec,
        cross_dec,
        n_throws,
        n_samples: n,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::theory::appendix_a_rms_rad;
    use approx::assert_relative_eq;

    const SIGMA_SC: f64 = 1.5;

    /// Residuals of exactly ±√V in equal numbers at `t_s`: mean 0, mean square V.
    fn pair(t_s: f64, variance: f64, sigma_sc: f64) -> [Innovation; 2] {
        let d = variance.sqrt();
        [1.0, -1.0].map(|sign| Innovation {
            t_s,
            d_rad: sign * d,
            sigma_sc_rad: sigma_sc,
        })
    }

    /// A forward error variance `σsc² + a·t + b·t²` seen through residuals at `t_s`
    /// (so their mean square is that plus the solution's σsc²), `copies` pairs each.
    fn residuals_at(times_s: &[f64], a: f64, b: f64, copies: usize) -> Vec<Innovation> {
        let s2 = SIGMA_SC * SIGMA_SC;
        times_s
            .iter()
            .flat_map(|&t| {
                let v = s2 + a * t + b * t * t + s2;
                std::iter::repeat_n(pair(t, v, SIGMA_SC), copies).flatten()
            })
            .collect()
    }

    #[test]
    fn bins_hold_the_mean_square_less_the_solution_sigma() {
        // Bin 0 (0–2.5 s): residuals ±2 and ±4 at 1 s and 2 s; bin 3: ±3 at 8 s.
        let mut innovations = Vec::new();
        innovations.extend(pair(1.0, 4.0, 1.0));
        innovations.extend(pair(2.0, 16.0, 1.0));
        innovations.extend(pair(8.0, 9.0, 2.0));
        // Beyond the last bin: left out and counted.
        innovations.extend(pair(60.0, 1.0, 1.0));
        let options = CurveOptions {
            min_per_bin: 2,
            t_max_s: 10.0,
            ..CurveOptions::default()
        };
        let curve = growth_curve(&innovations, &options).expect("bins");
        assert_eq!(curve.bins.len(), 4);
        assert_eq!((curve.n_residuals, curve.n_beyond), (6, 2));
        let b0 = &curve.bins[0];
        assert_eq!(b0.n, 4);
        assert_relative_eq!(b0.mean_t_s.expect("n > 0"), 1.5);
        assert_relative_eq!(b0.mean_rad.expect("n > 0"), 0.0);
        assert_relative_eq!(b0.mean_square_rad2.expect("n > 0"), 10.0);
        assert_relative_eq!(b0.measured_rad2.expect("n > 0"), 9.0);
        assert_eq!(b0.source, BinSource::Measured);
        assert_relative_eq!(curve.bins[3].measured_rad2.expect("n > 0"), 9.0 - 4.0);
        assert_eq!(curve.bins[1].source, BinSource::Fitted);
        assert_eq!(curve.counts(), (2, 2));
        // Through the nodes (measured: at the mean t), linear in between, from σsc² at 0.
        assert_relative_eq!(curve.fit.intercept_rad2, 2.0);
        assert_relative_eq!(curve.variance_rad2(1.5), 9.0);
        assert_relative_eq!(curve.variance_rad2(0.75), 5.5);
        assert_relative_eq!(curve.variance_rad2(8.0), 5.0);
        let fitted = curve.bins[1].variance_rad2;
        assert_relative_eq!(curve.variance_rad2(3.75), fitted);
        assert_relative_eq!(
            curve.variance_rad2(2.625),
            0.5 * (9.0 + fitted),
            epsilon = 1e-12
        );
    }

    #[test]
    fn eq_4_with_constant_curves_halves_the_variance() {
        let innovations = residuals_at(&[1.0, 3.0, 6.0, 8.0], 0.0, 0.0, 2);
        let options = CurveOptions {
            t_max_s: 10.0,
            ..CurveOptions::default()
        };
        let curve = growth_curve(&innovations, &options).expect("bins");
        for t_s in [0.5, 4.0, 9.0] {
            let v = combined_variance_rad2(&curve, &curve, t_s, 10.0);
            assert_relative_eq!(v, 0.5 * SIGMA_SC * SIGMA_SC, epsilon = 1e-12);
        }
    }

    /// Sample times every 1/100.16 s over throws of the given lengths, back to back.
    fn throws_of(lengths_s: &[f64]) -> (Vec<Timestamp>, Vec<Throw>) {
        let start = 1_356_739_200_000_000_000_u64;
        let mut throws = Vec::new();
        let mut t0_ns = start;
        for (index, &length_s) in lengths_s.iter().enumerate() {
            let end_ns = t0_ns + (length_s * 1e9) as u64;
            throws.push(Throw {
                index,
                start: Timestamp(t0_ns),
                end: Timestamp(end_ns),
                length_s,
            });
            t0_ns = end_ns;
        }
        let clock = crate::model::time::SampleClock::new(Timestamp(start), 100.16);
        let n = (lengths_s.iter().sum::<f64>() * 100.16) as u64;
        let samples = (0..=n).map(|k| clock.sample_time(k)).collect();
        (samples, throws)
    }

    #[test]
    fn measured_white_noise_bins_combine_to_appendix_a() {
        // Every bin measured at its centre with σ_tF² = σsc² + a·t, a = σθ0²·100.16 Hz:
        // eqs. 4 and 3 must give appendix A (to the sampling of the throw).
        let sigma_theta0 = 0.4;
        let a = sigma_theta0 * sigma_theta0 * 100.16;
        let centres: Vec<f64> = (0..16).map(|k| 1.25 + 2.5 * f64::from(k)).collect();
        let innovations = residuals_at(&centres, a, 0.0, 3);
        let residuals: Vec<ResidualSample> = innovations
            .chunks(2)
            .flat_map(|pair| {
                pair.iter().map(|i| ResidualSample {
                    forward: Some((i.t_s, [i.d_rad, -i.d_rad])),
                    backward: Some((i.t_s, [i.d_rad, i.d_rad])),
                    sigma_sc_rad: [SIGMA_SC; 2],
                    ..ResidualSample::default()
                })
            })
            .collect();
        let (samples, throws) = throws_of(&[40.0, 40.0, 40.0]);
        let options = CurveOptions {
            t_max_s: 40.0,
            ..CurveOptions::default()
        };
        let scd =
            star_camera_difference(&residuals, &samples, &throws, &options).expect("method works");
        assert_eq!(scd.dec.forward.counts(), (16, 0));
        let want = appendix_a_rms_rad(40.0 * 100.16, sigma_theta0, SIGMA_SC);
        for rms in [scd.rms.dec_rad, scd.rms.cross_dec_rad, scd.rms.pooled_rad] {
            assert_relative_eq!(rms, want, max_relative = 0.005);
        }
        // Symmetric curves: eq. 6 is eq. 4.
        assert_relative_eq!(scd.rms_forward_only.pooled_rad, scd.rms.pooled_rad);
        assert_eq!(scd.n_throws, 3);
    }

    #[test]
    fn bins_near_turnarounds_only_are_filled_by_the_fitted_law() {
        // Residuals only at 1 s, 37 s and 43 s (the LD motion's turnarounds).
        let (a, b) = (16.0, 0.5);
        let innovations = residuals_at(&[1.0, 37.0, 43.0], a, b, 500);
        let options = CurveOptions {
            t_max_s: 45.0,
            ..CurveOptions::default()
        };
        let curve = growth_curve(&innovations, &options).expect("bins");
        assert_eq!(curve.fit.model, GrowthModel::RandomWalkAndBias);
        assert_relative_eq!(curve.fit.a_rad2_per_s, a, max_relative = 1e-9);
        assert_relative_eq!(curve.fit.b_rad2_per_s2, b, max_relative = 1e-9);
        assert_eq!(curve.counts(), (3, 15));
        let s2 = SIGMA_SC * SIGMA_SC;
        // A fitted bin holds the law at its centre.
        let bin = &curve.bins[8];
        assert_eq!(bin.source, BinSource::Fitted);
        assert_relative_eq!(
            bin.variance_rad2,
            s2 + a * 21.25 + b * 21.25 * 21.25,
            max_relative = 1e-9
        );
        // With b = 0 the bias term is not determined: the random walk alone, exactly.
        let white =
            growth_curve(&residuals_at(&[1.0, 37.0, 43.0], a, 0.0, 500), &options).expect("bins");
        assert_eq!(white.fit.model, GrowthModel::RandomWalk);
        assert_relative_eq!(white.fit.a_rad2_per_s, a, max_relative = 1e-9);
        // Two bins only: the random walk too.
        let two = growth_curve(&residuals_at(&[37.0, 43.0], a, b, 500), &options).expect("bins");
        assert_eq!(two.fit.model, GrowthModel::RandomWalk);
        assert!(two.fit.two_term.is_none());
    }

    #[test]
    fn residuals_after_a_missed_solution_pin_the_curvature() {
        // Turnarounds only (1, 37, 43 s): b is not determined from 10 residuals a bin…
        let (a, b) = (16.0, 0.5);
        let mut innovations = residuals_at(&[1.0, 37.0, 43.0], a, b, 5);
        let options = CurveOptions {
            t_max_s: 45.0,
            fit_up_to_s: 135.0,
            ..CurveOptions::default()
        };
        let turnarounds = growth_curve(&innovations, &options).expect("bins");
        assert_eq!(turnarounds.fit.model, GrowthModel::RandomWalk);
        // … but with a few after a missed solution (80 s) it is, and they stay out of
        // the throws' range only in that the bins beyond it are the fit's alone.
        innovations.extend(residuals_at(&[80.0], a, b, 20));
        let curve = growth_curve(&innovations, &options).expect("bins");
        assert_eq!(curve.fit.model, GrowthModel::RandomWalkAndBias);
        assert_relative_eq!(curve.fit.b_rad2_per_s2, b, max_relative = 1e-6);
        assert_eq!(curve.bins.len(), 33);
        assert_eq!(curve.bins[32].n, 40);
        // Without `fit_up_to_s` they are left out.
        let strict = CurveOptions {
            fit_up_to_s: 0.0,
            ..options
        };
        assert_eq!(
            growth_curve(&innovations, &strict).expect("bins").n_beyond,
            40
        );
    }

    #[test]
    fn four_curves_pooled_tell_a_bias_like_term_one_alone_cannot() {
        // b = 0.5 at ≈ 1.3σ on each curve: the random walk alone, each on its own…
        let (a, b) = (16.0, 0.5);
        let options = CurveOptions {
            t_max_s: 45.0,
            ..CurveOptions::default()
        };
        let one = growth_curve(&residuals_at(&[1.0, 37.0, 43.0], a, b, 5), &options).expect("bins");
        assert_eq!(one.fit.model, GrowthModel::RandomWalk);
        let two_term = one.fit.two_term.expect("three bins");
        assert!(two_term.b_rad2_per_s2 < 2.0 * two_term.b_sigma_rad2_per_s2);
        // … but at ≈ 2.6σ pooled over four.
        let mut curves = vec![one; 4];
        choose_jointly(&mut curves);
        for c in &curves {
            assert_eq!(
                (c.fit.model, c.fit.choice),
                (GrowthModel::RandomWalkAndBias, ModelChoice::Pooled)
            );
            assert_relative_eq!(c.fit.b_rad2_per_s2, b, max_relative = 1e-6);
            // The fitted bins follow the law chosen.
            assert_relative_eq!(
                c.bins[8].variance_rad2,
                SIGMA_SC * SIGMA_SC + a * 21.25 + b * 21.25 * 21.25,
                max_relative = 1e-6
            );
        }
        // White noise pooled stays a random walk.
        let white =
            growth_curve(&residuals_at(&[1.0, 37.0, 43.0], a, 0.0, 5), &options).expect("bins");
        let mut curves = vec![white; 4];
        choose_jointly(&mut curves);
        assert!(
            curves
                .iter()
                .all(|c| c.fit.model == GrowthModel::RandomWalk)
        );
    }

    #[test]
    fn eq_4_uses_the_backward_curve_at_the_time_to_the_next_solution() {
        // Forward grows (σsc² + 10 t), backward stays at σsc²: at t into a T-throw the
        // average is f·g/(f+g) with f = F(t) and g = σsc² whatever T − t is.
        let s2 = SIGMA_SC * SIGMA_SC;
        let centres: Vec<f64> = (0..4).map(|k| 1.25 + 2.5 * f64::from(k)).collect();
        let forward = growth_curve(
            &residuals_at(&centres, 10.0, 0.0, 2),
            &CurveOptions {
                t_max_s: 10.0,
                ..CurveOptions::default()
            },
        )
        .expect("bins");
        let backward = growth_curve(
            &residuals_at(&centres, 0.0, 0.0, 2),
            &CurveOptions {
                t_max_s: 10.0,
                ..CurveOptions::default()
            },
        )
        .expect("bins");
        let f = s2 + 10.0 * 6.0;
        let v = combined_variance_rad2(&forward, &backward, 6.0, 10.0);
        assert_relative_eq!(v, f * s2 / (f + s2), epsilon = 1e-12);
    }
}
