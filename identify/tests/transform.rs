//! The optimiser coordinates keep the model physical by construction: any real vector maps
//! to positive levels with static ≥ Coulomb, in each direction when they differ.

use flexarm_identify::campaign::FitRun;
use flexarm_identify::problem::{Method, OeProblem};
use flexarm_simulate::{ArmModel, Effects, ModeSource, Rig};
use std::path::PathBuf;

#[test]
fn static_over_coulomb_per_direction_for_any_coordinates() {
    let rig = Rig::rigid();
    let base = ArmModel::from_rig(&rig, ModeSource::Table, None).unwrap();
    let e = Effects::parse(
        "joint_friction:static=0.1,coulomb=0.08,static_neg=0.15,coulomb_neg=0.09",
        0,
        None,
        None,
    )
    .unwrap();
    let m = base.with_effects(&rig, e).unwrap();
    let p = m.params();
    assert_eq!(p.get("friction_static_neg_nm"), Some(0.15));
    let run = FitRun {
        run_id: "r".into(),
        path: PathBuf::from("memory:r"),
        experiment: "torque_ramp".into(),
        metadata: vec![],
        sample_period_s: 1e-3,
        tau_cmd: vec![0.0; 32],
        theta: Some(vec![0.0; 32]),
        theta_dot: None,
        force: None,
        contact: false,
        columns: Vec::new(),
    };
    let runs = [run];
    let free: Vec<String> = [
        "friction_static_nm",
        "friction_coulomb_nm",
        "friction_static_neg_nm",
        "friction_coulomb_neg_nm",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let prob = OeProblem::new(&m, &p, &free, &runs, Method::Direct).unwrap();
    let x = prob.to_x(&p).unwrap();
    let back = prob.params_at(&x).unwrap();
    for n in &free {
        assert!(
            (back.get(n).unwrap() / p.get(n).unwrap() - 1.0).abs() < 1e-12,
            "{n}"
        );
    }
    let mut rng = flexarm_simulate::rng::Rng::new(5);
    for _ in 0..200 {
        let x: Vec<f64> = (0..4).map(|_| rng.range(-6.0, 0.5)).collect();
        let q = prob.params_at(&x).unwrap();
        let g = |n: &str| q.get(n).unwrap();
        assert!(g("friction_coulomb_nm") > 0.0 && g("friction_coulomb_neg_nm") > 0.0);
        assert!(g("friction_static_nm") >= g("friction_coulomb_nm"));
        assert!(g("friction_static_neg_nm") >= g("friction_coulomb_neg_nm"));
    }
}
