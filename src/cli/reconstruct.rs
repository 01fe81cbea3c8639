//! `gyrostar reconstruct FLIGHT.mcap -o RECON.mcap`: the paper's UKF forward and
//! backward, averaged by inverse covariance (paper §3), from any log written by
//! `docs/channels.md`.
//!
//! What it reads: the box's `/gyro/<A|B>`, the chosen cameras' `/star_camera/N/solution`,
//! and the `instrument` record (gains, readout lag, white noise, bias model, camera
//! alignment). The config (`--config`) overrides any of these, and gives the orientation
//! angles, which are zero (R = O = I) until a calibration fits them: `--calibrate` fits
//! them first ([`crate::cli::calibrate`]), and a `calibrate` output is itself a config.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::calib::CalibConfig;
use crate::cli::calibrate::{CalibrationReport, FitExtra};
use crate::cli::progress::Progress;
use crate::error::{Error, Result};
use crate::filter::{
    BiasModel, CameraFix, FilterConfig, FilterInputs, GyroModel, GyroSample, Reconstruction,
};
use crate::io::instrument::Instrument;
use crate::io::messages::{
    AttitudeEstimateMsg, FoxgloveQuaternion, FoxgloveVector3, FrameTransformMsg, GyroBiasMsg,
    GyroRatesMsg, ResidualMsg, StarCameraSolutionMsg,
};
use crate::io::metadata::{self, Record, format_array, format_f64, gyro_box_key};
use crate::io::reader::decode;
use crate::io::topics::{self, GyroBoxId};
use crate::io::writer::{Channel, WriterOptions};
use crate::io::{LogFile, LogWriter, Provenance};
use crate::model::attitude::Attitude;
use crate::model::gyro::{GyroBox, GyroGeometry, MisalignmentAngles, RotationAngles};
use crate::model::sensor::camera0_from_camera1;
use crate::model::time::{SENSOR_RATE_HZ, Timestamp};
use crate::model::units::arcsec_to_rad;

/// Which cameras' solutions to use.
#[derive(Copy, Clone, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum CameraChoice {
    #[value(name = "0")]
    Zero,
    #[value(name = "1")]
    One,
    #[value(name = "both")]
    Both,
}

/// Arguments of `gyrostar reconstruct`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The flight log.
    pub flight: PathBuf,
    /// Output log.
    #[arg(short, long)]
    pub output: PathBuf,
    /// A JSON config (`ReconstructConfig`; a `calibrate` result works too).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Gyro box.
    #[arg(long, default_value = "A")]
    pub gyro_box: GyroBoxId,
    /// Star camera(s).
    #[arg(long, value_enum, default_value = "0")]
    pub camera: CameraChoice,
    /// Worker threads (default: all cores). The output does not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Write the forward, backward and bias streams at every sample, not decimated.
    #[arg(long)]
    pub full_rate: bool,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
    /// Fit the box's orientation angles first (`gyrostar calibrate`), then reconstruct with them.
    #[arg(long)]
    pub calibrate: bool,
    /// With --calibrate, also fit these (comma-separated): gains, lag.
    #[arg(long, value_enum, value_delimiter = ',', requires = "calibrate")]
    pub fit: Vec<FitExtra>,
}

/// A gyro box as the config may give it; each field overrides the log's `instrument`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GyroBoxOverrides {
    /// [θ1, θ2, φ2], rad (default 0).
    pub misalignment_rad: Option<[f64; 3]>,
    /// [r1, r2, r3], rad (default 0).
    pub rotation_rad: Option<[f64; 3]>,
    /// [k1, k2, k3].
    pub gains: Option<[f64; 3]>,
    /// The readout lag to remove, s.
    pub readout_lag_s: Option<f64>,
    /// Per-sample white-noise σ at 100.16 Hz, rad/s.
    pub white_noise_rad_s: Option<f64>,
    /// `none` (3-state filter) or `random_walk` (6-state).
    pub bias_model: Option<String>,
    /// Bias random-walk density, rad/s/√s.
    pub bias_random_walk_rad_s_per_sqrt_s: Option<f64>,
}

/// What gets written and how often.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReconstructOutput {
    /// Forward, backward and bias streams every this many seconds (0: every sample).
    pub pass_interval_s: f64,
    /// `/tf` every this many seconds.
    pub tf_interval_s: f64,
    /// zstd level. 1 by default: on reconstructions it is both faster and smaller than 3
    /// (6 h full-noise flight: 195.8 MB instead of 222.4 MB, and 1.6 s less CPU).
    pub zstd_level: u32,
}

impl Default for ReconstructOutput {
    fn default() -> Self {
        ReconstructOutput {
            pass_interval_s: 1.0,
            tf_interval_s: 0.1,
            zstd_level: 1,
        }
    }
}

/// The reconstruction's configuration.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReconstructConfig {
    /// The filter's settings.
    pub filter: FilterConfig,
    /// Overrides for the chosen box, keyed `A` or `B`.
    pub gyro_box: BTreeMap<String, GyroBoxOverrides>,
    /// Camera N's frame relative to camera 0 ([r1, r2, r3], rad), over `instrument`.
    pub camera_alignment_rad: BTreeMap<u32, [f64; 3]>,
    /// Output rates.
    pub output: ReconstructOutput,
    /// Settings of the calibration fit (`calibrate`, `reconstruct --calibrate`).
    pub calibrate: CalibConfig,
    /// What a calibration found (written by `calibrate` beside the `gyro_box` overrides
    /// it fitted). Informational: the overrides are what the reconstruction uses; the
    /// report is copied into the output's `calibration` metadata record.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub calibration: Option<CalibrationReport>,
}

impl ReconstructConfig {
    /// Reads a config file; unknown fields are errors naming the file and field.
    pub fn from_file(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let mut de = serde_json::Deserializer::from_str(&text);
        serde_path_to_error::deserialize(&mut de).map_err(|e| Error::Config {
            field: format!("{}: {}", path.display(), e.path()),
            reason: e.into_inner().to_string(),
        })
    }
}

/// The resolved model of the box: what the filter ran with, for the record.
#[derive(Clone, Debug, PartialEq)]
pub struct ResolvedBox {
    pub gyro_box: GyroBoxId,
    pub geometry: GyroGeometry,
    pub gains: [f64; 3],
    pub readout_lag_s: f64,
    pub white_noise_rad_s: f64,
    pub bias_model: BiasModel,
}

/// Combines `instrument` and the config into the filter's gyro model.
pub fn resolve_box(
    path: &Path,
    instrument: &Instrument,
    config: &ReconstructConfig,
    gyro_box: GyroBoxId,
) -> Result<(ResolvedBox, GyroModel)> {
    let known = instrument.boxes.get(&gyro_box).cloned().unwrap_or_default();
    let over = config
        .gyro_box
        .get(gyro_box.letter())
        .cloned()
        .unwrap_or_default();
    let missing = |key: &str| Error::Metadata {
        path: path.to_path_buf(),
        record: metadata::INSTRUMENT.into(),
        key: gyro_box_key(gyro_box, key),
        reason: "needed and not in the log; give it in --config under gyro_box".into(),
    };
    let gains = over.gains.or(known.gains).unwrap_or([1.0; 3]);
    let readout_lag_s = over
        .readout_lag_s
        .or(known.readout_lag_s)
        .ok_or_else(|| missing("readout_lag_s"))?;
    let white_noise_rad_s = over
        .white_noise_rad_s
        .or(known.white_noise_rad_s)
        .ok_or_else(|| missing("white_noise_rad_s"))?;
    let bias_name = over
        .bias_model
        .or(known.bias_model)
        .unwrap_or_else(|| "random_walk".into());
    let bias_model = match bias_name.as_str() {
        "none" => BiasModel::None,
        _ => BiasModel::RandomWalk {
            sigma_rad_s_per_sqrt_s: over
                .bias_random_walk_rad_s_per_sqrt_s
                .or(known.bias_random_walk_rad_s_per_sqrt_s)
                // The paper's bias is stable over ~200 s (fig. 3): a random walk of
                // 0.13″/s/√s, the one that meets eq. 2 at f_knee for 40″/s.
                .unwrap_or(arcsec_to_rad(0.1256)),
        },
    };
    let geometry = GyroGeometry {
        misalignment: MisalignmentAngles::from_array(over.misalignment_rad.unwrap_or_default()),
        rotation: RotationAngles::from_array(over.rotation_rad.unwrap_or_default()),
    };
    let gyro = GyroBox { geometry, gains };
    let inverse = gyro.inverse().ok_or_else(|| Error::Config {
        field: format!("gyro_box.{gyro_box}"),
        reason: "the misalignment angles or gains make the box singular".into(),
    })?;
    let model = GyroModel {
        camera_from_gyro_scaled: inverse.camera_from_gyro_scaled,
        readout_lag_s,
        white_noise_rad_s: Vector3::repeat(white_noise_rad_s),
        bias_model,
    };
    Ok((
        ResolvedBox {
            gyro_box,
            geometry,
            gains,
            readout_lag_s,
            white_noise_rad_s,
            bias_model,
        },
        model,
    ))
}

/// Reads the solutions of the chosen cameras, in camera 0's frame.
pub fn read_fixes(
    log: &LogFile,
    instrument: &Instrument,
    config: &ReconstructConfig,
    camera: CameraChoice,
) -> Result<Vec<CameraFix>> {
    read_fixes_within(log, instrument, config, camera, None)
}

/// [`read_fixes`] within `[start, end]` of log time (through the chunk index: only the
/// chunks of that span are read).
pub fn read_fixes_within(
    log: &LogFile,
    instrument: &Instrument,
    config: &ReconstructConfig,
    camera: CameraChoice,
    range: Option<(Timestamp, Timestamp)>,
) -> Result<Vec<CameraFix>> {
    let sources = camera_sources(log, instrument, config, camera)?;
    let mut fixes = Vec::new();
    for source in &sources {
        for s in log.read_topic::<StarCameraSolutionMsg>(&source.topic, range)? {
            fixes.push(source.fix(s.log_time, &s.message));
        }
    }
    fixes.sort_by_key(|f| f.t);
    Ok(fixes)
}

/// A camera whose solutions are read: its topic, and the rotation into camera 0's frame.
struct CameraSource {
    camera: u32,
    topic: String,
    camera1_from_camera0: Option<nalgebra::Rotation3<f64>>,
}

impl CameraSource {
    /// The solution `m`, logged at `t`, in camera 0's frame.
    fn fix(&self, t: Timestamp, m: &StarCameraSolutionMsg) -> CameraFix {
        let mut attitude = Attitude::new(m.ra_rad, m.dec_rad, m.roll_rad);
        if let Some(camera1_from_camera0) = self.camera1_from_camera0 {
            // equatorial_from_camera0 = equatorial_from_camera1 · camera1_from_camera0;
            // the σ's are kept (the alignment is ~1°: the roll/sky mixing is small).
            attitude = Attitude::from_equatorial_from_camera(
                &(attitude.equatorial_from_camera() * camera1_from_camera0),
            );
        }
        CameraFix {
            t,
            camera: self.camera,
            attitude,
            sigma_ra_rad: m.sigma_ra_rad,
            sigma_dec_rad: m.sigma_dec_rad,
            sigma_roll_rad: m.sigma_roll_rad,
        }
    }
}

/// The chosen cameras' topics (which must be in the log) and alignments.
fn camera_sources(
    log: &LogFile,
    instrument: &Instrument,
    config: &ReconstructConfig,
    camera: CameraChoice,
) -> Result<Vec<CameraSource>> {
    let cameras: &[u32] = match camera {
        CameraChoice::Zero => &[0],
        CameraChoice::One => &[1],
        CameraChoice::Both => &[0, 1],
    };
    let present = log.topics()?;
    let mut sources = Vec::new();
    for &n in cameras {
        let topic = topics::star_camera_solution(n);
        if !present.contains(&topic) {
            return Err(Error::MissingTopic {
                path: log.path().to_path_buf(),
                topic,
                hint: "choose another camera with --camera".into(),
            });
        }
        let camera1_from_camera0 = if n == 0 {
            None
        } else {
            let alignment = config
                .camera_alignment_rad
                .get(&n)
                .or(instrument.camera_alignment_rad.get(&n))
                .ok_or_else(|| Error::Metadata {
                    path: log.path().to_path_buf(),
                    record: metadata::INSTRUMENT.into(),
                    key: format!("star_camera.{n}.alignment_rad"),
                    reason: "needed to use camera {n}; give it in --config".into(),
                })?;
            Some(camera0_from_camera1(*alignment).inverse())
        };
        sources.push(CameraSource {
            camera: n,
            topic,
            camera1_from_camera0,
        });
    }
    Ok(sources)
}

/// A message of a batch's read: a gyro sample or (rarely, so boxed) a solution.
enum BatchMessage {
    Gyro([f64; 3]),
    Fix(Box<CameraFix>),
}

/// The gyro samples and the solutions (sorted by time, as [`read_fixes`] sorts them) of
/// `[start, end]`, every chunk of the span decompressed once and the chunks in parallel.
/// Falls back to one indexed read per topic on a file without chunk indexes.
fn read_batch(
    log: &LogFile,
    gyro_topic: &str,
    sources: &[CameraSource],
    range: (Timestamp, Timestamp),
) -> Result<(Vec<GyroSample>, Vec<CameraFix>)> {
    let mut topic_list = vec![gyro_topic];
    topic_list.extend(sources.iter().map(|s| s.topic.as_str()));
    let path = log.path();
    let read = log.read_topics_parallel(&topic_list, range, |i, t, data| {
        Ok(if i == 0 {
            BatchMessage::Gyro(decode::<GyroRatesMsg>(path, gyro_topic, t, data)?.rate_rad_s)
        } else {
            let m = decode::<StarCameraSolutionMsg>(path, topic_list[i], t, data)?;
            BatchMessage::Fix(Box::new(sources[i - 1].fix(t, &m)))
        })
    })?;
    let Some(mut lists) = read else {
        let gyro = log
            .read_topic::<GyroRatesMsg>(gyro_topic, Some(range))?
            .into_iter()
            .map(|s| GyroSample {
                t: s.log_time,
                rate_rad_s: Vector3::from(s.message.rate_rad_s),
            })
            .collect();
        let mut fixes = Vec::new();
        for source in sources {
            for s in log.read_topic::<StarCameraSolutionMsg>(&source.topic, Some(range))? {
                fixes.push(source.fix(s.log_time, &s.message));
            }
        }
        fixes.sort_by_key(|f| f.t);
        return Ok((gyro, fixes));
    };
    let gyro = std::mem::take(&mut lists[0])
        .into_iter()
        .filter_map(|s| match s.message {
            BatchMessage::Gyro(rate) => Some(GyroSample {
                t: s.log_time,
                rate_rad_s: Vector3::from(rate),
            }),
            BatchMessage::Fix(_) => None,
        })
        .collect();
    let mut fixes: Vec<CameraFix> = lists
        .into_iter()
        .skip(1)
        .flatten()
        .filter_map(|s| match s.message {
            BatchMessage::Fix(f) => Some(*f),
            BatchMessage::Gyro(_) => None,
        })
        .collect();
    fixes.sort_by_key(|f| f.t);
    Ok((gyro, fixes))
}

/// What `reconstruct` reports.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Summary {
    pub samples: usize,
    pub solutions: usize,
    pub solutions_used: usize,
    pub rejected: usize,
    pub gaps: usize,
    pub restarts: usize,
    pub timing: Timing,
    /// With --calibrate: the fit's iterations, cost and termination.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub calibration: Option<CalibrationSummary>,
}

/// What `--calibrate` adds to the summary.
#[derive(Clone, Debug, Default, Serialize)]
pub struct CalibrationSummary {
    pub iterations: u32,
    pub cost: f64,
    pub termination: String,
    pub misalignment_rad: [f64; 3],
    pub rotation_rad: [f64; 3],
    pub unconstrained: Vec<String>,
    pub read_s: f64,
    pub fit_s: f64,
}

/// Seconds per phase.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Timing {
    pub read_s: f64,
    pub filter_s: f64,
    pub write_s: f64,
    pub total_s: f64,
}

/// Runs `gyrostar reconstruct`.
pub fn run(args: &Args) -> Result<()> {
    let config = match &args.config {
        Some(path) => ReconstructConfig::from_file(path)?,
        None => ReconstructConfig::default(),
    };
    let pool = crate::cli::thread_pool(args.threads)?;
    let summary = pool.install(|| {
        if !args.calibrate {
            return reconstruct_file(args, &config);
        }
        let config = crate::cli::calibrate::with_fit(&config, &args.fit);
        let fitted =
            crate::cli::calibrate::fit_flight(&args.flight, &config, args.gyro_box, args.camera)?;
        if !args.json {
            eprint!("{}", crate::cli::calibrate::summary_text(&fitted.report));
        }
        let r = &fitted.report;
        let mut summary = reconstruct_file(args, &fitted.config)?;
        summary.calibration = Some(CalibrationSummary {
            iterations: r.iterations,
            cost: r.cost,
            termination: r.termination.clone(),
            misalignment_rad: r.misalignment_rad,
            rotation_rad: r.rotation_rad,
            unconstrained: r.unconstrained.clone(),
            read_s: r.read_s,
            fit_s: r.fit_s,
        });
        Ok(summary)
    })?;
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&summary).unwrap_or_default()
        );
    } else {
        let t = &summary.timing;
        println!(
            "reconstructed {} samples: {} solutions, {} used, {} rejected, {} gaps ({} restarts); read {:.1} s, filter {:.1} s, write {:.1} s ({:.0} samples/s overall)",
            summary.samples,
            summary.solutions,
            summary.solutions_used,
            summary.rejected,
            summary.gaps,
            summary.restarts,
            t.read_s,
            t.filter_s,
            t.write_s,
            summary.samples as f64 / t.total_s.max(1e-9)
        );
    }
    Ok(())
}

/// One segment of the flight: its core (whose estimates are kept) and the span filtered
/// (core plus margins on both sides).
#[derive(Copy, Clone, Debug, PartialEq)]
struct Segment {
    core: (Timestamp, Timestamp),
    span: (Timestamp, Timestamp),
}

/// Cuts `[first, last]` into cores of `length_s` with `overlap_s` margins. The cut depends
/// on the config only, never on the thread count.
fn segments(first: Timestamp, last: Timestamp, length_s: f64, overlap_s: f64) -> Vec<Segment> {
    let length_ns = ((length_s * 1e9) as u64).max(1);
    let overlap_ns = (overlap_s * 1e9) as u64;
    let end_ns = last.as_nanos() + 1;
    let mut out = Vec::new();
    let mut start_ns = first.as_nanos();
    while start_ns < end_ns {
        let core_end_ns = start_ns.saturating_add(length_ns).min(end_ns);
        out.push(Segment {
            core: (
                Timestamp::from_nanos(start_ns),
                Timestamp::from_nanos(core_end_ns),
            ),
            span: (
                Timestamp::from_nanos(start_ns.saturating_sub(overlap_ns)),
                Timestamp::from_nanos(core_end_ns.saturating_add(overlap_ns)),
            ),
        });
        start_ns = core_end_ns;
    }
    out
}

fn in_core(t: Timestamp, core: (Timestamp, Timestamp)) -> bool {
    t >= core.0 && t < core.1
}

/// Keeps what falls in the segment's core.
fn core_of(mut r: Reconstruction, core: (Timestamp, Timestamp)) -> Reconstruction {
    r.averaged.retain(|e| in_core(e.t, core));
    r.forward.retain(|e| in_core(e.t, core));
    r.backward.retain(|e| in_core(e.t, core));
    r.bias_forward.retain(|e| in_core(e.t, core));
    r.bias_backward.retain(|e| in_core(e.t, core));
    r.residuals.retain(|e| in_core(e.t, core));
    r.gaps.retain(|g| in_core(g.start, core));
    r.rejections.retain(|x| in_core(x.t, core));
    r
}

fn filter_error(path: &Path, e: crate::filter::FilterError) -> Error {
    match e {
        crate::filter::FilterError::InvalidSolution {
            t, camera, field, ..
        } => Error::InvalidValue {
            path: path.to_path_buf(),
            topic: topics::star_camera_solution(camera),
            log_time: t,
            field: field.to_string(),
            reason: e.to_string(),
        },
        other => other.into(),
    }
}

/// Reads, filters, writes — a segment batch at a time, so memory does not grow with
/// the flight: each segment's gyro span is read through the chunk index, filtered with
/// its margins (in parallel across the batch), and its core written in time order.
pub fn reconstruct_file(args: &Args, config: &ReconstructConfig) -> Result<Summary> {
    let started = Instant::now();
    let log = LogFile::open(&args.flight)?;
    let instrument_record = log.metadata(metadata::INSTRUMENT)?.unwrap_or_default();
    let instrument =
        Instrument::from_record(&args.flight, metadata::INSTRUMENT, &instrument_record)?;
    let (resolved, model) = resolve_box(&args.flight, &instrument, config, args.gyro_box)?;
    let gyro_topic = topics::gyro(args.gyro_box);
    if !log.topics()?.contains(gyro_topic) {
        return Err(Error::MissingTopic {
            path: args.flight.clone(),
            topic: gyro_topic.to_string(),
            hint: "choose another box with --gyro-box".into(),
        });
    }
    let sources = camera_sources(&log, &instrument, config, args.camera)?;
    let mut timing = Timing {
        read_s: started.elapsed().as_secs_f64(),
        ..Timing::default()
    };

    let mut filter_config = config.filter.clone();
    filter_config.validate()?;
    let interval = if args.full_rate {
        0.0
    } else {
        config.output.pass_interval_s
    };
    filter_config.pass_output_interval_s = Some(interval);
    filter_config.bias_output_interval_s = Some(interval);
    let bounds = log.topic_time_bounds(gyro_topic);
    let plan = match bounds {
        Some((first, last)) => segments(
            first,
            last,
            filter_config.segment_length_s,
            filter_config.overlap_s,
        ),
        // No summary (a truncated log): one segment, read by streaming.
        None => vec![Segment {
            core: (Timestamp::from_nanos(0), Timestamp::from_nanos(u64::MAX)),
            span: (Timestamp::from_nanos(0), Timestamp::from_nanos(u64::MAX)),
        }],
    };

    let inputs_used = [args.flight.as_path()]
        .into_iter()
        .chain(args.config.as_deref())
        .collect::<Vec<_>>();
    let provenance = Provenance::from_env(
        serde_json::to_string_pretty(config).unwrap_or_default(),
        None,
    );
    let options = WriterOptions {
        zstd_level: config.output.zstd_level,
        // Compressed on the writer thread below. zstd's own workers did not overlap
        // anything: a 4 MB chunk is less than one of their 8 MB jobs at level 3, so the
        // writing waited for each chunk's one job (and copied the data to it).
        compression_threads: 0,
        ..WriterOptions::default()
    };

    let mut out = LogWriter::create_with(&args.output, &inputs_used, provenance, options)?;
    let writer = ReconstructionWriter::new(&mut out, config.output.tf_interval_s)?;
    let mut encoder = writer.encoder();
    let mut summary = Summary::default();
    let batch = rayon::current_num_threads().max(1);
    let mut bar = Progress::new("reconstruct", true);
    let mut done = 0u64;
    let total = plan.len() as u64;
    let groups: Vec<&[Segment]> = plan.chunks(batch).collect();
    // Three stages: this thread reads and filters a batch (on the pool) while an encoder
    // thread turns the previous batch's reconstructions into JSON blocks and a writer
    // thread frames and compresses them into the file. The queues between are bounded
    // (one batch of reconstructions, a few blocks), so memory does not grow with the
    // flight, and the writing of one batch overlaps the reading and filtering of the next.
    let output_path = args.output.clone();
    let stopped = || Error::io(&output_path, std::io::Error::other("the writer stopped"));
    let run = std::thread::scope(|scope| -> Result<()> {
        let (sender, reconstructions) = std::sync::mpsc::sync_channel::<Reconstruction>(batch);
        let (block_sender, blocks) =
            std::sync::mpsc::sync_channel::<EncodedBlock>(WRITE_QUEUE_BLOCKS);
        // Written blocks go back to the encoder to be filled again (no fresh pages).
        let (recycle, recycled) = std::sync::mpsc::channel::<EncodedBlock>();
        let mut writer = writer;
        let encoding = scope.spawn(move || -> Result<()> {
            for r in reconstructions {
                encoder.encode(&r, &mut || recycled.try_recv().ok(), &mut |block| {
                    block_sender.send(block).map_err(|_| stopped())
                })?;
            }
            Ok(())
        });
        let writing = scope.spawn(move || -> Result<()> {
            for block in blocks {
                writer.write_block(&block)?;
                let _ = recycle.send(block);
            }
            Ok(())
        });
        let produced = (|| -> Result<()> {
            // What the last batch read of this batch's span (its margins overlap): the
            // end of the last read, and the samples and solutions from this batch's start.
            let mut carried: Option<(Timestamp, Vec<GyroSample>, Vec<CameraFix>)> = None;
            for (g, group) in groups.iter().enumerate() {
                let reading = Instant::now();
                // The batch's span, each chunk read once; the first batch from the start of
                // the file and the last to its end, so that every solution is read.
                let first_batch = g == 0;
                let last_batch = g + 1 == groups.len();
                let from = if first_batch {
                    Timestamp::from_nanos(0)
                } else {
                    group[0].span.0
                };
                let to = if last_batch {
                    Timestamp::from_nanos(u64::MAX)
                } else {
                    group[group.len() - 1].span.1
                };
                let (gyro, batch_fixes) = match carried.take() {
                    // Only the part not read yet; the lists join in time order (all the
                    // carried times ≤ read_to < all the new ones).
                    Some((read_to, mut gyro, mut fixes)) if read_to < to => {
                        let rest = (Timestamp::from_nanos(read_to.as_nanos() + 1), to);
                        let (more_gyro, more_fixes) = read_batch(&log, gyro_topic, &sources, rest)?;
                        gyro.extend(more_gyro);
                        fixes.extend(more_fixes);
                        (gyro, fixes)
                    }
                    _ => read_batch(&log, gyro_topic, &sources, (from, to))?,
                };
                // Refused before anything is filtered: the batch's first invalid solution
                // is the flight's first, as the batches run in time order from time 0.
                for fix in &batch_fixes {
                    crate::filter::inputs::validate_fix(fix)
                        .map_err(|e| filter_error(&args.flight, e))?;
                }
                // Each solution counted by one batch: the one whose cores hold it (the
                // first batch also those before, the last those after).
                let own_from = if first_batch { from } else { group[0].core.0 };
                let own_to = group[group.len() - 1].core.1;
                summary.solutions += batch_fixes
                    .iter()
                    .filter(|f| f.t >= own_from && (last_batch || f.t < own_to))
                    .count();
                timing.read_s += reading.elapsed().as_secs_f64();
                let filtering = Instant::now();
                use rayon::prelude::*;
                let results: Vec<Result<Reconstruction>> = group
                    .par_iter()
                    .map(|segment| {
                        let inside = |t: Timestamp| t >= segment.span.0 && t <= segment.span.1;
                        let a = gyro.partition_point(|s| s.t < segment.span.0);
                        let b = gyro.partition_point(|s| s.t <= segment.span.1);
                        let seg_fixes: Vec<CameraFix> = batch_fixes
                            .iter()
                            .filter(|f| inside(f.t))
                            .copied()
                            .collect();
                        let inputs = FilterInputs {
                            gyro: &gyro[a..b],
                            fixes: &seg_fixes,
                            model: &model,
                        };
                        crate::filter::reconstruct(&inputs, &filter_config)
                            .map(|r| core_of(r, segment.core))
                            .map_err(|e| filter_error(&args.flight, e))
                    })
                    .collect();
                if let Some(next) = groups.get(g + 1) {
                    let next_from = next[0].span.0;
                    if next_from <= to {
                        let a = gyro.partition_point(|s| s.t < next_from);
                        let fixes = batch_fixes.iter().filter(|f| f.t >= next_from).copied();
                        carried = Some((to, gyro[a..].to_vec(), fixes.collect()));
                    }
                }
                drop(gyro);
                timing.filter_s += filtering.elapsed().as_secs_f64();
                let writing = Instant::now();
                for result in results {
                    let r = result?;
                    summary.samples += r.averaged.len();
                    summary.solutions_used += r.residuals.iter().filter(|x| !x.rejected).count();
                    summary.rejected += r.residuals.iter().filter(|x| x.rejected).count();
                    summary.gaps += r.gaps.len();
                    summary.restarts += r.gaps.iter().filter(|g| g.restarted).count();
                    report(&args.flight, &r);
                    sender.send(r).map_err(|_| stopped())?;
                }
                timing.write_s += writing.elapsed().as_secs_f64();
                done += group.len() as u64;
                bar.update(done, total);
            }
            Ok(())
        })();
        drop(sender);
        let waiting = Instant::now();
        let join = |thread: std::thread::ScopedJoinHandle<'_, Result<()>>| match thread.join() {
            Ok(result) => result,
            Err(panic) => std::panic::resume_unwind(panic),
        };
        let encoded = join(encoding);
        let written = join(writing);
        timing.write_s += waiting.elapsed().as_secs_f64();
        // The writer's own error first, then the encoder's: a failed send only says that
        // the next stage stopped.
        written.and(encoded).and(produced)
    });
    run?;
    bar.finish();
    if summary.solutions == 0 {
        // Without a fix there is no absolute attitude to integrate from; the unfinished
        // output is discarded (never a file of nothing).
        return Err(Error::NoMessages {
            path: args.flight.clone(),
            topic: sources
                .iter()
                .map(|s| s.topic.clone())
                .collect::<Vec<_>>()
                .join(", "),
            need: "a reconstruction needs star-camera solutions to start from".into(),
        });
    }
    if summary.solutions >= 4 && summary.rejected * 2 > summary.solutions {
        eprintln!(
            "warning: {}: {} of {} solutions were rejected by the gate: the gyro orientation angles are probably not calibrated (give them in --config, or calibrate)",
            args.flight.display(),
            summary.rejected,
            summary.solutions
        );
    }
    let writing = Instant::now();
    let mut record = reconstruction_record(&resolved, args, summary.solutions);
    record.insert("samples".into(), summary.samples.to_string());
    record.insert(
        "segment_length_s".into(),
        format_f64(filter_config.segment_length_s),
    );
    record.insert("overlap_s".into(), format_f64(filter_config.overlap_s));
    out.metadata("reconstruction", &record)?;
    if let Some(report) = &config.calibration {
        out.metadata(metadata::CALIBRATION, &report.record())?;
    }
    if !instrument_record.is_empty() {
        out.metadata(metadata::INSTRUMENT, &instrument_record)?;
    }
    out.finish()?;
    timing.write_s += writing.elapsed().as_secs_f64();
    timing.total_s = started.elapsed().as_secs_f64();
    summary.timing = timing;
    Ok(summary)
}

/// Tells about restarts and rejections on stderr.
fn report(path: &Path, r: &Reconstruction) {
    for gap in r.gaps.iter().filter(|g| g.restarted) {
        eprintln!(
            "warning: {}: gyro gap of {:.1} s from {}: the filter restarted after it",
            path.display(),
            gap.duration_s,
            gap.start
        );
    }
    for gap in r.gaps.iter().filter(|g| !g.restarted) {
        eprintln!(
            "note: {}: gyro gap of {:.2} s from {}, propagated across",
            path.display(),
            gap.duration_s,
            gap.start
        );
    }
    for x in &r.rejections {
        eprintln!(
            "note: solution of camera {} at {} rejected by the {:?} gate (χ² {:.1})",
            x.camera, x.t, x.pass, x.chi2
        );
    }
}

/// The `reconstruction` record: which inputs, angles, gains and lag were used.
fn reconstruction_record(resolved: &ResolvedBox, args: &Args, solutions: usize) -> Record {
    let mut r = Record::new();
    let id = resolved.gyro_box;
    r.insert("input".into(), args.flight.display().to_string());
    r.insert("gyro_box".into(), id.letter().into());
    r.insert(
        "cameras".into(),
        match args.camera {
            CameraChoice::Zero => "0".into(),
            CameraChoice::One => "1".into(),
            CameraChoice::Both => "0,1".into(),
        },
    );
    r.insert("solutions".into(), solutions.to_string());
    r.insert(
        gyro_box_key(id, "misalignment_rad"),
        format_array(&resolved.geometry.misalignment.to_array()),
    );
    r.insert(
        gyro_box_key(id, "rotation_rad"),
        format_array(&resolved.geometry.rotation.to_array()),
    );
    r.insert(gyro_box_key(id, "gains"), format_array(&resolved.gains));
    r.insert(
        gyro_box_key(id, "readout_lag_s"),
        format_f64(resolved.readout_lag_s),
    );
    r.insert(
        gyro_box_key(id, "white_noise_rad_s"),
        format_f64(resolved.white_noise_rad_s),
    );
    let (name, q) = match resolved.bias_model {
        BiasModel::None => ("none", None),
        BiasModel::RandomWalk {
            sigma_rad_s_per_sqrt_s,
        } => ("random_walk", Some(sigma_rad_s_per_sqrt_s)),
    };
    r.insert(gyro_box_key(id, "bias_model"), name.into());
    if let Some(q) = q {
        r.insert(
            gyro_box_key(id, "bias_random_walk_rad_s_per_sqrt_s"),
            format_f64(q),
        );
    }
    r
}

fn estimate_msg(e: &crate::filter::Estimate) -> AttitudeEstimateMsg {
    AttitudeEstimateMsg {
        ra_rad: e.attitude.ra_rad,
        dec_rad: e.attitude.dec_rad,
        roll_rad: e.attitude.roll_rad,
        sigma_ra_rad: e.sigma_ra_rad,
        sigma_dec_rad: e.sigma_dec_rad,
        sigma_roll_rad: e.sigma_roll_rad,
    }
}

/// Averaged samples per encoded block (a block is ~3 MB of JSON).
const BLOCK_SAMPLES: usize = 1 << 14;

/// Blocks queued between the encoding and the writer thread (bounds the memory).
const WRITE_QUEUE_BLOCKS: usize = 8;

/// The output channel a pre-encoded message goes to.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
enum Slot {
    Averaged,
    Tf,
    Forward,
    Backward,
    Bias,
    Residuals,
}

/// Messages encoded ahead of writing, in write order: their JSON back to back, and for
/// each its channel, log time (= publish time) and where its bytes end.
pub struct EncodedBlock {
    bytes: Vec<u8>,
    entries: Vec<(Slot, Timestamp, usize)>,
}

impl EncodedBlock {
    fn with_capacity(messages: usize) -> Self {
        EncodedBlock {
            bytes: Vec::with_capacity(messages * 200),
            entries: Vec::with_capacity(messages),
        }
    }

    fn push<M: crate::io::WireMessage>(&mut self, slot: Slot, t: Timestamp, m: &M) -> Result<()> {
        crate::io::writer::encode(&mut self.bytes, t, m)?;
        self.entries.push((slot, t, self.bytes.len()));
        Ok(())
    }
}

/// Encodes reconstructions into [`EncodedBlock`]s for a [`ReconstructionWriter`] (on
/// another thread than the writing): the averaged stream (and `/tf`) in blocks, the
/// decimated streams after it.
#[derive(Clone, Debug)]
pub struct ReconstructionEncoder {
    tf_every: usize,
    samples: usize,
}

impl ReconstructionEncoder {
    /// Encodes one (segment's) reconstruction — call in time order — handing the blocks to
    /// `sink` in write order: per channel, the order and sequence numbers of writing the
    /// messages one by one.
    /// `spare` may hand back written blocks to fill again.
    pub fn encode(
        &mut self,
        r: &Reconstruction,
        spare: &mut dyn FnMut() -> Option<EncodedBlock>,
        sink: &mut dyn FnMut(EncodedBlock) -> Result<()>,
    ) -> Result<()> {
        let mut block = || {
            let mut b = spare().unwrap_or_else(|| EncodedBlock::with_capacity(BLOCK_SAMPLES));
            b.bytes.clear();
            b.entries.clear();
            b
        };
        for (b, samples) in r.averaged.chunks(BLOCK_SAMPLES).enumerate() {
            let mut out = block();
            self.encode_averaged(&mut out, samples, self.samples + b * BLOCK_SAMPLES)?;
            sink(out)?;
        }
        self.samples += r.averaged.len();
        let mut tail = block();
        for e in &r.forward {
            tail.push(Slot::Forward, e.t, &estimate_msg(e))?;
        }
        for e in &r.backward {
            tail.push(Slot::Backward, e.t, &estimate_msg(e))?;
        }
        let backward_by_time: BTreeMap<Timestamp, &crate::filter::BiasEstimate> =
            r.bias_backward.iter().map(|b| (b.t, b)).collect();
        for f in &r.bias_forward {
            let Some(b) = backward_by_time.get(&f.t) else {
                continue;
            };
            let msg = GyroBiasMsg {
                forward_rad_s: f.bias_rad_s.into(),
                forward_sigma_rad_s: f.sigma_rad_s.into(),
                backward_rad_s: b.bias_rad_s.into(),
                backward_sigma_rad_s: b.sigma_rad_s.into(),
            };
            tail.push(Slot::Bias, f.t, &msg)?;
        }
        for res in &r.residuals {
            tail.push(Slot::Residuals, res.t, &residual_msg(res))?;
        }
        sink(tail)
    }

    /// The averaged messages of `block`, whose first is sample `first` of the flight,
    /// with a `/tf` message at every `tf_every`-th sample.
    fn encode_averaged(
        &self,
        out: &mut EncodedBlock,
        block: &[crate::filter::Estimate],
        first: usize,
    ) -> Result<()> {
        for (i, e) in block.iter().enumerate() {
            out.push(Slot::Averaged, e.t, &estimate_msg(e))?;
            if (first + i).is_multiple_of(self.tf_every) {
                let q = e.attitude.to_quaternion();
                let msg = FrameTransformMsg {
                    timestamp: e.t.into(),
                    parent_frame_id: "equatorial".into(),
                    child_frame_id: "camera".into(),
                    translation: FoxgloveVector3::default(),
                    rotation: FoxgloveQuaternion {
                        x: q.i,
                        y: q.j,
                        z: q.k,
                        w: q.w,
                    },
                };
                out.push(Slot::Tf, e.t, &msg)?;
            }
        }
        Ok(())
    }
}

fn residual_msg(res: &crate::filter::Residual) -> ResidualMsg {
    let f = |g: fn(&crate::filter::SkyInnovation) -> f64| res.fwd.as_ref().map(g);
    let b = |g: fn(&crate::filter::SkyInnovation) -> f64| res.bwd.as_ref().map(g);
    ResidualMsg {
        camera: res.camera,
        dt_prev_s: res.dt_prev_s,
        dt_next_s: res.dt_next_s,
        rejected: res.rejected,
        fwd_ddec_rad: f(|i| i.ddec_rad),
        fwd_dxdec_rad: f(|i| i.dxdec_rad),
        fwd_droll_rad: f(|i| i.droll_rad),
        fwd_sigma_ddec_rad: f(|i| i.sigma_ddec_rad),
        fwd_sigma_dxdec_rad: f(|i| i.sigma_dxdec_rad),
        fwd_sigma_droll_rad: f(|i| i.sigma_droll_rad),
        bwd_ddec_rad: b(|i| i.ddec_rad),
        bwd_dxdec_rad: b(|i| i.dxdec_rad),
        bwd_droll_rad: b(|i| i.droll_rad),
        bwd_sigma_ddec_rad: b(|i| i.sigma_ddec_rad),
        bwd_sigma_dxdec_rad: b(|i| i.sigma_dxdec_rad),
        bwd_sigma_droll_rad: b(|i| i.sigma_droll_rad),
    }
}

/// The output channels of a reconstruction, written a segment at a time.
pub struct ReconstructionWriter<'a> {
    out: &'a mut LogWriter,
    encoder: ReconstructionEncoder,
    averaged: Channel<AttitudeEstimateMsg>,
    tf: Channel<FrameTransformMsg>,
    forward: Channel<AttitudeEstimateMsg>,
    backward: Channel<AttitudeEstimateMsg>,
    bias: Channel<GyroBiasMsg>,
    residuals: Channel<ResidualMsg>,
}

impl<'a> ReconstructionWriter<'a> {
    /// Adds the channels to `out`.
    pub fn new(out: &'a mut LogWriter, tf_interval_s: f64) -> Result<Self> {
        Ok(ReconstructionWriter {
            averaged: out.channel(topics::RECONSTRUCTION_ATTITUDE)?,
            tf: out.channel(topics::TF)?,
            forward: out.channel(topics::RECONSTRUCTION_FORWARD)?,
            backward: out.channel(topics::RECONSTRUCTION_BACKWARD)?,
            bias: out.channel(topics::RECONSTRUCTION_GYRO_BIAS)?,
            residuals: out.channel(topics::RECONSTRUCTION_RESIDUALS)?,
            encoder: ReconstructionEncoder {
                tf_every: ((tf_interval_s * SENSOR_RATE_HZ).round() as usize).max(1),
                samples: 0,
            },
            out,
        })
    }

    /// An encoder for this writer, for encoding on other threads: its blocks go to
    /// [`write_block`](Self::write_block) in the order made. Do not mix with
    /// [`write`](Self::write).
    pub fn encoder(&self) -> ReconstructionEncoder {
        self.encoder.clone()
    }

    /// Writes one (segment's) reconstruction; call in time order.
    pub fn write(&mut self, r: &Reconstruction) -> Result<()> {
        let mut encoder = self.encoder.clone();
        let mut blocks = Vec::new();
        encoder.encode(r, &mut || None, &mut |b| {
            blocks.push(b);
            Ok(())
        })?;
        self.encoder = encoder;
        blocks.iter().try_for_each(|b| self.write_block(b))
    }

    /// Writes a block from [`encoder`](Self::encoder)'s encoding.
    pub fn write_block(&mut self, block: &EncodedBlock) -> Result<()> {
        let out = &mut *self.out;
        let mut start = 0;
        for &(slot, t, end) in &block.entries {
            let data = &block.bytes[start..end];
            start = end;
            match slot {
                Slot::Averaged => out.write_encoded(&mut self.averaged, t, t, data)?,
                Slot::Tf => out.write_encoded(&mut self.tf, t, t, data)?,
                Slot::Forward => out.write_encoded(&mut self.forward, t, t, data)?,
                Slot::Backward => out.write_encoded(&mut self.backward, t, t, data)?,
                Slot::Bias => out.write_encoded(&mut self.bias, t, t, data)?,
                Slot::Residuals => out.write_encoded(&mut self.residuals, t, t, data)?,
            }
        }
        Ok(())
    }
}
