//! `import ros2`: a ROS 2 bag written by the pure-Python `rosbags` package (through
//! tools/write_ros2_bag.py) reads back as the CSV it was written from, bit for bit and
//! nanosecond for nanosecond; a foreign bag (nav2, written by ROS 2's own MCAP storage)
//! reads as its own decoder reads it; and each thing a spec can get wrong is an error
//! that says what the bag has.
//!
//! `fixtures/ros2/imu-200hz/` is the script's output for `fixtures/ros2/imu-200hz.csv`
//! (regenerate: tools/README.md). The script is also run here, on that CSV and in both
//! byte orders, with the Python of `GYROSTAR_PYTHON` or else `tools/.venv` (which
//! `.ci/run` makes from tools/requirements.txt): that test is in the acceptance tier
//! (`#[ignore]`), and fails saying what to install when neither has `rosbags`.

use std::path::{Path, PathBuf};
use std::process::Command;

use gyrostar::Error;
use gyrostar::import::ros2::{self, Ros2Source};
use gyrostar::import::{Source, TimeUnit};

use crate::common::temp_dir;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn fixture_csv() -> PathBuf {
    root().join("fixtures/ros2/imu-200hz.csv")
}

fn fixture_bag() -> PathBuf {
    root().join("fixtures/ros2/imu-200hz")
}

fn nav2_bag() -> PathBuf {
    root().join("../shared/realdata/foreign-mcap/nav2_turtlebot.mcap")
}

/// The CSV as text cells, by column name.
struct Csv {
    names: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Csv {
    fn read(path: &Path) -> Csv {
        let text = std::fs::read_to_string(path).expect("read csv");
        let mut lines = text.lines();
        let names = lines
            .next()
            .expect("header")
            .split(',')
            .map(String::from)
            .collect();
        let rows = lines
            .map(|l| l.split(',').map(String::from).collect())
            .collect();
        Csv { names, rows }
    }

    /// The non-empty cells of `name`, with the rows where `filled` are all non-empty.
    fn cells(&self, name: &str, filled: &[&str]) -> Vec<String> {
        let col = |n: &str| {
            self.names
                .iter()
                .position(|c| c == n)
                .unwrap_or_else(|| panic!("csv column {n}"))
        };
        let k = col(name);
        let need: Vec<usize> = filled.iter().map(|n| col(n)).collect();
        self.rows
            .iter()
            .filter(|r| need.iter().all(|&j| !r[j].is_empty()))
            .map(|r| r[k].clone())
            .collect()
    }
}

/// Decimal seconds (`1700000000.005000001`) as integer ns, by integer arithmetic.
fn exact_ns(text: &str) -> i128 {
    let (sec, frac) = text.split_once('.').unwrap_or((text, ""));
    assert!(frac.len() <= 9, "{text}");
    let frac_ns: i128 = format!("{frac:0<9}").parse().expect("fraction");
    sec.parse::<i128>().expect("seconds") * 1_000_000_000 + frac_ns
}

/// `values` equal the CSV cells (empty: `empty`) bit for bit.
fn assert_bits(what: &str, values: &[f64], cells: &[String], empty: f64) {
    assert_eq!(values.len(), cells.len(), "{what}: rows");
    for (k, (v, cell)) in values.iter().zip(cells).enumerate() {
        let want = if cell.is_empty() {
            empty
        } else {
            cell.parse::<f64>().expect("csv number")
        };
        assert_eq!(
            v.to_bits(),
            want.to_bits(),
            "{what} row {k}: {v:e} read, {cell} written"
        );
    }
}

fn strings(names: &[&str]) -> Vec<String> {
    names.iter().map(|s| s.to_string()).collect()
}

/// The bag at `bag` holds the CSV's rates on `/imu` and its fixes on `/attitude` (as
/// `fix_prefix.x..w`), exactly.
fn assert_bag_is_csv(bag: &Path, csv: &Csv, fix_prefix: &str) {
    let mut source = Ros2Source::open(bag).expect("open bag");
    let rates = ["wx_rad_s", "wy_rad_s", "wz_rad_s"];
    let imu_columns = strings(&[
        "header.stamp",
        "angular_velocity.x",
        "angular_velocity.y",
        "angular_velocity.z",
        "angular_velocity_covariance.0",
        "angular_velocity_covariance.4",
        "angular_velocity_covariance.8",
        "orientation_covariance.0",
    ]);
    let imu = source.table(Some("/imu"), &imu_columns).expect("/imu");
    assert_eq!(imu.rows(), 200);
    assert!(imu.origin().contains("topic /imu"), "{}", imu.origin());

    let stamps: Vec<Option<i128>> = csv
        .cells("t_s", &rates)
        .iter()
        .map(|t| Some(exact_ns(t)))
        .collect();
    let header = imu
        .times_ns("header.stamp", TimeUnit::Seconds)
        .expect("stamp");
    assert_eq!(header, stamps, "header.stamp, exact ns");
    let log = imu
        .times_ns("log_time", TimeUnit::Nanoseconds)
        .expect("log");
    assert_eq!(log, stamps, "log_time, exact ns");
    let publish = imu.times_ns("publish_time", TimeUnit::Nanoseconds);
    assert_eq!(publish.expect("publish"), stamps, "publish_time");
    // A nanosecond of jitter survives (a float of seconds since 1970 would lose it).
    assert_eq!(header[0].map(|t| t % 1_000_000_000), Some(0));
    assert_eq!(header[1].map(|t| t % 10), Some(1));

    for (column, csv_column) in ["x", "y", "z"].iter().zip(rates) {
        let name = format!("angular_velocity.{column}");
        let values = imu.numbers(&name).expect("rates");
        assert_bits(&name, &values, &csv.cells(csv_column, &rates), f64::NAN);
    }
    let variance = csv.cells("var_rad2_s2", &rates);
    for k in [0, 4, 8] {
        let name = format!("angular_velocity_covariance.{k}");
        assert_bits(&name, &imu.numbers(&name).expect("cov"), &variance, 0.0);
    }
    let no_orientation = imu.numbers("orientation_covariance.0").expect("cov");
    assert!(
        no_orientation.iter().all(|&c| c == -1.0),
        "ROS: no estimate"
    );

    let quaternion = ["qx", "qy", "qz", "qw"];
    let fix_columns: Vec<String> = ["x", "y", "z", "w"]
        .iter()
        .map(|c| format!("{fix_prefix}.{c}"))
        .collect();
    let fixes = source
        .table(Some("/attitude"), &fix_columns)
        .expect("/attitude");
    assert_eq!(fixes.rows(), 20, "a fix every 10 rows");
    for (name, csv_column) in fix_columns.iter().zip(quaternion) {
        let values = fixes.numbers(name).expect("quaternion");
        assert_bits(name, &values, &csv.cells(csv_column, &quaternion), f64::NAN);
    }
    let fix_stamps: Vec<Option<i128>> = csv
        .cells("t_s", &quaternion)
        .iter()
        .map(|t| Some(exact_ns(t)))
        .collect();
    let stamps = fixes.times_ns("header.stamp", TimeUnit::Seconds);
    assert_eq!(stamps.expect("fix stamps"), fix_stamps);
}

#[test]
fn a_rosbags_bag_reads_as_the_csv_it_was_written_from() {
    assert_bag_is_csv(&fixture_bag(), &Csv::read(&fixture_csv()), "quaternion");
}

/// Runs `python args…`, insisting that it succeeds.
fn run_python(python: &Path, args: &[&std::ffi::OsStr]) {
    let output = Command::new(python)
        .args(args)
        .output()
        .expect("run python");
    assert!(
        output.status.success(),
        "{} {args:?}: {}",
        python.display(),
        String::from_utf8_lossy(&output.stderr)
    );
}

/// tools/write_ros2_bag.py on the fixture CSV into `bag`, with `extra` options.
fn write_bag(python: &Path, bag: &Path, extra: &[&str]) {
    let script = root().join("tools/write_ros2_bag.py");
    let csv = fixture_csv();
    let mut args: Vec<&std::ffi::OsStr> =
        vec![script.as_os_str(), csv.as_os_str(), bag.as_os_str()];
    let options = [
        "--time",
        "t_s",
        "--rates",
        "wx_rad_s",
        "wy_rad_s",
        "wz_rad_s",
        "--rate-variance",
        "var_rad2_s2",
        "--fix",
        "qx",
        "qy",
        "qz",
        "qw",
    ];
    args.extend(options.iter().chain(extra).map(std::ffi::OsStr::new));
    run_python(python, &args);
}

#[test]
#[ignore = "acceptance: needs rosbags (tools/.venv or GYROSTAR_PYTHON); a few seconds"]
fn the_script_writes_bags_that_read_as_the_csv_in_both_byte_orders_and_from_db3() {
    let python = crate::import_foreign::python();
    let dir = temp_dir();
    let csv = Csv::read(&fixture_csv());

    let le = dir.path().join("le");
    write_bag(&python, &le, &[]);
    assert_bag_is_csv(&le, &csv, "quaternion");

    // An odd-length frame name pads the fields after it; PoseStamped nests the fix.
    let be = dir.path().join("be");
    let options = [
        "--big-endian",
        "--fix-type",
        "pose",
        "--frame-id",
        "gyro_box_",
    ];
    write_bag(&python, &be, &options);
    assert_bag_is_csv(&be, &csv, "pose.orientation");

    // A sqlite3 bag converted as docs/import-ros2.md says.
    let db3 = dir.path().join("db3");
    write_bag(&python, &db3, &["--storage", "sqlite3"]);
    let converted = dir.path().join("converted");
    let convert = ["-m", "rosbags.convert", "--src"].map(std::ffi::OsStr::new);
    let mut args: Vec<&std::ffi::OsStr> = convert.to_vec();
    args.extend([db3.as_os_str(), "--dst".as_ref(), converted.as_os_str()]);
    args.extend(["--dst-storage", "mcap"].map(std::ffi::OsStr::new));
    run_python(&python, &args);
    assert_bag_is_csv(&converted, &csv, "quaternion");
}

fn import_error(result: gyrostar::Result<impl Sized>) -> (String, String) {
    match result {
        Err(Error::Import { origin, reason }) => (origin, reason),
        Err(other) => panic!("not an import error: {other}"),
        Ok(_) => panic!("no error"),
    }
}

#[test]
fn a_missing_topic_or_none_names_the_bags_topics_and_types() {
    let mut source = Ros2Source::open(&fixture_bag()).expect("open");
    let listed = "/attitude (geometry_msgs/msg/QuaternionStamped, 20 messages), /imu (sensor_msgs/msg/Imu, 200 messages)";
    assert_eq!(ros2::describe_topics(source.topics()), listed);
    let (origin, reason) = import_error(source.table(Some("/gyro"), &[]));
    assert!(origin.ends_with("imu-200hz.mcap"), "{origin}");
    assert!(
        reason.contains("no topic /gyro") && reason.contains(listed),
        "{reason}"
    );
    let (_, reason) = import_error(source.table(None, &[]));
    assert!(
        reason.contains("needs \"topic\"") && reason.contains(listed),
        "{reason}"
    );
    assert!(
        source.describe().starts_with("ros2 "),
        "{}",
        source.describe()
    );
}

#[test]
fn a_missing_column_lists_the_topics_columns() {
    let mut source = Ros2Source::open(&fixture_bag()).expect("open");
    let (origin, reason) = import_error(source.table(Some("/imu"), &strings(&["gyro.x"])));
    assert!(origin.contains("topic /imu"), "{origin}");
    for listed in [
        "`gyro.x`",
        "log_time",
        "header.stamp",
        "angular_velocity.z",
        "linear_acceleration_covariance.8",
    ] {
        assert!(reason.contains(listed), "{listed} in {reason}");
    }
    let table = source.table(Some("/imu"), &strings(&["angular_velocity.x"]));
    let table = table.expect("table");
    assert!(
        import_error(table.numbers("wx"))
            .1
            .contains("angular_velocity.x")
    );
    // A column the type has but the stream did not ask for.
    let (_, reason) = import_error(table.numbers("angular_velocity.y"));
    assert!(reason.contains("not read"), "{reason}");
    // A time column in another unit than its own is refused, not scaled.
    let (_, reason) = import_error(table.times_ns("header.stamp", TimeUnit::Nanoseconds));
    assert!(reason.contains("in s, not ns"), "{reason}");
}

#[test]
fn a_foreign_nav2_bag_reads_its_odometry_and_names_its_unsupported_types() {
    let path = nav2_bag();
    let topics = ros2::bag_topics(&path).expect("nav2 topics");
    let listed = ros2::describe_topics(&topics);
    assert_eq!(
        listed,
        "/amcl_pose (geometry_msgs/msg/PoseWithCovarianceStamped, 135 messages), \
         /odom (nav_msgs/msg/Odometry, 2639 messages), \
         /tf (tf2_msgs/msg/TFMessage, 5422 messages), \
         /tf_static (tf2_msgs/msg/TFMessage, 1 messages)"
    );
    let mut source = Ros2Source::open(&path).expect("open nav2");
    let (origin, reason) = import_error(source.table(Some("/tf"), &[]));
    assert!(origin.ends_with("topic /tf"), "{origin}");
    assert!(
        reason.contains("`tf2_msgs/msg/TFMessage` is not supported")
            && reason.contains("sensor_msgs/msg/Imu")
            && reason.contains("nav_msgs/msg/Odometry"),
        "{reason}"
    );

    let odom = source.table(Some("/odom"), &[]).expect("/odom");
    assert_eq!(odom.rows(), 2639);
    // The values rosbags' own CDR decoder gives for the first and last message.
    let x = odom.numbers("pose.pose.position.x").expect("x");
    assert_eq!(x[0].to_bits(), (-2.8019166340612314f64).to_bits());
    assert_eq!(x[2638].to_bits(), 0.21005680059713844f64.to_bits());
    let qw = odom.numbers("pose.pose.orientation.w").expect("w");
    assert_eq!(qw[0].to_bits(), (-0.9964172353140746f64).to_bits());
    let stamp = odom
        .times_ns("header.stamp", TimeUnit::Seconds)
        .expect("stamp");
    assert_eq!(stamp[0], Some(928_800_000_000));
    assert_eq!(stamp[2638], Some(1_025_496_000_000));
    let log = odom
        .times_ns("log_time", TimeUnit::Nanoseconds)
        .expect("log");
    assert_eq!(log[0], Some(1_778_234_353_382_747_000));
    assert!(log.windows(2).all(|w| w[0] <= w[1]), "log-time order");
    // Every pose's quaternion is a unit one: the text field between header and pose
    // (child_frame_id) and the padding after it were read right in every message.
    let q: Vec<Vec<f64>> = ["x", "y", "z", "w"]
        .iter()
        .map(|c| {
            odom.numbers(&format!("pose.pose.orientation.{c}"))
                .expect("q")
        })
        .collect();
    for k in 0..odom.rows() {
        let norm = q.iter().map(|c| c[k] * c[k]).sum::<f64>().sqrt();
        assert!((norm - 1.0).abs() < 1e-9, "row {k}: |q| = {norm}");
    }
    let wz = odom.numbers("twist.twist.angular.z").expect("yaw rate");
    assert!(
        wz.iter().all(|w| w.abs() < 5.0),
        "a turtlebot turns below 5 rad/s"
    );
    assert!(wz.iter().any(|&w| w != 0.0), "and turns");
}
