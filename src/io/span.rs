//! The time span a log tool keeps (`export`, `cut`): `--start` and `--end`, each either
//! seconds from the log's first message (`90`, `1.5e3`) or an RFC 3339 time
//! (`2012-12-29T03:00:00Z`, `2012-12-29T04:00:00.5+01:00`). The span is half-open, start
//! ≤ log time < end, so that cuts at the same bound tile a log without overlap.

use std::fmt;
use std::str::FromStr;

use crate::error::{Error, Result};
use crate::io::LogFile;
use crate::model::time::Timestamp;

/// One bound of a span, as the user wrote it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TimeBound {
    /// Seconds from the log's first message (≥ 0).
    FromStart(f64),
    /// An absolute time.
    At(Timestamp),
}

impl FromStr for TimeBound {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Self, String> {
        let text = s.trim();
        if let Ok(seconds) = text.parse::<f64>() {
            if !seconds.is_finite() || seconds < 0.0 {
                return Err(format!(
                    "`{s}`: seconds from the log's first message must be finite and ≥ 0"
                ));
            }
            return Ok(TimeBound::FromStart(seconds));
        }
        parse_rfc3339(text).map(TimeBound::At).ok_or_else(|| {
            format!(
                "`{s}` is neither seconds from the log's first message nor an RFC 3339 time \
                 (2012-12-29T03:00:00Z, 2012-12-29T04:00:00.5+01:00)"
            )
        })
    }
}

impl fmt::Display for TimeBound {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TimeBound::FromStart(s) => write!(f, "{s} s from the first message"),
            TimeBound::At(t) => write!(f, "{t}"),
        }
    }
}

/// Parses an RFC 3339 date-time: `T` or `t` (or a space) between date and time, an
/// optional fraction of up to 9 digits, and `Z`, `z` or a `±HH:MM` offset. Leap seconds
/// (`:60`) and times before 1970 are refused.
pub fn parse_rfc3339(s: &str) -> Option<Timestamp> {
    let b = s.as_bytes();
    if b.len() < 20 || !matches!(b[10], b'T' | b't' | b' ') {
        return None;
    }
    let (body, offset_s): (&str, i64) = match b[b.len() - 1] {
        b'Z' | b'z' => (&s[..s.len() - 1], 0),
        _ => {
            let k = s.len().checked_sub(6)?;
            let tail = &b[k..];
            if !matches!(tail[0], b'+' | b'-') || tail[3] != b':' {
                return None;
            }
            let digits = |r: &[u8]| -> Option<i64> {
                r.iter().try_fold(0i64, |acc, &c| {
                    c.is_ascii_digit().then(|| acc * 10 + i64::from(c - b'0'))
                })
            };
            let hours = digits(&tail[1..3])?;
            let minutes = digits(&tail[4..6])?;
            if hours > 23 || minutes > 59 {
                return None;
            }
            let sign = if tail[0] == b'-' { -1 } else { 1 };
            (&s[..k], sign * (hours * 3600 + minutes * 60))
        }
    };
    let mut normalised = String::with_capacity(body.len() + 1);
    normalised.push_str(&body[..10]);
    normalised.push('T');
    normalised.push_str(&body[11..]);
    normalised.push('Z');
    let local = Timestamp::parse_utc(&normalised)?;
    // Local time minus the offset is UTC.
    let utc_ns = i128::from(local.as_nanos()) - i128::from(offset_s) * 1_000_000_000;
    u64::try_from(utc_ns).ok().map(Timestamp::from_nanos)
}

/// The log times a tool keeps: `start_ns ≤ t < end_ns`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Span {
    pub start_ns: u64,
    pub end_ns: u64,
}

impl Span {
    /// Every log time.
    pub const ALL: Span = Span {
        start_ns: 0,
        end_ns: u64::MAX,
    };

    /// The span of `start` and `end` (either may be absent: open on that side), with
    /// `first_ns` the log's first message time (for bounds in seconds from it). An empty
    /// span (end ≤ start) is an error naming both bounds.
    pub fn resolve(
        first_ns: Option<u64>,
        start: Option<TimeBound>,
        end: Option<TimeBound>,
    ) -> Result<Span> {
        let to_ns = |bound: TimeBound, flag: &str| -> Result<u64> {
            match bound {
                TimeBound::At(t) => Ok(t.as_nanos()),
                TimeBound::FromStart(seconds) => {
                    let first = first_ns.ok_or_else(|| Error::Config {
                        field: flag.into(),
                        reason: format!(
                            "{bound}: the log holds no message to count seconds from; give an RFC 3339 time"
                        ),
                    })?;
                    let offset = (seconds * 1e9).round();
                    Ok(if offset >= (u64::MAX - first) as f64 {
                        u64::MAX
                    } else {
                        first + offset as u64
                    })
                }
            }
        };
        let span = Span {
            start_ns: start.map(|b| to_ns(b, "--start")).transpose()?.unwrap_or(0),
            end_ns: end
                .map(|b| to_ns(b, "--end"))
                .transpose()?
                .unwrap_or(u64::MAX),
        };
        if span.end_ns <= span.start_ns {
            return Err(Error::Config {
                field: "--end".into(),
                reason: format!(
                    "the span is empty: --end ({}) is not after --start ({})",
                    Timestamp::from_nanos(span.end_ns),
                    Timestamp::from_nanos(span.start_ns)
                ),
            });
        }
        Ok(span)
    }

    /// Whether a message at `log_time_ns` is kept.
    pub fn contains(&self, log_time_ns: u64) -> bool {
        (self.start_ns..self.end_ns).contains(&log_time_ns)
    }

    /// The start bound, `None` when the span is open there.
    pub fn start(&self) -> Option<u64> {
        (self.start_ns > 0).then_some(self.start_ns)
    }

    /// The end bound (excluded), `None` when the span is open there.
    pub fn end(&self) -> Option<u64> {
        (self.end_ns < u64::MAX).then_some(self.end_ns)
    }
}

/// The log time of the file's first message (the earliest), if it has one: from the
/// summary's statistics, else the chunks' time bounds, else a pass over the messages.
pub fn first_log_time(log: &LogFile) -> Result<Option<u64>> {
    if let Some(stats) = log.summary().and_then(|s| s.stats.as_ref())
        && stats.message_count > 0
    {
        return Ok(Some(stats.message_start_time));
    }
    let layout = log.layout();
    if !layout.chunks.is_empty() && !layout.unchunked_records {
        return Ok(layout.chunks.iter().map(|c| c.message_start_time).min());
    }
    let mut first: Option<u64> = None;
    log.for_each_message(|m| {
        let t = m.log_time.as_nanos();
        first = Some(first.map_or(t, |f| f.min(t)));
        Ok(())
    })?;
    Ok(first)
}

/// The span of `start` and `end` in `log`.
pub fn span_of(log: &LogFile, start: Option<TimeBound>, end: Option<TimeBound>) -> Result<Span> {
    if start.is_none() && end.is_none() {
        return Ok(Span::ALL);
    }
    let needs_first = matches!(start, Some(TimeBound::FromStart(_)))
        || matches!(end, Some(TimeBound::FromStart(_)));
    let first = if needs_first {
        first_log_time(log)?
    } else {
        None
    };
    Span::resolve(first, start, end)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(s: &str) -> u64 {
        Timestamp::parse_utc(s).expect("utc").as_nanos()
    }

    #[test]
    fn rfc3339_offsets_and_fractions_read_as_utc() {
        let z = parse_rfc3339("2012-12-29T03:00:00Z").expect("z");
        assert_eq!(z.as_nanos(), at("2012-12-29T03:00:00Z"));
        let plus = parse_rfc3339("2012-12-29T04:00:00.5+01:00").expect("offset");
        assert_eq!(plus.as_nanos(), at("2012-12-29T03:00:00.5Z"));
        let minus = parse_rfc3339("2012-12-28t22:30:00-04:30").expect("minus");
        assert_eq!(minus.as_nanos(), at("2012-12-29T03:00:00Z"));
        assert_eq!(
            parse_rfc3339("2012-12-29 03:00:00z").map(|t| t.as_nanos()),
            Some(at("2012-12-29T03:00:00Z"))
        );
        for bad in [
            "2012-12-29T03:00:00",
            "2012-12-29T03:00:00+1:00",
            "2012-12-29T03:00:60Z",
            "2012-12-29T03:00:00+24:00",
            "1969-12-31T23:59:59Z",
            "yesterday",
        ] {
            assert!(parse_rfc3339(bad).is_none(), "{bad}");
        }
    }

    #[test]
    fn bounds_parse_as_seconds_or_times_and_refuse_the_rest() {
        assert_eq!("90".parse::<TimeBound>(), Ok(TimeBound::FromStart(90.0)));
        assert_eq!(
            "1.5e3".parse::<TimeBound>(),
            Ok(TimeBound::FromStart(1500.0))
        );
        assert!(matches!(
            "2012-12-29T03:00:00Z".parse::<TimeBound>(),
            Ok(TimeBound::At(_))
        ));
        for bad in ["-1", "nan", "inf", "soon"] {
            let e = bad.parse::<TimeBound>().expect_err(bad);
            assert!(e.contains(bad), "{e}");
        }
    }

    #[test]
    fn a_span_is_half_open_and_an_empty_one_is_refused() {
        let first = at("2012-12-29T03:00:00Z");
        let span = Span::resolve(
            Some(first),
            Some(TimeBound::FromStart(10.0)),
            Some(TimeBound::FromStart(20.0)),
        )
        .expect("span");
        assert!(span.contains(first + 10_000_000_000));
        assert!(!span.contains(first + 20_000_000_000));
        assert!(!span.contains(first + 9_999_999_999));
        let e = Span::resolve(
            Some(first),
            Some(TimeBound::FromStart(20.0)),
            Some(TimeBound::FromStart(20.0)),
        )
        .expect_err("empty");
        assert!(e.to_string().contains("--end"), "{e}");
        let e = Span::resolve(None, Some(TimeBound::FromStart(1.0)), None).expect_err("no first");
        assert!(e.to_string().contains("RFC 3339"), "{e}");
        let open = Span::resolve(None, None, Some(TimeBound::At(Timestamp::from_nanos(5))))
            .expect("open start");
        assert!(open.contains(0) && !open.contains(5));
    }
}
