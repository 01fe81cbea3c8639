//! `example`: a short deterministic log with the catalogue's input
//! channels, as a format example and for reader cross-checks. The motion is a smooth
//! tumble integrated exactly; the gyros are ideal (identity geometry, unit gains, no
//! noise, no bias, no lag) and the star-camera solutions are the truth with the paper's
//! σ's attached but no noise added. It is not a flight: use `simulate` for that.

use nalgebra::Vector3;

use crate::error::Result;
use crate::io::messages::{
    AttitudeMsg, FrameTransformMsg, GpsPositionMsg, GyroRatesMsg, LocationFixMsg,
    StarCameraSolutionMsg, StarCameraTriggerMsg,
};
use crate::io::{LogWriter, topics};
use crate::model::attitude::Attitude;
use crate::model::kinematics::{body_rate_between, propagate_rotation};
use crate::model::time::{SENSOR_RATE_HZ, SampleClock, Timestamp};
use crate::model::units::{arcsec_to_rad, deg_to_rad};

/// The body rate of the example's tumble at `t_s` seconds, rad/s.
fn tumble_rate_rad_s(t_s: f64) -> Vector3<f64> {
    let w = std::f64::consts::TAU / 40.0;
    Vector3::new(
        deg_to_rad(0.2) * (w * t_s).sin(),
        deg_to_rad(0.05) * (0.5 * w * t_s).cos(),
        deg_to_rad(0.5) * (w * t_s).cos(),
    )
}

/// Fills `log` with `duration_s` seconds of the example.
pub fn write_example(log: &mut LogWriter, duration_s: f64) -> Result<()> {
    // 2012-12-29T00:00:00Z, the LD flight's launch day.
    let start = Timestamp::from_nanos(1_356_739_200_000_000_000);
    let clock = SampleClock::new(start, SENSOR_RATE_HZ);
    let samples = (duration_s.max(0.0) * SENSOR_RATE_HZ).round() as u64;

    let mut truth = log.channel::<AttitudeMsg>(topics::TRUTH_ATTITUDE)?;
    let mut gyro_a = log.channel::<GyroRatesMsg>(topics::GYRO_A)?;
    let mut gyro_b = log.channel::<GyroRatesMsg>(topics::GYRO_B)?;
    let mut tf = log.channel::<FrameTransformMsg>(topics::TF)?;
    let mut trigger = log.channel::<StarCameraTriggerMsg>(&topics::star_camera_trigger(0))?;
    let mut solution = log.channel::<StarCameraSolutionMsg>(&topics::star_camera_solution(0))?;
    let mut gps = log.channel::<GpsPositionMsg>(topics::GPS)?;
    let mut gps_fix = log.channel::<LocationFixMsg>(topics::GPS_FIX)?;

    let mut attitude = Attitude::new(deg_to_rad(80.0), deg_to_rad(-40.0), deg_to_rad(5.0))
        .equatorial_from_camera();
    let solution_every = (10.0 * SENSOR_RATE_HZ).round() as u64;
    let gps_every = SENSOR_RATE_HZ.round() as u64;
    for k in 0..samples {
        let t = clock.sample_time(k);
        let next = clock.sample_time(k + 1);
        let dt_s = next.seconds_since(t);
        let mid_s = (t.seconds_since(start) + next.seconds_since(start)) / 2.0;
        let after = propagate_rotation(&attitude, &tumble_rate_rad_s(mid_s), dt_s);
        let euler = Attitude::from_equatorial_from_camera(&attitude);
        log.write(
            &mut truth,
            t,
            t,
            &AttitudeMsg {
                ra_rad: euler.ra_rad,
                dec_rad: euler.dec_rad,
                roll_rad: euler.roll_rad,
            },
        )?;
        // The ideal gyro sample: the constant rate carrying A(t_k) to A(t_k+1).
        let rate = body_rate_between(&attitude, &after, dt_s);
        let rates = GyroRatesMsg {
            rate_rad_s: [rate.x, rate.y, rate.z],
        };
        log.write(&mut gyro_a, t, t, &rates)?;
        log.write(&mut gyro_b, t, t, &rates)?;
        if k % 10 == 0 {
            log.write(
                &mut tf,
                t,
                t,
                &FrameTransformMsg::equatorial(t, "truth", &euler),
            )?;
        }
        if k % solution_every == solution_every / 2 {
            let arrived = t.offset_by_s(2.0).unwrap_or(t);
            log.write(
                &mut trigger,
                t,
                t,
                &StarCameraTriggerMsg {
                    camera: 0,
                    exposure_s: 0.3,
                    solved: true,
                    reason: "solved".into(),
                },
            )?;
            log.write(
                &mut solution,
                t,
                arrived,
                &StarCameraSolutionMsg {
                    camera: 0,
                    ra_rad: euler.ra_rad,
                    dec_rad: euler.dec_rad,
                    roll_rad: euler.roll_rad,
                    sigma_ra_rad: arcsec_to_rad(1.5) / euler.dec_rad.cos(),
                    sigma_dec_rad: arcsec_to_rad(1.5),
                    sigma_roll_rad: arcsec_to_rad(48.0),
                    exposure_s: Some(0.3),
                },
            )?;
        }
        if k % gps_every == 0 {
            let (lat_deg, lon_deg, alt_m) = (-77.85, 166.67, 35_000.0);
            log.write(
                &mut gps,
                t,
                t,
                &GpsPositionMsg {
                    lat_deg,
                    lon_deg,
                    alt_m,
                },
            )?;
            log.write(
                &mut gps_fix,
                t,
                t,
                &LocationFixMsg::gondola(t, lat_deg, lon_deg, alt_m),
            )?;
        }
        attitude = after;
    }
    Ok(())
}
