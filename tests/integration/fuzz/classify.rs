//! The rule, one run at a time: a command given a damaged log exits with a one-line
//! `gyrostar: error:` message, or writes what it writes for the undamaged log (decoded),
//! or — `info` only, which reads a damaged file as far as it is intact — names the damage
//! in a warning and reports only what the undamaged file holds. Anything else is a
//! failure: a panic, an abort (a signal, a failed allocation), a hang, a different
//! result without a warning, a different result the warning does not excuse, or an exit
//! without the error line.

use serde_json::Value;

use super::run::{Run, Status};

/// The outcome of one run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Outcome {
    CleanEqual,
    WarnedIntact,
    Error,
    Panic,
    Abort,
    Hang,
    SilentlyDifferent,
    WarnedDifferent,
    BadExit,
}

impl Outcome {
    pub const ALL: [Outcome; 9] = [
        Outcome::CleanEqual,
        Outcome::WarnedIntact,
        Outcome::Error,
        Outcome::Panic,
        Outcome::Abort,
        Outcome::Hang,
        Outcome::SilentlyDifferent,
        Outcome::WarnedDifferent,
        Outcome::BadExit,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Outcome::CleanEqual => "clean-equal",
            Outcome::WarnedIntact => "warned-intact",
            Outcome::Error => "error",
            Outcome::Panic => "panic",
            Outcome::Abort => "abort",
            Outcome::Hang => "hang",
            Outcome::SilentlyDifferent => "silently-different",
            Outcome::WarnedDifferent => "warned-different",
            Outcome::BadExit => "bad-exit",
        }
    }

    /// Whether the outcome breaks the rule.
    pub fn is_failure(self) -> bool {
        !matches!(
            self,
            Outcome::CleanEqual | Outcome::WarnedIntact | Outcome::Error
        )
    }
}

/// An outcome and the line that explains it.
pub type Verdict = (Outcome, String);

fn first_line_with<'a>(text: &'a str, needle: &str) -> Option<&'a str> {
    text.lines().find(|l| l.contains(needle))
}

/// The outcome of a run that did not exit 0; `None` when it did.
pub fn failed_run(run: &Run) -> Option<Verdict> {
    let stderr = &run.stderr;
    if run.status == Status::TimedOut {
        return Some((
            Outcome::Hang,
            format!("killed after {:.1} s", run.elapsed.as_secs_f64()),
        ));
    }
    if let Some(line) = first_line_with(stderr, "panicked at") {
        let next = stderr
            .lines()
            .skip_while(|l| !l.contains("panicked at"))
            .nth(1)
            .unwrap_or_default();
        return Some((Outcome::Panic, format!("{line} {next}")));
    }
    if run.status == Status::Exited(101) {
        return Some((Outcome::Panic, "exit code 101".into()));
    }
    if let Some(line) = first_line_with(stderr, "memory allocation of") {
        return Some((Outcome::Abort, line.to_string()));
    }
    match run.status {
        Status::Signal(signal) => Some((Outcome::Abort, format!("killed by signal {signal}"))),
        Status::Exited(0) => None,
        Status::Exited(code) => Some(
            match stderr.lines().find(|l| l.starts_with("gyrostar: error:")) {
                Some(line) if code == 1 => (Outcome::Error, line.to_string()),
                _ => (
                    Outcome::BadExit,
                    format!(
                        "exit code {code} without a `gyrostar: error:` line: {}",
                        stderr.lines().next().unwrap_or_default()
                    ),
                ),
            },
        ),
        Status::TimedOut => unreachable!("handled above"),
    }
}

/// A `warning:` line naming `file` that the undamaged run did not print.
pub fn new_warning(run: &Run, reference_stderr: &str, file: &str) -> Option<String> {
    run.stderr
        .lines()
        .find(|l| l.starts_with("warning:") && l.contains(file) && !reference_stderr.contains(*l))
        .map(str::to_string)
}

/// The verdict on a run that exited 0 with output `difference` (`None`: equal).
pub fn equal_or_not(difference: Option<String>, warning: Option<String>) -> Verdict {
    match (difference, warning) {
        (None, _) => (Outcome::CleanEqual, String::new()),
        (Some(d), None) => (Outcome::SilentlyDifferent, d),
        (Some(d), Some(w)) => (Outcome::WarnedDifferent, format!("{d}; {w}")),
    }
}

fn u64_of(v: &Value, key: &str) -> u64 {
    v[key].as_u64().unwrap_or(0)
}

/// Whether an `info --json` report of a damaged file describes only what the undamaged
/// file holds (`reference`): no channel, metadata record or attachment it lacks (leaving
/// some out is allowed), no more
/// messages per channel than it has, times within its span; `Err` says what is not.
pub fn intact_part(report: &Value, reference: &Value) -> Result<(), String> {
    // Withheld (empty) is not wrong: `info` leaves out the header's library and profile
    // when a failed data-section CRC leaves them unverified.
    for key in ["library", "profile"] {
        if report[key] != reference[key] && report[key] != "" {
            return Err(format!(
                "{key} {} instead of {}",
                report[key], reference[key]
            ));
        }
    }
    if u64_of(report, "messages") > u64_of(reference, "messages") {
        return Err(format!(
            "{} messages, more than the file holds",
            report["messages"]
        ));
    }
    let (start, end) = (u64_of(reference, "start_ns"), u64_of(reference, "end_ns"));
    for key in ["start_ns", "end_ns"] {
        if let Some(t) = report[key].as_u64()
            && !(start..=end).contains(&t)
        {
            return Err(format!("{key} {t} outside the file's span {start}..{end}"));
        }
    }
    let empty = Vec::new();
    let list = |v: &Value, key: &str| v[key].as_array().unwrap_or(&empty).clone();
    let reference_channels = list(reference, "channels");
    for channel in list(report, "channels") {
        let topic = &channel["topic"];
        let Some(expected) = reference_channels.iter().find(|c| &c["topic"] == topic) else {
            return Err(format!("channel {topic} is not in the file"));
        };
        for key in ["schema", "schema_encoding", "message_encoding"] {
            if channel[key] != expected[key] && u64_of(&channel, "messages") > 0 {
                return Err(format!(
                    "{topic}: {key} {} instead of {}",
                    channel[key], expected[key]
                ));
            }
        }
        for key in ["messages", "out_of_order"] {
            if u64_of(&channel, key) > u64_of(expected, key) {
                return Err(format!(
                    "{topic}: {key} {} instead of at most {}",
                    channel[key], expected[key]
                ));
            }
        }
        // Fixed-width RFC 3339 UTC times: text order is time order.
        if let (Some(a), Some(b)) = (channel["start"].as_str(), expected["start"].as_str())
            && a < b
        {
            return Err(format!("{topic}: starts at {a}, before {b}"));
        }
        if let (Some(a), Some(b)) = (channel["end"].as_str(), expected["end"].as_str())
            && a > b
        {
            return Err(format!("{topic}: ends at {a}, after {b}"));
        }
    }
    for key in ["metadata", "attachments"] {
        let expected = list(reference, key);
        if let Some(item) = list(report, key)
            .into_iter()
            .find(|m| !expected.contains(m))
        {
            return Err(format!("{key}: {item} is not in the file"));
        }
    }
    Ok(())
}
