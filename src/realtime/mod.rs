//! The real-time attitude (issue #7; paper §2, "Coarse sensors", and fig. 2): what the
//! flight computer estimated on board from every sensor, causally, sample by sample.
//!
//! - [`config`]: the estimator's configuration and its resolution against the log's
//!   pre-flight knowledge into [`settings`];
//! - [`channel`]: one angle of one sensor's stream, and its offset to the star cameras;
//! - [`gyro_fit`]: the gyros' az/el increments re-scaled in flight from pairs of
//!   star-camera solutions (R is not known in flight);
//! - [`odometer`]: the gyros' recent az/el history, to carry late solutions forward;
//! - [`frame`]: the GPS position (dead reckoning through dropouts) and the horizontal →
//!   equatorial rotation;
//! - [`sensor`]: the sensors, a star-camera solution as taken, the estimate as given;
//! - [`estimator`]: [`RealtimeEstimator`], fed one sample at a time;
//! - [`replay`]: a whole log's inputs in time order through the estimator;
//! - [`report`]: the evaluation against a reference pointing (fig. 2 and the 0.5°
//!   requirement).

pub mod channel;
pub mod config;
pub mod estimator;
pub mod frame;
pub mod gyro_fit;
pub mod odometer;
pub mod replay;
pub mod report;
pub mod sensor;
pub mod settings;

pub use config::{Preflight, RealtimeConfig, Settings};
pub use estimator::{Estimate, RealtimeEstimator, SensorId, SensorSet};
