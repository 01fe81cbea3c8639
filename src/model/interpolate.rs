//! The attitude between two samples, on SO(3).
//!
//! A gyro reading holds the constant body rate that carries the attitude from its
//! sample to the next (conventions.md §2, "Sample time"), so within one interval the
//! attitude is `A(t) = A_k·exp(f·log(A_kᵀ·A_k+1))` with `f = (t − t_k)/(t_k+1 − t_k)`:
//! the slerp of the two samples ([`Interpolation::Slerp`]). The true motion's rate is
//! not constant over a step; [`Interpolation::Cubic`] follows its change by a cubic
//! through four samples (`k − 1 … k + 2`) in the rotation vectors relative to `A_k`,
//! which passes through `A_k` and `A_k+1` exactly and is fourth-order accurate where
//! the slerp is second-order. Both are on unit quaternions; the measured error of each
//! on the LD motion is in BENCHMARKS.md ("Pointing between gyro samples").

use nalgebra::{UnitQuaternion, Vector3};

/// How the attitude is carried between two samples.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Interpolation {
    /// The constant rate of the interval: the slerp of its two samples.
    Slerp,
    /// A cubic in the rotation vectors of the four samples about the interval (the
    /// slerp where a neighbour is missing).
    Cubic,
}

impl Interpolation {
    /// The name, as `--interpolation` spells it.
    pub fn name(self) -> &'static str {
        match self {
            Interpolation::Slerp => "slerp",
            Interpolation::Cubic => "cubic",
        }
    }
}

/// The rotation vector of `q` (the shorter way round: the angle is at most π).
fn log(q: &UnitQuaternion<f64>) -> Vector3<f64> {
    let q = if q.w < 0.0 {
        UnitQuaternion::new_unchecked(-q.into_inner())
    } else {
        *q
    };
    q.scaled_axis()
}

/// `a·exp(f·log(a⁻¹·b))`: from `a` (f = 0) to `b` (f = 1) at a constant rate.
pub fn slerp(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>, f: f64) -> UnitQuaternion<f64> {
    let step = log(&(a.inverse() * b));
    a * UnitQuaternion::from_scaled_axis(step * f)
}

/// The cubic through `q[0..4]` at times `t[0..4]` (increasing; `t` in `[t[1], t[2]]`):
/// `q[1]·exp(Σ_j L_j(t)·log(q[1]⁻¹·q[j]))` with `L_j` the Lagrange weights of the four
/// times. Exact at `t[1]` and `t[2]`.
pub fn cubic(t: [f64; 4], q: [&UnitQuaternion<f64>; 4], at: f64) -> UnitQuaternion<f64> {
    let base_inverse = q[1].inverse();
    let mut r = Vector3::zeros();
    for j in [0usize, 2, 3] {
        let mut weight = 1.0;
        for m in 0..4 {
            if m != j {
                weight *= (at - t[m]) / (t[j] - t[m]);
            }
        }
        r += log(&(base_inverse * q[j])) * weight;
    }
    q[1] * UnitQuaternion::from_scaled_axis(r)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::attitude::Attitude;

    fn angle_between(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
        log(&(a.inverse() * b)).norm()
    }

    /// A smooth motion with a changing rate: a rotation about z plus a nod about x.
    fn motion(t: f64) -> UnitQuaternion<f64> {
        Attitude::new(0.3 + 0.02 * t, -0.6 + 0.3 * (0.4 * t).sin(), 0.1 * t.cos()).to_quaternion()
    }

    #[test]
    fn both_pass_through_the_samples_and_the_slerp_holds_the_rate() {
        let h = 0.01;
        let q: Vec<_> = (0..4).map(|j| motion(j as f64 * h)).collect();
        let t = [0.0, h, 2.0 * h, 3.0 * h];
        let refs = [&q[0], &q[1], &q[2], &q[3]];
        assert!(angle_between(&cubic(t, refs, h), &q[1]) < 1e-14);
        assert!(angle_between(&cubic(t, refs, 2.0 * h), &q[2]) < 1e-14);
        assert!(angle_between(&slerp(&q[1], &q[2], 0.0), &q[1]) < 1e-15);
        assert!(angle_between(&slerp(&q[1], &q[2], 1.0), &q[2]) < 1e-14);
        // Halfway twice is the whole step: the rate is constant.
        let half = slerp(&q[1], &q[2], 0.5);
        let twice = half * (q[1].inverse() * half);
        assert!(angle_between(&twice, &q[2]) < 1e-14);
        // The sign of a quaternion does not change the path.
        let flipped = UnitQuaternion::new_unchecked(-q[2].into_inner());
        assert!(angle_between(&slerp(&q[1], &flipped, 0.3), &slerp(&q[1], &q[2], 0.3)) < 1e-14);
    }

    #[test]
    fn the_cubic_error_falls_as_the_fourth_power_and_the_slerp_as_the_second() {
        let error = |h: f64, cubic_too: bool| {
            let t = [-h, 0.0, h, 2.0 * h];
            let q: Vec<_> = t.iter().map(|&s| motion(s)).collect();
            let mut worst: f64 = 0.0;
            for i in 1..10 {
                let at = h * i as f64 / 10.0;
                let got = if cubic_too {
                    cubic(t, [&q[0], &q[1], &q[2], &q[3]], at)
                } else {
                    slerp(&q[1], &q[2], at / h)
                };
                worst = worst.max(angle_between(&got, &motion(at)));
            }
            worst
        };
        let slerp_ratio = error(0.04, false) / error(0.02, false);
        let cubic_ratio = error(0.04, true) / error(0.02, true);
        assert!((slerp_ratio - 4.0).abs() < 0.2, "slerp {slerp_ratio}");
        assert!((cubic_ratio - 16.0).abs() < 1.5, "cubic {cubic_ratio}");
        assert!(error(0.01, true) < 1e-3 * error(0.01, false));
    }
}
