//! `flexarm ingest RUN_FILE... --out OUT`: canonical run tables as Parquet or Arrow IPC.
//!
//! With one input and an `OUT` ending in `.parquet` or `.arrow`, `OUT` is the output file.
//! Otherwise `OUT` is a folder (created if needed) and each run is written there as
//! `<input stem>.<format>`; runs split at gaps get `-seg<k>` appended. Every input is read and
//! checked before anything is written, and each output is written to a temporary file and
//! renamed, so a bad input leaves no output behind.

use anyhow::{bail, Context};
use flexarm_ingest::{
    read_run_segments, ReadOptions, RunTable, SourceProfile, TableFormat, TopicMap,
};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Output table format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// Apache Parquet.
    Parquet,
    /// Arrow IPC file.
    Arrow,
}

/// Arguments of `flexarm ingest`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Run files: CSV, MCAP, Parquet/Arrow run tables, or text logs with --profile.
    #[arg(required = true)]
    pub runs: Vec<PathBuf>,
    /// Output file (one input) or folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Output format when OUT is a folder.
    #[arg(long, value_enum, default_value = "parquet")]
    pub format: Format,
    /// Remap a role's MCAP topic, e.g. `--topic force=/ft_sensor/wrench` (repeatable).
    #[arg(long = "topic", value_name = "ROLE=/TOPIC", value_parser = parse_topic)]
    pub topics: Vec<(flexarm_ingest::Role, String)>,
    /// Read a truncated MCAP up to its last whole record (metadata `truncated: true`).
    #[arg(long)]
    pub allow_truncated: bool,
    /// Split a run at alignment gaps instead of refusing it.
    #[arg(long)]
    pub split_gaps: bool,
    /// Largest alignment reach, seconds (default 1.5 command periods).
    #[arg(long)]
    pub gap_tolerance_s: Option<f64>,
    /// Source profile (TOML) for text logs not in flexarm's CSV form.
    #[arg(long)]
    pub profile: Option<PathBuf>,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

fn parse_topic(s: &str) -> Result<(flexarm_ingest::Role, String), String> {
    TopicMap::parse_assignment(s)
}

#[derive(Debug, Serialize)]
struct RunReport {
    input: String,
    output: String,
    run_id: Option<String>,
    samples: usize,
    duration_s: f64,
    sample_period_s: Option<f64>,
    signals: Vec<String>,
    extra_signals: Vec<String>,
    align_max_reach_s: Option<f64>,
    truncated: bool,
}

/// Run the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    let mut opts = ReadOptions::default();
    for (role, topic) in &args.topics {
        opts.mcap.topics.set(*role, topic.clone());
    }
    opts.mcap.allow_truncated = args.allow_truncated;
    opts.mcap.split_gaps = args.split_gaps;
    opts.mcap.gap_tolerance_s = args.gap_tolerance_s;
    if let Some(p) = &args.profile {
        opts.profile = Some(SourceProfile::load(p)?);
    }
    let single_file =
        TableFormat::from_path(&args.out).filter(|_| args.runs.len() == 1 && !args.out.is_dir());
    let ext = match args.format {
        Format::Parquet => "parquet",
        Format::Arrow => "arrow",
    };
    // read and check everything first: a bad input leaves no output at all
    let mut planned: Vec<(PathBuf, PathBuf, RunTable)> = Vec::new();
    for input in &args.runs {
        // the library's errors already name the file and the place
        let runs = read_run_segments(input, &opts)?;
        let n = runs.len();
        for (k, run) in runs.into_iter().enumerate() {
            let suffix = if n > 1 {
                format!("-seg{}", k + 1)
            } else {
                String::new()
            };
            let out = match single_file {
                Some(_) if n == 1 => args.out.clone(),
                Some(_) => with_suffix(&args.out, &suffix),
                None => {
                    let stem = input.file_stem().and_then(|s| s.to_str()).unwrap_or("run");
                    args.out.join(format!("{stem}{suffix}.{ext}"))
                }
            };
            if planned.iter().any(|(_, o, _)| *o == out) {
                bail!(
                    "two runs would be written to {} (inputs with the same name?)",
                    out.display()
                );
            }
            planned.push((input.clone(), out, run));
        }
    }
    if single_file.is_none() {
        std::fs::create_dir_all(&args.out)
            .with_context(|| format!("cannot create {}", args.out.display()))?;
    }
    let mut reports = Vec::new();
    for (input, out, run) in &planned {
        flexarm_ingest::write_table(run, out)?;
        reports.push(RunReport {
            input: input.display().to_string(),
            output: out.display().to_string(),
            run_id: run.run_id().map(str::to_string),
            samples: run.len(),
            duration_s: run.duration_s(),
            sample_period_s: run.sample_period_s(),
            signals: run.roles().iter().map(|r| r.column().to_string()).collect(),
            extra_signals: run.extra_columns(),
            align_max_reach_s: run.meta_f64("align_max_reach_s"),
            truncated: run.metadata().get("truncated").is_some_and(|v| v == "true"),
        });
    }
    if args.json {
        use std::io::Write;
        writeln!(
            std::io::stdout().lock(),
            "{}",
            serde_json::json!({ "runs": reports })
        )?;
    } else {
        for r in &reports {
            eprintln!(
                "{} -> {}: {} samples, {:.3} s, signals {}{}",
                r.input,
                r.output,
                r.samples,
                r.duration_s,
                r.signals.join(","),
                if r.truncated {
                    " (TRUNCATED input: intact part only)"
                } else {
                    ""
                }
            );
        }
    }
    Ok(())
}

fn with_suffix(path: &Path, suffix: &str) -> PathBuf {
    let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or("run");
    let ext = path
        .extension()
        .and_then(|s| s.to_str())
        .unwrap_or("parquet");
    path.with_file_name(format!("{stem}{suffix}.{ext}"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        args: Args,
    }

    #[test]
    fn parses_topic_remaps_and_flags() {
        let c = Cli::try_parse_from([
            "x",
            "a.mcap",
            "b.csv",
            "--out",
            "o",
            "--topic",
            "force=/ft/wrench",
            "--allow-truncated",
            "--split-gaps",
            "--gap-tolerance-s",
            "0.002",
        ])
        .unwrap();
        assert_eq!(c.args.runs.len(), 2);
        assert_eq!(
            c.args.topics,
            vec![(flexarm_ingest::Role::Force, "/ft/wrench".to_string())]
        );
        assert!(c.args.allow_truncated && c.args.split_gaps);
        assert_eq!(c.args.gap_tolerance_s, Some(0.002));
        assert!(Cli::try_parse_from(["x", "a.mcap", "--out", "o", "--topic", "forse=/x"]).is_err());
        assert!(Cli::try_parse_from(["x", "--out", "o"]).is_err());
    }
}
