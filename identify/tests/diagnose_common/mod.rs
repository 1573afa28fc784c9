//! Hidden-truth campaigns for the diagnosis tests and the `diagnose_sweep` example: per seed
//! a random subset (0 to 3) of the seven effects with random magnitudes above their
//! detectability floors, a default campaign (`CampaignSpec::new`: 2 free_random,
//! 1 torque_ramp, 2 step, 3 closed_loop, 1 open_then_closed) with noise and quantisation,
//! generated in memory. Diagnosis sees only the run tables; the truth stays here.
#![allow(dead_code)]

use flexarm_datasets::{generate, CampaignSpec, MemoryWriter, Truth};
use flexarm_identify::campaign::FitData;
use flexarm_ingest::{Metadata, RunTable};
use flexarm_simulate::rng::Rng;
use flexarm_simulate::Rig;
use std::path::PathBuf;

/// The seven effects of cli.md that a random campaign hides: not `hub_root_coupling`, a
/// formulation of the modal model that only the FE generator writes.
pub const EFFECTS: [&str; 7] = [
    "contact_separation",
    "joint_friction",
    "modal_damping",
    "actuation_delay",
    "sensor_filter",
    "unmodeled_mode",
    "torque_saturation",
];

/// The effects of the paper's "as measured" rig (`ArmModel::as_measured`), at their defaults.
pub const AS_MEASURED: [&str; 5] = [
    "contact_separation",
    "joint_friction",
    "modal_damping",
    "sensor_filter",
    "torque_saturation",
];

/// Magnitude ranges drawn per effect, all above the stated detectability floors:
/// separation (gap 0–50 µm, restitution 0.1–0.6: always visible in contact runs), breakaway
/// 0.05–0.15 N·m, damping ratio 0.005–0.03, delay 1–3 ms (floor 1 ms: one sample), filter
/// cut-off 150–400 Hz (floor: the force phase lag must exceed ~0.3 ms), an extra solved mode,
/// torque limit 0.3–0.45 N·m (floor: below the commanded torques of the steps and loops).
pub fn spec_for(name: &str, rng: &mut Rng) -> String {
    match name {
        "contact_separation" => format!(
            "contact_separation:gap={:.2e},restitution={:.3}",
            if rng.uniform() < 0.5 {
                0.0
            } else {
                rng.range(0.0, 50e-6)
            },
            rng.range(0.1, 0.6)
        ),
        "joint_friction" => {
            let s = rng.range(0.05, 0.15);
            format!(
                "joint_friction:static={s:.4},coulomb={:.4},viscous={:.4}",
                s * rng.range(0.6, 0.95),
                rng.range(0.0, 0.005)
            )
        }
        "modal_damping" => format!(
            "modal_damping:zeta1={:.4},zeta2={:.4}",
            rng.range(0.005, 0.03),
            rng.range(0.005, 0.03)
        ),
        "actuation_delay" => format!("actuation_delay:delay={:.5}", rng.range(1e-3, 3e-3)),
        "sensor_filter" => format!("sensor_filter:hz={:.1}", rng.range(150.0, 400.0)),
        "unmodeled_mode" => "unmodeled_mode".to_string(),
        "torque_saturation" => format!("torque_saturation:limit={:.3}", rng.range(0.3, 0.45)),
        _ => unreachable!(),
    }
}

/// The hidden effects of a seed: 0 to 3 distinct effects, with their spec.
pub fn draw(seed: u64) -> (Vec<&'static str>, Option<String>) {
    let mut rng = Rng::new(seed.wrapping_mul(0x2545_f491_4f6c_dd1d) ^ 0xd1a9);
    let n = (rng.uniform() * 4.0).floor().min(3.0) as usize;
    let mut pool: Vec<&'static str> = EFFECTS.to_vec();
    let mut names = Vec::new();
    for _ in 0..n {
        let i = ((rng.uniform() * pool.len() as f64).floor() as usize).min(pool.len() - 1);
        names.push(pool.remove(i));
    }
    names.sort_by_key(|n| EFFECTS.iter().position(|e| e == n));
    if names.is_empty() {
        return (names, None);
    }
    let spec = names
        .iter()
        .map(|n| spec_for(n, &mut rng))
        .collect::<Vec<_>>()
        .join(",");
    (names, Some(spec))
}

/// The campaign of a seed, in memory, as the diagnosis would load it from files.
pub fn campaign(seed: u64, effects: Option<String>) -> FitData {
    campaign_with_truth(seed, effects).0
}

/// As [`campaign`], with the generator's truth (for scoring only: the diagnosis never sees
/// it).
#[allow(dead_code)]
pub fn campaign_with_truth(seed: u64, effects: Option<String>) -> (FitData, Truth) {
    campaign_of(CampaignSpec::new(Rig::paper(), effects, seed))
}

/// As [`campaign_with_truth`] on physics other than the fitted model's: `spread` draws the
/// rig itself from the seed (`CampaignSpec::rig_spread`: EI ×0.5–2, sensor stiffness ×0.5–2,
/// hub inertia ×0.8–1.25, undamped on half the seeds), `generator` the simulator that writes
/// the runs (the FE link adds `hub_root_coupling`, and `unmodeled_mode` where its third
/// mode shows). The hidden set is then the truth's `effects_on`, not the draw.
#[allow(dead_code)]
pub fn foreign_campaign(
    seed: u64,
    effects: Option<String>,
    spread: bool,
    generator: flexarm_datasets::Generator,
) -> (FitData, Truth) {
    let mut spec = CampaignSpec::new(Rig::paper(), effects, seed);
    spec.rig_spread = spread;
    spec.generator = generator;
    campaign_of(spec)
}

fn campaign_of(spec: CampaignSpec) -> (FitData, Truth) {
    let mut w = MemoryWriter::default();
    let c = generate(&spec, &mut w).expect("campaign");
    let mut tables = Vec::new();
    for r in &w.runs {
        let n = r.signal("tau_cmd").unwrap().len();
        let t: Vec<f64> = (0..n).map(|k| k as f64 * r.sample_period_s).collect();
        let cols: Vec<(String, Vec<f64>)> = r
            .signals
            .iter()
            .filter(|(c, _)| c != "strain")
            .map(|(c, v)| (c.clone(), v.clone()))
            .collect();
        let meta: Metadata = r.metadata.iter().cloned().collect();
        let path = PathBuf::from(format!("memory:{}", r.run_id));
        tables.push((path.clone(), RunTable::new(t, cols, meta, &path).unwrap()));
    }
    (FitData::from_tables(&tables).unwrap(), c.truth)
}

/// The campaign of sweep seed `seed` (asserted to hide `hidden`, in any order), its truth,
/// and the paper rig's model with those effects on at the rig's values: what a fit told the
/// effects but not their magnitudes starts from.
pub fn with_true_effects(
    seed: u64,
    hidden: &[&str],
) -> (FitData, Truth, flexarm_simulate::ArmModel) {
    use flexarm_identify::diagnose::candidates;
    use flexarm_simulate::{ArmModel, Effects, ModeSource};
    let (names, spec) = draw(seed);
    let mut sorted = names.clone();
    sorted.sort();
    let mut want = hidden.to_vec();
    want.sort();
    assert_eq!(sorted, want, "the sweep's draw for seed {seed} changed");
    let (data, truth) = campaign_with_truth(seed, spec);
    let rig = Rig::paper();
    let base = ArmModel::from_rig(&rig, ModeSource::Table, None).unwrap();
    let effects = names.iter().fold(Effects::default(), |e, n| {
        candidates::with_effect(&base, &e, n)
    });
    let stock =
        candidates::build(&base, &rig, &effects, &std::collections::BTreeMap::new()).unwrap();
    (data, truth, stock)
}
