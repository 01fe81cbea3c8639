//! Tests of the relative fit: the decomposition, and synthetic two-box streams with a
//! scan-like motion and a drifting bias difference.

use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use super::*;
use crate::model::gyro::{GyroBox, GyroGeometry, MisalignmentAngles, RotationAngles};
use crate::model::test_rng::TestRng;
use crate::model::units::{arcsec_to_rad, deg_to_rad, rad_to_arcsec};

const RATE_HZ: f64 = 100.16;
/// 4″/√s, the paper's angle random walk.
const WHITE: f64 = 1.939e-5;

fn random_params(rng: &mut TestRng) -> BoxParams {
    BoxParams {
        misalignment_rad: rng.angles(deg_to_rad(1.5)),
        rotation_rad: rng.angles(deg_to_rad(30.0)),
        gains: [(); 3].map(|()| 1.0 + rng.range(-0.005, 0.005)),
        readout_lag_s: 0.0,
    }
}

#[test]
fn decomposition_round_trips_random_boxes() {
    let mut rng = TestRng(0x1903_0001);
    for _ in 0..500 {
        let truth = random_params(&mut rng);
        let gyro_box = GyroBox::new(
            GyroGeometry {
                misalignment: MisalignmentAngles::from_array(truth.misalignment_rad),
                rotation: RotationAngles::from_array(truth.rotation_rad),
            },
            truth.gains,
        );
        let c = gyro_box.inverse().expect("regular").camera_from_gyro_scaled;
        let back = decompose(&c).expect("regular");
        for (a, b) in back
            .misalignment_rad
            .iter()
            .chain(&back.rotation_rad)
            .chain(&back.gains)
            .zip(
                truth
                    .misalignment_rad
                    .iter()
                    .chain(&truth.rotation_rad)
                    .chain(&truth.gains),
            )
        {
            assert!((a - b).abs() < 1e-12, "{back:?} vs {truth:?}");
        }
    }
    assert!(decompose(&Matrix3::zeros()).is_none());
}

/// The camera-frame body rate of the synthetic flight: a 1°/s azimuth-like scan of 20 s
/// period about a tilted axis, with smaller motion about the other two axes.
fn body_rate(t_s: f64) -> Vector3<f64> {
    let w = |period_s: f64, phase: f64| (std::f64::consts::TAU * t_s / period_s + phase).sin();
    let scan = Vector3::new(0.1, 0.3, 0.95).normalize() * deg_to_rad(1.0) * w(20.0, 0.0);
    scan + Vector3::new(
        deg_to_rad(0.3) * w(7.3, 0.4) + deg_to_rad(0.1) * w(53.0, 1.0),
        deg_to_rad(0.25) * w(11.1, 2.0) + deg_to_rad(0.1) * w(3.7, 0.3),
        deg_to_rad(0.2) * w(5.3, 1.3),
    )
}

struct Stream {
    a: Vec<GyroSample>,
    b: Vec<GyroSample>,
    model_a: GyroModel,
    truth_b: BoxParams,
}

/// Two boxes reading `body_rate` for `duration_s`: A at lag 33 ms, B at `lag_b_s` with its
/// clock `offset_b_s` out of phase; B's bias drifts against A's by `drift_arcsec_s` over
/// ~1000 s; white noise of density `white` in each gyro.
fn stream(
    duration_s: f64,
    lag_b_s: f64,
    offset_b_s: f64,
    white: f64,
    drift_arcsec_s: f64,
    seed: u64,
) -> Stream {
    let mut rng = TestRng(seed);
    let mut normal = ChaCha8Rng::seed_from_u64(seed);
    let lag_a_s = 0.033;
    let box_a = GyroBox::new(random_params(&mut rng).geometry(), [1.0003, 0.9998, 1.0001]);
    let truth_b = BoxParams {
        readout_lag_s: lag_b_s,
        ..random_params(&mut rng)
    };
    let box_b = GyroBox::new(truth_b.geometry(), truth_b.gains);
    let sigma = white * RATE_HZ.sqrt();
    let mut noise = |v: Vector3<f64>| {
        v + Vector3::from_fn(|_, _| {
            let z: f64 = StandardNormal.sample(&mut normal);
            sigma * z
        })
    };
    let bias_a = Vector3::new(3e-5, -5e-5, 8e-5);
    let bias_b = |t_s: f64| {
        Vector3::new(-4e-5, 2e-5, 1e-5)
            + Vector3::new(1.0, -0.5, 0.7) * arcsec_to_rad(drift_arcsec_s) * (t_s / 900.0).sin()
    };
    let t0_ns = 1_356_804_000_000_000_000u64;
    let count = (duration_s * RATE_HZ) as u64;
    let at = |k: u64, offset_s: f64| {
        let t_s = k as f64 / RATE_HZ + offset_s;
        (
            t_s,
            Timestamp::from_nanos(t0_ns + (t_s * 1e9).round() as u64),
        )
    };
    let mut a = Vec::with_capacity(count as usize);
    let mut b = Vec::with_capacity(count as usize + 2);
    for k in 0..count {
        let (t_s, t) = at(k, 0.0);
        let reading = box_a.read(&body_rate(t_s - lag_a_s), &bias_a);
        a.push(GyroSample {
            t,
            rate_rad_s: noise(reading),
        });
    }
    for k in 0..count + 2 {
        let (t_s, t) = at(k, offset_b_s);
        let reading = box_b.read(&body_rate(t_s - lag_b_s), &bias_b(t_s));
        b.push(GyroSample {
            t,
            rate_rad_s: noise(reading),
        });
    }
    let model_a = GyroModel {
        camera_from_gyro_scaled: box_a.inverse().expect("regular").camera_from_gyro_scaled,
        readout_lag_s: lag_a_s,
        white_noise_rad_s_per_sqrt_hz: Vector3::repeat(white),
        bias_model: crate::filter::BiasModel::None,
    };
    Stream {
        a,
        b,
        model_a,
        truth_b,
    }
}

fn fit(s: &Stream, given: BoxParams, config: &CalibConfig, white: f64) -> RelativeFit {
    let input = RelativeInput {
        a: &s.a,
        model_a: &s.model_a,
        b: &s.b,
        given_b: given,
        white_noise_b_rad_s_per_sqrt_hz: Vector3::repeat(white),
    };
    fit_relative(&input, config, &RelativeSettings::default()).expect("fit")
}

/// Zero angles, the true gains and the given lag: what a config knows of box B.
fn given_of(truth: &BoxParams, lag_s: f64) -> BoxParams {
    BoxParams {
        misalignment_rad: [0.0; 3],
        rotation_rad: [0.0; 3],
        gains: truth.gains,
        readout_lag_s: lag_s,
    }
}

#[test]
fn noise_free_boxes_give_b_to_rounding() {
    // A constant bias difference: a drift within the 40 s windows is left in the
    // residual, and biases the angles by ~1e-7 rad here (the noisy tests drift).
    let s = stream(300.0, 0.033, 0.0, 0.0, 0.0, 0x1903_0002);
    for fit_gains in [false, true] {
        let config = CalibConfig {
            fit_gains,
            ..CalibConfig::default()
        };
        // A tiny density: the residual σ the fit weighs by (zero noise has none).
        let f = fit(&s, given_of(&s.truth_b, 0.033), &config, 1e-12);
        assert!(f.termination.converged(), "{:?}", f.termination);
        for q in Param::set(true, false) {
            let error = f.fitted.get(q) - s.truth_b.get(q);
            assert!(error.abs() < 1e-9, "{}: error {error:e}", q.name());
        }
        assert!(
            f.residual_rms_rad_s < 1e-10,
            "residual {:e}",
            f.residual_rms_rad_s
        );
        assert!(
            f.windows >= 7 && f.blocks >= 590,
            "{} {}",
            f.windows,
            f.blocks
        );
    }
}

/// Each fitted parameter within 3σ of the truth (and each angle within `max_arcsec`).
fn check_within(f: &RelativeFit, truth: &BoxParams, max_arcsec: f64) {
    for (i, &q) in f.params.iter().enumerate() {
        let error = f.fitted.get(q) - truth.get(q);
        let sigma = f.uncertainty.sigma[i];
        // Gains and lag count as constrained only at a tenth of their prior σ, which
        // 20 minutes against box A's noise do not reach: their data σ is checked alone.
        assert!(
            f.uncertainty.constrained[i] || !q.is_angle(),
            "{} not constrained",
            q.name()
        );
        eprintln!(
            "  {}: error {error:+.3e}, σ {sigma:.3e} ({:+.2}σ)",
            q.name(),
            error / sigma
        );
        assert!(
            error.abs() < 3.0 * sigma,
            "{}: error {error:e} > 3σ = {:e}",
            q.name(),
            3.0 * sigma
        );
        if q.is_angle() {
            assert!(
                rad_to_arcsec(error.abs()) < max_arcsec,
                "{}: {:.3}″",
                q.name(),
                rad_to_arcsec(error)
            );
        }
    }
}

#[test]
fn noisy_boxes_give_b_within_three_sigma() {
    let s = stream(1200.0, 0.033, 0.0, WHITE, 10.0, 0x1903_0003);
    for fit_gains in [false, true] {
        let config = CalibConfig {
            fit_gains,
            ..CalibConfig::default()
        };
        let f = fit(&s, given_of(&s.truth_b, 0.033), &config, WHITE);
        eprintln!(
            "gains {fit_gains}: χ²/dof {:.3}, residual {:.2}″/s (expected {:.2}″/s)",
            f.uncertainty.reduced_chi2,
            rad_to_arcsec(f.residual_rms_rad_s),
            rad_to_arcsec(f.expected_rms_rad_s)
        );
        check_within(&f, &s.truth_b, 120.0);
        assert!(f.uncertainty.reduced_chi2 < 1.2);
    }
}

#[test]
fn the_lag_of_b_is_found_to_a_fraction_of_a_millisecond() {
    // B's true lag 35.2 ms, given 33 ms; B's clock 4.1 ms out of phase with A's.
    let s = stream(1200.0, 0.0352, 0.0041, WHITE, 10.0, 0x1903_0004);
    let config = CalibConfig {
        fit_readout_lag: true,
        ..CalibConfig::default()
    };
    let f = fit(&s, given_of(&s.truth_b, 0.033), &config, WHITE);
    let lag_error_s = f.fitted.readout_lag_s - s.truth_b.readout_lag_s;
    let lag_sigma_s = *f.uncertainty.sigma.last().expect("lag σ");
    eprintln!(
        "lag error {:.1} µs, σ {:.1} µs",
        lag_error_s * 1e6,
        lag_sigma_s * 1e6
    );
    assert!(
        lag_error_s.abs() < 3.0 * lag_sigma_s && lag_error_s.abs() < 5e-4,
        "lag error {lag_error_s:e} s, σ {lag_sigma_s:e} s"
    );
    assert!(f.lag_search.is_some());
    check_within(&f, &s.truth_b, 120.0);
}
