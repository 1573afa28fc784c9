//! Synthetic campaigns with truth drawn per seed, shared by the recovery tests and the
//! `sweep` example. The fitter never sees the truth: only the run tables built here.
#![allow(dead_code)]

use flexarm_identify::campaign::FitData;
use flexarm_ingest::{Metadata, RunTable};
use flexarm_simulate::experiments::{run_experiment, Experiment, ExperimentKind};
use flexarm_simulate::hybrid::HybridOptions;
use flexarm_simulate::rng::Rng;
use flexarm_simulate::{ArmModel, Effects, Measurement, ModeSource, ParamSet, Rig};
use std::path::PathBuf;

/// Effects of the recovery slice.
pub const EFFECTS: &str = "joint_friction,modal_damping";

/// The nominal model the fitter starts from (rig values, default effect magnitudes).
pub fn nominal(effects: &str) -> ArmModel {
    let rig = Rig::paper();
    let base = ArmModel::from_rig(&rig, ModeSource::Table, None).unwrap();
    let e = Effects::parse(
        effects,
        base.n_modes(),
        base.rig_filter_hz,
        base.rig_torque_limit_nm,
    )
    .unwrap();
    base.with_effects(&rig, e).unwrap()
}

/// A truth drawn from `seed`: modal frequencies ±8 %, damping 0.005–0.03, static friction
/// 0.05–0.15 N·m with Coulomb at 60–95 % of it, viscous 0.001–0.005, sensor stiffness
/// ×0.8–1.25; noise and quantisation on.
pub fn draw_truth(seed: u64, effects: &str) -> (ArmModel, ParamSet) {
    let m = nominal(effects);
    let mut rng = Rng::new(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ 0x1d);
    let mut p = m.params();
    for i in 1..=m.n_modes() {
        let n = format!("mode{i}_hz");
        let v = p.get(&n).unwrap() * rng.range(0.92, 1.08);
        p.set(&n, v).unwrap();
        let z = format!("mode{i}_zeta");
        if p.get(&z).is_some() {
            p.set(&z, rng.range(0.005, 0.03)).unwrap();
        }
    }
    if p.get("friction_static_nm").is_some() {
        let s = rng.range(0.05, 0.15);
        p.set("friction_static_nm", s).unwrap();
        p.set("friction_coulomb_nm", s * rng.range(0.6, 0.95))
            .unwrap();
        p.set("friction_viscous_nms", rng.range(0.001, 0.005))
            .unwrap();
    }
    let ks = p.get("sensor_stiffness_n_per_m").unwrap() * rng.range(0.8, 1.25);
    p.set("sensor_stiffness_n_per_m", ks).unwrap();
    let mut truth = m.with_params(&p).unwrap();
    truth.measurement = Measurement {
        quantize: true,
        force_noise_n: rng.range(0.002, 0.01),
        theta_noise_rad: 0.0,
        theta_dot_noise_rad_s: rng.range(0.0, 0.02),
        strain_noise: 0.0,
    };
    (truth, p)
}

/// A campaign of `runs` on the truth model: free_random 4 s, torque_ramp 6 s, step 1 s,
/// closed_loop 2 s (×2); about 15 s of data. Runs go through ingest's `RunTable`.
pub fn campaign(truth: &ArmModel, seed: u64) -> FitData {
    let mut rng = Rng::new(seed ^ 0xca3f);
    let static_nm = truth
        .effects
        .joint_friction
        .as_ref()
        .map(|f| f.static_nm)
        .unwrap_or(0.1);
    let mut specs = Vec::new();
    let mut e = Experiment::new(ExperimentKind::FreeRandom);
    e.duration_s = 4.0;
    e.noise_std_nm = rng.range(0.15, 0.3);
    specs.push(e);
    let mut e = Experiment::new(ExperimentKind::TorqueRamp);
    e.duration_s = 6.0;
    e.torque_nm = static_nm * rng.range(1.6, 2.2);
    specs.push(e);
    let mut e = Experiment::new(ExperimentKind::Step);
    e.torque_nm = rng.range(0.5, 1.2);
    specs.push(e);
    for _ in 0..2 {
        let mut e = Experiment::new(ExperimentKind::ClosedLoop);
        e.duration_s = 2.0;
        e.kf = rng.range(0.01, 0.05);
        e.kv = rng.range(0.03, 0.08);
        e.fd = rng.range(0.3, 2.0);
        specs.push(e);
    }
    let mut tables = Vec::new();
    for (i, mut e) in specs.into_iter().enumerate() {
        e.seed = rng.next_u64();
        let id = format!("{}-{:02}", e.kind.as_str(), i + 1);
        let r = run_experiment(truth, &e, &id, HybridOptions::default()).unwrap();
        let meta: Metadata = r.metadata.iter().cloned().collect();
        let tr = &r.trace;
        let mut cols = vec![
            ("tau_cmd".to_string(), tr.tau_cmd.clone()),
            ("theta".to_string(), tr.theta.clone()),
            ("theta_dot".to_string(), tr.theta_dot.clone()),
        ];
        if !tr.force.is_empty() {
            cols.push(("force".to_string(), tr.force.clone()));
        }
        let path = PathBuf::from(format!("memory:{id}"));
        let t = RunTable::new(tr.t.clone(), cols, meta, &path).unwrap();
        tables.push((path, t));
    }
    FitData::from_tables(&tables).unwrap()
}
