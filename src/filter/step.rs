//! The exact propagation step in Euler-angle increments.
//!
//! A step holds the body rate over `dt` and turns the attitude exactly,
//! `A' = A·exp(skew(φ))` with `φ = ω_C·dt` — the integrator that makes the truth
//! ([`crate::model::kinematics::propagate_rotation`]); paper eq. 1 is its limit for small
//! `dt`. With `A = Rz(ra − 90°)·Rx(dec)·Ry(roll)` the step reads
//!
//! ```text
//! Rx(dec)·exp(skew(Ry(roll)·φ)) = Rz(Δra)·Rx(dec + Δdec)·Ry(Δroll)
//! ```
//!
//! so the increments depend on dec, roll and φ only — never on ra (nor, through φ, on
//! anything but the de-biased rate). They are read off the small entries of that
//! matrix, which keeps their full relative precision (no difference of two large
//! angles), and with `atan` of small arguments by series, so a step costs no
//! trigonometric call beyond the sines and cosines of dec and roll ([`Trig`]), which
//! sigma points sharing the mean's dec and roll reuse.

use nalgebra::{Rotation3, Vector3};

use crate::model::attitude::{Attitude, rot_x, rot_y};
use crate::model::kinematics::exp_so3;
use crate::model::units::wrap_pi;

/// Below this `|x|`, the series of [`sin_cos_small`], [`atan_series`] and the exponential
/// are exact to rounding (next terms ≤ 1e-20 relative).
const SMALL: f64 = 1e-2;

/// Sines and cosines of dec and roll.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Trig {
    /// sin(dec).
    pub sin_dec: f64,
    /// cos(dec).
    pub cos_dec: f64,
    /// sin(roll).
    pub sin_roll: f64,
    /// cos(roll).
    pub cos_roll: f64,
}

impl Trig {
    /// The sines and cosines of `dec_rad` and `roll_rad`.
    #[inline(always)]
    pub fn new(dec_rad: f64, roll_rad: f64) -> Self {
        let (sin_dec, cos_dec) = dec_rad.sin_cos();
        let (sin_roll, cos_roll) = roll_rad.sin_cos();
        Self {
            sin_dec,
            cos_dec,
            sin_roll,
            cos_roll,
        }
    }

    /// [`Trig::shifted`] by `(ddec, droll)` and by `(−ddec, −droll)`: the series of
    /// `sin_cos_small` is odd in `x` for the sine and even for the cosine, so the
    /// second pair costs no evaluation (the same bits as a second call); beyond the
    /// series, two calls.
    #[inline(always)]
    pub fn shifted_pair(&self, ddec_rad: f64, droll_rad: f64) -> (Self, Self) {
        if ddec_rad.abs() < SMALL && droll_rad.abs() < SMALL {
            let (s_d, c_d) = sin_cos_small(ddec_rad);
            let (s_r, c_r) = sin_cos_small(droll_rad);
            (
                self.added(s_d, c_d, s_r, c_r),
                self.added(-s_d, c_d, -s_r, c_r),
            )
        } else {
            (
                self.shifted(ddec_rad, droll_rad),
                self.shifted(-ddec_rad, -droll_rad),
            )
        }
    }

    /// The angle-addition formulas with the sines and cosines of the shifts.
    #[inline(always)]
    fn added(&self, s_d: f64, c_d: f64, s_r: f64, c_r: f64) -> Self {
        Self {
            sin_dec: self.sin_dec * c_d + self.cos_dec * s_d,
            cos_dec: self.cos_dec * c_d - self.sin_dec * s_d,
            sin_roll: self.sin_roll * c_r + self.cos_roll * s_r,
            cos_roll: self.cos_roll * c_r - self.sin_roll * s_r,
        }
    }

    /// The same for `dec + ddec`, `roll + droll`, by the angle-addition formulas.
    #[inline(always)]
    pub fn shifted(&self, ddec_rad: f64, droll_rad: f64) -> Self {
        let (s_d, c_d) = sin_cos_small(ddec_rad);
        let (s_r, c_r) = sin_cos_small(droll_rad);
        self.added(s_d, c_d, s_r, c_r)
    }
}

/// `(sin x, cos x)`, by series when `|x| < 0.01` (multiplications by the reciprocal
/// factorials, no division).
#[inline(always)]
fn sin_cos_small(x: f64) -> (f64, f64) {
    if x.abs() < SMALL {
        let x2 = x * x;
        let sin = x * (1.0 - x2 * (1.0 / 6.0 - x2 * (1.0 / 120.0 - x2 * (1.0 / 5040.0))));
        let cos = 1.0 - x2 * (0.5 - x2 * (1.0 / 24.0 - x2 * (1.0 / 720.0 - x2 * (1.0 / 40320.0))));
        (sin, cos)
    } else {
        x.sin_cos()
    }
}

/// `atan(u)` by its series, for `|u| < 0.01` (next term below 1e-20 relative).
#[inline(always)]
fn atan_series(u: f64) -> f64 {
    let u2 = u * u;
    u * (1.0 - u2 * (1.0 / 3.0 - u2 * (0.2 - u2 * (1.0 / 7.0 - u2 * (1.0 / 9.0)))))
}

/// The increments `[Δdec, Δroll, Δra]` (the filter's state order) of the exact step
/// `A' = A·exp(skew(φ))` from an attitude with these [`Trig`] values.
///
/// With `p = Ry(roll)·φ`, `G = exp(skew(p))` and `H = Rx(dec)·G = Rz(Δra)·Rx(dec')·Ry(Δroll)`:
/// `Δra = atan2(−H₀₁, H₁₁)`, `Δroll = atan2(−H₂₀, H₂₂)`, and, with `X = √(H₀₁² + H₁₁²)`
/// = cos dec', `sin Δdec = G₂₁ − sin(dec)·q`, `cos Δdec = X·cos dec + H₂₁·sin dec`, where
/// `q = X − H₁₁ = H₀₁²/(X + H₁₁)` (the form without cancellation). `q` and `X` come from the
/// series of the square root in `r = H₀₁/H₁₁`, `q = ½·H₀₁·r·(1 − r²/4 + r⁴/8 − 5r⁶/64)`
/// (next term 7r⁸/128, below 1e-17 relative for the `|r| < 0.01` this path takes), and the three `atan`s
/// share one division. Near the poles, or for steps of more than 0.01 rad, it falls back
/// to the rotation matrices ([`step_increments_general`]).
#[inline]
pub fn step_increments(trig: &Trig, rotation_vector_rad: &Vector3<f64>) -> [f64; 3] {
    let phi = rotation_vector_rad;
    let (increments, ok) = increments_series(
        trig.sin_dec,
        trig.cos_dec,
        trig.sin_roll,
        trig.cos_roll,
        phi.x,
        phi.y,
        phi.z,
    );
    if ok {
        increments
    } else {
        step_increments_general(trig, rotation_vector_rad)
    }
}

/// The series path of [`step_increments`]: the increments, and whether the series was
/// valid for them (if not, the caller takes the general path).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn increments_series(
    sd: f64,
    cd: f64,
    sr: f64,
    cr: f64,
    phi_x: f64,
    phi_y: f64,
    phi_z: f64,
) -> ([f64; 3], bool) {
    let p0 = cr * phi_x + sr * phi_z;
    let p1 = phi_y;
    let p2 = cr * phi_z - sr * phi_x;
    let (q00, q11, q22) = (p0 * p0, p1 * p1, p2 * p2);
    let theta2 = q00 + q11 + q22;
    // Rodrigues: G = I + a·K + b·(p·pᵀ − θ²·I), a = sin θ/θ, b = (1 − cos θ)/θ², by
    // their series (exact to rounding for θ < 0.01; no branch, so the lanes of a
    // [`PointBatch`] vectorise).
    let a = 1.0 - theta2 * (1.0 / 6.0 - theta2 * (1.0 / 120.0 - theta2 * (1.0 / 5040.0)));
    let b = 0.5 - theta2 * (1.0 / 24.0 - theta2 * (1.0 / 720.0 - theta2 * (1.0 / 40320.0)));
    let (bp0, bp1) = (b * p0, b * p1);
    let g01 = bp0 * p1 - a * p2;
    let g11 = 1.0 - b * (q00 + q22);
    let g21 = a * p0 + bp1 * p2;
    let g10 = a * p2 + bp0 * p1;
    let g20 = bp0 * p2 - a * p1;
    let g12 = bp1 * p2 - a * p0;
    let g22 = 1.0 - b * (q00 + q11);
    // H = Rx(dec)·G, the entries needed.
    let h01 = g01;
    let h11 = cd * g11 - sd * g21;
    let h21 = sd * g11 + cd * g21;
    let h20 = sd * g10 + cd * g20;
    let h22 = sd * g12 + cd * g22;
    // One division for the three ratios: 1/(H₁₁·H₂₂·C) with C = cos Δdec ≈ X·cd + H₂₁·sd,
    // first with X ≈ H₁₁ (C only scales the ratio; its own error is second order in r).
    let c0 = h11 * cd + h21 * sd;
    let inverse = 1.0 / (h11 * h22 * c0);
    let r = h01 * (h22 * c0) * inverse;
    let r2 = r * r;
    let q = 0.5 * h01 * r * (1.0 - r2 * (0.25 - r2 * (0.125 - r2 * (5.0 / 64.0))));
    let sin_ddec = g21 - sd * q;
    let cos_ddec = c0 + q * cd;
    // sin/cos_ddec = (sin_ddec/c0)·c0/(c0 + q·cd) = (sin_ddec/c0)·(1 − ε + ε²), ε = q·cd/c0
    // (ε ≤ 1e-4, so ε³ is below rounding).
    let inverse_c0 = (h11 * h22) * inverse;
    let epsilon = q * cd * inverse_c0;
    let u_dec = sin_ddec * inverse_c0 * (1.0 - epsilon + epsilon * epsilon);
    let u_roll = -h20 * (h11 * c0) * inverse;
    let u_ra = -r;
    let ok = (theta2 < SMALL * SMALL)
        & (cd >= 0.1)
        & (h11 > 0.0)
        & (h22 > 0.0)
        & (cos_ddec > 0.0)
        & (u_dec.abs() < SMALL)
        & (u_roll.abs() < SMALL)
        & (u_ra.abs() < SMALL);
    let increments = [atan_series(u_dec), atan_series(u_roll), atan_series(u_ra)];
    (increments, ok)
}

/// The most points one prediction steps: 2·6 + 1, plus lanes so that the batch is a
/// whole number of 4-lane vectors (the portable path steps 14 of them, the AVX2 path 16).
pub const MAX_POINTS: usize = 16;

/// Whether this CPU takes the wide-lane path of the filter's hot loops: AVX2 on x86-64
/// (detected once, then a cached flag). The wide path is the same source compiled with
/// 4-lane vectors instead of SSE2's 2; Rust never contracts `a·b + c` into an FMA and
/// "fma" is not enabled, so every operation is the same IEEE `+ − × ÷ √` in the same
/// order and the results are bit-identical (tested in [`super::ukf`]).
#[inline]
pub fn wide_lanes() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Whether this CPU also has AVX-512 (x86-64): the prediction's lanes then run as 8-lane
/// vectors. `avx512f` implies the FMA instructions, but Rust emits no contracted
/// `a·b + c` (no fast-math), so the compiler never uses them: the same IEEE operations in
/// the same order, the same bits (tested in [`super::ukf`], measured on whole flights).
#[inline]
pub fn widest_lanes() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx512f")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// A batch of sigma points stepped together: one loop of independent lanes (the series
/// path has no branch that depends on another lane), the general path afterwards for the
/// lanes it did not cover.
#[derive(Clone, Debug)]
pub struct PointBatch {
    sin_dec: [f64; MAX_POINTS],
    cos_dec: [f64; MAX_POINTS],
    sin_roll: [f64; MAX_POINTS],
    cos_roll: [f64; MAX_POINTS],
    phi_x: [f64; MAX_POINTS],
    phi_y: [f64; MAX_POINTS],
    phi_z: [f64; MAX_POINTS],
    increment_dec: [f64; MAX_POINTS],
    increment_roll: [f64; MAX_POINTS],
    increment_ra: [f64; MAX_POINTS],
    ok: [bool; MAX_POINTS],
}

impl PointBatch {
    /// Every lane holding the same point (the centre; the lanes past the points stepped
    /// keep it, a harmless point).
    #[inline(always)]
    pub fn centred(trig: &Trig, rotation_vector_rad: &Vector3<f64>) -> Self {
        Self {
            sin_dec: [trig.sin_dec; MAX_POINTS],
            cos_dec: [trig.cos_dec; MAX_POINTS],
            sin_roll: [trig.sin_roll; MAX_POINTS],
            cos_roll: [trig.cos_roll; MAX_POINTS],
            phi_x: [rotation_vector_rad.x; MAX_POINTS],
            phi_y: [rotation_vector_rad.y; MAX_POINTS],
            phi_z: [rotation_vector_rad.z; MAX_POINTS],
            increment_dec: [0.0; MAX_POINTS],
            increment_roll: [0.0; MAX_POINTS],
            increment_ra: [0.0; MAX_POINTS],
            ok: [true; MAX_POINTS],
        }
    }

    /// Sets the rotation vector of lane `i`.
    #[inline(always)]
    pub fn set_rotation(&mut self, i: usize, rotation_vector_rad: &Vector3<f64>) {
        self.phi_x[i] = rotation_vector_rad.x;
        self.phi_y[i] = rotation_vector_rad.y;
        self.phi_z[i] = rotation_vector_rad.z;
    }

    /// Sets the trigonometry of lane `i`.
    #[inline(always)]
    pub fn set_trig(&mut self, i: usize, trig: &Trig) {
        self.sin_dec[i] = trig.sin_dec;
        self.cos_dec[i] = trig.cos_dec;
        self.sin_roll[i] = trig.sin_roll;
        self.cos_roll[i] = trig.cos_roll;
    }

    /// Steps the first `len` points ([`step_increments`]), as `S` lanes for up to 6
    /// points, else `L` (`len ≤ S` or `L`, `S`, `L` ≤ [`MAX_POINTS`]: whole vectors of the
    /// path's width).
    #[inline(always)]
    pub fn run<const S: usize, const L: usize>(&mut self, len: usize) {
        // A loop of fixed length (the unused lanes hold a harmless point) vectorises.
        let lanes = if len <= 6 {
            self.run_lanes::<S>();
            S
        } else {
            self.run_lanes::<L>();
            L
        };
        // Usually every lane took the series (one test over the lanes, no branch per lane).
        if self.ok[..lanes].iter().fold(true, |all, &ok| all & ok) {
            return;
        }
        for i in 0..len {
            if !self.ok[i] {
                let trig = Trig {
                    sin_dec: self.sin_dec[i],
                    cos_dec: self.cos_dec[i],
                    sin_roll: self.sin_roll[i],
                    cos_roll: self.cos_roll[i],
                };
                let phi = Vector3::new(self.phi_x[i], self.phi_y[i], self.phi_z[i]);
                [
                    self.increment_dec[i],
                    self.increment_roll[i],
                    self.increment_ra[i],
                ] = step_increments_general(&trig, &phi);
            }
        }
    }

    /// The series path of the first `L` lanes.
    #[inline(always)]
    fn run_lanes<const L: usize>(&mut self) {
        for i in 0..L {
            let (increments, ok) = increments_series(
                self.sin_dec[i],
                self.cos_dec[i],
                self.sin_roll[i],
                self.cos_roll[i],
                self.phi_x[i],
                self.phi_y[i],
                self.phi_z[i],
            );
            self.increment_dec[i] = increments[0];
            self.increment_roll[i] = increments[1];
            self.increment_ra[i] = increments[2];
            self.ok[i] = ok;
        }
    }

    /// The increments `[Δdec, Δroll, Δra]` of every lane after [`PointBatch::run`], by
    /// component (only the lanes stepped are meaningful).
    #[inline(always)]
    pub fn all_increments(&self) -> [&[f64; MAX_POINTS]; 3] {
        [
            &self.increment_dec,
            &self.increment_roll,
            &self.increment_ra,
        ]
    }
}

/// [`step_increments`] through the rotation matrices and
/// [`Attitude::from_equatorial_from_camera`]: valid for any step, slower, and as singular
/// at the poles as the angles are.
pub fn step_increments_general(trig: &Trig, rotation_vector_rad: &Vector3<f64>) -> [f64; 3] {
    let dec_rad = trig.sin_dec.atan2(trig.cos_dec);
    let roll_rad = trig.sin_roll.atan2(trig.cos_roll);
    // ra = 90° makes A = Rx(dec)·Ry(roll); the increments do not depend on ra.
    let start = rot_x(dec_rad) * rot_y(roll_rad);
    let end = Attitude::from_equatorial_from_camera(&(start * exp_so3(rotation_vector_rad)));
    [
        end.dec_rad - dec_rad,
        wrap_pi(end.roll_rad - roll_rad),
        wrap_pi(end.ra_rad - std::f64::consts::FRAC_PI_2),
    ]
}

/// The attitude after the exact step, angles wrapped (ra ∈ [0, 2π), roll ∈ [−π, π)).
pub fn step_attitude(attitude: &Attitude, rotation_vector_rad: &Vector3<f64>) -> Attitude {
    let [ddec, droll, dra] = step_increments(
        &Trig::new(attitude.dec_rad, attitude.roll_rad),
        rotation_vector_rad,
    );
    Attitude::new(
        crate::model::units::wrap_two_pi(attitude.ra_rad + dra),
        attitude.dec_rad + ddec,
        wrap_pi(attitude.roll_rad + droll),
    )
}

/// The rotation `A·exp(skew(φ))` of an attitude, for comparison with
/// [`step_attitude`].
pub fn step_rotation(attitude: &Attitude, rotation_vector_rad: &Vector3<f64>) -> Rotation3<f64> {
    attitude.equatorial_from_camera() * exp_so3(rotation_vector_rad)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::attitude::angular_separation_rad;
    use crate::model::test_rng::TestRng;
    use crate::model::units::deg_to_rad;

    #[test]
    fn increments_are_the_exact_rotation_step() {
        let mut rng = TestRng(0x57e9_0001);
        for scale_rad in [1e-9, 1e-6, 3.5e-4, 3e-3, 9e-3, 0.05] {
            for _ in 0..2000 {
                let attitude = Attitude::new(
                    rng.range(0.0, std::f64::consts::TAU),
                    deg_to_rad(rng.range(-83.0, 83.0)),
                    rng.range(-std::f64::consts::PI, std::f64::consts::PI),
                );
                let phi = Vector3::new(
                    rng.range(-scale_rad, scale_rad),
                    rng.range(-scale_rad, scale_rad),
                    rng.range(-scale_rad, scale_rad),
                ) / 3f64.sqrt();
                let trig = Trig::new(attitude.dec_rad, attitude.roll_rad);
                let fast = step_increments(&trig, &phi);
                let general = step_increments_general(&trig, &phi);
                for i in 0..3 {
                    // The general path rounds the whole angles (~1e-16 of 2π).
                    let tol = 2e-15 + 1e-13 * fast[i].abs();
                    assert!(
                        (fast[i] - general[i]).abs() < tol,
                        "{attitude:?}, φ {phi:?}: {fast:?} vs {general:?}"
                    );
                }
                // And the attitude it gives is A·exp(skew(φ)).
                let stepped = step_attitude(&attitude, &phi);
                let want = Attitude::from_equatorial_from_camera(&step_rotation(&attitude, &phi));
                let error_rad = angular_separation_rad(&stepped, &want);
                assert!(
                    error_rad < 1e-14,
                    "{attitude:?}, φ {phi:?}: {error_rad:e} rad"
                );
            }
        }
    }

    #[test]
    fn shifted_pair_is_two_shifts_to_the_bit() {
        let mut rng = TestRng(0x51f7_0001);
        let trig = Trig::new(0.4, -2.0);
        for _ in 0..5000 {
            let scale = rng.log_range(1e-12, 0.05);
            let (ddec, droll) = (rng.range(-scale, scale), rng.range(-scale, scale));
            let (up, down) = trig.shifted_pair(ddec, droll);
            assert_eq!(up, trig.shifted(ddec, droll));
            let want = trig.shifted(-ddec, -droll);
            for (a, b) in [
                (down.sin_dec, want.sin_dec),
                (down.cos_dec, want.cos_dec),
                (down.sin_roll, want.sin_roll),
                (down.cos_roll, want.cos_roll),
            ] {
                assert_eq!(a.to_bits(), b.to_bits(), "{ddec:e}, {droll:e}");
            }
        }
    }

    #[test]
    fn shifted_trig_is_the_trig_of_the_shifted_angles() {
        let trig = Trig::new(0.4, -2.0);
        for (ddec, droll) in [(1e-9, -2e-7), (3e-3, 9e-3), (0.2, -0.5)] {
            let shifted = trig.shifted(ddec, droll);
            let want = Trig::new(0.4 + ddec, -2.0 + droll);
            for (a, b) in [
                (shifted.sin_dec, want.sin_dec),
                (shifted.cos_dec, want.cos_dec),
                (shifted.sin_roll, want.sin_roll),
                (shifted.cos_roll, want.cos_roll),
            ] {
                assert!((a - b).abs() < 1e-15, "{shifted:?} vs {want:?}");
            }
        }
    }
}
