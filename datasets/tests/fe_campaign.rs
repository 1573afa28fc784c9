//! `--generator fe`: the finite-element rig writes the same campaign as the modal generator
//! (files, columns, metadata, logger timing), read back through the ingest reader; its truth
//! speaks the contract's names (Eq. 2 solved exactly for the rig, `hub_root_coupling`, the
//! third mode where it shows); its free frequency converges to the truth's `mode1_hz`; bad
//! settings are refused before anything is written.

use flexarm_datasets::{
    generate, write_campaign_dir, CampaignSpec, DatasetsError, Format, Generator, MemoryWriter,
    RigDrawn,
};
use flexarm_ingest::{read_run, ReadOptions};
use flexarm_simulate::experiments::ExperimentKind;
use flexarm_simulate::fe::FeLink;
use flexarm_simulate::{solve_modes, Rig};
use std::path::{Path, PathBuf};

/// Metadata keys only the FE generator writes.
const FE_KEYS: [&str; 5] = [
    "generator_model",
    "fe_dofs",
    "fe_substep_s",
    "fe_elements",
    "fe_modes",
];

fn fe(elements: usize, modes: Option<usize>) -> Generator {
    Generator::Fe { elements, modes }
}

fn tmpdir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("flexarm-ds-fe-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn files(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    v.sort();
    v
}

#[test]
fn the_fe_campaign_has_the_modal_ones_files_columns_metadata_and_timing() {
    let base = tmpdir("same");
    for format in [Format::Csv, Format::McapRos2] {
        let mut spec = CampaignSpec::new(
            Rig::paper(),
            Some("contact_separation,joint_friction,modal_damping".into()),
            5,
        );
        spec.runs = vec![
            (ExperimentKind::FreeRandom, 1),
            (ExperimentKind::Step, 1),
            (ExperimentKind::OpenThenClosed, 1),
        ];
        let tag = format.extension();
        let modal_dir = base.join(format!("modal-{tag}"));
        let modal = write_campaign_dir(&spec, &modal_dir, format).unwrap();
        spec.generator = fe(12, None);
        let fe_dir = base.join(format!("fe-{tag}"));
        let fe_c = write_campaign_dir(&spec, &fe_dir, format).unwrap();
        assert_eq!(files(&modal_dir), files(&fe_dir));
        assert_eq!(files(&fe_dir).len(), 3);
        // The same experiments, effect magnitudes, timing seeds and start times.
        for (a, b) in modal.truth.runs.iter().zip(&fe_c.truth.runs) {
            assert_eq!(a.experiment, b.experiment);
            assert_eq!(a.timing_seed, b.timing_seed);
            assert_eq!(a.start_time_unix_ns, b.start_time_unix_ns);
        }
        assert_eq!(modal.truth.effects, {
            let mut e = fe_c.truth.effects.clone();
            e.hub_root_coupling = false;
            e.unmodeled_modes = 0;
            e.modal_damping.as_mut().unwrap().truncate(2);
            e
        });
        assert_eq!(modal.truth.measurement, fe_c.truth.measurement);
        for name in files(&fe_dir) {
            let opts = ReadOptions::default();
            let m = read_run(&modal_dir.join(&name), &opts).unwrap();
            let f = read_run(&fe_dir.join(&name), &opts).unwrap();
            assert_eq!(m.len(), f.len(), "{name}");
            assert_eq!(m.t(), f.t(), "{name}: logged times differ");
            let cols = |r: &flexarm_ingest::RunTable| {
                let mut c = r.column_names();
                c.sort();
                c
            };
            assert_eq!(cols(&m), cols(&f), "{name}");
            let (mm, fm) = (m.metadata(), f.metadata());
            for (k, v) in mm.iter() {
                assert_eq!(fm.get(k), Some(v), "{name}: key {k}");
            }
            for (k, v) in fm.iter() {
                assert!(
                    mm.contains_key(k) || FE_KEYS.contains(&k.as_str()),
                    "{name}: extra key {k} = {v}"
                );
            }
            assert_eq!(fm["generator_model"], "fe");
            assert_eq!(fm["fe_elements"], "12");
            assert_eq!(fm["fe_modes"], "full");
            assert!(!mm.contains_key("generator_model"));
            // Written by another simulator: not the modal one's numbers.
            assert_ne!(m.column("theta"), f.column("theta"), "{name}");
        }
    }
    std::fs::remove_dir_all(&base).ok();
}

#[test]
fn the_truth_speaks_the_contracts_names_for_the_fe_rig() {
    let mut spec = CampaignSpec::new(Rig::paper(), Some("modal_damping".into()), 2);
    spec.runs = vec![(ExperimentKind::Step, 1), (ExperimentKind::ClosedLoop, 1)];
    spec.generator = fe(12, None);
    let c = generate(&spec, &mut MemoryWriter::default()).unwrap();
    let t = &c.truth;
    let paper = Rig::paper();
    let eq2 = solve_modes(paper.beam.as_ref().unwrap(), paper.hub_inertia_kg_m2, 3)
        .unwrap()
        .modal_hz();
    assert_eq!(t.generator, "fe");
    assert_eq!(t.params["mode1_hz"], eq2[0]);
    assert_eq!(t.params["mode2_hz"], eq2[1]);
    assert!(t.effects_on.contains(&"hub_root_coupling".into()));
    assert!(t.effects_on.contains(&"modal_damping".into()));
    let fe_t = t.fe.as_ref().unwrap();
    assert_eq!((fe_t.elements, fe_t.fe_modes), (12, None));
    let third = &fe_t.third_mode;
    assert!(third.simulated);
    // The test looked at every logged channel of every run.
    assert_eq!(third.channels.len(), 2 * 4);
    assert_eq!(third.shows, third.peak_over_floor >= third.factor);
    assert_eq!(
        third.shows,
        t.effects_on.contains(&"unmodeled_mode".into()),
        "{third:?}"
    );
    assert_eq!(
        t.params.get("mode3_hz").copied(),
        third.shows.then_some(eq2[2])
    );
    if third.shows {
        // The FE damps the modes beyond the list with its last ratio; so does the truth.
        assert_eq!(t.params["mode3_zeta"], t.params["mode2_zeta"]);
    }
    // Reduced to two flexible modes there is no third to show.
    spec.generator = fe(12, Some(2));
    let c = generate(&spec, &mut MemoryWriter::default()).unwrap();
    let t = &c.truth;
    let fe_t = t.fe.as_ref().unwrap();
    assert_eq!(fe_t.fe_modes, Some(2));
    assert_eq!(fe_t.free_hz.len(), 2);
    assert!(!fe_t.third_mode.simulated && !fe_t.third_mode.shows);
    assert!(!t.effects_on.contains(&"unmodeled_mode".into()));
    assert!(t.effects_on.contains(&"hub_root_coupling".into()));
}

/// The drawn rig rebuilt from the truth's record.
fn rebuilt(d: &RigDrawn) -> Rig {
    let mut r = Rig::paper();
    r.modal_table = None;
    r.beam.as_mut().unwrap().youngs_modulus_pa = d.youngs_modulus_pa.unwrap();
    r.sensor.as_mut().unwrap().stiffness_n_per_m = d.sensor_stiffness_n_per_m.unwrap();
    r.hub_inertia_kg_m2 = d.hub_inertia_kg_m2;
    r
}

#[test]
fn the_fe_free_frequencies_of_the_drawn_rig_converge_to_the_truths_eq2_at_40_elements() {
    for seed in [3, 17] {
        let mut spec = CampaignSpec::new(Rig::paper(), None, seed);
        spec.runs = vec![(ExperimentKind::TorqueRamp, 1)];
        spec.rig_spread = true;
        spec.generator = fe(40, Some(4));
        let c = generate(&spec, &mut MemoryWriter::default()).unwrap();
        let t = &c.truth;
        let fe_t = t.fe.as_ref().unwrap();
        for (i, name) in ["mode1_hz", "mode2_hz"].iter().enumerate() {
            let rel = fe_t.free_hz[i] / t.params[*name] - 1.0;
            assert!(
                rel.abs() < 1e-3,
                "seed {seed}: FE {} Hz vs Eq. 2 {} Hz ({rel:e})",
                fe_t.free_hz[i],
                t.params[*name]
            );
        }
        // The recorded drawn rig is the one simulated: its FE has the same frequencies.
        let d = t.rig_drawn.as_ref().unwrap();
        let link = FeLink::new(&rebuilt(d), 40).unwrap();
        let own = link.structure.free_hz().unwrap();
        for (a, b) in own.iter().zip(&fe_t.free_hz) {
            assert!((a / b - 1.0).abs() < 1e-9, "{a} vs {b}");
        }
        // And the drawn rig is not the paper's.
        let paper = Rig::paper();
        let eq2 = solve_modes(paper.beam.as_ref().unwrap(), paper.hub_inertia_kg_m2, 1)
            .unwrap()
            .modal_hz();
        assert!((t.params["mode1_hz"] / eq2[0] - 1.0).abs() > 1e-3);
    }
}

#[test]
fn bad_fe_settings_are_refused_naming_the_option_and_nothing_is_written() {
    let base = tmpdir("bad");
    let cases: [(Rig, Generator, Option<&str>, &[&str]); 5] = [
        (
            Rig::paper(),
            fe(1, None),
            None,
            &["--fe-elements", "at least 2"],
        ),
        (Rig::paper(), fe(12, Some(0)), None, &["--fe-modes"]),
        (
            Rig::paper(),
            fe(3, Some(7)),
            None,
            &["--fe-modes", "only 6"],
        ),
        (Rig::rigid(), fe(12, None), None, &["rigid", "beam"]),
        (
            Rig::paper(),
            fe(12, None),
            Some("unmodeled_mode"),
            &["--effects", "unmodeled_mode"],
        ),
    ];
    for (i, (rig, g, effects, words)) in cases.into_iter().enumerate() {
        let mut spec = CampaignSpec::new(rig, effects.map(String::from), 1);
        spec.runs = vec![(ExperimentKind::Step, 1)];
        spec.generator = g;
        let out = base.join(format!("c{i}"));
        let e = write_campaign_dir(&spec, &out, Format::Csv).unwrap_err();
        assert!(matches!(e, DatasetsError::BadSpec { .. }), "{e}");
        let msg = e.to_string();
        for w in words {
            assert!(msg.contains(w), "{msg} lacks `{w}`");
        }
        assert!(!out.exists(), "{}", out.display());
    }
    // No temporary folder left behind either.
    assert!(files(&base).is_empty(), "{:?}", files(&base));
    std::fs::remove_dir_all(&base).ok();
}
