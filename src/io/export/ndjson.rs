//! A table as newline-delimited JSON: one object per message, with the time columns and
//! every column of the table (a null cell as `null`), keys in the table's column order.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::io::export::{Cell, Kind, Layout, RowTimes, TIME_COLUMNS, TableSink, float_text};

/// One NDJSON table being written.
pub struct NdjsonTable {
    path: PathBuf,
    writer: BufWriter<File>,
    /// Each column's `"name":`, written once.
    keys: Vec<String>,
    kinds: Vec<Kind>,
    line: Vec<u8>,
}

/// `"name":` with the name as a JSON string.
fn key(name: &str) -> String {
    let mut k = serde_json::Value::String(name.to_string()).to_string();
    k.push(':');
    k
}

impl NdjsonTable {
    /// Creates `path`.
    pub fn create(path: &Path, layout: &Layout) -> Result<Self> {
        let file = File::create(path).map_err(|e| Error::io(path, e))?;
        Ok(NdjsonTable {
            path: path.to_path_buf(),
            writer: BufWriter::with_capacity(1 << 20, file),
            keys: layout.columns.iter().map(|c| key(&c.name)).collect(),
            kinds: layout.columns.iter().map(|c| c.kind).collect(),
            line: Vec::with_capacity(512),
        })
    }
}

impl TableSink for NdjsonTable {
    fn row(&mut self, times: RowTimes, cells: &[Cell]) -> Result<()> {
        let line = &mut self.line;
        line.clear();
        let [log, publish, sequence] = TIME_COLUMNS;
        let _ = write!(
            line,
            "{{\"{log}\":{},\"{publish}\":{},\"{sequence}\":{}",
            times.log_time_ns, times.publish_time_ns, times.sequence
        );
        for ((cell, key), kind) in cells.iter().zip(&self.keys).zip(&self.kinds) {
            line.push(b',');
            line.extend_from_slice(key.as_bytes());
            match (cell, kind) {
                (Cell::Null, _) => line.extend_from_slice(b"null"),
                (cell, Kind::Float) => match cell.float() {
                    Some(x) => line.extend_from_slice(float_text(x).as_bytes()),
                    None => line.extend_from_slice(b"null"),
                },
                (Cell::Bool(b), Kind::Bool) => {
                    line.extend_from_slice(if *b { b"true" } else { b"false" })
                }
                (Cell::Int(i), Kind::Int) => {
                    let _ = write!(line, "{i}");
                }
                (cell, _) => {
                    let text = cell.text().unwrap_or_default();
                    let _ = serde_json::to_writer(&mut *line, &text);
                }
            }
        }
        line.extend_from_slice(b"}\n");
        self.writer
            .write_all(line)
            .map_err(|e| Error::io(&self.path, e))
    }

    fn finish(self: Box<Self>) -> Result<()> {
        let path = self.path.clone();
        let file = self
            .writer
            .into_inner()
            .map_err(|e| Error::io(&path, e.into_error()))?;
        file.sync_all().map_err(|e| Error::io(&path, e))
    }
}
