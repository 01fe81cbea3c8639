//! The star-camera headline: the error of `reconstruct`'s own average under an error
//! model fitted to the residuals through the filter's own gains ([`six_state_mismatched`],
//! `star_camera_difference` in the report). It uses only what a flight log gives — the
//! residuals, the solutions' σ's, the reconstructed attitude, the filter's noise levels
//! and the gyros' measured white level — never the truth.
//!
//! **Why not eq. 4.** Eq. 4 is the error of a per-axis average of two independent angle
//! errors. `reconstruct` averages the full state: the roll and the gyro biases inform
//! the pointing through their correlations, and on the LD motion they do a lot — a roll
//! error at one solution becomes a pointing error in proportion to the angle travelled
//! since, and a rate error about the scan axis moves cross-Dec and roll together. Eq. 4
//! stays in the report (`paper_eq4`) as the paper's definition.
//!
//! **The error model.** The reconstruction's attitude error ε (a small rotation in the
//! equatorial frame, `A_est = exp(ε×)·A_true`) and its gyro rate errors in the camera
//! frame: `ε' = A(t)·(β + g + n)`, with `n` white (`a` rad²/s per camera axis), `β` a
//! random walk (`q` rad²/s³) and `g` a first-order Gauss–Markov rate error (stationary
//! variance `s` rad²/s², correlation time τ) — the band between a white rate error and
//! a random-walk bias where eq. 2's power law puts most of its power on 40 s throws.
//! `A(t)` is the log's own averaged attitude, so the motion is the flight's: the
//! transitions and process noises between solutions are integrals over the samples,
//! in pieces of at most 0.5 s. A solution measures ε through the Jacobian of the
//! residual `(dDec, dxDec, droll)` (Euler roll, as the residuals topic writes it) with
//! its stated σ's times one scale `k`.
//!
//! **Through the filter's gains.** The residuals are the prediction errors of
//! `reconstruct`'s filter, whose gains come from its own white + random-walk model (the
//! record's `white_noise_rad_s_per_sqrt_hz` and `bias_random_walk_rad_s_per_sqrt_s`)
//! and the solutions' stated σ's — not from the true errors. So the model filter here
//! mirrors the real one: its gains and averaging weights at the filter's own levels,
//! the true 9-state error covariance (ε, β, g) propagated through those gains (Joseph
//! form) under the fitted errors, and the likelihood of each residual under the true
//! innovation covariance. The forward and backward errors are correlated through the
//! rate error they share at each time, `C = P̃_F,εg·S⁻¹·P̃_B,gε`, which the average
//! `W_F·x̂_F + W_B·x̂_B` counts. Without a bias state in the filter (`bias_model =
//! none`) only the angles are averaged.
//!
//! **Held and fitted.** The white level is held, not fitted: the residuals cannot tell a
//! white rate error from a short Gauss–Markov one (on 4 h full-noise flights the
//! negative log-likelihood differs by 0.03–0.43 between the white level at its true
//! value and free, while the free per-axis levels collapse and the figure falls 10–30 %
//! short when the record is wrong). It is held at the level `reconstruct` measured from
//! the gyros' own spectrum ([`crate::calib::white_level`], `WhiteSource::GyroSpectrum`),
//! else at the record's. Fitted by maximum likelihood: `q`, `s` — one level each for the
//! three camera axes (three like gyros; with per-axis levels the boresight axis's rate
//! error trades with the roll σ's, which only the roll residuals see) — and `k`, at
//! each τ of [`TAU_GRID_S`] (in parallel, each from its own grid start, so the same on
//! any thread count); the best τ is kept.
//!
//! **The figure.** At every piece boundary of a selected throw the filter's averaged
//! error covariance under the fitted errors, its Dec and cross-Dec variances through
//! the pointing rows of the angle block; the mean over the throw's samples (trapezoid),
//! throws weighted by their sample counts, pooled as eq. 3.
//!
//! What it cannot represent: errors that grow with the rate rather than with time —
//! gains and orientation angles left uncalibrated — and solutions that are biased
//! rather than noisy. At the filter's own levels and no Gauss–Markov term it is the
//! filter's own claim, the UKF estimate (tested on a real reconstruction); with white
//! noise at a fixed attitude it is appendix A (tested). Measured figures and costs are
//! in `BENCHMARKS.md`.
//!
//! [`six_state_with_noise`] is the 6-state model (no Gauss–Markov term, optimal gains)
//! at given levels, kept as the check that the model is the filter's own.

use nalgebra::{Matrix3, Rotation3, SMatrix, SVector, Vector3};

use crate::eval::metrics::AxisRms;
use crate::eval::star_camera::ResidualSample;
use crate::eval::throws::Throw;
use crate::model::attitude::{Attitude, sky_difference};
use crate::model::search::nelder_mead_restarts;
use crate::model::time::Timestamp;

type M6 = SMatrix<f64, 6, 6>;
type V6 = SVector<f64, 6>;
type M36 = SMatrix<f64, 3, 6>;

/// The model filter's prior: (0.1 rad)² on each angle, (100″/s)² on each rate error.
const PRIOR_ANGLE_RAD2: f64 = 1e-2;
const PRIOR_RATE_RAD2_S2: f64 = 2.35e-7;

fn prior() -> M6 {
    let mut p = M6::zeros();
    for i in 0..3 {
        p[(i, i)] = PRIOR_ANGLE_RAD2;
        p[(i + 3, i + 3)] = PRIOR_RATE_RAD2_S2;
    }
    p
}

/// Integrals over the samples between two times, with `C(v) = ∫ A` from the start:
/// `l` the length, `c = C(end)`, `w[i] = ∫ aᵢ·aᵢᵀ` (aᵢ = A's column i),
/// `s0[i] = ∫ cᵢ`, `s1[i] = ∫ cᵢ·cᵢᵀ` (cᵢ = C's column i). Exact for A constant on each
/// sample's piece.
#[derive(Copy, Clone, Debug, PartialEq)]
struct Sums {
    l: f64,
    c: Matrix3<f64>,
    w: [Matrix3<f64>; 3],
    s0: [Vector3<f64>; 3],
    s1: [Matrix3<f64>; 3],
}

impl Sums {
    fn zero() -> Self {
        Sums {
            l: 0.0,
            c: Matrix3::zeros(),
            w: [Matrix3::zeros(); 3],
            s0: [Vector3::zeros(); 3],
            s1: [Matrix3::zeros(); 3],
        }
    }

    /// A piece of length `h` with the rotation `a` held.
    fn add(&mut self, a: &Matrix3<f64>, h: f64) {
        if h <= 0.0 {
            return;
        }
        let (h2, h3) = (h * h / 2.0, h * h * h / 3.0);
        for i in 0..3 {
            let ai: Vector3<f64> = a.column(i).into();
            let ci: Vector3<f64> = self.c.column(i).into();
            self.w[i] += ai * ai.transpose() * h;
            self.s0[i] += ci * h + ai * h2;
            self.s1[i] += ci * ci.transpose() * h
                + (ci * ai.transpose() + ai * ci.transpose()) * h2
                + ai * ai.transpose() * h3;
        }
        self.c += a * h;
        self.l += h;
    }
}

/// The transition over `[s, e]` forward (`e` from `s`) or backward (`s` from `e`):
/// `[[I, ±ΔC], [0, I]]`, and the process noise per parameter (white axes 0–2, drift
/// axes 3–5). `start` holds the sums from the interval's start to `s`, `total` to `e`.
fn step(start: &Sums, total: &Sums, forward: bool) -> (Matrix3<f64>, [M6; 6]) {
    let dc = total.c - start.c;
    let l = total.l - start.l;
    let mut q = [M6::zeros(); 6];
    for i in 0..3 {
        let w = total.w[i] - start.w[i];
        q[i].fixed_view_mut::<3, 3>(0, 0).copy_from(&w);
        let ds0 = total.s0[i] - start.s0[i];
        let ds1 = total.s1[i] - start.s1[i];
        let (qee, qeb) = if forward {
            // ∫ (c_e − c_v)(c_e − c_v)ᵀ dv and ∫ (c_e − c_v) dv.
            let ce: Vector3<f64> = total.c.column(i).into();
            (
                ce * ce.transpose() * l - ce * ds0.transpose() - ds0 * ce.transpose() + ds1,
                ce * l - ds0,
            )
        } else {
            // ∫ (c_v − c_s)(c_v − c_s)ᵀ dv and −∫ (c_v − c_s) dv.
            let cs: Vector3<f64> = start.c.column(i).into();
            (
                ds1 - cs * ds0.transpose() - ds0 * cs.transpose() + cs * cs.transpose() * l,
                -(ds0 - cs * l),
            )
        };
        let m = &mut q[i + 3];
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&qee);
        m.fixed_view_mut::<3, 1>(0, 3 + i).copy_from(&qeb);
        m.fixed_view_mut::<1, 3>(3 + i, 0)
            .copy_from(&qeb.transpose());
        m[(3 + i, 3 + i)] = l;
    }
    (if forward { dc } else { -dc }, q)
}

/// `Φ·P·Φᵀ + Σ θ_p·Q_p` with `Φ = [[I, c], [0, I]]`.
fn propagate(p: &M6, c: &Matrix3<f64>, q: &[M6; 6], theta: &[f64; 6]) -> M6 {
    let mut phi = M6::identity();
    phi.fixed_view_mut::<3, 3>(0, 3).copy_from(c);
    let mut out = phi * p * phi.transpose();
    for (qp, t) in q.iter().zip(theta) {
        out += qp * *t;
    }
    out
}

/// The residual's Jacobian `∂(dDec, dxDec, droll)/∂ε` at `attitude`, numerically
/// (central differences of [`sky_difference`], so the Euler roll is as the topic's).
pub fn residual_jacobian(attitude: &Attitude) -> Matrix3<f64> {
    const H: f64 = 1e-6;
    let a = attitude.equatorial_from_camera();
    let mut j = Matrix3::zeros();
    for m in 0..3 {
        let mut e = Vector3::zeros();
        e[m] = H;
        let plus = Attitude::from_equatorial_from_camera(&(Rotation3::new(e) * a));
        let minus = Attitude::from_equatorial_from_camera(&(Rotation3::new(-e) * a));
        let (dp, dm) = (
            sky_difference(&plus, attitude),
            sky_difference(&minus, attitude),
        );
        j[(0, m)] = (dp.ddec_rad - dm.ddec_rad) / (2.0 * H);
        j[(1, m)] = (dp.dxdec_rad - dm.dxdec_rad) / (2.0 * H);
        j[(2, m)] = (dp.droll_rad - dm.droll_rad) / (2.0 * H);
    }
    j
}

/// The pointing rows `∂dDec/∂ε = p × n̂`, `∂dxDec/∂ε = p × ê` (p the boresight, n̂
/// north, ê east), in closed form.
pub fn pointing_rows(attitude: &Attitude) -> [Vector3<f64>; 2] {
    let (s_ra, c_ra) = attitude.ra_rad.sin_cos();
    let (s_dec, c_dec) = attitude.dec_rad.sin_cos();
    let p = Vector3::new(c_ra * c_dec, s_ra * c_dec, s_dec);
    let north = Vector3::new(-s_dec * c_ra, -s_dec * s_ra, c_dec);
    let east = Vector3::new(-s_ra, c_ra, 0.0);
    [p.cross(&north), p.cross(&east)]
}

/// One solution as the model sees it.
#[derive(Copy, Clone, Debug, PartialEq)]
struct Solution {
    time: Timestamp,
    h: Matrix3<f64>,
    r: Vector3<f64>,
    forward: Option<Vector3<f64>>,
    backward: Option<Vector3<f64>>,
    forward_start: bool,
    backward_start: bool,
}

/// The attitude samples the motion is read from.
struct Motion<'a> {
    times: &'a [Timestamp],
    attitudes: &'a [Attitude],
}

impl Motion<'_> {
    /// Calls `f(j, piece_start, rotation, length)` for each sample piece of
    /// `[t0, t1)`: the first from `t0` with the last sample at or before it, then one per
    /// sample `j` in `(t0, t1)` (the throw's samples, in order).
    fn pieces(
        &self,
        t0: Timestamp,
        t1: Timestamp,
        mut f: impl FnMut(Option<usize>, &Matrix3<f64>, f64),
    ) {
        let n = self.times.len();
        if n == 0 {
            return;
        }
        let first = self.times.partition_point(|&t| t <= t0);
        let matrix = |j: usize| *self.attitudes[j].equatorial_from_camera().matrix();
        let next = |j: usize| if j < n { self.times[j].min(t1) } else { t1 };
        // From t0 to the first sample after it, with the sample at or before t0.
        let a = matrix(first.saturating_sub(1).min(n - 1));
        f(None, &a, next(first).seconds_since(t0).max(0.0));
        let mut j = first;
        while j < n && self.times[j] < t1 {
            let a = matrix(j);
            f(
                Some(j),
                &a,
                next(j + 1).seconds_since(self.times[j]).max(0.0),
            );
            j += 1;
        }
    }

    fn sums(&self, t0: Timestamp, t1: Timestamp) -> Sums {
        let mut s = Sums::zero();
        self.pieces(t0, t1, |_, a, h| s.add(a, h));
        s
    }

    fn attitude_at(&self, t: Timestamp) -> Option<&Attitude> {
        let k = self.times.partition_point(|&s| s <= t);
        self.attitudes.get(k.saturating_sub(1))
    }
}

/// The model between consecutive solutions: the sums, and the forward and backward
/// transitions with their process-noise bases.
struct Interval {
    sums: Sums,
    forward: (Matrix3<f64>, [M6; 6]),
    backward: (Matrix3<f64>, [M6; 6]),
}

/// The 6-state passes ([`filter_gains`]): posteriors after each solution, and the
/// negative log-likelihood of the residual vectors counted under the same model.
struct Passes {
    forward: Vec<M6>,
    backward: Vec<M6>,
    nll: f64,
}

fn update(p: &M6, h3: &Matrix3<f64>, r: &Vector3<f64>, d: Option<&Vector3<f64>>) -> (M6, f64) {
    let mut h = M36::zeros();
    h.fixed_view_mut::<3, 3>(0, 0).copy_from(h3);
    let s = h * p * h.transpose() + Matrix3::from_diagonal(r);
    let Some(chol) = s.cholesky() else {
        return (*p, f64::INFINITY);
    };
    let nll = d.map_or(0.0, |d| {
        let ln_det: f64 = 2.0 * (0..3).map(|i| chol.l()[(i, i)].ln()).sum::<f64>();
        0.5 * (ln_det + d.dot(&chol.solve(d)))
    });
    // K = P·Hᵀ·S⁻¹; Joseph form.
    let k = (chol.solve(&(h * p))).transpose();
    let ikh = M6::identity() - k * h;
    let post = ikh * p * ikh.transpose() + k * Matrix3::from_diagonal(r) * k.transpose();
    (0.5 * (post + post.transpose()), nll)
}

/// The log-space bounds of the fit: a in [1e-4, 1e5] ″²/s, q in [1e-12, 1e3] ″²/s³.
const LN_ARCSEC2: f64 = -24.473_832_178_970_024; // ln((π/648000)²)
const LN_A: (f64, f64) = (
    -9.210_340_371_976_184 + LN_ARCSEC2,
    11.512_925_464_970_229 + LN_ARCSEC2,
);
const LN_Q: (f64, f64) = (
    -27.631_021_115_928_547 + LN_ARCSEC2,
    6.907_755_278_982_137 + LN_ARCSEC2,
);

/// The six-state star-camera difference.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct SixStateDifference {
    /// The full-state combination (as `reconstruct` averages), rad.
    pub rms: AxisRms,
    /// The same model combined over the three angles alone, rad.
    pub rms_angles_only: AxisRms,
    /// White angle noise per camera axis (x, y = boresight, z), rad²/s.
    pub a_rad2_per_s: [f64; 3],
    /// Rate random walk per camera axis, rad²/s³.
    pub q_rad2_per_s3: [f64; 3],
    /// The fit's negative log-likelihood and the evaluations it took.
    pub nll: f64,
    pub evaluations: usize,
    /// Residual vectors fitted (forward and backward).
    pub n_residuals: usize,
    pub n_throws: usize,
    pub n_samples: usize,
}

/// The same model with given noise levels instead of fitted ones (`a` rad²/s and `q`
/// rad²/s³ per camera axis): with the levels `reconstruct` itself assumed (the
/// instrument record's gyro noise) it is the filter's own claim, which checks the model
/// against the filter's covariance (tests/integration/evaluate.rs).
#[allow(clippy::too_many_arguments)]
pub fn six_state_with_noise(
    residual_times: &[Timestamp],
    residuals: &[ResidualSample],
    sample_times: &[Timestamp],
    attitudes: &[Attitude],
    throws: &[Throw],
    a_rad2_per_s: [f64; 3],
    q_rad2_per_s3: [f64; 3],
) -> Option<SixStateDifference> {
    let model = Model::new(
        residual_times,
        residuals,
        residuals,
        sample_times,
        attitudes,
    )?;
    let theta = [
        a_rad2_per_s[0],
        a_rad2_per_s[1],
        a_rad2_per_s[2],
        q_rad2_per_s3[0],
        q_rad2_per_s3[1],
        q_rad2_per_s3[2],
    ];
    let nll = filter_gains(&model.solutions, &model.intervals, &theta, prior())?
        .posteriors
        .nll;
    model.combine(theta, nll, 0, throws)
}

/// The solutions and intervals of one flight, with the motion they were read from.
struct Model<'a> {
    motion: Motion<'a>,
    solutions: Vec<Solution>,
    intervals: Vec<Interval>,
    n_residuals: usize,
}

impl<'a> Model<'a> {
    fn new(
        residual_times: &[Timestamp],
        raw: &[ResidualSample],
        counted: &[ResidualSample],
        sample_times: &'a [Timestamp],
        attitudes: &'a [Attitude],
    ) -> Option<Self> {
        if attitudes.len() != sample_times.len() || sample_times.is_empty() {
            return None;
        }
        let motion = Motion {
            times: sample_times,
            attitudes,
        };
        let mut order: Vec<usize> =
            (0..residual_times.len().min(raw.len()).min(counted.len())).collect();
        order.sort_by_key(|&k| residual_times[k]);
        let mut solutions = Vec::with_capacity(order.len());
        for &k in &order {
            let (r, c) = (&raw[k], &counted[k]);
            let sigma_roll = r.sigma_sc_roll_rad?;
            let vector = |d: [f64; 2], roll: Option<f64>| roll.map(|x| Vector3::new(d[0], d[1], x));
            let forward = match c.forward {
                Some((_, d)) => Some(vector(d, r.forward_roll_rad)?),
                None => None,
            };
            let backward = match c.backward {
                Some((_, d)) => Some(vector(d, r.backward_roll_rad)?),
                None => None,
            };
            let time = residual_times[k];
            solutions.push(Solution {
                time,
                h: residual_jacobian(motion.attitude_at(time)?),
                r: Vector3::new(
                    r.sigma_sc_rad[0].powi(2),
                    r.sigma_sc_rad[1].powi(2),
                    sigma_roll.powi(2),
                ),
                forward,
                backward,
                forward_start: r.forward.is_none(),
                backward_start: r.backward.is_none(),
            });
        }
        let n_residuals = solutions
            .iter()
            .map(|s| usize::from(s.forward.is_some()) + usize::from(s.backward.is_some()))
            .sum();
        if n_residuals == 0 {
            return None;
        }
        let intervals: Vec<Interval> = solutions
            .windows(2)
            .map(|w| {
                let sums = motion.sums(w[0].time, w[1].time);
                let zero = Sums::zero();
                Interval {
                    forward: step(&zero, &sums, true),
                    backward: step(&zero, &sums, false),
                    sums,
                }
            })
            .collect();
        Some(Model {
            motion,
            solutions,
            intervals,
            n_residuals,
        })
    }

    /// Eq. 3 over the samples of `throws` of the model with noise levels `theta`.
    fn combine(
        &self,
        theta: [f64; 6],
        nll: f64,
        evaluations: usize,
        throws: &[Throw],
    ) -> Option<SixStateDifference> {
        let (motion, solutions, intervals) = (&self.motion, &self.solutions, &self.intervals);
        let (sample_times, attitudes) = (motion.times, motion.attitudes);
        let n_residuals = self.n_residuals;
        let p = filter_gains(solutions, intervals, &theta, prior())?.posteriors;
        let times: Vec<Timestamp> = solutions.iter().map(|s| s.time).collect();
        let (mut full, mut angles) = ([0.0; 2], [0.0; 2]);
        let (mut n, mut n_throws) = (0, 0);
        for throw in throws {
            let Some(i) = times.partition_point(|&t| t <= throw.start).checked_sub(1) else {
                continue;
            };
            if i + 1 >= times.len() || times[i] != throw.start || times[i + 1] != throw.end {
                continue;
            }
            let range = throw.sample_range(sample_times);
            if range.is_empty() {
                continue;
            }
            n_throws += 1;
            let total = &intervals[i].sums;
            let (pf0, pb0) = (&p.forward[i], &p.backward[i + 1]);
            let mut partial = Sums::zero();
            motion.pieces(throw.start, throw.end, |j, a, h| {
                if let Some(j) = j.filter(|j| range.contains(j)) {
                    let rows = pointing_rows(&attitudes[j]);
                    if let Some((v_full, v_angles)) =
                        combined_within(pf0, pb0, &partial, total, &theta, &rows)
                    {
                        for axis in 0..2 {
                            full[axis] += v_full[axis];
                            angles[axis] += v_angles[axis];
                        }
                        n += 1;
                    }
                }
                partial.add(a, h);
            });
        }
        Some(SixStateDifference {
            rms: AxisRms::from_sums(full[0], full[1], n)?,
            rms_angles_only: AxisRms::from_sums(angles[0], angles[1], n)?,
            a_rad2_per_s: [theta[0], theta[1], theta[2]],
            q_rad2_per_s3: [theta[3], theta[4], theta[5]],
            nll,
            evaluations,
            n_residuals,
            n_throws,
            n_samples: n,
        })
    }
}

/// The combination at a time inside an interval: the forward posterior `pf0` at its
/// start and the backward one `pb0` at its end moved there (`partial` the sums from the
/// start to that time, `total` over the interval).
fn combined_within(
    pf0: &M6,
    pb0: &M6,
    partial: &Sums,
    total: &Sums,
    theta: &[f64; 6],
    rows: &[Vector3<f64>; 2],
) -> Option<([f64; 2], [f64; 2])> {
    let (cf, qf) = step(&Sums::zero(), partial, true);
    let (cb, qb) = step(partial, total, false);
    let pf = propagate(pf0, &cf, &qf, theta);
    let pb = propagate(pb0, &cb, &qb, theta);
    combined(&pf, &pb, rows)
}

/// The pointing variances `hᵀ·P·h` (Dec, cross-Dec rows) of the inverse-covariance
/// combination of `pf` and `pb`, over the full state and over the angles alone.
fn combined(pf: &M6, pb: &M6, rows: &[Vector3<f64>; 2]) -> Option<([f64; 2], [f64; 2])> {
    let full = (pf + pb).cholesky()?;
    let pf3: Matrix3<f64> = pf.fixed_view::<3, 3>(0, 0).into();
    let pb3: Matrix3<f64> = pb.fixed_view::<3, 3>(0, 0).into();
    let angles = (pf3 + pb3).cholesky()?;
    let (mut v_full, mut v_angles) = ([0.0; 2], [0.0; 2]);
    for (axis, h) in rows.iter().enumerate() {
        let own = h.dot(&(pf3 * h));
        let u: V6 = pf.fixed_view::<6, 3>(0, 0) * h;
        v_full[axis] = (own - u.dot(&full.solve(&u))).max(0.0);
        let u3 = pf3 * h;
        v_angles[axis] = (own - u3.dot(&angles.solve(&u3))).max(0.0);
    }
    Some((v_full, v_angles))
}

// ---------------------------------------------------------------------------------
// The mismatched view: a Gauss–Markov rate error, seen through the filter's own gains.
// ---------------------------------------------------------------------------------

type M9 = SMatrix<f64, 9, 9>;
type M63 = SMatrix<f64, 6, 3>;

/// The longest piece the Gauss–Markov term is integrated over, s (the correlation
/// times tried are ≥ 20× longer).
const CHUNK_S: f64 = 0.5;

/// The correlation times profiled, s: log-spaced over the band between a white rate
/// error (τ → 0) and a random-walk bias (τ → ∞) that the throws (≈ 40 s) can tell.
pub const TAU_GRID_S: [f64; 6] = [10.0, 20.0, 40.0, 80.0, 160.0, 320.0];

/// The log-space bounds of the Gauss–Markov variance: [1e-6, 1e4] ″²/s².
const LN_S: (f64, f64) = (
    -13.815_510_557_964_274 + LN_ARCSEC2,
    9.210_340_371_976_184 + LN_ARCSEC2,
);

fn embed(m: &M6) -> M9 {
    let mut out = M9::zeros();
    out.fixed_view_mut::<6, 6>(0, 0).copy_from(m);
    out
}

/// One piece's 9-state transition (ε, β, g) and the Gauss–Markov process-noise bases
/// per unit stationary variance, forward or backward (`c = ∫A` over the piece, `h` its
/// length). The stationary process is time-reversible, so backward is the same law with
/// `−A`. Within a piece `A` is taken as its mean and `g` as held (`h ≪ τ`).
fn gm_piece(c: &Matrix3<f64>, h: f64, tau: f64, forward: bool) -> (M9, [M9; 3]) {
    let sign = if forward { 1.0 } else { -1.0 };
    let decay = (-h / tau).exp();
    let f = if h > 0.0 {
        tau * (1.0 - decay) / h
    } else {
        1.0
    };
    let mut phi = M9::identity();
    phi.fixed_view_mut::<3, 3>(0, 3).copy_from(&(c * sign));
    phi.fixed_view_mut::<3, 3>(0, 6)
        .copy_from(&(c * (sign * f)));
    for i in 0..3 {
        phi[(6 + i, 6 + i)] = decay;
    }
    // g' = −g/τ + w_g, E[w_g²] = 2s/τ: per unit s the intensity is 2/τ.
    let k = 2.0 / tau;
    let mut q = [M9::zeros(); 3];
    for (i, m) in q.iter_mut().enumerate() {
        let ci: Vector3<f64> = c.column(i).into();
        m.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&(ci * ci.transpose() * (k * h / 3.0)));
        let eg = ci * (sign * k * h / 2.0);
        m.fixed_view_mut::<3, 1>(0, 6 + i).copy_from(&eg);
        m.fixed_view_mut::<1, 3>(6 + i, 0)
            .copy_from(&eg.transpose());
        m[(6 + i, 6 + i)] = 1.0 - (-2.0 * h / tau).exp();
    }
    (phi, q)
}

/// `Φ·P·Φᵀ + Σ θ_p·Q_p` on the 9-state.
fn propagate9(p: &M9, phi: &M9, q: &[M9; 9], theta: &[f64; 9]) -> M9 {
    let mut out = phi * p * phi.transpose();
    for (qp, t) in q.iter().zip(theta) {
        out += qp * *t;
    }
    out
}

/// One piece's full 9-state transition and all nine bases (white, drift, Gauss–Markov).
fn piece9(s: &Sums, tau: f64, forward: bool) -> (M9, [M9; 9]) {
    let (_, q6) = step(&Sums::zero(), s, forward);
    let (phi, qg) = gm_piece(&s.c, s.l, tau, forward);
    let mut q = [M9::zeros(); 9];
    for k in 0..6 {
        q[k] = embed(&q6[k]);
    }
    q[6..].copy_from_slice(&qg);
    (phi, q)
}

/// An interval's transition and bases at correlation time `tau`, composed over its
/// pieces. The white and drift bases are the exact interval ones (noise put into ε, β
/// never reaches g), the Gauss–Markov ones are composed piece by piece.
fn interval9(pieces: &[Sums], interval: &Interval, tau: f64, forward: bool) -> (M9, [M9; 9]) {
    let mut phi = M9::identity();
    let mut q = [M9::zeros(); 9];
    let order: Box<dyn Iterator<Item = &Sums>> = if forward {
        Box::new(pieces.iter())
    } else {
        Box::new(pieces.iter().rev())
    };
    for s in order {
        let (phic, qg) = gm_piece(&s.c, s.l, tau, forward);
        for (k, g) in qg.iter().enumerate() {
            q[6 + k] = phic * q[6 + k] * phic.transpose() + g;
        }
        phi = phic * phi;
    }
    let (_, q6) = if forward {
        &interval.forward
    } else {
        &interval.backward
    };
    for k in 0..6 {
        q[k] = embed(&q6[k]);
    }
    (phi, q)
}

/// The filter's gain `K = P·Hᵀ·S⁻¹` at the prior `p` (6-state).
fn gain(p: &M6, h3: &Matrix3<f64>, r: &Vector3<f64>) -> Option<M63> {
    let mut h = M36::zeros();
    h.fixed_view_mut::<3, 3>(0, 0).copy_from(h3);
    let s = h * p * h.transpose() + Matrix3::from_diagonal(r);
    Some(s.cholesky()?.solve(&(h * p)).transpose())
}

/// The 6-state filter on the solutions at noise levels `theta` (optimal for them): its
/// gains (forward, backward), which the mismatched passes apply, and its posteriors and
/// NLL. At the filter's own levels it is what `reconstruct`'s filter does; at given
/// levels it is the 6-state model's own passes ([`six_state_with_noise`]).
struct FilterGains {
    forward: Vec<M63>,
    backward: Vec<M63>,
    posteriors: Passes,
    /// The prior at a pass start (without a bias state, none on the rate errors).
    prior: M6,
    has_bias: bool,
}

fn filter_gains(
    solutions: &[Solution],
    intervals: &[Interval],
    theta: &[f64; 6],
    prior: M6,
) -> Option<FilterGains> {
    let n = solutions.len();
    let (mut forward, mut backward) = (vec![M63::zeros(); n], vec![M63::zeros(); n]);
    let (mut post_f, mut post_b) = (vec![prior; n], vec![prior; n]);
    let mut nll = 0.0;
    let prior = || prior;
    let mut p = prior();
    for (i, sol) in solutions.iter().enumerate() {
        p = if i > 0 && !sol.forward_start {
            let (c, q) = &intervals[i - 1].forward;
            propagate(&p, c, q, theta)
        } else {
            prior()
        };
        forward[i] = gain(&p, &sol.h, &sol.r)?;
        let (post, term) = update(&p, &sol.h, &sol.r, sol.forward.as_ref());
        nll += term;
        p = post;
        post_f[i] = p;
    }
    for i in (0..n).rev() {
        let sol = &solutions[i];
        p = if i + 1 < n && !sol.backward_start {
            let (c, q) = &intervals[i].backward;
            propagate(&p, c, q, theta)
        } else {
            prior()
        };
        backward[i] = gain(&p, &sol.h, &sol.r)?;
        let (post, term) = update(&p, &sol.h, &sol.r, sol.backward.as_ref());
        nll += term;
        p = post;
        post_b[i] = p;
    }
    Some(FilterGains {
        forward,
        backward,
        posteriors: Passes {
            forward: post_f,
            backward: post_b,
            nll,
        },
        prior: prior(),
        has_bias: (3..6).any(|i| prior()[(i, i)] > 0.0),
    })
}

fn prior9(p0: &M6, theta: &[f64; 9]) -> M9 {
    let mut p = embed(p0);
    for i in 0..3 {
        p[(6 + i, 6 + i)] = theta[6 + i];
    }
    p
}

/// The mismatched update: the filter's gain `k` applied to the true error covariance
/// `p` (Joseph form, which holds for any gain), the NLL of `d` under the true
/// innovation covariance. `r` is the solution's stated variance, which the filter's
/// gain was computed with; its true variance is `r_scale·r`.
fn update9(
    p: &M9,
    h3: &Matrix3<f64>,
    r: &Vector3<f64>,
    r_scale: f64,
    k: &M63,
    d: Option<&Vector3<f64>>,
) -> (M9, f64) {
    let mut h = SMatrix::<f64, 3, 9>::zeros();
    h.fixed_view_mut::<3, 3>(0, 0).copy_from(h3);
    let mut k9 = SMatrix::<f64, 9, 3>::zeros();
    k9.fixed_view_mut::<6, 3>(0, 0).copy_from(k);
    let r_true = Matrix3::from_diagonal(&(r * r_scale));
    let nll = match d {
        Some(d) => {
            let s = h * p * h.transpose() + r_true;
            let Some(chol) = s.cholesky() else {
                return (*p, f64::INFINITY);
            };
            let ln_det: f64 = 2.0 * (0..3).map(|i| chol.l()[(i, i)].ln()).sum::<f64>();
            0.5 * (ln_det + d.dot(&chol.solve(d)))
        }
        None => 0.0,
    };
    let ikh = M9::identity() - k9 * h;
    let post = ikh * p * ikh.transpose() + k9 * r_true * k9.transpose();
    (0.5 * (post + post.transpose()), nll)
}

/// The flight's intervals at one correlation time.
struct Tau {
    tau: f64,
    forward: Vec<(M9, [M9; 9])>,
    backward: Vec<(M9, [M9; 9])>,
}

struct Passes9 {
    forward: Vec<M9>,
    backward: Vec<M9>,
    nll: f64,
}

fn passes9(
    solutions: &[Solution],
    gains: &FilterGains,
    tau: &Tau,
    theta: &[f64; 9],
    r_scale: f64,
) -> Passes9 {
    let n = solutions.len();
    // The two passes are independent (each starts from the prior): run at once. The NLL
    // adds the forward terms, then the backward ones in the backward pass's order — the
    // order of one sequential loop, so the same bits on any thread count.
    let forward_pass = || {
        let mut forward = vec![M9::zeros(); n];
        let mut nll = 0.0;
        let mut p = prior9(&gains.prior, theta);
        for (i, sol) in solutions.iter().enumerate() {
            p = if i > 0 && !sol.forward_start {
                let (phi, q) = &tau.forward[i - 1];
                propagate9(&p, phi, q, theta)
            } else {
                prior9(&gains.prior, theta)
            };
            let (post, term) = update9(
                &p,
                &sol.h,
                &sol.r,
                r_scale,
                &gains.forward[i],
                sol.forward.as_ref(),
            );
            nll += term;
            p = post;
            forward[i] = post;
        }
        (forward, nll)
    };
    let backward_pass = || {
        let mut backward = vec![M9::zeros(); n];
        let mut terms = Vec::with_capacity(n);
        let mut p = prior9(&gains.prior, theta);
        for i in (0..n).rev() {
            let sol = &solutions[i];
            p = if i + 1 < n && !sol.backward_start {
                let (phi, q) = &tau.backward[i];
                propagate9(&p, phi, q, theta)
            } else {
                prior9(&gains.prior, theta)
            };
            let (post, term) = update9(
                &p,
                &sol.h,
                &sol.r,
                r_scale,
                &gains.backward[i],
                sol.backward.as_ref(),
            );
            terms.push(term);
            p = post;
            backward[i] = post;
        }
        (backward, terms)
    };
    let ((forward, mut nll), (backward, terms)) = rayon::join(forward_pass, backward_pass);
    for term in terms {
        nll += term;
    }
    Passes9 {
        forward,
        backward,
        nll,
    }
}

/// Where the white level the mismatched model holds comes from.
#[derive(Copy, Clone, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum WhiteSource {
    /// Measured from the gyros' own spectrum by `reconstruct`
    /// ([`crate::calib::white_level`], the `reconstruction` record).
    GyroSpectrum,
    /// The `instrument` record's (the log has no measured level).
    InstrumentRecord,
    /// Given by the caller ([`six_state_mismatched_with_noise`]).
    Given,
}

/// The mismatched six-state difference: the residuals' error model with a
/// Gauss–Markov rate error, seen through the filter's own gains.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct MismatchedDifference {
    /// The real filter's averaged error under the fitted error model, rad.
    pub rms: AxisRms,
    /// The true errors: white per camera axis rad²/s (held, not fitted), rate random
    /// walk rad²/s³, Gauss–Markov rate error stationary variance rad²/s² and correlation
    /// time s.
    pub a_rad2_per_s: [f64; 3],
    pub q_rad2_per_s3: [f64; 3],
    pub gm_rad2_per_s2: [f64; 3],
    pub tau_s: f64,
    /// Where the white level came from.
    pub white_source: WhiteSource,
    /// The solutions' real σ's over their stated ones (fitted; 1 when they are right),
    /// and the 1σ of its logarithm from the likelihood's curvature.
    pub sigma_scale: f64,
    pub sigma_scale_ln_sigma: f64,
    /// NLL of the best fit, and the best NLL per correlation time of [`TAU_GRID_S`].
    pub nll: f64,
    pub nll_per_tau: Vec<f64>,
    /// Likelihood evaluations of the fit.
    pub evaluations: usize,
    pub n_residuals: usize,
    pub n_throws: usize,
    pub n_samples: usize,
}

/// The pieces of each interval, at most [`CHUNK_S`] long.
fn pieces_of(model: &Model<'_>) -> Vec<Vec<(Timestamp, Sums)>> {
    model
        .solutions
        .windows(2)
        .map(|w| {
            let l = w[1].time.seconds_since(w[0].time);
            let k = ((l / CHUNK_S).ceil() as usize).max(1);
            let at = |j: usize| {
                if j == k {
                    w[1].time
                } else {
                    w[0].time
                        .offset_by_s(l * j as f64 / k as f64)
                        .unwrap_or(w[0].time)
                }
            };
            (0..k)
                .map(|j| (at(j + 1), model.motion.sums(at(j), at(j + 1))))
                .collect()
        })
        .collect()
}

/// The intervals at correlation time `tau`.
fn tau_intervals(model: &Model<'_>, pieces: &[Vec<(Timestamp, Sums)>], tau: f64) -> Tau {
    let mut forward = Vec::with_capacity(pieces.len());
    let mut backward = Vec::with_capacity(pieces.len());
    for (p, interval) in pieces.iter().zip(&model.intervals) {
        let sums: Vec<Sums> = p.iter().map(|(_, s)| *s).collect();
        forward.push(interval9(&sums, interval, tau, true));
        backward.push(interval9(&sums, interval, tau, false));
    }
    Tau {
        tau,
        forward,
        backward,
    }
}

/// Bounds of the fitted `ln` of the solutions' variance scale (σ's between a tenth and
/// ten times their stated values).
const LN_R_SCALE: (f64, f64) = (-4.605_170_185_988_091, 4.605_170_185_988_091);

/// The mismatched model fitted and combined: the star-camera headline.
///
/// `white_a` is the true white level held (rad²/s per camera axis: measured from the
/// gyros, or the record's), `white_source` where it came from; `nominal_a`, `nominal_q`
/// are the filter's own levels (the instrument record's white noise as rad²/s and bias
/// random walk as rad²/s³), which give its gains. Fitted by maximum likelihood of the
/// residuals at each correlation time of [`TAU_GRID_S`]: the rate random walk and the
/// Gauss–Markov level per camera axis, and one scale on the solutions' σ's; the best
/// correlation time is kept. The correlation times are fitted in parallel, each from
/// its own starts, so the result is the same on any thread count.
#[allow(clippy::too_many_arguments)]
pub fn six_state_mismatched(
    residual_times: &[Timestamp],
    raw: &[ResidualSample],
    counted: &[ResidualSample],
    sample_times: &[Timestamp],
    attitudes: &[Attitude],
    throws: &[Throw],
    white_a: f64,
    white_source: WhiteSource,
    nominal_a: f64,
    nominal_q: Option<f64>,
) -> Option<MismatchedDifference> {
    use rayon::prelude::*;
    if throws.is_empty() || !(white_a > 0.0 && white_a.is_finite()) {
        return None;
    }
    let model = Model::new(residual_times, raw, counted, sample_times, attitudes)?;
    let (gains, nominal) = filter_of(&model, nominal_a, nominal_q)?;
    let pieces = pieces_of(&model);
    let ln_a = white_a.ln().clamp(LN_A.0, LN_A.1);
    // y: ln q, ln s (the same on the three camera axes), ln of the solutions' variance
    // scale.
    let theta_of = |y: &[f64; 3]| {
        let q = y[0].clamp(LN_Q.0, LN_Q.1);
        let g = y[1].clamp(LN_S.0, LN_S.1);
        let x = [ln_a, ln_a, ln_a, q, q, q, g, g, g];
        (
            x.map(f64::exp),
            y[2].clamp(LN_R_SCALE.0, LN_R_SCALE.1).exp(),
        )
    };
    const N: usize = 9;
    let at = |r: (f64, f64), k: usize| r.0 + (r.1 - r.0) * k as f64 / (N - 1) as f64;
    let ln_q_own = nominal[3].max(1e-30).ln().clamp(LN_Q.0, LN_Q.1);
    let fits: Vec<(Tau, [f64; 3], f64, usize)> = TAU_GRID_S
        .par_iter()
        .map(|&tau_s| {
            let tau = tau_intervals(&model, &pieces, tau_s);
            let mut evaluations = 0;
            let mut value = |y: &[f64; 3]| {
                evaluations += 1;
                let (theta, r_scale) = theta_of(y);
                passes9(&model.solutions, &gains, &tau, &theta, r_scale).nll
            };
            // The start: the best (q, s) on a grid and the filter's own drift with the
            // best Gauss–Markov level, at the stated σ's.
            let mut start = ([0.0; 3], f64::INFINITY);
            let mut consider = |y: [f64; 3], value: &mut dyn FnMut(&[f64; 3]) -> f64| {
                let f = value(&y);
                if f < start.1 {
                    start = (y, f);
                }
            };
            for i in 0..N {
                for j in 0..N {
                    consider([at(LN_Q, i), at(LN_S, j), 0.0], &mut value);
                }
            }
            for j in 0..N {
                consider([ln_q_own, at(LN_S, j), 0.0], &mut value);
            }
            let (y, v, _) = nelder_mead_restarts(&mut value, start.0);
            let best = if v < start.1 {
                (y, v)
            } else {
                (start.0, start.1)
            };
            (tau, best.0, best.1, evaluations)
        })
        .collect();
    let evaluations = fits.iter().map(|f| f.3).sum();
    let (tau, y, nll, _) = fits.iter().min_by(|a, b| a.2.total_cmp(&b.2))?;
    let (theta, r_scale) = theta_of(y);
    let p9 = passes9(&model.solutions, &gains, tau, &theta, r_scale);
    // The σ scale's uncertainty from the likelihood's curvature in ln k² (the other
    // levels held at the fit): σ(ln k) = σ(ln k²)/2.
    let at_ln_k2 = |d: f64| {
        let (theta, r_scale) = theta_of(&[y[0], y[1], y[2] + d]);
        passes9(&model.solutions, &gains, tau, &theta, r_scale).nll
    };
    const H: f64 = 0.05;
    let curvature = (at_ln_k2(H) - 2.0 * p9.nll + at_ln_k2(-H)) / (H * H);
    let sigma_ln_scale = if curvature > 0.0 {
        0.5 / curvature.sqrt()
    } else {
        f64::INFINITY
    };
    let (rms, n_throws, n_samples) =
        combine_mismatched(&model, &pieces, &gains, &p9, tau, &theta, &nominal, throws)?;
    Some(MismatchedDifference {
        rms,
        a_rad2_per_s: [theta[0], theta[1], theta[2]],
        q_rad2_per_s3: [theta[3], theta[4], theta[5]],
        gm_rad2_per_s2: [theta[6], theta[7], theta[8]],
        tau_s: tau.tau,
        white_source,
        sigma_scale: r_scale.sqrt(),
        sigma_scale_ln_sigma: sigma_ln_scale,
        nll: *nll,
        nll_per_tau: fits.iter().map(|f| f.2).collect(),
        evaluations,
        n_residuals: model.n_residuals,
        n_throws,
        n_samples,
    })
}

/// The filter's gains and its noise levels (`[a; 3]`, `[q; 3]`) on `model`.
fn filter_of(
    model: &Model<'_>,
    nominal_a: f64,
    nominal_q: Option<f64>,
) -> Option<(FilterGains, [f64; 6])> {
    if !(nominal_a > 0.0 && nominal_q.is_none_or(|q| q >= 0.0)) {
        return None;
    }
    // Without a bias state (`bias_model = none`, a 3-state filter) the filter's rate
    // errors are not estimated: no prior on them and no drift, so its gains on them
    // vanish; the true rate errors then start at zero at a pass start.
    let mut p0 = prior();
    if nominal_q.is_none() {
        for i in 3..6 {
            p0[(i, i)] = 0.0;
        }
    }
    let nominal_q = nominal_q.unwrap_or(0.0);
    let nominal = [
        nominal_a, nominal_a, nominal_a, nominal_q, nominal_q, nominal_q,
    ];
    Some((
        filter_gains(&model.solutions, &model.intervals, &nominal, p0)?,
        nominal,
    ))
}

/// The mismatched model at given true noise levels (`theta`: white rad²/s, random walk
/// rad²/s³, Gauss–Markov variance rad²/s² per camera axis; `tau_s` its correlation
/// time) through the filter's gains at `nominal_a`, `nominal_q` (as
/// [`six_state_mismatched`]). At the filter's own levels and no Gauss–Markov term it is
/// the filter's own claim (tests/integration/evaluate.rs).
#[allow(clippy::too_many_arguments)]
pub fn six_state_mismatched_with_noise(
    residual_times: &[Timestamp],
    residuals: &[ResidualSample],
    sample_times: &[Timestamp],
    attitudes: &[Attitude],
    throws: &[Throw],
    nominal_a: f64,
    nominal_q: Option<f64>,
    theta: [f64; 9],
    tau_s: f64,
) -> Option<MismatchedDifference> {
    let model = Model::new(
        residual_times,
        residuals,
        residuals,
        sample_times,
        attitudes,
    )?;
    let (gains, nominal) = filter_of(&model, nominal_a, nominal_q)?;
    let pieces = pieces_of(&model);
    let tau = tau_intervals(&model, &pieces, tau_s);
    let p9 = passes9(&model.solutions, &gains, &tau, &theta, 1.0);
    let (rms, n_throws, n_samples) =
        combine_mismatched(&model, &pieces, &gains, &p9, &tau, &theta, &nominal, throws)?;
    Some(MismatchedDifference {
        rms,
        a_rad2_per_s: [theta[0], theta[1], theta[2]],
        q_rad2_per_s3: [theta[3], theta[4], theta[5]],
        gm_rad2_per_s2: [theta[6], theta[7], theta[8]],
        tau_s,
        white_source: WhiteSource::Given,
        sigma_scale: 1.0,
        sigma_scale_ln_sigma: f64::INFINITY,
        nll: p9.nll,
        nll_per_tau: vec![p9.nll],
        evaluations: 0,
        n_residuals: model.n_residuals,
        n_throws,
        n_samples,
    })
}

/// The real filter's averaged error over the samples of `throws`: at each piece
/// boundary of a throw the filter's forward and backward estimates are averaged with
/// the weights of its own covariances, `x̂ = W_F·x̂_F + W_B·x̂_B`, `W_F = P_B·(P_F+P_B)⁻¹`
/// (nominal), and the true error covariance of that average is
/// `W_F·P̃_F·W_Fᵀ + W_B·P̃_B·W_Bᵀ + W_F·C·W_Bᵀ + (…)ᵀ`, with `P̃` the true error
/// covariances of the passes and `C = P̃_F,εg·S⁻¹·P̃_B,gε` their cross-covariance: the
/// passes share the Gauss–Markov rate error at that time (given the full state past
/// and future are independent, and with their diffuse priors the passes' errors depend
/// on the state only through g). The trapezoid over the boundaries (≤ 0.5 s apart)
/// stands for the mean over the throw's samples; throws weigh by their sample count.
#[allow(clippy::too_many_arguments)]
fn combine_mismatched(
    model: &Model<'_>,
    pieces: &[Vec<(Timestamp, Sums)>],
    gains: &FilterGains,
    p9: &Passes9,
    tau: &Tau,
    theta: &[f64; 9],
    nominal: &[f64; 6],
    throws: &[Throw],
) -> Option<(AxisRms, usize, usize)> {
    let times: Vec<Timestamp> = model.solutions.iter().map(|s| s.time).collect();
    let s_inv = Matrix3::from_diagonal(&Vector3::new(
        1.0 / theta[6],
        1.0 / theta[7],
        1.0 / theta[8],
    ));
    let (mut sum, mut n, mut n_throws) = ([0.0; 2], 0usize, 0usize);
    for throw in throws {
        let Some(i) = times.partition_point(|&t| t <= throw.start).checked_sub(1) else {
            continue;
        };
        if i + 1 >= times.len() || times[i] != throw.start || times[i + 1] != throw.end {
            continue;
        }
        let m = throw.sample_range(model.motion.times).len();
        if m == 0 {
            continue;
        }
        let p = &pieces[i];
        let k = p.len();
        // Forward and backward to every boundary 0..=k: nominal 6-state, true 9-state.
        let mut fwd = Vec::with_capacity(k + 1);
        let (mut pn, mut pa) = (gains.posteriors.forward[i], p9.forward[i]);
        fwd.push((pn, pa));
        for (_, s) in p {
            let (c, q) = step(&Sums::zero(), s, true);
            pn = propagate(&pn, &c, &q, nominal);
            let (phi, q9) = piece9(s, tau.tau, true);
            pa = propagate9(&pa, &phi, &q9, theta);
            fwd.push((pn, pa));
        }
        let mut bwd = vec![(M6::zeros(), M9::zeros()); k + 1];
        let (mut pn, mut pa) = (gains.posteriors.backward[i + 1], p9.backward[i + 1]);
        bwd[k] = (pn, pa);
        for j in (0..k).rev() {
            let s = &p[j].1;
            let (c, q) = step(&Sums::zero(), s, false);
            pn = propagate(&pn, &c, &q, nominal);
            let (phi, q9) = piece9(s, tau.tau, false);
            pa = propagate9(&pa, &phi, &q9, theta);
            bwd[j] = (pn, pa);
        }
        let mut throw_sum = [0.0; 2];
        for j in 0..=k {
            let time = if j == 0 { throw.start } else { p[j - 1].0 };
            let attitude = model.motion.attitude_at(time)?;
            let rows = pointing_rows(attitude);
            let ((nf, af), (nb, ab)) = (&fwd[j], &bwd[j]);
            let af6: M6 = af.fixed_view::<6, 6>(0, 0).into();
            let ab6: M6 = ab.fixed_view::<6, 6>(0, 0).into();
            let c: M6 = af.fixed_view::<6, 3>(0, 6) * s_inv * ab.fixed_view::<3, 6>(6, 0);
            let angles: Matrix3<f64> = if gains.has_bias {
                let inv = (nf + nb).try_inverse()?;
                let (wf, wb) = (nb * inv, nf * inv);
                let cross = wf * c * wb.transpose();
                let total = wf * af6 * wf.transpose()
                    + wb * ab6 * wb.transpose()
                    + cross
                    + cross.transpose();
                total.fixed_view::<3, 3>(0, 0).into()
            } else {
                // A 3-state filter averages the angles alone.
                let angle = |m: &M6| -> Matrix3<f64> { m.fixed_view::<3, 3>(0, 0).into() };
                let inv = (angle(nf) + angle(nb)).try_inverse()?;
                let (wf, wb) = (angle(nb) * inv, angle(nf) * inv);
                let cross = wf * angle(&c) * wb.transpose();
                wf * angle(&af6) * wf.transpose()
                    + wb * angle(&ab6) * wb.transpose()
                    + cross
                    + cross.transpose()
            };
            let weight = if j == 0 || j == k { 0.5 } else { 1.0 };
            for (axis, h) in rows.iter().enumerate() {
                throw_sum[axis] += weight * h.dot(&(angles * h)).max(0.0);
            }
        }
        for axis in 0..2 {
            sum[axis] += throw_sum[axis] * m as f64 / k as f64;
        }
        n += m;
        n_throws += 1;
    }
    Some((AxisRms::from_sums(sum[0], sum[1], n)?, n_throws, n))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::theory::appendix_a_rms_rad;
    use crate::model::units::arcsec_to_rad;
    use approx::assert_relative_eq;

    #[test]
    fn the_closed_form_pointing_rows_are_the_residual_jacobian() {
        for (ra, dec, roll) in [(0.3, -0.7, 0.2), (2.0, 0.4, -1.1), (5.5, -1.2, 3.0)] {
            let attitude = Attitude::new(ra, dec, roll);
            let j = residual_jacobian(&attitude);
            let rows = pointing_rows(&attitude);
            for (axis, row) in rows.iter().enumerate() {
                for m in 0..3 {
                    assert_relative_eq!(j[(axis, m)], row[m], epsilon = 1e-7);
                }
            }
            // A rotation about the boresight is pure roll.
            let p = attitude.boresight();
            let about_boresight = j * p;
            assert_relative_eq!(about_boresight[0], 0.0, epsilon = 1e-7);
            assert_relative_eq!(about_boresight[1], 0.0, epsilon = 1e-7);
            assert_relative_eq!(about_boresight[2].abs(), 1.0, epsilon = 1e-6);
        }
    }

    #[test]
    fn a_gauss_markov_rate_error_composes_to_the_closed_form() {
        // At a fixed attitude (A = I) a stationary rate error of variance 1 and
        // correlation time τ puts 2τ²(T/τ − 1 + e^(−T/τ)) into the angle over T: the
        // rate error at the start moves it by τ(1 − e^(−T/τ)), the noise the rest; the
        // rate error itself gets 1 − e^(−2T/τ) from the noise.
        let (tau, t) = (30.0, 40.0);
        let one = Matrix3::identity();
        let pieces: Vec<Sums> = (0..80)
            .map(|_| {
                let mut s = Sums::zero();
                s.add(&one, t / 80.0);
                s
            })
            .collect();
        let mut total = Sums::zero();
        total.add(&one, t);
        let interval = Interval {
            sums: total,
            forward: step(&Sums::zero(), &total, true),
            backward: step(&Sums::zero(), &total, false),
        };
        let decay = (-t / tau).exp();
        for forward in [true, false] {
            let (phi, q) = interval9(&pieces, &interval, tau, forward);
            for i in 0..3 {
                let g = &q[6 + i];
                // From the noise alone, and with the start's rate error: the stationary.
                let stationary = 2.0 * tau * tau * (t / tau - 1.0 + decay);
                let from_start = (tau * (1.0 - decay)).powi(2);
                assert_relative_eq!(g[(i, i)], stationary - from_start, max_relative = 2e-3);
                assert_relative_eq!(
                    g[(i, i)] + phi[(i, 6 + i)].powi(2),
                    stationary,
                    max_relative = 1e-3
                );
                assert_relative_eq!(g[(6 + i, 6 + i)], 1.0 - decay * decay, max_relative = 1e-9);
                assert_relative_eq!(
                    phi[(i, 6 + i)],
                    if forward { 1.0 } else { -1.0 } * tau * (1.0 - decay),
                    max_relative = 1e-9
                );
                assert_relative_eq!(phi[(6 + i, 6 + i)], decay, max_relative = 1e-9);
                // Nothing leaks to the other axes.
                assert_eq!(g[((i + 1) % 3, (i + 1) % 3)], 0.0);
            }
        }
    }

    #[test]
    fn the_bounds_are_in_arcsec() {
        assert_relative_eq!(LN_ARCSEC2, arcsec_to_rad(1.0).powi(2).ln(), epsilon = 1e-12);
        assert_relative_eq!(
            crate::eval::smoother::LN_ARCSEC2,
            LN_ARCSEC2,
            epsilon = 1e-15
        );
    }

    #[test]
    fn sums_of_a_constant_rotation_are_the_closed_form_integrals() {
        // A = I held over 10 s in 0.5 s pieces: C = 10·I, ∫cᵢ = 50·eᵢ, ∫cᵢcᵢᵀ = (1000/3)·eᵢeᵢᵀ.
        let mut s = Sums::zero();
        for _ in 0..20 {
            s.add(&Matrix3::identity(), 0.5);
        }
        assert_relative_eq!(s.c, Matrix3::identity() * 10.0, epsilon = 1e-12);
        for i in 0..3 {
            let mut e = Vector3::zeros();
            e[i] = 1.0;
            assert_relative_eq!(s.s0[i], e * 50.0, epsilon = 1e-9);
            assert_relative_eq!(s.s1[i], e * e.transpose() * (1000.0 / 3.0), epsilon = 1e-9);
            assert_relative_eq!(s.w[i], e * e.transpose() * 10.0, epsilon = 1e-12);
        }
        // The forward drift noise over 10 s: q·T³/3 on the angle, q·T²/2 angle–rate, q·T.
        let (c, q) = step(&Sums::zero(), &s, true);
        assert_relative_eq!(c, Matrix3::identity() * 10.0, epsilon = 1e-12);
        assert_relative_eq!(q[3][(0, 0)], 1000.0 / 3.0, epsilon = 1e-9);
        assert_relative_eq!(q[3][(0, 3)], 50.0, epsilon = 1e-9);
        assert_relative_eq!(q[3][(3, 3)], 10.0, epsilon = 1e-12);
        // Backward: the same magnitudes, the angle–rate term of the other sign.
        let (cb, qb) = step(&Sums::zero(), &s, false);
        assert_relative_eq!(cb, -Matrix3::identity() * 10.0, epsilon = 1e-12);
        assert_relative_eq!(qb[3][(0, 0)], 1000.0 / 3.0, epsilon = 1e-9);
        assert_relative_eq!(qb[3][(0, 3)], -50.0, epsilon = 1e-9);
    }

    #[test]
    fn the_combination_on_a_moving_boresight_is_the_smoother_of_the_same_model() {
        // A boresight sweeping 0.57°/s in ra and nodding in dec, the roll turning; white
        // noise and drift on each camera axis; solutions every 40 s. The forward /
        // backward combination at a sample inside a throw must equal the
        // Rauch–Tung–Striebel smoother of the same model, which uses the forward
        // transitions only (so the backward pass's process noise is checked too).
        let rate = 10.0;
        let start = Timestamp(1_356_739_200_000_000_000);
        let at = |s: f64| Timestamp(start.0 + (s * 1e9).round() as u64);
        let n_samples = 3601;
        let sample_times: Vec<Timestamp> = (0..n_samples).map(|k| at(k as f64 / rate)).collect();
        let attitudes: Vec<Attitude> = (0..n_samples)
            .map(|k| {
                let t = k as f64 / rate;
                Attitude::new(
                    0.3 + 0.01 * t,
                    -0.7 + 0.2 * (0.05 * t).sin(),
                    0.3 + 0.002 * t,
                )
            })
            .collect();
        let motion = Motion {
            times: &sample_times,
            attitudes: &attitudes,
        };
        let arcsec2 = arcsec_to_rad(1.0).powi(2);
        let theta = [
            16.0 * arcsec2,
            9.0 * arcsec2,
            25.0 * arcsec2,
            1e-3 * arcsec2,
            5e-3 * arcsec2,
            2e-3 * arcsec2,
        ];
        let r = Vector3::new(2.25 * arcsec2, 2.25 * arcsec2, 48.0 * 48.0 * arcsec2);
        let solution_times: Vec<Timestamp> = (0..10).map(|k| at(40.0 * k as f64)).collect();
        let h: Vec<Matrix3<f64>> = solution_times
            .iter()
            .map(|&t| residual_jacobian(motion.attitude_at(t).expect("attitude")))
            .collect();
        // Forward and backward passes as the method runs them.
        let solutions: Vec<Solution> = solution_times
            .iter()
            .zip(&h)
            .enumerate()
            .map(|(k, (&time, h))| Solution {
                time,
                h: *h,
                r,
                forward: None,
                backward: None,
                forward_start: k == 0,
                backward_start: k == 9,
            })
            .collect();
        let intervals: Vec<Interval> = solution_times
            .windows(2)
            .map(|w| {
                let sums = motion.sums(w[0], w[1]);
                Interval {
                    forward: step(&Sums::zero(), &sums, true),
                    backward: step(&Sums::zero(), &sums, false),
                    sums,
                }
            })
            .collect();
        let p = filter_gains(&solutions, &intervals, &theta, prior())
            .expect("positive definite")
            .posteriors;
        // The sample at 177.3 s, inside the throw 160–200 s.
        let j = 1773;
        let node = sample_times[j];
        let partial = motion.sums(solution_times[4], node);
        let rows = pointing_rows(&attitudes[j]);
        let (full, angles) = combined_within(
            &p.forward[4],
            &p.backward[5],
            &partial,
            &intervals[4].sums,
            &theta,
            &rows,
        )
        .expect("positive definite");
        // RTS over the nodes: the solutions and the sample (no measurement there).
        let mut nodes: Vec<(Timestamp, Option<usize>)> =
            (0..10).map(|k| (solution_times[k], Some(k))).collect();
        nodes.insert(5, (node, None));
        let (mut prior_p, mut post_p, mut phis) = (Vec::new(), Vec::new(), Vec::new());
        let mut cov = prior();
        for (i, &(t, k)) in nodes.iter().enumerate() {
            if i > 0 {
                let (c, q) = step(&Sums::zero(), &motion.sums(nodes[i - 1].0, t), true);
                let mut phi = M6::identity();
                phi.fixed_view_mut::<3, 3>(0, 3).copy_from(&c);
                phis.push(phi);
                cov = propagate(&cov, &c, &q, &theta);
            }
            prior_p.push(cov);
            if let Some(k) = k {
                cov = update(&cov, &h[k], &r, None).0;
            }
            post_p.push(cov);
        }
        let mut smoothed = post_p[nodes.len() - 1];
        for i in (0..nodes.len() - 1).rev() {
            let g =
                post_p[i] * phis[i].transpose() * prior_p[i + 1].try_inverse().expect("inverse");
            smoothed = post_p[i] + g * (smoothed - prior_p[i + 1]) * g.transpose();
            if i == 5 {
                break;
            }
        }
        let angle: Matrix3<f64> = smoothed.fixed_view::<3, 3>(0, 0).into();
        for axis in 0..2 {
            let want = rows[axis].dot(&(angle * rows[axis]));
            assert_relative_eq!(full[axis], want, max_relative = 1e-4);
            // The roll and the rates inform the pointing: the angles alone do worse.
            assert!(
                angles[axis] > full[axis] * 1.001,
                "{axis}: {} vs {}",
                angles[axis],
                full[axis]
            );
        }
    }

    /// A flight at a fixed attitude sampled at `rate` Hz with solutions every 40 s and
    /// residuals of exactly ±the model's predicted σ (deterministic, both signs), for
    /// white noise `a` on every axis and no drift.
    fn still_flight(
        n_solutions: usize,
        rate: f64,
        a: f64,
        sc: f64,
        sc_roll: f64,
    ) -> (
        Vec<Timestamp>,
        Vec<ResidualSample>,
        Vec<Timestamp>,
        Vec<Attitude>,
    ) {
        let start = Timestamp(1_356_739_200_000_000_000);
        let at = |s: f64| Timestamp(start.0 + (s * 1e9).round() as u64);
        let duration = 40.0 * (n_solutions - 1) as f64;
        let n_samples = (duration * rate) as usize + 1;
        let sample_times: Vec<Timestamp> = (0..n_samples).map(|k| at(k as f64 / rate)).collect();
        let attitude = Attitude::new(1.0, -0.6, 0.4);
        let attitudes = vec![attitude; n_samples];
        let times: Vec<Timestamp> = (0..n_solutions).map(|k| at(40.0 * k as f64)).collect();
        // Residuals from the model itself so that their sample covariance is the
        // predicted one: the predicted S's eigen-directions, ±√λ alternating.
        let motion = Motion {
            times: &sample_times,
            attitudes: &attitudes,
        };
        let h = residual_jacobian(&attitude);
        let r = Vector3::new(sc * sc, sc * sc, sc_roll * sc_roll);
        let theta = [a, a, a, 0.0, 0.0, 0.0];
        let sums = motion.sums(times[0], times[1]);
        let fwd = step(&Sums::zero(), &sums, true);
        let bwd = step(&Sums::zero(), &sums, false);
        // One eigen-direction of S per residual in turn, ±√(3λ): over six residuals
        // the mean of d·dᵀ is S.
        let draw = |s: &Matrix3<f64>, k: usize| {
            let e = s.symmetric_eigen();
            let m = k % 3;
            let sign = if (k / 3).is_multiple_of(2) { 1.0 } else { -1.0 };
            e.eigenvectors.column(m) * (sign * (3.0 * e.eigenvalues[m].max(0.0)).sqrt())
        };
        let mut forward = vec![None; n_solutions];
        let mut backward = vec![None; n_solutions];
        let mut p = prior();
        for (k, residual) in forward.iter_mut().enumerate() {
            if k > 0 {
                p = propagate(&p, &fwd.0, &fwd.1, &theta);
                let mut hh = M36::zeros();
                hh.fixed_view_mut::<3, 3>(0, 0).copy_from(&h);
                let s = hh * p * hh.transpose() + Matrix3::from_diagonal(&r);
                *residual = Some(draw(&s, k));
            }
            p = update(&p, &h, &r, None).0;
        }
        p = prior();
        for k in (0..n_solutions).rev() {
            if k + 1 < n_solutions {
                p = propagate(&p, &bwd.0, &bwd.1, &theta);
                let mut hh = M36::zeros();
                hh.fixed_view_mut::<3, 3>(0, 0).copy_from(&h);
                let s = hh * p * hh.transpose() + Matrix3::from_diagonal(&r);
                backward[k] = Some(draw(&s, k + 1));
            }
            p = update(&p, &h, &r, None).0;
        }
        let residuals = (0..n_solutions)
            .map(|k| ResidualSample {
                forward: forward[k].map(|d: Vector3<f64>| (40.0, [d[0], d[1]])),
                backward: backward[k].map(|d: Vector3<f64>| (40.0, [d[0], d[1]])),
                sigma_sc_rad: [sc; 2],
                forward_roll_rad: forward[k].map(|d| d[2]),
                backward_roll_rad: backward[k].map(|d| d[2]),
                sigma_sc_roll_rad: Some(sc_roll),
            })
            .collect();
        (times, residuals, sample_times, attitudes)
    }

    #[test]
    fn white_noise_at_a_fixed_attitude_fits_and_combines_to_appendix_a() {
        // σθ0 = 0.4″ at 20 Hz (a = σθ0²·f), σsc 1.5″, roll 48″: the boresight does
        // not move, so the pointing decouples from the roll; with no drift, the white
        // level held at the true one and the filter's own gains those of the residuals'
        // model, the fit finds no drift, no Gauss–Markov term and the solutions' σ's as
        // stated, and the combination is appendix A for the samples of the middle
        // throws.
        let rate = 20.0;
        let sigma_theta0 = arcsec_to_rad(0.4 * (100.16_f64 / rate).sqrt());
        let a = sigma_theta0 * sigma_theta0 * rate;
        let (sc, sc_roll) = (arcsec_to_rad(1.5), arcsec_to_rad(48.0));
        let n = 121;
        let (times, residuals, samples, attitudes) = still_flight(n, rate, a, sc, sc_roll);
        let throws: Vec<Throw> = (20..100)
            .map(|k| Throw {
                index: k,
                start: times[k],
                end: times[k + 1],
                length_s: 40.0,
            })
            .collect();
        let headline = |white: f64| {
            six_state_mismatched(
                &times,
                &residuals,
                &residuals,
                &samples,
                &attitudes,
                &throws,
                white,
                WhiteSource::Given,
                a,
                Some(0.0),
            )
        };
        let six = headline(a).expect("estimate");
        assert_eq!(six.n_throws, 80);
        assert_eq!(six.n_residuals, 2 * (n - 1));
        for value in six.a_rad2_per_s {
            assert_relative_eq!(value, a, max_relative = 1e-12);
        }
        assert_relative_eq!(six.sigma_scale, 1.0, max_relative = 0.05);
        let want = appendix_a_rms_rad(40.0 * rate, sigma_theta0, sc);
        assert_relative_eq!(six.rms.pooled_rad, want, max_relative = 0.01);
        assert!(headline(0.0).is_none());
    }
}
