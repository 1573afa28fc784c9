//! Delimited text: the flexarm CSV form (`run-format.md`, "CSV"), the tokenizer the source
//! profiles share, and the CSV writer.

use crate::atomic::write_atomic;
use crate::error::{clip, io_err, IngestError, Place, Result};
use crate::signal::{Role, SignalChain};
use crate::table::{check_time, validate_metadata, Metadata, RunTable, SignalRule};
use std::io::Write;
use std::path::Path;

/// How the column names of a delimited file are found.
#[derive(Debug, Clone, PartialEq)]
pub enum HeaderSpec {
    /// The first line that is neither blank nor a comment.
    FirstRow,
    /// The `n`-th comment line (1-based), after the comment prefix.
    CommentLine(usize),
    /// Names given by position; the file has no header line.
    Names(Vec<String>),
}

/// Tokenizer settings.
#[derive(Debug, Clone, PartialEq)]
pub struct TextOptions {
    /// Cell delimiter (`,` for CSV, `\t` for tab-separated).
    pub delimiter: u8,
    /// Lines starting with this are comments (metadata `key: value` when before the header).
    pub comment_prefix: String,
    /// Where the column names come from.
    pub header: HeaderSpec,
}

impl Default for TextOptions {
    fn default() -> Self {
        TextOptions {
            delimiter: b',',
            comment_prefix: "#".into(),
            header: HeaderSpec::FirstRow,
        }
    }
}

/// A parsed delimited file before roles are assigned: numbers by column.
#[derive(Debug, Clone)]
pub struct RawTable {
    /// `key: value` comment lines before the header, with their 1-based line.
    pub meta: Vec<(usize, String, String)>,
    /// Column names in file order.
    pub columns: Vec<String>,
    /// Column-major values.
    pub data: Vec<Vec<f64>>,
    /// 1-based line of each data row.
    pub row_lines: Vec<usize>,
    /// 1-based line of the header (0 when names were given).
    pub header_line: usize,
}

fn unquote(cell: &str) -> &str {
    let c = cell.trim();
    if c.len() >= 2 && c.starts_with('"') && c.ends_with('"') {
        c[1..c.len() - 1].trim()
    } else {
        c
    }
}

/// Split one line into cells; quotes (`"a,b"`, `""` escapes) are honoured when present.
fn split_cells(line: &str, delim: u8, out: &mut Vec<String>) {
    out.clear();
    if !line.as_bytes().contains(&b'"') {
        out.extend(line.split(delim as char).map(|c| c.trim().to_string()));
        return;
    }
    let mut cur = String::new();
    let mut in_quotes = false;
    let mut chars = line.chars().peekable();
    while let Some(ch) = chars.next() {
        if in_quotes {
            if ch == '"' {
                if chars.peek() == Some(&'"') {
                    cur.push('"');
                    chars.next();
                } else {
                    in_quotes = false;
                }
            } else {
                cur.push(ch);
            }
        } else if ch == '"' {
            in_quotes = true;
        } else if ch as u32 == delim as u32 {
            out.push(cur.trim().to_string());
            cur.clear();
        } else {
            cur.push(ch);
        }
    }
    out.push(cur.trim().to_string());
}

/// Parse a number cell; `Err(())` when it is not one.
#[inline]
fn parse_cell(cell: &str) -> std::result::Result<f64, ()> {
    // fast path: a plain number parses whole; anything else (spaces, quotes) goes the long way
    if let Ok(v) = fast_float2::parse::<f64, _>(cell) {
        return Ok(v);
    }
    let c = unquote(cell);
    if c.is_empty() {
        return Err(());
    }
    fast_float2::parse::<f64, _>(c).map_err(|_| ())
}

/// Tokenize a delimited text file into numbers by column.
///
/// The data rows of a large file are parsed on up to 4 threads, each on a stretch of whole
/// lines; the columns are joined in order afterwards.
pub fn parse_text(bytes: &[u8], path: &Path, opts: &TextOptions) -> Result<RawTable> {
    if bytes.is_empty() {
        return Err(IngestError::Empty {
            path: path.to_path_buf(),
            what: "no bytes".into(),
        });
    }
    let text = std::str::from_utf8(bytes).map_err(|e| IngestError::NotUtf8 {
        path: path.to_path_buf(),
        place: Place::Line(
            1 + bytes[..e.valid_up_to()]
                .iter()
                .filter(|b| **b == b'\n')
                .count(),
        ),
    })?;
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let delim = opts.delimiter;
    let prefix = opts.comment_prefix.as_str();
    let mut meta = Vec::new();
    let mut columns: Option<Vec<String>> = match &opts.header {
        HeaderSpec::Names(n) => Some(n.clone()),
        _ => None,
    };
    let mut header_line = 0;
    let mut comment_count = 0;
    let mut cells: Vec<String> = Vec::new();
    // phase 1: metadata comments and the header, line by line
    let mut offset = 0usize; // byte offset of the current line
    let mut lineno = 0usize;
    let mut data_start = text.len();
    let mut data_line = 0;
    for line in text.split_inclusive('\n') {
        lineno += 1;
        let here = offset;
        offset += line.len();
        let line = line.strip_suffix('\n').unwrap_or(line);
        let line = line.strip_suffix('\r').unwrap_or(line);
        let trimmed = line.trim();
        if trimmed.is_empty() {
            continue;
        }
        if !prefix.is_empty() && trimmed.starts_with(prefix) {
            comment_count += 1;
            let body = trimmed[prefix.len()..].trim();
            if opts.header == HeaderSpec::CommentLine(comment_count) {
                split_cells(body, delim, &mut cells);
                columns = Some(cells.iter().map(|c| unquote(c).to_string()).collect());
                header_line = lineno;
                data_start = offset;
                data_line = lineno + 1;
                break;
            } else if let Some((k, v)) = body.split_once(':') {
                let k = k.trim();
                if !k.is_empty() && !k.contains(char::is_whitespace) {
                    meta.push((lineno, k.to_string(), v.trim().to_string()));
                }
            }
            continue;
        }
        match &opts.header {
            HeaderSpec::Names(_) => {
                data_start = here;
                data_line = lineno;
            }
            HeaderSpec::CommentLine(_) => {
                return Err(IngestError::BadConfig {
                    path: path.to_path_buf(),
                    place: Place::Line(lineno),
                    reason: format!("data before the header comment line ({:?})", opts.header),
                });
            }
            HeaderSpec::FirstRow => {
                split_cells(line, delim, &mut cells);
                let names: Vec<String> = cells.iter().map(|c| unquote(c).to_string()).collect();
                // a header whose cells are all numbers is a data row: the header is missing
                if names.iter().all(|c| parse_cell(c).is_ok()) {
                    return Err(IngestError::MissingSignal {
                        path: path.to_path_buf(),
                        signal: "t".into(),
                        detail: format!("line {lineno} is numbers, but a header row naming the columns must come first"),
                    });
                }
                if let Some(j) = names.iter().position(|c| c.is_empty()) {
                    return Err(IngestError::BadConfig {
                        path: path.to_path_buf(),
                        place: Place::Line(lineno),
                        reason: format!("header cell {} is empty", j + 1),
                    });
                }
                columns = Some(names);
                header_line = lineno;
                data_start = offset;
                data_line = lineno + 1;
            }
        }
        break;
    }
    let Some(columns) = columns else {
        return Err(IngestError::Empty {
            path: path.to_path_buf(),
            what: "no header row and no data".into(),
        });
    };
    // phase 2: the data rows, split into stretches of whole lines
    let body = &text[data_start.min(text.len())..];
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get().min(4));
    let pieces = split_lines(body, if body.len() > (1 << 20) { threads } else { 1 });
    let results: Vec<Result<Rows>> = if pieces.len() == 1 {
        vec![parse_rows(pieces[0], &columns, delim, prefix, path)]
    } else {
        std::thread::scope(|s| {
            let handles: Vec<_> = pieces
                .iter()
                .map(|p| {
                    let columns = &columns;
                    s.spawn(move || parse_rows(p, columns, delim, prefix, path))
                })
                .collect();
            handles
                .into_iter()
                .map(|h| h.join().expect("row parser does not panic"))
                .collect()
        })
    };
    let ncols = columns.len();
    let mut data: Vec<Vec<f64>> = (0..ncols).map(|_| Vec::new()).collect();
    let mut row_lines = Vec::new();
    let mut first_line = data_line;
    for r in results {
        let r = r.map_err(|e| shift_line(e, first_line - 1))?;
        for (d, c) in data.iter_mut().zip(r.data) {
            if d.is_empty() {
                *d = c;
            } else {
                d.extend_from_slice(&c);
            }
        }
        row_lines.extend(r.row_lines.iter().map(|l| l + first_line - 1));
        first_line += r.lines;
    }
    if row_lines.is_empty() {
        return Err(IngestError::Empty {
            path: path.to_path_buf(),
            what: "header but no data rows".into(),
        });
    }
    // NaN and infinities parse as numbers; refuse them here with their place
    for (j, col) in data.iter().enumerate() {
        if let Some(r) = col.iter().position(|x| !x.is_finite()) {
            return Err(IngestError::NonFinite {
                path: path.to_path_buf(),
                place: Place::Cell {
                    line: row_lines[r],
                    column: columns[j].clone(),
                },
                value: col[r],
            });
        }
    }
    Ok(RawTable {
        meta,
        columns,
        data,
        row_lines,
        header_line,
    })
}

/// Up to `n` stretches of whole lines.
fn split_lines(text: &str, n: usize) -> Vec<&str> {
    let mut out = Vec::with_capacity(n);
    let mut rest = text;
    for k in (1..n).rev() {
        let want = rest.len() / (k + 1);
        match rest.as_bytes()[want..].iter().position(|b| *b == b'\n') {
            Some(p) => {
                let (a, b) = rest.split_at(want + p + 1);
                out.push(a);
                rest = b;
            }
            None => break,
        }
    }
    out.push(rest);
    out
}

/// Data rows of one stretch: columns, 1-based line of each row within the stretch, and the
/// number of lines in the stretch.
struct Rows {
    data: Vec<Vec<f64>>,
    row_lines: Vec<usize>,
    lines: usize,
}

fn parse_rows(text: &str, cols: &[String], delim: u8, prefix: &str, path: &Path) -> Result<Rows> {
    let ncols = cols.len();
    let est = text.len() / (8 * ncols.max(1)) + 1;
    let mut data: Vec<Vec<f64>> = (0..ncols).map(|_| Vec::with_capacity(est)).collect();
    let mut row_lines = Vec::with_capacity(est);
    let mut cells: Vec<String> = Vec::new();
    let mut lines = 0;
    let non_numeric = |lineno: usize, j: usize, cell: &str| IngestError::NonNumeric {
        path: path.to_path_buf(),
        place: Place::Cell {
            line: lineno,
            column: cols[j].clone(),
        },
        value: clip(cell.trim()),
    };
    for line in text.split('\n') {
        lines += 1;
        let lineno = lines;
        let line = line.strip_suffix('\r').unwrap_or(line);
        let trimmed = line.trim();
        if trimmed.is_empty() || (!prefix.is_empty() && trimmed.starts_with(prefix)) {
            continue;
        }
        let mut found = 0;
        if !line.as_bytes().contains(&b'"') {
            for (j, cell) in line.split(delim as char).enumerate() {
                if j < ncols {
                    let v = parse_cell(cell).map_err(|_| non_numeric(lineno, j, cell))?;
                    data[j].push(v);
                }
                found = j + 1;
            }
        } else {
            split_cells(line, delim, &mut cells);
            found = cells.len();
            if found == ncols {
                for (j, cell) in cells.iter().enumerate() {
                    let v = parse_cell(cell).map_err(|_| non_numeric(lineno, j, cell))?;
                    data[j].push(v);
                }
            }
        }
        if found != ncols {
            return Err(IngestError::RaggedRow {
                path: path.to_path_buf(),
                place: Place::Line(lineno),
                expected: ncols,
                found,
            });
        }
        row_lines.push(lineno);
    }
    // `split` yields one more piece than there are newlines
    let lines = if text.ends_with('\n') {
        lines - 1
    } else {
        lines
    };
    Ok(Rows {
        data,
        row_lines,
        lines,
    })
}

/// Move the line number of a row error by `by` lines.
fn shift_line(e: IngestError, by: usize) -> IngestError {
    let shift = |p: Place| match p {
        Place::Line(l) => Place::Line(l + by),
        Place::Cell { line, column } => Place::Cell {
            line: line + by,
            column,
        },
        p => p,
    };
    match e {
        IngestError::NonNumeric { path, place, value } => IngestError::NonNumeric {
            path,
            place: shift(place),
            value,
        },
        IngestError::RaggedRow {
            path,
            place,
            expected,
            found,
        } => IngestError::RaggedRow {
            path,
            place: shift(place),
            expected,
            found,
        },
        e => e,
    }
}

/// Read a flexarm CSV run file (the arm model's required signals: [`SignalRule::ArmModel`]).
pub fn read_csv(path: &Path, chain: &SignalChain) -> Result<RunTable> {
    read_csv_with(path, chain, SignalRule::ArmModel)
}

/// Read a flexarm CSV file under `rule` ([`SignalRule::AnyColumns`]: any numeric columns).
pub fn read_csv_with(path: &Path, chain: &SignalChain, rule: SignalRule) -> Result<RunTable> {
    let bytes = std::fs::read(path).map_err(io_err(path, "read"))?;
    let raw = parse_text(&bytes, path, &TextOptions::default())?;
    raw_to_table(raw, path, chain, rule)
}

/// Parse flexarm CSV bytes (`path` names the file in errors; [`SignalRule::ArmModel`]).
pub fn parse_csv(bytes: &[u8], path: &Path, chain: &SignalChain) -> Result<RunTable> {
    let raw = parse_text(bytes, path, &TextOptions::default())?;
    raw_to_run(raw, path, chain)
}

/// [`raw_to_table`] under the arm model's rule ([`SignalRule::ArmModel`]).
pub fn raw_to_run(raw: RawTable, path: &Path, chain: &SignalChain) -> Result<RunTable> {
    raw_to_table(raw, path, chain, SignalRule::ArmModel)
}

/// Assign roles to a flexarm-form raw table: SI columns by name, `*_counts` columns through
/// the signal chain (constants overridable from the metadata), everything else extra; then
/// check the signals `rule` requires.
pub fn raw_to_table(
    raw: RawTable,
    path: &Path,
    chain: &SignalChain,
    rule: SignalRule,
) -> Result<RunTable> {
    let RawTable {
        meta: meta_lines,
        columns,
        data,
        row_lines,
        header_line,
    } = raw;
    let mut meta = Metadata::new();
    for (line, k, v) in &meta_lines {
        if meta.insert(k.clone(), v.clone()).is_some() {
            return Err(IngestError::BadMetadata {
                path: path.to_path_buf(),
                place: Place::Line(*line),
                value: v.clone(),
                expected: format!("single definition of `{k}` (it appears twice)"),
            });
        }
    }
    let line_of = |k: &str| {
        meta_lines
            .iter()
            .find(|(_, key, _)| key == k)
            .map(|(l, _, _)| Place::Line(*l))
            .unwrap_or(Place::Key(k.to_string()))
    };
    validate_metadata(&meta, path, line_of)?;
    let chain = chain
        .with_overrides(&meta)
        .map_err(|(k, v)| IngestError::BadMetadata {
            path: path.to_path_buf(),
            place: line_of(&k),
            value: v,
            expected: "positive finite float".into(),
        })?;
    let mut t = None;
    let mut signals: Vec<(String, Vec<f64>)> = Vec::new();
    for (name, col) in columns.into_iter().zip(data) {
        let (out_name, values) = if name == "t" {
            if t.is_some() {
                return Err(dup(path, header_line, "t"));
            }
            t = Some(col);
            continue;
        } else if let Some((role, factor)) = chain.counts_column(&name) {
            let factor = factor.map_err(|constant| IngestError::MissingConstant {
                path: path.to_path_buf(),
                column: name.clone(),
                constant: constant.to_string(),
            })?;
            (
                role.column().to_string(),
                col.into_iter().map(|c| c * factor).collect(),
            )
        } else {
            (name, col)
        };
        if signals.iter().any(|(n, _)| *n == out_name) {
            return Err(dup(path, header_line, &out_name));
        }
        signals.push((out_name, values));
    }
    let Some(t) = t else {
        return Err(IngestError::MissingSignal {
            path: path.to_path_buf(),
            signal: "t".into(),
            detail: format!("header on line {header_line} has no `t` column"),
        });
    };
    check_time(&t, path, |i| Place::Line(row_lines[i]))?;
    // tau_cmd is looked for here, not only in `require`, to name the header's line
    if rule == SignalRule::ArmModel && !signals.iter().any(|(n, _)| n == Role::TauCmd.column()) {
        return Err(IngestError::MissingSignal {
            path: path.to_path_buf(),
            signal: "tau_cmd".into(),
            detail: format!(
                "header on line {header_line} has neither `tau_cmd` nor `tau_cmd_counts`"
            ),
        });
    }
    let table = RunTable::new(t, signals, meta, path)?;
    table.require(rule, path)?;
    Ok(table)
}

fn dup(path: &Path, line: usize, column: &str) -> IngestError {
    IngestError::DuplicateColumn {
        path: path.to_path_buf(),
        place: Place::Line(line),
        column: column.to_string(),
    }
}

/// CSV writer settings.
#[derive(Debug, Clone, Default)]
pub struct CsvWriteOptions {
    /// Write `tau_cmd`, `theta`, `theta_dot`, `force` as raw counts (`*_counts` columns)
    /// through this chain, and the chain's constants as metadata so the file reads back alone.
    pub counts: Option<SignalChain>,
}

/// Shortest text that parses back to exactly `x`.
pub(crate) fn fmt_f64(x: f64, out: &mut String) {
    use std::fmt::Write as _;
    let a = x.abs();
    if a != 0.0 && !(1e-5..1e15).contains(&a) {
        let _ = write!(out, "{x:e}");
    } else {
        let _ = write!(out, "{x}");
    }
}

/// Write a run table as flexarm CSV (metadata as `# key: value` lines).
pub fn write_csv(table: &RunTable, path: &Path, opts: &CsvWriteOptions) -> Result<()> {
    let mut meta = table.metadata().clone();
    let names = table.column_names();
    let mut factors = vec![1.0; names.len()];
    let mut header: Vec<String> = names.clone();
    if let Some(chain) = &opts.counts {
        meta.insert("da_v_per_count".into(), chain.da_v_per_count.to_string());
        meta.insert(
            "amplifier_a_per_v".into(),
            chain.amplifier_a_per_v.to_string(),
        );
        meta.insert(
            "torque_constant_nm_per_a".into(),
            chain.torque_constant_nm_per_a.to_string(),
        );
        meta.insert(
            "force_gain_v_per_n".into(),
            chain.force_gain_v_per_n.to_string(),
        );
        meta.insert(
            "tacho_v_s_per_rad".into(),
            chain.tacho_v_s_per_rad.to_string(),
        );
        meta.insert("ad_count_per_v".into(), chain.ad_count_per_v.to_string());
        if let Some(n) = chain.encoder_counts_per_rev {
            meta.insert("encoder_counts_per_rev".into(), n.to_string());
        }
        for (j, name) in names.iter().enumerate() {
            let counts_name = format!("{name}_counts");
            if let Some((_, Ok(f))) = chain.counts_column(&counts_name) {
                factors[j] = 1.0 / f;
                header[j] = counts_name;
            }
        }
    }
    for (k, v) in &meta {
        if k.contains([':', '\n', '\r']) || v.contains(['\n', '\r']) || k.trim().is_empty() {
            return Err(IngestError::BadMetadata {
                path: path.to_path_buf(),
                place: Place::Key(k.clone()),
                value: v.clone(),
                expected: "single-line value with a key free of `:` (CSV metadata line)".into(),
            });
        }
    }
    let cols: Vec<&[f64]> = names
        .iter()
        .map(|n| table.column(n).expect("own column"))
        .collect();
    write_atomic(path, |w| {
        let mut s = String::with_capacity(64 * 1024);
        for (k, v) in &meta {
            s.push_str("# ");
            s.push_str(k);
            s.push_str(": ");
            s.push_str(v);
            s.push('\n');
        }
        s.push_str(&header.join(","));
        s.push('\n');
        for r in 0..table.len() {
            for (j, c) in cols.iter().enumerate() {
                if j > 0 {
                    s.push(',');
                }
                fmt_f64(c[r] * factors[j], &mut s);
            }
            s.push('\n');
            if s.len() > 60 * 1024 {
                w.write_all(s.as_bytes()).map_err(io_err(path, "write"))?;
                s.clear();
            }
        }
        w.write_all(s.as_bytes()).map_err(io_err(path, "write"))
    })
}
