//! `gyrostar info FILE`: in the manner of `mcap info` — channels with schema, counts,
//! rates, time span and the largest gap per channel, metadata and attachments.
//! `--json` gives the same as one JSON document.

use std::path::PathBuf;

use crate::cli::print_json;
use crate::error::Result;
use crate::io::LogFile;
use crate::io::inspect::{LogInfo, inspect};
use crate::io::reader::ReadPolicy;

/// Arguments of `gyrostar info`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The MCAP log to describe.
    pub file: PathBuf,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// Runs `gyrostar info`.
pub fn run(args: &Args) -> Result<()> {
    // `info` describes as much of a damaged file as is intact, and says what is not.
    let log = LogFile::open_with(&args.file, ReadPolicy::IntactPart)?;
    let info = inspect(&log)?;
    for warning in &info.warnings {
        eprintln!("warning: {warning}");
    }
    if args.json {
        print_json(&info)?;
    } else {
        print!("{}", render(&info));
    }
    Ok(())
}

/// The human-readable table.
pub fn render(info: &LogInfo) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ = writeln!(s, "file:        {}", info.file);
    let _ = writeln!(s, "library:     {}", info.library);
    if !info.profile.is_empty() {
        let _ = writeln!(s, "profile:     {}", info.profile);
    }
    let _ = writeln!(
        s,
        "complete:    {}",
        if info.complete {
            "yes"
        } else {
            "no (cut short or damaged: see the warnings)"
        }
    );
    let _ = writeln!(s, "messages:    {}", info.messages);
    let _ = writeln!(s, "duration:    {:.3} s", info.duration_s);
    if let (Some(a), Some(b)) = (&info.start, &info.end) {
        let _ = writeln!(
            s,
            "start:       {a} ({})",
            info.start_ns.unwrap_or_default()
        );
        let _ = writeln!(s, "end:         {b} ({})", info.end_ns.unwrap_or_default());
    }
    if info.chunks > 0 {
        let kinds: Vec<String> = info
            .compression
            .iter()
            .map(|(k, n)| format!("{k}: {n}"))
            .collect();
        let ratio = if info.compressed_bytes > 0 {
            info.uncompressed_bytes as f64 / info.compressed_bytes as f64
        } else {
            0.0
        };
        let _ = writeln!(
            s,
            "chunks:      {} ({}), {} B compressed, {} B uncompressed, ratio {ratio:.1}",
            info.chunks,
            kinds.join(", "),
            info.compressed_bytes,
            info.uncompressed_bytes
        );
    }
    let _ = writeln!(s, "channels:");
    let width = info
        .channels
        .iter()
        .map(|c| c.topic.len())
        .max()
        .unwrap_or(0);
    for c in &info.channels {
        let rate = c
            .rate_hz
            .map(|r| format!("{r:9.3} Hz"))
            .unwrap_or_else(|| "        - Hz".into());
        let gap = match (&c.largest_gap_s, &c.largest_gap_at) {
            (Some(g), Some(at)) => format!("  largest gap {g:.3} s at {at}"),
            _ => String::new(),
        };
        let order = if c.out_of_order > 0 {
            format!("  ({} out of order)", c.out_of_order)
        } else {
            String::new()
        };
        let _ = writeln!(
            s,
            "  {:width$}  {:>9} msgs  {rate}  {:.3} s  : {} [{}/{}]{gap}{order}",
            c.topic, c.messages, c.duration_s, c.schema, c.message_encoding, c.schema_encoding,
        );
    }
    match &info.reconstruct_needs {
        Some(needs) if needs.is_empty() => {
            let _ = writeln!(s, "reconstruct: the log holds what it needs");
        }
        Some(needs) => {
            let _ = writeln!(s, "reconstruct needs:");
            for need in needs {
                let _ = writeln!(s, "  - {need}");
            }
        }
        None => {}
    }
    let _ = writeln!(s, "metadata:");
    for m in &info.metadata {
        let _ = writeln!(s, "  {}:", m.name);
        for (k, v) in &m.record {
            let shown = if v.len() > 100 {
                format!("{}… ({} chars)", &v[..v.floor_char_boundary(100)], v.len())
            } else {
                v.clone()
            };
            let _ = writeln!(s, "    {k} = {shown}");
        }
    }
    let _ = writeln!(s, "attachments:");
    for a in &info.attachments {
        let _ = writeln!(s, "  {} ({}, {} B)", a.name, a.media_type, a.bytes);
    }
    s
}
