//! A flight's inputs in memory, and their replay through the estimator in the order the
//! flight computer would have had them: at each gyro sample, first every GPS fix and
//! coarse reading logged up to it and every star-camera solution *published* up to it,
//! then the sample itself.

use crate::model::astro::Observer;
use crate::model::sensor::StarCameraSolution;
use crate::model::sensor::{CoarseReading, CoarseSensorKind};
use crate::model::time::Timestamp;
use crate::realtime::estimator::RealtimeEstimator;

/// Everything the estimator reads, each list in time order (solutions by publish time).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FlightInputs {
    /// The gyro box's readings, rad/s.
    pub gyro: Vec<(Timestamp, [f64; 3])>,
    /// Coarse readings.
    pub coarse: Vec<(Timestamp, CoarseSensorKind, CoarseReading)>,
    /// GPS fixes.
    pub gps: Vec<(Timestamp, Observer)>,
    /// Star-camera solutions, by publish time.
    pub star: Vec<StarCameraSolution>,
}

impl FlightInputs {
    /// Puts every list in time order (stable: equal times keep their order).
    pub fn sort(&mut self) {
        self.gyro.sort_by_key(|(t, _)| *t);
        self.coarse.sort_by_key(|(t, _, _)| *t);
        self.gps.sort_by_key(|(t, _)| *t);
        self.star.sort_by_key(|f| f.publish_time);
    }

    /// What the flight computer had at `t`: every input up to it (solutions published
    /// up to it).
    pub fn truncated_at(&self, t: Timestamp) -> FlightInputs {
        FlightInputs {
            gyro: self
                .gyro
                .iter()
                .filter(|(ti, _)| *ti <= t)
                .copied()
                .collect(),
            coarse: self
                .coarse
                .iter()
                .filter(|(ti, _, _)| *ti <= t)
                .copied()
                .collect(),
            gps: self
                .gps
                .iter()
                .filter(|(ti, _)| *ti <= t)
                .copied()
                .collect(),
            star: self
                .star
                .iter()
                .filter(|f| f.publish_time <= t)
                .copied()
                .collect(),
        }
    }

    /// The inputs without GPS fixes in `[from, to]` (a dropout).
    pub fn without_gps_between(&self, from: Timestamp, to: Timestamp) -> FlightInputs {
        FlightInputs {
            gps: self
                .gps
                .iter()
                .filter(|(t, _)| *t < from || *t > to)
                .copied()
                .collect(),
            ..self.clone()
        }
    }
}

/// Feeds `inputs` through `estimator` sample by sample (the lists in time order, see
/// [`FlightInputs::sort`]) and calls `visit` after every sample with the estimator,
/// whose [`estimate`](RealtimeEstimator::estimate) is that sample's.
pub fn replay<E>(
    inputs: &FlightInputs,
    estimator: &mut RealtimeEstimator,
    mut visit: impl FnMut(&RealtimeEstimator) -> Result<(), E>,
) -> Result<(), E> {
    let (mut c, mut g, mut s) = (0, 0, 0);
    for &(t, rate_rad_s) in &inputs.gyro {
        while let Some(&(tg, observer)) = inputs.gps.get(g).filter(|(tg, _)| *tg <= t) {
            estimator.push_gps(tg, observer);
            g += 1;
        }
        while let Some(&(tc, kind, reading)) = inputs.coarse.get(c).filter(|(tc, _, _)| *tc <= t) {
            estimator.push_coarse(tc, kind, reading);
            c += 1;
        }
        while let Some(fix) = inputs.star.get(s).filter(|f| f.publish_time <= t) {
            estimator.push_star_camera(*fix);
            s += 1;
        }
        estimator.step(t, rate_rad_s);
        visit(estimator)?;
    }
    Ok(())
}
