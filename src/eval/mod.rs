//! Evaluation of a reconstruction (paper §7, appendices A–B; conventions §5): plain
//! values in, plain values out — the CLI reads the logs.
//!
//! - [`throws`]: the throws between consecutive solutions the filter used, by length;
//! - [`metrics`]: parent difference, UKF estimate (eq. 3), NEES;
//! - [`six_state`]: the star-camera headline — the residuals through the filter's own
//!   gains under a fitted error model, combined as `reconstruct` averages;
//! - [`star_camera`]: the paper's star-camera difference, binned, fitted and combined
//!   (eqs. 4–6), and [`smoother`] the two-state model (a diagnostic);
//! - the derivative-free searches the fits use are in [`crate::model::search`];
//! - [`theory`]: appendix A (eqs. 16–17), eq. 18, appendix B (eq. 26);
//! - [`allan`]: the overlapping Allan deviation (fig. 3), gap-tolerant;
//! - [`boxes`]: box A against box B, the difference of their camera-frame rates;
//! - [`evaluation`]: all of the above on one reconstruction;
//! - [`report`]: the JSON report and the table beside the paper's figures;
//! - [`plots`] and [`svg`]: the figures (figs. 3, 7–10) as hand-written SVG.

pub mod allan;
pub mod boxes;
pub mod evaluation;
pub mod metrics;
pub mod plots;
pub mod report;
pub mod six_state;
pub mod smoother;
pub mod star_camera;
pub mod svg;
pub mod theory;
pub mod throws;
