//! One module per subcommand; each exposes `Args` (clap) and `run(args) -> anyhow::Result<()>`.

pub mod controller;
pub mod datasets;
pub mod demo;
pub mod diagnose;
mod free_list;
pub mod identify;
pub mod ingest;
pub mod inspect;
pub mod model;
pub mod pipeline;
pub mod simulate;
pub mod spectrum;
pub mod stability;

use anyhow::{Context, Result};
use flexarm_simulate::{ArmModel, ModeSource, Rig};

/// `--modes table|solve`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Modes {
    /// The rig's tabulated modal data (Table 2 for `paper`).
    Table,
    /// Solve Eq. 2 from beam and hub.
    Solve,
}

/// `--rig`, `--modes`, `--n-modes`: which rig and which modal data (model, simulate, stability).
#[derive(Debug, Clone, clap::Args)]
pub struct RigArgs {
    /// Built-in rig (`paper`, `rigid`) or a TOML rig file.
    #[arg(long, default_value = "paper")]
    pub rig: String,
    /// Modal data: the rig's table or solved from Eq. 2 (default: table when the rig has one).
    #[arg(long, value_enum)]
    pub modes: Option<Modes>,
    /// Number of modes (default: the table's, or 2 when solving).
    #[arg(long)]
    pub n_modes: Option<usize>,
}

impl RigArgs {
    /// Loads the rig and builds its model.
    pub fn load(&self) -> Result<(Rig, ArmModel)> {
        load_model(&self.rig, self.modes, self.n_modes)
    }

    /// The model of a fitted parameter file (`--params`) when given, else of the rig.
    pub fn load_or_fitted(&self, params: Option<&std::path::Path>) -> Result<(Rig, ArmModel)> {
        let Some(p) = params else {
            return self.load();
        };
        let f = read_param_file(p)?;
        let m = f.model(p)?;
        let rig = Rig::load(&f.rig)
            .with_context(|| format!("{}: loading rig `{}`", p.display(), f.rig))?;
        Ok((rig, m))
    }
}

/// Reads a fitted parameter file, JSON or (by the `.toml` extension) TOML.
pub fn read_param_file(p: &std::path::Path) -> Result<flexarm_identify::paramfile::ParamFile> {
    use flexarm_identify::paramfile::{ParamFile, FORMAT};
    if p.extension().is_some_and(|e| e == "toml") {
        let text =
            std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
        let f: ParamFile = toml::from_str(&text)
            .map_err(|e| anyhow::anyhow!("{}: {}", p.display(), e.message()))?;
        if f.format != FORMAT {
            anyhow::bail!(
                "{}: key `format`: `{}` (want `{FORMAT}`)",
                p.display(),
                f.format
            );
        }
        return Ok(f);
    }
    Ok(ParamFile::read(p)?)
}

/// Loads a rig by name or file and builds its model.
pub fn load_model(
    rig: &str,
    modes: Option<Modes>,
    n_modes: Option<usize>,
) -> Result<(Rig, ArmModel)> {
    let rig = Rig::load(rig).with_context(|| format!("loading rig `{rig}`"))?;
    let source = match modes {
        Some(Modes::Table) => ModeSource::Table,
        Some(Modes::Solve) => ModeSource::Solve,
        None if rig.modal_table.is_some() => ModeSource::Table,
        None => ModeSource::Solve,
    };
    let model = ArmModel::from_rig(&rig, source, n_modes)
        .with_context(|| format!("building the model of rig `{}`", rig.name))?;
    Ok((rig, model))
}

/// Prints one JSON object on stdout.
pub fn print_json(v: &serde_json::Value) -> Result<()> {
    println!("{}", serde_json::to_string(v)?);
    Ok(())
}
