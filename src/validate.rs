//! Configuration checks shared by every config type: each failure is an
//! [`Error::Config`] naming the field, with the value that failed, and [`Readable`], the
//! way every range message prints a number (`1e300`, not 301 digits).

use std::fmt;

use crate::error::{Error, Result};

/// A number as a range message shows it: plain between 10⁻³ and 10⁶ (`0.5`, `4000`),
/// in exponent form outside (`1e300`, `2.5e-9`), `f64::MAX` as `f64::MAX`; NaN and the
/// infinities as Rust writes them. Either form reads back as the same `f64`.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Readable(pub f64);

impl fmt::Display for Readable {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let x = self.0;
        let magnitude = x.abs();
        if magnitude == f64::MAX {
            f.write_str(if x < 0.0 { "-f64::MAX" } else { "f64::MAX" })
        } else if !x.is_finite() || x == 0.0 || (1e-3..1e6).contains(&magnitude) {
            write!(f, "{x}")
        } else {
            write!(f, "{x:e}")
        }
    }
}

/// An [`Error::Config`] for `field`.
pub fn config_error(field: impl Into<String>, reason: impl Into<String>) -> Error {
    Error::Config {
        field: field.into(),
        reason: reason.into(),
    }
}

/// `Ok` if `value` is finite and above zero.
pub fn require_positive(field: impl Into<String>, value: f64) -> Result<()> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(config_error(
            field,
            format!("must be finite and > 0, got {}", Readable(value)),
        ))
    }
}

/// `Ok` if `value` is finite and at least zero.
pub fn require_non_negative(field: impl Into<String>, value: f64) -> Result<()> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(config_error(
            field,
            format!("must be finite and ≥ 0, got {}", Readable(value)),
        ))
    }
}

/// `Ok` if `value` is finite and in `[lo, hi]`; an end at `±f64::MAX` (or infinite) is
/// no bound, and the message leaves it out (`must be finite and ≥ 0`).
pub fn require_in_range(field: impl Into<String>, value: f64, lo: f64, hi: f64) -> Result<()> {
    if value.is_finite() && (lo..=hi).contains(&value) {
        return Ok(());
    }
    let open = |x: f64| x.is_infinite() || x.abs() == f64::MAX;
    let range = match (open(lo), open(hi)) {
        (false, false) => format!("in [{}, {}]", Readable(lo), Readable(hi)),
        (false, true) => format!("≥ {}", Readable(lo)),
        (true, false) => format!("≤ {}", Readable(hi)),
        (true, true) => "a number".to_string(),
    };
    Err(config_error(
        field,
        format!("must be finite and {range}, got {}", Readable(value)),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failures_name_the_field_and_the_value() {
        let e = require_positive("a.b", 0.0).expect_err("zero").to_string();
        assert!(e.contains("a.b") && e.contains("got 0"), "{e}");
        assert!(require_non_negative("x", 0.0).is_ok());
        assert!(require_non_negative("x", f64::NAN).is_err());
        assert!(require_in_range("x", 1.0, 0.0, 1.0).is_ok());
        let e = require_in_range("r", 2.0, 0.0, 1.0)
            .expect_err("out")
            .to_string();
        assert!(e.contains("[0, 1]") && e.contains("got 2"), "{e}");
    }

    #[test]
    fn huge_and_tiny_numbers_print_short() {
        for (x, text) in [
            (1e300, "1e300"),
            (-2.5e-9, "-2.5e-9"),
            (0.5, "0.5"),
            (4000.0, "4000"),
            (0.0, "0"),
            (f64::MAX, "f64::MAX"),
            (f64::NAN, "NaN"),
            (f64::INFINITY, "inf"),
        ] {
            assert_eq!(Readable(x).to_string(), text);
        }
        let e = require_in_range("s", 1e300, 0.0, 1.0)
            .expect_err("out")
            .to_string();
        assert!(e.contains("got 1e300"), "{e}");
        let e = require_in_range("s", -1.0, 0.0, f64::MAX)
            .expect_err("negative")
            .to_string();
        assert!(e.contains("≥ 0") && e.contains("got -1"), "{e}");
        assert!(!e.contains("179769"), "f64::MAX printed in full: {e}");
    }
}
