//! The run table: an Arrow `RecordBatch` with `t`, the canonical signals and extra signals,
//! all `f64`, with the run metadata in the schema metadata.

use crate::error::{IngestError, Place, Result};
use crate::signal::Role;
use arrow_array::{Array, ArrayRef, Float64Array, RecordBatch};
use arrow_schema::{DataType, Field, Schema};
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Run metadata: string keys and values as in `run-format.md` ("Metadata keys"); unknown keys
/// pass through.
pub type Metadata = BTreeMap<String, String>;

/// Allowed values of `experiment`.
pub const EXPERIMENTS: [&str; 6] = [
    "free_random",
    "torque_ramp",
    "step",
    "closed_loop",
    "open_then_closed",
    "other",
];
/// Allowed values of `controller` (`discrete`: a controller stated by `controller_*` keys,
/// docs/controllers.md).
pub const CONTROLLERS: [&str; 3] = ["open_loop", "explicit_force", "discrete"];
const FLOAT_KEYS: [&str; 8] = [
    "sample_period_s",
    "kf",
    "kv",
    "f_d",
    "switch_time_s",
    "preload_nm",
    "strain_x_m",
    "align_max_reach_s",
];

/// Check the types of the known metadata keys. `place` says where a key came from.
pub fn validate_metadata(
    meta: &Metadata,
    path: &Path,
    place: impl Fn(&str) -> Place,
) -> Result<()> {
    for (k, v) in meta {
        let v = v.trim();
        let expected: Option<String> =
            match k.as_str() {
                "contact" | "truncated" => {
                    (!matches!(v, "true" | "false")).then(|| "bool (true or false)".into())
                }
                "experiment" => (!EXPERIMENTS.contains(&v))
                    .then(|| format!("one of {}", EXPERIMENTS.join(", "))),
                "controller" => (!CONTROLLERS.contains(&v))
                    .then(|| format!("one of {}", CONTROLLERS.join(", "))),
                "start_time_unix_ns" => v
                    .parse::<u64>()
                    .is_err()
                    .then(|| "non-negative integer".into()),
                k if FLOAT_KEYS.contains(&k) => v
                    .parse::<f64>()
                    .ok()
                    .filter(|x| x.is_finite())
                    .is_none()
                    .then(|| "finite float".into()),
                _ => None,
            };
        if let Some(expected) = expected {
            return Err(IngestError::BadMetadata {
                path: path.to_path_buf(),
                place: place(k),
                value: v.to_string(),
                expected,
            });
        }
    }
    Ok(())
}

/// Which signals a run must hold to be read (`ReadOptions::signals`).
///
/// The run format's required-signal rule (`tau_cmd`, and one of `theta`, `force`, `strain`) is
/// what fitting the arm model needs; a frequency response or a look at a file needs only the
/// columns asked for. Every other check (time strictly increasing, finite numbers, metadata
/// types, ...) applies under both rules.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SignalRule {
    /// `tau_cmd` and at least one of `theta`, `force`, `strain` (the run format's rule, for
    /// fitting the arm model). The default.
    #[default]
    ArmModel,
    /// Only `t`: any numeric columns (`flexarm spectrum`, `flexarm inspect`). An MCAP run still
    /// needs its `tau_cmd` topic, the clock the other topics are aligned onto.
    AnyColumns,
}

/// One run: a validated Arrow `RecordBatch` and its metadata.
///
/// Invariants (checked by [`RunTable::new`] and [`RunTable::from_batch`]): every column is a
/// non-null `f64` column of finite values, `t` is present and strictly increasing, and the
/// known metadata keys have their types. Which signals are present is not an invariant: the
/// arm model's rule is [`RunTable::require_model_signals`], applied by the readers under
/// [`SignalRule::ArmModel`] and by whatever fits the model.
#[derive(Debug, Clone, PartialEq)]
pub struct RunTable {
    batch: RecordBatch,
    meta: Metadata,
}

fn invalid(path: &Path, place: Place, reason: impl Into<String>) -> IngestError {
    IngestError::InvalidTable {
        path: path.to_path_buf(),
        place,
        reason: reason.into(),
    }
}

/// Check that `t` is strictly increasing and finite; `place(i)` names row `i`.
pub(crate) fn check_time(t: &[f64], path: &Path, place: impl Fn(usize) -> Place) -> Result<()> {
    for (i, w) in t.windows(2).enumerate() {
        if w[1] == w[0] {
            return Err(IngestError::DuplicateTimestamp {
                path: path.to_path_buf(),
                place: place(i + 1),
                t_s: w[1],
            });
        }
        if w[1] < w[0] || w[1].is_nan() || w[0].is_nan() {
            return Err(IngestError::NonMonotonicTime {
                path: path.to_path_buf(),
                place: place(i + 1),
                t_prev_s: w[0],
                t_s: w[1],
            });
        }
    }
    Ok(())
}

impl RunTable {
    /// Build a run table from `t`, named signal columns (canonical or extra) and metadata.
    /// `path` is only used in error messages.
    pub fn new(
        t: Vec<f64>,
        signals: Vec<(String, Vec<f64>)>,
        meta: Metadata,
        path: &Path,
    ) -> Result<Self> {
        let n = t.len();
        let mut cols: Vec<(String, Vec<f64>)> = Vec::with_capacity(signals.len() + 1);
        cols.push(("t".to_string(), t));
        // canonical columns first, in role order, then extras in the order given
        let mut signals = signals;
        for role in Role::ALL {
            if let Some(pos) = signals.iter().position(|(name, _)| name == role.column()) {
                cols.push(signals.remove(pos));
            }
        }
        cols.extend(signals);
        let mut fields = Vec::with_capacity(cols.len());
        let mut arrays: Vec<ArrayRef> = Vec::with_capacity(cols.len());
        for (name, v) in cols {
            if v.len() != n {
                return Err(invalid(
                    path,
                    Place::Key(name.clone()),
                    format!("column has {} values, t has {n}", v.len()),
                ));
            }
            if fields.iter().any(|f: &Field| f.name() == &name) {
                return Err(IngestError::DuplicateColumn {
                    path: path.to_path_buf(),
                    place: Place::File,
                    column: name,
                });
            }
            fields.push(Field::new(name, DataType::Float64, false));
            arrays.push(Arc::new(Float64Array::from(v)));
        }
        let schema =
            Schema::new(fields).with_metadata(meta.clone().into_iter().collect::<HashMap<_, _>>());
        let batch = RecordBatch::try_new(Arc::new(schema), arrays).map_err(|source| {
            IngestError::Arrow {
                path: path.to_path_buf(),
                cause: source,
            }
        })?;
        Self::from_batch(batch, path)
    }

    /// Wrap and validate a `RecordBatch` (e.g. read back from Parquet or IPC).
    pub fn from_batch(batch: RecordBatch, path: &Path) -> Result<Self> {
        let schema = batch.schema();
        for (i, field) in schema.fields().iter().enumerate() {
            let col = batch.column(i);
            if field.data_type() != &DataType::Float64 {
                return Err(invalid(
                    path,
                    Place::Key(field.name().clone()),
                    format!("column type {} (must be Float64)", field.data_type()),
                ));
            }
            if col.null_count() > 0 {
                return Err(invalid(
                    path,
                    Place::Key(field.name().clone()),
                    "column has nulls",
                ));
            }
            let values = col
                .as_any()
                .downcast_ref::<Float64Array>()
                .expect("checked type")
                .values();
            if let Some(r) = values.iter().position(|x| !x.is_finite()) {
                return Err(IngestError::NonFinite {
                    path: path.to_path_buf(),
                    place: Place::Cell {
                        line: r,
                        column: field.name().clone(),
                    },
                    value: values[r],
                });
            }
        }
        let meta: Metadata = schema
            .metadata()
            .iter()
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect();
        let this = RunTable { batch, meta };
        let t = this.column("t").ok_or_else(|| IngestError::MissingSignal {
            path: path.to_path_buf(),
            signal: "t".into(),
            detail: "no time column".into(),
        })?;
        if t.is_empty() {
            return Err(IngestError::Empty {
                path: path.to_path_buf(),
                what: "no samples".into(),
            });
        }
        check_time(t, path, Place::Row)?;
        validate_metadata(&this.meta, path, |k| Place::Key(k.to_string()))?;
        Ok(this)
    }

    /// The run format's required-signal rule, which fitting the arm model needs: `tau_cmd`,
    /// and at least one of `theta`, `force`, `strain`. `path` names the file in the error.
    pub fn require_model_signals(&self, path: &Path) -> Result<()> {
        if self.signal(Role::TauCmd).is_none() {
            return Err(IngestError::MissingSignal {
                path: path.to_path_buf(),
                signal: "tau_cmd".into(),
                detail: format!("columns present: {}", self.column_names().join(", ")),
            });
        }
        if [Role::Theta, Role::Force, Role::Strain]
            .iter()
            .all(|r| self.signal(*r).is_none())
        {
            return Err(IngestError::MissingSignal {
                path: path.to_path_buf(),
                signal: "theta, force or strain".into(),
                detail: format!(
                    "at least one is required to fit the arm model; columns present: {}",
                    self.column_names().join(", ")
                ),
            });
        }
        Ok(())
    }

    /// [`RunTable::require_model_signals`] when `rule` asks for it.
    pub(crate) fn require(&self, rule: SignalRule, path: &Path) -> Result<()> {
        match rule {
            SignalRule::ArmModel => self.require_model_signals(path),
            SignalRule::AnyColumns => Ok(()),
        }
    }

    /// The Arrow batch.
    pub fn batch(&self) -> &RecordBatch {
        &self.batch
    }

    /// Consume into the Arrow batch.
    pub fn into_batch(self) -> RecordBatch {
        self.batch
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.batch.num_rows()
    }

    /// Always false for a valid table (kept for clippy's `len_without_is_empty`).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Sample times, seconds.
    pub fn t(&self) -> &[f64] {
        self.column("t").expect("validated")
    }

    /// A column by name (canonical or extra).
    pub fn column(&self, name: &str) -> Option<&[f64]> {
        let i = self.batch.schema_ref().index_of(name).ok()?;
        Some(
            self.batch
                .column(i)
                .as_any()
                .downcast_ref::<Float64Array>()?
                .values(),
        )
    }

    /// A canonical signal by role.
    pub fn signal(&self, role: Role) -> Option<&[f64]> {
        self.column(role.column())
    }

    /// Roles present.
    pub fn roles(&self) -> Vec<Role> {
        Role::ALL
            .into_iter()
            .filter(|r| self.signal(*r).is_some())
            .collect()
    }

    /// Names of the extra (non-canonical) signals.
    pub fn extra_columns(&self) -> Vec<String> {
        self.column_names()
            .into_iter()
            .filter(|n| n != "t" && Role::from_column(n).is_none())
            .collect()
    }

    /// All column names in order.
    pub fn column_names(&self) -> Vec<String> {
        self.batch
            .schema()
            .fields()
            .iter()
            .map(|f| f.name().clone())
            .collect()
    }

    /// The run metadata.
    pub fn metadata(&self) -> &Metadata {
        &self.meta
    }

    /// A metadata value parsed as `f64` (validated for the known float keys).
    pub fn meta_f64(&self, key: &str) -> Option<f64> {
        self.meta.get(key)?.trim().parse().ok()
    }

    /// `run_id`, or `None`.
    pub fn run_id(&self) -> Option<&str> {
        self.meta.get("run_id").map(String::as_str)
    }

    /// Controller sample period: metadata `sample_period_s`, else the median spacing of `t`
    /// (`None` for a one-sample run).
    pub fn sample_period_s(&self) -> Option<f64> {
        self.meta_f64("sample_period_s")
            .or_else(|| median_spacing(self.t()))
    }

    /// `t` span, seconds.
    pub fn duration_s(&self) -> f64 {
        let t = self.t();
        t[t.len() - 1] - t[0]
    }

    /// Copy with more or changed metadata (validated).
    pub fn with_metadata(&self, extra: Metadata) -> Result<Self> {
        let mut meta = self.meta.clone();
        meta.extend(extra);
        let schema = self
            .batch
            .schema()
            .as_ref()
            .clone()
            .with_metadata(meta.into_iter().collect::<HashMap<_, _>>());
        let batch = self
            .batch
            .clone()
            .with_schema(Arc::new(schema))
            .map_err(|source| IngestError::Arrow {
                path: PathBuf::from("<memory>"),
                cause: source,
            })?;
        Self::from_batch(batch, Path::new("<memory>"))
    }

    /// Rows `start..end` as a new table with the same metadata.
    pub fn slice(&self, start: usize, end: usize) -> Result<Self> {
        Self::from_batch(self.batch.slice(start, end - start), Path::new("<memory>"))
    }
}

/// Median of successive differences.
pub fn median_spacing(t: &[f64]) -> Option<f64> {
    if t.len() < 2 {
        return None;
    }
    let mut d: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    let mid = d.len() / 2;
    let (_, m, _) = d.select_nth_unstable_by(mid, |a, b| a.total_cmp(b));
    Some(*m)
}
