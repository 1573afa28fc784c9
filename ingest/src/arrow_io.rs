//! Run tables as Parquet or Arrow IPC files (`flexarm ingest --out`).

use crate::atomic::write_atomic;
use crate::error::{io_err, IngestError, Result};
use crate::table::{RunTable, SignalRule};
use arrow_array::RecordBatch;
use std::path::Path;

/// On-disk table formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TableFormat {
    /// Apache Parquet (`.parquet`), zstd-compressed columns.
    Parquet,
    /// Arrow IPC file (`.arrow`, `.ipc`, `.feather`).
    Ipc,
}

impl TableFormat {
    /// Format from a file extension.
    pub fn from_path(path: &Path) -> Option<Self> {
        match path.extension()?.to_str()?.to_ascii_lowercase().as_str() {
            "parquet" | "pq" => Some(TableFormat::Parquet),
            "arrow" | "ipc" | "feather" => Some(TableFormat::Ipc),
            _ => None,
        }
    }
}

fn arrow_err(path: &Path) -> impl FnOnce(arrow_schema::ArrowError) -> IngestError + '_ {
    move |source| IngestError::Arrow {
        path: path.to_path_buf(),
        cause: source,
    }
}

fn parquet_err(path: &Path) -> impl FnOnce(parquet::errors::ParquetError) -> IngestError + '_ {
    move |source| IngestError::Parquet {
        path: path.to_path_buf(),
        cause: source,
    }
}

/// Write a run table as Parquet (zstd); metadata goes into the Arrow schema metadata, which
/// Parquet stores in its key-value metadata.
pub fn write_parquet(table: &RunTable, path: &Path) -> Result<()> {
    write_atomic(path, |w| {
        let bytes = parquet_bytes(table.batch(), path)?;
        std::io::Write::write_all(w, &bytes).map_err(io_err(path, "write"))
    })
}

pub(crate) fn parquet_bytes(batch: &RecordBatch, path: &Path) -> Result<Vec<u8>> {
    use parquet::arrow::ArrowWriter;
    use parquet::basic::{Compression, ZstdLevel};
    use parquet::file::properties::WriterProperties;
    let props = WriterProperties::builder()
        .set_compression(Compression::ZSTD(ZstdLevel::default()))
        .build();
    let mut buf = Vec::new();
    let mut writer =
        ArrowWriter::try_new(&mut buf, batch.schema(), Some(props)).map_err(parquet_err(path))?;
    writer.write(batch).map_err(parquet_err(path))?;
    writer.close().map_err(parquet_err(path))?;
    Ok(buf)
}

/// Write a run table as an Arrow IPC file.
pub fn write_ipc(table: &RunTable, path: &Path) -> Result<()> {
    write_atomic(path, |w| {
        let bytes = ipc_bytes(table.batch(), path)?;
        std::io::Write::write_all(w, &bytes).map_err(io_err(path, "write"))
    })
}

/// Serialize a batch to Arrow IPC file bytes.
pub fn ipc_bytes(batch: &RecordBatch, path: &Path) -> Result<Vec<u8>> {
    let mut buf = Vec::new();
    {
        let mut writer = arrow_ipc::writer::FileWriter::try_new(&mut buf, batch.schema_ref())
            .map_err(arrow_err(path))?;
        writer.write(batch).map_err(arrow_err(path))?;
        writer.finish().map_err(arrow_err(path))?;
    }
    Ok(buf)
}

/// Write by extension (`.parquet` or `.arrow`/`.ipc`/`.feather`).
pub fn write_table(table: &RunTable, path: &Path) -> Result<()> {
    match TableFormat::from_path(path) {
        Some(TableFormat::Parquet) => write_parquet(table, path),
        Some(TableFormat::Ipc) => write_ipc(table, path),
        None => Err(IngestError::UnknownFormat {
            path: path.to_path_buf(),
            reason: "output must end in .parquet or .arrow".into(),
        }),
    }
}

fn concat(batches: Vec<RecordBatch>, path: &Path) -> Result<RecordBatch> {
    match batches.len() {
        0 => Err(IngestError::Empty {
            path: path.to_path_buf(),
            what: "no record batches".into(),
        }),
        1 => Ok(batches.into_iter().next().expect("one")),
        _ => {
            let schema = batches[0].schema();
            // concatenate column-wise by hand: all columns are f64 in a valid run table
            let mut cols = Vec::with_capacity(schema.fields().len());
            for i in 0..schema.fields().len() {
                let mut v: Vec<f64> = Vec::new();
                for b in &batches {
                    let a = b
                        .column(i)
                        .as_any()
                        .downcast_ref::<arrow_array::Float64Array>()
                        .ok_or_else(|| IngestError::InvalidTable {
                            path: path.to_path_buf(),
                            place: crate::Place::Key(schema.field(i).name().clone()),
                            reason: "column is not Float64".into(),
                        })?;
                    v.extend_from_slice(a.values());
                }
                cols.push(std::sync::Arc::new(arrow_array::Float64Array::from(v))
                    as arrow_array::ArrayRef);
            }
            RecordBatch::try_new(schema, cols).map_err(arrow_err(path))
        }
    }
}

/// Read a run table back from Parquet (the arm model's required signals:
/// [`SignalRule::ArmModel`]).
pub fn read_parquet(path: &Path) -> Result<RunTable> {
    read_parquet_with(path, SignalRule::ArmModel)
}

/// [`read_parquet`] under `rule` ([`SignalRule::AnyColumns`]: any numeric columns).
pub fn read_parquet_with(path: &Path, rule: SignalRule) -> Result<RunTable> {
    use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
    let file = std::fs::File::open(path).map_err(io_err(path, "open"))?;
    let builder = ParquetRecordBatchReaderBuilder::try_new(file).map_err(parquet_err(path))?;
    let schema = builder.schema().clone();
    let reader = builder.build().map_err(parquet_err(path))?;
    let batches = reader
        .collect::<Result<Vec<_>, _>>()
        .map_err(arrow_err(path))?;
    let batch = concat(batches, path)?;
    // the reader's batches carry the schema with its metadata; make sure it is kept
    let batch = batch.with_schema(schema).map_err(arrow_err(path))?;
    let table = RunTable::from_batch(batch, path)?;
    table.require(rule, path)?;
    Ok(table)
}

/// Read a run table back from an Arrow IPC file ([`SignalRule::ArmModel`]).
pub fn read_ipc(path: &Path) -> Result<RunTable> {
    read_ipc_with(path, SignalRule::ArmModel)
}

/// [`read_ipc`] under `rule` ([`SignalRule::AnyColumns`]: any numeric columns).
pub fn read_ipc_with(path: &Path, rule: SignalRule) -> Result<RunTable> {
    let bytes = std::fs::read(path).map_err(io_err(path, "read"))?;
    read_ipc_bytes_with(&bytes, path, rule)
}

/// Read a run table from Arrow IPC file bytes ([`SignalRule::ArmModel`]).
pub fn read_ipc_bytes(bytes: &[u8], path: &Path) -> Result<RunTable> {
    read_ipc_bytes_with(bytes, path, SignalRule::ArmModel)
}

/// [`read_ipc_bytes`] under `rule`.
pub fn read_ipc_bytes_with(bytes: &[u8], path: &Path, rule: SignalRule) -> Result<RunTable> {
    let reader = arrow_ipc::reader::FileReader::try_new(std::io::Cursor::new(bytes), None)
        .map_err(arrow_err(path))?;
    let schema = reader.schema();
    let batches = reader
        .collect::<Result<Vec<_>, _>>()
        .map_err(arrow_err(path))?;
    let batch = concat(batches, path)?
        .with_schema(schema)
        .map_err(arrow_err(path))?;
    let table = RunTable::from_batch(batch, path)?;
    table.require(rule, path)?;
    Ok(table)
}
