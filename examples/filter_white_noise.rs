//! A diagnostic of the filter on white noise: the parent difference (estimate minus
//! truth, pooled over the throws, conventions §5) against the UKF's own estimate of it,
//! on 2 h in-memory scan flights ([`gyrostar::filter::scan_flight`]) — scanning with the
//! roll of each solution to 48″ and to 1.5″, and standing still — two seeds each. It
//! prints figures to look at (it was an ignored test that asserted nothing); what is
//! asserted of them is in the filter's tests (`filter::tests::accuracy::
//! white_noise_two_hours_matches_appendix_a` and the 6 h one: the parent difference
//! within 10 % of appendix A with a 1.5″ roll, the UKF's estimate within 6 % of the
//! parent difference with 48″).
//!
//! ```text
//! cargo run --release --example filter_white_noise
//! ```

use gyrostar::filter::scan_flight::{
    Scenario, pooled_throw_rms_arcsec, simulate, simulate_still, ukf_throw_rms_arcsec,
};
use gyrostar::filter::{FilterConfig, reconstruct};

fn main() -> Result<(), gyrostar::filter::FilterError> {
    for (name, roll_sigma_arcsec, still) in [
        ("scan, roll 48″", 48.0, false),
        ("scan, roll 1.5″", 1.5, false),
        ("still, roll 48″", 48.0, true),
    ] {
        for seed in [0x2_0001, 0x2_0002] {
            let scenario = Scenario {
                duration_s: 7200.0,
                fix_roll_sigma_arcsec: roll_sigma_arcsec,
                seed,
                ..Scenario::default()
            };
            let sim = if still {
                simulate_still(&scenario)
            } else {
                simulate(&scenario)
            };
            let recon = reconstruct(&sim.inputs(), &FilterConfig::default())?;
            println!(
                "{name}, seed {seed:x}: parent {:.2}″, UKF {:.2}″",
                pooled_throw_rms_arcsec(&sim, &recon, 1),
                ukf_throw_rms_arcsec(&recon, 1)
            );
        }
    }
    Ok(())
}
