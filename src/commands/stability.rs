//! `flexarm stability`: critical K_f of Eq. 9 on the discrete locked model (cli.md).

use super::{print_json, RigArgs};
use anyhow::{bail, Context, Result};
use flexarm_simulate::{stability, Configuration, Effects};
use serde_json::json;

/// Arguments of `flexarm stability`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Rig and modal data.
    #[command(flatten)]
    pub rig: RigArgs,
    /// Derivative gain K_v of Eq. 9 in N·m·s/rad.
    #[arg(long, default_value_t = 0.05)]
    pub kv: f64,
    /// Desired force f_d in N (does not move the linear poles; reported).
    #[arg(long, default_value_t = 1.0)]
    pub fd: f64,
    /// Largest K_f searched.
    #[arg(long, default_value_t = 10.0)]
    pub kf_max: f64,
    /// K_f grid for a sweep table, `START:STOP:COUNT`.
    #[arg(long)]
    pub sweep_kf: Option<String>,
    /// K_v grid for a sweep table, `START:STOP:COUNT` (default: the single --kv).
    #[arg(long)]
    pub sweep_kv: Option<String>,
    /// Also replay the rig with these effects (`E1[:k=v],..`) in closed loop and report
    /// `critical_kf.replay` (cli.md's `fitted` test on the rig model).
    #[arg(long)]
    pub effects: Option<String>,
    /// Replay the "as measured" rig (the effects the paper reports).
    #[arg(long)]
    pub as_measured: bool,
    /// A fitted parameter file (`identify --params-out`): analyse the fitted model and
    /// report `critical_kf.fitted` from its closed-loop replay.
    #[arg(long, conflicts_with_all = ["effects", "as_measured"])]
    pub params: Option<std::path::PathBuf>,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

fn grid(spec: &str, flag: &str) -> Result<Vec<f64>> {
    let parts: Vec<&str> = spec.split(':').collect();
    if parts.len() != 3 {
        bail!("{flag} `{spec}`: want START:STOP:COUNT");
    }
    let a: f64 = parts[0]
        .parse()
        .with_context(|| format!("{flag} `{spec}`: START"))?;
    let b: f64 = parts[1]
        .parse()
        .with_context(|| format!("{flag} `{spec}`: STOP"))?;
    let n: usize = parts[2]
        .parse()
        .with_context(|| format!("{flag} `{spec}`: COUNT"))?;
    if n == 0 || !a.is_finite() || !b.is_finite() {
        bail!("{flag} `{spec}`: COUNT must be > 0 and bounds finite");
    }
    Ok((0..n)
        .map(|i| {
            if n == 1 {
                a
            } else {
                a + (b - a) * i as f64 / (n - 1) as f64
            }
        })
        .collect())
}

/// Runs the command.
pub fn run(args: Args) -> Result<()> {
    for (name, v) in [
        ("--kv", args.kv),
        ("--fd", args.fd),
        ("--kf-max", args.kf_max),
    ] {
        if !v.is_finite() {
            bail!("{name} = {v}: must be finite");
        }
    }
    let (rig, model) = args.rig.load_or_fitted(args.params.as_deref())?;
    let fitted = match &args.params {
        Some(_) => Some(stability::replay_critical_kf(
            &model,
            args.kv,
            args.fd,
            args.kf_max.min(1.0),
            1e-3,
        )?),
        None => None,
    };
    if model.sensor.is_none() {
        bail!(
            "rig `{}` has no force sensor: no force loop to analyse",
            rig.name
        );
    }
    let d = model.discretize(Configuration::Locked, rig.sample_period_s)?;
    let kf = stability::critical_kf(&d, args.kv, args.kf_max, 1e-7);
    let poles: Vec<[f64; 2]> = kf
        .map(|k| {
            stability::closed_loop_poles(&d, k, args.kv)
                .iter()
                .map(|p| [p.re, p.im])
                .collect()
        })
        .unwrap_or_default();
    let sweep = match &args.sweep_kf {
        Some(s) => {
            let kfs = grid(s, "--sweep-kf")?;
            let kvs = match &args.sweep_kv {
                Some(s) => grid(s, "--sweep-kv")?,
                None => vec![args.kv],
            };
            Some(stability::sweep(&d, &kfs, &kvs))
        }
        None => None,
    };
    let replay = if args.effects.is_some() || args.as_measured {
        let mut m = if args.as_measured {
            model.as_measured(&rig)?
        } else {
            model.clone()
        };
        if let Some(spec) = &args.effects {
            let e = Effects::parse(spec, m.n_modes(), m.rig_filter_hz, m.rig_torque_limit_nm)
                .context("parsing --effects")?;
            let base = if args.as_measured {
                m.effects.clone()
            } else {
                Effects::default()
            };
            let merged = Effects {
                contact_separation: e.contact_separation.or(base.contact_separation),
                joint_friction: e.joint_friction.or(base.joint_friction),
                modal_damping: e.modal_damping.or(base.modal_damping),
                actuation_delay_s: e.actuation_delay_s.or(base.actuation_delay_s),
                sensor_filter: e.sensor_filter.or(base.sensor_filter),
                unmodeled_modes: e.unmodeled_modes.max(base.unmodeled_modes),
                torque_saturation_nm: e.torque_saturation_nm.or(base.torque_saturation_nm),
            };
            m.effects = Effects::default();
            m = m.with_effects(&rig, merged)?;
        }
        Some(stability::replay_critical_kf(
            &m,
            args.kv,
            args.fd,
            args.kf_max.min(1.0),
            1e-3,
        )?)
    } else {
        None
    };
    if args.json {
        let mut v = json!({
            "rig": rig.name,
            "kv": args.kv,
            "f_d": args.fd,
            "critical_kf": {"locked_linear": kf},
            "poles_at_critical": poles,
        });
        if let Some(s) = &sweep {
            v["sweep"] = serde_json::to_value(s)?;
        }
        if let Some(r) = replay {
            v["critical_kf"]["replay"] = json!(r);
        }
        if let Some(r) = fitted {
            v["critical_kf"]["fitted"] = json!(r);
        }
        return print_json(&v);
    }
    match kf {
        Some(k) => println!("critical K_f (locked linear, K_v = {}): {k:.5}", args.kv),
        None => println!(
            "stable for all K_f in [0, {}] at K_v = {}",
            args.kf_max, args.kv
        ),
    }
    if let Some(r) = replay {
        match r {
            Some(k) => println!(
                "critical K_f (hybrid replay, 5 s from light contact, f_d = {}): {k:.4}",
                args.fd
            ),
            None => println!(
                "hybrid replay stable for all K_f in [0, {}]",
                args.kf_max.min(1.0)
            ),
        }
    }
    if let Some(r) = fitted {
        match r {
            Some(k) => println!(
                "critical K_f (fitted model replay, f_d = {}): {k:.4}",
                args.fd
            ),
            None => println!("fitted model replay stable for all K_f searched"),
        }
    }
    if let Some(s) = sweep {
        println!(
            "{:>10} {:>10} {:>16} {:>7}",
            "kf", "kv", "spectral_radius", "stable"
        );
        for c in s {
            println!(
                "{:>10.5} {:>10.5} {:>16.6} {:>7}",
                c.kf, c.kv, c.spectral_radius, c.stable
            );
        }
    }
    Ok(())
}
