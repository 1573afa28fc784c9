//! Rig descriptions (serde/TOML) and the built-in rigs `paper` and `rigid`.
//!
//! A rig is what does not change between runs: the beam, the hub, the force sensor, the
//! controller's sample period and the Fig. 4 signal chain, plus optional tabulated modal data
//! (Table 2 for `paper`). Loading validates every number and names the key that is wrong.
//!
//! A rig file may also state the start and either bound of any parameter, one table per
//! parameter (`docs/rig-params.md`):
//!
//! ```toml
//! [params.friction_coulomb_nm]
//! start = 20.0
//! lower = 0.0
//! upper = 200.0
//! ```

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
    /// Start of the fitted gain from the logged command to the model's joint torque, for a
    /// rig whose logs carry no published calibration (device counts): the model's torque is
    /// `command_gain · tau_cmd`. Absent: the command is the joint torque in N·m (gain 1,
    /// not a parameter). With the hub angle logged in counts as well, the gain absorbs the
    /// encoder's counts per radian too (scaling every inertia and stiffness of the link by
    /// one factor is the same model as scaling its input).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub command_gain: Option<f64>,
    /// How many link modes the model keeps (default 2, the paper's; at most 8): a rig whose
    /// logs excite one mode states 1, and `unmodeled_mode` adds the next one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub n_modes: Option<usize>,
    /// The rig's own discrete loop (`[controller]`): runs whose metadata names no controller
    /// are replayed with it (docs/controllers.md). A run's own `controller` keys win.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub controller: Option<RigController>,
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
    /// Starts and bounds of parameters by name (`[params.NAME]`, the names of cli.md and
    /// [`crate::params::PARAM_NAMES`]); what is not stated follows the relative rules of
    /// [`crate::params::BoundRule`].
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub params: std::collections::BTreeMap<String, ParamSpec>,
}

/// The reference of a rig's controller: a logged column, or a constant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum ControllerReference {
    /// A constant reference.
    Constant(f64),
    /// A column of the run.
    Column(String),
}

/// A rig file's `[controller]`: the run metadata keys of a `controller = discrete` run
/// without their `controller_` prefix, coefficients as arrays (in powers of z⁻¹).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigController {
    /// Numerator of `C(z)` (with `den`; or the state space `a`, `b`, `c`, `d`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub num: Option<Vec<f64>>,
    /// Denominator of `C(z)`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub den: Option<Vec<f64>>,
    /// State matrix, row-major.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub a: Option<Vec<f64>>,
    /// Input column.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub b: Option<Vec<f64>>,
    /// Output row.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub c: Option<Vec<f64>>,
    /// Feedthrough.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub d: Option<f64>,
    /// The reference: a logged column's name or a number.
    pub reference: ControllerReference,
    /// The measured signal fed back: `theta`, `theta_dot` or `force`.
    pub feedback: String,
    /// Lower limit of the command.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub output_min: Option<f64>,
    /// Upper limit of the command.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub output_max: Option<f64>,
}

impl RigController {
    /// The run metadata it stands for (`controller = discrete`, `controller_num`, ...).
    pub fn metadata(&self) -> Vec<(String, String)> {
        use crate::controller::format_coefficients as fc;
        let mut m = vec![(
            "controller".to_string(),
            crate::controller::DISCRETE.to_string(),
        )];
        let mut put = |k: &str, v: Option<String>| {
            if let Some(v) = v {
                m.push((format!("controller_{k}"), v));
            }
        };
        put("num", self.num.as_deref().map(fc));
        put("den", self.den.as_deref().map(fc));
        put("a", self.a.as_deref().map(fc));
        put("b", self.b.as_deref().map(fc));
        put("c", self.c.as_deref().map(fc));
        put("d", self.d.map(|v| format!("{v}")));
        put(
            "reference",
            Some(match &self.reference {
                ControllerReference::Constant(v) => format!("{v}"),
                ControllerReference::Column(c) => c.clone(),
            }),
        );
        put("feedback", Some(self.feedback.clone()));
        put("output_min", self.output_min.map(|v| format!("{v}")));
        put("output_max", self.output_max.map(|v| format!("{v}")));
        m
    }
}

/// One parameter's start and bounds in a rig file (`[params.NAME]`), in the parameter's SI
/// unit (the unit its name ends in). Every key is optional, at least one is given.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParamSpec {
    /// Where the fit starts when the data give no estimate of the parameter (a rigid joint's
    /// inverse-dynamics regression replaces it, within the stated bounds). Default: the rig's
    /// or the effect's value.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start: Option<f64>,
    /// Lower bound; never moved by the fit. Default: relative to the start.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lower: Option<f64>,
    /// Upper bound; never moved by the fit. Default: relative to the start.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub upper: Option<f64>,
    /// Where the table was read (`FILE [params.NAME]`), for messages; not part of the TOML.
    #[serde(skip)]
    pub origin: String,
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
        let mut rig: Rig = toml::from_str(text).map_err(|e| SimError::RigParse {
            path: origin.to_string(),
            message: e.to_string().trim_end().to_string(),
        })?;
        for (name, spec) in rig.params.iter_mut() {
            spec.origin = format!("{origin} [params.{name}]");
        }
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
        if let Some(n) = self.n_modes {
            if !(1..=8).contains(&n) || self.beam.is_none() {
                return Err(SimError::RigParse {
                    path: origin.to_string(),
                    message: format!(
                        "n_modes = {n}: a rig with a [beam] keeps 1 to 8 link modes (a rigid \
                         joint has none)"
                    ),
                });
            }
        }
        if let Some(c) = &self.controller {
            // The same checks as a run's metadata (a column reference is checked per run).
            let meta = c.metadata();
            let any_column = |_: &str| Some(vec![0.0]);
            crate::controller::DiscreteController::from_metadata(&meta, &any_column).map_err(
                |e| SimError::RigParse {
                    path: origin.to_string(),
                    message: format!("[controller]: {}", e.to_string().replace("controller_", "")),
                },
            )?;
        }
        if let Some(v) = self.command_gain {
            pos("command_gain", v)?;
            if self.beam.is_none() {
                return Err(SimError::RigParse {
                    path: origin.to_string(),
                    message: "command_gain needs a [beam]: a rigid joint's gain and inertia \
                              cannot be told apart (state the joint inertia in the command's \
                              units instead)"
                        .into(),
                });
            }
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
        self.validate_params(origin)
    }

    /// The rig's own value of parameter `name` (the start of a fit from this rig), where the
    /// rig holds it.
    fn own_value(&self, name: &str) -> Option<(&'static str, f64)> {
        match name {
            "joint_inertia_kg_m2" | "hub_inertia_kg_m2" => {
                Some(("hub_inertia_kg_m2", self.hub_inertia_kg_m2))
            }
            "torque_limit_nm" => self.torque_limit_nm.map(|v| ("torque_limit_nm", v)),
            "command_gain" => self.command_gain.map(|v| ("command_gain", v)),
            "sensor_stiffness_n_per_m" => self
                .sensor
                .as_ref()
                .map(|s| ("sensor.stiffness_n_per_m", s.stiffness_n_per_m)),
            "sensor_mass_kg" => self.sensor.as_ref().map(|s| ("sensor.mass_kg", s.mass_kg)),
            "sensor_filter_hz" => self
                .sensor
                .as_ref()
                .and_then(|s| s.filter_hz)
                .map(|v| ("sensor.filter_hz", v)),
            _ => None,
        }
    }

    /// Checks the `[params.NAME]` tables: known names that this kind of rig can have, finite
    /// numbers, `lower < upper`, a start within the stated bounds, and the rig's own value
    /// within them where no start is given.
    fn validate_params(&self, origin: &str) -> Result<()> {
        let bad = |key: String, value: f64, reason: &'static str| SimError::InvalidRigValue {
            rig: origin.to_string(),
            key,
            value,
            reason,
        };
        let refuse = |name: &str, message: String| SimError::RigParse {
            path: origin.to_string(),
            message: format!("[params.{name}]: {message}"),
        };
        for (name, spec) in &self.params {
            if !crate::params::is_param_name(name) {
                return Err(refuse(
                    name,
                    format!(
                        "not a parameter name (known: {}, mode<i>_hz, mode<i>_zeta)",
                        crate::params::PARAM_NAMES.join(", ")
                    ),
                ));
            }
            let flexible = name == "hub_inertia_kg_m2" || name.starts_with("mode");
            if self.beam.is_none() && flexible {
                return Err(refuse(
                    name,
                    "a rig without a [beam] has no link modes or hub (its inertia is \
                     joint_inertia_kg_m2)"
                        .into(),
                ));
            }
            if self.beam.is_some() && (name == "joint_inertia_kg_m2" || name == "torque_offset_nm")
            {
                return Err(refuse(
                    name,
                    "only a rig without a [beam] has it (with a beam the inertia is \
                     hub_inertia_kg_m2)"
                        .into(),
                ));
            }
            let needs_sensor = name.starts_with("sensor_") && name != "sensor_filter_hz"
                || name.starts_with("contact_");
            if self.sensor.is_none() && needs_sensor {
                return Err(refuse(name, "the rig has no [sensor]".into()));
            }
            if name == "command_gain" && self.command_gain.is_none() {
                return Err(refuse(
                    name,
                    "the rig states no command_gain (give `command_gain = START` to fit one)"
                        .into(),
                ));
            }
            if spec.start.is_none() && spec.lower.is_none() && spec.upper.is_none() {
                return Err(refuse(
                    name,
                    "states nothing (give start, lower or upper)".into(),
                ));
            }
            for (k, v) in [
                ("start", spec.start),
                ("lower", spec.lower),
                ("upper", spec.upper),
            ] {
                if let Some(v) = v {
                    if !v.is_finite() {
                        return Err(bad(format!("params.{name}.{k}"), v, "must be finite"));
                    }
                }
            }
            if let (Some(lo), Some(hi)) = (spec.lower, spec.upper) {
                if lo >= hi {
                    return Err(bad(
                        format!("params.{name}.lower"),
                        lo,
                        "must be below params.<name>.upper",
                    ));
                }
            }
            // The start the fit would take: the stated one, else the rig's own value.
            let (start_key, start) = match (spec.start, self.own_value(name)) {
                (Some(v), _) => (format!("params.{name}.start"), Some(v)),
                (None, Some((key, v))) => (key.to_string(), Some(v)),
                (None, None) => (String::new(), None),
            };
            if let Some(v) = start {
                if spec.lower.is_some_and(|lo| v < lo) {
                    return Err(bad(
                        start_key,
                        v,
                        "the start lies below the lower bound of its [params] table",
                    ));
                }
                if spec.upper.is_some_and(|hi| v > hi) {
                    return Err(bad(
                        start_key,
                        v,
                        "the start lies above the upper bound of its [params] table",
                    ));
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
    fn params_tables_parse_and_round_trip() {
        let text = format!(
            "{RIGID_TOML}\n[params.friction_coulomb_nm]\nstart = 20.0\nlower = 0.0\nupper = 200.0\n\n\
             [params.joint_inertia_kg_m2]\nupper = 1.0\n"
        );
        let r = Rig::from_toml_str(&text, "emps.toml").unwrap();
        let s = &r.params["friction_coulomb_nm"];
        assert_eq!(
            (s.start, s.lower, s.upper),
            (Some(20.0), Some(0.0), Some(200.0))
        );
        assert_eq!(s.origin, "emps.toml [params.friction_coulomb_nm]");
        let back = Rig::from_toml_str(&r.to_toml_string(), "emps.toml").unwrap();
        assert_eq!(back, r);
    }

    #[test]
    fn bad_params_tables_name_file_and_key() {
        let cases = [
            ("[params.friction]\nupper = 1.0\n", "params.friction"),
            (
                "[params.friction_coulomb_nm]\nupper = 1.0\nmax = 2.0\n",
                "max",
            ),
            ("[params.friction_coulomb_nm]\n", "states nothing"),
            (
                "[params.friction_coulomb_nm]\nlower = 2.0\nupper = 1.0\n",
                "params.friction_coulomb_nm.lower",
            ),
            (
                "[params.friction_coulomb_nm]\nstart = 300.0\nupper = 200.0\n",
                "params.friction_coulomb_nm.start",
            ),
            (
                "[params.friction_coulomb_nm]\nupper = inf\n",
                "must be finite",
            ),
            // The rig's own inertia is the start: it must lie within stated bounds.
            (
                "[params.joint_inertia_kg_m2]\nlower = 1.0\n",
                "hub_inertia_kg_m2",
            ),
            ("[params.mode1_hz]\nupper = 30.0\n", "[beam]"),
            (
                "[params.sensor_stiffness_n_per_m]\nupper = 3.0\n",
                "[sensor]",
            ),
        ];
        for (extra, want) in cases {
            let text = format!("{RIGID_TOML}\n{extra}");
            let err = Rig::from_toml_str(&text, "axis.toml")
                .unwrap_err()
                .to_string();
            assert!(
                err.contains("axis.toml") && err.contains(want),
                "{extra}: {err}"
            );
        }
        let text = format!("{PAPER_TOML}\n[params.joint_inertia_kg_m2]\nupper = 1.0\n");
        let err = Rig::from_toml_str(&text, "arm.toml")
            .unwrap_err()
            .to_string();
        assert!(err.contains("hub_inertia_kg_m2"), "{err}");
        let text = format!("{PAPER_TOML}\n[params.mode1_hz]\nlower = 10.0\nupper = 40.0\n");
        assert!(Rig::from_toml_str(&text, "arm.toml").is_ok());
    }

    #[test]
    fn unknown_key_names_key() {
        let text = PAPER_TOML.replace("tip_mass_kg = 0.0", "tip_mass = 0.0");
        let err = Rig::from_toml_str(&text, "x.toml").unwrap_err().to_string();
        assert!(err.contains("tip_mass") && err.contains("x.toml"), "{err}");
    }
}
