//! `evaluate`: a reconstruction by the paper's three methods (§7), with the
//! theory of appendices A–B and a consistency check.
//!
//! ```text
//! gyrostar evaluate RECON.mcap [--truth FLIGHT.mcap | --flight FLIGHT.mcap] [--throw 40]
//!     [--throw-tolerance 1] [--warm-up 120] [--json REPORT.json] [--plots DIR] [-o EVAL.mcap]
//! ```
//!
//! RECON.mcap holds `/reconstruction/attitude` at every gyro sample and
//! `/reconstruction/residuals`; FLIGHT.mcap the solutions (their own σ's) and the
//! `instrument` record, and with `--truth` (simulations) `/truth/attitude` at the same
//! log times. `--flight` reads the flight log without its truth (what a team has of a
//! real flight). Without either the instrument is looked for in RECON.mcap and the
//! solutions' σ's are the instrument's. Samples are matched by log time exactly. What cannot be computed is said
//! in the report's `unavailable`.
//!
//! The inputs' log times are audited first (`audit_inputs`, docs/channels.md "Time"): a
//! clock set back in `/reconstruction/attitude` or `/truth/attitude` is refused, messages
//! out of order are re-sorted and told; a sample or residual written twice counts once,
//! and two different ones at one log time are refused, so neither changes a metric.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::eval::evaluation::{EvalInputs, EvalOptions, Evaluation, TheoryInputs, evaluate};
use crate::eval::metrics::SkySigma;
use crate::eval::plots::{self, BiasPanel, DifferenceStreams, SkySeries, running_mean};
use crate::eval::report::{Report, ReportContext};
use crate::eval::star_camera::{CurveOptions, ResidualSample, combined_variance_rad2};
use crate::eval::theory::appendix_a_rms_rad;
use crate::eval::throws::ThrowSelection;
use crate::io::convert;
use crate::io::instrument::Instrument;
use crate::io::messages::{
    AttitudeEstimateMsg, AttitudeMsg, EvaluationDifferenceMsg, EvaluationThrowMsg, GyroBiasMsg,
    GyroBiasTruthMsg, ResidualMsg, StarCameraSolutionMsg,
};
use crate::io::metadata::{self, Record, RecordReader, gyro_box_key, star_camera_key};
use crate::io::timeline;
use crate::io::topics::{self, GyroBoxId};
use crate::io::writer::write_file;
use crate::io::{LogFile, LogWriter, Provenance};
use crate::model::attitude::{Attitude, SkyDifference, sky_difference};
use crate::model::sensor::camera0_from_camera1;
use crate::model::time::Timestamp;
use crate::model::units::{arcsec_to_rad, rad_to_arcsec};
use crate::pipeline::flight::time_notes;
use crate::pipeline::reconstruction_log::{
    FUSED_WHITE_KEY, MEASURED_WHITE_KEY, RECONSTRUCTION_RECORD, SOLUTION_SIGMA_SCALE_KEY,
};

/// The metadata record `evaluate -o` writes the report into.
pub const EVALUATION_RECORD: &str = "evaluation";

/// The conventions' typical star-camera σ on the sky, used when nothing better is known.
const TYPICAL_SIGMA_SC_ARCSEC: f64 = 1.5;

/// What to evaluate and how: the logs and the method's settings, checked by
/// [`EvaluateRequest::options`].
#[derive(Clone, Debug)]
pub struct EvaluateRequest {
    /// The reconstruction (`/reconstruction/attitude`, `/reconstruction/residuals`).
    pub recon: PathBuf,
    /// The simulated flight (`/truth/attitude` at the same log times): the parent difference.
    pub truth: Option<PathBuf>,
    /// The flight log, read for its solutions and `instrument` record only (`truth`
    /// serves as it when given).
    pub flight: Option<PathBuf>,
    /// Nominal throw length, s.
    pub throw_s: f64,
    /// Accepted deviation from it, s (±5 s suits the LD motion's uneven turnarounds).
    pub throw_tolerance_s: f64,
    /// Throws and residuals within this time of either end are left out (filter settling), s.
    pub warm_up_s: f64,
    /// Width of the star-camera bins, s.
    pub bin_width_s: f64,
    /// Residuals a bin needs to count as measured (fewer: the fitted growth law).
    pub min_per_bin: usize,
    /// Appendix B: hits per map pixel.
    pub hits_per_pixel: f64,
    /// Appendix B: consecutive hits per crossing of a pixel.
    pub consecutive_hits: f64,
    /// The gyro box whose white level the theory uses.
    pub gyro_box: GyroBoxId,
}

impl EvaluateRequest {
    /// The validated options; errors name the flag.
    pub fn options(&self) -> Result<EvalOptions> {
        let selection = ThrowSelection {
            nominal_s: self.throw_s,
            tolerance_s: self.throw_tolerance_s,
            warm_up_s: self.warm_up_s,
        };
        selection.validate()?;
        for (field, value) in [
            ("--bin-width", self.bin_width_s),
            ("--hits-per-pixel", self.hits_per_pixel),
            ("--consecutive-hits", self.consecutive_hits),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(Error::Config {
                    field: field.into(),
                    reason: format!("must be a positive number, not {value}"),
                });
            }
        }
        Ok(EvalOptions {
            selection,
            curves: CurveOptions {
                bin_width_s: self.bin_width_s,
                min_per_bin: self.min_per_bin.max(1),
                ..CurveOptions::default()
            },
            hits_per_pixel: self.hits_per_pixel,
            consecutive_hits: self.consecutive_hits,
            ..EvalOptions::default()
        })
    }
}

/// A star-camera solution as the evaluation uses it.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct SolutionPoint {
    pub time: Timestamp,
    pub camera: u32,
    /// Camera 0's attitude by this solution (camera N's turned by the instrument's
    /// `star_camera.N.alignment_rad`); None for a camera whose alignment is not known.
    pub attitude: Option<Attitude>,
    /// σ on the sky `[dec, ra·cos dec]`, rad.
    pub sigma_sky_rad: [f64; 2],
    /// σ of roll, rad.
    pub sigma_roll_rad: f64,
}

/// The logs read into plain values.
#[derive(Clone, Debug)]
pub struct Loaded {
    pub sample_times: Vec<Timestamp>,
    pub reconstruction: Vec<Attitude>,
    pub sigmas: Vec<SkySigma>,
    /// The parent at the same samples (with `--truth`).
    pub truth: Option<Vec<Attitude>>,
    pub errors: Option<Vec<SkyDifference>>,
    pub residual_times: Vec<Timestamp>,
    pub residuals: Vec<ResidualSample>,
    pub solutions: Vec<SolutionPoint>,
    pub theory: Option<TheoryInputs>,
    pub context: ReportContext,
}

/// Everything `evaluate` computed.
pub struct Outcome {
    pub loaded: Loaded,
    pub evaluation: Evaluation,
    pub report: Report,
}

fn invalid(path: &Path, topic: &str, t: Timestamp, field: &str, reason: String) -> Error {
    Error::InvalidValue {
        path: path.to_path_buf(),
        topic: topic.to_string(),
        log_time: t,
        field: field.to_string(),
        reason,
    }
}

fn file_name(path: &Path) -> String {
    path.display().to_string()
}

/// `/reconstruction/attitude`: times (strictly increasing), attitudes, σ's on the sky.
fn read_reconstruction(log: &LogFile) -> Result<(Vec<Timestamp>, Vec<Attitude>, Vec<SkySigma>)> {
    let topic = topics::RECONSTRUCTION_ATTITUDE;
    let messages = log.require_topic::<AttitudeEstimateMsg>(
        topic,
        "the averaged solution `gyrostar reconstruct` writes at every gyro sample",
    )?;
    let mut times = Vec::with_capacity(messages.len());
    let mut attitudes = Vec::with_capacity(messages.len());
    let mut sigmas = Vec::with_capacity(messages.len());
    for (k, m) in messages.iter().enumerate() {
        let a = &m.message;
        let t = m.log_time;
        // A duplicate (the same estimate at the same log time) is used once.
        if k > 0 && messages[k - 1].log_time == t && messages[k - 1].message == *a {
            continue;
        }
        for (field, value) in [
            ("ra_rad", a.ra_rad),
            ("dec_rad", a.dec_rad),
            ("roll_rad", a.roll_rad),
        ] {
            if !value.is_finite() {
                return Err(invalid(
                    log.path(),
                    topic,
                    t,
                    field,
                    format!("{value} is not finite"),
                ));
            }
        }
        for (field, value) in [
            ("sigma_ra_rad", a.sigma_ra_rad),
            ("sigma_dec_rad", a.sigma_dec_rad),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(invalid(
                    log.path(),
                    topic,
                    t,
                    field,
                    format!("σ {value} must be ≥ 0"),
                ));
            }
        }
        if times.last().is_some_and(|&last| last >= t) {
            return Err(invalid(
                log.path(),
                topic,
                t,
                "log_time",
                "two different samples at the same log time".into(),
            ));
        }
        times.push(t);
        attitudes.push(Attitude::new(a.ra_rad, a.dec_rad, a.roll_rad));
        sigmas.push(SkySigma {
            dec_rad: a.sigma_dec_rad,
            cross_dec_rad: a.sigma_ra_rad * a.dec_rad.cos(),
        });
    }
    Ok((times, attitudes, sigmas))
}

/// `/reconstruction/residuals` the filter did not reject, validated; and how many it did.
fn read_residuals(log: &LogFile) -> Result<(Vec<(Timestamp, ResidualMsg)>, usize)> {
    let topic = topics::RECONSTRUCTION_RESIDUALS;
    let messages = log.require_topic::<ResidualMsg>(
        topic,
        "one per star-camera solution the filter considered: the throws and the star-camera difference need them",
    )?;
    let mut used = Vec::with_capacity(messages.len());
    let mut rejected = 0;
    // The residuals at the current log time, one per camera.
    let mut at_time: (Timestamp, Vec<ResidualMsg>) = (Timestamp(0), Vec::new());
    for m in messages {
        let r = &m.message;
        if at_time.0 != m.log_time {
            at_time = (m.log_time, Vec::new());
        }
        // A solution's residual once: a duplicate is dropped, two different ones refused.
        if let Some(twin) = at_time.1.iter().find(|p| p.camera == r.camera) {
            if twin == r {
                continue;
            }
            return Err(invalid(
                log.path(),
                topic,
                m.log_time,
                "log_time",
                format!(
                    "two different residuals of camera {} at the same log time",
                    r.camera
                ),
            ));
        }
        at_time.1.push(*r);
        if r.rejected {
            rejected += 1;
            continue;
        }
        for (field, value) in [
            ("fwd_ddec_rad", r.fwd_ddec_rad),
            ("fwd_dxdec_rad", r.fwd_dxdec_rad),
            ("bwd_ddec_rad", r.bwd_ddec_rad),
            ("bwd_dxdec_rad", r.bwd_dxdec_rad),
        ] {
            // null: that pass started at this solution (no prediction to compare).
            if let Some(value) = value
                && !value.is_finite()
            {
                return Err(invalid(
                    log.path(),
                    topic,
                    m.log_time,
                    field,
                    format!("{value} is not finite"),
                ));
            }
        }
        for (field, value) in [("dt_prev_s", r.dt_prev_s), ("dt_next_s", r.dt_next_s)] {
            if let Some(v) = value
                && !(v.is_finite() && v >= 0.0)
            {
                return Err(invalid(
                    log.path(),
                    topic,
                    m.log_time,
                    field,
                    format!("{v} s must be ≥ 0"),
                ));
            }
        }
        used.push((m.log_time, m.message));
    }
    Ok((used, rejected))
}

/// The truth at exactly the reconstruction's sample times.
fn read_truth(flight: &LogFile) -> Result<Vec<crate::io::Stamped<AttitudeMsg>>> {
    flight.require_topic::<AttitudeMsg>(
        topics::TRUTH_ATTITUDE,
        "the parent attitude a simulation writes at every gyro sample",
    )
}

/// The parent at each of `sample_times`, from `truth` (FLIGHT.mcap's `/truth/attitude`).
fn align_truth(
    sample_times: &[Timestamp],
    truth: &[crate::io::Stamped<AttitudeMsg>],
    flight: &LogFile,
    recon: &Path,
) -> Result<Vec<Attitude>> {
    let topic = topics::TRUTH_ATTITUDE;
    let mut out = Vec::with_capacity(sample_times.len());
    let mut j = 0;
    for &t in sample_times {
        while j < truth.len() && truth[j].log_time < t {
            j += 1;
        }
        match truth.get(j) {
            Some(s) if s.log_time == t => {
                let m = &s.message;
                if let Some(twin) = truth
                    .get(j + 1)
                    .filter(|n| n.log_time == t && n.message != *m)
                {
                    return Err(invalid(
                        flight.path(),
                        topic,
                        t,
                        "log_time",
                        format!(
                            "two different samples at the same log time (dec {} and {} rad)",
                            m.dec_rad, twin.message.dec_rad
                        ),
                    ));
                }
                out.push(Attitude::new(m.ra_rad, m.dec_rad, m.roll_rad));
            }
            other => {
                let nearest = other
                    .map(|s| {
                        format!(
                            "; the next {topic} sample is {:.6} s later",
                            s.log_time.seconds_since(t)
                        )
                    })
                    .unwrap_or_else(|| format!("; {topic} ends before it"));
                return Err(invalid(
                    flight.path(),
                    topic,
                    t,
                    "log_time",
                    format!(
                        "no sample at this log time of {} /reconstruction/attitude: the two must hold the same gyro sample times{nearest}",
                        file_name(recon)
                    ),
                ));
            }
        }
    }
    Ok(out)
}

/// The `instrument` record: from FLIGHT first, then RECON.
fn find_instrument<'a>(logs: &[&'a LogFile]) -> Result<Option<(&'a LogFile, Record)>> {
    for log in logs {
        if let Some(record) = log.metadata(metadata::INSTRUMENT)? {
            return Ok(Some((log, record)));
        }
    }
    Ok(None)
}

/// Star-camera solutions of `cameras`, from the first log that has them; camera N's
/// turned into camera 0's frame by `equatorial_from_camera0 = equatorial_from_cameraN ·
/// (camera0_from_cameraN)ᵀ`, with `camera0_from_cameraN = Rz(r3)·Ry(r2)·Rx(r1)`.
fn read_solutions(
    logs: &[&LogFile],
    cameras: &BTreeSet<u32>,
    alignments: &BTreeMap<u32, [f64; 3]>,
) -> Result<(Vec<SolutionPoint>, Vec<String>)> {
    let mut out = Vec::new();
    let mut sources = Vec::new();
    for &camera in cameras {
        let topic = topics::star_camera_solution(camera);
        for log in logs {
            if !log.topics()?.contains(&topic) {
                continue;
            }
            let camera0_from_camera = match camera {
                0 => Some(nalgebra::Rotation3::identity()),
                n => alignments.get(&n).map(|&a| camera0_from_camera1(a)),
            };
            for s in log.read_topic::<StarCameraSolutionMsg>(&topic, None)? {
                let own = convert::star_camera_solution(log.path(), &topic, camera, &s)?;
                out.push(SolutionPoint {
                    time: own.t,
                    camera,
                    attitude: camera0_from_camera.map(|c| own.in_camera0_frame(&c).attitude),
                    sigma_sky_rad: own.sigma_sky_rad(),
                    sigma_roll_rad: own.sigma_roll_rad,
                });
            }
            sources.push(format!("{} {topic}", file_name(log.path())));
            break;
        }
    }
    out.sort_by_key(|s| s.time);
    Ok((out, sources))
}

/// The time audit of the inputs ([`crate::io::timeline`], docs/channels.md "Time"): a
/// reconstruction or truth whose time goes back over time already covered (a clock set
/// back) is refused; what the reads repair (messages out of order, re-sorted; duplicates,
/// used once) is told on stderr. Forward steps are not judged: a reconstruction's
/// sequence numbers count what was written, not what was sampled.
fn audit_inputs(recon: &LogFile, flight: Option<&LogFile>) -> Result<()> {
    let mut audits = vec![(
        recon,
        timeline::audit(
            recon,
            topics::RECONSTRUCTION_ATTITUDE,
            &[topics::RECONSTRUCTION_RESIDUALS],
            f64::INFINITY,
        )?,
    )];
    if let Some(flight) = flight {
        audits.push((
            flight,
            timeline::audit(flight, topics::TRUTH_ATTITUDE, &[], f64::INFINITY)?,
        ));
    }
    for (log, mut audit) in audits {
        // Residuals exist only where the reconstruction does; nothing is left out.
        audit.outside_gyro_span.clear();
        for note in time_notes(log.path(), &audit) {
            eprintln!("{note}");
        }
    }
    Ok(())
}

/// The median spacing of the samples, s.
fn sample_period_s(times: &[Timestamp]) -> Option<f64> {
    let mut spacings: Vec<u64> = times.windows(2).map(|w| w[1].0 - w[0].0).collect();
    if spacings.is_empty() {
        return None;
    }
    let middle = spacings.len() / 2;
    Some(*spacings.select_nth_unstable(middle).1 as f64 * 1e-9)
}

/// Reads both logs into plain values.
pub fn load(args: &EvaluateRequest) -> Result<Loaded> {
    let recon = LogFile::open(&args.recon)?;
    let flight = args.truth.as_deref().map(LogFile::open).transpose()?;
    audit_inputs(&recon, flight.as_ref())?;
    // The flight log for its solutions and records: the truth's, or `--flight`'s.
    let flight_log = match (&flight, &args.flight) {
        (None, Some(path)) => Some(LogFile::open(path)?),
        _ => None,
    };
    let mut context = ReportContext {
        reconstruction: file_name(&args.recon),
        truth: args.truth.as_deref().map(file_name),
        gyro_box: args.gyro_box.to_string(),
        ..ReportContext::default()
    };
    // The two logs are read at once (the truth is most of FLIGHT.mcap's reading).
    let (read, truth_messages) = rayon::join(
        || -> Result<_> { Ok((read_reconstruction(&recon)?, read_residuals(&recon)?)) },
        || flight.as_ref().map(read_truth).transpose(),
    );
    let ((sample_times, reconstruction, sigmas), (residual_messages, rejected)) = read?;
    let truth_messages = truth_messages?;
    context.rejected_residuals = rejected;
    let truth = match (&flight, &truth_messages) {
        (Some(f), Some(messages)) => Some(align_truth(&sample_times, messages, f, &args.recon)?),
        _ => {
            context.unavailable.push(
                "parent difference and NEES: they need the truth (--truth FLIGHT.mcap)".into(),
            );
            None
        }
    };
    drop(truth_messages);
    let errors = truth.as_ref().map(|truth| {
        reconstruction
            .iter()
            .zip(truth)
            .map(|(rec, parent)| sky_difference(rec, parent))
            .collect::<Vec<_>>()
    });
    // Where to look for metadata and solutions: FLIGHT first (it is the flight), then RECON.
    let flight_records = flight.as_ref().or(flight_log.as_ref());
    let logs: Vec<&LogFile> = flight_records
        .into_iter()
        .chain(std::iter::once(&recon))
        .collect();
    let instrument = find_instrument(&logs)?;
    let alignments = match &instrument {
        Some((log, record)) => {
            Instrument::from_record(log.path(), metadata::INSTRUMENT, record)?.camera_alignment_rad
        }
        None => BTreeMap::new(),
    };
    let cameras: BTreeSet<u32> = residual_messages.iter().map(|(_, r)| r.camera).collect();
    let solution_logs: Vec<&LogFile> = std::iter::once(&recon).chain(flight_records).collect();
    let (solutions, solution_sources) = read_solutions(&solution_logs, &cameras, &alignments)?;
    let by_time: HashMap<(u32, u64), [f64; 2]> = solutions
        .iter()
        .map(|s| ((s.camera, s.time.0), s.sigma_sky_rad))
        .collect();
    let roll_by_time: HashMap<(u32, u64), f64> = solutions
        .iter()
        .map(|s| ((s.camera, s.time.0), s.sigma_roll_rad))
        .collect();
    let instrument_value = |camera: u32, key: &str| -> Result<Option<f64>> {
        let Some((log, record)) = &instrument else {
            return Ok(None);
        };
        let reader = RecordReader {
            path: log.path(),
            name: metadata::INSTRUMENT,
            record,
        };
        Ok(reader
            .f64(&star_camera_key(camera, key))?
            .or(reader.f64(&star_camera_key(0, key))?))
    };
    let instrument_sigma = |camera: u32| instrument_value(camera, "sigma_sky_rad");
    let mut roll_from_instrument = 0;
    let typical = arcsec_to_rad(TYPICAL_SIGMA_SC_ARCSEC);
    let (mut from_solution, mut from_instrument, mut assumed) = (0, 0, 0);
    let mut residual_times = Vec::with_capacity(residual_messages.len());
    let mut residuals = Vec::with_capacity(residual_messages.len());
    for (t, r) in &residual_messages {
        let sigma_sc_rad = match by_time.get(&(r.camera, t.0)) {
            Some(&sigma) => {
                from_solution += 1;
                sigma
            }
            None => match instrument_sigma(r.camera)? {
                Some(s) => {
                    from_instrument += 1;
                    [s, s]
                }
                None => {
                    assumed += 1;
                    [typical, typical]
                }
            },
        };
        residual_times.push(*t);
        residuals.push(ResidualSample {
            forward: match (r.dt_prev_s, r.fwd_ddec_rad, r.fwd_dxdec_rad) {
                (Some(dt), Some(a), Some(b)) => Some((dt, [a, b])),
                _ => None,
            },
            backward: match (r.dt_next_s, r.bwd_ddec_rad, r.bwd_dxdec_rad) {
                (Some(dt), Some(a), Some(b)) => Some((dt, [a, b])),
                _ => None,
            },
            sigma_sc_rad,
            forward_roll_rad: r.fwd_droll_rad,
            backward_roll_rad: r.bwd_droll_rad,
            sigma_sc_roll_rad: match roll_by_time.get(&(r.camera, t.0)) {
                Some(&sigma) => Some(sigma),
                None => {
                    let sigma = instrument_value(r.camera, "sigma_roll_rad")?;
                    roll_from_instrument += usize::from(sigma.is_some());
                    sigma
                }
            },
        });
    }
    if roll_from_instrument > 0 {
        context.notes.push(format!(
            "star-camera roll σ: {roll_from_instrument} residuals without their solution took the instrument's star_camera.N.sigma_roll_rad (give the flight log with --flight for the solutions' own σ's)"
        ));
    }
    let mut parts = Vec::new();
    if from_solution > 0 {
        parts.push(format!(
            "{from_solution} from the solutions' own σ's ({})",
            solution_sources.join(", ")
        ));
    }
    if from_instrument > 0 {
        parts.push(format!(
            "{from_instrument} from the instrument's star_camera.N.sigma_sky_rad"
        ));
    }
    if assumed > 0 {
        parts.push(format!(
            "{assumed} assumed {TYPICAL_SIGMA_SC_ARCSEC}″ (no solution or instrument σ found)"
        ));
        context.notes.push(format!(
            "star-camera σsc: {assumed} residuals without a known solution σ were given the conventions' typical {TYPICAL_SIGMA_SC_ARCSEC}″"
        ));
    }
    context.sigma_sc_from = if parts.is_empty() {
        "no residuals".into()
    } else {
        parts.join("; ")
    };
    let filter = filter_record(&recon, args.gyro_box)?;
    let theory = theory_inputs(
        &instrument,
        args.gyro_box,
        &sample_times,
        &solutions,
        filter,
        &mut context,
    )?;
    Ok(Loaded {
        sample_times,
        reconstruction,
        sigmas,
        truth,
        errors,
        residual_times,
        residuals,
        solutions,
        theory,
        context,
    })
}

/// What RECON.mcap's `reconstruction` record says of the filter's noise: the gyros'
/// white densities `reconstruct` measured from their readings, the white density the
/// filter ran with, and the scale it put on the solutions' σ's.
#[derive(Copy, Clone, Debug, Default)]
struct FilterRecord {
    measured_white: Option<[f64; 3]>,
    white: Option<f64>,
    solution_sigma_scale: Option<f64>,
    /// The reconstruction fused both boxes (`gyro_box: both`).
    both_boxes: bool,
}

/// The white density of two boxes' noise-weighted mean, `(d_A⁻² + d_B⁻²)^(−1/2)` (per
/// axis, for boxes near orthogonal to the camera frame: [`crate::filter::fusion`]).
pub fn combined_white_density(a: f64, b: f64) -> f64 {
    (1.0 / (1.0 / (a * a) + 1.0 / (b * b))).sqrt()
}

fn filter_record(recon: &LogFile, gyro_box: GyroBoxId) -> Result<FilterRecord> {
    let Some(record) = recon.metadata(RECONSTRUCTION_RECORD)? else {
        return Ok(FilterRecord::default());
    };
    let reader = RecordReader {
        path: recon.path(),
        name: RECONSTRUCTION_RECORD,
        record: &record,
    };
    let both_boxes = record.get("gyro_box").is_some_and(|b| b == "both");
    let measured = |gyro_box: GyroBoxId| -> Result<Option<[f64; 3]>> {
        let key = gyro_box_key(gyro_box, MEASURED_WHITE_KEY);
        let measured_white = reader.array::<3>(&key)?;
        if let Some(d) = measured_white
            && !d.iter().all(|v| v.is_finite() && *v > 0.0)
        {
            return Err(reader.error(&key, "each density must be a finite number > 0"));
        }
        Ok(measured_white)
    };
    let positive = |key: String| -> Result<Option<f64>> {
        match reader.f64(&key)? {
            Some(v) if !(v.is_finite() && v > 0.0) => {
                Err(reader.error(&key, "must be a finite number > 0"))
            }
            v => Ok(v),
        }
    };
    if both_boxes {
        // The two boxes' measured levels combined gyro by gyro, and the fused density
        // the filter ran with.
        let measured_white = match (measured(GyroBoxId::A)?, measured(GyroBoxId::B)?) {
            (Some(a), Some(b)) => Some([0, 1, 2].map(|g| combined_white_density(a[g], b[g]))),
            _ => None,
        };
        return Ok(FilterRecord {
            measured_white,
            white: positive(FUSED_WHITE_KEY.to_string())?,
            solution_sigma_scale: positive(SOLUTION_SIGMA_SCALE_KEY.to_string())?,
            both_boxes,
        });
    }
    Ok(FilterRecord {
        measured_white: measured(gyro_box)?,
        white: positive(gyro_box_key(gyro_box, "white_noise_rad_s_per_sqrt_hz"))?,
        solution_sigma_scale: positive(SOLUTION_SIGMA_SCALE_KEY.to_string())?,
        both_boxes,
    })
}

/// The theory's inputs from the instrument record, or why there are none.
fn theory_inputs(
    instrument: &Option<(&LogFile, Record)>,
    gyro_box: GyroBoxId,
    sample_times: &[Timestamp],
    solutions: &[SolutionPoint],
    filter: FilterRecord,
    context: &mut ReportContext,
) -> Result<Option<TheoryInputs>> {
    let Some((log, record)) = instrument else {
        context.unavailable.push(
            "theory: no `instrument` record in FLIGHT.mcap or RECON.mcap (the gyro white level sets σθ0)".into(),
        );
        return Ok(None);
    };
    let source = format!("{}: {}", file_name(log.path()), metadata::INSTRUMENT);
    let parsed = Instrument::from_record(log.path(), metadata::INSTRUMENT, record)?;
    let mut density_of = |gyro_box: GyroBoxId| -> Result<Option<f64>> {
        let key = format!("gyro_box.{gyro_box}.white_noise_rad_s_per_sqrt_hz");
        // The density, or the old per-sample key at 100.16 Hz (their agreement was
        // checked when the record was read).
        let density = match parsed.boxes.get(&gyro_box) {
            Some(b) => b
                .white_noise_density(&format!("gyro_box.{gyro_box}"))
                .map_err(|reason| Error::Metadata {
                    path: log.path().to_path_buf(),
                    record: metadata::INSTRUMENT.into(),
                    key: key.clone(),
                    reason,
                })?,
            None => None,
        };
        if density.is_none() {
            context
                .unavailable
                .push(format!(
                    "theory: {source} has no `{key}` (nor the per-sample `gyro_box.{gyro_box}.white_noise_rad_s`)"
                ));
        }
        Ok(density)
    };
    // Two boxes: appendix A with their combined density, beside box A's alone.
    let gyro_box = if filter.both_boxes {
        GyroBoxId::A
    } else {
        gyro_box
    };
    let Some(own) = density_of(gyro_box)? else {
        return Ok(None);
    };
    let (white, one_box) = if filter.both_boxes {
        let Some(b) = density_of(GyroBoxId::B)? else {
            return Ok(None);
        };
        (combined_white_density(own, b), Some(own))
    } else {
        (own, None)
    };
    let Some(dt_s) = sample_period_s(sample_times) else {
        context
            .unavailable
            .push("theory: fewer than two samples".into());
        return Ok(None);
    };
    let reader = RecordReader {
        path: log.path(),
        name: metadata::INSTRUMENT,
        record,
    };
    let sigma_sc_rad = match reader.f64(&star_camera_key(0, "sigma_sky_rad"))? {
        Some(s) => s,
        None if !solutions.is_empty() => {
            let mean2 = solutions
                .iter()
                .map(|s| 0.5 * (s.sigma_sky_rad[0].powi(2) + s.sigma_sky_rad[1].powi(2)))
                .sum::<f64>()
                / solutions.len() as f64;
            context.notes.push(
                "theory: σsc is the solutions' RMS σ (no star_camera.0.sigma_sky_rad)".into(),
            );
            mean2.sqrt()
        }
        None => {
            context
                .notes
                .push(format!("theory: σsc assumed {TYPICAL_SIGMA_SC_ARCSEC}″"));
            arcsec_to_rad(TYPICAL_SIGMA_SC_ARCSEC)
        }
    };
    context.instrument_from = Some(source);
    Ok(Some(TheoryInputs {
        gyro_white_noise_rad_s_per_sqrt_hz: white,
        one_box_gyro_white_rad_s_per_sqrt_hz: one_box,
        sample_period_s: dt_s,
        sigma_sc_rad,
        gyro_bias_random_walk_rad_s_per_sqrt_s: parsed
            .boxes
            .get(&gyro_box)
            .and_then(|b| b.bias_random_walk_rad_s_per_sqrt_s),
        measured_gyro_white_rad_s_per_sqrt_hz: filter.measured_white,
        filter_gyro_white_rad_s_per_sqrt_hz: filter.white,
        filter_solution_sigma_scale: filter.solution_sigma_scale.unwrap_or(1.0),
    }))
}

/// Reads the logs and evaluates.
pub fn evaluate_logs(args: &EvaluateRequest) -> Result<Outcome> {
    let options = args.options()?;
    let loaded = load(args)?;
    let inputs = EvalInputs {
        sample_times: &loaded.sample_times,
        sigmas: &loaded.sigmas,
        errors: loaded.errors.as_deref(),
        residual_times: &loaded.residual_times,
        residuals: &loaded.residuals,
        attitudes: Some(&loaded.reconstruction),
        theory: loaded.theory,
    };
    let evaluation = evaluate(&inputs, &options);
    let mut context = loaded.context.clone();
    if evaluation.throws.is_empty() {
        context.unavailable.push(format!(
            "every method: no throws of {} ± {} s between the {} solutions used (try --throw-tolerance)",
            args.throw_s, args.throw_tolerance_s, evaluation.summary.n_solutions
        ));
    } else {
        if evaluation.star_camera.is_none() {
            context.unavailable.push(format!(
                "star-camera difference, the paper's eq. 4: no bin has {} residuals",
                args.min_per_bin
            ));
        }
        if evaluation.headline.is_none() {
            let why = if loaded.theory.is_none() {
                "it needs the instrument record's gyro white noise (the filter's own levels)"
            } else if loaded
                .residuals
                .iter()
                .all(|r| r.sigma_sc_roll_rad.is_none())
            {
                "it needs the roll residuals and the solutions' roll σ's (give the flight log with --flight, or star_camera.N.sigma_roll_rad in the instrument record)"
            } else {
                "the model could not be fitted to these residuals (no roll residuals, or a covariance that is not positive definite)"
            };
            context
                .unavailable
                .push(format!("star-camera headline: {why}"));
        }
    }
    let report = Report::new(&evaluation, context);
    Ok(Outcome {
        loaded,
        evaluation,
        report,
    })
}

/// `--json`: the report (whole or not at all).
pub fn write_report_json(path: &Path, args: &EvaluateRequest, outcome: &Outcome) -> Result<()> {
    let text = serde_json::to_string_pretty(&outcome.report).map_err(|e| Error::Config {
        field: "--json".into(),
        reason: e.to_string(),
    })?;
    write_file(path, (text + "\n").as_bytes(), &inputs(args))
}

/// `-o`: the evaluation as `/evaluation/…` channels and the `evaluation` record.
pub fn write_mcap(path: &Path, args: &EvaluateRequest, outcome: &Outcome) -> Result<()> {
    let mut inputs: Vec<&Path> = vec![&args.recon];
    inputs.extend(args.truth.as_deref());
    inputs.extend(args.flight.as_deref());
    let report_json = serde_json::to_string(&outcome.report).map_err(|e| Error::Config {
        field: "-o".into(),
        reason: e.to_string(),
    })?;
    let config = serde_json::json!({
        "throw_s": args.throw_s,
        "throw_tolerance_s": args.throw_tolerance_s,
        "warm_up_s": args.warm_up_s,
        "bin_width_s": args.bin_width_s,
        "min_per_bin": args.min_per_bin,
        "hits_per_pixel": args.hits_per_pixel,
        "consecutive_hits": args.consecutive_hits,
        "gyro_box": args.gyro_box.to_string(),
    });
    let mut log = LogWriter::create(
        path,
        &inputs,
        Provenance::from_env(config.to_string(), None),
    )?;
    let l = &outcome.loaded;
    let e = &outcome.evaluation;
    let mut throws_channel = log.channel::<EvaluationThrowMsg>(topics::EVALUATION_THROWS)?;
    let mut difference_channel = match &l.errors {
        Some(_) => {
            Some(log.channel::<EvaluationDifferenceMsg>(topics::EVALUATION_PARENT_DIFFERENCE)?)
        }
        None => None,
    };
    for throw in &e.throws {
        let range = throw.sample_range(&l.sample_times);
        let n = range.len();
        if n == 0 {
            continue;
        }
        let mean = |sum: f64| (sum / n as f64).sqrt();
        let ukf = l.sigmas[range.clone()]
            .iter()
            .map(|s| 0.5 * (s.dec_rad.powi(2) + s.cross_dec_rad.powi(2)))
            .sum::<f64>();
        let parent = l.errors.as_ref().map(|errors| {
            let (dec, xdec) = errors[range.clone()].iter().fold((0.0, 0.0), |(a, b), d| {
                (a + d.ddec_rad.powi(2), b + d.dxdec_rad.powi(2))
            });
            (mean(0.5 * (dec + xdec)), mean(dec), mean(xdec))
        });
        let star_camera = e.star_camera.as_ref().map(|sc| {
            let sum: f64 = l.sample_times[range.clone()]
                .iter()
                .map(|&t| {
                    let t_s = throw.offset_s(t);
                    0.5 * (combined_variance_rad2(
                        &sc.dec.forward,
                        &sc.dec.backward,
                        t_s,
                        throw.length_s,
                    ) + combined_variance_rad2(
                        &sc.cross_dec.forward,
                        &sc.cross_dec.backward,
                        t_s,
                        throw.length_s,
                    ))
                })
                .sum();
            mean(sum)
        });
        let theory = e
            .theory
            .as_ref()
            .map(|th| appendix_a_rms_rad(n as f64, th.sigma_theta0_rad, th.sigma_sc_rad));
        let message = EvaluationThrowMsg {
            throw: throw.index as u32,
            end: throw.end.into(),
            length_s: throw.length_s,
            samples: n as u64,
            parent_rms_rad: parent.map(|p| p.0),
            parent_dec_rms_rad: parent.map(|p| p.1),
            parent_dxdec_rms_rad: parent.map(|p| p.2),
            ukf_rms_rad: mean(ukf),
            star_camera_rms_rad: star_camera,
            theory_rms_rad: theory,
        };
        log.write(&mut throws_channel, throw.start, throw.start, &message)?;
        if let (Some(channel), Some(errors)) = (difference_channel.as_mut(), &l.errors) {
            for k in range {
                let t = l.sample_times[k];
                let message = EvaluationDifferenceMsg {
                    throw: throw.index as u32,
                    t_in_throw_s: throw.offset_s(t),
                    ddec_rad: errors[k].ddec_rad,
                    dxdec_rad: errors[k].dxdec_rad,
                    sigma_dec_rad: l.sigmas[k].dec_rad,
                    sigma_dxdec_rad: l.sigmas[k].cross_dec_rad,
                };
                log.write(channel, t, t, &message)?;
            }
        }
    }
    let mut record = Record::new();
    record.insert("report".into(), report_json);
    if let Some(p) = &outcome.report.parent_difference {
        record.insert(
            "parent_difference.rms_rad".into(),
            metadata::format_f64(arcsec_to_rad(p.rms.rms_arcsec)),
        );
    }
    if let Some(s) = &outcome.report.star_camera_difference {
        if let Some(rms) = &s.rms {
            record.insert(
                "star_camera_difference.rms_rad".into(),
                metadata::format_f64(arcsec_to_rad(rms.rms_arcsec)),
            );
        }
        if let Some(eq4) = &s.paper_eq4 {
            record.insert(
                "star_camera_difference.paper_eq4.rms_rad".into(),
                metadata::format_f64(arcsec_to_rad(eq4.rms.rms_arcsec)),
            );
        }
    }
    if let Some(u) = &outcome.report.ukf_estimate {
        record.insert(
            "ukf_estimate.rms_rad".into(),
            metadata::format_f64(arcsec_to_rad(u.rms_arcsec)),
        );
    }
    log.metadata(EVALUATION_RECORD, &record)?;
    log.finish()
}

/// The parent at `t` between samples (linear in the angles, ra unwrapped), for points that
/// fall between gyro samples (star-camera solutions); None outside the samples.
pub fn truth_at(sample_times: &[Timestamp], truth: &[Attitude], t: Timestamp) -> Option<Attitude> {
    let k = sample_times.partition_point(|&s| s < t);
    if sample_times.get(k) == Some(&t) {
        return truth.get(k).copied();
    }
    if k == 0 || k >= sample_times.len() {
        return None;
    }
    let (a, b) = (truth[k - 1], truth[k]);
    let f =
        t.seconds_since(sample_times[k - 1]) / sample_times[k].seconds_since(sample_times[k - 1]);
    let lerp = |x: f64, dx: f64| x + f * dx;
    use crate::model::units::wrap_pi;
    Some(Attitude::new(
        lerp(a.ra_rad, wrap_pi(b.ra_rad - a.ra_rad)),
        lerp(a.dec_rad, b.dec_rad - a.dec_rad),
        lerp(a.roll_rad, wrap_pi(b.roll_rad - a.roll_rad)),
    ))
}

/// Points per series in the figures (enough for the eye, light for the file).
const PLOT_POINTS: usize = 3000;

/// Sky differences as a series in arcseconds at times from `t0`.
fn sky_series(
    points: impl Iterator<Item = (Timestamp, SkyDifference)>,
    t0: Timestamp,
) -> SkySeries {
    let mut s = SkySeries::default();
    for (t, d) in points {
        s.t_s.push(t.seconds_since(t0));
        s.dec_arcsec.push(rad_to_arcsec(d.ddec_rad));
        s.cross_dec_arcsec.push(rad_to_arcsec(d.dxdec_rad));
    }
    s
}

/// Fig. 7's data: about five throws around the middle of the selection.
fn difference_streams(
    args: &EvaluateRequest,
    outcome: &Outcome,
    truth: &[Attitude],
    errors: &[SkyDifference],
) -> Result<Option<DifferenceStreams>> {
    let l = &outcome.loaded;
    let throws = &outcome.evaluation.throws;
    let Some(middle) = throws.get(throws.len() / 2) else {
        return Ok(None);
    };
    let w0 = middle.start.offset_by_s(-2.0).unwrap_or(middle.start);
    let w1 = w0
        .offset_by_s(5.0 * args.throw_s + 4.0)
        .unwrap_or(middle.end);
    let k0 = l.sample_times.partition_point(|&t| t < w0);
    let k1 = l.sample_times.partition_point(|&t| t <= w1);
    let times = &l.sample_times[k0..k1];
    let average = sky_series(
        times.iter().copied().zip(errors[k0..k1].iter().copied()),
        w0,
    );
    let sigma = sky_series(
        times.iter().zip(&l.sigmas[k0..k1]).map(|(&t, s)| {
            (
                t,
                SkyDifference {
                    ddec_rad: s.dec_rad,
                    dxdec_rad: s.cross_dec_rad,
                    droll_rad: 0.0,
                },
            )
        }),
        w0,
    );
    let recon = LogFile::open(&args.recon)?;
    let recon_topics = recon.topics()?;
    let pass = |topic: &str| -> Result<Option<SkySeries>> {
        if !recon_topics.contains(topic) {
            return Ok(None);
        }
        let messages = recon.read_topic::<AttitudeEstimateMsg>(topic, Some((w0, w1)))?;
        let points = messages.iter().filter_map(|m| {
            let a = Attitude::new(m.message.ra_rad, m.message.dec_rad, m.message.roll_rad);
            truth_at(&l.sample_times, truth, m.log_time)
                .map(|p| (m.log_time, sky_difference(&a, &p)))
        });
        Ok(Some(sky_series(points, w0).thinned(PLOT_POINTS)))
    };
    let solutions_of = |zero: bool| {
        let series = sky_series(
            l.solutions
                .iter()
                .filter(|s| s.time >= w0 && s.time <= w1 && (s.camera == 0) == zero)
                .filter_map(|s| {
                    let a = s.attitude?;
                    truth_at(&l.sample_times, truth, s.time)
                        .map(|p| (s.time, sky_difference(&a, &p)))
                }),
            w0,
        );
        (!series.t_s.is_empty()).then_some(series)
    };
    Ok(Some(DifferenceStreams {
        title: format!(
            "Reconstructed − parent over five throws from {} (fig. 7)",
            middle.start
        ),
        average: average.thinned(PLOT_POINTS),
        sigma: sigma.thinned(PLOT_POINTS),
        forward: pass(topics::RECONSTRUCTION_FORWARD)?,
        backward: pass(topics::RECONSTRUCTION_BACKWARD)?,
        star_camera: solutions_of(true),
        other_cameras: solutions_of(false),
        bias: bias_panel(args, &recon, middle.start)?,
    }))
}

/// Fig. 7's lower panel: gyro 2's parent bias (200 s mean) and the filter's, over
/// ±1000 s, when both logs have them.
fn bias_panel(
    args: &EvaluateRequest,
    recon: &LogFile,
    centre: Timestamp,
) -> Result<Option<BiasPanel>> {
    let Some(flight_path) = &args.truth else {
        return Ok(None);
    };
    let flight = LogFile::open(flight_path)?;
    let truth_topic = topics::truth_gyro_bias(args.gyro_box);
    if !flight.topics()?.contains(truth_topic)
        || !recon.topics()?.contains(topics::RECONSTRUCTION_GYRO_BIAS)
    {
        return Ok(None);
    }
    let gyro = 1;
    let t0 = centre.offset_by_s(-1000.0).unwrap_or(centre);
    let t1 = centre.offset_by_s(1000.0).unwrap_or(centre);
    let truth = flight.read_topic::<GyroBiasTruthMsg>(truth_topic, Some((t0, t1)))?;
    let filter =
        recon.read_topic::<GyroBiasMsg>(topics::RECONSTRUCTION_GYRO_BIAS, Some((t0, t1)))?;
    if truth.len() < 2 || filter.is_empty() {
        return Ok(None);
    }
    let period_s = truth[1].log_time.seconds_since(truth[0].log_time).max(1e-6);
    let values: Vec<f64> = truth
        .iter()
        .map(|m| rad_to_arcsec(m.message.bias_rad_s[gyro]))
        .collect();
    let smoothed = running_mean(&values, (200.0 / period_s).round() as usize);
    let stride = truth.len().div_ceil(PLOT_POINTS).max(1);
    Ok(Some(BiasPanel {
        gyro: gyro + 1,
        truth_t_s: truth
            .iter()
            .step_by(stride)
            .map(|m| m.log_time.seconds_since(t0))
            .collect(),
        truth_arcsec_s: smoothed.iter().step_by(stride).copied().collect(),
        forward_t_s: filter
            .iter()
            .map(|m| m.log_time.seconds_since(t0))
            .collect(),
        forward_arcsec_s: filter
            .iter()
            .map(|m| rad_to_arcsec(m.message.forward_rad_s[gyro]))
            .collect(),
        backward_t_s: filter
            .iter()
            .map(|m| m.log_time.seconds_since(t0))
            .collect(),
        backward_arcsec_s: filter
            .iter()
            .map(|m| rad_to_arcsec(m.message.backward_rad_s[gyro]))
            .collect(),
    }))
}

/// The logs `evaluate` reads, which no output may overwrite.
fn inputs(args: &EvaluateRequest) -> Vec<&Path> {
    std::iter::once(args.recon.as_path())
        .chain(args.truth.as_deref())
        .chain(args.flight.as_deref())
        .collect()
}

/// `--plots DIR`: figs. 7–10 as SVG. Returns the files written.
pub fn write_plots(dir: &Path, args: &EvaluateRequest, outcome: &Outcome) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let mut written = Vec::new();
    let mut write = |name: &str, text: String| -> Result<()> {
        let path = dir.join(name);
        write_file(&path, text.as_bytes(), &inputs(args))?;
        written.push(path);
        Ok(())
    };
    let (l, e, r) = (&outcome.loaded, &outcome.evaluation, &outcome.report);
    let selection = format!(
        "{} throws of {} ± {} s",
        e.summary.n_selected, args.throw_s, args.throw_tolerance_s
    );
    if let (Some(truth), Some(errors)) = (&l.truth, &l.errors)
        && let Some(streams) = difference_streams(args, outcome, truth, errors)?
    {
        write(
            "fig7_difference_streams.svg",
            plots::difference_streams(&streams),
        )?;
    }
    if let Some(p) = &r.parent_difference {
        let text = plots::histograms(
            p,
            r.ukf_estimate.as_ref().map(|u| u.rms_arcsec),
            r.theory.as_ref().map(|t| t.white_noise_rms_arcsec),
            &format!("Parent difference over {selection} (fig. 8)"),
        );
        write("fig8_histograms.svg", text)?;
    }
    if let (Some(sc), Some(report)) = (
        &e.star_camera,
        r.star_camera_difference
            .as_ref()
            .and_then(|s| s.paper_eq4.as_ref()),
    ) {
        let length_s = args.throw_s;
        let combined: Vec<(f64, f64, f64)> = (0..=400)
            .map(|i| {
                let t_s = length_s * f64::from(i) / 400.0;
                let v = |c: &crate::eval::star_camera::AxisCurves| {
                    rad_to_arcsec(
                        combined_variance_rad2(&c.forward, &c.backward, t_s, length_s).sqrt(),
                    )
                };
                (t_s, v(&sc.dec), v(&sc.cross_dec))
            })
            .collect();
        let theory = e.theory.as_ref().map(|t| {
            (
                rad_to_arcsec(t.sigma_theta0_rad),
                t.inputs.sample_period_s,
                rad_to_arcsec(t.sigma_sc_rad),
            )
        });
        let text = plots::star_camera_curves(
            report,
            length_s,
            &combined,
            theory,
            &format!(
                "Star-camera difference, σ_t on a {length_s} s throw, over {selection} (figs. 9–10)"
            ),
        );
        write("fig9_star_camera_difference.svg", text)?;
    }
    Ok(written)
}
