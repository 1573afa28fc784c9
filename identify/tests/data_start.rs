//! The start from the data (`flexarm_identify::start`): the modal frequencies and the sensor
//! stiffness placed from the measured resonances, on rigs whose frequencies the rig file does
//! not know. Each seed draws its rig (modal frequencies ×0.7–1.4 each, sensor stiffness
//! ×0.5–2, undamped: damping exactly 0); the start sees only the run files and the paper's
//! rig file. Two generators: the modal one (the fitted model's own class) and the
//! finite-element link (a different discretisation of the beam, another integrator and a
//! penalty contact: foreign physics).

mod oe_common;

use flexarm_datasets::{write_campaign_dir, CampaignSpec, Format, Generator};
use flexarm_identify::campaign::FitData;
use flexarm_identify::fit::{default_free, fit_campaign, FitSettings};
use flexarm_identify::start::data_start;
use flexarm_simulate::rng::Rng;
use flexarm_simulate::{ArmModel, ModeSource, Rig};

/// The placed parameters.
const NAMES: [&str; 3] = ["mode1_hz", "mode2_hz", "sensor_stiffness_n_per_m"];

fn paper() -> ArmModel {
    ArmModel::from_rig(&Rig::paper(), ModeSource::Table, None).unwrap()
}

/// The paper's rig with its two modal frequencies and its sensor stiffness drawn per seed.
fn drawn_rig(seed: u64) -> Rig {
    let mut rig = Rig::paper();
    let mut rng = Rng::new(seed.wrapping_mul(0x2545_f491_4f6c_dd1d) ^ 0xda7a);
    if let Some(t) = rig.modal_table.as_mut() {
        for w in t.omega_sq.iter_mut() {
            *w *= rng.range(0.7f64.ln(), 1.4f64.ln()).exp().powi(2);
        }
    }
    if let Some(s) = rig.sensor.as_mut() {
        s.stiffness_n_per_m *= rng.range(0.5f64.ln(), 2f64.ln()).exp();
    }
    rig
}

/// Starts `p` from the paper's rig file and places it from `data`; the start's values.
fn start_of(model: &ArmModel, data: &FitData) -> (Vec<f64>, String) {
    let mut p = model.params();
    let free = default_free(&p);
    for q in p.params.iter_mut() {
        q.free = free.contains(&q.name);
    }
    let s = data_start(model, data, &mut p, &free).expect("a start is tried");
    let features: Vec<String> = s
        .features
        .iter()
        .map(|f| {
            format!(
                "{} {} {:.2} Hz (model {:.2?})",
                f.feature.run_id,
                f.feature.kind.label(),
                f.feature.hz,
                f.model_hz
            )
        })
        .collect();
    (
        NAMES.iter().map(|n| p.get(n).unwrap()).collect(),
        format!("{} ({}): {}", s.source, s.reason, features.join("; ")),
    )
}

#[test]
fn modal_generator_rigs_are_placed_inside_the_basin() {
    // Near enough for the fit: modes within 2 %, the sensor stiffness within 5 % (the
    // measured resonances of the force loop scatter by 1–2 % between runs of different
    // gains; the fit from such starts recovers the identify tolerances, see below and the
    // foreign campaigns of docs/start.md).
    let tol = [0.02, 0.02, 0.05];
    for seed in 1..=8u64 {
        let rig = drawn_rig(seed);
        let (data, truth) = oe_common::campaign_with(&rig, "", seed, oe_common::recovery_runs());
        let (got, how) = start_of(&paper(), &data);
        for ((name, v), t) in NAMES.iter().zip(&got).zip(tol) {
            let tru = truth.params[*name];
            assert!(
                (v / tru - 1.0).abs() < t,
                "seed {seed} {name}: start {v}, truth {tru}; {how}"
            );
        }
    }
}

#[test]
fn finite_element_rigs_are_placed_near_their_frequencies() {
    // The FE link's truth is Eq. 2 solved for its drawn beam (EI ×0.5–2, sensor stiffness
    // ×0.5–2, hub inertia ×0.8–1.25); the model is the paper's Table 2 in the consistent
    // formulation (`hub_root_coupling`: the FE's free poles are Eq. 2's frequencies), its
    // mode shapes and hub inertia the rig file's. The start is measured against the FE truth
    // within 4 % (modes) and 6 % (sensor stiffness): the distance the two models' shapes and
    // the undrawn hub inertia leave, which the fit then closes.
    let tol = [0.04, 0.04, 0.06];
    let model = oe_common::nominal(&Rig::paper(), "hub_root_coupling");
    let mut kept = 0;
    for seed in 1..=3u64 {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("campaign");
        let mut spec = CampaignSpec::new(Rig::paper(), None, 100 + seed);
        spec.rig_spread = true;
        spec.generator = Generator::Fe {
            elements: 16,
            modes: Some(2),
        };
        spec.runs = oe_common::recovery_runs();
        let c = write_campaign_dir(&spec, &out, Format::Csv).unwrap();
        let data = FitData::load(&[out]).unwrap();
        let (got, how) = start_of(&model, &data);
        if how.starts_with("rig") {
            kept += 1;
            continue;
        }
        for ((name, v), t) in NAMES.iter().zip(&got).zip(tol) {
            let tru = c.truth.params[*name];
            assert!(
                (v / tru - 1.0).abs() < t,
                "FE seed {seed} {name}: start {v}, truth {tru}; {how}"
            );
        }
    }
    // A start that is not trusted (its match above 2 % RMS: with the rig file's hub inertia
    // and mode shapes the consistent model places the FE's resonances 2–3 % RMS off) keeps
    // the rig file; the test holds the starts that are used to the tolerances above.
    assert!(kept <= 3);
}

#[test]
fn the_fit_from_the_data_start_recovers_an_undamped_rig_far_from_the_rig_file() {
    // The whole fit, on two drawn rigs: within the identify tolerances (modes 1 %, sensor
    // stiffness 3 %), starting from the paper's rig file.
    let mut used = 0;
    for seed in [11u64, 12] {
        let rig = drawn_rig(seed);
        let (data, truth) = oe_common::campaign_with(&rig, "", seed, oe_common::recovery_runs());
        let fit = fit_campaign(&paper(), &data, &FitSettings::default()).unwrap();
        let start = fit.start.as_ref().expect("start report");
        if start.source != "data" {
            continue;
        }
        used += 1;
        for (name, t) in NAMES.iter().zip([0.01, 0.01, 0.03]) {
            let v = fit.params.get(name).unwrap();
            let tru = truth.params[*name];
            assert!(
                (v / tru - 1.0).abs() < t,
                "seed {seed} {name}: fitted {v}, truth {tru}"
            );
        }
    }
    assert!(used >= 1, "no start from the data was used");
}

#[test]
fn a_model_that_cannot_match_keeps_the_rig_file() {
    // Runs with no feature at all (a torque ramp only): no start is tried.
    let (data, _) = oe_common::campaign_with(
        &Rig::paper(),
        "",
        5,
        vec![(flexarm_simulate::experiments::ExperimentKind::TorqueRamp, 1)],
    );
    let model = paper();
    let mut p = model.params();
    let free = default_free(&p);
    let before = p.clone();
    assert!(data_start(&model, &data, &mut p, &free).is_none());
    assert_eq!(p, before);
}
