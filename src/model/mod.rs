//! The numeric core: time, units, frames and attitude, kinematics (paper eq. 1) and the
//! gyro geometry. Plain values in, plain values out: nothing here touches files or serde.

pub mod attitude;
pub mod gyro;
pub mod kinematics;
#[cfg(test)]
pub mod test_rng;
pub mod time;
pub mod units;
