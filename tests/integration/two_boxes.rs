//! Issue #19: both gyro boxes in one reconstruction (`--gyro-box both`), through the
//! binary: the two-box appendix A, the joint calibration against the oracle and against
//! box A alone.

use std::path::{Path, PathBuf};

use gyrostar::io::LogFile;
use gyrostar::sim::config::SimConfig;
use serde_json::Value;

use crate::common::{gyrostar, run_ok, simulate, six_hour_flight, temp_dir};

/// A config whose `gyro_box.A` and `gyro_box.B` are the flight's true geometry, gains
/// and lag (from its `truth` record: the oracle's, never the method's), with the bias
/// model `bias_model` when given.
fn truth_config(flight: &Path, dir: &Path, bias_model: Option<&str>) -> PathBuf {
    let log = LogFile::open(flight).expect("open");
    let truth = log.metadata("truth").expect("meta").expect("truth");
    let array = |k: &str| -> Value { serde_json::from_str(&truth[k]).expect("array") };
    let mut boxes = serde_json::Map::new();
    for x in ["A", "B"] {
        let key = |q: &str| format!("gyro_box.{x}.{q}");
        let mut b = serde_json::json!({
            "misalignment_rad": array(&key("misalignment_rad")),
            "rotation_rad": array(&key("rotation_rad")),
            "gains": array(&key("gains")),
            "readout_lag_s": truth[&key("readout_lag_s")].parse::<f64>().expect("lag"),
        });
        if let Some(model) = bias_model {
            b["bias_model"] = Value::from(model);
        }
        boxes.insert(x.into(), b);
    }
    let path = dir.join("truth-boxes.json");
    std::fs::write(&path, serde_json::json!({ "gyro_box": boxes }).to_string()).expect("write");
    path
}

/// `reconstruct FLIGHT -o DIR/NAME.mcap ARGS…`, then `evaluate --truth FLIGHT
/// --throw-tolerance 5`: the report's JSON.
fn reconstruct_and_evaluate(dir: &Path, name: &str, flight: &Path, args: &[&str]) -> Value {
    let recon = dir.join(format!("{name}.mcap"));
    let json = dir.join(format!("{name}.json"));
    let (flight_s, recon_s, json_s) = (
        flight.to_str().expect("utf-8"),
        recon.to_str().expect("utf-8"),
        json.to_str().expect("utf-8"),
    );
    let mut reconstruct = vec!["reconstruct", flight_s, "-o", recon_s];
    reconstruct.extend(args);
    let out = run_ok(&reconstruct);
    println!("{name}: {}", String::from_utf8_lossy(&out.stdout).trim());
    run_ok(&[
        "evaluate",
        recon_s,
        "--truth",
        flight_s,
        "--throw-tolerance",
        "5",
        "--json",
        json_s,
    ]);
    serde_json::from_slice(&std::fs::read(&json).expect("report")).expect("json")
}

fn number(report: &Value, pointer: &str) -> f64 {
    report
        .pointer(pointer)
        .and_then(Value::as_f64)
        .unwrap_or_else(|| panic!("{pointer} in {report}"))
}

/// A short white-noise flight, box B's clock `offset_s` after A's.
fn short_white_flight(dir: &Path, minutes: f64, offset_s: f64) -> PathBuf {
    let flight = dir.join("white.mcap");
    let mut config = SimConfig::preset("white-noise").expect("preset");
    config.duration_s = minutes * 60.0;
    config.seed = 4;
    config.gyro_box_b.clock_offset_s = offset_s;
    simulate(&config, &flight);
    flight
}

#[test]
fn both_boxes_lower_the_white_noise_floor_by_about_root_two() {
    let dir = temp_dir();
    // B's clock 4.3 ms after A's: the fusion reads B at its own times.
    let flight = short_white_flight(dir.path(), 30.0, 0.0043);
    let config = truth_config(&flight, dir.path(), None);
    let config = config.to_str().expect("utf-8");
    let one = reconstruct_and_evaluate(dir.path(), "a", &flight, &["--config", config]);
    let both = reconstruct_and_evaluate(
        dir.path(),
        "both",
        &flight,
        &["--config", config, "--gyro-box", "both"],
    );
    let (rms_a, rms_both) = (
        number(&one, "/parent_difference/rms_arcsec"),
        number(&both, "/parent_difference/rms_arcsec"),
    );
    let (theory_a, theory_both, theory_one_box) = (
        number(&one, "/theory/white_noise_rms_arcsec"),
        number(&both, "/theory/white_noise_rms_arcsec"),
        number(&both, "/theory/one_box_white_noise_rms_arcsec"),
    );
    println!(
        "30 min white noise: box A {rms_a:.2}″ (appendix A {theory_a:.2}″), both {rms_both:.2}″ (two-box appendix A {theory_both:.2}″)"
    );
    assert_eq!(both["theory"]["boxes"], "both");
    assert_eq!(one["theory"]["boxes"], "one");
    assert!((theory_one_box - theory_a).abs() < 1e-9);
    assert!(
        (theory_both / theory_a - std::f64::consts::FRAC_1_SQRT_2).abs() < 0.03,
        "two-box theory {theory_both:.2}″ vs one box {theory_a:.2}″"
    );
    // 30 min holds ~20 throws: a loose band around the theory (the 6 h tests hold 8 %).
    assert!(
        (rms_both / theory_both - 1.0).abs() < 0.15,
        "both boxes {rms_both:.2}″ vs {theory_both:.2}″"
    );
    assert!(
        rms_both < 0.85 * rms_a,
        "both {rms_both:.2}″ vs A {rms_a:.2}″"
    );

    // The record says what was fused.
    let recon = LogFile::open(&dir.path().join("both.mcap")).expect("recon");
    let record = recon
        .metadata("reconstruction")
        .expect("meta")
        .expect("record");
    assert_eq!(record["gyro_box"], "both");
    for key in [
        "gyro_box.A.rotation_rad",
        "gyro_box.B.rotation_rad",
        "fused_white_noise_rad_s_per_sqrt_hz",
        "fusion.camera_from_virtual",
        "gyro_box.B.measured_white_noise_rad_s_per_sqrt_hz",
    ] {
        assert!(record.contains_key(key), "{key} in {record:?}");
    }
    // B's first reading comes 4.3 ms after A's first: that one sample is A's alone.
    assert_eq!(record["one_box_samples"], "1");
}

#[test]
fn both_boxes_on_a_flight_without_box_b_name_the_topic() {
    let dir = temp_dir();
    let flight = dir.path().join("a-only.mcap");
    let mut config = SimConfig::preset("white-noise").expect("preset");
    config.duration_s = 120.0;
    config.gyro_box_b.enabled = false;
    simulate(&config, &flight);
    let recon = dir.path().join("r.mcap");
    let out = gyrostar(&[
        "reconstruct",
        flight.to_str().expect("utf-8"),
        "--gyro-box",
        "both",
        "-o",
        recon.to_str().expect("utf-8"),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains("/gyro/B") && stderr.contains("a-only.mcap"),
        "{stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(!recon.exists());
    let out = gyrostar(&[
        "reconstruct",
        flight.to_str().expect("utf-8"),
        "--gyro-box",
        "C",
        "-o",
        recon.to_str().expect("utf-8"),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && stderr.contains("A, B or both"),
        "{stderr}"
    );
}

/// A 6 h white-noise flight (the cache's, as issue #16's tests use it), both boxes with
/// their true geometry: the parent difference within 8 % of the two-box appendix A.
/// Cost: the flight from the cache (≈ 30 s), one reconstruction (≈ 15 s).
fn white_noise_both_boxes(key: &str, seed: &str) {
    let dir = temp_dir();
    let flight = six_hour_flight(key, "white-noise", seed, None);
    let config = truth_config(&flight, dir.path(), None);
    let report = reconstruct_and_evaluate(
        dir.path(),
        "both",
        &flight,
        &[
            "--config",
            config.to_str().expect("utf-8"),
            "--gyro-box",
            "both",
        ],
    );
    let rms = number(&report, "/parent_difference/rms_arcsec");
    let theory = number(&report, "/theory/white_noise_rms_arcsec");
    let one_box = number(&report, "/theory/one_box_white_noise_rms_arcsec");
    println!(
        "{key}: both boxes {rms:.2}″, two-box appendix A {theory:.2}″ (one box {one_box:.2}″)"
    );
    assert!(
        (rms / theory - 1.0).abs() < 0.08,
        "both boxes {rms:.2}″ vs two-box appendix A {theory:.2}″"
    );
}

#[test]
#[ignore = "acceptance (#19): 6 h white-noise flight (seed 4), both boxes, ≈ 1 min"]
fn six_hours_white_noise_seed_4_both_boxes_within_8_percent_of_two_box_appendix_a() {
    white_noise_both_boxes("white-4", "4");
}

#[test]
#[ignore = "acceptance (#19): 6 h white-noise flight (seed 5), both boxes, ≈ 1 min"]
fn six_hours_white_noise_seed_5_both_boxes_within_8_percent_of_two_box_appendix_a() {
    white_noise_both_boxes("white-5", "5");
}

/// A 6 h full-noise flight (the cache's): the oracle (both boxes with their true
/// geometry, gains and lag), both boxes calibrated jointly (`--calibrate --gyro-box
/// both`), and box A alone calibrated (`--calibrate`). The joint within 3 % of the
/// oracle and at least 15 % below box A alone.
/// Cost: the flight from the cache (≈ 90 s), two calibrations and three
/// reconstructions (≈ 2 min).
fn full_noise_joint(key: &str, seed: &str) {
    let dir = temp_dir();
    let flight = six_hour_flight(key, "full-noise", seed, None);
    let config = truth_config(&flight, dir.path(), None);
    let oracle = reconstruct_and_evaluate(
        dir.path(),
        "oracle",
        &flight,
        &[
            "--config",
            config.to_str().expect("utf-8"),
            "--gyro-box",
            "both",
        ],
    );
    let joint = reconstruct_and_evaluate(
        dir.path(),
        "joint",
        &flight,
        &["--calibrate", "--gyro-box", "both"],
    );
    let one = reconstruct_and_evaluate(dir.path(), "a", &flight, &["--calibrate"]);
    let [oracle, joint, one] =
        [&oracle, &joint, &one].map(|r| number(r, "/parent_difference/rms_arcsec"));
    println!(
        "{key}: oracle {oracle:.2}″, joint calibration {joint:.2}″ ({:+.1} %), box A calibrated {one:.2}″ (joint {:.1} % below)",
        100.0 * (joint / oracle - 1.0),
        100.0 * (1.0 - joint / one)
    );
    assert!(
        joint <= 1.03 * oracle,
        "joint {joint:.2}″ vs oracle {oracle:.2}″"
    );
    assert!(joint <= 0.85 * one, "joint {joint:.2}″ vs box A {one:.2}″");
}

#[test]
#[ignore = "acceptance (#19): 6 h full-noise flight (seed 4): oracle, joint and box A, ≈ 3 min"]
fn six_hours_full_noise_seed_4_joint_calibration_near_the_oracle_and_below_box_a() {
    full_noise_joint("full-4", "4");
}

#[test]
#[ignore = "acceptance (#19): 6 h full-noise flight (seed 5): oracle, joint and box A, ≈ 3 min"]
fn six_hours_full_noise_seed_5_joint_calibration_near_the_oracle_and_below_box_a() {
    full_noise_joint("full-5", "5");
}
