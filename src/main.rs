//! The `flexarm` binary: parses arguments, calls `commands::<name>::run`, picks the exit code.

mod commands;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "flexarm",
    version,
    about = "Force-control experiments on elastic robot arms"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Read run files (CSV, MCAP, foreign logs) into canonical run tables (Parquet or Arrow IPC).
    Ingest(commands::ingest::Args),
    /// Show what a file holds: topics or columns, types, counts, rates, time span, gaps, metadata.
    Inspect(commands::inspect::Args),
}

fn main() {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Ingest(args) => commands::ingest::run(args),
        Command::Inspect(args) => commands::inspect::run(args),
    };
    if let Err(err) = result {
        eprintln!("flexarm: error: {err:#}");
        std::process::exit(1);
    }
}
