//! Source profiles: a small TOML file that says how to read a log that is not in flexarm's own
//! form (delimiter, comment prefix, where the column names are, the time column, and which
//! column feeds which role with what scale and offset, or through a signal-chain constant).
//! The same profile reads a MATLAB MAT-file ([`crate::mat`]): its columns are the variables
//! (`NAME_k` for column `k` of a matrix), and the delimiter and header keys do not apply.
//!
//! ```toml
//! name = "krauss-slfr"
//! delimiter = "\t"
//! comment_prefix = "#"
//! header_comment_line = 2      # names on the 2nd comment line (or: columns = [...], or neither: first row)
//! time_column = "t"            # or: sample_rate_hz = 1000.0, or (MAT-files)
//!                              #     sample_rate_variable = "fs" (a scalar variable, Hz)
//! time_scale = 1.0             # file unit -> s (of time_column)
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
    /// Name of the time column (or MAT-file variable). Exactly one of `time_column`,
    /// `sample_rate_hz` and `sample_rate_variable` is given.
    pub time_column: Option<String>,
    /// A constant sample rate, Hz: sample `i` is at `t = i / rate` (no time column).
    pub sample_rate_hz: Option<f64>,
    /// A scalar variable of a MAT-file that holds the sample rate, Hz.
    pub sample_rate_variable: Option<String>,
    /// Multiplier from the time column's unit to seconds (default 1).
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
    /// The profile of no file: `map` as given, other columns kept, nothing else (the time
    /// comes with the [`Clock`] given to [`SourceProfile::map_source`]).
    pub(crate) fn implicit(map: Vec<Mapping>) -> SourceProfile {
        SourceProfile {
            name: String::new(),
            description: String::new(),
            delimiter: comma(),
            comment_prefix: hash(),
            header_comment_line: None,
            columns: None,
            time_column: None,
            sample_rate_hz: None,
            sample_rate_variable: None,
            time_scale: 1.0,
            keep_unmapped: true,
            metadata: Metadata::new(),
            signal_chain: Metadata::new(),
            map,
        }
    }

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
        let clocks = [
            self.time_column.is_some(),
            self.sample_rate_hz.is_some(),
            self.sample_rate_variable.is_some(),
        ];
        if clocks.iter().filter(|c| **c).count() != 1 {
            return Err(bad(
                "time_column",
                "give exactly one of time_column, sample_rate_hz and sample_rate_variable".into(),
            ));
        }
        if let Some(r) = self.sample_rate_hz {
            if !(r.is_finite() && r > 0.0) {
                return Err(bad("sample_rate_hz", format!("{r} must be positive")));
            }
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
        let src = Source::from_text(raw);
        let clock = self.clock(&src, path)?;
        self.map_source(&src, clock, path, &chain, rule)
    }

    /// The time base this profile names, looked up in `src`.
    pub(crate) fn clock(&self, src: &Source, path: &Path) -> Result<Clock> {
        if let Some(c) = &self.time_column {
            return Ok(Clock::Column(c.clone(), self.time_scale));
        }
        if let Some(r) = self.sample_rate_hz {
            return Ok(Clock::RateHz(r));
        }
        let name = self
            .sample_rate_variable
            .clone()
            .expect("validated: one clock");
        let place = Place::MatVariable {
            name: name.as_str().into(),
            at: None,
        };
        let rate = src
            .scalars
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, v)| *v)
            .ok_or_else(|| IngestError::MissingSignal {
                path: path.to_path_buf(),
                signal: name.clone(),
                detail: format!(
                    "profile `{}` takes the sample rate from the scalar variable `{name}`, \
                     which the file lacks (its scalars: {})",
                    self.name,
                    list(src.scalars.iter().map(|(n, _)| n.as_str()))
                ),
            })?;
        if !(rate.is_finite() && rate > 0.0) {
            return Err(IngestError::BadMetadata {
                path: path.to_path_buf(),
                place,
                value: rate.to_string(),
                expected: "positive sample rate in Hz".into(),
            });
        }
        Ok(Clock::RateHz(rate))
    }

    /// Give the columns of `src` their roles: the time from `clock`, each `[[map]]` entry, the
    /// other columns of the same length as extra signals (`keep_unmapped`), the metadata; then
    /// check the signals `rule` requires. `chain` already holds the profile's overrides.
    pub(crate) fn map_source(
        &self,
        src: &Source,
        clock: Clock,
        path: &Path,
        chain: &SignalChain,
        rule: SignalRule,
    ) -> Result<RunTable> {
        let find = |name: &str| src.columns.iter().position(|c| c.name == name);
        let who = if self.name.is_empty() {
            "the default mapping".to_string()
        } else {
            format!("profile `{}`", self.name)
        };
        let missing = |name: &str, what: &str| {
            let unusable = src
                .skipped
                .iter()
                .find(|(n, _)| n == name)
                .map(|(_, why)| why.clone())
                .or_else(|| {
                    src.scalars
                        .iter()
                        .any(|(n, _)| n == name)
                        .then(|| "a scalar (one value)".to_string())
                });
            match unusable {
                Some(why) => IngestError::Mat {
                    path: path.to_path_buf(),
                    place: Place::MatVariable {
                        name: name.into(),
                        at: None,
                    },
                    reason: format!(
                        "{who} maps it as {what}, but it is {why}: only real numeric vectors \
                         and the columns of matrices (NAME_k) are signals"
                    ),
                },
                None => IngestError::MissingSignal {
                    path: path.to_path_buf(),
                    signal: name.to_string(),
                    detail: format!(
                        "{who} maps {what} `{name}`, but the file's {}s are {}",
                        src.noun,
                        list(src.columns.iter().map(|c| c.name.as_str()))
                    ),
                },
            }
        };
        // without a time column, the length of the first mapped column is the run's
        let first_len = || -> Result<usize> {
            let first = self.map.first().ok_or_else(|| IngestError::MissingSignal {
                path: path.to_path_buf(),
                signal: "tau_cmd".into(),
                detail: format!(
                    "no {} is mapped; the file's {}s are {}",
                    src.noun,
                    src.noun,
                    list(src.columns.iter().map(|c| c.name.as_str()))
                ),
            })?;
            let j = find(&first.column).ok_or_else(|| missing(&first.column, src.noun))?;
            Ok(src.columns[j].values.len())
        };
        let mut used = vec![false; src.columns.len()];
        let t: Vec<f64> = match &clock {
            Clock::Column(name, scale) => {
                let j = find(name).ok_or_else(|| missing(name, "the time"))?;
                used[j] = true;
                let t: Vec<f64> = src.columns[j].values.iter().map(|x| x * scale).collect();
                src.check_finite(j, &t, path)?;
                check_time(&t, path, |i| src.place(j, i))?;
                t
            }
            Clock::RateHz(r) => (0..first_len()?).map(|i| i as f64 / r).collect(),
            Clock::PeriodS(p) => (0..first_len()?).map(|i| i as f64 * p).collect(),
        };
        let n = t.len();
        let mut signals: Vec<(String, Vec<f64>)> = Vec::new();
        for m in &self.map {
            let j = find(&m.column).ok_or_else(|| missing(&m.column, src.noun))?;
            used[j] = true;
            let col = &src.columns[j];
            if col.values.len() != n {
                return Err(IngestError::InvalidTable {
                    path: path.to_path_buf(),
                    place: src.place_of_column(j),
                    reason: format!("has {} samples, the time has {n}", col.values.len()),
                });
            }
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
            let values: Vec<f64> = col.values.iter().map(|x| scale * x + m.offset).collect();
            src.check_finite(j, &values, path)?;
            signals.push((name, values));
        }
        if self.keep_unmapped {
            for (j, c) in src.columns.iter().enumerate() {
                // a MAT-file's variables of another length are not samples of this run
                if !used[j]
                    && c.values.len() == n
                    && !signals.iter().any(|(n, _)| *n == c.name)
                    && c.name != "t"
                {
                    src.check_finite(j, &c.values, path)?;
                    signals.push((c.name.clone(), c.values.clone()));
                }
            }
        }
        let mut meta = self.metadata.clone();
        for (k, v) in &src.meta {
            meta.entry(k.clone()).or_insert_with(|| v.clone());
        }
        if !self.name.is_empty() {
            meta.insert("source_profile".into(), self.name.clone());
        }
        if !meta.contains_key("run_id") {
            if let Some(stem) = path.file_stem().and_then(|s| s.to_str()) {
                meta.insert("run_id".into(), stem.to_string());
            }
        }
        validate_metadata(&meta, path, |k| src.place_of_meta(k))?;
        let table = RunTable::new(t, signals, meta, path)?;
        table.require(rule, path)?;
        Ok(table)
    }
}

/// Names for a message, or `(none)`.
pub(crate) fn list<'a>(names: impl Iterator<Item = &'a str>) -> String {
    let v: Vec<&str> = names.collect();
    if v.is_empty() {
        "(none)".into()
    } else {
        v.join(", ")
    }
}

/// Where a run's times come from.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Clock {
    /// A column, and its unit in seconds.
    Column(String, f64),
    /// Sample `i` at `i / rate`.
    RateHz(f64),
    /// Sample `i` at `i · period`.
    PeriodS(f64),
}

/// Where a column of a [`Source`] came from, to name it in errors.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Origin {
    /// A column of a text log (rows are its data lines).
    Text,
    /// A MAT-file vector variable.
    MatVector,
    /// Column `k` (1-based) of a MAT-file matrix variable.
    MatColumn(String, usize),
}

/// One column of a foreign log before it has a role.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct SourceColumn {
    pub name: String,
    pub values: Vec<f64>,
    pub origin: Origin,
}

/// A foreign log's columns before roles are given: what a text log or a MAT-file holds.
#[derive(Debug, Clone, PartialEq, Default)]
pub(crate) struct Source {
    /// `column` for text logs, `variable` for MAT-files (for messages).
    pub noun: &'static str,
    pub columns: Vec<SourceColumn>,
    /// One-value variables (MAT-files).
    pub scalars: Vec<(String, f64)>,
    /// Variables that are no columns, with what they are (`a struct`, `complex`, ...).
    pub skipped: Vec<(String, String)>,
    /// Metadata the file carries (comment lines, `char` and scalar variables).
    pub meta: Vec<(String, String)>,
    /// 1-based line of each data row (text logs) and of each metadata key.
    pub row_lines: Vec<usize>,
    pub meta_lines: Vec<usize>,
}

impl Source {
    /// The columns of a parsed text log.
    pub(crate) fn from_text(raw: crate::csv::RawTable) -> Source {
        Source {
            noun: "column",
            columns: raw
                .columns
                .into_iter()
                .zip(raw.data)
                .map(|(name, values)| SourceColumn {
                    name,
                    values,
                    origin: Origin::Text,
                })
                .collect(),
            scalars: Vec::new(),
            skipped: Vec::new(),
            meta_lines: raw.meta.iter().map(|(l, _, _)| *l).collect(),
            meta: raw.meta.into_iter().map(|(_, k, v)| (k, v)).collect(),
            row_lines: raw.row_lines,
        }
    }

    /// Where row `i` of column `j` is.
    pub(crate) fn place(&self, j: usize, i: usize) -> Place {
        let c = &self.columns[j];
        match &c.origin {
            Origin::Text => Place::Cell {
                line: self.row_lines.get(i).copied().unwrap_or(0),
                column: c.name.clone(),
            },
            Origin::MatVector => Place::MatVariable {
                name: c.name.as_str().into(),
                at: Some(format!("{}({})", c.name, i + 1).into()),
            },
            Origin::MatColumn(var, k) => Place::MatVariable {
                name: var.as_str().into(),
                at: Some(format!("{var}({},{k})", i + 1).into()),
            },
        }
    }

    /// Where column `j` is, as a whole.
    pub(crate) fn place_of_column(&self, j: usize) -> Place {
        let c = &self.columns[j];
        match &c.origin {
            Origin::Text => Place::Key(c.name.clone()),
            Origin::MatVector => Place::MatVariable {
                name: c.name.as_str().into(),
                at: None,
            },
            Origin::MatColumn(var, k) => Place::MatVariable {
                name: var.as_str().into(),
                at: Some(format!("{var}(:,{k})").into()),
            },
        }
    }

    /// Where a metadata key came from.
    pub(crate) fn place_of_meta(&self, key: &str) -> Place {
        match self.meta.iter().position(|(k, _)| k == key) {
            Some(i) if self.noun == "column" => self
                .meta_lines
                .get(i)
                .map(|l| Place::Line(*l))
                .unwrap_or(Place::Key(key.into())),
            Some(_) => Place::MatVariable {
                name: key.into(),
                at: None,
            },
            None => Place::Key(key.into()),
        }
    }

    /// Refuse a non-finite value of column `j` (after scaling: `values`).
    pub(crate) fn check_finite(&self, j: usize, values: &[f64], path: &Path) -> Result<()> {
        match values.iter().position(|x| !x.is_finite()) {
            Some(i) => Err(IngestError::NonFinite {
                path: path.to_path_buf(),
                place: self.place(j, i),
                value: values[i],
            }),
            None => Ok(()),
        }
    }
}
