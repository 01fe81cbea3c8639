//! The focal plane: each detector's line of sight and polarisation direction in the
//! camera frame, from `FP.json`.
//!
//! `{"detectors": [{"name": "d0", "offset_rad": [x, y], "polarization_rad": p}, …],
//! "telescope_from_camera_rad": [r1, r2, r3]}`. A detector's line of sight is
//! `(tan x, 1, tan y)` normalised (x toward the camera's +x axis, y toward image-up +z,
//! the boresight +y) and its polarisation direction `cos p·ẑ + sin p·x̂`. With
//! `telescope_from_camera_rad` (R = Rz(r3)·Ry(r2)·Rx(r1), as a gyro box's rotation) both
//! are in the telescope frame and go to the camera frame by `camera_from_telescope = Rᵀ`.
//! The file may also carry the detector clock (`clock_offset_s`, `clock_rate`,
//! `clock_reference_ns`; see [`crate::pointing::ClockModel`]).

use std::path::Path;

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use serde::Deserialize;

use crate::error::{Error, Result};
use crate::io::config_file::ConfigText;
use crate::model::attitude::{rot_x, rot_y, rot_z};

/// One detector as `FP.json` gives it.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct DetectorSpec {
    pub name: String,
    /// `[x, y]`: the angles of the line of sight from the boresight toward +x and +z.
    pub offset_rad: [f64; 2],
    /// p: the polarisation direction's angle from +z toward +x.
    pub polarization_rad: f64,
}

/// `FP.json`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FocalPlaneSpec {
    pub detectors: Vec<DetectorSpec>,
    #[serde(default)]
    pub telescope_from_camera_rad: Option<[f64; 3]>,
    #[serde(default)]
    pub clock_offset_s: Option<f64>,
    #[serde(default)]
    pub clock_rate: Option<f64>,
    #[serde(default)]
    pub clock_reference_ns: Option<i64>,
}

/// A detector ready to project: unit vectors in the camera frame.
#[derive(Clone, Debug)]
pub struct Detector {
    pub name: String,
    /// The line of sight, camera frame.
    pub line_of_sight: Vector3<f64>,
    /// The polarisation direction, camera frame (not made perpendicular to the line of
    /// sight: the projection on the sky does that).
    pub polarization: Vector3<f64>,
    /// The detector in TOAST's convention: the rotation from the boresight's TOAST frame
    /// to the detector's (its z the line of sight, x the polarisation direction made
    /// perpendicular to it), as `[x, y, z, w]`.
    pub toast_quaternion_xyzw: [f64; 4],
}

/// The focal plane.
#[derive(Clone, Debug)]
pub struct FocalPlane {
    pub detectors: Vec<Detector>,
    /// `camera_from_telescope` (the identity without `telescope_from_camera_rad`).
    pub camera_from_telescope: Rotation3<f64>,
    pub spec: FocalPlaneSpec,
}

/// The columns of TOAST's boresight frame in the telescope (camera) frame: TOAST's z is
/// the line of sight (+y here), its x image-up (+z), its y = z × x (+x).
pub fn telescope_from_toast() -> Rotation3<f64> {
    Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[
        Vector3::z(),
        Vector3::x(),
        Vector3::y(),
    ]))
}

fn invalid(path: &Path, field: String, reason: String) -> Error {
    Error::Import {
        origin: format!("{}: `{field}`", path.display()),
        reason,
    }
}

impl FocalPlane {
    /// Reads and checks `FP.json`.
    pub fn read(path: &Path) -> Result<Self> {
        let spec: FocalPlaneSpec = ConfigText::read(path)?.decode()?;
        Self::from_spec(path, spec)
    }

    /// Checks `spec` (read from `path`, which messages name).
    pub fn from_spec(path: &Path, spec: FocalPlaneSpec) -> Result<Self> {
        if spec.detectors.is_empty() {
            return Err(invalid(path, "detectors".into(), "no detector".into()));
        }
        let limit = 80f64.to_radians();
        for (i, d) in spec.detectors.iter().enumerate() {
            let field = |f: &str| format!("detectors[{i}].{f}");
            if d.name.is_empty() {
                return Err(invalid(path, field("name"), "empty".into()));
            }
            if spec.detectors[..i].iter().any(|e| e.name == d.name) {
                return Err(invalid(path, field("name"), format!("`{}` twice", d.name)));
            }
            for (k, v) in d.offset_rad.iter().enumerate() {
                if !(v.is_finite() && v.abs() < limit) {
                    return Err(invalid(
                        path,
                        format!("{}[{k}]", field("offset_rad")),
                        format!("{v} must be finite and within ±80° (1.396 rad) of the boresight"),
                    ));
                }
            }
            if !d.polarization_rad.is_finite() {
                return Err(invalid(
                    path,
                    field("polarization_rad"),
                    "not finite".into(),
                ));
            }
        }
        let camera_from_telescope = match spec.telescope_from_camera_rad {
            Some(r) => {
                if let Some(k) = r.iter().position(|v| !v.is_finite()) {
                    return Err(invalid(
                        path,
                        format!("telescope_from_camera_rad[{k}]"),
                        "not finite".into(),
                    ));
                }
                (rot_z(r[2]) * rot_y(r[1]) * rot_x(r[0])).inverse()
            }
            None => Rotation3::identity(),
        };
        if let Some(rate) = spec.clock_rate
            && !(rate.is_finite() && rate > 0.5 && rate < 2.0)
        {
            return Err(invalid(
                path,
                "clock_rate".into(),
                format!("{rate} must be near 1"),
            ));
        }
        if let Some(offset) = spec.clock_offset_s
            && !offset.is_finite()
        {
            return Err(invalid(path, "clock_offset_s".into(), "not finite".into()));
        }
        let to_toast = telescope_from_toast().inverse();
        let detectors = spec
            .detectors
            .iter()
            .map(|d| {
                let (x, y) = (d.offset_rad[0], d.offset_rad[1]);
                let los_t = Vector3::new(x.tan(), 1.0, y.tan()).normalize();
                let (s, c) = d.polarization_rad.sin_cos();
                let pol_t = Vector3::new(s, 0.0, c);
                // The detector's TOAST frame in the boresight's TOAST frame.
                let z = to_toast * los_t;
                let p = to_toast * pol_t;
                let xd = (p - z * p.dot(&z)).normalize();
                let yd = z.cross(&xd);
                let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
                    Matrix3::from_columns(&[xd, yd, z]),
                ));
                let q = if q.w < 0.0 {
                    UnitQuaternion::new_unchecked(-q.into_inner())
                } else {
                    q
                };
                Detector {
                    name: d.name.clone(),
                    line_of_sight: camera_from_telescope * los_t,
                    polarization: camera_from_telescope * pol_t,
                    toast_quaternion_xyzw: [q.i, q.j, q.k, q.w],
                }
            })
            .collect();
        Ok(FocalPlane {
            detectors,
            camera_from_telescope,
            spec,
        })
    }
}
