//! Bad input never gives a wrong answer, part 1: time (issue #14). Faulty logs are made
//! from one 10-minute simulated flight by rewriting its gyro and solution messages with
//! the mcap crate (channels, schemas and metadata kept; log times, sequence numbers and
//! file order changed as the fault needs). `reconstruct` must refuse what no re-sorting
//! repairs, naming the time and size of the fault, and repair the rest to exactly the
//! undamaged log's result, saying what it repaired.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use gyrostar::io::messages::AttitudeEstimateMsg;
use gyrostar::io::{LogFile, topics};
use gyrostar::model::time::Timestamp;
use gyrostar::sim::config::SimConfig;

use crate::common::{RawLog, RawMessage, gyrostar, read_raw, simulate, temp_dir, write_raw};

/// What a run of `gyrostar reconstruct --json` (camera 0) gave.
struct Run {
    code: Option<i32>,
    stderr: String,
    summary: serde_json::Value,
    /// `/reconstruction/attitude`: log time and (ra, dec, roll).
    attitudes: Vec<(u64, [f64; 3])>,
    output_written: bool,
}

fn reconstruct(flight: &Path) -> Run {
    let out = flight.with_extension("recon.mcap");
    let output = gyrostar(&[
        "reconstruct",
        flight.to_str().expect("path"),
        "--json",
        "-o",
        out.to_str().expect("path"),
    ]);
    let summary = serde_json::from_slice(&output.stdout).unwrap_or(serde_json::Value::Null);
    let attitudes = if output.status.success() {
        LogFile::open(&out)
            .expect("recon")
            .read_topic::<AttitudeEstimateMsg>(topics::RECONSTRUCTION_ATTITUDE, None)
            .expect("attitude")
            .into_iter()
            .map(|s| {
                let m = s.message;
                (s.log_time.as_nanos(), [m.ra_rad, m.dec_rad, m.roll_rad])
            })
            .collect()
    } else {
        Vec::new()
    };
    Run {
        code: output.status.code(),
        stderr: String::from_utf8_lossy(&output.stderr).into_owned(),
        summary,
        attitudes,
        output_written: out.exists(),
    }
}

/// The undamaged flight (gyro box A and both cameras' solutions) and its reconstruction
/// (12 solutions of camera 0, all used).
struct Baseline {
    log: RawLog,
    run: Run,
}

fn baseline() -> &'static Baseline {
    static BASELINE: OnceLock<Baseline> = OnceLock::new();
    BASELINE.get_or_init(|| {
        let dir = temp_dir();
        let flight = dir.path().join("flight.mcap");
        let mut config = SimConfig::preset("white-noise").expect("preset");
        config.duration_s = 600.0;
        config.seed = 1;
        simulate(&config, &flight);
        let log = read_raw(&flight, &|topic| {
            topic == topics::GYRO_A
                || topic.starts_with("/star_camera/") && topic.ends_with("/solution")
        });
        let clean = dir.path().join("clean.mcap");
        write_raw(&log, &clean);
        let run = reconstruct(&clean);
        assert_eq!(run.code, Some(0), "{}", run.stderr);
        assert!(
            run.summary["solutions_used"].as_u64() > Some(10)
                && run.summary["rejected"] == 0
                && run.summary["gaps"] == 0,
            "{}",
            run.summary
        );
        assert!(!run.stderr.contains("warning"), "{}", run.stderr);
        Baseline { log, run }
    })
}

/// The baseline's messages changed by `edit`, written to a fresh directory.
fn damaged(edit: impl FnOnce(&mut Vec<RawMessage>)) -> (tempfile::TempDir, PathBuf) {
    let mut log = baseline().log.clone();
    edit(&mut log.messages);
    let dir = temp_dir();
    let path = dir.path().join("damaged.mcap");
    write_raw(&log, &path);
    (dir, path)
}

/// Positions of the gyro messages in file order.
fn gyro_positions(messages: &[RawMessage]) -> Vec<usize> {
    (0..messages.len())
        .filter(|&i| messages[i].topic == topics::GYRO_A)
        .collect()
}

/// A solution of camera 0, which `reconstruct` uses by default (camera 1's are in the
/// log too, unused).
fn is_solution(m: &RawMessage) -> bool {
    m.topic == topics::star_camera_solution(0)
}

/// The run repaired the log to exactly the undamaged result.
fn assert_same_result(run: &Run) {
    let clean = &baseline().run;
    assert_eq!(run.code, Some(0), "{}", run.stderr);
    for key in ["samples", "solutions", "solutions_used", "rejected", "gaps"] {
        assert_eq!(
            run.summary[key], clean.summary[key],
            "{key}: {}",
            run.summary
        );
    }
    assert_eq!(run.attitudes.len(), clean.attitudes.len());
    for (a, b) in run.attitudes.iter().zip(&clean.attitudes) {
        assert_eq!(a.0, b.0, "log times");
        for axis in 0..3 {
            let diff_rad = (a.1[axis] - b.1[axis]).abs();
            assert!(
                diff_rad <= 1e-12,
                "at {}: axis {axis} differs by {diff_rad:e} rad",
                a.0
            );
        }
    }
}

#[test]
fn a_gyro_clock_set_back_is_refused_with_its_time_and_size() {
    let mut before_ns = 0;
    let mut position = 0;
    let (_dir, path) = damaged(|m| {
        let gyro = gyro_positions(m);
        let half = gyro.len() / 2;
        before_ns = m[gyro[half - 1]].log_time;
        position = half + 1;
        for &i in &gyro[half..] {
            m[i].log_time -= 5_000_000_000;
        }
    });
    let run = reconstruct(&path);
    assert_eq!(run.code, Some(1), "{}", run.stderr);
    let before = Timestamp::from_nanos(before_ns).to_string();
    for expected in [
        "damaged.mcap",
        topics::GYRO_A,
        before.as_str(),
        "time goes back 5.0 s",
        &format!("message #{position} "),
    ] {
        assert!(run.stderr.contains(expected), "{expected}: {}", run.stderr);
    }
    assert!(!run.output_written, "no output on failure");
    // calibrate reads through the same audit.
    let out = path.with_extension("calib.json");
    let calibrate = gyrostar(&[
        "calibrate",
        path.to_str().expect("path"),
        "-o",
        out.to_str().expect("path"),
    ]);
    let stderr = String::from_utf8_lossy(&calibrate.stderr);
    assert_eq!(calibrate.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("time goes back 5.0 s"), "{stderr}");
}

#[test]
fn one_gyro_message_late_or_early_in_the_file_is_re_sorted_and_reported() {
    // 50 samples are 0.5 s.
    for late in [true, false] {
        let (_dir, path) = damaged(|m| {
            let gyro = gyro_positions(m);
            let k = gyro.len() / 2;
            let message = m.remove(gyro[k]);
            // After the removal, inserting at gyro[k + 50] lands right after sample k + 50;
            // at gyro[k - 50] right before sample k - 50.
            let at = if late { gyro[k + 50] } else { gyro[k - 50] };
            m.insert(at, message);
        });
        let run = reconstruct(&path);
        assert_same_result(&run);
        assert_eq!(
            run.summary["gyro_out_of_order"], 1,
            "late {late}: {}",
            run.summary
        );
        assert!(
            run.stderr
                .contains("1 message(s) of /gyro/A out of log-time order in the file, re-sorted"),
            "{}",
            run.stderr
        );
    }
}

#[test]
fn solutions_written_twice_are_used_once_and_counted() {
    let mut solutions = 0;
    let (_dir, path) = damaged(|m| {
        let originals: Vec<usize> = (0..m.len()).filter(|&i| is_solution(&m[i])).collect();
        solutions = originals.len();
        // Every other copy right after its original, the rest 200 messages (2 s) later.
        for (n, &i) in originals.iter().enumerate().rev() {
            let at = if n % 2 == 0 {
                i + 1
            } else {
                (i + 200).min(m.len())
            };
            m.insert(at, m[i].clone());
        }
    });
    let run = reconstruct(&path);
    assert_same_result(&run);
    assert_eq!(
        run.summary["solution_duplicates"], solutions,
        "{}",
        run.summary
    );
    assert_eq!(run.summary["solutions_out_of_order"], 0, "{}", run.summary);
    assert!(
        run.stderr.contains("duplicate message(s)"),
        "{}",
        run.stderr
    );
}

#[test]
fn gyro_samples_written_twice_are_used_once_but_two_different_ones_are_refused() {
    let (_dir, path) = damaged(|m| {
        let gyro = gyro_positions(m);
        for &i in gyro[1000..1100].iter().rev() {
            m.insert(i + 1, m[i].clone());
        }
    });
    let run = reconstruct(&path);
    assert_same_result(&run);
    assert_eq!(run.summary["gyro_duplicates"], 100, "{}", run.summary);
    // The same log time with other rates: no way to choose.
    let mut at_ns = 0;
    let (_dir, path) = damaged(|m| {
        let i = gyro_positions(m)[1000];
        let mut other = m[i].clone();
        other.data = br#"{"rate_rad_s":[0.001,0.002,0.003]}"#.to_vec();
        at_ns = other.log_time;
        m.insert(i + 1, other);
    });
    let run = reconstruct(&path);
    assert_eq!(run.code, Some(1), "{}", run.stderr);
    assert!(
        run.stderr
            .contains("two different samples at this log time")
            && run
                .stderr
                .contains(&Timestamp::from_nanos(at_ns).to_string()),
        "{}",
        run.stderr
    );
}

/// The gyro clock jumps 30 s forward at mid-flight; `sequence` renumbers the gyro messages.
fn jumped(sequence: Option<u32>) -> (tempfile::TempDir, PathBuf) {
    damaged(|m| {
        let gyro = gyro_positions(m);
        let half = gyro.len() / 2;
        for (k, &i) in gyro.iter().enumerate() {
            if k >= half {
                m[i].log_time += 30_000_000_000;
            }
            if let Some(s) = sequence {
                m[i].sequence = s;
            }
        }
    })
}

#[test]
fn a_forward_clock_jump_is_refused_when_the_sequence_numbers_say_no_sample_is_missing() {
    let (_dir, path) = jumped(None);
    let run = reconstruct(&path);
    assert_eq!(run.code, Some(1), "{}", run.stderr);
    assert!(
        run.stderr.contains("/gyro/A")
            && run.stderr.contains("the clock jumps forward 30.0 s")
            && run.stderr.contains("say no message is missing"),
        "{}",
        run.stderr
    );
    assert!(!run.output_written);
    // Without sequence numbers (a writer that leaves them 0) it is a gap, and reported so.
    let (_dir, path) = jumped(Some(0));
    let run = reconstruct(&path);
    assert_eq!(run.code, Some(0), "{}", run.stderr);
    assert_eq!(run.summary["gaps"], 1, "{}", run.summary);
    assert!(run.stderr.contains("gyro gap of 30.0"), "{}", run.stderr);
}

#[test]
fn solutions_outside_the_gyro_span_are_reported_and_not_used() {
    let clean = baseline();
    let mut outside = 0;
    let (_dir, path) = damaged(|m| {
        let times: Vec<u64> = m
            .iter()
            .filter(|m| m.topic == topics::GYRO_A)
            .map(|m| m.log_time)
            .collect();
        let (first, last) = (
            times[0] + 100_000_000_000,
            times[times.len() - 1] - 100_000_000_000,
        );
        m.retain(|m| m.topic != topics::GYRO_A || (first..=last).contains(&m.log_time));
        outside = m
            .iter()
            .filter(|m| is_solution(m) && !(first..=last).contains(&m.log_time))
            .count();
    });
    assert!(outside >= 2, "the test needs solutions outside: {outside}");
    let run = reconstruct(&path);
    assert_eq!(run.code, Some(0), "{}", run.stderr);
    assert_eq!(
        run.summary["solutions_outside_gyro_span"], outside,
        "{}",
        run.summary
    );
    assert!(
        run.summary["solutions_used"].as_u64()
            <= Some(clean.run.summary["solutions_used"].as_u64().unwrap_or(0) - outside as u64),
        "{}",
        run.summary
    );
    assert!(
        run.stderr.contains(&format!(
            "{outside} star-camera solution(s) outside the gyro span"
        )),
        "{}",
        run.stderr
    );
}

/// `gyrostar evaluate` on `recon`: its exit code, stderr, and the report without its
/// `inputs` (which name the files).
fn evaluate(recon: &Path) -> (Option<i32>, String, serde_json::Value) {
    let report = recon.with_extension("eval.json");
    let output = gyrostar(&[
        "evaluate",
        recon.to_str().expect("path"),
        "--throw-tolerance",
        "30",
        "--warm-up",
        "0",
        "--json",
        report.to_str().expect("path"),
    ]);
    let mut value = std::fs::read(&report)
        .ok()
        .and_then(|bytes| serde_json::from_slice::<serde_json::Value>(&bytes).ok())
        .unwrap_or(serde_json::Value::Null);
    if let Some(object) = value.as_object_mut() {
        object.remove("inputs");
    }
    let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
    (output.status.code(), stderr, value)
}

#[test]
fn evaluate_counts_a_repeated_estimate_or_residual_once_and_refuses_a_clock_set_back() {
    let dir = temp_dir();
    let flight = dir.path().join("flight.mcap");
    write_raw(&baseline().log, &flight);
    assert_eq!(reconstruct(&flight).code, Some(0));
    let recon = read_raw(&flight.with_extension("recon.mcap"), &|_| true);
    let write = |name: &str, edit: &dyn Fn(&mut Vec<RawMessage>)| {
        let mut log = recon.clone();
        edit(&mut log.messages);
        let path = dir.path().join(name);
        write_raw(&log, &path);
        path
    };
    let attitude = |m: &RawMessage| m.topic == topics::RECONSTRUCTION_ATTITUDE;
    let (code, stderr, clean) = evaluate(&write("clean.mcap", &|_| {}));
    assert_eq!(code, Some(0), "{stderr}");
    assert!(
        clean["star_camera_difference"]["rms_arcsec"].is_number(),
        "{clean}"
    );
    // Every residual twice, a hundred estimates twice, one estimate 0.5 s late in the file.
    let damaged = write("damaged.mcap", &|m| {
        let residuals: Vec<usize> = (0..m.len())
            .filter(|&i| m[i].topic == topics::RECONSTRUCTION_RESIDUALS)
            .collect();
        for &i in residuals.iter().rev() {
            m.insert(i + 1, m[i].clone());
        }
        let estimates: Vec<usize> = (0..m.len()).filter(|&i| attitude(&m[i])).collect();
        for &i in estimates[2000..2100].iter().rev() {
            m.insert(i + 1, m[i].clone());
        }
        let estimates: Vec<usize> = (0..m.len()).filter(|&i| attitude(&m[i])).collect();
        let moved = m.remove(estimates[30_000]);
        m.insert(estimates[30_050], moved);
    });
    let (code, stderr, report) = evaluate(&damaged);
    assert_eq!(code, Some(0), "{stderr}");
    assert_eq!(report, clean, "the metrics must not move");
    let residuals = recon
        .messages
        .iter()
        .filter(|m| m.topic == topics::RECONSTRUCTION_RESIDUALS)
        .count();
    for expected in [
        "1 message(s) of /reconstruction/attitude out of log-time order".to_string(),
        "100 duplicate message(s) of /reconstruction/attitude".to_string(),
        format!("{residuals} duplicate message(s) of /reconstruction/residuals"),
    ] {
        assert!(stderr.contains(&expected), "{expected}: {stderr}");
    }
    // The estimates' clock set back 5 s at mid-flight.
    let set_back = write("set-back.mcap", &|m| {
        let estimates: Vec<usize> = (0..m.len()).filter(|&i| attitude(&m[i])).collect();
        for &i in &estimates[estimates.len() / 2..] {
            m[i].log_time -= 5_000_000_000;
        }
    });
    let (code, stderr, _) = evaluate(&set_back);
    assert_eq!(code, Some(1), "{stderr}");
    assert!(
        stderr.contains(topics::RECONSTRUCTION_ATTITUDE) && stderr.contains("time goes back 5.0 s"),
        "{stderr}"
    );
}
