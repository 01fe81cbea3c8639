//! `gyrostar calibrate FLIGHT.mcap -o CALIB.json`: the Levenberg–Marquardt fit of a gyro
//! box's orientation angles ([`crate::pipeline::calibrate`](mod@crate::pipeline::calibrate)).
//! CALIB.json is a reconstruction config — the input config with the fitted values as
//! its `gyro_box.<X>` overrides and the fit's report in its `calibration` field — so
//! that `gyrostar reconstruct FLIGHT.mcap --config CALIB.json` reconstructs with the
//! angles.

use std::path::{Path, PathBuf};

use crate::calib::RelativeCalibrationReport;
use crate::cli::{FlightArgs, print_json};
use crate::error::{Error, Result};
use crate::io::writer::{refuse_inputs, write_file};
use crate::model::units::{rad_to_arcmin, rad_to_arcsec, rad_to_deg};
use crate::pipeline::camera_alignment::CameraAlignmentReport;
use crate::pipeline::{self, CalibrationReport, FitExtra, Flight};

/// Arguments of `gyrostar calibrate`.
#[derive(Debug, clap::Args)]
// A negative number is a value, so that its own check says what is wrong with it.
#[command(allow_negative_numbers = true)]
pub struct Args {
    #[command(flatten)]
    pub common: FlightArgs,
    /// Output: a reconstruction config with the fitted angles and the report (JSON).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Also fit these (comma-separated): gains, lag, noise (the filter's noise model: gyro white density, bias process, solutions' σ scale), camera-alignment (camera 1's alignment to camera 0).
    #[arg(long, value_delimiter = ',')]
    pub fit: Vec<FitExtra>,
}

/// Runs `gyrostar calibrate`.
pub fn run(args: &Args) -> Result<()> {
    let common = &args.common;
    let config = common.config()?.with_fit(&args.fit);
    // Refused before the fit, not after it.
    let inputs: Vec<&Path> = std::iter::once(common.flight.as_path())
        .chain(common.config.as_deref())
        .collect();
    refuse_inputs(&args.output, &inputs)?;
    let pool = pipeline::thread_pool(common.threads)?;
    let fitted = pool.install(|| {
        let flight = Flight::open_with(&common.flight, common.read_policy())?;
        pipeline::calibrate_boxes(&flight, &config, common.gyro_box, common.camera)
    })?;
    let text = serde_json::to_string_pretty(&fitted.config).map_err(|e| Error::Config {
        field: "output".into(),
        reason: e.to_string(),
    })?;
    write_file(&args.output, (text + "\n").as_bytes(), &inputs)?;
    if common.json {
        if fitted.relative.is_none() && fitted.camera_alignment.is_none() {
            print_json(&fitted.report)?;
        } else {
            // Both boxes or the camera alignment: each report under the config's own
            // field name.
            let mut reports = serde_json::json!({ "calibration": fitted.report });
            if let Some(relative) = &fitted.relative {
                reports["relative_calibration"] = serde_json::json!(relative);
            }
            if let Some(alignment) = &fitted.camera_alignment {
                reports["camera_alignment_calibration"] = serde_json::json!(alignment);
            }
            print_json(&reports)?;
        }
    } else {
        print!("{}", summary_text(&fitted.report));
        if let Some(relative) = &fitted.relative {
            print!("{}", relative_summary_text(relative));
        }
        if let Some(alignment) = &fitted.camera_alignment {
            print!("{}", alignment_summary_text(alignment));
        }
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

/// The camera-alignment fit for people: the angles in degrees, σ's and the change in ″.
pub fn alignment_summary_text(r: &CameraAlignmentReport) -> String {
    let f = &r.fit;
    let mut s = format!(
        "fitted camera {}'s alignment to camera 0 on {} of its {} solutions (box {} carrying camera 0's estimate; {} left out by the gate): χ²/dof {:.3}, residual rms [{:.2}, {:.2}, {:.2}]″ about camera {}'s x, y, z; {} iterations; read {:.1} s, fit {:.1} s\n",
        r.camera,
        f.pairs,
        r.solutions,
        r.gyro_box,
        f.rejected,
        f.chi2 / f.dof as f64,
        rad_to_arcsec(f.residual_rms_rad[0]),
        rad_to_arcsec(f.residual_rms_rad[1]),
        rad_to_arcsec(f.residual_rms_rad[2]),
        r.camera,
        f.iterations,
        r.read_s,
        r.fit_s,
    );
    for (i, name) in ["r1", "r2", "r3"].iter().enumerate() {
        let change = r.change_arcsec.map_or_else(
            || "none given".to_string(),
            |c| format!("{:+.2}″ from the given", c[i]),
        );
        s.push_str(&format!(
            "  {name} = {:.6}° ± {:.2}″ ({change})\n",
            rad_to_deg(f.alignment_rad[i]),
            rad_to_arcsec(f.alignment_sigma_rad[i]),
        ));
    }
    s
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
        s.push_str(&parameter_line(p, ""));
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
    if let Some(noise) = &r.noise {
        s.push_str(&format!(
            "  noise model ({} bias), {} innovations in {} pieces, {} filter runs, {:.1} s: NLL {:.1} (record's {:.1})\n",
            noise.bias_model,
            noise.innovations,
            noise.chunks,
            noise.evaluations,
            noise.fit_s,
            noise.nll,
            noise.nll_prior
        ));
        for p in &noise.parameters {
            let sigma = match p.sigma {
                Some(sigma) if p.name == "bias_alpha" => format!("σ {sigma:.3}"),
                Some(sigma) => format!("σ {:.1} %", 100.0 * sigma),
                None => "σ unbounded".into(),
            };
            s.push_str(&format!(
                "  {:<36} {:<12.5e} record {:<12.5e} ×{:<7.3} {sigma}{}\n",
                p.name,
                p.value,
                p.prior,
                p.value / p.prior,
                if p.determined {
                    ""
                } else {
                    "  not determined: the record's value kept"
                }
            ));
        }
    }
    s
}

/// Box B's relative fit for people (stdout), after box A's summary.
pub fn relative_summary_text(r: &RelativeCalibrationReport) -> String {
    let mut s = format!(
        "calibrated gyro box {} against box {} on {} blocks of {} s ({} windows of {} s, {:.2} h): residual {:.2}″/s rms (white noise expects {:.2}″/s), χ²/dof {:.3}; {} iterations ({}); read {:.1} s, fit {:.1} s\n",
        r.gyro_box,
        r.reference,
        r.blocks,
        r.block_s,
        r.windows,
        r.window_s,
        r.data_span_s / 3600.0,
        rad_to_arcsec(r.residual_rms_rad_s),
        rad_to_arcsec(r.expected_rms_rad_s),
        r.reduced_chi2,
        r.iterations,
        r.termination,
        r.read_s,
        r.fit_s,
    );
    if let (Some([lo, hi]), Some(n)) = (r.lag_searched_s, r.lag_evaluations) {
        s.push_str(&format!(
            "  lag searched over [{:.2}, {:.2}] ms ({n} evaluations)\n",
            lo * 1e3,
            hi * 1e3
        ));
    }
    for p in &r.parameters {
        s.push_str(&parameter_line(p, "B "));
    }
    s.push_str(&format!("  {}\n", r.note));
    s
}

/// One fitted parameter for people: its value (angles in rad, arcmin and degrees) and
/// its σ (angles also in arcsec), or that the motion does not constrain it.
fn parameter_line(p: &crate::calib::report::ParameterReport, prefix: &str) -> String {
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
        Some(sigma) if is_angle => format!(
            "σ {sigma:.2e} rad ({:.3}′, {:.2}″)",
            rad_to_arcmin(sigma),
            rad_to_arcsec(sigma)
        ),
        Some(sigma) => format!("σ {sigma:.2e}"),
        None => "not constrained by this motion".into(),
    };
    let name = format!("{prefix}{}", p.name);
    format!("  {name:<12} {value:<40} {sigma}\n")
}
