//! `calibrate --gyro-box both`: the twelve orientation angles of the two boxes (and their
//! gains and lags with `--fit`).

use crate::error::{Error, Result};
use crate::pipeline::calibrate::{Fitted, calibrate};
use crate::pipeline::config::{CameraChoice, GyroChoice, ReconstructConfig};
use crate::pipeline::flight::Flight;

/// What `calibrate` and `reconstruct --calibrate` do for one box or both.
pub fn calibrate_boxes(
    flight: &Flight,
    config: &ReconstructConfig,
    boxes: GyroChoice,
    camera: CameraChoice,
) -> Result<Fitted> {
    match boxes {
        GyroChoice::One(id) => calibrate(flight, config, id, camera),
        GyroChoice::Both => Err(Error::Config {
            field: "gyro_box".into(),
            reason: "the joint calibration is being built".into(),
        }),
    }
}
