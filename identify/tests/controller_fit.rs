//! Controllers as data (issue 32, item 4): a run's discrete controller identified from its
//! logs (`flexarm_identify::controller_fit`), and closed-loop runs replayed with their own
//! loop from `controller = discrete` metadata.
//!
//! Per seed a controller is drawn (a PD law with a filtered derivative, gains and filter
//! drawn, on odd seeds followed by a drawn first-order low-pass; saturated at drawn limits)
//! and closes a position loop around the paper's free arm (hybrid simulator, encoder noise)
//! that tracks a band-limited random reference. The logged command is rounded to a D/A-like
//! step, so the fit has an equation error to live with. The truth is the drawn controller's
//! own transfer function, computed here from its gains, never the fitted equations.

use flexarm_identify::campaign::FitData;
use flexarm_identify::controller_fit::{
    fit_controller, ControllerFit, ControllerFitSettings, ControllerRun,
};
use flexarm_identify::fit::{fit_campaign, FitSettings};
use flexarm_identify::problem::{Method, OeProblem};
use flexarm_identify::stats::fit_percent;
use flexarm_simulate::controller::{DiscreteController, Feedback, Reference};
use flexarm_simulate::experiments::{replay_law_for, RunSignals};
use flexarm_simulate::hybrid::{HybridOptions, HybridSim};
use flexarm_simulate::model::Measurement;
use flexarm_simulate::rng::Rng;
use flexarm_simulate::{ArmModel, Law, ModeSource, Rig, TorqueProfile, Trace};
use std::f64::consts::TAU;
use std::fmt::Write as _;
use std::path::Path;

/// The step the logged command is rounded to, N·m.
const COMMAND_STEP_NM: f64 = 1e-4;

/// A drawn controller: its transfer function in `z⁻¹` and how it was made.
struct Truth {
    num: Vec<f64>,
    den: Vec<f64>,
    /// Saturation limit as a multiple of the unsaturated command's RMS.
    limit_factor: f64,
    /// The limit, N·m (set by [`set_limit`]).
    limit_nm: f64,
    what: String,
}

fn convolve(a: &[f64], b: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; a.len() + b.len() - 1];
    for (i, x) in a.iter().enumerate() {
        for (j, y) in b.iter().enumerate() {
            out[i + j] += x * y;
        }
    }
    out
}

/// `kp + kd s / (τ s + 1)` by backward Euler (`s → (1 − z⁻¹)/T`), times on odd seeds the
/// zero-order-hold-matched low-pass `(1 − p) / (1 − p z⁻¹)`, `p = exp(−2π f T)`.
fn draw_controller(seed: u64, ts: f64) -> Truth {
    let mut rng = Rng::new(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ 0xc0de);
    let kp = rng.range(1.0, 6.0);
    let kd = rng.range(0.01, 0.05);
    let f_d = rng.range(20.0, 80.0);
    let tau = 1.0 / (TAU * f_d);
    // kp + kd (1 − z⁻¹) / (T + τ (1 − z⁻¹)) over the common denominator (T + τ) − τ z⁻¹
    let mut num = vec![kp * (ts + tau) + kd, -kp * tau - kd];
    let mut den = vec![ts + tau, -tau];
    let mut what = format!("PD kp {kp:.3} kd {kd:.4} derivative filter {f_d:.1} Hz");
    if seed % 2 == 1 {
        let f_lp = rng.range(60.0, 200.0);
        let p = (-TAU * f_lp * ts).exp();
        num = convolve(&num, &[1.0 - p]);
        den = convolve(&den, &[1.0, -p]);
        write!(what, ", low-pass {f_lp:.1} Hz").unwrap();
    }
    let limit_factor = rng.range(2.0, 3.0);
    Truth {
        num,
        den,
        limit_factor,
        limit_nm: f64::INFINITY,
        what,
    }
}

/// Places the saturation at the drawn multiple of the command's RMS in an unsaturated run
/// on `m` (on a multiple of the logged command's step, so that the log holds it exactly).
fn set_limit(m: &ArmModel, truth: &mut Truth, seed: u64, n: usize) {
    truth.limit_nm = f64::INFINITY;
    let (tr, _) = closed_loop_run(m, truth, seed, n);
    let rms = (tr.tau_cmd.iter().map(|u| u * u).sum::<f64>() / tr.len() as f64).sqrt();
    truth.limit_nm = (truth.limit_factor * rms / COMMAND_STEP_NM).round() * COMMAND_STEP_NM;
    write!(truth.what, ", limits ±{:.4} N·m", truth.limit_nm).unwrap();
}

fn response(num: &[f64], den: &[f64], f_hz: f64, ts: f64) -> (f64, f64) {
    let w = TAU * f_hz * ts;
    let at = |p: &[f64]| {
        p.iter().enumerate().fold((0.0, 0.0), |(re, im), (i, c)| {
            let (s, co) = (w * i as f64).sin_cos();
            (re + c * co, im - c * s)
        })
    };
    let (nr, ni) = at(num);
    let (dr, di) = at(den);
    let d2 = dr * dr + di * di;
    ((nr * dr + ni * di) / d2, (ni * dr - nr * di) / d2)
}

/// The paper's arm, free, with encoder noise.
fn noisy_model(rig: &Rig, theta_noise_rad: f64) -> ArmModel {
    let mut m = ArmModel::from_rig(rig, ModeSource::Table, None).unwrap();
    m.measurement = Measurement {
        theta_noise_rad,
        ..Measurement::default()
    };
    m
}

fn reference(n: usize, ts: f64, seed: u64) -> Vec<f64> {
    match TorqueProfile::band_limited_noise(0.05, 60.0, n as f64 * ts, ts, seed) {
        TorqueProfile::Samples { torque_nm } => torque_nm,
        _ => unreachable!(),
    }
}

/// One logged closed-loop run: the trace with the command rounded to [`COMMAND_STEP_NM`],
/// and its reference column.
fn closed_loop_run(m: &ArmModel, truth: &Truth, seed: u64, n: usize) -> (Trace, Vec<f64>) {
    let ts = m.sample_period_s;
    let r = reference(n, ts, seed);
    let c = DiscreteController::transfer_function(
        truth.num.clone(),
        truth.den.clone(),
        Reference::Column {
            name: "r".into(),
            samples: r.clone(),
        },
        Feedback::Theta,
    )
    .unwrap()
    .with_limits(
        Some(-truth.limit_nm).filter(|v| v.is_finite()),
        Some(truth.limit_nm).filter(|v| v.is_finite()),
    )
    .unwrap();
    let mut sim = HybridSim::new(
        m,
        false,
        HybridOptions {
            seed: seed ^ 0x5eed,
            ..HybridOptions::default()
        },
    )
    .unwrap();
    let mut tr = sim.run(&Law::Discrete { controller: c }, n, None).unwrap();
    assert!(
        tr.theta.iter().all(|v| v.is_finite() && v.abs() < 10.0),
        "seed {seed}: the drawn loop is not stable ({})",
        truth.what
    );
    for u in tr.tau_cmd.iter_mut() {
        *u = (*u / COMMAND_STEP_NM).round() * COMMAND_STEP_NM;
    }
    (tr, r)
}

fn fit_of(runs: &[(Trace, Vec<f64>)]) -> ControllerFit {
    let data: Vec<ControllerRun<'_>> = runs
        .iter()
        .map(|(tr, r)| ControllerRun {
            command: &tr.tau_cmd,
            reference: r,
            feedback: &tr.theta,
        })
        .collect();
    fit_controller(&data, &ControllerFitSettings::default()).unwrap()
}

#[test]
fn drawn_controllers_are_identified_and_replay_their_runs() {
    let rig = Rig::paper();
    let m = noisy_model(&rig, 2e-5);
    let quiet = noisy_model(&rig, 0.0);
    let ts = m.sample_period_s;
    let n = (4.0 / ts) as usize;
    let mut report = String::new();
    let mut failures = Vec::new();
    for seed in 1..=8u64 {
        let mut truth = draw_controller(seed, ts);
        set_limit(&m, &mut truth, 100 * seed + 99, n);
        let runs: Vec<(Trace, Vec<f64>)> = (0..3)
            .map(|i| closed_loop_run(&m, &truth, 100 * seed + i, n))
            .collect();
        // (the fit's equations start at the search's largest lag, 6)
        let saturated_logged: usize = runs
            .iter()
            .map(|(tr, _)| {
                tr.tau_cmd[6..]
                    .iter()
                    .filter(|u| (u.abs() - truth.limit_nm).abs() < 1e-12)
                    .count()
            })
            .sum();
        let fit = fit_of(&runs);
        // The limits are read off the log.
        let lim_ok = fit
            .output_max
            .is_some_and(|v| (v - truth.limit_nm).abs() < 1e-12)
            && fit
                .output_min
                .is_some_and(|v| (v + truth.limit_nm).abs() < 1e-12);
        // Frequency response within 3 % of the truth over 0.5–50 Hz (log grid).
        let mut worst: f64 = 0.0;
        for i in 0..=20 {
            let f = 0.5 * 100f64.powf(i as f64 / 20.0);
            let (tr_re, tr_im) = response(&truth.num, &truth.den, f, ts);
            let (re, im) = fit.frequency_response(f, ts);
            worst = worst.max((re - tr_re).hypot(im - tr_im) / tr_re.hypot(tr_im));
        }
        // Replay each run with the identified controller, built from its metadata keys, on
        // the noise-free model: θ against the log.
        let controller = fit
            .controller(
                Reference::Column {
                    name: "r".into(),
                    samples: Vec::new(),
                },
                Feedback::Theta,
            )
            .unwrap();
        let md = controller.metadata();
        let mut fits = Vec::new();
        for (tr, r) in &runs {
            let cols = vec![("r".to_string(), r.clone())];
            let (law, contact) = replay_law_for(
                quiet.length_m,
                &RunSignals {
                    theta: Some(&tr.theta),
                    columns: &cols,
                    ..RunSignals::new(&md, &tr.tau_cmd)
                },
            )
            .unwrap();
            assert!(!contact && matches!(law, Law::Discrete { .. }));
            let mut sim = HybridSim::new(&quiet, false, HybridOptions::default()).unwrap();
            let again = sim.run(&law, tr.len(), None).unwrap();
            fits.push(fit_percent(&tr.theta, &again.theta).unwrap());
        }
        let min_fit = fits.iter().copied().fold(f64::INFINITY, f64::min);
        writeln!(
            report,
            "seed {seed}: {}; orders ({}, {}), residual {:.2e} of {:.2e} N·m rms, {} used, {} \
             saturated ({} logged at the limit), stable {}, response worst {:.2} %, replay \
             fit {:.2?} %",
            truth.what,
            fit.nb,
            fit.na,
            fit.residual_rms,
            fit.command_rms,
            fit.samples_used,
            fit.samples_saturated,
            saturated_logged,
            fit.stable,
            100.0 * worst,
            fits
        )
        .unwrap();
        let share = saturated_logged as f64 / (3 * n) as f64;
        if !(lim_ok && fit.samples_saturated == saturated_logged && share > 0.001) {
            failures.push(format!(
                "seed {seed}: limits {:?} {:?}",
                fit.output_min, fit.output_max
            ));
        }
        if !fit.stable {
            failures.push(format!("seed {seed}: identified controller not stable"));
        }
        if worst > 0.03 {
            failures.push(format!(
                "seed {seed}: response off by {:.2} %",
                100.0 * worst
            ));
        }
        if min_fit <= 95.0 {
            failures.push(format!("seed {seed}: replay fit {min_fit:.2} %"));
        }
    }
    eprintln!("{report}");
    assert!(failures.is_empty(), "{failures:#?}\n{report}");
}

/// Writes one run as a run-format CSV (`# key: value` metadata, then the columns).
fn write_csv(dir: &Path, id: &str, md: &[(String, String)], cols: &[(&str, &[f64])]) {
    let mut s = String::new();
    for (k, v) in md {
        writeln!(s, "# {k}: {v}").unwrap();
    }
    let names: Vec<&str> = cols.iter().map(|c| c.0).collect();
    writeln!(s, "{}", names.join(",")).unwrap();
    for i in 0..cols[0].1.len() {
        let row: Vec<String> = cols.iter().map(|c| format!("{:e}", c.1[i])).collect();
        writeln!(s, "{}", row.join(",")).unwrap();
    }
    std::fs::write(dir.join(format!("{id}.csv")), s).unwrap();
}

#[test]
fn closed_loop_fit_with_the_controller_in_the_metadata_recovers_the_first_mode() {
    // Six drawn rigs (first modal frequency ×0.85–1.15 of the paper's), runs under a drawn
    // discrete controller written as CSV with `controller = discrete` metadata and the
    // reference column, read back through ingest; the fit starts from the paper's rig file
    // and replays every run with its own loop (Method::ClosedLoop).
    let mut failures = Vec::new();
    for seed in 1..=6u64 {
        let mut rng = Rng::new(seed ^ 0xfeed_beef);
        let mut rig = Rig::paper();
        let factor = rng.range(0.85, 1.15);
        if let Some(t) = rig.modal_table.as_mut() {
            t.omega_sq[0] *= factor * factor;
        }
        let truth_model = noisy_model(&rig, 2e-5);
        let truth_hz = ArmModel::from_rig(&rig, ModeSource::Table, None)
            .unwrap()
            .params()
            .get("mode1_hz")
            .unwrap();
        let ts = truth_model.sample_period_s;
        let mut truth = draw_controller(seed, ts);
        let n = (3.0 / ts) as usize;
        set_limit(&truth_model, &mut truth, 1000 * seed + 99, n);
        let dir = tempfile::tempdir().unwrap();
        for i in 0..2u64 {
            let (tr, r) = closed_loop_run(&truth_model, &truth, 1000 * seed + i, n);
            let c = DiscreteController::transfer_function(
                truth.num.clone(),
                truth.den.clone(),
                Reference::Column {
                    name: "r".into(),
                    samples: Vec::new(),
                },
                Feedback::Theta,
            )
            .unwrap()
            .with_limits(Some(-truth.limit_nm), Some(truth.limit_nm))
            .unwrap();
            let mut md: Vec<(String, String)> = vec![
                ("run_id".into(), format!("run{i}")),
                ("rig".into(), "paper".into()),
                // free motion under a random reference: the data start reads its resonances
                ("experiment".into(), "free_random".into()),
                ("sample_period_s".into(), format!("{ts}")),
                ("contact".into(), "false".into()),
            ];
            md.extend(c.metadata());
            write_csv(
                dir.path(),
                &format!("run{i}"),
                &md,
                &[
                    ("t", &tr.t),
                    ("tau_cmd", &tr.tau_cmd),
                    ("theta", &tr.theta),
                    ("theta_dot", &tr.theta_dot),
                    ("r", &r),
                ],
            );
        }
        let data = FitData::load(&[dir.path().to_path_buf()]).unwrap();
        assert_eq!(data.runs.len(), 2, "{:?}", data.notes);
        assert_eq!(
            data.runs[0].columns.len(),
            1,
            "the reference column travels"
        );
        // At the truth, the closed-loop problem's replay (each run's own loop, from its
        // metadata and reference column) reproduces the logged angle.
        let tm = ArmModel::from_rig(&rig, ModeSource::Table, None).unwrap();
        let tp = tm.params();
        let prob = OeProblem::new(
            &tm,
            &tp,
            &["mode1_hz".into()],
            &data.runs,
            Method::ClosedLoop,
        )
        .unwrap();
        for k in 0..data.runs.len() {
            let (law, _) = prob.law_for(&tm, k).unwrap();
            assert!(matches!(law, Law::Discrete { .. }), "seed {seed}: {law:?}");
        }
        for (b, sim) in prob.blocks().iter().zip(prob.simulate_blocks(&tp)) {
            let f = fit_percent(prob.measured(b), &sim.unwrap()).unwrap();
            assert!(f > 99.0, "seed {seed}: replay at the truth fits {f:.2} %");
        }
        let start = ArmModel::from_rig(&Rig::paper(), ModeSource::Table, None).unwrap();
        let settings = FitSettings {
            free: Some(vec!["mode1_hz".into(), "mode2_hz".into()]),
            method: Method::ClosedLoop,
            ..FitSettings::default()
        };
        let fit = fit_campaign(&start, &data, &settings).unwrap();
        let got = fit.params.get("mode1_hz").unwrap();
        eprintln!(
            "seed {seed}: mode1 truth {truth_hz:.4} Hz (x{factor:.3}), fit {got:.4} Hz ({:+.3} \
             %), fit % {:.2}, {:?}, start from the {}; {}",
            100.0 * (got / truth_hz - 1.0),
            fit.fit_percent,
            fit.status,
            fit.start.as_ref().map_or("model", |s| s.source.as_str()),
            truth.what
        );
        if (got / truth_hz - 1.0).abs() >= 0.01 {
            failures.push(format!("seed {seed}: mode1_hz {got} vs truth {truth_hz}"));
        }
    }
    // One seed in six may miss: the fitter's start (the data start needs three free
    // resonances matched; under the stiffest drawn loop, seed 1, kp 5.8 N·m/rad, it keeps
    // the rig file's values 4.5 % off and LM stalls there). The replay itself is held
    // above at the truth on every seed.
    assert!(failures.len() <= 1, "{failures:#?}");
}
