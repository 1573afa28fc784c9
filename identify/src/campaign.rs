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
    /// Further named columns the run's replay needs, `(name, samples)`: today the reference
    /// column of a `controller = discrete` run (`controller_reference`, docs/controllers.md).
    /// Other extra columns of the file are not kept.
    pub columns: Vec<(String, Vec<f64>)>,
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
        // a table read for its columns only (spectra) lands here with ingest's own message
        table
            .require_model_signals(path)
            .map_err(|e| IdentifyError::Input {
                path: path.display().to_string(),
                message: e.to_string(),
            })?;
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
        // A discrete controller's reference column travels with the run.
        let mut columns = Vec::new();
        if table.metadata().get("controller").map(|v| v.trim())
            == Some(flexarm_simulate::controller::DISCRETE)
        {
            if let Some(name) = table.metadata().get("controller_reference") {
                let name = name.trim();
                if name.parse::<f64>().is_err() {
                    if let Some(v) = table.column(name) {
                        if v.len() != tau_cmd.len() {
                            return Err(bad(&format!(
                                "controller_reference column `{name}` has {} samples, tau_cmd {}",
                                v.len(),
                                tau_cmd.len()
                            )));
                        }
                        columns.push((name.to_string(), v.to_vec()));
                    }
                }
            }
        }
        let run = FitRun {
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
            columns,
        };
        // Check the controller metadata when the run is made: a bad `controller_*` key
        // fails here, naming the file and the key, not as a failed simulation mid-fit.
        run.check_controller()?;
        Ok(run)
    }

    /// Checks a `controller = discrete` run's controller metadata (and that no `controller_*`
    /// key sits on a run with another controller): the error names the run's file and the
    /// key. Other runs pass without work (a position loop's regenerated excitation costs
    /// about a simulation, and its metadata cannot be wrong in this way).
    pub fn check_controller(&self) -> Result<()> {
        let discrete = self.meta("controller").map(str::trim)
            == Some(flexarm_simulate::controller::DISCRETE)
            || self
                .metadata
                .iter()
                .any(|(k, _)| k.starts_with("controller_"));
        if discrete {
            self.replay_law(1.0).map_err(|e| IdentifyError::Run {
                run: format!("{} ({})", self.run_id, self.path.display()),
                reason: e.to_string(),
            })?;
        }
        Ok(())
    }

    /// The run's signals as the replay law is built from them
    /// ([`flexarm_simulate::experiments::replay_law_for`]).
    pub fn signals(&self) -> flexarm_simulate::experiments::RunSignals<'_> {
        flexarm_simulate::experiments::RunSignals {
            metadata: &self.metadata,
            tau_cmd: &self.tau_cmd,
            theta: self.theta.as_deref(),
            theta_dot: self.theta_dot.as_deref(),
            force: self.force.as_deref(),
            columns: &self.columns,
        }
    }

    /// The law that replays this run with its own controller (Eq. 9, the position loop, a
    /// discrete controller, or the logged command open loop) and whether the sensor was in
    /// front of the tip; `length_m` is the link length Eq. 9's feed-forward needs. An error
    /// names the metadata key that cannot be used.
    pub fn replay_law(
        &self,
        length_m: f64,
    ) -> std::result::Result<(flexarm_simulate::Law, bool), flexarm_simulate::SimError> {
        flexarm_simulate::experiments::replay_law_for(length_m, &self.signals())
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

    /// Whether the closed-loop method replays the run with its own loop (Eq. 9, a
    /// `controller = discrete` law, or the position loop of `position_kp`/`position_kd`)
    /// rather than driving the plant with the logged `tau_cmd`.
    pub fn replays_own_loop(&self) -> bool {
        self.closed_loop()
            || self.meta("controller") == Some("discrete")
            || (self.meta("position_kp").is_some() && self.meta("position_kd").is_some())
    }

    /// The class of the run's measured force loop by the cli.md classifier
    /// ([`flexarm_simulate::stability::classify_logged`], as `stability --campaign` classes
    /// the observed runs); `None` for a run without force control or a logged force.
    /// `length_m`: the link length the Eq. 9 law needs.
    pub fn force_loop_class(&self, length_m: f64) -> Option<flexarm_simulate::Classification> {
        if !self.closed_loop() {
            return None;
        }
        let f = self.force.as_ref()?;
        flexarm_simulate::stability::classify_logged(
            &self.metadata,
            length_m,
            &self.tau_cmd,
            f,
            self.sample_period_s,
        )
        .map(|(_, c)| c)
    }
}

/// The force-controlled runs among `runs` whose measured force loop does not settle
/// ([`FitRun::force_loop_class`] other than stable: a limit cycle, contact lost at the end,
/// or divergence), as `run_id (class)`, in run order. `length_m`: the link length.
pub fn unsettled_force_loops(runs: &[FitRun], length_m: f64) -> Vec<String> {
    runs.iter()
        .filter_map(|r| {
            let c = r.force_loop_class(length_m)?;
            (c.class != flexarm_simulate::RunClass::Stable)
                .then(|| format!("{} ({})", r.run_id, c.class.as_str()))
        })
        .collect()
}

/// Every run of a campaign, with the files it came from.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FitData {
    /// The runs, in file order.
    pub runs: Vec<FitRun>,
    /// Files skipped while loading a folder, and why.
    pub notes: Vec<String>,
}

/// Run tables with the files they were read from.
type Tables = Vec<(PathBuf, RunTable)>;

/// `table` with `controller`'s keys where its metadata names no controller of its own.
pub fn with_controller(
    path: &Path,
    table: RunTable,
    controller: &[(String, String)],
) -> Result<RunTable> {
    let own = table
        .metadata()
        .keys()
        .any(|k| k == "controller" || k.starts_with("controller_"));
    if own {
        return Ok(table);
    }
    table
        .with_metadata(controller.iter().cloned().collect())
        .map_err(|e| IdentifyError::Input {
            path: path.display().to_string(),
            message: format!("the rig file's [controller]: {e}"),
        })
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
        FitData::load_with(paths, None)
    }

    /// [`FitData::load`], a run whose metadata names no controller (no `controller` or
    /// `controller_*` key) taking `controller`'s keys: the rig file's `[controller]`
    /// ([`flexarm_simulate::rig::RigController::metadata`]). A run's own keys win.
    pub fn load_with(
        paths: &[PathBuf],
        controller: Option<&[(String, String)]>,
    ) -> Result<FitData> {
        let mut d = FitData::load_tables(paths)?;
        if let Some(c) = controller {
            d.0 =
                d.0.into_iter()
                    .map(|(p, t)| {
                        let t = with_controller(&p, t, c)?;
                        Ok((p, t))
                    })
                    .collect::<Result<Vec<_>>>()?;
        }
        let mut out = FitData::from_tables(&d.0)?;
        out.notes = d.1;
        Ok(out)
    }

    /// The tables of a campaign's files, and the notes on files skipped.
    fn load_tables(paths: &[PathBuf]) -> Result<(Tables, Vec<String>)> {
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
        Ok((tables, notes))
    }

    /// The input files (for provenance).
    pub fn files(&self) -> Vec<&Path> {
        self.runs.iter().map(|r| r.path.as_path()).collect()
    }

    /// The campaign with every force-controlled run whose loop diverged cut at the onset
    /// ([`FitRun::divergence_onset`]), and a note per cut run. A diverged run's growth is
    /// chaotic: after the force has left every plausible range no model that does not diverge
    /// the same way scores above 0 % on it, and a candidate that reproduces the onset can
    /// still lose tens of points on the blow-up. Cutting keeps the onset, which is what
    /// carries the information (how fast the loop went unstable). A run that diverged within
    /// its first samples is left out.
    pub fn cut_divergent(&self) -> (FitData, Vec<String>) {
        let mut notes = Vec::new();
        let runs = self
            .runs
            .iter()
            .filter_map(|r| {
                let Some(d) = r.divergence_onset() else {
                    return Some(r.clone());
                };
                let t = d.index as f64 * r.sample_period_s;
                let early = d.index < MIN_CUT_SAMPLES;
                notes.push(format!(
                    "run {}: the measured force reached {:.3e} N (limit {:.1} N = {} × max(1 N, \
                     |f_d|)) at t = {t:.3} s{}",
                    r.run_id,
                    d.peak_n,
                    d.limit_n,
                    DIVERGENCE_FACTOR,
                    if early {
                        format!(
                            ", within its first {MIN_CUT_SAMPLES} samples: the force loop \
                             diverged at once; left out"
                        )
                    } else {
                        format!(": the force loop diverged; used up to t = {t:.3} s only")
                    }
                ));
                (!early).then(|| r.head(d.index))
            })
            .collect();
        (
            FitData {
                runs,
                notes: self.notes.clone(),
            },
            notes,
        )
    }
}

/// A force-controlled run is taken as diverged once its measured force exceeds this many
/// times its force command (at least 1 N): impacts of a bouncing tip on the paper's rig reach
/// 4–5 N at f_d = 1 N, a settling or limit-cycling loop stays well inside 20×.
pub const DIVERGENCE_FACTOR: f64 = 20.0;

/// A run that diverged before this many samples is left out rather than cut.
const MIN_CUT_SAMPLES: usize = 64;

/// Where a force-controlled run's loop diverged (see [`FitRun::divergence_onset`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Divergence {
    /// First sample whose |force| exceeds the limit.
    pub index: usize,
    /// The limit, N.
    pub limit_n: f64,
    /// The largest |force| of the run, N (non-finite values count as infinite).
    pub peak_n: f64,
}

impl FitRun {
    /// The first n samples of every signal.
    pub fn head(&self, n: usize) -> FitRun {
        let n = n.min(self.len());
        let cut = |v: &Option<Vec<f64>>| v.as_ref().map(|x| x[..n.min(x.len())].to_vec());
        FitRun {
            tau_cmd: self.tau_cmd[..n].to_vec(),
            theta: cut(&self.theta),
            theta_dot: cut(&self.theta_dot),
            force: cut(&self.force),
            columns: self
                .columns
                .iter()
                .map(|(name, v)| (name.clone(), v[..n.min(v.len())].to_vec()))
                .collect(),
            ..self.clone()
        }
    }

    /// For a run under force control (`controller = explicit_force`) with a logged force:
    /// the first sample where |force| exceeds [`DIVERGENCE_FACTOR`] × max(1 N, |f_d|) (or is
    /// not finite), `f_d` from the metadata. `None` for other runs and runs that stay inside.
    pub fn divergence_onset(&self) -> Option<Divergence> {
        if !self.closed_loop() {
            return None;
        }
        let f = self.force.as_ref()?;
        let fd = self
            .meta("f_d")
            .and_then(|v| v.trim().parse::<f64>().ok())
            .filter(|v| v.is_finite())
            .map_or(0.0, f64::abs);
        let limit_n = DIVERGENCE_FACTOR * fd.max(1.0);
        let over = |x: &f64| !x.is_finite() || x.abs() > limit_n;
        let index = f.iter().position(over)?;
        let peak_n = f
            .iter()
            .map(|x| {
                if x.is_finite() {
                    x.abs()
                } else {
                    f64::INFINITY
                }
            })
            .fold(0.0, f64::max);
        Some(Divergence {
            index,
            limit_n,
            peak_n,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(controller: &str, fd: Option<f64>, force: Vec<f64>) -> FitRun {
        let n = force.len();
        let mut metadata = vec![("controller".to_string(), controller.to_string())];
        if let Some(f) = fd {
            metadata.push(("f_d".to_string(), f.to_string()));
        }
        FitRun {
            run_id: "r".into(),
            path: PathBuf::from("r.csv"),
            experiment: "closed_loop".into(),
            metadata,
            sample_period_s: 1e-3,
            tau_cmd: vec![0.0; n],
            theta: Some((0..n).map(|i| i as f64).collect()),
            theta_dot: None,
            force: Some(force),
            contact: true,
            columns: Vec::new(),
        }
    }

    /// A growing oscillation: 1.6^k per 10 samples from 0.5 N.
    fn growing(n: usize) -> Vec<f64> {
        (0..n)
            .map(|k| 0.5 * 1.6f64.powf(k as f64 / 10.0) * (k as f64 * 0.7).sin())
            .collect()
    }

    #[test]
    fn a_diverged_force_loop_is_cut_at_the_first_sample_over_the_limit() {
        let f = growing(400);
        let limit = 20.0 * 1.5;
        let first = f.iter().position(|x| x.abs() > limit).unwrap();
        assert!(first > MIN_CUT_SAMPLES && first < 300, "{first}");
        let r = run("explicit_force", Some(1.5), f);
        let d = r.divergence_onset().expect("diverged");
        assert_eq!(d.index, first);
        assert!((d.limit_n - limit).abs() < 1e-12);
        let data = FitData {
            runs: vec![r],
            notes: vec![],
        };
        let (cut, notes) = data.cut_divergent();
        assert_eq!(notes.len(), 1, "{notes:?}");
        assert!(notes[0].contains("diverged"), "{}", notes[0]);
        let c = &cut.runs[0];
        assert_eq!(c.len(), first);
        assert_eq!(c.force.as_ref().unwrap().len(), first);
        assert_eq!(
            c.theta.as_ref().unwrap()[..],
            data.runs[0].theta.as_ref().unwrap()[..first]
        );
    }

    #[test]
    fn runs_inside_the_range_and_runs_without_force_control_are_left_whole() {
        // 15 N peaks at f_d = 1 N: below 20 × 1 N.
        let f: Vec<f64> = (0..300).map(|k| 15.0 * (k as f64 * 0.3).sin()).collect();
        assert!(run("explicit_force", Some(1.0), f.clone())
            .divergence_onset()
            .is_none());
        // Without f_d the limit is 20 × 1 N as well.
        assert!(run("explicit_force", None, f).divergence_onset().is_none());
        // An open-loop run is never cut, however large its force.
        let big = growing(400);
        let data = FitData {
            runs: vec![run("open_loop", Some(1.0), big)],
            notes: vec![],
        };
        let (cut, notes) = data.cut_divergent();
        assert!(notes.is_empty());
        assert_eq!(cut, data);
    }

    #[test]
    fn a_non_finite_force_counts_as_diverged_and_an_early_onset_leaves_the_run_out() {
        let mut f = vec![0.5; 200];
        f[10] = f64::NAN;
        let r = run("explicit_force", Some(1.0), f);
        let d = r.divergence_onset().unwrap();
        assert_eq!(d.index, 10);
        assert!(d.peak_n.is_infinite());
        let keep = run("explicit_force", Some(1.0), vec![0.5; 200]);
        let (cut, notes) = FitData {
            runs: vec![r, keep.clone()],
            notes: vec![],
        }
        .cut_divergent();
        assert_eq!(cut.runs, vec![keep]);
        assert!(notes[0].contains("left out"), "{notes:?}");
    }

    #[test]
    fn a_table_without_the_model_signals_is_refused_naming_the_file() {
        let path = Path::new("accel-only.csv");
        let n = 64;
        let t: Vec<f64> = (0..n).map(|k| k as f64 * 1e-3).collect();
        let u: Vec<f64> = (0..n).map(|k| (k as f64).sin()).collect();
        let with_tau = vec![("tau_cmd".to_string(), u.clone()), ("accel".to_string(), u)];
        let table = RunTable::new(t.clone(), with_tau, Default::default(), path).unwrap();
        let msg = FitRun::from_table(path, &table).unwrap_err().to_string();
        for needle in [
            "accel-only.csv",
            "missing required signal",
            "theta, force or strain",
        ] {
            assert!(msg.contains(needle), "`{needle}` not in: {msg}");
        }
        let no_tau = vec![("accel".to_string(), t.clone())];
        let table = RunTable::new(t, no_tau, Default::default(), path).unwrap();
        let msg = FitRun::from_table(path, &table).unwrap_err().to_string();
        assert!(
            msg.contains("accel-only.csv") && msg.contains("`tau_cmd`"),
            "{msg}"
        );
    }

    #[test]
    fn a_run_without_a_controller_takes_the_rigs_and_a_run_with_one_keeps_its_own() {
        let path = Path::new("krauss-like.csv");
        let n = 64;
        let t: Vec<f64> = (0..n).map(|k| k as f64 * 2e-3).collect();
        let x: Vec<f64> = (0..n).map(|k| (k as f64 * 0.1).sin()).collect();
        let cols = vec![
            ("tau_cmd".to_string(), x.clone()),
            ("theta".to_string(), x.clone()),
            ("setpoint".to_string(), x),
        ];
        let rig_loop: Vec<(String, String)> = [
            ("controller", "discrete"),
            ("controller_num", "2 -1.9"),
            ("controller_den", "1 -0.9"),
            ("controller_reference", "setpoint"),
            ("controller_feedback", "theta"),
        ]
        .iter()
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect();
        let bare = RunTable::new(t.clone(), cols.clone(), Default::default(), path).unwrap();
        let taken = with_controller(path, bare, &rig_loop).unwrap();
        let run = FitRun::from_table(path, &taken).unwrap();
        assert_eq!(run.meta("controller"), Some("discrete"));
        assert!(run.replays_own_loop());
        // The reference column travels with the run, as for a run that states the keys.
        assert_eq!(run.columns.len(), 1);
        assert_eq!(run.columns[0].0, "setpoint");
        // A run that names its own controller keeps it.
        let own: flexarm_ingest::Metadata = [("controller".to_string(), "open_loop".to_string())]
            .into_iter()
            .collect();
        let table = RunTable::new(t, cols, own, path).unwrap();
        let kept = with_controller(path, table, &rig_loop).unwrap();
        let run = FitRun::from_table(path, &kept).unwrap();
        assert_eq!(run.meta("controller"), Some("open_loop"));
        assert!(run.columns.is_empty());
    }

    #[test]
    fn a_discrete_controller_run_keeps_its_reference_and_bad_keys_name_file_and_key() {
        let path = Path::new("loop.csv");
        let n = 64;
        let t: Vec<f64> = (0..n).map(|k| k as f64 * 1e-3).collect();
        let x: Vec<f64> = (0..n).map(|k| (k as f64 * 0.1).sin()).collect();
        let cols = vec![
            ("tau_cmd".to_string(), x.clone()),
            ("theta".to_string(), x.clone()),
            ("setpoint".to_string(), x.clone()),
            ("accel".to_string(), x),
        ];
        let meta = |fb: &str, reference: &str| -> flexarm_ingest::Metadata {
            [
                ("controller", "discrete"),
                ("controller_num", "1 -0.5"),
                ("controller_den", "1 -0.9"),
                ("controller_reference", reference),
                ("controller_feedback", fb),
            ]
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect()
        };
        let table =
            RunTable::new(t.clone(), cols.clone(), meta("theta", "setpoint"), path).unwrap();
        let run = FitRun::from_table(path, &table).unwrap();
        // only the reference column travels, not every extra column
        assert_eq!(run.columns.len(), 1);
        assert_eq!(run.columns[0].0, "setpoint");
        assert_eq!(run.head(10).columns[0].1.len(), 10);
        assert!(matches!(
            run.replay_law(1.0).unwrap().0,
            flexarm_simulate::Law::Discrete { .. }
        ));
        for (m, key) in [
            (meta("tip", "setpoint"), "controller_feedback"),
            (meta("theta", "missing_column"), "controller_reference"),
        ] {
            let table = RunTable::new(t.clone(), cols.clone(), m, path).unwrap();
            let msg = FitRun::from_table(path, &table).unwrap_err().to_string();
            assert!(msg.contains("loop.csv") && msg.contains(key), "{msg}");
        }
    }
}
