//! One run of gyro data (no hard gap inside): the forward and the backward pass, run at
//! the same time from either end ([`PassContext::run`]), combined sample by sample.
//!
//! **Timeline and double counting.** At gyro sample `k`:
//! - the forward estimate `F_k` is taken *after* the updates with every solution at
//!   `t ≤ t_k` (solutions exactly at `t_k` are applied before `F_k` is stored; those
//!   strictly inside `(t_k, t_k+1)` are applied within the step, which is split there);
//! - the backward estimate `B_k` is taken *before* the updates with the solutions at
//!   exactly `t_k`: it is the backward prediction from the solutions at `t > t_k`.
//!
//! So `F_k` and `B_k` use disjoint sets of solutions whose union is all of them, and their
//! inverse-covariance average counts each solution once. A solution alone in its run
//! starts the forward pass at its time and is never seen by the backward pass before it,
//! so the averaged σ there is the solution's own, not σ/√2 (tested). The bias prior is
//! the one piece of information both passes hold; it is weak (30″/s) and not removed.
//!
//! **Readout lag.** The reading logged at `t_j` describes the interval starting at
//! `t_j − lag`; for the step `[t_k, t_k+1)` the filter uses the readings interpolated
//! linearly (in log time) at `t_k + lag` — exactly reading `k` when the lag is 0. Past
//! the last reading (the last `lag` of the data) the last reading is held.
//!
//! **Backward pass.** The same prediction run on time reversed: the step from `t_k+1`
//! back to `t_k` holds the negated reading `−g̃_k`, so its bias states estimate `−b`
//! (flipped back on output and before the full-state combination).

use std::ops::Range;

use nalgebra::Vector3;

use super::combine::{combine_packed, combine_removing_prior, lower_index, pack_state, packed_len};
use super::config::{Combination, FilterConfig};
use super::error::FilterError;
use super::inputs::{GyroSample, StarCameraSolution};
use super::output::{BiasEstimate, Estimate, Pass, Rejection, SkyInnovation};
use super::ukf::{BankSteps, DEC, RA, ROLL, StepModel, UkfState};
use crate::model::attitude::Attitude;
use crate::model::time::Timestamp;

/// What the passes of one reconstruction share.
pub struct PassContext<'a> {
    /// All gyro samples of the reconstruction (also those beyond a segment, for the lag).
    pub gyro: &'a [GyroSample],
    /// All solutions, sorted by time.
    pub fixes: &'a [StarCameraSolution],
    /// The prediction model.
    pub step_model: StepModel,
    /// The configuration.
    pub config: &'a FilterConfig,
    /// The readout lag in ns.
    pub lag_ns: i64,
    /// Pass estimates kept every this many ns (`Some(0)`: every sample).
    pub pass_interval_ns: Option<u64>,
    /// Bias estimates kept every this many ns.
    pub bias_interval_ns: Option<u64>,
}

/// The outputs of one run, in time order.
#[derive(Default)]
pub struct RunOutput {
    pub averaged: Vec<Estimate>,
    pub forward: Vec<Estimate>,
    pub backward: Vec<Estimate>,
    pub bias_forward: Vec<BiasEstimate>,
    pub bias_backward: Vec<BiasEstimate>,
    /// Per solution of the run: forward then backward innovation (`None`: started the pass).
    pub fwd: Vec<Option<SkyInnovation>>,
    pub bwd: Vec<Option<SkyInnovation>>,
    /// Per solution of the run: the forward pass judged it with a *trusted* prediction —
    /// one made after at least `trusted_after_solutions` solutions used since the pass
    /// (re)started (its bias pinned) whose σ on the sky (Dec and cross-Dec of S) is at
    /// most `trusted_sigma_rad` (not across a gap that lost the angles); not a solution
    /// the pass (re)started on, and not a
    /// rejection in a streak that ended in a restart (the pass was lost, not the solution
    /// wrong). Excluded solutions are never trusted.
    pub fwd_trusted: Vec<bool>,
    /// The same for the backward pass.
    pub bwd_trusted: Vec<bool>,
    pub rejections: Vec<Rejection>,
    pub steps: usize,
}

/// One pass in progress: its state, the next solution, and what it has produced.
struct PassState<const N: usize> {
    state: Option<UkfState<N>>,
    consecutive_rejections: u32,
    /// Forward: the next solution to apply; backward: one past it.
    next: usize,
    /// Index of the run's first solution (innovations are per solution of the run).
    first: usize,
    /// Per solution of the run: left out by the consensus (see `reconstruct`); its
    /// innovation is computed against the prediction but never applied.
    excluded: Vec<bool>,
    /// Solutions used since the pass (re)started, the starting one included.
    used: u32,
    /// The run indices of the current streak of gate rejections.
    streak: Vec<usize>,
    /// Per solution of the run: the innovation (`None`: started the pass, or not reached).
    innovations: Vec<Option<SkyInnovation>>,
    /// Per solution of the run: judged by a trusted prediction (see [`RunOutput::fwd_trusted`]).
    trusted: Vec<bool>,
    rejections: Vec<Rejection>,
    steps: usize,
    /// A bias bank's step factors ([`BankSteps`]).
    bank_steps: BankSteps,
}

impl<const N: usize> PassState<N> {
    fn new(next: usize, fixes: &Range<usize>, excluded: &[bool]) -> Self {
        Self {
            state: None,
            consecutive_rejections: 0,
            next,
            first: fixes.start,
            excluded: excluded.to_vec(),
            used: 0,
            streak: Vec::new(),
            innovations: vec![None; fixes.len()],
            trusted: vec![false; fixes.len()],
            rejections: Vec::new(),
            steps: 0,
            bank_steps: BankSteps::default(),
        }
    }
}

impl PassContext<'_> {
    /// The reading for the step `[t_k, t_k+1)` ([`lagged_reading`]).
    #[inline]
    pub fn lagged_reading(&self, k: usize) -> Vector3<f64> {
        lagged_reading(self.gyro, k, self.lag_ns)
    }

    fn keep(&self, interval_ns: Option<u64>, k: usize) -> bool {
        match interval_ns {
            None => false,
            Some(0) => true,
            Some(interval) => {
                // Sample k starts a new bucket of `interval` from the first sample: with
                // times increasing, one division (the end of the previous sample's bucket).
                let origin = self.gyro[0].t.as_nanos();
                k == 0 || {
                    let previous = self.gyro[k - 1].t.as_nanos() - origin;
                    self.gyro[k].t.as_nanos() - origin >= (previous / interval + 1) * interval
                }
            }
        }
    }

    /// Starts or updates a pass with solution `index`, recording its innovation (`None`:
    /// started) and whether its prediction was trusted. An excluded solution never starts
    /// the pass nor updates it; its innovation is computed, marked rejected, and leaves
    /// the rejection streak alone (it is not reported again as a gate rejection).
    fn apply_fix<const N: usize>(
        &self,
        pass: &mut PassState<N>,
        index: usize,
        which: Pass,
    ) -> Result<(), FilterError> {
        let fix = &self.fixes[index];
        let i = index - pass.first;
        let update_failed = |_| FilterError::NotPositiveDefinite {
            t: fix.t,
            stage: "star-camera update",
        };
        if pass.excluded[i] {
            if let Some(current) = &mut pass.state {
                // A gate below any χ²: the innovation without the update.
                let innovation = current
                    .update(fix, Some(f64::NEG_INFINITY))
                    .map_err(update_failed)?;
                pass.innovations[i] = Some(innovation);
            }
            return Ok(());
        }
        let Some(current) = &mut pass.state else {
            pass.state = Some(UkfState::from_fix_for(
                fix,
                self.config.initial_bias_sigma_rad_s,
                &self.step_model,
            ));
            pass.used = 1;
            return Ok(());
        };
        let innovation = current
            .update(fix, self.config.gate_chi2)
            .map_err(update_failed)?;
        let trusted = pass.used >= self.config.trusted_after_solutions
            && innovation.sigma_ddec_rad.max(innovation.sigma_dxdec_rad)
                <= self.config.trusted_sigma_rad;
        pass.innovations[i] = Some(innovation);
        pass.trusted[i] = trusted;
        if innovation.rejected {
            pass.consecutive_rejections += 1;
            // Lost: the prediction, not the solutions, is wrong (e.g. uncalibrated gyro
            // angles). Restart the pass from this solution, keeping the bias estimate
            // but with its prior uncertainty restored. The innovation is still reported,
            // not as a rejection; the streak's rejections were not trusted judgements.
            if self
                .config
                .restart_after_rejections
                .is_some_and(|n| pass.consecutive_rejections > n)
            {
                pass.consecutive_rejections = 0;
                current.restart_from_fix_for(
                    fix,
                    self.config.initial_bias_sigma_rad_s,
                    &self.step_model,
                );
                pass.used = 1;
                for j in pass.streak.drain(..) {
                    pass.trusted[j] = false;
                }
                pass.trusted[i] = false;
                if let Some(restarted) = &mut pass.innovations[i] {
                    restarted.rejected = false;
                }
                return Ok(());
            }
            pass.streak.push(i);
            pass.rejections.push(Rejection {
                t: fix.t,
                camera: fix.camera,
                pass: which,
                chi2: innovation.chi2,
                gate_chi2: self.config.gate_chi2.unwrap_or(f64::INFINITY),
            });
        } else {
            pass.consecutive_rejections = 0;
            pass.streak.clear();
            pass.used = pass.used.saturating_add(1);
        }
        Ok(())
    }

    #[allow(clippy::too_many_arguments)]
    fn predict<const N: usize>(
        &self,
        state: &mut Option<UkfState<N>>,
        bank_steps: &mut BankSteps,
        reading: &Vector3<f64>,
        dt_s: f64,
        dt_full_s: f64,
        t: Timestamp,
        steps: &mut usize,
    ) -> Result<(), FilterError> {
        if let Some(current) = state
            && dt_s > 0.0
        {
            *steps += 1;
            current
                .predict_with(&self.step_model, bank_steps, reading, dt_s, dt_full_s)
                .map_err(|_| FilterError::NotPositiveDefinite {
                    t,
                    stage: "prediction",
                })?;
        }
        Ok(())
    }

    /// Steps the forward pass over the samples `samples` (ascending, within `run`): at each
    /// sample the solutions at `t ≤ t_k` are applied, `at_sample` is given `F_k`, then the
    /// pass predicts to the next sample (solutions strictly inside the step split it).
    fn forward_over<const N: usize>(
        &self,
        pass: &mut PassState<N>,
        run: &Range<usize>,
        fixes: &Range<usize>,
        samples: Range<usize>,
        mut at_sample: impl FnMut(usize, &Option<UkfState<N>>) -> Result<(), FilterError>,
    ) -> Result<(), FilterError> {
        let last = run.end - 1;
        for k in samples {
            let t_k = self.gyro[k].t;
            while pass.next < fixes.end && self.fixes[pass.next].t <= t_k {
                self.apply_fix(pass, pass.next, Pass::Forward)?;
                pass.next += 1;
            }
            at_sample(k, &pass.state)?;
            if k == last {
                break;
            }
            let t_next = self.gyro[k + 1].t;
            let dt_full_s = seconds_between(t_k, t_next);
            let reading = self.lagged_reading(k);
            let mut t_now = t_k;
            while pass.next < fixes.end && self.fixes[pass.next].t < t_next {
                let t_fix = self.fixes[pass.next].t;
                let dt_s = seconds_between(t_now, t_fix);
                self.predict(
                    &mut pass.state,
                    &mut pass.bank_steps,
                    &reading,
                    dt_s,
                    dt_full_s,
                    t_fix,
                    &mut pass.steps,
                )?;
                self.apply_fix(pass, pass.next, Pass::Forward)?;
                t_now = t_fix;
                pass.next += 1;
            }
            let dt_s = seconds_between(t_now, t_next);
            self.predict(
                &mut pass.state,
                &mut pass.bank_steps,
                &reading,
                dt_s,
                dt_full_s,
                t_next,
                &mut pass.steps,
            )?;
        }
        Ok(())
    }

    /// Steps the backward pass over the samples `samples` (descending, within `run`): at
    /// each sample `at_sample` is given `B_k` (before the updates at `t_k`), then the
    /// solutions at `t ≥ t_k` are applied and the pass predicts back to the previous sample.
    fn backward_over<const N: usize>(
        &self,
        pass: &mut PassState<N>,
        run: &Range<usize>,
        fixes: &Range<usize>,
        samples: impl Iterator<Item = usize>,
        mut at_sample: impl FnMut(usize, &Option<UkfState<N>>) -> Result<(), FilterError>,
    ) -> Result<(), FilterError> {
        for k in samples {
            let t_k = self.gyro[k].t;
            at_sample(k, &pass.state)?;
            while pass.next > fixes.start && self.fixes[pass.next - 1].t >= t_k {
                pass.next -= 1;
                self.apply_fix(pass, pass.next, Pass::Backward)?;
            }
            if k == run.start {
                break;
            }
            let t_prev = self.gyro[k - 1].t;
            let dt_full_s = seconds_between(t_prev, t_k);
            let reading = -self.lagged_reading(k - 1);
            let mut t_now = t_k;
            while pass.next > fixes.start && self.fixes[pass.next - 1].t > t_prev {
                pass.next -= 1;
                let t_fix = self.fixes[pass.next].t;
                let dt_s = seconds_between(t_fix, t_now);
                self.predict(
                    &mut pass.state,
                    &mut pass.bank_steps,
                    &reading,
                    dt_s,
                    dt_full_s,
                    t_fix,
                    &mut pass.steps,
                )?;
                self.apply_fix(pass, pass.next, Pass::Backward)?;
                t_now = t_fix;
            }
            let dt_s = seconds_between(t_prev, t_now);
            self.predict(
                &mut pass.state,
                &mut pass.bank_steps,
                &reading,
                dt_s,
                dt_full_s,
                t_prev,
                &mut pass.steps,
            )?;
        }
        Ok(())
    }

    /// The forward pass alone over the samples `run` with the solutions `fixes`: each
    /// solution's innovation (`None`: it started the pass), for a likelihood.
    pub fn forward_innovations<const N: usize>(
        &self,
        run: Range<usize>,
        fixes: Range<usize>,
    ) -> Result<Vec<Option<SkyInnovation>>, FilterError> {
        let excluded = vec![false; fixes.len()];
        let mut pass = PassState::<N>::new(fixes.start, &fixes, &excluded);
        self.forward_over(&mut pass, &run, &fixes, run.clone(), |_, _| Ok(()))?;
        Ok(pass.innovations)
    }

    /// Runs the forward and the backward pass over the samples `run` (`a..b+1`) with the
    /// solutions `fixes`, combining at every sample of `keep`. `excluded` (one per solution
    /// of `fixes`) marks solutions neither pass may use (their innovations still computed).
    ///
    /// **Both passes at once.** `keep` is cut at its middle `mid`. First the forward pass
    /// runs up to `mid` keeping `F_k`, while the backward pass runs down to `mid` keeping
    /// `B_k`; then each carries on into the other's half and combines there with what the
    /// other kept. The two halves of each phase run in parallel (`rayon::join`); every
    /// pass does exactly the operations of one sequential pass, so the result does not
    /// depend on the threads, and only half of each pass's states is ever kept.
    pub fn run<const N: usize>(
        &self,
        run: Range<usize>,
        fixes: Range<usize>,
        keep: Range<usize>,
        excluded: &[bool],
    ) -> Result<RunOutput, FilterError> {
        let mid = keep.start + keep.len() / 2;
        let mut forward = PassState::<N>::new(fixes.start, &fixes, excluded);
        let mut backward = PassState::<N>::new(fixes.end, &fixes, excluded);
        // Phase 1: F_k for k in keep below mid, B_k for k in keep from mid up, packed
        // (the backward ones with their bias sign flipped for the combination).
        let packed = packed_len(self.step_model.packed_states(N));
        let mut forward_kept = KeptStates::new(packed, mid - keep.start);
        let mut backward_kept = KeptStates::new(packed, keep.end - mid);
        let (f, b) = rayon::join(
            || {
                self.forward_over(&mut forward, &run, &fixes, run.start..mid, |k, state| {
                    if keep.contains(&k) {
                        forward_kept.push(state.as_ref(), false, &self.step_model);
                    }
                    Ok(())
                })
            },
            || {
                self.backward_over(
                    &mut backward,
                    &run,
                    &fixes,
                    (mid..run.end).rev(),
                    |k, state| {
                        if keep.contains(&k) {
                            backward_kept.push(state.as_ref(), true, &self.step_model);
                        }
                        Ok(())
                    },
                )
            },
        );
        f?;
        b?;
        // Phase 2: each pass through the other's half, combining.
        let every_sample = |interval: Option<u64>, len: usize| match interval {
            Some(0) => len,
            _ => 0,
        };
        let output = |len: usize| RunOutput {
            averaged: Vec::with_capacity(len),
            forward: Vec::with_capacity(every_sample(self.pass_interval_ns, len)),
            backward: Vec::with_capacity(every_sample(self.pass_interval_ns, len)),
            ..RunOutput::default()
        };
        let mut upper = output(keep.end - mid);
        let mut lower = output(mid - keep.start);
        let (f, b) = rayon::join(
            || {
                let mut live = [0.0; MAX_PACKED];
                self.forward_over(&mut forward, &run, &fixes, mid..run.end, |k, state| {
                    if keep.contains(&k) {
                        let forward = state.as_ref().map(|state| {
                            pack_state(state, false, &self.step_model, &mut live);
                            &live[..packed]
                        });
                        let backward = backward_kept.get(keep.end - 1 - k);
                        self.emit::<N>(k, forward, backward, &mut upper)?;
                    }
                    Ok(())
                })
            },
            || {
                let mut live = [0.0; MAX_PACKED];
                self.backward_over(
                    &mut backward,
                    &run,
                    &fixes,
                    (run.start..mid).rev(),
                    |k, state| {
                        if keep.contains(&k) {
                            let backward = state.as_ref().map(|state| {
                                pack_state(state, true, &self.step_model, &mut live);
                                &live[..packed]
                            });
                            let forward = forward_kept.get(k - keep.start);
                            self.emit::<N>(k, forward, backward, &mut lower)?;
                        }
                        Ok(())
                    },
                )
            },
        );
        f?;
        b?;
        // The lower half was emitted backwards.
        fn joined<T>(mut lower: Vec<T>, upper: Vec<T>) -> Vec<T> {
            lower.reverse();
            lower.extend(upper);
            lower
        }
        let mut rejections = forward.rejections;
        rejections.extend(backward.rejections);
        rejections.sort_by_key(|r| (r.t, r.pass == Pass::Backward));
        Ok(RunOutput {
            averaged: joined(lower.averaged, upper.averaged),
            forward: joined(lower.forward, upper.forward),
            backward: joined(lower.backward, upper.backward),
            bias_forward: joined(lower.bias_forward, upper.bias_forward),
            bias_backward: joined(lower.bias_backward, upper.bias_backward),
            fwd: forward.innovations,
            bwd: backward.innovations,
            fwd_trusted: forward.trusted,
            bwd_trusted: backward.trusted,
            rejections,
            steps: forward.steps + backward.steps,
        })
    }

    /// The outputs at sample `k` from the packed `F_k` and backward state (its bias sign
    /// flipped back).
    fn emit<const N: usize>(
        &self,
        k: usize,
        forward: Option<&[f64]>,
        backward: Option<&[f64]>,
        out: &mut RunOutput,
    ) -> Result<(), FilterError> {
        let t = self.gyro[k].t;
        let n = self.step_model.packed_states(N);
        let averaged = match (forward, backward) {
            (Some(f), Some(b)) => Some(self.average::<N>(f, b, t, k)?),
            (Some(only), None) | (None, Some(only)) => Some(packed_estimate(t, k, only, n)),
            (None, None) => None,
        };
        out.averaged.extend(averaged);
        if self.keep(self.pass_interval_ns, k) {
            out.forward
                .extend(forward.map(|f| packed_estimate(t, k, f, n)));
            out.backward
                .extend(backward.map(|b| packed_estimate(t, k, b, n)));
        }
        if N > 3 && self.keep(self.bias_interval_ns, k) {
            out.bias_forward
                .extend(forward.map(|f| bias_estimate(t, f, n)));
            out.bias_backward
                .extend(backward.map(|b| bias_estimate(t, b, n)));
        }
        Ok(())
    }

    /// The combination of two packed states.
    fn average<const N: usize>(
        &self,
        forward: &[f64],
        backward: &[f64],
        t: Timestamp,
        k: usize,
    ) -> Result<Estimate, FilterError> {
        let failed = FilterError::NotPositiveDefinite {
            t,
            stage: "forward/backward combination",
        };
        let n = self.step_model.packed_states(N);
        let (x_f, p_f) = forward.split_at(n);
        let (x_b, p_b) = backward.split_at(n);
        let (x, variance) = match self.config.combination {
            Combination::FullState if n == 9 => {
                combine_removing_prior(x_f, p_f, x_b, p_b, &self.step_model.fast_prior_var)
            }
            Combination::FullState if n == 6 => combine_packed::<6>(x_f, p_f, x_b, p_b),
            Combination::FullState => combine_packed::<3>(x_f, p_f, x_b, p_b),
            // The angles' block is the start of the mean and of the lower triangle.
            Combination::Angles => combine_packed::<3>(x_f, p_f, x_b, p_b),
        }
        .ok_or(failed)?;
        Ok(estimate(t, k, &x, &variance))
    }
}

/// The longest packed state (9 states: a bank's).
const MAX_PACKED: usize = packed_len(9);

/// The packed states a pass keeps for the other's combination ([`pack_into`]), one per
/// sample, `None` where the pass had no state.
struct KeptStates {
    /// The length of one packed state.
    len: usize,
    values: Vec<f64>,
    present: Vec<bool>,
}

impl KeptStates {
    fn new(len: usize, samples: usize) -> Self {
        Self {
            len,
            values: Vec::with_capacity(samples * len),
            present: Vec::with_capacity(samples),
        }
    }

    #[inline]
    fn push<const N: usize>(
        &mut self,
        state: Option<&UkfState<N>>,
        flip_bias: bool,
        model: &StepModel,
    ) {
        let start = self.values.len();
        self.values.resize(start + self.len, 0.0);
        if let Some(state) = state {
            pack_state(state, flip_bias, model, &mut self.values[start..]);
        }
        self.present.push(state.is_some());
    }

    #[inline]
    fn get(&self, i: usize) -> Option<&[f64]> {
        self.present[i].then(|| &self.values[i * self.len..(i + 1) * self.len])
    }
}

/// The reading for the step `[t_k, t_k+1)`: the readings interpolated linearly in log time
/// at `t_k + lag` (the reading logged at `t_j` describes the interval from `t_j − lag`).
/// Exactly reading `k` for a zero lag; beyond either end of the data, the end reading.
#[inline]
pub fn lagged_reading(gyro: &[GyroSample], k: usize, lag_ns: i64) -> Vector3<f64> {
    // Relative to t_k: differences of log times fit an i64 (±292 years).
    let origin = gyro[k].t.as_nanos();
    let target_ns = lag_ns;
    let at = |j: usize| gyro[j].t.as_nanos().wrapping_sub(origin) as i64;
    let mut j = k;
    while j + 1 < gyro.len() && at(j + 1) <= target_ns {
        j += 1;
    }
    while j > 0 && at(j) > target_ns {
        j -= 1;
    }
    if at(j) >= target_ns || j + 1 == gyro.len() {
        // Exactly on a reading, or beyond the ends: that reading.
        return gyro[j].rate_rad_s;
    }
    let fraction = (target_ns - at(j)) as f64 / (at(j + 1) - at(j)) as f64;
    gyro[j].rate_rad_s + (gyro[j + 1].rate_rad_s - gyro[j].rate_rad_s) * fraction
}

/// `later − earlier` in seconds for `later ≥ earlier` (the filter's hot path: an integer
/// difference and one correctly rounded division, no 128-bit arithmetic).
#[inline]
pub fn seconds_between(earlier: Timestamp, later: Timestamp) -> f64 {
    (later.as_nanos() - earlier.as_nanos()) as f64 / 1e9
}

/// An estimate from a mean and the angles' variances (state order dec, roll, ra, …).
fn estimate(t: Timestamp, sample: usize, x: &Vector3<f64>, variance: &Vector3<f64>) -> Estimate {
    Estimate {
        t,
        sample,
        attitude: Attitude::new(x[RA], x[DEC], x[ROLL]),
        sigma_ra_rad: variance[RA].max(0.0).sqrt(),
        sigma_dec_rad: variance[DEC].max(0.0).sqrt(),
        sigma_roll_rad: variance[ROLL].max(0.0).sqrt(),
    }
}

/// The estimate of one packed state.
fn packed_estimate(t: Timestamp, sample: usize, packed: &[f64], n: usize) -> Estimate {
    let (x, p) = packed.split_at(n);
    let variance = Vector3::new(
        p[lower_index(0, 0)],
        p[lower_index(1, 1)],
        p[lower_index(2, 2)],
    );
    estimate(t, sample, &Vector3::new(x[0], x[1], x[2]), &variance)
}

/// The bias estimate of one packed state (the backward one with its sign flipped back).
fn bias_estimate(t: Timestamp, packed: &[f64], n: usize) -> BiasEstimate {
    let (x, p) = packed.split_at(n);
    let mut bias = Vector3::zeros();
    let mut sigma = Vector3::zeros();
    for r in 3..n.min(6) {
        bias[r - 3] = x[r];
        sigma[r - 3] = p[lower_index(r, r)].max(0.0).sqrt();
    }
    BiasEstimate {
        t,
        bias_rad_s: bias,
        sigma_rad_s: sigma,
    }
}
