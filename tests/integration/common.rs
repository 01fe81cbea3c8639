//! Helpers shared by the integration tests: temporary directories, the binary, simulated
//! flights, and the parent difference over throws computed independently of `src/eval`
//! (straight from the logs, so the tests check the library rather than restate it).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use gyrostar::io::messages::{AttitudeEstimateMsg, AttitudeMsg, ResidualMsg};
use gyrostar::io::{LogFile, LogWriter, Provenance, topics};
use gyrostar::model::units::{rad_to_arcsec, wrap_pi};
use gyrostar::pipeline::simulate::write_flight;
use gyrostar::sim::config::SimConfig;

/// A fresh temporary directory, removed when dropped.
pub fn temp_dir() -> tempfile::TempDir {
    tempfile::tempdir().expect("temporary directory")
}

/// Writes the `example` log of `duration_s` seconds to `dir/name` and returns its path.
pub fn example_log(dir: &Path, name: &str, duration_s: f64) -> PathBuf {
    let path = dir.join(name);
    let mut log = LogWriter::create(
        &path,
        &[],
        Provenance {
            command_line: "integration test".into(),
            config_json: "{}".into(),
            seed: Some(7),
        },
    )
    .expect("create log");
    gyrostar::pipeline::example::write_example(&mut log, duration_s).expect("write example");
    log.finish().expect("finish log");
    path
}

/// Runs the built `gyrostar` binary.
pub fn gyrostar(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gyrostar"))
        .args(args)
        .output()
        .expect("run gyrostar")
}

/// Runs the built `gyrostar` binary and insists that it succeeds.
pub fn run_ok(args: &[&str]) -> Output {
    let output = gyrostar(args);
    assert!(
        output.status.success(),
        "gyrostar {}: {}",
        args.join(" "),
        String::from_utf8_lossy(&output.stderr)
    );
    output
}

/// One message of a log as [`read_raw`] reads it and [`write_raw`] writes it: what a
/// test may change to make a fault (times, sequence number, order, copies).
#[derive(Clone, Debug, PartialEq)]
pub struct RawMessage {
    pub topic: String,
    pub log_time: u64,
    pub publish_time: u64,
    pub sequence: u32,
    pub data: Vec<u8>,
}

/// A log in memory: its channels (with their schemas), metadata records, and messages
/// in file order.
#[derive(Clone, Debug)]
pub struct RawLog {
    pub channels: Vec<std::sync::Arc<mcap::Channel<'static>>>,
    pub metadata: Vec<(String, gyrostar::io::metadata::Record)>,
    pub messages: Vec<RawMessage>,
}

/// The messages of `path` whose topic passes `keep` (and their channels), in file
/// order with the sequence numbers the file holds, and all its metadata records.
pub fn read_raw(path: &Path, keep: &dyn Fn(&str) -> bool) -> RawLog {
    let log = LogFile::open(path).expect("open log");
    let channels = log
        .summary()
        .expect("summary")
        .channels
        .values()
        .filter(|c| keep(&c.topic))
        .cloned()
        .collect();
    let messages = mcap::MessageStream::new(log.bytes())
        .expect("mcap")
        .map(|m| m.expect("message"))
        .filter(|m| keep(&m.channel.topic))
        .map(|m| RawMessage {
            topic: m.channel.topic.clone(),
            log_time: m.log_time,
            publish_time: m.publish_time,
            sequence: m.sequence,
            data: m.data.into_owned(),
        })
        .collect();
    RawLog {
        channels,
        metadata: log.metadata_records().expect("metadata"),
        messages,
    }
}

/// Writes `log` into `output`, the messages in the order given (file order is what the
/// test says), in zstd chunks of 64 KiB.
pub fn write_raw(log: &RawLog, output: &Path) {
    let file = std::io::BufWriter::new(std::fs::File::create(output).expect("create"));
    let mut writer = mcap::WriteOptions::new()
        .chunk_size(Some(64 << 10))
        .compression(Some(mcap::Compression::Zstd))
        .create(file)
        .expect("writer");
    let mut ids = std::collections::BTreeMap::new();
    for channel in &log.channels {
        let schema = channel.schema.as_ref().expect("schema");
        let schema_id = writer
            .add_schema(&schema.name, &schema.encoding, &schema.data)
            .expect("schema");
        let id = writer
            .add_channel(
                schema_id,
                &channel.topic,
                &channel.message_encoding,
                &channel.metadata,
            )
            .expect("channel");
        ids.insert(channel.topic.clone(), id);
    }
    for m in &log.messages {
        let header = mcap::records::MessageHeader {
            channel_id: ids[&m.topic],
            sequence: m.sequence,
            log_time: m.log_time,
            publish_time: m.publish_time,
        };
        writer
            .write_to_known_channel(&header, &m.data)
            .expect("write");
    }
    for (name, metadata) in &log.metadata {
        writer
            .write_metadata(&mcap::records::Metadata {
                name: name.clone(),
                metadata: metadata.clone(),
            })
            .expect("metadata");
    }
    writer.finish().expect("finish");
}

/// Simulates `config` into `path` through the library (what `gyrostar simulate` runs).
pub fn simulate(config: &SimConfig, path: &Path) {
    write_flight(config, path, &[], Provenance::default(), false).expect("simulate");
}

/// Appendix A (conventions §5): the 1-D white-noise RMS on a throw of `m` samples, ″.
pub fn appendix_a_arcsec(m: f64, sigma_theta0_arcsec: f64, sigma_sc_arcsec: f64) -> f64 {
    let (s0, sc) = (sigma_theta0_arcsec.powi(2), sigma_sc_arcsec.powi(2));
    ((m * m * s0 * s0 / 6.0 + m * s0 * sc + sc * sc) / (m * s0 + 2.0 * sc)).sqrt()
}

/// The parent difference over throws whose length is within `[lo_s, hi_s]`, Dec and
/// cross-Dec pooled, and appendix A for those throws' own lengths (σθ0 = 40″/s per
/// 100.16 Hz sample, σsc = 1.5″: the white-noise preset).
pub struct ThrowStats {
    pub pooled_arcsec: f64,
    pub n_throws: usize,
    pub theory_arcsec: f64,
}

/// Computes [`ThrowStats`] from a reconstruction and its flight's truth; throws that
/// start within `skip_s` of the flight's start are left out.
pub fn throw_stats(recon: &Path, flight: &Path, lo_s: f64, hi_s: f64, skip_s: f64) -> ThrowStats {
    let r = LogFile::open(recon).expect("recon");
    let f = LogFile::open(flight).expect("flight");
    let est = r
        .read_topic::<AttitudeEstimateMsg>(topics::RECONSTRUCTION_ATTITUDE, None)
        .expect("attitude");
    let truth = f
        .read_topic::<AttitudeMsg>(topics::TRUTH_ATTITUDE, None)
        .expect("truth");
    let residuals = r
        .read_topic::<ResidualMsg>(topics::RECONSTRUCTION_RESIDUALS, None)
        .expect("residuals");
    assert_eq!(est.len(), truth.len(), "one estimate per gyro sample");
    let used: Vec<_> = residuals
        .iter()
        .filter(|s| !s.message.rejected)
        .map(|s| s.log_time)
        .collect();
    let start = truth[0].log_time;
    let (mut sum2, mut n, mut throws, mut theory2) = (0.0, 0usize, 0usize, 0.0);
    let mut k = 0;
    for w in used.windows(2) {
        let length_s = w[1].seconds_since(w[0]);
        if !(lo_s..=hi_s).contains(&length_s) || w[0].seconds_since(start) < skip_s {
            continue;
        }
        throws += 1;
        while k < truth.len() && truth[k].log_time <= w[0] {
            k += 1;
        }
        let mut m = 0;
        let mut j = k;
        while j < truth.len() && truth[j].log_time < w[1] {
            let (e, t) = (&est[j].message, &truth[j].message);
            let ddec = e.dec_rad - t.dec_rad;
            let dxdec = wrap_pi(e.ra_rad - t.ra_rad) * t.dec_rad.cos();
            sum2 += ddec * ddec + dxdec * dxdec;
            n += 2;
            m += 1;
            j += 1;
        }
        theory2 += m as f64 * appendix_a_arcsec(m as f64, 40.0 / 100.16, 1.5).powi(2);
    }
    let samples = n / 2;
    ThrowStats {
        pooled_arcsec: rad_to_arcsec((sum2 / n as f64).sqrt()),
        n_throws: throws,
        theory_arcsec: (theory2 / samples as f64).sqrt(),
    }
}

/// A 6 h acceptance flight, simulated once per build of the binary and shared by the
/// tests that ask for it (issue #16's headline and #17's noise fit run on the same
/// flights): `simulate --preset PRESET --duration 6h --seed SEED [--config CONFIG]` into
/// `$CARGO_TARGET_TMPDIR/acceptance-flights/<binary's mtime>/<key>.mcap`. The first test
/// to ask simulates it (the others wait on its lock); a rebuilt binary starts a new
/// directory and removes the old ones. ≈ 30 s (white noise) to 90 s (full noise) each.
pub fn six_hour_flight(key: &str, preset: &str, seed: &str, config: Option<&str>) -> PathBuf {
    use std::collections::HashMap;
    use std::sync::{Arc, Mutex, OnceLock};
    static LOCKS: OnceLock<Mutex<HashMap<String, Arc<Mutex<()>>>>> = OnceLock::new();
    let binary = Path::new(env!("CARGO_BIN_EXE_gyrostar"));
    let stamp = std::fs::metadata(binary)
        .and_then(|m| m.modified())
        .ok()
        .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
        .map_or(0, |d| d.as_nanos());
    let root = Path::new(env!("CARGO_TARGET_TMPDIR")).join("acceptance-flights");
    let dir = root.join(stamp.to_string());
    let lock = {
        let mut locks = LOCKS
            .get_or_init(|| Mutex::new(HashMap::new()))
            .lock()
            .unwrap_or_else(|e| e.into_inner());
        if locks.is_empty() {
            // The first flight of this run: flights of older binaries go.
            if let Ok(entries) = std::fs::read_dir(&root) {
                for entry in entries.flatten() {
                    if entry.path() != dir {
                        let _ = std::fs::remove_dir_all(entry.path());
                    }
                }
            }
        }
        locks.entry(key.to_string()).or_default().clone()
    };
    let _guard = lock.lock().unwrap_or_else(|e| e.into_inner());
    std::fs::create_dir_all(&dir).expect("flight cache");
    let flight = dir.join(format!("{key}.mcap"));
    let config_path = dir.join(format!("{key}.sim.json"));
    let description = format!("{preset} {seed} {config:?}");
    let said = dir.join(format!("{key}.args"));
    if flight.exists() && std::fs::read_to_string(&said).ok().as_deref() == Some(&description) {
        return flight;
    }
    let flight_arg = flight.to_str().expect("utf-8").to_string();
    let mut args = vec![
        "simulate",
        "--preset",
        preset,
        "--duration",
        "6h",
        "--seed",
        seed,
        "-o",
    ];
    args.push(&flight_arg);
    let config_arg = config_path.to_str().expect("utf-8").to_string();
    if let Some(json) = config {
        std::fs::write(&config_path, json).expect("config");
        args.extend(["--config", config_arg.as_str()]);
    }
    let _ = std::fs::remove_file(&flight);
    run_ok(&args);
    std::fs::write(&said, &description).expect("args");
    flight
}
