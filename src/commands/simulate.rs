//! `flexarm simulate`: one run of the model under Eq. 9 or an open-loop profile (cli.md).

use super::{print_json, RigArgs};
use anyhow::{bail, Context, Result};
use flexarm_datasets::{write_run_file, Format, LoggerTiming, RunRecord};
use flexarm_simulate::{
    classify_run, sim, ClassifySettings, Effects, ExplicitForce, Law, TorqueProfile,
};
use serde_json::json;
use std::path::PathBuf;

/// `--law`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum LawKind {
    /// Eq. 9: `τ = K_f (f_c − f_d) − K_v θ̇ + l f_d`.
    Explicit,
    /// Open-loop torque step of `--torque-nm`.
    Step,
    /// Open-loop triangle ramp up to `--torque-nm` over `--ramp-rise-s` and back.
    Ramp,
    /// Open-loop band-limited white noise (`--noise-std-nm`, `--noise-bandwidth-hz`, `--seed`).
    Noise,
    /// `--preload-nm` until `--switch-time-s`, then Eq. 9.
    HoldThenClose,
}

/// Arguments of `flexarm simulate`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Rig and modal data.
    #[command(flatten)]
    pub rig: RigArgs,
    /// Effects to switch on, `E1[:k=v],..` (cli.md names): the hybrid model instead of Eq. 8.
    #[arg(long)]
    pub effects: Option<String>,
    /// The "as measured" rig: the effects the paper reports, A/D quantisation and sensor noise.
    #[arg(long)]
    pub as_measured: bool,
    /// A fitted parameter file (`identify --params-out`): simulate the fitted model.
    #[arg(long, conflicts_with_all = ["effects", "as_measured", "modes", "n_modes"])]
    pub params: Option<std::path::PathBuf>,
    /// Control law or open-loop profile.
    #[arg(long, value_enum, default_value = "explicit")]
    pub law: LawKind,
    /// K_f of Eq. 9.
    #[arg(long, default_value_t = 0.04)]
    pub kf: f64,
    /// K_v of Eq. 9.
    #[arg(long, default_value_t = 0.05)]
    pub kv: f64,
    /// f_d of Eq. 9 in N.
    #[arg(long, default_value_t = 1.0)]
    pub fd: f64,
    /// Step height / ramp peak in N·m.
    #[arg(long, default_value_t = 1.0)]
    pub torque_nm: f64,
    /// Ramp rise time in s.
    #[arg(long, default_value_t = 2.0)]
    pub ramp_rise_s: f64,
    /// Noise standard deviation in N·m.
    #[arg(long, default_value_t = 0.2)]
    pub noise_std_nm: f64,
    /// Noise band edge in Hz.
    #[arg(long, default_value_t = 100.0)]
    pub noise_bandwidth_hz: f64,
    /// Seed of the noise profile.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Open-loop torque before the switch (hold-then-close) in N·m.
    #[arg(long, default_value_t = 0.5)]
    pub preload_nm: f64,
    /// Switch time (hold-then-close) in s.
    #[arg(long, default_value_t = 2.0)]
    pub switch_time_s: f64,
    /// Run length in s.
    #[arg(long, default_value_t = 1.0)]
    pub duration_s: f64,
    /// No sensor in front of the tip: free motion (Appendix A).
    #[arg(long)]
    pub free: bool,
    /// Write the run here; the form by extension: `.csv`, `.parquet`, `.arrow`, `.mcap`
    /// (ROS 2 CDR messages, chunked, zstd; times exact, every topic at the command rate).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Run id written into the run file.
    #[arg(long)]
    pub run_id: Option<String>,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// Runs the command.
pub fn run(args: Args) -> Result<()> {
    let checks = [
        ("--kf", args.kf),
        ("--kv", args.kv),
        ("--fd", args.fd),
        ("--torque-nm", args.torque_nm),
        ("--preload-nm", args.preload_nm),
        ("--noise-std-nm", args.noise_std_nm),
    ];
    for (name, v) in checks {
        if !v.is_finite() {
            bail!("{name} = {v}: must be finite");
        }
    }
    for (name, v) in [
        ("--duration-s", args.duration_s),
        ("--ramp-rise-s", args.ramp_rise_s),
        ("--noise-bandwidth-hz", args.noise_bandwidth_hz),
    ] {
        if !(v.is_finite() && v > 0.0) {
            bail!("{name} = {v}: must be finite and > 0");
        }
    }
    let (rig, mut model) = args.rig.load_or_fitted(args.params.as_deref())?;
    if args.as_measured {
        model = model
            .as_measured(&rig)
            .context("building the as-measured model")?;
    }
    if let Some(spec) = &args.effects {
        let mut e = Effects::parse(
            spec,
            model.n_modes(),
            model.rig_filter_hz,
            model.rig_torque_limit_nm,
        )
        .context("parsing --effects")?;
        if args.as_measured {
            // Explicit effects refine the as-measured set rather than replacing it.
            let base = model.effects.clone();
            e.contact_separation = e.contact_separation.or(base.contact_separation);
            e.joint_friction = e.joint_friction.or(base.joint_friction);
            e.modal_damping = e.modal_damping.or(base.modal_damping);
            e.actuation_delay_s = e.actuation_delay_s.or(base.actuation_delay_s);
            e.sensor_filter = e.sensor_filter.or(base.sensor_filter);
            e.torque_saturation_nm = e.torque_saturation_nm.or(base.torque_saturation_nm);
            model.effects = Effects::default();
        }
        model = model.with_effects(&rig, e).context("applying --effects")?;
    }
    let model_name = if model.effects.is_empty() && model.measurement.is_ideal() {
        "locked_linear"
    } else {
        "hybrid"
    };
    let effect_names: Vec<&str> = model.effects.names();
    let contact = !args.free && model.sensor.is_some();
    let explicit = ExplicitForce {
        kf: args.kf,
        kv: args.kv,
        fd: args.fd,
        length_m: model.length_m,
    };
    let ts = model.sample_period_s;
    let (law, experiment) = match args.law {
        LawKind::Explicit => (Law::Explicit { law: explicit }, "closed_loop"),
        LawKind::Step => (
            Law::OpenLoop {
                profile: TorqueProfile::Step {
                    torque_nm: args.torque_nm,
                    start_s: 0.0,
                },
            },
            "step",
        ),
        LawKind::Ramp => (
            Law::OpenLoop {
                profile: TorqueProfile::Ramp {
                    peak_nm: args.torque_nm,
                    rise_s: args.ramp_rise_s,
                },
            },
            "torque_ramp",
        ),
        LawKind::Noise => (
            Law::OpenLoop {
                profile: TorqueProfile::band_limited_noise(
                    args.noise_std_nm,
                    args.noise_bandwidth_hz,
                    args.duration_s + ts,
                    ts,
                    args.seed,
                ),
            },
            if contact { "other" } else { "free_random" },
        ),
        LawKind::HoldThenClose => (
            Law::HoldThenClose {
                preload_nm: args.preload_nm,
                switch_time_s: args.switch_time_s,
                law: explicit,
            },
            "open_then_closed",
        ),
    };
    if law.explicit().is_some() && !contact {
        bail!(
            "--law {:?} needs a force sensor in front of the tip (rig `{}`{})",
            args.law,
            rig.name,
            if args.free { ", --free given" } else { "" }
        );
    }
    let tr = sim::simulate(&model, contact, &law, args.duration_s, args.seed)
        .context("simulating the run")?;
    let reference = match law.explicit() {
        Some(e) => e.fd,
        None => {
            let n = tr.force.len();
            let w = (1.0 / ts).round() as usize;
            let tail = &tr.force[n.saturating_sub(w.min(n / 2).max(1))..];
            tail.iter().sum::<f64>() / tail.len().max(1) as f64
        }
    };
    let n_expected = (args.duration_s / ts).round() as usize + 1;
    let class_detail = if tr.force.is_empty() {
        None
    } else {
        Some(classify_run(
            &tr,
            reference,
            Some(n_expected),
            &ClassifySettings::default(),
        ))
    };
    let class = match &class_detail {
        Some(c) => c.class,
        None if tr.theta.iter().all(|v| v.is_finite()) && tr.len() == n_expected => {
            flexarm_simulate::RunClass::Stable
        }
        None => flexarm_simulate::RunClass::Divergent,
    };
    if let Some(out) = &args.out {
        let mut meta: Vec<(String, String)> = vec![
            (
                "run_id".into(),
                args.run_id
                    .clone()
                    .unwrap_or_else(|| format!("sim-{experiment}")),
            ),
            ("rig".into(), rig.name.clone()),
            ("experiment".into(), experiment.into()),
            ("sample_period_s".into(), format!("{ts}")),
            ("contact".into(), format!("{contact}")),
            ("controller".into(), law.controller().into()),
        ];
        if let Some(e) = law.explicit() {
            meta.push(("kf".into(), format!("{}", e.kf)));
            meta.push(("kv".into(), format!("{}", e.kv)));
            meta.push(("f_d".into(), format!("{}", e.fd)));
        }
        if let Law::HoldThenClose {
            preload_nm,
            switch_time_s,
            ..
        } = &law
        {
            meta.push(("switch_time_s".into(), format!("{switch_time_s}")));
            meta.push(("preload_nm".into(), format!("{preload_nm}")));
        }
        if let Some((x, _)) = &model.strain_gain {
            meta.push(("strain_x_m".into(), format!("{x}")));
        }
        meta.push(("model".into(), model_name.into()));
        if !effect_names.is_empty() {
            meta.push(("effects".into(), effect_names.join(" ")));
        }
        meta.push(("generator".into(), "flexarm simulate".into()));
        let mut signals: Vec<(&str, &[f64])> = vec![
            ("tau_cmd", &tr.tau_cmd),
            ("theta", &tr.theta),
            ("theta_dot", &tr.theta_dot),
        ];
        if !tr.force.is_empty() {
            signals.push(("force", &tr.force));
        }
        if let Some(s) = &tr.strain {
            signals.push(("strain", s));
        }
        let format = Format::from_path(out).with_context(|| {
            format!(
                "{}: unknown run file extension (want .csv, .parquet, .arrow or .mcap)",
                out.display()
            )
        })?;
        let run_id = meta[0].1.clone();
        let record = RunRecord {
            run_id: &run_id,
            metadata: &meta,
            sample_period_s: ts,
            signals: &signals,
            start_time_unix_ns: None,
            timing: &LoggerTiming::exact(),
            timing_seed: 0,
        };
        write_run_file(out, format, &record)
            .with_context(|| format!("writing {}", out.display()))?;
    }
    let final_force = tr.force.last().copied().unwrap_or(0.0);
    let max_abs = tr.force.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if args.json {
        return print_json(&json!({
            "samples": tr.len(),
            "final_force_n": final_force,
            "max_abs_force_n": max_abs,
            "class": class.as_str(),
            "class_detail": class_detail,
            "rig": rig.name,
            "experiment": experiment,
            "contact": contact,
            "model": model_name,
            "effects": effect_names,
            "impacts": tr.impacts,
            "samples_out_of_contact": tr.in_contact.as_ref().map(|c| c.iter().filter(|&&c| !c).count()).unwrap_or(0),
            "out": args.out.as_ref().map(|p| p.display().to_string()),
        }));
    }
    println!(
        "{} samples, final force {final_force:.4} N, max |force| {max_abs:.4} N, class {}",
        tr.len(),
        class.as_str()
    );
    if let Some(out) = &args.out {
        println!("wrote {}", out.display());
    }
    Ok(())
}
