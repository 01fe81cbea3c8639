//! The reconstruction filter (paper §3): sigma points, the 6-state (or, without gyro
//! bias, 3-state) unscented Kalman filter, forward and backward passes and their
//! combination by inverse covariance. Pure: plain values in, plain values out.
//!
//! **The power-law bias** ([`BiasBank`]): eq. 2's bias is a 1/f^α process, not the
//! paper's random walk, so the state can carry per gyro a bank of Gauss–Markov members
//! whose sum follows the power law ([`crate::model::power_law`]) — 24 states for the
//! power law, up to 75 for the simulator's own bank (the oracle). The rates see only the
//! summed bias, so the prediction takes the unscented transform of the 6 numbers that
//! matter (angles and summed bias: Morelande and Ristic's reduced sigma-point filter, the
//! same 13 points as the paper's filter), carries the members by their regression on
//! those 6, and steps each member's own Ornstein–Uhlenbeck law exactly. The members with
//! τ below `bank_split_tau_s` are white-like on the solutions' time scale; the average
//! keeps only their sum, and removes one of the two copies of their stationary prior that
//! the two passes carry ([`combine`]).
//!
//! - [`inputs`]: gyro samples, star-camera solutions, the gyro model, and their checks;
//! - [`config`]: the settings (the one serde type);
//! - [`step`]: the exact step `A·exp(skew(ω·dt))` in Euler-angle increments;
//! - [`sigma_points`]: weights and the Cholesky factor;
//! - [`ukf`]: prediction and update;
//! - [`pass`]: the forward and backward passes over a run, and why no solution is counted
//!   twice;
//! - [`combine`]: the inverse-covariance average;
//! - [`reconstruct`](mod@reconstruct): gaps, runs, residuals of one span;
//! - [`segments`](mod@segments): the flight cut into segments filtered in parallel, the
//!   planner the commands ship.
//!
//! The state is Euler angles, singular at dec = ±90°: the filter is not meant for
//! pointings within a few degrees of a celestial pole (the step falls back to rotation
//! matrices beyond |dec| ≈ 84°, but ra and roll themselves lose meaning there).
//!
//! **Each solution counted once.** The average at gyro sample `k` combines the forward
//! estimate after the updates at `t ≤ t_k` with the backward *prediction* from the
//! solutions at `t > t_k` ([`pass`]).
//!
//! **Speed** (2-core Xeon at 2.6 GHz, CPU time of one thread, forward + backward +
//! average per gyro sample): ~0.5 µs with 3 states, ~0.95 µs with 6 (callgrind, AVX2
//! build: ~3.3 k and ~6.0 k instructions per sample). The 7 or 13 exact sigma-point steps
//! run as vector lanes ([`step::PointBatch`]); the prediction is compiled for the
//! baseline (SSE2), AVX2 and AVX-512F and the build is picked at run time — the same IEEE
//! operations in the same order (Rust never fuses a multiply and an add), so the same
//! bits on every build (tested). The bias bank costs about 4× the 6-state time per
//! sample (its covariance is 24×24; BENCHMARKS.md). The forward and backward passes of a run go in parallel
//! ([`pass`]), segments too. `tools/bench-filter` and
//! `cargo bench --bench filter -- parts` (`benches/filter.rs`) measure it.

pub mod combine;
pub mod config;
pub mod error;
pub mod fusion;
pub mod inputs;
pub mod output;
pub mod pass;
pub mod reconstruct;
pub mod scan_flight;
pub mod segments;
pub mod sigma_points;
pub mod step;
pub mod ukf;

#[cfg(test)]
mod tests;

pub use config::{Combination, FilterConfig};
pub use error::FilterError;
pub use inputs::{BiasBank, BiasModel, FilterInputs, GyroModel, GyroSample, StarCameraSolution};
pub use output::{
    BiasEstimate, Estimate, Gap, Pass, Reconstruction, Rejection, Residual, SkyInnovation, Stats,
};
pub use reconstruct::{dead_reckon, forward_innovations, reconstruct};
pub use segments::{Segment, core_of, reconstruct_segment, reconstruct_segmented, segments};
