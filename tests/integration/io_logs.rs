//! Writing and reading real MCAP files: round trips, indexed reads, truncation, refusal
//! to overwrite inputs, decode errors that name the field.

use gyrostar::io::messages::{AttitudeMsg, GyroRatesMsg, StarCameraSolutionMsg};
use gyrostar::io::reader::{ReadPolicy, decode};
use gyrostar::io::{LogFile, LogWriter, Provenance, topics};
use gyrostar::model::time::Timestamp;

use crate::common::{example_log, temp_dir};

#[test]
fn example_log_round_trips_through_the_mcap_crate() {
    let dir = temp_dir();
    let path = example_log(dir.path(), "example.mcap", 60.0);
    let log = LogFile::open(&path).expect("open");
    assert!(log.is_complete());
    let truth = log
        .read_topic::<AttitudeMsg>(topics::TRUTH_ATTITUDE, None)
        .expect("truth");
    let gyro = log
        .read_topic::<GyroRatesMsg>(topics::GYRO_A, None)
        .expect("gyro");
    let expected = (60.0_f64 * 100.16).round() as usize;
    assert_eq!(truth.len(), expected, "one truth sample per gyro sample");
    assert_eq!(gyro.len(), expected);
    // Log times are epoch nanoseconds at 100.16 Hz, identical across the two channels.
    assert!(
        truth
            .iter()
            .zip(&gyro)
            .all(|(a, b)| a.log_time == b.log_time)
    );
    let dt_s = truth[1].log_time.seconds_since(truth[0].log_time);
    assert!((dt_s - 1.0 / 100.16).abs() < 1e-9, "sample spacing {dt_s}");
    assert!(truth[0].log_time.as_nanos() > 1_000_000_000_000_000_000);

    // Solutions: published after their mid-exposure log time.
    let solutions = log
        .read_topic::<StarCameraSolutionMsg>(&topics::star_camera_solution(0), None)
        .expect("solutions");
    assert_eq!(solutions.len(), 6);
    assert!(solutions.iter().all(|s| s.publish_time > s.log_time));

    // The provenance record and the config attachment are there.
    let provenance = log.metadata("gyrostar").expect("metadata").expect("record");
    assert_eq!(provenance.get("seed").map(String::as_str), Some("7"));
    assert!(provenance.contains_key("version") && provenance.contains_key("command_line"));
    let attachments = log.attachments().expect("attachments");
    assert!(attachments.iter().any(|(name, _, _)| name == "config.json"));
}

#[test]
fn indexed_read_by_time_range_matches_the_stream() {
    let dir = temp_dir();
    let path = example_log(dir.path(), "example.mcap", 90.0);
    let log = LogFile::open(&path).expect("open");
    let all = log
        .read_topic::<GyroRatesMsg>(topics::GYRO_B, None)
        .expect("all");
    let (a, b) = (all[1000].log_time, all[2500].log_time);
    let part = log
        .read_topic::<GyroRatesMsg>(topics::GYRO_B, Some((a, b)))
        .expect("range");
    assert_eq!(part.len(), 1501, "inclusive range");
    assert_eq!(part.first().map(|s| s.log_time), Some(a));
    assert_eq!(part.last().map(|s| s.log_time), Some(b));
    assert!(part.iter().zip(&all[1000..=2500]).all(|(x, y)| x == y));

    let mut streamed = 0;
    let report = log
        .for_each_message(|m| {
            if m.topic() == topics::GYRO_B {
                streamed += 1;
            }
            Ok(())
        })
        .expect("stream");
    assert_eq!(streamed, all.len());
    assert!(report.findings.is_empty(), "{:?}", report.findings);
}

#[test]
fn a_truncated_file_is_read_as_far_as_it_is_intact() {
    let dir = temp_dir();
    let path = example_log(dir.path(), "full.mcap", 300.0);
    let bytes = std::fs::read(&path).expect("read");
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).expect("write");
    // Refused unless the intact part is asked for, and the refusal names the cut first.
    let refused = LogFile::open(&cut)
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(
        refused.starts_with(&format!("{}: cut short at byte ", cut.display()))
            && refused.contains("last complete message at")
            && refused.contains("messages readable"),
        "{refused}"
    );
    let log = LogFile::open_with(&cut, ReadPolicy::IntactPart).expect("the intact part opens");
    assert!(!log.is_complete());
    let mut messages = 0u64;
    let report = log
        .for_each_message(|_| {
            messages += 1;
            Ok(())
        })
        .expect("stream");
    let warning = report
        .findings
        .first()
        .expect("a warning that says how far");
    assert!(
        warning.contains("cut.mcap") && warning.contains("cut short at byte"),
        "{warning}"
    );
    assert!(messages > 0, "the intact chunks are read");
    assert!(
        refused.contains(&format!("; {messages} messages readable")),
        "{refused}"
    );
    let full = LogFile::open(&path).expect("open");
    let mut total = 0u64;
    full.for_each_message(|_| {
        total += 1;
        Ok(())
    })
    .expect("stream");
    assert!(messages < total, "{messages} of {total}");
    // The indexed reader falls back to the stream on a file without a summary.
    let truth = log
        .read_topic::<AttitudeMsg>(topics::TRUTH_ATTITUDE, None)
        .expect("truth");
    assert!(!truth.is_empty());
}

#[test]
fn the_writer_never_overwrites_an_input_and_leaves_nothing_when_unfinished() {
    let dir = temp_dir();
    let input = example_log(dir.path(), "input.mcap", 5.0);
    let before = std::fs::read(&input).expect("read");
    let err = LogWriter::create(&input, &[input.as_path()], Provenance::default())
        .err()
        .expect("refused");
    assert!(err.to_string().contains("input.mcap"), "{err}");
    // Also through another spelling of the same path.
    let other = dir.path().join(".").join("input.mcap");
    assert!(LogWriter::create(&other, &[input.as_path()], Provenance::default()).is_err());
    assert_eq!(std::fs::read(&input).expect("read"), before);

    let out = dir.path().join("out.mcap");
    {
        let mut log = LogWriter::create(&out, &[], Provenance::default()).expect("create");
        let mut ch = log
            .channel::<GyroRatesMsg>(topics::GYRO_A)
            .expect("channel");
        log.write(
            &mut ch,
            Timestamp::from_nanos(1),
            Timestamp::from_nanos(1),
            &GyroRatesMsg::default(),
        )
        .expect("write");
        // dropped without finish: as if an error happened
    }
    assert!(!out.exists());
    let leftovers: Vec<_> = std::fs::read_dir(dir.path())
        .expect("list")
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().ends_with(".partial"))
        .collect();
    assert!(leftovers.is_empty(), "no partial file left");
}

#[test]
fn a_decode_error_names_file_topic_time_and_field() {
    let t = Timestamp::from_nanos(1_356_739_200_000_000_000);
    let err = decode::<StarCameraSolutionMsg>(
        std::path::Path::new("flight.mcap"),
        "/star_camera/0/solution",
        t,
        br#"{"camera": 0, "ra_rad": 1.0, "dec_rad": "high", "roll_rad": 0.0,
             "sigma_ra_rad": 1e-5, "sigma_dec_rad": 1e-5, "sigma_roll_rad": 1e-4}"#,
    )
    .expect_err("dec is a string");
    let text = err.to_string();
    for needle in [
        "flight.mcap",
        "/star_camera/0/solution",
        "2012-12-29T00:00:00",
        "dec_rad",
    ] {
        assert!(text.contains(needle), "`{needle}` missing from: {text}");
    }
    let missing = decode::<GyroRatesMsg>(std::path::Path::new("f.mcap"), "/gyro/A", t, b"{}")
        .expect_err("missing field");
    assert!(missing.to_string().contains("rate_rad_s"), "{missing}");
}

#[test]
fn small_outputs_are_written_whole_and_never_over_an_input() {
    use gyrostar::io::writer::write_file;
    let dir = temp_dir();
    let input = example_log(dir.path(), "input.mcap", 2.0);
    let before = std::fs::read(&input).expect("read");
    let spelled = dir.path().join(".").join("input.mcap");
    let err = write_file(&spelled, b"{}", &[input.as_path()]).expect_err("refused");
    assert!(err.to_string().contains("refusing"), "{err}");
    assert_eq!(std::fs::read(&input).expect("read"), before);
    let report = dir.path().join("report.json");
    write_file(&report, b"{\"a\": 1}\n", &[input.as_path()]).expect("written");
    assert_eq!(std::fs::read(&report).expect("read"), b"{\"a\": 1}\n");
    let missing_dir = dir.path().join("no-such-dir").join("x.json");
    assert!(write_file(&missing_dir, b"{}", &[]).is_err());
    let leftovers = std::fs::read_dir(dir.path())
        .expect("list")
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().ends_with(".partial"))
        .count();
    assert_eq!(leftovers, 0, "no partial file left");
}
