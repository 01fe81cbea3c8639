//! `gyrostar evaluate` and `gyrostar allan` end to end on real MCAP.
//!
//! No reconstruction has landed yet, so the tests build RECON-like logs themselves from a
//! simulated flight: `/reconstruction/attitude` = truth + a known error process, and
//! `/reconstruction/residuals` with innovations of known σ. The error process is what a
//! forward/backward filter leaves on each throw: a forward random walk F from the opening
//! solution (σsc² + a·t, plus β·t with β ~ N(0, σβ) for a bias-like error), an
//! independent backward one B from the closing solution, averaged by inverse variance,
//! so the averaged solution's variance is `f·g/(f+g)` (eq. 4) and its σ's say so. The
//! forward residual at a solution is the solution's own error less F at it; the backward
//! one likewise. With exact innovations (±√V, alternating) the star-camera difference
//! must give the UKF estimate back; with drawn ones, the parent difference.

use std::path::Path;

use gyrostar::eval::star_camera::GrowthModel;
use gyrostar::io::messages::{
    AttitudeEstimateMsg, AttitudeMsg, ResidualMsg, StarCameraSolutionMsg,
};
use gyrostar::io::metadata;
use gyrostar::io::{LogFile, LogWriter, Provenance, topics};
use gyrostar::model::time::Timestamp;
use gyrostar::model::units::{arcsec_to_rad, rad_to_arcsec};
use gyrostar::pipeline::evaluate::{EvaluateRequest, evaluate_logs};
use gyrostar::pipeline::simulate::write_flight;
use gyrostar::sim::config::SimConfig;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

use crate::common::{gyrostar, six_hour_flight, temp_dir};

const SIGMA_SC_ARCSEC: f64 = 1.5;
/// σθ0² per second for 40″/s at 100.16 Hz: (40/100.16)²·100.16 ″²/s.
const WHITE_ARCSEC2_PER_S: f64 = 40.0 * 40.0 / 100.16;

fn simulate(preset: &str, duration_s: f64, seed: u64, path: &Path) {
    let mut config = SimConfig::preset(preset).expect("preset");
    config.duration_s = duration_s;
    config.seed = seed;
    write_flight(&config, path, &[], Provenance::default(), false).expect("simulate");
}

/// How the synthetic residuals are made.
#[derive(Copy, Clone, Debug, PartialEq)]
enum Innovations {
    /// ±√V alternating: every bin's mean square is its expected variance.
    Exact,
    /// From the same error process as the averaged solution.
    Drawn,
}

/// The synthetic reconstruction's parameters.
#[derive(Copy, Clone, Debug)]
struct Synthetic {
    /// Random-walk growth a, ″²/s.
    white_arcsec2_per_s: f64,
    /// σ of the per-throw bias-like rate β, ″/s (0: none).
    bias_sigma_arcsec_s: f64,
    /// The σ's written are this times the true ones (1: a consistent filter).
    claimed_scale: f64,
    innovations: Innovations,
    /// Every n-th solution is rejected (0: none).
    reject_every: usize,
    /// Shift the attitude's log times by this many ns (to break the match).
    time_shift_ns: u64,
    /// Copy the flight's `instrument` record into RECON.
    copy_instrument: bool,
    /// Also write the forward and backward passes (every 10th sample) and, when the
    /// flight has the true bias, a filter-like gyro bias (each throw's mean, lagging).
    passes: bool,
    seed: u64,
}

impl Default for Synthetic {
    fn default() -> Self {
        Synthetic {
            white_arcsec2_per_s: WHITE_ARCSEC2_PER_S,
            bias_sigma_arcsec_s: 0.0,
            claimed_scale: 1.0,
            innovations: Innovations::Exact,
            reject_every: 9,
            time_shift_ns: 0,
            copy_instrument: false,
            passes: false,
            seed: 5,
        }
    }
}

fn attitude(m: &AttitudeMsg) -> [f64; 3] {
    [m.ra_rad, m.dec_rad, m.roll_rad]
}

/// Writes RECON.mcap for `flight` (see the module docs).
fn write_recon(flight: &Path, out: &Path, s: &Synthetic) {
    let log = LogFile::open(flight).expect("flight");
    let truth = log
        .read_topic::<AttitudeMsg>(topics::TRUTH_ATTITUDE, None)
        .expect("truth");
    let mut solutions: Vec<(Timestamp, u32)> = Vec::new();
    for camera in 0..2 {
        let topic = topics::star_camera_solution(camera);
        for m in log
            .read_topic::<StarCameraSolutionMsg>(&topic, None)
            .expect("solutions")
        {
            solutions.push((m.log_time, camera));
        }
    }
    solutions.sort();
    let rejected: Vec<bool> = (0..solutions.len())
        .map(|i| s.reject_every > 0 && i % s.reject_every == s.reject_every - 1)
        .collect();
    let used: Vec<usize> = (0..solutions.len()).filter(|&i| !rejected[i]).collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(s.seed);
    let unit = Normal::new(0.0, 1.0).expect("σ = 1");
    let sc = arcsec_to_rad(SIGMA_SC_ARCSEC);
    let a = s.white_arcsec2_per_s * arcsec_to_rad(1.0).powi(2);
    let beta = arcsec_to_rad(s.bias_sigma_arcsec_s);
    let times: Vec<Timestamp> = truth.iter().map(|m| m.log_time).collect();
    // Per axis (0 Dec, 1 cross-Dec): the averaged solution's error and variance.
    let mut error = [vec![0.0; times.len()], vec![0.0; times.len()]];
    let mut variance = [vec![sc * sc; times.len()], vec![sc * sc; times.len()]];
    // The passes: error and variance per axis, forward then backward.
    let mut passes = [
        [vec![0.0; times.len()], vec![0.0; times.len()]],
        [vec![0.0; times.len()], vec![0.0; times.len()]],
    ];
    let mut pass_variance = passes.clone();
    // Per solution and axis: its own error, the forward and backward residuals and σ's.
    let n_sc: Vec<[f64; 2]> = (0..solutions.len())
        .map(|_| [sc * unit.sample(&mut rng), sc * unit.sample(&mut rng)])
        .collect();
    let mut fwd = vec![[(0.0, 0.0); 2]; solutions.len()];
    let mut bwd = vec![[(0.0, 0.0); 2]; solutions.len()];
    let growth = |dt_s: f64| sc * sc + a * dt_s + beta * beta * dt_s * dt_s;
    for (pair, w) in used.windows(2).enumerate() {
        let (i0, i1) = (w[0], w[1]);
        let (t0, t1) = (solutions[i0].0, solutions[i1].0);
        let length_s = t1.seconds_since(t0);
        let first = times.partition_point(|&t| t <= t0);
        let end = times.partition_point(|&t| t < t1).max(first);
        for axis in 0..2 {
            let beta_f = beta * unit.sample(&mut rng);
            let beta_b = beta * unit.sample(&mut rng);
            // Forward from t0.
            let mut walk = sc * unit.sample(&mut rng);
            let mut last = t0;
            let mut forward = Vec::with_capacity(end - first);
            for &t in &times[first..end] {
                walk += (a * t.seconds_since(last)).sqrt() * unit.sample(&mut rng);
                last = t;
                forward.push(walk + beta_f * t.seconds_since(t0));
            }
            let f_end = walk
                + (a * t1.seconds_since(last)).sqrt() * unit.sample(&mut rng)
                + beta_f * length_s;
            // Backward from t1.
            let mut walk = sc * unit.sample(&mut rng);
            let mut last = t1;
            let mut backward = vec![0.0; end - first];
            for (k, &t) in times[first..end].iter().enumerate().rev() {
                walk += (a * last.seconds_since(t)).sqrt() * unit.sample(&mut rng);
                last = t;
                backward[k] = walk + beta_b * t1.seconds_since(t);
            }
            let b_start = walk
                + (a * last.seconds_since(t0)).sqrt() * unit.sample(&mut rng)
                + beta_b * length_s;
            for (k, &t) in times[first..end].iter().enumerate() {
                let f = growth(t.seconds_since(t0));
                let g = growth(t1.seconds_since(t));
                error[axis][first + k] = (forward[k] / f + backward[k] / g) / (1.0 / f + 1.0 / g);
                variance[axis][first + k] = f * g / (f + g);
                passes[0][axis][first + k] = forward[k];
                passes[1][axis][first + k] = backward[k];
                pass_variance[0][axis][first + k] = f;
                pass_variance[1][axis][first + k] = g;
            }
            let v = sc * sc + growth(length_s);
            let sign = if (pair + axis) % 2 == 0 { 1.0 } else { -1.0 };
            let (d_fwd, d_bwd) = match s.innovations {
                Innovations::Exact => (sign * v.sqrt(), -sign * v.sqrt()),
                Innovations::Drawn => (n_sc[i1][axis] - f_end, n_sc[i0][axis] - b_start),
            };
            fwd[i1][axis] = (d_fwd, v.sqrt());
            bwd[i0][axis] = (d_bwd, v.sqrt());
        }
    }
    let mut recon = LogWriter::create(out, &[flight], Provenance::default()).expect("create");
    let mut attitude_channel = recon
        .channel::<AttitudeEstimateMsg>(topics::RECONSTRUCTION_ATTITUDE)
        .expect("channel");
    for (k, m) in truth.iter().enumerate() {
        let [ra, dec, roll] = attitude(&m.message);
        let msg = AttitudeEstimateMsg {
            ra_rad: ra + error[1][k] / dec.cos(),
            dec_rad: dec + error[0][k],
            roll_rad: roll,
            sigma_ra_rad: s.claimed_scale * variance[1][k].sqrt() / dec.cos(),
            sigma_dec_rad: s.claimed_scale * variance[0][k].sqrt(),
            sigma_roll_rad: arcsec_to_rad(48.0),
        };
        let t = Timestamp(m.log_time.0 + s.time_shift_ns);
        recon
            .write(&mut attitude_channel, t, t, &msg)
            .expect("write");
    }
    if s.passes {
        for (pass, topic) in [
            topics::RECONSTRUCTION_FORWARD,
            topics::RECONSTRUCTION_BACKWARD,
        ]
        .iter()
        .enumerate()
        {
            let mut channel = recon
                .channel::<AttitudeEstimateMsg>(topic)
                .expect("channel");
            for (k, m) in truth.iter().enumerate().step_by(10) {
                let [ra, dec, roll] = attitude(&m.message);
                let msg = AttitudeEstimateMsg {
                    ra_rad: ra + passes[pass][1][k] / dec.cos(),
                    dec_rad: dec + passes[pass][0][k],
                    roll_rad: roll,
                    sigma_ra_rad: pass_variance[pass][1][k].sqrt() / dec.cos(),
                    sigma_dec_rad: pass_variance[pass][0][k].sqrt(),
                    sigma_roll_rad: arcsec_to_rad(48.0),
                };
                recon
                    .write(&mut channel, m.log_time, m.log_time, &msg)
                    .expect("write");
            }
        }
        write_bias(
            &log,
            &mut recon,
            &used.iter().map(|&i| solutions[i].0).collect::<Vec<_>>(),
        );
    }
    let mut residual_channel = recon
        .channel::<ResidualMsg>(topics::RECONSTRUCTION_RESIDUALS)
        .expect("channel");
    let position = |i: usize| used.iter().position(|&u| u == i);
    for (i, &(t, camera)) in solutions.iter().enumerate() {
        let msg = if rejected[i] {
            ResidualMsg {
                camera,
                rejected: true,
                fwd_ddec_rad: Some(arcsec_to_rad(500.0)),
                bwd_dxdec_rad: Some(arcsec_to_rad(-500.0)),
                ..ResidualMsg::default()
            }
        } else {
            let p = position(i).expect("used");
            let dt = |q: usize| solutions[used[q]].0;
            ResidualMsg {
                camera,
                dt_prev_s: (p > 0).then(|| t.seconds_since(dt(p - 1))),
                dt_next_s: (p + 1 < used.len()).then(|| dt(p + 1).seconds_since(t)),
                rejected: false,
                fwd_ddec_rad: Some(fwd[i][0].0),
                fwd_dxdec_rad: Some(fwd[i][1].0),
                fwd_droll_rad: Some(0.0),
                fwd_sigma_ddec_rad: Some(fwd[i][0].1),
                fwd_sigma_dxdec_rad: Some(fwd[i][1].1),
                fwd_sigma_droll_rad: Some(arcsec_to_rad(60.0)),
                bwd_ddec_rad: Some(bwd[i][0].0),
                bwd_dxdec_rad: Some(bwd[i][1].0),
                bwd_droll_rad: Some(0.0),
                bwd_sigma_ddec_rad: Some(bwd[i][0].1),
                bwd_sigma_dxdec_rad: Some(bwd[i][1].1),
                bwd_sigma_droll_rad: Some(arcsec_to_rad(60.0)),
            }
        };
        recon
            .write(&mut residual_channel, t, t, &msg)
            .expect("write");
    }
    if s.copy_instrument {
        let record = log
            .metadata(metadata::INSTRUMENT)
            .expect("read")
            .expect("instrument");
        recon
            .metadata(metadata::INSTRUMENT, &record)
            .expect("metadata");
    }
    recon.finish().expect("finish");
}

/// A filter-like `/reconstruction/gyro_bias` of box A: over each throw, the forward pass
/// holds the previous throw's mean true bias and the backward pass the next one's.
fn write_bias(flight: &LogFile, recon: &mut LogWriter, boundaries: &[Timestamp]) {
    if !flight
        .topics()
        .expect("topics")
        .contains(topics::TRUTH_GYRO_BIAS_A)
    {
        return;
    }
    let truth = flight
        .read_topic::<gyrostar::io::messages::GyroBiasTruthMsg>(topics::TRUTH_GYRO_BIAS_A, None)
        .expect("bias");
    // Each throw's mean (a throw without samples keeps the one before).
    let mut means: Vec<[f64; 3]> = Vec::new();
    for w in boundaries.windows(2) {
        let inside: Vec<&[f64; 3]> = truth
            .iter()
            .filter(|m| m.log_time > w[0] && m.log_time < w[1])
            .map(|m| &m.message.bias_rad_s)
            .collect();
        let n = inside.len() as f64;
        let mean = match (inside.is_empty(), means.last()) {
            (true, Some(&before)) => before,
            _ => [0, 1, 2].map(|i| inside.iter().map(|b| b[i]).sum::<f64>() / n.max(1.0)),
        };
        means.push(mean);
    }
    let mut channel = recon
        .channel::<gyrostar::io::messages::GyroBiasMsg>(topics::RECONSTRUCTION_GYRO_BIAS)
        .expect("channel");
    for (j, w) in boundaries.windows(2).enumerate() {
        let forward = means[j.saturating_sub(1)];
        let backward = means[(j + 1).min(means.len() - 1)];
        for m in truth
            .iter()
            .filter(|m| m.log_time > w[0] && m.log_time < w[1])
            .step_by(100)
        {
            let msg = gyrostar::io::messages::GyroBiasMsg {
                forward_rad_s: forward,
                forward_sigma_rad_s: [arcsec_to_rad(0.5); 3],
                backward_rad_s: backward,
                backward_sigma_rad_s: [arcsec_to_rad(0.5); 3],
            };
            recon
                .write(&mut channel, m.log_time, m.log_time, &msg)
                .expect("write");
        }
    }
}

fn args(recon: &Path, truth: Option<&Path>, tolerance_s: f64) -> EvaluateRequest {
    EvaluateRequest {
        recon: recon.to_path_buf(),
        truth: truth.map(Path::to_path_buf),
        flight: None,
        throw_s: 40.0,
        throw_tolerance_s: tolerance_s,
        warm_up_s: 0.0,
        bin_width_s: 2.5,
        min_per_bin: 3,
        hits_per_pixel: 1600.0,
        consecutive_hits: 53.0,
        gyro_box: gyrostar::io::topics::GyroBoxId::A,
    }
}

/// The parent difference recomputed from the logs by the test's own code: pooled RMS,
/// Dec RMS, cross-Dec RMS (″), throws, samples.
fn independent_parent_difference(
    recon: &Path,
    flight: &Path,
    tolerance_s: f64,
) -> ([f64; 3], usize, usize) {
    let recon = LogFile::open(recon).expect("recon");
    let flight = LogFile::open(flight).expect("flight");
    let rec = recon
        .read_topic::<AttitudeEstimateMsg>(topics::RECONSTRUCTION_ATTITUDE, None)
        .expect("attitude");
    let truth = flight
        .read_topic::<AttitudeMsg>(topics::TRUTH_ATTITUDE, None)
        .expect("truth");
    let boundaries: Vec<Timestamp> = recon
        .read_topic::<ResidualMsg>(topics::RECONSTRUCTION_RESIDUALS, None)
        .expect("residuals")
        .into_iter()
        .filter(|r| !r.message.rejected)
        .map(|r| r.log_time)
        .collect();
    let (mut sum_dec, mut sum_xdec, mut n, mut throws) = (0.0, 0.0, 0_usize, 0);
    for w in boundaries.windows(2) {
        if (w[1].seconds_since(w[0]) - 40.0).abs() > tolerance_s {
            continue;
        }
        throws += 1;
        for (r, t) in rec.iter().zip(&truth) {
            assert_eq!(r.log_time, t.log_time);
            if r.log_time > w[0] && r.log_time < w[1] {
                let ddec = r.message.dec_rad - t.message.dec_rad;
                let dra = (r.message.ra_rad - t.message.ra_rad + std::f64::consts::PI)
                    .rem_euclid(std::f64::consts::TAU)
                    - std::f64::consts::PI;
                let dxdec = dra * t.message.dec_rad.cos();
                sum_dec += ddec * ddec;
                sum_xdec += dxdec * dxdec;
                n += 1;
            }
        }
    }
    let rms = |s: f64, n: f64| rad_to_arcsec((s / n).sqrt());
    (
        [
            rms(sum_dec + sum_xdec, 2.0 * n as f64),
            rms(sum_dec, n as f64),
            rms(sum_xdec, n as f64),
        ],
        throws,
        n,
    )
}

fn relative(a: f64, b: f64) -> f64 {
    (a / b - 1.0).abs()
}

#[test]
fn evaluate_agrees_with_an_independent_computation_and_the_known_answers() {
    let dir = temp_dir();
    let flight = dir.path().join("flight.mcap");
    let recon = dir.path().join("recon.mcap");
    simulate("white-noise", 900.0, 21, &flight);
    write_recon(&flight, &recon, &Synthetic::default());
    let outcome = evaluate_logs(&args(&recon, Some(&flight), 5.0)).expect("evaluate");
    let r = &outcome.report;
    let (want, throws, samples) = independent_parent_difference(&recon, &flight, 5.0);
    let p = r.parent_difference.as_ref().expect("parent difference");
    assert!(throws >= 10, "{throws} throws");
    assert_eq!((p.rms.n_throws, p.rms.n_samples), (throws, samples));
    for (got, want) in [
        p.rms.rms_arcsec,
        p.rms.dec_rms_arcsec,
        p.rms.cross_dec_rms_arcsec,
    ]
    .iter()
    .zip(want)
    {
        assert!(
            relative(*got, want) < 1e-9,
            "parent difference {got}″ vs {want}″"
        );
    }
    // The UKF estimate is the error process's own σ's; exact innovations give it back
    // through the bins, the fitted law and eq. 4.
    let ukf = r.ukf_estimate.as_ref().expect("ukf").rms_arcsec;
    let sc = r
        .star_camera_difference
        .as_ref()
        .and_then(|s| s.paper_eq4.as_ref())
        .expect("eq. 4");
    assert!(
        relative(sc.rms.rms_arcsec, ukf) < 0.03,
        "star camera {:.2}″ vs UKF {ukf:.2}″",
        sc.rms.rms_arcsec
    );
    assert_eq!(sc.dec.forward.fit.model, GrowthModel::RandomWalk);
    let a = sc.dec.forward.fit.a_arcsec2_per_s;
    assert!(relative(a, WHITE_ARCSEC2_PER_S) < 0.01, "a = {a:.3}″²/s");
    assert!(sc.dec.forward.n_fitted_bins > 0 && sc.dec.forward.n_measured_bins > 0);
    // The drawn parent difference scatters about the same (few throws: loosely).
    assert!(
        relative(p.rms.rms_arcsec, ukf) < 0.25,
        "parent {:.2}″ vs UKF {ukf:.2}″",
        p.rms.rms_arcsec
    );
    let theory = r.theory.as_ref().expect("theory");
    assert!(
        (9.9..11.0).contains(&theory.white_noise_rms_arcsec),
        "theory {:.2}″",
        theory.white_noise_rms_arcsec
    );
    assert!((theory.white_noise_nominal_arcsec - 10.4).abs() < 0.05);
    assert!(
        relative(ukf, theory.white_noise_rms_arcsec) < 0.03,
        "UKF {ukf:.2}″ vs appendix A"
    );
    let map = r.map_domain.as_ref().expect("map domain");
    assert!(
        relative(
            map.rms_arcsec,
            p.rms.rms_arcsec / (1600.0_f64 / 53.0).sqrt()
        ) < 1e-12
    );
    let c = r.consistency.as_ref().expect("consistency");
    let nees = c.nees_per_dof.expect("nees");
    assert!((0.5..2.0).contains(&nees), "NEES {nees}");
    // Rejected solutions (every 9th) bound no throw and enter no bin.
    assert!(r.inputs.rejected_residuals > 0);
    assert!(
        r.inputs.sigma_sc_from.contains("solutions' own σ"),
        "{}",
        r.inputs.sigma_sc_from
    );
    let table = r.table();
    assert!(
        table.contains("parent difference") && table.contains("14.9″"),
        "{table}"
    );
}

#[test]
fn the_binary_writes_the_json_the_figures_and_an_mcap_that_opens() {
    let dir = temp_dir();
    let flight = dir.path().join("flight.mcap");
    let recon = dir.path().join("recon.mcap");
    simulate("white-noise", 600.0, 22, &flight);
    write_recon(&flight, &recon, &Synthetic::default());
    let (json, plots, eval) = (
        dir.path().join("r.json"),
        dir.path().join("plots"),
        dir.path().join("eval.mcap"),
    );
    let out = gyrostar(&[
        "evaluate",
        recon.to_str().expect("utf-8"),
        "--truth",
        flight.to_str().expect("utf-8"),
        "--throw-tolerance",
        "5",
        "--warm-up",
        "0",
        "--json",
        json.to_str().expect("utf-8"),
        "--plots",
        plots.to_str().expect("utf-8"),
        "-o",
        eval.to_str().expect("utf-8"),
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("star-camera difference") && stdout.contains("appendix A"),
        "{stdout}"
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).expect("json")).expect("parses");
    for pointer in [
        "/parent_difference/rms_arcsec",
        "/parent_difference/dec_rms_arcsec",
        "/parent_difference/cross_dec_rms_arcsec",
        "/star_camera_difference/rms_arcsec",
        "/ukf_estimate/rms_arcsec",
        "/theory/white_noise_rms_arcsec",
        "/map_domain/rms_arcsec",
    ] {
        assert!(
            report.pointer(pointer).is_some_and(|v| v.is_f64()),
            "{pointer} in {report}"
        );
    }
    let n_throws = report
        .pointer("/parent_difference/n_throws")
        .and_then(|v| v.as_u64())
        .expect("n_throws");
    for name in [
        "fig7_difference_streams.svg",
        "fig8_histograms.svg",
        "fig9_star_camera_difference.svg",
    ] {
        let text = std::fs::read_to_string(plots.join(name)).expect(name);
        assert!(
            text.contains("<svg") && text.contains("</svg>") && !text.contains("NaN"),
            "{name}"
        );
    }
    let log = LogFile::open(&eval).expect("eval.mcap");
    let throws = log
        .read_topic::<gyrostar::io::messages::EvaluationThrowMsg>(topics::EVALUATION_THROWS, None)
        .expect("throws");
    assert_eq!(throws.len() as u64, n_throws);
    let samples = log
        .read_topic::<gyrostar::io::messages::EvaluationDifferenceMsg>(
            topics::EVALUATION_PARENT_DIFFERENCE,
            None,
        )
        .expect("differences");
    let n_samples = report
        .pointer("/parent_difference/n_samples")
        .and_then(|v| v.as_u64())
        .expect("n");
    assert_eq!(samples.len() as u64, n_samples);
    let record = log.metadata("evaluation").expect("read").expect("record");
    let stored: serde_json::Value = serde_json::from_str(&record["report"]).expect("report JSON");
    assert_eq!(
        stored["parent_difference"]["rms_arcsec"],
        report["parent_difference"]["rms_arcsec"]
    );
    let info = gyrostar(&["info", eval.to_str().expect("utf-8")]);
    assert!(info.status.success());
}

#[test]
fn without_the_truth_the_report_says_what_is_unavailable() {
    let dir = temp_dir();
    let flight = dir.path().join("flight.mcap");
    let recon = dir.path().join("recon.mcap");
    simulate("white-noise", 600.0, 23, &flight);
    let synthetic = Synthetic {
        copy_instrument: true,
        ..Synthetic::default()
    };
    write_recon(&flight, &recon, &synthetic);
    let outcome = evaluate_logs(&args(&recon, None, 5.0)).expect("evaluate");
    let r = &outcome.report;
    assert!(
        r.parent_difference.is_none()
            && r.consistency
                .as_ref()
                .is_some_and(|c| c.nees_per_dof.is_none())
    );
    assert!(
        r.inputs.unavailable.iter().any(|u| u.contains("--truth")),
        "{:?}",
        r.inputs.unavailable
    );
    // The instrument came from RECON; σsc without solutions from its sigma_sky_rad.
    assert!(
        r.inputs
            .instrument_from
            .as_deref()
            .is_some_and(|s| s.contains("recon.mcap"))
    );
    assert!(
        r.inputs.sigma_sc_from.contains("instrument"),
        "{}",
        r.inputs.sigma_sc_from
    );
    assert!(r.theory.is_some() && r.star_camera_difference.is_some());
    assert_eq!(
        r.map_domain.as_ref().map(|m| m.from.as_str()),
        Some("star_camera_difference")
    );
    assert!(r.table().contains("unavailable"));
    // The paper's default selection finds no 40 ± 1 s throws on the LD motion: said so.
    let strict = evaluate_logs(&args(&recon, None, 0.5)).expect("evaluate");
    if strict.evaluation.throws.is_empty() {
        assert!(
            strict
                .report
                .inputs
                .unavailable
                .iter()
                .any(|u| u.contains("no throws"))
        );
    }
}

#[test]
fn an_overconfident_filter_is_flagged() {
    let dir = temp_dir();
    let flight = dir.path().join("flight.mcap");
    let recon = dir.path().join("recon.mcap");
    simulate("white-noise", 600.0, 24, &flight);
    let synthetic = Synthetic {
        claimed_scale: 0.5,
        ..Synthetic::default()
    };
    write_recon(&flight, &recon, &synthetic);
    // This seed's LD motion turns around unevenly, 32/48 s: ±9 s catches both.
    let outcome = evaluate_logs(&args(&recon, Some(&flight), 9.0)).expect("evaluate");
    let c = outcome.report.consistency.as_ref().expect("consistency");
    assert!(c.ukf_over_measured < 0.8, "{c:?}");
    assert_eq!(
        serde_json::to_value(c.verdict).expect("json"),
        "over-confident"
    );
    assert!(c.nees_per_dof.is_some_and(|n| n > 2.0), "{c:?}");
    assert!(outcome.report.table().contains("OVER-CONFIDENT"));
}

#[test]
fn samples_that_do_not_line_up_are_an_error_naming_the_file_and_topic() {
    let dir = temp_dir();
    let flight = dir.path().join("flight.mcap");
    let recon = dir.path().join("recon.mcap");
    simulate("white-noise", 120.0, 25, &flight);
    let synthetic = Synthetic {
        time_shift_ns: 1_000,
        ..Synthetic::default()
    };
    write_recon(&flight, &recon, &synthetic);
    let err = evaluate_logs(&args(&recon, Some(&flight), 5.0))
        .err()
        .expect("mismatch")
        .to_string();
    assert!(
        err.contains("flight.mcap")
            && err.contains("/truth/attitude")
            && err.contains("recon.mcap"),
        "{err}"
    );
    // A log that is no reconstruction says which channel is missing.
    let err = evaluate_logs(&args(&flight, None, 5.0))
        .err()
        .expect("no recon")
        .to_string();
    assert!(err.contains("/reconstruction/attitude"), "{err}");
}

fn allan_json(log: &Path, extra: &[&str]) -> serde_json::Value {
    let json = log.with_extension("allan.json");
    let mut a = vec![
        "allan",
        log.to_str().expect("utf-8"),
        "--json",
        json.to_str().expect("utf-8"),
    ];
    a.extend_from_slice(extra);
    let out = gyrostar(&a);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_str(&std::fs::read_to_string(&json).expect("json")).expect("parses")
}

fn white_levels(report: &serde_json::Value) -> Vec<f64> {
    report["channels"]
        .as_array()
        .expect("channels")
        .iter()
        .flat_map(|c| c["gyros"].as_array().expect("gyros").iter())
        .map(|g| g["white_level_arcsec_s"].as_f64().expect("level"))
        .collect()
}

#[test]
fn allan_reads_the_white_level_off_a_flight_with_the_motion_removed() {
    let dir = temp_dir();
    let flight = dir.path().join("flight.mcap");
    simulate("white-noise", 600.0, 26, &flight);
    let plot = dir.path().join("allan.svg");
    let report = allan_json(
        &flight,
        &[
            "--topic",
            "/gyro/A",
            "--topic",
            "/gyro/B",
            "--plot",
            plot.to_str().expect("utf-8"),
        ],
    );
    let series = report["channels"][0]["series"].as_str().expect("series");
    assert!(series.contains("motion removed"), "{series}");
    for level in white_levels(&report) {
        assert!(relative(level, 40.0) < 0.05, "white level {level:.2}″/s");
    }
    // The same as a density: 40″/s at 100.16 Hz is 40/√100.16 = 3.997″/√s.
    for g in report["channels"]
        .as_array()
        .expect("channels")
        .iter()
        .flat_map(|c| c["gyros"].as_array().expect("gyros").iter())
    {
        let density = g["white_density_arcsec_per_sqrt_s"]
            .as_f64()
            .expect("density");
        let level = g["white_level_arcsec_s"].as_f64().expect("level");
        assert!(
            relative(density, 40.0 / 100.16f64.sqrt()) < 0.05,
            "{density:.3}″/√s"
        );
        assert!(
            relative(density, level / 100.16f64.sqrt()) < 1e-3,
            "{density} vs {level}"
        );
    }
    assert!(
        std::fs::read_to_string(&plot)
            .expect("svg")
            .contains("</svg>")
    );
    // --raw says so.
    let raw = allan_json(&flight, &["--raw"]);
    assert!(
        raw["channels"][0]["series"]
            .as_str()
            .expect("series")
            .contains("as they are")
    );
}

#[test]
fn allan_removes_the_motion_through_the_readout_and_the_geometry() {
    let dir = temp_dir();
    let flight = dir.path().join("flight.mcap");
    simulate("full-noise", 600.0, 27, &flight);
    let report = allan_json(&flight, &[]);
    for level in white_levels(&report) {
        assert!(relative(level, 40.0) < 0.1, "white level {level:.2}″/s");
    }
}

/// The acceptance checks of issue #5 on a 6 h flight of `preset`, with drawn residuals.
fn six_hour_acceptance(preset: &str, bias_sigma_arcsec_s: f64) {
    let dir = temp_dir();
    let flight = dir.path().join("flight.mcap");
    let recon = dir.path().join("recon.mcap");
    simulate(preset, 6.0 * 3600.0, 31, &flight);
    let synthetic = Synthetic {
        innovations: Innovations::Drawn,
        bias_sigma_arcsec_s,
        ..Synthetic::default()
    };
    write_recon(&flight, &recon, &synthetic);
    let outcome = evaluate_logs(&args(&recon, Some(&flight), 5.0)).expect("evaluate");
    let r = &outcome.report;
    let (want, throws, _) = independent_parent_difference(&recon, &flight, 5.0);
    let p = r.parent_difference.as_ref().expect("parent");
    assert_eq!(p.rms.n_throws, throws);
    assert!(relative(p.rms.rms_arcsec, want[0]) < 1e-9);
    let sc = r
        .star_camera_difference
        .as_ref()
        .and_then(|s| s.paper_eq4.as_ref())
        .expect("eq. 4");
    println!("{preset}: {}", r.table());
    assert!(
        relative(sc.rms.rms_arcsec, p.rms.rms_arcsec) < 0.10,
        "star camera {:.2}″ vs parent {:.2}″",
        sc.rms.rms_arcsec,
        p.rms.rms_arcsec
    );
    let theory = r.theory.as_ref().expect("theory");
    if bias_sigma_arcsec_s == 0.0 {
        assert!(
            relative(theory.white_noise_rms_arcsec, 10.4) < 0.02,
            "theory {:.2}″",
            theory.white_noise_rms_arcsec
        );
    } else {
        assert_eq!(sc.dec.forward.fit.model, GrowthModel::RandomWalkAndBias);
        assert!(theory.fitted_bias_arcsec_s.is_some());
    }
}

#[test]
#[ignore = "acceptance: a 6 h white-noise flight"]
fn six_hours_white_noise_star_camera_difference_within_10_percent_of_parent() {
    six_hour_acceptance("white-noise", 0.0);
}

#[test]
#[ignore = "acceptance: a 6 h full-noise flight with a bias-like error"]
fn six_hours_full_noise_star_camera_difference_within_10_percent_of_parent() {
    six_hour_acceptance("full-noise", 0.5);
}

/// Every figure of a 1 h full-noise flight (drawn residuals with a bias-like error, the
/// passes kept) is written whole — figs. 7–9 by `evaluate --plots`, fig. 3 (Allan
/// deviations of both boxes) by `allan --plot` — with the report and the `-o` log. The
/// files go to `$GYROSTAR_FIGURES` when it is set (to look at them), else to a temporary
/// directory removed afterwards.
#[test]
#[ignore = "acceptance: a 1 h full-noise flight, every figure"]
fn every_figure_of_a_full_noise_hour_is_written_whole() {
    let work = temp_dir();
    let dir = std::env::var_os("GYROSTAR_FIGURES")
        .map_or_else(|| work.path().join("figures"), std::path::PathBuf::from);
    std::fs::create_dir_all(&dir).expect("dir");
    let flight = work.path().join("flight.mcap");
    let recon = work.path().join("recon.mcap");
    simulate("full-noise", 3600.0, 21, &flight);
    let synthetic = Synthetic {
        innovations: Innovations::Drawn,
        bias_sigma_arcsec_s: 0.1,
        passes: true,
        ..Synthetic::default()
    };
    write_recon(&flight, &recon, &synthetic);
    let a = args(&recon, Some(&flight), 5.0);
    let outcome = evaluate_logs(&a).expect("evaluate");
    gyrostar::pipeline::evaluate::write_plots(&dir, &a, &outcome).expect("plots");
    gyrostar::pipeline::evaluate::write_report_json(&dir.join("report.json"), &a, &outcome)
        .expect("report");
    gyrostar::pipeline::evaluate::write_mcap(&dir.join("eval.mcap"), &a, &outcome).expect("-o");
    let report = allan_json(
        &flight,
        &[
            "--topic",
            "/gyro/A",
            "--topic",
            "/gyro/B",
            "--plot",
            dir.join("fig3_allan.svg").to_str().expect("utf-8"),
        ],
    );
    assert!(report["channels"].as_array().is_some_and(|c| c.len() == 2));
    for name in [
        "fig3_allan.svg",
        "fig7_difference_streams.svg",
        "fig8_histograms.svg",
        "fig9_star_camera_difference.svg",
    ] {
        let text = std::fs::read_to_string(dir.join(name)).expect(name);
        assert!(text.starts_with("<?xml"), "{name} does not start as an SVG");
        assert!(
            text.trim_end().ends_with("</svg>") && !text.contains("NaN") && !text.contains("inf"),
            "{name} is cut short or holds a non-finite number"
        );
    }
    let evaluation: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("report.json")).expect("report"))
            .expect("json");
    for pointer in [
        "/parent_difference/rms_arcsec",
        "/star_camera_difference/rms_arcsec",
    ] {
        let rms_arcsec = evaluation.pointer(pointer).and_then(|v| v.as_f64());
        assert!(
            rms_arcsec.is_some_and(|v| v.is_finite() && v > 0.0),
            "{pointer}: {rms_arcsec:?}"
        );
    }
    let log = LogFile::open(&dir.join("eval.mcap")).expect("eval.mcap");
    let throws = log
        .read_topic::<gyrostar::io::messages::EvaluationThrowMsg>(topics::EVALUATION_THROWS, None)
        .expect("throws");
    assert!(!throws.is_empty(), "no throws in eval.mcap");
    println!("figures in {}", dir.display());
}

/// One 6 h LD flight of issue #16's acceptance: how it is simulated and reconstructed,
/// and whether its records are wrong.
pub struct SixHourFlight {
    pub name: &'static str,
    /// The flight's key in the cache of 6 h flights ([`six_hour_flight`]).
    pub key: &'static str,
    preset: &'static str,
    seed: &'static str,
    /// `simulate --config` (JSON merged over the preset), for a mis-recorded flight.
    config: Option<&'static str>,
    calibrate: bool,
    /// The `instrument` record or the solutions understate the noise: the filter's
    /// claims must be flagged over-confident.
    mis_recorded: bool,
}

/// Gyros 1.5× noisier than the preset (white 60″/s per sample, the 1/f part with it),
/// and an `instrument` record that states the preset's levels (`stated_noise_factor`).
pub const GYROS_1_5X: &str = r#"{"gyro_box_a": {"noise": {"white_noise_arcsec_s": 60}, "stated_noise_factor": 0.6666666666666666}, "gyro_box_b": {"noise": {"white_noise_arcsec_s": 60}, "stated_noise_factor": 0.6666666666666666}}"#;
/// The same at 2×.
pub const GYROS_2X: &str = r#"{"gyro_box_a": {"noise": {"white_noise_arcsec_s": 80}, "stated_noise_factor": 0.5}, "gyro_box_b": {"noise": {"white_noise_arcsec_s": 80}, "stated_noise_factor": 0.5}}"#;
/// Solutions (and the record's star-camera σ's) that claim half their real σ's.
const HALF_SIGMAS: &str = r#"{"star_camera": {"stated_sigma_factor": 0.5}}"#;

/// Issue #16 on one flight, through the binary: simulate 6 h, reconstruct (with
/// `--calibrate` for full noise), evaluate with `--throw-tolerance 5` with the truth and
/// without it (`--flight`: the flight log's solutions and records, as a team has of a
/// real flight). Asserts: the headline `star_camera_difference.rms_arcsec` is within 10 %
/// of the parent difference; it is the same number without the truth (it never reads
/// it); without the truth the filter's claims are flagged over-confident exactly when
/// the flight is mis-recorded; the paper's eq. 4 is reported beside it and, on the
/// correctly recorded flights, bounds the parent difference from above.
///
/// The measured figures of the seven flights are in `BENCHMARKS.md` (`gyrostar
/// evaluate`): the headline within −4.4 % … +2.3 % of the parent difference.
///
/// Cost: each flight is simulated once (≈ 30 s white noise, 65–90 s full noise),
/// reconstructed once (6–50 s) and evaluated twice (≈ 10 s each).
fn headline_acceptance(f: &SixHourFlight) {
    let dir = temp_dir();
    let path = |name: &str| dir.path().join(name).to_str().expect("utf-8").to_string();
    let recon = path("recon.mcap");
    let run = |args: &[&str]| {
        let out = gyrostar(args);
        assert!(
            out.status.success(),
            "{}: gyrostar {args:?}: {}",
            f.name,
            String::from_utf8_lossy(&out.stderr)
        );
        out
    };
    let flight_path = six_hour_flight(f.key, f.preset, f.seed, f.config);
    let flight = flight_path.to_str().expect("utf-8").to_string();
    let mut reconstruct = vec!["reconstruct", flight.as_str(), "-o", recon.as_str()];
    if f.calibrate {
        reconstruct.push("--calibrate");
    }
    run(&reconstruct);
    let evaluate = |truth: bool| {
        let json = path(if truth { "truth.json" } else { "flight.json" });
        let mut args = vec![
            "evaluate",
            recon.as_str(),
            "--throw-tolerance",
            "5",
            "--json",
            json.as_str(),
        ];
        // The flight-data run reads the flight log for its solutions and records only.
        args.extend([if truth { "--truth" } else { "--flight" }, flight.as_str()]);
        let out = run(&args);
        println!(
            "{} ({}):\n{}",
            f.name,
            if truth {
                "with the truth"
            } else {
                "flight data"
            },
            String::from_utf8_lossy(&out.stdout)
        );
        let report: serde_json::Value =
            serde_json::from_slice(&std::fs::read(&json).expect("report")).expect("json");
        report
    };
    let (with_truth, flight_only) = (evaluate(true), evaluate(false));
    let number = |r: &serde_json::Value, pointer: &str| {
        r.pointer(pointer)
            .and_then(|v| v.as_f64())
            .unwrap_or_else(|| panic!("{}: no {pointer}", f.name))
    };
    let parent = number(&with_truth, "/parent_difference/rms_arcsec");
    let headline = number(&with_truth, "/star_camera_difference/rms_arcsec");
    let eq4 = number(&with_truth, "/star_camera_difference/paper_eq4/rms_arcsec");
    assert!(
        relative(headline, parent) < 0.10,
        "{}: headline {headline:.2}″ vs parent difference {parent:.2}″",
        f.name
    );
    assert_eq!(
        headline,
        number(&flight_only, "/star_camera_difference/rms_arcsec"),
        "{}: the headline moved with --truth",
        f.name
    );
    assert_eq!(
        with_truth["star_camera_difference"]["held"]["white_noise_from"], "gyro_spectrum",
        "{}",
        f.name
    );
    let verdict = &flight_only["consistency"]["flight"]["verdict"];
    let want = if f.mis_recorded {
        "over-confident"
    } else {
        "consistent"
    };
    assert_eq!(verdict, want, "{}: {}", f.name, flight_only["consistency"]);
    assert_eq!(
        flight_only["consistency"]["measured_from"], "star_camera_difference",
        "{}",
        f.name
    );
    if !f.mis_recorded {
        assert!(
            eq4 >= parent,
            "{}: eq. 4 {eq4:.2}″ below the parent difference {parent:.2}″",
            f.name
        );
    }
}

#[test]
#[ignore = "acceptance (#16): 6 h white-noise flight (seed 4): simulate, reconstruct, evaluate twice, ≈ 1 min"]
fn six_hours_white_noise_seed_4_headline_within_10_percent() {
    headline_acceptance(&SixHourFlight {
        name: "white noise, seed 4",
        key: "white-4",
        preset: "white-noise",
        seed: "4",
        config: None,
        calibrate: false,
        mis_recorded: false,
    });
}

#[test]
#[ignore = "acceptance (#16): 6 h white-noise flight (seed 5): simulate, reconstruct, evaluate twice, ≈ 1 min"]
fn six_hours_white_noise_seed_5_headline_within_10_percent() {
    headline_acceptance(&SixHourFlight {
        name: "white noise, seed 5",
        key: "white-5",
        preset: "white-noise",
        seed: "5",
        config: None,
        calibrate: false,
        mis_recorded: false,
    });
}

#[test]
#[ignore = "acceptance (#16): 6 h full-noise flight (seed 4): simulate, reconstruct --calibrate, evaluate twice, ≈ 2.5 min"]
fn six_hours_full_noise_seed_4_headline_within_10_percent() {
    headline_acceptance(&SixHourFlight {
        name: "full noise, seed 4",
        key: "full-4",
        preset: "full-noise",
        seed: "4",
        config: None,
        calibrate: true,
        mis_recorded: false,
    });
}

#[test]
#[ignore = "acceptance (#16): 6 h full-noise flight (seed 5): simulate, reconstruct --calibrate, evaluate twice, ≈ 2.5 min"]
fn six_hours_full_noise_seed_5_headline_within_10_percent() {
    headline_acceptance(&SixHourFlight {
        name: "full noise, seed 5",
        key: "full-5",
        preset: "full-noise",
        seed: "5",
        config: None,
        calibrate: true,
        mis_recorded: false,
    });
}

#[test]
#[ignore = "acceptance (#16): 6 h full-noise flight, gyros 1.5× noisier than the record: simulate, reconstruct --calibrate, evaluate twice, ≈ 3 min"]
fn six_hours_record_understating_the_gyros_1_5x_headline_and_flag() {
    headline_acceptance(&SixHourFlight {
        name: "gyros 1.5× the record, seed 4",
        key: "gyros-1.5x",
        preset: "full-noise",
        seed: "4",
        config: Some(GYROS_1_5X),
        calibrate: true,
        mis_recorded: true,
    });
}

#[test]
#[ignore = "acceptance (#16): 6 h full-noise flight, gyros 2× noisier than the record: simulate, reconstruct --calibrate, evaluate twice, ≈ 3 min"]
fn six_hours_record_understating_the_gyros_2x_headline_and_flag() {
    headline_acceptance(&SixHourFlight {
        name: "gyros 2× the record, seed 4",
        key: "gyros-2x",
        preset: "full-noise",
        seed: "4",
        config: Some(GYROS_2X),
        calibrate: true,
        mis_recorded: true,
    });
}

#[test]
#[ignore = "acceptance (#16): 6 h full-noise flight whose solutions claim half their σ's: simulate, reconstruct --calibrate, evaluate twice, ≈ 2.5 min"]
fn six_hours_solutions_claiming_half_their_sigmas_headline_and_flag() {
    headline_acceptance(&SixHourFlight {
        name: "solutions claim half σ, seed 4",
        key: "half-sigmas",
        preset: "full-noise",
        seed: "4",
        config: Some(HALF_SIGMAS),
        calibrate: true,
        mis_recorded: true,
    });
}

/// The six-state model is the reconstruction's own error model: run at the noise levels
/// `reconstruct` assumed (the instrument record's gyro white noise and bias random walk)
/// on the log's residual times and motion, its full-state combination must give the
/// UKF estimate — the real filter's covariance, averaged the same way — back. Checks
/// the motion (roll → pointing), the Euler-roll Jacobian and the combination against the
/// filter, independently of the fit. Measured on 6 h LD flights: white noise seed 4
/// 10.65″ vs 10.65″, full noise calibrated seeds 4 and 5 11.33″ vs 11.32″ and 11.40″
/// vs 11.40″ (the fitted levels give 10.67″, 12.60″, 13.40″ there: what the residuals
/// say is not what the filter assumed on full noise).
#[test]
fn the_six_state_model_at_the_filters_own_noise_is_the_ukf_estimate() {
    use gyrostar::eval::six_state::{six_state_mismatched_with_noise, six_state_with_noise};
    use gyrostar::io::instrument::Instrument;
    use gyrostar::io::topics::GyroBoxId;
    let dir = temp_dir();
    let path = |name: &str| dir.path().join(name);
    let (flight, recon) = (path("flight.mcap"), path("recon.mcap"));
    simulate("full-noise", 3600.0, 4, &flight);
    let out = gyrostar(&[
        "reconstruct",
        flight.to_str().expect("utf-8"),
        "-o",
        recon.to_str().expect("utf-8"),
        "--calibrate",
    ]);
    assert!(
        out.status.success(),
        "reconstruct: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let outcome = evaluate_logs(&args(&recon, Some(&flight), 5.0)).expect("evaluate");
    let (loaded, evaluation) = (&outcome.loaded, &outcome.evaluation);
    let log = LogFile::open(&recon).expect("recon");
    let record = log
        .metadata(metadata::INSTRUMENT)
        .expect("metadata")
        .expect("instrument record");
    let instrument = Instrument::from_record(&recon, metadata::INSTRUMENT, &record).expect("read");
    let gyro = &instrument.boxes[&GyroBoxId::A];
    let times = &loaded.sample_times;
    // The density's square is the angle variance per second, whatever the rate.
    let a = gyro
        .white_noise_density("gyro_box.A")
        .expect("one white level")
        .expect("white noise")
        .powi(2);
    let q = gyro
        .bias_random_walk_rad_s_per_sqrt_s
        .expect("bias walk")
        .powi(2);
    let model = six_state_with_noise(
        &loaded.residual_times,
        &loaded.residuals,
        times,
        &loaded.reconstruction,
        &evaluation.throws,
        [a; 3],
        [q; 3],
    )
    .expect("six-state");
    // The mismatched model with the true errors the filter's own and no Gauss–Markov
    // term (10⁻¹²″²/s², τ 40 s): the filter's gains are then optimal and its
    // combination the model's, so it too must give the UKF estimate back.
    let mismatched = six_state_mismatched_with_noise(
        &loaded.residual_times,
        &loaded.residuals,
        times,
        &loaded.reconstruction,
        &evaluation.throws,
        a,
        Some(q),
        [a, a, a, q, q, q, 2.35e-23, 2.35e-23, 2.35e-23],
        40.0,
    )
    .expect("mismatched");
    let ukf = evaluation.ukf.as_ref().expect("UKF estimate");
    assert!(ukf.n_throws > 40, "{} throws", ukf.n_throws);
    assert_eq!(mismatched.n_throws, ukf.n_throws);
    for (which, rms) in [("six-state", &model.rms), ("mismatched", &mismatched.rms)] {
        for (name, got, want) in [
            ("pooled", rms.pooled_rad, ukf.rms.pooled_rad),
            ("Dec", rms.dec_rad, ukf.rms.dec_rad),
            ("cross-Dec", rms.cross_dec_rad, ukf.rms.cross_dec_rad),
        ] {
            println!(
                "{which} {name}: {:.3}″ vs UKF {:.3}″",
                rad_to_arcsec(got),
                rad_to_arcsec(want)
            );
            assert!(
                relative(got, want) < 0.01,
                "{which} {name}: model at the filter's noise {:.3}″ vs UKF estimate {:.3}″",
                rad_to_arcsec(got),
                rad_to_arcsec(want)
            );
        }
    }
}
