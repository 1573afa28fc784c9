//! What a file holds (`flexarm inspect`): topics or columns, types, counts, rates, time span,
//! gaps and metadata, as a serializable report.

use crate::csv::parse_text;
use crate::error::{io_err, Result};
use crate::mat::{MatData, MatFacts, VariableKind};
use crate::mcap_read::{scan, RUN_METADATA_NAME};
use crate::signal::Role;
use crate::{
    detect_format, read_ipc_with, read_parquet_with, RunFormat, SignalRule, SourceProfile,
    TableFormat,
};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;

/// A spacing larger than this many median spacings counts as a gap.
pub const GAP_FACTOR: f64 = 1.5;

/// One column or topic.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ItemReport {
    /// Column or topic name.
    pub name: String,
    /// `f64` for columns; `message_encoding schema_name (schema_encoding)` for topics.
    #[serde(rename = "type")]
    pub type_name: String,
    /// Canonical role the default mapping gives it, if any.
    pub role: Option<String>,
    /// Number of samples or messages.
    pub count: usize,
    /// 1 / median spacing, Hz.
    pub rate_hz: Option<f64>,
    /// First time, s (run clock for tables, log time since the epoch for MCAP).
    pub start_s: Option<f64>,
    /// Last time, s.
    pub end_s: Option<f64>,
    /// Largest spacing, s.
    pub max_gap_s: Option<f64>,
    /// Spacings above `GAP_FACTOR` × median.
    pub gaps: usize,
    /// MAT-files: the variable's MATLAB class (`double`, `int32`, `char`, `struct`, ...).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub class: Option<String>,
    /// MAT-files: the variable's dimensions.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dims: Option<Vec<usize>>,
    /// MAT-files: how the variable enters a run (`columns data_1..data_3`, `metadata`,
    /// `not read: struct`, ...).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
}

/// MCAP facts.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct McapFacts {
    /// Has a summary section.
    pub has_summary: bool,
    /// Read through the summary's indexes.
    pub indexed: bool,
    /// Chunks.
    pub chunks: usize,
    /// Chunk compressions (`none` for uncompressed chunks).
    pub compressions: Vec<String>,
    /// Bytes of whole records.
    pub intact_bytes: u64,
    /// Notes from the reader.
    pub notes: Vec<String>,
    /// Other metadata records (name → map).
    pub other_metadata: BTreeMap<String, BTreeMap<String, String>>,
}

/// The report.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct FileReport {
    /// The file.
    pub file: String,
    /// `csv`, `text` (read with a profile), `mcap`, `mat`, `parquet` or `arrow`.
    pub format: String,
    /// File size.
    pub bytes: u64,
    /// Run metadata.
    pub metadata: BTreeMap<String, String>,
    /// Columns or topics.
    pub items: Vec<ItemReport>,
    /// Time span of the whole file, s.
    pub time_span_s: Option<f64>,
    /// MCAP: log time of the first message, ns since the epoch; item times count from it.
    pub start_time_unix_ns: Option<u64>,
    /// The file ends in the middle of a record (MCAP).
    pub truncated: bool,
    /// MCAP details.
    pub mcap: Option<McapFacts>,
    /// MAT-file details.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mat: Option<MatFacts>,
}

fn stats(name: String, type_name: String, role: Option<String>, times_s: &[f64]) -> ItemReport {
    let n = times_s.len();
    let mut d: Vec<f64> = times_s.windows(2).map(|w| w[1] - w[0]).collect();
    let max_gap = d
        .iter()
        .copied()
        .fold(None, |m: Option<f64>, x| Some(m.map_or(x, |m| m.max(x))));
    let median = if d.is_empty() {
        None
    } else {
        let mid = d.len() / 2;
        Some(*d.select_nth_unstable_by(mid, |a, b| a.total_cmp(b)).1)
    };
    let gaps = median
        .map(|m| {
            times_s
                .windows(2)
                .filter(|w| w[1] - w[0] > GAP_FACTOR * m)
                .count()
        })
        .unwrap_or(0);
    ItemReport {
        name,
        type_name,
        role,
        count: n,
        rate_hz: median.filter(|m| *m > 0.0).map(|m| 1.0 / m),
        start_s: times_s.first().copied(),
        end_s: times_s.last().copied(),
        max_gap_s: max_gap,
        gaps,
        class: None,
        dims: None,
        note: None,
    }
}

fn role_of_column(name: &str) -> Option<String> {
    if name == "t" {
        return Some("t".into());
    }
    Role::from_column(name)
        .or_else(|| {
            crate::SignalChain::paper()
                .counts_column(name)
                .map(|(r, _)| r)
        })
        .map(|r| r.column().to_string())
}

/// Inspect a file (a text file is read in the flexarm CSV form, or with `profile`).
pub fn inspect(path: &Path, profile: Option<&SourceProfile>) -> Result<FileReport> {
    let bytes_len = std::fs::metadata(path).map_err(io_err(path, "stat"))?.len();
    let file = path.display().to_string();
    match detect_format(path)? {
        RunFormat::Text => {
            let bytes = std::fs::read(path).map_err(io_err(path, "read"))?;
            let opts = profile.map(|p| p.text_options()).unwrap_or_default();
            let raw = parse_text(&bytes, path, &opts)?;
            let tname = match profile {
                Some(p) => p.time_column.as_deref().unwrap_or(""),
                None => "t",
            };
            let scale = profile.map(|p| p.time_scale).unwrap_or(1.0);
            let rows = raw.data.first().map_or(0, |c| c.len());
            let t: Vec<f64> = match profile.and_then(|p| p.sample_rate_hz) {
                Some(rate) => (0..rows).map(|i| i as f64 / rate).collect(),
                None => raw
                    .columns
                    .iter()
                    .position(|c| c == tname)
                    .map(|j| raw.data[j].iter().map(|x| x * scale).collect())
                    .unwrap_or_default(),
            };
            let items = raw
                .columns
                .iter()
                .map(|c| {
                    let role = match profile {
                        Some(p) => p
                            .map
                            .iter()
                            .find(|m| &m.column == c)
                            .and_then(|m| m.role.map(|r| r.column().to_string()))
                            .or_else(|| (c == tname).then(|| "t".to_string())),
                        None => role_of_column(c),
                    };
                    stats(c.clone(), "f64".into(), role, &t)
                })
                .collect();
            Ok(FileReport {
                file,
                format: if profile.is_some() { "text" } else { "csv" }.into(),
                bytes: bytes_len,
                metadata: raw.meta.into_iter().map(|(_, k, v)| (k, v)).collect(),
                time_span_s: (t.len() > 1).then(|| t[t.len() - 1] - t[0]),
                items,
                start_time_unix_ns: None,
                truncated: false,
                mcap: None,
                mat: None,
            })
        }
        RunFormat::Mat => inspect_mat(path, profile, file, bytes_len),
        RunFormat::Table(f) => {
            // any columns: what a file holds is worth knowing before it is fitted
            let table = match f {
                TableFormat::Parquet => read_parquet_with(path, SignalRule::AnyColumns)?,
                TableFormat::Ipc => read_ipc_with(path, SignalRule::AnyColumns)?,
            };
            let t = table.t();
            let items = table
                .column_names()
                .into_iter()
                .map(|c| {
                    let role = role_of_column(&c);
                    stats(c, "f64".into(), role, t)
                })
                .collect();
            Ok(FileReport {
                file,
                format: match f {
                    TableFormat::Parquet => "parquet",
                    TableFormat::Ipc => "arrow",
                }
                .into(),
                bytes: bytes_len,
                metadata: table.metadata().clone(),
                time_span_s: Some(table.duration_s()),
                items,
                start_time_unix_ns: None,
                truncated: false,
                mcap: None,
                mat: None,
            })
        }
        RunFormat::Mcap => {
            let bytes = std::fs::read(path).map_err(io_err(path, "read"))?;
            let mut times: BTreeMap<u16, Vec<u64>> = BTreeMap::new();
            let info = scan(&bytes, path, true, |ch, log_time, _| {
                times.entry(ch.id).or_default().push(log_time);
                Ok(())
            })?;
            let topics = crate::TopicMap::default();
            let mut items = Vec::new();
            // times relative to the first message: absolute ns do not fit an f64 to the ns
            let t0 = times.values().filter_map(|t| t.iter().min()).min().copied();
            let hi_ns = times.values().filter_map(|t| t.iter().max()).max().copied();
            for (id, ch) in &info.channels {
                let mut ns = times.remove(id).unwrap_or_default();
                ns.sort_unstable();
                let t: Vec<f64> = ns
                    .iter()
                    .map(|x| (x - t0.unwrap_or(0)) as f64 * 1e-9)
                    .collect();
                let roles = topics.roles_for(&ch.topic);
                let role = (!roles.is_empty()).then(|| {
                    roles
                        .iter()
                        .map(|r| r.column())
                        .collect::<Vec<_>>()
                        .join("+")
                });
                let type_name = format!(
                    "{} {} ({})",
                    ch.message_encoding, ch.schema_name, ch.schema_encoding
                );
                items.push(stats(ch.topic.clone(), type_name, role, &t));
            }
            let mut metadata_records = info.metadata.clone();
            let metadata = metadata_records
                .remove(RUN_METADATA_NAME)
                .unwrap_or_default();
            let integrity = info.integrity.clone().expect("scan sets it");
            Ok(FileReport {
                file,
                format: "mcap".into(),
                bytes: bytes_len,
                metadata,
                items,
                time_span_s: t0.zip(hi_ns).map(|(a, b)| (b - a) as f64 * 1e-9),
                start_time_unix_ns: t0,
                truncated: integrity.cut.is_some(),
                mcap: Some(McapFacts {
                    has_summary: info.has_summary,
                    indexed: info.indexed,
                    chunks: info.chunks,
                    compressions: info
                        .compressions
                        .iter()
                        .map(|c| {
                            if c.is_empty() {
                                "none".to_string()
                            } else {
                                c.clone()
                            }
                        })
                        .collect(),
                    intact_bytes: integrity.intact_bytes,
                    notes: info.notes,
                    other_metadata: metadata_records,
                }),
                mat: None,
            })
        }
    }
}

/// A MAT-file: every variable (name, class, dimensions, how it enters a run), then the
/// columns it gives with their roles and sample statistics.
fn inspect_mat(
    path: &Path,
    profile: Option<&SourceProfile>,
    file: String,
    bytes_len: u64,
) -> Result<FileReport> {
    let mat = crate::mat::read_mat_file(path)?;
    let src = mat.source(path)?;
    // the time as the read would take it; none when it cannot be told (inspect does not fail
    // over what reading would refuse)
    let n_of = |name: &str| {
        src.columns
            .iter()
            .find(|c| c.name == name)
            .map(|c| c.values.len())
    };
    let rate_t = |rate: f64, n: usize| (0..n).map(|i| i as f64 / rate).collect::<Vec<f64>>();
    let t: Vec<f64> = match profile {
        Some(p) => match (&p.time_column, p.clock(&src, path)) {
            (Some(c), _) => src
                .columns
                .iter()
                .find(|x| &x.name == c)
                .map(|x| x.values.iter().map(|v| v * p.time_scale).collect())
                .unwrap_or_default(),
            (None, Ok(crate::profile::Clock::RateHz(r))) => p
                .map
                .first()
                .and_then(|m| n_of(&m.column))
                .map(|n| rate_t(r, n))
                .unwrap_or_default(),
            _ => Vec::new(),
        },
        None => match src.columns.iter().find(|c| c.name == "t") {
            Some(c) => c.values.clone(),
            None => match (
                mat.get("sample_period_s").and_then(|v| v.scalar()),
                n_of("tau_cmd"),
            ) {
                (Some(dt), Some(n)) if dt > 0.0 && dt.is_finite() => {
                    (0..n).map(|i| i as f64 * dt).collect()
                }
                _ => Vec::new(),
            },
        },
    };
    let role_of = |column: &str| -> Option<String> {
        match profile {
            Some(p) => p
                .map
                .iter()
                .find(|m| m.column == column)
                .and_then(|m| m.role.map(|r| r.column().to_string()))
                .or_else(|| (p.time_column.as_deref() == Some(column)).then(|| "t".into())),
            None => role_of_column(column),
        }
    };
    let sample_stats = |name: String, type_name: String, n: usize, role: Option<String>| {
        let times: &[f64] = if t.len() == n { &t } else { &[] };
        let mut item = stats(name, type_name, role, times);
        item.count = n;
        item
    };
    let mut items = Vec::new();
    for v in &mat.variables {
        let kind = v.kind();
        let (role, note, count) = match &kind {
            VariableKind::Vector => (role_of(&v.name), "column".to_string(), v.numel()),
            VariableKind::Matrix { rows, cols } => {
                (None, format!("columns {0}_1..{0}_{cols}", v.name), *rows)
            }
            VariableKind::Scalar => (None, "metadata (scalar)".into(), 1),
            VariableKind::Text => (None, "metadata (text)".into(), v.numel()),
            VariableKind::Skipped(why) => (None, format!("not read: {why}"), v.numel()),
        };
        let role = role.or_else(|| match profile {
            Some(p) if p.sample_rate_variable.as_deref() == Some(v.name.as_str()) => {
                Some("sample_rate_hz".into())
            }
            None if v.name == "sample_period_s" && matches!(kind, VariableKind::Scalar) => {
                Some("sample_period_s".into())
            }
            _ => None,
        });
        let type_name = format!(
            "{} {}{}",
            v.class,
            v.size_text(),
            if v.compressed { " (compressed)" } else { "" }
        );
        let mut item = if matches!(kind, VariableKind::Vector) {
            sample_stats(v.name.clone(), type_name, count, role)
        } else {
            let mut i = stats(v.name.clone(), type_name, role, &[]);
            i.count = count;
            i
        };
        item.class = Some(v.class.clone());
        item.dims = Some(v.dims.clone());
        item.note = Some(note);
        items.push(item);
        if let (VariableKind::Matrix { rows, .. }, MatData::Numeric(_)) = (&kind, &v.data) {
            for c in src.columns.iter().filter(|c| {
                matches!(&c.origin, crate::profile::Origin::MatColumn(var, _) if *var == v.name)
            }) {
                let mut item = sample_stats(
                    c.name.clone(),
                    format!("{} column", v.class),
                    *rows,
                    role_of(&c.name),
                );
                item.note = Some(format!("column of `{}`", v.name));
                items.push(item);
            }
        }
    }
    Ok(FileReport {
        file,
        format: "mat".into(),
        bytes: bytes_len,
        metadata: src.meta.iter().cloned().collect(),
        time_span_s: (t.len() > 1).then(|| t[t.len() - 1] - t[0]),
        items,
        start_time_unix_ns: None,
        truncated: false,
        mcap: None,
        mat: Some(mat.facts()),
    })
}

impl FileReport {
    /// Human-readable text.
    pub fn to_text(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let _ = writeln!(s, "{} ({}, {} bytes)", self.file, self.format, self.bytes);
        if self.truncated {
            let intact = self.mcap.as_ref().map(|m| m.intact_bytes).unwrap_or(0);
            let _ = writeln!(
                s,
                "  TRUNCATED: {intact} of {} bytes are whole records",
                self.bytes
            );
        }
        if let Some(m) = &self.mcap {
            let _ = writeln!(
                s,
                "  summary: {}, read: {}, chunks: {} ({})",
                if m.has_summary { "yes" } else { "no" },
                if m.indexed { "indexed" } else { "linear" },
                m.chunks,
                if m.compressions.is_empty() {
                    "-".to_string()
                } else {
                    m.compressions.join(", ")
                }
            );
            for n in &m.notes {
                let _ = writeln!(s, "  note: {n}");
            }
        }
        if let Some(m) = &self.mat {
            let _ = writeln!(
                s,
                "  header: {}\n  byte order: {}, compressed variables: {}",
                m.header, m.byte_order, m.compressed_variables
            );
        }
        if let Some(span) = self.time_span_s {
            let _ = writeln!(s, "  time span: {span:.6} s");
        }
        if !self.metadata.is_empty() {
            let _ = writeln!(s, "  metadata:");
            for (k, v) in &self.metadata {
                let _ = writeln!(s, "    {k}: {v}");
            }
        }
        let _ = writeln!(
            s,
            "  {:<28} {:<48} {:>8} {:>10} {:>10} {:>5}  role",
            "name", "type", "count", "rate_hz", "max_gap_s", "gaps"
        );
        for i in &self.items {
            let _ = writeln!(
                s,
                "  {:<28} {:<48} {:>8} {:>10} {:>10} {:>5}  {}",
                i.name,
                i.type_name,
                i.count,
                i.rate_hz
                    .map(|r| format!("{r:.3}"))
                    .unwrap_or_else(|| "-".into()),
                i.max_gap_s
                    .map(|r| format!("{r:.6}"))
                    .unwrap_or_else(|| "-".into()),
                i.gaps,
                match (&i.role, &i.note) {
                    (Some(r), Some(n)) => format!("{r} ({n})"),
                    (Some(r), None) => r.clone(),
                    (None, Some(n)) => format!("- ({n})"),
                    (None, None) => "-".into(),
                }
            );
        }
        s
    }
}
