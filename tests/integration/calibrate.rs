//! `gyrostar calibrate` and `reconstruct --calibrate` on logs written by `simulate`: the
//! fitted angles against the simulator's `truth` record — the effective orientation error
//! the pointing feels, each constrained angle and direction within 3σ, the unseen
//! directions reported as such — CALIB.json as a reconstruction config, the `calibration`
//! record, and the calibrated RMS on 40 s throws (acceptance tier, 6 h flights).

use std::path::Path;

use gyrostar::calib::BoxParams;
use gyrostar::calib::CalibrationReport;
use gyrostar::io::messages::AttitudeMsg;
use gyrostar::io::{LogFile, topics};
use gyrostar::model::attitude::Attitude;
use gyrostar::model::kinematics::body_rate_between;
use gyrostar::pipeline::ReconstructConfig;
use gyrostar::sim::config::SimConfig;
use nalgebra::{Matrix3, Vector3};

use crate::common::{gyrostar, run_ok, simulate, temp_dir, throw_stats};

/// The simulator's true box A: angles, gains and lag from the `truth` record.
fn truth_box(flight: &Path) -> BoxParams {
    truth_box_of(flight, "A")
}

/// The simulator's true box `letter`.
pub fn truth_box_of(flight: &Path, letter: &str) -> BoxParams {
    let log = LogFile::open(flight).expect("open");
    let truth = log.metadata("truth").expect("meta").expect("truth record");
    let key = |q: &str| format!("gyro_box.{letter}.{q}");
    let array = |q: &str| -> [f64; 3] { serde_json::from_str(&truth[&key(q)]).expect("array") };
    BoxParams {
        misalignment_rad: array("misalignment_rad"),
        rotation_rad: array("rotation_rad"),
        gains: array("gains"),
        readout_lag_s: truth[&key("readout_lag_s")].parse().expect("lag"),
    }
}

/// The fitted box A of a CALIB.json.
fn fitted_box(config: &ReconstructConfig) -> BoxParams {
    fitted_box_of(config, "A")
}

/// The fitted box `letter` of a CALIB.json.
pub fn fitted_box_of(config: &ReconstructConfig, letter: &str) -> BoxParams {
    let a = &config.gyro_box[letter];
    BoxParams {
        misalignment_rad: a.misalignment_rad.expect("misalignment"),
        rotation_rad: a.rotation_rad.expect("rotation"),
        gains: a.gains.unwrap_or([1.0; 3]),
        readout_lag_s: a.readout_lag_s.unwrap_or(0.0),
    }
}

/// The true body rates at every sample (camera frame), from `/truth/attitude`.
pub fn true_rates(flight: &Path) -> Vec<Vector3<f64>> {
    let truth = LogFile::open(flight)
        .expect("open")
        .read_topic::<AttitudeMsg>(topics::TRUTH_ATTITUDE, None)
        .expect("truth");
    truth
        .windows(2)
        .map(|w| {
            let a = |m: &AttitudeMsg| {
                Attitude::new(m.ra_rad, m.dec_rad, m.roll_rad).equatorial_from_camera()
            };
            let dt_s = w[1].log_time.seconds_since(w[0].log_time);
            body_rate_between(&a(&w[0].message), &a(&w[1].message), dt_s)
        })
        .collect()
}

/// RMS over the flight of `|(C_fit·C_true⁻¹ − I)·ω|` over RMS `|ω|`, C = camera_from_gyro.
pub fn orientation_error(fitted: &BoxParams, truth: &BoxParams, rates: &[Vector3<f64>]) -> f64 {
    let c_fit: Matrix3<f64> = fitted.camera_from_gyro().expect("regular");
    let c_true = truth.camera_from_gyro().expect("regular");
    gyrostar::calib::orientation_error(&c_fit, &c_true, rates).expect("rates")
}

/// The fit against the truth where this flight's motion can see it: the rate error about
/// the motion's principal axis u, `e = (C_fit·C_true⁻¹ − I)·u`, split along u (a scale
/// error) and across it (a tilt), each over its σ from the reported covariance
/// (`G·Σ·Gᵀ`, `G = ∂e/∂angles` at the fit); and each constrained angle's error over its
/// σ. (The truth differs from the fit by up to a prior σ in the directions the motion
/// does not see, which makes projections on the constrained directions of the parameter
/// space meaningless at the σ's of interest; e is what the data measure.)
fn pulls(
    report: &CalibrationReport,
    fitted: &BoxParams,
    truth: &BoxParams,
) -> (Vec<f64>, Vec<f64>) {
    let c_true_inverse = truth
        .camera_from_gyro()
        .expect("regular")
        .try_inverse()
        .expect("invertible");
    let u = Vector3::from(report.motion_axis_camera).normalize();
    let e_of = |p: &BoxParams| p.camera_from_gyro().expect("regular") * c_true_inverse * u - u;
    let angles = |p: &BoxParams| [p.misalignment_rad, p.rotation_rad].concat();
    let with = |values: &[f64]| BoxParams {
        misalignment_rad: [values[0], values[1], values[2]],
        rotation_rad: [values[3], values[4], values[5]],
        ..*fitted
    };
    // A basis: u and two axes across it.
    let across = u.cross(&Vector3::x()).normalize();
    let basis = Matrix3::from_columns(&[u, across, u.cross(&across)]);
    let base = angles(fitted);
    let mut g = nalgebra::SMatrix::<f64, 3, 6>::zeros();
    for i in 0..6 {
        let h = 1e-7;
        let (mut plus, mut minus) = (base.clone(), base.clone());
        plus[i] += h;
        minus[i] -= h;
        let column = basis.transpose() * (e_of(&with(&plus)) - e_of(&with(&minus))) / (2.0 * h);
        g.set_column(i, &column);
    }
    let mut covariance = nalgebra::SMatrix::<f64, 6, 6>::zeros();
    for i in 0..6 {
        for j in 0..6 {
            let (pi, pj) = (&report.parameters[i], &report.parameters[j]);
            let rho = report.correlation[i][j].expect("finite correlation");
            covariance[(i, j)] = rho
                * pi.posterior_sigma.expect("posterior σ")
                * pj.posterior_sigma.expect("posterior σ");
        }
    }
    let e_cov = g * covariance * g.transpose();
    let e = basis.transpose() * e_of(fitted);
    let mut observables = Vec::new();
    for (j, label) in [
        "along the motion axis (scale)",
        "across it (tilt)",
        "across it (tilt)",
    ]
    .iter()
    .enumerate()
    {
        let sigma = e_cov[(j, j)].sqrt();
        eprintln!(
            "  rate error {label}: {:+.3e}, σ {sigma:.3e} ({:+.2}σ)",
            e[j],
            e[j] / sigma
        );
        observables.push(e[j] / sigma);
    }
    let mut constrained_angles = Vec::new();
    let truths = angles(truth);
    for (i, p) in report.parameters.iter().take(6).enumerate() {
        let error = base[i] - truths[i];
        match p.sigma {
            Some(sigma) => {
                eprintln!(
                    "  {}: error {error:+.3e} rad, σ {sigma:.3e} ({:+.2}σ)",
                    p.name,
                    error / sigma
                );
                constrained_angles.push(error / sigma);
            }
            None => eprintln!("  {}: error {error:+.3e} rad, not constrained", p.name),
        }
    }
    (observables, constrained_angles)
}

fn full_noise(duration_s: f64, seed: u64) -> SimConfig {
    let mut config = SimConfig::preset("full-noise").expect("preset");
    config.duration_s = duration_s;
    config.seed = seed;
    config.gyro_box_b.enabled = false;
    config
}

/// The default tier: a 40-minute full-noise LD flight, calibrated, the result given back
/// to `reconstruct --config`, and `reconstruct --calibrate` in one go.
#[test]
fn a_calibration_is_a_config_that_reconstruct_takes_back() {
    let dir = temp_dir();
    let flight = dir.path().join("flight.mcap");
    simulate(&full_noise(2400.0, 3), &flight);
    let calib = dir.path().join("calib.json");
    let output = run_ok(&[
        "calibrate",
        flight.to_str().expect("p"),
        "-o",
        calib.to_str().expect("p"),
    ]);
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        stdout.contains("iterations") && stdout.contains("not constrained"),
        "{stdout}"
    );

    // CALIB.json is a reconstruction config: its gyro_box.A overrides and the report.
    let config = ReconstructConfig::from_file(&calib).expect("a valid ReconstructConfig");
    let report = config.calibration.clone().expect("the report");
    assert!(report.converged, "{}", report.termination);
    assert!(report.iterations >= 1 && report.cost.is_finite());
    let truth = truth_box(&flight);
    let fitted = fitted_box(&config);
    let rates = true_rates(&flight);
    let error = orientation_error(&fitted, &truth, &rates);
    let uncalibrated = BoxParams {
        misalignment_rad: [0.0; 3],
        rotation_rad: [0.0; 3],
        ..truth
    };
    let before = orientation_error(&uncalibrated, &truth, &rates);
    let predicted = report
        .predicted_orientation_error_rad
        .expect("a predicted error");
    eprintln!(
        "40 min: orientation error {error:.2e}, predicted {predicted:.2e} (uncalibrated {before:.2e})"
    );
    assert!(error < 1e-3, "orientation error {error:.2e}");
    assert!(
        error < 3.0 * predicted,
        "error {error:.2e}, predicted {predicted:.2e}"
    );
    // The LD motion turns about one axis: the report says which directions it leaves
    // unseen instead of quoting a σ for them.
    assert!(
        report.motion_axis_fraction > 0.99,
        "{}",
        report.motion_axis_fraction
    );
    assert!(report.directions.iter().any(|d| !d.constrained));
    assert!(report.note.contains("not constrained"), "{}", report.note);
    let (observables, _) = pulls(&report, &fitted, &truth);
    for pull in observables {
        assert!(
            pull.abs() < 3.0,
            "the rate error about the motion axis off by {pull:.2}σ"
        );
    }

    // Given back: reconstruct uses the angles and records the calibration.
    let recon = dir.path().join("recon.mcap");
    let summary = run_ok(&[
        "reconstruct",
        flight.to_str().expect("p"),
        "--config",
        calib.to_str().expect("p"),
        "-o",
        recon.to_str().expect("p"),
        "--json",
    ]);
    let summary: serde_json::Value = serde_json::from_slice(&summary.stdout).expect("json");
    assert_eq!(summary["rejected"].as_u64(), Some(0), "{summary}");
    let log = LogFile::open(&recon).expect("recon");
    let record = log
        .metadata("calibration")
        .expect("meta")
        .expect("calibration record");
    for key in [
        "gyro_box.A.misalignment_rad",
        "gyro_box.A.rotation_rad",
        "gyro_box.A.misalignment_sigma_rad",
        "gyro_box.A.rotation_sigma_rad",
        "iterations",
        "cost",
        "termination",
    ] {
        assert!(record.contains_key(key), "calibration record lacks {key}");
    }
    let recorded: [f64; 3] =
        serde_json::from_str(&record["gyro_box.A.rotation_rad"]).expect("array");
    assert_eq!(recorded, fitted.rotation_rad);
    let sigmas: Vec<Option<f64>> =
        serde_json::from_str(&record["gyro_box.A.rotation_sigma_rad"]).expect("array");
    assert_eq!(sigmas.len(), 3);
    let used = log
        .metadata("reconstruction")
        .expect("meta")
        .expect("record");
    let used_rotation: [f64; 3] =
        serde_json::from_str(&used["gyro_box.A.rotation_rad"]).expect("array");
    assert_eq!(used_rotation, fitted.rotation_rad);

    // reconstruct --calibrate: the fit, then the reconstruction with it, in one command;
    // --fit adds the gains and the lag, which come back in the record with their σ.
    let once = dir.path().join("once.mcap");
    let summary = run_ok(&[
        "reconstruct",
        flight.to_str().expect("p"),
        "--calibrate",
        "--fit",
        "gains,lag",
        "-o",
        once.to_str().expect("p"),
        "--json",
    ]);
    let summary: serde_json::Value = serde_json::from_slice(&summary.stdout).expect("json");
    assert!(
        summary["calibration"]["iterations"].as_u64().is_some(),
        "{summary}"
    );
    assert_eq!(summary["rejected"].as_u64(), Some(0), "{summary}");
    let log = LogFile::open(&once).expect("once");
    let record = log
        .metadata("calibration")
        .expect("meta")
        .expect("calibration record");
    for key in [
        "gyro_box.A.gains",
        "gyro_box.A.gains_sigma",
        "gyro_box.A.readout_lag_s",
        "gyro_box.A.readout_lag_sigma_s",
    ] {
        assert!(record.contains_key(key), "calibration record lacks {key}");
    }
    let gains: [f64; 3] = serde_json::from_str(&record["gyro_box.A.gains"]).expect("array");
    let lag_s: f64 = record["gyro_box.A.readout_lag_s"].parse().expect("lag");
    // Within the priors' bounds (4 × 7e-5 and 4 × 0.1 ms about instrument's 1 and 38 ms).
    assert!(
        gains.iter().all(|k| (k - 1.0).abs() <= 2.8e-4 + 1e-12),
        "{gains:?}"
    );
    assert!((lag_s - 0.038).abs() <= 4e-4 + 1e-12, "{lag_s}");
    let used = log
        .metadata("reconstruction")
        .expect("meta")
        .expect("record");
    let used_gains: [f64; 3] = serde_json::from_str(&used["gyro_box.A.gains"]).expect("array");
    assert_eq!(
        used_gains, gains,
        "the reconstruction used the fitted gains"
    );
    let fitted_too = BoxParams {
        misalignment_rad: serde_json::from_str(&record["gyro_box.A.misalignment_rad"])
            .expect("array"),
        rotation_rad: serde_json::from_str(&record["gyro_box.A.rotation_rad"]).expect("array"),
        gains,
        readout_lag_s: lag_s,
    };
    let error = orientation_error(&fitted_too, &truth, &rates);
    assert!(
        error < 1e-3,
        "with gains and lag: orientation error {error:.2e}"
    );
}

#[test]
fn a_flight_too_short_for_the_warm_up_is_refused_by_name() {
    let dir = temp_dir();
    let flight = dir.path().join("short.mcap");
    let mut config = SimConfig::preset("white-noise").expect("preset");
    config.duration_s = 300.0;
    simulate(&config, &flight);
    let out = gyrostar(&[
        "calibrate",
        flight.to_str().expect("p"),
        "-o",
        dir.path().join("c.json").to_str().expect("p"),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("too few star-camera solutions"), "{stderr}");
    assert!(!dir.path().join("c.json").exists());
}

/// The acceptance tier: 6 h full-noise LD flights with the paper's random angles.
#[test]
#[ignore = "acceptance: three 6 h full-noise flights (~3 min each)"]
fn six_hour_flights_calibrate_to_the_paper() {
    for seed in [11, 12, 13] {
        let dir = temp_dir();
        let flight = dir.path().join("full6h.mcap");
        simulate(&full_noise(6.0 * 3600.0, seed), &flight);
        let calib = dir.path().join("calib.json");
        let started = std::time::Instant::now();
        run_ok(&[
            "calibrate",
            flight.to_str().expect("p"),
            "-o",
            calib.to_str().expect("p"),
        ]);
        let elapsed_s = started.elapsed().as_secs_f64();
        let config = ReconstructConfig::from_file(&calib).expect("config");
        let report = config.calibration.clone().expect("report");
        let (truth, fitted) = (truth_box(&flight), fitted_box(&config));
        let error = orientation_error(&fitted, &truth, &true_rates(&flight));
        let predicted = report
            .predicted_orientation_error_rad
            .expect("a predicted error");
        eprintln!(
            "seed {seed}: {} iterations ({}), {elapsed_s:.1} s, orientation error {error:.2e} (predicted {predicted:.2e})",
            report.iterations, report.termination
        );
        let (observables, angles) = pulls(&report, &fitted, &truth);
        let recon = dir.path().join("recon.mcap");
        run_ok(&[
            "reconstruct",
            flight.to_str().expect("p"),
            "--config",
            calib.to_str().expect("p"),
            "-o",
            recon.to_str().expect("p"),
        ]);
        let stats = throw_stats(&recon, &flight, 35.0, 45.0, 600.0);
        let (rms, throws) = (stats.pooled_arcsec, stats.n_throws);
        eprintln!("seed {seed}: calibrated RMS {rms:.2}″ over {throws} throws of 35–45 s");
        assert!(report.converged, "seed {seed}: {}", report.termination);
        assert!(error <= 1e-3, "seed {seed}: orientation error {error:.2e}");
        assert!(
            error <= 3.0 * predicted,
            "seed {seed}: error {error:.2e}, predicted {predicted:.2e}"
        );
        for pull in observables.iter().chain(&angles) {
            assert!(pull.abs() <= 3.0, "seed {seed}: off by {pull:.2}σ");
        }
        assert!(rms <= 14.9, "seed {seed}: calibrated RMS {rms:.2}″");
    }
}
