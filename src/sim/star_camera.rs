//! Star cameras (paper §2, §5, §6; conventions.md §3): when an image is taken, whether it
//! solves, and the solution's errors, its own σ's and when it is published; and the
//! alignment of camera 1 to camera 0.
//!
//! - **Trigger** ([`TriggerRule`]): an image is taken with mid-exposure at a 100.16 Hz
//!   tick when the boresight moves slower than 2′/s on the sky (the 300 ms exposure then
//!   blurs by under 0.6′), its acceleration is under a limit, and the previous image is at
//!   least `min_interval_s` old (one image per turnaround). The rule is causal: it fires
//!   on the first slow tick, as the flight computer would, not at the slowest one.
//! - **Outcome** ([`StarCameraModel::image`]): within `sun_avoidance_deg` of the sun an
//!   image never solves; otherwise a fraction `unsolved_fraction` fails (saturated or no
//!   match; ≈ 80 % of the flight's images solved, §6).
//! - **Errors**: each solution draws its own σ's, log-normal about the typical values
//!   (1.5″ on the sky per axis, 48″ in roll; the spread of fig. 6) with one factor for
//!   the three axes (an image with fewer stars is worse in all of them); the true camera
//!   attitude is then turned by Gaussian errors of those σ's, applied as the small
//!   rotation `exp(δ)·A_true` with `δ = Δdec·west + Δxdec·north + Δroll·boresight` in the
//!   equatorial frame, the three axes taken at the true boresight. This is exact near the
//!   pole too. In Euler angles, Δdec and Δra·cos dec are the drawn errors to first order;
//!   the Euler roll also picks up `−tan(dec)·Δxdec` (the turn of "north" along the
//!   displacement), which adds 1.8″ in quadrature to 48″ at dec −50°: negligible.
//!   The reported `sigma_ra_rad` is σ of ra itself, `σ_sky / cos dec` (conventions §3).
//! - **Publish time**: mid-exposure + exposure/2 (the image must be read out) + a
//!   log-normal solve latency of the configured mean and σ.

use nalgebra::Vector3;
use rand::{Rng, RngExt};
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;

use crate::Error;
use crate::model::attitude::Attitude;
use crate::model::kinematics::exp_so3;
use crate::model::time::Timestamp;
use crate::model::units::{arcmin_to_rad, arcsec_to_rad, deg_to_rad};
use crate::validate::{config_error, require_in_range, require_positive};

/// Below this `cos(dec)` the reported `sigma_ra_rad` uses it instead (at the pole ra is
/// undefined and its σ unbounded).
const MIN_COS_DEC: f64 = 1e-12;

/// A star camera's behaviour. The defaults are the paper's where it gives them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StarCameraConfig {
    /// Whether this camera takes images at all.
    pub enabled: bool,
    /// Exposure, s (§2: 300 ms at float).
    pub exposure_s: f64,
    /// Largest boresight speed on the sky at mid-exposure, ′/s (§2: 2′/s).
    pub max_speed_arcmin_s: f64,
    /// Largest boresight acceleration on the sky, ′/s². The paper names an acceleration
    /// condition without its value; 20′/s² lets the LD motion's turnarounds through
    /// (50–100° peak to peak at an 80 s period is 8–11′/s² on the sky at 54° elevation)
    /// and bounds the blur of an exposure centred on a stop to a·T²/8 ≈ 14″.
    pub max_accel_arcmin_s2: f64,
    /// Least time between two images, s (5 s: one image per turnaround).
    pub min_interval_s: f64,
    /// Typical (median) σ of dec and of cross-dec per solution, ″ (§2: 1.5″).
    pub sigma_sky_arcsec: f64,
    /// σ of `ln σ` across solutions (log-normal spread of fig. 6; 0.3 ≈ 30 %).
    pub sigma_spread: f64,
    /// Typical (median) σ of roll per solution, ″ (§2: 48″).
    pub sigma_roll_arcsec: f64,
    /// Mean solve time after the exposure ends, s.
    pub latency_mean_s: f64,
    /// σ of the solve time (log-normal), s.
    pub latency_sigma_s: f64,
    /// Fraction of images away from the sun that do not solve (§6: ~20 % overall).
    pub unsolved_fraction: f64,
    /// Share of the unsolved images reported `saturated`; the rest are `no_match`.
    pub saturated_share: f64,
    /// No solution within this angle of the sun, degrees (§6: 30°).
    pub sun_avoidance_deg: f64,
    /// Fraction of solutions that are outliers (0: off).
    pub outlier_fraction: f64,
    /// Smallest outlier displacement on the sky, ′.
    pub outlier_min_arcmin: f64,
    /// Largest outlier displacement on the sky, ′.
    pub outlier_max_arcmin: f64,
    /// The σ's the solutions and the `instrument` record state, as a factor on the σ's
    /// the errors are drawn with (1: the truth; 0.5: solutions that claim half their
    /// real σ's).
    pub stated_sigma_factor: f64,
}

impl Default for StarCameraConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            exposure_s: 0.3,
            max_speed_arcmin_s: 2.0,
            max_accel_arcmin_s2: 20.0,
            min_interval_s: 5.0,
            sigma_sky_arcsec: 1.5,
            sigma_spread: 0.3,
            sigma_roll_arcsec: 48.0,
            latency_mean_s: 2.0,
            latency_sigma_s: 0.5,
            unsolved_fraction: 0.2,
            saturated_share: 0.5,
            sun_avoidance_deg: 30.0,
            outlier_fraction: 0.0,
            outlier_min_arcmin: 1.0,
            outlier_max_arcmin: 10.0,
            stated_sigma_factor: 1.0,
        }
    }
}

impl StarCameraConfig {
    /// Checks every field; errors name `{prefix}.field`.
    pub fn validate(&self, prefix: &str) -> Result<(), Error> {
        let f = |name: &str| format!("{prefix}.{name}");
        require_positive(f("exposure_s"), self.exposure_s)?;
        require_positive(f("max_speed_arcmin_s"), self.max_speed_arcmin_s)?;
        require_positive(f("max_accel_arcmin_s2"), self.max_accel_arcmin_s2)?;
        require_in_range(f("min_interval_s"), self.min_interval_s, 0.0, f64::MAX)?;
        require_in_range(f("sigma_sky_arcsec"), self.sigma_sky_arcsec, 0.0, f64::MAX)?;
        require_in_range(f("sigma_spread"), self.sigma_spread, 0.0, 3.0)?;
        require_positive(f("stated_sigma_factor"), self.stated_sigma_factor)?;
        require_in_range(
            f("sigma_roll_arcsec"),
            self.sigma_roll_arcsec,
            0.0,
            f64::MAX,
        )?;
        require_in_range(f("latency_mean_s"), self.latency_mean_s, 0.0, f64::MAX)?;
        require_in_range(f("latency_sigma_s"), self.latency_sigma_s, 0.0, f64::MAX)?;
        if self.latency_sigma_s > 0.0 && self.latency_mean_s == 0.0 {
            return Err(config_error(
                f("latency_sigma_s"),
                "must be 0 when latency_mean_s is 0",
            ));
        }
        require_in_range(f("unsolved_fraction"), self.unsolved_fraction, 0.0, 1.0)?;
        require_in_range(f("saturated_share"), self.saturated_share, 0.0, 1.0)?;
        require_in_range(f("sun_avoidance_deg"), self.sun_avoidance_deg, 0.0, 180.0)?;
        require_in_range(f("outlier_fraction"), self.outlier_fraction, 0.0, 1.0)?;
        require_in_range(
            f("outlier_min_arcmin"),
            self.outlier_min_arcmin,
            0.0,
            f64::MAX,
        )?;
        require_in_range(
            f("outlier_max_arcmin"),
            self.outlier_max_arcmin,
            self.outlier_min_arcmin,
            f64::MAX,
        )
    }
}

/// The boresight's speed on the sky from the camera-frame rate: the part of ω
/// perpendicular to the boresight y_C, `√(ω1² + ω3²)`.
pub fn sky_speed_rad_s(omega_camera_rad_s: &Vector3<f64>) -> f64 {
    omega_camera_rad_s.x.hypot(omega_camera_rad_s.z)
}

/// The boresight's acceleration on the sky from two camera-frame rates `dt_s` apart,
/// `|Δ(ω1, ω3)|/dt`. It leaves out the turn of the camera frame about the boresight
/// (`ω2 × v`), which vanishes where the trigger matters, at a stop.
pub fn sky_accel_rad_s2(
    omega_before_rad_s: &Vector3<f64>,
    omega_after_rad_s: &Vector3<f64>,
    dt_s: f64,
) -> f64 {
    let change = omega_after_rad_s - omega_before_rad_s;
    change.x.hypot(change.z) / dt_s
}

/// The streaming trigger: call [`TriggerRule::update`] at every tick.
#[derive(Clone, Debug)]
pub struct TriggerRule {
    enabled: bool,
    max_speed_rad_s: f64,
    max_accel_rad_s2: f64,
    min_interval_s: f64,
    last_image: Option<Timestamp>,
}

impl TriggerRule {
    /// The rule of `config` (taken as validated).
    pub fn new(config: &StarCameraConfig) -> Self {
        Self {
            enabled: config.enabled,
            max_speed_rad_s: arcmin_to_rad(config.max_speed_arcmin_s),
            max_accel_rad_s2: arcmin_to_rad(config.max_accel_arcmin_s2),
            min_interval_s: config.min_interval_s,
            last_image: None,
        }
    }

    /// Whether to take an image with mid-exposure at `t`: the speed and |acceleration|
    /// are under their limits at `t` and the last image is at least `min_interval_s`
    /// before `t`. A `true` records `t` as the last image.
    pub fn update(&mut self, t: Timestamp, sky_speed_rad_s: f64, sky_accel_rad_s2: f64) -> bool {
        let slow = sky_speed_rad_s <= self.max_speed_rad_s
            && sky_accel_rad_s2.abs() <= self.max_accel_rad_s2;
        let rested = self
            .last_image
            .is_none_or(|last| t.seconds_since(last) >= self.min_interval_s);
        let fire = self.enabled && slow && rested;
        if fire {
            self.last_image = Some(t);
        }
        fire
    }

    /// Mid-exposure of the last image taken.
    pub fn last_image(&self) -> Option<Timestamp> {
        self.last_image
    }
}

/// Why an image did not solve.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash)]
pub enum FailReason {
    /// Too bright a sky or a reflection.
    Saturated,
    /// Within the sun avoidance angle.
    Sun,
    /// The camera moved too fast during the exposure.
    Blurred,
    /// The pattern matched no catalogue stars.
    NoMatch,
}

impl FailReason {
    /// The `reason` of the trigger message.
    pub fn as_str(self) -> &'static str {
        match self {
            FailReason::Saturated => "saturated",
            FailReason::Sun => "sun",
            FailReason::Blurred => "blurred",
            FailReason::NoMatch => "no_match",
        }
    }
}

/// A solved image: the camera frame's attitude at mid-exposure with its own σ's.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Solution {
    /// The measured `equatorial_from_camera` angles.
    pub attitude: Attitude,
    /// σ of ra itself, `σ_sky / cos dec`.
    pub sigma_ra_rad: f64,
    /// σ of dec.
    pub sigma_dec_rad: f64,
    /// σ of roll.
    pub sigma_roll_rad: f64,
}

/// What came of an image.
#[derive(Copy, Clone, Debug, PartialEq)]
pub enum ImageOutcome {
    /// A solution, available from `publish_time` on.
    Solved {
        solution: Solution,
        publish_time: Timestamp,
    },
    /// No solution.
    Failed { reason: FailReason },
}

impl ImageOutcome {
    /// The trigger message's `reason`: `"solved"` or the failure's.
    pub fn reason_str(&self) -> &'static str {
        match self {
            ImageOutcome::Solved { .. } => "solved",
            ImageOutcome::Failed { reason } => reason.as_str(),
        }
    }

    /// Whether the image solved.
    pub fn is_solved(&self) -> bool {
        matches!(self, ImageOutcome::Solved { .. })
    }
}

/// The random numbers of one image, all drawn whatever the outcome so that one image's
/// fate does not shift the stream for the next.
struct ImageDraws {
    fail_u: f64,
    kind_u: f64,
    spread_z: f64,
    error_z: [f64; 3],
    latency_z: f64,
    outlier_u: f64,
    outlier_size_u: f64,
    outlier_direction_u: f64,
}

impl ImageDraws {
    fn draw(rng: &mut impl Rng) -> Self {
        let mut normal = || -> f64 { rng.sample(StandardNormal) };
        let spread_z = normal();
        let error_z = [normal(), normal(), normal()];
        let latency_z = normal();
        Self {
            fail_u: rng.random(),
            kind_u: rng.random(),
            spread_z,
            error_z,
            latency_z,
            outlier_u: rng.random(),
            outlier_size_u: rng.random(),
            outlier_direction_u: rng.random(),
        }
    }
}

/// One star camera's images.
#[derive(Clone, Debug)]
pub struct StarCameraModel {
    config: StarCameraConfig,
    camera: u32,
}

impl StarCameraModel {
    /// Camera number `camera` (0 or 1) with `config` (validated).
    pub fn new(config: &StarCameraConfig, camera: u32) -> Result<Self, Error> {
        config.validate(&format!("star_camera.{camera}"))?;
        Ok(Self {
            config: config.clone(),
            camera,
        })
    }

    /// The camera's number.
    pub fn camera(&self) -> u32 {
        self.camera
    }

    /// The exposure, s.
    pub fn exposure_s(&self) -> f64 {
        self.config.exposure_s
    }

    /// The outcome of an image with mid-exposure at `t_mid` when the camera's true
    /// attitude is `truth_camera` and its boresight is `sun_separation_rad` from the sun.
    pub fn image(
        &mut self,
        rng: &mut impl Rng,
        t_mid: Timestamp,
        truth_camera: &Attitude,
        sun_separation_rad: f64,
    ) -> ImageOutcome {
        self.image_at_speed(rng, t_mid, truth_camera, sun_separation_rad, 0.0)
    }

    /// As [`StarCameraModel::image`] for an image taken at `sky_speed_rad_s` (e.g. at a
    /// trigger time replayed from a flight): faster than the limit it is `Blurred`.
    pub fn image_at_speed(
        &mut self,
        rng: &mut impl Rng,
        t_mid: Timestamp,
        truth_camera: &Attitude,
        sun_separation_rad: f64,
        sky_speed_rad_s: f64,
    ) -> ImageOutcome {
        let draws = ImageDraws::draw(rng);
        let config = &self.config;
        let reason = if sun_separation_rad < deg_to_rad(config.sun_avoidance_deg) {
            Some(FailReason::Sun)
        } else if sky_speed_rad_s > arcmin_to_rad(config.max_speed_arcmin_s) {
            Some(FailReason::Blurred)
        } else if draws.fail_u < config.unsolved_fraction {
            Some(if draws.kind_u < config.saturated_share {
                FailReason::Saturated
            } else {
                FailReason::NoMatch
            })
        } else {
            None
        };
        match reason {
            Some(reason) => ImageOutcome::Failed { reason },
            None => ImageOutcome::Solved {
                solution: self.solve(&draws, truth_camera),
                publish_time: self.publish_time(&draws, t_mid),
            },
        }
    }

    /// The solution: per-solution σ's, then the error rotation applied to the truth.
    fn solve(&self, draws: &ImageDraws, truth_camera: &Attitude) -> Solution {
        let config = &self.config;
        let factor = (config.sigma_spread * draws.spread_z).exp();
        let sigma_sky_rad = arcsec_to_rad(config.sigma_sky_arcsec) * factor;
        let sigma_roll_rad = arcsec_to_rad(config.sigma_roll_arcsec) * factor;
        let [z_dec, z_xdec, z_roll] = draws.error_z;
        let (mut ddec_rad, mut dxdec_rad) = (sigma_sky_rad * z_dec, sigma_sky_rad * z_xdec);
        if draws.outlier_u < config.outlier_fraction {
            let size_rad = arcmin_to_rad(
                config.outlier_min_arcmin
                    + (config.outlier_max_arcmin - config.outlier_min_arcmin)
                        * draws.outlier_size_u,
            );
            let (s, c) = (TAU * draws.outlier_direction_u).sin_cos();
            ddec_rad = size_rad * c;
            dxdec_rad = size_rad * s;
        }
        let attitude = perturb_on_sky(truth_camera, ddec_rad, dxdec_rad, sigma_roll_rad * z_roll);
        let stated = config.stated_sigma_factor;
        Solution {
            attitude,
            sigma_ra_rad: stated * sigma_sky_rad / attitude.dec_rad.cos().max(MIN_COS_DEC),
            sigma_dec_rad: stated * sigma_sky_rad,
            sigma_roll_rad: stated * sigma_roll_rad,
        }
    }

    /// Mid-exposure + exposure/2 + a log-normal latency of the configured mean and σ.
    fn publish_time(&self, draws: &ImageDraws, t_mid: Timestamp) -> Timestamp {
        let config = &self.config;
        let latency_s = if config.latency_mean_s > 0.0 {
            let log_variance = (config.latency_sigma_s / config.latency_mean_s)
                .powi(2)
                .ln_1p();
            let log_mean = config.latency_mean_s.ln() - 0.5 * log_variance;
            (log_mean + log_variance.sqrt() * draws.latency_z).exp()
        } else {
            0.0
        };
        t_mid
            .offset_by_s(0.5 * config.exposure_s + latency_s)
            .unwrap_or(Timestamp(u64::MAX))
    }
}

/// `exp(δ)·A` with `δ = Δdec·west + Δxdec·north + Δroll·boresight`, the axes at `truth`'s
/// boresight: the boresight moves by Δdec toward north and by Δxdec toward east, and
/// the frame turns by Δroll about the boresight.
pub fn perturb_on_sky(truth: &Attitude, ddec_rad: f64, dxdec_rad: f64, droll_rad: f64) -> Attitude {
    let (s_ra, c_ra) = truth.ra_rad.sin_cos();
    let (s_dec, c_dec) = truth.dec_rad.sin_cos();
    let west = Vector3::new(s_ra, -c_ra, 0.0);
    let north = Vector3::new(-c_ra * s_dec, -s_ra * s_dec, c_dec);
    let boresight = Vector3::new(c_ra * c_dec, s_ra * c_dec, s_dec);
    let rotation_vector = west * ddec_rad + north * dxdec_rad + boresight * droll_rad;
    Attitude::from_equatorial_from_camera(
        &(exp_so3(&rotation_vector) * truth.equatorial_from_camera()),
    )
}

/// How camera 1 sits relative to camera 0, and what the team measured before flight.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraAlignmentConfig {
    /// The true `[r1, r2, r3]` of camera 1's frame relative to camera 0's, degrees, in R's
    /// convention; `null` to draw each from N(0, `draw_sigma_deg`).
    pub alignment_deg: Option<[f64; 3]>,
    /// σ of each drawn angle, degrees (the cameras are mounted roughly parallel).
    pub draw_sigma_deg: f64,
    /// σ of the pre-flight measurement of each angle, ″ (what `instrument` records is
    /// the truth plus this error).
    pub measurement_error_arcsec: f64,
}

impl Default for CameraAlignmentConfig {
    fn default() -> Self {
        Self {
            alignment_deg: None,
            draw_sigma_deg: 1.0,
            measurement_error_arcsec: 10.0,
        }
    }
}

/// Camera 1's true alignment and its pre-flight measurement, `[r1, r2, r3]` in radians:
/// `truth` and `instrument` record them as `star_camera.1.alignment_rad`.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct CameraAlignment {
    /// The true angles.
    pub true_rad: [f64; 3],
    /// The measured angles (truth + measurement error).
    pub measured_rad: [f64; 3],
}

impl CameraAlignmentConfig {
    /// Checks every field; errors name `{prefix}.field`.
    pub fn validate(&self, prefix: &str) -> Result<(), Error> {
        if let Some(angles) = self.alignment_deg
            && angles.iter().any(|a| !a.is_finite() || a.abs() > 180.0)
        {
            return Err(config_error(
                format!("{prefix}.alignment_deg"),
                format!("each angle must be finite and within ±180°, got {angles:?}"),
            ));
        }
        require_in_range(
            format!("{prefix}.draw_sigma_deg"),
            self.draw_sigma_deg,
            0.0,
            90.0,
        )?;
        require_in_range(
            format!("{prefix}.measurement_error_arcsec"),
            self.measurement_error_arcsec,
            0.0,
            f64::MAX,
        )
    }

    /// The true alignment (configured or drawn) and its measurement. Always draws six
    /// normals, so the stream does not depend on whether the angles are configured.
    pub fn draw(&self, rng: &mut impl Rng) -> CameraAlignment {
        let mut normal = || -> f64 { rng.sample(StandardNormal) };
        let drawn = [(); 3].map(|()| deg_to_rad(self.draw_sigma_deg) * normal());
        let error = [(); 3].map(|()| arcsec_to_rad(self.measurement_error_arcsec) * normal());
        let true_rad = self.alignment_deg.map_or(drawn, |a| a.map(deg_to_rad));
        CameraAlignment {
            true_rad,
            measured_rad: [0, 1, 2].map(|i| true_rad[i] + error[i]),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::attitude::sky_difference;
    use crate::model::gyro::{RotationAngles, camera_from_box};
    use crate::model::kinematics::log_so3;
    use crate::model::sensor::{camera0_from_camera1, camera1_attitude};
    use crate::model::units::{rad_to_arcmin, rad_to_arcsec};
    use crate::sim::rng::{Stream, stream_rng};
    use approx::assert_relative_eq;

    const START: Timestamp = Timestamp(1_356_739_200_000_000_000);

    fn at_s(t_s: f64) -> Timestamp {
        START.offset_by_s(t_s).expect("in range")
    }

    #[test]
    fn trigger_fires_once_per_turnaround() {
        // A sky speed |v0·cos(2πt/80 s)|: stops every 40 s, 8′/s² there.
        let config = StarCameraConfig::default();
        let mut rule = TriggerRule::new(&config);
        let peak_rad_s = deg_to_rad(1.7);
        let mut fired = Vec::new();
        for k in 0..(400.0 * 100.16) as u64 {
            let t_s = k as f64 / 100.16;
            let phase = TAU * t_s / 80.0;
            let speed = (peak_rad_s * phase.cos()).abs();
            let accel = peak_rad_s * TAU / 80.0 * phase.sin().abs();
            if rule.update(at_s(t_s), speed, accel) {
                assert!(
                    rad_to_arcmin(speed) <= 2.0,
                    "fired at {} ′/s",
                    rad_to_arcmin(speed)
                );
                fired.push(t_s);
            }
        }
        assert_eq!(fired.len(), 10, "{fired:?}");
        for pair in fired.windows(2) {
            assert!((pair[1] - pair[0] - 40.0).abs() < 0.05, "{pair:?}");
        }
        // Too strong an acceleration blocks; a disabled camera never fires.
        let mut strict = TriggerRule::new(&StarCameraConfig {
            max_accel_arcmin_s2: 1.0,
            ..config.clone()
        });
        assert!(!strict.update(START, 0.0, arcmin_to_rad(2.0)));
        assert!(strict.update(START, 0.0, arcmin_to_rad(0.5)));
        assert!(!strict.update(at_s(4.99), 0.0, 0.0));
        assert!(strict.update(at_s(5.0), 0.0, 0.0));
        let mut off = TriggerRule::new(&StarCameraConfig {
            enabled: false,
            ..config
        });
        assert!(!off.update(START, 0.0, 0.0));
        assert!(off.last_image().is_none());
    }

    #[test]
    fn sky_speed_ignores_roll_rate() {
        let omega = Vector3::new(3.0, 100.0, 4.0);
        assert!((sky_speed_rad_s(&omega) - 5.0).abs() < 1e-15);
        let later = Vector3::new(3.0, -50.0, 4.5);
        assert!((sky_accel_rad_s2(&omega, &later, 0.5) - 1.0).abs() < 1e-15);
    }

    fn solutions(
        config: &StarCameraConfig,
        truth: &Attitude,
        count: usize,
        seed: u64,
    ) -> Vec<(ImageOutcome, Timestamp)> {
        let mut model = StarCameraModel::new(config, 0).expect("valid");
        let mut rng = stream_rng(seed, Stream::StarCamera(0));
        (0..count)
            .map(|i| {
                let t_mid = at_s(40.0 * i as f64);
                (model.image(&mut rng, t_mid, truth, 1.0), t_mid)
            })
            .collect()
    }

    #[test]
    fn solution_errors_match_their_sigmas() {
        let truth = Attitude::new(1.2, deg_to_rad(-50.0), 0.4);
        let config = StarCameraConfig {
            unsolved_fraction: 0.0,
            ..StarCameraConfig::default()
        };
        let outcomes = solutions(&config, &truth, 6000, 1);
        let (mut dec2, mut xdec2, mut roll2, mut ln_sigma, mut ln_sigma2) =
            (0.0, 0.0, 0.0, 0.0, 0.0);
        let mut n = 0.0;
        for (outcome, _) in &outcomes {
            let ImageOutcome::Solved { solution, .. } = outcome else {
                panic!("all solve: {outcome:?}");
            };
            let d = sky_difference(&solution.attitude, &truth);
            let sigma_xdec = solution.sigma_ra_rad * solution.attitude.dec_rad.cos();
            assert_relative_eq!(sigma_xdec, solution.sigma_dec_rad, max_relative = 1e-12);
            dec2 += (d.ddec_rad / solution.sigma_dec_rad).powi(2);
            xdec2 += (d.dxdec_rad / sigma_xdec).powi(2);
            roll2 += (d.droll_rad / solution.sigma_roll_rad).powi(2);
            let ln_arcsec = rad_to_arcsec(solution.sigma_dec_rad).ln();
            ln_sigma += ln_arcsec;
            ln_sigma2 += ln_arcsec * ln_arcsec;
            n += 1.0;
        }
        // Normalised errors have unit σ (±1.8 % at 6000 draws).
        for (name, sum) in [("dec", dec2), ("xdec", xdec2), ("roll", roll2)] {
            let sigma = (sum / n).sqrt();
            assert!(
                (sigma - 1.0).abs() < 0.05,
                "{name}: normalised σ {sigma:.3}"
            );
        }
        let median_arcsec = (ln_sigma / n).exp();
        let spread = (ln_sigma2 / n - (ln_sigma / n).powi(2)).sqrt();
        assert!(
            (median_arcsec - 1.5).abs() < 0.03,
            "median σ {median_arcsec:.3}″"
        );
        assert!((spread - 0.3).abs() < 0.02, "spread {spread:.3}");
    }

    #[test]
    fn errors_are_right_at_the_pole() {
        // 0.0036″ from the pole: Euler angles are useless, the rotation is not.
        let truth = Attitude::new(0.3, deg_to_rad(90.0 - 1e-6), 0.0);
        let config = StarCameraConfig {
            unsolved_fraction: 0.0,
            sigma_spread: 0.0,
            ..StarCameraConfig::default()
        };
        let outcomes = solutions(&config, &truth, 4000, 2);
        let mut sums = [0.0; 3];
        for (outcome, _) in &outcomes {
            let ImageOutcome::Solved { solution, .. } = outcome else {
                panic!("solves");
            };
            // Error rotation in camera axes: x, z on the sky, y about the boresight.
            let error = log_so3(
                &(truth.equatorial_from_camera().inverse()
                    * solution.attitude.equatorial_from_camera()),
            );
            for (s, e) in sums.iter_mut().zip(error.iter()) {
                *s += e * e;
            }
        }
        let sigma_arcsec = sums.map(|s| rad_to_arcsec((s / 4000.0).sqrt()));
        for (axis, want) in [(0, 1.5), (2, 1.5), (1, 48.0)] {
            let got = sigma_arcsec[axis];
            assert!((got / want - 1.0).abs() < 0.05, "axis {axis}: {got:.3}″");
        }
    }

    #[test]
    fn failures_sun_outliers_and_latency() {
        let truth = Attitude::new(2.0, deg_to_rad(-40.0), 0.0);
        let config = StarCameraConfig {
            outlier_fraction: 0.1,
            ..StarCameraConfig::default()
        };
        let outcomes = solutions(&config, &truth, 5000, 3);
        let mut counts = std::collections::HashMap::new();
        let (mut outliers, mut solved, mut latency_sum, mut latency2) = (0, 0, 0.0, 0.0);
        for (outcome, t_mid) in &outcomes {
            *counts.entry(outcome.reason_str()).or_insert(0) += 1;
            if let ImageOutcome::Solved {
                solution,
                publish_time,
            } = outcome
            {
                solved += 1;
                let offset_rad =
                    crate::model::attitude::boresight_separation_rad(&solution.attitude, &truth);
                if rad_to_arcmin(offset_rad) >= 1.0 {
                    assert!(rad_to_arcmin(offset_rad) <= 10.0 + 1e-9);
                    outliers += 1;
                }
                let latency_s = publish_time.seconds_since(*t_mid) - 0.15;
                assert!(latency_s > 0.0);
                latency_sum += latency_s;
                latency2 += latency_s * latency_s;
            }
        }
        let solved_fraction = f64::from(solved) / 5000.0;
        assert!((solved_fraction - 0.8).abs() < 0.02, "{solved_fraction}");
        let saturated = f64::from(counts["saturated"]);
        let no_match = f64::from(counts["no_match"]);
        assert!((saturated / (saturated + no_match) - 0.5).abs() < 0.05);
        let outlier_fraction = f64::from(outliers) / f64::from(solved);
        assert!((outlier_fraction - 0.1).abs() < 0.015, "{outlier_fraction}");
        let mean_s = latency_sum / f64::from(solved);
        let sigma_s = (latency2 / f64::from(solved) - mean_s * mean_s).sqrt();
        assert!((mean_s - 2.0).abs() < 0.03, "latency mean {mean_s}");
        assert!((sigma_s - 0.5).abs() < 0.03, "latency σ {sigma_s}");
        // Near the sun nothing solves; a fast image is blurred.
        let mut model = StarCameraModel::new(&StarCameraConfig::default(), 1).expect("valid");
        let mut rng = stream_rng(3, Stream::StarCamera(1));
        for _ in 0..100 {
            let outcome = model.image(&mut rng, START, &truth, deg_to_rad(29.9));
            assert_eq!(outcome.reason_str(), "sun");
        }
        let outcome = model.image_at_speed(
            &mut rng,
            START,
            &truth,
            deg_to_rad(90.0),
            arcmin_to_rad(2.1),
        );
        assert_eq!(
            outcome,
            ImageOutcome::Failed {
                reason: FailReason::Blurred
            }
        );
        assert_eq!(model.camera(), 1);
    }

    #[test]
    fn same_seed_same_outcomes() {
        let truth = Attitude::new(2.0, deg_to_rad(-40.0), 0.1);
        let config = StarCameraConfig::default();
        let a = solutions(&config, &truth, 50, 7);
        assert_eq!(a, solutions(&config, &truth, 50, 7));
        assert_ne!(a, solutions(&config, &truth, 50, 8));
    }

    #[test]
    fn reasons_spell_as_the_catalogue() {
        let names = [
            FailReason::Saturated,
            FailReason::Sun,
            FailReason::Blurred,
            FailReason::NoMatch,
        ]
        .map(FailReason::as_str);
        assert_eq!(names, ["saturated", "sun", "blurred", "no_match"]);
    }

    #[test]
    fn camera1_follows_the_alignment_convention() {
        let alignment_rad = [0.01, -0.02, 0.015];
        // Same convention as the gyro box rotation R.
        let r = camera_from_box(&RotationAngles::from_array(alignment_rad));
        assert_relative_eq!(camera0_from_camera1(alignment_rad), r, epsilon = 1e-16);
        let camera0 = Attitude::new(1.0, deg_to_rad(-45.0), 0.3);
        let camera1 = camera1_attitude(&camera0, alignment_rad);
        // Camera 1's boresight is camera 0's frame applied to R·e_y.
        let want = camera0.equatorial_from_camera() * (r * Vector3::y());
        assert_relative_eq!(camera1.boresight(), want, epsilon = 1e-14);
        // Zero alignment: the same attitude.
        let same = camera1_attitude(&camera0, [0.0; 3]);
        assert!(crate::model::attitude::angular_separation_rad(&same, &camera0) < 1e-14);

        let config = CameraAlignmentConfig::default();
        let mut rng = stream_rng(1, Stream::CameraAlignment);
        let (mut error2, mut angle2) = (0.0, 0.0);
        for _ in 0..2000 {
            let drawn = config.draw(&mut rng);
            for i in 0..3 {
                error2 += (drawn.measured_rad[i] - drawn.true_rad[i]).powi(2);
                angle2 += drawn.true_rad[i].powi(2);
            }
        }
        let error_arcsec = rad_to_arcsec((error2 / 6000.0).sqrt());
        let angle_deg = (angle2 / 6000.0).sqrt().to_degrees();
        assert!((error_arcsec - 10.0).abs() < 0.4, "{error_arcsec}");
        assert!((angle_deg - 1.0).abs() < 0.04, "{angle_deg}");
        let fixed = CameraAlignmentConfig {
            alignment_deg: Some([0.5, -1.0, 2.0]),
            ..config
        };
        let drawn = fixed.draw(&mut rng);
        assert_relative_eq!(drawn.true_rad[2], deg_to_rad(2.0), epsilon = 1e-15);
    }

    #[test]
    fn validation_names_the_field() {
        let base = StarCameraConfig::default();
        assert!(base.validate("s").is_ok());
        let cases = [
            (
                StarCameraConfig {
                    exposure_s: 0.0,
                    ..base.clone()
                },
                "exposure_s",
            ),
            (
                StarCameraConfig {
                    sigma_sky_arcsec: -1.0,
                    ..base.clone()
                },
                "sigma_sky_arcsec",
            ),
            (
                StarCameraConfig {
                    unsolved_fraction: 1.5,
                    ..base.clone()
                },
                "unsolved_fraction",
            ),
            (
                StarCameraConfig {
                    outlier_max_arcmin: 0.5,
                    ..base.clone()
                },
                "outlier_max_arcmin",
            ),
            (
                StarCameraConfig {
                    sun_avoidance_deg: f64::NAN,
                    ..base.clone()
                },
                "sun_avoidance_deg",
            ),
        ];
        for (config, field) in cases {
            match config.validate("star_camera.0") {
                Err(Error::Config { field: got, .. }) => {
                    assert_eq!(got, format!("star_camera.0.{field}"));
                }
                other => panic!("{field}: {other:?}"),
            }
        }
        let bad = CameraAlignmentConfig {
            alignment_deg: Some([0.0, f64::INFINITY, 0.0]),
            ..CameraAlignmentConfig::default()
        };
        assert!(matches!(
            bad.validate("star_camera.1"),
            Err(Error::Config { field, .. }) if field == "star_camera.1.alignment_deg"
        ));
        let parsed: StarCameraConfig =
            serde_json::from_str(r#"{"exposure_s": 0.5}"#).expect("partial");
        assert!((parsed.exposure_s - 0.5).abs() < 1e-15);
        assert!(serde_json::from_str::<StarCameraConfig>(r#"{"exposure": 0.5}"#).is_err());
        let parsed: CameraAlignmentConfig =
            serde_json::from_str(r#"{"alignment_deg": [1, 2, 3]}"#).expect("partial");
        assert_eq!(parsed.alignment_deg, Some([1.0, 2.0, 3.0]));
    }
}
