//! The bias bank ([`crate::filter::BiasBank`]): its reduced sigma-point prediction
//! against the 6-state filter it contains, and against a drift it models.

use super::*;
use crate::filter::{BiasBank, FilterConfig, reconstruct};
use crate::model::power_law::Lorentzian;

/// Largest difference of two reconstructions' averaged angles, rad, and of their σ's,
/// relative.
fn largest_differences(a: &Reconstruction, b: &Reconstruction) -> (f64, f64) {
    assert_eq!(a.averaged.len(), b.averaged.len());
    let mut angle: f64 = 0.0;
    let mut sigma: f64 = 0.0;
    for (x, y) in a.averaged.iter().zip(&b.averaged) {
        angle = angle
            .max((x.attitude.dec_rad - y.attitude.dec_rad).abs())
            .max(wrap_pi(x.attitude.ra_rad - y.attitude.ra_rad).abs())
            .max(wrap_pi(x.attitude.roll_rad - y.attitude.roll_rad).abs());
        sigma = sigma
            .max((x.sigma_dec_rad / y.sigma_dec_rad - 1.0).abs())
            .max((x.sigma_ra_rad / y.sigma_ra_rad - 1.0).abs());
    }
    (angle, sigma)
}

/// A bank of the random walk alone (18 states, 15 of them empty) is the 6-state filter:
/// the regression on the summed biases reproduces the unscented transform's own
/// covariances, and the expanded Joseph form its update, to rounding.
#[test]
fn a_bank_of_one_random_walk_is_the_six_state_filter() {
    let sigma_rw = arcsec_to_rad(0.05);
    let mut sim = simulate(&Scenario {
        duration_s: 1800.0,
        gyro_box: tilted_box(),
        bias_rad_s: Vector3::new(20.0, -10.0, 5.0).map(arcsec_to_rad),
        bias_model: BiasModel::RandomWalk {
            sigma_rad_s_per_sqrt_s: sigma_rw,
        },
        seed: 0x17_0001,
        ..Scenario::default()
    });
    let config = FilterConfig::default();
    let six = reconstruct(&sim.inputs(), &config).expect("6 states");
    sim.model.bias_model = BiasModel::Bank(BiasBank::new([sigma_rw; 3], &[]).expect("bank"));
    let bank = reconstruct(&sim.inputs(), &config).expect("bank");
    let (angle, sigma) = largest_differences(&six, &bank);
    assert!(angle < 1e-11, "angles differ by {angle:e} rad");
    assert!(sigma < 1e-9, "σ's differ by {sigma:e}");
    assert_eq!(six.residuals.len(), bank.residuals.len());
}

/// A bias that drifts as a Gauss–Markov process (τ = 30 s, σ = 3″/s, against solutions
/// every 40 s): the filter given that process (one member: z of the combination is the
/// whole state, so the two-filter combination with the prior removed is exact) is as
/// good as the best of five random walks around the matched one (within 1 %: between
/// solutions neither model predicts the drift, the data decide), and its σ's tell the
/// truth (its claim within 10 % of the pooled throw RMS; the matched random walk claims
/// 10 % more, and a random walk of half its σ 19 % less).
#[test]
fn a_bank_that_models_the_drift_matches_the_best_random_walk_and_says_so() {
    let (tau_s, sigma) = (30.0, arcsec_to_rad(3.0));
    let scenario = |bias_model| Scenario {
        duration_s: 4.0 * 3600.0,
        bias_rad_s: Vector3::new(20.0, -10.0, 5.0).map(arcsec_to_rad),
        bias_model,
        bias_drift: Some((tau_s, sigma)),
        seed: 0x17_0002,
        ..Scenario::default()
    };
    let config = FilterConfig::default();
    let member = Lorentzian {
        corner_hz: 1.0 / (std::f64::consts::TAU * tau_s),
        variance: sigma * sigma,
    };
    let bank = BiasModel::Bank(BiasBank::new([0.0; 3], &[[member; 3]]).expect("bank"));
    let sim = simulate(&scenario(bank));
    let with_bank = reconstruct(&sim.inputs(), &config).expect("bank");
    let bank_rms = pooled_throw_rms_arcsec(&sim, &with_bank, 2);
    let bank_claim = ukf_throw_rms_arcsec(&with_bank, 2);
    // The random walk of the same short-term drift, and a few around it.
    let matched = sigma * (2.0 / tau_s).sqrt();
    let best_walk = [0.25, 0.5, 1.0, 2.0, 4.0]
        .iter()
        .map(|f| {
            let sim = simulate(&scenario(BiasModel::RandomWalk {
                sigma_rad_s_per_sqrt_s: matched * f,
            }));
            let walk = reconstruct(&sim.inputs(), &config).expect("walk");
            pooled_throw_rms_arcsec(&sim, &walk, 2)
        })
        .fold(f64::INFINITY, f64::min);
    println!("bank {bank_rms:.3}″ (claims {bank_claim:.3}″), best random walk {best_walk:.3}″");
    assert!(
        bank_rms < 1.01 * best_walk,
        "bank {bank_rms:.3}″ vs random walk {best_walk:.3}″"
    );
    assert!(
        (bank_claim / bank_rms - 1.0).abs() < 0.10,
        "claims {bank_claim:.3}″, is {bank_rms:.3}″"
    );
}
