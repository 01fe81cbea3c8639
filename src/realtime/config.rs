//! The real-time estimator's configuration: its own serde struct (unknown fields are
//! rejected, missing ones take the defaults below), validated with errors that name the
//! field, and resolved against what the log's `instrument` record knew before flight
//! into the plain [`Settings`] the estimator runs on.
//!
//! Defaults of the coarse sensors follow the coarse-sensor table of `docs/channels.md`
//! (white σ, pre-flight calibration error). The gyro geometry is what the flight
//! computer knew before flight: gains and readout lag from `instrument`, and **no
//! knowledge of the box rotation R** (N(0, 10°) per angle, fitted only after the flight):
//! R = identity unless `gyro.rotation_deg` gives it, and the estimator's error model
//! (`gyro.axis_error_deg`) says how far off that can be; with star cameras the
//! estimator then learns what the gyros' az/el increments are worth
//! (`gyro.learn_in_flight`).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::io::config_file::ConfigText;
use crate::io::topics::GyroBoxId;
use crate::model::astro::Observer;
use crate::model::gyro::{GyroBox, GyroGeometry, MisalignmentAngles, RotationAngles};
use crate::model::sensor::CoarseSensorKind;
use crate::model::units::{arcsec_to_rad, deg_to_rad};
use crate::validate::{Readable, config_error};

pub use crate::realtime::settings::{Preflight, SensorSettings, Settings};

/// The real-time estimator's configuration (JSON: `--config FILE.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RealtimeConfig {
    /// Use the star-camera solutions (false: "had the star cameras not solved").
    pub use_star_cameras: bool,
    /// The gyro box the estimator integrates, and what is known of it.
    pub gyro: GyroConfig,
    /// How star-camera solutions enter.
    pub star_cameras: StarCamerasConfig,
    /// The GPS position, used to move horizontal pointing to equatorial.
    pub gps: GpsConfig,
    /// The horizontal roll of camera 0 (about its boresight, 0: image-up toward the
    /// zenith) assumed until a star camera measures it, degrees. The coarse sensors do
    /// not see roll; a gondola does not roll about the boresight beyond its pendulation.
    pub horizontal_roll_deg: f64,
    /// Magnetometer (azimuth).
    pub magnetometer: CoarseSensorConfig,
    /// Sun sensor (azimuth).
    pub sun_sensor: CoarseSensorConfig,
    /// Clinometer (elevation).
    pub clinometer: CoarseSensorConfig,
    /// Differential GPS (azimuth, and elevation when it gives one).
    pub dgps: CoarseSensorConfig,
    /// Elevation encoder (elevation).
    pub elevation_encoder: CoarseSensorConfig,
    /// What is written.
    pub output: RealtimeOutputConfig,
}

/// The gyro box and its pre-flight knowledge.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GyroConfig {
    /// Which box to integrate, `A` or `B`.
    pub gyro_box: String,
    /// Gains [k1, k2, k3]; absent: the `instrument` record's (else 1).
    pub gains: Option<[f64; 3]>,
    /// Readout lag to remove, s; absent: the `instrument` record's (else 0).
    pub readout_lag_s: Option<f64>,
    /// Box rotation R as [r1, r2, r3], degrees; absent: identity (not known before flight).
    pub rotation_deg: Option<[f64; 3]>,
    /// Misalignment [θ1, θ2, φ2], degrees; absent: 0 (not known before flight).
    pub misalignment_deg: Option<[f64; 3]>,
    /// A known constant bias per gyro, arcsec/s (in the gyro axes).
    pub bias_arcsec_s: [f64; 3],
    /// How wrong the assumed geometry may be, as one rotation angle, degrees; absent:
    /// √3·10° (R unknown, 10° per angle) or √3·0.5° (R given, misalignment unknown).
    /// It scales the gyros' error model: azimuth gain 1 − cos, cross-coupling sin.
    pub axis_error_deg: Option<f64>,
    /// σ of the unknown bias, arcsec/s (paper: constant offsets up to 20″/s).
    pub bias_sigma_arcsec_s: f64,
    /// Angle random walk, arcsec/√s; absent: from the `instrument` white level.
    pub angle_random_walk_arcsec_sqrt_s: Option<f64>,
    /// Learn the gyros' az/el gains, cross-coupling and bias in flight from pairs of
    /// star-camera solutions ([`crate::realtime::gyro_fit`]); false: the pre-flight
    /// geometry throughout.
    pub learn_in_flight: bool,
    /// Drift of the bias, arcsec/s/√s; absent: the `instrument` record's bias random
    /// walk (else 0.1).
    pub bias_walk_arcsec_s_sqrt_s: Option<f64>,
}

/// Star-camera solutions in the real-time estimate.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StarCamerasConfig {
    /// Camera 1's frame relative to camera 0 as [r1, r2, r3], degrees; absent: the
    /// `instrument` record's `star_camera.1.alignment_rad` (else identity).
    pub camera1_alignment_deg: Option<[f64; 3]>,
    /// The star-camera stream stops counting as working this long after its last
    /// solution, s.
    pub stale_after_s: f64,
    /// Solutions that arrive later than this after their mid-exposure are dropped, s
    /// (the gyro history the estimator keeps to carry a solution forward).
    pub max_latency_s: f64,
    /// Coarse readings within ± this of a solution's mid-exposure re-measure the
    /// sensor's offset, s.
    pub offset_window_s: f64,
    /// Floor on a solution's σ on the sky, arcsec (guards against σ = 0 in a log).
    pub sigma_floor_arcsec: f64,
}

/// GPS handling.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GpsConfig {
    /// Without a fix for this long the GPS counts as dropped out, s; the position is then
    /// carried on with the last velocity (dead reckoning).
    pub stale_after_s: f64,
    /// σ of the velocity used for dead reckoning, m/s (it sets how the position's σ grows).
    pub velocity_sigma_m_s: f64,
    /// The position assumed before the first fix, [lat_deg, lon_deg, alt_m]; absent: no
    /// equatorial output until the first fix.
    pub initial_position: Option<[f64; 3]>,
    /// σ of `initial_position`, degrees of arc.
    pub initial_position_sigma_deg: f64,
    /// The horizontal → equatorial rotation is recomputed this often, s (between, the
    /// Earth's rotation is applied exactly about the pole).
    pub frame_refresh_s: f64,
}

/// One coarse sensor in the estimator. (No `Default`: each sensor has its own; a
/// section in a config file is applied over its sensor's defaults by
/// [`RealtimeConfig::from_json_overlay`].)
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CoarseSensorConfig {
    /// Whether the estimator uses the sensor.
    pub enabled: bool,
    /// White error of one reading, degrees.
    pub sigma_deg: f64,
    /// Pre-flight offset to the star cameras (reading − star-camera pointing), degrees;
    /// absent: the `instrument` record's `coarse.<name>.offset_rad` (else 0).
    pub offset_deg: Option<f64>,
    /// σ of the pre-flight offset, degrees.
    pub offset_sigma_deg: f64,
    /// σ of a slowly varying systematic (first-order Gauss–Markov), degrees: it makes
    /// the offset drift between star-camera solutions.
    pub systematic_deg: f64,
    /// Correlation time of the systematic, s.
    pub systematic_time_s: f64,
    /// Without a valid reading for this long the sensor stops counting as working, s.
    pub stale_after_s: f64,
    /// Readings further than this many σ from the stream are rejected.
    pub gate_sigma: f64,
}

impl CoarseSensorConfig {
    fn with(sigma_deg: f64, offset_sigma_deg: f64) -> Self {
        CoarseSensorConfig {
            enabled: true,
            sigma_deg,
            offset_deg: None,
            offset_sigma_deg,
            systematic_deg: 0.0,
            systematic_time_s: 1800.0,
            stale_after_s: 1.0,
            gate_sigma: 5.0,
        }
    }
}

/// Output decimation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RealtimeOutputConfig {
    /// `/realtime/attitude` every this many gyro samples.
    pub attitude_every_samples: u64,
    /// Each `/realtime/sensor/<name>` every this many gyro samples.
    pub sensor_every_samples: u64,
}

impl Default for RealtimeConfig {
    fn default() -> Self {
        RealtimeConfig {
            use_star_cameras: true,
            gyro: GyroConfig::default(),
            star_cameras: StarCamerasConfig::default(),
            gps: GpsConfig::default(),
            horizontal_roll_deg: 0.0,
            magnetometer: CoarseSensorConfig {
                systematic_deg: 2.0,
                ..CoarseSensorConfig::with(1.0, 1.5)
            },
            sun_sensor: CoarseSensorConfig::with(0.2, 0.2),
            clinometer: CoarseSensorConfig::with(0.1, 0.1),
            dgps: CoarseSensorConfig::with(0.3, 0.3),
            elevation_encoder: CoarseSensorConfig {
                // 10 Hz.
                stale_after_s: 0.5,
                ..CoarseSensorConfig::with(0.02, 0.05)
            },
            output: RealtimeOutputConfig::default(),
        }
    }
}

impl Default for GyroConfig {
    fn default() -> Self {
        GyroConfig {
            gyro_box: "A".into(),
            gains: None,
            readout_lag_s: None,
            rotation_deg: None,
            misalignment_deg: None,
            bias_arcsec_s: [0.0; 3],
            axis_error_deg: None,
            bias_sigma_arcsec_s: 20.0,
            angle_random_walk_arcsec_sqrt_s: None,
            learn_in_flight: true,
            bias_walk_arcsec_s_sqrt_s: None,
        }
    }
}

impl Default for StarCamerasConfig {
    fn default() -> Self {
        StarCamerasConfig {
            camera1_alignment_deg: None,
            stale_after_s: 300.0,
            max_latency_s: 30.0,
            offset_window_s: 3.0,
            sigma_floor_arcsec: 0.1,
        }
    }
}

impl Default for GpsConfig {
    fn default() -> Self {
        GpsConfig {
            stale_after_s: 5.0,
            velocity_sigma_m_s: 10.0,
            initial_position: None,
            initial_position_sigma_deg: 1.0,
            frame_refresh_s: 1.0,
        }
    }
}

impl Default for RealtimeOutputConfig {
    fn default() -> Self {
        RealtimeOutputConfig {
            attitude_every_samples: 1,
            sensor_every_samples: 1,
        }
    }
}

/// `Err(Config)` naming `field` unless `value` is finite and `ok`.
fn check(field: &str, value: f64, ok: bool, reason: &str) -> Result<()> {
    if value.is_finite() && ok {
        Ok(())
    } else {
        Err(config_error(
            field,
            format!("{reason}, got {}", Readable(value)),
        ))
    }
}

fn check_angles(field: &str, values: &[f64], limit_deg: f64) -> Result<()> {
    for (i, v) in values.iter().enumerate() {
        check(
            &format!("{field}[{i}]"),
            *v,
            v.abs() <= limit_deg,
            &format!("must be within ±{limit_deg}"),
        )?;
    }
    Ok(())
}

impl RealtimeConfig {
    /// The defaults with a JSON document's fields applied over them (fields absent from
    /// the document keep their defaults, also inside a sensor's section), then validated.
    /// Errors name the field (`magnetometer.sigma_deg`), also an unknown one.
    pub fn from_json_overlay(text: &str) -> Result<Self> {
        Self::from_config_text(&ConfigText::inline(text))
    }

    /// As [`from_json_overlay`](Self::from_json_overlay), from a config file: a syntax
    /// or type error names the file, the line and column in it, and the field.
    pub fn from_config_text(document: &ConfigText) -> Result<Self> {
        let overlay = document.parse()?;
        let mut merged = serde_json::to_value(RealtimeConfig::default())
            .map_err(|e| config_error("(config)", e.to_string()))?;
        merge_json(&mut merged, overlay);
        let config: RealtimeConfig = document.decode_merged(merged)?;
        config.validate()?;
        Ok(config)
    }

    /// The section of a coarse sensor.
    pub fn sensor(&self, kind: CoarseSensorKind) -> &CoarseSensorConfig {
        match kind {
            CoarseSensorKind::Magnetometer => &self.magnetometer,
            CoarseSensorKind::SunSensor => &self.sun_sensor,
            CoarseSensorKind::Clinometer => &self.clinometer,
            CoarseSensorKind::Dgps => &self.dgps,
            CoarseSensorKind::ElevationEncoder => &self.elevation_encoder,
        }
    }

    /// The gyro box named by `gyro.gyro_box`.
    pub fn gyro_box_id(&self) -> Result<GyroBoxId> {
        self.gyro
            .gyro_box
            .parse()
            .map_err(|reason: String| config_error("gyro.gyro_box", reason))
    }

    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<()> {
        self.gyro_box_id()?;
        let g = &self.gyro;
        if let Some(gains) = g.gains {
            for (i, k) in gains.iter().enumerate() {
                check(
                    &format!("gyro.gains[{i}]"),
                    *k,
                    *k > 0.5 && *k < 2.0,
                    "must be in (0.5, 2)",
                )?;
            }
        }
        if let Some(lag) = g.readout_lag_s {
            check(
                "gyro.readout_lag_s",
                lag,
                (0.0..=1.0).contains(&lag),
                "must be in [0, 1] s",
            )?;
        }
        if let Some(r) = g.rotation_deg {
            check_angles("gyro.rotation_deg", &r, 180.0)?;
        }
        if let Some(m) = g.misalignment_deg {
            check_angles("gyro.misalignment_deg", &m, 45.0)?;
        }
        check_angles("gyro.bias_arcsec_s", &g.bias_arcsec_s, 3600.0)?;
        if let Some(a) = g.axis_error_deg {
            check(
                "gyro.axis_error_deg",
                a,
                (0.0..=90.0).contains(&a),
                "must be in [0, 90]",
            )?;
        }
        check(
            "gyro.bias_sigma_arcsec_s",
            g.bias_sigma_arcsec_s,
            g.bias_sigma_arcsec_s >= 0.0,
            "must be finite and ≥ 0",
        )?;
        if let Some(walk) = g.bias_walk_arcsec_s_sqrt_s {
            check(
                "gyro.bias_walk_arcsec_s_sqrt_s",
                walk,
                walk >= 0.0,
                "must be finite and ≥ 0",
            )?;
        }
        if let Some(arw) = g.angle_random_walk_arcsec_sqrt_s {
            check(
                "gyro.angle_random_walk_arcsec_sqrt_s",
                arw,
                arw >= 0.0,
                "must be finite and ≥ 0",
            )?;
        }
        let s = &self.star_cameras;
        if let Some(a) = s.camera1_alignment_deg {
            check_angles("star_cameras.camera1_alignment_deg", &a, 180.0)?;
        }
        for (name, value) in [
            ("star_cameras.stale_after_s", s.stale_after_s),
            ("star_cameras.max_latency_s", s.max_latency_s),
            ("star_cameras.sigma_floor_arcsec", s.sigma_floor_arcsec),
        ] {
            check(name, value, value > 0.0, "must be finite and > 0")?;
        }
        check(
            "star_cameras.max_latency_s",
            s.max_latency_s,
            s.max_latency_s <= 600.0,
            "must be at most 600 s",
        )?;
        check(
            "star_cameras.offset_window_s",
            s.offset_window_s,
            (0.0..=60.0).contains(&s.offset_window_s),
            "must be in [0, 60] s",
        )?;
        let p = &self.gps;
        for (name, value) in [
            ("gps.stale_after_s", p.stale_after_s),
            ("gps.frame_refresh_s", p.frame_refresh_s),
        ] {
            check(name, value, value > 0.0, "must be finite and > 0")?;
        }
        check(
            "gps.velocity_sigma_m_s",
            p.velocity_sigma_m_s,
            p.velocity_sigma_m_s >= 0.0,
            "must be finite and ≥ 0",
        )?;
        check(
            "gps.initial_position_sigma_deg",
            p.initial_position_sigma_deg,
            p.initial_position_sigma_deg >= 0.0,
            "must be finite and ≥ 0",
        )?;
        if let Some([lat, lon, alt]) = p.initial_position {
            check(
                "gps.initial_position[0]",
                lat,
                lat.abs() <= 90.0,
                "latitude within ±90°",
            )?;
            check(
                "gps.initial_position[1]",
                lon,
                lon.abs() <= 360.0,
                "longitude within ±360°",
            )?;
            check(
                "gps.initial_position[2]",
                alt,
                alt.abs() < 1e6,
                "altitude within ±1000 km",
            )?;
        }
        check(
            "horizontal_roll_deg",
            self.horizontal_roll_deg,
            self.horizontal_roll_deg.abs() <= 180.0,
            "must be within ±180",
        )?;
        for kind in CoarseSensorKind::ALL {
            self.sensor(kind).validate(kind.name())?;
        }
        let o = &self.output;
        for (name, value) in [
            ("output.attitude_every_samples", o.attitude_every_samples),
            ("output.sensor_every_samples", o.sensor_every_samples),
        ] {
            if value == 0 {
                return Err(config_error(name, "must be ≥ 1"));
            }
        }
        Ok(())
    }

    /// The estimator's settings: this config over what the log knew before flight.
    /// `notes` says where a value came from when it matters (R assumed identity, an
    /// offset missing from `instrument`).
    pub fn settings(&self, preflight: &Preflight) -> Result<Settings> {
        self.validate()?;
        let mut notes = Vec::new();
        let g = &self.gyro;
        let gains = match (g.gains, preflight.gains) {
            (Some(k), _) | (None, Some(k)) => k,
            (None, None) => {
                notes.push("gyro gains: none in the config or `instrument`; 1 assumed".into());
                [1.0; 3]
            }
        };
        let readout_lag_s = match (g.readout_lag_s, preflight.readout_lag_s) {
            (Some(l), _) | (None, Some(l)) => l,
            (None, None) => {
                notes.push("gyro readout lag: none in the config or `instrument`; 0".into());
                0.0
            }
        };
        if g.rotation_deg.is_none() {
            notes.push(format!(
                "gyro rotation R: unknown before flight, identity assumed (the flight computer \
                 had only pre-flight knowledge); the error model allows for it{}",
                if g.learn_in_flight && self.use_star_cameras {
                    ", and the az/el increments are re-scaled in flight from star-camera pairs"
                } else {
                    ""
                }
            ));
        }
        let geometry = GyroGeometry {
            misalignment: MisalignmentAngles::from_array(
                g.misalignment_deg.unwrap_or([0.0; 3]).map(deg_to_rad),
            ),
            rotation: RotationAngles::from_array(
                g.rotation_deg.unwrap_or([0.0; 3]).map(deg_to_rad),
            ),
        };
        let gyro_box = GyroBox::new(geometry, gains);
        let axis_error_deg = g.axis_error_deg.unwrap_or(if g.rotation_deg.is_some() {
            3f64.sqrt() * 0.5
        } else {
            3f64.sqrt() * 10.0
        });
        let arw_rad_sqrt_s = match g.angle_random_walk_arcsec_sqrt_s {
            Some(a) => arcsec_to_rad(a),
            // The white-noise density is the angle random walk, whatever the rate.
            None => preflight.white_noise_rad_s_per_sqrt_hz.unwrap_or(0.0),
        };
        let mut camera_alignment_rad = preflight.camera_alignment_rad.clone();
        if let Some(a) = self.star_cameras.camera1_alignment_deg {
            camera_alignment_rad.insert(1, a.map(deg_to_rad));
        }
        let mut sensors = BTreeMap::new();
        for kind in CoarseSensorKind::ALL {
            let c = self.sensor(kind);
            let offset_rad = match (c.offset_deg, preflight.coarse_offsets_rad.get(kind.name())) {
                (Some(o), _) => deg_to_rad(o),
                (None, Some(o)) => *o,
                (None, None) => {
                    if c.enabled {
                        notes.push(format!(
                            "{}: no pre-flight offset in the config or `instrument`; 0 assumed",
                            kind.name()
                        ));
                    }
                    0.0
                }
            };
            let systematic_rad = deg_to_rad(c.systematic_deg);
            sensors.insert(
                kind.name().to_string(),
                SensorSettings {
                    enabled: c.enabled,
                    sigma_rad: deg_to_rad(c.sigma_deg),
                    offset_rad,
                    offset_sigma_rad: deg_to_rad(c.offset_sigma_deg).hypot(systematic_rad),
                    offset_drift_rad2_s: 2.0 * systematic_rad * systematic_rad
                        / c.systematic_time_s,
                    stale_after_s: c.stale_after_s,
                    gate_sigma: c.gate_sigma,
                },
            );
        }
        let axis_error_rad = deg_to_rad(axis_error_deg);
        let p = &self.gps;
        Ok(Settings {
            use_star_cameras: self.use_star_cameras,
            gyro_box,
            gyro_bias_rad_s: g.bias_arcsec_s.map(arcsec_to_rad),
            readout_lag_s,
            gain_error: 1.0 - axis_error_rad.cos(),
            cross_coupling: axis_error_rad.sin(),
            bias_sigma_rad_s: arcsec_to_rad(g.bias_sigma_arcsec_s),
            bias_walk_rad_s_sqrt_s: g
                .bias_walk_arcsec_s_sqrt_s
                .map(arcsec_to_rad)
                .or(preflight.bias_random_walk_rad_s_per_sqrt_s)
                .unwrap_or(arcsec_to_rad(0.1)),
            learn_gyros_in_flight: g.learn_in_flight,
            arw_rad_sqrt_s,
            camera_alignment_rad,
            star_stale_after_s: self.star_cameras.stale_after_s,
            max_latency_s: self.star_cameras.max_latency_s,
            offset_window_s: self.star_cameras.offset_window_s,
            star_sigma_floor_rad: arcsec_to_rad(self.star_cameras.sigma_floor_arcsec),
            gps_stale_after_s: p.stale_after_s,
            gps_velocity_sigma_m_s: p.velocity_sigma_m_s,
            initial_observer: p
                .initial_position
                .map(|[lat, lon, alt]| Observer::from_deg(lat, lon, alt)),
            initial_position_sigma_rad: deg_to_rad(p.initial_position_sigma_deg),
            frame_refresh_s: p.frame_refresh_s,
            horizontal_roll_rad: deg_to_rad(self.horizontal_roll_deg),
            sensors,
            notes,
        })
    }
}

impl CoarseSensorConfig {
    /// Checks every field; errors name `{prefix}.field`.
    pub fn validate(&self, prefix: &str) -> Result<()> {
        let f = |name: &str| format!("{prefix}.{name}");
        check(
            &f("sigma_deg"),
            self.sigma_deg,
            self.sigma_deg > 0.0 && self.sigma_deg <= 90.0,
            "must be in (0, 90]",
        )?;
        if let Some(o) = self.offset_deg {
            check(&f("offset_deg"), o, o.abs() <= 180.0, "must be within ±180")?;
        }
        check(
            &f("offset_sigma_deg"),
            self.offset_sigma_deg,
            (0.0..=180.0).contains(&self.offset_sigma_deg),
            "must be in [0, 180]",
        )?;
        check(
            &f("systematic_deg"),
            self.systematic_deg,
            (0.0..=180.0).contains(&self.systematic_deg),
            "must be in [0, 180]",
        )?;
        check(
            &f("systematic_time_s"),
            self.systematic_time_s,
            self.systematic_time_s > 0.0,
            "must be finite and > 0",
        )?;
        check(
            &f("stale_after_s"),
            self.stale_after_s,
            self.stale_after_s > 0.0,
            "must be finite and > 0",
        )?;
        check(
            &f("gate_sigma"),
            self.gate_sigma,
            self.gate_sigma >= 1.0,
            "must be finite and ≥ 1",
        )
    }
}

/// Applies `overlay`'s fields over `base`, recursively for objects.
fn merge_json(base: &mut serde_json::Value, overlay: serde_json::Value) {
    match (base, overlay) {
        (serde_json::Value::Object(b), serde_json::Value::Object(o)) => {
            for (key, value) in o {
                match b.get_mut(&key) {
                    Some(slot) => merge_json(slot, value),
                    None => {
                        b.insert(key, value);
                    }
                }
            }
        }
        (slot, value) => *slot = value,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_and_partial_sections_keep_their_defaults() {
        RealtimeConfig::default()
            .validate()
            .expect("defaults valid");
        let c = RealtimeConfig::from_json_overlay(r#"{"magnetometer": {"sigma_deg": 2.0}}"#)
            .expect("overlay");
        assert!((c.magnetometer.sigma_deg - 2.0).abs() < 1e-15);
        // The rest of the section keeps the magnetometer's own defaults.
        assert!((c.magnetometer.systematic_deg - 2.0).abs() < 1e-15);
        assert!((c.magnetometer.offset_sigma_deg - 1.5).abs() < 1e-15);
        assert!((c.elevation_encoder.sigma_deg - 0.02).abs() < 1e-15);
    }

    #[test]
    fn errors_name_the_field() {
        let cases = [
            (r#"{"magnetometer": {"sigma": 1}}"#, "magnetometer"),
            (r#"{"dgps": {"sigma_deg": -1}}"#, "dgps.sigma_deg"),
            (r#"{"gyro": {"gyro_box": "C"}}"#, "gyro.gyro_box"),
            (
                r#"{"gyro": {"rotation_deg": [0, 500, 0]}}"#,
                "gyro.rotation_deg[1]",
            ),
            (r#"{"gps": {"stale_after_s": 0}}"#, "gps.stale_after_s"),
            (
                r#"{"output": {"sensor_every_samples": 0}}"#,
                "output.sensor_every_samples",
            ),
            (
                r#"{"star_cameras": {"max_latency_s": 1e9}}"#,
                "star_cameras.max_latency_s",
            ),
            (r#"{"unknown_section": 1}"#, "unknown_section"),
        ];
        for (text, field) in cases {
            let err = RealtimeConfig::from_json_overlay(text).expect_err(text);
            let message = err.to_string();
            assert!(message.contains(field), "{text}: {message}");
        }
    }

    #[test]
    fn settings_take_the_instrument_unless_the_config_says() {
        let mut preflight = Preflight {
            gains: Some([1.001, 1.0, 0.999]),
            readout_lag_s: Some(0.038),
            white_noise_rad_s_per_sqrt_hz: Some(arcsec_to_rad(40.0 / 100.16f64.sqrt())),
            ..Preflight::default()
        };
        preflight
            .coarse_offsets_rad
            .insert("dgps".into(), deg_to_rad(1.3));
        let s = RealtimeConfig::default()
            .settings(&preflight)
            .expect("settings");
        assert!((s.readout_lag_s - 0.038).abs() < 1e-15);
        assert!((s.gyro_box.gains[0] - 1.001).abs() < 1e-15);
        let dgps = s.sensor(CoarseSensorKind::Dgps).expect("dgps");
        assert!((dgps.offset_rad - deg_to_rad(1.3)).abs() < 1e-15);
        // Missing offsets are noted; R assumed identity is noted.
        assert!(s.notes.iter().any(|n| n.contains("magnetometer")));
        assert!(s.notes.iter().any(|n| n.contains("identity")));
        // The density is the ARW: 40″/s per sample at 100.16 Hz is 4.0″/√s.
        assert!((s.arw_rad_sqrt_s / arcsec_to_rad(4.0) - 1.0).abs() < 0.01);
        let config = RealtimeConfig::from_json_overlay(
            r#"{"gyro": {"readout_lag_s": 0.01, "rotation_deg": [1, 2, 3]}, "dgps": {"offset_deg": 0.5}}"#,
        )
        .expect("overlay");
        let s = config.settings(&preflight).expect("settings");
        assert!((s.readout_lag_s - 0.01).abs() < 1e-15);
        let dgps = s.sensor(CoarseSensorKind::Dgps).expect("dgps");
        assert!((dgps.offset_rad - deg_to_rad(0.5)).abs() < 1e-15);
        // R given: the geometry error model shrinks to the misalignment's.
        assert!(s.cross_coupling < 0.02, "{}", s.cross_coupling);
        assert!(!s.notes.iter().any(|n| n.contains("identity")));
    }
}
