//! `flexarm datasets generate`: a synthetic campaign with a separate truth file (issue 3).

use super::print_json;
use crate::runfile::{write_run, Column};
use anyhow::{bail, Context, Result};
use flexarm_datasets::{generate, write_truth, CampaignSpec, RunWriter};
use flexarm_simulate::Rig;
use serde_json::json;
use std::path::{Path, PathBuf};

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
}

/// `--format`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// CSV of run-format.md.
    Csv,
    /// MCAP with ROS 2 (CDR) messages.
    McapRos2,
    /// MCAP with JSON messages.
    McapJson,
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
    /// Logged timestamp jitter (standard deviation) in s.
    #[arg(long, default_value_t = 20e-6)]
    pub jitter_s: f64,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

struct CsvDir {
    dir: PathBuf,
}

impl RunWriter for CsvDir {
    fn write_run(
        &mut self,
        run_id: &str,
        metadata: &[(String, String)],
        columns: &[(&str, &[f64])],
    ) -> std::result::Result<PathBuf, String> {
        let path = self.dir.join(format!("{run_id}.csv"));
        let cols: Vec<Column<'_>> = columns
            .iter()
            .map(|(n, v)| Column { name: n, values: v })
            .collect();
        write_run(&path, metadata, &cols).map_err(|e| format!("{e:#}"))?;
        Ok(path)
    }
}

/// Runs the command.
pub fn run(args: Args) -> Result<()> {
    let Sub::Generate(a) = args.command;
    if a.format != Format::Csv {
        bail!(
            "--format {:?}: MCAP campaigns need the ingest crate's MCAP writer, which this build does not include yet; use --format csv",
            a.format
        );
    }
    if a.out.exists()
        && std::fs::read_dir(&a.out)
            .with_context(|| format!("reading {}", a.out.display()))?
            .next()
            .is_some()
    {
        bail!(
            "{}: exists and is not empty; choose a new folder",
            a.out.display()
        );
    }
    let rig = Rig::load(&a.rig).with_context(|| format!("loading rig `{}`", a.rig))?;
    let mut spec = CampaignSpec::new(rig, a.effects.clone(), a.seed);
    spec.jitter_s = a.jitter_s;
    if let Some(r) = &a.runs {
        spec.runs = CampaignSpec::parse_runs(r)?;
    }
    // Whole or nothing: build the campaign in a temporary sibling folder, then rename.
    let parent = a
        .out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
    let name = a
        .out
        .file_name()
        .context("--out has no folder name")?
        .to_string_lossy()
        .to_string();
    let tmp = parent.join(format!(".{name}.tmp{}", std::process::id()));
    std::fs::create_dir_all(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
    let mut w = CsvDir { dir: tmp.clone() };
    let campaign = match generate(&spec, &mut w) {
        Ok(c) => c,
        Err(e) => {
            let _ = std::fs::remove_dir_all(&tmp);
            return Err(e).context("generating the campaign");
        }
    };
    if a.out.exists() {
        std::fs::remove_dir(&a.out)
            .with_context(|| format!("replacing empty {}", a.out.display()))?;
    }
    std::fs::rename(&tmp, &a.out)
        .with_context(|| format!("moving {} to {}", tmp.display(), a.out.display()))?;
    let mut truth = campaign.truth;
    for r in truth.runs.iter_mut() {
        let file = Path::new(&r.file)
            .file_name()
            .map(|f| a.out.join(f))
            .unwrap_or_default();
        r.file = file.display().to_string();
    }
    let truth_path = a
        .truth_out
        .clone()
        .unwrap_or_else(|| parent.join(format!("{name}.truth.json")));
    write_truth(&truth, &truth_path)
        .map_err(anyhow::Error::msg)
        .context("writing the truth file")?;
    if a.json {
        return print_json(&json!({
            "out": a.out.display().to_string(),
            "truth": truth_path.display().to_string(),
            "runs": truth.runs.len(),
            "effects": truth.effects_on,
            "seed": a.seed,
        }));
    }
    println!(
        "wrote {} runs to {} (effects: {}); truth in {}",
        truth.runs.len(),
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
