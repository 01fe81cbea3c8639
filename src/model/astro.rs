//! Astronomy, shared by the simulator and the real-time estimate: sidereal time,
//! precession, the local horizontal frame, the conversion of a horizontal pointing (az,
//! el, roll) into the attitude `equatorial_from_camera`, and a low-precision Sun.
//!
//! The chain, for an observer at geodetic latitude φ and east longitude λ:
//!
//! ```text
//! equatorial_from_camera = j2000_from_mean_of_date(t) · Rz(LST) · Rz(90°) · Rx(90° − φ)   (= equatorial_from_horizontal)
//!                        · Rz(−az) · Rx(el) · Ry(roll)                                    (= horizontal_from_camera)
//! ```
//!
//! with LST = GMST(t) + λ. The horizontal frame is ENU (x east, y north, z up along
//! the WGS84 ellipsoid normal, i.e. geodetic latitude); azimuth counts from north
//! through east. `horizontal_from_camera` is built like the attitude
//! `A = Rz(ra)·Rz(−90°)·Rx(dec)·Ry(roll)` of conventions.md §1, with `ra − 90°` read as
//! `−az` and dec as el: it *is* `A(90° − az, el, roll)` taken in the ENU frame.
//!
//! **Neglected** (each well under the 1′ this module promises; checked against astropy
//! in the tests, `fixtures/astro_reference.json`): nutation (≤ ~17″ in longitude, ~9″ in
//! obliquity; GMST is used, not the apparent sidereal time), annual aberration (≤ 20.5″),
//! diurnal aberration (~0.3″), UT1 − UTC (≤ 0.9 s, taken as 0: ≤ 14″ about the pole),
//! polar motion (~0.3″), the ICRS − FK5 J2000 frame bias (~0.02″) and refraction. The
//! observer's altitude does not enter: stars are at infinity, and the Sun's parallax
//! from 35 km is below 0.01″.

use nalgebra::{Rotation3, Vector3};
use std::f64::consts::{FRAC_PI_2, TAU};

use crate::model::attitude::{Attitude, rot_x, rot_y, rot_z};
use crate::model::time::Timestamp;
use crate::model::units::{arcsec_to_rad, deg_to_rad, wrap_two_pi};

/// 2000-01-01T12:00:00 UTC as a Unix time: the origin of UT1 (≈ UTC) for GMST. J2000.0
/// proper is noon TT, 64.184 s earlier; [`julian_centuries_tt`] adds TT − UTC.
const J2000_UNIX_NS: u64 = 946_728_000 * 1_000_000_000;
/// Seconds in a day.
const SECONDS_PER_DAY: f64 = 86_400.0;
/// Days in a Julian century.
const DAYS_PER_JULIAN_CENTURY: f64 = 36_525.0;
/// TT − UTC = 32.184 s + (TAI − UTC), with TAI − UTC = 35 s from 2012-07-01 to
/// 2015-07-01. Only the precession uses TT, and for it a few seconds either way are
/// below 0.001″ (precession runs at 50″ a year), so one value serves any date.
const TT_MINUS_UTC_S: f64 = 67.184;

/// Where the observer is: geodetic latitude and longitude on WGS84, height above it.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Observer {
    /// Geodetic latitude (WGS84), north positive.
    pub lat_rad: f64,
    /// Longitude, east positive.
    pub lon_rad: f64,
    /// Height above the WGS84 ellipsoid (it does not enter the conversions: see the
    /// module doc).
    pub alt_m: f64,
}

impl Observer {
    /// From degrees, as a GPS gives them (conventions.md §4).
    pub fn from_deg(lat_deg: f64, lon_deg: f64, alt_m: f64) -> Self {
        Self {
            lat_rad: deg_to_rad(lat_deg),
            lon_rad: deg_to_rad(lon_deg),
            alt_m,
        }
    }
}

/// A pointing in the local horizontal frame (ENU).
#[derive(Copy, Clone, Debug, Default, PartialEq)]
pub struct HorizontalPointing {
    /// Azimuth of the boresight, from north through east.
    pub az_rad: f64,
    /// Elevation of the boresight above the horizontal plane.
    pub el_rad: f64,
    /// Rotation about the boresight; 0 when image-up `z_C` points toward the zenith,
    /// positive in the sense of a rotation about `+y_C` (as the attitude's roll).
    pub roll_rad: f64,
}

impl HorizontalPointing {
    /// The angles of a rotation `horizontal_from_camera`: az ∈ [0, 2π),
    /// el ∈ [−π/2, π/2], roll ∈ [−π, π).
    ///
    /// Since `horizontal_from_camera = A(90° − az, el, roll)` (module doc), this is
    /// [`Attitude::from_equatorial_from_camera`] read in the ENU frame, with its
    /// well-conditioned roll and its gimbal lock: at el = ±90° (the zenith, to rounding)
    /// the whole rotation about the vertical goes into az and roll is 0.
    pub fn from_horizontal_from_camera(horizontal_from_camera: &Rotation3<f64>) -> Self {
        let angles = Attitude::from_equatorial_from_camera(horizontal_from_camera);
        Self {
            az_rad: wrap_two_pi(FRAC_PI_2 - angles.ra_rad),
            el_rad: angles.dec_rad,
            roll_rad: angles.roll_rad,
        }
    }
}

/// Greenwich mean sidereal time, IAU 1982 (Aoki et al. 1982, as SOFA's `iauGmst82`):
///
/// ```text
/// GMST = 24110.54841 s + 8640184.812866 s·T + 0.093104 s·T² − 6.2e-6 s·T³ + UT1 time of day − 12 h
/// ```
///
/// with T the Julian centuries of UT1 since J2000.0 and the time of day counted from
/// 0 h, so that the constant refers to noon (`JD` fractions). UT1 is taken equal to UTC
/// (|UT1 − UTC| < 0.9 s, at most 14″ of rotation). In [0, 2π).
pub fn gmst_rad(t: Timestamp) -> f64 {
    let since_j2000_s = t.seconds_since(Timestamp::from_nanos(J2000_UNIX_NS));
    // J2000.0 is at noon, so this is the time since noon, as SOFA's JD fraction.
    let since_noon_s = since_j2000_s.rem_euclid(SECONDS_PER_DAY);
    let centuries = since_j2000_s / (SECONDS_PER_DAY * DAYS_PER_JULIAN_CENTURY);
    let gmst_s = (24_110.548_41 - 0.5 * SECONDS_PER_DAY)
        + (8_640_184.812_866 + (0.093_104 - 6.2e-6 * centuries) * centuries) * centuries
        + since_noon_s;
    wrap_two_pi(gmst_s.rem_euclid(SECONDS_PER_DAY) * (TAU / SECONDS_PER_DAY))
}

/// Local mean sidereal time `GMST + λ` (λ east positive), in [0, 2π): the right
/// ascension (mean equator of date) on the observer's meridian.
pub fn local_sidereal_time_rad(t: Timestamp, lon_rad: f64) -> f64 {
    wrap_two_pi(gmst_rad(t) + lon_rad)
}

/// Julian centuries of TT since J2000.0 (TT − UTC as [`TT_MINUS_UTC_S`]).
fn julian_centuries_tt(t: Timestamp) -> f64 {
    // J2000.0 is noon TT, 64.184 s before noon UTC on 2000-01-01 (TT − UTC then); the
    // Unix seconds since noon UTC miss that and the leap seconds since, together TT − UTC.
    let since_j2000_s = t.seconds_since(Timestamp::from_nanos(J2000_UNIX_NS)) + TT_MINUS_UTC_S;
    since_j2000_s / (SECONDS_PER_DAY * DAYS_PER_JULIAN_CENTURY)
}

/// IAU 1976 precession (Lieske et al. 1977), from the mean equator and equinox of date
/// to J2000. With T the Julian centuries of TT since J2000.0, in arcseconds,
///
/// ```text
/// ζ = 2306.2181·T + 0.30188·T² + 0.017998·T³
/// z = 2306.2181·T + 1.09468·T² + 0.018203·T³
/// θ = 2004.3109·T − 0.42665·T² − 0.041833·T³
/// ```
///
/// and `mean_of_date_from_j2000 = R3(−z)·R2(θ)·R3(−ζ)` in the passive (frame-rotation)
/// notation of the almanacs, i.e. `Rz(z)·Ry(−θ)·Rz(ζ)` with the active rotations used
/// here. This returns its transpose, `Rz(−ζ)·Ry(θ)·Rz(−z)`.
pub fn j2000_from_mean_of_date(t: Timestamp) -> Rotation3<f64> {
    let centuries = julian_centuries_tt(t);
    let zeta_rad =
        arcsec_to_rad((2306.2181 + (0.30188 + 0.017998 * centuries) * centuries) * centuries);
    let z_rad =
        arcsec_to_rad((2306.2181 + (1.09468 + 0.018203 * centuries) * centuries) * centuries);
    let theta_rad =
        arcsec_to_rad((2004.3109 - (0.42665 + 0.041833 * centuries) * centuries) * centuries);
    rot_z(-zeta_rad) * rot_y(theta_rad) * rot_z(-z_rad)
}

/// J2000 equatorial ← local horizontal (ENU: x east, y north, z up along the WGS84
/// normal):
///
/// ```text
/// equatorial_from_horizontal = j2000_from_mean_of_date(t) · Rz(LST) · Rz(90°) · Rx(90° − φ)
/// ```
///
/// `Rz(90°)·Rx(90° − φ)` takes (east, north, up) at longitude 0 to the Earth-fixed
/// `(0, 1, 0)`, `(−sin φ, 0, cos φ)`, `(cos φ, 0, sin φ)`; `Rz(LST)` turns the
/// meridian to its sidereal time (mean equator of date, nutation neglected).
pub fn equatorial_from_horizontal(observer: &Observer, t: Timestamp) -> Rotation3<f64> {
    let lst_rad = local_sidereal_time_rad(t, observer.lon_rad);
    j2000_from_mean_of_date(t)
        * rot_z(lst_rad)
        * rot_z(FRAC_PI_2)
        * rot_x(FRAC_PI_2 - observer.lat_rad)
}

/// Horizontal (ENU) ← camera: `Rz(−az)·Rx(el)·Ry(roll)`, built as the attitude is
/// (conventions.md §1) with `ra − 90°` read as `−az` (azimuth turns clockwise seen from
/// above, about −z) and dec as el.
///
/// The boresight `e_y` goes to `(cos el·sin az, cos el·cos az, sin el)`; at roll 0
/// image-up `e_z` goes to `(−sin el·sin az, −sin el·cos az, cos el)`, toward the
/// zenith, and image-right `e_x = e_y × e_z` to `(cos az, −sin az, 0)`, horizontal.
pub fn horizontal_from_camera(p: &HorizontalPointing) -> Rotation3<f64> {
    rot_z(-p.az_rad) * rot_x(p.el_rad) * rot_y(p.roll_rad)
}

/// The attitude `equatorial_from_camera` (J2000) of a horizontal pointing seen by
/// `observer` at `t`: `equatorial_from_horizontal · horizontal_from_camera`.
pub fn equatorial_from_camera_horizontal(
    p: &HorizontalPointing,
    observer: &Observer,
    t: Timestamp,
) -> Rotation3<f64> {
    equatorial_from_horizontal(observer, t) * horizontal_from_camera(p)
}

/// [`equatorial_from_camera_horizontal`] as (ra, dec, roll).
pub fn attitude_from_horizontal(
    p: &HorizontalPointing,
    observer: &Observer,
    t: Timestamp,
) -> Attitude {
    Attitude::from_equatorial_from_camera(&equatorial_from_camera_horizontal(p, observer, t))
}

/// The inverse of [`attitude_from_horizontal`]:
/// `horizontal_from_camera = equatorial_from_horizontalᵀ · A`, read as in
/// [`HorizontalPointing::from_horizontal_from_camera`] (singular at the zenith).
pub fn horizontal_from_attitude(
    a: &Attitude,
    observer: &Observer,
    t: Timestamp,
) -> HorizontalPointing {
    let horizontal_from_camera =
        equatorial_from_horizontal(observer, t).inverse() * a.equatorial_from_camera();
    HorizontalPointing::from_horizontal_from_camera(&horizontal_from_camera)
}

/// Unit vector toward the Sun in J2000, from the Astronomical Almanac's low-precision
/// formulae (section C, "Low precision formulas for the Sun"; ~0.01° from 1950 to 2050):
///
/// ```text
/// n = JD − 2451545.0
/// L = 280.460° + 0.9856474°·n        (mean longitude, aberration included)
/// g = 357.528° + 0.9856003°·n        (mean anomaly)
/// λ = L + 1.915°·sin g + 0.020°·sin 2g,   ε = 23.439° − 0.0000004°·n
/// s = (cos λ, cos ε·sin λ, sin ε·sin λ)   (mean equator and equinox of date)
/// ```
///
/// then precessed to J2000 with [`j2000_from_mean_of_date`]. Geocentric (the parallax
/// from the Earth's surface or a balloon is 9″ at most) and apparent (annual aberration
/// is in L), which is what sun avoidance and a sun sensor need.
pub fn sun_direction_j2000(t: Timestamp) -> Vector3<f64> {
    let days = t.seconds_since(Timestamp::from_nanos(J2000_UNIX_NS)) / SECONDS_PER_DAY;
    let mean_longitude_deg = 280.460 + 0.985_647_4 * days;
    let mean_anomaly_rad = deg_to_rad(357.528 + 0.985_600_3 * days);
    let longitude_rad = deg_to_rad(
        mean_longitude_deg
            + 1.915 * mean_anomaly_rad.sin()
            + 0.020 * (2.0 * mean_anomaly_rad).sin(),
    );
    let obliquity_rad = deg_to_rad(23.439 - 0.000_000_4 * days);
    let (s_lon, c_lon) = longitude_rad.sin_cos();
    let (s_obl, c_obl) = obliquity_rad.sin_cos();
    let sun_of_date = Vector3::new(c_lon, c_obl * s_lon, s_obl * s_lon);
    j2000_from_mean_of_date(t) * sun_of_date
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::units::{rad_to_arcsec, rad_to_deg, wrap_pi};
    use approx::assert_relative_eq;
    use serde::Deserialize;

    /// `fixtures/astro_reference.json`, written by `tools/astro_reference.py` (astropy).
    const REFERENCE_JSON: &str = include_str!("../../fixtures/astro_reference.json");

    #[derive(Deserialize)]
    struct Reference {
        astropy_version: String,
        horizontal_to_icrs: Vec<HorizontalCase>,
        gmst_iau1982: Vec<GmstCase>,
        precession_iau1976: Vec<PrecessionCase>,
        sun_gcrs: Vec<SunCase>,
    }

    #[derive(Deserialize)]
    struct HorizontalCase {
        time_utc: String,
        lat_deg: f64,
        lon_deg: f64,
        alt_m: f64,
        az_deg: f64,
        el_deg: f64,
        ra_deg: f64,
        dec_deg: f64,
    }

    #[derive(Deserialize)]
    struct GmstCase {
        time_utc: String,
        ut1_minus_utc_s: f64,
        gmst_deg: f64,
    }

    #[derive(Deserialize)]
    struct PrecessionCase {
        time_utc: String,
        mean_of_date_from_j2000: [[f64; 3]; 3],
    }

    #[derive(Deserialize)]
    struct SunCase {
        time_utc: String,
        ra_deg: f64,
        dec_deg: f64,
    }

    fn reference() -> Reference {
        serde_json::from_str(REFERENCE_JSON).expect("fixtures/astro_reference.json parses")
    }

    fn time(iso: &str) -> Timestamp {
        Timestamp::parse_utc(iso).expect("fixture time parses")
    }

    fn unit_vector(ra_rad: f64, dec_rad: f64) -> Vector3<f64> {
        Attitude::new(ra_rad, dec_rad, 0.0).boresight()
    }

    fn separation_rad(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
        a.cross(b).norm().atan2(a.dot(b))
    }

    fn launch() -> Timestamp {
        Timestamp::from_utc(2012, 12, 29, 3, 0, 0.0).expect("valid date")
    }

    fn mcmurdo() -> Observer {
        Observer::from_deg(-77.85, 166.67, 35_000.0)
    }

    #[test]
    fn boresight_agrees_with_astropy_to_an_arcminute() {
        let reference = reference();
        assert!(reference.horizontal_to_icrs.len() >= 40);
        let mut max_arcsec: f64 = 0.0;
        let mut sum_arcsec = 0.0;
        for case in &reference.horizontal_to_icrs {
            let observer = Observer::from_deg(case.lat_deg, case.lon_deg, case.alt_m);
            let pointing = HorizontalPointing {
                az_rad: deg_to_rad(case.az_deg),
                el_rad: deg_to_rad(case.el_deg),
                roll_rad: 0.3,
            };
            let attitude = attitude_from_horizontal(&pointing, &observer, time(&case.time_utc));
            let want = unit_vector(deg_to_rad(case.ra_deg), deg_to_rad(case.dec_deg));
            let diff_arcsec = rad_to_arcsec(separation_rad(&attitude.boresight(), &want));
            max_arcsec = max_arcsec.max(diff_arcsec);
            sum_arcsec += diff_arcsec;
        }
        let mean_arcsec = sum_arcsec / reference.horizontal_to_icrs.len() as f64;
        assert!(
            max_arcsec < 60.0,
            "max boresight difference from astropy {} is {max_arcsec:.1}″ (mean {mean_arcsec:.1}″)",
            reference.astropy_version
        );
        // Nutation and aberration alone put it at tens of arcseconds: far less would mean
        // the fixture no longer holds what astropy computes.
        assert!(
            max_arcsec > 5.0,
            "suspiciously close to astropy: max {max_arcsec:.2}″"
        );
    }

    #[test]
    fn gmst_is_iau1982() {
        for case in &reference().gmst_iau1982 {
            let t = time(&case.time_utc);
            let want_rad = deg_to_rad(case.gmst_deg);
            // With astropy's UT1 the formula is the same to rounding…
            let t_ut1 = t.offset_by_s(case.ut1_minus_utc_s).expect("in range");
            let formula_arcsec = rad_to_arcsec(wrap_pi(gmst_rad(t_ut1) - want_rad));
            assert!(
                formula_arcsec.abs() < 0.001,
                "{}: GMST(UT1) off by {formula_arcsec:.5}″",
                case.time_utc
            );
            // …and UT1 ≈ UTC costs the Earth's rotation over UT1 − UTC.
            let utc_arcsec = rad_to_arcsec(wrap_pi(gmst_rad(t) - want_rad));
            let expected_arcsec = -case.ut1_minus_utc_s * 15.041;
            assert!(
                (utc_arcsec - expected_arcsec).abs() < 0.01,
                "{}: GMST(UTC) off by {utc_arcsec:.3}″, expected {expected_arcsec:.3}″",
                case.time_utc
            );
        }
    }

    #[test]
    fn local_sidereal_time_adds_east_longitude() {
        let t = launch();
        let lst_rad = local_sidereal_time_rad(t, deg_to_rad(166.67));
        assert_relative_eq!(
            wrap_pi(lst_rad - gmst_rad(t) - deg_to_rad(166.67)),
            0.0,
            epsilon = 1e-12
        );
        assert!((0.0..TAU).contains(&lst_rad));
    }

    #[test]
    fn precession_is_iau1976() {
        for case in &reference().precession_iau1976 {
            let got = j2000_from_mean_of_date(time(&case.time_utc)).inverse();
            let want = nalgebra::Matrix3::from_fn(|i, j| case.mean_of_date_from_j2000[i][j]);
            // 1e-9 is 0.2 mas.
            assert_relative_eq!(*got.matrix(), want, epsilon = 1e-9);
        }
        // The general precession: some 50.3″ a year along the ecliptic (13 years here).
        let equinox_of_date = j2000_from_mean_of_date(launch()) * Vector3::x();
        let years = 12.99;
        let moved_arcsec = rad_to_arcsec(separation_rad(&equinox_of_date, &Vector3::x()));
        assert!(
            (moved_arcsec / years - 50.3).abs() < 0.2,
            "{moved_arcsec}″ in {years} years"
        );
    }

    #[test]
    fn sun_agrees_with_astropy_to_an_arcminute() {
        for case in &reference().sun_gcrs {
            let got = sun_direction_j2000(time(&case.time_utc));
            assert_relative_eq!(got.norm(), 1.0, epsilon = 1e-12);
            let want = unit_vector(deg_to_rad(case.ra_deg), deg_to_rad(case.dec_deg));
            let diff_arcsec = rad_to_arcsec(separation_rad(&got, &want));
            assert!(
                diff_arcsec < 60.0,
                "{}: sun {diff_arcsec:.1}″ from astropy",
                case.time_utc
            );
        }
    }

    #[test]
    fn horizontal_from_camera_boresight_and_up() {
        for az_deg in [0.0, 33.0, 90.0, 180.0, 271.0] {
            for el_deg in [-10.0, 0.0, 20.0, 54.0, 80.0] {
                let (az_rad, el_rad) = (deg_to_rad(az_deg), deg_to_rad(el_deg));
                let level = HorizontalPointing {
                    az_rad,
                    el_rad,
                    roll_rad: 0.0,
                };
                let m = horizontal_from_camera(&level);
                let want = Vector3::new(
                    el_rad.cos() * az_rad.sin(),
                    el_rad.cos() * az_rad.cos(),
                    el_rad.sin(),
                );
                assert_relative_eq!(m * Vector3::y(), want, epsilon = 1e-15);
                // Image-up lies in the vertical plane of the boresight, on the zenith side.
                let up = m * Vector3::z();
                let zenith = Vector3::z();
                let toward_zenith = zenith - want * want.dot(&zenith);
                assert_relative_eq!(up, toward_zenith.normalize(), epsilon = 1e-15);
                // Image-right is horizontal and is boresight × up.
                let right = m * Vector3::x();
                assert_relative_eq!(right.z, 0.0, epsilon = 1e-15);
                assert_relative_eq!(right, want.cross(&up), epsilon = 1e-15);
                // Roll turns about the boresight in the attitude's sense: +y_C.
                let rolled = HorizontalPointing {
                    roll_rad: 0.4,
                    ..level
                };
                assert_relative_eq!(
                    horizontal_from_camera(&rolled),
                    m * rot_y(0.4),
                    epsilon = 1e-15
                );
                // Built like A: it is A(90° − az, el, roll) in the ENU frame.
                let like_a = Attitude::new(FRAC_PI_2 - az_rad, el_rad, 0.4);
                assert_relative_eq!(
                    horizontal_from_camera(&rolled),
                    like_a.equatorial_from_camera(),
                    epsilon = 1e-15
                );
            }
        }
        // North and east: az 90° looks east.
        let east = HorizontalPointing {
            az_rad: FRAC_PI_2,
            ..Default::default()
        };
        assert_relative_eq!(
            horizontal_from_camera(&east) * Vector3::y(),
            Vector3::x(),
            epsilon = 1e-15
        );
    }

    #[test]
    fn roll_has_the_attitude_sense() {
        // A horizontal roll of δ changes the attitude's roll by +δ.
        let observer = mcmurdo();
        let t = launch();
        let p = HorizontalPointing {
            az_rad: 1.0,
            el_rad: deg_to_rad(54.0),
            roll_rad: 0.1,
        };
        let base = attitude_from_horizontal(&p, &observer, t);
        let delta_rad = 0.02;
        let rolled = attitude_from_horizontal(
            &HorizontalPointing {
                roll_rad: p.roll_rad + delta_rad,
                ..p
            },
            &observer,
            t,
        );
        assert_relative_eq!(
            wrap_pi(rolled.roll_rad - base.roll_rad),
            delta_rad,
            epsilon = 1e-12
        );
        assert_relative_eq!(rolled.ra_rad, base.ra_rad, epsilon = 1e-12);
        assert_relative_eq!(rolled.dec_rad, base.dec_rad, epsilon = 1e-12);
    }

    #[test]
    fn zenith_is_at_the_latitude_and_sidereal_time() {
        // In the mean equator of date the zenith is at dec = φ (geodetic), ra = LST.
        for (lat_deg, lon_deg) in [(-77.85, 166.67), (-70.0, -40.0), (30.0, 10.0)] {
            let observer = Observer::from_deg(lat_deg, lon_deg, 0.0);
            let t = launch().offset_by_s(12_345.0).expect("in range");
            let mean_of_date_from_horizontal =
                j2000_from_mean_of_date(t).inverse() * equatorial_from_horizontal(&observer, t);
            let zenith = mean_of_date_from_horizontal * Vector3::z();
            let want = unit_vector(
                local_sidereal_time_rad(t, observer.lon_rad),
                observer.lat_rad,
            );
            assert_relative_eq!(zenith, want, epsilon = 1e-14);
            // North on the horizon points to the pole's side: +z component for north.
            let north = mean_of_date_from_horizontal * Vector3::y();
            assert!(north.z > 0.0, "north {north:?}");
        }
    }

    #[test]
    fn horizontal_round_trip() {
        let observer = mcmurdo();
        let mut worst_rad: f64 = 0.0;
        for i in 0..24 {
            for j in 0..15 {
                for l in 0..7 {
                    let p = HorizontalPointing {
                        az_rad: deg_to_rad(7.0 + 15.0 * f64::from(i)),
                        el_rad: deg_to_rad(-80.0 + 11.4 * f64::from(j)),
                        roll_rad: deg_to_rad(-170.0 + 50.0 * f64::from(l)),
                    };
                    let t = launch()
                        .offset_by_s(3_600.0 * f64::from(i * j + l))
                        .expect("in range");
                    let attitude = attitude_from_horizontal(&p, &observer, t);
                    let back = horizontal_from_attitude(&attitude, &observer, t);
                    for d_rad in [
                        wrap_pi(back.az_rad - p.az_rad),
                        back.el_rad - p.el_rad,
                        wrap_pi(back.roll_rad - p.roll_rad),
                    ] {
                        worst_rad = worst_rad.max(d_rad.abs());
                    }
                    assert!((0.0..TAU).contains(&back.az_rad), "{back:?}");
                }
            }
        }
        assert!(worst_rad < 1e-12, "round trip off by {worst_rad:e} rad");
    }

    #[test]
    fn ground_observer_facing_south_keeps_its_hour_angle() {
        let observer = Observer::from_deg(-77.85, 166.67, 0.0);
        let south = HorizontalPointing {
            az_rad: deg_to_rad(180.0),
            el_rad: deg_to_rad(54.0),
            roll_rad: 0.0,
        };
        let t0 = launch();
        let hour_angle_at = |t: Timestamp| {
            // Mean equator of date: precession set aside.
            let of_date = Attitude::from_equatorial_from_camera(
                &(j2000_from_mean_of_date(t).inverse()
                    * equatorial_from_camera_horizontal(&south, &observer, t)),
            );
            (
                wrap_pi(local_sidereal_time_rad(t, observer.lon_rad) - of_date.ra_rad),
                of_date.dec_rad,
            )
        };
        let (hour_angle0_rad, dec0_rad) = hour_angle_at(t0);
        for minutes in [1.0, 10.0, 30.0, 60.0] {
            let t = t0.offset_by_s(60.0 * minutes).expect("in range");
            let (hour_angle_rad, dec_rad) = hour_angle_at(t);
            let drift_arcsec = rad_to_arcsec(wrap_pi(hour_angle_rad - hour_angle0_rad));
            let ddec_arcsec = rad_to_arcsec(dec_rad - dec0_rad);
            assert!(
                drift_arcsec.abs() < 0.01 && ddec_arcsec.abs() < 0.01,
                "after {minutes} min: hour angle moved {drift_arcsec:.4}″, dec {ddec_arcsec:.4}″"
            );
        }
        // The south celestial pole stands at el 77.85° in the south: 23.85° lower, the
        // boresight is beyond the pole from the zenith (H = 12 h), at dec −(90° − 23.85°).
        assert_relative_eq!(hour_angle0_rad.abs(), std::f64::consts::PI, epsilon = 1e-9);
        assert_relative_eq!(
            rad_to_deg(dec0_rad),
            -(90.0 - (77.85 - 54.0)),
            epsilon = 1e-6
        );
        // The J2000 ra increases at the sidereal rate, 15.041″ per second of time.
        let a0 = attitude_from_horizontal(&south, &observer, t0);
        let a1 = attitude_from_horizontal(&south, &observer, t0.offset_by_s(60.0).expect("ok"));
        let rate_arcsec_s = rad_to_arcsec(wrap_pi(a1.ra_rad - a0.ra_rad)) / 60.0;
        assert!(
            (rate_arcsec_s - 15.041).abs() < 0.05,
            "ra rate {rate_arcsec_s:.4}″/s"
        );
    }
}
