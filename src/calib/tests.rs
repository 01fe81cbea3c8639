//! Tests of the calibration on in-memory flights: a motion propagated exactly at
//! 100.16 Hz, ideal readings `body_rate_between(A_k, A_k+1)` through a gyro box with known
//! angles, white noise and a constant bias from named seeds, star-camera fixes from the
//! truth every 40 s.

use nalgebra::{Matrix3, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use super::params::{ALL_PARAMS, BoxParams, Param};
use super::problem::{NoiseModel, Problem, Window};
use super::{CalibConfig, calibrate, orientation_error};
use crate::filter::{
    BiasModel, FilterConfig, FilterInputs, GyroModel, GyroSample, StarCameraSolution,
};
use crate::model::attitude::Attitude;
use crate::model::gyro::GyroBox;
use crate::model::kinematics::{body_rate_between, exp_so3, propagate_rotation};
use crate::model::time::{SENSOR_RATE_HZ, SampleClock, Timestamp};
use crate::model::units::{arcsec_to_rad, deg_to_rad};

/// Which motion a test flight makes.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
enum Motion {
    /// About one camera axis, the LD flight's azimuth at 54° elevation: a 0.3°/s turn and
    /// an 80 s swing of 2°/s.
    OneAxis,
    /// The same plus swings about the two other axes: every direction seen.
    Varied,
}

fn rate_rad_s(motion: Motion, t_s: f64) -> Vector3<f64> {
    let el = deg_to_rad(54.0);
    let up = Vector3::new(0.0, el.sin(), el.cos());
    let swing = std::f64::consts::TAU * t_s / 80.0;
    let main = up * (deg_to_rad(0.3) + deg_to_rad(2.0) * swing.sin());
    match motion {
        Motion::OneAxis => main,
        Motion::Varied => {
            main + Vector3::new(
                deg_to_rad(0.8) * (std::f64::consts::TAU * t_s / 57.0).sin(),
                deg_to_rad(0.6) * (std::f64::consts::TAU * t_s / 131.0).cos(),
                0.0,
            )
        }
    }
}

struct Flight {
    gyro: Vec<GyroSample>,
    fixes: Vec<StarCameraSolution>,
    truth: BoxParams,
    rates: Vec<Vector3<f64>>,
    noise: NoiseModel,
}

fn truth_params() -> BoxParams {
    BoxParams {
        misalignment_rad: [0.006, -0.009, 0.004],
        rotation_rad: [0.17, -0.12, 0.21],
        gains: [1.0, 1.0, 1.0],
        readout_lag_s: 0.0,
    }
}

fn fly(duration_s: f64, motion: Motion, truth: BoxParams, lag_samples: usize, seed: u64) -> Flight {
    fly_with(duration_s, motion, truth, lag_samples, seed, 13.7)
}

/// [`fly`] with the first solution at `fix_offset_s` (then every 40 s).
fn fly_with(
    duration_s: f64,
    motion: Motion,
    truth: BoxParams,
    lag_samples: usize,
    seed: u64,
    fix_offset_s: f64,
) -> Flight {
    let clock = SampleClock::new(
        Timestamp::from_utc(2012, 12, 29, 3, 0, 0.0).expect("valid date"),
        SENSOR_RATE_HZ,
    );
    let n = (duration_s * SENSOR_RATE_HZ) as usize;
    let times: Vec<Timestamp> = (0..n as u64).map(|k| clock.sample_time(k)).collect();
    let mut attitude = Attitude::new(1.2, -0.7, 0.4).equatorial_from_camera();
    let mut truth_attitudes = Vec::with_capacity(n);
    let mut rates = Vec::with_capacity(n);
    for k in 0..n {
        truth_attitudes.push(attitude);
        let dt_s = if k + 1 < n {
            times[k + 1].seconds_since(times[k])
        } else {
            1.0 / SENSOR_RATE_HZ
        };
        let omega = rate_rad_s(motion, times[k].seconds_since(times[0]));
        let next = propagate_rotation(&attitude, &omega, dt_s);
        rates.push(body_rate_between(&attitude, &next, dt_s));
        attitude = next;
    }
    let gyro_box = GyroBox::new(truth.geometry(), truth.gains);
    let white_rad_s = arcsec_to_rad(40.0);
    let bias = Vector3::new(
        arcsec_to_rad(12.0),
        arcsec_to_rad(-7.0),
        arcsec_to_rad(15.0),
    );
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut normal = move || rng.sample::<f64, _>(StandardNormal);
    let gyro = (0..n)
        .map(|k| {
            let noise = Vector3::new(normal(), normal(), normal()) * white_rad_s;
            GyroSample {
                t: times[k],
                rate_rad_s: gyro_box.read(&rates[k.saturating_sub(lag_samples)], &bias) + noise,
            }
        })
        .collect();
    let mut fix_rng = ChaCha8Rng::seed_from_u64(seed ^ 0xf1c5);
    let mut fix_normal = move || fix_rng.sample::<f64, _>(StandardNormal);
    let mut fixes = Vec::new();
    let mut t_fix_s = fix_offset_s;
    while t_fix_s < duration_s - 1.0 {
        let t = times[0].offset_by_s(t_fix_s).expect("in range");
        let k = times.partition_point(|&ti| ti <= t) - 1;
        let rotation = truth_attitudes[k] * exp_so3(&(rates[k] * t.seconds_since(times[k])));
        let at = Attitude::from_equatorial_from_camera(&rotation);
        let sigma_rad = arcsec_to_rad(1.5);
        let sigma_ra_rad = sigma_rad / at.dec_rad.cos();
        let sigma_roll_rad = arcsec_to_rad(48.0);
        fixes.push(StarCameraSolution {
            t,
            publish_time: t,
            camera: 0,
            attitude: Attitude::new(
                at.ra_rad + sigma_ra_rad * fix_normal(),
                at.dec_rad + sigma_rad * fix_normal(),
                at.roll_rad + sigma_roll_rad * fix_normal(),
            ),
            sigma_ra_rad,
            sigma_dec_rad: sigma_rad,
            sigma_roll_rad,
        });
        t_fix_s += 40.0;
    }
    Flight {
        gyro,
        fixes,
        truth: BoxParams {
            readout_lag_s: lag_samples as f64 / SENSOR_RATE_HZ,
            ..truth
        },
        rates,
        noise: NoiseModel {
            white_noise_rad_s_per_sqrt_hz: Vector3::repeat(white_rad_s / SENSOR_RATE_HZ.sqrt()),
            bias_model: BiasModel::RandomWalk {
                sigma_rad_s_per_sqrt_s: arcsec_to_rad(0.05),
            },
        },
    }
}

fn window(flight: &Flight) -> Vec<Window> {
    vec![Window {
        gyro: flight.gyro.clone(),
        fixes: flight.fixes.clone(),
    }]
}

/// The innovations of the sensitivity passes are the filter's own (gate off).
#[test]
fn sensitivity_passes_reproduce_the_filter_innovations() {
    let flight = fly(900.0, Motion::Varied, truth_params(), 0, 1);
    // Run them somewhere off the truth, where the innovations are large.
    let mut at = flight.truth;
    at.rotation_rad[1] += 0.01;
    at.misalignment_rad[0] -= 0.003;
    let windows = window(&flight);
    let problem =
        Problem::new(&windows, flight.noise, &FilterConfig::default(), 0.0, 6).expect("valid");
    let evaluation = problem.evaluate(&at).expect("runs");
    let model: GyroModel = problem.gyro_model(&at).expect("regular");
    let inputs = FilterInputs {
        gyro: &flight.gyro,
        fixes: &flight.fixes,
        model: &model,
    };
    let reconstruction =
        crate::filter::reconstruct(&inputs, problem.filter_config()).expect("filters");
    let (mut compared, mut chi2_sum) = (0, 0.0);
    for row in &evaluation.rows {
        let residual = &reconstruction.residuals[row.fix];
        assert_eq!(residual.t, row.t);
        let innovation = match row.pass {
            crate::filter::Pass::Forward => residual.fwd,
            crate::filter::Pass::Backward => residual.bwd,
        }
        .expect("an innovation where the pass has one");
        let dec = flight.fixes[row.fix].attitude.dec_rad - row.innovation_rad[0];
        let want = [
            innovation.ddec_rad,
            innovation.droll_rad,
            innovation.dxdec_rad / dec.cos(),
        ];
        for a in 0..3 {
            assert!(
                (row.innovation_rad[a] - want[a]).abs() < 1e-12,
                "{:?} at {}: {:?} vs {want:?}",
                row.pass,
                row.t,
                row.innovation_rad
            );
        }
        let chi2 = row.residual.norm_squared();
        assert!(
            (chi2 - innovation.chi2).abs() < 1e-9 * (1.0 + chi2),
            "{chi2} vs {}",
            innovation.chi2
        );
        chi2_sum += innovation.chi2;
        compared += 1;
    }
    assert!(
        chi2_sum / compared as f64 > 10.0,
        "off the truth the innovations are large"
    );
    // Every solution but the first (forward) and last (backward).
    assert_eq!(compared, 2 * flight.fixes.len() - 2);
}

/// The Jacobian computed inside the pass agrees with central differences of the
/// residuals, for every parameter, near the solution.
#[test]
fn jacobian_matches_central_differences() {
    let mut truth = truth_params();
    truth.gains = [1.0004, 0.9995, 1.0002];
    let flight = fly(900.0, Motion::Varied, truth, 3, 2);
    let mut at = flight.truth;
    at.rotation_rad[0] += 1e-4;
    at.misalignment_rad[2] += 6e-5;
    // Away from a multiple of the sample interval, where the lag's derivative jumps.
    at.readout_lag_s += 0.0001;
    let windows = window(&flight);
    let problem =
        Problem::new(&windows, flight.noise, &FilterConfig::default(), 0.0, 10).expect("valid");
    let base = problem.evaluate(&at).expect("runs");
    let all = Param::set(true, true);
    for param in all {
        let h = match param {
            Param::ReadoutLag => 2e-6,
            Param::Gain(_) => 1e-6,
            _ => 1e-6,
        };
        let mut plus = at;
        plus.set(param, at.get(param) + h);
        let mut minus = at;
        minus.set(param, at.get(param) - h);
        let (p, m) = (
            problem.evaluate(&plus).expect("runs"),
            problem.evaluate(&minus).expect("runs"),
        );
        assert_eq!(p.rows.len(), base.rows.len());
        let (mut diff2, mut norm2) = (0.0, 0.0);
        for ((row, rp), rm) in base.rows.iter().zip(&p.rows).zip(&m.rows) {
            let numeric = (rp.residual - rm.residual) / (2.0 * h);
            let analytic: Vector3<f64> = row.jacobian.column(param.index()).into_owned();
            diff2 += (numeric - analytic).norm_squared();
            norm2 += numeric.norm_squared();
        }
        let relative = (diff2 / norm2).sqrt();
        // Rotations and the lag: ~1e-3. Misalignments and gains also change the rate-noise
        // covariance, hence S and the gain, which the derivative holds fixed: terms of
        // ~|r| per radian against columns of only ~500 per radian (the bias states take
        // most of a misalignment's effect), ~3e-3 here.
        assert!(
            relative < 1e-2,
            "{}: relative error {relative:e}",
            param.name()
        );
        assert!(
            norm2 > 0.0,
            "{}: the residuals do depend on it",
            param.name()
        );
    }
    assert_eq!(base.rows[0].jacobian.ncols(), ALL_PARAMS);
}

fn rates_error(flight: &Flight, fitted: &BoxParams) -> f64 {
    let c_fit: Matrix3<f64> = fitted.camera_from_gyro().expect("regular");
    let c_true = flight.truth.camera_from_gyro().expect("regular");
    orientation_error(&c_fit, &c_true, &flight.rates).expect("rates")
}

/// On motion about all three axes every angle is found, within 3σ, from zero.
#[test]
fn varied_motion_constrains_every_angle() {
    let flight = fly(3600.0, Motion::Varied, truth_params(), 0, 3);
    let windows = window(&flight);
    let given = BoxParams {
        misalignment_rad: [0.0; 3],
        rotation_rad: [0.0; 3],
        gains: [1.0; 3],
        readout_lag_s: 0.0,
    };
    let config = CalibConfig::default();
    let c = calibrate(
        &windows,
        &given,
        flight.noise,
        &config,
        &FilterConfig::default(),
    )
    .expect("calibrates");
    assert!(c.termination.converged(), "{:?}", c.termination);
    let error = rates_error(&flight, &c.fitted);
    assert!(error < 5e-4, "orientation error {error:e}");
    for (i, param) in c.params.iter().enumerate() {
        assert!(
            c.uncertainty.constrained[i],
            "{} not constrained",
            param.name()
        );
        let sigma = c.uncertainty.sigma[i];
        let off = c.fitted.get(*param) - flight.truth.get(*param);
        assert!(
            off.abs() < 3.0 * sigma,
            "{}: off by {off:e}, σ {sigma:e}",
            param.name()
        );
        assert!(sigma < 5e-4, "{}: σ {sigma:e}", param.name());
    }
    assert!(c.uncertainty.directions.iter().all(|d| d.constrained));
    // The cost is what the filter's own S predicts: χ²/dof near 1.
    let reduced = c.uncertainty.reduced_chi2;
    assert!((0.7..1.4).contains(&reduced), "χ²/dof {reduced}");
    assert!(
        c.iterations <= 6,
        "{} iterations: {:#?}",
        c.iterations,
        c.history
    );
    // The closed-form guess got within a degree.
    let guess_error = rates_error(&flight, &c.first_guess);
    assert!(
        guess_error < deg_to_rad(1.0),
        "first guess off by {guess_error:e}"
    );
}

/// On motion about one axis the rotation about it (and the misalignments that only tilt
/// what is perpendicular to it) are reported as unseen; the pointing still is right.
#[test]
fn one_axis_motion_reports_the_unseen_directions() {
    let flight = fly(3600.0, Motion::OneAxis, truth_params(), 0, 4);
    let windows = window(&flight);
    let given = BoxParams {
        misalignment_rad: [0.0; 3],
        rotation_rad: [0.0; 3],
        gains: [1.0; 3],
        readout_lag_s: 0.0,
    };
    let c = calibrate(
        &windows,
        &given,
        flight.noise,
        &CalibConfig::default(),
        &FilterConfig::default(),
    )
    .expect("calibrates");
    assert!(c.termination.converged(), "{:?}", c.termination);
    let error = rates_error(&flight, &c.fitted);
    assert!(error < 5e-4, "orientation error {error:e}");
    let constrained = c
        .uncertainty
        .directions
        .iter()
        .filter(|d| d.constrained)
        .count();
    assert_eq!(constrained, 3, "{:?}", c.uncertainty.directions);
    assert!(c.motion.fraction > 0.999, "{:?}", c.motion);
    let el = deg_to_rad(54.0);
    let up = Vector3::new(0.0, el.sin(), el.cos());
    assert!(c.motion.axis.dot(&up) > 0.999, "{:?}", c.motion.axis);
    // Angles with a part in an unseen direction have no σ to quote.
    assert!(c.uncertainty.constrained.iter().any(|c| !c));
}

/// The fit lands on the cost's own minimum, though its Jacobian holds the filter's gain
/// fixed: along each angle the exact cost's minimum (a parabola through three
/// evaluations) is within a fifth of the cost's own width (ΔΣχ² = 1) of the solution.
#[test]
fn the_solution_is_the_minimum_of_the_exact_cost() {
    let flight = fly(2400.0, Motion::Varied, truth_params(), 0, 5);
    let windows = window(&flight);
    let given = BoxParams {
        misalignment_rad: [0.0; 3],
        rotation_rad: [0.0; 3],
        gains: [1.0; 3],
        readout_lag_s: 0.0,
    };
    let config = CalibConfig {
        cost_tolerance: 1e-4,
        ..CalibConfig::default()
    };
    let filter = FilterConfig::default();
    let c = calibrate(&windows, &given, flight.noise, &config, &filter).expect("calibrates");
    let problem = Problem::new(&windows, flight.noise, &filter, config.warmup_s, 6).expect("ok");
    let cost = |p: &BoxParams| {
        let prior: f64 = Param::ANGLES
            .iter()
            .zip(&c.prior_sigma)
            .map(|(q, s)| (p.get(*q) / s).powi(2))
            .sum();
        problem.evaluate(p).expect("runs").cost + prior
    };
    let at = cost(&c.fitted);
    for (i, param) in c.params.iter().enumerate() {
        let h = c.uncertainty.sigma[i];
        let mut plus = c.fitted;
        plus.set(*param, c.fitted.get(*param) + h);
        let mut minus = c.fitted;
        minus.set(*param, c.fitted.get(*param) - h);
        let (f_plus, f_minus) = (cost(&plus), cost(&minus));
        let curvature = (f_plus - 2.0 * at + f_minus) / (h * h);
        let shift = -(f_plus - f_minus) / (2.0 * h) / curvature;
        let width = (2.0 / curvature).sqrt();
        assert!(
            shift.abs() < 0.2 * width,
            "{}: the exact minimum is {:.2} widths away",
            param.name(),
            shift / width
        );
    }
}

/// `--fit lag`: a lag 1.5 ms off moves back to the truth, within its σ. The metric sees
/// the lag through the rates at the solutions (a reading late by δ misplaces the attitude
/// by δ·(ω_end − ω_start) over a throw, mostly in roll here), so here the solutions fall
/// at the swing's peak rate; at turnarounds, where the LD flight's cameras take their
/// images, it is barely seen, and `instrument`'s 0.1 ms is what there is.
#[test]
fn the_readout_lag_can_be_fitted() {
    let flight = fly_with(2400.0, Motion::Varied, truth_params(), 3, 6, 20.0);
    let windows = window(&flight);
    let given = BoxParams {
        misalignment_rad: [0.0; 3],
        rotation_rad: [0.0; 3],
        gains: [1.0; 3],
        readout_lag_s: flight.truth.readout_lag_s + 1.5e-3,
    };
    let config = CalibConfig {
        fit_readout_lag: true,
        readout_lag_prior_sigma_s: 2e-3,
        ..CalibConfig::default()
    };
    let c = calibrate(
        &windows,
        &given,
        flight.noise,
        &config,
        &FilterConfig::default(),
    )
    .expect("calibrates");
    assert!(c.termination.converged(), "{:?}", c.termination);
    let i = c
        .params
        .iter()
        .position(|p| *p == Param::ReadoutLag)
        .expect("fitted");
    let (sigma, off) = (
        c.uncertainty.sigma[i],
        c.fitted.readout_lag_s - flight.truth.readout_lag_s,
    );
    assert!(
        off.abs() < 3.0 * sigma,
        "lag off by {off:e} s, σ {sigma:e} s"
    );
    assert!(
        off.abs() < 0.5e-3 && sigma < 1e-3,
        "lag off by {off:e} s, σ {sigma:e} s"
    );
    let error = rates_error(&flight, &c.fitted);
    assert!(error < 5e-4, "orientation error {error:e}");
}
