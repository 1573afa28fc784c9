//! Campaign → fit data, in one place: per run the measured signals by role (run-format.md
//! roles, read through the ingest crate), the run's experiment and its controller metadata
//! (what [`flexarm_simulate::experiments::replay_law`] needs to replay it).

use crate::error::{IdentifyError, Result};
use flexarm_ingest::{Role, RunTable};
use std::path::{Path, PathBuf};

/// One run as the fitter sees it.
#[derive(Debug, Clone, PartialEq)]
pub struct FitRun {
    /// Run id (metadata `run_id`, else the file stem).
    pub run_id: String,
    /// Source file (or a label for in-memory runs).
    pub path: PathBuf,
    /// Experiment (run-format.md `experiment`; `unknown` when absent).
    pub experiment: String,
    /// All metadata, as `(key, value)` pairs (sorted by key).
    pub metadata: Vec<(String, String)>,
    /// Controller sample period T in s.
    pub sample_period_s: f64,
    /// Commanded torque, N·m.
    pub tau_cmd: Vec<f64>,
    /// Joint angle, rad (if logged).
    pub theta: Option<Vec<f64>>,
    /// Joint velocity, rad/s (if logged).
    pub theta_dot: Option<Vec<f64>>,
    /// Contact force, N (if logged).
    pub force: Option<Vec<f64>>,
    /// Whether the sensor was in front of the tip (metadata `contact`).
    pub contact: bool,
}

impl FitRun {
    /// Builds a fit run from a run table; `path` names it in messages.
    pub fn from_table(path: &Path, table: &RunTable) -> Result<FitRun> {
        let run_id = table
            .run_id()
            .map(str::to_string)
            .or_else(|| path.file_stem().map(|s| s.to_string_lossy().into_owned()))
            .unwrap_or_else(|| path.display().to_string());
        let bad = |reason: &str| IdentifyError::Run {
            run: format!("{} ({})", run_id, path.display()),
            reason: reason.to_string(),
        };
        let tau_cmd = table
            .signal(Role::TauCmd)
            .ok_or_else(|| bad("no tau_cmd column"))?
            .to_vec();
        if tau_cmd.len() < 16 {
            return Err(bad("fewer than 16 samples"));
        }
        let sample_period_s = table
            .sample_period_s()
            .filter(|t| t.is_finite() && *t > 0.0)
            .ok_or_else(|| bad("no usable sample_period_s"))?;
        let metadata: Vec<(String, String)> = table
            .metadata()
            .iter()
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect();
        let experiment = table
            .metadata()
            .get("experiment")
            .cloned()
            .unwrap_or_else(|| "unknown".to_string());
        let contact = table
            .metadata()
            .get("contact")
            .map(|v| v.trim().eq_ignore_ascii_case("true"))
            .unwrap_or(false);
        let theta = table.signal(Role::Theta).map(<[f64]>::to_vec);
        let force = table.signal(Role::Force).map(<[f64]>::to_vec);
        if theta.is_none() && force.is_none() {
            return Err(bad("neither theta nor force logged: nothing to fit"));
        }
        Ok(FitRun {
            run_id,
            path: path.to_path_buf(),
            experiment,
            metadata,
            sample_period_s,
            tau_cmd,
            theta,
            theta_dot: table.signal(Role::ThetaDot).map(<[f64]>::to_vec),
            force,
            contact,
        })
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.tau_cmd.len()
    }

    /// True when the run has no samples (never for a constructed run).
    pub fn is_empty(&self) -> bool {
        self.tau_cmd.is_empty()
    }

    /// Metadata value by key.
    pub fn meta(&self, key: &str) -> Option<&str> {
        self.metadata
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
    }

    /// Whether the run's controller closed a loop around measured signals (Eq. 9 force
    /// control), i.e. the logged `tau_cmd` is correlated with the measurement noise.
    pub fn closed_loop(&self) -> bool {
        self.meta("controller") == Some("explicit_force")
    }
}

/// Every run of a campaign, with the files it came from.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FitData {
    /// The runs, in file order.
    pub runs: Vec<FitRun>,
    /// Files skipped while loading a folder, and why.
    pub notes: Vec<String>,
}

impl FitData {
    /// From run tables already in memory.
    pub fn from_tables(tables: &[(PathBuf, RunTable)]) -> Result<FitData> {
        let runs = tables
            .iter()
            .map(|(p, t)| FitRun::from_table(p, t))
            .collect::<Result<Vec<_>>>()?;
        if runs.is_empty() {
            return Err(IdentifyError::Input {
                path: "campaign".into(),
                message: "no runs".into(),
            });
        }
        Ok(FitData {
            runs,
            notes: Vec::new(),
        })
    }

    /// Loads a campaign: one folder of runs, or a list of run files (any form ingest reads).
    pub fn load(paths: &[PathBuf]) -> Result<FitData> {
        let opts = flexarm_ingest::ReadOptions::default();
        let err = |p: &Path, e: flexarm_ingest::IngestError| IdentifyError::Input {
            path: p.display().to_string(),
            message: e.to_string(),
        };
        let mut tables = Vec::new();
        let mut notes = Vec::new();
        for p in paths {
            if p.is_dir() {
                let mut files: Vec<PathBuf> = std::fs::read_dir(p)
                    .map_err(|e| IdentifyError::Input {
                        path: p.display().to_string(),
                        message: e.to_string(),
                    })?
                    .filter_map(|e| e.ok().map(|e| e.path()))
                    .filter(|f| f.is_file())
                    .collect();
                files.sort();
                for f in files {
                    match flexarm_ingest::detect_format(&f) {
                        Ok(_) => {}
                        Err(flexarm_ingest::IngestError::UnknownFormat { reason, .. }) => {
                            notes.push(format!("{}: skipped ({reason})", f.display()));
                            continue;
                        }
                        Err(e) => return Err(err(&f, e)),
                    }
                    let t = flexarm_ingest::read_run(&f, &opts).map_err(|e| err(&f, e))?;
                    tables.push((f, t));
                }
            } else {
                let t = flexarm_ingest::read_run(p, &opts).map_err(|e| err(p, e))?;
                tables.push((p.clone(), t));
            }
        }
        if tables.is_empty() {
            return Err(IdentifyError::Input {
                path: paths
                    .iter()
                    .map(|p| p.display().to_string())
                    .collect::<Vec<_>>()
                    .join(", "),
                message: "no run files found".into(),
            });
        }
        let mut d = FitData::from_tables(&tables)?;
        d.notes = notes;
        Ok(d)
    }

    /// The input files (for provenance).
    pub fn files(&self) -> Vec<&Path> {
        self.runs.iter().map(|r| r.path.as_path()).collect()
    }
}
