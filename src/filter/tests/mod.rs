//! Tests of the filter on synthetic, in-memory flights ([`super::scan_flight`]: a smooth
//! scan-like motion propagated exactly at 100.16 Hz, ideal gyro readings
//! `body_rate_between(A_k, A_k+1)` through a gyro box, noise from named seeds, star-camera
//! fixes from the truth). The flight lives in the library, public, so that the filter's
//! benchmarks (`benches/filter.rs`) run on the same flight as these tests.

mod accuracy;
mod bank;
mod outliers;
mod passes;
mod robustness;
mod segments;

pub use super::scan_flight::*;

// What the tests' `use super::*` takes from here besides the flight.
use nalgebra::{Rotation3, Vector3};

use super::{BiasModel, Estimate, GyroSample, Reconstruction, StarCameraSolution};
use crate::model::attitude::Attitude;
use crate::model::time::{SENSOR_RATE_HZ, Timestamp};
use crate::model::units::{arcsec_to_rad, deg_to_rad, rad_to_arcsec, wrap_pi};
