//! `reconstruct`: the paper's UKF forward and backward, averaged by inverse covariance
//! (paper §3), over a flight read a batch of segments at a time.
//!
//! What it reads: the box's `/gyro/<A|B>`, the chosen cameras' `/star_camera/N/solution`,
//! and the `instrument` record (gains, readout lag, white noise, bias model, camera
//! alignment). The config overrides any of these, and gives the orientation angles, which
//! are zero (R = O = I) until a calibration fits them ([`crate::pipeline::calibrate`](mod@crate::pipeline::calibrate)).
//!
//! Before it reads, the flight's log times are audited ([`Flight::audit_time`]): a gyro
//! clock set back or jumped forward is refused; what the read repairs (messages out of
//! order, duplicates) and the solutions outside the gyro span are counted in the
//! [`Summary`] and told on stderr.
//!
//! [`reconstruct`] hands each segment's reconstruction, in time order, to a consumer;
//! [`crate::pipeline::reconstruction_log::write_reconstruction`] is the one that writes the
//! MCAP output, [`reconstruct_in_memory`] the one that keeps it.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;

use crate::calib::white_level::{WhiteLevel, WhiteLevelEstimator};
use crate::error::{Error, Result};
use crate::filter::fusion::Fusion;
use crate::filter::{
    FilterConfig, FilterError, GyroModel, GyroSample, Pass, Reconstruction, Segment,
    StarCameraSolution, reconstruct_segment, segments,
};
use crate::io::topics::GyroBoxId;
use crate::model::time::Timestamp;
use crate::pipeline::config::{
    CameraChoice, GyroChoice, ReconstructConfig, ResolvedBox, resolve_box_in,
};
use crate::pipeline::flight::{CameraSource, Flight};
use crate::pipeline::progress::Progress;

/// What a reconstruction runs with, checked: built from a config and the command's
/// choices by [`ReconstructOptions::new`].
#[derive(Clone, Debug)]
pub struct ReconstructOptions {
    /// The config (`--config`, a `calibrate` output, or the defaults).
    pub config: ReconstructConfig,
    /// The file the config came from, if any (recorded as an input).
    pub config_path: Option<PathBuf>,
    /// The gyro box, or both.
    pub gyro_box: GyroChoice,
    /// The star camera(s).
    pub camera: CameraChoice,
    /// The forward, backward and bias streams at every sample, not decimated.
    pub full_rate: bool,
    /// A progress bar on stderr (when it is a terminal); `new` sets it.
    pub progress: bool,
}

impl ReconstructOptions {
    /// Checks the config's filter settings.
    pub fn new(
        config: ReconstructConfig,
        config_path: Option<PathBuf>,
        gyro_box: impl Into<GyroChoice>,
        camera: CameraChoice,
        full_rate: bool,
    ) -> Result<Self> {
        let gyro_box = gyro_box.into();
        config.filter.validate()?;
        Ok(ReconstructOptions {
            config,
            config_path,
            gyro_box,
            camera,
            full_rate,
            progress: true,
        })
    }

    /// The filter's settings with the output intervals of these options.
    pub fn filter_config(&self) -> FilterConfig {
        let mut filter_config = self.config.filter.clone();
        let interval = if self.full_rate {
            0.0
        } else {
            self.config.output.pass_interval_s
        };
        filter_config.pass_output_interval_s = Some(interval);
        filter_config.bias_output_interval_s = Some(interval);
        filter_config
    }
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
    /// Gyro samples out of log-time order in the file, re-sorted ([`crate::io::timeline`]).
    pub gyro_out_of_order: u64,
    /// Gyro samples at the log time of another, used once.
    pub gyro_duplicates: u64,
    /// Solutions out of log-time order in the file, re-sorted.
    pub solutions_out_of_order: u64,
    /// Solutions at the log time of another of their camera, used once.
    pub solution_duplicates: u64,
    /// Solutions before the first gyro sample or after the last, not used.
    pub solutions_outside_gyro_span: u64,
    /// With both boxes: samples of box A alone (box B had no reading about them).
    pub one_box_samples: u64,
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

impl CalibrationSummary {
    /// The summary of a calibration report.
    pub fn of(r: &crate::calib::CalibrationReport) -> Self {
        CalibrationSummary {
            iterations: r.iterations,
            cost: r.cost,
            termination: r.termination.clone(),
            misalignment_rad: r.misalignment_rad,
            rotation_rad: r.rotation_rad,
            unconstrained: r.unconstrained.clone(),
            read_s: r.read_s,
            fit_s: r.fit_s,
        }
    }
}

/// Seconds per phase.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Timing {
    pub read_s: f64,
    pub filter_s: f64,
    pub write_s: f64,
    pub total_s: f64,
}

/// What a run used and found, beside the segments handed on.
#[derive(Clone, Debug)]
pub struct Run {
    /// The counts and times.
    pub summary: Summary,
    /// The box's model as the filter ran it (box A's with both boxes).
    pub resolved: ResolvedBox,
    /// With both boxes: box B's model, and how the two were combined.
    pub second: Option<(ResolvedBox, Fusion)>,
    /// The filter's settings as run.
    pub filter_config: FilterConfig,
    /// Each box's gyro white levels measured from its readings (None: too few).
    pub white_levels: Vec<(GyroBoxId, Option<WhiteLevel>)>,
}

fn filter_error(path: &Path, e: FilterError) -> Error {
    match e {
        FilterError::InvalidSolution {
            t, camera, field, ..
        } => Error::InvalidValue {
            path: path.to_path_buf(),
            topic: crate::io::topics::star_camera_solution(camera),
            log_time: t,
            field: field.to_string(),
            reason: e.to_string(),
        },
        other => other.into(),
    }
}

/// Reads and filters the flight a segment batch at a time, so memory does not grow with
/// it: each batch's gyro span is read through the chunk index, its segments filtered
/// with their margins (in parallel across the batch, [`reconstruct_segment`]), and each
/// segment's core handed to `consume` in time order. `started` is when the command
/// began (the summary's total time counts from it); time spent in `consume` is counted
/// as writing.
pub fn reconstruct(
    flight: &Flight,
    options: &ReconstructOptions,
    started: Instant,
    consume: &mut dyn FnMut(Reconstruction) -> Result<()>,
) -> Result<Run> {
    let config = &options.config;
    let boxes = options.gyro_box.boxes();
    let gyro_topics = boxes
        .iter()
        .map(|&id| flight.gyro_topic(id))
        .collect::<Result<Vec<_>>>()?;
    let mut resolved_boxes = Vec::new();
    for &id in boxes {
        resolved_boxes.push(resolve_box_in(flight, config, id)?);
    }
    let fusion = match resolved_boxes.as_slice() {
        [(_, a), (_, b)] => Some(Fusion::new(a, b)?),
        _ => None,
    };
    let model = fusion.map_or(resolved_boxes[0].1, |f| f.model);
    let gyro_topic = gyro_topics[0];
    let sources = flight.camera_sources(config, options.camera)?;
    let filter_config = options.filter_config();
    let audit = flight.audit_time(gyro_topic, &sources, filter_config.gap_limit_s)?;
    let mut other_gyro = (0, 0);
    for topic in &gyro_topics[1..] {
        let other = flight.audit_time(topic, &[], filter_config.gap_limit_s)?;
        other_gyro.0 += other.gyro.out_of_order;
        other_gyro.1 += other.gyro.duplicates;
    }
    let reader = BatchReader {
        flight,
        topics: &gyro_topics,
        sources: &sources,
        fusion: fusion.as_ref(),
    };
    let mut timing = Timing {
        read_s: started.elapsed().as_secs_f64(),
        ..Timing::default()
    };
    let plan = match flight.log().topic_time_bounds(gyro_topic) {
        Some((first, last)) => segments(
            first,
            last,
            filter_config.segment_length_s,
            filter_config.overlap_s,
        ),
        // No summary (a truncated log): one segment, read by streaming.
        None => vec![Segment::WHOLE],
    };
    let mut per_camera = BTreeMap::<u32, CameraCounts>::new();
    let mut summary = Summary {
        gyro_out_of_order: audit.gyro.out_of_order + other_gyro.0,
        gyro_duplicates: audit.gyro.duplicates + other_gyro.1,
        solutions_out_of_order: audit.events.iter().map(|c| c.out_of_order).sum(),
        solution_duplicates: audit.events.iter().map(|c| c.duplicates).sum(),
        solutions_outside_gyro_span: audit.outside_gyro_span.len() as u64,
        ..Summary::default()
    };
    let batch = rayon::current_num_threads().max(1);
    let mut bar = Progress::new("reconstruct", options.progress);
    let mut done = 0u64;
    let total = plan.len() as u64;
    let groups: Vec<&[Segment]> = plan.chunks(batch).collect();
    // What the last batch read of this batch's span (its margins overlap): the end of
    // the last read, and the samples and solutions from this batch's start.
    let mut carried: Option<(Timestamp, Vec<GyroSample>, Vec<StarCameraSolution>)> = None;
    let mut white_levels: Vec<WhiteLevelEstimator> =
        boxes.iter().map(|_| WhiteLevelEstimator::new()).collect();
    for (g, group) in groups.iter().enumerate() {
        let reading = Instant::now();
        // The batch's span, each chunk read once; the first batch from the start of the
        // file and the last to its end, so that every solution is read.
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
            // Only the part not read yet; the lists join in time order (all the carried
            // times ≤ read_to < all the new ones).
            Some((read_to, mut gyro, mut fixes)) if read_to < to => {
                let rest = (Timestamp::from_nanos(read_to.as_nanos() + 1), to);
                let more = reader.read(rest)?;
                summary.one_box_samples += more.one_box as u64;
                more.add_white_levels(&mut white_levels);
                gyro.extend(more.gyro);
                fixes.extend(more.fixes);
                (gyro, fixes)
            }
            _ => {
                let read = reader.read((from, to))?;
                summary.one_box_samples += read.one_box as u64;
                read.add_white_levels(&mut white_levels);
                (read.gyro, read.fixes)
            }
        };
        // Each solution counted by one batch: the one whose cores hold it (the first
        // batch also those before, the last those after).
        let own_from = if first_batch { from } else { group[0].core.0 };
        let own_to = group[group.len() - 1].core.1;
        summary.solutions += batch_fixes
            .iter()
            .filter(|f| f.t >= own_from && (last_batch || f.t < own_to))
            .count();
        timing.read_s += reading.elapsed().as_secs_f64();
        let filtering = Instant::now();
        let results = filter_batch(
            flight.path(),
            group,
            &gyro,
            &batch_fixes,
            &model,
            &filter_config,
        );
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
            for x in &r.residuals {
                let counts = per_camera.entry(x.camera).or_default();
                counts.solutions += 1;
                counts.rejected += usize::from(x.rejected);
            }
            for x in &r.rejections {
                let counts = per_camera.entry(x.camera).or_default();
                match x.pass {
                    Pass::Forward => counts.forward_rejections += 1,
                    Pass::Backward => counts.backward_rejections += 1,
                }
            }
            summary.gaps += r.gaps.len();
            summary.restarts += r.gaps.iter().filter(|g| g.restarted).count();
            report(flight.path(), &r);
            consume(r)?;
        }
        timing.write_s += writing.elapsed().as_secs_f64();
        done += group.len() as u64;
        bar.update(done, total);
    }
    bar.finish();
    // Under --salvage: the chunks left out, each once.
    for finding in flight.log().take_findings() {
        eprintln!("warning: {finding}");
    }
    if summary.solutions == 0 {
        // Without a fix there is no absolute attitude to integrate from.
        return Err(Error::NoMessages {
            path: flight.path().to_path_buf(),
            topic: sources
                .iter()
                .map(|s| s.topic.clone())
                .collect::<Vec<_>>()
                .join(", "),
            need: "a reconstruction needs star-camera solutions to start from".into(),
        });
    }
    if let Some(warning) = rejection_warning(&per_camera) {
        eprintln!("warning: {}: {warning}", flight.path().display());
    }
    if summary.one_box_samples > 0 {
        eprintln!(
            "note: {}: {} of {} samples had box A's reading alone (box B had none about them): the filter's noise model, the two boxes', understates theirs",
            flight.path().display(),
            summary.one_box_samples,
            summary.samples
        );
    }
    summary.timing = timing;
    let mut resolved_boxes = resolved_boxes.into_iter().map(|(r, _)| r);
    let resolved = resolved_boxes.next().expect("one box at least");
    Ok(Run {
        summary,
        resolved,
        second: resolved_boxes.next().zip(fusion),
        filter_config,
        white_levels: boxes
            .iter()
            .copied()
            .zip(white_levels.into_iter().map(WhiteLevelEstimator::finish))
            .collect(),
    })
}

/// Box B's readings are read this far beyond a batch's span, so that box A's samples at
/// its ends are fused as every other (and the same whatever the batches), ns.
const SECOND_BOX_EDGE_NS: u64 = 1_000_000_000;

/// Reads a batch's span: the reference box's samples (with two boxes, the fused ones)
/// and the solutions.
struct BatchReader<'a> {
    flight: &'a Flight,
    topics: &'a [&'static str],
    sources: &'a [CameraSource],
    fusion: Option<&'a Fusion>,
}

/// What [`BatchReader::read`] read.
struct BatchRead {
    /// The samples the filter reads.
    gyro: Vec<GyroSample>,
    fixes: Vec<StarCameraSolution>,
    /// With two boxes, each box's own readings within the span (for its white level;
    /// one box's are `gyro`).
    raw: Vec<Vec<GyroSample>>,
    /// Fused samples of box A alone.
    one_box: usize,
}

impl BatchRead {
    fn add_white_levels(&self, estimators: &mut [WhiteLevelEstimator]) {
        if self.raw.is_empty() {
            estimators[0].add(&self.gyro);
        }
        for (estimator, raw) in estimators.iter_mut().zip(&self.raw) {
            estimator.add(raw);
        }
    }
}

impl BatchReader<'_> {
    fn read(&self, range: (Timestamp, Timestamp)) -> Result<BatchRead> {
        let (mut raw, fixes) = self
            .flight
            .read_batch_of(self.topics, self.sources, range)?;
        let Some(fusion) = self.fusion else {
            return Ok(BatchRead {
                gyro: raw.pop().expect("one box"),
                fixes,
                raw: Vec::new(),
                one_box: 0,
            });
        };
        // Box B a second beyond each end (log times are far from either limit).
        let (start, end) = (range.0.as_nanos(), range.1.as_nanos());
        let before = (
            Timestamp::from_nanos(start.saturating_sub(SECOND_BOX_EDGE_NS)),
            Timestamp::from_nanos(start.saturating_sub(1)),
        );
        let after = (
            Timestamp::from_nanos(end.saturating_add(1)),
            Timestamp::from_nanos(end.saturating_add(SECOND_BOX_EDGE_NS)),
        );
        let mut b = Vec::new();
        if start > 0 {
            b.extend(self.flight.read_gyro(self.topics[1], before)?);
        }
        b.extend_from_slice(&raw[1]);
        if end < u64::MAX {
            b.extend(self.flight.read_gyro(self.topics[1], after)?);
        }
        let fused = fusion.fuse(&raw[0], &b);
        Ok(BatchRead {
            gyro: fused.samples,
            fixes,
            one_box: fused.one_box,
            raw: std::mem::take(&mut raw),
        })
    }
}

/// The segments of one batch, filtered in parallel: each result in the batch's order.
fn filter_batch(
    path: &Path,
    group: &[Segment],
    gyro: &[GyroSample],
    fixes: &[StarCameraSolution],
    model: &GyroModel,
    config: &FilterConfig,
) -> Vec<Result<Reconstruction>> {
    use rayon::prelude::*;
    group
        .par_iter()
        .map(|segment| {
            reconstruct_segment(gyro, fixes, model, config, segment)
                .map_err(|e| filter_error(path, e))
        })
        .collect()
}

/// [`reconstruct`] with the segments joined into one reconstruction in memory (for a
/// flight that fits: tests, benchmarks, scripts).
pub fn reconstruct_in_memory(
    flight: &Flight,
    options: &ReconstructOptions,
) -> Result<(Reconstruction, Run)> {
    let mut all = Reconstruction::default();
    let run = reconstruct(flight, options, Instant::now(), &mut |r| {
        all.append(r);
        Ok(())
    })?;
    Ok((all, run))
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

/// One camera's residuals: the solutions the filter had, those either pass's gate
/// rejected, and the rejections of each pass.
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq)]
struct CameraCounts {
    solutions: usize,
    rejected: usize,
    forward_rejections: usize,
    backward_rejections: usize,
}

/// The warning when the gate rejected more than half of the solutions, in all or of one
/// camera (at least 4). Uncalibrated gyro angles reject every camera's alike. Two cameras
/// whose alignment is off disagree with each other: either one camera is rejected far
/// more often, or (cameras triggered together) each pass rejects whichever of a pair comes
/// second, so the forward pass's rejections are mostly one camera's and the backward's
/// the other's.
fn rejection_warning(per_camera: &BTreeMap<u32, CameraCounts>) -> Option<String> {
    let total = per_camera
        .values()
        .fold(CameraCounts::default(), |a, c| CameraCounts {
            solutions: a.solutions + c.solutions,
            rejected: a.rejected + c.rejected,
            forward_rejections: a.forward_rejections + c.forward_rejections,
            backward_rejections: a.backward_rejections + c.backward_rejections,
        });
    let mostly_rejected = |c: &CameraCounts| c.solutions >= 4 && c.rejected * 2 > c.solutions;
    if !mostly_rejected(&total) && !per_camera.values().any(mostly_rejected) {
        return None;
    }
    let head = format!(
        "{} of {} solutions were rejected by the gate",
        total.rejected, total.solutions
    );
    if per_camera.len() < 2 {
        return Some(format!(
            "{head}: the gyro orientation angles are probably not calibrated (give them in --config, or calibrate)"
        ));
    }
    let counts: Vec<String> = per_camera
        .iter()
        .map(|(camera, c)| format!("camera {camera}: {} of {}", c.rejected, c.solutions))
        .collect();
    let rate = |c: &CameraCounts| c.rejected as f64 / c.solutions.max(1) as f64;
    let (lowest, highest) = per_camera.values().fold((1.0f64, 0.0f64), |(lo, hi), c| {
        (lo.min(rate(c)), hi.max(rate(c)))
    });
    // The camera with at least 3/4 of a pass's rejections (of at least 4), if any.
    let dominant = |of: fn(&CameraCounts) -> usize, all: usize| {
        per_camera
            .iter()
            .find(|(_, c)| all >= 4 && 4 * of(c) >= 3 * all)
            .map(|(camera, _)| *camera)
    };
    let forward = dominant(|c| c.forward_rejections, total.forward_rejections);
    let backward = dominant(|c| c.backward_rejections, total.backward_rejections);
    let passes_disagree = matches!((forward, backward), (Some(f), Some(b)) if f != b);
    let cause = if highest - lowest > 0.25 || passes_disagree {
        "the cameras disagree: camera 1's alignment to camera 0 is probably off (calibrate --fit camera-alignment), or the gyro orientation angles are not calibrated"
    } else {
        "the gyro orientation angles are probably not calibrated (give them in --config, or calibrate)"
    };
    Some(format!("{head} ({}): {cause}", counts.join(", ")))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `(camera, solutions, rejected)`, the rejections split evenly between the passes.
    fn counts(list: &[(u32, usize, usize)]) -> BTreeMap<u32, CameraCounts> {
        list.iter()
            .map(|&(camera, solutions, rejected)| {
                let counts = CameraCounts {
                    solutions,
                    rejected,
                    forward_rejections: rejected / 2,
                    backward_rejections: rejected - rejected / 2,
                };
                (camera, counts)
            })
            .collect()
    }

    #[test]
    fn one_camera_mostly_rejected_blames_the_gyro_angles() {
        let w = rejection_warning(&counts(&[(0, 100, 60)])).expect("a warning");
        assert_eq!(
            w,
            "60 of 100 solutions were rejected by the gate: the gyro orientation angles are probably not calibrated (give them in --config, or calibrate)"
        );
        assert_eq!(rejection_warning(&counts(&[(0, 100, 50)])), None);
        assert_eq!(rejection_warning(&counts(&[(0, 3, 3)])), None);
    }

    #[test]
    fn two_cameras_rejected_unalike_blame_the_alignment() {
        // Camera 1 all rejected: half of all, but all of one camera.
        let w = rejection_warning(&counts(&[(0, 100, 0), (1, 100, 100)])).expect("a warning");
        assert!(w.starts_with("100 of 200 solutions were rejected by the gate (camera 0: 0 of 100, camera 1: 100 of 100): the cameras disagree"), "{w}");
        assert!(w.contains("--fit camera-alignment"), "{w}");
        // Both alike: the gyro angles.
        let w = rejection_warning(&counts(&[(0, 100, 70), (1, 100, 80)])).expect("a warning");
        assert!(w.ends_with("(give them in --config, or calibrate)"), "{w}");
        assert_eq!(
            rejection_warning(&counts(&[(0, 100, 1), (1, 100, 2)])),
            None
        );
    }

    #[test]
    fn pairs_rejected_second_in_each_pass_blame_the_alignment() {
        // Triggered together: forward rejects camera 1's of each pair, backward camera 0's.
        let mut c = counts(&[(0, 100, 70), (1, 100, 72)]);
        let zero = c.get_mut(&0).expect("camera 0");
        (zero.forward_rejections, zero.backward_rejections) = (2, 68);
        let one = c.get_mut(&1).expect("camera 1");
        (one.forward_rejections, one.backward_rejections) = (70, 2);
        let w = rejection_warning(&c).expect("a warning");
        assert!(w.contains("the cameras disagree"), "{w}");
        // The same counts split evenly between the passes: the gyro angles.
        let w = rejection_warning(&counts(&[(0, 100, 70), (1, 100, 72)])).expect("a warning");
        assert!(!w.contains("the cameras disagree"), "{w}");
    }
}
