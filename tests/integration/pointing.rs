//! `gyrostar pointing`: detector pointing at a detector's own sample times.
//!
//! Default tier: on a 10-minute white-noise flight that also holds the exact parent
//! attitude at the detector times (`simulate --truth-at`), the interpolation alone
//! (pointing on `/truth/attitude`) against that exact attitude, slerp and cubic; the
//! table's layout and order; the quaternion mode; the clock model; the refusals.
//! Acceptance: a 1 h full-noise calibrated flight checked by `tools/check_pointing.py`
//! (numpy, astropy and pyarrow, no gyrostar code) as issue #21 asks.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use gyrostar::io::LogFile;
use gyrostar::io::messages::AttitudeMsg;
use gyrostar::model::attitude::Attitude;
use gyrostar::model::units::{rad_to_arcsec, wrap_pi};
use nalgebra::{UnitQuaternion, Vector3};
use parquet::file::reader::{FileReader, SerializedFileReader};
use parquet::record::Field;

use crate::common::{gyrostar, run_ok, temp_dir};
use crate::import_foreign::{python, run_tool};

const FOCAL_PLANE: &str = r#"{"detectors": [
 {"name": "d0", "offset_rad": [0.0, 0.0], "polarization_rad": 0.0},
 {"name": "d1", "offset_rad": [0.017453, 0.0], "polarization_rad": 0.785398},
 {"name": "d2", "offset_rad": [0.0, -0.017453], "polarization_rad": 1.570796},
 {"name": "d3", "offset_rad": [-0.012341, 0.012341], "polarization_rad": 2.356194},
 {"name": "d4", "offset_rad": [0.006, 0.009], "polarization_rad": -0.5}
]}"#;

/// A Parquet table's columns by name: integers, floats and text.
#[derive(Default)]
struct Table {
    ints: HashMap<String, Vec<i64>>,
    floats: HashMap<String, Vec<f64>>,
    texts: HashMap<String, Vec<String>>,
    metadata: HashMap<String, String>,
}

fn read_table(path: &Path) -> Table {
    let file =
        SerializedFileReader::new(std::fs::File::open(path).expect("open")).expect("parquet");
    let mut table = Table::default();
    for kv in file
        .metadata()
        .file_metadata()
        .key_value_metadata()
        .into_iter()
        .flatten()
    {
        table
            .metadata
            .insert(kv.key.clone(), kv.value.clone().unwrap_or_default());
    }
    for row in file.get_row_iter(None).expect("rows") {
        for (name, field) in row.expect("row").get_column_iter() {
            match field {
                Field::Long(v) => table.ints.entry(name.clone()).or_default().push(*v),
                Field::Double(v) => table.floats.entry(name.clone()).or_default().push(*v),
                Field::Str(v) => table.texts.entry(name.clone()).or_default().push(v.clone()),
                other => panic!("column {name}: unexpected {other:?}"),
            }
        }
    }
    table
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// The flight's start (ns) and its times at 191 Hz from 0.37 s on, as a CSV.
fn detector_times_csv(dir: &Path, start_ns: i64, duration_s: f64) -> (PathBuf, Vec<i64>) {
    let n = ((duration_s - 1.0) * 191.0) as i64;
    let times: Vec<i64> = (0..n)
        .map(|k| start_ns + 370_000_000 + (k as f64 * 1e9 / 191.0).round() as i64)
        .collect();
    let mut text = String::from("t_ns\n");
    for t in &times {
        text.push_str(&format!("{t}\n"));
    }
    let path = dir.join("times.csv");
    std::fs::write(&path, text).expect("times");
    (path, times)
}

/// The exact parent attitude at the detector times, from `/truth/attitude_at_times`.
fn exact_truth(flight: &Path) -> Vec<(i64, Attitude)> {
    let log = LogFile::open(flight).expect("flight");
    log.read_topic::<AttitudeMsg>("/truth/attitude_at_times", None)
        .expect("truth at times")
        .into_iter()
        .map(|m| {
            let a = m.message;
            (
                m.log_time.as_nanos() as i64,
                Attitude::new(a.ra_rad, a.dec_rad, a.roll_rad),
            )
        })
        .collect()
}

/// RMS and peak (″) of the boresight detector d0 of `table` against `truth`: on the
/// sky (Dec and cross-Dec pooled) and in ψ (ψ = −roll for p = 0 on the boresight).
fn boresight_errors(table: &Table, truth: &[(i64, Attitude)], detectors: usize) -> (f64, f64, f64) {
    let (mut sky2, mut peak, mut psi2) = (0.0, 0.0f64, 0.0);
    for (k, (t, a)) in truth.iter().enumerate() {
        let row = k * detectors;
        assert_eq!(table.ints["t_ns"][row], *t);
        assert_eq!(table.texts["detector"][row], "d0");
        let ddec = table.floats["dec_rad"][row] - a.dec_rad;
        let dxdec = wrap_pi(table.floats["ra_rad"][row] - a.ra_rad) * a.dec_rad.cos();
        sky2 += (ddec * ddec + dxdec * dxdec) / 2.0;
        peak = peak.max(ddec.hypot(dxdec));
        let dpsi = wrap_pi(table.floats["psi_rad"][row] + a.roll_rad);
        psi2 += dpsi * dpsi;
    }
    let n = truth.len() as f64;
    (
        rad_to_arcsec((sky2 / n).sqrt()),
        rad_to_arcsec(peak),
        rad_to_arcsec((psi2 / n).sqrt()),
    )
}

#[test]
fn between_gyro_samples_the_cubic_follows_the_motion_and_the_slerp_stays_under_a_hundredth_arcsecond()
 {
    let dir = temp_dir();
    let d = dir.path();
    let duration = 600.0;
    // The white-noise preset starts at its config's date; read it from a first sample.
    let probe = d.join("probe.mcap");
    run_ok(&[
        "simulate",
        "--preset",
        "white-noise",
        "--duration",
        "2",
        "--seed",
        "5",
        "-o",
        s(&probe),
    ]);
    let start = LogFile::open(&probe)
        .expect("probe")
        .topic_time_bounds("/truth/attitude")
        .expect("bounds")
        .0
        .as_nanos() as i64;
    let (times_path, times) = detector_times_csv(d, start, duration);
    let flight = d.join("flight.mcap");
    run_ok(&[
        "simulate",
        "--preset",
        "white-noise",
        "--duration",
        "600",
        "--seed",
        "5",
        "--truth-at",
        s(&times_path),
        "-o",
        s(&flight),
    ]);
    let truth = exact_truth(&flight);
    assert_eq!(
        truth.len(),
        times.len(),
        "one exact attitude per detector time"
    );
    let fp = d.join("fp.json");
    std::fs::write(&fp, FOCAL_PLANE).expect("fp");
    let mut errors = HashMap::new();
    for method in ["slerp", "cubic"] {
        let out = d.join(format!("{method}.parquet"));
        run_ok(&[
            "pointing",
            s(&flight),
            "--topic",
            "/truth/attitude",
            "--times",
            s(&times_path),
            "--focal-plane",
            s(&fp),
            "--interpolation",
            method,
            "-o",
            s(&out),
        ]);
        let table = read_table(&out);
        assert_eq!(table.ints["t_ns"].len(), times.len() * 5);
        errors.insert(method, boresight_errors(&table, &truth, 5));
    }
    let (slerp_rms, slerp_peak, slerp_psi) = errors["slerp"];
    let (cubic_rms, cubic_peak, cubic_psi) = errors["cubic"];
    eprintln!(
        "interpolation alone, 10 min LD motion: slerp {slerp_rms:.5}″ RMS ({slerp_peak:.5}″ peak, ψ {slerp_psi:.5}″), cubic {cubic_rms:.2e}″ ({cubic_peak:.2e}″, ψ {cubic_psi:.2e}″)"
    );
    assert!(
        slerp_rms < 0.01 && slerp_peak < 0.03,
        "slerp {slerp_rms}″ RMS, {slerp_peak}″ peak"
    );
    // The slerp errs where the rate changes, so it must err measurably: a test that
    // could not tell the two apart would pass a cubic that is only a slerp.
    assert!(slerp_rms > 1e-4, "slerp {slerp_rms}″");
    assert!(
        cubic_rms < 1e-4 && cubic_rms < slerp_rms / 100.0,
        "cubic {cubic_rms}″"
    );
    assert!(cubic_psi < 1e-4 && slerp_psi < 0.01);
}

#[test]
fn the_table_is_time_major_with_every_detector_and_the_quaternions_point_the_boresight() {
    let dir = temp_dir();
    let d = dir.path();
    let flight = d.join("flight.mcap");
    run_ok(&[
        "simulate",
        "--preset",
        "white-noise",
        "--duration",
        "120",
        "--seed",
        "2",
        "-o",
        s(&flight),
    ]);
    let recon = d.join("recon.mcap");
    run_ok(&["reconstruct", s(&flight), "-o", s(&recon)]);
    let start = LogFile::open(&flight)
        .expect("flight")
        .topic_time_bounds("/truth/attitude")
        .expect("b")
        .0;
    let fp = d.join("fp.json");
    std::fs::write(&fp, FOCAL_PLANE).expect("fp");
    // Times from a start and a rate, 5 s before the flight so some are left out.
    let from = (start.as_nanos() - 5_000_000_000).to_string();
    let out = d.join("p.parquet");
    let summary = run_ok(&[
        "pointing",
        s(&recon),
        "--rate-hz",
        "191",
        "--start",
        &from,
        "--duration-s",
        "60",
        "--focal-plane",
        s(&fp),
        "-o",
        s(&out),
        "--json",
    ]);
    let summary: serde_json::Value = serde_json::from_slice(&summary.stdout).expect("json");
    let outside = summary["left_out_outside"].as_u64().expect("outside");
    assert_eq!(outside, 955, "5 s at 191 Hz before the first gyro sample");
    let table = read_table(&out);
    let written = summary["times_written"].as_u64().expect("written") as usize;
    assert_eq!(written as u64 + outside, 60 * 191);
    assert_eq!(table.ints["t_ns"].len(), written * 5);
    let names = ["d0", "d1", "d2", "d3", "d4"];
    for (row, (t, name)) in table.ints["t_ns"]
        .iter()
        .zip(&table.texts["detector"])
        .enumerate()
    {
        assert_eq!(name, names[row % 5]);
        assert_eq!(*t, table.ints["t_ns"][row - row % 5]);
    }
    for column in [
        "ra_rad",
        "dec_rad",
        "psi_rad",
        "sigma_ra_rad",
        "sigma_dec_rad",
        "sigma_psi_rad",
    ] {
        assert!(
            table.floats[column].iter().all(|v| v.is_finite()),
            "{column}"
        );
    }
    // The focal plane's TOAST quaternions are in the file's metadata.
    let focal: serde_json::Value =
        serde_json::from_str(&table.metadata["gyrostar.focal_plane"]).expect("focal plane record");
    assert_eq!(focal["detectors"].as_array().expect("detectors").len(), 5);

    // --quaternions: the boresight quaternion's z axis is d0's line of sight, its x axis
    // d0's polarisation direction at p = 0 (image-up), and ψ of a detector follows from it.
    let q_out = d.join("q.parquet");
    run_ok(&[
        "pointing",
        s(&recon),
        "--rate-hz",
        "191",
        "--start",
        &from,
        "--duration-s",
        "60",
        "--focal-plane",
        s(&fp),
        "--quaternions",
        "-o",
        s(&q_out),
    ]);
    let q = read_table(&q_out);
    assert_eq!(q.ints["t_ns"].len(), written);
    for k in (0..written).step_by(97) {
        let quat = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            q.floats["q_w"][k],
            q.floats["q_x"][k],
            q.floats["q_y"][k],
            q.floats["q_z"][k],
        ));
        let z = quat * Vector3::z();
        let ra = table.floats["ra_rad"][k * 5];
        let dec = table.floats["dec_rad"][k * 5];
        let los = Vector3::new(dec.cos() * ra.cos(), dec.cos() * ra.sin(), dec.sin());
        assert!((z - los).norm() < 1e-12, "sample {k}");
        let x = quat * Vector3::x();
        let north = Vector3::new(-dec.sin() * ra.cos(), -dec.sin() * ra.sin(), dec.cos());
        let east = Vector3::new(-ra.sin(), ra.cos(), 0.0);
        let psi = x.dot(&east).atan2(x.dot(&north));
        assert!(wrap_pi(psi - table.floats["psi_rad"][k * 5]).abs() < 1e-9);
    }

    // The clock model: detector times 0.5 s behind the gyro clock (offset +0.5 s) give
    // at t what the gyro clock has at t + 0.5 s, row for row.
    let shifted = d.join("shifted.parquet");
    run_ok(&[
        "pointing",
        s(&recon),
        "--rate-hz",
        "191",
        "--start",
        &from,
        "--duration-s",
        "60",
        "--focal-plane",
        s(&fp),
        "--clock-offset-s",
        "0.5",
        "-o",
        s(&shifted),
    ]);
    let later = (start.as_nanos() - 4_500_000_000).to_string();
    let direct = d.join("direct.parquet");
    run_ok(&[
        "pointing",
        s(&recon),
        "--rate-hz",
        "191",
        "--start",
        &later,
        "--duration-s",
        "60",
        "--focal-plane",
        s(&fp),
        "-o",
        s(&direct),
    ]);
    let (a, b) = (read_table(&shifted), read_table(&direct));
    assert_eq!(a.ints["t_ns"].len(), b.ints["t_ns"].len());
    for (ta, tb) in a.ints["t_ns"].iter().zip(&b.ints["t_ns"]) {
        assert_eq!(ta + 500_000_000, *tb);
    }
    assert_eq!(a.floats["ra_rad"], b.floats["ra_rad"]);
    assert_eq!(a.floats["psi_rad"], b.floats["psi_rad"]);
}

#[test]
fn bad_inputs_are_refused_by_name_and_leave_no_output() {
    let dir = temp_dir();
    let d = dir.path();
    let flight = d.join("flight.mcap");
    run_ok(&[
        "simulate",
        "--preset",
        "white-noise",
        "--duration",
        "30",
        "--seed",
        "2",
        "-o",
        s(&flight),
    ]);
    let start = LogFile::open(&flight)
        .expect("flight")
        .topic_time_bounds("/truth/attitude")
        .expect("b")
        .0;
    let start = start.as_nanos().to_string();
    let out = d.join("p.parquet");
    let fail = |fp: &str, extra: &[&str]| -> String {
        let path = d.join("fp-bad.json");
        std::fs::write(&path, fp).expect("fp");
        let mut args = vec![
            "pointing",
            s(&flight),
            "--topic",
            "/truth/attitude",
            "--rate-hz",
            "10",
            "--start",
            &start,
            "--duration-s",
            "10",
            "--focal-plane",
            s(&path),
            "-o",
            s(&out),
        ];
        args.extend(extra);
        let output = gyrostar(&args);
        assert!(!output.status.success(), "{fp} {extra:?} was accepted");
        assert!(
            !out.exists() && !d.join("p.parquet.partial").exists(),
            "no output left"
        );
        String::from_utf8_lossy(&output.stderr).to_string()
    };
    let twice = r#"{"detectors": [{"name": "a", "offset_rad": [0, 0], "polarization_rad": 0},
                                 {"name": "a", "offset_rad": [0.01, 0], "polarization_rad": 0}]}"#;
    let m = fail(twice, &[]);
    assert!(
        m.contains("fp-bad.json") && m.contains("detectors[1].name"),
        "{m}"
    );
    let far = r#"{"detectors": [{"name": "a", "offset_rad": [2.0, 0], "polarization_rad": 0}]}"#;
    assert!(fail(far, &[]).contains("detectors[0].offset_rad[0]"));
    let unknown = r#"{"detectors": [{"name": "a", "offset_rad": [0, 0], "polarisation": 0}]}"#;
    assert!(fail(unknown, &[]).contains("fp-bad.json"));
    let good = r#"{"detectors": [{"name": "a", "offset_rad": [0, 0], "polarization_rad": 0}]}"#;
    // Times that go back, in a CSV: the file and the row are named.
    let csv = d.join("back.csv");
    std::fs::write(&csv, format!("t_ns\n{start}\n{start}\n")).expect("csv");
    let path = d.join("fp.json");
    std::fs::write(&path, good).expect("fp");
    let output = gyrostar(&[
        "pointing",
        s(&flight),
        "--topic",
        "/truth/attitude",
        "--times",
        s(&csv),
        "--focal-plane",
        s(&path),
        "-o",
        s(&out),
    ]);
    let m = String::from_utf8_lossy(&output.stderr);
    assert!(
        !output.status.success() && m.contains("back.csv") && m.contains("row 1"),
        "{m}"
    );
    assert!(!out.exists());
    // A log without the attitude channel; the output over an input.
    let output = gyrostar(&[
        "pointing",
        s(&flight),
        "--times",
        s(&csv),
        "--focal-plane",
        s(&path),
        "-o",
        s(&out),
    ]);
    let m = String::from_utf8_lossy(&output.stderr);
    assert!(
        !output.status.success() && m.contains("/reconstruction/attitude"),
        "{m}"
    );
    let output = gyrostar(&[
        "pointing",
        s(&flight),
        "--topic",
        "/truth/attitude",
        "--rate-hz",
        "10",
        "--start",
        &start,
        "--duration-s",
        "10",
        "--focal-plane",
        s(&path),
        "-o",
        s(&flight),
    ]);
    assert!(!output.status.success());
    assert!(LogFile::open(&flight).is_ok(), "the input is untouched");
    // Times that all miss the attitude: said, and no table.
    let m = fail(good, &["--clock-offset-s", "1000"]);
    assert!(m.contains("none of its") && m.contains("clock"), "{m}");
}

/// Issue #21's "Done when", on a 1 h full-noise flight reconstructed with `--calibrate`
/// and a 5-detector focal plane (offsets up to 1°, polarisations 0°, 45°, 90°, 135°,
/// −29°) at 191 Hz: `tools/check_pointing.py` computes the truth independently (numpy
/// slerp of `/truth/attitude`, ψ by astropy's position angle) and requires each
/// detector's on-sky error RMS within 2 % of the reconstructed boresight's and its ψ
/// error RMS within 10 % of the reconstruction's roll error; the Parquet is read by
/// pyarrow. The interpolation alone, against the simulator's exact attitude at the
/// detector times, adds < 0.01″ RMS. Costs ≈ 2 min: two 1 h simulations, a calibrated
/// reconstruction, the pointing and the Python check.
#[test]
#[ignore = "acceptance: 1 h full-noise flight, calibrated; numpy, astropy and pyarrow (tools/.venv or GYROSTAR_PYTHON); ≈ 2 min"]
fn detector_pointing_on_a_calibrated_hour_matches_the_boresight_and_roll_errors() {
    let python = python();
    let dir = temp_dir();
    let d = dir.path();
    let plain = d.join("plain.mcap");
    run_ok(&[
        "simulate",
        "--preset",
        "full-noise",
        "--duration",
        "1h",
        "--seed",
        "7",
        "-o",
        s(&plain),
    ]);
    let times = d.join("times.npy");
    run_tool(
        &python,
        "check_pointing.py",
        &[
            "times",
            "--flight",
            s(&plain),
            "--rate-hz",
            "191",
            "-o",
            s(&times),
        ],
    );
    // The same flight (same seed: the same draws) with the exact parent at those times.
    let flight = d.join("flight.mcap");
    run_ok(&[
        "simulate",
        "--preset",
        "full-noise",
        "--duration",
        "1h",
        "--seed",
        "7",
        "--truth-at",
        s(&times),
        "-o",
        s(&flight),
    ]);
    let recon = d.join("recon.mcap");
    run_ok(&["reconstruct", s(&flight), "--calibrate", "-o", s(&recon)]);
    let fp = d.join("fp.json");
    std::fs::write(&fp, FOCAL_PLANE).expect("fp");
    let pointing = d.join("pointing.parquet");
    run_ok(&[
        "pointing",
        s(&recon),
        "--times",
        s(&times),
        "--focal-plane",
        s(&fp),
        "-o",
        s(&pointing),
    ]);
    let output = std::process::Command::new(&python)
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("tools/check_pointing.py"))
        .args([
            "check",
            "--flight",
            s(&flight),
            "--recon",
            s(&recon),
            "--focal-plane",
            s(&fp),
        ])
        .args(["--times", s(&times), "--pointing", s(&pointing)])
        .output()
        .expect("python");
    let report = String::from_utf8_lossy(&output.stdout);
    eprintln!("{report}");
    assert!(
        output.status.success(),
        "{report}\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let report: serde_json::Value = serde_json::from_str(&report).expect("report");
    assert_eq!(report["ok"], true);
    assert!(report["samples"].as_u64().expect("samples") > 680_000);

    // The interpolation alone: pointing on the parent's gyro-rate samples against the
    // parent itself at the detector times.
    let truth = exact_truth(&flight);
    for method in ["cubic", "slerp"] {
        let out = d.join(format!("truth-{method}.parquet"));
        run_ok(&[
            "pointing",
            s(&flight),
            "--topic",
            "/truth/attitude",
            "--times",
            s(&times),
            "--focal-plane",
            s(&fp),
            "--interpolation",
            method,
            "-o",
            s(&out),
        ]);
        let (rms, peak, psi) = boresight_errors(&read_table(&out), &truth, 5);
        eprintln!(
            "interpolation alone, 1 h: {method} {rms:.2e}″ RMS, {peak:.2e}″ peak, ψ {psi:.2e}″"
        );
        assert!(rms < 0.01 && psi < 0.01, "{method}: {rms}″, ψ {psi}″");
    }
}
