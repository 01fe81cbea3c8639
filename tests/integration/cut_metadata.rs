//! `gyrostar cut` and `gyrostar metadata`: copies of a log that keep what they are not
//! asked to change. Every check reads the files back with the `mcap` crate (the
//! message bytes, the metadata records and attachments as top-level records, the
//! summary's channels), not with gyrostar's reader. The fixture is written with the
//! `mcap` crate too, as another team's tool would: schemas and a schema-less channel,
//! channel metadata, a channel without messages, metadata records and attachments
//! among the messages, a profile of its own.
//!
//! Acceptance tier (`#[ignore]`): the Python `mcap` package (tools/.venv, or
//! `GYROSTAR_PYTHON`) reads a record `metadata set` wrote, and a cut's records.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use gyrostar::model::time::Timestamp;

use crate::common::{gyrostar, run_ok, temp_dir};
use crate::import_foreign::python;

/// The fixture's first message: 2012-12-29T03:00:00.25Z.
fn t0_ns() -> u64 {
    Timestamp::parse_utc("2012-12-29T03:00:00.25Z")
        .expect("utc")
        .as_nanos()
}

/// `/a` runs at 10 Hz for this many messages (100 s).
const A_MESSAGES: u64 = 1000;

fn s(path: &Path) -> &str {
    path.to_str().expect("utf-8 path")
}

fn metadata_of(pairs: &[(&str, &str)]) -> BTreeMap<String, String> {
    pairs
        .iter()
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect()
}

/// Writes the fixture (see the module docs) to `dir/foreign.mcap`.
fn foreign_fixture(dir: &Path) -> PathBuf {
    let path = dir.join("foreign.mcap");
    let file = std::io::BufWriter::new(std::fs::File::create(&path).expect("create"));
    let mut w = mcap::WriteOptions::new()
        .profile("x-test")
        .library("another team's recorder")
        .chunk_size(Some(4096))
        .compression(Some(mcap::Compression::Zstd))
        .create(file)
        .expect("writer");
    let json = w
        .add_schema("counter", "jsonschema", br#"{"type":"object"}"#)
        .expect("schema");
    let other = w
        .add_schema("slow", "jsonschema", br#"{"type":"object","title":"slow"}"#)
        .expect("schema");
    let channel_metadata = metadata_of(&[("frame", "box"), ("rate_hz", "10")]);
    let a = w
        .add_channel(json, "/a", "json", &channel_metadata)
        .expect("a");
    let b = w
        .add_channel(other, "/b", "json", &BTreeMap::new())
        .expect("b");
    w.add_channel(other, "/c", "json", &BTreeMap::new())
        .expect("c");
    let raw = w
        .add_channel(0, "/raw", "octets", &BTreeMap::new())
        .expect("raw");
    let metadata = |w: &mut mcap::Writer<_>, name: &str, pairs: &[(&str, &str)]| {
        w.write_metadata(&mcap::records::Metadata {
            name: name.into(),
            metadata: metadata_of(pairs),
        })
        .expect("metadata")
    };
    let attach = |w: &mut mcap::Writer<_>, name: &str, media: &str, at: u64, data: Vec<u8>| {
        w.attach(&mcap::Attachment {
            log_time: at,
            create_time: at + 12_345,
            name: name.into(),
            media_type: media.into(),
            data: data.into(),
        })
        .expect("attach")
    };
    metadata(&mut w, "site", &[("place", "Kiruna")]);
    let t0 = t0_ns();
    let message = |w: &mut mcap::Writer<_>, channel_id: u16, seq: u32, t: u64, data: &[u8]| {
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: seq,
            log_time: t,
            publish_time: t + 7_000_000,
        };
        w.write_to_known_channel(&header, data).expect("message")
    };
    for k in 0..A_MESSAGES {
        let t = t0 + k * 100_000_000;
        message(&mut w, a, k as u32, t, format!("{{\"k\":{k}}}").as_bytes());
        if k % 10 == 3 {
            message(
                &mut w,
                b,
                (k / 10) as u32,
                t,
                format!("{{\"s\":{k}}}").as_bytes(),
            );
        }
        if k % 50 == 0 {
            message(&mut w, raw, 1000 + k as u32, t, &[k as u8, 0, 255]);
        }
        if k == 300 {
            metadata(&mut w, "notes", &[("a", "1"), ("b", "2")]);
            attach(
                &mut w,
                "calib.bin",
                "application/octet-stream",
                t,
                (0..=255).collect(),
            );
        }
        if k == 700 {
            metadata(&mut w, "notes", &[("b", "3")]);
        }
    }
    attach(
        &mut w,
        "readme.txt",
        "text/plain",
        t0,
        b"recorded by hand".to_vec(),
    );
    w.finish().expect("finish");
    path
}

/// A message as the `mcap` crate reads it.
#[derive(Clone, Debug, PartialEq)]
struct Message {
    topic: String,
    sequence: u32,
    log_time: u64,
    publish_time: u64,
    data: Vec<u8>,
}

fn messages(path: &Path) -> Vec<Message> {
    let bytes = std::fs::read(path).expect("read");
    mcap::MessageStream::new(&bytes)
        .expect("mcap")
        .map(|m| {
            let m = m.expect("message");
            Message {
                topic: m.channel.topic.clone(),
                sequence: m.sequence,
                log_time: m.log_time,
                publish_time: m.publish_time,
                data: m.data.into_owned(),
            }
        })
        .collect()
}

/// A metadata record or an attachment, every field, in file order.
#[derive(Clone, Debug, PartialEq)]
enum Side {
    Metadata(String, BTreeMap<String, String>),
    Attachment {
        name: String,
        media_type: String,
        log_time: u64,
        create_time: u64,
        data: Vec<u8>,
    },
}

/// The top-level records of `path` that are not messages' business: the header's
/// profile, and the metadata records and attachments in file order.
fn side_records(path: &Path) -> (String, Vec<Side>) {
    let bytes = std::fs::read(path).expect("read");
    let mut profile = String::new();
    let mut side = Vec::new();
    for record in mcap::read::LinearReader::new(&bytes).expect("mcap") {
        match record.expect("record") {
            mcap::records::Record::Header(h) => profile = h.profile,
            mcap::records::Record::Metadata(m) => side.push(Side::Metadata(m.name, m.metadata)),
            mcap::records::Record::Attachment { header, data, .. } => side.push(Side::Attachment {
                name: header.name,
                media_type: header.media_type,
                log_time: header.log_time,
                create_time: header.create_time,
                data: data.into_owned(),
            }),
            _ => {}
        }
    }
    (profile, side)
}

/// Every channel of the summary: id, topic, message encoding, metadata, and its schema's
/// id, name, encoding and data.
type ChannelRow = (
    u16,
    String,
    String,
    BTreeMap<String, String>,
    Option<(u16, String, String, Vec<u8>)>,
);

fn channels(path: &Path) -> Vec<ChannelRow> {
    let bytes = std::fs::read(path).expect("read");
    let summary = mcap::Summary::read(&bytes)
        .expect("summary")
        .expect("a summary");
    let mut rows: Vec<ChannelRow> = summary
        .channels
        .values()
        .map(|c| {
            (
                c.id,
                c.topic.clone(),
                c.message_encoding.clone(),
                c.metadata.clone(),
                c.schema
                    .as_ref()
                    .map(|s| (s.id, s.name.clone(), s.encoding.clone(), s.data.to_vec())),
            )
        })
        .collect();
    rows.sort_by_key(|r| r.0);
    rows
}

fn stderr(output: &std::process::Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

/// Runs `args`, insists it fails, and that `input` is as it was and no output (nor its
/// `.partial`) exists; returns the error text.
fn refused(args: &[&str], input: &Path, output: &Path) -> String {
    let before = std::fs::read(input).expect("read input");
    let result = gyrostar(args);
    assert!(
        !result.status.success(),
        "gyrostar {} succeeded",
        args.join(" ")
    );
    assert_eq!(
        std::fs::read(input).expect("read input"),
        before,
        "the input is unchanged"
    );
    if output != input {
        assert!(!output.exists(), "{} was written", output.display());
    }
    let partial = PathBuf::from(format!("{}.partial", output.display()));
    assert!(!partial.exists(), "{} is left over", partial.display());
    stderr(&result)
}

#[test]
fn a_cut_keeps_every_record_and_attachment_and_only_the_asked_topics_and_span() {
    let dir = temp_dir();
    let input = foreign_fixture(dir.path());
    let out = dir.path().join("cut.mcap");
    let result = run_ok(&[
        "cut",
        s(&input),
        "--topics",
        "/a",
        "/raw",
        "--start",
        "20",
        "--end",
        "50",
        "-o",
        s(&out),
        "--json",
    ]);
    let (start_ns, end_ns) = (t0_ns() + 20_000_000_000, t0_ns() + 50_000_000_000);
    let expected: Vec<Message> = messages(&input)
        .into_iter()
        .filter(|m| m.topic == "/a" || m.topic == "/raw")
        .filter(|m| (start_ns..end_ns).contains(&m.log_time))
        .collect();
    let got = messages(&out);
    assert_eq!(
        got, expected,
        "the span's messages, byte for byte, in file order"
    );
    // Neither trivially empty nor the whole input; both topics; the bounds half-open
    // (the fixture has an `/a` message exactly on each bound).
    let total = messages(&input).len();
    assert!(
        !got.is_empty() && got.len() < total,
        "{} of {total}",
        got.len()
    );
    assert!(got.iter().any(|m| m.topic == "/raw"));
    assert_eq!(got.first().map(|m| m.log_time), Some(start_ns));
    assert!(got.iter().all(|m| m.log_time < end_ns));
    // Every metadata record and attachment, every field, in the input's order, and the
    // input's profile.
    assert_eq!(side_records(&out), side_records(&input));
    assert_eq!(side_records(&out).1.len(), 5);
    // The kept topics' channels as the input declares them, ids and schemas included.
    let kept: Vec<ChannelRow> = channels(&input)
        .into_iter()
        .filter(|c| c.1 == "/a" || c.1 == "/raw")
        .collect();
    assert_eq!(channels(&out), kept);
    let summary: serde_json::Value =
        serde_json::from_slice(&result.stdout).expect("the summary is JSON");
    assert_eq!(summary["messages_kept"], expected.len());
    assert_eq!(summary["metadata_records"], 3);
    assert_eq!(summary["attachments"], 2);
}

#[test]
fn bounds_in_seconds_and_in_rfc3339_cut_the_same_messages() {
    let dir = temp_dir();
    let input = foreign_fixture(dir.path());
    let by_seconds = dir.path().join("seconds.mcap");
    let by_time = dir.path().join("time.mcap");
    run_ok(&[
        "cut",
        s(&input),
        "--start",
        "12.5",
        "--end",
        "61",
        "-o",
        s(&by_seconds),
    ]);
    // t0 is 03:00:00.25Z: 12.5 s later is 03:00:12.75Z, 61 s later 03:01:01.25Z (given
    // in another zone).
    run_ok(&[
        "cut",
        s(&input),
        "--start",
        "2012-12-29T03:00:12.75Z",
        "--end",
        "2012-12-29T04:01:01.25+01:00",
        "-o",
        s(&by_time),
    ]);
    let a = messages(&by_seconds);
    assert!(!a.is_empty());
    assert_eq!(a, messages(&by_time));
    // Without --topics, every channel is kept, the one without messages too.
    assert_eq!(channels(&by_seconds), channels(&input));
}

#[test]
fn an_asked_topic_without_messages_keeps_its_channel_and_nothing_else_is_declared() {
    let dir = temp_dir();
    let input = foreign_fixture(dir.path());
    let out = dir.path().join("bc.mcap");
    run_ok(&["cut", s(&input), "--topics", "/b", "/c", "-o", s(&out)]);
    let topics: Vec<String> = channels(&out).into_iter().map(|c| c.1).collect();
    assert_eq!(topics, ["/b", "/c"]);
    let schemas: Vec<String> = channels(&out)
        .into_iter()
        .filter_map(|c| c.4.map(|s| s.1))
        .collect();
    assert_eq!(
        schemas,
        ["slow", "slow"],
        "only the schema the kept channels use"
    );
    let expected: Vec<Message> = messages(&input)
        .into_iter()
        .filter(|m| m.topic == "/b")
        .collect();
    assert_eq!(messages(&out), expected);
}

#[test]
fn an_empty_span_an_unknown_topic_and_the_input_as_output_are_refused() {
    let dir = temp_dir();
    let input = foreign_fixture(dir.path());
    let out = dir.path().join("out.mcap");
    let e = refused(
        &[
            "cut",
            s(&input),
            "--start",
            "50",
            "--end",
            "20",
            "-o",
            s(&out),
        ],
        &input,
        &out,
    );
    assert!(e.contains("--end") && e.contains("empty"), "{e}");
    // A span after the last message keeps nothing: refused, the topics' times named.
    let e = refused(
        &[
            "cut",
            s(&input),
            "--topics",
            "/b",
            "--start",
            "1000",
            "-o",
            s(&out),
        ],
        &input,
        &out,
    );
    assert!(
        e.contains("foreign.mcap") && e.contains("/b") && e.contains("2012-12-29T03:01"),
        "{e}"
    );
    let e = refused(
        &[
            "cut",
            s(&input),
            "--topics",
            "/a",
            "/gyro/A/rate",
            "-o",
            s(&out),
        ],
        &input,
        &out,
    );
    assert!(
        e.contains("/gyro/A/rate") && e.contains("/a, /b, /c, /raw"),
        "{e}"
    );
    // The input as output, by another spelling.
    let same = dir.path().join(".").join("foreign.mcap");
    let e = refused(&["cut", s(&input), "-o", s(&same)], &input, &input);
    assert!(e.contains("refusing to write"), "{e}");
    let e = refused(
        &["metadata", s(&input), "set", "site", "k=v", "-o", s(&input)],
        &input,
        &input,
    );
    assert!(e.contains("refusing to write"), "{e}");
}

#[test]
fn cuts_at_one_bound_tile_the_log() {
    let dir = temp_dir();
    let input = foreign_fixture(dir.path());
    let (first, second) = (dir.path().join("1.mcap"), dir.path().join("2.mcap"));
    run_ok(&["cut", s(&input), "--end", "33.3", "-o", s(&first)]);
    run_ok(&["cut", s(&input), "--start", "33.3", "-o", s(&second)]);
    let mut both = messages(&first);
    assert!(!both.is_empty());
    both.extend(messages(&second));
    assert_eq!(both, messages(&input), "no message lost or doubled");
}

/// The foreign files of `../shared/realdata` (from the repository root).
fn realdata(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/realdata/foreign-mcap")
        .join(name)
}

/// The instrument record the tests add.
const INSTRUMENT_PAIRS: [&str; 3] = [
    "gyro_box.A.readout_lag_s=0.0025",
    "gyro_box.A.gains=[1.0, 1.001, 0.999]",
    "star_camera.1.alignment_rad=[0.01, -0.02, 0.03]",
];

fn instrument_record() -> BTreeMap<String, String> {
    INSTRUMENT_PAIRS
        .iter()
        .map(|p| {
            let (k, v) = p.split_once('=').expect("pair");
            (k.to_string(), v.to_string())
        })
        .collect()
}

/// `metadata set instrument …` on `input` into `dir/with_instrument.mcap`.
fn set_instrument(input: &Path, dir: &Path) -> PathBuf {
    let out = dir.join("with_instrument.mcap");
    let mut args = vec!["metadata", s(input), "set", "instrument"];
    args.extend(INSTRUMENT_PAIRS);
    args.extend(["-o", s(&out)]);
    run_ok(&args);
    out
}

#[test]
fn metadata_set_adds_an_instrument_record_to_a_log_someone_else_wrote() {
    let dir = temp_dir();
    let input = realdata("compressed.mcap");
    let out = set_instrument(&input, dir.path());
    let (profile, side) = side_records(&out);
    let (input_profile, input_side) = side_records(&input);
    assert_eq!(profile, input_profile, "the input's profile (ros1)");
    let mut expected = input_side;
    expected.push(Side::Metadata("instrument".into(), instrument_record()));
    assert_eq!(side, expected);
    // Everything else as it was: channels (ids, encodings, metadata, schemas) and every
    // message, byte for byte.
    assert_eq!(channels(&out), channels(&input));
    let all = messages(&input);
    assert!(!all.is_empty());
    assert_eq!(messages(&out), all);
    // gyrostar reads it back: get, and the list in JSON.
    let got = run_ok(&["metadata", s(&out), "get", "instrument", "--json"]);
    let got: serde_json::Value = serde_json::from_slice(&got.stdout).expect("JSON");
    assert_eq!(got["name"], "instrument");
    assert_eq!(got["metadata"], serde_json::json!(instrument_record()));
    let text = String::from_utf8_lossy(&run_ok(&["metadata", s(&out), "get", "instrument"]).stdout)
        .into_owned();
    assert!(
        text.contains("gyro_box.A.readout_lag_s") && text.contains("0.0025"),
        "{text}"
    );
}

#[test]
fn metadata_set_merges_the_records_of_its_name_into_one_at_the_first_ones_place() {
    let dir = temp_dir();
    let input = foreign_fixture(dir.path());
    let out = dir.path().join("notes.mcap");
    run_ok(&[
        "metadata",
        s(&input),
        "set",
        "notes",
        "c=4",
        "b=x=y",
        "-o",
        s(&out),
    ]);
    let merged = metadata_of(&[("a", "1"), ("b", "x=y"), ("c", "4")]);
    let (_, input_side) = side_records(&input);
    let mut expected = Vec::new();
    let mut placed = false;
    for record in input_side {
        match record {
            Side::Metadata(name, _) if name == "notes" => {
                if !placed {
                    expected.push(Side::Metadata("notes".into(), merged.clone()));
                    placed = true;
                }
            }
            other => expected.push(other),
        }
    }
    assert!(placed);
    assert_eq!(side_records(&out).1, expected);
    assert_eq!(messages(&out), messages(&input));
    assert_eq!(channels(&out), channels(&input));
    // The list shows each record in file order, as JSON and as text.
    let list = run_ok(&["metadata", s(&out), "--json"]);
    let list: Vec<serde_json::Value> = serde_json::from_slice(&list.stdout).expect("JSON");
    let names: Vec<&str> = list.iter().filter_map(|r| r["name"].as_str()).collect();
    assert_eq!(names, ["site", "notes"]);
    assert_eq!(list[1]["metadata"]["b"], "x=y");
    let text = String::from_utf8_lossy(&run_ok(&["metadata", s(&out)]).stdout).into_owned();
    let site = text.find("site").expect("site listed");
    let notes = text.find("notes").expect("notes listed");
    assert!(site < notes && text.contains("Kiruna"), "{text}");
}

#[test]
fn bad_pairs_bad_instrument_values_and_a_missing_record_are_errors_that_name_them() {
    let dir = temp_dir();
    let input = foreign_fixture(dir.path());
    let out = dir.path().join("out.mcap");
    for (pair, named) in [("novalue", "novalue"), ("=1", "=1"), (" =1", " =1")] {
        let e = refused(
            &[
                "metadata",
                s(&input),
                "set",
                "notes",
                "a=1",
                pair,
                "-o",
                s(&out),
            ],
            &input,
            &out,
        );
        assert!(e.contains(&format!("`{named}`")), "{pair}: {e}");
    }
    for (pair, key) in [
        ("gyro_box.A.gains=[1.0, 2.0]", "gyro_box.A.gains"),
        ("gyro_box.B.readout_lag_s=-1", "gyro_box.B.readout_lag_s"),
        ("gyro_box.A.bias_model=randomwalk", "gyro_box.A.bias_model"),
    ] {
        let e = refused(
            &[
                "metadata",
                s(&input),
                "set",
                "instrument",
                pair,
                "-o",
                s(&out),
            ],
            &input,
            &out,
        );
        assert!(e.contains(key) && e.contains("instrument"), "{pair}: {e}");
    }
    let e = gyrostar(&["metadata", s(&input), "get", "instrumnet"]);
    assert!(!e.status.success());
    let e = stderr(&e);
    assert!(
        e.contains("instrumnet") && e.contains("site") && e.contains("notes"),
        "{e}"
    );
}

/// `tools/read_metadata.py` on `path`: the records, and the attachments.
fn python_reads(path: &Path) -> (serde_json::Value, serde_json::Value) {
    let tool = Path::new(env!("CARGO_MANIFEST_DIR")).join("tools/read_metadata.py");
    let output = Command::new(python())
        .arg(&tool)
        .arg(path)
        .arg("--attachments")
        .output()
        .expect("run python");
    assert!(
        output.status.success(),
        "read_metadata.py: {}",
        stderr(&output)
    );
    let text = String::from_utf8_lossy(&output.stdout).into_owned();
    let mut lines = text.lines();
    let parse = |line: Option<&str>| -> serde_json::Value {
        serde_json::from_str(line.expect("a line")).expect("JSON")
    };
    (parse(lines.next()), parse(lines.next()))
}

#[test]
#[ignore = "acceptance: needs the Python mcap package (tools/.venv); ~2 s"]
fn the_python_reader_sees_the_record_metadata_set_wrote() {
    let dir = temp_dir();
    let out = set_instrument(&realdata("compressed.mcap"), dir.path());
    let (records, attachments) = python_reads(&out);
    let expected: serde_json::Value = serde_json::json!([{
        "name": "instrument",
        "metadata": instrument_record(),
    }]);
    assert_eq!(records, expected);
    assert_eq!(attachments, serde_json::json!([]));
}

#[test]
#[ignore = "acceptance: needs the Python mcap package (tools/.venv); ~2 s"]
fn the_python_reader_sees_every_record_and_attachment_of_a_cut() {
    let dir = temp_dir();
    let input = foreign_fixture(dir.path());
    let out = dir.path().join("cut.mcap");
    run_ok(&[
        "cut",
        s(&input),
        "--topics",
        "/b",
        "--start",
        "40",
        "-o",
        s(&out),
    ]);
    assert_eq!(python_reads(&out), python_reads(&input));
    let (records, attachments) = python_reads(&out);
    assert_eq!(records.as_array().map(Vec::len), Some(3));
    assert_eq!(attachments[0]["name"], "calib.bin");
    assert_eq!(attachments[0]["bytes"], 256);
}

#[test]
fn a_cut_short_log_is_refused_unless_salvaged_and_then_its_intact_part_is_cut() {
    let dir = temp_dir();
    let whole = foreign_fixture(dir.path());
    let bytes = std::fs::read(&whole).expect("read");
    let input = dir.path().join("short.mcap");
    std::fs::write(&input, &bytes[..bytes.len() * 2 / 3]).expect("write");
    let out = dir.path().join("out.mcap");
    let e = refused(&["cut", s(&input), "-o", s(&out)], &input, &out);
    assert!(
        e.contains("short.mcap") && e.contains("cut short") && e.contains("--salvage"),
        "{e}"
    );
    let salvaged = run_ok(&["cut", s(&input), "--salvage", "-o", s(&out)]);
    assert!(
        stderr(&salvaged).contains("warning: "),
        "{}",
        stderr(&salvaged)
    );
    // The intact part's messages, a prefix of the whole log's.
    let got = messages(&out);
    let all = messages(&whole);
    assert!(!got.is_empty() && got.len() < all.len());
    assert_eq!(got, all[..got.len()]);
}

#[test]
#[ignore = "acceptance: needs the Python mcap package (tools/.venv); ~2 s"]
fn messages_on_an_undeclared_channel_id_are_named_in_a_warning_when_salvaged() {
    let dir = temp_dir();
    let input = dir.path().join("undeclared.mcap");
    // The Python writer does not check channel ids: 10 messages on id 99, never declared.
    let script = r#"
import sys
from mcap.writer import Writer
with open(sys.argv[1], "wb") as f:
    w = Writer(f)
    w.start(profile="x")
    s = w.register_schema(name="s", encoding="jsonschema", data=b"{}")
    c = w.register_channel(topic="/a", message_encoding="json", schema_id=s)
    w.add_metadata("site", {"k": "v"})
    for k in range(100):
        t = 10**18 + k * 10**7
        w.add_message(channel_id=c, log_time=t, publish_time=t, data=b"{}", sequence=k)
        if k % 10 == 0:
            w.add_message(channel_id=99, log_time=t, publish_time=t, data=b"{}", sequence=k)
    w.finish()
"#;
    let made = Command::new(python())
        .args(["-c", script, s(&input)])
        .output()
        .expect("run python");
    assert!(made.status.success(), "{}", stderr(&made));
    let out = dir.path().join("out.mcap");
    refused(&["cut", s(&input), "-o", s(&out)], &input, &out);
    let result = run_ok(&["cut", s(&input), "--salvage", "-o", s(&out)]);
    let e = stderr(&result);
    assert!(
        e.contains("warning: ") && e.contains("10 message(s) on channel id 99"),
        "{e}"
    );
    assert_eq!(messages(&out).len(), 100);
    assert_eq!(side_records(&out).1, side_records(&input).1);
}
