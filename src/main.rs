//! The `flexarm` binary: parses arguments, calls `commands::<name>::run`, picks the exit code.

mod commands;
mod figures;
mod heatmap;
mod pipeline;
mod svg;

use clap::{Parser, Subcommand};

/// Identify, diagnose and replay force-controlled elastic robot arms.
#[derive(Debug, Parser)]
#[command(name = "flexarm", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// The main job: the seed paper's rig end to end on built-in data (writes flexarm-demo/).
    Demo(commands::demo::Args),
    /// The assumed-mode model of a rig: modal data, locked and free models, Eq. 8 matrices.
    Model(commands::model::Args),
    /// Critical force gain K_f for a K_v, closed-loop poles, K_f × K_v sweeps.
    Stability(commands::stability::Args),
    /// Simulates one run (closed loop Eq. 9 or an open-loop profile) and writes it.
    Simulate(commands::simulate::Args),
    /// Read run files (CSV, MCAP, foreign logs) into canonical run tables (Parquet or Arrow IPC).
    Ingest(commands::ingest::Args),
    /// Show what a file holds: topics or columns, types, counts, rates, time span, gaps, metadata.
    Inspect(commands::inspect::Args),
    /// Synthetic campaigns with known hidden effects.
    Datasets(commands::datasets::Args),
    /// Frequency response (H1, or instrumental variable in closed loop) and resonances between two columns of runs.
    Spectrum(commands::spectrum::Args),
    /// Identifies a closed-loop run's discrete controller u = C(z)(r - y) from its logs.
    Controller(commands::controller::Args),
    /// Fits the model to a campaign (output error, all runs at once).
    Identify(commands::identify::Args),
    /// Finds what the locked-contact model gets wrong, names the causes, extends the model, measures the gain.
    Diagnose(commands::diagnose::Args),
    /// Batch: every campaign of a config through ingest → identify → stability, with
    /// parameter files, reports, replay MCAPs and a summary (skips unchanged work).
    Pipeline(commands::pipeline::Args),
}

fn main() {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Demo(a) => commands::demo::run(a),
        Command::Model(a) => commands::model::run(a),
        Command::Stability(a) => commands::stability::run(a),
        Command::Simulate(a) => commands::simulate::run(a),
        Command::Ingest(args) => commands::ingest::run(args),
        Command::Inspect(args) => commands::inspect::run(args),
        Command::Datasets(a) => commands::datasets::run(a),
        Command::Spectrum(args) => commands::spectrum::run(args),
        Command::Controller(a) => commands::controller::run(a),
        Command::Identify(a) => commands::identify::run(a),
        Command::Diagnose(a) => commands::diagnose::run(a),
        Command::Pipeline(a) => commands::pipeline::run(a),
    };
    if let Err(err) = result {
        eprintln!("flexarm: error: {err:#}");
        std::process::exit(1);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_contract_flags() {
        let c = Cli::try_parse_from([
            "flexarm",
            "stability",
            "--rig",
            "paper",
            "--modes",
            "table",
            "--kv",
            "0.05",
            "--json",
        ])
        .unwrap();
        assert!(matches!(c.command, Command::Stability(a) if a.kv == 0.05 && a.json));
        let c = Cli::try_parse_from([
            "flexarm",
            "simulate",
            "--law",
            "hold-then-close",
            "--preload-nm",
            "0.5",
            "--switch-time-s",
            "2",
            "--kf",
            "0.04",
            "--kv",
            "0.05",
            "--fd",
            "1",
            "--duration-s",
            "4",
        ])
        .unwrap();
        assert!(
            matches!(c.command, Command::Simulate(a) if a.preload_nm == 0.5 && a.switch_time_s == 2.0)
        );
        assert!(Cli::try_parse_from(["flexarm", "model", "--modes", "guess"]).is_err());
    }
}
