//! Critical gain of the fitted model against the truth, over synthetic campaigns (issue 7).
//!
//! `cargo run --example stability_sweep -- [--seeds 20] [--first 1] [--effects E1,E2,..]
//!  [--kv 0.05] [--fd 1.0]`
//!
//! Per seed: a campaign of the paper rig with hidden effects drawn from the seed
//! (`flexarm_datasets::generate`, default `contact_separation,joint_friction,modal_damping`),
//! then two fits with `flexarm_identify::fit::fit_campaign` (default settings):
//! - **final**: the model with the true effect set (magnitudes fitted; this stands in for
//!   the `diagnose` command, which names the effects itself),
//! - **baseline**: the paper's locked-contact model (no effects).
//!
//! Each model, and the truth (the campaign's own model), is replayed by cli.md's `fitted`
//! test (`stability::replay_search`: 5 s of Eq. 9 from light contact, scan K_f 0..1 in steps
//! of 0.005, transitions bisected to 1e-3, noise off, A/D quantisation on for all three).
//! Printed: one line per seed (critical K_f of truth, final, baseline, relative errors, fit %,
//! monotone flags, agreement of observed and predicted classes of the campaign's closed-loop
//! runs) and a summary (share of seeds with the final model within 10 %, median errors).
//! The truth is read only to score.

use flexarm_datasets::{generate, CampaignSpec, MemoryWriter};
use flexarm_identify::campaign::FitData;
use flexarm_identify::fit::{fit_campaign, FitSettings};
use flexarm_ingest::{Metadata, RunTable};
use flexarm_simulate::stability::{replay_search, CriticalSearch, KfGrid, ReplaySpec, Replayer};
use flexarm_simulate::{ArmModel, Effects, ModeSource, Rig};
use std::path::PathBuf;

fn arg<T: std::str::FromStr>(args: &[String], key: &str, default: T) -> T {
    args.iter()
        .position(|a| a == key)
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn tables(w: &MemoryWriter) -> Vec<(PathBuf, RunTable)> {
    w.runs
        .iter()
        .map(|r| {
            let n = r.signals.first().map(|s| s.1.len()).unwrap_or(0);
            let t: Vec<f64> = (0..n).map(|k| k as f64 * r.sample_period_s).collect();
            let meta: Metadata = r.metadata.iter().cloned().collect();
            let path = PathBuf::from(format!("memory:{}", r.run_id));
            let table = RunTable::new(t, r.signals.clone(), meta, &path).expect("run table");
            (path, table)
        })
        .collect()
}

fn crit(s: &CriticalSearch) -> String {
    match s.critical_kf {
        Some(k) => format!("{k:.4}"),
        None => "none".into(),
    }
}

/// Onset of the unstable interval that reaches the end of the grid (the gain above which
/// nothing is stable again), when there is one.
fn upper(s: &CriticalSearch) -> Option<f64> {
    s.unstable_intervals
        .last()
        .filter(|iv| iv[1] >= s.grid.kf_max)
        .map(|iv| iv[0])
}

fn rel(a: &CriticalSearch, truth: &CriticalSearch) -> Option<f64> {
    match (a.critical_kf, truth.critical_kf) {
        (Some(a), Some(t)) if t > 0.0 => Some(a / t - 1.0),
        _ => None,
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let seeds: u64 = arg(&args, "--seeds", 20);
    let first: u64 = arg(&args, "--first", 1);
    let effects: String = arg(
        &args,
        "--effects",
        "contact_separation,joint_friction,modal_damping".to_string(),
    );
    let spec_replay = ReplaySpec::new(arg(&args, "--kv", 0.05), arg(&args, "--fd", 1.0));
    let grid = KfGrid::default();
    let rig = Rig::paper();
    let base = ArmModel::from_rig(&rig, ModeSource::Table, None).expect("paper model");
    let nominal = base
        .with_effects(
            &rig,
            Effects::parse(
                &effects,
                base.n_modes(),
                base.rig_filter_hz,
                base.rig_torque_limit_nm,
            )
            .expect("effects"),
        )
        .expect("nominal");
    println!(
        "effects {effects}; replay K_v = {}, f_d = {} N, K_f grid 0..{} step {} (bisection {})",
        spec_replay.kv, spec_replay.fd, grid.kf_max, grid.step, grid.tol
    );
    println!(
        "{:>4} {:>8} {:>8} {:>8} {:>9} {:>8} {:>9} {:>7} {:>7} {:>6} {:>6} {:>7} {:>7}",
        "seed",
        "truth",
        "final",
        "err%",
        "baseline",
        "err%",
        "monotone",
        "fit_fin",
        "fit_bas",
        "fit_s",
        "gap_um",
        "agree_f",
        "agree_b"
    );
    println!(
        "     (critical K_f = smallest K_f >= 0 not stable, cli.md; `upper` = onset of the \
         unstable interval reaching K_f = {})",
        grid.kf_max
    );
    let (mut within, mut counted) = (0usize, 0usize);
    let (mut within_upper, mut counted_upper) = (0usize, 0usize);
    let (mut agree_final, mut agree_base, mut compared) = (0usize, 0usize, 0usize);
    let (mut err_final, mut err_base, mut err_base_upper) = (Vec::new(), Vec::new(), Vec::new());
    for seed in first..first + seeds {
        let spec = CampaignSpec::new(rig.clone(), Some(effects.clone()), seed);
        let mut w = MemoryWriter::default();
        let camp = match generate(&spec, &mut w) {
            Ok(c) => c,
            Err(e) => {
                println!("{seed:>4} campaign error: {e}");
                continue;
            }
        };
        let data = FitData::from_tables(&tables(&w)).expect("fit data");
        let t0 = std::time::Instant::now();
        let settings = FitSettings::default();
        let fits = (
            fit_campaign(&nominal, &data, &settings),
            fit_campaign(&base, &data, &settings),
        );
        let (fin, bas) = match fits {
            (Ok(f), Ok(b)) => (f, b),
            (f, b) => {
                println!(
                    "{seed:>4} fit error: final {:?} baseline {:?}",
                    f.err().map(|e| e.to_string()),
                    b.err().map(|e| e.to_string())
                );
                continue;
            }
        };
        let fit_s = t0.elapsed().as_secs_f64();
        // Truth: the campaign's own model. The replays switch the noise off and quantise like
        // the rig's A/D and D/A (the chain is the rig's, not a fitted quantity).
        let mut truth = base
            .with_effects(&rig, camp.truth.effects.clone())
            .expect("truth model");
        truth.measurement = camp.truth.measurement.clone();
        let mut final_model = nominal.with_params(&fin.params).expect("final model");
        let mut base_model = base.with_params(&bas.params).expect("baseline model");
        final_model.measurement = truth.measurement.clone();
        base_model.measurement = truth.measurement.clone();
        // Observed class of each closed-loop run of the campaign against each model's replay.
        let agreement = |m: &ArmModel| {
            let r = Replayer::new(m);
            let (mut agree, mut total) = (0, 0);
            for run in data.runs.iter().filter(|r| r.closed_loop()) {
                let Some(force) = &run.force else { continue };
                if let Some(op) = r
                    .observed_vs_predicted(&run.metadata, &run.tau_cmd, force)
                    .expect("replay of a logged run")
                {
                    total += 1;
                    agree += op.agree() as usize;
                }
            }
            (agree, total)
        };
        let (af, ab) = (agreement(&final_model), agreement(&base_model));
        agree_final += af.0;
        agree_base += ab.0;
        compared += af.1;
        let st = replay_search(&truth, &spec_replay, &grid).expect("truth replay");
        let sf = replay_search(&final_model, &spec_replay, &grid).expect("final replay");
        let sb = replay_search(&base_model, &spec_replay, &grid).expect("baseline replay");
        let (ef, eb) = (rel(&sf, &st), rel(&sb, &st));
        let d = base_model
            .discretize(
                flexarm_simulate::Configuration::Locked,
                base_model.sample_period_s,
            )
            .expect("discrete baseline");
        let base_poles = flexarm_simulate::stability::critical_kf(&d, spec_replay.kv, 10.0, 1e-6);
        if let Some(e) = ef {
            counted += 1;
            within += (e.abs() <= 0.1) as usize;
            err_final.push(e.abs());
        }
        if let Some(e) = eb {
            err_base.push(e.abs());
        }
        let eu = match (upper(&sb), upper(&st)) {
            (Some(b), Some(t)) => Some(b / t - 1.0),
            _ => None,
        };
        if let Some(e) = eu {
            err_base_upper.push(e.abs());
        }
        if let (Some(f), Some(t)) = (upper(&sf), upper(&st)) {
            counted_upper += 1;
            within_upper += ((f / t - 1.0).abs() <= 0.1) as usize;
        }
        let pct = |e: Option<f64>| {
            e.map(|e| format!("{:+.1}", 100.0 * e))
                .unwrap_or("-".into())
        };
        let mono = |s: &CriticalSearch| if s.monotone { 'y' } else { 'N' };
        let gap = camp
            .truth
            .effects
            .contact_separation
            .as_ref()
            .map(|c| c.gap_m * 1e6)
            .unwrap_or(0.0);
        println!(
            "{seed:>4} {:>8} {:>8} {:>8} {:>9} {:>8} {:>5}{}{}  {:>7.1} {:>7.1} {:>6.1} {:>6.1} {:>3}/{} {:>3}/{}",
            crit(&st),
            crit(&sf),
            pct(ef),
            crit(&sb),
            pct(eb),
            mono(&st),
            mono(&sf),
            mono(&sb),
            fin.fit_percent,
            bas.fit_percent,
            fit_s,
            gap,
            af.0,
            af.1,
            ab.0,
            ab.1
        );
        {
            for (name, s) in [("truth", &st), ("final", &sf), ("baseline", &sb)] {
                if !s.monotone {
                    if name == "baseline" {
                        println!(
                            "       baseline locked-linear poles: critical K_f {base_poles:?}"
                        );
                    }
                    println!(
                        "       {name} not monotone: unstable on {:?}",
                        s.unstable_intervals
                    );
                }
            }
        }
    }
    let median = |v: &mut Vec<f64>| {
        if v.is_empty() {
            return f64::NAN;
        }
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    println!(
        "\nfinal model within 10 % of the truth's critical K_f: {within}/{counted} seeds; \
         median |error| final {:.1} %, baseline {:.1} % ({} seeds; baseline upper onset {:.1} %)",
        100.0 * median(&mut err_final),
        100.0 * median(&mut err_base),
        err_base.len(),
        100.0 * median(&mut err_base_upper)
    );
    println!(
        "final model's upper onset within 10 % of the truth's: {within_upper}/{counted_upper} seeds"
    );
    println!(
        "closed-loop runs, observed class = predicted class: final {agree_final}/{compared}, \
         baseline {agree_base}/{compared}"
    );
}
