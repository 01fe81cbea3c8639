//! The one shape every foreign source is read into: a [`Table`] of named columns of
//! equal length, one row per record, and a [`Source`] that hands out the table of each
//! stream the spec names.
//!
//! Numbers are `f64` with `NaN` where a row holds no value (an empty CSV cell, a row
//! of the gyro stream without a fix). Times are read apart, as exact integer
//! nanoseconds from the column's own zero, so that a time written as decimal text
//! (`1403715273.262143135`) or as two integers (a ROS stamp) loses nothing to `f64`.

use crate::error::Result;

/// The unit of a time column: nanoseconds per unit.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum TimeUnit {
    Seconds,
    Milliseconds,
    Microseconds,
    Nanoseconds,
}

impl TimeUnit {
    /// Nanoseconds per unit.
    pub fn nanos(self) -> i128 {
        match self {
            TimeUnit::Seconds => 1_000_000_000,
            TimeUnit::Milliseconds => 1_000_000,
            TimeUnit::Microseconds => 1_000,
            TimeUnit::Nanoseconds => 1,
        }
    }

    /// Decimal places of a nanosecond in this unit (9 for seconds, 0 for ns).
    pub fn decimals(self) -> u32 {
        match self {
            TimeUnit::Seconds => 9,
            TimeUnit::Milliseconds => 6,
            TimeUnit::Microseconds => 3,
            TimeUnit::Nanoseconds => 0,
        }
    }
}

/// Named columns of equal length.
pub trait Table {
    /// Where the table came from, for errors: `flight.csv`, `dirfile run1/`,
    /// `bag.mcap topic /imu`.
    fn origin(&self) -> String;

    /// The number of rows.
    fn rows(&self) -> usize;

    /// The column names, in the source's order.
    fn columns(&self) -> Vec<String>;

    /// The column `name` as numbers, `NaN` where a row holds no value. An unknown
    /// column is an error naming the table's columns.
    fn numbers(&self, name: &str) -> Result<Vec<f64>>;

    /// The column `name` as times in integer nanoseconds from the column's own zero,
    /// `None` where a row holds no value. The default goes through [`Table::numbers`]
    /// (exact for integer columns up to 2⁵³, to ~0.1 µs for seconds since 1970);
    /// sources that hold the text or integer parts override it to be exact.
    fn times_ns(&self, name: &str, unit: TimeUnit) -> Result<Vec<Option<i128>>> {
        let values = self.numbers(name)?;
        Ok(values
            .iter()
            .map(|v| {
                v.is_finite()
                    .then(|| (v * unit.nanos() as f64).round() as i128)
            })
            .collect())
    }
}

/// A recording that hands out one table per stream.
pub trait Source {
    /// What the source is, for errors and the log's provenance (`csv flight.csv`).
    fn describe(&self) -> String;

    /// The table of one stream. `locator` is the stream's own `file` (CSV: another
    /// file, relative to the source's directory) or `topic` (ROS 2); `None` is the
    /// source itself (the CSV file; the dirfile). `columns` are the columns the stream
    /// uses: a dirfile reads only those fields, and must find them of equal length.
    fn table(&mut self, locator: Option<&str>, columns: &[String]) -> Result<Box<dyn Table>>;
}
