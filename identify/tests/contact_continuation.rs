//! Stage 2's contact continuation under separation: on diagnose sweep seed 44 (a 3 µm gap
//! with restitution 0.28, a 371 Hz sensor filter and the beam's third mode, all drawn by the
//! sweep's generator) the whole records' output-error cost in the gap and the restitution is
//! a field of needles; the staged start from the rig's values must still reach the truth's
//! basin. The fitter is given the effects, not their magnitudes, and reads the runs only.
//! Without the continuation this fit ended at a 10 µm gap with restitution 0.6 (the first
//! grid's point), the sensor damping at the rig's 0.02 against 0.045 and the filter +25 %;
//! with it the gap is within 0.6 µm (fits started at the truth end 0.3–0.4 µm off).
//! Seed 24 checks the sensor damping, which the 60 ms grid of `docs/diagnose.md` section 20
//! finds (before it: −11 % with the gap at 2.6 µm against 0). Seed 22, whose force loops
//! never settle, checks that the continuation is then judged on the first second of each
//! contact run too (section 21).

mod diagnose_common;
use diagnose_common as common;

use flexarm_identify::campaign::FitData;
use flexarm_identify::diagnose::split_runs;
use flexarm_identify::fit::{fit_campaign, FitSettings};
use flexarm_simulate::ArmModel;

/// Fits `hidden` (the effects of sweep seed `seed`) from the rig's values and checks the
/// gap within `gap_tol_m` and every parameter given a relative tolerance against the truth.
fn fits_the_contact(seed: u64, hidden: &[&str], gap_tol_m: f64, tolerances: &[(&str, f64)]) {
    let (data, truth, stock) = common::with_true_effects(seed, hidden);
    check_contact_fit(seed, &data, &truth, &stock, gap_tol_m, tolerances);
}

/// Fits `data` from `stock` and checks the continuation was kept, the gap within
/// `gap_tol_m` and every parameter given a relative tolerance against `truth`.
fn check_contact_fit(
    seed: u64,
    data: &FitData,
    truth: &flexarm_datasets::Truth,
    stock: &ArmModel,
    gap_tol_m: f64,
    tolerances: &[(&str, f64)],
) {
    let fit = fit_campaign(stock, data, &FitSettings::default()).unwrap();
    let note = fit
        .notes
        .iter()
        .find(|n| n.starts_with("stage 2 contact continuation"))
        .expect("a note on the continuation");
    assert!(note.ends_with(": kept"), "{note}");
    let get = |n: &str| fit.params.get(n).unwrap();
    let mut failures = Vec::new();
    let g = get("contact_gap_m");
    if (g - truth.params["contact_gap_m"]).abs() > gap_tol_m {
        failures.push(format!("gap {g}"));
    }
    for &(n, tol) in tolerances {
        let (v, t) = (get(n), truth.params[n]);
        if (v / t - 1.0).abs() > tol {
            failures.push(format!("{n} {v} against {t}"));
        }
    }
    assert!(
        failures.is_empty(),
        "seed {seed}: {failures:?}\n{:#?}",
        fit.notes
    );
}

/// Diagnose's estimation runs of `data` ([`split_runs`]).
fn estimation_runs(data: &FitData) -> FitData {
    let (est, _) = split_runs(data);
    FitData {
        runs: est.iter().map(|&i| data.runs[i].clone()).collect(),
        notes: Vec::new(),
    }
}

#[test]
fn the_contact_parameters_are_found_through_short_windows() {
    fits_the_contact(
        44,
        &["contact_separation", "sensor_filter", "unmodeled_mode"],
        1e-6,
        &[
            ("mode1_hz", 0.01),
            ("mode2_hz", 0.01),
            ("mode3_hz", 0.01),
            ("sensor_stiffness_n_per_m", 0.03),
            ("sensor_filter_hz", 0.15),
            ("contact_restitution", 0.15),
            ("sensor_zeta", 0.10),
        ],
    );
}

/// Sweep seed 24: separation alone (gap 0, restitution 0.438, sensor damping 0.027). Over
/// 0.3 s the cost is rough in the sensor damping, over the first 60 ms smooth; before the
/// 60 ms damping × gap × restitution grid this fit ended with the damping at −11 % and the
/// gap at 2.6 µm (diagnose's fit on the estimation runs kept the rig's 0.02, −25 %;
/// `docs/diagnose.md`, section 20).
#[test]
fn the_sensor_damping_is_found_on_the_first_impacts() {
    fits_the_contact(
        24,
        &["contact_separation"],
        1e-6,
        &[
            ("mode1_hz", 0.01),
            ("mode2_hz", 0.01),
            ("sensor_stiffness_n_per_m", 0.03),
            ("contact_restitution", 0.15),
            ("sensor_zeta", 0.10),
        ],
    );
}

/// Sweep seed 22: separation (gap 0, restitution 0.221, sensor damping 0.0121), a 1.76 ms
/// delay and the beam's third mode, fitted on diagnose's estimation runs. Every measured
/// force loop ends off the sensor (the classifier's `contact_loss`): the replayed impacts
/// dephase, and over the whole records the grids' 80 µm gap, restitution 0.1 and the rig's
/// damping 0.02 cost less than the continuation's values (1.0·10⁵ against 2.6·10⁵), though
/// 4× more over the first second. Judged on the whole records alone, this fit kept the
/// damping at +65 % and the gap at 80 µm. (On all of the campaign's runs the same fit
/// keeps the continuation too but ends with the damping at +27 % and the restitution at
/// 0.089: `docs/diagnose.md`, section 21.)
#[test]
fn the_contact_is_judged_on_the_first_second_when_the_loop_does_not_settle() {
    let hidden = ["actuation_delay", "contact_separation", "unmodeled_mode"];
    let (data, truth, stock) = common::with_true_effects(22, &hidden);
    let est = estimation_runs(&data);
    check_contact_fit(
        22,
        &est,
        &truth,
        &stock,
        3e-6,
        &[
            ("mode1_hz", 0.01),
            ("mode2_hz", 0.01),
            ("mode3_hz", 0.01),
            ("sensor_stiffness_n_per_m", 0.03),
            ("actuation_delay_s", 0.10),
            ("contact_restitution", 0.20),
            ("sensor_zeta", 0.20),
        ],
    );
}

/// Diagnose sweep seed 50: separation (gap 35.6 µm, restitution 0.145, sensor damping
/// 0.0159), a 1.3 ms delay and the beam's third mode; no measured force loop settles. The
/// greedy search left the contact where its screening started (40 µm, 0.3 and the rig's
/// damping 0.02: +26 %), and over the whole records nothing moved it. `polish_contact`
/// re-estimates the three on the first impacts with every other value kept (here the
/// truth's): the damping within the identify issue's 20 % (−12 %; +1 % from diagnose's own
/// values), the gap within 3 µm, the restitution within 40 % (+36 %), each with an
/// interval (`docs/diagnose.md`, section 23).
#[test]
fn the_polish_finds_the_contact_on_the_first_impacts() {
    use flexarm_identify::diagnose::candidates;
    use flexarm_identify::fit::{polish_contact, POLISHED_CONTACT};
    use flexarm_simulate::{Effects, ModeSource, Rig};
    let hidden = ["actuation_delay", "contact_separation", "unmodeled_mode"];
    let (data, truth, _) = common::with_true_effects(50, &hidden);
    let est = estimation_runs(&data);
    let rig = Rig::paper();
    let base = ArmModel::from_rig(&rig, ModeSource::Table, None).unwrap();
    let effects = hidden.iter().fold(Effects::default(), |e, n| {
        candidates::with_effect(&base, &e, n)
    });
    let mut values = truth.params.clone();
    values.insert("contact_gap_m".into(), 4e-5);
    values.insert("contact_restitution".into(), 0.3);
    values.insert("sensor_zeta".into(), 0.02);
    let model = candidates::build(&base, &rig, &effects, &values).unwrap();
    let free: Vec<String> = [
        "mode1_hz",
        "mode2_hz",
        "mode3_hz",
        "sensor_stiffness_n_per_m",
        "actuation_delay_s",
    ]
    .iter()
    .chain(POLISHED_CONTACT.iter())
    .map(|s| s.to_string())
    .collect();
    // A fit result at these values (no iteration): what diagnose hands the polish.
    let at = fit_campaign(
        &model,
        &est,
        &FitSettings {
            free: Some(free),
            initial_estimates: false,
            staged_start: false,
            lm_iters: 0,
            reweight_passes: 0,
            static_scan: false,
            nelder_mead_iters: 0,
            ..FitSettings::default()
        },
    )
    .unwrap();
    let polished = polish_contact(&model, &at, &est, at.method)
        .unwrap()
        .expect("contact parameters are free and there are contact runs");
    let get = |n: &str| polished.params.get(n).unwrap();
    let t = |n: &str| truth.params[n];
    let mut failures = Vec::new();
    if (get("sensor_zeta") / t("sensor_zeta") - 1.0).abs() > 0.20 {
        failures.push(format!("sensor_zeta {}", get("sensor_zeta")));
    }
    if (get("contact_gap_m") - t("contact_gap_m")).abs() > 3e-6 {
        failures.push(format!("gap {}", get("contact_gap_m")));
    }
    if (get("contact_restitution") / t("contact_restitution") - 1.0).abs() > 0.40 {
        failures.push(format!("restitution {}", get("contact_restitution")));
    }
    for n in POLISHED_CONTACT {
        let e = polished.estimates.iter().find(|e| e.name == n).unwrap();
        if e.interval_95.is_none() {
            failures.push(format!("{n}: no interval"));
        }
    }
    // Every other value as it was.
    for n in ["mode1_hz", "mode3_hz", "actuation_delay_s"] {
        assert_eq!(get(n), at.params.get(n).unwrap(), "{n} moved");
    }
    assert!(
        failures.is_empty(),
        "{failures:?} (gap {})\n{:#?}",
        get("contact_gap_m"),
        polished.notes
    );
}
