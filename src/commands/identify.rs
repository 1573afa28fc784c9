//! `flexarm identify CAMPAIGN --rig paper [--effects ..] [--free ..] [--method ..] --json
//! [--params-out FIT.json]` (cli.md): output-error fit of the model with exactly the named
//! effects to every run of a campaign.

use super::{load_model, print_json, Modes};
use anyhow::{bail, Context, Result};
use flexarm_identify::campaign::FitData;
use flexarm_identify::fit::{fit_campaign, FitSettings};
use flexarm_identify::paramfile::ParamFile;
use flexarm_identify::problem::Method;
use flexarm_simulate::Effects;
use serde_json::json;
use std::path::PathBuf;

/// `--method`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum MethodArg {
    /// Plant driven by the logged `tau_cmd`.
    Direct,
    /// The run's controller replayed with the plant, from the reference.
    ClosedLoop,
}

/// Arguments of `flexarm identify`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A folder of runs, or run files.
    #[arg(required = true)]
    pub campaign: Vec<PathBuf>,
    /// Built-in rig (`paper`, `rigid`) or a TOML rig file.
    #[arg(long, default_value = "paper")]
    pub rig: String,
    /// Modal data: the rig's table or solved from Eq. 2.
    #[arg(long, value_enum)]
    pub modes: Option<Modes>,
    /// The effects of the fitted model, `E1[:k=v],..` (none: the locked-contact baseline).
    #[arg(long)]
    pub effects: Option<String>,
    /// Parameters to move, comma-separated (default: modes, damping, friction, sensor
    /// stiffness, delay, filter cut-off of the effects that are on).
    #[arg(long, value_delimiter = ',')]
    pub free: Option<Vec<String>>,
    /// How closed-loop runs are driven.
    #[arg(long, value_enum, default_value = "closed-loop")]
    pub method: MethodArg,
    /// Nelder–Mead iterations before Levenberg–Marquardt (0: none).
    #[arg(long, default_value_t = 40)]
    pub nelder_mead_iters: u64,
    /// Levenberg–Marquardt iterations.
    #[arg(long, default_value_t = 40)]
    pub lm_iters: u64,
    /// Write the fitted parameter file (JSON) here.
    #[arg(long)]
    pub params_out: Option<PathBuf>,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// Runs the command.
pub fn run(args: Args) -> Result<()> {
    let (rig, model) = load_model(&args.rig, args.modes, None)?;
    let modes = match (args.modes, rig.modal_table.is_some()) {
        (Some(Modes::Table), _) | (None, true) => "table",
        _ => "solve",
    };
    let model = match &args.effects {
        Some(spec) => {
            let e = Effects::parse(
                spec,
                model.n_modes(),
                model.rig_filter_hz,
                model.rig_torque_limit_nm,
            )
            .context("parsing --effects")?;
            model.with_effects(&rig, e).context("applying --effects")?
        }
        None => model,
    };
    let data = FitData::load(&args.campaign)?;
    let settings = FitSettings {
        free: args.free.clone(),
        method: match args.method {
            MethodArg::Direct => Method::Direct,
            MethodArg::ClosedLoop => Method::ClosedLoop,
        },
        nelder_mead_iters: args.nelder_mead_iters,
        lm_iters: args.lm_iters,
        initial_estimates: true,
        ..FitSettings::default()
    };
    if settings.lm_iters == 0 {
        bail!("--lm-iters must be > 0");
    }
    let fit = fit_campaign(&model, &data, &settings)?;
    let status = serde_json::to_value(fit.status)?;
    if let Some(out) = &args.params_out {
        let files = data.files();
        let pf = ParamFile::from_fit(&args.rig, modes, &model, &fit, &settings, &files)?;
        pf.write(out)
            .with_context(|| format!("writing {}", out.display()))?;
    }
    if args.json {
        return print_json(&json!({
            "status": status,
            "fit_percent": fit.fit_percent,
            "nrmse": fit.nrmse,
            "params": fit.params_map(),
            "intervals_95": fit.intervals_map(),
            "non_identifiable": fit.non_identifiable,
            "method": settings.method.as_str(),
            "aic": fit.criteria.aic,
            "bic": fit.criteria.bic,
            "fpe": fit.criteria.fpe,
            "n_residuals": fit.criteria.n,
            "n_params": fit.criteria.k,
            "runs": fit.blocks,
            "initial": fit.estimates.iter().map(|e| (e.name.clone(), e.initial)).collect::<std::collections::BTreeMap<_, _>>(),
            "notes": fit.notes,
            "simulations": fit.simulations,
            "elapsed_s": fit.elapsed_s,
        }));
    }
    println!(
        "{} runs, status {}, fit {:.1} %, {} simulations in {:.2} s",
        data.runs.len(),
        status.as_str().unwrap_or("?"),
        fit.fit_percent,
        fit.simulations,
        fit.elapsed_s
    );
    for e in &fit.estimates {
        match e.interval_95 {
            Some((a, b)) => println!(
                "  {:<26} {:>12.6} {}  [{a:.6}, {b:.6}]",
                e.name, e.value, e.unit
            ),
            None => println!(
                "  {:<26} {:>12.6} {}  (not identifiable)",
                e.name, e.value, e.unit
            ),
        }
    }
    Ok(())
}
