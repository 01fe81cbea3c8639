//! The numeric core: time, units, frames and attitude, kinematics (paper eq. 1), the
//! gyro geometry, astronomy (horizontal ↔ equatorial, the Sun) and the sensors' readings. Plain values in, plain values out: nothing here touches files or serde.
//! Also the numerics the layers above share: [`power_law`] (a power-law spectrum as a
//! bank of Gauss–Markov processes, for the simulator and the filter) and [`search`] (the
//! derivative-free searches of the evaluation's and the noise fit's likelihoods).

pub mod astro;
pub mod attitude;
pub mod gyro;
pub mod interpolate;
pub mod kinematics;
pub mod power_law;
pub mod search;
pub mod sensor;
#[cfg(test)]
pub mod test_rng;
pub mod time;
pub mod units;
