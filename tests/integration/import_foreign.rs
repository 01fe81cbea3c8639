//! `gyrostar import` on recordings written by other people's tools: a CSV by pandas from
//! a known motion (`tools/known_motion.py`), the same values as a dirfile by GetData and
//! as a ROS 2 bag by `rosbags`, and a simulated flight exported to CSV by a script with
//! the Python `mcap` package (`tools/export_csv.py`).
//!
//! Acceptance tier (`#[ignore]`): they need those tools — the Python of `tools/.venv`
//! made from `tools/requirements.txt` (or `GYROSTAR_PYTHON`), which `.ci/run` sets up —
//! and the known motion runs 2 h at 200 Hz (1.44 M rows, a 220 MB CSV: about a minute
//! to write, 30 s to import, reconstruct and evaluate on 2 cores). A missing tool fails
//! the test with what to install; nothing is skipped.

use std::path::{Path, PathBuf};
use std::process::Command;

use gyrostar::io::LogFile;
use gyrostar::io::messages::{AttitudeEstimateMsg, ResidualMsg};
use gyrostar::io::topics;

use crate::common::{appendix_a_arcsec, run_ok, simulate, temp_dir, throw_stats};

/// The Python with the tools' packages: `GYROSTAR_PYTHON`, else `tools/.venv`.
pub fn python() -> PathBuf {
    let path = std::env::var_os("GYROSTAR_PYTHON").map_or_else(
        || Path::new(env!("CARGO_MANIFEST_DIR")).join("tools/.venv/bin/python"),
        PathBuf::from,
    );
    assert!(
        path.exists(),
        "{} not found: make it with `python3 -m venv tools/.venv && tools/.venv/bin/pip \
         install -r tools/requirements.txt` (as .ci/run does), or set GYROSTAR_PYTHON",
        path.display()
    );
    path
}

/// Runs a script of `tools/` with `python`, insisting that it succeeds.
pub fn run_tool(python: &Path, script: &str, args: &[&str]) {
    let tool = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tools")
        .join(script);
    let output = Command::new(python)
        .arg(&tool)
        .args(args)
        .output()
        .expect("run python");
    assert!(
        output.status.success(),
        "{} {script} {}: {}",
        python.display(),
        args.join(" "),
        String::from_utf8_lossy(&output.stderr)
    );
}

fn s(path: &Path) -> &str {
    path.to_str().expect("utf-8 path")
}

/// A 2 h pandas CSV of the known motion at 200 Hz — gyro in deg/s through a 30°/−20°/110°
/// IMU mount, a w-last star-tracker quaternion fix every 40 s, 4″/√s white noise and a
/// constant bias — imports, and its reconstruction's parent difference is within 10 % of
/// appendix A for 200 Hz: M = 8000 samples per throw, σθ0 = 4″/√s·√(1/200 s).
#[test]
#[ignore = "acceptance: needs pandas (tools/.venv); a 2 h flight at 200 Hz, about 2 min"]
fn pandas_csv_of_a_known_motion_at_200_hz_reconstructs_near_appendix_a() {
    let python = python();
    let dir = temp_dir();
    let (csv, spec) = (dir.path().join("motion.csv"), dir.path().join("spec.json"));
    run_tool(
        &python,
        "known_motion.py",
        &[
            s(&csv),
            "--spec",
            s(&spec),
            "--duration-s",
            "7200",
            "--rate-hz",
            "200",
            "--seed",
            "1",
        ],
    );
    let flight = dir.path().join("flight.mcap");
    run_ok(&[
        "import",
        "csv",
        s(&csv),
        "--spec",
        s(&spec),
        "-o",
        s(&flight),
    ]);
    let recon = dir.path().join("recon.mcap");
    run_ok(&["reconstruct", s(&flight), "-o", s(&recon)]);

    let stats = throw_stats(&recon, &flight, 39.0, 41.0, 0.0);
    assert!(stats.n_throws >= 170, "{} throws", stats.n_throws);
    let sigma_theta0_arcsec = 4.0 * (1.0f64 / 200.0).sqrt();
    let theory = appendix_a_arcsec(8000.0, sigma_theta0_arcsec, 1.5);
    let ratio = stats.pooled_arcsec / theory;
    eprintln!(
        "parent difference {:.2}″ over {} throws, appendix A {theory:.2}″ (ratio {ratio:.3})",
        stats.pooled_arcsec, stats.n_throws
    );
    assert!(
        (0.9..=1.1).contains(&ratio),
        "parent difference {:.2}″ vs appendix A {theory:.2}″ at 200 Hz",
        stats.pooled_arcsec
    );

    // `evaluate` reads the same from the logs.
    let report = dir.path().join("report.json");
    run_ok(&[
        "evaluate",
        s(&recon),
        "--truth",
        s(&flight),
        "--json",
        s(&report),
    ]);
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).expect("read")).expect("json");
    let parent = report["parent_difference"]["rms_arcsec"]
        .as_f64()
        .expect("parent difference");
    assert!(
        (parent / theory - 1.0).abs() < 0.1,
        "evaluate: {parent:.2}″"
    );
}

/// The decoded reconstruction topics of two logs are equal, value for value.
fn assert_same_reconstruction(a: &Path, b: &Path) {
    let (a, b) = (LogFile::open(a).expect("a"), LogFile::open(b).expect("b"));
    let est_a = a
        .read_topic::<AttitudeEstimateMsg>(topics::RECONSTRUCTION_ATTITUDE, None)
        .expect("a attitude");
    let est_b = b
        .read_topic::<AttitudeEstimateMsg>(topics::RECONSTRUCTION_ATTITUDE, None)
        .expect("b attitude");
    assert_eq!(est_a.len(), est_b.len());
    for (x, y) in est_a.iter().zip(&est_b) {
        assert_eq!(x.log_time, y.log_time);
        assert_eq!(x.message, y.message, "at {}", x.log_time);
    }
    let res_a = a
        .read_topic::<ResidualMsg>(topics::RECONSTRUCTION_RESIDUALS, None)
        .expect("a residuals");
    let res_b = b
        .read_topic::<ResidualMsg>(topics::RECONSTRUCTION_RESIDUALS, None)
        .expect("b residuals");
    assert_eq!(res_a.len(), res_b.len());
    assert!(res_a.iter().filter(|r| !r.message.rejected).count() >= 10);
    for (x, y) in res_a.iter().zip(&res_b) {
        assert_eq!((x.log_time, &x.message), (y.log_time, &y.message));
    }
}

/// A simulated flight exported to CSV by `tools/export_csv.py` (Python `mcap`, no
/// gyrostar code) and imported back reconstructs to the same decoded values as the
/// flight itself.
#[test]
#[ignore = "acceptance: needs the Python mcap package (tools/.venv); a 15 min flight, ~20 s"]
fn simulated_flight_exported_to_csv_and_imported_reconstructs_equal() {
    let python = python();
    let dir = temp_dir();
    let mut config = gyrostar::sim::config::SimConfig::preset("white-noise").expect("preset");
    config.duration_s = 900.0;
    config.seed = 3;
    let flight = dir.path().join("flight.mcap");
    simulate(&config, &flight);
    let export = dir.path().join("export");
    run_tool(&python, "export_csv.py", &[s(&flight), s(&export)]);
    let imported = dir.path().join("imported.mcap");
    run_ok(&[
        "import",
        "csv",
        s(&export),
        "--spec",
        s(&export.join("spec.json")),
        "-o",
        s(&imported),
    ]);
    let (direct, again) = (
        dir.path().join("direct.mcap"),
        dir.path().join("again.mcap"),
    );
    run_ok(&[
        "reconstruct",
        s(&flight),
        "--camera",
        "both",
        "-o",
        s(&direct),
    ]);
    run_ok(&[
        "reconstruct",
        s(&imported),
        "--camera",
        "both",
        "-o",
        s(&again),
    ]);
    assert_same_reconstruction(&direct, &again);
}

/// Every message of `topic` decoded as `M`, with its log time.
#[cfg(feature = "dirfile")]
fn decoded<M: gyrostar::io::messages::WireMessage>(
    log: &Path,
    topic: &str,
) -> Vec<(gyrostar::model::time::Timestamp, M)> {
    let log = LogFile::open(log).expect("open");
    log.read_topic::<M>(topic, None)
        .expect("read")
        .into_iter()
        .map(|m| (m.log_time, m.message))
        .collect()
}

/// The same 10 min of the known motion at 200 Hz as a pandas CSV, as a dirfile written
/// from it by GetData (pygetdata, `tools/write_dirfile.py`) and as a ROS 2 bag written
/// from it by rosbags (`tools/write_ros2_bag.py`, header stamps exact) imports to the
/// same decoded gyro rates and fixes, time for time and bit for bit; the dirfile's truth
/// too (the bag has none).
#[cfg(feature = "dirfile")]
#[test]
#[ignore = "acceptance: needs pandas and rosbags (tools/.venv), pygetdata (Debian), --features dirfile; 10 min at 200 Hz, ~20 s"]
fn a_dirfile_and_a_ros2_bag_of_the_known_motion_import_to_the_csvs_values() {
    use gyrostar::io::messages::{AttitudeMsg, GyroRatesMsg, StarCameraSolutionMsg};
    use gyrostar::model::time::Timestamp;

    let python = python();
    let dir = temp_dir();
    let (csv, spec) = (dir.path().join("motion.csv"), dir.path().join("spec.json"));
    run_tool(
        &python,
        "known_motion.py",
        &[
            s(&csv),
            "--spec",
            s(&spec),
            "--duration-s",
            "600",
            "--rate-hz",
            "200",
            "--seed",
            "2",
        ],
    );
    let dirfile = dir.path().join("motion.dirfile");
    run_tool(
        Path::new("/usr/bin/python3"),
        "write_dirfile.py",
        &[s(&csv), s(&dirfile)],
    );
    let bag = dir.path().join("motion_bag");
    let bag_args = [s(&csv), s(&bag), "--time", "t", "--rates", "gx", "gy", "gz"];
    let fix_args = ["--fix", "qx", "qy", "qz", "qw"];
    run_tool(
        &python,
        "write_ros2_bag.py",
        &[&bag_args[..], &fix_args[..]].concat(),
    );

    // The bag's spec: the same, with topics, ROS field paths and the header stamp.
    let text = std::fs::read_to_string(&spec).expect("spec");
    let mut ros: serde_json::Value = serde_json::from_str(&text).expect("json");
    let epoch = ros["time"]["epoch"].clone();
    ros["time"] = serde_json::json!({"column": "header.stamp", "unit": "s", "epoch": epoch});
    ros["gyro"]["topic"] = "/imu".into();
    ros["gyro"]["columns"] = serde_json::json!([
        "angular_velocity.x",
        "angular_velocity.y",
        "angular_velocity.z"
    ]);
    ros["fixes"][0]["topic"] = "/attitude".into();
    ros["fixes"][0]["attitude"]["quaternion"]["columns"] = serde_json::json!([
        "quaternion.x",
        "quaternion.y",
        "quaternion.z",
        "quaternion.w"
    ]);
    ros.as_object_mut().expect("object").remove("truth");
    let ros_spec = dir.path().join("ros2-spec.json");
    std::fs::write(&ros_spec, ros.to_string()).expect("write spec");

    let logs: Vec<PathBuf> = ["csv", "dirfile", "ros2"]
        .iter()
        .map(|format| dir.path().join(format!("{format}.mcap")))
        .collect();
    run_ok(&[
        "import",
        "csv",
        s(&csv),
        "--spec",
        s(&spec),
        "-o",
        s(&logs[0]),
    ]);
    run_ok(&[
        "import",
        "dirfile",
        s(&dirfile),
        "--spec",
        s(&spec),
        "-o",
        s(&logs[1]),
    ]);
    run_ok(&[
        "import",
        "ros2",
        s(&bag),
        "--spec",
        s(&ros_spec),
        "-o",
        s(&logs[2]),
    ]);

    let gyro: Vec<Vec<(Timestamp, GyroRatesMsg)>> =
        logs.iter().map(|l| decoded(l, topics::GYRO_A)).collect();
    assert_eq!(gyro[0].len(), 120_000, "600 s at 200 Hz");
    let fix_topic = topics::star_camera_solution(0);
    let fixes: Vec<Vec<(Timestamp, StarCameraSolutionMsg)>> =
        logs.iter().map(|l| decoded(l, &fix_topic)).collect();
    assert_eq!(fixes[0].len(), 15, "a fix every 40 s");
    for (k, format) in ["dirfile", "ros2"].iter().enumerate() {
        assert!(
            gyro[0] == gyro[k + 1],
            "{format}: gyro rates differ from the CSV's"
        );
        assert!(
            fixes[0] == fixes[k + 1],
            "{format}: fixes differ from the CSV's"
        );
    }
    let truth: Vec<Vec<(Timestamp, AttitudeMsg)>> = logs[..2]
        .iter()
        .map(|l| decoded(l, topics::TRUTH_ATTITUDE))
        .collect();
    assert_eq!(truth[0].len(), 120_000);
    assert!(
        truth[0] == truth[1],
        "dirfile: truth differs from the CSV's"
    );
}
