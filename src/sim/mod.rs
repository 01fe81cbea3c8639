//! The flight simulator (paper §5): scenario → parent pointing → sensors. Pure and seeded:
//! every random stream is derived from `(seed, task)`, so output does not depend on the
//! thread count.

pub mod coarse;
pub mod config;
pub mod flight;
pub mod gps;
pub mod motion;
pub mod noise;
pub mod readout;
pub mod recorded;
pub mod rng;
pub mod star_camera;
