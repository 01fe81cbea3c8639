//! The closed-form first guess of the box rotation R: Wahba's problem on the rotations
//! between consecutive star-camera solutions against the gyro rotations integrated over
//! the same intervals.
//!
//! Between solutions i and i+1 the camera turns by `ΔA_i = A_iᵀ·A_{i+1}` (camera frame of
//! i). Integrating the box-frame rates `ĝ = O·diag(1/k)·g̃ − β` (g̃ lag-corrected, β the box
//! frame bias) gives `ΔG_i = Π exp([ĝ·dt]×)`, and with `ω_C = R·ĝ` exactly
//! `ΔA_i = R·ΔG_i·Rᵀ`, so the rotation vectors obey `a_i = R·b_i`. The bias enters as
//! `b_i(β) ≈ b_i(0) + B_i·β`, `B_i` by differences of integrations with β along each axis,
//! with one β per block of `bias_block_s`. R and the β's are fitted jointly, with priors on
//! both ([`fit_rotation`]): with motion about nearly one axis `u` the rotation about `u` is
//! not seen and stays where the prior puts it, and where the biases could mimic a rotation
//! (little net turn between solutions) the prior holds it too. The guess is good to the
//! misalignments' size (~0.5°) — far inside Gauss–Newton's reach, where from zero a 10°
//! rotation leaves residuals of degrees.

use std::collections::BTreeMap;

use nalgebra::{DMatrix, DVector, Matrix3, Rotation3, UnitQuaternion, Vector3};

use super::sensitivity::Run;
use crate::filter::pass::{lagged_reading, seconds_between};
use crate::filter::{GyroSample, StarCameraSolution};
use crate::model::kinematics::{exp_so3, log_so3, skew};

/// The step for the bias differences, rad/s (a secant over the biases that occur).
const BIAS_STEP_RAD_S: f64 = 1e-5;
/// Pairs turning more than this (rad, ~170°) are left out: their rotation vector is
/// ambiguous near π.
const MAX_PAIR_ANGLE_RAD: f64 = 2.967;

/// One interval between consecutive solutions.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct RotationPair {
    /// Start of the interval.
    pub t_start: crate::model::time::Timestamp,
    /// `a`: the star cameras' rotation vector, camera frame.
    pub camera_rad: Vector3<f64>,
    /// `b(0)`: the integrated box-frame rotation vector with no bias.
    pub box_rad: Vector3<f64>,
    /// `B = ∂b/∂β`.
    pub box_per_bias: Matrix3<f64>,
}

/// The guess.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct FirstGuess {
    /// `[r1, r2, r3]`, rad.
    pub rotation_rad: [f64; 3],
    /// Intervals used.
    pub pairs: usize,
    /// RMS of `|a − R·b|` over them, rad.
    pub residual_rms_rad: f64,
}

/// The rotation pairs of every run: gyro integrated with `box_from_gyro_scaled`
/// (`O·diag(1/k)`) and the lag, steps split at the solutions as the filter splits them.
pub fn rotation_pairs(
    gyro: &[GyroSample],
    fixes: &[StarCameraSolution],
    runs: &[Run],
    box_from_gyro_scaled: &Matrix3<f64>,
    lag_ns: i64,
) -> Vec<RotationPair> {
    let mut pairs = Vec::new();
    for run in runs {
        let mut acc = Accumulator::new();
        let mut previous: Option<usize> = None;
        let mut next = run.fixes.start;
        let mut close = |index: usize, acc: &mut Accumulator, previous: &mut Option<usize>| {
            if let Some(p) = *previous {
                let relative = fixes[p].attitude.equatorial_from_camera().inverse()
                    * fixes[index].attitude.equatorial_from_camera();
                let camera_rad = log_so3(&relative);
                let (box_rad, box_per_bias) = acc.rotation_vectors();
                if camera_rad.norm() < MAX_PAIR_ANGLE_RAD && box_rad.norm() < MAX_PAIR_ANGLE_RAD {
                    pairs.push(RotationPair {
                        t_start: fixes[p].t,
                        camera_rad,
                        box_rad,
                        box_per_bias,
                    });
                }
            }
            *previous = Some(index);
            *acc = Accumulator::new();
        };
        for k in run.samples.clone() {
            let t_k = gyro[k].t;
            while next < run.fixes.end && fixes[next].t <= t_k {
                close(next, &mut acc, &mut previous);
                next += 1;
            }
            if k + 1 >= run.samples.end {
                break;
            }
            let t_next = gyro[k + 1].t;
            let rate = box_from_gyro_scaled * lagged_reading(gyro, k, lag_ns);
            let mut t_now = t_k;
            while next < run.fixes.end && fixes[next].t < t_next {
                let t_fix = fixes[next].t;
                acc.step(&rate, seconds_between(t_now, t_fix));
                close(next, &mut acc, &mut previous);
                t_now = t_fix;
                next += 1;
            }
            acc.step(&rate, seconds_between(t_now, t_next));
        }
    }
    pairs
}

/// The integrated rotation with no bias and with a bias step along each axis.
struct Accumulator {
    rotations: [UnitQuaternion<f64>; 4],
}

impl Accumulator {
    fn new() -> Self {
        Self {
            rotations: [UnitQuaternion::identity(); 4],
        }
    }

    #[inline]
    fn step(&mut self, rate_rad_s: &Vector3<f64>, dt_s: f64) {
        if dt_s <= 0.0 {
            return;
        }
        for (j, q) in self.rotations.iter_mut().enumerate() {
            let mut rate = *rate_rad_s;
            if j > 0 {
                rate[j - 1] -= BIAS_STEP_RAD_S;
            }
            *q *= UnitQuaternion::from_scaled_axis(rate * dt_s);
        }
    }

    fn rotation_vectors(&self) -> (Vector3<f64>, Matrix3<f64>) {
        let log = |q: &UnitQuaternion<f64>| log_so3(&q.to_rotation_matrix());
        let base = log(&self.rotations[0]);
        let mut per_bias = Matrix3::zeros();
        for j in 0..3 {
            per_bias.set_column(j, &((log(&self.rotations[j + 1]) - base) / BIAS_STEP_RAD_S));
        }
        (base, per_bias)
    }
}

/// Kabsch: the rotation maximising `tr(Rᵀ·H)`, `H = Σ a·bᵀ` (so that `a ≈ R·b`).
pub fn kabsch(h: &Matrix3<f64>) -> Rotation3<f64> {
    let svd = h.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Rotation3::identity();
    };
    let mut d = Matrix3::identity();
    if (u * v_t).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    Rotation3::from_matrix_unchecked(u * d * v_t)
}

/// Fits R and a bias per block of `bias_block_s` to the pairs, jointly (module docs):
/// Gauss–Newton on `a_i − exp([ε]×)·R·(b_i + B_i·β_k)` over the rotation increment ε and
/// every block's β, with the priors N(0, `rotation_prior_sigma_rad`) on the rotation
/// `R·prior_centreᵀ` (the given mount, which may be 90° or 180°; the search starts there) and
/// N(0, `bias_prior_sigma_rad_s`) on each β, the pairs weighted by the misfit they show
/// (σ² per component from the previous round, floored at `floor_rad`²). Solved jointly,
/// a rotation that a change of the biases could mimic — little net rotation between
/// solutions, motion about one axis — is not believed: the guess then stays near the
/// prior's centre. `None` with no pairs.
pub fn fit_rotation(
    pairs: &[RotationPair],
    prior_centre: &Rotation3<f64>,
    bias_block_s: f64,
    rotation_prior_sigma_rad: f64,
    bias_prior_sigma_rad_s: f64,
    floor_rad: f64,
) -> Option<(Rotation3<f64>, f64)> {
    let first = pairs.first()?;
    let mut blocks: BTreeMap<u64, usize> = BTreeMap::new();
    let block_of: Vec<usize> = pairs
        .iter()
        .map(|p| {
            let key = (p.t_start.seconds_since(first.t_start) / bias_block_s.max(1.0)) as u64;
            let next = blocks.len();
            *blocks.entry(key).or_insert(next)
        })
        .collect();
    let n = 3 + 3 * blocks.len();
    let mut rotation = *prior_centre;
    let centre_inverse = prior_centre.inverse();
    let mut beta = DVector::<f64>::zeros(n - 3);
    let misfit = |rotation: &Rotation3<f64>, beta: &DVector<f64>, i: usize| {
        let p = &pairs[i];
        let b = beta.fixed_rows::<3>(3 * block_of[i]).into_owned();
        p.camera_rad - rotation * (p.box_rad + p.box_per_bias * b)
    };
    let mean_misfit2 = |rotation: &Rotation3<f64>, beta: &DVector<f64>| {
        (0..pairs.len())
            .map(|i| misfit(rotation, beta, i).norm_squared())
            .sum::<f64>()
            / pairs.len() as f64
    };
    let floor2 = floor_rad * floor_rad;
    let mut noise2 = floor2.max(1e-6);
    for _ in 0..12 {
        let mut normal = DMatrix::<f64>::zeros(n, n);
        let mut gradient = DVector::<f64>::zeros(n);
        for (i, p) in pairs.iter().enumerate() {
            let k = 3 + 3 * block_of[i];
            let b = beta.fixed_rows::<3>(k - 3).into_owned();
            let turned = rotation * (p.box_rad + p.box_per_bias * b);
            let r = p.camera_rad - turned;
            // ∂r/∂ε = [R·b]×, ∂r/∂β = −R·B.
            let mut j = DMatrix::<f64>::zeros(3, n);
            j.view_mut((0, 0), (3, 3)).copy_from(&skew(&turned));
            j.view_mut((0, k), (3, 3))
                .copy_from(&(-(rotation.matrix() * p.box_per_bias)));
            normal += j.transpose() * &j / noise2;
            gradient += j.transpose() * r / noise2;
        }
        // Priors: on the rotation (log(R·R₀ᵀ) + ε)/σ_r, on each β/σ_b.
        let log_r = log_so3(&(rotation * centre_inverse));
        for a in 0..3 {
            let w = 1.0 / (rotation_prior_sigma_rad * rotation_prior_sigma_rad);
            normal[(a, a)] += w;
            gradient[a] += w * log_r[a];
        }
        for c in 3..n {
            let w = 1.0 / (bias_prior_sigma_rad_s * bias_prior_sigma_rad_s);
            normal[(c, c)] += w;
            gradient[c] += w * beta[c - 3];
        }
        // Gauss–Newton: (JᵀJ/σ² + P)·δ = −(Jᵀr/σ² + P·x), r = a − R·b, x the prior residual.
        let Some(chol) = normal.cholesky() else {
            break;
        };
        let step = chol.solve(&(-gradient));
        rotation = exp_so3(&Vector3::new(step[0], step[1], step[2])) * rotation;
        for c in 3..n {
            beta[c - 3] += step[c];
        }
        noise2 = (mean_misfit2(&rotation, &beta) / 3.0).max(floor2);
        if step.rows(0, 3).amax() < 1e-10 {
            break;
        }
    }
    Some((rotation, mean_misfit2(&rotation, &beta).sqrt()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::attitude::Attitude;
    use crate::model::kinematics::exp_so3;
    use crate::model::time::Timestamp;

    #[test]
    fn kabsch_recovers_a_rotation() {
        let truth = Rotation3::from_euler_angles(0.2, -0.1, 0.3);
        let vectors = [
            Vector3::new(1.0, 0.0, 0.2),
            Vector3::new(0.0, 1.0, -0.5),
            Vector3::new(0.3, 0.3, 1.0),
        ];
        let mut h = Matrix3::zeros();
        for b in vectors {
            h += (truth * b) * b.transpose();
        }
        let found = kabsch(&h);
        assert!((found.matrix() - truth.matrix()).amax() < 1e-12);
    }

    /// A box turned by R reads `Rᵀ·ω_C`; the pairs of a tumble give R back, bias and all.
    #[test]
    fn pairs_of_a_tumble_give_the_rotation_back() {
        let r = Rotation3::from_euler_angles(0.15, -0.2, 0.1);
        let bias = Vector3::new(5e-5, -8e-5, 3e-5);
        let dt_ns = 10_000_000u64;
        let mut attitude = Attitude::new(1.0, -0.5, 0.2).equatorial_from_camera();
        let mut gyro = Vec::new();
        let mut fixes = Vec::new();
        for k in 0..40_000u64 {
            let t = Timestamp(1_000_000_000_000 + k * dt_ns);
            let time_s = k as f64 * 0.01;
            let omega = Vector3::new(
                0.02 * (0.05 * time_s).sin(),
                0.03 * (0.031 * time_s).cos(),
                0.025 * (0.023 * time_s + 1.0).sin(),
            );
            if k % 2000 == 0 {
                fixes.push(StarCameraSolution {
                    t,
                    publish_time: t,
                    camera: 0,
                    attitude: Attitude::from_equatorial_from_camera(&attitude),
                    sigma_ra_rad: 1e-5,
                    sigma_dec_rad: 1e-5,
                    sigma_roll_rad: 1e-4,
                });
            }
            gyro.push(GyroSample {
                t,
                rate_rad_s: r.inverse() * omega + bias,
            });
            attitude *= exp_so3(&(omega * 0.01));
        }
        let runs = vec![Run {
            samples: 0..gyro.len(),
            fixes: 0..fixes.len(),
        }];
        let pairs = rotation_pairs(&gyro, &fixes, &runs, &Matrix3::identity(), 0);
        assert_eq!(pairs.len(), fixes.len() - 1);
        let (found, rms) =
            fit_rotation(&pairs, &Rotation3::identity(), 1e9, 0.17, 1.5e-4, 1e-9).expect("pairs");
        let error = (found.inverse() * r).angle();
        assert!(error < 1e-5, "rotation off by {error:e} rad (rms {rms:e})");
    }
}
