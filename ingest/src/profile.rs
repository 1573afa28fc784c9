//! Source profiles: a small TOML file that says how to read a log that is not in flexarm's own
//! form (delimiter, comment prefix, where the column names are, the time column, and which
//! column feeds which role with what scale and offset, or through a signal-chain constant).
//!
//! ```toml
//! name = "krauss-slfr"
//! delimiter = "\t"
//! comment_prefix = "#"
//! header_comment_line = 2      # names on the 2nd comment line (or: columns = [...], or neither: first row)
//! time_column = "t"
//! time_scale = 1.0             # file unit -> s
//! keep_unmapped = true         # other numeric columns become extra signals
//! [metadata]
//! rig = "krauss-slfr"
//! [[map]]
//! column = "v"
//! role = "tau_cmd"             # or `name = "..."` for an extra signal
//! scale = 1.0                  # SI = scale * (value + offset)... see `Mapping`
//! offset = 0.0
//! ```

use crate::csv::{parse_text, HeaderSpec, TextOptions};
use crate::error::{io_err, IngestError, Place, Result};
use crate::signal::{Role, SignalChain};
use crate::table::{check_time, validate_metadata, Metadata, RunTable, SignalRule};
use serde::Deserialize;
use std::path::Path;

/// One column → signal mapping: `value_si = scale · raw + offset`, or, with `chain = true`,
/// `value_si = factor(role) · raw + offset` with the signal-chain factor of the role.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mapping {
    /// Column name in the file.
    pub column: String,
    /// Canonical role (one of `tau_cmd`, `theta`, ...), or absent when `name` is given.
    pub role: Option<Role>,
    /// Name of an extra signal (when not a canonical role).
    pub name: Option<String>,
    /// Multiplier to SI (default 1).
    #[serde(default = "one")]
    pub scale: f64,
    /// Added after scaling, SI (default 0).
    #[serde(default)]
    pub offset: f64,
    /// Use the signal chain's counts→SI factor of `role` instead of `scale`.
    #[serde(default)]
    pub chain: bool,
}

fn one() -> f64 {
    1.0
}

/// A source profile (see the module docs for the TOML form).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SourceProfile {
    /// Profile name.
    pub name: String,
    /// Free text.
    #[serde(default)]
    pub description: String,
    /// Cell delimiter, one character (`"\t"`, `","`, `";"`, `" "`); default `,`.
    #[serde(default = "comma")]
    pub delimiter: String,
    /// Comment prefix; default `#`.
    #[serde(default = "hash")]
    pub comment_prefix: String,
    /// The column names are on this (1-based) comment line.
    pub header_comment_line: Option<usize>,
    /// The column names, by position, when the file has no header.
    pub columns: Option<Vec<String>>,
    /// Name of the time column.
    pub time_column: String,
    /// Multiplier from the file's time unit to seconds (default 1).
    #[serde(default = "one")]
    pub time_scale: f64,
    /// Keep unmapped columns as extra signals under their own names (default true).
    #[serde(default = "yes")]
    pub keep_unmapped: bool,
    /// Metadata added to every run read with this profile.
    #[serde(default)]
    pub metadata: Metadata,
    /// Signal-chain overrides (same keys as [`SignalChain`]).
    #[serde(default)]
    pub signal_chain: Metadata,
    /// Column mappings.
    #[serde(default)]
    pub map: Vec<Mapping>,
}

fn comma() -> String {
    ",".into()
}
fn hash() -> String {
    "#".into()
}
fn yes() -> bool {
    true
}

impl SourceProfile {
    /// Load and validate a profile file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(io_err(path, "read"))?;
        Self::parse(&text, path)
    }

    /// Parse and validate profile text (`path` for errors).
    pub fn parse(text: &str, path: &Path) -> Result<Self> {
        let p: SourceProfile = toml::from_str(text).map_err(|e| IngestError::BadConfig {
            path: path.to_path_buf(),
            place: e
                .span()
                .map(|s| Place::Line(1 + text[..s.start].matches('\n').count()))
                .unwrap_or(Place::File),
            reason: e.message().to_string(),
        })?;
        p.validate(path)?;
        Ok(p)
    }

    fn validate(&self, path: &Path) -> Result<()> {
        let bad = |key: &str, reason: String| IngestError::BadConfig {
            path: path.to_path_buf(),
            place: Place::Key(key.into()),
            reason,
        };
        if self.delimiter_byte().is_none() {
            return Err(bad(
                "delimiter",
                format!("`{}` is not a single ASCII character", self.delimiter),
            ));
        }
        if self.header_comment_line.is_some() && self.columns.is_some() {
            return Err(bad(
                "columns",
                "give header_comment_line or columns, not both".into(),
            ));
        }
        if !(self.time_scale.is_finite() && self.time_scale > 0.0) {
            return Err(bad(
                "time_scale",
                format!("{} must be positive", self.time_scale),
            ));
        }
        for (i, m) in self.map.iter().enumerate() {
            let key = format!("map[{i}]");
            match (&m.role, &m.name) {
                (Some(_), None) | (None, Some(_)) => {}
                _ => {
                    return Err(bad(
                        &key,
                        format!("column `{}`: give exactly one of role or name", m.column),
                    ))
                }
            }
            if !m.scale.is_finite() || !m.offset.is_finite() {
                return Err(bad(&key, "scale and offset must be finite".into()));
            }
            if m.chain && m.role.is_none() {
                return Err(bad(&key, "chain = true needs a role".into()));
            }
        }
        SignalChain::paper()
            .with_overrides(&self.signal_chain)
            .map_err(|(k, v)| {
                bad(
                    &format!("signal_chain.{k}"),
                    format!("`{v}` is not a positive number"),
                )
            })?;
        validate_metadata(&self.metadata, path, |k| {
            Place::Key(format!("metadata.{k}"))
        })?;
        if !self.map.iter().any(|m| m.role == Some(Role::TauCmd)) {
            return Err(bad("map", "no column is mapped to tau_cmd".into()));
        }
        Ok(())
    }

    fn delimiter_byte(&self) -> Option<u8> {
        let d = match self.delimiter.as_str() {
            "tab" | "\\t" => "\t",
            d => d,
        };
        (d.len() == 1 && d.is_ascii()).then(|| d.as_bytes()[0])
    }

    /// Tokenizer settings of this profile.
    pub fn text_options(&self) -> TextOptions {
        TextOptions {
            delimiter: self.delimiter_byte().expect("validated"),
            comment_prefix: self.comment_prefix.clone(),
            header: match (&self.header_comment_line, &self.columns) {
                (Some(n), _) => HeaderSpec::CommentLine(*n),
                (_, Some(c)) => HeaderSpec::Names(c.clone()),
                _ => HeaderSpec::FirstRow,
            },
        }
    }

    /// Read a file with this profile. `run_id` defaults to the file stem. The run must hold
    /// the arm model's signals ([`SignalRule::ArmModel`]).
    pub fn read(&self, path: &Path, chain: &SignalChain) -> Result<RunTable> {
        self.read_with(path, chain, SignalRule::ArmModel)
    }

    /// [`SourceProfile::read`] under `rule` ([`SignalRule::AnyColumns`]: any numeric columns).
    pub fn read_with(
        &self,
        path: &Path,
        chain: &SignalChain,
        rule: SignalRule,
    ) -> Result<RunTable> {
        let bytes = std::fs::read(path).map_err(io_err(path, "read"))?;
        self.read_bytes_with(&bytes, path, chain, rule)
    }

    /// [`SourceProfile::read`] on bytes in memory.
    pub fn read_bytes(&self, bytes: &[u8], path: &Path, chain: &SignalChain) -> Result<RunTable> {
        self.read_bytes_with(bytes, path, chain, SignalRule::ArmModel)
    }

    /// [`SourceProfile::read_with`] on bytes in memory.
    pub fn read_bytes_with(
        &self,
        bytes: &[u8],
        path: &Path,
        chain: &SignalChain,
        rule: SignalRule,
    ) -> Result<RunTable> {
        let raw = parse_text(bytes, path, &self.text_options())?;
        let chain = chain
            .with_overrides(&self.signal_chain)
            .expect("validated at load");
        let find = |name: &str| raw.columns.iter().position(|c| c == name);
        let missing = |name: &str, what: &str| IngestError::MissingSignal {
            path: path.to_path_buf(),
            signal: name.to_string(),
            detail: format!(
                "profile `{}` maps {what} `{name}`, but the file's columns are {}",
                self.name,
                raw.columns.join(", ")
            ),
        };
        let tcol =
            find(&self.time_column).ok_or_else(|| missing(&self.time_column, "the time column"))?;
        let t: Vec<f64> = raw.data[tcol].iter().map(|x| x * self.time_scale).collect();
        check_time(&t, path, |i| Place::Line(raw.row_lines[i]))?;
        let mut used = vec![false; raw.columns.len()];
        used[tcol] = true;
        let mut signals: Vec<(String, Vec<f64>)> = Vec::new();
        for m in &self.map {
            let j = find(&m.column).ok_or_else(|| missing(&m.column, "column"))?;
            used[j] = true;
            let scale = if m.chain {
                let role = m.role.expect("validated");
                chain
                    .factor(role)
                    .map_err(|constant| IngestError::MissingConstant {
                        path: path.to_path_buf(),
                        column: m.column.clone(),
                        constant: constant.to_string(),
                    })?
            } else {
                m.scale
            };
            let name = m
                .role
                .map(|r| r.column().to_string())
                .or_else(|| m.name.clone())
                .expect("validated");
            if signals.iter().any(|(n, _)| *n == name) {
                return Err(IngestError::DuplicateColumn {
                    path: path.to_path_buf(),
                    place: Place::Key(format!("profile {}", self.name)),
                    column: name,
                });
            }
            signals.push((
                name,
                raw.data[j].iter().map(|x| scale * x + m.offset).collect(),
            ));
        }
        if self.keep_unmapped {
            for (j, c) in raw.columns.iter().enumerate() {
                if !used[j] && !signals.iter().any(|(n, _)| n == c) && c != "t" {
                    signals.push((c.clone(), raw.data[j].clone()));
                }
            }
        }
        let mut meta = self.metadata.clone();
        for (_, k, v) in &raw.meta {
            meta.entry(k.clone()).or_insert_with(|| v.clone());
        }
        meta.insert("source_profile".into(), self.name.clone());
        if !meta.contains_key("run_id") {
            if let Some(stem) = path.file_stem().and_then(|s| s.to_str()) {
                meta.insert("run_id".into(), stem.to_string());
            }
        }
        let table = RunTable::new(t, signals, meta, path)?;
        table.require(rule, path)?;
        Ok(table)
    }
}
