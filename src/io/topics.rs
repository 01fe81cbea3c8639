//! The channel catalogue's topic names. `docs/channels.md` is the reference; these
//! constants follow it (a test checks that every topic here is listed there).

use crate::model::sensor::CoarseSensorKind;

/// True attitude of the star-camera frame at every gyro sample (simulations only).
pub const TRUTH_ATTITUDE: &str = "/truth/attitude";
/// The true attitude at times asked for (`simulate --truth-at`), e.g. a detector's.
pub const TRUTH_ATTITUDE_AT_TIMES: &str = "/truth/attitude_at_times";
/// True pointing in the observer's horizontal frame (simulations only).
pub const TRUTH_HORIZONTAL: &str = "/truth/horizontal";
/// True gyro bias of box A at every gyro sample (simulations only).
pub const TRUTH_GYRO_BIAS_A: &str = "/truth/gyro_bias/A";
/// True gyro bias of box B at every gyro sample (simulations only).
pub const TRUTH_GYRO_BIAS_B: &str = "/truth/gyro_bias/B";
/// Gondola position.
pub const GPS: &str = "/gps";
/// Gondola position as `foxglove.LocationFix`, for Foxglove's Map panel.
pub const GPS_FIX: &str = "/gps/fix";
/// Gyro box A rates as read out.
pub const GYRO_A: &str = "/gyro/A";
/// Gyro box B rates as read out.
pub const GYRO_B: &str = "/gyro/B";
/// The averaged (forward + backward) reconstruction at every gyro sample.
pub const RECONSTRUCTION_ATTITUDE: &str = "/reconstruction/attitude";
/// The forward pass.
pub const RECONSTRUCTION_FORWARD: &str = "/reconstruction/forward";
/// The backward pass.
pub const RECONSTRUCTION_BACKWARD: &str = "/reconstruction/backward";
/// One message per star-camera solution the filter considered.
pub const RECONSTRUCTION_RESIDUALS: &str = "/reconstruction/residuals";
/// The filter's gyro-bias estimates.
pub const RECONSTRUCTION_GYRO_BIAS: &str = "/reconstruction/gyro_bias";
/// Attitude as `foxglove.FrameTransform`, for Foxglove's 3D panel.
pub const TF: &str = "/tf";
/// Magnetometer azimuth.
pub const COARSE_MAGNETOMETER: &str = "/coarse/magnetometer";
/// Sun-sensor azimuth.
pub const COARSE_SUN_SENSOR: &str = "/coarse/sun_sensor";
/// Clinometer elevation.
pub const COARSE_CLINOMETER: &str = "/coarse/clinometer";
/// Differential-GPS azimuth and elevation.
pub const COARSE_DGPS: &str = "/coarse/dgps";
/// Elevation encoder.
pub const COARSE_ELEVATION_ENCODER: &str = "/coarse/elevation_encoder";

/// A coarse sensor's topic, `/coarse/<name>`.
pub fn coarse(kind: CoarseSensorKind) -> &'static str {
    match kind {
        CoarseSensorKind::Magnetometer => COARSE_MAGNETOMETER,
        CoarseSensorKind::SunSensor => COARSE_SUN_SENSOR,
        CoarseSensorKind::Clinometer => COARSE_CLINOMETER,
        CoarseSensorKind::Dgps => COARSE_DGPS,
        CoarseSensorKind::ElevationEncoder => COARSE_ELEVATION_ENCODER,
    }
}

/// The gyro topic of a box (`'A'` or `'B'`).
pub fn gyro(gyro_box: GyroBoxId) -> &'static str {
    match gyro_box {
        GyroBoxId::A => GYRO_A,
        GyroBoxId::B => GYRO_B,
    }
}

/// The true-bias topic of a box.
pub fn truth_gyro_bias(gyro_box: GyroBoxId) -> &'static str {
    match gyro_box {
        GyroBoxId::A => TRUTH_GYRO_BIAS_A,
        GyroBoxId::B => TRUTH_GYRO_BIAS_B,
    }
}

/// The trigger topic of star camera `camera`.
pub fn star_camera_trigger(camera: u32) -> String {
    format!("/star_camera/{camera}/trigger")
}

/// The solution topic of star camera `camera`.
pub fn star_camera_solution(camera: u32) -> String {
    format!("/star_camera/{camera}/solution")
}

/// The two redundant gyro boxes.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum GyroBoxId {
    /// Box A, near star camera 1.
    A,
    /// Box B, near the secondary mirror.
    B,
}

impl GyroBoxId {
    /// The letter used in topics and metadata keys.
    pub fn letter(self) -> &'static str {
        match self {
            GyroBoxId::A => "A",
            GyroBoxId::B => "B",
        }
    }
}

impl std::fmt::Display for GyroBoxId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.letter())
    }
}

impl std::str::FromStr for GyroBoxId {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "A" | "a" => Ok(GyroBoxId::A),
            "B" | "b" => Ok(GyroBoxId::B),
            other => Err(format!("gyro box must be A or B, not `{other}`")),
        }
    }
}

/// Every fixed topic of the catalogue (star-camera topics for cameras 0 and 1 included).
pub fn catalogue() -> Vec<String> {
    let mut topics: Vec<String> = [
        TRUTH_ATTITUDE,
        TRUTH_ATTITUDE_AT_TIMES,
        TRUTH_HORIZONTAL,
        TRUTH_GYRO_BIAS_A,
        TRUTH_GYRO_BIAS_B,
        GPS,
        GPS_FIX,
        GYRO_A,
        GYRO_B,
        RECONSTRUCTION_ATTITUDE,
        RECONSTRUCTION_FORWARD,
        RECONSTRUCTION_BACKWARD,
        RECONSTRUCTION_RESIDUALS,
        RECONSTRUCTION_GYRO_BIAS,
        TF,
        COARSE_MAGNETOMETER,
        COARSE_SUN_SENSOR,
        COARSE_CLINOMETER,
        COARSE_DGPS,
        COARSE_ELEVATION_ENCODER,
    ]
    .iter()
    .map(|t| t.to_string())
    .collect();
    for camera in 0..2 {
        topics.push(star_camera_trigger(camera));
        topics.push(star_camera_solution(camera));
    }
    topics
}

/// Reconstructed minus parent at every sample of the selected throws (`evaluate -o`).
pub const EVALUATION_PARENT_DIFFERENCE: &str = "/evaluation/parent_difference";
/// One message per selected throw with its RMS by each method (`evaluate -o`).
pub const EVALUATION_THROWS: &str = "/evaluation/throws";

/// The topics `evaluate -o` writes.
pub fn evaluation_catalogue() -> Vec<String> {
    [EVALUATION_PARENT_DIFFERENCE, EVALUATION_THROWS]
        .iter()
        .map(|t| t.to_string())
        .collect()
}

/// The real-time estimate (`gyrostar realtime`) at every gyro sample.
pub const REALTIME_ATTITUDE: &str = "/realtime/attitude";

/// The topic of one real-time sensor stream, `/realtime/sensor/<name>`.
pub fn realtime_sensor(name: &str) -> String {
    format!("/realtime/sensor/{name}")
}

/// The topics `gyrostar realtime` writes (its sensor streams by name).
pub fn realtime_catalogue() -> Vec<String> {
    let mut topics = vec![REALTIME_ATTITUDE.to_string()];
    for name in [
        "magnetometer",
        "sun_sensor",
        "clinometer",
        "dgps",
        "elevation_encoder",
        "star_cameras",
    ] {
        topics.push(realtime_sensor(name));
    }
    topics
}
