//! A power-law spectrum `n·(f_knee/f)^α` as a sum of first-order Gauss–Markov
//! (Ornstein–Uhlenbeck) processes — the one design both the simulator's noise bank
//! (`sim::noise`, three corners per decade) and the filter's bias bank
//! (`filter::inputs::BiasBank`, one per decade) use.
//!
//! An OU process of stationary variance `v` and corner `f_c` has the one-sided Lorentzian
//! spectrum `S(f) = (2v/π)·f_c/(f_c² + f²)`. With corners `f_j` spaced by `Δ` in `ln f`
//! and `v_j = c·f_j^(1−α)`, the sum is a Riemann sum of an integral that is exactly a
//! power law,
//!
//! ```text
//! Σ_j (2v_j/π)·f_j/(f_j² + f²)  ≈  (2c/(πΔ))·f^(−α)·∫₀^∞ u^(1−α)/(1+u²) du
//!                               =  (c/Δ)·f^(−α) / sin(πα/2)        (0 < α < 2)
//! ```
//!
//! so `c = n·f_knee^α·Δ·sin(πα/2)`. The integrand is analytic in a strip of half-width
//! π/2 in `ln u`, so the Riemann sum's ripple is of order `exp(−π²/Δ)` (by Poisson
//! summation, `4·exp(−π²/Δ)` at α = 1, less toward α = 2): 1e-5 at three corners per
//! decade, ±5.5 % at one (±2.8 % at α = 1.5). The band's edges fold the missing corners into the
//! end ones: below `f_min` a geometric series in `f_j^(2−α)` (their tails, `∝ f_j/f²`,
//! are what matters above `f_min`), above `f_top` one in `f_j^(−α)` (flat there).

use std::f64::consts::{LN_10, PI};

/// One first-order Gauss–Markov process: corner `f_c = 1/(2πτ)` and stationary variance.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Lorentzian {
    /// Corner frequency, Hz.
    pub corner_hz: f64,
    /// Stationary variance (the process's units squared).
    pub variance: f64,
}

impl Lorentzian {
    /// The one-sided spectrum at `f_hz`.
    pub fn psd(&self, f_hz: f64) -> f64 {
        2.0 * self.variance / PI * self.corner_hz / (self.corner_hz.powi(2) + f_hz.powi(2))
    }

    /// The correlation time `τ = 1/(2π f_c)`, s.
    pub fn tau_s(&self) -> f64 {
        1.0 / (std::f64::consts::TAU * self.corner_hz)
    }
}

/// The corners `f_min·r^j` (`r = 10^(1/corners_per_decade)`) up to the first at or above
/// `f_top`, with the variances of the module documentation for `n·(f_knee/f)^α`
/// (`white_psd` = `n`, one-sided) and the edge corrections. Needs `0 < α < 2` and
/// `0 < f_min < f_top` (the callers check them and name their fields).
pub fn lorentzian_bank(
    white_psd: f64,
    f_knee_hz: f64,
    alpha: f64,
    f_min_hz: f64,
    f_top_hz: f64,
    corners_per_decade: f64,
) -> Vec<Lorentzian> {
    let log_step = LN_10 / corners_per_decade;
    let ratio = log_step.exp();
    let count = ((f_top_hz / f_min_hz).ln() / log_step).ceil() as usize + 1;
    let scale = white_psd * f_knee_hz.powf(alpha) * log_step * (0.5 * PI * alpha).sin();
    let low_edge_gain = 1.0 / (1.0 - ratio.powf(-(2.0 - alpha)));
    let high_edge_gain = 1.0 / (1.0 - ratio.powf(-alpha));
    (0..count)
        .map(|j| {
            let corner_hz = f_min_hz * (log_step * j as f64).exp();
            let mut variance = scale * corner_hz.powf(1.0 - alpha);
            if j == 0 {
                variance *= low_edge_gain;
            }
            if j + 1 == count {
                variance *= high_edge_gain;
            }
            Lorentzian {
                corner_hz,
                variance,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One corner per decade follows the power law within its ripple (±5.5 % at α = 1,
    /// computed from the Poisson sum) over the decades inside the band, and three per
    /// decade within 0.3 % (the edges' share).
    #[test]
    fn one_corner_per_decade_follows_the_power_law() {
        for alpha in [1.0, 1.25, 1.5] {
            let n = 2.0e-8;
            let bank = lorentzian_bank(n, 5e-3, alpha, 1e-5, 0.5, 1.0);
            assert_eq!(bank.len(), 6);
            for f in [3e-4, 1e-3, 3e-3, 1e-2] {
                let sum: f64 = bank.iter().map(|l| l.psd(f)).sum();
                let target = n * (5e-3 / f).powf(alpha);
                assert!(
                    (sum / target - 1.0).abs() < 0.06,
                    "α {alpha}, f {f}: {sum} vs {target}"
                );
            }
            let fine = lorentzian_bank(n, 5e-3, alpha, 1e-5, 0.5, 3.0);
            for f in [3e-4, 1e-3, 3e-3, 1e-2] {
                let sum: f64 = fine.iter().map(|l| l.psd(f)).sum();
                let target = n * (5e-3 / f).powf(alpha);
                assert!(
                    (sum / target - 1.0).abs() < 3e-3,
                    "α {alpha}, f {f}, three per decade: {sum} vs {target}"
                );
            }
        }
    }
}
