//! `flexarm demo`: the README's main job. The seed paper's rig end to end on built-in data:
//! the model from the paper's tables, the locked-contact stability limit, a synthetic "as
//! measured" campaign written as ROS 2 MCAP, then **the batch pipeline** on it
//! (`flexarm pipeline`, with the config the demo writes to `pipeline.toml`: ingest through the
//! MCAP reader users' logs go through, the output-error fit, stability, the replay MCAP and the
//! HTML report), and from the pipeline's tables a spectrum of the free-motion runs against the
//! model's modes, what the step runs show, and the replayed stability of the true as-measured
//! model against the fitted and the locked ones.
//!
//! Every number comes from a library call that the other commands make too; the demo only
//! chains them and writes `summary.json` / `summary.md` (whole or not at all). Run twice with
//! the same seed, the campaign is byte-identical and the pipeline skips its work.

use super::print_json;
use anyhow::{bail, Context, Result};
use flexarm_datasets::{write_campaign_dir, write_truth, CampaignSpec, Format};
use flexarm_identify::spectral::{spectrum_pooled, PeakConfig, SpectrumRecord, WelchConfig};
use flexarm_ingest::{Role, RunTable};
use flexarm_simulate::{stability, ArmModel, Configuration, Effects, ModeSource, Rig};
use serde_json::{json, Value};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Arguments of `flexarm demo`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Output folder (created; an existing campaign inside it is replaced).
    #[arg(long, default_value = "flexarm-demo")]
    pub out: PathBuf,
    /// Campaign seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// K_v of Eq. 9 for the stability figures, N·m·s/rad.
    #[arg(long, default_value_t = 0.05)]
    pub kv: f64,
    /// Print one JSON object (the summary) instead of the text.
    #[arg(long)]
    pub json: bool,
    /// How the pipeline fits the campaign: `diagnose` (find the effects, the default) or
    /// `identify` (fit the as-measured effects as named; quicker).
    #[arg(long, value_enum, default_value = "diagnose")]
    pub fit: FitStage,
    /// Levenberg–Marquardt iterations of the `identify` fit.
    #[arg(long, default_value_t = 12)]
    pub lm_iters: u64,
}

/// `--fit`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum FitStage {
    /// flexarm diagnose: baseline, signatures, effects found, gains.
    Diagnose,
    /// flexarm identify with the as-measured effects named.
    Identify,
}

/// The effects of the fitted model in the demo: the as-measured effects but the torque
/// limit (the as-measured rig's limit; the contact gap and restitution are fitted).
const DEMO_FIT_EFFECTS: &str = "contact_separation,joint_friction,modal_damping,sensor_filter";

/// Table 2 of the seed paper, as printed (y_i(l) in m, a, E_i, C_ij in kg·m²).
const TABLE2: [(&str, f64); 7] = [
    ("omega_sq[1]", 2.213e4),
    ("omega_sq[2]", 2.684e5),
    ("y_tip[1]", -11.011),
    ("y_tip[2]", 9.168),
    ("a", 0.1663e-2),
    ("e[1]", -2.367e-2),
    ("c[1][2]", -0.188),
];

/// An `--effects` spec that reproduces `e` exactly (so the campaign draws nothing at random).
fn spec_of(e: &Effects) -> String {
    let mut parts = Vec::new();
    if let Some(c) = &e.contact_separation {
        parts.push(format!(
            "contact_separation:gap={}:restitution={}:sensor_zeta={}",
            c.gap_m, c.restitution, c.sensor_zeta
        ));
    }
    if let Some(f) = &e.joint_friction {
        parts.push(format!(
            "joint_friction:static={}:coulomb={}:viscous={}",
            f.static_nm, f.coulomb_nm, f.viscous_nms
        ));
    }
    if let Some(z) = &e.modal_damping {
        let zs: Vec<String> = z
            .iter()
            .enumerate()
            .map(|(i, z)| format!("zeta{}={z}", i + 1))
            .collect();
        parts.push(format!("modal_damping:{}", zs.join(":")));
    }
    if let Some(d) = e.actuation_delay_s {
        parts.push(format!("actuation_delay:delay={d}"));
    }
    if let Some(f) = &e.sensor_filter {
        parts.push(format!(
            "sensor_filter:hz={}:order={}",
            f.cutoff_hz, f.order
        ));
    }
    if e.unmodeled_modes > 0 {
        parts.push(format!("unmodeled_mode:count={}", e.unmodeled_modes));
    }
    if let Some(l) = e.torque_saturation_nm {
        parts.push(format!("torque_saturation:limit={l}"));
    }
    parts.join(",")
}

fn table2_deviation(model: &ArmModel) -> Vec<(String, f64, f64, f64)> {
    let m = &model.modal;
    let solved = [
        m.omega_sq[0],
        m.omega_sq[1],
        m.y_tip[0],
        m.y_tip[1],
        m.a,
        m.e[0],
        m.c[0][1],
    ];
    TABLE2
        .iter()
        .zip(solved)
        .map(|((name, paper), s)| (name.to_string(), *paper, s, (s - paper) / paper.abs()))
        .collect()
}

/// What the step runs show: when the force first reaches `threshold_n` and how far the joint
/// had turned by then (the paper's "delay": f_c ≈ 0 while θ ≠ 0).
fn step_delay(run: &RunTable, threshold_n: f64) -> Option<(f64, f64)> {
    let t = run.t();
    let force = run.signal(Role::Force)?;
    let theta = run.signal(Role::Theta)?;
    let tau = run.signal(Role::TauCmd)?;
    let t0 = t[tau.iter().position(|&x| x.abs() > 1e-9)?];
    let i = force.iter().position(|&f| f >= threshold_n)?;
    Some((t[i] - t0, theta[i] - theta[0]))
}

/// One output file, whole or not at all, with the mode the umask asks for.
fn write_text_atomic(path: &Path, text: &str) -> Result<()> {
    Ok(flexarm_ingest::write_bytes_atomic(path, text.as_bytes())?)
}

/// Run the demo.
pub fn run(args: Args) -> Result<()> {
    let started = Instant::now();
    let out = &args.out;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let mut md = String::new();
    let say = |md: &mut String, line: String| {
        if !args.json {
            eprintln!("{line}");
        }
        let _ = writeln!(md, "{line}");
    };
    say(
        &mut md,
        "# flexarm demo: the seed paper's rig, end to end\n".to_string(),
    );

    // 1. The model from the paper's own tables.
    let rig = Rig::load("paper").context("loading the built-in rig `paper`")?;
    let solved = ArmModel::from_rig(&rig, ModeSource::Solve, Some(2))?;
    let dev = table2_deviation(&solved);
    let worst = dev.iter().map(|d| d.3.abs()).fold(0.0, f64::max);
    let (mf, kf_free) = solved.free_matrices();
    let free_hz = ArmModel::natural_hz(&mf, &kf_free)?;
    say(
        &mut md,
        format!(
            "1. Model (Eq. 2, Table 1 -> Table 2): worst deviation from Table 2 {:.2} % over {} entries; \
             free-motion natural frequencies {:.1} and {:.1} Hz (Appendix A)",
            100.0 * worst,
            dev.len(),
            free_hz.first().copied().unwrap_or(f64::NAN),
            free_hz.get(1).copied().unwrap_or(f64::NAN)
        ),
    );

    // 2. Locked-contact stability (Eq. 6-9, Appendix B).
    let table = ArmModel::from_rig(&rig, ModeSource::Table, None)?;
    let d = table.discretize(Configuration::Locked, table.sample_period_s)?;
    let kf_locked = stability::critical_kf(&d, args.kv, 10.0, 1e-7)
        .context("the locked model is stable for every K_f searched")?;
    say(
        &mut md,
        format!(
            "2. Locked-contact model (Eq. 8-9): critical K_f = {kf_locked:.4} at K_v = {} \
             (the paper: K_f = 0.08 grows)",
            args.kv
        ),
    );

    // 3. A synthetic campaign of the "as measured" rig, written as ROS 2 MCAP.
    let measured = table.as_measured(&rig)?;
    let effects_spec = spec_of(&measured.effects);
    let spec = CampaignSpec::new(rig.clone(), Some(effects_spec.clone()), args.seed);
    let camp_dir = out.join("campaign");
    if camp_dir.exists() {
        std::fs::remove_dir_all(&camp_dir)
            .with_context(|| format!("replacing {}", camp_dir.display()))?;
    }
    let campaign = write_campaign_dir(&spec, &camp_dir, Format::McapRos2)
        .with_context(|| format!("generating the campaign in {}", camp_dir.display()))?;
    let truth_path = out.join("truth.json");
    write_truth(&campaign.truth, &truth_path).context("writing the truth file")?;
    say(
        &mut md,
        format!(
            "3. Campaign: {} runs of the as-measured rig ({}) as ROS 2 MCAP in {}; truth kept apart in {}",
            campaign.truth.runs.len(),
            measured.effects.names().join(", "),
            camp_dir.display(),
            truth_path.display()
        ),
    );

    // 4. The batch pipeline on the campaign: ingest (the MCAP reader) → diagnose (or
    // identify) → stability, the replay MCAP and the report, configured by a file the demo
    // writes.
    let stage = match args.fit {
        FitStage::Diagnose => "diagnose",
        FitStage::Identify => "identify",
    };
    let cfg_path = out.join("pipeline.toml");
    let cfg_text = format!(
        "# Written by `flexarm demo`; run it again with `flexarm pipeline {cfg}`.\n\
         out = \"pipeline\"\nrig = \"paper\"\nmodes = \"table\"\n\
         run = [\"ingest\", \"{stage}\", \"stability\"]\n\n\
         [[campaign]]\nname = \"as-measured\"\npath = \"campaign\"\n\n\
         [identify]\neffects = \"{DEMO_FIT_EFFECTS}\"\nnelder_mead_iters = 0\nlm_iters = {lm}\n\n\
         [stability]\nkv = {kv}\nf_d = 1.0\nkf_max = 1.0\nreplay = true\n",
        cfg = cfg_path.display(),
        lm = args.lm_iters,
        kv = args.kv,
    );
    crate::pipeline::manifest::write_file(&cfg_path, cfg_text.as_bytes())?;
    let loaded = crate::pipeline::config::load(&cfg_path)?;
    let piped = crate::pipeline::run(
        &loaded,
        &crate::pipeline::RunOptions {
            quiet: args.json,
            ..Default::default()
        },
    )?;
    let o = piped
        .outcomes
        .first()
        .context("the pipeline processed no campaign")?;
    if o.status != "ok" {
        bail!(
            "the pipeline failed on {} in stage {}: {}",
            o.name,
            o.failed_stage.as_deref().unwrap_or("?"),
            o.error.as_deref().unwrap_or("")
        );
    }
    let camp_out = loaded.out_dir().join(&o.name);
    let tables_dir = camp_out.join("ingest");
    let runs: Vec<(String, RunTable)> = crate::pipeline::stages::Ctx {
        config: &loaded.config,
        rig: &rig,
        base_model: &table,
        modes: "table",
        campaign: &o.name,
        files: &[],
        dir: &camp_out,
        results: &o.results,
    }
    .tables()?
    .into_iter()
    .map(|(p, t)| {
        let id = t.run_id().map(str::to_string).unwrap_or_else(|| {
            p.file_stem()
                .unwrap_or_default()
                .to_string_lossy()
                .into_owned()
        });
        (id, t)
    })
    .collect();
    let samples: usize = runs.iter().map(|(_, t)| t.len()).sum();
    if runs.is_empty() {
        bail!("the campaign in {} holds no runs", camp_dir.display());
    }
    let ran: Vec<String> = o
        .stages
        .iter()
        .map(|(n, a, t)| match a {
            crate::pipeline::manifest::Action::Ran => format!("{n} {t:.1} s"),
            crate::pipeline::manifest::Action::Skipped => format!("{n} skipped"),
            crate::pipeline::manifest::Action::Failed => format!("{n} failed"),
        })
        .collect();
    say(
        &mut md,
        format!(
            "4. Pipeline ({}): {} MCAP runs ({samples} samples) -> Parquet in {}; stages: {}",
            cfg_path.display(),
            runs.len(),
            tables_dir.display(),
            ran.join(", ")
        ),
    );
    let fit = &o.results[stage];
    let truth_params = &campaign.truth.params;
    let mut rows = Vec::new();
    for k in [
        "mode1_hz",
        "mode2_hz",
        "mode1_zeta",
        "friction_coulomb_nm",
        "sensor_filter_hz",
    ] {
        if let (Some(est), Some(tru)) = (fit["params"][k].as_f64(), truth_params.get(k)) {
            let iv = fit["intervals_95"][k]
                .as_array()
                .map(|a| {
                    format!(
                        " [{:.4}, {:.4}]",
                        a[0].as_f64().unwrap_or(f64::NAN),
                        a[1].as_f64().unwrap_or(f64::NAN)
                    )
                })
                .unwrap_or_else(|| " (no interval)".into());
            rows.push(format!("{k} {est:.4}{iv} (truth {tru:.4})"));
        }
    }
    let hidden = measured.effects.names();
    let fit_line = match args.fit {
        FitStage::Diagnose => {
            let named: Vec<&str> = fit["effects"]
                .as_array()
                .map(|a| a.iter().filter_map(|v| v.as_str()).collect())
                .unwrap_or_default();
            let missed: Vec<&&str> = hidden.iter().filter(|h| !named.contains(h)).collect();
            let extra: Vec<&&str> = named.iter().filter(|n| !hidden.contains(n)).collect();
            format!(
                "   Diagnosis: the locked-contact baseline fits {:.1} % of the held-out runs; effects named {} \
                 (hidden: {}; missed: {}; not hidden: {}); the extended model fits {:.1} %; {}",
                fit["fit_percent_before"].as_f64().unwrap_or(f64::NAN),
                if named.is_empty() { "none".to_string() } else { named.join(", ") },
                hidden.join(", "),
                if missed.is_empty() { "none".to_string() } else { missed.iter().map(|s| s.to_string()).collect::<Vec<_>>().join(", ") },
                if extra.is_empty() { "none".to_string() } else { extra.iter().map(|s| s.to_string()).collect::<Vec<_>>().join(", ") },
                fit["fit_percent"].as_f64().unwrap_or(f64::NAN),
                rows.join("; ")
            )
        }
        FitStage::Identify => format!(
            "   Fit ({DEMO_FIT_EFFECTS}, {} LM iterations): fit {:.1} % (the rig's nominal model: {:.1} %), status {}; {}",
            args.lm_iters,
            fit["fit_percent"].as_f64().unwrap_or(f64::NAN),
            fit["fit_percent_before"].as_f64().unwrap_or(f64::NAN),
            fit["status"].as_str().unwrap_or("?"),
            rows.join("; ")
        ),
    };
    say(&mut md, fit_line);
    say(
        &mut md,
        format!(
            "   Report {}, replay MCAP (/measured, /simulated) {}, parameter files {} and .toml, summary {}",
            camp_out.join("report/index.html").display(),
            camp_out.join("replay/replay.mcap").display(),
            camp_out.join(stage).join("params.json").display(),
            loaded.out_dir().join("summary.parquet").display()
        ),
    );

    // 5. The spectrum of the free-motion runs against the model's modes (Fig. 6): the Welch
    // segments of every free_random run averaged as one ensemble.
    let free: Vec<&(String, RunTable)> = runs
        .iter()
        .filter(|(_, r)| r.metadata().get("experiment").map(String::as_str) == Some("free_random"))
        .collect();
    let mut records = Vec::new();
    for (id, run) in &free {
        let input = run
            .signal(Role::TauCmd)
            .with_context(|| format!("{id}: no tau_cmd"))?;
        let output = run
            .signal(Role::Strain)
            .with_context(|| format!("{id}: no strain"))?;
        records.push(SpectrumRecord {
            input,
            output,
            reference: None,
        });
    }
    let mut spectrum_json = Value::Null;
    if let Some(shortest) = records.iter().map(|r| r.input.len()).min() {
        let fs = 1.0 / table.sample_period_s;
        let welch = WelchConfig::for_record(shortest, 8)?;
        let peaks = PeakConfig {
            band_hz: (5.0, 400.0),
            ..PeakConfig::default()
        };
        let (_, report) = spectrum_pooled(&records, fs, &welch, &peaks)?;
        let found: Vec<String> = report
            .resonances
            .iter()
            .map(|r| match r.zeta {
                Some(z) => format!("{:.1} Hz (zeta {z:.3})", r.hz),
                None => format!("{:.1} Hz", r.hz),
            })
            .collect();
        say(
            &mut md,
            format!(
                "5. Spectrum of the {} free_random runs (tau_cmd -> strain, H1, {} segments, coherence >= {}): \
                 resonances at {}; the model's free modes: {:.1}, {:.1} Hz (the excitation is flat to 100 Hz)",
                free.len(),
                report.segments,
                peaks.min_coherence,
                if found.is_empty() { "none".to_string() } else { found.join(", ") },
                free_hz.first().copied().unwrap_or(f64::NAN),
                free_hz.get(1).copied().unwrap_or(f64::NAN)
            ),
        );
        spectrum_json = json!({"runs": free.iter().map(|(id, _)| id).collect::<Vec<_>>(),
                               "resonances": report.resonances, "model_free_hz": free_hz});
    }

    // 6. The step runs: force arrives late while the joint already turns (Fig. 7).
    let mut steps = Vec::new();
    for (id, run) in runs
        .iter()
        .filter(|(_, r)| r.metadata().get("experiment").map(String::as_str) == Some("step"))
    {
        let threshold_n = 1.0;
        if let Some((delay_s, dtheta)) = step_delay(run, threshold_n) {
            say(
                &mut md,
                format!(
                    "6. {id}: the force first reaches {threshold_n} N {:.1} ms after the torque step, \
                     when the joint has already turned {:.2} mrad (the paper: f_c = 0 while θ ≠ 0 for 12 ms)",
                    1e3 * delay_s,
                    1e3 * dtheta
                ),
            );
            steps.push(json!({"run": id, "force_delay_s": delay_s, "theta_at_force_rad": dtheta}));
        }
    }

    // 7. Stability of the as-measured model, replayed (cli.md's `fitted` test), vs locked.
    let fd = 1.0;
    let noiseless = {
        let mut m = measured.clone();
        m.measurement.force_noise_n = 0.0;
        m
    };
    let kf_replay = stability::replay_critical_kf(&noiseless, args.kv, fd, 2.0, 1e-3)?;
    let kf_fitted = o.results["stability"]["critical_kf"]["fitted"].as_f64();
    say(
        &mut md,
        format!(
            "7. Replayed stability of the as-measured model (5 s of Eq. 9 from light contact, f_d = {fd} N): \
             critical K_f = {} vs {kf_locked:.4} locked (the paper's experiment: about 0.04); \
             the pipeline's fitted model replayed: {}. \
             See simulate/NOTES.md for why the modelled friction makes it more, not less, stable.",
            kf_replay.map_or("none up to 2".to_string(), |k| format!("{k:.3}")),
            kf_fitted.map_or("none up to 1".to_string(), |k| format!("{k:.3}"))
        ),
    );

    let summary = json!({
        "out": out.display().to_string(),
        "table2": dev.iter().map(|(n, p, s, r)| json!({"entry": n, "paper": p, "solved": s, "rel_dev": r})).collect::<Vec<_>>(),
        "table2_worst_rel_dev": worst,
        "free_natural_hz": free_hz,
        "critical_kf": {"locked_linear": kf_locked, "as_measured_replay": kf_replay,
                        "fitted_replay": kf_fitted},
        "kv": args.kv,
        "campaign": {"dir": camp_dir.display().to_string(), "runs": campaign.truth.runs.len(),
                     "effects": measured.effects.names(), "effects_spec": effects_spec, "seed": args.seed},
        "ingest": {"runs": runs.len(), "samples": samples, "tables": tables_dir.display().to_string()},
        "pipeline": {"config": cfg_path.display().to_string(), "out": loaded.out_dir().display().to_string(),
                     "campaign": o.name, "stages": o.stages.iter().map(|(n, a, t)| json!({"stage": n, "action": a, "elapsed_s": t})).collect::<Vec<_>>(),
                     "fit_stage": stage, "fit": fit, "stability": o.results["stability"],
                     "report": camp_out.join("report/index.html").display().to_string(),
                     "mcap": camp_out.join("replay/replay.mcap").display().to_string(),
                     "summary": piped.summary_files.iter().map(|p| p.display().to_string()).collect::<Vec<_>>()},
        "spectrum": spectrum_json,
        "steps": steps,
        "elapsed_s": started.elapsed().as_secs_f64(),
    });
    write_text_atomic(
        &out.join("summary.json"),
        &serde_json::to_string_pretty(&summary)?,
    )?;
    write_text_atomic(&out.join("summary.md"), &md)?;
    if args.json {
        print_json(&summary)?;
    } else {
        eprintln!(
            "wrote {} and {} in {:.1} s",
            out.join("summary.md").display(),
            out.join("summary.json").display(),
            started.elapsed().as_secs_f64()
        );
    }
    Ok(())
}
