//! The unscented Kalman filter of paper §3: state (dec, roll, ra) and, when the gyros
//! carry a bias, the three biases (gyro units), `N` = 3 or 6.
//!
//! **Prediction** over a step `[t, t + dt)` holds the lag-corrected reading `g` and turns
//! every sigma point exactly by `exp(skew(ω_C·dt))` with `ω_C = camera_from_gyro_scaled·(g − b)`
//! ([`super::step`]); biases are a random walk. The points are kept as deviations from
//! the propagated centre, and the covariance is accumulated as `P` plus what the step
//! changes (the sum over points of the exact unscented covariance, rearranged so that
//! the linear part reproduces `P` itself to rounding):
//!
//! ```text
//! dᵢ = ±uⱼ + eᵢ         uⱼ = √(n+λ)·Lⱼ,  eᵢ = Δᵢ − Δ₀ (angle increments, point minus centre)
//! m  = w·Σ eᵢ,         X = w·Σⱼ uⱼ·(e₊ⱼ − e₋ⱼ)ᵀ
//! P' = P + X·Eᵀ + E·Xᵀ + w·Σ eᵢeᵢᵀ + (w₀ᶜ − 1 − w₀ᵐ)·m·mᵀ + Q       (E = [I₃; 0])
//! ```
//!
//! **Process noise** is added in the state's coordinates, not by augmenting the points:
//! the gyro white noise of density `dᵢ` (rad/s/√Hz, the angle random walk) turns the camera
//! frame over a step of `dt` by `δφ = camera_from_gyro_scaled·δθ`, `δθ` of variance
//! `diag(d²)·dt` in the gyro axes (the reading is the rate averaged over its own step, so
//! the step's length, whatever the log's rate or its jitter, sets the noise), mapped to the
//! angles by eq. 1's matrix `T(dec, roll)` at the start of the step:
//! `Q_angles = T·(M·diag(d²)·Mᵀ)·Tᵀ·dt` (a step split at a solution gives its parts
//! `dt_part`, which sum to the held reading's). A step longer than the gap limit adds
//! `σ_gap²·dt_full·dt` per camera axis (a reading held over a gap: the rate error is held,
//! so its angle error grows with the whole step); the bias block gets `σ_rw²·dt`.
//!
//! **Update** with a solution's (dec, roll, ra) and its own σ's: the measurement is the
//! state's own angles, a linear function, for which the unscented transform is exactly
//! the Kalman update; it is applied in Joseph form. Innovations wrap ra and roll into
//! `[−π, π)`; the state keeps ra ∈ [0, 2π) and roll ∈ [−π, π).

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

use super::config::FilterConfig;
use super::inputs::{BiasBank, BiasModel, GyroModel, MAX_BANK_MEMBERS, StarCameraSolution};
use super::output::SkyInnovation;
use super::sigma_points::{SigmaWeights, cholesky_lower_into};
use super::step::{MAX_POINTS, PointBatch, Trig};
use crate::model::units::{wrap_pi, wrap_two_pi};

/// State indices.
pub const DEC: usize = 0;
/// Roll index.
pub const ROLL: usize = 1;
/// Ra index.
pub const RA: usize = 2;

/// What a prediction step needs, fixed for a pass.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct StepModel {
    /// `R·O·diag(1/k)`.
    pub camera_from_gyro_scaled: Matrix3<f64>,
    /// `M·diag(d²)·Mᵀ`: camera-frame white-noise density of the rates, rad²/s (the angle
    /// variance a step of `dt` adds is this times `dt`).
    pub rate_noise_density: Matrix3<f64>,
    /// `σ_gap²`, (rad/s)², for steps longer than the gap limit: `σ_gap²·dt_full·dt` per
    /// camera axis.
    pub gap_rate_var: f64,
    /// Steps longer than this add the gap term.
    pub gap_limit_s: f64,
    /// `σ_rw²`, bias variance growth per second (0 for a bank, which steps its own).
    pub bias_var_per_s: f64,
    /// A bank's members ([`UkfState::predict`] for more than 6 states).
    pub bank: Option<BiasBank>,
    /// A bank's "fast" members (`τ` below the config's `bank_split_tau_s`), whose sum the
    /// passes keep beside the summed bias so that the combination can remove their
    /// stationary prior, which both passes hold ([`super::combine::combine_removing_prior`]).
    pub fast_members: [bool; MAX_BANK_MEMBERS],
    /// The fast members' summed stationary variance per gyro, (rad/s)² (0: none).
    pub fast_prior_var: [f64; 3],
    /// The sigma points' weights.
    pub weights: SigmaWeights,
}

impl StepModel {
    /// The step model of a gyro model and config, for `n` states.
    pub fn new(model: &GyroModel, config: &FilterConfig, n: usize) -> Self {
        let m = model.camera_from_gyro_scaled;
        let density = model.white_noise_rad_s_per_sqrt_hz;
        let variances = density.component_mul(&density);
        let rate_noise_density = m * Matrix3::from_diagonal(&variances) * m.transpose();
        let gap_rate_var = config.gap_rate_sigma_rad_s * config.gap_rate_sigma_rad_s;
        let (bias_var_per_s, bank) = match model.bias_model {
            BiasModel::None => (0.0, None),
            BiasModel::RandomWalk {
                sigma_rad_s_per_sqrt_s,
            } => (sigma_rad_s_per_sqrt_s * sigma_rad_s_per_sqrt_s, None),
            BiasModel::Bank(bank) => (0.0, Some(bank)),
        };
        // A bank's sigma points span the angles and the three summed biases.
        let n = if bank.is_some() { 6 } else { n };
        let mut fast_members = [false; MAX_BANK_MEMBERS];
        let mut fast_prior_var = [0.0; 3];
        if let Some(bank) = &bank {
            for (k, fast) in fast_members
                .iter_mut()
                .enumerate()
                .take(bank.members)
                .skip(1)
            {
                if 1.0 / bank.rate_per_s[k] < config.bank_split_tau_s {
                    *fast = true;
                    for (g, v) in fast_prior_var.iter_mut().enumerate() {
                        *v += bank.variance[k][g];
                    }
                }
            }
        }
        Self {
            camera_from_gyro_scaled: m,
            rate_noise_density,
            gap_rate_var,
            gap_limit_s: config.gap_limit_s,
            bias_var_per_s,
            bank,
            fast_members,
            fast_prior_var,
            weights: SigmaWeights::new(
                n,
                config.sigma_alpha,
                config.sigma_beta,
                config.sigma_kappa,
            ),
        }
    }
}

impl StepModel {
    /// The states a pass of `n` states packs for the combination: its own up to 6; a
    /// bank's angles and summed biases, and the fast members' sum when it has any.
    pub fn packed_states(&self, n: usize) -> usize {
        if n <= 6 {
            n
        } else if self.fast_prior_var.iter().any(|v| *v > 0.0) {
            9
        } else {
            6
        }
    }

    /// The camera-frame rate-noise density a step of the held reading `dt_full_s` long
    /// adds per second, rad²/s: `M·diag(d²)·Mᵀ`, plus `σ_gap²·dt_full·I` when the step is
    /// longer than the gap limit.
    #[inline(always)]
    pub fn noise_density_of_step(&self, dt_full_s: f64) -> Matrix3<f64> {
        if dt_full_s > self.gap_limit_s {
            self.rate_noise_density + Matrix3::identity() * (self.gap_rate_var * dt_full_s)
        } else {
            self.rate_noise_density
        }
    }
}

/// `to[i] += from[i]` (a loop the compiler vectorises).
#[inline(always)]
fn add_into(to: &mut [f64], from: &[f64]) {
    for (t, f) in to.iter_mut().zip(from) {
        *t += f;
    }
}

/// A bank's factors for one step length: each member's decay `Φ = e^(−dt/τ)` (1 for the
/// random walk) and each gyro's added variance.
#[derive(Copy, Clone, Debug)]
pub struct BankStep {
    dt_bits: u64,
    decay: [f64; MAX_BANK_MEMBERS],
    added: [[f64; 3]; MAX_BANK_MEMBERS],
}

/// The factors of the last two step lengths a pass met (the gyro clock's steps and the
/// parts of a step split at a solution), so that most steps take no exponential.
#[derive(Clone, Debug, Default)]
pub struct BankSteps {
    recent: [Option<BankStep>; 2],
    next: usize,
}

impl BankSteps {
    /// The factors for a step of `dt_s`.
    #[inline]
    fn of(&mut self, bank: &BiasBank, dt_s: f64) -> BankStep {
        let bits = dt_s.to_bits();
        for step in self.recent.iter().flatten() {
            if step.dt_bits == bits {
                return *step;
            }
        }
        let mut step = BankStep {
            dt_bits: bits,
            decay: [1.0; MAX_BANK_MEMBERS],
            added: [[0.0; 3]; MAX_BANK_MEMBERS],
        };
        for g in 0..3 {
            step.added[0][g] = bank.random_walk_var_per_s[g] * dt_s;
        }
        for k in 1..bank.members {
            let rate_dt = bank.rate_per_s[k] * dt_s;
            step.decay[k] = (-rate_dt).exp();
            let fraction = -(-2.0 * rate_dt).exp_m1();
            for g in 0..3 {
                step.added[k][g] = bank.variance[k][g] * fraction;
            }
        }
        self.recent[self.next] = Some(step);
        self.next = (self.next + 1) % self.recent.len();
        step
    }
}

/// A covariance that lost positive definiteness (the caller adds when and where).
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub struct NotPositiveDefinite;

/// Mean and covariance of the filter, state (dec, roll, ra, b₁, b₂, b₃) or its first 3.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct UkfState<const N: usize> {
    /// The mean.
    pub x: SVector<f64, N>,
    /// The covariance.
    pub p: SMatrix<f64, N, N>,
}

impl<const N: usize> UkfState<N> {
    /// The state a pass starts from at a solution: its angles and σ's, zero bias with σ
    /// `bias_sigma_rad_s`, no correlations.
    pub fn from_fix(fix: &StarCameraSolution, bias_sigma_rad_s: f64) -> Self {
        let mut x = SVector::<f64, N>::zeros();
        x[DEC] = fix.attitude.dec_rad;
        x[ROLL] = wrap_pi(fix.attitude.roll_rad);
        x[RA] = wrap_two_pi(fix.attitude.ra_rad);
        let mut p = SMatrix::<f64, N, N>::zeros();
        p[(DEC, DEC)] = fix.sigma_dec_rad * fix.sigma_dec_rad;
        p[(ROLL, ROLL)] = fix.sigma_roll_rad * fix.sigma_roll_rad;
        p[(RA, RA)] = fix.sigma_ra_rad * fix.sigma_ra_rad;
        for r in 3..N {
            p[(r, r)] = bias_sigma_rad_s * bias_sigma_rad_s;
        }
        Self { x, p }
    }

    /// Restarts at a solution (after repeated gate rejections): the angles and their σ's
    /// from the solution, the bias mean kept, its σ reset to `bias_sigma_rad_s`, no
    /// correlations.
    pub fn restart_from_fix(&mut self, fix: &StarCameraSolution, bias_sigma_rad_s: f64) {
        let bias = self.bias();
        *self = Self::from_fix(fix, bias_sigma_rad_s);
        for r in 3..N {
            self.x[r] = bias[r - 3];
        }
    }

    /// The bias part of the mean (zero for the 3-state filter; for a bank, each gyro's
    /// members summed).
    #[inline]
    pub fn bias(&self) -> Vector3<f64> {
        let mut bias = Vector3::zeros();
        for r in 3..N {
            bias[(r - 3) % 3] += self.x[r];
        }
        bias
    }

    /// [`UkfState::from_fix`] for the model's bias: a bank's random walk gets the bias
    /// prior `bias_sigma_rad_s`, its Gauss–Markov members their stationary variances.
    pub fn from_fix_for(
        fix: &StarCameraSolution,
        bias_sigma_rad_s: f64,
        model: &StepModel,
    ) -> Self {
        let mut state = Self::from_fix(fix, bias_sigma_rad_s);
        if N > 6 {
            let bank = model.bank.as_ref();
            let members = bank.map_or(1, |b| b.members);
            for r in 6..N {
                let (k, g) = ((r - 3) / 3, (r - 3) % 3);
                state.p[(r, r)] = match bank {
                    Some(bank) if k < members => bank.variance[k][g],
                    _ => 0.0,
                };
            }
        }
        state
    }

    /// [`UkfState::restart_from_fix`] for the model's bias (every member's mean kept).
    pub fn restart_from_fix_for(
        &mut self,
        fix: &StarCameraSolution,
        bias_sigma_rad_s: f64,
        model: &StepModel,
    ) {
        let kept = self.x;
        *self = Self::from_fix_for(fix, bias_sigma_rad_s, model);
        for r in 3..N {
            self.x[r] = kept[r];
        }
    }

    /// The angles and each gyro's summed bias (for up to 6 states, the state itself).
    pub fn summed(&self) -> UkfState<6> {
        self.projection(N).0
    }

    /// The angles, each gyro's summed bias and the sum of its members marked `fast`
    /// (member `k` of gyro `g` is state `3 + 3k + g`): `z = T·x`, `P_z = T·P·Tᵀ`.
    pub fn grouped(&self, fast: &[bool; MAX_BANK_MEMBERS]) -> UkfState<9> {
        self.sums::<9>(N, fast).0
    }

    /// The angles and each gyro's summed bias of a bank's state over its first `rows`
    /// states (the rest are empty), with `C = P·Sᵀ` (`S` the summing map) by columns.
    fn projection(&self, rows: usize) -> (UkfState<6>, [[f64; N]; 6]) {
        self.sums::<6>(rows, &[false; MAX_BANK_MEMBERS])
    }

    /// The summing map `T` of the first `rows` states into `K` numbers — the angles, each
    /// gyro's summed bias and, for `K = 9`, the sum of its members marked `fast` — applied:
    /// `T·x`, `T·P·Tᵀ` (symmetrised), and `P·Tᵀ` by columns.
    fn sums<const K: usize>(
        &self,
        rows: usize,
        fast: &[bool; MAX_BANK_MEMBERS],
    ) -> (UkfState<K>, [[f64; N]; K]) {
        let with_fast = K > 6;
        let members = (rows - 3) / 3;
        let p = self.p.as_slice();
        // P·Tᵀ by columns (P is column-major): the angles' columns, then the sums.
        let mut pt = [[0.0f64; N]; K];
        for (j, column) in pt.iter_mut().enumerate().take(3) {
            column[..rows].copy_from_slice(&p[j * N..j * N + rows]);
        }
        for (k, &is_fast) in fast.iter().enumerate().take(members) {
            for g in 0..3 {
                let col = 3 + 3 * k + g;
                let from = &p[col * N..col * N + rows];
                add_into(&mut pt[3 + g][..rows], from);
                if with_fast && is_fast {
                    add_into(&mut pt[6 + g][..rows], from);
                }
            }
        }
        let mut z = UkfState::<K> {
            x: SVector::zeros(),
            p: SMatrix::zeros(),
        };
        for (j, column) in pt.iter().enumerate() {
            for (i, value) in column.iter().enumerate().take(3) {
                z.p[(i, j)] = *value;
            }
            for (k, &is_fast) in fast.iter().enumerate().take(members) {
                for g in 0..3 {
                    let value = column[3 + 3 * k + g];
                    z.p[(3 + g, j)] += value;
                    if with_fast && is_fast {
                        z.p[(6 + g, j)] += value;
                    }
                }
            }
        }
        z.p = (z.p + z.p.transpose()) * 0.5;
        for i in 0..3 {
            z.x[i] = self.x[i];
        }
        for (k, &is_fast) in fast.iter().enumerate().take(members) {
            for g in 0..3 {
                z.x[3 + g] += self.x[3 + 3 * k + g];
                if with_fast && is_fast {
                    z.x[6 + g] += self.x[3 + 3 * k + g];
                }
            }
        }
        (z, pt)
    }

    /// The prediction of a bank's state (Morelande and Ristic's reduced sigma-point
    /// filter for a partially linear model): the angles' step depends on the state only
    /// through the angles and the summed biases `z = S·x`, so the unscented transform runs
    /// on `z` (13 points, [`UkfState::predict`]'s own code); the members' covariance with
    /// the angle increment follows by linear regression on `z`,
    /// `Cov(x, Δ) = P·Sᵀ·P_zz⁻¹·Cov(z, Δ)`; and the members step exactly,
    /// `y' = Φ·y + w` (`Φ = e^(−dt/τ)`, `Var w = v·(1 − Φ²)`; the random walk `σ²·dt`).
    fn predict_bank(
        &mut self,
        model: &StepModel,
        bank: &BiasBank,
        steps: &mut BankSteps,
        reading_rad_s: &Vector3<f64>,
        dt_s: f64,
        dt_full_s: f64,
    ) -> Result<(), NotPositiveDefinite> {
        let rows = (3 + 3 * bank.members).min(N);
        let (mut z, c) = self.projection(rows);
        let before = z.p;
        let cross = z.predict_cross(model, reading_rad_s, dt_s, dt_full_s)?;
        let gain = before.cholesky().ok_or(NotPositiveDefinite)?.solve(&cross);
        let step = steps.of(bank, dt_s);
        let decay = |r: usize| step.decay[(r - 3) / 3];
        // The members' rows of the angle block: (P[r, a] + Cov(y_r, Δ_a))·Φ_r.
        for r in 3..rows {
            let phi = decay(r);
            for a in 0..3 {
                let mut shift = 0.0;
                for (j, column) in c.iter().enumerate() {
                    shift += column[r] * gain[(j, a)];
                }
                let moved = (self.p[(r, a)] + shift) * phi;
                self.p[(r, a)] = moved;
                self.p[(a, r)] = moved;
            }
        }
        // The members' block: Φ·P·Φ + Q, column by column.
        let p = self.p.as_mut_slice();
        for col in 3..rows {
            let phi_col = decay(col);
            let column = &mut p[col * N..col * N + rows];
            for (r, value) in column.iter_mut().enumerate().skip(3) {
                *value *= step.decay[(r - 3) / 3] * phi_col;
            }
            let (k, g) = ((col - 3) / 3, (col - 3) % 3);
            column[col] += step.added[k][g];
        }
        for r in 3..rows {
            self.x[r] *= decay(r);
        }
        for a in 0..3 {
            for b in 0..3 {
                self.p[(a, b)] = z.p[(a, b)];
            }
            self.x[a] = z.x[a];
        }
        Ok(())
    }

    /// The same state with the bias sign flipped (mean and angle–bias covariance): the
    /// backward pass estimates `−b`.
    pub fn with_bias_flipped(&self) -> Self {
        let mut flipped = *self;
        for r in 3..N {
            flipped.x[r] = -flipped.x[r];
            for a in 0..3 {
                flipped.p[(r, a)] = -flipped.p[(r, a)];
                flipped.p[(a, r)] = -flipped.p[(a, r)];
            }
        }
        flipped
    }

    /// One prediction step of `dt_s` with the (lag-corrected, and for the backward pass
    /// negated) reading held; `dt_full_s` is the whole gyro step when this is part of a
    /// step split at a solution. `Err` when the covariance is not positive definite.
    ///
    /// On a CPU with AVX2 the same code runs compiled for 4-lane vectors, with AVX-512 for
    /// 8 ([`super::step::wide_lanes`], [`super::step::widest_lanes`]); the result is the
    /// same to the bit.
    #[inline]
    pub fn predict(
        &mut self,
        model: &StepModel,
        reading_rad_s: &Vector3<f64>,
        dt_s: f64,
        dt_full_s: f64,
    ) -> Result<(), NotPositiveDefinite> {
        self.predict_with(
            model,
            &mut BankSteps::default(),
            reading_rad_s,
            dt_s,
            dt_full_s,
        )
    }

    /// [`UkfState::predict`] with a bank's per-step factors kept in `steps` between calls
    /// (a pass keeps one: its steps have a few lengths).
    #[inline]
    pub fn predict_with(
        &mut self,
        model: &StepModel,
        steps: &mut BankSteps,
        reading_rad_s: &Vector3<f64>,
        dt_s: f64,
        dt_full_s: f64,
    ) -> Result<(), NotPositiveDefinite> {
        if N > 6
            && let Some(bank) = &model.bank
        {
            return self.predict_bank(model, bank, steps, reading_rad_s, dt_s, dt_full_s);
        }
        self.predict_cross(model, reading_rad_s, dt_s, dt_full_s)
            .map(|_| ())
    }

    /// [`UkfState::predict`] for up to 6 states, returning `Cov(x, Δ)`: each state's
    /// covariance with the step's angle increment (the part a bank's members need).
    #[inline]
    fn predict_cross(
        &mut self,
        model: &StepModel,
        reading_rad_s: &Vector3<f64>,
        dt_s: f64,
        dt_full_s: f64,
    ) -> Result<SMatrix<f64, N, 3>, NotPositiveDefinite> {
        #[cfg(target_arch = "x86_64")]
        if super::step::widest_lanes() {
            // SAFETY: the CPU has AVX-512F (checked by `widest_lanes`).
            return unsafe { self.predict_avx512(model, reading_rad_s, dt_s, dt_full_s) };
        }
        #[cfg(target_arch = "x86_64")]
        if super::step::wide_lanes() {
            // SAFETY: the CPU has AVX2 (checked by `wide_lanes`).
            return unsafe { self.predict_avx2(model, reading_rad_s, dt_s, dt_full_s) };
        }
        self.predict_portable(model, reading_rad_s, dt_s, dt_full_s)
    }

    /// [`UkfState::predict`] compiled for the baseline target (SSE2 on x86-64).
    #[inline(never)]
    pub fn predict_portable(
        &mut self,
        model: &StepModel,
        reading_rad_s: &Vector3<f64>,
        dt_s: f64,
        dt_full_s: f64,
    ) -> Result<SMatrix<f64, N, 3>, NotPositiveDefinite> {
        self.predict_lanes::<6, 14>(model, reading_rad_s, dt_s, dt_full_s)
    }

    /// [`UkfState::predict`] compiled with AVX2 (no FMA: the same roundings).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline(never)]
    unsafe fn predict_avx2(
        &mut self,
        model: &StepModel,
        reading_rad_s: &Vector3<f64>,
        dt_s: f64,
        dt_full_s: f64,
    ) -> Result<SMatrix<f64, N, 3>, NotPositiveDefinite> {
        self.predict_lanes::<8, 16>(model, reading_rad_s, dt_s, dt_full_s)
    }

    /// [`UkfState::predict`] compiled with AVX-512F (8-lane vectors; no contraction into
    /// FMA: the same roundings).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    #[inline(never)]
    unsafe fn predict_avx512(
        &mut self,
        model: &StepModel,
        reading_rad_s: &Vector3<f64>,
        dt_s: f64,
        dt_full_s: f64,
    ) -> Result<SMatrix<f64, N, 3>, NotPositiveDefinite> {
        self.predict_lanes::<8, 16>(model, reading_rad_s, dt_s, dt_full_s)
    }

    /// The prediction, the sigma points stepped as `S` (3 states) or `L` (6 states) lanes.
    // The indices are the equations' (rows, angles, columns, lanes).
    #[allow(clippy::needless_range_loop)]
    #[inline(always)]
    fn predict_lanes<const S: usize, const L: usize>(
        &mut self,
        model: &StepModel,
        reading_rad_s: &Vector3<f64>,
        dt_s: f64,
        dt_full_s: f64,
    ) -> Result<SMatrix<f64, N, 3>, NotPositiveDefinite> {
        let mut l = SMatrix::<f64, N, N>::zeros();
        if !cholesky_lower_into(&self.p, &mut l) {
            return Err(NotPositiveDefinite);
        }
        let w = model.weights;
        let spread = w.spread;
        let m_scaled = &model.camera_from_gyro_scaled;
        let trig = Trig::new(self.x[DEC], self.x[ROLL]);
        let rotation_vector = m_scaled * (reading_rad_s - self.bias()) * dt_s;
        // A point's bias deviation δb = spread·L[3.., j] lowers the rate: φ = M·(g − b − δb)·dt,
        // so its rotation deviation is Σᵣ (spread·dt·Mᵣ)·L[r, j].
        let m_spread = m_scaled * (dt_s * spread);
        // Points of columns ≥ 2 keep dec and roll; with no bias rows they also keep the
        // rate, so they move exactly as the centre does and are left out.
        let columns = if N <= 3 { 2 } else { N };
        let lanes = if N <= 3 { S } else { L };
        // The centre in every lane, then the + point of column j in lane 1 + j and its −
        // point in lane 1 + columns + j, stepped as one batch.
        let mut batch = PointBatch::centred(&trig, &rotation_vector);
        for j in 0..columns {
            let mut rotation_deviation = Vector3::zeros();
            for r in 3.max(j)..N {
                rotation_deviation += m_spread.column(r - 3) * l[(r, j)];
            }
            let (plus, minus) = (1 + j, 1 + columns + j);
            batch.set_rotation(plus, &(rotation_vector - rotation_deviation));
            batch.set_rotation(minus, &(rotation_vector + rotation_deviation));
            if j < 2 {
                let (up, down) = trig.shifted_pair(l[(DEC, j)] * spread, l[(ROLL, j)] * spread);
                batch.set_trig(plus, &up);
                batch.set_trig(minus, &down);
            }
        }
        batch.run::<S, L>(2 * columns + 1);
        let increments = batch.all_increments();
        let centre = Vector3::new(increments[0][0], increments[1][0], increments[2][0]);

        // Angle deviations of the propagated points from the propagated centre, e₊ⱼ and
        // e₋ⱼ, and per column their difference, their sum and the products of Σ e·eᵀ's
        // lower triangle (all in lanes over the columns).
        let mut e = [[0.0f64; MAX_POINTS]; 3];
        for (deviation, increment) in e.iter_mut().zip(increments) {
            for i in 0..lanes {
                deviation[i] = increment[i] - increment[0];
            }
        }
        let mut difference = [[0.0f64; N]; 3];
        let mut sum = [[0.0f64; N]; 3];
        for a in 0..3 {
            for j in 0..columns {
                let (e_plus, e_minus) = (e[a][1 + j], e[a][1 + columns + j]);
                difference[a][j] = e_plus - e_minus;
                sum[a][j] = e_plus + e_minus;
            }
        }
        let mut products = [[0.0f64; N]; 6];
        let mut k = 0;
        for a in 0..3 {
            for b in 0..=a {
                for j in 0..columns {
                    let (plus, minus) = (1 + j, 1 + columns + j);
                    products[k][j] = e[a][plus] * e[b][plus] + e[a][minus] * e[b][minus];
                }
                k += 1;
            }
        }
        // Summed over the columns in order: Σ L[r, j]·(e₊ⱼ − e₋ⱼ) (X before its factor
        // w·spread; rows r < j add L's exact zeros), Σ (e₊ + e₋), Σ e·eᵀ.
        let mut x_cross = [[0.0f64; N]; 3];
        let mut mean_shift = [0.0f64; 3];
        let mut second_order = [0.0f64; 6];
        for j in 0..columns {
            for a in 0..3 {
                for r in 0..N {
                    x_cross[a][r] += l[(r, j)] * difference[a][j];
                }
                mean_shift[a] += sum[a][j];
            }
            for k in 0..6 {
                second_order[k] += products[k][j];
            }
        }
        let cross_scale = w.other * spread;
        for shift in &mut mean_shift {
            *shift *= w.other;
        }
        let centre_weight = w.cov_centre - 1.0 - w.mean_centre;
        let noise = angle_noise(model, &trig, dt_s, dt_full_s);

        // P' = P + X·Eᵀ + E·Xᵀ + (angle block terms) + Q_bias.
        let mut k = 0;
        for a in 0..3 {
            for b in 0..=a {
                let change = cross_scale * (x_cross[b][a] + x_cross[a][b])
                    + second_order[k] * w.other
                    + mean_shift[a] * mean_shift[b] * centre_weight
                    + noise[k];
                k += 1;
                let value = self.p[(a, b)] + change;
                self.p[(a, b)] = value;
                self.p[(b, a)] = value;
            }
        }
        for r in 3..N {
            for a in 0..3 {
                let value = self.p[(r, a)] + cross_scale * x_cross[a][r];
                self.p[(r, a)] = value;
                self.p[(a, r)] = value;
            }
            self.p[(r, r)] += model.bias_var_per_s * dt_s;
        }
        self.x[DEC] += centre[0] + mean_shift[0];
        self.x[ROLL] = wrap_pi(self.x[ROLL] + centre[1] + mean_shift[1]);
        self.x[RA] = wrap_two_pi(self.x[RA] + centre[2] + mean_shift[2]);
        let mut cross = SMatrix::<f64, N, 3>::zeros();
        for r in 0..N {
            for a in 0..3 {
                cross[(r, a)] = cross_scale * x_cross[a][r];
            }
        }
        Ok(cross)
    }

    /// The innovation of a solution against this (predicted) state, and, unless the gate
    /// refuses it, the update. `Err` when S or the updated P is not positive definite.
    pub fn update(
        &mut self,
        fix: &StarCameraSolution,
        gate_chi2: Option<f64>,
    ) -> Result<SkyInnovation, NotPositiveDefinite> {
        let nu = Vector3::new(
            fix.attitude.dec_rad - self.x[DEC],
            wrap_pi(fix.attitude.roll_rad - self.x[ROLL]),
            wrap_pi(fix.attitude.ra_rad - self.x[RA]),
        );
        let r = Matrix3::from_diagonal(&Vector3::new(
            fix.sigma_dec_rad * fix.sigma_dec_rad,
            fix.sigma_roll_rad * fix.sigma_roll_rad,
            fix.sigma_ra_rad * fix.sigma_ra_rad,
        ));
        let s: Matrix3<f64> = self.p.fixed_view::<3, 3>(0, 0) + r;
        let s_chol = s.cholesky().ok_or(NotPositiveDefinite)?;
        let chi2 = nu.dot(&s_chol.solve(&nu));
        let rejected = gate_chi2.is_some_and(|gate| chi2.is_nan() || chi2 > gate);
        let cos_dec = self.x[DEC].cos();
        let innovation = SkyInnovation {
            ddec_rad: nu[0],
            dxdec_rad: nu[2] * cos_dec,
            droll_rad: nu[1],
            sigma_ddec_rad: s[(0, 0)].sqrt(),
            sigma_dxdec_rad: s[(2, 2)].sqrt() * cos_dec,
            sigma_droll_rad: s[(1, 1)].sqrt(),
            chi2,
            log_det_s: 2.0 * s_chol.l_dirty().diagonal().map(f64::ln).sum(),
            rejected,
        };
        if rejected {
            return Ok(innovation);
        }
        // K = P·Hᵀ·S⁻¹, Hᵀ = E.
        let p_ht: SMatrix<f64, N, 3> = self.p.fixed_view::<N, 3>(0, 0).into_owned();
        let gain: SMatrix<f64, N, 3> = (s_chol.solve(&p_ht.transpose())).transpose();
        self.x += gain * nu;
        self.x[ROLL] = wrap_pi(self.x[ROLL]);
        self.x[RA] = wrap_two_pi(self.x[RA]);
        if N > 6 {
            // Joseph form expanded, N² not N³: P − K·(HP) − (HP)ᵀ·Kᵀ + K·S·Kᵀ.
            let k_hp = gain * p_ht.transpose();
            let k_s_k = gain * s * gain.transpose();
            let p = self.p - k_hp - k_hp.transpose() + k_s_k;
            self.p = (p + p.transpose()) * 0.5;
            return Ok(innovation);
        }
        // Joseph form: (I − K·H)·P·(I − K·H)ᵀ + K·R·Kᵀ.
        let mut i_kh = SMatrix::<f64, N, N>::identity();
        for r_ in 0..N {
            for a in 0..3 {
                i_kh[(r_, a)] -= gain[(r_, a)];
            }
        }
        let p = i_kh * self.p * i_kh.transpose() + gain * r * gain.transpose();
        self.p = (p + p.transpose()) * 0.5;
        Ok(innovation)
    }
}

/// The lower triangle (`(a, b)`, `b ≤ a`, row by row) of `Q_angles = T·C·Tᵀ·dt`, with
/// `C = M·diag(d²)·Mᵀ` ([`StepModel::noise_density_of_step`]: plus `σ_gap²·dt_full·I` on a
/// gap) and T eq. 1's matrix (rows dec, roll, ra) at the start of the step:
///
/// ```text
///     ⎡  cos r           0   sin r        ⎤
/// T = ⎢  sin r·tan d     1  −cos r·tan d  ⎥
///     ⎣ −sin r·sec d     0   cos r·sec d  ⎦
/// ```
///
/// The products of `(T·C)·Tᵀ` in nalgebra's order, less those with T's exact zeros and
/// ones (the same roundings: tested against the matrix product).
#[inline(always)]
fn angle_noise(model: &StepModel, trig: &Trig, dt_s: f64, dt_full_s: f64) -> [f64; 6] {
    let (s_roll, c_roll) = (trig.sin_roll, trig.cos_roll);
    let sec_dec = 1.0 / trig.cos_dec;
    let tan_dec = trig.sin_dec * sec_dec;
    let t = [
        [c_roll, 0.0, s_roll],
        [s_roll * tan_dec, 1.0, -c_roll * tan_dec],
        [-s_roll * sec_dec, 0.0, c_roll * sec_dec],
    ];
    let c = &model.noise_density_of_step(dt_full_s);
    // A = T·C; rows 0 and 2 of T have a zero in the middle, row 1 a one.
    let mut tc = [[0.0f64; 3]; 3];
    for j in 0..3 {
        tc[0][j] = t[0][0] * c[(0, j)] + t[0][2] * c[(2, j)];
        tc[1][j] = (t[1][0] * c[(0, j)] + c[(1, j)]) + t[1][2] * c[(2, j)];
        tc[2][j] = t[2][0] * c[(0, j)] + t[2][2] * c[(2, j)];
    }
    let scale = dt_s;
    // (A·Tᵀ)[a][b] = Σⱼ A[a][j]·T[b][j]; T[b][1] is 0 for b = 0, 2 and 1 for b = 1.
    let entry = |a: usize, b: usize| -> f64 {
        let sum = if b == 1 {
            (tc[a][0] * t[1][0] + tc[a][1]) + tc[a][2] * t[1][2]
        } else {
            tc[a][0] * t[b][0] + tc[a][2] * t[b][2]
        };
        sum * scale
    };
    [
        entry(0, 0),
        entry(1, 0),
        entry(1, 1),
        entry(2, 0),
        entry(2, 1),
        entry(2, 2),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::filter::step::step_increments_general;
    use crate::model::test_rng::TestRng;
    use nalgebra::{Rotation3, SMatrix};

    /// The plain unscented prediction, with nothing of [`UkfState::predict`]'s structure:
    /// all `2N + 1` points `x ± √(N+λ)·Lⱼ` as full states (nalgebra's Cholesky), each
    /// stepped by the rotation matrices ([`step_increments_general`]) with its own bias,
    /// the weighted mean, and the weighted covariance about it (angles relative to the
    /// propagated centre, wrapped), plus `Q`.
    fn reference_predict<const N: usize>(
        state: &UkfState<N>,
        model: &StepModel,
        reading: &Vector3<f64>,
        dt_s: f64,
        dt_full_s: f64,
    ) -> UkfState<N> {
        let w = model.weights;
        let l = state.p.cholesky().expect("positive definite").l();
        let mut points = vec![state.x];
        for j in 0..N {
            points.push(state.x + l.column(j) * w.spread);
            points.push(state.x - l.column(j) * w.spread);
        }
        let propagated: Vec<SVector<f64, N>> = points
            .iter()
            .map(|x| {
                let mut bias = Vector3::zeros();
                for r in 3..N {
                    bias[r - 3] = x[r];
                }
                let phi = model.camera_from_gyro_scaled * (reading - bias) * dt_s;
                let step = step_increments_general(&Trig::new(x[DEC], x[ROLL]), &phi);
                let mut y = *x;
                for a in 0..3 {
                    y[a] += step[a];
                }
                y
            })
            .collect();
        let centre = propagated[0];
        let deviation = |y: &SVector<f64, N>| {
            let mut d = y - centre;
            d[ROLL] = wrap_pi(d[ROLL]);
            d[RA] = wrap_pi(d[RA]);
            d
        };
        let weight = |i: usize, mean: bool| match (i, mean) {
            (0, true) => w.mean_centre,
            (0, false) => w.cov_centre,
            _ => w.other,
        };
        let mut mean_deviation = SVector::<f64, N>::zeros();
        for (i, y) in propagated.iter().enumerate() {
            mean_deviation += deviation(y) * weight(i, true);
        }
        let mut p = SMatrix::<f64, N, N>::zeros();
        for (i, y) in propagated.iter().enumerate() {
            let d = deviation(y) - mean_deviation;
            p += d * d.transpose() * weight(i, false);
        }
        // Q: eq. 1's matrix at the start, and the bias random walk.
        let (s_dec, c_dec) = state.x[DEC].sin_cos();
        let (s_roll, c_roll) = state.x[ROLL].sin_cos();
        #[rustfmt::skip]
        let t = Matrix3::new(
            c_roll, 0.0, s_roll,
            s_roll * s_dec / c_dec, 1.0, -c_roll * s_dec / c_dec,
            -s_roll / c_dec, 0.0, c_roll / c_dec,
        );
        // White noise: d²·dt through M; a gap adds σ_gap²·dt_full·dt.
        let mut cov = model.rate_noise_density;
        if dt_full_s > model.gap_limit_s {
            cov += Matrix3::identity() * (model.gap_rate_var * dt_full_s);
        }
        let q = t * cov * t.transpose() * dt_s;
        for a in 0..3 {
            for b in 0..3 {
                p[(a, b)] += q[(a, b)];
            }
        }
        for r in 3..N {
            p[(r, r)] += model.bias_var_per_s * dt_s;
        }
        let mut x = centre + mean_deviation;
        x[ROLL] = wrap_pi(x[ROLL]);
        x[RA] = wrap_two_pi(x[RA]);
        UkfState { x, p }
    }

    /// A random filter state: angles anywhere but near the poles, σ's from well converged
    /// to lost (up to 0.3° and 0.03°/s), random correlations.
    fn random_state<const N: usize>(rng: &mut TestRng) -> UkfState<N> {
        let mut x = SVector::<f64, N>::zeros();
        x[DEC] = rng.range(-1.4, 1.4);
        x[ROLL] = rng.range(-std::f64::consts::PI, std::f64::consts::PI);
        x[RA] = rng.range(0.0, std::f64::consts::TAU);
        let mut scale = SVector::<f64, N>::zeros();
        for r in 0..N {
            if r < 3 {
                scale[r] = rng.log_range(1e-7, 5e-3);
            } else {
                x[r] = rng.range(-1e-3, 1e-3);
                scale[r] = rng.log_range(1e-9, 5e-4);
            }
        }
        // A correlation matrix from a random factor, scaled.
        let a = SMatrix::<f64, N, N>::from_fn(|_, _| rng.range(-1.0, 1.0));
        let c = a * a.transpose() + SMatrix::<f64, N, N>::identity() * 0.05;
        let d = c.diagonal().map(|v| 1.0 / v.sqrt());
        let p = SMatrix::<f64, N, N>::from_fn(|i, j| c[(i, j)] * d[i] * d[j] * scale[i] * scale[j]);
        UkfState { x, p }
    }

    fn step_model(n: usize, rng: &mut TestRng, alpha: f64) -> StepModel {
        let angles = Vector3::new(
            rng.range(-0.3, 0.3),
            rng.range(-0.3, 0.3),
            rng.range(-0.3, 0.3),
        );
        let m = Rotation3::from_scaled_axis(angles).into_inner()
            * Matrix3::from_diagonal(&Vector3::new(1.003, 0.998, 1.0015));
        let model = GyroModel {
            camera_from_gyro_scaled: m,
            readout_lag_s: 0.0,
            white_noise_rad_s_per_sqrt_hz: Vector3::new(2e-5, 1.5e-5, 3e-5),
            bias_model: if n == 3 {
                BiasModel::None
            } else {
                BiasModel::RandomWalk {
                    sigma_rad_s_per_sqrt_s: 5e-8,
                }
            },
        };
        let config = FilterConfig {
            sigma_alpha: alpha,
            ..FilterConfig::default()
        };
        StepModel::new(&model, &config, n)
    }

    /// A random prediction: model, state, reading, `dt_s`, `dt_full_s`. Rates up to 2°/s,
    /// steps from one sample (at 50 Hz to 1 kHz) to a long gap (the general path), some
    /// split.
    fn random_case<const N: usize>(
        rng: &mut TestRng,
        case: usize,
    ) -> (StepModel, UkfState<N>, Vector3<f64>, f64, f64) {
        let alpha = if case % 3 == 2 { 0.5 } else { 1.0 };
        let model = step_model(N, rng, alpha);
        let state = random_state::<N>(rng);
        let rate = rng.log_range(1e-5, 0.035);
        let reading = Vector3::new(
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
        ) * rate;
        // Any gyro rate from 1 kHz to 50 Hz, jittered; every tenth step a gap.
        let dt_full_s = if case % 10 == 9 {
            rng.range(0.5, 3.0)
        } else {
            rng.log_range(1.0 / 1000.0, 1.0 / 50.0)
        };
        let dt_s = if case % 4 == 3 {
            dt_full_s * rng.range(0.0, 1.0)
        } else {
            dt_full_s
        };
        (model, state, reading, dt_s, dt_full_s)
    }

    fn check<const N: usize>(seed: u64) {
        let mut rng = TestRng(seed);
        for case in 0..3000 {
            let (model, state, reading, dt_s, dt_full_s) = random_case::<N>(&mut rng, case);
            let mut fast = state;
            fast.predict(&model, &reading, dt_s, dt_full_s)
                .expect("positive definite");
            let want = reference_predict(&state, &model, &reading, dt_s, dt_full_s);
            for a in 0..N {
                let difference = if a == ROLL || a == RA {
                    wrap_pi(fast.x[a] - want.x[a])
                } else {
                    fast.x[a] - want.x[a]
                };
                // The reference rounds whole angles (~1e-16 of 2π) in every point.
                let tol = 1e-14 + 1e-9 * want.p[(a, a)].sqrt();
                assert!(
                    difference.abs() < tol,
                    "case {case}: x[{a}] {} vs {} ({difference:e})",
                    fast.x[a],
                    want.x[a]
                );
            }
            for a in 0..N {
                for b in 0..N {
                    let scale = (want.p[(a, a)] * want.p[(b, b)]).sqrt();
                    let difference = fast.p[(a, b)] - want.p[(a, b)];
                    assert!(
                        difference.abs() < 1e-8 * scale + 1e-28,
                        "case {case}: P[{a},{b}] {:e} vs {:e} ({:e} of the σ's)",
                        fast.p[(a, b)],
                        want.p[(a, b)],
                        difference / scale
                    );
                }
            }
        }
    }

    /// The optimised prediction (lower-triangular factor, the points of columns ≥ 2
    /// sharing the centre's trigonometry, series step in vector lanes, covariance as `P`
    /// plus its change) against the plain unscented transform, on random states.
    #[test]
    fn prediction_matches_the_plain_unscented_transform() {
        check::<6>(0x0b5e_0006);
        check::<3>(0x0b5e_0003);
    }

    #[cfg(target_arch = "x86_64")]
    fn same_bits<const N: usize>(a: &UkfState<N>, b: &UkfState<N>) -> bool {
        let bits = |s: &UkfState<N>| -> Vec<u64> {
            s.x.iter().chain(s.p.iter()).map(|v| v.to_bits()).collect()
        };
        bits(a) == bits(b)
    }

    /// The AVX2 and AVX-512 predictions against the portable one: the same bits, on random
    /// states and along a long run of steps with updates (a converged filter). Skipped (and
    /// said so) on a CPU without AVX2, where only the portable path exists; the AVX-512
    /// comparison needs a CPU with AVX-512F.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx2_and_portable_predictions_agree_to_the_bit() {
        if !crate::filter::step::wide_lanes() {
            eprintln!("no AVX2 on this CPU: only the portable path runs; nothing to compare");
            return;
        }
        fn paths<const N: usize>(seed: u64) {
            let mut rng = TestRng(seed);
            for case in 0..3000 {
                let (model, state, reading, dt_s, dt_full_s) = random_case::<N>(&mut rng, case);
                let (mut wide, mut portable) = (state, state);
                // SAFETY: the CPU has AVX2 (checked above).
                let wide_result = unsafe { wide.predict_avx2(&model, &reading, dt_s, dt_full_s) };
                let portable_result = portable.predict_portable(&model, &reading, dt_s, dt_full_s);
                assert_eq!(wide_result, portable_result, "case {case}");
                assert!(
                    same_bits(&wide, &portable),
                    "case {case}: {wide:?} vs {portable:?}"
                );
                if crate::filter::step::widest_lanes() {
                    let mut widest = state;
                    // SAFETY: the CPU has AVX-512F (checked).
                    let widest_result =
                        unsafe { widest.predict_avx512(&model, &reading, dt_s, dt_full_s) };
                    assert_eq!(widest_result, portable_result, "case {case}");
                    assert!(same_bits(&widest, &portable), "case {case}: AVX-512");
                }
            }
            // A run: 100.16 Hz, a solution every 40 s where the filter already is.
            let model = step_model(N, &mut rng, 1.0);
            let start = random_state::<N>(&mut rng);
            let (mut wide, mut portable, mut widest) = (start, start, start);
            let has_avx512 = crate::filter::step::widest_lanes();
            let mut reading = Vector3::new(1e-3, -2e-3, 5e-4);
            for k in 0..40_000 {
                reading += Vector3::new(
                    rng.range(-1.0, 1.0),
                    rng.range(-1.0, 1.0),
                    rng.range(-1.0, 1.0),
                ) * 1e-5;
                // SAFETY: as above.
                unsafe { wide.predict_avx2(&model, &reading, 0.01, 0.01) }.expect("pd");
                portable
                    .predict_portable(&model, &reading, 0.01, 0.01)
                    .expect("pd");
                if has_avx512 {
                    // SAFETY: the CPU has AVX-512F (checked).
                    unsafe { widest.predict_avx512(&model, &reading, 0.01, 0.01) }.expect("pd");
                } else {
                    widest = portable;
                }
                if k % 4000 == 0 {
                    for state in [&mut wide, &mut portable, &mut widest] {
                        let fix = StarCameraSolution {
                            attitude: crate::model::attitude::Attitude::new(
                                state.x[RA] + 1e-5,
                                state.x[DEC] - 1e-5,
                                state.x[ROLL],
                            ),
                            sigma_dec_rad: 1e-5,
                            sigma_roll_rad: 1e-4,
                            sigma_ra_rad: 1e-5,
                            t: crate::model::time::Timestamp::from_nanos(0),
                            publish_time: crate::model::time::Timestamp::from_nanos(0),
                            camera: 0,
                        };
                        state.update(&fix, None).expect("pd");
                    }
                }
                assert!(same_bits(&wide, &portable), "step {k}");
                assert!(same_bits(&widest, &portable), "step {k}: AVX-512");
            }
        }
        paths::<6>(0x0a5c_0006);
        paths::<3>(0x0a5c_0003);
    }

    /// The white process noise of a step is `d²·Δt` at any rate; at regular 100.16 Hz
    /// steps (on the nanosecond grid) it is the old per-sample model `σ²·Δt²` with
    /// `σ = d·√100.16` to ~1e-7; a step split at a solution adds the same in its parts.
    #[test]
    fn white_process_noise_is_the_density_squared_times_the_step() {
        let mut rng = TestRng(0xd5_0001);
        let model = step_model(6, &mut rng, 1.0);
        let trig = Trig::new(0.3, -1.1);
        for dt_s in [1e-3, 0.005, 0.009_984_025, 0.02] {
            let q = angle_noise(&model, &trig, dt_s, dt_s);
            let per_second = angle_noise(&model, &trig, 1.0, dt_s);
            for k in 0..6 {
                assert!((q[k] - per_second[k] * dt_s).abs() <= 1e-15 * per_second[k].abs());
            }
            let (first, second) = (dt_s * 0.3, dt_s * 0.7);
            let parts = [
                angle_noise(&model, &trig, first, dt_s),
                angle_noise(&model, &trig, second, dt_s),
            ];
            for k in 0..6 {
                let sum = parts[0][k] + parts[1][k];
                assert!((sum - q[k]).abs() <= 1e-14 * q[k].abs().max(1e-300), "{k}");
            }
        }
        // 100.16 Hz on the nanosecond grid: 9 984 025 or 9 984 026 ns.
        let dt_s = 9_984_026e-9;
        let new = angle_noise(&model, &trig, dt_s, dt_s);
        let old = angle_noise(&model, &trig, 1.0, dt_s).map(|v| v * 100.16 * dt_s * dt_s);
        for k in 0..6 {
            assert!(
                (new[k] / old[k] - 1.0).abs() < 2e-7,
                "{k}: {:e} vs {:e}",
                new[k],
                old[k]
            );
        }
    }

    /// [`angle_noise`] gives the bits of the matrix product it replaces.
    #[test]
    fn angle_noise_is_the_matrix_product_to_the_bit() {
        let mut rng = TestRng(0x7c7_0001);
        for case in 0..2000 {
            let model = step_model(6, &mut rng, 1.0);
            let trig = Trig::new(rng.range(-1.5, 1.5), rng.range(-3.2, 3.2));
            let dt_full_s = if case % 2 == 0 { 0.01 } else { 2.0 };
            let dt_s = dt_full_s * rng.range(0.0, 1.0);
            let sec_dec = 1.0 / trig.cos_dec;
            let tan_dec = trig.sin_dec * sec_dec;
            let (s_roll, c_roll) = (trig.sin_roll, trig.cos_roll);
            #[rustfmt::skip]
            let t = Matrix3::new(
                c_roll,            0.0, s_roll,
                s_roll * tan_dec,  1.0, -c_roll * tan_dec,
                -s_roll * sec_dec, 0.0, c_roll * sec_dec,
            );
            let cov = if dt_full_s > model.gap_limit_s {
                model.rate_noise_density + Matrix3::identity() * (model.gap_rate_var * dt_full_s)
            } else {
                model.rate_noise_density
            };
            let want = t * cov * t.transpose() * dt_s;
            let got = angle_noise(&model, &trig, dt_s, dt_full_s);
            let mut k = 0;
            for a in 0..3 {
                for b in 0..=a {
                    assert_eq!(
                        got[k].to_bits(),
                        want[(a, b)].to_bits(),
                        "case {case}: Q[{a},{b}] {:e} vs {:e}",
                        got[k],
                        want[(a, b)]
                    );
                    k += 1;
                }
            }
        }
    }
}
