//! The unilateral penalty contact between the link's tip and the force sensor.
//!
//! The sensor is its own mass–spring (`m_s`, `k_s`, damping `2 ζ_s √(k_s m_s)`); the tip
//! presses on it through a spring–damper that acts only in compression. With the
//! penetration `δ = tip − s − gap` (tip displacement, sensor displacement, the gap between
//! tip and unloaded sensor at rest, as in the modal model's `contact_separation`), the
//! contact force is
//!
//! ```text
//! f_c = max(0, k_c δ + c_c δ̇)   while δ > 0,   0 otherwise,
//! ```
//!
//! pushing the sensor forward and the tip back. Contact begins when δ turns positive (the
//! damper then pushes at once, `c_c δ̇ > 0`) and ends when the force returns to zero, which
//! happens while δ is still positive: a damper that would pull is clamped (Hunt and
//! Crossley, "Coefficient of restitution interpreted as damping in vibroimpact", J. Appl.
//! Mech. 42, 1975, on why the linear dashpot's force must be cut there).
//!
//! # Penalty stiffness and damping
//! The penalty stiffness `k_c` defaults to [`DEFAULT_STIFFNESS_PER_SENSOR`] `× k_s`: the
//! series stiffness `k_s k_c / (k_s + k_c)` is then within 0.1 % of `k_s`, so the force the
//! sensor measures (`k_s ×` its own deflection) is within 0.1 % of the rigid-contact value.
//! The damping `c_c` is chosen so that an impact returns the coefficient of restitution of
//! the model: for the relative coordinate of two bodies of reduced mass μ,
//! `μ δ̈ + c_c δ̇ + k_c δ = 0` from `δ = 0`, `δ̇ = v₀`, with the clamp the contact ends at the
//! first zero of the force, and the exit speed is `e v₀` with
//!
//! ```text
//! e(ζ) = exp(−2 ζ arccos(ζ) / √(1 − ζ²)),   ζ = c_c / (2 √(k_c μ))
//! ```
//!
//! (derived in [`restitution_of_damping_ratio`]; Schwager and Pöschel, "Coefficient of
//! restitution and linear-dashpot model revisited", Granular Matter 9, 2007, give the same
//! result in another form). Without the clamp it would be the familiar
//! `exp(−ζπ/√(1−ζ²))`, which separates later, at δ = 0, with the damper pulling. The clamped
//! `e(ζ)` falls from 1 at ζ = 0 through `e⁻² ≈ 0.135` at ζ = 1 to 0 as ζ → ∞ (the
//! analytic continuation `arccos ζ / √(1−ζ²) = arccosh ζ / √(ζ²−1)` for ζ > 1).
//! [`damping_ratio_for_restitution`] inverts it. μ is the reduced mass of the sensor and the
//! link's tip mass in its rigid rotation (`I / l²` for a free hub, `I` the link's inertia
//! about the hub; [`crate::fe::sim`]): the closed form holds exactly for a rigid link. A
//! flexible link's tip is not a rigid body over a contact of some ten microseconds: its
//! vibration takes part of the energy, and its first rebound is slower than `e` (the
//! impulse mass `1 / (Jᵀ M⁻¹ J)` of a consistent-mass FE is no better: it tends to zero as
//! the mesh is refined).

use crate::error::{Result, SimError};

/// Default penalty stiffness as a multiple of the sensor stiffness `k_s`.
pub const DEFAULT_STIFFNESS_PER_SENSOR: f64 = 1000.0;

/// The smallest restitution realised: `e = 0` needs an infinite damper, so restitutions
/// below this are made this (ζ ≈ 16, a contact that ends 10⁻³ as fast as it began).
pub const MIN_RESTITUTION: f64 = 1e-3;

/// Coefficient of restitution of the clamped linear spring–dashpot contact at damping
/// ratio `zeta` (≥ 0).
///
/// Derivation (ω₀ = 1, β = ζ, ω = √(1−ζ²)): `δ = (v₀/ω) e^{−βt} sin ωt`, and the force
/// `∝ ω₀² δ + 2β δ̇ ∝ e^{−βt} sin(ωt + φ)` with `cos φ = 1 − 2ζ²`, `sin φ = 2ζω` (amplitude
/// exactly 1). It vanishes first at `ωt_s = π − φ = 2 arccos ζ`, where
/// `δ̇ = −v₀ e^{−β t_s}`: `e = exp(−2ζ arccos(ζ)/ω)`.
pub fn restitution_of_damping_ratio(zeta: f64) -> f64 {
    if zeta <= 0.0 {
        return 1.0;
    }
    let ratio = if (zeta - 1.0).abs() < 1e-8 {
        // arccos ζ / √(1 − ζ²) → 1 at ζ = 1 (both sides).
        1.0 - (zeta - 1.0) / 3.0
    } else if zeta < 1.0 {
        zeta.acos() / (1.0 - zeta * zeta).sqrt()
    } else {
        zeta.acosh() / (zeta * zeta - 1.0).sqrt()
    };
    (-2.0 * zeta * ratio).exp()
}

/// The damping ratio ζ whose clamped contact returns restitution `e` (the inverse of
/// [`restitution_of_damping_ratio`], by bisection: `e(ζ)` is strictly decreasing). Errors
/// outside [0, 1]; restitutions below [`MIN_RESTITUTION`] are made that.
pub fn damping_ratio_for_restitution(e: f64) -> Result<f64> {
    if !(e.is_finite() && (0.0..=1.0).contains(&e)) {
        return Err(SimError::InvalidInput {
            what: "contact restitution",
            value: e,
            reason: "must lie in [0, 1]",
        });
    }
    if e >= 1.0 {
        return Ok(0.0);
    }
    let e = e.max(MIN_RESTITUTION);
    let (mut lo, mut hi) = (0.0_f64, 1.0_f64);
    while restitution_of_damping_ratio(hi) > e {
        hi *= 2.0;
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if restitution_of_damping_ratio(mid) > e {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo <= 1e-15 * hi {
            break;
        }
    }
    Ok(0.5 * (lo + hi))
}

/// The penalty contact of one rig.
#[derive(Debug, Clone, PartialEq)]
pub struct PenaltyContact {
    /// k_c in N/m.
    pub stiffness_n_per_m: f64,
    /// c_c in N·s/m.
    pub damping_n_s_per_m: f64,
    /// Gap between tip and unloaded sensor at rest in m (0: light contact).
    pub gap_m: f64,
    /// The restitution the damping was chosen for.
    pub restitution: f64,
    /// Reduced mass μ of tip and sensor in kg.
    pub reduced_mass_kg: f64,
}

impl PenaltyContact {
    /// The contact of stiffness `stiffness_n_per_m` whose impacts return `restitution`
    /// between bodies of reduced mass `reduced_mass_kg`, `gap_m` apart at rest.
    pub fn new(
        stiffness_n_per_m: f64,
        restitution: f64,
        reduced_mass_kg: f64,
        gap_m: f64,
    ) -> Result<PenaltyContact> {
        if !(stiffness_n_per_m.is_finite() && stiffness_n_per_m > 0.0) {
            return Err(SimError::InvalidInput {
                what: "contact_stiffness_n_per_m",
                value: stiffness_n_per_m,
                reason: "must be finite and > 0",
            });
        }
        if !(reduced_mass_kg.is_finite() && reduced_mass_kg > 0.0) {
            return Err(SimError::InvalidInput {
                what: "contact reduced mass_kg",
                value: reduced_mass_kg,
                reason: "must be finite and > 0",
            });
        }
        if !(gap_m.is_finite() && gap_m >= 0.0) {
            return Err(SimError::InvalidInput {
                what: "contact gap_m",
                value: gap_m,
                reason: "must be finite and >= 0",
            });
        }
        let zeta = damping_ratio_for_restitution(restitution)?;
        Ok(PenaltyContact {
            stiffness_n_per_m,
            damping_n_s_per_m: 2.0 * zeta * (stiffness_n_per_m * reduced_mass_kg).sqrt(),
            gap_m,
            restitution,
            reduced_mass_kg,
        })
    }

    /// Damping ratio ζ of the contact's relative motion.
    pub fn damping_ratio(&self) -> f64 {
        self.damping_n_s_per_m / (2.0 * (self.stiffness_n_per_m * self.reduced_mass_kg).sqrt())
    }

    /// Undamped angular frequency `√(k_c / μ)` of the relative motion in rad/s.
    pub fn omega_rad_s(&self) -> f64 {
        (self.stiffness_n_per_m / self.reduced_mass_kg).sqrt()
    }

    /// The contact force law `max(0, k_c δ + c_c δ̇)` for δ > 0, else 0, in N.
    pub fn force_n(&self, penetration_m: f64, rate_m_s: f64) -> f64 {
        if penetration_m <= 0.0 {
            0.0
        } else {
            (self.stiffness_n_per_m * penetration_m + self.damping_n_s_per_m * rate_m_s).max(0.0)
        }
    }
}

/// Reduced mass `m_a m_b / (m_a + m_b)` in kg.
pub fn reduced_mass_kg(m_a: f64, m_b: f64) -> f64 {
    m_a * m_b / (m_a + m_b)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The closed form against the exact free response of `δ̈ + 2ζ δ̇ + δ = 0`, stepped
    /// finely (RK4) until the clamped force `δ + 2ζ δ̇` first reaches zero.
    #[test]
    fn closed_form_matches_a_fine_integration() {
        for zeta in [0.0, 0.05, 0.3, 0.7, 0.99, 1.0, 1.5, 4.0] {
            let f = |s: [f64; 2]| [s[1], -s[0] - 2.0 * zeta * s[1]];
            let mut s = [0.0, 1.0];
            let h = 1e-5;
            let mut exit = f64::NAN;
            for _ in 0..2_000_000 {
                let k1 = f(s);
                let k2 = f([s[0] + 0.5 * h * k1[0], s[1] + 0.5 * h * k1[1]]);
                let k3 = f([s[0] + 0.5 * h * k2[0], s[1] + 0.5 * h * k2[1]]);
                let k4 = f([s[0] + h * k3[0], s[1] + h * k3[1]]);
                let n = [
                    s[0] + h / 6.0 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
                    s[1] + h / 6.0 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
                ];
                let (f0, f1) = (s[0] + 2.0 * zeta * s[1], n[0] + 2.0 * zeta * n[1]);
                if f1 <= 0.0 && f0 > 0.0 {
                    let t = f0 / (f0 - f1);
                    exit = -(s[1] + t * (n[1] - s[1]));
                    break;
                }
                s = n;
            }
            let e = restitution_of_damping_ratio(zeta);
            assert!((e - exit).abs() < 1e-6, "zeta {zeta}: {e} vs {exit}");
        }
    }

    #[test]
    fn inverse_round_trips_and_rejects_bad_values() {
        for e in [1.0, 0.95, 0.6, 0.3, 0.135, 0.05, 0.001] {
            let z = damping_ratio_for_restitution(e).unwrap();
            assert!((restitution_of_damping_ratio(z) - e).abs() < 1e-12, "{e}");
        }
        assert!(damping_ratio_for_restitution(1.2).is_err());
        assert!(damping_ratio_for_restitution(f64::NAN).is_err());
        assert!(PenaltyContact::new(0.0, 0.5, 1e-3, 0.0).is_err());
    }
}
