//! gyrostar's integration tests: one binary, one module per area.

mod bad_input_cli;
mod bad_input_files;
mod bad_input_time;
mod boxes;
mod calibrate;
mod calibrate_joint;
mod camera_alignment;
mod campaign;
mod catalogue;
mod cli_info;
mod common;
mod cut_metadata;
mod doctor;
mod evaluate;
mod export;
mod fuzz;
mod golden;
#[cfg(feature = "dirfile")]
mod import_dirfile;
#[cfg(not(feature = "dirfile"))]
mod import_dirfile_absent;
mod import_foreign;
mod import_real;
mod import_ros2;
mod io_logs;
mod noise;
mod pointing;
mod rates;
mod realtime;
mod reconstruct;
mod simulate;
mod two_boxes;

/// Test support shared with the unit tests: eq. 2 fitted back to a series, on `rustfft`
/// and the crate's Levenberg–Marquardt, which it names by the library's own path
/// `crate::calib::lm` (hence the import).
#[path = "../../src/sim/noise/power_law.rs"]
mod power_law;
use gyrostar::calib;
