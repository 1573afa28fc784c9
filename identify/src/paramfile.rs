//! The fitted-parameter file (JSON): everything needed to rebuild the fitted model (rig,
//! mode source, effects with their magnitudes, every parameter) plus provenance (input files
//! with FNV-1a 64 hashes, flexarm version, settings, fit status and quality).
//! Read by `simulate --params` and `stability --params`.

use crate::error::{IdentifyError, Result};
use crate::fit::{FitResult, FitSettings};
use flexarm_simulate::{ArmModel, Effects, ModeSource, ParamSet, Rig};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// Format tag of the file.
pub const FORMAT: &str = "flexarm-params/1";

/// One input file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InputFile {
    /// Path as given.
    pub path: String,
    /// FNV-1a 64-bit hash of the bytes, hex.
    pub fnv1a64: String,
    /// Size in bytes.
    pub bytes: u64,
}

/// The parameter file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParamFile {
    /// [`FORMAT`].
    pub format: String,
    /// Rig name (`paper`, `rigid`) or rig file path.
    pub rig: String,
    /// `table` or `solve`.
    pub modes: String,
    /// Effect names that are on.
    pub effects: Vec<String>,
    /// The effect magnitudes as fitted.
    pub effect_values: Effects,
    /// Every parameter (name → value, SI).
    pub params: BTreeMap<String, f64>,
    /// 95 % intervals of the identifiable free parameters.
    pub intervals_95: BTreeMap<String, [f64; 2]>,
    /// Free parameters the data did not determine.
    pub non_identifiable: Vec<String>,
    /// Fit status.
    pub status: String,
    /// Fit %.
    pub fit_percent: f64,
    /// Provenance: flexarm version.
    pub flexarm_version: String,
    /// Provenance: input files.
    pub inputs: Vec<InputFile>,
    /// Provenance: settings.
    pub settings: FitSettings,
}

/// FNV-1a 64 of a byte string.
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= *b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

impl ParamFile {
    /// Builds the file of a fit of `model` (rig `rig_name`, `modes`) to `inputs`.
    pub fn from_fit(
        rig_name: &str,
        modes: &str,
        model: &ArmModel,
        fit: &FitResult,
        settings: &FitSettings,
        inputs: &[&Path],
    ) -> Result<ParamFile> {
        let fitted = model.with_params(&fit.params)?;
        let mut files = Vec::new();
        for p in inputs {
            let bytes = std::fs::read(p).map_err(|e| IdentifyError::Input {
                path: p.display().to_string(),
                message: e.to_string(),
            })?;
            files.push(InputFile {
                path: p.display().to_string(),
                fnv1a64: format!("{:016x}", fnv1a64(&bytes)),
                bytes: bytes.len() as u64,
            });
        }
        Ok(ParamFile {
            format: FORMAT.into(),
            rig: rig_name.into(),
            modes: modes.into(),
            effects: fitted
                .effects
                .names()
                .iter()
                .map(|s| s.to_string())
                .collect(),
            effect_values: fitted.effects.clone(),
            params: fit.params.to_map(),
            intervals_95: fit.intervals_map(),
            non_identifiable: fit.non_identifiable.clone(),
            status: serde_json::to_value(fit.status)
                .ok()
                .and_then(|v| v.as_str().map(str::to_string))
                .unwrap_or_default(),
            fit_percent: fit.fit_percent,
            flexarm_version: env!("CARGO_PKG_VERSION").into(),
            inputs: files,
            settings: settings.clone(),
        })
    }

    /// Writes the file whole or not at all (temporary file + rename).
    pub fn write(&self, path: &Path) -> Result<()> {
        let text = serde_json::to_string_pretty(self).map_err(|e| IdentifyError::ParamFile {
            path: path.display().to_string(),
            key: "".into(),
            reason: e.to_string(),
        })?;
        flexarm_ingest::write_bytes_atomic(path, (text + "\n").as_bytes()).map_err(|e| {
            IdentifyError::Input {
                path: path.display().to_string(),
                message: e.to_string(),
            }
        })
    }

    /// Reads and checks a parameter file.
    pub fn read(path: &Path) -> Result<ParamFile> {
        let text = std::fs::read_to_string(path).map_err(|e| IdentifyError::Input {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        let f: ParamFile = serde_json::from_str(&text).map_err(|e| IdentifyError::ParamFile {
            path: path.display().to_string(),
            key: format!("line {} column {}", e.line(), e.column()),
            reason: e.to_string(),
        })?;
        if f.format != FORMAT {
            return Err(IdentifyError::ParamFile {
                path: path.display().to_string(),
                key: "format".into(),
                reason: format!("`{}` (want `{FORMAT}`)", f.format),
            });
        }
        Ok(f)
    }

    /// Rebuilds the fitted model: the rig, its modes, the effects, then every parameter.
    pub fn model(&self, origin: &Path) -> Result<ArmModel> {
        let bad = |key: &str, reason: String| IdentifyError::ParamFile {
            path: origin.display().to_string(),
            key: key.into(),
            reason,
        };
        let rig = Rig::load(&self.rig).map_err(|e| bad("rig", e.to_string()))?;
        let source = match self.modes.as_str() {
            "table" => ModeSource::Table,
            "solve" => ModeSource::Solve,
            other => return Err(bad("modes", format!("`{other}` (want table or solve)"))),
        };
        let base = ArmModel::from_rig(&rig, source, None).map_err(|e| bad("rig", e.to_string()))?;
        let m = base
            .with_effects(&rig, self.effect_values.clone())
            .map_err(|e| bad("effect_values", e.to_string()))?;
        let mut p: ParamSet = m.params();
        // The fitted values are starts in their own right: bounds are placed around each
        // (a fit of a rig far from the rig file's scale reads back), and stated bounds of
        // the rig file still hold.
        for (k, v) in &self.params {
            p.set_start(k, *v)
                .map_err(|e| bad(&format!("params.{k}"), e.to_string()))?;
        }
        m.with_params(&p).map_err(|e| bad("params", e.to_string()))
    }
}
