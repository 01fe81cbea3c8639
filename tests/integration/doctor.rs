//! `gyrostar doctor`: a simulated flight passes; a copy with one message that breaks its
//! schema, one without its `instrument` record and one with a flipped byte in a chunk
//! fail, naming the topic and time, the record, the chunk; `--json` says the same; the
//! foreign MCAPs of `../shared/realdata/foreign-mcap` are read by `doctor` and `info`.

use std::path::{Path, PathBuf};
use std::process::Output;

use gyrostar::io::LogFile;
use gyrostar::model::time::Timestamp;

use crate::common::{gyrostar, read_raw, run_ok, temp_dir, write_raw};

/// A 120 s simulated flight (seed 5) in `dir`.
fn flight(dir: &Path) -> PathBuf {
    let path = dir.join("flight.mcap");
    run_ok(&[
        "simulate",
        "--duration",
        "120",
        "--seed",
        "5",
        "-o",
        path.to_str().expect("utf-8"),
    ]);
    path
}

fn doctor(path: &Path) -> Output {
    gyrostar(&["doctor", path.to_str().expect("utf-8")])
}

/// `doctor --json`, parsed.
fn doctor_json(path: &Path) -> (Output, serde_json::Value) {
    let out = gyrostar(&["doctor", "--json", path.to_str().expect("utf-8")]);
    let json = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "doctor --json on {}: {e}\n{}",
            path.display(),
            String::from_utf8_lossy(&out.stdout)
        )
    });
    (out, json)
}

fn stdout(out: &Output) -> String {
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// The problems of a JSON report, as text.
fn problems(json: &serde_json::Value) -> Vec<String> {
    json["findings"]
        .as_array()
        .expect("findings")
        .iter()
        .filter(|f| f["severity"] == "problem")
        .map(|f| f["message"].as_str().expect("message").to_string())
        .collect()
}

/// Failed with exit status 1, the report on stdout ending in a FAILED verdict, one line on
/// stderr naming the file, and no panic.
fn assert_fails(out: &Output, file: &str) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "stderr: {stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(
        stderr.starts_with("gyrostar: error:") && stderr.contains(file),
        "{stderr}"
    );
    let text = stdout(out);
    let verdict = text.lines().last().unwrap_or_default();
    assert!(
        verdict.starts_with("verdict:") && verdict.contains("FAILED"),
        "{text}"
    );
}

#[test]
fn a_simulated_flight_passes_and_its_json_says_the_same() {
    let dir = temp_dir();
    let path = flight(dir.path());
    let out = doctor(&path);
    let text = stdout(&out);
    assert!(
        out.status.success(),
        "{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (json_out, json) = doctor_json(&path);
    assert!(json_out.status.success());
    assert_eq!(json["passed"], true);
    assert_eq!(json["problems"], 0);
    assert_eq!(json["flight_log"], true);
    // Every channel of a gyrostar flight is validated, and all the messages were read.
    let channels = json["channels"].as_array().expect("channels");
    assert!(channels.iter().any(|c| c["topic"] == "/gyro/A"));
    assert!(
        channels.iter().all(|c| c["validated"] == true),
        "{channels:?}"
    );
    let info = run_ok(&["info", "--json", path.to_str().expect("utf-8")]);
    let info: serde_json::Value = serde_json::from_slice(&info.stdout).expect("info json");
    assert_eq!(json["messages"], info["messages"]);
    // The human verdict is the JSON's.
    let verdict = text.lines().last().unwrap_or_default();
    assert_eq!(
        verdict.strip_prefix("verdict: "),
        json["verdict"].as_str(),
        "{text}"
    );
    assert!(verdict.contains("passed"), "{verdict}");
}

#[test]
fn one_message_that_breaks_its_schema_fails_naming_the_topic_and_time() {
    let dir = temp_dir();
    let path = flight(dir.path());
    let mut log = read_raw(&path, &|_| true);
    // The copy as it is passes: the fault below is what fails it.
    let same = dir.path().join("same.mcap");
    write_raw(&log, &same);
    assert!(doctor(&same).status.success(), "{}", stdout(&doctor(&same)));

    let k = log
        .messages
        .iter()
        .enumerate()
        .filter(|(_, m)| m.topic == "/gyro/A")
        .nth(100)
        .map(|(k, _)| k)
        .expect("a gyro message");
    assert_eq!(log.messages[k].topic, "/gyro/A");
    let mut value: serde_json::Value = serde_json::from_slice(&log.messages[k].data).expect("json");
    value["rate_rad_s"][1] = serde_json::Value::String("fast".into());
    log.messages[k].data = serde_json::to_vec(&value).expect("json");
    let broken = dir.path().join("broken.mcap");
    write_raw(&log, &broken);

    let out = doctor(&broken);
    assert_fails(&out, "broken.mcap");
    let text = stdout(&out);
    let when = Timestamp::from_nanos(log.messages[k].log_time).to_string();
    let line = text
        .lines()
        .find(|l| l.contains("[schemas]") && l.contains("`/gyro/A`"))
        .unwrap_or_else(|| panic!("no schema problem on /gyro/A:\n{text}"));
    assert!(
        line.contains(&when) && line.contains("/rate_rad_s/1") && line.contains("1 break"),
        "{line}"
    );
    let (_, json) = doctor_json(&broken);
    assert_eq!(json["passed"], false);
    let gyro = json["channels"]
        .as_array()
        .expect("channels")
        .iter()
        .find(|c| c["topic"] == "/gyro/A")
        .expect("gyro channel");
    assert_eq!(gyro["invalid"], 1);
    assert_eq!(
        gyro["violations"][0]["log_time_ns"],
        log.messages[k].log_time
    );
    assert_eq!(
        text.lines()
            .last()
            .and_then(|l| l.strip_prefix("verdict: ")),
        json["verdict"].as_str()
    );
}

#[test]
fn a_flight_without_its_instrument_record_fails_naming_it() {
    let dir = temp_dir();
    let path = flight(dir.path());
    let mut log = read_raw(&path, &|_| true);
    assert!(log.metadata.iter().any(|(name, _)| name == "instrument"));
    log.metadata.retain(|(name, _)| name != "instrument");
    let bare = dir.path().join("bare.mcap");
    write_raw(&log, &bare);
    let out = doctor(&bare);
    assert_fails(&out, "bare.mcap");
    let text = stdout(&out);
    assert!(
        text.contains("[catalogue]")
            && text.contains("no `instrument` record")
            && text.contains("gyro_box.A.readout_lag_s")
            && text.contains("gyrostar metadata"),
        "{text}"
    );
    let (_, json) = doctor_json(&bare);
    let catalogue = json["checks"]
        .as_array()
        .expect("checks")
        .iter()
        .find(|c| c["check"] == "catalogue")
        .expect("catalogue check");
    assert_eq!(catalogue["passed"], false);
}

#[test]
fn a_flipped_byte_inside_a_chunk_is_a_crc_problem_naming_the_chunk() {
    let dir = temp_dir();
    let path = flight(dir.path());
    let (chunk, data) = {
        let log = LogFile::open(&path).expect("open");
        let chunk = log.layout().chunks[1].clone();
        assert_ne!(chunk.uncompressed_crc, 0, "gyrostar's chunks have a CRC");
        (chunk.offset, chunk.data)
    };
    let mut bytes = std::fs::read(&path).expect("read");
    // Early in the frame: a literal of the compressed data, which decompresses to other
    // bytes of the same length.
    let at = data.start + 64;
    bytes[at] ^= 0x01;
    let damaged = dir.path().join("damaged.mcap");
    std::fs::write(&damaged, &bytes).expect("write");
    let out = doctor(&damaged);
    assert_fails(&out, "damaged.mcap");
    let (_, json) = doctor_json(&damaged);
    let problems = problems(&json);
    assert!(
        problems
            .iter()
            .any(|p| p.contains(&format!("the chunk at byte {chunk}: it fails its CRC"))),
        "{problems:#?}"
    );
    // The data section's own CRC fails too.
    assert!(
        problems
            .iter()
            .any(|p| p.contains("data section fails its CRC")),
        "{problems:#?}"
    );
}

/// A file of `../shared/realdata/foreign-mcap`.
fn foreign(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/realdata/foreign-mcap")
        .join(name)
}

/// `info` reads the file (exit 0, no panic).
fn assert_info_reads(path: &Path) {
    let out = gyrostar(&["info", path.to_str().expect("utf-8")]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "info {}: {stderr}", path.display());
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn foreign_recordings_pass_as_logs_that_are_not_flight_logs() {
    for name in ["compressed.mcap", "uncompressed.mcap"] {
        let path = foreign(name);
        assert_info_reads(&path);
        let (out, json) = doctor_json(&path);
        assert!(out.status.success(), "{name}: {:#?}", problems(&json));
        assert_eq!(json["flight_log"], false, "{name}");
        assert_eq!(json["messages"], 826, "{name}");
        let notes: Vec<&str> = json["findings"]
            .as_array()
            .expect("findings")
            .iter()
            .filter_map(|f| f["message"].as_str())
            .collect();
        assert!(
            notes.iter().any(|n| n.contains("not a flight log")),
            "{name}: {notes:#?}"
        );
    }
}

#[test]
fn cdr_channels_are_noted_as_not_schema_checked() {
    let path = foreign("nav2_turtlebot.mcap");
    assert_info_reads(&path);
    let (out, json) = doctor_json(&path);
    assert!(out.status.success(), "{:#?}", problems(&json));
    let channels = json["channels"].as_array().expect("channels");
    assert_eq!(channels.len(), 4);
    assert!(channels.iter().all(|c| c["validated"] == false));
    let notes: Vec<&str> = json["findings"]
        .as_array()
        .expect("findings")
        .iter()
        .filter(|f| f["severity"] == "note" && f["check"] == "schemas")
        .filter_map(|f| f["message"].as_str())
        .collect();
    assert_eq!(notes.len(), 4, "{notes:#?}");
    assert!(
        notes
            .iter()
            .all(|n| n.contains("not schema-checked") && n.contains("`cdr`")),
        "{notes:#?}"
    );
}

#[test]
fn messages_on_an_undeclared_channel_id_are_a_problem() {
    let path = foreign("zstd_chunk_with_padding.mcap");
    assert_info_reads(&path);
    let out = doctor(&path);
    assert_fails(&out, "zstd_chunk_with_padding.mcap");
    let (_, json) = doctor_json(&path);
    let problems = problems(&json);
    assert_eq!(problems.len(), 1, "{problems:#?}");
    assert!(
        problems[0].contains("12 message(s) on channel id 0")
            && problems[0].contains("no channel record declares"),
        "{problems:#?}"
    );
}

#[test]
fn a_crashed_writers_file_fails_cleanly() {
    let path = foreign("chunk_not_closed.mcap");
    assert_info_reads(&path);
    let out = doctor(&path);
    assert_fails(&out, "chunk_not_closed.mcap");
    let text = stdout(&out);
    assert!(
        text.contains("[structure]") && text.contains("cut short at byte 39 of 92"),
        "{text}"
    );
    let (_, json) = doctor_json(&path);
    assert_eq!(json["passed"], false);
}

#[test]
fn a_file_that_is_not_mcap_is_one_line_naming_it() {
    let dir = temp_dir();
    let text = dir.path().join("notes.mcap");
    std::fs::write(&text, "not an MCAP file\n").expect("write");
    let out = doctor(&text);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.starts_with("gyrostar: error:") && stderr.contains("notes.mcap"),
        "{stderr}"
    );
    assert!(out.stdout.is_empty());
}
