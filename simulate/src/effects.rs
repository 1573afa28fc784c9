//! Switching effects on: `--effects` specs, their default magnitudes, and the "as measured"
//! paper rig.
//!
//! Spec grammar (cli.md `--effects E1[:k=v],..`): effect names separated by commas, each
//! optionally followed by `:key=value` pairs; further `key=value` items after a comma belong
//! to the preceding effect: `joint_friction:static=0.09,coulomb=0.07,contact_separation`.
//! Keys are the short names below or the full parameter names (`friction_static_nm`, ...).

use crate::error::{Result, SimError};
use crate::model::{
    ArmModel, ContactSeparation, Effects, JointFriction, Measurement, SensorFilter,
};
use crate::modes;
use crate::rig::Rig;

/// The effect names of cli.md.
pub const EFFECT_NAMES: [&str; 8] = [
    "contact_separation",
    "joint_friction",
    "modal_damping",
    "actuation_delay",
    "sensor_filter",
    "unmodeled_mode",
    "torque_saturation",
    "hub_root_coupling",
];

/// Default magnitudes when an effect is switched on without values: the paper's reports
/// (friction "above 0.07 N·m", 1600 Hz filter, 7.5 N·m motor) and light structural damping.
pub mod defaults {
    /// Gap at rest in m (light contact).
    pub const GAP_M: f64 = 0.0;
    /// Coefficient of restitution of a set-screw impact on the sensor beam.
    pub const RESTITUTION: f64 = 0.3;
    /// Damping ratio of the free sensor beam.
    pub const SENSOR_ZETA: f64 = 0.02;
    /// Breakaway torque in N·m ("above 0.07 N·m").
    pub const FRICTION_STATIC_NM: f64 = 0.09;
    /// Coulomb torque in N·m.
    pub const FRICTION_COULOMB_NM: f64 = 0.07;
    /// Viscous joint friction in N·m·s/rad.
    pub const FRICTION_VISCOUS_NMS: f64 = 0.002;
    /// Modal damping ratio (aluminium beam, light).
    pub const MODAL_ZETA: f64 = 0.01;
    /// Actuation delay in s (one controller period).
    pub const DELAY_S: f64 = 1e-3;
    /// Filter order.
    pub const FILTER_ORDER: u8 = 2;
    /// Force noise in N (about one A/D count of the Fig. 4 chain).
    pub const FORCE_NOISE_N: f64 = 0.005;
}

/// Effect names with their explicit `key=value` pairs, in spec order.
pub type EffectItems = Vec<(&'static str, Vec<(String, f64)>)>;

fn parse_value(spec: &str, key: &str, v: &str) -> Result<f64> {
    let x: f64 = v.parse().map_err(|_| SimError::BadEffect {
        spec: spec.to_string(),
        reason: format!("`{key}={v}`: not a number"),
    })?;
    if !x.is_finite() {
        return Err(SimError::BadEffect {
            spec: spec.to_string(),
            reason: format!("`{key}={v}`: not finite"),
        });
    }
    Ok(x)
}

impl Effects {
    /// Splits an `--effects` spec into effect names and their explicit `key=value` pairs,
    /// checking names and numbers (no magnitudes applied yet).
    pub fn parse_items(spec: &str) -> Result<EffectItems> {
        let mut out: EffectItems = Vec::new();
        let bad = |reason: String| SimError::BadEffect {
            spec: spec.to_string(),
            reason,
        };
        for item in spec.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let mut parts = item.split(':');
            let head = parts.next().unwrap_or("");
            let mut pairs: Vec<&str> = parts.collect();
            if head.contains('=') {
                if out.is_empty() {
                    return Err(bad(format!("`{head}` has no effect name before it")));
                }
                pairs.insert(0, head);
            } else {
                let name = EFFECT_NAMES.iter().find(|n| **n == head).ok_or_else(|| {
                    bad(format!(
                        "unknown effect `{head}` (known: {})",
                        EFFECT_NAMES.join(", ")
                    ))
                })?;
                out.push((name, Vec::new()));
            }
            let last = out.last_mut().unwrap();
            for kv in pairs {
                let (k, v) = kv
                    .split_once('=')
                    .ok_or_else(|| bad(format!("`{kv}`: want key=value")))?;
                let x = parse_value(spec, k, v)?;
                last.1.push((k.trim().to_string(), x));
            }
        }
        Ok(out)
    }

    /// Parses an `--effects` spec; `n_modes` sizes the modal damping, `rig_filter_hz` and
    /// `rig_torque_limit_nm` give the rig's values used when none are given.
    pub fn parse(
        spec: &str,
        n_modes: usize,
        rig_filter_hz: Option<f64>,
        rig_torque_limit_nm: Option<f64>,
    ) -> Result<Effects> {
        let mut e = Effects::default();
        let bad = |reason: String| SimError::BadEffect {
            spec: spec.to_string(),
            reason,
        };
        for (name, pairs) in Effects::parse_items(spec)? {
            e.switch_on(name, n_modes, rig_filter_hz, rig_torque_limit_nm);
            for (k, x) in pairs {
                e.set(name, &k, x)
                    .map_err(|r| bad(format!("{name}: {r}")))?;
            }
        }
        e.validate().map_err(bad)?;
        Ok(e)
    }

    /// Switches one effect on with its default magnitude (no-op when already on).
    pub fn switch_on(
        &mut self,
        name: &str,
        n_modes: usize,
        rig_filter_hz: Option<f64>,
        rig_limit: Option<f64>,
    ) {
        use defaults::*;
        match name {
            "contact_separation" => {
                self.contact_separation.get_or_insert(ContactSeparation {
                    gap_m: GAP_M,
                    restitution: RESTITUTION,
                    sensor_zeta: SENSOR_ZETA,
                });
            }
            "joint_friction" => {
                self.joint_friction.get_or_insert(JointFriction::symmetric(
                    FRICTION_STATIC_NM,
                    FRICTION_COULOMB_NM,
                    FRICTION_VISCOUS_NMS,
                ));
            }
            "modal_damping" => {
                self.modal_damping
                    .get_or_insert(vec![MODAL_ZETA; n_modes.max(1)]);
            }
            "actuation_delay" => {
                self.actuation_delay_s.get_or_insert(DELAY_S);
            }
            "sensor_filter" => {
                self.sensor_filter.get_or_insert(SensorFilter {
                    cutoff_hz: rig_filter_hz.unwrap_or(1600.0),
                    order: FILTER_ORDER,
                });
            }
            "unmodeled_mode" => self.unmodeled_modes = self.unmodeled_modes.max(1),
            "torque_saturation" => {
                self.torque_saturation_nm
                    .get_or_insert(rig_limit.unwrap_or(7.5));
            }
            "hub_root_coupling" => self.hub_root_coupling = true,
            _ => unreachable!("checked against EFFECT_NAMES"),
        }
    }

    /// Sets one magnitude of an effect that is on (`key` short or full parameter name).
    pub fn set(&mut self, name: &str, key: &str, x: f64) -> std::result::Result<(), String> {
        match (name, key) {
            ("contact_separation", "gap" | "contact_gap_m") => {
                self.contact_separation.as_mut().unwrap().gap_m = x
            }
            ("contact_separation", "restitution" | "contact_restitution") => {
                self.contact_separation.as_mut().unwrap().restitution = x
            }
            ("contact_separation", "sensor_zeta" | "zeta") => {
                self.contact_separation.as_mut().unwrap().sensor_zeta = x
            }
            ("joint_friction", "static" | "friction_static_nm") => {
                self.joint_friction.as_mut().unwrap().static_nm = x
            }
            ("joint_friction", "coulomb" | "friction_coulomb_nm") => {
                self.joint_friction.as_mut().unwrap().coulomb_nm = x
            }
            ("joint_friction", "viscous" | "friction_viscous_nms") => {
                self.joint_friction.as_mut().unwrap().viscous_nms = x
            }
            // Per-direction levels: `static`/`coulomb` are then the positive direction's.
            ("joint_friction", "static_neg" | "friction_static_neg_nm") => {
                self.joint_friction.as_mut().unwrap().static_neg_nm = Some(x)
            }
            ("joint_friction", "coulomb_neg" | "friction_coulomb_neg_nm") => {
                self.joint_friction.as_mut().unwrap().coulomb_neg_nm = Some(x)
            }
            ("modal_damping", "zeta") => self
                .modal_damping
                .as_mut()
                .unwrap()
                .iter_mut()
                .for_each(|z| *z = x),
            ("modal_damping", k)
                if k.starts_with("zeta") || (k.starts_with("mode") && k.ends_with("_zeta")) =>
            {
                let idx: usize = k
                    .trim_start_matches("zeta")
                    .trim_start_matches("mode")
                    .trim_end_matches("_zeta")
                    .parse()
                    .map_err(|_| format!("`{k}`: want zeta, zetaN or modeN_zeta"))?;
                let z = self.modal_damping.as_mut().unwrap();
                if idx == 0 || idx > z.len() {
                    return Err(format!("`{k}`: mode {idx} out of 1..={}", z.len()));
                }
                z[idx - 1] = x;
            }
            ("actuation_delay", "delay" | "s" | "actuation_delay_s") => {
                self.actuation_delay_s = Some(x)
            }
            ("sensor_filter", "hz" | "cutoff" | "sensor_filter_hz") => {
                self.sensor_filter.as_mut().unwrap().cutoff_hz = x
            }
            ("sensor_filter", "order") => {
                if x != 1.0 && x != 2.0 {
                    return Err(format!("order = {x}: want 1 or 2"));
                }
                self.sensor_filter.as_mut().unwrap().order = x as u8
            }
            ("unmodeled_mode", "count" | "n") => {
                if x < 1.0 || x.fract() != 0.0 || x > 8.0 {
                    return Err(format!("count = {x}: want an integer in 1..=8"));
                }
                self.unmodeled_modes = x as usize
            }
            ("torque_saturation", "limit" | "torque_limit_nm") => {
                self.torque_saturation_nm = Some(x)
            }
            _ => return Err(format!("unknown key `{key}`")),
        }
        Ok(())
    }

    /// Checks magnitudes (non-negative, restitution in [0, 1], Coulomb ≤ static, ...).
    pub fn validate(&self) -> std::result::Result<(), String> {
        if let Some(c) = &self.contact_separation {
            if c.gap_m < 0.0 {
                return Err(format!(
                    "contact gap {} m < 0 (preload comes from a held torque)",
                    c.gap_m
                ));
            }
            if !(0.0..=1.0).contains(&c.restitution) {
                return Err(format!("restitution {} outside [0, 1]", c.restitution));
            }
            if c.sensor_zeta < 0.0 {
                return Err(format!("sensor_zeta {} < 0", c.sensor_zeta));
            }
        }
        if let Some(f) = &self.joint_friction {
            if f.static_nm < 0.0 || f.coulomb_nm < 0.0 || f.viscous_nms < 0.0 {
                return Err("friction magnitudes must be >= 0".into());
            }
            if f.static_neg_nm.is_some_and(|v| v < 0.0) || f.coulomb_neg_nm.is_some_and(|v| v < 0.0)
            {
                return Err("friction magnitudes must be >= 0".into());
            }
            if let Some((name, c, s)) = f.coulomb_above_breakaway() {
                let which = if name == "friction_coulomb_nm" {
                    ""
                } else {
                    "negative-direction "
                };
                return Err(format!("{which}Coulomb {c} N·m above breakaway {s} N·m"));
            }
        }
        if let Some(z) = &self.modal_damping {
            if z.iter().any(|v| *v < 0.0) {
                return Err("modal damping ratios must be >= 0".into());
            }
        }
        if let Some(d) = self.actuation_delay_s {
            if !(0.0..=1.0).contains(&d) {
                return Err(format!("actuation delay {d} s outside [0, 1]"));
            }
        }
        if let Some(f) = &self.sensor_filter {
            if f.cutoff_hz <= 0.0 {
                return Err(format!("filter cut-off {} Hz must be > 0", f.cutoff_hz));
            }
        }
        if let Some(l) = self.torque_saturation_nm {
            if l <= 0.0 {
                return Err(format!("torque limit {l} N·m must be > 0"));
            }
        }
        Ok(())
    }
}

impl ArmModel {
    /// This model with `effects` switched on. `unmodeled_mode` appends the next solved
    /// mode(s) of the rig's beam (Eq. 2) to the modal data, with the solver's cross terms.
    pub fn with_effects(&self, rig: &Rig, effects: Effects) -> Result<ArmModel> {
        let mut m = self.clone();
        if effects.unmodeled_modes > 0 {
            let beam = rig.beam.as_ref().ok_or(SimError::MissingRigData {
                rig: rig.name.clone(),
                what: "beam",
            })?;
            let n0 = m.n_modes();
            let n = n0 + effects.unmodeled_modes;
            let solved = modes::solve_modes(beam, rig.hub_inertia_kg_m2, n)?;
            let md = &mut m.modal;
            for i in n0..n {
                md.omega_sq.push(solved.omega_sq[i]);
                md.y_tip.push(solved.y_tip[i]);
                md.e.push(solved.e[i]);
            }
            let mut c = solved.c.clone();
            for i in 0..n0 {
                for j in 0..n0 {
                    c[i][j] = md.c[i][j];
                }
            }
            md.c = c;
            if let Some(sh) = md.shapes.as_mut() {
                sh.extend_from_slice(&solved.shapes.as_ref().unwrap()[n0..n]);
            }
            if let Some((x, g)) = m.strain_gain.as_mut() {
                let half_h = 0.5 * beam.thickness_m;
                for s in &solved.shapes.as_ref().unwrap()[n0..n] {
                    g.push(half_h * s.curvature(*x));
                }
            }
        }
        let mut effects = effects;
        // A rig of the consistent formulation keeps it under any effect set.
        effects.hub_root_coupling |= rig.formulation == crate::rig::Formulation::Consistent;
        if let Some(z) = effects.modal_damping.as_mut() {
            let last = z.last().copied().unwrap_or(defaults::MODAL_ZETA);
            z.resize(m.n_modes(), last);
        }
        m.effects = effects;
        Ok(m)
    }

    /// The "as measured" paper rig: the effects the paper reports (separation and impacts,
    /// joint friction above 0.07 N·m, light modal damping, the 1600 Hz filter, A/D
    /// quantisation, sensor noise) on top of the model of `rig`.
    pub fn as_measured(&self, rig: &Rig) -> Result<ArmModel> {
        let e = Effects::parse(
            "contact_separation,joint_friction,modal_damping,sensor_filter,torque_saturation",
            self.n_modes(),
            self.rig_filter_hz,
            self.rig_torque_limit_nm,
        )?;
        let mut m = self.with_effects(rig, e)?;
        m.measurement = Measurement {
            quantize: true,
            force_noise_n: defaults::FORCE_NOISE_N,
            ..Measurement::default()
        };
        Ok(m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_specs() {
        let e = Effects::parse(
            "contact_separation,joint_friction:static=0.12,coulomb=0.08",
            2,
            None,
            None,
        )
        .unwrap();
        assert_eq!(e.joint_friction.as_ref().unwrap().static_nm, 0.12);
        assert_eq!(e.joint_friction.as_ref().unwrap().coulomb_nm, 0.08);
        assert!(e.contact_separation.is_some());
        let e = Effects::parse(
            "modal_damping:zeta2=0.03,sensor_filter:hz=800:order=1",
            2,
            Some(1600.0),
            None,
        )
        .unwrap();
        assert_eq!(e.modal_damping.unwrap(), vec![defaults::MODAL_ZETA, 0.03]);
        assert_eq!(e.sensor_filter.unwrap().cutoff_hz, 800.0);
        for bad in [
            "friction",
            "joint_friction:static=x",
            "static=1",
            "joint_friction:static=0.01,coulomb=0.05",
            "contact_separation:restitution=2",
        ] {
            let err = Effects::parse(bad, 2, None, None).unwrap_err().to_string();
            assert!(err.contains(bad), "{err}");
        }
    }
}
