//! Sigma points of the scaled unscented transform (Van der Merwe), and the lower
//! Cholesky factor they are drawn from.
//!
//! With `n` states, `λ = α²(n + κ) − n`, the `2n + 1` points are `x` and
//! `x ± √(n + λ)·Lⱼ`, `Lⱼ` the columns of the lower-triangular `L` with `L·Lᵀ = P`.
//! Weights: `w₀ᵐ = λ/(n + λ)`, `w₀ᶜ = w₀ᵐ + 1 − α² + β`, `wᵢ = 1/(2(n + λ))`.
//!
//! The state is ordered (dec, roll, ra, biases): since `L` is lower triangular, the
//! points of columns 2 … n−1 keep the mean's dec and roll, so they share its
//! trigonometry ([`super::step::Trig`]); the step does not depend on ra at all.

use nalgebra::SMatrix;

/// The weights and spread of the sigma points for `n` states.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct SigmaWeights {
    /// `√(n + λ)`: the points are `x ± spread·Lⱼ`.
    pub spread: f64,
    /// `w₀ᵐ`, the centre's weight in the mean.
    pub mean_centre: f64,
    /// `w₀ᶜ`, the centre's weight in the covariance.
    pub cov_centre: f64,
    /// `wᵢ`, every other point's weight (mean and covariance).
    pub other: f64,
}

impl SigmaWeights {
    /// The weights for `n` states with parameters α, β, κ (`n + κ > 0`, α > 0).
    pub fn new(n: usize, alpha: f64, beta: f64, kappa: f64) -> Self {
        let n = n as f64;
        let n_plus_lambda = alpha * alpha * (n + kappa);
        let lambda = n_plus_lambda - n;
        let mean_centre = lambda / n_plus_lambda;
        Self {
            spread: n_plus_lambda.sqrt(),
            mean_centre,
            cov_centre: mean_centre + 1.0 - alpha * alpha + beta,
            other: 0.5 / n_plus_lambda,
        }
    }
}

/// The lower Cholesky factor `L` of a symmetric `P` (only its lower triangle is read),
/// `None` unless `P` is positive definite. The upper triangle of `L` is zero.
#[inline(always)]
pub fn cholesky_lower<const N: usize>(p: &SMatrix<f64, N, N>) -> Option<SMatrix<f64, N, N>> {
    let mut l = SMatrix::<f64, N, N>::zeros();
    cholesky_lower_into(p, &mut l).then_some(l)
}

/// [`cholesky_lower`] into `l` (whose upper triangle must be zero): `false` unless `P`
/// is positive definite (`l` then partly written).
#[inline(always)]
pub fn cholesky_lower_into<const N: usize>(
    p: &SMatrix<f64, N, N>,
    l: &mut SMatrix<f64, N, N>,
) -> bool {
    // Loops of constant length (the terms outside the triangle skipped), so that the
    // compiler unrolls them for the N of a filter: the same operations in the same order.
    for j in 0..N {
        let mut diagonal = p[(j, j)];
        for k in 0..N {
            if k < j {
                diagonal -= l[(j, k)] * l[(j, k)];
            }
        }
        // Also refuses NaN.
        if diagonal.is_nan() || diagonal <= 0.0 {
            return false;
        }
        let l_jj = diagonal.sqrt();
        l[(j, j)] = l_jj;
        let inverse = 1.0 / l_jj;
        for i in 0..N {
            if i > j {
                let mut sum = p[(i, j)];
                for k in 0..N {
                    if k < j {
                        sum -= l[(i, k)] * l[(j, k)];
                    }
                }
                l[(i, j)] = sum * inverse;
            }
        }
    }
    true
}

/// Solves `L·y = b` for lower-triangular `L` (forward substitution), in place.
#[inline]
pub fn solve_lower_in_place<const N: usize>(l: &SMatrix<f64, N, N>, b: &mut [f64; N]) {
    for i in 0..N {
        let mut sum = b[i];
        for k in 0..i {
            sum -= l[(i, k)] * b[k];
        }
        b[i] = sum / l[(i, i)];
    }
}

/// Solves `Lᵀ·x = y` for lower-triangular `L` (back substitution), in place.
#[inline]
pub fn solve_upper_transposed_in_place<const N: usize>(l: &SMatrix<f64, N, N>, y: &mut [f64; N]) {
    for i in (0..N).rev() {
        let mut sum = y[i];
        for k in i + 1..N {
            sum -= l[(k, i)] * y[k];
        }
        y[i] = sum / l[(i, i)];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::Matrix6;

    #[test]
    fn cholesky_reproduces_the_matrix_and_refuses_indefinite() {
        let a = Matrix6::from_fn(|i, j| ((i * 7 + j * 3) % 5) as f64 - 2.0 + 0.1 * (i + j) as f64);
        let p = a * a.transpose() + Matrix6::identity() * 0.5;
        let l = cholesky_lower(&p).expect("positive definite");
        assert_relative_eq!(l * l.transpose(), p, epsilon = 1e-12);
        assert!(l.upper_triangle().lower_triangle() == Matrix6::from_diagonal(&l.diagonal()));
        let mut b = [1.0, -2.0, 0.5, 3.0, 0.0, 1.5];
        let want = p.cholesky().expect("pd").solve(&nalgebra::Vector6::from(b));
        solve_lower_in_place(&l, &mut b);
        solve_upper_transposed_in_place(&l, &mut b);
        assert_relative_eq!(nalgebra::Vector6::from(b), want, epsilon = 1e-12);
        let mut indefinite = p;
        indefinite[(3, 3)] = -1.0;
        assert!(cholesky_lower(&indefinite).is_none());
        indefinite[(3, 3)] = f64::NAN;
        assert!(cholesky_lower(&indefinite).is_none());
    }

    #[test]
    fn weights_sum_to_one_and_reproduce_the_covariance() {
        for (n, alpha, beta, kappa) in
            [(6, 1.0, 2.0, 0.0), (3, 0.1, 2.0, 0.0), (6, 1e-3, 0.0, -3.0)]
        {
            let w = SigmaWeights::new(n, alpha, beta, kappa);
            let total = w.mean_centre + 2.0 * n as f64 * w.other;
            assert_relative_eq!(total, 1.0, epsilon = 1e-9);
            // Σ wᵢ (spread·Lⱼ)(spread·Lⱼ)ᵀ over ± gives L·Lᵀ: 2·w·spread² = 1.
            assert_relative_eq!(2.0 * w.other * w.spread * w.spread, 1.0, epsilon = 1e-12);
        }
    }
}
