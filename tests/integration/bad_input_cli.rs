//! Issue #14, parts 4 and 5: bad input never gives a wrong answer, nor a message that
//! hides the cause. Each case runs the binary on one fault and checks the message's key
//! words and the exit code: a gyro rate or a solution σ no sensor reports, a negative
//! flag value, a config error (located in the user's own file), a missing output
//! directory, a range printed readably; and SIGTERM / SIGINT during `simulate` and `reconstruct`, which
//! remove the `.partial` file and leave a previous output as it was.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use gyrostar::model::time::Timestamp;
use gyrostar::sim::config::SimConfig;

use crate::common::{gyrostar, simulate, temp_dir};

/// A short white-noise flight (5 min: a few star-camera solutions, 30 000 gyro samples).
fn short_flight(dir: &Path) -> PathBuf {
    let path = dir.join("flight.mcap");
    let mut config = SimConfig::preset("white-noise").expect("preset");
    config.duration_s = 300.0;
    config.seed = 1;
    simulate(&config, &path);
    path
}

/// Copies the log `from` to `to` (messages and metadata), with the `nth` message on
/// `topic` changed by `change` on its JSON; returns that message's log time, ns.
fn rewrite(
    from: &Path,
    to: &Path,
    topic: &str,
    nth: usize,
    change: impl Fn(&mut serde_json::Value),
) -> u64 {
    let bytes = std::fs::read(from).expect("read log");
    let file = File::create(to).expect("create copy");
    let mut writer = mcap::Writer::new(BufWriter::new(file)).expect("writer");
    let mut seen = 0;
    let mut changed_at = None;
    for message in mcap::MessageStream::new(&bytes).expect("stream") {
        let mut message = message.expect("message");
        if message.channel.topic == topic {
            if seen == nth {
                let mut value: serde_json::Value =
                    serde_json::from_slice(&message.data).expect("JSON message");
                change(&mut value);
                message.data = serde_json::to_vec(&value).expect("encode").into();
                changed_at = Some(message.log_time);
            }
            seen += 1;
        }
        writer.write(&message).expect("write message");
    }
    let summary = mcap::Summary::read(&bytes)
        .expect("summary")
        .expect("a summary section");
    for index in &summary.metadata_indexes {
        let record = mcap::read::metadata(&bytes, index).expect("metadata");
        writer.write_metadata(&record).expect("write metadata");
    }
    writer.finish().expect("finish copy");
    changed_at.unwrap_or_else(|| panic!("{topic} has fewer than {} messages", nth + 1))
}

fn stderr(output: &Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

/// Asserts the exit code and that stderr holds every one of `words`.
fn assert_fails_with(output: &Output, code: i32, words: &[&str]) -> String {
    let text = stderr(output);
    assert_eq!(
        output.status.code(),
        Some(code),
        "exit code; stderr: {text}"
    );
    for word in words {
        assert!(text.contains(word), "stderr lacks `{word}`: {text}");
    }
    text
}

/// Asserts that `dir` holds no `.partial` file.
fn assert_no_partial(dir: &Path) {
    for entry in std::fs::read_dir(dir).expect("read dir") {
        let name = entry.expect("entry").file_name();
        assert!(
            !name.to_string_lossy().ends_with(".partial"),
            "{name:?} left behind"
        );
    }
}

#[test]
fn a_gyro_rate_of_1e300_names_the_field_topic_time_and_bound() {
    let dir = temp_dir();
    let good = short_flight(dir.path());
    let bad = dir.path().join("bad_rate.mcap");
    let t_ns = rewrite(&good, &bad, "/gyro/A", 5_000, |m| {
        m["rate_rad_s"][1] = serde_json::json!(1e300)
    });
    let out = dir.path().join("recon.mcap");
    let args = [bad.to_str(), Some("-o"), out.to_str()].map(|a| a.expect("utf-8"));
    let output = gyrostar(&["reconstruct", args[0], args[1], args[2]]);
    let text = assert_fails_with(
        &output,
        1,
        &[
            "bad_rate.mcap",
            "/gyro/A",
            "rate_rad_s[1]",
            "1e300",
            "±50 rad/s",
        ],
    );
    let time = Timestamp::from_nanos(t_ns).to_string();
    assert!(
        text.contains(&format!("log time {time}")),
        "no time {time} in: {text}"
    );
    assert!(!text.contains("positive definite"), "{text}");
    assert_eq!(text.lines().count(), 1, "one line: {text}");
    assert!(!out.exists());
    assert_no_partial(dir.path());
}

#[test]
fn a_solution_sigma_of_1e_300_names_the_field_and_the_reason() {
    let dir = temp_dir();
    let good = short_flight(dir.path());
    let bad = dir.path().join("bad_sigma.mcap");
    rewrite(&good, &bad, "/star_camera/0/solution", 2, |m| {
        m["sigma_dec_rad"] = serde_json::json!(1e-300)
    });
    let out = dir.path().join("recon.mcap");
    let (bad, out_text) = (bad.to_str().expect("utf-8"), out.to_str().expect("utf-8"));
    let output = gyrostar(&["reconstruct", bad, "-o", out_text]);
    let text = assert_fails_with(
        &output,
        1,
        &[
            "/star_camera/0/solution",
            "sigma_dec_rad",
            "1e-300",
            "finer than any star camera",
        ],
    );
    assert!(!text.contains("positive definite"), "{text}");
    assert!(!out.exists());
    assert_no_partial(dir.path());
}

#[test]
fn a_negative_duration_is_a_value_whose_check_says_what_is_wrong() {
    let dir = temp_dir();
    let out = dir.path().join("f.mcap");
    let out = out.to_str().expect("utf-8");
    for value in ["-5", "-5m"] {
        let output = gyrostar(&["simulate", "--duration", value, "-o", out]);
        let text = assert_fails_with(&output, 2, &[value, "a duration must be positive"]);
        assert!(!text.contains("unexpected argument"), "{text}");
    }
    let output = gyrostar(&["example", "--duration-s", "-3", "-o", out]);
    assert_fails_with(
        &output,
        1,
        &["--duration-s", "must be finite and > 0, got -3"],
    );
}

#[test]
fn a_config_error_names_the_users_file_line_column_and_field() {
    let dir = temp_dir();
    let config = dir.path().join("mine.json");
    std::fs::write(
        &config,
        "{\n  \"seed\": 3,\n  \"star_camera\": {\n    \"sigma_sky_arcsec\": \"fast\"\n  }\n}\n",
    )
    .expect("write config");
    let out = dir.path().join("f.mcap");
    let (config_text, out_text) = (
        config.to_str().expect("utf-8"),
        out.to_str().expect("utf-8"),
    );
    let output = gyrostar(&["simulate", "--config", config_text, "-o", out_text]);
    let text = assert_fails_with(
        &output,
        1,
        &[
            "mine.json: line 4 column 25",
            "star_camera.sigma_sky_arcsec",
            "invalid type",
        ],
    );
    assert!(!text.contains("line 1 column"), "merged document: {text}");

    // A syntax error, and the reconstruction's config (decoded straight from the file).
    std::fs::write(
        &config,
        "{\n  \"filter\": {\n    \"gate_chi2\": 9,,\n  }\n}\n",
    )
    .expect("write");
    let output = gyrostar(&["simulate", "--config", config_text, "-o", out_text]);
    assert_fails_with(&output, 1, &["mine.json: line 3 column", "not JSON"]);
    std::fs::write(
        &config,
        "{\n  \"output\": {\n    \"zstd_level\": -1\n  }\n}\n",
    )
    .expect("write");
    let flight = crate::common::example_log(dir.path(), "example.mcap", 20.0);
    let flight = flight.to_str().expect("utf-8");
    let output = gyrostar(&[
        "reconstruct",
        flight,
        "--config",
        config_text,
        "-o",
        out_text,
    ]);
    assert_fails_with(
        &output,
        1,
        &[
            "mine.json: line 3 column",
            "output.zstd_level",
            "invalid value",
        ],
    );
    assert!(!out.exists());
}

#[test]
fn a_missing_output_directory_is_named_not_the_partial_file() {
    let dir = temp_dir();
    let missing = dir.path().join("no").join("such");
    let out = missing.join("f.mcap");
    let out_text = out.to_str().expect("utf-8");
    let output = gyrostar(&["simulate", "--duration", "10", "-o", out_text]);
    let expected = format!("output directory {} does not exist", missing.display());
    let text = assert_fails_with(&output, 1, &[&expected, out_text]);
    assert!(!text.contains(".partial"), "{text}");
}

#[test]
fn range_errors_print_their_numbers_readably() {
    let dir = temp_dir();
    let config = dir.path().join("c.json");
    let out = dir.path().join("f.mcap");
    let (config_text, out_text) = (
        config.to_str().expect("utf-8"),
        out.to_str().expect("utf-8"),
    );
    for (json, words) in [
        (
            r#"{"star_camera": {"sigma_sky_arcsec": -1}}"#,
            ["star_camera.sigma_sky_arcsec", "≥ 0", "got -1"],
        ),
        (
            r#"{"star_camera": {"sigma_spread": 1e300}}"#,
            ["star_camera.sigma_spread", "[0, 3]", "got 1e300"],
        ),
    ] {
        std::fs::write(&config, json).expect("write config");
        let output = gyrostar(&["simulate", "--config", config_text, "-o", out_text]);
        let text = assert_fails_with(&output, 1, &words);
        assert!(text.len() < 300, "{} characters: {text}", text.len());
        assert!(
            !text.contains("1797693134862315"),
            "f64::MAX in full: {text}"
        );
    }
}

/// A running `gyrostar`, killed if the test ends before it does.
struct Running(Child);

impl Drop for Running {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Starts a long `gyrostar ARGS -o OUT`, waits for `out.partial`, sends `signal`, and
/// returns the exit code and stderr.
fn interrupt(args: &[&str], out: &Path, signal: &str) -> (Option<i32>, String) {
    let partial = PathBuf::from(format!("{}.partial", out.display()));
    let child = Command::new(env!("CARGO_BIN_EXE_gyrostar"))
        .args(args)
        .arg("-o")
        .arg(out)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start gyrostar");
    let mut running = Running(child);
    let started = Instant::now();
    while !partial.exists() {
        assert!(
            started.elapsed() < Duration::from_secs(30),
            "no {} after 30 s",
            partial.display()
        );
        if let Some(status) = running.0.try_wait().expect("poll") {
            panic!("gyrostar ended before the signal: {status}");
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let pid = running.0.id().to_string();
    let sent = Command::new("kill")
        .args([signal, &pid])
        .status()
        .expect("run kill");
    assert!(sent.success(), "kill {signal} {pid}");
    let mut text = String::new();
    if let Some(mut pipe) = running.0.stderr.take() {
        std::io::Read::read_to_string(&mut pipe, &mut text).expect("stderr");
    }
    let status = running.0.wait().expect("wait");
    (status.code(), text)
}

fn assert_interrupt_cleans_up(signal: &str, name: &str, code: i32) {
    let dir = temp_dir();
    let out = dir.path().join("out.mcap");
    let simulate = ["simulate", "--duration", "6h", "--seed", "5"];
    assert_interrupt_of(&simulate, dir.path(), &out, signal, name, code);
}

/// Interrupts `args` writing `out` (which exists before) and checks what is left.
fn assert_interrupt_of(args: &[&str], dir: &Path, out: &Path, signal: &str, name: &str, code: i32) {
    let previous = b"the previous output, not an MCAP file".to_vec();
    std::fs::write(out, &previous).expect("previous output");
    let (exit, text) = interrupt(args, out, signal);
    assert_eq!(exit, Some(code), "exit code; stderr: {text}");
    let line = format!(
        "gyrostar: interrupted ({name}); removed {}.partial",
        out.display()
    );
    assert!(text.lines().any(|l| l == line), "no `{line}` in: {text}");
    assert_no_partial(dir);
    assert_eq!(
        std::fs::read(out).expect("previous output"),
        previous,
        "the previous output changed"
    );
}

#[test]
fn sigterm_during_simulate_removes_the_partial_file_and_keeps_the_previous_output() {
    assert_interrupt_cleans_up("-TERM", "SIGTERM", 143);
}

#[test]
fn sigint_during_simulate_removes_the_partial_file_and_keeps_the_previous_output() {
    assert_interrupt_cleans_up("-INT", "SIGINT", 130);
}

#[test]
fn sigterm_during_reconstruct_removes_the_partial_file_and_keeps_the_previous_output() {
    // A 1 h flight: its reconstruction runs for a second or more after its output starts.
    let dir = temp_dir();
    let flight = dir.path().join("flight.mcap");
    let f = flight.to_str().expect("path");
    crate::common::run_ok(&["simulate", "--duration", "1h", "--seed", "5", "-o", f]);
    let out = dir.path().join("recon.mcap");
    let reconstruct = ["reconstruct", f, "--threads", "1"];
    assert_interrupt_of(&reconstruct, dir.path(), &out, "-TERM", "SIGTERM", 143);
}
