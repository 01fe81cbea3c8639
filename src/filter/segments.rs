//! The segment planner: the flight cut into cores of `segment_length_s` from its first
//! gyro sample (never from the thread count), each filtered with `overlap_s` of data on
//! either side whose estimates (and the passes' warm-up there) are then discarded.
//! Segments are independent, so the result does not depend on how many threads run them.
//!
//! The commands stream a flight through it a batch of segments at a time
//! ([`reconstruct_segment`] on each, in parallel); [`reconstruct_segmented`] is the same
//! for a flight held in memory.

use rayon::prelude::*;

use super::config::FilterConfig;
use super::error::FilterError;
use super::inputs::{FilterInputs, GyroModel, GyroSample, StarCameraSolution};
use super::output::{Reconstruction, Stats};
use super::reconstruct::reconstruct;
use crate::model::time::Timestamp;

/// One segment of the flight: its core (whose estimates are kept) and the span filtered
/// (core plus margins on both sides).
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Segment {
    /// `[start, end)` of log time.
    pub core: (Timestamp, Timestamp),
    /// `[start, end]` of log time.
    pub span: (Timestamp, Timestamp),
}

impl Segment {
    /// One segment over all time (a log whose time span is not known before reading).
    pub const WHOLE: Segment = Segment {
        core: (Timestamp(0), Timestamp(u64::MAX)),
        span: (Timestamp(0), Timestamp(u64::MAX)),
    };
}

/// Cuts `[first, last]` into cores of `length_s` with `overlap_s` margins. The cut depends
/// on the config only, never on the thread count.
pub fn segments(first: Timestamp, last: Timestamp, length_s: f64, overlap_s: f64) -> Vec<Segment> {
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
pub fn core_of(mut r: Reconstruction, core: (Timestamp, Timestamp)) -> Reconstruction {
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

/// Filters `segment`: the samples of `gyro` and the solutions of `fixes` inside its span
/// (both sorted by time, covering at least the span) through [`reconstruct`], keeping
/// its core.
pub fn reconstruct_segment(
    gyro: &[GyroSample],
    fixes: &[StarCameraSolution],
    model: &GyroModel,
    config: &FilterConfig,
    segment: &Segment,
) -> Result<Reconstruction, FilterError> {
    let inside = |t: Timestamp| t >= segment.span.0 && t <= segment.span.1;
    let a = gyro.partition_point(|s| s.t < segment.span.0);
    let b = gyro.partition_point(|s| s.t <= segment.span.1);
    let seg_fixes: Vec<StarCameraSolution> =
        fixes.iter().filter(|f| inside(f.t)).copied().collect();
    let inputs = FilterInputs {
        gyro: &gyro[a..b],
        fixes: &seg_fixes,
        model,
    };
    reconstruct(&inputs, config).map(|r| core_of(r, segment.core))
}

/// A flight in memory through the planner: every segment by [`reconstruct_segment`], in
/// parallel, joined in time order. Agrees with [`reconstruct`] when the margins are long
/// against the time over which a solution still informs the estimate (the bias
/// timescale); identical whatever the number of threads. The statistics are the
/// flight's: counts of the joined output, steps and consensus re-runs summed over the
/// segments (margins included).
pub fn reconstruct_segmented(
    inputs: &FilterInputs,
    config: &FilterConfig,
) -> Result<Reconstruction, FilterError> {
    config.validate()?;
    let (Some(first), Some(last)) = (inputs.gyro.first(), inputs.gyro.last()) else {
        return reconstruct(inputs, config);
    };
    let mut fixes = inputs.fixes.to_vec();
    fixes.sort_by_key(|f| (f.t, f.camera));
    let plan = segments(first.t, last.t, config.segment_length_s, config.overlap_s);
    let parts: Vec<Reconstruction> = plan
        .par_iter()
        .map(|segment| reconstruct_segment(inputs.gyro, &fixes, inputs.model, config, segment))
        .collect::<Result<_, _>>()?;
    let mut result = Reconstruction::default();
    for part in parts {
        result.append(part);
    }
    result.stats = Stats {
        gyro_samples: inputs.gyro.len(),
        estimated_samples: result.averaged.len(),
        steps: result.stats.steps,
        solutions: inputs.fixes.len(),
        solutions_considered: result.residuals.len(),
        solutions_used: result.residuals.iter().filter(|r| !r.rejected).count(),
        rejections: result.rejections.len(),
        runs: 1 + result.gaps.iter().filter(|g| g.restarted).count(),
        excluded: result.stats.excluded,
        consensus_reruns: result.stats.consensus_reruns,
    };
    Ok(result)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_plan_covers_the_flight_once_with_margins() {
        let first = Timestamp::from_nanos(1_000_000_000_000);
        let last = Timestamp::from_nanos(first.as_nanos() + 25_000_000_000);
        let plan = segments(first, last, 10.0, 2.0);
        assert_eq!(plan.len(), 3);
        assert_eq!(plan[0].core.0, first);
        assert_eq!(plan[2].core.1.as_nanos(), last.as_nanos() + 1);
        for pair in plan.windows(2) {
            assert_eq!(pair[0].core.1, pair[1].core.0);
        }
        assert_eq!(
            plan[1].span.0.as_nanos(),
            plan[1].core.0.as_nanos() - 2_000_000_000
        );
        assert_eq!(
            plan[1].span.1.as_nanos(),
            plan[1].core.1.as_nanos() + 2_000_000_000
        );
    }
}
