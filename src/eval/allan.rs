//! The overlapping Allan deviation of a gyro channel (paper §4, fig. 3): for a chunk
//! length τ = m·τ0, the RMS of the difference of the means of consecutive chunks, over
//! √2. Its −1/2 slope on short timescales is the white noise, whose level read back at
//! τ = one sample (τ0, the log's median interval) is the per-sample σ of eq. 2 at the
//! log's rate (the 40″/s specification at 100.16 Hz), and at τ = 1 s the density
//! d = σ·√τ0 (the angle random walk, ≈ 4.0″/√s for that specification); its lowest
//! point shows the timescale on which the bias varies (≈ 200 s in the paper).
//!
//! Gap-tolerant: the samples are laid on their own regular grid (τ0 the median spacing,
//! each gap rounded to whole samples), and a chunk pair counts only when both chunks are
//! complete.
//!
//! The deviation is meaningful on the gyro noise only: on the `ground` preset (the
//! instrument still), or with the motion removed (in a simulation, the readings minus the
//! truth's own rates).

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::model::time::Timestamp;

/// A series on a regular grid, NaN where a sample is missing.
#[derive(Clone, Debug, PartialEq)]
pub struct Grid {
    /// The grid step, s: the median spacing, refined over the whole span.
    pub tau0_s: f64,
    /// Values on the grid, NaN in the gaps.
    pub values: Vec<f64>,
    /// Grid points without a sample.
    pub n_missing: usize,
    /// Gaps (runs of missing points).
    pub n_gaps: usize,
    /// Samples dropped because they fell on an occupied grid point.
    pub n_duplicates: usize,
}

/// Lays `values` (at `times`, sorted) on a regular grid.
pub fn regularise(times: &[Timestamp], values: &[f64]) -> Result<Grid> {
    if times.len() != values.len() || times.len() < 4 {
        return Err(Error::Config {
            field: "allan".into(),
            reason: format!(
                "needs at least 4 samples with one time each ({} times, {} values)",
                times.len(),
                values.len()
            ),
        });
    }
    let mut spacings_ns: Vec<u64> = times
        .windows(2)
        .map(|w| w[1].0.saturating_sub(w[0].0))
        .filter(|&d| d > 0)
        .collect();
    if spacings_ns.is_empty() {
        return Err(Error::Config {
            field: "allan".into(),
            reason: "every sample has the same time".into(),
        });
    }
    let middle = spacings_ns.len() / 2;
    let median_ns = *spacings_ns.select_nth_unstable(middle).1 as f64;
    // Step by step, each gap rounded to whole samples: exact however long the series.
    let mut index = vec![0_u64; times.len()];
    for k in 1..times.len() {
        let step = (times[k].0.saturating_sub(times[k - 1].0) as f64 / median_ns).round();
        index[k] = index[k - 1] + step as u64;
    }
    let last = index[times.len() - 1];
    let tau0_s = if last > 0 {
        times[times.len() - 1].seconds_since(times[0]) / last as f64
    } else {
        median_ns * 1e-9
    };
    let mut grid = vec![f64::NAN; last as usize + 1];
    let mut n_duplicates = 0;
    for (&i, &v) in index.iter().zip(values) {
        let slot = &mut grid[i as usize];
        if slot.is_nan() {
            *slot = v;
        } else {
            n_duplicates += 1;
        }
    }
    let n_missing = grid.iter().filter(|v| v.is_nan()).count();
    let n_gaps = grid
        .windows(2)
        .filter(|w| !w[0].is_nan() && w[1].is_nan())
        .count();
    Ok(Grid {
        tau0_s,
        values: grid,
        n_missing,
        n_gaps,
        n_duplicates,
    })
}

/// One point of the curve.
#[derive(Copy, Clone, Debug, PartialEq, serde::Serialize)]
pub struct AllanPoint {
    /// Chunk length τ, s.
    pub tau_s: f64,
    /// The overlapping Allan deviation, in the series' units.
    pub adev: f64,
    /// Chunk pairs averaged.
    pub n_pairs: usize,
}

/// The overlapping Allan deviation at τ = m·τ0 for m on a logarithmic grid of
/// `points_per_decade`, up to a quarter of the series:
/// `σ²(τ) = ⟨(ȳ_{i+m} − ȳ_i)²⟩ / 2` over every start i whose two chunks are complete.
pub fn overlapping_adev(grid: &Grid, points_per_decade: usize) -> Vec<AllanPoint> {
    let n = grid.values.len();
    // Prefix sums of the values less their mean (for precision) and of valid counts.
    let valid: Vec<f64> = grid
        .values
        .iter()
        .copied()
        .filter(|v| !v.is_nan())
        .collect();
    let mean = valid.iter().sum::<f64>() / valid.len().max(1) as f64;
    let mut sum = Vec::with_capacity(n + 1);
    let mut count = Vec::with_capacity(n + 1);
    sum.push(0.0);
    count.push(0_u32);
    for (k, &v) in grid.values.iter().enumerate() {
        let ok = !v.is_nan();
        sum.push(sum[k] + if ok { v - mean } else { 0.0 });
        count.push(count[k] + u32::from(ok));
    }
    let ms = chunk_lengths(n / 4, points_per_decade.max(1));
    ms.par_iter()
        .filter_map(|&m| {
            let (mut total, mut pairs) = (0.0, 0_usize);
            for i in 0..=(n - 2 * m) {
                let complete = |a: usize| count[a + m] - count[a] == m as u32;
                if complete(i) && complete(i + m) {
                    let d = (sum[i + 2 * m] - 2.0 * sum[i + m] + sum[i]) / m as f64;
                    total += d * d;
                    pairs += 1;
                }
            }
            (pairs > 0).then(|| AllanPoint {
                tau_s: m as f64 * grid.tau0_s,
                adev: (total / (2.0 * pairs as f64)).sqrt(),
                n_pairs: pairs,
            })
        })
        .collect()
}

/// Distinct chunk lengths `round(10^(k/ppd))` from 1 to `max_m`.
fn chunk_lengths(max_m: usize, points_per_decade: usize) -> Vec<usize> {
    let mut ms: Vec<usize> = Vec::new();
    let mut k = 0;
    loop {
        let m = 10_f64.powf(k as f64 / points_per_decade as f64).round() as usize;
        if m > max_m {
            break;
        }
        if ms.last() != Some(&m) {
            ms.push(m);
        }
        k += 1;
    }
    ms
}

/// The white-noise level read off the −1/2 slope.
#[derive(Copy, Clone, Debug, PartialEq, serde::Serialize)]
pub struct WhiteLevel {
    /// `σ(τ)·√(τ/τ0)` averaged (geometrically) over the range: the per-sample σ.
    pub per_sample: f64,
    /// The log-log slope over the range (−0.5 for white noise).
    pub slope: f64,
    /// The τ range read, s, and the points in it.
    pub tau_lo_s: f64,
    pub tau_hi_s: f64,
    pub points: usize,
}

/// Reads the white level over `[tau_lo_s, tau_hi_s]` (None with fewer than 2 points).
pub fn white_level(
    points: &[AllanPoint],
    tau0_s: f64,
    tau_lo_s: f64,
    tau_hi_s: f64,
) -> Option<WhiteLevel> {
    let used: Vec<(f64, f64)> = points
        .iter()
        .filter(|p| p.tau_s >= tau_lo_s && p.tau_s <= tau_hi_s && p.adev > 0.0)
        .map(|p| (p.tau_s.ln(), p.adev.ln()))
        .collect();
    if used.len() < 2 {
        return None;
    }
    let n = used.len() as f64;
    let level_ln = used
        .iter()
        .map(|(ln_tau, ln_adev)| ln_adev + 0.5 * (ln_tau - tau0_s.ln()))
        .sum::<f64>()
        / n;
    let mean_x = used.iter().map(|p| p.0).sum::<f64>() / n;
    let mean_y = used.iter().map(|p| p.1).sum::<f64>() / n;
    let sxy: f64 = used.iter().map(|p| (p.0 - mean_x) * (p.1 - mean_y)).sum();
    let sxx: f64 = used.iter().map(|p| (p.0 - mean_x).powi(2)).sum();
    Some(WhiteLevel {
        per_sample: level_ln.exp(),
        slope: if sxx > 0.0 { sxy / sxx } else { f64::NAN },
        tau_lo_s,
        tau_hi_s,
        points: used.len(),
    })
}

/// The curve's lowest point: the bias-instability floor.
#[derive(Copy, Clone, Debug, PartialEq, serde::Serialize)]
pub struct AllanMinimum {
    /// τ at the minimum, s.
    pub tau_s: f64,
    /// The deviation there.
    pub adev: f64,
    /// False when the lowest point is the longest τ searched (the curve still falls:
    /// no floor within the range).
    pub interior: bool,
    /// The τ range around the minimum where the curve stays within 10 % of it, s (a
    /// flat floor is wide, and its τ at the minimum is then loosely defined).
    pub floor_tau_lo_s: f64,
    pub floor_tau_hi_s: f64,
}

/// Independent chunk pairs a τ needs for its point to count in [`minimum`]: the longest
/// τ searched is a twentieth of the series.
pub const MIN_INDEPENDENT_PAIRS: f64 = 10.0;

/// The lowest point at `from_tau_s ≤ τ ≤ to_tau_s`.
pub fn minimum(points: &[AllanPoint], from_tau_s: f64, to_tau_s: f64) -> Option<AllanMinimum> {
    let candidates: Vec<&AllanPoint> = points
        .iter()
        .filter(|p| p.tau_s >= from_tau_s && p.tau_s <= to_tau_s)
        .collect();
    let (index, lowest) = candidates
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.adev.total_cmp(&b.1.adev))?;
    let within = |p: &&&AllanPoint| p.adev <= 1.1 * lowest.adev;
    let lo = candidates[..=index]
        .iter()
        .rev()
        .take_while(within)
        .last()
        .map_or(lowest.tau_s, |p| p.tau_s);
    let hi = candidates[index..]
        .iter()
        .take_while(within)
        .last()
        .map_or(lowest.tau_s, |p| p.tau_s);
    Some(AllanMinimum {
        tau_s: lowest.tau_s,
        adev: lowest.adev,
        interior: index + 1 < candidates.len(),
        floor_tau_lo_s: lo,
        floor_tau_hi_s: hi,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    fn times(n: usize) -> Vec<Timestamp> {
        let clock =
            crate::model::time::SampleClock::new(Timestamp(1_356_739_200_000_000_000), 100.16);
        (0..n as u64).map(|k| clock.sample_time(k)).collect()
    }

    fn white(n: usize, sigma: f64, seed: u64) -> Vec<f64> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let normal = Normal::new(0.0, sigma).expect("σ > 0");
        (0..n).map(|_| normal.sample(&mut rng)).collect()
    }

    #[test]
    fn white_noise_has_a_minus_half_slope_at_its_per_sample_level() {
        let n = 200_000;
        let grid = regularise(&times(n), &white(n, 40.0, 11)).expect("grid");
        assert!((grid.tau0_s - 1.0 / 100.16).abs() < 1e-12);
        assert_eq!((grid.n_missing, grid.n_gaps), (0, 0));
        let curve = overlapping_adev(&grid, 10);
        assert!((curve[0].adev / 40.0 - 1.0).abs() < 0.01, "{:?}", curve[0]);
        let level = white_level(&curve, grid.tau0_s, 0.1, 10.0).expect("points");
        assert!((level.per_sample / 40.0 - 1.0).abs() < 0.03, "{level:?}");
        assert!((level.slope + 0.5).abs() < 0.05, "{level:?}");
        let lowest = minimum(&curve, 1.0, f64::INFINITY).expect("points");
        assert!(!lowest.interior, "white noise has no floor: {lowest:?}");
    }

    #[test]
    fn gaps_are_tolerated_and_a_random_walk_bias_makes_a_floor() {
        let n = 300_000;
        let mut values = white(n, 40.0, 12);
        // A bias random walk whose floor is at τ = √(3·40²·τ0/K²) ≈ 35 s, K = 0.02/√τ0.
        let steps = white(n, 0.02, 13);
        let mut bias = 0.0;
        for (v, s) in values.iter_mut().zip(steps) {
            bias += s;
            *v += bias;
        }
        let all = times(n);
        let whole = overlapping_adev(&regularise(&all, &values).expect("grid"), 8);
        // Cut out 20 gaps of 500 samples.
        let keep: Vec<usize> = (0..n).filter(|k| (k / 500) % 30 != 7).collect();
        let cut_times: Vec<Timestamp> = keep.iter().map(|&k| all[k]).collect();
        let cut_values: Vec<f64> = keep.iter().map(|&k| values[k]).collect();
        let grid = regularise(&cut_times, &cut_values).expect("grid");
        assert_eq!(grid.n_missing, n - keep.len());
        assert_eq!(grid.n_gaps, 20);
        let cut = overlapping_adev(&grid, 8);
        for (a, b) in whole.iter().zip(&cut).filter(|(a, _)| a.tau_s < 20.0) {
            assert!((a.adev / b.adev - 1.0).abs() < 0.05, "{a:?} vs {b:?}");
        }
        let lowest = minimum(&cut, 1.0, f64::INFINITY).expect("points");
        assert!(lowest.interior, "{lowest:?}");
        assert!((15.0..60.0).contains(&lowest.tau_s), "{lowest:?}");
        assert!(lowest.floor_tau_lo_s < lowest.tau_s && lowest.tau_s < lowest.floor_tau_hi_s);
    }
}
