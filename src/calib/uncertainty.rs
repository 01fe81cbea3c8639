//! What the data say about the parameters: 1σ uncertainties and correlations from the
//! final `JᵀJ`, and which directions of the parameter space the flight's motion
//! constrains at all.
//!
//! **Double counting.** The cost sums the forward *and* the backward innovations, and
//! both passes read the same gyro data between two solutions: the information in `JᵀJ`
//! is counted about twice (either pass alone is a complete prediction-error
//! decomposition of the data). The data's information is taken as `JᵀJ/2`, and, when the
//! residuals scatter more than the filter's own S says (`χ²/dof > 1`), divided by `χ²/dof`.
//!
//! **Bias degeneracy.** The filter fits the gyro biases as it goes; the Jacobian goes
//! through those bias updates, so a change of the angles that a change of the bias can
//! mimic (e.g. under motion at a steady rate) costs nothing and shows as a large σ and a
//! strong correlation. The paper's remedy — motion about all three axes within the bias
//! stability time — is what makes every direction count.
//!
//! **Unseen directions.** In the fit's coordinates scaled by the prior σ's (the rotation
//! as a camera-frame rotation vector about the solution, so that a rotation about the
//! motion's axis is one straight direction), `F = D·(JᵀJ/2)·D` has
//! eigenvectors `v_k` with data-only σ `1/√λ_k`. A direction is *constrained* when that is at
//! most `constrained_fraction` of its prior σ. Motion mostly about one axis `u` (azimuth at
//! constant elevation) leaves a rotation about `u`, and the misalignment combinations that
//! only tilt rates perpendicular to `u`, unseen: harmless to that flight's pointing, and not
//! measured. An angle's own data-only σ, `σ_i = D_ii·√(Σ_k v_k,i²/λ_k)`, is reported only when it
//! is at most `constrained_sigma_rad` (angles) or the constrained fraction of its prior
//! (gains, lag); otherwise the angle is reported as not constrained. (The reported
//! parameters are the Euler angles: `σ_i` maps through `T = ∂(reported)/∂(fit)`.)
//! The posterior (data plus prior on the reported parameters) covariance
//! `T·(F + w·TᵀT)⁻¹·Tᵀ` gives the correlations.
//!
//! **Held parameters.** Gains and the readout lag, when not fitted, are used as given —
//! and are known only to their prior σ (7e-5, 0.1 ms). An error δk moves the fitted
//! angles by `−F⁺·G·δk` (`G = Jᵀ·J_k`: the angles absorb what they can of it), so their
//! covariance `(F⁺G)·(F⁺G)ᵀ` is added to every σ ("consider" parameters). On the LD
//! motion a 7e-5 gain error moves the constrained combinations by several times their
//! data-only σ; without this the σ's would not describe the error.

use nalgebra::{DMatrix, DVector, SymmetricEigen};

use super::params::Param;

/// One principal direction of the data's information.
#[derive(Clone, Debug, PartialEq)]
pub struct Direction {
    /// Unit vector in prior-scaled coordinates (component i in units of parameter i's
    /// prior σ), largest component positive.
    pub vector: Vec<f64>,
    /// Data-only σ along it, in units of the prior σ (∞ when the data say nothing).
    pub sigma_fraction_of_prior: f64,
    /// Whether the data constrain it (σ ≤ the constrained fraction).
    pub constrained: bool,
}

/// The uncertainties of a fit.
#[derive(Clone, Debug, PartialEq)]
pub struct Uncertainty {
    /// Data-only σ of each parameter (∞ where a direction it has a part in is unseen).
    pub sigma: Vec<f64>,
    /// Whether each parameter is constrained by the data.
    pub constrained: Vec<bool>,
    /// σ of each parameter from data and prior together.
    pub posterior_sigma: Vec<f64>,
    /// Correlations from the posterior covariance.
    pub correlation: DMatrix<f64>,
    /// Principal directions, best constrained first.
    pub directions: Vec<Direction>,
    /// χ²/dof of the data (the factor the σ's were scaled by when > 1).
    pub reduced_chi2: f64,
}

/// Settings of the analysis.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Thresholds {
    /// Angles: constrained when the data σ ≤ this, rad.
    pub constrained_sigma_rad: f64,
    /// Directions (and gains, lag): constrained when the data σ ≤ this fraction of the prior σ.
    pub constrained_fraction: f64,
    /// Weight of the prior term.
    pub prior_weight: f64,
}

/// Analyses the data Jacobian `jacobian_scaled` at the solution (rows: whitened
/// residuals; columns: the fit's coordinates in prior-σ units) (module docs). `report`
/// maps the fit's coordinates to the reported parameters `params` (both prior-scaled; the
/// identity when they are the same); the prior acts on the reported parameters.
/// `consider` holds the Jacobian columns (same rows, prior-σ units) of parameters held at
/// their prior's centre rather than fitted: their prior σ is propagated into every σ.
pub fn analyse(
    jacobian_scaled: &DMatrix<f64>,
    consider: &DMatrix<f64>,
    cost: f64,
    report: &DMatrix<f64>,
    params: &[Param],
    prior_sigma: &[f64],
    thresholds: &Thresholds,
) -> Uncertainty {
    let n = params.len();
    let dof = jacobian_scaled.nrows().saturating_sub(n).max(1);
    let reduced_chi2 = cost / dof as f64;
    let scale = 0.5 / reduced_chi2.max(1.0);
    let information = jacobian_scaled.transpose() * jacobian_scaled * scale;
    // A held parameter k off by δk (σ 1 in its prior units) moves the fit by
    // −F⁺·G·δk, G = Jᵀ·J_k (same weights): a covariance (F⁺G)(F⁺G)ᵀ to add.
    let cross = jacobian_scaled.transpose() * consider * scale;
    analyse_information(
        information,
        &cross,
        reduced_chi2,
        report,
        params,
        prior_sigma,
        thresholds,
    )
}

/// [`analyse`] from the data's information `F` (prior-σ units, already scaled for the
/// residuals' scatter and any double counting) and the cross term `G` with the held
/// parameters (`Jᵀ·J_held`, same scaling): for a problem whose residuals count each datum
/// once ([`super::relative`]). `reduced_chi2` is recorded as given.
pub fn analyse_information(
    information: DMatrix<f64>,
    cross: &DMatrix<f64>,
    reduced_chi2: f64,
    report: &DMatrix<f64>,
    params: &[Param],
    prior_sigma: &[f64],
    thresholds: &Thresholds,
) -> Uncertainty {
    let n = params.len();
    let eigen = SymmetricEigen::new(information.clone());
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| eigen.eigenvalues[b].total_cmp(&eigen.eigenvalues[a]));
    let largest = eigen.eigenvalues.iter().copied().fold(0.0, f64::max);
    // Eigenvalues below rounding of the largest are no information at all.
    let seen = |lambda: f64| lambda > largest * 1e-14 && lambda > 0.0;
    let mut directions = Vec::with_capacity(n);
    for &k in &order {
        let lambda = eigen.eigenvalues[k];
        let mut vector: Vec<f64> = eigen.eigenvectors.column(k).iter().copied().collect();
        let (mut big, mut big_abs) = (0.0, -1.0);
        for &c in &vector {
            if c.abs() > big_abs {
                big_abs = c.abs();
                big = c;
            }
        }
        if big < 0.0 {
            vector.iter_mut().for_each(|c| *c = -*c);
        }
        let sigma_fraction_of_prior = if seen(lambda) {
            let column = eigen.eigenvectors.column(k);
            let shift = cross.transpose() * column / lambda;
            (1.0 / lambda + shift.norm_squared()).sqrt()
        } else {
            f64::INFINITY
        };
        directions.push(Direction {
            vector,
            sigma_fraction_of_prior,
            constrained: sigma_fraction_of_prior <= thresholds.constrained_fraction,
        });
    }
    // Each reported parameter's data-only variance: Σ_k (T·v_k)_i² / λ_k, plus the
    // held parameters' share, |Σ_k (T·v_k)_i·v_kᵀG/λ_k|².
    let mapped = report * &eigen.eigenvectors;
    let mut sigma = vec![0.0; n];
    for (i, s) in sigma.iter_mut().enumerate() {
        let mut variance = 0.0;
        let mut shift = DVector::zeros(cross.ncols());
        for k in 0..n {
            let v = mapped[(i, k)];
            let lambda = eigen.eigenvalues[k];
            if seen(lambda) {
                variance += v * v / lambda;
                shift += cross.transpose() * eigen.eigenvectors.column(k) * (v / lambda);
            } else if v.abs() > 1e-9 {
                variance = f64::INFINITY;
            }
        }
        *s = prior_sigma[i] * (variance + shift.norm_squared()).sqrt();
    }
    let constrained = params
        .iter()
        .zip(&sigma)
        .zip(prior_sigma)
        .map(|((p, s), prior)| {
            if p.is_angle() {
                *s <= thresholds.constrained_sigma_rad
            } else {
                *s <= thresholds.constrained_fraction * prior
            }
        })
        .collect();
    let mut posterior = information + report.transpose() * report * thresholds.prior_weight;
    // With no prior a direction the data miss has no posterior either: a floor keeps
    // the inverse finite (those σ's then read as huge, which they are).
    for i in 0..n {
        posterior[(i, i)] += 1e-12;
    }
    let covariance = posterior
        .clone()
        .cholesky()
        .map(|c| {
            let inverse = c.inverse();
            let shift = &inverse * cross;
            report * (&inverse + &shift * shift.transpose()) * report.transpose()
        })
        .unwrap_or_else(|| DMatrix::from_diagonal(&DVector::from_element(n, f64::INFINITY)));
    let posterior_sigma = (0..n)
        .map(|i| prior_sigma[i] * covariance[(i, i)].sqrt())
        .collect();
    let correlation = DMatrix::from_fn(n, n, |i, j| {
        covariance[(i, j)] / (covariance[(i, i)] * covariance[(j, j)]).sqrt()
    });
    Uncertainty {
        sigma,
        constrained,
        posterior_sigma,
        correlation,
        directions,
        reduced_chi2,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn thresholds() -> Thresholds {
        Thresholds {
            constrained_sigma_rad: 1e-3,
            constrained_fraction: 0.1,
            prior_weight: 1.0,
        }
    }

    #[test]
    fn an_unseen_direction_is_reported_and_the_rest_keep_their_sigma() {
        // Three parameters; the data see p0 and p1 + p2, never p1 − p2.
        let params = [Param::Theta1, Param::R1, Param::R2];
        let prior = [0.01, 0.2, 0.2];
        let mut rows = Vec::new();
        for _ in 0..1000 {
            rows.extend_from_slice(&[1e3, 0.0, 0.0]);
            rows.extend_from_slice(&[0.0, 1e3, 1e3]);
        }
        let j = DMatrix::from_row_slice(2000, 3, &rows);
        let none = DMatrix::zeros(2000, 0);
        let u = analyse(
            &j,
            &none,
            1997.0,
            &DMatrix::identity(3, 3),
            &params,
            &prior,
            &thresholds(),
        );
        // p0: information 1000·1e6/2 per unit² → σ = √(2/1e9) prior units.
        let want = prior[0] * (2.0f64 / 1e9).sqrt();
        assert!(
            (u.sigma[0] - want).abs() < 1e-6 * want,
            "{} vs {want}",
            u.sigma[0]
        );
        assert!(u.constrained[0]);
        assert!(u.sigma[1].is_infinite() && !u.constrained[1] && !u.constrained[2]);
        let unseen = u.directions.last().expect("three");
        assert!(!unseen.constrained && unseen.sigma_fraction_of_prior.is_infinite());
        assert!(
            (unseen.vector[1] + unseen.vector[2]).abs() < 1e-9,
            "{:?}",
            unseen.vector
        );
        assert_eq!(u.directions.iter().filter(|d| d.constrained).count(), 2);
        // The prior bounds the posterior: p1 − p2 keeps its prior, so each of p1, p2 has
        // σ_prior/√2, and the two are anticorrelated.
        let half = prior[1] / 2f64.sqrt();
        assert!(
            (u.posterior_sigma[1] - half).abs() < 1e-3 * half,
            "{}",
            u.posterior_sigma[1]
        );
        assert!(
            (u.correlation[(1, 2)] + 1.0).abs() < 1e-3,
            "{}",
            u.correlation[(1, 2)]
        );
    }
}
