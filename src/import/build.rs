//! From a source's tables to the catalogue's streams: gyro rates in rad/s in the IMU's
//! axes (the box's readings), fixes as star-camera solutions of the camera frame in
//! ICRS, GPS positions, a truth attitude, and the `instrument` record with the mount.
//!
//! Rows are checked as they are read: a time that goes back is refused (a clock set
//! back cannot be told from data written late in a text file); a row repeated exactly
//! is used once and noted; two different rows at one time are refused; a row with
//! some of a stream's values and not others is refused, one with none is not of that
//! stream (a CSV holding fixes on a few gyro rows). Every error names the file (topic),
//! row and column.

use nalgebra::{Matrix3, Quaternion, Rotation3, UnitQuaternion, Vector3};

use crate::error::{Error, Result};
use crate::import::clock::utc_times;
use crate::import::spec::{
    AttitudeSpec, FixSpec, FrameName, GpsSpec, ImportSpec, MountSpec, QuaternionDirection,
    QuaternionOrder, RateUnit, StreamPlace, TimeSpec,
};
use crate::import::table::{Source, Table};
use crate::io::messages::StarCameraSolutionMsg;
use crate::io::metadata::{Record, format_array, format_f64, gyro_box_key, star_camera_key};
use crate::io::topics::GyroBoxId;
use crate::model::astro::{Observer, equatorial_from_horizontal};
use crate::model::attitude::Attitude;
use crate::model::time::Timestamp;
use crate::model::units::{arcsec_to_rad, deg_to_rad};

/// A gyro rate beyond this is not a reading (io::convert's bound).
const MAX_RATE_RAD_S: f64 = 50.0;
/// A quaternion further than this from unit norm is not an attitude.
const QUATERNION_NORM_TOLERANCE: f64 = 1e-3;

/// What an import makes, before it is written.
#[derive(Clone, Debug)]
pub struct Imported {
    /// The box the rates are written as.
    pub gyro_box: GyroBoxId,
    /// Gyro samples: time and the three readings, rad/s, IMU axes.
    pub gyro: Vec<(Timestamp, [f64; 3])>,
    /// Fixes as solutions: log time (the fix's), publish time, message; by time.
    pub solutions: Vec<(Timestamp, Timestamp, StarCameraSolutionMsg)>,
    /// Positions: time, lat (deg), lon (deg), alt (m).
    pub gps: Vec<(Timestamp, f64, f64, f64)>,
    /// The truth attitude of the camera frame.
    pub truth: Vec<(Timestamp, Attitude)>,
    /// The `instrument` record.
    pub instrument: Record,
    /// What was repaired or left out, in words.
    pub notes: Vec<String>,
}

/// Reads every stream of `spec` from `source`.
pub fn build(spec: &ImportSpec, source: &mut dyn Source) -> Result<Imported> {
    let origin = source.describe();
    let gyro_box: GyroBoxId = spec
        .gyro
        .gyro_box
        .parse()
        .map_err(|reason| spec_error(&origin, format!("gyro `box`: {reason}")))?;
    let mut out = Imported {
        gyro_box,
        gyro: Vec::new(),
        solutions: Vec::new(),
        gps: Vec::new(),
        truth: Vec::new(),
        instrument: Record::new(),
        notes: Vec::new(),
    };
    out.gyro = read_gyro(spec, source, &mut out.notes)?;
    out.gps = read_gps(spec, source, &out.gyro)?;
    for fixes in &spec.fixes {
        let mut solutions = read_fixes(spec, fixes, source, &out.gps, &mut out.notes)?;
        out.solutions.append(&mut solutions);
    }
    out.solutions.sort_by_key(|(t, _, m)| (*t, m.camera));
    if let Some(truth) = &spec.truth {
        let time = stream_time(spec, truth.time(), "truth", &origin)?;
        let table = source.table(truth.locator(), &columns(time, &truth.attitude, &[]))?;
        let times = checked_times(table.as_ref(), time, "truth")?;
        let attitudes = read_attitudes(table.as_ref(), &truth.attitude, &times, &out.gps)?;
        out.truth = times
            .iter()
            .zip(attitudes)
            .filter_map(|(t, a)| Some(((*t)?, a?)))
            .collect();
        let dropped = dedup_by_time(&mut out.truth, "truth", &table.origin(), |a, b| a == b)?;
        if dropped > 0 {
            out.notes
                .push(format!("truth: {dropped} rows repeated exactly, used once"));
        }
    }
    out.instrument = instrument_record(spec, gyro_box, &origin)?;
    Ok(out)
}

fn spec_error(origin: &str, reason: String) -> Error {
    Error::Import {
        origin: format!("{origin} (spec)"),
        reason,
    }
}

/// A stream's time: its own, else the spec's.
fn stream_time<'a>(
    spec: &'a ImportSpec,
    own: Option<&'a TimeSpec>,
    stream: &str,
    origin: &str,
) -> Result<&'a TimeSpec> {
    own.or(spec.time.as_ref()).ok_or_else(|| {
        spec_error(
            origin,
            format!("{stream}: no `time` (give the stream's own or the spec's)"),
        )
    })
}

/// The columns a stream reads: its time, its attitude and its others.
fn columns(time: &TimeSpec, attitude: &AttitudeSpec, others: &[&String]) -> Vec<String> {
    let mut out = vec![time.column.clone()];
    match attitude {
        AttitudeSpec::Quaternion(q) => out.extend(q.columns.iter().cloned()),
        AttitudeSpec::Radec(r) => out.extend(r.columns.iter().cloned()),
    }
    out.extend(others.iter().map(|c| (*c).clone()));
    out.dedup();
    out
}

/// The UTC times of a table's rows, `None` for rows without one.
fn checked_times(
    table: &dyn Table,
    time: &TimeSpec,
    stream: &str,
) -> Result<Vec<Option<Timestamp>>> {
    let times = utc_times(table, time)?;
    if times.iter().all(Option::is_none) {
        return Err(Error::Import {
            origin: table.origin(),
            reason: format!("{stream}: the time column `{}` holds no times", time.column),
        });
    }
    Ok(times)
}

/// The rows of `columns` that hold values: `Some(values)` when all do, `None` when none
/// does; some but not all is an error naming the row.
fn complete_rows<const N: usize>(
    table: &dyn Table,
    names: &[String; N],
    stream: &str,
) -> Result<Vec<Option<[f64; N]>>> {
    let mut values = Vec::with_capacity(N);
    for name in names {
        values.push(table.numbers(name)?);
    }
    (0..table.rows())
        .map(|row| {
            let cells: [f64; N] = std::array::from_fn(|c| values[c][row]);
            let present = cells.iter().filter(|v| !v.is_nan()).count();
            if present == 0 {
                Ok(None)
            } else if present < N {
                Err(Error::Import {
                    origin: table.origin(),
                    reason: format!(
                        "row {}: {stream}: columns {} are partly empty ({present} of {N} hold a \
                         value)",
                        row + 1,
                        names.join(", ")
                    ),
                })
            } else if cells.iter().any(|v| !v.is_finite()) {
                Err(Error::Import {
                    origin: table.origin(),
                    reason: format!(
                        "row {}: {stream}: columns {} hold an infinite value",
                        row + 1,
                        names.join(", ")
                    ),
                })
            } else {
                Ok(Some(cells))
            }
        })
        .collect()
}

/// Rows with values and a time, in time order: refuses a time going back.
fn timed_rows<T>(
    table: &dyn Table,
    times: &[Option<Timestamp>],
    values: Vec<Option<T>>,
    stream: &str,
) -> Result<Vec<(Timestamp, T)>> {
    let mut out: Vec<(Timestamp, T)> = Vec::with_capacity(values.len());
    for (row, (t, v)) in times.iter().zip(values).enumerate() {
        let Some(v) = v else { continue };
        let t = t.ok_or_else(|| Error::Import {
            origin: table.origin(),
            reason: format!("row {}: {stream}: values but no time", row + 1),
        })?;
        if let Some((before, _)) = out.last()
            && t < *before
        {
            return Err(Error::Import {
                origin: table.origin(),
                reason: format!(
                    "row {}: {stream}: time goes back by {:.6} s (from {before} to {t}); rows \
                     must be in time order, and a clock set back cannot be imported as one \
                     recording",
                    row + 1,
                    before.seconds_since(t)
                ),
            });
        }
        out.push((t, v));
    }
    Ok(out)
}

/// Removes rows repeated exactly at one time; two different rows at one time are an
/// error. Returns how many were removed.
fn dedup_by_time<T>(
    rows: &mut Vec<(Timestamp, T)>,
    stream: &str,
    origin: &str,
    same: impl Fn(&T, &T) -> bool,
) -> Result<usize> {
    let before = rows.len();
    let mut error = None;
    rows.dedup_by(|later, earlier| {
        if later.0 != earlier.0 {
            return false;
        }
        if !same(&later.1, &earlier.1) && error.is_none() {
            error = Some(later.0);
        }
        true
    });
    if let Some(t) = error {
        return Err(Error::Import {
            origin: origin.to_string(),
            reason: format!("{stream}: two different rows at one time, {t}"),
        });
    }
    Ok(before - rows.len())
}

/// The gyro stream, rad/s in the IMU's axes.
fn read_gyro(
    spec: &ImportSpec,
    source: &mut dyn Source,
    notes: &mut Vec<String>,
) -> Result<Vec<(Timestamp, [f64; 3])>> {
    let gyro = &spec.gyro;
    let time = stream_time(spec, gyro.time(), "gyro", &source.describe())?;
    let mut wanted = vec![time.column.clone()];
    wanted.extend(gyro.columns.iter().cloned());
    let table = source.table(gyro.locator(), &wanted)?;
    let times = checked_times(table.as_ref(), time, "gyro")?;
    let scale = match gyro.unit {
        RateUnit::RadPerSecond => 1.0,
        RateUnit::DegPerSecond => deg_to_rad(1.0),
        RateUnit::ArcsecPerSecond => arcsec_to_rad(1.0),
    };
    let rows = complete_rows(table.as_ref(), &gyro.columns, "gyro")?;
    let mut samples = timed_rows(table.as_ref(), &times, rows, "gyro")?;
    for (t, rate) in &mut samples {
        for v in rate.iter_mut() {
            *v *= scale;
        }
        if let Some(bad) = rate.iter().find(|v| v.abs() > MAX_RATE_RAD_S) {
            return Err(Error::Import {
                origin: table.origin(),
                reason: format!(
                    "gyro at {t}: a rate of {bad:.3} rad/s is beyond {MAX_RATE_RAD_S} rad/s: check \
                     the spec's `unit`"
                ),
            });
        }
    }
    let dropped = dedup_by_time(&mut samples, "gyro", &table.origin(), |a, b| a == b)?;
    if dropped > 0 {
        notes.push(format!("gyro: {dropped} rows repeated exactly, used once"));
    }
    if samples.len() < 2 {
        return Err(Error::Import {
            origin: table.origin(),
            reason: format!("gyro: {} samples; at least 2 are needed", samples.len()),
        });
    }
    Ok(samples)
}

/// The GPS positions: a stream, one stated position (written at the first and last gyro
/// samples), or none.
fn read_gps(
    spec: &ImportSpec,
    source: &mut dyn Source,
    gyro: &[(Timestamp, [f64; 3])],
) -> Result<Vec<(Timestamp, f64, f64, f64)>> {
    let Some(gps) = &spec.gps else {
        return Ok(Vec::new());
    };
    let origin = source.describe();
    let check = |lat: f64, lon: f64, alt: f64, at: &str| -> Result<()> {
        if !(lat.abs() <= 90.0 && lon.abs() <= 360.0 && alt.is_finite() && alt.abs() < 1e8) {
            return Err(spec_error(
                &origin,
                format!("gps {at}: ({lat}°, {lon}°, {alt} m) is not a position"),
            ));
        }
        Ok(())
    };
    match (&gps.columns, gps.lat_deg, gps.lon_deg, gps.alt_m) {
        (None, Some(lat), Some(lon), Some(alt)) => {
            check(lat, lon, alt, "stated")?;
            let first = gyro.first().map(|g| g.0);
            let last = gyro.last().map(|g| g.0);
            Ok([first, last]
                .into_iter()
                .flatten()
                .map(|t| (t, lat, lon, alt))
                .collect())
        }
        (Some(cols), None, None, None) => read_gps_stream(spec, gps, cols, source),
        _ => Err(spec_error(
            &origin,
            "gps: give either `columns` (a stream) or all of `lat_deg`, `lon_deg`, `alt_m` \
             (one stated position)"
                .into(),
        )),
    }
}

fn read_gps_stream(
    spec: &ImportSpec,
    gps: &GpsSpec,
    cols: &[String; 3],
    source: &mut dyn Source,
) -> Result<Vec<(Timestamp, f64, f64, f64)>> {
    let time = stream_time(spec, gps.time(), "gps", &source.describe())?;
    let mut wanted = vec![time.column.clone()];
    wanted.extend(cols.iter().cloned());
    let table = source.table(gps.locator(), &wanted)?;
    let times = checked_times(table.as_ref(), time, "gps")?;
    let rows = complete_rows(table.as_ref(), cols, "gps")?;
    let mut rows = timed_rows(table.as_ref(), &times, rows, "gps")?;
    dedup_by_time(&mut rows, "gps", &table.origin(), |a, b| a == b)?;
    for (t, [lat, lon, alt]) in &rows {
        if !(lat.abs() <= 90.0 && lon.abs() <= 360.0 && alt.abs() < 1e8) {
            return Err(Error::Import {
                origin: table.origin(),
                reason: format!("gps at {t}: ({lat}°, {lon}°, {alt} m) is not a position"),
            });
        }
    }
    Ok(rows
        .into_iter()
        .map(|(t, [lat, lon, alt])| (t, lat, lon, alt))
        .collect())
}

/// The position at `t`, linear between fixes and held beyond the ends.
fn position_at(gps: &[(Timestamp, f64, f64, f64)], t: Timestamp) -> Option<Observer> {
    let after = gps.partition_point(|g| g.0 <= t);
    let (lat, lon, alt) = match (after.checked_sub(1).map(|i| gps[i]), gps.get(after)) {
        (Some(a), Some(b)) if b.0 > a.0 => {
            let f = t.seconds_since(a.0) / b.0.seconds_since(a.0);
            (
                a.1 + f * (b.1 - a.1),
                a.2 + f * (b.2 - a.2),
                a.3 + f * (b.3 - a.3),
            )
        }
        (Some(a), _) => (a.1, a.2, a.3),
        (None, Some(b)) => (b.1, b.2, b.3),
        (None, None) => return None,
    };
    Some(Observer::from_deg(lat, lon, alt))
}

/// A signed axis `+x`, `-z`, … as a unit vector.
fn signed_axis(text: &str, what: &str, origin: &str) -> Result<Vector3<f64>> {
    let (sign, axis) = match text.as_bytes() {
        [b'+', a] => (1.0, *a),
        [b'-', a] => (-1.0, *a),
        [a] => (1.0, *a),
        _ => (0.0, 0),
    };
    let v = match axis {
        b'x' | b'X' => Vector3::x(),
        b'y' | b'Y' => Vector3::y(),
        b'z' | b'Z' => Vector3::z(),
        _ => {
            return Err(spec_error(
                origin,
                format!("{what} `{text}`: expected a signed axis such as `+x`, `-y`, `+z`"),
            ));
        }
    };
    Ok(v * sign)
}

/// The IMU-to-camera rotation of the spec, `camera_from_imu`.
pub fn camera_from_imu(mount: &MountSpec, origin: &str) -> Result<Rotation3<f64>> {
    match mount {
        MountSpec::AnglesDeg(a) => Ok(Rotation3::from_euler_angles(
            deg_to_rad(a[0]),
            deg_to_rad(a[1]),
            deg_to_rad(a[2]),
        )),
        MountSpec::AnglesRad(a) => Ok(Rotation3::from_euler_angles(a[0], a[1], a[2])),
        MountSpec::Axes(axes) => {
            // Row i of camera_from_imu is camera axis i in IMU coordinates.
            let mut rows = [Vector3::zeros(); 3];
            for (row, text) in rows.iter_mut().zip(axes) {
                *row = signed_axis(text, "gyro `to_camera` axis", origin)?;
            }
            let m = Matrix3::from_rows(&[
                rows[0].transpose(),
                rows[1].transpose(),
                rows[2].transpose(),
            ]);
            let det = m.determinant();
            if (det - 1.0).abs() > 1e-9 {
                return Err(spec_error(
                    origin,
                    format!(
                        "gyro `to_camera` axes {axes:?} are not a rotation (determinant {det:.0}): \
                         each IMU axis once, and a right-handed result (flip one sign)"
                    ),
                ));
            }
            Ok(Rotation3::from_matrix_unchecked(m))
        }
    }
}

/// `body_from_camera` of a body whose line of sight is `boresight` and image-up
/// `image_up`: its columns are the camera's x, y (boresight), z (image-up) axes.
fn body_from_camera(boresight: &str, image_up: &str, origin: &str) -> Result<Rotation3<f64>> {
    let y = signed_axis(boresight, "`boresight`", origin)?;
    let z = signed_axis(image_up, "`image_up`", origin)?;
    if y.dot(&z).abs() > 0.5 {
        return Err(spec_error(
            origin,
            format!("`boresight` {boresight} and `image_up` {image_up} must be different axes"),
        ));
    }
    let x = y.cross(&z);
    Ok(Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[
        x, y, z,
    ])))
}

/// East-north-up from north-east-down.
fn enu_from_ned() -> Rotation3<f64> {
    Rotation3::from_matrix_unchecked(Matrix3::new(0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0))
}

/// Each row's camera attitude in ICRS (`None` for rows without one).
fn read_attitudes(
    table: &dyn Table,
    spec: &AttitudeSpec,
    times: &[Option<Timestamp>],
    gps: &[(Timestamp, f64, f64, f64)],
) -> Result<Vec<Option<Attitude>>> {
    let origin = table.origin();
    match spec {
        AttitudeSpec::Radec(r) => {
            let rows = complete_rows(table, &r.columns, "attitude")?;
            let k = r.unit.radians();
            Ok(rows
                .into_iter()
                .map(|row| row.map(|[ra, dec, roll]| Attitude::new(ra * k, dec * k, roll * k)))
                .collect())
        }
        AttitudeSpec::Quaternion(q) => {
            let rows = complete_rows(table, &q.columns, "attitude")?;
            let body_from_camera = body_from_camera(&q.boresight, &q.image_up, &origin)?;
            let mut out = Vec::with_capacity(rows.len());
            for (row, (values, t)) in rows.into_iter().zip(times).enumerate() {
                let Some(c) = values else {
                    out.push(None);
                    continue;
                };
                let raw = match q.order {
                    QuaternionOrder::Xyzw => Quaternion::new(c[3], c[0], c[1], c[2]),
                    QuaternionOrder::Wxyz => Quaternion::new(c[0], c[1], c[2], c[3]),
                };
                let norm = raw.norm();
                if (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
                    return Err(Error::Import {
                        origin,
                        reason: format!(
                            "row {}: the quaternion {} has norm {norm:.6}, not 1",
                            row + 1,
                            q.columns.join(", ")
                        ),
                    });
                }
                let q_rot = UnitQuaternion::from_quaternion(raw).to_rotation_matrix();
                let frame_from_body = match q.direction {
                    QuaternionDirection::FrameFromBody => q_rot,
                    QuaternionDirection::BodyFromFrame => q_rot.inverse(),
                };
                let frame_from_camera = frame_from_body * body_from_camera;
                let equatorial_from_camera = match q.frame {
                    FrameName::Icrs => frame_from_camera,
                    FrameName::Enu | FrameName::Ned => {
                        let t = (*t).ok_or_else(|| Error::Import {
                            origin: origin.clone(),
                            reason: format!("row {}: an attitude but no time", row + 1),
                        })?;
                        let observer = position_at(gps, t).ok_or_else(|| Error::Import {
                            origin: origin.clone(),
                            reason: "an attitude in a local-level frame (`enu`, `ned`) needs \
                                     the position: give the spec's `gps`"
                                .into(),
                        })?;
                        let enu_from_camera = if q.frame == FrameName::Ned {
                            enu_from_ned() * frame_from_camera
                        } else {
                            frame_from_camera
                        };
                        equatorial_from_horizontal(&observer, t) * enu_from_camera
                    }
                };
                out.push(Some(Attitude::from_equatorial_from_camera(
                    &equatorial_from_camera,
                )));
            }
            Ok(out)
        }
    }
}

/// One fix stream as solutions.
fn read_fixes(
    spec: &ImportSpec,
    fixes: &FixSpec,
    source: &mut dyn Source,
    gps: &[(Timestamp, f64, f64, f64)],
    notes: &mut Vec<String>,
) -> Result<Vec<(Timestamp, Timestamp, StarCameraSolutionMsg)>> {
    let origin = source.describe();
    let stream = format!("fixes (camera {})", fixes.camera);
    let time = stream_time(spec, fixes.time(), &stream, &origin)?;
    let sigma = &fixes.sigma;
    let stated = match (
        sigma.sky_arcsec,
        sigma.roll_arcsec,
        &sigma.columns,
        sigma.unit,
    ) {
        (Some(sky), Some(roll), None, None) => {
            if !(sky > 0.0 && roll > 0.0 && sky.is_finite() && roll.is_finite()) {
                return Err(spec_error(&origin, format!("{stream}: σ's must be > 0")));
            }
            Some((arcsec_to_rad(sky), arcsec_to_rad(roll)))
        }
        (None, None, Some(_), Some(_)) => None,
        _ => {
            return Err(spec_error(
                &origin,
                format!(
                    "{stream}: `sigma` needs either `sky_arcsec` and `roll_arcsec`, or `columns` \
                     and `unit`"
                ),
            ));
        }
    };
    let sigma_cols: Vec<&String> = sigma.columns.iter().flatten().collect();
    let table = source.table(
        fixes.locator(),
        &columns(time, &fixes.attitude, &sigma_cols),
    )?;
    let times = checked_times(table.as_ref(), time, &stream)?;
    let attitudes = read_attitudes(table.as_ref(), &fixes.attitude, &times, gps)?;
    let sigmas = match &sigma.columns {
        Some(cols) => complete_rows(table.as_ref(), cols, &stream)?,
        None => vec![None; table.rows()],
    };
    let mut rows = Vec::new();
    for (row, attitude) in attitudes.into_iter().enumerate() {
        let Some(a) = attitude else { continue };
        let (s_ra, s_dec, s_roll) = match (stated, sigmas[row]) {
            (Some((sky, roll)), _) => (sky / a.dec_rad.cos().abs().max(1e-9), sky, roll),
            (None, Some(s)) => {
                let k = sigma.unit.map_or(1.0, |u| u.radians());
                (s[0] * k, s[1] * k, s[2] * k)
            }
            (None, None) => {
                return Err(Error::Import {
                    origin: table.origin(),
                    reason: format!("row {}: {stream}: an attitude without its σ's", row + 1),
                });
            }
        };
        if [s_ra, s_dec, s_roll]
            .iter()
            .any(|s| !(*s > 0.0 && s.is_finite()))
        {
            return Err(Error::Import {
                origin: table.origin(),
                reason: format!("row {}: {stream}: σ's must be > 0", row + 1),
            });
        }
        rows.push((
            row,
            StarCameraSolutionMsg {
                camera: fixes.camera,
                ra_rad: a.ra_rad,
                dec_rad: a.dec_rad,
                roll_rad: a.roll_rad,
                sigma_ra_rad: s_ra,
                sigma_dec_rad: s_dec,
                sigma_roll_rad: s_roll,
                exposure_s: None,
            },
        ));
    }
    let mut per_row: Vec<Option<StarCameraSolutionMsg>> = vec![None; table.rows()];
    for (row, msg) in rows {
        per_row[row] = Some(msg);
    }
    let mut timed = timed_rows(table.as_ref(), &times, per_row, &stream)?;
    let dropped = dedup_by_time(&mut timed, &stream, &table.origin(), |a, b| a == b)?;
    if dropped > 0 {
        notes.push(format!(
            "{stream}: {dropped} rows repeated exactly, used once"
        ));
    }
    if let Some(every_s) = fixes.every_s {
        if !(every_s > 0.0 && every_s.is_finite()) {
            return Err(spec_error(
                &origin,
                format!("{stream}: `every_s` must be > 0"),
            ));
        }
        let before = timed.len();
        timed = one_every(timed, every_s);
        notes.push(format!(
            "{stream}: one fix every {every_s} s taken, {} of {before}",
            timed.len()
        ));
    }
    let latency_s = fixes.latency_s.unwrap_or(0.0);
    if !(latency_s >= 0.0 && latency_s.is_finite()) {
        return Err(spec_error(
            &origin,
            format!("{stream}: `latency_s` must be ≥ 0"),
        ));
    }
    timed
        .into_iter()
        .map(|(t, msg)| {
            let published = t.offset_by_s(latency_s).ok_or_else(|| {
                spec_error(
                    &origin,
                    format!("{stream}: `latency_s` {latency_s} overflows time"),
                )
            })?;
            Ok((t, published, msg))
        })
        .collect()
}

/// The first row, then the first at or after each next multiple of `every_s` from it.
fn one_every<T>(rows: Vec<(Timestamp, T)>, every_s: f64) -> Vec<(Timestamp, T)> {
    let Some(start) = rows.first().map(|r| r.0) else {
        return rows;
    };
    let mut next_k = 0u64;
    let mut out = Vec::new();
    for (t, v) in rows {
        let k = (t.seconds_since(start) / every_s + 1e-9).floor() as u64;
        if k >= next_k {
            out.push((t, v));
            next_k = k + 1;
        }
    }
    out
}

/// The spec's `instrument` keys as a record, with the mount as the box's rotation.
fn instrument_record(spec: &ImportSpec, gyro_box: GyroBoxId, origin: &str) -> Result<Record> {
    let mut record = Record::new();
    for (key, value) in &spec.instrument {
        if !(key.starts_with("gyro_box.")
            || key.starts_with("star_camera.")
            || key.starts_with("coarse."))
        {
            return Err(spec_error(
                origin,
                format!(
                    "instrument key `{key}`: keys start with `gyro_box.`, `star_camera.` or \
                     `coarse.` (docs/channels.md)"
                ),
            ));
        }
        let text = match value {
            serde_json::Value::Number(n) => n
                .as_f64()
                .map(format_f64)
                .ok_or_else(|| spec_error(origin, format!("instrument `{key}`: not a number")))?,
            serde_json::Value::String(s) => s.clone(),
            serde_json::Value::Array(items) => {
                let numbers: Option<Vec<f64>> =
                    items.iter().map(serde_json::Value::as_f64).collect();
                format_array(&numbers.ok_or_else(|| {
                    spec_error(
                        origin,
                        format!("instrument `{key}`: an array of numbers only"),
                    )
                })?)
            }
            other => {
                return Err(spec_error(
                    origin,
                    format!("instrument `{key}`: {other} is not a number, array or string"),
                ));
            }
        };
        record.insert(key.clone(), text);
    }
    let rotation_key = gyro_box_key(gyro_box, "rotation_rad");
    if record.contains_key(&rotation_key) {
        return Err(spec_error(
            origin,
            format!(
                "instrument `{rotation_key}`: the mount is the gyro's `to_camera`; give it once"
            ),
        ));
    }
    let r = camera_from_imu(&spec.gyro.to_camera, origin)?;
    let (r1, r2, r3) = r.euler_angles();
    // `+ 0.0` writes an angle of −0 as 0.
    record.insert(rotation_key, format_array(&[r1 + 0.0, r2 + 0.0, r3 + 0.0]));
    record
        .entry(gyro_box_key(gyro_box, "misalignment_rad"))
        .or_insert_with(|| format_array(&[0.0, 0.0, 0.0]));
    for fixes in &spec.fixes {
        if let (Some(sky), Some(roll)) = (fixes.sigma.sky_arcsec, fixes.sigma.roll_arcsec) {
            record
                .entry(star_camera_key(fixes.camera, "sigma_sky_rad"))
                .or_insert_with(|| format_f64(arcsec_to_rad(sky)));
            record
                .entry(star_camera_key(fixes.camera, "sigma_roll_rad"))
                .or_insert_with(|| format_f64(arcsec_to_rad(roll)));
        }
    }
    Ok(record)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axes_mount_is_the_rotation_whose_rows_are_the_camera_axes() {
        let axes = MountSpec::Axes(["+y".into(), "-x".into(), "+z".into()]);
        let r = camera_from_imu(&axes, "t").expect("a rotation");
        // IMU +y is camera x; IMU −x is camera y.
        let got = r * Vector3::y();
        assert!((got - Vector3::x()).norm() < 1e-15, "{got}");
        let got = r * -Vector3::x();
        assert!((got - Vector3::y()).norm() < 1e-15, "{got}");
        let (r1, r2, r3) = r.euler_angles();
        let back = Rotation3::from_euler_angles(r1, r2, r3);
        assert!((back.matrix() - r.matrix()).norm() < 1e-12);
    }

    #[test]
    fn a_reflection_is_not_a_mount() {
        let axes = MountSpec::Axes(["+y".into(), "+x".into(), "+z".into()]);
        let err = camera_from_imu(&axes, "t").expect_err("det −1");
        assert!(err.to_string().contains("not a rotation"), "{err}");
        let axes = MountSpec::Axes(["+y".into(), "+y".into(), "+z".into()]);
        assert!(camera_from_imu(&axes, "t").is_err());
    }

    #[test]
    fn a_body_looking_along_its_x_with_z_up_is_the_camera_turned_by_minus_90_deg() {
        let m = body_from_camera("+x", "+z", "t").expect("axes");
        // Camera y (boresight) is body x, camera z is body z, camera x = y × z = −body y.
        assert!((m * Vector3::y() - Vector3::x()).norm() < 1e-15);
        assert!((m * Vector3::x() + Vector3::y()).norm() < 1e-15);
        assert!(body_from_camera("+x", "-x", "t").is_err());
    }

    #[test]
    fn one_every_takes_the_first_fix_of_each_period() {
        let t = |s: u64| Timestamp::from_nanos(s * 1_000_000_000);
        let rows: Vec<_> = (0..100).map(|s| (t(s), s)).collect();
        let kept: Vec<u64> = one_every(rows, 40.0).into_iter().map(|r| r.1).collect();
        assert_eq!(kept, vec![0, 40, 80]);
    }
}
