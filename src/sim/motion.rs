//! Parent pointing in the horizontal frame (paper §5, "Simulated Parent Pointing"; §6,
//! fig. 4): the gondola's azimuth, elevation and roll as smooth functions of the time
//! since the flight start. [`crate::model::astro`] turns them into the attitude with the
//! observer of [`super::gps`] (or [`GroundConfig::observer`]) and the time.
//!
//! Three motions:
//! - [`LdFlightMotion`], the 2012/2013 LD flight: constant elevation 54°, azimuth a slow
//!   full rotation (~20 min a turn, its rate wandering and at times reversing) plus an
//!   ~80 s sinusoid of 50–100° peak to peak, so the gondola turns around about every
//!   40 s; small pendulations in elevation and roll;
//! - [`RasterMotion`], the design scan: 20° azimuth throws at 0.5°/s at constant
//!   elevation, stepping in elevation between throws;
//! - [`GroundMotion`], the gondola standing on the ground facing south (Earth rotation
//!   only).
//!
//! Every motion is a closed-form function of `t_s` (sums of sinusoids, or a periodic
//! piecewise profile that is C²), so it is deterministic, at least C² (body rates and
//! accelerations are well defined) and can be evaluated at any time in any order, as the
//! simulator does at 1 kHz and 100.16 Hz in parallel blocks. Random parameters are drawn
//! once, in `new`, from the caller's generator (the `Motion` stream).

use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};
use std::f64::consts::{PI, TAU};

use super::gps::{MCMURDO_LAT_DEG, MCMURDO_LON_DEG};
use crate::model::astro::{HorizontalPointing, Observer};
use crate::model::units::{arcsec_to_rad, deg_to_rad, wrap_pi, wrap_two_pi};
use crate::validate::Readable;
use crate::{Error, Result};

/// A parent pointing: where the gondola points in the horizontal frame.
pub trait ParentMotion: Send + Sync {
    /// The pointing at `t_s` seconds since the flight start. Smooth (at least C²),
    /// deterministic, and valid for any `t_s`, in any order.
    fn pointing_at(&self, t_s: f64) -> HorizontalPointing;
    /// A short name for logs and metadata (`ld_flight`, `raster`, `ground`).
    fn name(&self) -> &'static str;
}

/// Which parent motion a scenario flies, with its parameters (serde: externally
/// tagged, `{"ld_flight": {…}}`, `{"raster": {…}}` or `{"ground": {…}}`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum MotionConfig {
    /// The LD flight's motion ([`LdFlightMotion`]).
    LdFlight(LdFlightConfig),
    /// The design raster scan ([`RasterMotion`]).
    Raster(RasterConfig),
    /// Standing on the ground ([`GroundMotion`]).
    Ground(GroundConfig),
}

impl Default for MotionConfig {
    fn default() -> Self {
        MotionConfig::LdFlight(LdFlightConfig::default())
    }
}

impl MotionConfig {
    /// Checks the chosen motion's parameters (field names `motion.<kind>.<field>`).
    pub fn validate(&self) -> Result<()> {
        match self {
            MotionConfig::LdFlight(c) => c.validate(),
            MotionConfig::Raster(c) => c.validate(),
            MotionConfig::Ground(c) => c.validate(),
        }
    }

    /// The motion, its random parameters drawn from `rng` (the `Motion` stream).
    pub fn build<R: Rng + ?Sized>(&self, rng: &mut R) -> Result<Box<dyn ParentMotion>> {
        Ok(match self {
            MotionConfig::LdFlight(c) => Box::new(LdFlightMotion::new(c, rng)?),
            MotionConfig::Raster(c) => Box::new(RasterMotion::new(c)?),
            MotionConfig::Ground(c) => Box::new(GroundMotion::new(c)?),
        })
    }

    /// The observer to convert this motion with when it is not the GPS track: `Some`
    /// for the ground case (a fixed site, [`GroundConfig::observer`]), `None` for the
    /// flights, which use [`super::gps::GpsTrack::observer_at`].
    pub fn fixed_observer(&self) -> Option<Observer> {
        match self {
            MotionConfig::Ground(c) => Some(c.observer()),
            MotionConfig::LdFlight(_) | MotionConfig::Raster(_) => None,
        }
    }
}

/// `a·sin(ω·t + φ)`, with its derivatives and integral: the building block of the smooth
/// motions and of the GPS track.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Sinusoid {
    /// Amplitude `a` (in the unit of the quantity it moves).
    pub amplitude: f64,
    /// Angular frequency ω.
    pub angular_frequency_rad_s: f64,
    /// Phase φ.
    pub phase_rad: f64,
}

impl Sinusoid {
    /// A sinusoid of `period_s` (not zero).
    pub fn with_period(amplitude: f64, period_s: f64, phase_rad: f64) -> Self {
        Self {
            amplitude,
            angular_frequency_rad_s: TAU / period_s,
            phase_rad,
        }
    }

    /// `a·sin(ω·t + φ)`.
    pub fn value(&self, t_s: f64) -> f64 {
        self.amplitude * (self.angular_frequency_rad_s * t_s + self.phase_rad).sin()
    }

    /// `a·ω·cos(ω·t + φ)`.
    pub fn rate(&self, t_s: f64) -> f64 {
        self.amplitude
            * self.angular_frequency_rad_s
            * (self.angular_frequency_rad_s * t_s + self.phase_rad).cos()
    }

    /// `∫₀ᵗ a·sin(ω·τ + φ) dτ = (a/ω)·(cos φ − cos(ω·t + φ))`.
    pub fn integral_from_zero(&self, t_s: f64) -> f64 {
        self.amplitude / self.angular_frequency_rad_s
            * (self.phase_rad.cos() - (self.angular_frequency_rad_s * t_s + self.phase_rad).cos())
    }

    /// `value(t) − value(0)`: zero at the start.
    pub fn change_since_zero(&self, t_s: f64) -> f64 {
        self.value(t_s) - self.value(0.0)
    }
}

/// `Error::Config` for `field` unless `ok`.
pub(crate) fn require(ok: bool, field: &str, reason: impl FnOnce() -> String) -> Result<()> {
    if ok {
        Ok(())
    } else {
        Err(Error::Config {
            field: field.to_string(),
            reason: reason(),
        })
    }
}

/// `field` must be finite and in `[min, max]`.
pub(crate) fn require_in(field: &str, value: f64, min: f64, max: f64) -> Result<()> {
    require(
        value.is_finite() && (min..=max).contains(&value),
        field,
        || {
            format!(
                "{} is not in [{}, {}]",
                Readable(value),
                Readable(min),
                Readable(max)
            )
        },
    )
}

/// `field` must be finite and above zero.
pub(crate) fn require_positive(field: &str, value: f64) -> Result<()> {
    require(value.is_finite() && value > 0.0, field, || {
        format!("{} must be finite and positive", Readable(value))
    })
}

/// A uniform draw in `[0, 2π)`.
pub(crate) fn random_phase_rad<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    rng.random_range(0.0..TAU)
}

/// A period drawn log-uniformly in `[min_s, max_s]` (equal ends give that value).
pub(crate) fn random_period_s<R: Rng + ?Sized>(rng: &mut R, min_s: f64, max_s: f64) -> f64 {
    let u: f64 = rng.random();
    (min_s.ln() + u * (max_s / min_s).ln()).exp()
}

// ---------------------------------------------------------------------------------------
// The LD flight
// ---------------------------------------------------------------------------------------

/// The LD flight's motion (paper §6, fig. 4). Serde: unknown fields are rejected,
/// missing ones take these defaults.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LdFlightConfig {
    /// Constant elevation of the boresight (54°: ~15° from the balloon above and from the
    /// Sun at its highest below).
    pub elevation_deg: f64,
    /// Mean period of the slow full rotation in azimuth (~20 min a turn; the azimuth
    /// increases, i.e. the gondola turns clockwise seen from above).
    pub rotation_period_s: f64,
    /// RMS of the wander of the rotation rate about its mean. The wander is a sum of
    /// `rate_wander_count` sinusoids of equal amplitude and random phase, so its peak is
    /// `√(2·count)` times this; above the mean rate (0.3°/s for 20 min) the rotation
    /// reverses at times.
    pub rate_wander_deg_s: f64,
    /// Number of sinusoids in the rate wander (0 for a constant rate).
    pub rate_wander_count: u32,
    /// Shortest period of a rate-wander sinusoid (periods are drawn log-uniformly).
    pub rate_wander_period_min_s: f64,
    /// Longest period of a rate-wander sinusoid.
    pub rate_wander_period_max_s: f64,
    /// Period of the azimuth sinusoid (the flight train's torsional oscillation).
    pub sinusoid_period_s: f64,
    /// Smallest peak-to-peak amplitude of the azimuth sinusoid.
    pub sinusoid_peak_to_peak_min_deg: f64,
    /// Largest peak-to-peak amplitude; the amplitude swings between the two.
    pub sinusoid_peak_to_peak_max_deg: f64,
    /// Period of that slow swing of the peak-to-peak amplitude.
    pub sinusoid_peak_to_peak_period_s: f64,
    /// Amplitude of the pendulation in elevation.
    pub el_pendulation_arcsec: f64,
    /// Period of the pendulation in elevation.
    pub el_pendulation_period_s: f64,
    /// Amplitude of the pendulation in roll (about the boresight).
    pub roll_pendulation_arcsec: f64,
    /// Period of the pendulation in roll.
    pub roll_pendulation_period_s: f64,
}

impl Default for LdFlightConfig {
    fn default() -> Self {
        Self {
            elevation_deg: 54.0,
            rotation_period_s: 1200.0,
            rate_wander_deg_s: 0.2,
            rate_wander_count: 4,
            rate_wander_period_min_s: 1800.0,
            rate_wander_period_max_s: 4.0 * 3600.0,
            sinusoid_period_s: 80.0,
            sinusoid_peak_to_peak_min_deg: 50.0,
            sinusoid_peak_to_peak_max_deg: 100.0,
            sinusoid_peak_to_peak_period_s: 2.0 * 3600.0,
            // 2π·30″/17 s ≈ 11″/s and 2π·60″/23 s ≈ 16″/s at most: well under 1′/s, so
            // the on-sky speed at a turnaround falls far below the cameras' 2′/s.
            el_pendulation_arcsec: 30.0,
            el_pendulation_period_s: 17.0,
            roll_pendulation_arcsec: 60.0,
            roll_pendulation_period_s: 23.0,
        }
    }
}

impl LdFlightConfig {
    /// Checks every field (errors name `motion.ld_flight.<field>`).
    pub fn validate(&self) -> Result<()> {
        let f = |name: &str| format!("motion.ld_flight.{name}");
        require_in(&f("elevation_deg"), self.elevation_deg, 0.0, 89.0)?;
        require_positive(&f("rotation_period_s"), self.rotation_period_s)?;
        require_in(&f("rate_wander_deg_s"), self.rate_wander_deg_s, 0.0, 10.0)?;
        require(
            self.rate_wander_count <= 32,
            &f("rate_wander_count"),
            || format!("{} is more than 32", self.rate_wander_count),
        )?;
        require_positive(
            &f("rate_wander_period_min_s"),
            self.rate_wander_period_min_s,
        )?;
        require_positive(
            &f("rate_wander_period_max_s"),
            self.rate_wander_period_max_s,
        )?;
        require(
            self.rate_wander_period_max_s >= self.rate_wander_period_min_s,
            &f("rate_wander_period_max_s"),
            || "is below rate_wander_period_min_s".to_string(),
        )?;
        require_positive(&f("sinusoid_period_s"), self.sinusoid_period_s)?;
        require_in(
            &f("sinusoid_peak_to_peak_min_deg"),
            self.sinusoid_peak_to_peak_min_deg,
            1.0,
            300.0,
        )?;
        require_in(
            &f("sinusoid_peak_to_peak_max_deg"),
            self.sinusoid_peak_to_peak_max_deg,
            self.sinusoid_peak_to_peak_min_deg,
            300.0,
        )?;
        require_positive(
            &f("sinusoid_peak_to_peak_period_s"),
            self.sinusoid_peak_to_peak_period_s,
        )?;
        for (name, amplitude_arcsec, period_s) in [
            (
                "el_pendulation",
                self.el_pendulation_arcsec,
                self.el_pendulation_period_s,
            ),
            (
                "roll_pendulation",
                self.roll_pendulation_arcsec,
                self.roll_pendulation_period_s,
            ),
        ] {
            require_in(&f(&format!("{name}_arcsec")), amplitude_arcsec, 0.0, 3600.0)?;
            require_positive(&f(&format!("{name}_period_s")), period_s)?;
        }
        // The azimuth must still turn around twice a sinusoid period: the fastest
        // rotation must stay below the slowest sinusoid's peak rate, π·pp/period.
        let fastest_rotation_deg_s = 360.0 / self.rotation_period_s + self.peak_wander_deg_s();
        let slowest_peak_deg_s = PI * self.sinusoid_peak_to_peak_min_deg / self.sinusoid_period_s;
        require(
            fastest_rotation_deg_s < 0.9 * slowest_peak_deg_s,
            &f("rate_wander_deg_s"),
            || {
                format!(
                    "the rotation (up to {fastest_rotation_deg_s:.3}°/s with the wander) would \
                     outrun the sinusoid (peak {slowest_peak_deg_s:.3}°/s at the smallest \
                     amplitude) and the azimuth would stop turning around"
                )
            },
        )
    }

    /// The largest the rate wander can be, `count · amplitude` with
    /// `amplitude = rms·√(2/count)`.
    fn peak_wander_deg_s(&self) -> f64 {
        if self.rate_wander_count == 0 {
            0.0
        } else {
            self.rate_wander_deg_s * (2.0 * f64::from(self.rate_wander_count)).sqrt()
        }
    }
}

/// The LD flight's motion, its random parameters drawn once:
///
/// ```text
/// az(t)   = az₀ + Ω·t + Σᵢ ∫₀ᵗ wᵢ(τ)dτ + ½·pp(t)·sin(2π·t/P + φ)
///           wᵢ(t) = aᵢ·sin(ωᵢ·t + φᵢ)                 (the rate wander; Ω = 2π/rotation_period_s)
///           pp(t) = pp_mid + pp_half·sin(2π·t/P_pp + φ_pp)   (between the min and max)
/// el(t)   = el₀ + A_el·sin(2π·t/P_el + φ_el)
/// roll(t) = A_roll·sin(2π·t/P_roll + φ_roll)
/// ```
///
/// The azimuth turns around where `d(az)/dt = 0`, twice per sinusoid period P: with the
/// rotation rate r against the sinusoid's peak rate `π·pp/P`, the two intervals are
/// `P/2 ± (P/π)·asin(r·P/(π·pp))` (37 and 43 s at 0.3°/s and 75°), and as r and pp wander
/// the throw lengths spread around P/2 = 40 s.
#[derive(Clone, Debug)]
pub struct LdFlightMotion {
    start_az_rad: f64,
    mean_rate_rad_s: f64,
    /// The rate wander, each term's value a rate in rad/s.
    rate_wander: Vec<Sinusoid>,
    sinusoid: Sinusoid,
    peak_to_peak_mid_rad: f64,
    /// The swing of the peak-to-peak amplitude, in rad.
    peak_to_peak_swing: Sinusoid,
    elevation_rad: f64,
    el_pendulation: Sinusoid,
    roll_pendulation: Sinusoid,
}

impl LdFlightMotion {
    /// Validates `config` and draws the random parameters from `rng`: the starting
    /// azimuth, the wander's periods (log-uniform) and phases, and the phases of the
    /// sinusoid, its amplitude swing and the pendulations.
    pub fn new<R: Rng + ?Sized>(config: &LdFlightConfig, rng: &mut R) -> Result<Self> {
        config.validate()?;
        let start_az_rad = random_phase_rad(rng);
        let wander_amplitude_rad_s = if config.rate_wander_count == 0 {
            0.0
        } else {
            deg_to_rad(config.rate_wander_deg_s)
                * (2.0 / f64::from(config.rate_wander_count)).sqrt()
        };
        let rate_wander = (0..config.rate_wander_count)
            .map(|_| {
                let period_s = random_period_s(
                    rng,
                    config.rate_wander_period_min_s,
                    config.rate_wander_period_max_s,
                );
                Sinusoid::with_period(wander_amplitude_rad_s, period_s, random_phase_rad(rng))
            })
            .collect();
        let pp_min_rad = deg_to_rad(config.sinusoid_peak_to_peak_min_deg);
        let pp_max_rad = deg_to_rad(config.sinusoid_peak_to_peak_max_deg);
        Ok(Self {
            start_az_rad,
            mean_rate_rad_s: TAU / config.rotation_period_s,
            rate_wander,
            sinusoid: Sinusoid::with_period(1.0, config.sinusoid_period_s, random_phase_rad(rng)),
            peak_to_peak_mid_rad: 0.5 * (pp_min_rad + pp_max_rad),
            peak_to_peak_swing: Sinusoid::with_period(
                0.5 * (pp_max_rad - pp_min_rad),
                config.sinusoid_peak_to_peak_period_s,
                random_phase_rad(rng),
            ),
            elevation_rad: deg_to_rad(config.elevation_deg),
            el_pendulation: Sinusoid::with_period(
                arcsec_to_rad(config.el_pendulation_arcsec),
                config.el_pendulation_period_s,
                random_phase_rad(rng),
            ),
            roll_pendulation: Sinusoid::with_period(
                arcsec_to_rad(config.roll_pendulation_arcsec),
                config.roll_pendulation_period_s,
                random_phase_rad(rng),
            ),
        })
    }

    /// The slow rotation's rate `Ω + Σᵢ wᵢ(t)` (the sinusoid left out); negative while
    /// the rotation is reversed.
    pub fn rotation_rate_rad_s(&self, t_s: f64) -> f64 {
        self.mean_rate_rad_s + self.rate_wander.iter().map(|w| w.value(t_s)).sum::<f64>()
    }

    /// The slow rotation's angle since the start, `Ω·t + Σᵢ ∫₀ᵗ wᵢ(τ)dτ`.
    fn rotation_rad(&self, t_s: f64) -> f64 {
        self.mean_rate_rad_s * t_s
            + self
                .rate_wander
                .iter()
                .map(|w| w.integral_from_zero(t_s))
                .sum::<f64>()
    }

    /// Half the peak-to-peak amplitude of the sinusoid at `t_s`, and its rate.
    fn sinusoid_amplitude_rad(&self, t_s: f64) -> (f64, f64) {
        (
            0.5 * (self.peak_to_peak_mid_rad + self.peak_to_peak_swing.value(t_s)),
            0.5 * self.peak_to_peak_swing.rate(t_s),
        )
    }

    /// `d(az)/dt` in closed form: the rotation rate plus the sinusoid's,
    /// `h'·sin(…) + h·ω·cos(…)` with h half the peak-to-peak.
    pub fn az_rate_rad_s(&self, t_s: f64) -> f64 {
        let (half_rad, half_rate_rad_s) = self.sinusoid_amplitude_rad(t_s);
        self.rotation_rate_rad_s(t_s)
            + half_rate_rad_s * self.sinusoid.value(t_s)
            + half_rad * self.sinusoid.rate(t_s)
    }
}

impl ParentMotion for LdFlightMotion {
    fn pointing_at(&self, t_s: f64) -> HorizontalPointing {
        let (half_rad, _) = self.sinusoid_amplitude_rad(t_s);
        HorizontalPointing {
            az_rad: wrap_two_pi(
                self.start_az_rad + self.rotation_rad(t_s) + half_rad * self.sinusoid.value(t_s),
            ),
            el_rad: self.elevation_rad + self.el_pendulation.value(t_s),
            roll_rad: self.roll_pendulation.value(t_s),
        }
    }

    fn name(&self) -> &'static str {
        "ld_flight"
    }
}

// ---------------------------------------------------------------------------------------
// The raster scan
// ---------------------------------------------------------------------------------------

/// The design raster scan (paper §4): back-and-forth azimuth throws at constant
/// elevation, stepping in elevation. Serde: unknown fields are rejected, missing ones
/// take these defaults.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RasterConfig {
    /// Azimuth of the middle of the throws.
    pub az_center_deg: f64,
    /// Length of a throw: the azimuth covered at constant speed between turnarounds.
    pub throw_deg: f64,
    /// Azimuth speed during a throw (about the vertical; on the sky it is this times
    /// cos el).
    pub scan_speed_deg_s: f64,
    /// Duration of a turnaround (cosine velocity profile, see [`RasterMotion`]).
    pub turnaround_s: f64,
    /// Elevation of the first throws.
    pub elevation_start_deg: f64,
    /// Elevation step; negative steps down first.
    pub elevation_step_deg: f64,
    /// Throws at each elevation before a step (2: one back and forth).
    pub throws_per_step: u32,
    /// Steps in one raster pass; the next pass steps back the other way.
    pub steps_per_pass: u32,
}

impl Default for RasterConfig {
    fn default() -> Self {
        Self {
            az_center_deg: 90.0,
            throw_deg: 20.0,
            scan_speed_deg_s: 0.5,
            turnaround_s: 4.0,
            // 20° passes from 44° to 64° and back: a 20° × 20° patch.
            elevation_start_deg: 44.0,
            elevation_step_deg: 0.5,
            throws_per_step: 2,
            steps_per_pass: 40,
        }
    }
}

impl RasterConfig {
    /// Checks every field (errors name `motion.raster.<field>`).
    pub fn validate(&self) -> Result<()> {
        let f = |name: &str| format!("motion.raster.{name}");
        require_in(&f("az_center_deg"), self.az_center_deg, -360.0, 360.0)?;
        require_in(&f("throw_deg"), self.throw_deg, 1e-3, 180.0)?;
        require_in(&f("scan_speed_deg_s"), self.scan_speed_deg_s, 1e-4, 30.0)?;
        require_positive(&f("turnaround_s"), self.turnaround_s)?;
        require_in(
            &f("elevation_start_deg"),
            self.elevation_start_deg,
            0.0,
            89.0,
        )?;
        require_in(
            &f("elevation_step_deg"),
            self.elevation_step_deg,
            -10.0,
            10.0,
        )?;
        require(self.throws_per_step >= 1, &f("throws_per_step"), || {
            "must be at least 1".to_string()
        })?;
        let end_deg =
            self.elevation_start_deg + self.elevation_step_deg * f64::from(self.steps_per_pass);
        require(
            (0.0..=89.0).contains(&end_deg),
            &f("steps_per_pass"),
            || format!("the pass would end at elevation {end_deg}°, outside [0°, 89°]"),
        )
    }
}

/// The raster scan, a periodic closed-form profile (C²: the acceleration is continuous,
/// the jerk is not).
///
/// **Azimuth.** A throw covers `throw_deg` at the constant speed v = `scan_speed_deg_s`
/// (40 s for 20° at 0.5°/s), from `center − throw/2` to `center + throw/2` and back. At
/// each end a turnaround of duration T = `turnaround_s` reverses the speed with the
/// cosine profile `v(τ) = ±v·cos(π·τ/T)`, τ ∈ [0, T]: its acceleration `∓(π·v/T)·sin(π·τ/T)`
/// starts and ends at zero, peaks at `π·v/T` (0.39°/s² for 4 s), and the azimuth
/// overshoots the throw's end by `v·T/π` (0.64°). One back and forth lasts
/// `2·(throw/v + T)` (88 s by default); throw n starts at `n·(throw/v + T)`, so t = 0 is
/// the start of the first throw, at `center − throw/2` moving toward increasing azimuth.
///
/// **Elevation** is constant during a throw. After every `throws_per_step` throws the
/// turnaround also steps the elevation by `elevation_step_deg`, with the smootherstep
/// profile `Δ·(10s³ − 15s⁴ + 6s⁵)`, s = τ/T (zero velocity and acceleration at both
/// ends). After `steps_per_pass` steps the stepping reverses, so the elevation runs up
/// and down a triangle between `elevation_start_deg` and
/// `elevation_start_deg + steps_per_pass·elevation_step_deg`. Roll is 0.
#[derive(Clone, Debug)]
pub struct RasterMotion {
    config: RasterConfig,
    throw_s: f64,
}

impl RasterMotion {
    /// Validates `config`. Nothing is random.
    pub fn new(config: &RasterConfig) -> Result<Self> {
        config.validate()?;
        Ok(Self {
            config: config.clone(),
            throw_s: config.throw_deg / config.scan_speed_deg_s,
        })
    }

    /// Duration of one throw plus its turnaround.
    pub fn half_cycle_s(&self) -> f64 {
        self.throw_s + self.config.turnaround_s
    }

    /// Elevation after `steps` steps: a triangle of `steps_per_pass` steps each way.
    fn elevation_after_steps_deg(&self, steps: i64) -> f64 {
        let per_pass = i64::from(self.config.steps_per_pass);
        let level = if per_pass == 0 {
            0
        } else {
            let k = steps.rem_euclid(2 * per_pass);
            if k <= per_pass { k } else { 2 * per_pass - k }
        };
        self.config.elevation_start_deg + self.config.elevation_step_deg * level as f64
    }

    /// Azimuth offset from the center (deg) and elevation (deg) at `t_s`.
    fn profile_deg(&self, t_s: f64) -> (f64, f64) {
        let half_cycle_s = self.half_cycle_s();
        let turnaround_s = self.config.turnaround_s;
        let speed_deg_s = self.config.scan_speed_deg_s;
        let half_throw_deg = 0.5 * self.config.throw_deg;
        // Throw number n (any integer: t may be negative) and the time into it.
        let n = (t_s / half_cycle_s).floor();
        let into_s = t_s - n * half_cycle_s;
        let n = n as i64;
        // Even throws move toward increasing azimuth, odd ones back.
        let direction = if n.rem_euclid(2) == 0 { 1.0 } else { -1.0 };
        let per_step = i64::from(self.config.throws_per_step);
        let steps_before = n.div_euclid(per_step);
        let steps_after = (n + 1).div_euclid(per_step);
        let el_before_deg = self.elevation_after_steps_deg(steps_before);
        if into_s < self.throw_s {
            let offset_deg = direction * (-half_throw_deg + speed_deg_s * into_s);
            (offset_deg, el_before_deg)
        } else {
            let tau_s = into_s - self.throw_s;
            let phase_rad = PI * tau_s / turnaround_s;
            let offset_deg =
                direction * (half_throw_deg + speed_deg_s * turnaround_s / PI * phase_rad.sin());
            let s = (tau_s / turnaround_s).clamp(0.0, 1.0);
            let smootherstep = s * s * s * (10.0 - 15.0 * s + 6.0 * s * s);
            let el_after_deg = self.elevation_after_steps_deg(steps_after);
            (
                offset_deg,
                el_before_deg + (el_after_deg - el_before_deg) * smootherstep,
            )
        }
    }
}

impl ParentMotion for RasterMotion {
    fn pointing_at(&self, t_s: f64) -> HorizontalPointing {
        let (offset_deg, el_deg) = self.profile_deg(t_s);
        HorizontalPointing {
            az_rad: wrap_two_pi(deg_to_rad(self.config.az_center_deg + offset_deg)),
            el_rad: deg_to_rad(el_deg),
            roll_rad: 0.0,
        }
    }

    fn name(&self) -> &'static str {
        "raster"
    }
}

// ---------------------------------------------------------------------------------------
// On the ground
// ---------------------------------------------------------------------------------------

/// The gondola standing still on the ground (the Allan-variance case): only the Earth
/// turns. Serde: unknown fields are rejected, missing ones take these defaults.
///
/// Its observer is the fixed site, not the GPS track: the simulator must convert this
/// motion with [`GroundConfig::observer`] at every sample (see
/// [`MotionConfig::fixed_observer`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GroundConfig {
    /// Azimuth of the boresight (180°: south).
    pub az_deg: f64,
    /// Elevation of the boresight.
    pub elevation_deg: f64,
    /// Geodetic latitude of the site (McMurdo by default).
    pub site_lat_deg: f64,
    /// East longitude of the site.
    pub site_lon_deg: f64,
    /// Height of the site above the WGS84 ellipsoid.
    pub site_alt_m: f64,
}

impl Default for GroundConfig {
    fn default() -> Self {
        Self {
            az_deg: 180.0,
            elevation_deg: 54.0,
            site_lat_deg: MCMURDO_LAT_DEG,
            site_lon_deg: MCMURDO_LON_DEG,
            site_alt_m: 0.0,
        }
    }
}

impl GroundConfig {
    /// Checks every field (errors name `motion.ground.<field>`).
    pub fn validate(&self) -> Result<()> {
        let f = |name: &str| format!("motion.ground.{name}");
        require_in(&f("az_deg"), self.az_deg, -360.0, 360.0)?;
        require_in(&f("elevation_deg"), self.elevation_deg, -90.0, 90.0)?;
        require_in(&f("site_lat_deg"), self.site_lat_deg, -90.0, 90.0)?;
        require_in(&f("site_lon_deg"), self.site_lon_deg, -360.0, 360.0)?;
        require_in(&f("site_alt_m"), self.site_alt_m, -500.0, 10_000.0)
    }

    /// The fixed site the ground case is seen from (McMurdo at 0 m by default).
    pub fn observer(&self) -> Observer {
        Observer::from_deg(self.site_lat_deg, self.site_lon_deg, self.site_alt_m)
    }
}

/// A constant horizontal pointing: az `az_deg`, el `elevation_deg`, roll 0.
#[derive(Clone, Debug)]
pub struct GroundMotion {
    pointing: HorizontalPointing,
}

impl GroundMotion {
    /// Validates `config`. Nothing is random.
    pub fn new(config: &GroundConfig) -> Result<Self> {
        config.validate()?;
        Ok(Self {
            pointing: HorizontalPointing {
                az_rad: wrap_two_pi(deg_to_rad(config.az_deg)),
                el_rad: deg_to_rad(config.elevation_deg),
                roll_rad: 0.0,
            },
        })
    }
}

impl ParentMotion for GroundMotion {
    fn pointing_at(&self, _t_s: f64) -> HorizontalPointing {
        self.pointing
    }

    fn name(&self) -> &'static str {
        "ground"
    }
}

/// The times in `[start_s, end_s]` where the azimuth rate of `motion` changes sign (the
/// turnarounds), found from central differences of the azimuth on a `step_s` grid and
/// refined by bisection to ~1 µs. A turnaround shorter than `step_s` may be missed.
pub fn az_turnarounds_s(
    motion: &dyn ParentMotion,
    start_s: f64,
    end_s: f64,
    step_s: f64,
) -> Vec<f64> {
    let h_s = 1e-3;
    let az_rate = |t_s: f64| {
        wrap_pi(motion.pointing_at(t_s + h_s).az_rad - motion.pointing_at(t_s - h_s).az_rad)
            / (2.0 * h_s)
    };
    let mut turnarounds = Vec::new();
    if !(step_s > 0.0 && end_s > start_s) {
        return turnarounds;
    }
    let steps = ((end_s - start_s) / step_s).ceil() as u64;
    let mut t_prev_s = start_s;
    let mut rate_prev = az_rate(t_prev_s);
    for k in 1..=steps {
        let t_s = (start_s + step_s * k as f64).min(end_s);
        let rate = az_rate(t_s);
        if rate_prev != 0.0 && (rate == 0.0 || rate.signum() != rate_prev.signum()) {
            let (mut lo_s, mut hi_s) = (t_prev_s, t_s);
            while hi_s - lo_s > 1e-6 {
                let mid_s = 0.5 * (lo_s + hi_s);
                if az_rate(mid_s).signum() == rate_prev.signum() {
                    lo_s = mid_s;
                } else {
                    hi_s = mid_s;
                }
            }
            turnarounds.push(0.5 * (lo_s + hi_s));
        }
        t_prev_s = t_s;
        rate_prev = rate;
    }
    turnarounds
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::astro::equatorial_from_camera_horizontal;
    use crate::model::kinematics::body_rate_between;
    use crate::model::units::{rad_to_arcmin, rad_to_arcsec, rad_to_deg};
    use crate::sim::gps::{GpsTrack, GpsTrackConfig, LD_FLIGHT_START};
    use crate::sim::rng::{Stream, stream_rng};

    const SEED: u64 = 20_121_229;

    fn ld_motion(seed: u64) -> LdFlightMotion {
        LdFlightMotion::new(
            &LdFlightConfig::default(),
            &mut stream_rng(seed, Stream::Motion),
        )
        .expect("default config is valid")
    }

    fn mean_and_std(values: &[f64]) -> (f64, f64) {
        let n = values.len() as f64;
        let mean = values.iter().sum::<f64>() / n;
        let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
        (mean, var.sqrt())
    }

    fn spacings_s(turnarounds_s: &[f64]) -> Vec<f64> {
        turnarounds_s.windows(2).map(|w| w[1] - w[0]).collect()
    }

    fn config_field(result: Result<()>) -> String {
        match result {
            Err(Error::Config { field, .. }) => field,
            other => panic!("expected a config error, got {other:?}"),
        }
    }

    #[test]
    fn ld_throw_lengths_spread_around_forty_seconds() {
        let hours = 6.0;
        for seed in [SEED, 1, 2] {
            let motion = ld_motion(seed);
            let turnarounds_s = az_turnarounds_s(&motion, 0.0, hours * 3600.0, 1.0);
            let spacings_s = spacings_s(&turnarounds_s);
            let (mean_s, std_s) = mean_and_std(&spacings_s);
            // Not two fixed values alternating: each half (shorter and longer than the
            // median) spreads too.
            let mut sorted_s = spacings_s.clone();
            sorted_s.sort_by(f64::total_cmp);
            let (short_s, long_s) = sorted_s.split_at(sorted_s.len() / 2);
            let (_, short_std_s) = mean_and_std(short_s);
            let (_, long_std_s) = mean_and_std(long_s);
            let min_s = sorted_s[0];
            let max_s = sorted_s[sorted_s.len() - 1];
            let summary = format!(
                "seed {seed}: {} turnarounds in {hours} h, spacing mean {mean_s:.2} s, std \
                 {std_s:.2} s, range {min_s:.1}–{max_s:.1} s, std of the shorter half \
                 {short_std_s:.2} s, of the longer {long_std_s:.2} s",
                turnarounds_s.len()
            );
            assert!((35.0..45.0).contains(&mean_s), "{summary}");
            assert!(std_s > 1.0, "{summary}");
            assert!(short_std_s > 0.3 && long_std_s > 0.3, "{summary}");
            assert!(min_s > 20.0 && max_s < 60.0, "{summary}");
            // The closed-form azimuth rate vanishes there.
            for &t_s in &turnarounds_s {
                let rate_arcsec_s = rad_to_arcsec(motion.az_rate_rad_s(t_s));
                assert!(rate_arcsec_s.abs() < 0.1, "{t_s} s: {rate_arcsec_s}″/s");
            }
        }
    }

    #[test]
    fn ld_rotation_wanders_reverses_and_averages_twenty_minutes() {
        let motion = ld_motion(SEED);
        let span_s = 48.0 * 3600.0;
        let rates_deg_s: Vec<f64> = (0..4800)
            .map(|k| rad_to_deg(motion.rotation_rate_rad_s(span_s * f64::from(k) / 4800.0)))
            .collect();
        let reversed = rates_deg_s.iter().filter(|r| **r < 0.0).count();
        let fastest_deg_s = rates_deg_s.iter().copied().fold(f64::MIN, f64::max);
        assert!(
            reversed > 0 && reversed < rates_deg_s.len() / 4,
            "reversed {reversed} of {} samples",
            rates_deg_s.len()
        );
        assert!(fastest_deg_s > 0.45, "fastest {fastest_deg_s}°/s");
        // ~20 min a turn on average.
        let turn_s = span_s * TAU / motion.rotation_rad(span_s);
        assert!((1100.0..1300.0).contains(&turn_s), "{turn_s} s a turn");
    }

    #[test]
    fn ld_az_rate_is_the_derivative_of_az() {
        let motion = ld_motion(SEED);
        let h_s = 1e-4;
        for k in 0..2000 {
            let t_s = 13.7 * f64::from(k);
            let numeric_rad_s = wrap_pi(
                motion.pointing_at(t_s + h_s).az_rad - motion.pointing_at(t_s - h_s).az_rad,
            ) / (2.0 * h_s);
            let diff_arcsec_s = rad_to_arcsec(numeric_rad_s - motion.az_rate_rad_s(t_s));
            assert!(diff_arcsec_s.abs() < 1e-3, "{t_s} s: {diff_arcsec_s}″/s");
        }
    }

    #[test]
    fn ld_on_sky_speed_dips_below_two_arcmin_per_second_at_turnarounds() {
        let motion = ld_motion(SEED);
        let gps = GpsTrack::new(
            &GpsTrackConfig::default(),
            &mut stream_rng(SEED, Stream::Gps),
        )
        .expect("default config is valid");
        let attitude_at = |t_s: f64| {
            let t = LD_FLIGHT_START.offset_by_s(t_s).expect("in range");
            equatorial_from_camera_horizontal(&motion.pointing_at(t_s), &gps.observer_at(t_s), t)
        };
        // The full camera angular speed |ω| (roll included), over 10 ms.
        let speed_arcmin_s = |t_s: f64| {
            let dt_s = 0.01;
            let omega = body_rate_between(
                &attitude_at(t_s - 0.5 * dt_s),
                &attitude_at(t_s + 0.5 * dt_s),
                dt_s,
            );
            rad_to_arcmin(omega.norm())
        };
        let turnarounds_s = az_turnarounds_s(&motion, 0.0, 6.0 * 3600.0, 1.0);
        let at_turnarounds: Vec<f64> = turnarounds_s.iter().map(|&t| speed_arcmin_s(t)).collect();
        let worst_arcmin_s = at_turnarounds.iter().copied().fold(0.0, f64::max);
        assert!(
            worst_arcmin_s < 1.0,
            "on-sky speed at a turnaround up to {worst_arcmin_s:.3}′/s"
        );
        // Mid-throw the gondola is fast: the dip is real.
        let mid_throw: Vec<f64> = turnarounds_s
            .windows(2)
            .map(|w| speed_arcmin_s(0.5 * (w[0] + w[1])))
            .collect();
        let slowest_mid_arcmin_s = mid_throw.iter().copied().fold(f64::MAX, f64::min);
        assert!(
            slowest_mid_arcmin_s > 30.0,
            "slowest mid-throw {slowest_mid_arcmin_s:.1}′/s"
        );
    }

    #[test]
    fn ld_elevation_and_roll_stay_within_the_pendulation() {
        let config = LdFlightConfig::default();
        let motion = ld_motion(SEED);
        let mut el_max_arcsec: f64 = 0.0;
        let mut roll_max_arcsec: f64 = 0.0;
        for k in 0..20_000 {
            let p = motion.pointing_at(0.37 * f64::from(k));
            el_max_arcsec = el_max_arcsec.max(rad_to_arcsec(p.el_rad - deg_to_rad(54.0)).abs());
            roll_max_arcsec = roll_max_arcsec.max(rad_to_arcsec(p.roll_rad).abs());
        }
        let el_amp_arcsec = config.el_pendulation_arcsec;
        let roll_amp_arcsec = config.roll_pendulation_arcsec;
        assert!(
            el_max_arcsec <= el_amp_arcsec + 1e-6 && el_max_arcsec > 0.95 * el_amp_arcsec,
            "elevation swings {el_max_arcsec}″ for an amplitude of {el_amp_arcsec}″"
        );
        assert!(
            roll_max_arcsec <= roll_amp_arcsec + 1e-6 && roll_max_arcsec > 0.95 * roll_amp_arcsec,
            "roll swings {roll_max_arcsec}″ for an amplitude of {roll_amp_arcsec}″"
        );
    }

    #[test]
    fn ld_motion_is_deterministic_for_a_seed_and_differs_between_seeds() {
        let a = ld_motion(5);
        let b = ld_motion(5);
        let times_s = [86_400.0, 3.0, 12_345.678, -20.0];
        let forward: Vec<_> = times_s.iter().map(|&t| a.pointing_at(t)).collect();
        let backward: Vec<_> = times_s.iter().rev().map(|&t| b.pointing_at(t)).collect();
        for (x, y) in forward.iter().zip(backward.iter().rev()) {
            assert!(x == y, "{x:?} vs {y:?}");
        }
        let c = ld_motion(6);
        assert!(
            times_s
                .iter()
                .all(|&t| c.pointing_at(t) != a.pointing_at(t))
        );
    }

    #[test]
    fn raster_throws_twenty_degrees_at_half_a_degree_per_second() {
        let config = RasterConfig::default();
        let motion = RasterMotion::new(&config).expect("default config is valid");
        let half_cycle_s = motion.half_cycle_s();
        assert!((half_cycle_s - 44.0).abs() < 1e-12);
        for n in 0..6 {
            let start_s = half_cycle_s * f64::from(n);
            let end_s = start_s + 40.0;
            let az_start = motion.pointing_at(start_s).az_rad;
            let az_end = motion.pointing_at(end_s).az_rad;
            let throw_deg = rad_to_deg(wrap_pi(az_end - az_start)).abs();
            assert!((throw_deg - 20.0).abs() < 1e-9, "throw {n}: {throw_deg}°");
            // Constant speed and constant elevation over the throw.
            for k in 1..40 {
                let t_s = start_s + f64::from(k);
                let h_s = 1e-3;
                let (p_minus, p_plus) =
                    (motion.pointing_at(t_s - h_s), motion.pointing_at(t_s + h_s));
                let speed_deg_s =
                    rad_to_deg(wrap_pi(p_plus.az_rad - p_minus.az_rad)).abs() / (2.0 * h_s);
                assert!(
                    (speed_deg_s - 0.5).abs() < 1e-6,
                    "{t_s} s: {speed_deg_s}°/s"
                );
                assert!(p_plus.el_rad == motion.pointing_at(start_s).el_rad);
                assert!(p_plus.roll_rad == 0.0);
            }
        }
        // Turnarounds mid-way through each 4 s turnaround, 44 s apart.
        let turnarounds_s = az_turnarounds_s(&motion, 1.0, 600.0, 0.5);
        for (i, t_s) in turnarounds_s.iter().enumerate() {
            let want_s = 42.0 + 44.0 * i as f64;
            assert!((t_s - want_s).abs() < 1e-4, "turnaround {i} at {t_s} s");
        }
        // The overshoot beyond the throw is v·T/π.
        let extreme_deg = rad_to_deg(wrap_pi(
            motion.pointing_at(42.0).az_rad - deg_to_rad(config.az_center_deg),
        ));
        assert!(
            (extreme_deg - (10.0 + 2.0 / PI)).abs() < 1e-9,
            "{extreme_deg}°"
        );
    }

    #[test]
    fn raster_steps_in_elevation_and_turns_back() {
        let config = RasterConfig {
            steps_per_pass: 3,
            ..Default::default()
        };
        let motion = RasterMotion::new(&config).expect("valid");
        let el_deg_of_throw =
            |n: u32| rad_to_deg(motion.pointing_at(44.0 * f64::from(n) + 20.0).el_rad);
        // Two throws per elevation, 0.5° steps, three steps up then down.
        let want_deg = [
            44.0, 44.0, 44.5, 44.5, 45.0, 45.0, 45.5, 45.5, 45.0, 45.0, 44.5, 44.5, 44.0,
        ];
        for (n, want) in want_deg.iter().enumerate() {
            let got = el_deg_of_throw(n as u32);
            assert!(
                (got - want).abs() < 1e-9,
                "throw {n}: el {got}°, want {want}°"
            );
        }
    }

    #[test]
    fn raster_is_c2_across_its_joints() {
        let config = RasterConfig::default();
        let motion = RasterMotion::new(&config).expect("valid");
        let peak_accel_deg_s2 = PI * config.scan_speed_deg_s / config.turnaround_s;
        let h_s = 1e-3;
        let accel_deg_s2 = |t_s: f64, pick: fn(&HorizontalPointing) -> f64| {
            let (a, b, c) = (
                pick(&motion.pointing_at(t_s - h_s)),
                pick(&motion.pointing_at(t_s)),
                pick(&motion.pointing_at(t_s + h_s)),
            );
            rad_to_deg(wrap_pi(c - b) - wrap_pi(b - a)) / (h_s * h_s)
        };
        // At the joints (end of a throw, end of a turnaround, both with and without an
        // elevation step) the acceleration is near zero on either side.
        for joint_s in [40.0, 44.0, 84.0, 88.0, 128.0, 132.0] {
            for side_s in [-0.01, 0.01] {
                let az = accel_deg_s2(joint_s + side_s, |p| p.az_rad);
                let el = accel_deg_s2(joint_s + side_s, |p| p.el_rad);
                assert!(
                    az.abs() < 0.02 * peak_accel_deg_s2,
                    "{joint_s}{side_s:+}: az {az}"
                );
                assert!(
                    el.abs() < 0.02 * peak_accel_deg_s2,
                    "{joint_s}{side_s:+}: el {el}"
                );
            }
        }
        // Mid-turnaround it is the cosine profile's peak.
        let mid = accel_deg_s2(42.0, |p| p.az_rad);
        assert!(
            (mid.abs() - peak_accel_deg_s2).abs() < 1e-3,
            "{mid} vs {peak_accel_deg_s2}"
        );
    }

    #[test]
    fn ground_stands_still_facing_south() {
        let config = GroundConfig::default();
        let motion = GroundMotion::new(&config).expect("valid");
        for t_s in [0.0, 3600.0, 86_400.0] {
            let p = motion.pointing_at(t_s);
            assert!((rad_to_deg(p.az_rad) - 180.0).abs() < 1e-12);
            assert!((rad_to_deg(p.el_rad) - 54.0).abs() < 1e-12);
            assert!(p.roll_rad == 0.0);
        }
        let site = config.observer();
        assert!((rad_to_deg(site.lat_rad) - MCMURDO_LAT_DEG).abs() < 1e-12);
        assert!((rad_to_deg(site.lon_rad) - MCMURDO_LON_DEG).abs() < 1e-12);
        assert!(site.alt_m == 0.0);
        let motion_config = MotionConfig::Ground(config);
        assert!(motion_config.fixed_observer() == Some(site));
        assert!(MotionConfig::default().fixed_observer().is_none());
    }

    #[test]
    fn configs_validate_naming_the_field() {
        let ld = LdFlightConfig {
            elevation_deg: 95.0,
            ..Default::default()
        };
        assert_eq!(
            config_field(ld.validate()),
            "motion.ld_flight.elevation_deg"
        );
        let ld = LdFlightConfig {
            rate_wander_deg_s: 1.0,
            ..Default::default()
        };
        assert_eq!(
            config_field(ld.validate()),
            "motion.ld_flight.rate_wander_deg_s"
        );
        let ld = LdFlightConfig {
            roll_pendulation_period_s: 0.0,
            ..Default::default()
        };
        assert_eq!(
            config_field(ld.validate()),
            "motion.ld_flight.roll_pendulation_period_s"
        );
        let raster = RasterConfig {
            scan_speed_deg_s: f64::NAN,
            ..Default::default()
        };
        assert_eq!(
            config_field(raster.validate()),
            "motion.raster.scan_speed_deg_s"
        );
        let raster = RasterConfig {
            steps_per_pass: 100,
            ..Default::default()
        };
        assert_eq!(
            config_field(raster.validate()),
            "motion.raster.steps_per_pass"
        );
        let ground = GroundConfig {
            site_lat_deg: -91.0,
            ..Default::default()
        };
        assert_eq!(
            config_field(ground.validate()),
            "motion.ground.site_lat_deg"
        );
        LdFlightConfig::default().validate().expect("valid");
        RasterConfig::default().validate().expect("valid");
        GroundConfig::default().validate().expect("valid");
    }

    #[test]
    fn configs_read_from_json() {
        let config: MotionConfig =
            serde_json::from_str(r#"{"ld_flight": {"elevation_deg": 50}}"#).expect("parses");
        match &config {
            MotionConfig::LdFlight(ld) => {
                assert!(ld.elevation_deg == 50.0);
                assert!(ld.rotation_period_s == 1200.0);
            }
            other => panic!("{other:?}"),
        }
        let motion = config
            .build(&mut stream_rng(SEED, Stream::Motion))
            .expect("builds");
        assert_eq!(motion.name(), "ld_flight");
        assert!(serde_json::from_str::<MotionConfig>(r#"{"raster": {"throw": 20}}"#).is_err());
        assert!(serde_json::from_str::<MotionConfig>(r#"{"orbit": {}}"#).is_err());
        let raster: MotionConfig =
            serde_json::from_str(r#"{"raster": {}}"#).expect("defaults fill in");
        assert_eq!(
            raster
                .build(&mut stream_rng(SEED, Stream::Motion))
                .expect("builds")
                .name(),
            "raster"
        );
        let text = serde_json::to_string(&MotionConfig::default()).expect("serializes");
        let back: MotionConfig = serde_json::from_str(&text).expect("parses back");
        assert!(back == MotionConfig::default());
    }
}
