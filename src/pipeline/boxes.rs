//! `boxes`: box A against box B (issue #19), a check of the flight that needs no star
//! camera. Each box's readings go through its own model (the `instrument` record with the
//! config's `gyro_box` overrides: a `calibrate` output carries the fitted angles) into
//! the camera frame, B's at A's sample times less the lag difference
//! ([`crate::filter::fusion::aligned_camera_rates`]); their difference δ = ρ_A − ρ_B is
//! then the bias difference, both boxes' white noise and whatever calibration error is
//! left ([`crate::eval::boxes`]). Reported: δ's Allan deviation per camera axis and its
//! white level beside the boxes' stated noise, the motion-correlated structure E with
//! its χ² against zero, and δ's Allan deviation with the structure removed.
//!
//! The flight is read a span at a time (an hour; B with a second more on each side, so
//! that no sample of A loses its interpolation at a join); δ and the fused rate of every
//! sample are kept (7 numbers per sample: ≈ 120 MB for 6 h at 100 Hz).

use std::path::PathBuf;

use nalgebra::{Matrix3, Vector3};
use serde::Serialize;

use crate::error::{Error, Result};
use crate::eval::allan::{
    AllanMinimum, AllanPoint, MIN_INDEPENDENT_PAIRS, WhiteLevel, minimum, overlapping_adev,
    regularise,
};
use crate::eval::boxes::{
    CovarianceKind, Structure, StructureOptions, expected_density, fit_structure, remove_structure,
    with_correlation_of,
};
use crate::filter::fusion::aligned_camera_rates;
use crate::io::reader::ReadPolicy;
use crate::io::topics::{self, GyroBoxId};
use crate::model::time::Timestamp;
use crate::model::units::rad_to_arcsec;
use crate::pipeline::allan::PointReport;
use crate::pipeline::config::{ReconstructConfig, resolve_box_in};
use crate::pipeline::flight::Flight;
use crate::pipeline::progress::Progress;

/// What to compute.
#[derive(Clone, Debug)]
pub struct BoxesOptions {
    pub flight: PathBuf,
    /// The boxes' overrides (`gyro_box.A`, `gyro_box.B`) and the filter's gap limit.
    pub config: ReconstructConfig,
    pub policy: ReadPolicy,
    /// The span read at a time, s.
    pub span_s: f64,
    /// The τ range the white level is read on, s.
    pub white_from_s: f64,
    pub white_to_s: f64,
    /// τ values per decade.
    pub points_per_decade: usize,
    pub structure: StructureOptions,
    /// Draw a progress bar on stderr.
    pub progress: bool,
}

impl BoxesOptions {
    /// The defaults for `flight` (the white range and grid of the `allan` command).
    pub fn new(flight: PathBuf, config: ReconstructConfig) -> Self {
        BoxesOptions {
            flight,
            config,
            policy: ReadPolicy::Strict,
            span_s: 3600.0,
            white_from_s: 0.3,
            white_to_s: 3.0,
            points_per_decade: 10,
            structure: StructureOptions::default(),
            progress: false,
        }
    }
}

/// One camera axis of δ.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct AxisReport {
    /// x, y or z (camera frame).
    pub axis: String,
    /// δ's mean: the bias difference over the flight, ″/s.
    pub mean_arcsec_s: f64,
    /// δ's white density off the Allan deviation's −1/2 slope, rad/s/√Hz.
    pub white_density_rad_s_per_sqrt_hz: Option<f64>,
    /// The same, ″/s/√Hz (= ″/√s).
    pub white_density_arcsec_per_sqrt_s: Option<f64>,
    /// The log-log slope over the range read (−0.5 for white noise).
    pub white_slope: Option<f64>,
    /// `√(C_A·diag(d_A²)·C_Aᵀ + C_B·diag(d_B²)·C_Bᵀ)` on this axis, from the boxes'
    /// stated densities, rad/s/√Hz.
    pub expected_density_rad_s_per_sqrt_hz: f64,
    pub expected_density_arcsec_per_sqrt_s: f64,
    /// Measured over expected.
    pub white_ratio: Option<f64>,
    /// δ less the structure E·ω̂: its white density, ″/√s, and its lowest point beyond the
    /// white range (what rises above white is the bias drift).
    pub residual_white_density_arcsec_per_sqrt_s: Option<f64>,
    pub residual_minimum_tau_s: Option<f64>,
    pub residual_minimum_arcsec_s: Option<f64>,
    /// False when the curve still falls at the longest τ searched.
    pub residual_minimum_interior: Option<bool>,
    /// δ's Allan deviation, ″/s.
    pub points: Vec<PointReport>,
    /// δ − E·ω̂'s, ″/s.
    pub residual_points: Vec<PointReport>,
}

/// The motion-correlated term E (`δ ≈ c_w + E·ω`).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StructureReport {
    /// E, rows and columns the camera axes (rad/rad).
    pub coupling: [[f64; 3]; 3],
    pub coupling_sigma: [[f64; 3]; 3],
    /// `white` (N ⊗ A⁻¹, N from δ's white level) or `clustered_by_window`.
    pub covariance: CovarianceKind,
    /// χ² of E against zero (9 degrees of freedom) and the threshold.
    pub chi2: Option<f64>,
    pub chi2_threshold: f64,
    /// ε, box B's camera frame relative to A's (`ρ_B ≈ Rot(ε)·ρ_A`): the rotation error
    /// between the boxes, `−vee((E − Eᵀ)/2)`, ″.
    pub rotation_arcsec: [f64; 3],
    pub rotation_sigma_arcsec: [f64; 3],
    /// The rotation about axes perpendicular to the motion's principal axis u that
    /// explains E·u (`−u × (E·u)`), ″: what a motion mostly about one axis measures (it
    /// cannot tell a rotation about u, nor a rotation from a symmetric error).
    pub rotation_perpendicular_arcsec: [f64; 3],
    pub rotation_perpendicular_sigma_arcsec: [f64; 3],
    /// `uᵀ·E·u`: the boxes' scale disagreement along the motion.
    pub scale_along_principal: f64,
    /// `(E + Eᵀ)/2`: gain and misalignment errors (rad/rad).
    pub symmetric: [[f64; 3]; 3],
    /// The camera axis about which the motion is largest, and its share of `Σ|ω̃|²`.
    pub principal_axis: [f64; 3],
    pub principal_share: f64,
    /// RMS of E·ω̃ (window-demeaned), ″/s; what the noise alone would give; RMS of |ω̃|.
    pub structure_rms_arcsec_s: f64,
    pub noise_only_rms_arcsec_s: f64,
    pub rate_rms_arcsec_s: f64,
    /// `structure_rms / rate_rms` as an angle, ″, and the floor it must pass to count.
    pub size_arcsec: f64,
    pub floor_arcsec: f64,
    pub window_s: f64,
    pub n_samples: usize,
    pub n_windows: usize,
    /// χ² above the threshold and the size above the floor.
    pub calibration_left: bool,
}

/// `--json`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BoxesReport {
    pub tool: String,
    pub flight: String,
    /// Samples of A with a reading of B on both sides.
    pub n_samples: usize,
    pub n_samples_a: usize,
    pub n_samples_b: usize,
    pub tau0_s: f64,
    pub n_missing: usize,
    pub n_gaps: usize,
    pub readout_lag_a_s: f64,
    pub readout_lag_b_s: f64,
    pub white_tau_range_s: [f64; 2],
    /// x, y, z.
    pub axes: Vec<AxisReport>,
    /// None when the motion does not determine E (with the reason).
    pub structure: Option<StructureReport>,
    pub structure_note: Option<String>,
    /// The structure's flag (false without a structure).
    pub calibration_left: bool,
    pub verdict: String,
}

/// The aligned series of the flight.
struct Aligned {
    times: Vec<Timestamp>,
    difference: Vec<Vector3<f64>>,
    fused: Vec<Vector3<f64>>,
    n_a: usize,
    n_b: usize,
}

/// Both boxes' channels, which must be in the log.
fn require_both_boxes(flight: &Flight) -> Result<()> {
    let present = flight.log().topics()?;
    for id in [GyroBoxId::A, GyroBoxId::B] {
        let topic = topics::gyro(id);
        if !present.contains(topic) {
            return Err(Error::MissingTopic {
                path: flight.path().to_path_buf(),
                topic: topic.to_string(),
                hint: "`boxes` compares box A with box B: the flight needs both gyro channels"
                    .into(),
            });
        }
    }
    Ok(())
}

/// Reads both boxes a span at a time into δ and ω̂ at A's times.
fn read_aligned(
    flight: &Flight,
    options: &BoxesOptions,
    models: &[crate::filter::GyroModel; 2],
) -> Result<Aligned> {
    for id in [GyroBoxId::A, GyroBoxId::B] {
        flight.audit_time(topics::gyro(id), &[], options.config.filter.gap_limit_s)?;
    }
    let (topic_a, topic_b) = (topics::gyro(GyroBoxId::A), topics::gyro(GyroBoxId::B));
    let (first, last) = flight
        .log()
        .topic_time_bounds(topic_a)
        .unwrap_or((Timestamp(0), Timestamp(u64::MAX)));
    let span_ns = (options.span_s.max(1.0) * 1e9) as u64;
    let overlap_ns = 1_000_000_000_u64;
    let total_ns = last.0.saturating_sub(first.0).max(1);
    let mut progress = Progress::counting("boxes", "s", options.progress);
    let mut out = Aligned {
        times: Vec::new(),
        difference: Vec::new(),
        fused: Vec::new(),
        n_a: 0,
        n_b: 0,
    };
    let mut start = first.0;
    loop {
        let end = start.saturating_add(span_ns - 1).min(last.0);
        let a = flight.read_gyro(topic_a, (Timestamp(start), Timestamp(end)))?;
        let b = flight.read_gyro(
            topic_b,
            (
                Timestamp(start.saturating_sub(overlap_ns)),
                Timestamp(end.saturating_add(overlap_ns)),
            ),
        )?;
        out.n_a += a.len();
        // B's samples of this span alone (the overlap is counted by its neighbours).
        out.n_b += b.iter().filter(|s| (start..=end).contains(&s.t.0)).count();
        for (t, rho_a, rho_b) in aligned_camera_rates(&a, &models[0], &b, &models[1]) {
            out.times.push(t);
            out.difference.push(rho_a - rho_b);
            out.fused.push((rho_a + rho_b) * 0.5);
        }
        progress.update(
            end.saturating_sub(first.0) / 1_000_000_000,
            total_ns / 1_000_000_000,
        );
        if end >= last.0 {
            break;
        }
        start = end + 1;
    }
    progress.finish();
    if out.times.len() < 4 {
        return Err(Error::NoMessages {
            path: flight.path().to_path_buf(),
            topic: topic_b.to_string(),
            need: format!(
                "{} samples of {topic_a} have a reading of {topic_b} on both sides; `boxes` needs the two boxes over the same time",
                out.times.len()
            ),
        });
    }
    Ok(out)
}

/// One series' Allan curve, white level and lowest point beyond the white range.
struct Curve {
    tau0_s: f64,
    n_missing: usize,
    n_gaps: usize,
    points: Vec<AllanPoint>,
    white: Option<WhiteLevel>,
    lowest: Option<AllanMinimum>,
}

fn curve(times: &[Timestamp], values_rad_s: &[f64], options: &BoxesOptions) -> Result<Curve> {
    let grid = regularise(times, values_rad_s)?;
    let points = overlapping_adev(&grid, options.points_per_decade.max(1));
    let white = crate::eval::allan::white_level(
        &points,
        grid.tau0_s,
        options.white_from_s,
        options.white_to_s,
    );
    let span_s = grid.tau0_s * grid.values.len() as f64;
    let lowest = minimum(
        &points,
        options.white_to_s,
        span_s / (2.0 * MIN_INDEPENDENT_PAIRS),
    );
    Ok(Curve {
        tau0_s: grid.tau0_s,
        n_missing: grid.n_missing,
        n_gaps: grid.n_gaps,
        points,
        white,
        lowest,
    })
}

fn point_reports(points: &[AllanPoint]) -> Vec<PointReport> {
    points
        .iter()
        .map(|p| PointReport {
            tau_s: p.tau_s,
            adev_arcsec_s: rad_to_arcsec(p.adev),
            n_pairs: p.n_pairs,
        })
        .collect()
}

fn rows(m: &Matrix3<f64>) -> [[f64; 3]; 3] {
    [0, 1, 2].map(|i| [0, 1, 2].map(|j| m[(i, j)]))
}

fn structure_report(s: &Structure, options: &StructureOptions) -> StructureReport {
    StructureReport {
        coupling: rows(&s.coupling),
        coupling_sigma: rows(&s.coupling_sigma),
        covariance: s.covariance_kind,
        chi2: s.chi2,
        chi2_threshold: options.chi2_threshold,
        rotation_arcsec: s.rotation_rad.map(rad_to_arcsec).into(),
        rotation_sigma_arcsec: s.rotation_sigma_rad.map(rad_to_arcsec).into(),
        rotation_perpendicular_arcsec: s.rotation_perpendicular_rad.map(rad_to_arcsec).into(),
        rotation_perpendicular_sigma_arcsec: s
            .rotation_perpendicular_sigma_rad
            .map(rad_to_arcsec)
            .into(),
        scale_along_principal: s.scale_along_principal,
        symmetric: rows(&s.symmetric),
        principal_axis: s.principal_axis.into(),
        principal_share: s.principal_share,
        structure_rms_arcsec_s: rad_to_arcsec(s.structure_rms_rad_s),
        noise_only_rms_arcsec_s: rad_to_arcsec(s.noise_only_rms_rad_s),
        rate_rms_arcsec_s: rad_to_arcsec(s.rate_rms_rad_s),
        size_arcsec: rad_to_arcsec(s.size_rad),
        floor_arcsec: rad_to_arcsec(options.floor_rad),
        window_s: options.window_s,
        n_samples: s.n_samples,
        n_windows: s.n_windows,
        calibration_left: s.flagged,
    }
}

/// The verdict line: white level against the expected, structure flagged or not, and the
/// rotation between the boxes when flagged.
fn verdict(axes: &[AxisReport], structure: Option<&StructureReport>) -> String {
    let ratios: Vec<String> = axes
        .iter()
        .map(|a| match a.white_ratio {
            Some(r) => format!("{} {r:.3}", a.axis),
            None => format!("{} –", a.axis),
        })
        .collect();
    let white = format!(
        "white level / expected √(d_A² + d_B²): {}",
        ratios.join(", ")
    );
    let structure = match structure {
        None => "structure not determined".to_string(),
        Some(s) if s.calibration_left => {
            let [x, y, z] = s.rotation_perpendicular_arcsec;
            let angle_deg = (x * x + y * y + z * z).sqrt() / 3600.0;
            format!(
                "calibration left: χ² {:.1} > {:.1}, size {:.1}″ (> {:.1}″); rotation of B against A perpendicular to the motion [{x:.1}, {y:.1}, {z:.1}]″ (|ε⊥| {angle_deg:.4}°)",
                s.chi2.unwrap_or(f64::NAN),
                s.chi2_threshold,
                s.size_arcsec,
                s.floor_arcsec
            )
        }
        Some(s) => format!(
            "no calibration left: χ² {:.1} (threshold {:.1}), size {:.1}″ (floor {:.1}″)",
            s.chi2.unwrap_or(f64::NAN),
            s.chi2_threshold,
            s.size_arcsec,
            s.floor_arcsec
        ),
    };
    format!("{white}; {structure}")
}

/// Runs the check over the flight.
pub fn boxes(options: &BoxesOptions) -> Result<BoxesReport> {
    if !(options.white_from_s > 0.0 && options.white_to_s > options.white_from_s) {
        return Err(Error::Config {
            field: "--white-from/--white-to".into(),
            reason: "need 0 < from < to".into(),
        });
    }
    if options.structure.window_s.is_nan() || options.structure.window_s <= 0.0 {
        return Err(Error::Config {
            field: "--window".into(),
            reason: "the window must be > 0 s".into(),
        });
    }
    let flight = Flight::open_with(&options.flight, options.policy)?;
    require_both_boxes(&flight)?;
    let (_, model_a) = resolve_box_in(&flight, &options.config, GyroBoxId::A)?;
    let (_, model_b) = resolve_box_in(&flight, &options.config, GyroBoxId::B)?;
    let aligned = read_aligned(&flight, options, &[model_a, model_b])?;
    let expected = expected_density(
        &model_a.camera_from_gyro_scaled,
        &model_a.white_noise_rad_s_per_sqrt_hz,
        &model_b.camera_from_gyro_scaled,
        &model_b.white_noise_rad_s_per_sqrt_hz,
    );
    let component =
        |series: &[Vector3<f64>], i: usize| -> Vec<f64> { series.iter().map(|v| v[i]).collect() };
    let curves: Vec<Curve> = (0..3)
        .map(|i| curve(&aligned.times, &component(&aligned.difference, i), options))
        .collect::<Result<_>>()?;
    let tau0_s = curves[0].tau0_s;
    // δ's per-sample-equivalent white level (the stated one where the curve gives none),
    // with the correlations of the stated densities.
    let per_sample = Vector3::from_fn(|i, _| {
        curves[i]
            .white
            .map_or(expected[(i, i)].sqrt() / tau0_s.sqrt(), |w| w.per_sample)
    });
    let noise = with_correlation_of(&per_sample, &expected);
    let fit = fit_structure(
        &aligned.times,
        &aligned.difference,
        &aligned.fused,
        &noise,
        &options.structure,
    );
    let residual = remove_structure(
        &aligned.difference,
        &aligned.fused,
        &fit.as_ref().map_or(Matrix3::zeros(), |s| s.coupling),
    );
    let mut axes = Vec::new();
    for (i, name) in ["x", "y", "z"].into_iter().enumerate() {
        let c = &curves[i];
        let r = curve(&aligned.times, &component(&residual, i), options)?;
        let density = c.white.map(|w| w.per_sample * tau0_s.sqrt());
        let expected_i = expected[(i, i)].sqrt();
        let mean =
            aligned.difference.iter().map(|v| v[i]).sum::<f64>() / aligned.difference.len() as f64;
        axes.push(AxisReport {
            axis: name.into(),
            mean_arcsec_s: rad_to_arcsec(mean),
            white_density_rad_s_per_sqrt_hz: density,
            white_density_arcsec_per_sqrt_s: density.map(rad_to_arcsec),
            white_slope: c.white.map(|w| w.slope),
            expected_density_rad_s_per_sqrt_hz: expected_i,
            expected_density_arcsec_per_sqrt_s: rad_to_arcsec(expected_i),
            white_ratio: density.map(|d| d / expected_i),
            residual_white_density_arcsec_per_sqrt_s: r
                .white
                .map(|w| rad_to_arcsec(w.per_sample * r.tau0_s.sqrt())),
            residual_minimum_tau_s: r.lowest.map(|m| m.tau_s),
            residual_minimum_arcsec_s: r.lowest.map(|m| rad_to_arcsec(m.adev)),
            residual_minimum_interior: r.lowest.map(|m| m.interior),
            points: point_reports(&c.points),
            residual_points: point_reports(&r.points),
        });
    }
    let structure = fit
        .as_ref()
        .map(|s| structure_report(s, &options.structure));
    let structure_note = structure.is_none().then(|| {
        "the motion does not determine E (too few samples, or a motion about fewer than three axes)".to_string()
    });
    let calibration_left = structure.as_ref().is_some_and(|s| s.calibration_left);
    Ok(BoxesReport {
        tool: format!("gyrostar {}", env!("CARGO_PKG_VERSION")),
        flight: options.flight.display().to_string(),
        n_samples: aligned.times.len(),
        n_samples_a: aligned.n_a,
        n_samples_b: aligned.n_b,
        tau0_s,
        n_missing: curves[0].n_missing,
        n_gaps: curves[0].n_gaps,
        readout_lag_a_s: model_a.readout_lag_s,
        readout_lag_b_s: model_b.readout_lag_s,
        white_tau_range_s: [options.white_from_s, options.white_to_s],
        verdict: verdict(&axes, structure.as_ref()),
        axes,
        structure,
        structure_note,
        calibration_left,
    })
}
