//! The evaluation's figures as SVG, after the paper's:
//!
//! - fig. 7: the difference between reconstructed and parent Dec (and cross-Dec) over a
//!   few throws — forward red, backward orange, average blue, the star-camera solutions
//!   as black dots, the UKF's ±σ of the average dashed blue; below, a gyro's parent and
//!   reconstructed bias when the logs have them;
//! - fig. 8: histograms of the parent difference with the RMS, the UKF's and the theory;
//! - figs. 9–10: σ_tF and σ_tB against the time t from the star camera, measured bins
//!   filled, fitted ones hollow, the growth law, the combined σ_t over a throw and the
//!   white-noise theory;
//! - fig. 3: the Allan deviation of gyro channels with the 40″/s white-noise line.
//!
//! Every function takes plain values in arcseconds and seconds and returns the SVG text.

use crate::eval::allan::AllanPoint;
use crate::eval::report::{CurveReport, PaperEq4Report, ParentReport};
use crate::eval::star_camera::BinSource;
use crate::eval::svg::{Axis, Rect, Style, Svg};

const RED: &str = "#d62728";
const ORANGE: &str = "#ff9f1c";
const BLUE: &str = "#1f5fbf";
const GREEN: &str = "#2ca02c";
const GREY: &str = "#555555";
const BLACK: &str = "#000000";

/// A time stream of both sky axes, arcsec, at `t_s` seconds from the window's start.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SkySeries {
    pub t_s: Vec<f64>,
    pub dec_arcsec: Vec<f64>,
    pub cross_dec_arcsec: Vec<f64>,
}

impl SkySeries {
    /// At most `max_points` of them, evenly strided (for a light SVG).
    pub fn thinned(&self, max_points: usize) -> SkySeries {
        let stride = self.t_s.len().div_ceil(max_points.max(1)).max(1);
        let pick = |v: &[f64]| v.iter().step_by(stride).copied().collect();
        SkySeries {
            t_s: pick(&self.t_s),
            dec_arcsec: pick(&self.dec_arcsec),
            cross_dec_arcsec: pick(&self.cross_dec_arcsec),
        }
    }

    fn axis(&self, axis: usize) -> &[f64] {
        if axis == 0 {
            &self.dec_arcsec
        } else {
            &self.cross_dec_arcsec
        }
    }
}

/// A gyro's parent and reconstructed bias, arcsec/s, against time in seconds.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BiasPanel {
    /// Which gyro (1-based, as the paper's "gyroscope 2").
    pub gyro: usize,
    pub truth_t_s: Vec<f64>,
    pub truth_arcsec_s: Vec<f64>,
    pub forward_t_s: Vec<f64>,
    pub forward_arcsec_s: Vec<f64>,
    pub backward_t_s: Vec<f64>,
    pub backward_arcsec_s: Vec<f64>,
}

/// Fig. 7's inputs.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DifferenceStreams {
    pub title: String,
    /// Reconstructed (average) minus parent.
    pub average: SkySeries,
    /// The UKF's σ of the average at the same times.
    pub sigma: SkySeries,
    pub forward: Option<SkySeries>,
    pub backward: Option<SkySeries>,
    /// Star-camera solutions minus parent: camera 0's, and the others' turned into
    /// camera 0's frame by the instrument's alignment.
    pub star_camera: Option<SkySeries>,
    pub other_cameras: Option<SkySeries>,
    pub bias: Option<BiasPanel>,
}

/// The centred running mean over `window` samples (shorter at the ends).
pub fn running_mean(values: &[f64], window: usize) -> Vec<f64> {
    let half = window / 2;
    let mut prefix = Vec::with_capacity(values.len() + 1);
    prefix.push(0.0);
    for (k, v) in values.iter().enumerate() {
        prefix.push(prefix[k] + v);
    }
    (0..values.len())
        .map(|k| {
            let (lo, hi) = (k.saturating_sub(half), (k + half + 1).min(values.len()));
            (prefix[hi] - prefix[lo]) / (hi - lo) as f64
        })
        .collect()
}

fn extent(values: impl IntoIterator<Item = f64>) -> (f64, f64) {
    values
        .into_iter()
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        })
}

/// Fig. 7.
pub fn difference_streams(d: &DifferenceStreams) -> String {
    let panels = if d.bias.is_some() { 3 } else { 2 };
    let (width, panel_h) = (900.0, 230.0);
    let mut svg = Svg::new(width, 50.0 + panels as f64 * (panel_h + 60.0));
    svg.text(width / 2.0, 22.0, 15.0, "middle", &d.title);
    let t_max = d.average.t_s.last().copied().unwrap_or(1.0);
    for (k, name) in ["Dec", "cross-Dec"].iter().enumerate() {
        let sigma = d.sigma.axis(k);
        let mut series: Vec<f64> = d.average.axis(k).to_vec();
        series.extend(sigma.iter().flat_map(|s| [2.0 * s, -2.0 * s]));
        for s in [&d.forward, &d.backward, &d.star_camera, &d.other_cameras]
            .into_iter()
            .flatten()
        {
            series.extend_from_slice(s.axis(k));
        }
        let (lo, hi) = extent(series);
        let half = lo.abs().max(hi.abs()).max(1e-3) * 1.05;
        let frame = Rect {
            x: 80.0,
            y: 50.0 + k as f64 * (panel_h + 60.0),
            w: width - 110.0,
            h: panel_h,
        };
        let mut p = svg.panel(
            frame,
            Axis::linear(0.0, t_max, "time (s)"),
            Axis::linear(-half, half, &format!("reconstructed − parent {name} (″)")),
        );
        let minus: Vec<f64> = sigma.iter().map(|s| -s).collect();
        p.line(&d.sigma.t_s, sigma, Style::dashed(BLUE, 1.2));
        p.line(&d.sigma.t_s, &minus, Style::dashed(BLUE, 1.2));
        let mut legend = Vec::new();
        if let Some(f) = &d.forward {
            p.line(&f.t_s, f.axis(k), Style::line(RED, 1.0));
            legend.push(("forward", Style::line(RED, 1.5)));
        }
        if let Some(b) = &d.backward {
            p.line(&b.t_s, b.axis(k), Style::line(ORANGE, 1.0));
            legend.push(("backward", Style::line(ORANGE, 1.5)));
        }
        p.line(&d.average.t_s, d.average.axis(k), Style::line(BLUE, 1.3));
        legend.push(("average", Style::line(BLUE, 1.5)));
        legend.push(("UKF ±σ of the average", Style::dashed(BLUE, 1.2)));
        if let Some(s) = &d.star_camera {
            p.dots(&s.t_s, s.axis(k), Style::dots(BLACK, 3.0));
            legend.push(("star camera 0", Style::dots(BLACK, 3.0)));
        }
        if let Some(s) = &d.other_cameras {
            p.dots(&s.t_s, s.axis(k), Style::circles(BLACK, 3.0));
            legend.push((
                "camera 1 (by the instrument's alignment)",
                Style::circles(BLACK, 3.0),
            ));
        }
        p.legend(&legend);
    }
    if let Some(b) = &d.bias {
        let (lo, hi) = extent(
            b.truth_arcsec_s
                .iter()
                .chain(&b.forward_arcsec_s)
                .chain(&b.backward_arcsec_s)
                .copied(),
        );
        let pad = 0.1 * (hi - lo).max(0.1);
        let (t_lo, t_hi) = extent(b.truth_t_s.iter().chain(&b.forward_t_s).copied());
        let frame = Rect {
            x: 80.0,
            y: 50.0 + 2.0 * (panel_h + 60.0),
            w: width - 110.0,
            h: panel_h,
        };
        let mut p = svg.panel(
            frame,
            Axis::linear(t_lo, t_hi, "time (s)"),
            Axis::linear(lo - pad, hi + pad, &format!("gyro {} bias (″/s)", b.gyro)),
        );
        p.line(&b.forward_t_s, &b.forward_arcsec_s, Style::line(RED, 1.2));
        p.line(
            &b.backward_t_s,
            &b.backward_arcsec_s,
            Style::line(ORANGE, 1.2),
        );
        p.line(&b.truth_t_s, &b.truth_arcsec_s, Style::line(BLACK, 1.5));
        p.legend(&[
            ("parent (200 s mean)", Style::line(BLACK, 1.5)),
            ("forward", Style::line(RED, 1.5)),
            ("backward", Style::line(ORANGE, 1.5)),
        ]);
    }
    svg.finish()
}

/// Fig. 8: histograms of dDec and dxDec with the measured RMS, the UKF's and the theory.
pub fn histograms(
    parent: &ParentReport,
    ukf_rms_arcsec: Option<f64>,
    theory_rms_arcsec: Option<f64>,
    title: &str,
) -> String {
    let width = 900.0;
    let mut svg = Svg::new(width, 380.0);
    svg.text(width / 2.0, 22.0, 15.0, "middle", title);
    let hists = [
        ("Dec", &parent.dec_histogram, parent.rms.dec_rms_arcsec),
        (
            "cross-Dec",
            &parent.cross_dec_histogram,
            parent.rms.cross_dec_rms_arcsec,
        ),
    ];
    for (k, (name, h, rms)) in hists.into_iter().enumerate() {
        let edges: Vec<f64> = (0..=h.counts.len())
            .map(|i| h.lo_arcsec + h.bin_width_arcsec * i as f64)
            .collect();
        let counts: Vec<f64> = h.counts.iter().map(|&c| c as f64).collect();
        let top = counts.iter().copied().fold(1.0, f64::max) * 1.15;
        let frame = Rect {
            x: 80.0 + k as f64 * 430.0,
            y: 50.0,
            w: 370.0,
            h: 270.0,
        };
        let lo = edges.first().copied().unwrap_or(-1.0);
        let hi = edges.last().copied().unwrap_or(1.0);
        let mut p = svg.panel(
            frame,
            Axis::linear(lo, hi, &format!("reconstructed − parent {name} (″)")),
            Axis::linear(0.0, top, "samples"),
        );
        p.histogram(&edges, &counts, BLUE);
        p.vline(rms, Style::dashed(BLACK, 1.0));
        p.vline(-rms, Style::dashed(BLACK, 1.0));
        let mut note = vec![format!("RMS {rms:.2}″ ({} samples)", parent.rms.n_samples)];
        if let Some(u) = ukf_rms_arcsec {
            note.push(format!("UKF estimate {u:.2}″ (pooled)"));
        }
        if let Some(t) = theory_rms_arcsec {
            note.push(format!("appendix A {t:.2}″"));
        }
        p.note(&note);
    }
    svg.finish()
}

/// Figs. 9–10: σ_tF and σ_tB against t, with the growth law, the combined σ_t over a
/// throw (`combined`: t, Dec σ, cross-Dec σ in ″) and the white-noise theory
/// (`theory`: σθ0 ″, sample period s, σsc ″).
pub fn star_camera_curves(
    sc: &PaperEq4Report,
    nominal_s: f64,
    combined: &[(f64, f64, f64)],
    theory: Option<(f64, f64, f64)>,
    title: &str,
) -> String {
    let width = 900.0;
    let mut svg = Svg::new(width, 400.0);
    svg.text(width / 2.0, 22.0, 15.0, "middle", title);
    let axes = [
        ("Dec", &sc.dec, sc.rms.dec_rms_arcsec),
        ("cross-Dec", &sc.cross_dec, sc.rms.cross_dec_rms_arcsec),
    ];
    for (k, (name, curves, rms)) in axes.into_iter().enumerate() {
        let t_max = curves
            .forward
            .bins
            .last()
            .map(|b| b.t_hi_s)
            .unwrap_or(nominal_s);
        let ts: Vec<f64> = (0..=200).map(|i| t_max * f64::from(i) / 200.0).collect();
        let law = |c: &CurveReport| -> Vec<f64> {
            let f = &c.fit;
            ts.iter()
                .map(|t| {
                    (f.sigma_sc_arcsec.powi(2) + f.a_arcsec2_per_s * t + f.b_arcsec2_per_s2 * t * t)
                        .max(0.0)
                        .sqrt()
                })
                .collect()
        };
        let theory_curve: Option<Vec<f64>> = theory.map(|(s0, dt, ssc)| {
            ts.iter()
                .map(|t| (ssc * ssc + t / dt * s0 * s0).sqrt())
                .collect()
        });
        let (_, hi) = extent(
            curves
                .forward
                .bins
                .iter()
                .chain(&curves.backward.bins)
                .map(|b| b.sigma_arcsec)
                .chain(law(&curves.forward))
                .chain(theory_curve.iter().flatten().copied()),
        );
        let frame = Rect {
            x: 80.0 + k as f64 * 430.0,
            y: 50.0,
            w: 370.0,
            h: 280.0,
        };
        let mut p = svg.panel(
            frame,
            Axis::linear(0.0, t_max, "t from the star camera (s)"),
            // Headroom for the note and the legend above the curves at small t.
            Axis::linear(0.0, hi.max(1.0) * 1.5, &format!("σ {name} (″)")),
        );
        if let Some(curve) = &theory_curve {
            p.line(&ts, curve, Style::dashed(GREY, 1.0));
        }
        p.line(&ts, &law(&curves.forward), Style::dashed(RED, 1.0));
        p.line(&ts, &law(&curves.backward), Style::dashed(ORANGE, 1.0));
        let ct: Vec<f64> = combined.iter().map(|c| c.0).collect();
        let cv: Vec<f64> = combined
            .iter()
            .map(|c| if k == 0 { c.1 } else { c.2 })
            .collect();
        p.line(&ct, &cv, Style::line(BLUE, 1.6));
        for (c, color) in [(&curves.forward, RED), (&curves.backward, ORANGE)] {
            for source in [BinSource::Measured, BinSource::Fitted] {
                let bins: Vec<_> = c.bins.iter().filter(|b| b.source == source).collect();
                let x: Vec<f64> = bins.iter().map(|b| 0.5 * (b.t_lo_s + b.t_hi_s)).collect();
                let y: Vec<f64> = bins.iter().map(|b| b.sigma_arcsec).collect();
                let style = match source {
                    BinSource::Measured => Style::dots(color, 3.5),
                    BinSource::Fitted => Style::circles(color, 3.0),
                };
                p.dots(&x, &y, style);
            }
        }
        p.note(&[format!("RMS {rms:.2}″ over the throws (eq. 4)")]);
        let mut legend = vec![
            ("σ_tF measured", Style::dots(RED, 3.5)),
            ("σ_tB measured", Style::dots(ORANGE, 3.5)),
            ("bin from the fit", Style::circles(GREY, 3.0)),
            ("growth law", Style::dashed(RED, 1.0)),
        ];
        if theory.is_some() {
            legend.push(("white-noise theory", Style::dashed(GREY, 1.0)));
        }
        legend.push(("σ_t on a throw (eq. 4)", Style::line(BLUE, 1.6)));
        if k == 1 {
            p.legend_top_left(&legend, 1);
        }
    }
    svg.finish()
}

/// Fig. 3: Allan deviations (″/s) against τ, with the specification's white noise of
/// density `spec` (″/√s) as `spec/√τ` in black (at any sample rate).
pub fn allan(
    curves: &[(String, Vec<AllanPoint>)],
    spec_density_arcsec_per_sqrt_s: f64,
    title: &str,
) -> String {
    const COLORS: [&str; 6] = [RED, BLUE, GREEN, ORANGE, "#9467bd", "#8c564b"];
    let width = 760.0;
    let mut svg = Svg::new(width, 520.0);
    svg.text(width / 2.0, 22.0, 15.0, "middle", title);
    let (t_lo, t_hi) = extent(curves.iter().flat_map(|(_, c)| c.iter().map(|p| p.tau_s)));
    let (a_lo, a_hi) = extent(
        curves
            .iter()
            .flat_map(|(_, c)| c.iter().map(|p| p.adev))
            .chain([spec_density_arcsec_per_sqrt_s / t_lo.sqrt()]),
    );
    let frame = Rect {
        x: 90.0,
        y: 50.0,
        w: width - 130.0,
        h: 400.0,
    };
    let mut p = svg.panel(
        frame,
        Axis::log(t_lo.max(1e-3), t_hi.max(t_lo * 10.0), "τ (s)"),
        Axis::log(a_lo.max(1e-4), a_hi, "Allan deviation (″/s)"),
    );
    let spec_t = [t_lo, t_hi];
    let spec: Vec<f64> = spec_t
        .iter()
        .map(|t| spec_density_arcsec_per_sqrt_s / t.sqrt())
        .collect();
    p.line(&spec_t, &spec, Style::line(BLACK, 1.5));
    let mut legend: Vec<(String, Style)> = vec![(
        format!("{spec_density_arcsec_per_sqrt_s:.2}″/√s white noise"),
        Style::line(BLACK, 1.5),
    )];
    for (i, (label, c)) in curves.iter().enumerate() {
        let color = COLORS[i % COLORS.len()];
        let t: Vec<f64> = c.iter().map(|p| p.tau_s).collect();
        let a: Vec<f64> = c.iter().map(|p| p.adev).collect();
        p.line(&t, &a, Style::line(color, 1.4));
        legend.push((label.clone(), Style::line(color, 1.4)));
    }
    let entries: Vec<(&str, Style)> = legend.iter().map(|(l, s)| (l.as_str(), *s)).collect();
    p.legend(&entries);
    svg.finish()
}

/// One series of a campaign plot: every run as a hollow circle, and the mean of each
/// point with ±1 sample standard deviation as a line with bars.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CampaignSeries {
    pub label: String,
    /// (parameter, figure) of each run.
    pub runs: Vec<(f64, f64)>,
    /// (parameter, mean, standard deviation) of each point, in parameter order.
    pub means: Vec<(f64, f64, f64)>,
}

/// A horizontal line across a campaign plot (a requirement), with its label.
#[derive(Clone, Debug, PartialEq)]
pub struct ReferenceLine {
    pub value: f64,
    pub label: String,
}

/// A campaign's figure against a parameter (`campaign merge`); a log axis for a
/// positive parameter spanning more than a decade. `subtitle` goes under the title.
pub fn campaign(
    series: &[CampaignSeries],
    reference: Option<&ReferenceLine>,
    labels: (&str, &str),
    title: &str,
    subtitle: &[String],
) -> String {
    const COLORS: [&str; 6] = [BLUE, RED, GREEN, ORANGE, "#9467bd", "#8c564b"];
    let (x_label, y_label) = labels;
    let width = 760.0;
    let top = 44.0 + 14.0 * subtitle.len() as f64;
    let mut svg = Svg::new(width, top + 480.0);
    svg.text(width / 2.0, 22.0, 15.0, "middle", title);
    for (k, line) in subtitle.iter().enumerate() {
        svg.text(width / 2.0, 40.0 + 14.0 * k as f64, 11.0, "middle", line);
    }
    let (x_lo, x_hi) = extent(series.iter().flat_map(|s| s.runs.iter().map(|r| r.0)));
    let (y_lo, y_hi) = extent(
        series
            .iter()
            .flat_map(|s| {
                s.runs
                    .iter()
                    .map(|r| r.1)
                    .chain(s.means.iter().flat_map(|m| [m.1 - m.2, m.1 + m.2]))
            })
            .chain(reference.map(|r| r.value)),
    );
    let frame = Rect {
        x: 90.0,
        y: top,
        w: width - 130.0,
        h: 400.0,
    };
    // The points off the frame's edges: a third of a decade, or 5 % of the span.
    let log_x = x_lo > 0.0 && x_hi > 10.0 * x_lo;
    let x_axis = if log_x {
        Axis::log(x_lo / 2.0, x_hi * 2.0, x_label)
    } else {
        let pad = 0.05 * (x_hi - x_lo).max(x_hi.abs() * 0.1).max(1e-12);
        Axis::linear(x_lo - pad, x_hi + pad, x_label)
    };
    // From zero (or below), with room above the points for the legend.
    let y_min = y_lo.min(0.0);
    let span = (y_hi - y_min).max(1e-9);
    let y_axis = Axis::linear(y_min - 0.02 * span, y_hi + 0.3 * span, y_label);
    let mut p = svg.panel(frame, x_axis, y_axis);
    let mut legend: Vec<(String, Style)> = Vec::new();
    if let Some(r) = reference {
        // Across the whole frame (the panel clips it).
        let span = (x_hi - x_lo).abs().max(x_hi.abs()).max(1e-12);
        let (lo, hi) = if log_x {
            (x_lo / 100.0, x_hi * 100.0)
        } else {
            (x_lo - 10.0 * span, x_hi + 10.0 * span)
        };
        p.line(&[lo, hi], &[r.value, r.value], Style::dashed(BLACK, 1.2));
        legend.push((r.label.clone(), Style::dashed(BLACK, 1.2)));
    }
    for (i, s) in series.iter().enumerate() {
        let color = COLORS[i % COLORS.len()];
        let rx: Vec<f64> = s.runs.iter().map(|r| r.0).collect();
        let ry: Vec<f64> = s.runs.iter().map(|r| r.1).collect();
        p.dots(&rx, &ry, Style::circles(color, 3.5));
        let mx: Vec<f64> = s.means.iter().map(|m| m.0).collect();
        let my: Vec<f64> = s.means.iter().map(|m| m.1).collect();
        p.line(&mx, &my, Style::line(color, 1.6));
        for &(x, mean, sd) in &s.means {
            if sd.is_finite() {
                p.line(&[x, x], &[mean - sd, mean + sd], Style::line(color, 1.2));
            }
        }
        legend.push((
            format!("{} (runs; mean ± 1σ)", s.label),
            Style::line(color, 1.6),
        ));
    }
    let entries: Vec<(&str, Style)> = legend.iter().map(|(l, s)| (l.as_str(), *s)).collect();
    p.legend(&entries);
    svg.finish()
}
