//! A table as CSV: a header row with the column names, then one row per message. A null
//! cell is an empty field; numbers are written in the shortest form that reads back as
//! the same double (`0.1`, `1e-300`), booleans as `true`/`false`.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::io::export::{
    Cell, Kind, Layout, RowTimes, TIME_COLUMNS, TableSink, file_error, float_text,
};

/// One CSV table being written.
pub struct CsvTable {
    path: PathBuf,
    writer: csv::Writer<BufWriter<File>>,
    kinds: Vec<Kind>,
    field: String,
}

impl CsvTable {
    /// Creates `path` and writes the header.
    pub fn create(path: &Path, layout: &Layout) -> Result<Self> {
        let file = File::create(path).map_err(|e| Error::io(path, e))?;
        let mut writer = csv::Writer::from_writer(BufWriter::with_capacity(1 << 20, file));
        let header = TIME_COLUMNS
            .iter()
            .copied()
            .chain(layout.columns.iter().map(|c| c.name.as_str()));
        writer
            .write_record(header)
            .map_err(|e| file_error(path, e))?;
        Ok(CsvTable {
            path: path.to_path_buf(),
            writer,
            kinds: layout.columns.iter().map(|c| c.kind).collect(),
            field: String::new(),
        })
    }
}

impl TableSink for CsvTable {
    fn row(&mut self, times: RowTimes, cells: &[Cell]) -> Result<()> {
        let path = &self.path;
        let w = &mut self.writer;
        let mut put = |field: &str| w.write_field(field).map_err(|e| file_error(path, e));
        put(&times.log_time_ns.to_string())?;
        put(&times.publish_time_ns.to_string())?;
        put(&times.sequence.to_string())?;
        for (cell, kind) in cells.iter().zip(&self.kinds) {
            self.field.clear();
            match (cell, kind) {
                (Cell::Null, _) => {}
                (cell, Kind::Float) => {
                    if let Some(x) = cell.float() {
                        self.field.push_str(&float_text(x));
                    }
                }
                (cell, _) => {
                    if let Some(text) = cell.text() {
                        self.field.push_str(&text);
                    }
                }
            }
            put(&self.field)?;
        }
        w.write_record(None::<&[u8]>)
            .map_err(|e| file_error(path, e))
    }

    fn finish(self: Box<Self>) -> Result<()> {
        let path = self.path.clone();
        let file = self
            .writer
            .into_inner()
            .map_err(|e| file_error(&path, e))?
            .into_inner()
            .map_err(|e| Error::io(&path, e.into_error()))?;
        file.sync_all().map_err(|e| Error::io(&path, e))
    }
}
