//! Time columns to UTC: a stream's [`TimeSpec`] (unit, epoch, clock) turns the exact
//! nanoseconds a [`Table`] gives into [`Timestamp`]s, nanoseconds since the Unix epoch
//! in UTC as every gyrostar channel's log time.
//!
//! A value `v` of a column on the GPS clock is `epoch + v` on that clock and
//! `epoch + v − (GPS − UTC)` in UTC; the leap seconds are stated by the spec, once for
//! the recording (a recording across a leap second is not handled).

use crate::error::{Error, Result};
use crate::import::spec::{ClockName, TimeSpec};
use crate::import::table::Table;
use crate::model::time::Timestamp;

/// 1980-01-06T00:00:00, the GPS epoch, in seconds since 1970 on the same clock.
const GPS_EPOCH_UNIX_S: i128 = 315_964_800;

/// The UTC nanoseconds of a time column's zero.
pub fn epoch_utc_ns(spec: &TimeSpec, origin: &str) -> Result<i128> {
    let on_clock_ns = match spec.epoch.as_str() {
        "unix" => 0,
        "gps" => GPS_EPOCH_UNIX_S * 1_000_000_000,
        text => i128::from(
            Timestamp::parse_utc(text)
                .ok_or_else(|| Error::Import {
                    origin: origin.to_string(),
                    reason: format!(
                        "time `epoch` `{text}`: expected `unix`, `gps` or an ISO 8601 date \
                         and time such as `2011-09-26T00:00:00Z`"
                    ),
                })?
                .as_nanos(),
        ),
    };
    match spec.clock {
        ClockName::Utc => {
            if spec.gps_minus_utc_s.is_some() {
                return Err(Error::Import {
                    origin: origin.to_string(),
                    reason: "time `gps_minus_utc_s` is given but the clock is `utc`: say \
                             `\"clock\": \"gps\"` if the times are GPS times"
                        .into(),
                });
            }
            Ok(on_clock_ns)
        }
        ClockName::Gps => {
            let leap_s = spec.gps_minus_utc_s.ok_or_else(|| Error::Import {
                origin: origin.to_string(),
                reason: "time on the `gps` clock needs `gps_minus_utc_s`, the leap seconds \
                         between GPS and UTC at the recording's date (15 in 2009–2012, 16 \
                         from July 2012, 17 from July 2015, 18 since 2017)"
                    .into(),
            })?;
            if !(0..=100).contains(&leap_s) {
                return Err(Error::Import {
                    origin: origin.to_string(),
                    reason: format!("time `gps_minus_utc_s` {leap_s} is not a leap-second count"),
                });
            }
            Ok(on_clock_ns - i128::from(leap_s) * 1_000_000_000)
        }
    }
}

/// The column's times in UTC, `None` where a row holds no time. A time before 1970 or
/// past 2554 is an error naming the row.
pub fn utc_times(table: &dyn Table, spec: &TimeSpec) -> Result<Vec<Option<Timestamp>>> {
    let origin = table.origin();
    let epoch_ns = epoch_utc_ns(spec, &origin)?;
    let values = table.times_ns(&spec.column, spec.unit.unit())?;
    values
        .iter()
        .enumerate()
        .map(|(row, value)| match value {
            None => Ok(None),
            Some(v) => {
                let utc_ns = epoch_ns + v;
                u64::try_from(utc_ns)
                    .map(|ns| Some(Timestamp::from_nanos(ns)))
                    .map_err(|_| Error::Import {
                        origin: origin.clone(),
                        reason: format!(
                            "row {}: time column `{}` gives {} ns from the Unix epoch (UTC), \
                             outside 1970–2554: check the spec's `epoch` and `unit`",
                            row + 1,
                            spec.column,
                            utc_ns
                        ),
                    })
            }
        })
        .collect()
}
