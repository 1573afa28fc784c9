//! Diagnosis against hidden truths (the fast slice of `examples/diagnose_sweep.rs`): the
//! campaigns are generated here, diagnose sees only their runs.

mod diagnose_common;
use diagnose_common as common;

use flexarm_datasets::Truth;
use flexarm_identify::campaign::FitData;
use flexarm_identify::diagnose::{diagnose, list_campaign_dir, DiagnoseSettings, Diagnosis};
use flexarm_simulate::effects::EFFECT_NAMES;
use flexarm_simulate::{ArmModel, ModeSource, Rig};

fn run(spec: Option<String>, seed: u64) -> Diagnosis {
    run_with(spec, seed, false)
}

fn run_with(spec: Option<String>, seed: u64, leave_out_unsettled: bool) -> Diagnosis {
    let rig = Rig::paper();
    let base = ArmModel::from_rig(&rig, ModeSource::Table, None).unwrap();
    let data = common::campaign(seed, spec);
    let settings = DiagnoseSettings {
        stability: None,
        leave_out_unsettled,
        ..DiagnoseSettings::default()
    };
    diagnose(&base, &rig, &data, &settings).unwrap()
}

/// The sweep's campaign of `seed` (its hidden effects checked to be `hidden`), diagnosed
/// with the default settings; with the runs and the generator's truth for scoring.
fn run_drawn(seed: u64, hidden: &[&str]) -> (Diagnosis, FitData, Truth) {
    let (names, spec) = common::draw(seed);
    assert_eq!(names, hidden);
    let rig = Rig::paper();
    let base = ArmModel::from_rig(&rig, ModeSource::Table, None).unwrap();
    let (data, truth) = common::campaign_with_truth(seed, spec);
    let settings = DiagnoseSettings {
        stability: None,
        ..DiagnoseSettings::default()
    };
    (
        diagnose(&base, &rig, &data, &settings).unwrap(),
        data,
        truth,
    )
}

fn named(d: &Diagnosis) -> Vec<&str> {
    d.effects.iter().map(|e| e.name.as_str()).collect()
}

/// Asserts that `d` names exactly `expected` (sorted), in any order; the notes on failure.
fn assert_named_exactly(d: &Diagnosis, expected: &[&str]) {
    let mut n = named(d);
    n.sort();
    assert_eq!(n, expected, "{:#?}", d.notes);
}

#[test]
fn clean_campaign_accepts_nothing() {
    // Seed 3 of the sweep draws no hidden effect.
    let (names, spec) = common::draw(3);
    assert!(names.is_empty());
    let d = run(spec, 3);
    assert!(named(&d).is_empty(), "named {:?}", named(&d));
    assert!(d.baseline.fit_percent > 80.0, "{}", d.baseline.fit_percent);
    // Every effect of cli.md (hub_root_coupling too) is reported as rejected, with why.
    assert_eq!(d.rejected.len(), EFFECT_NAMES.len());
    assert!(d.finding.contains("nothing is added"), "{}", d.finding);
}

#[test]
fn hidden_sensor_filter_is_named_with_its_gain() {
    // Seed 11 of the sweep hides a sensor filter (cut-off drawn in 150–400 Hz).
    let (names, spec) = common::draw(11);
    assert_eq!(names, vec!["sensor_filter"]);
    let d = run(spec.clone(), 11);
    assert_eq!(named(&d), names, "{spec:?}");
    let e = &d.effects[0];
    assert!(
        e.gain.fit_percent_after > e.gain.fit_percent_before,
        "{e:?}"
    );
    assert!(e.gain.bic_delta < 0.0, "{e:?}");
    assert!(d.final_params().contains_key("sensor_filter_hz"));
}

#[test]
fn campaign_listing_never_opens_the_truth() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("camp");
    let mut spec = flexarm_datasets::CampaignSpec::new(Rig::paper(), None, 2);
    spec.runs = vec![(flexarm_simulate::experiments::ExperimentKind::Step, 2)];
    let c =
        flexarm_datasets::write_campaign_dir(&spec, &out, flexarm_datasets::Format::Csv).unwrap();
    // The truth inside the folder, under names a careless loader would try.
    flexarm_datasets::write_truth(&c.truth, &out.join("truth.json")).unwrap();
    flexarm_datasets::write_truth(&c.truth, &out.join(".truth.csv")).unwrap();
    let files = list_campaign_dir(&out).unwrap();
    assert_eq!(files.read.len(), 2);
    assert!(files
        .read
        .iter()
        .all(|p| p.extension().unwrap() == "csv" && !p.to_string_lossy().contains("truth")));
    assert_eq!(files.skipped.len(), 2);
}

/// A 250 Hz sensor filter destabilises the campaign's force loops (a growing ~103 Hz
/// oscillation from the start). Output error follows such a run's phase poorly: scored (the
/// default), nothing but the filter may be named (with the classic LM's Jacobian after every
/// step the filter's screening lost held-out fit on them and nothing was named; with the
/// secant updates it is named). With `leave_out_unsettled` they are left out, with a note
/// each, and the filter is named from the other runs.
#[test]
fn unsettled_force_loops_can_be_left_out_and_the_filter_is_then_named() {
    let spec = Some("sensor_filter:hz=250".to_string());
    let scored = run(spec.clone(), 2);
    assert!(!scored.notes.iter().any(|n| n.contains("does not settle")));
    assert!(
        named(&scored).iter().all(|n| *n == "sensor_filter"),
        "{:?}",
        named(&scored)
    );
    let d = run_with(spec, 2, true);
    let left: Vec<&String> = d
        .notes
        .iter()
        .filter(|n| n.contains("does not settle"))
        .collect();
    assert!(!left.is_empty(), "{:?}", d.notes);
    assert!(
        left.iter()
            .all(|n| n.contains("closed_loop") || n.contains("open_then_closed")),
        "{left:?}"
    );
    assert_eq!(named(&d), vec!["sensor_filter"]);
    // The estimation/held-out split holds no left-out run.
    for n in &left {
        let id = n.trim_start_matches("run ").split(':').next().unwrap();
        assert!(!d.split.estimation.iter().any(|r| r == id), "{id}");
        assert!(!d.split.held_out.iter().any(|r| r == id), "{id}");
    }
}

/// Issue 6: accepted parameters meet the identify issue's tolerances. Sweep seed 7 hides
/// joint friction and a 2.1 ms delay; both are named, and with the identify-grade final
/// fit their parameters (breakaway and Coulomb within 10 %, delay within half a sample) and
/// the final model's modes (1 %) and sensor stiffness (3 %) are within tolerance of the
/// generator's truth. (Before that fit: breakaway −18.5 %, Coulomb +10.6 %, stiffness
/// +11.4 %.)
#[test]
fn accepted_parameters_meet_the_identify_tolerances() {
    let (d, _, truth) = run_drawn(7, &["joint_friction", "actuation_delay"]);
    assert_named_exactly(&d, &["actuation_delay", "joint_friction"]);
    let fin = flexarm_identify::diagnose::final_param_set(&d);
    let mut failures = Vec::new();
    for (name, tol, relative) in [
        ("friction_static_nm", 0.10, true),
        ("friction_coulomb_nm", 0.10, true),
        ("actuation_delay_s", 0.5e-3, false),
        ("mode1_hz", 0.01, true),
        ("mode2_hz", 0.01, true),
        ("sensor_stiffness_n_per_m", 0.03, true),
    ] {
        let (v, t) = (fin.get(name).unwrap(), truth.params[name]);
        let err = if relative { v / t - 1.0 } else { v - t };
        if err.abs() > tol {
            failures.push(format!("{name}: {v} against {t} ({err:+.4})"));
        }
    }
    // The accepted effects report the same values as the final model.
    for e in &d.effects {
        for (k, v) in &e.params {
            assert_eq!(Some(*v), fin.get(k), "{k}");
        }
    }
    assert!(failures.is_empty(), "{failures:#?}\n{:#?}", d.notes);
}

/// A delay and a missing mode that neither passes alone are named together (sweep seed 47:
/// the true rig's modes at 23.7, 82.5 and 224 Hz; with the delay missing, the third mode's
/// screening fit moves the other two away, and without the third mode the delay's does).
/// Without the pair screening this campaign was diagnosed as `modal_damping` +
/// `unmodeled_mode`, with mode 2 off by 5 %.
#[test]
fn a_delay_and_a_missing_mode_that_fail_alone_are_named_as_a_pair() {
    let (d, data, truth) = run_drawn(47, &["actuation_delay", "unmodeled_mode"]);
    assert_named_exactly(&d, &["actuation_delay", "unmodeled_mode"]);
    assert!(
        d.effects
            .iter()
            .all(|e| e.evidence.contains("accepted together with")),
        "{:#?}",
        d.effects
    );
    let mut with: Vec<&str> = d
        .effects
        .iter()
        .filter_map(|e| e.accepted_with.as_deref())
        .collect();
    with.sort();
    assert_eq!(with, ["actuation_delay", "unmodeled_mode"]);
    assert!(d.finding.contains("together"), "{}", d.finding);
    let fin = flexarm_identify::diagnose::final_param_set(&d);
    for name in ["mode1_hz", "mode2_hz", "mode3_hz"] {
        let (v, t) = (fin.get(name).unwrap(), truth.params[name]);
        assert!((v / t - 1.0).abs() < 0.01, "{name}: {v} against {t}");
    }
    let ts = data.runs[0].sample_period_s;
    let delay = fin.get("actuation_delay_s").unwrap();
    assert!(
        (delay - truth.params["actuation_delay_s"]).abs() < 0.5 * ts,
        "delay {delay}"
    );
}

/// A hidden delay alone is named alone (sweep seed 27: 2.7 ms). A sensor filter passed its
/// screening in round 2 (a screening fit moves every parameter, so part of any candidate's
/// gain is those parameters' extra iterations); the backward step finds that removing it
/// from the final model costs less than the acceptance threshold and takes it out again.
#[test]
fn an_effect_the_final_model_does_not_need_is_taken_out_again() {
    let (d, data, truth) = run_drawn(27, &["actuation_delay"]);
    assert_eq!(named(&d), ["actuation_delay"], "{:#?}", d.notes);
    let fin = flexarm_identify::diagnose::final_param_set(&d);
    let ts = data.runs[0].sample_period_s;
    let delay = fin.get("actuation_delay_s").unwrap();
    assert!(
        (delay - truth.params["actuation_delay_s"]).abs() < 0.5 * ts,
        "delay {delay}"
    );
    assert!(fin.get("sensor_filter_hz").is_none(), "{fin:?}");
    // Every effect not named says why, with its screening numbers where it was screened.
    let filter = d
        .rejected
        .iter()
        .find(|r| r.name == "sensor_filter")
        .expect("the filter is reported");
    assert!(filter.screened.is_some(), "{filter:?}");
    assert!(
        d.final_fit.fit_percent > 90.0,
        "{}",
        d.final_fit.fit_percent
    );
}

/// A filter near the Nyquist frequency with a missing mode (sweep seed 20: 367 Hz at 1 kHz,
/// the beam's third mode). The filter's lag signature stays silent (half a sample of lag,
/// under the mode's residual), so the filter is screened every round anyway, from a grid
/// of cut-offs; both are named.
#[test]
fn a_filter_without_a_signature_is_screened_and_named() {
    let (d, _, truth) = run_drawn(20, &["sensor_filter", "unmodeled_mode"]);
    assert_named_exactly(&d, &["sensor_filter", "unmodeled_mode"]);
    let lag = d.signatures.iter().find(|s| s.name == "filter").unwrap();
    assert!(!lag.fired, "{lag:?}");
    let fin = flexarm_identify::diagnose::final_param_set(&d);
    let (v, t) = (fin.get("mode3_hz").unwrap(), truth.params["mode3_hz"]);
    assert!((v / t - 1.0).abs() < 0.01, "mode 3: {v} against {t}");
    assert!(d.final_fit.fit_percent > d.baseline.fit_percent + 20.0);
}

/// A 150 Hz sensor filter alone destabilises the force loops (seed 3): the measured loops
/// diverge and are cut at the onset, and the model with the filter predicts the divergence
/// with another phase. Scored as they are, those runs cost the filter 43 points of its
/// closed-loop fit (−0.0 → −42.9 %) and it failed on held-out fit despite a BIC 5430
/// lower; with the blocks of diverged runs scored no lower than 0 % (the default) it is
/// named, its cut-off within the identify tolerance (15 %).
#[test]
fn a_filter_that_destabilises_the_force_loops_is_named_when_diverged_runs_are_floored() {
    let spec = Some("sensor_filter:hz=150".to_string());
    let rig = Rig::paper();
    let base = ArmModel::from_rig(&rig, ModeSource::Table, None).unwrap();
    let data = common::campaign(3, spec);
    let with = |floor_diverged: bool| {
        let settings = DiagnoseSettings {
            stability: None,
            floor_diverged,
            ..DiagnoseSettings::default()
        };
        diagnose(&base, &rig, &data, &settings).unwrap()
    };
    let d = with(true);
    assert!(
        d.notes.iter().any(|n| n.contains("force loop diverged")),
        "{:#?}",
        d.notes
    );
    assert!(
        d.notes
            .iter()
            .any(|n| n.contains("counts as no lower than 0 %")),
        "{:#?}",
        d.notes
    );
    assert_eq!(named(&d), ["sensor_filter"], "{:#?}", d.notes);
    let hz = d.final_params()["sensor_filter_hz"];
    assert!((hz / 150.0 - 1.0).abs() < 0.15, "cut-off {hz} Hz");
    let raw = with(false);
    assert!(named(&raw).is_empty(), "{:?}", named(&raw));
}

/// Sweep seed 48 hides friction, modal damping and a 3 ms delay. After friction, the
/// separating contact beats the damping in its round by 11 held-out points: its sensor
/// damping stands in for the modes' damping in a short screening fit. The final model
/// then fits the held-out runs at only 47 %. The runner-up swap refits it with the damping
/// in the contact's place, as `flexarm identify` fits (63 %, a lower BIC), and that set
/// refitted from the rig's values by the completion reaches 88 % (section 19; before it,
/// the swap's fit repeated from its own optimum did). The hidden set is named, with every
/// parameter within the identify tolerances, and the separation is reported as rejected,
/// with why.
#[test]
fn a_runner_up_that_fits_better_in_an_accepted_effects_place_replaces_it() {
    let (d, _, truth) = run_drawn(48, &["joint_friction", "modal_damping", "actuation_delay"]);
    assert_named_exactly(&d, &["actuation_delay", "joint_friction", "modal_damping"]);
    assert!(
        d.notes
            .iter()
            .any(|n| n == "runner-up swap: kept modal_damping in place of contact_separation"),
        "{:#?}",
        d.notes
    );
    assert!(
        d.notes.iter().any(|n| {
            n.starts_with("identify-grade fit repeated (1): kept")
                || n.starts_with("completion: the final set refitted from the rig's values: kept")
        }),
        "{:#?}",
        d.notes
    );
    let sep = d
        .rejected
        .iter()
        .find(|r| r.name == "contact_separation")
        .expect("separation is reported");
    assert!(sep.why.contains("fits better in its place"), "{sep:?}");
    assert!(
        d.final_fit.fit_percent > 80.0,
        "{}",
        d.final_fit.fit_percent
    );
    let fin = flexarm_identify::diagnose::final_param_set(&d);
    let delay = fin.get("actuation_delay_s").unwrap();
    assert!(
        (delay - truth.params["actuation_delay_s"]).abs() < 0.5e-3,
        "delay {delay}"
    );
    for (p, tol) in [
        ("mode1_zeta", 0.2),
        ("mode2_zeta", 0.2),
        ("friction_static_nm", 0.1),
        ("friction_coulomb_nm", 0.1),
    ] {
        let (v, t) = (fin.get(p).unwrap(), truth.params[p]);
        assert!((v / t - 1.0).abs() < tol, "{p}: {v} against {t}");
    }
}

/// Sweep seed 38 hides a 1.9 ms delay, the beam's third mode and a 0.34 N·m torque limit.
/// The force loops command up to 1.94 N·m and their replays limit-cycle: the closed-loop
/// cost is rough, and the identify-grade fit of the hidden set from the rig's values alone
/// stops at 27 % held-out (the true model: 99 %). With the identify-grade fits' direct-replay
/// start (the plant driven by the logged torque, then closed-loop LM) and the torque-limit
/// grids that reach the limit, the hidden set is named (before: saturation, a false damping
/// and the delay, 38 % held-out; with the grids alone: the same), and the delay and the
/// torque limit are fitted within half a sample and 2 % (`docs/diagnose.md`, section 18).
#[test]
fn a_limit_cycling_campaign_is_fitted_from_the_direct_replays_start() {
    let (d, data, truth) = run_drawn(
        38,
        &["actuation_delay", "unmodeled_mode", "torque_saturation"],
    );
    assert_named_exactly(
        &d,
        &["actuation_delay", "torque_saturation", "unmodeled_mode"],
    );
    assert!(
        d.final_fit.fit_percent > 60.0,
        "{}",
        d.final_fit.fit_percent
    );
    let fin = flexarm_identify::diagnose::final_param_set(&d);
    let ts = data.runs[0].sample_period_s;
    let delay = fin.get("actuation_delay_s").unwrap();
    assert!(
        (delay - truth.params["actuation_delay_s"]).abs() < 0.5 * ts,
        "delay {delay}"
    );
    let limit = fin.get("torque_limit_nm").unwrap();
    assert!(
        (limit / truth.params["torque_limit_nm"] - 1.0).abs() < 0.02,
        "limit {limit}"
    );
    for p in ["mode1_hz", "mode2_hz"] {
        let (v, t) = (fin.get(p).unwrap(), truth.params[p]);
        assert!((v / t - 1.0).abs() < 0.01, "{p}: {v} against {t}");
    }
}

/// Sweep seed 44 (a 3 µm gap with restitution 0.28, a 371 Hz filter and the beam's third
/// mode): the mode drives the locked-contact force loops unstable without the other two, so
/// no round's screening reaches it, and the greedy search ends with separation alone (52 %
/// held-out). The completion adds every candidate the evidence pointed to at once and
/// refits identify-grade (from the rig's values: the final ones sit at a −146 µm preload):
/// the hidden three are named, the filter and the mode within the identify tolerances
/// (`docs/diagnose.md`, section 19). A false damping at ζ ≈ 10⁻⁵ comes with them.
#[test]
fn effects_that_misfit_alone_are_named_by_the_completion() {
    let (d, _data, truth) = run_drawn(
        44,
        &["contact_separation", "sensor_filter", "unmodeled_mode"],
    );
    let n = named(&d);
    for e in ["contact_separation", "sensor_filter", "unmodeled_mode"] {
        assert!(n.contains(&e), "{e} not in {n:?}\n{:#?}", d.notes);
    }
    assert!(
        d.notes
            .iter()
            .any(|x| x.starts_with("completion:") && x.ends_with(": kept")),
        "{:#?}",
        d.notes
    );
    assert!(
        d.final_fit.fit_percent > 70.0,
        "{}",
        d.final_fit.fit_percent
    );
    let fin = flexarm_identify::diagnose::final_param_set(&d);
    for (p, tol) in [
        ("sensor_filter_hz", 0.15),
        ("mode3_hz", 0.01),
        ("mode1_hz", 0.01),
        ("mode2_hz", 0.01),
        ("sensor_stiffness_n_per_m", 0.03),
    ] {
        let (v, t) = (fin.get(p).unwrap(), truth.params[p]);
        assert!((v / t - 1.0).abs() < tol, "{p}: {v} against {t}");
    }
}

/// Sweep seed 24 (separation alone: gap 0, restitution 0.438): every measured force loop
/// settles, yet the closed-loop identify-grade fit alone predicts the held-out runs at only
/// 84.9 % (a 9.4 µm gap); the direct-replay start is skipped only above 95 %, so it runs
/// here and reaches 96.4 % (`docs/diagnose.md`, section 22).
#[test]
fn the_direct_start_still_runs_where_the_loops_settle_but_the_closed_loop_fit_is_poor() {
    let (d, _, truth) = run_drawn(24, &["contact_separation"]);
    assert_named_exactly(&d, &["contact_separation"]);
    assert!(
        d.final_fit.fit_percent > 95.0,
        "{} {:#?}",
        d.final_fit.fit_percent,
        d.notes
    );
    let fin = flexarm_identify::diagnose::final_param_set(&d);
    let gap = fin.get("contact_gap_m").unwrap();
    assert!(
        (gap - truth.params["contact_gap_m"]).abs() < 1e-6,
        "gap {gap}"
    );
}
