//! Kinematics: body rates, Euler-angle rates (paper eq. 1) and exact rotation steps.
//!
//! Body rates ω = (ω1, ω2, ω3) are the camera-frame angular velocity,
//! `skew(ω) = Aᵀ·dA/dt` with `A = equatorial_from_camera`; ω2 turns about the
//! boresight (conventions.md §1). Propagation with a rate held over a step is exact,
//! `A(t+dt) = A(t)·exp(skew(ω)·dt)`, and [`body_rate_between`] is its inverse, which is
//! what an ideal gyro sample holds (conventions.md §2, "Sample time").

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

use super::attitude::Attitude;

/// Rates of the attitude angles.
///
/// Singular at dec = ±90°: there `ra_rad_s` and `roll_rad_s` from
/// [`euler_rates_from_body_rates`] are infinite or NaN.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct EulerRates {
    /// d(ra)/dt.
    pub ra_rad_s: f64,
    /// d(dec)/dt.
    pub dec_rad_s: f64,
    /// d(roll)/dt.
    pub roll_rad_s: f64,
}

/// Paper eq. 1 (as conventions.md §1 writes it), with θ = dec, ψ = roll:
///
/// ```text
/// d(dec)/dt  =  cψ·ω1               + sψ·ω3
/// d(roll)/dt =  sψ·tθ·ω1   + ω2     − cψ·tθ·ω3
/// d(ra)/dt   = −sψ/cθ·ω1            + cψ/cθ·ω3
/// ```
///
/// Singular at dec = ±90° (cθ = 0): the ra and roll rates are then not finite.
pub fn euler_rates_from_body_rates(
    attitude: &Attitude,
    omega_camera_rad_s: &Vector3<f64>,
) -> EulerRates {
    let (s_roll, c_roll) = attitude.roll_rad.sin_cos();
    let c_dec = attitude.dec_rad.cos();
    let t_dec = attitude.dec_rad.tan();
    let [w1, w2, w3] = [
        omega_camera_rad_s.x,
        omega_camera_rad_s.y,
        omega_camera_rad_s.z,
    ];
    EulerRates {
        dec_rad_s: c_roll * w1 + s_roll * w3,
        roll_rad_s: s_roll * t_dec * w1 + w2 - c_roll * t_dec * w3,
        ra_rad_s: (-s_roll * w1 + c_roll * w3) / c_dec,
    }
}

/// The inverse of eq. 1, defined everywhere:
///
/// ```text
/// ω1 = cψ·d(dec)/dt − sψ·cθ·d(ra)/dt
/// ω2 = d(roll)/dt + sθ·d(ra)/dt
/// ω3 = sψ·d(dec)/dt + cψ·cθ·d(ra)/dt
/// ```
///
/// (from `ω = Ry(ψ)ᵀ·(d(dec)/dt, sθ·d(ra)/dt, cθ·d(ra)/dt) + e_y·d(roll)/dt`).
pub fn body_rates_from_euler_rates(attitude: &Attitude, rates: &EulerRates) -> Vector3<f64> {
    let (s_roll, c_roll) = attitude.roll_rad.sin_cos();
    let (s_dec, c_dec) = attitude.dec_rad.sin_cos();
    Vector3::new(
        c_roll * rates.dec_rad_s - s_roll * c_dec * rates.ra_rad_s,
        rates.roll_rad_s + s_dec * rates.ra_rad_s,
        s_roll * rates.dec_rad_s + c_roll * c_dec * rates.ra_rad_s,
    )
}

/// The skew-symmetric (cross-product) matrix, `skew(v)·u = v × u`.
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// The inverse of [`skew`] on the antisymmetric part: `vee(M) = ((M − Mᵀ)/2)∨`.
pub fn vee(m: &Matrix3<f64>) -> Vector3<f64> {
    0.5 * Vector3::new(
        m[(2, 1)] - m[(1, 2)],
        m[(0, 2)] - m[(2, 0)],
        m[(1, 0)] - m[(0, 1)],
    )
}

/// The rotation `exp(skew(φ))` of the rotation vector φ (axis times angle), by
/// Rodrigues' formula in its well-conditioned form
/// `I + sinc θ·K + ½·sinc²(θ/2)·K²`, K = skew(φ), accurate for tiny angles.
pub fn exp_so3(rotation_vector_rad: &Vector3<f64>) -> Rotation3<f64> {
    let angle_rad = rotation_vector_rad.norm();
    let k = skew(rotation_vector_rad);
    let (sinc, half_sinc_half_sq) = if angle_rad < 1e-4 {
        // Series; the next terms are below 1e-17 here.
        let a2 = angle_rad * angle_rad;
        (
            1.0 - a2 / 6.0 + a2 * a2 / 120.0,
            0.5 - a2 / 24.0 + a2 * a2 / 720.0,
        )
    } else {
        let half_rad = 0.5 * angle_rad;
        let sinc_half = half_rad.sin() / half_rad;
        (angle_rad.sin() / angle_rad, 0.5 * sinc_half * sinc_half)
    };
    Rotation3::from_matrix_unchecked(Matrix3::identity() + k * sinc + k * k * half_sinc_half_sq)
}

/// The rotation vector φ with `exp(skew(φ)) = rotation`, |φ| ∈ [0, π].
///
/// Goes through the quaternion (Shepperd's method) and `θ = 2·atan2(|v|, |w|)`, so it is
/// accurate for tiny angles (where `acos` of the trace is not) and near π.
pub fn log_so3(rotation: &Rotation3<f64>) -> Vector3<f64> {
    let q = UnitQuaternion::from_rotation_matrix(rotation);
    // The same rotation with w ≥ 0, so that the angle is at most π.
    let (w, v) = if q.scalar() < 0.0 {
        (-q.scalar(), -q.imag())
    } else {
        (q.scalar(), q.imag())
    };
    let norm = q.quaternion().norm();
    let (w, v) = (w / norm, v / norm);
    let sin_half = v.norm();
    if sin_half < 1e-8 {
        // θ/sin(θ/2) = 2/w·(1 + O(θ²)), the O(θ²) term below 1e-16 relative.
        return v * (2.0 / w);
    }
    v * (2.0 * sin_half.atan2(w) / sin_half)
}

/// One exact step for a body rate held constant over `dt_s`:
/// `A(t+dt) = A(t)·exp(skew(ω)·dt)`.
pub fn propagate_rotation(
    equatorial_from_camera: &Rotation3<f64>,
    omega_camera_rad_s: &Vector3<f64>,
    dt_s: f64,
) -> Rotation3<f64> {
    equatorial_from_camera * exp_so3(&(omega_camera_rad_s * dt_s))
}

/// [`propagate_rotation`] on the angles (read back as
/// [`Attitude::from_equatorial_from_camera`] does, gimbal lock included).
pub fn propagate(attitude: &Attitude, omega_camera_rad_s: &Vector3<f64>, dt_s: f64) -> Attitude {
    Attitude::from_equatorial_from_camera(&propagate_rotation(
        &attitude.equatorial_from_camera(),
        omega_camera_rad_s,
        dt_s,
    ))
}

/// The constant body rate that carries `from` to `to` in `dt_s`: `log(fromᵀ·to)/dt`.
///
/// This is what an ideal gyro sample at `t_k` holds, with `from = A(t_k)` and
/// `to = A(t_k+1)` (conventions.md §2, "Sample time"). Rotations of more than π over the
/// step cannot be told apart from shorter ones the other way. `dt_s = 0` gives a
/// non-finite result.
pub fn body_rate_between(from: &Rotation3<f64>, to: &Rotation3<f64>, dt_s: f64) -> Vector3<f64> {
    log_so3(&(from.inverse() * to)) / dt_s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::test_rng::TestRng;
    use crate::model::units::{arcsec_to_rad, deg_to_rad};
    use approx::assert_relative_eq;

    fn angles_at(attitude: &Attitude, rates: &EulerRates, dt_s: f64) -> Attitude {
        Attitude::new(
            attitude.ra_rad + rates.ra_rad_s * dt_s,
            attitude.dec_rad + rates.dec_rad_s * dt_s,
            attitude.roll_rad + rates.roll_rad_s * dt_s,
        )
    }

    /// ω from a central difference of A along given Euler rates: `vee(Aᵀ·dA/dt)`.
    fn body_rates_by_finite_difference(attitude: &Attitude, rates: &EulerRates) -> Vector3<f64> {
        let h_s = 1e-5;
        let a_plus = angles_at(attitude, rates, h_s)
            .equatorial_from_camera()
            .into_inner();
        let a_minus = angles_at(attitude, rates, -h_s)
            .equatorial_from_camera()
            .into_inner();
        let da_dt = (a_plus - a_minus) / (2.0 * h_s);
        let a = attitude.equatorial_from_camera().into_inner();
        vee(&(a.transpose() * da_dt))
    }

    #[test]
    fn eq1_matches_finite_difference_of_attitude() {
        let mut rng = TestRng(0x00e9_0001);
        for _ in 0..500 {
            let attitude = rng.attitude();
            let rates = EulerRates {
                ra_rad_s: rng.range(-0.1, 0.1),
                dec_rad_s: rng.range(-0.1, 0.1),
                roll_rad_s: rng.range(-0.1, 0.1),
            };
            let omega_numeric = body_rates_by_finite_difference(&attitude, &rates);
            let omega = body_rates_from_euler_rates(&attitude, &rates);
            assert_relative_eq!(omega, omega_numeric, epsilon = 1e-10);
            // Eq. 1 is the inverse: the numerically found ω gives back the Euler rates.
            let back = euler_rates_from_body_rates(&attitude, &omega_numeric);
            let tol = 1e-10 / attitude.dec_rad.cos();
            assert!(
                (back.ra_rad_s - rates.ra_rad_s).abs() < tol
                    && (back.dec_rad_s - rates.dec_rad_s).abs() < tol
                    && (back.roll_rad_s - rates.roll_rad_s).abs() < tol,
                "{attitude:?}: {back:?} vs {rates:?}"
            );
        }
    }

    #[test]
    fn eq1_and_inverse_are_inverse() {
        let mut rng = TestRng(0x00e9_0002);
        for _ in 0..500 {
            let attitude = rng.attitude();
            let omega = rng.vector(0.05);
            let rates = euler_rates_from_body_rates(&attitude, &omega);
            assert_relative_eq!(
                body_rates_from_euler_rates(&attitude, &rates),
                omega,
                epsilon = 1e-15
            );
        }
    }

    #[test]
    fn positive_omega2_increases_roll_only() {
        let attitude = Attitude::new(1.0, 0.4, -0.3);
        let rates = euler_rates_from_body_rates(&attitude, &Vector3::new(0.0, 0.01, 0.0));
        assert_relative_eq!(rates.roll_rad_s, 0.01, epsilon = 1e-16);
        assert_relative_eq!(rates.ra_rad_s, 0.0, epsilon = 1e-16);
        assert_relative_eq!(rates.dec_rad_s, 0.0, epsilon = 1e-16);
        let later = propagate(&attitude, &Vector3::new(0.0, 0.01, 0.0), 1.0);
        assert_relative_eq!(later.roll_rad, attitude.roll_rad + 0.01, epsilon = 1e-14);
        assert_relative_eq!(later.dec_rad, attitude.dec_rad, epsilon = 1e-14);
        assert_relative_eq!(later.ra_rad, attitude.ra_rad, epsilon = 1e-14);
    }

    #[test]
    fn exp_and_log_are_inverse() {
        let mut rng = TestRng(0x00e9_0003);
        for scale in [1e-12, 1e-7, 1e-4, 1e-2, 0.5, 1.5] {
            for _ in 0..200 {
                let phi = rng.vector(scale);
                let rotation = exp_so3(&phi);
                assert_relative_eq!(
                    rotation.matrix(),
                    nalgebra::Rotation3::new(phi).matrix(),
                    epsilon = 1e-15
                );
                assert_relative_eq!(
                    log_so3(&rotation),
                    phi,
                    epsilon = 1e-15,
                    max_relative = 1e-9
                );
            }
        }
        // A tiny angle keeps its relative precision (acos of the trace would not).
        let phi = Vector3::new(arcsec_to_rad(0.01), 0.0, 0.0);
        assert_relative_eq!(log_so3(&exp_so3(&phi)), phi, max_relative = 1e-9);
        // Near π.
        let phi = Vector3::new(0.0, 0.0, std::f64::consts::PI - 1e-9);
        assert_relative_eq!(log_so3(&exp_so3(&phi)), phi, epsilon = 1e-12);
    }

    #[test]
    fn propagate_then_body_rate_between_returns_the_rate() {
        let mut rng = TestRng(0x00e9_0004);
        let dt_s = 1.0 / 100.16;
        for _ in 0..500 {
            let attitude = rng.attitude();
            let omega = rng.vector(deg_to_rad(2.0));
            let from = attitude.equatorial_from_camera();
            let to = propagate_rotation(&from, &omega, dt_s);
            let recovered = body_rate_between(&from, &to, dt_s);
            // 1e-12 rad/s over 10 ms is 1e-14 rad.
            assert_relative_eq!(recovered, omega, epsilon = 1e-12);
            // Through the angles too.
            let to_angles = propagate(&attitude, &omega, dt_s).equatorial_from_camera();
            assert_relative_eq!(
                body_rate_between(&from, &to_angles, dt_s),
                omega,
                epsilon = 1e-11
            );
        }
    }

    #[test]
    fn small_steps_follow_eq1() {
        // Over a short step the angles move by eq. 1's rates times dt.
        let mut rng = TestRng(0x00e9_0005);
        let dt_s = 1e-4;
        for _ in 0..200 {
            let attitude = rng.attitude();
            let omega = rng.vector(0.02);
            let rates = euler_rates_from_body_rates(&attitude, &omega);
            let later = propagate(&attitude, &omega, dt_s);
            let predicted = angles_at(&attitude, &rates, dt_s);
            let tol_rad = 1e-10 / attitude.dec_rad.cos().powi(2);
            let d = crate::model::attitude::sky_difference(&later, &predicted);
            assert!(
                d.ddec_rad.abs() < tol_rad && d.droll_rad.abs() < tol_rad,
                "{attitude:?}: {d:?}"
            );
            let dra_rad = crate::model::units::wrap_pi(later.ra_rad - predicted.ra_rad);
            assert!(dra_rad.abs() < tol_rad, "{attitude:?}: dra {dra_rad:e}");
        }
    }
}
