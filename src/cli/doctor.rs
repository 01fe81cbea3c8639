//! `gyrostar doctor LOG [--json]`: what is wrong with a log, in plain words
//! ([`crate::io::doctor`]). The report goes to stdout in full, problems or not; the exit
//! status is 1 when it holds a problem (one line on stderr says so), 0 otherwise.

use std::path::PathBuf;

use crate::cli::print_json;
use crate::error::{Error, Result};
use crate::io::doctor::{DoctorReport, Severity};

/// Arguments of `gyrostar doctor`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The MCAP log to check.
    pub log: PathBuf,
    /// Print the findings as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Runs `gyrostar doctor`.
pub fn run(args: &Args) -> Result<()> {
    let report = crate::pipeline::doctor::doctor(&args.log, !args.json)?;
    if args.json {
        print_json(&report)?;
    } else {
        print!("{}", render(&report));
    }
    if report.passed {
        Ok(())
    } else {
        Err(Error::Unhealthy {
            path: args.log.clone(),
            problems: report.problems,
        })
    }
}

/// The human-readable report: one line per check, the findings, the channels checked, and
/// the verdict last.
pub fn render(report: &DoctorReport) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ = writeln!(s, "file: {}", report.file);
    let _ = writeln!(s, "checks:");
    for c in &report.checks {
        let outcome = match (c.passed, c.notes) {
            (false, _) => format!("FAILED ({} problem(s))", c.problems),
            (true, 0) => "ok".to_string(),
            (true, n) => format!("ok ({n} note(s))"),
        };
        let _ = writeln!(s, "  {:<11} {outcome:<22} {}", c.check.name(), c.checked);
    }
    for (severity, title) in [(Severity::Problem, "problems"), (Severity::Note, "notes")] {
        let mut found = report
            .findings
            .iter()
            .filter(|f| f.severity == severity)
            .peekable();
        if found.peek().is_some() {
            let _ = writeln!(s, "{title}:");
            for f in found {
                let _ = writeln!(s, "  - [{}] {}", f.check.name(), f.message);
            }
        }
    }
    if !report.channels.is_empty() {
        let _ = writeln!(s, "channels:");
        let width = report
            .channels
            .iter()
            .map(|c| c.topic.len())
            .max()
            .unwrap_or(0);
        for c in &report.channels {
            let state = if !c.validated {
                "not validated".to_string()
            } else if c.invalid + c.not_json == 0 {
                "valid".to_string()
            } else {
                format!("{} invalid", c.invalid + c.not_json)
            };
            let _ = writeln!(
                s,
                "  {:width$}  {:>9} msgs  {} [{}/{}]: {state}",
                c.topic, c.messages, c.schema, c.message_encoding, c.schema_encoding
            );
        }
    }
    let _ = writeln!(s, "verdict: {}", report.verdict);
    s
}
