//! Parameters as data: a named, unit-carrying set with bounds, free/fixed flags and a log
//! scaling flag. It is what the model is built from ([`ArmModel::with_params`]), what
//! identification moves and what a fit file stores. Names follow cli.md (`mode1_hz`,
//! `mode1_zeta`, `friction_static_nm`, `sensor_stiffness_n_per_m`, `actuation_delay_s`,
//! `sensor_filter_hz`, `torque_limit_nm`, ...). Adding an effect adds its entries here and its
//! term in the dynamics; nothing else needs editing by hand.
//!
//! Bounds are scale-free ([`BoundRule`], `docs/rig-params.md`): levels that scale with the
//! rig (inertias, friction levels, the torque limit) are bounded relative to their start and
//! placed again when a data-driven estimate moves the start ([`ParamSet::set_start`]); a
//! signed torque offset is bounded by a multiple of the data's torque scale; a rig file may
//! state either side of any parameter's range (`[params.NAME]`, [`crate::rig::ParamSpec`]),
//! and a stated side never moves.

use crate::error::{Result, SimError};
use crate::model::{ArmModel, ContactSeparation, JointFriction, SensorFilter};
use crate::rig::ParamSpec;
use serde::{Deserialize, Serialize};

/// Every parameter name a model can have, besides `mode{i}_hz` and `mode{i}_zeta` (i ≥ 1).
pub const PARAM_NAMES: [&str; 17] = [
    "joint_inertia_kg_m2",
    "torque_offset_nm",
    "hub_inertia_kg_m2",
    "sensor_stiffness_n_per_m",
    "sensor_mass_kg",
    "contact_gap_m",
    "contact_restitution",
    "sensor_zeta",
    "friction_static_nm",
    "friction_coulomb_nm",
    "friction_static_neg_nm",
    "friction_coulomb_neg_nm",
    "friction_viscous_nms",
    "actuation_delay_s",
    "sensor_filter_hz",
    "torque_limit_nm",
    "command_gain",
];

/// Whether `name` is a parameter some model can have ([`PARAM_NAMES`], `mode{i}_hz`,
/// `mode{i}_zeta` with i ≥ 1).
pub fn is_param_name(name: &str) -> bool {
    if PARAM_NAMES.contains(&name) {
        return true;
    }
    let Some(rest) = name.strip_prefix("mode") else {
        return false;
    };
    let digits = rest
        .strip_suffix("_hz")
        .or_else(|| rest.strip_suffix("_zeta"));
    digits.is_some_and(|d| d.parse::<usize>().is_ok_and(|i| i >= 1) && !d.starts_with('0'))
}

/// Relative bounds of a positive level that scales with the rig (inertia, stiffness, torque
/// limit): `×10⁻³` to `×10³` of its start.
pub const LEVEL_SPAN: f64 = 1e3;

/// How a parameter's bounds follow its start.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(tag = "rule", rename_all = "snake_case")]
pub enum BoundRule {
    /// Fixed numbers: a physical range (a damping ratio, a restitution, a delay), or one that
    /// does not scale with the rig.
    #[default]
    Fixed,
    /// `[lower_factor · start, upper_factor · start]`, for a level that is positive (or, with
    /// `lower_factor = 0`, non-negative); placed again when the start moves.
    Relative {
        /// Lower bound as a factor of the start (0: the level may reach zero).
        lower_factor: f64,
        /// Upper bound as a factor of the start.
        upper_factor: f64,
    },
    /// `start ± factor · max(|start|, scale)` for a signed value (a torque offset): `scale`
    /// is the data's magnitude of that quantity (the rms command), once known.
    Signed {
        /// Half width as a multiple of the magnitude.
        factor: f64,
        /// Magnitude of the quantity in its unit (rms command once the data are seen).
        scale: f64,
    },
}

impl BoundRule {
    /// True for [`BoundRule::Fixed`] (left out of written parameter sets).
    pub fn is_fixed(&self) -> bool {
        *self == BoundRule::Fixed
    }

    /// The bounds this rule gives around `start`; `None` for [`BoundRule::Fixed`], or a
    /// relative rule whose start is not positive (it cannot place bounds).
    pub fn around(&self, start: f64) -> Option<(f64, f64)> {
        match *self {
            BoundRule::Fixed => None,
            BoundRule::Relative {
                lower_factor,
                upper_factor,
            } => (start.is_finite() && start > 0.0)
                .then_some((start * lower_factor, start * upper_factor)),
            BoundRule::Signed { factor, scale } => {
                let half = factor * start.abs().max(scale);
                (half.is_finite() && half > 0.0).then_some((start - half, start + half))
            }
        }
    }

    /// How the rule reads in messages.
    pub fn describe(&self) -> String {
        match *self {
            BoundRule::Fixed => "fixed".into(),
            BoundRule::Relative {
                lower_factor,
                upper_factor,
            } => {
                if lower_factor == 0.0 {
                    format!("0 to ×{upper_factor:e} of the start")
                } else {
                    format!("×{lower_factor:e} to ×{upper_factor:e} of the start")
                }
            }
            BoundRule::Signed { factor, scale } => {
                format!("the start ± {factor:e} × max(|start|, {scale:.4e})")
            }
        }
    }
}

/// Bounds a rig file states for one parameter (either side, or both): they replace the
/// rule's on the sides they give and never move.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StatedBounds {
    /// Where they were stated, e.g. `emps.toml [params.friction_coulomb_nm]`.
    pub origin: String,
    /// Stated lower bound, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lower: Option<f64>,
    /// Stated upper bound, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub upper: Option<f64>,
}

/// One named parameter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Param {
    /// Name (cli.md spelling).
    pub name: String,
    /// Value in SI units.
    pub value: f64,
    /// Unit, e.g. `Hz`, `N/m`, `N·m`.
    pub unit: String,
    /// Lower bound.
    pub lower: f64,
    /// Upper bound.
    pub upper: f64,
    /// Whether identification may move it.
    pub free: bool,
    /// Whether identification should move it on a log scale (positive, spans decades).
    pub log_scale: bool,
    /// How `lower` and `upper` follow the start ([`ParamSet::set_start`]).
    #[serde(default, skip_serializing_if = "BoundRule::is_fixed")]
    pub rule: BoundRule,
    /// The sides of the range a rig file states (they override the rule's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stated: Option<StatedBounds>,
}

impl Param {
    /// Places `lower` and `upper` around the current value: the rule's bounds (the current
    /// ones where the rule gives none), then the stated sides.
    fn place_bounds(&mut self) {
        if let Some((lo, hi)) = self.rule.around(self.value) {
            self.lower = lo;
            self.upper = hi;
        }
        if let Some(s) = &self.stated {
            if let Some(lo) = s.lower {
                self.lower = lo;
            }
            if let Some(hi) = s.upper {
                self.upper = hi;
            }
        }
    }

    /// Where the bound on one side comes from, for messages: the rig file's table, or the
    /// rule (`lower`: the lower side).
    pub fn bound_origin(&self, lower: bool) -> String {
        let stated = self
            .stated
            .as_ref()
            .filter(|s| if lower { s.lower } else { s.upper }.is_some());
        match stated {
            Some(s) => format!("stated in {}", s.origin),
            None if self.rule.is_fixed() => "the parameter's fixed range".into(),
            None => format!("relative: {}", self.rule.describe()),
        }
    }

    /// Whether the value lies within its bounds (and is finite).
    pub fn in_bounds(&self) -> bool {
        self.value.is_finite() && self.value >= self.lower && self.value <= self.upper
    }
}

/// An ordered set of parameters.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct ParamSet {
    /// The parameters, in a stable order.
    pub params: Vec<Param>,
}

impl ParamSet {
    #[allow(clippy::too_many_arguments)] // one row of the parameter table
    fn push(
        &mut self,
        name: impl Into<String>,
        value: f64,
        unit: &str,
        lower: f64,
        upper: f64,
        free: bool,
        log: bool,
    ) {
        self.params.push(Param {
            name: name.into(),
            value,
            unit: unit.to_string(),
            lower,
            upper,
            free,
            log_scale: log,
            rule: BoundRule::Fixed,
            stated: None,
        });
    }

    /// [`Self::push`] with bounds from `rule` around `value` (`fallback` where the rule
    /// cannot place them: a relative rule on a zero start).
    #[allow(clippy::too_many_arguments)] // one row of the parameter table
    fn push_rule(
        &mut self,
        name: impl Into<String>,
        value: f64,
        unit: &str,
        rule: BoundRule,
        fallback: (f64, f64),
        free: bool,
        log: bool,
    ) {
        let (lower, upper) = rule.around(value).unwrap_or(fallback);
        self.push(name, value, unit, lower, upper, free, log);
        if let Some(q) = self.params.last_mut() {
            q.rule = rule;
        }
    }

    /// The parameter set of a model: every quantity the model's physics uses, for the
    /// effects that are on. Bounds follow [`BoundRule`]s around the model's values (levels
    /// ×10⁻³–10³, friction levels 0–×10³, the torque offset ± 10³ × max(|start|, 0.01 N·m)
    /// until the data's torque scale is known; modal frequencies ×0.2–5 and the sensor ×0.01–100
    /// as before), then the sides the rig file states ([`ArmModel::param_specs`]).
    pub fn from_model(m: &ArmModel) -> ParamSet {
        let level = BoundRule::Relative {
            lower_factor: 1.0 / LEVEL_SPAN,
            upper_factor: LEVEL_SPAN,
        };
        let friction_rule = BoundRule::Relative {
            lower_factor: 0.0,
            upper_factor: LEVEL_SPAN,
        };
        let mut p = ParamSet::default();
        if m.n_modes() == 0 {
            let i = m.hub_inertia_kg_m2;
            p.push_rule(
                "joint_inertia_kg_m2",
                i,
                "kg·m²",
                level,
                (i * 1e-3, i * 1e3),
                true,
                true,
            );
            // Before the data are seen, 0.01 N·m sets the scale of a zero offset (±10 N·m, the
            // bound of before); the inverse-dynamics start replaces it with the rms command.
            p.push_rule(
                "torque_offset_nm",
                m.torque_offset_nm,
                "N·m",
                BoundRule::Signed {
                    factor: LEVEL_SPAN,
                    scale: 1e-2,
                },
                (-10.0, 10.0),
                true,
                false,
            );
        } else {
            let i = m.hub_inertia_kg_m2;
            p.push_rule(
                "hub_inertia_kg_m2",
                i,
                "kg·m²",
                level,
                (i * 1e-3, i * 1e3),
                false,
                true,
            );
        }
        if let Some(g) = m.command_gain {
            p.push_rule(
                "command_gain",
                g,
                "N·m/unit",
                level,
                (g * 1e-3, g * 1e3),
                true,
                true,
            );
        }
        for (k, hz) in m.modal.modal_hz().iter().enumerate() {
            p.push_rule(
                format!("mode{}_hz", k + 1),
                *hz,
                "Hz",
                BoundRule::Relative {
                    lower_factor: 0.2,
                    upper_factor: 5.0,
                },
                (hz * 0.2, hz * 5.0),
                true,
                true,
            );
        }
        if let Some(s) = &m.sensor {
            let sensor_rule = BoundRule::Relative {
                lower_factor: 0.01,
                upper_factor: 100.0,
            };
            let k = s.stiffness_n_per_m;
            p.push_rule(
                "sensor_stiffness_n_per_m",
                k,
                "N/m",
                sensor_rule,
                (k * 0.01, k * 100.0),
                true,
                true,
            );
            let ms = s.mass_kg;
            p.push_rule(
                "sensor_mass_kg",
                ms,
                "kg",
                sensor_rule,
                (ms * 0.01, ms * 100.0),
                false,
                true,
            );
        }
        let e = &m.effects;
        if let Some(c) = &e.contact_separation {
            p.push("contact_gap_m", c.gap_m, "m", -2e-3, 2e-3, true, false);
            p.push(
                "contact_restitution",
                c.restitution,
                "1",
                0.0,
                1.0,
                true,
                false,
            );
            p.push("sensor_zeta", c.sensor_zeta, "1", 1e-4, 0.5, true, true);
        }
        if let Some(f) = &e.joint_friction {
            // A zero level cannot place relative bounds: the model's largest friction level
            // sets them then (5 N·m, the bound of before, when every level is zero).
            let largest = [f.static_nm, f.coulomb_nm, f.static_neg(), f.coulomb_neg()]
                .into_iter()
                .filter(|v| v.is_finite())
                .fold(0.0f64, f64::max);
            let fallback = (
                0.0,
                if largest > 0.0 {
                    LEVEL_SPAN * largest
                } else {
                    5.0
                },
            );
            let push_level = |p: &mut ParamSet, name: &str, v: f64, unit: &str| {
                p.push_rule(name, v, unit, friction_rule, fallback, true, false)
            };
            push_level(&mut p, "friction_static_nm", f.static_nm, "N·m");
            push_level(&mut p, "friction_coulomb_nm", f.coulomb_nm, "N·m");
            if f.asymmetric() {
                push_level(&mut p, "friction_static_neg_nm", f.static_neg(), "N·m");
                push_level(&mut p, "friction_coulomb_neg_nm", f.coulomb_neg(), "N·m");
            }
            push_level(&mut p, "friction_viscous_nms", f.viscous_nms, "N·m·s/rad");
        }
        if let Some(z) = &e.modal_damping {
            for (k, v) in z.iter().enumerate().take(m.n_modes()) {
                p.push(
                    format!("mode{}_zeta", k + 1),
                    *v,
                    "1",
                    1e-5,
                    0.5,
                    true,
                    true,
                );
            }
        }
        if let Some(d) = e.actuation_delay_s {
            p.push("actuation_delay_s", d, "s", 0.0, 0.05, true, false);
        }
        if let Some(f) = &e.sensor_filter {
            p.push("sensor_filter_hz", f.cutoff_hz, "Hz", 1.0, 1e5, true, true);
        }
        if let Some(l) = e.torque_saturation_nm {
            p.push_rule("torque_limit_nm", l, "N·m", level, (1e-3, 1e3), true, true);
        }
        p.apply_specs(&m.param_specs);
        p
    }

    /// Puts the bounds a rig file states (`[params.NAME]`) in place of the rule's, on the
    /// sides it states. Specs of parameters this set does not have are skipped (a rig file
    /// may bound the parameters of effects that are off). Starts are not applied here (see
    /// [`ArmModel::with_stated_starts`]).
    pub fn apply_specs(&mut self, specs: &std::collections::BTreeMap<String, ParamSpec>) {
        for (name, spec) in specs {
            let Some(q) = self.params.iter_mut().find(|q| &q.name == name) else {
                continue;
            };
            if spec.lower.is_some() || spec.upper.is_some() {
                q.stated = Some(StatedBounds {
                    origin: spec.origin.clone(),
                    lower: spec.lower,
                    upper: spec.upper,
                });
                q.place_bounds();
            }
        }
    }

    /// The parameter `name`, to change; an error naming it when the set has none.
    fn param_mut(&mut self, name: &str) -> Result<&mut Param> {
        self.params
            .iter_mut()
            .find(|q| q.name == name)
            .ok_or_else(|| SimError::UnknownParam {
                name: name.to_string(),
            })
    }

    /// Moves the start of `name` to `value` and places its bounds around it by its
    /// [`BoundRule`]: for a data-driven estimate that may lie decades from the rig's value.
    /// The bounds are stretched to keep the previous start inside (the fit still evaluates
    /// its cost there). Refused, with the bounds in the error, when `value` is not finite,
    /// lies beyond a side the rig file states, or beyond fixed bounds, or when a relative
    /// rule's level would be negative.
    pub fn set_start(&mut self, name: &str, value: f64) -> Result<()> {
        let q = self.param_mut(name)?;
        let mut moved = q.clone();
        moved.value = value;
        moved.place_bounds();
        let previous = q.value;
        if previous.is_finite() && moved.rule.around(value).is_some() {
            let keep = |v: f64, stated: Option<f64>| stated.is_none() && v.is_finite();
            let stated = moved.stated.as_ref();
            if keep(previous, stated.and_then(|s| s.lower)) {
                moved.lower = moved.lower.min(previous - 1e-9 * previous.abs());
            }
            if keep(previous, stated.and_then(|s| s.upper)) {
                moved.upper = moved.upper.max(previous + 1e-9 * previous.abs());
            }
        }
        if !moved.in_bounds() {
            return Err(SimError::ParamOutOfBounds {
                name: name.to_string(),
                value,
                lower: moved.lower,
                upper: moved.upper,
            });
        }
        *q = moved;
        Ok(())
    }

    /// Sets the data's magnitude of a signed parameter ([`BoundRule::Signed`]'s `scale`, e.g.
    /// the rms command for the torque offset) and places its bounds again around its value
    /// (stretched to keep the previous bounds' start inside). No-op for other rules.
    pub fn set_scale(&mut self, name: &str, scale: f64) -> Result<()> {
        let q = self.param_mut(name)?;
        if let BoundRule::Signed { factor, .. } = q.rule {
            if !(scale.is_finite() && scale > 0.0) {
                return Err(SimError::InvalidInput {
                    what: "parameter scale",
                    value: scale,
                    reason: "must be finite and > 0",
                });
            }
            q.rule = BoundRule::Signed { factor, scale };
            let value = q.value;
            self.set_start(name, value)?;
        }
        Ok(())
    }

    /// The first parameter whose value lies outside its bounds (or is not finite).
    pub fn first_out_of_bounds(&self) -> Option<&Param> {
        self.params.iter().find(|p| !p.in_bounds())
    }

    /// Parameter by name.
    pub fn param(&self, name: &str) -> Option<&Param> {
        self.params.iter().find(|p| p.name == name)
    }

    /// Value by name.
    pub fn get(&self, name: &str) -> Option<f64> {
        self.params.iter().find(|p| p.name == name).map(|p| p.value)
    }

    /// Sets a value by name, checking finiteness and bounds.
    pub fn set(&mut self, name: &str, value: f64) -> Result<()> {
        let p = self
            .params
            .iter_mut()
            .find(|p| p.name == name)
            .ok_or_else(|| SimError::UnknownParam {
                name: name.to_string(),
            })?;
        if !value.is_finite() || value < p.lower || value > p.upper {
            return Err(SimError::ParamOutOfBounds {
                name: name.to_string(),
                value,
                lower: p.lower,
                upper: p.upper,
            });
        }
        p.value = value;
        Ok(())
    }

    /// Names of the free parameters, in order.
    pub fn free_names(&self) -> Vec<&str> {
        self.params
            .iter()
            .filter(|p| p.free)
            .map(|p| p.name.as_str())
            .collect()
    }

    /// Free parameters in optimiser coordinates (`ln v` for log-scaled ones).
    pub fn free_vector(&self) -> Vec<f64> {
        self.params
            .iter()
            .filter(|p| p.free)
            .map(|p| if p.log_scale { p.value.ln() } else { p.value })
            .collect()
    }

    /// Sets the free parameters from optimiser coordinates (inverse of [`Self::free_vector`]).
    pub fn set_free_vector(&mut self, v: &[f64]) -> Result<()> {
        let names: Vec<String> = self.free_names().iter().map(|s| s.to_string()).collect();
        if names.len() != v.len() {
            return Err(SimError::InvalidInput {
                what: "free vector length",
                value: v.len() as f64,
                reason: "must equal the number of free parameters",
            });
        }
        for (name, &x) in names.iter().zip(v) {
            let log = self
                .params
                .iter()
                .find(|p| &p.name == name)
                .map(|p| p.log_scale)
                .unwrap_or(false);
            self.set(name, if log { x.exp() } else { x })?;
        }
        Ok(())
    }

    /// Name → value map (for JSON `params`).
    pub fn to_map(&self) -> std::collections::BTreeMap<String, f64> {
        self.params
            .iter()
            .map(|p| (p.name.clone(), p.value))
            .collect()
    }
}

impl ArmModel {
    /// This model's parameter set.
    pub fn params(&self) -> ParamSet {
        ParamSet::from_model(self)
    }

    /// A copy of this model with the starts its rig file states (`[params.NAME] start = ..`)
    /// applied to the parameters the model has (after its effects are on: a friction start
    /// needs `joint_friction`). Refused, naming the parameter, when a start lies outside its
    /// bounds (the stated ones are checked at rig load; the rule's are placed around it).
    pub fn with_stated_starts(&self) -> Result<ArmModel> {
        let mut p = self.params();
        let mut any = false;
        for (name, spec) in &self.param_specs {
            if let (Some(v), true) = (spec.start, p.get(name).is_some()) {
                p.set_start(name, v)?;
                any = true;
            }
        }
        if !any {
            return Ok(self.clone());
        }
        // A Coulomb start above a breakaway level nobody stated lifts the breakaway to 1.05 ×
        // Coulomb, as the fit's start does (the joint would slip below its Coulomb level).
        for (st, co) in [
            ("friction_static_nm", "friction_coulomb_nm"),
            ("friction_static_neg_nm", "friction_coulomb_neg_nm"),
        ] {
            let stated = |n: &str| self.param_specs.get(n).is_some_and(|s| s.start.is_some());
            if let (Some(s), Some(c)) = (p.get(st), p.get(co)) {
                if s < c && !stated(st) {
                    p.set_start(st, 1.05 * c)?;
                }
            }
        }
        self.with_params(&p)
    }

    /// A copy of this model with the values of `p` applied. Names `p` has and the model does
    /// not use are refused, so a parameter cannot be silently ignored.
    pub fn with_params(&self, p: &ParamSet) -> Result<ArmModel> {
        let mut m = self.clone();
        let own = self.params();
        for q in &p.params {
            if own.get(&q.name).is_none() {
                return Err(SimError::UnknownParam {
                    name: q.name.clone(),
                });
            }
            let v = q.value;
            let name = q.name.as_str();
            if let Some(idx) = name
                .strip_prefix("mode")
                .and_then(|r| r.strip_suffix("_hz"))
            {
                let i: usize = idx
                    .parse::<usize>()
                    .map_err(|_| SimError::UnknownParam { name: name.into() })?
                    - 1;
                m.modal.omega_sq[i] = (std::f64::consts::TAU * v).powi(2);
                continue;
            }
            if let Some(idx) = name
                .strip_prefix("mode")
                .and_then(|r| r.strip_suffix("_zeta"))
            {
                let i: usize = idx
                    .parse::<usize>()
                    .map_err(|_| SimError::UnknownParam { name: name.into() })?
                    - 1;
                if let Some(z) = m.effects.modal_damping.as_mut() {
                    z[i] = v;
                }
                continue;
            }
            match name {
                "joint_inertia_kg_m2" | "hub_inertia_kg_m2" => m.hub_inertia_kg_m2 = v,
                "torque_offset_nm" => m.torque_offset_nm = v,
                "sensor_stiffness_n_per_m" => {
                    m.sensor.as_mut().expect("has sensor").stiffness_n_per_m = v
                }
                "sensor_mass_kg" => m.sensor.as_mut().expect("has sensor").mass_kg = v,
                "contact_gap_m" => contact(&mut m).gap_m = v,
                "contact_restitution" => contact(&mut m).restitution = v,
                "sensor_zeta" => contact(&mut m).sensor_zeta = v,
                "friction_static_nm" => friction(&mut m).static_nm = v,
                "friction_coulomb_nm" => friction(&mut m).coulomb_nm = v,
                "friction_viscous_nms" => friction(&mut m).viscous_nms = v,
                "friction_static_neg_nm" => friction(&mut m).static_neg_nm = Some(v),
                "friction_coulomb_neg_nm" => friction(&mut m).coulomb_neg_nm = Some(v),
                "actuation_delay_s" => m.effects.actuation_delay_s = Some(v),
                "sensor_filter_hz" => filter(&mut m).cutoff_hz = v,
                "torque_limit_nm" => m.effects.torque_saturation_nm = Some(v),
                "command_gain" => m.command_gain = Some(v),
                other => {
                    return Err(SimError::UnknownParam {
                        name: other.to_string(),
                    })
                }
            }
        }
        // The mode shapes follow the hub (Eq. 2) where the model knows its beam.
        if m.hub_inertia_kg_m2 != self.hub_inertia_kg_m2 {
            if let Some(beam) = &self.shape_beam {
                crate::hub_shapes::follow_hub(&mut m, beam, self.hub_inertia_kg_m2)?;
            }
        }
        Ok(m)
    }
}

fn contact(m: &mut ArmModel) -> &mut ContactSeparation {
    m.effects
        .contact_separation
        .as_mut()
        .expect("param present only with the effect")
}
fn friction(m: &mut ArmModel) -> &mut JointFriction {
    m.effects
        .joint_friction
        .as_mut()
        .expect("param present only with the effect")
}
fn filter(m: &mut ArmModel) -> &mut SensorFilter {
    m.effects
        .sensor_filter
        .as_mut()
        .expect("param present only with the effect")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ModeSource, Rig};

    #[test]
    fn round_trip_and_bounds() {
        let m = ArmModel::from_rig(&Rig::paper(), ModeSource::Table, None).unwrap();
        let mut p = m.params();
        let hz = p.get("mode1_hz").unwrap();
        assert!((hz - 2.213e4f64.sqrt() / std::f64::consts::TAU).abs() < 1e-9);
        p.set("mode1_hz", 25.0).unwrap();
        let m2 = m.with_params(&p).unwrap();
        assert!((m2.modal.omega_sq[0] - (std::f64::consts::TAU * 25.0).powi(2)).abs() < 1e-6);
        assert!(p.set("mode1_hz", -1.0).is_err());
        assert!(p.set("no_such", 1.0).is_err());
        let v = p.free_vector();
        p.set_free_vector(&v).unwrap();
        assert!((p.get("mode1_hz").unwrap() - 25.0).abs() < 1e-12);
    }

    fn rigid_with_friction(extra_toml: &str) -> ArmModel {
        let text = format!("{}\n{extra_toml}", crate::rig::RIGID_TOML);
        let rig = Rig::from_toml_str(&text, "axis.toml").unwrap();
        let base = ArmModel::from_rig(&rig, ModeSource::Solve, None).unwrap();
        let e = crate::Effects::parse("joint_friction", 0, None, base.rig_torque_limit_nm).unwrap();
        base.with_effects(&rig, e).unwrap()
    }

    #[test]
    fn relative_bounds_follow_a_start_decades_away() {
        let m = rigid_with_friction("");
        let mut p = m.params();
        let j0 = m.hub_inertia_kg_m2;
        let q = p.param("joint_inertia_kg_m2").unwrap();
        assert_eq!((q.lower, q.upper), (j0 * 1e-3, j0 * 1e3));
        // ×10⁵ of the rig's value: refused by set, placed by set_start (the old start kept
        // inside), then the rule's ×10⁻³–10³ around it.
        assert!(p.set("joint_inertia_kg_m2", 95.0).is_err());
        p.set_start("joint_inertia_kg_m2", 95.0).unwrap();
        let q = p.param("joint_inertia_kg_m2").unwrap();
        assert_eq!(q.value, 95.0);
        assert!(q.lower <= j0 && q.lower > 0.999 * j0, "{q:?}");
        assert_eq!(q.upper, 95.0 * 1e3);
        // Friction: 0 to ×10³ of the start.
        p.set_start("friction_coulomb_nm", 20.0).unwrap();
        let q = p.param("friction_coulomb_nm").unwrap();
        assert_eq!((q.lower, q.upper), (0.0, 2e4));
        assert!(p.set_start("friction_coulomb_nm", -1.0).is_err());
        // The offset: ± 10³ × max(|start|, scale), the scale from the data.
        let q = p.param("torque_offset_nm").unwrap();
        assert_eq!((q.lower, q.upper), (-10.0, 10.0));
        p.set_scale("torque_offset_nm", 50.0).unwrap();
        p.set_start("torque_offset_nm", -3.0).unwrap();
        let q = p.param("torque_offset_nm").unwrap();
        assert_eq!((q.lower, q.upper), (-3.0 - 5e4, -3.0 + 5e4));
        assert!(p.first_out_of_bounds().is_none());
        // Fixed bounds do not move.
        let paper = ArmModel::from_rig(&Rig::paper(), ModeSource::Table, None).unwrap();
        let e = crate::Effects::parse("contact_separation", 2, None, None).unwrap();
        let mut p = paper.with_effects(&Rig::paper(), e).unwrap().params();
        assert!(p.set_start("contact_restitution", 2.0).is_err());
    }

    #[test]
    fn stated_bounds_replace_the_rule_and_stay() {
        let m = rigid_with_friction(
            "[params.friction_coulomb_nm]\nupper = 200.0\n\n[params.joint_inertia_kg_m2]\nlower = 1e-4\nupper = 1.0\n",
        );
        let mut p = m.params();
        let q = p.param("friction_coulomb_nm").unwrap().clone();
        assert_eq!((q.lower, q.upper), (0.0, 200.0));
        assert!(q
            .bound_origin(false)
            .contains("axis.toml [params.friction_coulomb_nm]"));
        assert!(
            q.bound_origin(true).starts_with("relative"),
            "{}",
            q.bound_origin(true)
        );
        p.set_start("friction_coulomb_nm", 150.0).unwrap();
        assert_eq!(p.param("friction_coulomb_nm").unwrap().upper, 200.0);
        let err = p
            .set_start("friction_coulomb_nm", 2.8e8)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("friction_coulomb_nm") && err.contains("200"),
            "{err}"
        );
        let q = p.param("joint_inertia_kg_m2").unwrap();
        assert_eq!((q.lower, q.upper), (1e-4, 1.0));
        assert!(p.set_start("joint_inertia_kg_m2", 2.0).is_err());
    }

    #[test]
    fn stated_starts_apply_after_the_effects() {
        let m = rigid_with_friction(
            "[params.friction_coulomb_nm]\nstart = 0.5\nupper = 2.0\n\n[params.friction_static_nm]\nstart = 0.6\n",
        );
        let s = m.with_stated_starts().unwrap();
        let f = s.effects.joint_friction.as_ref().unwrap();
        assert_eq!((f.coulomb_nm, f.static_nm), (0.5, 0.6));
        // A Coulomb start above the default breakaway (0.09) lifts it, as the fit would.
        let m = rigid_with_friction("[params.friction_coulomb_nm]\nstart = 2.0\n");
        let f = m
            .with_stated_starts()
            .unwrap()
            .effects
            .joint_friction
            .unwrap();
        assert_eq!((f.coulomb_nm, f.static_nm), (2.0, 2.1));
        // The starts are the model's values from then on, not re-applied by params().
        let mut p = s.params();
        p.set("friction_coulomb_nm", 0.4).unwrap();
        let again = s.with_params(&p).unwrap();
        assert_eq!(again.params().get("friction_coulomb_nm"), Some(0.4));
    }

    #[test]
    fn parameter_names() {
        for n in [
            "mode1_hz",
            "mode12_zeta",
            "friction_viscous_nms",
            "torque_offset_nm",
        ] {
            assert!(is_param_name(n), "{n}");
        }
        for n in ["mode0_hz", "mode_hz", "mode01_hz", "friction", "mode1_khz"] {
            assert!(!is_param_name(n), "{n}");
        }
        // Every name with_params knows is listed.
        let m = rigid_with_friction("");
        for q in m.params().params {
            assert!(is_param_name(&q.name), "{}", q.name);
        }
    }

    #[test]
    fn rigid_rig_params() {
        let m = ArmModel::from_rig(&Rig::rigid(), ModeSource::Table, None).unwrap();
        let p = m.params();
        assert!(p.get("joint_inertia_kg_m2").is_some() && p.get("torque_offset_nm").is_some());
        assert!(p.get("mode1_hz").is_none());
    }
}
