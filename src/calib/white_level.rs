//! Each gyro's white-noise density measured from its own readings: the level of the
//! flat part of eq. 2's spectrum, `P(f) = n = 2d²` (one-sided), where the power law has
//! died away and the readout has not yet rolled off.
//!
//! Why from the gyros: the star-camera residuals cannot tell a white rate error from a
//! short Gauss–Markov one (their likelihood is flat along that ridge), so a white level
//! fitted from them is ill-determined; and the `instrument` record's value is what the
//! team believed, which in flight is often wrong (EBEX's was). The gyro stream itself
//! pins it: thousands of 41 s segments at 100 Hz give its plateau to about a per cent.
//!
//! The method: Welch's periodogram of each gyro's readings in segments of
//! [`SEGMENT_SAMPLES`] consecutive samples (a segment breaks at a gap or a step that is
//! not the segment's own rate), each segment's cubic removed (the telescope's own smooth
//! motion, which the gyros measure too), Hann-windowed; the periodograms averaged over
//! segments, and the MEDIAN over the frequencies of [`BAND_HZ`] (clipped below 0.15 of
//! the rate) taken as `n`: a median, so that a narrow line in the band (a pendulation,
//! the scan's harmonics) does not raise it. `d = √(n/2)`.
//!
//! The band's lower edge assumes a 1/f knee well below it (EBEX: ≈ 5 mHz, the power-law
//! part then adds < 0.5 % at 0.2 Hz); a gyro with a higher knee reads high here, which
//! errs towards a larger error, never a smaller one.

use nalgebra::{Matrix4, Vector4};
use rustfft::num_complex::Complex;
use rustfft::{Fft, FftPlanner};
use std::f64::consts::TAU;
use std::sync::Arc;

use crate::model::sensor::GyroSample;
use crate::model::time::Timestamp;

/// Samples per segment (41 s at 100.16 Hz).
pub const SEGMENT_SAMPLES: usize = 4096;

/// The frequencies whose median level is the white level, Hz.
pub const BAND_HZ: (f64, f64) = (0.2, 3.0);

/// The band's upper edge as a fraction of the sample rate (below the readout's roll-off).
const BAND_TOP_OF_RATE: f64 = 0.15;

/// Fewest segments for a measurement (≈ 5 min at 100 Hz).
pub const MIN_SEGMENTS: usize = 8;

/// A step between samples that breaks a segment: beyond this fraction of the segment's
/// first step away from it.
const STEP_TOLERANCE: f64 = 0.25;

/// What [`WhiteLevelEstimator::finish`] measured.
#[derive(Clone, Debug, PartialEq)]
pub struct WhiteLevel {
    /// `d` of gyros 1, 2, 3, rad/s/√Hz.
    pub density_rad_s_per_sqrt_hz: [f64; 3],
    /// The band the median was taken over, Hz.
    pub band_hz: (f64, f64),
    /// Segments averaged, and the sample rate they were taken at, Hz.
    pub segments: usize,
    pub rate_hz: f64,
}

impl WhiteLevel {
    /// The mean of `d²` over the three gyros (rad²/s): the angle variance per second a
    /// camera axis gains when the three gyros are (near) orthogonal.
    pub fn mean_variance_rad2_per_s(&self) -> f64 {
        self.density_rad_s_per_sqrt_hz
            .iter()
            .map(|d| d * d)
            .sum::<f64>()
            / 3.0
    }
}

/// Streams gyro samples in time order into the averaged periodogram.
pub struct WhiteLevelEstimator {
    fft: Arc<dyn Fft<f64>>,
    window: Vec<f64>,
    window_power: f64,
    /// The current segment's samples and the step it started with.
    times: Vec<Timestamp>,
    values: Vec<[f64; 3]>,
    step_s: Option<f64>,
    /// The rate of the first segment; later segments at another rate are left out.
    rate_hz: Option<f64>,
    psd: [Vec<f64>; 3],
    segments: usize,
    buffer: Vec<Complex<f64>>,
    last: Option<Timestamp>,
}

impl Default for WhiteLevelEstimator {
    fn default() -> Self {
        Self::new()
    }
}

impl WhiteLevelEstimator {
    pub fn new() -> Self {
        let n = SEGMENT_SAMPLES;
        let window: Vec<f64> = (0..n)
            .map(|i| 0.5 - 0.5 * (TAU * i as f64 / n as f64).cos())
            .collect();
        let window_power = window.iter().map(|w| w * w).sum();
        WhiteLevelEstimator {
            fft: FftPlanner::new().plan_fft_forward(n),
            window,
            window_power,
            times: Vec::with_capacity(n),
            values: Vec::with_capacity(n),
            step_s: None,
            rate_hz: None,
            psd: std::array::from_fn(|_| vec![0.0; n / 2 + 1]),
            segments: 0,
            buffer: vec![Complex::new(0.0, 0.0); n],
            last: None,
        }
    }

    /// Adds samples; those not after the last one added are skipped (overlapping reads).
    pub fn add(&mut self, samples: &[GyroSample]) {
        for s in samples {
            if self.last.is_some_and(|last| s.t <= last) {
                continue;
            }
            self.last = Some(s.t);
            self.push(s.t, [s.rate_rad_s[0], s.rate_rad_s[1], s.rate_rad_s[2]]);
        }
    }

    fn push(&mut self, t: Timestamp, v: [f64; 3]) {
        if !v.iter().all(|x| x.is_finite()) {
            self.restart();
            return;
        }
        if let Some(&previous) = self.times.last() {
            let step = t.seconds_since(previous);
            match self.step_s {
                None => self.step_s = Some(step),
                Some(first) if (step - first).abs() > STEP_TOLERANCE * first => {
                    self.restart();
                }
                Some(_) => {}
            }
        }
        self.times.push(t);
        self.values.push(v);
        if self.values.len() == SEGMENT_SAMPLES {
            self.segment();
            self.restart();
        }
    }

    fn restart(&mut self) {
        self.times.clear();
        self.values.clear();
        self.step_s = None;
    }

    /// One full segment into the average.
    fn segment(&mut self) {
        let n = SEGMENT_SAMPLES;
        let (first, last) = (self.times[0], self.times[n - 1]);
        let rate_hz = (n - 1) as f64 / last.seconds_since(first);
        match self.rate_hz {
            None => self.rate_hz = Some(rate_hz),
            Some(r) if (rate_hz / r - 1.0).abs() > 0.01 => return,
            Some(_) => {}
        }
        let rate_hz = self.rate_hz.unwrap_or(rate_hz);
        let scale = 2.0 / (rate_hz * self.window_power);
        for axis in 0..3 {
            let trend = cubic_fit(self.values.iter().map(|v| v[axis]));
            for (i, (slot, v)) in self.buffer.iter_mut().zip(&self.values).enumerate() {
                let x = 2.0 * i as f64 / (n - 1) as f64 - 1.0;
                let detrended = v[axis] - polynomial(&trend, x);
                *slot = Complex::new(detrended * self.window[i], 0.0);
            }
            self.fft.process(&mut self.buffer);
            for (p, f) in self.psd[axis].iter_mut().zip(&self.buffer) {
                *p += f.norm_sqr() * scale;
            }
        }
        self.segments += 1;
    }

    /// The measurement, or None with fewer than [`MIN_SEGMENTS`] segments.
    pub fn finish(self) -> Option<WhiteLevel> {
        let rate_hz = self.rate_hz?;
        if self.segments < MIN_SEGMENTS {
            return None;
        }
        let df = rate_hz / SEGMENT_SAMPLES as f64;
        let band_hz = (BAND_HZ.0, BAND_HZ.1.min(BAND_TOP_OF_RATE * rate_hz));
        let lo = (band_hz.0 / df).ceil() as usize;
        let hi = ((band_hz.1 / df).floor() as usize).min(SEGMENT_SAMPLES / 2);
        if hi <= lo {
            return None;
        }
        let k = self.segments as f64;
        let density = std::array::from_fn(|axis| {
            let mut band: Vec<f64> = self.psd[axis][lo..=hi].iter().map(|p| p / k).collect();
            band.sort_by(f64::total_cmp);
            let m = band.len();
            let median = if m % 2 == 1 {
                band[m / 2]
            } else {
                0.5 * (band[m / 2 - 1] + band[m / 2])
            };
            (median / 2.0).sqrt()
        });
        Some(WhiteLevel {
            density_rad_s_per_sqrt_hz: density,
            band_hz,
            segments: self.segments,
            rate_hz,
        })
    }
}

/// The least-squares cubic through `values` at `x = −1 … 1` evenly spaced.
fn cubic_fit(values: impl ExactSizeIterator<Item = f64>) -> Vector4<f64> {
    let n = values.len();
    let mut a = Matrix4::zeros();
    let mut b = Vector4::zeros();
    for (i, y) in values.enumerate() {
        let x = 2.0 * i as f64 / (n - 1) as f64 - 1.0;
        let p = Vector4::new(1.0, x, x * x, x * x * x);
        a += p * p.transpose();
        b += p * y;
    }
    a.cholesky().map(|c| c.solve(&b)).unwrap_or_default()
}

fn polynomial(c: &Vector4<f64>, x: f64) -> f64 {
    c[0] + x * (c[1] + x * (c[2] + x * c[3]))
}

/// The white level of `samples` (sorted by time).
pub fn measure(samples: &[GyroSample]) -> Option<WhiteLevel> {
    let mut estimator = WhiteLevelEstimator::new();
    estimator.add(samples);
    estimator.finish()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};

    fn series(n: usize, rate_hz: f64, sigma: [f64; 3], seed: u64) -> Vec<GyroSample> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|i| {
                let t_s = i as f64 / rate_hz;
                // A smooth scan (what the cubic and the band leave out) and a line in the
                // band (what the median leaves out).
                let motion = 1e-3 * (TAU * t_s / 80.0).sin() + 2e-5 * (TAU * 0.5 * t_s).sin();
                let z: [f64; 3] = std::array::from_fn(|_| StandardNormal.sample(&mut rng));
                GyroSample {
                    t: Timestamp::from_nanos((t_s * 1e9).round() as u64),
                    rate_rad_s: Vector3::from_fn(|k, _| motion + sigma[k] * z[k]),
                }
            })
            .collect()
    }

    /// White noise of σ per sample at rate f has d = σ/√f; measured to a few per cent.
    #[test]
    fn the_white_level_of_white_noise_is_its_density() {
        let rate_hz = 100.16;
        let sigma = [40.0, 60.0, 80.0].map(crate::model::units::arcsec_to_rad);
        let samples = series(SEGMENT_SAMPLES * 40 + 17, rate_hz, sigma, 3);
        let level = measure(&samples).expect("measured");
        assert_eq!(level.segments, 40);
        for (d, s) in level.density_rad_s_per_sqrt_hz.iter().zip(sigma) {
            let truth = s / rate_hz.sqrt();
            assert!((d / truth - 1.0).abs() < 0.03, "{d} vs {truth}");
        }
    }

    /// A gap breaks a segment, samples read twice count once, too little data is None.
    #[test]
    fn gaps_repeats_and_short_records() {
        let rate_hz = 100.0;
        let sigma = [1e-4; 3];
        let mut samples = series(SEGMENT_SAMPLES * 10, rate_hz, sigma, 4);
        // A 10 s gap in the middle of the third segment.
        let gap_at = SEGMENT_SAMPLES * 2 + 100;
        for s in &mut samples[gap_at..] {
            s.t = s.t.offset_by_s(10.0).expect("time");
        }
        let mut estimator = WhiteLevelEstimator::new();
        estimator.add(&samples[..SEGMENT_SAMPLES * 5]);
        estimator.add(&samples[SEGMENT_SAMPLES * 4..]);
        let level = estimator.finish().expect("measured");
        assert_eq!(level.segments, 9);
        assert!(measure(&samples[..SEGMENT_SAMPLES * 7]).is_none());
    }
}
