//! Rig descriptions (serde/TOML) and the built-in rigs `paper` and `rigid`.
//!
//! A rig is what does not change between runs: the beam, the hub, the force sensor, the
//! controller's sample period and the Fig. 4 signal chain, plus optional tabulated modal data
//! (Table 2 for `paper`). Loading validates every number and names the key that is wrong.

use crate::error::{Result, SimError};
use serde::{Deserialize, Serialize};

/// The TOML text of the built-in `paper` rig (Table 1 + Table 2 + Fig. 4 of the seed paper).
pub const PAPER_TOML: &str = include_str!("../rigs/paper.toml");
/// The TOML text of the built-in `rigid` rig (one rigid joint).
pub const RIGID_TOML: &str = include_str!("../rigs/rigid.toml");

/// One rig.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Rig {
    /// Name written into run metadata (`rig`).
    pub name: String,
    /// Controller sample period T in s (default 1e-3).
    #[serde(default = "default_period")]
    pub sample_period_s: f64,
    /// Hub (motor) inertia I_h in kg·m²; for a rig without beam, the joint inertia.
    pub hub_inertia_kg_m2: f64,
    /// Actuator torque limit in N·m (7.5 for the paper's motor), if known.
    #[serde(default)]
    pub torque_limit_nm: Option<f64>,
    /// Distance of the strain gauge from the hub in m, if the rig has one.
    #[serde(default)]
    pub strain_x_m: Option<f64>,
    /// The elastic link; absent for a rigid joint.
    #[serde(default)]
    pub beam: Option<Beam>,
    /// The tip force sensor; absent when nothing is in front of the tip.
    #[serde(default)]
    pub sensor: Option<Sensor>,
    /// The Fig. 4 signal chain (D/A, amplifier, motor, sensor gain, tachometer, A/D, encoder).
    #[serde(default)]
    pub signal_chain: Option<SignalChain>,
    /// Tabulated modal data (the paper's Table 2), used by `--modes table`.
    #[serde(default)]
    pub modal_table: Option<ModalTable>,
    /// How the modal model couples the hub to the beam (default `paper`): `consistent` builds
    /// every model of this rig with the effect `hub_root_coupling` on (the hub's inertia, the
    /// torque and the measured hub angle on the beam's root slope).
    #[serde(default, skip_serializing_if = "Formulation::is_paper")]
    pub formulation: Formulation,
}

/// The modal model's formulation of the hub (`formulation` in a rig file).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Formulation {
    /// The seed paper's Appendix A: the hub inertia, the torque and the tachometer on θ.
    #[default]
    Paper,
    /// The hub on the beam's root slope `θ + Σ y_i'(0) ν_i` (NOTES.md item 5).
    Consistent,
}

impl Formulation {
    /// True for the paper's formulation (the default, left out of written rig files).
    pub fn is_paper(&self) -> bool {
        *self == Formulation::Paper
    }
}

fn default_period() -> f64 {
    1e-3
}

/// The uniform Bernoulli–Euler link.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Beam {
    /// Length l in m.
    pub length_m: f64,
    /// Cross-section width b in m.
    pub width_m: f64,
    /// Cross-section thickness h in m (bending happens across it).
    pub thickness_m: f64,
    /// Link mass in kg (μ = mass / length).
    pub mass_kg: f64,
    /// Young's modulus E in Pa.
    pub youngs_modulus_pa: f64,
    /// Mass in the tip condition of Eq. 2 in kg (default 0: for `paper` the sensor mass is
    /// *not* in the tip condition; it enters through the contact constraint of Eq. 6).
    #[serde(default)]
    pub tip_mass_kg: f64,
}

impl Beam {
    /// Area moment of inertia `b h³ / 12` in m⁴.
    pub fn area_moment_m4(&self) -> f64 {
        self.width_m * self.thickness_m.powi(3) / 12.0
    }
    /// Mass per unit length μ in kg/m.
    pub fn mu_kg_per_m(&self) -> f64 {
        self.mass_kg / self.length_m
    }
    /// Bending stiffness EI in N·m².
    pub fn ei_n_m2(&self) -> f64 {
        self.youngs_modulus_pa * self.area_moment_m4()
    }
}

/// The tip force sensor, lumped as its first cantilever mode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sensor {
    /// Lumped mass m_s in kg.
    pub mass_kg: f64,
    /// Stiffness k_s in N/m.
    pub stiffness_n_per_m: f64,
    /// Cut-off of the measurement low-pass filter in Hz (1600 on the paper's rig), if any.
    #[serde(default)]
    pub filter_hz: Option<f64>,
    /// Strain amplifier gain (15 on the paper's rig), informational.
    #[serde(default)]
    pub amplifier_gain: Option<f64>,
}

/// Fig. 4 signal chain constants.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SignalChain {
    /// D/A gain K_D in V/count.
    pub dac_v_per_count: f64,
    /// Amplifier K_A in A/V.
    pub amp_a_per_v: f64,
    /// Motor torque constant K_I in N·m/A.
    pub torque_const_nm_per_a: f64,
    /// Force sensor gain K_F in V/N.
    pub force_v_per_n: f64,
    /// Tachometer gain K_T in V·s/rad.
    pub tacho_v_s_per_rad: f64,
    /// A/D gain K_C in count/V.
    pub adc_counts_per_v: f64,
    /// Encoder counts per revolution.
    pub encoder_counts_per_rev: f64,
}

impl SignalChain {
    /// Torque per D/A count in N·m (`K_D K_A K_I`).
    pub fn torque_per_count_nm(&self) -> f64 {
        self.dac_v_per_count * self.amp_a_per_v * self.torque_const_nm_per_a
    }
    /// Force per A/D count in N (`1 / (K_F K_C)`).
    pub fn force_per_count_n(&self) -> f64 {
        1.0 / (self.force_v_per_n * self.adc_counts_per_v)
    }
    /// Joint velocity per A/D count in rad/s (`1 / (K_T K_C)`).
    pub fn velocity_per_count_rad_s(&self) -> f64 {
        1.0 / (self.tacho_v_s_per_rad * self.adc_counts_per_v)
    }
    /// Joint angle per encoder count in rad.
    pub fn angle_per_count_rad(&self) -> f64 {
        std::f64::consts::TAU / self.encoder_counts_per_rev
    }
}

/// Tabulated modal data in the sense of Table 2 (n modes).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModalTable {
    /// ω_i² in rad²/s².
    pub omega_sq: Vec<f64>,
    /// y_i(l) (per unit modal coordinate; the paper prints "m").
    pub y_tip: Vec<f64>,
    /// a = ½∫x² dm in kg·m².
    pub a: f64,
    /// E_i = ½∫x y_i dm.
    pub e: Vec<f64>,
    /// C_ij = ½∫y_i y_j dm.
    pub c: Vec<Vec<f64>>,
}

impl Rig {
    /// The built-in `paper` rig.
    pub fn paper() -> Rig {
        Rig::from_toml_str(PAPER_TOML, "<built-in paper>").expect("built-in paper rig is valid")
    }
    /// The built-in `rigid` rig.
    pub fn rigid() -> Rig {
        Rig::from_toml_str(RIGID_TOML, "<built-in rigid>").expect("built-in rigid rig is valid")
    }
    /// A built-in rig by name, or a TOML rig file by path.
    pub fn load(name_or_path: &str) -> Result<Rig> {
        match name_or_path {
            "paper" => Ok(Rig::paper()),
            "rigid" => Ok(Rig::rigid()),
            path => {
                let p = std::path::Path::new(path);
                if !p.exists() {
                    return Err(SimError::UnknownRig {
                        name: path.to_string(),
                    });
                }
                let text = std::fs::read_to_string(p).map_err(|source| SimError::RigRead {
                    path: path.to_string(),
                    source,
                })?;
                Rig::from_toml_str(&text, path)
            }
        }
    }
    /// Parses and validates a rig from TOML text; `origin` names the source in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Rig> {
        let rig: Rig = toml::from_str(text).map_err(|e| SimError::RigParse {
            path: origin.to_string(),
            message: e.to_string().trim_end().to_string(),
        })?;
        rig.validate(origin)?;
        Ok(rig)
    }
    /// The rig as TOML text.
    pub fn to_toml_string(&self) -> String {
        toml::to_string(self).expect("rig serializes")
    }

    /// Checks every number: positive lengths and masses, finite values, consistent table sizes.
    pub fn validate(&self, origin: &str) -> Result<()> {
        let bad = |key: &str, value: f64, reason: &'static str| SimError::InvalidRigValue {
            rig: origin.to_string(),
            key: key.to_string(),
            value,
            reason,
        };
        let pos = |key: &str, v: f64| -> Result<()> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(bad(key, v, "must be finite and > 0"))
            }
        };
        let nonneg = |key: &str, v: f64| -> Result<()> {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(bad(key, v, "must be finite and >= 0"))
            }
        };
        let fin = |key: &str, v: f64| -> Result<()> {
            if v.is_finite() {
                Ok(())
            } else {
                Err(bad(key, v, "must be finite"))
            }
        };
        pos("sample_period_s", self.sample_period_s)?;
        pos("hub_inertia_kg_m2", self.hub_inertia_kg_m2)?;
        if let Some(v) = self.torque_limit_nm {
            pos("torque_limit_nm", v)?;
        }
        if let Some(b) = &self.beam {
            pos("beam.length_m", b.length_m)?;
            pos("beam.width_m", b.width_m)?;
            pos("beam.thickness_m", b.thickness_m)?;
            pos("beam.mass_kg", b.mass_kg)?;
            pos("beam.youngs_modulus_pa", b.youngs_modulus_pa)?;
            nonneg("beam.tip_mass_kg", b.tip_mass_kg)?;
            if let Some(x) = self.strain_x_m {
                if !(x.is_finite() && x >= 0.0 && x <= b.length_m) {
                    return Err(bad(
                        "strain_x_m",
                        x,
                        "must lie on the beam, in [0, beam.length_m]",
                    ));
                }
            }
        } else if let Some(x) = self.strain_x_m {
            return Err(bad("strain_x_m", x, "needs a [beam]"));
        }
        if let Some(s) = &self.sensor {
            pos("sensor.mass_kg", s.mass_kg)?;
            pos("sensor.stiffness_n_per_m", s.stiffness_n_per_m)?;
            if let Some(f) = s.filter_hz {
                pos("sensor.filter_hz", f)?;
            }
            if let Some(g) = s.amplifier_gain {
                pos("sensor.amplifier_gain", g)?;
            }
        }
        if let Some(c) = &self.signal_chain {
            pos("signal_chain.dac_v_per_count", c.dac_v_per_count)?;
            pos("signal_chain.amp_a_per_v", c.amp_a_per_v)?;
            pos(
                "signal_chain.torque_const_nm_per_a",
                c.torque_const_nm_per_a,
            )?;
            pos("signal_chain.force_v_per_n", c.force_v_per_n)?;
            pos("signal_chain.tacho_v_s_per_rad", c.tacho_v_s_per_rad)?;
            pos("signal_chain.adc_counts_per_v", c.adc_counts_per_v)?;
            pos(
                "signal_chain.encoder_counts_per_rev",
                c.encoder_counts_per_rev,
            )?;
        }
        if let Some(t) = &self.modal_table {
            let n = t.omega_sq.len();
            if n == 0 {
                return Err(bad("modal_table.omega_sq", 0.0, "needs at least one mode"));
            }
            for (i, &w) in t.omega_sq.iter().enumerate() {
                pos(&format!("modal_table.omega_sq[{i}]"), w)?;
            }
            if t.y_tip.len() != n {
                return Err(bad(
                    "modal_table.y_tip",
                    t.y_tip.len() as f64,
                    "length must equal omega_sq's",
                ));
            }
            if t.e.len() != n {
                return Err(bad(
                    "modal_table.e",
                    t.e.len() as f64,
                    "length must equal omega_sq's",
                ));
            }
            if t.c.len() != n || t.c.iter().any(|r| r.len() != n) {
                return Err(bad(
                    "modal_table.c",
                    t.c.len() as f64,
                    "must be n x n with n = omega_sq's length",
                ));
            }
            for (i, v) in t.y_tip.iter().enumerate() {
                fin(&format!("modal_table.y_tip[{i}]"), *v)?;
            }
            for (i, v) in t.e.iter().enumerate() {
                fin(&format!("modal_table.e[{i}]"), *v)?;
            }
            pos("modal_table.a", t.a)?;
            for i in 0..n {
                pos(&format!("modal_table.c[{i}][{i}]"), t.c[i][i])?;
                for j in 0..n {
                    fin(&format!("modal_table.c[{i}][{j}]"), t.c[i][j])?;
                    if (t.c[i][j] - t.c[j][i]).abs() > 1e-12 * (1.0 + t.c[i][j].abs()) {
                        return Err(bad(
                            &format!("modal_table.c[{i}][{j}]"),
                            t.c[i][j],
                            "must equal c[j][i]",
                        ));
                    }
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtins_load() {
        let p = Rig::paper();
        assert_eq!(p.modal_table.as_ref().unwrap().omega_sq.len(), 2);
        assert!(Rig::rigid().beam.is_none());
        let back = Rig::from_toml_str(&p.to_toml_string(), "roundtrip").unwrap();
        assert_eq!(back, p);
    }

    #[test]
    fn bad_value_names_key() {
        let text = PAPER_TOML.replace("length_m = 0.454", "length_m = -0.454");
        let err = Rig::from_toml_str(&text, "x.toml").unwrap_err().to_string();
        assert!(err.contains("beam.length_m"), "{err}");
        let text = PAPER_TOML.replace("mass_kg = 8.29e-4", "mass_kg = nan");
        let err = Rig::from_toml_str(&text, "x.toml").unwrap_err().to_string();
        assert!(err.contains("sensor.mass_kg"), "{err}");
    }

    #[test]
    fn unknown_key_names_key() {
        let text = PAPER_TOML.replace("tip_mass_kg = 0.0", "tip_mass = 0.0");
        let err = Rig::from_toml_str(&text, "x.toml").unwrap_err().to_string();
        assert!(err.contains("tip_mass") && err.contains("x.toml"), "{err}");
    }
}
