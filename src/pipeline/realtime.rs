//! `realtime`: the in-flight real-time attitude from every sensor (paper §2 and fig. 2).
//!
//! Reads the gyro box, coarse sensors, GPS and star-camera solutions of a flight log and
//! the pre-flight knowledge in its `instrument` record, runs the causal estimator
//! sample by sample, and writes `/realtime/attitude` and `/realtime/sensor/<name>`.
//! With the truth of a simulated flight (its `/truth/horizontal` and `/truth/attitude`)
//! it also reports each sensor's stream against the truth (fig. 2) and the real-time
//! error against the 0.5° requirement, with and without the star cameras.

use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::error::{Error, Result};
use crate::io::config_file::ConfigText;
use crate::io::convert;
use crate::io::instrument::Instrument;
use crate::io::messages::{
    AttitudeMsg, CoarseReadingMsg, GpsPositionMsg, GyroRatesMsg, HorizontalAttitudeMsg,
    RealtimeAttitudeMsg, RealtimeSensorMsg, StarCameraSolutionMsg,
};
use crate::io::metadata::{self, Record, RecordReader, format_array, format_f64};
use crate::io::topics;
use crate::io::writer::Channel;
use crate::io::{LogFile, LogWriter, Provenance};
use crate::model::sensor::CoarseSensorKind;
use crate::model::units::{rad_to_arcsec, rad_to_deg};
use crate::pipeline::progress::Progress;
use crate::realtime::channel::Angle;
use crate::realtime::config::Preflight;
use crate::realtime::estimator::{RealtimeEstimator, SensorId};
use crate::realtime::frame::GpsStatus;
use crate::realtime::replay::{FlightInputs, replay};
use crate::realtime::report::{Evaluator, Reference, Report};

pub use crate::realtime::config::RealtimeConfig as Config;
pub use crate::realtime::report::render_text;

/// Name of the metadata record `realtime` writes: the offsets it ended with.
pub const REALTIME_RECORD: &str = "realtime";

/// What a real-time run does, checked by [`RealtimeOptions::new`].
#[derive(Clone, Debug)]
pub struct RealtimeOptions {
    /// The estimator's config.
    pub config: Config,
    /// The file the config came from, if any (recorded as an input).
    pub config_path: Option<PathBuf>,
    /// Where to write `/realtime/…` (none: the report alone).
    pub output: Option<PathBuf>,
    /// Report against the flight's truth (a simulated flight).
    pub truth: bool,
    /// Seconds left out of the report at the start.
    pub warmup_s: f64,
    /// Show a progress bar.
    pub progress: bool,
}

impl RealtimeOptions {
    /// Checks that there is something to do (an output or the truth report) and that the
    /// warm-up is a time.
    pub fn new(
        config: Config,
        config_path: Option<PathBuf>,
        output: Option<PathBuf>,
        truth: bool,
        warmup_s: f64,
        progress: bool,
    ) -> Result<Self> {
        if output.is_none() && !truth {
            return Err(Error::Config {
                field: "--output".into(),
                reason: "required (or --truth for the report alone)".into(),
            });
        }
        if !(warmup_s.is_finite() && warmup_s >= 0.0) {
            return Err(Error::Config {
                field: "--warmup".into(),
                reason: format!(
                    "must be ≥ 0 seconds, got {}",
                    crate::validate::Readable(warmup_s)
                ),
            });
        }
        Ok(RealtimeOptions {
            config,
            config_path,
            output,
            truth,
            warmup_s,
            progress,
        })
    }
}

/// Reads a real-time config file (as `--print-config` prints) over the defaults; errors
/// name the file and the field.
pub fn load_config(path: &Path) -> Result<Config> {
    Config::from_config_text(&ConfigText::read(path)?).map_err(|e| match e {
        Error::Config { field, reason } => Error::Config {
            field: format!("{}: {field}", path.display()),
            reason,
        },
        other => other,
    })
}

/// What a real-time run found.
pub struct RealtimeOutcome {
    /// The counts, times, offsets and fits.
    pub summary: Summary,
    /// What the settings noted (e.g. a pre-flight value missing from the log).
    pub notes: Vec<String>,
    /// With the truth: with and without the star cameras.
    pub reports: Vec<Report>,
}

/// Runs the estimator over the flight at `flight`, writing the output if asked.
pub fn realtime(flight: &Path, options: &RealtimeOptions) -> Result<RealtimeOutcome> {
    let config = &options.config;
    let config_json = serde_json::to_string_pretty(config).map_err(|e| Error::Config {
        field: "config".into(),
        reason: e.to_string(),
    })?;
    let started = Instant::now();
    let log = LogFile::open(flight)?;
    let preflight = read_preflight(&log, config)?;
    let settings = config.settings(&preflight)?;
    let inputs = load_inputs(&log, config)?;
    let reference = if options.truth {
        Some(read_truth(&log)?)
    } else {
        None
    };
    let loaded_s = started.elapsed().as_secs_f64();

    let mut estimator = RealtimeEstimator::new(settings.clone())?;
    let mut evaluator = reference
        .as_ref()
        .map(|r| Evaluator::new(r.clone(), options.warmup_s));
    let mut bar = Progress::new("realtime", options.progress);
    let total = inputs.gyro.len() as u64;
    let run_started = Instant::now();
    match &options.output {
        Some(output) => {
            let inputs_paths: Vec<&Path> = std::iter::once(flight)
                .chain(options.config_path.iter().map(PathBuf::as_path))
                .collect();
            let mut writer = LogWriter::create(
                output,
                &inputs_paths,
                Provenance::from_env(config_json, None),
            )?;
            let mut sink = RealtimeSink::new(&mut writer, config)?;
            replay(&inputs, &mut estimator, |e| {
                if let Some(ev) = evaluator.as_mut() {
                    ev.observe(e);
                }
                if sink.samples.is_multiple_of(4096) {
                    bar.update(sink.samples, total);
                }
                sink.write(e)
            })?;
            drop(sink);
            writer.metadata(REALTIME_RECORD, &final_record(&estimator))?;
            writer.finish()?;
        }
        None => {
            let mut done = 0u64;
            replay(&inputs, &mut estimator, |e| -> Result<()> {
                if let Some(ev) = evaluator.as_mut() {
                    ev.observe(e);
                }
                done += 1;
                if done.is_multiple_of(4096) {
                    bar.update(done, total);
                }
                Ok(())
            })?;
        }
    }
    bar.finish();
    let run_s = run_started.elapsed().as_secs_f64();

    // The report covers both cases: the other one runs in memory.
    let mut reports = Vec::new();
    if let (Some(reference), Some(evaluator)) = (&reference, &evaluator) {
        let mut other_settings = settings.clone();
        other_settings.use_star_cameras = !settings.use_star_cameras;
        let mut other = RealtimeEstimator::new(other_settings)?;
        let mut other_evaluator = Evaluator::new(reference.clone(), options.warmup_s);
        replay(&inputs, &mut other, |e| -> Result<()> {
            other_evaluator.observe(e);
            Ok(())
        })?;
        let (with, without) = if settings.use_star_cameras {
            (evaluator, &other_evaluator)
        } else {
            (&other_evaluator, evaluator)
        };
        reports.push(with.report("with star cameras", "truth"));
        reports.push(without.report("without star cameras", "truth"));
    }
    let summary = Summary::new(
        &estimator,
        &inputs,
        loaded_s,
        run_s,
        options.output.as_deref(),
    );
    Ok(RealtimeOutcome {
        summary,
        notes: settings.notes,
        reports,
    })
}

/// What the log's `instrument` record knew before flight, for the configured box.
pub fn read_preflight(log: &LogFile, config: &Config) -> Result<Preflight> {
    let Some(record) = log.metadata(metadata::INSTRUMENT)? else {
        return Ok(Preflight::default());
    };
    let instrument = Instrument::from_record(log.path(), metadata::INSTRUMENT, &record)?;
    let id = config.gyro_box_id()?;
    let known = instrument.boxes.get(&id).cloned().unwrap_or_default();
    let reader = RecordReader {
        path: log.path(),
        name: metadata::INSTRUMENT,
        record: &record,
    };
    let mut coarse_offsets_rad = std::collections::BTreeMap::new();
    for kind in CoarseSensorKind::ALL {
        if let Some(offset) = reader.f64(&format!("coarse.{}.offset_rad", kind.name()))? {
            coarse_offsets_rad.insert(kind.name().to_string(), offset);
        }
    }
    Ok(Preflight {
        gains: known.gains,
        readout_lag_s: known.readout_lag_s,
        white_noise_rad_s_per_sqrt_hz: known
            .white_noise_density(&format!("gyro_box.{id}"))
            .map_err(|reason| Error::Metadata {
                path: log.path().to_path_buf(),
                record: metadata::INSTRUMENT.into(),
                key: format!("gyro_box.{id}.white_noise_rad_s_per_sqrt_hz"),
                reason,
            })?,
        bias_random_walk_rad_s_per_sqrt_s: known.bias_random_walk_rad_s_per_sqrt_s,
        coarse_offsets_rad,
        camera_alignment_rad: instrument.camera_alignment_rad,
    })
}

/// The estimator's inputs from a flight log, each list in time order.
pub fn load_inputs(log: &LogFile, config: &Config) -> Result<FlightInputs> {
    let id = config.gyro_box_id()?;
    let gyro_topic = topics::gyro(id);
    let present = log.topics()?;
    let gyro = log.require_topic::<GyroRatesMsg>(
        gyro_topic,
        "the gyro box of the config's `gyro.gyro_box`; choose the other with {\"gyro\": {\"gyro_box\": \"B\"}}",
    )?;
    let mut inputs = FlightInputs::default();
    for m in &gyro {
        let sample = convert::gyro_sample(log.path(), gyro_topic, m.log_time, &m.message)?;
        inputs.gyro.push((sample.t, sample.rate_rad_s.into()));
    }
    for kind in CoarseSensorKind::ALL {
        if !present.contains(topics::coarse(kind)) {
            continue;
        }
        let topic = topics::coarse(kind);
        for m in log.read_topic::<CoarseReadingMsg>(topic, None)? {
            let reading = convert::coarse_reading(log.path(), topic, m.log_time, &m.message)?;
            inputs.coarse.push((m.log_time, kind, reading));
        }
    }
    if present.contains(topics::GPS) {
        for m in log.read_topic::<GpsPositionMsg>(topics::GPS, None)? {
            let observer = convert::gps_observer(log.path(), topics::GPS, m.log_time, &m.message)?;
            inputs.gps.push((m.log_time, observer));
        }
    }
    for camera in 0..8 {
        let topic = topics::star_camera_solution(camera);
        if !present.contains(&topic) {
            continue;
        }
        for m in log.read_topic::<StarCameraSolutionMsg>(&topic, None)? {
            inputs.star.push(convert::star_camera_solution(
                log.path(),
                &topic,
                camera,
                &m,
            )?);
        }
    }
    inputs.sort();
    Ok(inputs)
}

/// The truth of a simulated flight as the report's reference.
pub fn read_truth(log: &LogFile) -> Result<Reference> {
    let hint = "--truth needs a simulated flight (gyrostar simulate writes the truth)";
    let horizontal = log
        .require_topic::<HorizontalAttitudeMsg>(topics::TRUTH_HORIZONTAL, hint)?
        .into_iter()
        .map(|m| (m.log_time, m.message.az_rad, m.message.el_rad))
        .collect();
    let equatorial = log
        .require_topic::<AttitudeMsg>(topics::TRUTH_ATTITUDE, hint)?
        .into_iter()
        .map(|m| (m.log_time, m.message.ra_rad, m.message.dec_rad))
        .collect();
    Ok(Reference {
        horizontal,
        equatorial,
    })
}

/// The offsets the run ended with, as the `realtime` metadata record.
fn final_record(estimator: &RealtimeEstimator) -> Record {
    let mut record = Record::new();
    for id in SensorId::ALL {
        if id == SensorId::StarCameras {
            continue;
        }
        for (angle, suffix) in [(Angle::Azimuth, "az"), (Angle::Elevation, "el")] {
            let Some(offset) = estimator.offset(id, angle) else {
                continue;
            };
            if offset.updates == 0 && angle != id.primary() {
                continue;
            }
            let key = |q: &str| format!("coarse.{}.{q}", id.name());
            if angle == id.primary()
                && let Some(s) = id.coarse().and_then(|k| estimator.settings().sensor(k))
            {
                record.insert(
                    key(&format!("{suffix}_offset_preflight_rad")),
                    format_f64(s.offset_rad),
                );
            }
            record.insert(
                key(&format!("{suffix}_offset_rad")),
                format_f64(offset.value_rad),
            );
            record.insert(
                key(&format!("{suffix}_offset_sigma_rad")),
                format_f64(offset.variance_rad2.sqrt()),
            );
            record.insert(
                key(&format!("{suffix}_offset_updates")),
                offset.updates.to_string(),
            );
        }
    }
    if let Some(fit) = estimator.gyro_fit() {
        for (i, angle) in ["az", "el"].iter().enumerate() {
            record.insert(
                format!("gyro_fit.{angle}"),
                format_array(&fit.parameters()[i]),
            );
        }
        record.insert("gyro_fit.pairs".into(), fit.updates.to_string());
    }
    let c = estimator.counters();
    record.insert(
        "star_cameras.solutions_used".into(),
        c.star_solutions_used.to_string(),
    );
    record.insert("samples".into(), c.samples.to_string());
    record
}

/// Writes the estimator's output to MCAP channels.
struct RealtimeSink<'a> {
    log: &'a mut LogWriter,
    attitude: Channel<RealtimeAttitudeMsg>,
    sensors: Vec<(SensorId, Channel<RealtimeSensorMsg>)>,
    attitude_every: u64,
    sensor_every: u64,
    samples: u64,
}

impl<'a> RealtimeSink<'a> {
    fn new(log: &'a mut LogWriter, config: &Config) -> Result<Self> {
        let attitude = log.channel(topics::REALTIME_ATTITUDE)?;
        let mut sensors = Vec::new();
        for id in SensorId::ALL {
            let enabled = match id.coarse() {
                Some(kind) => config.sensor(kind).enabled,
                None => config.use_star_cameras,
            };
            if enabled {
                sensors.push((id, log.channel(&topics::realtime_sensor(id.name()))?));
            }
        }
        Ok(RealtimeSink {
            log,
            attitude,
            sensors,
            attitude_every: config.output.attitude_every_samples,
            sensor_every: config.output.sensor_every_samples,
            samples: 0,
        })
    }

    fn write(&mut self, estimator: &RealtimeEstimator) -> Result<()> {
        let k = self.samples;
        self.samples += 1;
        let e = estimator.estimate();
        let t = e.t;
        if k.is_multiple_of(self.attitude_every)
            && let Some(h) = &e.horizontal
        {
            let msg = RealtimeAttitudeMsg {
                az_rad: h.az_rad,
                el_rad: h.el_rad,
                sigma_az_rad: h.sigma_az_rad,
                sigma_el_rad: h.sigma_el_rad,
                horizontal_roll_rad: h.roll_rad,
                ra_rad: e.equatorial.map(|q| q.ra_rad),
                dec_rad: e.equatorial.map(|q| q.dec_rad),
                sigma_ra_rad: e.equatorial.map(|q| q.sigma_ra_rad),
                sigma_dec_rad: e.equatorial.map(|q| q.sigma_dec_rad),
                gps: e.gps.as_str().to_string(),
                gps_age_s: e.gps_age_s,
                sensors_used: e.used.iter().map(|id| id.name().to_string()).collect(),
            };
            self.log.write(&mut self.attitude, t, t, &msg)?;
        }
        if k.is_multiple_of(self.sensor_every) {
            for (id, channel) in &mut self.sensors {
                let az = estimator.channel(*id, Angle::Azimuth);
                let el = estimator.channel(*id, Angle::Elevation);
                if az.is_none() && el.is_none() {
                    continue;
                }
                let offset = |v: Option<crate::realtime::estimator::ChannelView>| {
                    v.filter(|_| *id != SensorId::StarCameras)
                };
                let age = [az, el]
                    .iter()
                    .flatten()
                    .map(|v| v.age_s)
                    .fold(f64::INFINITY, f64::min);
                let msg = RealtimeSensorMsg {
                    sensor: id.name().to_string(),
                    az_rad: az.map(|v| v.value_rad),
                    sigma_az_rad: az.map(|v| v.sigma_rad),
                    offset_az_rad: offset(az).map(|v| v.offset_rad),
                    sigma_offset_az_rad: offset(az).map(|v| v.offset_sigma_rad),
                    el_rad: el.map(|v| v.value_rad),
                    sigma_el_rad: el.map(|v| v.sigma_rad),
                    offset_el_rad: offset(el).map(|v| v.offset_rad),
                    sigma_offset_el_rad: offset(el).map(|v| v.offset_sigma_rad),
                    working: [az, el].iter().flatten().any(|v| v.working),
                    used: [az, el].iter().flatten().any(|v| v.used),
                    reading_age_s: age.is_finite().then_some(age),
                };
                self.log.write(channel, t, t, &msg)?;
            }
        }
        Ok(())
    }
}

/// What a run did.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Summary {
    pub samples: u64,
    pub start: Option<String>,
    pub end: Option<String>,
    pub output: Option<String>,
    pub load_s: f64,
    pub run_s: f64,
    pub samples_per_s: f64,
    pub counters: crate::realtime::estimator::Counters,
    pub gps_dropouts: u64,
    /// The dropouts: last fix before, first fix after (ISO 8601).
    pub gps_dropout_intervals: Vec<(String, String)>,
    /// Whether the log ends in a dropout (since this last fix).
    pub gps_dropout_at_end: Option<String>,
    /// Each coarse sensor's offset (its first angle) before and after the flight.
    pub offsets: Vec<OffsetSummary>,
    /// The in-flight gyro fit at the end, per angle.
    pub gyro_fit: Option<[GyroFitSummary; 2]>,
}

/// A coarse sensor's offset to the star cameras.
#[derive(Clone, Debug, serde::Serialize)]
pub struct OffsetSummary {
    pub sensor: String,
    pub preflight_deg: f64,
    pub final_deg: f64,
    pub sigma_deg: f64,
    /// Star-camera re-measurements used.
    pub updates: u64,
}

/// One angle of the in-flight gyro fit (`realtime::gyro_fit`): the true increment is
/// `(1 + gain)·Δown + cross_coupling·Δother + bias·Δt`. The σ's are of each parameter
/// alone; on a motion about one axis they are strongly correlated and far better known
/// together, along the motion.
#[derive(Clone, Debug, serde::Serialize)]
pub struct GyroFitSummary {
    pub angle: String,
    pub gain: f64,
    pub gain_sigma: f64,
    pub cross_coupling: f64,
    pub cross_coupling_sigma: f64,
    pub bias_rad_s: f64,
    pub bias_sigma_rad_s: f64,
    /// Pairs of solutions used.
    pub pairs: u64,
}

impl Summary {
    /// The summary of a run.
    fn new(
        estimator: &RealtimeEstimator,
        inputs: &FlightInputs,
        load_s: f64,
        run_s: f64,
        output: Option<&Path>,
    ) -> Self {
        let mut offsets = Vec::new();
        for id in SensorId::ALL {
            let Some(kind) = id.coarse() else { continue };
            let (Some(offset), Some(s)) = (
                estimator.offset(id, id.primary()),
                estimator.settings().sensor(kind),
            ) else {
                continue;
            };
            offsets.push(OffsetSummary {
                sensor: id.name().to_string(),
                preflight_deg: rad_to_deg(s.offset_rad),
                final_deg: rad_to_deg(offset.value_rad),
                sigma_deg: rad_to_deg(offset.variance_rad2.sqrt()),
                updates: offset.updates,
            });
        }
        let samples = estimator.counters().samples;
        Summary {
            samples,
            start: inputs.gyro.first().map(|(t, _)| t.to_string()),
            end: inputs.gyro.last().map(|(t, _)| t.to_string()),
            output: output.map(|p| p.display().to_string()),
            load_s,
            run_s,
            samples_per_s: samples as f64 / run_s.max(1e-9),
            counters: estimator.counters().clone(),
            gps_dropouts: estimator.gps().dropouts,
            gps_dropout_intervals: estimator
                .gps()
                .dropout_intervals
                .iter()
                .map(|(a, b)| (a.to_string(), b.to_string()))
                .collect(),
            gps_dropout_at_end: (estimator.estimate().gps == GpsStatus::DeadReckoning)
                .then(|| estimator.gps().last_fix().map(|t| t.to_string()))
                .flatten(),
            offsets,
            gyro_fit: estimator.gyro_fit().map(|f| {
                let (values, sigmas) = (f.parameters(), f.parameter_sigmas());
                [0, 1].map(|i| GyroFitSummary {
                    angle: ["az", "el"][i].to_string(),
                    gain: values[i][0],
                    gain_sigma: sigmas[i][0],
                    cross_coupling: values[i][1],
                    cross_coupling_sigma: sigmas[i][1],
                    bias_rad_s: values[i][2],
                    bias_sigma_rad_s: sigmas[i][2],
                    pairs: f.updates,
                })
            }),
        }
    }

    /// The summary for people.
    pub fn text(&self) -> String {
        let c = &self.counters;
        let mut out = format!(
            "realtime: {} samples ({} → {}), {}read in {:.1} s, run in {:.1} s ({:.0} samples/s)\n",
            self.samples,
            self.start.as_deref().unwrap_or("-"),
            self.end.as_deref().unwrap_or("-"),
            self.output
                .as_ref()
                .map(|o| format!("into {o}, "))
                .unwrap_or_default(),
            self.load_s,
            self.run_s,
            self.samples_per_s,
        );
        out += &format!(
            "  star cameras: {} solutions used, {} late, {} before any position, {} ignored; offsets re-measured {} times\n",
            c.star_solutions_used,
            c.star_solutions_late,
            c.star_solutions_without_position,
            c.star_solutions_ignored,
            c.offset_updates
        );
        out += &format!(
            "  coarse readings: {} ({} invalid, {} rejected); GPS dropouts: {}\n",
            c.coarse_readings, c.coarse_invalid, c.coarse_rejected, self.gps_dropouts
        );
        for (from, to) in &self.gps_dropout_intervals {
            out += &format!("  GPS dropout: no fix from {from} to {to} (dead reckoning)\n");
        }
        if let Some(from) = &self.gps_dropout_at_end {
            out += &format!("  GPS dropout: no fix since {from} to the end (dead reckoning)\n");
        }
        if let Some(fit) = &self.gyro_fit {
            for f in fit {
                out += &format!(
                    "  gyro fit {} ({} pairs of solutions, {} refused; σ's alone, correlated): gain {:+.4} ± {:.4}, \
                     cross-coupling {:+.4} ± {:.4}, bias {:+.2} ± {:.2}″/s\n",
                    f.angle,
                    f.pairs,
                    c.gyro_fit_rejected,
                    f.gain,
                    f.gain_sigma,
                    f.cross_coupling,
                    f.cross_coupling_sigma,
                    rad_to_arcsec(f.bias_rad_s),
                    rad_to_arcsec(f.bias_sigma_rad_s)
                );
            }
        }
        for o in &self.offsets {
            out += &format!(
                "  offset {:<18} pre-flight {:>7.3}°, now {:>7.3}° ± {:.3}° ({} re-measurements)\n",
                o.sensor, o.preflight_deg, o.final_deg, o.sigma_deg, o.updates
            );
        }
        out
    }
}
