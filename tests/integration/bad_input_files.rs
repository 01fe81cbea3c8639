//! Damaged and cut-short files (issue #14, integrity): every fault is refused with an
//! error naming the file and the byte, or — `info`, and `--salvage` when asked — the
//! intact part is read and the damage named; never a panic, an abort or a silently
//! different answer. The faults are made on a real simulated flight, and on copies of it
//! rewritten by the `mcap` crate with other options (uncompressed, without CRCs).

use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::process::Output;

use gyrostar::io::LogFile;
use gyrostar::io::reader::ReadPolicy;

use crate::common::{gyrostar, run_ok, temp_dir};

/// A 300 s simulated flight (5 chunks, 5 solutions of camera 0).
fn flight(dir: &Path) -> PathBuf {
    let path = dir.join("flight.mcap");
    let p = path.to_str().expect("path");
    run_ok(&["simulate", "--duration", "300", "--seed", "1", "-o", p]);
    path
}

/// `bytes` written to `dir/name`.
fn variant(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, bytes).expect("write variant");
    path
}

/// `gyrostar reconstruct FLIGHT -o OUT EXTRA…`.
fn reconstruct(flight: &Path, out: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "reconstruct",
        flight.to_str().expect("path"),
        "-o",
        out.to_str().expect("path"),
    ];
    args.extend_from_slice(extra);
    gyrostar(&args)
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Asserts a clean refusal: exit 1, one `gyrostar: error:` line holding every key word,
/// no panic.
fn assert_refused(out: &Output, keys: &[&str]) {
    let err = stderr(out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    let line = err
        .lines()
        .find(|l| l.starts_with("gyrostar: error: "))
        .unwrap_or_else(|| panic!("no error line: {err}"));
    for key in keys {
        assert!(line.contains(key), "`{key}` not in: {line}");
    }
}

/// The messages `info --json` reports, per topic.
fn info_counts(path: &Path) -> (BTreeMap<String, u64>, Vec<String>, Output) {
    let out = gyrostar(&["info", "--json", path.to_str().expect("path")]);
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap_or_default();
    let counts = json["channels"]
        .as_array()
        .map(|channels| {
            channels
                .iter()
                .map(|c| {
                    (
                        c["topic"].as_str().unwrap_or_default().to_string(),
                        c["messages"].as_u64().unwrap_or_default(),
                    )
                })
                .collect()
        })
        .unwrap_or_default();
    let warnings = json["warnings"]
        .as_array()
        .map(|w| {
            w.iter()
                .map(|x| x.as_str().unwrap_or_default().to_string())
                .collect()
        })
        .unwrap_or_default();
    (counts, warnings, out)
}

/// Rewrites `src` into `dst` with the `mcap` crate under `options`: every schema,
/// channel, message (ids and sequence numbers kept) and metadata record.
fn rewrite(src: &Path, dst: &Path, options: mcap::WriteOptions) {
    let log = LogFile::open(src).expect("open source");
    let file = std::fs::File::create(dst).expect("create");
    let mut out = options.create(BufWriter::new(file)).expect("writer");
    let summary = log.summary().expect("summary");
    let mut channels: Vec<_> = summary.channels.values().collect();
    channels.sort_by_key(|c| c.id);
    let mut schema_ids = BTreeMap::new();
    for c in &channels {
        let schema_id = match &c.schema {
            Some(s) => *schema_ids.entry(s.id).or_insert_with(|| {
                out.add_schema(&s.name, &s.encoding, &s.data)
                    .expect("schema")
            }),
            None => 0,
        };
        let id = out
            .add_channel(schema_id, &c.topic, &c.message_encoding, &c.metadata)
            .expect("channel");
        assert_eq!(id, c.id, "channel ids kept");
    }
    log.for_each_message(|m| {
        let header = mcap::records::MessageHeader {
            channel_id: m.channel.id,
            sequence: m.sequence,
            log_time: m.log_time.as_nanos(),
            publish_time: m.publish_time.as_nanos(),
        };
        out.write_to_known_channel(&header, m.data)
            .expect("message");
        Ok(())
    })
    .expect("stream");
    for (name, metadata) in log.metadata_records().expect("metadata") {
        out.write_metadata(&mcap::records::Metadata { name, metadata })
            .expect("metadata");
    }
    out.finish().expect("finish");
}

/// Options for an uncompressed copy without any CRC.
fn uncompressed_without_crcs() -> mcap::WriteOptions {
    mcap::WriteOptions::new()
        .compression(None)
        .chunk_size(Some(1 << 20))
        .calculate_chunk_crcs(false)
        .calculate_data_section_crc(false)
        .calculate_summary_section_crc(false)
}

#[test]
fn a_flipped_bit_inside_a_zstd_chunk_is_refused_naming_the_chunk_and_left_out_when_asked() {
    let dir = temp_dir();
    let path = flight(dir.path());
    let bytes = std::fs::read(&path).expect("read");
    let chunk = {
        let log = LogFile::open(&path).expect("open");
        log.layout().chunks[2].clone()
    };
    let mut damaged = bytes.clone();
    damaged[(chunk.data.start + chunk.data.end) / 2] ^= 0x08;
    let bad = variant(dir.path(), "flip.mcap", &damaged);
    let out_path = dir.path().join("recon.mcap");
    let out = reconstruct(&bad, &out_path, &[]);
    assert_refused(
        &out,
        &[
            "flip.mcap",
            &format!("the chunk at byte {}", chunk.offset),
            "CRC",
        ],
    );
    assert!(!out_path.exists(), "no output from a refused input");

    // info: the damage first, then the other chunks' messages, fewer than the whole.
    let (whole, none, _) = info_counts(&path);
    assert!(none.is_empty(), "{none:?}");
    let (intact, warnings, out) = info_counts(&bad);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(warnings[0].contains("damaged at byte"), "{warnings:?}");
    assert!(
        warnings.iter().any(
            |w| w.contains(&format!("the chunk at byte {}", chunk.offset))
                && w.contains("left out")
        ),
        "{warnings:?}"
    );
    let (n_whole, n_intact): (u64, u64) = (whole.values().sum(), intact.values().sum());
    assert!(
        n_intact < n_whole && n_intact > n_whole / 2,
        "{n_intact} of {n_whole}"
    );
    for (topic, n) in &intact {
        assert!(*n <= whole[topic], "{topic}: {n} > {}", whole[topic]);
    }

    // --salvage: the metadata has no CRC of its own, so with the data section's failing
    // the instrument record is not used, and said before its absence is an error.
    let out = reconstruct(&bad, &out_path, &["--salvage"]);
    assert_refused(&out, &["instrument", "--config"]);
    let err = stderr(&out);
    assert!(
        err.contains("reading the intact part")
            && err.contains("metadata records (gyrostar, truth, instrument) are not used"),
        "{err}"
    );
    // Given the instrument in a config: reconstructs around the chunk left out, and says so.
    let log = LogFile::open(&path).expect("open");
    let instrument = log
        .metadata("instrument")
        .expect("read")
        .expect("instrument");
    let value = |key: &str| -> f64 { instrument[key].parse().expect("a number") };
    let config = serde_json::json!({"gyro_box": {"A": {
        "readout_lag_s": value("gyro_box.A.readout_lag_s"),
        "white_noise_rad_s_per_sqrt_hz": value("gyro_box.A.white_noise_rad_s_per_sqrt_hz"),
    }}});
    let config_path = variant(dir.path(), "instrument.json", config.to_string().as_bytes());
    let out = reconstruct(
        &bad,
        &out_path,
        &["--salvage", "--config", config_path.to_str().expect("path")],
    );
    let err = stderr(&out);
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains(&format!("the chunk at byte {}", chunk.offset)) && err.contains("left out"),
        "{err}"
    );
}

#[test]
fn a_message_on_an_undeclared_channel_id_is_an_error_and_a_finding_of_info() {
    let dir = temp_dir();
    let path = flight(dir.path());
    let plain = dir.path().join("plain.mcap");
    rewrite(&path, &plain, uncompressed_without_crcs());
    // The rewrite reads back whole and the same.
    let (whole, warnings, _) = info_counts(&path);
    let (copy, copy_warnings, _) = info_counts(&plain);
    assert!(
        warnings.is_empty() && copy_warnings.is_empty(),
        "{copy_warnings:?}"
    );
    assert_eq!(whole, copy);

    // Damage the channel id of one /gyro/A message inside the first chunk.
    let log = LogFile::open(&plain).expect("open");
    let gyro_id = log
        .summary()
        .and_then(|s| s.channels.values().find(|c| c.topic == "/gyro/A"))
        .map(|c| c.id)
        .expect("gyro channel");
    let chunk = log.layout().chunks[0].clone();
    let mut bytes = std::fs::read(&plain).expect("read");
    let records = &bytes[chunk.data.clone()];
    let mut pos = 0usize;
    let mut at = None;
    let mut seen = 0;
    while pos + 9 <= records.len() {
        let op = records[pos];
        let len = u64::from_le_bytes(records[pos + 1..pos + 9].try_into().expect("len")) as usize;
        if op == 0x05 && u16::from_le_bytes([records[pos + 9], records[pos + 10]]) == gyro_id {
            seen += 1;
            if seen == 500 {
                at = Some(chunk.data.start + pos + 9);
                break;
            }
        }
        pos += 9 + len;
    }
    let at = at.expect("a gyro message in the first chunk");
    bytes[at..at + 2].copy_from_slice(&999u16.to_le_bytes());
    drop(log);
    let bad = variant(dir.path(), "channel.mcap", &bytes);

    let out_path = dir.path().join("recon.mcap");
    let out = reconstruct(&bad, &out_path, &[]);
    assert_refused(
        &out,
        &[
            "channel.mcap",
            "channel id 999",
            "no channel record declares",
        ],
    );

    let (counts, warnings, out) = info_counts(&bad);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        warnings
            .iter()
            .any(|w| w.contains("1 message(s) on channel id 999")),
        "{warnings:?}"
    );
    assert_eq!(
        counts["/gyro/A"],
        whole["/gyro/A"] - 1,
        "the one message is left out, said"
    );
}

#[test]
fn damaged_indexes_are_refused_and_info_still_reads_every_message() {
    let dir = temp_dir();
    let path = flight(dir.path());
    let bytes = std::fs::read(&path).expect("read");
    let (whole, _, _) = info_counts(&path);
    let summary_start = {
        let footer = bytes.len() - 8 - 29;
        u64::from_le_bytes(bytes[footer + 9..footer + 17].try_into().expect("u64")) as usize
    };
    // A flipped bit in every 331st byte of the summary (chunk, message-count and metadata
    // indexes among them): each one a separate mutant.
    for (k, at) in (summary_start..bytes.len() - 8).step_by(331).enumerate() {
        let mut damaged = bytes.clone();
        damaged[at] ^= 0x20;
        let bad = variant(dir.path(), &format!("summary{k}.mcap"), &damaged);
        let out_path = dir.path().join("recon.mcap");
        let out = reconstruct(&bad, &out_path, &[]);
        assert_refused(&out, &[&format!("summary{k}.mcap"), "damaged at byte"]);
        // The data section is intact: info reads all of it, and says what is damaged.
        let (counts, warnings, out) = info_counts(&bad);
        assert!(out.status.success(), "byte {at}: {}", stderr(&out));
        assert!(!warnings.is_empty(), "byte {at}");
        assert_eq!(counts, whole, "byte {at}");
    }

    // Without a summary CRC, the indexes are checked against the records they point to.
    let plain = dir.path().join("plain.mcap");
    rewrite(&path, &plain, uncompressed_without_crcs());
    let log = LogFile::open(&plain).expect("open");
    let first = log.summary().expect("summary").chunk_indexes[0].chunk_start_offset;
    drop(log);
    let mut bytes = std::fs::read(&plain).expect("read");
    let needle = first.to_le_bytes();
    let summary_start = {
        let footer = bytes.len() - 8 - 29;
        u64::from_le_bytes(bytes[footer + 9..footer + 17].try_into().expect("u64")) as usize
    };
    let at = summary_start
        + bytes[summary_start..]
            .windows(8)
            .position(|w| w == needle)
            .expect("the first chunk index");
    bytes[at..at + 8].copy_from_slice(&(first + 3).to_le_bytes());
    let bad = variant(dir.path(), "index.mcap", &bytes);
    let err = LogFile::open(&bad)
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(
        err.contains(&format!("points at byte {}", first + 3)),
        "{err}"
    );
    let intact = LogFile::open_with(&bad, ReadPolicy::IntactPart).expect("open");
    assert!(intact.summary().is_none(), "a damaged summary is not used");
}

#[test]
fn absurd_record_lengths_are_errors_not_aborts() {
    let dir = temp_dir();
    let path = flight(dir.path());
    let bytes = std::fs::read(&path).expect("read");
    let chunk = {
        let log = LogFile::open(&path).expect("open");
        log.layout().chunks[1].clone()
    };
    for len in [u64::MAX, 1 << 62, 1 << 40, bytes.len() as u64] {
        let mut damaged = bytes.clone();
        let at = chunk.offset as usize + 1;
        damaged[at..at + 8].copy_from_slice(&len.to_le_bytes());
        let bad = variant(dir.path(), "length.mcap", &damaged);
        let out_path = dir.path().join("recon.mcap");
        let out = reconstruct(&bad, &out_path, &[]);
        assert_refused(
            &out,
            &[
                "length.mcap",
                &format!("damaged at byte {}", chunk.offset),
                "bytes long",
            ],
        );
        // info reads the first chunk and names where the records stop.
        let (counts, warnings, out) = info_counts(&bad);
        assert!(out.status.success(), "{}", stderr(&out));
        assert!(
            warnings[0].contains(&format!("damaged at byte {}", chunk.offset)),
            "{warnings:?}"
        );
        assert!(counts.values().sum::<u64>() > 0);
    }
    // A chunk that says it holds 2^40 bytes uncompressed: refused before allocating.
    let mut damaged = bytes.clone();
    let at = chunk.offset as usize + 9 + 16;
    damaged[at..at + 8].copy_from_slice(&(1u64 << 40).to_le_bytes());
    let bad = variant(dir.path(), "size.mcap", &damaged);
    let log = LogFile::open_with(&bad, ReadPolicy::IntactPart).expect("open");
    let report = log.for_each_message(|_| Ok(())).expect("stream");
    assert!(
        report
            .findings
            .iter()
            .any(|f| f.contains("1099511627776 bytes uncompressed")),
        "{:?}",
        report.findings
    );
}

#[test]
fn a_cut_short_flight_is_named_first_with_what_is_readable() {
    let dir = temp_dir();
    let path = flight(dir.path());
    let bytes = std::fs::read(&path).expect("read");
    let cut = variant(dir.path(), "cut.mcap", &bytes[..bytes.len() * 3 / 5]);
    let out_path = dir.path().join("recon.mcap");
    let out = reconstruct(&cut, &out_path, &[]);
    assert_refused(
        &out,
        &[
            "cut.mcap: cut short at byte",
            "last complete message at",
            "messages readable",
            "--salvage",
        ],
    );
    assert!(
        !stderr(&out).contains("instrument"),
        "the cut is named, not its consequence"
    );
    // Asked for, the intact part is read; what it lacks is then named after the cut.
    let out = reconstruct(&cut, &out_path, &["--salvage"]);
    let err = stderr(&out);
    let first = err.lines().next().unwrap_or_default();
    assert!(
        first.starts_with("warning: ") && first.contains("cut short at byte"),
        "{err}"
    );
    // The same count of messages as the refusal said are readable.
    let (counts, warnings, _) = info_counts(&cut);
    assert!(warnings[0].contains("cut short at byte"), "{warnings:?}");
    let readable: u64 = counts.values().sum();
    let refusal = stderr(&gyrostar(&["info", cut.to_str().expect("path")]));
    assert!(refusal.contains("cut short"), "{refusal}");
    let log_err = LogFile::open(&cut)
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(
        log_err.contains(&format!("; {readable} messages readable")),
        "{log_err}"
    );
}
