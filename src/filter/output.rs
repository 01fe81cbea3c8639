//! What a reconstruction returns: per-sample estimates, the passes, the biases, the
//! residuals at every solution considered, the gaps and rejections, and counts.

use nalgebra::Vector3;

use crate::model::attitude::Attitude;
use crate::model::time::Timestamp;

/// An attitude estimate at one gyro sample. The angles are Euler angles (singular at
/// dec = ±90°); ra ∈ [0, 2π), roll ∈ [−π, π).
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Estimate {
    /// The gyro sample's time.
    pub t: Timestamp,
    /// Index of the gyro sample in the input slice.
    pub sample: usize,
    /// The estimated attitude.
    pub attitude: Attitude,
    /// σ of ra itself (not multiplied by cos dec).
    pub sigma_ra_rad: f64,
    /// σ of dec.
    pub sigma_dec_rad: f64,
    /// σ of roll.
    pub sigma_roll_rad: f64,
}

/// A bias estimate (gyro axes and units: what is subtracted from the reading).
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct BiasEstimate {
    /// The gyro sample's time.
    pub t: Timestamp,
    /// The bias of gyros 1, 2, 3.
    pub bias_rad_s: Vector3<f64>,
    /// Their σ's.
    pub sigma_rad_s: Vector3<f64>,
}

/// A solution minus a pass's prediction before that solution's update, on the sky.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct SkyInnovation {
    /// Dec difference.
    pub ddec_rad: f64,
    /// Cross-dec difference, `Δra·cos(dec)` (dec of the prediction), Δra wrapped.
    pub dxdec_rad: f64,
    /// Roll difference, wrapped.
    pub droll_rad: f64,
    /// σ of `ddec` from the innovation covariance S (prediction and solution σ's).
    pub sigma_ddec_rad: f64,
    /// σ of `dxdec` from S, `σ_Δra·cos(dec)`.
    pub sigma_dxdec_rad: f64,
    /// σ of `droll` from S.
    pub sigma_droll_rad: f64,
    /// `νᵀ·S⁻¹·ν` (3 degrees of freedom).
    pub chi2: f64,
    /// `ln det S` (with `chi2`, the innovation's Gaussian log-likelihood).
    pub log_det_s: f64,
    /// Whether this pass's gate refused the solution.
    pub rejected: bool,
}

/// One star-camera solution the filter considered.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Residual {
    /// Mid-exposure time.
    pub t: Timestamp,
    /// The camera.
    pub camera: u32,
    /// Time since the previous used solution of the same run (`None` if none).
    pub dt_prev_s: Option<f64>,
    /// Time to the next used solution of the same run (`None` if none).
    pub dt_next_s: Option<f64>,
    /// Rejected by either pass's gate (so not used by both).
    pub rejected: bool,
    /// Solution minus the forward prediction before its update; `None` where the
    /// solution started the forward pass.
    pub fwd: Option<SkyInnovation>,
    /// Solution minus the backward prediction before its update; `None` where the
    /// solution started the backward pass.
    pub bwd: Option<SkyInnovation>,
}

/// Which pass.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum Pass {
    /// Forward in time.
    Forward,
    /// Backward in time.
    Backward,
}

/// A solution refused by a pass's innovation gate.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Rejection {
    /// Mid-exposure time.
    pub t: Timestamp,
    /// The camera.
    pub camera: u32,
    /// The pass that refused it.
    pub pass: Pass,
    /// Its χ².
    pub chi2: f64,
    /// The gate it exceeded.
    pub gate_chi2: f64,
}

/// A gyro step longer than the gap limit.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Gap {
    /// The sample before the gap.
    pub start: Timestamp,
    /// The sample after it.
    pub end: Timestamp,
    /// `end − start`.
    pub duration_s: f64,
    /// Longer than the hard limit: the filter restarted on the far side.
    pub restarted: bool,
}

/// Counts.
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq)]
pub struct Stats {
    /// Gyro samples read.
    pub gyro_samples: usize,
    /// Samples with an averaged estimate.
    pub estimated_samples: usize,
    /// Prediction steps run, both passes (a step split at a solution counts once per part;
    /// segment margins included).
    pub steps: usize,
    /// Solutions given.
    pub solutions: usize,
    /// Solutions within a run of gyro data (considered).
    pub solutions_considered: usize,
    /// Considered and used by both passes.
    pub solutions_used: usize,
    /// Gate rejections, both passes.
    pub rejections: usize,
    /// Runs of gyro data between hard gaps.
    pub runs: usize,
    /// Solutions excluded by the outlier consensus (reported as rejected; segment
    /// margins included).
    pub excluded: usize,
    /// Re-runs of a run's passes by the consensus (segment margins included): 0 when no
    /// trusted prediction rejected anything.
    pub consensus_reruns: usize,
}

/// A reconstruction.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Reconstruction {
    /// Forward and backward combined at every sample that has either.
    pub averaged: Vec<Estimate>,
    /// The forward pass (after the updates at that sample), decimated by the config.
    pub forward: Vec<Estimate>,
    /// The backward pass (before the updates at that sample), decimated by the config.
    pub backward: Vec<Estimate>,
    /// Forward bias estimates (6-state filter), decimated.
    pub bias_forward: Vec<BiasEstimate>,
    /// Backward bias estimates, sign flipped back to `+b`, decimated.
    pub bias_backward: Vec<BiasEstimate>,
    /// One per solution considered, in time order.
    pub residuals: Vec<Residual>,
    /// Gyro gaps longer than the gap limit.
    pub gaps: Vec<Gap>,
    /// Gate rejections.
    pub rejections: Vec<Rejection>,
    /// Counts.
    pub stats: Stats,
}

/// `destination.extend(source)`, but taking `source` whole when `destination` is empty (the
/// outputs run to millions of estimates: no copy where none is needed).
pub(crate) fn append_vec<T>(destination: &mut Vec<T>, source: Vec<T>) {
    if destination.is_empty() {
        *destination = source;
    } else {
        destination.extend(source);
    }
}

impl Reconstruction {
    /// Appends `other` (a later span of the same flight): its estimates after these, its
    /// counts of steps, exclusions and consensus re-runs added.
    pub fn append(&mut self, other: Reconstruction) {
        append_vec(&mut self.averaged, other.averaged);
        append_vec(&mut self.forward, other.forward);
        append_vec(&mut self.backward, other.backward);
        append_vec(&mut self.bias_forward, other.bias_forward);
        append_vec(&mut self.bias_backward, other.bias_backward);
        append_vec(&mut self.residuals, other.residuals);
        append_vec(&mut self.gaps, other.gaps);
        append_vec(&mut self.rejections, other.rejections);
        self.stats.steps += other.stats.steps;
        self.stats.excluded += other.stats.excluded;
        self.stats.consensus_reruns += other.stats.consensus_reruns;
    }
}
