//! The harness's report: counts by outcome per command, per mutation kind and per base,
//! the time taken, and each failure with what reproduces it; failing mutants kept on disk
//! on request.

use std::collections::BTreeMap;
use std::fmt::Write;
use std::path::Path;
use std::time::Duration;

use super::bases::{Base, Setup};
use super::classify::Outcome;
use super::{Config, MutantResult, names};

fn table(title: &str, rows: &BTreeMap<String, BTreeMap<Outcome, usize>>) -> String {
    let mut s = String::new();
    let width = rows
        .keys()
        .map(String::len)
        .max()
        .unwrap_or(0)
        .max(title.len());
    let _ = write!(s, "| {title:width$} |");
    for o in Outcome::ALL {
        let _ = write!(s, " {} |", o.name());
    }
    let _ = write!(s, "\n|{}|", "-".repeat(width + 2));
    for o in Outcome::ALL {
        let _ = write!(s, "{}:|", "-".repeat(o.name().len() + 1));
    }
    s.push('\n');
    let mut total: BTreeMap<Outcome, usize> = BTreeMap::new();
    for (name, counts) in rows {
        let _ = write!(s, "| {name:width$} |");
        for o in Outcome::ALL {
            let n = counts.get(&o).copied().unwrap_or(0);
            *total.entry(o).or_default() += n;
            let _ = write!(s, " {n:>w$} |", w = o.name().len());
        }
        s.push('\n');
    }
    let _ = write!(s, "| {:width$} |", "all");
    for o in Outcome::ALL {
        let n = total.get(&o).copied().unwrap_or(0);
        let _ = write!(s, " {n:>w$} |", w = o.name().len());
    }
    s.push_str("\n\n");
    s
}

/// Mean and longest run of each command.
fn timings(results: &[MutantResult]) -> String {
    let mut per: BTreeMap<&str, (usize, f64, f64)> = BTreeMap::new();
    for c in results.iter().flat_map(|r| &r.commands) {
        let e = per.entry(c.label).or_default();
        e.0 += 1;
        e.1 += c.elapsed_s;
        e.2 = e.2.max(c.elapsed_s);
    }
    let mut s = String::from("| command | runs | mean | longest |\n|---|---:|---:|---:|\n");
    for (label, (n, sum, max)) in per {
        let _ = writeln!(
            s,
            "| {label} | {n} | {:.3} s | {max:.3} s |",
            sum / n as f64
        );
    }
    s.push('\n');
    s
}

/// The counts and the failures, as Markdown.
pub fn render(
    setup: &Setup,
    config: &Config,
    results: &[MutantResult],
    elapsed: Duration,
) -> String {
    let mut by_command: BTreeMap<String, BTreeMap<Outcome, usize>> = BTreeMap::new();
    let mut by_kind = by_command.clone();
    let mut by_base = by_command.clone();
    let mut runs = 0;
    for r in results {
        for c in &r.commands {
            runs += 1;
            let o = c.verdict.0;
            *by_command
                .entry(c.label.into())
                .or_default()
                .entry(o)
                .or_default() += 1;
            *by_kind
                .entry(r.kind.name().into())
                .or_default()
                .entry(o)
                .or_default() += 1;
            *by_base
                .entry(r.base.into())
                .or_default()
                .entry(o)
                .or_default() += 1;
        }
    }
    let mut s = String::new();
    let workers = config.workers;
    let _ = writeln!(
        s,
        "\nfuzz: {} mutants (seed {}), {runs} runs on {workers} workers in {:.1} s ({:.3} s per mutant)\n",
        results.len(),
        config.seed,
        elapsed.as_secs_f64(),
        elapsed.as_secs_f64() / results.len().max(1) as f64,
    );
    for b in &setup.bases {
        let _ = writeln!(
            s,
            "base {}: {} bytes, {} records, {} chunks",
            b.name,
            b.bytes.len(),
            b.layout.records.len(),
            b.layout.chunks.len()
        );
    }
    s.push('\n');
    s.push_str(&table("command", &by_command));
    s.push_str(&timings(results));
    s.push_str(&table("mutation", &by_kind));
    s.push_str(&table("base", &by_base));
    let failing: Vec<&MutantResult> = results
        .iter()
        .filter(|r| r.failures().next().is_some())
        .collect();
    let _ = writeln!(s, "{} mutants break the rule", failing.len());
    for r in failing {
        let _ = writeln!(
            s,
            "- mutant {} (GYROSTAR_FUZZ_SEED={} GYROSTAR_FUZZ_ONLY={}): {} {}: {}",
            r.index,
            config.seed,
            r.index,
            r.base,
            r.kind.name(),
            r.description
        );
        for c in r.failures() {
            let _ = writeln!(
                s,
                "    {}: {} — {}",
                c.label,
                c.verdict.0.name(),
                c.verdict.1
            );
        }
    }
    s
}

/// Keeps a failing mutant in `keep/mutant-INDEX`: the damaged log, the undamaged one it
/// runs beside, and a note of the mutation and the failing commands (run them there).
pub fn keep(
    setup: &Setup,
    config: &Config,
    base: &Base,
    result: &MutantResult,
    bytes: &[u8],
    keep: &Path,
) {
    let dir = keep.join(format!("mutant-{}", result.index));
    std::fs::create_dir_all(&dir).expect("keep directory");
    let (damaged, other) = names(base.role);
    std::fs::write(dir.join(damaged), bytes).expect("keep mutant");
    std::fs::copy(setup.counterpart(base.role), dir.join(other)).expect("keep counterpart");
    let mut note = format!(
        "mutant {} of seed {}: {} {}\n{}\n\n",
        result.index,
        config.seed,
        base.name,
        result.kind.name(),
        result.description
    );
    for c in result.failures() {
        let _ = writeln!(
            note,
            "{}: {} — {}\n  cd {} && gyrostar {}\n",
            c.label,
            c.verdict.0.name(),
            c.verdict.1,
            dir.display(),
            c.args.join(" ")
        );
    }
    std::fs::write(dir.join("README.txt"), note).expect("keep note");
}
