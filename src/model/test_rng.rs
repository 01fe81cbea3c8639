//! Deterministic inputs for the numeric unit tests: splitmix64, no dependency and no
//! state beyond one word, so a failing case is reproduced by its seed alone.

use nalgebra::Vector3;

use crate::model::attitude::Attitude;
use crate::model::units::deg_to_rad;

/// splitmix64 mapped to floats.
pub struct TestRng(pub u64);

impl TestRng {
    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// Standard normal (Box–Muller).
    pub fn normal(&mut self) -> f64 {
        let u = 1.0 - self.uniform();
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * self.uniform()).cos()
    }

    /// Log-uniform in [lo, hi) (both positive).
    pub fn log_range(&mut self, lo: f64, hi: f64) -> f64 {
        (self.range(lo.ln(), hi.ln())).exp()
    }

    /// Three values uniform in [−scale, scale).
    pub fn angles(&mut self, scale_rad: f64) -> [f64; 3] {
        [(); 3].map(|()| self.range(-scale_rad, scale_rad))
    }

    /// [`Self::angles`] as a vector.
    pub fn vector(&mut self, scale: f64) -> Vector3<f64> {
        Vector3::from(self.angles(scale))
    }

    /// An attitude anywhere but within 10° of the poles.
    pub fn attitude(&mut self) -> Attitude {
        Attitude::new(
            deg_to_rad(self.range(0.0, 360.0)),
            deg_to_rad(self.range(-80.0, 80.0)),
            deg_to_rad(self.range(-180.0, 180.0)),
        )
    }
}
