//! CSV recordings: any single-byte delimiter (through the `csv` crate) or runs of
//! whitespace (KITTI's text files), a header row or names given in the spec, comment
//! lines skipped. A stream's `file` names another CSV beside the source, laid out the
//! same way.
//!
//! Cells are kept as text and parsed on demand: numbers as `f64` (an empty cell, `nan`
//! or `NaN` is no value), times exactly, decimal text to integer nanoseconds
//! (`1403715273.262143135` s loses nothing).

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::import::spec::CsvLayout;
use crate::import::table::{Source, Table, TimeUnit};

/// A CSV file and the layout the spec gives it.
pub struct CsvSource {
    path: PathBuf,
    layout: CsvLayout,
}

impl CsvSource {
    /// The source at `path` with `layout`.
    pub fn new(path: &Path, layout: &CsvLayout) -> Result<Self> {
        Delimiter::parse(&layout.delimiter, &path.display().to_string())?;
        if let Some(comment) = &layout.comment
            && comment.len() != 1
        {
            return Err(Error::Import {
                origin: path.display().to_string(),
                reason: format!("csv `comment` must be one character, not `{comment}`"),
            });
        }
        Ok(CsvSource {
            path: path.to_path_buf(),
            layout: layout.clone(),
        })
    }
}

impl Source for CsvSource {
    fn describe(&self) -> String {
        format!("csv {}", self.path.display())
    }

    fn table(&mut self, locator: Option<&str>, columns: &[String]) -> Result<Box<dyn Table>> {
        // A directory source holds the streams' files; a file source is the stream
        // without a `file` of its own, beside those that have one.
        let dir = if self.path.is_dir() {
            Some(self.path.as_path())
        } else {
            self.path.parent()
        };
        let path = match locator {
            None if self.path.is_dir() => {
                return Err(Error::Import {
                    origin: self.path.display().to_string(),
                    reason: "a directory source: give each stream its `file`".into(),
                });
            }
            None => self.path.clone(),
            Some(file) => dir.map_or_else(|| PathBuf::from(file), |d| d.join(file)),
        };
        Ok(Box::new(CsvTable::read(&path, &self.layout, columns)?))
    }
}

/// How fields are separated.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
enum Delimiter {
    Byte(u8),
    Whitespace,
}

impl Delimiter {
    fn parse(text: &str, origin: &str) -> Result<Self> {
        match text {
            "whitespace" => Ok(Delimiter::Whitespace),
            "\\t" | "tab" => Ok(Delimiter::Byte(b'\t')),
            t if t.len() == 1 && t.is_ascii() => Ok(Delimiter::Byte(t.as_bytes()[0])),
            other => Err(Error::Import {
                origin: origin.to_string(),
                reason: format!(
                    "csv `delimiter` `{other}`: expected one character (`,`, `;`, `|`, \
                     `\\t`) or `whitespace`"
                ),
            }),
        }
    }
}

/// One column's cells as text, in one buffer: row `r` is `text[ends[r - 1]..ends[r]]`
/// (a cell per `Box<str>` would cost a heap block per cell: ~1 GB for 12 columns of
/// 1.4 M rows).
#[derive(Default)]
struct TextColumn {
    text: String,
    ends: Vec<usize>,
}

impl TextColumn {
    fn push(&mut self, cell: &str) {
        self.text.push_str(cell);
        self.ends.push(self.text.len());
    }

    fn cells(&self) -> impl Iterator<Item = &str> {
        let starts = std::iter::once(0).chain(self.ends.iter().copied());
        starts.zip(&self.ends).map(|(a, &b)| &self.text[a..b])
    }
}

/// The columns a stream asked for, as text, one entry per data row.
pub struct CsvTable {
    origin: String,
    names: Vec<String>,
    /// `cells[c]`: column `c` (of `names`).
    cells: Vec<TextColumn>,
    /// The file's line number of each row, for errors.
    lines: Vec<u64>,
}

impl CsvTable {
    /// Reads the `wanted` columns of `path`, a row at a time: only those columns' text
    /// is kept.
    pub fn read(path: &Path, layout: &CsvLayout, wanted: &[String]) -> Result<Self> {
        let origin = path.display().to_string();
        let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
        let delimiter = Delimiter::parse(&layout.delimiter, &origin)?;
        let comment = layout.comment.as_deref().map(|c| c.as_bytes()[0]);
        let mut header: Option<Vec<String>> = match (layout.header, &layout.names) {
            (_, Some(names)) => Some(names.clone()),
            (true, None) => None,
            (false, None) => {
                return Err(Error::Import {
                    origin,
                    reason: "csv `header` is false and no `names` are given: name the columns"
                        .into(),
                });
            }
        };
        // The header line still to skip (when `names` replace it).
        let mut skip_header = layout.header;
        let mut index: Vec<usize> = Vec::new();
        let mut cells: Vec<TextColumn> = Vec::new();
        let mut lines = Vec::new();
        let find_columns = |header: &[String]| -> Result<Vec<usize>> {
            wanted
                .iter()
                .map(|name| {
                    header
                        .iter()
                        .position(|h| h == name)
                        .ok_or_else(|| Error::Import {
                            origin: origin.clone(),
                            reason: format!(
                                "no column `{name}`; the columns are {}",
                                quoted(header)
                            ),
                        })
                })
                .collect()
        };
        if let Some(names) = &header {
            index = find_columns(names)?;
            cells = (0..wanted.len()).map(|_| TextColumn::default()).collect();
        }
        for_each_row(file, path, delimiter, comment, |line, row| {
            if skip_header {
                skip_header = false;
                if header.is_none() {
                    let names: Vec<String> = row.iter().map(|c| c.trim().to_string()).collect();
                    index = find_columns(&names)?;
                    cells = (0..wanted.len()).map(|_| TextColumn::default()).collect();
                    header = Some(names);
                }
                return Ok(());
            }
            let width = header.as_ref().map_or(0, Vec::len);
            if row.len() != width {
                return Err(Error::Import {
                    origin: origin.clone(),
                    reason: format!(
                        "line {line}: {} fields where the header has {width}",
                        row.len()
                    ),
                });
            }
            for (column, &at) in cells.iter_mut().zip(&index) {
                column.push(row[at].trim());
            }
            lines.push(line);
            Ok(())
        })?;
        if header.is_none() {
            return Err(Error::Import {
                origin,
                reason: "the file has no header line (and no rows)".into(),
            });
        }
        Ok(CsvTable {
            origin,
            names: wanted.to_vec(),
            cells,
            lines,
        })
    }

    fn column(&self, name: &str) -> Result<&TextColumn> {
        let at = self
            .names
            .iter()
            .position(|n| n == name)
            .ok_or_else(|| Error::Import {
                origin: self.origin.clone(),
                reason: format!(
                    "column `{name}` was not read (read: {})",
                    quoted(&self.names)
                ),
            })?;
        Ok(&self.cells[at])
    }

    fn bad_cell(&self, row: usize, name: &str, text: &str, what: &str) -> Error {
        Error::Import {
            origin: self.origin.clone(),
            reason: format!(
                "line {}: column `{name}`: `{text}` is not {what}",
                self.lines[row]
            ),
        }
    }
}

impl Table for CsvTable {
    fn origin(&self) -> String {
        self.origin.clone()
    }

    fn rows(&self) -> usize {
        self.lines.len()
    }

    fn columns(&self) -> Vec<String> {
        self.names.clone()
    }

    fn numbers(&self, name: &str) -> Result<Vec<f64>> {
        self.column(name)?
            .cells()
            .enumerate()
            .map(|(row, text)| {
                if is_empty(text) {
                    Ok(f64::NAN)
                } else {
                    text.parse::<f64>()
                        .map_err(|_| self.bad_cell(row, name, text, "a number"))
                }
            })
            .collect()
    }

    fn times_ns(&self, name: &str, unit: TimeUnit) -> Result<Vec<Option<i128>>> {
        self.column(name)?
            .cells()
            .enumerate()
            .map(|(row, text)| {
                if is_empty(text) {
                    Ok(None)
                } else {
                    decimal_to_ns(text, unit.decimals())
                        .map(Some)
                        .ok_or_else(|| self.bad_cell(row, name, text, "a time"))
                }
            })
            .collect()
    }
}

fn is_empty(text: &str) -> bool {
    text.is_empty() || text.eq_ignore_ascii_case("nan")
}

fn quoted(names: &[String]) -> String {
    names
        .iter()
        .map(|n| format!("`{n}`"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Calls `row` with each data row of `file` and its line number (1-based), comment and
/// blank lines left out, reading as it goes.
fn for_each_row(
    file: std::fs::File,
    path: &Path,
    delimiter: Delimiter,
    comment: Option<u8>,
    mut row: impl FnMut(u64, &[&str]) -> Result<()>,
) -> Result<()> {
    let origin = path.display().to_string();
    match delimiter {
        Delimiter::Whitespace => {
            use std::io::BufRead;
            let reader = std::io::BufReader::with_capacity(1 << 20, file);
            for (i, line) in reader.lines().enumerate() {
                let line = line.map_err(|e| Error::io(path, e))?;
                let t = line.trim_start();
                if t.is_empty() || comment.is_some_and(|c| t.as_bytes().starts_with(&[c])) {
                    continue;
                }
                let fields: Vec<&str> = line.split_whitespace().collect();
                row(i as u64 + 1, &fields)?;
            }
            Ok(())
        }
        Delimiter::Byte(byte) => {
            let mut reader = ::csv::ReaderBuilder::new()
                .delimiter(byte)
                .comment(comment)
                .has_headers(false)
                .flexible(true)
                .buffer_capacity(1 << 20)
                .from_reader(file);
            let mut record = ::csv::StringRecord::new();
            loop {
                let more = reader.read_record(&mut record).map_err(|e| Error::Import {
                    origin: origin.clone(),
                    reason: format!("not CSV: {e}"),
                })?;
                if !more {
                    return Ok(());
                }
                let line = record.position().map_or(0, |p| p.line());
                if record.len() == 1 && record[0].trim().is_empty() {
                    continue;
                }
                let fields: Vec<&str> = record.iter().collect();
                row(line, &fields)?;
            }
        }
    }
}

/// Decimal text (`-12.5`, `1403715273.262143135`, `1.5e3`) times 10^`decimals`, rounded
/// to the nearest integer (half away from zero), exactly: the digits are kept as an
/// integer, never as a float. `None` if it is not a decimal number or too large.
pub fn decimal_to_ns(text: &str, decimals: u32) -> Option<i128> {
    let (negative, rest) = match text.as_bytes().first()? {
        b'-' => (true, &text[1..]),
        b'+' => (false, &text[1..]),
        _ => (false, text),
    };
    let (mantissa_text, exponent) = match rest.find(['e', 'E']) {
        Some(at) => (&rest[..at], rest[at + 1..].parse::<i32>().ok()?),
        None => (rest, 0),
    };
    let (whole, fraction) = mantissa_text.split_once('.').unwrap_or((mantissa_text, ""));
    if whole.is_empty() && fraction.is_empty() {
        return None;
    }
    let mut digits: i128 = 0;
    for b in whole.bytes().chain(fraction.bytes()) {
        if !b.is_ascii_digit() {
            return None;
        }
        digits = digits.checked_mul(10)?.checked_add(i128::from(b - b'0'))?;
    }
    // value = digits · 10^(exponent − fraction digits); times 10^decimals.
    let shift = exponent
        .checked_sub(i32::try_from(fraction.len()).ok()?)?
        .checked_add(i32::try_from(decimals).ok()?)?;
    let magnitude = if shift >= 0 {
        digits.checked_mul(10i128.checked_pow(u32::try_from(shift).ok()?)?)?
    } else {
        let down = u32::try_from(-shift).ok()?;
        if down > 38 {
            0
        } else {
            let divisor = 10i128.pow(down);
            (digits + divisor / 2) / divisor
        }
    };
    Some(if negative { -magnitude } else { magnitude })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimal_text_becomes_exact_nanoseconds() {
        assert_eq!(
            decimal_to_ns("1403715273.262143135", 9),
            Some(1_403_715_273_262_143_135)
        );
        assert_eq!(decimal_to_ns("46534.47837579", 9), Some(46_534_478_375_790));
        assert_eq!(decimal_to_ns("-0.5", 9), Some(-500_000_000));
        assert_eq!(decimal_to_ns("1.5e3", 9), Some(1_500_000_000_000));
        assert_eq!(decimal_to_ns("12", 0), Some(12));
        assert_eq!(decimal_to_ns("0.0000000015", 9), Some(2));
        assert_eq!(decimal_to_ns("1.25e-9", 9), Some(1));
        assert_eq!(decimal_to_ns("abc", 9), None);
        assert_eq!(decimal_to_ns("1.2.3", 9), None);
        assert_eq!(decimal_to_ns(".", 9), None);
        assert_eq!(decimal_to_ns("1e999", 9), None);
    }
}
