//! `flexarm inspect FILE [--profile P] [--json]`.

use std::io::Write;
use std::path::PathBuf;

/// Arguments of `flexarm inspect`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The file to describe (CSV, text log, MCAP, MATLAB MAT-file, Parquet, Arrow IPC).
    pub file: PathBuf,
    /// Source profile (TOML) for text logs not in flexarm's CSV form, or for the variables of
    /// a MAT-file.
    #[arg(long)]
    pub profile: Option<PathBuf>,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

/// Run the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    let profile = args
        .profile
        .as_deref()
        .map(flexarm_ingest::SourceProfile::load)
        .transpose()?;
    // the library's errors already name the file and the place
    let report = flexarm_ingest::inspect::inspect(&args.file, profile.as_ref())?;
    // write, not print!: a closed pipe (`| head`) is an error to report, not a panic
    let mut out = std::io::stdout().lock();
    if args.json {
        writeln!(out, "{}", serde_json::to_string(&report)?)?;
    } else {
        write!(out, "{}", report.to_text())?;
    }
    Ok(())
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
    fn parses_flags() {
        let c = Cli::try_parse_from(["x", "a.mcap", "--json"]).unwrap();
        assert!(c.args.json);
        assert_eq!(c.args.file, PathBuf::from("a.mcap"));
        assert!(Cli::try_parse_from(["x"]).is_err());
    }
}
