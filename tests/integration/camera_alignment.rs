//! `calibrate --fit camera-alignment`: camera 1's alignment to camera 0 fitted from a
//! simulated flight, against the simulator's `truth` (the `instrument` record holds the
//! truth plus a 10″-per-angle pre-flight measurement error), and a reconstruction with
//! both cameras taking it back.

use std::path::Path;

use gyrostar::io::LogFile;
use gyrostar::model::units::rad_to_arcsec;
use gyrostar::pipeline::ReconstructConfig;
use gyrostar::sim::config::SimConfig;
use serde_json::Value;

use crate::common::{run_ok, simulate, six_hour_flight, temp_dir};

fn alignment_in(flight: &Path, record: &str) -> [f64; 3] {
    let log = LogFile::open(flight).expect("open");
    let r = log.metadata(record).expect("meta").expect("record");
    serde_json::from_str(&r["star_camera.1.alignment_rad"]).expect("array")
}

/// What a reconstruction with `--camera CAMERA --config CONFIG` did: the solutions it
/// rejected of those it had, and the parent difference's RMS (″) if `evaluate --truth`
/// found throws of 40 ± 5 s between the solutions it used.
struct Outcome {
    rejected: u64,
    solutions: u64,
    parent_rms_arcsec: Option<f64>,
    /// Its stderr.
    stderr: String,
}

fn reconstruct_with(dir: &Path, name: &str, flight: &Path, config: &Path, camera: &str) -> Outcome {
    let recon = dir.join(format!("{name}.mcap"));
    let json = dir.join(format!("{name}.json"));
    let s = |p: &Path| p.to_str().expect("utf-8").to_string();
    let out = run_ok(&[
        "reconstruct",
        &s(flight),
        "--camera",
        camera,
        "--config",
        &s(config),
        "--json",
        "-o",
        &s(&recon),
    ]);
    let summary: Value = serde_json::from_slice(&out.stdout).expect("reconstruct --json");
    let count = |key: &str| {
        summary[key]
            .as_u64()
            .unwrap_or_else(|| panic!("{key} in {summary}"))
    };
    run_ok(&[
        "evaluate",
        &s(&recon),
        "--truth",
        &s(flight),
        "--throw-tolerance",
        "5",
        "--json",
        &s(&json),
    ]);
    let report: Value =
        serde_json::from_slice(&std::fs::read(&json).expect("report")).expect("json");
    Outcome {
        rejected: count("rejected"),
        solutions: count("solutions"),
        parent_rms_arcsec: report
            .pointer("/parent_difference/rms_arcsec")
            .and_then(Value::as_f64),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

/// Fits the alignment on `flight` (box calibrated on camera 0), checks it against the
/// truth, and reconstructs with both cameras with the fitted alignment and with the
/// `instrument` record's, and with camera 0 alone.
/// `max_sigma_arcsec` bounds r1 and r3 (rotations across the boresight, set by both
/// cameras' sky σ's) and, second, r2 (about camera 1's boresight +y: its roll, ten times
/// worse measured).
/// `camera` is `calibrate --camera`: 0 or both, the box calibrated on camera 0 either way.
fn fit_and_check(dir: &Path, flight: &Path, camera: &str, max_sigma_arcsec: [f64; 2]) {
    let calib = dir.join("calib.json");
    let s = |p: &Path| p.to_str().expect("utf-8").to_string();
    let out = run_ok(&[
        "calibrate",
        &s(flight),
        "--camera",
        camera,
        "--fit",
        "camera-alignment",
        "-o",
        &s(&calib),
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    println!("{stdout}");
    assert!(stdout.contains("fitted camera 1's alignment"), "{stdout}");
    let config = ReconstructConfig::from_file(&calib).expect("config");
    let report = config
        .camera_alignment_calibration
        .clone()
        .expect("the report");
    let fitted = config.camera_alignment_rad[&1];
    assert_eq!(fitted, report.fit.alignment_rad);
    let truth = alignment_in(flight, "truth");
    let measured = alignment_in(flight, "instrument");
    assert_eq!(report.given_rad, Some(measured));
    for i in 0..3 {
        let error = rad_to_arcsec(fitted[i] - truth[i]);
        let sigma = rad_to_arcsec(report.fit.alignment_sigma_rad[i]);
        let before = rad_to_arcsec(measured[i] - truth[i]);
        println!(
            "r{}: fitted − truth {error:+.2}″ (σ {sigma:.2}″), instrument − truth {before:+.2}″",
            i + 1
        );
        assert!(
            error.abs() <= 4.0 * sigma,
            "r{}: {error}″ against σ {sigma}″",
            i + 1
        );
        let bound = if i == 1 {
            max_sigma_arcsec[1]
        } else {
            max_sigma_arcsec[0]
        };
        assert!(sigma <= bound, "r{}: σ {sigma}″ (at most {bound}″)", i + 1);
    }
    let reduced = report.fit.chi2 / report.fit.dof as f64;
    assert!((0.7..1.5).contains(&reduced), "χ²/dof {reduced}");
    // The same calibration with the instrument's alignment.
    let mut given = config.clone();
    given.camera_alignment_rad.remove(&1);
    given.camera_alignment_calibration = None;
    let given_path = dir.join("given.json");
    std::fs::write(&given_path, serde_json::to_string(&given).expect("json")).expect("write");
    let fitted_both = reconstruct_with(dir, "fitted", flight, &calib, "both");
    let given_both = reconstruct_with(dir, "given", flight, &given_path, "both");
    let camera0 = reconstruct_with(dir, "camera0", flight, &calib, "0");
    let show = |o: &Outcome| {
        let rms = o
            .parent_rms_arcsec
            .map_or("none (too few solutions used)".into(), |r| {
                format!("{r:.2}″")
            });
        format!(
            "{} of {} solutions rejected, parent difference {rms}",
            o.rejected, o.solutions
        )
    };
    println!("both cameras, fitted alignment: {}", show(&fitted_both));
    println!(
        "both cameras, instrument's alignment: {}",
        show(&given_both)
    );
    println!("camera 0 alone: {}", show(&camera0));
    // With the fit the two cameras agree: (almost) nothing rejected, and both cameras
    // point as well as camera 0 alone.
    // With the instrument's alignment the cameras disagree, and the warning says so.
    assert!(
        !fitted_both.stderr.contains("rejected by the gate"),
        "{}",
        fitted_both.stderr
    );
    assert!(
        given_both.stderr.contains("the cameras disagree")
            && given_both.stderr.contains("--fit camera-alignment"),
        "{}",
        given_both.stderr
    );
    let box_fit = config.calibration.as_ref().expect("the box's report");
    assert_eq!(
        box_fit.solutions as u64, camera0.solutions,
        "the box calibration's solutions"
    );
    assert!(
        50 * fitted_both.rejected <= fitted_both.solutions,
        "{}",
        show(&fitted_both)
    );
    assert!(
        fitted_both.rejected < given_both.rejected,
        "{} against {}",
        show(&fitted_both),
        show(&given_both)
    );
    let (both, alone) = (
        fitted_both.parent_rms_arcsec.expect("a parent difference"),
        camera0.parent_rms_arcsec.expect("a parent difference"),
    );
    assert!(
        both <= 1.03 * alone,
        "both cameras {both:.2}″ against camera 0 alone {alone:.2}″"
    );
    // The calibration record of the reconstruction carries the fit.
    let log = LogFile::open(&dir.join("fitted.mcap")).expect("open");
    let record = log
        .metadata("calibration")
        .expect("meta")
        .expect("calibration record");
    assert_eq!(
        serde_json::from_str::<[f64; 3]>(&record["star_camera.1.alignment_rad"]).expect("array"),
        fitted
    );
}

/// Default tier: a 30-minute full-noise flight (two cameras).
#[test]
fn camera_alignment_is_fitted_within_its_sigma_and_used_by_both_cameras() {
    let dir = temp_dir();
    let flight = dir.path().join("flight.mcap");
    let mut sim = SimConfig::preset("full-noise").expect("preset");
    sim.duration_s = 1800.0;
    sim.seed = 23;
    assert_eq!(sim.star_cameras, 2);
    simulate(&sim, &flight);
    fit_and_check(dir.path(), &flight, "both", [1.0, 15.0]);
}

/// `calibrate --fit camera-alignment` with `camera_args` on a 60 s white-noise flight of
/// `star_cameras` cameras: refused, with nothing written; its stderr.
fn refused(star_cameras: u32, camera_args: &[&str]) -> String {
    let dir = temp_dir();
    let flight = dir.path().join("flight.mcap");
    let output = dir.path().join("c.json");
    let mut sim = SimConfig::preset("white-noise").expect("preset");
    sim.duration_s = 60.0;
    sim.star_cameras = star_cameras;
    simulate(&sim, &flight);
    let mut args = vec!["calibrate", flight.to_str().expect("utf-8")];
    args.extend(camera_args);
    args.extend([
        "--fit",
        "camera-alignment",
        "-o",
        output.to_str().expect("utf-8"),
    ]);
    let out = crate::common::gyrostar(&args);
    assert!(!out.status.success());
    assert!(!output.exists());
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn camera_alignment_refuses_calibrating_the_box_on_camera_one() {
    let stderr = refused(2, &["--camera", "1"]);
    assert!(
        stderr.contains("--camera") && stderr.contains("camera 0"),
        "{stderr}"
    );
}

#[test]
fn camera_alignment_needs_camera_one() {
    let stderr = refused(1, &[]);
    assert!(stderr.contains("/star_camera/1/solution"), "{stderr}");
}

/// Acceptance tier: the cached 6 h full-noise flight of seed 4 (a box calibration, the
/// alignment fit, three reconstructions with evaluations: about 45 s on 2 cores from the
/// cache, 133 s when this test simulates the flight).
///
/// Measured (seed 4): fitted − truth −0.03″, +0.91″, −0.04″ (σ 0.12″, 2.81″, 0.13″),
/// χ²/dof 0.96; both cameras 0 of 776 solutions rejected and 11.41″ with the fit, 447
/// rejected and 12.49″ with the instrument's alignment; camera 0 alone 11.48″.
#[test]
#[ignore = "acceptance (#19): 6 h full-noise flight (seed 4): camera 1's alignment, ≈ 45 s from the cache"]
fn camera_alignment_on_six_hours() {
    let dir = temp_dir();
    let flight = six_hour_flight("full-4", "full-noise", "4", None);
    fit_and_check(dir.path(), &flight, "0", [0.3, 4.0]);
}
