//! The reconstruction of one span of gyro data: checks, runs between hard gaps, the
//! passes of each run, residuals. The flight is cut into such spans by
//! [`super::segments`](mod@super::segments).
//!
//! **Gaps.** The step between two gyro samples takes `dt` from their timestamps. A step
//! longer than `gap_limit_s` is reported and propagated as any other (the reading held,
//! its noise `σ·dt`), with the gap rate noise `σ_gap·dt` added since the motion in the gap
//! is unknown. A step longer than `hard_gap_limit_s` ends the run: the passes do not
//! cross it; each side is filtered on its own, the forward pass starting again at the
//! first solution after the gap, the backward pass at the last one before it. Solutions
//! inside such a gap, or outside the gyro data, are not considered.
//!
//! **Outliers at the start of a pass.** The gate needs a prediction: the solution a pass
//! starts on (the first of a run for the forward pass, the last for the backward one) is
//! taken as it is, and in the first throws after it the bias is still unknown (30″/s
//! prior: ~1000″ of prediction σ at 40 s), so the gate is wide. An outlier there is used,
//! drags the pass, and can make it reject good solutions. So after both passes of a run a
//! **consensus** is taken: a prediction is *trusted* once its pass has used
//! `trusted_after_solutions` (2) solutions since it (re)started, so its bias is pinned; a
//! solution is *excluded* when some pass rejected it with a trusted prediction and no pass
//! accepted it with one (a pass's starting solution is never a trusted acceptance, nor is
//! a rejection in a streak that made the pass restart: there the pass was lost, not the
//! solution wrong). Then both passes of the run are filtered again without the excluded
//! solutions (gate still on), at most `MAX_CONSENSUS_RERUNS` times, until nothing new is
//! excluded. A solution the other pass vouches for is kept, so a good solution rejected by
//! a pass that started on an outlier survives; the outlier, rejected by the other pass
//! once it is settled, goes. If the consensus would exclude more than half of a run's
//! solutions, nothing is excluded (then the predictions, not the solutions, are suspect).
//! Excluded solutions are reported as rejected in the residuals, with their innovations
//! against the passes of the last run (never applied), and each trusted rejection that
//! excluded it is listed in the rejections. A run with no trusted rejection is filtered
//! once, exactly as without the consensus; so is a run whose excluded solutions were all
//! refused by both passes with no pass restarting (a mid-flight outlier): neither pass
//! used them, and a re-run would repeat the run.
//!
//! **Segments** are planned in [`super::segments`](mod@super::segments).

use std::ops::Range;

use nalgebra::Vector3;

use super::config::{FilterConfig, MAX_CONSENSUS_RERUNS};
use super::error::FilterError;
use super::inputs::{
    BANK_STATES, FilterInputs, GyroModel, GyroSample, LARGE_BANK_STATES, StarCameraSolution,
    validate_fix, validate_gyro, validate_model,
};
use super::output::{
    Gap, Pass, Reconstruction, Rejection, Residual, SkyInnovation, Stats, append_vec as append,
};
use super::pass::{PassContext, RunOutput, lagged_reading};
use super::step::step_attitude;
use super::ukf::StepModel;
use crate::model::attitude::Attitude;
use crate::model::time::Timestamp;

/// A span to filter, the samples kept from it, and the time window of its solutions.
type SpanPlan = (Range<usize>, Range<usize>, (Timestamp, Option<Timestamp>));

/// The checked inputs shared by every span.
struct Prepared {
    fixes: Vec<StarCameraSolution>,
    /// Gaps with the index of the sample before them.
    gaps: Vec<(usize, Gap)>,
    runs: usize,
}

fn prepare(inputs: &FilterInputs, config: &FilterConfig) -> Result<Prepared, FilterError> {
    config.validate()?;
    validate_model(inputs.model)?;
    validate_gyro(inputs.gyro)?;
    for fix in inputs.fixes {
        validate_fix(fix)?;
    }
    let mut fixes = inputs.fixes.to_vec();
    fixes.sort_by_key(|fix| (fix.t, fix.camera));
    if config.solution_sigma_scale != 1.0 {
        for fix in &mut fixes {
            fix.sigma_ra_rad *= config.solution_sigma_scale;
            fix.sigma_dec_rad *= config.solution_sigma_scale;
            fix.sigma_roll_rad *= config.solution_sigma_scale;
        }
    }
    let mut gaps = Vec::new();
    for (k, pair) in inputs.gyro.windows(2).enumerate() {
        let duration_s = pair[1].t.seconds_since(pair[0].t);
        if duration_s > config.gap_limit_s {
            gaps.push((
                k,
                Gap {
                    start: pair[0].t,
                    end: pair[1].t,
                    duration_s,
                    restarted: duration_s > config.hard_gap_limit_s,
                },
            ));
        }
    }
    let runs = usize::from(!inputs.gyro.is_empty()) + gaps.iter().filter(|g| g.1.restarted).count();
    Ok(Prepared { fixes, gaps, runs })
}

/// Nanoseconds of a non-negative duration in seconds (configuration values).
fn nanos(duration_s: f64) -> u64 {
    (duration_s * 1e9).round() as u64
}

fn context<'a>(
    inputs: &FilterInputs<'a>,
    prepared: &'a Prepared,
    config: &'a FilterConfig,
    n: usize,
) -> PassContext<'a> {
    PassContext {
        gyro: inputs.gyro,
        fixes: &prepared.fixes,
        step_model: StepModel::new(inputs.model, config, n),
        config,
        lag_ns: (inputs.model.readout_lag_s * 1e9).round() as i64,
        pass_interval_ns: config.pass_output_interval_s.map(nanos),
        bias_interval_ns: config.bias_output_interval_s.map(nanos),
    }
}

/// Filters the samples `span` and returns what falls in `keep` (samples) and in the time
/// window `window` (solutions, rejections); gaps whose first sample is in `keep`.
fn run_span<const N: usize>(
    ctx: &PassContext,
    prepared: &Prepared,
    span: Range<usize>,
    keep: Range<usize>,
    window: (Timestamp, Option<Timestamp>),
) -> Result<Reconstruction, FilterError> {
    let gyro = ctx.gyro;
    let in_window = |t: Timestamp| t >= window.0 && window.1.is_none_or(|end| t < end);
    let mut result = Reconstruction::default();
    let mut run_start = span.start;
    while run_start < span.end {
        // The run ends at the first hard gap or at the span's end.
        let mut run_end = run_start + 1;
        while run_end < span.end
            && gyro[run_end].t.seconds_since(gyro[run_end - 1].t) <= ctx.config.hard_gap_limit_s
        {
            run_end += 1;
        }
        let run = run_start..run_end;
        run_start = run_end;
        let keep_run = run.start.max(keep.start)..run.end.min(keep.end);
        if keep_run.is_empty() {
            continue;
        }
        let (t_first, t_last) = (gyro[run.start].t, gyro[run.end - 1].t);
        let fixes = ctx.fixes.partition_point(|f| f.t < t_first)
            ..ctx.fixes.partition_point(|f| f.t <= t_last);
        let (out, excluded, reruns) = run_with_consensus::<N>(ctx, run, fixes.clone(), keep_run)?;
        result.stats.excluded += excluded;
        result.stats.consensus_reruns += reruns;
        add_residuals(ctx, &fixes, &out, &in_window, &mut result.residuals);
        result.steps_merge(out, &in_window);
    }
    result.gaps.extend(
        prepared
            .gaps
            .iter()
            .filter(|(k, _)| keep.contains(k))
            .map(|(_, gap)| *gap),
    );
    Ok(result)
}

/// The passes of one run, repeated without the solutions the consensus excludes (module
/// documentation); with the number of solutions excluded and of re-runs.
fn run_with_consensus<const N: usize>(
    ctx: &PassContext,
    run: Range<usize>,
    fixes: Range<usize>,
    keep: Range<usize>,
) -> Result<(RunOutput, usize, usize), FilterError> {
    let mut excluded = vec![false; fixes.len()];
    let mut out = ctx.run::<N>(run.clone(), fixes.clone(), keep.clone(), &excluded)?;
    let Some(gate_chi2) = ctx
        .config
        .gate_chi2
        .filter(|_| ctx.config.outlier_consensus)
    else {
        return Ok((out, 0, 0));
    };
    let mut evidence = Vec::new();
    let mut reruns = 0;
    for _ in 0..MAX_CONSENSUS_RERUNS {
        let new = consensus(&out, &excluded);
        let total = excluded.iter().filter(|&&x| x).count() + new.len();
        if new.is_empty() || 2 * total > fixes.len() {
            break;
        }
        // Refused by both passes and no pass restarted: neither pass used them, so a
        // re-run would repeat this run exactly (a mid-flight outlier): keep it.
        let refused = |v: Option<SkyInnovation>| v.is_some_and(|v| v.rejected);
        let restarted = |v: &Option<SkyInnovation>| {
            v.is_some_and(|v| !v.rejected && (v.chi2 > gate_chi2 || v.chi2.is_nan()))
        };
        if new
            .iter()
            .all(|&i| refused(out.fwd[i]) && refused(out.bwd[i]))
            && !out.fwd.iter().chain(&out.bwd).any(restarted)
        {
            for &i in &new {
                excluded[i] = true;
            }
            break;
        }
        for &i in &new {
            excluded[i] = true;
            let fix = &ctx.fixes[fixes.start + i];
            let judged = [
                (Pass::Forward, out.fwd[i], out.fwd_trusted[i]),
                (Pass::Backward, out.bwd[i], out.bwd_trusted[i]),
            ];
            for (pass, innovation, trusted) in judged {
                if let Some(innovation) = innovation.filter(|v| trusted && v.rejected) {
                    evidence.push(Rejection {
                        t: fix.t,
                        camera: fix.camera,
                        pass,
                        chi2: innovation.chi2,
                        gate_chi2,
                    });
                }
            }
        }
        out = ctx.run::<N>(run.clone(), fixes.clone(), keep.clone(), &excluded)?;
        reruns += 1;
    }
    if !evidence.is_empty() {
        out.rejections.extend(evidence);
        out.rejections
            .sort_by_key(|r| (r.t, r.camera, r.pass == Pass::Backward));
    }
    let count = excluded.iter().filter(|&&x| x).count();
    Ok((out, count, reruns))
}

/// The solutions (run indices) not yet excluded that a trusted prediction rejected and
/// none accepted.
fn consensus(out: &RunOutput, excluded: &[bool]) -> Vec<usize> {
    let verdict = |innovation: Option<SkyInnovation>, trusted: bool, rejected: bool| {
        trusted && innovation.is_some_and(|v| v.rejected == rejected)
    };
    (0..excluded.len())
        .filter(|&i| {
            let rejected = verdict(out.fwd[i], out.fwd_trusted[i], true)
                || verdict(out.bwd[i], out.bwd_trusted[i], true);
            let accepted = verdict(out.fwd[i], out.fwd_trusted[i], false)
                || verdict(out.bwd[i], out.bwd_trusted[i], false);
            !excluded[i] && rejected && !accepted
        })
        .collect()
}

/// One [`Residual`] per solution of the run inside the window; `dt_prev`/`dt_next` to the
/// nearest solutions of the run used by both passes.
fn add_residuals(
    ctx: &PassContext,
    fixes: &Range<usize>,
    out: &RunOutput,
    in_window: &impl Fn(Timestamp) -> bool,
    residuals: &mut Vec<Residual>,
) {
    let rejected =
        |i: usize| out.fwd[i].is_some_and(|s| s.rejected) || out.bwd[i].is_some_and(|s| s.rejected);
    let count = fixes.len();
    let mut previous_used: Vec<Option<Timestamp>> = vec![None; count];
    let mut last = None;
    for (i, slot) in previous_used.iter_mut().enumerate() {
        *slot = last;
        if !rejected(i) {
            last = Some(ctx.fixes[fixes.start + i].t);
        }
    }
    let mut next_used = None;
    let mut reversed = Vec::with_capacity(count);
    for i in (0..count).rev() {
        let fix = &ctx.fixes[fixes.start + i];
        if in_window(fix.t) {
            reversed.push(Residual {
                t: fix.t,
                camera: fix.camera,
                dt_prev_s: previous_used[i].map(|t| fix.t.seconds_since(t)),
                dt_next_s: next_used.map(|t: Timestamp| t.seconds_since(fix.t)),
                rejected: rejected(i),
                fwd: out.fwd[i],
                bwd: out.bwd[i],
            });
        }
        if !rejected(i) {
            next_used = Some(fix.t);
        }
    }
    residuals.extend(reversed.into_iter().rev());
}

impl Reconstruction {
    fn steps_merge(&mut self, out: RunOutput, in_window: &impl Fn(Timestamp) -> bool) {
        append(&mut self.averaged, out.averaged);
        append(&mut self.forward, out.forward);
        append(&mut self.backward, out.backward);
        append(&mut self.bias_forward, out.bias_forward);
        append(&mut self.bias_backward, out.bias_backward);
        self.rejections
            .extend(out.rejections.into_iter().filter(|r| in_window(r.t)));
        self.stats.steps += out.steps;
    }

    fn finish_stats(&mut self, inputs: &FilterInputs, prepared: &Prepared) {
        self.stats = Stats {
            gyro_samples: inputs.gyro.len(),
            estimated_samples: self.averaged.len(),
            steps: self.stats.steps,
            solutions: inputs.fixes.len(),
            solutions_considered: self.residuals.len(),
            solutions_used: self.residuals.iter().filter(|r| !r.rejected).count(),
            rejections: self.rejections.len(),
            runs: prepared.runs,
            excluded: self.stats.excluded,
            consensus_reruns: self.stats.consensus_reruns,
        };
    }
}

fn dispatch(
    inputs: &FilterInputs,
    config: &FilterConfig,
    spans: &[SpanPlan],
) -> Result<Reconstruction, FilterError> {
    let prepared = prepare(inputs, config)?;
    let n = inputs.model.bias_model.states();
    let ctx = context(inputs, &prepared, config, n);
    let one =
        |(span, keep, window): &(Range<usize>, Range<usize>, (Timestamp, Option<Timestamp>))| {
            let (span, keep) = (span.clone(), keep.clone());
            match n {
                3 => run_span::<3>(&ctx, &prepared, span, keep, *window),
                6 => run_span::<6>(&ctx, &prepared, span, keep, *window),
                BANK_STATES => run_span::<BANK_STATES>(&ctx, &prepared, span, keep, *window),
                _ => run_span::<LARGE_BANK_STATES>(&ctx, &prepared, span, keep, *window),
            }
        };
    let parts: Vec<Reconstruction> = spans.iter().map(one).collect::<Result<_, _>>()?;
    let mut result = Reconstruction::default();
    let total = |f: fn(&Reconstruction) -> usize| parts.iter().map(f).sum::<usize>();
    result.averaged.reserve(total(|p| p.averaged.len()));
    result.forward.reserve(total(|p| p.forward.len()));
    result.backward.reserve(total(|p| p.backward.len()));
    for part in parts {
        result.append(part);
    }
    result.finish_stats(inputs, &prepared);
    Ok(result)
}

/// Reconstructs the attitude at every gyro sample: forward and backward passes over the
/// whole record (each run between hard gaps), averaged by inverse covariance.
pub fn reconstruct(
    inputs: &FilterInputs,
    config: &FilterConfig,
) -> Result<Reconstruction, FilterError> {
    let n = inputs.gyro.len();
    let window = (inputs.gyro.first().map_or(Timestamp(0), |g| g.t), None);
    dispatch(inputs, config, &[(0..n, 0..n, window)])
}

/// The forward pass's innovation at every solution, each run between hard gaps filtered
/// afresh (no consensus, no backward pass): what a likelihood of the filter's noise
/// model needs ([`crate::calib::noise_fit`]). `None` where a solution started its run's
/// pass; solutions outside the gyro span are left out.
pub fn forward_innovations(
    inputs: &FilterInputs,
    config: &FilterConfig,
) -> Result<Vec<Option<SkyInnovation>>, FilterError> {
    let prepared = prepare(inputs, config)?;
    let n = inputs.model.bias_model.states();
    let ctx = context(inputs, &prepared, config, n);
    let gyro = inputs.gyro;
    let mut out = Vec::new();
    let mut run_start = 0;
    while run_start < gyro.len() {
        let mut run_end = run_start + 1;
        while run_end < gyro.len()
            && gyro[run_end].t.seconds_since(gyro[run_end - 1].t) <= config.hard_gap_limit_s
        {
            run_end += 1;
        }
        let run = run_start..run_end;
        run_start = run_end;
        let (t_first, t_last) = (gyro[run.start].t, gyro[run.end - 1].t);
        let fixes = ctx.fixes.partition_point(|f| f.t < t_first)
            ..ctx.fixes.partition_point(|f| f.t <= t_last);
        let innovations = match n {
            3 => ctx.forward_innovations::<3>(run, fixes)?,
            6 => ctx.forward_innovations::<6>(run, fixes)?,
            BANK_STATES => ctx.forward_innovations::<BANK_STATES>(run, fixes)?,
            _ => ctx.forward_innovations::<LARGE_BANK_STATES>(run, fixes)?,
        };
        out.extend(innovations);
    }
    Ok(out)
}

/// Dead reckoning with the filter's own step: from `start` at the first sample, the
/// attitude at every gyro sample with the bias `bias_rad_s` removed (readout lag handled
/// as the filter does). What a filter with no solutions after the first would predict.
pub fn dead_reckon(
    start: Attitude,
    gyro: &[GyroSample],
    model: &GyroModel,
    bias_rad_s: &Vector3<f64>,
) -> Vec<Attitude> {
    let lag_ns = (model.readout_lag_s * 1e9).round() as i64;
    let mut attitudes = Vec::with_capacity(gyro.len());
    let mut attitude = start;
    for k in 0..gyro.len() {
        attitudes.push(attitude);
        if k + 1 < gyro.len() {
            let dt_s = gyro[k + 1].t.seconds_since(gyro[k].t);
            let omega =
                model.camera_from_gyro_scaled * (lagged_reading(gyro, k, lag_ns) - bias_rad_s);
            attitude = step_attitude(&attitude, &(omega * dt_s));
        }
    }
    attitudes
}
