//! The import spec: what a foreign recording leaves implicit, as a JSON file the team
//! writes once for its format (`docs/import.md` has a worked example per format).
//!
//! ```json
//! {
//!   "time": {"column": "t", "unit": "s", "epoch": "2024-05-01T12:00:00Z"},
//!   "gyro": {"columns": ["wx", "wy", "wz"], "unit": "deg/s",
//!            "to_camera": {"axes": ["+y", "-x", "+z"]}},
//!   "fixes": [{"camera": 0,
//!              "attitude": {"quaternion": {"columns": ["qx", "qy", "qz", "qw"],
//!                           "order": "xyzw", "direction": "frame_from_body",
//!                           "frame": "icrs", "boresight": "+y", "image_up": "+z"}},
//!              "sigma": {"sky_arcsec": 1.5, "roll_arcsec": 48}}],
//!   "instrument": {"gyro_box.A.readout_lag_s": 0.0,
//!                  "gyro_box.A.white_noise_rad_s_per_sqrt_hz": 1.9e-5}
//! }
//! ```
//!
//! Every stream (gyro, each fix stream, GPS, truth) names its columns; a stream's own
//! `time` replaces the spec's, and its `file` (CSV: another file beside the source) or
//! `topic` (ROS 2) says where its table is. The types here only describe; `build.rs`
//! checks the values against the recording.

use std::collections::BTreeMap;

use serde::Deserialize;

use crate::import::table::TimeUnit;

/// The whole spec.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImportSpec {
    /// Free text: what the recording is (kept in the log's `import` record).
    #[serde(default)]
    pub description: Option<String>,
    /// CSV only: how the file is laid out.
    #[serde(default)]
    pub csv: CsvLayout,
    /// The time of every stream that does not give its own.
    #[serde(default)]
    pub time: Option<TimeSpec>,
    /// The gyro rates.
    pub gyro: GyroSpec,
    /// Absolute attitude fixes (star-camera solutions), one entry per camera.
    #[serde(default)]
    pub fixes: Vec<FixSpec>,
    /// The position: a stream, or one stated position.
    #[serde(default)]
    pub gps: Option<GpsSpec>,
    /// A ground-truth attitude (a simulator's, a motion-capture system's): written as
    /// `/truth/attitude`, for `evaluate --truth`.
    #[serde(default)]
    pub truth: Option<TruthSpec>,
    /// `instrument` keys as `docs/channels.md` names them (`gyro_box.A.gains`, …):
    /// numbers, arrays of numbers or strings.
    #[serde(default)]
    pub instrument: BTreeMap<String, serde_json::Value>,
}

/// CSV layout.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CsvLayout {
    /// `","`, `";"`, `"\t"`, `"|"`, or `"whitespace"` (runs of spaces or tabs).
    pub delimiter: String,
    /// Lines starting with this are skipped (e.g. `"#"`).
    pub comment: Option<String>,
    /// Whether the first (non-comment) line names the columns.
    pub header: bool,
    /// The column names, when there is no header (or to replace it).
    pub names: Option<Vec<String>>,
}

impl Default for CsvLayout {
    fn default() -> Self {
        CsvLayout {
            delimiter: ",".into(),
            comment: None,
            header: true,
            names: None,
        }
    }
}

/// How a time column reads as UTC.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimeSpec {
    /// The column.
    pub column: String,
    /// `s`, `ms`, `us` or `ns`.
    pub unit: TimeUnitName,
    /// What the column's zero is: `unix` (1970-01-01T00:00:00 on the clock), `gps`
    /// (1980-01-06T00:00:00 on the GPS clock), or a date and time on the clock in ISO
    /// 8601, `2011-09-26T00:00:00Z` (seconds of the GPS day: that day's midnight).
    pub epoch: String,
    /// The clock the values are read on: `utc` (default) or `gps`.
    #[serde(default)]
    pub clock: ClockName,
    /// GPS − UTC in whole seconds (the leap seconds: 15 in 2009–2012, 18 since 2017);
    /// needed for the `gps` clock.
    #[serde(default)]
    pub gps_minus_utc_s: Option<i64>,
}

/// The unit of a time column, by name.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Deserialize)]
pub enum TimeUnitName {
    #[serde(rename = "s")]
    Seconds,
    #[serde(rename = "ms")]
    Milliseconds,
    #[serde(rename = "us")]
    Microseconds,
    #[serde(rename = "ns")]
    Nanoseconds,
}

impl TimeUnitName {
    /// The table's unit.
    pub fn unit(self) -> TimeUnit {
        match self {
            TimeUnitName::Seconds => TimeUnit::Seconds,
            TimeUnitName::Milliseconds => TimeUnit::Milliseconds,
            TimeUnitName::Microseconds => TimeUnit::Microseconds,
            TimeUnitName::Nanoseconds => TimeUnit::Nanoseconds,
        }
    }
}

/// A clock.
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ClockName {
    #[default]
    Utc,
    Gps,
}

/// Where a stream's table is, and its own time: the `file`, `topic` and `time` every
/// stream has.
pub trait StreamPlace {
    /// CSV: another file, relative to the source's directory.
    fn file(&self) -> Option<&str>;
    /// ROS 2: the topic.
    fn topic(&self) -> Option<&str>;
    /// The stream's own time.
    fn time(&self) -> Option<&TimeSpec>;

    /// The locator a [`crate::import::Source`] takes.
    fn locator(&self) -> Option<&str> {
        self.topic().or(self.file())
    }
}

macro_rules! stream_place {
    ($($t:ty),*) => {$(
        impl StreamPlace for $t {
            fn file(&self) -> Option<&str> {
                self.file.as_deref()
            }
            fn topic(&self) -> Option<&str> {
                self.topic.as_deref()
            }
            fn time(&self) -> Option<&TimeSpec> {
                self.time.as_ref()
            }
        }
    )*};
}
stream_place!(GyroSpec, FixSpec, TruthSpec, GpsSpec);

/// The gyro stream.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GyroSpec {
    /// CSV: another file, relative to the source's directory.
    #[serde(default)]
    pub file: Option<String>,
    /// ROS 2: the topic.
    #[serde(default)]
    pub topic: Option<String>,
    /// The stream's own time (else the spec's).
    #[serde(default)]
    pub time: Option<TimeSpec>,
    /// The three rate columns, in the IMU's axis order.
    pub columns: [String; 3],
    /// `rad/s`, `deg/s` or `arcsec/s`.
    pub unit: RateUnit,
    /// The box the rates are written as (`A` or `B`).
    #[serde(default = "default_box", rename = "box")]
    pub gyro_box: String,
    /// The rotation from the IMU's axes to the camera frame.
    pub to_camera: MountSpec,
}

fn default_box() -> String {
    "A".into()
}

/// A rate unit.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Deserialize)]
pub enum RateUnit {
    #[serde(rename = "rad/s")]
    RadPerSecond,
    #[serde(rename = "deg/s")]
    DegPerSecond,
    #[serde(rename = "arcsec/s")]
    ArcsecPerSecond,
}

/// The IMU-to-camera rotation `camera_from_imu`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "snake_case")]
pub enum MountSpec {
    /// The camera's x, y (boresight), z (image-up) axes as signed IMU axes: `["+y",
    /// "-x", "+z"]` reads camera x = IMU +y, camera y = IMU −x, camera z = IMU +z.
    Axes([String; 3]),
    /// `[r1, r2, r3]` in degrees, `R = Rz(r3)·Ry(r2)·Rx(r1)` (the instrument's
    /// `rotation_rad` convention).
    AnglesDeg([f64; 3]),
    /// The same in radians.
    AnglesRad([f64; 3]),
}

/// One stream of absolute attitude fixes.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FixSpec {
    /// CSV: another file, relative to the source's directory.
    #[serde(default)]
    pub file: Option<String>,
    /// ROS 2: the topic.
    #[serde(default)]
    pub topic: Option<String>,
    /// The stream's own time (else the spec's).
    #[serde(default)]
    pub time: Option<TimeSpec>,
    /// The star camera the fixes are written as.
    #[serde(default)]
    pub camera: u32,
    /// How a row's attitude is given.
    pub attitude: AttitudeSpec,
    /// The fixes' σ's.
    pub sigma: SigmaSpec,
    /// Take one fix every this many seconds from a denser attitude stream.
    #[serde(default)]
    pub every_s: Option<f64>,
    /// Seconds from a fix's time to when it was available (its publish time).
    #[serde(default)]
    pub latency_s: Option<f64>,
}

/// The ground-truth attitude stream.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TruthSpec {
    /// CSV: another file, relative to the source's directory.
    #[serde(default)]
    pub file: Option<String>,
    /// ROS 2: the topic.
    #[serde(default)]
    pub topic: Option<String>,
    /// The stream's own time (else the spec's).
    #[serde(default)]
    pub time: Option<TimeSpec>,
    /// How a row's attitude is given.
    pub attitude: AttitudeSpec,
}

/// An attitude, as a quaternion or as (ra, dec, roll).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "snake_case")]
pub enum AttitudeSpec {
    Quaternion(QuaternionSpec),
    Radec(RadecSpec),
}

/// A quaternion attitude.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QuaternionSpec {
    /// The four columns, in the order `order` names.
    pub columns: [String; 4],
    /// `xyzw` (w last: ROS, Eigen's coeffs, scipy) or `wxyz` (w first).
    pub order: QuaternionOrder,
    /// `frame_from_body` (rotates body vectors into the frame: ROS's orientation) or
    /// `body_from_frame`.
    pub direction: QuaternionDirection,
    /// The frame: `icrs`, or the local-level `enu` / `ned` at the GPS position.
    pub frame: FrameName,
    /// The body axis that is the line of sight (the camera's y): `+x`, `-z`, ….
    pub boresight: String,
    /// The body axis that is image-up (the camera's z).
    pub image_up: String,
}

/// Component order.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum QuaternionOrder {
    Xyzw,
    Wxyz,
}

/// What a quaternion maps.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum QuaternionDirection {
    FrameFromBody,
    BodyFromFrame,
}

/// The frame a quaternion is given in.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FrameName {
    Icrs,
    Enu,
    Ned,
}

/// (ra, dec, roll) of the camera frame in gyrostar's convention (`docs/channels.md`).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RadecSpec {
    /// The ra, dec, roll columns.
    pub columns: [String; 3],
    /// `rad` or `deg`.
    pub unit: AngleUnit,
}

/// An angle unit.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AngleUnit {
    Rad,
    Deg,
    Arcsec,
}

impl AngleUnit {
    /// Radians per unit.
    pub fn radians(self) -> f64 {
        match self {
            AngleUnit::Rad => 1.0,
            AngleUnit::Deg => std::f64::consts::PI / 180.0,
            AngleUnit::Arcsec => std::f64::consts::PI / (180.0 * 3600.0),
        }
    }
}

/// The fixes' σ's: one stated pair (`sky_arcsec`, `roll_arcsec`), or `columns` per fix
/// `[ra, dec, roll]` as in the solution channel (`sigma_ra` of ra itself, not × cos dec)
/// with their `unit`.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SigmaSpec {
    /// One σ on the sky (Dec and cross-Dec) for every fix, arcsec.
    pub sky_arcsec: Option<f64>,
    /// One σ in roll for every fix, arcsec.
    pub roll_arcsec: Option<f64>,
    /// σ columns per fix.
    pub columns: Option<[String; 3]>,
    /// The σ columns' unit.
    pub unit: Option<AngleUnit>,
}

/// The position: one stated position (`lat_deg`, `lon_deg`, `alt_m`: a ground site), or
/// a stream whose `columns` are the latitude, longitude (degrees) and altitude (m).
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GpsSpec {
    /// CSV: another file, relative to the source's directory.
    pub file: Option<String>,
    /// ROS 2: the topic.
    pub topic: Option<String>,
    /// The stream's own time (else the spec's).
    pub time: Option<TimeSpec>,
    /// The latitude, longitude and altitude columns.
    pub columns: Option<[String; 3]>,
    /// One stated latitude, degrees.
    pub lat_deg: Option<f64>,
    /// One stated longitude, degrees.
    pub lon_deg: Option<f64>,
    /// One stated altitude, m.
    pub alt_m: Option<f64>,
}
