//! Canonical signal roles and the rig's signal chain (unit conversion only, no physics).

use serde::{Deserialize, Serialize};
use std::fmt;

/// The role of a canonical signal of the run format (`run-format.md`, "Signals").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// Commanded joint torque, N·m (required).
    TauCmd,
    /// Joint angle, rad.
    Theta,
    /// Joint velocity, rad/s.
    ThetaDot,
    /// Tip contact force, N, positive in compression.
    Force,
    /// Surface strain at the gauge, dimensionless.
    Strain,
    /// Desired contact force, N.
    FD,
}

impl Role {
    /// All roles in column order of the run table.
    pub const ALL: [Role; 6] = [
        Role::TauCmd,
        Role::Theta,
        Role::ThetaDot,
        Role::Force,
        Role::Strain,
        Role::FD,
    ];

    /// Column name in the run table.
    pub fn column(self) -> &'static str {
        match self {
            Role::TauCmd => "tau_cmd",
            Role::Theta => "theta",
            Role::ThetaDot => "theta_dot",
            Role::Force => "force",
            Role::Strain => "strain",
            Role::FD => "f_d",
        }
    }

    /// Role from a column name.
    pub fn from_column(name: &str) -> Option<Role> {
        Role::ALL.into_iter().find(|r| r.column() == name)
    }

    /// Default MCAP topic (`run-format.md`, "MCAP").
    pub fn default_topic(self) -> &'static str {
        match self {
            Role::TauCmd => "/torque_command",
            Role::Theta | Role::ThetaDot => "/joint_states",
            Role::Force => "/tip_wrench",
            Role::Strain => "/link_strain",
            Role::FD => "/force_setpoint",
        }
    }
}

impl fmt::Display for Role {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.column())
    }
}

/// Conversion constants from raw counts to SI (Fig. 4 of the seed paper).
///
/// `tau = counts · K_D · K_A · K_I`, `force = counts / (K_C · K_F)`,
/// `theta_dot = counts / (K_C · K_T)`, `theta = counts · 2π / encoder_counts_per_rev`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SignalChain {
    /// D/A converter gain `K_D`, V/count.
    pub da_v_per_count: f64,
    /// Amplifier gain `K_A`, A/V.
    pub amplifier_a_per_v: f64,
    /// Motor torque constant `K_I`, N·m/A.
    pub torque_constant_nm_per_a: f64,
    /// Force-sensor gain `K_F` (after its amplifier), V/N.
    pub force_gain_v_per_n: f64,
    /// Tachometer gain `K_T`, V·s/rad.
    pub tacho_v_s_per_rad: f64,
    /// A/D converter gain `K_C`, count/V.
    pub ad_count_per_v: f64,
    /// Encoder counts per revolution. The seed paper does not publish it, so
    /// [`SignalChain::paper`] leaves it `None` and `theta_counts` needs it from the file's
    /// metadata (`encoder_counts_per_rev`) or a profile.
    pub encoder_counts_per_rev: Option<f64>,
}

impl SignalChain {
    /// The constants of Fig. 4 of the seed paper (`K_D = 2.44e-3 V/count`, `K_A = 2.807 A/V`,
    /// `K_I = 0.23 N·m/A`, `K_F = 0.2787 V/N`, `K_T = 0.091 V·s/rad`, `K_C = 409.6 count/V`).
    pub fn paper() -> Self {
        SignalChain {
            da_v_per_count: 2.44e-3,
            amplifier_a_per_v: 2.807,
            torque_constant_nm_per_a: 0.23,
            force_gain_v_per_n: 0.2787,
            tacho_v_s_per_rad: 0.091,
            ad_count_per_v: 409.6,
            encoder_counts_per_rev: None,
        }
    }

    /// N·m per D/A count.
    pub fn tau_nm_per_count(&self) -> f64 {
        self.da_v_per_count * self.amplifier_a_per_v * self.torque_constant_nm_per_a
    }

    /// N per A/D count of the force channel.
    pub fn force_n_per_count(&self) -> f64 {
        1.0 / (self.ad_count_per_v * self.force_gain_v_per_n)
    }

    /// rad/s per A/D count of the tachometer channel.
    pub fn theta_dot_rad_s_per_count(&self) -> f64 {
        1.0 / (self.ad_count_per_v * self.tacho_v_s_per_rad)
    }

    /// rad per encoder count, when the encoder resolution is known.
    pub fn theta_rad_per_count(&self) -> Option<f64> {
        self.encoder_counts_per_rev
            .map(|n| 2.0 * std::f64::consts::PI / n)
    }

    /// The SI-per-count factor of a raw-count column (`tau_cmd_counts`, ...), with its role.
    /// `Err(constant name)` when a needed constant is unknown; `None` for other columns.
    pub fn counts_column(&self, column: &str) -> Option<(Role, Result<f64, &'static str>)> {
        let role = match column {
            "tau_cmd_counts" => Role::TauCmd,
            "theta_counts" => Role::Theta,
            "theta_dot_counts" => Role::ThetaDot,
            "force_counts" => Role::Force,
            _ => return None,
        };
        Some((role, self.factor(role)))
    }

    /// SI-per-count factor for a role.
    pub fn factor(&self, role: Role) -> Result<f64, &'static str> {
        match role {
            Role::TauCmd => Ok(self.tau_nm_per_count()),
            Role::Force => Ok(self.force_n_per_count()),
            Role::ThetaDot => Ok(self.theta_dot_rad_s_per_count()),
            Role::Theta => self.theta_rad_per_count().ok_or("encoder_counts_per_rev"),
            Role::Strain | Role::FD => Err("no raw-count form"),
        }
    }

    /// Override constants from metadata keys of the same names as the fields.
    /// Returns the key and value that failed to parse, if any.
    pub fn with_overrides<'a>(
        mut self,
        meta: impl IntoIterator<Item = (&'a String, &'a String)>,
    ) -> Result<Self, (String, String)> {
        for (k, v) in meta {
            let slot = match k.as_str() {
                "da_v_per_count" => &mut self.da_v_per_count,
                "amplifier_a_per_v" => &mut self.amplifier_a_per_v,
                "torque_constant_nm_per_a" => &mut self.torque_constant_nm_per_a,
                "force_gain_v_per_n" => &mut self.force_gain_v_per_n,
                "tacho_v_s_per_rad" => &mut self.tacho_v_s_per_rad,
                "ad_count_per_v" => &mut self.ad_count_per_v,
                "encoder_counts_per_rev" => {
                    let x = parse_positive(v).ok_or_else(|| (k.clone(), v.clone()))?;
                    self.encoder_counts_per_rev = Some(x);
                    continue;
                }
                _ => continue,
            };
            *slot = parse_positive(v).ok_or_else(|| (k.clone(), v.clone()))?;
        }
        Ok(self)
    }
}

fn parse_positive(v: &str) -> Option<f64> {
    v.trim()
        .parse::<f64>()
        .ok()
        .filter(|x| x.is_finite() && *x > 0.0)
}

impl Default for SignalChain {
    fn default() -> Self {
        Self::paper()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_constants_convert_by_hand() {
        let c = SignalChain::paper();
        // 1000 D/A counts: 2.44 V -> 6.849 A -> 1.5753 N·m.
        assert!((1000.0 * c.tau_nm_per_count() - 2.44 * 2.807 * 0.23).abs() < 1e-12);
        // 1 N on the force sensor: 0.2787 V -> 114.16 counts.
        assert!((114.155_52 * c.force_n_per_count() - 1.0).abs() < 1e-6);
        assert!(c.factor(Role::Theta).is_err());
        let c = c.with_overrides([(&"encoder_counts_per_rev".to_string(), &"4000".to_string())]);
        let c = c.unwrap();
        assert!(
            (4000.0 * c.theta_rad_per_count().unwrap() - 2.0 * std::f64::consts::PI).abs() < 1e-12
        );
    }
}
