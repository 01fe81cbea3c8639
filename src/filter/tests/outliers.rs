//! The outlier consensus: outliers a pass starts on (first and last solution, either side
//! of a hard gap) are excluded and the run filtered again; a flight without outliers is
//! filtered once, as without the consensus.

use super::*;
use crate::filter::{FilterConfig, FilterInputs, reconstruct, reconstruct_segmented};

/// A 6-state flight of 1500 s with a 100 s hard gap at 700–800 s: the gyro samples kept
/// and their truth.
fn flight_with_gap(seed: u64) -> (Simulated, Vec<GyroSample>, Vec<Rotation3<f64>>) {
    let sim = simulate(&Scenario {
        duration_s: 1500.0,
        bias_rad_s: Vector3::new(20.0, -15.0, 10.0).map(arcsec_to_rad),
        bias_model: BiasModel::RandomWalk {
            sigma_rad_s_per_sqrt_s: arcsec_to_rad(0.001),
        },
        seed,
        ..Scenario::default()
    });
    let t0 = sim.gyro[0].t;
    let (gyro, truth) = sim
        .gyro
        .iter()
        .zip(&sim.truth)
        .filter(|(g, _)| !(700.0..800.0).contains(&g.t.seconds_since(t0)))
        .map(|(g, r)| (*g, *r))
        .unzip();
    (sim, gyro, truth)
}

/// Moves a solution by `arcmin` on the sky (half in Dec, half across).
fn displace(fix: &mut StarCameraSolution, arcmin: f64) {
    let d = deg_to_rad(arcmin / 60.0) / 2f64.sqrt();
    fix.attitude.dec_rad += d;
    fix.attitude.ra_rad += d / fix.attitude.dec_rad.cos();
}

/// The RMS Dec and cross-Dec error at the samples inside the intervals `within`.
fn rms_error_arcsec(
    recon: &Reconstruction,
    truth: &[Rotation3<f64>],
    within: &[(Timestamp, Timestamp)],
) -> f64 {
    let (mut sum, mut n) = (0.0, 0);
    for e in &recon.averaged {
        if within.iter().any(|&(a, b)| e.t >= a && e.t <= b) {
            let [ddec, dxdec, _] = error_arcsec(e, &truth[e.sample]);
            sum += ddec * ddec + dxdec * dxdec;
            n += 2;
        }
    }
    (sum / n as f64).sqrt()
}

#[test]
fn outliers_at_the_pass_starts_are_excluded_and_the_runs_filtered_again() {
    let (mut sim, gyro, truth) = flight_with_gap(0x7_0001);
    let t0 = sim.gyro[0].t;
    let clean_fixes = sim.fixes.clone();
    let at = |s: f64| sim.fixes.iter().position(|f| f.t.seconds_since(t0) > s);
    let first = 0;
    let last = sim.fixes.len() - 1;
    // The last solution with gyro data before the gap, the first after it.
    let before_gap = at(699.0).expect("fix after 699 s") - 1;
    let after_gap = at(800.0).expect("fix after 800 s");
    let outliers = [first, before_gap, after_gap, last];
    for (&i, arcmin) in outliers.iter().zip([3.0, 4.0, 2.5, 6.0]) {
        displace(&mut sim.fixes[i], arcmin);
    }
    let inputs = FilterInputs {
        gyro: &gyro,
        ..sim.inputs()
    };
    let recon = reconstruct(&inputs, &FilterConfig::default()).expect("runs");
    assert_eq!(recon.stats.runs, 2);
    assert_eq!(
        recon.residuals.len(),
        sim.fixes.len() - 3,
        "three in the gap"
    );
    for r in &recon.residuals {
        let outlier = outliers.iter().any(|&i| sim.fixes[i].t == r.t);
        assert_eq!(r.rejected, outlier, "{:.1} s: {r:?}", r.t.seconds_since(t0));
        if outlier {
            // Reported with its innovation against a clean prediction, never applied.
            let v = r.fwd.or(r.bwd).expect("an innovation");
            assert!(
                v.rejected && v.chi2 > crate::filter::config::CHI2_3DOF_9999,
                "{v:?}"
            );
            assert!(recon.rejections.iter().any(|x| x.t == r.t));
        }
    }
    assert_eq!(recon.stats.excluded, outliers.len());
    assert_eq!(
        recon.stats.solutions_used,
        recon.residuals.len() - outliers.len()
    );
    assert!(recon.stats.consensus_reruns >= 1 && recon.stats.consensus_reruns <= 4);
    // Between the good solutions next to the outliers, as good as the flight without
    // them (beyond, the good ones are further from the ends); without the consensus, the
    // outliers show.
    let within = [
        (sim.fixes[first + 1].t, sim.fixes[before_gap - 1].t),
        (sim.fixes[after_gap + 1].t, sim.fixes[last - 1].t),
    ];
    let clean_inputs = FilterInputs {
        gyro: &gyro,
        fixes: &clean_fixes,
        ..sim.inputs()
    };
    let clean = reconstruct(&clean_inputs, &FilterConfig::default()).expect("runs");
    assert_eq!(clean.stats.consensus_reruns, 0);
    let (with, without) = (
        rms_error_arcsec(&recon, &truth, &within),
        rms_error_arcsec(&clean, &truth, &within),
    );
    eprintln!("RMS error {with:.2}″ with the outliers excluded, {without:.2}″ clean");
    assert!(with < 1.1 * without, "{with:.2}″ vs {without:.2}″");
    let off = FilterConfig {
        outlier_consensus: false,
        ..FilterConfig::default()
    };
    let plain = reconstruct(&inputs, &off).expect("runs");
    let plain_worst = rms_error_arcsec(&plain, &truth, &within);
    eprintln!("without the consensus: RMS error {plain_worst:.2}″");
    // There the passes that started on an outlier refuse good solutions.
    let good_rejected = plain
        .residuals
        .iter()
        .filter(|r| r.rejected && !outliers.iter().any(|&i| sim.fixes[i].t == r.t))
        .count();
    eprintln!("without the consensus: {good_rejected} good solutions rejected");
    assert!(
        good_rejected >= 2,
        "{good_rejected} good solutions rejected"
    );
    assert!(plain_worst > 1.1 * with, "{plain_worst:.2}″ vs {with:.2}″");
    assert_eq!(plain.stats.excluded + plain.stats.consensus_reruns, 0);

    // The same on any number of threads, and segment by segment.
    let pool = |threads| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool")
    };
    let two = pool(2).install(|| reconstruct(&inputs, &FilterConfig::default()).expect("runs"));
    assert!(two == recon);
    let config = FilterConfig {
        segment_length_s: 500.0,
        overlap_s: 500.0,
        ..FilterConfig::default()
    };
    let sequential = reconstruct(&inputs, &config).expect("runs");
    let segmented = [1, 2].map(|threads| {
        pool(threads).install(|| reconstruct_segmented(&inputs, &config).expect("runs"))
    });
    assert!(segmented[0] == segmented[1]);
    let flags = |r: &Reconstruction| -> Vec<(Timestamp, bool)> {
        r.residuals.iter().map(|x| (x.t, x.rejected)).collect()
    };
    assert_eq!(flags(&segmented[0]), flags(&sequential));
    assert_eq!(segmented[0].averaged.len(), sequential.averaged.len());
    let worst = segmented[0]
        .averaged
        .iter()
        .zip(&sequential.averaged)
        .map(|(a, b)| rad_to_arcsec((a.attitude.dec_rad - b.attitude.dec_rad).abs()))
        .fold(0.0, f64::max);
    assert!(worst < 0.5, "segmented vs sequential: {worst:.3}″ in Dec");
}

#[test]
fn a_flight_without_outliers_is_filtered_once() {
    let (mut sim, gyro, _) = flight_with_gap(0x7_0002);
    let off = FilterConfig {
        outlier_consensus: false,
        ..FilterConfig::default()
    };
    for outlier in [false, true] {
        if outlier {
            // Mid-run, refused by both passes: excluded, but no re-run is needed.
            displace(&mut sim.fixes[8], 5.0);
        }
        let inputs = FilterInputs {
            gyro: &gyro,
            ..sim.inputs()
        };
        let on = reconstruct(&inputs, &FilterConfig::default()).expect("runs");
        assert_eq!(on.stats.consensus_reruns, 0);
        assert_eq!(on.stats.excluded, usize::from(outlier));
        assert_eq!(on.rejections.len(), 2 * usize::from(outlier));
        let mut plain = reconstruct(&inputs, &off).expect("runs");
        plain.stats.excluded = on.stats.excluded;
        assert!(on == plain);
    }
}

#[test]
fn the_consensus_needs_the_gate_and_its_settings_are_checked() {
    let mut sim = simulate(&Scenario {
        duration_s: 400.0,
        seed: 0x7_0003,
        ..Scenario::default()
    });
    displace(&mut sim.fixes[0], 5.0);
    // Gate off (as calibration runs it): nothing rejected, nothing excluded.
    let recon = reconstruct(
        &sim.inputs(),
        &FilterConfig {
            gate_chi2: None,
            ..FilterConfig::default()
        },
    )
    .expect("runs");
    assert!(recon.residuals.iter().all(|r| !r.rejected));
    assert_eq!(recon.stats.excluded + recon.stats.consensus_reruns, 0);
    for bad in [
        FilterConfig {
            trusted_after_solutions: 1,
            ..FilterConfig::default()
        },
        FilterConfig {
            trusted_sigma_rad: f64::NAN,
            ..FilterConfig::default()
        },
    ] {
        let error = bad.validate().expect_err("refused");
        assert!(error.to_string().contains("trusted_"), "{error}");
    }
}
