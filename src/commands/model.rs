//! `flexarm model`: the assumed-mode model of a rig (cli.md).

use super::{print_json, RigArgs};
use anyhow::{Context, Result};
use flexarm_simulate::linalg::to_rows;
use flexarm_simulate::{ArmModel, Configuration};
use serde_json::json;

/// Arguments of `flexarm model`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Rig and modal data.
    #[command(flatten)]
    pub rig: RigArgs,
    /// Sample period of the discrete model in s (default: the rig's).
    #[arg(long)]
    pub sample_period_s: Option<f64>,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// Runs the command.
pub fn run(args: Args) -> Result<()> {
    let (rig, model) = args.rig.load()?;
    let ts = args.sample_period_s.unwrap_or(rig.sample_period_s);
    let md = &model.modal;
    let (fm, fk) = model.free_matrices();
    let free_hz = ArmModel::natural_hz(&fm, &fk)?;
    let locked = match model.sensor {
        Some(_) => {
            let (m, k) = model.locked_matrices()?;
            let hz = ArmModel::natural_hz(&m, &k)?;
            Some((m, k, hz))
        }
        None => None,
    };
    let config = if locked.is_some() {
        Configuration::Locked
    } else {
        Configuration::Free
    };
    let d = model
        .discretize(config, ts)
        .context("discretising the model")?;
    let nx = d.n_x();
    let phi: Vec<Vec<f64>> = (0..nx)
        .map(|i| d.phi[i * nx..(i + 1) * nx].to_vec())
        .collect();
    if args.json {
        let locked_json = match &locked {
            Some((m, k, hz)) => json!({"m": to_rows(m), "k": to_rows(k), "natural_hz": hz}),
            None => serde_json::Value::Null,
        };
        return print_json(&json!({
            "rig": rig.name,
            "n_modes": model.n_modes(),
            "modal": {"omega_sq": md.omega_sq, "y_tip": md.y_tip, "a": md.a, "e": md.e, "c": md.c,
                      "modal_hz": md.modal_hz()},
            "locked": locked_json,
            "free": {"m": to_rows(&fm), "k": to_rows(&fk), "natural_hz": free_hz},
            "discrete": {"sample_period_s": ts, "model": if locked.is_some() {"locked"} else {"free"},
                         "phi": phi, "gamma": d.gamma, "h": d.continuous.h_force},
        }));
    }
    println!("rig {} — {} mode(s)", rig.name, model.n_modes());
    for i in 0..model.n_modes() {
        println!(
            "  mode {}: omega^2 = {:.5e} rad^2/s^2 ({:.3} Hz), y(l) = {:.5}, E = {:.5e}",
            i + 1,
            md.omega_sq[i],
            md.modal_hz()[i],
            md.y_tip[i],
            md.e[i]
        );
    }
    println!("  a = {:.5e} kg m^2", md.a);
    if let Some((_, _, hz)) = &locked {
        println!("locked-contact natural frequencies (Hz): {hz:.2?}");
    }
    println!("free-motion natural frequencies (Hz): {free_hz:.2?}");
    println!(
        "Eq. 8 at T = {ts} s ({} model):",
        if locked.is_some() { "locked" } else { "free" }
    );
    for (i, row) in phi.iter().enumerate() {
        let r: Vec<String> = row.iter().map(|v| format!("{v:11.4e}")).collect();
        println!(
            "  Phi[{i}] = {}   Gamma[{i}] = {:10.4e}",
            r.join(" "),
            d.gamma[i]
        );
    }
    Ok(())
}
