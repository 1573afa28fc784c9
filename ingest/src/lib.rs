//! flexarm-ingest: logged runs (CSV, MCAP with ROS 2 CDR or JSON messages, MATLAB MAT-files,
//! foreign logs through source profiles) into the canonical run table, an Arrow `RecordBatch`, and back out as
//! Parquet, Arrow IPC, CSV or MCAP.
//!
//! ```no_run
//! use flexarm_ingest::{read_run, ReadOptions, Role};
//! let run = read_run("runs/step-01.mcap".as_ref(), &ReadOptions::default())?;
//! let force = run.signal(Role::Force).expect("force logged");
//! println!("{} samples, dt = {:?} s, peak force {} N", run.len(), run.sample_period_s(),
//!          force.iter().cloned().fold(f64::MIN, f64::max));
//! flexarm_ingest::write_table(&run, "out/step-01.parquet".as_ref())?;
//! # Ok::<(), flexarm_ingest::IngestError>(())
//! ```
//!
//! A run read for fitting the arm model must hold the run format's required signals
//! (`tau_cmd`, and one of `theta`, `force`, `strain`; [`SignalRule::ArmModel`], the default);
//! `ReadOptions { signals: SignalRule::AnyColumns, .. }` reads any numeric columns, for a
//! frequency response or a look at a file, with every other check unchanged.
//!
//! The formats are those of `run-format.md`; the only "physics" here is unit conversion of raw
//! counts through the signal chain of Fig. 4 of the seed paper ([`SignalChain::paper`]).
//!
//! # Limitations
//!
//! - Files are read whole into memory (bounded by the file size; claimed lengths are checked
//!   against it, see [`mcap_read`]).
//! - Alignment picks the nearest measured sample of each signal for every command instant; it
//!   never interpolates, so a slower topic repeats its samples (the reach is reported).
//! - Only the ROS 2 types of the run format are decoded; CDR is plain CDR (not XCDR2).
//! - MCAP topics are checked for increasing stamps per topic; out-of-order recordings are refused,
//!   not re-sorted.
//! - MAT-files of MATLAB v7.3 (HDF5) and v4 are refused with a `save -v7` hint; struct fields
//!   are not descended into ([`mat`]).
#![warn(missing_docs)]

pub mod align;
pub mod arrow_io;
pub mod atomic;
pub mod campaign;
pub mod csv;
mod error;
pub mod inspect;
pub mod mat;
pub mod mcap_read;
pub mod mcap_write;
pub mod profile;
pub mod ros;
mod signal;
mod table;

pub use arrow_io::{
    read_ipc, read_ipc_with, read_parquet, read_parquet_with, write_ipc, write_parquet,
    write_table, TableFormat,
};
pub use atomic::{replace_dir, write_atomic, write_bytes_atomic, StagedDir};
pub use csv::{read_csv, read_csv_with, write_csv, CsvWriteOptions};
pub use error::{ChannelFound, IngestError, Place, Result};
pub use mcap_read::{read_mcap, read_mcap_with, McapReadOptions, TopicMap};
pub use mcap_write::{
    write_mcap, write_table_mcap, McapCompression, McapRun, McapWriteOptions, TopicData,
    TopicSeries,
};
pub use profile::SourceProfile;
pub use ros::Encoding;
pub use signal::{Role, SignalChain};
pub use table::{median_spacing, validate_metadata, Metadata, RunTable, SignalRule};

use std::path::Path;

/// Options for [`read_run`] / [`read_run_segments`].
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ReadOptions {
    /// MCAP options (topics, truncation, gap tolerance, splitting).
    pub mcap: McapReadOptions,
    /// Signal chain for raw-count columns (default: the paper's).
    pub chain: SignalChain,
    /// Read text files with this profile instead of the flexarm CSV form, and MAT-files'
    /// variables by its mapping instead of by their names.
    pub profile: Option<SourceProfile>,
    /// Which signals the run must hold: the arm model's (the default, for fitting) or any
    /// numeric columns (spectra, inspection).
    pub signals: SignalRule,
}

/// The forms a run file can take.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RunFormat {
    /// Flexarm CSV (or a foreign text log, with a profile).
    Text,
    /// MCAP.
    Mcap,
    /// A run table written by `flexarm ingest`.
    Table(TableFormat),
    /// A MATLAB MAT-file (level 5: v5 to v7; v7.3 is refused when read).
    Mat,
}

/// Tell the form of a file from its first bytes, then its extension.
pub fn detect_format(path: &Path) -> Result<RunFormat> {
    use std::io::Read;
    let mut head = [0u8; 8];
    let n = std::fs::File::open(path)
        .and_then(|mut f| f.read(&mut head))
        .map_err(error::io_err(path, "open"))?;
    if n > 0 && mcap::MAGIC.starts_with(&head[..n.min(8)]) && n >= 2 {
        return Ok(RunFormat::Mcap);
    }
    if n >= 4 && &head[..4] == b"PAR1" {
        return Ok(RunFormat::Table(TableFormat::Parquet));
    }
    if n >= 6 && &head[..6] == b"ARROW1" {
        return Ok(RunFormat::Table(TableFormat::Ipc));
    }
    if n >= 7 && &head[..7] == b"MATLAB " {
        return Ok(RunFormat::Mat);
    }
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    match ext.as_str() {
        "csv" | "txt" | "tsv" | "dat" => Ok(RunFormat::Text),
        "mcap" => Ok(RunFormat::Mcap),
        "mat" => Ok(RunFormat::Mat),
        _ => match TableFormat::from_path(path) {
            Some(f) => Ok(RunFormat::Table(f)),
            None => Err(IngestError::UnknownFormat {
                path: path.to_path_buf(),
                reason: format!(
                    "extension `.{ext}` is none of .csv, .txt, .mcap, .mat, .parquet, .arrow"
                ),
            }),
        },
    }
}

/// Read one run file into its run tables: one table, or several when
/// `opts.mcap.split_gaps` split an MCAP run at alignment gaps.
pub fn read_run_segments(path: &Path, opts: &ReadOptions) -> Result<Vec<RunTable>> {
    let rule = opts.signals;
    match detect_format(path)? {
        RunFormat::Mcap => read_mcap_with(path, &opts.mcap, rule),
        RunFormat::Text => Ok(vec![match &opts.profile {
            Some(p) => p.read_with(path, &opts.chain, rule)?,
            None => read_csv_with(path, &opts.chain, rule)?,
        }]),
        RunFormat::Table(TableFormat::Parquet) => Ok(vec![read_parquet_with(path, rule)?]),
        RunFormat::Table(TableFormat::Ipc) => Ok(vec![read_ipc_with(path, rule)?]),
        RunFormat::Mat => Ok(vec![mat::read_mat_with(
            path,
            opts.profile.as_ref(),
            &opts.chain,
            rule,
        )?]),
    }
}

/// Read one run file into one run table (gaps are an error here, whatever `split_gaps` says).
pub fn read_run(path: &Path, opts: &ReadOptions) -> Result<RunTable> {
    let mut o = opts.clone();
    o.mcap.split_gaps = false;
    let mut runs = read_run_segments(path, &o)?;
    Ok(runs.remove(0))
}
