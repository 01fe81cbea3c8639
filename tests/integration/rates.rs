//! Gyros at any rate (issue #15, part 3): flights at 200 Hz and 50 Hz with jittered
//! sample times, built here from known motion the way `pipeline::example` does (a smooth
//! motion integrated exactly; the gyro sample at t_k is the constant rate carrying A(t_k)
//! to A(t_k+1), plus a constant bias and white noise of a given density; solutions every
//! 40 s with 1.5″/48″ σ), written by the library's writer with the density key in
//! `instrument`, then reconstructed and evaluated through the pipeline functions the CLI
//! calls. Appendix A is computed here from d, Δt, M and σsc. Also: the density and the old
//! per-sample key give the same reconstruction, conflicting keys are refused, and a box
//! mounted at 90° or 180° (its mount in `instrument`) reconstructs and calibrates.

use std::path::{Path, PathBuf};
use std::time::Instant;

use nalgebra::{Rotation3, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use gyrostar::io::messages::{
    AttitudeEstimateMsg, AttitudeMsg, GyroRatesMsg, StarCameraSolutionMsg,
};
use gyrostar::io::metadata::{Record, format_array, format_f64};
use gyrostar::io::topics::{self, GyroBoxId};
use gyrostar::io::{LogFile, LogWriter, Provenance};
use gyrostar::model::attitude::Attitude;
use gyrostar::model::gyro::{GyroBox, GyroGeometry, MisalignmentAngles, RotationAngles};
use gyrostar::model::kinematics::{body_rate_between, exp_so3, propagate_rotation};
use gyrostar::model::time::Timestamp;
use gyrostar::model::units::{arcsec_to_rad, deg_to_rad, rad_to_arcsec, wrap_pi};
use gyrostar::pipeline::evaluate::{EvaluateRequest, Outcome, evaluate_logs};
use gyrostar::pipeline::{
    CameraChoice, Flight, ReconstructConfig, ReconstructOptions, write_reconstruction,
};

use crate::common::temp_dir;

/// How the white level is written in `instrument`.
#[derive(Copy, Clone, Debug, PartialEq)]
enum WhiteKey {
    /// `white_noise_rad_s_per_sqrt_hz` = d.
    Density,
    /// The old `white_noise_rad_s` = d·√100.16 (its meaning: a per-sample σ at 100.16 Hz).
    PerSample,
    /// Both, the per-sample one this factor off the density's.
    Both(f64),
}

/// A flight to build.
#[derive(Clone, Debug)]
struct Spec {
    rate_hz: f64,
    /// Each step is `(1 + jitter·u)/rate_hz`, u uniform in [−1, 1].
    jitter: f64,
    duration_s: f64,
    density_rad_s_per_sqrt_hz: f64,
    bias_rad_s: Vector3<f64>,
    /// The box's true rotation [r1, r2, r3] (R = Rz(r3)·Ry(r2)·Rx(r1)).
    rotation_rad: [f64; 3],
    /// What `instrument` says of it (None: nothing).
    instrument_rotation_rad: Option<[f64; 3]>,
    white_key: WhiteKey,
    /// Scales the motion's rates (1: the test's slow scan).
    motion_scale: f64,
    seed: u64,
}

impl Spec {
    fn new(rate_hz: f64, duration_s: f64, seed: u64) -> Self {
        Spec {
            rate_hz,
            jitter: 0.2,
            duration_s,
            // The paper's 40″/s per 100.16 Hz sample: 3.997″/√s.
            density_rad_s_per_sqrt_hz: arcsec_to_rad(40.0 / 100.16f64.sqrt()),
            bias_rad_s: Vector3::new(arcsec_to_rad(10.0), arcsec_to_rad(-6.0), arcsec_to_rad(8.0)),
            rotation_rad: [0.0; 3],
            instrument_rotation_rad: None,
            white_key: WhiteKey::Density,
            motion_scale: 1.0,
            seed,
        }
    }
}

const SIGMA_SC_ARCSEC: f64 = 1.5;
const SIGMA_ROLL_ARCSEC: f64 = 48.0;
const FIX_INTERVAL_S: f64 = 40.0;
/// 2012-12-29T00:00:00Z.
const START_NS: u64 = 1_356_739_200_000_000_000;

/// The camera-frame body rate of the test's motion at `t_s`: a slow three-axis scan
/// (tenths of a degree per second), so that roll's 48″ couples little into pointing.
fn motion_rate_rad_s(t_s: f64, scale: f64) -> Vector3<f64> {
    use std::f64::consts::TAU;
    Vector3::new(
        deg_to_rad(0.04) * (TAU * t_s / 97.0).sin(),
        deg_to_rad(0.03) * (TAU * t_s / 131.0 + 0.4).cos(),
        deg_to_rad(0.06) * (TAU * t_s / 73.0 + 1.0).sin(),
    ) * scale
}

/// What the test knows of the flight it wrote.
struct Built {
    path: PathBuf,
    /// The gyro sample times.
    times: Vec<Timestamp>,
}

/// Writes the flight of `spec` to `path`: `/gyro/A`, `/truth/attitude` at every gyro
/// sample, `/star_camera/0/solution` every 40 s (between samples), and the `instrument`
/// record.
fn build(spec: &Spec, path: &Path) -> Built {
    let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
    let mut normal = move || rng.sample::<f64, _>(StandardNormal);
    let mut jitter_rng = ChaCha8Rng::seed_from_u64(spec.seed ^ 0x7177_e700);
    let step_ns = 1e9 / spec.rate_hz;
    let n = (spec.duration_s * spec.rate_hz) as usize;
    let mut times = Vec::with_capacity(n + 1);
    let mut t_ns = START_NS;
    for _ in 0..=n {
        times.push(Timestamp(t_ns));
        let u: f64 = jitter_rng.random_range(-1.0..=1.0);
        t_ns += (step_ns * (1.0 + spec.jitter * u)).round() as u64;
    }
    let gyro_box = GyroBox::new(
        GyroGeometry {
            misalignment: MisalignmentAngles::from_array([0.0; 3]),
            rotation: RotationAngles::from_array(spec.rotation_rad),
        },
        [1.0; 3],
    );
    let mut log = LogWriter::create(
        path,
        &[],
        Provenance {
            command_line: "integration test: rates".into(),
            config_json: "{}".into(),
            seed: Some(spec.seed),
        },
    )
    .expect("create log");
    let mut gyro = log
        .channel::<GyroRatesMsg>(topics::GYRO_A)
        .expect("channel");
    let mut truth = log
        .channel::<AttitudeMsg>(topics::TRUTH_ATTITUDE)
        .expect("channel");
    let mut solutions = log
        .channel::<StarCameraSolutionMsg>(&topics::star_camera_solution(0))
        .expect("channel");
    let mut attitude = Attitude::new(1.0, -0.6, 0.3).equatorial_from_camera();
    let sigma_sky = arcsec_to_rad(SIGMA_SC_ARCSEC);
    let sigma_roll = arcsec_to_rad(SIGMA_ROLL_ARCSEC);
    let mut next_fix_s = FIX_INTERVAL_S / 2.0;
    for k in 0..n {
        let (t, t_next) = (times[k], times[k + 1]);
        let dt_s = t_next.seconds_since(t);
        let mid_s = 0.5 * (t.seconds_since(times[0]) + t_next.seconds_since(times[0]));
        let after = propagate_rotation(
            &attitude,
            &motion_rate_rad_s(mid_s, spec.motion_scale),
            dt_s,
        );
        let rate = body_rate_between(&attitude, &after, dt_s);
        let euler = Attitude::from_equatorial_from_camera(&attitude);
        log.write(
            &mut truth,
            t,
            t,
            &AttitudeMsg {
                ra_rad: euler.ra_rad,
                dec_rad: euler.dec_rad,
                roll_rad: euler.roll_rad,
            },
        )
        .expect("write");
        // White noise of density d averaged over the step: σ = d/√Δt.
        let sigma = spec.density_rad_s_per_sqrt_hz / dt_s.sqrt();
        let noise = Vector3::new(normal(), normal(), normal()) * sigma;
        let reading = gyro_box.read(&rate, &spec.bias_rad_s) + noise;
        log.write(
            &mut gyro,
            t,
            t,
            &GyroRatesMsg {
                rate_rad_s: [reading.x, reading.y, reading.z],
            },
        )
        .expect("write");
        // Solutions inside this step: the attitude the held rate carries there.
        let t_end_s = t_next.seconds_since(times[0]);
        while next_fix_s < t_end_s && next_fix_s < spec.duration_s - 1.0 {
            let t_fix = times[0].offset_by_s(next_fix_s).expect("in range");
            let at = Attitude::from_equatorial_from_camera(
                &(attitude * exp_so3(&(rate * t_fix.seconds_since(t)))),
            );
            let sigma_ra = sigma_sky / at.dec_rad.cos();
            log.write(
                &mut solutions,
                t_fix,
                t_fix,
                &StarCameraSolutionMsg {
                    camera: 0,
                    ra_rad: at.ra_rad + sigma_ra * normal(),
                    dec_rad: at.dec_rad + sigma_sky * normal(),
                    roll_rad: at.roll_rad + sigma_roll * normal(),
                    sigma_ra_rad: sigma_ra,
                    sigma_dec_rad: sigma_sky,
                    sigma_roll_rad: sigma_roll,
                    exposure_s: None,
                },
            )
            .expect("write");
            next_fix_s += FIX_INTERVAL_S;
        }
        attitude = after;
    }
    log.metadata("instrument", &instrument(spec))
        .expect("metadata");
    // What `allan` needs to remove the motion: the true geometry, gains and lag.
    let mut truth_record = Record::new();
    truth_record.insert(
        "gyro_box.A.rotation_rad".into(),
        format_array(&spec.rotation_rad),
    );
    truth_record.insert("gyro_box.A.gains".into(), format_array(&[1.0; 3]));
    truth_record.insert("gyro_box.A.readout_lag_s".into(), format_f64(0.0));
    truth_record.insert(
        "gyro_box.A.white_noise_rad_s_per_sqrt_hz".into(),
        format_f64(spec.density_rad_s_per_sqrt_hz),
    );
    log.metadata("truth", &truth_record).expect("metadata");
    log.finish().expect("finish");
    times.truncate(n);
    Built {
        path: path.to_path_buf(),
        times,
    }
}

/// The `instrument` record of `spec`.
fn instrument(spec: &Spec) -> Record {
    let mut r = Record::new();
    let d = spec.density_rad_s_per_sqrt_hz;
    let mut put = |k: &str, v: String| {
        r.insert(format!("gyro_box.A.{k}"), v);
    };
    put("gains", format_array(&[1.0; 3]));
    put("readout_lag_s", format_f64(0.0));
    put("bias_model", "random_walk".into());
    // A bias that is constant, as the flight's is: a slow walk for the filter.
    put(
        "bias_random_walk_rad_s_per_sqrt_s",
        format_f64(arcsec_to_rad(0.002)),
    );
    let per_sample = |factor: f64| format_f64(d * 100.16f64.sqrt() * factor);
    match spec.white_key {
        WhiteKey::Density => put("white_noise_rad_s_per_sqrt_hz", format_f64(d)),
        WhiteKey::PerSample => put("white_noise_rad_s", per_sample(1.0)),
        WhiteKey::Both(factor) => {
            put("white_noise_rad_s_per_sqrt_hz", format_f64(d));
            put("white_noise_rad_s", per_sample(factor));
        }
    }
    if let Some(rotation) = spec.instrument_rotation_rad {
        put("rotation_rad", format_array(&rotation));
    }
    r.insert(
        "star_camera.0.sigma_sky_rad".into(),
        format_f64(arcsec_to_rad(SIGMA_SC_ARCSEC)),
    );
    r
}

/// `reconstruct FLIGHT -o RECON` as the CLI runs it (camera 0, box A, `config`).
fn reconstruct_with(flight: &Path, recon: &Path, config: ReconstructConfig) {
    let opened = Flight::open(flight).expect("open flight");
    let options = ReconstructOptions::new(config, None, GyroBoxId::A, CameraChoice::Zero, false)
        .expect("options");
    write_reconstruction(&opened, &options, recon, Instant::now()).expect("reconstruct");
}

/// `evaluate RECON --truth FLIGHT` as the CLI runs it (40 ± 1 s throws, 300 s warm-up).
fn evaluate(recon: &Path, flight: &Path) -> Outcome {
    evaluate_logs(&EvaluateRequest {
        recon: recon.to_path_buf(),
        truth: Some(flight.to_path_buf()),
        flight: None,
        throw_s: FIX_INTERVAL_S,
        throw_tolerance_s: 1.0,
        warm_up_s: 300.0,
        bin_width_s: 2.5,
        min_per_bin: 3,
        hits_per_pixel: 1600.0,
        consecutive_hits: 53.0,
        gyro_box: GyroBoxId::A,
    })
    .expect("evaluate")
}

/// Appendix A for one throw of `m` samples, σθ0 and σsc in any one unit.
fn appendix_a(m: f64, sigma_theta0: f64, sigma_sc: f64) -> f64 {
    let (s0, sc) = (sigma_theta0 * sigma_theta0, sigma_sc * sigma_sc);
    ((m * m * s0 * s0 / 6.0 + m * s0 * sc + sc * sc) / (m * s0 + 2.0 * sc)).sqrt()
}

/// The median of the steps between `times`, s.
fn median_interval_s(times: &[Timestamp]) -> f64 {
    let mut steps: Vec<u64> = times.windows(2).map(|w| w[1].0 - w[0].0).collect();
    let middle = steps.len() / 2;
    *steps.select_nth_unstable(middle).1 as f64 * 1e-9
}

/// Figures of one rate's run, ″.
struct RateFigures {
    parent_arcsec: f64,
    theory_arcsec: f64,
    library_theory_arcsec: f64,
    ukf_arcsec: f64,
    throws: usize,
    mean_samples: f64,
}

/// Builds, reconstructs and evaluates `spec`; appendix A from d, the median Δt, the
/// selected throws' own sample counts and σsc (pooled over the throws' samples).
fn run_rate(spec: &Spec) -> RateFigures {
    let dir = temp_dir();
    let built = build(spec, &dir.path().join("flight.mcap"));
    let recon = dir.path().join("recon.mcap");
    reconstruct_with(&built.path, &recon, ReconstructConfig::default());
    let outcome = evaluate(&recon, &built.path);
    let e = &outcome.evaluation;
    let parent = e.parent.as_ref().expect("parent difference");
    let ukf = e.ukf.as_ref().expect("UKF estimate");
    let theory = e.theory.as_ref().expect("theory");
    let dt_s = median_interval_s(&built.times);
    let sigma_theta0 = rad_to_arcsec(spec.density_rad_s_per_sqrt_hz) * dt_s.sqrt();
    let (mut sum_m, mut sum_m_rms2) = (0.0, 0.0);
    for throw in &e.throws {
        let m = throw.sample_range(&outcome.loaded.sample_times).len() as f64;
        if m > 0.0 {
            sum_m += m;
            sum_m_rms2 += m * appendix_a(m, sigma_theta0, SIGMA_SC_ARCSEC).powi(2);
        }
    }
    RateFigures {
        parent_arcsec: rad_to_arcsec(parent.rms.pooled_rad),
        theory_arcsec: (sum_m_rms2 / sum_m).sqrt(),
        library_theory_arcsec: rad_to_arcsec(theory.white_noise_rms_rad),
        ukf_arcsec: rad_to_arcsec(ukf.rms.pooled_rad),
        throws: parent.n_throws,
        mean_samples: sum_m / e.throws.len().max(1) as f64,
    }
}

fn check_rate(spec: &Spec, min_throws: usize) {
    let f = run_rate(spec);
    let what = format!(
        "{} Hz ±{:.0} %: parent {:.2}″, appendix A {:.2}″ (library {:.2}″), UKF {:.2}″, {} throws of {:.1} samples",
        spec.rate_hz,
        spec.jitter * 100.0,
        f.parent_arcsec,
        f.theory_arcsec,
        f.library_theory_arcsec,
        f.ukf_arcsec,
        f.throws,
        f.mean_samples
    );
    eprintln!("{what}");
    assert!(f.throws >= min_throws, "{what}");
    assert!(
        (f.mean_samples / (FIX_INTERVAL_S * spec.rate_hz) - 1.0).abs() < 0.02,
        "{what}"
    );
    // The library's theory is the test's own: σθ0 = d·√Δt at the log's interval.
    assert!(
        (f.library_theory_arcsec / f.theory_arcsec - 1.0).abs() < 0.01,
        "{what}"
    );
    assert!(
        (f.parent_arcsec / f.theory_arcsec - 1.0).abs() < 0.10,
        "{what}"
    );
    // The filter's own σ's claim the error it makes.
    assert!(
        (f.ukf_arcsec / f.parent_arcsec - 1.0).abs() < 0.10,
        "{what}"
    );
}

/// 200 Hz, steps jittered by ±20 %, 1.5 h (130 throws): the parent difference within
/// 10 % of appendix A at 200 Hz, and the UKF's σ's within 10 % of it. ~10 s.
#[test]
fn a_200_hz_jittered_flight_meets_appendix_a_at_its_rate() {
    check_rate(&Spec::new(200.0, 5400.0, 0x200_0001), 100);
}

/// 50 Hz, steps jittered by ±20 %, 2.5 h (220 throws): the same at 50 Hz. ~6 s.
#[test]
fn a_50_hz_jittered_flight_meets_appendix_a_at_its_rate() {
    check_rate(&Spec::new(50.0, 9000.0, 0x50_0001), 180);
}

/// The same at 1000 Hz and 50 Hz over 6 h each, for tolerances of a few per cent
/// (acceptance tier: ~2 min).
#[test]
#[ignore = "acceptance: 6 h at 1000 Hz and 50 Hz, ~2 min"]
fn six_hours_at_1000_and_50_hz_meet_appendix_a() {
    for (rate_hz, seed) in [(1000.0, 0x1000_0006), (50.0, 0x50_0006)] {
        check_rate(&Spec::new(rate_hz, 21_600.0, seed), 500);
    }
}

/// The averaged attitudes of a reconstruction.
fn attitudes(recon: &Path) -> Vec<(Timestamp, AttitudeEstimateMsg)> {
    LogFile::open(recon)
        .expect("recon")
        .read_topic::<AttitudeEstimateMsg>(topics::RECONSTRUCTION_ATTITUDE, None)
        .expect("attitude")
        .into_iter()
        .map(|s| (s.log_time, s.message))
        .collect()
}

/// A 100.16 Hz log with the density key and the same log with the old per-sample key
/// (σ = d·√100.16) reconstruct the same, within 1e-9 rad.
#[test]
fn the_density_and_the_per_sample_key_reconstruct_a_100_hz_log_the_same() {
    let dir = temp_dir();
    let mut spec = Spec::new(100.16, 600.0, 0x100_0001);
    spec.jitter = 0.0;
    let density = build(&spec, &dir.path().join("density.mcap"));
    spec.white_key = WhiteKey::PerSample;
    let per_sample = build(&spec, &dir.path().join("per_sample.mcap"));
    let (a, b) = (dir.path().join("a.mcap"), dir.path().join("b.mcap"));
    reconstruct_with(&density.path, &a, ReconstructConfig::default());
    reconstruct_with(&per_sample.path, &b, ReconstructConfig::default());
    let (a, b) = (attitudes(&a), attitudes(&b));
    assert_eq!(a.len(), b.len());
    assert!(a.len() > 59_000, "{} samples", a.len());
    let mut worst: f64 = 0.0;
    for ((ta, ea), (tb, eb)) in a.iter().zip(&b) {
        assert_eq!(ta, tb);
        for (x, y) in [
            (ea.dec_rad, eb.dec_rad),
            (ea.ra_rad, eb.ra_rad),
            (ea.roll_rad, eb.roll_rad),
            (ea.sigma_dec_rad, eb.sigma_dec_rad),
            (ea.sigma_ra_rad, eb.sigma_ra_rad),
        ] {
            worst = worst.max(wrap_pi(x - y).abs());
        }
    }
    assert!(worst < 1e-9, "the two keys differ by {worst:e} rad");
}

/// Both keys in `instrument`, disagreeing: refused, naming both keys and values; agreeing
/// to rounding: read. In a config's `gyro_box` overrides the same; an override by either
/// key replaces the log's pair.
#[test]
fn conflicting_white_noise_keys_are_refused_naming_both() {
    let dir = temp_dir();
    let mut spec = Spec::new(50.0, 120.0, 0x0c0_0001);
    spec.white_key = WhiteKey::Both(1.1);
    let conflicting = build(&spec, &dir.path().join("conflict.mcap"));
    let err = Flight::open(&conflicting.path)
        .err()
        .expect("refused")
        .to_string();
    let d = format!("{:.4e}", spec.density_rad_s_per_sqrt_hz);
    assert!(
        err.contains("gyro_box.A.white_noise_rad_s_per_sqrt_hz")
            && err.contains("gyro_box.A.white_noise_rad_s`")
            && err.contains("instrument")
            && err.contains(&d[..6]),
        "{err}"
    );
    spec.white_key = WhiteKey::Both(1.0);
    let agreeing = build(&spec, &dir.path().join("agree.mcap"));
    let recon = dir.path().join("recon.mcap");
    reconstruct_with(&agreeing.path, &recon, ReconstructConfig::default());

    // A config override giving both, disagreeing, is refused by resolve_box.
    let config: ReconstructConfig = serde_json::from_value(serde_json::json!({
        "gyro_box": {"A": {"white_noise_rad_s": 2e-4, "white_noise_rad_s_per_sqrt_hz": 1e-4}}
    }))
    .expect("config parses");
    let opened = Flight::open(&agreeing.path).expect("open");
    let err =
        gyrostar::pipeline::resolve_box(opened.path(), opened.instrument(), &config, GyroBoxId::A)
            .expect_err("refused")
            .to_string();
    assert!(
        err.contains("white_noise_rad_s_per_sqrt_hz") && err.contains("white_noise_rad_s`"),
        "{err}"
    );
    // The per-sample key alone in a config replaces the log's density.
    let config: ReconstructConfig = serde_json::from_value(serde_json::json!({
        "gyro_box": {"A": {"white_noise_rad_s": 2e-4}}
    }))
    .expect("config parses");
    let (resolved, _) =
        gyrostar::pipeline::resolve_box(opened.path(), opened.instrument(), &config, GyroBoxId::A)
            .expect("resolves");
    assert!(
        (resolved.white_noise_rad_s_per_sqrt_hz / (2e-4 / 100.16f64.sqrt()) - 1.0).abs() < 1e-12
    );
}

/// The rotation's angle between two [r1, r2, r3], rad.
fn angle_between(a: [f64; 3], b: [f64; 3]) -> f64 {
    let r = |x: [f64; 3]| -> Rotation3<f64> {
        Rotation3::from_axis_angle(&Vector3::z_axis(), x[2])
            * Rotation3::from_axis_angle(&Vector3::y_axis(), x[1])
            * Rotation3::from_axis_angle(&Vector3::x_axis(), x[0])
    };
    (r(a) * r(b).inverse()).angle()
}

/// A box mounted at 180° and 90° (R = Rz(90°)·Ry(0)·Rx(180°)) with its mount in
/// `instrument`: the reconstruction uses it and is as good as an unturned box's (nearly
/// noise-free gyros: a wrong R would cost degrees).
#[test]
fn a_box_mounted_at_90_and_180_degrees_reconstructs_with_its_instrument_rotation() {
    let dir = temp_dir();
    let mut spec = Spec::new(50.0, 600.0, 0x90_0001);
    spec.density_rad_s_per_sqrt_hz = arcsec_to_rad(0.01);
    spec.motion_scale = 5.0;
    let mount = [deg_to_rad(180.0), 0.0, deg_to_rad(90.0)];
    spec.rotation_rad = mount;
    spec.instrument_rotation_rad = Some(mount);
    let built = build(&spec, &dir.path().join("mounted.mcap"));
    let recon = dir.path().join("recon.mcap");
    reconstruct_with(&built.path, &recon, ReconstructConfig::default());
    let truth: Vec<AttitudeMsg> = LogFile::open(&built.path)
        .expect("flight")
        .read_topic::<AttitudeMsg>(topics::TRUTH_ATTITUDE, None)
        .expect("truth")
        .into_iter()
        .map(|s| s.message)
        .collect();
    let estimates = attitudes(&recon);
    assert_eq!(estimates.len(), truth.len());
    // Away from the ends, where the bias is still being learnt.
    let skip = (60.0 * spec.rate_hz) as usize;
    let (mut sum2, mut n) = (0.0, 0usize);
    for ((_, e), t) in estimates
        .iter()
        .zip(&truth)
        .skip(skip)
        .take(truth.len() - 2 * skip)
    {
        let ddec = e.dec_rad - t.dec_rad;
        let dxdec = wrap_pi(e.ra_rad - t.ra_rad) * t.dec_rad.cos();
        sum2 += rad_to_arcsec(ddec).powi(2) + rad_to_arcsec(dxdec).powi(2);
        n += 2;
    }
    let rms = (sum2 / n as f64).sqrt();
    eprintln!("90°/180° mount: pointing RMS {rms:.3}″");
    assert!(rms < 2.0, "pointing RMS {rms:.3}″ with the 90°/180° mount");
}

/// A box mounted at [0, 0, 90°] in `instrument` whose true rotation is a few degrees
/// off that: `calibrate` starts and is bounded about the mount, and finds the truth
/// (with ±40° bounds about zero it could not). 50 Hz, 40 min. ~15 s.
#[test]
fn calibrate_refines_a_90_degree_mount_given_in_instrument() {
    let dir = temp_dir();
    let mut spec = Spec::new(50.0, 2400.0, 0xca1_0090);
    spec.motion_scale = 5.0;
    let mount = [0.0, 0.0, deg_to_rad(90.0)];
    let truth = [deg_to_rad(2.0), deg_to_rad(-3.0), deg_to_rad(94.0)];
    spec.rotation_rad = truth;
    spec.instrument_rotation_rad = Some(mount);
    let built = build(&spec, &dir.path().join("mounted.mcap"));
    let opened = Flight::open(&built.path).expect("open");
    let mut config = ReconstructConfig::default();
    config.calibrate.warmup_s = 300.0;
    let fitted = gyrostar::pipeline::calibrate(&opened, &config, GyroBoxId::A, CameraChoice::Zero)
        .expect("calibrates");
    let found = fitted.calibration.fitted.rotation_rad;
    let error_rad = angle_between(found, truth);
    let start_error_rad = angle_between(fitted.calibration.first_guess.rotation_rad, truth);
    eprintln!(
        "90° mount: found {:?}°, truth {:?}°, error {:.2e} rad (first guess {:.2e} rad), {} iterations",
        found.map(|r| r.to_degrees()),
        truth.map(|r| r.to_degrees()),
        error_rad,
        start_error_rad,
        fitted.calibration.iterations
    );
    assert!(error_rad < 1e-3, "rotation error {error_rad:.2e} rad");
    // The config it writes reconstructs with the fitted R.
    let written = fitted.config.gyro_box["A"].rotation_rad.expect("rotation");
    assert!(
        written
            .iter()
            .zip(&found)
            .all(|(a, b)| (a - b).abs() < 1e-15)
    );
}

/// `allan` on a 200 Hz flight with ±20 % jitter: τ0 is the log's median interval (5 ms),
/// and the white level read off the −1/2 slope is the density written (within 5 %), and
/// the per-sample σ at 200 Hz beside it. ~3 s.
#[test]
fn allan_reads_the_density_at_200_hz() {
    let dir = temp_dir();
    let mut spec = Spec::new(200.0, 1200.0, 0xa11_0200);
    spec.bias_rad_s = Vector3::zeros();
    let built = build(&spec, &dir.path().join("flight.mcap"));
    let report =
        gyrostar::pipeline::allan::allan_report(&gyrostar::pipeline::allan::AllanOptions {
            log: built.path.clone(),
            topics: vec![topics::GYRO_A.to_string()],
            raw: false,
            white_from_s: 0.3,
            white_to_s: 3.0,
            points_per_decade: 10,
        })
        .expect("allan");
    let channel = &report.channels[0];
    assert!(
        channel.series.contains("motion removed"),
        "{}",
        channel.series
    );
    assert!(
        (channel.tau0_s / 0.005 - 1.0).abs() < 0.01,
        "τ0 {} s",
        channel.tau0_s
    );
    assert_eq!(channel.n_missing, 0);
    let want = rad_to_arcsec(spec.density_rad_s_per_sqrt_hz);
    for g in &channel.gyros {
        let density = g.white_density_arcsec_per_sqrt_s.expect("density");
        let level = g.white_level_arcsec_s.expect("level");
        eprintln!(
            "200 Hz gyro {}: {density:.3}″/√s ({level:.2}″/s per sample), wrote {want:.3}″/√s",
            g.gyro
        );
        assert!(
            (density / want - 1.0).abs() < 0.05,
            "{density:.3}″/√s vs {want:.3}"
        );
        assert!(
            (level / (want * 200f64.sqrt()) - 1.0).abs() < 0.05,
            "{level:.2}″/s"
        );
    }
}
