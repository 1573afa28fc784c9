//! MATLAB MAT-files: the level-5 format of MATLAB v5, v6 and v7 (v7's zlib-compressed
//! variables included), read into the canonical run table.
//!
//! ```no_run
//! use flexarm_ingest::{mat, SignalChain, SignalRule};
//! let file = mat::read_mat_file("lab/step-01.mat".as_ref())?;
//! for v in &file.variables {
//!     println!("{} {} {:?}", v.name, v.class, v.dims);
//! }
//! let run = mat::read_mat_with("lab/step-01.mat".as_ref(), None, &SignalChain::paper(),
//!                              SignalRule::ArmModel)?;
//! # Ok::<(), flexarm_ingest::IngestError>(())
//! ```
//!
//! # Variables to columns
//!
//! - A real numeric variable (`double`, `single`, the integer classes, `logical`) that is a
//!   vector, `N×1` or `1×N`, is the column of its own name.
//! - An `N×K` matrix (`N, K > 1`) gives `K` columns: samples run down the rows, column `k` is
//!   named `NAME_k` (1-based, as in MATLAB: `data(:,2)` is `data_2`).
//! - A variable of one element is a scalar: it goes to the run metadata under its own name
//!   (`sample_period_s`, `kf`, ...) and can give the sample rate (a profile's
//!   `sample_rate_variable`); `logical` scalars and `0`/`1` for `contact` are `true`/`false`.
//! - A `char` row vector goes to the metadata as text (`run_id = 'step-01'`).
//! - Everything else (complex, sparse, N-D arrays, `struct`, `cell`, objects, empty arrays) is
//!   listed by [`crate::inspect`] and left out; a profile that maps one is an error naming it.
//!
//! Which column is which: with a source profile ([`crate::SourceProfile`]) the columns are mapped
//! by name exactly as a text log's (`time_column`, or `sample_rate_hz` / `sample_rate_variable`,
//! and `[[map]]` entries whose `column` is a variable or `NAME_k`). Without one, the canonical
//! names are taken as they are: `t` (or, lacking it, a scalar `sample_period_s`), `tau_cmd`,
//! `theta`, ..., the raw-count names (`tau_cmd_counts`, ...) through the signal chain, and the
//! other columns of the same length as extra signals; columns of another length are left out.
//!
//! # Why not the `matfile` crate
//!
//! `matfile` 0.5 (the maintained Rust reader) was evaluated and not taken: it rejects whole files
//! holding an `int32` variable (its class table maps `int32` to `uint32`), stops silently at a
//! truncated last variable (a partial table, which the run format forbids), prints to stdout
//! (which `--json` reserves for the one JSON object), ignores `char`, `struct` and `cell`
//! variables entirely (so `inspect` could not list them) and reports errors without a place.
//! The level-5 layout of numeric arrays is small (one tagged element per variable); this module
//! reads it with byte offsets in every error and `miniz_oxide` for the zlib streams.
//!
//! # Limitations
//!
//! - v7.3 files are HDF5 and v4 files predate the level-5 format: both are refused with the
//!   `save -v7` hint (no pure-Rust HDF5 reader is at hand).
//! - A compressed variable may inflate to at most [`MAX_INFLATED_BYTES`].
//! - Values of `int64`/`uint64` beyond 2^53 lose precision in `f64`.
//! - Struct fields are not descended into: save the signals as top-level variables
//!   (`save('run.mat', '-struct', 's')` does it for a struct `s`).

use crate::error::{io_err, IngestError, Place, Result};
use crate::profile::{Clock, Mapping, Origin, Source, SourceColumn, SourceProfile};
use crate::signal::{Role, SignalChain};
use crate::table::{RunTable, SignalRule};
use serde::Serialize;
use std::path::Path;

/// The most bytes one compressed variable may inflate to (1 GiB).
pub const MAX_INFLATED_BYTES: usize = 1 << 30;

/// The 8-byte signature of an HDF5 file (a v7.3 MAT-file is one, after a 512-byte user block).
const HDF5_SIGNATURE: &[u8; 8] = b"\x89HDF\r\n\x1a\n";

// Data types of the level-5 format (MATLAB's "MAT-File Format", Table 1-1).
const MI_INT8: u32 = 1;
const MI_UINT8: u32 = 2;
const MI_INT16: u32 = 3;
const MI_UINT16: u32 = 4;
const MI_INT32: u32 = 5;
const MI_UINT32: u32 = 6;
const MI_SINGLE: u32 = 7;
const MI_DOUBLE: u32 = 9;
const MI_INT64: u32 = 12;
const MI_UINT64: u32 = 13;
const MI_MATRIX: u32 = 14;
const MI_COMPRESSED: u32 = 15;
const MI_UTF8: u32 = 16;
const MI_UTF16: u32 = 17;
const MI_UTF32: u32 = 18;

/// What a variable holds, as far as this reader takes it.
#[derive(Debug, Clone, PartialEq)]
pub enum MatData {
    /// Real numeric values as `f64`, column-major (MATLAB's order).
    Numeric(Vec<f64>),
    /// A `char` row vector.
    Text(String),
    /// Not read, and why (`complex`, `sparse`, `struct`, `char matrix`, ...).
    NotRead(String),
}

/// One variable of a MAT-file.
#[derive(Debug, Clone, PartialEq)]
pub struct MatVariable {
    /// Variable name.
    pub name: String,
    /// MATLAB class (`double`, `single`, `int32`, `logical`, `char`, `struct`, `cell`, ...).
    pub class: String,
    /// Dimensions.
    pub dims: Vec<usize>,
    /// Stored zlib-compressed (v7).
    pub compressed: bool,
    /// 1-based position among the file's data elements.
    pub index: usize,
    /// Byte offset of its data element.
    pub offset: u64,
    /// The values.
    pub data: MatData,
}

impl MatVariable {
    /// Number of elements (product of the dimensions).
    pub fn numel(&self) -> usize {
        self.dims.iter().product()
    }

    /// `5000x3`, MATLAB's way of writing a size.
    pub fn size_text(&self) -> String {
        self.dims
            .iter()
            .map(|d| d.to_string())
            .collect::<Vec<_>>()
            .join("x")
    }

    /// The value as a scalar, for a real numeric variable of one element.
    pub fn scalar(&self) -> Option<f64> {
        match &self.data {
            MatData::Numeric(v) if v.len() == 1 => Some(v[0]),
            _ => None,
        }
    }

    /// What this variable gives a run table: columns, a scalar, text, or nothing (and why).
    pub fn kind(&self) -> VariableKind {
        match &self.data {
            MatData::NotRead(why) => VariableKind::Skipped(why.clone()),
            MatData::Text(_) => VariableKind::Text,
            MatData::Numeric(v) => {
                if v.is_empty() {
                    VariableKind::Skipped("empty".into())
                } else if v.len() == 1 {
                    VariableKind::Scalar
                } else {
                    match *self.dims.as_slice() {
                        [rows, cols] if rows > 1 && cols > 1 => VariableKind::Matrix { rows, cols },
                        [_, _] => VariableKind::Vector,
                        _ => VariableKind::Skipped(format!("{}-D array", self.dims.len())),
                    }
                }
            }
        }
    }
}

/// How a variable enters a run table (see the module docs).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum VariableKind {
    /// One column of its own name.
    Vector,
    /// Columns `NAME_1 .. NAME_cols` of `rows` samples.
    Matrix {
        /// Samples per column.
        rows: usize,
        /// Number of columns.
        cols: usize,
    },
    /// One value: metadata (and a possible sample rate).
    Scalar,
    /// A `char` row: metadata text.
    Text,
    /// Left out, and why.
    Skipped(String),
}

/// A parsed MAT-file.
#[derive(Debug, Clone, PartialEq)]
pub struct MatFile {
    /// The header's descriptive text (`MATLAB 5.0 MAT-file, Platform: ..., Created on: ...`).
    pub header: String,
    /// Written big-endian (`MI`) rather than little-endian (`IM`).
    pub big_endian: bool,
    /// The variables, in file order.
    pub variables: Vec<MatVariable>,
}

/// Facts of a MAT-file for `inspect`.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct MatFacts {
    /// The header's descriptive text.
    pub header: String,
    /// Byte order: `little` or `big`.
    pub byte_order: String,
    /// How many variables are stored compressed.
    pub compressed_variables: usize,
}

impl MatFile {
    /// The variable of this name.
    pub fn get(&self, name: &str) -> Option<&MatVariable> {
        self.variables.iter().find(|v| v.name == name)
    }

    /// The columns, scalars and metadata of the file (see the module docs for the rule).
    pub(crate) fn source(&self, path: &Path) -> Result<Source> {
        let mut src = Source {
            noun: "variable",
            ..Source::default()
        };
        for v in &self.variables {
            match (v.kind(), &v.data) {
                (VariableKind::Vector, MatData::Numeric(x)) => src.columns.push(SourceColumn {
                    name: v.name.clone(),
                    values: x.clone(),
                    origin: Origin::MatVector,
                }),
                (VariableKind::Matrix { rows, cols }, MatData::Numeric(x)) => {
                    // column-major: column k is the k-th run of `rows` values
                    for (k, col) in x.chunks_exact(rows).take(cols).enumerate() {
                        src.columns.push(SourceColumn {
                            name: format!("{}_{}", v.name, k + 1),
                            values: col.to_vec(),
                            origin: Origin::MatColumn(v.name.clone(), k + 1),
                        });
                    }
                }
                (VariableKind::Scalar, MatData::Numeric(x)) => {
                    let value = x[0];
                    src.scalars.push((v.name.clone(), value));
                    let text = if v.class == "logical"
                        || (matches!(v.name.as_str(), "contact" | "truncated")
                            && (value == 0.0 || value == 1.0))
                    {
                        (value != 0.0).to_string()
                    } else {
                        value.to_string()
                    };
                    src.meta.push((v.name.clone(), text));
                }
                (VariableKind::Text, MatData::Text(t)) => {
                    src.meta.push((v.name.clone(), t.clone()))
                }
                (VariableKind::Skipped(why), _) => src.skipped.push((
                    v.name.clone(),
                    format!("{} ({} {})", why, v.size_text(), v.class),
                )),
                _ => {}
            }
        }
        for (j, c) in src.columns.iter().enumerate() {
            if src.columns[..j].iter().any(|o| o.name == c.name) {
                return Err(IngestError::DuplicateColumn {
                    path: path.to_path_buf(),
                    place: src.place_of_column(j),
                    column: format!(
                        "{} (a vector of this name and the column of a matrix)",
                        c.name
                    ),
                });
            }
        }
        Ok(src)
    }

    /// Facts for `inspect`.
    pub fn facts(&self) -> MatFacts {
        MatFacts {
            header: self.header.clone(),
            byte_order: if self.big_endian { "big" } else { "little" }.into(),
            compressed_variables: self.variables.iter().filter(|v| v.compressed).count(),
        }
    }
}

/// Read a MAT-file into a run table: with `profile`, its variables mapped as the profile says;
/// without, by their canonical names (see the module docs). The run must hold the signals
/// `rule` asks for.
pub fn read_mat_with(
    path: &Path,
    profile: Option<&SourceProfile>,
    chain: &SignalChain,
    rule: SignalRule,
) -> Result<RunTable> {
    let file = read_mat_file(path)?;
    mat_to_table(&file, path, profile, chain, rule)
}

/// [`read_mat_with`] on a parsed file.
pub fn mat_to_table(
    file: &MatFile,
    path: &Path,
    profile: Option<&SourceProfile>,
    chain: &SignalChain,
    rule: SignalRule,
) -> Result<RunTable> {
    let src = file.source(path)?;
    match profile {
        Some(p) => {
            let chain = chain
                .with_overrides(&p.signal_chain)
                .expect("validated at load");
            let clock = p.clock(&src, path)?;
            p.map_source(&src, clock, path, &chain, rule)
        }
        None => {
            let (p, clock) = default_mapping(&src, path)?;
            let chain = chain
                .with_overrides(src.meta.iter().map(|(k, v)| (k, v)))
                .map_err(|(k, v)| IngestError::BadMetadata {
                    path: path.to_path_buf(),
                    place: src.place_of_meta(&k),
                    value: v,
                    expected: "positive finite float".into(),
                })?;
            p.map_source(&src, clock, path, &chain, rule)
        }
    }
}

/// The mapping without a profile: canonical names as they are, raw counts through the chain,
/// `t` or a scalar `sample_period_s` for the time.
fn default_mapping(src: &Source, path: &Path) -> Result<(SourceProfile, Clock)> {
    let clock = if src.columns.iter().any(|c| c.name == "t") {
        Clock::Column("t".into(), 1.0)
    } else if let Some((_, dt)) = src.scalars.iter().find(|(n, _)| n == "sample_period_s") {
        if !(dt.is_finite() && *dt > 0.0) {
            return Err(IngestError::BadMetadata {
                path: path.to_path_buf(),
                place: Place::MatVariable {
                    name: "sample_period_s".into(),
                    at: None,
                },
                value: dt.to_string(),
                expected: "positive sample period in seconds".into(),
            });
        }
        Clock::PeriodS(*dt)
    } else {
        return Err(IngestError::MissingSignal {
            path: path.to_path_buf(),
            signal: "t".into(),
            detail: format!(
                "no variable `t` and no scalar `sample_period_s`; the variables are {} \
                 (a source profile can name the time variable or the sample rate)",
                crate::profile::list(src.columns.iter().map(|c| c.name.as_str()))
            ),
        });
    };
    let chain = SignalChain::paper();
    let mut map: Vec<Mapping> = Vec::new();
    // tau_cmd first: without a time variable the first mapping's length is the run's
    let mut by_role: Vec<(Role, Mapping)> = Vec::new();
    for c in &src.columns {
        let (role, counts) = if let Some(r) = Role::from_column(&c.name) {
            (r, false)
        } else if let Some((r, _)) = chain.counts_column(&c.name) {
            (r, true)
        } else {
            continue;
        };
        if let Some((_, other)) = by_role.iter().find(|(r, _)| *r == role) {
            return Err(IngestError::DuplicateColumn {
                path: path.to_path_buf(),
                place: Place::MatVariable {
                    name: c.name.as_str().into(),
                    at: None,
                },
                column: format!("{} (also given by `{}`)", role.column(), other.column),
            });
        }
        by_role.push((
            role,
            Mapping {
                column: c.name.clone(),
                role: Some(role),
                name: None,
                scale: 1.0,
                offset: 0.0,
                chain: counts,
            },
        ));
    }
    by_role.sort_by_key(|(r, _)| *r);
    map.extend(by_role.into_iter().map(|(_, m)| m));
    Ok((SourceProfile::implicit(map), clock))
}

/// Read and parse a MAT-file.
pub fn read_mat_file(path: &Path) -> Result<MatFile> {
    let bytes = std::fs::read(path).map_err(io_err(path, "read"))?;
    parse_mat(&bytes, path)
}

fn version_error(path: &Path, version: &str) -> IngestError {
    IngestError::MatVersion {
        path: path.to_path_buf(),
        version: version.into(),
        file: path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "run.mat".into()),
    }
}

fn file_error(path: &Path, reason: impl Into<String>) -> IngestError {
    IngestError::Mat {
        path: path.to_path_buf(),
        place: Place::File,
        reason: reason.into(),
    }
}

/// Parse MAT-file bytes (`path` names the file in errors).
pub fn parse_mat(bytes: &[u8], path: &Path) -> Result<MatFile> {
    if bytes.is_empty() {
        return Err(IngestError::Empty {
            path: path.to_path_buf(),
            what: "no bytes".into(),
        });
    }
    if bytes.starts_with(HDF5_SIGNATURE) || bytes.get(512..520) == Some(HDF5_SIGNATURE.as_slice()) {
        return Err(version_error(path, "MATLAB v7.3 (HDF5)"));
    }
    let starts_like_mat = bytes.starts_with(b"MATLAB");
    if bytes.len() < 128 {
        return Err(if starts_like_mat {
            file_error(
                path,
                format!(
                    "truncated MAT-file: the 128-byte header ends at byte {}",
                    bytes.len()
                ),
            )
        } else {
            file_error(path, "not a MAT-file (shorter than the 128-byte header)")
        });
    }
    // Level 5 begins with text; a v4 file begins with a binary type word that has zero bytes.
    if bytes[..4].contains(&0) {
        return Err(version_error(path, "MATLAB v4 (or not a MAT-file at all)"));
    }
    let big_endian = match &bytes[126..128] {
        b"IM" => false,
        b"MI" => true,
        other => {
            return Err(file_error(
                path,
                format!(
                    "not a level-5 MAT-file: bytes 126-127 are {other:02x?}, not the endian \
                     indicator `IM` or `MI`"
                ),
            ))
        }
    };
    let header = String::from_utf8_lossy(&bytes[..116])
        .trim_end_matches(['\0', ' '])
        .to_string();
    let version = if big_endian {
        u16::from_be_bytes([bytes[124], bytes[125]])
    } else {
        u16::from_le_bytes([bytes[124], bytes[125]])
    };
    if version == 0x0200 || header.starts_with("MATLAB 7.3") {
        return Err(version_error(path, "MATLAB v7.3 (HDF5)"));
    }
    if version != 0x0100 {
        return Err(file_error(
            path,
            format!("unknown MAT-file version 0x{version:04x} at byte 124 (level 5 is 0x0100)"),
        ));
    }
    let mut variables: Vec<MatVariable> = Vec::new();
    let mut pos = 128usize;
    let mut index = 0usize;
    while pos < bytes.len() {
        index += 1;
        let offset = pos as u64;
        let place = |name: Option<&str>| Place::MatElement {
            index,
            name: name.map(Box::from),
            offset,
        };
        let rest = &bytes[pos..];
        if rest.len() < 8 {
            // MATLAB never writes a partial tag; zero padding at the end is harmless
            if rest.iter().all(|b| *b == 0) {
                break;
            }
            return Err(truncated(path, place(None), 8, rest.len()));
        }
        let (ty, n) = (word(&rest[..4], big_endian), word(&rest[4..8], big_endian));
        if ty >> 16 != 0 {
            return Err(IngestError::Mat {
                path: path.to_path_buf(),
                place: place(None),
                reason: "a small data element where a variable belongs".into(),
            });
        }
        let n = n as usize;
        if n > rest.len() - 8 {
            return Err(truncated(path, place(None), n, rest.len() - 8));
        }
        let body = &rest[8..8 + n];
        let var = match ty {
            MI_MATRIX => parse_matrix(body, big_endian, false, path, index, offset)?,
            MI_COMPRESSED => {
                let inflated = miniz_oxide::inflate::decompress_to_vec_zlib_with_limit(
                    body,
                    MAX_INFLATED_BYTES,
                )
                .map_err(|e| IngestError::Mat {
                    path: path.to_path_buf(),
                    place: place(None),
                    reason: format!("compressed variable does not inflate: {e}"),
                })?;
                if inflated.len() < 8 {
                    return Err(IngestError::Mat {
                        path: path.to_path_buf(),
                        place: place(None),
                        reason: format!(
                            "compressed variable inflates to {} bytes, less than a tag",
                            inflated.len()
                        ),
                    });
                }
                let (ity, inn) = (
                    word(&inflated[..4], big_endian),
                    word(&inflated[4..8], big_endian) as usize,
                );
                if ity != MI_MATRIX {
                    return Err(IngestError::Mat {
                        path: path.to_path_buf(),
                        place: place(None),
                        reason: format!(
                            "compressed element holds data type {ity}, not a matrix (14)"
                        ),
                    });
                }
                if inn > inflated.len() - 8 {
                    return Err(IngestError::Mat {
                        path: path.to_path_buf(),
                        place: place(None),
                        reason: format!(
                            "compressed variable claims {inn} bytes but inflates to {}",
                            inflated.len() - 8
                        ),
                    });
                }
                parse_matrix(&inflated[8..8 + inn], big_endian, true, path, index, offset)?
            }
            other => {
                return Err(IngestError::Mat {
                    path: path.to_path_buf(),
                    place: place(None),
                    reason: format!(
                        "data type {other} where a variable (matrix 14 or compressed 15) belongs"
                    ),
                })
            }
        };
        // uncompressed elements end on an 8-byte boundary; compressed ones are not padded
        let pad = if ty == MI_COMPRESSED {
            0
        } else {
            (8 - n % 8) % 8
        };
        pos = (pos + 8 + n + pad).min(bytes.len());
        // an element without a name is the subsystem data (class objects), not a variable
        let Some(var) = var else { continue };
        if let Some(first) = variables.iter().find(|v| v.name == var.name) {
            return Err(IngestError::Mat {
                path: path.to_path_buf(),
                place: place(Some(&var.name)),
                reason: format!(
                    "the name is used again (first by data element {} at byte {})",
                    first.index, first.offset
                ),
            });
        }
        variables.push(var);
    }
    Ok(MatFile {
        header,
        big_endian,
        variables,
    })
}

fn truncated(path: &Path, place: Place, needed: usize, available: usize) -> IngestError {
    IngestError::Mat {
        path: path.to_path_buf(),
        place,
        reason: format!(
            "truncated MAT-file: the element needs {needed} bytes but only {available} remain"
        ),
    }
}

fn word(b: &[u8], big: bool) -> u32 {
    let a = [b[0], b[1], b[2], b[3]];
    if big {
        u32::from_be_bytes(a)
    } else {
        u32::from_le_bytes(a)
    }
}

/// Sub-elements of a matrix element, in order.
struct Subs<'a> {
    bytes: &'a [u8],
    pos: usize,
    big: bool,
}

impl<'a> Subs<'a> {
    /// The next sub-element's data type and data (small or normal form); `what` names it for
    /// the error.
    fn next(&mut self, what: &str) -> std::result::Result<(u32, &'a [u8]), String> {
        let rest = &self.bytes[self.pos.min(self.bytes.len())..];
        if rest.len() < 8 {
            return Err(format!(
                "the {what} is missing: {} bytes remain of the matrix element, a tag needs 8",
                rest.len()
            ));
        }
        let first = word(&rest[..4], self.big);
        if first >> 16 != 0 {
            // small element: type in the low half, size in the high half, data in bytes 4..8
            let (ty, n) = (first & 0xffff, (first >> 16) as usize);
            if n > 4 {
                return Err(format!(
                    "the {what}'s small tag claims {n} bytes (at most 4)"
                ));
            }
            self.pos += 8;
            return Ok((ty, &rest[4..4 + n]));
        }
        let n = word(&rest[4..8], self.big) as usize;
        if n > rest.len() - 8 {
            return Err(format!(
                "the {what} claims {n} bytes but only {} remain of the matrix element",
                rest.len() - 8
            ));
        }
        self.pos += 8 + n + (8 - n % 8) % 8;
        Ok((first, &rest[8..8 + n]))
    }
}

fn class_name(code: u32, logical: bool) -> String {
    match code {
        1 => "cell",
        2 => "struct",
        3 => "object",
        4 => "char",
        5 => "sparse",
        6 => "double",
        7 => "single",
        8 => "int8",
        9 if logical => "logical",
        9 => "uint8",
        10 => "int16",
        11 => "uint16",
        12 => "int32",
        13 => "uint32",
        14 => "int64",
        15 => "uint64",
        16 => "function_handle",
        17 => "opaque",
        _ => return format!("class {code}"),
    }
    .to_string()
}

/// Parse a matrix element's body. `Ok(None)` for an element without a name (the subsystem
/// data MATLAB appends for class objects).
fn parse_matrix(
    body: &[u8],
    big: bool,
    compressed: bool,
    path: &Path,
    index: usize,
    offset: u64,
) -> Result<Option<MatVariable>> {
    let mut name: Option<String> = None;
    let where_ = if compressed {
        " (inside its compressed data)"
    } else {
        ""
    };
    let fail = |name: &Option<String>, reason: String| IngestError::Mat {
        path: path.to_path_buf(),
        place: Place::MatElement {
            index,
            name: name.as_deref().map(Box::from),
            offset,
        },
        reason: format!("{reason}{where_}"),
    };
    if body.is_empty() {
        return Ok(None);
    }
    let mut subs = Subs {
        bytes: body,
        pos: 0,
        big,
    };
    let (ty, flags) = subs.next("array flags").map_err(|r| fail(&name, r))?;
    if ty != MI_UINT32 || flags.len() != 8 {
        return Err(fail(
            &name,
            format!(
                "array flags are data type {ty} of {} bytes, not uint32 of 8",
                flags.len()
            ),
        ));
    }
    let flag_word = word(&flags[..4], big);
    let class_code = flag_word & 0xff;
    let complex = flag_word & 0x0800 != 0;
    let logical = flag_word & 0x0200 != 0;
    let class = class_name(class_code, logical);
    let (ty, dim_bytes) = subs.next("dimensions").map_err(|r| fail(&name, r))?;
    if ty != MI_INT32 || dim_bytes.len() % 4 != 0 || dim_bytes.len() < 8 {
        return Err(fail(
            &name,
            format!(
                "dimensions are data type {ty} of {} bytes, not int32 of at least 2",
                dim_bytes.len()
            ),
        ));
    }
    let mut dims = Vec::with_capacity(dim_bytes.len() / 4);
    for c in dim_bytes.chunks_exact(4) {
        let d = word(c, big) as i32;
        if d < 0 {
            return Err(fail(&name, format!("negative dimension {d}")));
        }
        dims.push(d as usize);
    }
    let (ty, name_bytes) = subs.next("array name").map_err(|r| fail(&name, r))?;
    if ty != MI_INT8 && ty != MI_UINT8 && ty != MI_UTF8 {
        return Err(fail(
            &name,
            format!("the array name is data type {ty}, not int8"),
        ));
    }
    if name_bytes.is_empty() {
        return Ok(None);
    }
    name = Some(String::from_utf8_lossy(name_bytes).into_owned());
    let numel = dims
        .iter()
        .try_fold(1usize, |a, d| a.checked_mul(*d))
        .filter(|n| *n <= body.len())
        .or_else(|| (dims.contains(&0)).then_some(0));
    let Some(numel) = numel else {
        return Err(fail(
            &name,
            format!(
                "dimensions {dims:?} claim more elements than the {} bytes of the element hold",
                body.len()
            ),
        ));
    };
    let data = match class_code {
        6..=15 => {
            let (ty, real) = subs.next("real part").map_err(|r| fail(&name, r))?;
            let values = numbers(ty, real, big).map_err(|r| fail(&name, r))?;
            if values.len() != numel {
                return Err(fail(
                    &name,
                    format!(
                        "the real part holds {} values; dimensions {} need {numel}",
                        values.len(),
                        dims.iter()
                            .map(|d| d.to_string())
                            .collect::<Vec<_>>()
                            .join("x")
                    ),
                ));
            }
            if complex {
                MatData::NotRead("complex".into())
            } else {
                MatData::Numeric(values)
            }
        }
        4 => {
            let (ty, raw) = subs.next("characters").map_err(|r| fail(&name, r))?;
            let text = chars(ty, raw, big).map_err(|r| fail(&name, r))?;
            if dims.len() == 2 && (dims[0] == 1 || numel == 0) {
                MatData::Text(text)
            } else {
                MatData::NotRead("char matrix".into())
            }
        }
        5 => MatData::NotRead("sparse".into()),
        _ => MatData::NotRead(class.clone()),
    };
    Ok(Some(MatVariable {
        name: name.unwrap_or_default(),
        class,
        dims,
        compressed,
        index,
        offset,
        data,
    }))
}

fn numbers(ty: u32, b: &[u8], big: bool) -> std::result::Result<Vec<f64>, String> {
    fn conv<const N: usize>(
        b: &[u8],
        f: impl Fn([u8; N]) -> f64,
    ) -> std::result::Result<Vec<f64>, String> {
        if b.len() % N != 0 {
            return Err(format!(
                "the data's {} bytes are not a whole number of {N}-byte values",
                b.len()
            ));
        }
        Ok(b.chunks_exact(N)
            .map(|c| f(c.try_into().expect("chunk of N")))
            .collect())
    }
    macro_rules! num {
        ($t:ty, $n:literal) => {
            conv::<$n>(b, |a| {
                (if big {
                    <$t>::from_be_bytes(a)
                } else {
                    <$t>::from_le_bytes(a)
                }) as f64
            })
        };
    }
    match ty {
        MI_INT8 => num!(i8, 1),
        MI_UINT8 => num!(u8, 1),
        MI_INT16 => num!(i16, 2),
        MI_UINT16 => num!(u16, 2),
        MI_INT32 => num!(i32, 4),
        MI_UINT32 => num!(u32, 4),
        MI_SINGLE => num!(f32, 4),
        MI_DOUBLE => num!(f64, 8),
        MI_INT64 => num!(i64, 8),
        MI_UINT64 => num!(u64, 8),
        other => Err(format!(
            "numeric data of data type {other}, not a number type"
        )),
    }
}

fn chars(ty: u32, b: &[u8], big: bool) -> std::result::Result<String, String> {
    match ty {
        MI_UTF8 | MI_UINT8 | MI_INT8 => Ok(String::from_utf8_lossy(b).into_owned()),
        MI_UINT16 | MI_UTF16 => {
            if b.len() % 2 != 0 {
                return Err("UTF-16 characters of an odd number of bytes".into());
            }
            let units: Vec<u16> = b
                .chunks_exact(2)
                .map(|c| {
                    if big {
                        u16::from_be_bytes([c[0], c[1]])
                    } else {
                        u16::from_le_bytes([c[0], c[1]])
                    }
                })
                .collect();
            Ok(String::from_utf16_lossy(&units))
        }
        MI_UTF32 | MI_UINT32 | MI_INT32 => {
            if b.len() % 4 != 0 {
                return Err("UTF-32 characters of a bytes count not a multiple of 4".into());
            }
            Ok(b.chunks_exact(4)
                .map(|c| char::from_u32(word(c, big)).unwrap_or(char::REPLACEMENT_CHARACTER))
                .collect())
        }
        other => Err(format!("characters of data type {other}")),
    }
}
