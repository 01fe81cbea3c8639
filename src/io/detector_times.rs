//! A detector's sample times, read in blocks so that memory does not grow with the
//! flight: a `.npy` array (int64 ns since the Unix epoch, or float64 seconds since a
//! stated epoch), a Parquet file or a CSV with a `t_ns` column (int64 ns since the
//! epoch) or a `t_s` column (seconds since a stated epoch), or a start and a rate.
//! Times must increase strictly; a time that does not is an error naming the file,
//! the row and the two times.

use std::fs::File;
use std::io::{BufReader, Read};
use std::path::{Path, PathBuf};

use parquet::column::reader::ColumnReader;
use parquet::file::reader::{FileReader, SerializedFileReader};

use crate::error::{Error, Result};

/// Where the times come from.
#[derive(Clone, Debug, PartialEq)]
pub enum TimeSpec {
    /// A file: `.npy`, `.parquet` or `.csv` (by its extension), with the epoch that its
    /// seconds count from when it holds seconds (ns since the Unix epoch).
    File {
        path: PathBuf,
        epoch_ns: Option<i64>,
    },
    /// `count` samples from `start_ns` at `rate_hz`: `start_ns + round(k·1e9/rate_hz)`.
    Rate {
        start_ns: i64,
        rate_hz: f64,
        count: u64,
    },
}

/// Reads the times of a [`TimeSpec`] in blocks.
pub struct TimeReader {
    source: Source,
    origin: String,
    /// Rows returned so far.
    rows: u64,
    last: Option<i64>,
}

enum Source {
    Npy {
        reader: BufReader<File>,
        seconds_epoch: Option<i64>,
        left: u64,
    },
    Parquet {
        file: SerializedFileReader<File>,
        column: usize,
        seconds_epoch: Option<i64>,
        group: usize,
        pending: Vec<i64>,
        pending_at: usize,
    },
    Csv {
        records: csv::StringRecordsIntoIter<BufReader<File>>,
        column: usize,
        seconds_epoch: Option<i64>,
    },
    Rate {
        start_ns: i64,
        rate_hz: f64,
        count: u64,
        next: u64,
    },
}

fn bad(origin: &str, reason: impl Into<String>) -> Error {
    Error::Import {
        origin: origin.to_string(),
        reason: reason.into(),
    }
}

/// Seconds since `epoch_ns` as ns since the Unix epoch.
fn from_seconds(origin: &str, row: u64, epoch_ns: i64, t_s: f64) -> Result<i64> {
    let ns = (t_s * 1e9).round();
    if !t_s.is_finite() || ns.abs() > 9.0e18 {
        return Err(bad(origin, format!("row {row}: t_s {t_s} is not a time")));
    }
    epoch_ns
        .checked_add(ns as i64)
        .ok_or_else(|| bad(origin, format!("row {row}: t_s {t_s} is beyond int64 ns")))
}

fn need_epoch(origin: &str, epoch_ns: Option<i64>, what: &str) -> Result<i64> {
    epoch_ns.ok_or_else(|| {
        bad(
            origin,
            format!("{what} holds seconds: say which epoch they count from (--times-epoch)"),
        )
    })
}

impl TimeReader {
    /// Opens the times of `spec`.
    pub fn open(spec: &TimeSpec) -> Result<Self> {
        let (source, origin) = match spec {
            TimeSpec::Rate {
                start_ns,
                rate_hz,
                count,
            } => {
                if !(rate_hz.is_finite() && *rate_hz > 0.0) {
                    return Err(Error::Config {
                        field: "--rate-hz".into(),
                        reason: format!("{rate_hz} must be a positive rate"),
                    });
                }
                (
                    Source::Rate {
                        start_ns: *start_ns,
                        rate_hz: *rate_hz,
                        count: *count,
                        next: 0,
                    },
                    format!("{count} times at {rate_hz} Hz"),
                )
            }
            TimeSpec::File { path, epoch_ns } => {
                let origin = path.display().to_string();
                let extension = path
                    .extension()
                    .and_then(|e| e.to_str())
                    .map(str::to_ascii_lowercase);
                let source = match extension.as_deref() {
                    Some("npy") => open_npy(path, &origin, *epoch_ns)?,
                    Some("parquet") => open_parquet(path, &origin, *epoch_ns)?,
                    Some("csv") => open_csv(path, &origin, *epoch_ns)?,
                    _ => {
                        return Err(bad(
                            &origin,
                            "the times must be a .npy, .parquet or .csv file (by its extension)",
                        ));
                    }
                };
                (source, origin)
            }
        };
        Ok(TimeReader {
            source,
            origin,
            rows: 0,
            last: None,
        })
    }

    /// How many times there are, when the source says so without being read.
    pub fn total(&self) -> Option<u64> {
        match &self.source {
            Source::Npy { left, .. } => Some(self.rows + left),
            Source::Parquet { file, .. } => {
                u64::try_from(file.metadata().file_metadata().num_rows()).ok()
            }
            Source::Rate { count, .. } => Some(*count),
            Source::Csv { .. } => None,
        }
    }

    /// What the times are read from, for messages.
    pub fn origin(&self) -> &str {
        &self.origin
    }

    /// Up to `max` further times (an empty vector at the end), each checked to follow
    /// the one before.
    pub fn next_block(&mut self, max: usize) -> Result<Vec<i64>> {
        let origin = self.origin.clone();
        let first_row = self.rows;
        let block = match &mut self.source {
            Source::Rate {
                start_ns,
                rate_hz,
                count,
                next,
            } => {
                let n = (*count - *next).min(max as u64);
                let mut out = Vec::with_capacity(n as usize);
                for k in *next..*next + n {
                    let offset = (k as f64 * 1e9 / *rate_hz).round();
                    let t = start_ns
                        .checked_add(offset as i64)
                        .filter(|_| offset < 9.0e18)
                        .ok_or_else(|| bad(&origin, format!("sample {k} is beyond int64 ns")))?;
                    out.push(t);
                }
                *next += n;
                out
            }
            Source::Npy {
                reader,
                seconds_epoch,
                left,
            } => {
                let n = (*left).min(max as u64) as usize;
                let mut bytes = vec![0u8; n * 8];
                reader.read_exact(&mut bytes).map_err(|e| {
                    bad(
                        &origin,
                        format!("the array ends early (row {first_row}): {e}"),
                    )
                })?;
                *left -= n as u64;
                let mut out = Vec::with_capacity(n);
                for (i, word) in bytes.chunks_exact(8).enumerate() {
                    let word: [u8; 8] = word.try_into().expect("8 bytes");
                    out.push(match seconds_epoch {
                        Some(epoch) => from_seconds(
                            &origin,
                            first_row + i as u64,
                            *epoch,
                            f64::from_le_bytes(word),
                        )?,
                        None => i64::from_le_bytes(word),
                    });
                }
                out
            }
            Source::Parquet {
                file,
                column,
                seconds_epoch,
                group,
                pending,
                pending_at,
            } => {
                while *pending_at >= pending.len() && *group < file.num_row_groups() {
                    *pending = read_parquet_group(
                        file,
                        *group,
                        *column,
                        *seconds_epoch,
                        &origin,
                        first_row,
                    )?;
                    *pending_at = 0;
                    *group += 1;
                }
                let n = (pending.len() - *pending_at).min(max);
                let out = pending[*pending_at..*pending_at + n].to_vec();
                *pending_at += n;
                out
            }
            Source::Csv {
                records,
                column,
                seconds_epoch,
            } => {
                let mut out = Vec::with_capacity(max.min(1 << 16));
                while out.len() < max {
                    let Some(record) = records.next() else { break };
                    let row = first_row + out.len() as u64;
                    let record = record.map_err(|e| bad(&origin, format!("row {row}: {e}")))?;
                    let cell = record.get(*column).unwrap_or("").trim();
                    out.push(match seconds_epoch {
                        Some(epoch) => {
                            let t_s: f64 = cell.parse().map_err(|_| {
                                bad(&origin, format!("row {row}: t_s `{cell}` is not a number"))
                            })?;
                            from_seconds(&origin, row, *epoch, t_s)?
                        }
                        None => cell.parse().map_err(|_| {
                            bad(
                                &origin,
                                format!("row {row}: t_ns `{cell}` is not an integer (ns since the Unix epoch)"),
                            )
                        })?,
                    });
                }
                out
            }
        };
        for (i, &t) in block.iter().enumerate() {
            if let Some(last) = self.last
                && t <= last
            {
                return Err(bad(
                    &origin,
                    format!(
                        "row {}: time {t} ns does not follow the one before ({last} ns): detector times must increase",
                        first_row + i as u64
                    ),
                ));
            }
            self.last = Some(t);
        }
        self.rows += block.len() as u64;
        Ok(block)
    }
}

/// A `.npy` file's header: `<i8` (ns) or `<f8` (seconds), one dimension, C order.
fn open_npy(path: &Path, origin: &str, epoch_ns: Option<i64>) -> Result<Source> {
    let file = File::open(path).map_err(|e| Error::io(path, e))?;
    let size = file.metadata().map_err(|e| Error::io(path, e))?.len();
    let mut reader = BufReader::with_capacity(1 << 20, file);
    let mut magic = [0u8; 8];
    reader
        .read_exact(&mut magic)
        .map_err(|_| bad(origin, "not a .npy file (shorter than its magic)"))?;
    if &magic[..6] != b"\x93NUMPY" {
        return Err(bad(origin, "not a .npy file (no \\x93NUMPY magic)"));
    }
    let header_len = match magic[6] {
        1 => {
            let mut n = [0u8; 2];
            reader
                .read_exact(&mut n)
                .map_err(|e| bad(origin, e.to_string()))?;
            u64::from(u16::from_le_bytes(n))
        }
        2 | 3 => {
            let mut n = [0u8; 4];
            reader
                .read_exact(&mut n)
                .map_err(|e| bad(origin, e.to_string()))?;
            u64::from(u32::from_le_bytes(n))
        }
        v => return Err(bad(origin, format!(".npy format version {v} is not known"))),
    };
    let prefix = if magic[6] == 1 { 10 } else { 12 };
    let mut header = vec![0u8; header_len as usize];
    reader
        .read_exact(&mut header)
        .map_err(|_| bad(origin, "the .npy header is cut short"))?;
    let header = String::from_utf8_lossy(&header);
    let field = |name: &str| -> Option<String> {
        let at = header.find(&format!("'{name}'"))? + name.len() + 2;
        let rest = header[at..].trim_start().strip_prefix(':')?.trim_start();
        let end = if rest.starts_with('(') {
            rest.find(')')? + 1
        } else {
            rest.find([',', '}']).unwrap_or(rest.len())
        };
        Some(rest[..end].trim().to_string())
    };
    let descr = field("descr").unwrap_or_default();
    let seconds = match descr.trim_matches(['\'', '"']) {
        "<i8" => false,
        "<f8" => true,
        other => {
            return Err(bad(
                origin,
                format!(
                    "the array's dtype is `{other}`: int64 ns since the Unix epoch (<i8) or float64 seconds (<f8) are read"
                ),
            ));
        }
    };
    if field("fortran_order").as_deref() == Some("True") {
        return Err(bad(
            origin,
            "a Fortran-ordered array: save a 1-D C-ordered one",
        ));
    }
    let shape = field("shape").unwrap_or_default();
    let dims: Vec<&str> = shape
        .trim_matches(['(', ')'])
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .collect();
    let [n] = dims.as_slice() else {
        return Err(bad(
            origin,
            format!("the array's shape is {shape}: one dimension is read"),
        ));
    };
    let n: u64 = n.parse().map_err(|_| {
        bad(
            origin,
            format!("the array's shape {shape} is not understood"),
        )
    })?;
    let data = size.saturating_sub(prefix + header_len);
    if data != n * 8 {
        return Err(bad(
            origin,
            format!("the header says {n} values, the file holds {data} bytes of data"),
        ));
    }
    let seconds_epoch = if seconds {
        Some(need_epoch(origin, epoch_ns, "the float64 array")?)
    } else {
        None
    };
    Ok(Source::Npy {
        reader,
        seconds_epoch,
        left: n,
    })
}

/// The time column among `names`: `t_ns` (ns since the Unix epoch), else `t_s` (seconds
/// since `epoch_ns`, which must then be given).
fn time_column(
    origin: &str,
    names: &[&str],
    epoch_ns: Option<i64>,
) -> Result<(usize, Option<i64>)> {
    let find = |name: &str| names.iter().position(|n| *n == name);
    match (find("t_ns"), find("t_s")) {
        (Some(i), _) => Ok((i, None)),
        (None, Some(i)) => Ok((i, Some(need_epoch(origin, epoch_ns, "column t_s")?))),
        (None, None) => Err(bad(
            origin,
            format!(
                "no column `t_ns` (int64 ns since the Unix epoch) or `t_s` (seconds since an epoch); the columns are {}",
                names.join(", ")
            ),
        )),
    }
}

fn open_parquet(path: &Path, origin: &str, epoch_ns: Option<i64>) -> Result<Source> {
    let file = File::open(path).map_err(|e| Error::io(path, e))?;
    let file = SerializedFileReader::new(file)
        .map_err(|e| bad(origin, format!("not a Parquet file: {e}")))?;
    let schema = file.metadata().file_metadata().schema_descr();
    let owned: Vec<String> = (0..schema.num_columns())
        .map(|i| schema.column(i).name().to_string())
        .collect();
    let names: Vec<&str> = owned.iter().map(String::as_str).collect();
    let (column, seconds_epoch) = time_column(origin, &names, epoch_ns)?;
    Ok(Source::Parquet {
        file,
        column,
        seconds_epoch,
        group: 0,
        pending: Vec::new(),
        pending_at: 0,
    })
}

fn read_parquet_group(
    file: &SerializedFileReader<File>,
    group: usize,
    column: usize,
    seconds_epoch: Option<i64>,
    origin: &str,
    first_row: u64,
) -> Result<Vec<i64>> {
    let fail = |e: parquet::errors::ParquetError| bad(origin, format!("row group {group}: {e}"));
    let reader = file.get_row_group(group).map_err(fail)?;
    let rows = usize::try_from(reader.metadata().num_rows()).unwrap_or(0);
    let mut defs = Vec::with_capacity(rows);
    let mut out = Vec::with_capacity(rows);
    match (
        reader.get_column_reader(column).map_err(fail)?,
        seconds_epoch,
    ) {
        (ColumnReader::Int64ColumnReader(mut r), None) => {
            let (records, values, _) = r
                .read_records(rows, Some(&mut defs), None, &mut out)
                .map_err(fail)?;
            if values != records {
                return Err(bad(origin, format!("row group {group}: t_ns has nulls")));
            }
        }
        (ColumnReader::DoubleColumnReader(mut r), Some(epoch)) => {
            let mut seconds = Vec::with_capacity(rows);
            let (records, values, _) = r
                .read_records(rows, Some(&mut defs), None, &mut seconds)
                .map_err(fail)?;
            if values != records {
                return Err(bad(origin, format!("row group {group}: t_s has nulls")));
            }
            for (i, t_s) in seconds.into_iter().enumerate() {
                out.push(from_seconds(origin, first_row + i as u64, epoch, t_s)?);
            }
        }
        _ => {
            return Err(bad(
                origin,
                "t_ns must be INT64 (ns since the Unix epoch) and t_s DOUBLE (seconds)",
            ));
        }
    }
    Ok(out)
}

fn open_csv(path: &Path, origin: &str, epoch_ns: Option<i64>) -> Result<Source> {
    let file = File::open(path).map_err(|e| Error::io(path, e))?;
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(true)
        .trim(csv::Trim::All)
        .from_reader(BufReader::with_capacity(1 << 20, file));
    let headers = reader
        .headers()
        .map_err(|e| bad(origin, format!("the header row: {e}")))?
        .clone();
    let names: Vec<&str> = headers.iter().collect();
    let (column, seconds_epoch) = time_column(origin, &names, epoch_ns)?;
    Ok(Source::Csv {
        records: reader.into_records(),
        column,
        seconds_epoch,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn npy(dir: &Path, name: &str, descr: &str, values: &[[u8; 8]]) -> PathBuf {
        let mut header = format!(
            "{{'descr': '{descr}', 'fortran_order': False, 'shape': ({},), }}",
            values.len()
        );
        while (10 + header.len() + 1) % 64 != 0 {
            header.push(' ');
        }
        header.push('\n');
        let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
        bytes.extend((header.len() as u16).to_le_bytes());
        bytes.extend(header.as_bytes());
        for v in values {
            bytes.extend(v);
        }
        let path = dir.join(name);
        std::fs::write(&path, bytes).expect("write");
        path
    }

    fn all(spec: &TimeSpec, block: usize) -> Result<Vec<i64>> {
        let mut reader = TimeReader::open(spec)?;
        let mut out = Vec::new();
        loop {
            let b = reader.next_block(block)?;
            if b.is_empty() {
                return Ok(out);
            }
            out.extend(b);
        }
    }

    #[test]
    fn npy_csv_and_rate_give_the_same_times_in_any_block_size() {
        let dir = tempfile::tempdir().expect("tempdir");
        let times: Vec<i64> = (0..1000)
            .map(|k| 1_356_998_400_000_000_000 + k * 5_235_602)
            .collect();
        let ns = npy(
            dir.path(),
            "t.npy",
            "<i8",
            &times.iter().map(|t| t.to_le_bytes()).collect::<Vec<_>>(),
        );
        let epoch = 1_356_998_400_000_000_000;
        let secs: Vec<[u8; 8]> = times
            .iter()
            .map(|t| (((t - epoch) as f64) / 1e9).to_le_bytes())
            .collect();
        let s = npy(dir.path(), "s.npy", "<f8", &secs);
        let csv_path = dir.path().join("t.csv");
        let mut text = "detector_clock,t_ns\n".to_string();
        for (k, t) in times.iter().enumerate() {
            text.push_str(&format!("{k},{t}\n"));
        }
        std::fs::write(&csv_path, text).expect("csv");
        for block in [1, 7, 1000, 5000] {
            let file = |path: &PathBuf, epoch_ns| TimeSpec::File {
                path: path.clone(),
                epoch_ns,
            };
            assert_eq!(all(&file(&ns, None), block).expect("npy"), times);
            assert_eq!(all(&file(&s, Some(epoch)), block).expect("npy s"), times);
            assert_eq!(all(&file(&csv_path, None), block).expect("csv"), times);
        }
        // Parquet, in two row groups, read in blocks that straddle them.
        let pq_path = dir.path().join("t.parquet");
        let mut table = crate::io::columns_parquet::ColumnsParquet::create(
            &pq_path,
            &[],
            "times",
            &[("t_ns", crate::io::columns_parquet::ColumnKind::Int64)],
            &[],
            Vec::new(),
            1,
        )
        .expect("parquet");
        use crate::io::columns_parquet::ColumnData;
        table
            .write_group(&[ColumnData::Int64(vec![&times[..600]])])
            .expect("group");
        table
            .write_group(&[ColumnData::Int64(vec![&times[600..]])])
            .expect("group");
        table.finish().expect("finish");
        for block in [7, 1000] {
            let spec = TimeSpec::File {
                path: pq_path.clone(),
                epoch_ns: None,
            };
            assert_eq!(all(&spec, block).expect("parquet"), times);
        }
        let rate = TimeSpec::Rate {
            start_ns: epoch,
            rate_hz: 191.0,
            count: 10,
        };
        let got = all(&rate, 3).expect("rate");
        assert_eq!(got.len(), 10);
        assert_eq!(got[9] - got[0], (9e9_f64 / 191.0).round() as i64);
        // Seconds without an epoch, a wrong dtype, times that go back: refused by name.
        let message = |r: Result<Vec<i64>>| r.expect_err("refused").to_string();
        assert!(
            message(all(
                &TimeSpec::File {
                    path: s.clone(),
                    epoch_ns: None
                },
                10
            ))
            .contains("--times-epoch")
        );
        let wrong = npy(dir.path(), "w.npy", "<i4", &[[0; 8]]);
        assert!(
            message(all(
                &TimeSpec::File {
                    path: wrong,
                    epoch_ns: None
                },
                10
            ))
            .contains("<i4")
        );
        let back = npy(
            dir.path(),
            "b.npy",
            "<i8",
            &[5i64.to_le_bytes(), 9i64.to_le_bytes(), 9i64.to_le_bytes()],
        );
        let m = message(all(
            &TimeSpec::File {
                path: back,
                epoch_ns: None,
            },
            10,
        ));
        assert!(m.contains("b.npy") && m.contains("row 2"), "{m}");
    }
}
