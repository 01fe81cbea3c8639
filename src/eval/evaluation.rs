//! The whole evaluation on plain values: throws from the residual times, the three
//! methods over them, the theory for their own lengths, the map domain and the
//! consistency check. The CLI reads the logs into [`EvalInputs`]; nothing here touches
//! a file.

use crate::eval::metrics::{
    Confidence, Nees, ParentDifference, SkySigma, UkfEstimate, confidence, nees, parent_difference,
    ukf_estimate,
};
use crate::eval::six_state::{MismatchedDifference, WhiteSource, six_state_mismatched};
use crate::eval::smoother::{TwoStateDifference, two_state_difference};
use crate::eval::star_camera::{
    CurveOptions, GrowthModel, ResidualSample, StarCameraDifference, star_camera_difference,
};
use crate::eval::theory;
use crate::eval::throws::{Throw, ThrowSelection, ThrowSummary, select_throws, summarise};
use crate::model::attitude::{Attitude, SkyDifference};
use crate::model::time::Timestamp;
use crate::model::units::arcsec_to_rad;

/// The bias of the paper's table row "uncorrected 20″/s bias on a 40 s throw".
pub const PAPER_BIAS_ARCSEC_S: f64 = 20.0;

/// What the instrument record says, for the theory.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct TheoryInputs {
    /// The gyro white-noise density `d` (`gyro_box.X.white_noise_rad_s_per_sqrt_hz`, or the
    /// old per-sample key at 100.16 Hz as `σ/√100.16`), rad/s/√Hz: the angle random walk.
    pub gyro_white_noise_rad_s_per_sqrt_hz: f64,
    /// With two boxes fused (`gyro_white_noise_rad_s_per_sqrt_hz` is then their combined
    /// density): box A's own, for appendix A of one box beside the two boxes'.
    pub one_box_gyro_white_rad_s_per_sqrt_hz: Option<f64>,
    /// The gyro sample period, s: the log's own (median) interval.
    pub sample_period_s: f64,
    /// The star camera's σ on the sky, rad.
    pub sigma_sc_rad: f64,
    /// The gyro bias random walk the filter assumed
    /// (`gyro_box.X.bias_random_walk_rad_s_per_sqrt_s`), rad/s/√s.
    pub gyro_bias_random_walk_rad_s_per_sqrt_s: Option<f64>,
    /// The white densities of the box's three gyros measured from their own readings
    /// (`reconstruct`'s `reconstruction` record,
    /// `gyro_box.X.measured_white_noise_rad_s_per_sqrt_hz`), rad/s/√Hz.
    pub measured_gyro_white_rad_s_per_sqrt_hz: Option<[f64; 3]>,
    /// The white density the filter ran with, where the reconstruction says
    /// (`reconstruction` record; it differs from the instrument's after `--fit noise`).
    pub filter_gyro_white_rad_s_per_sqrt_hz: Option<f64>,
    /// The scale the filter put on the solutions' σ's (`reconstruction` record; 1 if absent).
    pub filter_solution_sigma_scale: f64,
}

/// Everything the evaluation reads, as plain slices.
#[derive(Copy, Clone, Debug)]
pub struct EvalInputs<'a> {
    /// Log times of the averaged solution's samples, sorted.
    pub sample_times: &'a [Timestamp],
    /// Its σ's on the sky at those samples.
    pub sigmas: &'a [SkySigma],
    /// Reconstructed minus true at those samples (simulations only).
    pub errors: Option<&'a [SkyDifference]>,
    /// Log times of the residuals the filter did not reject, with the residuals.
    pub residual_times: &'a [Timestamp],
    pub residuals: &'a [ResidualSample],
    /// The reconstructed (averaged) attitude at `sample_times`: the motion the
    /// six-state model ([`crate::eval::six_state`]) integrates.
    pub attitudes: Option<&'a [Attitude]>,
    /// For the theory, when the instrument is known.
    pub theory: Option<TheoryInputs>,
}

/// How to evaluate.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct EvalOptions {
    pub selection: ThrowSelection,
    /// Star-camera bins (width, minimum count).
    pub curves: CurveOptions,
    /// Appendix B: hits per pixel and consecutive hits per crossing (1600 and 53).
    pub hits_per_pixel: f64,
    pub consecutive_hits: f64,
    /// The map-domain requirement, rad (10″).
    pub map_requirement_rad: f64,
}

impl Default for EvalOptions {
    fn default() -> Self {
        EvalOptions {
            selection: ThrowSelection::default(),
            curves: CurveOptions::default(),
            hits_per_pixel: 1600.0,
            consecutive_hits: 53.0,
            map_requirement_rad: arcsec_to_rad(10.0),
        }
    }
}

/// The theory for the selected throws.
#[derive(Clone, Debug, PartialEq)]
pub struct Theory {
    /// σθ0 = d·√Δt, the angle error one sample adds (Δt the log's median interval), rad.
    pub sigma_theta0_rad: f64,
    pub sigma_sc_rad: f64,
    pub inputs: TheoryInputs,
    /// Appendix A over the selected throws at their own lengths, rad.
    pub white_noise_rms_rad: f64,
    /// With two boxes: appendix A over the same throws for box A alone, rad.
    pub one_box_white_noise_rms_rad: Option<f64>,
    /// Appendix A for one throw of the nominal length, and its leading term, rad.
    pub white_noise_nominal_rad: f64,
    pub leading_term_nominal_rad: f64,
    pub mean_samples_per_throw: f64,
    /// The paper's 20″/s uncorrected over a nominal throw: forward only (bT/√3) and
    /// averaged forward/backward by eq. 18–21 with the white noise, rad.
    pub uncorrected_bias_forward_rms_rad: f64,
    pub uncorrected_bias_averaged_rms_rad: f64,
    /// Eq. 18 with the bias-like term the star-camera fit found (σS = √b·dt), when
    /// it found one: `(√b rad/s, RMS rad with the terms added linearly as eq. 18 does,
    /// RMS rad with them independent)`.
    pub fitted_bias: Option<(f64, f64, f64)>,
}

/// Appendix B applied to the measured RMS.
#[derive(Clone, Debug, PartialEq)]
pub struct MapDomain {
    pub hits_per_pixel: f64,
    pub consecutive_hits: f64,
    /// P = hits / consecutive hits.
    pub independent_hits: f64,
    /// The throw RMS it is computed from, and which method gave it.
    pub throw_rms_rad: f64,
    pub from: &'static str,
    /// σ_P = RMS/√P, rad.
    pub rms_rad: f64,
    /// The map requirement and the throw RMS that meets it, rad.
    pub requirement_map_rad: f64,
    pub requirement_throw_rad: f64,
}

/// The filter's σ's against what it achieves.
#[derive(Clone, Debug, PartialEq)]
pub struct Consistency {
    /// UKF estimate over the measured RMS, and which method measured it (the parent
    /// difference with the truth, else the star-camera headline).
    pub ukf_over_measured: f64,
    pub measured_from: &'static str,
    pub verdict: Confidence,
    /// From the flight data alone, never the truth (None without the headline).
    pub flight: Option<FlightConsistency>,
    /// NEES of the averaged solution against the truth (simulations only).
    pub nees: Option<Nees>,
    pub nees_verdict: Option<Confidence>,
}

/// What the filter was told against what the flight's data say, each as claimed over
/// measured (below 0.8: the filter was told too little error, over-confident).
#[derive(Clone, Debug, PartialEq)]
pub struct FlightConsistency {
    /// The UKF estimate over the star-camera headline: the pointing σ's it claims.
    pub ukf_over_headline: f64,
    /// The filter's gyro white density (the one it ran with: the reconstruction's
    /// record, else the instrument's) over the one measured from the gyros' spectrum
    /// (None: not measured).
    pub gyro_white_record_over_measured: Option<f64>,
    /// The solutions' σ's as the filter used them (stated, times its scale) over their
    /// real ones (the filter's scale / the headline's fitted σ scale), and
    /// whether it is off 1 by more than three times its own 1σ (only then does it count).
    pub solution_sigma_stated_over_fitted: f64,
    pub solution_sigma_significant: bool,
    /// Over-confident if any of the three is, else under-confident if any is.
    pub verdict: Confidence,
}

impl FlightConsistency {
    fn new(ukf: f64, white: Option<f64>, sigma: f64, sigma_ln_sigma: f64) -> Self {
        // A short flight's few roll residuals leave the σ scale loose (±10 % on half
        // an hour): it counts only where it is determined.
        let significant = sigma.ln().abs() > 3.0 * sigma_ln_sigma;
        let verdicts: Vec<Confidence> = [Some(ukf), white, significant.then_some(sigma)]
            .into_iter()
            .flatten()
            .map(confidence)
            .collect();
        let verdict = if verdicts.contains(&Confidence::OverConfident) {
            Confidence::OverConfident
        } else if verdicts.contains(&Confidence::UnderConfident) {
            Confidence::UnderConfident
        } else {
            Confidence::Consistent
        };
        FlightConsistency {
            ukf_over_headline: ukf,
            gyro_white_record_over_measured: white,
            solution_sigma_stated_over_fitted: sigma,
            solution_sigma_significant: significant,
            verdict,
        }
    }
}

/// Everything computed.
#[derive(Clone, Debug, PartialEq)]
pub struct Evaluation {
    pub selection: ThrowSelection,
    pub throws: Vec<Throw>,
    pub summary: ThrowSummary,
    pub parent: Option<ParentDifference>,
    pub ukf: Option<UkfEstimate>,
    /// The star-camera headline: the mismatched six-state model
    /// (`eval::six_state::six_state_mismatched`), the white level held at the gyros'
    /// measured one (or the record's), the rest fitted to the residuals.
    pub headline: Option<MismatchedDifference>,
    /// The paper's eq. 4–6 on the binned residuals (`star_camera_difference.paper_eq4`).
    pub star_camera: Option<StarCameraDifference>,
    /// A diagnostic: the star-camera difference on the two-state model (`eval::smoother`).
    pub two_state: Option<TwoStateDifference>,
    /// Residuals left out as warm-up (forward, backward).
    pub warm_up_left_out: (usize, usize),
    pub theory: Option<Theory>,
    pub map_domain: Option<MapDomain>,
    pub consistency: Option<Consistency>,
}

/// Leaves forward residuals of the first `warm_up_s` and backward ones of the last out.
fn without_warm_up(
    times: &[Timestamp],
    residuals: &[ResidualSample],
    warm_up_s: f64,
) -> (Vec<ResidualSample>, (usize, usize)) {
    let (Some(&first), Some(&last)) = (times.iter().min(), times.iter().max()) else {
        return (Vec::new(), (0, 0));
    };
    let mut left_out = (0, 0);
    let kept = times
        .iter()
        .zip(residuals)
        .map(|(&t, r)| {
            let mut r = *r;
            if t.seconds_since(first) < warm_up_s && r.forward.take().is_some() {
                left_out.0 += 1;
            }
            if last.seconds_since(t) < warm_up_s && r.backward.take().is_some() {
                left_out.1 += 1;
            }
            r
        })
        .collect();
    (kept, left_out)
}

/// Appendix A, eq. 18 and the paper's bias row for the selected throws.
fn theory_for(
    inputs: TheoryInputs,
    samples_per_throw: &[usize],
    selection: &ThrowSelection,
    star_camera: Option<&StarCameraDifference>,
) -> Option<Theory> {
    let dt_s = inputs.sample_period_s;
    // The angle error one step of Δt adds has variance d²·Δt, whatever the rate.
    let sigma_theta0_rad = inputs.gyro_white_noise_rad_s_per_sqrt_hz * dt_s.sqrt();
    let sc = inputs.sigma_sc_rad;
    let white_noise_rms_rad =
        theory::appendix_a_over_throws_rad(samples_per_throw, sigma_theta0_rad, sc)?;
    let nominal_m = selection.nominal_s / dt_s;
    let bias_s = arcsec_to_rad(PAPER_BIAS_ARCSEC_S) * dt_s;
    let nominal_samples = nominal_m.round() as usize;
    let fitted_bias = star_camera.and_then(|s| {
        let fits = [
            &s.dec.forward.fit,
            &s.dec.backward.fit,
            &s.cross_dec.forward.fit,
            &s.cross_dec.backward.fit,
        ];
        let b: Vec<f64> = fits
            .iter()
            .filter(|f| f.model == GrowthModel::RandomWalkAndBias)
            .map(|f| f.b_rad2_per_s2)
            .collect();
        if b.is_empty() {
            return None;
        }
        let bias_rad_s = (b.iter().sum::<f64>() / b.len() as f64).sqrt();
        let sigma_s_rad = bias_rad_s * dt_s;
        let linear = theory::eq18_rms_rad(nominal_samples, sigma_theta0_rad, sigma_s_rad, sc);
        let independent =
            theory::quadrature_rms_rad(nominal_samples, sigma_theta0_rad, sigma_s_rad, sc);
        Some((bias_rad_s, linear, independent))
    });
    let one_box_white_noise_rms_rad = inputs
        .one_box_gyro_white_rad_s_per_sqrt_hz
        .and_then(|d| theory::appendix_a_over_throws_rad(samples_per_throw, d * dt_s.sqrt(), sc));
    Some(Theory {
        sigma_theta0_rad,
        sigma_sc_rad: sc,
        inputs,
        white_noise_rms_rad,
        one_box_white_noise_rms_rad,
        white_noise_nominal_rad: theory::appendix_a_rms_rad(nominal_m, sigma_theta0_rad, sc),
        leading_term_nominal_rad: theory::appendix_a_leading_rad(nominal_m, sigma_theta0_rad),
        mean_samples_per_throw: samples_per_throw.iter().sum::<usize>() as f64
            / samples_per_throw.len().max(1) as f64,
        uncorrected_bias_forward_rms_rad: theory::forward_bias_rms_rad(
            arcsec_to_rad(PAPER_BIAS_ARCSEC_S),
            selection.nominal_s,
        ),
        uncorrected_bias_averaged_rms_rad: theory::eq18_rms_rad(
            nominal_samples,
            sigma_theta0_rad,
            bias_s,
            sc,
        ),
        fitted_bias,
    })
}

/// Runs every method on `inputs`.
pub fn evaluate(inputs: &EvalInputs<'_>, options: &EvalOptions) -> Evaluation {
    let selection = options.selection;
    let throws = select_throws(inputs.residual_times, &selection);
    let summary = summarise(inputs.residual_times, &throws, inputs.sample_times);
    let samples_per_throw: Vec<usize> = throws
        .iter()
        .map(|t| t.sample_range(inputs.sample_times).len())
        .filter(|&m| m > 0)
        .collect();
    let parent = inputs
        .errors
        .and_then(|errors| parent_difference(inputs.sample_times, errors, &throws));
    let ukf = ukf_estimate(inputs.sample_times, inputs.sigmas, &throws);
    let (residuals, warm_up_left_out) =
        without_warm_up(inputs.residual_times, inputs.residuals, selection.warm_up_s);
    let curves = CurveOptions {
        t_max_s: selection.nominal_s + selection.tolerance_s,
        fit_up_to_s: 3.0 * (selection.nominal_s + selection.tolerance_s),
        ..options.curves
    };
    let star_camera = star_camera_difference(&residuals, inputs.sample_times, &throws, &curves);
    let two_state = two_state_difference(
        inputs.residual_times,
        inputs.residuals,
        &residuals,
        inputs.sample_times,
        &throws,
    );
    let headline = match (inputs.attitudes, inputs.theory) {
        (Some(attitudes), Some(t)) => {
            let record_a = t.gyro_white_noise_rad_s_per_sqrt_hz.powi(2);
            let (white_a, source) = match t.measured_gyro_white_rad_s_per_sqrt_hz {
                Some(d) => (
                    d.iter().map(|d| d * d).sum::<f64>() / 3.0,
                    WhiteSource::GyroSpectrum,
                ),
                None => (record_a, WhiteSource::InstrumentRecord),
            };
            six_state_mismatched(
                inputs.residual_times,
                inputs.residuals,
                &residuals,
                inputs.sample_times,
                attitudes,
                &throws,
                white_a,
                source,
                record_a,
                t.gyro_bias_random_walk_rad_s_per_sqrt_s.map(|q| q.powi(2)),
            )
        }
        _ => None,
    };
    let theory = inputs
        .theory
        .and_then(|t| theory_for(t, &samples_per_throw, &selection, star_camera.as_ref()));
    let measured = parent
        .as_ref()
        .map(|p| (p.rms.pooled_rad, "parent_difference"))
        .or_else(|| {
            headline
                .as_ref()
                .map(|s| (s.rms.pooled_rad, "star_camera_difference"))
        });
    let p = theory::independent_hits(options.hits_per_pixel, options.consecutive_hits);
    let map_domain = measured.map(|(rms, from)| MapDomain {
        hits_per_pixel: options.hits_per_pixel,
        consecutive_hits: options.consecutive_hits,
        independent_hits: p,
        throw_rms_rad: rms,
        from,
        rms_rad: theory::map_domain_rms_rad(rms, p),
        requirement_map_rad: options.map_requirement_rad,
        requirement_throw_rad: theory::throw_requirement_rad(options.map_requirement_rad, p),
    });
    let nees = inputs
        .errors
        .and_then(|errors| nees(inputs.sample_times, errors, inputs.sigmas, &throws));
    let consistency = match (&ukf, measured) {
        (Some(u), Some((rms, from))) if rms > 0.0 => {
            let ratio = u.rms.pooled_rad / rms;
            let flight = headline
                .as_ref()
                .filter(|h| h.rms.pooled_rad > 0.0)
                .map(|h| {
                    // What the filter was told: its own model where the reconstruction
                    // records it, else the instrument's.
                    let white = inputs.theory.and_then(|t| {
                        let measured = t.measured_gyro_white_rad_s_per_sqrt_hz?;
                        let mean = (measured.iter().map(|d| d * d).sum::<f64>() / 3.0).sqrt();
                        let told = t
                            .filter_gyro_white_rad_s_per_sqrt_hz
                            .unwrap_or(t.gyro_white_noise_rad_s_per_sqrt_hz);
                        Some(told / mean)
                    });
                    let filter_scale = inputs.theory.map_or(1.0, |t| t.filter_solution_sigma_scale);
                    FlightConsistency::new(
                        u.rms.pooled_rad / h.rms.pooled_rad,
                        white,
                        filter_scale / h.sigma_scale,
                        h.sigma_scale_ln_sigma,
                    )
                });
            Some(Consistency {
                ukf_over_measured: ratio,
                measured_from: from,
                verdict: confidence(ratio),
                flight,
                nees_verdict: nees.as_ref().map(|n| confidence(n.claimed_over_actual)),
                nees,
            })
        }
        _ => None,
    };
    Evaluation {
        selection,
        throws,
        summary,
        parent,
        ukf,
        headline,
        star_camera,
        two_state,
        warm_up_left_out,
        theory,
        map_domain,
        consistency,
    }
}
