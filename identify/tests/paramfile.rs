//! The parameter file rebuilds the model it was written from, and bad files are refused
//! with the key named.

use flexarm_identify::fit::FitSettings;
use flexarm_identify::paramfile::{fnv1a64, ParamFile, FORMAT};
use flexarm_simulate::{ArmModel, Effects, ModeSource, Rig};

fn file_for(m: &ArmModel) -> ParamFile {
    ParamFile {
        format: FORMAT.into(),
        rig: "paper".into(),
        modes: "table".into(),
        effects: m.effects.names().iter().map(|s| s.to_string()).collect(),
        effect_values: m.effects.clone(),
        params: m.params().to_map(),
        intervals_95: Default::default(),
        non_identifiable: vec![],
        status: "converged".into(),
        fit_percent: 90.0,
        flexarm_version: "test".into(),
        inputs: vec![],
        settings: FitSettings::default(),
    }
}

#[test]
fn round_trip_rebuilds_the_model() {
    let rig = Rig::paper();
    let base = ArmModel::from_rig(&rig, ModeSource::Table, None).unwrap();
    let e = Effects::parse(
        "joint_friction:static=0.11,coulomb=0.08,modal_damping",
        2,
        None,
        None,
    )
    .unwrap();
    let m = base.with_effects(&rig, e).unwrap();
    let mut p = m.params();
    p.set("mode1_hz", 24.9).unwrap();
    p.set("sensor_stiffness_n_per_m", 8000.0).unwrap();
    let m = m.with_params(&p).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("fit.json");
    file_for(&m).write(&path).unwrap();
    let back = ParamFile::read(&path).unwrap().model(&path).unwrap();
    assert_eq!(back.params().to_map(), m.params().to_map());
    assert_eq!(back.effects, m.effects);
    // The model itself, not just the numbers: same locked poles.
    let hz = |m: &ArmModel| {
        let (mm, kk) = m.locked_matrices().unwrap();
        ArmModel::natural_hz(&mm, &kk).unwrap()
    };
    assert_eq!(hz(&back), hz(&m));
}

/// A fit far from the rig file's scale (a joint 10⁴ times the paper's friction, beyond the
/// bounds placed around the rig file's start) reads back: bounds follow the fitted value.
#[test]
fn a_fit_beyond_the_rig_files_bounds_reads_back() {
    let rig = Rig::paper();
    let base = ArmModel::from_rig(&rig, ModeSource::Table, None).unwrap();
    let e = Effects::parse("joint_friction", 2, None, None).unwrap();
    let m = base.with_effects(&rig, e).unwrap();
    let stock = m.params();
    let coulomb = stock.get("friction_coulomb_nm").unwrap();
    let upper = stock.param("friction_coulomb_nm").unwrap().upper;
    let far = 1e4 * coulomb;
    assert!(far > upper, "{far} within the rig's bounds (upper {upper})");
    let mut f = file_for(&m);
    f.params.insert("friction_coulomb_nm".into(), far);
    f.params.insert("friction_static_nm".into(), 1.5 * far);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("fit.json");
    f.write(&path).unwrap();
    let back = ParamFile::read(&path).unwrap().model(&path).unwrap();
    assert_eq!(back.params().get("friction_coulomb_nm"), Some(far));
    assert_eq!(back.params().get("friction_static_nm"), Some(1.5 * far));
}

#[test]
fn bad_files_name_the_key() {
    let rig = Rig::paper();
    let m = ArmModel::from_rig(&rig, ModeSource::Table, None).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("fit.json");
    let mut f = file_for(&m);
    f.params.insert("mode1_hz".into(), -3.0);
    f.write(&path).unwrap();
    let err = ParamFile::read(&path)
        .unwrap()
        .model(&path)
        .unwrap_err()
        .to_string();
    assert!(err.contains("params.mode1_hz"), "{err}");
    std::fs::write(&path, "{\"format\": 3}").unwrap();
    let err = ParamFile::read(&path).unwrap_err().to_string();
    assert!(err.contains("line 1"), "{err}");
    // FNV-1a 64 reference values (the published test vectors).
    assert_eq!(fnv1a64(b""), 0xcbf29ce484222325);
    assert_eq!(fnv1a64(b"a"), 0xaf63dc4c8601ec8c);
}
