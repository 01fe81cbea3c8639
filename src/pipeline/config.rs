//! The reconstruction's configuration (`--config`, and what `calibrate` writes): the
//! filter's settings, overrides of the log's gyro-box description, camera alignments,
//! output rates and the calibration fit's settings; and its resolution, with the log's
//! `instrument` record, into the filter's gyro model.

use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;
use std::str::FromStr;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::calib::{CalibConfig, CalibrationReport, RelativeCalibrationReport};
use crate::error::{Error, Result};
use crate::filter::{BiasBank, BiasModel, FilterConfig, GyroModel};
use crate::io::config_file::ConfigText;
use crate::io::instrument::{BiasModelKind, GyroBoxDescription, Instrument};
use crate::io::metadata::{self, gyro_box_key};
use crate::io::topics::GyroBoxId;
use crate::model::gyro::{GyroBox, GyroGeometry, MisalignmentAngles, RotationAngles};
use crate::model::power_law::{Lorentzian, lorentzian_bank};
use crate::model::units::arcsec_to_rad;
use crate::pipeline::camera_alignment::CameraAlignmentReport;
use crate::sim::noise::CORNERS_PER_DECADE as SIM_CORNERS_PER_DECADE;

/// Which cameras' solutions to use: `0`, `1` or `both`.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum CameraChoice {
    Zero,
    One,
    Both,
}

impl CameraChoice {
    /// The camera numbers.
    pub fn cameras(self) -> &'static [u32] {
        match self {
            CameraChoice::Zero => &[0],
            CameraChoice::One => &[1],
            CameraChoice::Both => &[0, 1],
        }
    }
}

impl fmt::Display for CameraChoice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            CameraChoice::Zero => "0",
            CameraChoice::One => "1",
            CameraChoice::Both => "both",
        })
    }
}

impl FromStr for CameraChoice {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "0" => Ok(CameraChoice::Zero),
            "1" => Ok(CameraChoice::One),
            "both" => Ok(CameraChoice::Both),
            other => Err(format!("`{other}` is not a camera: 0, 1 or both")),
        }
    }
}

/// Which gyro boxes a reconstruction reads: one (`A`, `B`) or `both`, fused by their
/// noise into one virtual box ([`crate::filter::fusion`]).
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum GyroChoice {
    One(GyroBoxId),
    Both,
}

impl GyroChoice {
    /// The boxes, A first.
    pub fn boxes(self) -> &'static [GyroBoxId] {
        match self {
            GyroChoice::One(GyroBoxId::A) => &[GyroBoxId::A],
            GyroChoice::One(GyroBoxId::B) => &[GyroBoxId::B],
            GyroChoice::Both => &[GyroBoxId::A, GyroBoxId::B],
        }
    }

    /// The box whose sample times and lag the reconstruction keeps (A for both).
    pub fn reference(self) -> GyroBoxId {
        self.boxes()[0]
    }
}

impl From<GyroBoxId> for GyroChoice {
    fn from(id: GyroBoxId) -> Self {
        GyroChoice::One(id)
    }
}

impl fmt::Display for GyroChoice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            GyroChoice::One(id) => write!(f, "{id}"),
            GyroChoice::Both => f.write_str("both"),
        }
    }
}

impl FromStr for GyroChoice {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "both" => Ok(GyroChoice::Both),
            other => other
                .parse::<GyroBoxId>()
                .map(GyroChoice::One)
                .map_err(|_| format!("`{other}` is not a gyro box choice: A, B or both")),
        }
    }
}

/// What a calibration may fit beside the six angles.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum FitExtra {
    /// The three gains.
    Gains,
    /// The readout lag.
    Lag,
    /// The filter's noise model: white density, bias process, solutions' σ scale.
    Noise,
    /// Camera 1's alignment to camera 0.
    CameraAlignment,
}

impl FromStr for FitExtra {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "gains" => Ok(FitExtra::Gains),
            "lag" => Ok(FitExtra::Lag),
            "noise" => Ok(FitExtra::Noise),
            "camera-alignment" => Ok(FitExtra::CameraAlignment),
            other => Err(format!(
                "`{other}` cannot be fitted: gains, lag, noise or camera-alignment"
            )),
        }
    }
}

/// What gets written and how often.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReconstructOutput {
    /// Forward, backward and bias streams every this many seconds (0: every sample).
    pub pass_interval_s: f64,
    /// `/tf` every this many seconds.
    pub tf_interval_s: f64,
    /// zstd level. 1 by default: on reconstructions it is both faster and smaller than 3
    /// (6 h full-noise flight: 195.8 MB instead of 222.4 MB, and 1.6 s less CPU).
    pub zstd_level: u32,
}

impl Default for ReconstructOutput {
    fn default() -> Self {
        ReconstructOutput {
            pass_interval_s: 1.0,
            tf_interval_s: 0.1,
            zstd_level: 1,
        }
    }
}

/// The reconstruction's configuration.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReconstructConfig {
    /// The filter's settings.
    pub filter: FilterConfig,
    /// Overrides for the chosen box, keyed `A` or `B`.
    pub gyro_box: BTreeMap<String, GyroBoxDescription>,
    /// Camera N's frame relative to camera 0 ([r1, r2, r3], rad), over `instrument`.
    pub camera_alignment_rad: BTreeMap<u32, [f64; 3]>,
    /// Output rates.
    pub output: ReconstructOutput,
    /// Settings of the calibration fit (`calibrate`, `reconstruct --calibrate`).
    pub calibrate: CalibConfig,
    /// What a calibration found (written by `calibrate` beside the `gyro_box` overrides
    /// it fitted). Informational: the overrides are what the reconstruction uses; the
    /// report is copied into the output's `calibration` metadata record.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub calibration: Option<CalibrationReport>,
    /// What the relative fit of box B against box A found (`calibrate --gyro-box both`,
    /// beside the `gyro_box.B` overrides it fitted). Informational, as `calibration`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub relative_calibration: Option<RelativeCalibrationReport>,
    /// What the fit of camera 1's alignment found (`--fit camera-alignment`, beside the
    /// `camera_alignment_rad."1"` it fitted). Informational, as `calibration`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub camera_alignment_calibration: Option<CameraAlignmentReport>,
}

impl ReconstructConfig {
    /// Reads a config file; a syntax error, a wrong type or an unknown field is an error
    /// naming the file, line, column and field.
    pub fn from_file(path: &Path) -> Result<Self> {
        ConfigText::read(path)?.decode()
    }

    /// The config with `fit` added to the calibration's fitted quantities.
    pub fn with_fit(&self, fit: &[FitExtra]) -> ReconstructConfig {
        let mut out = self.clone();
        out.calibrate.fit_gains |= fit.contains(&FitExtra::Gains);
        out.calibrate.fit_readout_lag |= fit.contains(&FitExtra::Lag);
        out.calibrate.fit_noise |= fit.contains(&FitExtra::Noise);
        out.calibrate.fit_camera_alignment |= fit.contains(&FitExtra::CameraAlignment);
        out
    }
}

/// The resolved model of the box: what the filter ran with, for the record.
#[derive(Clone, Debug, PartialEq)]
pub struct ResolvedBox {
    pub gyro_box: GyroBoxId,
    pub geometry: GyroGeometry,
    pub gains: [f64; 3],
    pub readout_lag_s: f64,
    /// The white-noise density `d`, rad/s/√Hz (`gyro_box.X.white_noise_rad_s_per_sqrt_hz`).
    pub white_noise_rad_s_per_sqrt_hz: f64,
    /// The bias model by name, with the power law's parameters when it is one.
    pub bias_kind: BiasModelKind,
    pub bias_f_knee_hz: Option<f64>,
    pub bias_alpha: Option<f64>,
    pub bias_model: BiasModel,
}

/// The simulator's own bias bank of box `gyro_box`, from a `truth` record's
/// `gyro_box.X.noise_*` keys (an oracle for simulated flights: the filter given the
/// process the gyros really had). Errors name the record's path and key.
pub fn simulated_bank(
    path: &Path,
    truth: &metadata::Record,
    gyro_box: GyroBoxId,
) -> Result<BiasModel> {
    let reader = metadata::RecordReader {
        path,
        name: metadata::TRUTH,
        record: truth,
    };
    let key = |q: &str| gyro_box_key(gyro_box, q);
    let need = |q: &str| -> Result<f64> {
        reader.f64(&key(q))?.ok_or_else(|| Error::Metadata {
            path: path.to_path_buf(),
            record: metadata::TRUTH.into(),
            key: key(q),
            reason: "the simulated_bank bias model needs it (a flight simulated with the power-law bias)".into(),
        })
    };
    let psd = need("noise_power_law_psd_rad2_s2_hz")?;
    let f_knee_hz = need("noise_f_knee_hz")?;
    let f_min_hz = need("noise_f_min_hz")?;
    let f_top_hz = need("noise_f_top_hz")?;
    let alpha: [f64; 3] = reader
        .array(&key("noise_alpha"))?
        .ok_or_else(|| Error::Metadata {
            path: path.to_path_buf(),
            record: metadata::TRUTH.into(),
            key: key("noise_alpha"),
            reason: "the simulated_bank bias model needs it".into(),
        })?;
    let per_gyro = alpha.map(|a| {
        lorentzian_bank(
            psd,
            f_knee_hz,
            a,
            f_min_hz,
            f_top_hz,
            SIM_CORNERS_PER_DECADE,
        )
    });
    let members: Vec<[Lorentzian; 3]> = (0..per_gyro[0].len())
        .map(|k| [per_gyro[0][k], per_gyro[1][k], per_gyro[2][k]])
        .collect();
    BiasBank::new([0.0; 3], &members)
        .map(BiasModel::Bank)
        .map_err(|reason| Error::Metadata {
            path: path.to_path_buf(),
            record: metadata::TRUTH.into(),
            key: key("noise_f_min_hz"),
            reason,
        })
}

/// [`resolve_box`] for a flight: the `simulated_bank` bias model is built from its
/// `truth` record.
pub fn resolve_box_in(
    flight: &crate::pipeline::flight::Flight,
    config: &ReconstructConfig,
    gyro_box: GyroBoxId,
) -> Result<(ResolvedBox, GyroModel)> {
    resolve_box_with(flight.path(), flight.instrument(), config, gyro_box, || {
        let truth = flight
                .log()
                .metadata(metadata::TRUTH)?
                .ok_or_else(|| Error::Metadata {
                    path: flight.path().to_path_buf(),
                    record: metadata::TRUTH.into(),
                    key: gyro_box_key(gyro_box, "noise_alpha"),
                    reason: "the simulated_bank bias model needs the flight's truth record (a simulated flight)".into(),
                })?;
        simulated_bank(flight.path(), &truth, gyro_box)
    })
}

/// Combines `instrument` and the config into the filter's gyro model. The
/// `simulated_bank` bias model needs the flight's `truth` record: it is refused here
/// (naming the field), and built by [`resolve_box_in`].
pub fn resolve_box(
    path: &Path,
    instrument: &Instrument,
    config: &ReconstructConfig,
    gyro_box: GyroBoxId,
) -> Result<(ResolvedBox, GyroModel)> {
    resolve_box_with(path, instrument, config, gyro_box, || {
        Err(Error::Config {
            field: format!("gyro_box.{gyro_box}.bias_model"),
            reason: "simulated_bank is built from a flight's truth record (resolve the box with resolve_box_in)".into(),
        })
    })
}

/// [`resolve_box`] with the `simulated_bank` bias model from `simulated`.
fn resolve_box_with(
    path: &Path,
    instrument: &Instrument,
    config: &ReconstructConfig,
    gyro_box: GyroBoxId,
    simulated: impl FnOnce() -> Result<BiasModel>,
) -> Result<(ResolvedBox, GyroModel)> {
    let known = instrument.boxes.get(&gyro_box).cloned().unwrap_or_default();
    let over = config
        .gyro_box
        .get(gyro_box.letter())
        .cloned()
        .unwrap_or_default();
    over.validate(&format!("gyro_box.{gyro_box}"))?;
    let missing = |key: &str| Error::Metadata {
        path: path.to_path_buf(),
        record: metadata::INSTRUMENT.into(),
        key: gyro_box_key(gyro_box, key),
        reason: "needed and not in the log; give it in --config under gyro_box".into(),
    };
    // Every value falls back to the log's description: the orientation angles too (an
    // importer writes the IMU's mount, which may be 90° or 180°, into `instrument`;
    // zero when neither gives them, until a calibration fits them).
    let both = known.overridden_by(&over);
    let gains = both.gains.unwrap_or([1.0; 3]);
    let readout_lag_s = both.readout_lag_s.ok_or_else(|| missing("readout_lag_s"))?;
    // The density, or the old per-sample key at 100.16 Hz; both, disagreeing, is an
    // error naming the two (the log's own pair was checked when it was read).
    let prefix = format!("gyro_box.{gyro_box}");
    let white_noise_rad_s_per_sqrt_hz = both
        .white_noise_density(&prefix)
        .map_err(|reason| Error::Config {
            field: format!("{prefix}.white_noise_rad_s_per_sqrt_hz"),
            reason,
        })?
        .ok_or_else(|| missing("white_noise_rad_s_per_sqrt_hz"))?;
    let bias_kind = both.bias_model.unwrap_or(BiasModelKind::RandomWalk);
    let bias_model = match bias_kind {
        BiasModelKind::None => BiasModel::None,
        BiasModelKind::RandomWalk => BiasModel::RandomWalk {
            sigma_rad_s_per_sqrt_s: both
                .bias_random_walk_rad_s_per_sqrt_s
                // The paper's bias is stable over ~200 s (fig. 3): a random walk of
                // 0.13″/s/√s, the one that meets eq. 2 at f_knee for 40″/s.
                .unwrap_or(arcsec_to_rad(0.1256)),
        },
        BiasModelKind::PowerLaw => {
            let f_knee_hz = both
                .bias_f_knee_hz
                .ok_or_else(|| missing("bias_f_knee_hz"))?;
            let alpha = both.bias_alpha.ok_or_else(|| missing("bias_alpha"))?;
            BiasModel::power_law(white_noise_rad_s_per_sqrt_hz, f_knee_hz, alpha).map_err(
                |reason| Error::Config {
                    field: format!("{prefix}.bias_model"),
                    reason,
                },
            )?
        }
        BiasModelKind::SimulatedBank => simulated()?,
    };
    let geometry = GyroGeometry {
        misalignment: MisalignmentAngles::from_array(both.misalignment_rad.unwrap_or_default()),
        rotation: RotationAngles::from_array(both.rotation_rad.unwrap_or_default()),
    };
    let gyro = GyroBox { geometry, gains };
    let inverse = gyro.inverse().ok_or_else(|| Error::Config {
        field: format!("gyro_box.{gyro_box}"),
        reason: "the misalignment angles or gains make the box singular".into(),
    })?;
    let model = GyroModel {
        camera_from_gyro_scaled: inverse.camera_from_gyro_scaled,
        readout_lag_s,
        white_noise_rad_s_per_sqrt_hz: Vector3::repeat(white_noise_rad_s_per_sqrt_hz),
        bias_model,
    };
    Ok((
        ResolvedBox {
            gyro_box,
            geometry,
            gains,
            readout_lag_s,
            white_noise_rad_s_per_sqrt_hz,
            bias_kind,
            bias_f_knee_hz: both.bias_f_knee_hz,
            bias_alpha: both.bias_alpha,
            bias_model,
        },
        model,
    ))
}
