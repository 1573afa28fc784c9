//! Speed of the identification building blocks on problem sizes of a flexarm campaign, and of
//! the whole fit (issue 5: a 5-run, 20 s campaign with 3 effects in under 2 s on one core).
//!
//! `cargo bench -p flexarm-identify --bench identify` (add `-- --quick` for a short run, or a
//! name filter such as `-- fit_campaign`). The whole-fit benches print, once, the simulations
//! per second and the share of the fit's time spent simulating; the `reference problem` bench
//! also exports its data to `target/reference_fit/` for `benches/reference_fit.py`
//! (scipy.optimize.least_squares on the same model written in numpy), which prints the ratio.
//!
//! Re-measured with the static-level hold (2026-12-24, on a machine about twice
//! as fast as the last): 1.25 s in release, 1.43 s in the dev profile, 2994 run simulations
//! (`README.md`, performance table); 0.99 s in release for the code before it. Before, on
//! the last machine, with the friction ridge search, the run order of `cost_below` and the
//! simulator's fixed-size event check: 1.95–2.37 s in release, 2.21–2.55 s in the dev
//! profile, 2570 run simulations.
//!
//! Measured (`cargo bench --profile dev -p flexarm-identify --bench identify -- fit/
//! --quick`, 2026-12-17; the dev profile optimises identify and simulate at opt-level 3;
//! one thread; idle 2-core machine whose timings vary by about ±15 %):
//! - whole fit, 5 runs / 20 s, 3 effects, default settings (staged start + LM, static-friction
//!   scan): 1.80 s (criterion [1.795, 1.798] s; 2.45 s on the same machine before the
//!   simulator's stepping was vectorised and inlined, with bit-identical traces; 1.58 s in
//!   release); 1934 run simulations, 1158 per second, 92 % of the time simulating. Issue 5's
//!   2 s is met.
//! - one simulation of that campaign: 4.19–4.38 ms (6.23 ms before).
//! - reference problem: flexarm 0.148 s (352 run simulations) against `reference_fit.py`
//!   (see the README's performance table for the last ratio).

#[path = "../tests/oe_common/mod.rs"]
mod oe_common;

use criterion::{criterion_group, criterion_main, Criterion};
use flexarm_identify::campaign::FitData;
use flexarm_identify::fit::{fit_campaign, FitSettings};
use flexarm_identify::lm::{levenberg_marquardt, LeastSquaresProblem, LmSettings};
use flexarm_identify::problem::{Method, OeProblem};
use flexarm_identify::rigid::{fit_rigid_joint, RigidConfig};
use flexarm_identify::rng::SplitMix64;
use flexarm_identify::spectral::{find_resonances_frf, frf_h1, PeakConfig, WelchConfig};
use flexarm_identify::stats::{autocorrelation_test, cross_correlation_test};
use flexarm_ingest::{Metadata, RunTable};
use flexarm_simulate::experiments::{run_experiment, Experiment, ExperimentKind};
use flexarm_simulate::hybrid::HybridOptions;
use flexarm_simulate::rng::Rng;
use flexarm_simulate::ArmModel;
use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// The effects of the whole-fit bench (issue 5: "3 effects").
const EFFECTS_3: &str = "joint_friction,modal_damping,actuation_delay";

/// Runs of `specs` simulated on `truth` (noise and quantisation as the truth says), through
/// ingest's `RunTable` as the command line reads them.
fn campaign_of(truth: &ArmModel, specs: Vec<Experiment>, seed: u64) -> FitData {
    let mut rng = Rng::new(seed ^ 0xbe7c);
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
        tables.push((
            path.clone(),
            RunTable::new(tr.t.clone(), cols, meta, &path).unwrap(),
        ));
    }
    FitData::from_tables(&tables).unwrap()
}

fn exp(kind: ExperimentKind, duration_s: f64, f: impl FnOnce(&mut Experiment)) -> Experiment {
    let mut e = Experiment::new(kind);
    e.duration_s = duration_s;
    f(&mut e);
    e
}

/// 5 runs, 20 s: free_random 6 s, torque_ramp 6 s, step 2 s, closed_loop 3 s × 2.
fn campaign_20s(truth: &ArmModel) -> FitData {
    let s = truth
        .effects
        .joint_friction
        .as_ref()
        .map_or(0.1, |f| f.static_nm);
    campaign_of(
        truth,
        vec![
            exp(ExperimentKind::FreeRandom, 6.0, |e| e.noise_std_nm = 0.2),
            exp(ExperimentKind::TorqueRamp, 6.0, |e| e.torque_nm = 1.9 * s),
            exp(ExperimentKind::Step, 2.0, |e| e.torque_nm = 0.8),
            exp(ExperimentKind::ClosedLoop, 3.0, |e| {
                (e.kf, e.kv, e.fd) = (0.03, 0.05, 1.0)
            }),
            exp(ExperimentKind::ClosedLoop, 3.0, |e| {
                (e.kf, e.kv, e.fd) = (0.02, 0.07, 1.6)
            }),
        ],
        5,
    )
}

/// The reference problem shared with `reference_fit.py`: the locked model with modal damping
/// (linear, so numpy can simulate it exactly), contact runs only (step 2 s, closed_loop 3 s × 3,
/// 11 s), the Eq. 9 loop replayed from the reference, five parameters free.
fn reference_campaign(truth: &ArmModel) -> FitData {
    campaign_of(
        truth,
        vec![
            exp(ExperimentKind::Step, 2.0, |e| e.torque_nm = 0.8),
            exp(ExperimentKind::ClosedLoop, 3.0, |e| {
                (e.kf, e.kv, e.fd) = (0.03, 0.05, 1.0)
            }),
            exp(ExperimentKind::ClosedLoop, 3.0, |e| {
                (e.kf, e.kv, e.fd) = (0.02, 0.07, 1.6)
            }),
            exp(ExperimentKind::ClosedLoop, 3.0, |e| {
                (e.kf, e.kv, e.fd) = (0.045, 0.04, 0.6)
            }),
        ],
        9,
    )
}

const REFERENCE_FREE: [&str; 5] = [
    "mode1_hz",
    "mode2_hz",
    "mode1_zeta",
    "mode2_zeta",
    "sensor_stiffness_n_per_m",
];

// `..default()` keeps this compiling when the fitter's settings grow.
#[allow(clippy::needless_update)]
fn reference_settings() -> FitSettings {
    FitSettings {
        free: Some(REFERENCE_FREE.iter().map(|s| s.to_string()).collect()),
        method: Method::ClosedLoop,
        nelder_mead_iters: 0,
        lm_iters: 40,
        initial_estimates: false,
        // The reference script fits the closed-loop cost alone.
        direct_intervals: false,
        ..FitSettings::default()
    }
}

/// Writes the reference problem for `reference_fit.py`: one CSV per run and `problem.json`
/// (model constants, start values, noise weights, run metadata, and the Rust result).
fn export_reference(
    dir: &Path,
    start: &ArmModel,
    data: &FitData,
    fit: &flexarm_identify::fit::FitResult,
) {
    std::fs::create_dir_all(dir).unwrap();
    let free: Vec<String> = REFERENCE_FREE.iter().map(|s| s.to_string()).collect();
    let problem = OeProblem::new(
        start,
        &start.params(),
        &free,
        &data.runs,
        Method::ClosedLoop,
    )
    .unwrap();
    let mut runs = Vec::new();
    for (k, r) in data.runs.iter().enumerate() {
        let file = format!("{}.csv", r.run_id);
        let mut csv = String::from("t,tau_cmd,theta,force\n");
        let (th, f) = (r.theta.as_ref().unwrap(), r.force.as_ref().unwrap());
        for i in 0..r.len() {
            csv.push_str(&format!(
                "{},{:e},{:e},{:e}\n",
                i as f64 * r.sample_period_s,
                r.tau_cmd[i],
                th[i],
                f[i]
            ));
        }
        std::fs::write(dir.join(&file), csv).unwrap();
        let sig = |s: &str| {
            problem
                .blocks()
                .iter()
                .find(|b| b.run == k && b.signal.as_str() == s)
                .map(|b| b.sigma)
        };
        let num = |key: &str| r.meta(key).and_then(|v| v.parse::<f64>().ok());
        runs.push(serde_json::json!({
            "file": file,
            "closed_loop": r.closed_loop(),
            "kf": num("kf"), "kv": num("kv"), "f_d": num("f_d"),
            "sigma_theta": sig("theta"), "sigma_force": sig("force"),
        }));
    }
    let p = start.params();
    let sensor = start.sensor.as_ref().unwrap();
    let json = serde_json::json!({
        "about": "flexarm reference problem: locked model (Eq. 6-8) with modal damping, Eq. 9 replayed",
        "sample_period_s": start.sample_period_s,
        "length_m": start.length_m,
        "hub_inertia_kg_m2": start.hub_inertia_kg_m2,
        "sensor_mass_kg": sensor.mass_kg,
        "modal": {"a": start.modal.a, "e": start.modal.e, "c": start.modal.c, "y_tip": start.modal.y_tip},
        "free": REFERENCE_FREE,
        "start": REFERENCE_FREE.iter().map(|n| (n.to_string(), p.get(n).unwrap())).collect::<std::collections::BTreeMap<_, _>>(),
        "runs": runs,
        "rust": {
            "params": REFERENCE_FREE.iter().map(|n| (n.to_string(), fit.params.get(n).unwrap())).collect::<std::collections::BTreeMap<_, _>>(),
            "cost": fit.cost[2],
            "elapsed_s": fit.elapsed_s,
            "run_simulations": fit.simulations,
            "simulate_s": fit.simulate_s,
            "lm_iterations": fit.lm_iterations,
            "status": fit.status,
        },
    });
    std::fs::write(
        dir.join("problem.json"),
        serde_json::to_string_pretty(&json).unwrap(),
    )
    .unwrap();
}

fn report_fit(what: &str, fit: &flexarm_identify::fit::FitResult, samples: usize, runs: usize) {
    eprintln!(
        "{what}: status {:?}, {samples} samples in {runs} runs, {} LM iterations, {} run simulations \
         ({:.1} campaign equivalents) in {:.3} s ({:.0} run simulations/s), {:.0} % of the fit's \
         {:.3} s simulating (one thread)",
        fit.status,
        fit.lm_iterations,
        fit.simulations,
        fit.simulations as f64 / runs.max(1) as f64,
        fit.simulate_s,
        fit.simulations as f64 / fit.simulate_s.max(1e-12),
        100.0 * fit.simulate_s / fit.elapsed_s.max(1e-12),
        fit.elapsed_s
    );
}

fn bench_fit(c: &mut Criterion) {
    let mut g = c.benchmark_group("fit");
    g.sample_size(10).measurement_time(Duration::from_secs(20));
    // Whole fit, issue 5's size: 5 runs, 20 s, 3 effects, default settings.
    let truth = oe_common::nominal(&oe_common::rig_of_seed(4), EFFECTS_3);
    let data = campaign_20s(&truth);
    let samples: usize = data.runs.iter().map(|r| r.len()).sum();
    let nominal = oe_common::nominal(&flexarm_simulate::Rig::paper(), EFFECTS_3);
    let settings = FitSettings::default();
    let once = fit_campaign(&nominal, &data, &settings).unwrap();
    report_fit(
        "fit_campaign, 5 runs / 20 s, joint_friction+modal_damping+actuation_delay",
        &once,
        samples,
        data.runs.len(),
    );
    for n in once.notes.iter().filter(|n| {
        n.starts_with("profile")
            || n.starts_with("direct intervals")
            || n.starts_with("friction_static_nm")
            || n.starts_with("regrid")
    }) {
        eprintln!("    {n}");
    }
    g.bench_function(
        "fit_campaign, 5 runs / 20 s, 3 effects, default settings (staged start + LM)",
        |b| b.iter(|| fit_campaign(black_box(&nominal), &data, &settings).unwrap()),
    );
    // The same without the direct-replay refinement of the intervals
    // (`FitSettings::direct_intervals`): what that refinement costs.
    let closed_only = FitSettings {
        direct_intervals: false,
        ..settings.clone()
    };
    g.bench_function(
        "fit_campaign, 5 runs / 20 s, 3 effects, closed-loop intervals alone",
        |b| b.iter(|| fit_campaign(black_box(&nominal), &data, &closed_only).unwrap()),
    );
    // The same without the breakaway-level search (`FitSettings::breakaway_search`).
    let no_search = FitSettings {
        breakaway_search: false,
        ..settings.clone()
    };
    g.bench_function(
        "fit_campaign, 5 runs / 20 s, 3 effects, without the breakaway-level search",
        |b| b.iter(|| fit_campaign(black_box(&nominal), &data, &no_search).unwrap()),
    );
    // One simulation of the campaign (all five runs) at the nominal parameters.
    let free = flexarm_identify::fit::default_free(&nominal.params());
    let problem = OeProblem::new(
        &nominal,
        &nominal.params(),
        &free,
        &data.runs,
        Method::ClosedLoop,
    )
    .unwrap();
    let p0 = nominal.params();
    g.bench_function("simulate the 20 s campaign once (hybrid, 3 effects)", |b| {
        b.iter(|| black_box(problem.residuals_at(black_box(&p0))))
    });
    // The reference problem of reference_fit.py.
    let rtruth = oe_common::nominal(&oe_common::rig_of_seed(9), "modal_damping");
    let rdata = reference_campaign(&rtruth);
    let rsamples: usize = rdata.runs.iter().map(|r| r.len()).sum();
    let rstart = oe_common::nominal(&flexarm_simulate::Rig::paper(), "modal_damping");
    let rfit = fit_campaign(&rstart, &rdata, &reference_settings()).unwrap();
    report_fit(
        "reference problem (locked + modal damping, 4 runs / 11 s, 5 free)",
        &rfit,
        rsamples,
        rdata.runs.len(),
    );
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/reference_fit");
    export_reference(&dir, &rstart, &rdata, &rfit);
    eprintln!(
        "reference problem exported to {} (run benches/reference_fit.py on it)",
        dir.display()
    );
    g.bench_function("reference problem: fit_campaign, LM 40, 5 free", |b| {
        b.iter(|| fit_campaign(black_box(&rstart), &rdata, &reference_settings()).unwrap())
    });
    g.finish();
}

/// 20 s at 1 kHz of white noise through a lightly damped resonance.
fn resonant_record() -> (Vec<f64>, Vec<f64>) {
    let (rho, theta) = (0.995_f64, std::f64::consts::PI / 20.0);
    let mut rng = SplitMix64::new(1);
    let u = rng.normal_vec(20_000, 1.0);
    let mut y = vec![0.0; u.len()];
    for n in 2..u.len() {
        y[n] = 2.0 * rho * theta.cos() * y[n - 1] - rho * rho * y[n - 2] + u[n - 1];
    }
    (u, y)
}

struct Decay {
    t: Vec<f64>,
    y: Vec<f64>,
}

impl LeastSquaresProblem for Decay {
    fn residuals(&self, p: &[f64]) -> Vec<f64> {
        self.t
            .iter()
            .zip(&self.y)
            .map(|(&t, y)| p[0] * (-t / p[1].exp()).exp() + p[2] - y)
            .collect()
    }
}

fn bench(c: &mut Criterion) {
    let (u, y) = resonant_record();
    let cfg = WelchConfig::new(2048).unwrap();
    c.bench_function(
        "frf_h1 + resonances, 20 s at 1 kHz, 2048-sample segments",
        |b| {
            b.iter(|| {
                let frf = frf_h1(black_box(&u), black_box(&y), 1000.0, &cfg).unwrap();
                black_box(find_resonances_frf(&frf, &PeakConfig::default()))
            })
        },
    );

    let mut rng = SplitMix64::new(2);
    let t: Vec<f64> = (0..2000).map(|i| i as f64 * 1e-3).collect();
    let yd: Vec<f64> = t
        .iter()
        .map(|&t| 2.0 * (-t / 0.3f64).exp() + 0.1 + 1e-3 * rng.normal())
        .collect();
    let prob = Decay { t, y: yd };
    c.bench_function(
        "levenberg_marquardt, 3 params, 2000 residuals, FD Jacobian",
        |b| {
            b.iter(|| {
                levenberg_marquardt(&prob, vec![1.0, (0.6f64).ln(), 0.0], &LmSettings::default())
                    .unwrap()
            })
        },
    );

    // Rigid joint: 20 s of a smooth motion with friction, torque from inverse dynamics.
    let dt = 1e-3;
    let theta: Vec<f64> = (0..20_000)
        .map(|k| {
            let t = k as f64 * dt;
            0.5 * (std::f64::consts::TAU * 0.5 * t).sin()
                + 0.2 * (std::f64::consts::TAU * 1.3 * t).sin()
        })
        .collect();
    let tau: Vec<f64> = (0..20_000)
        .map(|k| {
            let t = k as f64 * dt;
            let w1 = std::f64::consts::TAU * 0.5;
            let w2 = std::f64::consts::TAU * 1.3;
            let v = 0.5 * w1 * (w1 * t).cos() + 0.2 * w2 * (w2 * t).cos();
            let a = -0.5 * w1 * w1 * (w1 * t).sin() - 0.2 * w2 * w2 * (w2 * t).sin();
            0.01 * a + 0.05 * v + 0.2 * v.signum() + 0.02
        })
        .collect();
    let rcfg = RigidConfig::new(dt).unwrap();
    c.bench_function("fit_rigid_joint, 20 s at 1 kHz", |b| {
        b.iter(|| fit_rigid_joint(black_box(&theta), black_box(&tau), &rcfg).unwrap())
    });

    let e = SplitMix64::new(3).normal_vec(20_000, 1.0);
    c.bench_function(
        "whiteness + cross-correlation tests, 20k samples, 25 lags",
        |b| {
            b.iter(|| {
                black_box(autocorrelation_test(&e, 25).unwrap());
                black_box(cross_correlation_test(&u, &e, 25).unwrap())
            })
        },
    );
}

criterion_group!(benches, bench, bench_fit);
criterion_main!(benches);
