//! `gyrostar boxes` (issue #19 item 4, box against box) on logs written by `simulate`:
//! with both boxes' true geometry the difference is white at √(d_A² + d_B²) and holds no
//! structure; with box B's rotation turned 0.1° about an axis perpendicular to the
//! motion's principal axis the check flags it and finds the turn. The CLI's text and
//! JSON, a flight without box B; and the 6 h acceptance flight.

use std::path::Path;

use gyrostar::calib::params::rotation_angles_of;
use gyrostar::io::LogFile;
use gyrostar::model::gyro::{RotationAngles, camera_from_box};
use gyrostar::model::units::rad_to_arcsec;
use gyrostar::pipeline::ReconstructConfig;
use gyrostar::pipeline::boxes::{BoxesOptions, BoxesReport, boxes};
use gyrostar::sim::config::SimConfig;
use nalgebra::{Rotation3, Unit, Vector3};
use serde_json::{Value, json};

use crate::common::{gyrostar, run_ok, simulate, six_hour_flight, temp_dir};

/// The turn given to box B's rotation, rad.
const TURN_RAD: f64 = 0.1 * std::f64::consts::PI / 180.0;

/// A config whose `gyro_box.A` and `gyro_box.B` are the simulator's truth: angles, gains
/// and lag from the flight's `truth` record.
fn truth_config(flight: &Path) -> Value {
    let log = LogFile::open(flight).expect("open");
    let truth = log.metadata("truth").expect("meta").expect("truth record");
    let mut boxes = serde_json::Map::new();
    for id in ["A", "B"] {
        let key = |q: &str| format!("gyro_box.{id}.{q}");
        let array = |q: &str| -> Value { serde_json::from_str(&truth[&key(q)]).expect("array") };
        let lag_s: f64 = truth[&key("readout_lag_s")].parse().expect("lag");
        boxes.insert(
            id.into(),
            json!({
                "misalignment_rad": array("misalignment_rad"),
                "rotation_rad": array("rotation_rad"),
                "gains": array("gains"),
                "readout_lag_s": lag_s,
            }),
        );
    }
    json!({ "gyro_box": boxes })
}

/// `config` with box B's rotation turned by `angle_rad` about `axis` (camera frame):
/// `R' = Rot(axis, angle)·R_B`.
fn turned_b(config: &Value, axis: &Vector3<f64>, angle_rad: f64) -> Value {
    let angles: [f64; 3] =
        serde_json::from_value(config["gyro_box"]["B"]["rotation_rad"].clone()).expect("angles");
    let camera_from_box_b = camera_from_box(&RotationAngles::from_array(angles));
    let turned =
        Rotation3::from_axis_angle(&Unit::new_normalize(*axis), angle_rad) * camera_from_box_b;
    let mut out = config.clone();
    out["gyro_box"]["B"]["rotation_rad"] = json!(rotation_angles_of(turned.matrix()));
    out
}

fn check(flight: &Path, config: &Value) -> BoxesReport {
    let config: ReconstructConfig = serde_json::from_value(config.clone()).expect("config");
    boxes(&BoxesOptions::new(flight.to_path_buf(), config)).expect("boxes")
}

/// The camera x axis less its part along the motion's principal axis: perpendicular to it.
fn perpendicular_axis(report: &BoxesReport) -> Vector3<f64> {
    let u = Vector3::from(report.structure.as_ref().expect("structure").principal_axis);
    let x = Vector3::x();
    (x - u * u.dot(&x)).normalize()
}

fn describe(report: &BoxesReport) -> String {
    let ratios: Vec<String> = report
        .axes
        .iter()
        .map(|a| format!("{:.3}", a.white_ratio.unwrap_or(f64::NAN)))
        .collect();
    let s = report.structure.as_ref().expect("structure");
    format!(
        "white ratio [{}], χ² {:.1}, size {:.1}″, rotation ⊥ motion {:?}″ ± {:?}″, principal axis {:?} ({:.0} %)",
        ratios.join(", "),
        s.chi2.unwrap_or(f64::NAN),
        s.size_arcsec,
        s.rotation_perpendicular_arcsec
            .map(|v| (v * 10.0).round() / 10.0),
        s.rotation_perpendicular_sigma_arcsec
            .map(|v| (v * 10.0).round() / 10.0),
        s.principal_axis.map(|v| (v * 1000.0).round() / 1000.0),
        s.principal_share * 100.0
    )
}

/// The true geometry: white within 10 % of the expected on every axis and not flagged.
/// B turned 0.1° perpendicular to the motion: flagged, the turn found within 20 %.
fn true_and_turned(flight: &Path, name: &str) {
    let truth = truth_config(flight);
    let right = check(flight, &truth);
    println!("{name}, true geometry: {}", describe(&right));
    for a in &right.axes {
        let ratio = a.white_ratio.expect("white level");
        assert!(
            (ratio - 1.0).abs() < 0.10,
            "{name}: axis {} white {:.3}″/√s against the expected {:.3}″/√s (ratio {ratio:.3})",
            a.axis,
            a.white_density_arcsec_per_sqrt_s.unwrap_or(f64::NAN),
            a.expected_density_arcsec_per_sqrt_s
        );
    }
    assert!(!right.calibration_left, "{name}: {}", right.verdict);

    let axis = perpendicular_axis(&right);
    let wrong = check(flight, &turned_b(&truth, &axis, TURN_RAD));
    println!("{name}, B turned 0.1° about {axis:?}: {}", describe(&wrong));
    assert!(wrong.calibration_left, "{name}: {}", wrong.verdict);
    let s = wrong.structure.as_ref().expect("structure");
    let found_arcsec = Vector3::from(s.rotation_perpendicular_arcsec).dot(&axis);
    let turn_arcsec = rad_to_arcsec(TURN_RAD);
    assert!(
        (found_arcsec / turn_arcsec - 1.0).abs() < 0.20,
        "{name}: the turn found {found_arcsec:.1}″ about the axis, given {turn_arcsec:.1}″"
    );
}

fn short_flight(path: &Path, duration_s: f64, box_b: bool) {
    let mut config = SimConfig::preset("white-noise").expect("preset");
    config.duration_s = duration_s;
    config.seed = 4;
    config.gyro_box_b.enabled = box_b;
    simulate(&config, path);
}

#[test]
fn ten_minutes_white_noise_true_geometry_passes_and_b_turned_is_flagged() {
    let dir = temp_dir();
    let flight = dir.path().join("flight.mcap");
    short_flight(&flight, 600.0, true);
    true_and_turned(&flight, "10 min white noise, seed 4");
}

#[test]
fn the_cli_prints_text_and_json() {
    let dir = temp_dir();
    let flight = dir.path().join("flight.mcap");
    short_flight(&flight, 180.0, true);
    let config = dir.path().join("truth.json");
    std::fs::write(&config, truth_config(&flight).to_string()).expect("config");
    let (flight, config) = (
        flight.to_str().expect("utf-8"),
        config.to_str().expect("utf-8"),
    );
    let text =
        String::from_utf8(run_ok(&["boxes", flight, "--config", config]).stdout).expect("utf-8");
    for part in [
        "δ = ρ_A − ρ_B",
        "expected",
        "rotation of B against A",
        "verdict: ",
    ] {
        assert!(text.contains(part), "no `{part}` in:\n{text}");
    }
    let json = run_ok(&[
        "boxes",
        flight,
        "--config",
        config,
        "--json",
        "--threads",
        "2",
    ]);
    let report: Value = serde_json::from_slice(&json.stdout).expect("JSON on stdout");
    assert_eq!(report["axes"].as_array().map(Vec::len), Some(3));
    assert!(report["calibration_left"].is_boolean(), "{report}");
    assert!(report["structure"]["coupling"].is_array(), "{report}");
    assert!(report["axes"][0]["white_ratio"].is_f64(), "{report}");
}

#[test]
fn a_flight_without_box_b_is_refused_naming_the_file_and_topic() {
    let dir = temp_dir();
    let flight = dir.path().join("only-a.mcap");
    short_flight(&flight, 30.0, false);
    let out = gyrostar(&["boxes", flight.to_str().expect("utf-8")]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "accepted a flight without box B");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(
        stderr.contains("only-a.mcap") && stderr.contains("/gyro/B"),
        "the error should name the file and the topic: {stderr}"
    );
}

/// The 6 h full-noise flight of seed 4 (the `full-4` flight the headline and noise
/// acceptance tests share): white within 10 %, not flagged with the true geometry; B
/// turned 0.1° perpendicular to the motion, flagged and the turn found within 20 %.
///
/// Cost: the flight from the cache (≈ 90 s if this test simulates it: 108 s in all then),
/// and two checks of ≈ 16 s each on 2 cores (2.16 M samples per box).
///
/// Measured (seed 4): true geometry white ratio 0.992/0.991/0.991, χ² 8.6, size 3.2″;
/// B turned 0.1° about x: χ² ≈ 9·10⁴, the turn found 359.3 ± 1.2″ of 360″.
#[test]
#[ignore = "acceptance (#19): 6 h full-noise flight (seed 4): boxes with the true and a turned geometry, ≈ 35 s from the cache"]
fn six_hours_full_noise_seed_4_box_against_box() {
    let flight = six_hour_flight("full-4", "full-noise", "4", None);
    true_and_turned(&flight, "6 h full noise, seed 4");
}
