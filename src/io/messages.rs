//! Wire types: exactly what goes into a message, one struct per schema in `schemas/`.
//! Domain types live in [`crate::model`]; conversions between the two reject what the
//! methods cannot use (NaN, negative σ) with an error naming the field.

use serde::{Deserialize, Serialize, de::DeserializeOwned};

use crate::io::schemas;
use crate::model::attitude::Attitude;
use crate::model::time::Timestamp;

/// A message type with its JSON Schema. Encoded as JSON.
pub trait WireMessage: Serialize + DeserializeOwned + Send {
    /// The schema's name (its `title`), e.g. `gyrostar.GyroRates`.
    const SCHEMA_NAME: &'static str;
    /// The JSON Schema text, embedded from `schemas/`.
    const SCHEMA_JSON: &'static str;

    /// Appends the message's JSON to `buffer` (serde's compact encoding; a type written
    /// at every gyro sample may spell it out by hand, byte for byte the same).
    fn encode_json(&self, buffer: &mut Vec<u8>) -> serde_json::Result<()> {
        serde_json::to_writer(buffer, self)
    }
}

macro_rules! wire {
    ($ty:ty, $name:literal) => {
        impl WireMessage for $ty {
            const SCHEMA_NAME: &'static str = $name;
            const SCHEMA_JSON: &'static str = schemas::schema_text($name);
        }
    };
}

/// Foxglove's time: `{sec, nsec}` (no u64 nanoseconds in JSON).
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct FoxgloveTime {
    pub sec: u32,
    pub nsec: u32,
}

impl From<Timestamp> for FoxgloveTime {
    fn from(t: Timestamp) -> Self {
        let (sec, nsec) = t.sec_nsec();
        FoxgloveTime { sec, nsec }
    }
}

impl From<FoxgloveTime> for Timestamp {
    fn from(t: FoxgloveTime) -> Self {
        Timestamp::from_secs_nanos(t.sec, t.nsec)
    }
}

/// `/truth/attitude`: the camera frame's attitude, Euler angles of conventions §1.
#[derive(Copy, Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct AttitudeMsg {
    pub ra_rad: f64,
    pub dec_rad: f64,
    pub roll_rad: f64,
}
wire!(AttitudeMsg, "gyrostar.Attitude");

/// `/reconstruction/{attitude,forward,backward}`: an attitude with the σ of each angle.
#[derive(Copy, Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct AttitudeEstimateMsg {
    pub ra_rad: f64,
    pub dec_rad: f64,
    pub roll_rad: f64,
    pub sigma_ra_rad: f64,
    pub sigma_dec_rad: f64,
    pub sigma_roll_rad: f64,
}
impl WireMessage for AttitudeEstimateMsg {
    const SCHEMA_NAME: &'static str = "gyrostar.AttitudeEstimate";
    const SCHEMA_JSON: &'static str = schemas::schema_text("gyrostar.AttitudeEstimate");

    /// Written at every gyro sample: the keys as literals, each number as serde_json
    /// writes an `f64` (shortest round-trip digits; `null` if not finite) — the same bytes
    /// as the derived encoding, without its per-field key escaping.
    fn encode_json(&self, buffer: &mut Vec<u8>) -> serde_json::Result<()> {
        let fields = [
            (&b"{\"ra_rad\":"[..], self.ra_rad),
            (b",\"dec_rad\":", self.dec_rad),
            (b",\"roll_rad\":", self.roll_rad),
            (b",\"sigma_ra_rad\":", self.sigma_ra_rad),
            (b",\"sigma_dec_rad\":", self.sigma_dec_rad),
            (b",\"sigma_roll_rad\":", self.sigma_roll_rad),
        ];
        for (key, value) in fields {
            buffer.extend_from_slice(key);
            serde_json::to_writer(&mut *buffer, &value)?;
        }
        buffer.push(b'}');
        Ok(())
    }
}

/// `/star_camera/N/solution`: log time mid-exposure, publish time when it arrived.
#[derive(Copy, Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StarCameraSolutionMsg {
    pub camera: u32,
    pub ra_rad: f64,
    pub dec_rad: f64,
    pub roll_rad: f64,
    /// σ of ra itself (not multiplied by cos dec).
    pub sigma_ra_rad: f64,
    pub sigma_dec_rad: f64,
    pub sigma_roll_rad: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub exposure_s: Option<f64>,
}
wire!(StarCameraSolutionMsg, "gyrostar.StarCameraSolution");

/// `/star_camera/N/trigger`: every image taken, solved or not.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StarCameraTriggerMsg {
    pub camera: u32,
    pub exposure_s: f64,
    pub solved: bool,
    pub reason: String,
}
wire!(StarCameraTriggerMsg, "gyrostar.StarCameraTrigger");

/// `/gyro/A`, `/gyro/B`: the three readings of a box over [t_k, t_k+1).
#[derive(Copy, Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GyroRatesMsg {
    pub rate_rad_s: [f64; 3],
}
wire!(GyroRatesMsg, "gyrostar.GyroRates");

/// `/truth/horizontal`: azimuth from north through east, elevation, roll.
#[derive(Copy, Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct HorizontalAttitudeMsg {
    pub az_rad: f64,
    pub el_rad: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub roll_rad: Option<f64>,
}
wire!(HorizontalAttitudeMsg, "gyrostar.HorizontalAttitude");

/// `/gps`: position in degrees and metres.
#[derive(Copy, Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GpsPositionMsg {
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub alt_m: f64,
}
wire!(GpsPositionMsg, "gyrostar.GpsPosition");

/// `/coarse/*`: a coarse sensor's azimuth and/or elevation.
#[derive(Copy, Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CoarseReadingMsg {
    pub az_rad: Option<f64>,
    pub el_rad: Option<f64>,
    pub valid: bool,
}
wire!(CoarseReadingMsg, "gyrostar.CoarseReading");

/// `/reconstruction/residuals`: one per star-camera solution the filter considered. The
/// `fwd_…` (`bwd_…`) fields are `None` where the forward (backward) pass started at it.
#[derive(Copy, Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ResidualMsg {
    pub camera: u32,
    pub dt_prev_s: Option<f64>,
    pub dt_next_s: Option<f64>,
    pub rejected: bool,
    pub fwd_ddec_rad: Option<f64>,
    pub fwd_dxdec_rad: Option<f64>,
    pub fwd_droll_rad: Option<f64>,
    pub fwd_sigma_ddec_rad: Option<f64>,
    pub fwd_sigma_dxdec_rad: Option<f64>,
    pub fwd_sigma_droll_rad: Option<f64>,
    pub bwd_ddec_rad: Option<f64>,
    pub bwd_dxdec_rad: Option<f64>,
    pub bwd_droll_rad: Option<f64>,
    pub bwd_sigma_ddec_rad: Option<f64>,
    pub bwd_sigma_dxdec_rad: Option<f64>,
    pub bwd_sigma_droll_rad: Option<f64>,
}
wire!(ResidualMsg, "gyrostar.Residual");

/// `/reconstruction/gyro_bias`: forward and backward bias with σ, gyro axes.
#[derive(Copy, Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GyroBiasMsg {
    pub forward_rad_s: [f64; 3],
    pub forward_sigma_rad_s: [f64; 3],
    pub backward_rad_s: [f64; 3],
    pub backward_sigma_rad_s: [f64; 3],
}
wire!(GyroBiasMsg, "gyrostar.GyroBias");

/// `/truth/gyro_bias/A`, `/truth/gyro_bias/B`: the full true bias (simulations only).
#[derive(Copy, Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GyroBiasTruthMsg {
    pub bias_rad_s: [f64; 3],
}
wire!(GyroBiasTruthMsg, "gyrostar.GyroBiasTruth");

/// `foxglove.Vector3`.
#[derive(Copy, Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FoxgloveVector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// `foxglove.Quaternion`.
#[derive(Copy, Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FoxgloveQuaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

impl Default for FoxgloveQuaternion {
    fn default() -> Self {
        FoxgloveQuaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

/// `/tf`: `foxglove.FrameTransform`, the attitude as a quaternion for the 3D panel.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FrameTransformMsg {
    pub timestamp: FoxgloveTime,
    pub parent_frame_id: String,
    pub child_frame_id: String,
    pub translation: FoxgloveVector3,
    pub rotation: FoxgloveQuaternion,
}
wire!(FrameTransformMsg, "foxglove.FrameTransform");

impl FrameTransformMsg {
    /// The attitude at `t` as frame `child` turned in the `equatorial` frame, with no
    /// translation (the quaternion of `equatorial_from_camera`).
    pub fn equatorial(t: Timestamp, child: &str, attitude: &Attitude) -> Self {
        let q = attitude.to_quaternion();
        FrameTransformMsg {
            timestamp: t.into(),
            parent_frame_id: "equatorial".into(),
            child_frame_id: child.into(),
            translation: FoxgloveVector3::default(),
            rotation: FoxgloveQuaternion {
                x: q.i,
                y: q.j,
                z: q.k,
                w: q.w,
            },
        }
    }
}

/// `/gps/fix`: `foxglove.LocationFix`, for the Map panel.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LocationFixMsg {
    pub timestamp: FoxgloveTime,
    pub frame_id: String,
    pub latitude: f64,
    pub longitude: f64,
    pub altitude: f64,
    pub position_covariance: [f64; 9],
    /// 0 unknown, 1 approximated, 2 diagonal known, 3 known.
    pub position_covariance_type: u8,
}
wire!(LocationFixMsg, "foxglove.LocationFix");

impl LocationFixMsg {
    /// The gondola's GPS position at `t`, with no covariance (type 0: unknown).
    pub fn gondola(t: Timestamp, lat_deg: f64, lon_deg: f64, alt_m: f64) -> Self {
        LocationFixMsg {
            timestamp: t.into(),
            frame_id: "gondola".into(),
            latitude: lat_deg,
            longitude: lon_deg,
            altitude: alt_m,
            position_covariance: [0.0; 9],
            position_covariance_type: 0,
        }
    }
}

/// `/evaluation/parent_difference`: reconstructed minus parent at a sample of a selected
/// throw, with the averaged solution's own σ's (written by `evaluate -o`).
#[derive(Copy, Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EvaluationDifferenceMsg {
    pub throw: u32,
    pub t_in_throw_s: f64,
    pub ddec_rad: f64,
    pub dxdec_rad: f64,
    pub sigma_dec_rad: f64,
    pub sigma_dxdec_rad: f64,
}
wire!(EvaluationDifferenceMsg, "gyrostar.EvaluationDifference");

/// `/evaluation/throws`: one selected throw, at the log time of the solution opening it
/// (written by `evaluate -o`). RMS's pool Dec and cross-Dec (eq. 3).
#[derive(Copy, Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EvaluationThrowMsg {
    pub throw: u32,
    pub end: FoxgloveTime,
    pub length_s: f64,
    pub samples: u64,
    pub parent_rms_rad: Option<f64>,
    pub parent_dec_rms_rad: Option<f64>,
    pub parent_dxdec_rms_rad: Option<f64>,
    pub ukf_rms_rad: f64,
    pub star_camera_rms_rad: Option<f64>,
    pub theory_rms_rad: Option<f64>,
}
wire!(EvaluationThrowMsg, "gyrostar.EvaluationThrow");
/// `/realtime/attitude`: the real-time estimate at a gyro sample (camera 0's boresight).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RealtimeAttitudeMsg {
    pub az_rad: f64,
    pub el_rad: f64,
    pub sigma_az_rad: f64,
    pub sigma_el_rad: f64,
    /// The horizontal roll held (0: image-up toward the zenith).
    pub horizontal_roll_rad: f64,
    /// Null until a position is known.
    pub ra_rad: Option<f64>,
    pub dec_rad: Option<f64>,
    /// σ of ra itself (not multiplied by cos dec).
    pub sigma_ra_rad: Option<f64>,
    pub sigma_dec_rad: Option<f64>,
    /// `none`, `assumed`, `ok` or `dead_reckoning`.
    pub gps: String,
    pub gps_age_s: f64,
    /// The sensors whose streams entered the average at this sample.
    pub sensors_used: Vec<String>,
}
wire!(RealtimeAttitudeMsg, "gyrostar.RealtimeAttitude");

/// `/realtime/sensor/<name>`: one sensor's attitude stream (reading − offset, carried on
/// with the gyros), with its offset to the star cameras.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RealtimeSensorMsg {
    pub sensor: String,
    pub az_rad: Option<f64>,
    pub sigma_az_rad: Option<f64>,
    pub offset_az_rad: Option<f64>,
    pub sigma_offset_az_rad: Option<f64>,
    pub el_rad: Option<f64>,
    pub sigma_el_rad: Option<f64>,
    pub offset_el_rad: Option<f64>,
    pub sigma_offset_el_rad: Option<f64>,
    pub working: bool,
    pub used: bool,
    pub reading_age_s: Option<f64>,
}
wire!(RealtimeSensorMsg, "gyrostar.RealtimeSensor");

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_hand_written_attitude_estimate_is_the_derived_encoding() {
        let values = [
            0.0,
            -0.0,
            1.0,
            std::f64::consts::PI,
            -1.234_567_890_123_456_7e-7,
            4.84813681109536e-6,
            1e300,
            5e-324,
            f64::NAN,
            f64::INFINITY,
        ];
        for k in 0..values.len() {
            let w = |i: usize| values[(k + i) % values.len()];
            let m = AttitudeEstimateMsg {
                ra_rad: w(0),
                dec_rad: w(1),
                roll_rad: w(2),
                sigma_ra_rad: w(3),
                sigma_dec_rad: w(4),
                sigma_roll_rad: w(5),
            };
            let mut hand = b"prefix".to_vec();
            m.encode_json(&mut hand).expect("encode");
            let mut derived = b"prefix".to_vec();
            serde_json::to_writer(&mut derived, &m).expect("encode");
            assert_eq!(
                String::from_utf8_lossy(&hand),
                String::from_utf8_lossy(&derived)
            );
        }
    }
}
