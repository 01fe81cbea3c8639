//! JSON channels as tables: one table per topic, one row per message, in Parquet, CSV or
//! NDJSON (`gyrostar export`, docs/log-tools.md).
//!
//! Every table starts with the message's `log_time_ns`, `publish_time_ns` (ns since the
//! Unix epoch) and `sequence`; then one column per leaf of the message's JSON, named by
//! its path: object keys joined by `.` (`timestamp.sec`), array elements by their index
//! (`rate_rad_s.0`). A message that is a bare value has one column, `value`. A leaf a
//! message lacks, or holds as `null`, is a null cell.
//!
//! A column's type is the join of every value it holds over the export: integers (those
//! that fit an `i64`) → `int`; any non-integer number (or an integer beyond `i64`) →
//! `float`; booleans → `bool`; strings, or a mix of booleans or strings with anything
//! else → `text` (numbers then as their JSON text); only nulls → `null` (an all-null
//! text column). Tables are therefore written in two passes over the log — the first
//! finds the columns and their types, the second writes the rows — each streamed: a
//! pass holds one batch of messages at a time and each table one row group, so memory
//! does not grow with the log. The messages of a batch are decoded in parallel and
//! written in file order, so the output does not depend on the thread count.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::fmt;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use rayon::prelude::*;
use serde::Serialize;

use crate::error::{Error, Result};
use crate::io::LogFile;
use crate::io::span::Span;
use crate::model::time::Timestamp;

pub mod csv;
pub mod ndjson;
pub mod parquet;

/// The columns every table starts with.
pub const TIME_COLUMNS: [&str; 3] = ["log_time_ns", "publish_time_ns", "sequence"];

/// The column of a message that is a bare value (not an object or array).
pub const BARE_VALUE_COLUMN: &str = "value";

/// The messages decoded together (a pass holds one such batch at a time).
const BATCH_MESSAGES: usize = 16_384;

/// The bytes of message data a batch holds at most.
const BATCH_BYTES: usize = 32 << 20;

/// A table format.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Format {
    Parquet,
    Csv,
    Ndjson,
}

impl Format {
    /// The file name extension.
    pub fn extension(self) -> &'static str {
        match self {
            Format::Parquet => "parquet",
            Format::Csv => "csv",
            Format::Ndjson => "ndjson",
        }
    }
}

impl FromStr for Format {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "parquet" => Ok(Format::Parquet),
            "csv" => Ok(Format::Csv),
            "ndjson" | "jsonl" => Ok(Format::Ndjson),
            _ => Err(format!(
                "`{s}` is not a table format: parquet, csv or ndjson"
            )),
        }
    }
}

impl fmt::Display for Format {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.extension())
    }
}

/// A column's type: the join of the values it holds (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Kind {
    Null,
    Bool,
    Int,
    Float,
    Text,
}

impl Kind {
    /// The type that holds both.
    pub fn join(self, other: Kind) -> Kind {
        use Kind::*;
        match (self, other) {
            (a, b) if a == b => a,
            (Null, x) | (x, Null) => x,
            (Int, Float) | (Float, Int) => Float,
            _ => Text,
        }
    }
}

/// One value of a row.
#[derive(Clone, Debug, PartialEq)]
pub enum Cell {
    Null,
    Bool(bool),
    Int(i64),
    Float(f64),
    Text(String),
}

impl Cell {
    /// The cell's kind.
    pub fn kind(&self) -> Kind {
        match self {
            Cell::Null => Kind::Null,
            Cell::Bool(_) => Kind::Bool,
            Cell::Int(_) => Kind::Int,
            Cell::Float(_) => Kind::Float,
            Cell::Text(_) => Kind::Text,
        }
    }

    /// The cell as the text a `text` column holds (numbers as their shortest JSON text);
    /// `None` for a null.
    pub fn text(&self) -> Option<String> {
        match self {
            Cell::Null => None,
            Cell::Bool(b) => Some(b.to_string()),
            Cell::Int(i) => Some(i.to_string()),
            Cell::Float(x) => Some(float_text(*x)),
            Cell::Text(s) => Some(s.clone()),
        }
    }

    /// The cell as a float (`float` columns hold integers too).
    pub fn float(&self) -> Option<f64> {
        match self {
            Cell::Int(i) => Some(*i as f64),
            Cell::Float(x) => Some(*x),
            _ => None,
        }
    }
}

/// The shortest text that reads back as `x` (JSON's form: `0.1`, `1e-300`, `3.0`).
pub fn float_text(x: f64) -> String {
    serde_json::Number::from_f64(x).map_or_else(|| x.to_string(), |n| n.to_string())
}

/// Visits every leaf of the JSON document `data` with its dotted path (see the module
/// docs), in the document's order, without building the document.
pub fn for_each_leaf(data: &[u8], visit: &mut dyn FnMut(&str, Cell)) -> serde_json::Result<()> {
    use serde::de::DeserializeSeed;
    let mut path = String::new();
    let mut de = serde_json::Deserializer::from_slice(data);
    Node {
        path: &mut path,
        visit,
    }
    .deserialize(&mut de)?;
    de.end()
}

/// One node of a document being flattened: its path, and where its leaves go.
struct Node<'p, 'v> {
    path: &'p mut String,
    visit: &'v mut dyn FnMut(&str, Cell),
}

impl Node<'_, '_> {
    fn leaf(self, cell: Cell) {
        if self.path.is_empty() {
            (self.visit)(BARE_VALUE_COLUMN, cell);
        } else {
            (self.visit)(self.path, cell);
        }
    }

    /// The child `key`: the path extended while `f` runs.
    fn child<T>(&mut self, key: &dyn fmt::Display, f: impl FnOnce(Node<'_, '_>) -> T) -> T {
        use std::fmt::Write;
        let len = self.path.len();
        if len > 0 {
            self.path.push('.');
        }
        let _ = write!(self.path, "{key}");
        let out = f(Node {
            path: self.path,
            visit: self.visit,
        });
        self.path.truncate(len);
        out
    }
}

impl<'de> serde::de::DeserializeSeed<'de> for Node<'_, '_> {
    type Value = ();

    fn deserialize<D: serde::Deserializer<'de>>(self, d: D) -> std::result::Result<(), D::Error> {
        d.deserialize_any(self)
    }
}

impl<'de> serde::de::Visitor<'de> for Node<'_, '_> {
    type Value = ();

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("a JSON value")
    }

    fn visit_unit<E>(self) -> std::result::Result<(), E> {
        self.leaf(Cell::Null);
        Ok(())
    }

    fn visit_none<E>(self) -> std::result::Result<(), E> {
        self.leaf(Cell::Null);
        Ok(())
    }

    fn visit_bool<E>(self, v: bool) -> std::result::Result<(), E> {
        self.leaf(Cell::Bool(v));
        Ok(())
    }

    fn visit_i64<E>(self, v: i64) -> std::result::Result<(), E> {
        self.leaf(Cell::Int(v));
        Ok(())
    }

    fn visit_u64<E>(self, v: u64) -> std::result::Result<(), E> {
        self.leaf(i64::try_from(v).map_or(Cell::Float(v as f64), Cell::Int));
        Ok(())
    }

    fn visit_f64<E>(self, v: f64) -> std::result::Result<(), E> {
        self.leaf(Cell::Float(v));
        Ok(())
    }

    fn visit_str<E>(self, v: &str) -> std::result::Result<(), E> {
        self.leaf(Cell::Text(v.to_string()));
        Ok(())
    }

    fn visit_string<E>(self, v: String) -> std::result::Result<(), E> {
        self.leaf(Cell::Text(v));
        Ok(())
    }

    fn visit_seq<A: serde::de::SeqAccess<'de>>(
        mut self,
        mut seq: A,
    ) -> std::result::Result<(), A::Error> {
        let mut i = 0usize;
        loop {
            let more = self.child(&i, |node| seq.next_element_seed(node))?;
            if more.is_none() {
                return Ok(());
            }
            i += 1;
        }
    }

    fn visit_map<A: serde::de::MapAccess<'de>>(
        mut self,
        mut map: A,
    ) -> std::result::Result<(), A::Error> {
        while let Some(key) = map.next_key::<std::borrow::Cow<'de, str>>()? {
            self.child(&key, |node| map.next_value_seed(node))?;
        }
        Ok(())
    }
}

/// One column of a table.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Column {
    pub name: String,
    #[serde(rename = "type")]
    pub kind: Kind,
    /// Whether some row has no value (the leaf absent or `null`).
    pub nullable: bool,
}

/// A table's columns, as the first pass finds them.
#[derive(Clone, Debug, Default)]
pub struct Layout {
    /// The message columns, in order of first appearance (after [`TIME_COLUMNS`]).
    pub columns: Vec<Column>,
    index: HashMap<String, usize>,
    /// How many rows hold a value in each column.
    present: Vec<u64>,
    pub rows: u64,
}

impl Layout {
    /// Adds one message's leaves.
    fn observe(&mut self, leaves: &[(String, Kind)]) {
        self.rows += 1;
        for (name, kind) in leaves {
            let i = match self.index.get(name) {
                Some(&i) => i,
                None => {
                    self.index.insert(name.clone(), self.columns.len());
                    self.columns.push(Column {
                        name: name.clone(),
                        kind: Kind::Null,
                        nullable: false,
                    });
                    self.present.push(0);
                    self.columns.len() - 1
                }
            };
            self.columns[i].kind = self.columns[i].kind.join(*kind);
            if *kind != Kind::Null {
                self.present[i] += 1;
            }
        }
    }

    /// Marks the columns some row lacks.
    fn settle(&mut self) {
        for (column, &present) in self.columns.iter_mut().zip(&self.present) {
            column.nullable = present < self.rows;
        }
    }

    /// The column of `name`.
    pub fn column_of(&self, name: &str) -> Option<usize> {
        self.index.get(name).copied()
    }
}

/// A row's time columns.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RowTimes {
    pub log_time_ns: u64,
    pub publish_time_ns: u64,
    pub sequence: u32,
}

/// Where one table's rows go.
pub trait TableSink {
    /// Writes one row: the time columns and one cell per column of the layout.
    fn row(&mut self, times: RowTimes, cells: &[Cell]) -> Result<()>;
    /// Writes what is buffered and closes the file.
    fn finish(self: Box<Self>) -> Result<()>;
}

/// What to export.
#[derive(Clone, Debug)]
pub struct ExportOptions {
    pub format: Format,
    /// Only these topics (empty: every JSON channel).
    pub topics: Vec<String>,
    pub span: Span,
}

/// One table written.
#[derive(Clone, Debug, Serialize)]
pub struct TableSummary {
    pub topic: String,
    /// The channel's schema name.
    pub schema: String,
    /// The file, relative to the output directory.
    pub file: String,
    pub rows: u64,
    /// The message columns (after the time columns).
    pub columns: Vec<Column>,
}

/// A channel not exported, and why.
#[derive(Clone, Debug, Serialize)]
pub struct Skipped {
    pub topic: String,
    pub reason: String,
}

/// What an export wrote (also the output directory's `export.json`).
#[derive(Clone, Debug, Serialize)]
pub struct ExportSummary {
    pub log: String,
    pub format: Format,
    /// The time columns every table starts with.
    pub time_columns: Vec<String>,
    /// The span's bounds in ns since the Unix epoch (absent: open).
    pub start_ns: Option<u64>,
    pub end_ns: Option<u64>,
    pub tables: Vec<TableSummary>,
    pub skipped: Vec<Skipped>,
    /// What the read left out (damage under `--salvage`, undeclared channel ids).
    pub warnings: Vec<String>,
}

impl ExportSummary {
    /// The rows written over every table.
    pub fn rows(&self) -> u64 {
        self.tables.iter().map(|t| t.rows).sum()
    }
}

/// Which pass a progress report is about.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Pass {
    /// Finding the columns.
    Scan,
    /// Writing the rows.
    Write,
}

/// A channel being exported (its layout is kept beside, in the same order).
struct Table {
    topic: String,
    schema: String,
}

/// A batch of messages of kept tables: their data in one buffer.
#[derive(Default)]
struct Batch {
    data: Vec<u8>,
    items: Vec<(usize, RowTimes, Range<usize>)>,
}

impl Batch {
    fn is_full(&self) -> bool {
        self.items.len() >= BATCH_MESSAGES || self.data.len() >= BATCH_BYTES
    }

    fn clear(&mut self) {
        self.data.clear();
        self.items.clear();
    }
}

/// The error for a message that is not JSON.
fn not_json(log: &LogFile, topic: &str, t: u64, e: &serde_json::Error) -> Error {
    Error::Decode {
        path: log.path().to_path_buf(),
        topic: topic.to_string(),
        log_time: Timestamp::from_nanos(t),
        field: String::new(),
        reason: format!("the message is not JSON: {e}"),
    }
}

/// The leaves of one message, with their kinds; a leaf named as a time column is an error.
fn leaves_of(log: &LogFile, topic: &str, t: u64, data: &[u8]) -> Result<Vec<(String, Kind)>> {
    let mut leaves = Vec::new();
    for_each_leaf(data, &mut |path, cell| {
        leaves.push((path.to_string(), cell.kind()))
    })
    .map_err(|e| not_json(log, topic, t, &e))?;
    if let Some((name, _)) = leaves
        .iter()
        .find(|(name, _)| TIME_COLUMNS.contains(&name.as_str()))
    {
        return Err(Error::Decode {
            path: log.path().to_path_buf(),
            topic: topic.to_string(),
            log_time: Timestamp::from_nanos(t),
            field: name.clone(),
            reason: format!(
                "a message field has the name of a time column ({}): the table cannot hold both",
                TIME_COLUMNS.join(", ")
            ),
        });
    }
    Ok(leaves)
}

/// The cells of one message in `layout`'s columns.
fn cells_of(log: &LogFile, topic: &str, t: u64, data: &[u8], layout: &Layout) -> Result<Vec<Cell>> {
    let mut cells = vec![Cell::Null; layout.columns.len()];
    let mut unknown = None;
    for_each_leaf(data, &mut |path, cell| match layout.column_of(path) {
        Some(i) => cells[i] = cell,
        None => unknown = Some(path.to_string()),
    })
    .map_err(|e| not_json(log, topic, t, &e))?;
    if let Some(field) = unknown {
        // The first pass saw every message: the file changed between the passes.
        return Err(Error::Decode {
            path: log.path().to_path_buf(),
            topic: topic.to_string(),
            log_time: Timestamp::from_nanos(t),
            field,
            reason: "a field the first pass did not see (was the file changed during the export?)"
                .into(),
        });
    }
    Ok(cells)
}

/// The channels to export, by channel id, as the passes find them; the asked topics
/// checked against the log's.
struct Selection<'a> {
    log: &'a LogFile,
    options: &'a ExportOptions,
    asked: BTreeSet<String>,
    /// Channel id → table index, or None for a channel left out.
    by_channel: HashMap<u16, Option<usize>>,
    tables: Vec<Table>,
    skipped: BTreeMap<String, String>,
}

impl<'a> Selection<'a> {
    fn new(log: &'a LogFile, options: &'a ExportOptions) -> Result<Self> {
        let asked: BTreeSet<String> = options.topics.iter().cloned().collect();
        log.require_topics(&options.topics)?;
        Ok(Selection {
            log,
            options,
            asked,
            by_channel: HashMap::new(),
            tables: Vec::new(),
            skipped: BTreeMap::new(),
        })
    }

    /// The table of a message's channel, deciding on its first message.
    fn table_of(&mut self, channel: &mcap::Channel<'_>) -> Result<Option<usize>> {
        if let Some(&known) = self.by_channel.get(&channel.id) {
            return Ok(known);
        }
        let topic = channel.topic.as_str();
        let wanted = self.asked.is_empty() || self.asked.contains(topic);
        let decided = if !wanted {
            None
        } else if channel.message_encoding != "json" {
            let reason = format!(
                "message encoding `{}`: export reads JSON channels only",
                channel.message_encoding
            );
            if self.asked.contains(topic) {
                return Err(Error::Config {
                    field: "--topics".into(),
                    reason: format!("{}: topic {topic}: {reason}", self.log.path().display()),
                });
            }
            self.skipped.insert(topic.to_string(), reason);
            None
        } else if let Some(i) = self.tables.iter().position(|t| t.topic == topic) {
            // Two channels of one topic: one table.
            Some(i)
        } else {
            self.tables.push(Table {
                topic: topic.to_string(),
                schema: channel
                    .schema
                    .as_ref()
                    .map(|s| s.name.clone())
                    .unwrap_or_default(),
            });
            Some(self.tables.len() - 1)
        };
        self.by_channel.insert(channel.id, decided);
        Ok(decided)
    }

    /// Streams the kept messages of the span in batches into `take`.
    fn stream(
        &mut self,
        progress: &mut dyn FnMut(u64),
        take: &mut dyn FnMut(&Self, &Batch) -> Result<()>,
    ) -> Result<Vec<String>> {
        let mut batch = Batch::default();
        let mut done = 0u64;
        let span = self.options.span;
        let log = self.log;
        let report = log.for_each_message(|m| {
            if !span.contains(m.log_time.as_nanos()) {
                return Ok(());
            }
            let Some(table) = self.table_of(m.channel)? else {
                return Ok(());
            };
            let start = batch.data.len();
            batch.data.extend_from_slice(m.data);
            let times = RowTimes {
                log_time_ns: m.log_time.as_nanos(),
                publish_time_ns: m.publish_time.as_nanos(),
                sequence: m.sequence,
            };
            batch.items.push((table, times, start..batch.data.len()));
            if batch.is_full() {
                take(self, &batch)?;
                done += batch.items.len() as u64;
                progress(done);
                batch.clear();
            }
            Ok(())
        })?;
        if !batch.items.is_empty() {
            take(self, &batch)?;
            done += batch.items.len() as u64;
            progress(done);
        }
        Ok(report.findings)
    }
}

/// The sink of `format` for a table of `layout` at `path`.
pub fn open_sink(
    format: Format,
    path: &Path,
    topic: &str,
    layout: &Layout,
) -> Result<Box<dyn TableSink>> {
    match format {
        Format::Parquet => Ok(Box::new(parquet::ParquetTable::create(
            path, topic, layout,
        )?)),
        Format::Csv => Ok(Box::new(csv::CsvTable::create(path, layout)?)),
        Format::Ndjson => Ok(Box::new(ndjson::NdjsonTable::create(path, layout)?)),
    }
}

/// The file name of `topic`'s table: the topic without its leading `/`, `/` as `.`,
/// any character but letters, digits, `_`, `-` and `.` as `_`; a name already taken
/// gets `-2`, `-3`, ….
pub fn file_name_of(topic: &str, extension: &str, taken: &mut BTreeSet<String>) -> String {
    let mut stem: String = topic
        .trim_start_matches('/')
        .chars()
        .map(|c| match c {
            '/' => '.',
            c if c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.') => c,
            _ => '_',
        })
        .collect();
    if stem.is_empty() || stem.starts_with('.') {
        stem.insert(0, '_');
    }
    let mut name = format!("{stem}.{extension}");
    let mut n = 2;
    while taken.contains(&name) || name == EXPORT_MANIFEST {
        name = format!("{stem}-{n}.{extension}");
        n += 1;
    }
    taken.insert(name.clone());
    name
}

/// The summary file every export directory holds.
pub const EXPORT_MANIFEST: &str = "export.json";

/// Exports `log`'s JSON channels into the directory `dir` (which exists and is empty):
/// one file per topic and the summary [`EXPORT_MANIFEST`]. `progress` hears each pass's
/// messages done.
pub fn export(
    log: &LogFile,
    options: &ExportOptions,
    dir: &Path,
    progress: &mut dyn FnMut(Pass, u64),
) -> Result<ExportSummary> {
    let mut selection = Selection::new(log, options)?;
    // Pass 1: the columns, updated in file order (so their order is the file's).
    let mut layouts: Vec<Layout> = Vec::new();
    let mut warnings = selection.stream(&mut |n| progress(Pass::Scan, n), &mut |sel, batch| {
        let leaves: Vec<Result<Vec<(String, Kind)>>> = batch
            .items
            .par_iter()
            .map(|(table, times, range)| {
                leaves_of(
                    log,
                    &sel.tables[*table].topic,
                    times.log_time_ns,
                    &batch.data[range.clone()],
                )
            })
            .collect();
        layouts.resize_with(sel.tables.len(), Layout::default);
        for (item, leaves) in batch.items.iter().zip(leaves) {
            layouts[item.0].observe(&leaves?);
        }
        Ok(())
    })?;
    layouts.resize_with(selection.tables.len(), Layout::default);
    for layout in &mut layouts {
        layout.settle();
    }
    for topic in &selection.asked {
        if !selection.tables.iter().any(|t| &t.topic == topic)
            && !selection.skipped.contains_key(topic)
        {
            selection
                .skipped
                .insert(topic.clone(), "no messages in the span".into());
        }
    }
    // Pass 2: the rows.
    let mut taken = BTreeSet::new();
    let files: Vec<String> = selection
        .tables
        .iter()
        .map(|t| file_name_of(&t.topic, options.format.extension(), &mut taken))
        .collect();
    let mut sinks: Vec<Box<dyn TableSink>> = Vec::with_capacity(files.len());
    for ((table, layout), file) in selection.tables.iter().zip(&layouts).zip(&files) {
        sinks.push(open_sink(
            options.format,
            &dir.join(file),
            &table.topic,
            layout,
        )?);
    }
    let second = selection.stream(&mut |n| progress(Pass::Write, n), &mut |sel, batch| {
        let rows: Vec<Result<Vec<Cell>>> = batch
            .items
            .par_iter()
            .map(|(table, times, range)| {
                let topic = &sel.tables[*table].topic;
                let data = &batch.data[range.clone()];
                cells_of(log, topic, times.log_time_ns, data, &layouts[*table])
            })
            .collect();
        for ((table, times, _), cells) in batch.items.iter().zip(rows) {
            sinks[*table].row(*times, &cells?)?;
        }
        Ok(())
    })?;
    for finding in second {
        if !warnings.contains(&finding) {
            warnings.push(finding);
        }
    }
    for sink in sinks {
        sink.finish()?;
    }
    let span = options.span;
    let summary = ExportSummary {
        log: log.path().display().to_string(),
        format: options.format,
        time_columns: TIME_COLUMNS.iter().map(|s| s.to_string()).collect(),
        start_ns: span.start(),
        end_ns: span.end(),
        tables: selection
            .tables
            .iter()
            .zip(&layouts)
            .zip(files)
            .map(|((t, layout), file)| TableSummary {
                topic: t.topic.clone(),
                schema: t.schema.clone(),
                file,
                rows: layout.rows,
                columns: layout.columns.clone(),
            })
            .collect(),
        skipped: selection
            .skipped
            .into_iter()
            .map(|(topic, reason)| Skipped { topic, reason })
            .collect(),
        warnings,
    };
    let manifest = serde_json::to_vec_pretty(&summary).map_err(|e| Error::Config {
        field: EXPORT_MANIFEST.into(),
        reason: e.to_string(),
    })?;
    let path = dir.join(EXPORT_MANIFEST);
    std::fs::write(&path, manifest).map_err(|e| Error::io(path, e))?;
    Ok(summary)
}

/// A file error in `path`.
pub(crate) fn file_error(path: &Path, what: impl fmt::Display) -> Error {
    Error::io(PathBuf::from(path), std::io::Error::other(what.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn leaves(json: &str) -> Vec<(String, Cell)> {
        let mut out = Vec::new();
        for_each_leaf(json.as_bytes(), &mut |path, cell| {
            out.push((path.to_string(), cell))
        })
        .expect("json");
        out
    }

    #[test]
    fn leaves_keep_the_documents_order_with_dotted_paths_and_indexes() {
        let got = leaves(r#"{"z":1,"a":{"q":[0.5,{"k":"x"}],"n":null},"e":[],"o":{},"b":true}"#);
        let want = vec![
            ("z".to_string(), Cell::Int(1)),
            ("a.q.0".to_string(), Cell::Float(0.5)),
            ("a.q.1.k".to_string(), Cell::Text("x".into())),
            ("a.n".to_string(), Cell::Null),
            ("b".to_string(), Cell::Bool(true)),
        ];
        assert_eq!(got, want);
        assert_eq!(
            leaves("3.25"),
            vec![("value".to_string(), Cell::Float(3.25))]
        );
        assert_eq!(leaves("[7]"), vec![("0".to_string(), Cell::Int(7))]);
        // Beyond i64: a float; escapes in keys and strings are read.
        assert_eq!(
            leaves(r#"{"big":18446744073709551615,"k\"ey":"a\u00e9"}"#),
            vec![
                ("big".to_string(), Cell::Float(18446744073709551615.0)),
                ("k\"ey".to_string(), Cell::Text("aé".into())),
            ]
        );
        let mut sink = |_: &str, _: Cell| {};
        assert!(for_each_leaf(b"{\"a\":1} trailing", &mut sink).is_err());
        assert!(for_each_leaf(b"{\"a\":", &mut sink).is_err());
    }

    #[test]
    fn floats_read_back_to_the_bit() {
        for x in [
            0.1,
            1e-300,
            0.00580050809100224,
            -77.84998981760249,
            1.0 / 3.0,
        ] {
            let text = format!("{{\"x\":{}}}", float_text(x));
            match &leaves(&text)[..] {
                [(_, Cell::Float(y))] => assert_eq!(y.to_bits(), x.to_bits(), "{text}"),
                other => panic!("{text}: {other:?}"),
            }
        }
    }

    #[test]
    fn kinds_join_to_the_type_that_holds_both() {
        use Kind::*;
        assert_eq!(Int.join(Float), Float);
        assert_eq!(Float.join(Int), Float);
        assert_eq!(Null.join(Bool), Bool);
        assert_eq!(Int.join(Null), Int);
        assert_eq!(Bool.join(Int), Text);
        assert_eq!(Text.join(Float), Text);
        assert_eq!(Null.join(Null), Null);
        let mut layout = Layout::default();
        layout.observe(&[("a".into(), Int), ("b".into(), Null)]);
        layout.observe(&[("a".into(), Float), ("c".into(), Bool)]);
        layout.settle();
        let got: Vec<(&str, Kind, bool)> = layout
            .columns
            .iter()
            .map(|c| (c.name.as_str(), c.kind, c.nullable))
            .collect();
        assert_eq!(
            got,
            vec![("a", Float, false), ("b", Null, true), ("c", Bool, true)]
        );
    }

    #[test]
    fn file_names_follow_the_topic_and_never_collide() {
        let mut taken = BTreeSet::new();
        assert_eq!(file_name_of("/gyro/A", "csv", &mut taken), "gyro.A.csv");
        assert_eq!(file_name_of("gyro.A", "csv", &mut taken), "gyro.A-2.csv");
        assert_eq!(file_name_of("/a b/ü", "csv", &mut taken), "a_b._.csv");
        assert_eq!(file_name_of("/", "csv", &mut taken), "_.csv");
        assert_eq!(file_name_of("/.hidden", "csv", &mut taken), "_.hidden.csv");
        assert_eq!(file_name_of("export", "json", &mut taken), "export-2.json");
    }
}
