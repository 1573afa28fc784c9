//! A campaign: every run of a folder as polars DataFrames, one row per run (`runs`) and all
//! samples as one long table (`samples`). Built as arrow-rs batches and handed to polars as
//! Arrow IPC bytes (no unsafe casts between the two Arrow implementations).

use crate::arrow_io::ipc_bytes;
use crate::error::{io_err, IngestError, Result};
use crate::signal::Role;
use crate::table::RunTable;
use crate::{detect_format, read_run_segments, ReadOptions};
use arrow_array::{ArrayRef, Float64Array, RecordBatch, StringArray, UInt64Array};
use arrow_schema::{DataType, Field, Schema};
use polars::prelude::{DataFrame, IpcReader, SerReader};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// A loaded campaign.
#[derive(Debug, Clone)]
pub struct Campaign {
    /// One row per run: `run_id`, `experiment`, `duration_s`, `rate_hz`, `samples`,
    /// `signals` (comma-separated roles present), `kf`, `kv`, `f_d`, `file`.
    pub runs: DataFrame,
    /// One row per sample of every run: `run_id`, `t` and the six canonical signals (null
    /// where a run lacks the signal). Extra signals stay in the run tables.
    pub samples: DataFrame,
    /// The run tables, in `runs` order.
    pub tables: Vec<(PathBuf, RunTable)>,
    /// Files skipped, and why.
    pub notes: Vec<String>,
}

fn polars_err(path: &Path) -> impl FnOnce(polars::error::PolarsError) -> IngestError + '_ {
    move |source| IngestError::Polars {
        path: path.to_path_buf(),
        cause: source,
    }
}

/// Load every run file of a folder (sorted by name); files that are not run files are skipped
/// with a note, run files that are broken are errors.
pub fn load_campaign_dir(dir: &Path, opts: &ReadOptions) -> Result<Campaign> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(io_err(dir, "list folder"))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    let mut notes = Vec::new();
    let mut keep = Vec::new();
    for f in files {
        match detect_format(&f) {
            Ok(_) => keep.push(f),
            Err(IngestError::UnknownFormat { reason, .. }) => {
                notes.push(format!("{}: skipped ({reason})", f.display()))
            }
            Err(e) => return Err(e),
        }
    }
    let mut c = load_campaign_files(&keep, opts, dir)?;
    c.notes.splice(0..0, notes);
    Ok(c)
}

/// Load the given run files.
pub fn load_campaign_files(
    files: &[PathBuf],
    opts: &ReadOptions,
    label: &Path,
) -> Result<Campaign> {
    let mut tables = Vec::new();
    for f in files {
        for t in read_run_segments(f, opts)? {
            tables.push((f.clone(), t));
        }
    }
    campaign_from_tables(tables, label)
}

fn ipc_to_polars(batch: &RecordBatch, label: &Path) -> Result<DataFrame> {
    let bytes = ipc_bytes(batch, label)?;
    IpcReader::new(std::io::Cursor::new(bytes))
        .finish()
        .map_err(polars_err(label))
}

/// Build the campaign tables from run tables.
pub fn campaign_from_tables(tables: Vec<(PathBuf, RunTable)>, label: &Path) -> Result<Campaign> {
    let ids: Vec<String> = tables
        .iter()
        .enumerate()
        .map(|(i, (p, t))| {
            t.run_id().map(str::to_string).unwrap_or_else(|| {
                p.file_stem()
                    .and_then(|s| s.to_str())
                    .map(str::to_string)
                    .unwrap_or_else(|| format!("run{i}"))
            })
        })
        .collect();
    let f = |key: &str| -> ArrayRef {
        Arc::new(
            tables
                .iter()
                .map(|(_, t)| t.meta_f64(key))
                .collect::<Float64Array>(),
        )
    };
    let s = |v: Vec<Option<String>>| -> ArrayRef { Arc::new(StringArray::from(v)) };
    let runs_schema = Schema::new(vec![
        Field::new("run_id", DataType::Utf8, false),
        Field::new("experiment", DataType::Utf8, true),
        Field::new("duration_s", DataType::Float64, false),
        Field::new("rate_hz", DataType::Float64, true),
        Field::new("samples", DataType::UInt64, false),
        Field::new("signals", DataType::Utf8, false),
        Field::new("kf", DataType::Float64, true),
        Field::new("kv", DataType::Float64, true),
        Field::new("f_d", DataType::Float64, true),
        Field::new("file", DataType::Utf8, false),
    ]);
    let runs_batch = RecordBatch::try_new(
        Arc::new(runs_schema),
        vec![
            s(ids.iter().cloned().map(Some).collect()),
            s(tables
                .iter()
                .map(|(_, t)| t.metadata().get("experiment").cloned())
                .collect()),
            Arc::new(
                tables
                    .iter()
                    .map(|(_, t)| Some(t.duration_s()))
                    .collect::<Float64Array>(),
            ),
            Arc::new(
                tables
                    .iter()
                    .map(|(_, t)| t.sample_period_s().map(|p| 1.0 / p))
                    .collect::<Float64Array>(),
            ),
            Arc::new(UInt64Array::from(
                tables
                    .iter()
                    .map(|(_, t)| t.len() as u64)
                    .collect::<Vec<_>>(),
            )),
            s(tables
                .iter()
                .map(|(_, t)| {
                    Some(
                        t.roles()
                            .iter()
                            .map(|r| r.column())
                            .collect::<Vec<_>>()
                            .join(","),
                    )
                })
                .collect()),
            f("kf"),
            f("kv"),
            f("f_d"),
            s(tables
                .iter()
                .map(|(p, _)| Some(p.display().to_string()))
                .collect()),
        ],
    )
    .map_err(|source| IngestError::Arrow {
        path: label.to_path_buf(),
        cause: source,
    })?;
    let runs = ipc_to_polars(&runs_batch, label)?;

    let mut fields = vec![
        Field::new("run_id", DataType::Utf8, false),
        Field::new("t", DataType::Float64, false),
    ];
    fields.extend(
        Role::ALL
            .iter()
            .map(|r| Field::new(r.column(), DataType::Float64, true)),
    );
    let schema = Arc::new(Schema::new(fields));
    let mut samples: Option<DataFrame> = None;
    for ((_, t), id) in tables.iter().zip(&ids) {
        let n = t.len();
        let mut cols: Vec<ArrayRef> = vec![
            Arc::new(StringArray::from(vec![id.as_str(); n])),
            Arc::new(Float64Array::from(t.t().to_vec())),
        ];
        for r in Role::ALL {
            cols.push(match t.signal(r) {
                Some(v) => Arc::new(Float64Array::from(v.to_vec())),
                None => Arc::new(Float64Array::from(vec![None::<f64>; n])),
            });
        }
        let batch =
            RecordBatch::try_new(schema.clone(), cols).map_err(|source| IngestError::Arrow {
                path: label.to_path_buf(),
                cause: source,
            })?;
        let df = ipc_to_polars(&batch, label)?;
        match &mut samples {
            None => samples = Some(df),
            Some(acc) => {
                acc.vstack_mut_owned(df).map_err(polars_err(label))?;
            }
        }
    }
    let samples = match samples {
        Some(mut s) => {
            s.rechunk_mut();
            s
        }
        None => ipc_to_polars(&RecordBatch::new_empty(schema), label)?,
    };
    Ok(Campaign {
        runs,
        samples,
        tables,
        notes: Vec::new(),
    })
}
