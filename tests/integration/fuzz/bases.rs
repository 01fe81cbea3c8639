//! The undamaged logs the mutants are made from, once per run in a temporary directory:
//! a 300 s white-noise flight (`gyrostar simulate`, box B and the coarse sensors off to
//! keep it small) and its reconstruction (`gyrostar reconstruct`), each rewritten with
//! the `mcap` crate into 512 KiB chunks (about 16 per log, so that the chunk and message
//! indexes are many) both zstd-compressed and uncompressed; then what every command gives
//! on each of them.

use std::path::{Path, PathBuf};
use std::time::Duration;

use super::layout::Layout;
use super::run::Status;
use super::{Expected, FLIGHT, RECON, commands, execute, observe, stage};

/// Which log a base is: the flight or its reconstruction.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    Flight,
    Recon,
}

/// One undamaged log and what each of its role's commands gives on it.
pub struct Base {
    pub name: &'static str,
    pub role: Role,
    pub path: PathBuf,
    pub bytes: Vec<u8>,
    pub layout: Layout,
    pub expected: Vec<Expected>,
}

/// The binary, the bases and the time limit.
pub struct Setup {
    pub bin: PathBuf,
    pub dir: tempfile::TempDir,
    pub bases: Vec<Base>,
    pub timeout: Duration,
}

/// The simulated flight: white noise (the box's angles are zero, so the solutions pass
/// the gate uncalibrated), without box B and the coarse sensors, truth bias at 10 Hz.
const FLIGHT_CONFIG: &str = r#"{
  "gyro_box_b": {"enabled": false},
  "coarse": {"magnetometer": {"enabled": false}, "sun_sensor": {"enabled": false},
             "clinometer": {"enabled": false}, "dgps": {"enabled": false},
             "elevation_encoder": {"enabled": false}},
  "output": {"truth_bias_every_samples": 10, "horizontal_every_samples": 100}
}"#;

const CHUNK_SIZE_BYTES: u64 = 512 << 10;

/// Rewrites `src` into `dst` with the `mcap` crate: the same header, schemas, channels
/// (by id), messages, metadata and attachments, in chunks of [`CHUNK_SIZE_BYTES`].
fn rewrite(src: &Path, dst: &Path, compression: Option<mcap::Compression>) {
    let bytes = std::fs::read(src).expect("read log");
    let mut records = mcap::read::LinearReader::new(&bytes).expect("log");
    let Some(Ok(mcap::records::Record::Header(header))) = records.next() else {
        panic!("{}: no header", src.display());
    };
    let file = std::io::BufWriter::new(std::fs::File::create(dst).expect("create"));
    let mut writer = mcap::WriteOptions::new()
        .profile(header.profile)
        .library(header.library)
        .compression(compression)
        .chunk_size(Some(CHUNK_SIZE_BYTES))
        .create(file)
        .expect("writer");
    let summary = mcap::Summary::read(&bytes)
        .expect("summary")
        .expect("summary");
    let mut channels: Vec<_> = summary.channels.values().collect();
    channels.sort_by_key(|c| c.id);
    for channel in channels {
        let schema_id = match &channel.schema {
            Some(s) => writer
                .add_schema_with_id(s.id, &s.name, &s.encoding, &s.data)
                .expect("schema"),
            None => 0,
        };
        writer
            .add_channel_with_id(
                channel.id,
                schema_id,
                &channel.topic,
                &channel.message_encoding,
                &channel.metadata,
            )
            .expect("channel");
    }
    for message in mcap::MessageStream::new(&bytes).expect("messages") {
        let message = message.expect("message");
        let header = mcap::records::MessageHeader {
            channel_id: message.channel.id,
            sequence: message.sequence,
            log_time: message.log_time,
            publish_time: message.publish_time,
        };
        writer
            .write_to_known_channel(&header, &message.data)
            .expect("write message");
    }
    for record in records {
        match record.expect("record") {
            mcap::records::Record::Metadata(m) => writer.write_metadata(&m).expect("metadata"),
            mcap::records::Record::Attachment { header, data, .. } => writer
                .attach(&mcap::Attachment {
                    log_time: header.log_time,
                    create_time: header.create_time,
                    name: header.name,
                    media_type: header.media_type,
                    data,
                })
                .expect("attachment"),
            _ => {}
        }
    }
    writer.finish().expect("finish");
}

/// Runs the binary in `dir` and insists that it succeeds. Its `argv[0]` is `gyrostar`,
/// so that the command line recorded in the logs, and the bases' bytes with it, do not
/// depend on where the binary was built.
fn run_ok(bin: &Path, dir: &Path, args: &[&str]) {
    use std::os::unix::process::CommandExt;
    let out = std::process::Command::new(bin)
        .arg0("gyrostar")
        .args(args)
        .current_dir(dir)
        .output()
        .expect("run gyrostar");
    assert!(
        out.status.success(),
        "gyrostar {}: {}",
        args.join(" "),
        String::from_utf8_lossy(&out.stderr)
    );
}

impl Setup {
    /// Simulates, reconstructs and rewrites the bases, and records what each command
    /// gives on them. `timeout` is the limit of every command on a mutant.
    pub fn new(timeout: Duration) -> Setup {
        let bin = PathBuf::from(env!("CARGO_BIN_EXE_gyrostar"));
        let dir = tempfile::tempdir().expect("temporary directory");
        let d = dir.path();
        std::fs::write(d.join("flight-config.json"), FLIGHT_CONFIG).expect("config");
        run_ok(
            &bin,
            d,
            &[
                "simulate",
                "--preset",
                "white-noise",
                "--config",
                "flight-config.json",
                "--duration",
                "300",
                "--seed",
                "1",
                "-o",
                "simulated.mcap",
            ],
        );
        rewrite(
            &d.join("simulated.mcap"),
            &d.join("flight-zstd.mcap"),
            Some(mcap::Compression::Zstd),
        );
        rewrite(&d.join("simulated.mcap"), &d.join("flight-none.mcap"), None);
        run_ok(
            &bin,
            d,
            &[
                "reconstruct",
                "flight-zstd.mcap",
                "-o",
                "reconstructed.mcap",
                "--threads",
                "1",
            ],
        );
        rewrite(
            &d.join("reconstructed.mcap"),
            &d.join("recon-zstd.mcap"),
            Some(mcap::Compression::Zstd),
        );
        rewrite(
            &d.join("reconstructed.mcap"),
            &d.join("recon-none.mcap"),
            None,
        );

        let mut setup = Setup {
            bin,
            bases: Vec::new(),
            timeout,
            dir,
        };
        for (name, role) in [
            ("flight-zstd", Role::Flight),
            ("flight-none", Role::Flight),
            ("recon-zstd", Role::Recon),
            ("recon-none", Role::Recon),
        ] {
            let path = setup.dir.path().join(format!("{name}.mcap"));
            let bytes = std::fs::read(&path).expect("read base");
            let layout = Layout::parse(&bytes).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert!(
                layout.chunks.len() >= 8,
                "{name}: {} chunks",
                layout.chunks.len()
            );
            setup.bases.push(Base {
                name,
                role,
                path,
                bytes,
                layout,
                expected: Vec::new(),
            });
        }
        let expected: Vec<_> = setup.bases.iter().map(|b| setup.expected(b)).collect();
        for (base, expected) in setup.bases.iter_mut().zip(expected) {
            base.expected = expected;
        }
        setup.check_the_bases_are_meaningful();
        setup
    }

    /// The undamaged log a mutant of `role` is run beside: the zstd flight or
    /// reconstruction.
    pub fn counterpart(&self, role: Role) -> &Path {
        let name = match role {
            Role::Flight => "recon-zstd",
            Role::Recon => "flight-zstd",
        };
        &self
            .bases
            .iter()
            .find(|b| b.name == name)
            .expect("counterpart base")
            .path
    }

    /// What each command of `base`'s role gives on it, run the way a mutant is.
    fn expected(&self, base: &Base) -> Vec<Expected> {
        let dir = self.dir.path().join(format!("expected-{}", base.name));
        std::fs::create_dir_all(&dir).expect("directory");
        stage(self, &dir, base.role, &base.bytes);
        commands(base.role)
            .iter()
            .map(|cmd| {
                let run = execute(self, &dir, cmd);
                assert_eq!(
                    run.status,
                    Status::Exited(0),
                    "{} on {}: {}",
                    cmd.label,
                    base.name,
                    run.stderr
                );
                observe(&dir, cmd, &run).unwrap_or_else(|e| panic!("{}: {e}", cmd.label))
            })
            .collect()
    }

    /// The undamaged reconstruction uses solutions and the evaluation measures the
    /// parent difference, so that damage to either shows in their output.
    fn check_the_bases_are_meaningful(&self) {
        let flight = &self.bases[0];
        assert_eq!((flight.role, FLIGHT), (Role::Flight, "flight.mcap"));
        let summary = &flight.expected[2].stdout;
        let used = summary["solutions_used"].as_u64().unwrap_or(0);
        assert!(used >= 3, "reconstruct used {used} solutions: {summary}");
        let report = flight.expected[3].out_json.as_ref().expect("report");
        assert!(
            report["parent_difference"]["rms_arcsec"].is_f64(),
            "evaluate measured no parent difference (with {RECON}): {report}"
        );
    }
}
