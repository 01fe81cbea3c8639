//! Coarse pointing sensors (paper §2, fig. 2): magnetometer, sun sensor, clinometer,
//! differential GPS and elevation encoder, each a small streaming model that reads the
//! true horizontal pointing at its own rate.
//!
//! Every sensor reads `truth + offset + error` in its own frame (the `CoarseReading`
//! schema: "before its offset to the star cameras is applied"). `offset_deg` is the true
//! offset; the pre-flight calibration is off by `preflight_offset_error_deg`, so what
//! `instrument` records is [`CoarseSensor::instrument_offset_rad`] = offset + error (the
//! paper re-fits the offsets in flight from the star cameras). The paper plots the
//! sensors' in-flight accuracy (fig. 2) without quoting numbers; the defaults below are
//! plausible values of that order, each documented:
//!
//! | sensor | reads | σ (white) | other | default rate |
//! |---|---|---|---|---|
//! | magnetometer | azimuth | 1° | slow systematic 2° (Gauss–Markov, 30 min) | 5 Hz |
//! | sun sensor | azimuth | 0.2° | only with the sun within ±30° of its boresight azimuth | 5 Hz |
//! | clinometer | elevation | 0.1° | reads the apparent vertical: pendulation shows in full | 5 Hz |
//! | dgps | azimuth | 0.3° | drops out 30 % of the time, 10 min on average | 5 Hz |
//! | elevation encoder | elevation relative to the outer frame | 0.02° | gondola pitch shows in full | 10 Hz |
//!
//! Readings come at the first call at or after each `k / rate_hz`; between them
//! [`CoarseSensor::sample`] returns `None`. Out of coverage or during a dropout the
//! reading has no values and `valid = false`.

use rand::{Rng, RngExt};
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use crate::Error;
use crate::model::sensor::{CoarseReading, CoarseSensorKind};
use crate::model::units::{deg_to_rad, wrap_pi, wrap_two_pi};
use crate::validate::Readable;

/// The true pointing in the observer's horizontal frame, as the orchestration supplies it.
#[derive(Copy, Clone, Debug, Default, PartialEq)]
pub struct HorizontalTruth {
    /// Azimuth of the boresight, from north through east.
    pub az_rad: f64,
    /// Elevation of the boresight.
    pub el_rad: f64,
    /// Roll about the boresight (0: image-up toward the zenith).
    pub roll_rad: f64,
    /// Azimuth of the sun.
    pub sun_az_rad: f64,
    /// Elevation of the sun.
    pub sun_el_rad: f64,
    /// Pitch of the outer frame (gondola) from level about the elevation axis, positive
    /// raising the boresight (pendulation; 0 if not simulated). The encoder reads
    /// `el − pitch`; so does the clinometer, to its `pendulation_coupling`.
    pub gondola_pitch_rad: f64,
}

/// The magnetometer: azimuth, noisy, with a slowly varying systematic (local fields,
/// the weak horizontal field near the magnetic pole).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MagnetometerConfig {
    pub enabled: bool,
    /// Readings per second.
    pub rate_hz: f64,
    /// White error per reading, degrees.
    pub sigma_deg: f64,
    /// σ of the slowly varying systematic (first-order Gauss–Markov), degrees.
    pub systematic_deg: f64,
    /// Correlation time of the systematic, s.
    pub systematic_time_s: f64,
    /// True offset to the star cameras, degrees.
    pub offset_deg: f64,
    /// Error of the pre-flight offset calibration, degrees.
    pub preflight_offset_error_deg: f64,
}

impl Default for MagnetometerConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            rate_hz: 5.0,
            sigma_deg: 1.0,
            systematic_deg: 2.0,
            systematic_time_s: 1800.0,
            offset_deg: 3.0,
            preflight_offset_error_deg: 1.5,
        }
    }
}

/// The sun sensor: azimuth from the sun's direction, only when the sun is in view.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SunSensorConfig {
    pub enabled: bool,
    /// Readings per second.
    pub rate_hz: f64,
    /// White error per reading, degrees.
    pub sigma_deg: f64,
    /// True offset to the star cameras, degrees.
    pub offset_deg: f64,
    /// Error of the pre-flight offset calibration, degrees.
    pub preflight_offset_error_deg: f64,
    /// Azimuth of the sensor's boresight relative to the telescope's, degrees (180: it
    /// looks away from the telescope, which avoids the sun).
    pub mount_az_deg: f64,
    /// Valid only with the sun within ±this of the sensor's boresight azimuth, degrees.
    pub half_width_deg: f64,
    /// Valid only with the sun at least this high, degrees.
    pub min_sun_el_deg: f64,
    /// Valid only with the sun at most this high, degrees.
    pub max_sun_el_deg: f64,
}

impl Default for SunSensorConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            rate_hz: 5.0,
            sigma_deg: 0.2,
            offset_deg: 0.5,
            preflight_offset_error_deg: 0.2,
            mount_az_deg: 180.0,
            half_width_deg: 30.0,
            min_sun_el_deg: 0.0,
            max_sun_el_deg: 60.0,
        }
    }
}

/// The clinometer: elevation against the apparent vertical.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClinometerConfig {
    pub enabled: bool,
    /// Readings per second.
    pub rate_hz: f64,
    /// White error per reading, degrees.
    pub sigma_deg: f64,
    /// True offset to the star cameras, degrees.
    pub offset_deg: f64,
    /// Error of the pre-flight offset calibration, degrees.
    pub preflight_offset_error_deg: f64,
    /// The share of the gondola's pitch the clinometer does not see: it reads
    /// `el − coupling·pitch` (1: the apparent vertical swings with the pendulum).
    pub pendulation_coupling: f64,
}

impl Default for ClinometerConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            rate_hz: 5.0,
            sigma_deg: 0.1,
            offset_deg: 0.3,
            preflight_offset_error_deg: 0.1,
            pendulation_coupling: 1.0,
        }
    }
}

/// The differential GPS: heading, with dropouts (it had no coverage at float, §2).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DgpsConfig {
    pub enabled: bool,
    /// Readings per second.
    pub rate_hz: f64,
    /// White error per reading, degrees.
    pub sigma_deg: f64,
    /// True offset to the star cameras, degrees.
    pub offset_deg: f64,
    /// Error of the pre-flight offset calibration, degrees.
    pub preflight_offset_error_deg: f64,
    /// Fraction of the time without a solution, [0, 1] (1: never valid).
    pub dropout_fraction: f64,
    /// Mean length of a dropout, s.
    pub mean_dropout_s: f64,
}

impl Default for DgpsConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            rate_hz: 5.0,
            sigma_deg: 0.3,
            offset_deg: 1.0,
            preflight_offset_error_deg: 0.3,
            dropout_fraction: 0.3,
            mean_dropout_s: 600.0,
        }
    }
}

/// The elevation encoder on the inner frame's trunnion: elevation relative to the outer
/// frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ElevationEncoderConfig {
    pub enabled: bool,
    /// Readings per second.
    pub rate_hz: f64,
    /// White error per reading, degrees.
    pub sigma_deg: f64,
    /// True offset to the star cameras, degrees.
    pub offset_deg: f64,
    /// Error of the pre-flight offset calibration, degrees.
    pub preflight_offset_error_deg: f64,
}

impl Default for ElevationEncoderConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            rate_hz: 10.0,
            sigma_deg: 0.02,
            offset_deg: 0.5,
            preflight_offset_error_deg: 0.05,
        }
    }
}

/// All coarse sensors.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CoarseConfig {
    pub magnetometer: MagnetometerConfig,
    pub sun_sensor: SunSensorConfig,
    pub clinometer: ClinometerConfig,
    pub dgps: DgpsConfig,
    pub elevation_encoder: ElevationEncoderConfig,
}

/// Where a sensor can read.
#[derive(Copy, Clone, Debug, PartialEq)]
enum Coverage {
    Always,
    /// The sun within `half_width` of `az + mount_az` and between the two elevations.
    Sun {
        mount_az_rad: f64,
        half_width_rad: f64,
        min_sun_el_rad: f64,
        max_sun_el_rad: f64,
    },
    /// A two-state Markov chain: down a `fraction` of the time, for `mean_down_s` on
    /// average.
    Dropouts {
        fraction: f64,
        mean_down_s: f64,
    },
}

/// What a sensor reads.
#[derive(Copy, Clone, Debug, PartialEq)]
enum Quantity {
    Azimuth,
    /// `el − pitch_coupling·pitch`.
    Elevation {
        pitch_coupling: f64,
    },
}

/// A sensor's model in radians, from its config.
#[derive(Copy, Clone, Debug, PartialEq)]
struct SensorSpec {
    enabled: bool,
    rate_hz: f64,
    sigma_rad: f64,
    offset_rad: f64,
    preflight_error_rad: f64,
    systematic_rad: f64,
    systematic_time_s: f64,
    quantity: Quantity,
    coverage: Coverage,
}

/// The fields every sensor has, checked under `prefix`.
fn validate_common(
    prefix: &str,
    rate_hz: f64,
    sigma_deg: f64,
    offset_deg: f64,
    preflight_offset_error_deg: f64,
) -> Result<(), Error> {
    check(
        prefix,
        "rate_hz",
        rate_hz,
        rate_hz > 0.0,
        "must be finite and > 0",
    )?;
    check(
        prefix,
        "sigma_deg",
        sigma_deg,
        sigma_deg >= 0.0,
        "must be finite and ≥ 0",
    )?;
    check(
        prefix,
        "offset_deg",
        offset_deg,
        offset_deg.abs() <= 180.0,
        "must be within ±180",
    )?;
    check(
        prefix,
        "preflight_offset_error_deg",
        preflight_offset_error_deg,
        preflight_offset_error_deg.abs() <= 180.0,
        "must be within ±180",
    )
}

/// `Err(Config)` naming `{prefix}.{name}` unless `value` is finite and `ok`.
fn check(prefix: &str, name: &str, value: f64, ok: bool, reason: &str) -> Result<(), Error> {
    if value.is_finite() && ok {
        Ok(())
    } else {
        Err(Error::Config {
            field: format!("{prefix}.{name}"),
            reason: format!("{reason}, got {}", Readable(value)),
        })
    }
}

impl MagnetometerConfig {
    /// Checks every field; errors name `{prefix}.field`.
    pub fn validate(&self, prefix: &str) -> Result<(), Error> {
        validate_common(
            prefix,
            self.rate_hz,
            self.sigma_deg,
            self.offset_deg,
            self.preflight_offset_error_deg,
        )?;
        let s = self.systematic_deg;
        check(
            prefix,
            "systematic_deg",
            s,
            s >= 0.0,
            "must be finite and ≥ 0",
        )?;
        let tau = self.systematic_time_s;
        check(
            prefix,
            "systematic_time_s",
            tau,
            tau > 0.0,
            "must be finite and > 0",
        )
    }

    fn spec(&self) -> SensorSpec {
        SensorSpec {
            enabled: self.enabled,
            rate_hz: self.rate_hz,
            sigma_rad: deg_to_rad(self.sigma_deg),
            offset_rad: deg_to_rad(self.offset_deg),
            preflight_error_rad: deg_to_rad(self.preflight_offset_error_deg),
            systematic_rad: deg_to_rad(self.systematic_deg),
            systematic_time_s: self.systematic_time_s,
            quantity: Quantity::Azimuth,
            coverage: Coverage::Always,
        }
    }
}

impl SunSensorConfig {
    /// Checks every field; errors name `{prefix}.field`.
    pub fn validate(&self, prefix: &str) -> Result<(), Error> {
        validate_common(
            prefix,
            self.rate_hz,
            self.sigma_deg,
            self.offset_deg,
            self.preflight_offset_error_deg,
        )?;
        let m = self.mount_az_deg;
        check(
            prefix,
            "mount_az_deg",
            m,
            m.abs() <= 360.0,
            "must be within ±360",
        )?;
        let w = self.half_width_deg;
        check(
            prefix,
            "half_width_deg",
            w,
            (0.0..=180.0).contains(&w),
            "must be in [0, 180]",
        )?;
        let lo = self.min_sun_el_deg;
        check(
            prefix,
            "min_sun_el_deg",
            lo,
            lo.abs() <= 90.0,
            "must be within ±90",
        )?;
        let hi = self.max_sun_el_deg;
        check(
            prefix,
            "max_sun_el_deg",
            hi,
            hi.abs() <= 90.0 && hi >= lo,
            "must be within ±90 and ≥ min_sun_el_deg",
        )
    }

    fn spec(&self) -> SensorSpec {
        SensorSpec {
            enabled: self.enabled,
            rate_hz: self.rate_hz,
            sigma_rad: deg_to_rad(self.sigma_deg),
            offset_rad: deg_to_rad(self.offset_deg),
            preflight_error_rad: deg_to_rad(self.preflight_offset_error_deg),
            systematic_rad: 0.0,
            systematic_time_s: 1.0,
            quantity: Quantity::Azimuth,
            coverage: Coverage::Sun {
                mount_az_rad: deg_to_rad(self.mount_az_deg),
                half_width_rad: deg_to_rad(self.half_width_deg),
                min_sun_el_rad: deg_to_rad(self.min_sun_el_deg),
                max_sun_el_rad: deg_to_rad(self.max_sun_el_deg),
            },
        }
    }
}

impl ClinometerConfig {
    /// Checks every field; errors name `{prefix}.field`.
    pub fn validate(&self, prefix: &str) -> Result<(), Error> {
        validate_common(
            prefix,
            self.rate_hz,
            self.sigma_deg,
            self.offset_deg,
            self.preflight_offset_error_deg,
        )?;
        let c = self.pendulation_coupling;
        check(
            prefix,
            "pendulation_coupling",
            c,
            c.abs() <= 10.0,
            "must be within ±10",
        )
    }

    fn spec(&self) -> SensorSpec {
        SensorSpec {
            enabled: self.enabled,
            rate_hz: self.rate_hz,
            sigma_rad: deg_to_rad(self.sigma_deg),
            offset_rad: deg_to_rad(self.offset_deg),
            preflight_error_rad: deg_to_rad(self.preflight_offset_error_deg),
            systematic_rad: 0.0,
            systematic_time_s: 1.0,
            quantity: Quantity::Elevation {
                pitch_coupling: self.pendulation_coupling,
            },
            coverage: Coverage::Always,
        }
    }
}

impl DgpsConfig {
    /// Checks every field; errors name `{prefix}.field`.
    pub fn validate(&self, prefix: &str) -> Result<(), Error> {
        validate_common(
            prefix,
            self.rate_hz,
            self.sigma_deg,
            self.offset_deg,
            self.preflight_offset_error_deg,
        )?;
        let p = self.dropout_fraction;
        check(
            prefix,
            "dropout_fraction",
            p,
            (0.0..=1.0).contains(&p),
            "must be in [0, 1]",
        )?;
        let d = self.mean_dropout_s;
        check(
            prefix,
            "mean_dropout_s",
            d,
            d > 0.0,
            "must be finite and > 0",
        )
    }

    fn spec(&self) -> SensorSpec {
        SensorSpec {
            enabled: self.enabled,
            rate_hz: self.rate_hz,
            sigma_rad: deg_to_rad(self.sigma_deg),
            offset_rad: deg_to_rad(self.offset_deg),
            preflight_error_rad: deg_to_rad(self.preflight_offset_error_deg),
            systematic_rad: 0.0,
            systematic_time_s: 1.0,
            quantity: Quantity::Azimuth,
            coverage: Coverage::Dropouts {
                fraction: self.dropout_fraction,
                mean_down_s: self.mean_dropout_s,
            },
        }
    }
}

impl ElevationEncoderConfig {
    /// Checks every field; errors name `{prefix}.field`.
    pub fn validate(&self, prefix: &str) -> Result<(), Error> {
        validate_common(
            prefix,
            self.rate_hz,
            self.sigma_deg,
            self.offset_deg,
            self.preflight_offset_error_deg,
        )
    }

    fn spec(&self) -> SensorSpec {
        SensorSpec {
            enabled: self.enabled,
            rate_hz: self.rate_hz,
            sigma_rad: deg_to_rad(self.sigma_deg),
            offset_rad: deg_to_rad(self.offset_deg),
            preflight_error_rad: deg_to_rad(self.preflight_offset_error_deg),
            systematic_rad: 0.0,
            systematic_time_s: 1.0,
            quantity: Quantity::Elevation {
                pitch_coupling: 1.0,
            },
            coverage: Coverage::Always,
        }
    }
}

impl CoarseConfig {
    /// Checks every sensor; errors name `{prefix}.<sensor>.field`.
    pub fn validate(&self, prefix: &str) -> Result<(), Error> {
        self.magnetometer
            .validate(&format!("{prefix}.magnetometer"))?;
        self.sun_sensor.validate(&format!("{prefix}.sun_sensor"))?;
        self.clinometer.validate(&format!("{prefix}.clinometer"))?;
        self.dgps.validate(&format!("{prefix}.dgps"))?;
        self.elevation_encoder
            .validate(&format!("{prefix}.elevation_encoder"))
    }

    fn spec(&self, kind: CoarseSensorKind) -> SensorSpec {
        match kind {
            CoarseSensorKind::Magnetometer => self.magnetometer.spec(),
            CoarseSensorKind::SunSensor => self.sun_sensor.spec(),
            CoarseSensorKind::Clinometer => self.clinometer.spec(),
            CoarseSensorKind::Dgps => self.dgps.spec(),
            CoarseSensorKind::ElevationEncoder => self.elevation_encoder.spec(),
        }
    }
}

/// One coarse sensor's streaming model.
#[derive(Clone, Debug)]
pub struct CoarseSensor {
    kind: CoarseSensorKind,
    spec: SensorSpec,
    /// Index of the next reading slot, at `next_slot / rate_hz`.
    next_slot: u64,
    /// Time of the last reading, s, once there is one.
    last_t_s: Option<f64>,
    /// The systematic error's current value.
    systematic_rad: f64,
    /// Whether the sensor is in a dropout.
    dropped: bool,
}

impl CoarseSensor {
    /// The `kind` sensor of `config` (its part validated).
    pub fn new(kind: CoarseSensorKind, config: &CoarseConfig) -> Result<Self, Error> {
        config.validate("coarse")?;
        Ok(Self {
            kind,
            spec: config.spec(kind),
            next_slot: 0,
            last_t_s: None,
            systematic_rad: 0.0,
            dropped: false,
        })
    }

    /// The enabled sensors of `config`, in [`CoarseSensorKind::ALL`] order.
    pub fn all_enabled(config: &CoarseConfig) -> Result<Vec<CoarseSensor>, Error> {
        let mut sensors = Vec::new();
        for kind in CoarseSensorKind::ALL {
            let sensor = CoarseSensor::new(kind, config)?;
            if sensor.spec.enabled {
                sensors.push(sensor);
            }
        }
        Ok(sensors)
    }

    /// Which sensor this is.
    pub fn kind(&self) -> CoarseSensorKind {
        self.kind
    }

    /// The offset `instrument` records: the true offset plus the pre-flight error, rad.
    pub fn instrument_offset_rad(&self) -> f64 {
        self.spec.offset_rad + self.spec.preflight_error_rad
    }

    /// The true offset, rad (what `truth` records).
    pub fn true_offset_rad(&self) -> f64 {
        self.spec.offset_rad
    }

    /// A reading if one is due at `t_s` (seconds since the simulation start), else `None`.
    /// Call it at every tick with increasing `t_s`.
    pub fn sample(
        &mut self,
        rng: &mut impl Rng,
        t_s: f64,
        truth: &HorizontalTruth,
    ) -> Option<CoarseReading> {
        if !self.spec.enabled || t_s < self.next_slot as f64 / self.spec.rate_hz {
            return None;
        }
        self.next_slot = (t_s * self.spec.rate_hz).floor() as u64 + 1;
        let elapsed_s = self.last_t_s.map(|last| t_s - last);
        self.last_t_s = Some(t_s);
        self.advance_states(rng, elapsed_s);
        let noise_z: f64 = rng.sample(StandardNormal);
        if !self.covered(truth) {
            return Some(CoarseReading::INVALID);
        }
        let error_rad = self.spec.offset_rad + self.systematic_rad + self.spec.sigma_rad * noise_z;
        Some(match self.spec.quantity {
            Quantity::Azimuth => CoarseReading {
                az_rad: Some(wrap_two_pi(truth.az_rad + error_rad)),
                el_rad: None,
                valid: true,
            },
            Quantity::Elevation { pitch_coupling } => CoarseReading {
                az_rad: None,
                el_rad: Some(truth.el_rad - pitch_coupling * truth.gondola_pitch_rad + error_rad),
                valid: true,
            },
        })
    }

    /// Steps the systematic (exact Gauss–Markov transition) and the dropout chain over
    /// `elapsed_s`, or draws them from their stationary laws at the first reading.
    fn advance_states(&mut self, rng: &mut impl Rng, elapsed_s: Option<f64>) {
        let z: f64 = rng.sample(StandardNormal);
        let u: f64 = rng.random();
        let sigma = self.spec.systematic_rad;
        match elapsed_s {
            None => self.systematic_rad = sigma * z,
            Some(dt_s) => {
                let decay = (-dt_s / self.spec.systematic_time_s).exp();
                self.systematic_rad =
                    decay * self.systematic_rad + sigma * (1.0 - decay * decay).sqrt() * z;
            }
        }
        if let Coverage::Dropouts {
            fraction,
            mean_down_s,
        } = self.spec.coverage
        {
            self.dropped = u < dropout_probability(fraction, mean_down_s, self.dropped, elapsed_s);
        }
    }

    /// Whether the sensor can read now (sun in view, not dropped out).
    fn covered(&self, truth: &HorizontalTruth) -> bool {
        match self.spec.coverage {
            Coverage::Always => true,
            Coverage::Sun {
                mount_az_rad,
                half_width_rad,
                min_sun_el_rad,
                max_sun_el_rad,
            } => {
                let relative_rad = wrap_pi(truth.sun_az_rad - (truth.az_rad + mount_az_rad));
                relative_rad.abs() <= half_width_rad
                    && (min_sun_el_rad..=max_sun_el_rad).contains(&truth.sun_el_rad)
            }
            Coverage::Dropouts { .. } => !self.dropped,
        }
    }
}

/// The probability of being down after `elapsed_s` for the two-state chain that is down
/// a `fraction` p of the time for `mean_down_s` on average: with the total rate
/// `λ = 1/mean_down + 1/mean_up = 1/((1 − p)·mean_down)`,
/// `P(down | down) = p + (1 − p)·e^(−λt)`, `P(down | up) = p·(1 − e^(−λt))`, and `p` at
/// the first reading.
fn dropout_probability(
    fraction: f64,
    mean_down_s: f64,
    dropped: bool,
    elapsed_s: Option<f64>,
) -> f64 {
    if fraction >= 1.0 || fraction <= 0.0 {
        return fraction.clamp(0.0, 1.0);
    }
    let Some(dt_s) = elapsed_s else {
        return fraction;
    };
    let persistence = (-dt_s / ((1.0 - fraction) * mean_down_s)).exp();
    if dropped {
        fraction + (1.0 - fraction) * persistence
    } else {
        fraction * (1.0 - persistence)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::units::rad_to_deg;
    use crate::sim::rng::{Stream, stream_rng};

    const TICK_HZ: f64 = 100.16;

    /// Runs `kind` at 100.16 Hz ticks for `duration_s` with `truth_at(t_s)`.
    fn run(
        config: &CoarseConfig,
        kind: CoarseSensorKind,
        duration_s: f64,
        seed: u64,
        truth_at: impl Fn(f64) -> HorizontalTruth,
    ) -> Vec<(f64, HorizontalTruth, CoarseReading)> {
        let mut sensor = CoarseSensor::new(kind, config).expect("valid");
        let mut rng = stream_rng(seed, Stream::Coarse(kind.index()));
        let ticks = (duration_s * TICK_HZ) as u64;
        (0..ticks)
            .filter_map(|k| {
                let t_s = k as f64 / TICK_HZ;
                let truth = truth_at(t_s);
                sensor
                    .sample(&mut rng, t_s, &truth)
                    .map(|reading| (t_s, truth, reading))
            })
            .collect()
    }

    fn steady(t_s: f64) -> HorizontalTruth {
        HorizontalTruth {
            az_rad: wrap_two_pi(0.01 * t_s),
            el_rad: deg_to_rad(54.0),
            sun_az_rad: 1.0,
            sun_el_rad: deg_to_rad(20.0),
            ..HorizontalTruth::default()
        }
    }

    /// Mean and σ of the valid readings' errors, degrees.
    fn error_stats(readings: &[(f64, HorizontalTruth, CoarseReading)]) -> (f64, f64, usize) {
        let errors: Vec<f64> = readings
            .iter()
            .filter(|r| r.2.valid)
            .map(
                |(_, truth, reading)| match (reading.az_rad, reading.el_rad) {
                    (Some(az), None) => rad_to_deg(wrap_pi(az - truth.az_rad)),
                    (None, Some(el)) => rad_to_deg(el - truth.el_rad),
                    other => panic!("a sensor reads one angle: {other:?}"),
                },
            )
            .collect();
        let n = errors.len() as f64;
        let mean = errors.iter().sum::<f64>() / n;
        let var = errors.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / n;
        (mean, var.sqrt(), errors.len())
    }

    #[test]
    fn error_statistics_match_config() {
        let mut config = CoarseConfig::default();
        config.magnetometer.systematic_deg = 0.0;
        config.dgps.dropout_fraction = 0.0;
        config.sun_sensor.half_width_deg = 180.0;
        let cases = [
            (CoarseSensorKind::Magnetometer, 3.0, 1.0),
            (CoarseSensorKind::SunSensor, 0.5, 0.2),
            (CoarseSensorKind::Clinometer, 0.3, 0.1),
            (CoarseSensorKind::Dgps, 1.0, 0.3),
            (CoarseSensorKind::ElevationEncoder, 0.5, 0.02),
        ];
        for (kind, offset_deg, sigma_deg) in cases {
            let readings = run(&config, kind, 2000.0, 1, steady);
            let (mean, sigma, n) = error_stats(&readings);
            let rate_hz = if kind == CoarseSensorKind::ElevationEncoder {
                10.0
            } else {
                5.0
            };
            assert!(
                (n as f64 - 2000.0 * rate_hz).abs() <= 1.0,
                "{}: {n} readings",
                kind.name()
            );
            // ≥ 10⁴ readings: the mean to σ/100, σ to 1.4 %.
            assert!(
                (mean - offset_deg).abs() < 0.04 * sigma_deg,
                "{}: mean {mean}",
                kind.name()
            );
            assert!(
                (sigma / sigma_deg - 1.0).abs() < 0.05,
                "{}: σ {sigma}",
                kind.name()
            );
        }
    }

    #[test]
    fn magnetometer_systematic_wanders_slowly() {
        let mut config = CoarseConfig::default();
        config.magnetometer.sigma_deg = 0.0;
        config.magnetometer.systematic_time_s = 100.0;
        config.magnetometer.rate_hz = 1.0;
        let readings = run(&config, CoarseSensorKind::Magnetometer, 40_000.0, 2, steady);
        let errors: Vec<f64> = readings
            .iter()
            .map(|(_, truth, r)| rad_to_deg(wrap_pi(r.az_rad.expect("valid") - truth.az_rad)) - 3.0)
            .collect();
        let n = errors.len() as f64;
        let sigma = (errors.iter().map(|e| e * e).sum::<f64>() / n).sqrt();
        // 400 correlation times: σ to ±5 %.
        assert!((sigma / 2.0 - 1.0).abs() < 0.15, "systematic σ {sigma}");
        let lag = 100;
        let correlation = errors.windows(lag + 1).map(|w| w[0] * w[lag]).sum::<f64>()
            / (n - lag as f64)
            / sigma.powi(2);
        assert!(
            (correlation - (-1.0_f64).exp()).abs() < 0.1,
            "ρ(τ) = {correlation}"
        );
    }

    #[test]
    fn sun_sensor_sees_only_within_its_field() {
        let config = CoarseConfig::default();
        let readings = run(
            &config,
            CoarseSensorKind::SunSensor,
            2000.0 * std::f64::consts::PI,
            3,
            steady,
        );
        let valid = readings.iter().filter(|r| r.2.valid).count();
        // The gondola turns 0.01 rad/s, 10 turns: the sun is within ±30° a sixth of the time.
        let fraction = valid as f64 / readings.len() as f64;
        assert!((fraction - 1.0 / 6.0).abs() < 0.01, "{fraction}");
        for (_, truth, reading) in &readings {
            let relative_deg = rad_to_deg(wrap_pi(
                truth.sun_az_rad - truth.az_rad - std::f64::consts::PI,
            ));
            assert_eq!(reading.valid, relative_deg.abs() <= 30.0, "{relative_deg}");
            if !reading.valid {
                assert_eq!(*reading, CoarseReading::INVALID);
            }
        }
        let high_sun = run(&config, CoarseSensorKind::SunSensor, 600.0, 3, |t_s| {
            HorizontalTruth {
                sun_el_rad: deg_to_rad(70.0),
                ..steady(t_s)
            }
        });
        assert!(high_sun.iter().all(|r| !r.2.valid));
    }

    #[test]
    fn dgps_dropouts_have_the_configured_share_and_length() {
        let mut config = CoarseConfig::default();
        config.dgps.rate_hz = 1.0;
        config.dgps.mean_dropout_s = 300.0;
        let readings = run(&config, CoarseSensorKind::Dgps, 400_000.0, 4, steady);
        let down = readings.iter().filter(|r| !r.2.valid).count();
        let fraction = down as f64 / readings.len() as f64;
        let dropouts = readings
            .windows(2)
            .filter(|w| w[0].2.valid && !w[1].2.valid)
            .count();
        let mean_length_s = down as f64 / dropouts as f64;
        // ~400 dropouts: the share to ±2 %, the mean length to ±6 %.
        assert!((fraction - 0.3).abs() < 0.03, "down {fraction}");
        assert!(
            (mean_length_s / 300.0 - 1.0).abs() < 0.15,
            "mean dropout {mean_length_s} s"
        );
        config.dgps.dropout_fraction = 1.0;
        let never = run(&config, CoarseSensorKind::Dgps, 100.0, 4, steady);
        assert!(never.iter().all(|r| !r.2.valid));
    }

    #[test]
    fn elevation_sensors_see_the_gondola_pitch() {
        let mut config = CoarseConfig::default();
        config.clinometer.sigma_deg = 0.0;
        config.clinometer.pendulation_coupling = 0.5;
        config.elevation_encoder.sigma_deg = 0.0;
        let pitched = |t_s: f64| HorizontalTruth {
            gondola_pitch_rad: deg_to_rad(0.4),
            ..steady(t_s)
        };
        for (kind, want_deg) in [
            (CoarseSensorKind::Clinometer, 0.3 - 0.2),
            (CoarseSensorKind::ElevationEncoder, 0.5 - 0.4),
        ] {
            for (_, truth, reading) in run(&config, kind, 10.0, 5, pitched) {
                let error_deg = rad_to_deg(reading.el_rad.expect("reads el") - truth.el_rad);
                assert!(
                    (error_deg - want_deg).abs() < 1e-9,
                    "{}: {error_deg}",
                    kind.name()
                );
            }
        }
    }

    #[test]
    fn readings_are_deterministic_and_offsets_recorded() {
        let mut config = CoarseConfig::default();
        config.dgps.mean_dropout_s = 5.0;
        // The sun in the sun sensor's view.
        let sunny = |t_s: f64| HorizontalTruth {
            sun_az_rad: wrap_two_pi(steady(t_s).az_rad + std::f64::consts::PI),
            ..steady(t_s)
        };
        for kind in CoarseSensorKind::ALL {
            let a = run(&config, kind, 100.0, 6, sunny);
            assert!(
                a.iter().filter(|r| r.2.valid).count() > 100,
                "{}",
                kind.name()
            );
            assert_eq!(a, run(&config, kind, 100.0, 6, sunny), "{}", kind.name());
            assert_ne!(a, run(&config, kind, 100.0, 7, sunny), "{}", kind.name());
            assert!(crate::io::topics::coarse(kind).ends_with(kind.name()));
        }
        let config = CoarseConfig::default();
        let sensor = CoarseSensor::new(CoarseSensorKind::Magnetometer, &config).expect("valid");
        assert!((rad_to_deg(sensor.instrument_offset_rad()) - 4.5).abs() < 1e-12);
        assert!((rad_to_deg(sensor.true_offset_rad()) - 3.0).abs() < 1e-12);
        let mut off = config.clone();
        off.sun_sensor.enabled = false;
        let kinds: Vec<_> = CoarseSensor::all_enabled(&off)
            .expect("valid")
            .iter()
            .map(CoarseSensor::kind)
            .collect();
        assert_eq!(kinds.len(), 4);
        assert!(!kinds.contains(&CoarseSensorKind::SunSensor));
        let mut disabled = CoarseSensor::new(CoarseSensorKind::SunSensor, &off).expect("valid");
        let mut rng = stream_rng(1, Stream::Coarse(1));
        assert!(disabled.sample(&mut rng, 0.0, &steady(0.0)).is_none());
    }

    #[test]
    fn validation_names_the_field() {
        let base = CoarseConfig::default();
        assert!(base.validate("coarse").is_ok());
        let mut cases: Vec<(CoarseConfig, &str)> = Vec::new();
        let mut c = base.clone();
        c.magnetometer.sigma_deg = -1.0;
        cases.push((c, "magnetometer.sigma_deg"));
        let mut c = base.clone();
        c.sun_sensor.max_sun_el_deg = -10.0;
        cases.push((c, "sun_sensor.max_sun_el_deg"));
        let mut c = base.clone();
        c.clinometer.rate_hz = 0.0;
        cases.push((c, "clinometer.rate_hz"));
        let mut c = base.clone();
        c.dgps.dropout_fraction = 1.5;
        cases.push((c, "dgps.dropout_fraction"));
        let mut c = base.clone();
        c.elevation_encoder.offset_deg = f64::NAN;
        cases.push((c, "elevation_encoder.offset_deg"));
        for (config, field) in cases {
            match config.validate("coarse") {
                Err(Error::Config { field: got, .. }) => assert_eq!(got, format!("coarse.{field}")),
                other => panic!("{field}: {other:?}"),
            }
        }
        let parsed: CoarseConfig =
            serde_json::from_str(r#"{"dgps": {"dropout_fraction": 1.0}}"#).expect("partial");
        assert!((parsed.dgps.dropout_fraction - 1.0).abs() < 1e-15);
        assert!((parsed.dgps.sigma_deg - 0.3).abs() < 1e-15);
        assert!(serde_json::from_str::<CoarseConfig>(r#"{"gps": {}}"#).is_err());
        assert!(serde_json::from_str::<CoarseConfig>(r#"{"dgps": {"sigma": 1}}"#).is_err());
    }
}
