//! The evaluation report: what `--json` writes (arcseconds, for people) and the table on
//! stdout that sets each figure beside the paper's (conventions §6). Anything that could
//! not be computed is `null` in the JSON, with the reason in `unavailable`.

use serde::Serialize;

use crate::eval::evaluation::{Evaluation, PAPER_BIAS_ARCSEC_S};
use crate::eval::metrics::{AxisRms, Confidence, Histogram};
use crate::eval::star_camera::{BinSource, GrowthCurve, GrowthModel};
use crate::model::units::{ARCSEC_PER_RAD, rad_to_arcsec};

/// Where the inputs came from, and what the CLI found missing.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct ReportContext {
    pub reconstruction: String,
    pub truth: Option<String>,
    /// `FILE: instrument` the theory's noise and σsc came from.
    pub instrument_from: Option<String>,
    /// The gyro box whose white level the theory uses.
    pub gyro_box: String,
    /// Where each residual's σsc came from.
    pub sigma_sc_from: String,
    /// Residuals the filter rejected (left out of everything).
    pub rejected_residuals: usize,
    /// Reasons a figure is missing.
    pub unavailable: Vec<String>,
    /// Anything else worth saying.
    pub notes: Vec<String>,
}

/// `--json`: the whole report.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Report {
    pub tool: String,
    pub inputs: ReportContext,
    pub throws: ThrowsReport,
    pub parent_difference: Option<ParentReport>,
    pub ukf_estimate: Option<RmsReport>,
    pub star_camera_difference: Option<StarCameraReport>,
    pub theory: Option<TheoryReport>,
    pub map_domain: Option<MapDomainReport>,
    pub consistency: Option<ConsistencyReport>,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ThrowsReport {
    pub nominal_s: f64,
    pub tolerance_s: f64,
    pub warm_up_s: f64,
    pub n_solutions: usize,
    pub n_intervals: usize,
    pub n_selected: usize,
    pub n_samples: usize,
    pub min_length_s: Option<f64>,
    pub mean_length_s: Option<f64>,
    pub max_length_s: Option<f64>,
}

/// An RMS per axis and pooled, with the throws and samples it is over.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RmsReport {
    pub rms_arcsec: f64,
    pub dec_rms_arcsec: f64,
    pub cross_dec_rms_arcsec: f64,
    pub n_throws: usize,
    pub n_samples: usize,
}

fn rms_report(rms: &AxisRms, n_throws: usize, n_samples: usize) -> RmsReport {
    RmsReport {
        rms_arcsec: rad_to_arcsec(rms.pooled_rad),
        dec_rms_arcsec: rad_to_arcsec(rms.dec_rad),
        cross_dec_rms_arcsec: rad_to_arcsec(rms.cross_dec_rad),
        n_throws,
        n_samples,
    }
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct HistogramReport {
    pub lo_arcsec: f64,
    pub bin_width_arcsec: f64,
    pub counts: Vec<u64>,
    pub outside: u64,
}

fn histogram_report(h: &Histogram) -> HistogramReport {
    HistogramReport {
        lo_arcsec: rad_to_arcsec(h.lo),
        bin_width_arcsec: rad_to_arcsec(h.width),
        counts: h.counts.clone(),
        outside: h.outside,
    }
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ParentReport {
    #[serde(flatten)]
    pub rms: RmsReport,
    pub dec_mean_arcsec: f64,
    pub cross_dec_mean_arcsec: f64,
    pub dec_histogram: HistogramReport,
    pub cross_dec_histogram: HistogramReport,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BinReport {
    pub t_lo_s: f64,
    pub t_hi_s: f64,
    pub n: usize,
    /// √ of the value used (measured or fitted), arcsec.
    pub sigma_arcsec: f64,
    /// √ of the measured value when there are residuals (negative variances shown < 0).
    pub measured_sigma_arcsec: Option<f64>,
    pub mean_arcsec: Option<f64>,
    pub source: BinSource,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FitReport {
    pub model: GrowthModel,
    pub sigma_sc_arcsec: f64,
    pub a_arcsec2_per_s: f64,
    pub a_sigma_arcsec2_per_s: f64,
    pub b_arcsec2_per_s2: f64,
    pub b_sigma_arcsec2_per_s2: f64,
    /// How the model was chosen: `this_curve` or `pooled` over the four curves.
    pub choice: crate::eval::star_camera::ModelChoice,
    /// The random walk alone and the two-term candidate, whichever is in use.
    pub random_walk_a_arcsec2_per_s: f64,
    pub two_term_a_arcsec2_per_s: Option<f64>,
    pub two_term_b_arcsec2_per_s2: Option<f64>,
    pub two_term_b_sigma_arcsec2_per_s2: Option<f64>,
    pub bins_used: usize,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CurveReport {
    pub n_residuals: usize,
    pub n_beyond_last_bin: usize,
    pub n_measured_bins: usize,
    pub n_fitted_bins: usize,
    /// `t_lo–t_hi` of the measured bins, s.
    pub measured_bins_s: Vec<String>,
    pub fit: FitReport,
    pub bins: Vec<BinReport>,
}

const ARCSEC2_PER_RAD2: f64 = ARCSEC_PER_RAD * ARCSEC_PER_RAD;

fn signed_sqrt(v: f64) -> f64 {
    v.signum() * v.abs().sqrt()
}

fn curve_report(c: &GrowthCurve) -> CurveReport {
    let (n_measured_bins, n_fitted_bins) = c.counts();
    let f = &c.fit;
    CurveReport {
        n_residuals: c.n_residuals,
        n_beyond_last_bin: c.n_beyond,
        n_measured_bins,
        n_fitted_bins,
        measured_bins_s: c
            .bins
            .iter()
            .filter(|b| b.source == BinSource::Measured)
            .map(|b| format!("{}–{}", b.t_lo_s, b.t_hi_s))
            .collect(),
        fit: FitReport {
            model: f.model,
            sigma_sc_arcsec: rad_to_arcsec(f.intercept_rad2.sqrt()),
            a_arcsec2_per_s: f.a_rad2_per_s * ARCSEC2_PER_RAD2,
            a_sigma_arcsec2_per_s: f.a_sigma_rad2_per_s * ARCSEC2_PER_RAD2,
            b_arcsec2_per_s2: f.b_rad2_per_s2 * ARCSEC2_PER_RAD2,
            b_sigma_arcsec2_per_s2: f.b_sigma_rad2_per_s2 * ARCSEC2_PER_RAD2,
            choice: f.choice,
            random_walk_a_arcsec2_per_s: f.random_walk.a_rad2_per_s * ARCSEC2_PER_RAD2,
            two_term_a_arcsec2_per_s: f.two_term.map(|t| t.a_rad2_per_s * ARCSEC2_PER_RAD2),
            two_term_b_arcsec2_per_s2: f.two_term.map(|t| t.b_rad2_per_s2 * ARCSEC2_PER_RAD2),
            two_term_b_sigma_arcsec2_per_s2: f
                .two_term
                .map(|t| t.b_sigma_rad2_per_s2 * ARCSEC2_PER_RAD2),
            bins_used: f.bins_used,
        },
        bins: c
            .bins
            .iter()
            .map(|b| BinReport {
                t_lo_s: b.t_lo_s,
                t_hi_s: b.t_hi_s,
                n: b.n,
                sigma_arcsec: rad_to_arcsec(b.variance_rad2.sqrt()),
                measured_sigma_arcsec: b.measured_rad2.map(|v| rad_to_arcsec(signed_sqrt(v))),
                mean_arcsec: b.mean_rad.map(rad_to_arcsec),
                source: b.source,
            })
            .collect(),
    }
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DirectionCurves {
    pub forward: CurveReport,
    pub backward: CurveReport,
}

/// `star_camera_difference`: the headline — the figure to quote — with what it held
/// and fitted, the paper's eq. 4 beside it, and diagnostics.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StarCameraReport {
    /// The headline, pooled over Dec and cross-Dec (None when it cannot be computed:
    /// no `instrument` record for the filter's noise levels).
    #[serde(flatten)]
    pub rms: Option<RmsReport>,
    /// What the headline is.
    pub method: &'static str,
    /// What the headline held and what it fitted.
    pub held: Option<HeldReport>,
    pub fitted: Option<FittedReport>,
    /// The paper's definition (eq. 4–6 on binned residuals), to compare with its
    /// 11.7″/13.8″/25″.
    pub paper_eq4: Option<PaperEq4Report>,
    pub diagnostics: DiagnosticsReport,
}

/// What the headline did not fit: the white level of the gyros.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct HeldReport {
    /// The white angle noise per camera axis, ″²/s (the density squared).
    pub white_noise_arcsec2_per_s: f64,
    /// Where it came from: measured from the gyros' spectrum, or the instrument record.
    pub white_noise_from: crate::eval::six_state::WhiteSource,
}

/// What the headline fitted to the residuals (maximum likelihood, through the filter's
/// own gains).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FittedReport {
    /// Rate random walk and Gauss–Markov rate error per camera axis (x, y = boresight, z).
    pub bias_random_walk_arcsec2_per_s3: [f64; 3],
    pub gauss_markov_arcsec2_per_s2: [f64; 3],
    pub gauss_markov_tau_s: f64,
    /// The solutions' real σ's over their stated ones, and the 1σ of its logarithm.
    pub solution_sigma_scale: f64,
    pub solution_sigma_scale_ln_sigma: f64,
    pub nll: f64,
    pub nll_per_tau: Vec<f64>,
    pub evaluations: usize,
    pub n_residuals: usize,
}

/// The paper's eq. 4 (and eq. 6) on the binned residuals.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PaperEq4Report {
    /// Eq. 4 (forward and backward curves), pooled over Dec and cross-Dec.
    #[serde(flatten)]
    pub rms: RmsReport,
    /// Eq. 6 (the forward curve standing in for the backward), pooled.
    pub rms_forward_only_arcsec: f64,
    pub n_residuals_forward: usize,
    pub n_residuals_backward: usize,
    pub warm_up_left_out_forward: usize,
    pub warm_up_left_out_backward: usize,
    pub bin_width_s: f64,
    pub dec: DirectionCurves,
    pub cross_dec: DirectionCurves,
}

/// Other estimates of the same figure, not to quote.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DiagnosticsReport {
    /// The two-state model (`eval::smoother`): an angle and a bias per axis.
    pub two_state: Option<TwoStateReport>,
}

/// One axis of the two-state model.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AxisModelReport {
    pub a_arcsec2_per_s: f64,
    pub q_arcsec2_per_s3: f64,
    pub n_residuals: usize,
    pub nll: f64,
    pub nll_without_drift: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TwoStateReport {
    /// The full-state combination, pooled and per axis.
    pub rms_arcsec: f64,
    pub dec_rms_arcsec: f64,
    pub cross_dec_rms_arcsec: f64,
    /// The same model combined over the angle alone (eq. 4 on its curves), pooled.
    pub rms_angles_only_arcsec: f64,
    pub n_samples: usize,
    pub dec: AxisModelReport,
    pub cross_dec: AxisModelReport,
}

fn axis_model_report(m: &crate::eval::smoother::AxisModel) -> AxisModelReport {
    let a2 = crate::model::units::rad_to_arcsec(1.0).powi(2);
    AxisModelReport {
        a_arcsec2_per_s: m.a_rad2_per_s * a2,
        q_arcsec2_per_s3: m.q_rad2_per_s3 * a2,
        n_residuals: m.n_residuals,
        nll: m.nll,
        nll_without_drift: m.nll_without_drift,
    }
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TheoryReport {
    /// Appendix A over the selected throws at their own lengths (with two boxes fused:
    /// their combined white density).
    pub white_noise_rms_arcsec: f64,
    /// How many gyro boxes the reconstruction read: `one` or `both`.
    pub boxes: &'static str,
    /// With two boxes: appendix A over the same throws for box A alone.
    pub one_box_white_noise_rms_arcsec: Option<f64>,
    /// Appendix A for one throw of the nominal length, and eq. 17's leading term.
    pub white_noise_nominal_arcsec: f64,
    pub leading_term_nominal_arcsec: f64,
    pub mean_samples_per_throw: f64,
    /// σθ0 = d·√Δt.
    pub sigma_theta0_arcsec: f64,
    /// The gyro white-noise density d, ″/√s (= ″/s/√Hz, the angle random walk).
    pub gyro_white_noise_arcsec_per_sqrt_s: f64,
    /// The same as a per-sample σ at the log's rate, d/√Δt, ″/s.
    pub gyro_white_noise_per_sample_arcsec_s: f64,
    /// The log's median sample interval Δt, s.
    pub sample_period_s: f64,
    pub sigma_sc_arcsec: f64,
    /// Eq. 18: the paper's uncorrected 20″/s over a nominal throw, forward only and
    /// averaged forward/backward with the white noise.
    pub uncorrected_bias_arcsec_s: f64,
    pub uncorrected_bias_forward_rms_arcsec: f64,
    pub uncorrected_bias_averaged_rms_arcsec: f64,
    /// Eq. 18 with the bias-like growth the star-camera fit found (null when it found
    /// none): √b, the RMS with the terms added linearly (eq. 18 as written, an upper
    /// bound) and with them independent (the growth law's own).
    pub fitted_bias_arcsec_s: Option<f64>,
    pub fitted_bias_rms_arcsec: Option<f64>,
    pub fitted_bias_independent_rms_arcsec: Option<f64>,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MapDomainReport {
    /// σ_P = throw RMS / √P (eq. 26).
    pub rms_arcsec: f64,
    pub throw_rms_arcsec: f64,
    pub from: String,
    pub hits_per_pixel: f64,
    pub consecutive_hits: f64,
    pub independent_hits: f64,
    pub requirement_map_arcsec: f64,
    pub requirement_throw_rms_arcsec: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ConsistencyReport {
    /// UKF estimate over the measured RMS (< 0.8 over-confident, > 1.2 under-): the
    /// parent difference with the truth, else the star-camera headline.
    pub ukf_over_measured: f64,
    pub measured_from: String,
    pub verdict: Confidence,
    /// From the flight's data alone (the same with or without the truth).
    pub flight: Option<FlightConsistencyReport>,
    /// Mean NEES per degree of freedom (1 when consistent), per axis, and `1/√NEES`.
    pub nees_per_dof: Option<f64>,
    pub nees_dec: Option<f64>,
    pub nees_cross_dec: Option<f64>,
    pub nees_claimed_over_actual: Option<f64>,
    pub nees_verdict: Option<Confidence>,
}

/// What the filter was told against what the flight's data say, each claimed over
/// measured; the verdict is over-confident if any is below 0.8, else under-confident if
/// any is above 1.2.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FlightConsistencyReport {
    /// The UKF estimate over the star-camera headline.
    pub ukf_over_headline: f64,
    /// The record's gyro white density over the one measured from the gyros.
    pub gyro_white_record_over_measured: Option<f64>,
    /// The solutions' stated σ's over the ones the residuals say (1 / σ scale), and
    /// whether that is beyond three times its 1σ (only then does it count in the verdict).
    pub solution_sigma_stated_over_fitted: f64,
    pub solution_sigma_significant: bool,
    pub verdict: Confidence,
}

impl Report {
    /// Builds the report of `evaluation`.
    pub fn new(evaluation: &Evaluation, context: ReportContext) -> Self {
        let e = evaluation;
        let s = &e.summary;
        let arcsec = rad_to_arcsec;
        Report {
            tool: format!("gyrostar {}", env!("CARGO_PKG_VERSION")),
            inputs: context,
            throws: ThrowsReport {
                nominal_s: e.selection.nominal_s,
                tolerance_s: e.selection.tolerance_s,
                warm_up_s: e.selection.warm_up_s,
                n_solutions: s.n_solutions,
                n_intervals: s.n_intervals,
                n_selected: s.n_selected,
                n_samples: s.n_samples,
                min_length_s: s.min_length_s,
                mean_length_s: s.mean_length_s,
                max_length_s: s.max_length_s,
            },
            parent_difference: e.parent.as_ref().map(|p| ParentReport {
                rms: rms_report(&p.rms, p.n_throws, p.n_samples),
                dec_mean_arcsec: arcsec(p.mean_dec_rad),
                cross_dec_mean_arcsec: arcsec(p.mean_cross_dec_rad),
                dec_histogram: histogram_report(&p.dec_histogram),
                cross_dec_histogram: histogram_report(&p.cross_dec_histogram),
            }),
            ukf_estimate: e
                .ukf
                .as_ref()
                .map(|u| rms_report(&u.rms, u.n_throws, u.n_samples)),
            star_camera_difference: (e.headline.is_some() || e.star_camera.is_some()).then(|| {
                let h = e.headline.as_ref();
                let a2 = rad_to_arcsec(1.0).powi(2);
                StarCameraReport {
                    rms: h.map(|h| rms_report(&h.rms, h.n_throws, h.n_samples)),
                    method: "mismatched_six_state",
                    held: h.map(|h| HeldReport {
                        white_noise_arcsec2_per_s: h.a_rad2_per_s[0] * a2,
                        white_noise_from: h.white_source,
                    }),
                    fitted: h.map(|h| FittedReport {
                        bias_random_walk_arcsec2_per_s3: h.q_rad2_per_s3.map(|v| v * a2),
                        gauss_markov_arcsec2_per_s2: h.gm_rad2_per_s2.map(|v| v * a2),
                        gauss_markov_tau_s: h.tau_s,
                        solution_sigma_scale: h.sigma_scale,
                        solution_sigma_scale_ln_sigma: h.sigma_scale_ln_sigma,
                        nll: h.nll,
                        nll_per_tau: h.nll_per_tau.clone(),
                        evaluations: h.evaluations,
                        n_residuals: h.n_residuals,
                    }),
                    paper_eq4: e.star_camera.as_ref().map(|sc| PaperEq4Report {
                        rms: rms_report(&sc.rms, sc.n_throws, sc.n_samples),
                        rms_forward_only_arcsec: arcsec(sc.rms_forward_only.pooled_rad),
                        n_residuals_forward: sc.n_forward,
                        n_residuals_backward: sc.n_backward,
                        warm_up_left_out_forward: e.warm_up_left_out.0,
                        warm_up_left_out_backward: e.warm_up_left_out.1,
                        bin_width_s: sc.dec.forward.bin_width_s,
                        dec: DirectionCurves {
                            forward: curve_report(&sc.dec.forward),
                            backward: curve_report(&sc.dec.backward),
                        },
                        cross_dec: DirectionCurves {
                            forward: curve_report(&sc.cross_dec.forward),
                            backward: curve_report(&sc.cross_dec.backward),
                        },
                    }),
                    diagnostics: DiagnosticsReport {
                        two_state: e.two_state.as_ref().map(|m| TwoStateReport {
                            rms_arcsec: arcsec(m.rms.pooled_rad),
                            dec_rms_arcsec: arcsec(m.rms.dec_rad),
                            cross_dec_rms_arcsec: arcsec(m.rms.cross_dec_rad),
                            rms_angles_only_arcsec: arcsec(m.rms_angles_only.pooled_rad),
                            n_samples: m.n_samples,
                            dec: axis_model_report(&m.dec),
                            cross_dec: axis_model_report(&m.cross_dec),
                        }),
                    },
                }
            }),
            theory: e.theory.as_ref().map(|t| TheoryReport {
                white_noise_rms_arcsec: arcsec(t.white_noise_rms_rad),
                boxes: if t.one_box_white_noise_rms_rad.is_some() {
                    "both"
                } else {
                    "one"
                },
                one_box_white_noise_rms_arcsec: t.one_box_white_noise_rms_rad.map(arcsec),
                white_noise_nominal_arcsec: arcsec(t.white_noise_nominal_rad),
                leading_term_nominal_arcsec: arcsec(t.leading_term_nominal_rad),
                mean_samples_per_throw: t.mean_samples_per_throw,
                sigma_theta0_arcsec: arcsec(t.sigma_theta0_rad),
                gyro_white_noise_arcsec_per_sqrt_s: arcsec(
                    t.inputs.gyro_white_noise_rad_s_per_sqrt_hz,
                ),
                gyro_white_noise_per_sample_arcsec_s: arcsec(
                    t.inputs.gyro_white_noise_rad_s_per_sqrt_hz / t.inputs.sample_period_s.sqrt(),
                ),
                sample_period_s: t.inputs.sample_period_s,
                sigma_sc_arcsec: arcsec(t.sigma_sc_rad),
                uncorrected_bias_arcsec_s: PAPER_BIAS_ARCSEC_S,
                uncorrected_bias_forward_rms_arcsec: arcsec(t.uncorrected_bias_forward_rms_rad),
                uncorrected_bias_averaged_rms_arcsec: arcsec(t.uncorrected_bias_averaged_rms_rad),
                fitted_bias_arcsec_s: t.fitted_bias.map(|b| arcsec(b.0)),
                fitted_bias_rms_arcsec: t.fitted_bias.map(|b| arcsec(b.1)),
                fitted_bias_independent_rms_arcsec: t.fitted_bias.map(|b| arcsec(b.2)),
            }),
            map_domain: e.map_domain.as_ref().map(|m| MapDomainReport {
                rms_arcsec: arcsec(m.rms_rad),
                throw_rms_arcsec: arcsec(m.throw_rms_rad),
                from: m.from.to_string(),
                hits_per_pixel: m.hits_per_pixel,
                consecutive_hits: m.consecutive_hits,
                independent_hits: m.independent_hits,
                requirement_map_arcsec: arcsec(m.requirement_map_rad),
                requirement_throw_rms_arcsec: arcsec(m.requirement_throw_rad),
            }),
            consistency: e.consistency.as_ref().map(|c| ConsistencyReport {
                ukf_over_measured: c.ukf_over_measured,
                measured_from: c.measured_from.to_string(),
                verdict: c.verdict,
                flight: c.flight.as_ref().map(|f| FlightConsistencyReport {
                    ukf_over_headline: f.ukf_over_headline,
                    gyro_white_record_over_measured: f.gyro_white_record_over_measured,
                    solution_sigma_stated_over_fitted: f.solution_sigma_stated_over_fitted,
                    solution_sigma_significant: f.solution_sigma_significant,
                    verdict: f.verdict,
                }),
                nees_per_dof: c.nees.as_ref().map(|n| n.per_dof),
                nees_dec: c.nees.as_ref().map(|n| n.dec),
                nees_cross_dec: c.nees.as_ref().map(|n| n.cross_dec),
                nees_claimed_over_actual: c.nees.as_ref().map(|n| n.claimed_over_actual),
                nees_verdict: c.nees_verdict,
            }),
        }
    }

    /// The table for stdout: each figure beside the paper's.
    pub fn table(&self) -> String {
        let mut rows: Vec<[String; 3]> = Vec::new();
        let t = &self.throws;
        let lengths = match (t.min_length_s, t.mean_length_s, t.max_length_s) {
            (Some(lo), Some(mean), Some(hi)) => format!("{lo:.1}/{mean:.1}/{hi:.1} s"),
            _ => "none".into(),
        };
        rows.push([
            format!(
                "throws of {} ± {} s (min/mean/max)",
                t.nominal_s, t.tolerance_s
            ),
            format!(
                "{} of {} ({lengths}), {} samples",
                t.n_selected, t.n_intervals, t.n_samples
            ),
            "40 ± 1 s".into(),
        ]);
        let fmt_rms = |r: &RmsReport| {
            format!(
                "{:.2}″ (Dec {:.2}″, xDec {:.2}″)",
                r.rms_arcsec, r.dec_rms_arcsec, r.cross_dec_rms_arcsec
            )
        };
        let missing = || "unavailable".to_string();
        rows.push([
            "parent difference".into(),
            self.parent_difference
                .as_ref()
                .map(|p| fmt_rms(&p.rms))
                .unwrap_or_else(missing),
            "11″ white-noise sim / 14.9″ full-noise sim".into(),
        ]);
        rows.push([
            "star-camera difference (quote this)".into(),
            self.star_camera_difference
                .as_ref()
                .map(|s| {
                    let headline = s.rms.as_ref().map_or_else(missing, &fmt_rms);
                    let eq4 = s.paper_eq4.as_ref().map_or(String::new(), |e| {
                        format!(" [paper's eq. 4: {:.2}″]", e.rms.rms_arcsec)
                    });
                    format!("{headline}{eq4}")
                })
                .unwrap_or_else(missing),
            "11.7″ / 13.8″ sims, 25″ flight (eq. 4)".into(),
        ]);
        rows.push([
            "UKF estimate (eq. 3)".into(),
            self.ukf_estimate
                .as_ref()
                .map(fmt_rms)
                .unwrap_or_else(missing),
            "11.7″ flight".into(),
        ]);
        if let Some(th) = &self.theory {
            if let Some(one) = th.one_box_white_noise_rms_arcsec {
                rows.push([
                    "white-noise theory, box A alone".into(),
                    format!("{one:.2}″ for these throws (appendix A of one box)"),
                    "≈ 11″ (10.4″ exactly)".into(),
                ]);
            }
            rows.push([
                if th.one_box_white_noise_rms_arcsec.is_some() {
                    "white-noise theory, both boxes (appendix A)".into()
                } else {
                    "white-noise theory (appendix A)".into()
                },
                format!(
                    "{:.2}″ for these throws ({:.2}″ at {} s; d {:.3}″/√s, σθ0 {:.3}″ at {:.2} Hz, σsc {:.2}″)",
                    th.white_noise_rms_arcsec,
                    th.white_noise_nominal_arcsec,
                    t.nominal_s,
                    th.gyro_white_noise_arcsec_per_sqrt_s,
                    th.sigma_theta0_arcsec,
                    1.0 / th.sample_period_s,
                    th.sigma_sc_arcsec
                ),
                if th.one_box_white_noise_rms_arcsec.is_some() {
                    "none (the paper used box A alone)".into()
                } else {
                    "≈ 11″ (10.4″ exactly)".into()
                },
            ]);
            rows.push([
                format!(
                    "uncorrected {}″/s bias (eq. 18)",
                    th.uncorrected_bias_arcsec_s
                ),
                format!(
                    "{:.0}″ forward, {:.0}″ averaged",
                    th.uncorrected_bias_forward_rms_arcsec, th.uncorrected_bias_averaged_rms_arcsec
                ),
                "516″".into(),
            ]);
            if let (Some(b), Some(rms), Some(independent)) = (
                th.fitted_bias_arcsec_s,
                th.fitted_bias_rms_arcsec,
                th.fitted_bias_independent_rms_arcsec,
            ) {
                rows.push([
                    "eq. 18 with the fitted bias term".into(),
                    format!(
                        "{rms:.2}″ added linearly, {independent:.2}″ independent (√b = {b:.3}″/s)"
                    ),
                    "—".into(),
                ]);
            }
        } else {
            rows.push([
                "white-noise theory (appendix A)".into(),
                missing(),
                "≈ 11″".into(),
            ]);
        }
        if let Some(m) = &self.map_domain {
            rows.push([
                format!("map domain (appendix B, P = {:.1})", m.independent_hits),
                format!("{:.2}″ from the {}", m.rms_arcsec, m.from.replace('_', " ")),
                "4.6″ flight".into(),
            ]);
            rows.push([
                "requirement, RMS on a throw".into(),
                format!(
                    "{:.1}″ (map {:.0}″)",
                    m.requirement_throw_rms_arcsec, m.requirement_map_arcsec
                ),
                "54″ (map 10″)".into(),
            ]);
        }
        if let Some(f) = self.consistency.as_ref().and_then(|c| c.flight.as_ref()) {
            let white = f
                .gyro_white_record_over_measured
                .map_or(String::new(), |w| format!(", gyro white {w:.2}"));
            let loose = if f.solution_sigma_significant {
                ""
            } else {
                ", not determined"
            };
            rows.push([
                "filter's claims / flight data".into(),
                format!(
                    "{} (UKF/headline {:.2}{white}, solution σ {:.2}{loose})",
                    verdict_text(f.verdict),
                    f.ukf_over_headline,
                    f.solution_sigma_stated_over_fitted
                ),
                "11.7/25 = 0.47 flight".into(),
            ]);
        }
        if let Some(c) = &self.consistency {
            let nees = match (c.nees_per_dof, c.nees_verdict) {
                (Some(n), Some(v)) => format!("; NEES/dof {n:.2} ({})", verdict_text(v)),
                _ => String::new(),
            };
            rows.push([
                "UKF estimate / measured".into(),
                format!(
                    "{:.2} vs the {} ({}){nees}",
                    c.ukf_over_measured,
                    c.measured_from.replace('_', " "),
                    verdict_text(c.verdict)
                ),
                "11.7/25 = 0.47 flight".into(),
            ]);
        }
        let mut out = render(&["quantity", "gyrostar", "paper"], &rows);
        for line in &self.inputs.unavailable {
            out.push_str(&format!("unavailable: {line}\n"));
        }
        for line in &self.inputs.notes {
            out.push_str(&format!("note: {line}\n"));
        }
        out
    }
}

fn verdict_text(c: Confidence) -> &'static str {
    match c {
        Confidence::Consistent => "consistent within 20 %",
        Confidence::OverConfident => "OVER-CONFIDENT by more than 20 %",
        Confidence::UnderConfident => "UNDER-CONFIDENT by more than 20 %",
    }
}

/// Aligns rows under a header.
fn render(header: &[&str; 3], rows: &[[String; 3]]) -> String {
    let mut widths = header.map(|h| h.chars().count());
    for row in rows {
        for (w, cell) in widths.iter_mut().zip(row) {
            *w = (*w).max(cell.chars().count());
        }
    }
    let line = |cells: [&str; 3]| {
        let padded: Vec<String> = cells
            .iter()
            .zip(widths)
            .map(|(c, w)| format!("{c}{}", " ".repeat(w - c.chars().count())))
            .collect();
        format!("{}\n", padded.join("  ").trim_end())
    };
    let mut out = line(*header);
    out.push_str(&line(
        widths.map(|w| "─".repeat(w)).each_ref().map(String::as_str),
    ));
    for row in rows {
        out.push_str(&line(row.each_ref().map(String::as_str)));
    }
    out
}
