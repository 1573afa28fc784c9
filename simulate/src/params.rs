//! Parameters as data: a named, unit-carrying set with bounds, free/fixed flags and a log
//! scaling flag. It is what the model is built from ([`ArmModel::with_params`]), what
//! identification moves and what a fit file stores. Names follow cli.md (`mode1_hz`,
//! `mode1_zeta`, `friction_static_nm`, `sensor_stiffness_n_per_m`, `actuation_delay_s`,
//! `sensor_filter_hz`, `torque_limit_nm`, ...). Adding an effect adds its entries here and its
//! term in the dynamics; nothing else needs editing by hand.

use crate::error::{Result, SimError};
use crate::model::{ArmModel, ContactSeparation, JointFriction, SensorFilter};
use serde::{Deserialize, Serialize};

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
        });
    }

    /// The parameter set of a model: every quantity the model's physics uses, for the
    /// effects that are on.
    pub fn from_model(m: &ArmModel) -> ParamSet {
        let mut p = ParamSet::default();
        if m.n_modes() == 0 {
            let i = m.hub_inertia_kg_m2;
            p.push(
                "joint_inertia_kg_m2",
                i,
                "kg·m²",
                i * 1e-3,
                i * 1e3,
                true,
                true,
            );
            p.push(
                "torque_offset_nm",
                m.torque_offset_nm,
                "N·m",
                -10.0,
                10.0,
                true,
                false,
            );
        } else {
            let i = m.hub_inertia_kg_m2;
            p.push(
                "hub_inertia_kg_m2",
                i,
                "kg·m²",
                i * 0.1,
                i * 10.0,
                false,
                true,
            );
        }
        for (k, hz) in m.modal.modal_hz().iter().enumerate() {
            p.push(
                format!("mode{}_hz", k + 1),
                *hz,
                "Hz",
                hz * 0.2,
                hz * 5.0,
                true,
                true,
            );
        }
        if let Some(s) = &m.sensor {
            let k = s.stiffness_n_per_m;
            p.push(
                "sensor_stiffness_n_per_m",
                k,
                "N/m",
                k * 0.01,
                k * 100.0,
                true,
                true,
            );
            let ms = s.mass_kg;
            p.push(
                "sensor_mass_kg",
                ms,
                "kg",
                ms * 0.01,
                ms * 100.0,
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
            p.push(
                "friction_static_nm",
                f.static_nm,
                "N·m",
                0.0,
                5.0,
                true,
                false,
            );
            p.push(
                "friction_coulomb_nm",
                f.coulomb_nm,
                "N·m",
                0.0,
                5.0,
                true,
                false,
            );
            if f.asymmetric() {
                p.push(
                    "friction_static_neg_nm",
                    f.static_neg(),
                    "N·m",
                    0.0,
                    5.0,
                    true,
                    false,
                );
                p.push(
                    "friction_coulomb_neg_nm",
                    f.coulomb_neg(),
                    "N·m",
                    0.0,
                    5.0,
                    true,
                    false,
                );
            }
            p.push(
                "friction_viscous_nms",
                f.viscous_nms,
                "N·m·s/rad",
                0.0,
                5.0,
                true,
                false,
            );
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
            p.push("torque_limit_nm", l, "N·m", 1e-3, 1e3, true, true);
        }
        p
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
                other => {
                    return Err(SimError::UnknownParam {
                        name: other.to_string(),
                    })
                }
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

    #[test]
    fn rigid_rig_params() {
        let m = ArmModel::from_rig(&Rig::rigid(), ModeSource::Table, None).unwrap();
        let p = m.params();
        assert!(p.get("joint_inertia_kg_m2").is_some() && p.get("torque_offset_nm").is_some());
        assert!(p.get("mode1_hz").is_none());
    }
}
