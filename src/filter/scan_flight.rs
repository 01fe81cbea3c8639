//! A synthetic, in-memory scan flight: the flight of the filter's tests and of its
//! benchmarks (`benches/filter.rs`, `examples/filter_white_noise.rs`), public for those
//! alone — nothing in the library calls it, and it is no part of the method.
//!
//! A smooth scan-like motion propagated exactly at 100.16 Hz, ideal gyro readings
//! `body_rate_between(A_k, A_k+1)` through a gyro box, noise from named seeds, star-camera
//! fixes from the truth; and the figures of a reconstruction of it against that truth
//! (the pooled throw RMS of conventions §5, appendix A). Everything is in memory and
//! plain values, so a benchmark measures the filter and not a file. Test support: it
//! panics (`expect`, `assert!`) on a flight too short to have two samples or throws to
//! pool.

use nalgebra::{Rotation3, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use super::{BiasModel, Estimate, GyroModel, GyroSample, Reconstruction, StarCameraSolution};
use crate::model::attitude::Attitude;
use crate::model::gyro::{GyroBox, GyroGeometry, MisalignmentAngles, RotationAngles};
use crate::model::kinematics::{body_rate_between, exp_so3, propagate_rotation};
use crate::model::time::{SENSOR_RATE_HZ, SampleClock, Timestamp};
use crate::model::units::{arcsec_to_rad, deg_to_rad, rad_to_arcsec, wrap_pi};

/// A simulated flight: its length, motion, gyro box and noise, star-camera fixes and
/// seed ([`Scenario::default`]: 20 minutes of scan, an ideal box, 40″/s white noise per
/// sample, a 1.5″ fix every 40 s).
pub struct Scenario {
    pub duration_s: f64,
    pub start: Attitude,
    /// A constant roll rate added to the scan (to cross roll = ±π).
    pub roll_rate_deg_s: f64,
    pub gyro_box: GyroBox,
    pub bias_rad_s: Vector3<f64>,
    /// The gyros' white noise as a per-sample σ at the scenario's 100.16 Hz, rad/s.
    pub gyro_noise_rad_s: f64,
    pub fix_sigma_arcsec: f64,
    pub fix_roll_sigma_arcsec: f64,
    pub fix_interval_s: f64,
    pub fix_offset_s: f64,
    /// Put each fix on the nearest gyro sample.
    pub fixes_on_samples: bool,
    /// The readout lag as a whole number of samples.
    pub lag_samples: usize,
    pub bias_model: BiasModel,
    /// A first-order Gauss–Markov drift added to each gyro's bias: `(τ, σ)` (s, rad/s),
    /// drawn from its own seed.
    pub bias_drift: Option<(f64, f64)>,
    pub seed: u64,
}

impl Default for Scenario {
    fn default() -> Self {
        Self {
            duration_s: 1200.0,
            start: Attitude::new(1.0, -0.6, 0.3),
            roll_rate_deg_s: 0.0,
            gyro_box: GyroBox::ideal(),
            bias_rad_s: Vector3::zeros(),
            gyro_noise_rad_s: arcsec_to_rad(40.0),
            fix_sigma_arcsec: 1.5,
            fix_roll_sigma_arcsec: 48.0,
            fix_interval_s: 40.0,
            fix_offset_s: 20.0,
            fixes_on_samples: false,
            lag_samples: 0,
            bias_model: BiasModel::None,
            bias_drift: None,
            seed: 1,
        }
    }
}

/// A gyro box with arcminute-scale misalignment, a 10°-scale rotation and gains ≠ 1.
pub fn tilted_box() -> GyroBox {
    GyroBox::new(
        GyroGeometry {
            misalignment: MisalignmentAngles::from_array([0.004, -0.007, 0.003]),
            rotation: RotationAngles::from_array([0.15, -0.2, 0.1]),
        },
        [1.003, 0.998, 1.0015],
    )
}

/// The truth and the sensors of a [`Scenario`].
pub struct Simulated {
    pub truth: Vec<Rotation3<f64>>,
    pub gyro: Vec<GyroSample>,
    pub fixes: Vec<StarCameraSolution>,
    pub model: GyroModel,
}

/// The body rate of the scan at `t_s` seconds: ~80 s period, peak 2°/s about the axes
/// across the boresight.
pub fn scan_rate_rad_s(t_s: f64, roll_rate_deg_s: f64) -> Vector3<f64> {
    let phase = std::f64::consts::TAU * t_s / 80.0;
    Vector3::new(
        deg_to_rad(2.0) * phase.sin(),
        deg_to_rad(0.02) * (std::f64::consts::TAU * t_s / 300.0).sin()
            + deg_to_rad(roll_rate_deg_s),
        deg_to_rad(0.6) * (0.7 * phase).cos() + deg_to_rad(0.05),
    )
}

/// A standard normal draw.
pub fn normal(rng: &mut ChaCha8Rng) -> f64 {
    rng.sample::<f64, _>(StandardNormal)
}

/// [`simulate`] without motion.
pub fn simulate_still(scenario: &Scenario) -> Simulated {
    simulate_with(scenario, |_, _| Vector3::zeros())
}

/// The truth and sensors of `scenario` on the scan ([`scan_rate_rad_s`]).
pub fn simulate(scenario: &Scenario) -> Simulated {
    simulate_with(scenario, scan_rate_rad_s)
}

/// The truth and sensors of `scenario` for the body rate `rate(t_s, roll_rate_deg_s)`.
pub fn simulate_with(scenario: &Scenario, rate: fn(f64, f64) -> Vector3<f64>) -> Simulated {
    let clock = SampleClock::new(
        Timestamp::from_utc(2012, 12, 29, 3, 0, 0.0).expect("valid date"),
        SENSOR_RATE_HZ,
    );
    let n = (scenario.duration_s * SENSOR_RATE_HZ) as usize;
    let times: Vec<Timestamp> = (0..n as u64).map(|k| clock.sample_time(k)).collect();
    let mut truth = Vec::with_capacity(n);
    let mut rates = Vec::with_capacity(n);
    let mut rotation = scenario.start.equatorial_from_camera();
    for k in 0..n {
        truth.push(rotation);
        if k + 1 < n {
            let dt_s = times[k + 1].seconds_since(times[k]);
            let omega = rate(times[k].seconds_since(times[0]), scenario.roll_rate_deg_s);
            let next = propagate_rotation(&rotation, &omega, dt_s);
            rates.push(body_rate_between(&rotation, &next, dt_s));
            rotation = next;
        }
    }
    rates.push(rates[n - 2]);
    let mut rng = ChaCha8Rng::seed_from_u64(scenario.seed);
    let mut drift_rng = ChaCha8Rng::seed_from_u64(scenario.seed ^ 0xd21f7);
    let draw = |rng: &mut ChaCha8Rng| Vector3::new(normal(rng), normal(rng), normal(rng));
    let mut drift = match scenario.bias_drift {
        Some((_, sigma)) => draw(&mut drift_rng) * sigma,
        None => Vector3::zeros(),
    };
    let gyro = (0..n)
        .map(|k| {
            let described = rates[k.saturating_sub(scenario.lag_samples)];
            let noise = draw(&mut rng) * scenario.gyro_noise_rad_s;
            let bias = scenario.bias_rad_s + drift;
            if let (Some((tau_s, sigma)), Some(next)) = (scenario.bias_drift, times.get(k + 1)) {
                let decay = (-next.seconds_since(times[k]) / tau_s).exp();
                drift = drift * decay + draw(&mut drift_rng) * sigma * (1.0 - decay * decay).sqrt();
            }
            GyroSample {
                t: times[k],
                rate_rad_s: scenario.gyro_box.read(&described, &bias) + noise,
            }
        })
        .collect();
    let mut fixes = Vec::new();
    let mut fix_rng = ChaCha8Rng::seed_from_u64(scenario.seed ^ 0xf1c5);
    let mut t_fix_s = scenario.fix_offset_s;
    let last_s = times[n - 1].seconds_since(times[0]);
    while t_fix_s < last_s {
        let mut t = times[0].offset_by_s(t_fix_s).expect("in range");
        let k = times.partition_point(|&ti| ti <= t) - 1;
        if scenario.fixes_on_samples {
            t = times[k];
        }
        let rotation = truth[k] * exp_so3(&(rates[k] * t.seconds_since(times[k])));
        let at = Attitude::from_equatorial_from_camera(&rotation);
        let sigma_rad = arcsec_to_rad(scenario.fix_sigma_arcsec);
        let sigma_ra_rad = sigma_rad / at.dec_rad.cos();
        let sigma_roll_rad = arcsec_to_rad(scenario.fix_roll_sigma_arcsec);
        fixes.push(StarCameraSolution {
            t,
            publish_time: t,
            camera: 0,
            attitude: Attitude::new(
                at.ra_rad + sigma_ra_rad * normal(&mut fix_rng),
                at.dec_rad + sigma_rad * normal(&mut fix_rng),
                at.roll_rad + sigma_roll_rad * normal(&mut fix_rng),
            ),
            sigma_ra_rad,
            sigma_dec_rad: sigma_rad,
            sigma_roll_rad,
        });
        t_fix_s += scenario.fix_interval_s;
    }
    let inverse = scenario.gyro_box.inverse().expect("invertible box");
    let model = GyroModel {
        camera_from_gyro_scaled: inverse.camera_from_gyro_scaled,
        readout_lag_s: scenario.lag_samples as f64 / SENSOR_RATE_HZ,
        // The per-sample σ at the scenario's 100.16 Hz as a density, d = σ/√f_s.
        white_noise_rad_s_per_sqrt_hz: Vector3::repeat(
            scenario.gyro_noise_rad_s.max(arcsec_to_rad(1.0)) / SENSOR_RATE_HZ.sqrt(),
        ),
        bias_model: scenario.bias_model,
    };
    Simulated {
        truth,
        gyro,
        fixes,
        model,
    }
}

impl Simulated {
    /// The filter's inputs: the gyro samples, the fixes and the gyro model.
    pub fn inputs(&self) -> super::FilterInputs<'_> {
        super::FilterInputs {
            gyro: &self.gyro,
            fixes: &self.fixes,
            model: &self.model,
        }
    }
}

/// Estimate minus truth on the sky, arcseconds: (ddec, dxdec, droll).
pub fn error_arcsec(estimate: &Estimate, truth: &Rotation3<f64>) -> [f64; 3] {
    let want = Attitude::from_equatorial_from_camera(truth);
    let got = &estimate.attitude;
    [
        rad_to_arcsec(got.dec_rad - want.dec_rad),
        rad_to_arcsec(wrap_pi(got.ra_rad - want.ra_rad) * want.dec_rad.cos()),
        rad_to_arcsec(wrap_pi(got.roll_rad - want.roll_rad)),
    ]
}

/// The throws between consecutive used solutions 35–45 s apart.
fn throws_35_to_45_s(recon: &Reconstruction) -> Vec<(Timestamp, Timestamp)> {
    let used: Vec<Timestamp> = recon
        .residuals
        .iter()
        .filter(|r| !r.rejected)
        .map(|r| r.t)
        .collect();
    used.windows(2)
        .map(|w| (w[0], w[1]))
        .filter(|(a, b)| (35.0..=45.0).contains(&b.seconds_since(*a)))
        .collect()
}

/// Pooled dec/cross-dec RMS (conventions §5) over the samples of the throws between used
/// solutions 35–45 s apart, leaving out the first and last `skip` throws.
pub fn pooled_throw_rms_arcsec(sim: &Simulated, recon: &Reconstruction, skip: usize) -> f64 {
    let throws = throws_35_to_45_s(recon);
    assert!(throws.len() > 2 * skip + 2, "{} throws", throws.len());
    let throws = &throws[skip..throws.len() - skip];
    let mut sum = 0.0;
    let mut count = 0usize;
    let mut e = recon.averaged.iter().peekable();
    for (start, end) in throws {
        while e.next_if(|est| est.t < *start).is_some() {}
        while let Some(est) = e.next_if(|est| est.t <= *end) {
            let [ddec, dxdec, _] = error_arcsec(est, &sim.truth[est.sample]);
            sum += ddec * ddec + dxdec * dxdec;
            count += 2;
        }
    }
    (sum / count as f64).sqrt()
}

/// Appendix A: `RMS² = (M²σθ0⁴/6 + M·σθ0²·σsc² + σsc⁴) / (M·σθ0² + 2σsc²)`.
pub fn appendix_a_arcsec(
    samples_per_throw: f64,
    step_sigma_arcsec: f64,
    sc_sigma_arcsec: f64,
) -> f64 {
    let (m, s0, sc) = (samples_per_throw, step_sigma_arcsec, sc_sigma_arcsec);
    let s02 = s0 * s0;
    let sc2 = sc * sc;
    ((m * m * s02 * s02 / 6.0 + m * s02 * sc2 + sc2 * sc2) / (m * s02 + 2.0 * sc2)).sqrt()
}

/// Largest |dec| and |cross-dec| error over the averaged estimates, arcseconds.
pub fn max_pointing_error_arcsec(sim: &Simulated, recon: &Reconstruction) -> f64 {
    recon
        .averaged
        .iter()
        .map(|est| {
            let [ddec, dxdec, _] = error_arcsec(est, &sim.truth[est.sample]);
            ddec.abs().max(dxdec.abs())
        })
        .fold(0.0, f64::max)
}

/// The UKF's own estimate of the pooled RMS (conventions §5): the root of the mean, over
/// the same samples as [`pooled_throw_rms_arcsec`], of σ_dec² and σ_ra²·cos²dec.
pub fn ukf_throw_rms_arcsec(recon: &Reconstruction, skip: usize) -> f64 {
    let throws = throws_35_to_45_s(recon);
    let throws = &throws[skip..throws.len() - skip];
    let mut sum = 0.0;
    let mut count = 0usize;
    let mut e = recon.averaged.iter().peekable();
    for (start, end) in throws {
        while e.next_if(|est| est.t < *start).is_some() {}
        while let Some(est) = e.next_if(|est| est.t <= *end) {
            let sigma_dxdec = est.sigma_ra_rad * est.attitude.dec_rad.cos();
            sum += rad_to_arcsec(est.sigma_dec_rad).powi(2) + rad_to_arcsec(sigma_dxdec).powi(2);
            count += 2;
        }
    }
    (sum / count as f64).sqrt()
}
