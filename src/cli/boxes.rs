//! `gyrostar boxes FLIGHT.mcap [--config CALIB.json] [--json]`: box A against box B
//! ([`crate::pipeline::boxes`]), a check of a flight's calibration that needs no star
//! camera: the difference of the two boxes' camera-frame rates, its white level beside
//! the boxes' stated noise, and the motion-correlated structure a calibration error
//! leaves in it.

use std::fmt::Write;
use std::path::PathBuf;

use crate::cli::print_json;
use crate::error::Result;
use crate::io::reader::ReadPolicy;
use crate::pipeline::ReconstructConfig;
use crate::pipeline::boxes::{BoxesOptions, BoxesReport, boxes};

/// Arguments of `gyrostar boxes`.
#[derive(Debug, clap::Args)]
// A negative number is a value, so that its own check says what is wrong with it.
#[command(allow_negative_numbers = true)]
pub struct Args {
    /// The flight log (with `/gyro/A` and `/gyro/B`).
    pub flight: PathBuf,
    /// A JSON reconstruction config whose `gyro_box.A` and `gyro_box.B` override the
    /// log's `instrument` record (a `calibrate` result works too).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The window of one bias-difference constant in the structure fit, s.
    #[arg(long = "window", default_value_t = 60.0)]
    pub window_s: f64,
    /// The τ range the white level is read on, s.
    #[arg(long = "white-from", default_value_t = 0.3)]
    pub white_from_s: f64,
    /// Its upper end, s.
    #[arg(long = "white-to", default_value_t = 3.0)]
    pub white_to_s: f64,
    /// Worker threads (default: all cores). The output does not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
    /// Read a flight that is cut short or damaged as far as it is intact.
    #[arg(long)]
    pub salvage: bool,
}

/// Runs `gyrostar boxes`.
pub fn run(args: &Args) -> Result<()> {
    let config = match &args.config {
        Some(path) => ReconstructConfig::from_file(path)?,
        None => ReconstructConfig::default(),
    };
    let mut options = BoxesOptions::new(args.flight.clone(), config);
    options.policy = ReadPolicy::salvage_if(args.salvage);
    options.white_from_s = args.white_from_s;
    options.white_to_s = args.white_to_s;
    options.structure.window_s = args.window_s;
    options.progress = !args.json;
    let report = crate::pipeline::thread_pool(args.threads)?.install(|| boxes(&options))?;
    if args.json {
        print_json(&report)
    } else {
        print!("{}", render(&report));
        Ok(())
    }
}

/// The report for people: per axis the white level against the expected, the structure
/// E with its σ, the rotation between the boxes, and the verdict last.
pub fn render(r: &BoxesReport) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "flight: {}", r.flight);
    let _ = writeln!(
        s,
        "samples: {} of A with B on both sides (A {}, B {}; τ0 {:.5} s, {} missing in {} gaps); readout lags A {:.2} ms, B {:.2} ms",
        r.n_samples,
        r.n_samples_a,
        r.n_samples_b,
        r.tau0_s,
        r.n_missing,
        r.n_gaps,
        r.readout_lag_a_s * 1e3,
        r.readout_lag_b_s * 1e3
    );
    let _ = writeln!(
        s,
        "δ = ρ_A − ρ_B per camera axis (white level on τ = {}–{} s):",
        r.white_tau_range_s[0], r.white_tau_range_s[1]
    );
    let _ = writeln!(
        s,
        "axis  mean ″/s   white ″/√s (slope)   expected ″/√s  ratio   less E·ω: white ″/√s, minimum"
    );
    let opt =
        |v: Option<f64>, digits: usize| v.map_or("–".to_string(), |v| format!("{v:.digits$}"));
    for a in &r.axes {
        let minimum = match (
            a.residual_minimum_arcsec_s,
            a.residual_minimum_tau_s,
            a.residual_minimum_interior,
        ) {
            (Some(m), Some(t), Some(true)) => format!("{m:.3}″/s at τ = {t:.0} s"),
            (Some(m), Some(t), Some(false)) => format!("none (still {m:.3}″/s at τ = {t:.0} s)"),
            _ => "–".into(),
        };
        let _ = writeln!(
            s,
            "{:>4}  {:>8.3}   {:>6} ({:>5})       {:>6.3}         {:>5}   {}, {minimum}",
            a.axis,
            a.mean_arcsec_s,
            opt(a.white_density_arcsec_per_sqrt_s, 3),
            opt(a.white_slope, 2),
            a.expected_density_arcsec_per_sqrt_s,
            opt(a.white_ratio, 3),
            opt(a.residual_white_density_arcsec_per_sqrt_s, 3),
        );
    }
    match &r.structure {
        Some(st) => {
            let _ = writeln!(
                s,
                "structure δ = c_w + E·ω (windows of {} s: {} windows, {} samples; covariance {:?}):",
                st.window_s, st.n_windows, st.n_samples, st.covariance
            );
            for i in 0..3 {
                let row: Vec<String> = (0..3)
                    .map(|j| {
                        format!(
                            "{:+.2e} ± {:.1e}",
                            st.coupling[i][j], st.coupling_sigma[i][j]
                        )
                    })
                    .collect();
                let _ = writeln!(s, "  E[{}] = {}", ["x", "y", "z"][i], row.join("  "));
            }
            let [x, y, z] = st.rotation_arcsec;
            let [sx, sy, sz] = st.rotation_sigma_arcsec;
            let _ = writeln!(
                s,
                "  rotation of B against A: [{x:.1} ± {sx:.1}, {y:.1} ± {sy:.1}, {z:.1} ± {sz:.1}]″"
            );
            let [x, y, z] = st.rotation_perpendicular_arcsec;
            let [sx, sy, sz] = st.rotation_perpendicular_sigma_arcsec;
            let _ = writeln!(
                s,
                "  … perpendicular to the motion (−u × E·u): [{x:.1} ± {sx:.1}, {y:.1} ± {sy:.1}, {z:.1} ± {sz:.1}]″; scale along it uᵀ·E·u {:+.2e}",
                st.scale_along_principal
            );
            let [ux, uy, uz] = st.principal_axis;
            let _ = writeln!(
                s,
                "  motion: principal axis [{ux:+.3}, {uy:+.3}, {uz:+.3}] ({:.0} % of Σω²), rms {:.1}″/s",
                st.principal_share * 100.0,
                st.rate_rms_arcsec_s
            );
            let _ = writeln!(
                s,
                "  rms of E·ω {:.3}″/s (noise alone {:.3}″/s); size {:.1}″; χ² {} against 0 (threshold {:.1})",
                st.structure_rms_arcsec_s,
                st.noise_only_rms_arcsec_s,
                st.size_arcsec,
                opt(st.chi2, 1),
                st.chi2_threshold
            );
        }
        None => {
            let _ = writeln!(
                s,
                "structure: {}",
                r.structure_note.as_deref().unwrap_or("not determined")
            );
        }
    }
    let _ = writeln!(s, "verdict: {}", r.verdict);
    s
}
