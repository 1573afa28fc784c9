//! `flexarm pipeline CONFIG.toml [--shard I/N] [--quiet] [--jobs N] [--json]`: every campaign
//! of the config through its stages (docs/pipeline.md). Exit status: non-zero when the config
//! or the output folder is unusable, and when campaigns failed as the config's `fail_on`
//! says (`any`, the default; `all`; `never`).

use super::print_json;
use crate::pipeline::{self, config::FailOn, RunOptions, Shard};
use anyhow::{bail, Result};
use serde_json::json;
use std::path::PathBuf;

/// Arguments of `flexarm pipeline`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The pipeline config (TOML; docs/pipeline.md).
    pub config: PathBuf,
    /// Run only the campaigns whose name hashes to I modulo N (a job array's share).
    #[arg(long, value_parser = Shard::parse)]
    pub shard: Option<Shard>,
    /// No progress bars.
    #[arg(long, short)]
    pub quiet: bool,
    /// Worker threads (default: the config's `jobs`, else every core).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Print one JSON object (the summary rows and what ran) instead of the table.
    #[arg(long)]
    pub json: bool,
}

/// Runs the command.
pub fn run(args: Args) -> Result<()> {
    if args.jobs == Some(0) {
        bail!("--jobs must be ≥ 1");
    }
    let loaded = pipeline::config::load(&args.config)?;
    let r = pipeline::run(
        &loaded,
        &RunOptions {
            shard: args.shard,
            quiet: args.quiet || args.json,
            jobs: args.jobs,
        },
    )?;
    let failed = r.failed();
    if args.json {
        print_json(&json!({
            "campaigns": r.outcomes.len(),
            "total_campaigns": r.total_campaigns,
            "failed": failed,
            "summary": r.rows,
            "files": r.summary_files.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
            "stages": r.outcomes.iter().map(|o| json!({"campaign": o.name,
                "stages": o.stages.iter().map(|(n, a, t)| json!({"stage": n, "action": a, "elapsed_s": t})).collect::<Vec<_>>()})).collect::<Vec<_>>(),
            "elapsed_s": r.elapsed_s,
        }))?;
    } else {
        print!("{}", r.table_text);
        eprintln!(
            "{} campaigns ({} failed) in {:.1} s; summary in {}",
            r.outcomes.len(),
            failed,
            r.elapsed_s,
            r.summary_files
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    let fail = match loaded.config.fail_on {
        FailOn::Any => failed > 0,
        FailOn::All => failed > 0 && failed == r.outcomes.len(),
        FailOn::Never => false,
    };
    if fail {
        bail!(
            "{failed} of {} campaigns failed (see the summary; `fail_on = \"never\"` in {} keeps the exit status 0)",
            r.outcomes.len(),
            args.config.display()
        );
    }
    Ok(())
}
