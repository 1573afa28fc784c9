//! The one error type of this crate: every variant names the file and the place.

use std::fmt;
use std::path::PathBuf;

/// Where in a file something was found.
#[derive(Debug, Clone, PartialEq)]
pub enum Place {
    /// A 1-based line of a text file.
    Line(usize),
    /// A 1-based line and the column (by header name) of a text file.
    Cell {
        /// 1-based line number.
        line: usize,
        /// Column name from the header.
        column: String,
    },
    /// A message of an MCAP topic (0-based index within the topic, and its log time).
    Message {
        /// Topic name.
        topic: String,
        /// 0-based index of the message within its topic.
        index: usize,
        /// Log time of the message, nanoseconds.
        log_time_ns: u64,
    },
    /// A top-level MCAP record (0-based index, byte offset of its opcode).
    Record {
        /// 0-based index among the top-level records.
        index: usize,
        /// Byte offset of the record's opcode.
        offset: u64,
    },
    /// A row of a table (0-based).
    Row(usize),
    /// A key of a metadata map or a TOML file.
    Key(String),
    /// A variable of a MAT-file: its 1-based position among the file's data elements, its
    /// name once known, and the byte offset of its element.
    MatElement {
        /// 1-based position among the file's top-level data elements.
        index: usize,
        /// The variable's name (unknown until its name was read; boxed: it keeps the error
        /// small).
        name: Option<Box<str>>,
        /// Byte offset of the element's tag in the file.
        offset: u64,
    },
    /// A variable of a MAT-file by name, with a MATLAB index expression (`t(17)`,
    /// `data(17,2)`) when one value is meant.
    MatVariable {
        /// Variable name (boxed, as `at`).
        name: Box<str>,
        /// MATLAB expression of the value (1-based), if one is meant (boxed: it keeps the
        /// error small).
        at: Option<Box<str>>,
    },
    /// The whole file.
    File,
}

impl fmt::Display for Place {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Place::Line(l) => write!(f, "line {l}"),
            Place::Cell { line, column } => write!(f, "line {line}, column `{column}`"),
            Place::Message {
                topic,
                index,
                log_time_ns,
            } => write!(
                f,
                "topic `{topic}`, message {index} (log time {log_time_ns} ns)"
            ),
            Place::Record { index, offset } => write!(f, "record {index} at byte {offset}"),
            Place::Row(r) => write!(f, "row {r}"),
            Place::Key(k) => write!(f, "key `{k}`"),
            Place::MatElement {
                index,
                name: Some(name),
                offset,
            } => write!(
                f,
                "variable `{name}` (data element {index} at byte {offset})"
            ),
            Place::MatElement {
                index,
                name: None,
                offset,
            } => write!(f, "data element {index} at byte {offset}"),
            Place::MatVariable { name, at: None } => write!(f, "variable `{name}`"),
            Place::MatVariable { name, at: Some(at) } => write!(f, "variable `{name}` at {at}"),
            Place::File => write!(f, "whole file"),
        }
    }
}

/// Encodings and schema a channel declares.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelFound {
    /// Channel message encoding.
    pub message_encoding: String,
    /// Schema name (empty when none).
    pub schema_name: String,
    /// Schema encoding (empty when none).
    pub schema_encoding: String,
}

/// Everything that can go wrong while reading or writing run files.
#[derive(Debug, thiserror::Error)]
pub enum IngestError {
    /// The operating system refused a read or write.
    #[error("{path}: {action}: {cause}")]
    Io {
        /// File concerned.
        path: PathBuf,
        /// What was being done (`read`, `write`, `rename`, ...).
        action: &'static str,
        /// The underlying error.
        cause: std::io::Error,
    },
    /// A MAT-file (or a variable of one) that this reader cannot use.
    #[error("{path}: {place}: {reason}")]
    Mat {
        /// File concerned.
        path: PathBuf,
        /// Which data element or variable.
        place: Place,
        /// What is wrong.
        reason: String,
    },
    /// A MAT-file of a version this reader does not read (v7.3 is HDF5; v4 is pre-level-5).
    #[error("{path}: {version} MAT-file: not supported (this reader reads the level-5 format of MATLAB v5 to v7); re-save it from MATLAB as v7: `save('{file}', '-v7')` (or `save -v7 {file}`)")]
    MatVersion {
        /// File concerned.
        path: PathBuf,
        /// What was found (`MATLAB v7.3 (HDF5)`, `MATLAB v4`).
        version: String,
        /// The file's name, for the hint.
        file: String,
    },
    /// The file holds no data at all.
    #[error("{path}: empty file: {what}")]
    Empty {
        /// File concerned.
        path: PathBuf,
        /// What was missing (`no bytes`, `no data rows`, ...).
        what: String,
    },
    /// The file's extension or content is none of the run-file forms.
    #[error("{path}: not a run file this reader knows ({reason})")]
    UnknownFormat {
        /// File concerned.
        path: PathBuf,
        /// Why it was not recognised.
        reason: String,
    },
    /// A text file that is not UTF-8.
    #[error("{path}: {place}: not UTF-8 text")]
    NotUtf8 {
        /// File concerned.
        path: PathBuf,
        /// Where the bad byte is.
        place: Place,
    },
    /// A required column or signal is missing.
    #[error("{path}: missing required signal `{signal}` ({detail})")]
    MissingSignal {
        /// File concerned.
        path: PathBuf,
        /// The canonical name, e.g. `tau_cmd`.
        signal: String,
        /// What was looked at.
        detail: String,
    },
    /// The same column appears twice, or a signal in two forms (SI and counts).
    #[error("{path}: {place}: column `{column}` appears more than once")]
    DuplicateColumn {
        /// File concerned.
        path: PathBuf,
        /// Where.
        place: Place,
        /// The column name.
        column: String,
    },
    /// A row with a different number of cells than the header.
    #[error("{path}: {place}: {found} cells, the header has {expected}")]
    RaggedRow {
        /// File concerned.
        path: PathBuf,
        /// Where.
        place: Place,
        /// Number of header columns.
        expected: usize,
        /// Number of cells on this row.
        found: usize,
    },
    /// A cell that is not a number.
    #[error("{path}: {place}: `{value}` is not a number")]
    NonNumeric {
        /// File concerned.
        path: PathBuf,
        /// Where.
        place: Place,
        /// The offending text (cut to 40 characters).
        value: String,
    },
    /// NaN or an infinity.
    #[error("{path}: {place}: value {value} is not finite")]
    NonFinite {
        /// File concerned.
        path: PathBuf,
        /// Where.
        place: Place,
        /// The value.
        value: f64,
    },
    /// Time goes backwards.
    #[error("{path}: {place}: time goes backwards ({t_prev_s} s then {t_s} s)")]
    NonMonotonicTime {
        /// File concerned.
        path: PathBuf,
        /// Where.
        place: Place,
        /// Previous time, seconds.
        t_prev_s: f64,
        /// This time, seconds.
        t_s: f64,
    },
    /// The same time stamp twice in a row.
    #[error("{path}: {place}: duplicated time stamp {t_s} s")]
    DuplicateTimestamp {
        /// File concerned.
        path: PathBuf,
        /// Where.
        place: Place,
        /// The repeated time, seconds.
        t_s: f64,
    },
    /// A metadata value of the wrong type (e.g. `contact: maybe`).
    #[error("{path}: {place}: metadata value `{value}` is not a {expected}")]
    BadMetadata {
        /// File concerned.
        path: PathBuf,
        /// Where.
        place: Place,
        /// The value given.
        value: String,
        /// The type it should have (`bool`, `float`, one of ...).
        expected: String,
    },
    /// A raw-count column whose conversion needs a constant the signal chain lacks.
    #[error("{path}: column `{column}` needs signal-chain constant `{constant}`, which is not known (set it in the file's metadata or the profile)")]
    MissingConstant {
        /// File concerned.
        path: PathBuf,
        /// The raw-count column.
        column: String,
        /// The constant's name.
        constant: String,
    },
    /// The MCAP ended in the middle of a record.
    #[error("{path}: truncated MCAP: {place} needs {needed_bytes} bytes but only {available_bytes} remain; {intact_bytes} of {file_bytes} bytes ({intact_records} records) are intact (pass --allow-truncated to read them)")]
    Truncated {
        /// File concerned.
        path: PathBuf,
        /// The first incomplete record.
        place: Place,
        /// Bytes the record claims.
        needed_bytes: u64,
        /// Bytes left in the file.
        available_bytes: u64,
        /// Bytes of whole records from the start of the file.
        intact_bytes: u64,
        /// File size.
        file_bytes: u64,
        /// Whole top-level records.
        intact_records: usize,
    },
    /// A record claims more memory than this reader will allocate.
    #[error("{path}: {place}: {what} claims {claimed_bytes} bytes, more than the limit of {limit_bytes}")]
    TooLarge {
        /// File concerned.
        path: PathBuf,
        /// Where.
        place: Place,
        /// What makes the claim.
        what: String,
        /// Bytes claimed.
        claimed_bytes: u64,
        /// Limit applied.
        limit_bytes: u64,
    },
    /// The mcap crate refused the file.
    #[error("{path}: {place}: invalid MCAP: {cause}")]
    Mcap {
        /// File concerned.
        path: PathBuf,
        /// Where (as far as known).
        place: Place,
        /// The mcap crate's error.
        cause: mcap::McapError,
    },
    /// A mapped topic whose encoding or schema this reader does not know.
    #[error("{path}: topic `{topic}` (role {role}) has message encoding `{}`, schema `{}` ({}); expected {expected}", found.message_encoding, found.schema_name, found.schema_encoding)]
    UnknownSchema {
        /// File concerned.
        path: PathBuf,
        /// Topic name.
        topic: String,
        /// Role the topic is mapped to.
        role: String,
        /// What the channel declares.
        found: Box<ChannelFound>,
        /// What is accepted.
        expected: String,
    },
    /// A mapped topic with no messages (or absent when the user named it).
    #[error("{path}: topic `{topic}` (role {role}) has no messages{detail}")]
    NoMessages {
        /// File concerned.
        path: PathBuf,
        /// Topic name.
        topic: String,
        /// Role the topic is mapped to.
        role: String,
        /// Extra detail (e.g. the topics that do exist).
        detail: String,
    },
    /// A message that cannot be decoded as its schema says.
    #[error("{path}: {place}: cannot decode {type_name}: {reason}")]
    BadMessage {
        /// File concerned.
        path: PathBuf,
        /// Where.
        place: Place,
        /// The ROS type expected.
        type_name: String,
        /// What went wrong.
        reason: String,
    },
    /// A signal has no sample close enough to a command instant.
    #[error("{path}: alignment gap: signal `{signal}` has no sample within {tolerance_s} s of the tau_cmd sample at t = {t_s} s (nearest is {reach_s} s away); pass --split-gaps to split the run there, or widen the tolerance")]
    AlignmentGap {
        /// File concerned.
        path: PathBuf,
        /// Canonical signal.
        signal: String,
        /// Command time (run clock), seconds.
        t_s: f64,
        /// Distance to the nearest sample, seconds.
        reach_s: f64,
        /// Tolerance in force, seconds.
        tolerance_s: f64,
    },
    /// A source profile or option that cannot be used.
    #[error("{path}: {place}: {reason}")]
    BadConfig {
        /// File concerned (the profile, or the run file the option was applied to).
        path: PathBuf,
        /// Where.
        place: Place,
        /// What is wrong.
        reason: String,
    },
    /// Parquet encode/decode error.
    #[error("{path}: Parquet: {cause}")]
    Parquet {
        /// File concerned.
        path: PathBuf,
        /// Underlying error.
        cause: parquet::errors::ParquetError,
    },
    /// Arrow encode/decode error.
    #[error("{path}: Arrow: {cause}")]
    Arrow {
        /// File concerned.
        path: PathBuf,
        /// Underlying error.
        cause: arrow_schema::ArrowError,
    },
    /// Polars error while building the campaign table.
    #[error("{path}: campaign table: {cause}")]
    Polars {
        /// Campaign folder or file concerned.
        path: PathBuf,
        /// Underlying error.
        cause: polars::error::PolarsError,
    },
    /// A run table that breaks the run-format rules (when built or read back).
    #[error("{path}: {place}: invalid run table: {reason}")]
    InvalidTable {
        /// File concerned (or `<memory>`).
        path: PathBuf,
        /// Where.
        place: Place,
        /// What is wrong.
        reason: String,
    },
}

/// Result with [`IngestError`].
pub type Result<T, E = IngestError> = std::result::Result<T, E>;

pub(crate) fn io_err<'a>(
    path: &'a std::path::Path,
    action: &'static str,
) -> impl FnOnce(std::io::Error) -> IngestError + 'a {
    move |source| IngestError::Io {
        path: path.to_path_buf(),
        action,
        cause: source,
    }
}

/// Cut text for an error message.
pub(crate) fn clip(s: &str) -> String {
    let mut out: String = s.chars().take(40).collect();
    if s.chars().count() > 40 {
        out.push('…');
    }
    out
}
