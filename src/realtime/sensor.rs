//! What goes into and comes out of the real-time estimator: the sensors it knows, a
//! star-camera solution as it takes one, and its estimate at a sample (the gondola's,
//! and each sensor stream's angle as seen from outside).

use crate::model::sensor::CoarseSensorKind;
use crate::model::time::Timestamp;
use crate::realtime::channel::Angle;
use crate::realtime::frame::{Equatorial, GpsStatus};

/// The sensors of the real-time estimate.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum SensorId {
    Magnetometer,
    SunSensor,
    Clinometer,
    Dgps,
    ElevationEncoder,
    /// Both star cameras, as one stream in camera 0's frame.
    StarCameras,
}

impl SensorId {
    /// All of them, in index order.
    pub const ALL: [SensorId; 6] = [
        SensorId::Magnetometer,
        SensorId::SunSensor,
        SensorId::Clinometer,
        SensorId::Dgps,
        SensorId::ElevationEncoder,
        SensorId::StarCameras,
    ];

    /// The name in topics (`/realtime/sensor/<name>`) and reports.
    pub fn name(self) -> &'static str {
        match self {
            SensorId::StarCameras => "star_cameras",
            other => other.coarse().map(CoarseSensorKind::name).unwrap_or(""),
        }
    }

    /// The coarse sensor, if it is one.
    pub fn coarse(self) -> Option<CoarseSensorKind> {
        match self {
            SensorId::Magnetometer => Some(CoarseSensorKind::Magnetometer),
            SensorId::SunSensor => Some(CoarseSensorKind::SunSensor),
            SensorId::Clinometer => Some(CoarseSensorKind::Clinometer),
            SensorId::Dgps => Some(CoarseSensorKind::Dgps),
            SensorId::ElevationEncoder => Some(CoarseSensorKind::ElevationEncoder),
            SensorId::StarCameras => None,
        }
    }

    /// The stream of a coarse sensor.
    pub fn of(kind: CoarseSensorKind) -> SensorId {
        match kind {
            CoarseSensorKind::Magnetometer => SensorId::Magnetometer,
            CoarseSensorKind::SunSensor => SensorId::SunSensor,
            CoarseSensorKind::Clinometer => SensorId::Clinometer,
            CoarseSensorKind::Dgps => SensorId::Dgps,
            CoarseSensorKind::ElevationEncoder => SensorId::ElevationEncoder,
        }
    }

    /// 0..6, the order of [`SensorId::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// The angle a coarse sensor reads first (its offset is the pre-flight one).
    pub fn primary(self) -> Angle {
        match self {
            SensorId::Clinometer | SensorId::ElevationEncoder => Angle::Elevation,
            _ => Angle::Azimuth,
        }
    }
}

/// A set of sensors.
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq, Hash)]
pub struct SensorSet(u8);

impl SensorSet {
    /// Whether `id` is in the set.
    pub fn contains(self, id: SensorId) -> bool {
        self.0 & (1 << id.index()) != 0
    }

    /// Adds `id`.
    pub fn insert(&mut self, id: SensorId) {
        self.0 |= 1 << id.index();
    }

    /// The members, in index order.
    pub fn iter(self) -> impl Iterator<Item = SensorId> {
        SensorId::ALL
            .into_iter()
            .filter(move |id| self.contains(*id))
    }

    /// Whether it is empty.
    pub fn is_empty(self) -> bool {
        self.0 == 0
    }
}

/// The gondola's horizontal pointing (camera 0's boresight).
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Horizontal {
    pub az_rad: f64,
    pub el_rad: f64,
    pub sigma_az_rad: f64,
    pub sigma_el_rad: f64,
    /// The horizontal roll held (0: image-up toward the zenith).
    pub roll_rad: f64,
}

/// The estimate at one sample.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Estimate {
    /// The sample's time.
    pub t: Timestamp,
    /// Az/el, once both have been read by some sensor.
    pub horizontal: Option<Horizontal>,
    /// Ra/dec, once there is also a position.
    pub equatorial: Option<Equatorial>,
    /// What the position is based on.
    pub gps: GpsStatus,
    /// Time since the last GPS fix, s.
    pub gps_age_s: f64,
    /// The sensors whose streams entered the average at this sample.
    pub used: SensorSet,
}

/// One angle of a sensor's stream, as shown outside.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct ChannelView {
    /// The stream's angle of camera 0's boresight (reading − offset).
    pub value_rad: f64,
    /// The stream's own σ.
    pub sigma_rad: f64,
    /// The offset to the star cameras now.
    pub offset_rad: f64,
    /// Its σ.
    pub offset_sigma_rad: f64,
    /// Whether the sensor gave this angle within its stale time.
    pub working: bool,
    /// Whether it entered the gondola's average.
    pub used: bool,
    /// Time since the last reading used, s.
    pub age_s: f64,
}

/// Counts for the summary.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct Counters {
    pub samples: u64,
    pub coarse_readings: u64,
    pub coarse_invalid: u64,
    pub coarse_rejected: u64,
    pub star_solutions_used: u64,
    /// Solutions that arrived later than `max_latency_s` after mid-exposure.
    pub star_solutions_late: u64,
    /// Solutions that arrived before any position was known.
    pub star_solutions_without_position: u64,
    /// Solutions ignored because star cameras are off (`--no-star-cameras`).
    pub star_solutions_ignored: u64,
    pub offset_updates: u64,
    /// Pairs of solutions the in-flight gyro fit used.
    pub gyro_fit_updates: u64,
    /// Pairs it refused (beyond its gate).
    pub gyro_fit_rejected: u64,
}
