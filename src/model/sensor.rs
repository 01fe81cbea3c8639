//! The sensors' readings as domain values, apart from any file: a gyro sample, a
//! star-camera solution, a coarse sensor's reading (each validated once where it is read,
//! by the `io` layer's `convert`), and the alignment between the two star cameras
//! (conventions.md §2, §4).

use nalgebra::{Rotation3, Vector3};

use crate::model::attitude::{Attitude, rot_x, rot_y, rot_z};
use crate::model::time::Timestamp;

/// One gyro-box reading as logged: the three raw gyro rates (gyro axes, gains and bias
/// not removed) over `[t, t_next)` *as read out*, i.e. before the readout lag is removed
/// (conventions §2, "Sample time").
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct GyroSample {
    /// Log time of the sample.
    pub t: Timestamp,
    /// The readings `g` of gyros 1, 2, 3.
    pub rate_rad_s: Vector3<f64>,
}

/// One star-camera solution: the attitude that camera solved, with its σ's. Made from a
/// `/star_camera/N/solution` message by the `io` layer's `convert`, which refuses non-finite
/// angles, a declination beyond ±90° and σ's that are not finite and positive.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct StarCameraSolution {
    /// Mid-exposure time (the message's log time).
    pub t: Timestamp,
    /// When the solution was available (the message's publish time, never before `t`).
    pub publish_time: Timestamp,
    /// Which camera solved it.
    pub camera: u32,
    /// The solved attitude (of camera `camera`, or of camera 0 once turned by
    /// [`StarCameraSolution::in_camera0_frame`]).
    pub attitude: Attitude,
    /// σ of ra itself (not multiplied by cos dec).
    pub sigma_ra_rad: f64,
    /// σ of dec.
    pub sigma_dec_rad: f64,
    /// σ of roll.
    pub sigma_roll_rad: f64,
}

impl StarCameraSolution {
    /// The same solution as camera 0's attitude:
    /// `equatorial_from_camera0 = equatorial_from_cameraN · (camera0_from_cameraN)ᵀ`. The
    /// σ's are kept (the alignment is ~1°: the roll/sky mixing is small).
    pub fn in_camera0_frame(&self, camera0_from_camera: &Rotation3<f64>) -> StarCameraSolution {
        StarCameraSolution {
            attitude: Attitude::from_equatorial_from_camera(
                &(self.attitude.equatorial_from_camera() * camera0_from_camera.inverse()),
            ),
            ..*self
        }
    }

    /// σ on the sky `[dec, ra·cos dec]`, rad.
    pub fn sigma_sky_rad(&self) -> [f64; 2] {
        [
            self.sigma_dec_rad,
            self.sigma_ra_rad * self.attitude.dec_rad.cos(),
        ]
    }
}

/// `camera0_from_camera1 = Rz(r3)·Ry(r2)·Rx(r1)` of `star_camera.1.alignment_rad`
/// `[r1, r2, r3]` (R's convention, conventions.md §2): it maps camera-1 vectors into
/// camera 0's frame.
pub fn camera0_from_camera1(alignment_rad: [f64; 3]) -> Rotation3<f64> {
    let [r1, r2, r3] = alignment_rad;
    rot_z(r3) * rot_y(r2) * rot_x(r1)
}

/// Camera 1's attitude from camera 0's:
/// `equatorial_from_camera1 = equatorial_from_camera0 · camera0_from_camera1`.
pub fn camera1_attitude(camera0: &Attitude, alignment_rad: [f64; 3]) -> Attitude {
    Attitude::from_equatorial_from_camera(
        &(camera0.equatorial_from_camera() * camera0_from_camera1(alignment_rad)),
    )
}

/// One coarse reading (the domain form of `CoarseReadingMsg`).
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct CoarseReading {
    /// Azimuth as the sensor reads it, in [0, 2π), if it reads azimuth and is valid.
    pub az_rad: Option<f64>,
    /// Elevation as the sensor reads it, if it reads elevation and is valid.
    pub el_rad: Option<f64>,
    /// Whether the reading is usable.
    pub valid: bool,
}

impl CoarseReading {
    /// The reading of a sensor out of coverage or dropped out.
    pub const INVALID: CoarseReading = CoarseReading {
        az_rad: None,
        el_rad: None,
        valid: false,
    };
}

/// The five coarse sensors.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash)]
pub enum CoarseSensorKind {
    Magnetometer,
    SunSensor,
    Clinometer,
    Dgps,
    ElevationEncoder,
}

impl CoarseSensorKind {
    /// All five, in the order of their stream numbers.
    pub const ALL: [CoarseSensorKind; 5] = [
        CoarseSensorKind::Magnetometer,
        CoarseSensorKind::SunSensor,
        CoarseSensorKind::Clinometer,
        CoarseSensorKind::Dgps,
        CoarseSensorKind::ElevationEncoder,
    ];

    /// The topic's last part and config key: `magnetometer`, `sun_sensor`, `clinometer`,
    /// `dgps`, `elevation_encoder`.
    pub fn name(self) -> &'static str {
        match self {
            CoarseSensorKind::Magnetometer => "magnetometer",
            CoarseSensorKind::SunSensor => "sun_sensor",
            CoarseSensorKind::Clinometer => "clinometer",
            CoarseSensorKind::Dgps => "dgps",
            CoarseSensorKind::ElevationEncoder => "elevation_encoder",
        }
    }

    /// The number of its random stream, `Stream::Coarse(index)`.
    pub fn index(self) -> u8 {
        match self {
            CoarseSensorKind::Magnetometer => 0,
            CoarseSensorKind::SunSensor => 1,
            CoarseSensorKind::Clinometer => 2,
            CoarseSensorKind::Dgps => 3,
            CoarseSensorKind::ElevationEncoder => 4,
        }
    }
}
