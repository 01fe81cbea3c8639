//! A diagnostic of the star-camera difference method that uses the truth (so it is
//! never part of the method): the true forward and backward error curves on the
//! throws, their correlation, and eq. 4 fed with the true curves.
//!
//! cargo run --release --example star_camera_diagnostic -- FLIGHT.mcap RECON_FULL.mcap [tolerance_s]
//! (RECON_FULL from `reconstruct --full-rate`.) Prints tables in arcsec.

use std::collections::HashMap;

use gyrostar::io::messages::{AttitudeEstimateMsg, AttitudeMsg, ResidualMsg};
use gyrostar::io::{LogFile, topics};
use gyrostar::model::attitude::{Attitude, sky_difference};
use gyrostar::model::time::Timestamp;
use gyrostar::model::units::rad_to_arcsec;

const W: f64 = 2.5;
const NB: usize = 20;

fn est(m: &AttitudeEstimateMsg) -> Attitude {
    Attitude::new(m.ra_rad, m.dec_rad, m.roll_rad)
}

/// Per-bin sums of several series.
#[derive(Clone, Default)]
struct Acc {
    n: f64,
    s: Vec<f64>,
}
impl Acc {
    fn add(&mut self, v: &[f64]) {
        if self.s.is_empty() {
            self.s = vec![0.0; v.len()];
        }
        self.n += 1.0;
        for (a, b) in self.s.iter_mut().zip(v) {
            *a += b;
        }
    }
    fn mean(&self, k: usize) -> f64 {
        if self.n > 0.0 {
            self.s[k] / self.n
        } else {
            f64::NAN
        }
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let flight = LogFile::open(std::path::Path::new(&args[1])).expect("flight");
    let recon = LogFile::open(std::path::Path::new(&args[2])).expect("recon");
    let tol: f64 = args.get(3).map(|s| s.parse().expect("tol")).unwrap_or(5.0);
    let truth = flight
        .read_topic::<AttitudeMsg>(topics::TRUTH_ATTITUDE, None)
        .expect("truth");
    let read = |topic: &str| {
        recon
            .read_topic::<AttitudeEstimateMsg>(topic, None)
            .expect(topic)
    };
    let fwd = read(topics::RECONSTRUCTION_FORWARD);
    let bwd = read(topics::RECONSTRUCTION_BACKWARD);
    let avg = read(topics::RECONSTRUCTION_ATTITUDE);
    let res = recon
        .read_topic::<ResidualMsg>(topics::RECONSTRUCTION_RESIDUALS, None)
        .expect("residuals");
    let a2 = |x: f64| rad_to_arcsec(x);
    let index: HashMap<u64, usize> = truth
        .iter()
        .enumerate()
        .map(|(i, m)| (m.log_time.0, i))
        .collect();
    let align =
        |v: &[gyrostar::io::Stamped<AttitudeEstimateMsg>]| -> Vec<Option<(Attitude, [f64; 2])>> {
            let mut out = vec![None; truth.len()];
            for m in v {
                if let Some(&i) = index.get(&m.log_time.0) {
                    let e = &m.message;
                    out[i] = Some((
                        est(e),
                        [a2(e.sigma_dec_rad), a2(e.sigma_ra_rad * e.dec_rad.cos())],
                    ));
                }
            }
            out
        };
    let (fwd, bwd, avg) = (align(&fwd), align(&bwd), align(&avg));
    let used: Vec<(Timestamp, &ResidualMsg)> = res
        .iter()
        .filter(|r| !r.message.rejected)
        .map(|r| (r.log_time, &r.message))
        .collect();
    println!(
        "{} samples, {} residuals used of {}",
        truth.len(),
        used.len(),
        res.len()
    );
    let times: Vec<Timestamp> = truth.iter().map(|m| m.log_time).collect();
    if let Ok(path) = std::env::var("DUMP_RESIDUALS") {
        use std::fmt::Write as _;
        let mut out = String::from("t_s,dt_prev,dt_next,f_dec,f_xdec,f_roll,b_dec,b_xdec,b_roll\n");
        let o = |x: Option<f64>| x.map_or("nan".to_string(), |v| format!("{v:.6e}"));
        for (t, r) in &used {
            writeln!(
                out,
                "{:.6},{},{},{},{},{},{},{},{}",
                t.seconds_since(times[0]),
                o(r.dt_prev_s),
                o(r.dt_next_s),
                o(r.fwd_ddec_rad.map(a2)),
                o(r.fwd_dxdec_rad.map(a2)),
                o(r.fwd_droll_rad.map(a2)),
                o(r.bwd_ddec_rad.map(a2)),
                o(r.bwd_dxdec_rad.map(a2)),
                o(r.bwd_droll_rad.map(a2)),
            )
            .expect("string");
        }
        std::fs::write(&path, out).expect("dump");
    }
    // Forward bins by t since start; backward bins by time to end. Series:
    // [F_dec², F_xdec², B_dec², B_xdec², F_dec·B_dec, F_xdec·B_xdec, A_dec², A_xdec², F_dec, F_xdec, B_dec, B_xdec]
    let mut fbins = vec![Acc::default(); NB];
    let mut bbins = vec![Acc::default(); NB];
    // Bins of t since start, all series at the same sample (for correlation).
    let mut same = vec![Acc::default(); NB];
    let mut samples = Vec::new(); // (t, T, F[2], B[2], A[2])
    let mut n_throws = 0;
    let (mut scalar_avg, mut scalar_claim) = (0.0, 0.0);
    let mut class_samples: [Vec<(f64, f64, [f64; 2])>; 2] = [Vec::new(), Vec::new()];
    let mut classf = [vec![Acc::default(); NB], vec![Acc::default(); NB]];
    let mut classb = classf.clone();
    for w in used.windows(2) {
        let (t0, t1) = (w[0].0, w[1].0);
        let length = t1.seconds_since(t0);
        if (length - 40.0).abs() > tol {
            continue;
        }
        n_throws += 1;
        let lo = times.partition_point(|&t| t < t0);
        let hi = times.partition_point(|&t| t <= t1);
        for i in lo..hi {
            let (Some((f, sf)), Some((b, sb)), Some((a, _))) = (fwd[i], bwd[i], avg[i]) else {
                continue;
            };
            let tr = &truth[i].message;
            let tr = Attitude::new(tr.ra_rad, tr.dec_rad, tr.roll_rad);
            let df = sky_difference(&f, &tr);
            let db = sky_difference(&b, &tr);
            let da = sky_difference(&a, &tr);
            let fe = [a2(df.ddec_rad), a2(df.dxdec_rad)];
            let be = [a2(db.ddec_rad), a2(db.dxdec_rad)];
            let ae = [a2(da.ddec_rad), a2(da.dxdec_rad)];
            let t = times[i].seconds_since(t0);
            let v = [
                fe[0] * fe[0],
                fe[1] * fe[1],
                be[0] * be[0],
                be[1] * be[1],
                fe[0] * be[0],
                fe[1] * be[1],
                ae[0] * ae[0],
                ae[1] * ae[1],
                fe[0],
                fe[1],
                be[0],
                be[1],
                a2(df.droll_rad).powi(2),
                a2(db.droll_rad).powi(2),
            ];
            let kf = ((t / W) as usize).min(NB - 1);
            let kb = (((length - t) / W) as usize).min(NB - 1);
            fbins[kf].add(&v);
            bbins[kb].add(&v);
            same[kf].add(&v);
            samples.push((t, length, fe, be, ae));
            for axis in 0..2 {
                let (vf, vb) = (sf[axis] * sf[axis], sb[axis] * sb[axis]);
                let x = (fe[axis] * vb + be[axis] * vf) / (vf + vb);
                scalar_avg += x * x;
                scalar_claim += vf * vb / (vf + vb);
            }
            let class = usize::from(length > 40.0);
            class_samples[class].push((t, length, ae));
            classf[class][kf].add(&v);
            classb[class][kb].add(&v);
        }
    }
    println!(
        "{n_throws} throws of 40 ± {tol} s, {} samples",
        samples.len()
    );
    println!(
        "bin   | true σF dec xdec | true σB dec xdec (by T−t) | ρ(F,B) dec xdec (by t) | σA dec xdec | meanF dec xdec | σroll F B"
    );
    for k in 0..NB {
        let (f, b, s) = (&fbins[k], &bbins[k], &same[k]);
        if f.n == 0.0 && b.n == 0.0 {
            continue;
        }
        let rho = |j: usize, x: usize, y: usize| s.mean(j) / (s.mean(x) * s.mean(y)).sqrt();
        println!(
            "{:5.1} | {:6.2} {:6.2} | {:6.2} {:6.2} | {:+5.2} {:+5.2} | {:5.2} {:5.2} | {:+6.2} {:+6.2} | {:6.1} {:6.1}",
            W * k as f64,
            f.mean(0).sqrt(),
            f.mean(1).sqrt(),
            b.mean(2).sqrt(),
            b.mean(3).sqrt(),
            rho(4, 0, 2),
            rho(5, 1, 3),
            s.mean(6).sqrt(),
            s.mean(7).sqrt(),
            f.mean(8),
            f.mean(9),
            f.mean(12).sqrt(),
            b.mean(13).sqrt(),
        );
    }
    // The parent RMS and eq. 4 with the true curves (independent passes).
    let curve = |bins: &[Acc], j: usize, t: f64| bins[((t / W) as usize).min(NB - 1)].mean(j);
    let (mut parent, mut eq4, mut eq6, mut optimal) = (0.0, 0.0, 0.0, 0.0);
    for &(t, length, _, _, ae) in &samples {
        parent += ae[0] * ae[0] + ae[1] * ae[1];
        for axis in 0..2 {
            let f = curve(&fbins, axis, t);
            let g = curve(&bbins, 2 + axis, length - t);
            eq4 += f * g / (f + g);
            let g6 = curve(&fbins, axis, length - t);
            eq6 += f * g6 / (f + g6);
            // With the measured covariance c at this t: the best weighted mean.
            let c = curve(&same, 4 + axis, t);
            let ff = curve(&same, axis, t);
            let gg = curve(&same, 2 + axis, t);
            optimal += (ff * gg - c * c) / (ff + gg - 2.0 * c);
        }
    }
    let n = 2.0 * samples.len() as f64;
    println!(
        "parent {:.2}″ | eq.4 on the true curves (independent) {:.2}″ | eq.6 on the true forward curve {:.2}″ | best weighted mean with the true covariance {:.2}″",
        (parent / n).sqrt(),
        (eq4 / n).sqrt(),
        (eq6 / n).sqrt(),
        (optimal / n).sqrt()
    );
    println!(
        "per-sample scalar inverse-variance average of the passes with the filter's own σ's: {:.2}″ (claimed {:.2}″)",
        (scalar_avg / n).sqrt(),
        (scalar_claim / n).sqrt()
    );
    for class in 0..2 {
        let (mut p, mut e) = (0.0, 0.0);
        for &(t, length, ae) in &class_samples[class] {
            p += ae[0] * ae[0] + ae[1] * ae[1];
            for axis in 0..2 {
                let f = curve(&classf[class], axis, t);
                let g = curve(&classb[class], 2 + axis, length - t);
                e += f * g / (f + g);
            }
        }
        let m = 2.0 * class_samples[class].len() as f64;
        println!(
            "throws {}: parent {:.2}″, eq.4 on this class's true curves {:.2}″",
            if class == 0 { "≤ 40 s" } else { "> 40 s" },
            (p / m).sqrt(),
            (e / m).sqrt()
        );
    }
    // At the solutions: forward residual² against the true prediction error² there.
    println!(
        "residuals: dt | n | mean fwd resid² (dec,xdec) | true pred err² before it (dec,xdec) | mean fwd σ_pred² (filter) | roll resid rms"
    );
    let mut rb: Vec<Acc> = vec![Acc::default(); 60];
    for (t, r) in &used {
        let (Some(dt), Some(d), Some(x)) = (r.dt_prev_s, r.fwd_ddec_rad, r.fwd_dxdec_rad) else {
            continue;
        };
        let i = times.partition_point(|&s| s < *t);
        if i == 0 || i >= times.len() {
            continue;
        }
        let j = i - 1; // the sample before the update
        let Some((f, _)) = fwd[j] else { continue };
        let tr = &truth[j].message;
        let df = sky_difference(&f, &Attitude::new(tr.ra_rad, tr.dec_rad, tr.roll_rad));
        let sd = r.fwd_sigma_ddec_rad.unwrap_or(f64::NAN);
        let sx = r.fwd_sigma_dxdec_rad.unwrap_or(f64::NAN);
        let k = ((dt / W) as usize).min(59);
        rb[k].add(&[
            a2(d).powi(2),
            a2(x).powi(2),
            a2(df.ddec_rad).powi(2),
            a2(df.dxdec_rad).powi(2),
            a2(sd).powi(2),
            a2(sx).powi(2),
            a2(r.fwd_droll_rad.unwrap_or(0.0)).powi(2),
        ]);
    }
    for (k, b) in rb.iter().enumerate() {
        if b.n == 0.0 {
            continue;
        }
        println!(
            "{:5.1} | {:3} | {:6.2} {:6.2} | {:6.2} {:6.2} | {:6.2} {:6.2} | {:6.1}",
            W * k as f64,
            b.n,
            b.mean(0).sqrt(),
            b.mean(1).sqrt(),
            b.mean(2).sqrt(),
            b.mean(3).sqrt(),
            b.mean(4).sqrt(),
            b.mean(5).sqrt(),
            b.mean(6).sqrt()
        );
    }
}
