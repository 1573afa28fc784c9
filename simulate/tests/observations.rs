//! The paper's qualitative experimental observations, reproduced by the "as measured" rig
//! (hybrid model with the effects the paper reports), with numbers. Where the model and the
//! paper disagree the test says what the model does.

use flexarm_simulate::experiments::{run_experiment, Experiment, ExperimentKind};
use flexarm_simulate::hybrid::HybridOptions;
use flexarm_simulate::{stability, ArmModel, Configuration, ModeSource, Rig};

fn models() -> (ArmModel, ArmModel) {
    let rig = Rig::paper();
    let base = ArmModel::from_rig(&rig, ModeSource::Table, None).unwrap();
    let am = base.as_measured(&rig).unwrap();
    (base, am)
}

#[test]
fn open_loop_step_force_is_delayed_while_the_joint_moves() {
    // Fig. 7: f_c = 0 while θ ≠ 0 for about 12 ms. The model: the tip leaves the sensor at
    // once (the link bends back, Fig. 8) and returns after ~10 ms. While it is away, the
    // released sensor beam rings at its own 466 Hz, so the measured force is not exactly zero
    // but stays below 15 % of the force that follows.
    let (_, am) = models();
    let r = run_experiment(
        &am,
        &Experiment::new(ExperimentKind::Step),
        "step",
        HybridOptions::default(),
    )
    .unwrap();
    let f = &r.trace.force;
    let early = f[..9].iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let later = f[10..100].iter().cloned().fold(f64::MIN, f64::max);
    let arrival = f.iter().position(|&v| v > 1.0).unwrap();
    println!("early max |f| {early:.3} N, later max {later:.3} N, f > 1 N from {arrival} ms");
    assert!(early < 0.15 * later, "{early} vs {later}");
    assert!((9..=16).contains(&arrival), "force arrives at {arrival} ms");
    assert!(
        r.trace.theta[8] > 5e-3,
        "the joint moves meanwhile: {}",
        r.trace.theta[8]
    );
    // Off the sensor for most of the delay (a short push in the first 3 ms, then away).
    let off = r.trace.in_contact.as_ref().unwrap()[1..11]
        .iter()
        .filter(|&&c| !c)
        .count();
    assert!(
        off >= 6,
        "tip off the sensor during the delay: {off} of 10 samples"
    );
}

#[test]
fn closed_loop_separates_and_impacts_at_gains_the_locked_model_calls_stable() {
    let (base, am) = models();
    let d = base.discretize(Configuration::Locked, 1e-3).unwrap();
    let kf_crit = stability::critical_kf(&d, 0.05, 10.0, 1e-6).unwrap();
    let mut e = Experiment::new(ExperimentKind::ClosedLoop);
    e.kf = 0.05;
    assert!(e.kf < kf_crit);
    let r = run_experiment(&am, &e, "cl", HybridOptions::default()).unwrap();
    let contact = r.trace.in_contact.as_ref().unwrap();
    let lost = contact.iter().filter(|&&c| !c).count();
    println!(
        "K_f = {} (< {kf_crit:.4}): {} impacts, {lost} samples out of contact",
        e.kf, r.trace.impacts
    );
    assert!(r.trace.impacts >= 3);
    assert!(lost >= 3);
    // The locked model at the same gain never loses contact in the sense of Eq. 6 (it has no
    // such state) yet demands tension right after the start; the hybrid one separates instead.
}

#[test]
fn preload_keeps_contact_after_closing_the_loop() {
    // Fig. 11: 0.5 N·m held for 2 s, then Eq. 9: f_c > 0 throughout the closed-loop part.
    let (_, am) = models();
    let e = Experiment::new(ExperimentKind::OpenThenClosed);
    let r = run_experiment(&am, &e, "otc", HybridOptions::default()).unwrap();
    let k0 = (e.switch_time_s / 1e-3) as usize;
    let after = &r.trace.force[k0..];
    let min = after.iter().cloned().fold(f64::MAX, f64::min);
    let contact = r.trace.in_contact.as_ref().unwrap()[k0..]
        .iter()
        .all(|&c| c);
    println!("min force after the switch {min:.3} N, in contact throughout: {contact}");
    assert!(min > 0.0 && contact);
    // Without the preload, the same gains from light contact lose contact.
    let r2 = run_experiment(
        &am,
        &Experiment::new(ExperimentKind::ClosedLoop),
        "cl",
        HybridOptions::default(),
    )
    .unwrap();
    assert!(r2.trace.in_contact.as_ref().unwrap().iter().any(|&c| !c));
}
