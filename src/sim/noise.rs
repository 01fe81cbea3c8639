//! Gyro noise (paper eq. 2): white noise plus a power-law ("1/f") part, generated one
//! sample at a time with bounded memory. The estimator that fits eq. 2 back to a series
//! is test support (`power_law`, compiled for the tests only).
//!
//! The one-sided power spectral density of a gyro's noise is (paper eq. 2,
//! conventions.md §2)
//!
//! ```text
//! P(f) = n·(1 + (f_knee/f)^α),     n = 2σ²/f_s
//! ```
//!
//! with σ the white noise per sample at the sample rate `f_s` (40″/s per 100.16 Hz
//! sample, an angle random walk of 4.0″/√s), f_knee ≈ 5e-3 Hz and α ∈ [1, 1.5].
//!
//! **Method (power-law part).** The paper shapes an FFT of a whole flight; a streaming
//! simulator cannot hold 95 M samples, so [`PowerLawNoise`] sums a bank of first-order
//! Gauss–Markov (Ornstein–Uhlenbeck) processes whose corner frequencies `f_j` are spaced
//! logarithmically, [`CORNERS_PER_DECADE`] per decade, from `f_min_hz` to a top corner
//! `f_top = min(1000·f_knee, f_s/10)`. An OU process of stationary variance `v` and
//! corner `f_c` has the Lorentzian spectrum `S(f) = (2v/π)·f_c/(f_c² + f²)`. With
//! `v_j = c·f_j^(1−α)` the sum is a Riemann sum, in `ln f_j` with step `Δ = ln 10 / 3`,
//! of an integral that is exactly a power law,
//!
//! ```text
//! Σ_j (2v_j/π)·f_j/(f_j² + f²)  ≈  (2c/(πΔ))·f^(−α)·∫₀^∞ u^(1−α)/(1+u²) du
//!                               =  (c/Δ)·f^(−α) / sin(πα/2)        (0 < α < 2)
//! ```
//!
//! so `c = n·f_knee^α·Δ·sin(πα/2)`. The integrand is analytic in a strip of half-width
//! π/2 in `ln u`, so the ripple of the Riemann sum is of order `exp(−π²/Δ)` ≈ 3e-6 at
//! three corners per decade. The band edges are corrected by folding the missing corners
//! into the end ones (below `f_min`: a geometric series in `f_j^(2−α)` whose terms all
//! look like `f_j/f²` at the frequencies that matter; above `f_top`: one in `f_j^(−α)`,
//! flat there). The bank then follows `n·(f_knee/f)^α` within 1 % from `10·f_min` to
//! `f_top/10` for α from 0.3 to 1.95 (within 0.25 % for α ∈ [1, 1.5]; test
//! `bank_spectrum_follows_power_law`), and within 4 % from `3·f_min` for α ≤ 1.5; it levels off to a plateau
//! below `f_min` (below the inverse of an 11-day flight at the 1e-6 Hz default) and falls
//! as `f^(−2)` above `f_top`, where the power-law part is below 1e-3 of the white level
//! (at `f_top = 1000·f_knee`) or, at `f_top = f_s/10`, below a per cent. α ≥ 2 cannot
//! be made from Lorentzians (each falls as `f^(−2)`) and is refused.
//!
//! **Cost.** Each OU process is stepped only every `D_j ≈ τ_j·f_s/16` samples (16 steps
//! per correlation time `τ_j = 1/(2π f_j)`, exact OU transitions) and linearly
//! interpolated in between, so the ~21 processes cost about two Gaussian draws per
//! sample whatever the rate.
//!
//! **The white level and the readout.** `n` is a spectral density: a box-car readout
//! (`sim::readout`) keeps it at low frequency but lowers the per-sample σ of its
//! output, whose samples overlap. [`GyroNoise::new`] generates the white part at
//! `σ = √(n·f_s/2)` for its sample rate, which keeps eq. 2 (and the 4.0″/√s random walk
//! that sets the throw RMS of appendix A) at the readout's output;
//! [`GyroNoise::with_white_sigma`] sets the per-sample σ instead (e.g. `σ_out / gain`
//! to get 40″/s per output sample, which raises the random walk by the factor given in
//! `sim::readout`).

use rand::{Rng, RngExt};
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};
use std::f64::consts::{PI, TAU};

use crate::Error;
use crate::model::power_law::lorentzian_bank;
use crate::model::time::SENSOR_RATE_HZ;
use crate::model::units::arcsec_to_rad;
use crate::validate::{config_error, require_non_negative, require_positive};

/// Corner frequencies of the OU bank per decade.
pub const CORNERS_PER_DECADE: f64 = 3.0;
/// OU steps per correlation time; between steps the process is interpolated.
const STEPS_PER_CORRELATION_TIME: f64 = 16.0;
/// The top corner is at most this many knee frequencies…
const TOP_CORNER_PER_KNEE: f64 = 1000.0;
/// …and at most this fraction of the sample rate.
const TOP_CORNER_PER_SAMPLE_RATE: f64 = 0.1;

/// One first-order Gauss–Markov process of the bank, stepped every `steps_per_update`
/// samples and linearly interpolated in between.
#[derive(Clone, Debug)]
struct OuProcess {
    /// Corner frequency `f_c = 1/(2πτ)`.
    corner_hz: f64,
    /// Stationary variance `v` (the input's units squared).
    variance: f64,
    /// Decay per step, `exp(−h/τ)`.
    decay: f64,
    /// Innovation σ per step, `√(v·(1 − exp(−2h/τ)))`.
    innovation_sigma: f64,
    /// Samples per step `D`.
    steps_per_update: u64,
    /// Samples left in the current segment.
    countdown: u64,
    /// The interpolated value at the current sample.
    value: f64,
    /// Per-sample increment of the interpolation.
    slope: f64,
    /// The process state at the end of the current segment.
    target: f64,
}

impl OuProcess {
    /// Draws the state from its stationary distribution and starts the first segment.
    fn start(&mut self, rng: &mut impl Rng) {
        let z: f64 = rng.sample(StandardNormal);
        self.target = self.variance.sqrt() * z;
        self.begin_segment(rng);
    }

    /// One exact OU transition over `D` samples: the interpolation runs from the old
    /// state to the new one.
    fn begin_segment(&mut self, rng: &mut impl Rng) {
        let z: f64 = rng.sample(StandardNormal);
        self.value = self.target;
        self.target = self.decay * self.target + self.innovation_sigma * z;
        self.slope = (self.target - self.value) / self.steps_per_update as f64;
        self.countdown = self.steps_per_update;
    }

    /// Moves to the next sample.
    #[inline]
    fn advance(&mut self, rng: &mut impl Rng) {
        self.countdown -= 1;
        if self.countdown == 0 {
            self.begin_segment(rng);
        } else {
            self.value += self.slope;
        }
    }

    /// The one-sided Lorentzian spectrum of the continuous process.
    fn psd(&self, f_hz: f64) -> f64 {
        2.0 * self.variance / PI * self.corner_hz / (self.corner_hz.powi(2) + f_hz.powi(2))
    }
}

/// The power-law part of eq. 2, `n·(f_knee/f)^α`, as a bank of OU processes (see the
/// module documentation for the method and its accuracy). Memory is fixed by the band,
/// not by the duration.
#[derive(Clone, Debug)]
pub struct PowerLawNoise {
    processes: Vec<OuProcess>,
    /// `n`, the white level's one-sided PSD.
    white_psd: f64,
    f_knee_hz: f64,
    alpha: f64,
    started: bool,
}

/// The bank's top corner, `min(1000·f_knee, f_s/10)`.
pub fn top_corner_hz(f_knee_hz: f64, sample_rate_hz: f64) -> f64 {
    (TOP_CORNER_PER_KNEE * f_knee_hz).min(TOP_CORNER_PER_SAMPLE_RATE * sample_rate_hz)
}

/// `Ok` if α is in (0, 2), the slopes a sum of Lorentzians can make.
fn require_alpha(field: &str, alpha: f64) -> Result<(), Error> {
    if alpha > 0.0 && alpha < 2.0 {
        Ok(())
    } else {
        Err(config_error(
            field,
            format!(
                "must be in (0, 2) (a sum of first-order processes cannot fall faster than f^-2), got {alpha}"
            ),
        ))
    }
}

impl PowerLawNoise {
    /// The bank for `n·(f_knee/f)^α` with `n = 2·white_sigma_per_sample²/sample_rate_hz`
    /// (the one-sided PSD of white noise of that σ per sample), for samples at
    /// `sample_rate_hz`, flattening below `f_min_hz`. The output has the units of
    /// `white_sigma_per_sample`. The states are drawn from their stationary distribution
    /// at the first [`PowerLawNoise::next`].
    ///
    /// Errors: σ negative or not finite; f_knee, the rate or f_min not positive; α
    /// outside (0, 2); f_min not below both f_knee and the top corner.
    pub fn new(
        white_sigma_per_sample: f64,
        f_knee_hz: f64,
        alpha: f64,
        sample_rate_hz: f64,
        f_min_hz: f64,
    ) -> Result<Self, Error> {
        require_non_negative("white_sigma_per_sample", white_sigma_per_sample)?;
        require_positive("f_knee_hz", f_knee_hz)?;
        require_alpha("alpha", alpha)?;
        require_positive("sample_rate_hz", sample_rate_hz)?;
        require_positive("f_min_hz", f_min_hz)?;
        let f_top_hz = top_corner_hz(f_knee_hz, sample_rate_hz);
        if f_min_hz >= f_knee_hz || f_min_hz >= f_top_hz {
            return Err(config_error(
                "f_min_hz",
                format!(
                    "must be below f_knee_hz ({f_knee_hz}) and the top corner ({f_top_hz}), got {f_min_hz}"
                ),
            ));
        }
        let white_psd = 2.0 * white_sigma_per_sample.powi(2) / sample_rate_hz;
        let processes = design_bank(
            white_psd,
            f_knee_hz,
            alpha,
            sample_rate_hz,
            f_min_hz,
            f_top_hz,
        );
        Ok(Self {
            processes,
            white_psd,
            f_knee_hz,
            alpha,
            started: false,
        })
    }

    /// The next sample of the power-law noise.
    pub fn next(&mut self, rng: &mut impl Rng) -> f64 {
        if !self.started {
            for process in &mut self.processes {
                process.start(rng);
            }
            self.started = true;
        }
        let mut sum = 0.0;
        for process in &mut self.processes {
            sum += process.value;
            process.advance(rng);
        }
        sum
    }

    /// The bank's one-sided PSD at `f_hz` (sum of the continuous Lorentzians).
    pub fn design_psd(&self, f_hz: f64) -> f64 {
        self.processes.iter().map(|p| p.psd(f_hz)).sum()
    }

    /// The target, `n·(f_knee/f)^α`.
    pub fn target_psd(&self, f_hz: f64) -> f64 {
        self.white_psd * (self.f_knee_hz / f_hz).powf(self.alpha)
    }

    /// The stationary variance of the output (the sum of the processes' variances).
    pub fn variance(&self) -> f64 {
        self.processes.iter().map(|p| p.variance).sum()
    }

    /// The corner frequencies of the bank, lowest first.
    pub fn corners_hz(&self) -> Vec<f64> {
        self.processes.iter().map(|p| p.corner_hz).collect()
    }
}

/// The bank of [`crate::model::power_law::lorentzian_bank`] at [`CORNERS_PER_DECADE`],
/// with its step intervals.
fn design_bank(
    white_psd: f64,
    f_knee_hz: f64,
    alpha: f64,
    sample_rate_hz: f64,
    f_min_hz: f64,
    f_top_hz: f64,
) -> Vec<OuProcess> {
    lorentzian_bank(
        white_psd,
        f_knee_hz,
        alpha,
        f_min_hz,
        f_top_hz,
        CORNERS_PER_DECADE,
    )
    .into_iter()
    .map(|l| ou_process(l.corner_hz, l.variance, sample_rate_hz))
    .collect()
}

/// An OU process of corner `corner_hz` and variance `variance`, stepped every
/// `D = max(1, ⌊τ·f_s/16⌋)` samples with the exact transition over `h = D/f_s`.
fn ou_process(corner_hz: f64, variance: f64, sample_rate_hz: f64) -> OuProcess {
    let tau_s = 1.0 / (TAU * corner_hz);
    let steps = (tau_s * sample_rate_hz / STEPS_PER_CORRELATION_TIME).floor();
    let steps_per_update = if steps >= 1.0 { steps as u64 } else { 1 };
    let step_s = steps_per_update as f64 / sample_rate_hz;
    OuProcess {
        corner_hz,
        variance,
        decay: (-step_s / tau_s).exp(),
        innovation_sigma: (variance * -(-2.0 * step_s / tau_s).exp_m1()).sqrt(),
        steps_per_update,
        countdown: steps_per_update,
        value: 0.0,
        slope: 0.0,
        target: 0.0,
    }
}

/// The gyro noise of a box (conventions.md §2): white and power-law parts of eq. 2 and
/// the magnetic sensitivity. Serialised as part of the simulation config.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GyroNoiseConfig {
    /// White noise σ per 100.16 Hz sample, ″/s; defines eq. 2's `n = 2σ²/100.16 Hz`.
    pub white_noise_arcsec_s: f64,
    /// Whether the white part is generated.
    pub white_enabled: bool,
    /// Whether the power-law part is generated.
    pub power_law_enabled: bool,
    /// Knee frequency of eq. 2, Hz.
    pub f_knee_hz: f64,
    /// α of each gyro is drawn uniformly from `[lo, hi]`; both in (0, 2).
    pub alpha_range: [f64; 2],
    /// The power-law part levels off below this frequency, Hz (default 1e-6 Hz, below the
    /// inverse of an 11-day flight).
    pub f_min_hz: f64,
    /// Whether the magnetic sensitivity is applied ([`GyroNoiseConfig::magnetic_error_rad_s`]).
    pub magnetic_enabled: bool,
    /// Rate error per gauss along a gyro's axis after shielding, ″/s/G (paper §4: 2.3).
    pub magnetic_sensitivity_arcsec_s_per_gauss: f64,
}

impl Default for GyroNoiseConfig {
    fn default() -> Self {
        Self {
            white_noise_arcsec_s: 40.0,
            white_enabled: true,
            power_law_enabled: true,
            f_knee_hz: 5e-3,
            alpha_range: [1.0, 1.5],
            f_min_hz: 1e-6,
            magnetic_enabled: false,
            magnetic_sensitivity_arcsec_s_per_gauss: 2.3,
        }
    }
}

impl GyroNoiseConfig {
    /// Checks every field; errors name `{prefix}.field`.
    pub fn validate(&self, prefix: &str) -> Result<(), Error> {
        let field = |name: &str| format!("{prefix}.{name}");
        require_non_negative(field("white_noise_arcsec_s"), self.white_noise_arcsec_s)?;
        require_positive(field("f_knee_hz"), self.f_knee_hz)?;
        let [alpha_lo, alpha_hi] = self.alpha_range;
        require_alpha(&field("alpha_range"), alpha_lo)?;
        require_alpha(&field("alpha_range"), alpha_hi)?;
        if alpha_lo > alpha_hi {
            return Err(config_error(
                field("alpha_range"),
                format!("lower bound {alpha_lo} above upper bound {alpha_hi}"),
            ));
        }
        require_positive(field("f_min_hz"), self.f_min_hz)?;
        if self.f_min_hz >= self.f_knee_hz {
            return Err(config_error(
                field("f_min_hz"),
                format!(
                    "must be below f_knee_hz ({}), got {}",
                    self.f_knee_hz, self.f_min_hz
                ),
            ));
        }
        require_non_negative(
            field("magnetic_sensitivity_arcsec_s_per_gauss"),
            self.magnetic_sensitivity_arcsec_s_per_gauss,
        )
    }

    /// Eq. 2's `n`, the white level's one-sided PSD, (rad/s)²/Hz: `2σ²/100.16 Hz`.
    pub fn white_psd_rad2_s2_hz(&self) -> f64 {
        2.0 * arcsec_to_rad(self.white_noise_arcsec_s).powi(2) / SENSOR_RATE_HZ
    }

    /// The white-noise density `d = √(n/2)`, rad/s/√Hz (the angle random walk, rad/√s):
    /// the per-sample σ at any `f_s` is `d·√f_s`.
    pub fn white_density_rad_s_per_sqrt_hz(&self) -> f64 {
        (0.5 * self.white_psd_rad2_s2_hz()).sqrt()
    }

    /// The per-sample σ at `sample_rate_hz` with the same PSD, `√(n·f_s/2)`, rad/s.
    pub fn white_sigma_rad_s_at(&self, sample_rate_hz: f64) -> f64 {
        (0.5 * self.white_psd_rad2_s2_hz() * sample_rate_hz).sqrt()
    }

    /// One α per gyro, uniform in `alpha_range`.
    pub fn draw_alphas(&self, rng: &mut impl Rng) -> [f64; 3] {
        let [lo, hi] = self.alpha_range;
        [(); 3].map(|()| lo + (hi - lo) * rng.random::<f64>())
    }

    /// The rate error of each gyro for the magnetic field along its axis, rad/s (zero
    /// when disabled): `s·B_i` with s the sensitivity (paper §4: 2.3″/s/G; the
    /// horizontal field reaches 200 mG on the LD flight, i.e. 0.46″/s).
    pub fn magnetic_error_rad_s(&self, field_along_axes_gauss: [f64; 3]) -> [f64; 3] {
        if !self.magnetic_enabled {
            return [0.0; 3];
        }
        let sensitivity_rad_s_per_gauss =
            arcsec_to_rad(self.magnetic_sensitivity_arcsec_s_per_gauss);
        field_along_axes_gauss.map(|b_gauss| sensitivity_rad_s_per_gauss * b_gauss)
    }
}

/// White plus power-law noise for the three gyros of a box, rad/s, at one sample rate.
#[derive(Clone, Debug)]
pub struct GyroNoise {
    white_sigma_rad_s: f64,
    power_law: [Option<PowerLawNoise>; 3],
}

impl GyroNoise {
    /// Eq. 2 at `sample_rate_hz`: the white part at `σ = √(n·f_s/2)` (the config's PSD),
    /// the power-law part with each gyro's α from `alphas`.
    pub fn new(
        config: &GyroNoiseConfig,
        sample_rate_hz: f64,
        alphas: [f64; 3],
    ) -> Result<Self, Error> {
        require_positive("sample_rate_hz", sample_rate_hz)?;
        Self::with_white_sigma(
            config,
            sample_rate_hz,
            config.white_sigma_rad_s_at(sample_rate_hz),
            alphas,
        )
    }

    /// As [`GyroNoise::new`] with the white σ per sample given, rad/s. The power-law
    /// part keeps the config's absolute level `n·f_knee^α`.
    pub fn with_white_sigma(
        config: &GyroNoiseConfig,
        sample_rate_hz: f64,
        white_sigma_rad_s: f64,
        alphas: [f64; 3],
    ) -> Result<Self, Error> {
        config.validate("gyro_noise")?;
        require_non_negative("white_sigma_rad_s", white_sigma_rad_s)?;
        let config_sigma_rad_s = config.white_sigma_rad_s_at(sample_rate_hz);
        let mut power_law = [None, None, None];
        if config.power_law_enabled {
            for (slot, alpha) in power_law.iter_mut().zip(alphas) {
                *slot = Some(PowerLawNoise::new(
                    config_sigma_rad_s,
                    config.f_knee_hz,
                    alpha,
                    sample_rate_hz,
                    config.f_min_hz,
                )?);
            }
        }
        Ok(Self {
            white_sigma_rad_s: if config.white_enabled {
                white_sigma_rad_s
            } else {
                0.0
            },
            power_law,
        })
    }

    /// The white σ per sample, rad/s (0 when disabled).
    pub fn white_sigma_rad_s(&self) -> f64 {
        self.white_sigma_rad_s
    }

    /// The next noise sample of the three gyros, rad/s.
    pub fn next(&mut self, rng: &mut impl Rng) -> [f64; 3] {
        let mut out = [0.0; 3];
        for (value, power_law) in out.iter_mut().zip(&mut self.power_law) {
            let z: f64 = rng.sample(StandardNormal);
            *value = self.white_sigma_rad_s * z;
            if let Some(power_law) = power_law {
                *value += power_law.next(rng);
            }
        }
        out
    }
}

/// Test support: eq. 2 fitted back to a time series (`rustfft` and [`crate::calib::lm`]).
#[cfg(test)]
pub(crate) mod power_law;

#[cfg(test)]
mod tests {
    use super::power_law::{PowerLawFit, estimate_power_law};
    use super::*;
    use crate::model::units::rad_to_arcsec;
    use crate::sim::rng::{Stream, stream_rng};

    #[test]
    fn bank_spectrum_follows_power_law() {
        for sample_rate_hz in [SENSOR_RATE_HZ, 1000.0] {
            for alpha in [0.3, 0.5, 0.8, 1.0, 1.25, 1.5, 1.8, 1.95] {
                for f_knee_hz in [5e-3, 5e-2] {
                    let bank = PowerLawNoise::new(1.0, f_knee_hz, alpha, sample_rate_hz, 1e-6)
                        .expect("valid");
                    let corners = bank.corners_hz();
                    let f_lo_hz = 10.0 * corners[0];
                    let f_hi_hz = corners[corners.len() - 1] / 10.0;
                    let mut worst = 0.0_f64;
                    let mut f_hz = f_lo_hz;
                    while f_hz <= f_hi_hz {
                        let ratio = bank.design_psd(f_hz) / bank.target_psd(f_hz);
                        worst = worst.max((ratio - 1.0).abs());
                        f_hz *= 1.05;
                    }
                    eprintln!(
                        "α {alpha}, f_s {sample_rate_hz}, f_knee {f_knee_hz}: worst {worst:.4}"
                    );
                    assert!(
                        worst < 0.01,
                        "α {alpha}, f_s {sample_rate_hz}, f_knee {f_knee_hz}: worst {worst:.4}"
                    );
                }
            }
        }
    }

    /// Simulates eq. 2 with white + power-law noise and fits it back.
    fn simulate_and_fit(seed: u64, f_knee_hz: f64, alpha: f64, log2_len: u32) -> PowerLawFit {
        let sigma = arcsec_to_rad(40.0);
        let mut rng = stream_rng(seed, Stream::GyroBoxNoise(0));
        let mut power_law =
            PowerLawNoise::new(sigma, f_knee_hz, alpha, SENSOR_RATE_HZ, 1e-6).expect("valid");
        let samples: Vec<f64> = (0..1usize << log2_len)
            .map(|_| {
                let z: f64 = rng.sample(StandardNormal);
                sigma * z + power_law.next(&mut rng)
            })
            .collect();
        estimate_power_law(&samples, SENSOR_RATE_HZ).expect("fit converges")
    }

    fn assert_fit(fit: &PowerLawFit, f_knee_hz: f64, alpha: f64) {
        let white = 2.0 * arcsec_to_rad(40.0).powi(2) / SENSOR_RATE_HZ;
        let white_err = fit.white_level / white - 1.0;
        let knee_err = fit.f_knee_hz / f_knee_hz - 1.0;
        let alpha_err = fit.alpha / alpha - 1.0;
        eprintln!(
            "f_knee {f_knee_hz}, α {alpha}: fit n {white_err:+.4}, f_knee {:.5} ({knee_err:+.3}), α {:.3} ({alpha_err:+.3}), σ {:.3}″/s",
            fit.f_knee_hz,
            fit.alpha,
            rad_to_arcsec(fit.white_sigma_per_sample(SENSOR_RATE_HZ))
        );
        assert!(white_err.abs() < 0.02, "white level off by {white_err:+.4}");
        assert!(knee_err.abs() < 0.2, "f_knee off by {knee_err:+.3}");
        assert!(alpha_err.abs() < 0.2, "α off by {alpha_err:+.3}");
    }

    #[test]
    fn fit_recovers_raised_knee() {
        for (seed, alpha) in [(1, 1.0), (2, 1.5)] {
            let fit = simulate_and_fit(seed, 0.05, alpha, 22);
            assert_fit(&fit, 0.05, alpha);
        }
    }

    #[test]
    fn fit_recovers_nominal_knee() {
        let fit = simulate_and_fit(3, 5e-3, 1.25, 23);
        assert_fit(&fit, 5e-3, 1.25);
    }

    #[test]
    fn start_is_stationary() {
        // The ensemble variance at the first sample and 2000 samples later equals the
        // bank's stationary variance.
        let template = PowerLawNoise::new(1.0, 5e-3, 1.5, SENSOR_RATE_HZ, 1e-6).expect("valid");
        let want = template.variance();
        let runs = 2500;
        let (mut first, mut later) = (0.0, 0.0);
        for run in 0..runs {
            let mut rng = stream_rng(run, Stream::Other(7));
            let mut noise = template.clone();
            first += noise.next(&mut rng).powi(2);
            for _ in 0..2_000 {
                noise.next(&mut rng);
            }
            later += noise.next(&mut rng).powi(2);
        }
        for (name, sum) in [("first", first), ("later", later)] {
            let ratio = sum / f64::from(runs as u32) / want;
            // 4000 draws: the variance estimate scatters by √(2/4000) ≈ 2.2 %.
            assert!(
                (ratio - 1.0).abs() < 0.09,
                "{name}: variance ratio {ratio:.3}"
            );
        }
    }

    #[test]
    fn gyro_noise_white_level_and_determinism() {
        let config = GyroNoiseConfig {
            power_law_enabled: false,
            ..GyroNoiseConfig::default()
        };
        let mut noise = GyroNoise::new(&config, 1000.0, [1.0; 3]).expect("valid");
        let want_rad_s = arcsec_to_rad(40.0) * (1000.0 / SENSOR_RATE_HZ).sqrt();
        assert!((noise.white_sigma_rad_s() / want_rad_s - 1.0).abs() < 1e-12);
        let mut rng = stream_rng(5, Stream::GyroBoxNoise(1));
        let n = 200_000;
        let mut sum_sq = [0.0; 3];
        for _ in 0..n {
            for (s, x) in sum_sq.iter_mut().zip(noise.next(&mut rng)) {
                *s += x * x;
            }
        }
        for s in sum_sq {
            let ratio = (s / f64::from(n)).sqrt() / want_rad_s;
            assert!((ratio - 1.0).abs() < 0.01, "σ ratio {ratio:.4}");
        }
        // The same seed gives the same stream, with the power-law part too.
        let full = GyroNoiseConfig::default();
        let draw = |seed| {
            let mut rng = stream_rng(seed, Stream::GyroBoxNoise(0));
            let alphas = full.draw_alphas(&mut rng);
            let mut noise = GyroNoise::new(&full, SENSOR_RATE_HZ, alphas).expect("valid");
            (0..100).map(|_| noise.next(&mut rng)).collect::<Vec<_>>()
        };
        assert_eq!(draw(9), draw(9));
        assert_ne!(draw(9), draw(10));
    }

    #[test]
    fn alphas_and_magnetic_error() {
        let config = GyroNoiseConfig {
            magnetic_enabled: true,
            ..GyroNoiseConfig::default()
        };
        let mut rng = stream_rng(1, Stream::GyroBoxParameters(0));
        for _ in 0..100 {
            for alpha in config.draw_alphas(&mut rng) {
                assert!((1.0..=1.5).contains(&alpha), "{alpha}");
            }
        }
        let error = config.magnetic_error_rad_s([0.2, 0.0, -0.1]);
        assert!((rad_to_arcsec(error[0]) - 0.46).abs() < 1e-12);
        assert!(error[1] == 0.0);
        let off = GyroNoiseConfig::default().magnetic_error_rad_s([0.2, 0.2, 0.2]);
        assert!(off.iter().all(|&e| e == 0.0));
    }

    fn rejected_field(config: &GyroNoiseConfig) -> String {
        match config.validate("gyro_box.A.noise") {
            Err(Error::Config { field, .. }) => field,
            other => panic!("expected a config error, got {other:?}"),
        }
    }

    #[test]
    fn validation_names_the_field() {
        assert!(GyroNoiseConfig::default().validate("x").is_ok());
        let base = GyroNoiseConfig::default();
        let cases = [
            (
                GyroNoiseConfig {
                    white_noise_arcsec_s: -1.0,
                    ..base.clone()
                },
                "white_noise_arcsec_s",
            ),
            (
                GyroNoiseConfig {
                    f_knee_hz: 0.0,
                    ..base.clone()
                },
                "f_knee_hz",
            ),
            (
                GyroNoiseConfig {
                    alpha_range: [1.0, 2.5],
                    ..base.clone()
                },
                "alpha_range",
            ),
            (
                GyroNoiseConfig {
                    alpha_range: [1.4, 1.2],
                    ..base.clone()
                },
                "alpha_range",
            ),
            (
                GyroNoiseConfig {
                    f_min_hz: 1e-2,
                    ..base.clone()
                },
                "f_min_hz",
            ),
            (
                GyroNoiseConfig {
                    magnetic_sensitivity_arcsec_s_per_gauss: f64::NAN,
                    ..base.clone()
                },
                "magnetic_sensitivity_arcsec_s_per_gauss",
            ),
        ];
        for (config, field) in cases {
            assert_eq!(rejected_field(&config), format!("gyro_box.A.noise.{field}"));
        }
        assert!(PowerLawNoise::new(1.0, 5e-3, 0.0, 100.0, 1e-6).is_err());
        assert!(PowerLawNoise::new(1.0, 5e-3, 1.0, 100.0, 1e-2).is_err());
        assert!(PowerLawNoise::new(-1.0, 5e-3, 1.0, 100.0, 1e-6).is_err());
    }

    #[test]
    fn config_serde_defaults_and_unknown_fields() {
        let config: GyroNoiseConfig =
            serde_json::from_str(r#"{"f_knee_hz": 0.01}"#).expect("partial config");
        assert!((config.f_knee_hz - 0.01).abs() < 1e-18);
        assert!((config.white_noise_arcsec_s - 40.0).abs() < 1e-12);
        assert!(serde_json::from_str::<GyroNoiseConfig>(r#"{"f_kne_hz": 0.01}"#).is_err());
        let text = serde_json::to_string(&config).expect("serialises");
        let back: GyroNoiseConfig = serde_json::from_str(&text).expect("round trip");
        assert_eq!(back, config);
    }
}
