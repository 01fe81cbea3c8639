//! Pointing for the map-maker: every detector at its own sample times.
//!
//! The reconstruction holds the attitude at the gyro sample times. A detector's sample
//! time is moved to the gyro clock by a [`ClockModel`], the attitude there is
//! interpolated on SO(3) ([`series`], [`crate::model::interpolate`]), and each detector
//! of the [`focal_plane`] is projected on the sky ([`project`]): RA, Dec, the
//! polarisation angle ψ (IAU: from north through east) and their σ's. [`compute_block`]
//! does one block of times, in parallel and in order, so that the command streams a
//! flight of any length in constant memory.

pub mod focal_plane;
pub mod project;
pub mod series;

use nalgebra::UnitQuaternion;
use rayon::prelude::*;

use crate::model::interpolate::Interpolation;
use focal_plane::{FocalPlane, telescope_from_toast};
use project::SampleFrame;
use series::{At, AttitudeSeries};

/// From the detector clock to the gyro clock:
/// `t_gyro = t_ref + rate·(t_det − t_ref) + offset`, with `t_ref` the reference time
/// (the first detector time unless given), all in ns since the Unix epoch.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClockModel {
    pub offset_s: f64,
    pub rate: f64,
    pub reference_ns: Option<i64>,
}

impl Default for ClockModel {
    fn default() -> Self {
        ClockModel {
            offset_s: 0.0,
            rate: 1.0,
            reference_ns: None,
        }
    }
}

impl ClockModel {
    /// The gyro time of the detector time `t_det`, with `reference` the reference time.
    pub fn gyro_time(&self, t_det: i64, reference: i64) -> i64 {
        let since = (t_det - reference) as f64;
        // The large part exactly, the rate's small correction and the offset in f64.
        let correction = (self.rate - 1.0) * since + self.offset_s * 1e9;
        t_det + correction.round() as i64
    }
}

/// What is written per detector and sample, as columns.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DetectorColumns {
    pub t_ns: Vec<i64>,
    /// The detector's index in the focal plane.
    pub detector: Vec<u32>,
    pub ra_rad: Vec<f64>,
    pub dec_rad: Vec<f64>,
    pub psi_rad: Vec<f64>,
    pub sigma_ra_rad: Vec<f64>,
    pub sigma_dec_rad: Vec<f64>,
    pub sigma_psi_rad: Vec<f64>,
}

/// The boresight per sample as a quaternion in TOAST's convention: `[x, y, z, w]` of
/// the rotation from the boresight's TOAST frame (z the line of sight, x image-up) to
/// the equatorial frame; with the attitude's σ's.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct QuaternionColumns {
    pub t_ns: Vec<i64>,
    pub q: [Vec<f64>; 4],
    pub sigma_ra_rad: Vec<f64>,
    pub sigma_dec_rad: Vec<f64>,
    pub sigma_roll_rad: Vec<f64>,
}

/// The rows of one block and the times left out.
#[derive(Clone, Debug, Default)]
pub struct Block<C> {
    pub columns: C,
    /// Times outside the series (before its first or after its last sample).
    pub outside: u64,
    /// Times in a gap of the series.
    pub in_gap: u64,
    /// The first time left out, if any (detector clock).
    pub first_left_out: Option<i64>,
}

/// Times per parallel task.
const TASK_TIMES: usize = 2048;

/// The attitude at each of `times` (gyro clock), in order, in parallel.
fn attitudes_at(series: &AttitudeSeries, gyro_times: &[i64], method: Interpolation) -> Vec<At> {
    gyro_times
        .par_chunks(TASK_TIMES)
        .flat_map_iter(|chunk| {
            let mut hint = 0;
            chunk
                .iter()
                .map(move |&t| series.at(t, method, &mut hint))
                .collect::<Vec<_>>()
        })
        .collect()
}

/// Counts a time left out: outside `bounds` (the whole series' first and last sample
/// times, gyro clock), or in a gap (a window without samples about it is one too).
fn tally<C>(block: &mut Block<C>, at: &At, t_det: i64, t_gyro: i64, bounds: (i64, i64)) {
    match at {
        At::Attitude(..) => return,
        _ if t_gyro < bounds.0 || t_gyro > bounds.1 => block.outside += 1,
        _ => block.in_gap += 1,
    }
    block.first_left_out.get_or_insert(t_det);
}

/// Every detector at each of `times` (detector clock): rows time-major, the detectors
/// in the focal plane's order at each time, in consecutive parts (one per parallel task).
pub fn compute_block(
    series: &AttitudeSeries,
    plane: &FocalPlane,
    times: &[i64],
    gyro_times: &[i64],
    method: Interpolation,
    bounds: (i64, i64),
) -> Block<Vec<DetectorColumns>> {
    let attitudes = attitudes_at(series, gyro_times, method);
    let n_det = plane.detectors.len();
    let parts: Vec<DetectorColumns> = times
        .par_chunks(TASK_TIMES)
        .zip(attitudes.par_chunks(TASK_TIMES))
        .map(|(times, attitudes)| {
            let mut c = DetectorColumns::default();
            let rows = times.len() * n_det;
            c.t_ns.reserve(rows);
            c.detector.reserve(rows);
            for v in [
                &mut c.ra_rad,
                &mut c.dec_rad,
                &mut c.psi_rad,
                &mut c.sigma_ra_rad,
                &mut c.sigma_dec_rad,
                &mut c.sigma_psi_rad,
            ] {
                v.reserve(rows);
            }
            for (&t, at) in times.iter().zip(attitudes) {
                let At::Attitude(q, sigma) = at else { continue };
                let frame = SampleFrame::new(*q.to_rotation_matrix().matrix(), *sigma);
                for (i, det) in plane.detectors.iter().enumerate() {
                    let p = frame.project(det);
                    c.t_ns.push(t);
                    c.detector.push(i as u32);
                    c.ra_rad.push(p.ra_rad);
                    c.dec_rad.push(p.dec_rad);
                    c.psi_rad.push(p.psi_rad);
                    c.sigma_ra_rad.push(p.sigma_ra_rad);
                    c.sigma_dec_rad.push(p.sigma_dec_rad);
                    c.sigma_psi_rad.push(p.sigma_psi_rad);
                }
            }
            c
        })
        .collect();
    let mut block: Block<Vec<DetectorColumns>> = Block::default();
    for ((&t, &t_gyro), at) in times.iter().zip(gyro_times).zip(&attitudes) {
        tally(&mut block, at, t, t_gyro, bounds);
    }
    block.columns = parts;
    block
}

/// The boresight's TOAST quaternion at each of `times` (detector clock).
pub fn compute_quaternions(
    series: &AttitudeSeries,
    plane: &FocalPlane,
    times: &[i64],
    gyro_times: &[i64],
    method: Interpolation,
    bounds: (i64, i64),
) -> Block<QuaternionColumns> {
    let attitudes = attitudes_at(series, gyro_times, method);
    let camera_from_toast = UnitQuaternion::from_rotation_matrix(
        &(plane.camera_from_telescope * telescope_from_toast()),
    );
    let mut block: Block<QuaternionColumns> = Block::default();
    for ((&t, &t_gyro), at) in times.iter().zip(gyro_times).zip(&attitudes) {
        tally(&mut block, at, t, t_gyro, bounds);
        let At::Attitude(q, sigma) = at else { continue };
        let mut toast = q * camera_from_toast;
        if toast.w < 0.0 {
            toast = UnitQuaternion::new_unchecked(-toast.into_inner());
        }
        let c = &mut block.columns;
        c.t_ns.push(t);
        for (column, v) in c.q.iter_mut().zip([toast.i, toast.j, toast.k, toast.w]) {
            column.push(v);
        }
        c.sigma_ra_rad.push(sigma[0]);
        c.sigma_dec_rad.push(sigma[1]);
        c.sigma_roll_rad.push(sigma[2]);
    }
    block
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_clock_model_is_an_offset_and_a_rate_about_the_reference() {
        let clock = ClockModel {
            offset_s: 0.25,
            rate: 1.0 + 1e-6,
            reference_ns: None,
        };
        let t0 = 1_356_998_400_000_000_000;
        assert_eq!(clock.gyro_time(t0, t0), t0 + 250_000_000);
        // 1000 s later the rate has added 1 ms.
        let later = t0 + 1_000_000_000_000;
        assert_eq!(clock.gyro_time(later, t0), later + 250_000_000 + 1_000_000);
        assert_eq!(ClockModel::default().gyro_time(later, t0), later);
    }
}
