//! A Parquet file of plain columns, written a row group at a time and whole or not at
//! all (to `OUT.partial`, renamed when finished): `INT64`, `DOUBLE`, and labels (a
//! `STRING` column of a few names, given as indices into them, dictionary-encoded).
//! For the pointing tables (`gyrostar pointing`), whose rows come in blocks, and the
//! campaign tables (`gyrostar campaign merge`).

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use parquet::basic::{Compression, Encoding, LogicalType, Repetition, Type as Physical, ZstdLevel};
use parquet::data_type::{ByteArray, ByteArrayType, DoubleType, Int64Type};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::{EnabledStatistics, WriterProperties};
use parquet::file::writer::SerializedFileWriter;
use parquet::schema::types::Type;

use crate::error::{Error, Result};
use crate::io::export::file_error;
use crate::io::writer::{abandon_partial, commit_partial, create_partial, refuse_inputs};

/// A column's type.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ColumnKind {
    Int64,
    Double,
    /// Text from a fixed list of names.
    Label,
}

/// One column's values for a row group, in pieces written one after another.
pub enum ColumnData<'a> {
    Int64(Vec<&'a [i64]>),
    Double(Vec<&'a [f64]>),
    /// Indices into the labels the table was created with.
    Label(Vec<&'a [u32]>),
}

impl ColumnData<'_> {
    fn len(&self) -> usize {
        match self {
            ColumnData::Int64(v) => v.iter().map(|p| p.len()).sum(),
            ColumnData::Double(v) => v.iter().map(|p| p.len()).sum(),
            ColumnData::Label(v) => v.iter().map(|p| p.len()).sum(),
        }
    }
}

/// The table being written.
pub struct ColumnsParquet {
    output: PathBuf,
    partial: PathBuf,
    writer: Option<SerializedFileWriter<BufWriter<File>>>,
    kinds: Vec<ColumnKind>,
    labels: Vec<ByteArray>,
    rows: u64,
}

impl ColumnsParquet {
    /// Starts `output` (as `output.partial`), its schema named `schema_name`, with the
    /// columns `(name, kind)`, the labels of its label columns and key-value metadata;
    /// refuses to write over any of `inputs`. `zstd_level` 0 writes the pages
    /// uncompressed.
    pub fn create(
        output: &Path,
        inputs: &[&Path],
        schema_name: &str,
        columns: &[(&str, ColumnKind)],
        labels: &[String],
        metadata: Vec<(String, String)>,
        zstd_level: i32,
    ) -> Result<Self> {
        refuse_inputs(output, inputs)?;
        let schema = || -> parquet::errors::Result<Type> {
            let mut fields = Vec::with_capacity(columns.len());
            for &(name, kind) in columns {
                let (physical, logical) = match kind {
                    ColumnKind::Int64 => (Physical::INT64, None),
                    ColumnKind::Double => (Physical::DOUBLE, None),
                    ColumnKind::Label => (Physical::BYTE_ARRAY, Some(LogicalType::String)),
                };
                fields.push(Arc::new(
                    Type::primitive_type_builder(name, physical)
                        .with_repetition(Repetition::REQUIRED)
                        .with_logical_type(logical)
                        .build()?,
                ));
            }
            Type::group_type_builder(schema_name)
                .with_fields(fields)
                .build()
        };
        let schema = schema().map_err(|e| file_error(output, format!("the schema: {e}")))?;
        let compression = if zstd_level > 0 {
            Compression::ZSTD(ZstdLevel::try_new(zstd_level).map_err(|e| file_error(output, e))?)
        } else {
            Compression::UNCOMPRESSED
        };
        let mut properties = WriterProperties::builder()
            .set_compression(compression)
            .set_dictionary_enabled(false)
            .set_max_row_group_row_count(None)
            .set_created_by(concat!("gyrostar ", env!("CARGO_PKG_VERSION")).to_string())
            .set_key_value_metadata(Some(
                metadata
                    .into_iter()
                    .map(|(k, v)| KeyValue::new(k, v))
                    .collect(),
            ));
        for &(name, kind) in columns {
            match kind {
                ColumnKind::Label => {
                    properties = properties.set_column_dictionary_enabled(name.into(), true);
                }
                // Row-group bounds of the time and label columns (for readers' filters);
                // none of the angles, which nobody filters on and which cost time to keep.
                ColumnKind::Double => {
                    properties = properties
                        .set_column_statistics_enabled(name.into(), EnabledStatistics::None);
                    // The bytes of each significance together: the exponents and the
                    // leading mantissa bytes then compress (a fifth smaller, no slower).
                    properties =
                        properties.set_column_encoding(name.into(), Encoding::BYTE_STREAM_SPLIT);
                }
                ColumnKind::Int64 => {}
            }
        }
        let (partial, file) = create_partial(output)?;
        let writer = SerializedFileWriter::new(
            BufWriter::with_capacity(1 << 20, file),
            Arc::new(schema),
            Arc::new(properties.build()),
        );
        let writer = match writer {
            Ok(w) => w,
            Err(e) => {
                abandon_partial(&partial);
                return Err(file_error(output, e));
            }
        };
        Ok(ColumnsParquet {
            output: output.to_path_buf(),
            partial,
            writer: Some(writer),
            kinds: columns.iter().map(|c| c.1).collect(),
            labels: labels
                .iter()
                .map(|l| ByteArray::from(l.as_bytes().to_vec()))
                .collect(),
            rows: 0,
        })
    }

    /// Rows written so far.
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// Writes one row group (every column the same length; nothing for none).
    pub fn write_group(&mut self, data: &[ColumnData<'_>]) -> Result<()> {
        let result = self.try_write_group(data);
        if result.is_err() {
            self.abandon();
        }
        result
    }

    fn try_write_group(&mut self, data: &[ColumnData<'_>]) -> Result<()> {
        let output = self.output.clone();
        let fail = |e: parquet::errors::ParquetError| file_error(&output, e);
        let rows = data.first().map_or(0, ColumnData::len);
        if data.len() != self.kinds.len() || data.iter().any(|d| d.len() != rows) {
            return Err(file_error(&output, "columns of unequal length or number"));
        }
        if rows == 0 {
            return Ok(());
        }
        let Some(writer) = self.writer.as_mut() else {
            return Err(file_error(
                &output,
                "the table was abandoned after an error",
            ));
        };
        let mut group = writer.next_row_group().map_err(fail)?;
        for d in data {
            let Some(mut column) = group.next_column().map_err(fail)? else {
                return Err(file_error(&output, "more columns than the schema"));
            };
            match d {
                ColumnData::Int64(pieces) => {
                    let w = column.typed::<Int64Type>();
                    for p in pieces {
                        w.write_batch(p, None, None).map_err(fail)?;
                    }
                }
                ColumnData::Double(pieces) => {
                    let w = column.typed::<DoubleType>();
                    for p in pieces {
                        w.write_batch(p, None, None).map_err(fail)?;
                    }
                }
                ColumnData::Label(pieces) => {
                    let w = column.typed::<ByteArrayType>();
                    let mut text = Vec::new();
                    for p in pieces {
                        text.clear();
                        for &i in *p {
                            let Some(label) = self.labels.get(i as usize) else {
                                return Err(file_error(&output, format!("label {i} is not known")));
                            };
                            text.push(label.clone());
                        }
                        w.write_batch(&text, None, None).map_err(fail)?;
                    }
                }
            }
            column.close().map_err(fail)?;
        }
        group.close().map_err(fail)?;
        self.rows += rows as u64;
        Ok(())
    }

    fn abandon(&mut self) {
        self.writer = None;
        abandon_partial(&self.partial);
    }

    /// Closes the file and moves it into place.
    pub fn finish(mut self) -> Result<()> {
        let Some(writer) = self.writer.take() else {
            return Err(file_error(
                &self.output,
                "the table was abandoned after an error",
            ));
        };
        let closed = writer
            .into_inner()
            .map_err(|e| file_error(&self.output, e))
            .and_then(|buffered| {
                let file = buffered
                    .into_inner()
                    .map_err(|e| Error::io(&self.partial, e.into_error()))?;
                file.sync_all().map_err(|e| Error::io(&self.partial, e))
            });
        match closed {
            Ok(()) => commit_partial(&self.partial, &self.output),
            Err(e) => {
                abandon_partial(&self.partial);
                Err(e)
            }
        }
    }
}

impl Drop for ColumnsParquet {
    fn drop(&mut self) {
        if self.writer.is_some() {
            self.abandon();
        }
    }
}
