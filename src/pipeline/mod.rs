//! The pipeline: what each command does, as library functions that take validated
//! options (built from a config and the command's flags, never from clap types) and
//! return values. Writing a result to a file is its own step. The commands, the demo,
//! the golden tests and the benchmarks all call these, so what is tested and measured is
//! what ships.
//!
//! - [`flight`]: a flight log opened once, its records checked, its streams read as
//!   validated domain values a span at a time;
//! - [`config`]: the reconstruction config and its resolution into the filter's model;
//! - [`reconstruct`](mod@reconstruct): the segmented forward/backward filter over a flight;
//! - [`reconstruction_log`]: a reconstruction written as MCAP, streamed;
//! - [`calibrate`](mod@calibrate): the orientation-angle fit over a flight;
//! - [`realtime`](mod@realtime): the causal in-flight estimate over a flight, and its report;
//! - [`simulate`](mod@simulate): a simulated flight written as MCAP;
//! - [`allan`](mod@allan): the Allan deviation of gyro channels;
//! - [`evaluate`](mod@evaluate): the paper's three methods on a reconstruction, and their outputs;
//! - [`example`]: the deterministic format-example log;
//! - [`doctor`](mod@doctor): a log's checks, with a progress bar;
//! - [`export`](mod@export): a log's JSON channels as Parquet, CSV or NDJSON tables;
//! - [`import`](mod@import): a team's own recording (CSV, dirfile, ROS 2) as a flight log;
//! - [`cut`](mod@cut): a copy of a log with some topics and a span, or with a metadata
//!   record set, every other record and attachment kept;
//! - [`pointing`](mod@pointing): every detector at its own sample times, as Parquet;
//! - [`campaign`](mod@campaign): Monte-Carlo campaigns over settings and seeds, run here
//!   or as a Slurm job array, merged into one table;
//! - [`progress`]: the progress bar of long steps.

pub mod allan;
pub mod boxes;
pub mod calibrate;
pub mod calibrate_joint;
pub mod camera_alignment;
pub mod campaign;
pub mod config;
pub mod cut;
pub mod doctor;
pub mod evaluate;
pub mod example;
pub mod export;
pub mod flight;
pub mod import;
pub mod pointing;
pub mod progress;
pub mod realtime;
pub mod reconstruct;
pub mod reconstruction_log;
pub mod simulate;

pub use crate::calib::CalibrationReport;
pub use calibrate::{Fitted, calibrate};
pub use calibrate_joint::calibrate_boxes;
pub use config::{CameraChoice, FitExtra, GyroChoice, ReconstructConfig, ResolvedBox, resolve_box};
pub use flight::Flight;
pub use reconstruct::{ReconstructOptions, Summary, reconstruct, reconstruct_in_memory};
pub use reconstruction_log::write_reconstruction;

/// The worker pool of a command's `--threads` (`None`: all cores). Output never depends on it.
pub fn thread_pool(threads: Option<usize>) -> crate::Result<rayon::ThreadPool> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads.unwrap_or(0))
        .build()
        .map_err(|e| crate::Error::Config {
            field: "--threads".into(),
            reason: e.to_string(),
        })
}
