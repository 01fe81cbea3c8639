//! The balloon's GPS track (paper §6): from McMurdo (77.85° S, 166.67° E; the LD flight
//! launched 2012-12-29) at float, ~35 km, drifting westward around Antarctica on the
//! polar vortex at latitudes −75…−80°, one circuit in ~12 days, with slow wobbles.
//!
//! The track is a closed-form function of the time since the flight start (a uniform
//! westward drift plus a few seeded sinusoids), so it is smooth, deterministic and
//! evaluable at any time in any order. The ascent is left out: the simulation starts at
//! float, over McMurdo. [`GpsTrack::observer_at`] gives the observer that
//! [`crate::model::astro`] converts the horizontal pointing with.

use rand::Rng;
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;

use super::motion::{
    Sinusoid, random_period_s, random_phase_rad, require, require_in, require_positive,
};
use crate::Result;
use crate::model::astro::Observer;
use crate::model::time::Timestamp;
use crate::model::units::{deg_to_rad, wrap_pi};

/// McMurdo Station's geodetic latitude, where the LD flight launched.
pub const MCMURDO_LAT_DEG: f64 = -77.85;
/// McMurdo Station's east longitude.
pub const MCMURDO_LON_DEG: f64 = 166.67;
/// A nominal start of the LD flight's simulation: 2012-12-29T03:00:00Z (the launch
/// date; the simulation starts at float).
pub const LD_FLIGHT_START: Timestamp = Timestamp::from_nanos(1_356_750_000 * 1_000_000_000);

/// The GPS track's parameters. Serde: unknown fields are rejected, missing ones take
/// the LD flight's values.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GpsTrackConfig {
    /// Geodetic latitude at the start (McMurdo).
    pub start_lat_deg: f64,
    /// East longitude at the start (McMurdo).
    pub start_lon_deg: f64,
    /// Mean float altitude above the WGS84 ellipsoid.
    pub altitude_m: f64,
    /// Amplitude of the daily swing in altitude (the balloon warms and cools as the Sun
    /// circles at different elevations).
    pub altitude_swing_m: f64,
    /// Period of that swing.
    pub altitude_swing_period_s: f64,
    /// Time for one westward circuit of the continent (the mean drift is
    /// 360° over this); must be positive.
    pub circuit_period_s: f64,
    /// Largest excursion of the latitude from its start value: the wobble is a sum of
    /// `wobble_count` sinusoids, each taken relative to its start value, whose
    /// amplitudes add up to half this.
    pub lat_wobble_deg: f64,
    /// Largest excursion of the longitude from the uniform drift, built the same way.
    /// It must not turn the drift eastward: see [`GpsTrackConfig::validate`].
    pub lon_wobble_deg: f64,
    /// Number of sinusoids in each wobble.
    pub wobble_count: u32,
    /// Shortest period of a wobble sinusoid (periods are drawn log-uniformly).
    pub wobble_period_min_s: f64,
    /// Longest period of a wobble sinusoid.
    pub wobble_period_max_s: f64,
}

impl Default for GpsTrackConfig {
    fn default() -> Self {
        Self {
            start_lat_deg: MCMURDO_LAT_DEG,
            start_lon_deg: MCMURDO_LON_DEG,
            altitude_m: 35_000.0,
            altitude_swing_m: 1_000.0,
            altitude_swing_period_s: 86_400.0,
            circuit_period_s: 12.0 * 86_400.0,
            // −77.85° ± 2°: within −75…−80°.
            lat_wobble_deg: 2.0,
            lon_wobble_deg: 3.0,
            wobble_count: 3,
            wobble_period_min_s: 0.5 * 86_400.0,
            wobble_period_max_s: 3.0 * 86_400.0,
        }
    }
}

impl GpsTrackConfig {
    /// Checks every field (errors name `gps.<field>`). Besides the ranges, the latitude
    /// with its wobble must stay within ±89° and the longitude wobble's fastest rate,
    /// `lon_wobble/2 · 2π/wobble_period_min`, must stay below the mean drift
    /// `360°/circuit_period`, so the balloon always moves westward.
    pub fn validate(&self) -> Result<()> {
        require_in("gps.start_lat_deg", self.start_lat_deg, -89.0, 89.0)?;
        require_in("gps.start_lon_deg", self.start_lon_deg, -360.0, 360.0)?;
        require_in("gps.altitude_m", self.altitude_m, 0.0, 60_000.0)?;
        require_in("gps.altitude_swing_m", self.altitude_swing_m, 0.0, 10_000.0)?;
        require(
            self.altitude_m - self.altitude_swing_m >= 0.0,
            "gps.altitude_swing_m",
            || {
                format!(
                    "{} m would take the balloon below the ground from {} m",
                    self.altitude_swing_m, self.altitude_m
                )
            },
        )?;
        require_positive("gps.altitude_swing_period_s", self.altitude_swing_period_s)?;
        require_positive("gps.circuit_period_s", self.circuit_period_s)?;
        require_in("gps.lat_wobble_deg", self.lat_wobble_deg, 0.0, 20.0)?;
        require(
            (self.start_lat_deg.abs() + self.lat_wobble_deg) <= 89.0,
            "gps.lat_wobble_deg",
            || "the latitude would pass ±89°".to_string(),
        )?;
        require_in("gps.lon_wobble_deg", self.lon_wobble_deg, 0.0, 90.0)?;
        require(self.wobble_count <= 32, "gps.wobble_count", || {
            format!("{} is more than 32", self.wobble_count)
        })?;
        require_positive("gps.wobble_period_min_s", self.wobble_period_min_s)?;
        require_positive("gps.wobble_period_max_s", self.wobble_period_max_s)?;
        require(
            self.wobble_period_max_s >= self.wobble_period_min_s,
            "gps.wobble_period_max_s",
            || "is below wobble_period_min_s".to_string(),
        )?;
        let drift_deg_s = 360.0 / self.circuit_period_s;
        let wobble_rate_deg_s = 0.5 * self.lon_wobble_deg * TAU / self.wobble_period_min_s;
        require(
            wobble_rate_deg_s < drift_deg_s,
            "gps.lon_wobble_deg",
            || {
                format!(
                    "the wobble (up to {wobble_rate_deg_s:.2e}°/s) would outrun the westward drift \
                 ({drift_deg_s:.2e}°/s) and turn the balloon eastward"
                )
            },
        )
    }
}

/// The balloon's track:
///
/// ```text
/// lat(t) = lat₀ + Σᵢ aᵢ·(sin(ωᵢt + φᵢ) − sin φᵢ)            Σᵢ aᵢ = lat_wobble/2
/// lon(t) = lon₀ − 2π·t/circuit_period + Σᵢ bᵢ·(sin(νᵢt + χᵢ) − sin χᵢ)   Σᵢ bᵢ = lon_wobble/2
/// alt(t) = altitude + swing·sin(2π·t/swing_period + ψ)
/// ```
///
/// so it starts exactly at (lat₀, lon₀), the latitude stays within ±lat_wobble of lat₀,
/// and the longitude decreases all the time (see [`GpsTrackConfig::validate`]).
#[derive(Clone, Debug)]
pub struct GpsTrack {
    start_lat_rad: f64,
    start_lon_rad: f64,
    drift_rad_s: f64,
    lat_wobble: Vec<Sinusoid>,
    lon_wobble: Vec<Sinusoid>,
    altitude_m: f64,
    altitude_swing: Sinusoid,
}

impl GpsTrack {
    /// Validates `config` and draws the wobbles' periods (log-uniform) and phases and the
    /// altitude swing's phase from `rng` (the `Gps` stream).
    pub fn new<R: Rng + ?Sized>(config: &GpsTrackConfig, rng: &mut R) -> Result<Self> {
        config.validate()?;
        let wobble = |total_rad: f64, rng: &mut R| -> Vec<Sinusoid> {
            let count = config.wobble_count;
            (0..count)
                .map(|_| {
                    let period_s = random_period_s(
                        rng,
                        config.wobble_period_min_s,
                        config.wobble_period_max_s,
                    );
                    let amplitude_rad = 0.5 * total_rad / f64::from(count);
                    Sinusoid::with_period(amplitude_rad, period_s, random_phase_rad(rng))
                })
                .collect()
        };
        let lat_wobble = wobble(deg_to_rad(config.lat_wobble_deg), rng);
        let lon_wobble = wobble(deg_to_rad(config.lon_wobble_deg), rng);
        Ok(Self {
            start_lat_rad: deg_to_rad(config.start_lat_deg),
            start_lon_rad: deg_to_rad(config.start_lon_deg),
            drift_rad_s: TAU / config.circuit_period_s,
            lat_wobble,
            lon_wobble,
            altitude_m: config.altitude_m,
            altitude_swing: Sinusoid::with_period(
                config.altitude_swing_m,
                config.altitude_swing_period_s,
                random_phase_rad(rng),
            ),
        })
    }

    /// Where the balloon is `t_s` seconds after the flight start (longitude in [−π, π)).
    pub fn observer_at(&self, t_s: f64) -> Observer {
        let wobble =
            |terms: &[Sinusoid]| terms.iter().map(|w| w.change_since_zero(t_s)).sum::<f64>();
        Observer {
            lat_rad: self.start_lat_rad + wobble(&self.lat_wobble),
            lon_rad: wrap_pi(
                self.start_lon_rad - self.drift_rad_s * t_s + wobble(&self.lon_wobble),
            ),
            alt_m: self.altitude_m + self.altitude_swing.value(t_s),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Error;
    use crate::model::units::rad_to_deg;
    use crate::sim::rng::{Stream, stream_rng};

    fn track(seed: u64) -> GpsTrack {
        GpsTrack::new(
            &GpsTrackConfig::default(),
            &mut stream_rng(seed, Stream::Gps),
        )
        .expect("default config is valid")
    }

    #[test]
    fn starts_at_mcmurdo() {
        let start = track(1).observer_at(0.0);
        assert!(
            (rad_to_deg(start.lat_rad) - MCMURDO_LAT_DEG).abs() < 1e-12,
            "{start:?}"
        );
        assert!(
            (rad_to_deg(start.lon_rad) - MCMURDO_LON_DEG).abs() < 1e-12,
            "{start:?}"
        );
        assert!((30_000.0..40_000.0).contains(&start.alt_m), "{start:?}");
        let launch = Timestamp::from_utc(2012, 12, 29, 3, 0, 0.0).expect("valid date");
        assert!(LD_FLIGHT_START == launch);
    }

    #[test]
    fn circles_westward_within_the_latitude_band() {
        for seed in [1, 2, 3] {
            let track = track(seed);
            let hour_s = 3600.0;
            let mut travelled_rad = 0.0;
            let mut previous = track.observer_at(0.0);
            for hour in 1..=(14 * 24) {
                let now = track.observer_at(hour_s * f64::from(hour));
                let lat_deg = rad_to_deg(now.lat_rad);
                assert!(
                    (-80.0..=-75.0).contains(&lat_deg),
                    "seed {seed} hour {hour}: {now:?}"
                );
                assert!((33_000.0..=37_000.0).contains(&now.alt_m), "{now:?}");
                let step_rad = wrap_pi(now.lon_rad - previous.lon_rad);
                assert!(
                    step_rad < 0.0,
                    "seed {seed} hour {hour}: moved east by {step_rad}"
                );
                travelled_rad += step_rad;
                previous = now;
            }
            // About one circuit in 12 days: 14 days is 420° give or take the wobble.
            let travelled_deg = -rad_to_deg(travelled_rad);
            assert!((410.0..430.0).contains(&travelled_deg), "{travelled_deg}°");
        }
    }

    #[test]
    fn deterministic_for_a_seed_and_any_order() {
        let a = track(7);
        let b = track(7);
        let later = a.observer_at(500_000.0);
        let _ = a.observer_at(10.0);
        assert!(b.observer_at(500_000.0) == later);
        let c = track(8);
        assert!(c.observer_at(500_000.0) != later);
    }

    #[test]
    fn validation_names_the_field() {
        let config = GpsTrackConfig {
            altitude_m: -5.0,
            ..Default::default()
        };
        match config.validate() {
            Err(Error::Config { field, .. }) => assert_eq!(field, "gps.altitude_m"),
            other => panic!("{other:?}"),
        }
        let config = GpsTrackConfig {
            lon_wobble_deg: 30.0,
            ..Default::default()
        };
        match config.validate() {
            Err(Error::Config { field, .. }) => assert_eq!(field, "gps.lon_wobble_deg"),
            other => panic!("{other:?}"),
        }
        let json = r#"{"altitude_m": 36000, "altitude": 1}"#;
        assert!(serde_json::from_str::<GpsTrackConfig>(json).is_err());
        let json = r#"{"altitude_m": 36000}"#;
        let config: GpsTrackConfig = serde_json::from_str(json).expect("partial config");
        assert!(config.circuit_period_s == GpsTrackConfig::default().circuit_period_s);
        config.validate().expect("valid");
    }
}
