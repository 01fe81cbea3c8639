//! The estimator's resolved settings: plain values in SI units, from the config over what
//! the log knew before flight ([`crate::realtime::config::RealtimeConfig::settings`]).

use std::collections::BTreeMap;

use crate::error::Result;
use crate::model::astro::Observer;
use crate::model::gyro::GyroBox;
use crate::model::sensor::CoarseSensorKind;
use crate::realtime::config::RealtimeConfig;
#[cfg(doc)]
use crate::realtime::config::{GpsConfig, StarCamerasConfig};

/// What a log says was known before flight (its `instrument` record), for
/// [`RealtimeConfig::settings`]. Every part is optional.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Preflight {
    /// The chosen box's gains.
    pub gains: Option<[f64; 3]>,
    /// The chosen box's readout lag, s.
    pub readout_lag_s: Option<f64>,
    /// The chosen box's white-noise density, rad/s/√Hz (= its angle random walk, rad/√s).
    pub white_noise_rad_s_per_sqrt_hz: Option<f64>,
    /// The chosen box's bias random walk, rad/s/√s.
    pub bias_random_walk_rad_s_per_sqrt_s: Option<f64>,
    /// `coarse.<name>.offset_rad` by sensor name.
    pub coarse_offsets_rad: BTreeMap<String, f64>,
    /// `star_camera.N.alignment_rad` by camera.
    pub camera_alignment_rad: BTreeMap<u32, [f64; 3]>,
}

/// One coarse sensor's resolved settings, radians.
#[derive(Clone, Debug, PartialEq)]
pub struct SensorSettings {
    pub enabled: bool,
    /// White σ of a reading.
    pub sigma_rad: f64,
    /// Pre-flight offset (reading − star-camera pointing).
    pub offset_rad: f64,
    /// σ of the pre-flight offset, the systematic included.
    pub offset_sigma_rad: f64,
    /// Growth of the offset's variance between star-camera solutions, rad²/s
    /// (`2σ²/τ` of the systematic).
    pub offset_drift_rad2_s: f64,
    /// Time without a valid reading after which the sensor is not working, s.
    pub stale_after_s: f64,
    /// Innovation gate, in σ.
    pub gate_sigma: f64,
}

/// Everything the estimator runs on, plain values in SI units.
#[derive(Clone, Debug, PartialEq)]
pub struct Settings {
    /// Whether star-camera solutions are used.
    pub use_star_cameras: bool,
    /// The gyro box as assumed (geometry and gains).
    pub gyro_box: GyroBox,
    /// The known bias, gyro axes, rad/s.
    pub gyro_bias_rad_s: [f64; 3],
    /// Readout lag, s.
    pub readout_lag_s: f64,
    /// Relative error of an angle the gyros integrate (along the motion).
    pub gain_error: f64,
    /// Share of the motion about one axis the gyros may put on the other.
    pub cross_coupling: f64,
    /// σ of the unknown bias, rad/s (the error it makes grows linearly in time).
    pub bias_sigma_rad_s: f64,
    /// Drift of the bias, rad/s/√s.
    pub bias_walk_rad_s_sqrt_s: f64,
    /// Whether the gyros' az/el increments are re-scaled in flight from star-camera pairs.
    pub learn_gyros_in_flight: bool,
    /// Angle random walk, rad/√s.
    pub arw_rad_sqrt_s: f64,
    /// `star_camera.N.alignment_rad` by camera N ≥ 1 (camera N's frame relative to
    /// camera 0; a camera not listed is taken as aligned with camera 0).
    pub camera_alignment_rad: BTreeMap<u32, [f64; 3]>,
    /// See [`StarCamerasConfig::stale_after_s`].
    pub star_stale_after_s: f64,
    /// See [`StarCamerasConfig::max_latency_s`].
    pub max_latency_s: f64,
    /// See [`StarCamerasConfig::offset_window_s`].
    pub offset_window_s: f64,
    /// See [`StarCamerasConfig::sigma_floor_arcsec`], rad.
    pub star_sigma_floor_rad: f64,
    /// See [`GpsConfig::stale_after_s`].
    pub gps_stale_after_s: f64,
    /// See [`GpsConfig::velocity_sigma_m_s`].
    pub gps_velocity_sigma_m_s: f64,
    /// See [`GpsConfig::initial_position`].
    pub initial_observer: Option<Observer>,
    /// σ of the initial position, rad of arc.
    pub initial_position_sigma_rad: f64,
    /// See [`GpsConfig::frame_refresh_s`].
    pub frame_refresh_s: f64,
    /// Horizontal roll assumed before a star camera measures it, rad.
    pub horizontal_roll_rad: f64,
    /// The coarse sensors by name.
    pub sensors: BTreeMap<String, SensorSettings>,
    /// Where values came from, for the user.
    pub notes: Vec<String>,
}

impl Settings {
    /// The settings of the defaults with nothing known before flight.
    pub fn defaults() -> Result<Settings> {
        RealtimeConfig::default().settings(&Preflight::default())
    }

    /// The settings of a coarse sensor.
    pub fn sensor(&self, kind: CoarseSensorKind) -> Option<&SensorSettings> {
        self.sensors.get(kind.name())
    }
}
