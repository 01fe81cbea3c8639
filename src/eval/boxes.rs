//! Box against box (issue #19): what the difference of two gyro boxes' camera-frame rates
//! holds, without a star camera. Each box, through its own calibration, reads
//! `ρ_X = C_X·g_X = ω + β_X + ν_X` (C_X = camera_from_gyro_scaled, β its bias, ν its
//! white noise); their difference at one instant
//!
//! ```text
//! δ(t) = ρ_A − ρ_B ≈ (β_A − β_B) + (ν_A − ν_B) + E·ω,
//! ```
//!
//! has no motion in it when both calibrations are right (E = 0), white noise of density
//! `N_δ = C_A·diag(d_A²)·C_Aᵀ + C_B·diag(d_B²)·C_Bᵀ` ([`expected_density`]) and the bias
//! difference, which drifts slowly. A calibration error left in either box (a rotation,
//! a misalignment, a gain) adds the term `E·ω`, E a small 3×3 matrix: its antisymmetric
//! part is a rotation between the boxes, `ρ_B ≈ Rot(ε)·ρ_A`, so `E ≈ −[ε]×`; its
//! symmetric part a gain or misalignment error.
//!
//! **The fit** ([`fit_structure`]): `δ(t) = c_w + E·z(t)` by least squares, `c_w` one
//! constant per window of `window_s` (absorbing the bias drifts: the regression of the
//! window-demeaned δ on the window-demeaned z). The regressor z is the fused rate ω̂ (the
//! mean of ρ_A and ρ_B) averaged over `half_width` samples on each side of the sample,
//! leaving out `gap` samples around it: its noise is then independent of δ's (the
//! readout filter and the interpolation of B correlate the noise over a few samples
//! only), so E is not biased by the noise both series share (ω̂'s and δ's noise
//! correlate as `(N_A − N_B)/2`, which on an axis of little motion would make E_ii ≈
//! ±1 out of nothing). Leaving out a few hundredths of a second of a scan changes z from
//! ω by second order in that time over the motion's.
//!
//! **Its uncertainty.** The residual noise is white (per-sample-equivalent covariance N,
//! the level the Allan deviation's −1/2 slope gives, not the raw sample scatter, which
//! the readout filter lowers): `Cov(vec E) = N ⊗ A⁻¹`, `A = Σ z̃·z̃ᵀ` over the demeaned
//! regressor. With [`MIN_CLUSTERED_WINDOWS`] windows or more, the covariance is instead
//! the sandwich clustered by window, `(I⊗A⁻¹)·Σ_w vec(h_w)·vec(h_w)ᵀ·(I⊗A⁻¹)` with `h_w`
//! the window's residual-times-regressor sum: it holds whatever the bias drift leaves in
//! a window at the motion's frequencies, which the white level misses. χ² of E against
//! zero under that covariance (9 degrees of freedom) says whether the structure is
//! there; the size (the RMS of E·z̃ over the RMS of z̃, rad) says whether it matters.

use nalgebra::{Cholesky, Matrix3, SMatrix, SVector, SymmetricEigen, Vector3};

use crate::model::time::Timestamp;

/// The 99.9 % point of χ² with 9 degrees of freedom.
pub const CHI2_999_9_DOF: f64 = 27.877;

/// With this many windows or more, E's covariance is clustered by window.
pub const MIN_CLUSTERED_WINDOWS: usize = 30;

/// How the structure is fitted and judged.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct StructureOptions {
    /// The window of one constant `c_w`, s.
    pub window_s: f64,
    /// Samples left out on each side of the sample in the regressor.
    pub gap_samples: usize,
    /// Samples averaged on each side, beyond the gap.
    pub half_width_samples: usize,
    /// χ² above which the structure is significant.
    pub chi2_threshold: f64,
    /// The size (rad) below which a significant structure is too small to matter.
    pub floor_rad: f64,
}

impl Default for StructureOptions {
    fn default() -> Self {
        StructureOptions {
            window_s: 60.0,
            gap_samples: 16,
            half_width_samples: 16,
            chi2_threshold: CHI2_999_9_DOF,
            // 1e-4 rad ≈ 21″: a tenth of what the paper's calibration resolves (~0.001 rad).
            floor_rad: 1e-4,
        }
    }
}

/// Where E's covariance comes from.
#[derive(Copy, Clone, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CovarianceKind {
    /// `N ⊗ A⁻¹`, N from the white level.
    White,
    /// The sandwich clustered by window.
    ClusteredByWindow,
}

/// The motion-correlated term of δ.
#[derive(Clone, Debug, PartialEq)]
pub struct Structure {
    /// E (rad/rad): `δ ≈ c_w + E·ω`.
    pub coupling: Matrix3<f64>,
    /// Each entry's σ.
    pub coupling_sigma: Matrix3<f64>,
    /// `Cov(vec E)`, E's rows stacked (entry (i, j) at 3i + j).
    pub covariance: SMatrix<f64, 9, 9>,
    pub covariance_kind: CovarianceKind,
    /// `vec(E)ᵀ·Cov⁻¹·vec(E)` (None when the covariance is singular).
    pub chi2: Option<f64>,
    /// ε, B's camera frame relative to A's (`ρ_B ≈ Rot(ε)·ρ_A`): `−vee((E − Eᵀ)/2)`, rad.
    pub rotation_rad: Vector3<f64>,
    pub rotation_sigma_rad: Vector3<f64>,
    /// The rotation about axes perpendicular to the principal axis u that explains
    /// E's best-measured column: `ε⊥ = −u × (E·u)`, rad. A motion mostly about one axis
    /// measures `E·u` alone, which a rotation ⊥ u and a symmetric error can both make, so
    /// that `rotation_rad` is then poorly determined while this is not.
    pub rotation_perpendicular_rad: Vector3<f64>,
    pub rotation_perpendicular_sigma_rad: Vector3<f64>,
    /// `uᵀ·E·u`: a scale error along the motion (the boxes' gains there disagree).
    pub scale_along_principal: f64,
    /// `(E + Eᵀ)/2`: gain and misalignment errors.
    pub symmetric: Matrix3<f64>,
    /// The axis of the largest `Σ z̃²` (camera frame) and the share of `Σ |z̃|²` about it.
    pub principal_axis: Vector3<f64>,
    pub principal_share: f64,
    /// RMS of `E·z̃`, rad/s.
    pub structure_rms_rad_s: f64,
    /// What RMS of `E·z̃` the noise alone gives (E ~ N(0, Cov)), rad/s.
    pub noise_only_rms_rad_s: f64,
    /// RMS of `|z̃|`, rad/s.
    pub rate_rms_rad_s: f64,
    /// `structure_rms / rate_rms`, rad.
    pub size_rad: f64,
    pub n_samples: usize,
    pub n_windows: usize,
    /// χ² above the threshold and the size above the floor.
    pub flagged: bool,
}

/// `N_δ = C_A·diag(d_A²)·C_Aᵀ + C_B·diag(d_B²)·C_Bᵀ`, the white-noise density of δ in
/// the camera frame, rad²/s (d per gyro, rad/s/√Hz).
pub fn expected_density(
    camera_from_gyro_a: &Matrix3<f64>,
    density_a: &Vector3<f64>,
    camera_from_gyro_b: &Matrix3<f64>,
    density_b: &Vector3<f64>,
) -> Matrix3<f64> {
    let term = |c: &Matrix3<f64>, d: &Vector3<f64>| {
        c * Matrix3::from_diagonal(&d.component_mul(d)) * c.transpose()
    };
    term(camera_from_gyro_a, density_a) + term(camera_from_gyro_b, density_b)
}

/// The covariance with the standard deviations `sigma` and the correlations of `shape`.
pub fn with_correlation_of(sigma: &Vector3<f64>, shape: &Matrix3<f64>) -> Matrix3<f64> {
    Matrix3::from_fn(|i, j| {
        let norm = (shape[(i, i)] * shape[(j, j)]).sqrt();
        let rho = if norm > 0.0 {
            shape[(i, j)] / norm
        } else {
            f64::from(u8::from(i == j))
        };
        sigma[i] * sigma[j] * rho
    })
}

/// δ less the structure: `δ_k − E·ω̂_k` (what rises above white is then the bias drift).
pub fn remove_structure(
    difference: &[Vector3<f64>],
    fused: &[Vector3<f64>],
    coupling: &Matrix3<f64>,
) -> Vec<Vector3<f64>> {
    difference
        .iter()
        .zip(fused)
        .map(|(d, w)| d - coupling * w)
        .collect()
}

/// The median sample spacing, s (None with fewer than two distinct times).
fn median_spacing_s(times: &[Timestamp]) -> Option<f64> {
    let mut d: Vec<u64> = times
        .windows(2)
        .map(|w| w[1].0.saturating_sub(w[0].0))
        .filter(|&d| d > 0)
        .collect();
    if d.is_empty() {
        return None;
    }
    let middle = d.len() / 2;
    Some(*d.select_nth_unstable(middle).1 as f64 * 1e-9)
}

/// The regressor z_k: ω̂ averaged over `half` samples each side beyond `gap` samples,
/// None where the samples it needs are not there or span a gap in time.
fn regressors(
    times: &[Timestamp],
    fused: &[Vector3<f64>],
    gap: usize,
    half: usize,
    tau0_s: f64,
) -> Vec<Option<Vector3<f64>>> {
    let n = fused.len();
    let mut prefix = Vec::with_capacity(n + 1);
    prefix.push(Vector3::zeros());
    for (k, w) in fused.iter().enumerate() {
        prefix.push(prefix[k] + w);
    }
    let reach = gap + half;
    let span_limit_s = (2 * reach) as f64 * tau0_s + 0.5 * tau0_s;
    (0..n)
        .map(|k| {
            if k < reach
                || k + reach >= n
                || times[k + reach].seconds_since(times[k - reach]) > span_limit_s
            {
                return None;
            }
            let before = prefix[k - gap] - prefix[k - reach];
            let after = prefix[k + reach + 1] - prefix[k + gap + 1];
            Some((before + after) / (2 * half) as f64)
        })
        .collect()
}

/// One window's sums.
#[derive(Clone, Copy, Default)]
struct WindowSums {
    n: usize,
    z: Vector3<f64>,
    d: Vector3<f64>,
    zz: Matrix3<f64>,
    dz: Matrix3<f64>,
}

impl WindowSums {
    fn add(&mut self, d: &Vector3<f64>, z: &Vector3<f64>) {
        self.n += 1;
        self.z += z;
        self.d += d;
        self.zz += z * z.transpose();
        self.dz += d * z.transpose();
    }

    /// `Σ z̃·z̃ᵀ` and `Σ δ̃·z̃ᵀ` about the window's means.
    fn demeaned(&self) -> (Matrix3<f64>, Matrix3<f64>) {
        let n = self.n as f64;
        (
            self.zz - self.z * self.z.transpose() / n,
            self.dz - self.d * self.z.transpose() / n,
        )
    }
}

/// `I ⊗ M` for E's rows stacked.
fn block_diagonal(m: &Matrix3<f64>) -> SMatrix<f64, 9, 9> {
    let mut out = SMatrix::<f64, 9, 9>::zeros();
    for r in 0..3 {
        out.fixed_view_mut::<3, 3>(3 * r, 3 * r).copy_from(m);
    }
    out
}

/// `N ⊗ M`.
fn kronecker(n: &Matrix3<f64>, m: &Matrix3<f64>) -> SMatrix<f64, 9, 9> {
    let mut out = SMatrix::<f64, 9, 9>::zeros();
    for i in 0..3 {
        for j in 0..3 {
            out.fixed_view_mut::<3, 3>(3 * i, 3 * j)
                .copy_from(&(m * n[(i, j)]));
        }
    }
    out
}

fn vec_rows(m: &Matrix3<f64>) -> SVector<f64, 9> {
    SVector::<f64, 9>::from_fn(|k, _| m[(k / 3, k % 3)])
}

/// Fits `δ = c_w + E·z` (module doc) over samples at `times` (sorted), δ = `difference`
/// and ω̂ = `fused`, with `noise` the per-sample-equivalent covariance of δ's white noise
/// ((rad/s)²). None when the motion does not determine E (fewer samples than windows
/// plus three, or a motion about fewer than three axes).
pub fn fit_structure(
    times: &[Timestamp],
    difference: &[Vector3<f64>],
    fused: &[Vector3<f64>],
    noise: &Matrix3<f64>,
    options: &StructureOptions,
) -> Option<Structure> {
    let tau0_s = median_spacing_s(times)?;
    let z = regressors(
        times,
        fused,
        options.gap_samples,
        options.half_width_samples.max(1),
        tau0_s,
    );
    let window_ns = (options.window_s.max(tau0_s) * 1e9) as u64;
    let start = *times.first()?;
    let mut windows: Vec<WindowSums> = Vec::new();
    let mut current: Option<u64> = None;
    for ((t, d), z) in times.iter().zip(difference).zip(&z) {
        let Some(z) = z else { continue };
        let index = t.0.saturating_sub(start.0) / window_ns;
        if current != Some(index) {
            windows.push(WindowSums::default());
            current = Some(index);
        }
        if let Some(w) = windows.last_mut() {
            w.add(d, z);
        }
    }
    windows.retain(|w| w.n >= 2);
    let per_window: Vec<(Matrix3<f64>, Matrix3<f64>)> =
        windows.iter().map(WindowSums::demeaned).collect();
    let n_samples: usize = windows.iter().map(|w| w.n).sum();
    if n_samples < windows.len() + 3 {
        return None;
    }
    let a: Matrix3<f64> = per_window.iter().map(|(a, _)| a).sum();
    let b: Matrix3<f64> = per_window.iter().map(|(_, b)| b).sum();
    let a_inverse = Cholesky::new(a)?.inverse();
    let coupling = b * a_inverse;

    let bread = block_diagonal(&a_inverse);
    let (covariance, covariance_kind) = if windows.len() >= MIN_CLUSTERED_WINDOWS {
        let meat: SMatrix<f64, 9, 9> = per_window
            .iter()
            .map(|(a_w, b_w)| {
                let h = vec_rows(&(b_w - coupling * a_w));
                h * h.transpose()
            })
            .sum();
        (bread * meat * bread, CovarianceKind::ClusteredByWindow)
    } else {
        (kronecker(noise, &a_inverse), CovarianceKind::White)
    };
    let covariance = (covariance + covariance.transpose()) * 0.5;
    let e = vec_rows(&coupling);
    let chi2 = Cholesky::new(covariance).map(|c| e.dot(&c.solve(&e)));
    let coupling_sigma = Matrix3::from_fn(|i, j| covariance[(3 * i + j, 3 * i + j)].sqrt());

    // ε = −vee((E − Eᵀ)/2): ε1 = (E12 − E21)/2, ε2 = (E20 − E02)/2, ε3 = (E01 − E10)/2.
    let mut jacobian = SMatrix::<f64, 3, 9>::zeros();
    for (row, (plus, minus)) in [((1, 2), (2, 1)), ((2, 0), (0, 2)), ((0, 1), (1, 0))]
        .into_iter()
        .enumerate()
    {
        jacobian[(row, 3 * plus.0 + plus.1)] = 0.5;
        jacobian[(row, 3 * minus.0 + minus.1)] = -0.5;
    }
    let rotation_rad = jacobian * e;
    let rotation_covariance = jacobian * covariance * jacobian.transpose();
    let rotation_sigma_rad = Vector3::from_fn(|i, _| rotation_covariance[(i, i)].sqrt());

    let eigen = SymmetricEigen::new(a);
    let top = eigen.eigenvalues.imax();
    let principal_axis = eigen.eigenvectors.column(top).into_owned();
    let principal_share = eigen.eigenvalues[top] / a.trace();
    // E·u = (I ⊗ uᵀ)·vec E; ε⊥ = −[u]×·E·u.
    let mut column = SMatrix::<f64, 3, 9>::zeros();
    for r in 0..3 {
        for c in 0..3 {
            column[(r, 3 * r + c)] = principal_axis[c];
        }
    }
    let perpendicular = -principal_axis.cross_matrix() * column;
    let rotation_perpendicular_rad = perpendicular * e;
    let perpendicular_covariance = perpendicular * covariance * perpendicular.transpose();
    let rotation_perpendicular_sigma_rad =
        Vector3::from_fn(|i, _| perpendicular_covariance[(i, i)].sqrt());
    let scale_along_principal = principal_axis.dot(&(coupling * principal_axis));

    let n = n_samples as f64;
    let structure_rms_rad_s = ((coupling * a * coupling.transpose()).trace() / n).sqrt();
    let noise_only: f64 = (0..3)
        .map(|i| {
            let block = covariance.fixed_view::<3, 3>(3 * i, 3 * i).into_owned();
            (block * a).trace()
        })
        .sum();
    let noise_only_rms_rad_s = (noise_only / n).sqrt();
    let rate_rms_rad_s = (a.trace() / n).sqrt();
    let size_rad = structure_rms_rad_s / rate_rms_rad_s;
    let flagged = chi2.is_some_and(|c| c > options.chi2_threshold) && size_rad > options.floor_rad;
    Some(Structure {
        coupling,
        coupling_sigma,
        covariance,
        covariance_kind,
        chi2,
        rotation_rad,
        rotation_sigma_rad,
        rotation_perpendicular_rad,
        rotation_perpendicular_sigma_rad,
        scale_along_principal,
        symmetric: (coupling + coupling.transpose()) * 0.5,
        principal_axis,
        principal_share,
        structure_rms_rad_s,
        noise_only_rms_rad_s,
        rate_rms_rad_s,
        size_rad,
        n_samples,
        n_windows: windows.len(),
        flagged,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};

    const SIGMA: f64 = 2e-4; // rad/s per sample (≈ 40″/s)

    /// A scan: a sinusoid about a tilted axis plus small wobbles on the others; δ with
    /// white noise of σ per sample, a drifting bias and `coupling·ω`.
    fn series(
        n: usize,
        coupling: &Matrix3<f64>,
        seed: u64,
    ) -> (Vec<Timestamp>, Vec<Vector3<f64>>, Vec<Vector3<f64>>) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut normal = || -> f64 { StandardNormal.sample(&mut rng) };
        let axis = Vector3::new(0.0, 0.6, 0.8);
        let dt_s = 1.0 / 100.16;
        let mut times = Vec::new();
        let mut delta = Vec::new();
        let mut fused = Vec::new();
        for k in 0..n {
            let t_s = k as f64 * dt_s;
            let omega = axis * 0.01 * (2.0 * std::f64::consts::PI * t_s / 80.0).sin()
                + Vector3::new(
                    1e-3 * (t_s / 7.0).sin(),
                    5e-4 * (t_s / 11.0).cos(),
                    3e-4 * (t_s / 5.0).sin(),
                );
            let bias = Vector3::new(1e-4, -5e-5, 2e-5) * (1.0 + (t_s / 900.0).sin());
            let na = Vector3::from_fn(|_, _| normal() * SIGMA / 2f64.sqrt());
            let nb = Vector3::from_fn(|_, _| normal() * SIGMA / 2f64.sqrt());
            times.push(Timestamp(
                1_356_739_200_000_000_000 + (t_s * 1e9).round() as u64,
            ));
            delta.push(bias + coupling * omega + na - nb);
            fused.push(omega + (na + nb) / 2.0);
        }
        (times, delta, fused)
    }

    fn noise() -> Matrix3<f64> {
        Matrix3::identity() * SIGMA * SIGMA
    }

    #[test]
    fn no_structure_is_not_flagged() {
        let (t, d, w) = series(60_000, &Matrix3::zeros(), 3);
        let s = fit_structure(&t, &d, &w, &noise(), &StructureOptions::default()).expect("fit");
        assert_eq!(s.covariance_kind, CovarianceKind::White);
        let chi2 = s.chi2.expect("χ²");
        assert!(chi2 < CHI2_999_9_DOF, "χ² {chi2:.1}");
        assert!(!s.flagged);
        assert!((s.principal_axis.dot(&Vector3::new(0.0, 0.6, 0.8)).abs() - 1.0).abs() < 0.01);
    }

    #[test]
    fn a_rotation_between_the_boxes_is_found() {
        // B rotated by 0.1° about x, perpendicular to the scan axis: δ = −ε×ω.
        let epsilon = Vector3::new(0.1_f64.to_radians(), 0.0, 0.0);
        let coupling = Matrix3::identity() - Rotation3::new(epsilon).into_inner();
        let (t, d, w) = series(60_000, &coupling, 4);
        let s = fit_structure(&t, &d, &w, &noise(), &StructureOptions::default()).expect("fit");
        assert!(s.flagged, "{s:?}");
        // The motion is mostly about one axis: the rotation ⊥ to it is what is measured.
        let found = s.rotation_perpendicular_rad.x;
        let sigma = s.rotation_perpendicular_sigma_rad.x;
        assert!(
            (found / epsilon.x - 1.0).abs() < 0.2 && (found - epsilon.x).abs() < 4.0 * sigma,
            "ε⊥₁ {found:.3e} ± {sigma:.1e} vs {:.3e}",
            epsilon.x
        );
        assert!(s.scale_along_principal.abs() < 1e-4, "{s:?}");
    }

    #[test]
    fn many_windows_cluster_the_covariance_and_agree_with_the_white_one() {
        let (t, d, w) = series(250_000, &Matrix3::zeros(), 5);
        let s = fit_structure(&t, &d, &w, &noise(), &StructureOptions::default()).expect("fit");
        assert_eq!(s.covariance_kind, CovarianceKind::ClusteredByWindow);
        let white = fit_structure(
            &t,
            &d,
            &w,
            &noise(),
            &StructureOptions {
                window_s: 1000.0,
                ..Default::default()
            },
        )
        .expect("fit");
        // The σ about the scan axis, clustered against white: within the scatter of a
        // variance estimated from ~40 windows.
        let ratio = s.coupling_sigma[(0, 1)] / white.coupling_sigma[(0, 1)];
        assert!((0.7..1.4).contains(&ratio), "σ ratio {ratio:.2}");
        assert!(s.chi2.expect("χ²") < CHI2_999_9_DOF);
    }
}
