//! `flexarm datasets generate`: a synthetic campaign with a separate truth file (issue 3);
//! `flexarm datasets regress`: identification over the versioned regression set against its
//! recorded baseline (issue 8, `crate::pipeline::regress`).

use super::print_json;
use anyhow::{bail, Context, Result};
use flexarm_datasets::{
    write_campaign_dir, write_truth, CampaignSpec, Generator, LoggerTiming, SlowSignal,
    DEFAULT_FE_ELEMENTS,
};
use flexarm_simulate::Rig;
use serde_json::json;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// `flexarm datasets ...`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: Sub,
}

#[derive(Debug, clap::Subcommand)]
enum Sub {
    /// Simulates a campaign of runs with hidden effects and writes it with its truth.
    Generate(GenerateArgs),
    /// Fits the versioned synthetic regression set and compares with its recorded baseline
    /// (non-zero exit when recovery or fit quality fell past the tolerances).
    Regress(RegressArgs),
}

/// Arguments of `flexarm datasets regress`.
#[derive(Debug, clap::Args)]
pub struct RegressArgs {
    /// The set file (v2: v1's cases on the modal and the finite-element generator).
    #[arg(long, default_value = "datasets/regress/v2.toml")]
    pub set: PathBuf,
    /// The baseline file (default: `<set>-baseline.json` beside the set).
    #[arg(long)]
    pub baseline: Option<PathBuf>,
    /// Only the cases of this slice (`fast` is what CI runs; `full`: every case).
    #[arg(long, default_value = "full")]
    pub slice: String,
    /// At most this many cases.
    #[arg(long)]
    pub max: Option<usize>,
    /// Record the results as the baseline instead of comparing.
    #[arg(long)]
    pub update_baseline: bool,
    /// Scratch folder for the generated campaigns (removed case by case).
    #[arg(long)]
    pub work: Option<PathBuf>,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

fn regress(a: RegressArgs) -> Result<()> {
    let work = a.work.clone().unwrap_or_else(|| {
        std::env::temp_dir().join(format!("flexarm-regress-{}", std::process::id()))
    });
    let opts = crate::pipeline::regress::RegressOptions {
        set: a.set.clone(),
        baseline: a.baseline.clone(),
        slice: a.slice.clone(),
        max: a.max,
        update_baseline: a.update_baseline,
        work: work.clone(),
    };
    let r = crate::pipeline::regress::run(&opts);
    if a.work.is_none() {
        let _ = std::fs::remove_dir_all(&work);
    }
    let (report, pass) = r?;
    if a.json {
        print_json(&report)?;
    } else if a.update_baseline {
        println!(
            "recorded {} cases in {}",
            report["recorded"],
            report["baseline"].as_str().unwrap_or("")
        );
    } else {
        println!(
            "{:<34} {:<28} {:>12} {:>12} {:>12}  result",
            "case", "figure", "now", "baseline", "limit"
        );
        for c in report["checks"].as_array().into_iter().flatten() {
            let n =
                |v: &serde_json::Value| v.as_f64().map_or("–".to_string(), |x| format!("{x:.5}"));
            println!(
                "{:<34} {:<28} {:>12} {:>12} {:>12}  {}",
                c["case"].as_str().unwrap_or(""),
                c["what"].as_str().unwrap_or(""),
                n(&c["value"]),
                n(&c["baseline"]),
                n(&c["limit"]),
                if c["pass"].as_bool() == Some(true) {
                    "ok"
                } else {
                    "FAIL"
                }
            );
        }
        for e in report["errors"].as_array().into_iter().flatten() {
            println!(
                "{}: error: {}",
                e["case"].as_str().unwrap_or(""),
                e["error"].as_str().unwrap_or("")
            );
        }
        for (g, s) in report["generators"].as_object().into_iter().flatten() {
            println!(
                "generator {g}: {} cases, {} checks, {} failed, {} errors: {}",
                s["cases"],
                s["checks"],
                s["failed"],
                s["errors"],
                if s["pass"].as_bool() == Some(true) {
                    "ok"
                } else {
                    "FAIL"
                }
            );
        }
    }
    if !pass {
        bail!(
            "regression set {} fell below its baseline {} (see above)",
            a.set.display(),
            report["baseline"].as_str().unwrap_or("")
        );
    }
    Ok(())
}

/// `--format`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// CSV of run-format.md.
    Csv,
    /// MCAP with ROS 2 (CDR) messages, chunked, zstd.
    McapRos2,
    /// MCAP with JSON messages, chunked, zstd.
    McapJson,
    /// Parquet run tables (zstd).
    Parquet,
    /// Arrow IPC run tables.
    Arrow,
}

impl From<Format> for flexarm_datasets::Format {
    fn from(f: Format) -> Self {
        match f {
            Format::Csv => flexarm_datasets::Format::Csv,
            Format::McapRos2 => flexarm_datasets::Format::McapRos2,
            Format::McapJson => flexarm_datasets::Format::McapJson,
            Format::Parquet => flexarm_datasets::Format::Parquet,
            Format::Arrow => flexarm_datasets::Format::Arrow,
        }
    }
}

/// `--generator`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum GeneratorArg {
    /// The modal hybrid simulator (the model the fitter fits).
    Modal,
    /// The finite-element link (every mode of the mesh, the hub on the root slope).
    Fe,
}

/// Arguments of `flexarm datasets generate`.
#[derive(Debug, clap::Args)]
pub struct GenerateArgs {
    /// Built-in rig or TOML rig file.
    #[arg(long, default_value = "paper")]
    pub rig: String,
    /// Hidden effects, `E1[:k=v],..`; magnitudes not given are drawn from the seed.
    #[arg(long)]
    pub effects: Option<String>,
    /// Seed (everything is deterministic per seed).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output folder (must not exist or be empty).
    #[arg(long)]
    pub out: PathBuf,
    /// Truth file (default: `<out>.truth.json` beside the folder).
    #[arg(long)]
    pub truth_out: Option<PathBuf>,
    /// Run file format.
    #[arg(long, value_enum, default_value = "csv")]
    pub format: Format,
    /// Which experiments and how many, e.g. `step:2,closed_loop:3` (default: 2 free_random,
    /// 1 torque_ramp, 2 step, 3 closed_loop, 1 open_then_closed).
    #[arg(long)]
    pub runs: Option<String>,
    /// Logged timestamp jitter (standard deviation) in s, clipped at ±T/5.
    #[arg(long, default_value_t = 20e-6)]
    pub jitter_s: f64,
    /// Mean recorder latency of the stamped MCAP topics (log time − header stamp) in s.
    #[arg(long, default_value_t = 150e-6)]
    pub latency_s: f64,
    /// MCAP: the signal published at a lower rate (`strain`, `theta`, `force`, or `none`).
    #[arg(long, default_value = "strain")]
    pub slow_signal: String,
    /// MCAP: the slow signal is published every N-th command instant (1 to 3).
    #[arg(long, default_value_t = 2)]
    pub slow_divisor: usize,
    /// Which simulator writes the runs.
    #[arg(long, value_enum, default_value = "modal")]
    pub generator: GeneratorArg,
    /// `--generator fe`: number of beam elements, at least 2 [default: 12].
    #[arg(long)]
    pub fe_elements: Option<usize>,
    /// `--generator fe`: keep the hub's rigid rotation and the K lowest flexible modes
    /// (K >= 1; contact still in physical coordinates) [default: every mode].
    #[arg(long)]
    pub fe_modes: Option<usize>,
    /// Draw the rig itself from the seed: EI ×0.5–2, sensor stiffness ×0.5–2, hub inertia
    /// ×0.8–1.25 (log-uniform), undamped on half the seeds (a named `modal_damping` is not
    /// applied); modes solved from the drawn rig (Eq. 2), the truth records it.
    #[arg(long)]
    pub rig_spread: bool,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

impl GenerateArgs {
    /// The generator the options ask for; FE options without `--generator fe` contradict it.
    pub fn generator(&self) -> Result<Generator> {
        match self.generator {
            GeneratorArg::Modal => {
                for (flag, given) in [
                    ("--fe-elements", self.fe_elements.is_some()),
                    ("--fe-modes", self.fe_modes.is_some()),
                ] {
                    if given {
                        bail!(
                            "contradictory options: {flag} applies to the finite-element \
                             generator only; add --generator fe or leave {flag} out"
                        );
                    }
                }
                Ok(Generator::Modal)
            }
            GeneratorArg::Fe => Ok(Generator::Fe {
                elements: self.fe_elements.unwrap_or(DEFAULT_FE_ELEMENTS),
                modes: self.fe_modes,
            }),
        }
    }
}

/// Runs the command.
pub fn run(args: Args) -> Result<()> {
    let a = match args.command {
        Sub::Generate(a) => a,
        Sub::Regress(a) => return regress(a),
    };
    let generator = a.generator()?;
    let rig = Rig::load(&a.rig).with_context(|| format!("loading rig `{}`", a.rig))?;
    let mut spec = CampaignSpec::new(rig, a.effects.clone(), a.seed);
    spec.rig_spread = a.rig_spread;
    spec.generator = generator;
    // Checked here too, so that the message names the rig as given (a file's path).
    generator.validate(&spec.rig, &a.rig, spec.effects.as_deref())?;
    spec.timing = LoggerTiming {
        jitter_s: a.jitter_s,
        latency_s: a.latency_s,
        slow: (a.slow_signal != "none").then(|| SlowSignal {
            column: a.slow_signal.clone(),
            divisor: a.slow_divisor,
        }),
    };
    if let Some(r) = &a.runs {
        spec.runs = CampaignSpec::parse_runs(r)?;
    }
    let started = Instant::now();
    let campaign = write_campaign_dir(&spec, &a.out, a.format.into())
        .with_context(|| format!("generating the campaign in {}", a.out.display()))?;
    let elapsed_s = started.elapsed().as_secs_f64();
    let truth = campaign.truth;
    let truth_path = match &a.truth_out {
        Some(p) => p.clone(),
        None => {
            let parent = a
                .out
                .parent()
                .filter(|p| !p.as_os_str().is_empty())
                .unwrap_or(Path::new("."));
            let name = a.out.file_name().unwrap_or_default().to_string_lossy();
            parent.join(format!("{name}.truth.json"))
        }
    };
    if let Some(p) = truth_path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(p).with_context(|| format!("creating {}", p.display()))?;
    }
    write_truth(&truth, &truth_path).context("writing the truth file")?;
    let bytes: u64 = truth
        .runs
        .iter()
        .filter_map(|r| std::fs::metadata(&r.file).ok())
        .map(|m| m.len())
        .sum();
    if a.json {
        return print_json(&json!({
            "out": a.out.display().to_string(),
            "truth": truth_path.display().to_string(),
            "runs": truth.runs.len(),
            "effects": truth.effects_on,
            "seed": a.seed,
            "generator": truth.generator,
            "rig_spread": a.rig_spread,
            "format": flexarm_datasets::Format::from(a.format),
            "bytes": bytes,
            "elapsed_s": elapsed_s,
        }));
    }
    println!(
        "wrote {} runs ({bytes} bytes, {} generator) to {} in {elapsed_s:.2} s (effects: {}); \
         truth in {}",
        truth.runs.len(),
        truth.generator,
        a.out.display(),
        if truth.effects_on.is_empty() {
            "none".to_string()
        } else {
            truth.effects_on.join(", ")
        },
        truth_path.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Debug, clap::Parser)]
    struct Cli {
        #[command(subcommand)]
        sub: Sub,
    }

    fn generate_args(extra: &[&str]) -> GenerateArgs {
        let mut argv = vec!["flexarm", "generate", "--out", "x"];
        argv.extend_from_slice(extra);
        match Cli::try_parse_from(argv).unwrap().sub {
            Sub::Generate(a) => a,
            Sub::Regress(_) => unreachable!(),
        }
    }

    #[test]
    fn generator_options() {
        assert_eq!(generate_args(&[]).generator().unwrap(), Generator::Modal);
        assert_eq!(
            generate_args(&["--generator", "fe"]).generator().unwrap(),
            Generator::Fe {
                elements: 12,
                modes: None
            }
        );
        assert_eq!(
            generate_args(&[
                "--generator",
                "fe",
                "--fe-elements",
                "40",
                "--fe-modes",
                "3"
            ])
            .generator()
            .unwrap(),
            Generator::Fe {
                elements: 40,
                modes: Some(3)
            }
        );
        for (flag, v) in [("--fe-modes", "2"), ("--fe-elements", "8")] {
            let e = generate_args(&[flag, v])
                .generator()
                .unwrap_err()
                .to_string();
            assert!(e.contains("contradictory") && e.contains(flag), "{e}");
        }
        assert!(
            Cli::try_parse_from(["flexarm", "generate", "--out", "x", "--generator", "x"]).is_err()
        );
        assert!(generate_args(&["--rig-spread"]).rig_spread);
    }
}
