//! The reconstruction filter (paper §3): sigma points, the 6-state (or, without gyro
//! bias, 3-state) unscented Kalman filter, forward and backward passes and their
//! combination by inverse covariance. Pure: plain values in, plain values out.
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
//! bits on every build (tested). The forward and backward passes of a run go in parallel
//! ([`pass`]), segments too. `tools/bench-filter` and
//! `cargo bench --bench filter -- parts` (`benches/filter.rs`) measure it.

pub mod combine;
pub mod config;
pub mod error;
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
