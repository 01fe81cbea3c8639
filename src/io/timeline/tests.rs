//! The rules of [`super`] on hand-made streams, and the indexed read against the order
//! the messages were written in.

use std::path::{Path, PathBuf};

use super::*;

/// 100.16 Hz, as the flight computer writes.
const DT_NS: u64 = 9_984_026;
const START_NS: u64 = 1_356_804_000_000_000_000;

/// `n` regular samples `(log_time, sequence)`, numbered from 0.
fn regular(n: u64) -> Vec<(u64, u32)> {
    (0..n).map(|k| (START_NS + k * DT_NS, k as u32)).collect()
}

fn sampled(messages: Vec<(u64, u32)>) -> Result<ChannelTime> {
    let source = Recorded {
        path: Path::new("test.mcap"),
        messages,
    };
    audit_sampled(&source, "/gyro/A", 1_000_000_000)
}

fn refusal(messages: Vec<(u64, u32)>) -> String {
    match sampled(messages) {
        Ok(c) => panic!("accepted: {c:?}"),
        Err(e) => e.to_string(),
    }
}

/// Moves the message at `from` to `to` in file order.
fn moved(mut messages: Vec<(u64, u32)>, from: usize, to: usize) -> Vec<(u64, u32)> {
    let m = messages.remove(from);
    messages.insert(to, m);
    messages
}

#[test]
fn an_ordered_stream_has_nothing_to_report() {
    let c = sampled(regular(2000)).expect("audit");
    assert_eq!((c.messages, c.out_of_order, c.duplicates), (2000, 0, 0));
    let interval_s = c.interval_s.expect("interval");
    assert!(
        (interval_s - DT_NS as f64 * 1e-9).abs() < 1e-12,
        "{interval_s}"
    );
    assert_eq!(c.first, Some(Timestamp::from_nanos(START_NS)));
}

#[test]
fn one_message_late_or_early_is_one_message_out_of_order() {
    // 0.5 s is 50 samples.
    for (from, to, case) in [
        (500, 550, "late"),
        (500, 450, "early"),
        (0, 1, "first two swapped"),
    ] {
        let c = sampled(moved(regular(2000), from, to)).expect(case);
        assert_eq!((c.out_of_order, c.duplicates), (1, 0), "{case}");
    }
    // At the very end, and the last one written first of its last 50.
    let c = sampled(moved(regular(2000), 1999, 1949)).expect("last early");
    assert_eq!(c.out_of_order, 1);
}

#[test]
fn a_block_written_late_is_out_of_order_not_a_clock_fault() {
    let mut messages = regular(2000);
    let block: Vec<_> = messages.drain(300..350).collect();
    let at = messages
        .iter()
        .position(|m| m.0 == START_NS + 420 * DT_NS)
        .expect("420");
    messages.splice(at..at, block);
    let c = sampled(messages).expect("audit");
    assert_eq!((c.out_of_order, c.duplicates), (50, 0));
}

#[test]
fn a_clock_set_back_is_refused_with_its_time_size_and_position() {
    let set_back_ns = 5_000_000_000;
    let messages: Vec<_> = regular(3000)
        .into_iter()
        .map(|(t, s)| {
            if s >= 1500 {
                (t - set_back_ns, s)
            } else {
                (t, s)
            }
        })
        .collect();
    let error = refusal(messages);
    let before = Timestamp::from_nanos(START_NS + 1499 * DT_NS);
    assert!(
        error.contains("test.mcap")
            && error.contains("/gyro/A")
            && error.contains(&before.to_string())
            && error.contains("5.0 s")
            && error.contains("#1501"),
        "{error}"
    );
    // A small set-back too: 0.05 s, 5 samples covered twice.
    let messages: Vec<_> = regular(3000)
        .into_iter()
        .map(|(t, s)| {
            if s >= 1500 {
                (t - 50_000_000, s)
            } else {
                (t, s)
            }
        })
        .collect();
    assert!(refusal(messages).contains("time goes back 0.1 s"));
}

#[test]
fn a_clock_set_back_before_the_channel_start_is_refused() {
    let messages: Vec<_> = regular(3000)
        .into_iter()
        .map(|(t, s)| {
            if s >= 1500 {
                (t - 1_000_000_000_000, s)
            } else {
                (t, s)
            }
        })
        .collect();
    let error = refusal(messages);
    assert!(error.contains("beyond the rest of the channel"), "{error}");
}

#[test]
fn duplicates_are_counted_whether_adjacent_or_a_block_written_again() {
    let mut messages = regular(2000);
    messages.insert(701, messages[700]);
    let c = sampled(messages.clone()).expect("audit");
    assert_eq!((c.out_of_order, c.duplicates), (0, 1));
    // A block of 100 written again after itself, one of them also twice in a row.
    let again: Vec<_> = messages[300..400].to_vec();
    messages.splice(400..400, again);
    messages.insert(350, messages[349]);
    let c = sampled(messages).expect("audit");
    assert_eq!((c.out_of_order, c.duplicates), (0, 1 + 100 + 1));
}

/// A forward jump of 30 s after sample 1500.
fn jumped(sequence: impl Fn(u32) -> u32) -> Vec<(u64, u32)> {
    regular(3000)
        .into_iter()
        .map(|(t, s)| {
            let t = if s >= 1500 { t + 30_000_000_000 } else { t };
            (t, sequence(s))
        })
        .collect()
}

#[test]
fn a_forward_jump_is_a_clock_fault_only_with_the_sequence_numbers_to_say_so() {
    let error = refusal(jumped(|s| s));
    assert!(
        error.contains("jumps forward 30.0 s") && error.contains("(1499, 1500)"),
        "{error}"
    );
    // Not numbered: a gap, left to the filter.
    let c = sampled(jumped(|_| 0)).expect("no evidence");
    assert_eq!(c.out_of_order, 0);
    // Numbered, with the samples of the 30 s missing: a gap.
    let missing = (30.0e9 / DT_NS as f64).round() as u32;
    sampled(jumped(|s| if s >= 1500 { s + missing } else { s })).expect("samples lost");
    // A writer counting across channels numbers more than the samples: still a gap.
    sampled(jumped(|s| 3 * s + if s >= 1500 { 3 * missing } else { 0 })).expect("global count");
}

#[test]
fn a_step_below_the_gap_limit_needs_no_evidence() {
    let messages: Vec<_> = regular(3000)
        .into_iter()
        .map(|(t, s)| {
            if s >= 1500 {
                (t + 500_000_000, s)
            } else {
                (t, s)
            }
        })
        .collect();
    sampled(messages).expect("a 0.5 s step");
}

#[test]
fn event_channels_count_displaced_and_duplicate_messages() {
    let t = |k: u64| START_NS + k * 40_000_000_000;
    let c = event_channel("/s", &[t(0), t(2), t(1), t(3), t(3), t(4)]);
    assert_eq!((c.messages, c.out_of_order, c.duplicates), (6, 1, 1));
    assert_eq!(c.last, Some(Timestamp::from_nanos(t(4))));
    assert_eq!(event_channel("/s", &[]).messages, 0);
}

#[test]
fn the_longest_non_decreasing_subsequence_leaves_out_the_fewest() {
    let member = longest_non_decreasing(&[1, 2, 9, 3, 4, 4, 5, 0, 6]);
    assert_eq!(
        member,
        [true, true, false, true, true, true, true, false, true]
    );
    assert!(longest_non_decreasing(&[]).is_empty());
}

/// A log written with the mcap crate directly: `(topic, log_time, sequence)` in file
/// order, in chunks of a few messages.
fn write_log(dir: &Path, messages: &[(&str, u64, u32)], compression: bool) -> PathBuf {
    let path = dir.join("t.mcap");
    let file = std::io::BufWriter::new(std::fs::File::create(&path).expect("create"));
    let mut writer = mcap::WriteOptions::new()
        .chunk_size(Some(256))
        .compression(compression.then_some(mcap::Compression::Zstd))
        .create(file)
        .expect("writer");
    let mut ids = std::collections::BTreeMap::new();
    for &(topic, log_time, sequence) in messages {
        let id = match ids.get(topic) {
            Some(&id) => id,
            None => {
                let id = writer
                    .add_channel(0, topic, "json", &Default::default())
                    .expect("channel");
                ids.insert(topic, id);
                id
            }
        };
        let header = mcap::records::MessageHeader {
            channel_id: id,
            sequence,
            log_time,
            publish_time: log_time,
        };
        writer
            .write_to_known_channel(&header, b"{}")
            .expect("write");
    }
    writer.finish().expect("finish");
    path
}

#[test]
fn the_message_indexes_give_file_order_and_the_records_their_sequence_numbers() {
    let dir = tempfile::tempdir().expect("tempdir");
    let mut messages: Vec<(&str, u64, u32)> = Vec::new();
    for k in 0..300u32 {
        messages.push(("/gyro/A", START_NS + u64::from(k) * DT_NS, 7 * k + 1));
        if k % 10 == 3 {
            messages.push(("/other", START_NS + u64::from(k) * DT_NS, k));
        }
    }
    let gyro_at = |messages: &[(&str, u64, u32)], k: u64| {
        messages
            .iter()
            .position(|m| m.0 == "/gyro/A" && m.1 == START_NS + k * DT_NS)
            .expect("sample")
    };
    let (a, b) = (gyro_at(&messages, 100), gyro_at(&messages, 140));
    messages.swap(a, b);
    for compression in [false, true] {
        let path = write_log(dir.path(), &messages, compression);
        let log = LogFile::open(&path).expect("open");
        let indexed = Indexed::new(&log).expect("indexed");
        assert!(indexed.chunks.len() > 10);
        let channel = indexed.channel("/gyro/A");
        let mut seen = Vec::new();
        channel
            .visit(&mut |t, at| seen.push((t, at)))
            .expect("visit");
        let expected: Vec<(u64, u32)> = messages
            .iter()
            .filter(|m| m.0 == "/gyro/A")
            .map(|m| (m.1, m.2))
            .collect();
        assert_eq!(seen.iter().map(|s| s.0).collect::<Vec<_>>(), {
            expected.iter().map(|e| e.0).collect::<Vec<_>>()
        });
        let locators: Vec<Locator> = seen.iter().map(|s| s.1).collect();
        let sequences = channel.sequences(&locators).expect("sequences");
        assert_eq!(
            sequences,
            expected.iter().map(|e| Some(e.1)).collect::<Vec<_>>()
        );
        let audit = audit(&log, "/gyro/A", &["/other", "/none"], 1.0).expect("audit");
        assert_eq!(audit.gyro.messages, 300);
        assert_eq!(audit.gyro.out_of_order, 2, "a swap of 40 apart moves two");
        assert_eq!(audit.events[0].messages, 30);
        assert_eq!(audit.events[1].messages, 0);
    }
}

#[test]
fn a_damaged_message_index_is_an_error_naming_the_file() {
    let dir = tempfile::tempdir().expect("tempdir");
    let messages: Vec<_> = (0..50u64)
        .map(|k| ("/gyro/A", START_NS + k * DT_NS, k as u32))
        .collect();
    let path = write_log(dir.path(), &messages, false);
    let offset = {
        let log = LogFile::open(&path).expect("open");
        let summary = log.summary().expect("summary");
        let index = &summary.chunk_indexes[2];
        *index.message_index_offsets.values().next().expect("offset") as usize
    };
    let mut bytes = std::fs::read(&path).expect("read");
    // The records list claims far more than the record holds.
    bytes[offset + RECORD_HEAD + 2..offset + RECORD_HEAD + 6]
        .copy_from_slice(&u32::MAX.to_le_bytes());
    // As a writer that stores no data-section CRC would have it (0: none), so that the
    // damage reaches the audit rather than the reader's CRC check.
    let footer = bytes.len() - 8 - 29;
    let summary_start =
        u64::from_le_bytes(bytes[footer + 9..footer + 17].try_into().expect("u64")) as usize;
    let data_end = summary_start - 13;
    assert_eq!(bytes[data_end], mcap::records::op::DATA_END);
    bytes[data_end + 9..data_end + 13].copy_from_slice(&[0; 4]);
    let damaged = dir.path().join("damaged.mcap");
    std::fs::write(&damaged, &bytes).expect("write");
    let log = LogFile::open(&damaged).expect("open");
    let error = audit(&log, "/gyro/A", &[], 1.0).expect_err("damaged");
    assert!(
        error.to_string().contains("damaged.mcap")
            && error
                .to_string()
                .contains("records list longer than itself"),
        "{error}"
    );
}

#[test]
fn a_log_without_indexes_is_streamed_with_the_same_rules() {
    let dir = tempfile::tempdir().expect("tempdir");
    let messages: Vec<_> = jumped(|s| s)
        .into_iter()
        .map(|(t, s)| ("/gyro/A", t, s))
        .collect();
    let path = write_log(dir.path(), &messages, true);
    let bytes = std::fs::read(&path).expect("read");
    let cut = dir.path().join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 3 / 4]).expect("write");
    let log = LogFile::open_with(&cut, crate::io::reader::ReadPolicy::IntactPart).expect("open");
    assert!(log.summary().is_none());
    let error = audit(&log, "/gyro/A", &[], 1.0).expect_err("a jump");
    assert!(
        error.to_string().contains("jumps forward 30.0 s"),
        "{error}"
    );
}
