//! Critical gain of the diagnosed model against the truth, over synthetic campaigns (issue 7).
//!
//! `cargo run --example stability_sweep -- [--seeds 20] [--first 1] [--effects E1,E2,..]
//!  [--kv 0.05] [--fd 1.0] [--no-true-effects] [--dump DIR] [--models DIR] [--attribute]`
//!
//! Per seed: a campaign of the paper rig with hidden effects drawn from the seed
//! (`flexarm_datasets::write_campaign_dir`, CSV files in a temporary folder; default
//! `contact_separation,joint_friction,modal_damping`), loaded back from the files
//! (`diagnose::load_campaign`) and diagnosed told nothing (`diagnose::diagnose`, default
//! settings but its own stability step skipped). Models replayed:
//! - **final**: the model `diagnose` ends with (effects it named, values it fitted;
//!   `diagnose::final_param_set` on its final model),
//! - **true-fx** (unless `--no-true-effects`): `fit_campaign` on every run with the true
//!   effect set (magnitudes fitted): what the final model would be if diagnose named exactly
//!   the hidden effects,
//! - **baseline**: diagnose's locked-contact baseline (no effects, fitted values). Its cli.md
//!   replay critical gain is reported, and its locked-linear (pole) critical gain, which is
//!   the number `diagnose` reports for the baseline.
//!
//! Each model and the truth (the campaign's own model) is replayed by cli.md's `fitted` test
//! (`stability::replay_search`: 5 s of Eq. 9 from light contact, scan K_f 0..1 in steps of
//! 0.005, transitions bisected to 1e-3, noise off, the rig's A/D and D/A quantisation on for
//! all). Printed per seed: critical K_f of each, relative errors, the effects diagnose named,
//! parameter errors of the final model, every unstable interval of a non-monotone search,
//! and the agreement of observed and predicted classes of the campaign's closed-loop runs;
//! then a summary. The truth is read only to score. `--dump DIR` writes the four models of
//! each seed as JSON (`seedN-truth.json`, ...); `--models DIR` replays those instead of
//! diagnosing again (seeds without them are skipped; the campaign is regenerated in memory
//! for the observed classes; fit % and times are then not known and printed as `-`).
//! `--attribute`: truth and final searched again on a grid of half the step, and for a seed
//! whose final model misses by more than 10 %, the truth's critical gain with one parameter
//! at a time set to the final model's value, and without (or with) each effect one of the
//! two models lacks: which parameter error moves it.

use flexarm_datasets::{generate, write_campaign_dir, CampaignSpec, Format, MemoryWriter};
use flexarm_identify::campaign::FitData;
use flexarm_identify::diagnose::{diagnose, final_param_set, load_campaign, DiagnoseSettings};
use flexarm_identify::fit::{fit_campaign, FitSettings};
use flexarm_ingest::{Metadata, RunTable};
use flexarm_simulate::stability::{replay_search, CriticalSearch, KfGrid, ReplaySpec, Replayer};
use flexarm_simulate::{ArmModel, Configuration, Effects, ModeSource, Rig};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

fn arg<T: std::str::FromStr>(args: &[String], key: &str, default: T) -> T {
    args.iter()
        .position(|a| a == key)
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// Run tables of a campaign generated in memory (for `--models`).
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

fn rel(a: Option<f64>, t: Option<f64>) -> Option<f64> {
    match (a, t) {
        (Some(a), Some(t)) if t > 0.0 => Some(a / t - 1.0),
        _ => None,
    }
}

fn pct(e: Option<f64>) -> String {
    e.map(|e| format!("{:+.1}", 100.0 * e))
        .unwrap_or_else(|| "-".into())
}

/// Observed class of each closed-loop run of the campaign against the model's replay.
fn agreement(m: &ArmModel, data: &FitData) -> (usize, usize) {
    let r = Replayer::new(m);
    let (mut agree, mut total) = (0, 0);
    for run in data.runs.iter().filter(|r| r.closed_loop()) {
        let Some(force) = &run.force else { continue };
        if let Ok(Some(op)) = r.observed_vs_predicted(&run.metadata, &run.tau_cmd, force) {
            total += 1;
            agree += op.agree() as usize;
        }
    }
    (agree, total)
}

#[derive(Default)]
struct Tally {
    within: usize,
    counted: usize,
    errors: Vec<f64>,
}

impl Tally {
    fn add(&mut self, e: Option<f64>) {
        if let Some(e) = e {
            self.counted += 1;
            self.within += (e.abs() <= 0.1) as usize;
            self.errors.push(e.abs());
        }
    }

    fn median(&self) -> f64 {
        let mut v = self.errors.clone();
        if v.is_empty() {
            return f64::NAN;
        }
        v.sort_by(f64::total_cmp);
        let n = v.len();
        if n % 2 == 1 {
            v[n / 2]
        } else {
            0.5 * (v[n / 2 - 1] + v[n / 2])
        }
    }

    fn line(&self, name: &str) -> String {
        format!(
            "{name}: within 10 % on {}/{} seeds, median |error| {:.1} %",
            self.within,
            self.counted,
            100.0 * self.median()
        )
    }
}

/// Parameters compared between the final model and the truth, when both have them.
const COMPARED: [&str; 7] = [
    "friction_static_nm",
    "friction_coulomb_nm",
    "friction_viscous_nms",
    "mode1_zeta",
    "mode2_zeta",
    "mode1_hz",
    "sensor_stiffness_n_per_m",
];

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let seeds: u64 = arg(&args, "--seeds", 20);
    let first: u64 = arg(&args, "--first", 1);
    let effects: String = arg(
        &args,
        "--effects",
        "contact_separation,joint_friction,modal_damping".to_string(),
    );
    let with_true_fx = !args.iter().any(|a| a == "--no-true-effects");
    let attribute = args.iter().any(|a| a == "--attribute");
    let path_arg = |key: &str| {
        args.iter()
            .position(|a| a == key)
            .and_then(|i| args.get(i + 1))
            .map(PathBuf::from)
    };
    let dump = path_arg("--dump");
    let models = path_arg("--models");
    if let Some(d) = &dump {
        std::fs::create_dir_all(d).expect("dump folder");
    }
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
    let settings = DiagnoseSettings {
        stability: None,
        ..DiagnoseSettings::default()
    };
    println!(
        "hidden effects {effects}; replay K_v = {}, f_d = {} N, K_f grid 0..{} step {} \
         (bisection {}); critical K_f = smallest K_f >= 0 not stable (cli.md)",
        spec_replay.kv, spec_replay.fd, grid.kf_max, grid.step, grid.tol
    );
    println!(
        "{:>4} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>4} {:>6} {:>6} {:>5}  named",
        "seed",
        "truth",
        "final",
        "err%",
        "true-fx",
        "err%",
        "base-rp",
        "err%",
        "base-ll",
        "err%",
        "mono",
        "fit_b",
        "fit_f",
        "diag_s"
    );
    let (mut t_final, mut t_fx, mut t_base, mut t_base_ll) = (
        Tally::default(),
        Tally::default(),
        Tally::default(),
        Tally::default(),
    );
    let (mut agree_final, mut agree_base, mut compared) = (0usize, 0usize, 0usize);
    let mut named_count: BTreeMap<String, usize> = BTreeMap::new();
    let mut n_seeds = 0usize;
    for seed in first..first + seeds {
        let spec = CampaignSpec::new(rig.clone(), Some(effects.clone()), seed);
        let dumped = |name: &str| -> Option<ArmModel> {
            let p = models.as_ref()?.join(format!("seed{seed}-{name}.json"));
            let text = std::fs::read_to_string(p).ok()?;
            Some(serde_json::from_str(&text).expect("dumped model"))
        };
        let (truth, final_model, base_model, fx_model, data, fits, diag_s, named, fp) =
            if let (Some(t), Some(f), Some(b)) = (dumped("truth"), dumped("final"), dumped("base"))
            {
                // Rescoring earlier diagnoses: the same campaign, regenerated in memory for the
                // observed classes.
                let mut w = MemoryWriter::default();
                if let Err(e) = generate(&spec, &mut w) {
                    println!("{seed:>4} campaign error: {e}");
                    continue;
                }
                let named: Vec<String> = f.effects.names().iter().map(|s| s.to_string()).collect();
                let fp = f.params().to_map();
                let data = FitData::from_tables(&tables(&w)).expect("fit data");
                (t, f, b, dumped("truefx"), data, None, None, named, fp)
            } else {
                if models.is_some() {
                    println!("{seed:>4} no dumped models: skipped");
                    continue;
                }
                let tmp = tempfile::tempdir().expect("temporary folder");
                let dir = tmp.path().join("campaign");
                let camp = match write_campaign_dir(&spec, &dir, Format::Csv) {
                    Ok(c) => c,
                    Err(e) => {
                        println!("{seed:>4} campaign error: {e}");
                        continue;
                    }
                };
                let (data, _) = load_campaign(&[dir]).expect("campaign files");
                let t0 = Instant::now();
                let d = match diagnose(&base, &rig, &data, &settings) {
                    Ok(d) => d,
                    Err(e) => {
                        println!("{seed:>4} diagnose error: {e}");
                        continue;
                    }
                };
                let diag_s = t0.elapsed().as_secs_f64();
                let named: Vec<String> = d.effects.iter().map(|e| e.name.clone()).collect();
                // Truth: the campaign's own model. The replays switch the noise off and
                // quantise like the rig's A/D and D/A (the chain is the rig's, not a fitted
                // quantity).
                let mut truth = base
                    .with_effects(&rig, camp.truth.effects.clone())
                    .expect("truth model");
                truth.measurement = camp.truth.measurement.clone();
                let mut final_model = d
                    .final_model
                    .with_params(&final_param_set(&d))
                    .expect("final model");
                let mut base_model = d.baseline_model.clone();
                final_model.measurement = truth.measurement.clone();
                base_model.measurement = truth.measurement.clone();
                let fx_model = if with_true_fx {
                    match fit_campaign(&nominal, &data, &FitSettings::default()) {
                        Ok(f) => {
                            let mut m = nominal.with_params(&f.params).expect("true-effects model");
                            m.measurement = truth.measurement.clone();
                            Some(m)
                        }
                        Err(e) => {
                            println!("{seed:>4} true-effects fit error: {e}");
                            None
                        }
                    }
                } else {
                    None
                };
                if let Some(dir) = &dump {
                    let put = |name: &str, m: &ArmModel| {
                        let p = dir.join(format!("seed{seed}-{name}.json"));
                        std::fs::write(&p, serde_json::to_string(m).expect("model json"))
                            .expect("dump model");
                    };
                    put("truth", &truth);
                    put("final", &final_model);
                    put("base", &base_model);
                    if let Some(m) = &fx_model {
                        put("truefx", m);
                    }
                }
                let fp = final_param_set(&d).to_map();
                let fits = Some((d.baseline.fit_percent, d.final_fit.fit_percent));
                (
                    truth,
                    final_model,
                    base_model,
                    fx_model,
                    data,
                    fits,
                    Some(diag_s),
                    named,
                    fp,
                )
            };
        n_seeds += 1;
        for n in &named {
            *named_count.entry(n.clone()).or_default() += 1;
        }
        let (af, ab) = (
            agreement(&final_model, &data),
            agreement(&base_model, &data),
        );
        agree_final += af.0;
        agree_base += ab.0;
        compared += af.1;
        let st = replay_search(&truth, &spec_replay, &grid).expect("truth replay");
        let sf = replay_search(&final_model, &spec_replay, &grid).expect("final replay");
        let sb = replay_search(&base_model, &spec_replay, &grid).expect("baseline replay");
        let sx = fx_model
            .as_ref()
            .map(|m| replay_search(m, &spec_replay, &grid).expect("true-effects replay"));
        let ll = base_model
            .discretize(Configuration::Locked, base_model.sample_period_s)
            .ok()
            .and_then(|dd| {
                flexarm_simulate::stability::critical_kf(&dd, spec_replay.kv, 10.0, 1e-4)
            });
        let (ef, ex, eb, el) = (
            rel(sf.critical_kf, st.critical_kf),
            sx.as_ref().and_then(|s| rel(s.critical_kf, st.critical_kf)),
            rel(sb.critical_kf, st.critical_kf),
            rel(ll, st.critical_kf),
        );
        t_final.add(ef);
        t_fx.add(ex);
        t_base.add(eb);
        t_base_ll.add(el);
        let mono = |s: &CriticalSearch| if s.monotone { 'y' } else { 'N' };
        println!(
            "{seed:>4} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {}{}{}{} {:>6} {:>6} {:>5}  {}",
            crit(&st),
            crit(&sf),
            pct(ef),
            sx.as_ref().map(crit).unwrap_or_else(|| "-".into()),
            pct(ex),
            crit(&sb),
            pct(eb),
            ll.map(|k| format!("{k:.4}")).unwrap_or_else(|| "none".into()),
            pct(el),
            mono(&st),
            mono(&sf),
            sx.as_ref().map(mono).unwrap_or('-'),
            mono(&sb),
            fits.map(|f| format!("{:.1}", f.0)).unwrap_or_else(|| "-".into()),
            fits.map(|f| format!("{:.1}", f.1)).unwrap_or_else(|| "-".into()),
            diag_s.map(|s| format!("{s:.0}")).unwrap_or_else(|| "-".into()),
            named.join(",")
        );
        let tp = truth.params().to_map();
        let errs: Vec<String> = COMPARED
            .iter()
            .filter_map(|k| match (tp.get(*k), fp.get(*k)) {
                (Some(t), Some(f)) if *t != 0.0 => {
                    Some(format!("{k} {:+.1}%", 100.0 * (f / t - 1.0)))
                }
                (Some(_), None) => Some(format!("{k} absent")),
                _ => None,
            })
            .collect();
        println!("       final vs truth: {}", errs.join(", "));
        if attribute {
            // Scan-step check: the same searches on a grid of half the step.
            let fine = KfGrid {
                step: 0.5 * grid.step,
                ..grid
            };
            let ft = replay_search(&truth, &spec_replay, &fine).expect("truth replay");
            let ff = replay_search(&final_model, &spec_replay, &fine).expect("final replay");
            println!(
                "       half-step grid: truth {}, final {} ({})",
                crit(&ft),
                crit(&ff),
                pct(rel(ff.critical_kf, ft.critical_kf))
            );
        }
        if attribute && ef.is_some_and(|e| e.abs() > 0.1) {
            // Which parameter error moves the critical gain: the truth with one parameter at a
            // time set to the final model's value (parameters both models have).
            let mut moved = Vec::new();
            for (k, &v) in &fp {
                let mut p = truth.params();
                if p.get(k).is_none_or(|t| t == v) || p.set(k, v).is_err() {
                    continue;
                }
                let Ok(m) = truth.with_params(&p) else {
                    continue;
                };
                let s = replay_search(&m, &spec_replay, &grid).expect("attribution replay");
                moved.push(format!(
                    "{k} -> {} ({})",
                    crit(&s),
                    pct(rel(s.critical_kf, st.critical_kf))
                ));
            }
            // Effects one model has and the other lacks: the truth without it, or with the
            // final model's.
            let (te, fe) = (&truth.effects, &final_model.effects);
            let swaps: [(&str, Effects); 7] = [
                (
                    "contact_separation",
                    Effects {
                        contact_separation: fe.contact_separation.clone(),
                        ..te.clone()
                    },
                ),
                (
                    "joint_friction",
                    Effects {
                        joint_friction: fe.joint_friction.clone(),
                        ..te.clone()
                    },
                ),
                (
                    "modal_damping",
                    Effects {
                        modal_damping: fe.modal_damping.clone(),
                        ..te.clone()
                    },
                ),
                (
                    "actuation_delay",
                    Effects {
                        actuation_delay_s: fe.actuation_delay_s,
                        ..te.clone()
                    },
                ),
                (
                    "sensor_filter",
                    Effects {
                        sensor_filter: fe.sensor_filter.clone(),
                        ..te.clone()
                    },
                ),
                (
                    "unmodeled_mode",
                    Effects {
                        unmodeled_modes: fe.unmodeled_modes,
                        ..te.clone()
                    },
                ),
                (
                    "torque_saturation",
                    Effects {
                        torque_saturation_nm: fe.torque_saturation_nm,
                        ..te.clone()
                    },
                ),
            ];
            let (tn, fnm) = (te.names(), fe.names());
            for (name, e) in swaps {
                if tn.contains(&name) == fnm.contains(&name) {
                    continue;
                }
                let what = if tn.contains(&name) {
                    "without"
                } else {
                    "with"
                };
                let Ok(mut m) = base.with_effects(&rig, e) else {
                    continue;
                };
                m.measurement = truth.measurement.clone();
                let s = replay_search(&m, &spec_replay, &grid).expect("attribution replay");
                moved.push(format!(
                    "{what} {name} -> {} ({})",
                    crit(&s),
                    pct(rel(s.critical_kf, st.critical_kf))
                ));
            }
            println!("       truth with one final value: {}", moved.join(", "));
        }
        let mut searches = vec![("truth", &st), ("final", &sf), ("baseline", &sb)];
        if let Some(s) = &sx {
            searches.push(("true-fx", s));
        }
        for (name, s) in searches {
            if !s.monotone {
                let iv: Vec<String> = s
                    .unstable_intervals
                    .iter()
                    .map(|iv| format!("[{:.4}, {:.4}]", iv[0], iv[1]))
                    .collect();
                println!("       {name} not monotone: unstable on {}", iv.join(" "));
            }
        }
        println!(
            "       closed-loop runs observed = predicted: final {}/{}, baseline {}/{}",
            af.0, af.1, ab.0, ab.1
        );
    }
    println!("\n{n_seeds} seeds diagnosed; effects named: {named_count:?}");
    println!("{}", t_final.line("final (diagnose)"));
    if with_true_fx {
        println!("{}", t_fx.line("true-effects fit"));
    }
    println!("{}", t_base.line("baseline, replay"));
    println!("{}", t_base_ll.line("baseline, locked-linear poles"));
    println!(
        "closed-loop runs, observed class = predicted class: final {agree_final}/{compared}, \
         baseline {agree_base}/{compared}"
    );
}
