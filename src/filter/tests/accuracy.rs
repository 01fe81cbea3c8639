//! Accuracy: noise-free reconstruction, dead reckoning, readout lag, the white-noise
//! figure of appendix A, and a constant bias.

use nalgebra::Vector3;

use super::*;
use crate::filter::{FilterConfig, dead_reckon, reconstruct};
use crate::model::units::rad_to_arcsec;

fn noise_free(scenario: Scenario) -> Scenario {
    Scenario {
        gyro_noise_rad_s: 0.0,
        fix_sigma_arcsec: 0.0,
        fix_roll_sigma_arcsec: 0.0,
        ..scenario
    }
}

/// Fixes exactly on the truth but claiming the usual σ's.
fn exact_fixes(sim: &mut Simulated) {
    for fix in &mut sim.fixes {
        fix.sigma_dec_rad = arcsec_to_rad(1.5);
        fix.sigma_ra_rad = arcsec_to_rad(1.5) / fix.attitude.dec_rad.cos();
        fix.sigma_roll_rad = arcsec_to_rad(48.0);
    }
}

/// Largest |error| of any angle over the averaged estimates between `from_s` and `to_s`.
fn worst_error_arcsec(sim: &Simulated, recon: &Reconstruction, from_s: f64, to_s: f64) -> f64 {
    recon
        .averaged
        .iter()
        .filter(|e| (from_s..=to_s).contains(&e.t.seconds_since(sim.gyro[0].t)))
        .map(|e| {
            let [ddec, dxdec, droll] = error_arcsec(e, &sim.truth[e.sample]);
            ddec.abs().max(dxdec.abs()).max(droll.abs())
        })
        .fold(0.0, f64::max)
}

#[test]
fn noise_free_reconstruction_is_exact() {
    let mut sim = simulate(&noise_free(Scenario {
        duration_s: 1800.0,
        ..Scenario::default()
    }));
    exact_fixes(&mut sim);
    let recon = reconstruct(&sim.inputs(), &FilterConfig::default()).expect("runs");
    assert_eq!(recon.averaged.len(), sim.gyro.len());
    assert!(recon.rejections.is_empty());
    let worst = worst_error_arcsec(&sim, &recon, 0.0, 1800.0);
    assert!(worst < 0.05, "3 states: worst error {worst:.2e}″");
}

/// With bias states the passes start with a 30″/s bias prior: while it settles, the
/// angles are uncertain by ~1000″ and the unscented mean carries the curvature of the
/// Euler angles (second order in that σ, well inside it). Away from the ends, exact.
#[test]
fn noise_free_reconstruction_with_bias_states_is_exact_after_warm_up() {
    let mut sim = simulate(&noise_free(Scenario {
        duration_s: 1800.0,
        gyro_box: tilted_box(),
        bias_model: BiasModel::RandomWalk {
            sigma_rad_s_per_sqrt_s: arcsec_to_rad(0.01),
        },
        ..Scenario::default()
    }));
    exact_fixes(&mut sim);
    let recon = reconstruct(&sim.inputs(), &FilterConfig::default()).expect("runs");
    let worst_warm_up = worst_error_arcsec(&sim, &recon, 0.0, 1800.0);
    assert!(
        worst_warm_up < 2.0,
        "6 states, warm-up included: {worst_warm_up:.3}″"
    );
    let worst = worst_error_arcsec(&sim, &recon, 400.0, 1400.0);
    assert!(worst < 0.05, "6 states, after warm-up: {worst:.2e}″");
}

#[test]
fn dead_reckoning_returns_the_truth_to_rounding() {
    let sim = simulate(&noise_free(Scenario {
        duration_s: 3600.0,
        gyro_box: tilted_box(),
        ..Scenario::default()
    }));
    let start = Attitude::from_equatorial_from_camera(&sim.truth[0]);
    let path = dead_reckon(start, &sim.gyro, &sim.model, &Vector3::zeros());
    let worst = path
        .iter()
        .zip(&sim.truth)
        .map(|(a, truth)| {
            rad_to_arcsec(crate::model::attitude::angular_separation_rad(
                a,
                &Attitude::from_equatorial_from_camera(truth),
            ))
        })
        .fold(0.0, f64::max);
    assert!(worst < 1e-5, "dead reckoning off by {worst:.2e}″ after 1 h");
}

#[test]
fn readout_lag_is_removed() {
    let scenario = noise_free(Scenario {
        duration_s: 900.0,
        lag_samples: 3,
        ..Scenario::default()
    });
    let mut sim = simulate(&scenario);
    exact_fixes(&mut sim);
    // The last `lag` of the data has no lagged reading: leave it and its fix out.
    let last_fix_t = sim.fixes.last().expect("fixes").t;
    let check = |recon: &Reconstruction| {
        recon
            .averaged
            .iter()
            .filter(|e| e.t <= last_fix_t)
            .map(|e| {
                let [ddec, dxdec, _] = error_arcsec(e, &sim.truth[e.sample]);
                ddec.abs().max(dxdec.abs())
            })
            .fold(0.0, f64::max)
    };
    let recon = reconstruct(&sim.inputs(), &FilterConfig::default()).expect("runs");
    let worst = check(&recon);
    assert!(worst < 0.05, "with the lag removed: {worst:.3}″");
    // The same data read as if there were no lag is visibly wrong.
    sim.model.readout_lag_s = 0.0;
    let recon = reconstruct(&sim.inputs(), &FilterConfig::default()).expect("runs");
    let worst_ignored = check(&recon);
    assert!(worst_ignored > 1.0, "lag ignored: only {worst_ignored:.3}″");
}

/// Parent-difference RMS, the UKF's own estimate of it, and appendix A, on the scan with
/// white gyro noise and solutions every 40 s of 1.5″ in dec and cross-dec and
/// `roll_sigma_arcsec` in roll.
fn white_noise_figure(duration_s: f64, roll_sigma_arcsec: f64, seed: u64) -> (f64, f64, f64) {
    let sim = simulate(&Scenario {
        duration_s,
        fix_roll_sigma_arcsec: roll_sigma_arcsec,
        seed,
        ..Scenario::default()
    });
    let recon = reconstruct(&sim.inputs(), &FilterConfig::default()).expect("runs");
    assert!(recon.rejections.is_empty(), "{:?}", recon.rejections);
    let rms = pooled_throw_rms_arcsec(&sim, &recon, 1);
    let ukf = ukf_throw_rms_arcsec(&recon, 1);
    let theory = appendix_a_arcsec(40.0 * SENSOR_RATE_HZ, 40.0 / SENSOR_RATE_HZ, 1.5);
    (rms, ukf, theory)
}

/// Appendix A is 1-D: with the roll of each solution as good as its dec (1.5″) the 3-D
/// filter meets it. With the usual 48″ in roll, the roll error turns the path travelled
/// (±25° on this scan) and the RMS sits ~10 % above it — and the filter knows: its own
/// estimate agrees with the parent difference.
#[test]
fn white_noise_two_hours_matches_appendix_a() {
    let (rms, ukf, theory) = white_noise_figure(7200.0, 1.5, 0x2_0001);
    assert!((theory - 10.39).abs() < 0.02, "appendix A {theory:.3}″");
    assert!(
        (rms / theory - 1.0).abs() < 0.10,
        "parent difference {rms:.2}″ vs appendix A {theory:.2}″"
    );
    assert!((ukf / theory - 1.0).abs() < 0.02, "UKF estimate {ukf:.2}″");
    let (rms, ukf, theory) = white_noise_figure(7200.0, 48.0, 0x2_0002);
    assert!(
        (rms / ukf - 1.0).abs() < 0.06 && ukf > 1.03 * theory,
        "roll 48″: parent difference {rms:.2}″, UKF estimate {ukf:.2}″, appendix A {theory:.2}″"
    );
}

#[test]
#[ignore = "6 h of data: run with --ignored"]
fn white_noise_six_hours_matches_appendix_a() {
    let (rms, ukf, theory) = white_noise_figure(6.0 * 3600.0, 1.5, 0x6_0001);
    eprintln!(
        "6 h, roll σ 1.5″: parent difference {rms:.3}″, UKF {ukf:.3}″, appendix A {theory:.3}″"
    );
    assert!(
        (rms / theory - 1.0).abs() < 0.08,
        "parent difference {rms:.2}″ vs appendix A {theory:.2}″"
    );
    let (rms48, ukf48, _) = white_noise_figure(6.0 * 3600.0, 48.0, 0x6_0001);
    eprintln!("6 h, roll σ 48″: parent difference {rms48:.3}″, UKF {ukf48:.3}″");
    assert!((rms48 / ukf48 - 1.0).abs() < 0.04);
}

#[test]
fn constant_bias_is_reconstructed() {
    let bias_rad_s = Vector3::new(20.0, -15.0, 10.0).map(arcsec_to_rad);
    let sim = simulate(&Scenario {
        duration_s: 3600.0,
        gyro_box: tilted_box(),
        bias_rad_s,
        bias_model: BiasModel::RandomWalk {
            sigma_rad_s_per_sqrt_s: arcsec_to_rad(0.001),
        },
        seed: 0x3_0001,
        ..Scenario::default()
    });
    let recon = reconstruct(&sim.inputs(), &FilterConfig::default()).expect("runs");
    let last_forward = recon.bias_forward.last().expect("forward bias");
    let first_backward = recon.bias_backward.first().expect("backward bias");
    for (name, estimate) in [
        ("forward, end", last_forward),
        ("backward, start", first_backward),
    ] {
        let error = (estimate.bias_rad_s - bias_rad_s).map(rad_to_arcsec);
        assert!(
            error.amax() < 1.0,
            "{name}: bias error {:?}″/s (σ {:?})",
            error.as_slice(),
            estimate.sigma_rad_s.map(rad_to_arcsec).as_slice()
        );
    }
    // With the bias estimated, the pointing is as good as without one.
    let rms = pooled_throw_rms_arcsec(&sim, &recon, 3);
    let theory = appendix_a_arcsec(40.0 * SENSOR_RATE_HZ, 40.0 / SENSOR_RATE_HZ, 1.5);
    assert!(
        rms < 1.15 * theory,
        "with a 20″/s bias: {rms:.2}″ vs {theory:.2}″"
    );
}

/// The full-state average uses the angle–bias correlations of both passes; the paper's
/// angles-only average does not, which costs most where a pass has had little time to
/// learn the bias (here: 10-minute records with a 20″/s bias).
#[test]
fn full_state_average_beats_angles_only_on_short_spans() {
    use crate::filter::Combination;
    let mut rms = [0.0; 2];
    for (i, combination) in [Combination::FullState, Combination::Angles]
        .into_iter()
        .enumerate()
    {
        let mut sum = 0.0;
        let mut count = 0;
        for seed in 0..6 {
            let sim = simulate(&Scenario {
                duration_s: 600.0,
                bias_rad_s: Vector3::new(20.0, -15.0, 10.0).map(arcsec_to_rad),
                bias_model: BiasModel::RandomWalk {
                    sigma_rad_s_per_sqrt_s: arcsec_to_rad(0.001),
                },
                seed: 0x3_1000 + seed,
                ..Scenario::default()
            });
            let config = FilterConfig {
                combination,
                ..FilterConfig::default()
            };
            let recon = reconstruct(&sim.inputs(), &config).expect("runs");
            for e in &recon.averaged {
                let [ddec, dxdec, _] = error_arcsec(e, &sim.truth[e.sample]);
                sum += ddec * ddec + dxdec * dxdec;
                count += 2;
            }
        }
        rms[i] = (sum / f64::from(count)).sqrt();
    }
    eprintln!(
        "10-min spans: full state {:.2}″, angles only {:.2}″",
        rms[0], rms[1]
    );
    assert!(
        rms[0] < rms[1] && rms[1] < 1.5 * rms[0],
        "full state {:.2}″, angles {:.2}″",
        rms[0],
        rms[1]
    );
}
