//! Test support, not shipped: eq. 2 fitted back to a time series, to check that the
//! simulated gyro noise has the spectrum it was asked for.
//!
//! One implementation for both test tiers: `sim::noise`'s unit tests declare it as a
//! `#[cfg(test)]` module, and the integration tests compile this same file into their
//! binary (`#[path]` in `tests/integration/main.rs`). So it names only what both crates
//! see under the same path: `rustfft`, `nalgebra`, and the crate's one
//! Levenberg–Marquardt as `crate::calib::lm` — the library's own path, which the
//! integration binary provides by importing `gyrostar::calib` at its root.

use nalgebra::{DMatrix, DVector};
use rustfft::FftPlanner;
use rustfft::num_complex::Complex;
use std::f64::consts::{LN_2, TAU};

use crate::calib::lm::{self, Damping, Linearisation, LmSettings};

/// Eq. 2 fitted to a time series by [`estimate_power_law`].
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct PowerLawFit {
    /// `n`, the white level's one-sided PSD, in the samples' units squared per Hz.
    pub white_level: f64,
    /// The knee frequency, Hz.
    pub f_knee_hz: f64,
    /// The power-law slope α.
    pub alpha: f64,
}

impl PowerLawFit {
    /// The per-sample σ of white noise of this level at `sample_rate_hz`, `√(n·f_s/2)`.
    pub fn white_sigma_per_sample(&self, sample_rate_hz: f64) -> f64 {
        (0.5 * self.white_level * sample_rate_hz).sqrt()
    }
}

/// One log-spaced bin of an averaged periodogram.
#[derive(Copy, Clone, Debug)]
struct SpectrumBin {
    /// Mean frequency of the periodogram values in the bin.
    f_hz: f64,
    /// Mean one-sided PSD.
    psd: f64,
    /// Number of periodogram values averaged (frequencies × segments).
    count: f64,
}

/// Log bins per decade of the fit.
const FIT_BINS_PER_DECADE: f64 = 10.0;
/// The lowest periodogram index fitted: below it the Hann window's leakage biases a
/// steep spectrum by more than 2 %.
const FIT_FIRST_INDEX: usize = 6;

/// Fits eq. 2, `P(f) = n·(1 + (f_knee/f)^α)`, to `samples` taken at `sample_rate_hz`.
///
/// Welch's method (Hann window, segments of the largest power of two ≤ N/4, half
/// overlapping, each segment's mean removed; `rustfft`), the periodogram averaged in bins
/// of a tenth of a decade from the 6th frequency up to Nyquist, then a weighted
/// Levenberg–Marquardt fit ([`lm::minimise`]) of `ln P` in `(ln n, ln f_knee, α)` with
/// each bin weighted by its number of averaged values K (`ln` of a K-average has variance
/// ≈ 1/K and bias ≈ −1/(2K), which is corrected). `None` for fewer than 256 samples, a
/// rate that is not positive, or a fit that does not converge to finite values.
pub fn estimate_power_law(samples: &[f64], sample_rate_hz: f64) -> Option<PowerLawFit> {
    if samples.len() < 256 || !(sample_rate_hz.is_finite() && sample_rate_hz > 0.0) {
        return None;
    }
    let segment_len = prev_power_of_two(samples.len() / 4);
    let (psd, segments) = welch_psd(samples, sample_rate_hz, segment_len);
    let df_hz = sample_rate_hz / segment_len as f64;
    let bins = log_bins(&psd, df_hz, segments as f64);
    fit_eq2(&bins)
}

/// The largest power of two ≤ `n` (n ≥ 1).
fn prev_power_of_two(n: usize) -> usize {
    1 << (usize::BITS - 1 - n.leading_zeros())
}

/// The Welch one-sided PSD for indices `0..=L/2` and the number of segments averaged.
fn welch_psd(samples: &[f64], sample_rate_hz: f64, segment_len: usize) -> (Vec<f64>, usize) {
    let window: Vec<f64> = (0..segment_len)
        .map(|i| 0.5 - 0.5 * (TAU * i as f64 / segment_len as f64).cos())
        .collect();
    let window_power: f64 = window.iter().map(|w| w * w).sum();
    let fft = FftPlanner::new().plan_fft_forward(segment_len);
    let hop = segment_len / 2;
    let mut psd = vec![0.0; segment_len / 2 + 1];
    let mut buffer = vec![Complex::new(0.0, 0.0); segment_len];
    let mut segments = 0;
    let mut start = 0;
    while start + segment_len <= samples.len() {
        let segment = &samples[start..start + segment_len];
        let mean = segment.iter().sum::<f64>() / segment_len as f64;
        for ((slot, &x), &w) in buffer.iter_mut().zip(segment).zip(&window) {
            *slot = Complex::new((x - mean) * w, 0.0);
        }
        fft.process(&mut buffer);
        for (p, x) in psd.iter_mut().zip(&buffer) {
            *p += x.norm_sqr();
        }
        segments += 1;
        start += hop;
    }
    let scale = 2.0 / (sample_rate_hz * window_power * segments as f64);
    for p in &mut psd {
        *p *= scale;
    }
    (psd, segments)
}

/// Averages the periodogram from [`FIT_FIRST_INDEX`] to Nyquist (exclusive) into
/// log-spaced bins.
fn log_bins(psd: &[f64], df_hz: f64, segments: f64) -> Vec<SpectrumBin> {
    let mut bins: Vec<SpectrumBin> = Vec::new();
    let mut current_bin = usize::MAX;
    let last = psd.len().saturating_sub(1);
    for (k, &p) in psd.iter().enumerate().take(last).skip(FIT_FIRST_INDEX) {
        let bin = (FIT_BINS_PER_DECADE * (k as f64 / FIT_FIRST_INDEX as f64).log10()) as usize;
        if bin != current_bin {
            bins.push(SpectrumBin {
                f_hz: 0.0,
                psd: 0.0,
                count: 0.0,
            });
            current_bin = bin;
        }
        if let Some(b) = bins.last_mut() {
            b.f_hz += k as f64 * df_hz;
            b.psd += p;
            b.count += 1.0;
        }
    }
    for b in &mut bins {
        b.f_hz /= b.count;
        b.psd /= b.count;
        b.count *= segments;
    }
    bins
}

/// `ln(1 + e^z)` without overflow.
fn softplus(z: f64) -> f64 {
    z.max(0.0) + (-z.abs()).exp().ln_1p()
}

/// `1/(1 + e^(−z))`.
fn sigmoid(z: f64) -> f64 {
    1.0 / (1.0 + (-z).exp())
}

/// The fit's settings: the cost `Σ K·(y − m)²` is a χ² of about one per bin (a few
/// dozen), so an absolute tolerance of 1e-10 is ~1e-12 of it.
const FIT_SETTINGS: LmSettings = LmSettings {
    damping: Damping::Marquardt,
    max_iterations: 200,
    cost_tolerance: 1e-10,
    step_tolerance: 1e-10,
    gradient_tolerance: 1e-12,
    initial_damping: 1e-3,
};

/// The weighted residuals `√K·(m − y)` of `m = ln n + ln(1 + exp(α·(ln f_knee − ln f)))`
/// at parameters `(ln n, ln f_knee, α)`, and their Jacobian; `data` holds
/// `(ln f, ln P, K)`.
fn linearise(data: &[(f64, f64, f64)], params: &DVector<f64>) -> Linearisation {
    let (ln_white, ln_knee, alpha) = (params[0], params[1], params[2]);
    let mut residuals = DVector::zeros(data.len());
    let mut jacobian = DMatrix::zeros(data.len(), 3);
    for (i, &(x, y, w)) in data.iter().enumerate() {
        let z = alpha * (ln_knee - x);
        let s = sigmoid(z);
        let sqrt_w = w.sqrt();
        residuals[i] = sqrt_w * (ln_white + softplus(z) - y);
        jacobian[(i, 0)] = sqrt_w;
        jacobian[(i, 1)] = sqrt_w * alpha * s;
        jacobian[(i, 2)] = sqrt_w * (ln_knee - x) * s;
    }
    Linearisation {
        residuals,
        jacobian,
    }
}

/// The weighted fit of `ln P` ([`linearise`]) by the crate's Levenberg–Marquardt,
/// unbounded.
fn fit_eq2(bins: &[SpectrumBin]) -> Option<PowerLawFit> {
    if bins.len() < 4 {
        return None;
    }
    // (ln f, bias-corrected ln P, weight K).
    let data: Vec<(f64, f64, f64)> = bins
        .iter()
        .filter(|b| b.psd > 0.0)
        .map(|b| (b.f_hz.ln(), b.psd.ln() + 0.5 / b.count, b.count))
        .collect();
    let start = initial_guess(&data)?;
    let hi = DVector::from_element(3, f64::INFINITY);
    let lo = -&hi;
    let Ok(outcome) = lm::minimise(&start, &lo, &hi, &FIT_SETTINGS, |params| {
        Ok::<_, std::convert::Infallible>(linearise(&data, params))
    });
    let fit = PowerLawFit {
        white_level: outcome.x[0].exp(),
        f_knee_hz: outcome.x[1].exp(),
        alpha: outcome.x[2],
    };
    (outcome.termination.converged()
        && fit.white_level.is_finite()
        && fit.f_knee_hz.is_finite()
        && fit.alpha.is_finite())
    .then_some(fit)
}

/// A start for the fit: `n` from the upper half (in log frequency) of the bins, α = 1,
/// f_knee where the spectrum first falls below 2n coming from low frequencies.
fn initial_guess(data: &[(f64, f64, f64)]) -> Option<DVector<f64>> {
    let (x_lo, x_hi) = (data.first()?.0, data.last()?.0);
    let x_mid = 0.5 * (x_lo + x_hi);
    let upper: Vec<f64> = data.iter().filter(|d| d.0 >= x_mid).map(|d| d.1).collect();
    let ln_white = upper.iter().sum::<f64>() / upper.len().max(1) as f64;
    let ln_knee = data
        .iter()
        .find(|d| d.1 < ln_white + LN_2)
        .map_or(x_lo, |d| d.0);
    Some(DVector::from_vec(vec![ln_white, ln_knee, 1.0]))
}
