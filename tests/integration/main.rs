//! gyrostar's integration tests: one binary, one module per area.

mod calibrate;
mod catalogue;
mod cli_info;
mod common;
mod evaluate;
mod golden;
mod io_logs;
mod realtime;
mod reconstruct;
mod simulate;
