//! `calibrate --fit camera-alignment`: camera 1's alignment to camera 0 from the flight.
//!
//! The box, as calibrated, is filtered with camera 0's solutions alone over the
//! calibration's windows (the forward and backward passes averaged); at each of camera 1's
//! solutions, camera 0's attitude is that estimate carried from the gyro sample before
//! the solution to its mid-exposure by the reading (the filter's own step), with the
//! estimate's σ's. Camera 1's solutions, in its own frame, are then fitted against those
//! attitudes ([`crate::calib::camera_alignment`]). The fitted angles become the config's
//! `camera_alignment_rad."1"`, so a reconstruction with `--camera both` uses them; the
//! report is the config's `camera_alignment_calibration`.
//!
//! Camera 0 is the reference: with `--fit camera-alignment` the box is calibrated on
//! camera 0 alone whatever `--camera` says (0 or both; 1 is refused), so camera 1's given
//! alignment, which this fit replaces, does not pull the box fit; `reconstruct --calibrate
//! --fit camera-alignment --camera both` then uses both cameras with the fitted alignment.

use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::calib::camera_alignment::{
    AlignmentFit, AlignmentPair, AlignmentSettings, camera_frame_covariance, fit_alignment,
};
use crate::error::{Error, Result};
use crate::filter::pass::{lagged_reading, seconds_between};
use crate::filter::step::step_attitude;
use crate::filter::{
    BiasEstimate, FilterInputs, GyroModel, GyroSample, Reconstruction, StarCameraSolution,
};
use crate::io::metadata::{Record, format_array, format_f64, star_camera_key};
use crate::io::topics::GyroBoxId;
use crate::model::time::Timestamp;
use crate::model::units::rad_to_arcsec;
use crate::pipeline::calibrate::plan_windows;
use crate::pipeline::config::{CameraChoice, ReconstructConfig, resolve_box_in};
use crate::pipeline::flight::{CameraSource, Flight};

/// The camera whose alignment is fitted (camera 0 is the reference).
pub const ALIGNED_CAMERA: u32 = 1;

/// What the alignment fit found, for the config and the `calibration` record.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraAlignmentReport {
    /// The camera fitted (1).
    pub camera: u32,
    /// The box whose gyros carried camera 0's attitude.
    pub gyro_box: String,
    /// The alignment given (config, else `instrument`), rad; `None` if neither gave one.
    pub given_rad: Option<[f64; 3]>,
    /// Fitted minus given, ″.
    pub change_arcsec: Option<[f64; 3]>,
    /// The fit.
    pub fit: AlignmentFit,
    /// Camera 1's solutions in the windows, and those with camera 0's estimate at their
    /// time (inside the gyro data).
    pub solutions: usize,
    pub solutions_with_estimate: usize,
    /// Seconds reading, and filtering and fitting.
    pub read_s: f64,
    pub fit_s: f64,
}

impl CameraAlignmentReport {
    /// Adds `star_camera.1.alignment_rad`, `…_sigma_rad`, `…_pairs` and `…_chi2_per_dof`
    /// to a `calibration` record.
    pub fn add_to(&self, record: &mut Record) {
        let key = |q: &str| star_camera_key(self.camera, q);
        record.insert(key("alignment_rad"), format_array(&self.fit.alignment_rad));
        record.insert(
            key("alignment_sigma_rad"),
            format_array(&self.fit.alignment_sigma_rad),
        );
        record.insert(key("alignment_pairs"), self.fit.pairs.to_string());
        record.insert(
            key("alignment_chi2_per_dof"),
            format_f64(self.fit.chi2 / self.fit.dof as f64),
        );
    }
}

/// Camera 1's solutions as the fit reads them; an error naming the file and topic if the
/// flight has none (checked before the box calibration, which takes longer).
pub fn require_aligned_camera(flight: &Flight) -> Result<CameraSource> {
    let aligned = CameraSource::own_frame(ALIGNED_CAMERA);
    if !flight.log().topics()?.contains(&aligned.topic) {
        return Err(Error::MissingTopic {
            path: flight.path().to_path_buf(),
            topic: aligned.topic,
            hint: "--fit camera-alignment fits camera 1 to camera 0".into(),
        });
    }
    Ok(aligned)
}

/// Fits camera 1's alignment with `gyro_box` as `config` describes it (module docs).
pub fn fit_camera_alignment(
    flight: &Flight,
    config: &ReconstructConfig,
    gyro_box: GyroBoxId,
) -> Result<CameraAlignmentReport> {
    let started = Instant::now();
    let (_, model) = resolve_box_in(flight, config, gyro_box)?;
    let gyro_topic = flight.gyro_topic(gyro_box)?;
    let reference = flight.camera_sources(config, CameraChoice::Zero)?;
    let aligned = require_aligned_camera(flight)?;
    let given_rad = config
        .camera_alignment_rad
        .get(&ALIGNED_CAMERA)
        .or(flight
            .instrument()
            .camera_alignment_rad
            .get(&ALIGNED_CAMERA))
        .copied();
    let settings = &config.calibrate;
    let plan = match flight.log().topic_time_bounds(gyro_topic) {
        Some((first, last)) => plan_windows(first, last, settings.max_data_s, settings.window_s),
        None => vec![(Timestamp::from_nanos(0), Timestamp::from_nanos(u64::MAX))],
    };
    let sigma_scale = config.filter.solution_sigma_scale;
    let (mut pairs, mut solutions) = (Vec::new(), 0);
    let mut read_s = 0.0;
    for &(start, end) in &plan {
        let reading = Instant::now();
        let gyro = flight.read_gyro(gyro_topic, (start, end))?;
        let (Some(first), Some(last)) = (gyro.first(), gyro.last()) else {
            continue;
        };
        let range = Some((first.t, last.t));
        let fixes = flight.read_solutions(&reference, range)?;
        let others = flight.read_solutions(std::slice::from_ref(&aligned), range)?;
        read_s += reading.elapsed().as_secs_f64();
        solutions += others.len();
        let inputs = FilterInputs {
            gyro: &gyro,
            fixes: &fixes,
            model: &model,
        };
        let recon = crate::filter::reconstruct_segmented(&inputs, &config.filter)?;
        for other in &others {
            if let Some(pair) = pair_at(&gyro, &model, &recon, other, sigma_scale) {
                pairs.push(pair);
            }
        }
    }
    let fit = fit_alignment(&pairs, given_rad, &AlignmentSettings::default())?;
    let change_arcsec =
        given_rad.map(|g| [0, 1, 2].map(|i| rad_to_arcsec(fit.alignment_rad[i] - g[i])));
    Ok(CameraAlignmentReport {
        camera: ALIGNED_CAMERA,
        gyro_box: gyro_box.letter().into(),
        given_rad,
        change_arcsec,
        fit,
        solutions,
        solutions_with_estimate: pairs.len(),
        read_s,
        fit_s: started.elapsed().as_secs_f64() - read_s,
    })
}

/// Camera 0's estimate carried to `solution`'s time, paired with it; `None` outside the
/// estimates (or exactly past the last sample).
fn pair_at(
    gyro: &[GyroSample],
    model: &GyroModel,
    recon: &Reconstruction,
    solution: &StarCameraSolution,
    sigma_scale: f64,
) -> Option<AlignmentPair> {
    let estimates = &recon.averaged;
    let i = estimates
        .partition_point(|e| e.t <= solution.t)
        .checked_sub(1)?;
    let estimate = &estimates[i];
    let k = estimate.sample;
    if k + 1 >= gyro.len() {
        return None;
    }
    let lag_ns = (model.readout_lag_s * 1e9).round() as i64;
    let bias = bias_at(&recon.bias_forward, &recon.bias_backward, estimate.t);
    let omega = model.camera_from_gyro_scaled * (lagged_reading(gyro, k, lag_ns) - bias);
    let attitude = step_attitude(
        &estimate.attitude,
        &(omega * seconds_between(estimate.t, solution.t)),
    );
    Some(AlignmentPair {
        t: solution.t,
        camera0: attitude,
        camera0_covariance: camera_frame_covariance(
            &attitude,
            estimate.sigma_ra_rad,
            estimate.sigma_dec_rad,
            estimate.sigma_roll_rad,
        ),
        camera1: solution.attitude,
        camera1_covariance: camera_frame_covariance(
            &solution.attitude,
            solution.sigma_ra_rad * sigma_scale,
            solution.sigma_dec_rad * sigma_scale,
            solution.sigma_roll_rad * sigma_scale,
        ),
    })
}

/// The mean of the forward and backward bias estimates nearest `t` (either alone where
/// the other has none; zero with neither).
fn bias_at(
    forward: &[BiasEstimate],
    backward: &[BiasEstimate],
    t: Timestamp,
) -> nalgebra::Vector3<f64> {
    let nearest = |estimates: &[BiasEstimate]| {
        let i = estimates.partition_point(|b| b.t <= t);
        [i.checked_sub(1), (i < estimates.len()).then_some(i)]
            .into_iter()
            .flatten()
            .min_by_key(|&j| estimates[j].t.as_nanos().abs_diff(t.as_nanos()))
            .map(|j| estimates[j].bias_rad_s)
    };
    match (nearest(forward), nearest(backward)) {
        (Some(f), Some(b)) => (f + b) / 2.0,
        (Some(x), None) | (None, Some(x)) => x,
        (None, None) => nalgebra::Vector3::zeros(),
    }
}
