//! Metadata records (conventions §4): `gyrostar` (provenance), `truth`, `instrument` and
//! `calibration`. Each is a string → string map; numbers are written with full precision
//! and arrays as JSON text (`"[0.001, -0.002, 0.0]"`). Keys follow
//! `gyro_box.<A|B>.<quantity>_<unit>` and `star_camera.<N>.<quantity>_<unit>`.

use std::collections::BTreeMap;
use std::path::Path;

use crate::error::{Error, Result};
use crate::io::topics::GyroBoxId;

/// Name of the provenance record every gyrostar file carries.
pub const PROVENANCE: &str = "gyrostar";
/// What only a simulation knows.
pub const TRUTH: &str = "truth";
/// What the team knows before flight and ships with the log.
pub const INSTRUMENT: &str = "instrument";
/// What a fit found.
pub const CALIBRATION: &str = "calibration";

/// One metadata record: string keys, string values.
pub type Record = BTreeMap<String, String>;

/// A key of a gyro box: `gyro_box.A.readout_lag_s`.
pub fn gyro_box_key(gyro_box: GyroBoxId, quantity_unit: &str) -> String {
    format!("gyro_box.{}.{quantity_unit}", gyro_box.letter())
}

/// A key of a star camera: `star_camera.1.alignment_rad`.
pub fn star_camera_key(camera: u32, quantity_unit: &str) -> String {
    format!("star_camera.{camera}.{quantity_unit}")
}

/// Writes a float with round-trip precision.
pub fn format_f64(value: f64) -> String {
    // serde_json prints the shortest representation that reads back exactly.
    serde_json::to_string(&value).unwrap_or_else(|_| "null".to_string())
}

/// Writes an array of floats as JSON text.
pub fn format_array(values: &[f64]) -> String {
    let items: Vec<String> = values.iter().map(|v| format_f64(*v)).collect();
    format!("[{}]", items.join(", "))
}

/// Reads typed values out of a record, with errors that name the file, record and key.
pub struct RecordReader<'a> {
    pub path: &'a Path,
    pub name: &'a str,
    pub record: &'a Record,
}

impl<'a> RecordReader<'a> {
    pub fn error(&self, key: &str, reason: impl Into<String>) -> Error {
        Error::Metadata {
            path: self.path.to_path_buf(),
            record: self.name.to_string(),
            key: key.to_string(),
            reason: reason.into(),
        }
    }

    /// The raw string, if present.
    pub fn get(&self, key: &str) -> Option<&'a str> {
        self.record.get(key).map(String::as_str)
    }

    /// A finite float, if present.
    pub fn f64(&self, key: &str) -> Result<Option<f64>> {
        let Some(text) = self.get(key) else {
            return Ok(None);
        };
        let value: f64 = text
            .trim()
            .parse()
            .map_err(|_| self.error(key, format!("`{text}` is not a number")))?;
        if !value.is_finite() {
            return Err(self.error(key, format!("`{text}` is not finite")));
        }
        Ok(Some(value))
    }

    /// An array of `N` finite floats, if present.
    pub fn array<const N: usize>(&self, key: &str) -> Result<Option<[f64; N]>> {
        let Some(text) = self.get(key) else {
            return Ok(None);
        };
        let values: Vec<f64> = serde_json::from_str(text).map_err(|e| {
            self.error(key, format!("`{text}` is not a JSON array of numbers: {e}"))
        })?;
        if values.len() != N {
            return Err(self.error(key, format!("expected {N} numbers, found {}", values.len())));
        }
        if values.iter().any(|v| !v.is_finite()) {
            return Err(self.error(key, "values must be finite"));
        }
        let mut out = [0.0; N];
        out.copy_from_slice(&values);
        Ok(Some(out))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arrays_round_trip_and_bad_values_name_the_key() {
        let mut record = Record::new();
        let values = [0.001, -0.002, 1.0 / 3.0];
        record.insert(
            gyro_box_key(GyroBoxId::A, "misalignment_rad"),
            format_array(&values),
        );
        record.insert("gyro_box.A.readout_lag_s".into(), "abc".into());
        let reader = RecordReader {
            path: Path::new("x.mcap"),
            name: INSTRUMENT,
            record: &record,
        };
        let back: [f64; 3] = reader
            .array("gyro_box.A.misalignment_rad")
            .expect("valid")
            .expect("present");
        assert!(values.iter().zip(back).all(|(a, b)| (a - b).abs() == 0.0));
        let err = reader
            .f64("gyro_box.A.readout_lag_s")
            .expect_err("bad number");
        let text = err.to_string();
        assert!(
            text.contains("x.mcap") && text.contains("gyro_box.A.readout_lag_s"),
            "{text}"
        );
        assert!(reader.f64("missing").expect("ok").is_none());
    }
}
