//! `gyrostar calibrate --gyro-box both` on a simulated two-box flight: box A against the
//! star cameras, box B against box A; both against the simulator's `truth` record, and
//! the output taken back by `reconstruct --gyro-box both --config`.

use gyrostar::calib::BoxParams;
use gyrostar::model::units::rad_to_arcsec;
use gyrostar::pipeline::ReconstructConfig;
use gyrostar::sim::config::SimConfig;

use crate::calibrate::{fitted_box_of, orientation_error, true_rates, truth_box_of};
use crate::common::{run_ok, simulate, temp_dir};

fn angle_errors_arcsec(fitted: &BoxParams, truth: &BoxParams) -> Vec<f64> {
    fitted
        .misalignment_rad
        .iter()
        .chain(&fitted.rotation_rad)
        .zip(truth.misalignment_rad.iter().chain(&truth.rotation_rad))
        .map(|(f, t)| rad_to_arcsec(f - t))
        .collect()
}

/// Default tier: a 30-minute full-noise flight with both boxes.
#[test]
fn both_boxes_calibrate_and_reconstruct_takes_them_back() {
    let dir = temp_dir();
    let flight = dir.path().join("flight.mcap");
    let mut sim = SimConfig::preset("full-noise").expect("preset");
    sim.duration_s = 1800.0;
    sim.seed = 19;
    sim.gyro_box_b.enabled = true;
    simulate(&sim, &flight);
    let calib = dir.path().join("calib.json");
    let output = run_ok(&[
        "calibrate",
        flight.to_str().expect("p"),
        "--gyro-box",
        "both",
        "--fit",
        "lag",
        "-o",
        calib.to_str().expect("p"),
    ]);
    let stdout = String::from_utf8_lossy(&output.stdout);
    eprintln!("{stdout}");
    assert!(stdout.contains("against box A"), "{stdout}");

    let config = ReconstructConfig::from_file(&calib).expect("a valid ReconstructConfig");
    let report_a = config.calibration.clone().expect("A's report");
    let report_b = config.relative_calibration.clone().expect("B's report");
    assert!(
        report_a.converged && report_b.converged,
        "{}",
        report_b.termination
    );
    let rates = true_rates(&flight);
    let (truth_a, truth_b) = (truth_box_of(&flight, "A"), truth_box_of(&flight, "B"));
    let (fitted_a, fitted_b) = (fitted_box_of(&config, "A"), fitted_box_of(&config, "B"));
    let error_a = orientation_error(&fitted_a, &truth_a, &rates);
    let error_b = orientation_error(&fitted_b, &truth_b, &rates);
    let lag_error_s = fitted_b.readout_lag_s - truth_b.readout_lag_s;
    eprintln!(
        "A: orientation error {:.2}″ per rad/s·s (angles {:?}″)",
        rad_to_arcsec(error_a),
        angle_errors_arcsec(&fitted_a, &truth_a)
    );
    eprintln!(
        "B: orientation error {:.2}″ (angles {:?}″), lag error {:.1} µs, σ's {:?}",
        rad_to_arcsec(error_b),
        angle_errors_arcsec(&fitted_b, &truth_b),
        lag_error_s * 1e6,
        report_b
            .parameters
            .iter()
            .map(|p| p.sigma)
            .collect::<Vec<_>>()
    );
    // B is fitted to A's frame: its effective error is A's plus the relative fit's.
    assert!(error_a < 1e-3, "A: {error_a:.2e}");
    assert!(
        error_b < error_a + 2e-4,
        "B: {error_b:.2e}, A: {error_a:.2e}"
    );
    assert!(lag_error_s.abs() < 5e-4, "lag error {lag_error_s:e} s");

    let recon = dir.path().join("recon.mcap");
    let summary = run_ok(&[
        "reconstruct",
        flight.to_str().expect("p"),
        "--gyro-box",
        "both",
        "--config",
        calib.to_str().expect("p"),
        "-o",
        recon.to_str().expect("p"),
        "--json",
    ]);
    let summary: serde_json::Value = serde_json::from_slice(&summary.stdout).expect("json");
    assert_eq!(summary["rejected"].as_u64(), Some(0), "{summary}");
}
