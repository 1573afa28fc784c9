//! Loading a campaign folder for diagnosis without opening anything but run files.
//!
//! [`crate::campaign::FitData::load`] sniffs every file's first bytes to find its format;
//! diagnosis must not even open a truth record that someone left in the folder, so here the
//! file *name* decides first: only the run-file extensions of run-format.md (`.csv`, `.txt`,
//! `.tsv`, `.dat`, `.mcap`, `.parquet`, `.arrow`, `.ipc`, `.feather`) are opened; everything
//! else (hidden files, `.json`, `.toml`, folders, pipes) is listed as skipped, unopened.

use crate::campaign::FitData;
use crate::error::{IdentifyError, Result};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Extensions of run files (lower case, without the dot).
pub const RUN_EXTENSIONS: [&str; 10] = [
    "csv", "txt", "tsv", "dat", "mcap", "parquet", "arrow", "ipc", "feather", "mat",
];

/// What was read and what was left alone.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct CampaignFiles {
    /// Files opened and read as runs, in order.
    pub read: Vec<PathBuf>,
    /// Entries not opened, with why.
    pub skipped: Vec<(PathBuf, String)>,
}

/// Whether a path names a run file by its extension alone (never opens it).
pub fn is_run_file_name(path: &Path) -> bool {
    let hidden = path
        .file_name()
        .and_then(|n| n.to_str())
        .map(|n| n.starts_with('.'))
        .unwrap_or(true);
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .unwrap_or_default();
    !hidden && RUN_EXTENSIONS.contains(&ext.as_str())
}

/// The run files of a folder by name (sorted), and the entries skipped unopened.
pub fn list_campaign_dir(dir: &Path) -> Result<CampaignFiles> {
    let io = |e: std::io::Error| IdentifyError::Input {
        path: dir.display().to_string(),
        message: e.to_string(),
    };
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(io)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .collect();
    entries.sort();
    let mut out = CampaignFiles::default();
    for p in entries {
        if !is_run_file_name(&p) {
            out.skipped
                .push((p, "not a run file name (never opened)".into()));
            continue;
        }
        // symlink_metadata does not open the file; a pipe or a folder is not a run.
        let regular = std::fs::symlink_metadata(&p)
            .map(|m| m.file_type().is_file() || m.file_type().is_symlink())
            .unwrap_or(false);
        if !regular {
            out.skipped
                .push((p, "not a regular file (never opened)".into()));
            continue;
        }
        out.read.push(p);
    }
    if out.read.is_empty() {
        return Err(IdentifyError::Input {
            path: dir.display().to_string(),
            message: format!(
                "no run files (.{}) in the folder",
                RUN_EXTENSIONS.join(", .")
            ),
        });
    }
    Ok(out)
}

/// Loads a campaign: a folder (its run files by name) or a list of run files.
pub fn load_campaign(paths: &[PathBuf]) -> Result<(FitData, CampaignFiles)> {
    load_campaign_with(paths, None)
}

/// [`load_campaign`], runs that name no controller taking the rig file's `[controller]`
/// keys ([`FitData::load_with`]).
pub fn load_campaign_with(
    paths: &[PathBuf],
    controller: Option<&[(String, String)]>,
) -> Result<(FitData, CampaignFiles)> {
    let mut files = CampaignFiles::default();
    for p in paths {
        if p.is_dir() {
            let f = list_campaign_dir(p)?;
            files.read.extend(f.read);
            files.skipped.extend(f.skipped);
        } else if p.exists() {
            files.read.push(p.clone());
        } else {
            return Err(IdentifyError::Input {
                path: p.display().to_string(),
                message: "no such file or folder".into(),
            });
        }
    }
    let mut data = FitData::load_with(&files.read, controller)?;
    data.notes.extend(
        files
            .skipped
            .iter()
            .map(|(p, why)| format!("{}: skipped ({why})", p.display())),
    );
    Ok((data, files))
}
