//! Camera 1's alignment to camera 0 from the flight: `camera0_from_camera1` fitted to
//! camera 1's solutions against camera 0's attitude at the same instants (what
//! `calibrate --fit camera-alignment` does; the attitude comes from the filter run on
//! camera 0 alone, [`crate::pipeline::camera_alignment`](mod@crate::pipeline::camera_alignment)).
//!
//! **Model.** With `E0`, `E1` the two cameras' `equatorial_from_camera` and
//! `C = camera0_from_camera1 = Rz(r3)·Ry(r2)·Rx(r1)` (conventions §2), `E1 = E0·C`. Each
//! pair gives `M_i = E0_iᵀ·E1_i` from camera 0's estimate and camera 1's solution; with
//! the errors as right-perturbations in each camera's frame, `E0_i = E0·exp([n0]×)` and
//! `E1_i = E1·exp([n1]×)`, the residual `r_i = log(Cᵀ·M_i) ≈ n1 − Cᵀ·n0` has covariance
//! `Σ_i = Σ1_i + Cᵀ·Σ0_i·C`. The fit is Gauss–Newton on SO(3): `C ← C·exp([δ]×)` with
//! `δ = (Σ W_i)⁻¹·Σ W_i·r_i`, `W_i = Σ_i⁻¹`, until δ is below 1e-12 rad.
//!
//! **Outliers.** A pair is left out when `r_iᵀ·W_i·r_i` exceeds the gate (`gate_chi2`,
//! scaled up by the median's excess over χ²₃'s median while the start is far), so a
//! solution that failed (or a mismatched pair) does not pull the fit.
//!
//! **σ's.** `P = (Σ W_i)⁻¹` is the covariance of δ if the pairs' errors are independent
//! and their σ's right; the reported one is `P` times `max(1, χ²/dof)`, and the angles'
//! covariance is `J·P·Jᵀ` with `J = ∂[r1, r2, r3]/∂δ`. Camera 0's estimate at neighbouring
//! solutions shares the gyro drift between fixes, so the pairs are not quite independent:
//! the σ is a floor, which the tests check against the truth.

use nalgebra::{Matrix3, Rotation3, Vector3};
use serde::{Deserialize, Serialize};

use super::error::CalibError;
use super::first_guess::kabsch;
use super::params::rotation_angles_of;
use crate::model::attitude::Attitude;
use crate::model::kinematics::{exp_so3, log_so3};
use crate::model::sensor::camera0_from_camera1;
use crate::model::time::Timestamp;

/// The median of χ² with 3 degrees of freedom.
const CHI2_3_MEDIAN: f64 = 2.366;

/// Gauss–Newton iterations at most.
const MAX_ITERATIONS: usize = 50;

/// One instant seen by both: camera 0's attitude (an estimate) and camera 1's solution.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct AlignmentPair {
    /// Camera 1's mid-exposure time.
    pub t: Timestamp,
    /// Camera 0's attitude at `t`.
    pub camera0: Attitude,
    /// Its error covariance, a right-perturbation in camera 0's frame, rad².
    pub camera0_covariance: Matrix3<f64>,
    /// Camera 1's solution at `t`.
    pub camera1: Attitude,
    /// Its error covariance, a right-perturbation in camera 1's frame, rad².
    pub camera1_covariance: Matrix3<f64>,
}

/// The covariance, as a right-perturbation in the camera's own frame, of an attitude
/// whose errors are σ's of ra (ra itself), dec and roll: the sky errors are rotations
/// about the west (dec) and north (ra·cos dec) axes at the boresight, the roll error one
/// about the boresight (the star camera's model, `sim::star_camera`).
pub fn camera_frame_covariance(
    attitude: &Attitude,
    sigma_ra_rad: f64,
    sigma_dec_rad: f64,
    sigma_roll_rad: f64,
) -> Matrix3<f64> {
    let (s_ra, c_ra) = attitude.ra_rad.sin_cos();
    let (s_dec, c_dec) = attitude.dec_rad.sin_cos();
    let west = Vector3::new(s_ra, -c_ra, 0.0);
    let north = Vector3::new(-c_ra * s_dec, -s_ra * s_dec, c_dec);
    let boresight = Vector3::new(c_ra * c_dec, s_ra * c_dec, s_dec);
    let sigma_xdec = sigma_ra_rad * c_dec;
    let equatorial = west * west.transpose() * sigma_dec_rad.powi(2)
        + north * north.transpose() * sigma_xdec.powi(2)
        + boresight * boresight.transpose() * sigma_roll_rad.powi(2);
    let camera_from_equatorial = attitude.equatorial_from_camera().inverse();
    let m = camera_from_equatorial.matrix();
    m * equatorial * m.transpose()
}

/// The settings of the fit.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct AlignmentSettings {
    /// A pair is left out when its `rᵀ·W·r` exceeds this (χ² with 3 degrees of freedom;
    /// 30 is ~5σ). Default 30.
    pub gate_chi2: f64,
}

impl Default for AlignmentSettings {
    fn default() -> Self {
        Self { gate_chi2: 30.0 }
    }
}

/// What the fit found.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AlignmentFit {
    /// The fitted `[r1, r2, r3]` of camera 1 relative to camera 0, rad.
    pub alignment_rad: [f64; 3],
    /// Their 1σ, rad (formal σ times `max(1, √(χ²/dof))`).
    pub alignment_sigma_rad: [f64; 3],
    /// The correlations of the three angles.
    pub correlation: [[f64; 3]; 3],
    /// Where the fit started (the given alignment, or the pairs' chordal mean).
    pub start_rad: [f64; 3],
    /// Pairs used.
    pub pairs: usize,
    /// Pairs left out by the gate.
    pub rejected: usize,
    /// `Σ rᵀ·W·r` over the pairs used, and its degrees of freedom `3·pairs − 3`.
    pub chi2: f64,
    pub dof: usize,
    /// RMS of the residuals about camera 1's x, y (boresight: roll) and z axes, rad.
    pub residual_rms_rad: [f64; 3],
    /// Gauss–Newton iterations.
    pub iterations: usize,
}

/// Fits `camera0_from_camera1` to the pairs (module docs), from `start_rad` or, with
/// `None`, from the chordal mean of the pairs' `M_i`.
pub fn fit_alignment(
    pairs: &[AlignmentPair],
    start_rad: Option<[f64; 3]>,
    settings: &AlignmentSettings,
) -> Result<AlignmentFit, CalibError> {
    if pairs.len() < 2 {
        return Err(CalibError::TooFewPairs {
            pairs: pairs.len(),
            needed: 2,
        });
    }
    let measured: Vec<Rotation3<f64>> = pairs
        .iter()
        .map(|p| p.camera0.equatorial_from_camera().inverse() * p.camera1.equatorial_from_camera())
        .collect();
    let mut c = match start_rad {
        Some(angles) => camera0_from_camera1(angles),
        None => {
            let sum: Matrix3<f64> = measured.iter().map(|m| *m.matrix()).sum();
            kabsch(&sum)
        }
    };
    let start = rotation_angles_of(c.matrix());
    let mut kept = vec![true; pairs.len()];
    let mut iterations = 0;
    let information = loop {
        iterations += 1;
        let residuals: Vec<(Vector3<f64>, Matrix3<f64>)> = pairs
            .iter()
            .zip(&measured)
            .map(|(p, m)| {
                let r = log_so3(&(c.inverse() * m));
                let cm = c.matrix();
                let sigma = p.camera1_covariance + cm.transpose() * p.camera0_covariance * cm;
                let w = sigma.try_inverse().unwrap_or_else(Matrix3::zeros);
                (r, w)
            })
            .collect();
        let mut d2: Vec<f64> = residuals
            .iter()
            .map(|(r, w)| (r.transpose() * w * r)[0])
            .collect();
        let gate = {
            let mut sorted = d2.clone();
            sorted.sort_by(f64::total_cmp);
            let median = sorted[sorted.len() / 2];
            settings.gate_chi2 * (median / CHI2_3_MEDIAN).max(1.0)
        };
        let now_kept: Vec<bool> = d2.iter_mut().map(|d| *d <= gate).collect();
        let mut information = Matrix3::zeros();
        let mut gradient = Vector3::zeros();
        for ((r, w), &keep) in residuals.iter().zip(&now_kept) {
            if keep {
                information += w;
                gradient += w * r;
            }
        }
        let used = now_kept.iter().filter(|&&k| k).count();
        let Some(covariance) = information.try_inverse().filter(|_| used >= 2) else {
            return Err(CalibError::TooFewPairs {
                pairs: used,
                needed: 2,
            });
        };
        let delta = covariance * gradient;
        c *= exp_so3(&delta);
        let settled = delta.norm() < 1e-12 && now_kept == kept;
        kept = now_kept;
        if settled || iterations >= MAX_ITERATIONS {
            break information;
        }
    };
    // The statistics at the final C.
    let mut chi2 = 0.0;
    let mut squares = Vector3::zeros();
    let mut used = 0usize;
    for ((p, m), &keep) in pairs.iter().zip(&measured).zip(&kept) {
        if !keep {
            continue;
        }
        let r = log_so3(&(c.inverse() * m));
        let cm = c.matrix();
        let sigma = p.camera1_covariance + cm.transpose() * p.camera0_covariance * cm;
        if let Some(w) = sigma.try_inverse() {
            chi2 += (r.transpose() * w * r)[0];
        }
        squares += r.component_mul(&r);
        used += 1;
    }
    let dof = (3 * used).saturating_sub(3).max(1);
    let scale = (chi2 / dof as f64).max(1.0);
    let covariance_delta = information.try_inverse().unwrap_or_else(Matrix3::zeros) * scale;
    let jacobian = angles_per_delta(&c);
    let covariance = jacobian * covariance_delta * jacobian.transpose();
    let sigma = [0, 1, 2].map(|i| covariance[(i, i)].max(0.0).sqrt());
    let correlation = [0, 1, 2].map(|i| {
        [0, 1, 2].map(|j| {
            let s = sigma[i] * sigma[j];
            if s > 0.0 {
                covariance[(i, j)] / s
            } else {
                f64::from(u8::from(i == j))
            }
        })
    });
    Ok(AlignmentFit {
        alignment_rad: rotation_angles_of(c.matrix()),
        alignment_sigma_rad: sigma,
        correlation,
        start_rad: start,
        pairs: used,
        rejected: pairs.len() - used,
        chi2,
        dof,
        residual_rms_rad: [0, 1, 2].map(|i| (squares[i] / used.max(1) as f64).sqrt()),
        iterations,
    })
}

/// `∂[r1, r2, r3]/∂δ` at `C`, for `C·exp([δ]×)`, by central differences.
fn angles_per_delta(c: &Rotation3<f64>) -> Matrix3<f64> {
    let h = 1e-6;
    let mut j = Matrix3::zeros();
    for axis in 0..3 {
        let mut step = Vector3::zeros();
        step[axis] = h;
        let plus = rotation_angles_of((c * exp_so3(&step)).matrix());
        let minus = rotation_angles_of((c * exp_so3(&-step)).matrix());
        for i in 0..3 {
            j[(i, axis)] = (plus[i] - minus[i]) / (2.0 * h);
        }
    }
    j
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::test_rng::TestRng;
    use crate::model::units::{arcsec_to_rad, deg_to_rad, rad_to_arcsec};

    /// Pairs over the sky with camera 1 at `truth` from camera 0, camera 0's error
    /// `sigma0` and camera 1's `sigma1` (″, sky; roll 10× worse), every `outlier_every`-th
    /// pair a gross outlier.
    fn pairs(
        truth: [f64; 3],
        n: usize,
        outlier_every: usize,
        rng: &mut TestRng,
    ) -> Vec<AlignmentPair> {
        let c = camera0_from_camera1(truth);
        let (sigma0, sigma1) = (arcsec_to_rad(3.0), arcsec_to_rad(2.0));
        (0..n)
            .map(|i| {
                let truth0 = Attitude::new(
                    rng.range(0.0, std::f64::consts::TAU),
                    rng.range(-1.2, 1.2),
                    rng.range(-3.1, 3.1),
                );
                let truth1 =
                    Attitude::from_equatorial_from_camera(&(truth0.equatorial_from_camera() * c));
                let cov0 = camera_frame_covariance(
                    &truth0,
                    sigma0 / truth0.dec_rad.cos(),
                    sigma0,
                    10.0 * sigma0,
                );
                let cov1 = camera_frame_covariance(
                    &truth1,
                    sigma1 / truth1.dec_rad.cos(),
                    sigma1,
                    10.0 * sigma1,
                );
                let draw = |cov: &Matrix3<f64>, rng: &mut TestRng| {
                    let l = cov.cholesky().expect("positive").l();
                    l * Vector3::new(rng.normal(), rng.normal(), rng.normal())
                };
                let mut n1 = draw(&cov1, rng);
                if outlier_every > 0 && i % outlier_every == 0 {
                    n1 += Vector3::new(0.0, 0.0, deg_to_rad(0.5));
                }
                let n0 = draw(&cov0, rng);
                let e0 = truth0.equatorial_from_camera() * exp_so3(&n0);
                let e1 = truth1.equatorial_from_camera() * exp_so3(&n1);
                AlignmentPair {
                    t: Timestamp::from_nanos(i as u64 * 1_000_000_000),
                    camera0: Attitude::from_equatorial_from_camera(&e0),
                    camera0_covariance: cov0,
                    camera1: Attitude::from_equatorial_from_camera(&e1),
                    camera1_covariance: cov1,
                }
            })
            .collect()
    }

    #[test]
    fn covariance_of_a_camera_at_roll_zero_is_diagonal_in_its_axes() {
        // At roll 0, +x is west and +z north: dec about x, ra·cos dec about z, roll about y.
        let a = Attitude::new(1.0, 0.5, 0.0);
        let cov = camera_frame_covariance(&a, 2.0 / 0.5f64.cos(), 1.0, 3.0);
        approx::assert_relative_eq!(
            cov,
            Matrix3::from_diagonal(&Vector3::new(1.0, 9.0, 4.0)),
            epsilon = 1e-12
        );
    }

    #[test]
    fn finds_the_alignment_within_its_sigma_through_outliers() {
        let truth = [deg_to_rad(0.8), deg_to_rad(-1.3), deg_to_rad(0.4)];
        let mut rng = TestRng(7);
        let data = pairs(truth, 2000, 50, &mut rng);
        let given = [0, 1, 2].map(|i| truth[i] + arcsec_to_rad(10.0));
        for start in [Some(given), None] {
            let fit = fit_alignment(&data, start, &AlignmentSettings::default()).expect("fit");
            assert_eq!(fit.rejected, 40, "{fit:?}");
            for (i, &t) in truth.iter().enumerate() {
                let error = fit.alignment_rad[i] - t;
                let sigma = fit.alignment_sigma_rad[i];
                assert!(
                    error.abs() < 4.0 * sigma,
                    "angle {i}: {}″ against σ {}″",
                    rad_to_arcsec(error),
                    rad_to_arcsec(sigma)
                );
                assert!(sigma < arcsec_to_rad(2.0), "σ {}″", rad_to_arcsec(sigma));
            }
            let reduced = fit.chi2 / fit.dof as f64;
            assert!((0.9..1.1).contains(&reduced), "χ²/dof {reduced}");
        }
    }

    #[test]
    fn sigma_scales_with_the_pairs() {
        let truth = [0.01, 0.02, -0.015];
        let mut rng = TestRng(3);
        let few = fit_alignment(
            &pairs(truth, 100, 0, &mut rng),
            None,
            &AlignmentSettings::default(),
        )
        .expect("fit");
        let many = fit_alignment(
            &pairs(truth, 1600, 0, &mut rng),
            None,
            &AlignmentSettings::default(),
        )
        .expect("fit");
        for i in 0..3 {
            let ratio = few.alignment_sigma_rad[i] / many.alignment_sigma_rad[i];
            assert!(
                (3.0..5.5).contains(&ratio),
                "angle {i}: σ ratio {ratio} (√16 = 4)"
            );
        }
    }

    #[test]
    fn refuses_too_few_pairs() {
        let mut rng = TestRng(1);
        let one = pairs([0.0; 3], 1, 0, &mut rng);
        assert!(matches!(
            fit_alignment(&one, None, &AlignmentSettings::default()),
            Err(CalibError::TooFewPairs { pairs: 1, .. })
        ));
    }
}
