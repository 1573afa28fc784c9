//! cli.md's `fitted` replay on a rig with joint friction: a joint that never breaks away from
//! light contact is not `stable`, whether the tip starts touching the sensor or 1 nm from it,
//! and the replay's label is the one the measured-run classifier gives the same force.

use flexarm_simulate::classify::{classify_force, classify_run, ClassifySettings};
use flexarm_simulate::stability::{replay_search, KfGrid, ReplaySpec, Replayer};
use flexarm_simulate::{ArmModel, ModeSource, Rig, RunClass};

fn as_measured() -> ArmModel {
    let rig = Rig::paper();
    ArmModel::from_rig(&rig, ModeSource::Table, None)
        .unwrap()
        .as_measured(&rig)
        .unwrap()
}

#[test]
fn a_joint_held_by_friction_at_zero_force_is_not_stable() {
    let m = as_measured();
    let breakaway = m.effects.joint_friction.as_ref().unwrap().static_nm;
    let fd = 1.0;
    let spec = ReplaySpec::new(0.05, fd);
    let r = Replayer::new(&m);
    // From light contact the force is 0, so Eq. 9 commands (l − K_f) f_d: below breakaway
    // for K_f > l − τ_s / f_d, and nothing moves.
    let kf_held = m.length_m - 0.5 * breakaway / fd;
    let (tr, c) = r.run(kf_held, &spec).unwrap();
    assert!(tr.force.iter().all(|&f| f.abs() < 1e-12), "the joint moved");
    assert!(tr.in_contact.as_ref().unwrap().iter().all(|&c| c));
    assert_eq!(c.class, RunClass::ContactLoss, "{c:?}");
    // The measured-run classifier (force only, noise estimated) says the same of this force.
    let observed = classify_force(
        &tr.force,
        None,
        tr.sample_period_s,
        fd,
        None,
        &ClassifySettings::measured(),
    );
    assert_eq!(observed.class, c.class);
    // A 1 nm gap (tip not touching) gives the same label.
    let mut gap = m.clone();
    gap.effects.contact_separation.as_mut().unwrap().gap_m = 1e-9;
    let rg = Replayer::new(&gap);
    let n = tr.force.len();
    let tr_gap = rg.run_law(&spec.law(kf_held, m.length_m), n).unwrap();
    assert!(tr_gap.in_contact.as_ref().unwrap().iter().all(|&c| !c));
    let c_gap = classify_run(&tr_gap, fd, Some(n), &ClassifySettings::default());
    assert_eq!(c_gap.class, c.class);
    // Well below that gain the loop presses and settles: stable, also by the force alone.
    let (tr, c) = r.run(0.2, &spec).unwrap();
    assert_eq!(c.class, RunClass::Stable, "{c:?}");
    assert!((c.mean_force_n - fd).abs() < 0.3 * fd, "{c:?}");
    let observed = classify_force(
        &tr.force,
        None,
        tr.sample_period_s,
        fd,
        None,
        &ClassifySettings::measured(),
    );
    assert_eq!(observed.class, RunClass::Stable);
}

#[test]
fn the_critical_gain_is_not_above_the_gain_where_the_joint_stays_held() {
    // The held window starts at K_f = l − τ_s / f_d (0.3645 on the as-measured rig at
    // f_d = 1 N); the replay's critical gain cannot lie above it.
    let m = as_measured();
    let breakaway = m.effects.joint_friction.as_ref().unwrap().static_nm;
    let edge = m.length_m - breakaway;
    let grid = KfGrid {
        kf_max: 0.6,
        ..KfGrid::default()
    };
    let s = replay_search(&m, &ReplaySpec::new(0.05, 1.0), &grid).unwrap();
    let k = s.critical_kf.unwrap();
    assert!(
        k <= edge + grid.tol,
        "critical {k} above the held edge {edge}: {:?}",
        s.unstable_intervals
    );
    assert!(k > 0.0704, "{k}");
}
