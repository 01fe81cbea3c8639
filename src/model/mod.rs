//! The numeric core: time, units, frames and attitude, kinematics (paper eq. 1), the
//! gyro geometry, astronomy (horizontal ↔ equatorial, the Sun) and the sensors' readings. Plain values in, plain values out: nothing here touches files or serde.

pub mod astro;
pub mod attitude;
pub mod gyro;
pub mod kinematics;
pub mod power_law;
pub mod search;
pub mod sensor;
#[cfg(test)]
pub mod test_rng;
pub mod time;
pub mod units;
