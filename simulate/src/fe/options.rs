//! Numerical settings of the finite-element simulator ([`super::sim::FeSim`]): the Newmark
//! sub-step, the check points where switching is looked for, the penalty contact's
//! stiffness, the Karnopp window and optional Rayleigh damping, validated when used.

use super::friction::DEFAULT_STICK_WINDOW_RAD_S;
use crate::error::{Result, SimError};

/// Numerical settings of the finite-element simulator.
#[derive(Debug, Clone, PartialEq)]
pub struct FeOptions {
    /// Newmark sub-steps per controller sample (default 4096: h ≈ 0.244 µs at 1 kHz). Must
    /// be `checks_per_sample × 2^J` for some J ≥ 0; halving the sub-step is doubling this.
    pub substeps_per_sample: u32,
    /// Check points per controller sample outside closed contact (default 16: every
    /// 62.5 µs at 1 kHz), ≥ 1.
    pub checks_per_sample: u32,
    /// Penalty contact stiffness k_c in N/m; `None`:
    /// [`super::contact::DEFAULT_STIFFNESS_PER_SENSOR`] × k_s.
    pub contact_stiffness_n_per_m: Option<f64>,
    /// Karnopp stick window Δv in rad/s (default [`DEFAULT_STICK_WINDOW_RAD_S`]).
    pub stick_window_rad_s: f64,
    /// Rayleigh mass coefficient α in 1/s on the link (`C += α M`; default 0).
    pub rayleigh_mass_per_s: f64,
    /// Rayleigh stiffness coefficient β in s on the link (`C += β K`; default 0).
    pub rayleigh_stiffness_s: f64,
    /// Seed of the measurement noise.
    pub seed: u64,
}

impl Default for FeOptions {
    fn default() -> Self {
        FeOptions {
            substeps_per_sample: 4096,
            checks_per_sample: 16,
            contact_stiffness_n_per_m: None,
            stick_window_rad_s: DEFAULT_STICK_WINDOW_RAD_S,
            rayleigh_mass_per_s: 0.0,
            rayleigh_stiffness_s: 0.0,
            seed: 0,
        }
    }
}

impl FeOptions {
    /// Checks the settings; returns `J` (sub-steps per check point = 2^J).
    pub fn validate(&self) -> Result<u32> {
        let bad = |what: &'static str, value: f64, reason: &'static str| SimError::InvalidInput {
            what,
            value,
            reason,
        };
        if self.checks_per_sample == 0 {
            return Err(bad("checks_per_sample", 0.0, "must be >= 1"));
        }
        if self.substeps_per_sample == 0 {
            return Err(bad("substeps_per_sample", 0.0, "must be >= 1"));
        }
        let ratio = self.substeps_per_sample / self.checks_per_sample;
        if self.substeps_per_sample % self.checks_per_sample != 0 || !ratio.is_power_of_two() {
            return Err(bad(
                "substeps_per_sample",
                self.substeps_per_sample as f64,
                "must be checks_per_sample times a power of two",
            ));
        }
        if let Some(k) = self.contact_stiffness_n_per_m {
            if !(k.is_finite() && k > 0.0) {
                return Err(bad(
                    "contact_stiffness_n_per_m",
                    k,
                    "must be finite and > 0",
                ));
            }
        }
        for (what, v) in [
            ("rayleigh_mass_per_s", self.rayleigh_mass_per_s),
            ("rayleigh_stiffness_s", self.rayleigh_stiffness_s),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(bad(what, v, "must be finite and >= 0"));
            }
        }
        Ok(ratio.trailing_zeros())
    }
}
