//! Gyro box geometry: misalignment (M, O), box rotation (R), gains, and the reading
//! model and its inverse (paper sections 2–4 and appendix C; conventions.md §2).
//!
//! ```text
//! ω_O = Rᵀ·ω_C            R = camera_from_box = Rz(r3)·Ry(r2)·Rx(r1)
//! ω_G = M·ω_O             M = gyro_from_box, rows the gyro axes in O; O = M⁻¹
//! g   = k ∘ ω_G + b (+ noise, then the readout filter, both elsewhere)
//! ω_C = R·O·((g − b)/k)   camera_from_gyro = R·O
//! ```

use nalgebra::{Matrix3, Rotation3, Vector3};

use super::attitude::{rot_x, rot_y, rot_z};

/// Below this `|det M|` the gyro axes are taken as linearly dependent.
const SINGULAR_DET: f64 = f64::EPSILON;

/// The three misalignment angles of a box's gyros (gyro 3 defines O's z axis).
#[derive(Copy, Clone, Debug, Default, PartialEq)]
pub struct MisalignmentAngles {
    /// θ1: gyro 1 tilted from O's x axis toward z.
    pub theta1_rad: f64,
    /// θ2: gyro 2 tilted out of the xy plane toward z.
    pub theta2_rad: f64,
    /// φ2: gyro 2 turned in the xy plane from y toward x.
    pub phi2_rad: f64,
}

impl MisalignmentAngles {
    /// From `[θ1, θ2, φ2]` (the order of the `gyro_box.<X>.misalignment_rad` metadata).
    pub fn from_array(angles_rad: [f64; 3]) -> Self {
        let [theta1_rad, theta2_rad, phi2_rad] = angles_rad;
        Self {
            theta1_rad,
            theta2_rad,
            phi2_rad,
        }
    }

    /// As `[θ1, θ2, φ2]`.
    pub fn to_array(&self) -> [f64; 3] {
        [self.theta1_rad, self.theta2_rad, self.phi2_rad]
    }
}

/// The three angles of the box rotation `R = Rz(r3)·Ry(r2)·Rx(r1)`.
#[derive(Copy, Clone, Debug, Default, PartialEq)]
pub struct RotationAngles {
    /// r1, about x (applied first).
    pub r1_rad: f64,
    /// r2, about y.
    pub r2_rad: f64,
    /// r3, about z (applied last).
    pub r3_rad: f64,
}

impl RotationAngles {
    /// From `[r1, r2, r3]` (the order of the `gyro_box.<X>.rotation_rad` metadata).
    pub fn from_array(angles_rad: [f64; 3]) -> Self {
        let [r1_rad, r2_rad, r3_rad] = angles_rad;
        Self {
            r1_rad,
            r2_rad,
            r3_rad,
        }
    }

    /// As `[r1, r2, r3]`.
    pub fn to_array(&self) -> [f64; 3] {
        [self.r1_rad, self.r2_rad, self.r3_rad]
    }
}

/// `M` (conventions.md §2), whose rows are the gyro axes in the box frame O:
///
/// ```text
/// M = [ cosθ1          0             sinθ1 ]
///     [ cosθ2·sinφ2    cosθ2·cosφ2   sinθ2 ]
///     [ 0              0             1     ]
/// ```
pub fn gyro_from_box(m: &MisalignmentAngles) -> Matrix3<f64> {
    let (s1, c1) = m.theta1_rad.sin_cos();
    let (s2, c2) = m.theta2_rad.sin_cos();
    let (s_phi, c_phi) = m.phi2_rad.sin_cos();
    Matrix3::new(c1, 0.0, s1, c2 * s_phi, c2 * c_phi, s2, 0.0, 0.0, 1.0)
}

/// `O = M⁻¹`, in closed form. With `M = [[a, 0, b], [c, d, e], [0, 0, 1]]`:
///
/// ```text
/// O = [ 1/a       0     −b/a          ]
///     [ −c/(ad)   1/d   (cb/a − e)/d  ]
///     [ 0         0     1             ]
/// ```
///
/// `None` when M is singular to rounding, `|det M| = |cosθ1·cosθ2·cosφ2| < 2.2e-16`
/// (an axis turned by 90°), or an angle is not finite.
pub fn box_from_gyro(m: &MisalignmentAngles) -> Option<Matrix3<f64>> {
    let g = gyro_from_box(m);
    let (a, b) = (g[(0, 0)], g[(0, 2)]);
    let (c, d, e) = (g[(1, 0)], g[(1, 1)], g[(1, 2)]);
    let det = a * d;
    if !det.is_finite() || det.abs() < SINGULAR_DET {
        return None;
    }
    Some(Matrix3::new(
        1.0 / a,
        0.0,
        -b / a,
        -c / det,
        1.0 / d,
        (c * b / a - e) / d,
        0.0,
        0.0,
        1.0,
    ))
}

/// `R = Rz(r3)·Ry(r2)·Rx(r1)`, the rotation from the box frame O to the camera frame C.
pub fn camera_from_box(r: &RotationAngles) -> Rotation3<f64> {
    rot_z(r.r3_rad) * rot_y(r.r2_rad) * rot_x(r.r1_rad)
}

/// The geometry of one gyro box: misalignment and rotation.
#[derive(Copy, Clone, Debug, Default, PartialEq)]
pub struct GyroGeometry {
    /// The gyro axes within the box (M).
    pub misalignment: MisalignmentAngles,
    /// The box in the camera frame (R).
    pub rotation: RotationAngles,
}

impl GyroGeometry {
    /// `camera_from_gyro = R·O`; `None` when M is singular ([`box_from_gyro`]).
    pub fn camera_from_gyro(&self) -> Option<Matrix3<f64>> {
        box_from_gyro(&self.misalignment)
            .map(|box_from_gyro| camera_from_box(&self.rotation).matrix() * box_from_gyro)
    }

    /// `gyro_from_camera = M·Rᵀ`.
    pub fn gyro_from_camera(&self) -> Matrix3<f64> {
        gyro_from_box(&self.misalignment) * camera_from_box(&self.rotation).inverse().matrix()
    }
}

/// A gyro box: geometry and per-gyro gains.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct GyroBox {
    /// Misalignment and rotation.
    pub geometry: GyroGeometry,
    /// Gains k = (k1, k2, k3), dimensionless, near 1.
    pub gains: [f64; 3],
}

impl GyroBox {
    /// A box with this geometry and these gains.
    pub fn new(geometry: GyroGeometry, gains: [f64; 3]) -> Self {
        Self { geometry, gains }
    }

    /// Gyros along the camera axes with unit gains: reading = ω_C + b.
    pub fn ideal() -> Self {
        Self::new(GyroGeometry::default(), [1.0; 3])
    }

    /// The reading without noise or readout filter: `g = k ∘ (M·Rᵀ·ω_C) + b`.
    pub fn read(
        &self,
        omega_camera_rad_s: &Vector3<f64>,
        bias_rad_s: &Vector3<f64>,
    ) -> Vector3<f64> {
        let omega_gyro_rad_s = self.geometry.gyro_from_camera() * omega_camera_rad_s;
        omega_gyro_rad_s.component_mul(&Vector3::from(self.gains)) + bias_rad_s
    }

    /// The camera rates of a reading, `ω_C = R·O·((g − b)/k)`. `None` when M is singular
    /// or a gain is zero or not finite. In a loop use [`GyroBox::inverse`] once instead.
    pub fn camera_rates(
        &self,
        reading_rad_s: &Vector3<f64>,
        bias_rad_s: &Vector3<f64>,
    ) -> Option<Vector3<f64>> {
        self.inverse()
            .map(|inverse| inverse.camera_rates(reading_rad_s, bias_rad_s))
    }

    /// The reconstruction precomputed as one matrix, `R·O·diag(1/k)`; `None` as for
    /// [`GyroBox::camera_rates`].
    pub fn inverse(&self) -> Option<GyroInverse> {
        if self.gains.iter().any(|&k| k == 0.0 || !k.is_finite()) {
            return None;
        }
        let inverse_gains = Matrix3::from_diagonal(&Vector3::from(self.gains.map(|k| 1.0 / k)));
        self.geometry
            .camera_from_gyro()
            .map(|camera_from_gyro| GyroInverse {
                camera_from_gyro_scaled: camera_from_gyro * inverse_gains,
            })
    }
}

/// A gyro box's reconstruction as one matrix: `ω_C = (R·O·diag(1/k))·(g − b)`.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct GyroInverse {
    /// `R·O·diag(1/k)`: camera rates per unit of de-biased reading.
    pub camera_from_gyro_scaled: Matrix3<f64>,
}

impl GyroInverse {
    /// `ω_C = R·O·((g − b)/k)`: one subtraction and one matrix-vector product.
    #[inline]
    pub fn camera_rates(
        &self,
        reading_rad_s: &Vector3<f64>,
        bias_rad_s: &Vector3<f64>,
    ) -> Vector3<f64> {
        self.camera_from_gyro_scaled * (reading_rad_s - bias_rad_s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::test_rng::TestRng;
    use crate::model::units::{arcsec_to_rad, deg_to_rad};
    use approx::assert_relative_eq;

    #[test]
    fn m_matches_conventions_matrix() {
        let m = MisalignmentAngles::from_array([0.1, 0.2, 0.3]);
        let want = Matrix3::new(
            0.1_f64.cos(),
            0.0,
            0.1_f64.sin(),
            0.2_f64.cos() * 0.3_f64.sin(),
            0.2_f64.cos() * 0.3_f64.cos(),
            0.2_f64.sin(),
            0.0,
            0.0,
            1.0,
        );
        assert_relative_eq!(gyro_from_box(&m), want, epsilon = 1e-16);
        assert_relative_eq!(
            gyro_from_box(&MisalignmentAngles::default()),
            Matrix3::identity()
        );
        // Each row is a unit gyro axis.
        for row in gyro_from_box(&m).row_iter() {
            assert_relative_eq!(row.norm(), 1.0, epsilon = 1e-15);
        }
        assert_eq!(m.to_array(), [0.1, 0.2, 0.3]);
        assert_eq!(
            RotationAngles::from_array([1.0, 2.0, 3.0]).to_array(),
            [1.0, 2.0, 3.0]
        );
    }

    #[test]
    fn o_inverts_m_for_small_and_large_angles() {
        let mut rng = TestRng(0x0917_0001);
        for scale_rad in [
            arcsec_to_rad(60.0),
            deg_to_rad(0.5),
            deg_to_rad(10.0),
            deg_to_rad(80.0),
        ] {
            for _ in 0..300 {
                let m = MisalignmentAngles::from_array(rng.angles(scale_rad));
                let o = box_from_gyro(&m).expect("not singular");
                let g = gyro_from_box(&m);
                let tol = 1e-14 / (m.theta1_rad.cos() * m.theta2_rad.cos() * m.phi2_rad.cos());
                assert_relative_eq!(g * o, Matrix3::identity(), epsilon = tol);
                assert_relative_eq!(o * g, Matrix3::identity(), epsilon = tol);
                let o_general = g.try_inverse().expect("invertible");
                assert_relative_eq!(o, o_general, epsilon = tol);
            }
        }
    }

    #[test]
    fn singular_m_is_refused() {
        let quarter_rad = std::f64::consts::FRAC_PI_2;
        for angles in [
            [quarter_rad, 0.0, 0.0],
            [0.0, quarter_rad, 0.0],
            [0.0, 0.0, -quarter_rad],
        ] {
            let m = MisalignmentAngles::from_array(angles);
            assert!(box_from_gyro(&m).is_none(), "{m:?}");
            let geometry = GyroGeometry {
                misalignment: m,
                rotation: RotationAngles::default(),
            };
            assert!(geometry.camera_from_gyro().is_none());
        }
        assert!(box_from_gyro(&MisalignmentAngles::from_array([f64::NAN, 0.0, 0.0])).is_none());
    }

    #[test]
    fn r_is_a_proper_rotation_in_the_stated_order() {
        let mut rng = TestRng(0x0917_0002);
        for _ in 0..300 {
            let r = RotationAngles::from_array(rng.angles(std::f64::consts::PI));
            let rotation = camera_from_box(&r).into_inner();
            assert_relative_eq!(
                rotation.transpose() * rotation,
                Matrix3::identity(),
                epsilon = 1e-15
            );
            assert_relative_eq!(rotation.determinant(), 1.0, epsilon = 1e-15);
            // Rx first, then Ry, then Rz: compare with nalgebra's own axis-angle rotations.
            let want = Rotation3::from_axis_angle(&Vector3::z_axis(), r.r3_rad)
                * Rotation3::from_axis_angle(&Vector3::y_axis(), r.r2_rad)
                * Rotation3::from_axis_angle(&Vector3::x_axis(), r.r1_rad);
            assert_relative_eq!(rotation, want.into_inner(), epsilon = 1e-15);
        }
    }

    fn random_box(rng: &mut TestRng) -> GyroBox {
        GyroBox::new(
            GyroGeometry {
                misalignment: MisalignmentAngles::from_array(rng.angles(deg_to_rad(1.5))),
                rotation: RotationAngles::from_array(rng.angles(deg_to_rad(30.0))),
            },
            [(); 3].map(|()| 1.0 + rng.range(-0.005, 0.005)),
        )
    }

    #[test]
    fn read_then_camera_rates_round_trip() {
        let mut rng = TestRng(0x0917_0003);
        for _ in 0..300 {
            let gyro_box = random_box(&mut rng);
            let omega = rng.vector(deg_to_rad(2.0));
            let bias = rng.vector(arcsec_to_rad(20.0));
            let reading = gyro_box.read(&omega, &bias);
            let back = gyro_box
                .camera_rates(&reading, &bias)
                .expect("invertible box");
            assert_relative_eq!(back, omega, epsilon = 1e-16);
            let inverse = gyro_box.inverse().expect("invertible box");
            assert_relative_eq!(
                inverse.camera_rates(&reading, &bias),
                omega,
                epsilon = 1e-16
            );
            // camera_from_gyro and gyro_from_camera are inverses of each other.
            let forward = gyro_box.geometry.gyro_from_camera();
            let backward = gyro_box.geometry.camera_from_gyro().expect("invertible");
            assert_relative_eq!(backward * forward, Matrix3::identity(), epsilon = 1e-14);
            // The gains scale the gyro-frame rate: a misread gain shows.
            let mut wrong = gyro_box;
            wrong.gains[0] *= 1.001;
            let off = wrong.camera_rates(&reading, &bias).expect("invertible box");
            // |R·O·e1| ≥ 1, so the error is at least the 1e-3 relative error of ω_G1.
            let omega_gyro1 = (reading[0] - bias[0]) / gyro_box.gains[0];
            let error = (off - omega).norm();
            assert!(
                error > 0.99e-3 * omega_gyro1.abs(),
                "{error:e} vs {omega_gyro1:e}"
            );
        }
    }

    #[test]
    fn ideal_box_reads_camera_rates_plus_bias() {
        let ideal = GyroBox::ideal();
        let omega = Vector3::new(0.01, -0.02, 0.03);
        let bias = Vector3::new(1e-4, 2e-4, -3e-4);
        assert_relative_eq!(ideal.read(&omega, &bias), omega + bias, epsilon = 1e-18);
        assert_relative_eq!(ideal.geometry.gyro_from_camera(), Matrix3::identity());
        let zero_gain = GyroBox {
            gains: [1.0, 0.0, 1.0],
            ..ideal
        };
        assert!(zero_gain.camera_rates(&omega, &bias).is_none());
        assert!(zero_gain.inverse().is_none());
    }

    #[test]
    fn rotation_maps_box_rates_into_camera() {
        // A box turned by 90° about the camera z: its gyro 1 (box x) sees camera y.
        let gyro_box = GyroBox::new(
            GyroGeometry {
                misalignment: MisalignmentAngles::default(),
                rotation: RotationAngles::from_array([0.0, 0.0, std::f64::consts::FRAC_PI_2]),
            },
            [1.0; 3],
        );
        let reading = gyro_box.read(&Vector3::new(0.0, 0.5, 0.0), &Vector3::zeros());
        assert_relative_eq!(reading, Vector3::new(0.5, 0.0, 0.0), epsilon = 1e-16);
    }
}
