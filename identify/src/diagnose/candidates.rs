//! Candidate effects: building a model with one more effect on, the parameters a screening
//! fit moves for it, and its starting values.

use crate::error::Result;
use flexarm_simulate::{ArmModel, Effects, ParamSet, Rig};
use std::collections::BTreeMap;

/// The model `base` (no effects) with `effects` on and the values of `values` applied where
/// the new model has a parameter of that name (values out of bounds are clamped into them).
pub fn build(
    base: &ArmModel,
    rig: &Rig,
    effects: &Effects,
    values: &BTreeMap<String, f64>,
) -> Result<ArmModel> {
    let m = base.with_effects(rig, effects.clone())?;
    let mut p = m.params();
    apply(&mut p, values);
    Ok(m.with_params(&p)?)
}

/// Sets every value of `values` that `p` has (clamped into its bounds), Coulomb before
/// static so the breakaway can stay above it.
pub fn apply(p: &mut ParamSet, values: &BTreeMap<String, f64>) {
    let mut names: Vec<&String> = values.keys().collect();
    names.sort_by_key(|n| n.as_str() == "friction_static_nm");
    for n in names {
        let v = values[n];
        if let Some(q) = p.params.iter_mut().find(|q| &q.name == n) {
            if v.is_finite() {
                q.value = v.clamp(q.lower, q.upper);
            }
        }
    }
    if let (Some(s), Some(c)) = (p.get("friction_static_nm"), p.get("friction_coulomb_nm")) {
        if s <= c * 1.001 {
            let _ = p.set("friction_static_nm", (c * 1.05).min(5.0));
        }
    }
}

/// `effects` with `name` switched on at its default magnitude.
pub fn with_effect(model: &ArmModel, effects: &Effects, name: &str) -> Effects {
    let mut e = effects.clone();
    e.switch_on(
        name,
        model.n_modes(),
        model.rig_filter_hz,
        model.rig_torque_limit_nm,
    );
    e
}

/// The parameters an effect brings into `model` (which has it on): what a screening fit
/// of the candidate moves besides the modal frequencies and the sensor stiffness.
pub fn effect_params(model: &ArmModel, name: &str, n_base_modes: usize) -> Vec<String> {
    let p = model.params();
    let keep = |n: &str| p.get(n).is_some();
    let mut v: Vec<String> = match name {
        "contact_separation" => vec![
            "contact_gap_m".into(),
            "contact_restitution".into(),
            "sensor_zeta".into(),
        ],
        "joint_friction" => vec![
            "friction_static_nm".into(),
            "friction_coulomb_nm".into(),
            "friction_viscous_nms".into(),
        ],
        "modal_damping" => (1..=model.n_modes())
            .map(|i| format!("mode{i}_zeta"))
            .collect(),
        "actuation_delay" => vec!["actuation_delay_s".into()],
        "sensor_filter" => vec!["sensor_filter_hz".into()],
        "unmodeled_mode" => {
            let mut v: Vec<String> = (n_base_modes + 1..=model.n_modes())
                .map(|i| format!("mode{i}_hz"))
                .collect();
            if model.effects.modal_damping.is_some() {
                v.extend((n_base_modes + 1..=model.n_modes()).map(|i| format!("mode{i}_zeta")));
            }
            v
        }
        "torque_saturation" => vec!["torque_limit_nm".into()],
        _ => Vec::new(),
    };
    v.retain(|n| keep(n));
    v
}

/// Everything a full refit of `model` moves: [`crate::fit::default_free`], which holds the
/// contact parameters and the torque limit when those effects are on.
pub fn full_free(model: &ArmModel) -> Vec<String> {
    crate::fit::default_free(&model.params())
}

/// Modal frequencies and sensor stiffness: what every screening fit moves.
pub fn core_free(model: &ArmModel, n_base_modes: usize) -> Vec<String> {
    let p = model.params();
    let mut v: Vec<String> = (1..=n_base_modes.min(model.n_modes()))
        .map(|i| format!("mode{i}_hz"))
        .collect();
    for n in ["sensor_stiffness_n_per_m", "joint_inertia_kg_m2"] {
        if p.get(n).is_some() {
            v.push(n.into());
        }
    }
    v.retain(|n| p.get(n).is_some());
    v
}
