//! Two gyro boxes in one reconstruction (issue #19): both boxes' readings, each through
//! its own geometry, gains and lag into the camera frame, combined by their noise into
//! one stream the filter reads as a single virtual box.
//!
//! **The formulation.** Box X reads, in the camera frame after its own calibration,
//! `ρ_X = ω + β_X + ν_X` (β its bias, ν its white noise, of density `N_X =
//! C_X·diag(d_X²)·C_Xᵀ` with `C_X = R·O·diag(1/k)`). Given the biases, the best body rate
//! is the noise-weighted mean
//!
//! ```text
//! ω̂ = W_A·(ρ_A − β_A) + W_B·(ρ_B − β_B),   W_X = N_f·N_X⁻¹,   N_f = (N_A⁻¹ + N_B⁻¹)⁻¹,
//! ```
//!
//! whose noise has density `N_f` (half one box's for two equal boxes: the appendix-A
//! floor falls by √2). What the joint data hold beyond it is the difference `ρ_A − ρ_B =
//! β_A − β_B + ν_A − ν_B`, whose noise is independent of ω̂'s (`W_A·N_A − W_B·N_B = 0`).
//! It informs the attitude only through the correlation of the bias difference with the
//! combined bias `β_c = W_A·β_A + W_B·β_B`, `W_A·Q_A − W_B·Q_B` for bias processes of
//! spectra `Q_X`; that is zero when each box's bias spectrum is its white level times
//! one common shape (`Q_X = c(f)·N_X`: eq. 2's power law with the two boxes' knee and
//! slope the same, or random walks in the ratio of the white levels). Then the filter
//! of ω̂ with the combined bias `β_c` as its bias state is the joint filter of the
//! attitude and both biases, exactly (in the filter's linear-Gaussian bias model); the
//! bias difference is left out of the state because the attitude does not depend on it.
//! When the boxes' bias shapes differ, [`Fusion::new`] combines their processes into
//! `β_c`'s (each member's variance `Σ W_X·Q_X·W_Xᵀ`), and the information the difference
//! would add is not used: the fusion is then a good filter, not the optimal one.
//!
//! **The virtual box.** The filter reads `g_v = S⁻¹·ω̂` with `S·Sᵀ·d_v² = N_f` (`S` the
//! Cholesky factor over `d_v`, the RMS of `N_f`'s diagonal; `S` is close to the identity
//! for boxes near orthogonal), camera_from_gyro_scaled `S`, white density `d_v` per
//! virtual gyro, and bias `b_v = S⁻¹·β_c`; its bias estimate in the camera frame is
//! `S·b_v` ([`Fusion::camera_bias`]).
//!
//! **Sample times.** The fused stream is at box A's sample times, with A's readout lag:
//! the reading logged at `t_k` describes the step from `t_k − lag_A`. Box B's reading for
//! that step is B's readings interpolated linearly in B's log time at `t_k − lag_A +
//! lag_B` (the filter's own rule for a lagged box, `pass::lagged_reading`). So
//! the boxes' clocks need not agree in phase or rate, only share the time base. Where B
//! has no reading on both sides within [`MAX_INTERPOLATION_SPAN_S`] (a gap of B, or the
//! ends), the sample is A's alone, corrected by the local bias difference (the mean of
//! `ρ_A − ρ_B` over the fused samples within [`BIAS_DIFFERENCE_SPAN_S`] each side), so
//! that the bias the filter tracks does not jump; such a sample's noise is A's, which the
//! model (fused noise) understates, and they are counted ([`FusedStream::one_box`]).

use nalgebra::{Matrix3, Vector3};

use super::error::FilterError;
use super::inputs::{BiasBank, BiasModel, GyroModel, validate_model};
use crate::model::sensor::GyroSample;
use crate::model::time::Timestamp;

/// Two readings of box B further apart than this are a gap: the fused sample between
/// them is box A's alone, s.
pub const MAX_INTERPOLATION_SPAN_S: f64 = 0.05;
/// The span each side of a one-box sample over which the boxes' bias difference is
/// averaged, s.
pub const BIAS_DIFFERENCE_SPAN_S: f64 = 10.0;

/// How two boxes combine into the virtual box the filter reads.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Fusion {
    /// Box A's model.
    pub a: GyroModel,
    /// Box B's model.
    pub b: GyroModel,
    /// `W_A`, the weight of A's camera-frame rate (`W_A + W_B = I`).
    pub weight_a: Matrix3<f64>,
    /// `W_B`.
    pub weight_b: Matrix3<f64>,
    /// `N_f`, the fused rate's white-noise density in the camera frame, rad²/s.
    pub fused_noise_density: Matrix3<f64>,
    /// `S`: camera-frame rate of a virtual reading.
    pub camera_from_virtual: Matrix3<f64>,
    /// `S⁻¹`.
    pub virtual_from_camera: Matrix3<f64>,
    /// The virtual box the filter runs with.
    pub model: GyroModel,
}

impl Fusion {
    /// The fusion of boxes A and B. Refuses a model the filter would refuse, a box whose
    /// noise density is singular (a white level of 0: weight it by nothing else), and two
    /// bias models of different kinds or bank corners (one bias state cannot hold them).
    pub fn new(a: &GyroModel, b: &GyroModel) -> Result<Fusion, FilterError> {
        validate_model(a)?;
        validate_model(b)?;
        let density = |m: &GyroModel| {
            let d2 = m
                .white_noise_rad_s_per_sqrt_hz
                .component_mul(&m.white_noise_rad_s_per_sqrt_hz);
            m.camera_from_gyro_scaled
                * Matrix3::from_diagonal(&d2)
                * m.camera_from_gyro_scaled.transpose()
        };
        let invalid = |field: &'static str, reason: &str| FilterError::InvalidSetting {
            what: "gyro boxes",
            field,
            reason: reason.to_owned(),
        };
        let (na, nb) = (density(a), density(b));
        let info_a = na
            .try_inverse()
            .ok_or_else(|| invalid("A.white_noise_rad_s_per_sqrt_hz", "box A's noise density is singular: two boxes are weighted by their white noise, which must be > 0"))?;
        let info_b = nb
            .try_inverse()
            .ok_or_else(|| invalid("B.white_noise_rad_s_per_sqrt_hz", "box B's noise density is singular: two boxes are weighted by their white noise, which must be > 0"))?;
        let fused = (info_a + info_b).try_inverse().ok_or_else(|| {
            invalid(
                "white_noise_rad_s_per_sqrt_hz",
                "the combined noise density is singular",
            )
        })?;
        let fused = (fused + fused.transpose()) * 0.5;
        let weight_a = fused * info_a;
        let weight_b = fused * info_b;
        let d_v = (fused.trace() / 3.0).sqrt();
        let chol = nalgebra::Cholesky::new(fused / (d_v * d_v)).ok_or_else(|| {
            invalid(
                "white_noise_rad_s_per_sqrt_hz",
                "the combined noise density is not positive definite",
            )
        })?;
        let camera_from_virtual = chol.l();
        let virtual_from_camera = camera_from_virtual.try_inverse().ok_or_else(|| {
            invalid(
                "white_noise_rad_s_per_sqrt_hz",
                "the combined noise density is singular",
            )
        })?;
        let mut fusion = Fusion {
            a: *a,
            b: *b,
            weight_a,
            weight_b,
            fused_noise_density: fused,
            camera_from_virtual,
            virtual_from_camera,
            model: GyroModel {
                camera_from_gyro_scaled: camera_from_virtual,
                readout_lag_s: a.readout_lag_s,
                white_noise_rad_s_per_sqrt_hz: Vector3::repeat(d_v),
                bias_model: BiasModel::None,
            },
        };
        fusion.model.bias_model = fusion.combined_bias(&a.bias_model, &b.bias_model)?;
        Ok(fusion)
    }

    /// Per virtual gyro, the variance of the combined bias for per-gyro variances
    /// `var_a`, `var_b` of the boxes' own gyros: the diagonal of `S⁻¹·(Σ W_X·C_X·diag(v_X)·
    /// C_Xᵀ·W_Xᵀ)·S⁻ᵀ` (isotropic when the boxes' bias processes follow their white
    /// levels, the module's exact case).
    pub fn combined_variance(&self, var_a: [f64; 3], var_b: [f64; 3]) -> [f64; 3] {
        let part = |w: &Matrix3<f64>, m: &GyroModel, v: [f64; 3]| {
            let c = w * m.camera_from_gyro_scaled;
            c * Matrix3::from_diagonal(&Vector3::from(v)) * c.transpose()
        };
        let camera = part(&self.weight_a, &self.a, var_a) + part(&self.weight_b, &self.b, var_b);
        let v = self.virtual_from_camera * camera * self.virtual_from_camera.transpose();
        [v[(0, 0)], v[(1, 1)], v[(2, 2)]]
    }

    fn combined_bias(&self, a: &BiasModel, b: &BiasModel) -> Result<BiasModel, FilterError> {
        let mismatch = |reason: String| FilterError::InvalidSetting {
            what: "gyro boxes",
            field: "bias_model",
            reason,
        };
        match (a, b) {
            (BiasModel::None, BiasModel::None) => Ok(BiasModel::None),
            (
                BiasModel::RandomWalk {
                    sigma_rad_s_per_sqrt_s: sa,
                },
                BiasModel::RandomWalk {
                    sigma_rad_s_per_sqrt_s: sb,
                },
            ) => {
                let v = self.combined_variance([sa * sa; 3], [sb * sb; 3]);
                // One σ for the three: the largest (a random walk's σ is one number).
                Ok(BiasModel::RandomWalk {
                    sigma_rad_s_per_sqrt_s: v.iter().copied().fold(0.0, f64::max).sqrt(),
                })
            }
            (BiasModel::Bank(ba), BiasModel::Bank(bb)) => {
                if ba.members != bb.members
                    || ba.rate_per_s[..ba.members] != bb.rate_per_s[..bb.members]
                {
                    return Err(mismatch(format!(
                        "the boxes' bias banks differ in their corners ({} and {} members): the joint filter holds one combined bank; give both boxes the same bias model, knee and slope",
                        ba.members, bb.members
                    )));
                }
                let mut bank: BiasBank = *ba;
                bank.random_walk_var_per_s =
                    self.combined_variance(ba.random_walk_var_per_s, bb.random_walk_var_per_s);
                for k in 1..ba.members {
                    bank.variance[k] = self.combined_variance(ba.variance[k], bb.variance[k]);
                }
                Ok(BiasModel::Bank(bank))
            }
            (a, b) => Err(mismatch(format!(
                "box A's bias model is {} and box B's {}: the joint filter needs both of one kind",
                kind_name(a),
                kind_name(b)
            ))),
        }
    }

    /// A virtual bias (the filter's bias state) as the camera-frame combined bias, rad/s.
    pub fn camera_bias(&self, virtual_bias: &Vector3<f64>) -> Vector3<f64> {
        self.camera_from_virtual * virtual_bias
    }

    /// The fused stream at box A's sample times ([`FusedStream`], the module's rule).
    /// `a` and `b` are each strictly increasing in time (the filter's own check refuses
    /// the fused stream otherwise); `b` should reach [`MAX_INTERPOLATION_SPAN_S`] beyond
    /// `a`'s ends for the end samples to be fused.
    pub fn fuse(&self, a: &[GyroSample], b: &[GyroSample]) -> FusedStream {
        let shift_ns = lag_shift_ns(&self.a, &self.b);
        let mut samples = Vec::with_capacity(a.len());
        // Per A sample: the camera-frame difference ρ_A − ρ_B where B is present.
        let mut difference: Vec<Option<Vector3<f64>>> = Vec::with_capacity(a.len());
        let mut cursor = 0usize;
        for s in a {
            let rho_a = self.a.camera_from_gyro_scaled * s.rate_rad_s;
            let target = s.t.as_nanos() as i64 + shift_ns;
            match reading_at(b, &mut cursor, target) {
                Some(reading_b) => {
                    let rho_b = self.b.camera_from_gyro_scaled * reading_b;
                    let fused = self.weight_a * rho_a + self.weight_b * rho_b;
                    samples.push(GyroSample {
                        t: s.t,
                        rate_rad_s: self.virtual_from_camera * fused,
                    });
                    difference.push(Some(rho_a - rho_b));
                }
                None => {
                    samples.push(GyroSample {
                        t: s.t,
                        rate_rad_s: self.virtual_from_camera * rho_a,
                    });
                    difference.push(None);
                }
            }
        }
        let one_box = difference.iter().filter(|d| d.is_none()).count();
        if one_box > 0 {
            self.correct_one_box(a, &difference, &mut samples);
        }
        FusedStream {
            samples,
            one_box,
            both: a.len() - one_box,
        }
    }

    /// A's readings alone, less `W_B·d̂` (d̂ the local mean bias difference), at the
    /// samples without B.
    fn correct_one_box(
        &self,
        a: &[GyroSample],
        difference: &[Option<Vector3<f64>>],
        samples: &mut [GyroSample],
    ) {
        let span_ns = (BIAS_DIFFERENCE_SPAN_S * 1e9) as u64;
        // Prefix sums of the differences present, for the mean over any window.
        let mut sum = Vec::with_capacity(a.len() + 1);
        let mut count = Vec::with_capacity(a.len() + 1);
        sum.push(Vector3::zeros());
        count.push(0usize);
        for d in difference {
            let (s, c) = (sum[sum.len() - 1], count[count.len() - 1]);
            match d {
                Some(d) => {
                    sum.push(s + d);
                    count.push(c + 1);
                }
                None => {
                    sum.push(s);
                    count.push(c);
                }
            }
        }
        for (k, d) in difference.iter().enumerate() {
            if d.is_some() {
                continue;
            }
            let t = a[k].t.as_nanos();
            let lo = a.partition_point(|s| s.t.as_nanos() + span_ns < t);
            let hi = a.partition_point(|s| s.t.as_nanos() <= t.saturating_add(span_ns));
            let n = count[hi] - count[lo];
            let mean = if n > 0 {
                (sum[hi] - sum[lo]) / n as f64
            } else {
                Vector3::zeros()
            };
            let rho_a = self.a.camera_from_gyro_scaled * a[k].rate_rad_s;
            samples[k].rate_rad_s = self.virtual_from_camera * (rho_a - self.weight_b * mean);
        }
    }
}

/// The fused readings and how many samples had both boxes.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FusedStream {
    /// The virtual box's readings at box A's sample times.
    pub samples: Vec<GyroSample>,
    /// Samples of box A alone (box B had no reading on both sides within
    /// [`MAX_INTERPOLATION_SPAN_S`]).
    pub one_box: usize,
    /// Samples of both boxes.
    pub both: usize,
}

/// B's log time minus A's for the same step: `lag_B − lag_A`, ns.
fn lag_shift_ns(a: &GyroModel, b: &GyroModel) -> i64 {
    ((b.readout_lag_s - a.readout_lag_s) * 1e9).round() as i64
}

/// Box B's reading at log time `target_ns`, linearly between the readings on either
/// side (exactly one on it); `None` before the first, after the last, or between two
/// further apart than [`MAX_INTERPOLATION_SPAN_S`]. `cursor` carries the search from one
/// call to the next (targets in increasing order).
fn reading_at(b: &[GyroSample], cursor: &mut usize, target_ns: i64) -> Option<Vector3<f64>> {
    let at = |j: usize| b[j].t.as_nanos() as i64;
    let max_span_ns = (MAX_INTERPOLATION_SPAN_S * 1e9) as i64;
    if b.is_empty() {
        return None;
    }
    let j = cursor;
    while *j + 1 < b.len() && at(*j + 1) <= target_ns {
        *j += 1;
    }
    let j = *j;
    if at(j) > target_ns {
        return None;
    }
    if at(j) == target_ns {
        return Some(b[j].rate_rad_s);
    }
    if j + 1 == b.len() || at(j + 1) - at(j) > max_span_ns {
        return None;
    }
    let fraction = (target_ns - at(j)) as f64 / (at(j + 1) - at(j)) as f64;
    Some(b[j].rate_rad_s + (b[j + 1].rate_rad_s - b[j].rate_rad_s) * fraction)
}

/// Each box's camera-frame rates `C_X·g` at box A's sample times, lag-aligned as the
/// fusion aligns them, where B is present: `(t, ρ_A, ρ_B)` (the box-against-box check
/// and the relative calibration read these).
pub fn aligned_camera_rates(
    a: &[GyroSample],
    model_a: &GyroModel,
    b: &[GyroSample],
    model_b: &GyroModel,
) -> Vec<(Timestamp, Vector3<f64>, Vector3<f64>)> {
    let shift_ns = lag_shift_ns(model_a, model_b);
    let mut cursor = 0usize;
    a.iter()
        .filter_map(|s| {
            let target = s.t.as_nanos() as i64 + shift_ns;
            reading_at(b, &mut cursor, target).map(|reading_b| {
                (
                    s.t,
                    model_a.camera_from_gyro_scaled * s.rate_rad_s,
                    model_b.camera_from_gyro_scaled * reading_b,
                )
            })
        })
        .collect()
}

fn kind_name(m: &BiasModel) -> &'static str {
    match m {
        BiasModel::None => "none",
        BiasModel::RandomWalk { .. } => "a random walk",
        BiasModel::Bank(_) => "a bank (power law)",
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::gyro::{GyroBox, GyroGeometry, MisalignmentAngles, RotationAngles};

    const D: f64 = 5e-6;

    fn model(rotation: [f64; 3], d: f64, lag_s: f64, bias: BiasModel) -> GyroModel {
        let geometry = GyroGeometry {
            misalignment: MisalignmentAngles::from_array([0.004, -0.003, 0.006]),
            rotation: RotationAngles::from_array(rotation),
        };
        let inverse = GyroBox::new(geometry, [1.0001, 0.9999, 1.00003])
            .inverse()
            .expect("invertible");
        GyroModel {
            camera_from_gyro_scaled: inverse.camera_from_gyro_scaled,
            readout_lag_s: lag_s,
            white_noise_rad_s_per_sqrt_hz: Vector3::repeat(d),
            bias_model: bias,
        }
    }

    fn close(a: &Matrix3<f64>, b: &Matrix3<f64>, tol: f64) -> bool {
        (a - b).abs().max() <= tol
    }

    #[test]
    fn equal_boxes_weigh_half_each_and_halve_the_noise() {
        let a = model([0.0; 3], D, 0.0, BiasModel::None);
        let f = Fusion::new(&a, &a).expect("fusion");
        assert!(close(&f.weight_a, &(Matrix3::identity() * 0.5), 1e-12));
        assert!(close(&f.weight_b, &(Matrix3::identity() * 0.5), 1e-12));
        let one = a.camera_from_gyro_scaled * a.camera_from_gyro_scaled.transpose() * (D * D);
        assert!(close(&f.fused_noise_density, &(one * 0.5), 1e-24));
        let s = f.model.camera_from_gyro_scaled;
        let d_v = f.model.white_noise_rad_s_per_sqrt_hz[0];
        assert!(close(
            &(s * s.transpose() * d_v * d_v),
            &f.fused_noise_density,
            1e-24
        ));
    }

    #[test]
    fn weights_follow_the_noise_and_sum_to_identity() {
        let a = model([0.1, -0.2, 0.3], D, 0.0, BiasModel::None);
        let b = model([1.2, 0.4, -2.0], 2.0 * D, 0.0, BiasModel::None);
        let f = Fusion::new(&a, &b).expect("fusion");
        assert!(close(
            &(f.weight_a + f.weight_b),
            &Matrix3::identity(),
            1e-12
        ));
        // Variances 1 : 4 → weights 0.8 : 0.2 (the boxes are near orthogonal).
        assert!(
            (f.weight_a.trace() / 3.0 - 0.8).abs() < 1e-3,
            "{}",
            f.weight_a
        );
        let expected = (1.0f64 / (1.0 / (D * D) + 1.0 / (4.0 * D * D))).sqrt();
        let d_v = f.model.white_noise_rad_s_per_sqrt_hz[0];
        assert!((d_v / expected - 1.0).abs() < 1e-3, "{d_v} vs {expected}");
    }

    #[test]
    fn proportional_banks_combine_isotropically() {
        let bank = |d| BiasModel::power_law(d, 0.01, 1.0).expect("bank");
        let a = model([0.1, -0.2, 0.3], D, 0.0, bank(D));
        let b = model([1.2, 0.4, -2.0], 1.5 * D, 0.0, bank(1.5 * D));
        let f = Fusion::new(&a, &b).expect("fusion");
        let (BiasModel::Bank(fused), BiasModel::Bank(own)) = (f.model.bias_model, bank(1.0)) else {
            panic!("banks");
        };
        let d_v = f.model.white_noise_rad_s_per_sqrt_hz[0];
        for k in 1..fused.members {
            for g in 0..3 {
                let want = own.variance[k][g] * d_v * d_v;
                assert!(
                    (fused.variance[k][g] / want - 1.0).abs() < 1e-9,
                    "member {k} gyro {g}: {} vs {want}",
                    fused.variance[k][g]
                );
            }
        }
        let other = model(
            [0.0; 3],
            D,
            0.0,
            BiasModel::power_law(D, 0.05, 1.0).expect("bank"),
        );
        let err = Fusion::new(&a, &other)
            .expect_err("corners differ")
            .to_string();
        assert!(
            err.contains("bias_model") && err.contains("corners"),
            "{err}"
        );
        let walk = model(
            [0.0; 3],
            D,
            0.0,
            BiasModel::RandomWalk {
                sigma_rad_s_per_sqrt_s: 1e-7,
            },
        );
        let err = Fusion::new(&a, &walk)
            .expect_err("kinds differ")
            .to_string();
        assert!(err.contains("of one kind"), "{err}");
    }

    /// The true camera rate at time `t` s: a smooth scan.
    fn omega(t: f64) -> Vector3<f64> {
        Vector3::new(
            0.01 * (0.3 * t).sin(),
            0.02 * (0.2 * t).cos(),
            0.005 + 0.001 * t,
        )
    }

    /// Readings of box `m` whose step from `t_k − lag` has the rate at its start, and
    /// camera-frame bias `bias`, sampled every 10 ms from `offset_ns`.
    fn readings(m: &GyroModel, offset_ns: u64, n: usize, bias: Vector3<f64>) -> Vec<GyroSample> {
        let gyro_from_camera = m.camera_from_gyro_scaled.try_inverse().expect("invertible");
        (0..n)
            .map(|k| {
                let t_ns = 1_000_000_000 + offset_ns + k as u64 * 10_000_000;
                let true_s = (t_ns as f64 - m.readout_lag_s * 1e9) / 1e9;
                GyroSample {
                    t: Timestamp::from_nanos(t_ns),
                    rate_rad_s: gyro_from_camera * (omega(true_s) + bias),
                }
            })
            .collect()
    }

    #[test]
    fn box_b_is_read_at_its_own_times_and_lag() {
        let a = model([0.1, -0.2, 0.3], D, 0.011, BiasModel::None);
        let b = model([1.2, 0.4, -2.0], D, 0.004, BiasModel::None);
        let f = Fusion::new(&a, &b).expect("fusion");
        // B's clock 3.7 ms after A's, and its lag 7 ms shorter.
        let ra = readings(&a, 0, 300, Vector3::zeros());
        let rb = readings(&b, 3_700_000, 320, Vector3::zeros());
        let fused = f.fuse(&ra[5..295], &rb);
        assert_eq!((fused.both, fused.one_box), (290, 0));
        for (s, own) in fused.samples.iter().zip(&ra[5..295]) {
            let true_s = (s.t.as_nanos() as f64 - a.readout_lag_s * 1e9) / 1e9;
            let camera = f.camera_from_virtual * s.rate_rad_s;
            // Linear interpolation of a smooth rate: errors below ω″·dt²/8 ≈ 1e-8 rad/s (a lag
            // applied the wrong way would be off by ω′·7 ms ≈ 3e-5).
            assert!(
                (camera - omega(true_s)).norm() < 1e-8,
                "{}",
                camera - omega(true_s)
            );
            assert_eq!(s.t, own.t);
        }
        let pairs = aligned_camera_rates(&ra[5..295], &a, &rb, &b);
        assert_eq!(pairs.len(), 290);
        assert!(pairs.iter().all(|(_, x, y)| (x - y).norm() < 2e-8));
    }

    #[test]
    fn a_gap_of_box_b_keeps_the_combined_bias() {
        let a = model([0.1, -0.2, 0.3], D, 0.0, BiasModel::None);
        let b = model([1.2, 0.4, -2.0], D, 0.0, BiasModel::None);
        let f = Fusion::new(&a, &b).expect("fusion");
        let (bias_a, bias_b) = (
            Vector3::new(1e-4, -5e-5, 2e-5),
            Vector3::new(-3e-5, 8e-5, 1e-5),
        );
        let ra = readings(&a, 0, 4000, bias_a);
        let mut rb = readings(&b, 2_000_000, 4000, bias_b);
        rb.drain(1500..1700); // 2 s without B
        let fused = f.fuse(&ra[1..3990], &rb);
        assert!(
            fused.one_box >= 199 && fused.one_box <= 201,
            "{}",
            fused.one_box
        );
        let combined = f.weight_a * bias_a + f.weight_b * bias_b;
        for s in &fused.samples {
            let true_s = (s.t.as_nanos() as f64) / 1e9;
            let bias = f.camera_from_virtual * s.rate_rad_s - omega(true_s);
            assert!(
                (bias - combined).norm() < 1e-8,
                "at {}: {}",
                s.t,
                bias - combined
            );
        }
    }
}
