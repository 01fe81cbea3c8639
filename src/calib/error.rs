//! The calibration's own error: what was refused and why. Converts into [`crate::Error`].

use crate::filter::FilterError;

/// Why a calibration was refused or stopped (a fit that does not converge is not an
/// error: it is reported by its [`super::lm::Termination`]).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum CalibError {
    /// A setting is unusable.
    #[error("calibration config field `{field}`: {reason}")]
    InvalidSetting { field: &'static str, reason: String },

    /// The filter refused the data or failed numerically.
    #[error(transparent)]
    Filter(#[from] FilterError),

    /// The parameters make the gyro box singular (an axis turned by 90°, a zero gain).
    #[error("the gyro model is singular at {what}")]
    SingularModel { what: String },

    /// Too few pairs of camera-1 solutions and camera-0 attitudes to fit the alignment.
    #[error(
        "{pairs} camera-1 solutions with camera 0's attitude at their time ({needed} needed) to fit camera 1's alignment"
    )]
    TooFewPairs { pairs: usize, needed: usize },

    /// Too few residuals to fit the parameters (short flight, warm-up, no solutions).
    #[error(
        "{residuals} residual components after the warm-up for {params} parameters: the flight has too few star-camera solutions to calibrate (warm-up {warmup_s} s at each end of each run)"
    )]
    TooFewResiduals {
        residuals: usize,
        params: usize,
        warmup_s: f64,
    },
}

impl From<CalibError> for crate::Error {
    fn from(error: CalibError) -> Self {
        match error {
            CalibError::Filter(e) => e.into(),
            CalibError::InvalidSetting { field, reason } => crate::Error::Config {
                field: format!("calibrate.{field}"),
                reason,
            },
            other => crate::Error::Config {
                field: "calibrate".into(),
                reason: other.to_string(),
            },
        }
    }
}
