//! Karnopp stick–slip friction at the joint of the finite-element rig.
//!
//! Karnopp's model ("Computer simulation of stick-slip friction in mechanical dynamic
//! systems", J. Dyn. Sys. Meas. Control 107, 1985) splits the hub rate `v = hub_row · q̇`
//! into a stick window `|v| < Δv` and sliding outside it. Inside the window the friction
//! torque is whatever cancels the net torque on the hub, up to the breakaway level; outside,
//! it is the Coulomb level against the motion plus the viscous term (the viscous term is a
//! linear damper on the hub in every phase and lives in the damping matrix).
//!
//! Here the window is met exactly: the simulator locates the instant the sliding rate
//! crosses zero inside the Newmark step (the step is split there), and if the located rate
//! is inside the window the joint sticks: the residual rate is removed by a friction
//! impulse on the hub (`Δq̇ = M⁻¹ r μ`, `μ = −v / (rᵀ M⁻¹ r)`: at most `Δv` of rate, so the
//! impulse is bounded by `Δv / (rᵀ M⁻¹ r)`), and the stuck phase holds `rᵀ q̈ = 0` with the
//! friction torque as its multiplier. A crossing located outside the window (a rate that
//! jumped across zero) reverses the slip instead. The stuck joint breaks away when the
//! holding torque would exceed the breakaway level of the direction it resists.
//!
//! Signs: the friction torque λ acts on the hub along `hub_row`; stuck with `λ < −static_pos`
//! means the rest of the system pushes positive harder than friction can hold, so the
//! joint slips positive (Coulomb torque `−coulomb_pos`), and `λ > static_neg` slips
//! negative (`+coulomb_neg`).

use crate::error::{Result, SimError};
use crate::model::JointFriction;

/// Default Karnopp stick window Δv in rad/s: far below one tachometer count of the paper's
/// chain (0.027 rad/s) and far above the rate the zero-crossing location leaves (< 10⁻¹⁰).
pub const DEFAULT_STICK_WINDOW_RAD_S: f64 = 1e-6;

/// The joint's friction phase.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointPhase {
    /// No joint friction effect.
    Off,
    /// Stuck: `hub_row · q̈ = 0`, friction torque = the holding multiplier.
    Stick,
    /// Sliding with positive hub rate.
    SlipPos,
    /// Sliding with negative hub rate.
    SlipNeg,
}

impl JointPhase {
    /// Index 0..4 (Off, Stick, SlipPos, SlipNeg).
    pub fn index(self) -> usize {
        match self {
            JointPhase::Off => 0,
            JointPhase::Stick => 1,
            JointPhase::SlipPos => 2,
            JointPhase::SlipNeg => 3,
        }
    }
}

/// Karnopp friction levels of a joint.
#[derive(Debug, Clone, PartialEq)]
pub struct Karnopp {
    /// Breakaway level resisting positive motion, N·m.
    pub static_pos_nm: f64,
    /// Breakaway level resisting negative motion, N·m.
    pub static_neg_nm: f64,
    /// Coulomb level while sliding positive, N·m.
    pub coulomb_pos_nm: f64,
    /// Coulomb level while sliding negative, N·m.
    pub coulomb_neg_nm: f64,
    /// Viscous coefficient, N·m·s/rad.
    pub viscous_nms: f64,
    /// Stick window Δv, rad/s.
    pub window_rad_s: f64,
}

impl Karnopp {
    /// The levels of `f` with stick window `window_rad_s`. Errors on negative or non-finite
    /// levels, a window ≤ 0, or a Coulomb level above its breakaway level (no consistent
    /// sliding: the joint would break away, stick and break away again at once).
    pub fn new(f: &JointFriction, window_rad_s: f64) -> Result<Karnopp> {
        let k = Karnopp {
            static_pos_nm: f.static_pos(),
            static_neg_nm: f.static_neg(),
            coulomb_pos_nm: f.coulomb_pos(),
            coulomb_neg_nm: f.coulomb_neg(),
            viscous_nms: f.viscous_nms,
            window_rad_s,
        };
        for (what, v) in [
            ("friction_static_nm", k.static_pos_nm),
            ("friction_static_neg_nm", k.static_neg_nm),
            ("friction_coulomb_nm", k.coulomb_pos_nm),
            ("friction_coulomb_neg_nm", k.coulomb_neg_nm),
            ("friction_viscous_nms", k.viscous_nms),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(SimError::InvalidInput {
                    what,
                    value: v,
                    reason: "must be finite and >= 0",
                });
            }
        }
        if !(window_rad_s.is_finite() && window_rad_s > 0.0) {
            return Err(SimError::InvalidInput {
                what: "stick_window_rad_s",
                value: window_rad_s,
                reason: "must be finite and > 0",
            });
        }
        if let Some((what, value, _)) = f.coulomb_above_breakaway() {
            return Err(SimError::InvalidInput {
                what,
                value,
                reason: "Coulomb friction above the breakaway (static) level of its direction",
            });
        }
        Ok(k)
    }

    /// The constant friction torque of a phase on the hub, N·m (sliding: Coulomb against
    /// the motion; stuck or off: 0, the stuck torque being the multiplier).
    pub fn sliding_torque_nm(&self, phase: JointPhase) -> f64 {
        match phase {
            JointPhase::SlipPos => -self.coulomb_pos_nm,
            JointPhase::SlipNeg => self.coulomb_neg_nm,
            JointPhase::Off | JointPhase::Stick => 0.0,
        }
    }

    /// The phase a sliding joint enters when its rate crosses zero, the located rate being
    /// `rate_rad_s`: inside the window it sticks, outside it reverses.
    pub fn at_rate_crossing(&self, rate_rad_s: f64) -> JointPhase {
        if rate_rad_s.abs() <= self.window_rad_s {
            JointPhase::Stick
        } else if rate_rad_s > 0.0 {
            JointPhase::SlipPos
        } else {
            JointPhase::SlipNeg
        }
    }

    /// The phase at the start of a run with hub rate `rate_rad_s`.
    pub fn initial_phase(&self, rate_rad_s: f64) -> JointPhase {
        self.at_rate_crossing(rate_rad_s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn levels_phases_and_bad_values() {
        let f = JointFriction {
            static_neg_nm: Some(0.12),
            ..JointFriction::symmetric(0.09, 0.07, 0.002)
        };
        let k = Karnopp::new(&f, 1e-6).unwrap();
        assert_eq!(k.sliding_torque_nm(JointPhase::SlipPos), -0.07);
        assert_eq!(k.sliding_torque_nm(JointPhase::SlipNeg), 0.07);
        assert_eq!(k.static_neg_nm, 0.12);
        assert_eq!(k.at_rate_crossing(5e-7), JointPhase::Stick);
        assert_eq!(k.at_rate_crossing(-2e-6), JointPhase::SlipNeg);
        assert!(Karnopp::new(&JointFriction::symmetric(0.05, 0.07, 0.0), 1e-6).is_err());
        assert!(Karnopp::new(&f, 0.0).is_err());
    }
}
