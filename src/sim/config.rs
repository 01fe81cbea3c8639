//! The simulation's one configuration: every parameter, with defaults from the paper
//! (conventions §2–3), the named presets, and validation whose errors name the field.

use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::model::time::{SENSOR_RATE_HZ, Timestamp};
use crate::sim::coarse::CoarseConfig;
use crate::sim::gps::GpsTrackConfig;
use crate::sim::motion::{GroundConfig, MotionConfig, RasterConfig};
use crate::sim::noise::GyroNoiseConfig;
use crate::sim::readout::ReadoutConfig;
use crate::sim::star_camera::{CameraAlignmentConfig, StarCameraConfig};
use crate::validate::config_error;

/// The presets `--preset` accepts.
pub const PRESETS: &[&str] = &["white-noise", "full-noise", "ld-flight", "raster", "ground"];

/// The default preset.
pub const DEFAULT_PRESET: &str = "full-noise";

/// Everything a simulation needs.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// The preset this config started from (informational).
    pub preset: String,
    /// Flight start, ISO 8601 UTC (the LD flight reached float on 2012-12-29).
    pub start_utc: String,
    /// Length of the flight, seconds.
    pub duration_s: f64,
    /// Seed of every random stream.
    pub seed: u64,
    /// The parent (true) pointing in the horizontal frame.
    pub motion: MotionConfig,
    /// The GPS track (ignored by the `ground` motion, which stands still).
    pub gps: GpsTrackConfig,
    /// Gyro box A (near star camera 1).
    pub gyro_box_a: GyroBoxConfig,
    /// Gyro box B (near the secondary mirror).
    pub gyro_box_b: GyroBoxConfig,
    /// How many star cameras (0, 1 or 2).
    pub star_cameras: u32,
    /// The star cameras' model (shared by both).
    pub star_camera: StarCameraConfig,
    /// Camera 1's frame relative to camera 0's.
    pub camera_alignment: CameraAlignmentConfig,
    /// The coarse sensors.
    pub coarse: CoarseConfig,
    /// What is written and how often.
    pub output: OutputConfig,
}

/// One gyro box: its hidden geometry, gains, bias, noise and readout.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct GyroBoxConfig {
    /// Whether the box is simulated at all.
    pub enabled: bool,
    /// σ of each rotation angle r1, r2, r3 drawn N(0, σ), degrees (paper: 10°).
    pub rotation_sigma_deg: f64,
    /// Fixed rotation angles [r1, r2, r3], degrees, instead of drawn ones.
    pub rotation_deg: Option<[f64; 3]>,
    /// σ of each misalignment angle θ1, θ2, φ2 drawn N(0, σ), degrees (paper: 0.5°).
    pub misalignment_sigma_deg: f64,
    /// Fixed misalignment angles [θ1, θ2, φ2], degrees, instead of drawn ones.
    pub misalignment_deg: Option<[f64; 3]>,
    /// σ of each gain about 1 (paper: 7e-5). The `instrument` record gives gains of 1:
    /// the drawn part is what the team does not know.
    pub gain_sigma: f64,
    /// Constant bias per gyro drawn uniformly in ±this, arcsec/s (paper: 20″/s).
    pub bias_max_arcsec_s: f64,
    /// White and 1/f noise (eq. 2).
    pub noise: GyroNoiseConfig,
    /// The 1 kHz → box-car → 100.16 Hz readout.
    pub readout: ReadoutConfig,
    /// What the configured white level means once the readout filter is simulated.
    pub white_noise_level: WhiteNoiseLevel,
    /// The horizontal geomagnetic field, gauss (paper: ≤ 200 mG).
    pub magnetic_field_horizontal_gauss: f64,
    /// The vertical geomagnetic field, gauss (0 by default: the paper quotes the
    /// horizontal field only; a constant vertical field acts as a bias).
    pub magnetic_field_vertical_gauss: f64,
    /// Magnetic declination of the horizontal field, degrees east of true north.
    pub magnetic_declination_deg: f64,
    /// How well the team knows the readout lag: `instrument` records the true lag
    /// rounded to this, milliseconds (issue: "to 0.1 ms").
    pub lag_known_to_ms: f64,
    /// Telemetry gaps: no `/gyro/<box>` readings within each (the box keeps running,
    /// its noise and bias go on, only the readings are lost). Empty by default.
    pub gaps: Vec<GyroGapConfig>,
    /// What the `instrument` record states of the noise, as a factor on the truth: its
    /// white density and bias random walk are the simulated ones times this (1: the
    /// truth; 0.5: a record that understates the gyro noise by 2×, as EBEX's did).
    pub stated_noise_factor: f64,
    /// The box's readout clock runs this many seconds after the master clock: its
    /// readings are logged at t_k + offset (to the nanosecond), each the rate over
    /// [t_k + offset, t_k+1 + offset), read as if the master clock had started `offset`
    /// later; 0 ≤ offset < one sample period (1/100.16 Hz). 0 by default: the boxes are
    /// read together. The 1 kHz gyro samples are shared; the slow drift, magnetic
    /// pickup, constant bias and gaps still step with the master clock's t_k.
    pub clock_offset_s: f64,
}

/// A span of flight time with no readings from a gyro box.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct GyroGapConfig {
    /// Start, seconds after the flight's start.
    pub start_s: f64,
    /// Length, seconds: the samples with `start_s ≤ t − t0 < start_s + duration_s` are lost.
    pub duration_s: f64,
}

impl GyroGapConfig {
    /// Whether flight time `t_s` (seconds after the start) falls in the gap.
    pub fn contains(&self, t_s: f64) -> bool {
        t_s >= self.start_s && t_s < self.start_s + self.duration_s
    }
}

impl Default for GyroBoxConfig {
    fn default() -> Self {
        GyroBoxConfig {
            enabled: true,
            rotation_sigma_deg: 10.0,
            rotation_deg: None,
            misalignment_sigma_deg: 0.5,
            misalignment_deg: None,
            gain_sigma: 7e-5,
            bias_max_arcsec_s: 20.0,
            noise: GyroNoiseConfig {
                magnetic_enabled: true,
                ..GyroNoiseConfig::default()
            },
            readout: ReadoutConfig::default(),
            white_noise_level: WhiteNoiseLevel::Spectrum,
            magnetic_field_horizontal_gauss: 0.2,
            magnetic_field_vertical_gauss: 0.0,
            magnetic_declination_deg: 150.0,
            lag_known_to_ms: 0.1,
            gaps: Vec::new(),
            stated_noise_factor: 1.0,
            clock_offset_s: 0.0,
        }
    }
}

impl GyroBoxConfig {
    /// The paper's white-noise reference box: identity geometry, unit gains, no bias,
    /// no 1/f, no readout filter (so no lag), no magnetic pickup.
    pub fn white_noise_only() -> Self {
        let noise = GyroNoiseConfig {
            power_law_enabled: false,
            magnetic_enabled: false,
            ..GyroNoiseConfig::default()
        };
        let readout = ReadoutConfig {
            enabled: false,
            ..ReadoutConfig::default()
        };
        GyroBoxConfig {
            rotation_sigma_deg: 0.0,
            misalignment_sigma_deg: 0.0,
            gain_sigma: 0.0,
            bias_max_arcsec_s: 0.0,
            noise,
            readout,
            ..GyroBoxConfig::default()
        }
    }

    /// Whether the box carries any bias (constant, 1/f or magnetic).
    pub fn has_bias(&self) -> bool {
        self.bias_max_arcsec_s > 0.0
            || self.noise.power_law_enabled
            || (self.noise.magnetic_enabled
                && self.noise.magnetic_sensitivity_arcsec_s_per_gauss > 0.0
                && (self.magnetic_field_horizontal_gauss != 0.0
                    || self.magnetic_field_vertical_gauss != 0.0))
    }

    fn validate(&self, prefix: &str) -> Result<()> {
        let non_negative = [
            ("rotation_sigma_deg", self.rotation_sigma_deg),
            ("misalignment_sigma_deg", self.misalignment_sigma_deg),
            ("gain_sigma", self.gain_sigma),
            ("bias_max_arcsec_s", self.bias_max_arcsec_s),
            ("lag_known_to_ms", self.lag_known_to_ms),
        ];
        if !(self.stated_noise_factor.is_finite() && self.stated_noise_factor > 0.0) {
            return Err(config_error(
                format!("{prefix}.stated_noise_factor"),
                format!(
                    "must be a finite number > 0, not {}",
                    self.stated_noise_factor
                ),
            ));
        }
        for (name, value) in non_negative {
            if !(value.is_finite() && value >= 0.0) {
                return Err(config_error(
                    format!("{prefix}.{name}"),
                    format!("must be a finite number ≥ 0, not {value}"),
                ));
            }
        }
        for (name, value) in [
            (
                "magnetic_field_horizontal_gauss",
                self.magnetic_field_horizontal_gauss,
            ),
            (
                "magnetic_field_vertical_gauss",
                self.magnetic_field_vertical_gauss,
            ),
            ("magnetic_declination_deg", self.magnetic_declination_deg),
        ] {
            if !value.is_finite() {
                return Err(config_error(format!("{prefix}.{name}"), "must be finite"));
            }
        }
        for (name, values) in [
            ("rotation_deg", self.rotation_deg),
            ("misalignment_deg", self.misalignment_deg),
        ] {
            if let Some(values) = values
                && values.iter().any(|v| !v.is_finite())
            {
                return Err(config_error(format!("{prefix}.{name}"), "must be finite"));
            }
        }
        if let Some(m) = self.misalignment_deg
            && m.iter().any(|v| v.abs() >= 45.0)
        {
            return Err(config_error(
                format!("{prefix}.misalignment_deg"),
                "misalignments are small angles: each must be under 45°",
            ));
        }
        for (i, gap) in self.gaps.iter().enumerate() {
            if !(gap.start_s.is_finite() && gap.start_s >= 0.0) {
                return Err(config_error(
                    format!("{prefix}.gaps[{i}].start_s"),
                    format!(
                        "must be a finite number of seconds ≥ 0, not {}",
                        gap.start_s
                    ),
                ));
            }
            if !(gap.duration_s.is_finite() && gap.duration_s > 0.0) {
                return Err(config_error(
                    format!("{prefix}.gaps[{i}].duration_s"),
                    format!(
                        "must be a positive number of seconds, not {}",
                        gap.duration_s
                    ),
                ));
            }
        }
        let period_s = 1.0 / SENSOR_RATE_HZ;
        if !(self.clock_offset_s.is_finite() && (0.0..period_s).contains(&self.clock_offset_s)) {
            return Err(config_error(
                format!("{prefix}.clock_offset_s"),
                format!(
                    "must be a finite number of seconds in [0, {period_s}) (under one sample \
                     at {SENSOR_RATE_HZ} Hz), not {}",
                    self.clock_offset_s
                ),
            ));
        }
        self.noise.validate(&format!("{prefix}.noise"))?;
        self.readout.validate(&format!("{prefix}.readout"))?;
        Ok(())
    }

    /// [`clock_offset_s`](Self::clock_offset_s) in nanoseconds: rounded to the nearest,
    /// and never past the master clock's shorter step (⌊1e9/100.16 Hz⌋ ns), so that a
    /// box's read time t_k + offset never passes t_k+1.
    pub fn clock_offset_ns(&self) -> u64 {
        let shortest_step_ns = (1e9 / SENSOR_RATE_HZ).floor() as u64;
        // `as` saturates: a negative or NaN offset (refused by validation) gives 0.
        ((self.clock_offset_s * 1e9).round() as u64).min(shortest_step_ns)
    }

    /// Whether the box's reading at flight time `t_s` is lost in a gap.
    pub fn in_gap(&self, t_s: f64) -> bool {
        self.gaps.iter().any(|g| g.contains(t_s))
    }
}

/// What the white level `noise.white_noise_arcsec_s` (40″/s) means when the 1 kHz
/// readout is simulated. The box-car's output samples overlap, so "40″/s per sample"
/// and "an angle random walk of 4.0″/√s" cannot both hold after it.
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WhiteNoiseLevel {
    /// The level of eq. 2's spectrum, n = 2σ²/100.16 Hz, as the paper measured it (the
    /// Allan deviation's −1/2 slope at one sample): the angle random walk is 4.0″/√s,
    /// appendix A holds, and the raw per-sample spread after the box-car is ~21″/s.
    #[default]
    Spectrum,
    /// 40″/s raw per output sample after the box-car: the 1 kHz noise is scaled up by
    /// the filter's noise gain and the angle random walk becomes ~7.5″/√s.
    OutputSample,
}

/// What is written, how often, how compressed.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct OutputConfig {
    /// `/tf` every this many gyro samples.
    pub tf_every_samples: u64,
    /// `/truth/horizontal` every this many gyro samples.
    pub horizontal_every_samples: u64,
    /// `/truth/gyro_bias/*` every this many gyro samples (1: every sample). The bias
    /// is a point sample of the true bias at that reading, not an average.
    pub truth_bias_every_samples: u64,
    /// `/gps` and `/gps/fix` rate, Hz.
    pub gps_rate_hz: f64,
    /// zstd level of the chunks (3 fast; 19 for fixtures).
    pub zstd_level: u32,
}

impl OutputConfig {
    /// Every truth channel (`/truth/gyro_bias/*`, `/truth/horizontal`, `/tf`) at every
    /// gyro sample (`simulate --full-truth`).
    pub fn full_truth(&mut self) {
        self.truth_bias_every_samples = 1;
        self.horizontal_every_samples = 1;
        self.tf_every_samples = 1;
    }
}

impl Default for OutputConfig {
    fn default() -> Self {
        OutputConfig {
            tf_every_samples: 10,
            horizontal_every_samples: 10,
            // About 1 Hz: two full-rate bias channels were 40 % of a flight log's bytes,
            // and what reads them (fig. 7's 200 s mean) needs no more.
            truth_bias_every_samples: 100,
            gps_rate_hz: 1.0,
            zstd_level: 3,
        }
    }
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            preset: DEFAULT_PRESET.to_string(),
            start_utc: "2012-12-29T18:00:00Z".to_string(),
            duration_s: 7200.0,
            seed: 1,
            motion: MotionConfig::default(),
            gps: GpsTrackConfig::default(),
            gyro_box_a: GyroBoxConfig::default(),
            gyro_box_b: GyroBoxConfig::default(),
            star_cameras: 2,
            star_camera: StarCameraConfig::default(),
            camera_alignment: CameraAlignmentConfig::default(),
            coarse: CoarseConfig::default(),
            output: OutputConfig::default(),
        }
    }
}

impl SimConfig {
    /// The config of a named preset.
    pub fn preset(name: &str) -> Result<Self> {
        let mut config = SimConfig {
            preset: name.to_string(),
            ..SimConfig::default()
        };
        match name {
            "full-noise" | "ld-flight" => {}
            "white-noise" => {
                config.gyro_box_a = GyroBoxConfig::white_noise_only();
                config.gyro_box_b = GyroBoxConfig::white_noise_only();
                // The reference case: every solution with the paper's 1.5″ / 48″.
                config.star_camera.sigma_spread = 0.0;
            }
            "raster" => config.motion = MotionConfig::Raster(RasterConfig::default()),
            "ground" => {
                config.motion = MotionConfig::Ground(GroundConfig::default());
                config.duration_s = 86_400.0;
                // Daylight on the ground: the paper measured the gyros alone (fig. 3).
                config.star_cameras = 0;
            }
            other => {
                return Err(config_error(
                    "preset",
                    format!(
                        "unknown preset `{other}`; choose one of {}",
                        PRESETS.join(", ")
                    ),
                ));
            }
        }
        Ok(config)
    }

    /// The flight's start time.
    pub fn start(&self) -> Result<Timestamp> {
        Timestamp::parse_utc(&self.start_utc).ok_or_else(|| {
            config_error(
                "start_utc",
                format!(
                    "`{}` is not an ISO 8601 UTC time like 2012-12-29T18:00:00Z",
                    self.start_utc
                ),
            )
        })
    }

    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<()> {
        self.start()?;
        if !(self.duration_s.is_finite() && self.duration_s > 0.0) {
            return Err(config_error(
                "duration_s",
                "must be a positive number of seconds",
            ));
        }
        if self.duration_s > 60.0 * 86_400.0 {
            return Err(config_error("duration_s", "longer than 60 days"));
        }
        if self.star_cameras > 2 {
            return Err(config_error("star_cameras", "0, 1 or 2"));
        }
        self.motion.validate()?;
        self.gps.validate()?;
        self.gyro_box_a.validate("gyro_box_a")?;
        self.gyro_box_b.validate("gyro_box_b")?;
        for (name, b) in [
            ("gyro_box_a", &self.gyro_box_a),
            ("gyro_box_b", &self.gyro_box_b),
        ] {
            if let Some((i, g)) = b
                .gaps
                .iter()
                .enumerate()
                .find(|(_, g)| g.start_s >= self.duration_s)
            {
                return Err(config_error(
                    format!("{name}.gaps[{i}].start_s"),
                    format!(
                        "starts at {} s, after the flight's end ({} s)",
                        g.start_s, self.duration_s
                    ),
                ));
            }
        }
        self.star_camera.validate("star_camera")?;
        self.camera_alignment.validate("camera_alignment")?;
        self.coarse.validate("coarse")?;
        let o = &self.output;
        for (name, value) in [
            ("tf_every_samples", o.tf_every_samples),
            ("horizontal_every_samples", o.horizontal_every_samples),
            ("truth_bias_every_samples", o.truth_bias_every_samples),
        ] {
            if value == 0 {
                return Err(config_error(format!("output.{name}"), "must be ≥ 1"));
            }
        }
        if !(o.gps_rate_hz.is_finite() && o.gps_rate_hz > 0.0 && o.gps_rate_hz <= 100.0) {
            return Err(config_error("output.gps_rate_hz", "must be in (0, 100] Hz"));
        }
        if !(1..=22).contains(&o.zstd_level) {
            return Err(config_error("output.zstd_level", "zstd levels are 1 to 22"));
        }
        Ok(())
    }
}

/// Parses a duration: plain seconds, or with a unit `s`, `m`, `h`, `d` (`2h`, `11d`, `90m`).
pub fn parse_duration_s(text: &str) -> std::result::Result<f64, String> {
    let text = text.trim();
    let (number, scale) = match text.char_indices().last() {
        Some((i, 's')) => (&text[..i], 1.0),
        Some((i, 'm')) => (&text[..i], 60.0),
        Some((i, 'h')) => (&text[..i], 3600.0),
        Some((i, 'd')) => (&text[..i], 86_400.0),
        _ => (text, 1.0),
    };
    let value: f64 = number
        .trim()
        .parse()
        .map_err(|_| format!("`{text}` is not a duration (seconds, or e.g. 90m, 2h, 11d)"))?;
    if !(value.is_finite() && value > 0.0) {
        return Err(format!("`{text}`: a duration must be positive"));
    }
    Ok(value * scale)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_preset_validates_and_round_trips_through_json() {
        for name in PRESETS {
            let config = SimConfig::preset(name).expect("preset");
            config.validate().expect("valid");
            let text = serde_json::to_string_pretty(&config).expect("json");
            let back: SimConfig = serde_json::from_str(&text).expect("parse");
            assert!(back == config, "{name} does not round-trip");
        }
        assert!(SimConfig::preset("nope").is_err());
    }

    #[test]
    fn bad_fields_are_named() {
        let mut config = SimConfig::preset("full-noise").expect("preset");
        config.gyro_box_b.gain_sigma = -1.0;
        let err = config.validate().expect_err("negative σ").to_string();
        assert!(err.contains("gyro_box_b.gain_sigma"), "{err}");
        let unknown = serde_json::from_str::<SimConfig>(r#"{"duraton_s": 5}"#)
            .expect_err("typo")
            .to_string();
        assert!(unknown.contains("duraton_s"), "{unknown}");
        config = SimConfig::preset("full-noise").expect("preset");
        config.start_utc = "yesterday".into();
        assert!(
            config
                .validate()
                .expect_err("bad time")
                .to_string()
                .contains("start_utc")
        );
    }

    #[test]
    fn gyro_gaps_parse_validate_and_name_the_bad_field() {
        let mut config = SimConfig::preset("full-noise").expect("preset");
        config.duration_s = 600.0;
        config.gyro_box_a.gaps = vec![GyroGapConfig {
            start_s: 100.0,
            duration_s: 20.0,
        }];
        config.validate().expect("valid gap");
        assert!(config.gyro_box_a.in_gap(100.0) && config.gyro_box_a.in_gap(119.99));
        assert!(!config.gyro_box_a.in_gap(99.99) && !config.gyro_box_a.in_gap(120.0));
        assert!(!config.gyro_box_b.in_gap(110.0));
        let cases = [
            (-1.0, 5.0, "gyro_box_a.gaps[0].start_s"),
            (10.0, 0.0, "gyro_box_a.gaps[0].duration_s"),
            (10.0, f64::NAN, "gyro_box_a.gaps[0].duration_s"),
            (700.0, 5.0, "gyro_box_a.gaps[0].start_s"),
        ];
        for (start_s, duration_s, field) in cases {
            let mut bad = config.clone();
            bad.gyro_box_a.gaps[0] = GyroGapConfig {
                start_s,
                duration_s,
            };
            let err = bad.validate().expect_err(field).to_string();
            assert!(err.contains(field), "{field}: {err}");
        }
        let parsed: GyroBoxConfig =
            serde_json::from_str(r#"{"gaps": [{"start_s": 5, "duration_s": 2}]}"#).expect("json");
        assert_eq!(parsed.gaps.len(), 1);
        let typo = serde_json::from_str::<GyroBoxConfig>(r#"{"gaps": [{"start": 5}]}"#)
            .expect_err("typo")
            .to_string();
        assert!(typo.contains("start"), "{typo}");
    }

    #[test]
    fn clock_offsets_outside_one_sample_are_named() {
        let config = SimConfig::preset("full-noise").expect("preset");
        assert!(config.gyro_box_b.clock_offset_s == 0.0, "0 by default");
        for offset_s in [-1e-3, f64::NAN, 0.02, f64::INFINITY, 1.0 / SENSOR_RATE_HZ] {
            let mut bad = config.clone();
            bad.gyro_box_b.clock_offset_s = offset_s;
            let err = bad.validate().expect_err("offset refused").to_string();
            assert!(
                err.contains("gyro_box_b.clock_offset_s"),
                "{offset_s}: {err}"
            );
        }
        for offset_s in [0.0, 4e-3, 0.0099] {
            let mut good = config.clone();
            good.gyro_box_b.clock_offset_s = offset_s;
            good.validate().expect("an offset under one sample");
        }
        let parsed: GyroBoxConfig =
            serde_json::from_str(r#"{"clock_offset_s": 0.004}"#).expect("json");
        assert_eq!(parsed.clock_offset_ns(), 4_000_000);
        // Just under the period: clamped to the shorter master step, 9 984 025 ns.
        let last = GyroBoxConfig {
            clock_offset_s: 0.009_984_025_55,
            ..GyroBoxConfig::default()
        };
        assert_eq!(last.clock_offset_ns(), 9_984_025);
    }

    #[test]
    fn durations_parse_with_units() {
        let cases = [
            ("300", 300.0),
            ("2h", 7200.0),
            ("11d", 950_400.0),
            ("90m", 5400.0),
            ("1.5s", 1.5),
        ];
        for (text, want) in cases {
            let got = parse_duration_s(text).expect("parses");
            assert!((got - want).abs() < 1e-9, "{text}: {got}");
        }
        assert!(parse_duration_s("-1h").is_err() && parse_duration_s("soon").is_err());
    }
}
