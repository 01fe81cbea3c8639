//! `doctor` with a progress bar: [`crate::io::doctor::diagnose`] over the file's chunks,
//! the bar drawn on stderr as they are checked.

use std::path::Path;
use std::sync::Mutex;

use crate::error::Result;
use crate::io::doctor::{DoctorReport, diagnose};
use crate::pipeline::progress::Progress;

/// Checks the log at `path`, with a progress bar when `show_progress` (and stderr is a
/// terminal).
pub fn doctor(path: &Path, show_progress: bool) -> Result<DoctorReport> {
    let bar = Mutex::new(Progress::counting("doctor", "chunks", show_progress));
    let report = diagnose(path, &|done, total| {
        if let Ok(mut bar) = bar.lock() {
            bar.update(done, total);
        }
    });
    if let Ok(mut bar) = bar.lock() {
        bar.finish();
    }
    report
}
