//! `flexarm stability`: critical K_f of Eq. 9 on the discrete locked model (cli.md).

use super::{load_model, print_json, Modes};
use anyhow::{bail, Context, Result};
use flexarm_simulate::{stability, Configuration};
use serde_json::json;

/// Arguments of `flexarm stability`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Built-in rig (`paper`) or a TOML rig file.
    #[arg(long, default_value = "paper")]
    pub rig: String,
    /// Modal data: the rig's table or solved from Eq. 2.
    #[arg(long, value_enum)]
    pub modes: Option<Modes>,
    /// Number of modes.
    #[arg(long)]
    pub n_modes: Option<usize>,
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
    let (rig, model) = load_model(&args.rig, args.modes, args.n_modes)?;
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
        return print_json(&v);
    }
    match kf {
        Some(k) => println!("critical K_f (locked linear, K_v = {}): {k:.5}", args.kv),
        None => println!(
            "stable for all K_f in [0, {}] at K_v = {}",
            args.kf_max, args.kv
        ),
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
