//! `export`: a log's JSON channels as tables (Parquet, CSV or NDJSON), one file per topic
//! in an output directory written whole or not at all ([`crate::io::export`] has the
//! layout of the tables; docs/log-tools.md the user's view).

use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::error::Result;
use crate::io::LogFile;
use crate::io::export::{self, ExportOptions, ExportSummary, Format, Pass};
use crate::io::reader::ReadPolicy;
use crate::io::span::{TimeBound, span_of};
use crate::io::writer::PartialDir;
use crate::pipeline::progress::Progress;

/// What `export` is asked.
#[derive(Clone, Debug)]
pub struct ExportRequest {
    pub log: PathBuf,
    pub format: Format,
    /// Only these topics (empty: every JSON channel).
    pub topics: Vec<String>,
    pub start: Option<TimeBound>,
    pub end: Option<TimeBound>,
    /// The output directory; it must not exist.
    pub output: PathBuf,
    /// Read a damaged or cut-short log as far as it is intact.
    pub salvage: bool,
    /// Draw progress bars (on a terminal).
    pub progress: bool,
}

/// An export done: what was written and how long it took.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Exported {
    #[serde(flatten)]
    pub summary: ExportSummary,
    pub output: String,
    pub seconds: f64,
}

/// Runs an export.
pub fn export(request: &ExportRequest) -> Result<Exported> {
    let started = Instant::now();
    let policy = ReadPolicy::salvage_if(request.salvage);
    let log = LogFile::open_with(&request.log, policy)?;
    let span = span_of(&log, request.start, request.end)?;
    let options = ExportOptions {
        format: request.format,
        topics: request.topics.clone(),
        span,
    };
    let dir = PartialDir::create(&request.output, &[request.log.as_path()])?;
    let total = expected_messages(&log, &request.topics);
    let mut scan = Progress::counting("scanning", "messages", request.progress);
    let mut write = Progress::counting("exporting", "messages", request.progress);
    let mut rows = 0u64;
    let summary = export::export(&log, &options, dir.path(), &mut |pass, done| match pass {
        Pass::Scan => {
            rows = done;
            scan.update(done, total.max(done));
        }
        Pass::Write => {
            scan.finish();
            write.update(done, rows.max(done));
        }
    })?;
    scan.finish();
    write.finish();
    dir.commit()?;
    Ok(Exported {
        summary,
        output: request.output.display().to_string(),
        seconds: started.elapsed().as_secs_f64(),
    })
}

/// The messages of `topics` (every topic if empty) by the summary's statistics, for the
/// first pass's bar (0 when the log has none).
fn expected_messages(log: &LogFile, topics: &[String]) -> u64 {
    let Some(summary) = log.summary() else {
        return 0;
    };
    let Some(stats) = &summary.stats else {
        return 0;
    };
    if topics.is_empty() {
        return stats.message_count;
    }
    stats
        .channel_message_counts
        .iter()
        .filter(|(id, _)| {
            summary
                .channels
                .get(id)
                .is_some_and(|c| topics.contains(&c.topic))
        })
        .map(|(_, n)| n)
        .sum()
}

/// The table `export` prints.
pub fn table(exported: &Exported) -> String {
    use std::fmt::Write;
    let summary = &exported.summary;
    let mut s = String::new();
    for t in &summary.tables {
        let _ = writeln!(
            s,
            "  {:<32} {:>10} rows {:>4} columns  {}",
            t.topic,
            t.rows,
            t.columns.len() + summary.time_columns.len(),
            Path::new(&exported.output).join(&t.file).display()
        );
    }
    for k in &summary.skipped {
        let _ = writeln!(s, "  {:<32} not exported: {}", k.topic, k.reason);
    }
    let _ = writeln!(
        s,
        "exported {} rows of {} topics as {} into {} in {:.1} s",
        summary.rows(),
        summary.tables.len(),
        summary.format,
        exported.output,
        exported.seconds
    );
    s
}
