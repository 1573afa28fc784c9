//! The consistent formulation (`hub_root_coupling`) against closed forms: with the hub on the
//! beam's root slope the model in (θ, ν) is diagonal (NOTES.md item 5: the hub-inertia shapes
//! are orthogonal to the rigid rotation under the full mass), its free frequencies are the
//! ω_i of Eq. 2, and its locked frequencies and critical gain are those the issue reports
//! (the Ritz model with the same shapes: locked 16.58, 58.11 Hz, critical K_f 0.211 at
//! K_v = 0.05; the paper's formulation 0.0703).

use flexarm_simulate::effects::EFFECT_NAMES;
use flexarm_simulate::experiments::{run_experiment, Experiment, ExperimentKind};
use flexarm_simulate::hybrid::HybridOptions;
use flexarm_simulate::{stability, ArmModel, Configuration, Effects, ModeSource, Rig};

fn coupled(source: ModeSource) -> ArmModel {
    let rig = Rig::paper();
    let mut m = ArmModel::from_rig(&rig, source, None).unwrap();
    m.effects.hub_root_coupling = true;
    m
}

#[test]
fn root_slopes_follow_from_orthogonality() {
    // Table 2: y_i'(0) = −2E_i / I_h = 39.45 and 8.00 (NOTES.md item 5).
    let m = coupled(ModeSource::Table);
    let s = m.root_slopes();
    assert!(
        (s[0] - 39.45).abs() < 0.01 && (s[1] - 8.00).abs() < 0.01,
        "{s:?}"
    );
    // The solver's shapes give the same slopes from their derivative at the root.
    let solved = coupled(ModeSource::Solve);
    let t = solved.root_slopes();
    for (a, b) in s.iter().zip(&t) {
        assert!((a / b - 1.0).abs() < 5e-3, "table {s:?} vs solved {t:?}");
    }
}

#[test]
fn consistent_model_is_diagonal_with_eq2_frequencies() {
    let m = coupled(ModeSource::Solve);
    let (mm, kk) = m.free_matrices();
    let n = mm.nrows();
    for i in 0..n {
        for j in 0..n {
            if i != j {
                let scale = (mm[(i, i)] * mm[(j, j)]).sqrt();
                assert!(
                    mm[(i, j)].abs() < 1e-6 * scale,
                    "M[{i}][{j}] = {}",
                    mm[(i, j)]
                );
                assert!(kk[(i, j)].abs() < 1e-9 * kk.abs().max(), "K[{i}][{j}]");
            }
        }
    }
    // The free frequencies are Eq. 2's ω_i exactly (23.68, 82.45 Hz).
    let hz = ArmModel::natural_hz(&mm, &kk).unwrap();
    for (h, w2) in hz.iter().zip(&m.modal.omega_sq) {
        let exact = w2.sqrt() / std::f64::consts::TAU;
        assert!((h / exact - 1.0).abs() < 1e-9, "{h} vs {exact}");
    }
    assert!(
        (hz[0] - 23.68).abs() < 0.01 && (hz[1] - 82.45).abs() < 0.01,
        "{hz:?}"
    );
}

#[test]
fn consistent_locked_frequencies_and_critical_gain() {
    let m = coupled(ModeSource::Table);
    let (mm, kk) = m.locked_matrices().unwrap();
    let hz = ArmModel::natural_hz(&mm, &kk).unwrap();
    assert!((hz[0] - 16.58).abs() < 0.02, "{hz:?}");
    assert!((hz[1] - 58.11).abs() < 0.1, "{hz:?}");
    let d = m.discretize(Configuration::Locked, 1e-3).unwrap();
    let kf = stability::critical_kf(&d, 0.05, 10.0, 1e-6).unwrap();
    assert!((kf - 0.211).abs() < 2e-3, "consistent critical K_f {kf}");
    // The paper's formulation of the same table: 0.0703.
    let mut p = m.clone();
    p.effects.hub_root_coupling = false;
    let d = p.discretize(Configuration::Locked, 1e-3).unwrap();
    let kf = stability::critical_kf(&d, 0.05, 10.0, 1e-6).unwrap();
    assert!((kf - 0.0704).abs() < 5e-4, "paper critical K_f {kf}");
}

#[test]
fn hybrid_and_linear_agree_under_coupling() {
    // The hybrid simulator with no other effect is the linear model sample for sample:
    // the torque, the tachometer and the encoder on the root slope in both.
    let m = coupled(ModeSource::Table);
    let exp = Experiment::new(ExperimentKind::Step);
    let run = run_experiment(&m, &exp, "s", HybridOptions::default()).unwrap();
    let d = m.discretize(Configuration::Locked, 1e-3).unwrap();
    let law = exp.law(&m);
    let lin = flexarm_simulate::linear::simulate_discrete(&d, &law, run.trace.len(), None);
    let peak = |v: &[f64]| v.iter().fold(0.0f64, |a, x| a.max(x.abs()));
    let (fs, vs) = (peak(&lin.force), peak(&lin.theta_dot));
    for k in 0..lin.len() {
        let (df, dv) = (
            (lin.force[k] - run.trace.force[k]).abs(),
            (lin.theta_dot[k] - run.trace.theta_dot[k]).abs(),
        );
        assert!(df < 1e-6 * fs, "force at {k}: {df} of {fs}");
        assert!(dv < 1e-6 * vs, "theta_dot at {k}: {dv} of {vs}");
    }
    // The static force of the step: the locked static solution with the torque on g.
    let z = m.locked_static(exp.torque_nm).unwrap();
    let ks = m.sensor.as_ref().unwrap().stiffness_n_per_m;
    let f_static: f64 = m.tip_row().iter().zip(&z).map(|(a, b)| a * b).sum::<f64>() * ks;
    // The rigid limit: torque / length.
    assert!(
        (f_static - exp.torque_nm / m.length_m).abs() < 1e-9 * f_static,
        "{f_static}"
    );
}

#[test]
fn stuck_joint_holds_the_hub_not_theta() {
    // With friction and the hub on the root slope a torque below breakaway leaves the
    // *hub* still (the measured angle stays 0) while the beam's modes move.
    let mut m = coupled(ModeSource::Table);
    m.effects = Effects::parse(
        "joint_friction:static=0.5,coulomb=0.4,hub_root_coupling",
        2,
        None,
        None,
    )
    .unwrap();
    let mut exp = Experiment::new(ExperimentKind::TorqueRamp);
    exp.torque_nm = 0.3;
    exp.duration_s = 1.0;
    let run = run_experiment(&m, &exp, "r", HybridOptions::default()).unwrap();
    let max_theta = run.trace.theta.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    assert!(
        max_theta < 1e-12,
        "hub moved {max_theta} rad under a stuck joint"
    );
    // Above breakaway it slides.
    exp.torque_nm = 1.0;
    let run = run_experiment(&m, &exp, "r", HybridOptions::default()).unwrap();
    let max_theta = run.trace.theta.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    assert!(max_theta > 1e-3, "hub did not slide: {max_theta}");
}

#[test]
fn effect_name_is_in_the_contract_list() {
    assert!(EFFECT_NAMES.contains(&"hub_root_coupling"));
    let e = Effects::parse("hub_root_coupling", 2, None, None).unwrap();
    assert!(e.hub_root_coupling);
    assert_eq!(e.names(), vec!["hub_root_coupling"]);
    assert!(Effects::parse("hub_root_coupling:x=1", 2, None, None).is_err());
}
