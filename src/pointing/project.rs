//! A detector on the sky: its RA, Dec and polarisation angle ψ at one attitude, with
//! σ's carried from the attitude's own.
//!
//! With `A` the attitude (`equatorial_from_camera`), the line of sight `d = A·v` and the
//! polarisation direction `P = A·u`: `ra = atan2(d_y, d_x)`, `dec = atan2(d_z, ρ)` with
//! `ρ = √(d_x² + d_y²)`, and ψ the angle of `P` on the sky at `d` from north through
//! east (IAU), `ψ = atan2(P·ê, P·n̂)` with `ê = (−d_y, d_x, 0)/ρ` and
//! `n̂ = (−d_z·d_x, −d_z·d_y, ρ²)/ρ`. At roll 0, where image-up is north and +x west,
//! ψ = −p.
//!
//! **σ's.** Each of the attitude's three angles turns the sky about its own axis: ra
//! about ẑ, dec about `Rz(ra)·Rz(−90°)·x̂` (west at roll 0), roll about the boresight
//! `A·ŷ`. A small turn ε about an axis `a` moves the detector by `ε·(a × d)`, so
//! `∂dec/∂ε = n̂·(a × d)`, `cos dec·∂ra/∂ε = ê·(a × d)`, and turns ψ by
//! `ê·(a × n̂) + tan dec·ê·(a × d)` (the frame carried along, less the meridians'
//! convergence). The σ's are those of the three angles as if independent: the
//! reconstruction's channel carries no correlations between them.

use nalgebra::{Matrix3, Vector3};

use crate::model::units::wrap_two_pi;
use crate::pointing::focal_plane::Detector;

/// One detector at one sample.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Projected {
    pub ra_rad: f64,
    pub dec_rad: f64,
    pub psi_rad: f64,
    pub sigma_ra_rad: f64,
    pub sigma_dec_rad: f64,
    pub sigma_psi_rad: f64,
}

/// The attitude of one sample, ready to project every detector.
#[derive(Clone, Debug)]
pub struct SampleFrame {
    a: Matrix3<f64>,
    /// The turn axes of ra, dec and roll, in the equatorial frame.
    axes: [Vector3<f64>; 3],
    /// σ of ra, dec and roll.
    sigma: [f64; 3],
}

impl SampleFrame {
    /// `equatorial_from_camera` and the σ's of (ra, dec, roll).
    pub fn new(a: Matrix3<f64>, sigma: [f64; 3]) -> Self {
        let b = a.column(1).into_owned();
        let rho = b.x.hypot(b.y);
        // Along the pole ra and roll turn alike; dec turns about any horizontal axis.
        let dec_axis = if rho > 0.0 {
            Vector3::new(b.y / rho, -b.x / rho, 0.0)
        } else {
            Vector3::x()
        };
        SampleFrame {
            a,
            axes: [Vector3::z(), dec_axis, b],
            sigma,
        }
    }

    /// `detector` on the sky.
    pub fn project(&self, detector: &Detector) -> Projected {
        let d = self.a * detector.line_of_sight;
        let p = self.a * detector.polarization;
        let rho2 = d.x * d.x + d.y * d.y;
        let rho = rho2.sqrt();
        let ra_rad = wrap_two_pi(d.y.atan2(d.x));
        let dec_rad = d.z.atan2(rho);
        let psi_rad = (d.x * p.y - d.y * p.x).atan2(p.z * rho2 - d.z * (p.x * d.x + p.y * d.y));
        if rho == 0.0 {
            // At a pole RA and ψ are not defined; their σ's are not either.
            return Projected {
                ra_rad,
                dec_rad,
                psi_rad,
                sigma_ra_rad: f64::INFINITY,
                sigma_dec_rad: self.sigma[1].hypot(self.sigma[2]),
                sigma_psi_rad: f64::INFINITY,
            };
        }
        let east = Vector3::new(-d.y / rho, d.x / rho, 0.0);
        let north = Vector3::new(-d.z * d.x / rho, -d.z * d.y / rho, rho);
        let tan_dec = d.z / rho;
        let (mut var_xdec, mut var_dec, mut var_psi) = (0.0, 0.0, 0.0);
        for (axis, sigma) in self.axes.iter().zip(self.sigma) {
            let moved = axis.cross(&d);
            let along_east = east.dot(&moved);
            let s2 = sigma * sigma;
            var_xdec += along_east * along_east * s2;
            let along_north = north.dot(&moved);
            var_dec += along_north * along_north * s2;
            let turn = east.dot(&axis.cross(&north)) + tan_dec * along_east;
            var_psi += turn * turn * s2;
        }
        Projected {
            ra_rad,
            dec_rad,
            psi_rad,
            sigma_ra_rad: var_xdec.sqrt() / rho,
            sigma_dec_rad: var_dec.sqrt(),
            sigma_psi_rad: var_psi.sqrt(),
        }
    }
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use super::*;
    use crate::model::attitude::Attitude;
    use crate::model::units::wrap_pi;
    use crate::pointing::focal_plane::{DetectorSpec, FocalPlane, FocalPlaneSpec};

    fn plane(detectors: &[(f64, f64, f64)], telescope: Option<[f64; 3]>) -> FocalPlane {
        let spec = FocalPlaneSpec {
            detectors: detectors
                .iter()
                .enumerate()
                .map(|(i, &(x, y, p))| DetectorSpec {
                    name: format!("d{i}"),
                    offset_rad: [x, y],
                    polarization_rad: p,
                })
                .collect(),
            telescope_from_camera_rad: telescope,
            clock_offset_s: None,
            clock_rate: None,
            clock_reference_ns: None,
        };
        FocalPlane::from_spec(Path::new("FP.json"), spec).expect("focal plane")
    }

    fn frame(att: &Attitude, sigma: [f64; 3]) -> SampleFrame {
        SampleFrame::new(*att.equatorial_from_camera().matrix(), sigma)
    }

    #[test]
    fn at_roll_zero_the_boresight_is_the_attitude_and_psi_is_minus_p() {
        let att = Attitude::new(1.1, -0.7, 0.0);
        let fp = plane(&[(0.0, 0.0, 0.0), (0.0, 0.0, 0.3), (0.0, 0.0, -1.2)], None);
        let f = frame(&att, [0.0; 3]);
        for (det, p) in fp.detectors.iter().zip([0.0, 0.3, -1.2]) {
            let got = f.project(det);
            assert!((got.ra_rad - 1.1).abs() < 1e-14 && (got.dec_rad + 0.7).abs() < 1e-14);
            assert!(
                wrap_pi(got.psi_rad + p).abs() < 1e-13,
                "{} vs {}",
                got.psi_rad,
                -p
            );
        }
        // A roll turns ψ the other way: image-up turns from north toward west.
        let rolled = frame(&Attitude::new(1.1, -0.7, 0.2), [0.0; 3]).project(&fp.detectors[0]);
        assert!(wrap_pi(rolled.psi_rad + 0.2).abs() < 1e-13);
        // An offset toward image-up (+y) is north at roll 0: dec grows by the offset.
        let up = plane(&[(0.0, 0.01, 0.0), (0.01, 0.0, 0.0)], None);
        let north = f.project(&up.detectors[0]);
        assert!((north.dec_rad - (-0.7 + 0.01)).abs() < 1e-12);
        let west = f.project(&up.detectors[1]);
        assert!(west.ra_rad < 1.1, "+x is west");
    }

    #[test]
    fn the_sigmas_are_the_attitude_angles_turned_onto_each_detector() {
        // Finite differences of the angles under each attitude angle alone.
        let att = Attitude::new(4.0, 0.9, 2.3);
        let fp = plane(
            &[
                (0.0, 0.0, 0.4),
                (0.015, -0.012, 1.3),
                (-0.0174, 0.0174, 2.6),
            ],
            Some([0.02, -0.01, 0.03]),
        );
        let eps = 1e-7;
        for det in &fp.detectors {
            for axis in 0..3 {
                let mut sigma = [0.0; 3];
                sigma[axis] = 1.0;
                let got = frame(&att, sigma).project(det);
                let mut angles = [att.ra_rad, att.dec_rad, att.roll_rad];
                angles[axis] += eps;
                let plus =
                    frame(&Attitude::new(angles[0], angles[1], angles[2]), [0.0; 3]).project(det);
                angles[axis] -= 2.0 * eps;
                let minus =
                    frame(&Attitude::new(angles[0], angles[1], angles[2]), [0.0; 3]).project(det);
                let d_ra = wrap_pi(plus.ra_rad - minus.ra_rad) / (2.0 * eps);
                let d_dec = (plus.dec_rad - minus.dec_rad) / (2.0 * eps);
                let d_psi = wrap_pi(plus.psi_rad - minus.psi_rad) / (2.0 * eps);
                assert!(
                    (got.sigma_ra_rad - d_ra.abs()).abs() < 1e-6,
                    "ra axis {axis}: {} {d_ra}",
                    got.sigma_ra_rad
                );
                assert!(
                    (got.sigma_dec_rad - d_dec.abs()).abs() < 1e-6,
                    "dec axis {axis}: {} {d_dec}",
                    got.sigma_dec_rad
                );
                assert!(
                    (got.sigma_psi_rad - d_psi.abs()).abs() < 1e-6,
                    "psi axis {axis}: {} {d_psi}",
                    got.sigma_psi_rad
                );
            }
        }
    }
}
