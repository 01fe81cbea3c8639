//! One conversion per wire type: a decoded message into its domain value
//! ([`crate::model::sensor`]), refusing what no sensor can report with an error that
//! names the file, topic, log time and field. Every command reads its inputs through
//! these, so a value is checked the same way wherever it is used.
//!
//! Beyond "finite", each value must lie within a physical range (the constants below,
//! each with its reason): a value outside is a broken field, not a measurement, and
//! the filter would otherwise fail on it far from the cause (a gyro rate of 1e300 rad/s
//! or a σ of 1e-300 rad ends as a covariance that is not positive definite).

use std::f64::consts::{FRAC_PI_2, PI};
use std::path::Path;

use nalgebra::Vector3;

use crate::error::{Error, Result};
use crate::io::Stamped;
use crate::io::messages::{
    AttitudeMsg, CoarseReadingMsg, GpsPositionMsg, GyroRatesMsg, StarCameraSolutionMsg,
};
use crate::model::astro::Observer;
use crate::model::attitude::Attitude;
use crate::model::sensor::{CoarseReading, GyroSample, StarCameraSolution};
use crate::model::time::Timestamp;
use crate::validate::Readable;

/// The largest rate a gyro axis may read, rad/s (≈ 2900°/s, 8 turns a second). The
/// widest-range rate gyros made (MEMS, ±2000°/s ≈ 35 rad/s full scale) cannot report
/// more, and a telescope slews at degrees per second; a larger reading is a broken
/// field, not a rotation.
pub const MAX_GYRO_RATE_RAD_S: f64 = 50.0;

/// The smallest σ a star-camera solution may claim, rad (≈ 0.2 µas). A star camera
/// resolves a frame to ~0.1–10″ (5e-7–5e-5 rad), and even space astrometry reaches only
/// ~10 µas (5e-11 rad) after years of averaging; the floor sits below that, where the
/// noise-free tests' 1e-4″ (4.8e-10 rad) still passes, and the filter reconstructs
/// 30 min white- and full-noise flights with every σ at it. A smaller σ is no
/// measurement; at 1e-300 its weight 1/σ² overflows and the filter's covariance stops
/// being positive definite, far from the cause.
pub const MIN_SOLUTION_SIGMA_RAD: f64 = 1e-12;

/// The largest σ a solution may claim on the sky or in roll, rad: an angle known no
/// better than ±π says nothing about where the camera points. RA's own σ is
/// `σ_sky / cos dec`, so it is bounded on the sky (`sigma_ra_rad·cos dec`), and beyond
/// that only by [`MAX_SIGMA_RA_RAD`].
pub const MAX_SOLUTION_SIGMA_RAD: f64 = PI;

/// The largest `sigma_ra_rad`, rad. Near a pole RA is undefined and its σ grows without
/// bound (`σ_sky / cos dec`; the simulator clamps cos dec at 1e-12, so a 1.5″ camera
/// writes up to 7e6 rad). 1e12 rad keeps σ² = 1e24 far inside an f64, where the
/// filter's update still weighs the solution as nothing in RA; 1e300 would overflow.
pub const MAX_SIGMA_RA_RAD: f64 = 1e12;

/// The largest magnitude of an angle taken modulo a turn (RA, roll, azimuth), rad. A
/// writer may use [0, 2π), ±π, or unwrap a few turns; no convention writes 16 turns,
/// and beyond that the trigonometry of an f64 starts to lose the arcseconds.
pub const MAX_WRAPPED_ANGLE_RAD: f64 = 100.0;

/// The altitudes an observer may be at, m: from below the Dead Sea's shore (−430 m) to
/// 100 km, the edge of space, above any balloon (≤ 53 km).
pub const ALTITUDE_RANGE_M: (f64, f64) = (-1_000.0, 100_000.0);

/// An [`Error::InvalidValue`] for `field` of the message at `log_time` on `topic`.
pub fn invalid(
    path: &Path,
    topic: &str,
    log_time: Timestamp,
    field: &str,
    reason: impl Into<String>,
) -> Error {
    Error::InvalidValue {
        path: path.to_path_buf(),
        topic: topic.to_string(),
        log_time,
        field: field.to_string(),
        reason: reason.into(),
    }
}

/// The message's fields `(name, value)` must be finite angles: `wrapped` ones (RA,
/// roll, azimuth) within ±[`MAX_WRAPPED_ANGLE_RAD`], a dec within ±π/2, an elevation
/// within ±π.
fn check_angles(
    path: &Path,
    topic: &str,
    t: Timestamp,
    fields: &[(&str, f64, AngleKind)],
) -> Result<()> {
    for &(field, value, kind) in fields {
        let (limit, limit_text, why) = match kind {
            AngleKind::Wrapped => (
                MAX_WRAPPED_ANGLE_RAD,
                "±100 rad",
                "no angle convention writes 16 turns",
            ),
            AngleKind::Latitude => (FRAC_PI_2, "±π/2", "a pole is as far as it goes"),
            AngleKind::Elevation => (PI, "±π", "past the zenith is as far as a mount tips"),
        };
        if !value.is_finite() {
            return Err(invalid(
                path,
                topic,
                t,
                field,
                format!("an angle must be finite, got {value}"),
            ));
        }
        if value.abs() > limit {
            return Err(invalid(
                path,
                topic,
                t,
                field,
                format!(
                    "must be within {limit_text} ({why}), got {} rad",
                    Readable(value)
                ),
            ));
        }
    }
    Ok(())
}

/// How far an angle may go: modulo a turn, pole to pole, or (an elevation a sensor
/// reads, which noise or a mount may carry past the zenith) a half turn either way.
#[derive(Copy, Clone)]
enum AngleKind {
    Wrapped,
    Latitude,
    Elevation,
}

/// A `/star_camera/N/solution` message as camera `camera`'s solution: angles finite
/// (RA and roll within ±[`MAX_WRAPPED_ANGLE_RAD`], dec within ±90°), σ's from
/// [`MIN_SOLUTION_SIGMA_RAD`] to [`MAX_SOLUTION_SIGMA_RAD`] (RA's on the sky, and at
/// most [`MAX_SIGMA_RA_RAD`]); the publish time no earlier than the log time.
pub fn star_camera_solution(
    path: &Path,
    topic: &str,
    camera: u32,
    m: &Stamped<StarCameraSolutionMsg>,
) -> Result<StarCameraSolution> {
    let s = &m.message;
    let t = m.log_time;
    check_angles(
        path,
        topic,
        t,
        &[
            ("ra_rad", s.ra_rad, AngleKind::Wrapped),
            ("dec_rad", s.dec_rad, AngleKind::Latitude),
            ("roll_rad", s.roll_rad, AngleKind::Wrapped),
        ],
    )?;
    for (field, value) in [
        ("sigma_ra_rad", s.sigma_ra_rad),
        ("sigma_dec_rad", s.sigma_dec_rad),
        ("sigma_roll_rad", s.sigma_roll_rad),
    ] {
        if !(value.is_finite() && value > 0.0) {
            return Err(invalid(
                path,
                topic,
                t,
                field,
                format!("a σ must be finite and positive, got {}", Readable(value)),
            ));
        }
        if value < MIN_SOLUTION_SIGMA_RAD {
            return Err(invalid(
                path,
                topic,
                t,
                field,
                format!(
                    "a σ of {} rad is below {} rad (0.2 µas), finer than any star camera measures",
                    Readable(value),
                    Readable(MIN_SOLUTION_SIGMA_RAD)
                ),
            ));
        }
        let on_sky_rad = if field == "sigma_ra_rad" {
            value * s.dec_rad.cos()
        } else {
            value
        };
        if on_sky_rad > MAX_SOLUTION_SIGMA_RAD {
            let what = if field == "sigma_ra_rad" {
                " on the sky (σ·cos dec)"
            } else {
                ""
            };
            return Err(invalid(
                path,
                topic,
                t,
                field,
                format!(
                    "a σ of {} rad{what} is above π: an angle that uncertain carries no information",
                    Readable(on_sky_rad)
                ),
            ));
        }
        if value > MAX_SIGMA_RA_RAD {
            return Err(invalid(
                path,
                topic,
                t,
                field,
                format!(
                    "a σ of {} rad is above {} rad, where its square leaves the range the filter can weigh",
                    Readable(value),
                    Readable(MAX_SIGMA_RA_RAD)
                ),
            ));
        }
    }
    Ok(StarCameraSolution {
        t,
        publish_time: m.publish_time.max(t),
        camera,
        attitude: Attitude::new(s.ra_rad, s.dec_rad, s.roll_rad),
        sigma_ra_rad: s.sigma_ra_rad,
        sigma_dec_rad: s.sigma_dec_rad,
        sigma_roll_rad: s.sigma_roll_rad,
    })
}

/// A `/gyro/<box>` message as a gyro sample: the three rates finite and within
/// ±[`MAX_GYRO_RATE_RAD_S`].
pub fn gyro_sample(
    path: &Path,
    topic: &str,
    log_time: Timestamp,
    m: &GyroRatesMsg,
) -> Result<GyroSample> {
    for (i, &rate) in m.rate_rad_s.iter().enumerate() {
        // The common case allocates nothing: the field's name only for an error.
        if rate.is_finite() && rate.abs() <= MAX_GYRO_RATE_RAD_S {
            continue;
        }
        let field = format!("rate_rad_s[{i}]");
        if !rate.is_finite() {
            return Err(invalid(
                path,
                topic,
                log_time,
                &field,
                format!("must be finite, got {rate}"),
            ));
        }
        if rate.abs() > MAX_GYRO_RATE_RAD_S {
            return Err(invalid(
                path,
                topic,
                log_time,
                &field,
                format!(
                    "a rate of {} rad/s is beyond ±{} rad/s, more than any rate gyro reads and no telescope's motion",
                    Readable(rate),
                    MAX_GYRO_RATE_RAD_S
                ),
            ));
        }
    }
    Ok(GyroSample {
        t: log_time,
        rate_rad_s: Vector3::from(m.rate_rad_s),
    })
}

/// A `/coarse/<sensor>` message as a reading: one that says it is valid must hold at
/// least one angle, and finite ones; otherwise it is kept as not valid (a sensor out of
/// coverage or dropped out reads so). A finite angle out of range (azimuth beyond
/// ±[`MAX_WRAPPED_ANGLE_RAD`], elevation beyond ±π) is no reading at all: an error.
pub fn coarse_reading(
    path: &Path,
    topic: &str,
    log_time: Timestamp,
    m: &CoarseReadingMsg,
) -> Result<CoarseReading> {
    let finite = |x: &Option<f64>| x.filter(|v| v.is_finite());
    let mut angles = Vec::with_capacity(2);
    if let Some(az) = finite(&m.az_rad) {
        angles.push(("az_rad", az, AngleKind::Wrapped));
    }
    if let Some(el) = finite(&m.el_rad) {
        angles.push(("el_rad", el, AngleKind::Elevation));
    }
    check_angles(path, topic, log_time, &angles)?;
    let valid = m.valid
        && m.az_rad.is_none_or(f64::is_finite)
        && m.el_rad.is_none_or(f64::is_finite)
        && (m.az_rad.is_some() || m.el_rad.is_some());
    Ok(CoarseReading {
        az_rad: m.az_rad,
        el_rad: m.el_rad,
        valid,
    })
}

/// A `/gps/position` message as the observer's place: finite values, latitude within
/// ±90°, longitude within ±360°, altitude within [`ALTITUDE_RANGE_M`].
pub fn gps_observer(
    path: &Path,
    topic: &str,
    log_time: Timestamp,
    m: &GpsPositionMsg,
) -> Result<Observer> {
    for (field, value) in [
        ("lat_deg", m.lat_deg),
        ("lon_deg", m.lon_deg),
        ("alt_m", m.alt_m),
    ] {
        if !value.is_finite() {
            return Err(invalid(path, topic, log_time, field, "not finite"));
        }
    }
    if m.lat_deg.abs() > 90.0 {
        return Err(invalid(
            path,
            topic,
            log_time,
            "lat_deg",
            format!("beyond ±90°, got {}", Readable(m.lat_deg)),
        ));
    }
    if m.lon_deg.abs() > 360.0 {
        return Err(invalid(
            path,
            topic,
            log_time,
            "lon_deg",
            format!(
                "beyond ±360° (any longitude convention), got {}",
                Readable(m.lon_deg)
            ),
        ));
    }
    let (lowest_m, highest_m) = ALTITUDE_RANGE_M;
    if !(lowest_m..=highest_m).contains(&m.alt_m) {
        return Err(invalid(
            path,
            topic,
            log_time,
            "alt_m",
            format!(
                "must be within [{lowest_m}, {highest_m}] m (below the Dead Sea to the edge of space), got {} m",
                Readable(m.alt_m)
            ),
        ));
    }
    Ok(Observer::from_deg(m.lat_deg, m.lon_deg, m.alt_m))
}

/// An attitude message (`/truth/attitude`, `/reconstruction/attitude`, …) as an
/// attitude: the three angles finite, RA and roll within ±[`MAX_WRAPPED_ANGLE_RAD`],
/// dec within ±90°.
pub fn attitude(
    path: &Path,
    topic: &str,
    log_time: Timestamp,
    m: &AttitudeMsg,
) -> Result<Attitude> {
    check_angles(
        path,
        topic,
        log_time,
        &[
            ("ra_rad", m.ra_rad, AngleKind::Wrapped),
            ("dec_rad", m.dec_rad, AngleKind::Latitude),
            ("roll_rad", m.roll_rad, AngleKind::Wrapped),
        ],
    )?;
    Ok(Attitude::new(m.ra_rad, m.dec_rad, m.roll_rad))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn solution(f: impl Fn(&mut StarCameraSolutionMsg)) -> Stamped<StarCameraSolutionMsg> {
        let mut message = StarCameraSolutionMsg {
            camera: 0,
            ra_rad: 1.0,
            dec_rad: -0.7,
            roll_rad: 0.1,
            sigma_ra_rad: 1e-5,
            sigma_dec_rad: 1e-5,
            sigma_roll_rad: 1e-4,
            exposure_s: None,
        };
        f(&mut message);
        Stamped {
            log_time: Timestamp::from_nanos(2_000_000_000),
            publish_time: Timestamp::from_nanos(1_000_000_000),
            message,
        }
    }

    #[test]
    fn a_solution_is_checked_field_by_field() {
        let path = Path::new("f.mcap");
        let topic = "/star_camera/0/solution";
        let good = star_camera_solution(path, topic, 0, &solution(|_| {})).expect("valid");
        assert_eq!(good.publish_time, good.t, "published no earlier than taken");
        for (field, bad) in [
            ("sigma_dec_rad", solution(|m| m.sigma_dec_rad = 0.0)),
            ("sigma_ra_rad", solution(|m| m.sigma_ra_rad = f64::INFINITY)),
            ("ra_rad", solution(|m| m.ra_rad = f64::NAN)),
            ("dec_rad", solution(|m| m.dec_rad = 1.6)),
            ("sigma_ra_rad", solution(|m| m.sigma_ra_rad = 1e-300)),
            ("sigma_roll_rad", solution(|m| m.sigma_roll_rad = 4.0)),
            ("roll_rad", solution(|m| m.roll_rad = 1e300)),
        ] {
            let e = star_camera_solution(path, topic, 0, &bad)
                .expect_err(field)
                .to_string();
            assert!(
                e.contains("f.mcap") && e.contains(topic) && e.contains(field),
                "{e}"
            );
        }
    }

    #[test]
    fn a_gyro_rate_must_be_finite() {
        let path = Path::new("f.mcap");
        let t = Timestamp::from_nanos(5);
        let ok = gyro_sample(
            path,
            "/gyro/A",
            t,
            &GyroRatesMsg {
                rate_rad_s: [1.0; 3],
            },
        );
        assert_eq!(ok.expect("valid").rate_rad_s, Vector3::repeat(1.0));
        let e = gyro_sample(
            path,
            "/gyro/A",
            t,
            &GyroRatesMsg {
                rate_rad_s: [0.0, f64::NAN, 0.0],
            },
        )
        .expect_err("NaN")
        .to_string();
        assert!(e.contains("rate_rad_s[1]") && e.contains("/gyro/A"), "{e}");
        let at = |rate: f64| {
            gyro_sample(
                path,
                "/gyro/A",
                t,
                &GyroRatesMsg {
                    rate_rad_s: [0.0, 0.0, rate],
                },
            )
        };
        assert!(
            at(-MAX_GYRO_RATE_RAD_S).is_ok(),
            "the bound itself is a rate"
        );
        let e = at(1e300).expect_err("1e300 rad/s").to_string();
        assert!(
            e.contains("rate_rad_s[2]") && e.contains("1e300") && e.contains("±50 rad/s"),
            "{e}"
        );
    }

    #[test]
    fn a_sigma_at_the_floor_passes_and_below_it_names_the_reason() {
        let path = Path::new("f.mcap");
        let topic = "/star_camera/1/solution";
        let floor = solution(|m| m.sigma_dec_rad = MIN_SOLUTION_SIGMA_RAD);
        assert!(star_camera_solution(path, topic, 1, &floor).is_ok());
        let e = star_camera_solution(path, topic, 1, &solution(|m| m.sigma_dec_rad = 1e-300))
            .expect_err("1e-300")
            .to_string();
        assert!(
            e.contains("sigma_dec_rad") && e.contains("1e-300") && e.contains("finer than any"),
            "{e}"
        );
        // Near a pole RA's own σ is large and legitimate; its σ on the sky is what counts.
        let pole = solution(|m| {
            m.dec_rad = FRAC_PI_2 - 1e-9;
            m.sigma_ra_rad = 7e3;
        });
        assert!(star_camera_solution(path, topic, 1, &pole).is_ok());
        let e = star_camera_solution(path, topic, 1, &solution(|m| m.sigma_ra_rad = 7e3))
            .expect_err("7e3 rad at dec −40°")
            .to_string();
        assert!(e.contains("on the sky") && e.contains("above π"), "{e}");
        let e = star_camera_solution(path, topic, 1, &solution(|m| m.sigma_ra_rad = 1e300))
            .expect_err("1e300")
            .to_string();
        assert!(e.contains("sigma_ra_rad"), "{e}");
    }

    #[test]
    fn coarse_and_gps_values_out_of_range_are_errors() {
        let path = Path::new("f.mcap");
        let t = Timestamp::from_nanos(5);
        let reading = |az: Option<f64>, el: Option<f64>| CoarseReadingMsg {
            az_rad: az,
            el_rad: el,
            valid: true,
        };
        let ok = coarse_reading(path, "/coarse/x", t, &reading(Some(1.0), None)).expect("ok");
        assert!(ok.valid);
        let dropped = coarse_reading(path, "/coarse/x", t, &reading(Some(f64::NAN), None));
        assert!(!dropped.expect("a NaN reads as a dropout").valid);
        let e = coarse_reading(path, "/coarse/x", t, &reading(None, Some(4.0)))
            .expect_err("el 4 rad")
            .to_string();
        assert!(e.contains("el_rad") && e.contains("±π"), "{e}");
        let gps = |alt_m: f64| GpsPositionMsg {
            lat_deg: -77.8,
            lon_deg: 166.7,
            alt_m,
        };
        assert!(gps_observer(path, "/gps/position", t, &gps(38_000.0)).is_ok());
        let e = gps_observer(path, "/gps/position", t, &gps(1e300))
            .expect_err("1e300 m")
            .to_string();
        assert!(e.contains("alt_m") && e.contains("1e300 m"), "{e}");
    }
}
