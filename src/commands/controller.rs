//! `flexarm controller RUN_FILE... --reference COLUMN --feedback theta|theta_dot|force
//! [--profile P] [--nb N --na N] [--max-order N] [--output-min U] [--output-max U] [--json]`.
//!
//! Identifies the discrete controller `u = C(z) (r − y)` of closed-loop runs from their logs
//! (`flexarm_identify::controller_fit`: equation-error least squares, orders by BIC,
//! saturated samples left out) and prints it: coefficients, residual against the command,
//! poles, zeros, stability, and the `controller_*` metadata keys that make `identify` replay
//! such runs with this loop (docs/controllers.md). The command is the run's `tau_cmd`; the
//! reference is any column (or a number, for a constant reference); the feedback is one of
//! the canonical signals.
//!
//! JSON (`--json`): one object with `num`, `den`, `orders` (`nb`, `na`), `residual_rms`,
//! `command_rms`, `criterion` (`held_out_runs`, `bic`, or null for fixed orders), `stable`, `poles` and `zeros` (`[re, im]` pairs), `samples_used`,
//! `samples_saturated`, `output_min`, `output_max` (null when none), `sample_period_s`,
//! `candidates` (every order tried, with its BIC) and `metadata` (the keys to paste into a
//! run's metadata or a source profile's `[metadata]`).

use anyhow::{bail, Context, Result};
use flexarm_identify::controller_fit::{
    fit_controller, ControllerFitSettings, ControllerRun, OrderCriterion,
};
use flexarm_ingest::{read_run, ReadOptions, SignalRule, SourceProfile};
use flexarm_simulate::controller::{Feedback, Reference};
use std::path::PathBuf;

/// `--feedback`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum FeedbackArg {
    /// The joint angle (`theta`).
    Theta,
    /// The joint velocity (`theta_dot`).
    ThetaDot,
    /// The contact force (`force`).
    Force,
}

impl FeedbackArg {
    fn feedback(self) -> Feedback {
        match self {
            FeedbackArg::Theta => Feedback::Theta,
            FeedbackArg::ThetaDot => Feedback::ThetaDot,
            FeedbackArg::Force => Feedback::Force,
        }
    }
}

/// `--criterion`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum CriterionArg {
    /// Leave one run out, the fewest coefficients within one standard error of the best.
    HeldOutRuns,
    /// Bayesian information criterion of the equation error.
    Bic,
}

/// Arguments of `flexarm controller`.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Run file(s): CSV, MCAP, Parquet/Arrow run tables, or text logs with --profile. All
    /// runs are fitted together (one controller).
    #[arg(required = true, value_name = "RUN_FILE")]
    pub runs: Vec<PathBuf>,
    /// The reference column `r` (or a number: a constant reference).
    #[arg(long, value_name = "COLUMN")]
    pub reference: String,
    /// The fed-back signal `y`.
    #[arg(long, value_enum)]
    pub feedback: FeedbackArg,
    /// Source profile (TOML) for text logs not in flexarm's CSV form.
    #[arg(long, value_name = "P")]
    pub profile: Option<PathBuf>,
    /// Fixed numerator order (taps b0..bN); with --na, instead of the BIC search.
    #[arg(long, value_name = "N", requires = "na")]
    pub nb: Option<usize>,
    /// Fixed denominator order (a1..aN); with --nb.
    #[arg(long, value_name = "N", requires = "nb")]
    pub na: Option<usize>,
    /// Highest numerator and denominator order the search tries.
    #[arg(long, default_value_t = 6, value_name = "N")]
    pub max_order: usize,
    /// How the search chooses the orders (held-out runs needs two runs or more; with one,
    /// BIC).
    #[arg(long, value_enum, default_value = "held-out-runs")]
    pub criterion: CriterionArg,
    /// Lowest command (saturation); with neither limit given, limits held by the command
    /// are detected.
    #[arg(long, value_name = "U", allow_negative_numbers = true)]
    pub output_min: Option<f64>,
    /// Highest command (saturation).
    #[arg(long, value_name = "U", allow_negative_numbers = true)]
    pub output_max: Option<f64>,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

struct Loaded {
    command: Vec<f64>,
    reference: Vec<f64>,
    feedback: Vec<f64>,
    sample_period_s: Option<f64>,
}

fn load(args: &Args) -> Result<Vec<Loaded>> {
    let mut opts = ReadOptions {
        signals: SignalRule::AnyColumns,
        ..ReadOptions::default()
    };
    if let Some(p) = &args.profile {
        opts.profile = Some(SourceProfile::load(p)?);
    }
    let constant = args
        .reference
        .trim()
        .parse::<f64>()
        .ok()
        .filter(|v| v.is_finite());
    let feedback = args.feedback.feedback().as_str();
    let mut out = Vec::with_capacity(args.runs.len());
    for path in &args.runs {
        let run = read_run(path, &opts)?;
        let command = super::spectrum::lookup(&run, path, "tau_cmd", "the command")?.to_vec();
        let y = super::spectrum::lookup(&run, path, feedback, "given by --feedback")?.to_vec();
        let reference = match constant {
            Some(v) => vec![v; command.len()],
            None => super::spectrum::lookup(&run, path, &args.reference, "given by --reference")?
                .to_vec(),
        };
        out.push(Loaded {
            command,
            reference,
            feedback: y,
            sample_period_s: run.sample_period_s(),
        });
    }
    Ok(out)
}

/// Runs the command.
pub fn run(args: Args) -> Result<()> {
    let loaded = load(&args)?;
    let periods: Vec<f64> = loaded
        .iter()
        .filter_map(|l| l.sample_period_s)
        .filter(|t| t.is_finite() && *t > 0.0)
        .collect();
    if let (Some(first), Some((i, other))) = (
        periods.first(),
        periods
            .iter()
            .enumerate()
            .find(|(_, t)| (**t / periods[0] - 1.0).abs() > 0.01),
    ) {
        bail!(
            "{}: sample period {other} s differs from {}'s {first} s: one controller runs at \
             one rate",
            args.runs[i].display(),
            args.runs[0].display()
        );
    }
    let settings = ControllerFitSettings {
        max_nb: args.max_order,
        max_na: args.max_order,
        orders: args.nb.zip(args.na),
        criterion: match args.criterion {
            CriterionArg::HeldOutRuns => OrderCriterion::HeldOutRuns,
            CriterionArg::Bic => OrderCriterion::Bic,
        },
        output_min: args.output_min,
        output_max: args.output_max,
    };
    let runs: Vec<ControllerRun<'_>> = loaded
        .iter()
        .map(|l| ControllerRun {
            command: &l.command,
            reference: &l.reference,
            feedback: &l.feedback,
        })
        .collect();
    let fit = fit_controller(&runs, &settings).context("fitting the controller")?;
    let reference = match args.reference.trim().parse::<f64>() {
        Ok(value) if value.is_finite() => Reference::Constant { value },
        _ => Reference::Column {
            name: args.reference.trim().to_string(),
            samples: Vec::new(),
        },
    };
    let controller = fit
        .controller(reference, args.feedback.feedback())
        .context("the identified controller")?;
    let metadata = controller.metadata();
    let pairs = |v: &[(f64, f64)]| -> Vec<[f64; 2]> { v.iter().map(|(a, b)| [*a, *b]).collect() };
    if args.json {
        let md: serde_json::Map<String, serde_json::Value> = metadata
            .iter()
            .map(|(k, v)| (k.clone(), serde_json::Value::String(v.clone())))
            .collect();
        let v = serde_json::json!({
            "num": fit.num,
            "den": fit.den,
            "orders": {"nb": fit.nb, "na": fit.na},
            "criterion": fit.criterion.map(|c| c.as_str()),
            "residual_rms": fit.residual_rms,
            "command_rms": fit.command_rms,
            "stable": fit.stable,
            "poles": pairs(&fit.poles),
            "zeros": pairs(&fit.zeros),
            "samples_used": fit.samples_used,
            "samples_saturated": fit.samples_saturated,
            "output_min": fit.output_min,
            "output_max": fit.output_max,
            "sample_period_s": periods.first(),
            "runs": args.runs.len(),
            "candidates": fit.candidates,
            "metadata": md,
        });
        return super::print_json(&v);
    }
    let show = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{x:.6}"))
            .collect::<Vec<_>>()
            .join(" ")
    };
    let selected = match fit.criterion {
        None => "fixed",
        Some(OrderCriterion::Bic) => "by BIC",
        Some(OrderCriterion::HeldOutRuns) => "by held-out runs",
    };
    println!(
        "controller u = C(z) ({} - {}) from {} run(s): orders nb = {}, na = {} ({selected})",
        args.reference,
        args.feedback.feedback().as_str(),
        args.runs.len(),
        fit.nb,
        fit.na
    );
    println!("  num (z^-1): {}", show(&fit.num));
    println!("  den (z^-1): {}", show(&fit.den));
    println!(
        "  residual {:.4} rms of command {:.4} rms ({:.3} %), {} samples used, {} saturated \
         left out",
        fit.residual_rms,
        fit.command_rms,
        100.0 * fit.residual_rms / fit.command_rms.max(f64::MIN_POSITIVE),
        fit.samples_used,
        fit.samples_saturated
    );
    let cplx = |v: &[(f64, f64)]| {
        v.iter()
            .map(|(re, im)| format!("{re:.4}{im:+.4}j (|z| {:.4})", re.hypot(*im)))
            .collect::<Vec<_>>()
            .join(", ")
    };
    println!("  poles: {}", cplx(&fit.poles));
    println!("  zeros: {}", cplx(&fit.zeros));
    println!(
        "  {}",
        if fit.stable {
            "stable (every pole inside the unit circle)"
        } else {
            "NOT stable (a pole on or outside the unit circle)"
        }
    );
    println!("metadata to replay such runs with this loop:");
    for (k, v) in &metadata {
        println!("  {k} = \"{v}\"");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Debug, Parser)]
    struct Cli {
        #[command(flatten)]
        args: Args,
    }

    #[test]
    fn parses_the_flags() {
        let c = Cli::try_parse_from([
            "controller",
            "a.txt",
            "b.txt",
            "--reference",
            "u",
            "--feedback",
            "theta-dot",
            "--nb",
            "3",
            "--na",
            "2",
            "--output-min",
            "-200",
            "--output-max",
            "200",
            "--json",
        ])
        .unwrap();
        assert_eq!(c.args.runs.len(), 2);
        assert_eq!(c.args.feedback, FeedbackArg::ThetaDot);
        assert_eq!((c.args.nb, c.args.na), (Some(3), Some(2)));
        assert_eq!(c.args.output_min, Some(-200.0));
        assert_eq!(c.args.criterion, CriterionArg::HeldOutRuns);
        assert!(c.args.json);
        // --nb without --na, and a missing --feedback, are refused
        assert!(Cli::try_parse_from([
            "c",
            "a",
            "--reference",
            "u",
            "--feedback",
            "theta",
            "--nb",
            "1"
        ])
        .is_err());
        assert!(Cli::try_parse_from(["c", "a", "--reference", "u"]).is_err());
    }
}
