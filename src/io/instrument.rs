//! What is known about a gyro box and the star cameras before a reconstruction: the
//! `instrument` record (what the team knows before flight), the same keys in `truth` or
//! `calibration`, and a config's `gyro_box.<X>` overrides. One description type serves
//! all of them ([`GyroBoxDescription`]), read by key from a record or by serde from a
//! config, and checked by [`GyroBoxDescription::validate`] either way, with errors that
//! name the file, record or field. Every key is optional here; the command that needs
//! one says so.

use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::io::metadata::{Record, RecordReader, gyro_box_key, star_camera_key};
use crate::io::topics::GyroBoxId;
use crate::validate::Readable;

/// How a box's biases are modelled, by name (conventions §4: `none` or `random_walk`).
#[derive(Copy, Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BiasModelKind {
    /// No bias: the 3-state filter.
    None,
    /// A random walk per gyro: the 6-state filter.
    RandomWalk,
    /// Eq. 2's power law `n·(f_knee/f)^α` as a bank of Gauss–Markov states per gyro
    /// (`bias_f_knee_hz`, `bias_alpha`; `n` from the white level).
    PowerLaw,
    /// An oracle for simulated flights: the simulator's own bias bank, built from the
    /// flight's `truth` record (`gyro_box.X.noise_*`).
    SimulatedBank,
}

impl BiasModelKind {
    /// The name in records and configs.
    pub fn name(self) -> &'static str {
        match self {
            BiasModelKind::None => "none",
            BiasModelKind::RandomWalk => "random_walk",
            BiasModelKind::PowerLaw => "power_law",
            BiasModelKind::SimulatedBank => "simulated_bank",
        }
    }
}

impl fmt::Display for BiasModelKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for BiasModelKind {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "none" => Ok(BiasModelKind::None),
            "random_walk" => Ok(BiasModelKind::RandomWalk),
            "power_law" => Ok(BiasModelKind::PowerLaw),
            "simulated_bank" => Ok(BiasModelKind::SimulatedBank),
            other => Err(format!(
                "unknown bias model `{other}`: expected `none`, `random_walk`, `power_law` or `simulated_bank`"
            )),
        }
    }
}

/// One gyro box as known: from a record, or a config's overrides of it.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GyroBoxDescription {
    /// [θ1, θ2, φ2], rad.
    pub misalignment_rad: Option<[f64; 3]>,
    /// [r1, r2, r3], rad.
    pub rotation_rad: Option<[f64; 3]>,
    /// [k1, k2, k3].
    pub gains: Option<[f64; 3]>,
    /// The readout lag to remove, s.
    pub readout_lag_s: Option<f64>,
    /// The white noise as a per-sample σ at 100.16 Hz ([`PER_SAMPLE_KEY_RATE_HZ`]), as
    /// read out, rad/s: the old key, read for logs that carry it; its meaning does not
    /// change with the log's own rate. Read it through
    /// [`GyroBoxDescription::white_noise_density`].
    pub white_noise_rad_s: Option<f64>,
    /// The white-noise density `d` as read out, rad/s/√Hz (= the angle random walk,
    /// rad/√s): the one representation for every rate ([`GyroBoxDescription::white_noise_density`]).
    pub white_noise_rad_s_per_sqrt_hz: Option<f64>,
    /// `none` (3-state filter) or `random_walk` (6-state).
    pub bias_model: Option<BiasModelKind>,
    /// Bias random-walk density, rad/s/√s.
    pub bias_random_walk_rad_s_per_sqrt_s: Option<f64>,
    /// The power-law bias's knee, Hz (eq. 2's `f_knee`).
    pub bias_f_knee_hz: Option<f64>,
    /// The power-law bias's slope α, in (0, 2).
    pub bias_alpha: Option<f64>,
}

impl GyroBoxDescription {
    /// Each value given, overridden by `over`'s where it gives one.
    pub fn overridden_by(&self, over: &GyroBoxDescription) -> GyroBoxDescription {
        let white =
            if over.white_noise_rad_s.is_some() || over.white_noise_rad_s_per_sqrt_hz.is_some() {
                over
            } else {
                self
            };
        GyroBoxDescription {
            misalignment_rad: over.misalignment_rad.or(self.misalignment_rad),
            rotation_rad: over.rotation_rad.or(self.rotation_rad),
            gains: over.gains.or(self.gains),
            readout_lag_s: over.readout_lag_s.or(self.readout_lag_s),
            // The white noise is one quantity under two keys: an override by either
            // replaces both of the description's.
            white_noise_rad_s: white.white_noise_rad_s,
            white_noise_rad_s_per_sqrt_hz: white.white_noise_rad_s_per_sqrt_hz,
            bias_model: over.bias_model.or(self.bias_model),
            bias_random_walk_rad_s_per_sqrt_s: over
                .bias_random_walk_rad_s_per_sqrt_s
                .or(self.bias_random_walk_rad_s_per_sqrt_s),
            bias_f_knee_hz: over.bias_f_knee_hz.or(self.bias_f_knee_hz),
            bias_alpha: over.bias_alpha.or(self.bias_alpha),
        }
    }

    /// Refuses what no box can have: angles or gains that are not finite, gains ≤ 0, a
    /// negative readout lag, noise levels that are negative. The error names the field
    /// as `{prefix}.{field}` (`prefix` says where the description came from).
    pub fn validate(&self, prefix: &str) -> Result<()> {
        let bad = |field: &str, reason: String| Error::Config {
            field: format!("{prefix}.{field}"),
            reason,
        };
        for (field, values) in [
            ("misalignment_rad", self.misalignment_rad),
            ("rotation_rad", self.rotation_rad),
        ] {
            if let Some(v) = values
                && v.iter().any(|x| !x.is_finite())
            {
                return Err(bad(field, format!("must be finite, got {v:?}")));
            }
        }
        if let Some(k) = self.gains
            && k.iter().any(|x| !(x.is_finite() && *x > 0.0))
        {
            return Err(bad("gains", format!("must be finite and > 0, got {k:?}")));
        }
        for (field, value) in [
            ("readout_lag_s", self.readout_lag_s),
            ("white_noise_rad_s", self.white_noise_rad_s),
            (
                "white_noise_rad_s_per_sqrt_hz",
                self.white_noise_rad_s_per_sqrt_hz,
            ),
            (
                "bias_random_walk_rad_s_per_sqrt_s",
                self.bias_random_walk_rad_s_per_sqrt_s,
            ),
        ] {
            if let Some(x) = value
                && !(x.is_finite() && x >= 0.0)
            {
                return Err(bad(
                    field,
                    format!("must be finite and ≥ 0, got {}", Readable(x)),
                ));
            }
        }
        if let Some(f) = self.bias_f_knee_hz
            && !(f.is_finite() && f > 0.0)
        {
            return Err(bad(
                "bias_f_knee_hz",
                format!("must be finite and > 0, got {}", Readable(f)),
            ));
        }
        if let Some(a) = self.bias_alpha
            && !(a > 0.0 && a < 2.0)
        {
            return Err(bad(
                "bias_alpha",
                format!(
                    "must be in (0, 2) (a sum of first-order processes cannot fall faster than f^-2), got {}",
                    Readable(a)
                ),
            ));
        }
        self.white_noise_density(prefix)
            .map_err(|reason| bad("white_noise_rad_s_per_sqrt_hz", reason))?;
        Ok(())
    }

    /// The white-noise density `d`, rad/s/√Hz: `white_noise_rad_s_per_sqrt_hz` if given,
    /// else the per-sample σ of `white_noise_rad_s` at 100.16 Hz as `σ/√100.16 Hz`
    /// (whatever the log's own rate: the key's meaning is fixed). Both given and
    /// disagreeing by more than 1e-9 relative is an error naming both keys (as
    /// `{prefix}.…`) and values.
    pub fn white_noise_density(&self, prefix: &str) -> std::result::Result<Option<f64>, String> {
        let from_per_sample = self
            .white_noise_rad_s
            .map(|sigma| sigma / PER_SAMPLE_KEY_RATE_HZ.sqrt());
        match (self.white_noise_rad_s_per_sqrt_hz, from_per_sample) {
            (Some(d), Some(d_old)) => {
                let scale = d.abs().max(d_old.abs());
                if (d - d_old).abs() > 1e-9 * scale {
                    Err(format!(
                        "`{prefix}.white_noise_rad_s_per_sqrt_hz` = {} and \
                         `{prefix}.white_noise_rad_s` = {} (a per-sample σ at \
                         {PER_SAMPLE_KEY_RATE_HZ} Hz, i.e. {} rad/s/√Hz) disagree; give one of them",
                        Readable(d),
                        Readable(self.white_noise_rad_s.unwrap_or(f64::NAN)),
                        Readable(d_old)
                    ))
                } else {
                    Ok(Some(d))
                }
            }
            (Some(d), None) => Ok(Some(d)),
            (None, d_old) => Ok(d_old),
        }
    }
}

/// The rate at which the old key `gyro_box.X.white_noise_rad_s` is a per-sample σ: the
/// paper's 100.16 Hz, whatever the log's own rate (the key keeps the meaning it was
/// written with). `d = σ/√100.16 Hz`.
pub const PER_SAMPLE_KEY_RATE_HZ: f64 = 100.16;

/// Everything known about the instrument from one record.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Instrument {
    pub boxes: BTreeMap<GyroBoxId, GyroBoxDescription>,
    /// Camera N's frame relative to camera 0, [r1, r2, r3] in R's convention, rad.
    pub camera_alignment_rad: BTreeMap<u32, [f64; 3]>,
}

impl Instrument {
    /// Reads the keys of conventions §4 out of `record` (named `name`, from `path`); a
    /// value out of its range or an unknown bias model is an error naming the key.
    pub fn from_record(path: &Path, name: &str, record: &Record) -> Result<Self> {
        let reader = RecordReader { path, name, record };
        let mut out = Instrument::default();
        for id in [GyroBoxId::A, GyroBoxId::B] {
            let key = |q: &str| gyro_box_key(id, q);
            let bias_model = match reader.get(&key("bias_model")) {
                None => None,
                Some(text) => Some(
                    text.parse::<BiasModelKind>()
                        .map_err(|reason| reader.error(&key("bias_model"), reason))?,
                ),
            };
            let b = GyroBoxDescription {
                misalignment_rad: reader.array(&key("misalignment_rad"))?,
                rotation_rad: reader.array(&key("rotation_rad"))?,
                gains: reader.array(&key("gains"))?,
                readout_lag_s: reader.f64(&key("readout_lag_s"))?,
                white_noise_rad_s: reader.f64(&key("white_noise_rad_s"))?,
                white_noise_rad_s_per_sqrt_hz: reader.f64(&key("white_noise_rad_s_per_sqrt_hz"))?,
                bias_model,
                bias_random_walk_rad_s_per_sqrt_s: reader
                    .f64(&key("bias_random_walk_rad_s_per_sqrt_s"))?,
                bias_f_knee_hz: reader.f64(&key("bias_f_knee_hz"))?,
                bias_alpha: reader.f64(&key("bias_alpha"))?,
            };
            b.validate(&format!("gyro_box.{id}")).map_err(|e| match e {
                Error::Config { field, reason } => reader.error(&field, reason),
                other => other,
            })?;
            if b != GyroBoxDescription::default() {
                out.boxes.insert(id, b);
            }
        }
        for camera in 1..8 {
            if let Some(a) = reader.array(&star_camera_key(camera, "alignment_rad"))? {
                out.camera_alignment_rad.insert(camera, a);
            }
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(pairs: &[(&str, &str)]) -> Record {
        pairs
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect()
    }

    #[test]
    fn an_unknown_bias_model_is_an_error_naming_the_key() {
        let r = record(&[("gyro_box.A.bias_model", "randomwalk")]);
        let e = Instrument::from_record(Path::new("f.mcap"), "instrument", &r)
            .expect_err("typo")
            .to_string();
        assert!(
            e.contains("f.mcap") && e.contains("gyro_box.A.bias_model") && e.contains("randomwalk"),
            "{e}"
        );
        let r = record(&[("gyro_box.A.bias_model", "none")]);
        let ok = Instrument::from_record(Path::new("f.mcap"), "instrument", &r).expect("valid");
        assert_eq!(
            ok.boxes[&GyroBoxId::A].bias_model,
            Some(BiasModelKind::None)
        );
    }

    #[test]
    fn a_negative_lag_is_refused_in_a_record_and_in_a_config() {
        let r = record(&[("gyro_box.B.readout_lag_s", "-0.001")]);
        let e = Instrument::from_record(Path::new("f.mcap"), "instrument", &r)
            .expect_err("negative")
            .to_string();
        assert!(e.contains("gyro_box.B.readout_lag_s"), "{e}");
        let config: GyroBoxDescription =
            serde_json::from_str(r#"{"readout_lag_s": -0.5}"#).expect("parses");
        let e = config
            .validate("gyro_box.A")
            .expect_err("negative")
            .to_string();
        assert!(e.contains("gyro_box.A.readout_lag_s"), "{e}");
        assert!(serde_json::from_str::<GyroBoxDescription>(r#"{"bias_model": "rw"}"#).is_err());
    }
}
