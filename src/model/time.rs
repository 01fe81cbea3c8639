//! Time: integer nanoseconds since the Unix epoch, and the sensor sample clock.
//!
//! A [`Timestamp`] is MCAP's own `log_time` (conventions.md §4): nanoseconds since
//! 1970-01-01T00:00:00Z, UTC, leap seconds not counted (POSIX time). Floating-point
//! seconds appear only as differences (`dt_s`) inside a numeric step. A
//! [`SampleClock`] gives the time of sample `k` from `k` itself, never by accumulating
//! a period, so an 11-day flight at 100.16 Hz stays on the exact grid.

use std::fmt;
use std::str::FromStr;

/// The simulator's gyro rate: the paper's flight-computer loop, 100.16 Hz (conventions.md
/// §4), at which `simulate` and `example` write gyro samples. No command's method assumes
/// it: the filter, calibration, evaluation, `allan` and `realtime` work at the log's own
/// rate (each step's own length, or the log's median interval), jittered or not.
pub const SENSOR_RATE_HZ: f64 = 100.16;

const NANOS_PER_SEC: u64 = 1_000_000_000;
const NANOS_PER_DAY: u64 = 86_400 * NANOS_PER_SEC;
/// Julian date of the Unix epoch, 1970-01-01T00:00:00Z.
const JULIAN_DATE_UNIX_EPOCH: f64 = 2_440_587.5;

/// Nanoseconds since the Unix epoch (UTC), MCAP's own log time.
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Timestamp(pub u64);

impl Timestamp {
    /// The timestamp `nanos` ns after the epoch.
    pub const fn from_nanos(nanos: u64) -> Self {
        Self(nanos)
    }

    /// Nanoseconds since the epoch.
    pub const fn as_nanos(self) -> u64 {
        self.0
    }

    /// From Foxglove's `{sec, nsec}`. An `nsec` of a second or more is carried into the
    /// seconds (it cannot overflow: `u32::MAX` s is far below `u64::MAX` ns).
    pub fn from_secs_nanos(sec: u32, nsec: u32) -> Self {
        Self(u64::from(sec) * NANOS_PER_SEC + u64::from(nsec))
    }

    /// Foxglove's `{sec, nsec}` with `nsec < 1e9`. Past `u32::MAX` seconds (the year
    /// 2106) this saturates to `(u32::MAX, 999_999_999)`.
    pub fn sec_nsec(self) -> (u32, u32) {
        let sec = self.0 / NANOS_PER_SEC;
        match u32::try_from(sec) {
            // The remainder is below 1e9 < u32::MAX.
            Ok(sec) => (sec, (self.0 % NANOS_PER_SEC) as u32),
            Err(_) => (u32::MAX, (NANOS_PER_SEC - 1) as u32),
        }
    }

    /// `self − earlier` in seconds, signed. The difference is taken in integer
    /// nanoseconds first, so it is exact to the f64 rounding of the result.
    pub fn seconds_since(self, earlier: Timestamp) -> f64 {
        let diff_ns = i128::from(self.0) - i128::from(earlier.0);
        // The same split in 64-bit arithmetic when the difference fits (292 years): an
        // i128 division is a library call, and the filter takes this once per sample.
        if let Ok(diff_ns) = i64::try_from(diff_ns) {
            let nanos_per_sec = NANOS_PER_SEC as i64;
            return (diff_ns / nanos_per_sec) as f64 + (diff_ns % nanos_per_sec) as f64 * 1e-9;
        }
        // Split so that both parts convert to f64 exactly (|diff| < 2^64 ns).
        let whole_s = diff_ns / i128::from(NANOS_PER_SEC);
        let frac_ns = diff_ns % i128::from(NANOS_PER_SEC);
        whole_s as f64 + frac_ns as f64 * 1e-9
    }

    /// The timestamp `dt_s` seconds later (earlier if negative), rounded to the nearest
    /// nanosecond. `None` if the result would fall before the epoch or past `u64::MAX`
    /// ns, or if `dt_s` is not finite.
    pub fn offset_by_s(self, dt_s: f64) -> Option<Timestamp> {
        if !dt_s.is_finite() {
            return None;
        }
        let dt_ns = (dt_s * 1e9).round();
        // Anything beyond ±2^64 ns is out of range whatever `self` is.
        if dt_ns.abs() > 1.9e19 {
            return None;
        }
        let t_ns = i128::from(self.0) + dt_ns as i128;
        u64::try_from(t_ns).ok().map(Timestamp)
    }

    /// From a UTC calendar date and time of day (proleptic Gregorian calendar, POSIX
    /// seconds without leap seconds). `second` may carry a fraction, rounded to the
    /// nearest ns. `None` for an invalid date or time (month 13, February 30,
    /// second ≥ 60, …), a date before 1970 or past the `u64` range (year 2554).
    pub fn from_utc(
        year: i32,
        month: u32,
        day: u32,
        hour: u32,
        minute: u32,
        second: f64,
    ) -> Option<Timestamp> {
        if !(0.0..60.0).contains(&second) {
            return None;
        }
        let whole_second = second.floor();
        let frac_ns = ((second - whole_second) * 1e9).round();
        // `whole_second` is an integer in 0..60, `frac_ns` one in 0..=1e9.
        let base = Self::from_civil(year, month, day, hour, minute, whole_second as u32, 0)?;
        base.as_nanos().checked_add(frac_ns as u64).map(Timestamp)
    }

    /// Integer form of [`Timestamp::from_utc`], shared with the parser.
    fn from_civil(
        year: i32,
        month: u32,
        day: u32,
        hour: u32,
        minute: u32,
        second: u32,
        nanos: u32,
    ) -> Option<Timestamp> {
        if !(1..=12).contains(&month)
            || day < 1
            || day > days_in_month(year, month)
            || hour > 23
            || minute > 59
            || second > 59
            || u64::from(nanos) >= NANOS_PER_SEC
        {
            return None;
        }
        let days = days_from_civil(year, month, day);
        let day_ns = u64::try_from(days).ok()?.checked_mul(NANOS_PER_DAY)?;
        let time_of_day_ns = (u64::from(hour) * 3600 + u64::from(minute) * 60 + u64::from(second))
            * NANOS_PER_SEC
            + u64::from(nanos);
        day_ns.checked_add(time_of_day_ns).map(Timestamp)
    }

    /// The Julian date in the UTC time scale: `JD = 2440587.5 + seconds / 86400`.
    ///
    /// Whole days and the fraction are converted separately; f64 still limits the
    /// result to about 40 µs near JD 2.46e6.
    pub fn julian_date_utc(self) -> f64 {
        let days = self.0 / NANOS_PER_DAY;
        let rest_ns = self.0 % NANOS_PER_DAY;
        (JULIAN_DATE_UNIX_EPOCH + days as f64) + rest_ns as f64 / NANOS_PER_DAY as f64
    }

    /// Parses ISO 8601 UTC as [`Display`](fmt::Display) writes it,
    /// `2012-12-29T03:00:00.000000000Z`; the fraction may have 1 to 9 digits or be
    /// left out (`2012-12-29T03:00:00Z`). Nothing else is accepted (no offsets, no
    /// lower-case `t`/`z`, no leap second 60).
    pub fn parse_utc(s: &str) -> Option<Timestamp> {
        let b = s.as_bytes();
        if b.len() < 20
            || b[4] != b'-'
            || b[7] != b'-'
            || b[10] != b'T'
            || b[13] != b':'
            || b[16] != b':'
            || b[b.len() - 1] != b'Z'
        {
            return None;
        }
        let year = parse_digits(&b[0..4])?;
        let month = parse_digits(&b[5..7])?;
        let day = parse_digits(&b[8..10])?;
        let hour = parse_digits(&b[11..13])?;
        let minute = parse_digits(&b[14..16])?;
        let second = parse_digits(&b[17..19])?;
        let nanos = match &b[19..b.len() - 1] {
            [] => 0,
            [b'.', digits @ ..] if (1..=9).contains(&digits.len()) => {
                parse_digits(digits)? * 10u32.pow(9 - digits.len() as u32)
            }
            _ => return None,
        };
        let year = i32::try_from(year).ok()?;
        Self::from_civil(year, month, day, hour, minute, second, nanos)
    }
}

/// Same as [`Timestamp::parse_utc`].
pub fn parse_utc(s: &str) -> Option<Timestamp> {
    Timestamp::parse_utc(s)
}

/// ISO 8601 UTC with nanoseconds, `2012-12-29T03:00:00.000000000Z`.
impl fmt::Display for Timestamp {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let days = self.0 / NANOS_PER_DAY;
        let rest_ns = self.0 % NANOS_PER_DAY;
        let (year, month, day) = civil_from_days(days as i64);
        let second_of_day = rest_ns / NANOS_PER_SEC;
        let nanos = rest_ns % NANOS_PER_SEC;
        write!(
            f,
            "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}.{nanos:09}Z",
            second_of_day / 3600,
            (second_of_day / 60) % 60,
            second_of_day % 60
        )
    }
}

/// A string that is not ISO 8601 UTC in the form [`Timestamp::parse_utc`] accepts.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ParseTimestampError {
    /// The rejected text.
    pub text: String,
}

impl fmt::Display for ParseTimestampError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "not a UTC time of the form 2012-12-29T03:00:00.000000000Z: {:?}",
            self.text
        )
    }
}

impl std::error::Error for ParseTimestampError {}

impl FromStr for Timestamp {
    type Err = ParseTimestampError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Timestamp::parse_utc(s).ok_or_else(|| ParseTimestampError { text: s.to_owned() })
    }
}

/// Decimal digits only (no sign, no spaces), as a `u32`.
fn parse_digits(digits: &[u8]) -> Option<u32> {
    if digits.is_empty() || digits.len() > 9 {
        return None;
    }
    digits.iter().try_fold(0u32, |acc, &d| {
        d.is_ascii_digit().then(|| acc * 10 + u32::from(d - b'0'))
    })
}

fn is_leap_year(year: i32) -> bool {
    (year % 4 == 0 && year % 100 != 0) || year % 400 == 0
}

fn days_in_month(year: i32, month: u32) -> u32 {
    match month {
        1 | 3 | 5 | 7 | 8 | 10 | 12 => 31,
        4 | 6 | 9 | 11 => 30,
        2 if is_leap_year(year) => 29,
        2 => 28,
        _ => 0,
    }
}

/// Days since 1970-01-01 of a proleptic Gregorian date (H. Hinnant's `days_from_civil`).
/// Expects a valid date.
fn days_from_civil(year: i32, month: u32, day: u32) -> i64 {
    let y = i64::from(year) - i64::from(month <= 2);
    let era = y.div_euclid(400);
    let year_of_era = y.rem_euclid(400);
    let m = i64::from(month);
    let month_from_march = if m > 2 { m - 3 } else { m + 9 };
    let day_of_year = (153 * month_from_march + 2) / 5 + i64::from(day) - 1;
    let day_of_era = year_of_era * 365 + year_of_era / 4 - year_of_era / 100 + day_of_year;
    era * 146_097 + day_of_era - 719_468
}

/// The proleptic Gregorian date of a day count since 1970-01-01 (Hinnant's
/// `civil_from_days`), as (year, month 1–12, day 1–31).
fn civil_from_days(days: i64) -> (i64, u32, u32) {
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let day_of_era = z.rem_euclid(146_097);
    let year_of_era =
        (day_of_era - day_of_era / 1460 + day_of_era / 36_524 - day_of_era / 146_096) / 365;
    let day_of_year = day_of_era - (365 * year_of_era + year_of_era / 4 - year_of_era / 100);
    let month_from_march = (5 * day_of_year + 2) / 153;
    let day = (day_of_year - (153 * month_from_march + 2) / 5 + 1) as u32;
    let month = if month_from_march < 10 {
        month_from_march + 3
    } else {
        month_from_march - 9
    } as u32;
    let year = year_of_era + era * 400 + i64::from(month <= 2);
    (year, month, day)
}

/// A fixed-rate sample grid: sample `k` is at `start + round(k·1e9 / rate_hz)` ns.
///
/// `rate_hz` must be finite and positive ([`SampleClock::is_valid`]); with any other
/// rate every sample is at `start`.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct SampleClock {
    /// Time of sample 0.
    pub start: Timestamp,
    /// Samples per second.
    pub rate_hz: f64,
}

impl SampleClock {
    /// The grid starting at `start` with `rate_hz` samples per second.
    pub fn new(start: Timestamp, rate_hz: f64) -> Self {
        Self { start, rate_hz }
    }

    /// Whether the rate is finite and positive.
    pub fn is_valid(&self) -> bool {
        self.rate_hz.is_finite() && self.rate_hz > 0.0
    }

    /// The sample period `1 / rate_hz`, in seconds.
    pub fn period_s(&self) -> f64 {
        1.0 / self.rate_hz
    }

    /// Time of sample `k`: `start + round(k·1e9 / rate_hz)`, computed from `k` directly
    /// in exact integer arithmetic on the f64 value of `rate_hz` (ties round up), so no
    /// error accumulates. Saturates at `u64::MAX` ns.
    pub fn sample_time(&self, k: u64) -> Timestamp {
        let offset_ns = offset_ns(k, self.rate_hz);
        let t_ns = u128::from(self.start.0).saturating_add(offset_ns);
        Timestamp(u64::try_from(t_ns).unwrap_or(u64::MAX))
    }

    /// The first sample index whose time is at or after `t` (0 if `t` is at or before
    /// `start`). With an invalid rate, `u64::MAX` for any `t` after `start`.
    pub fn index_at_or_after(&self, t: Timestamp) -> u64 {
        if t <= self.start {
            return 0;
        }
        if !self.is_valid() {
            return u64::MAX;
        }
        // A close first guess from f64, then the exact grid decides.
        let guess = (t.seconds_since(self.start) * self.rate_hz).floor();
        let mut k = if guess >= u64::MAX as f64 {
            u64::MAX
        } else {
            guess as u64
        };
        while k > 0 && self.sample_time(k - 1) >= t {
            k -= 1;
        }
        while k < u64::MAX && self.sample_time(k) < t {
            k += 1;
        }
        k
    }
}

/// `round(k·1e9 / rate_hz)` in ns, exact for the f64 value of `rate_hz`; 0 for an invalid
/// rate, saturating at `u128::MAX`.
fn offset_ns(k: u64, rate_hz: f64) -> u128 {
    if !(rate_hz.is_finite() && rate_hz > 0.0) {
        return 0;
    }
    // rate_hz = mantissa · 2^exponent exactly.
    let bits = rate_hz.to_bits();
    let biased_exponent = ((bits >> 52) & 0x7ff) as i32;
    let fraction = bits & ((1u64 << 52) - 1);
    let (mantissa, exponent) = if biased_exponent == 0 {
        (fraction, -1074)
    } else {
        (fraction | (1u64 << 52), biased_exponent - 1075)
    };
    let mantissa = u128::from(mantissa);
    // < 2^94: exact.
    let numerator = u128::from(k) * u128::from(NANOS_PER_SEC);
    if exponent >= 0 {
        // round(numerator / (mantissa · 2^exponent)).
        if exponent > 74 {
            // The divisor exceeds 2^127 > 2·numerator: rounds to zero.
            return 0;
        }
        let divisor = mantissa << exponent;
        return numerator / divisor + u128::from(2 * (numerator % divisor) >= divisor);
    }
    // round(numerator · 2^shift / mantissa) with shift = −exponent.
    let shift = exponent.unsigned_abs();
    if shift > 74 {
        // A rate below ~2^-22 Hz: out of the exact path's range; f64 is plenty there.
        let offset_ns = (k as f64 * 1e9 / rate_hz).round();
        return if offset_ns >= u128::MAX as f64 {
            u128::MAX
        } else {
            offset_ns as u128
        };
    }
    let quotient = numerator / mantissa;
    let remainder = numerator % mantissa;
    // remainder < 2^53, so remainder · 2^74 < 2^127.
    let scaled_remainder = remainder << shift;
    let fraction_rounded =
        scaled_remainder / mantissa + u128::from(2 * (scaled_remainder % mantissa) >= mantissa);
    match quotient.checked_shl(shift) {
        Some(whole) if whole >> shift == quotient => whole.saturating_add(fraction_rounded),
        _ => u128::MAX,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    const LD_LAUNCH_DAY_S: u64 = 1_356_739_200;

    #[test]
    fn utc_round_trip_ld_launch_day() {
        let t = Timestamp::from_utc(2012, 12, 29, 0, 0, 0.0).expect("valid date");
        assert_eq!(t.as_nanos(), LD_LAUNCH_DAY_S * NANOS_PER_SEC);
        assert_eq!(t.to_string(), "2012-12-29T00:00:00.000000000Z");
        assert_eq!(Timestamp::parse_utc("2012-12-29T00:00:00Z"), Some(t));
        assert_eq!(parse_utc("2012-12-29T00:00:00.000000000Z"), Some(t));
        assert_eq!("2012-12-29T00:00:00.0Z".parse::<Timestamp>(), Ok(t));
        assert_eq!(t.sec_nsec(), (1_356_739_200, 0));
        assert_eq!(Timestamp::from_secs_nanos(1_356_739_200, 0), t);
        // JD of 2012-12-29 0h UTC.
        assert_relative_eq!(t.julian_date_utc(), 2_456_290.5, epsilon = 1e-9);
    }

    #[test]
    fn utc_fractions_and_display() {
        let t = Timestamp::from_utc(2012, 12, 29, 3, 4, 5.25).expect("valid");
        assert_eq!(t.to_string(), "2012-12-29T03:04:05.250000000Z");
        assert_eq!(Timestamp::parse_utc("2012-12-29T03:04:05.25Z"), Some(t));
        let t2 = Timestamp::parse_utc("2024-02-29T23:59:59.123456789Z").expect("leap day");
        assert_eq!(t2.to_string(), "2024-02-29T23:59:59.123456789Z");
        assert_eq!(t2.sec_nsec().1, 123_456_789);
        assert_eq!(
            Timestamp::from_nanos(0).to_string(),
            "1970-01-01T00:00:00.000000000Z"
        );
        // Display → parse is the identity over a spread of instants.
        let mut state = 0x5eed_0001_u64;
        for _ in 0..2000 {
            let t = Timestamp(splitmix64(&mut state) % (15_000_000_000 * NANOS_PER_SEC));
            assert_eq!(Timestamp::parse_utc(&t.to_string()), Some(t), "{t}");
        }
    }

    #[test]
    fn utc_rejects_invalid() {
        assert_eq!(Timestamp::from_utc(1969, 12, 31, 23, 59, 59.0), None);
        assert_eq!(Timestamp::from_utc(2013, 2, 29, 0, 0, 0.0), None);
        assert_eq!(Timestamp::from_utc(2012, 13, 1, 0, 0, 0.0), None);
        assert_eq!(Timestamp::from_utc(2012, 4, 31, 0, 0, 0.0), None);
        assert_eq!(Timestamp::from_utc(2012, 1, 1, 24, 0, 0.0), None);
        assert_eq!(Timestamp::from_utc(2012, 1, 1, 0, 60, 0.0), None);
        assert_eq!(Timestamp::from_utc(2012, 1, 1, 0, 0, 60.0), None);
        assert_eq!(Timestamp::from_utc(2012, 1, 1, 0, 0, f64::NAN), None);
        assert_eq!(Timestamp::from_utc(3000, 1, 1, 0, 0, 0.0), None);
        assert!(Timestamp::from_utc(2000, 2, 29, 0, 0, 0.0).is_some());
        assert_eq!(Timestamp::from_utc(1900, 2, 29, 0, 0, 0.0), None);
        for bad in [
            "",
            "2012-12-29",
            "2012-12-29T00:00:00",
            "2012-12-29T00:00:00.Z",
            "2012-12-29T00:00:00.1234567890Z",
            "2012-12-29 00:00:00Z",
            "2012-12-29T00:00:00+00:00",
            "2012-12-29t00:00:00z",
            "2012-12-29T00:00:60Z",
            "2012-12-+9T00:00:00Z",
            "1969-12-31T23:59:59Z",
        ] {
            assert_eq!(Timestamp::parse_utc(bad), None, "{bad:?}");
        }
    }

    #[test]
    fn sec_nsec_saturates() {
        let t = Timestamp::from_secs_nanos(12, 345);
        assert_eq!(t.as_nanos(), 12_000_000_345);
        assert_eq!(t.sec_nsec(), (12, 345));
        assert_eq!(Timestamp(u64::MAX).sec_nsec(), (u32::MAX, 999_999_999));
        let last = Timestamp::from_secs_nanos(u32::MAX, 999_999_999);
        assert_eq!(last.sec_nsec(), (u32::MAX, 999_999_999));
    }

    #[test]
    fn differences_and_offsets() {
        let t0 = Timestamp(LD_LAUNCH_DAY_S * NANOS_PER_SEC);
        let t1 = Timestamp(t0.0 + 1);
        // 1 ns after a 1.36e18 ns epoch time: the integer difference keeps it.
        assert_relative_eq!(t1.seconds_since(t0), 1e-9, max_relative = 1e-12);
        assert_relative_eq!(t0.seconds_since(t1), -1e-9, max_relative = 1e-12);
        assert_relative_eq!(
            Timestamp(u64::MAX).seconds_since(Timestamp(0)),
            1.8446744073709552e10
        );
        // The 64-bit path gives the 128-bit split's bits, either side of the i64 limit.
        let split = |a: u64, b: u64| {
            let d = i128::from(a) - i128::from(b);
            let n = i128::from(NANOS_PER_SEC);
            (d / n) as f64 + (d % n) as f64 * 1e-9
        };
        for (a, b) in [
            (t0.0, t1.0),
            (t1.0 + 9_984_025, t1.0),
            (t0.0, 7),
            (u64::MAX, 0),
            (0, u64::MAX),
            (i64::MAX as u64, 0),
            (i64::MAX as u64 + 1, 0),
            (0, i64::MAX as u64 + 1),
        ] {
            let got = Timestamp(a).seconds_since(Timestamp(b));
            assert_eq!(got.to_bits(), split(a, b).to_bits(), "{a} - {b}");
        }
        assert_eq!(t0.offset_by_s(1.5), Some(Timestamp(t0.0 + 1_500_000_000)));
        assert_eq!(t0.offset_by_s(-1e-9), Some(Timestamp(t0.0 - 1)));
        assert_eq!(t0.offset_by_s(0.4e-9), Some(t0));
        assert_eq!(Timestamp(5).offset_by_s(-1e-8), None);
        assert_eq!(Timestamp(u64::MAX - 1).offset_by_s(1e-8), None);
        assert_eq!(t0.offset_by_s(f64::NAN), None);
        assert_eq!(t0.offset_by_s(1e300), None);
    }

    /// Exact `round(k·1e9/rate)` for a rate given as `numerator/denominator` Hz.
    fn exact_offset_ns(k: u64, rate_numerator: u128, rate_denominator: u128) -> u128 {
        let n = u128::from(k) * 1_000_000_000 * rate_denominator;
        (2 * n + rate_numerator) / (2 * rate_numerator)
    }

    #[test]
    fn sample_clock_is_exact_at_95_million_samples() {
        let start = Timestamp::from_utc(2012, 12, 29, 0, 0, 0.0).expect("valid");
        let clock = SampleClock::new(start, SENSOR_RATE_HZ);
        for k in [
            0, 1, 2, 3, 1001, 4006, 1_000_000, 95_000_000, 95_000_001, 95_123_457,
        ] {
            // 100.16 Hz = 2504/25 Hz, the decimal rate the f64 stands for.
            let exact_ns = exact_offset_ns(k, 2504, 25);
            let got_ns = u128::from(clock.sample_time(k).as_nanos() - start.as_nanos());
            assert!(
                got_ns.abs_diff(exact_ns) <= 1,
                "k = {k}: {got_ns} vs {exact_ns}"
            );
        }
        // Exact also against the f64 value of the rate (2^-46 units).
        let rate_units = (SENSOR_RATE_HZ * 2f64.powi(46)) as u128;
        let exact_f64_ns = exact_offset_ns(95_000_000, rate_units, 1 << 46);
        let got_ns = u128::from(clock.sample_time(95_000_000).as_nanos() - start.as_nanos());
        assert_eq!(got_ns, exact_f64_ns);
        assert_relative_eq!(clock.period_s(), 1.0 / 100.16, max_relative = 1e-15);
    }

    #[test]
    fn sample_clock_integer_rates_and_index() {
        let start = Timestamp(1_000);
        let clock = SampleClock::new(start, 1000.0);
        assert_eq!(clock.sample_time(0), start);
        assert_eq!(clock.sample_time(3), Timestamp(3_001_000));
        let clock = SampleClock::new(start, 3.0);
        // 1e9/3 = 333 333 333.33 → 333 333 333; 2e9/3 = 666 666 666.67 → 666 666 667.
        assert_eq!(clock.sample_time(1), Timestamp(1_000 + 333_333_333));
        assert_eq!(clock.sample_time(2), Timestamp(1_000 + 666_666_667));

        let clock = SampleClock::new(Timestamp(LD_LAUNCH_DAY_S * NANOS_PER_SEC), SENSOR_RATE_HZ);
        assert_eq!(clock.index_at_or_after(Timestamp(0)), 0);
        assert_eq!(clock.index_at_or_after(clock.start), 0);
        for k in [1_u64, 2, 17, 4006, 95_000_000] {
            let t_k = clock.sample_time(k);
            assert_eq!(clock.index_at_or_after(t_k), k);
            assert_eq!(clock.index_at_or_after(Timestamp(t_k.0 - 1)), k);
            assert_eq!(clock.index_at_or_after(Timestamp(t_k.0 + 1)), k + 1);
        }
        let broken = SampleClock::new(Timestamp(10), 0.0);
        assert!(!broken.is_valid());
        assert_eq!(broken.sample_time(5), Timestamp(10));
        assert_eq!(broken.index_at_or_after(Timestamp(11)), u64::MAX);
        // Saturation instead of wrap-around.
        let fast = SampleClock::new(Timestamp(u64::MAX - 10), 1.0);
        assert_eq!(fast.sample_time(1), Timestamp(u64::MAX));
    }

    /// splitmix64: a small deterministic generator for test inputs.
    fn splitmix64(state: &mut u64) -> u64 {
        *state = state.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = *state;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
}
