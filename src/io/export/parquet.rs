//! A table as Parquet, through the `parquet` crate's column writers (no Arrow): a flat
//! schema of the time columns (`INT64`, required) and one column per message leaf —
//! `bool` as `BOOLEAN`, `int` as `INT64`, `float` as `DOUBLE`, `text` as `BYTE_ARRAY`
//! (`STRING`), `null` as an all-null `INT32` of logical type `UNKNOWN` (Arrow's `null`
//! type) — optional where some row lacks a value. zstd pages, row
//! groups of [`ROW_GROUP_ROWS`] rows (what the table buffers), and the topic in the file's
//! key-value metadata (`topic`).

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use parquet::basic::{Compression, LogicalType, Repetition, Type as Physical, ZstdLevel};
use parquet::data_type::{BoolType, ByteArray, ByteArrayType, DoubleType, Int32Type, Int64Type};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;
use parquet::file::writer::SerializedFileWriter;
use parquet::schema::types::Type;

use crate::error::{Error, Result};
use crate::io::export::{Cell, Kind, Layout, RowTimes, TIME_COLUMNS, TableSink, file_error};

/// The rows of a row group.
pub const ROW_GROUP_ROWS: usize = 65_536;

/// The zstd level of the pages.
const ZSTD_LEVEL: i32 = 3;

/// One column's buffered values.
enum Values {
    /// A column of nulls only.
    Null,
    Bool(Vec<bool>),
    Int(Vec<i64>),
    Float(Vec<f64>),
    Text(Vec<ByteArray>),
}

/// One column's buffer: the values of the rows that have one, and the definition
/// levels (1: a value, 0: null) of an optional column.
struct Buffer {
    values: Values,
    defs: Option<Vec<i16>>,
}

impl Buffer {
    fn new(kind: Kind, nullable: bool) -> Self {
        let values = match kind {
            Kind::Bool => Values::Bool(Vec::new()),
            Kind::Int => Values::Int(Vec::new()),
            Kind::Float => Values::Float(Vec::new()),
            Kind::Text => Values::Text(Vec::new()),
            Kind::Null => Values::Null,
        };
        Buffer {
            values,
            defs: nullable.then(Vec::new),
        }
    }

    /// Adds one cell; `false` when the cell cannot go in the column (a null in a
    /// required column: the first pass said it has none).
    fn push(&mut self, cell: &Cell) -> bool {
        let pushed = match (&mut self.values, cell) {
            (_, Cell::Null) => false,
            (Values::Bool(v), Cell::Bool(b)) => {
                v.push(*b);
                true
            }
            (Values::Int(v), Cell::Int(i)) => {
                v.push(*i);
                true
            }
            (Values::Float(v), cell) => match cell.float() {
                Some(x) => {
                    v.push(x);
                    true
                }
                None => false,
            },
            (Values::Text(v), cell) => match cell.text() {
                Some(text) => {
                    v.push(ByteArray::from(text.into_bytes()));
                    true
                }
                None => false,
            },
            _ => false,
        };
        match &mut self.defs {
            Some(defs) => {
                defs.push(i16::from(pushed));
                true
            }
            None => pushed,
        }
    }

    fn clear(&mut self) {
        match &mut self.values {
            Values::Null => {}
            Values::Bool(v) => v.clear(),
            Values::Int(v) => v.clear(),
            Values::Float(v) => v.clear(),
            Values::Text(v) => v.clear(),
        }
        if let Some(defs) = &mut self.defs {
            defs.clear();
        }
    }
}

/// One Parquet table being written.
pub struct ParquetTable {
    path: PathBuf,
    writer: SerializedFileWriter<BufWriter<File>>,
    times: [Vec<i64>; 3],
    columns: Vec<Buffer>,
    names: Vec<String>,
    rows: usize,
}

/// The Parquet type of one column.
fn column_type(name: &str, kind: Kind, nullable: bool) -> parquet::errors::Result<Type> {
    let (physical, logical) = match kind {
        Kind::Bool => (Physical::BOOLEAN, None),
        Kind::Int => (Physical::INT64, None),
        Kind::Float => (Physical::DOUBLE, None),
        Kind::Text => (Physical::BYTE_ARRAY, Some(LogicalType::String)),
        Kind::Null => (Physical::INT32, Some(LogicalType::Unknown)),
    };
    let repetition = if nullable {
        Repetition::OPTIONAL
    } else {
        Repetition::REQUIRED
    };
    Type::primitive_type_builder(name, physical)
        .with_repetition(repetition)
        .with_logical_type(logical)
        .build()
}

impl ParquetTable {
    /// Creates `path` with the schema of `layout`.
    pub fn create(path: &Path, topic: &str, layout: &Layout) -> Result<Self> {
        let schema = || -> parquet::errors::Result<Type> {
            let mut fields = Vec::with_capacity(TIME_COLUMNS.len() + layout.columns.len());
            for name in TIME_COLUMNS {
                fields.push(Arc::new(column_type(name, Kind::Int, false)?));
            }
            for c in &layout.columns {
                fields.push(Arc::new(column_type(&c.name, c.kind, c.nullable)?));
            }
            Type::group_type_builder("message")
                .with_fields(fields)
                .build()
        };
        let schema = schema().map_err(|e| file_error(path, format!("the table's schema: {e}")))?;
        let level = ZstdLevel::try_new(ZSTD_LEVEL).map_err(|e| file_error(path, e))?;
        let properties = WriterProperties::builder()
            .set_compression(Compression::ZSTD(level))
            .set_max_row_group_row_count(Some(ROW_GROUP_ROWS))
            .set_created_by(concat!("gyrostar ", env!("CARGO_PKG_VERSION")).to_string())
            .set_key_value_metadata(Some(vec![KeyValue::new(
                "topic".to_string(),
                topic.to_string(),
            )]))
            .build();
        let file = File::create(path).map_err(|e| Error::io(path, e))?;
        let writer = SerializedFileWriter::new(
            BufWriter::with_capacity(1 << 20, file),
            Arc::new(schema),
            Arc::new(properties),
        )
        .map_err(|e| file_error(path, e))?;
        Ok(ParquetTable {
            path: path.to_path_buf(),
            writer,
            times: Default::default(),
            columns: layout
                .columns
                .iter()
                .map(|c| Buffer::new(c.kind, c.nullable))
                .collect(),
            names: layout.columns.iter().map(|c| c.name.clone()).collect(),
            rows: 0,
        })
    }

    /// Writes the buffered rows as one row group.
    fn flush(&mut self) -> Result<()> {
        if self.rows == 0 {
            return Ok(());
        }
        let path = self.path.clone();
        let fail = |e: parquet::errors::ParquetError| file_error(&path, e);
        let mut group = self.writer.next_row_group().map_err(fail)?;
        for times in &self.times {
            let Some(mut column) = group.next_column().map_err(fail)? else {
                return Err(file_error(
                    &path,
                    "the schema has fewer columns than the table",
                ));
            };
            column
                .typed::<Int64Type>()
                .write_batch(times, None, None)
                .map_err(fail)?;
            column.close().map_err(fail)?;
        }
        for buffer in &self.columns {
            let Some(mut column) = group.next_column().map_err(fail)? else {
                return Err(file_error(
                    &path,
                    "the schema has fewer columns than the table",
                ));
            };
            let defs = buffer.defs.as_deref();
            match &buffer.values {
                Values::Null => column.typed::<Int32Type>().write_batch(&[], defs, None),
                Values::Bool(v) => column.typed::<BoolType>().write_batch(v, defs, None),
                Values::Int(v) => column.typed::<Int64Type>().write_batch(v, defs, None),
                Values::Float(v) => column.typed::<DoubleType>().write_batch(v, defs, None),
                Values::Text(v) => column.typed::<ByteArrayType>().write_batch(v, defs, None),
            }
            .map_err(fail)?;
            column.close().map_err(fail)?;
        }
        group.close().map_err(fail)?;
        for times in &mut self.times {
            times.clear();
        }
        for buffer in &mut self.columns {
            buffer.clear();
        }
        self.rows = 0;
        Ok(())
    }
}

impl TableSink for ParquetTable {
    fn row(&mut self, times: RowTimes, cells: &[Cell]) -> Result<()> {
        let as_i64 = |ns: u64, what: &str| {
            i64::try_from(ns).map_err(|_| {
                file_error(
                    &self.path,
                    format!("a {what} of {ns} ns is beyond the INT64 of the time columns"),
                )
            })
        };
        let log = as_i64(times.log_time_ns, "log time")?;
        let publish = as_i64(times.publish_time_ns, "publish time")?;
        self.times[0].push(log);
        self.times[1].push(publish);
        self.times[2].push(i64::from(times.sequence));
        for ((buffer, cell), name) in self.columns.iter_mut().zip(cells).zip(&self.names) {
            if !buffer.push(cell) {
                return Err(file_error(
                    &self.path,
                    format!(
                        "column `{name}` at log time {}: a cell of the wrong type ({cell:?}); was the file changed during the export?",
                        times.log_time_ns
                    ),
                ));
            }
        }
        self.rows += 1;
        if self.rows >= ROW_GROUP_ROWS {
            self.flush()?;
        }
        Ok(())
    }

    fn finish(mut self: Box<Self>) -> Result<()> {
        self.flush()?;
        let path = self.path.clone();
        let buffered = self.writer.into_inner().map_err(|e| file_error(&path, e))?;
        let file = buffered
            .into_inner()
            .map_err(|e| Error::io(&path, e.into_error()))?;
        file.sync_all().map_err(|e| Error::io(&path, e))
    }
}
