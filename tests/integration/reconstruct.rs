//! `gyrostar reconstruct` on logs written by `simulate`: noise-free accuracy, the
//! white-noise RMS against appendix A, the bias and RMS on full noise with the true
//! geometry given, the outputs and their σ's, bad input refused by name.

#![allow(clippy::needless_range_loop)] // loops over the three gyro axes read clearest indexed

use std::path::{Path, PathBuf};

use gyrostar::io::messages::{
    AttitudeEstimateMsg, AttitudeMsg, GyroBiasMsg, GyroBiasTruthMsg, ResidualMsg,
    StarCameraSolutionMsg,
};
use gyrostar::io::{LogFile, Provenance, topics};
use gyrostar::model::units::{arcsec_to_rad, rad_to_arcsec, wrap_pi};
use gyrostar::sim::config::SimConfig;

use crate::common::{gyrostar, simulate, temp_dir, throw_stats};

fn reconstruct(flight: &Path, out: &Path, extra: &[&str]) -> serde_json::Value {
    let mut args = vec![
        "reconstruct",
        flight.to_str().expect("path"),
        "-o",
        out.to_str().expect("path"),
        "--json",
    ];
    args.extend_from_slice(extra);
    let output = gyrostar(&args);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    serde_json::from_slice(&output.stdout).expect("json summary")
}

#[test]
fn a_noise_free_log_reconstructs_to_a_twentieth_of_an_arcsecond() {
    let dir = temp_dir();
    let flight = dir.path().join("clean.mcap");
    let mut config = SimConfig::preset("white-noise").expect("preset");
    config.duration_s = 300.0;
    config.gyro_box_a.noise.white_enabled = false;
    config.star_camera.sigma_sky_arcsec = 1e-4;
    config.star_camera.sigma_roll_arcsec = 1e-3;
    simulate(&config, &flight);
    let recon = dir.path().join("recon.mcap");
    let summary = reconstruct(&flight, &recon, &[]);
    assert!(summary["samples"].as_u64().expect("samples") > 29_000);
    for key in ["read_s", "filter_s", "write_s"] {
        assert!(summary["timing"][key].is_number(), "timing.{key}");
    }
    let r = LogFile::open(&recon).expect("recon");
    let f = LogFile::open(&flight).expect("flight");
    let est = r
        .read_topic::<AttitudeEstimateMsg>(topics::RECONSTRUCTION_ATTITUDE, None)
        .expect("est");
    let truth = f
        .read_topic::<AttitudeMsg>(topics::TRUTH_ATTITUDE, None)
        .expect("truth");
    let mut worst: f64 = 0.0;
    for (e, t) in est.iter().zip(&truth) {
        assert_eq!(e.log_time, t.log_time);
        let ddec = e.message.dec_rad - t.message.dec_rad;
        let dxdec = wrap_pi(e.message.ra_rad - t.message.ra_rad) * t.message.dec_rad.cos();
        worst = worst.max(rad_to_arcsec(ddec.hypot(dxdec)));
    }
    assert!(worst < 0.05, "noise-free reconstruction error {worst:.4}″");
    // The outputs a user and the evaluation need are all there.
    let present = r.topics().expect("topics");
    for topic in [
        topics::RECONSTRUCTION_FORWARD,
        topics::RECONSTRUCTION_BACKWARD,
        topics::RECONSTRUCTION_RESIDUALS,
        topics::TF,
    ] {
        assert!(present.contains(topic), "{topic} missing");
    }
    let record = r
        .metadata("reconstruction")
        .expect("metadata")
        .expect("record");
    assert_eq!(
        record.get("gyro_box.A.readout_lag_s").map(String::as_str),
        Some("0.0")
    );
}

#[test]
fn white_noise_rms_is_near_appendix_a_on_a_short_flight() {
    let dir = temp_dir();
    let flight = dir.path().join("white.mcap");
    let mut config = SimConfig::preset("white-noise").expect("preset");
    config.duration_s = 1800.0;
    config.seed = 11;
    simulate(&config, &flight);
    let recon = dir.path().join("recon.mcap");
    reconstruct(&flight, &recon, &[]);
    let s = throw_stats(&recon, &flight, 35.0, 45.0, 0.0);
    assert!(s.n_throws > 10, "{} throws", s.n_throws);
    let ratio = s.pooled_arcsec / s.theory_arcsec;
    // 30 minutes scatter by ~±8 %; the 6 h acceptance test holds it to 8 %.
    assert!(
        (0.8..1.25).contains(&ratio),
        "RMS {:.2}″ vs appendix A {:.2}″",
        s.pooled_arcsec,
        s.theory_arcsec
    );
}

#[test]
fn an_invalid_sigma_is_refused_with_its_time_and_field() {
    let dir = temp_dir();
    let flight = dir.path().join("flight.mcap");
    let mut config = SimConfig::preset("white-noise").expect("preset");
    config.duration_s = 300.0;
    simulate(&config, &flight);
    // Rewrite the log with one solution's σ set to zero.
    let bad = dir.path().join("bad.mcap");
    rewrite_solutions(&flight, &bad, &|i, m| {
        if i == 0 {
            m.sigma_dec_rad = 0.0;
        }
        true
    });
    let out = gyrostar(&[
        "reconstruct",
        bad.to_str().expect("p"),
        "-o",
        dir.path().join("r.mcap").to_str().expect("p"),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("sigma_dec_rad") && stderr.contains("2012-12-29T"),
        "{stderr}"
    );
    assert!(!dir.path().join("r.mcap").exists(), "no output on failure");
    // A box or camera that is not in the log is named.
    for (flag, value, topic) in [
        ("--gyro-box", "B", "/gyro/B"),
        ("--camera", "1", "/star_camera/1/solution"),
    ] {
        let out = gyrostar(&[
            "reconstruct",
            bad.to_str().expect("p"),
            flag,
            value,
            "-o",
            dir.path().join("r.mcap").to_str().expect("p"),
        ]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{stderr}");
        assert!(stderr.contains(topic), "{stderr}");
    }
    // A camera channel without a solution is refused, naming it; nothing is written.
    let empty = dir.path().join("empty.mcap");
    rewrite_solutions(&flight, &empty, &|_, _| false);
    let out = gyrostar(&[
        "reconstruct",
        empty.to_str().expect("p"),
        "-o",
        dir.path().join("r.mcap").to_str().expect("p"),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("/star_camera/0/solution") && stderr.contains("holds no messages"),
        "{stderr}"
    );
    assert!(!dir.path().join("r.mcap").exists(), "no output on failure");
    // Camera 1 alone works through the instrument's alignment.
    let out = gyrostar(&[
        "reconstruct",
        flight.to_str().expect("p"),
        "--camera",
        "1",
        "-o",
        dir.path().join("r1.mcap").to_str().expect("p"),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Copies the gyros, camera 0's solutions and the instrument record of `input` to
/// `output`, each solution through `edit` (its index and message; false drops it).
fn rewrite_solutions(
    input: &Path,
    output: &Path,
    edit: &dyn Fn(usize, &mut StarCameraSolutionMsg) -> bool,
) {
    use gyrostar::io::LogWriter;
    use gyrostar::io::messages::GyroRatesMsg;
    let log = LogFile::open(input).expect("open");
    let mut out = LogWriter::create(output, &[input], Provenance::default()).expect("create");
    if let Some(instrument) = log.metadata("instrument").expect("meta") {
        out.metadata("instrument", &instrument).expect("meta");
    }
    let mut gyro = out.channel::<GyroRatesMsg>(topics::GYRO_A).expect("ch");
    for s in log
        .read_topic::<GyroRatesMsg>(topics::GYRO_A, None)
        .expect("gyro")
    {
        out.write(&mut gyro, s.log_time, s.publish_time, &s.message)
            .expect("write");
    }
    let topic = topics::star_camera_solution(0);
    let mut sol = out.channel::<StarCameraSolutionMsg>(&topic).expect("ch");
    for (i, s) in log
        .read_topic::<StarCameraSolutionMsg>(&topic, None)
        .expect("sol")
        .into_iter()
        .enumerate()
    {
        let mut m = s.message;
        if edit(i, &mut m) {
            out.write(&mut sol, s.log_time, s.publish_time, &m)
                .expect("write");
        }
    }
    out.finish().expect("finish");
}

fn truth_geometry_config(flight: &Path, dir: &Path) -> PathBuf {
    let log = LogFile::open(flight).expect("open");
    let truth = log.metadata("truth").expect("meta").expect("truth");
    let array = |k: &str| -> serde_json::Value { serde_json::from_str(&truth[k]).expect("array") };
    let config = serde_json::json!({
        "gyro_box": { "A": {
            "misalignment_rad": array("gyro_box.A.misalignment_rad"),
            "rotation_rad": array("gyro_box.A.rotation_rad"),
            "gains": array("gyro_box.A.gains"),
            "readout_lag_s": truth["gyro_box.A.readout_lag_s"].parse::<f64>().expect("lag"),
        }}
    });
    let path = dir.join("truth-geometry.json");
    std::fs::write(&path, config.to_string()).expect("write");
    path
}

#[test]
#[ignore = "acceptance: 6 h white-noise flight"]
fn six_hours_of_white_noise_reconstruct_within_8_percent_of_appendix_a() {
    let dir = temp_dir();
    let flight = dir.path().join("white6h.mcap");
    let mut config = SimConfig::preset("white-noise").expect("preset");
    config.duration_s = 6.0 * 3600.0;
    config.seed = 2;
    config.gyro_box_b.enabled = false;
    simulate(&config, &flight);
    let recon = dir.path().join("recon.mcap");
    reconstruct(&flight, &recon, &[]);
    let s = throw_stats(&recon, &flight, 35.0, 45.0, 0.0);
    let ratio = s.pooled_arcsec / s.theory_arcsec;
    eprintln!(
        "white noise 6 h: {:.2}″ over {} throws, appendix A {:.2}″",
        s.pooled_arcsec, s.n_throws, s.theory_arcsec
    );
    assert!(
        (ratio - 1.0).abs() < 0.08,
        "RMS {:.2}″ vs appendix A {:.2}″",
        s.pooled_arcsec,
        s.theory_arcsec
    );
}

#[test]
#[ignore = "acceptance: 6 h full-noise flight"]
fn six_hours_of_full_noise_with_the_true_geometry_meet_the_paper() {
    let dir = temp_dir();
    let flight = dir.path().join("full6h.mcap");
    let mut config = SimConfig::preset("full-noise").expect("preset");
    config.duration_s = 6.0 * 3600.0;
    config.seed = 3;
    config.gyro_box_b.enabled = false;
    simulate(&config, &flight);
    let recon = dir.path().join("recon.mcap");
    let cfg = truth_geometry_config(&flight, dir.path());
    reconstruct(&flight, &recon, &["--config", cfg.to_str().expect("p")]);
    let s = throw_stats(&recon, &flight, 35.0, 45.0, 600.0);
    eprintln!(
        "full noise 6 h, true geometry: {:.2}″ over {} throws",
        s.pooled_arcsec, s.n_throws
    );
    assert!(
        s.pooled_arcsec < 14.9,
        "RMS {:.2}″ (the paper: 14.9″)",
        s.pooled_arcsec
    );

    // The bias against a 200 s moving average of the true bias (the paper's fig. 7).
    let r = LogFile::open(&recon).expect("recon");
    let f = LogFile::open(&flight).expect("flight");
    let bias = r
        .read_topic::<GyroBiasMsg>(topics::RECONSTRUCTION_GYRO_BIAS, None)
        .expect("bias");
    let truth = f
        .read_topic::<GyroBiasTruthMsg>(topics::TRUTH_GYRO_BIAS_A, None)
        .expect("true bias");
    // Half of the 200 s window, in samples of the truth channel at its own rate.
    let period_s = truth[1].log_time.seconds_since(truth[0].log_time);
    let half = (100.0 / period_s).round() as usize;
    let mut prefix = vec![[0.0f64; 3]; truth.len() + 1];
    for (i, t) in truth.iter().enumerate() {
        for a in 0..3 {
            prefix[i + 1][a] = prefix[i][a] + t.message.bias_rad_s[a];
        }
    }
    let start = truth[0].log_time;
    let (mut sum2, mut n) = (0.0, 0usize);
    let mut k = 0;
    for b in &bias {
        if b.log_time.seconds_since(start) < 600.0 {
            continue;
        }
        while k < truth.len() && truth[k].log_time < b.log_time {
            k += 1;
        }
        if k < half || k + half >= truth.len() {
            continue;
        }
        for a in 0..3 {
            let mean = (prefix[k + half][a] - prefix[k - half][a]) / (2 * half) as f64;
            let combined = 0.5 * (b.message.forward_rad_s[a] + b.message.backward_rad_s[a]);
            sum2 += (combined - mean).powi(2);
            n += 1;
        }
    }
    let rms = rad_to_arcsec((sum2 / n as f64).sqrt());
    eprintln!("bias vs 200 s mean of the true bias: {rms:.3}″/s RMS");
    assert!(rms < 1.0, "bias error {rms:.3}″/s RMS");
    let _ = arcsec_to_rad;
}

#[test]
fn uncalibrated_angles_are_flagged_and_the_true_ones_pass_the_gate() {
    let dir = temp_dir();
    let flight = dir.path().join("full.mcap");
    let mut config = SimConfig::preset("full-noise").expect("preset");
    config.duration_s = 900.0;
    config.seed = 5;
    config.gyro_box_b.enabled = false;
    simulate(&config, &flight);
    let out = gyrostar(&[
        "reconstruct",
        flight.to_str().expect("p"),
        "-o",
        dir.path().join("a.mcap").to_str().expect("p"),
        "--json",
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("probably not calibrated"), "{stderr}");
    let cfg = truth_geometry_config(&flight, dir.path());
    let summary = reconstruct(
        &flight,
        &dir.path().join("b.mcap"),
        &["--config", cfg.to_str().expect("p")],
    );
    let (used, rejected) = (
        summary["solutions_used"].as_u64().expect("used"),
        summary["rejected"].as_u64().expect("rejected"),
    );
    assert!(
        used >= 10 && rejected <= 1,
        "with the true geometry: {used} used, {rejected} rejected"
    );
}

#[test]
fn segments_agree_with_one_pass_and_threads_do_not_matter() {
    let dir = temp_dir();
    let flight = dir.path().join("flight.mcap");
    let mut config = SimConfig::preset("full-noise").expect("preset");
    config.duration_s = 2400.0;
    config.seed = 8;
    config.gyro_box_b.enabled = false;
    simulate(&config, &flight);
    let truth_cfg = truth_geometry_config(&flight, dir.path());
    let mut segmented: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&truth_cfg).expect("read")).expect("json");
    segmented["filter"] = serde_json::json!({"segment_length_s": 600.0, "overlap_s": 400.0});
    let seg_cfg = dir.path().join("segmented.json");
    std::fs::write(&seg_cfg, segmented.to_string()).expect("write");
    let one = dir.path().join("one.mcap");
    reconstruct(&flight, &one, &["--config", truth_cfg.to_str().expect("p")]);
    let mut runs = Vec::new();
    for threads in ["1", "2"] {
        let out = dir.path().join(format!("seg{threads}.mcap"));
        reconstruct(
            &flight,
            &out,
            &[
                "--config",
                seg_cfg.to_str().expect("p"),
                "--threads",
                threads,
            ],
        );
        runs.push(out);
    }
    let read = |p: &Path| {
        LogFile::open(p)
            .expect("open")
            .read_topic::<AttitudeEstimateMsg>(topics::RECONSTRUCTION_ATTITUDE, None)
            .expect("attitude")
    };
    let (a, b, c) = (read(&one), read(&runs[0]), read(&runs[1]));
    assert_eq!(a.len(), b.len(), "every sample once");
    assert!(b == c, "1 and 2 threads differ");
    let mut sum2 = 0.0;
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.log_time, y.log_time);
        let ddec = x.message.dec_rad - y.message.dec_rad;
        let dxdec = wrap_pi(x.message.ra_rad - y.message.ra_rad) * x.message.dec_rad.cos();
        sum2 += ddec * ddec + dxdec * dxdec;
    }
    let rms = rad_to_arcsec((sum2 / (2 * a.len()) as f64).sqrt());
    assert!(rms < 0.1, "segmented vs one pass: {rms:.4}″ RMS");
}

/// Rewrites a simulated log with the gyro samples of `[gap.0, gap.1)` s dropped and the
/// camera-0 solutions at the given indices moved by `arcmin` on the sky; returns the
/// log times of the moved ones.
fn rewrite_with_outliers(
    input: &Path,
    output: &Path,
    gap: (f64, f64),
    outliers: &dyn Fn(&[f64]) -> Vec<usize>,
    arcmin: f64,
) -> Vec<gyrostar::model::time::Timestamp> {
    use gyrostar::io::LogWriter;
    use gyrostar::io::messages::{GyroRatesMsg, StarCameraSolutionMsg};
    let log = LogFile::open(input).expect("open");
    let mut out = LogWriter::create(output, &[input], Provenance::default()).expect("create");
    if let Some(instrument) = log.metadata("instrument").expect("meta") {
        out.metadata("instrument", &instrument).expect("meta");
    }
    let gyro = log
        .read_topic::<GyroRatesMsg>(topics::GYRO_A, None)
        .expect("gyro");
    let t0 = gyro[0].log_time;
    let in_gap =
        |t: gyrostar::model::time::Timestamp| (gap.0..gap.1).contains(&t.seconds_since(t0));
    let mut channel = out.channel::<GyroRatesMsg>(topics::GYRO_A).expect("ch");
    for s in &gyro {
        if in_gap(s.log_time) {
            // Lost in telemetry: the sequence numbers show it (else a clock jump).
            channel.lost(1);
        } else {
            out.write(&mut channel, s.log_time, s.publish_time, &s.message)
                .expect("write");
        }
    }
    let topic = topics::star_camera_solution(0);
    let solutions = log
        .read_topic::<StarCameraSolutionMsg>(&topic, None)
        .expect("sol");
    let times_s: Vec<f64> = solutions
        .iter()
        .map(|s| s.log_time.seconds_since(t0))
        .collect();
    let moved = outliers(&times_s);
    let mut channel = out.channel::<StarCameraSolutionMsg>(&topic).expect("ch");
    let d = arcsec_to_rad(arcmin * 60.0) / 2f64.sqrt();
    for (i, s) in solutions.iter().enumerate() {
        let mut m = s.message;
        if moved.contains(&i) {
            m.dec_rad += d;
            m.ra_rad += d / m.dec_rad.cos();
        }
        out.write(&mut channel, s.log_time, s.publish_time, &m)
            .expect("write");
    }
    out.finish().expect("finish");
    moved.iter().map(|&i| solutions[i].log_time).collect()
}

/// Outliers of a few arcminutes where a pass starts — the first and last solutions and
/// either side of a hard gap — are refused by the consensus of the passes: reported as
/// rejected, the good solutions all used.
#[test]
fn outliers_where_a_pass_starts_are_rejected() {
    let dir = temp_dir();
    let flight = dir.path().join("flight.mcap");
    let mut config = SimConfig::preset("white-noise").expect("preset");
    config.duration_s = 900.0;
    config.seed = 41;
    config.gyro_box_b.enabled = false;
    simulate(&config, &flight);
    let gap = (430.0, 520.0);
    let bad = dir.path().join("outliers.mcap");
    let moved = rewrite_with_outliers(
        &flight,
        &bad,
        gap,
        &|t: &[f64]| {
            let before = t.iter().rposition(|&t| t < gap.0 - 1.0).expect("before");
            let after = t.iter().position(|&t| t > gap.1).expect("after");
            vec![0, before, after, t.len() - 1]
        },
        4.0,
    );
    let clean = dir.path().join("clean.mcap");
    rewrite_with_outliers(&flight, &clean, gap, &|_: &[f64]| Vec::new(), 0.0);
    let summary = reconstruct(&clean, &dir.path().join("c.mcap"), &[]);
    assert_eq!(summary["rejected"].as_u64(), Some(0), "{summary}");
    let out_path = dir.path().join("r.mcap");
    let summary = reconstruct(&bad, &out_path, &[]);
    assert_eq!(summary["rejected"].as_u64(), Some(4), "{summary}");
    let residuals = LogFile::open(&out_path)
        .expect("recon")
        .read_topic::<ResidualMsg>(topics::RECONSTRUCTION_RESIDUALS, None)
        .expect("residuals");
    let flags_right = |residuals: &[gyrostar::io::Stamped<ResidualMsg>]| {
        residuals
            .iter()
            .filter(|r| r.message.rejected == moved.contains(&r.log_time))
            .count()
    };
    assert_eq!(flags_right(&residuals), residuals.len());
    // Without the consensus the passes that start on them go wrong.
    let off = dir.path().join("off.json");
    std::fs::write(&off, r#"{"filter": {"outlier_consensus": false}}"#).expect("write");
    let off_path = dir.path().join("off.mcap");
    reconstruct(&bad, &off_path, &["--config", off.to_str().expect("p")]);
    let residuals = LogFile::open(&off_path)
        .expect("recon")
        .read_topic::<ResidualMsg>(topics::RECONSTRUCTION_RESIDUALS, None)
        .expect("residuals");
    let right = flags_right(&residuals);
    eprintln!(
        "without the consensus {right} of {} flags right",
        residuals.len()
    );
    assert!(right < residuals.len());
}

/// The library's in-memory reconstruction is the one the command writes: the same
/// samples with the same values, the same residuals, the same counts. "The same values"
/// is to one unit in the last place: the log holds each float's shortest round-trip
/// decimal, and serde_json's default parser (without its `float_roundtrip` feature) may
/// read it back one ULP off.
#[test]
fn the_in_memory_reconstruction_is_the_one_written_to_the_log() {
    use gyrostar::pipeline::{
        Flight, ReconstructConfig, ReconstructOptions, reconstruct_in_memory,
    };
    let dir = temp_dir();
    let flight = dir.path().join("flight.mcap");
    let mut config = SimConfig::preset("full-noise").expect("preset");
    config.duration_s = 300.0;
    simulate(&config, &flight);
    let recon = dir.path().join("recon.mcap");
    let summary = reconstruct(&flight, &recon, &[]);
    let options = ReconstructOptions::new(
        ReconstructConfig::default(),
        None,
        gyrostar::io::topics::GyroBoxId::A,
        gyrostar::pipeline::CameraChoice::Zero,
        false,
    )
    .expect("options");
    let opened = Flight::open(&flight).expect("flight");
    let (memory, run) = reconstruct_in_memory(&opened, &options).expect("reconstructs");
    assert_eq!(
        run.summary.samples as u64,
        summary["samples"].as_u64().expect("samples")
    );
    assert_eq!(
        run.summary.solutions as u64,
        summary["solutions"].as_u64().expect("solutions")
    );
    let r = LogFile::open(&recon).expect("recon");
    let written = r
        .read_topic::<AttitudeEstimateMsg>(topics::RECONSTRUCTION_ATTITUDE, None)
        .expect("attitude");
    assert_eq!(written.len(), memory.averaged.len());
    for (w, m) in written.iter().zip(&memory.averaged) {
        assert!(w.log_time == m.t, "{} vs {}", w.log_time, m.t);
        let pairs = [
            (w.message.ra_rad, m.attitude.ra_rad),
            (w.message.dec_rad, m.attitude.dec_rad),
            (w.message.roll_rad, m.attitude.roll_rad),
            (w.message.sigma_dec_rad, m.sigma_dec_rad),
        ];
        for (a, b) in pairs {
            let ulps = (a.to_bits() as i64).abs_diff(b.to_bits() as i64);
            assert!(ulps <= 1, "at {}: {a} vs {b} ({ulps} ULP)", m.t);
        }
    }
    let residuals = r
        .read_topic::<ResidualMsg>(topics::RECONSTRUCTION_RESIDUALS, None)
        .expect("residuals");
    assert_eq!(residuals.len(), memory.residuals.len());
    for (w, m) in residuals.iter().zip(&memory.residuals) {
        assert!(
            w.log_time == m.t && w.message.rejected == m.rejected,
            "residual at {}",
            m.t
        );
    }
}
