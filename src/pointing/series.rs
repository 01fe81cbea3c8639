//! A window of attitude samples (the reconstruction at its gyro sample times) and the
//! attitude between them.

use nalgebra::UnitQuaternion;

use crate::model::interpolate::{Interpolation, cubic, slerp};

/// What the series says at one time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum At {
    /// The attitude (`equatorial_from_camera`) and the σ's of (ra, dec, roll), each
    /// interpolated linearly.
    Attitude(UnitQuaternion<f64>, [f64; 3]),
    /// Before the first sample or after the last.
    Outside,
    /// Between two samples further apart than the gap limit.
    InGap,
}

/// Attitude samples in increasing time.
#[derive(Clone, Debug, Default)]
pub struct AttitudeSeries {
    pub t_ns: Vec<i64>,
    pub q: Vec<UnitQuaternion<f64>>,
    pub sigma: Vec<[f64; 3]>,
    /// Two samples further apart than this hold a gap: nothing is interpolated in it.
    pub gap_ns: i64,
}

impl AttitudeSeries {
    /// The index k with `t_k ≤ t < t_k+1`, searched from `hint` onwards (times asked in
    /// increasing order cost O(1) each), or by bisection when `t` is before `hint`.
    fn interval(&self, t: i64, hint: &mut usize) -> Option<usize> {
        let n = self.t_ns.len();
        if n < 2 || t < self.t_ns[0] || t > self.t_ns[n - 1] {
            return None;
        }
        let mut k = (*hint).min(n - 2);
        if self.t_ns[k] > t {
            k = self.t_ns.partition_point(|&s| s <= t).saturating_sub(1);
        }
        let mut steps = 0;
        while k + 2 < n && self.t_ns[k + 1] <= t {
            k += 1;
            steps += 1;
            if steps == 16 {
                k = self
                    .t_ns
                    .partition_point(|&s| s <= t)
                    .saturating_sub(1)
                    .min(n - 2);
                break;
            }
        }
        *hint = k;
        Some(k)
    }

    fn step_ok(&self, k: usize) -> bool {
        self.t_ns[k + 1] - self.t_ns[k] <= self.gap_ns
    }

    /// The attitude at `t` (ns, the gyro clock).
    pub fn at(&self, t: i64, method: Interpolation, hint: &mut usize) -> At {
        let Some(k) = self.interval(t, hint) else {
            return At::Outside;
        };
        if !self.step_ok(k) {
            return At::InGap;
        }
        let span = (self.t_ns[k + 1] - self.t_ns[k]) as f64;
        let f = (t - self.t_ns[k]) as f64 / span;
        let (s0, s1) = (self.sigma[k], self.sigma[k + 1]);
        let sigma = [
            s0[0] + f * (s1[0] - s0[0]),
            s0[1] + f * (s1[1] - s0[1]),
            s0[2] + f * (s1[2] - s0[2]),
        ];
        let n = self.t_ns.len();
        let q = match method {
            Interpolation::Cubic
                if k >= 1 && k + 2 < n && self.step_ok(k - 1) && self.step_ok(k + 1) =>
            {
                // Times relative to t_k, in units of the step, for a well-scaled cubic.
                let rel = |j: usize| (self.t_ns[j] - self.t_ns[k]) as f64 / span;
                cubic(
                    [rel(k - 1), 0.0, rel(k + 1), rel(k + 2)],
                    [&self.q[k - 1], &self.q[k], &self.q[k + 1], &self.q[k + 2]],
                    f,
                )
            }
            _ => slerp(&self.q[k], &self.q[k + 1], f),
        };
        At::Attitude(q, sigma)
    }
}
