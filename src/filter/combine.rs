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

//!
//! **Packed states.** What the passes keep per sample, and what the combination reads, is
//! a state *packed*: the mean, then the lower triangle of its covariance row by row
//! (`P[r][c]`, `c ≤ r`, at `r(r+1)/2 + c`): 27 numbers for 6 states instead of 42. The
//! covariances are exactly symmetric (every update writes both triangles with the same
//! value), so nothing is lost. The backward state is packed with its bias sign already
//! flipped.

use nalgebra::{Matrix3, Matrix6, SMatrix, SVector, Vector3};

use super::sigma_points::cholesky_lower_into;
use super::ukf::{RA, ROLL, StepModel, UkfState};
use crate::model::units::{wrap_pi, wrap_two_pi};

/// The length of a packed state of `n` states.
pub const fn packed_len(n: usize) -> usize {
    n + n * (n + 1) / 2
}

/// The states a filter of `n` states packs: a bank (more than 6) packs its angles and
/// summed biases.
pub const fn packed_states(n: usize) -> usize {
    if n > 6 { 6 } else { n }
}

/// The index of `P[r][c]` (`c ≤ r`) in the packed lower triangle.
#[inline(always)]
pub const fn lower_index(r: usize, c: usize) -> usize {
    r * (r + 1) / 2 + c
}

/// Packs `state` into `out` (at least [`packed_len`]`(N)` long); with `flip_bias` the bias
/// sign flipped as [`UkfState::with_bias_flipped`] does (exact negations).
#[inline(always)]
pub fn pack_into<const N: usize>(state: &UkfState<N>, flip_bias: bool, out: &mut [f64]) {
    let out = &mut out[..packed_len(N)];
    for (r, value) in out.iter_mut().take(N).enumerate() {
        *value = if flip_bias && r >= 3 {
            -state.x[r]
        } else {
            state.x[r]
        };
    }
    let mut k = N;
    for r in 0..N {
        for c in 0..=r {
            let value = state.p[(r, c)];
            out[k] = if flip_bias && r >= 3 && c < 3 {
                -value
            } else {
                value
            };
            k += 1;
        }
    }
}

/// Packs `state` for the combination as `model` says ([`StepModel::packed_states`]): up
/// to 6 states as they are, a bank's as its angles and summed biases
/// ([`UkfState::summed`]), with the fast members' sums when it has fast members
/// ([`UkfState::grouped`]).
#[inline(always)]
pub fn pack_state<const N: usize>(
    state: &UkfState<N>,
    flip_bias: bool,
    model: &StepModel,
    out: &mut [f64],
) {
    match model.packed_states(N) {
        9 => pack_into(&state.grouped(&model.fast_members), flip_bias, out),
        6 if N > 6 => pack_into(&state.summed(), flip_bias, out),
        _ => pack_into(state, flip_bias, out),
    }
}

/// The two-filter combination of a bank's packed (angles, summed bias, fast sum) states
/// with the fast members' stationary prior removed: both passes start from it and the
/// data hold them only loosely between solutions, so the plain combination would count
/// it twice. The passes are combined as [`combine_packed`] does, then the prior
/// `N(0, V)` of the fast sums `f = H·x` is taken out (an update by a measurement of
/// variance −V, by Woodbury): `x' = x + P·Hᵀ·(V − H·P·Hᵀ)⁻¹·H·x`,
/// `P' = P + P·Hᵀ·(V − H·P·Hᵀ)⁻¹·H·P`. `None` when a matrix is not positive definite.
pub fn combine_removing_prior(
    x_f: &[f64],
    p_f: &[f64],
    x_b: &[f64],
    p_b: &[f64],
    prior_var: &[f64; 3],
) -> Option<(Vector3<f64>, Vector3<f64>)> {
    const M: usize = 9;
    let p_f_at = |r: usize, c: usize| p_f[lower_index(r.max(c), r.min(c))];
    // The combined P[c][c'] = P_F[c][c'] − W_c·W_c', x[c] = x_F[c] + W_c·L⁻¹·(x_B − x_F)
    // for the columns wanted: the angles and the fast sums.
    const WANTED: [usize; 6] = [0, 1, 2, 6, 7, 8];
    let (w, d) = whitened::<M, 6>(x_f, p_f, x_b, p_b, WANTED)?;
    let dot = |a: &[f64; M], b: &[f64; M]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
    let mut x = [0.0; 6];
    let mut p = Matrix6::<f64>::zeros();
    for i in 0..6 {
        x[i] = x_f[WANTED[i]] + dot(&w[i], &d);
        for j in 0..=i {
            let value = p_f_at(WANTED[i], WANTED[j]) - dot(&w[i], &w[j]);
            p[(i, j)] = value;
            p[(j, i)] = value;
        }
    }
    // The removal: with A the angles and F the fast sums, G = (V − P_FF)⁻¹,
    // x_A += P_AF·G·x_F, diag(P_AA) += diag(P_AF·G·P_FA).
    let p_ff: Matrix3<f64> = p.fixed_view::<3, 3>(3, 3).into_owned();
    let v = Matrix3::from_diagonal(&Vector3::new(prior_var[0], prior_var[1], prior_var[2]));
    let gap = (v - p_ff).cholesky()?;
    let p_af: Matrix3<f64> = p.fixed_view::<3, 3>(0, 3).into_owned();
    let shift = p_af * gap.solve(&Vector3::new(x[3], x[4], x[5]));
    let correction = p_af * gap.solve(&p_af.transpose());
    let mut angles = Vector3::new(x[0] + shift[0], x[1] + shift[1], x[2] + shift[2]);
    let variance = Vector3::new(
        p[(0, 0)] + correction[(0, 0)],
        p[(1, 1)] + correction[(1, 1)],
        p[(2, 2)] + correction[(2, 2)],
    );
    angles[ROLL] = wrap_pi(angles[ROLL]);
    angles[RA] = wrap_two_pi(angles[RA]);
    Some((angles, variance))
}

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
    // The lower triangles, in buffers of M² ≥ M(M+1)/2.
    let lower = |p: &SMatrix<f64, M, M>| {
        let mut packed = [[0.0; M]; M];
        let flat = packed.as_flattened_mut();
        for r in 0..M {
            for c in 0..=r {
                flat[lower_index(r, c)] = p[(r, c)];
            }
        }
        packed
    };
    let (lower_f, lower_b) = (lower(p_f), lower(p_b));
    combine_packed::<M>(
        x_f.as_slice(),
        lower_f.as_flattened(),
        x_b.as_slice(),
        lower_b.as_flattened(),
    )
}

/// [`combine`] of packed states: the means `x_*` (at least `M` long) and the lower
/// triangles `p_*` (at least `M(M+1)/2`; the first `M` states of a larger packed state
/// are its first entries). Compiled for AVX2 on a CPU that has it (the same bits,
/// [`super::step::wide_lanes`]).
#[inline]
pub fn combine_packed<const M: usize>(
    x_f: &[f64],
    p_f: &[f64],
    x_b: &[f64],
    p_b: &[f64],
) -> Option<(Vector3<f64>, Vector3<f64>)> {
    #[cfg(target_arch = "x86_64")]
    if super::step::wide_lanes() {
        // SAFETY: the CPU has AVX2 (checked by `wide_lanes`).
        return unsafe { combine_avx2::<M>(x_f, p_f, x_b, p_b) };
    }
    combine_portable::<M>(x_f, p_f, x_b, p_b)
}

/// [`combine_packed`] for the baseline target.
#[inline(never)]
pub fn combine_portable<const M: usize>(
    x_f: &[f64],
    p_f: &[f64],
    x_b: &[f64],
    p_b: &[f64],
) -> Option<(Vector3<f64>, Vector3<f64>)> {
    combine_body::<M>(x_f, p_f, x_b, p_b)
}

/// [`combine_packed`] compiled with AVX2 (no FMA: the same roundings).
///
/// # Safety
/// The CPU must have AVX2 ([`super::step::wide_lanes`]).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline(never)]
pub unsafe fn combine_avx2<const M: usize>(
    x_f: &[f64],
    p_f: &[f64],
    x_b: &[f64],
    p_b: &[f64],
) -> Option<(Vector3<f64>, Vector3<f64>)> {
    combine_body::<M>(x_f, p_f, x_b, p_b)
}

/// The two-filter combination's shared half, on packed states ([`pack_into`]): `S =
/// P_F + P_B` factored as `L·Lᵀ`, `W = L⁻¹·P_F` for the `columns` asked, and
/// `L⁻¹·(x_B − x_F)` with roll and ra wrapped. `None` when `S` is not positive definite.
#[inline(always)]
fn whitened<const M: usize, const K: usize>(
    x_f: &[f64],
    p_f: &[f64],
    x_b: &[f64],
    p_b: &[f64],
    columns: [usize; K],
) -> Option<([[f64; M]; K], [f64; M])> {
    let triangle = M * (M + 1) / 2;
    let (x_f, p_f, x_b, p_b) = (&x_f[..M], &p_f[..triangle], &x_b[..M], &p_b[..triangle]);
    let mut s = SMatrix::<f64, M, M>::zeros();
    for r in 0..M {
        for c in 0..=r {
            s[(r, c)] = p_f[lower_index(r, c)] + p_b[lower_index(r, c)];
        }
    }
    let mut l = SMatrix::<f64, M, M>::zeros();
    if !cholesky_lower_into(&s, &mut l) {
        return None;
    }
    // The solves share the reciprocals of L's diagonal.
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
    let mut w = [[0.0; M]; K];
    for (column, &c) in w.iter_mut().zip(&columns) {
        for (r, entry) in column.iter_mut().enumerate() {
            *entry = p_f[lower_index(r.max(c), r.min(c))];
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
    Some((w, d))
}

#[inline(always)]
fn combine_body<const M: usize>(
    x_f: &[f64],
    p_f: &[f64],
    x_b: &[f64],
    p_b: &[f64],
) -> Option<(Vector3<f64>, Vector3<f64>)> {
    // (P_F·S⁻¹·P_F)ₐₐ = |Wₐ|² for the angle columns.
    let (w, d) = whitened::<M, 3>(x_f, p_f, x_b, p_b, [0, 1, 2])?;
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
        variance[c] = p_f[lower_index(c, c)] - reduction;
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

    /// A random 6-state filter state (angles anywhere but near the poles, random
    /// correlations, σ's from converged to lost).
    fn random_state(rng: &mut crate::model::test_rng::TestRng) -> UkfState<6> {
        let mut x = SVector::<f64, 6>::zeros();
        x[0] = rng.range(-1.4, 1.4);
        x[1] = rng.range(-PI, PI);
        x[2] = rng.range(0.0, 2.0 * PI);
        let mut scale = [0.0; 6];
        for r in 0..6 {
            if r >= 3 {
                x[r] = rng.range(-1e-3, 1e-3);
            }
            scale[r] = rng.log_range(1e-9, 5e-3);
        }
        let a = SMatrix::<f64, 6, 6>::from_fn(|_, _| rng.range(-1.0, 1.0));
        let c = a * a.transpose() + SMatrix::<f64, 6, 6>::identity() * 0.05;
        let p = SMatrix::<f64, 6, 6>::from_fn(|i, j| {
            c[(i, j)] / (c[(i, i)] * c[(j, j)]).sqrt() * scale[i] * scale[j]
        });
        // Exactly symmetric, as the filter keeps it.
        UkfState {
            x,
            p: (p + p.transpose()) * 0.5,
        }
    }

    /// Packing with the bias flipped is packing the flipped state; the packed
    /// combination is the matrix one, and its AVX2 build gives the same bits.
    #[test]
    fn packed_states_and_both_builds_combine_to_the_same_bits() {
        let mut rng = crate::model::test_rng::TestRng(0xc0_4b17);
        let bits = |(x, v): (Vector3<f64>, Vector3<f64>)| {
            [x[0], x[1], x[2], v[0], v[1], v[2]].map(f64::to_bits)
        };
        for case in 0..3000 {
            let forward = random_state(&mut rng);
            let backward = random_state(&mut rng);
            let mut packed_f = [0.0; packed_len(6)];
            let mut packed_b = [0.0; packed_len(6)];
            let mut packed_flipped = [0.0; packed_len(6)];
            pack_into(&forward, false, &mut packed_f);
            pack_into(&backward, true, &mut packed_b);
            let flipped = backward.with_bias_flipped();
            pack_into(&flipped, false, &mut packed_flipped);
            assert_eq!(
                packed_b.map(f64::to_bits),
                packed_flipped.map(f64::to_bits),
                "case {case}"
            );
            let (x_f, p_f) = packed_f.split_at(6);
            let (x_b, p_b) = packed_b.split_at(6);
            let want =
                combine(&forward.x, &forward.p, &flipped.x, &flipped.p).expect("positive definite");
            let portable = combine_portable::<6>(x_f, p_f, x_b, p_b).expect("positive definite");
            assert_eq!(bits(portable), bits(want), "case {case}");
            let angles = combine(
                &forward.x.fixed_rows::<3>(0).into_owned(),
                &forward.p.fixed_view::<3, 3>(0, 0).into_owned(),
                &flipped.x.fixed_rows::<3>(0).into_owned(),
                &flipped.p.fixed_view::<3, 3>(0, 0).into_owned(),
            )
            .expect("positive definite");
            let portable_angles =
                combine_portable::<3>(x_f, p_f, x_b, p_b).expect("positive definite");
            assert_eq!(bits(portable_angles), bits(angles), "case {case}");
            #[cfg(target_arch = "x86_64")]
            if crate::filter::step::wide_lanes() {
                // SAFETY: the CPU has AVX2.
                let wide = unsafe { combine_avx2::<6>(x_f, p_f, x_b, p_b) }.expect("pd");
                assert_eq!(bits(wide), bits(portable), "case {case}");
                let wide = unsafe { combine_avx2::<3>(x_f, p_f, x_b, p_b) }.expect("pd");
                assert_eq!(bits(wide), bits(portable_angles), "case {case}");
            }
        }
    }
}
