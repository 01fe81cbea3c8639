//! The forward / backward combination at one sample, by inverse covariance (the paper's
//! average): `P = (P_F⁻¹ + P_B⁻¹)⁻¹`, `x = P·(P_F⁻¹·x_F + P_B⁻¹·x_B)`, computed as
//! `x = x_F + P_F·S⁻¹·(x_B − x_F)`, `P = P_F − P_F·S⁻¹·P_F` with `S = P_F + P_B` (one
//! Cholesky factor, no inverse of a near-singular `P`). The first three components are
//! the angles, whose difference wraps ra and roll.
//!
//! Either over the full state (the backward pass's bias sign flipped first, with its
//! angle–bias covariance: [`super::ukf::UkfState::with_bias_flipped`]) or over the three
//! angles only, as the paper does.
//!
//! **No solution counted twice.** The two estimates combined at sample `k` share no
//! solution: the forward one has used the solutions with `t ≤ t_k` (it is taken after the
//! updates at `t_k`), the backward one only those with `t > t_k` (it is taken *before*
//! its updates at `t_k`, i.e. it is the backward prediction). See [`super::pass`].

use nalgebra::{SMatrix, SVector, Vector3};

use super::sigma_points::cholesky_lower;
use super::ukf::{RA, ROLL};
use crate::model::units::{wrap_pi, wrap_two_pi};

/// The combined angles (dec, roll, ra) and their variances (the diagonal of the
/// combined covariance); `None` when `P_F + P_B` is not positive definite. Over the full
/// state the biases inform the angles through the correlations; their own combination
/// is not needed and not computed.
#[inline]
pub fn combine<const M: usize>(
    x_f: &SVector<f64, M>,
    p_f: &SMatrix<f64, M, M>,
    x_b: &SVector<f64, M>,
    p_b: &SMatrix<f64, M, M>,
) -> Option<(Vector3<f64>, Vector3<f64>)> {
    let l = cholesky_lower(&(p_f + p_b))?;
    // Four solves share the reciprocals of L's diagonal.
    let mut inverse_diagonal = [0.0; M];
    for (i, inverse) in inverse_diagonal.iter_mut().enumerate() {
        *inverse = 1.0 / l[(i, i)];
    }
    let solve = |b: &mut [f64; M]| {
        for i in 0..M {
            let mut sum = b[i];
            for k in 0..i {
                sum -= l[(i, k)] * b[k];
            }
            b[i] = sum * inverse_diagonal[i];
        }
    };
    // W = L⁻¹·P_F for the angle columns; then (P_F·S⁻¹·P_F)ₐₐ = |Wₐ|².
    let mut w = [[0.0; M]; 3];
    for (c, column) in w.iter_mut().enumerate() {
        for r in 0..M {
            column[r] = p_f[(r, c)];
        }
        solve(column);
    }
    let mut d = [0.0; M];
    for r in 0..M {
        d[r] = x_b[r] - x_f[r];
    }
    d[ROLL] = wrap_pi(d[ROLL]);
    d[RA] = wrap_pi(d[RA]);
    solve(&mut d);
    let mut x = Vector3::new(x_f[0], x_f[1], x_f[2]);
    let mut variance = Vector3::zeros();
    for (c, column) in w.iter().enumerate() {
        let mut shift = 0.0;
        let mut reduction = 0.0;
        for r in 0..M {
            shift += column[r] * d[r];
            reduction += column[r] * column[r];
        }
        x[c] += shift;
        variance[c] = p_f[(c, c)] - reduction;
    }
    x[ROLL] = wrap_pi(x[ROLL]);
    x[RA] = wrap_two_pi(x[RA]);
    Some((x, variance))
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;
    use nalgebra::Matrix3;
    use std::f64::consts::PI;

    #[test]
    fn matches_the_information_form_and_wraps() {
        let p_f = Matrix3::new(4.0, 0.5, 0.2, 0.5, 2.0, -0.3, 0.2, -0.3, 3.0) * 1e-10;
        let p_b = Matrix3::new(1.0, -0.2, 0.0, -0.2, 5.0, 0.4, 0.0, 0.4, 2.0) * 1e-10;
        let x_f = Vector3::new(0.3, PI - 1e-5, 2.0 * PI - 2e-5);
        // The same place across both wraps.
        let x_b = Vector3::new(0.3 + 2e-5, -PI + 3e-5, 1e-5);
        let (x, variance) = combine(&x_f, &p_f, &x_b, &p_b).expect("positive definite");
        let info_f = p_f.try_inverse().expect("invertible");
        let info_b = p_b.try_inverse().expect("invertible");
        let p = (info_f + info_b).try_inverse().expect("invertible");
        let x_b_unwrapped = Vector3::new(x_b[0], x_b[1] + 2.0 * PI, x_b[2] + 2.0 * PI);
        let want = p * (info_f * x_f + info_b * x_b_unwrapped);
        assert_relative_eq!(x[0], want[0], epsilon = 1e-15);
        assert_relative_eq!(wrap_pi(x[1] - want[1]), 0.0, epsilon = 1e-14);
        assert_relative_eq!(wrap_pi(x[2] - want[2]), 0.0, epsilon = 1e-14);
        assert!(
            (0.0..2.0 * PI).contains(&x[2]) && (-PI..PI).contains(&x[1]),
            "{x:?}"
        );
        assert_relative_eq!(variance, p.diagonal(), max_relative = 1e-9);
    }
}
