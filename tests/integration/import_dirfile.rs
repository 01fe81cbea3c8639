//! `import dirfile` (cargo feature `dirfile`): dirfiles written by GetData itself
//! (`tools/write_dirfile.py`, Debian's `/usr/bin/python3` with pygetdata) from a CSV are
//! read back by `DirfileSource` with exactly the CSV's values, and what is not a readable
//! stream is an error naming the dirfile and the field.

use std::path::{Path, PathBuf};
use std::process::Command;

use gyrostar::error::Error;
use gyrostar::import::dirfile::DirfileSource;
use gyrostar::import::{Source, TimeUnit, open_dirfile};

use crate::common::temp_dir;

/// Debian's python, which has pygetdata (the project's own python does not).
const PYTHON: &str = "/usr/bin/python3";

/// Fails (never skips) when pygetdata is missing: CI installs it.
fn require_pygetdata() {
    let found = Command::new(PYTHON)
        .args(["-c", "import pygetdata"])
        .output()
        .is_ok_and(|out| out.status.success());
    assert!(
        found,
        "{PYTHON} cannot `import pygetdata`: install python3-pygetdata \
         (Debian: apt-get install python3-pygetdata), which the dirfile tests need"
    );
}

/// Writes `csv_text` to `dir/name.csv` and, with tools/write_dirfile.py, its columns into
/// the dirfile `dir/dirfile` (`args`: `--field`, `--spf`, `--append`).
fn write_dirfile(dir: &Path, name: &str, csv_text: &str, args: &[&str]) -> PathBuf {
    require_pygetdata();
    let csv = dir.join(format!("{name}.csv"));
    std::fs::write(&csv, csv_text).expect("write the CSV");
    let out = dir.join("dirfile");
    let tool = Path::new(env!("CARGO_MANIFEST_DIR")).join("tools/write_dirfile.py");
    let run = Command::new(PYTHON)
        .arg(&tool)
        .arg(&csv)
        .arg(&out)
        .args(args)
        .output()
        .expect("run tools/write_dirfile.py");
    assert!(
        run.status.success(),
        "write_dirfile.py failed: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    out
}

/// A 100.16 Hz gyro stream, 40 rows = 10 frames at 4 samples per frame: an `INT64` time
/// in ns beyond 2⁵³ (which `f64` would not hold), `FLOAT64` rates with empty cells
/// (NaN) and awkward values (subnormal, the largest `f64`, −0, more digits than `f64`
/// holds), a `FLOAT32` field and a `UINT64` counter beyond `i64::MAX`.
fn fast_csv() -> String {
    const AWKWARD: [&str; 8] = [
        "0.1",
        "-0.0",
        "5e-324",
        "1.7976931348623157e308",
        "",
        "2.2250738585072014e-308",
        "123456789.123456789123456789",
        "-1e-300",
    ];
    let mut text = String::from("t_ns,wx_rad_s,wy_rad_s,wz_rad_s,count\n");
    for i in 0..40_u64 {
        let t_ns = 1_703_000_000_123_456_789 + i * 9_984_026;
        let wx = AWKWARD[i as usize % AWKWARD.len()].to_string();
        let wy = if i % 7 == 3 {
            String::new()
        } else {
            format!("{}", (i as f64 * 0.37).sin() * 1.3e-3)
        };
        let wz = format!("{:e}", (i as f64 * 0.11).cos() / 3.0);
        let count = 18_000_000_000_000_000_000_u64 + i;
        text.push_str(&format!("{t_ns},{wx},{wy},{wz},{count}\n"));
    }
    text
}

/// A star-camera stream of the same 10 frames at 1 sample per frame: an `INT64` time in
/// µs, a `FLOAT64` time in seconds and a `FLOAT64` angle.
fn slow_csv() -> String {
    let mut text = String::from("t_us,t_s,ra_deg\n");
    for i in 0..10_u64 {
        let t_us = 1_703_000_000_123_457 + i * 39_936;
        let t_s = format!("{}", 1_703_000_000.25 + i as f64 * 0.039936);
        text.push_str(&format!("{t_us},{t_s},{}\n", 83.633 + i as f64 * 1e-5));
    }
    text
}

/// The dirfile of both streams, written by GetData.
fn two_rate_dirfile(dir: &Path) -> PathBuf {
    write_dirfile(
        dir,
        "fast",
        &fast_csv(),
        &[
            "--spf=4",
            "--field=t_ns:INT64",
            "--field=wx_rad_s:FLOAT64",
            "--field=wy_rad_s:FLOAT64",
            "--field=wz_rad_s:FLOAT32",
            "--field=count:UINT64",
        ],
    );
    write_dirfile(
        dir,
        "slow",
        &slow_csv(),
        &[
            "--spf=1",
            "--append",
            "--field=t_us:INT64",
            "--field=t_s:FLOAT64",
            "--field=ra_deg:FLOAT64",
        ],
    )
}

/// The CSV's column `j` as text, one cell per row.
fn csv_column(csv: &str, j: usize) -> Vec<String> {
    csv.lines()
        .skip(1)
        .map(|line| line.split(',').nth(j).expect("cell").to_string())
        .collect()
}

/// A cell as Rust parses it, `NaN` when empty.
fn cell_f64(text: &str) -> f64 {
    if text.is_empty() {
        f64::NAN
    } else {
        text.parse().expect("a number")
    }
}

/// Bit-for-bit equal, or both NaN.
fn assert_same_f64(got: &[f64], want: &[f64], what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        let same = g.to_bits() == w.to_bits() || (g.is_nan() && w.is_nan());
        assert!(
            same,
            "{what}[{i}]: read {g:e} ({:#x}), wrote {w:e}",
            g.to_bits()
        );
    }
}

fn strings(names: &[&str]) -> Vec<String> {
    names.iter().map(|s| s.to_string()).collect()
}

/// The origin and reason of an import error.
fn import_error<T>(result: gyrostar::error::Result<T>) -> (String, String) {
    match result {
        Err(Error::Import { origin, reason }) => (origin, reason),
        Err(other) => panic!("not an import error: {other}"),
        Ok(_) => panic!("no error"),
    }
}

#[test]
fn fast_stream_reads_exactly_what_getdata_wrote() {
    let dir = temp_dir();
    let path = two_rate_dirfile(dir.path());
    let mut source = DirfileSource::open(&path).expect("open");
    assert_eq!(source.dirfile().nframes().expect("nframes"), 10);
    assert_eq!(source.dirfile().spf("t_ns").expect("spf"), 4);
    let columns = strings(&["t_ns", "wx_rad_s", "wy_rad_s", "wz_rad_s", "count"]);
    let table = source.table(None, &columns).expect("table");
    assert_eq!(table.rows(), 40);
    assert_eq!(table.columns(), columns);

    let csv = fast_csv();
    for (j, name) in ["wx_rad_s", "wy_rad_s"].iter().enumerate() {
        let want: Vec<f64> = csv_column(&csv, j + 1)
            .iter()
            .map(|t| cell_f64(t))
            .collect();
        assert_same_f64(&table.numbers(name).expect("numbers"), &want, name);
    }
    // FLOAT32: the CSV's value rounded to f32 (as write_dirfile.py does), widened exactly.
    let want: Vec<f64> = csv_column(&csv, 3)
        .iter()
        .map(|t| cell_f64(t) as f32 as f64)
        .collect();
    assert_same_f64(&table.numbers("wz_rad_s").expect("wz"), &want, "wz_rad_s");

    // INT64 nanoseconds and a UINT64 beyond i64::MAX: exact, through no f64.
    let want: Vec<Option<i128>> = csv_column(&csv, 0)
        .iter()
        .map(|t| Some(t.parse().expect("t_ns")))
        .collect();
    let t_ns = table.times_ns("t_ns", TimeUnit::Nanoseconds).expect("t_ns");
    assert_eq!(t_ns, want);
    assert!(t_ns[1].expect("t") - t_ns[0].expect("t") == 9_984_026);
    let want: Vec<Option<i128>> = csv_column(&csv, 4)
        .iter()
        .map(|t| Some(t.parse::<i128>().expect("count") * 1_000))
        .collect();
    assert_eq!(
        table
            .times_ns("count", TimeUnit::Microseconds)
            .expect("count"),
        want
    );
}

#[test]
fn slow_stream_at_its_own_samples_per_frame() {
    let dir = temp_dir();
    let path = two_rate_dirfile(dir.path());
    let mut source = open_dirfile(&path).expect("open");
    let table = source
        .table(None, &strings(&["t_us", "t_s", "ra_deg", "t_us"]))
        .expect("table");
    assert_eq!(table.rows(), 10);
    assert_eq!(table.columns(), strings(&["t_us", "t_s", "ra_deg"]));
    let csv = slow_csv();

    let want: Vec<Option<i128>> = csv_column(&csv, 0)
        .iter()
        .map(|t| Some(t.parse::<i128>().expect("t_us") * 1_000))
        .collect();
    assert_eq!(
        table
            .times_ns("t_us", TimeUnit::Microseconds)
            .expect("t_us"),
        want
    );
    // A FLOAT64 time goes through f64, as the trait's default does.
    let want: Vec<Option<i128>> = csv_column(&csv, 1)
        .iter()
        .map(|t| Some((cell_f64(t) * 1e9).round() as i128))
        .collect();
    assert_eq!(table.times_ns("t_s", TimeUnit::Seconds).expect("t_s"), want);
    let want: Vec<f64> = csv_column(&csv, 2).iter().map(|t| cell_f64(t)).collect();
    assert_same_f64(&table.numbers("ra_deg").expect("ra"), &want, "ra_deg");

    let (origin, reason) = import_error(table.numbers("t_ns"));
    assert!(origin.ends_with("field t_ns"), "{origin}");
    assert!(reason.contains("t_us, t_s, ra_deg"), "{reason}");
}

#[test]
fn missing_field_is_named_with_the_dirfile_s_fields() {
    let dir = temp_dir();
    let path = two_rate_dirfile(dir.path());
    let mut source = DirfileSource::open(&path).expect("open");
    let (origin, reason) = import_error(source.table(None, &strings(&["t_ns", "wq_rad_s"])));
    assert!(origin.contains(&path.display().to_string()), "{origin}");
    assert!(origin.ends_with("field wq_rad_s"), "{origin}");
    for field in ["t_ns", "wx_rad_s", "count", "t_us", "ra_deg"] {
        assert!(reason.contains(field), "{field} not listed: {reason}");
    }
}

#[test]
fn stream_mixing_two_spf_is_refused_with_each_count() {
    let dir = temp_dir();
    let path = two_rate_dirfile(dir.path());
    let mut source = DirfileSource::open(&path).expect("open");
    let (origin, reason) = import_error(source.table(None, &strings(&["t_ns", "ra_deg"])));
    assert!(origin.contains(&path.display().to_string()), "{origin}");
    assert!(reason.contains("`t_ns` 40 (spf 4)"), "{reason}");
    assert!(reason.contains("`ra_deg` 10 (spf 1)"), "{reason}");
    assert!(reason.contains("different streams"), "{reason}");
}

#[test]
fn a_stream_locator_is_refused() {
    let dir = temp_dir();
    let path = two_rate_dirfile(dir.path());
    let mut source = DirfileSource::open(&path).expect("open");
    let (_, reason) = import_error(source.table(Some("gyro.csv"), &strings(&["t_ns"])));
    assert!(reason.contains("gyro.csv"), "{reason}");
}

#[test]
fn what_is_not_a_dirfile_is_an_error_naming_it() {
    let dir = temp_dir();
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).expect("mkdir");
    let missing = dir.path().join("missing");
    let damaged = dir.path().join("damaged");
    std::fs::create_dir(&damaged).expect("mkdir");
    std::fs::write(
        damaged.join("format"),
        "t RAW FLOAT64\nthis is \"not a format line\n",
    )
    .expect("format");
    for path in [&empty, &missing, &damaged] {
        let (origin, reason) = import_error(DirfileSource::open(path));
        assert_eq!(origin, format!("dirfile {}", path.display()));
        assert!(reason.starts_with("GetData: "), "{reason}");
        let (origin, _) = import_error(open_dirfile(path));
        assert_eq!(origin, format!("dirfile {}", path.display()));
    }
}

#[test]
fn fields_an_import_cannot_read_are_named() {
    let dir = temp_dir();
    let path = dir.path().join("odd");
    std::fs::create_dir(&path).expect("mkdir");
    // (libgetdata 0.11.0 as Debian ships it refuses to open any format file holding a
    // non-RAW entry, CONST or LINCOM alike, with "Invalid dirfile": so no scalar here.)
    let format = "t RAW FLOAT64 1\nc RAW COMPLEX128 1\nlost RAW FLOAT64 1\n/REFERENCE t\n";
    std::fs::write(path.join("format"), format).expect("format");
    std::fs::write(path.join("t"), [0_u8; 16]).expect("t");
    std::fs::write(path.join("c"), [0_u8; 32]).expect("c");
    let mut source = DirfileSource::open(&path).expect("open");
    assert_eq!(source.table(None, &strings(&["t"])).expect("t").rows(), 2);
    for (field, says) in [("c", "complex"), ("lost", "GetData: ")] {
        let (origin, reason) = import_error(source.table(None, &strings(&["t", field])));
        assert!(origin.ends_with(&format!("field {field}")), "{origin}");
        assert!(reason.contains(says), "{field}: {reason}");
    }
    let (origin, _) = import_error(source.table(None, &strings(&["t\0x"])));
    assert!(origin.ends_with("field t\0x"), "{origin}");
}
