//! `gyrostar export`: a log's JSON channels as Parquet, CSV and NDJSON tables.
//!
//! Default tier: the tables against the log's own messages, decoded here with
//! `serde_json` and flattened by this file's own walk (not the exporter's), for CSV (read
//! with the `csv` crate) and NDJSON; the span, topic filter and the refusals. Acceptance
//! tier (`#[ignore]`, the Python of `tools/.venv`): Parquet read by `pyarrow`, CSV by
//! `pandas` and NDJSON by `json`, each equal to what the Python `mcap` reader decodes
//! (`tools/check_export.py`), on a simulated flight; and a changed cell is caught.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

use crate::common::{RawLog, gyrostar, read_raw, run_ok, temp_dir, write_raw};
use crate::import_foreign::python;

fn s(path: &Path) -> &str {
    path.to_str().expect("utf-8 path")
}

/// A 60 s full-noise flight (every catalogue channel, coarse sensors with nulls).
fn flight(dir: &Path) -> PathBuf {
    let path = dir.join("flight.mcap");
    run_ok(&[
        "simulate",
        "--preset",
        "full-noise",
        "--duration",
        "60",
        "--seed",
        "3",
        // Every truth channel at every sample: the most messages of the most shapes.
        "--full-truth",
        "-o",
        s(&path),
    ]);
    path
}

/// The leaves of `value` by dotted path, in document order: this test's own flattening.
fn leaves(value: &Value, path: &str, out: &mut Vec<(String, Value)>) {
    let join = |key: &str| {
        if path.is_empty() {
            key.to_string()
        } else {
            format!("{path}.{key}")
        }
    };
    match value {
        Value::Object(map) => {
            for (k, v) in map {
                leaves(v, &join(k), out);
            }
        }
        Value::Array(items) => {
            for (i, v) in items.iter().enumerate() {
                leaves(v, &join(&i.to_string()), out);
            }
        }
        leaf => out.push((
            if path.is_empty() {
                "value".into()
            } else {
                path.into()
            },
            leaf.clone(),
        )),
    }
}

/// The export manifest.
fn manifest(dir: &Path) -> Value {
    let text = std::fs::read_to_string(dir.join("export.json")).expect("export.json");
    serde_json::from_str(&text).expect("manifest JSON")
}

/// The messages of `topic` in the log, in file order, with log times in `[start, end)`.
fn messages_of(raw: &RawLog, topic: &str, start: u64, end: u64) -> Vec<(u64, u64, u32, Value)> {
    raw.messages
        .iter()
        .filter(|m| m.topic == topic && (start..end).contains(&m.log_time))
        .map(|m| {
            (
                m.log_time,
                m.publish_time,
                m.sequence,
                serde_json::from_slice(&m.data).expect("message JSON"),
            )
        })
        .collect()
}

/// A cell of a CSV table as the JSON leaf it must equal: empty is null; numbers compare
/// as numbers (CSV has no types).
fn csv_cell_is(cell: &str, want: &Value) -> bool {
    match want {
        Value::Null => cell.is_empty(),
        Value::Bool(b) => cell == b.to_string(),
        Value::Number(n) => match (n.as_i64(), cell.parse::<i64>()) {
            (Some(i), Ok(c)) => i == c,
            _ => cell.parse::<f64>().ok() == n.as_f64(),
        },
        Value::String(text) => cell == text,
        _ => false,
    }
}

/// Checks every table of a CSV or NDJSON export of `log` against the log's messages.
fn check_tables(log: &Path, dir: &Path, format: &str) -> usize {
    let raw = read_raw(log, &|_| true);
    let manifest = manifest(dir);
    let start = manifest["start_ns"].as_u64().unwrap_or(0);
    let end = manifest["end_ns"].as_u64().unwrap_or(u64::MAX);
    let mut cells = 0;
    let tables = manifest["tables"].as_array().expect("tables");
    assert!(!tables.is_empty(), "no tables in {}", dir.display());
    for table in tables {
        let topic = table["topic"].as_str().expect("topic");
        let path = dir.join(table["file"].as_str().expect("file"));
        let want = messages_of(&raw, topic, start, end);
        assert_eq!(table["rows"].as_u64(), Some(want.len() as u64), "{topic}");
        let names: Vec<String> = ["log_time_ns", "publish_time_ns", "sequence"]
            .iter()
            .map(|s| s.to_string())
            .chain(
                table["columns"]
                    .as_array()
                    .expect("columns")
                    .iter()
                    .map(|c| c["name"].as_str().expect("name").to_string()),
            )
            .collect();
        let rows: Vec<Vec<Value>> = match format {
            "csv" => {
                let mut reader = csv::Reader::from_path(&path).expect("csv");
                let header: Vec<String> = reader
                    .headers()
                    .expect("header")
                    .iter()
                    .map(String::from)
                    .collect();
                assert_eq!(header, names, "{topic}");
                reader
                    .records()
                    .map(|r| {
                        r.expect("row")
                            .iter()
                            .map(|c| Value::String(c.to_string()))
                            .collect()
                    })
                    .collect()
            }
            _ => std::fs::read_to_string(&path)
                .expect("ndjson")
                .lines()
                .map(|line| {
                    let obj: serde_json::Map<String, Value> =
                        serde_json::from_str(line).expect("line");
                    let keys: Vec<&String> = obj.keys().collect();
                    let mut sorted = names.iter().collect::<Vec<_>>();
                    sorted.sort();
                    assert_eq!(keys, sorted, "{topic}");
                    names.iter().map(|n| obj[n].clone()).collect()
                })
                .collect(),
        };
        assert_eq!(rows.len(), want.len(), "{topic}: one row per message");
        for (row, (log_time, publish_time, sequence, message)) in rows.iter().zip(&want) {
            let times = [*log_time, *publish_time, u64::from(*sequence)];
            for (cell, t) in row.iter().zip(times) {
                let ok = match cell {
                    Value::String(c) => c.parse::<u64>().ok() == Some(t),
                    other => other.as_u64() == Some(t),
                };
                assert!(ok, "{topic} at {log_time}: time column {cell} != {t}");
            }
            let mut flat = Vec::new();
            leaves(message, "", &mut flat);
            let flat: BTreeMap<String, Value> = flat.into_iter().collect();
            for (name, cell) in names[3..].iter().zip(&row[3..]) {
                let want = flat.get(name).unwrap_or(&Value::Null);
                let ok = match cell {
                    Value::String(c) if format == "csv" => csv_cell_is(c, want),
                    other => {
                        other == want || other.as_f64().is_some_and(|x| Some(x) == want.as_f64())
                    }
                };
                assert!(ok, "{topic} at {log_time}: column {name}: {cell} != {want}");
                cells += 1;
            }
            assert!(
                flat.keys().all(|k| names.contains(k)),
                "{topic} at {log_time}: a leaf without a column"
            );
        }
    }
    cells
}

#[test]
fn csv_and_ndjson_tables_hold_every_message_of_every_json_channel() {
    let dir = temp_dir();
    let log = flight(dir.path());
    for format in ["csv", "ndjson"] {
        let out = dir.path().join(format);
        let stdout = run_ok(&["export", s(&log), "--format", format, "-o", s(&out)]).stdout;
        let text = String::from_utf8_lossy(&stdout);
        assert!(text.contains("/gyro/A"), "{text}");
        let cells = check_tables(&log, &out, format);
        assert!(cells > 100_000, "{format}: only {cells} cells checked");
        assert!(!Path::new(&format!("{}.partial", out.display())).exists());
    }
}

#[test]
fn the_span_and_topics_keep_only_what_is_asked_in_seconds_or_rfc3339() {
    let dir = temp_dir();
    let log = flight(dir.path());
    let by_seconds = dir.path().join("seconds");
    run_ok(&[
        "export",
        s(&log),
        "--format",
        "ndjson",
        "--topics",
        "/gyro/A",
        "/coarse/sun_sensor",
        "--start",
        "10",
        "--end",
        "20.5",
        "-o",
        s(&by_seconds),
    ]);
    let manifest = manifest(&by_seconds);
    let topics: Vec<&str> = manifest["tables"]
        .as_array()
        .expect("tables")
        .iter()
        .map(|t| t["topic"].as_str().expect("topic"))
        .collect();
    assert_eq!(topics.len(), 2, "{topics:?}");
    assert!(topics.contains(&"/gyro/A") && topics.contains(&"/coarse/sun_sensor"));
    check_tables(&log, &by_seconds, "ndjson");
    // The flight starts at 2012-12-29T18:00:00Z (the preset's start).
    let by_time = dir.path().join("rfc3339");
    run_ok(&[
        "export",
        s(&log),
        "--format",
        "ndjson",
        "--topics",
        "/gyro/A",
        "--topics",
        "/coarse/sun_sensor",
        "--start",
        "2012-12-29T19:00:10+01:00",
        "--end",
        "2012-12-29T18:00:20.5Z",
        "-o",
        s(&by_time),
    ]);
    // 10.5 s of the gyro at 100.16 Hz and the sun sensor at 5 Hz.
    for (file, rows_in_span) in [
        ("gyro.A.ndjson", 1045..=1058),
        ("coarse.sun_sensor.ndjson", 51..=54),
    ] {
        let a = std::fs::read(by_seconds.join(file)).expect("seconds");
        let b = std::fs::read(by_time.join(file)).expect("rfc3339");
        assert_eq!(a, b, "{file}: the same span by seconds and by RFC 3339");
        let rows = a.iter().filter(|&&c| c == b'\n').count();
        assert!(
            rows_in_span.contains(&rows),
            "{file}: {rows} rows in 10.5 s"
        );
    }
}

#[test]
fn export_refuses_what_it_cannot_do_and_leaves_nothing_behind() {
    let dir = temp_dir();
    let log = flight(dir.path());
    let out = dir.path().join("out");
    let fails = |args: &[&str], says: &[&str]| {
        let output = gyrostar(args);
        let err = String::from_utf8_lossy(&output.stderr).to_string();
        assert!(!output.status.success(), "{args:?} succeeded");
        for s in says {
            assert!(err.contains(s), "{args:?}: `{s}` not in: {err}");
        }
        assert!(!out.exists(), "{args:?}: an output was left");
        assert!(!dir.path().join("out.partial").exists());
    };
    fails(
        &["export", s(&log), "--topics", "/no/such", "-o", s(&out)],
        &["/no/such", "/gyro/A"],
    );
    fails(
        &["export", s(&log), "--format", "xlsx", "-o", s(&out)],
        &["xlsx", "parquet, csv or ndjson"],
    );
    fails(
        &[
            "export",
            s(&log),
            "--start",
            "30",
            "--end",
            "20",
            "-o",
            s(&out),
        ],
        &["--end", "empty"],
    );
    fails(
        &["export", s(&log), "--start", "tomorrow", "-o", s(&out)],
        &["tomorrow", "RFC 3339"],
    );
    // A message that is not JSON: named by topic and time; no output.
    let mut raw = read_raw(&log, &|_| true);
    let victim = raw
        .messages
        .iter_mut()
        .filter(|m| m.topic == "/gyro/B")
        .nth(100)
        .expect("a message");
    victim.data = b"{\"rate_rad_s\": [1, 2,".to_vec();
    let t = victim.log_time;
    let broken = dir.path().join("broken.mcap");
    write_raw(&raw, &broken);
    fails(
        &["export", s(&broken), "-o", s(&out)],
        &[
            "/gyro/B",
            "not JSON",
            &gyrostar::model::time::Timestamp::from_nanos(t).to_string(),
        ],
    );
    // A field named as a time column.
    let mut raw = read_raw(&log, &|t| t == "/gps");
    raw.messages[3].data = br#"{"lat_deg":1.0,"sequence":4}"#.to_vec();
    let clash = dir.path().join("clash.mcap");
    write_raw(&raw, &clash);
    fails(
        &["export", s(&clash), "-o", s(&out)],
        &["/gps", "`sequence`", "time column"],
    );
    // An output that exists is never merged into.
    std::fs::create_dir(&out).expect("mkdir");
    let output = gyrostar(&["export", s(&log), "-o", s(&out)]);
    assert!(!output.status.success());
    assert!(String::from_utf8_lossy(&output.stderr).contains("must not exist"));
    assert_eq!(std::fs::read_dir(&out).expect("dir").count(), 0);
}

#[test]
fn a_foreign_log_of_ros1_messages_exports_nothing_and_says_why() {
    let dir = temp_dir();
    let log = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/realdata/foreign-mcap/compressed.mcap");
    let out = dir.path().join("out");
    let stdout = run_ok(&[
        "export",
        s(&log),
        "--format",
        "csv",
        "-o",
        s(&out),
        "--json",
    ])
    .stdout;
    let summary: Value = serde_json::from_slice(&stdout).expect("json");
    assert_eq!(summary["tables"].as_array().map(Vec::len), Some(0));
    let skipped = summary["skipped"].as_array().expect("skipped");
    assert!(
        skipped.iter().any(|k| k["topic"] == "/diagnostics"
            && k["reason"].as_str().is_some_and(|r| r.contains("ros1"))),
        "{skipped:?}"
    );
    // Asked for by name, a non-JSON channel is an error.
    let output = gyrostar(&[
        "export",
        s(&log),
        "--topics",
        "/tf",
        "-o",
        s(&dir.path().join("tf")),
    ]);
    assert!(!output.status.success());
    let err = String::from_utf8_lossy(&output.stderr);
    assert!(err.contains("/tf") && err.contains("ros1"), "{err}");
}

/// Runs `tools/check_export.py LOG DIR`, returning whether it passed and its output.
fn check_with_python(log: &Path, dir: &Path) -> (bool, String) {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tools/check_export.py");
    let output = Command::new(python())
        .arg(script)
        .arg(log)
        .arg(dir)
        .output()
        .expect("run python");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
    (output.status.success(), text)
}

#[test]
#[ignore = "acceptance: needs pyarrow, pandas and the Python mcap package (tools/.venv); a 3 min flight, ~60 s (the checker compares every cell in Python)"]
fn parquet_csv_and_ndjson_read_by_pyarrow_pandas_and_json_equal_the_python_mcap_reader() {
    let dir = temp_dir();
    let log = dir.path().join("flight.mcap");
    run_ok(&[
        "simulate",
        "--preset",
        "full-noise",
        "--duration",
        "180",
        "--seed",
        "5",
        "-o",
        s(&log),
    ]);
    for format in ["parquet", "csv", "ndjson"] {
        let out = dir.path().join(format);
        run_ok(&["export", s(&log), "--format", format, "-o", s(&out)]);
        let (ok, text) = check_with_python(&log, &out);
        assert!(ok, "{format}: {text}");
        let report: Value = serde_json::from_str(&text).expect("report");
        let gyro = &report["tables"]["/gyro/A"];
        assert_eq!(gyro["mismatches"], 0, "{text}");
        assert!(gyro["rows"].as_u64().is_some_and(|n| n > 18_000), "{text}");
        println!(
            "{format}: {}",
            report["tables"].as_object().map_or(0, |t| t.len())
        );
    }
    // The checker can fail: one changed cell of the CSV is found.
    let csv = dir.path().join("csv/gyro.A.csv");
    let text = std::fs::read_to_string(&csv).expect("csv");
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let mut fields: Vec<String> = lines[500].split(',').map(String::from).collect();
    fields[3] = "0.125".into();
    lines[500] = fields.join(",");
    std::fs::write(&csv, lines.join("\n") + "\n").expect("write");
    let (ok, text) = check_with_python(&log, &dir.path().join("csv"));
    assert!(!ok && text.contains("rate_rad_s.0"), "{text}");
}
