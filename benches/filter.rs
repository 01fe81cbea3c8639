//! Benchmarks of the filter alone, in memory (no file I/O), on the scan flight of the
//! filter's tests ([`gyrostar::filter::scan_flight`]: the flight `BENCHMARKS.md`'s
//! in-memory figures were measured on). Timings, so no assertions: they were ignored
//! tests before.
//!
//! ```text
//! cargo bench --bench filter -- [alone | speed | parts | step]
//! ```
//!
//! - `alone` (the default; `tools/bench-filter`): forward + backward + average of
//!   `reconstruct_segmented`, or of `reconstruct` with `GYROSTAR_BENCH_SINGLE=1`, set by
//!   `GYROSTAR_BENCH_HOURS` (default 1), `GYROSTAR_BENCH_STATES` (3, 6, or 24: the power-law bias bank; default 6),
//!   `GYROSTAR_BENCH_THREADS` (default 1) and `GYROSTAR_BENCH_PASS_INTERVAL_S` (default 1,
//!   the command's; 0 every sample). `GYROSTAR_BENCH_DUMP=FILE` writes the averaged
//!   (dec, roll, ra) of every sample; `GYROSTAR_BENCH_COMPARE=FILE` prints the largest
//!   difference from such a file, in arcsec (to check that a faster filter computes the
//!   same thing). `reconstruct` runs inside [`black_box_reconstruct`], which
//!   `tools/bench-filter --callgrind` collects alone.
//! - `speed`: 6 h flights, `reconstruct` on one thread against `reconstruct_segmented`
//!   on the default pool, with the pooled throw RMS of each (`GYROSTAR_SPEED_STATES=3` or
//!   `6` runs one case only).
//! - `parts`: one prediction step and one combination, 3 and 6 states.
//! - `step`: `Trig::new` and `step_increments`.
//!
//! Results go to stdout.

use std::hint::black_box;
use std::process::ExitCode;
use std::time::Instant;

use nalgebra::Vector3;

use gyrostar::filter::combine::combine;
use gyrostar::filter::scan_flight::{Scenario, Simulated, pooled_throw_rms_arcsec, simulate};
use gyrostar::filter::step::{Trig, step_increments};
use gyrostar::filter::ukf::{StepModel, UkfState};
use gyrostar::filter::{
    BiasModel, FilterConfig, GyroSample, Reconstruction, StarCameraSolution, reconstruct,
    reconstruct_segmented,
};
use gyrostar::model::attitude::Attitude;
use gyrostar::model::units::{arcsec_to_rad, rad_to_arcsec, wrap_pi};

fn main() -> ExitCode {
    // `cargo bench` adds `--bench`; the mode is the one other argument.
    let modes: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    match modes.iter().map(String::as_str).collect::<Vec<_>>()[..] {
        [] | ["alone"] => alone(),
        ["speed"] => speed(),
        ["parts"] => parts(),
        ["step"] => step(),
        _ => {
            eprintln!("usage: cargo bench --bench filter -- [alone | speed | parts | step]");
            return ExitCode::from(2);
        }
    }
    ExitCode::SUCCESS
}

/// CPU time of the calling thread (utime + stime of /proc/thread-self/stat, 10 ms ticks):
/// unlike the wall clock, not inflated when other work shares the cores.
fn thread_cpu_s() -> f64 {
    let stat = std::fs::read_to_string("/proc/thread-self/stat").unwrap_or_default();
    let fields: Vec<&str> = stat
        .rsplit_once(')')
        .map_or("", |(_, rest)| rest)
        .split_whitespace()
        .collect();
    let ticks = |i: usize| {
        fields
            .get(i)
            .and_then(|f| f.parse::<f64>().ok())
            .unwrap_or(0.0)
    };
    // After the command: state is field 3, utime 14 and stime 15 (1-based, from pid).
    (ticks(11) + ticks(12)) / 100.0
}

/// `f` on a pool of `threads` threads.
fn in_pool<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("thread pool")
        .install(f)
}

/// [`in_pool`], and the CPU time of the pool thread that ran `f` (of all the work when
/// `threads` is 1).
fn in_pool_timed(
    threads: usize,
    f: impl FnOnce() -> Reconstruction + Send,
) -> (Reconstruction, f64) {
    in_pool(threads, || {
        let start = thread_cpu_s();
        let result = f();
        (result, thread_cpu_s() - start)
    })
}

/// [`reconstruct`] in a function of its own, so that a profile can collect it alone
/// (`valgrind --tool=callgrind --toggle-collect='*black_box_reconstruct*'`).
#[inline(never)]
fn black_box_reconstruct(sim: &Simulated, config: &FilterConfig) -> Reconstruction {
    reconstruct(&sim.inputs(), config).expect("runs")
}

fn env(name: &str, default: f64) -> f64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse::<f64>().ok())
        .unwrap_or(default)
}

/// The filter alone on an in-memory flight (forward + backward + average): module docs.
fn alone() {
    let hours = env("GYROSTAR_BENCH_HOURS", 1.0);
    let states = env("GYROSTAR_BENCH_STATES", 6.0) as usize;
    let threads = env("GYROSTAR_BENCH_THREADS", 1.0) as usize;
    let single = env("GYROSTAR_BENCH_SINGLE", 0.0) != 0.0;
    let bias_model = match states {
        3 => BiasModel::None,
        // The power-law bank `bias_model: power_law` builds for eq. 2 at 40″/s per
        // sample, f_knee 5 mHz, α 1.25 (7 members per gyro).
        24 => {
            BiasModel::power_law(arcsec_to_rad(40.0) / 100.16f64.sqrt(), 5e-3, 1.25).expect("bank")
        }
        _ => BiasModel::RandomWalk {
            sigma_rad_s_per_sqrt_s: arcsec_to_rad(0.01),
        },
    };
    let sim = simulate(&Scenario {
        duration_s: hours * 3600.0,
        bias_rad_s: Vector3::new(20.0, -10.0, 5.0).map(arcsec_to_rad),
        bias_model,
        seed: 0x6_0003,
        ..Scenario::default()
    });
    // The passes' and biases' estimates kept as `reconstruct` keeps them by default
    // (every 1 s); `GYROSTAR_BENCH_PASS_INTERVAL_S=0` keeps them at every sample
    // (`--full-rate`).
    let interval_s = env("GYROSTAR_BENCH_PASS_INTERVAL_S", 1.0);
    let config = FilterConfig {
        pass_output_interval_s: Some(interval_s),
        bias_output_interval_s: Some(interval_s),
        ..FilterConfig::default()
    };
    let n = sim.gyro.len() as f64;
    let start = Instant::now();
    let (recon, cpu_s) = in_pool_timed(threads, || {
        if single {
            black_box_reconstruct(&sim, &config)
        } else {
            reconstruct_segmented(&sim.inputs(), &config).expect("runs")
        }
    });
    let wall_s = start.elapsed().as_secs_f64();
    println!(
        "bench-filter: {hours} h, {states} states, passes kept every {interval_s} s, {} on \
         {threads} thread(s): {} samples, {wall_s:.3} s wall, {:.0} samples/s, {:.3} µs/sample \
         wall{}",
        if single {
            "reconstruct"
        } else {
            "reconstruct_segmented"
        },
        sim.gyro.len(),
        n / wall_s,
        wall_s / n * 1e6,
        if threads == 1 {
            format!(", {:.3} µs/sample CPU", cpu_s / n * 1e6)
        } else {
            String::new()
        },
    );
    let angles: Vec<[f64; 3]> = recon
        .averaged
        .iter()
        .map(|e| [e.attitude.dec_rad, e.attitude.roll_rad, e.attitude.ra_rad])
        .collect();
    if let Ok(path) = std::env::var("GYROSTAR_BENCH_DUMP") {
        let bytes: Vec<u8> = angles
            .iter()
            .flatten()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        std::fs::write(&path, bytes).expect("dump written");
    }
    if let Ok(path) = std::env::var("GYROSTAR_BENCH_COMPARE") {
        let bytes = std::fs::read(&path).expect("dump read");
        let other: Vec<f64> = bytes
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
            .collect();
        assert_eq!(other.len(), angles.len() * 3, "not the same flight");
        let mut worst = [0.0f64; 3];
        for (new, old) in angles.iter().zip(other.chunks_exact(3)) {
            for a in 0..3 {
                let mut d = wrap_pi(new[a] - old[a]).abs();
                if a == 2 {
                    d *= new[0].cos();
                }
                worst[a] = worst[a].max(rad_to_arcsec(d));
            }
        }
        println!(
            "bench-filter: largest difference from {path}: dec {:.2e}″, roll {:.2e}″, \
             cross-dec {:.2e}″",
            worst[0], worst[1], worst[2]
        );
    }
}

/// 6 h flights: `reconstruct` on one thread against `reconstruct_segmented`.
fn speed() {
    // GYROSTAR_SPEED_STATES=3 or 6 runs one case only.
    let only = std::env::var("GYROSTAR_SPEED_STATES").ok();
    for bias_model in [
        BiasModel::None,
        BiasModel::RandomWalk {
            sigma_rad_s_per_sqrt_s: arcsec_to_rad(0.01),
        },
    ] {
        let states = if bias_model == BiasModel::None {
            "3"
        } else {
            "6"
        };
        if only.as_deref().is_some_and(|o| o != states) {
            continue;
        }
        let sim = simulate(&Scenario {
            duration_s: 6.0 * 3600.0,
            bias_model,
            seed: 0x6_0002,
            ..Scenario::default()
        });
        let n = sim.gyro.len() as f64;
        let config = FilterConfig {
            pass_output_interval_s: None,
            ..FilterConfig::default()
        };
        let start = Instant::now();
        // One thread: `reconstruct` runs its two passes in parallel when it can.
        let (sequential, sequential_cpu_s) =
            in_pool_timed(1, || reconstruct(&sim.inputs(), &config).expect("runs"));
        let sequential_s = start.elapsed().as_secs_f64();
        let start = Instant::now();
        let segmented = reconstruct_segmented(&sim.inputs(), &config).expect("runs");
        let segmented_s = start.elapsed().as_secs_f64();
        println!(
            "{bias_model:?}: sequential {:.0} ns/sample wall, {:.0} ns/sample CPU \
             (fwd + bwd + average, one thread), segmented {:.2} M samples/s wall on {} threads; \
             RMS {:.2}″ / {:.2}″",
            sequential_s / n * 1e9,
            sequential_cpu_s / n * 1e9,
            n / segmented_s / 1e6,
            rayon::current_num_threads(),
            pooled_throw_rms_arcsec(&sim, &sequential, 1),
            pooled_throw_rms_arcsec(&sim, &segmented, 1),
        );
    }
}

/// One prediction step of an `N`-state filter and one combination, ns each.
fn time_parts<const N: usize>(
    name: &str,
    steps: usize,
    model: &StepModel,
    fix: &StarCameraSolution,
    gyro: &[GyroSample],
) {
    // A converged state: updated every 40 s with a solution where it already is.
    let mut state = UkfState::<N>::from_fix(fix, arcsec_to_rad(30.0));
    let update = |state: &mut UkfState<N>| {
        let mut at = *fix;
        at.attitude = Attitude::new(state.x[2], state.x[0], state.x[1]);
        state.update(&at, None).expect("pd");
    };
    for k in 0..200_000 {
        state
            .predict(model, &gyro[k % gyro.len()].rate_rad_s, 0.01, 0.01)
            .expect("pd");
        if k % 4000 == 0 {
            update(&mut state);
        }
    }
    let start = Instant::now();
    for k in 0..steps {
        let reading = gyro[k % gyro.len()].rate_rad_s;
        black_box(&mut state)
            .predict(model, &reading, 0.01, 0.01)
            .expect("pd");
        if k % 4000 == 0 {
            update(&mut state);
        }
    }
    let predict_ns = start.elapsed().as_secs_f64() / steps as f64 * 1e9;
    let other = state;
    let start = Instant::now();
    for _ in 0..steps {
        black_box(combine(
            black_box(&state.x),
            &state.p,
            black_box(&other.x),
            &other.p,
        ));
    }
    let combine_ns = start.elapsed().as_secs_f64() / steps as f64 * 1e9;
    println!("{name}: predict {predict_ns:.0} ns, combine {combine_ns:.0} ns");
}

/// The timing of the parts: a prediction step and a combination.
fn parts() {
    let sim = simulate(&Scenario {
        duration_s: 100.0,
        ..Scenario::default()
    });
    let fix = sim.fixes[0];
    let config = FilterConfig::default();
    let steps = 1_000_000;
    let model3 = StepModel::new(&sim.model, &config, 3);
    let model6 = StepModel::new(&sim.model, &config, 6);
    time_parts::<3>("3 states", steps, &model3, &fix, &sim.gyro);
    time_parts::<6>("6 states", steps, &model6, &fix, &sim.gyro);
}

/// The timing of the step's pieces: `Trig::new` and `step_increments`.
fn step() {
    let steps = 10_000_000;
    let start = Instant::now();
    let mut acc = 0.0;
    for k in 0..steps {
        let x = k as f64 * 1e-7;
        let t = Trig::new(black_box(0.3 + x), black_box(0.2));
        acc += t.sin_dec;
    }
    black_box(acc);
    let trig_ns = start.elapsed().as_secs_f64() / steps as f64 * 1e9;
    let trig = Trig::new(0.3, 0.2);
    let start = Instant::now();
    for k in 0..steps {
        let x = k as f64 * 1e-12;
        let inc = step_increments(black_box(&trig), &Vector3::new(1e-4 + x, 2e-5, -3e-4));
        acc += inc[0];
    }
    black_box(acc);
    let step_ns = start.elapsed().as_secs_f64() / steps as f64 * 1e9;
    println!("Trig::new {trig_ns:.1} ns, step_increments {step_ns:.1} ns");
}
