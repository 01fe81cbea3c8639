//! `gyrostar calibrate FLIGHT.mcap -o CALIB.json`: the Levenberg–Marquardt fit of a gyro
//! box's orientation angles (paper §3, §4, §7) on the filter's residual metric, alone.
//!
//! What it reads is what `reconstruct` reads (the box's gyros, the chosen cameras'
//! solutions, the `instrument` record, `--config`), in windows of the flight
//! (`calibrate.max_data_s`, `calibrate.window_s`). What it writes, CALIB.json, is a
//! reconstruction config — the input config with the fitted values as its
//! `gyro_box.<X>` overrides and the fit's report in its `calibration` field — so that
//! `gyrostar reconstruct FLIGHT.mcap --config CALIB.json` reconstructs with the angles,
//! and writes the report into the output's `calibration` metadata record.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::calib::{self, BoxParams, Calibration, NoiseModel, Param, Window};
use crate::cli::reconstruct::{CameraChoice, ReconstructConfig, read_fixes_within, resolve_box};
use crate::error::{Error, Result};
use crate::filter::GyroSample;
use crate::io::LogFile;
use crate::io::instrument::Instrument;
use crate::io::messages::GyroRatesMsg;
use crate::io::metadata::{self, Record, format_array, format_f64, gyro_box_key};
use crate::io::topics::{self, GyroBoxId};
use crate::io::writer::{refuse_inputs, write_file};
use crate::model::time::Timestamp;
use crate::model::units::{rad_to_arcmin, rad_to_deg};

/// What `--fit` may add to the six angles.
#[derive(Copy, Clone, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum FitExtra {
    /// The three gains.
    Gains,
    /// The readout lag.
    Lag,
}

/// Arguments of `gyrostar calibrate`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The flight log.
    pub flight: PathBuf,
    /// Output: a reconstruction config with the fitted angles and the report (JSON).
    #[arg(short, long)]
    pub output: PathBuf,
    /// A JSON reconstruction config (its `calibrate` section sets the fit).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Gyro box.
    #[arg(long, default_value = "A")]
    pub gyro_box: GyroBoxId,
    /// Star camera(s).
    #[arg(long, value_enum, default_value = "0")]
    pub camera: CameraChoice,
    /// Also fit these (comma-separated): gains, lag.
    #[arg(long, value_enum, value_delimiter = ',')]
    pub fit: Vec<FitExtra>,
    /// Worker threads (default: all cores). The result does not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

/// One parameter of the report.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ParameterReport {
    /// `theta1`, `theta2`, `phi2`, `r1`, `r2`, `r3`, `k1`…`k3`, `readout_lag`.
    pub name: String,
    /// The fitted value (rad for angles, 1 for gains, s for the lag).
    pub value: f64,
    /// 1σ from the data alone; `null` when the data do not constrain it.
    pub sigma: Option<f64>,
    /// 1σ from data and prior together.
    pub posterior_sigma: Option<f64>,
    /// The prior's 1σ.
    pub prior_sigma: f64,
    /// Whether the data constrain it.
    pub constrained: bool,
}

/// A principal direction of the data's information.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DirectionReport {
    /// Unit vector in prior-σ units, by coordinate: `theta1`, `theta2`, `phi2`; `rot_x`,
    /// `rot_y`, `rot_z` (a camera-frame rotation applied to the fitted R, in units of the
    /// rotation prior σ); `k1`…`k3`, `readout_lag`.
    pub components: BTreeMap<String, f64>,
    /// Data-only σ along it in units of the prior σ (`null`: not seen at all).
    pub sigma_fraction_of_prior: Option<f64>,
    /// Whether the data constrain it.
    pub constrained: bool,
}

/// One Levenberg–Marquardt iteration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct IterationReport {
    /// Cost (data and prior) at the trial point.
    pub cost: f64,
    /// μ.
    pub damping: f64,
    /// Whether the step was taken.
    pub accepted: bool,
}

/// The closed-form first guess.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FirstGuessReport {
    /// `closed_form` (Wahba) or `config`.
    pub method: String,
    /// `[r1, r2, r3]` it gave, rad.
    pub rotation_rad: [f64; 3],
    /// Intervals between solutions it used.
    pub intervals: usize,
    /// RMS misfit of the rotation vectors, rad.
    pub residual_rms_rad: f64,
}

/// What a calibration found: the `calibration` field of CALIB.json and, flattened, the
/// `calibration` metadata record. Unknown fields are accepted (a later version may add).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CalibrationReport {
    /// The box.
    pub gyro_box: String,
    /// `[θ1, θ2, φ2]`, rad.
    pub misalignment_rad: [f64; 3],
    /// `[r1, r2, r3]`, rad (R = Rz(r3)·Ry(r2)·Rx(r1)).
    pub rotation_rad: [f64; 3],
    /// Their 1σ from the data; `null` where the flight's motion does not constrain it.
    pub misalignment_sigma_rad: [Option<f64>; 3],
    /// As above for the rotation angles.
    pub rotation_sigma_rad: [Option<f64>; 3],
    /// Every parameter fitted (angles, and gains and lag when asked), in the order of
    /// `correlation`.
    pub parameters: Vec<ParameterReport>,
    /// Correlations (data and prior), rows and columns in `parameters` order.
    pub correlation: Vec<Vec<Option<f64>>>,
    /// Principal directions, best constrained first.
    pub directions: Vec<DirectionReport>,
    /// Names of the parameters the data do not constrain.
    pub unconstrained: Vec<String>,
    /// The motion's principal axis in the camera frame, and its share of `Σ|ω|²`.
    pub motion_axis_camera: [f64; 3],
    /// Share of `Σ|ω|²·dt` about that axis.
    pub motion_axis_fraction: f64,
    /// The effective orientation error (rms `|δC·C⁻¹·ω|/|ω|` over this flight's motion) the
    /// uncertainties predict, unseen directions included: whether they matter here.
    pub predicted_orientation_error_rad: Option<f64>,
    /// What the numbers mean for this flight, in words.
    pub note: String,
    /// Levenberg–Marquardt iterations (one filter pass each).
    pub iterations: u32,
    /// Why it stopped: `cost_converged`, `step_converged`, `gradient_converged`,
    /// `max_iterations`, `no_progress`.
    pub termination: String,
    /// Whether it reached a minimum.
    pub converged: bool,
    /// `Σ νᵀS⁻¹ν` over the innovations used, at the solution.
    pub cost: f64,
    /// The prior term there.
    pub prior_cost: f64,
    /// `Σ νᵀS⁻¹ν` at the first guess.
    pub cost_first_guess: f64,
    /// `cost / (3·innovations − parameters)`.
    pub reduced_chi2: f64,
    /// Forward-pass innovations in the cost.
    pub innovations_forward: usize,
    /// Backward-pass innovations in the cost.
    pub innovations_backward: usize,
    /// Solutions within the data used.
    pub solutions: usize,
    /// Seconds of gyro data used.
    pub data_span_s: f64,
    /// The windows of the flight used, UTC `[start, end]`.
    pub windows: Vec<[String; 2]>,
    /// Where the fit started.
    pub first_guess: FirstGuessReport,
    /// Every iteration: the cost (data and prior) at the trial point, the damping μ,
    /// whether the step was taken.
    pub history: Vec<IterationReport>,
    /// Seconds reading the log.
    pub read_s: f64,
    /// Seconds fitting.
    pub fit_s: f64,
}

fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

fn option_array(values: &[Option<f64>]) -> String {
    let items: Vec<String> = values
        .iter()
        .map(|v| v.map_or_else(|| "null".to_string(), format_f64))
        .collect();
    format!("[{}]", items.join(", "))
}

impl CalibrationReport {
    /// The report of a fit.
    pub fn new(
        gyro_box: GyroBoxId,
        calibration: &Calibration,
        windows: &[(Timestamp, Timestamp)],
        first_guess_method: &str,
        read_s: f64,
        fit_s: f64,
    ) -> Self {
        let u = &calibration.uncertainty;
        let names: Vec<String> = calibration.params.iter().map(|p| p.name().into()).collect();
        let parameters: Vec<ParameterReport> = calibration
            .params
            .iter()
            .enumerate()
            .map(|(i, p)| ParameterReport {
                name: p.name().into(),
                value: calibration.fitted.get(*p),
                sigma: if u.constrained[i] {
                    finite(u.sigma[i])
                } else {
                    None
                },
                posterior_sigma: finite(u.posterior_sigma[i]),
                prior_sigma: calibration.prior_sigma[i],
                constrained: u.constrained[i],
            })
            .collect();
        let sigma_of = |param: Param| {
            calibration
                .params
                .iter()
                .position(|p| *p == param)
                .and_then(|i| parameters[i].sigma)
        };
        let correlation = (0..names.len())
            .map(|i| {
                (0..names.len())
                    .map(|j| finite(u.correlation[(i, j)]))
                    .collect()
            })
            .collect();
        let direction_names = calibration.direction_names();
        let directions = u
            .directions
            .iter()
            .map(|d| DirectionReport {
                components: direction_names
                    .iter()
                    .map(|n| n.to_string())
                    .zip(d.vector.iter().copied())
                    .collect(),
                sigma_fraction_of_prior: finite(d.sigma_fraction_of_prior),
                constrained: d.constrained,
            })
            .collect();
        let unconstrained: Vec<String> = parameters
            .iter()
            .filter(|p| !p.constrained)
            .map(|p| p.name.clone())
            .collect();
        let axis = calibration.motion.axis;
        let unseen = u.directions.iter().filter(|d| !d.constrained).count();
        let predicted = calibration.predicted_orientation_error_rad;
        let consequence = if predicted <= 1e-3 {
            format!(
                "the uncertainties predict an effective orientation error of {predicted:.1e} rad on this \
                 flight's motion: harmless to its pointing"
            )
        } else {
            format!(
                "the uncertainties predict an effective orientation error of {predicted:.1e} rad on this \
                 flight's motion: NOT harmless — too few solutions, or too little turning between them, \
                 to hold the angles (use more of the flight, or motion about more axes)"
            )
        };
        let note = if unseen == 0 {
            format!(
                "every direction of the parameter space is constrained by this flight's motion; {consequence}"
            )
        } else {
            format!(
                "{:.2} % of the motion (Σ|ω|²) is about the camera axis ({:.3}, {:.3}, {:.3}): \
                 {unseen} of {} directions of the parameter space are not constrained by the data \
                 (with one-axis motion: rotations about that axis, and misalignments that only tilt \
                 the rates across it); {} have no σ (null) and stay where the prior holds them, not \
                 measured; {consequence}",
                100.0 * calibration.motion.fraction,
                axis.x,
                axis.y,
                axis.z,
                u.directions.len(),
                if unconstrained.is_empty() {
                    "no single parameter".to_string()
                } else {
                    unconstrained.join(", ")
                },
            )
        };
        CalibrationReport {
            gyro_box: gyro_box.letter().into(),
            misalignment_rad: calibration.fitted.misalignment_rad,
            rotation_rad: calibration.fitted.rotation_rad,
            misalignment_sigma_rad: [Param::Theta1, Param::Theta2, Param::Phi2].map(sigma_of),
            rotation_sigma_rad: [Param::R1, Param::R2, Param::R3].map(sigma_of),
            parameters,
            correlation,
            directions,
            unconstrained,
            motion_axis_camera: [axis.x, axis.y, axis.z],
            motion_axis_fraction: calibration.motion.fraction,
            predicted_orientation_error_rad: finite(predicted),
            note,
            iterations: calibration.iterations,
            termination: calibration.termination.name().into(),
            converged: calibration.termination.converged(),
            cost: calibration.cost,
            prior_cost: calibration.prior_cost,
            cost_first_guess: calibration.cost_first_guess,
            reduced_chi2: calibration.uncertainty.reduced_chi2,
            innovations_forward: calibration.innovations.0,
            innovations_backward: calibration.innovations.1,
            solutions: calibration.solutions,
            data_span_s: calibration.data_span_s,
            windows: windows
                .iter()
                .map(|(a, b)| [a.to_string(), b.to_string()])
                .collect(),
            first_guess: FirstGuessReport {
                method: first_guess_method.into(),
                rotation_rad: calibration.first_guess.rotation_rad,
                intervals: calibration.first_guess_pairs,
                residual_rms_rad: calibration.first_guess_residual_rms_rad,
            },
            history: calibration
                .history
                .iter()
                .map(|h| IterationReport {
                    cost: h.cost,
                    damping: h.damping,
                    accepted: h.accepted,
                })
                .collect(),
            read_s,
            fit_s,
        }
    }

    fn parameter(&self, name: &str) -> Option<&ParameterReport> {
        self.parameters.iter().find(|p| p.name == name)
    }

    /// The `calibration` metadata record (conventions §4): the values with `…_sigma_…`
    /// beside each (JSON `null` where not constrained), `iterations`, `cost` and the rest
    /// of the report.
    pub fn record(&self) -> Record {
        let id = if self.gyro_box == "B" {
            GyroBoxId::B
        } else {
            GyroBoxId::A
        };
        let key = |q: &str| gyro_box_key(id, q);
        let mut r = Record::new();
        r.insert(
            key("misalignment_rad"),
            format_array(&self.misalignment_rad),
        );
        r.insert(key("rotation_rad"), format_array(&self.rotation_rad));
        r.insert(
            key("misalignment_sigma_rad"),
            option_array(&self.misalignment_sigma_rad),
        );
        r.insert(
            key("rotation_sigma_rad"),
            option_array(&self.rotation_sigma_rad),
        );
        let gains: Vec<&ParameterReport> = ["k1", "k2", "k3"]
            .iter()
            .filter_map(|n| self.parameter(n))
            .collect();
        if gains.len() == 3 {
            let values: Vec<f64> = gains.iter().map(|p| p.value).collect();
            let sigmas: Vec<Option<f64>> = gains.iter().map(|p| p.sigma).collect();
            r.insert(key("gains"), format_array(&values));
            r.insert(key("gains_sigma"), option_array(&sigmas));
        }
        if let Some(lag) = self.parameter("readout_lag") {
            r.insert(key("readout_lag_s"), format_f64(lag.value));
            r.insert(
                key("readout_lag_sigma_s"),
                lag.sigma.map_or_else(|| "null".into(), format_f64),
            );
        }
        r.insert(key("unconstrained"), json(&self.unconstrained));
        r.insert("iterations".into(), self.iterations.to_string());
        r.insert("cost".into(), format_f64(self.cost));
        r.insert("prior_cost".into(), format_f64(self.prior_cost));
        r.insert("cost_first_guess".into(), format_f64(self.cost_first_guess));
        r.insert("reduced_chi2".into(), format_f64(self.reduced_chi2));
        r.insert("termination".into(), self.termination.clone());
        r.insert(
            "innovations".into(),
            (self.innovations_forward + self.innovations_backward).to_string(),
        );
        r.insert("solutions".into(), self.solutions.to_string());
        r.insert("data_span_s".into(), format_f64(self.data_span_s));
        r.insert(
            "motion_axis_camera".into(),
            format_array(&self.motion_axis_camera),
        );
        r.insert(
            "motion_axis_fraction".into(),
            format_f64(self.motion_axis_fraction),
        );
        if let Some(predicted) = self.predicted_orientation_error_rad {
            r.insert(
                "predicted_orientation_error_rad".into(),
                format_f64(predicted),
            );
        }
        r.insert("parameters".into(), json(&self.parameters));
        r.insert("correlation".into(), json(&self.correlation));
        r.insert("directions".into(), json(&self.directions));
        r.insert("first_guess".into(), json(&self.first_guess));
        r.insert("windows".into(), json(&self.windows));
        r.insert("note".into(), self.note.clone());
        r
    }
}

/// A value as JSON text for a metadata record.
fn json<T: Serialize>(value: &T) -> String {
    serde_json::to_string(value).unwrap_or_else(|_| "null".into())
}

/// What [`fit_flight`] returns.
pub struct Fitted {
    /// The pure result.
    pub calibration: Calibration,
    /// The report.
    pub report: CalibrationReport,
    /// The input config with the fitted values as overrides and the report attached.
    pub config: ReconstructConfig,
}

/// The windows of `[first, last]` to use: all of it, or `max_data_s` in windows of about
/// `window_s` spread evenly from the first to the last sample.
pub fn plan_windows(
    first: Timestamp,
    last: Timestamp,
    max_data_s: Option<f64>,
    window_s: f64,
) -> Vec<(Timestamp, Timestamp)> {
    let span_s = last.seconds_since(first);
    let Some(max_s) = max_data_s.filter(|&m| m < span_s) else {
        return vec![(first, last)];
    };
    let count = (max_s / window_s).ceil().max(1.0) as u64;
    let length_ns = (max_s / count as f64 * 1e9) as u64;
    let free_ns = last.as_nanos() - first.as_nanos() - length_ns;
    (0..count)
        .map(|i| {
            let offset = if count == 1 {
                free_ns / 2
            } else {
                (free_ns as u128 * i as u128 / (count - 1) as u128) as u64
            };
            let start = Timestamp::from_nanos(first.as_nanos() + offset);
            (start, Timestamp::from_nanos(start.as_nanos() + length_ns))
        })
        .collect()
}

/// Reads the gyro samples of `range`, in parallel pieces.
fn read_gyro(log: &LogFile, topic: &str, range: (Timestamp, Timestamp)) -> Result<Vec<GyroSample>> {
    use rayon::prelude::*;
    let pieces = rayon::current_num_threads().max(1) as u64;
    let (a, b) = (range.0.as_nanos(), range.1.as_nanos());
    let step = (b - a) / pieces + 1;
    let bounds: Vec<(Timestamp, Timestamp)> = (0..pieces)
        .map(|i| a + i * step)
        .filter(|&s| s <= b)
        .map(|s| {
            (
                Timestamp::from_nanos(s),
                Timestamp::from_nanos((s + step - 1).min(b)),
            )
        })
        .collect();
    let parts: Vec<Vec<GyroSample>> = bounds
        .par_iter()
        .map(|&r| {
            log.read_topic::<GyroRatesMsg>(topic, Some(r))
                .map(|samples| {
                    samples
                        .into_iter()
                        .map(|s| GyroSample {
                            t: s.log_time,
                            rate_rad_s: Vector3::from(s.message.rate_rad_s),
                        })
                        .collect()
                })
        })
        .collect::<Result<_>>()?;
    Ok(parts.into_iter().flatten().collect())
}

/// Reads the flight and fits: what `calibrate` and `reconstruct --calibrate` share.
pub fn fit_flight(
    flight: &Path,
    config: &ReconstructConfig,
    gyro_box: GyroBoxId,
    camera: CameraChoice,
) -> Result<Fitted> {
    let started = Instant::now();
    let log = LogFile::open(flight)?;
    let instrument_record = log.metadata(metadata::INSTRUMENT)?.unwrap_or_default();
    let instrument = Instrument::from_record(flight, metadata::INSTRUMENT, &instrument_record)?;
    let (resolved, model) = resolve_box(flight, &instrument, config, gyro_box)?;
    let gyro_topic = topics::gyro(gyro_box);
    if !log.topics()?.contains(gyro_topic) {
        return Err(Error::MissingTopic {
            path: flight.to_path_buf(),
            topic: gyro_topic.to_string(),
            hint: "choose another box with --gyro-box".into(),
        });
    }
    let settings = &config.calibrate;
    settings.validate()?;
    let plan = match log.topic_time_bounds(gyro_topic) {
        Some((first, last)) => plan_windows(first, last, settings.max_data_s, settings.window_s),
        None => vec![(Timestamp::from_nanos(0), Timestamp::from_nanos(u64::MAX))],
    };
    let mut windows = Vec::with_capacity(plan.len());
    let mut used = Vec::with_capacity(plan.len());
    for &(start, end) in &plan {
        let gyro = read_gyro(&log, gyro_topic, (start, end))?;
        let (Some(first), Some(last)) = (gyro.first(), gyro.last()) else {
            continue;
        };
        used.push((first.t, last.t));
        let fixes = read_fixes_within(&log, &instrument, config, camera, Some((first.t, last.t)))?;
        windows.push(Window { gyro, fixes });
    }
    let read_s = started.elapsed().as_secs_f64();
    let given = BoxParams {
        misalignment_rad: resolved.geometry.misalignment.to_array(),
        rotation_rad: resolved.geometry.rotation.to_array(),
        gains: resolved.gains,
        readout_lag_s: resolved.readout_lag_s,
    };
    let noise = NoiseModel {
        white_noise_rad_s: model.white_noise_rad_s,
        bias_model: model.bias_model,
    };
    let fitting = Instant::now();
    let calibration = calib::calibrate(&windows, &given, noise, settings, &config.filter)?;
    let fit_s = fitting.elapsed().as_secs_f64();
    let method = match settings.first_guess {
        calib::FirstGuessKind::ClosedForm => "closed_form",
        calib::FirstGuessKind::Config => "config",
    };
    let report = CalibrationReport::new(gyro_box, &calibration, &used, method, read_s, fit_s);
    if report
        .predicted_orientation_error_rad
        .is_none_or(|e| e > settings.constrained_sigma_rad)
    {
        eprintln!(
            "warning: {}: the calibration does not hold the angles well enough for this flight's motion (predicted orientation error {:.1e} rad): use more of the flight, or motion about more axes",
            flight.display(),
            calibration.predicted_orientation_error_rad
        );
    }
    let mut out = config.clone();
    let overrides = out
        .gyro_box
        .entry(gyro_box.letter().to_string())
        .or_default();
    overrides.misalignment_rad = Some(calibration.fitted.misalignment_rad);
    overrides.rotation_rad = Some(calibration.fitted.rotation_rad);
    if settings.fit_gains {
        overrides.gains = Some(calibration.fitted.gains);
    }
    if settings.fit_readout_lag {
        overrides.readout_lag_s = Some(calibration.fitted.readout_lag_s);
    }
    out.calibration = Some(report.clone());
    Ok(Fitted {
        calibration,
        report,
        config: out,
    })
}

/// The config with `--fit` applied.
pub fn with_fit(config: &ReconstructConfig, fit: &[FitExtra]) -> ReconstructConfig {
    let mut out = config.clone();
    out.calibrate.fit_gains |= fit.contains(&FitExtra::Gains);
    out.calibrate.fit_readout_lag |= fit.contains(&FitExtra::Lag);
    out
}

/// Runs `gyrostar calibrate`.
pub fn run(args: &Args) -> Result<()> {
    let config = match &args.config {
        Some(path) => ReconstructConfig::from_file(path)?,
        None => ReconstructConfig::default(),
    };
    let config = with_fit(&config, &args.fit);
    // Refused before the fit, not after it.
    let inputs: Vec<&Path> = std::iter::once(args.flight.as_path())
        .chain(args.config.as_deref())
        .collect();
    refuse_inputs(&args.output, &inputs)?;
    let pool = crate::cli::thread_pool(args.threads)?;
    let fitted = pool.install(|| fit_flight(&args.flight, &config, args.gyro_box, args.camera))?;
    let text = serde_json::to_string_pretty(&fitted.config).map_err(|e| Error::Config {
        field: "output".into(),
        reason: e.to_string(),
    })?;
    write_file(&args.output, (text + "\n").as_bytes(), &inputs)?;
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&fitted.report).unwrap_or_default()
        );
    } else {
        print!("{}", summary_text(&fitted.report));
        println!(
            "wrote {} (a reconstruct config: `gyrostar reconstruct FLIGHT --config {}`)",
            args.output.display(),
            args.output.display()
        );
    }
    if !fitted.report.converged {
        eprintln!(
            "warning: the fit did not converge ({}); the angles written are the last accepted ones",
            fitted.report.termination
        );
    }
    Ok(())
}

/// The report for people (stdout): values in rad, arcmin and degrees.
pub fn summary_text(r: &CalibrationReport) -> String {
    let mut s = String::new();
    s.push_str(&format!(
        "calibrated gyro box {} on {:.2} h of data ({} window{}), {} solutions, {} innovations: {} iterations ({}), Σχ² {:.1} (first guess {:.1}), χ²/dof {:.3}; read {:.1} s, fit {:.1} s\n",
        r.gyro_box,
        r.data_span_s / 3600.0,
        r.windows.len(),
        if r.windows.len() == 1 { "" } else { "s" },
        r.solutions,
        r.innovations_forward + r.innovations_backward,
        r.iterations,
        r.termination,
        r.cost,
        r.cost_first_guess,
        r.reduced_chi2,
        r.read_s,
        r.fit_s,
    ));
    s.push_str(&format!(
        "  first guess ({}, {} intervals, rms {:.3}°): r = [{:.3}, {:.3}, {:.3}]°\n",
        r.first_guess.method,
        r.first_guess.intervals,
        rad_to_deg(r.first_guess.residual_rms_rad),
        rad_to_deg(r.first_guess.rotation_rad[0]),
        rad_to_deg(r.first_guess.rotation_rad[1]),
        rad_to_deg(r.first_guess.rotation_rad[2]),
    ));
    for p in &r.parameters {
        let is_angle = !(p.name.starts_with('k') || p.name == "readout_lag");
        let value = if is_angle {
            format!(
                "{:+.6} rad ({:+.3}′, {:+.4}°)",
                p.value,
                rad_to_arcmin(p.value),
                rad_to_deg(p.value)
            )
        } else {
            format!("{:.7}", p.value)
        };
        let sigma = match p.sigma {
            Some(sigma) if is_angle => format!("σ {sigma:.2e} rad ({:.3}′)", rad_to_arcmin(sigma)),
            Some(sigma) => format!("σ {sigma:.2e}"),
            None => "not constrained by this motion".into(),
        };
        s.push_str(&format!("  {:<12} {value:<40} {sigma}\n", p.name));
    }
    for d in &r.directions {
        let mut parts: Vec<(&String, &f64)> = d
            .components
            .iter()
            .filter(|(_, c)| c.abs() >= 0.1)
            .collect();
        parts.sort_by(|a, b| b.1.abs().total_cmp(&a.1.abs()));
        let combination: Vec<String> = parts.iter().map(|(n, c)| format!("{c:+.2}·{n}")).collect();
        let sigma = d.sigma_fraction_of_prior.map_or_else(
            || "unseen".to_string(),
            |f| format!("σ {f:.2e} of the prior"),
        );
        s.push_str(&format!(
            "  direction {:<44} {sigma:<24} {}\n",
            combination.join(" "),
            if d.constrained {
                "constrained"
            } else {
                "not constrained"
            }
        ));
    }
    s.push_str(&format!("  {}\n", r.note));
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn windows_cover_a_short_flight_whole_and_spread_over_a_long_one() {
        let first = Timestamp::from_nanos(1_356_804_000_000_000_000);
        let at = |s: f64| Timestamp::from_nanos(first.as_nanos() + (s * 1e9) as u64);
        assert_eq!(
            plan_windows(first, at(3600.0), Some(21_600.0), 7200.0),
            vec![(first, at(3600.0))]
        );
        assert_eq!(
            plan_windows(first, at(86_400.0), None, 7200.0),
            vec![(first, at(86_400.0))]
        );
        let windows = plan_windows(first, at(86_400.0), Some(21_600.0), 7200.0);
        assert_eq!(windows.len(), 3);
        assert_eq!(windows[0].0, first);
        assert_eq!(windows[2].1, at(86_400.0));
        let total_s: f64 = windows.iter().map(|(a, b)| b.seconds_since(*a)).sum();
        assert!((total_s - 21_600.0).abs() < 1e-6, "{total_s}");
        assert!(windows[1].0 > windows[0].1 && windows[2].0 > windows[1].1);
    }

    #[test]
    fn unconstrained_sigmas_are_null_in_the_record() {
        assert_eq!(
            option_array(&[Some(1e-5), None, Some(0.25)]),
            "[0.00001, null, 0.25]"
        );
        let parsed: Vec<Option<f64>> =
            serde_json::from_str(&option_array(&[Some(1e-5), None])).expect("JSON");
        assert_eq!(parsed, vec![Some(1e-5), None]);
    }
}
