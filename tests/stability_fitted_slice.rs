//! Slice of `examples/stability_sweep.rs` (2 seeds): on synthetic campaigns with hidden
//! contact separation, joint friction and modal damping, the critical gain of cli.md's
//! `fitted` replay of the model fitted with the true effect set is within 10 % of the truth
//! rig's (same replay on the campaign's own model), and the locked-contact baseline's is not
//! closer. The truth is drawn per seed by the datasets crate and read only to score.

use flexarm_datasets::{generate, CampaignSpec, MemoryWriter};
use flexarm_identify::campaign::FitData;
use flexarm_identify::fit::{fit_campaign, FitSettings};
use flexarm_ingest::{Metadata, RunTable};
use flexarm_simulate::stability::{replay_search, KfGrid, ReplaySpec};
use flexarm_simulate::{ArmModel, Effects, ModeSource, Rig};
use std::path::PathBuf;

const EFFECTS: &str = "contact_separation,joint_friction,modal_damping";

#[test]
fn fitted_critical_gain_within_ten_percent_of_the_truth() {
    let rig = Rig::paper();
    let base = ArmModel::from_rig(&rig, ModeSource::Table, None).unwrap();
    let e = Effects::parse(
        EFFECTS,
        base.n_modes(),
        base.rig_filter_hz,
        base.rig_torque_limit_nm,
    )
    .unwrap();
    let nominal = base.with_effects(&rig, e).unwrap();
    let spec_replay = ReplaySpec::new(0.05, 1.0);
    let grid = KfGrid::default();
    for seed in [1u64, 2] {
        let spec = CampaignSpec::new(rig.clone(), Some(EFFECTS.into()), seed);
        let mut w = MemoryWriter::default();
        let camp = generate(&spec, &mut w).unwrap();
        let tables: Vec<(PathBuf, RunTable)> = w
            .runs
            .iter()
            .map(|r| {
                let n = r.signals[0].1.len();
                let t = (0..n).map(|k| k as f64 * r.sample_period_s).collect();
                let meta: Metadata = r.metadata.iter().cloned().collect();
                let p = PathBuf::from(format!("memory:{}", r.run_id));
                let table = RunTable::new(t, r.signals.clone(), meta, &p).unwrap();
                (p, table)
            })
            .collect();
        let data = FitData::from_tables(&tables).unwrap();
        let fin = fit_campaign(&nominal, &data, &FitSettings::default()).unwrap();
        let bas = fit_campaign(&base, &data, &FitSettings::default()).unwrap();
        let mut truth = base.with_effects(&rig, camp.truth.effects.clone()).unwrap();
        truth.measurement = camp.truth.measurement.clone();
        let mut fm = nominal.with_params(&fin.params).unwrap();
        let mut bm = base.with_params(&bas.params).unwrap();
        fm.measurement = truth.measurement.clone();
        bm.measurement = truth.measurement.clone();
        let kt = replay_search(&truth, &spec_replay, &grid)
            .unwrap()
            .critical_kf
            .expect("the truth loses stability below K_f = 1");
        let kfin = replay_search(&fm, &spec_replay, &grid)
            .unwrap()
            .critical_kf
            .expect("final model critical gain");
        let kb = replay_search(&bm, &spec_replay, &grid).unwrap().critical_kf;
        let ef = (kfin / kt - 1.0).abs();
        let eb = kb.map(|k| (k / kt - 1.0).abs()).unwrap_or(f64::INFINITY);
        eprintln!(
            "seed {seed}: truth {kt:.4} final {kfin:.4} ({:.1} %) baseline {kb:?} ({:.1} %)",
            100.0 * ef,
            100.0 * eb
        );
        assert!(ef <= 0.1, "seed {seed}: final {kfin} vs truth {kt}");
        assert!(
            eb > ef,
            "seed {seed}: baseline {kb:?} closer than final {kfin}"
        );
    }
}
