//! What the filter reads: gyro samples, star-camera solutions and the gyro model, as
//! plain values, and the checks that refuse what the filter cannot use.

use nalgebra::{Matrix3, Vector3};

use super::error::FilterError;
use crate::model::power_law::{Lorentzian, lorentzian_bank};

pub use crate::model::sensor::{GyroSample, StarCameraSolution};

/// How the gyro biases behave, from the instrument record.
// The bank's variant is large (~800 B), but the model is copied once per pass and
// never held in bulk, and `Copy` keeps the filter's step model plain.
#[allow(clippy::large_enum_variant)]
#[derive(Copy, Clone, Debug, PartialEq)]
pub enum BiasModel {
    /// The gyros carry no bias (the paper's white-noise reference case): a 3-state filter.
    None,
    /// Each bias is a random walk: a 6-state filter with the bias in gyro units.
    RandomWalk {
        /// Growth of the bias σ, per √s.
        sigma_rad_s_per_sqrt_s: f64,
    },
    /// Each bias is a sum of first-order Gauss–Markov processes and a random walk
    /// ([`BiasBank`]): a power-law (1/f^α) bias as eq. 2 has it.
    Bank(BiasBank),
}

impl BiasModel {
    /// The filter's states: 3 (no bias), 6 (random walk), or for a bank the angles and
    /// every member of the three gyros, padded to [`BANK_STATES`] or [`LARGE_BANK_STATES`].
    pub fn states(&self) -> usize {
        match self {
            BiasModel::None => 3,
            BiasModel::RandomWalk { .. } => 6,
            BiasModel::Bank(bank) if 3 + 3 * bank.members <= BANK_STATES => BANK_STATES,
            BiasModel::Bank(_) => LARGE_BANK_STATES,
        }
    }

    /// The model the geometry calibration runs with: a bank becomes the random walk of
    /// its member 0 plus the drift its Gauss–Markov members add over
    /// [`CALIBRATION_DRIFT_S`] (the calibration's sensitivities are written for 6 states).
    pub fn for_calibration(&self) -> BiasModel {
        match self {
            BiasModel::Bank(bank) => BiasModel::RandomWalk {
                sigma_rad_s_per_sqrt_s: bank.equivalent_random_walk(CALIBRATION_DRIFT_S),
            },
            other => *other,
        }
    }
}

impl BiasModel {
    /// Eq. 2's power-law bias as the filter runs it (`bias_model: power_law`), at the
    /// white density `d` (`n = 2d²`, each gyro the same), its knee and slope: one
    /// Gauss–Markov member per decade from `f_knee/1000` up to `100·f_knee` (six; above
    /// it the power law is below 1 % of the white level for α ≥ 1, below it the members
    /// are constant over hours and the bias prior holds them), and member 0 a constant.
    pub fn power_law(
        white_noise_rad_s_per_sqrt_hz: f64,
        f_knee_hz: f64,
        alpha: f64,
    ) -> Result<BiasModel, String> {
        let low = f_knee_hz * 10f64.powf(-POWER_LAW_DECADES_BELOW_KNEE);
        // Just below the top decade, so that rounding never adds a seventh corner.
        let high = f_knee_hz * 10f64.powf(POWER_LAW_DECADES_ABOVE_KNEE) * 0.999;
        BiasBank::power_law(
            &Vector3::repeat(white_noise_rad_s_per_sqrt_hz),
            f_knee_hz,
            [alpha; 3],
            low,
            high,
            0.0,
        )
        .map(BiasModel::Bank)
    }
}

/// The power-law bias band of [`BiasModel::power_law`], decades below the knee…
pub const POWER_LAW_DECADES_BELOW_KNEE: f64 = 3.0;
/// …and above it.
pub const POWER_LAW_DECADES_ABOVE_KNEE: f64 = 2.0;

/// The most members per gyro a bank holds (the simulator's own bank for the default
/// eq. 2 has 22, plus the random walk).
pub const MAX_BANK_MEMBERS: usize = 24;
/// States of the filter for a bank of up to 7 members per gyro.
pub const BANK_STATES: usize = 3 + 3 * 7;
/// States of the filter for a bank of up to [`MAX_BANK_MEMBERS`] members per gyro.
pub const LARGE_BANK_STATES: usize = 3 + 3 * MAX_BANK_MEMBERS;
/// The span over which [`BiasModel::for_calibration`] matches a bank's drift, s (about
/// the spacing of the LD flight's solutions).
pub const CALIBRATION_DRIFT_S: f64 = 60.0;

/// A bias as the sum of a random walk (member 0) and first-order Gauss–Markov processes
/// (members 1..), the same corners for the three gyros, each gyro its own variances. The
/// filter's state holds every member (state `3 + 3·k + g` is member `k` of gyro `g`).
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct BiasBank {
    /// Members per gyro, the random walk included.
    pub members: usize,
    /// Member 0: the random walk's variance growth per gyro, (rad/s)²/s (0: a constant,
    /// known to the bias prior).
    pub random_walk_var_per_s: [f64; 3],
    /// Members 1..: `1/τ`, per s.
    pub rate_per_s: [f64; MAX_BANK_MEMBERS],
    /// Members 1..: each gyro's stationary variance, (rad/s)².
    pub variance: [[f64; 3]; MAX_BANK_MEMBERS],
}

impl BiasBank {
    /// The bank of a random walk (σ per √s, per gyro) and the Gauss–Markov members given
    /// per gyro (the same corners for the three; at most `MAX_BANK_MEMBERS − 1`).
    pub fn new(
        random_walk_sigma_rad_s_per_sqrt_s: [f64; 3],
        members: &[[Lorentzian; 3]],
    ) -> Result<Self, String> {
        if members.len() + 1 > MAX_BANK_MEMBERS {
            return Err(format!(
                "{} Gauss–Markov members per gyro, at most {}",
                members.len(),
                MAX_BANK_MEMBERS - 1
            ));
        }
        let mut bank = BiasBank {
            members: members.len() + 1,
            random_walk_var_per_s: random_walk_sigma_rad_s_per_sqrt_s.map(|s| s * s),
            rate_per_s: [0.0; MAX_BANK_MEMBERS],
            variance: [[0.0; 3]; MAX_BANK_MEMBERS],
        };
        for (k, gyros) in members.iter().enumerate() {
            let corner = gyros[0].corner_hz;
            if gyros.iter().any(|l| l.corner_hz != corner) {
                return Err("the three gyros' corners differ".into());
            }
            if !(corner.is_finite() && corner > 0.0) {
                return Err(format!("corner {corner} Hz: must be finite and > 0"));
            }
            bank.rate_per_s[k + 1] = 1.0 / gyros[0].tau_s();
            for (g, l) in gyros.iter().enumerate() {
                if !(l.variance.is_finite() && l.variance >= 0.0) {
                    return Err(format!("variance {}: must be finite and ≥ 0", l.variance));
                }
                bank.variance[k + 1][g] = l.variance;
            }
        }
        Ok(bank)
    }

    /// Eq. 2's power law `n_g·(f_knee/f)^α_g` with `n_g = 2·d_g²` (each gyro's white
    /// density `d_g`), one Gauss–Markov member per decade from `f_low_hz` up to the first
    /// corner at or above `f_high_hz` ([`crate::model::power_law`]: ripple ±5.5 %), plus a
    /// random walk of σ per √s (0: the constant part, from the bias prior).
    pub fn power_law(
        white_density_rad_s_per_sqrt_hz: &Vector3<f64>,
        f_knee_hz: f64,
        alpha: [f64; 3],
        f_low_hz: f64,
        f_high_hz: f64,
        random_walk_sigma_rad_s_per_sqrt_s: f64,
    ) -> Result<Self, String> {
        let check = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(format!("{name} {v}: must be finite and > 0"))
            }
        };
        check("f_knee_hz", f_knee_hz)?;
        check("f_low_hz", f_low_hz)?;
        if !(f_high_hz.is_finite() && f_high_hz > f_low_hz) {
            return Err(format!(
                "f_high_hz {f_high_hz}: must be above f_low_hz {f_low_hz}"
            ));
        }
        if let Some(a) = alpha.iter().find(|a| !(**a > 0.0 && **a < 2.0)) {
            return Err(format!("alpha {a}: must be in (0, 2)"));
        }
        let per_gyro: Vec<Vec<Lorentzian>> = (0..3)
            .map(|g| {
                let d = white_density_rad_s_per_sqrt_hz[g];
                lorentzian_bank(2.0 * d * d, f_knee_hz, alpha[g], f_low_hz, f_high_hz, 1.0)
            })
            .collect();
        let members: Vec<[Lorentzian; 3]> = (0..per_gyro[0].len())
            .map(|k| [per_gyro[0][k], per_gyro[1][k], per_gyro[2][k]])
            .collect();
        Self::new([random_walk_sigma_rad_s_per_sqrt_s; 3], &members)
    }

    /// The random-walk σ per √s whose variance over `span_s` matches what the bank's
    /// members add over it (the largest gyro's): `Σ v_k·(1 − e^(−2·span/τ_k))/span` plus
    /// member 0's.
    pub fn equivalent_random_walk(&self, span_s: f64) -> f64 {
        (0..3)
            .map(|g| {
                let drift: f64 = (1..self.members)
                    .map(|k| -self.variance[k][g] * (-2.0 * self.rate_per_s[k] * span_s).exp_m1())
                    .sum();
                self.random_walk_var_per_s[g] + drift / span_s
            })
            .fold(0.0, f64::max)
            .sqrt()
    }

    /// Checks every value is finite and non-negative (the variances) or positive (rates).
    pub fn validate(&self) -> Result<(), String> {
        if self.members == 0 || self.members > MAX_BANK_MEMBERS {
            return Err(format!("{} members", self.members));
        }
        if !self
            .random_walk_var_per_s
            .iter()
            .all(|v| v.is_finite() && *v >= 0.0)
        {
            return Err("the random walk must be finite and ≥ 0".into());
        }
        for k in 1..self.members {
            if !(self.rate_per_s[k].is_finite() && self.rate_per_s[k] > 0.0) {
                return Err(format!("member {k}: 1/τ must be finite and > 0"));
            }
            if !self.variance[k].iter().all(|v| v.is_finite() && *v >= 0.0) {
                return Err(format!("member {k}: variance must be finite and ≥ 0"));
            }
        }
        Ok(())
    }
}

/// The gyro box as the reconstruction knows it: `ω_C = camera_from_gyro_scaled·(g − b)`.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct GyroModel {
    /// `R·O·diag(1/k)` ([`crate::model::gyro::GyroInverse`]).
    pub camera_from_gyro_scaled: Matrix3<f64>,
    /// The readout lag: the reading logged at `t_k` describes the interval starting at
    /// `t_k − lag`.
    pub readout_lag_s: f64,
    /// Each gyro's white-noise density `d` as read out (gyro units), rad/s/√Hz: the angle
    /// random walk, rad/√s. A reading held over a step of `Δt` s carries an angle error of
    /// variance `d²·Δt`, so a per-sample σ at `f_s` is `d·√f_s` (`docs/channels.md`).
    pub white_noise_rad_s_per_sqrt_hz: Vector3<f64>,
    /// The bias model.
    pub bias_model: BiasModel,
}

/// Everything one reconstruction reads.
#[derive(Copy, Clone, Debug)]
pub struct FilterInputs<'a> {
    /// The gyro samples of one box, in strictly increasing time.
    pub gyro: &'a [GyroSample],
    /// The star-camera solutions, in any order (the filter sorts them by time).
    pub fixes: &'a [StarCameraSolution],
    /// The gyro model.
    pub model: &'a GyroModel,
}

const SIGMA_REASON: &str = "a σ must be finite and positive";

/// Refuses a solution whose angles are not finite or whose σ's are not finite and > 0,
/// naming its time and the field.
pub fn validate_fix(fix: &StarCameraSolution) -> Result<(), FilterError> {
    let angles = [
        ("ra_rad", fix.attitude.ra_rad),
        ("dec_rad", fix.attitude.dec_rad),
        ("roll_rad", fix.attitude.roll_rad),
    ];
    for (field, value) in angles {
        if !value.is_finite() {
            return Err(FilterError::InvalidSolution {
                t: fix.t,
                camera: fix.camera,
                field,
                value,
                reason: "an angle must be finite",
            });
        }
    }
    let sigmas = [
        ("sigma_ra_rad", fix.sigma_ra_rad),
        ("sigma_dec_rad", fix.sigma_dec_rad),
        ("sigma_roll_rad", fix.sigma_roll_rad),
    ];
    for (field, value) in sigmas {
        if !(value.is_finite() && value > 0.0) {
            return Err(FilterError::InvalidSolution {
                t: fix.t,
                camera: fix.camera,
                field,
                value,
                reason: SIGMA_REASON,
            });
        }
    }
    Ok(())
}

/// Refuses gyro samples out of strict time order or with non-finite rates.
pub fn validate_gyro(gyro: &[GyroSample]) -> Result<(), FilterError> {
    for (index, sample) in gyro.iter().enumerate() {
        if !sample.rate_rad_s.iter().all(|r| r.is_finite()) {
            return Err(FilterError::InvalidGyroSample {
                index,
                t: sample.t,
                field: "rate_rad_s",
                reason: format!("not finite: {:?}", sample.rate_rad_s.as_slice()),
            });
        }
        if index > 0 && sample.t <= gyro[index - 1].t {
            return Err(FilterError::InvalidGyroSample {
                index,
                t: sample.t,
                field: "t",
                reason: format!("not after the previous sample at {}", gyro[index - 1].t),
            });
        }
    }
    Ok(())
}

/// Refuses a gyro model with non-finite entries or negative noise levels.
pub fn validate_model(model: &GyroModel) -> Result<(), FilterError> {
    let invalid = |field, reason: &str| FilterError::InvalidSetting {
        what: "gyro model",
        field,
        reason: reason.to_owned(),
    };
    if !model.camera_from_gyro_scaled.iter().all(|m| m.is_finite()) {
        return Err(invalid("camera_from_gyro_scaled", "must be finite"));
    }
    if !model.readout_lag_s.is_finite() {
        return Err(invalid("readout_lag_s", "must be finite"));
    }
    if !model
        .white_noise_rad_s_per_sqrt_hz
        .iter()
        .all(|s| s.is_finite() && *s >= 0.0)
    {
        return Err(invalid(
            "white_noise_rad_s_per_sqrt_hz",
            "must be finite and ≥ 0",
        ));
    }
    if let BiasModel::RandomWalk {
        sigma_rad_s_per_sqrt_s,
    } = model.bias_model
        && !(sigma_rad_s_per_sqrt_s.is_finite() && sigma_rad_s_per_sqrt_s >= 0.0)
    {
        return Err(invalid(
            "bias_model.sigma_rad_s_per_sqrt_s",
            "must be finite and ≥ 0",
        ));
    }
    if let BiasModel::Bank(bank) = &model.bias_model {
        bank.validate()
            .map_err(|reason| invalid("bias_model.bank", &reason))?;
    }
    Ok(())
}
