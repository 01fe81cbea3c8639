//! A flight log opened for the pipeline: its `instrument` record read and checked once,
//! and its gyro and star-camera streams read through [`crate::io::convert`] into
//! validated domain values, a span at a time (through the chunk index), so that memory
//! does not grow with the flight.
//!
//! **Time.** [`Flight::audit_time`] checks the streams' log times in file order
//! ([`crate::io::timeline`]) before they are read: it refuses a gyro clock set back or
//! jumped forward, and tells on stderr what the reads then repair (messages out of order,
//! re-sorted; duplicates; solutions outside the gyro span, which the filter does not use).
//! The reads use a message at one log time once when its twins are the same, and refuse
//! two different messages at one log time of a channel. `reconstruct` and `calibrate`
//! audit before they read.

use std::path::Path;
use std::sync::Mutex;

use nalgebra::Rotation3;

use crate::error::{Error, Result};
use crate::io::convert;
use crate::io::instrument::Instrument;
use crate::io::messages::{GyroRatesMsg, StarCameraSolutionMsg};
use crate::io::metadata::{self, Record};
use crate::io::reader::{ReadPolicy, decode};
use crate::io::timeline::{self, Audit};
use crate::io::topics::{self, GyroBoxId};
use crate::io::{LogFile, Stamped};
use crate::model::sensor::{GyroSample, StarCameraSolution, camera0_from_camera1};
use crate::model::time::Timestamp;
use crate::pipeline::config::{CameraChoice, ReconstructConfig};

/// An opened flight log.
pub struct Flight {
    log: LogFile,
    instrument_record: Record,
    instrument: Instrument,
    /// The audits made so far: (gyro topic, solution topics, gap limit) and the result.
    audits: Mutex<Vec<(AuditKey, Audit)>>,
}

type AuditKey = (String, Vec<String>, u64);

impl Flight {
    /// Opens `path` and reads its `instrument` record (an empty one if it has none); a
    /// damaged or cut-short file is an error.
    pub fn open(path: &Path) -> Result<Flight> {
        Self::open_with(path, ReadPolicy::Strict)
    }

    /// [`open`](Self::open) under `policy` (`IntactPart`: as far as the file is intact).
    pub fn open_with(path: &Path, policy: ReadPolicy) -> Result<Flight> {
        let log = LogFile::open_with(path, policy)?;
        if let Some(damage) = log.damage() {
            eprintln!("warning: {damage}; reading the intact part");
        }
        let instrument_record = log.metadata(metadata::INSTRUMENT)?.unwrap_or_default();
        for finding in log.take_findings() {
            eprintln!("warning: {finding}");
        }
        let instrument = Instrument::from_record(path, metadata::INSTRUMENT, &instrument_record)?;
        Ok(Flight {
            log,
            instrument_record,
            instrument,
            audits: Mutex::new(Vec::new()),
        })
    }

    /// The time audit of `gyro_topic` and the solution topics of `sources`
    /// ([`crate::io::timeline::audit`], with the filter's `gap_limit_s`): refuses a clock
    /// set back or jumped forward on the gyro channel; the first time, tells on stderr
    /// what the reads will repair or leave out. Made once per flight and question.
    pub fn audit_time(
        &self,
        gyro_topic: &str,
        sources: &[CameraSource],
        gap_limit_s: f64,
    ) -> Result<Audit> {
        let topics: Vec<&str> = sources.iter().map(|s| s.topic.as_str()).collect();
        let key: AuditKey = (
            gyro_topic.to_string(),
            topics.iter().map(|t| t.to_string()).collect(),
            gap_limit_s.to_bits(),
        );
        let mut audits = self.audits.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((_, audit)) = audits.iter().find(|(k, _)| *k == key) {
            return Ok(audit.clone());
        }
        let audit = timeline::audit(&self.log, gyro_topic, &topics, gap_limit_s)?;
        for note in time_notes(self.path(), &audit) {
            eprintln!("{note}");
        }
        audits.push((key, audit.clone()));
        Ok(audit)
    }

    /// The file.
    pub fn path(&self) -> &Path {
        self.log.path()
    }

    /// The log itself.
    pub fn log(&self) -> &LogFile {
        &self.log
    }

    /// The `instrument` record as written (copied into outputs).
    pub fn instrument_record(&self) -> &Record {
        &self.instrument_record
    }

    /// The `instrument` record, read and checked.
    pub fn instrument(&self) -> &Instrument {
        &self.instrument
    }

    /// The gyro topic of `gyro_box`, which must be in the log.
    pub fn gyro_topic(&self, gyro_box: GyroBoxId) -> Result<&'static str> {
        let topic = topics::gyro(gyro_box);
        if !self.log.topics()?.contains(topic) {
            return Err(Error::MissingTopic {
                path: self.path().to_path_buf(),
                topic: topic.to_string(),
                hint: "choose another box with --gyro-box".into(),
            });
        }
        Ok(topic)
    }

    /// The chosen cameras' topics (which must be in the log) and their rotations into
    /// camera 0's frame (the config's alignment over the `instrument` record's).
    pub fn camera_sources(
        &self,
        config: &ReconstructConfig,
        camera: CameraChoice,
    ) -> Result<Vec<CameraSource>> {
        let present = self.log.topics()?;
        let mut sources = Vec::new();
        for &n in camera.cameras() {
            let topic = topics::star_camera_solution(n);
            if !present.contains(&topic) {
                return Err(Error::MissingTopic {
                    path: self.path().to_path_buf(),
                    topic,
                    hint: "choose another camera with --camera".into(),
                });
            }
            let camera0_from_camera = if n == 0 {
                None
            } else {
                let alignment = config
                    .camera_alignment_rad
                    .get(&n)
                    .or(self.instrument.camera_alignment_rad.get(&n))
                    .ok_or_else(|| Error::Metadata {
                        path: self.path().to_path_buf(),
                        record: metadata::INSTRUMENT.into(),
                        key: format!("star_camera.{n}.alignment_rad"),
                        reason: format!("needed to use camera {n}; give it in --config"),
                    })?;
                Some(camera0_from_camera1(*alignment))
            };
            sources.push(CameraSource {
                camera: n,
                topic,
                camera0_from_camera,
            });
        }
        Ok(sources)
    }

    /// The solutions of `sources` within `range` of log time (all of them: `None`), in
    /// camera 0's frame, sorted by time.
    pub fn read_solutions(
        &self,
        sources: &[CameraSource],
        range: Option<(Timestamp, Timestamp)>,
    ) -> Result<Vec<StarCameraSolution>> {
        let mut fixes = Vec::new();
        for source in sources {
            for s in self
                .log
                .read_topic::<StarCameraSolutionMsg>(&source.topic, range)?
            {
                fixes.push(source.solution(self.path(), &s)?);
            }
        }
        once_per_time_solutions(self.path(), sources, &mut fixes)?;
        Ok(fixes)
    }

    /// The gyro samples of `topic` within `range`, read in parallel pieces.
    pub fn read_gyro(&self, topic: &str, range: (Timestamp, Timestamp)) -> Result<Vec<GyroSample>> {
        use rayon::prelude::*;
        let pieces = rayon::current_num_threads().max(1) as u64;
        let (a, b) = (range.0.as_nanos(), range.1.as_nanos());
        let step = (b - a) / pieces + 1;
        let bounds: Vec<(Timestamp, Timestamp)> = (0..pieces)
            .map(|i| a.saturating_add(i.saturating_mul(step)))
            .filter(|&s| s <= b)
            .map(|s| {
                (
                    Timestamp::from_nanos(s),
                    Timestamp::from_nanos(s.saturating_add(step - 1).min(b)),
                )
            })
            .collect();
        let parts: Vec<Vec<GyroSample>> = bounds
            .par_iter()
            .map(|&r| {
                self.log
                    .read_topic::<GyroRatesMsg>(topic, Some(r))?
                    .into_iter()
                    .map(|s| convert::gyro_sample(self.path(), topic, s.log_time, &s.message))
                    .collect()
            })
            .collect::<Result<_>>()?;
        let mut gyro: Vec<GyroSample> = parts.into_iter().flatten().collect();
        once_per_time_gyro(self.path(), topic, &mut gyro)?;
        Ok(gyro)
    }

    /// The gyro samples of `gyro_topic` and the solutions of `sources` (sorted by time, as
    /// [`read_solutions`](Self::read_solutions) sorts them) of `[start, end]`, every chunk
    /// of the span decompressed once and the chunks in parallel. Falls back to one
    /// indexed read per topic on a file without chunk indexes.
    pub fn read_batch(
        &self,
        gyro_topic: &str,
        sources: &[CameraSource],
        range: (Timestamp, Timestamp),
    ) -> Result<(Vec<GyroSample>, Vec<StarCameraSolution>)> {
        let (mut gyro, fixes) = self.read_batch_of(&[gyro_topic], sources, range)?;
        Ok((gyro.remove(0), fixes))
    }

    /// [`read_batch`](Self::read_batch) of several gyro topics: each one's samples, in the
    /// order of `gyro_topics`.
    pub fn read_batch_of(
        &self,
        gyro_topics: &[&str],
        sources: &[CameraSource],
        range: (Timestamp, Timestamp),
    ) -> Result<(Vec<Vec<GyroSample>>, Vec<StarCameraSolution>)> {
        let boxes = gyro_topics.len();
        let mut topic_list = gyro_topics.to_vec();
        topic_list.extend(sources.iter().map(|s| s.topic.as_str()));
        let path = self.path();
        let read = self
            .log
            .read_topics_parallel(&topic_list, range, |i, t, data| {
                Ok(if i < boxes {
                    let m = decode::<GyroRatesMsg>(path, topic_list[i], t, data)?;
                    BatchMessage::Gyro(convert::gyro_sample(path, topic_list[i], t, &m)?)
                } else {
                    let m = decode::<StarCameraSolutionMsg>(path, topic_list[i], t, data)?;
                    BatchMessage::Solution(Box::new(m))
                })
            })?;
        let Some(mut lists) = read else {
            let mut all = Vec::new();
            for topic in gyro_topics {
                let mut gyro = self
                    .log
                    .read_topic::<GyroRatesMsg>(topic, Some(range))?
                    .into_iter()
                    .map(|s| convert::gyro_sample(path, topic, s.log_time, &s.message))
                    .collect::<Result<_>>()?;
                once_per_time_gyro(path, topic, &mut gyro)?;
                all.push(gyro);
            }
            let fixes = self.read_solutions(sources, Some(range))?;
            return Ok((all, fixes));
        };
        let mut all = Vec::new();
        for (topic, list) in gyro_topics.iter().zip(lists.iter_mut()) {
            let mut gyro = std::mem::take(list)
                .into_iter()
                .filter_map(|s| match s.message {
                    BatchMessage::Gyro(sample) => Some(sample),
                    BatchMessage::Solution(_) => None,
                })
                .collect();
            once_per_time_gyro(path, topic, &mut gyro)?;
            all.push(gyro);
        }
        let mut fixes = Vec::new();
        for (source, list) in sources.iter().zip(lists.into_iter().skip(boxes)) {
            for s in list {
                if let BatchMessage::Solution(m) = s.message {
                    let stamped = Stamped {
                        log_time: s.log_time,
                        publish_time: s.publish_time,
                        message: *m,
                    };
                    fixes.push(source.solution(path, &stamped)?);
                }
            }
        }
        once_per_time_solutions(path, sources, &mut fixes)?;
        Ok((all, fixes))
    }
}

/// Rule c of [`crate::io::timeline`] on samples sorted by time: a sample at the log time
/// of the one before is used once when it is the same, refused when it differs.
fn once_per_time_gyro(path: &Path, topic: &str, gyro: &mut Vec<GyroSample>) -> Result<()> {
    if gyro.windows(2).all(|w| w[0].t != w[1].t) {
        return Ok(());
    }
    if let Some(w) = gyro.windows(2).find(|w| w[0].t == w[1].t && w[0] != w[1]) {
        return Err(Error::Time {
            path: path.to_path_buf(),
            topic: topic.to_string(),
            log_time: w[0].t,
            reason: format!(
                "two different samples at this log time ({:?} and {:?} rad/s): refusing to choose",
                w[0].rate_rad_s.as_slice(),
                w[1].rate_rad_s.as_slice()
            ),
        });
    }
    gyro.dedup();
    Ok(())
}

/// Rule c on solutions: sorted by time and camera, and a camera's solution at the log
/// time of its one before used once when it is the same, refused when it differs.
fn once_per_time_solutions(
    path: &Path,
    sources: &[CameraSource],
    fixes: &mut Vec<StarCameraSolution>,
) -> Result<()> {
    fixes.sort_by_key(|f| (f.t, f.camera));
    let twins = |a: &StarCameraSolution, b: &StarCameraSolution| a.t == b.t && a.camera == b.camera;
    if let Some(w) = fixes
        .windows(2)
        .find(|w| twins(&w[0], &w[1]) && w[0] != w[1])
    {
        let topic = sources
            .iter()
            .find(|s| s.camera == w[0].camera)
            .map(|s| s.topic.clone())
            .unwrap_or_else(|| topics::star_camera_solution(w[0].camera));
        return Err(Error::Time {
            path: path.to_path_buf(),
            topic,
            log_time: w[0].t,
            reason: "two different solutions of the camera at this log time: refusing to choose"
                .into(),
        });
    }
    fixes.dedup_by(|b, a| twins(a, b));
    Ok(())
}

/// What a time audit tells a user: one line per finding, none for a clean log.
pub fn time_notes(path: &Path, audit: &Audit) -> Vec<String> {
    let file = path.display();
    let mut notes = Vec::new();
    for channel in std::iter::once(&audit.gyro).chain(&audit.events) {
        if channel.out_of_order > 0 {
            notes.push(format!(
                "warning: {file}: {} message(s) of {} out of log-time order in the file, re-sorted (docs/channels.md, \"Time\")",
                channel.out_of_order, channel.topic
            ));
        }
        if channel.duplicates > 0 {
            notes.push(format!(
                "warning: {file}: {} duplicate message(s) of {} (at the log time of another), each log time used once",
                channel.duplicates, channel.topic
            ));
        }
    }
    if let (Some((_, first)), Some((_, last))) = (
        audit.outside_gyro_span.first(),
        audit.outside_gyro_span.last(),
    ) {
        let span = match (audit.gyro.first, audit.gyro.last) {
            (Some(a), Some(b)) => format!("{a} – {b}"),
            _ => "none: no gyro samples".into(),
        };
        notes.push(format!(
            "warning: {file}: {} star-camera solution(s) outside the gyro span ({span}) are not used: from {first} to {last}",
            audit.outside_gyro_span.len()
        ));
    }
    notes
}

/// A camera whose solutions are read: its topic, and the rotation into camera 0's frame.
pub struct CameraSource {
    /// The camera's number.
    pub camera: u32,
    /// Its solution topic.
    pub topic: String,
    camera0_from_camera: Option<Rotation3<f64>>,
}

impl CameraSource {
    /// Camera `camera`'s solutions in its own frame (not turned into camera 0's).
    pub fn own_frame(camera: u32) -> CameraSource {
        CameraSource {
            camera,
            topic: topics::star_camera_solution(camera),
            camera0_from_camera: None,
        }
    }

    /// The message `m` as a checked solution, in camera 0's frame.
    fn solution(
        &self,
        path: &Path,
        m: &Stamped<StarCameraSolutionMsg>,
    ) -> Result<StarCameraSolution> {
        let own = convert::star_camera_solution(path, &self.topic, self.camera, m)?;
        Ok(match &self.camera0_from_camera {
            Some(rotation) => own.in_camera0_frame(rotation),
            None => own,
        })
    }
}

/// A message of a batch's read: a gyro sample or (rarely, so boxed) a solution.
enum BatchMessage {
    Gyro(GyroSample),
    Solution(Box<StarCameraSolutionMsg>),
}
