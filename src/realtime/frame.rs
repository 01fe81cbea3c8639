//! Where the gondola is and how its horizontal frame sits on the sky: the GPS position
//! (carried on by dead reckoning when the GPS drops out), and the rotation that moves a
//! horizontal pointing to equatorial (J2000) with that position and the time, by
//! [`crate::model::astro`].
//!
//! The rotation `equatorial_from_horizontal = P(t)·Rz(LST)·Rz(90°)·Rx(90° − φ)` is
//! recomputed every `frame_refresh_s`; in between only the Earth turns, about the pole
//! of date at the sidereal rate, which is applied exactly: `P·Rz(Ω·δt)·M₀` with
//! `M₀ = P(t₀)ᵀ·equatorial_from_horizontal(t₀)`. Precession over a refresh interval
//! (50″ a year) is far below anything here.

use std::collections::VecDeque;
use std::f64::consts::FRAC_PI_2;

use nalgebra::{Matrix3, Vector3};

use crate::model::astro::{self, HorizontalPointing, Observer};
use crate::model::time::Timestamp;
use crate::model::units::{wrap_pi, wrap_two_pi};

/// The Earth's rotation rate against the stars (GMST per UT second), rad/s.
pub const SIDEREAL_RATE_RAD_S: f64 = 7.292_115_855_3e-5;
/// The Earth's mean radius, m (for a GPS velocity's σ in angle).
const EARTH_RADIUS_M: f64 = 6_371_000.0;
/// Fixes older than this are forgotten for the velocity.
const VELOCITY_SPAN_S: f64 = 120.0;
/// The velocity needs fixes at least this far apart.
const VELOCITY_MIN_SPAN_S: f64 = 10.0;

/// What the position is based on.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum GpsStatus {
    /// No fix yet and no assumed position: no equatorial output.
    None,
    /// No fix yet: the configured initial position.
    Assumed,
    /// A recent fix.
    Ok,
    /// The GPS dropped out: the last fix carried on with the last velocity.
    DeadReckoning,
}

impl GpsStatus {
    /// The name written in `/realtime/attitude`'s `gps` field.
    pub fn as_str(self) -> &'static str {
        match self {
            GpsStatus::None => "none",
            GpsStatus::Assumed => "assumed",
            GpsStatus::Ok => "ok",
            GpsStatus::DeadReckoning => "dead_reckoning",
        }
    }
}

/// The position used at a time.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Position {
    pub observer: Observer,
    pub status: GpsStatus,
    /// σ of the position, as an angle on the Earth (rad): it moves the local vertical,
    /// and so the equatorial pointing, by as much.
    pub sigma_rad: f64,
    /// Time since the last fix, s (0 with none).
    pub age_s: f64,
}

/// The GPS fixes and what follows from them.
#[derive(Clone, Debug)]
pub struct GpsTracker {
    fixes: VecDeque<(Timestamp, Observer)>,
    /// (d lat/dt, d lon/dt), rad/s, from the fixes kept.
    velocity_rad_s: (f64, f64),
    initial: Option<Observer>,
    initial_sigma_rad: f64,
    stale_after_s: f64,
    velocity_sigma_rad_s: f64,
    /// Number of dropouts seen (fix gaps longer than the stale time).
    pub dropouts: u64,
    /// Total time in dropouts, s (counted when the fix comes back).
    pub dropout_s: f64,
    /// The dropouts, (last fix before, first fix after).
    pub dropout_intervals: Vec<(Timestamp, Timestamp)>,
}

impl GpsTracker {
    /// A tracker with no fix yet.
    pub fn new(
        initial: Option<Observer>,
        initial_sigma_rad: f64,
        stale_after_s: f64,
        velocity_sigma_m_s: f64,
    ) -> Self {
        GpsTracker {
            fixes: VecDeque::new(),
            velocity_rad_s: (0.0, 0.0),
            initial,
            initial_sigma_rad,
            stale_after_s,
            velocity_sigma_rad_s: velocity_sigma_m_s / EARTH_RADIUS_M,
            dropouts: 0,
            dropout_s: 0.0,
            dropout_intervals: Vec::new(),
        }
    }

    /// The time of the last fix.
    pub fn last_fix(&self) -> Option<Timestamp> {
        self.fixes.back().map(|(t, _)| *t)
    }

    /// Takes a fix (in time order).
    pub fn push(&mut self, t: Timestamp, observer: Observer) {
        if let Some((last, _)) = self.fixes.back() {
            let gap_s = t.seconds_since(*last);
            if gap_s < 0.0 {
                return;
            }
            if gap_s > self.stale_after_s {
                self.dropouts += 1;
                self.dropout_s += gap_s;
                self.dropout_intervals.push((*last, t));
            }
        }
        self.fixes.push_back((t, observer));
        while self
            .fixes
            .front()
            .is_some_and(|(t0, _)| t.seconds_since(*t0) > VELOCITY_SPAN_S)
        {
            self.fixes.pop_front();
        }
        if let (Some((t0, a)), Some((t1, b))) = (self.fixes.front(), self.fixes.back()) {
            let span_s = t1.seconds_since(*t0);
            if span_s >= VELOCITY_MIN_SPAN_S {
                self.velocity_rad_s = (
                    (b.lat_rad - a.lat_rad) / span_s,
                    wrap_pi(b.lon_rad - a.lon_rad) / span_s,
                );
            }
        }
    }

    /// The position at `t`: the last fix, carried on with the velocity once it is stale.
    pub fn position_at(&self, t: Timestamp) -> Option<Position> {
        let Some((t_fix, fix)) = self.fixes.back() else {
            return self.initial.map(|observer| Position {
                observer,
                status: GpsStatus::Assumed,
                sigma_rad: self.initial_sigma_rad,
                age_s: 0.0,
            });
        };
        let age_s = t.seconds_since(*t_fix).max(0.0);
        let (dlat, dlon) = self.velocity_rad_s;
        let observer = Observer {
            lat_rad: (fix.lat_rad + dlat * age_s).clamp(-FRAC_PI_2, FRAC_PI_2),
            lon_rad: wrap_pi(fix.lon_rad + dlon * age_s),
            alt_m: fix.alt_m,
        };
        let status = if age_s > self.stale_after_s {
            GpsStatus::DeadReckoning
        } else {
            GpsStatus::Ok
        };
        Some(Position {
            observer,
            status,
            sigma_rad: self.velocity_sigma_rad_s * age_s,
            age_s,
        })
    }
}

/// An equatorial pointing with its σ's.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Equatorial {
    pub ra_rad: f64,
    pub dec_rad: f64,
    /// σ of ra itself (not multiplied by cos dec).
    pub sigma_ra_rad: f64,
    pub sigma_dec_rad: f64,
}

/// The horizontal → equatorial rotation, refreshed now and then.
#[derive(Clone, Debug)]
pub struct EquatorialFrame {
    refresh_ns: u64,
    refreshed: Option<Timestamp>,
    /// `P(t₀)`, J2000 ← mean of date.
    j2000_from_mean: Matrix3<f64>,
    /// `M₀ = P(t₀)ᵀ·equatorial_from_horizontal(t₀)`, mean of date ← horizontal.
    mean_from_horizontal: Matrix3<f64>,
    /// The pole of date in the horizontal frame (for the σ's).
    pole_horizontal: Vector3<f64>,
}

impl EquatorialFrame {
    /// A frame not computed yet, to be refreshed every `refresh_s`.
    pub fn new(refresh_s: f64) -> Self {
        EquatorialFrame {
            refresh_ns: (refresh_s * 1e9) as u64,
            refreshed: None,
            j2000_from_mean: Matrix3::identity(),
            mean_from_horizontal: Matrix3::identity(),
            pole_horizontal: Vector3::z(),
        }
    }

    /// Recomputes the rotation at `t` for `observer` if it is due (or `force`).
    pub fn refresh(&mut self, t: Timestamp, observer: &Observer, force: bool) {
        let due = match self.refreshed {
            None => true,
            Some(at) => force || t.as_nanos() >= at.as_nanos() + self.refresh_ns || t < at,
        };
        if !due {
            return;
        }
        let j2000_from_mean = astro::j2000_from_mean_of_date(t).into_inner();
        let equatorial_from_horizontal =
            astro::equatorial_from_horizontal(observer, t).into_inner();
        self.mean_from_horizontal = j2000_from_mean.transpose() * equatorial_from_horizontal;
        self.j2000_from_mean = j2000_from_mean;
        self.pole_horizontal = self.mean_from_horizontal.transpose() * Vector3::z();
        self.refreshed = Some(t);
    }

    /// Whether the rotation has been computed.
    pub fn is_ready(&self) -> bool {
        self.refreshed.is_some()
    }

    /// The equatorial pointing of the boresight at `(az, el)` at `t`, with σ's from
    /// σ(az), σ(el) (turned by the parallactic angle) and the position's σ.
    pub fn equatorial(
        &self,
        t: Timestamp,
        az_rad: f64,
        el_rad: f64,
        sigma_az_rad: f64,
        sigma_el_rad: f64,
        sigma_position_rad: f64,
    ) -> Option<Equatorial> {
        let at = self.refreshed?;
        let (s_az, c_az) = az_rad.sin_cos();
        let (s_el, c_el) = el_rad.sin_cos();
        let boresight = Vector3::new(c_el * s_az, c_el * c_az, s_el);
        let v = self.mean_from_horizontal * boresight;
        let (s_e, c_e) = (SIDEREAL_RATE_RAD_S * t.seconds_since(at)).sin_cos();
        let v = Vector3::new(c_e * v.x - s_e * v.y, s_e * v.x + c_e * v.y, v.z);
        let b = self.j2000_from_mean * v;
        let ra_rad = wrap_two_pi(b.y.atan2(b.x));
        let cos_dec = b.x.hypot(b.y);
        let dec_rad = b.z.atan2(cos_dec);
        // The parallactic angle q: between the directions toward the zenith (e_el) and
        // toward the pole (north) at the boresight.
        let n = self.pole_horizontal - boresight * boresight.dot(&self.pole_horizontal);
        let n_norm = n.norm();
        let (cos_q, sin_q) = if n_norm > 1e-12 {
            let e_el = Vector3::new(-s_el * s_az, -s_el * c_az, c_el);
            let e_az = Vector3::new(c_az, -s_az, 0.0);
            (e_el.dot(&n) / n_norm, e_az.dot(&n) / n_norm)
        } else {
            (1.0, 0.0)
        };
        let sigma_xel_rad = sigma_az_rad * c_el;
        let (c2, s2) = (cos_q * cos_q, sin_q * sin_q);
        let p2 = sigma_position_rad * sigma_position_rad;
        let sigma_dec_rad = (c2 * sigma_el_rad.powi(2) + s2 * sigma_xel_rad.powi(2) + p2).sqrt();
        let sigma_xdec_rad = (s2 * sigma_el_rad.powi(2) + c2 * sigma_xel_rad.powi(2) + p2).sqrt();
        Some(Equatorial {
            ra_rad,
            dec_rad,
            sigma_ra_rad: sigma_xdec_rad / cos_dec.max(1e-12),
            sigma_dec_rad,
        })
    }
}

/// The horizontal pointing (az, el, roll) of an attitude `equatorial_from_camera` seen by
/// `observer` at `t` (a star-camera solution, at its mid-exposure).
pub fn horizontal_of(
    equatorial_from_camera: &nalgebra::Rotation3<f64>,
    observer: &Observer,
    t: Timestamp,
) -> HorizontalPointing {
    let horizontal_from_camera =
        astro::equatorial_from_horizontal(observer, t).inverse() * equatorial_from_camera;
    HorizontalPointing::from_horizontal_from_camera(&horizontal_from_camera)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::astro::attitude_from_horizontal;
    use crate::model::attitude::boresight_separation_rad;
    use crate::model::units::{deg_to_rad, rad_to_arcsec};

    fn launch() -> Timestamp {
        Timestamp::parse_utc("2012-12-29T18:00:00Z").expect("time")
    }

    fn mcmurdo() -> Observer {
        Observer::from_deg(-77.85, 166.67, 35_000.0)
    }

    #[test]
    fn frame_between_refreshes_matches_astro() {
        let observer = mcmurdo();
        let mut frame = EquatorialFrame::new(10.0);
        frame.refresh(launch(), &observer, false);
        for dt_s in [0.0, 0.5, 3.0, 9.99] {
            let t = launch().offset_by_s(dt_s).expect("time");
            frame.refresh(t, &observer, false);
            for (az_deg, el_deg) in [(0.0, 54.0), (123.0, 40.0), (300.0, 60.0)] {
                let p = HorizontalPointing {
                    az_rad: deg_to_rad(az_deg),
                    el_rad: deg_to_rad(el_deg),
                    roll_rad: 0.0,
                };
                let want = attitude_from_horizontal(&p, &observer, t);
                let got = frame
                    .equatorial(t, p.az_rad, p.el_rad, 0.0, 0.0, 0.0)
                    .expect("ready");
                let got_attitude =
                    crate::model::attitude::Attitude::new(got.ra_rad, got.dec_rad, 0.0);
                let err_arcsec = rad_to_arcsec(boresight_separation_rad(&got_attitude, &want));
                // Precession left constant over 10 s: microarcseconds.
                assert!(
                    err_arcsec < 1e-3,
                    "{dt_s} s, ({az_deg}, {el_deg}): {err_arcsec}″"
                );
            }
        }
    }

    #[test]
    fn sigmas_turn_with_the_parallactic_angle_and_keep_their_sum() {
        let observer = mcmurdo();
        let mut frame = EquatorialFrame::new(1.0);
        frame.refresh(launch(), &observer, false);
        let (sigma_az, sigma_el) = (deg_to_rad(0.4), deg_to_rad(0.1));
        for az_deg in [0.0, 45.0, 90.0, 200.0] {
            let el_rad = deg_to_rad(54.0);
            let e = frame
                .equatorial(
                    launch(),
                    deg_to_rad(az_deg),
                    el_rad,
                    sigma_az,
                    sigma_el,
                    0.0,
                )
                .expect("ready");
            let sky_sum = (e.sigma_ra_rad * e.dec_rad.cos()).powi(2) + e.sigma_dec_rad.powi(2);
            let horizontal_sum = (sigma_az * el_rad.cos()).powi(2) + sigma_el.powi(2);
            assert!((sky_sum / horizontal_sum - 1.0).abs() < 1e-9, "{az_deg}");
        }
        // Facing south the pole is straight above the boresight: the axes coincide.
        let south = frame
            .equatorial(
                launch(),
                deg_to_rad(180.0),
                deg_to_rad(54.0),
                sigma_az,
                sigma_el,
                0.0,
            )
            .expect("ready");
        assert!((south.sigma_dec_rad / sigma_el - 1.0).abs() < 1e-6);
    }

    #[test]
    fn gps_dropout_dead_reckons_and_is_counted() {
        let mut gps = GpsTracker::new(None, 0.0, 5.0, 10.0);
        assert!(gps.position_at(launch()).is_none());
        let start = mcmurdo();
        let drift_rad_s = deg_to_rad(-1e-3);
        for k in 0..60 {
            let t = launch().offset_by_s(f64::from(k)).expect("time");
            let observer = Observer {
                lon_rad: start.lon_rad + drift_rad_s * f64::from(k),
                ..start
            };
            gps.push(t, observer);
        }
        let at = |s: f64| launch().offset_by_s(s).expect("time");
        assert_eq!(
            gps.position_at(at(61.0)).expect("fix").status,
            GpsStatus::Ok
        );
        let later = gps.position_at(at(659.0)).expect("dead reckoning");
        assert_eq!(later.status, GpsStatus::DeadReckoning);
        let want_lon = start.lon_rad + drift_rad_s * 659.0;
        assert!((later.observer.lon_rad - want_lon).abs() < 1e-12);
        // 10 m/s for 600 s: 6 km, 0.054°.
        assert!((later.sigma_rad - 6000.0 / EARTH_RADIUS_M).abs() < 1e-9);
        gps.push(at(700.0), start);
        assert_eq!(gps.dropouts, 1);
        assert_eq!(gps.dropout_intervals, vec![(at(59.0), at(700.0))]);
        assert!((gps.dropout_s - 641.0).abs() < 1e-9);
        let assumed = GpsTracker::new(Some(start), 0.01, 5.0, 10.0);
        assert_eq!(
            assumed.position_at(launch()).expect("assumed").status,
            GpsStatus::Assumed
        );
    }
}
