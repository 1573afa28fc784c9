//! Campaigns made by the datasets crate (what `flexarm datasets generate` writes: the runs go
//! to CSV files in a temporary folder and are read back through ingest), with the truth
//! drawn per seed by the generator; shared by the recovery tests and the `sweep` example.
//! The fitter never sees the truth record: only the run files.
#![allow(dead_code)]

use flexarm_datasets::{write_campaign_dir, CampaignSpec, Format, Truth};
use flexarm_identify::campaign::FitData;
use flexarm_simulate::experiments::ExperimentKind;
use flexarm_simulate::{ArmModel, Effects, ModeSource, ParamSet, Rig};

/// Effects of the recovery slice: every effect whose parameter issue 5 puts a tolerance on.
pub const EFFECTS: &str = "joint_friction,modal_damping,actuation_delay,sensor_filter";

/// The nominal model the fitter starts from: the rig's values with the default effect
/// magnitudes of the effects named (the effects are given, their magnitudes are not).
pub fn nominal(rig: &Rig, effects: &str) -> ArmModel {
    let base = ArmModel::from_rig(
        rig,
        if rig.modal_table.is_some() {
            ModeSource::Table
        } else {
            ModeSource::Solve
        },
        None,
    )
    .unwrap();
    if effects.is_empty() {
        return base;
    }
    let e = Effects::parse(
        effects,
        base.n_modes(),
        base.rig_filter_hz,
        base.rig_torque_limit_nm,
    )
    .unwrap();
    base.with_effects(rig, e).unwrap()
}

/// The runs of the recovery campaigns: one of each experiment, two force loops.
pub fn recovery_runs() -> Vec<(ExperimentKind, usize)> {
    vec![
        (ExperimentKind::FreeRandom, 1),
        (ExperimentKind::TorqueRamp, 1),
        (ExperimentKind::Step, 1),
        (ExperimentKind::ClosedLoop, 2),
        (ExperimentKind::OpenThenClosed, 1),
    ]
}

/// The rig of `seed`: the paper rig with its modal frequencies scaled by 0.92–1.08 each and
/// its sensor stiffness by 0.8–1.25 (the generator draws the effect magnitudes; the rig's
/// own values it keeps, so they are drawn here). The fitter starts from [`Rig::paper`].
pub fn rig_of_seed(seed: u64) -> Rig {
    let mut rig = Rig::paper();
    let mut rng = flexarm_simulate::rng::Rng::new(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ 0x51);
    if let Some(t) = rig.modal_table.as_mut() {
        for w in t.omega_sq.iter_mut() {
            *w *= rng.range(0.92, 1.08).powi(2);
        }
    }
    if let Some(s) = rig.sensor.as_mut() {
        s.stiffness_n_per_m *= rng.range(0.8, 1.25);
    }
    rig
}

/// Generates the campaign of `seed` (noise and quantisation on, magnitudes drawn by the
/// generator) as CSV files, reads it back as the fitter would, and returns it with the truth.
pub fn campaign(rig: &Rig, effects: &str, seed: u64) -> (FitData, Truth) {
    campaign_with(rig, effects, seed, recovery_runs())
}

/// As [`campaign`] with the runs given.
pub fn campaign_with(
    rig: &Rig,
    effects: &str,
    seed: u64,
    runs: Vec<(ExperimentKind, usize)>,
) -> (FitData, Truth) {
    let mut spec = CampaignSpec::new(
        rig.clone(),
        (!effects.is_empty()).then(|| effects.to_string()),
        seed,
    );
    spec.runs = runs;
    written_and_read(&spec)
}

/// Writes the campaign of `spec` as CSV files and reads it back as the fitter would.
fn written_and_read(spec: &CampaignSpec) -> (FitData, Truth) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("campaign");
    let c = write_campaign_dir(spec, &out, Format::Csv).unwrap();
    let data = FitData::load(&[out]).unwrap();
    (data, c.truth)
}

/// As [`campaign_with`] on physics other than the fitted model's (issue 31, item 4): the
/// paper rig drawn per seed (`spread`: `CampaignSpec::rig_spread`) and the runs written by
/// `generator` (the modal simulator or the finite-element link).
pub fn foreign_campaign(
    effects: &str,
    seed: u64,
    runs: Vec<(ExperimentKind, usize)>,
    spread: bool,
    generator: flexarm_datasets::Generator,
) -> (FitData, Truth) {
    let mut spec = CampaignSpec::new(
        Rig::paper(),
        (!effects.is_empty()).then(|| effects.to_string()),
        seed,
    );
    spec.runs = runs;
    spec.rig_spread = spread;
    spec.generator = generator;
    written_and_read(&spec)
}

/// Effects of the rigid-rig campaigns ([`rigid_campaign`]).
pub const RIGID_EFFECTS: &str = "joint_friction";

/// The rigid-rig campaign of a seed (`tests/rigid_oe.rs`, `examples/rigid_sweep.rs`): the
/// built-in `rigid` rig with its hub inertia drawn ×0.5–2, joint friction drawn by the
/// generator, one position-loop `free_random` run and one `torque_ramp`.
pub fn rigid_campaign(seed: u64) -> (FitData, Truth) {
    let mut rig = Rig::rigid();
    let mut rng = flexarm_simulate::rng::Rng::new(0x71 ^ seed);
    rig.hub_inertia_kg_m2 *= rng.range(0.5, 2.0);
    campaign_with(
        &rig,
        RIGID_EFFECTS,
        seed,
        vec![
            (ExperimentKind::FreeRandom, 1),
            (ExperimentKind::TorqueRamp, 1),
        ],
    )
}

/// The parameters of `model` with the values of the truth where it has them (the others,
/// e.g. inertia and sensor mass, are the model's own): a start at the truth.
pub fn truth_params(model: &ArmModel, truth: &Truth) -> ParamSet {
    let mut p = model.params();
    for q in p.params.iter_mut() {
        if let Some(v) = truth.params.get(&q.name) {
            q.value = *v;
        }
    }
    p
}

/// The per-direction stiction campaigns' friction (`tests/asymmetric_friction.rs`,
/// `examples/stiction_sweep.rs`): breakaway 0.06–0.13 N·m and Coulomb 0.6–0.85 of it, drawn
/// per seed and per direction, viscous 0.002, as a `joint_friction` effect spec.
pub fn asymmetric_friction_spec(seed: u64) -> String {
    let mut rng = flexarm_identify::rng::SplitMix64::new(91_000 + seed);
    let sp = rng.range(0.06, 0.13);
    let cp = sp * rng.range(0.6, 0.85);
    let sn = rng.range(0.06, 0.13);
    let cn = sn * rng.range(0.6, 0.85);
    format!(
        "joint_friction:static={sp},coulomb={cp},static_neg={sn},coulomb_neg={cn},viscous=0.002"
    )
}

/// The symmetric guess of [`asymmetric_friction_spec`]'s campaigns.
pub const ASYMMETRIC_FRICTION_GUESS: &str =
    "joint_friction:static=0.09,coulomb=0.07,static_neg=0.09,coulomb_neg=0.07,viscous=0.002";

/// The relative error of `fit`'s estimate of `name` against the truth.
pub fn rel_error(fit: &flexarm_identify::fit::FitResult, truth: &Truth, name: &str) -> f64 {
    let e = fit.estimates.iter().find(|e| e.name == name).unwrap();
    e.value / truth.params[name] - 1.0
}
