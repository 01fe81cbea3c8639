//! `gyrostar simulate` on real MCAP: the noise-free round trip, the white level, the
//! noise spectrum, star-camera spacing on the LD motion, determinism across thread counts.

use gyrostar::io::messages::{AttitudeMsg, GyroRatesMsg, StarCameraSolutionMsg};
use gyrostar::io::{LogFile, Stamped, topics};
use gyrostar::model::attitude::{Attitude, angular_separation_rad};
use gyrostar::model::kinematics::{body_rate_between, propagate_rotation};
use gyrostar::model::units::rad_to_arcsec;
use gyrostar::sim::config::SimConfig;
use nalgebra::Vector3;

use crate::common::{gyrostar, run_ok, simulate, temp_dir};

fn rotation(m: &AttitudeMsg) -> nalgebra::Rotation3<f64> {
    Attitude::new(m.ra_rad, m.dec_rad, m.roll_rad).equatorial_from_camera()
}

/// The ideal rates over [t_k, t_k+1) from the truth channel.
fn ideal_rates(truth: &[Stamped<AttitudeMsg>]) -> Vec<Vector3<f64>> {
    truth
        .windows(2)
        .map(|w| {
            let dt_s = w[1].log_time.seconds_since(w[0].log_time);
            body_rate_between(&rotation(&w[0].message), &rotation(&w[1].message), dt_s)
        })
        .collect()
}

fn noise_free_white_noise_preset(duration_s: f64) -> SimConfig {
    let mut config = SimConfig::preset("white-noise").expect("preset");
    config.duration_s = duration_s;
    config.gyro_box_a.noise.white_enabled = false;
    config.gyro_box_b.noise.white_enabled = false;
    config
}

#[test]
fn a_noise_free_log_dead_reckons_back_to_the_parent() {
    let dir = temp_dir();
    let path = dir.path().join("clean.mcap");
    simulate(&noise_free_white_noise_preset(200.0), &path);
    let log = LogFile::open(&path).expect("open");
    let truth = log
        .read_topic::<AttitudeMsg>(topics::TRUTH_ATTITUDE, None)
        .expect("truth");
    let gyro = log
        .read_topic::<GyroRatesMsg>(topics::GYRO_A, None)
        .expect("gyro");
    assert_eq!(truth.len(), gyro.len());
    // From every 40 s start, integrate 40 s of readings and compare with the truth.
    let span = (40.0 * 100.16) as usize;
    let mut worst_arcsec: f64 = 0.0;
    for start in (0..truth.len() - span - 1).step_by(1500) {
        let mut r = rotation(&truth[start].message);
        for k in start..start + span {
            let dt_s = gyro[k + 1].log_time.seconds_since(gyro[k].log_time);
            let g = gyro[k].message.rate_rad_s;
            r = propagate_rotation(&r, &Vector3::new(g[0], g[1], g[2]), dt_s);
        }
        let end = Attitude::from_equatorial_from_camera(&r);
        let want = Attitude::new(
            truth[start + span].message.ra_rad,
            truth[start + span].message.dec_rad,
            truth[start + span].message.roll_rad,
        );
        worst_arcsec = worst_arcsec.max(rad_to_arcsec(angular_separation_rad(&end, &want)));
    }
    assert!(
        worst_arcsec < 0.01,
        "dead-reckoning error {worst_arcsec:.5}″ over 40 s"
    );
}

#[test]
fn the_white_noise_preset_has_40_arcsec_per_s_per_sample() {
    let dir = temp_dir();
    let path = dir.path().join("white.mcap");
    let mut config = SimConfig::preset("white-noise").expect("preset");
    config.duration_s = 600.0;
    simulate(&config, &path);
    let log = LogFile::open(&path).expect("open");
    let truth = log
        .read_topic::<AttitudeMsg>(topics::TRUTH_ATTITUDE, None)
        .expect("truth");
    let gyro = log
        .read_topic::<GyroRatesMsg>(topics::GYRO_B, None)
        .expect("gyro");
    let ideal = ideal_rates(&truth);
    let mut sum2 = [0.0; 3];
    for (g, w) in gyro.iter().zip(&ideal) {
        for i in 0..3 {
            sum2[i] += (g.message.rate_rad_s[i] - w[i]).powi(2);
        }
    }
    for (i, s) in sum2.iter().enumerate() {
        let sigma_arcsec_s = rad_to_arcsec((s / ideal.len() as f64).sqrt());
        assert!(
            (sigma_arcsec_s / 40.0 - 1.0).abs() < 0.02,
            "gyro {i}: {sigma_arcsec_s:.2}″/s"
        );
    }
}

#[test]
fn star_camera_solutions_come_about_every_40_s_on_the_ld_motion() {
    let dir = temp_dir();
    let path = dir.path().join("ld.mcap");
    let mut config = SimConfig::preset("ld-flight").expect("preset");
    config.duration_s = 1800.0;
    config.gyro_box_b.enabled = false;
    simulate(&config, &path);
    let log = LogFile::open(&path).expect("open");
    let triggers = log
        .read_topic::<gyrostar::io::messages::StarCameraTriggerMsg>(
            &topics::star_camera_trigger(0),
            None,
        )
        .expect("triggers");
    let gaps: Vec<f64> = triggers
        .windows(2)
        .map(|w| w[1].log_time.seconds_since(w[0].log_time))
        .collect();
    let mean = gaps.iter().sum::<f64>() / gaps.len() as f64;
    assert!(
        (35.0..45.0).contains(&mean),
        "images every {mean:.1} s on average"
    );
    let solutions = log
        .read_topic::<StarCameraSolutionMsg>(&topics::star_camera_solution(0), None)
        .expect("solutions");
    let solved = solutions.len() as f64 / triggers.len() as f64;
    assert!(
        (0.65..0.95).contains(&solved),
        "solved fraction {solved:.2}"
    );
    assert!(solutions.iter().all(|s| s.publish_time > s.log_time));
}

#[test]
fn the_same_seed_gives_the_same_messages_on_one_or_two_threads() {
    let dir = temp_dir();
    let mut outputs = Vec::new();
    for threads in ["1", "2"] {
        let path = dir.path().join(format!("t{threads}.mcap"));
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_gyrostar"))
            .args([
                "simulate",
                "--preset",
                "full-noise",
                "--duration",
                "60",
                "--seed",
                "42",
                "-o",
            ])
            .arg(&path)
            .env("RAYON_NUM_THREADS", threads)
            .output()
            .expect("run");
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        outputs.push(path);
    }
    let read = |p: &std::path::Path| {
        let log = LogFile::open(p).expect("open");
        let mut messages = Vec::new();
        log.for_each_message(|m| {
            messages.push((
                m.topic().to_string(),
                m.log_time,
                m.publish_time,
                m.data.to_vec(),
            ));
            Ok(())
        })
        .expect("stream");
        messages
    };
    let (a, b) = (read(&outputs[0]), read(&outputs[1]));
    assert_eq!(a.len(), b.len());
    assert!(a == b, "messages differ between 1 and 2 threads");
    let _ = gyrostar; // the binary helper is used by other modules
}

/// Gyro noise from a simulated log: the readings minus the ideal rates from the truth
/// (identity geometry, unit gains, no constant bias, no readout).
fn noise_series(f_knee_hz: f64, alpha: f64, duration_s: f64, seed: u64) -> Vec<f64> {
    let dir = temp_dir();
    let path = dir.path().join("spectrum.mcap");
    let mut config = SimConfig::preset("white-noise").expect("preset");
    config.duration_s = duration_s;
    config.seed = seed;
    config.star_cameras = 0;
    config.gyro_box_b.enabled = false;
    config.gyro_box_a.noise.power_law_enabled = true;
    config.gyro_box_a.noise.f_knee_hz = f_knee_hz;
    config.gyro_box_a.noise.alpha_range = [alpha, alpha];
    simulate(&config, &path);
    let log = LogFile::open(&path).expect("open");
    let truth = log
        .read_topic::<AttitudeMsg>(topics::TRUTH_ATTITUDE, None)
        .expect("truth");
    let gyro = log
        .read_topic::<GyroRatesMsg>(topics::GYRO_A, None)
        .expect("gyro");
    ideal_rates(&truth)
        .iter()
        .zip(&gyro)
        .map(|(w, g)| g.message.rate_rad_s[0] - w[0])
        .collect()
}

fn check_spectrum(f_knee_hz: f64, alpha: f64, duration_s: f64) {
    let series = noise_series(f_knee_hz, alpha, duration_s, 3);
    let fit = crate::power_law::estimate_power_law(&series, 100.16).expect("fit");
    eprintln!(
        "f_knee {f_knee_hz} Hz, α {alpha}, {duration_s} s: fit n {:.6e} (σ {:.3}″/s), f_knee {:.5} Hz, α {:.4}",
        fit.white_level,
        rad_to_arcsec(fit.white_sigma_per_sample(100.16)),
        fit.f_knee_hz,
        fit.alpha
    );
    assert!(
        (fit.f_knee_hz / f_knee_hz - 1.0).abs() < 0.2,
        "f_knee {:.4} Hz for {f_knee_hz}",
        fit.f_knee_hz
    );
    assert!(
        (fit.alpha / alpha - 1.0).abs() < 0.2,
        "α {:.3} for {alpha}",
        fit.alpha
    );
}

#[test]
fn the_simulated_noise_spectrum_follows_eq_2() {
    // A raised knee keeps the default tier fast; the paper's 5 mHz is in the acceptance tier.
    check_spectrum(0.2, 1.2, 1800.0);
}

#[test]
#[ignore = "acceptance: 12 h of simulated gyro noise"]
fn the_simulated_noise_spectrum_follows_eq_2_at_the_papers_knee() {
    check_spectrum(5e-3, 1.25, 12.0 * 3600.0);
}

#[test]
fn a_recorded_parent_and_recorded_triggers_are_replayed() {
    let dir = temp_dir();
    let first = dir.path().join("first.mcap");
    let mut config = SimConfig::preset("white-noise").expect("preset");
    config.duration_s = 240.0;
    simulate(&config, &first);
    let second = dir.path().join("second.mcap");
    let out = gyrostar(&[
        "simulate",
        "--preset",
        "full-noise",
        "--seed",
        "9",
        "--parent-from",
        first.to_str().expect("path"),
        "--topic",
        "/truth/attitude",
        "--parent-smoothing-s",
        "0",
        "--triggers-from",
        first.to_str().expect("path"),
        "-o",
        second.to_str().expect("path"),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let a = LogFile::open(&first).expect("open");
    let b = LogFile::open(&second).expect("open");
    let truth_a = a
        .read_topic::<AttitudeMsg>(topics::TRUTH_ATTITUDE, None)
        .expect("truth");
    let truth_b = b
        .read_topic::<AttitudeMsg>(topics::TRUTH_ATTITUDE, None)
        .expect("truth");
    assert!(truth_b.len() + 1 >= truth_a.len() && truth_b.len() <= truth_a.len());
    let mut worst: f64 = 0.0;
    for (x, y) in truth_a.iter().zip(&truth_b) {
        assert_eq!(x.log_time, y.log_time);
        let (p, q) = (
            Attitude::new(x.message.ra_rad, x.message.dec_rad, x.message.roll_rad),
            Attitude::new(y.message.ra_rad, y.message.dec_rad, y.message.roll_rad),
        );
        worst = worst.max(rad_to_arcsec(angular_separation_rad(&p, &q)));
    }
    assert!(worst < 0.01, "recorded parent reproduced to {worst:.4}″");
    for camera in 0..2 {
        let topic = topics::star_camera_trigger(camera);
        let ta: Vec<_> = a
            .read_topic::<gyrostar::io::messages::StarCameraTriggerMsg>(&topic, None)
            .expect("a")
            .iter()
            .map(|s| s.log_time)
            .collect();
        let tb: Vec<_> = b
            .read_topic::<gyrostar::io::messages::StarCameraTriggerMsg>(&topic, None)
            .expect("b")
            .iter()
            .map(|s| s.log_time)
            .collect();
        assert!(!ta.is_empty());
        assert_eq!(ta, tb, "camera {camera}: the trigger times are replayed");
    }
    // The inputs are never overwritten.
    let out = gyrostar(&[
        "simulate",
        "--parent-from",
        first.to_str().expect("p"),
        "--topic",
        "/truth/attitude",
        "-o",
        first.to_str().expect("p"),
    ]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("refusing"));
}

/// The bias truth is written about once a second by default (every 100 gyro samples,
/// each a point sample of the true bias at that reading: the same values as at full
/// rate), and `--full-truth` writes every truth channel at every gyro sample.
#[test]
fn the_bias_truth_is_written_at_1_hz_unless_full_truth_is_asked_for() {
    use gyrostar::io::inspect::inspect;
    use gyrostar::io::messages::GyroBiasTruthMsg;
    let dir = temp_dir();
    let run = |name: &str, extra: &[&str]| {
        let path = dir.path().join(name);
        let p = path.to_str().expect("utf-8 path").to_string();
        let mut args = vec!["simulate", "--duration", "30", "--seed", "8", "-o", &p];
        args.extend_from_slice(extra);
        run_ok(&args);
        path
    };
    let counts = |path: &std::path::Path| {
        let info = inspect(&LogFile::open(path).expect("open")).expect("inspect");
        move |topic: &str| {
            info.channels
                .iter()
                .find(|c| c.topic == topic)
                .map_or(0, |c| c.messages)
        }
    };
    let default = run("default.mcap", &[]);
    let full = run("full.mcap", &["--full-truth"]);
    let (d, f) = (counts(&default), counts(&full));
    let samples = d(topics::GYRO_A);
    assert!(samples > 3000, "{samples} gyro samples in 30 s");
    assert_eq!(f(topics::GYRO_A), samples);
    for topic in [topics::TRUTH_GYRO_BIAS_A, topics::TRUTH_GYRO_BIAS_B] {
        assert_eq!(d(topic), samples.div_ceil(100), "{topic} by default");
        assert_eq!(f(topic), samples, "{topic} with --full-truth");
    }
    for topic in [topics::TRUTH_HORIZONTAL, topics::TF] {
        assert_eq!(d(topic), samples.div_ceil(10), "{topic} by default");
        assert_eq!(f(topic), samples, "{topic} with --full-truth");
    }
    // The decimated bias truth is the full-rate one's every 100th sample.
    let bias = |path: &std::path::Path| {
        LogFile::open(path)
            .expect("open")
            .read_topic::<GyroBiasTruthMsg>(topics::TRUTH_GYRO_BIAS_A, None)
            .expect("bias truth")
    };
    let (sparse, dense) = (bias(&default), bias(&full));
    for (k, s) in sparse.iter().enumerate() {
        let same = &dense[100 * k];
        assert_eq!(s.log_time, same.log_time, "bias truth {k}");
        assert_eq!(
            s.message.bias_rad_s, same.message.bias_rad_s,
            "bias truth {k}"
        );
    }
    // The readings themselves do not depend on what truth is written.
    let gyro = |path: &std::path::Path| {
        LogFile::open(path)
            .expect("open")
            .read_topic::<GyroRatesMsg>(topics::GYRO_A, None)
            .expect("gyro")
            .into_iter()
            .map(|m| (m.log_time, m.message.rate_rad_s))
            .collect::<Vec<_>>()
    };
    assert!(gyro(&default) == gyro(&full), "the readings changed");
}
