//! # gyrostar
//!
//! Reconstructs where a telescope pointed from gyroscopes and star cameras, after the
//! EBEX pointing paper, with every input and output an MCAP log.
//!
//! The conventions in short (the full page is `docs/conventions.md` of the project's
//! shared docs, mirrored in `docs/channels.md`):
//! - the attitude is `equatorial_from_camera = A(ra, dec, roll) = Rz(ra)·Rz(−90°)·Rx(dec)·Ry(roll)`,
//!   the camera boresight is `y_C`, image-up is `z_C`;
//! - body rates are camera-frame angular velocities, `skew(ω) = Aᵀ·dA/dt` (paper eq. 1);
//! - a gyro box reads `g = k ∘ (M·Rᵀ·ω_C) + b + n`, so `ω_C = R·O·((g − b)/k)`;
//! - time is integer nanoseconds since the Unix epoch ([`model::time::Timestamp`]);
//! - messages carry SI units with the unit in the field name.
//!
//! Module map, in layers that look only down (`docs/architecture.md`):
//! `model` ← `io` ← `sim`, `filter`, `calib`, `eval`, `realtime` ← `pipeline` ← `cli`.
//! - [`model`]: time, units, attitude, kinematics (eq. 1), gyro geometry, astronomy, the
//!   sensors' readings as domain values — plain numbers;
//! - [`io`]: message wire types, schemas, topics, records, the MCAP writer and readers,
//!   the one validated conversion of each input message into its domain value, and the
//!   audit of a channel's log times in file order;
//! - [`sim`]: the simulated flight (parent pointing, gyros, star cameras, coarse sensors);
//! - [`filter`]: the UKF, its forward/backward passes and average, the segment planner;
//! - [`calib`]: the Levenberg–Marquardt fit of the orientation angles, and its report;
//! - [`eval`]: the paper's three methods and appendix theory, Allan deviation, figures;
//! - [`realtime`]: the causal in-flight estimate from all sensors;
//! - [`pipeline`]: what the commands do, over validated options;
//! - [`cli`]: one module per subcommand: arguments and printing.

pub mod calib;
pub mod cli;
pub mod error;
pub mod eval;
pub mod filter;
pub mod import;
pub mod io;
pub mod model;
pub mod pipeline;
pub mod pointing;
pub mod realtime;
pub mod sim;
pub mod validate;

pub use error::{Error, Result};
