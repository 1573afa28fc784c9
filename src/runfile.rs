//! Writes a run in the CSV form of run-format.md (`# key: value` metadata, header, rows),
//! whole or not at all (temporary file in the same folder, then rename). Parquet and MCAP come
//! from the ingest crate's writers.

use anyhow::{bail, Context, Result};
use std::io::Write;
use std::path::Path;

/// One column: canonical name and values.
pub struct Column<'a> {
    /// Name (`t`, `tau_cmd`, `theta`, ...).
    pub name: &'a str,
    /// One value per sample.
    pub values: &'a [f64],
}

/// Writes a run file; the form is chosen by extension (`.csv` only in this build).
pub fn write_run(path: &Path, metadata: &[(String, String)], columns: &[Column<'_>]) -> Result<()> {
    match path.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase()) {
        Some(e) if e == "csv" => write_csv(path, metadata, columns),
        Some(e) if e == "parquet" || e == "mcap" || e == "arrow" => bail!(
            "{}: writing .{e} run files needs the ingest crate's writers, which this build does not include yet; use .csv",
            path.display()
        ),
        _ => bail!("{}: unknown run file extension (want .csv)", path.display()),
    }
}

fn write_csv(path: &Path, metadata: &[(String, String)], columns: &[Column<'_>]) -> Result<()> {
    let n = columns.first().map(|c| c.values.len()).unwrap_or(0);
    if let Some(c) = columns.iter().find(|c| c.values.len() != n) {
        bail!(
            "column `{}` has {} values, `t` has {n}",
            c.name,
            c.values.len()
        );
    }
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let file_name = path
        .file_name()
        .context("run file path has no file name")?
        .to_string_lossy()
        .to_string();
    let tmp = dir.join(format!(".{file_name}.tmp{}", std::process::id()));
    let result = (|| -> Result<()> {
        let f =
            std::fs::File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
        let mut w = std::io::BufWriter::new(f);
        for (k, v) in metadata {
            if k.contains(['\n', ':']) || v.contains('\n') {
                bail!("metadata `{k}` cannot be written as a `# key: value` line");
            }
            writeln!(w, "# {k}: {v}")?;
        }
        let names: Vec<&str> = columns.iter().map(|c| c.name).collect();
        writeln!(w, "{}", names.join(","))?;
        let mut line = String::with_capacity(16 * columns.len());
        for i in 0..n {
            line.clear();
            for (j, c) in columns.iter().enumerate() {
                if j > 0 {
                    line.push(',');
                }
                let v = c.values[i];
                if !v.is_finite() {
                    bail!(
                        "column `{}` row {} is {v}: run files hold finite numbers only",
                        c.name,
                        i + 1
                    );
                }
                // Shortest round-trip form; −0 written as 0.
                line.push_str(&format!("{}", if v == 0.0 { 0.0 } else { v }));
            }
            line.push('\n');
            w.write_all(line.as_bytes())?;
        }
        w.flush()?;
        w.into_inner().map_err(|e| e.into_error())?.sync_all()?;
        Ok(())
    })();
    match result {
        Ok(()) => std::fs::rename(&tmp, path)
            .with_context(|| format!("renaming {} to {}", tmp.display(), path.display())),
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(e.context(format!("writing {}", path.display())))
        }
    }
}
