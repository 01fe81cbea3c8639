//! Golden logs: short flights made by `gyrostar simulate` and kept in `fixtures/golden/`,
//! reconstructed and evaluated by the real binary, their DECODED results compared with
//! the values in `<name>.expected.json` within the tolerances below (never bytes).
//!
//! Each fixture is `<name>.mcap` (the flight, from `<name>.sim.json`), `<name>.recon.json`
//! (the reconstruction config: the box's true angles, gains and lag from the flight's
//! `truth` record) and `<name>.expected.json`. `tools/regen-fixtures` rewrites them and
//! prints what moved; this file is also compiled into that tool (`examples/regen_golden.rs`),
//! so the values are measured by one code path for both.
//!
//! Why the true angles and not a calibration: a few minutes of LD azimuth scan leave some
//! orientation directions unseen (the calibration report says so), so a fit would pin the
//! LM optimiser's behaviour on an ill-posed problem rather than the reconstruction; with
//! the truth given, every figure here is a function of the filter and the evaluation
//! alone, and a wrong lag or gain is a clean, known perturbation. `calibrate` has its own
//! tests.

#![allow(dead_code)] // the regeneration tool uses the helpers the tests do not

use std::path::{Path, PathBuf};
use std::process::Command;

use gyrostar::io::messages::{AttitudeEstimateMsg, GyroBiasMsg};
use gyrostar::io::{LogFile, topics};
use gyrostar::model::units::wrap_pi;
use serde::{Deserialize, Serialize};

/// The fixtures, in `fixtures/golden/`.
pub const FIXTURES: &[&str] = &["white-noise", "full-noise", "outliers-gap"];

/// Seconds between the points of the decimated attitude stream.
pub const ATTITUDE_EVERY_S: f64 = 30.0;
/// Seconds between the points of the bias stream.
pub const BIAS_EVERY_S: f64 = 60.0;

// ---------------------------------------------------------------------------------------
// Tolerances. A change that only rounds differently (a reordered sum, a fused multiply-add)
// moves the estimate by ~1e-9 rad; the reconstruction's own error on these flights is
// ~10″ ≈ 5e-5 rad, and a physics change (a lag of a few ms, a gain of 1e-4, another
// process noise) moves it by 1e-6 rad or more. The tolerances sit between, with a factor
// of ≥ 20 to spare on either side (measured: README "Golden logs").

/// Attitude, per axis (Δdec, Δra·cos dec, Δroll), rad: 5e-8 rad = 0.01″, fifty times a
/// rounding change, and 1/1000 of the reconstruction's error.
pub const ATTITUDE_TOL_RAD: f64 = 5e-8;
/// The attitude σ's, relative: a σ comes from the covariance alone (no data), so rounding
/// moves it by ~1e-12; 1e-6 still fails any change of the noise model or the update.
pub const SIGMA_REL_TOL: f64 = 1e-6;
/// Bias estimates, rad/s: 2e-10 rad/s = 4e-5″/s; a rounding change of 1e-9 rad in the
/// attitude over a 40 s throw is 2.5e-11 rad/s, the bias's own error is ~1e-6 rad/s.
pub const BIAS_TOL_RAD_S: f64 = 2e-10;
/// RMS metrics, arcsec: an RMS moves by at most the largest change of what it averages
/// (Minkowski), so 1e-9 rad = 2e-4″ bounds a rounding change; 0.002″ is ten times that
/// and 1/5000 of the metrics' ~10″. The star-camera difference subtracts σsc² from
/// binned mean squares and fits a growth law, which amplifies a change by up to
/// ~√(ms)/(2·√(ms − σsc²)) — a few at most here, within the same factor of ten.
pub const RMS_TOL_ARCSEC: f64 = 0.002;

// ---------------------------------------------------------------------------------------

/// What `reconstruct --json` reports.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Counts {
    pub samples: u64,
    pub solutions: u64,
    pub solutions_used: u64,
    pub rejected: u64,
    pub gaps: u64,
    pub restarts: u64,
}

/// One of evaluate's three methods.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Method {
    pub rms_arcsec: f64,
    pub dec_rms_arcsec: f64,
    pub cross_dec_rms_arcsec: f64,
    pub n_throws: u64,
    pub n_samples: u64,
}

/// The headline metrics of `evaluate --json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    pub parent_difference: Method,
    pub star_camera_difference: Method,
    pub ukf_estimate: Method,
}

/// A point of the averaged attitude.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AttitudePoint {
    /// Log time, ns (the sample compared must be this one).
    pub log_time_ns: u64,
    /// Seconds since the first reconstructed sample (for the reader).
    pub t_s: f64,
    pub ra_rad: f64,
    pub dec_rad: f64,
    pub roll_rad: f64,
    pub sigma_ra_rad: f64,
    pub sigma_dec_rad: f64,
    pub sigma_roll_rad: f64,
}

/// A point of `/reconstruction/gyro_bias`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BiasPoint {
    pub log_time_ns: u64,
    pub t_s: f64,
    pub forward_rad_s: [f64; 3],
    pub backward_rad_s: [f64; 3],
    pub forward_sigma_rad_s: [f64; 3],
    pub backward_sigma_rad_s: [f64; 3],
}

/// Everything compared for one fixture.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Measured {
    pub fixture: String,
    pub reconstruct: Counts,
    pub metrics: Metrics,
    pub attitude: Vec<AttitudePoint>,
    pub bias: Vec<BiasPoint>,
}

/// `fixtures/golden`.
pub fn golden_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/golden")
}

/// The built binary (the test's own; the regeneration tool passes the release one).
/// `option_env!`: the tool's build, where Cargo sets no `CARGO_BIN_EXE_*`, compiles this too.
#[allow(clippy::option_env_unwrap)]
pub fn test_binary() -> PathBuf {
    PathBuf::from(
        option_env!("CARGO_BIN_EXE_gyrostar").expect("set by cargo for integration tests"),
    )
}

/// The evaluate options of every fixture: throws of 40 ± 5 s (the LD motion's uneven
/// turnarounds), 60 s of settling left out at each end (the flights are minutes long),
/// and a star-camera bin measured from one residual (a few minutes give a handful).
pub const EVALUATE_ARGS: &[&str] = &[
    "--throw-tolerance",
    "5",
    "--warm-up",
    "60",
    "--min-per-bin",
    "1",
];

/// The reconstruct options of every fixture: star camera 0 only. (With both cameras the
/// pairs of solutions 10 ms apart disagree by the 10″ error of the measured camera
/// alignment, ≫ σsc = 1.5″, and the gate rejects one of each pair: a property of the
/// simulated instrument, not of what these tests pin.)
pub const RECONSTRUCT_ARGS: &[&str] = &["--camera", "0"];

fn run(bin: &Path, args: &[&str]) -> Vec<u8> {
    let output = Command::new(bin)
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("run {}: {e}", bin.display()));
    assert!(
        output.status.success(),
        "gyrostar {}: {}",
        args.join(" "),
        String::from_utf8_lossy(&output.stderr)
    );
    output.stdout
}

fn path_str(p: &Path) -> &str {
    p.to_str().expect("UTF-8 path")
}

/// Reconstructs `flight` with `config`, evaluates it, and decodes what is compared.
pub fn measure(bin: &Path, name: &str, flight: &Path, config: &Path, work: &Path) -> Measured {
    let recon = work.join(format!("{name}.recon.mcap"));
    let report = work.join(format!("{name}.report.json"));
    let mut args = vec![
        "reconstruct",
        path_str(flight),
        "--config",
        path_str(config),
        "-o",
        path_str(&recon),
        "--json",
    ];
    args.extend_from_slice(RECONSTRUCT_ARGS);
    let summary: serde_json::Value =
        serde_json::from_slice(&run(bin, &args)).expect("reconstruct --json");
    let count = |k: &str| {
        summary[k]
            .as_u64()
            .unwrap_or_else(|| panic!("reconstruct summary: no {k}: {summary}"))
    };
    let reconstruct = Counts {
        samples: count("samples"),
        solutions: count("solutions"),
        solutions_used: count("solutions_used"),
        rejected: count("rejected"),
        gaps: count("gaps"),
        restarts: count("restarts"),
    };

    let mut args = vec![
        "evaluate",
        path_str(&recon),
        "--truth",
        path_str(flight),
        "--json",
        path_str(&report),
    ];
    args.extend_from_slice(EVALUATE_ARGS);
    run(bin, &args);
    let text = std::fs::read_to_string(&report).expect("report.json");
    let r: serde_json::Value = serde_json::from_str(&text).expect("report JSON");
    let method = |k: &str| -> Method {
        // The star-camera figure pinned here is the paper's eq. 4 (binned residuals, a
        // growth law: a function of the residuals that rounding moves by its own size);
        // the headline is a likelihood fit, checked against the truth by the acceptance
        // tests instead.
        let m = if k == "star_camera_difference" {
            &r[k]["paper_eq4"]
        } else {
            &r[k]
        };
        let f = |f: &str| {
            m[f].as_f64()
                .unwrap_or_else(|| panic!("report: no {k}.{f} (is the method unavailable?)"))
        };
        let n = |f: &str| {
            m[f].as_u64()
                .unwrap_or_else(|| panic!("report: no {k}.{f}"))
        };
        Method {
            rms_arcsec: f("rms_arcsec"),
            dec_rms_arcsec: f("dec_rms_arcsec"),
            cross_dec_rms_arcsec: f("cross_dec_rms_arcsec"),
            n_throws: n("n_throws"),
            n_samples: n("n_samples"),
        }
    };
    let metrics = Metrics {
        parent_difference: method("parent_difference"),
        star_camera_difference: method("star_camera_difference"),
        ukf_estimate: method("ukf_estimate"),
    };

    let log = LogFile::open(&recon).expect("open recon");
    let attitudes = log
        .read_topic::<AttitudeEstimateMsg>(topics::RECONSTRUCTION_ATTITUDE, None)
        .expect("/reconstruction/attitude");
    let t0 = attitudes.first().expect("an attitude").log_time;
    let mut attitude = Vec::new();
    let mut next_s = 0.0;
    for s in &attitudes {
        let t_s = s.log_time.seconds_since(t0);
        if t_s >= next_s {
            let m = &s.message;
            attitude.push(AttitudePoint {
                log_time_ns: s.log_time.as_nanos(),
                t_s,
                ra_rad: m.ra_rad,
                dec_rad: m.dec_rad,
                roll_rad: m.roll_rad,
                sigma_ra_rad: m.sigma_ra_rad,
                sigma_dec_rad: m.sigma_dec_rad,
                sigma_roll_rad: m.sigma_roll_rad,
            });
            next_s = (t_s / ATTITUDE_EVERY_S).floor() * ATTITUDE_EVERY_S + ATTITUDE_EVERY_S;
        }
    }
    let biases = log
        .read_topic::<GyroBiasMsg>(topics::RECONSTRUCTION_GYRO_BIAS, None)
        .expect("/reconstruction/gyro_bias");
    let mut bias = Vec::new();
    let mut next_s = 0.0;
    for s in &biases {
        let t_s = s.log_time.seconds_since(t0);
        if t_s >= next_s {
            let m = &s.message;
            bias.push(BiasPoint {
                log_time_ns: s.log_time.as_nanos(),
                t_s,
                forward_rad_s: m.forward_rad_s,
                backward_rad_s: m.backward_rad_s,
                forward_sigma_rad_s: m.forward_sigma_rad_s,
                backward_sigma_rad_s: m.backward_sigma_rad_s,
            });
            next_s = (t_s / BIAS_EVERY_S).floor() * BIAS_EVERY_S + BIAS_EVERY_S;
        }
    }
    Measured {
        fixture: name.to_string(),
        reconstruct,
        metrics,
        attitude,
        bias,
    }
}

/// One compared value: its name, the expected and measured values, the difference as
/// compared, and the tolerance.
#[derive(Clone, Debug)]
pub struct Comparison {
    pub name: String,
    pub expected: f64,
    pub got: f64,
    pub difference: f64,
    pub tolerance: f64,
    pub unit: &'static str,
}

impl Comparison {
    pub fn failed(&self) -> bool {
        // Anything but ≤ fails, a NaN included.
        use std::cmp::Ordering::{Equal, Less};
        !matches!(
            self.difference.abs().partial_cmp(&self.tolerance),
            Some(Less | Equal)
        )
    }
}

impl std::fmt::Display for Comparison {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}: expected {:.12e}, got {:.12e} {}: |Δ| {:.3e} {} tolerance {:.1e}",
            self.name,
            self.expected,
            self.got,
            self.unit,
            self.difference.abs(),
            if self.failed() { ">" } else { "≤" },
            self.tolerance
        )
    }
}

/// Every value of `got` against `expected`, with its tolerance. Counts and sample times
/// are compared exactly (tolerance 0).
pub fn compare(expected: &Measured, got: &Measured) -> Vec<Comparison> {
    let mut out = Vec::new();
    let mut push = |name: String, e: f64, g: f64, difference: f64, tolerance: f64, unit| {
        out.push(Comparison {
            name,
            expected: e,
            got: g,
            difference,
            tolerance,
            unit,
        })
    };
    // A count or a log time: compared exactly, the difference taken in integers (a log
    // time in ns is beyond f64's 2⁵³).
    macro_rules! exact {
        ($name:expr, $e:expr, $g:expr, $unit:expr) => {{
            let difference = ($g as i128 - $e as i128) as f64;
            push($name, $e as f64, $g as f64, difference, 0.0, $unit)
        }};
    }
    let (e, g) = (&expected.reconstruct, &got.reconstruct);
    for (k, a, b) in [
        ("samples", e.samples, g.samples),
        ("solutions", e.solutions, g.solutions),
        ("solutions_used", e.solutions_used, g.solutions_used),
        ("rejected", e.rejected, g.rejected),
        ("gaps", e.gaps, g.gaps),
        ("restarts", e.restarts, g.restarts),
    ] {
        exact!(format!("reconstruct.{k}"), a, b, "");
    }
    for (k, e, g) in [
        (
            "parent_difference",
            &expected.metrics.parent_difference,
            &got.metrics.parent_difference,
        ),
        (
            "star_camera_difference",
            &expected.metrics.star_camera_difference,
            &got.metrics.star_camera_difference,
        ),
        (
            "ukf_estimate",
            &expected.metrics.ukf_estimate,
            &got.metrics.ukf_estimate,
        ),
    ] {
        for (f, a, b) in [
            ("rms_arcsec", e.rms_arcsec, g.rms_arcsec),
            ("dec_rms_arcsec", e.dec_rms_arcsec, g.dec_rms_arcsec),
            (
                "cross_dec_rms_arcsec",
                e.cross_dec_rms_arcsec,
                g.cross_dec_rms_arcsec,
            ),
        ] {
            push(format!("{k}.{f}"), a, b, b - a, RMS_TOL_ARCSEC, "″");
        }
        for (f, a, b) in [
            ("n_throws", e.n_throws, g.n_throws),
            ("n_samples", e.n_samples, g.n_samples),
        ] {
            exact!(format!("{k}.{f}"), a, b, "");
        }
    }
    exact!(
        "attitude.points".into(),
        expected.attitude.len(),
        got.attitude.len(),
        ""
    );
    for (e, g) in expected.attitude.iter().zip(&got.attitude) {
        let at = format!("attitude[t={:.0} s]", e.t_s);
        exact!(
            format!("{at}.log_time_ns"),
            e.log_time_ns,
            g.log_time_ns,
            "ns"
        );
        push(
            format!("{at}.dec"),
            e.dec_rad,
            g.dec_rad,
            g.dec_rad - e.dec_rad,
            ATTITUDE_TOL_RAD,
            "rad",
        );
        push(
            format!("{at}.ra·cos dec"),
            e.ra_rad,
            g.ra_rad,
            wrap_pi(g.ra_rad - e.ra_rad) * e.dec_rad.cos(),
            ATTITUDE_TOL_RAD,
            "rad",
        );
        push(
            format!("{at}.roll"),
            e.roll_rad,
            g.roll_rad,
            wrap_pi(g.roll_rad - e.roll_rad),
            ATTITUDE_TOL_RAD,
            "rad",
        );
        for (f, a, b) in [
            ("sigma_ra", e.sigma_ra_rad, g.sigma_ra_rad),
            ("sigma_dec", e.sigma_dec_rad, g.sigma_dec_rad),
            ("sigma_roll", e.sigma_roll_rad, g.sigma_roll_rad),
        ] {
            push(
                format!("{at}.{f} (relative)"),
                a,
                b,
                (b - a) / a,
                SIGMA_REL_TOL,
                "rad",
            );
        }
    }
    exact!(
        "bias.points".into(),
        expected.bias.len(),
        got.bias.len(),
        ""
    );
    for (e, g) in expected.bias.iter().zip(&got.bias) {
        let at = format!("bias[t={:.0} s]", e.t_s);
        exact!(
            format!("{at}.log_time_ns"),
            e.log_time_ns,
            g.log_time_ns,
            "ns"
        );
        for i in 0..3 {
            for (f, a, b) in [
                ("forward", e.forward_rad_s[i], g.forward_rad_s[i]),
                ("backward", e.backward_rad_s[i], g.backward_rad_s[i]),
            ] {
                push(
                    format!("{at}.{f}[{i}]"),
                    a,
                    b,
                    b - a,
                    BIAS_TOL_RAD_S,
                    "rad/s",
                );
            }
            for (f, a, b) in [
                (
                    "forward_sigma",
                    e.forward_sigma_rad_s[i],
                    g.forward_sigma_rad_s[i],
                ),
                (
                    "backward_sigma",
                    e.backward_sigma_rad_s[i],
                    g.backward_sigma_rad_s[i],
                ),
            ] {
                push(
                    format!("{at}.{f}[{i}] (relative)"),
                    a,
                    b,
                    (b - a) / a,
                    SIGMA_REL_TOL,
                    "rad/s",
                );
            }
        }
    }
    out
}

/// The fixture's three files.
pub struct Fixture {
    pub name: &'static str,
    pub flight: PathBuf,
    pub config: PathBuf,
    pub expected: PathBuf,
}

pub fn fixture(name: &'static str) -> Fixture {
    let dir = golden_dir();
    Fixture {
        name,
        flight: dir.join(format!("{name}.mcap")),
        config: dir.join(format!("{name}.recon.json")),
        expected: dir.join(format!("{name}.expected.json")),
    }
}

pub fn load_expected(path: &Path) -> Measured {
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("{}: {e} (tools/regen-fixtures writes it)", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The reconstruct config with the readout lag shifted by `shift_s`.
pub fn shifted_lag_config(config: &Path, shift_s: f64, out: &Path) -> f64 {
    let text = std::fs::read_to_string(config).expect("recon config");
    let mut value: serde_json::Value = serde_json::from_str(&text).expect("config JSON");
    let lag = &mut value["gyro_box"]["A"]["readout_lag_s"];
    let shifted = lag.as_f64().expect("the config gives readout_lag_s") + shift_s;
    *lag = serde_json::json!(shifted);
    std::fs::write(out, value.to_string()).expect("write config");
    shifted
}

fn check_fixture(name: &'static str) {
    let f = fixture(name);
    let work = tempfile::tempdir().expect("temporary directory");
    let expected = load_expected(&f.expected);
    let got = measure(&test_binary(), name, &f.flight, &f.config, work.path());
    let comparisons = compare(&expected, &got);
    let failures: Vec<String> = comparisons
        .iter()
        .filter(|c| c.failed())
        .map(|c| format!("  {c}"))
        .collect();
    assert!(
        failures.is_empty(),
        "golden fixture {name}: {} of {} values moved beyond tolerance (a real change: \
         review it, then tools/regen-fixtures):\n{}",
        failures.len(),
        comparisons.len(),
        failures.join("\n")
    );
}

#[test]
fn golden_white_noise_reconstructs_and_evaluates_as_recorded() {
    check_fixture("white-noise");
}

#[test]
fn golden_full_noise_reconstructs_and_evaluates_as_recorded() {
    check_fixture("full-noise");
}

#[test]
fn golden_outliers_and_gaps_reconstruct_and_evaluate_as_recorded() {
    let expected = load_expected(&fixture("outliers-gap").expected);
    // The fixture is what it says: outliers the gate rejects, a propagated and a hard gap.
    assert!(
        expected.reconstruct.rejected >= 1,
        "{:?}",
        expected.reconstruct
    );
    assert_eq!(expected.reconstruct.gaps, 2, "{:?}", expected.reconstruct);
    assert_eq!(
        expected.reconstruct.restarts, 1,
        "{:?}",
        expected.reconstruct
    );
    check_fixture("outliers-gap");
}

/// The comparison bites: the full-noise fixture reconstructed with a lag 3 ms off the
/// truth (the readout's lag is 38 ms and `instrument` knows it to 0.1 ms) must fail it,
/// in the attitude stream and in the parent difference; one 0.1 µs off (a shift of the
/// estimate of ~2.5e-9 rad, the size of a rounding change) must pass.
#[test]
fn golden_comparison_detects_a_wrong_lag_and_passes_a_rounding_sized_change() {
    let f = fixture("full-noise");
    let work = tempfile::tempdir().expect("temporary directory");
    let expected = load_expected(&f.expected);
    let wrong = work.path().join("wrong-lag.json");
    shifted_lag_config(&f.config, 3e-3, &wrong);
    let got = measure(&test_binary(), "wrong-lag", &f.flight, &wrong, work.path());
    let comparisons = compare(&expected, &got);
    let failed: Vec<&Comparison> = comparisons.iter().filter(|c| c.failed()).collect();
    let report: Vec<String> = failed.iter().map(|c| format!("  {c}")).collect();
    eprintln!(
        "lag +3 ms: {} of {} values fail:\n{}",
        failed.len(),
        comparisons.len(),
        report.join("\n")
    );
    let attitude = failed
        .iter()
        .filter(|c| c.name.starts_with("attitude[") && !c.name.contains("sigma"))
        .count();
    assert!(
        attitude >= expected.attitude.len(),
        "only {attitude} attitude values fail with the lag 3 ms off"
    );
    assert!(
        failed
            .iter()
            .any(|c| c.name == "parent_difference.rms_arcsec"),
        "the parent difference does not see the lag 3 ms off"
    );

    // 0.1 µs of lag moves the estimate by ω·0.1 µs ≈ 2.5e-9 rad on this motion: the size
    // of a rounding change. Every value must pass, and the probe must be that size.
    let nudged = work.path().join("nudged-lag.json");
    shifted_lag_config(&f.config, 1e-7, &nudged);
    let got = measure(
        &test_binary(),
        "nudged-lag",
        &f.flight,
        &nudged,
        work.path(),
    );
    let comparisons = compare(&expected, &got);
    let largest = comparisons
        .iter()
        .filter(|c| c.name.starts_with("attitude[") && c.unit == "rad" && !c.name.contains("sigma"))
        .map(|c| c.difference.abs())
        .fold(0.0, f64::max);
    let worst = comparisons
        .iter()
        .filter(|c| c.tolerance > 0.0)
        .max_by(|a, b| {
            (a.difference.abs() / a.tolerance).total_cmp(&(b.difference.abs() / b.tolerance))
        })
        .expect("compared values");
    eprintln!(
        "lag +0.1 µs: largest attitude change {largest:.2e} rad; closest to its tolerance: {worst}"
    );
    assert!(
        (5e-10..5e-9).contains(&largest),
        "the probe is not rounding-sized: the attitude moved by {largest:.2e} rad"
    );
    let failures: Vec<String> = comparisons
        .iter()
        .filter(|c| c.failed())
        .map(|c| format!("  {c}"))
        .collect();
    assert!(
        failures.is_empty(),
        "a rounding-sized change (lag +0.1 µs, attitude moved ≤ {largest:.2e} rad) fails:\n{}",
        failures.join("\n")
    );
}
