//! `simulate`: a flight into MCAP (paper §5) — the config from a preset, a file and the
//! command's choices, a recorded parent or triggers if asked, and the simulator's
//! messages written to the catalogue's channels.

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::io::config_file::ConfigText;
use crate::io::convert;
use crate::io::detector_times::{TimeReader, TimeSpec};
use crate::io::messages::{
    AttitudeMsg, CoarseReadingMsg, FrameTransformMsg, GpsPositionMsg, GyroBiasTruthMsg,
    GyroRatesMsg, HorizontalAttitudeMsg, LocationFixMsg, StarCameraSolutionMsg,
    StarCameraTriggerMsg,
};
use crate::io::metadata;
use crate::io::topics::{self, GyroBoxId};
use crate::io::writer::{Channel, WriterOptions};
use crate::io::{LogFile, LogWriter, Provenance};
use crate::model::astro::{HorizontalPointing, Observer};
use crate::model::attitude::Attitude;
use crate::model::sensor::CoarseReading;
use crate::model::time::Timestamp;
use crate::model::units::rad_to_deg;
use crate::pipeline::progress::Progress;
use crate::sim::config::SimConfig;
pub use crate::sim::config::{DEFAULT_PRESET, SimConfig as Config, parse_duration_s};
pub use crate::sim::flight::SimSummary;
use crate::sim::flight::{FlightSink, SimInputs, simulate};
use crate::sim::recorded::{RecordedAttitude, ReplayedTriggers};
use crate::sim::star_camera::Solution;

/// What to simulate, as the command gives it: a preset, a config file over it, the
/// flags over both, and the logs to take a recorded parent or triggers from.
#[derive(Clone, Debug)]
pub struct SimRequest {
    /// Preset: white-noise, full-noise, ld-flight, raster, ground.
    pub preset: String,
    /// A JSON config applied over the preset.
    pub config_path: Option<PathBuf>,
    /// Flight length, s.
    pub duration_s: Option<f64>,
    /// Random seed.
    pub seed: Option<u64>,
    /// Take the parent pointing from an attitude channel of this log (smoothed).
    pub parent_from: Option<PathBuf>,
    /// The attitude channel of `parent_from`.
    pub parent_topic: String,
    /// Moving-average window applied to the `parent_from` attitude, s.
    pub parent_smoothing_s: f64,
    /// Take each camera's image times from this log's `/star_camera/N/trigger` channels.
    pub triggers_from: Option<PathBuf>,
    /// Every truth channel at every gyro sample, over the config's rates.
    pub full_truth: bool,
    /// Also the parent attitude at these times (`/truth/attitude_at_times`).
    pub truth_at: Option<TimeSpec>,
}

impl SimRequest {
    /// The files the simulation reads (recorded as inputs, never overwritten).
    pub fn input_paths(&self) -> Vec<&Path> {
        self.config_path
            .iter()
            .chain(&self.parent_from)
            .chain(&self.triggers_from)
            .map(PathBuf::as_path)
            .chain(self.truth_at.iter().filter_map(|spec| match spec {
                TimeSpec::File { path, .. } => Some(path.as_path()),
                TimeSpec::Rate { .. } => None,
            }))
            .collect()
    }

    /// The config and the recorded inputs, checked.
    pub fn resolve(&self) -> Result<(SimConfig, SimInputs)> {
        let mut config = resolve_config(self)?;
        let inputs = read_inputs(self, &mut config)?;
        Ok((config, inputs))
    }
}

/// Reads the other logs the command was pointed at.
fn read_inputs(args: &SimRequest, config: &mut SimConfig) -> Result<SimInputs> {
    let mut inputs = SimInputs::default();
    if let Some(path) = &args.parent_from {
        let log = LogFile::open(path)?;
        let samples = log.require_topic::<AttitudeMsg>(
            &args.parent_topic,
            "give the attitude channel with --topic",
        )?;
        let attitudes: Vec<(Timestamp, Attitude)> = samples
            .iter()
            .map(|s| {
                convert::attitude(path, &args.parent_topic, s.log_time, &s.message)
                    .map(|a| (s.log_time, a))
            })
            .collect::<Result<_>>()?;
        let recorded = RecordedAttitude::new(&attitudes, args.parent_smoothing_s)?;
        let (first, last) = recorded.span();
        config.start_utc = first.to_string();
        let span_s = last.seconds_since(first);
        config.duration_s = match args.duration_s {
            Some(d) => d.min(span_s),
            None => span_s,
        };
        inputs.parent = Some(recorded);
    }
    if let Some(path) = &args.triggers_from {
        let log = LogFile::open(path)?;
        let topics_present = log.topics()?;
        let mut replays = Vec::new();
        for camera in 0..config.star_cameras {
            let topic = topics::star_camera_trigger(camera);
            let times = if topics_present.contains(&topic) {
                log.read_topic::<StarCameraTriggerMsg>(&topic, None)?
                    .into_iter()
                    .map(|s| s.log_time)
                    .collect()
            } else {
                eprintln!(
                    "warning: {}: no {topic}; camera {camera} takes no images",
                    path.display()
                );
                Vec::new()
            };
            replays.push(ReplayedTriggers::new(times));
        }
        inputs.triggers = Some(replays);
    }
    if let Some(spec) = &args.truth_at {
        let mut reader = TimeReader::open(spec)?;
        loop {
            let block = reader.next_block(1 << 16)?;
            if block.is_empty() {
                break;
            }
            for t in block {
                let t = u64::try_from(t).map_err(|_| Error::Import {
                    origin: reader.origin().to_string(),
                    reason: format!("time {t} ns is before the Unix epoch"),
                })?;
                inputs.truth_at.push(Timestamp::from_nanos(t));
            }
        }
    }
    config.validate()?;
    Ok(inputs)
}

/// Builds the config: the preset, then the file's fields over it, then the flags.
fn resolve_config(args: &SimRequest) -> Result<SimConfig> {
    let mut config = SimConfig::preset(&args.preset)?;
    if let Some(path) = &args.config_path {
        config = merge_config_file(&config, path)?;
    }
    if let Some(d) = args.duration_s {
        config.duration_s = d;
    }
    if let Some(seed) = args.seed {
        config.seed = seed;
    }
    if args.full_truth {
        config.output.full_truth();
    }
    config.validate()?;
    Ok(config)
}

/// Applies a JSON file's fields over `base` (fields absent from the file keep the
/// base's values), with errors naming the file, the line and column in it, and the field.
pub fn merge_config_file(base: &SimConfig, path: &Path) -> Result<SimConfig> {
    let file = ConfigText::read(path)?;
    let overlay = file.parse()?;
    let mut merged = serde_json::to_value(base).map_err(|e| Error::Config {
        field: "(config)".into(),
        reason: e.to_string(),
    })?;
    merge_json(&mut merged, overlay);
    file.decode_merged(merged)
}

/// Lays `overlay`'s fields over `base` (a motion of another kind replacing it whole).
pub(crate) fn merge_json(base: &mut serde_json::Value, overlay: serde_json::Value) {
    match (base, overlay) {
        (serde_json::Value::Object(b), serde_json::Value::Object(o)) => {
            for (key, value) in o {
                // A motion of another kind replaces the motion whole.
                let replace = key == "motion"
                    && b.get(&key).and_then(|m| m.get("kind")) != value.get("kind")
                    && value.get("kind").is_some();
                match b.get_mut(&key) {
                    Some(slot) if !replace => merge_json(slot, value),
                    _ => {
                        b.insert(key, value);
                    }
                }
            }
        }
        (slot, value) => *slot = value,
    }
}

/// Simulates `config` into the MCAP file `output`.
pub fn write_flight(
    config: &SimConfig,
    output: &Path,
    inputs: &[&Path],
    provenance: Provenance,
    show_progress: bool,
) -> Result<crate::sim::flight::SimSummary> {
    write_flight_with(
        config,
        SimInputs::default(),
        output,
        inputs,
        provenance,
        show_progress,
    )
}

/// As [`write_flight`], with a recorded parent or recorded triggers.
pub fn write_flight_with(
    config: &SimConfig,
    sim_inputs: SimInputs,
    output: &Path,
    inputs: &[&Path],
    provenance: Provenance,
    show_progress: bool,
) -> Result<crate::sim::flight::SimSummary> {
    let options = WriterOptions {
        zstd_level: config.output.zstd_level,
        ..WriterOptions::default()
    };
    let mut log = LogWriter::create_with(output, inputs, provenance, options)?;
    let mut sink = McapSink::new(&mut log, config.output.tf_every_samples)?;
    if !sim_inputs.truth_at.is_empty() {
        sink.truth_at = Some(sink.log.channel(topics::TRUTH_ATTITUDE_AT_TIMES)?);
    }
    let mut bar = Progress::new("simulate", show_progress);
    let (summary, records) = simulate(config, sim_inputs, &mut sink, &mut |done, total| {
        bar.update(done, total)
    })?;
    bar.finish();
    drop(sink);
    log.metadata(metadata::TRUTH, &records.truth)?;
    log.metadata(metadata::INSTRUMENT, &records.instrument)?;
    log.finish()?;
    Ok(summary)
}

/// Writes the generator's messages to MCAP channels.
struct McapSink<'a> {
    log: &'a mut LogWriter,
    tf_every: u64,
    samples: u64,
    truth: Channel<AttitudeMsg>,
    truth_at: Option<Channel<AttitudeMsg>>,
    horizontal: Channel<HorizontalAttitudeMsg>,
    tf: Channel<FrameTransformMsg>,
    gps: Channel<GpsPositionMsg>,
    gps_fix: Channel<LocationFixMsg>,
    gyro: [Option<Channel<GyroRatesMsg>>; 2],
    bias: [Option<Channel<GyroBiasTruthMsg>>; 2],
    triggers: Vec<Channel<StarCameraTriggerMsg>>,
    solutions: Vec<Channel<StarCameraSolutionMsg>>,
    coarse: std::collections::BTreeMap<String, Channel<CoarseReadingMsg>>,
}

fn box_index(id: GyroBoxId) -> usize {
    match id {
        GyroBoxId::A => 0,
        GyroBoxId::B => 1,
    }
}

impl<'a> McapSink<'a> {
    fn new(log: &'a mut LogWriter, tf_every: u64) -> Result<Self> {
        Ok(McapSink {
            truth: log.channel(topics::TRUTH_ATTITUDE)?,
            truth_at: None,
            horizontal: log.channel(topics::TRUTH_HORIZONTAL)?,
            tf: log.channel(topics::TF)?,
            gps: log.channel(topics::GPS)?,
            gps_fix: log.channel(topics::GPS_FIX)?,
            gyro: [None, None],
            bias: [None, None],
            triggers: Vec::new(),
            solutions: Vec::new(),
            coarse: Default::default(),
            log,
            tf_every,
            samples: 0,
        })
    }

    fn camera_channels(&mut self, camera: u32) -> Result<()> {
        while self.triggers.len() <= camera as usize {
            let n = self.triggers.len() as u32;
            self.triggers
                .push(self.log.channel(&topics::star_camera_trigger(n))?);
            self.solutions
                .push(self.log.channel(&topics::star_camera_solution(n))?);
        }
        Ok(())
    }
}

impl FlightSink for McapSink<'_> {
    fn truth_attitude(&mut self, t: Timestamp, a: &Attitude) -> Result<()> {
        let msg = AttitudeMsg {
            ra_rad: a.ra_rad,
            dec_rad: a.dec_rad,
            roll_rad: a.roll_rad,
        };
        self.log.write(&mut self.truth, t, t, &msg)?;
        if self.samples.is_multiple_of(self.tf_every) {
            let tf = FrameTransformMsg::equatorial(t, "truth", a);
            self.log.write(&mut self.tf, t, t, &tf)?;
        }
        self.samples += 1;
        Ok(())
    }

    fn truth_attitude_at(&mut self, t: Timestamp, a: &Attitude) -> Result<()> {
        if let Some(channel) = self.truth_at.as_mut() {
            let msg = AttitudeMsg {
                ra_rad: a.ra_rad,
                dec_rad: a.dec_rad,
                roll_rad: a.roll_rad,
            };
            self.log.write(channel, t, t, &msg)?;
        }
        Ok(())
    }

    fn truth_horizontal(&mut self, t: Timestamp, p: &HorizontalPointing) -> Result<()> {
        let msg = HorizontalAttitudeMsg {
            az_rad: p.az_rad,
            el_rad: p.el_rad,
            roll_rad: Some(p.roll_rad),
        };
        self.log.write(&mut self.horizontal, t, t, &msg)
    }

    fn truth_bias(&mut self, id: GyroBoxId, t: Timestamp, bias_rad_s: [f64; 3]) -> Result<()> {
        let i = box_index(id);
        if self.bias[i].is_none() {
            self.bias[i] = Some(self.log.channel(topics::truth_gyro_bias(id))?);
        }
        match self.bias[i].as_mut() {
            Some(ch) => self.log.write(ch, t, t, &GyroBiasTruthMsg { bias_rad_s }),
            None => Ok(()),
        }
    }

    fn gyro(&mut self, id: GyroBoxId, t: Timestamp, rate_rad_s: [f64; 3]) -> Result<()> {
        let i = box_index(id);
        if self.gyro[i].is_none() {
            self.gyro[i] = Some(self.log.channel(topics::gyro(id))?);
        }
        match self.gyro[i].as_mut() {
            Some(ch) => self.log.write(ch, t, t, &GyroRatesMsg { rate_rad_s }),
            None => Ok(()),
        }
    }

    /// The flight computer numbers every reading, so a telemetry gap leaves its
    /// sequence numbers out of `/gyro/<box>` (docs/channels.md, "Time").
    fn gyro_lost(&mut self, id: GyroBoxId, _t: Timestamp) -> Result<()> {
        let i = box_index(id);
        if self.gyro[i].is_none() {
            self.gyro[i] = Some(self.log.channel(topics::gyro(id))?);
        }
        if let Some(ch) = self.gyro[i].as_mut() {
            ch.lost(1);
        }
        Ok(())
    }

    fn gps(&mut self, t: Timestamp, o: &Observer) -> Result<()> {
        let (lat_deg, lon_deg, alt_m) = (rad_to_deg(o.lat_rad), rad_to_deg(o.lon_rad), o.alt_m);
        self.log.write(
            &mut self.gps,
            t,
            t,
            &GpsPositionMsg {
                lat_deg,
                lon_deg,
                alt_m,
            },
        )?;
        let fix = LocationFixMsg::gondola(t, lat_deg, lon_deg, alt_m);
        self.log.write(&mut self.gps_fix, t, t, &fix)
    }

    fn trigger(
        &mut self,
        t: Timestamp,
        camera: u32,
        exposure_s: f64,
        solved: bool,
        reason: &str,
    ) -> Result<()> {
        self.camera_channels(camera)?;
        let msg = StarCameraTriggerMsg {
            camera,
            exposure_s,
            solved,
            reason: reason.to_string(),
        };
        self.log
            .write(&mut self.triggers[camera as usize], t, t, &msg)
    }

    fn solution(
        &mut self,
        t: Timestamp,
        publish: Timestamp,
        camera: u32,
        s: &Solution,
    ) -> Result<()> {
        self.camera_channels(camera)?;
        let msg = StarCameraSolutionMsg {
            camera,
            ra_rad: s.attitude.ra_rad,
            dec_rad: s.attitude.dec_rad,
            roll_rad: s.attitude.roll_rad,
            sigma_ra_rad: s.sigma_ra_rad,
            sigma_dec_rad: s.sigma_dec_rad,
            sigma_roll_rad: s.sigma_roll_rad,
            exposure_s: None,
        };
        self.log
            .write(&mut self.solutions[camera as usize], t, publish, &msg)
    }

    fn coarse(&mut self, t: Timestamp, sensor: &str, r: &CoarseReading) -> Result<()> {
        if !self.coarse.contains_key(sensor) {
            let ch = self.log.channel(&format!("/coarse/{sensor}"))?;
            self.coarse.insert(sensor.to_string(), ch);
        }
        let msg = CoarseReadingMsg {
            az_rad: r.az_rad,
            el_rad: r.el_rad,
            valid: r.valid,
        };
        match self.coarse.get_mut(sensor) {
            Some(ch) => self.log.write(ch, t, t, &msg),
            None => Ok(()),
        }
    }
}
