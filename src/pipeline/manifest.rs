//! The per-campaign manifest (`<out>/<campaign>/manifest.json`): the inputs with their hashes
//! and, per stage, the key its outputs were made with (a hash of the inputs, the settings and
//! the upstream stages' keys), the files it wrote and its result. A stage whose key and files
//! are unchanged is skipped on the next run.
//!
//! Commit protocol (a run killed at any point leaves no half-written file): a stage writes
//! into `.staging-<stage>/`, which is renamed over `<stage>/` once complete; only then is the
//! manifest rewritten (temporary file + rename). A kill between the two leaves a stage whose
//! manifest entry has the old key: it runs again. Leftover staging folders are removed at
//! the start of the next run.

use anyhow::{Context, Result};
use flexarm_identify::paramfile::fnv1a64;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::Path;

/// Format tag of the manifest.
pub const FORMAT: &str = "flexarm-pipeline-manifest/1";

/// One input file.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Input {
    /// Path as resolved from the config.
    pub path: String,
    /// FNV-1a 64 of the bytes, hex.
    pub fnv1a64: String,
    /// Size in bytes.
    pub bytes: u64,
}

/// One file a stage wrote (relative to its folder).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Output {
    /// Path relative to the stage folder.
    pub file: String,
    /// Size in bytes.
    pub bytes: u64,
}

/// What happened to a stage in the last run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Action {
    /// Ran and committed its outputs.
    Ran,
    /// Key and outputs unchanged: not run.
    Skipped,
    /// Ran and failed (error recorded).
    Failed,
}

/// A stage's record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StageRecord {
    /// Hash of inputs, settings and upstream keys, hex.
    pub key: String,
    /// `done` or `failed`.
    pub status: String,
    /// Files written (empty when failed).
    pub outputs: Vec<Output>,
    /// The stage's result (what the summary and the report are built from).
    pub result: Value,
    /// Error chain when failed.
    pub error: Option<String>,
    /// Wall time of the run that made it, s.
    pub elapsed_s: f64,
}

/// The manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// [`FORMAT`].
    pub format: String,
    /// Campaign name.
    pub campaign: String,
    /// The inputs of the last run.
    pub inputs: Vec<Input>,
    /// Stage records by stage name.
    pub stages: BTreeMap<String, StageRecord>,
    /// What each stage did in the last run, in order.
    pub last_run: Vec<(String, Action)>,
    /// flexarm version of the last run.
    pub flexarm_version: String,
}

impl Manifest {
    /// An empty manifest.
    pub fn new(campaign: &str) -> Manifest {
        Manifest {
            format: FORMAT.into(),
            campaign: campaign.into(),
            inputs: Vec::new(),
            stages: BTreeMap::new(),
            last_run: Vec::new(),
            flexarm_version: env!("CARGO_PKG_VERSION").into(),
        }
    }

    /// Reads a manifest; a missing, unreadable or foreign file gives `None` (everything
    /// runs again, which is always safe).
    pub fn read(path: &Path) -> Option<Manifest> {
        let text = std::fs::read_to_string(path).ok()?;
        let m: Manifest = serde_json::from_str(&text).ok()?;
        (m.format == FORMAT).then_some(m)
    }

    /// Writes the manifest whole or not at all.
    pub fn write(&self, path: &Path) -> Result<()> {
        let text = serde_json::to_string_pretty(self)?;
        write_file(path, text.as_bytes())
    }
}

/// Writes bytes whole or not at all, with the mode the umask asks for
/// ([`flexarm_ingest::write_bytes_atomic`]).
pub fn write_file(path: &Path, bytes: &[u8]) -> Result<()> {
    flexarm_ingest::write_bytes_atomic(path, bytes)
        .with_context(|| format!("writing {}", path.display()))
}

/// Hashes an input file.
pub fn hash_input(path: &Path) -> Result<Input> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    Ok(Input {
        path: path.display().to_string(),
        fnv1a64: format!("{:016x}", fnv1a64(&bytes)),
        bytes: bytes.len() as u64,
    })
}

/// Hex FNV-1a 64 of the JSON text of `parts`.
pub fn key_of(parts: &Value) -> String {
    format!("{:016x}", fnv1a64(parts.to_string().as_bytes()))
}

/// Every file under `dir`, relative, sorted.
pub fn list_outputs(dir: &Path) -> Result<Vec<Output>> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).with_context(|| format!("listing {}", d.display()))? {
            let e = e?;
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p
                    .strip_prefix(dir)
                    .unwrap_or(&p)
                    .to_string_lossy()
                    .into_owned();
                out.push(Output {
                    file: rel,
                    bytes: e.metadata()?.len(),
                });
            }
        }
    }
    out.sort_by(|a, b| a.file.cmp(&b.file));
    Ok(out)
}

/// Whether every recorded output of a stage is present with its size.
pub fn outputs_intact(dir: &Path, outputs: &[Output]) -> bool {
    outputs.iter().all(|o| {
        std::fs::metadata(dir.join(&o.file))
            .map(|m| m.is_file() && m.len() == o.bytes)
            .unwrap_or(false)
    })
}

/// Replaces `dest` by the complete folder `staging` (rename; the old folder is moved aside
/// first and removed after; see [`flexarm_ingest::replace_dir`]).
pub fn commit_dir(staging: &Path, dest: &Path) -> Result<()> {
    flexarm_ingest::replace_dir(staging, dest).with_context(|| {
        format!(
            "putting {} in place of {}",
            staging.display(),
            dest.display()
        )
    })
}

/// Removes staging and set-aside folders a killed run left in a campaign folder.
pub fn clean_leftovers(dir: &Path) -> Result<()> {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return Ok(());
    };
    for e in rd.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let p = e.path();
        if name.starts_with(".staging-") || name.starts_with(".old-") {
            if p.is_dir() {
                std::fs::remove_dir_all(&p)
            } else {
                std::fs::remove_file(&p)
            }
            .with_context(|| format!("removing leftover {}", p.display()))?;
        } else if name.starts_with(".flexarm-tmp-") {
            let _ = std::fs::remove_file(&p);
        }
    }
    Ok(())
}
