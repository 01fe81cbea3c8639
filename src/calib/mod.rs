//! The gyro-orientation calibration (paper §3 "Least squares optimizer", §4, §7): a
//! Levenberg–Marquardt fit of a gyro box's three misalignment and three rotation angles
//! (optionally its gains and readout lag) to the filter's own metric — every star-camera
//! solution minus the forward and the backward prediction before that solution's update,
//! `Σ νᵀ·S⁻¹·ν` over the flight. Pure: plain values in, plain values out.
//!
//! - [`params`]: the parameters and `∂(R·O·diag(1/k))/∂p` in closed form;
//! - [`sensitivity`]: the filter's passes carrying `∂x/∂p`, so that one pass gives the
//!   residuals and their Jacobian;
//! - [`problem`]: the metric over windows of a flight, passes in parallel;
//! - [`first_guess`]: Wahba's problem on star-camera rotations against integrated gyro
//!   rotations, the start for large rotation angles;
//! - [`lm`]: the bounded Levenberg–Marquardt;
//! - [`uncertainty`]: σ's, correlations, and which directions the motion leaves unseen;
//! - [`fit`]: the whole calibration ([`calibrate`]);
//! - [`config`]: the settings (the one serde type);
//! - [`white_level`]: each gyro's white-noise density from its own spectrum;
//! - [`noise_fit`]: the filter's noise model by maximum likelihood of its innovations.
//! - [`camera_alignment`]: camera 1's alignment to camera 0, from its solutions against
//!   camera 0's attitude.
//! - [`relative`]: box B against box A (`--gyro-box both`): the linear fit of its
//!   matrix, its angles, gains and lag.
//!
//! **Why one pass per iteration.** A residual at solution i depends on the angles through
//! the whole stretch of gyro data the pass has integrated before it, so finite
//! differences cost one pass per parameter (seven per iteration for six angles). The
//! passes here propagate the sensitivities alongside the state instead, for a fraction of
//! a pass's cost (`BENCHMARKS.md`: ~0.7 µs per sample and pass with them).

pub mod camera_alignment;
pub mod config;
pub mod error;
pub mod first_guess;
pub mod fit;
pub mod lm;
pub mod noise_fit;
pub mod params;
pub mod problem;
pub mod relative;
pub mod relative_report;
pub mod report;
pub mod sensitivity;
pub mod uncertainty;
pub mod white_level;

#[cfg(test)]
mod tests;

pub use config::{CalibConfig, FirstGuessKind};
pub use error::CalibError;
pub use fit::{Calibration, MotionAxis, calibrate, orientation_error};
pub use lm::Termination;
pub use params::{BoxParams, Param};
pub use problem::{NoiseModel, Window};
pub use relative_report::RelativeCalibrationReport;
pub use report::CalibrationReport;
