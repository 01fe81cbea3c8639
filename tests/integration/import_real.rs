//! `gyrostar import` on real recordings by others (`../shared/realdata`: a KITTI car IMU
//! on the GPS clock, 30 s of a EuRoC drone IMU) and on CSV files with faults: the logs
//! are gyro-only, `info` says what `reconstruct` lacks, `allan` runs; every fault is an
//! error naming the file, row or column.

use std::path::{Path, PathBuf};

use gyrostar::io::LogFile;
use gyrostar::io::inspect::inspect;
use gyrostar::io::messages::GyroRatesMsg;
use gyrostar::io::topics;
use gyrostar::pipeline::import::{ImportFormat, ImportOptions, import};

use crate::common::{run_ok, temp_dir};

fn realdata(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/realdata")
        .join(rel)
}

fn spec(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("docs/import")
        .join(name)
}

fn import_csv(
    source: &Path,
    spec: &Path,
    output: &Path,
) -> gyrostar::Result<gyrostar::pipeline::import::ImportSummary> {
    import(&ImportOptions {
        format: ImportFormat::Csv,
        source: source.to_path_buf(),
        spec: spec.to_path_buf(),
        output: output.to_path_buf(),
    })
}

#[test]
fn kitti_imu_on_the_gps_clock_imports_as_a_gyro_only_log() {
    let dir = temp_dir();
    let out = dir.path().join("kitti.mcap");
    let summary = import_csv(
        &realdata("kitti-car-imu/KittiEquivBiasedImu.txt"),
        &spec("kitti-imu.json"),
        &out,
    )
    .expect("import");
    assert_eq!(summary.gyro_samples, 46_968);
    assert!(
        (summary.gyro_rate_hz - 100.0).abs() < 0.1,
        "{}",
        summary.gyro_rate_hz
    );
    assert!(
        (summary.largest_step_s - 1.92).abs() < 0.01,
        "{}",
        summary.largest_step_s
    );
    // 46534.47837579 s of the GPS day 2011-09-30, less GPS − UTC = 15 s.
    assert_eq!(summary.start, "2011-09-30T12:55:19.478375790Z");
    let log = LogFile::open(&out).expect("open");
    let gyro = log
        .read_topic::<GyroRatesMsg>(topics::GYRO_A, None)
        .expect("gyro");
    // The first row's rates, exactly as written (rad/s, IMU axes).
    let first = gyro[0].message.rate_rad_s;
    assert_eq!(
        first,
        [-0.0032006241515747, 0.031231284764596, -0.0063569265706488]
    );
    let info = inspect(&log).expect("info");
    let needs = info.reconstruct_needs.expect("a flight log");
    assert!(
        needs.iter().any(|n| n.contains("star-camera solutions")),
        "{needs:?}"
    );
    assert!(
        needs
            .iter()
            .any(|n| n.contains("white_noise_rad_s_per_sqrt_hz")),
        "{needs:?}"
    );
    // The car's yaw (IMU z, up) is the camera's z: the mount is written as R.
    let instrument = log.metadata("instrument").expect("read").expect("record");
    let rotation: Vec<f64> =
        serde_json::from_str(&instrument["gyro_box.A.rotation_rad"]).expect("array");
    assert!(
        (rotation[2] - std::f64::consts::FRAC_PI_2).abs() < 1e-12,
        "{rotation:?}"
    );
}

#[test]
fn euroc_imu_imports_and_allan_and_info_run_on_it() {
    let dir = temp_dir();
    let out = dir.path().join("euroc.mcap");
    let summary = import_csv(
        &realdata("euroc-drone-imu/euroc_V1_01_easy_imu0_first30s.csv"),
        &spec("euroc-imu.json"),
        &out,
    )
    .expect("import");
    assert_eq!(summary.gyro_samples, 6001);
    assert!((summary.gyro_rate_hz - 200.0).abs() < 0.1);
    // Unix seconds as decimal text become exact nanoseconds.
    assert_eq!(summary.start, "2014-06-25T16:54:33.262143135Z");
    assert_eq!(
        summary.reconstruct_needs.len(),
        1,
        "{:?}",
        summary.reconstruct_needs
    );

    let out_s = out.to_str().expect("utf-8");
    let info = run_ok(&["info", out_s]);
    let text = String::from_utf8_lossy(&info.stdout);
    assert!(text.contains("reconstruct needs:"), "{text}");
    assert!(text.contains("star-camera solutions"), "{text}");
    let json = dir.path().join("allan.json");
    run_ok(&["allan", out_s, "--json", json.to_str().expect("utf-8")]);
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).expect("read")).expect("json");
    let channel = &report["channels"][0];
    assert_eq!(channel["n_samples"], 6001);
    assert!(
        (channel["tau0_s"].as_f64().expect("tau0") - 0.005).abs() < 1e-6,
        "{channel}"
    );
    assert!(
        !channel["gyros"][0]["points"]
            .as_array()
            .expect("points")
            .is_empty()
    );
}

/// Writes `text` as `name` in `dir`.
fn file(dir: &Path, name: &str, text: &str) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, text).expect("write");
    path
}

const SPEC: &str = r#"{
  "time": {"column": "t", "unit": "s", "epoch": "2024-05-01T00:00:00Z"},
  "gyro": {"columns": ["wx", "wy", "wz"], "unit": "deg/s", "to_camera": {"axes": ["+x", "+y", "+z"]}},
  "fixes": [{"attitude": {"radec": {"columns": ["ra", "dec", "roll"], "unit": "deg"}},
             "sigma": {"sky_arcsec": 1.5, "roll_arcsec": 48}}]
}"#;

fn import_error(csv: &str, spec: &str) -> String {
    let dir = temp_dir();
    let source = file(dir.path(), "rec.csv", csv);
    let spec = file(dir.path(), "spec.json", spec);
    let out = dir.path().join("out.mcap");
    let err = import_csv(&source, &spec, &out).expect_err("must be refused");
    assert!(!out.exists(), "nothing is written on an error");
    err.to_string()
}

#[test]
fn a_fix_row_among_gyro_rows_is_a_fix_and_the_rates_scale_by_the_unit() {
    let dir = temp_dir();
    let csv = "t,wx,wy,wz,ra,dec,roll\n0,1,0,0,10,20,30\n0.01,1,0,0,,,\n0.02,1,0,0,,,\n";
    let source = file(dir.path(), "rec.csv", csv);
    let spec = file(dir.path(), "spec.json", SPEC);
    let out = dir.path().join("out.mcap");
    let summary = import_csv(&source, &spec, &out).expect("import");
    assert_eq!((summary.gyro_samples, summary.fixes), (3, 1));
    let log = LogFile::open(&out).expect("open");
    let gyro = log
        .read_topic::<GyroRatesMsg>(topics::GYRO_A, None)
        .expect("gyro");
    assert!((gyro[1].message.rate_rad_s[0] - 1f64.to_radians()).abs() < 1e-18);
    assert_eq!(gyro[1].log_time.as_nanos() % 1_000_000_000, 10_000_000);
}

#[test]
fn faults_in_the_recording_are_errors_naming_row_and_column() {
    let base = "t,wx,wy,wz,ra,dec,roll\n";
    let err = import_error(&format!("{base}0,1,0,0,,,\n0.01,1,,0,,,\n"), SPEC);
    assert!(
        err.contains("row 2") && err.contains("partly empty"),
        "{err}"
    );
    let err = import_error(&format!("{base}0,1,0,0,,,\n-0.01,1,0,0,,,\n"), SPEC);
    assert!(
        err.contains("row 2") && err.contains("time goes back"),
        "{err}"
    );
    let err = import_error(&format!("{base}0,1,0,0,,,\n0,2,0,0,,,\n"), SPEC);
    assert!(err.contains("two different rows at one time"), "{err}");
    let err = import_error(&format!("{base}0,1,0,0,,,\n0.01,x,0,0,,,\n"), SPEC);
    assert!(err.contains("line 3") && err.contains("`wx`"), "{err}");
    let err = import_error("t,wx,wy\n0,1,0\n", SPEC);
    assert!(
        err.contains("no column `wz`") && err.contains("`wy`"),
        "{err}"
    );
    let err = import_error(&format!("{base}0,5000,0,0,,,\n0.01,1,0,0,,,\n"), SPEC);
    assert!(err.contains("rad/s") && err.contains("unit"), "{err}");
}

#[test]
fn faults_in_the_spec_are_errors_that_say_what_to_write() {
    let csv = "t,wx,wy,wz,ra,dec,roll\n0,1,0,0,,,\n0.01,1,0,0,,,\n";
    let reflect = SPEC.replace(r#"["+x", "+y", "+z"]"#, r#"["+y", "+x", "+z"]"#);
    let err = import_error(csv, &reflect);
    assert!(err.contains("not a rotation"), "{err}");
    let gps_clock = SPEC.replace(
        r#""epoch": "2024-05-01T00:00:00Z""#,
        r#""epoch": "gps", "clock": "gps""#,
    );
    let err = import_error(csv, &gps_clock);
    assert!(err.contains("gps_minus_utc_s"), "{err}");
    let unknown = SPEC.replace(r#""unit": "deg/s""#, r#""unit": "deg/s", "units": "rad/s""#);
    let err = import_error(csv, &unknown);
    assert!(err.contains("spec.json") && err.contains("units"), "{err}");
    let bad_unit = SPEC.replace(r#""unit": "deg/s""#, r#""unit": "rpm""#);
    let err = import_error(csv, &bad_unit);
    assert!(err.contains("rpm"), "{err}");
}
