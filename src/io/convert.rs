//! One conversion per wire type: a decoded message into its domain value
//! ([`crate::model::sensor`]), refusing what no sensor can report with an error that
//! names the file, topic, log time and field. Every command reads its inputs through
//! these, so a value is checked the same way wherever it is used.

use std::f64::consts::FRAC_PI_2;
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

/// A `/star_camera/N/solution` message as camera `camera`'s solution: angles finite, dec
/// within ±90°, σ's finite and positive; the publish time no earlier than the log time.
pub fn star_camera_solution(
    path: &Path,
    topic: &str,
    camera: u32,
    m: &Stamped<StarCameraSolutionMsg>,
) -> Result<StarCameraSolution> {
    let s = &m.message;
    let t = m.log_time;
    for (field, value) in [
        ("ra_rad", s.ra_rad),
        ("dec_rad", s.dec_rad),
        ("roll_rad", s.roll_rad),
    ] {
        if !value.is_finite() {
            return Err(invalid(
                path,
                topic,
                t,
                field,
                format!("an angle must be finite, got {value}"),
            ));
        }
    }
    if s.dec_rad.abs() > FRAC_PI_2 {
        return Err(invalid(
            path,
            topic,
            t,
            "dec_rad",
            format!("must be within ±π/2, got {}", s.dec_rad),
        ));
    }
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
                format!("a σ must be finite and positive, got {value}"),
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

/// A `/gyro/<box>` message as a gyro sample: the three rates finite.
pub fn gyro_sample(
    path: &Path,
    topic: &str,
    log_time: Timestamp,
    m: &GyroRatesMsg,
) -> Result<GyroSample> {
    if let Some(i) = m.rate_rad_s.iter().position(|r| !r.is_finite()) {
        return Err(invalid(
            path,
            topic,
            log_time,
            &format!("rate_rad_s[{i}]"),
            format!("must be finite, got {}", m.rate_rad_s[i]),
        ));
    }
    Ok(GyroSample {
        t: log_time,
        rate_rad_s: Vector3::from(m.rate_rad_s),
    })
}

/// A `/coarse/<sensor>` message as a reading: one that says it is valid must hold at
/// least one angle, and finite ones; otherwise it is kept as not valid (a sensor out of
/// coverage or dropped out reads so).
pub fn coarse_reading(m: &CoarseReadingMsg) -> CoarseReading {
    let valid = m.valid
        && m.az_rad.is_none_or(f64::is_finite)
        && m.el_rad.is_none_or(f64::is_finite)
        && (m.az_rad.is_some() || m.el_rad.is_some());
    CoarseReading {
        az_rad: m.az_rad,
        el_rad: m.el_rad,
        valid,
    }
}

/// A `/gps/position` message as the observer's place: finite values, latitude within ±90°.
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
        return Err(invalid(path, topic, log_time, "lat_deg", "beyond ±90°"));
    }
    Ok(Observer::from_deg(m.lat_deg, m.lon_deg, m.alt_m))
}

/// An attitude message (`/truth/attitude`, `/reconstruction/attitude`, …) as an
/// attitude: the three angles finite.
pub fn attitude(
    path: &Path,
    topic: &str,
    log_time: Timestamp,
    m: &AttitudeMsg,
) -> Result<Attitude> {
    if !(m.ra_rad.is_finite() && m.dec_rad.is_finite() && m.roll_rad.is_finite()) {
        return Err(invalid(
            path,
            topic,
            log_time,
            "ra_rad/dec_rad/roll_rad",
            "not finite",
        ));
    }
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
    }
}
